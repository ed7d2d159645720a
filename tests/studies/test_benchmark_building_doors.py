"""docs/benchmark.md's "Door control on building (issue 25)" subsection cannot drift from the study it
reports: its table, ΔJ and training lines are what `evacgym compare` writes for the JSON kept in
docs/benchmark/building-doors-study/, and the numbers of its prose are recomputed here from that JSON
and from the trainings' own records under results/building-doors/train/."""

import json
from pathlib import Path

from evacgym.studies.compare import report

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
DATA = DOCS / "benchmark" / "building-doors-study"
PAGE = DOCS / "benchmark.md"


def _section() -> str:
    text = PAGE.read_text()
    start = text.index("### Door control on building (issue 25)")
    nxt = text.find("\n## ", start + 5)
    return text[start:] if nxt < 0 else text[start:nxt]


def _doors() -> dict:
    return json.loads((DATA / "compare.json").read_text())


def _ci(row: dict, key: str = "dJ_vs_best_static") -> str:
    return f"{row[key]['mean']:+.3f} ± {row[key]['ci']:.3f}"


def test_the_tables_are_generated_from_the_json():
    doors = _doors()["doors"]["building"]
    sec = _section()
    md = report._doors_markdown(doors)
    lines = [ln for ln in md.splitlines() if ln.startswith("| ") or ln.startswith("- ")]
    assert lines and not [ln for ln in lines if ln not in sec]
    assert md in (DATA / "compare.md").read_text()
    assert (DATA / "compare.png").stat().st_size > 0 and (DATA / "training.png").stat().st_size > 0


def test_the_study_is_the_one_the_issue_asks_for_and_the_page_says():
    res = _doors()
    doors = res["doors"]["building"]
    args = res["config"]["args"]
    sec = _section()
    assert args["door_layout"] == "building" and doors["env"]["n_agents"] == 300
    assert f"{len(doors['seeds'])} fresh" in sec and len(doors["seeds"]) == 20
    sel = doors["best_static_selection"]
    assert not set(sel["seeds"]) & set(doors["seeds"]) and sel["designs"] == 64
    assert not set(doors["schedule_selection"]["seeds"]) & set(doors["seeds"])
    models = [m for m in args["door_ppo"].split(",") if m]
    assert len(models) >= 3  # the issue: >= 3 seeds
    for m in models:  # each a finished training of >= 20 000 decisions on this env
        folder = ROOT / Path(m).parent
        result = json.loads((folder / "result.json").read_text())
        assert result["timesteps"] >= 20_000
        trained = {k: v for k, v in json.loads((folder / "config.json").read_text())["env"].items() if k != "id"}
        assert {k: trained.get(k) for k in doors["env"]} == doors["env"]
    walls = [json.loads((ROOT / Path(m).parent / "result.json").read_text())["train_wall_s"] for m in models]
    assert ", ".join(f"seed {i} {w:,.0f} s".replace(",", " ") for i, w in enumerate(walls)) in sec
    flat = " ".join(sec.split())
    assert f"In all {sum(walls) / 3600:.1f} h of wall time" in flat
    assert f"Seed 2, the least disturbed, took {walls[2] / 20480:.3f} s a decision" in flat
    # "seeds 1 and 2 were cut and resumed": their config.json records more than one segment, seed 0's one
    segments = [len(json.loads((ROOT / Path(m).parent / "config.json").read_text())["segments"]) for m in models]
    assert segments[0] == 1 and min(segments[1:]) > 1 and "seeds 1 and 2 were cut and resumed" in flat
    assert f"the rest {doors['wall_s']:.0f} s on 2 workers" in sec


def test_the_prose_numbers_come_from_the_json():
    doors = _doors()["doors"]["building"]
    sec = " ".join(_section().split())  # the prose wraps lines
    by = {r["controller"]: r for r in doors["table"]}
    table = doors["best_static_selection"]["table"]
    open_row = next(r for r in table if r["openings"] == [1.0, 1.0, 1.0])
    nxt = max((r for r in table if r["openings"] != [1.0, 1.0, 1.0] and r["J"] is not None), key=lambda r: r["J"])
    assert f"all doors open give J = {open_row['J']:.2f} p/s" in sec
    assert f"gives {nxt['J']:.2f} p/s (openings {', '.join(f'{v:g}' for v in nxt['openings'])})" in sec
    assert f"costs {100 * (1 - nxt['J'] / open_row['J']):.0f} % of J" in sec
    assert f"(mean opening {by['ppo-seed0']['opening']:.2f} and {by['ppo-seed2']['opening']:.2f})" in sec
    assert f"ΔJ are {_ci(by['ppo-seed0'])} and {_ci(by['ppo-seed2'])} p/s" in sec
    upper = max(by[c]["dJ_vs_best_static"]["mean"] + by[c]["dJ_vs_best_static"]["ci"] for c in ("ppo-seed0", "ppo-seed2"))
    assert f"at {upper:+.2f} p/s, {100 * upper / by['best-static']['J']:.1f} % of J" in sec
    assert f"(censored ΔJ {_ci(by['ppo-seed1'], 'dJ_censored_vs_best_static')} p/s)" in sec
    assert f"its ΔJ is {_ci(by['schedule'])} p/s" in sec and f"(ΔJ {_ci(by['density-threshold'])} p/s)" in sec
    delays = doors["schedule_selection"]["delays"]
    assert f"(delays {', '.join(f'{v:g}' for v in delays)} s)" in sec
    assert max(delays) <= 0.5 and "releases every door at the first decision after the start, 0.5 s" in sec
    settled = []
    for seed in (0, 2):
        c = doors["training_curves"][f"ppo-seed{seed}"]
        off = [abs(r - c["always_open_return"]) > 0.05 for r in c["mean_return"]]
        reach = c["timesteps"][off.index(False)]
        assert f"{reach:,}".replace(",", " ") + f" (seed {seed})" in sec
        last_off = max(i for i, o in enumerate(off) if o)
        settled.append(c["timesteps"][last_off + 1])
    assert f"stayed within 0.05 at every evaluation from {max(settled):,} on".replace(",", " ") in sec
    assert max(settled) <= 20480 / 2  # "converged within half the budget"
    thr = doors["episodes"]["density-threshold"]
    narrowed = sum(1 for e in thr if e["mean_opening"] < 1 - 1e-9)
    assert f"narrowed a door on {narrowed} of the 20 fresh crowds" in sec and 0 < narrowed <= 2  # "briefly"
    assert f"lowest mean opening over an episode: {min(e['mean_opening'] for e in thr):.3f}" in sec
    # the verdict: no controller's interval lies above 0
    assert "Goal 3 (door control beats the best static opening with an interval that excludes 0): missed" in sec
    for r in doors["table"]:
        d = r.get("dJ_vs_best_static")
        if d and d.get("ci") is not None:
            assert d["mean"] - d["ci"] <= 0
