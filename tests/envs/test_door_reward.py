"""DoorControl's default reward: the return reads as evacuation time and overlap, ranks and spreads as the flow."""

import numpy as np
import pytest

from evacgym.envs.door_control import REWARDS, DoorControlEnv

OPENINGS = (1.0, 0.7, 0.4)
SEEDS = (1, 2, 3)


def _static_episode(f: float, sim_seed: int, **kw) -> dict:
    env = DoorControlEnv(n_agents=60, time_limit=60.0, **kw)
    env.reset(seed=0, options={"sim_seed": sim_seed, "openings": [f]})
    action = env.action_from_openings([f])
    ret, terms = 0.0, {}
    while True:
        _, r, term, trunc, info = env.step(action)
        ret += r
        for k, v in info["reward_terms"].items():
            terms[k] = terms.get(k, 0.0) + v
        if term or trunc:
            break
    env.close()
    return {"return": ret, "flow": info.get("flow"), "t_e": info.get("t_e"), "finished": term, "time": info["time"],
            "terms": terms, "time_scale": env.time_scale}


@pytest.fixture(scope="module")
def episodes():
    return {(f, s): {kind: _static_episode(f, s, reward=kind) for kind in REWARDS} for f in OPENINGS for s in SEEDS}


def _cv(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.std(x) / abs(np.mean(x)))


def test_time_reward_return_is_minus_time_and_overlap_cost(episodes):
    for e in (v["time"] for v in episodes.values()):
        assert e["finished"]
        assert e["terms"]["time"] == pytest.approx(-e["time"] / e["time_scale"])
        assert e["time"] == pytest.approx(e["t_e"], abs=2e-3)  # the episode stops at t_e (within a step)
        assert e["terms"]["overlap"] <= 0 and e["terms"]["unfinished"] == 0.0
        assert e["return"] == pytest.approx(sum(e["terms"].values()))


def test_time_reward_return_ranks_and_spreads_as_the_flow(episodes):
    ret = {f: np.mean([episodes[(f, s)]["time"]["return"] for s in SEEDS]) for f in OPENINGS}
    flow = {f: np.mean([episodes[(f, s)]["time"]["flow"] for s in SEEDS]) for f in OPENINGS}
    assert sorted(OPENINGS, key=ret.get) == sorted(OPENINGS, key=flow.get)
    eps = [v["time"] for v in episodes.values()]
    r, j = [e["return"] for e in eps], [e["flow"] for e in eps]
    # per episode too: the return order is the flow order
    assert list(np.argsort(r)) == list(np.argsort(j))
    assert _cv(r) >= 0.5 * _cv(j)


def test_evacuated_reward_return_is_nearly_constant(episodes):
    """The former reward: every finishing episode collects ~n_target, whatever the flow (the issue)."""
    old = [v["evacuated"] for v in episodes.values()]
    assert all(e["finished"] for e in old)
    assert all(e["terms"]["evacuated"] == 54 for e in old)  # n_target = 0.9 · 60
    assert _cv([e["return"] for e in old]) < 0.5 * _cv([e["flow"] for e in old])


def test_truncated_episode_ranks_below_finished_ones():
    shut = DoorControlEnv(n_agents=20, dt=5e-4, time_limit=5.0, initial_opening=0.0)
    shut.reset(seed=0, options={"sim_seed": 1})
    ret = 0.0
    while True:
        _, r, term, trunc, info = shut.step(shut.action_from_openings([0.0]))
        ret += r
        if term or trunc:
            break
    assert trunc and not term and info["evacuated"] == 0
    assert info["reward_terms"]["unfinished"] == pytest.approx(-5.0 / shut.time_scale)
    assert ret <= -2 * 5.0 / shut.time_scale  # the time limit, plus the agents short of the target


@pytest.mark.parametrize("kw, name", [({"reward": "flow"}, "reward"), ({"time_scale": 0.0}, "time_scale"),
                                      ({"time_weight": 0.1}, "time_weight"), ({"evac_weight": 2.0}, "evac_weight")])
def test_bad_reward_arguments_raise_naming_them(kw, name):
    with pytest.raises(ValueError, match=name):
        DoorControlEnv(n_agents=10, **kw)
