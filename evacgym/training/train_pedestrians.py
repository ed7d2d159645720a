"""Parameter-shared PPO (Stable-Baselines3) for the pedestrians env (``evacgym train pedestrians``).

Every pedestrian of ``n_envs`` copies of :class:`~evacgym.envs.pedestrians.PedestrianEvacuationEnv`
is one slot of an SB3 ``VecEnv`` (:func:`make_vec_env`), and one policy network acts for all of
them (parameter sharing). Our adapter, not SuperSuit, handles pedestrians that leave:

* a pedestrian that evacuates ends *its own* episode at once (``done`` with
  ``infos[i]["terminal_observation"]``, ``TimeLimit.truncated = False``); one that is cut off by
  the time cap or the ``evac_fraction`` stop is truncated (``TimeLimit.truncated = True``, so SB3
  bootstraps from its last observation);
* from then until its env copy's episode ends, the slot is *dead*: zero observation, zero
  reward, ``done`` at every step (each a one-step episode worth 0, so the value of the dead state
  is learnt as 0 and nothing leaks into the live pedestrians' returns; the env ignores its
  actions); ``infos[i]["dead"] = True``;
* when every pedestrian of a copy has left, the copy is reset (next seed) and all its slots
  start new episodes.

SuperSuit's ``black_death_v3`` instead keeps dead agents as zeros *inside* the live episode until
all are done, so a pedestrian's return runs on through the padding; this adapter avoids that.

Training seeds are ``seed + e + n_envs * j`` for copy ``e``'s ``j``-th episode; the evaluation
uses held-out seeds from :data:`EVAL_SEED_BASE` on, against :func:`evacgym.agents.sfm_policy`,
measuring the paper's flow ``J`` (90 % out) and mean overlap.

Output (``--out``): ``config.json`` (the trainers' one schema, :mod:`evacgym.training.config`:
``{"env": {"id": "evacgym/Pedestrians-v0", **kwargs}, "algo": "ppo", "hyper": ..., ...}``; the env is
rebuilt with ``evacgym.envs.pedestrians.parallel_env(**kwargs)``, the section without ``id``, or
:func:`evacgym.training.config.make_env`), ``model_initial.zip``, ``model.zip``,
``checkpoints/ppo_pedestrians_<transitions>_steps.zip`` (every ``--checkpoint-every``
transitions and always at the end), ``progress.csv`` and ``eval.json``.

torch and stable-baselines3 are imported inside the functions that need them
(``pip install torch==2.13.0 && pip install stable-baselines3 rich``).
"""

from __future__ import annotations

import argparse
import functools
import math
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .config import RunSettings, add_torch_threads_argument, env_section, setup_torch
from .train_design import _versions, write_json

__all__ = ["make_vec_env", "train", "evaluate", "compare", "add_arguments", "run", "EVAL_SEED_BASE", "ENV_ID",
           "CHECKPOINT_PREFIX"]

#: Evaluation seeds start here; training seeds stay below it.
from .._seeds import EVAL_SEED_BASE  # noqa: E402  (one place for seeds)
#: The PettingZoo id of the env (config.json's ``env.id``); rebuilt by ``evacgym.envs.pedestrians.parallel_env``.
ENV_ID = "evacgym/Pedestrians-v0"
#: Checkpoints are ``OUT/checkpoints/<CHECKPOINT_PREFIX>_<transitions>_steps.zip``.
CHECKPOINT_PREFIX = "ppo_pedestrians"


# ------------------------------------------------------------------------------------ VecEnv
@functools.cache
def _vec_env_class():
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    from ..envs.pedestrians import PedestrianEvacuationEnv

    class PedestrianVecEnv(VecEnv):
        """SB3 ``VecEnv`` with one slot per pedestrian of ``n_envs`` env copies (see module doc)."""

        def __init__(self, n_envs: int = 1, seed: int = 0, **env_kwargs: Any) -> None:
            if isinstance(n_envs, bool) or not isinstance(n_envs, int) or not 1 <= n_envs <= 256:
                raise ValueError(f"n_envs must be an integer in [1, 256], got {n_envs!r}")
            self.envs = [PedestrianEvacuationEnv(**env_kwargs) for _ in range(n_envs)]
            e0 = self.envs[0]
            self.n_copies = n_envs
            self.n_agents = e0.n_agents
            self.base_seed = int(seed)
            self._episode = [0] * n_envs
            self.seeds_used: list[int] = []
            super().__init__(n_envs * e0.n_agents, e0.observation_space(e0.possible_agents[0]),
                             e0.action_space(e0.possible_agents[0]))
            self._obs = np.zeros((self.num_envs,) + self.observation_space.shape, dtype=np.float32)
            self._alive = np.zeros(self.num_envs, dtype=np.bool_)
            self._ret = np.zeros(self.num_envs)
            self._len = np.zeros(self.num_envs, dtype=np.int64)
            self._t0 = time.perf_counter()
            self._actions: np.ndarray | None = None
            self.dead_transitions = 0
            self.transitions = 0
            self.simulation_errors = 0

        # -- helpers
        def _reset_copy(self, e: int) -> None:
            s = self.base_seed + e + self.n_copies * self._episode[e]
            if s >= EVAL_SEED_BASE:
                raise RuntimeError("training seeds ran into the evaluation seeds; lower --seed")
            self._episode[e] += 1
            self.seeds_used.append(s)
            env = self.envs[e]
            obs, _ = env.reset(seed=s)
            sl = slice(e * self.n_agents, (e + 1) * self.n_agents)
            self._obs[sl] = 0.0
            self._alive[sl] = False
            for a, o in obs.items():
                i = e * self.n_agents + env._index[a]
                self._obs[i] = o
                self._alive[i] = True
            self._ret[sl] = 0.0
            self._len[sl] = 0

        def reset(self):
            for e in range(self.n_copies):
                self._reset_copy(e)
            return self._obs.copy()

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = np.asarray(actions)

        def step_wait(self):
            from ..sfm import SimulationError

            n = self.n_agents
            rew = np.zeros(self.num_envs, dtype=np.float32)
            dones = np.zeros(self.num_envs, dtype=np.bool_)
            infos: list[dict] = [{} for _ in range(self.num_envs)]
            was_alive = self._alive.copy()
            for e, env in enumerate(self.envs):
                base = e * n
                names = env.agents
                acts = {a: self._actions[base + env._index[a]] for a in names}
                try:
                    obs, r, te, tr, _ = env.step(acts)
                except SimulationError:
                    # The engine left the physical regime (possible with odd actions): end the
                    # copy's episode for everyone still inside, without bootstrapping.
                    self.simulation_errors += 1
                    obs = {a: self._obs[base + env._index[a]] for a in names}
                    r = dict.fromkeys(names, 0.0)
                    te = dict.fromkeys(names, True)
                    tr = dict.fromkeys(names, False)
                    env.agents = []
                for a in names:
                    i = base + env._index[a]
                    rew[i] = r[a]
                    self._ret[i] += r[a]
                    self._len[i] += 1
                    if te[a] or tr[a]:
                        dones[i] = True
                        infos[i] = {
                            "terminal_observation": obs[a],
                            "TimeLimit.truncated": bool(tr[a] and not te[a]),
                            "episode": {"r": float(self._ret[i]), "l": int(self._len[i]),
                                        "t": round(time.perf_counter() - self._t0, 6)},
                        }
                        self._alive[i] = False
                        self._obs[i] = 0.0
                    else:
                        self._obs[i] = obs[a]
                if not env.agents:
                    self._reset_copy(e)
            dead = ~was_alive  # a departed pedestrian's slot: zeros, not done (its episode already ended)
            for i in np.flatnonzero(dead):
                infos[i] = {"dead": True}
            self.dead_transitions += int(dead.sum())
            self.transitions += self.num_envs
            return self._obs.copy(), rew, dones, infos

        def close(self) -> None:
            for env in self.envs:
                env.close()

        # -- attribute access per slot (mapped to the env copy of each slot)
        def _copies(self, indices) -> list[int]:
            if indices is None:
                slots = range(self.num_envs)
            elif isinstance(indices, int):
                slots = [indices]
            else:
                slots = indices
            return [int(s) // self.n_agents for s in slots]

        def get_attr(self, attr_name, indices=None):
            return [getattr(self.envs[e], attr_name) for e in self._copies(indices)]

        def set_attr(self, attr_name, value, indices=None) -> None:
            for e in set(self._copies(indices)):
                setattr(self.envs[e], attr_name, value)

        def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
            return [getattr(self.envs[e], method_name)(*method_args, **method_kwargs) for e in self._copies(indices)]

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False for _ in self._copies(indices)]

        def seed(self, seed: int | None = None):
            if seed is not None:
                self.base_seed = int(seed)
                self._episode = [0] * self.n_copies
            return [None] * self.num_envs

    return PedestrianVecEnv


def make_vec_env(n_envs: int = 1, seed: int = 0, **env_kwargs: Any):
    """An SB3 ``VecEnv`` over ``n_envs`` pedestrians envs: ``num_envs = n_envs * n_agents`` slots.

    ``env_kwargs`` go to :class:`~evacgym.envs.pedestrians.PedestrianEvacuationEnv`.
    """
    return _vec_env_class()(n_envs=n_envs, seed=seed, **env_kwargs)


# -------------------------------------------------------------------------------- evaluation
def evaluate(act: Callable[[np.ndarray], np.ndarray], env_kwargs: dict, seeds: list[int]) -> dict:
    """Play ``act`` (a batch of observations ``(M, obs_dim)`` -> a batch of actions) on each seed.

    The env runs until 90 % of the agents left (or its ``max_cycles``). Returns per-seed rows
    (``seed, flow, mean_overlap, evacuated, time, mean_return``) and their means: ``J`` [p/s]
    (``None`` if some run did not reach 90 %) and ``overlap`` [m].
    """
    from ..envs.pedestrians import PedestrianEvacuationEnv

    kw = dict(env_kwargs)
    kw["evac_fraction"] = min(kw.get("evac_fraction", 1.0), 0.9)
    env = PedestrianEvacuationEnv(**kw)
    rows = []
    for s in seeds:
        obs, _ = env.reset(seed=int(s))
        ret = 0.0
        while env.agents:
            names = list(obs)
            batch = np.stack([obs[a] for a in names]) if names else np.zeros((0, env.obs_dim), np.float32)
            acts = act(batch)
            obs, r, _, _, _ = env.step({a: acts[k] for k, a in enumerate(names)})
            ret += sum(r.values())
            obs = {a: obs[a] for a in env.agents}
        st = env.episode_stats()
        rows.append({"seed": int(s), "flow": st["flow"], "mean_overlap": st["mean_overlap"],
                     "evacuated": st["evacuated"], "time": st["time"], "mean_return": ret / env.n_agents})
    env.close()
    flows = [r["flow"] for r in rows]
    over = [r["mean_overlap"] for r in rows if r["mean_overlap"] is not None]
    ok = all(f is not None for f in flows)
    return {
        "J": float(np.mean(flows)) if ok else None,
        "J_std": float(np.std(flows)) if ok else None,
        "overlap": float(np.mean(over)) if over else None,
        "overlap_std": float(np.std(over)) if over else None,
        "mean_return": float(np.mean([r["mean_return"] for r in rows])),
        "runs": rows,
    }


def compare(model: Any, env_kwargs: dict, seeds: list[int], initial: Any = None) -> dict:
    """``evaluate`` the trained ``model`` (deterministic actions), :func:`sfm_policy` and, if
    given, the ``initial`` (untrained) model on ``seeds``."""
    from ..agents.sfm_policy import sfm_policy
    from ..envs.pedestrians import PedestrianEvacuationEnv

    probe = PedestrianEvacuationEnv(**{**env_kwargs, "n_agents": 1})
    out = {"seeds": [int(s) for s in seeds]}
    out["trained"] = evaluate(lambda b: model.predict(b, deterministic=True)[0], env_kwargs, seeds)
    out["sfm_policy"] = evaluate(lambda b: sfm_policy(b, probe), env_kwargs, seeds)
    if initial is not None:
        out["initial"] = evaluate(lambda b: initial.predict(b, deterministic=True)[0], env_kwargs, seeds)
    return out


# ---------------------------------------------------------------------------------- training
def _env_kwargs(args: argparse.Namespace) -> dict:
    kw = {
        "layout": args.layout, "d": args.d, "w": args.w, "v_d": args.vd, "n_agents": args.n_agents,
        "control_dt": args.control_dt, "max_cycles": args.max_cycles, "evac_fraction": args.evac_fraction,
        "action_type": args.action_type, "heading": args.heading,
        "evac_bonus": args.evac_bonus, "time_penalty": args.time_penalty, "overlap_penalty": args.overlap_penalty,
    }
    if args.dt is not None:
        kw["dt"] = args.dt
    return kw


#: PPO's hyper-parameters of :func:`train` and their defaults (``hyper=`` or flat keywords).
PPO_HYPER: dict[str, float] = {"n_steps": 64, "batch_size": 1024, "n_epochs": 5, "learning_rate": 3e-4,
                               "gamma": 0.99, "ent_coef": 0.0}


def train(
    out: str | Path,
    env_kwargs: dict,
    *,
    timesteps: int = 20_000,
    n_envs: int = 1,
    seed: int = 0,
    hyper: dict | None = None,
    init_sfm: bool = True,
    checkpoint_every: int = 5_000,
    eval_seeds: int = 5,
    run: RunSettings | None = None,
    **options: Any,
) -> dict:
    """Train parameter-shared PPO; write ``model.zip`` (and ``model_initial.zip``, the untrained
    policy), ``checkpoints/`` (SB3 checkpoints every ``checkpoint_every`` transitions and one at the
    end), ``progress.csv``, ``config.json`` and ``eval.json`` (trained vs ``sfm_policy`` vs the
    initial policy, on held-out seeds) under ``out``.

    ``timesteps`` counts pedestrian-transitions (slots × steps, dead slots included).
    ``init_sfm`` (continuous actions) starts the policy's mean at the engine's action (heading 0,
    full speed) with a small spread, so PPO improves on the baseline rather than a random walk.
    ``hyper``: PPO's hyper-parameters (:data:`PPO_HYPER`: ``n_steps``, ``batch_size``, ``n_epochs``,
    ``learning_rate``, ``gamma``, ``ent_coef``), also accepted as flat keywords.
    ``run``: how it runs (:class:`evacgym.training.config.RunSettings`: ``progress``, ``device``,
    ``verbose``, ``torch_threads``), or those as flat keywords (``**options``).
    ``torch_threads``: torch's threads (:func:`evacgym.training.config.setup_torch`: default
    ``$EVACGYM_TORCH_THREADS`` or 1), recorded in ``config.json``.
    Returns the summary written to ``eval.json``.
    """
    rs, flat_hyper = RunSettings.resolve(run, options, "train_pedestrians.train", allowed=PPO_HYPER)
    if hyper and flat_hyper:
        raise ValueError("train_pedestrians.train: give the PPO hyper-parameters in hyper= or as keywords, not both")
    unknown = sorted(set(hyper or {}) - set(PPO_HYPER))
    if unknown:
        raise ValueError(f"unknown PPO hyper-parameters {unknown}; known: {sorted(PPO_HYPER)}")
    h = {**PPO_HYPER, **(hyper or {}), **flat_hyper}
    n_steps, batch_size, n_epochs = h["n_steps"], h["batch_size"], h["n_epochs"]
    learning_rate, gamma, ent_coef = h["learning_rate"], h["gamma"], h["ent_coef"]
    if rs.subproc or not rs.resume or rs.quiet:
        raise ValueError("train_pedestrians.train: subproc, resume=False and quiet do not apply to this trainer")
    progress, device, verbose = rs.progress, rs.device, rs.verbose
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.logger import configure

    if isinstance(timesteps, bool) or not isinstance(timesteps, int) or timesteps < 1:
        raise ValueError(f"timesteps must be an integer >= 1, got {timesteps!r}")
    if not isinstance(eval_seeds, int) or not 0 <= eval_seeds <= 1000:
        raise ValueError(f"eval_seeds must be an integer in [0, 1000], got {eval_seeds!r}")
    if isinstance(checkpoint_every, bool) or not isinstance(checkpoint_every, int) or checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be an integer >= 1 transitions, got {checkpoint_every!r}")
    from ..envs.pedestrians import PedestrianEvacuationEnv

    probe = PedestrianEvacuationEnv(**env_kwargs)  # validates the kwargs
    env_kwargs = {**env_kwargs, "dt": probe.dt}  # the env's step (its default when none was given)
    probe.close()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    threads = setup_torch(rs.torch_threads)
    venv = make_vec_env(n_envs=n_envs, seed=seed, **env_kwargs)
    continuous = env_kwargs.get("action_type", "continuous") == "continuous"
    policy_kwargs: dict = {"net_arch": dict(pi=[64, 64], vf=[64, 64])}
    if continuous and init_sfm:
        policy_kwargs["log_std_init"] = -1.0
    batch = min(batch_size, n_steps * venv.num_envs)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=batch, n_epochs=n_epochs,
                learning_rate=learning_rate, gamma=gamma, gae_lambda=0.95, ent_coef=ent_coef,
                policy_kwargs=policy_kwargs, seed=seed, device=device, verbose=verbose)
    if continuous and init_sfm:
        with torch.no_grad():
            net = model.policy.action_net
            net.weight.mul_(0.01)
            net.bias.copy_(torch.tensor([0.0, 1.0]))
    model.set_logger(configure(str(out), ["csv"] + (["stdout"] if verbose else [])))
    ckdir = out / "checkpoints"
    ckdir.mkdir(exist_ok=True)
    ckpt = CheckpointCallback(save_freq=max(1, checkpoint_every // venv.num_envs), save_path=str(ckdir),
                              name_prefix=CHECKPOINT_PREFIX)
    config = {"env": env_section(ENV_ID, env_kwargs), "algo": "ppo",
              "hyper": {"n_steps": n_steps, "batch_size": batch, "n_epochs": n_epochs, "learning_rate": learning_rate,
                        "gamma": gamma, "ent_coef": ent_coef, "init_sfm": init_sfm},
              "timesteps": timesteps, "n_envs": n_envs, "seed": seed, "slots": venv.num_envs,
              "checkpoint_every": checkpoint_every, "eval_seeds": eval_seeds, "device": device,
              "torch_threads": threads, "versions": _versions()}
    write_json(out / "config.json", config)
    model.save(out / "model_initial")
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=ckpt, progress_bar=progress)
    wall = time.perf_counter() - t0
    model.save(out / "model")
    model.save(ckdir / f"{CHECKPOINT_PREFIX}_{model.num_timesteps}_steps")  # the end, whatever checkpoint_every
    summary = {
        "config": config,
        "train_wall_s": wall,
        "transitions": venv.transitions,
        "live_transitions": venv.transitions - venv.dead_transitions,
        "dead_fraction": venv.dead_transitions / max(venv.transitions, 1),
        "episodes_per_copy": venv._episode,
        "training_seeds": sorted(set(venv.seeds_used)),
        "simulation_errors": venv.simulation_errors,
    }
    venv.close()
    if eval_seeds:
        seeds = list(range(EVAL_SEED_BASE, EVAL_SEED_BASE + eval_seeds))
        initial = PPO.load(out / "model_initial", device=device)
        summary["evaluation"] = compare(model, env_kwargs, seeds, initial=initial)
    write_json(out / "eval.json", summary)
    return summary


# ------------------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("scene")
    from ..sfm.paper_families import BARE_ROOM, PAPER_FAMILIES

    g.add_argument("--layout", default=BARE_ROOM.name, choices=[f.name for f in PAPER_FAMILIES])
    g.add_argument("--d", type=float, default=None, help="vestibule width [agent diameters]")
    g.add_argument("--w", type=float, default=None, help="vestibule door width [agent diameters]")
    g.add_argument("--vd", type=float, default=6.0, help="desired speed [m/s] (default 6)")
    g.add_argument("--n-agents", type=int, default=40, help="pedestrians per env (default 40)")
    g.add_argument("--dt", type=float, default=None,
                   help="engine step [s] (default: the env's, the engine's DEFAULT_DT divided to fit --control-dt)")
    g.add_argument("--control-dt", type=float, default=0.1, help="control interval [s] (default 0.1)")
    g.add_argument("--max-cycles", type=int, default=600, help="control intervals per episode (default 600)")
    g.add_argument("--evac-fraction", type=float, default=0.9, help="episode ends when this fraction left (0.9)")
    g.add_argument("--action-type", default="continuous", choices=["continuous", "discrete"])
    g.add_argument("--heading", default="relative", choices=["relative", "absolute"])
    g.add_argument("--evac-bonus", type=float, default=1.0)
    g.add_argument("--time-penalty", type=float, default=0.1, help="per second inside")
    g.add_argument("--overlap-penalty", type=float, default=1.0, help="per metre of overlap per second")
    t = p.add_argument_group("training")
    t.add_argument("--out", default="runs/pedestrians", help="output folder (default runs/pedestrians)")
    t.add_argument("--timesteps", type=int, default=20_000, help="pedestrian-transitions (default 20000)")
    t.add_argument("--n-envs", type=int, default=1, help="env copies (default 1)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--n-steps", type=int, default=64, help="PPO rollout length per slot (default 64)")
    t.add_argument("--batch-size", type=int, default=1024)
    t.add_argument("--n-epochs", type=int, default=5)
    t.add_argument("--lr", type=float, default=3e-4)
    t.add_argument("--gamma", type=float, default=0.99)
    t.add_argument("--ent-coef", type=float, default=0.0)
    t.add_argument("--no-init-sfm", action="store_true", help="start from a zero-mean policy instead of the engine's action")
    t.add_argument("--checkpoint-every", type=int, default=5_000,
                   help="transitions between checkpoints in OUT/checkpoints (5000; one is always saved at the end)")
    t.add_argument("--eval-seeds", type=int, default=5, help="held-out evaluation seeds (default 5; 0 = none)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--device", default="cpu")
    add_torch_threads_argument(t)
    t.add_argument("--verbose", type=int, default=0)


def run(args: argparse.Namespace) -> int:
    try:
        import stable_baselines3  # noqa: F401
    except ImportError as exc:
        raise ValueError('training needs stable-baselines3: pip install torch==2.13.0 && pip install "evacgym[rl]"') from exc
    summary = train(
        args.out, _env_kwargs(args), timesteps=args.timesteps, n_envs=args.n_envs, seed=args.seed,
        n_steps=args.n_steps, batch_size=args.batch_size, n_epochs=args.n_epochs, learning_rate=args.lr,
        gamma=args.gamma, ent_coef=args.ent_coef, init_sfm=not args.no_init_sfm,
        checkpoint_every=args.checkpoint_every, eval_seeds=args.eval_seeds, progress=not args.no_progress,
        device=args.device, verbose=args.verbose, torch_threads=args.torch_threads,
    )
    print(f"model: {Path(args.out) / 'model.zip'}  ({summary['transitions']} transitions, "
          f"{summary['train_wall_s']:.1f} s, dead fraction {summary['dead_fraction']:.2f})")
    ev = summary.get("evaluation")
    if ev:
        def fmt(v):
            return "n/a" if v is None else f"{v:.4g}"

        print(f"held-out seeds {ev['seeds'][0]}..{ev['seeds'][-1]}:")
        print(f"  {'policy':<12} {'J [p/s]':>10} {'overlap [m]':>12} {'return':>9}")
        for name in ("trained", "sfm_policy", "initial"):
            if name not in ev:
                continue
            r = ev[name]
            print(f"  {name:<12} {fmt(r['J']):>10} {fmt(r['overlap']):>12} {fmt(r['mean_return']):>9}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    import sys

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
