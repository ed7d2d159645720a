"""One table of several readings' target reports: statement → met / not met / undecided, per reading.

``evacgym calibrate --table DIR,DIR,... --out OUT`` reads each folder's ``targets_report.json``
(written by ``--score-only``; a path to the JSON file itself works too) and writes
``OUT/readings_table.md`` and ``.json``: a row per target (in the first report's order), a column per
report, the counts per reading, the seeds each was scored on and the options in which each reading
differs from the engine's default ``spec``. No run is made. Reports must score the same targets
(the same ids); a report missing a target is an error naming both.

The ranking rule of issue 22: the reading that meets the most statements wins; ties go to the one
with the fewest options away from ``spec`` (the engine's reading of the text). The table states the
rank; it does not change any default.
"""

from __future__ import annotations

import json
import pathlib
from typing import Sequence

from ..._fileio import atomic_write_json, atomic_write_text
from ...sfm.readings import READING_OPTIONS, READINGS
from .targets import STATUSES

__all__ = ["load_report", "readings_table", "table_markdown", "write_table"]

_MARK = {"met": "met", "not met": "**not met**", "undecided": "undecided", "no data": "no data"}


def load_report(path: str | pathlib.Path) -> dict:
    """The ``targets_report.json`` in folder ``path`` (or the file ``path``), with ``source`` added."""
    p = pathlib.Path(path)
    f = p / "targets_report.json" if p.is_dir() else p
    if not f.is_file():
        raise ValueError(f"--table: no targets_report.json at {str(p)!r} (run --score-only there first)")
    try:
        rep = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"--table: cannot read {str(f)!r}: {exc}") from None
    if not isinstance(rep, dict) or "targets" not in rep or "reading" not in rep:
        raise ValueError(f"--table: {str(f)!r} is not a targets report (no 'targets' or 'reading')")
    rep["source"] = str(p)
    return rep


def _departures(reading: dict) -> list[str]:
    spec = READINGS["spec"].options()
    return [f"{k}={reading.get(k)!r}" for k in READING_OPTIONS if reading.get(k) != spec.get(k)]


def readings_table(reports: Sequence[dict]) -> dict:
    """The combined table (a JSON-able dict): ``readings`` (name, seeds, counts, departures, rank) and
    ``rows`` (id, kind, statement, status per reading)."""
    if not reports:
        raise ValueError("--table: give at least one report")
    ids = [t["id"] for t in reports[0]["targets"]]
    by = []
    for rep in reports:
        have = {t["id"]: t for t in rep["targets"]}
        missing = [i for i in ids if i not in have]
        extra = [i for i in have if i not in ids]
        if missing or extra:
            which = missing[0] if missing else extra[0]
            raise ValueError(f"--table: {rep['source']!r} and {reports[0]['source']!r} score different targets "
                             f"(first difference: {which!r})")
        by.append(have)
    readings = []
    for rep in reports:
        r = rep["reading"]
        base = int(rep.get("seed_base", 0))
        readings.append({"name": r["name"], "source": rep["source"], "seeds": [base, base + int(rep["n_seeds"]) - 1],
                         "counts": {s: sum(t["status"] == s for t in rep["targets"]) for s in STATUSES},
                         "departures": _departures(r), "objective": rep.get("objective")})
    order = sorted(range(len(readings)), key=lambda i: (-readings[i]["counts"]["met"], len(readings[i]["departures"])))
    for rank, i in enumerate(order, 1):
        readings[i]["rank"] = rank
    rows = [{"id": i, "kind": by[0][i]["kind"], "statement": by[0][i].get("statement", ""),
             "status": [h[i]["status"] for h in by]} for i in ids]
    return {"readings": readings, "rows": rows}


def table_markdown(table: dict) -> str:
    """The table as markdown: the readings' summary, then a row per statement."""
    rs = table["readings"]
    names = [r["name"] for r in rs]
    lines = ["# Readings on the targets", "", "| reading | seeds | met | not met | undecided | no data | options away "
             "from `spec` | rank |", "|---|---|---|---|---|---|---|---|"]
    for r in rs:
        c = r["counts"]
        lines.append(f"| `{r['name']}` | {r['seeds'][0]}–{r['seeds'][1]} | {c['met']} | {c['not met']} | "
                     f"{c['undecided']} | {c['no data']} | {', '.join(r['departures']) or '–'} | {r['rank']} |")
    lines += ["", "Rank: most statements met; ties: fewest options away from `spec`.", "",
              "| statement | kind | " + " | ".join(f"`{n}`" for n in names) + " |", "|---|---|" + "---|" * len(names)]
    for row in table["rows"]:
        lines.append(f"| {row['id']} | {row['kind']} | " + " | ".join(_MARK[s] for s in row["status"]) + " |")
    return "\n".join(lines) + "\n"


def write_table(sources: Sequence[str], out: str | pathlib.Path) -> tuple[pathlib.Path, pathlib.Path, str]:
    """Read the reports, write ``out/readings_table.{json,md}`` atomically; return the paths and the
    markdown."""
    table = readings_table([load_report(s) for s in sources])
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    md = table_markdown(table)
    pj = atomic_write_json(out / "readings_table.json", table)
    pm = atomic_write_text(out / "readings_table.md", md)
    return pj, pm, md
