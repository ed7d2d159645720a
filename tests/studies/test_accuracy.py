"""`evacgym accuracy` runs end to end on a tiny study and writes its JSON and plot."""

import json

import numpy as np
import pytest

from evacgym.cli import main
from evacgym.studies.verify import accuracy as acc
from evacgym.studies.verify.accuracy import _ci, metric_accurate, parse_candidates, summarise_ensemble


def _tiny(tmp_path, *extra):
    out, png = tmp_path / "acc.json", tmp_path / "acc.png"
    argv = ["accuracy", "--layouts", "none,one-door:4:6", "--n", "30", "--seeds", "2", "--traj-seeds", "1",
            "--candidates", "split:2e-3,velocity_verlet:2e-4", "--traj-dts", "1e-3", "--traj-ref-dt", "2e-4",
            "--t-start", "0.5", "--horizon", "0.2", "--time-limit", "40", "--out", str(out), "--plot", str(png),
            *extra]
    return main(argv), out, png


def test_accuracy_tiny_every_layout(tmp_path, capsys):
    rc, out, png = _tiny(tmp_path)
    assert rc == 0
    data = json.loads(out.read_text())
    assert png.stat().st_size > 1000
    assert list(data["ensemble"]) == ["none w=4", "one-door d=4 w=6"]
    for lk, rows in data["ensemble"].items():
        keys = [r["key"] for r in rows]
        # reference first, then the engine default (always added), then the candidates
        assert keys == ["velocity_verlet|dt=0.0001|cut=1", "split|dt=0.001|cut=1", "split|dt=0.002|cut=1",
                        "velocity_verlet|dt=0.0002|cut=1"]
        ref = rows[0]
        assert ref["failures"] == 0 and ref["flow"]["paired_diff"] == 0.0 and ref["accurate"]
        assert all(r["max_step_m"] > 0 for r in rows)
        assert set(acc.METRICS) <= set(ref)
        assert (ref["mean_inner_density"] is None) == lk.startswith("none")
    assert len(data["ensemble_runs"]["none w=4"]["split|dt=0.002|cut=1"]) == 2
    assert "p_block_exit" in data["ensemble_runs"]["none w=4"]["split|dt=0.002|cut=1"][0]
    assert [r["key"] for r in data["overall"]][0] == "velocity_verlet|dt=0.0001|cut=1"
    assert "default_is_fastest_accurate" in data
    for r in data["trajectory_study"]["rows"]:
        assert r["failures"] > 0 or r["rms_position_error_m"] >= 0
    # the engine version is in the record and in the trajectory config a resume compares
    from evacgym import ENGINE_VERSION

    assert data["engine_version"] == data["trajectory_study"]["config"]["engine_version"] == ENGINE_VERSION
    assert data["default_numerics"]["far_every"] == 4
    # --resume reuses every run: nothing recomputed, same numbers
    capsys.readouterr()
    rc2, out2, _ = _tiny(tmp_path, "--resume")
    assert rc2 == 0 and "done" not in capsys.readouterr().out
    assert json.loads(out2.read_text())["ensemble_runs"] == data["ensemble_runs"]


@pytest.mark.parametrize("argv, flag", [
    (["--horizon", "-1"], "--horizon"), (["--horizon", "0"], "--horizon"), (["--seeds", "0"], "--seeds"),
    (["--workers", "-2"], "--workers"), (["--time-limit", "nan"], "--time-limit"),
    (["--candidates", "split:-1e-3"], "--candidates"), (["--candidates", "rk4:1e-3"], "--candidates"),
    (["--candidates", "split:3e-4"], "--candidates"), (["--layouts", "tunnel"], "--layouts"),
    (["--tolerance", "2"], "--tolerance")])
def test_bad_numeric_flags_exit_2_naming_the_flag(argv, flag, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["accuracy", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert flag in err and len(err.splitlines()) == 1


def test_candidate_syntax():
    c = parse_candidates("split:1e-3,velocity_verlet:2e-4:cut=0.5,split:1e-3:mts=2")
    assert c[0] == {"integrator": "split", "dt": 1e-3, "cutoff": 1.0}
    assert c[1]["cutoff"] == 0.5
    assert c[2]["extra"] == {"mts": 2}
    assert acc._key(c[2]) == "split|dt=0.001|cut=1|mts=2"


def test_accuracy_criterion():
    assert metric_accurate(0.1, 0.2, 5.0, 0.02)  # CI contains 0
    assert metric_accurate(0.05, 0.02, 5.0, 0.02)  # excludes 0 but within 2 % (0.07 <= 0.1)
    assert not metric_accurate(0.1, 0.05, 5.0, 0.02)  # excludes 0 and reaches 3 %
    assert not metric_accurate(float("nan"), 0.1, 5.0, 0.02)


def test_ci_and_paired_summary():
    m, h = _ci(np.array([1.0, 2.0, 3.0]))
    assert m == 2.0 and abs(h - 4.303 * 1.0 / np.sqrt(3)) < 1e-9
    runs = {"ref": [{"seed": s, "failed": None, "wall_s": 1.0, "agent_steps": 10, "flow": 5.0 + s,
                     "mean_inner_density": 2.0, "mean_overlap": 0.05, "p_block_exit": 0.1} for s in range(4)],
            "b": [{"seed": s, "failed": None, "wall_s": 0.1, "agent_steps": 1, "flow": 5.3 + s,
                   "mean_inner_density": 2.0, "mean_overlap": 0.05, "p_block_exit": 0.1} for s in range(3)]
                 + [{"seed": 3, "failed": "speed", "wall_s": 0.1}]}
    settings = [{"integrator": "velocity_verlet", "dt": 1e-4, "cutoff": 1.0},
                {"integrator": "split", "dt": 1e-3, "cutoff": 1.0}]
    keys = {acc._key(settings[0]): "ref", acc._key(settings[1]): "b"}
    rows = summarise_ensemble(settings, {k: runs[v] for k, v in keys.items()}, acc._key(settings[0]))
    b = rows[1]
    assert b["failures"] == 1 and not b["accurate"] and "failures" in b["fails_on"]  # a failure is never accurate
    assert abs(b["flow"]["paired_diff"] - 0.3) < 1e-12
    # a constant +0.3 shift: CI of width 0 excludes 0 and 0.3 > 2 % of J = 6.5
    assert not b["flow"]["accurate"]
    assert b["mean_overlap"]["accurate"]


def test_candidates_take_flags_and_words_of_the_numerics():
    """``far_list=true`` and ``social_exp=inline`` reach the run as a bool and a word; a bad flag is a
    one-line error naming it."""
    from evacgym.studies.verify.accuracy import _spec, check_candidates, parse_candidates

    (s,) = parse_candidates("split:1e-3:far_every=4:far_list=true:social_exp=inline")
    assert s["extra"] == {"far_every": 4, "far_list": True, "social_exp": "inline"}
    check_candidates([s])
    assert parse_candidates(_spec(s)) == [s]  # the written form reads back
    with pytest.raises(ValueError, match="far_list must be true or false"):
        check_candidates(parse_candidates("split:1e-3:far_list=maybe"))
    with pytest.raises(ValueError, match="far_every must be an integer"):
        check_candidates(parse_candidates("split:1e-3:far_every=true"))


def test_a_candidate_that_restates_the_default_is_the_default_and_runs_once(tmp_path):
    """Since engine 0.3.0 ``split:1e-3:far_every=4:far_list=true:social_exp=inline`` is the default
    spelled out: one candidate (the default's key), run once; engine 0.2's default stays its own."""
    cfg = acc.Config(candidates=parse_candidates(
        "split:1e-3:far_every=4:far_list=true:social_exp=inline,"
        "split:1e-3:far_every=1:far_list=false:social_exp=libm,velocity_verlet:5e-4:far_every=1"),
        out=tmp_path / "a.json")
    keys = [acc._key(c) for c in cfg.unique_candidates]
    assert keys == ["split|dt=0.001|cut=1", "split|dt=0.001|cut=1|far_every=1|far_list=0|social_exp=libm",
                    "velocity_verlet|dt=0.0005|cut=1"]
    assert acc._key(cfg.default) == keys[0]
