"""The outputs of ``evacgym calibrate``, each written atomically (:mod:`evacgym._fileio`):
``calibration.json``, ``best_reading.json``, ``calibration.md``, ``calibration.png`` and
``sensitivity.png`` for a calibration; ``targets_report.json`` and ``.md`` for ``--score-only``.

:func:`write` takes the :class:`~evacgym.studies.calibrate.study.Result` of
:func:`~evacgym.studies.calibrate.study.run`; :func:`markdown` is the table the CLI prints.
"""

from __future__ import annotations

import json
import math
import pathlib
from typing import TYPE_CHECKING

from ..._fileio import atomic_savefig, atomic_write_text
from ...sfm.readings import READING_OPTIONS

if TYPE_CHECKING:
    from .study import Result

__all__ = ["markdown", "write"]


def _fmt(m, ci=None, f=".2f") -> str:
    if m is None:
        return "–"
    return f"{m:{f}}" + (f" ± {ci:{f}}" if ci is not None else "")


def _markdown(result: dict) -> str:
    tg = result["targets"]
    cols = [f"{t['scene']} {t['observable']}" for t in tg]
    lines = ["# Calibration", "", f"Targets: {result['targets_spec']}; base reading `{result['base']}`; "
             f"searched: {', '.join(result['space'])}; {result['simulated']} runs simulated in this call "
             f"({result['sim_wall_s']:.0f} s).", "", "## Readings (mean ± 95 % CI)", "",
             "| reading | seeds | " + " | ".join(cols) + " | χ² |", "|---" * (len(cols) + 3) + "|",
             "| paper | – | " + " | ".join(("≤ " if t["kind"] == "le" else "") + f"{t['value']:g}" for t in tg) + " | |"]
    for ev in result["final"]:
        cells = [_fmt(t["mean"], t["ci"]) for t in ev["targets"]]
        lines.append(f"| {ev['reading']['name']} | {ev['n_seeds']} | " + " | ".join(cells) + f" | {ev['chi2']:.2f} |")
    if result.get("shape_targets"):
        from .targets import numbers

        names = [ev["reading"]["name"] for ev in result["final"]]
        lines += ["", "## Shape targets (status, penalty; objective = value χ² + Σ penalties)", "",
                  "| target | kind | " + " | ".join(names) + " | numbers (first reading) |",
                  "|---" * (len(names) + 3) + "|"]
        for i, st in enumerate(result["shape_targets"]):
            cells = [f"{ev['shape'][i]['status']} ({ev['shape'][i]['penalty']:.2f})" for ev in result["final"]]
            lines.append(f"| {st['id']} | {st['kind']} | " + " | ".join(cells) + " | "
                         + numbers(result["final"][0]["shape"][i]).replace("|", "/") + " |")
    best = result["final"][0]["reading"]
    lines += ["", "Best reading: `" + json.dumps({k: best[k] for k in READING_OPTIONS}) + "`", ""]
    if result.get("sensitivity"):
        lines += ["## One factor at a time (from the best reading)", "",
                  "| option | value | seeds | " + " | ".join(cols) + " | χ² |", "|---" * (len(cols) + 4) + "|"]
        for r in result["sensitivity"]:
            cells = [_fmt(r[f"{t['scene']}|{t['observable']}"]["mean"], r[f"{t['scene']}|{t['observable']}"]["ci"])
                     for t in tg]
            lines.append(f"| {r['option']} | {r['value']} | {r['n_seeds']} | " + " | ".join(cells)
                         + f" | {r['chi2']:.2f} |")
    return "\n".join(lines) + "\n"


def _plots(result: dict, out: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = result["search"]["trials"]
    if tr:
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot([t["trial"] for t in tr], [t["chi2"] for t in tr], "o", label="trial")
        best = [min(t["chi2"] for t in tr[: i + 1]) for i in range(len(tr))]
        ax.step(range(len(tr)), best, where="post", label="best so far")
        ax.set_yscale("log")
        ax.set_xlabel("trial")
        ax.set_ylabel("χ²")
        ax.legend()
        fig.tight_layout()
        atomic_savefig(fig, out / "calibration.png")
        plt.close(fig)
    sens = result.get("sensitivity") or []
    if sens and result["targets"]:
        tg = result["targets"]
        fig, axes = plt.subplots(1, len(tg), figsize=(3 * len(tg), 3.5), squeeze=False)
        labels = [f"{r['option']}={r['value']}" if r["value"] is not None else r["option"] for r in sens]
        for ax, t in zip(axes[0], tg):
            k = f"{t['scene']}|{t['observable']}"
            m = [r[k]["mean"] if r[k]["mean"] is not None else math.nan for r in sens]
            e = [r[k]["ci"] or 0.0 for r in sens]
            ax.barh(range(len(sens)), m, xerr=e)
            ax.axvline(t["value"], color="k", ls="--")
            ax.set_title(f"{t['scene']}\n{t['observable']}", fontsize=8)
            ax.set_yticks(range(len(sens)))
            ax.set_yticklabels(labels if ax is axes[0][0] else [], fontsize=7)
        fig.tight_layout()
        atomic_savefig(fig, out / "sensitivity.png")
        plt.close(fig)


def _score_markdown(result: dict) -> str:
    """The ``--score-only`` report (``targets_report.md``)."""
    from .targets import format_report

    return (f"# Targets report\n\nTargets {result['targets_spec']}; reading `{result['reading']['name']}`; "
            f"{result['n_seeds']} seeds; {result['scenes']} scenes; {result['simulated']} runs simulated in this "
            f"call. Objective {result['objective']:.3g} (value χ² {result['chi2_value']:.3g} + shape "
            f"{result['shape_penalty']:.3g}).\n\n" + format_report(result["targets"]))


def markdown(result: "Result") -> str:
    """The Markdown report of ``result`` (``targets_report.md`` or ``calibration.md``)."""
    return _score_markdown(result.data) if result.score_only else _markdown(result.data)


def write(result: "Result", out: str | pathlib.Path) -> list[pathlib.Path]:
    """Write ``result``'s outputs into the folder ``out``; returns the paths of the JSON and
    Markdown files written (the figures of a calibration are written too, when there is data)."""
    out = pathlib.Path(out)
    data = result.data
    md = markdown(result)
    if result.score_only:
        atomic_write_text(out / "targets_report.json", json.dumps(data, indent=1, default=str))
        atomic_write_text(out / "targets_report.md", md)
        return [out / "targets_report.json", out / "targets_report.md"]
    atomic_write_text(out / "calibration.json", json.dumps(data, indent=1, default=str))
    atomic_write_text(out / "best_reading.json", json.dumps({"reading": data["best"],
                                                             "targets": data["final"][0]["targets"]}, indent=1))
    atomic_write_text(out / "calibration.md", md)
    _plots(data, out)
    return [out / "calibration.json", out / "best_reading.json", out / "calibration.md"]
