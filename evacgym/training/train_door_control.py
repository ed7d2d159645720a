"""Train PPO (Stable-Baselines3) on ``evacgym/DoorControl-v2`` (``evacgym train door-control``).

Every 0.5 s of an evacuation the policy sets the target opening of each vestibule door. Training
episodes draw their simulation seed below :data:`EVAL_SEED_BASE` (a wrapper seeded by ``--seed``);
the periodic evaluation (``EvalCallback``, deterministic) plays held-out seeds
``EVAL_SEED_BASE, EVAL_SEED_BASE + 1, ...`` (the seeds :func:`evacgym.agents.door_controllers.evaluate_controller`
and ``evacgym compare`` use too, so a comparison on them is on unseen crowds).

``--layout`` is any registered scene family with sliding doors (:func:`door_layouts`: ``one-door``,
``two-door``, ``building`` with its three room doors, ...). The vestibules' door width defaults to
``w = 14`` (wider than the static optimum, so the controller can both narrow and widen relative to
it); ``d`` and ``w`` mean nothing to a family without them (``building``) and are ignored there.

Output (``--out``) and logging are as in :mod:`evacgym.training.train_design`: ``config.json``
(printed too), ``checkpoints/``, ``best/``, ``eval/``, ``logs/<segment>/`` (CSV, TensorBoard when
installed), ``model.zip`` and ``result.json`` (held-out flow, time to 90 % and overlap of the final
policy next to always-open).

Resuming: checkpoints ``checkpoints/ppo_<steps>_steps.zip`` are saved at the start of a rollout once
``checkpoint_every`` control steps have passed, i.e. after the PPO update of every step they count.
A rerun (without ``--fresh``) continues from the newest of them and the finished ``model.zip``
(:func:`resume_point`) up to the same total ``--timesteps``; a larger ``--timesteps`` extends a
finished training, and a rerun of a finished one trains nothing and returns its ``result.json``. A
resumed segment draws other training crowds than the one before it, and other exploration noise.
What a resume needs of a run folder: ``config.json`` (checked against the new run: env, seed,
hyper-parameters, engine version) and the newest checkpoint (or, once finished, ``model.zip`` and
``result.json``); paths in them are relative, so a folder copied to another machine resumes. The
held-out evaluations keep their history (``eval/evaluations.npz``) and their schedule (every
``eval_freq`` steps of the whole training), and ``result.json``'s ``train_wall_s`` adds up every
segment (each checkpoint's ``.json`` records the time up to it). ``--fresh`` removes a previous run's
checkpoints, model, result, best model and evaluations.

torch and stable-baselines3 are imported inside functions only.
"""

from __future__ import annotations

from typing import Any

import argparse
import importlib.util
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from .._fileio import atomic_path
from ..agents.door_controllers import DOOR_EVAL_SEED_BASE as EVAL_SEED_BASE
from ..agents.door_controllers import evaluate_controller, summarize
from ..envs.door_control import REWARDS
from .config import RunSettings, add_torch_threads_argument, env_section, episode_steps, resume_conflict, setup_torch
from .train_design import HeldOutSeeds, _hyper, _json_default, _versions, latest_checkpoint, write_json

__all__ = ["train", "add_arguments", "run", "EVAL_SEED_BASE", "env_kwargs_from", "ENV_ID", "door_layouts", "resume_point"]

#: The env this trainer trains on.
ENV_ID = "evacgym/DoorControl-v2"


def _train_seeds_wrapper(env, base_seed: int, index: int = 0, segment: int = 0):
    """``env`` drawing each episode's simulation seed below :data:`EVAL_SEED_BASE`, from a generator
    keyed on the training seed and the env's index in the vector env (so two training seeds never
    share crowds, whatever reset seeds the vector env hands out). ``segment``: the control steps
    already trained when this run resumed (0: a fresh run); a resumed run draws other training
    crowds than the segment before it.

    The env's own time limit ends an episode with its end cost charged (reward ``time``: the
    unfinished share), and the time is in the observation: for the learner that end is a terminal
    state, so a truncation is passed on as a termination (else PPO would add the value of a state
    after the end to a return that is already complete)."""
    import gymnasium as gym

    key = [int(base_seed), int(index), 0x7D, *([int(segment)] if segment else [])]

    class TrainSeeds(gym.Wrapper):
        """Draws each episode's simulation seed in ``[0, EVAL_SEED_BASE)`` from its own generator."""

        def __init__(self, env):
            super().__init__(env)
            self._rng = np.random.default_rng(key)

        def reset(self, *, seed=None, options=None):
            if seed is not None:  # a reseed restarts the same sequence (the value is not used)
                self._rng = np.random.default_rng(key)
            opts = dict(options or {})
            opts["sim_seed"] = int(self._rng.integers(0, EVAL_SEED_BASE))
            return self.env.reset(seed=seed, options=opts)

        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            if truncated and not terminated:
                terminated, truncated = True, False
                info = {**info, "time_limit_reached": True}
            return obs, reward, terminated, truncated, info

    return TrainSeeds(env)


def door_layouts() -> tuple[str, ...]:
    """The registered scene families with sliding doors (what ``--layout`` takes): ``one-door``,
    ``two-door``, ``building``, ... in registry order."""
    from ..sfm.families import families

    return tuple(f.name for f in families() if f.sliding_doors)


def resume_point(out: str | os.PathLike) -> tuple[Path, int] | None:
    """Where a training in ``out`` continues: the newest of ``checkpoints/ppo_<steps>_steps.zip`` and the
    finished ``model.zip`` (its steps from ``result.json``, written after it), by control steps; ``None``
    when there is neither."""
    out = Path(out)
    best = latest_checkpoint(out / "checkpoints", "ppo")
    res, model = out / "result.json", out / "model.zip"
    if res.is_file() and model.is_file():
        try:
            steps = int(json.loads(res.read_text())["timesteps"])
        except (OSError, ValueError, KeyError, TypeError):
            steps = -1
        if steps >= 0 and (best is None or steps > best[1]):
            best = (model, steps)
    return best


def _update_checkpoints(folder: Path, every: int, start: int, wall_before: float = 0.0):
    """An SB3 callback that saves ``folder/ppo_<steps>_steps.zip`` once at least ``every`` control steps
    have passed since the last save, at the start of a rollout, i.e. *after* the policy update of the
    rollouts before it: a checkpoint holds every update of the steps it counts, so that a training
    resumed from it loses no update (SB3's ``CheckpointCallback`` saves inside a rollout, before that
    rollout's update). Next to each, ``ppo_<steps>_steps.json`` records the training's wall time up to
    it (``wall_s``, every segment's, from ``wall_before`` on), so a resumed training's total is kept."""
    from stable_baselines3.common.callbacks import BaseCallback

    from .._fileio import atomic_write_json

    t0 = time.perf_counter()

    class UpdateCheckpoint(BaseCallback):
        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.last = int(start)

        def _on_rollout_start(self) -> None:
            n = int(self.model.num_timesteps)
            if n - self.last >= every:
                # a killed save leaves no half checkpoint (SB3 keeps a path ending in .zip as it is)
                with atomic_path(folder / f"ppo_{n}_steps.zip", suffix=".zip") as tmp:
                    self.model.save(tmp)
                atomic_write_json(folder / f"ppo_{n}_steps.json",
                                  {"steps": n, "wall_s": wall_before + time.perf_counter() - t0})
                self.last = n

        def _on_step(self) -> bool:
            return True

    return UpdateCheckpoint()


def default_hyper() -> dict:
    return {"n_steps": 64, "batch_size": 64, "n_epochs": 10, "learning_rate": 3e-4, "gamma": 0.99,
            "gae_lambda": 0.95, "ent_coef": 0.0, "net_arch": [64, 64], "log_std_init": -0.5}


def train(
    out: str | os.PathLike,
    env_kwargs: dict,
    *,
    timesteps: int = 2048,
    n_envs: int = 2,
    seed: int = 0,
    hyper: dict | None = None,
    eval_freq: int = 512,
    eval_episodes: int = 3,
    checkpoint_every: int = 512,
    run: RunSettings | None = None,
    **options: Any,
) -> dict:
    """Train PPO on ``DoorControl-v2(**env_kwargs)`` for ``timesteps`` control steps in total.

    ``env_kwargs`` without ``reading`` train under :func:`evacgym.sfm.readings.task_reading` of the
    layout (the paper's reading on the paper's layouts, the engine's options on others).

    ``env_kwargs`` without ``dt`` use the env's default step (recorded in ``config.json``'s ``env``
    section, which ``gymnasium.make(**config["env"])`` rebuilds). The envs are made with
    ``max_episode_steps`` = the env's own episode length (so ``time_limit`` ends the episodes, not the
    registered 240 steps). ``run``: how it runs (:class:`evacgym.training.config.RunSettings`), or its
    fields as flat keywords (``**options``). ``torch_threads``: torch's threads
    (:func:`evacgym.training.config.setup_torch`: default ``$EVACGYM_TORCH_THREADS`` or 1), recorded
    in ``config.json``. Returns ``result.json``."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    import evacgym  # noqa: F401 - registers the envs

    for name, v, lo in (("timesteps", timesteps, 1), ("n_envs", n_envs, 1), ("eval_freq", eval_freq, 0),
                        ("eval_episodes", eval_episodes, 1), ("checkpoint_every", checkpoint_every, 1),
                        ("seed", seed, 0)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    h = default_hyper()
    unknown = set(hyper or {}) - set(h)
    if unknown:
        raise ValueError(f"unknown PPO hyper-parameters {sorted(unknown)}; known: {sorted(h)}")
    h.update(hyper or {})
    out = Path(out)
    rs, _ = RunSettings.resolve(run, options, "train_door_control.train")
    subproc, resume, progress, device, verbose, quiet = rs.subproc, rs.resume, rs.progress, rs.device, rs.verbose, rs.quiet
    out.mkdir(parents=True, exist_ok=True)
    threads = setup_torch(rs.torch_threads)
    if "reading" not in env_kwargs:
        from ..sfm.paper_families import ONE_DOOR
        from ..sfm.readings import task_reading

        env_kwargs = {**env_kwargs, "reading": task_reading(env_kwargs.get("layout", ONE_DOOR.name))}
    probe = gym.make(ENV_ID, **env_kwargs)  # validates the kwargs
    limit = episode_steps(probe)  # the env's own length: the registered step limit must not cut it
    # The env's defaults made explicit, so that config.json rebuilds this env whatever the id's defaults.
    env_kwargs = {**env_kwargs, "dt": probe.unwrapped.dt, "reward": probe.unwrapped.reward_kind}
    probe.close()
    eval_seeds = list(range(EVAL_SEED_BASE, EVAL_SEED_BASE + eval_episodes))

    from .. import ENGINE_VERSION

    config = {"env": env_section(ENV_ID, env_kwargs), "algo": "ppo", "timesteps": timesteps,
              "n_envs": n_envs, "seed": seed, "hyper": h, "eval_freq": eval_freq, "eval_episodes": eval_episodes,
              "eval_seeds": eval_seeds, "train_seeds": f"[0, {EVAL_SEED_BASE})", "checkpoint_every": checkpoint_every,
              "subproc": subproc, "device": device, "torch_threads": threads, "versions": _versions(),
              "engine_version": ENGINE_VERSION,
              "tensorboard": importlib.util.find_spec("tensorboard") is not None}
    ckdir = out / "checkpoints"
    if not resume:
        _clear_training(out)
    prev = resume_point(out) if resume else None
    segments: list = []
    if prev is not None and (out / "config.json").exists():
        old = json.loads((out / "config.json").read_text())
        keys = ("env", "n_envs", "seed", "hyper") + (("engine_version",) if "engine_version" in old else ())
        key = resume_conflict(old, config, keys)
        if key is not None:
            raise ValueError(f"cannot resume {out}: {key} differs from the saved config.json "
                             f"({old.get(key)!r} vs {config[key]!r}); use --fresh or another --out")
        segments = list(old.get("segments") or [])
    # paths relative to the run folder: a folder moved to another machine resumes, and no machine path is kept
    config["resumed_from"] = None if prev is None else {"checkpoint": prev[0].relative_to(out).as_posix(),
                                                        "steps": prev[1]}
    if prev is not None and prev[0].name == "model.zip" and prev[1] >= timesteps:
        # finished: nothing to train or evaluate again, and its config.json stays as it was
        return json.loads((out / "result.json").read_text())
    start = 0 if prev is None else prev[1]
    config["segments"] = [*segments, {"start": start, "versions": config["versions"]}]
    write_json(out / "config.json", config)
    if not quiet:
        print("config:", json.dumps(config, indent=2, default=_json_default), flush=True)
    wall_before = _wall_before(out, prev)

    def make(i: int):
        def f():
            return Monitor(_train_seeds_wrapper(gym.make(ENV_ID, max_episode_steps=limit, **env_kwargs),
                                                seed, index=i, segment=start))
        return f

    vec_cls = SubprocVecEnv if subproc and n_envs > 1 else DummyVecEnv
    venv = vec_cls([make(i) for i in range(n_envs)])
    venv.seed(seed)
    eval_env = DummyVecEnv([lambda: Monitor(HeldOutSeeds(gym.make(ENV_ID, max_episode_steps=limit, **env_kwargs),
                                                         eval_seeds, k=1, option="sim_seed"))])
    if prev is not None:
        model = PPO.load(prev[0], env=venv, device=device)
        # PPO.load reseeds with the run's seed: without this a resumed segment would replay the
        # exploration noise and minibatch order of the run's first steps
        model.set_random_seed(int(np.random.SeedSequence([seed, start]).generate_state(1)[0]))
    else:
        model = PPO("MlpPolicy", venv, n_steps=h["n_steps"], batch_size=min(h["batch_size"], h["n_steps"] * n_envs),
                    n_epochs=h["n_epochs"], learning_rate=h["learning_rate"], gamma=h["gamma"],
                    gae_lambda=h["gae_lambda"], ent_coef=h["ent_coef"],
                    policy_kwargs={"net_arch": dict(pi=list(h["net_arch"]), vf=list(h["net_arch"])),
                                   "log_std_init": h["log_std_init"]}
                    if env_kwargs.get("action_type", "continuous") == "continuous"
                    else {"net_arch": dict(pi=list(h["net_arch"]), vf=list(h["net_arch"]))},
                    seed=seed, device=device, verbose=0)
    segment = f"steps_{model.num_timesteps:09d}"
    formats = ["csv"] + (["tensorboard"] if config["tensorboard"] else []) + (["stdout"] if verbose else [])
    model.set_logger(configure(str(out / "logs" / segment), formats))
    callbacks = [_update_checkpoints(ckdir, checkpoint_every, model.num_timesteps, wall_before)]
    if eval_freq:
        callbacks.append(_held_out_evaluation(EvalCallback, eval_env, eval_freq, eval_episodes, out, start))
    remaining = timesteps - model.num_timesteps
    t0 = time.perf_counter()
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), progress_bar=progress,
                    reset_num_timesteps=False)
    wall = wall_before + time.perf_counter() - t0
    with atomic_path(out / "model.zip", suffix=".zip") as tmp:  # a kill leaves no half model next to a result
        model.save(tmp)
    venv.close()
    eval_env.close()

    trained = evaluate_controller(env_kwargs, ("ppo", {"model": str(out / "model.zip")}), eval_seeds)
    base = evaluate_controller(env_kwargs, ("always-open", {}), eval_seeds)
    # train_wall_s: every segment's training time (to the checkpoint each resumed from), held-out
    # evaluations included, the final evaluation below not
    result = {"algo": "ppo", "timesteps": int(model.num_timesteps), "train_wall_s": wall,
              "heldout": {"seeds": eval_seeds, "ppo": summarize(trained), "always-open": summarize(base),
                          "episodes": trained},
              "model": "model.zip"}  # in the run folder (no machine path in a result)
    write_json(out / "result.json", result)
    return result


def _clear_training(out: Path) -> None:
    """``--fresh``: remove what a rerun would resume from or mistake for this run's results (the
    checkpoints, ``model.zip`` and ``result.json``, the best model and the evaluation history)."""
    import shutil

    for name in ("model.zip", "result.json"):
        (out / name).unlink(missing_ok=True)
    for name in ("checkpoints", "best", "eval"):
        if (out / name).is_dir():
            shutil.rmtree(out / name)


def _wall_before(out: Path, prev: tuple[Path, int] | None) -> float:
    """The training wall time [s] up to the point this run resumes from: the checkpoint's sidecar
    (:func:`_update_checkpoints`) or the finished run's ``result.json``; 0 for a fresh run (and for a
    checkpoint killed before its sidecar was written)."""
    if prev is None:
        return 0.0
    side = out / "result.json" if prev[0].name == "model.zip" else prev[0].with_suffix(".json")
    try:
        data = json.loads(side.read_text())
        return float(data.get("train_wall_s", data.get("wall_s", 0.0)))
    except (OSError, ValueError, TypeError, AttributeError):
        return 0.0


def _held_out_evaluation(eval_cls, eval_env, every: int, episodes: int, out: Path, start: int):
    """SB3's ``EvalCallback`` on the held-out crowds, every ``every`` control steps of the whole
    training (at multiples of ``every``, whichever segment reaches them), its history kept across
    resumes: ``eval/evaluations.npz`` starts from the evaluations before ``start`` (later ones belong
    to steps that are trained again), and the best model is replaced only by a better mean."""
    class HeldOutEvaluation(eval_cls):
        def __init__(self) -> None:
            super().__init__(eval_env, eval_freq=1, n_eval_episodes=episodes, best_model_save_path=str(out / "best"),
                             log_path=str(out / "eval"), deterministic=True, verbose=0)
            self._next = (start // every + 1) * every
            npz = out / "eval" / "evaluations.npz"
            if npz.is_file():
                with np.load(npz) as old:
                    keep = old["timesteps"] <= start
                    self.evaluations_timesteps = old["timesteps"][keep].tolist()
                    self.evaluations_results = old["results"][keep].tolist()
                    self.evaluations_length = old["ep_lengths"][keep].tolist()
                if self.evaluations_results:
                    self.best_mean_reward = float(max(np.mean(r) for r in self.evaluations_results))

        def _on_step(self) -> bool:
            if self.num_timesteps < self._next:
                return True
            while self._next <= self.num_timesteps:
                self._next += every
            return super()._on_step()  # eval_freq = 1: it evaluates now

    return HeldOutEvaluation()


# ------------------------------------------------------------------------------------- CLI
def add_env_arguments(p: argparse.ArgumentParser, prefix: str = "", layouts: bool = False) -> None:
    """The env's options; ``layouts=True``: ``--{prefix}layout`` is a comma-separated list (default both)."""
    from ..sfm.paper_families import ONE_DOOR, TWO_DOOR

    g = p.add_argument_group("environment (DoorControl-v2)")
    if layouts:
        g.add_argument(f"--{prefix}layout", default=f"{ONE_DOOR.name},{TWO_DOOR.name}",
                       help="comma-separated layouts, each compared on its own (default one-door,two-door)")
    else:
        g.add_argument(f"--{prefix}layout", default=ONE_DOOR.name, choices=list(door_layouts()),
                       help="a scene family with sliding doors (default one-door; building: its 3 room doors)")
    g.add_argument(f"--{prefix}d", type=float, default=4.0, help="vestibule width [agent diameters] (4)")
    g.add_argument(f"--{prefix}w", type=float, default=14.0, help="door width when fully open [agent diameters] (14)")
    g.add_argument(f"--{prefix}n-agents", type=int, default=200, help="agents (default 200, the env's and the paper's)")
    g.add_argument(f"--{prefix}vd", type=float, default=6.0, help="desired speed [m/s] (6)")
    g.add_argument(f"--{prefix}dt", type=float, default=None,
                   help="engine step [s] (default: the env's, the engine's DEFAULT_DT)")
    g.add_argument(f"--{prefix}time-limit", type=float, default=60.0, help="simulated time limit [s] (60)")
    g.add_argument(f"--{prefix}action-type", default="continuous", choices=["continuous", "discrete"])
    g.add_argument(f"--{prefix}reward", default="time", choices=list(REWARDS),
                   help="'time': return = -(evacuation time + overlap cost) / time scale (default); "
                        "'evacuated': +1 per agent out (the former reward)")
    g.add_argument(f"--{prefix}time-scale", type=float, default=10.0,
                   help="seconds of evacuation per unit of return, reward 'time' [s] (10)")
    g.add_argument(f"--{prefix}overlap-weight", type=float, default=5.0, help="reward weight of the overlap (5)")
    g.add_argument(f"--{prefix}time-weight", type=float, default=0.0,
                   help="reward penalty per second, reward 'evacuated' only (0)")
    g.add_argument(f"--{prefix}reading", default="auto",
                   help="reading of the paper's unstated choices: 'auto' (default: the paper's reading, "
                        "evacgym.sfm.readings.PAPER_READING, on the paper's layouts; the engine's options on "
                        "others), 'none' (the engine's options), a name (spec, paper-literal, exit-slip) or a "
                        "reading JSON file")


def env_kwargs_from(args: argparse.Namespace, prefix: str = "") -> dict:
    """``DoorControl-v2`` kwargs of the options of :func:`add_env_arguments` (``dt`` only when given;
    ``reading`` always, resolved by :func:`evacgym.sfm.readings.task_reading`, so the kwargs say it)."""
    from ..sfm.readings import task_reading

    dest = prefix.replace("-", "_")
    a = {k[len(dest):]: v for k, v in vars(args).items() if k.startswith(dest)}
    kw = {"layout": a["layout"], "d": a["d"], "w": a["w"], "n_agents": a["n_agents"], "v_d": a["vd"],
          "time_limit": a["time_limit"], "action_type": a["action_type"], "reward": a["reward"],
          "time_scale": a["time_scale"], "overlap_weight": a["overlap_weight"], "time_weight": a["time_weight"],
          "reading": task_reading(a["layout"], a.get("reading", "auto"))}
    if a["dt"] is not None:
        kw["dt"] = a["dt"]
    return kw


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_env_arguments(p)
    t = p.add_argument_group("training")
    t.add_argument("--out", default="runs/door-control", help="output folder (default runs/door-control); reruns resume")
    t.add_argument("--timesteps", type=int, default=2048, help="control steps in total (2048)")
    t.add_argument("--n-envs", type=int, default=2, help="parallel envs (default 2)")
    t.add_argument("--subproc", action="store_true", help="SubprocVecEnv (processes) instead of DummyVecEnv")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--hyper", default="{}", help="JSON of PPO hyper-parameters")
    t.add_argument("--eval-freq", type=int, default=512, help="control steps between held-out evaluations (0 = none)")
    t.add_argument("--eval-episodes", type=int, default=3, help="held-out episodes per evaluation (3)")
    t.add_argument("--checkpoint-every", type=int, default=512, help="control steps between checkpoints (512)")
    t.add_argument("--fresh", action="store_true",
                   help="start again: remove the checkpoints, model, result, best model and evaluations in --out")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--device", default="cpu")
    add_torch_threads_argument(t)
    t.add_argument("--verbose", type=int, default=0)


def run(args: argparse.Namespace) -> int:
    try:
        import stable_baselines3  # noqa: F401
    except ImportError as exc:
        raise ValueError('training needs stable-baselines3: pip install torch==2.13.0 && pip install "evacgym[rl]"') from exc
    res = train(args.out, env_kwargs_from(args), timesteps=args.timesteps, n_envs=args.n_envs, seed=args.seed,
                hyper=_hyper(args.hyper), eval_freq=args.eval_freq, eval_episodes=args.eval_episodes,
                checkpoint_every=args.checkpoint_every, subproc=args.subproc, resume=not args.fresh,
                progress=not args.no_progress, device=args.device, verbose=args.verbose,
                torch_threads=args.torch_threads)

    def f(v, spec=".3f"):
        return "n/a" if v is None else format(v, spec)

    print(f"ppo: {res['timesteps']} control steps ({res['train_wall_s']:.1f} s); held-out seeds "
          f"{res['heldout']['seeds'][0]}..{res['heldout']['seeds'][-1]}:")
    for name in ("ppo", "always-open"):
        s = res["heldout"][name]
        print(f"  {name:<12} J = {f(s['J'])} p/s  t_90 = {f(s['t_e'], '.2f')} s  overlap = {f(s['overlap'], '.4f')} m  "
              f"({s['n_unfinished']} unfinished)")
    print(f"model: {res['model']}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
