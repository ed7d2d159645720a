"""Multiple time stepping (``far_every``): far social forces as impulses every k steps."""

from __future__ import annotations

import numpy as np
import pytest

from evacgym.sfm import SFMParams, Simulation
from evacgym.sfm.forces import near_weight

from conftest import open_field

P = SFMParams.paper()


def test_near_weight_is_a_smooth_switch():
    g0, g1 = 0.2, 0.3
    assert near_weight(0.1, g0, g1) == 1.0 and near_weight(0.35, g0, g1) == 0.0
    gs = np.linspace(g0, g1, 101)
    w = np.array([near_weight(g, g0, g1) for g in gs])
    assert np.all(np.diff(w) <= 0) and w[0] == pytest.approx(1.0) and w[-1] == pytest.approx(0.0)
    assert near_weight(0.25, g0, g1) == pytest.approx(0.5)


def _pair(far_every: int, gap: float) -> Simulation:
    d = 2 * P.radius + gap
    sim = Simulation(open_field(), P, positions=[[0.0, 0.0], [d, 0.0]], velocities=np.zeros((2, 2)), dt=1e-3,
                     integrator="velocity_verlet", far_every=far_every)
    sim.set_desire(speed_factor=np.zeros(2))
    return sim


@pytest.mark.parametrize("gap", [0.15, 0.25, 0.6])
def test_far_impulses_follow_every_step_forces_and_conserve_momentum(gap):
    ref, mts = _pair(1, gap), _pair(4, gap)
    for _ in range(10):
        ref.step(40)
        mts.step(40)  # a multiple of far_every: the far impulses are all in
        a, b = ref.snapshot(), mts.snapshot()
        assert b.velocities[:, 0].sum() == pytest.approx(0.0, abs=1e-12)  # third law
        sep_a = a.positions[1, 0] - a.positions[0, 0]
        sep_b = b.positions[1, 0] - b.positions[0, 0]
        assert sep_b == pytest.approx(sep_a, abs=2e-3 * max(sep_a - 2 * P.radius, 0.05))
    assert sep_a > 2 * P.radius + gap  # they did repel


def test_bad_far_settings_are_refused():
    with pytest.raises(ValueError, match="far_every"):
        Simulation(open_field(), P, n_agents=2, far_every=0)
    with pytest.raises(ValueError, match="far_gap"):
        Simulation(open_field(), P, n_agents=2, far_every=2, far_gap=5.0)
