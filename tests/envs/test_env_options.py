"""The environments' grouped settings (``reward=``, ``crowd=``, ``episode=``, ...) and the flat
keyword options folded into them (issue 21): the same env either way, one-line errors for an
unknown keyword and for a keyword that contradicts its group."""

from __future__ import annotations

import gymnasium as gym
import pytest

import evacgym  # noqa: F401  (registers the envs)
from evacgym.envs import (Crowd, CrowdContext, DesignReward, DoorMotion, Episode, EvacuatedReward, PedestrianEpisode,
                          PedestrianReward, Sensing, Steering, TimeReward)
from evacgym.envs.design import DesignEnv, VestibuleDesignEnv
from evacgym.envs.door_control import DoorControlEnv
from evacgym.envs.pedestrians import PedestrianEvacuationEnv

DOOR_FLAT = dict(n_agents=20, v_d=5.0, dt=5e-4, time_limit=10.0, evac_fraction=0.8, panel_speed=0.4, front_depth=1.5,
                 reward="evacuated", evac_weight=2.0, time_weight=0.1, overlap_weight=3.0)
DOOR_GROUPED = dict(crowd=Crowd(v_d=5.0, n_agents=20), numerics={"dt": 5e-4}, episode=Episode(10.0, 0.8),
                    panels=DoorMotion(panel_speed=0.4, front_depth=1.5),
                    reward=EvacuatedReward(evac_weight=2.0, overlap_weight=3.0, time_weight=0.1))
DOOR_ATTRS = ("n_agents", "v_d", "dt", "time_limit", "evac_fraction", "panel_speed", "panel_update", "front_depth",
              "reward_kind", "evac_weight", "time_weight", "overlap_weight", "time_scale", "n_target")


def test_door_control_flat_keywords_and_groups_build_the_same_env():
    flat, grouped = DoorControlEnv(**DOOR_FLAT), DoorControlEnv(**DOOR_GROUPED)
    for a in DOOR_ATTRS:
        assert getattr(flat, a) == getattr(grouped, a), a
    assert flat.n_agents == 20 and flat.reward_kind == "evacuated" and flat.evac_weight == 2.0
    assert flat.crowd == grouped.crowd and flat.episode == grouped.episode and flat.panels == grouped.panels


def test_gymnasium_make_still_takes_the_flat_keywords():
    env = gym.make("evacgym/DoorControl-v1", **DOOR_FLAT).unwrapped
    assert (env.n_agents, env.dt, env.reward_kind) == (20, 5e-4, "evacuated")
    v0 = gym.make("evacgym/DoorControl-v0", n_agents=20, time_scale=10.0).unwrapped  # the trainer passes every weight
    assert v0.reward_kind == "evacuated"
    design = gym.make("evacgym/VestibuleDesign-v0", n_agents=20, dt=5e-4, time_limit=30.0, reference=None,
                      flow_weight=2.0, context={"v_d": ("uniform", 2.0, 6.0)}).unwrapped
    assert (design.n_agents, design.dt, design.time_limit, design.reference, design.flow_weight) == (
        20, 5e-4, 30.0, None, 2.0)
    assert design.context["v_d"] == ("uniform", 2.0, 6.0)


def test_design_groups_match_flat_keywords():
    flat = DesignEnv("two-door", n_agents=30, v_d=4.0, v_d_bounds=(1.0, 5.0), reference=None, overlap_weight=0.0,
                     time_limit=50.0, threads=1)
    grouped = DesignEnv("two-door", crowd=CrowdContext(v_d=4.0, n_agents=30, v_d_bounds=(1.0, 5.0)),
                        reward=DesignReward(reference=None, overlap_weight=0.0), episode={"time_limit": 50.0},
                        numerics={"threads": 1})
    for a in ("n_agents", "v_d", "v_d_bounds", "reference", "flow_weight", "overlap_weight", "time_limit", "threads"):
        assert getattr(flat, a) == getattr(grouped, a), a
    plain = DesignEnv("two-door", crowd=Crowd(n_agents=30), reference=None)  # a Crowd without draws works too
    assert plain.n_agents == 30 and plain.context == {"v_d": None, "n_agents": None}
    assert VestibuleDesignEnv(crowd={"n_agents": 40}).n_agents == 40


def test_pedestrians_groups_match_flat_keywords():
    flat = PedestrianEvacuationEnv(n_agents=10, dt=2e-4, heading="absolute", k_neighbours=3, n_walls=2,
                                   evac_bonus=2.0, max_cycles=50, evac_fraction=0.5)
    grouped = PedestrianEvacuationEnv(crowd=Crowd(n_agents=10), numerics={"dt": 2e-4},
                                      steering=Steering(heading="absolute"), sensing=Sensing(k_neighbours=3, n_walls=2),
                                      reward=PedestrianReward(evac_bonus=2.0), episode=PedestrianEpisode(50, 0.5))
    for a in ("n_agents", "dt", "heading", "k_neighbours", "n_walls", "obs_dim", "evac_bonus", "max_cycles",
              "evac_fraction", "routing"):
        assert getattr(flat, a) == getattr(grouped, a), a
    assert flat.obs_dim == 6 + 5 * 3 + 3 * 2


@pytest.mark.parametrize("make", [lambda **kw: DoorControlEnv(**kw), lambda **kw: DesignEnv(**kw),
                                  lambda **kw: PedestrianEvacuationEnv(**kw)])
def test_an_unknown_keyword_is_one_line_naming_it(make):
    with pytest.raises(TypeError, match=r"unknown keyword\(s\) 'n_agentz'.*options are .*n_agents") as err:
        make(n_agentz=20)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("make, kw, name", [
    (DoorControlEnv, dict(reward=TimeReward(time_scale=5.0), time_scale=10.0), "time_scale"),
    (DoorControlEnv, dict(crowd=Crowd(n_agents=10), n_agents=20), "n_agents"),
    (DoorControlEnv, dict(episode={"time_limit": 30.0}, time_limit=40.0), "time_limit"),
    (DoorControlEnv, dict(numerics={"dt": 1e-3}, dt=5e-4), "dt"),
    (DesignEnv, dict(reward=DesignReward(flow_weight=2.0), flow_weight=1.0), "flow_weight"),
    (DesignEnv, dict(crowd=CrowdContext(v_d=3.0), v_d=4.0), "v_d"),
    (PedestrianEvacuationEnv, dict(sensing=Sensing(k_neighbours=2), k_neighbours=3), "k_neighbours"),
    (PedestrianEvacuationEnv, dict(steering={"heading": "absolute"}, heading="relative"), "heading"),
])
def test_a_keyword_contradicting_its_group_is_one_line(make, kw, name):
    with pytest.raises(ValueError, match=rf"{name}=.* conflicts with") as err:
        make(**kw)
    assert "\n" not in str(err.value)


def test_agreeing_values_are_no_conflict():
    env = DoorControlEnv(reward=TimeReward(time_scale=5.0), time_scale=5, n_agents=10, crowd=Crowd(n_agents=10))
    assert env.time_scale == 5.0 and env.n_agents == 10


def test_group_errors():
    with pytest.raises(ValueError, match="evac_weight apply to reward='evacuated' only"):
        DoorControlEnv(reward=TimeReward(), evac_weight=2.0)
    with pytest.raises(ValueError, match="time_scale apply to reward='time' only"):
        DoorControlEnv(reward="evacuated", time_scale=5.0)
    with pytest.raises(ValueError, match=r"panels has no field\(s\) 'speed'"):
        DoorControlEnv(panels={"speed": 1.0})
    with pytest.raises(TypeError, match=r"episode must be Episode\(\.\.\.\)"):
        DoorControlEnv(episode=(10.0, 0.9))
    with pytest.raises(ValueError, match="n_agents must be"):  # the env still checks the ranges
        DoorControlEnv(crowd=Crowd(n_agents=0))
    with pytest.raises(ValueError, match="crowd.params applies to Pedestrians-v0 only"):
        DoorControlEnv(crowd=Crowd(params=object()))
