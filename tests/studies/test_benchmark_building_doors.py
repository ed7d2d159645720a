"""docs/benchmark.md's "Door control on building (issue 25)" subsection cannot drift from the run it
reports: its table and ΔJ lines are what `evacgym compare` writes for the JSON kept in
docs/benchmark/building-doors/ (a smoke-size run, labelled so on the page)."""

import json
from pathlib import Path

from evacgym.studies.compare import report

DOCS = Path(__file__).resolve().parents[2] / "docs"
DATA = DOCS / "benchmark" / "building-doors"
PAGE = DOCS / "benchmark.md"


def _section() -> str:
    text = PAGE.read_text()
    start = text.index("### Door control on building (issue 25)")
    nxt = text.find("\n## ", start + 5)
    return text[start:] if nxt < 0 else text[start:nxt]


def test_the_smoke_tables_are_generated_from_the_json():
    res = json.loads((DATA / "compare.json").read_text())
    sec = _section()
    assert "smoke" in sec.lower()
    doors = res["doors"]["building"]
    md = report._doors_markdown(doors)
    lines = [ln for ln in md.splitlines() if ln.startswith("| ") or ln.startswith("- ")]
    assert lines and not [ln for ln in lines if ln not in sec]
    assert md in (DATA / "compare.md").read_text()


def test_the_smoke_run_is_what_the_page_says():
    res = json.loads((DATA / "compare.json").read_text())
    doors = res["doors"]["building"]
    args = res["config"]["args"]
    sec = _section()
    assert args["door_layout"] == "building" and args["door_ppo"]
    assert f"{len(doors['seeds'])} fresh" in sec and f"{doors['env']['n_agents']}" in sec
    sel = doors["best_static_selection"]
    assert not set(sel["seeds"]) & set(doors["seeds"])
    assert f"{sel['designs']} designs" in sec
    # the smoke PPO (its config.json and result.json kept next to the comparison) fits that env
    cfg = json.loads((DATA / "train_config.json").read_text())
    trained = {k: v for k, v in cfg["env"].items() if k != "id"}
    assert {k: trained.get(k) for k in doors["env"]} == doors["env"]
    steps = json.loads((DATA / "train_result.json").read_text())["timesteps"]
    assert f"{steps:,}".replace(",", " ") in sec
