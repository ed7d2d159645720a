"""``evacgym calibrate``: fit reading options (continuous and categorical) to target observables.

A *reading* (:mod:`evacgym.sfm.readings`) fixes the paper's unstated choices. This command starts
from a base reading (``--base``), lets the options named by ``--option`` vary, and minimises

    χ² = Σ_targets r²,   r = (mean over seeds of the observable − target) / uncertainty

(a one-sided target, ``kind = le`` or ``ge``, counts only when violated). Targets are the paper's
(``--targets paper``, SPEC §6: J without vestibule and at the two optima, ρ and the exit blocking
at the 1-door optimum) or a CSV file with columns ``scene, observable, value, uncertainty`` and an
optional ``kind`` (``eq``, ``le``, ``ge``). Scenes are written ``none``, ``one-door:4:6``,
``two-door:4:8`` (layout, d, w in agent diameters); observables are those of
:data:`OBSERVABLES`.

Search: Optuna ask/tell (``--searcher tpe``, ``random`` or ``grid``; the project's own searchers
only know (d, w)), each trial on ``--seeds`` common initial conditions (seeds ``0..k-1``, the
same for every trial, so differences between trials are not seed noise). The objective is noisy,
so replication is adaptive: a trial that beats the incumbent is re-evaluated on ``--seeds`` more
seeds (up to ``--max-seeds``) before it may replace it, and the incumbent is compared at its own
seed count. At the end the ``--top`` best trials and the ``--compare`` readings are evaluated on
``--final-seeds`` seeds; their residuals and 95 % CIs are reported, and a one-factor-at-a-time
sensitivity table varies each searched option of the best reading over its range (``--sens-seeds``).

Simulations run in this process through :func:`evacgym.sfm.batch.simulate_many` on ``--workers``
threads. Every finished run is appended to ``<out>/runs.jsonl`` (keyed by reading options, scene,
seed and numerics); a rerun with the same arguments replays the same trials from that store and
simulates only what is missing (resume). Outputs, each written atomically: ``calibration.json``
(everything), ``best_reading.json`` (usable as ``--reading``), ``calibration.md`` (tables) and
``calibration.png``, ``sensitivity.png``.

Example::

    evacgym calibrate --base paper-literal --option kappa_w_exit=0:1 --option kappa_w_panel=0:1 \\
        --option wall_ends=true,false --budget 16 --seeds 4 --final-seeds 20 --out calib/
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import itertools
import json
import math
import os
import pathlib
import tempfile
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from ..sfm.readings import CATEGORICAL_OPTIONS, CONTINUOUS_OPTIONS, READING_OPTIONS, Reading, get_reading
from .stats import mean_ci

__all__ = ["Target", "SearchSpace", "PAPER_TARGETS", "OBSERVABLES", "parse_scene", "load_targets",
           "parse_option", "Calibrator", "add_arguments", "run", "objective"]

#: Observables a target may name (keys of a run's measurements).
OBSERVABLES = ("flow", "mean_inner_density", "p_block_exit", "p_block_vestibule_door", "p_block_inside_vestibule",
               "mean_overlap")


def parse_scene(text: str) -> tuple[str, float | None, float | None]:
    """``"none"`` / ``"none:w"`` / ``"one-door:d:w"`` / ``"two-door:d:w"`` → ``(layout, d, w)``."""
    parts = str(text).strip().split(":")
    lay = parts[0]
    if lay not in ("none", "one-door", "two-door"):
        raise ValueError(f"scene must be 'none', 'one-door:d:w' or 'two-door:d:w', got {text!r}")
    try:
        nums = [float(p) for p in parts[1:]]
    except ValueError:
        raise ValueError(f"scene {text!r}: d and w must be numbers") from None
    if lay == "none":
        if len(nums) > 1:
            raise ValueError(f"scene {text!r}: 'none' takes at most the exit width")
        return lay, None, nums[0] if nums else 4.0
    if len(nums) != 2:
        raise ValueError(f"scene {text!r}: a vestibule scene needs d and w, e.g. 'one-door:4:6'")
    return lay, nums[0], nums[1]


@dataclass(frozen=True)
class Target:
    """One target: the mean of ``observable`` over seeds in ``scene`` should be ``value`` ± ``uncertainty``
    (``kind`` ``"le"``: at most ``value``; ``"ge"``: at least)."""

    scene: str
    observable: str
    value: float
    uncertainty: float
    kind: str = "eq"
    note: str = ""

    def __post_init__(self) -> None:
        parse_scene(self.scene)
        if self.observable not in OBSERVABLES:
            raise ValueError(f"observable must be one of {OBSERVABLES}, got {self.observable!r}")
        if not (math.isfinite(self.value) and math.isfinite(self.uncertainty) and self.uncertainty > 0):
            raise ValueError(f"target {self.scene} {self.observable}: value must be finite and uncertainty > 0, "
                             f"got {self.value!r} ± {self.uncertainty!r}")
        if self.kind not in ("eq", "le", "ge"):
            raise ValueError(f"target kind must be 'eq', 'le' or 'ge', got {self.kind!r}")

    def residual(self, mean: float | None) -> float:
        if mean is None or not math.isfinite(mean):
            return math.inf
        r = (mean - self.value) / self.uncertainty
        if self.kind == "le":
            return max(0.0, r)
        if self.kind == "ge":
            return min(0.0, r)
        return r


#: SPEC §6 at v_d = 6, N = 200; uncertainties: 10 % of the flows, 20 % of ρ (the issue's goal).
PAPER_TARGETS = (
    Target("none", "flow", 6.5, 0.65, note="J ≈ 6.5 p/s without vestibule"),
    Target("one-door:4:6", "flow", 11.0, 1.1, note="best 1-door d = 4, w = 6, J ≈ 11 p/s"),
    Target("two-door:4:8", "flow", 11.0, 1.1, note="best 2-doors d = 4, w = 8, J ≈ 11 p/s"),
    Target("one-door:4:6", "mean_inner_density", 2.5, 0.5, note="ρ ≈ 2.5 p/m² at the optimum"),
    Target("one-door:4:6", "p_block_exit", 0.2, 0.1, kind="le", note="exit BC < 0.2 for w ≤ 6 (d = 4)"),
)


def load_targets(spec: str) -> tuple[Target, ...]:
    """``"paper"`` (:data:`PAPER_TARGETS`) or a CSV path (scene, observable, value, uncertainty[, kind])."""
    if spec == "paper":
        return PAPER_TARGETS
    path = pathlib.Path(spec)
    if not path.is_file():
        raise ValueError(f"--targets must be 'paper' or a CSV file, got {spec!r}")
    out = []
    with path.open(newline="") as f:
        for i, row in enumerate(csv.DictReader(f)):
            try:
                out.append(Target(row["scene"].strip(), row["observable"].strip(), float(row["value"]),
                                  float(row["uncertainty"]), (row.get("kind") or "eq").strip() or "eq"))
            except KeyError as exc:
                raise ValueError(f"{spec}: row {i + 1} lacks column {exc}; need scene, observable, value, "
                                 "uncertainty") from None
    if not out:
        raise ValueError(f"{spec}: no targets")
    return tuple(out)


def _value(text: str) -> Any:
    t = text.strip()
    low = t.lower()
    if low in ("true", "false"):
        return low == "true"
    if low == "none":
        return None
    try:
        return float(t)
    except ValueError:
        return t


@dataclass(frozen=True)
class SearchSpace:
    """Options to fit: ``continuous`` name → (low, high), ``categorical`` name → values."""

    continuous: tuple[tuple[str, float, float], ...] = ()
    categorical: tuple[tuple[str, tuple[Any, ...]], ...] = ()

    @property
    def names(self) -> list[str]:
        return [c[0] for c in self.continuous] + [c[0] for c in self.categorical]


def parse_option(text: str) -> tuple[str, Any]:
    """``name=lo:hi`` (continuous) or ``name=a,b,c`` (categorical) → ``(name, (lo, hi) or [values])``."""
    if "=" not in text:
        raise ValueError(f"--option must be NAME=LO:HI or NAME=A,B,..., got {text!r}")
    name, rhs = (s.strip() for s in text.split("=", 1))
    if name not in READING_OPTIONS:
        raise ValueError(f"--option {name!r} is not a reading option; known: {', '.join(READING_OPTIONS)}")
    if ":" in rhs:
        if name not in CONTINUOUS_OPTIONS:
            raise ValueError(f"--option {name} is categorical: give values A,B,...; got {rhs!r}")
        lo, hi = (float(x) for x in rhs.split(":", 1))
        vlo, vhi = CONTINUOUS_OPTIONS[name]
        if not (vlo <= lo < hi <= vhi):
            raise ValueError(f"--option {name}: need {vlo:g} <= LO < HI <= {vhi:g}, got {lo:g}:{hi:g}")
        return name, (lo, hi)
    vals = [_value(v) for v in rhs.split(",") if v.strip()]
    if len(vals) < 2:
        raise ValueError(f"--option {name}: give a range LO:HI or at least two values, got {rhs!r}")
    for v in vals:  # validated through a Reading
        Reading(name="check", justification="", **{name: v})
    return name, vals


def objective(targets: Sequence[Target], means: dict[tuple[str, str], float | None]) -> float:
    """χ² of the targets given the means ``{(scene, observable): mean}``."""
    return float(sum(t.residual(means.get((t.scene, t.observable))) ** 2 for t in targets))


def _atomic_write(path: pathlib.Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _atomic_savefig(fig, path: pathlib.Path) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".png")
    os.close(fd)
    fig.savefig(tmp, dpi=110)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def _rkey(options: dict) -> str:
    return json.dumps(options, sort_keys=True, separators=(",", ":"))


class Calibrator:
    """Evaluates readings on scenes × seeds with a run store, and runs the search.

    Args:
        targets: the targets.
        base: the reading whose other options stay fixed.
        space: the options to fit.
        out: output directory (holds the run store ``runs.jsonl``).
        n_agents, v_d, time_limit, dt, integrator: the runs' settings.
        workers: threads of :func:`~evacgym.sfm.batch.simulate_many`.
        runner: replaces the simulations (tests): ``runner(reading, scenes, seeds) -> list[dict]``.
    """

    def __init__(self, targets: Sequence[Target], base: Reading, space: SearchSpace, out: str | os.PathLike, *,
                 n_agents: int = 200, v_d: float = 6.0, time_limit: float = 120.0, dt: float | None = None,
                 integrator: str | None = None, workers: int = 1,
                 runner: Callable[[Reading, list[str], list[int]], list[dict]] | None = None,
                 log: Callable[[str], None] = print) -> None:
        self.targets = tuple(targets)
        self.base = base
        self.space = space
        self.out = pathlib.Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.n_agents, self.v_d, self.time_limit = int(n_agents), float(v_d), float(time_limit)
        self.dt, self.integrator, self.workers = dt, integrator, int(workers)
        self.runner = runner
        self.log = log
        self.scenes = sorted({t.scene for t in self.targets})
        self.store_path = self.out / "runs.jsonl"
        self.cache: dict[str, dict] = {}
        self.simulated = 0
        self.sim_wall_s = 0.0
        if self.store_path.exists():
            for line in self.store_path.read_text().splitlines():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a torn last line of an interrupted run
                self.cache[row["key"]] = row

    # ------------------------------------------------------------------ runs
    def _numerics(self) -> dict:
        return {"n_agents": self.n_agents, "v_d": self.v_d, "time_limit": self.time_limit, "dt": self.dt,
                "integrator": self.integrator}

    def _key(self, reading: Reading, scene: str, seed: int) -> str:
        blob = _rkey({"o": reading.options(), "s": scene, "k": int(seed), **self._numerics()})
        return hashlib.sha1(blob.encode()).hexdigest()[:20]

    def _simulate(self, reading: Reading, scenes: list[str], seeds: list[int]) -> list[dict]:
        from ..sfm import Scenario, SimulationError
        from ..sfm.batch import simulate_many

        sc = []
        for s in scenes:
            lay, d, w = parse_scene(s)
            sc.append(Scenario(layout=lay, d=d, w=w, v_d=self.v_d, n_agents=self.n_agents))
        kw = {}
        if self.dt is not None:
            kw["dt"] = self.dt
        if self.integrator is not None:
            kw["integrator"] = self.integrator
        res = simulate_many(sc, seeds, reading=reading, threads=self.workers, errors="return",
                            time_limit=self.time_limit, **kw)
        rows = []
        for r in res:
            if isinstance(r, SimulationError):
                rows.append({"status": "error", "error": str(r), **{k: None for k in OBSERVABLES}})
                continue
            s = r.summary()
            pb = s.get("p_block") or {}
            rows.append({"status": "ok", "finished": bool(s["finished"]), "flow": s["flow"],
                         "mean_inner_density": s["mean_inner_density"], "mean_overlap": s["mean_overlap"],
                         "p_block_exit": pb.get("exit"), "p_block_vestibule_door": pb.get("vestibule_door"),
                         "p_block_inside_vestibule": pb.get("inside_vestibule")})
        return rows

    def runs(self, reading: Reading, seeds: Sequence[int]) -> dict[str, list[dict]]:
        """The runs of ``reading`` on every target scene and ``seeds`` (from the store or simulated)."""
        need = [(s, k) for s in self.scenes for k in seeds if self._key(reading, s, k) not in self.cache]
        if need:
            t0 = time.perf_counter()
            rows = (self.runner or self._simulate)(reading, [s for s, _ in need], [k for _, k in need])
            self.sim_wall_s += time.perf_counter() - t0
            self.simulated += len(need)
            with self.store_path.open("a") as f:
                for (s, k), row in zip(need, rows):
                    row = {"key": self._key(reading, s, k), "scene": s, "seed": int(k),
                           "options": reading.options(), **self._numerics(), **row}
                    self.cache[row["key"]] = row
                    f.write(json.dumps(row, sort_keys=True) + "\n")
                f.flush()
                os.fsync(f.fileno())
        return {s: [self.cache[self._key(reading, s, k)] for k in seeds] for s in self.scenes}

    def evaluate(self, reading: Reading, n_seeds: int) -> dict:
        """Means, 95 % CIs, residuals and χ² of ``reading`` over seeds ``0..n_seeds-1``."""
        runs = self.runs(reading, list(range(n_seeds)))
        stats: dict[str, dict] = {}
        means: dict[tuple[str, str], float | None] = {}
        for s, rows in runs.items():
            for obs in OBSERVABLES:
                st = mean_ci([r.get(obs) for r in rows])
                if st["n"]:
                    stats[f"{s}|{obs}"] = st
                    means[(s, obs)] = st["mean"]
            stats[f"{s}|unfinished"] = {"n": sum(1 for r in rows if not r.get("finished"))}
        res = []
        for t in self.targets:
            m = means.get((t.scene, t.observable))
            st = stats.get(f"{t.scene}|{t.observable}", {})
            res.append({"scene": t.scene, "observable": t.observable, "target": t.value, "kind": t.kind,
                        "uncertainty": t.uncertainty, "mean": m, "ci": st.get("ci"), "residual": t.residual(m),
                        "rel_error": None if m is None else (m - t.value) / t.value})
        return {"reading": reading.to_dict(), "n_seeds": n_seeds, "chi2": objective(self.targets, means),
                "targets": res, "stats": stats}

    # ------------------------------------------------------------------ search
    def reading_of(self, values: dict, name: str) -> Reading:
        return self.base.replace(name=name, justification=f"calibrated from {self.base.name!r}: "
                                 + ", ".join(f"{k}={v!r}" for k, v in values.items()), **values)

    def search(self, *, budget: int, seeds: int, max_seeds: int, searcher: str = "tpe", seed: int = 0,
               grid_points: int = 5) -> dict:
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        if searcher == "tpe":
            sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=min(6, max(1, budget // 3)),
                                                 multivariate=True)
        elif searcher == "random":
            sampler = optuna.samplers.RandomSampler(seed=seed)
        elif searcher == "grid":  # the full grid in order (no optuna: its GridSampler stops studies itself)
            grid = {n: [lo + (hi - lo) * i / (grid_points - 1) for i in range(grid_points)]
                    for n, lo, hi in self.space.continuous}
            grid.update({n: list(v) for n, v in self.space.categorical})
            points = [dict(zip(grid, combo)) for combo in itertools.product(*grid.values())]
            budget = min(budget, len(points))
            sampler = None
        else:
            raise ValueError(f"--searcher must be tpe, random or grid, got {searcher!r}")
        study = optuna.create_study(direction="minimize", sampler=sampler) if sampler is not None else None

        def chi2(values: dict, k: int) -> float:
            return self.evaluate(self.reading_of(values, "x"), k)["chi2"]

        trials, inc = [], None
        for i in range(budget):
            if study is None:
                vals: dict[str, Any] = dict(points[i])
            else:
                tr = study.ask()
                vals = {}
                for n, lo, hi in self.space.continuous:
                    vals[n] = float(tr.suggest_float(n, lo, hi))
                for n, choices in self.space.categorical:
                    vals[n] = tr.suggest_categorical(n, list(choices))
            k = seeds
            c = chi2(vals, k)
            if study is not None:
                study.tell(tr, c)
            if inc is None:
                inc = {"trial": i, "values": vals, "chi2": c, "n_seeds": k}
            else:
                # Adaptive replication: a challenger that beats the incumbent on the same seeds gets
                # more seeds, up to one round beyond the incumbent's (which is re-evaluated on them
                # too), and replaces it only if it still wins there.
                target = min(max_seeds, max(inc["n_seeds"], k) + seeds)
                while c < chi2(inc["values"], k) and k < target:
                    k = min(target, k + seeds)
                    c = chi2(vals, k)
                if c < chi2(inc["values"], k):
                    inc = {"trial": i, "values": vals, "chi2": c, "n_seeds": k}
                elif k > inc["n_seeds"]:
                    inc = dict(inc, chi2=chi2(inc["values"], k), n_seeds=k)
            rec = {"trial": i, "values": vals, "chi2": c, "n_seeds": k, "incumbent": inc["trial"]}
            trials.append(rec)
            self.log(f"trial {i:3d}  chi2 {c:9.3f} ({k} seeds)  "
                     + "  ".join(f"{n}={v:.3g}" if isinstance(v, float) else f"{n}={v}" for n, v in vals.items())
                     + ("   *" if inc["trial"] == i else ""))
        return {"trials": trials, "incumbent": inc}

    def sensitivity(self, best: Reading, n_seeds: int, points: int = 2, extra: SearchSpace | None = None) -> list[dict]:
        """One factor at a time from ``best``: each searched option (and each of ``extra``) at its
        range's ends (continuous, ``points`` values) or at each other value (categorical)."""
        rows = []
        base_ev = self.evaluate(best, n_seeds)
        rows.append({"option": "(best)", "value": None, **_brief(base_ev)})
        extra = extra or SearchSpace()
        for n, lo, hi in self.space.continuous + extra.continuous:
            for i in range(points):
                v = lo + (hi - lo) * i / max(points - 1, 1)
                if math.isclose(v, getattr(best, n), abs_tol=1e-12):
                    continue
                rows.append({"option": n, "value": v, **_brief(self.evaluate(best.replace(**{n: v}), n_seeds))})
        for n, choices in self.space.categorical + extra.categorical:
            for v in choices:
                if v == getattr(best, n):
                    continue
                rows.append({"option": n, "value": v, **_brief(self.evaluate(best.replace(**{n: v}), n_seeds))})
        return rows


def _brief(ev: dict) -> dict:
    out = {"chi2": ev["chi2"], "n_seeds": ev["n_seeds"]}
    for t in ev["targets"]:
        out[f"{t['scene']}|{t['observable']}"] = {"mean": t["mean"], "ci": t["ci"]}
    return out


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
        _atomic_savefig(fig, out / "calibration.png")
        plt.close(fig)
    sens = result.get("sensitivity") or []
    if sens:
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
        _atomic_savefig(fig, out / "sensitivity.png")
        plt.close(fig)


# ---------------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--targets", default="paper", help="'paper' (SPEC §6) or a CSV of scene,observable,value,uncertainty")
    p.add_argument("--base", default="paper-literal", help="reading whose other options stay fixed")
    p.add_argument("--option", action="append", default=[], metavar="NAME=LO:HI|A,B",
                   help="an option to fit: a range (continuous) or values (categorical); repeatable")
    p.add_argument("--searcher", default="tpe", choices=("tpe", "random", "grid"))
    p.add_argument("--budget", type=int, default=16, help="trials (default 16)")
    p.add_argument("--grid-points", type=int, default=5, help="points per continuous option with --searcher grid")
    p.add_argument("--seeds", type=int, default=4, help="seeds per trial (default 4)")
    p.add_argument("--max-seeds", type=int, default=12, help="most seeds an incumbent gets in the search (default 12)")
    p.add_argument("--final-seeds", type=int, default=20, help="seeds of the final evaluation (default 20)")
    p.add_argument("--top", type=int, default=1, help="best trials evaluated at --final-seeds (default 1)")
    p.add_argument("--compare", default="spec,paper-literal",
                   help="readings evaluated next to the best at --final-seeds (comma-separated; '' for none)")
    p.add_argument("--sens-seeds", type=int, default=6, help="seeds per sensitivity point (0: no table)")
    p.add_argument("--sens-option", action="append", default=[], metavar="NAME=LO:HI|A,B",
                   help="a further option varied (not fitted) in the sensitivity table; repeatable")
    p.add_argument("--name", default="calibrated", help="name of the best reading")
    p.add_argument("--n", type=int, default=200, help="agents (default 200)")
    p.add_argument("--vd", type=float, default=6.0, help="desired speed [m/s] (default 6)")
    p.add_argument("--time-limit", type=float, default=120.0, help="simulated time limit [s] (default 120)")
    p.add_argument("--dt", type=float, default=None, help="time step (default the engine's)")
    p.add_argument("--integrator", default=None, help="integrator (default the engine's)")
    p.add_argument("--workers", type=int, default=1, help="threads for the simulations (default 1)")
    p.add_argument("--seed", type=int, default=0, help="searcher seed")
    p.add_argument("--out", default="calibration", help="output directory (also the run store; resumes)")


def _check_int(name: str, v: int, lo: int) -> int:
    if v < lo:
        raise ValueError(f"{name} must be >= {lo}, got {v}")
    return v


def run(args: argparse.Namespace) -> int:
    for n, lo in (("--budget", 0), ("--seeds", 1), ("--final-seeds", 1), ("--top", 1), ("--sens-seeds", 0),
                  ("--workers", 1), ("--grid-points", 2), ("--n", 1)):
        _check_int(n, getattr(args, n[2:].replace("-", "_")), lo)
    if args.max_seeds < args.seeds:
        raise ValueError(f"--max-seeds must be >= --seeds ({args.seeds}), got {args.max_seeds}")
    targets = load_targets(args.targets)
    base = get_reading(args.base)
    def space_of(opts: list[str], flag: str) -> SearchSpace:
        cont, cat = [], []
        for o in opts:
            name, spec = parse_option(o)
            if name in [c[0] for c in cont] + [c[0] for c in cat]:
                raise ValueError(f"{flag} {name} given twice")
            (cont.append((name, *spec)) if isinstance(spec, tuple) else cat.append((name, tuple(spec))))
        return SearchSpace(tuple(cont), tuple(cat))

    space = space_of(args.option, "--option")
    extra = space_of(args.sens_option, "--sens-option")
    if set(space.names) & set(extra.names):
        raise ValueError(f"options both fitted and in --sens-option: {sorted(set(space.names) & set(extra.names))}")
    t0 = time.perf_counter()
    cal = Calibrator(targets, base, space, args.out, n_agents=args.n, v_d=args.vd, time_limit=args.time_limit,
                     dt=args.dt, integrator=args.integrator, workers=args.workers)
    search = {"trials": [], "incumbent": None}
    if space.names and args.budget > 0:
        search = cal.search(budget=args.budget, seeds=args.seeds, max_seeds=args.max_seeds, searcher=args.searcher,
                            seed=args.seed, grid_points=args.grid_points)
    # the incumbent first, then the next best trials (distinct values) by their search χ²
    ranked, seen = [], set()
    inc = search["incumbent"]
    for t in ([inc] if inc else []) + sorted(search["trials"], key=lambda t: (t["chi2"], -t["n_seeds"])):
        k = _rkey(t["values"])
        if k not in seen:
            seen.add(k)
            ranked.append(t)
    cands = [cal.reading_of(t["values"], args.name if i == 0 else f"{args.name}-{i + 1}")
             for i, t in enumerate(ranked[: args.top])] or [base]
    final = [cal.evaluate(r, args.final_seeds) for r in cands]
    final.sort(key=lambda e: e["chi2"])
    for e in final[1:]:  # the best keeps --name
        if e["reading"]["name"] == args.name:
            e["reading"]["name"] = final[0]["reading"]["name"]
    final[0]["reading"]["name"] = args.name
    best = Reading.from_dict(final[0]["reading"])
    for name in [c for c in args.compare.split(",") if c.strip()]:
        final.append(cal.evaluate(get_reading(name.strip()), args.final_seeds))
    sens = cal.sensitivity(best, args.sens_seeds, extra=extra) if args.sens_seeds and (space.names or extra.names) else []
    result = {"targets_spec": args.targets, "targets": [t.__dict__ for t in targets], "base": base.name,
              "space": space.names, "sensitivity_extra": extra.names, "settings": {"n_agents": args.n, "v_d": args.vd, "time_limit": args.time_limit,
                                                 "dt": args.dt, "integrator": args.integrator,
                                                 "seeds": args.seeds, "final_seeds": args.final_seeds,
                                                 "searcher": args.searcher, "budget": args.budget},
              "search": search, "final": final, "best": best.to_dict(), "sensitivity": sens,
              "simulated": cal.simulated, "sim_wall_s": cal.sim_wall_s, "wall_s": time.perf_counter() - t0,
              "load_avg": os.getloadavg()}
    out = pathlib.Path(args.out)
    _atomic_write(out / "calibration.json", json.dumps(result, indent=1, default=str))
    _atomic_write(out / "best_reading.json", json.dumps({"reading": best.to_dict(),
                                                         "targets": final[0]["targets"]}, indent=1))
    md = _markdown(result)
    _atomic_write(out / "calibration.md", md)
    _plots(result, out)
    print(md)
    print(f"wrote {out / 'calibration.json'}, {out / 'best_reading.json'} (use: --reading {out / 'best_reading.json'})")
    return 0
