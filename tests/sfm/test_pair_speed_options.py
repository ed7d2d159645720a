"""Less work per pair (issue 23): ``Numerics.social_exp`` (how ``e^{g/B}`` is evaluated) and
``Numerics.far_list`` (near and far pairs in lists of their own with ``far_every > 1``), each
against ``math.exp`` / the brute-force forces / the path it replaces (the fixtures of each engine
version's defaults are ``test_engine_bitwise.py``). ``_run``'s baseline is engine 0.2.x's default
(``math.exp``, no multiple time stepping, one list); each test names what it changes."""

from __future__ import annotations

import math
import platform

import numba as nb
import numpy as np
import pytest

from evacgym.sfm import Numerics, SFMParams, Simulation, make_layout, one_door_vestibule
from evacgym.sfm.forces import SOCIAL_EXPS, exp_inline, exp_table

from test_kernel_reference import crowded_state, reference_forces

P = SFMParams.paper()
#: ``exp_table``'s stated bound on its relative error against ``math.exp`` (``r⁴/24``, ``|r| ≤ ln2/256``).
TABLE_REL = 2.5e-12


def _glibc_fma() -> bool:
    """x86-64 Linux with glibc and an FMA unit: where glibc's ``exp`` is the ``__exp_fma`` variant
    that :func:`exp_inline` reproduces bit for bit."""
    if platform.system() != "Linux" or platform.machine() != "x86_64" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        with open("/proc/cpuinfo") as f:
            return " fma " in f.read().replace("\n", " ")
    except OSError:
        return False


GLIBC_FMA = _glibc_fma()


@nb.njit(cache=False)
def _apply(xs, code):
    out = np.empty_like(xs)
    for i in range(xs.shape[0]):
        x = xs[i]
        out[i] = math.exp(x) if code == 0 else (exp_inline(x) if code == 1 else exp_table(x))
    return out


def _arguments() -> np.ndarray:
    """``g/B`` over and beyond what the engine evaluates (cutoffs up to 1.6 m at B = 0.08 m, overlaps
    up to 0.24 m), random and on a grid, plus the edge cases of the algorithm."""
    rng = np.random.default_rng(23)
    edge = [0.0, -0.0, 1e-300, -1e-300, 2.0 ** -60, -(2.0 ** -60), 511.99, -511.99, 512.0, -600.0, 700.0, -745.5,
            math.log(2) / 256, -math.log(2) / 256, math.inf, -math.inf, math.nan]
    return np.concatenate([rng.uniform(-20.0, 3.0, 1_500_000), rng.uniform(-0.01, 0.01, 100_000),
                           np.linspace(-20.0, 3.0, 400_001), np.array(edge)])


def test_inline_exp_is_math_exp_to_the_last_bit_on_glibc_and_within_one_ulp_everywhere():
    xs = _arguments()
    ref, got = _apply(xs, 0), _apply(xs, 1)
    fin = np.isfinite(ref) & (ref > 0)
    assert np.isnan(got[np.isnan(ref)]).all() and np.array_equal(got[~np.isnan(ref)] == 0, ref[~np.isnan(ref)] == 0)
    assert np.max(np.abs(got[fin] / ref[fin] - 1.0)) <= 2.3e-16  # both are within 0.51 ulp of e^x
    if GLIBC_FMA:
        assert np.array_equal(got, ref, equal_nan=True), f"{int(np.sum(got != ref))} arguments differ"


def test_table_exp_is_within_its_stated_relative_error():
    xs = _arguments()
    ref, got = _apply(xs, 0), _apply(xs, 2)
    fin = np.isfinite(ref) & (ref > 0)
    rel = np.abs(got[fin] / ref[fin] - 1.0)
    assert rel.max() <= TABLE_REL
    assert rel.max() > 1e-14  # it is a cheaper approximation, not a copy of the exact one
    beyond = ~np.isfinite(xs) | (np.abs(xs) >= 512)
    assert np.array_equal(got[beyond], ref[beyond], equal_nan=True)  # out of range: math.exp itself


@pytest.mark.parametrize("how", SOCIAL_EXPS)
def test_forces_of_each_exponential_match_the_brute_force_reference(how, rng):
    layout = one_door_vestibule(4, 6)
    for _ in range(2):
        x, v = crowded_state(rng, 60, np.array([19.0, 10.0]), 0.8)
        x[:, 0] = np.minimum(x[:, 0], 19.9)
        x[:, 1] = np.clip(x[:, 1], 0.1, 19.9)
        sim = Simulation(layout, P, positions=x, velocities=v, dt=1e-4, integrator="velocity_verlet",
                         numerics=Numerics.paper(social_exp=how))
        ref = reference_forces(layout, x, v, P, np.zeros(len(x), dtype=int))
        got = np.column_stack([sim.fx[: sim.n_active], sim.fy[: sim.n_active]])
        assert np.abs(got).max() > 1e3
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-6)


#: The baseline of ``_run``: engine 0.2.x's default numerics (0.3.0 made far_every 4, far_list and inline the default).
BASE = {"far_every": 1, "far_list": False, "social_exp": "libm"}


def _run(seed: int = 7, steps: int = 1200, **numerics) -> tuple[np.ndarray, Simulation]:
    lay = make_layout("one-door", 4, 6)
    sim = Simulation(lay, P.replace(v_d=6.0), seed=seed, n_agents=150, numerics=Numerics(**{**BASE, **numerics}))
    sim.step(steps)
    a = sim.active()
    order = np.argsort(a["id"])
    return np.concatenate([a[k][order] for k in ("x", "y", "vx", "vy")] + [sim.t_evac]), sim


@pytest.mark.skipif(not GLIBC_FMA, reason="inline exp is bit-identical to math.exp only with glibc's FMA exp")
@pytest.mark.parametrize("integrator", ["split", "velocity_verlet"])
def test_inline_exp_gives_the_default_bits(integrator):
    dt = 1e-3 if integrator == "split" else 5e-4
    a, _ = _run(integrator=integrator, dt=dt)
    b, _ = _run(integrator=integrator, dt=dt, social_exp="inline")
    assert np.array_equal(a, b, equal_nan=True)


def test_table_exp_runs_stay_close_to_the_default():
    a, _ = _run(steps=400)
    b, _ = _run(steps=400, social_exp="table")
    assert not np.array_equal(a, b, equal_nan=True)  # a different exponential: other bits
    fin = np.isfinite(a)
    assert np.max(np.abs(a[fin] - b[fin])) < 1e-6  # 0.4 s of a dense crowd: rounding-level drift


@pytest.mark.filterwarnings("ignore::evacgym.sfm.validation.AccuracyWarning")
@pytest.mark.parametrize("kw", [{}, {"parallel": True}, {"skin": 0.0}, {"reorder": True, "far_gap": 0.5},
                                {"integrator": "velocity_verlet", "dt": 5e-4, "social_exp": "table"}],
                         ids=["serial", "parallel", "skin0", "reorder-gap0.5", "vv-table"])
def test_far_list_gives_the_same_bits_as_the_whole_list(kw):
    a, sa = _run(far_every=4, **kw)
    b, sb = _run(far_every=4, far_list=True, **kw)
    assert np.array_equal(a, b, equal_nan=True)
    # the far impulses of the last far evaluation, too
    n = sa.n_active
    assert np.array_equal(sa._scratch.ffx[:n], sb._scratch.ffx[:n])
    assert np.array_equal(sa._scratch.ffy[:n], sb._scratch.ffy[:n])
    # and the near pass really walks fewer pairs than the whole half list (the far pass: no more)
    s = sb._scratch
    whole = int(sb.stats()["pairs"])
    assert 0 < s.nb_start[n] < whole and 0 < s.far_start[n] <= whole


def _listed(start: np.ndarray, partners: np.ndarray, n: int) -> set[tuple[int, int]]:
    return {(i, int(partners[k])) for i in range(n) for k in range(start[i], start[i + 1])}


def test_near_and_far_lists_hold_every_pair_their_pass_needs_until_the_next_build():
    """Oracle: by brute force over all pairs at every step, each pair within the near pass's reach
    (gap < far_gap) is in the near list, and each pair with a far part (gap in (far_gap − 0.1,
    social_cutoff)) in the far list."""
    lay = make_layout("one-door", 4, 6)
    sim = Simulation(lay, P.replace(v_d=6.0), seed=3, n_agents=120, numerics=Numerics(far_every=4, far_list=True))
    st = sim._settings
    checked = 0
    for _ in range(60):
        sim.step(5)
        n = sim.n_active
        x, y, r = sim._agents.x[:n], sim._agents.y[:n], sim._agents.rad[:n]
        gap = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :]) - (r[:, None] + r[None, :])
        i, j = np.nonzero(np.triu(np.ones((n, n), dtype=bool), 1))
        near = _listed(sim._scratch.nb_start, sim._scratch.nb_j, n)
        far = _listed(sim._scratch.far_start, sim._scratch.far_j, n)
        g = gap[i, j]
        need_near = {(int(a), int(b)) for a, b in zip(i[g < st.far_gap1], j[g < st.far_gap1])}
        sel = (g > st.far_gap0) & (g < st.cutoff)
        need_far = {(int(a), int(b)) for a, b in zip(i[sel], j[sel])}
        assert need_near <= near and need_far <= far
        checked += len(need_far)
    assert checked > 1000


@pytest.mark.parametrize("numerics", [{"social_exp": "inline"}, {"social_exp": "table"},
                                      {"far_every": 4, "far_list": True, "social_exp": "inline"}])
def test_same_seed_same_bits_other_seed_other_result(numerics):
    a, _ = _run(seed=5, steps=300, **numerics)
    b, _ = _run(seed=5, steps=300, **numerics)
    c, _ = _run(seed=6, steps=300, **numerics)
    assert np.array_equal(a, b, equal_nan=True)
    assert a.shape != c.shape or not np.array_equal(a, c, equal_nan=True)


def test_defaults_and_bad_values_are_one_line_errors():
    num = Numerics()
    assert num.social_exp == "inline" and num.far_list is True and num.mts == 4  # engine 0.3.0
    with pytest.raises(ValueError, match=r"^social_exp must be one of \('libm', 'inline', 'table'\), got 'fast'$"):
        Numerics(social_exp="fast")
    with pytest.raises(ValueError, match=r"^far_list must be True or False, got 'yes'$"):
        Numerics(far_list="yes")
    # far_list without multiple time stepping is accepted and does nothing (no far pass)
    a, _ = _run(steps=200)
    b, sim = _run(steps=200, far_list=True)
    assert np.array_equal(a, b, equal_nan=True) and sim._scratch.far_j.shape == (1,)


def test_results_record_the_pair_options_they_ran_with():
    """A result says which exponential and lists produced it (only where they differ from the default)."""
    from evacgym.sfm import Numerics, Scenario, simulate

    sc = Scenario(layout="one-door", d=4, w=6, n_agents=20)
    plain = simulate(sc, seed=0, time_limit=1.0, far_every=1, social_exp="libm").options
    assert "social_exp" not in plain and "far_list" not in plain and "far_every" not in plain
    default = simulate(sc, seed=0, time_limit=1.0).options
    assert (default["social_exp"], default["far_list"], default["far_every"]) == ("inline", True, 4)
    opts = simulate(sc, seed=0, time_limit=1.0,
                    numerics=Numerics(far_every=4, far_list=True, social_exp="table")).options
    assert opts["social_exp"] == "table" and opts["far_list"] is True and opts["far_every"] == 4
