"""The typed engine core gives bit for bit the results of engine 0.2.x (fixture written by 0.2.x,
see ``tests/engine_cases.py``): three layouts, both integrators, plain / cell-sorted with removal
at the line / controlled (desire overrides, a panel and a moved door), serial and parallel."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

import engine_cases as cases

FIXTURE = np.load(pathlib.Path(__file__).parents[1] / "data" / "engine_0_2.npz")


@pytest.mark.parametrize("parallel", [False, True], ids=["serial", "parallel"])
@pytest.mark.parametrize("name", cases.case_names())
def test_same_bits_as_engine_0_2(name, parallel):
    got = cases.run_case(name, parallel)
    for key, value in got.items():
        ref = FIXTURE[f"{name}|{key}"]
        assert value.dtype == ref.dtype and value.shape == ref.shape, key
        assert np.array_equal(value, ref, equal_nan=True), f"{name}: {key} differs"


@pytest.mark.parametrize("layout", list(cases.LAYOUTS))
def test_measurements_same_bits_as_engine_0_2(layout):
    got = cases.run_measured(layout)
    for key, value in got.items():
        assert np.array_equal(value, FIXTURE[f"measured|{layout}|{key}"], equal_nan=True), key
