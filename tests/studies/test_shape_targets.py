"""Shape targets of evacgym calibrate: argmax / order / band scored met, not met or undecided from
paired t intervals; target files (JSON, TOML) read strictly; the built-in paper-landscape set; the
combined objective; a tiny end-to-end score-only run and a calibration with shape targets."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evacgym.cli import main
from evacgym.studies.calibrate.study import Calibrator, SearchSpace, Target, load_targets, split_scene
from evacgym.studies.calibrate.targets import (PAPER_LANDSCAPE, ShapeTarget, load_target_file, parse_target_doc, score_shape,
                                        score_value)
from evacgym.sfm import make_layout
from evacgym.sfm.readings import READINGS

NOISE = [0.3, -0.2, 0.1, -0.25, 0.05]  # per-seed, shared by every scene (common random numbers)


def _values(table: dict[str, list[float]]):
    return lambda scene, obs: table[scene]


def _flows(mean: float, jitter: float = 0.0, noise=NOISE) -> list[float]:
    """Per-seed flows: a common seed effect plus a small scene-specific jitter."""
    return [mean + n + jitter * ((-1) ** k) * (k + 1) / 5 for k, n in enumerate(noise)]


# ------------------------------------------------------------------------------------- order
@pytest.mark.parametrize("mean_a, margin, status", [(7.0, 0.0, "met"), (6.0, 0.0, "not met"), (6.52, 0.0, "undecided"),
                                                    (7.0, 0.4, "met"), (7.0, 0.65, "not met"), (7.0, 0.5, "undecided"),
                                                    (6.2, -0.5, "met")])
def test_order_statuses(mean_a, margin, status):
    t = ShapeTarget("o", "order", a=("one-door:4:6",), b=("none",), margin=margin)
    v = _values({"one-door:4:6": _flows(mean_a, 0.1), "none": _flows(6.5)})
    r = score_shape(t, v)
    assert r["status"] == status
    assert (r["penalty"] == 0.0) == (r["worst"]["lo"] >= margin)
    assert r["penalty"] == pytest.approx(max(0.0, margin - r["worst"]["lo"]) ** 2 / 0.65 ** 2)


def test_order_uses_paired_differences():
    """The seed effect is large (per-scene CIs overlap widely) but the paired difference is clear."""
    big = [3.0 * n for n in NOISE]
    a, b = _flows(7.0, 0.01, big), _flows(6.8, 0.0, big)
    r = score_shape(ShapeTarget("o", "order", a=("one-door:4:6",), b=("none",)), _values({"one-door:4:6": a, "none": b}))
    assert r["status"] == "met" and r["worst"]["mean"] == pytest.approx(0.2, abs=0.02)
    # unpaired (seeds shuffled) the same numbers cannot decide it
    r2 = score_shape(ShapeTarget("o", "order", a=("one-door:4:6",), b=("none",)),
                     _values({"one-door:4:6": a, "none": b[::-1]}))
    assert r2["status"] == "undecided"


def test_order_many_pairs_and_missing_values():
    t = ShapeTarget("o", "order", a=("none",), b=("one-door:4:2", "one-door:4:3"))
    good = {"none": _flows(6.5), "one-door:4:2": _flows(5.0, 0.1), "one-door:4:3": _flows(5.5, 0.1)}
    assert score_shape(t, _values(good))["status"] == "met"
    bad = dict(good, **{"one-door:4:3": _flows(8.0, 0.1)})
    r = score_shape(t, _values(bad))
    assert r["status"] == "not met" and r["worst"]["b"] == "one-door:4:3" and r["counts"]["met"] == 1
    # an unfinished run (None) drops its seed from the pairs; no common seed at all: no data, infinite penalty
    gaps = dict(good, **{"one-door:4:2": [None, None] + _flows(5.0, 0.1)[2:]})
    assert score_shape(t, _values(gaps))["pairs"][0]["n"] == 3
    none = dict(good, **{"one-door:4:2": [None] * 5})
    r = score_shape(t, _values(none))
    assert r["status"] == "no data" and r["penalty"] == float("inf")
    # one seed: the interval is unbounded (undecided), the gap is taken at the mean
    one = {k: v[:1] for k, v in bad.items()}
    r = score_shape(t, _values(one))
    assert r["status"] == "undecided" and r["gap"] == pytest.approx(8.32 - 6.8)  # seed 0: 8 + 0.3 + 0.02 jitter vs 6.5 + 0.3


# ------------------------------------------------------------------------------------- band
@pytest.mark.parametrize("mean_a, status", [(6.6, "met"), (8.0, "not met"), (5.0, "not met"), (7.1, "undecided")])
def test_band_statuses(mean_a, status):
    t = ShapeTarget("b", "band", a=("one-door:4:12",), b=("none",), x=0.65)
    r = score_shape(t, _values({"one-door:4:12": _flows(mean_a, 0.1), "none": _flows(6.5)}))
    assert r["status"] == status
    lo, hi = r["worst"]["lo"], r["worst"]["hi"]
    assert r["gap"] == pytest.approx(max(0.0, hi - 0.65, -0.65 - lo))


# ------------------------------------------------------------------------------------- argmax
W = [2, 4, 6, 8, 10]
SC = [f"one-door:4:{w}" for w in W]


def _peak(means: list[float], jitter=0.1):
    return _values({s: _flows(m, jitter * (i + 1) / 3) for i, (s, m) in enumerate(zip(SC, means))})


@pytest.mark.parametrize("means, winner, tol, status", [
    ([6, 8, 10, 8.5, 7], "one-door:4:6", 0, "met"),
    ([6, 8, 10, 8.5, 7], "one-door:4:8", 0, "not met"),      # 4:6 significantly above 4:8
    ([6, 8, 10, 9.99, 7], "one-door:4:6", 0, "undecided"),   # 4:8 within noise of 4:6
    ([6, 8, 10, 9.99, 7], "one-door:4:6", 2, "met"),         # tolerance 2 diameters accepts w = 4..8
    ([6, 8, 9.0, 10, 7], "one-door:4:6", 2, "met"),          # the best (w = 8) is accepted
    ([6, 8, 9.0, 10, 7], "one-door:4:4", 0, "not met"),
])
def test_argmax_statuses(means, winner, tol, status):
    t = ShapeTarget("a", "argmax", scenes_set=tuple(SC), winner=winner, tolerance=tol)
    r = score_shape(t, _peak(means))
    assert r["status"] == status, r
    assert r["best"] == SC[int(np.argmax(means))]
    assert (r["penalty"] == 0) == (status == "met")


def test_argmax_tolerance_must_exclude_something():
    with pytest.raises(ValueError, match="accepts every scene"):
        ShapeTarget("a", "argmax", scenes_set=tuple(SC), winner=SC[2], tolerance=4)
    with pytest.raises(ValueError, match="winner: must be one of the scenes"):
        ShapeTarget("a", "argmax", scenes_set=tuple(SC), winner="one-door:4:7")


# ------------------------------------------------------------------------------------- value
@pytest.mark.parametrize("op, mean, status", [("eq", 6.5, "met"), ("eq", 9.0, "not met"), ("eq", 7.1, "undecided"),
                                              ("le", 0.1, "met"), ("le", 0.5, "not met"), ("ge", 0.5, "met")])
def test_value_statuses(op, mean, status):
    t = Target("none", "flow", 6.5 if op == "eq" else 0.2, 0.65 if op == "eq" else 0.1, op)
    noise = [0.1 * n for n in NOISE] if op != "eq" else NOISE
    r = score_value(t, [mean + n for n in noise])
    assert r["status"] == status and r["penalty"] == pytest.approx(t.residual(r["mean"]) ** 2)


def test_objective_adds_shape_penalties(tmp_path):
    """evaluate(): chi2 = value χ² + Σ (gap / uncertainty)² of the shape targets."""
    def runner(reading, scenes, seeds):
        f = {"none": 6.5, "one-door:4:6": 6.0}
        return [{"status": "ok", "finished": True, "flow": f[s] + NOISE[k], "mean_inner_density": None,
                 "mean_overlap": None, "p_block_exit": None, "p_block_vestibule_door": None,
                 "p_block_inside_vestibule": None} for s, k in zip(scenes, seeds)]

    order = ShapeTarget("o", "order", a=("one-door:4:6",), b=("none",), margin=0.5, uncertainty=0.25)
    cal = Calibrator([Target("none", "flow", 6.0, 0.5), order], READINGS["spec"], SearchSpace(), tmp_path,
                     runner=runner, log=lambda s: None)
    ev = cal.evaluate(READINGS["spec"], 4)
    assert ev["chi2_value"] == pytest.approx(((6.5 + np.mean(NOISE[:4]) - 6.0) / 0.5) ** 2)
    assert ev["shape"][0]["status"] == "not met" and ev["shape"][0]["gap"] == pytest.approx(1.0)  # no seed noise in D
    assert ev["chi2"] == pytest.approx(ev["chi2_value"] + (1.0 / 0.25) ** 2)


# ------------------------------------------------------------------------------------- files
def _doc(**entry):
    base = {"id": "x", "kind": "order", "observable": "flow", "a": "one-door:4:6", "b": "none"}
    base.update(entry)
    return {"targets": [{k: v for k, v in base.items() if v is not None}]}


@pytest.mark.parametrize("entry, what", [
    ({"kind": "peak"}, "field 'kind': must be one of value, argmax, order, band"),
    ({"b": "one-door:9"}, "field 'b': scene 'one-door:9': a vestibule scene needs d and w"),
    ({"b": "hall"}, "field 'b': scene must be 'none'"),
    ({"a": None}, "missing field 'a'"),
    ({"kind": "band"}, "missing field 'x'"),
    ({"kind": None}, "missing field 'kind'"),
    ({"x": 1.0}, "field 'x': unknown for kind order"),
    ({"observable": "speed"}, "field 'observable'"),
    ({"b": "none@vd=30"}, "vd must be in (0, 20]"),
    ({"margin": "big"}, "field 'margin': must be a finite number"),
    ({"kind": "argmax", "a": None, "b": None, "scenes": ["none", "one-door:4:6"], "winner": "one-door:4:7"},
     "winner: must be one of the scenes"),
    ({"kind": "value", "a": None, "b": None, "scene": "none", "value": 1, "uncertainty": 1,
      "observable": "mean_inner_density"}, "not defined for layout 'none'"),
])
def test_file_errors_are_one_line(entry, what):
    with pytest.raises(ValueError) as exc:
        parse_target_doc(_doc(**entry), "t.json")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("t.json target 1") and what in msg, msg


def test_file_format_json_toml_and_syntax_errors(tmp_path):
    doc = {"targets": [
        {"id": "peak", "kind": "argmax", "observable": "flow", "scenes": ["one-door:4:5", "one-door:4:6", "one-door:4:8"],
         "winner": "one-door:4:6", "tolerance": 1, "v_d": 3, "statement": "peak at w = 6"},
        {"id": "gain", "kind": "order", "observable": "flow", "a": "one-door:4:6", "b": "none", "margin": 1.5},
        {"id": "conv", "kind": "band", "observable": "flow", "a": ["one-door:4:11", "one-door:4:12"], "b": "none",
         "x": 0.65, "n": 600, "time_limit": 600},
        {"id": "bc", "kind": "value", "observable": "p_block_exit", "scene": ["one-door:4:5", "one-door:4:6"],
         "value": 0.2, "uncertainty": 0.1, "op": "le"}]}
    p = tmp_path / "t.json"
    p.write_text(json.dumps(doc))
    tg = load_targets(str(p))
    assert [t.label for t in tg] == ["peak", "gain", "conv", "bc[one-door:4:5]", "bc[one-door:4:6]"]
    assert tg[0].scenes == ("one-door:4:5@vd=3", "one-door:4:6@vd=3", "one-door:4:8@vd=3")
    assert tg[0].accepted() == ["one-door:4:5@vd=3", "one-door:4:6@vd=3"]
    assert tg[2].pairs == (("one-door:4:11@n=600,tl=600", "none@n=600,tl=600"),
                           ("one-door:4:12@n=600,tl=600", "none@n=600,tl=600"))
    assert isinstance(tg[3], Target) and tg[3].kind == "le"
    toml = tmp_path / "t.toml"
    toml.write_text('[[targets]]\nid = "gain"\nkind = "order"\nobservable = "flow"\na = "one-door:4:6"\n'
                    'b = "none"\nmargin = 1.5\n')
    assert load_targets(str(toml)) == (tg[1],)
    bad = tmp_path / "bad.json"
    bad.write_text('{"targets": [\n {"id": "x",}\n]}')
    with pytest.raises(ValueError, match=r"bad.json line 2, column \d+: not valid JSON"):
        load_targets(str(bad))
    dup = tmp_path / "dup.json"
    dup.write_text(json.dumps({"targets": [doc["targets"][1], doc["targets"][1]]}))
    with pytest.raises(ValueError, match="target 2 \\(id 'gain'\\), field 'id': already used by target 1"):
        load_targets(str(dup))


def test_scene_settings_and_store_keys(tmp_path):
    assert split_scene("one-door:4:6@vd=3,n=600") == ("one-door:4:6", {"v_d": 3.0, "n_agents": 600})
    for bad, what in (("none@n=2.5", "integer"), ("none@speed=3", "vd=V_D"), ("none@vd=3,vd=4", "twice")):
        with pytest.raises(ValueError, match=what):
            split_scene(bad)
    cal = Calibrator([Target("none", "flow", 6.5, 0.65)], READINGS["spec"], SearchSpace(), tmp_path,
                     runner=lambda *a: [], log=lambda s: None, n_agents=200, v_d=6.0)
    r = READINGS["spec"]
    # a scene that fixes the calibration's own settings is the same run (old stores stay valid)
    assert cal._key(r, "none@vd=6,n=200", 0) == cal._key(r, "none", 0)
    assert cal._key(r, "none@vd=3", 0) != cal._key(r, "none", 0)
    (t,) = cal.tasks(r, ["one-door:4:6@vd=3,n=600,tl=600"], [1])
    assert (t.v_d, t.n_agents, t.time_limit, t.d, t.w) == (3.0, 600, 600.0, 4.0, 6.0)


# ------------------------------------------------------------------------------------- built-in set
def test_paper_landscape_loads_and_every_scene_is_valid():
    tg = load_targets("paper-landscape")
    assert tg is PAPER_LANDSCAPE
    ids = [t.label for t in tg]
    assert len(ids) == len(set(ids))
    assert all((t.statement if isinstance(t, ShapeTarget) else t.note).strip() for t in tg)
    kinds = {t.kind for t in tg}
    assert {"argmax", "order", "band", "eq", "le"} <= kinds
    scenes = {s for t in tg for s in t.scenes}
    settings = set()
    for s in scenes:
        base, st = split_scene(s)
        assert "v_d" in st and "n_agents" in st  # independent of --vd and --n
        settings.add((st["v_d"], st["n_agents"]))
        from evacgym.studies.calibrate.study import parse_scene

        make_layout(*parse_scene(s))
    assert settings == {(6.0, 200), (3.0, 200), (6.0, 600)}
    by = {t.label: t for t in tg}
    assert by["one-door.largest-gain"].winner == "one-door:4:6@vd=6,n=200"
    assert by["two-door.d4-peak"].winner == "two-door:4:8@vd=6,n=200"
    assert by["vd3.two-door.d5-peak"].winner == "two-door:5:8@vd=3,n=200"
    assert by["one-door.gain-4ps"].margin == 4.0


# ------------------------------------------------------------------------------------- end to end
N, TL = 12, 20.0


def test_score_only_end_to_end(tmp_path, capsys):
    p = tmp_path / "t.json"
    p.write_text(json.dumps({"targets": [
        {"id": "peak", "kind": "argmax", "observable": "flow", "scenes": ["one-door:4:2", "one-door:4:6", "none"],
         "winner": "one-door:4:6"},
        {"id": "above", "kind": "order", "observable": "flow", "a": "one-door:4:6", "b": "one-door:4:2"}]}))
    out = tmp_path / "out"
    argv = ["calibrate", "--targets", str(p), "--score-only", "--reading", "spec", "--seeds", "2", "--n", str(N),
            "--time-limit", str(TL), "--out", str(out)]
    assert main(argv) == 0
    rep = json.loads((out / "targets_report.json").read_text())
    assert [r["id"] for r in rep["targets"]] == ["peak", "above"]
    assert all(r["status"] in ("met", "not met", "undecided", "no data") for r in rep["targets"])
    assert rep["simulated"] == 6 and rep["n_seeds"] == 2
    assert rep["objective"] == pytest.approx(sum(r["penalty"] for r in rep["targets"]))
    printed = capsys.readouterr().out
    assert "| peak | argmax |" in printed and (out / "targets_report.md").read_text().count("| above |") == 1
    assert main(argv) == 0  # from the store
    assert json.loads((out / "targets_report.json").read_text())["simulated"] == 0
    # a calibration (no search) with the same targets reports their statuses too
    assert main(["calibrate", "--targets", str(p), "--budget", "0", "--final-seeds", "2", "--compare", "",
                 "--sens-seeds", "0", "--base", "spec", "--n", str(N), "--time-limit", str(TL),
                 "--out", str(out)]) == 0
    res = json.loads((out / "calibration.json").read_text())
    ev = res["final"][0]
    assert res["simulated"] == 0 and [s["id"] for s in ev["shape"]] == ["peak", "above"]
    assert ev["chi2"] == pytest.approx(ev["shape_penalty"])
    assert "## Shape targets" in (out / "calibration.md").read_text()


def test_score_only_bad_arguments_fail_before_any_run(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["calibrate", "--targets", "paper", "--reading", "spec", "--out", str(out)]) == 2
    assert "--reading" in capsys.readouterr().err
    assert main(["calibrate", "--targets", str(tmp_path / "no.json"), "--score-only", "--out", str(out)]) == 2
    assert not (out / "runs.jsonl").exists()


def test_the_documented_example_loads(tmp_path):
    """docs/fidelity.md §3's example target file is valid."""
    import pathlib
    import re

    doc = (pathlib.Path(__file__).parents[2] / "docs" / "fidelity.md").read_text()
    (block,) = re.findall(r"```json\n(.*?)```", doc, re.S)
    p = tmp_path / "targets.json"
    p.write_text(block)
    tg = load_target_file(p)
    assert [t.label for t in tg] == ["peak", "gain", "converges", "exit-bc"]
    assert tg[0].accepted() == ["one-door:4:6@vd=6"]


def test_score_only_on_fresh_seeds_uses_the_seed_base(tmp_path, capsys):
    """``--seed-base``: a fitted reading is scored on seeds the fit never saw."""
    import json as _json

    from evacgym.cli import main

    tf = tmp_path / "t.json"
    tf.write_text(_json.dumps({"targets": [{"id": "bare", "kind": "value", "observable": "flow", "scene": "none",
                                            "value": 5.0, "uncertainty": 5.0}]}))
    out = tmp_path / "o"
    args = ["calibrate", "--targets", str(tf), "--score-only", "--seeds", "2", "--max-seeds", "2", "--n", "12",
            "--time-limit", "30", "--out", str(out)]
    assert main([*args, "--seed-base", "500"]) == 0
    rows = [_json.loads(x) for x in (out / "runs.jsonl").read_text().splitlines()]
    assert sorted(r["seed"] for r in rows) == [500, 501]
    assert _json.loads((out / "targets_report.json").read_text())["seed_base"] == 500
    capsys.readouterr()
    assert main(["calibrate", "--targets", str(tf), "--seed-base", "5", "--out", str(tmp_path / "x")]) == 2
    assert "--seed-base" in capsys.readouterr().err


# ------------------------------------------------------------------------------------- censored (unfinished) runs
def test_censored_flow_bounds_are_the_engine_count_over_the_time_limit():
    from evacgym.studies.calibrate.targets import censored_flow

    assert censored_flow(200, 120.0) == (0.0, 180 / 120.0)
    assert censored_flow(12, 30.0) == (0.0, 11 / 30.0)  # ⌈0.9 · 12⌉ = 11


CENS = (0.0, 1.5)  # an unfinished run's flow: somewhere in [0, n_target / T)


def test_an_order_against_unfinished_runs_is_decided_by_their_bound():
    """The bare room (J ≈ 6.5) is above a scene whose runs never finish (J < 1.5): met, and never
    'no data' any more; the reverse statement is not met."""
    t = ShapeTarget("o", "order", a=("none",), b=("one-door:4:2",), margin=0.0)
    v = _values({"none": _flows(6.5), "one-door:4:2": [CENS] * 5})
    r = score_shape(t, v)
    assert r["status"] == "met" and r["worst"]["censored"] == 5
    assert r["worst"]["lo"] == pytest.approx(min(_flows(6.5)) - 1.5, abs=1.0)  # pessimistic end: b at its bound
    rev = score_shape(ShapeTarget("o", "order", a=("one-door:4:2",), b=("none",)), v)
    assert rev["status"] == "not met"


def test_a_censored_run_never_decides_a_close_comparison():
    """Against a scene near the bound, a censored run leaves the statement undecided either way,
    where treating it at either end would have decided it."""
    near = {"none": [1.4 + 0.01 * n for n in NOISE], "one-door:4:2": [CENS] * 5}
    for a, b in (("none", "one-door:4:2"), ("one-door:4:2", "none")):
        r = score_shape(ShapeTarget("o", "order", a=(a,), b=(b,)), _values(near))
        assert r["status"] == "undecided", (a, b, r["worst"])
    for end in (0.0, 1.5):  # either end alone decides it
        exact = dict(near, **{"one-door:4:2": [end] * 5})
        assert score_shape(ShapeTarget("o", "order", a=("none",), b=("one-door:4:2",)), _values(exact))["status"] != "undecided"


def test_exact_values_score_as_before_with_bounds_of_equal_ends():
    """A value given as (v, v) is the value v: the same record."""
    t = ShapeTarget("o", "order", a=("one-door:4:6",), b=("none",), margin=0.4)
    a, b = _flows(7.0, 0.1), _flows(6.5)
    assert score_shape(t, _values({"one-door:4:6": a, "none": b})) == \
        score_shape(t, _values({"one-door:4:6": [(x, x) for x in a], "none": b}))


def test_argmax_with_unfinished_scenes_in_the_set():
    """The peak is found although the narrowest door never finishes (the landscape's 'no data' case)."""
    t = ShapeTarget("a", "argmax", scenes_set=tuple(SC), winner="one-door:4:6", tolerance=0)
    table = {s: _flows(m, 0.05 * i) for i, (s, m) in enumerate(zip(SC, [6, 8, 10, 8.5, 7]))}
    table[SC[0]] = [CENS] * 5
    r = score_shape(t, _values(table))
    assert r["status"] == "met" and r["best"] == "one-door:4:6"
    assert r["means"][SC[0]]["censored"] == 5


def test_band_with_a_censored_side_is_undecided_not_met():
    """|J(a) − J(b)| ≤ x cannot be met when b is only bounded, but is not met when even the bound is
    too far."""
    t = ShapeTarget("b", "band", a=("none",), b=("one-door:4:2",), x=0.65)
    near = _values({"none": [1.0 + 0.01 * n for n in NOISE], "one-door:4:2": [CENS] * 5})
    assert score_shape(t, near)["status"] == "undecided"
    far = _values({"none": _flows(6.5), "one-door:4:2": [CENS] * 5})
    assert score_shape(t, far)["status"] == "not met"


def test_value_target_on_censored_runs():
    t = Target("one-door:4:2", "flow", 2.0, 0.1, "le")
    assert score_value(t, [CENS] * 5)["status"] == "met"  # J < 1.5 ≤ 2
    assert score_value(Target("one-door:4:2", "flow", 1.0, 0.1, "le"), [CENS] * 5)["status"] == "undecided"


def test_the_calibrator_passes_unfinished_runs_as_censored_flows(tmp_path):
    """End to end: a scene whose runs cannot finish in the time limit is scored from its bound, not
    'no data' (the paper-landscape's narrow doors at v_d = 6)."""
    p = tmp_path / "t.json"
    p.write_text(json.dumps({"targets": [
        {"id": "bare-above-slow", "kind": "order", "observable": "flow", "a": "none@tl=30", "b": "none@tl=1"}]}))
    out = tmp_path / "out"
    assert main(["calibrate", "--targets", str(p), "--score-only", "--reading", "spec", "--seeds", "2", "--n", "12",
                 "--out", str(out)]) == 0
    rows = [json.loads(x) for x in (out / "runs.jsonl").read_text().splitlines()]
    assert {r["finished"] for r in rows if r["scene"] == "none@tl=1"} == {False}
    (rec,) = json.loads((out / "targets_report.json").read_text())["targets"]
    assert rec["status"] != "no data" and rec["worst"]["censored"] == 2 and rec["worst"]["n"] == 2


def test_paper_landscape_core_is_the_d4_part_plus_the_d4_peak():
    from evacgym.studies.calibrate.targets import PAPER_LANDSCAPE_CORE

    core = load_targets("paper-landscape-core")
    assert core is PAPER_LANDSCAPE_CORE
    scenes = {s for t in core for s in ((t.scene,) if isinstance(t, Target) else t.scenes)}
    assert len(scenes) == 25 and all(s.endswith("@vd=6,n=200") for s in scenes)
    assert all(s.startswith("none") or s.split("@")[0].split(":")[1] == "4" for s in scenes)
    full_ids = {getattr(t, "id", None) or t.label for t in PAPER_LANDSCAPE}
    ids = [getattr(t, "id", None) or t.label for t in core]
    assert set(ids) - full_ids == {"one-door.d4-peak"} and "two-door.d4-peak" in ids and "spec.J-bare" in ids
