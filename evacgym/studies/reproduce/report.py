"""The outputs of ``evacgym reproduce``: the figures (PNG), ``REPORT.md`` and, for ``--estimate``,
``estimate.json``; every file is written atomically (:mod:`evacgym._fileio`).

:func:`write` takes the :class:`~evacgym.studies.reproduce.study.Result` of
:func:`~evacgym.studies.reproduce.study.run` and writes what the CLI writes.
"""

from __future__ import annotations

import datetime as _dt
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

from ..._fileio import atomic_write_json, atomic_write_text
from .analysis import NOT_MEASURED, SPEC_IDS, TOL, _fmt, layouts, paper_optimum, paper_peaks
from .config import Plan

if TYPE_CHECKING:
    from .study import Result

__all__ = ["figure_files", "make_figures", "write_report", "write_estimate", "write"]


def _reading_lines(plan: Plan) -> list[str]:
    """The report's opening lines: the reading the runs used (name and justification)."""
    from ...sfm.readings import get_reading

    from ...sfm.readings import PAPER_READING

    r = get_reading(plan.reading or "spec")
    how = (" (the engine's options: `--reading none`)" if plan.reading is None else
           " (the paper's reading, `PAPER_READING`: the default)" if plan.reading == PAPER_READING else
           f" (`--reading {plan.reading}`)")
    return [f"**Reading `{r.name}`**{how}: {r.justification}", ""]


#: The statement-by-statement scoring of the readings, relative to the repository root.
LANDSCAPE = Path("docs") / "fidelity" / "landscape"


def _stored_span(rows: Sequence[Mapping[str, Any]]) -> str:
    """When the rows were stored (first and last ``created_at``): the wall time of the sweeps that
    ran them, resumed pieces and pauses included, whatever this invocation ran."""
    stamps = sorted(str(r["created_at"]) for r in rows if r.get("created_at"))
    if len(stamps) < 2:
        return ""
    try:
        a, b = (_dt.datetime.fromisoformat(t) for t in (stamps[0], stamps[-1]))
    except ValueError:
        return ""
    hours = (b - a).total_seconds() / 3600
    return f"; the runs were stored from {stamps[0][:16]} to {stamps[-1][:16]} ({hours:.1f} h)"


def _landscape_line(out: Path) -> str:
    """A link from ``out/REPORT.md`` to the scoring of readings (:data:`LANDSCAPE`): relative when
    ``out`` is inside the repository that holds it, else its path in the repository."""
    import os

    root = Path(__file__).resolve().parents[3]
    target = root / LANDSCAPE
    text = "the statement-by-statement scoring of the paper's readings"
    try:
        Path(out).resolve().relative_to(root)
        inside = target.is_dir()
    except ValueError:
        inside = False
    if inside:
        rel = Path(os.path.relpath(target / "README.md", Path(out).resolve())).as_posix()
        return f"- Which reading: [{text}]({rel}) (`{LANDSCAPE.as_posix()}/`)"
    return f"- Which reading: {text} is in `{LANDSCAPE.as_posix()}/` of the evacgym repository"


def _validation_line(rows: Sequence[Mapping[str, Any]]) -> str:
    """The report's accuracy-guard line: how many runs are validated (setting, step check and domain),
    extrapolated (a validated setting outside the reading, family, N or v_d it was validated in) or
    not validated. Rows stored before the domain check (``validation_scheme`` NULL, see
    :mod:`evacgym.runs.store`) keep their ``"ok"``; the line counts them apart."""
    bad = [r for r in rows if r.get("validated") is False and r.get("validation") != "extrapolated"]
    extra = sum(1 for r in rows if r.get("validation") == "extrapolated")
    unknown = sum(1 for r in rows if r.get("validated") is None)
    old_ok = sum(1 for r in rows if r.get("validated") is True and r.get("validation_scheme") is None)
    ok = sum(1 for r in rows if r.get("validated") is True)
    parts = []
    if bad:
        reasons = sorted({str(r.get("validation")) for r in bad})
        parts.append(f"**{len(bad)} of {len(rows)} runs NOT validated** ({'; '.join(reasons)[:300]})")
    if extra:
        parts.append(f"**{extra} of {len(rows)} runs extrapolated** (a validated setting outside the reading, "
                     "family, N or v_d it was validated in: evacgym.sfm.validation.VALIDATED)")
    if not parts:
        parts.append(f"all {ok} runs validated")
    elif ok:
        parts.append(f"{ok} validated")
    notes = []
    if old_ok:
        notes.append(f"{old_ok} validated rows stored before the domain check: their ok covers the setting and "
                     "the step only")
    if unknown:
        notes.append(f"{unknown} rows from an engine without the guard")
    return "- Accuracy guard: " + "; ".join(parts) + (f" ({'; '.join(notes)})" if notes else "")


def figure_files(plan: Plan) -> list[str]:
    """The names of the figures :func:`make_figures` writes for ``plan``."""
    none, one, two = layouts()
    names = [f"flow_vs_w_{lay}_vd{v:g}.png" for lay in (one, two) for v in plan.v_d]
    names += [f"fundamental_{one}.png", f"fundamental_{two}.png", f"blocking_{one}.png",
              f"blocking_{two}.png", "overlap_vs_w.png", f"flow_vs_door_width_{none}.png"]
    if plan.seeds_large and plan.n_large:
        names.append(f"flow_vs_w_N{plan.n_large}.png")
    return names


def make_figures(plan: Plan, points: list[dict], rows: list[dict], out: Path) -> list[Path]:
    """Write the figures into ``out``; returns their paths (in :func:`figure_files` order)."""
    from . import figures as F

    none, one, two = layouts()
    out = Path(out)
    vd, n = plan.main_vd, plan.n
    paths = []
    for lay in (one, two):
        for v in plan.v_d:
            paths.append(F.flow_vs_w(points, lay, v, n, out / f"flow_vs_w_{lay}_vd{v:g}.png",
                                     paper_peaks=paper_peaks(lay, v)))
    d1 = [4.0] if 4.0 in plan.d else plan.d[:1]
    paths.append(F.fundamental_diagram(points, rows, one, d1, vd, n, out / f"fundamental_{one}.png"))
    paths.append(F.fundamental_diagram(points, rows, two, plan.d, vd, n, out / f"fundamental_{two}.png"))
    paths.append(F.blocking_vs_w(points, one, d1, vd, n, out / f"blocking_{one}.png"))
    d2 = [d for d in (3.0, 5.0) if d in plan.d] or plan.d[:2]
    paths.append(F.blocking_vs_w(points, two, d2, vd, n, out / f"blocking_{two}.png"))
    paths.append(F.overlap_vs_w(points, vd, n, out / "overlap_vs_w.png"))
    fit_vd = vd if vd in plan.none_vd else plan.none_vd[-1]
    paths.append(F.flow_vs_door_width(points, n, fit_vd, 7.0, out / f"flow_vs_door_width_{none}.png")[0])
    if plan.seeds_large and plan.n_large:
        paths.append(F.flow_vs_w_large(points, plan.n_large, vd, out / f"flow_vs_w_N{plan.n_large}.png"))
    return paths


def _header(plan: Plan, rows: list[dict], *, command: str, wall_time_s: float, sweep_line: str,
            out: Path = Path(".")) -> list[str]:
    from ...runs.sweep import engine_source_hash, engine_version

    dts = sorted({r["dt"] for r in rows})
    ok = [r for r in rows if r["status"] == "ok"]
    unfinished = sum(1 for r in ok if not r["finished"])
    errors = len(rows) - len(ok)
    compute = sum(r["wall_time_s"] or 0.0 for r in rows)
    return [
        f"# Reproduction report: closed vestibules ({plan.name})",
        "",
        *_reading_lines(plan),
        f"- Generated {_dt.datetime.now().isoformat(timespec='seconds')} by `{command}`",
        _landscape_line(out),
        f"- Engine {engine_version()} (source {engine_source_hash()}), dt = {', '.join(f'{x:g}' for x in dts)} s, "
        f"time limit {plan.time_limit:g} s (N = {plan.n_large}: {plan.time_limit_large:g} s)",
        _validation_line(rows),
        f"- N = {plan.n}: {plan.seeds} seeds per point (seeds {plan.seed_base}–{plan.seed_base + plan.seeds - 1}); "
        f"d ∈ {{{', '.join(f'{x:g}' for x in plan.d)}}}, 1-door w ∈ {{{', '.join(f'{x:g}' for x in plan.w_one)}}}, "
        f"2-doors w ∈ {{{', '.join(f'{x:g}' for x in plan.w_two)}}}, v_d ∈ {{{', '.join(f'{x:g}' for x in plan.v_d)}}}; "
        f"no vestibule exit widths {{{', '.join(f'{x:g}' for x in plan.none_w)}}} at v_d "
        f"{{{', '.join(f'{x:g}' for x in plan.none_vd)}}}",
        f"- N = {plan.n_large}: {plan.seeds_large} seeds per point; d ∈ {{{', '.join(f'{x:g}' for x in plan.d_large)}}}, "
        f"w ∈ {{{', '.join(f'{x:g}' for x in plan.w_large)}}}, v_d = {plan.main_vd:g}"
        if plan.seeds_large else "- N = 600 part skipped",
        f"- {len(rows)} runs ({unfinished} hit the time limit, {errors} simulation errors); compute "
        f"{compute / 60:.1f} min summed over runs; this invocation took {wall_time_s / 60:.1f} min wall time"
        f"{_stored_span(rows)}",
        f"- Sweep: {sweep_line}",
        f"- Engine source revisions in these rows: {', '.join(sorted({str(r.get('engine_source')) for r in rows}))} "
        "(one expected; several mean the engine changed between resumed runs without a version bump)",
        "",
        "Uncertainties are 95 % t confidence intervals of the mean over seeds. A number *agrees* when the paper's "
        f"value lies within our interval widened by {100 * TOL:.0f} % of the paper's value (the paper's numbers are "
        "read off its plots); an optimum agrees when that holds for J and the paper's (d, w) is among the points "
        "whose interval overlaps our optimum's. Thresholds for the qualitative rows: \"high\" blocking ≥ 0.5, a "
        "\"jump\" ≥ 0.2, \"flat\" overlap changes < 25 % over the w range, ρ at the optimum within 20 % of 2.5. "
        "On the J-vs-w curves a *peak at w* means that w is among the widths whose interval overlaps the curve's "
        "best point's (\"around w\": within 1 of w); *above/below* the bare room compares means, *clearly* or "
        "*substantially above* means the two intervals do not overlap; a *plateau* is two last widths within "
        "their intervals plus 10 %; *converges to* the bare room means the last width is within both intervals "
        "plus 10 % of it, and closer to it than the peak is; *w rather than d* means the mean range of J over d "
        "(at fixed w) is below the mean range over w (at fixed d).",
        "",
        f"*agrees*: yes / no; n/a when the plan has the statement's points but the store does not (yet), or the "
        f"check cannot be decided; *{NOT_MEASURED}* when the plan's grid lacks the points the statement is about "
        f"(the row names them; the `--full` plan has all). Rows with source SPEC §6 are the lines of its table "
        f"({len(SPEC_IDS)}); the others are statements of the paper's Results on the same figures.",
        "",
    ]


def _optima_lines(optima: Sequence[Mapping[str, Any]]) -> list[str]:
    lines = ["## Grid-search optimum per layout", "",
             "| layout | v_d [m/s] | N | seeds/point | best (d, w) | J [p/s] | no vestibule J | points within CI | paper |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for o in optima:
        b, bb = o["best"], o["base"]
        paper = "n/a"
        if o["v_d"] == 6.0 and o["n"] == 200:
            pd_, pw, pj = paper_optimum(o["layout"])
            paper = f"d = {pd_:g}, w = {pw:g}, J ≈ {pj:g}"
        best = "none eligible" if b is None else f"({b['d']:g}, {b['w']:g})"
        j = "n/a" if b is None else _fmt(b["J"], b["J_ci"])
        cont = ", ".join(f"({d:g}, {w:g})" for d, w in o["contenders"][:6]) + (" …" if len(o["contenders"]) > 6 else "")
        seeds = "–".join(str(s) for s in sorted({o["seeds"][0], o["seeds"][-1]})) if o["seeds"] else "-"
        lines.append(f"| {o['layout']} | {o['v_d']:g} | {o['n']} | {seeds} | {best} | {j} | "
                     f"{_fmt(bb['J'], bb['J_ci']) if bb else 'n/a'} | {cont or '-'} | {paper} |")
    return lines


def write_report(plan: Plan, result: dict, points: list[dict], rows: list[dict], figures: Sequence[Path],
                 out: Path, *, command: str, wall_time_s: float, sweep_line: str) -> Path:
    """Write ``out/REPORT.md`` atomically from :func:`~evacgym.studies.reproduce.analysis.analyse`'s
    ``result``; returns its path."""
    from ...runs.stats import format_table

    lines = _header(plan, rows, command=command, wall_time_s=wall_time_s, sweep_line=sweep_line, out=Path(out))
    lines += ["## SPEC §6 targets and the paper's statements", "",
              "| id | source | quantity | paper | ours (95 % CI) | agrees |", "| --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {r['id']} | {r['source']} | {r['quantity']} | {r['paper']} | {r['ours']} | {r['agrees']} |"
              for r in result["rows"]]
    counts = {k: sum(r["agrees"] == k for r in result["rows"]) for k in ("yes", "no", "n/a", NOT_MEASURED)}
    lines += ["", "Totals: " + ", ".join(f"{k} {v}" for k, v in counts.items()) + "."]
    lines += ["", *_optima_lines(result["optima"]), "", "## Figures", "",
              "J-vs-w figures (`flow_vs_w_*`): one curve per d with 95 % intervals; dashed line and grey band: "
              "the bare room's J (exit w = 4) and its interval; dotted red line: the paper's peak w (an x at the "
              "paper's J where it states one: J ≈ 11 p/s at v_d = 6, d = 4); star: our peak (the plotted point of "
              "highest mean J) with its interval.", ""]
    lines += [f"![{p.stem}]({p.name})" for p in figures]
    lines += ["", "## All points (v_d, N, layout, d, w: mean J ± 95 % CI, ρ, overlap, blocking)", "", "```"]
    lines.append(format_table(points, limit=10_000))
    lines += ["```", ""]
    path = Path(out) / "REPORT.md"
    atomic_write_text(path, "\n".join(lines))
    return path


def write_estimate(estimate: Mapping[str, Any], out: Path) -> Path:
    """Write ``out/estimate.json`` atomically; returns its path."""
    return atomic_write_json(Path(out) / "estimate.json", dict(estimate))


def write(result: "Result", out: str | Path | None = None) -> list[Path]:
    """Write what ``evacgym reproduce`` writes for ``result`` into ``out`` (default: the run's
    folder): ``estimate.json`` for an estimate, else the figures then ``REPORT.md``. Returns the
    paths written (the report last)."""
    out = Path(result.out if out is None else out)
    if result.estimate is not None:
        return [write_estimate(result.estimate, out)]
    t0 = time.perf_counter()
    figs = make_figures(result.plan, result.points, result.rows, out)
    report = write_report(result.plan, result.analysis, result.points, result.rows, figs, out,
                          command=result.command, wall_time_s=result.wall_time_s + time.perf_counter() - t0,
                          sweep_line=result.sweep_line)
    return [*figs, report]
