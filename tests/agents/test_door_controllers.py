"""Door controllers: the density-threshold rule on hand-made observations, static baselines, PPO wrapper."""

import numpy as np
import pytest

from evacgym.agents.door_controllers import (AlwaysOpen, DensityThreshold, StaticOpening, best_static,
                                             evaluate_controller, paired_difference, run_episode, summarize)
from evacgym.envs.door_control import DENSITY_SCALE, DoorControlEnv

TINY = dict(layout="one-door", d=4.0, w=14.0, n_agents=20, dt=5e-4, time_limit=15.0)


def obs_with_density(env, rho):
    obs = np.zeros(env.observation_space.shape, dtype=np.float32)
    obs[2] = min(rho / DENSITY_SCALE, 1.0)
    return obs


def test_density_threshold_rule_and_hysteresis():
    env = DoorControlEnv(**TINY)
    c = DensityThreshold(target=2.5, band=0.5, step=0.25, f_min=0.25, f_max=1.0)
    c.reset(env)
    act = lambda rho: float(env.openings_from_action(c.act(obs_with_density(env, rho)))[0])  # noqa: E731
    assert act(4.0) == pytest.approx(0.75)   # above 3.0: narrow one step
    assert act(3.5) == pytest.approx(0.5)    # still above: narrow again
    assert act(2.9) == pytest.approx(0.5)    # in the band (above target): hold, no chatter
    assert act(2.1) == pytest.approx(0.5)    # in the band (below target): hold
    assert act(1.9) == pytest.approx(0.75)   # below 2.0: open one step
    assert act(0.0) == pytest.approx(1.0)
    assert act(0.0) == pytest.approx(1.0)    # capped at f_max
    for _ in range(5):
        act(8.0)
    assert c.opening == pytest.approx(0.25)  # floored at f_min
    assert c.decisions[:5] == ["narrow", "narrow", "hold", "hold", "open"]


def test_density_threshold_bang_bang_discrete():
    env = DoorControlEnv(**TINY, action_type="discrete")
    c = DensityThreshold(step=1.0, f_min=0.0)
    c.reset(env)
    assert c.act(obs_with_density(env, 3.2)) == 0  # close
    assert c.act(obs_with_density(env, 2.4)) == 0  # band: stays closed
    assert c.act(obs_with_density(env, 1.0)) == 1  # open


def test_density_threshold_reads_the_env_density():
    env = DoorControlEnv(**TINY)
    obs, info = env.reset(options={"sim_seed": 3})
    for _ in range(6):
        obs, *_, info = env.step(env.action_from_openings([1.0]))
    c = DensityThreshold()
    c.reset(env)
    assert c.density(obs) == pytest.approx(min(info["inner_density"], DENSITY_SCALE), rel=1e-5)


def test_static_controllers_and_episode_measurements():
    a = run_episode(TINY, AlwaysOpen(), 1_000_000)
    b = run_episode(TINY, ("always-open", {}), 1_000_000)
    assert a == b  # same seed, same result
    assert a["finished"] and a["flow"] == pytest.approx(18 / a["t_e"])
    s = run_episode(TINY, best_static(6.0, 14.0), 1_000_000)
    assert s["mean_opening"] == pytest.approx(6.0 / 14.0)
    assert s["flow"] != a["flow"]
    eps = evaluate_controller(TINY, ("static", {"opening": 1.0}), [1_000_000, 1_000_001])
    assert eps[0]["flow"] == a["flow"]
    summ = summarize(eps)
    assert summ["n"] == 2 and summ["J"] is not None and summ["J_ci"] is not None
    assert paired_difference(eps, eps)["mean"] == 0.0


def test_controller_errors():
    with pytest.raises(ValueError, match="opening"):
        StaticOpening(1.5)
    with pytest.raises(ValueError, match="f_min"):
        DensityThreshold(f_min=0.9, f_max=0.5)
    with pytest.raises(ValueError, match="target"):
        DensityThreshold(target=0)
    with pytest.raises(ValueError, match="w_star"):
        best_static(20.0, 14.0)
