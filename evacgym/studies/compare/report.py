"""The writer of ``evacgym compare``: :func:`write` puts a :func:`~evacgym.studies.compare.study.run`
result in a folder, each file atomically (:mod:`evacgym._fileio`).

* ``compare.json``: the result itself (``config``, ``design`` and ``doors`` keyed by layout,
  ``design_summary``);
* ``compare.md``: the tables (:func:`markdown`);
* ``compare.png``: per layout, designs (best-found reward in the search, re-evaluated ``J`` and
  reward against simulations spent) and doors (``J``, time to 90 % and overlap per controller);
* ``summary.png`` (with a design summary): the IQM score and the share of runs within the optimum's
  interval against the budget.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

from .config import ALL_SEARCHERS, SEARCHER_NAMES

__all__ = ["write", "markdown", "output_names"]


def output_names(part: str) -> list[str]:
    """The files :func:`write` may write for ``--part part`` (checked before any simulation)."""
    return (["compare.json", "compare.md", "compare.png"] + (["summary.png"] if part != "doors" else [])
            + (["training.png"] if part != "design" else []))


def markdown(result: dict) -> str:
    """``compare.md``: the summary across layouts, then each layout's design and door tables."""
    md = ["# evacgym compare", ""]
    command = (result.get("config") or {}).get("command")
    if command:
        md += [f"`{command}`", ""]
    for res in result.get("design", {}).values():
        md.append(_design_markdown(res))
    if "design_summary" in result:
        md.insert(2, _summary_markdown(result["design_summary"]))
    for res in result.get("doors", {}).values():
        md.append(_doors_markdown(res))
    return "\n".join(md)


def write(result: dict, out_dir: str | Path) -> list[Path]:
    """Write ``result`` to ``out_dir`` (created if missing): the JSON, the figures, then the markdown.
    Returns the paths written (markdown, JSON, figures)."""
    from ..._fileio import atomic_write_text
    from ...training.train_design import write_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "compare.json", result)
    _plot(result, out / "compare.png")
    written = [out / "compare.md", out / "compare.json", out / "compare.png"]
    if "design_summary" in result:
        _plot_summary(result["design_summary"], out / "summary.png")
        written.append(out / "summary.png")
    if any("training_curves" in res for res in result.get("doors", {}).values()):
        _plot_training(result, out / "training.png")
        written.append(out / "training.png")
    elif (out / "training.png").is_file():  # an older run's figure would read as this one's
        (out / "training.png").unlink()
    atomic_write_text(out / "compare.md", markdown(result))
    return written


def _plot_training(result: dict, path: Path) -> None:
    """Write ``training.png``: each PPO policy's held-out return during training, with always-open's
    return on the same held-out crowds (dashed), one panel per door layout, atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..._fileio import atomic_savefig

    layouts = [(k, r) for k, r in result["doors"].items() if "training_curves" in r]
    fig, axes = plt.subplots(1, len(layouts), figsize=(6.5 * len(layouts), 4.2), squeeze=False)
    for ax, (layout, res) in zip(axes[0], layouts):
        ref = None
        for name, c in res["training_curves"].items():
            ax.plot(c["timesteps"], c["mean_return"], marker="o", ms=3, label=name)
            ref = c.get("always_open_return", ref)
        if ref is not None:
            ax.axhline(ref, color="k", ls="--", lw=1, label="always-open")
        ax.set_xlabel("decisions trained")
        ax.set_ylabel("mean held-out return")
        ax.set_title(f"PPO door control during training ({layout})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, path)


def _training_text(res: dict) -> list[str]:
    """One line per trained policy: its held-out return at its first and last evaluation."""
    curves = res.get("training_curves") or {}
    if not curves:
        return []
    lines = []
    for name, c in curves.items():
        if not c["timesteps"]:
            continue
        ref = c.get("always_open_return")
        lines.append(f"- {name} during training (held-out crowds): mean return {c['mean_return'][0]:.2f} at "
                     f"{c['timesteps'][0]} decisions, {c['mean_return'][-1]:.2f} at {c['timesteps'][-1]}, "
                     f"best {max(c['mean_return']):.2f}"
                     + (f" (always-open: {ref:.2f}); " if ref is not None else "; ")
                     + f"episodes {c['mean_length'][0]:.0f} → {c['mean_length'][-1]:.0f} decisions.")
    return lines + [""] if lines else []


def _fmt(m, ci=None, spec=".2f") -> str:
    if m is None:
        return "–"
    if ci is None or (isinstance(ci, float) and not math.isfinite(ci)):
        return format(m, spec)
    return f"{format(m, spec)} ± {format(ci, spec.replace('+', ''))}"


def _design_text(rec: dict, spec: str = "g") -> str:
    """``(d, w)`` of a record, or ``(name=value, …)`` for a family other than the paper's."""
    if "design" in rec:
        return "(" + ", ".join(f"{k}={format(v, spec)}" for k, v in rec["design"].items()) + ")"
    return f"({format(rec['d'], spec)}, {format(rec['w'], spec)})"


def _reading_text(p: dict) -> str:
    """``, reading NAME`` of a record that names one (records without one ran the engine's options)."""
    r = p.get("reading")
    if r is None:
        return ""
    return f", reading {r if isinstance(r, str) else r.get('name', 'from a file')}"


def _design_markdown(res: dict) -> str:
    p = res["problem"]
    paired = p.get("reference", "paired") is not None
    reward = (f"{p['flow_weight']:g}·(J/J₀ − 1) − {p['overlap_weight']:g}·(O/O₀ − 1)" if paired else
              f"{p['flow_weight']:g}·J − {p['overlap_weight']:g}·O/D")
    lines = [f"### Design searchers ({p['layout']}, N = {p['n_agents']}, v_d = {p['v_d']:g} m/s, dt = {p['dt']:g} s, "
             f"k = {p['k']} initial condition(s) per evaluation, reward = {reward}{_reading_text(p)})", ""]
    sizes = [len(p["d_grid"]), len(p["w_grid"])] if "lattice" not in p else [len(v) for v in p["lattice"].values()]
    dlabel = "(d, w)" if "params" not in p else "(" + ", ".join(p["params"]) + ")"
    ref = res["reference"]
    fresh = res["reeval"]["seeds"]
    nv = res["reeval"].get("no_vestibule")
    absolute = res.get("budget_unit") == "designs"
    lines.append((f"Budgets: {', '.join(str(b // p['k']) for b in res['budgets'])} designs × k = {p['k']} initial "
                  f"condition(s) each; the grid is a coarse grid of the same number of designs. " if absolute else
                  f"Full grid budget: {res['grid_budget']} simulations ({' × '.join(map(str, sizes))} designs × k). ")
                 + f"Re-evaluation on {len(fresh)} fresh initial conditions ({fresh[0]}…{fresh[-1]}), disjoint from "
                 f"every seed seen in the searches (asserted).")
    if nv:
        lines.append(f"No vestibule on the fresh seeds: J₀ = {nv['J']:.2f} p/s, overlap {nv['overlap']:.4f} m.")
    lines.append("")
    if "J_optimum" in ref:
        jo, ro = ref["J_optimum"], ref["reward_optimum"]
        lines += [
            "| reference (full grid, %d seeds) | design %s | in-sample | re-evaluated J [p/s] | overlap [m] | reward |"
            % (len(ref["seeds"]), dlabel),
            "|---|---|---|---|---|---|",
            f"| grid optimum by J{' (grid_search)' if 'params' not in p else ''} | {_design_text(jo)} | "
            f"J = {_fmt(jo['J'])}"
            + (f" [{jo['ci'][0]:.2f}, {jo['ci'][1]:.2f}]" if jo["ci"][0] is not None else "")
            + f" | {_fmt(jo['reeval']['J'], jo['reeval']['J_ci'])} | "
            f"{_fmt(jo['reeval']['overlap'], jo['reeval']['overlap_ci'], '.4f')} | "
            f"{_fmt(jo['reeval']['reward'], jo['reeval']['reward_ci'], '+.3f')} |",
            f"| grid optimum by reward | {_design_text(ro)} | reward = {ro['reward']:+.3f} | "
            f"{_fmt(ro['reeval']['J'], ro['reeval']['J_ci'])} | "
            f"{_fmt(ro['reeval']['overlap'], ro['reeval']['overlap_ci'], '.4f')} | "
            f"{_fmt(ro['reeval']['reward'], ro['reeval']['reward_ci'], '+.3f')} |", ""]
    n_seeds = res["searcher_seeds"]
    lines += [f"Searchers ({n_seeds} searcher seed(s) each; ± is the 95 % interval over searcher seeds and fresh "
              "seeds together" + ("; ΔJ is paired by fresh seed with the grid optimum by J):" if "J_optimum" in ref
                                  else "; no reference grid, so no ΔJ):"), "",
              f"| searcher | budget ({'designs, sims' if absolute else 'sims'}) | designs found {dlabel} per seed | re-evaluated J [p/s] | ΔJ vs grid optimum "
              "| overlap [m] | reward | best in-search reward |",
              "|---|---|---|---|---|---|---|---|"]
    for r in res["table"]:
        des = "; ".join(_design_text(x, ".2f") for x in r["runs"])
        best_in = [x["best_in_search_reward"] for x in r["runs"] if x["best_in_search_reward"] is not None]
        budget = (f"{r['designs']} designs, {r['simulations']}" if "designs" in r else
                  f"{r['simulations']} ({100 * r['fraction']:.0f} %)")
        lines.append(
            f"| {r['searcher']} | {budget} | {des} | {_fmt(r['J'], r['J_ci'])} | "
            f"{_fmt(r['dJ'], r['dJ_ci'], '+.2f')} | {_fmt(r['overlap'], r['overlap_ci'], '.4f')} | "
            f"{_fmt(r['reward'], r['reward_ci'], '+.3f')} | "
            f"{_fmt(sum(best_in) / len(best_in), None, '+.3f') if best_in else '–'} |")
    lines.append("")
    if res.get("budget_unit") == "designs":
        lines += _best_found_markdown(res) + _vs_grid_markdown(res)
    lines.append(f"Simulations run: {res['simulations_executed']} (cache misses; each searcher is charged for every "
                 f"simulation it asked for), plus {res['reference_runs']} no-vestibule reference runs; "
                 f"{res['wall_s']:.0f} s.")
    return "\n".join(lines) + "\n"


def _best_found_markdown(res: dict) -> list[str]:
    """The best re-evaluated recommendation over every searcher, seed and budget (absolute budgets)."""
    bf = res.get("best_found") or {}
    lines = ["Best design found by anyone (re-evaluated on the fresh seeds; ± 95 % t interval over them):", "",
             "| best by | searcher | seed | budget (designs) | design | J [p/s] | overlap [m] | reward |",
             "|---|---|---|---|---|---|---|---|"]
    for what, key in (("J", "by_J"), ("reward", "by_reward")):
        b = bf.get(key)
        if b is None:
            continue
        lines.append(f"| {what} | {b['searcher']} | {b['seed']} | {b.get('designs', b['budget'])} | "
                     f"{_design_text(b, '.2f')} | {_fmt(b['J'], b['J_ci'])} | "
                     f"{_fmt(b['overlap'], b.get('overlap_ci'), '.4f')} | {_fmt(b['reward'], b.get('reward_ci'), '+.3f')} |")
        c = b.get("confirmed")
        if c:
            lines.append(f"| {what}, confirmed on {len(c['seeds'])} other fresh seeds | | | | | {_fmt(c['J'], c['J_ci'])} | "
                         f"{_fmt(c['overlap'], c['overlap_ci'], '.4f')} | {_fmt(c['reward'], c['reward_ci'], '+.3f')} |")
    lines += ["", "The best of many noisy re-evaluations is biased upward; the summary scores every run against "
              "the confirmed value (seeds no selection used)."]
    return lines + [""]


def _vs_grid_markdown(res: dict) -> list[str]:
    """Each searcher against the coarse grid of the same budget (absolute budgets)."""
    rows = res.get("vs_grid") or []
    if not rows:
        return []
    lines = ["Against the grid of the same budget, paired by searcher seed and fresh seed (± and [ ]: 95 % "
             "intervals over both; gain = ΔJ / J_grid; goal: gain's lower end ≥ 10 % at no significantly higher "
             "overlap):", "",
             "| searcher | budget (designs) | J [p/s] | grid J [p/s] | ΔJ [p/s] | gain | Δoverlap [m] | goal |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        g = r["gain_ci"]
        gain = "–" if r["gain"] is None else (f"{100 * r['gain']:+.1f} % [{100 * g[0]:+.1f}, {100 * g[1]:+.1f}]")
        lines.append(f"| {r['searcher']} | {r.get('designs', r['budget'])} | {_fmt(r['J'])} | {_fmt(r['J_grid'])} | "
                     f"{_fmt(r['dJ'], r['dJ_ci'], '+.2f')} | {gain} | {_fmt(r['doverlap'], r['doverlap_ci'], '+.4f')} | "
                     f"{'met' if r['goal_met'] else 'not met'} |")
    return lines + [""]


def _plot(result: dict, path: Path) -> None:
    """Write ``compare.png``: a row of three panels for the designs and/or one for the door controllers
    (whichever parts ``result`` holds), atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parts = [(k, res) for k in ("design", "doors") if k in result for res in result[k].values()]
    if not parts:
        raise ValueError("nothing to plot: the result has neither a design nor a doors part")
    fig, grid = plt.subplots(len(parts), 3, figsize=(15, 4.4 * len(parts)), squeeze=False)
    for row, (part, res) in zip(grid, parts):
        (_plot_design if part == "design" else _plot_doors)(res, row)
    fig.tight_layout()
    from ..._fileio import atomic_savefig

    atomic_savefig(fig, path)


def _plot_doors(res: dict, axes: Sequence[Any]) -> None:
    """Door controllers on the fresh seeds: J [p/s], time to 90 % [s] and mean overlap [m], 95 % intervals."""
    import numpy as np

    rows = res["table"]
    names = [r["controller"] for r in rows]
    x = np.arange(len(rows))
    for ax, key, title in ((axes[0], "J", "flow J [p/s]"), (axes[1], "t_e", "time to 90 % [s]"),
                           (axes[2], "overlap", "mean overlap [m]")):
        y = [np.nan if r[key] is None else r[key] for r in rows]
        e = [r[f"{key}_ci"] or 0.0 for r in rows]
        ax.bar(x, y, yerr=e, capsize=4, color="tab:blue", alpha=0.75)
        ax.set_xticks(x, names, rotation=15)
        ax.set_title(title)
        ax.grid(alpha=0.3, axis="y")
    e = res["env"]
    if "best_static_openings" in res:  # per-door openings (a scene without a single door width)
        axes[1].set_xlabel(f"door control ({e['layout']}, {res['n_doors']} doors, N = {e['n_agents']}), "
                           f"{len(res['seeds'])} fresh seeds; best static openings {_openings_text(res)}")
        return
    axes[1].set_xlabel(f"door control ({e['layout']}, d = {e['d']:g}, w = {e['w']:g}, N = {e['n_agents']}), "
                       f"{len(res['seeds'])} fresh seeds; best static w* = {res['best_static_w']}")


def _plot_design(res: dict, axes: Sequence[Any]) -> None:
    """Searchers: best in-search reward, re-evaluated J and reward against simulations spent."""
    import matplotlib.pyplot as plt
    import numpy as np

    colors = dict(zip(ALL_SEARCHERS, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    budgets = res["budgets"]
    for name in res["searchers"]:
        c = colors.get(name)
        runs = [r for r in res["runs"] if r["searcher"] == name]
        if name == "grid":
            xs, ys = [], []
            for b in budgets:
                vals = [max(h["reward"] for h in r["history"]) for r in runs if r["budget"] == b and r["history"]]
                if vals:
                    xs.append(b)
                    ys.append(float(np.mean(vals)))
            axes[0].plot(xs, ys, "s--", color=c, label=name)
        else:
            grid = np.arange(1, max(budgets) + 1)
            curves = []
            for r in runs:
                sp = np.array([h["spent"] for h in r["history"]])
                best = np.maximum.accumulate(np.array([h["reward"] for h in r["history"]]))
                idx = np.searchsorted(sp, grid, side="right") - 1
                curves.append(np.where(idx >= 0, best[np.clip(idx, 0, None)], np.nan))
            if curves:
                axes[0].plot(grid, np.nanmean(np.array(curves), axis=0), color=c, label=name)
        rows = [r for r in res["table"] if r["searcher"] == name]
        jitter = 1.0 + 0.015 * (SEARCHER_NAMES.index(name) - 2.5) if name in SEARCHER_NAMES else 1.0
        for ax, key in ((axes[1], "J"), (axes[2], "reward")):
            x = [r["simulations"] * jitter for r in rows]
            y = [r[key] for r in rows]
            e = [r[f"{key}_ci"] or 0.0 for r in rows]
            ax.errorbar(x, y, yerr=e, marker="o", capsize=3, color=c, label=name)
    ref = res["reference"]
    if "J_optimum" in ref:
        for ax, key, what in ((axes[1], "J", ref["J_optimum"]), (axes[2], "reward", ref["reward_optimum"])):
            m, ci = what["reeval"][key], what["reeval"][f"{key}_ci"] or 0.0
            ax.axhline(m, color="k", lw=1, ls="--", label=f"grid optimum {_design_text(what)}")
            ax.axhspan(m - ci, m + ci, color="k", alpha=0.08)
        axes[0].axhline(ref["reward_optimum"]["reward"], color="k", lw=1, ls="--", label="full grid, in-sample")
    nv = res["reeval"].get("no_vestibule")
    if nv:
        axes[1].axhline(nv["J"], color="grey", lw=1, ls=":", label="no vestibule")
    axes[0].set_title("best reward found in the search (in-sample)")
    axes[1].set_title("re-evaluated J of the chosen design [p/s]")
    axes[2].set_title("re-evaluated reward of the chosen design")
    for ax in axes:
        ax.set_xlabel("simulations spent")
        ax.set_xscale("log")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("reward")
    axes[1].legend(fontsize=7, loc="lower right")
    p = res["problem"]
    axes[1].set_xlabel(f"simulations spent — {p['layout']}, N = {p['n_agents']}, v_d = {p['v_d']:g} m/s, "
                       f"k = {p['k']}, {res['searcher_seeds']} searcher seed(s), "
                       f"{len(res['reeval']['seeds'])} fresh seeds")


def _openings_text(res: dict) -> str:
    o = res.get("best_static_openings")
    return "–" if o is None else "(" + ", ".join(f"{v:g}" for v in o) + ")"


def _unfinished_text(row: dict) -> str:
    """What a controller's unfinished episodes do to its ΔJ (empty when it finished wherever the
    best static opening did): pairs without a J are not a neutral omission, they are losses."""
    lost = row.get("unfinished_where_best_static_finished")
    dc = row.get("dJ_censored_vs_best_static")
    if not lost:
        return ""
    text = (f" It left {lost} crowd(s) unfinished that the best static opening evacuated: there it is worse, "
            "so the ΔJ above, over the finished pairs only, flatters it")
    if dc and dc.get("mean") is not None:
        text += (f"; with an unfinished episode's J at its upper bound n_target / time limit, ΔJ = "
                 f"{_fmt(dc['mean'], dc['ci'], '+.3f')} p/s over {dc['n']} crowds, {_ci_verdict(dc)}")
    return text + "."


def _ci_verdict(d: dict | None) -> str:
    """Whether a paired difference's 95 % interval lies above 0, below it, or contains it."""
    if not d or d.get("mean") is None or d.get("ci") is None:
        return "there is no 95 % interval (fewer than 2 paired episodes finished)"
    lo, hi = d["mean"] - d["ci"], d["mean"] + d["ci"]
    where = "lies above 0" if lo > 0 else "lies below 0" if hi < 0 else "contains 0"
    return f"its 95 % interval [{lo:+.3f}, {hi:+.3f}] {where}"


def _schedule_text(res: dict) -> str:
    """The schedule controller's search, in one sentence ('' when it was not asked for)."""
    s = res.get("schedule_selection")
    if not s:
        return ""
    import math

    step = float(res["env"].get("control_interval", 0.5))
    doors = "; ".join(f"door {i}: {a:g} until {d:g} s (released at {math.ceil(d / step - 1e-9) * step:g} s)"
                      for i, (a, d) in enumerate(zip(s["initial"], s["delays"])))
    return (f" The schedule holds each door at an opening until a delay, then opens it (at the first decision, "
            f"every {step:g} s, at or after it); the best of {s['trials']} TPE trials (the first: always-open) on "
            f"the selection seeds {s['seeds'][0]}…{s['seeds'][-1]} ({s['episodes']} episodes, delays up to "
            f"{s['max_delay']:g} s) is {doors}.")


def _doors_per_door_head(res: dict) -> list[str]:
    e = res["env"]
    sel = res.get("best_static_selection")
    how = (f"chosen among {sel['designs']} designs ({len(sel['levels'])} openings per door: "
           f"{', '.join(f'{v:g}' for v in sel['levels'])}) on {len(sel['seeds'])} selection seeds "
           f"{sel['seeds'][0]}…{sel['seeds'][-1]}, {sel['episodes']} episodes" if sel
           else "given" if res.get("best_static_openings") is not None else "not asked for")
    return [f"### Door control ({e['layout']}, {res['n_doors']} doors, N = {e['n_agents']}, v_d = {e['v_d']:g} m/s, "
            f"dt = {e['dt']:g} s, time limit {e['time_limit']:g} s{_reading_text(e)})", "",
            f"{len(res['seeds'])} fresh seeds ({res['seeds'][0]}…{res['seeds'][-1]}); best static opening per door "
            f"{_openings_text(res)} ({how}). ± are 95 % t intervals (several PPO seeds: the two-level interval, "
            "training seeds and crowds); Δ are paired by crowd seed against the best static opening; the "
            "density threshold runs per door." + _schedule_text(res), "",
            "| controller | J [p/s] | time to 90 % [s] | mean overlap [m] | mean opening | ΔJ vs best static | "
            "Δt₉₀ vs best static | unfinished |",
            "|---|---|---|---|---|---|---|---|"]


def _doors_markdown(res: dict) -> str:
    e = res["env"]
    if "best_static_openings" in res:
        head = _doors_per_door_head(res)
    else:
        head = None
    lines = head or [f"### Door control ({e['layout']}, d = {e['d']:g}, doors up to w = {e['w']:g}, N = {e['n_agents']}, "
             f"v_d = {e['v_d']:g} m/s, dt = {e['dt']:g} s{_reading_text(e)})", "",
             f"{len(res['seeds'])} fresh seeds ({res['seeds'][0]}…{res['seeds'][-1]}); best static door width "
             f"w* = {res['best_static_w']:g}"
             + (f" (chosen on {len(res['best_static_selection']['seeds'])} selection seeds)"
                if "best_static_selection" in res else " (given)") + ". ± are 95 % t intervals; Δ are paired by seed "
             "against the best static design.", "",
             "| controller | J [p/s] | time to 90 % [s] | mean overlap [m] | mean opening | ΔJ vs best static | "
             "Δt₉₀ vs best static | unfinished |",
             "|---|---|---|---|---|---|---|---|"]
    for r in res["table"]:
        dj = r.get("dJ_vs_best_static")
        dt = r.get("dt_e_vs_best_static")
        lines.append(f"| {r['controller']} | {_fmt(r['J'], r['J_ci'])} | {_fmt(r['t_e'], r['t_e_ci'])} | "
                     f"{_fmt(r['overlap'], r['overlap_ci'], '.4f')} | {_fmt(r['opening'], None)} | "
                     f"{_fmt(dj['mean'], dj['ci'], '+.2f') if dj else '–'} | "
                     f"{_fmt(dt['mean'], dt['ci'], '+.2f') if dt else '–'} | {r['n_unfinished']} |")
    lines.append("")
    if head is not None:
        for r in res["table"]:
            if r["controller"] != "best-static" and r.get("dJ_vs_best_static"):
                d = r["dJ_vs_best_static"]
                lines.append(f"- {r['controller']} − best static: ΔJ = {_fmt(d['mean'], d['ci'], '+.3f')} p/s "
                             f"over {d['n']} paired episodes (both finished); {_ci_verdict(d)}.{_unfinished_text(r)}")
        lines.append("")
    lines += _training_text(res)
    lines.append(f"{res['wall_s']:.0f} s.")
    return "\n".join(lines) + "\n"


def _summary_markdown(summ: dict) -> str:
    if summ.get("budget_unit") == "designs":
        return _summary_markdown_designs(summ)
    lines = ["## Summary across layouts", "",
             "Score of a run: its design's re-evaluated J over the grid optimum's, on the same fresh seeds (1 = the "
             "optimum). IQM: interquartile mean over every run (searcher seeds × layouts); [ ] are 95 % "
             "stratified-bootstrap intervals (strata: layouts), as `rliable` computes them. Within CI: share of "
             "runs whose re-evaluated J reaches the lower end of the grid optimum's 95 % interval.", "",
             "| searcher | budget (fraction of the grid) | runs | score IQM | score mean | within CI |",
             "|---|---|---|---|---|---|"]
    for c in summ["curves"]:
        lines.append(f"| {c['searcher']} | {100 * c['fraction']:.0f} % | {c['n_runs']} | "
                     f"{c['score_iqm']:.3f} [{c['score_iqm_ci'][0]:.3f}, {c['score_iqm_ci'][1]:.3f}] | "
                     f"{c['score_mean']:.3f} [{c['score_mean_ci'][0]:.3f}, {c['score_mean_ci'][1]:.3f}] | "
                     f"{100 * c['within_ci']:.0f} % |")
    lines += ["", "Budget from which on the searcher's mean re-evaluated J stays within the grid optimum's 95 % "
              "interval (all seeds: every searcher seed's does), as simulations and as a fraction of the full "
              "grid's simulations (52 · k) and of the reference grid's (52 · reference seeds); – : not within "
              "the largest budget.", "",
              "| searcher | layout | optimum J (CI low) | budget, mean | fraction of grid | fraction of reference | "
              "budget, all seeds | fraction of grid |",
              "|---|---|---|---|---|---|---|---|"]

    def pct(v):
        return "–" if v is None else f"{100 * v:.0f} %"

    for r in summ["budget_to_ci"]:
        lines.append(f"| {r['searcher']} | {r['layout']} | {r['optimum_J']:.2f} ({r['optimum_ci_low']:.2f}) | "
                     f"{r['budget_to_ci'] if r['budget_to_ci'] is not None else '–'} | "
                     f"{pct(r['budget_to_ci_fraction'])} | {pct(r['budget_to_ci_fraction_of_reference'])} | "
                     f"{r['budget_to_ci_all'] if r['budget_to_ci_all'] is not None else '–'} | "
                     f"{pct(r['budget_to_ci_all_fraction'])} |")
    return "\n".join(lines) + "\n"


def _summary_markdown_designs(summ: dict) -> str:
    """The summary of a study with absolute budgets (numbers of designs)."""
    opt = summ.get("optimum", {})
    lines = ["## Summary across families", "",
             "Score of a run: its design's re-evaluated J over the optimum's, on the same fresh seeds; the optimum "
             "is the reference grid's best by J where a family has one, else the best re-evaluated recommendation "
             "of any searcher, seed and budget (" + ", ".join(f"{k}: {v}" for k, v in opt.items()) + "). IQM: "
             "interquartile mean over every run (searcher seeds × families); [ ] are 95 % stratified-bootstrap "
             "intervals (strata: families). Within CI: share of runs whose re-evaluated J reaches the lower end of "
             "the optimum's 95 % interval.", "",
             "| searcher | budget (designs) | runs | score IQM | score mean | within CI |",
             "|---|---|---|---|---|---|"]
    for c in summ["curves"]:
        lines.append(f"| {c['searcher']} | {c['designs']} | {c['n_runs']} | "
                     f"{c['score_iqm']:.3f} [{c['score_iqm_ci'][0]:.3f}, {c['score_iqm_ci'][1]:.3f}] | "
                     f"{c['score_mean']:.3f} [{c['score_mean_ci'][0]:.3f}, {c['score_mean_ci'][1]:.3f}] | "
                     f"{100 * c['within_ci']:.0f} % |")
    lines += ["", "Budget (designs) from which on the searcher's mean re-evaluated J stays within the optimum's 95 % "
              "interval (all seeds: every searcher seed's does); – : not within the largest budget.", "",
              "| searcher | family | optimum J (CI low) | designs, mean | designs, all seeds |", "|---|---|---|---|---|"]
    for r in summ["budget_to_ci"]:
        a, b = r.get("budget_to_ci_designs"), r.get("budget_to_ci_all_designs")
        lines.append(f"| {r['searcher']} | {r['layout']} | {r['optimum_J']:.2f} ({r['optimum_ci_low']:.2f}) | "
                     f"{'–' if a is None else a} | {'–' if b is None else b} |")
    return "\n".join(lines) + "\n"


def _plot_summary(summ: dict, path: Path) -> None:
    """``summary.png``: IQM score (with its bootstrap band) and the share of runs within the optimum's
    interval, against the budget as a fraction of the full grid's simulations, per searcher."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..._fileio import atomic_savefig

    colors = dict(zip(ALL_SEARCHERS, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    axis = "designs" if summ.get("budget_unit") == "designs" else "fraction"
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(12, 4.4))
    for name in summ["searchers"]:
        cs = [c for c in summ["curves"] if c["searcher"] == name]
        if not cs:
            continue
        x = [c[axis] for c in cs]
        a0.plot(x, [c["score_iqm"] for c in cs], "o-", color=colors.get(name), label=name)
        a0.fill_between(x, [c["score_iqm_ci"][0] for c in cs], [c["score_iqm_ci"][1] for c in cs],
                        color=colors.get(name), alpha=0.15)
        a1.plot(x, [c["within_ci"] for c in cs], "o-", color=colors.get(name), label=name)
    a0.axhline(1.0, color="k", lw=1, ls="--", label="grid optimum" if axis == "fraction" else "optimum")
    a0.set_ylabel("re-evaluated J / " + ("grid optimum's" if axis == "fraction" else "optimum's") + " J (IQM, 95 % CI)")
    a1.set_ylabel("runs within the optimum's 95 % interval")
    a1.set_ylim(-0.03, 1.03)
    for ax in (a0, a1):
        ax.set_xscale("log")
        if axis == "designs":
            ax.set_xticks(summ["designs"], [str(v) for v in summ["designs"]])
            ax.minorticks_off()
        ax.set_xlabel(f"designs evaluated ({', '.join(summ['layouts'])})" if axis == "designs" else
                      f"simulations, fraction of the full grid's ({', '.join(summ['layouts'])})")
        ax.grid(alpha=0.3)
    a0.legend(fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, path)

