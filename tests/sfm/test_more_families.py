"""The obstacle, free-vestibule and building families: they build at their defaults and at every
corner of their design box, they evacuate in a short run, and their figures are drawn."""

from __future__ import annotations

import itertools
import pathlib

import numpy as np
import pytest

from evacgym.sfm import SFMParams, Simulation, simulate
from evacgym.sfm.families import family_names, get_family
from evacgym.sfm.layouts import one_door_vestibule
from evacgym.sfm.more_families import BUILDING_PLAN, PILLAR_SIDES, draw_family

NEW = ("obstacle", "free-vestibule", "building")


def _corners(fam):
    lo, hi = fam.box()
    for bits in itertools.product((0, 1), repeat=len(lo)):
        yield {p.name: float(hi[i] if b else lo[i]) for i, (p, b) in enumerate(zip(fam.params, bits))}


def test_the_new_families_are_registered_after_the_papers():
    names = family_names()
    assert names[:3] == ("none", "one-door", "two-door")
    assert all(n in names for n in NEW)
    assert len(get_family("free-vestibule").params) == 5 and len(get_family("building").params) >= 6
    assert get_family("building").routing == "field"


@pytest.mark.parametrize("name", NEW)
def test_builds_at_the_default_and_every_corner_of_the_design_box(name):
    fam = get_family(name)
    lays = [fam.build()] + [fam.build(c) for c in _corners(fam)]
    for lay in lays:
        assert lay.name == name and lay.exits
        for kind in fam.blocking_kinds:
            assert any(s.kind == kind for s in lay.blocking_sites), kind
        if fam.density_region:
            assert fam.density_region in lay.regions


def test_the_pillar_is_outside_every_spawn_area():
    fam = get_family("obstacle")
    for c in [fam.defaults(), *_corners(fam)]:
        lay = fam.build(c)
        pillar = np.array([w.as_array() for w in lay.walls[-PILLAR_SIDES:]])
        px, py = pillar[:, [0, 2]].ravel(), pillar[:, [1, 3]].ravel()
        for part in lay.spawns:
            inside = ((px > part.xmin) & (px < part.xmax) & (py > part.ymin) & (py < part.ymax))
            assert not inside.any(), (c, part)
        assert sum(p.area for p in lay.spawns) > 0.9 * 400.0  # the room less the pillar's square


def test_free_vestibule_default_is_the_papers_one_door_optimum_and_a_second_door_adds_one():
    fam = get_family("free-vestibule")
    lay, ref = fam.build(), one_door_vestibule(4.0, 6.0)
    assert lay.walls == ref.walls and lay.doors == ref.doors and lay.blocking_sites == ref.blocking_sites
    two = fam.build(offset=-8.0, w2=4.0, offset2=8.0)
    inner = [d for d in two.doors if d.role != "exit"]
    assert [d.name for d in inner] == ["vestibule", "vestibule_2"]
    assert inner[0].width == pytest.approx(6 * 0.46) and inner[1].width == pytest.approx(4 * 0.46)
    assert inner[0].centre[1] == pytest.approx(10.0 - 8 * 0.46)
    merged = fam.build(w=6.0, offset=0.0, w2=6.0, offset2=3.0)  # overlapping: one opening
    (door,) = [d for d in merged.doors if d.role != "exit"]
    assert door.segment.y0 == pytest.approx(10.0 - 3 * 0.46) and door.segment.y1 == pytest.approx(10.0 + 6 * 0.46)


def test_building_widths_share_the_budget():
    fam = get_family("building")
    rng = np.random.default_rng(1)
    lo, hi = fam.box()
    for _ in range(5):
        x = dict(zip(fam.param_names, rng.uniform(lo, hi)))
        lay = fam.build(x)
        doors = {s.name: s.line.length for s in lay.blocking_sites}
        assert sum(doors.values()) == pytest.approx(9.0)
        assert min(doors.values()) >= 1.0 - 1e-9
        assert doors["door_a"] > doors["door_b"] if x["share_a"] > x["share_b"] else doors["door_a"] <= doors["door_b"]
        assert lay.doors[0].centre[0] == pytest.approx(x["x_west"])


@pytest.mark.parametrize("name,n", [("obstacle", 30), ("free-vestibule", 30)])
def test_a_short_run_evacuates_agents(name, n):
    fam = get_family(name)
    r = simulate(fam.build(), seed=1, n_agents=n, time_limit=20.0, routing=fam.routing)
    assert r.evacuated > n // 3


def test_building_evacuates_completely_with_the_floor_field():
    fam = get_family("building")
    r = simulate(fam.build(), seed=2, n_agents=30, evac_fraction=1.0, time_limit=120.0, routing="field")
    assert r.finished and r.evacuated == 30
    start = Simulation(fam.build(), SFMParams.paper(), seed=2, n_agents=30).initial_positions
    assert (start[:, 1] < 10.0).all()  # in the rooms, 10 in each
    assert [int(((start[:, 0] > a) & (start[:, 0] < a + 10)).sum()) for a in (0, 10, 20)] == [10, 10, 10]


def test_building_plan_is_package_data():
    import tomllib

    assert BUILDING_PLAN.endswith("data/building.toml")
    with open(BUILDING_PLAN, "rb") as fh:
        assert tomllib.load(fh)["name"] == "building"
    text = open(str(pathlib.Path(__file__).parents[2] / "pyproject.toml")).read()
    assert '"sfm/data/*.toml"' in text


@pytest.mark.parametrize("name", NEW)
def test_figure_is_written(name, tmp_path):
    out = tmp_path / f"{name}.png"
    draw_family(name, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
