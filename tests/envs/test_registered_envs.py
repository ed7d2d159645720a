"""Every registered evacgym id, as gymnax tests its registry: each makes with ``gym.make`` and
passes Gymnasium's own ``check_env`` (unpatched), and its episode runs to the end on tiny settings."""

from __future__ import annotations

import contextlib
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import evacgym  # noqa: F401  (registers the envs)

IDS = sorted(i for i in gym.envs.registration.registry if i.startswith("evacgym/"))
TINY = {"n_agents": 12, "time_limit": 20.0}


def test_the_registry_holds_the_documented_ids():
    assert IDS == ["evacgym/Design-v0", "evacgym/DoorControl-v0", "evacgym/DoorControl-v1", "evacgym/DoorControl-v2",
                   "evacgym/VestibuleDesign-v0", "evacgym/VestibuleDesign-v1"]


@pytest.mark.parametrize("new, old", [("evacgym/VestibuleDesign-v1", "evacgym/VestibuleDesign-v0"),
                                      ("evacgym/DoorControl-v2", "evacgym/DoorControl-v1")])
def test_the_paper_task_ids_are_the_old_ones_under_the_paper_reading(new, old):
    from evacgym.sfm.readings import PAPER_READING, READINGS

    a, b = gym.spec(new), gym.spec(old)
    assert a.entry_point == b.entry_point and a.vector_entry_point == b.vector_entry_point
    assert a.max_episode_steps == b.max_episode_steps
    # VestibuleDesign takes the paper's layouts only; DoorControl resolves "auto" per layout
    want = PAPER_READING if "Vestibule" in new else "auto"
    assert a.kwargs == {**b.kwargs, "reading": want} and "reading" not in b.kwargs
    assert PAPER_READING in READINGS and PAPER_READING != "spec"
    assert evacgym._PAPER_READING == PAPER_READING  # registration spells it without importing the engine
    env = gym.make(new, **TINY)
    assert env.unwrapped.reading == PAPER_READING
    env.close()
    env = gym.make(new, reading="spec", **TINY)  # the id's reading is a default, overridable
    assert env.unwrapped.reading == "spec"
    env.close()


def test_door_control_v2_keeps_the_engine_options_outside_the_paper_layouts():
    """The trainers' and compare's rule (task_reading): building is not the paper's scene."""
    from evacgym.sfm.readings import task_reading

    env = gym.make("evacgym/DoorControl-v2", layout="building", **TINY)
    assert env.unwrapped.reading is None is task_reading("building")
    env.close()
    env = gym.make("evacgym/DoorControl-v2", layout="two-door", **TINY)
    assert env.unwrapped.reading == task_reading("two-door") == "exit-slip"
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_only_the_superseded_ids_warn_that_they_are_out_of_date(env_id):
    old = env_id in ("evacgym/DoorControl-v0", "evacgym/DoorControl-v1", "evacgym/VestibuleDesign-v0")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym.make(env_id, **TINY).close()
    out_of_date = [w for w in caught if "out of date" in str(w.message)]
    assert bool(out_of_date) == old, [str(w.message) for w in caught]


@pytest.mark.parametrize("env_id", IDS)
def test_every_registered_env_passes_the_checker_and_ends(env_id):
    with pytest.warns(Warning) if env_id.endswith("DoorControl-v0") else contextlib.nullcontext():
        env = gym.make(env_id, **TINY)  # DoorControl-v0 is deprecated in favour of v1 (a warning)
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=0)
    for _ in range(10_000):
        _, reward, term, trunc, _ = env.step(env.action_space.sample())
        assert np.isfinite(reward)
        if term or trunc:
            break
    else:
        pytest.fail(f"{env_id}: no episode end in 10 000 steps")
    env.close()

