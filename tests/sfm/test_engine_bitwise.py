"""The engine gives bit for bit the results of each engine version's fixture, run with that
version's defaults (``tests/engine_cases.py``): engine 0.2.x (``engine_0_2.npz``, its defaults given
as keywords today) and 0.3.0 (``engine_0_3.npz``, today's defaults); three layouts, both
integrators, plain / cell-sorted with removal at the line / controlled (desire overrides, a panel
and a moved door), serial and parallel."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

import engine_cases as cases

DATA = pathlib.Path(__file__).parents[1] / "data"
FIXTURES = {v: np.load(DATA / f"engine_{v}.npz") for v in cases.VERSIONS}


@pytest.mark.parametrize("version", list(cases.VERSIONS))
@pytest.mark.parametrize("parallel", [False, True], ids=["serial", "parallel"])
@pytest.mark.parametrize("name", cases.case_names())
def test_same_bits_as_the_engine_version(name, parallel, version):
    got = cases.run_case(name, parallel, version)
    fixture = FIXTURES[version]
    for key, value in got.items():
        ref = fixture[f"{name}|{key}"]
        assert value.dtype == ref.dtype and value.shape == ref.shape, key
        assert np.array_equal(value, ref, equal_nan=True), f"{name}: {key} differs"


@pytest.mark.parametrize("version", list(cases.VERSIONS))
@pytest.mark.parametrize("layout", list(cases.LAYOUTS))
def test_measurements_same_bits_as_the_engine_version(layout, version):
    got = cases.run_measured(layout, version)
    for key, value in got.items():
        assert np.array_equal(value, FIXTURES[version][f"measured|{layout}|{key}"], equal_nan=True), key


def test_the_default_changed_the_split_runs_and_left_velocity_verlet_as_it_was():
    """0.3.0 changed only the split integrator's default (far_every 4): its fixture differs from
    0.2.x's there and equals it for velocity Verlet."""
    old, new = FIXTURES["0_2"], FIXTURES["0_3"]
    for name in cases.case_names():
        same = np.array_equal(old[f"{name}|x"], new[f"{name}|x"])
        assert same == ("velocity_verlet" in name), name
