"""Routing (SPEC §2): each agent heads for the nearest door of its stage, aiming at the closest
point of the door line kept ``R`` inside the jambs; the kernel's tables follow ``set_door``."""

import math

import numpy as np
import pytest

from evacgym.sfm import SFMParams, make_layout
from evacgym.sfm.routing import door_geometry, desired_direction, routing_code, stage_doors

R = SFMParams.paper().radius


def reference_direction(p, stage, seg, nrm, door_stage, rule):
    """The rule in plain numpy: nearest target point over the stage's doors."""
    best, out = math.inf, None
    for k in np.nonzero(door_stage == stage)[0]:
        a, b = seg[k, :2], seg[k, 2:]
        length = np.linalg.norm(b - a)
        if rule == "centre" or length <= 2 * R:
            target = (a + b) / 2
        else:
            u = (b - a) / length
            target = a + np.clip(np.dot(p - a, u), R, length - R) * u
        d = target - p
        if np.dot(d, d) < best:
            best, out = np.dot(d, d), d / np.linalg.norm(d)
    return out


@pytest.mark.parametrize("layout", ["none", "one-door", "two-door"])
@pytest.mark.parametrize("rule", ["nearest", "centre"])
def test_kernel_matches_the_rule(layout, rule, rng):
    lay = make_layout(layout)
    seg, nrm, door_stage, _ = lay.door_arrays()
    # move one door, as set_door does, to check the tables are computed from the current lines
    seg = seg.copy()
    seg[0, 1] += 0.3
    geo = np.zeros((len(seg), 7))
    door_geometry(seg, geo)
    sd = stage_doors(door_stage, lay.n_stages)
    xmin, xmax, ymin, ymax = lay.bounds()
    for _ in range(300):
        p = rng.uniform([xmin, ymin], [xmax, ymax])
        stage = int(rng.integers(0, lay.n_stages))
        ex, ey = desired_direction.py_func(p[0], p[1], stage, 0, geo, nrm, sd, lay.n_stages, R, routing_code(rule))
        np.testing.assert_allclose([ex, ey], reference_direction(p, stage, seg, nrm, door_stage, rule), atol=1e-12)
    # past the exit: along the exit's normal
    k = int(np.nonzero(door_stage == lay.n_stages - 1)[0][0])
    assert desired_direction.py_func(0.0, 0.0, lay.n_stages, k, geo, nrm, sd, lay.n_stages, R, 0) == tuple(nrm[k])


def test_stage_doors_lists_each_stage_in_door_order():
    sd = stage_doors(np.array([0, 0, 1]), 2)
    assert sd.tolist() == [0, 2, 3, 0, 1, 2]
    sd = stage_doors(np.array([1, 0, 1]), 2)
    assert sd.tolist() == [0, 1, 3, 1, 0, 2]
