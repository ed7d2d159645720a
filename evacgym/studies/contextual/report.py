"""The writer of ``evacgym contextual``: :func:`write` puts a (partial or final)
:func:`~evacgym.studies.contextual.study.run` result in a folder, each file atomically
(:mod:`evacgym._fileio`): ``contextual.json`` (the result), ``contextual.md`` (:func:`markdown`'s
tables under the command line) and ``contextual.png`` (:func:`plot`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["write", "markdown", "plot", "document", "OUTPUT_NAMES", "write_buildings", "buildings_markdown", "buildings_plot",
           "BUILDING_OUTPUT_NAMES"]

OUTPUT_NAMES = ("contextual.json", "contextual.md", "contextual.png")


def document(res: dict) -> str:
    """``contextual.md``: a title, the command line (when recorded) and :func:`markdown`."""
    command = (res.get("config") or {}).get("command")
    return "# evacgym contextual\n\n" + (f"`{command}`\n\n" if command else "") + markdown(res)


def write(res: dict, out_dir: str | Path) -> list[Path]:
    """Write ``res`` to ``out_dir`` (created if missing); returns the paths (markdown, JSON, figure)."""
    from ..._fileio import atomic_write_text
    from ...training.train_design import write_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "contextual.json", res)
    atomic_write_text(out / "contextual.md", document(res))
    plot(res, out / "contextual.png")
    return [out / "contextual.md", out / "contextual.json", out / "contextual.png"]


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:+.1f} %"


def markdown(res: dict) -> str:
    t = res["task"]
    lines = ["## Contextual design benchmark", "",
             f"Layout {t['layout']}, contexts v_d ∈ [{t['vd_range'][0]:g}, {t['vd_range'][1]:g}] m/s × "
             f"N ∈ [{t['n_range'][0]:g}, {t['n_range'][1]:g}], objective J (overlap weight 0), dt = {t['dt']:g} s, "
             f"time limit {t['time_limit']:g} s. Budget S = {res['budget']} simulations per method "
             f"({res['per_context_budget']} per test context for the per-context searches). "
             f"{res['n_test']} held-out test contexts; reference = coarse grid {len(res['coarse_grid']['d'])} × "
             f"{len(res['coarse_grid']['w'])} on {len(res['reference_seeds'])} seeds; every chosen design re-evaluated "
             f"on {len(res['fresh_seeds'])} fresh seeds ({res['fresh_seeds'][0]}…), paired.", ""]
    if res.get("methods"):
        lines += ["| method | mean regret [95 % CI] | contexts within 5 % | mean overlap [m] | training sims | "
                  "test-time sims |", "|---|---|---|---|---|---|"]
        for name in res["method_order"]:
            m = res["methods"].get(name)
            if m is None:
                lines.append(f"| {name} | not run | | | | |")
                continue
            if "skipped" in m:
                lines.append(f"| {name} | skipped: {m['skipped']} | | | | |")
                continue
            lo, hi = m["regret_ci"]
            n_in = round(m["within_5pct"] * res["n_test"])
            lines.append(f"| {name} | {_pct(m['regret'])} [{_pct(lo)}, {_pct(hi)}] | {n_in}/{res['n_test']} | "
                         f"{m['overlap']:.4f} | {m['train_simulations']} | {m['test_simulations']} |")
        lines.append("")
    lines += ["Per test context (fresh-seed mean J [p/s]; regret relative to the grid optimum's J*):", ""]
    names = [n for n in res["method_order"] if n in res["methods"] and "skipped" not in res["methods"][n]]
    head = "| " + " | ".join(["v_d [m/s]", "N", "J0 (no vestibule)", "grid optimum (d, w): J*"]
                             + [f"{n}: (d, w) J, regret" for n in names]) + " |"
    lines += [head, "|" + "---|" * (4 + len(names))]
    for i, r in enumerate(res["reference"]):
        f = r.get("fresh", {})
        cells = [f"{r['context'][0]:g}", f"{r['context'][1]}", f"{f.get('J0', float('nan')):.2f}",
                 f"({r['optimum'][0]:g}, {r['optimum'][1]:g}): {f.get('J', float('nan')):.2f}"]
        for n in names:
            p = res["methods"][n]["per_context"][i]
            cells.append(f"({p['design'][0]:.2f}, {p['design'][1]:.2f}) {p['J']:.2f}, {_pct(p['regret'])}")
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    if "run_wall_s_by_n" in res:
        lines += ["Wall time per run (vestibule runs, this machine): " + "; ".join(
            f"N {k}: median {v['median']:.1f} s, max {v['max']:.1f} s ({v['runs']} runs)"
            for k, v in res["run_wall_s_by_n"].items()), ""]
    lines.append(f"Simulations executed by this invocation: {res.get('simulations_executed')} "
                 f"(cache misses); wall {res.get('wall_s', 0):.0f} s.")
    return "\n".join(lines) + "\n"


def plot(res: dict, path: Path) -> None:
    """``contextual.png``: mean regret ± bootstrap CI per method, and regret per test context."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..._fileio import atomic_savefig

    names = [n for n in res["method_order"] if n in res.get("methods", {}) and "skipped" not in res["methods"][n]]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 4.4))
    for i, n in enumerate(names):
        m = res["methods"][n]
        lo, hi = m["regret_ci"]
        a1.errorbar([i], [100 * m["regret"]], yerr=[[100 * (m["regret"] - lo)], [100 * (hi - m["regret"])]],
                    fmt="o", capsize=5)
    a1.axhline(5, ls="--", c="grey", lw=0.8)
    a1.axhline(0, c="k", lw=0.5)
    a1.set_xticks(range(len(names)), names)
    a1.set_ylabel("mean relative regret [% of J*]")
    a1.set_title(f"S = {res['budget']} simulations per method; bootstrap 95 % CI")
    labels = [f"{r['context'][0]:g} m/s\nN={r['context'][1]}" for r in res["reference"]]
    width = 0.8 / max(1, len(names))
    for i, n in enumerate(names):
        per = [100 * p["regret"] for p in res["methods"][n]["per_context"]]
        a2.bar(np.arange(len(per)) + (i - (len(names) - 1) / 2) * width, per, width, label=n)
    a2.axhline(5, ls="--", c="grey", lw=0.8)
    a2.axhline(0, c="k", lw=0.5)
    a2.set_xticks(range(len(labels)), labels, fontsize=8)
    a2.set_ylabel("regret per test context [%]")
    if names:
        a2.legend(fontsize=8)
    a2.set_title("per held-out context (fresh seeds)")
    fig.tight_layout()
    atomic_savefig(fig, path)



# ------------------------------------------------------------------------------ building study
#: The files of ``evacgym contextual --layout building``.
BUILDING_OUTPUT_NAMES = ("contextual_buildings.json", "contextual_buildings.md", "contextual_buildings.png")


def write_buildings(res: dict, out_dir: str | Path) -> list[Path]:
    """Write a (partial or final) building-study result to ``out_dir``, each file atomically;
    returns the paths (markdown, JSON, figure)."""
    from ..._fileio import atomic_write_text
    from ...training.train_design import write_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / BUILDING_OUTPUT_NAMES[0], res)
    command = (res.get("config") or {}).get("command")
    atomic_write_text(out / BUILDING_OUTPUT_NAMES[1], "# evacgym contextual --layout building\n\n"
                      + (f"`{command}`\n\n" if command else "") + buildings_markdown(res))
    buildings_plot(res, out / BUILDING_OUTPUT_NAMES[2])
    return [out / BUILDING_OUTPUT_NAMES[1], out / BUILDING_OUTPUT_NAMES[0], out / BUILDING_OUTPUT_NAMES[2]]


def _ctx_label(c: dict) -> str:
    return (f"N {c['n_agents']}, W {c['width_total']:g} m, rooms {c['room_a']:g}/{c['room_b']:g}/{c['room_c']:g} × "
            f"{c['depth']:g} m, corridor {c['corridor']:g} m")


def buildings_markdown(res: dict) -> str:
    """The tables of a building-study result: the summary per method, then per test building."""
    t = res["task"]
    rng = "; ".join(f"{k} ∈ [{v[0]:g}, {v[1]:g}]" for k, v in t["ranges"].items())
    lines = ["## Contextual design of unseen buildings", "",
             f"Family {t['family']} (10 design numbers), contexts drawn from {rng}; {res['n_train']} training "
             f"buildings, {res['n_test']} held-out test buildings (disjoint). Objective {t['objective']}, "
             f"v_d = {t['v_d']:g} m/s, dt = {t['dt']:g} s, time limit {t['time_limit']:g} s. "
             f"Equal total simulations: {res['equal_simulations']}. Every design re-evaluated on "
             f"{len(res['fresh_seeds'])} fresh seeds ({res['fresh_seeds'][0]}…), paired.", ""]
    ms, ref = res.get("methods", {}), res.get("reference")
    if ms:
        lines += [f"Regret against the best per-instance search ({ref or 'none run'}); mean over test buildings, "
                  "bootstrap 95 % CI:", "",
                  "| method | mean J [p/s] | regret [p/s] | relative regret | buildings within 5 % | training sims | "
                  "test-time sims |", "|---|---|---|---|---|---|---|"]
        for name in res["method_order"]:
            m = ms.get(name)
            if m is None:
                lines.append(f"| {name} | not run | | | | | |")
                continue
            if "regret" in m:
                a0, a1 = m["regret_abs_ci"]
                lo, hi = m["regret_ci"]
                n_in = round(m["within_5pct"] * res["n_test"])
                reg = (f"{m['regret_abs']:+.3f} [{a0:+.3f}, {a1:+.3f}] | {_pct(m['regret'])} [{_pct(lo)}, {_pct(hi)}] | "
                       f"{n_in}/{res['n_test']}")
            else:
                reg = "– | – | –"
            lines.append(f"| {name} | {m['mean_J']:.3f} | {reg} | {m['train_simulations']} | {m['test_simulations']} |")
        lines.append("")
        names = [n for n in res["method_order"] if n in ms]
        lines += ["Per test building (fresh-seed mean J [p/s], relative regret):", "",
                  "| building | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        for i, c in enumerate(res["test_contexts"]):
            cells = [_ctx_label(c)]
            for n in names:
                m = ms[n]
                r = m.get("regret_per_context")
                cells.append(f"{m['J'][i]:.3f}" + (f", {_pct(r[i])}" if r else ""))
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    if res.get("run_wall_s", {}).get("median") is not None:
        lines.append(f"Wall time per run: median {res['run_wall_s']['median']:.2f} s over {res['run_wall_s']['runs']} "
                     "runs (this machine).")
    lines.append(f"Simulations executed by this invocation: {res.get('simulations_executed')} (cache misses); "
                 f"wall {res.get('wall_s', 0):.0f} s.")
    return "\n".join(lines) + "\n"


def buildings_plot(res: dict, path: Path) -> None:
    """``contextual_buildings.png``: mean relative regret ± CI per method, and per test building."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..._fileio import atomic_savefig

    ms = res.get("methods", {})
    names = [n for n in res["method_order"] if n in ms and "regret" in ms[n]]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 4.4))
    for i, n in enumerate(names):
        m = ms[n]
        lo, hi = m["regret_ci"]
        a1.errorbar([i], [100 * m["regret"]], yerr=[[100 * max(0.0, m["regret"] - lo)], [100 * max(0.0, hi - m["regret"])]],
                    fmt="o", capsize=5)
    a1.axhline(5, ls="--", c="grey", lw=0.8)
    a1.axhline(0, c="k", lw=0.5)
    a1.set_xticks(range(len(names)), names)
    a1.set_ylabel(f"mean relative regret vs {res.get('reference')} [%]")
    a1.set_title(f"B = {res['budget']} simulations per method; bootstrap 95 % CI")
    width = 0.8 / max(1, len(names))
    for i, n in enumerate(names):
        per = [100 * r for r in ms[n]["regret_per_context"]]
        a2.bar(np.arange(len(per)) + (i - (len(names) - 1) / 2) * width, per, width, label=n)
    a2.axhline(5, ls="--", c="grey", lw=0.8)
    a2.axhline(0, c="k", lw=0.5)
    a2.set_xticks(range(res["n_test"]), [f"N={c['n_agents']}\nW={c['width_total']:g}" for c in res["test_contexts"]],
                  fontsize=7)
    a2.set_ylabel("relative regret per test building [%]")
    if names:
        a2.legend(fontsize=8)
    a2.set_title("held-out buildings, fresh seeds")
    fig.tight_layout()
    atomic_savefig(fig, path)
    plt.close(fig)
