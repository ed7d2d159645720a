"""Shared fixtures. The suite mirrors the package (``tests/sfm``, ``tests/runs``, ``tests/envs``,
``tests/agents``, ``tests/training``, ``tests/studies``) plus ``tests/contracts`` (layers, docs,
errors, the CLI); helper modules (``engine_cases``, ``pillar_family``) and ``data/`` stay here, and
this folder is put on ``sys.path`` so every test imports them by name."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pytest

from evacgym.sfm import Door, Layout, Region, Segment


def open_field(door_x: float = 1000.0) -> Layout:
    """A layout without walls: a 2 km exit line far east, so ê_d = (1, 0) for anyone near y = 0."""
    door = Door(Segment(door_x, -1000.0, door_x, 1000.0), stage=0, role="exit", normal=(1.0, 0.0), name="exit")
    return Layout(name="open", walls=(), doors=(door,), spawn=Region(-10, 10, -10, 10))


@pytest.fixture
def field():
    return open_field()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
