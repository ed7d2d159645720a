"""Issue 23 items 4-5: the validated table knows its domain; the accuracy study decides by equivalence,
in resumable rounds of seeds, on any executor."""

import json
import math
import warnings

import numpy as np
import pytest

from evacgym.cli import main
from evacgym.runs.store import ResultStore
from evacgym.sfm import Scenario, simulate
from evacgym.sfm import validation as val
from evacgym.studies.verify import accuracy as acc
from evacgym.studies.verify.accuracy import equivalence, summarise_ensemble


# --------------------------------------------------------------------------- the domain
def test_domain_of_the_table_is_what_the_studies_ran():
    """Two studies: ``spec`` in the three layouts; ``exit-slip`` (120 seeds), each setting only in the
    layouts where it was shown equivalent; N = 200 and v_d = 6 only."""
    for row in val.VALIDATED:
        assert (row.n_range, row.vd_range) == ((200, 200), (6.0, 6.0))
        if row.reading == "spec":
            assert row.families == ("none", "one-door", "two-door")
        else:
            assert row.reading == "exit-slip" and set(row.families) <= {"none", "one-door", "two-door"}
    slip = {(r.integrator, r.dt, r.mts): r.families for r in val.VALIDATED if r.reading == "exit-slip"}
    assert slip == {("velocity_verlet", 1e-4, 1): ("none", "one-door", "two-door"),
                    ("split", 1e-3, 1): ("one-door", "two-door"), ("split", 1e-3, 4): ("one-door", "two-door"),
                    ("velocity_verlet", 5e-4, 1): ("none", "one-door", "two-door")}


def test_under_exit_slip_split_is_validated_in_a_vestibule_and_velocity_verlet_everywhere():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", val.AccuracyWarning)
        kw = dict(seed=0, time_limit=0.5, reading="exit-slip")
        one = Scenario(layout="one-door", d=4, w=6, n_agents=200)
        default = simulate(one, **kw)
        far1 = simulate(one, far_every=1, **kw)
        bare = simulate(Scenario(layout="none", n_agents=200), **kw)
        bare_far1 = simulate(Scenario(layout="none", n_agents=200), far_every=1, **kw)
        bare_vv = simulate(Scenario(layout="none", n_agents=200), integrator="velocity_verlet", dt=5e-4, **kw)
        one_vv = simulate(one, integrator="velocity_verlet", dt=5e-4, **kw)
    assert default.validated and default.summary()["validation"] == "ok"
    assert far1.validated and far1.summary()["validation"] == "ok"
    for r in (bare, bare_far1):  # split is undecided without a vestibule
        assert r.summary()["validation"] == "extrapolated" and not r.validated
    for r in (bare_vv, one_vv):  # velocity Verlet 5e-4 is validated in every layout
        assert r.validated and r.summary()["validation"] == "ok"


@pytest.mark.parametrize("reading, family, n, vd, what", [
    ("exit-slip", "none", 200, 6.0, "reading exit-slip"),
    ("spec", "building", 200, 6.0, "family building"),
    ("spec", None, 200, 6.0, "hand-made layout"),
    ("spec", "one-door", 50, 6.0, "N = 50"),
    ("spec", "two-door", 200, 3.0, "v_d = 3"),
    (None, "none", 200, 6.0, "custom"),
])
def test_check_run_outside_the_domain_is_extrapolated(reading, family, n, vd, what):
    ok, label = val.check_run("split", 1e-3, 1.0, 0.005, 0.08, reading=reading, family=family, n_agents=n, v_d=vd)
    assert (ok, label) == (False, "extrapolated")
    why = val.domain_reasons("split", 1e-3, 1.0, reading=reading, family=family, n_agents=n, v_d=vd)
    assert len(why) == 1 and what in why[0]
    # inside: ok; a failure of the setting or the step is a failure, not an extrapolation
    assert val.check_run("split", 1e-3, 1.0, 0.005, 0.08, reading="spec", family="one-door", n_agents=200,
                         v_d=6.0) == (True, "ok")
    ok, label = val.check_run("split", 1e-2, 1.0, 0.005, 0.08, reading=reading, family=family, n_agents=n, v_d=vd)
    assert not ok and "not validated" in label
    with pytest.raises(TypeError, match="together"):
        val.check_run("split", 1e-3, 1.0, 0.005, 0.08, reading="spec")


def test_a_run_outside_says_extrapolated_everywhere(capsys):
    """exit-slip, N = 50, v_d = 3, the building family: every one outside; the paper's room inside."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", val.AccuracyWarning)
        inside = simulate(Scenario(layout="one-door", d=4, w=6, n_agents=200), seed=0, time_limit=0.5)
        cases = [simulate(Scenario(layout="none", n_agents=200), seed=0, time_limit=0.5, reading="exit-slip"),
                 simulate(Scenario(layout="none", n_agents=50), seed=0, time_limit=0.5),
                 simulate(Scenario(layout="none", n_agents=200, v_d=3.0), seed=0, time_limit=0.5),
                 simulate(Scenario(layout="building", n_agents=200), seed=0, time_limit=0.2)]
    assert inside.validated and inside.summary()["validation"] == "ok"
    for r in cases:
        assert r.validated is False and r.summary()["validation"] == "extrapolated", r.layout
    # the same physics given by hand as by name: the run's reading is found by value
    same = simulate(Scenario(layout="none", n_agents=200), seed=0, time_limit=0.5, reading="spec")
    assert same.validated
    # the CLI: the label in the JSON, the validated domain on stderr
    assert main(["simulate", "--n", "50", "--time-limit", "0.5", "--json"]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert d["validated"] is False and d["validation"] == "extrapolated"
    assert "extrapolated" in cap.err and "N 200" in cap.err and len(cap.err.strip().splitlines()) == 1


def test_sweep_rows_and_report_line_say_extrapolated(tmp_path):
    from evacgym.runs.sweep import Task, run_task
    from evacgym.studies.reproduce.report import _validation_line

    rows = [run_task(Task(layout="none", d=None, w=4.0, v_d=6.0, n_agents=n, seed=1, dt=1e-3, time_limit=0.5))
            for n in (200, 50)]
    assert [(r["validated"], r["validation"]) for r in rows] == [(True, "ok"), (False, "extrapolated")]
    with ResultStore(tmp_path / "s.sqlite") as st:
        for r in rows:
            st.put(r)
        stored = st.rows()
    assert {r["validation_scheme"] for r in stored} == {val.VALIDATION_SCHEME}
    line = _validation_line(stored)
    assert "1 of 2 runs extrapolated" in line and "NOT validated" not in line
    # a row of the old scheme keeps its "ok", counted apart
    old = [{**next(r for r in stored if r["validated"]), "validation_scheme": None}]
    assert "before the domain check" in _validation_line(old)


# ------------------------------------------------------------------- the equivalence test
def test_equivalence_on_synthetic_paired_data():
    rng = np.random.default_rng(0)
    band = 0.3  # e.g. 3 % of J = 10 p/s

    def verdict(shift, sd, n):
        d = shift + sd * rng.standard_normal(n)
        m, h = acc._ci(d)
        return equivalence(m, h, band)

    assert verdict(0.0, 0.2, 400) == "equivalent"  # CI well inside the band
    assert verdict(1.0, 0.2, 400) == "different"  # CI entirely above it
    assert verdict(-1.0, 0.2, 400) == "different"
    assert verdict(0.0, 1.8, 10) == "undecided"  # a wide CI passes nothing (it passed the old criterion)
    assert acc.metric_accurate(*acc._ci(0.0 + 1.8 * rng.standard_normal(10)), 10.0, 0.02)
    assert equivalence(0.25, 0.1, band) == "undecided"  # straddles the upper edge
    assert equivalence(0.19, 0.1, band) == "equivalent"  # just inside
    assert equivalence(0.0, math.inf, band) == "undecided"  # one pair
    assert acc.seeds_needed(10, 0.0, 0.6, band) == 40  # (0.6 / 0.3)^2 x 10
    assert math.isinf(acc.seeds_needed(10, 0.4, 0.1, band))


def test_summary_verdicts_and_bands():
    settings = [{"integrator": "velocity_verlet", "dt": 1e-4, "cutoff": 1.0},
                {"integrator": "split", "dt": 1e-3, "cutoff": 1.0}]
    rk, ck = acc._key(settings[0]), acc._key(settings[1])

    def runs(shift_j, shift_rho):
        rng = np.random.default_rng(1)
        base = [{"seed": s, "failed": None, "wall_s": 1.0, "agent_steps": 10, "max_step_m": 0.001,
                 "flow": 10 + rng.normal(), "mean_inner_density": 3 + rng.normal(0, 0.3), "mean_overlap": 0.05,
                 "p_block_exit": 0.3} for s in range(50)]
        cand = [{**r, "flow": r["flow"] + shift_j + 0.05 * np.sin(r["seed"]),
                 "mean_inner_density": r["mean_inner_density"] + shift_rho + 0.01 * np.cos(r["seed"])} for r in base]
        return {rk: base, ck: cand}

    eq = summarise_ensemble(settings, runs(0.0, 0.0), rk)[1]
    assert eq["verdict"] == "equivalent" and eq["flow"]["band"] == pytest.approx(0.03 * eq["flow"]["ref_mean"])
    assert eq["mean_inner_density"]["band"] == 0.1  # absolute for rho
    diff = summarise_ensemble(settings, runs(0.0, 0.5), rk)[1]  # rho +0.5 p/m2: outside ±0.1
    assert diff["verdict"] == "different" and diff["different_on"] == ["mean_inner_density"]
    und = summarise_ensemble(settings, runs(0.3, 0.0), rk)[1]  # J +3 % ± CI: on the edge
    assert und["verdict"] == "undecided" and und["undecided_on"] == ["flow"]
    wide = summarise_ensemble(settings, runs(0.3, 0.0), rk, bands=acc.parse_bands("flow=10%"))[1]
    assert wide["verdict"] == "equivalent"
    with pytest.raises(Exception, match="metric"):
        acc.parse_bands("speed=3%")


# ------------------------------------------------------------ rounds, resume, executors
def _config(tmp_path, name, **kw):
    base = dict(candidates=tuple(acc.parse_candidates("split:2e-3")), layouts=tuple(acc.parse_layouts("none")),
                n=12, seeds=2, max_seeds=4, traj_seeds=0, time_limit=15.0, out=tmp_path / f"{name}.json", plot=None)
    return acc.Config(**{**base, **kw})


def test_study_runs_in_rounds_and_resumes_without_simulating(tmp_path):
    cfg = _config(tmp_path, "a")
    res = acc.run_study(cfg, log=None)
    rounds = res.data["rounds"]
    assert rounds[0]["seeds"] == 2 and rounds[0]["simulated"] == 6  # reference, default, candidate x 2 seeds
    if rounds[0]["undecided"]:
        assert rounds[1]["seeds"] == 4
    with ResultStore(cfg.store, readonly=True) as st:
        n_rows = len(st)
    assert n_rows == sum(r["simulated"] for r in rounds)
    again = acc.run_study(cfg, log=None)
    assert [r["simulated"] for r in again.data["rounds"]] == [0] * len(rounds)
    assert json.dumps(again.data["ensemble"], sort_keys=True) == json.dumps(res.data["ensemble"], sort_keys=True)
    for r in res.data["overall"]:
        assert r["verdict"] in acc.VERDICTS


def test_executors_give_the_same_study(tmp_path):
    pytest.importorskip("dask.distributed")
    from dask.distributed import Client, LocalCluster

    from evacgym.runs.executors import DaskExecutor

    local = acc.run_study(_config(tmp_path, "local"), log=None)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        dask = acc.run_study(_config(tmp_path, "dask"), DaskExecutor(client=client), log=None)

    def strip(runs):
        return {lk: {k: [{f: v for f, v in r.items() if f != "wall_s"} for r in rs] for k, rs in d.items()}
                for lk, d in runs.items()}
    assert strip(dask.data["ensemble_runs"]) == strip(local.data["ensemble_runs"])
    assert [r["verdict"] for r in dask.data["overall"]] == [r["verdict"] for r in local.data["overall"]]


def test_config_checks_name_the_flag(tmp_path):
    with pytest.raises(ValueError, match="--max-seeds"):
        _config(tmp_path, "x", max_seeds=1)
    with pytest.raises(ValueError, match="--scheduler"):
        _config(tmp_path, "x", scheduler=" ")
    with pytest.raises(ValueError, match="--store"):
        _config(tmp_path, "x", store=tmp_path / "x.json")
