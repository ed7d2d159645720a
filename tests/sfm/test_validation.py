"""The accuracy guard: the validated table, the once-per-setting warning and the per-run step check."""

import json
import warnings

import pytest

from evacgym.cli import main
from evacgym.sfm import DEFAULT_DT, DEFAULT_INTEGRATOR, PAPER_DT, SFMParams, Scenario, Simulation, make_layout, simulate
from evacgym.sfm import validation as val


def test_table_holds_the_reference_and_the_default():
    assert val.is_validated("velocity_verlet", PAPER_DT, 1.0)
    assert val.is_validated(DEFAULT_INTEGRATOR, DEFAULT_DT, SFMParams.paper().social_cutoff)
    assert not val.is_validated("split", 1e-2, 1.0)
    assert val.is_validated(DEFAULT_INTEGRATOR, DEFAULT_DT / 2, 1.0)  # a finer step of a validated setting
    assert val.is_validated("velocity_verlet", PAPER_DT / 10, 1.0)
    assert not val.is_validated(DEFAULT_INTEGRATOR, DEFAULT_DT, 0.5)  # another cutoff
    assert val.is_validated(DEFAULT_INTEGRATOR, DEFAULT_DT, 1.0, mts=4)  # studied: far_every=4 passed
    assert not val.is_validated(DEFAULT_INTEGRATOR, DEFAULT_DT, 1.0, mts=8)  # not studied
    assert val.STUDY_COMMAND.startswith("evacgym accuracy")


def test_step_check_bound_and_reasons():
    bound = val.max_step_bound(0.08)
    assert bound == pytest.approx(val.MAX_STEP_FRACTION * 0.08)
    ok, why = val.check_run("split", 1e-3, 1.0, 0.0078, 0.08)  # largest measured at split 1e-3
    assert ok and why == "ok"
    assert not val.check_run("split", 1e-3, 1.0, 0.0131, 0.08)[0]  # smallest measured at split 2e-3
    ok, why = val.check_run("split", 1e-3, 1.0, 0.061, 0.08)  # a validated setting, a coarse run
    assert not ok and "step too coarse: 0.061 m" in why
    ok, why = val.check_run("split", 1e-2, 1.0, 0.001, 0.08)
    assert not ok and "not validated" in why and "coarse" not in why
    ok, why = val.check_run("split", 1e-3, 1.0, float("nan"), 0.08)
    assert not ok
    with pytest.raises(ValueError, match="B"):
        val.max_step_bound(0.0)


def test_warns_once_per_process_and_setting(monkeypatch):
    monkeypatch.setattr(val, "_warned", set())
    lay = make_layout("none")
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        for _ in range(3):
            Simulation(lay, SFMParams.paper(), seed=0, n_agents=10, dt=1e-2, integrator="split")
        Simulation(lay, SFMParams.paper(), seed=0, n_agents=10, dt=5e-3, integrator="split")
        Simulation(lay, SFMParams.paper(), seed=0, n_agents=10)  # the default: no warning
    acc = [w for w in rec if issubclass(w.category, val.AccuracyWarning)]
    assert len(acc) == 2
    assert issubclass(val.AccuracyWarning, UserWarning)
    assert "dt = 0.01" in str(acc[0].message) and "dt = 0.005" in str(acc[1].message)


def test_result_says_validated_or_not():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", val.AccuracyWarning)
        coarse = simulate(Scenario(layout="none", n_agents=40), seed=1, dt=1e-2, integrator="split", time_limit=60)
    good = simulate(Scenario(layout="none", n_agents=200), seed=1, time_limit=3)  # inside the validated domain
    small = simulate(Scenario(layout="none", n_agents=40), seed=1, time_limit=3)  # N = 40: outside it
    assert not small.validated and small.summary()["validation"] == "extrapolated"
    for r in (coarse, good):
        s = r.summary()
        assert {"validated", "max_step_m", "validation"} <= set(s)
        assert s["max_step_m"] == r.max_step_m > 0
        json.dumps(s)
    assert good.validated and good.summary()["validation"] == "ok"
    assert good.max_step_m <= val.max_step_bound()
    assert not coarse.validated and coarse.max_step_m > val.max_step_bound()
    assert "step too coarse" in coarse.summary()["validation"]


def test_simulate_cli_shows_the_check(capsys):
    assert main(["simulate", "--n", "20", "--time-limit", "30"]) == 0
    out = capsys.readouterr().out
    assert "validated" in out and "max step [m]" in out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", val.AccuracyWarning)
        assert main(["simulate", "--n", "20", "--time-limit", "30", "--dt", "1e-2", "--json"]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert d["validated"] is False and d["max_step_m"] > 0 and "not validated" in d["validation"]
    assert "not validated" in cap.err
