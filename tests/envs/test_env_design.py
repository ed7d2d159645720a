"""VestibuleDesign-v0: API checkers, action mapping, determinism, reward ordering, context draws."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import evacgym  # noqa: F401  (registers the environments)
from evacgym.envs import design
from evacgym.envs.design import PAPER_D_GRID, PAPER_OPTIMUM, PAPER_W_GRID, VestibuleDesignEnv

# Small and fast: 20 agents, dt = 5e-4 s, 20 s limit (a run is ~0.1 s of CPU).
SMALL = dict(n_agents=20, dt=5e-4, time_limit=20.0)


def test_registered_and_made_through_gym():
    env = gym.make("evacgym/VestibuleDesign-v0", **SMALL)
    assert isinstance(env.unwrapped, VestibuleDesignEnv)
    obs, info = env.reset(seed=0)
    assert obs.shape == (2,) and obs.dtype == np.float32
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert terminated is True and truncated is False and math.isfinite(reward)
    env.close()


@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
def test_gymnasium_check_env(action_type):
    env = gym.make("evacgym/VestibuleDesign-v0", action_type=action_type, **SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # no checker warnings either
        check_env(env.unwrapped)
    env.close()


def test_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = VestibuleDesignEnv(**SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        sb3_check_env(env, warn=True)
    sb3_check_env(VestibuleDesignEnv(action_type="discrete", **SMALL), warn=True)


def test_action_mapping_both_ways_and_clipping():
    env = VestibuleDesignEnv(d_bounds=(2.0, 5.0), w_bounds=(2.0, 14.0), **SMALL)
    assert env.design_from_action([-1, -1]) == (2.0, 2.0)
    assert env.design_from_action([1, 1]) == (5.0, 14.0)
    assert env.design_from_action([0, 0]) == (3.5, 8.0)
    for d, w in [(4.0, 6.0), (2.7, 11.3), (5.0, 2.0)]:
        a = env.action_from_design(d, w)
        assert a.dtype == np.float32 and a in env.action_space
        assert np.allclose(env.design_from_action(a), (d, w), atol=1e-5)
    # Clipped inside the env, like Gymnasium's continuous control envs.
    assert env.design_from_action([7.0, -3.0]) == (5.0, 2.0)
    assert env.design_from_action([np.inf, -np.inf]) == (5.0, 2.0)


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0], [[0.0, 0.0]], "ab", None])
def test_malformed_continuous_actions_raise(bad):
    env = VestibuleDesignEnv(**SMALL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_discrete_grid_is_the_paper_grid():
    env = VestibuleDesignEnv(action_type="discrete", **SMALL)
    assert env.action_space.n == len(PAPER_D_GRID) * len(PAPER_W_GRID) == 52
    i = env.index_from_design(*PAPER_OPTIMUM["one-door"])
    assert env.design_from_index(i) == (4.0, 6.0)
    assert env.design_from_action(np.int64(i)) == (4.0, 6.0)
    assert [env.design_from_index(j) for j in range(env.action_space.n)] == [
        (d, w) for d in PAPER_D_GRID for w in PAPER_W_GRID]
    env.reset(seed=0)
    for bad in (-1, 52, 3.0, True, np.array([1, 2])):
        with pytest.raises(ValueError, match="grid index"):
            env.step(bad)
    with pytest.raises(ValueError, match="not on the grid"):
        env.index_from_design(4.5, 6.0)


def test_same_seed_same_episode():
    a = VestibuleDesignEnv(k=2, **SMALL)
    b = VestibuleDesignEnv(k=2, **SMALL)
    design.reference_cache_clear()
    out = []
    for env in (a, b):
        obs, info = env.reset(seed=7)
        out.append((obs, info["seeds"], *env.step(env.action_from_design(3.3, 7.5))))
        design.reference_cache_clear()  # the second env recomputes its reference
    (o1, s1, p1, r1, t1, u1, i1), (o2, s2, p2, r2, t2, u2, i2) = out
    assert np.array_equal(o1, o2) and s1 == s2 and np.array_equal(p1, p2)
    assert r1 == r2 and i1 == i2
    # A different seed draws different initial conditions.
    _, info = a.reset(seed=8)
    assert info["seeds"] != s1


def test_paper_optimum_beats_w2_on_the_same_seeds():
    env = VestibuleDesignEnv(k=3, n_agents=30, dt=2.5e-4, time_limit=40.0)
    rewards = {}
    for w in (6.0, 2.0):
        env.reset(seed=0, options={"seeds": [1, 2, 3]})
        _, rewards[w], _, _, info = env.step(env.action_from_design(4.0, w))
        assert info["seeds"] == [1, 2, 3] and info["finished"]
        assert info["reference"]["finished"]
    assert rewards[6.0] > rewards[2.0] + 0.2


def test_reward_is_documented_normalisation_and_info_has_raw_measurements():
    env = VestibuleDesignEnv(k=2, flow_weight=1.0, overlap_weight=0.5, **SMALL)
    env.reset(seed=3)
    _, reward, _, _, info = env.step(env.action_from_design(4.0, 6.0))
    ref = info["reference"]
    j = np.mean([r["flow"] for r in info["runs"]])
    j0 = np.mean([r["flow"] for r in ref["runs"]])
    o = np.mean([r["mean_overlap"] for r in info["runs"]])
    o0 = np.mean([r["mean_overlap"] for r in ref["runs"]])
    expected = (j / j0 - 1.0) - 0.5 * (o / max(o0, design.OVERLAP_FLOOR) - 1.0)
    assert reward == pytest.approx(expected, rel=1e-12)
    for run in info["runs"] + ref["runs"]:
        for key in ("flow", "evacuated", "t_evac", "mean_overlap", "p_block", "mean_inner_density", "steps"):
            assert key in run
        assert "wall_time_s" not in run  # timings are not reproducible
    assert [r["layout"] for r in ref["runs"]] == ["none", "none"]
    assert info["runs"][0]["p_block"].keys() >= {"exit", "vestibule_door"}
    raw = VestibuleDesignEnv(reference=None, **SMALL)
    raw.reset(seed=3)
    _, r_raw, _, _, info_raw = raw.step(raw.action_from_design(4.0, 6.0))
    assert "reference" not in info_raw
    assert r_raw == pytest.approx(info_raw["flow"] - 0.5 * info_raw["mean_overlap"] / 0.46)


def test_reference_runs_are_cached():
    design.reference_cache_clear()
    env = VestibuleDesignEnv(k=2, **SMALL)
    env.reset(seed=0, options={"seeds": [4, 5]})
    _, _, _, _, first = env.step(env.action_from_design(4.0, 6.0))
    assert len(design._REFERENCE) == 2
    env.reset(seed=0, options={"seeds": [5, 4]})
    _, _, _, _, second = env.step(env.action_from_design(3.0, 9.0))
    assert len(design._REFERENCE) == 2
    assert second["reference"]["runs"][0] == first["reference"]["runs"][1]


def test_unfinished_evacuation_gets_a_finite_documented_reward():
    env = VestibuleDesignEnv(n_agents=20, dt=5e-4, time_limit=1.5, reference=None, overlap_weight=0.0)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(env.action_from_design(4.0, 2.0))
    assert terminated and not info["finished"] and info["runs"][0]["flow"] is None
    assert math.isfinite(reward)
    assert reward == pytest.approx(info["runs"][0]["evacuated"] / 1.5)
    # Finished runs always rank above unfinished ones: J >= n_target / time_limit > evacuated / time_limit.
    assert reward < math.ceil(0.9 * 20) / 1.5


def test_context_draws_and_reset_options():
    env = VestibuleDesignEnv(context={"v_d": ("uniform", 2.0, 6.0), "n_agents": ("choice", [10, 20])},
                             dt=5e-4, time_limit=20.0, n_agents=20)
    seen = set()
    for s in range(8):
        obs, info = env.reset(seed=s)
        assert obs in env.observation_space
        assert 2.0 <= info["v_d"] <= 6.0 and info["n_agents"] in (10, 20)
        assert obs[0] == pytest.approx(2 * (info["v_d"] - 1.0) / 5.0 - 1.0)
        seen.add((round(info["v_d"], 6), info["n_agents"]))
    assert len(seen) > 4
    obs, info = env.reset(seed=0, options={"v_d": 6.0, "n_agents": 600})
    assert np.allclose(obs, [1.0, 1.0]) and info["n_agents"] == 600
    fixed = VestibuleDesignEnv(**SMALL)
    assert np.array_equal(fixed.reset(seed=1)[0], fixed.reset(seed=2)[0])


def test_seed_pool():
    env = VestibuleDesignEnv(k=3, seed_pool=5, **SMALL)
    for s in range(5):
        _, info = env.reset(seed=s)
        assert len(set(info["seeds"])) == 3 and all(0 <= x < 5 for x in info["seeds"])
    wide = VestibuleDesignEnv(k=2, seed_pool=None, **SMALL)
    _, info = wide.reset(seed=0)
    assert max(info["seeds"]) > 30


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"layout": "none"}, "layout"),
        ({"action_type": "box"}, "action_type"),
        ({"d_bounds": (5.0, 2.0)}, "d_bounds"),
        ({"w_bounds": (1.0, 100.0)}, r"w_bounds\[1\]"),
        ({"k": 0}, "k"),
        ({"seed_pool": 1, "k": 2}, "seed_pool"),
        ({"reference": "fixed"}, "reference"),
        ({"overlap_weight": -1.0}, "overlap_weight"),
        ({"dt": 0.0}, "dt"),
        ({"time_limit": -1.0}, "time_limit"),
        ({"n_agents": 5000}, "n_agents"),
        ({"v_d": 9.0}, "v_d"),
        ({"context": {"speed": ("uniform", 1, 2)}}, "context"),
        ({"context": {"v_d": (1.0, 2.0)}}, "context"),
        ({"render_mode": "ansi"}, "render_mode"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        VestibuleDesignEnv(**kwargs)


def test_step_order_is_enforced():
    env = VestibuleDesignEnv(**SMALL)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    env.step(np.zeros(2))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="reset options"):
        env.reset(options={"d": 3})


def test_make_vec_sync():
    envs = gym.make_vec("evacgym/VestibuleDesign-v0", num_envs=2, vectorization_mode="sync", **SMALL)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 2)
    obs, rewards, terminated, truncated, _ = envs.step(envs.action_space.sample())
    assert terminated.all() and not truncated.any() and np.isfinite(rewards).all()
    envs.close()
