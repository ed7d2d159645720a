"""The writer of ``evacgym frontier``: ``frontier.json`` (the result), ``frontier.md`` (:func:`markdown`)
and ``frontier.png`` (per family: the re-evaluated fronts with the weighted-sum optimum; hypervolume
against the budget), each written atomically (:mod:`evacgym._fileio`)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["write", "markdown", "family_markdown", "OUTPUT_NAMES"]

OUTPUT_NAMES = ("frontier.json", "frontier.md", "frontier.png")


def _fmt(m, ci=None, spec=".2f") -> str:
    if m is None:
        return "–"
    return format(m, spec) if ci is None else f"{format(m, spec)} ± {format(ci, spec.replace('+', ''))}"


def _design(p: dict) -> str:
    vals = p["design"] if "design" in p else {"d": p["d"], "w": p["w"]}
    return "(" + ", ".join(f"{k}={v:.2f}" for k, v in vals.items()) + ")"


def family_markdown(res: dict) -> str:
    """One family's tables: hypervolume per sampler and budget, the pooled front, the weighted-sum optimum."""
    p = res["problem"]
    rp = res["reference_point"]
    fresh = res["reeval"]["seeds"]
    lines = [f"### Flow–overlap front ({p['family']}, N = {p['n_agents']}, v_d = {p['v_d']:g} m/s, dt = {p['dt']:g} s, "
             f"k = {p['k']} initial condition(s) per design)", "",
             f"Samplers maximise J and minimise the mean overlap, {res['sampler_seeds']} seed(s) each; every front "
             f"design is re-evaluated on {len(fresh)} fresh initial conditions ({fresh[0]}…{fresh[-1]}), disjoint "
             f"from every seed of the searches (asserted). Hypervolume [p/s · m] of each run's re-evaluated front "
             f"against the reference point J = {rp['J']:g} p/s, overlap = {rp['overlap']:.4f} m ({rp['rule']}); "
             f"± is the 95 % t interval over the sampler seeds.", "",
             "| sampler | budget (designs) | simulations | hypervolume [p/s · m] | front size (mean) |",
             "|---|---|---|---|---|"]
    for r in res["table"]:
        lines.append(f"| {r['sampler']} | {r['designs']} | {r['simulations']} | "
                     f"{_fmt(r['hypervolume'], r['hypervolume_ci'], '.4f')} | {r['front_size']:.1f} |")
    lines += ["", f"Pooled front at {max(res['budgets'])} designs (non-dominated over every sampler and seed, "
              f"re-evaluated; hypervolume {res['pooled_hypervolume']:.4f}); ± 95 % t intervals over the fresh seeds:",
              "", "| design | J [p/s] | overlap [m] | env reward |", "|---|---|---|---|"]
    for q in res["pooled_front"]:
        lines.append(f"| {_design(q)} | {_fmt(q['J'], q['J_ci'])} | {_fmt(q['overlap'], q['overlap_ci'], '.4f')} | "
                     f"{_fmt(q['reward'], q['reward_ci'], '+.3f')} |")
    w = res.get("weighted")
    if w:
        lines += ["", f"Weighted-sum optimum of the design env (reward = {w['reward']}): {w['searcher']} with "
                  f"{w['designs']} designs per seed, re-evaluated on the same fresh seeds:", "",
                  "| seed | design | J [p/s] | overlap [m] | env reward | dominated by the pooled front |",
                  "|---|---|---|---|---|---|"]
        for q in w["points"]:
            lines.append(f"| {q['seed']} | {_design(q)} | {_fmt(q['J'], q['J_ci'])} | "
                         f"{_fmt(q['overlap'], q['overlap_ci'], '.4f')} | {_fmt(q['reward'], q['reward_ci'], '+.3f')} | "
                         f"{'yes' if q['dominated_by_front'] else 'no'} |")
    b = res.get("best_reward_on_front")
    if b:
        lines += ["", f"Front point of highest env reward: {_design(b)}, reward {_fmt(b['reward'], b['reward_ci'], '+.3f')}."]
    lines += ["", f"Simulations run: {res['simulations_executed']} (cache misses), of which "
              f"{res['reeval_simulations_executed']} re-evaluations; {res['wall_s']:.0f} s."]
    return "\n".join(lines) + "\n"


def markdown(result: dict) -> str:
    md = ["# evacgym frontier", ""]
    command = (result.get("config") or {}).get("command")
    if command:
        md += [f"`{command}`", ""]
    for res in result["families"].values():
        md.append(family_markdown(res))
    return "\n".join(md)


def write(result: dict, out_dir: str | Path) -> list[Path]:
    """Write the JSON, the figure, then the markdown to ``out_dir``; returns their paths."""
    from ..._fileio import atomic_write_json, atomic_write_text

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "frontier.json", result, indent=1)
    _plot(result, out / "frontier.png")
    atomic_write_text(out / "frontier.md", markdown(result))
    return [out / n for n in ("frontier.md", "frontier.json", "frontier.png")]


def _plot(result: dict, path: Path) -> None:
    """Per family: the re-evaluated fronts at the largest budget (one step line per sampler, the pooled
    front, the weighted-sum optimum as stars) and hypervolume against the budget (95 % intervals)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..._fileio import atomic_savefig

    fams = list(result["families"].items())
    fig, axes = plt.subplots(len(fams), 2, figsize=(12, 4.6 * len(fams)), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for (fam, res), (a0, a1) in zip(fams, axes):
        top = str(max(res["budgets"]))
        for i, name in enumerate(res["samplers"]):
            c = colors[i % len(colors)]
            pts = [q for r in res["runs"] if r["sampler"] == name for q in r["front"][top]]
            a0.scatter([q["overlap"] for q in pts], [q["J"] for q in pts], s=14, color=c, alpha=0.6, label=name)
            rows = [r for r in res["table"] if r["sampler"] == name]
            a1.errorbar([r["designs"] for r in rows], [r["hypervolume"] for r in rows],
                        yerr=[r["hypervolume_ci"] or 0.0 for r in rows], marker="o", capsize=3, color=c, label=name)
        pf = res["pooled_front"]
        if pf:
            a0.step([q["overlap"] for q in pf], [q["J"] for q in pf], where="post", color="k", lw=1,
                    label="pooled front")
        w = res.get("weighted")
        if w:
            a0.scatter([q["overlap"] for q in w["points"]], [q["J"] for q in w["points"]], marker="*", s=140,
                       color="tab:red", edgecolor="k", zorder=5, label=f"weighted-sum optimum ({w['searcher']})")
        a0.set_xlabel("re-evaluated mean overlap [m]")
        a0.set_ylabel("re-evaluated J [p/s]")
        a0.set_title(f"{fam}: fronts at {top} designs (fresh seeds)")
        a1.set_xlabel("designs evaluated")
        a1.set_ylabel("hypervolume [p/s · m]")
        a1.set_xscale("log")
        a1.set_xticks(res["budgets"], [str(b) for b in res["budgets"]])
        a1.minorticks_off()
        a1.set_title(f"{fam}: hypervolume (ref. J = 0, O = {res['reference_point']['overlap']:.3g} m)")
        for ax in (a0, a1):
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.tight_layout()
    atomic_savefig(fig, path)
