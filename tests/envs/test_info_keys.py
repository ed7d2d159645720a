"""VestibuleDesign-v0 and DoorControl-v1 name the blocking measurements alike: the engine's kinds."""

import numpy as np

from evacgym.envs.design import VestibuleDesignEnv
from evacgym.envs.door_control import DoorControlEnv
from evacgym.sfm import make_layout
from evacgym.sfm.measure import BLOCK_KINDS


def test_blocking_keys_are_the_engines_kinds_in_both_envs():
    design = VestibuleDesignEnv(n_agents=20, dt=5e-4, time_limit=30.0)
    design.reset(seed=0, options={"seeds": [1]})
    *_, dinfo = design.step(design.action_from_design(4.0, 6.0))
    door = DoorControlEnv(n_agents=20, dt=5e-4, time_limit=10.0)
    _, rinfo = door.reset(seed=0, options={"sim_seed": 1})
    kinds = {s.kind for s in make_layout("one-door", 4.0, 6.0).blocking_sites}
    assert kinds == {"exit", "vestibule_door"} and kinds <= set(BLOCK_KINDS)
    assert set(rinfo["blocking"]) == kinds
    assert set(rinfo["blocking"]) <= set(dinfo["p_block"]) <= set(BLOCK_KINDS)
    assert "vestibule" not in rinfo["blocking"]  # a site name, not a kind: it lives in blocking_sites
    assert set(rinfo["blocking_sites"]) == {"exit", "vestibule"}


def test_kind_value_is_the_largest_cluster_over_its_sites():
    env = DoorControlEnv("two-door", n_agents=150, dt=1e-3, time_limit=30.0)
    env.reset(seed=0, options={"sim_seed": 3})
    seen = False
    for _ in range(20):
        _, _, term, trunc, info = env.step(np.array([1.0, 1.0]))
        sites = {s.name: s.kind for s in env.layout.blocking_sites}
        for kind, value in info["blocking"].items():
            assert value == max(v for name, v in info["blocking_sites"].items() if sites[name] == kind)
        seen |= any(v > 0 for v in info["blocking"].values())
        if term or trunc:
            break
    assert seen  # a crowd of 150 blocks somewhere within 10 s, so the check above was not vacuous
