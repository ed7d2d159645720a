"""The building-instance generator (evacgym.sfm.building_contexts): determinism per seed, range
errors, the packaged context reproduces ``building``, generated designs build."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("shapely")

from evacgym.sfm import get_family  # noqa: E402
from evacgym.sfm.building_contexts import (DESIGN_PARAMS, LIMITS, PACKAGED, BuildingContext,  # noqa: E402
                                           BuildingContextGenerator, fractions_of, positions_of)


def test_same_seed_same_contexts_other_seed_other_contexts():
    g = BuildingContextGenerator()
    a, b, c = g.sample(6, [3, 1]), g.sample(6, [3, 1]), g.sample(6, [4, 1])
    assert a == b and a != c
    assert len(set(a)) == 6
    for ctx in a:
        for name, (lo, hi) in g.ranges.items():
            assert lo <= getattr(ctx, name) <= hi
    assert g(np.random.default_rng(7)) == g(7)


def test_exclude_gives_disjoint_sets_and_a_fixed_range_holds_still():
    g = BuildingContextGenerator({"depth": (9.5, 9.5), "n_agents": (20, 30)})
    test = g.sample(5, 0)
    train = g.sample(20, 1, exclude=test)
    assert not set(train) & set(test)
    assert {c.depth for c in train + test} == {9.5}
    assert all(20 <= c.n_agents <= 30 for c in train)


@pytest.mark.parametrize("ranges,needle", [
    ({"depth": (5.0, 9.0)}, "ranges['depth'] must be (low, high) with 6 <= low <= high <= 16 m"),
    ({"room_a": (9.0, 8.0)}, "ranges['room_a']"),
    ({"n_agents": (10.5, 20)}, "whole numbers"),
    ({"corridor": "wide"}, "ranges['corridor'] must be a pair"),
    ({"floors": (1, 2)}, "unknown context(s) ['floors']"),
    ({"n_agents": (100, 900), "room_a": (6, 6), "room_b": (6, 6), "room_c": (6, 6), "depth": (6, 6)}, "n_agents must be <="),
])
def test_bad_ranges_raise_one_line_errors_naming_the_range(ranges, needle):
    with pytest.raises(ValueError) as e:
        BuildingContextGenerator(ranges)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_bad_context_values_name_the_field():
    with pytest.raises(ValueError, match=r"^depth must be in \[6, 16\] m"):
        BuildingContext(depth=20.0)
    with pytest.raises(ValueError, match=r"^n_agents must be an integer"):
        BuildingContext(n_agents=30.5)
    assert LIMITS["n_agents"][0] >= 1


def test_the_packaged_context_is_the_packaged_building():
    b = get_family("building")
    rng = np.random.default_rng(0)
    for _ in range(3):
        x = {p.name: float(rng.uniform(p.low, p.high)) for p in b.params}
        u = fractions_of(PACKAGED, x)
        assert positions_of(PACKAGED, u) == pytest.approx({k: v for k, v in x.items() if k.startswith("x_")})
        design = dict({k: v for k, v in x.items() if k.startswith("share")}, **u)
        lb, lc = b.build(x), PACKAGED.layout(design)
        assert lb.walls == lc.walls and lb.doors == lc.doors and lb.blocking_sites == lc.blocking_sites
        assert [d.name for d in lb.doors] == [d.name for d in lc.doors]
        assert [s.name for s in lb.blocking_sites] == [s.name for s in lc.blocking_sites]
        assert [(p.xmin, p.xmax, p.ymin, p.ymax) for p in lb.spawns] == [(p.xmin, p.xmax, p.ymin, p.ymax) for p in lc.spawns]
    # the packaged family is untouched by the generator
    assert b.param_names[:5] == ("share_a", "share_b", "share_c", "share_west", "share_east")
    assert dataclasses.replace(b.build(), design={}) == dataclasses.replace(get_family("building").build(), design={})


def test_every_design_corner_builds_in_drawn_buildings():
    g = BuildingContextGenerator({"width_total": (6.0, 12.0), "room_a": (6.0, 16.0)})
    for ctx in g.sample(4, 2):
        fam = ctx.family()
        assert len(fam.params) == 10
        for bits in ((0,) * 10, (1,) * 10, (0, 1) * 5, (1, 0) * 5):
            d = {p.name: (p.high if b else p.low) for p, b in zip(DESIGN_PARAMS, bits)}
            lay = ctx.layout(d)
            assert len(lay.exits) == 2
            assert lay.exit_width == pytest.approx(sum(x.width for x in lay.exits))
            xs = positions_of(ctx, d)
            assert fam.build(dict({k: v for k, v in d.items() if k.startswith("share")}, **xs)).walls == lay.walls
