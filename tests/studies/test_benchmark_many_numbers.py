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
