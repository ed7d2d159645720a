"""RLlib (Ray) PPO on the evacgym environments: single-agent door control and the multi-agent crowd.

* ``evacgym/DoorControl-v2`` is registered with :func:`ray.tune.registry.register_env` as
  :data:`DOOR_CONTROL` (``gymnasium.make`` of our id with the ``env_config`` as keyword arguments);
  :func:`door_control_config` builds a :class:`~ray.rllib.algorithms.ppo.PPOConfig` for it.
* ``evacgym/Pedestrians-v0`` (PettingZoo, every pedestrian an agent) is registered as
  :data:`PEDESTRIANS` through RLlib's ``ParallelPettingZooEnv`` wrapper, and
  :func:`pedestrians_config` trains **one shared policy** (``"shared"``) for all pedestrians.
  Pedestrians leave one by one (each its own ``terminated``); the episode of the whole crowd ends
  when none is left (``__all__`` is "no agent left", so the last step, where some leave and the rest
  are cut off by the time cap or ``evac_fraction``, ends it; RLlib's stock wrapper needs every agent
  of a step to agree).

Both configs use the new API stack with a local env runner and a local learner
(``num_env_runners=0``, ``num_learners=0``) by default, for a laptop or CI; raise
``num_env_runners`` to sample on Ray workers. :func:`init_local_ray` starts a small local Ray,
:func:`train` builds the algorithm and runs iterations, :func:`summarize` picks the numbers of a
result dict (env steps, episode returns, losses).

Install: ``pip install torch==2.13.0 && pip install -e ".[rllib]"``. ``ray[rllib]`` pins
``gymnasium==1.2.2``, which the envs support (``gymnasium>=1.0,<2``); keep RLlib in a virtual
environment of its own when the rest of the project runs a newer Gymnasium. Ray and torch are
imported inside functions only.

Example::

    import os

    from evacgym.training import rllib

    rllib.init_local_ray(num_cpus=2)
    config = rllib.door_control_config({"n_agents": 20, "time_limit": 10.0}, train_batch_size=64)
    algo, results = rllib.train(config, iterations=1)
    print(rllib.summarize(results[-1]))
    algo.save(os.path.abspath("runs/rllib-doors"))  # RLlib wants an absolute path
    algo.stop()
"""

from __future__ import annotations

import functools
import math
from typing import Any, Mapping, Sequence

__all__ = ["DOOR_CONTROL", "PEDESTRIANS", "SHARED_POLICY", "register_envs", "init_local_ray",
           "door_control_config", "pedestrians_config", "train", "summarize", "make_door_control",
           "make_pedestrians"]

#: RLlib env name of ``evacgym/DoorControl-v2`` (registered by :func:`register_envs`).
DOOR_CONTROL = "evacgym-DoorControl-v2"
#: RLlib env name of the PettingZoo ``evacgym/Pedestrians-v0`` (a ``MultiAgentEnv``).
PEDESTRIANS = "evacgym-Pedestrians-v0"
#: The one policy (RLModule) every pedestrian shares.
SHARED_POLICY = "shared"


def make_door_control(env_config: Mapping[str, Any] | None = None) -> Any:
    """``gymnasium.make("evacgym/DoorControl-v2", **env_config)`` (RLlib's env creator); without a
    ``reading``, the one ``evacgym train door-control`` uses (:func:`evacgym.sfm.readings.task_reading`
    of the layout: the paper's reading on the paper's layouts, the engine's options on others)."""
    import gymnasium as gym

    import evacgym  # noqa: F401 - registers the evacgym ids
    from ..sfm.paper_families import ONE_DOOR
    from ..sfm.readings import task_reading

    kw = dict(env_config or {})
    kw.setdefault("reading", task_reading(kw.get("layout", ONE_DOOR.name)))
    return gym.make("evacgym/DoorControl-v2", **kw)


@functools.cache
def _pedestrians_wrapper() -> type:
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    class PedestriansMultiAgentEnv(ParallelPettingZooEnv):
        """``ParallelPettingZooEnv`` whose episode ends when no pedestrian is left (see module doc)."""

        def step(self, action_dict):
            obs, rew, term, trunc, info = self.par_env.step(action_dict)
            over = not self.par_env.agents
            cut = any(trunc.values())
            term["__all__"] = over and not cut
            trunc["__all__"] = over and cut
            return obs, rew, term, trunc, info

    return PedestriansMultiAgentEnv


def make_pedestrians(env_config: Mapping[str, Any] | None = None) -> Any:
    """The pedestrians env (``evacgym.envs.pedestrians.parallel_env(**env_config)``) as an RLlib
    ``MultiAgentEnv`` (RLlib's env creator)."""
    from ..envs.pedestrians import parallel_env

    return _pedestrians_wrapper()(parallel_env(**dict(env_config or {})))


def register_envs() -> None:
    """Register :data:`DOOR_CONTROL` and :data:`PEDESTRIANS` with ``ray.tune.registry.register_env``
    (call it in every process that builds an algorithm; the configs below do)."""
    from ray.tune.registry import register_env

    register_env(DOOR_CONTROL, make_door_control)
    register_env(PEDESTRIANS, make_pedestrians)


def init_local_ray(num_cpus: int = 2, **kwargs: Any) -> None:
    """Start a local Ray of ``num_cpus`` CPUs without the dashboard (no-op when Ray is running)."""
    import ray

    if isinstance(num_cpus, bool) or not isinstance(num_cpus, int) or num_cpus < 1:
        raise ValueError(f"num_cpus must be an integer >= 1, got {num_cpus!r}")
    if not ray.is_initialized():
        ray.init(num_cpus=num_cpus, include_dashboard=False, **kwargs)


def _check_int(name: str, v: Any, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    return v


def _base_config(env: str, env_config: Mapping[str, Any], *, seed: int, train_batch_size: int,
                 minibatch_size: int | None, num_epochs: int, lr: float, gamma: float,
                 hidden: Sequence[int], num_env_runners: int) -> Any:
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    _check_int("seed", seed, 0)
    _check_int("train_batch_size", train_batch_size, 1)
    _check_int("num_epochs", num_epochs, 1)
    _check_int("num_env_runners", num_env_runners, 0)
    mb = train_batch_size if minibatch_size is None else _check_int("minibatch_size", minibatch_size, 1)
    if mb > train_batch_size:
        raise ValueError(f"minibatch_size must be <= train_batch_size ({train_batch_size}), got {mb}")
    if not (isinstance(lr, (int, float)) and math.isfinite(lr) and lr > 0):
        raise ValueError(f"lr must be a finite number > 0, got {lr!r}")
    if not (isinstance(gamma, (int, float)) and 0 <= gamma <= 1):
        raise ValueError(f"gamma must be a number in [0, 1], got {gamma!r}")
    hidden = [_check_int("hidden", h, 1) for h in hidden]
    register_envs()
    return (
        PPOConfig()
        .framework("torch")
        .environment(env, env_config=dict(env_config))
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=1)
        .learners(num_learners=0)
        .training(train_batch_size_per_learner=train_batch_size, minibatch_size=mb, num_epochs=num_epochs,
                  lr=lr, gamma=gamma)
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=hidden))
        .debugging(seed=seed)
    )


def door_control_config(env_config: Mapping[str, Any] | None = None, *, seed: int = 0,
                        train_batch_size: int = 256, minibatch_size: int | None = 64, num_epochs: int = 4,
                        lr: float = 3e-4, gamma: float = 0.99, hidden: Sequence[int] = (64, 64),
                        num_env_runners: int = 0) -> Any:
    """A ``PPOConfig`` for ``evacgym/DoorControl-v2(**env_config)`` (one agent: the doors).

    ``train_batch_size`` is in control steps (0.5 s of evacuation each), per iteration.
    The env's keyword arguments are checked here, before anything runs on Ray.
    """
    env_config = dict(env_config or {})
    make_door_control(env_config).close()  # validates the kwargs (one-line ValueError)
    return _base_config(DOOR_CONTROL, env_config, seed=seed, train_batch_size=train_batch_size,
                        minibatch_size=minibatch_size, num_epochs=num_epochs, lr=lr, gamma=gamma, hidden=hidden,
                        num_env_runners=num_env_runners)


def pedestrians_config(env_config: Mapping[str, Any] | None = None, *, seed: int = 0,
                       train_batch_size: int = 256, minibatch_size: int | None = 64, num_epochs: int = 4,
                       lr: float = 3e-4, gamma: float = 0.99, hidden: Sequence[int] = (64, 64),
                       num_env_runners: int = 0) -> Any:
    """A multi-agent ``PPOConfig`` for ``evacgym/Pedestrians-v0(**env_config)``: every pedestrian
    acts through the one policy :data:`SHARED_POLICY` (parameter sharing).

    ``train_batch_size`` counts pedestrian steps (agent steps) per iteration.
    """
    from ..envs.pedestrians import parallel_env

    env_config = dict(env_config or {})
    parallel_env(**env_config).close()  # validates the kwargs
    config = _base_config(PEDESTRIANS, env_config, seed=seed, train_batch_size=train_batch_size,
                          minibatch_size=minibatch_size, num_epochs=num_epochs, lr=lr, gamma=gamma, hidden=hidden,
                          num_env_runners=num_env_runners)
    return config.multi_agent(policies={SHARED_POLICY}, policy_mapping_fn=_shared_policy,
                              count_steps_by="agent_steps")


def _shared_policy(agent_id: Any, episode: Any = None, **kwargs: Any) -> str:
    """Policy mapping: every pedestrian -> :data:`SHARED_POLICY`."""
    return SHARED_POLICY


def train(config: Any, iterations: int = 1) -> tuple[Any, list[dict]]:
    """Build the algorithm of ``config`` and run ``iterations`` training iterations.

    Returns ``(algo, results)``; call ``algo.stop()`` when done (``algo.save(path)`` keeps it).
    Ray must be running (:func:`init_local_ray`).
    """
    _check_int("iterations", iterations, 1)
    register_envs()
    algo = config.build_algo()
    try:
        results = [algo.train() for _ in range(iterations)]
    except BaseException:
        algo.stop()
        raise
    return algo, results


def _get(d: Mapping[str, Any], *path: str) -> Any:
    for k in path:
        if not isinstance(d, Mapping) or k not in d:
            return None
        d = d[k]
    return _plain(d)


def _plain(v: Any) -> Any:
    """numpy scalars as Python numbers (so that a summary is plain JSON)."""
    if hasattr(v, "item") and getattr(v, "shape", None) == ():
        return v.item()
    return v


def summarize(result: Mapping[str, Any]) -> dict:
    """The numbers of an RLlib result dict: env and agent steps sampled in total (lifetime),
    episodes, mean episode return and length, and per policy the learner's total, policy and
    value-function losses (``None`` where the result lacks one)."""
    er = result.get("env_runners", {})
    out = {
        "iteration": result.get("training_iteration"),
        "env_steps": _get(er, "num_env_steps_sampled_lifetime"),
        "agent_steps": _get(er, "num_agent_steps_sampled_lifetime"),
        "episodes": _get(er, "num_episodes_lifetime"),
        "episode_return_mean": _get(er, "episode_return_mean"),
        "episode_len_mean": _get(er, "episode_len_mean"),
        "losses": {},
    }
    if isinstance(out["agent_steps"], Mapping):  # per agent id in multi-agent results
        out["agent_steps"] = sum(_plain(v) for v in out["agent_steps"].values())
    for module, m in (result.get("learners") or {}).items():
        if isinstance(m, Mapping) and "total_loss" in m:
            out["losses"][module] = {k: _plain(m.get(k)) for k in ("total_loss", "policy_loss", "vf_loss")}
    return out
