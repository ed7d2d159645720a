"""Scene specs (evacgym.runs.scenes) and the studies that take them: calibrate, accuracy, batch-bench."""

import argparse
import json
import math

import pytest
from pillar_family import PILLAR

from evacgym.cli import main
from evacgym.runs.scenes import format_scene_spec, parse_scene_spec, scene_values, split_design
from evacgym.sfm.families import get_family, register_family, unregister_family

OLD_SPELLINGS = ["none", "none:5", "one-door:4:6", "two-door:4:8", "one-door:2:14", "two-door:5:2"]


@pytest.fixture
def pillar():
    register_family(PILLAR)
    yield PILLAR
    unregister_family(PILLAR.name)


@pytest.mark.parametrize("text", OLD_SPELLINGS)
def test_old_spellings_round_trip_to_identical_text(text):
    fam, values = parse_scene_spec(text)
    assert format_scene_spec(fam, values) == text
    names = get_family(fam).param_names
    parts = text.split(":")[1:]
    assert list(values) == list(names[:len(parts)]) and [f"{v:g}" for v in values.values()] == parts


def test_canonical_text_and_defaults():
    assert format_scene_spec(*parse_scene_spec("one-door:4.0:6")) == "one-door:4:6"
    assert scene_values("none") == ("none", {"w": get_family("none").param("w").default})
    assert scene_values("one-door") == ("one-door", get_family("one-door").defaults())
    assert split_design({"d": 4.0, "w": 6.0}) == (4.0, 6.0, ())
    assert split_design({"w": 5.0}) == (None, 5.0, ())


def test_named_values_for_obstacle():
    fam, values = parse_scene_spec("obstacle:radius=0.3:distance=1.5")
    assert fam == "obstacle" and values == {"distance": 1.5, "radius": 0.3}  # schema order
    assert format_scene_spec(fam, values) == "obstacle:distance=1.5:radius=0.3"
    assert parse_scene_spec("obstacle:1.5:radius=0.3") == (fam, values)  # positional, then named
    assert format_scene_spec("obstacle", {"distance": 1.5, "offset": 0.5}) == "obstacle:1.5:0.5"  # a schema prefix
    full = scene_values("obstacle:distance=1.5:radius=0.3")[1]
    assert full == {**get_family("obstacle").defaults(), "distance": 1.5, "radius": 0.3}
    d, w, design = split_design(full)
    assert d is None and w is None and dict(design) == full


def test_named_values_for_a_registered_test_family(pillar):
    fam, values = parse_scene_spec("pillar-test:offset=-1:radius=0.4")
    assert fam == "pillar-test" and values == {"offset": -1.0, "radius": 0.4}
    text = format_scene_spec(fam, values)
    assert text == "pillar-test:offset=-1:radius=0.4" and parse_scene_spec(text) == (fam, values)
    assert format_scene_spec(*parse_scene_spec("pillar-test:2:0.5:0.3")) == "pillar-test:2:0.5:0.3"


def test_unregistered_family_is_unknown_again(pillar):
    unregister_family(pillar.name)
    with pytest.raises(ValueError, match="unknown scene family 'pillar-test'"):
        parse_scene_spec("pillar-test:radius=0.4")
    register_family(pillar)


@pytest.mark.parametrize("text, words", [
    ("hall:4", ["unknown scene family 'hall'", "one-door"]),
    ("obstacle:width=2", ["no parameter 'width'", "distance, offset, radius"]),
    ("obstacle:radius=5", ["radius must be in [0.2, 1] m"]),
    ("obstacle:radius=abc", ["radius must be a number", "'abc'"]),
    ("none:4:5", ["at most 1 value(s) (w)"]),
    ("one-door:4:6:1", ["at most 2 value(s) (d, w)"]),
    ("one-door:-1:6", ["d must be in (0"]),
    ("obstacle:radius=0.3:2", ["positional value '2' after a named one"]),
    ("one-door:4:d=3", ["parameter d given twice"]),
    ("", ["non-empty"]),
])
def test_bad_specs_are_one_line_errors(text, words):
    with pytest.raises(ValueError) as exc:
        parse_scene_spec(text)
    msg = str(exc.value)
    assert "\n" not in msg and all(w in msg for w in words), msg
    if text:
        assert repr(text) in msg


# ------------------------------------------------------------------------------------- calibrate
def test_calibrate_paper_scene_tasks_and_identities_are_unchanged(tmp_path):
    from evacgym.runs.sweep import Task
    from evacgym.sfm.readings import READINGS
    from evacgym.studies.calibrate.study import Calibrator, SearchSpace, Target, parse_scene, scene_identity

    cal = Calibrator([Target("none", "flow", 6.5, 0.65)], READINGS["spec"], SearchSpace(), tmp_path,
                     log=lambda s: None)
    tasks = cal.tasks(READINGS["spec"], ["none", "one-door:4:6", "two-door:4:8@vd=3"], [0, 1, 2])
    assert [(t.layout, t.d, t.w, t.design) for t in tasks] == [("none", None, 4.0, ()), ("one-door", 4.0, 6.0, ()),
                                                              ("two-door", 4.0, 8.0, ())]
    assert tasks[2].v_d == 3.0
    t = tasks[1]  # as the (d, w)-only code built it: same key
    assert t.key == Task(layout="one-door", d=4.0, w=6.0, v_d=t.v_d, n_agents=t.n_agents, seed=1, dt=t.dt,
                         time_limit=t.time_limit, options=t.options, engine_version=t.engine_version).key
    assert parse_scene("none") == ("none", None, 4.0) and parse_scene("obstacle:radius=0.3") == ("obstacle", None, None)
    assert scene_identity("none") == scene_identity("none:4") != scene_identity("none:5")
    assert scene_identity("obstacle:radius=0.3") == scene_identity("obstacle:2.5:0:0.3")
    # a family's other parameters reach the tasks
    (ob,) = cal.tasks(READINGS["spec"], ["obstacle:distance=2:radius=0.3"], [0])
    assert ob.layout == "obstacle" and dict(ob.design) == {"distance": 2.0, "offset": 0.0, "radius": 0.3}
    assert cal._key(READINGS["spec"], "obstacle:distance=2:radius=0.3", 0) != \
        cal._key(READINGS["spec"], "obstacle:distance=2:radius=0.4", 0)


def test_calibrate_targets_reject_what_a_family_lacks():
    from evacgym.studies.calibrate.study import Target, undefined_observables

    assert "p_block_vestibule_door" in undefined_observables("obstacle")
    assert "mean_inner_density" not in undefined_observables("obstacle")  # it has a density region
    with pytest.raises(ValueError, match="not defined for layout 'obstacle'") as exc:
        Target("obstacle:radius=0.3", "p_block_vestibule_door", 0.1, 0.1)
    assert "\n" not in str(exc.value)
    with pytest.raises(ValueError, match="radius must be in"):
        Target("obstacle:radius=3", "flow", 5.0, 1.0)


def test_calibrate_score_only_on_an_obstacle_scene(tmp_path, capsys):
    p = tmp_path / "t.csv"
    p.write_text("scene,observable,value,uncertainty\nobstacle:distance=2:radius=0.3,flow,5,1\n")
    out = tmp_path / "out"
    argv = ["calibrate", "--targets", str(p), "--score-only", "--reading", "spec", "--seeds", "1", "--n", "12",
            "--time-limit", "20", "--out", str(out)]
    assert main(argv) == 0
    rep = json.loads((out / "targets_report.json").read_text())
    (row,) = rep["targets"]
    assert row["scene"] == "obstacle:distance=2:radius=0.3" and math.isfinite(row["mean"])
    assert rep["simulated"] == 1
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines() if line.strip()]
    assert [r["scene"] for r in runs] == ["obstacle:distance=2:radius=0.3"]
    assert main(argv) == 0 and json.loads((out / "targets_report.json").read_text())["simulated"] == 0


# -------------------------------------------------------------------------------------- accuracy
def test_accuracy_layouts_take_any_family():
    from evacgym.studies.verify import accuracy as acc

    lays = acc.parse_layouts("none,one-door:4:6,obstacle:radius=0.3")
    assert lays[:2] == [{"layout": "none", "d": None, "w": None}, {"layout": "one-door", "d": 4.0, "w": 6.0}]
    assert lays[2] == {"layout": "obstacle", "d": None, "w": None, "design": {"radius": 0.3}}
    assert [acc.layout_key(x) for x in lays] == ["none w=4", "one-door d=4 w=6",
                                                 "obstacle distance=2.5 offset=0 radius=0.3"]
    assert acc._layout(lays[2]).design["radius"] == 0.3
    for bad, words in (("obstacle:radius=9", "radius must be in"), ("one-door:4", "expected one-door:d:w"),
                       ("tunnel", "must start with one of")):
        with pytest.raises(argparse.ArgumentTypeError, match=words):
            acc.parse_layouts(bad)


def test_accuracy_tiny_on_an_obstacle_scene(tmp_path):
    out = tmp_path / "acc.json"
    assert main(["accuracy", "--layouts", "obstacle:radius=0.3", "--n", "10", "--seeds", "1", "--traj-seeds", "0",
                 "--candidates", "split:2e-3", "--time-limit", "10", "--out", str(out), "--plot", ""]) == 0
    data = json.loads(out.read_text())
    assert list(data["ensemble"]) == ["obstacle distance=2.5 offset=0 radius=0.3"]
    rows = data["ensemble"]["obstacle distance=2.5 offset=0 radius=0.3"]
    assert rows[0]["failures"] == 0 and rows[0]["flow"]["paired_diff"] == 0.0


def test_accuracy_bad_layout_spec_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["accuracy", "--layouts", "obstacle:radius=9"])
    assert exc.value.code == 2 and "--layouts" in capsys.readouterr().err


# ----------------------------------------------------------------------------------- batch-bench
def _bb_args(argv):
    from evacgym.studies.verify import batch_bench

    p = argparse.ArgumentParser()
    batch_bench.add_arguments(p)
    return batch_bench.Config.from_args(p.parse_args(argv))


def test_batch_bench_layout_takes_any_family():
    assert _bb_args([]).scene == ("one-door", {"d": 4.0, "w": 6.0})
    assert _bb_args(["--layout", "none", "--w", "5"]).scene == ("none", {"w": 5.0})
    assert _bb_args(["--layout", "obstacle"]).scene == ("obstacle", {})  # the schema's defaults
    assert _bb_args(["--layout", "obstacle:radius=0.3"]).scene == ("obstacle", {"radius": 0.3})
    assert _bb_args(["--layout", "one-door:3:5", "--w", "9"]).scene == ("one-door", {"d": 3.0, "w": 5.0})
    for bad, words in (("tunnel", "unknown scene family"), ("obstacle:radius=9", "radius must be in")):
        with pytest.raises(ValueError) as exc:
            _bb_args(["--layout", bad])
        assert "\n" not in str(exc.value) and "--layout" in str(exc.value) and words in str(exc.value)


def test_batch_bench_runs_an_obstacle_scene(tmp_path):
    from evacgym.studies.verify import batch_bench

    cfg = batch_bench.Config(what="runs", runs=2, n=10, threads=2, layout="obstacle:radius=0.3",
                             out=tmp_path / "bb.json")
    res = batch_bench.run_study(cfg, log=None)
    ev = res.data["evacuations"]
    assert res.ok and ev["layout"] == "obstacle" and ev["design"] == {"radius": 0.3}


def test_batch_bench_cli_bad_layout_is_a_usage_error(tmp_path, capsys):
    assert main(["batch-bench", "--layout", "tunnel", "--out", str(tmp_path / "bb.json")]) == 2
    err = capsys.readouterr().err
    assert "--layout" in err and "unknown scene family 'tunnel'" in err and not (tmp_path / "bb.json").exists()
