"""DoorControl-v1: API checkers, determinism, all-closed / all-open, leaf geometry, closing onto a
crowd, vector envs and the import-free ``make`` form."""

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import evacgym  # noqa: F401  (registers the environments)
from evacgym.envs._doors import VestibuleDoors, misplaced_agents
from evacgym.envs.door_control import DoorControlEnv
from evacgym.sfm import RADIUS, Scenario, Simulation, make_layout, simulate

SMALL = dict(n_agents=20, dt=5e-4, time_limit=5.0)


@pytest.mark.parametrize("layout", ["one-door", "two-door"])
@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
def test_gymnasium_check_env(layout, action_type):
    env = gym.make("evacgym/DoorControl-v1", layout=layout, action_type=action_type, **SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
def test_sb3_check_env(action_type):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = DoorControlEnv("two-door", action_type=action_type, **SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        sb3_check_env(env, warn=True)


def test_spaces_and_observation_layout():
    one = DoorControlEnv(**SMALL)
    two = DoorControlEnv("two-door", **SMALL)
    assert one.observation_space.shape == (8,) and two.observation_space.shape == (13,)
    assert one.action_space.shape == (1,) and two.action_space.shape == (2,)
    assert DoorControlEnv("two-door", action_type="discrete", **SMALL).action_space.n == 4
    obs, info = two.reset(seed=0)
    assert obs[0] == 0.0 and obs[1] == 1.0  # no time elapsed, everybody inside
    assert np.array_equal(obs[5:7], [1.0, 1.0])  # openings
    assert info["openings"] == [1.0, 1.0] and set(info["blocking_sites"]) == set(two.site_names)
    assert set(info["blocking"]) == {"exit", "vestibule_door", "inside_vestibule"}  # the engine's kinds


def test_action_decoding():
    env = DoorControlEnv("two-door", **SMALL)
    assert np.allclose(env.openings_from_action([-1, 1]), [0.0, 1.0])
    assert np.allclose(env.openings_from_action([0.0, 5.0]), [0.5, 1.0])  # clipped
    assert np.allclose(env.openings_from_action(env.action_from_openings([0.25, 0.75])), [0.25, 0.75])
    env.reset(seed=0)
    for bad in ([np.nan, 0.0], [0.0], [[0.0, 0.0, 0.0]]):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    disc = DoorControlEnv("two-door", action_type="discrete", **SMALL)
    assert [disc.openings_from_action(a).tolist() for a in range(4)] == [[0, 0], [1, 0], [0, 1], [1, 1]]
    assert disc.action_from_openings([1.0, 0.0]) == 1
    disc.reset(seed=0)
    for bad in (4, -1, 1.0, True):
        with pytest.raises(ValueError, match="action"):
            disc.step(bad)


def test_same_seed_same_episode():
    def run(seed):
        env = DoorControlEnv("two-door", **SMALL)
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(6):
            obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2))
            out += [obs, r, info]
        return out, info["sim_seed"]

    a, s1 = run(11)
    b, s2 = run(11)
    c, s3 = run(12)
    assert s1 == s2 != s3
    for x, y in zip(a, b):
        assert (np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y)
    assert not all(np.array_equal(x, y) for x, y in zip(a[::3], c[::3]))


def test_all_doors_closed_nobody_evacuates_and_truncates():
    env = DoorControlEnv("two-door", n_agents=30, dt=5e-4, time_limit=4.0, initial_opening=0.0)
    obs, _ = env.reset(seed=0)
    steps, total = 0, 0.0
    while True:
        obs, r, term, trunc, info = env.step(np.array([-1.0, -1.0]))
        steps += 1
        total += info["evacuated_in_interval"]
        if term or trunc:
            break
    assert trunc and not term and steps == 8
    assert info["evacuated"] == 0 and total == 0 and info["time"] == pytest.approx(4.0)
    assert obs[0] == pytest.approx(1.0) and obs[1] == 1.0
    a = env._sim.active()
    assert (a["stage"] == 0).all() and (a["x"] < 20.0).all()  # nobody got into the vestibule
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([1.0, 1.0]))


@pytest.mark.parametrize("layout", ["one-door", "two-door"])
def test_all_open_is_the_static_layout(layout):
    kw = dict(n_agents=30, dt=5e-4, time_limit=30.0)
    env = DoorControlEnv(layout, **kw)
    _, info = env.reset(seed=5)
    while True:
        _, _, term, trunc, info = env.step(np.ones(env.n_doors))
        if term or trunc:
            break
    assert term
    w = 6.0 if layout == "one-door" else 8.0
    res = simulate(Scenario(layout=layout, d=4.0, w=w, v_d=6.0, n_agents=30), seed=info["sim_seed"],
                   dt=5e-4, time_limit=30.0)
    assert info["flow"] == res.flow  # bit for bit: same walls, same doors, same steps
    assert info["time"] == pytest.approx(res.t_end)


@pytest.mark.parametrize("layout, w, f", [("one-door", 8.0, 0.75), ("two-door", 10.0, 0.6), ("one-door", 6.0, 0.5)])
def test_constant_opening_is_the_static_layout_of_that_width(layout, w, f):
    doors = VestibuleDoors(make_layout(layout, 4.0, w))
    static = make_layout(layout, 4.0, f * w)
    walls = doors.walls([f] * doors.n)
    assert walls.shape == static.wall_array().shape
    assert np.allclose(walls, static.wall_array(), atol=1e-12)
    lines = doors.door_lines([f] * doors.n)
    for k, seg in lines:
        assert np.allclose(seg, static.doors[k].segment.as_array(), atol=1e-12)
    full = doors.walls([1.0] * doors.n)
    assert np.array_equal(full, make_layout(layout, 4.0, w).wall_array())


def test_leaves_slide_at_the_bounded_speed():
    env = DoorControlEnv(n_agents=10, dt=5e-4, time_limit=10.0, panel_speed=0.5)
    env.reset(seed=0)
    width = 6 * 0.46
    rate = 2 * 0.5 / width  # two leaves, 0.5 m/s each
    openings = [1.0]
    for _ in range(8):
        _, _, term, trunc, info = env.step(np.array([-1.0]))
        openings.append(info["openings"][0])
        if term or trunc:
            break
    steps = np.diff(openings)
    assert np.all(steps <= 0) and np.all(-steps <= rate * 0.5 + 1e-9)
    assert openings[1] == pytest.approx(1.0 - rate * 0.5)
    assert openings[-1] == 0.0  # closed after width / (2 v) = 2.76 s


def test_closed_door_is_ignored_while_the_other_is_open():
    env = DoorControlEnv("two-door", n_agents=40, dt=5e-4, time_limit=30.0, initial_opening=[0.0, 1.0])
    env.reset(seed=1)
    while True:
        _, _, term, trunc, info = env.step(np.array([-1.0, 1.0]))
        if term or trunc:
            break
    assert term  # everybody left through the upper door
    lower = env.layout.doors[0].segment
    a = env._sim.active()
    inside = a["stage"] == 0
    # Nobody waits at the closed lower door.
    near_lower = inside & (a["x"] > 19.0) & (a["y"] < lower.y1 + 0.5) & (a["y"] > lower.y0 - 0.5)
    assert not near_lower.any()
    blocked = DoorControlEnv("two-door", n_agents=40, dt=5e-4, time_limit=30.0, initial_opening=[0.0, 1.0],
                             reroute_closed=False)
    blocked.reset(seed=1)
    segs = blocked._sim.door_segments
    assert segs[0][3] - segs[0][1] < 1e-5 and 9.0 < segs[0][1] < 11.0  # a closed line at the middle panel


@pytest.mark.parametrize("layout, speed", [("one-door", 0.5), ("one-door", 5.0), ("two-door", 1.0)])
def test_door_closing_onto_a_crowd_stays_physical(layout, speed):
    """A dense crowd at v_d = 6 m/s presses through the door; at t = 2.5 s the door closes on it."""
    env = DoorControlEnv(layout, n_agents=100, dt=2.5e-4, time_limit=9.0, panel_speed=speed)
    assert env.panel_update == pytest.approx(min(0.1, 0.05 / speed))
    env.reset(seed=3)
    touched = False
    evacuated_when_closed = None
    while True:
        close = env._sim.time >= 2.5
        _, _, term, trunc, info = env.step(-np.ones(env.n_doors) if close else np.ones(env.n_doors))
        sim = env._sim
        a = sim.active()
        assert np.isfinite(a["x"]).all() and np.isfinite(a["vx"]).all()
        assert len(misplaced_agents(sim, env.layout)) == 0  # nobody pushed through a wall or a leaf
        for x0, y0, x1, y1 in env.doors.leaves(info["openings"]):
            inside = (a["y"] > y0) & (a["y"] < y1) & (a["stage"] < sim.n_stages)
            if inside.any() and np.abs(a["x"][inside] - x0).min() < RADIUS:
                touched = True  # a leaf pressed on someone
        if max(info["openings"]) == 0.0 and evacuated_when_closed is None:
            evacuated_when_closed = info["evacuated"]
            stage0 = set(a["id"][a["stage"] == 0].tolist())
        if term or trunc:
            break
    assert trunc and touched and evacuated_when_closed is not None
    a = env._sim.active()
    # Doors shut: whoever was in the room is still in the room.
    assert stage0 <= set(a["id"][a["stage"] == 0].tolist())
    assert (a["x"][a["stage"] == 0] < 20.0).all()


def test_leaf_moves_wait_while_an_agent_is_past_a_wall_line():
    env = DoorControlEnv(n_agents=10, dt=5e-4, time_limit=10.0)
    env.reset(seed=0)
    sim = env._sim
    assert len(misplaced_agents(sim, env.layout)) == 0
    # Put agent 0 just past the inner wall, far from the door (as a crowd pressing on it could).
    slot = int(np.nonzero(sim.ids[: sim.n_active] == 0)[0][0])
    sim.x[slot], sim.y[slot], sim.vx[slot], sim.vy[slot] = 20.01, 2.0, 0.0, 0.0
    assert misplaced_agents(sim, env.layout).tolist() == [0]
    _, _, _, _, info = env.step(np.array([-1.0]))
    assert info["panel_stalls"] > 0 and info["openings"][0] > 1.0 - 2 * 0.5 / 2.76 * 0.5


def test_reward_terms_and_flow():
    env = DoorControlEnv(n_agents=20, dt=5e-4, time_limit=20.0, overlap_weight=5.0, time_weight=0.1, reward="evacuated")
    env.reset(seed=2)
    total_evac = 0
    while True:
        _, r, term, trunc, info = env.step(np.array([1.0]))
        t = info["reward_terms"]
        assert r == pytest.approx(t["evacuated"] + t["overlap"] + t["time"])
        assert t["evacuated"] == info["evacuated_in_interval"]
        assert t["overlap"] == pytest.approx(-5.0 * info["interval"] * info["mean_overlap"] / 0.46)
        assert t["time"] == pytest.approx(-0.1 * info["interval"])
        total_evac += info["evacuated_in_interval"]
        if term or trunc:
            break
    assert term and total_evac == info["n_target"] == 18
    assert info["flow"] == pytest.approx(18 / info["t_e"])


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"layout": "none"}, "layout"),
        ({"w": 0.0}, "w"),
        ({"control_interval": 0.3333}, "control_interval"),
        ({"panel_speed": 0.0}, "panel_speed"),
        ({"panel_speed": 2.0, "panel_update": 0.05}, "panel_update"),
        ({"panel_update": 1.0}, "panel_update"),
        ({"time_limit": 0.5}, "time_limit"),
        ({"initial_opening": 1.5}, "initial_opening"),
        ({"initial_opening": [1.0, 1.0]}, "initial_opening"),
        ({"action_type": "multibinary"}, "action_type"),
        ({"overlap_weight": -1}, "overlap_weight"),
        ({"n_agents": 0}, "n_agents"),
        ({"render_mode": "ansi"}, "render_mode"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        DoorControlEnv(**{**SMALL, **kwargs})


def test_reset_options():
    env = DoorControlEnv("two-door", **SMALL)
    obs, info = env.reset(seed=0, options={"sim_seed": 42, "openings": [0.5, 0.0]})
    assert info["sim_seed"] == 42 and info["openings"] == [0.5, 0.0]
    assert np.allclose(obs[5:7], [0.5, 0.0])
    ref = Simulation(env.layout, seed=42, n_agents=20)
    assert np.array_equal(env._sim.initial_positions, ref.initial_positions)
    with pytest.raises(ValueError, match="reset options"):
        env.reset(options={"seed": 1})


def test_make_vec_async_steps_and_resets():
    envs = gym.make_vec("evacgym:evacgym/DoorControl-v1", num_envs=2, vectorization_mode="async",
                        n_agents=20, dt=5e-4, time_limit=2.0)
    try:
        obs, infos = envs.reset(seed=0)
        assert obs.shape == (2, 8)
        ended = False
        for _ in range(6):  # 4 steps to the time limit, then the autoreset step
            obs, rewards, term, trunc, infos = envs.step(envs.action_space.sample())
            assert obs.shape == (2, 8) and np.isfinite(rewards).all()
            ended |= bool((term | trunc).any())
        assert ended
        obs, _ = envs.reset(seed=1)
        assert (obs[:, 0] == 0).all()
    finally:
        envs.close()


def test_import_free_make_in_a_fresh_interpreter():
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'evacgym' not in sys.modules\n"
        "env = gym.make('evacgym:evacgym/DoorControl-v1', n_agents=10, dt=5e-4, time_limit=2.0)\n"
        "obs, _ = env.reset(seed=0)\n"
        "obs, r, *_ = env.step(env.action_space.sample())\n"
        "print(type(env.unwrapped).__name__, obs.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["DoorControlEnv", "(8,)"]


def test_sb3_ppo_trains_a_few_steps():
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("evacgym/DoorControl-v1", n_envs=2, seed=0,
                        env_kwargs=dict(n_agents=10, dt=5e-4, time_limit=2.0, action_type="discrete"))
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=16)
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (2,) and all(0 <= a < 2 for a in action)
    venv.close()


@pytest.mark.parametrize("layout", ["one-door", "two-door"])
def test_a_leaf_a_rounding_error_short_of_closed_closes_the_door(layout):
    """A tiny positive opening (a sliding leaf stopping 1e-17 short of its jamb) is a closed door:
    it used to give a door line of zero length, and the engine refused it (a PPO run crashed)."""
    env = DoorControlEnv(layout=layout, n_agents=20, dt=1e-3, time_limit=5.0)
    n = len(env.doors.spans)
    for f in (1e-17, 1e-12, 5e-324):
        op = [f] + [0.5] * (n - 1)
        assert env.doors.open_span(0, f) is None
        for _, (x0, y0, x1, y1) in env.doors.door_lines(op):
            assert abs(y1 - y0) + abs(x1 - x0) > 0
    env.close()
