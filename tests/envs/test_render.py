"""Rendering: overlap oracle, frames coloured by overlap, fixed frame shapes, GIF/MP4 saving, human mode."""

import matplotlib
import numpy as np
import pytest

from evacgym.envs.design import VestibuleDesignEnv
from evacgym.envs.door_control import DoorControlEnv
from evacgym.envs.render import SceneRenderer, agent_overlaps, record_episode, save_video

matplotlib.use("Agg")

SMALL = dict(n_agents=20, dt=5e-4, time_limit=3.0)


def test_agent_overlaps_oracle():
    walls = np.array([[0.0, 0.0, 0.0, 10.0]])  # the wall x = 0
    x = np.array([1.0, 1.36, 0.2, 5.0, -0.1])
    y = np.array([5.0, 5.0, 2.0, 5.0, 10.1])
    o = agent_overlaps(x, y, walls, 0.23)
    # Pair 0-1 at 0.36 m overlaps by 0.1; agent 2 is 0.2 m from the wall (0.03); agent 3 is free;
    # agent 4 is 0.1414 m from the wall's end point (a jamb) and overlaps it by 0.0886.
    assert o == pytest.approx([0.1, 0.1, 0.03, 0.0, 0.23 - np.hypot(0.1, 0.1)])


def _has_colour(frame, rgb, tol=12):
    """Whether the scene part of a frame (left of the colour bar) has a pixel of colour ``rgb``."""
    scene = frame[:, : int(0.75 * frame.shape[1])]
    return bool((np.abs(scene.astype(int) - np.array(rgb)).max(axis=2) <= tol).any())


def test_frame_colours_agents_by_overlap_and_draws_leaves():
    r = SceneRenderer((-0.5, 22.0, -0.5, 20.5), overlap_max=0.1)
    walls = np.array([[0.0, 0.0, 0.0, 20.0], [20.0, 0.0, 20.0, 9.0], [20.0, 11.0, 20.0, 20.0]])
    cmap = matplotlib.colormaps["YlOrRd"]
    hot = tuple(int(round(255 * c)) for c in cmap(1.0)[:3])
    cold = tuple(int(round(255 * c)) for c in cmap(0.0)[:3])
    free = r.frame(walls, [5.0], [5.0], [0.0])
    assert free.dtype == np.uint8 and free.ndim == 3 and free.shape[2] == 3
    assert _has_colour(free, cold) and not _has_colour(free, hot)
    pressed = r.frame(walls, [5.0, 5.36], [5.0, 5.0])  # overlaps computed: 0.1 m each
    assert _has_colour(pressed, hot)
    assert pressed.shape == free.shape
    orange = tuple(int(round(255 * c)) for c in matplotlib.colors.to_rgb("tab:orange"))
    assert not _has_colour(free, orange, tol=20)
    leaf = r.frame(walls, [], [], leaves=[(20.0, 9.0, 20.0, 11.0)])
    assert _has_colour(leaf, orange, tol=20)


def test_door_control_frames_have_one_shape():
    env = DoorControlEnv("two-door", render_mode="rgb_array", **SMALL)
    env.reset(seed=0)
    frames = [env.render()]
    for a in ([-1, 1], [-1, -1], [1, 1]):
        env.step(np.array(a, dtype=np.float32))
        frames.append(env.render())
    assert len({f.shape for f in frames}) == 1 and frames[0].dtype == np.uint8
    assert frames[0].shape[0] > 200 and frames[0].shape[1] >= 400
    assert not np.array_equal(frames[0], frames[1])  # agents moved, a leaf slid
    env.close()
    env.close()  # closing twice is fine


def test_design_frames_before_and_after_the_step():
    env = VestibuleDesignEnv(render_mode="rgb_array", n_agents=20, dt=5e-4, time_limit=20.0, d_bounds=(2.0, 5.0))
    env.reset(seed=0)
    before = env.render()
    env.step(env.action_from_design(5.0, 6.0))
    after = env.render()
    assert before.shape == after.shape and not np.array_equal(before, after)
    env.close()


def test_render_without_mode_warns_and_returns_none():
    env = DoorControlEnv(**SMALL)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_human_mode_runs_headless():
    env = DoorControlEnv(render_mode="human", **SMALL)
    env.reset(seed=0)
    env.step(np.array([1.0], dtype=np.float32))
    assert env.render() is None
    env.close()


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_record_episode_saves_a_video(tmp_path, suffix):
    import imageio.v3 as iio

    env = DoorControlEnv(render_mode="rgb_array", n_agents=20, dt=5e-4, time_limit=2.0)
    path = tmp_path / f"episode{suffix}"
    frames = record_episode(env, path, seed=0, policy=lambda obs: np.array([-1.0], dtype=np.float32))
    assert len(frames) == 1 + 4  # reset + 4 steps of 0.5 s to the 2 s limit
    assert path.stat().st_size > 1000
    if suffix == ".gif":
        back = iio.imread(path, index=None)
        assert back.shape[0] == len(frames) and back.shape[1:3] == frames[0].shape[:2]
    else:
        assert sum(1 for _ in iio.imiter(path, plugin="FFMPEG")) == len(frames)


def test_save_video_checks_its_input(tmp_path):
    f = np.zeros((20, 30, 3), np.uint8)
    with pytest.raises(ValueError, match="path"):
        save_video([f], tmp_path / "x.txt")
    with pytest.raises(ValueError, match="frames"):
        save_video([], tmp_path / "x.gif")
    with pytest.raises(ValueError, match="frames"):
        save_video([f, np.zeros((10, 30, 3), np.uint8)], tmp_path / "x.gif")
    with pytest.raises(ValueError, match="fps"):
        save_video([f], tmp_path / "x.gif", fps=0)
    with pytest.raises(ValueError, match="render_mode"):
        record_episode(DoorControlEnv(**SMALL), tmp_path / "x.gif")
