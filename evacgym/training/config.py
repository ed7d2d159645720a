"""The one ``config.json`` schema of the trainers, and how a config rebuilds its environment.

Every trainer (``evacgym train design | door-control | pedestrians``) writes ``OUT/config.json``::

    {
      "env": {"id": "evacgym/DoorControl-v2", "n_agents": 60, "dt": 0.001, "reading": "exit-slip", ...},
      "algo": "ppo",
      "hyper": {...},            # the algorithm's hyper-parameters
      "timesteps": ..., "n_envs": ..., "seed": ..., ...   # trainer-specific extras
    }

``config["env"]`` is the environment's id plus *every* keyword argument the trainer built it with,
with the resolved integration step ``dt`` [s] (the env's default, the engine's
:data:`evacgym.sfm.DEFAULT_DT`, when none was given), so that the env is rebuilt exactly:

* Gymnasium envs (``evacgym/VestibuleDesign-v1``, ``evacgym/DoorControl-v2``, and the older ids):
  ``gymnasium.make(**config["env"])`` (``id`` is ``gymnasium.make``'s first parameter);
* the PettingZoo pedestrians env (``evacgym/Pedestrians-v0``, not in Gymnasium's registry):
  ``evacgym.envs.pedestrians.parallel_env(**kwargs)`` with ``kwargs`` the section without ``id``.

:func:`make_env` does either. :func:`resume_conflict` compares a saved config with a new one.

Step limit: the Gymnasium envs are made with ``max_episode_steps`` = the env's own episode length
(:func:`episode_steps`), so that the registered limit (240 steps for ``DoorControl-v*``) never cuts an
episode before the env's own ``time_limit``; it is not part of ``config["env"]`` (the trainers and
:func:`make_env` derive it from the env's arguments).

Torch threads: every trainer calls :func:`setup_torch` first and records the result as
``config["torch_threads"]``: the ``torch_threads`` argument, else the environment variable
``EVACGYM_TORCH_THREADS``, else :data:`DEFAULT_TORCH_THREADS` (1). Torch's own default (one thread per
core) makes the small SB3 networks' updates many times slower when the engine's numba threads or
other processes share the cores (15× measured on a loaded 2-core machine).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
import math
import os
from typing import Any, Iterable, Mapping

__all__ = ["env_section", "make_env", "env_kwargs_of", "resume_conflict", "episode_steps", "setup_torch",
           "torch_threads_from", "add_torch_threads_argument", "PETTINGZOO_IDS", "DEFAULT_TORCH_THREADS", "TORCH_THREADS_ENV"]

#: torch's intra-op threads in the trainers when neither the argument nor the variable is given.
DEFAULT_TORCH_THREADS = 1
#: The environment variable that overrides :data:`DEFAULT_TORCH_THREADS`.
TORCH_THREADS_ENV = "EVACGYM_TORCH_THREADS"
#: Largest accepted thread count.
MAX_TORCH_THREADS = 1024


def torch_threads_from(torch_threads: int | None = None) -> int:
    """The thread count :func:`setup_torch` sets: ``torch_threads`` if given, else the integer in
    ``$EVACGYM_TORCH_THREADS`` if set and non-empty, else :data:`DEFAULT_TORCH_THREADS`."""
    if torch_threads is None:
        text = os.environ.get(TORCH_THREADS_ENV, "").strip()
        if not text:
            return DEFAULT_TORCH_THREADS
        try:
            torch_threads = int(text)
        except ValueError:
            raise ValueError(f"{TORCH_THREADS_ENV} must be an integer in [1, {MAX_TORCH_THREADS}], got {text!r}") from None
        name = TORCH_THREADS_ENV
    else:
        name = "torch_threads"
    if isinstance(torch_threads, bool) or not isinstance(torch_threads, int) or not 1 <= torch_threads <= MAX_TORCH_THREADS:
        raise ValueError(f"{name} must be an integer in [1, {MAX_TORCH_THREADS}], got {torch_threads!r}")
    return int(torch_threads)


def setup_torch(torch_threads: int | None = None) -> int:
    """Set torch's intra-op thread count for a trainer (:func:`torch_threads_from`); returns it."""
    n = torch_threads_from(torch_threads)
    import torch

    torch.set_num_threads(n)
    return n


def add_torch_threads_argument(group: Any) -> None:
    """``--torch-threads N`` on an argparse parser or group (default: :func:`torch_threads_from`)."""
    group.add_argument("--torch-threads", type=int, default=None,
                       help=f"torch intra-op threads (default ${TORCH_THREADS_ENV} if set, else {DEFAULT_TORCH_THREADS}: "
                            "torch's one thread per core slows small-network updates when cores are shared)")


def episode_steps(env: Any) -> int | None:
    """The env's own episode length in steps, from its arguments: ``DoorControl`` the steps of its
    ``time_limit`` (``ceil(ceil(time_limit / dt) / (control_interval / dt))``), ``VestibuleDesign`` 1;
    ``None`` for another env."""
    u = getattr(env, "unwrapped", env)
    if all(hasattr(u, a) for a in ("time_limit", "control_interval", "dt")):
        steps = math.ceil(u.time_limit / u.dt - 1e-9)
        per = max(1, round(u.control_interval / u.dt))
        return -(-steps // per)
    if hasattr(u, "plan_step") and hasattr(u, "k"):  # VestibuleDesignEnv: one step per episode
        return 1
    return None

#: Env ids that are PettingZoo environments (rebuilt with :func:`evacgym.envs.pedestrians.parallel_env`).
PETTINGZOO_IDS = ("evacgym/Pedestrians-v0",)


def env_section(env_id: str, kwargs: Mapping[str, Any]) -> dict:
    """``{"id": env_id, **kwargs}`` (``ValueError`` if ``kwargs`` has an ``id`` of its own)."""
    if not isinstance(env_id, str) or not env_id:
        raise ValueError(f"env_id must be a non-empty string, got {env_id!r}")
    if "id" in kwargs:
        raise ValueError("env kwargs must not contain 'id' (it is the env id's key in config['env'])")
    return {"id": env_id, **dict(kwargs)}


def env_kwargs_of(config: Mapping[str, Any]) -> dict:
    """The keyword arguments of ``config["env"]`` (without ``id``)."""
    env = config.get("env")
    if not isinstance(env, Mapping) or "id" not in env:
        raise ValueError("config must have an 'env' section with an 'id' (a trainer's config.json)")
    return {k: v for k, v in env.items() if k != "id"}


def make_env(config: Mapping[str, Any]) -> Any:
    """Rebuild the environment of a trainer's ``config`` (see the module doc for the two cases)."""
    kwargs = env_kwargs_of(config)
    env_id = config["env"]["id"]
    if env_id in PETTINGZOO_IDS:
        from ..envs.pedestrians import parallel_env

        return parallel_env(**kwargs)
    import gymnasium

    import evacgym  # noqa: F401 - registers the evacgym ids

    env = gymnasium.make(**config["env"])
    limit = getattr(env.spec, "max_episode_steps", None)
    own = episode_steps(env)
    if "max_episode_steps" not in config["env"] and limit is not None and own is not None and own > limit:
        # the registered limit would cut the episode before the env's own time limit
        env.close()
        env = gymnasium.make(**config["env"], max_episode_steps=own)
    return env


def _canonical(v: Any) -> Any:
    return json.loads(json.dumps(v, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def resume_conflict(old: Mapping[str, Any], new: Mapping[str, Any], keys: Iterable[str]) -> str | None:
    """The first of ``keys`` whose value differs between a saved config and a new one (JSON-wise),
    or ``None``. A config written before this schema (``env_id`` + ``env_kwargs``) is read as one."""
    old = dict(old)
    if "env" not in old and "env_id" in old:
        old["env"] = {"id": old["env_id"], **dict(old.get("env_kwargs") or {})}
    for key in keys:
        if _canonical(old.get(key)) != _canonical(new.get(key)):
            return key
    return None


@dataclass(frozen=True)
class RunSettings:
    """How a training runs (not what it learns): the trainers' ``run=`` group.

    Attributes:
        progress: SB3's progress bar.
        device: torch device (``"cpu"``).
        verbose: SB3's verbosity (0: quiet).
        quiet: no summary lines from the trainer.
        torch_threads: torch's threads (:func:`setup_torch`: default ``$EVACGYM_TORCH_THREADS`` or 1).
        subproc: ``SubprocVecEnv`` instead of ``DummyVecEnv`` (the design and door trainers).
        resume: continue from the latest checkpoint in ``out`` (the design and door trainers).
    """

    progress: bool = True
    device: str = "cpu"
    verbose: int = 0
    quiet: bool = False
    torch_threads: int | None = None
    subproc: bool = False
    resume: bool = True

    @classmethod
    def resolve(cls, run: "RunSettings | None", options: Mapping[str, Any], where: str,
                allowed: Iterable[str] = ()) -> tuple["RunSettings", dict]:
        """``run`` with the flat keywords of ``options`` folded in (a keyword that contradicts a given
        ``run`` is a one-line ``ValueError``), and the options left for ``allowed`` other groups.
        Any other keyword is a one-line ``TypeError`` naming it."""
        names = {f.name for f in fields(cls)}
        flat = {k: v for k, v in options.items() if k in names}
        rest = {k: v for k, v in options.items() if k not in names}
        unknown = sorted(set(rest) - set(allowed))
        if unknown:
            raise TypeError(f"{where}() got unknown keyword(s) {', '.join(map(repr, unknown))}; its run options "
                            f"are {', '.join(sorted(names))}" + (f" and {', '.join(sorted(allowed))}" if allowed else ""))
        if run is None:
            return cls(**flat), rest
        if not isinstance(run, cls):
            raise ValueError(f"run must be a RunSettings, got {type(run).__name__}")
        for k, v in flat.items():
            if getattr(run, k) != v:
                raise ValueError(f"{where}(): {k}={v!r} conflicts with run.{k}={getattr(run, k)!r}; give it in one place")
        return run, rest
