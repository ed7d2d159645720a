"""The study packages' layers: a ``Config`` per command (field = flag, defaults = the CLI's, one-line
errors naming the flag), a ``run(config)`` that only computes, and a writer that gives the CLI's files."""

from __future__ import annotations

import argparse
import json
import re

import pytest

from evacgym.cli import main
from evacgym.studies.compare import cli as compare_cli, report as compare_report, study as compare_study
from evacgym.studies.compare.config import Config
from evacgym.studies.contextual import cli as ctx_cli, report as ctx_report, study as ctx_study
from evacgym.studies.contextual.config import Config as CtxConfig

TINY = ["--part", "design", "--layout", "one-door", "--n-agents", "20", "--dt", "5e-4", "--time-limit", "30",
        "--k", "1", "--seed-pool", "6", "--budgets", "0.1", "--searchers", "grid,random", "--searcher-seeds", "1",
        "--reeval-seeds", "2", "--reference-seeds", "1", "--batch", "2", "--workers", "0", "--no-progress"]


def _parsed(add_arguments, argv):
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(argv)


@pytest.mark.parametrize("add_arguments,cls", [(compare_cli.add_arguments, Config),
                                               (ctx_cli.add_arguments, CtxConfig)])
def test_config_defaults_are_the_cli_defaults(add_arguments, cls):
    args = _parsed(add_arguments, [])
    assert cls.from_args(args) == cls()
    settings = cls().settings()
    assert set(settings) == set(vars(args))  # every option is a field, every field an option


@pytest.mark.parametrize("field,value,flag", [
    ("part", "both", "--part"),
    ("searchers", "grid,simplex", "--searchers"),
    ("controllers", "", "--controllers"),
    ("budgets", "a,b", "--budgets"),
    ("layout", "three-door", "--layout"),
    ("door_layout", "three-door", "--door-layout"),
    ("lattice", ("height=1",), "--lattice"),
    ("searcher_seeds", 0, "--searcher-seeds"),
    ("reeval_seeds", 0, "--reeval-seeds"),
    ("door_seeds", -1, "--door-seeds"),
    ("batch", 0, "--batch"),
    ("reference_seeds", -1, "--reference-seeds"),
    ("resolution", -1.0, "--resolution"),
    ("resolution", 13.0, "--resolution"),
    ("workers", -2, "--workers"),
    ("threshold_initial", "2", "--threshold-initial"),
    ("dt", 1.5e-3, "--dt"),
    ("k", 0, "--k"),
    ("n_agents", 0, "--n-agents"),
    ("time_limit", float("nan"), "--time-limit"),
    ("door_ppo", "/no/such/model.zip", "--door-ppo"),
])
def test_compare_config_errors_name_the_flag(field, value, flag):
    with pytest.raises(ValueError) as exc:
        Config(**{field: value})
    msg = str(exc.value)
    assert flag in msg and "\n" not in msg


@pytest.mark.parametrize("field,value,flag", [
    ("vd_range", "0.5,3", "--vd-range"),
    ("n_range", (300, 100), "--n-range"),
    ("methods", "surrogate,sac", "--methods"),
    ("budget", 2, "--budget"),
    ("test_contexts", 0, "--test-contexts"),
    ("layout", "none", "--layout"),
    ("time_limit", -1.0, "--time-limit"),
    ("workers", -1, "--workers"),
    ("dt", 1.5e-3, "--dt"),
])
def test_contextual_config_errors_name_the_flag(field, value, flag):
    with pytest.raises(ValueError) as exc:
        CtxConfig(**{field: value})
    msg = str(exc.value)
    assert flag in msg and "\n" not in msg


def test_config_takes_sequences_as_the_flags_take_text():
    a = Config(searchers=("grid", "cma"), budgets=(0.5, 1.0), part="design")
    assert a.searcher_list == ["grid", "cma"] and a.budget_fractions == [0.5, 1.0]
    assert CtxConfig(vd_range=(2, 5), methods=["grid"]).vd_range_values == (2.0, 5.0)
    with pytest.raises(dataclasses_frozen()):
        a.k = 3  # type: ignore[misc]


def dataclasses_frozen():
    import dataclasses

    return dataclasses.FrozenInstanceError


def _no_wall(x):
    if isinstance(x, dict):
        return {k: _no_wall(v) for k, v in x.items() if k not in ("wall_s", "out", "store")}
    if isinstance(x, list):
        return [_no_wall(v) for v in x]
    return x


def _md_no_wall(text):
    return re.sub(r"\d+ s\.", "N s.", text)


def test_run_and_write_give_the_files_of_the_cli(tmp_path, capsys):
    cli_out = tmp_path / "cli"
    assert main(["compare", "--out", str(cli_out), *TINY]) == 0
    printed = capsys.readouterr().out
    config = Config.from_args(_parsed(compare_cli.add_arguments, ["--out", str(tmp_path / "api"), *TINY]))
    result = compare_study.run(config, store=tmp_path / "api.sqlite")
    assert not (tmp_path / "api").exists()  # run() writes only the store it was given
    written = compare_report.write(result, tmp_path / "api")
    names = sorted(p.name for p in cli_out.iterdir() if p.name != "runs.sqlite")
    assert sorted(p.name for p in written) == names == sorted(p.name for p in (tmp_path / "api").iterdir())
    cli_json = json.loads((cli_out / "compare.json").read_text())
    api_json = json.loads((tmp_path / "api" / "compare.json").read_text())
    assert cli_json["config"]["command"] is None  # not run as 'evacgym compare' (pytest's argv)
    assert _no_wall(api_json) == _no_wall(cli_json)
    md = (tmp_path / "api" / "compare.md").read_text()
    assert _md_no_wall(md) == _md_no_wall((cli_out / "compare.md").read_text())
    assert "| searcher |" in md and _md_no_wall(md) in _md_no_wall(printed)


def test_contextual_run_reports_each_update_and_writes_nothing(tmp_path):
    config = CtxConfig(out=str(tmp_path / "never"), workers=0, no_progress=True, n_range="20,30", test_contexts=2,
                       budget=6, methods="surrogate,grid", time_limit=20.0, reference_seeds=1, reeval_seeds=2,
                       bootstrap=200)
    updates = []
    res = ctx_study.run(config, store=tmp_path / "ctx.sqlite", on_update=lambda r: updates.append(list(r["methods"])))
    assert not (tmp_path / "never").exists()
    assert updates == [[], ["surrogate"], ["surrogate", "grid"]]
    assert res["config"] == config.record() and res["config"]["args"]["methods"] == "surrogate,grid"
    written = ctx_report.write(res, tmp_path / "out")
    assert sorted(p.name for p in written) == sorted(ctx_report.OUTPUT_NAMES)
    assert json.loads((tmp_path / "out" / "contextual.json").read_text())["methods"].keys() == {"surrogate", "grid"}
    assert "| surrogate |" in (tmp_path / "out" / "contextual.md").read_text()


@pytest.mark.parametrize("main_of,argv,flag", [(compare_cli.main, ["--batch", "0"], "--batch"),
                                               (ctx_cli.main, ["--methods", "x"], "--methods")])
def test_standalone_main_reports_bad_input_in_one_line(main_of, argv, flag, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main_of([*argv, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and flag in err and err.count("\n") == 1
    assert not (tmp_path / "o" / "runs.sqlite").exists()


def test_compare_runs_the_paper_reading_on_the_paper_layouts_and_says_so(tmp_path):
    from evacgym.sfm.readings import PAPER_READING

    cfg = Config(part="all", layout="one-door,building", door_layout="one-door,building", door_n_agents=20)
    assert cfg.reading_of("one-door") == PAPER_READING and cfg.reading_of("building") is None
    plan = cfg.door_plan
    assert plan["one-door"][0]["reading"] == PAPER_READING and plan["building"][0]["reading"] is None
    assert Config(reading="spec").reading_of("one-door") == "spec"
    both = Config(part="doors", reading="spec", door_layout="one-door", door_n_agents=20).door_plan
    assert both["one-door"][0]["reading"] == "spec"  # --door-reading auto follows an explicit --reading
    apart = Config(part="doors", reading="spec", door_reading="none", door_layout="one-door", door_n_agents=20)
    assert apart.door_plan["one-door"][0]["reading"] is None
    assert Config(reading="none").reading_of("two-door") is None
    with pytest.raises(ValueError, match="--reading"):
        Config(reading="no-such-reading")
    with pytest.raises(ValueError, match="--door-reading"):
        Config(part="doors", door_reading="no-such-reading")
    # the design part's record and markdown name it
    res = compare_study.run(Config.from_args(_parsed(compare_cli.add_arguments, [*TINY, "--out", str(tmp_path)])))
    problem = res["design"]["one-door"]["problem"]
    assert problem["reading"] == PAPER_READING
    assert f"reading {PAPER_READING}" in compare_report._design_markdown(res["design"]["one-door"])


def test_a_door_model_trained_under_another_reading_is_refused(tmp_path):
    """A model trained before 0.3.0 (its config names no reading: the engine's options) does not
    compare under the paper's reading, and does with --door-reading none."""
    from evacgym.studies.compare.config import check_ppo_config

    model = tmp_path / "model.zip"
    model.write_bytes(b"")
    env = {"layout": "one-door", "d": 4.0, "w": 14.0, "n_agents": 20}
    (tmp_path / "config.json").write_text(json.dumps({"env": {"id": "evacgym/DoorControl-v1", **env},
                                                      "timesteps": 64}))
    (tmp_path / "result.json").write_text(json.dumps({"timesteps": 64}))
    with pytest.raises(ValueError, match="--door-reading none"):
        check_ppo_config(str(model), {**env, "reading": "exit-slip"})
    check_ppo_config(str(model), {**env, "reading": None})  # the same configuration: accepted


def test_a_door_model_of_an_unfinished_training_or_without_config_is_refused(tmp_path):
    from evacgym.studies.compare.config import check_ppo_config

    env = {"layout": "one-door", "d": 4.0, "w": 14.0, "n_agents": 20, "reading": None}
    model = tmp_path / "model.zip"
    model.write_bytes(b"")
    with pytest.raises(ValueError, match="no config.json next to it"):
        check_ppo_config(str(model), env)
    (tmp_path / "config.json").write_text(json.dumps({"env": {"id": "evacgym/DoorControl-v2", **env},
                                                      "timesteps": 64}))
    with pytest.raises(ValueError, match="not finished \\(no result.json"):
        check_ppo_config(str(model), env)
    (tmp_path / "result.json").write_text(json.dumps({"timesteps": 32}))
    with pytest.raises(ValueError, match="result.json at 32 steps, config.json asks for 64"):
        check_ppo_config(str(model), env)
    (tmp_path / "result.json").write_text(json.dumps({"timesteps": 64}))
    check_ppo_config(str(model), env)
