"""docs/benchmark.md's "Many-number designs" section cannot drift from the study it reports: its
tables are what `evacgym compare` and `evacgym frontier` write for the JSON kept in
docs/benchmark/many-numbers/ (a smoke-size run, labelled so on the page)."""

import json
from pathlib import Path

from evacgym.studies.compare import report as compare_report
from evacgym.studies.frontier import report as frontier_report

DOCS = Path(__file__).resolve().parents[2] / "docs"
DATA = DOCS / "benchmark" / "many-numbers"
PAGE = DOCS / "benchmark.md"


def _section() -> str:
    text = PAGE.read_text()
    start = text.index("## 6. Many-number designs (issue 25)")
    nxt = text.find("\n## ", start + 5)
    return text[start:] if nxt < 0 else text[start:nxt]


def _table_lines(md: str) -> list[str]:
    return [ln for ln in md.splitlines() if ln.startswith("| ") and not ln.startswith("|---")]


def _missing(md: str, text: str) -> list[str]:
    return [ln for ln in _table_lines(md) if ln not in text]


def test_compare_tables_are_generated_from_the_json():
    res = json.loads((DATA / "compare.json").read_text())
    sec = _section()
    assert "smoke" in sec.lower()
    for fam, r in res["design"].items():
        assert r["budget_unit"] == "designs" and r["problem"]["family"] == fam
        lines = compare_report._best_found_markdown(r) + compare_report._vs_grid_markdown(r)
        assert not _missing("\n".join(lines), sec), _missing("\n".join(lines), sec)[:2]
        full = compare_report._design_markdown(r)
        assert not _missing(full, (DATA / "compare.md").read_text())
    assert not _missing(compare_report._summary_markdown(res["design_summary"]), sec)


def test_frontier_tables_are_generated_from_the_json():
    res = json.loads((DATA / "frontier.json").read_text())
    sec = _section()
    for r in res["families"].values():
        missing = _missing(frontier_report.family_markdown(r), sec)
        assert not missing, missing[:2]


BUILDING = DOCS / "benchmark" / "building-compare"


def _subsection(heading: str) -> str:
    """The part of section 6 from ``heading`` to the next ``###`` heading."""
    sec = _section()
    start = sec.index(heading)
    nxt = sec.find("\n### ", start + 5)
    return sec[start:] if nxt < 0 else sec[start:nxt]


def test_the_building_study_is_the_one_the_page_says_and_its_tables_come_from_its_json():
    res = json.loads((BUILDING / "compare.json").read_text())
    r = res["design"]["building"]
    args, sec = res["config"]["args"], _subsection("### The building study (goal 1)")
    p = r["problem"]
    assert p["family"] == "building" and p["n_agents"] == 300 and p["k"] == 2 and r["budget_unit"] == "designs"
    assert set(r["searchers"]) == {"grid", "random", "cma", "tpe", "gp", "ppo", "sac"}
    assert r["searcher_seeds"] >= 3 and len(r["reeval"]["seeds"]) == 10  # the issue: >= 3 searcher seeds
    designs = [int(b) for b in args["budgets"].split(",")]  # in designs; r["budgets"] are simulations
    assert r["budgets"] == [p["k"] * b for b in designs] and min(designs) >= 100
    assert f"--budgets {args['budgets']}" in sec
    assert f"--searcher-seeds {args['searcher_seeds']}" in sec and f"--reeval-seeds {args['reeval_seeds']}" in sec
    searched = {s for run in r["runs"] for s in run.get("seeds_seen", [])}
    assert not searched & set(r["reeval"]["seeds"])
    lines = compare_report._best_found_markdown(r) + compare_report._vs_grid_markdown(r)
    assert not _missing("\n".join(lines), sec), _missing("\n".join(lines), sec)[:2]
    assert not _missing(compare_report._summary_markdown(res["design_summary"]), sec)
    assert not _missing(compare_report._design_markdown(r), (BUILDING / "compare.md").read_text())
    assert (BUILDING / "compare.png").stat().st_size > 0 and (BUILDING / "summary.png").stat().st_size > 0
    # the verdict the page states is the one the JSON gives
    best = max(r["vs_grid"], key=lambda row: row["gain_ci"][0])
    met = any(row["goal_met"] for row in r["vs_grid"])
    assert ("**Goal 1 is met" if met else "**Goal 1 is missed") in sec
    assert f"{100 * best['gain_ci'][0]:+.1f} %" in sec and best["searcher"] in sec
    assert f"{r['simulations_executed']}" in sec.replace(" ", "") or f"{r['simulations_executed']:,}".replace(",", " ") in sec


BUILDING_FRONT = DOCS / "benchmark" / "building-frontier"


def test_the_building_front_is_the_one_the_page_says_and_its_tables_come_from_its_json():
    res = json.loads((BUILDING_FRONT / "frontier.json").read_text())
    r = res["families"]["building"]
    sec = _subsection("### The building front")
    assert r["problem"]["n_agents"] == 300 and r["problem"]["k"] == 2 and r["sampler_seeds"] >= 3
    assert len(r["reeval"]["seeds"]) == 10 and f"--budgets {res['config']['args']['budgets']}" in sec
    missing = _missing(frontier_report.family_markdown(r), sec)
    assert not missing, missing[:2]
    assert (BUILDING_FRONT / "frontier.png").stat().st_size > 0
    w = r["weighted"]["points"]
    dominated = sum(q["dominated_by_front"] for q in w)
    assert f"{dominated} of {len(w)}" in sec
