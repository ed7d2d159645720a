"""Layout builders: geometry of SPEC §1 and validation errors."""

import math

import pytest

from evacgym.sfm import DIAMETER, EXIT_WIDTH, make_layout, no_vestibule, one_door_vestibule, two_door_vestibule
from evacgym.sfm.geometry import Door, Layout, Region, Segment


def _openings(layout, x):
    return sorted((min(d.segment.y0, d.segment.y1), max(d.segment.y0, d.segment.y1))
                  for d in layout.doors if d.segment.x0 == x)


def test_no_vestibule_geometry():
    lay = no_vestibule(4)
    (lo, hi), = _openings(lay, 20.0)
    assert hi - lo == pytest.approx(EXIT_WIDTH) and (lo + hi) / 2 == pytest.approx(10)
    assert lay.n_stages == 1 and lay.exits[0].role == "exit"


def test_one_door_geometry():
    lay = one_door_vestibule(d=4, w=6)
    (lo, hi), = _openings(lay, 20.0)
    assert hi - lo == pytest.approx(6 * DIAMETER)
    x_exit = 20 + 4 * DIAMETER
    (elo, ehi), = _openings(lay, x_exit)
    assert ehi - elo == pytest.approx(EXIT_WIDTH)
    inner = lay.regions["inner_vestibule"]
    assert inner.area == pytest.approx(EXIT_WIDTH * 4 * DIAMETER)
    assert lay.spawn == Region(0, 20, 0, 20)


def test_two_door_geometry_widens_outwards():
    for w in (2, 8, 12):
        lay = two_door_vestibule(d=4, w=w)
        (l0, l1), (u0, u1) = _openings(lay, 20.0)
        assert l1 - l0 == pytest.approx(w / 2 * DIAMETER) and u1 - u0 == pytest.approx(w / 2 * DIAMETER)
        assert u0 - l1 == pytest.approx(EXIT_WIDTH)  # middle panel of length DS, fixed
        assert (l1 + u0) / 2 == pytest.approx(10)
    kinds = {s.kind for s in lay.blocking_sites}
    assert kinds == {"exit", "vestibule_door", "inside_vestibule"}


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: one_door_vestibule(d=0, w=6), "d"),
        (lambda: one_door_vestibule(d=4, w=-1), "w"),
        (lambda: one_door_vestibule(d=4, w=50), "w"),
        (lambda: two_door_vestibule(d=4, w=40), "w"),
        (lambda: two_door_vestibule(d=math.nan, w=4), "d"),
        (lambda: no_vestibule(0), "door_width"),
        (lambda: make_layout("three-door"), "layout"),
    ],
)
def test_bad_geometry_is_a_clear_value_error(call, name):
    with pytest.raises(ValueError, match=name):
        call()


def test_layout_validation():
    door = Door(Segment(1, 0, 1, 1), stage=0, role="vestibule", normal=(1.0, 0.0), name="v")
    with pytest.raises(ValueError, match="exits"):
        Layout(name="x", walls=(), doors=(door,), spawn=Region(0, 1, 0, 1))
    with pytest.raises(ValueError, match="perpendicular"):
        Door(Segment(1, 0, 1, 1), stage=0, role="exit", normal=(0.0, 1.0), name="e")
