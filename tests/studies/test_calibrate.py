"""evacgym calibrate: targets, option parsing, adaptive replication, resume, and recovery of a
known option value from targets the engine itself generated."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evacgym.cli import main
from evacgym.studies.calibrate.study import (PAPER_TARGETS, Calibrator, SearchSpace, Target, load_targets, parse_option,
                                          parse_scene)
from evacgym.sfm import Scenario, simulate
from evacgym.sfm.readings import READINGS, Reading

N, TL = 30, 40.0


def _targets_csv(tmp_path, reading, seeds):
    res = [simulate(Scenario(layout="none", n_agents=N), seed=k, reading=reading, time_limit=TL) for k in seeds]
    flow = float(np.mean([r.flow for r in res]))
    over = float(np.mean([r.mean_overlap for r in res]))
    p = tmp_path / "targets.csv"
    p.write_text(f"scene,observable,value,uncertainty\nnone,flow,{flow!r},0.1\nnone,mean_overlap,{over!r},0.001\n")
    return p


def test_recovers_a_known_exit_wall_friction(tmp_path):
    truth = Reading(name="truth", justification="synthetic", removal_distance=0.0, kappa_w_exit=0.5)
    csv = _targets_csv(tmp_path, truth, [0, 1])
    out = tmp_path / "cal"
    argv = ["calibrate", "--targets", str(csv), "--base", "paper-literal", "--option", "kappa_w_exit=0:1",
            "--searcher", "grid", "--grid-points", "3", "--budget", "3", "--seeds", "2", "--max-seeds", "2",
            "--final-seeds", "2", "--compare", "", "--sens-seeds", "2", "--n", str(N), "--time-limit", str(TL),
            "--out", str(out)]
    assert main(argv) == 0
    res = json.loads((out / "calibration.json").read_text())
    assert res["best"]["kappa_w_exit"] == pytest.approx(0.5)
    assert res["final"][0]["chi2"] == pytest.approx(0.0, abs=1e-18)  # same seeds, same value: same runs
    others = [t["chi2"] for t in res["search"]["trials"] if t["values"]["kappa_w_exit"] != 0.5]
    assert len(others) == 2 and min(others) > 0.1  # the neighbours are distinguishable
    best = json.loads((out / "best_reading.json").read_text())
    assert best["reading"]["kappa_w_exit"] == pytest.approx(0.5) and best["reading"]["removal_distance"] == 0.0
    assert (out / "calibration.md").read_text().count("|") > 10 and (out / "sensitivity.png").exists()
    assert res["simulated"] > 0
    # resume: the same command again replays every trial from the run store
    assert main(argv) == 0
    res2 = json.loads((out / "calibration.json").read_text())
    assert res2["simulated"] == 0 and res2["best"] == res["best"]
    keys = [json.loads(x)["key"] for x in (out / "runs.jsonl").read_text().splitlines()]
    assert len(keys) == len(set(keys)) == res["simulated"]  # each run stored once
    # the written reading is usable as a reading
    r = simulate(Scenario(layout="none", n_agents=N), seed=0, reading=str(out / "best_reading.json"), time_limit=TL)
    assert r.flow == simulate(Scenario(layout="none", n_agents=N), seed=0, reading=truth, time_limit=TL).flow


def test_recovers_a_categorical_option(tmp_path):
    truth = READINGS["paper-literal"].replace(name="t", wall_ends=False)
    csv = _targets_csv(tmp_path, truth, [0, 1])
    out = tmp_path / "cal"
    assert main(["calibrate", "--targets", str(csv), "--option", "wall_ends=true,false", "--searcher", "grid",
                 "--budget", "2", "--seeds", "2", "--max-seeds", "2", "--final-seeds", "2", "--compare", "spec",
                 "--sens-seeds", "0", "--n", str(N), "--time-limit", str(TL), "--out", str(out)]) == 0
    res = json.loads((out / "calibration.json").read_text())
    assert res["best"]["wall_ends"] is False
    assert [e["reading"]["name"] for e in res["final"]] == ["calibrated", "spec"]


def test_adaptive_replication_re_evaluates_the_incumbent(tmp_path):
    """A fake engine: flow = 10 − 4 |x − 0.3| + seed noise; the incumbent ends with more seeds than a
    trial gets, and the recommendation is near 0.3."""
    calls = []

    def runner(reading, scenes, seeds):
        calls.append(len(seeds))
        x = reading.kappa_w_exit
        return [{"status": "ok", "finished": True, "flow": 10 - 4 * abs(x - 0.3) + 0.3 * np.sin(7.0 * k),
                 "mean_inner_density": None, "mean_overlap": None, "p_block_exit": None,
                 "p_block_vestibule_door": None, "p_block_inside_vestibule": None} for k in seeds]

    cal = Calibrator([Target("none", "flow", 10.0, 0.5)], READINGS["spec"],
                     SearchSpace(continuous=(("kappa_w_exit", 0.0, 1.0),)), tmp_path, runner=runner, log=lambda s: None)
    out = cal.search(budget=12, seeds=2, max_seeds=8, searcher="tpe", seed=1)
    assert out["incumbent"]["n_seeds"] > 2
    assert abs(out["incumbent"]["values"]["kappa_w_exit"] - 0.3) < 0.25
    assert max(calls) <= 8 and len(cal.cache) == sum(calls)  # each run simulated once


def test_parsing_and_errors(tmp_path):
    assert parse_scene("one-door:4:6") == ("one-door", 4.0, 6.0) and parse_scene("none") == ("none", None, 4.0)
    with pytest.raises(ValueError, match="scene"):
        parse_scene("one-door:4")
    assert parse_option("kappa_w_exit=0:1") == ("kappa_w_exit", (0.0, 1.0))
    assert parse_option("wall_ends=true,false") == ("wall_ends", [True, False])
    assert parse_option("coulomb_mu=none,0.5") == ("coulomb_mu", [None, 0.5])
    with pytest.raises(ValueError, match="not a reading option"):
        parse_option("kappa=0:1")
    with pytest.raises(ValueError, match="kappa_w_exit"):
        parse_option("kappa_w_exit=-1:1")
    with pytest.raises(ValueError, match="categorical"):
        parse_option("placement=0:1")
    with pytest.raises(ValueError, match="placement"):
        parse_option("placement=inside,outside")
    assert load_targets("paper") == PAPER_TARGETS and len(PAPER_TARGETS) == 5
    bad = tmp_path / "t.csv"
    bad.write_text("scene,observable,value\nnone,flow,6.5\n")
    with pytest.raises(ValueError, match="uncertainty"):
        load_targets(str(bad))
    with pytest.raises(ValueError, match="observable"):
        Target("none", "speed", 1.0, 0.1)
    t = Target("one-door:4:6", "p_block_exit", 0.2, 0.1, kind="le")
    assert t.residual(0.1) == 0.0 and t.residual(0.4) == pytest.approx(2.0)
    assert main(["calibrate", "--option", "kappa_w_exit=0:1", "--seeds", "0", "--out", str(tmp_path)]) == 2
