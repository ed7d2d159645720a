"""``evacgym compare --part doors --door-layout building``: the best static opening per door (a grid
over the three room doors, selected on the selection seeds only), the per-door density threshold,
a tiny trained PPO model and ΔJ paired by crowd seed; one-line errors (tiny sizes: N = 24, 10 s)."""

import json

import numpy as np
import pytest

from evacgym.agents import door_controllers as dc
from evacgym.cli import main
from evacgym.runs.stats import mean_ci
from evacgym.studies.compare import study
from evacgym.studies.compare.config import Config

N, LIMIT = 24, 10.0
ENV = dict(layout="building", n_agents=N, time_limit=LIMIT)
DOOR = ["--part", "doors", "--door-layout", "building", "--door-n-agents", str(N), "--door-time-limit", str(LIMIT),
        "--door-seeds", "3", "--door-select-seeds", "2", "--door-static-levels", "0.6,1", "--workers", "0",
        "--no-progress"]


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo")
    args = ["train", "door-control", "--layout", "building", "--n-agents", str(N), "--time-limit", str(LIMIT),
            "--timesteps", "16", "--n-envs", "2", "--eval-freq", "0", "--eval-episodes", "1", "--no-progress",
            "--hyper", json.dumps({"n_steps": 8, "batch_size": 16, "n_epochs": 1}), "--seeds", "0:1",
            "--out", str(out)]
    assert main(args) == 0
    return [out / f"seed_{s}" / "model.zip" for s in (0, 1)]


def test_static_grid_and_per_door_static_opening():
    grid = dc.static_grid([1.0, 0.5, 0.5], 3)
    assert len(grid) == 8 and grid[0] == [0.5, 0.5, 0.5] and grid[-1] == [1.0, 1.0, 1.0]
    ep = dc.run_episode(ENV, ("static", {"opening": [0.6, 1.0, 0.8]}), 5)
    assert ep["mean_opening"] == pytest.approx(np.mean([0.6, 1.0, 0.8]))
    with pytest.raises(ValueError, match="env has 3 doors"):
        dc.run_episode(ENV, ("static", {"opening": [0.6, 1.0]}), 5)


def _record_seeds(monkeypatch) -> list[int]:
    """The crowd seeds of every episode played from here on (``evaluate_episodes`` spied on)."""
    seen: list[int] = []
    real = dc.evaluate_episodes

    def spy(jobs, **where):
        seen.extend(int(s) for _, _, s in jobs)
        return real(jobs, **where)

    monkeypatch.setattr(dc, "evaluate_episodes", spy)
    return seen


def test_selection_uses_only_selection_seeds_and_returns_one_opening_per_door(monkeypatch):
    seen = _record_seeds(monkeypatch)
    res = study.compare_doors(dict(ENV), controllers=["best-static"], seeds=2, select_seeds=2, w_grid=[],
                              static_levels=[0.6, 1.0], progress=False)
    sel = res["best_static_selection"]
    assert sel["seeds"] == [0, 1] and sel["designs"] == 8 and sel["episodes"] == 16
    assert len(res["best_static_openings"]) == 3 and set(res["best_static_openings"]) <= {0.6, 1.0}
    # 16 selection episodes on seeds 0 and 1, then the evaluation on the fresh seeds only
    assert seen[:16] == [0, 1] * 8 and set(seen[16:]) == set(res["seeds"])
    assert not set(sel["seeds"]) & set(res["seeds"])
    # the chosen design is the best mean J of the designs that finished every selection seed
    ok = [t for t in sel["table"] if not t["n_unfinished"]]
    assert res["best_static_openings"] == max(ok, key=lambda t: t["J"])["openings"]
    again = dc.evaluate_controller(res["env"], ("static", {"opening": res["best_static_openings"]}), [0, 1])
    assert max(t["J"] for t in ok) == pytest.approx(mean_ci(e["flow"] for e in again)["mean"])


def test_per_door_threshold_narrows_only_the_jammed_door():
    c = dc.PerDoorDensityThreshold(initial=[1.0, 0.6, 0.8], step=0.25, f_min=0.2)
    from evacgym.envs.door_control import DoorControlEnv

    env = DoorControlEnv(**ENV)
    env.reset(options={"sim_seed": 1})
    c.reset(env)
    assert c.openings == [1.0, 0.6, 0.8] and len(c.regions) == 3
    # every region lies past its door, on the corridor side (y > 10 m)
    assert all(r.ymin >= 10.0 - 1e-9 for r in c.regions)
    c.densities = lambda: [5.0, 2.5, 0.0]  # door 0 jammed, door 1 in the band, door 2 empty
    a = c.act(None)
    assert c.openings == [0.75, 0.6, 1.0]
    assert np.allclose(env.openings_from_action(a), [0.75, 0.6, 1.0])
    env.close()


def test_compare_doors_on_building_end_to_end(tmp_path, model, monkeypatch):
    out = tmp_path / "cmp"
    cmd = ["compare", "--out", str(out), *DOOR, "--door-ppo", ",".join(map(str, model))]
    assert main(cmd) == 0
    res = json.loads((out / "compare.json").read_text())["doors"]["building"]
    # every episode is kept beside the results store: a rerun (or a resume after a kill) plays none again
    assert (out / "runs.episodes.sqlite").exists()
    played = []
    real = dc._episode_job
    monkeypatch.setattr(dc, "_episode_job", lambda j: played.append(j) or real(j))
    assert main(cmd) == 0 and played == []
    again = json.loads((out / "compare.json").read_text())["doors"]["building"]
    assert again["episodes"] == res["episodes"] and again["table"] == res["table"]
    names = [r["controller"] for r in res["table"]]
    assert names == ["always-open", "best-static", "density-threshold", "ppo-seed0", "ppo-seed1", "ppo (2 seeds)"]
    assert res["n_doors"] == 3 and len(res["best_static_openings"]) == 3
    by = {r["controller"]: r for r in res["table"]}
    assert by["best-static"]["spec"]["opening"] == res["best_static_openings"]
    assert by["density-threshold"]["spec"]["initial"] == res["best_static_openings"]
    # ΔJ is paired by crowd seed on the fresh seeds
    base = {e["seed"]: e["flow"] for e in res["episodes"]["best-static"]}
    for name in ("always-open", "density-threshold", "ppo-seed0"):
        d = [e["flow"] - base[e["seed"]] for e in res["episodes"][name]
             if e["flow"] is not None and base[e["seed"]] is not None]
        assert by[name]["dJ_vs_best_static"]["mean"] == pytest.approx(np.mean(d))
        assert by[name]["dJ_vs_best_static"]["n"] == len(d)
    assert {e["seed"] for e in res["episodes"]["ppo-seed1"]} == set(res["seeds"])
    md = (out / "compare.md").read_text()
    assert "best static opening per door (" in md and "ppo (2 seeds) − best static: ΔJ" in md
    assert "| controller | J [p/s] |" in md
    assert (out / "compare.png").stat().st_size > 0


@pytest.mark.parametrize("extra, match", [
    (["--best-static-w", "6"], "--best-static-w: building has no single door width"),
    (["--best-static-openings", "0.5,1"], "--best-static-openings must be 3 openings"),
    (["--door-static-levels", "0.5,1.5"], "--door-static-levels must be openings in \\(0, 1\\], got 1.5"),
    (["--door-static-levels", "a"], "--door-static-levels must be comma-separated numbers"),
])
def test_errors_are_one_line(extra, match):
    from evacgym.studies.compare.cli import add_arguments
    import argparse

    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args([*DOOR, *extra])
    with pytest.raises(ValueError, match=match) as exc:
        Config.from_args(args)
    assert "\n" not in str(exc.value)


def test_best_static_openings_on_a_paper_layout_is_an_error():
    with pytest.raises(ValueError, match="one-door has one: give --best-static-w"):
        Config(part="doors", door_layout="one-door", door_n_agents=N, best_static_openings="0.5")


def test_given_openings_skip_the_selection(tmp_path):
    cfg = Config(part="doors", out=str(tmp_path), door_layout="building", door_n_agents=N, door_time_limit=LIMIT, door_seeds=2,
                 controllers="always-open,best-static", best_static_openings="1,0.8,1", workers=0, no_progress=True)
    res = study.run(cfg)["doors"]["building"]
    assert "best_static_selection" not in res and res["best_static_openings"] == [1.0, 0.8, 1.0]
    assert [r["controller"] for r in res["table"]] == ["always-open", "best-static"]
    assert res["table"][1]["opening"] == pytest.approx(np.mean([1.0, 0.8, 1.0]), abs=0.02)


def _openings_over_time(ctrl, seed=5, steps=8):
    from evacgym.envs.door_control import DoorControlEnv

    env = DoorControlEnv(**ENV)
    try:
        ctrl.reset(env)
        obs, info = env.reset(options={"sim_seed": seed, **ctrl.reset_options()})
        ctrl.reset(env, obs, info)
        out = [(0.0, list(info["openings"]))]
        for _ in range(steps):
            obs, _, te, tr, info = env.step(ctrl.act(obs))
            out.append((float(info["time"]), list(info["openings"])))
            if te or tr:
                break
        return out
    finally:
        env.close()


def test_a_schedule_holds_each_door_until_its_delay_then_opens_it():
    trace = _openings_over_time(dc.OpeningSchedule(delays=[0.0, 2.0, 0.0], initial=[1.0, 0.0, 0.5]))
    before = [o for t, o in trace if t <= 2.0]
    assert all(o[1] == pytest.approx(0.0, abs=1e-9) for o in before)  # door 1 shut until 2 s
    assert all(o[2] == pytest.approx(1.0, abs=0.05) for t, o in trace if t >= 1.5)  # door 2 opened at once
    assert trace[-1][1][1] > 0.2  # door 1 opening after its delay (the leaves slide)
    # no delay and open from the start is always-open, episode for episode
    a = dc.run_episode(ENV, ("schedule", {"delays": [0, 0, 0], "initial": 1.0}), 7)
    b = dc.run_episode(ENV, ("always-open", {}), 7)
    assert {k: v for k, v in a.items() if k != "controller"} == {k: v for k, v in b.items() if k != "controller"}


@pytest.mark.parametrize("kwargs, match", [
    (dict(delays=[]), "delays must be a non-empty list"),
    (dict(delays=[1.0, -1.0, 0.0]), r"delays\[1\] must be a number of seconds >= 0"),
    (dict(delays=[1.0, 1.0, 1.0], initial=[0.0, 0.5]), "initial has 2 openings, delays has 3"),
    (dict(delays=[1.0, 1.0, 1.0], initial=1.5), r"initial must be a number in \[0, 1\]"),
])
def test_schedule_errors_name_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        dc.OpeningSchedule(**kwargs)


def test_a_schedule_of_the_wrong_length_for_the_env_is_an_error():
    with pytest.raises(ValueError, match="delays has 2 values, the env has 3 doors"):
        dc.run_episode(ENV, ("schedule", {"delays": [0.0, 1.0]}), 5)


def test_schedule_search_starts_at_always_open_and_uses_only_selection_seeds(monkeypatch):
    seen = _record_seeds(monkeypatch)
    sel = study.select_schedule(dict(ENV), 3, trials=3, select_seeds=[0, 1], max_delay=4.0, seed=0)
    assert set(seen) == {0, 1} and len(seen) == 6 and sel["episodes"] == 6
    first = sel["table"][0]
    assert first["delays"] == [0.0, 0.0, 0.0] and first["initial"] == [1.0, 1.0, 1.0]
    assert all(0 <= d <= 4.0 for r in sel["table"] for d in r["delays"])
    ok = [r for r in sel["table"] if r["J"] is not None and not r["n_unfinished"]]
    best = max(ok, key=lambda r: r["J"])
    assert (sel["delays"], sel["initial"]) == (best["delays"], best["initial"])


def test_compare_with_the_schedule_controller(tmp_path):
    cfg = Config(part="doors", out=str(tmp_path), door_layout="building", door_n_agents=N, door_time_limit=LIMIT,
                 door_seeds=2, door_select_seeds=2, controllers="best-static,schedule", best_static_openings="1,1,1",
                 door_schedule_trials=2, workers=0, no_progress=True)
    res = study.run(cfg)["doors"]["building"]
    by = {r["controller"]: r for r in res["table"]}
    s = res["schedule_selection"]
    assert by["schedule"]["spec"] == {"delays": s["delays"], "initial": s["initial"]}
    assert "dJ_vs_best_static" in by["schedule"] and s["seeds"] == [0, 1]
    from evacgym.studies.compare import report

    assert "TPE trials (the first: always-open)" in report._doors_markdown(res)


def test_the_schedule_controller_needs_a_scene_without_one_door_width():
    with pytest.raises(ValueError, match="--controllers schedule applies to scenes without a single door width"):
        Config(part="doors", door_layout="one-door", door_n_agents=N, controllers="best-static,schedule")
    with pytest.raises(ValueError, match="--door-schedule-trials must be >= 1"):
        Config(part="doors", door_layout="building", door_n_agents=N, door_schedule_trials=0)


def test_training_curves_come_from_each_models_held_out_evaluations(tmp_path):
    from evacgym.studies.compare import report

    run = tmp_path / "seed_0"
    (run / "eval").mkdir(parents=True)
    np.savez(run / "eval" / "evaluations.npz", timesteps=np.array([8, 16]),
             results=np.array([[-9.0, -11.0], [-3.0, -2.0]]), ep_lengths=np.array([[120, 120], [40, 38]]))
    (run / "result.json").write_text(json.dumps({"heldout": {"seeds": [1000000, 1000001],
                                                             "always-open": {"return": -2.4}}}))
    curve = study._training_curve(str(run / "model.zip"))
    assert curve["timesteps"] == [8, 16] and curve["mean_return"] == [-10.0, -2.5]
    assert curve["mean_length"] == [120.0, 39.0] and curve["always_open_return"] == -2.4
    assert study._training_curve(str(tmp_path / "elsewhere" / "model.zip")) is None
    res = {"training_curves": {"ppo-seed0": curve}}
    (line,) = [ln for ln in report._training_text(res) if ln]
    assert "-10.00 at 8 decisions, -2.50 at 16" in line and "(always-open: -2.40)" in line
    report._plot_training({"doors": {"building": res}}, tmp_path / "training.png")
    assert (tmp_path / "training.png").stat().st_size > 0


def test_a_release_falls_on_the_decision_at_or_after_its_delay_without_drift():
    class Grid:  # the two things a controller asks of its env
        control_interval = 0.1

        @staticmethod
        def action_from_openings(openings):
            return list(openings)

    ctrl = dc.OpeningSchedule(delays=[0.8, 0.25, 0.0], initial=0.0)
    ctrl.env, ctrl.n_doors, ctrl._k = Grid(), 3, 0
    acts = [ctrl.act(None) for _ in range(12)]
    first_open = [next(k for k, a in enumerate(acts) if a[i] == 1.0) for i in range(3)]
    assert first_open == [8, 3, 0]  # 0.8 s is decision 8 (a running sum of 0.1 would give 9)
    assert ctrl.release_times(0.1) == pytest.approx([0.8, 0.3, 0.0])


def test_schedule_options_are_checked_before_any_episode(monkeypatch, tmp_path):
    with pytest.raises(ValueError, match="--door-schedule-max-delay must be below --door-time-limit"):
        Config(part="doors", door_layout="building", door_n_agents=N, door_time_limit=LIMIT,
               controllers="schedule", door_schedule_max_delay=LIMIT)
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "optuna" else real(name, *a))
    with pytest.raises(ValueError, match="--controllers schedule needs optuna"):
        Config(part="doors", door_layout="building", door_n_agents=N, door_time_limit=LIMIT, controllers="schedule")


def test_a_bad_episode_store_path_is_an_error_before_any_episode(tmp_path, capsys, monkeypatch):
    out = tmp_path / "cmp"
    (out / "runs.episodes.sqlite").mkdir(parents=True)
    monkeypatch.setattr(dc, "_episode_job", lambda j: pytest.fail("an episode ran"))
    assert main(["compare", "--out", str(out), *DOOR, "--controllers", "always-open"]) == 2
    assert "runs.episodes.sqlite' is a folder" in capsys.readouterr().err
