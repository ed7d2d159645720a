"""Train PPO or SAC (Stable-Baselines3) on ``evacgym/VestibuleDesign-v1`` (``evacgym train design``).

The env is a contextual bandit: one step per episode picks ``(d, w)`` and runs ``k`` evacuations.
Training envs draw their initial conditions from ``range(seed_pool)`` (the env's own rule); the
periodic evaluation (SB3 ``EvalCallback``) forces *held-out* initial conditions
``EVAL_SEED_BASE, EVAL_SEED_BASE + 1, ...`` through ``reset(options={"seeds": ...})`` (asserted
disjoint from the training pool), deterministic actions.

Output folder (``--out``):

* ``config.json`` — the trainers' one schema (:mod:`evacgym.training.config`): ``{"env": {"id":
  "evacgym/VestibuleDesign-v1", **kwargs}, "algo": ..., "hyper": ..., ...}`` with every argument and
  the versions (also printed at the start); ``gymnasium.make(**config["env"])`` rebuilds the env;
* ``checkpoints/<algo>_<steps>_steps.zip`` (+ the replay buffer for SAC) every ``--checkpoint-every``
  env steps; a rerun with the same ``--out`` *resumes* from the newest checkpoint (``--fresh`` starts
  over) up to ``--timesteps`` in total;
* ``best/best_model.zip`` and ``eval/evaluations.npz`` from the ``EvalCallback``;
* ``logs/<segment>/progress.csv`` and TensorBoard event files there when ``tensorboard`` is installed;
* ``model.zip`` (final) and ``result.json`` (the final deterministic design, its held-out reward and
  measurements; training simulations run in this invocation, ``simulations_run``, and in total over
  all resumed runs, ``simulations_total``, both ``k`` per env step).

Progress bar: SB3's (``progress_bar=True``; needs ``tqdm`` and ``rich``); ``--no-progress`` turns it off.
torch and stable-baselines3 are imported inside functions only.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .config import RunSettings, add_torch_threads_argument, env_section, resume_conflict, setup_torch

__all__ = ["train", "add_arguments", "run", "EVAL_SEED_BASE", "latest_checkpoint", "write_json",
           "HeldOutSeeds"]

#: Held-out initial conditions for evaluation start here (training uses ``range(seed_pool)``).
from .._seeds import EVAL_SEED_BASE  # noqa: E402  (one place for seeds)

ALGOS = ("ppo", "sac")

#: The env this trainer trains on.
ENV_ID = "evacgym/VestibuleDesign-v1"


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write JSON atomically (temporary file in the same folder, then ``os.replace``)."""
    from .._fileio import atomic_write_json

    atomic_write_json(path, obj, indent=2, default=_json_default)  # with the umask's mode, not mkstemp's 0600


def _json_default(o: Any):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.ndarray, tuple, set)):
        return list(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def latest_checkpoint(folder: str | os.PathLike, prefix: str) -> tuple[Path, int] | None:
    """The newest ``<prefix>_<steps>_steps.zip`` in ``folder`` and its step count, or ``None``."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    pat = re.compile(rf"^{re.escape(prefix)}_(\d+)_steps\.zip$")
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := pat.match(p.name))]
    if not found:
        return None
    steps, path = max(found)
    return path, steps


class HeldOutSeeds:
    """Gymnasium wrapper factory: every ``reset`` forces the next ``k`` seeds of a held-out list."""

    def __new__(cls, env, seeds, k: int = 1, option: str = "seeds"):
        import gymnasium as gym

        class _HeldOut(gym.Wrapper):
            def __init__(self, env, seeds, k, option):
                super().__init__(env)
                self.seeds = [int(s) for s in seeds]
                if not self.seeds:
                    raise ValueError("held-out seeds must not be empty")
                self.k = int(k)
                self.option = option
                self._i = 0
                self.used: list[int] = []

            def reset(self, *, seed=None, options=None):
                chunk = [self.seeds[(self._i + j) % len(self.seeds)] for j in range(self.k)]
                self._i += self.k
                self.used += chunk
                opts = dict(options or {})
                opts[self.option] = chunk if self.option == "seeds" else chunk[0]
                return self.env.reset(seed=seed, options=opts)

        return _HeldOut(env, seeds, k, option)


def _versions() -> dict:
    out = {"python": sys.version.split()[0]}
    for mod in ("evacgym", "stable_baselines3", "torch", "gymnasium", "numpy", "numba"):
        try:
            out[mod] = getattr(__import__(mod), "__version__", "?")
        except ImportError:
            out[mod] = None
    return out


def default_hyper(algo: str) -> dict:
    if algo == "ppo":
        return {"n_steps": 16, "batch_size": 16, "n_epochs": 10, "learning_rate": 1e-3, "ent_coef": 0.0,
                "log_std_init": -0.5, "net_arch": [32, 32]}
    return {"learning_starts": 16, "gradient_steps": 4, "batch_size": 64, "learning_rate": 3e-3,
            "net_arch": [64, 64], "buffer_size": 100_000}


def _make_model(algo: str, venv, hyper: dict, seed: int, logdir: Path | None, device: str):
    from stable_baselines3 import PPO, SAC

    h = hyper
    if algo == "ppo":
        return PPO("MlpPolicy", venv, n_steps=h["n_steps"], batch_size=min(h["batch_size"], h["n_steps"] * venv.num_envs),
                   n_epochs=h["n_epochs"], learning_rate=h["learning_rate"], gamma=0.0, gae_lambda=1.0,
                   ent_coef=h["ent_coef"],
                   policy_kwargs={"net_arch": dict(pi=list(h["net_arch"]), vf=list(h["net_arch"])),
                                  "log_std_init": h["log_std_init"]},
                   seed=seed, device=device, verbose=0)
    return SAC("MlpPolicy", venv, learning_starts=h["learning_starts"], gradient_steps=h["gradient_steps"],
               batch_size=h["batch_size"], learning_rate=h["learning_rate"], gamma=0.0, train_freq=1,
               buffer_size=h["buffer_size"], policy_kwargs={"net_arch": list(h["net_arch"])}, seed=seed,
               device=device, verbose=0)


def train(
    out: str | os.PathLike,
    env_kwargs: dict,
    *,
    algo: str = "sac",
    timesteps: int = 200,
    n_envs: int = 2,
    seed: int = 0,
    hyper: dict | None = None,
    eval_freq: int = 50,
    eval_episodes: int = 3,
    checkpoint_every: int = 50,
    run: RunSettings | None = None,
    **options: Any,
) -> dict:
    """Train ``algo`` on ``VestibuleDesign-v1(**env_kwargs)`` for ``timesteps`` env steps in total
    (each one design evaluated on ``k`` seeds); see the module doc for the output. Returns ``result.json``.
    ``env_kwargs`` without ``reading`` train under the paper's reading (the id's default).
    ``run``: how it runs (:class:`evacgym.training.config.RunSettings`: ``progress``, ``device``,
    ``verbose``, ``quiet``, ``torch_threads``, ``subproc``, ``resume``), or those as flat keywords
    (``**options``). ``torch_threads``: torch's threads (:func:`evacgym.training.config.setup_torch`:
    default ``$EVACGYM_TORCH_THREADS`` or 1), recorded in ``config.json``."""
    import gymnasium as gym
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    import evacgym  # noqa: F401 - registers the envs

    rs, _ = RunSettings.resolve(run, options, "train_design.train")
    subproc, resume, progress, device, verbose, quiet = rs.subproc, rs.resume, rs.progress, rs.device, rs.verbose, rs.quiet
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
    for name, v, lo in (("timesteps", timesteps, 1), ("n_envs", n_envs, 1), ("eval_freq", eval_freq, 0),
                        ("eval_episodes", eval_episodes, 1), ("checkpoint_every", checkpoint_every, 1),
                        ("seed", seed, 0)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    h = default_hyper(algo)
    unknown = set(hyper or {}) - set(h)
    if unknown:
        raise ValueError(f"unknown {algo} hyper-parameters {sorted(unknown)}; known: {sorted(h)}")
    h.update(hyper or {})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    threads = setup_torch(rs.torch_threads)

    probe = gym.make(ENV_ID, **env_kwargs).unwrapped  # validates the kwargs
    k, pool = probe.k, probe.seed_pool
    # the env's defaults made explicit (its step, the id's reading), so that config.json says them
    env_kwargs = {**env_kwargs, "dt": probe.dt, "reading": probe.reading}
    probe.close()
    if pool is None or pool > EVAL_SEED_BASE:
        raise ValueError(f"seed_pool must be an integer <= {EVAL_SEED_BASE} so that evaluation seeds are held out, "
                         f"got {pool!r}")
    eval_seeds = list(range(EVAL_SEED_BASE, EVAL_SEED_BASE + eval_episodes * k))
    assert not set(eval_seeds) & set(range(pool)), "evaluation seeds overlap the training pool"

    config = {"env": env_section(ENV_ID, env_kwargs), "algo": algo, "timesteps": timesteps,
              "n_envs": n_envs, "seed": seed, "hyper": h, "eval_freq": eval_freq, "eval_episodes": eval_episodes,
              "eval_seeds": eval_seeds, "train_seed_pool": pool, "checkpoint_every": checkpoint_every,
              "subproc": subproc, "device": device, "torch_threads": threads, "versions": _versions(),
              "tensorboard": importlib.util.find_spec("tensorboard") is not None}
    ckdir = out / "checkpoints"
    prev = latest_checkpoint(ckdir, algo) if resume else None
    if prev is not None and (out / "config.json").exists():
        old = json.loads((out / "config.json").read_text())
        key = resume_conflict(old, config, ("algo", "env", "n_envs", "seed", "hyper"))
        if key is not None:
            raise ValueError(f"cannot resume {out}: {key} differs from the saved config.json "
                             f"({old.get(key)!r} vs {config[key]!r}); use --fresh or another --out")
    config["resumed_from"] = None if prev is None else {"checkpoint": str(prev[0]), "steps": prev[1]}
    write_json(out / "config.json", config)
    if not quiet:
        print("config:", json.dumps(config, indent=2, default=_json_default), flush=True)

    vec_cls = SubprocVecEnv if subproc and n_envs > 1 else DummyVecEnv
    venv = make_vec_env(ENV_ID, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs,
                        vec_env_cls=vec_cls)
    eval_env = DummyVecEnv([lambda: Monitor(HeldOutSeeds(gym.make(ENV_ID, **env_kwargs),
                                                         eval_seeds, k=k))])
    Algo = PPO if algo == "ppo" else SAC
    if prev is not None:
        model = Algo.load(prev[0], env=venv, device=device)
        rb = ckdir / f"{algo}_replay_buffer_{prev[1]}_steps.pkl"
        if algo == "sac" and rb.exists():
            model.load_replay_buffer(rb)
    else:
        model = _make_model(algo, venv, h, seed, None, device)
    segment = f"steps_{model.num_timesteps:09d}"
    formats = ["csv"] + (["tensorboard"] if config["tensorboard"] else []) + (["stdout"] if verbose else [])
    model.set_logger(configure(str(out / "logs" / segment), formats))
    callbacks = [CheckpointCallback(save_freq=max(1, checkpoint_every // n_envs), save_path=str(ckdir),
                                    name_prefix=algo, save_replay_buffer=(algo == "sac"))]
    if eval_freq:
        callbacks.append(EvalCallback(eval_env, eval_freq=max(1, eval_freq // n_envs), n_eval_episodes=eval_episodes,
                                      best_model_save_path=str(out / "best"), log_path=str(out / "eval"),
                                      deterministic=True, verbose=0))
    start_steps = int(model.num_timesteps)
    remaining = timesteps - model.num_timesteps
    t0 = time.perf_counter()
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), progress_bar=progress,
                    reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    model.save(out / "model")
    venv.close()
    eval_env.close()

    # The final deterministic design, measured on the held-out seeds.
    env = gym.make(ENV_ID, **env_kwargs).unwrapped
    obs, _ = env.reset(seed=0, options={"seeds": eval_seeds})
    action, _ = model.predict(obs, deterministic=True)
    _, reward, _, _, info = env.step(action)
    env.close()
    d, w = info["d"], info["w"]
    steps = int(model.num_timesteps)
    result = {"algo": algo, "timesteps": steps, "timesteps_run": steps - start_steps,
              "resumed_from_steps": start_steps, "simulations_run": (steps - start_steps) * k,
              "simulations_total": steps * k, "simulations": steps * k,
              "train_wall_s": wall, "design": {"d": d, "w": w}, "action": np.asarray(action).tolist(),
              "heldout": {"seeds": eval_seeds, "reward": reward, "flow": info["flow"],
                          "mean_overlap": info["mean_overlap"], "reference_flow": info["reference"]["flow"],
                          "finished": info["finished"]},
              "model": str(out / "model.zip")}
    write_json(out / "result.json", result)
    return result


# ------------------------------------------------------------------------------------- CLI
def add_env_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("environment (VestibuleDesign-v1)")
    from ..sfm.paper_families import ONE_DOOR, TWO_DOOR

    g.add_argument("--layout", default=ONE_DOOR.name, choices=[ONE_DOOR.name, TWO_DOOR.name])
    g.add_argument("--n-agents", type=int, default=60, help="agents (default 60; the paper: 200)")
    g.add_argument("--vd", type=float, default=6.0, help="desired speed [m/s] (default 6)")
    g.add_argument("--dt", type=float, default=None, help="engine step [s] (default: the env's, the engine's DEFAULT_DT)")
    g.add_argument("--time-limit", type=float, default=60.0, help="simulated time limit per run [s] (default 60)")
    g.add_argument("--k", type=int, default=1, help="initial conditions per design evaluation (default 1)")
    g.add_argument("--seed-pool", type=int, default=30, help="training initial conditions: range(seed_pool) (30)")
    g.add_argument("--overlap-weight", type=float, default=0.5, help="reward weight of the overlap penalty (0.5)")
    g.add_argument("--flow-weight", type=float, default=1.0, help="reward weight of the flow gain (1)")
    g.add_argument("--reading", default="auto",
                   help="reading of the paper's unstated choices: 'auto' (default: the paper's reading, "
                        "evacgym.sfm.readings.PAPER_READING), 'none' (the engine's options), a name (spec, "
                        "paper-literal, exit-slip) or a reading JSON file")


def env_kwargs_from(args: argparse.Namespace) -> dict:
    """``VestibuleDesign-v1`` kwargs of the CLI options (``dt`` only when given; ``reading`` always,
    resolved by :func:`evacgym.sfm.readings.task_reading`)."""
    from ..sfm.readings import task_reading

    kw = {"layout": args.layout, "n_agents": args.n_agents, "v_d": args.vd,
          "time_limit": args.time_limit, "k": args.k, "seed_pool": args.seed_pool,
          "overlap_weight": args.overlap_weight, "flow_weight": args.flow_weight,
          "reading": task_reading(args.layout, getattr(args, "reading", "auto"))}
    if args.dt is not None:
        kw["dt"] = args.dt
    return kw


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_env_arguments(p)
    t = p.add_argument_group("training")
    t.add_argument("--algo", default="sac", choices=ALGOS, help="SB3 algorithm (default sac)")
    t.add_argument("--out", default="runs/design", help="output folder (default runs/design); reruns resume")
    t.add_argument("--timesteps", type=int, default=200, help="env steps = design evaluations in total (200)")
    t.add_argument("--n-envs", type=int, default=2, help="parallel envs (default 2)")
    t.add_argument("--subproc", action="store_true", help="SubprocVecEnv (processes) instead of DummyVecEnv")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--hyper", default="{}", help='JSON of algorithm hyper-parameters, e.g. \'{"learning_rate": 1e-3}\'')
    t.add_argument("--eval-freq", type=int, default=50, help="env steps between held-out evaluations (0 = none)")
    t.add_argument("--eval-episodes", type=int, default=3, help="held-out episodes per evaluation (3)")
    t.add_argument("--checkpoint-every", type=int, default=50, help="env steps between checkpoints (50)")
    t.add_argument("--fresh", action="store_true", help="ignore existing checkpoints in --out")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--device", default="cpu")
    add_torch_threads_argument(t)
    t.add_argument("--verbose", type=int, default=0)


def _hyper(text: str) -> dict:
    try:
        h = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--hyper must be a JSON object, got {text!r}: {exc}") from None
    if not isinstance(h, dict):
        raise ValueError(f"--hyper must be a JSON object, got {text!r}")
    return h


def run(args: argparse.Namespace) -> int:
    try:
        import stable_baselines3  # noqa: F401
    except ImportError as exc:
        raise ValueError('training needs stable-baselines3: pip install torch==2.13.0 && pip install "evacgym[rl]"') from exc
    res = train(args.out, env_kwargs_from(args), algo=args.algo, timesteps=args.timesteps, n_envs=args.n_envs,
                seed=args.seed, hyper=_hyper(args.hyper), eval_freq=args.eval_freq, eval_episodes=args.eval_episodes,
                checkpoint_every=args.checkpoint_every, subproc=args.subproc, resume=not args.fresh,
                progress=not args.no_progress, device=args.device, verbose=args.verbose,
                torch_threads=args.torch_threads)
    h = res["heldout"]
    resumed = f", resumed at {res['resumed_from_steps']}" if res["resumed_from_steps"] else ""
    print(f"{res['algo']}: {res['timesteps_run']} env steps and {res['simulations_run']} training simulations in this "
          f"run ({res['train_wall_s']:.1f} s{resumed}); {res['timesteps']} env steps and {res['simulations_total']} "
          f"simulations in total; "
          f"design d = {res['design']['d']:.3f}, w = {res['design']['w']:.3f}; held-out reward {h['reward']:+.3f}, "
          f"J = {h['flow']:.3f} p/s (no vestibule {h['reference_flow']:.3f}), overlap {h['mean_overlap']:.4f} m")
    print(f"model: {res['model']}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
