"""The one ``config.json`` schema of the trainers, and how a config rebuilds its environment.

Every trainer (``evacgym train design | door-control | pedestrians``) writes ``OUT/config.json``::

    {
      "env": {"id": "evacgym/DoorControl-v1", "n_agents": 60, "dt": 0.001, ...},
      "algo": "ppo",
      "hyper": {...},            # the algorithm's hyper-parameters
      "timesteps": ..., "n_envs": ..., "seed": ..., ...   # trainer-specific extras
    }

``config["env"]`` is the environment's id plus *every* keyword argument the trainer built it with,
with the resolved integration step ``dt`` [s] (the env's default, the engine's
:data:`evacgym.sfm.DEFAULT_DT`, when none was given), so that the env is rebuilt exactly:

* Gymnasium envs (``evacgym/VestibuleDesign-v0``, ``evacgym/DoorControl-v1``):
  ``gymnasium.make(**config["env"])`` (``id`` is ``gymnasium.make``'s first parameter);
* the PettingZoo pedestrians env (``evacgym/Pedestrians-v0``, not in Gymnasium's registry):
  ``evacgym.envs.pedestrians.parallel_env(**kwargs)`` with ``kwargs`` the section without ``id``.

:func:`make_env` does either. :func:`resume_conflict` compares a saved config with a new one.
"""

from __future__ import annotations

import json
from typing import Any, Iterable, Mapping

__all__ = ["env_section", "make_env", "env_kwargs_of", "resume_conflict", "PETTINGZOO_IDS"]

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

    return gymnasium.make(**config["env"])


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
