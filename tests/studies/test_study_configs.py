"""The studies' ``Config`` / ``run`` / ``write`` split: each config's defaults are the CLI's, its
checks are one-line errors naming the flag, and a tiny ``run`` + ``write`` writes the files the
command writes (for ``stress``, the same numbers as the command)."""

from __future__ import annotations

import argparse
import dataclasses
import json

import pytest

from evacgym.cli import main
from evacgym.studies import calibrate as calibrate_pkg
from evacgym.studies import reproduce as reproduce_pkg
from evacgym.studies.calibrate import config as calibrate_config
from evacgym.studies.calibrate import report as calibrate_report
from evacgym.studies.calibrate import study as calibrate_study
from evacgym.studies.reproduce import config as reproduce_config
from evacgym.studies.reproduce import report as reproduce_report
from evacgym.studies.reproduce import study as reproduce_study
from evacgym.studies.verify import accuracy, batch_bench, bench, stress


def _args(module, argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    module.add_arguments(p)
    return p.parse_args(argv)


def _one_line(exc: pytest.ExceptionInfo, flag: str) -> None:
    msg = str(exc.value)
    assert "\n" not in msg and flag in msg, msg


# ----------------------------------------------------------------- defaults are the CLI's
def test_defaults_are_the_cli_defaults(tmp_path):
    out = str(tmp_path / "o")
    rep = reproduce_config.Config.from_args(_args(reproduce_pkg, ["--out", out]))
    assert dataclasses.replace(rep, command="x") == dataclasses.replace(reproduce_config.Config(out=out), command="x")
    assert rep.plan == reproduce_config.PRESETS["quick"]
    assert stress.Config.from_args(_args(stress, [])) == stress.Config()
    assert accuracy.Config.from_args(_args(accuracy, [])) == accuracy.Config()
    assert bench.Config.from_args(_args(bench, [])) == bench.Config()
    assert batch_bench.Config.from_args(_args(batch_bench, [])) == batch_bench.Config()
    assert calibrate_config.Config.from_args(_args(calibrate_pkg, [])) == calibrate_config.Config()


# ----------------------------------------------------------------- checks name the flag
@pytest.mark.parametrize("make, flag", [
    (lambda t: reproduce_config.Config(out=t, plan=dataclasses.replace(reproduce_config.PRESETS["quick"], seeds=0)),
     "--seeds"),
    (lambda t: reproduce_config.Config(out=t, plan=dataclasses.replace(reproduce_config.PRESETS["quick"],
                                                                        time_limit=float("nan"))), "--time-limit"),
    (lambda t: reproduce_config.Config(out=t, estimate=1.5), "--estimate"),
    (lambda t: reproduce_config.Config(out=t, workers=-1), "--workers"),
    (lambda t: stress.Config(integrators=("euler",)), "--integrators"),
    (lambda t: stress.Config(integrators=()), "--integrators"),
    (lambda t: stress.Config(duration=0.0), "--duration"),
    (lambda t: accuracy.Config(seeds=0), "--seeds"),
    (lambda t: accuracy.Config(horizon=0.0), "--horizon"),
    (lambda t: accuracy.Config(traj_dts=(0.5,)), "--traj-dts"),
    (lambda t: accuracy.Config(workers=0), "--workers"),
    (lambda t: accuracy.Config(candidates=tuple(accuracy.parse_candidates("split:1e-3:nosuch=1"))), "--candidates"),
    (lambda t: bench.Config(sizes=()), "--sizes"),
    (lambda t: bench.Config(repeat=0), "--repeat"),
    (lambda t: bench.Config(integrator="rk4"), "--integrator"),
    (lambda t: bench.Config(threads=(10**6,)), "--threads"),
    (lambda t: bench.Config(skips=True, dt=3e-4), "--dt"),
    (lambda t: batch_bench.Config(layout="tunnel"), "--layout"),
    (lambda t: batch_bench.Config(runs=0), "--runs"),
    (lambda t: batch_bench.Config(vd=-1.0), "--vd"),
    (lambda t: batch_bench.Config(w=99.0), "--d/--w"),
    (lambda t: calibrate_config.Config(seeds=0), "--seeds"),
    (lambda t: calibrate_config.Config(seeds=5, max_seeds=4), "--max-seeds"),
    (lambda t: calibrate_config.Config(searcher="cma"), "--searcher"),
    (lambda t: calibrate_config.Config(reading="spec"), "--reading"),
    (lambda t: calibrate_config.Config(option=("kappa_w_exit=0:1", "kappa_w_exit=0:2")), "--option"),
    (lambda t: calibrate_config.Config(vd=0.0), "--vd"),
])
def test_a_bad_value_is_one_line_naming_the_flag(make, flag, tmp_path):
    with pytest.raises(ValueError) as exc:
        make(tmp_path / "o")
    _one_line(exc, flag)


# ----------------------------------------------------------------- run + write = the command's files
def test_reproduce_run_then_write_gives_the_commands_files(tmp_path):
    plan = reproduce_config.Plan(name="t", d=[4.0], w_one=[6.0, 8.0], w_two=[8.0], v_d=[6.0], seeds=1, n=20,
                                 none_w=[2.0, 4.0], none_vd=[6.0], seeds_large=0, dt=5e-4, time_limit=30.0)
    cfg = reproduce_config.Config(out=tmp_path / "r", plan=plan, workers=0, progress=False)
    res = reproduce_study.run(cfg)
    assert not (tmp_path / "r" / "REPORT.md").exists()  # run writes only the store
    assert res.sweep.complete and len(res.rows) == len(reproduce_study.plan_tasks(plan))
    assert [r["quantity"].split(",")[0] for r in res.analysis["rows"]][:2] == ["flow", "best 1-door vestibule"]
    paths = reproduce_report.write(res)
    names = sorted(p.name for p in paths)
    assert names == sorted([*reproduce_report.figure_files(plan), "REPORT.md"])
    for p in paths:
        assert p.stat().st_size > 0
    report = (tmp_path / "r" / "REPORT.md").read_text()
    for r in res.analysis["rows"]:
        assert f"| {r['quantity']} | {r['paper']} | {r['ours']} | {r['agrees']} |" in report
    # the estimate: run samples into the store, write gives estimate.json
    est = reproduce_study.run(dataclasses.replace(cfg, out=tmp_path / "e", estimate=0.5))
    assert est.estimate["runs"] == len(reproduce_study.plan_tasks(plan))
    [path] = reproduce_report.write(est)
    assert path.name == "estimate.json" and json.loads(path.read_text()) == json.loads(json.dumps(est.estimate))


def test_stress_run_then_write_is_the_command(tmp_path):
    cfg = stress.Config(integrators=("split",), quick=True, duration=0.3, out=tmp_path / "api.json")
    res = stress.run_study(cfg)
    assert not cfg.out.exists()
    stress.write(res, cfg.out)
    assert main(["stress", "--quick", "--integrators", "split", "--duration", "0.3",
                 "--out", str(tmp_path / "cli.json")]) in (0, 1)
    api, cli = (json.loads((tmp_path / f).read_text()) for f in ("api.json", "cli.json"))
    for data in (api, cli):
        for c in data["cases"]:
            c.pop("wall_s")
    assert api == cli and api["cases"]


def test_accuracy_run_then_write(tmp_path):
    cfg = accuracy.Config(candidates=tuple(accuracy.parse_candidates("split:2e-3")),
                          layouts=tuple(accuracy.parse_layouts("none")), n=10, seeds=2, traj_seeds=0,
                          time_limit=20.0, out=tmp_path / "a.json", plot=tmp_path / "a.png")
    saved = []
    res = accuracy.run_study(cfg, checkpoint=lambda d: saved.append(dict(d)), log=None)
    assert saved and not cfg.out.exists()
    assert [r["key"] for r in res.data["overall"]][0] == "velocity_verlet|dt=0.0001|cut=1"
    paths = accuracy.write(res, cfg.out, cfg.plot)
    assert paths == [cfg.out, cfg.plot] and cfg.plot.stat().st_size > 1000
    assert json.loads(cfg.out.read_text())["ensemble_runs"] == json.loads(json.dumps(res.data["ensemble_runs"]))


def test_bench_run_then_write(tmp_path):
    cfg = bench.Config(sizes=(30,), threads=(1,), steps=5, repeat=1, warmup=0.1, time_to_solution=False,
                       integrator="split", dt=2e-3, out=tmp_path / "b.json")
    res = bench.run_study(cfg, log=None)
    assert [r["n"] for r in res.data["sizes"]] == [30]
    bench.write(res, cfg.out)
    data = json.loads(cfg.out.read_text())
    assert data["setting"]["integrator"] == "split" and data["sizes"][0]["ns_per_agent_step"] > 0


def test_batch_bench_run_then_write(tmp_path):
    cfg = batch_bench.Config(what="runs", runs=2, n=10, threads=2, out=tmp_path / "bb.json")
    res = batch_bench.run_study(cfg, log=None)
    assert res.ok and res.data["evacuations"]["identical_results"]
    batch_bench.write(res, cfg.out)
    assert json.loads(cfg.out.read_text())["evacuations"]["runs"] == 2


def test_calibrate_run_then_write(tmp_path):
    common = dict(n=20, time_limit=20.0, seeds=1, max_seeds=1, final_seeds=1, sens_seeds=0, compare="")
    score = calibrate_study.run(calibrate_config.Config(score_only=True, out=tmp_path / "s", **common))
    assert score.score_only and score.data["n_seeds"] == 1
    paths = calibrate_report.write(score, tmp_path / "s")
    assert [p.name for p in paths] == ["targets_report.json", "targets_report.md"]
    assert calibrate_report.markdown(score) == paths[1].read_text()
    cal = calibrate_study.run(calibrate_config.Config(option=("kappa_w_exit=0:1",), budget=1, searcher="random",
                                                      out=tmp_path / "c", **common))
    assert not (tmp_path / "c" / "calibration.json").exists()
    paths = calibrate_report.write(cal, tmp_path / "c")
    assert [p.name for p in paths] == ["calibration.json", "best_reading.json", "calibration.md"]
    best = json.loads(paths[1].read_text())
    assert best["reading"]["name"] == "calibrated" and best["reading"] == cal.data["best"]
