"""The pedestrians ParallelEnv: PettingZoo API, determinism, the engine tie (sfm_policy), agents
leaving, action conventions, observation oracle, rewards, truncation, errors."""

import math
import warnings

import numpy as np
import pytest
from pettingzoo.test import (api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test, seed_test,
                             state_test)

import evacgym  # noqa: F401  (registers the envs)
from evacgym.agents import sfm_policy
from evacgym.envs import pedestrians as pedestrians_module
from evacgym.envs.pedestrians import env as aec_env
from evacgym.envs.pedestrians import parallel_env
from evacgym.sfm import Scenario, simulate
from evacgym.sfm.routing import door_target

FAST = dict(n_agents=20, dt=2e-4, control_dt=0.1)


def run_episode(e, policy, seed, max_steps=10_000):
    obs, _ = e.reset(seed=seed)
    out = []
    for _ in range(max_steps):
        if not e.agents:
            break
        step = e.step(policy(obs))
        out.append(step)
        obs = step[0]
    return out


# ------------------------------------------------------------------------------ PettingZoo tests
def official_aec(**kw):
    """The AEC form as PettingZoo's users build it from a ParallelEnv."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(**kw))


@pytest.mark.parametrize("kw", [
    dict(),
    dict(layout="two-door", action_type="discrete", heading="absolute"),
    dict(layout="one-door", heading="absolute"),
    dict(layout="one-door", action_type="discrete", k_neighbours=0, n_walls=0),
])
def test_parallel_api(kw):
    parallel_api_test(parallel_env(**FAST, **kw), num_cycles=300)  # unpatched: the official checker


def test_parallel_seed():
    parallel_seed_test(lambda: parallel_env(**FAST), num_cycles=50)


def test_aec_api_seed_and_render():
    api_test(official_aec(**FAST), num_cycles=50)
    api_test(aec_env(**FAST), num_cycles=50)
    seed_test(lambda: aec_env(**FAST), num_cycles=50)
    render_test(lambda render_mode=None: aec_env(render_mode=render_mode, **FAST))


def test_max_cycles_and_state():
    max_cycles_test(pedestrians_module)  # the module's defaults: N = 200
    state_test(aec_env(**FAST), parallel_env(**FAST), num_cycles=10)


def test_registry_and_metadata():
    import importlib

    import pettingzoo

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # re-import must not warn about overriding
        importlib.reload(evacgym)
    e = pettingzoo.make("parallel", "evacgym/Pedestrians-v0", **FAST)
    assert e.max_cycles == 3000
    obs, infos = e.reset(seed=0)
    assert set(obs) == set(e.possible_agents) == set(infos) and len(e.possible_agents) == 20
    a = pettingzoo.make("aec", "evacgym/Pedestrians-v0", **FAST)
    a.reset(seed=0)
    assert a.agent_selection == "pedestrian_0"
    md = e.metadata
    assert md["name"] and md["is_parallelizable"] and set(md["render_modes"]) == {"human", "rgb_array"}
    assert e.observation_space("pedestrian_3") is e.observation_space("pedestrian_3")
    assert e.action_space("pedestrian_3") is e.action_space("pedestrian_3")
    img = parallel_env(**FAST, render_mode="rgb_array")
    img.reset(seed=0)
    pic = img.render()
    assert pic.dtype == np.uint8 and pic.ndim == 3 and pic.shape[2] == 3 and (pic < 255).any()
    st = e.state()
    assert e.state_space.contains(st)


# ------------------------------------------------------------------------------- determinism
def _random_policy(e, seed):
    rng = np.random.default_rng(seed)

    def pol(obs):
        return {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in obs}

    return pol


def test_multi_step_determinism():
    """parallel_seed_test only compares the first step: compare whole episodes here."""
    e1, e2 = parallel_env(**FAST), parallel_env(**FAST)
    s1 = run_episode(e1, _random_policy(e1, 7), seed=11, max_steps=60)
    s2 = run_episode(e2, _random_policy(e2, 7), seed=11, max_steps=60)
    assert len(s1) == len(s2) == 60
    for a, b in zip(s1, s2):
        for d1, d2 in zip(a, b):
            assert d1.keys() == d2.keys()
            for k in d1:
                if isinstance(d1[k], np.ndarray):
                    np.testing.assert_array_equal(d1[k], d2[k])
                else:
                    assert d1[k] == d2[k]
    np.testing.assert_array_equal(e1.sim.t_evac, e2.sim.t_evac)
    e3 = parallel_env(**FAST)
    s3 = run_episode(e3, _random_policy(e3, 7), seed=12, max_steps=5)
    assert not np.array_equal(s3[0][0]["pedestrian_0"], s1[0][0]["pedestrian_0"])
    # reset() without a seed continues the env's seeded sequence
    e1.reset(seed=5)
    o1, _ = e1.reset()
    e2.reset(seed=5)
    o2, _ = e2.reset()
    np.testing.assert_array_equal(o1["pedestrian_0"], o2["pedestrian_0"])


# ------------------------------------------------------------------ the engine tie: sfm_policy
@pytest.mark.parametrize("layout", ["none", "one-door", "two-door"])
def test_sfm_policy_reproduces_simulate(layout):
    n, dt = 30, 2e-4
    e = parallel_env(layout=layout, n_agents=n, dt=dt, evac_fraction=0.9)
    run_episode(e, lambda o: sfm_policy(o, e), seed=4)
    ref = simulate(Scenario(layout=layout, n_agents=n), seed=4, dt=dt, measure=())
    left = np.isfinite(ref.t_evac)
    assert ref.finished and left.sum() == ref.n_target
    np.testing.assert_allclose(e.sim.t_evac[left], ref.t_evac[left], rtol=0, atol=1e-12)
    assert e.episode_stats()["flow"] == pytest.approx(ref.flow, rel=1e-12)


def test_sfm_policy_discrete_relative_is_exact_and_absolute_is_close():
    n, dt = 20, 2e-4
    ref = simulate(Scenario(layout="none", n_agents=n), seed=2, dt=dt, measure=(), evac_fraction=1.0)
    e = parallel_env(layout="none", n_agents=n, dt=dt, action_type="discrete")
    run_episode(e, lambda o: sfm_policy(o, e), seed=2)
    np.testing.assert_allclose(e.sim.t_evac, ref.t_evac, rtol=0, atol=1e-12)
    # absolute headings: the same direction, held for the interval: close after one interval
    rel = parallel_env(layout="none", n_agents=n, dt=dt)
    ab = parallel_env(layout="none", n_agents=n, dt=dt, heading="absolute")
    o_rel, _ = rel.reset(seed=2)
    o_ab, _ = ab.reset(seed=2)
    rel.step(sfm_policy(o_rel, rel))
    ab.step(sfm_policy(o_ab, ab))
    x1, x2 = rel.sim.active(), ab.sim.active()
    assert np.abs(x1["x"] - x2["x"]).max() < 1e-2 and np.abs(x1["y"] - x2["y"]).max() < 1e-2
    assert np.abs(x1["x"] - x2["x"]).max() > 0  # not the same control: headings are frozen per interval


def test_sfm_policy_formats():
    e = parallel_env(**FAST)
    obs, _ = e.reset(seed=0)
    act = sfm_policy(obs)
    assert set(act) == set(obs) and all(np.array_equal(a, [0.0, 1.0]) for a in act.values())
    batch = np.stack(list(obs.values()))
    assert sfm_policy(batch).shape == (20, 2) and sfm_policy(batch[0]).shape == (2,)
    d = parallel_env(**FAST, action_type="discrete", n_headings=5)
    assert sfm_policy(batch, d).tolist() == [2] * 20
    with pytest.raises(ValueError, match="obs"):
        sfm_policy(np.zeros((2, 3, 4)))


# --------------------------------------------------------------------------- agents that leave
def test_agents_leave_exactly_when_they_evacuate():
    e = parallel_env(**FAST)
    obs, _ = e.reset(seed=1)
    gone: set[str] = set()
    while e.agents:
        before = list(e.agents)
        t0 = e.sim.time
        obs, rew, term, trunc, info = e.step(sfm_policy(obs, e))
        t1 = e.sim.time
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(info) == set(before)
        assert not gone & set(obs)
        for a in before:
            i = int(a.split("_")[1])
            t = e.sim.t_evac[i]
            if term[a]:
                assert t0 < t <= t1 + 1e-12 and info[a]["t_evac"] == t
                assert info[a]["r_evac"] == e.evac_bonus and a not in e.agents
                gone.add(a)
            else:
                assert math.isnan(t) and a in e.agents and info[a]["t_evac"] == 0.0 and info[a]["r_evac"] == 0
            assert rew[a] == pytest.approx(info[a]["r_evac"] + info[a]["r_time"] + info[a]["r_overlap"])
            assert e.observation_space(a).contains(obs[a])
    assert gone == set(e.possible_agents) and e.sim.n_evacuated == 20
    # a finished episode: a step with no live agent is a no-op (SuperSuit's black_death_v3 does it)
    assert e.step({}) == ({}, {}, {}, {}, {})
    assert e.step({"pedestrian_0": np.zeros(2, dtype=np.float32)}) == ({}, {}, {}, {}, {})
    with pytest.raises(ValueError, match="unknown agent"):
        e.step({"nobody": 0})


def test_actions_of_departed_agents_are_ignored():
    e1, e2 = parallel_env(**FAST), parallel_env(**FAST)
    o1, _ = e1.reset(seed=3)
    e2.reset(seed=3)
    while e1.agents:
        act = sfm_policy(o1, e1)
        extra = {a: np.array([1.0, -1.0], np.float32) for a in e1.possible_agents if a not in e1.agents}
        r1 = e1.step(act)
        r2 = e2.step({**act, **extra})
        assert r1[1] == r2[1] and r1[2] == r2[2]
        o1 = r1[0]
    np.testing.assert_array_equal(e1.sim.t_evac, e2.sim.t_evac)
    # a live agent missing from the dict follows its route at full speed
    e3 = parallel_env(**FAST)
    e3.reset(seed=3)
    while e3.agents:
        e3.step({})
    np.testing.assert_array_equal(e1.sim.t_evac, e3.sim.t_evac)


def test_action_validation_and_clipping():
    e = parallel_env(**FAST)
    e.reset(seed=0)
    with pytest.raises(ValueError, match="unknown agent"):
        e.step({"pedestrian_99": np.zeros(2)})
    with pytest.raises(ValueError, match="not finite"):
        e.step({"pedestrian_0": np.array([np.nan, 0.0])})
    with pytest.raises(ValueError, match="shape"):
        e.step({"pedestrian_0": np.zeros(3)})
    a, b = parallel_env(**FAST), parallel_env(**FAST)
    a.reset(seed=0)
    b.reset(seed=0)
    ra = a.step({x: np.array([5.0, 9.0]) for x in a.agents})
    rb = b.step({x: np.array([1.0, 1.0]) for x in b.agents})
    np.testing.assert_array_equal(ra[0]["pedestrian_0"], rb[0]["pedestrian_0"])
    d = parallel_env(**FAST, action_type="discrete")
    d.reset(seed=0)
    with pytest.raises(ValueError, match="discrete"):
        d.step({"pedestrian_0": 8})
    with pytest.raises(ValueError, match="discrete"):
        d.step({"pedestrian_0": 0.5})
    d.step({x: 7 for x in d.agents})  # the stop action: everyone wants to stand still
    v = d.sim.active()
    assert np.hypot(v["vx"], v["vy"]).mean() < 6.0


def test_stop_and_slow_actions_slow_the_crowd():
    e = parallel_env(**FAST)
    e.reset(seed=0)
    for _ in range(20):
        e.step({a: np.array([0.0, -1.0], np.float32) for a in e.agents})  # speed fraction 0
    a = e.sim.active()
    assert np.hypot(a["vx"], a["vy"]).max() < 0.2 and e.sim.n_evacuated == 0


# ------------------------------------------------------------------------ observation oracle
def _oracle(e, slot):
    """The observation of active slot ``slot`` recomputed in plain numpy."""
    sim = e.sim
    a = sim.active()
    x, y, vx, vy, st = a["x"], a["y"], a["vx"], a["vy"], a["stage"]
    seg = sim.door_segments
    _, nrm, dst, _ = e.layout.door_arrays()
    R = e.params.radius
    best = None
    for k in range(len(seg)):
        if dst[k] != st[slot]:
            continue
        tx, ty = door_target.py_func(x[slot], y[slot], *seg[k], R, 0)
        d2 = (tx - x[slot]) ** 2 + (ty - y[slot]) ** 2
        if best is None or d2 < best[0]:
            best = (d2, tx, ty)
    _, tx, ty = best
    ex, ey = np.array([tx - x[slot], ty - y[slot]]) / math.sqrt(best[0])
    rot = np.array([[ex, ey], [-ey, ex]]) if e.heading == "relative" else np.eye(2)
    rs, vd = e.sensing_radius, e.v_d
    o = [*(rot @ [tx - x[slot], ty - y[slot]] / 10.0), *(rot @ [vx[slot], vy[slot]] / vd), st[slot] / e.layout.n_stages,
         sim.overlaps()[slot] / R]
    d = np.hypot(x - x[slot], y - y[slot])
    d[slot] = np.inf
    order = [j for j in np.argsort(d, kind="stable") if d[j] < rs][: e.k_neighbours]
    for j in order:
        o += [1.0, *(rot @ [x[j] - x[slot], y[j] - y[slot]] / rs), *(rot @ [vx[j] - vx[slot], vy[j] - vy[slot]] / vd)]
    o += [0.0] * 5 * (e.k_neighbours - len(order))
    pts = []
    for w in sim.walls:
        s = w[2:] - w[:2]
        t = np.clip(np.dot([x[slot], y[slot]] - w[:2], s) / np.dot(s, s), 0, 1)
        p = w[:2] + t * s - [x[slot], y[slot]]
        if np.hypot(*p) < rs:
            pts.append((np.hypot(*p), p))
    pts.sort(key=lambda q: q[0])
    for _, p in pts[: e.n_walls]:
        o += [1.0, *(rot @ p / rs)]
    o += [0.0] * 3 * (e.n_walls - min(len(pts), e.n_walls))
    return np.array(o, dtype=np.float32), int(a["id"][slot])


@pytest.mark.parametrize("heading,layout", [("relative", "two-door"), ("absolute", "one-door")])
def test_observation_matches_numpy_oracle(heading, layout):
    e = parallel_env(n_agents=40, dt=2e-4, layout=layout, heading=heading)
    obs, _ = e.reset(seed=6)
    for _ in range(15):
        obs = e.step(sfm_policy(obs, e))[0]
    assert e.sim.overlaps().max() > 0  # some contacts to observe
    n_checked = 0
    for slot in range(0, e.sim.n_active, 3):
        if e.sim.active()["stage"][slot] >= e.layout.n_stages:
            continue  # already out: terminated, no route
        want, aid = _oracle(e, slot)
        name = f"pedestrian_{aid}"
        if name in obs:
            np.testing.assert_allclose(obs[name], want, rtol=1e-5, atol=1e-5)
            n_checked += 1
    assert n_checked > 5
    sl = e.obs_slices
    o = next(iter(obs.values()))
    assert sl["walls"].stop == len(o) == e.obs_dim == 6 + 5 * 6 + 3 * 4
    if heading == "relative":
        assert all(abs(v[1]) < 1e-6 and v[0] > 0 for v in obs.values())  # target along +x of the route frame


# ---------------------------------------------------------------------- rewards and episode end
def test_rewards_and_truncation():
    e = parallel_env(**FAST, max_cycles=3, time_penalty=0.5, overlap_penalty=0.0, evac_bonus=2.0)
    obs, _ = e.reset(seed=0)
    for k in range(3):
        obs, rew, term, trunc, info = e.step(sfm_policy(obs, e))
        assert all(r == pytest.approx(-0.5 * 0.1) for r in rew.values())
        assert all(v == (k == 2) for v in trunc.values()) and not any(term.values())
    assert e.agents == []
    h = parallel_env(**FAST, evac_fraction=0.5)
    steps = run_episode(h, lambda o: sfm_policy(o, h), seed=0)
    last = steps[-1]
    assert h.sim.n_evacuated >= 10 and any(last[3].values()) and h.agents == []
    assert sum(sum(s[2].values()) for s in steps) == h.sim.n_evacuated


def test_custom_layout_object():
    from evacgym.sfm import one_door_vestibule

    e = parallel_env(**FAST, layout=one_door_vestibule(3.0, 5.0))
    steps = run_episode(e, lambda o: sfm_policy(o, e), seed=0)
    assert e.layout.d == 3.0 and e.sim.n_evacuated == 20 and steps


def test_bad_arguments_raise_value_errors():
    for kw, match in [(dict(n_agents=0), "n_agents"), (dict(layout="atrium"), "layout"),
                      (dict(control_dt=0.00015), "control_dt"), (dict(heading="north"), "heading"),
                      (dict(action_type="discrete", n_headings=4), "n_headings"), (dict(v_d=-1.0), "v_d"),
                      (dict(evac_fraction=1.5), "evac_fraction"), (dict(max_turn=4.0), "max_turn"),
                      (dict(sensing_radius=0), "sensing_radius"), (dict(render_mode="ansi"), "render_mode"),
                      (dict(time_penalty=-1.0), "time_penalty")]:
        with pytest.raises(ValueError, match=match):
            parallel_env(**{**FAST, **kw})
