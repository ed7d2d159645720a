"""``evacgym accuracy``: work–precision study of numerical settings against the paper's.

The reference is the paper's setup (velocity Verlet, ``dt = 1e-4`` s, social cutoff 1 m). Each
candidate (``--candidates``, ``integrator:dt[:cut=C][:key=value...]``; extra keys are passed to
:func:`~evacgym.sfm.simulate`, e.g. a future multiple-time-stepping factor) is compared with it:

(a) ensemble, in every layout of ``--layouts`` (default: no vestibule; 1-door d = 4, w = 6;
    2-doors d = 4, w = 8): ``--seeds`` paired initial conditions (same seed = same start) run to
    90 % with the paper's measurements. For the flow ``J``, the mean inner-vestibule density
    (vestibule layouts), the mean overlap and the exit blocking probability ``p_block["exit"]``
    we report the paired difference to the reference with its 95 % confidence interval (Student
    t). A setting is **accurate** in a layout when no run failed and, for every metric, the CI of
    the paired difference contains 0 or lies within ``--tolerance`` (2 %) of the reference mean;
    it is accurate when it is so in every layout. The fastest accurate setting whose runs also pass
    the engine's step check (:func:`evacgym.sfm.validation.max_step_bound`) is the candidate default.
    The largest one-step displacement
    (``max_step_m``) of every run is kept (the accuracy guard's step bound is chosen from it,
    :mod:`evacgym.sfm.validation`).
(b) trajectory (``--traj-seeds`` > 0): from one identical dense state (the reference run at
    ``--t-start`` in ``--traj-layout``), every setting integrates ``--horizon`` seconds; the RMS
    position difference against velocity Verlet at ``--traj-ref-dt`` (1e-5) is reported. The
    dynamics are chaotic, so this is only meaningful next to the paper setting's own error.
(c) failures: runs that raised :class:`~evacgym.sfm.SimulationError` or hit the time limit.

The engine default (``evacgym.sfm.DEFAULT_INTEGRATOR`` / ``DEFAULT_DT``) always runs as a
candidate; the study reports the fastest accurate setting and whether it is the default.
``--resume`` reuses the runs already in ``--out`` (same N, v_d, seeds, time limit).

Output: tables, JSON (``--out``) and a figure (``--plot``): per layout, wall time per run vs the
relative error of each metric.

The module is split as every study is: :class:`Config` (the options, checked; defaults = the CLI's),
:func:`run_study` (the runs and their summaries; it writes nothing but the checkpoints it hands to
its ``checkpoint`` callback) returning a :class:`Result`, :func:`write` (JSON and figure) and the CLI
glue :func:`add_arguments` / :func:`run` (``run`` is :mod:`evacgym.cli`'s entry point, so the study
function is ``run_study``).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..._checks import integer, real
from .argtypes import bounded_float, bounded_floats, bounded_int

METRICS = ("flow", "mean_inner_density", "mean_overlap", "p_block_exit")
METRIC_LABELS = {"flow": "J [p/s]", "mean_inner_density": "rho [p/m2]", "mean_overlap": "overlap [m]",
                 "p_block_exit": "P_exit"}
REFERENCE = {"integrator": "velocity_verlet", "dt": 1e-4, "cutoff": 1.0}
#: The issue's minimum list; the engine default is added when missing.
DEFAULT_CANDIDATES = "split:1e-3,split:2e-3,split:5e-3,split:1e-2,velocity_verlet:5e-4,velocity_verlet:2e-4"
DEFAULT_LAYOUTS = "none,one-door:4:6,two-door:4:8"
#: The equivalence bands: ``m=P%`` is ±P % of the reference mean, ``m=X`` ±X in the metric's units.
DEFAULT_BANDS = "flow=3%,mean_inner_density=0.1,mean_overlap=3%,p_block_exit=3%"
VERDICTS = ("equivalent", "different", "undecided")


def parse_bands(text: str) -> dict[str, tuple[str, float]]:
    """``"flow=3%,mean_inner_density=0.1"`` -> ``{metric: ("rel", 0.03) | ("abs", 0.1)}`` for every
    metric of :data:`METRICS` (those not given keep :data:`DEFAULT_BANDS`'s)."""
    out = dict(_DEFAULT_BANDS) if _DEFAULT_BANDS else {}
    for item in _names(text):
        if "=" not in item:
            raise argparse.ArgumentTypeError(f"band {item!r}: expected METRIC=P% or METRIC=VALUE")
        k, v = (x.strip() for x in item.split("=", 1))
        if k not in METRICS:
            raise argparse.ArgumentTypeError(f"band {item!r}: metric must be one of {', '.join(METRICS)}")
        rel = v.endswith("%")
        try:
            x = float(v[:-1] if rel else v)
        except ValueError:
            raise argparse.ArgumentTypeError(f"band {item!r}: {v!r} is not a number (or P%)") from None
        if not (math.isfinite(x) and x > 0):
            raise argparse.ArgumentTypeError(f"band {item!r}: must be > 0, got {v!r}")
        out[k] = ("rel", x / 100.0) if rel else ("abs", x)
    return out


_DEFAULT_BANDS: dict[str, tuple[str, float]] = {}


def _floats(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc
    if not vals:
        raise argparse.ArgumentTypeError("empty list")
    return vals


def _names(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def _number(text: str):
    try:
        v = int(text)
    except ValueError:
        v = float(text)
    return v


_DEFAULT_BANDS.update(parse_bands(DEFAULT_BANDS))


#: Keywords of :func:`evacgym.sfm.simulate` the study sets itself (not a candidate's ``key=value``).
_STUDY_SETS = {"scene", "seed", "params", "n_agents", "dt", "integrator", "time_limit", "measure", "reading",
               "record", "positions", "velocities", "stages", "progress"}


def candidate_keys() -> dict[str, str]:
    """The ``key=value`` extras a candidate may give: the numerical keywords of
    :func:`evacgym.sfm.simulate` the study does not set itself, name -> ``"int"``, ``"float"``,
    ``"bool"`` (``true``/``false``) or ``"str"`` (``cut``/``cutoff`` aside; ``routing``,
    ``initial_speed`` and ``wall_lookup`` are not numerics of a setting and stay out)."""
    from ...sfm import simulate_options

    out = {}
    for name, annotation in simulate_options().items():
        kinds = {k.strip() for k in str(annotation).split("|")}
        if name in _STUDY_SETS:
            continue
        if "float" in kinds:
            out[name] = "float"
        elif "int" in kinds:
            out[name] = "int"
        elif "bool" in kinds and name in _NUMERICS_FLAGS:
            out[name] = "bool"
        elif "str" in kinds and name in _NUMERICS_WORDS:
            out[name] = "str"
    return out


#: Non-numeric options of a numerical setting a candidate may give (evacgym.sfm.numerics.Numerics).
_NUMERICS_FLAGS = ("far_list",)
_NUMERICS_WORDS = ("social_exp",)


def _spec(s: dict) -> str:
    """A setting as ``--candidates`` writes it (``split:0.001:cut=0.5:skin=0.3``)."""
    cut = "" if s["cutoff"] == 1.0 else f":cut={s['cutoff']:g}"
    return f"{s['integrator']}:{s['dt']:g}{cut}" + "".join(f":{k}={v}" for k, v in sorted(s.get("extra", {}).items()))


def check_candidates(settings: list[dict]) -> None:
    """``ValueError`` (one line, naming the candidate) for a ``key=value`` extra that
    :func:`evacgym.sfm.simulate` does not take as a number (:func:`candidate_keys`), or an
    integer option given a fraction. Checked when the study starts, before any run."""
    allowed = candidate_keys()
    for s in settings:
        for k, v in s.get("extra", {}).items():
            if k not in allowed:
                raise ValueError(f"--candidates {_spec(s)}: unknown key {k!r}; allowed: cut, "
                                 f"{', '.join(sorted(allowed))}")
            kind = allowed[k]
            if kind == "int" and not (isinstance(v, int) and not isinstance(v, bool)):
                raise ValueError(f"--candidates {_spec(s)}: {k} must be an integer, got {v!r}")
            if kind == "float" and not (isinstance(v, (int, float)) and not isinstance(v, bool)):
                raise ValueError(f"--candidates {_spec(s)}: {k} must be a number, got {v!r}")
            if kind == "bool" and not isinstance(v, bool):
                raise ValueError(f"--candidates {_spec(s)}: {k} must be true or false, got {v!r}")
            if kind == "str" and not isinstance(v, str):
                raise ValueError(f"--candidates {_spec(s)}: {k} must be a word, got {v!r}")


def parse_candidates(text: str) -> list[dict]:
    """``"split:1e-3,velocity_verlet:2e-4:cut=0.5,split:1e-3:mts=2"`` -> settings.

    Each entry is ``integrator:dt`` [s] with optional ``cut=C`` (social cutoff [m], default 1) and
    further ``key=value`` pairs, passed to :func:`evacgym.sfm.simulate` as keyword arguments.
    """
    from ...sfm.integrate import INTEGRATORS

    out = []
    for item in _names(text):
        parts = item.split(":")
        if len(parts) < 2:
            raise argparse.ArgumentTypeError(f"candidate {item!r}: expected integrator:dt[:cut=C][:key=value]")
        integ = parts[0].strip()
        if integ not in INTEGRATORS:
            raise argparse.ArgumentTypeError(f"candidate {item!r}: integrator must be one of {INTEGRATORS}")
        dt = bounded_float(0.0, 0.05, lo_open=True)(parts[1])
        s = {"integrator": integ, "dt": dt, "cutoff": 1.0}
        extra = {}
        for kv in parts[2:]:
            if "=" not in kv:
                raise argparse.ArgumentTypeError(f"candidate {item!r}: {kv!r} is not key=value")
            k, v = (x.strip() for x in kv.split("=", 1))
            if k not in ("cut", "cutoff") and v.lower() in ("true", "false"):
                extra[k] = v.lower() == "true"
                continue
            try:
                val = _number(v)
            except ValueError as exc:
                if k not in ("cut", "cutoff") and v.isidentifier():  # a word (social_exp=inline)
                    extra[k] = v
                    continue
                raise argparse.ArgumentTypeError(f"candidate {item!r}: {k} must be a number, got {v!r}") from exc
            if k in ("cut", "cutoff"):
                s["cutoff"] = bounded_float(0.0, 20.0)(v)
                continue
            if not math.isfinite(val):
                raise argparse.ArgumentTypeError(f"candidate {item!r}: {k} must be a finite number, got {v!r}")
            extra[k] = val
        if extra:
            s["extra"] = extra
        k_ = round(0.5 / dt)
        if k_ < 1 or abs(k_ * dt - 0.5) > 1e-9:
            raise argparse.ArgumentTypeError(f"candidate {item!r}: dt must divide the 0.5 s sample interval")
        out.append(s)
    if not out:
        raise argparse.ArgumentTypeError("empty candidate list")
    return out


def parse_layouts(text: str) -> list[dict]:
    """``"none,one-door:4:6,obstacle:radius=0.3"`` -> ``[{"layout", "d", "w"[, "design"]}]``: scene specs
    of any registered family (:mod:`evacgym.runs.scenes`; d, w in agent diameters, ``None``: the
    family's default; ``design``: the family's other parameters, only when given). The paper's
    vestibules take both d and w or neither."""
    from ...runs.scenes import parse_scene_spec, split_design
    from ...sfm.families import family_names
    from ...sfm.paper_families import BARE_ROOM, ONE_DOOR, TWO_DOOR

    out = []
    for item in _names(text):
        name = item.split(":")[0].strip()
        if name not in family_names():
            raise argparse.ArgumentTypeError(f"layout {item!r}: must start with one of {family_names()}")
        try:
            fam, given = parse_scene_spec(item)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"layout {exc}") from None
        if fam == BARE_ROOM.name and len(item.split(":")) > 2:
            raise argparse.ArgumentTypeError(f"layout {item!r}: {BARE_ROOM.name} takes at most the exit width")
        if fam in (ONE_DOOR.name, TWO_DOOR.name) and set(given) not in (set(), {"d", "w"}):
            raise argparse.ArgumentTypeError(f"layout {item!r}: expected {fam}:d:w")
        d, w, design = split_design(given)
        lay = {"layout": fam, "d": d, "w": w}
        if design:
            lay["design"] = dict(design)
        out.append(lay)
    if not out:
        raise argparse.ArgumentTypeError("empty layout list")
    return out


def layout_key(lay: dict) -> str:
    """The layout's name in tables and the JSON: ``none w=4``, ``one-door d=4 w=6``, or the family
    and every parameter (``obstacle distance=2.5 offset=0 radius=0.3``)."""
    from ...sfm.paper_families import PAPER_FAMILIES, BARE_ROOM

    L = _layout(lay)
    if lay["layout"] == BARE_ROOM.name:
        return f"{BARE_ROOM.name} w={L.w:g}"
    if lay["layout"] in tuple(f.name for f in PAPER_FAMILIES):
        return f"{lay['layout']} d={L.d:g} w={L.w:g}"
    return " ".join([lay["layout"], *(f"{k}={v:g}" for k, v in L.design.items())])


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--candidates", type=parse_candidates, default=parse_candidates(DEFAULT_CANDIDATES),
                   help="settings compared with the reference, integrator:dt[:cut=C][:key=value] comma-separated "
                        f"(default {DEFAULT_CANDIDATES}; the engine default is always added)")
    p.add_argument("--layouts", type=parse_layouts, default=parse_layouts(DEFAULT_LAYOUTS),
                   help="layouts of the ensemble study, comma-separated scene specs FAMILY[:VALUE...][:NAME=VALUE...] "
                        f"of any registered family, e.g. obstacle:radius=0.3 (default {DEFAULT_LAYOUTS})")
    p.add_argument("--vd", type=bounded_float(0.0, 20.0, lo_open=True), default=6.0,
                   help="desired speed [m/s] (default 6)")
    p.add_argument("--n", type=bounded_int(2, 100000), default=200, help="agents (default 200)")
    p.add_argument("--seeds", type=bounded_int(1, 10000), default=30,
                   help="paired seeds per layout in the first round (default 30); undecided settings go on "
                        "in rounds of twice as many seeds up to --max-seeds")
    p.add_argument("--max-seeds", type=bounded_int(1, 10000), default=None,
                   help="most paired seeds per layout (default: --seeds, one round; the full study: 400); a setting "
                        "still undecided there stays undecided")
    p.add_argument("--first-seed", type=bounded_int(0, 10**8), default=0,
                   help="first seed of the paired seeds (default 0; e.g. 300 for seeds no earlier study used)")
    p.add_argument("--bands", type=parse_bands, default=parse_bands(DEFAULT_BANDS),
                   help=f"equivalence bands, METRIC=P%% (of the reference mean) or METRIC=VALUE (absolute), "
                        f"comma-separated; metrics {', '.join(METRICS)} (default {DEFAULT_BANDS.replace('%', '%%')})")
    p.add_argument("--tolerance", type=bounded_float(0.0, 1.0), default=0.02,
                   help="the old criterion, reported alongside: CI contains 0 or within this fraction of the "
                        "reference mean (default 0.02)")
    p.add_argument("--traj-layout", type=parse_layouts, default=parse_layouts("one-door:4:6"),
                   help="layout of the trajectory study, a scene spec (default one-door:4:6)")
    p.add_argument("--traj-dts", type=bounded_floats(0.0, 0.05, lo_open=True),
                   default=[1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3], help="steps of the trajectory study [s]")
    p.add_argument("--traj-ref-dt", type=bounded_float(0.0, 0.05, lo_open=True), default=1e-5,
                   help="trajectory reference step [s] (default 1e-5)")
    p.add_argument("--t-start", type=bounded_float(0.0, 1e4), default=5.0,
                   help="time of the trajectory start state [s]")
    p.add_argument("--horizon", type=bounded_float(0.0, 1e3, lo_open=True), default=1.0,
                   help="trajectory horizon [s], > 0 (default 1)")
    p.add_argument("--traj-seeds", type=bounded_int(0, 1000), default=3,
                   help="start states of the trajectory study (0: skip it)")
    p.add_argument("--time-limit", type=bounded_float(0.0, 1e5, lo_open=True), default=200.0,
                   help="simulated time limit per run [s] (default 200)")
    p.add_argument("--workers", type=bounded_int(1, 64), default=1,
                   help="processes (default 1: this process; the machine is shared); with --scheduler local, "
                        "the cluster's processes")
    p.add_argument("--scheduler", default=None,
                   help="run the ensemble on Dask: a scheduler address (tcp://host:port) or 'local' for a "
                        "LocalCluster of --workers processes")
    p.add_argument("--store", default=None,
                   help="run store of the ensemble (SQLite, one row per run; default: --out with _runs.sqlite); "
                        "a rerun simulates only the runs it lacks")
    p.add_argument("--skip-ensemble", action="store_true", help="only the trajectory study")
    p.add_argument("--reading", default=None,
                   help="run the whole study (reference included) under a reading of evacgym.sfm.readings")
    p.add_argument("--resume", action="store_true",
                   help="reuse the trajectory study already in --out (the ensemble always reuses --store)")
    p.add_argument("--out", default="results/accuracy.json", help="JSON output path")
    p.add_argument("--plot", default="results/accuracy.png", help="PNG output path ('' for none)")


# ----------------------------------------------------------------------------- workers
def _params(vd: float, cutoff: float):
    from ...sfm import SFMParams

    return SFMParams.paper(v_d=vd, social_cutoff=cutoff)


def _layout(args_d: dict):
    from ...sfm import make_layout

    return make_layout(args_d["layout"], args_d["d"], args_d["w"], **dict(args_d.get("design") or {}))


def _quiet():
    """Suppress the engine's AccuracyWarning: the study runs unvalidated settings on purpose."""
    from ...sfm.validation import AccuracyWarning

    warnings.simplefilter("ignore", AccuracyWarning)


_STARTS: dict = {}


def _start_state(cfg: dict, seed: int):
    """The reference run's state at ``t_start`` (positions, velocities, stage, ids)."""
    from ...sfm import Simulation

    key = (json.dumps(cfg, sort_keys=True), seed)
    if key not in _STARTS:  # cached per process: every setting starts from the same state
        sim = Simulation(_layout(cfg), _params(cfg["vd"], REFERENCE["cutoff"]), seed=seed, n_agents=cfg["n"],
                         dt=REFERENCE["dt"], integrator=REFERENCE["integrator"])
        sim.step(int(round(cfg["t_start"] / REFERENCE["dt"])))
        _STARTS[key] = sim
    return _STARTS[key]


def _trajectory_run(task: tuple) -> dict:
    cfg, setting, seed = task
    from ...sfm import Simulation, SimulationError

    _quiet()
    start = _start_state(cfg, seed)
    a = start.active()
    keep = a["stage"] < start.n_stages  # agents still inside
    pos = np.column_stack([a["x"][keep], a["y"][keep]])
    vel = np.column_stack([a["vx"][keep], a["vy"][keep]])
    ids = a["id"][keep]
    # the vestibule agents stay in their stage
    sim = Simulation(_layout(cfg), _params(cfg["vd"], setting["cutoff"]), positions=pos, velocities=vel,
                     stages=a["stage"][keep], dt=setting["dt"], integrator=setting["integrator"])
    steps = int(round(cfg["horizon"] / setting["dt"]))
    t0 = time.perf_counter()
    try:
        sim.step(steps)
    except SimulationError as exc:
        return {"seed": seed, "failed": exc.kind, "wall_s": time.perf_counter() - t0}
    wall = time.perf_counter() - t0
    b = sim.active()
    return {"seed": seed, "failed": None, "wall_s": wall, "ids": ids[b["id"]].tolist(),
            "x": b["x"].tolist(), "y": b["y"].tolist(), "n_start": int(keep.sum())}


def _map(fn, tasks, workers):
    if workers <= 1:
        return [fn(t) for t in tasks]
    import multiprocessing as mp

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("fork")) as ex:
        return list(ex.map(fn, tasks))


# ----------------------------------------------------------------------------- statistics
def _ci(values: np.ndarray) -> tuple[float, float]:
    """Mean and 95 % confidence half-width (Student t)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return math.nan, math.nan
    if len(v) == 1:
        return float(v[0]), math.inf
    from math import sqrt

    from ...runs.stats import t975

    t = t975(len(v) - 1)
    return float(v.mean()), float(t * v.std(ddof=1) / sqrt(len(v)))


def _key(s: dict) -> str:
    extra = "".join(f"|{k}={v:g}" if isinstance(v, (int, float)) else f"|{k}={v}"
                    for k, v in sorted(s.get("extra", {}).items()))
    return f"{s['integrator']}|dt={s['dt']:g}|cut={s['cutoff']:g}{extra}"


def _canonical(s: dict) -> dict:
    """``s`` without the extras that only restate the engine's default for its integrator and step
    (``far_every=4``, ``far_list=true``, ``social_exp=inline`` on split since engine 0.3.0), so that
    two spellings of one setting are one candidate, run once."""
    from ...sfm.numerics import NUMERICS_FIELDS, Numerics

    extra = dict(s.get("extra") or {})
    base = Numerics(integrator=s["integrator"], dt=s["dt"])
    keep = {k: v for k, v in extra.items()
            if k not in NUMERICS_FIELDS or v != (base.mts if k == "far_every" else getattr(base, k))}
    out = {k: v for k, v in s.items() if k != "extra"}
    if keep:
        out["extra"] = keep
    return out


def _label(s: dict) -> str:
    name = {"velocity_verlet": "VV"}.get(s["integrator"], s["integrator"])
    extra = "".join(f" {k}={v}" for k, v in sorted(s.get("extra", {}).items()))
    cut = "" if s["cutoff"] == 1.0 else f" cut {s['cutoff']:g}"
    return f"{name} {s['dt']:g}{cut}{extra}"


def metric_accurate(diff: float, half: float, ref_mean: float, tolerance: float) -> bool:
    """The paired difference ``diff ± half`` is accurate when its CI contains 0 or lies within
    ``tolerance · |ref_mean|`` of 0 (both ends); an infinite CI (one pair) is not accurate."""
    if not (math.isfinite(diff) and math.isfinite(half)):
        return False
    if diff - half <= 0.0 <= diff + half:
        return True
    return abs(diff) + half <= tolerance * abs(ref_mean)


def equivalence(diff: float, half: float, band: float) -> str:
    """The equivalence verdict of a paired difference ``diff ± half`` (95 % CI) against ``±band``:

    * ``"equivalent"``: the whole CI lies inside the band (``|diff| + half <= band``; a two
      one-sided tests procedure at 2.5 % each side);
    * ``"different"``: the whole CI lies outside it (``diff - half > band`` or ``diff + half < -band``):
      shown to differ by more than the band, so more seeds cannot make it equivalent;
    * ``"undecided"`` otherwise (the CI straddles an edge of the band), and for a non-finite
      difference or CI (one pair) or band.
    """
    if not (math.isfinite(diff) and math.isfinite(half) and math.isfinite(band)) or band < 0:
        return "undecided"
    if abs(diff) + half <= band:
        return "equivalent"
    if diff - half > band or diff + half < -band:
        return "different"
    return "undecided"


def band_of(metric: str, ref_mean: float, bands: dict[str, tuple[str, float]] | None = None) -> float:
    """Half-width of the equivalence band of ``metric`` [its units]: a fraction of ``|ref_mean|``
    (``("rel", f)``) or an absolute value (``("abs", x)``), per ``bands`` (default :data:`DEFAULT_BANDS`)."""
    kind, x = (bands or _DEFAULT_BANDS)[metric]
    return x * abs(ref_mean) if kind == "rel" else x


def seeds_needed(n: int, diff: float, half: float, band: float) -> float:
    """Seeds for which a CI of the same paired spread would fit inside the band (``n`` scaled by
    ``(half / (band - |diff|))²``), ``inf`` when ``|diff|`` reaches the band; a rough planning number."""
    if not (math.isfinite(diff) and math.isfinite(half)) or n < 2 or band <= abs(diff):
        return math.inf
    return float(math.ceil(n * (half / (band - abs(diff))) ** 2))


def summarise_ensemble(settings: list[dict], runs: dict[str, list[dict]], ref_key: str,
                       tolerance: float = 0.02, metrics: tuple[str, ...] = METRICS,
                       bands: dict[str, tuple[str, float]] | None = None) -> list[dict]:
    """Per setting: failures, work, wall time, ``max_step_m`` and, per metric, the paired
    difference to the reference ± 95 % CI with its equivalence band and ``verdict``
    (:func:`equivalence`); the setting's ``verdict``: ``"different"`` if a run failed or a metric
    is different, ``"equivalent"`` if every metric is, else ``"undecided"`` (``undecided_on``,
    ``different_on`` name the metrics). The old criterion is kept alongside: ``accurate`` (no
    failure and every metric accurate, :func:`metric_accurate` at ``tolerance``) and ``fails_on``."""
    ref = {r["seed"]: r for r in runs[ref_key]}
    rows = []
    for s in settings:
        key = _key(s)
        rs = runs[key]
        ok = [r for r in rs if r["failed"] is None]
        steps = [r["max_step_m"] for r in ok if r.get("max_step_m") is not None]
        row = {**s, "key": key, "label": _label(s), "runs": len(rs), "failures": len(rs) - len(ok),
               "failure_kinds": sorted({r["failed"] for r in rs if r["failed"]}),
               "wall_s_mean": float(np.mean([r["wall_s"] for r in rs])) if rs else math.nan,
               "wall_s_per_run_ok": float(np.mean([r["wall_s"] for r in ok])) if ok else math.nan,
               "agent_steps_per_run": float(np.mean([r["agent_steps"] for r in ok])) if ok else math.nan,
               "max_step_m": float(np.max(steps)) if steps else math.nan,
               "max_step_m_median": float(np.median(steps)) if steps else math.nan}
        accurate = bool(ok) and row["failures"] == 0
        fails_on = [] if accurate else ["failures"]
        undecided_on, different_on = [], ([] if accurate else ["failures"])
        for m in metrics:
            if all(r.get(m) is None for r in runs[ref_key]):
                row[m] = None  # not defined in this layout (inner density without a vestibule)
                continue
            pairs = [(r[m], ref[r["seed"]][m]) for r in ok if r["seed"] in ref and ref[r["seed"]]["failed"] is None
                     and ref[r["seed"]].get(m) is not None and r.get(m) is not None]
            mine = np.array([a for a, _ in pairs], dtype=float)
            ref_vals = np.array([b for _, b in pairs], dtype=float)
            mean, half = _ci(np.array([r[m] for r in ok if r.get(m) is not None], dtype=float))
            dmean, dhalf = _ci(mine - ref_vals) if len(mine) else (math.nan, math.nan)
            rmean, rhalf = _ci(np.array([r[m] for r in runs[ref_key] if r["failed"] is None and r.get(m) is not None]))
            # the reference is accurate by definition (even on one seed, whose CI is infinite)
            good = key == ref_key or metric_accurate(dmean, dhalf, rmean, tolerance)
            if not good:
                accurate = False
                fails_on.append(m)
            band = band_of(m, rmean, bands)
            verdict = "equivalent" if key == ref_key else equivalence(dmean, dhalf, band)
            {"undecided": undecided_on, "different": different_on}.get(verdict, []).append(m)
            row[m] = {"mean": mean, "ci95": half, "paired_diff": dmean, "paired_diff_ci95": dhalf,
                      "rel_diff": dmean / rmean if rmean else math.nan,
                      "rel_diff_ci95": dhalf / abs(rmean) if rmean else math.nan,
                      "accurate": good, "inside_ref_ci": bool(np.isfinite(mean) and abs(mean - rmean) <= rhalf),
                      "ref_mean": rmean, "ref_ci95": rhalf, "band": band, "verdict": verdict, "pairs": len(mine),
                      "seeds_needed": 0.0 if verdict != "undecided" else seeds_needed(len(mine), dmean, dhalf, band)}
        row["accurate"] = accurate
        row["fails_on"] = fails_on
        row["different_on"] = different_on
        row["undecided_on"] = undecided_on
        row["verdict"] = ("equivalent" if key == ref_key else "different" if different_on or not ok
                          else "undecided" if undecided_on else "equivalent")
        rows.append(row)
    return rows


def summarise_trajectories(settings: list[dict], runs: dict[str, list[dict]], ref_key: str) -> list[dict]:
    ref = {r["seed"]: r for r in runs[ref_key]}
    rows = []
    for s in settings:
        key = _key(s)
        errs, walls, fails = [], [], 0
        for r in runs[key]:
            walls.append(r["wall_s"])
            if r["failed"]:
                fails += 1
                continue
            q = ref.get(r["seed"])
            if q is None or q["failed"]:
                continue
            a = {i: (x, y) for i, x, y in zip(r["ids"], r["x"], r["y"])}
            b = {i: (x, y) for i, x, y in zip(q["ids"], q["x"], q["y"])}
            common = sorted(set(a) & set(b))
            if common:
                d = np.array([np.hypot(a[i][0] - b[i][0], a[i][1] - b[i][1]) for i in common])
                errs.append(float(np.sqrt(np.mean(d * d))))
        rows.append({**s, "key": key, "rms_position_error_m": float(np.mean(errs)) if errs else math.nan,
                     "failures": fails, "wall_s": float(np.mean(walls)) if walls else math.nan})
    return rows


def overall(settings: list[dict], per_layout: dict[str, list[dict]]) -> list[dict]:
    """Per setting over all layouts: ``verdict`` (``"equivalent"`` in every layout, ``"different"``
    in any, else ``"undecided"``; ``verdict_in`` per layout), accurate everywhere (the old criterion),
    failing layouts, mean wall time per run and
    agent-steps per run (averaged over layouts), largest ``max_step_m``."""
    out = []
    for s in settings:
        k = _key(s)
        rows = [next(r for r in rs if r["key"] == k) for rs in per_layout.values() if any(r["key"] == k for r in rs)]
        walls = [r["wall_s_per_run_ok"] for r in rows]
        verdicts = [r["verdict"] for r in rows]
        verdict = ("different" if "different" in verdicts else
                   "equivalent" if rows and len(rows) == len(per_layout) and set(verdicts) == {"equivalent"}
                   else "undecided")
        out.append({**s, "key": k, "label": _label(s), "layouts": len(rows), "verdict": verdict,
                    "verdict_in": {lk: next(r for r in rs if r["key"] == k)["verdict"] for lk, rs in per_layout.items()
                                   if any(r["key"] == k for r in rs)},
                    "accurate": bool(rows) and len(rows) == len(per_layout) and all(r["accurate"] for r in rows),
                    "fails_in": {lk: next(r for r in rs if r["key"] == k)["fails_on"] for lk, rs in per_layout.items()
                                 if any(r["key"] == k and not r["accurate"] for r in rs)},
                    "wall_s_per_run": float(np.mean(walls)) if walls and all(np.isfinite(walls)) else math.nan,
                    "agent_steps_per_run": float(np.mean([r["agent_steps_per_run"] for r in rows])) if rows else math.nan,
                    "max_step_m": float(np.nanmax([r["max_step_m"] for r in rows])) if rows else math.nan})
    return out


# ----------------------------------------------------------------------------- output
def _atomic_json(path: str, data: dict) -> None:
    from ..._fileio import atomic_write_json

    def clean(o):
        if isinstance(o, float) and not math.isfinite(o):
            return None
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        return o
    atomic_write_json(path, clean(data))


def _plot(path: str, per_layout: dict[str, list[dict]], tolerance: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lays = list(per_layout)
    fig, axes = plt.subplots(len(lays), len(METRICS), figsize=(3.6 * len(METRICS), 3.0 * len(lays)), squeeze=False)
    colours = {"velocity_verlet": "tab:blue", "split": "tab:orange"}
    for i, lk in enumerate(lays):
        rows = [r for r in per_layout[lk] if r["key"] != _key(REFERENCE)]
        ref_row = next((r for r in per_layout[lk] if r["key"] == _key(REFERENCE)), None)
        for j, m in enumerate(METRICS):
            ax = axes[i, j]
            if ref_row is None or ref_row.get(m) is None:
                ax.set_axis_off()
                ax.set_title(f"{lk}: {METRIC_LABELS[m]} (n/a)", fontsize=8)
                continue
            for r in rows:
                d = r.get(m)
                x = r["wall_s_per_run_ok"]
                if not isinstance(d, dict) or not np.isfinite(x):
                    continue
                y = abs(d["rel_diff"]) if np.isfinite(d["rel_diff"]) else math.nan
                e = d["rel_diff_ci95"] if np.isfinite(d.get("rel_diff_ci95") or math.nan) else 0.0
                mk = {"equivalent": "o", "different": "x"}.get(d.get("verdict"), "^")
                ax.errorbar([x], [max(y, 1e-4)], yerr=[[min(e, max(y, 1e-4) - 1e-4)], [e]], fmt=mk,
                            color=colours.get(r["integrator"], "k"), ms=5, capsize=2, lw=0.8)
                ax.annotate(r["label"], (x, max(y, 1e-4)), fontsize=6, xytext=(3, 3), textcoords="offset points")
            ax.axhline(tolerance, color="grey", ls="--", lw=0.7)
            ax.axvline(ref_row["wall_s_per_run_ok"], color="grey", ls=":", lw=0.7)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("wall time per run [s]", fontsize=8)
            ax.set_ylabel(f"|Δ| / ref (± 95 % CI)", fontsize=8)
            ax.set_title(f"{lk}: {METRIC_LABELS[m]}", fontsize=8)
            ax.tick_params(labelsize=7)
    fig.suptitle(f"work–precision vs VV 1e-4 (dotted: its wall time; dashed: {tolerance:.0%}; o equivalent on "
                 "that metric, x different, ^ undecided; blue VV, orange split)", fontsize=9)
    fig.tight_layout()
    from ..._fileio import atomic_savefig

    atomic_savefig(fig, path, dpi=100)


def _fmt(v, spec=".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def _cell(d) -> str:
    if not isinstance(d, dict):
        return "n/a"
    mark = {"different": "*", "undecided": "?"}.get(d.get("verdict", "equivalent"), "")
    return f"{_fmt(d['paired_diff'], '+.3g')}±{_fmt(d['paired_diff_ci95'], '.2g')}{mark}"


def _verdict_text(r: dict) -> str:
    names = {"flow": "J", "mean_inner_density": "ρ", "mean_overlap": "overlap", "p_block_exit": "P_exit"}
    v = r.get("verdict", "equivalent" if r["accurate"] else "different")
    on = r.get("different_on") if v == "different" else r.get("undecided_on") if v == "undecided" else []
    return v + (f" ({', '.join(names.get(f, f) for f in on)})" if on else "")


def layout_table_lines(lk: str, rows: list[dict]) -> list[str]:
    """The plain-text table of one layout's summary rows (reference first)."""
    ref = rows[0]
    lines = [f"\n{lk}: reference {ref['label']}: " + ", ".join(
        f"{METRIC_LABELS[m]} {_fmt(ref[m]['ref_mean'])}±{_fmt(ref[m]['ref_ci95'], '.2g')}"
        for m in METRICS if isinstance(ref.get(m), dict)),
        f"{'setting':<16}{'seeds':>6}{'fail':>5}{'wall/run':>9}{'Mag-st':>8}{'max step':>9}  "
        + "".join(f"{'Δ' + METRIC_LABELS[m]:>22}" for m in METRICS) + "  verdict"]
    for r in rows:
        lines.append(f"{r['label']:<16}{r['runs']:>6}{r['failures']:>5}{_fmt(r['wall_s_per_run_ok']):>9}"
                     f"{_fmt(r['agent_steps_per_run'] / 1e6):>8}{_fmt(r['max_step_m']):>9}  "
                     + "".join(f"{_cell(r.get(m)):>22}" for m in METRICS) + f"  {_verdict_text(r)}")
    return lines


def print_layout_table(lk: str, rows: list[dict]) -> None:
    for line in layout_table_lines(lk, rows):
        print(line, flush=True)


def markdown_tables(data: dict) -> str:
    """The study's tables (per layout, then overall) in Markdown, from its JSON (``--out``)."""
    def cell(d, spec):
        if not isinstance(d, dict):
            return "n/a"
        t = f"{_fmt(d['paired_diff'], spec)} ± {_fmt(d['paired_diff_ci95'], spec.lstrip('+'))}"
        rel = d.get("rel_diff")
        t += f" ({_fmt(100 * rel, '+.1f')} %)" if rel is not None and math.isfinite(rel) else ""
        return t if d.get("verdict", "equivalent" if d["accurate"] else "different") == "equivalent" else f"**{t}**"
    specs = {"flow": "+.2f", "mean_inner_density": "+.3f", "mean_overlap": "+.4f", "p_block_exit": "+.3f"}
    lines = []
    for lk, rows in data.get("ensemble", {}).items():
        ref = rows[0]
        refs = ", ".join(f"{METRIC_LABELS[m]} = {_fmt(ref[m]['ref_mean'], '.4g')} ± {_fmt(ref[m]['ref_ci95'], '.2g')}"
                         for m in METRICS if isinstance(ref.get(m), dict))
        lines += [f"**{lk}** (reference VV 1e-4: {refs}; {_fmt(ref['wall_s_per_run_ok'], '.3g')} s and "
                  f"{_fmt(ref['agent_steps_per_run'] / 1e6, '.3g')} M agent-steps per run)", "",
                  "| setting | seeds | fail | wall/run [s] | M agent-steps | max step [m] | ΔJ [p/s] | Δρ [p/m²] "
                  "| Δoverlap [m] | ΔP_exit | verdict |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows[1:]:
            verdict = _verdict_text(r)
            lines.append(f"| {r['label']} | {r['runs']} | {r['failures']} | {_fmt(r['wall_s_per_run_ok'], '.3g')} | "
                         f"{_fmt(r['agent_steps_per_run'] / 1e6, '.3g')} | {_fmt(r['max_step_m'], '.2g')} | "
                         + " | ".join(cell(r.get(m), specs[m]) for m in METRICS) + f" | {verdict} |")
        lines.append("")
    tot = data.get("overall") or []
    if tot:
        ref_wall = tot[0]["wall_s_per_run"]
        lines += ["| setting | wall/run [s] (mean of layouts) | speed-up | M agent-steps | max step [m] | step check "
                  "| verdict over every layout |", "|---|---|---|---|---|---|---|"]
        for r in tot:
            sp = ref_wall / r["wall_s_per_run"] if r["wall_s_per_run"] else math.nan
            lines.append(f"| {r['label']} | {_fmt(r['wall_s_per_run'], '.3g')} | {_fmt(sp, '.3g')}× | "
                         f"{_fmt(r['agent_steps_per_run'] / 1e6, '.3g')} | {_fmt(r['max_step_m'], '.2g')} | "
                         f"{'yes' if r.get('step_check') else 'no'} | "
                         f"{r.get('verdict', 'equivalent' if r['accurate'] else 'different')} |")
    return "\n".join(lines)


def preflight(settings: list[dict], layouts: list[dict], base: dict) -> None:
    """Check every setting's engine options in every layout with the engine's own input checks (one
    step of two agents each), so a bad ``key=value`` fails before the study, not after hours."""
    from ...sfm import SimulationError, simulate

    _quiet()
    for lay in layouts:
        for st in settings:
            try:
                simulate(_layout(lay), seed=0, params=_params(base["vd"], st["cutoff"]), n_agents=2, dt=st["dt"],
                         integrator=st["integrator"], time_limit=st["dt"], measure=(),
                         **({"reading": base["reading"]} if base.get("reading") else {}), **st.get("extra", {}))
            except SimulationError:
                pass  # a physical outcome, reported by the study
            except (ValueError, TypeError) as exc:
                raise ValueError(f"--candidates {_spec(st)} in {layout_key(lay)}: {exc}") from None


# ----------------------------------------------------------------------------- the study
def _default_candidates() -> tuple[dict, ...]:
    return tuple(parse_candidates(DEFAULT_CANDIDATES))


def _default_layouts() -> tuple[dict, ...]:
    return tuple(parse_layouts(DEFAULT_LAYOUTS))


def _default_traj_layout() -> dict:
    return parse_layouts("one-door:4:6")[0]


@dataclass(frozen=True)
class Config:
    """One ``evacgym accuracy`` invocation (defaults = the CLI's; see the module docstring).

    ``candidates`` and ``layouts`` are parsed settings (:func:`parse_candidates`,
    :func:`parse_layouts`); ``vd`` [m/s], ``n`` agents, ``seeds`` paired seeds per layout,
    ``tolerance`` a fraction of the reference mean; the trajectory study starts ``traj_seeds``
    states of ``traj_layout`` at ``t_start`` [s] and integrates ``horizon`` [s] at each of
    ``traj_dts`` [s] against velocity Verlet at ``traj_ref_dt`` [s]; ``time_limit`` [s] per run;
    ``workers`` processes; ``out`` the JSON, ``plot`` the PNG (``None``: no figure).
    """

    candidates: tuple[dict, ...] = field(default_factory=_default_candidates)
    layouts: tuple[dict, ...] = field(default_factory=_default_layouts)
    vd: float = 6.0
    n: int = 200
    seeds: int = 30
    tolerance: float = 0.02
    max_seeds: int | None = None
    first_seed: int = 0
    bands: dict = field(default_factory=lambda: dict(_DEFAULT_BANDS))
    scheduler: str | None = None
    store: Path | None = None
    traj_layout: dict = field(default_factory=_default_traj_layout)
    traj_dts: tuple[float, ...] = (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3)
    traj_ref_dt: float = 1e-5
    t_start: float = 5.0
    horizon: float = 1.0
    traj_seeds: int = 3
    time_limit: float = 200.0
    workers: int = 1
    skip_ensemble: bool = False
    reading: str | None = None
    resume: bool = False
    out: Path = Path("results/accuracy.json")
    plot: Path | None = Path("results/accuracy.png")

    def __post_init__(self) -> None:
        set_ = functools.partial(object.__setattr__, self)
        set_("candidates", tuple(self.candidates))
        set_("layouts", tuple(self.layouts))
        set_("traj_dts", tuple(self.traj_dts))
        if not self.candidates:
            raise ValueError("--candidates: empty candidate list")
        if not self.layouts:
            raise ValueError("--layouts: empty layout list")
        if not self.traj_dts:
            raise ValueError("--traj-dts: empty list")
        real("--vd", self.vd, 0.0, 20.0, low_open=True, unit="m/s")
        integer("--n", self.n, 2, 100000)
        integer("--seeds", self.seeds, 1, 10000)
        if self.max_seeds is None:
            set_("max_seeds", self.seeds)
        integer("--max-seeds", self.max_seeds, 1, 10000)
        if self.max_seeds < self.seeds:
            raise ValueError(f"--max-seeds must be >= --seeds ({self.seeds}), got {self.max_seeds}")
        integer("--first-seed", self.first_seed, 0, 10**8)
        real("--tolerance", self.tolerance, 0.0, 1.0)
        if set(self.bands) != set(METRICS):
            raise ValueError(f"--bands must give every metric of {', '.join(METRICS)}, got {sorted(self.bands)}")
        for m, (kind, x) in self.bands.items():
            if kind not in ("rel", "abs"):
                raise ValueError(f"--bands {m}: kind must be 'rel' or 'abs', got {kind!r}")
            real(f"--bands {m}", x, 0.0, math.inf, low_open=True)
        if self.scheduler is not None and not str(self.scheduler).strip():
            raise ValueError("--scheduler: give a scheduler address (tcp://host:port) or 'local'")
        for dt in self.traj_dts:
            real("--traj-dts", dt, 0.0, 0.05, low_open=True, unit="s")
        real("--traj-ref-dt", self.traj_ref_dt, 0.0, 0.05, low_open=True, unit="s")
        real("--t-start", self.t_start, 0.0, 1e4, unit="s")
        real("--horizon", self.horizon, 0.0, 1e3, low_open=True, unit="s")
        integer("--traj-seeds", self.traj_seeds, 0, 1000)
        real("--time-limit", self.time_limit, 0.0, 1e5, low_open=True, unit="s")
        integer("--workers", self.workers, 1, 64)
        if self.reading is not None:
            from ...sfm.readings import get_reading

            get_reading(self.reading)  # an unknown reading fails before any run
        if str(self.out) == "":
            raise ValueError("--out must name a file, got ''")
        set_("out", Path(self.out))
        set_("plot", Path(self.plot) if self.plot else None)
        if self.store is None or str(self.store) == "":
            set_("store", self.out.with_name(self.out.stem + "_runs.sqlite"))
        set_("store", Path(self.store))
        if self.store.resolve() == self.out.resolve():
            raise ValueError(f"--store must differ from --out, got {str(self.store)!r} for both")
        check_candidates(self.settings)

    @property
    def default(self) -> dict:
        """The engine's default setting (always a candidate)."""
        from ...sfm import DEFAULT_DT, DEFAULT_INTEGRATOR

        return {"integrator": DEFAULT_INTEGRATOR, "dt": DEFAULT_DT, "cutoff": 1.0}

    @property
    def unique_candidates(self) -> list[dict]:
        """The candidates without the reference and duplicates, the engine default first if missing."""
        candidates = [c for c in map(_canonical, self.candidates) if _key(c) != _key(REFERENCE)]
        default = self.default
        if _key(default) not in {_key(c) for c in candidates} and _key(default) != _key(REFERENCE):
            candidates.insert(0, default)
        seen, uniq = set(), []
        for c in candidates:
            if _key(c) not in seen:
                seen.add(_key(c))
                uniq.append(c)
        return uniq

    @property
    def settings(self) -> list[dict]:
        """The reference, then :attr:`unique_candidates`."""
        return [dict(REFERENCE)] + self.unique_candidates

    @property
    def base(self) -> dict:
        """What every run shares (and ``--resume`` compares): v_d, N, time limit, reading."""
        base = {"vd": self.vd, "n": self.n, "time_limit": self.time_limit}
        if self.reading is not None:
            base["reading"] = self.reading
        return base

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "Config":
        """The config of parsed ``evacgym accuracy`` arguments; one-line ``ValueError`` naming the flag."""
        return cls(candidates=tuple(args.candidates), layouts=tuple(args.layouts), vd=args.vd, n=args.n,
                   seeds=args.seeds, tolerance=args.tolerance, max_seeds=args.max_seeds, first_seed=args.first_seed,
                   bands=dict(args.bands), scheduler=args.scheduler,
                   store=Path(args.store) if args.store else None, traj_layout=args.traj_layout[0],
                   traj_dts=tuple(args.traj_dts), traj_ref_dt=args.traj_ref_dt, t_start=args.t_start,
                   horizon=args.horizon, traj_seeds=args.traj_seeds, time_limit=args.time_limit,
                   workers=args.workers, skip_ensemble=bool(args.skip_ensemble), reading=args.reading,
                   resume=bool(args.resume), out=Path(args.out), plot=Path(args.plot) if args.plot else None)


@dataclass
class Result:
    """The study's JSON content (``data``: config, runs, summaries, the fastest accurate setting,
    the trajectory study) and the per-layout summaries the figure shows (``per_layout``; empty
    without an ensemble). ``stopped`` is true when no seed was complete in every setting and layout
    (the study then stops before the trajectory part)."""

    data: dict
    per_layout: dict[str, list[dict]] = field(default_factory=dict)
    stopped: bool = False


def _load_previous(config: Config, log: Callable[[str], None]) -> dict:
    """The JSON of an earlier run to resume (empty when ``--resume`` is off, the file is missing or
    its configuration differs)."""
    path = str(config.out)
    if not (config.resume and os.path.exists(path)):
        return {}
    try:
        with open(path) as f:
            previous = json.load(f)
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"--resume: cannot read {path}: {exc}") from None
    if not isinstance(previous, dict):
        raise ValueError(f"--resume: {path} is not an accuracy study's JSON")
    pc = previous.get("config", {})
    if any(pc.get(k) != v for k, v in config.base.items()):
        log(f"--resume: {path} has another configuration ({pc}); nothing reused")
        return {}
    return previous


def _task(config: Config, lay: dict, st: dict, seed: int):
    """The sweep task of one ensemble run (``evacgym.runs.sweep.Task``): the layout's family and
    parameters, N, v_d, seed, dt, time limit, and the setting's integrator, cutoff, extras and the
    study's reading as engine options (canonical, so the key is the same on every executor)."""
    from ...runs.sweep import Task, check_options

    L = _layout(lay)
    opts = {"integrator": st["integrator"], "social_cutoff": float(st["cutoff"]), **st.get("extra", {})}
    if config.reading is not None:
        opts["reading"] = config.reading
    design = {k: float(v) for k, v in L.design.items() if k not in ("d", "w")}
    return Task(layout=lay["layout"], d=L.design.get("d"), w=L.design.get("w"), v_d=float(config.vd),
                n_agents=int(config.n), seed=int(seed), dt=float(st["dt"]), time_limit=float(config.time_limit),
                options=tuple(sorted(check_options(opts).items())), design=tuple(sorted(design.items())))


def _run_of(row: dict) -> dict:
    """A store row as the study's run record (``seed``, ``failed``, ``wall_s``, work, metrics)."""
    failed = None
    if row["status"] != "ok":
        v = str(row.get("validation") or "")
        failed = v[len("error: "):] if v.startswith("error: ") else "error"
    elif not row["finished"]:
        failed = "time_limit"
    out = {"seed": int(row["seed"]), "failed": failed, "wall_s": row.get("wall_time_s") or 0.0,
           "agent_steps": row.get("agent_steps"), "max_step_m": row.get("max_step_m")}
    if failed is not None and row["status"] != "ok":
        out["message"] = row.get("error")
    for m in METRICS:
        out[m] = row.get(m)
    return out


def _executor(config: Config, executor: Any):
    """The executor of the ensemble runs: ``executor`` if given; Dask for ``--scheduler``; this
    process for ``--workers 1``; else ``--workers`` local processes."""
    from ...runs.executors import DaskExecutor, LocalExecutor, SerialExecutor

    if executor is not None:
        return executor
    if config.scheduler:
        return DaskExecutor(config.scheduler, workers=config.workers)
    return SerialExecutor() if config.workers <= 1 else LocalExecutor(config.workers)


def _ensemble(config: Config, settings: list[dict], out: dict, checkpoint: Callable[[dict], None],
              log: Callable[[str], None], executor: Any = None) -> dict[str, list[dict]] | None:
    """(a) The ensembles, in rounds of paired seeds: ``config.seeds`` first, then doubling up to
    ``config.max_seeds``. After each round every (layout, candidate) pair gets its equivalence
    verdict on the seeds it has; a decided pair stops (a candidate *different* in one layout stops
    everywhere: it is not equivalent overall), the undecided ones and the reference go on with the
    next round's seeds. Every run is a row of the study's :class:`~evacgym.runs.store.ResultStore`
    (``config.store``: one SQLite transaction per run), so a stopped study loses at most the runs in
    flight and a rerun simulates only what is missing (the rounds replay from the stored rows, so
    the verdicts are the same). Fills ``out``; returns the per-layout summaries, or ``None`` when
    the first round has no complete pair."""
    from ...runs.store import ResultStore
    from ...runs.sweep import run_sweep

    layouts = list(config.layouts)
    lkeys = [layout_key(lay) for lay in layouts]
    ref_key = _key(REFERENCE)
    seed_list = list(range(config.first_seed, config.first_seed + config.max_seeds))
    # seeds each (layout, setting) pair is planned for; the reference follows the largest
    planned = {(lk, _key(st)): config.seeds for lk in lkeys for st in settings}
    active = {(lk, _key(st)) for lk in lkeys for st in settings if _key(st) != ref_key}
    by_key = {_key(st): st for st in settings}
    ex = _executor(config, executor)
    t0 = time.perf_counter()
    rounds: list[dict] = []
    out["rounds"] = rounds
    per_layout: dict[str, list[dict]] = {}
    last = [time.perf_counter()]

    def progress(done: int, total: int) -> None:
        if time.perf_counter() - last[0] > 30 or done == total:
            last[0] = time.perf_counter()
            log(f"  {done}/{total} runs ({time.perf_counter() - t0:.0f} s, load {os.getloadavg()[0]:.1f})")

    with ResultStore(config.store, allow_mixed=True) as store:
        n = config.seeds
        while True:
            for lk in lkeys:
                planned[(lk, ref_key)] = max([planned[(lk, k)] for (l2, k) in planned if l2 == lk])
            tasks, where = [], {}
            for lay, lk in zip(layouts, lkeys):
                for st in settings:
                    for seed in seed_list[:planned[(lk, _key(st))]]:
                        t = _task(config, lay, st, seed)
                        tasks.append(t)
                        where[t.key] = (lk, _key(st))
            have = store.done_keys()
            todo = sum(1 for t in tasks if t.key not in have)
            log(f"round {len(rounds) + 1}: up to {n} paired seeds, {len(tasks)} runs, {todo} to simulate "
                f"({len(tasks) - todo} in {config.store})")
            rep = run_sweep(tasks, store, ex, progress=progress, desc="accuracy") if todo else None
            if rep is not None and rep.failed:
                raise RuntimeError(f"accuracy: {rep.failed} runs could not be run ({rep.failures[0][1][:200]}); "
                                   "rerun the same command to retry them")
            keys = set(where)
            runs: dict[str, dict[str, list]] = {lk: {} for lk in lkeys}
            for row in store.rows():
                if row["key"] in keys:
                    lk, k = where[row["key"]]
                    runs[lk].setdefault(k, []).append(_run_of(row))
            for lk in lkeys:
                for k in runs[lk]:
                    runs[lk][k].sort(key=lambda q: q["seed"])
            if any(not runs[lk].get(ref_key) for lk in lkeys):
                log("no reference run yet")
                return None
            per_layout = {lk: summarise_ensemble([by_key[k] for k in by_key if k in runs[lk]], runs[lk], ref_key,
                                                 config.tolerance, bands=config.bands) for lk in lkeys}
            decided = []
            for lk in lkeys:
                for r in per_layout[lk]:
                    if (lk, r["key"]) in active and r["verdict"] != "undecided":
                        decided.append((lk, r["key"], r["verdict"]))
            for lk, k, v in decided:
                active.discard((lk, k))
                if v == "different":  # not equivalent overall: no more seeds for it anywhere
                    active -= {(l2, k) for l2 in lkeys}
            rounds.append({"seeds": n, "runs": len(tasks), "simulated": rep.ran if rep else 0,
                           "decided": [f"{lk}: {_label(by_key[k])} {v}" for lk, k, v in decided],
                           "undecided": sorted(f"{lk}: {_label(by_key[k])}" for lk, k in active)})
            out["ensemble_runs"] = runs
            checkpoint(out)
            if not active or n >= config.max_seeds:
                break
            n = min(config.max_seeds, 2 * n)
            for pair in active:
                planned[pair] = n
    out["store"] = str(config.store)
    out["seeds_complete"] = min(planned[(lk, ref_key)] for lk in lkeys)
    out["ensemble"] = per_layout
    tot = overall(settings, per_layout)
    out["overall"] = tot
    log(f"\nensemble: up to {out['seeds_complete']} paired seeds per layout, v_d = {config.vd:g}, N = {config.n}"
        f"{', reading ' + config.reading if config.reading else ''}; paired difference to VV 1e-4 ± 95 % CI; "
        f"verdict: equivalent = the whole CI inside the band ({_bands_text(config.bands)}), different = the whole "
        "CI outside it (marked *), undecided (?) otherwise; Mag-st = million agent-steps per run; "
        "max step = largest one-step displacement [m]")
    for lk in lkeys:
        for line in layout_table_lines(lk, per_layout[lk]):
            log(line)
    ref_wall = tot[0]["wall_s_per_run"]
    log(f"\n{'setting':<16}{'wall/run':>9}{'speed-up':>9}{'max step':>9}  verdict over every layout")
    for r in tot:
        log(f"{r['label']:<16}{_fmt(r['wall_s_per_run']):>9}{_fmt(ref_wall / r['wall_s_per_run']):>9}"
            f"{_fmt(r['max_step_m']):>9}  {r['verdict']}"
            + ("" if r["verdict"] == "equivalent" else " " + json.dumps(r["verdict_in"])))
    # the default must also pass the engine's per-run step check (else its every run says validated: false)
    from ...sfm.validation import max_step_bound

    for r in tot:
        r["step_check"] = bool(r["max_step_m"] <= max_step_bound())
    default = config.default
    for crit, name in (("verdict", "equivalent"), ("accurate", "accurate")):
        good = [r for r in tot if (r[crit] == "equivalent" if crit == "verdict" else r[crit]) and r["step_check"]
                and np.isfinite(r["wall_s_per_run"])]
        if good:
            best = min(good, key=lambda r: r["wall_s_per_run"])
            out[f"fastest_{name}"] = {k: best[k] for k in ("integrator", "dt", "cutoff", "key", "wall_s_per_run",
                                                           "agent_steps_per_run", "max_step_m")}
            out[f"default_is_fastest_{name}"] = best["key"] == _key(default)
        else:
            out[f"fastest_{name}"] = None
            out[f"default_is_fastest_{name}"] = False
    best = out["fastest_equivalent"]
    if best:
        log(f"fastest equivalent setting: {_label(best)} ({_fmt(best['wall_s_per_run'])} s per run); engine default "
            f"{_label(default)} is {'the fastest equivalent' if out['default_is_fastest_equivalent'] else 'NOT the fastest equivalent'}")
    else:
        log("no candidate is shown equivalent in every layout")
    return per_layout


def _bands_text(bands: dict[str, tuple[str, float]]) -> str:
    return ", ".join(f"{METRIC_LABELS[m].split(' ')[0]} ±{100 * x:g} %" if kind == "rel" else
                     f"{METRIC_LABELS[m].split(' ')[0]} ±{x:g}" for m, (kind, x) in bands.items())


def _trajectories(config: Config, settings: list[dict], previous: dict, log: Callable[[str], None]) -> dict:
    """(b) The trajectory study: ``{"config": ..., "rows": [...]}`` (reused from ``previous`` when
    its configuration is the same)."""
    from ...runs.sweep import engine_version

    tcfg = {**config.traj_layout, **config.base, "t_start": config.t_start, "horizon": config.horizon,
            "engine_version": engine_version()}  # another engine's trajectories are not reused
    tref = {"integrator": "velocity_verlet", "dt": config.traj_ref_dt, "cutoff": REFERENCE["cutoff"]}
    pairs = sorted({(s["integrator"], s["cutoff"]) for s in settings if not s.get("extra")})
    tsettings = [tref] + [{"integrator": i, "dt": dt, "cutoff": c} for i, c in pairs for dt in config.traj_dts
                          if _key({"integrator": i, "dt": dt, "cutoff": c}) != _key(tref)]
    prev_t = previous.get("trajectory_study") or {}
    t0 = time.perf_counter()
    if prev_t.get("config") == {**tcfg, "seeds": config.traj_seeds} and prev_t.get("rows"):
        traj = prev_t["rows"]
        log(f"(b) trajectory study reused from {config.out}")
    else:
        tasks = [(tcfg, s, seed) for s in tsettings for seed in range(config.traj_seeds)]
        res = _map(_trajectory_run, tasks, config.workers)
        truns: dict[str, list] = {}
        for (_, s, _), r in zip(tasks, res):
            truns.setdefault(_key(s), []).append(r)
        traj = summarise_trajectories(tsettings[1:], truns, _key(tref))
    log(f"\n(b) trajectory error after {config.horizon:g} s from {config.traj_seeds} dense states at t = "
        f"{config.t_start:g} s ({layout_key(config.traj_layout)}) vs velocity Verlet dt = {config.traj_ref_dt:g} "
        f"({time.perf_counter() - t0:.0f} s)")
    log(f"{'integrator':<16}{'cutoff':>7}{'dt':>9}{'RMS err [m]':>13}{'fail':>6}{'wall [s]':>10}")
    for r in traj:
        log(f"{r['integrator']:<16}{r['cutoff']:>7g}{r['dt']:>9g}{_fmt(r['rms_position_error_m']):>13}"
            f"{r['failures']:>6}{_fmt(r['wall_s']):>10}")
    return {"config": {**tcfg, "seeds": config.traj_seeds}, "rows": traj}


def _print(line: str) -> None:
    print(line, flush=True)


def run_study(config: Config, executor: Any = None, *, checkpoint: Callable[[dict], None] | None = None,
              log: Callable[[str], None] | None = _print) -> Result:
    """Run the work–precision study of ``config`` and return its :class:`Result`.

    The ensemble runs are sweep tasks (:func:`evacgym.runs.sweep.run_task`) on ``executor`` (any of
    :mod:`evacgym.runs.executors`; default: this process for ``config.workers == 1``, else that many
    local processes, or Dask for ``config.scheduler``), stored in ``config.store`` as they finish; the
    trajectory part runs in ``config.workers`` forked processes. Nothing else is written here:
    ``checkpoint(data)`` is called with the JSON content after every round of the ensemble (the CLI
    writes it to ``--out``);
    ``log(line)`` receives the progress lines and tables (default: printed; ``None``: silent).
    """
    from ...runs.sweep import engine_version
    from ...sfm.numerics import Numerics

    log = log or (lambda line: None)
    checkpoint = checkpoint or (lambda data: None)
    settings = config.settings
    if not config.skip_ensemble:
        preflight(settings, list(config.layouts), config.base)
    previous = _load_previous(config, log)
    uniq = config.unique_candidates
    out = {"config": {**config.base, "seeds": config.seeds, "max_seeds": config.max_seeds,
                      "first_seed": config.first_seed, "bands": {m: list(b) for m, b in config.bands.items()},
                      "tolerance": config.tolerance, "layouts": [layout_key(lay) for lay in config.layouts]},
           "engine_version": engine_version(), "reference": REFERENCE, "default": config.default,
           "default_numerics": {**Numerics().to_dict(), "far_every": Numerics().mts},
           "candidates": [_key(c) for c in uniq],
           "machine": os.uname().nodename, "cpus": os.cpu_count(), "load_avg_start": os.getloadavg(),
           "criterion": f"equivalence: no failure, and for every metric the whole 95 % CI of the paired difference "
                        f"inside the band ({_bands_text(config.bands)}), in every layout; different: a failure or "
                        f"a CI entirely outside the band in some layout; undecided otherwise (seeds in rounds from "
                        f"{config.seeds}, doubling, up to {config.max_seeds})",
           "old_criterion": f"'accurate': no failure, and for every metric the CI contains 0 or lies within "
                            f"{config.tolerance:.0%} of the reference mean, in every layout (reported only)"}
    per_layout: dict[str, list[dict]] = {}
    if not config.skip_ensemble:
        got = _ensemble(config, settings, out, checkpoint, log, executor)
        if got is None:
            return Result(out, {}, stopped=True)
        per_layout = got
        checkpoint(out)
    if config.traj_seeds > 0:
        out["trajectory_study"] = _trajectories(config, settings, previous, log)
    out["load_avg_end"] = os.getloadavg()
    return Result(out, per_layout)


def write(result: Result, out: str | Path, plot: str | Path | None = None, *, tolerance: float | None = None) -> list[Path]:
    """Write ``result``'s JSON to ``out`` and, when there are ensemble summaries and ``plot`` is
    given, the work–precision figure (dashed line at ``tolerance``, default the flow's relative
    band, else the old criterion's tolerance); every
    file atomically. Returns the paths written."""
    _atomic_json(str(out), result.data)
    paths = [Path(out)]
    if plot and result.per_layout:
        band = result.data["config"].get("bands", {}).get("flow")
        tol = (band[1] if band and band[0] == "rel" else result.data["config"]["tolerance"]) if tolerance is None \
            else tolerance
        _plot(str(plot), result.per_layout, tol)
        paths.append(Path(plot))
    return paths


def run(args: argparse.Namespace) -> int:
    from ..._fileio import check_writable

    config = Config.from_args(args)
    # outputs first: a study of hours must not end on an unwritable path
    check_writable(config.out, "--out")
    if config.plot:
        check_writable(config.plot, "--plot")
    result = run_study(config, checkpoint=lambda data: _atomic_json(str(config.out), data))
    paths = write(result, config.out, config.plot)
    if not result.stopped:
        print(f"wrote {args.out}")
        if len(paths) > 1:
            print(f"wrote {args.plot}")
    return 0
