"""RLlib PPO on the evacgym envs (:mod:`evacgym.training.rllib`): one tiny training iteration each.

Runs only where ``ray[rllib]`` is installed: ``.ci/run`` makes a second virtual environment for it
(``ray[rllib]`` pins ``gymnasium==1.2.2``) and runs ``python -m pytest -q tests_rllib`` there, after
the main suite. This folder is outside ``testpaths``, so ``python -m pytest -q`` never collects it.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("ray.rllib")

from evacgym.training import rllib  # noqa: E402

DOOR_ENV = {"layout": "one-door", "n_agents": 20, "time_limit": 5.0}  # <= 10 control steps per episode
PED_ENV = {"layout": "none", "n_agents": 4, "max_cycles": 5}  # 20 agent steps per episode at most
TINY = {"train_batch_size": 32, "minibatch_size": 16, "num_epochs": 1, "hidden": (16, 16)}


@pytest.fixture(scope="module")
def local_ray():
    rllib.init_local_ray(num_cpus=2)
    yield
    ray.shutdown()


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check(summary: dict, modules: set[str]) -> None:
    json.dumps(summary)  # plain numbers
    assert summary["iteration"] == 1
    assert _finite(summary["env_steps"]) and summary["env_steps"] > 0
    assert _finite(summary["agent_steps"]) and summary["agent_steps"] >= summary["env_steps"]
    assert _finite(summary["episodes"]) and summary["episodes"] >= 1
    assert _finite(summary["episode_return_mean"]) and _finite(summary["episode_len_mean"])
    assert set(summary["losses"]) == modules
    for losses in summary["losses"].values():
        assert all(_finite(v) for v in losses.values()), losses


def test_door_control_one_ppo_iteration(local_ray) -> None:
    algo, results = rllib.train(rllib.door_control_config(DOOR_ENV, seed=3, **TINY), iterations=1)
    try:
        s = rllib.summarize(results[0])
        _check(s, {"default_policy"})
        assert s["env_steps"] >= TINY["train_batch_size"]
        assert s["episode_len_mean"] <= 10  # episodes end at the env's time limit (5 s / 0.5 s)
    finally:
        algo.stop()


def test_pedestrians_one_shared_policy_iteration(local_ray) -> None:
    algo, results = rllib.train(rllib.pedestrians_config(PED_ENV, seed=3, **TINY), iterations=1)
    try:
        s = rllib.summarize(results[0])
        _check(s, {rllib.SHARED_POLICY})  # one policy for all pedestrians
        assert s["agent_steps"] > s["env_steps"]  # several pedestrians act in each env step
        assert s["agent_steps"] >= TINY["train_batch_size"]  # the batch counts agent steps
    finally:
        algo.stop()


def _play(env, n_steps: int = 1000) -> list[tuple[dict, dict, list]]:
    """Walk every pedestrian the engine's way (heading 0, full speed); ``(term, trunc, agents)`` per step."""
    env.reset(seed=5)
    steps = []
    for _ in range(n_steps):
        acts = {a: np.array([0.0, 1.0], np.float32) for a in env.par_env.agents}
        _, _, term, trunc, _ = env.step(acts)
        steps.append((term, trunc, list(env.par_env.agents)))
        if term["__all__"] or trunc["__all__"]:
            break
    return steps


def test_crowd_episode_ends_when_no_pedestrian_is_left() -> None:
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    # Half the crowd out stops the episode: at that step the one who left is terminated and the
    # others are truncated, a mix RLlib's stock wrapper does not end the episode on.
    kw = {"layout": "none", "n_agents": 4, "evac_fraction": 0.5, "max_cycles": 600}
    steps = _play(rllib.make_pedestrians(kw))
    term, trunc, agents = steps[-1]
    assert agents == [] and trunc["__all__"] and not term["__all__"]
    assert any(v for k, v in term.items() if k != "__all__") and any(v for k, v in trunc.items() if k != "__all__")
    assert all(not (t["__all__"] or u["__all__"]) for t, u, _ in steps[:-1])  # not before
    from evacgym.envs.pedestrians import parallel_env

    stock = ParallelPettingZooEnv(parallel_env(**kw))
    stock_steps = _play(stock, n_steps=len(steps))
    t, u, a = stock_steps[-1]
    assert a == [] and not t["__all__"] and not u["__all__"]  # the case our wrapper exists for


def test_configs_check_their_inputs() -> None:
    with pytest.raises(ValueError, match="train_batch_size"):
        rllib.door_control_config(DOOR_ENV, train_batch_size=0)
    with pytest.raises(ValueError, match="minibatch_size"):
        rllib.pedestrians_config(PED_ENV, train_batch_size=8, minibatch_size=16)
    with pytest.raises(ValueError, match="n_agents"):
        rllib.pedestrians_config({"n_agents": -1})


def test_envs_pass_the_api_checks_on_rllibs_gymnasium() -> None:
    """``ray[rllib]`` pins its own Gymnasium (1.2.2 for ray 2.61): the envs pass its checker there."""
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env
    for env_id, kw in (("evacgym/DoorControl-v2", DOOR_ENV), ("evacgym/VestibuleDesign-v1", {"n_agents": 10}),
                       ("evacgym/DoorControl-v1", DOOR_ENV), ("evacgym/VestibuleDesign-v0", {"n_agents": 10})):
        env = gym.make(env_id, **kw)
        check_env(env.unwrapped, skip_render_check=True)
        env.close()
