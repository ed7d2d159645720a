"""docs/benchmark.md cannot drift from the outputs of the commands it names: its tables are the
markdown that `evacgym compare` writes for the JSON results kept in docs/benchmark/."""

import json
from pathlib import Path

import pytest

from evacgym.studies.compare import study as compare

DOCS = Path(__file__).resolve().parents[2] / "docs"
PAGE = DOCS / "benchmark.md"


def _table_lines(md: str) -> list[str]:
    return [ln for ln in md.splitlines() if ln.startswith("| ") and not ln.startswith("|---")]


def _assert_in_page(lines, text):
    missing = [ln for ln in lines if ln not in text]
    assert not missing, f"{len(missing)} table lines of the results are not in docs/benchmark.md, e.g. {missing[:2]}"


def test_design_tables_match_the_results():
    res = json.loads((DOCS / "benchmark" / "design.json").read_text())
    page = PAGE.read_text()
    assert set(res["design"]) == {"one-door", "two-door"}
    _assert_in_page(_table_lines(compare._summary_markdown(res["design_summary"])), page)
    full = (DOCS / "benchmark" / "design.md").read_text()
    for layout, r in res["design"].items():
        assert r["problem"]["n_agents"] == 200 and r["problem"]["v_d"] == 6.0
        assert len(r["reference"]["seeds"]) >= 10
        _assert_in_page(_table_lines(compare._design_markdown(r)), full)


@pytest.mark.parametrize("layout", ["one-door", "two-door"])
def test_door_tables_match_the_results(layout):
    res = json.loads((DOCS / "benchmark" / f"doors-{layout}.json").read_text())
    r = res["doors"][layout]
    assert r["env"]["n_agents"] == 200
    # 3 PPO training seeds; two-door seed 1 crashed (a zero-length door line, fixed since) and was not rerun
    assert sum(1 for row in r["table"] if row["controller"].startswith("ppo-")) >= (3 if layout == "one-door" else 2)
    _assert_in_page(_table_lines(compare._doors_markdown(r)), PAGE.read_text())
