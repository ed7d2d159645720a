"""Initial placement: every N up to the spawn area's capacity is placed without overlap for any
seed (the lattice fallback near the cap), and N above it is refused with the capacity named."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evacgym.cli import main
from evacgym.sfm.geometry import Region
from evacgym.sfm.initial import MAX_COVERAGE, max_agents, random_positions

R = 0.23
ROOM = Region(0.0, 20.0, 0.0, 20.0)


def test_capacity_of_the_paper_room():
    cap = max_agents(ROOM, R)
    assert cap == int(MAX_COVERAGE * 400.0 / (np.pi * R**2)) == 1083
    assert max_agents(Region(0, 0.3, 0, 0.3), R) == 0


@pytest.mark.parametrize("seed", [0, 1, 7, 1234])
def test_a_full_room_is_placed_without_overlap(seed):
    n = max_agents(ROOM, R)
    # few tries per agent: the rejection sampler alone would fail long before n (the fallback places the rest)
    pos = random_positions(np.random.default_rng(seed), n, ROOM, R, max_tries=50)
    gap = np.sqrt(((pos[:, None] - pos[None]) ** 2).sum(-1)) + np.eye(n) * 99
    assert gap.min() >= 2 * R - 1e-12
    assert pos.min() >= R - 1e-12 and pos.max() <= 20.0 - R + 1e-12
    again = random_positions(np.random.default_rng(seed), n, ROOM, R, max_tries=50)
    assert np.array_equal(pos, again)


def test_below_the_fallback_placement_is_unchanged():
    """The rejection sampler's draws are those of earlier versions when it never runs out of tries."""
    a = random_positions(np.random.default_rng(3), 200, ROOM, R)
    rng = np.random.default_rng(3)
    first = rng.uniform(R, 20 - R), rng.uniform(R, 20 - R)
    assert tuple(a[0]) == first


def test_more_than_the_capacity_is_refused_naming_it():
    with pytest.raises(ValueError, match="1083 agents"):
        random_positions(np.random.default_rng(0), 1084, ROOM, R)


def test_cli_names_n_and_the_capacity(capsys):
    assert main(["simulate", "--layout", "none", "--n", "1169", "--time-limit", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--n" in err[0] and "1083" in err[0]


def test_cli_runs_a_full_room(capsys):
    assert main(["simulate", "--json", "--layout", "none", "--n", "1083", "--time-limit", "0.05"]) == 0
    assert json.loads(capsys.readouterr().out)["n_agents"] == 1083
