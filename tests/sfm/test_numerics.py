"""One Numerics (evacgym/sfm/numerics.py): its defaults, its checks, the historical keywords folded
into it bit for bit, conflicts, and the engine's signatures kept small."""

from __future__ import annotations

import importlib
import inspect
import pathlib
import warnings
from dataclasses import fields

import numpy as np
import pytest

import evacgym.sfm
from evacgym.sfm import (DEFAULT_DT, DEFAULT_INTEGRATOR, PAPER_DT, Batch, Numerics, Scenario, Simulation,
                         make_layout, simulate, simulate_many, simulate_options)
from evacgym.sfm.numerics import NUMERICS_FIELDS, resolve_numerics
from evacgym.sfm.validation import is_validated

SCENE = Scenario(layout="one-door", d=4, w=6, n_agents=20)
FAST = dict(seed=3, time_limit=2.0)
#: The keywords simulate() took before Numerics: each still works (evaluation/sweep.py sets them).
OLD_SIMULATE_KEYWORDS = ("seed", "params", "n_agents", "dt", "time_limit", "evac_fraction", "sample_interval",
                         "measure", "record", "positions", "velocities", "stages", "initial_speed", "routing",
                         "removal_distance", "parallel", "blocking_band", "progress", "integrator", "skin",
                         "reorder", "threads", "far_every", "far_gap", "reading")


def same(a, b) -> None:
    """Two EvacuationResults equal bit for bit (wall times aside)."""
    assert np.array_equal(a.t_evac, b.t_evac, equal_nan=True)
    for k in ("sample_times", "inner_density", "overlap"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert (a.flow, a.steps, a.evacuated, a.t_end, a.max_step_m, a.dt) == (b.flow, b.steps, b.evacuated, b.t_end,
                                                                            b.max_step_m, b.dt)
    assert a.options == b.options and a.validated == b.validated


# ------------------------------------------------------------------------------------ defaults
def test_defaults_are_the_engines_validated_default_and_paper_is_the_papers():
    n = Numerics()
    assert (n.integrator, n.dt) == ("split", 1e-3) == (DEFAULT_INTEGRATOR, DEFAULT_DT)
    assert is_validated(n.integrator, n.dt, 1.0, n.mts)
    p = Numerics.paper()
    assert (p.integrator, p.dt) == ("velocity_verlet", PAPER_DT) and PAPER_DT == 1e-4
    assert p.replace(integrator="split", dt=DEFAULT_DT) == n


def test_far_every_not_given_is_the_integrators_validated_choice():
    """Engine 0.3.0: the split integrator's far social forces every 4 steps from a far list, the
    exponential inlined; velocity Verlet (the paper's, the study's reference) without multiple time
    stepping; a given far_every is kept whatever the integrator, and replace() keeps 'not given'."""
    assert (Numerics().far_every, Numerics().mts) == (None, 4)
    assert (Numerics().far_list, Numerics().social_exp) == (True, "inline")
    assert Numerics.paper().mts == 1 and Numerics(integrator="velocity_verlet", dt=5e-4).mts == 1
    assert Numerics(far_every=1).mts == 1 and Numerics(integrator="velocity_verlet", far_every=2).mts == 2
    assert Numerics(integrator="velocity_verlet").replace(integrator="split").mts == 4
    layout = SCENE.build_layout()
    assert Simulation(layout, n_agents=5).far_every == 4
    assert Simulation(layout, n_agents=5, integrator="velocity_verlet", dt=5e-4).far_every == 1
    # the paper's setting and velocity Verlet at 5e-4 stay validated (no multiple time stepping)
    for num in (Numerics(), Numerics.paper(), Numerics(integrator="velocity_verlet", dt=5e-4)):
        assert is_validated(num.integrator, num.dt, 1.0, num.mts), num
    # a far_every the numerics leave open agrees with the value it resolves to
    assert resolve_numerics(Numerics(), {"far_every": 4}, "simulate") == Numerics()
    with pytest.raises(ValueError, match="far_every=1 conflicts"):
        resolve_numerics(Numerics(), {"far_every": 1}, "simulate")
    # None means "not given", whatever the numerics' integrator
    assert resolve_numerics(Numerics.paper(), {"far_every": None, "far_gap": None}, "simulate") == Numerics.paper()


def test_a_simulation_without_numerics_runs_at_numerics_defaults():
    sim = Simulation(SCENE.build_layout(), n_agents=5)
    n = Numerics()
    assert sim.numerics == n
    for f in NUMERICS_FIELDS:
        if f == "far_every":  # resolved for the integrator (None: DEFAULT_FAR_EVERY)
            assert sim.far_every == n.mts == 4
        elif f == "far_gap":  # None: DEFAULT_FAR_GAP (0.3 m) below the 1 m cutoff
            assert n.far_gap is None and sim.far_gap == 0.3
        elif f != "reorder":  # resolved for N (None: on from 5000 agents)
            assert getattr(sim, f) == getattr(n, f), f
    assert sim.reorder is False and n.reorder is None


def test_numerics_is_frozen_hashable_and_normalised():
    n = Numerics(integrator="verlet", dt=np.float64(5e-4), far_every=np.int64(2))
    assert n.integrator == "velocity_verlet" and type(n.dt) is float and type(n.far_every) is int
    assert hash(n) == hash(Numerics(integrator="velocity_verlet", dt=5e-4, far_every=2))
    with pytest.raises(AttributeError):
        n.dt = 1e-3  # type: ignore[misc]
    assert Numerics(**n.to_dict()) == n
    assert tuple(f.name for f in fields(Numerics)) == NUMERICS_FIELDS


@pytest.mark.parametrize("field, bad", [
    ("integrator", "euler"), ("integrator", 3), ("dt", 0.0), ("dt", 0.1), ("dt", float("nan")), ("dt", "1e-3"),
    ("skin", -0.1), ("skin", 2.5), ("far_every", 0), ("far_every", 65), ("far_every", 2.0), ("far_every", True),
    ("far_gap", 0.1), ("far_gap", float("inf")), ("wall_lookup", "grid"), ("parallel", "yes"), ("parallel", 2),
    ("threads", 0), ("threads", 10**6), ("threads", True), ("reorder", "auto"),
])
def test_each_bad_value_is_a_one_line_error_naming_the_field(field, bad):
    with pytest.raises(ValueError) as e:
        Numerics(**{field: bad})
    msg = str(e.value)
    assert msg.startswith(field) and "\n" not in msg, msg
    assert repr(bad) in msg or str(bad) in msg, msg


def test_far_gap_above_the_social_cutoff_is_refused_only_when_given_with_multiple_time_stepping():
    from evacgym.sfm import SFMParams

    layout = SCENE.build_layout()
    p = SFMParams.paper(social_cutoff=0.25)
    assert Simulation(layout, p, n_agents=5, far_every=1).far_gap == 0.25  # unused, clipped
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a cutoff of 0.25 m is outside the validated table
        assert Simulation(layout, p, n_agents=5).far_gap == 0.25  # the default 0.3 m, clipped to the cutoff
        for given in (0.28, 0.3):  # a far_gap given above the cutoff is refused, 0.3 m too
            with pytest.raises(ValueError, match=r"^far_gap must be in \(0\.1, social_cutoff = 0\.25\]"):
                Simulation(layout, p, n_agents=5, numerics=Numerics(far_every=2, far_gap=given))


# ------------------------------------------------------------------- legacy keywords, bit for bit
LEGACY = [
    {},
    {"integrator": "velocity_verlet", "dt": 5e-4},
    {"dt": 1e-3, "skin": 0.05, "reorder": True, "wall_lookup": "all"},
    {"far_every": 2, "far_gap": 0.3},
]


@pytest.mark.parametrize("legacy", LEGACY, ids=lambda d: ",".join(d) or "defaults")
def test_legacy_keywords_and_numerics_give_the_same_result_bit_for_bit(legacy):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = simulate(SCENE, **FAST, **legacy)
        b = simulate(SCENE, **FAST, numerics=Numerics(**legacy))
        c = simulate(SCENE, **FAST, numerics=dict(legacy))
        d = simulate(SCENE, **FAST, numerics=Numerics(**legacy), **legacy)  # agreeing: allowed
    same(a, b)
    same(a, c)
    same(a, d)
    assert a.steps > 0


def test_results_record_the_options_they_ran_with():
    base = {"routing", "integrator", "skin", "social_cutoff", "validation"}
    r = simulate(SCENE, **FAST, numerics=Numerics(far_every=2, far_list=False, social_exp="libm"))
    assert set(r.options) == base | {"far_every", "far_gap"}
    assert (r.options["integrator"], r.options["skin"], r.options["far_every"]) == ("split", 0.2, 2)
    # engine 0.2.x's default records what it did then; 0.3.0's default says its multiple time stepping
    assert set(simulate(SCENE, **FAST, far_every=1, social_exp="libm").options) == base
    d = simulate(SCENE, **FAST).options
    assert set(d) == base | {"far_every", "far_gap", "social_exp", "far_list"}
    assert (d["far_every"], d["far_gap"], d["social_exp"], d["far_list"]) == (4, 0.3, "inline", True)


def test_simulate_many_and_batch_take_numerics_bit_for_bit():
    num = Numerics(integrator="velocity_verlet", dt=5e-4)
    one = [simulate(SCENE, seed=s, time_limit=1.0, numerics=num) for s in (0, 1)]
    many_legacy = simulate_many([SCENE, SCENE], [0, 1], time_limit=1.0, integrator="velocity_verlet", dt=5e-4,
                                threads=2)
    many_num = simulate_many([SCENE, SCENE], [0, 1], time_limit=1.0, numerics=num.replace(threads=2))
    for a, b, c in zip(one, many_legacy, many_num):
        same(a, b)
        same(a, c)
    layout = SCENE.build_layout()
    batch = Batch([Simulation(layout, seed=s, n_agents=10) for s in (0, 1)], numerics={"threads": 1})
    assert batch.threads == 1
    batch.close()


def test_envs_take_numerics_as_their_dt_parallel_threads():
    from evacgym.envs.design import VestibuleDesignEnv
    from evacgym.envs.door_control import DoorControlEnv
    from evacgym.envs.pedestrians import parallel_env

    a = DoorControlEnv(n_agents=20, dt=5e-4, time_limit=5.0)
    b = DoorControlEnv(n_agents=20, time_limit=5.0, numerics={"dt": 5e-4})
    assert a.numerics == b.numerics == Numerics(dt=5e-4)
    oa, _ = a.reset(seed=1)
    ob, _ = b.reset(seed=1)
    for _ in range(3):
        act = np.array([0.5], dtype=np.float32)
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        assert np.array_equal(oa, ob) and ra == rb
    assert np.array_equal(a.simulation.x, b.simulation.x)

    p = parallel_env(n_agents=10, dt=2e-4, control_dt=0.1)
    q = parallel_env(n_agents=10, control_dt=0.1, numerics=Numerics(dt=2e-4))
    assert p.numerics == q.numerics and p.substeps == q.substeps == 500
    assert parallel_env(n_agents=10, control_dt=0.1, numerics={"skin": 0.1}).dt == DEFAULT_DT  # env default
    op, _ = p.reset(seed=2)
    oq, _ = q.reset(seed=2)
    acts = {ag: np.zeros(2, dtype=np.float32) for ag in p.agents}
    op, *_ = p.step(acts)
    oq, *_ = q.step(acts)
    assert all(np.array_equal(op[k], oq[k]) for k in op)

    d = VestibuleDesignEnv(n_agents=20, time_limit=20.0, numerics={"dt": 5e-4, "threads": 1})
    e = VestibuleDesignEnv(n_agents=20, time_limit=20.0, dt=5e-4, threads=1)
    assert d.numerics == e.numerics and (d.dt, d.threads) == (5e-4, 1)
    d.reset(seed=0)
    e.reset(seed=0)
    act = d.action_space.sample() * 0
    assert d.step(act)[1] == e.step(act)[1]


# ------------------------------------------------------------------------------------- conflicts
def one_line(exc: pytest.ExceptionInfo, *words: str) -> None:
    msg = str(exc.value)
    assert "\n" not in msg, msg
    for w in words:
        assert w in msg, msg


def test_conflicting_legacy_keyword_and_numerics_is_a_one_line_value_error():
    layout = SCENE.build_layout()
    with pytest.raises(ValueError) as e:
        simulate(SCENE, numerics=Numerics(), dt=5e-4)
    one_line(e, "simulate()", "dt=0.0005", "numerics.dt=0.001")
    with pytest.raises(ValueError) as e:
        Simulation(layout, n_agents=5, numerics=Numerics.paper(), integrator="split")
    one_line(e, "Simulation()", "integrator")
    with pytest.raises(ValueError) as e:
        simulate_many([SCENE], numerics=Numerics(threads=1), threads=2)
    one_line(e, "simulate_many()", "threads")
    with pytest.raises(ValueError) as e:
        Batch([Simulation(layout, n_agents=5)], threads=1, numerics={"threads": 2})
    one_line(e, "Batch()", "threads")
    # the same value twice is no conflict; "verlet" is "velocity_verlet"
    n = resolve_numerics(Numerics.paper(), {"integrator": "verlet", "dt": 1e-4}, "x")
    assert n == Numerics.paper()


def test_env_conflicts_are_one_line_errors():
    from evacgym.envs.design import VestibuleDesignEnv
    from evacgym.envs.door_control import DoorControlEnv
    from evacgym.envs.pedestrians import parallel_env
    from evacgym.envs.vector import DoorControlVectorEnv

    for make, kw in ((DoorControlEnv, {"dt": 5e-4}), (VestibuleDesignEnv, {"threads": 2}),
                     (parallel_env, {"dt": 2e-4})):
        with pytest.raises(ValueError) as e:
            make(n_agents=10, numerics=Numerics(threads=1, dt=1e-3), **kw)
        one_line(e, next(iter(kw)), "conflicts")
    with pytest.raises(ValueError) as e:
        DoorControlEnv(n_agents=10, numerics={"dt": 5e-4, "bogus": 1})
    one_line(e, "bogus")
    with pytest.raises(ValueError) as e:
        DoorControlVectorEnv(2, n_agents=10, numerics={"parallel": True})
    one_line(e, "parallel")


def test_unknown_keywords_are_one_line_errors_naming_them():
    with pytest.raises(TypeError) as e:
        simulate(SCENE, dtt=1e-3, foo=1)
    one_line(e, "'dtt'", "'foo'", "dt")
    with pytest.raises(TypeError) as e:
        Simulation(SCENE.build_layout(), n_agents=5, skinn=0.1)
    one_line(e, "'skinn'", "skin")
    with pytest.raises(TypeError) as e:
        simulate_many([SCENE], integrater="split")
    one_line(e, "'integrater'")
    with pytest.raises(TypeError):
        simulate(SCENE, numerics=0.001)


def test_simulate_options_keep_every_old_keyword_with_its_type():
    opts = simulate_options()
    assert set(OLD_SIMULATE_KEYWORDS) <= set(opts) and "numerics" not in opts
    for f in fields(Numerics):
        assert opts[f.name] == str(f.type)
    assert opts["reorder"] == "bool | None" and opts["dt"] == "float" and opts["routing"] == "str | None"  # None: the family's rule


# -------------------------------------------------------------------------- parameter counts
MAX_PARAMS = 15


def _public_callables():
    """(name, function) of every public function and method defined in evacgym/sfm/*.py."""
    sfm_dir = pathlib.Path(evacgym.sfm.__file__).parent
    for path in sorted(sfm_dir.glob("*.py")):
        mod = importlib.import_module(f"evacgym.sfm.{path.stem}" if path.stem != "__init__" else "evacgym.sfm")
        for name, obj in vars(mod).items():
            if name.startswith("_"):
                continue
            fn = getattr(obj, "py_func", obj)  # numba dispatchers: the Python function
            if inspect.isfunction(fn) and fn.__module__ == mod.__name__:
                yield f"{path.stem}:{name}", fn
            elif inspect.isclass(obj) and obj.__module__ == mod.__name__:
                for mname, m in vars(obj).items():
                    m = getattr(m, "__func__", m)  # classmethods and staticmethods
                    if inspect.isfunction(m) and (not mname.startswith("_") or mname in ("__init__", "__call__")):
                        try:
                            src = inspect.getsourcefile(m)
                        except TypeError:
                            continue
                        if src and pathlib.Path(src) == path:  # not a dataclass's generated __init__
                            yield f"{path.stem}:{name}.{mname}", m


def _count(fn) -> int:
    return len([p for p in inspect.signature(fn).parameters.values() if p.name != "self"])


def test_every_public_function_of_the_engine_takes_at_most_15_parameters():
    counts = {name: _count(fn) for name, fn in _public_callables()}
    # the walk sees the entry points (else the bound would be vacuous)
    assert {"simulate:simulate", "simulate:Simulation.__init__", "batch:simulate_many",
            "simulate:Evacuation.__init__", "batch:Batch.__init__"} <= set(counts)
    big = {k: n for k, n in counts.items() if n > MAX_PARAMS}
    assert not big, big
