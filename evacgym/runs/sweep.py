"""Parameter sweeps: a grid of evacuations (layout × d × w × v_d × N × seed × dt), one run per task.

A :class:`SweepSpec` is one or more :class:`Grid` blocks; :meth:`SweepSpec.tasks` expands them into
:class:`Task` objects. Each task carries everything that determines its result — the scenario, the
seed of its initial condition, the step ``dt``, the time limit, any further engine options and the
engine version — and its :attr:`Task.key` is a hash of exactly that. The seed belongs to the task,
not to the worker that runs it, so a task gives the same row on any executor, and the same seed
gives the same initial condition in every layout (the start room is the same, SPEC §1).

Values on the command line and in sweep files are numbers, lists (``"2,4,6"``) or inclusive
ranges (``"2:12"`` step 1, ``"2:12:2"``, ``"0.5:1.5:0.25"``), or combinations (``"2:5,8"``).
Seeds: a single integer ``n`` means ``n`` seeds from ``seed_base`` (default 0), like the paper's
"30 initial conditions"; a list or a range lists seeds explicitly.

Sweep files (TOML or JSON) hold top-level defaults and optional ``[[grid]]`` blocks::

    seeds = 30
    dt = 1e-4
    v_d = 6
    [options]            # further engine options, forwarded to evacgym.sfm.simulate
    routing = "nearest"
    [[grid]]
    layout = ["one-door", "two-door"]
    d = "2:5"
    w = "2:12"
    [[grid]]
    layout = "none"
    w = 4

:func:`run_task` (module level, so workers can import it) runs one task and returns its row;
:func:`run_sweep` skips the tasks a :class:`~evacgym.runs.store.ResultStore` already holds,
runs the rest on an executor and stores each row as it arrives.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import socket
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from .._checks import parse_real
from .._seeds import MAX_SEED

__all__ = [
    "Task", "Grid", "SweepSpec", "SweepReport", "parse_values", "parse_seeds", "engine_default_dt",
    "engine_version", "engine_source_hash", "run_task", "run_sweep", "load_spec",
    "engine_options", "check_options", "grid_from_mapping", "ROW_MEASUREMENTS", "preflight", "MAX_SEED",
    "MAX_TASKS",
]



def _paper_defaults(layout: str) -> tuple[float | None, float] | None:
    """Default ``(d, w)`` of one of the paper's families (its schema's defaults: the paper's optima,
    ``w`` = exit width for the bare room), swept on the (d, w) path; ``None`` for any other family."""
    from ..sfm.paper_families import PAPER_FAMILIES

    for fam in PAPER_FAMILIES:
        if fam.name == layout:
            dv = fam.defaults()
            return dv.get("d"), dv["w"]
    return None


def _is_bare(layout: str) -> bool:
    """The paper's family without a vestibule (its ``w`` is the exit width, swept by ``none_w``)."""
    from ..sfm.families import get_family

    fam = get_family(layout)
    return _paper_defaults(layout) is not None and "d" not in fam.param_names

#: Arguments of :func:`evacgym.sfm.simulate` that a task sets itself (not free engine options).
_RESERVED = {"scene", "seed", "params", "n_agents", "dt", "time_limit", "measure", "record", "positions",
             "velocities", "progress"}

#: Measured columns of a row (besides the task's own fields).
ROW_MEASUREMENTS = ("status", "finished", "flow", "evacuated", "n_target", "t_e", "t_end", "mean_inner_density",
                    "mean_overlap", "p_block_exit", "p_block_vestibule_door", "p_block_inside_vestibule", "steps",
                    "agent_steps", "error", "validated", "max_step_m", "validation", "p_block")


def engine_version() -> str:
    """The engine version recorded in every row (``evacgym.ENGINE_VERSION``; the package's
    ``__version__`` can be ahead of it when only a study's default changed)."""
    from .. import ENGINE_VERSION

    return ENGINE_VERSION


_SOURCE_HASH: str | None = None


def engine_source_hash() -> str:
    """Short hash of the engine's source files (``evacgym/sfm/*.py``), recorded with each row for
    provenance. It does not decide comparability (the engine version does)."""
    global _SOURCE_HASH
    if _SOURCE_HASH is None:
        from .. import sfm as _sfm

        h = hashlib.sha1()
        sfm = Path(_sfm.__file__).parent
        for p in sorted(sfm.glob("*.py")):
            if p.name == "trajectory_io.py":  # I/O, not the engine
                continue
            h.update(p.name.encode())
            h.update(p.read_bytes())
        _SOURCE_HASH = h.hexdigest()[:12]
    return _SOURCE_HASH


def engine_default_dt() -> float:
    """The engine's default step, :data:`evacgym.sfm.DEFAULT_DT` [s]."""
    from ..sfm import DEFAULT_DT

    return float(DEFAULT_DT)


def _engine_option_names() -> tuple[set[str], set[str]]:
    """(simulate keyword options, SFMParams fields) a task may set through ``options``."""
    from dataclasses import fields

    from ..sfm import SFMParams, simulate_options

    sim = {n for n in simulate_options() if n not in _RESERVED}
    par = {f.name for f in fields(SFMParams)} - {"v_d"}
    return sim, par


def engine_options() -> list[str]:
    """Names accepted in a task's ``options``: keyword arguments of :func:`evacgym.sfm.simulate`
    (e.g. ``routing``, ``evac_fraction``, a future ``integrator``) and :class:`~evacgym.sfm.SFMParams`
    fields (e.g. ``kappa_w``)."""
    sim, par = _engine_option_names()
    return sorted(sim | par)


# ------------------------------------------------------------------------------------ parsing
def _num(name: str, text: Any) -> float:
    """``text`` as a finite float, else ``ValueError`` ``{name}: expected a number ...``."""
    return parse_real(name, text)


def _num_or_int(name: str, text: Any, integer: bool) -> float | int:
    """Like :func:`_num`, but an integer literal stays an exact ``int`` when ``integer`` (large seeds)."""
    if integer and isinstance(text, str) and text.strip().lstrip("+-").isdigit():
        return int(text.strip())
    if integer and isinstance(text, int) and not isinstance(text, bool):
        return text
    return _num(name, text)


def _clean(v: float) -> float | int:
    v = round(v, 10)
    return v


def parse_values(name: str, spec: Any, *, integer: bool = False) -> list:
    """Parse a value list: a number, a sequence, or a string of comma-separated numbers and
    inclusive ranges ``start:stop[:step]``. Raises ``ValueError`` naming ``name``."""
    if spec is None:
        raise ValueError(f"{name}: no values given")
    items: list = []
    if isinstance(spec, str):
        parts = [p.strip() for p in spec.split(",") if p.strip()]
        if not parts:
            raise ValueError(f"{name}: no values given in {spec!r}")
        for part in parts:
            if ":" in part:
                bits = part.split(":")
                if len(bits) not in (2, 3):
                    raise ValueError(f"{name}: a range is start:stop[:step], got {part!r}")
                lo, hi = _num_or_int(name, bits[0], integer), _num_or_int(name, bits[1], integer)
                step = _num_or_int(name, bits[2], integer) if len(bits) == 3 else 1
                if step <= 0:
                    raise ValueError(f"{name}: range step must be > 0, got {part!r}")
                if hi < lo:
                    raise ValueError(f"{name}: range stop must be >= start, got {part!r}")
                n = int(math.floor((hi - lo) / step + 1e-9)) + 1
                if n > 100_000:
                    raise ValueError(f"{name}: range {part!r} has too many values ({n})")
                items += [lo + i * step if isinstance(lo + step, int) else _clean(lo + i * step) for i in range(n)]
            else:
                items.append(_num_or_int(name, part, integer))
    elif isinstance(spec, (list, tuple, range)):
        if len(spec) == 0:
            raise ValueError(f"{name}: no values given")
        for x in spec:
            items += parse_values(name, x, integer=integer) if isinstance(x, str) else [_num_or_int(name, x, integer)]
    else:
        items = [_num_or_int(name, spec, integer)]
    conv: list = []
    for v in items:
        if integer:
            if not isinstance(v, int) and float(v) != int(v):
                raise ValueError(f"{name}: expected integers, got {v!r}")
            conv.append(int(v))
        else:
            conv.append(float(v))
    # duplicates dropped in first-seen order: a dict, linear in the number of values (a list
    # membership test here made a 100 000-value range take a minute before the plan-size check)
    return list(dict.fromkeys(conv))


#: Default cap on the number of tasks one sweep may plan (``max_tasks``; ``--max-tasks`` raises it).
MAX_TASKS = 200_000


def parse_seeds(spec: Any, seed_base: int = 0, *, max_count: int = 10**8) -> list[int]:
    """Seeds: an integer ``n`` is ``n`` seeds from ``seed_base``; a list or range string lists them.
    Seeds are integers in ``[0, 2**63 - 1]``; at most ``max_count`` of them."""
    if isinstance(seed_base, bool) or not isinstance(seed_base, int) or not 0 <= seed_base <= MAX_SEED:
        raise ValueError(f"seed_base must be an integer in [0, 2**63 - 1], got {seed_base!r}")
    single = None  # a count
    if isinstance(spec, int) and not isinstance(spec, bool):
        single = spec
    elif isinstance(spec, str) and spec.strip().isdigit():
        single = int(spec.strip())
    if single is not None:
        if single < 1:
            raise ValueError(f"seeds: a count must be >= 1, got {spec!r}")
        if single > max_count:
            raise ValueError(f"seeds: {single} seeds is above the limit of {max_count}")
        if seed_base + single - 1 > MAX_SEED:
            raise ValueError(f"seeds: the last seed {seed_base + single - 1} is above 2**63 - 1")
        return list(range(seed_base, seed_base + single))
    seeds = parse_values("seeds", spec, integer=True)
    if any(s < 0 or s > MAX_SEED for s in seeds):
        raise ValueError(f"seeds must be integers in [0, 2**63 - 1], got {spec!r}")
    return seeds


def _parse_layouts(spec: Any) -> list[str]:
    from ..sfm.families import family_names

    LAYOUT_KINDS = family_names()  # every registered scene family
    if isinstance(spec, str):
        spec = [p.strip() for p in spec.split(",") if p.strip()]
    elif not isinstance(spec, (list, tuple)) or not all(isinstance(s, str) for s in spec):
        raise ValueError(f"layout must be a string or a list of strings (among {LAYOUT_KINDS}), "
                         f"got {type(spec).__name__} {spec!r}")
    if not spec:
        raise ValueError("layout: no layouts given")
    out = []
    for s in spec:
        if s not in LAYOUT_KINDS:
            raise ValueError(f"layout must be among {LAYOUT_KINDS}, got {s!r}")
        if s not in out:
            out.append(s)
    return out


def _canon(value: Any) -> Any:
    """JSON-stable form of an option value."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return float(repr(value)) if math.isfinite(value) else repr(value)
    if isinstance(value, (list, tuple)):
        return [_canon(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _canon(v) for k, v in sorted(value.items())}
    raise ValueError(f"option value {value!r} is not a number, string, boolean or list")


def _option_types() -> dict[str, str]:
    """Option name -> its annotation text (``"bool"``, ``"float | None"``, ...)."""
    from dataclasses import fields

    from ..sfm import SFMParams, simulate_options

    out = {n: t for n, t in simulate_options().items() if n not in _RESERVED}
    out.update({f.name: str(f.type) for f in fields(SFMParams) if f.name != "v_d"})
    return out


_TRUE = ("true", "1")
_FALSE = ("false", "0")


def _typed_option(name: str, value: Any, annotation: str) -> Any:
    """An option value checked (and converted) against its annotation; ``ValueError`` naming it."""
    kinds = {k.strip() for k in annotation.split("|")}
    if value is None:
        if "None" in kinds:
            return None
        raise ValueError(f"option {name}: a value is required (types: {annotation})")
    if "bool" in kinds:
        if isinstance(value, bool):
            return value
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        if isinstance(value, str) and value.strip().lower() in _TRUE + _FALSE:
            return value.strip().lower() in _TRUE
        raise ValueError(f"option {name} must be true or false (or 1/0), got {value!r}")
    if "int" in kinds:
        if isinstance(value, bool) or not (isinstance(value, int) or (isinstance(value, float) and value.is_integer())):
            raise ValueError(f"option {name} must be an integer, got {value!r}")
        return int(value)
    if "float" in kinds:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"option {name} must be a finite number, got {value!r}")
        return float(value)
    if "str" in kinds:
        if not isinstance(value, str):
            raise ValueError(f"option {name} must be a string, got {value!r}")
        return value
    return value


#: Scalar kinds an option's annotation must name for a sweep to set it (``stages``, a per-agent
#: array, cannot be one value of a grid).
_SCALAR_KINDS = {"bool", "int", "float", "str"}


class _ReadingContent(dict):
    """A reading's content as a task option: a plain dict to JSON, pickle and
    :func:`evacgym.sfm.get_reading`, hashable (by its canonical JSON) like the task's other options."""

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(json.dumps(self, sort_keys=True, separators=(",", ":")))


def reading_option(value: Any) -> Any:
    """The ``reading`` option as a task holds it: a name of :data:`evacgym.sfm.READINGS` stays the
    name (the key of rows stored under it does not change); a reading JSON file or a mapping
    becomes the reading's canonical content (a dict of every :class:`~evacgym.sfm.Reading` field),
    so the task's key follows what the file says, not where it is, and an edited file gives new
    runs. ``ValueError`` naming the option for anything else."""
    from ..sfm.readings import READINGS, get_reading

    if value is None or (isinstance(value, str) and value in READINGS):
        return value
    if not isinstance(value, (str, Mapping)):
        raise ValueError(f"option reading must be a reading name ({', '.join(sorted(READINGS))}) or a reading "
                         f"JSON file, got {type(value).__name__} {value!r}")
    try:
        r = get_reading(dict(value) if isinstance(value, Mapping) else value)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"option reading: {exc}") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"option reading: cannot read {value!r}: {exc}") from None
    return _ReadingContent(_canon(r.to_dict()))


def check_options(options: Mapping[str, Any] | None) -> dict:
    """Validate engine options: names among :func:`engine_options`, values of the option's type
    (booleans strictly ``true``/``false``/``1``/``0``, finite numbers); returns a sorted plain dict.
    A ``reading`` file becomes its content (:func:`reading_option`). The values' ranges are checked
    by :func:`preflight` (the engine's own checks)."""
    if not options:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a table/object of engine options, got {type(options).__name__} "
                         f"{options!r}")
    sim, par = _engine_option_names()
    types = _option_types()
    out = {}
    for k in sorted(options):
        if k not in sim and k not in par:
            raise ValueError(f"option {k!r} is not an engine option; known: {', '.join(sorted(sim | par))}")
        if k == "reading":
            out[k] = reading_option(options[k])
            continue
        ann = types.get(k, "")
        if not {x.strip() for x in ann.split("|")} & _SCALAR_KINDS:
            settable = sorted(n for n, a in types.items()
                              if n == "reading" or {x.strip() for x in a.split("|")} & _SCALAR_KINDS)
            raise ValueError(f"option {k} ({ann}) cannot be set by a sweep (not one number, string or boolean); "
                             f"settable: {', '.join(settable)}")
        out[k] = _canon(_typed_option(k, options[k], ann))
    return out


def preflight(tasks: Sequence["Task"]) -> None:
    """Check every distinct engine setting of the tasks (options, ``dt``, ``v_d``, layout) with the
    engine's own input checks, by building each one and running a single step with two agents:
    a bad option value raises ``ValueError`` here, before any task runs, instead of failing each
    task at run time."""
    from ..sfm import Scenario, SFMParams, SimulationError, simulate

    sim_opts, par_opts = _engine_option_names()
    seen: set = set()
    for t in tasks:
        sig = (t.layout, t.d, t.w, t.v_d, t.dt, t.options_json)
        if sig in seen:
            continue
        seen.add(sig)
        opts = dict(t.options)
        kw = {k: v for k, v in opts.items() if k in sim_opts}
        pkw = {k: v for k, v in opts.items() if k in par_opts}
        kw.pop("threads", None)
        try:
            params = SFMParams.paper(v_d=t.v_d, **pkw)
            simulate(Scenario(layout=t.layout, d=t.d, w=t.w, v_d=t.v_d, n_agents=min(2, t.n_agents),
                              design=dict(t.design)), seed=t.seed,
                     params=params, dt=t.dt, time_limit=t.dt, **kw)
        except SimulationError:
            pass  # a physical outcome of the task itself, reported with its row
        except (ValueError, TypeError) as exc:
            what = f"options {t.options_json}" if opts else "the task"
            raise ValueError(f"{what} (layout={t.layout}, v_d={t.v_d:g}, dt={t.dt:g}): {exc}") from None


# -------------------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class Task:
    """One evacuation: the full scenario, seed, step, time limit, engine options and engine version."""

    layout: str
    d: float | None
    w: float | None
    v_d: float
    n_agents: int
    seed: int
    dt: float
    time_limit: float
    options: tuple[tuple[str, Any], ...] = ()
    engine_version: str = field(default_factory=engine_version)
    #: The scene family's parameters other than ``d`` and ``w``, sorted ``(name, value)`` pairs
    #: (empty for the paper's families, whose tasks and keys are as before).
    design: tuple[tuple[str, float], ...] = ()

    def to_dict(self) -> dict:
        out = {"layout": self.layout, "d": self.d, "w": self.w, "v_d": self.v_d, "n_agents": self.n_agents,
               "seed": self.seed, "dt": self.dt, "time_limit": self.time_limit,
               "options": dict(self.options), "engine_version": self.engine_version}
        if self.design:
            out["design"] = dict(self.design)
        return out

    @property
    def design_json(self) -> str | None:
        """The ``design`` column: canonical JSON of :attr:`design`, ``None`` when empty."""
        return json.dumps(dict(self.design), sort_keys=True, separators=(",", ":")) if self.design else None

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Task":
        opts = d.get("options") or {}
        if isinstance(opts, str):
            opts = json.loads(opts)
        design = d.get("design") or {}
        if isinstance(design, str):
            design = json.loads(design)
        return cls(layout=d["layout"], d=None if d.get("d") is None else float(d["d"]),
                   w=None if d.get("w") is None else float(d["w"]),
                   v_d=float(d["v_d"]), n_agents=int(d["n_agents"]), seed=int(d["seed"]), dt=float(d["dt"]),
                   time_limit=float(d["time_limit"]), options=tuple(sorted(check_options(opts).items())),
                   engine_version=str(d.get("engine_version") or engine_version()),
                   design=tuple(sorted((str(k), float(v)) for k, v in dict(design).items())))

    @property
    def options_json(self) -> str:
        return json.dumps(dict(self.options), sort_keys=True, separators=(",", ":"))

    @property
    def key(self) -> str:
        """Hash of everything that determines the result (the row's primary key)."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha1(blob.encode()).hexdigest()[:20]

    @property
    def point(self) -> tuple:
        """The grid point without the seed (rows with equal ``point`` are averaged together)."""
        return (self.layout, self.d, self.w, self.v_d, self.n_agents, self.dt, self.time_limit, self.options_json,
                self.design_json)

    def label(self) -> str:
        parts = [f"{k}={v:g}" for k, v in (("d", self.d), ("w", self.w)) if v is not None]
        parts += [f"{k}={v:g}" for k, v in self.design]
        return f"{self.layout} {' '.join(parts)} v_d={self.v_d:g} N={self.n_agents} seed={self.seed}"


@dataclass(frozen=True)
class _ClaimingTask(Task):
    """A task that claims itself in the store before it runs (see :func:`run_task`): its dict
    carries the store's path and the claiming sweep's host and pid. Same key as the plain task."""

    claim: tuple[str, str, int] | None = field(default=None, compare=False)

    def to_dict(self) -> dict:
        d = Task.to_dict(self)
        if self.claim is not None:
            d["claim"] = list(self.claim)
        return d

    @property
    def key(self) -> str:
        blob = json.dumps(Task.to_dict(self), sort_keys=True, separators=(",", ":"))
        return hashlib.sha1(blob.encode()).hexdigest()[:20]


#: Row statuses of tasks a worker did not run because of a claim (never stored).
CLAIM_DONE, CLAIM_TAKEN = "claim:done", "claim:taken"


def _check_plan_size(n: int, max_tasks: int) -> None:
    if isinstance(max_tasks, bool) or not isinstance(max_tasks, int) or max_tasks < 1:
        raise ValueError(f"max_tasks must be an integer >= 1, got {max_tasks!r}")
    if n > max_tasks:
        raise ValueError(f"the sweep plans {n} tasks, above the cap of {max_tasks} (a plan of this size takes "
                         "minutes and gigabytes just to list; split it, or raise the cap with --max-tasks / max_tasks)")


@dataclass
class Grid:
    """One grid block: the Cartesian product of its value lists.

    For ``layout = "none"`` the ``d`` values are ignored (the task has ``d = None``) and ``w`` is the
    exit width; give ``none_w`` to use other exit widths for "none" than the vestibule ``w`` values
    (default: the vestibule ``w`` list if no vestibule layout is in the block, else 4).
    """

    layouts: list[str]
    d: list[float] | None = None
    w: list[float] | None = None
    v_d: list[float] = field(default_factory=lambda: [6.0])
    n_agents: list[int] = field(default_factory=lambda: [200])
    seeds: list[int] = field(default_factory=lambda: [0])
    dt: list[float] | None = None
    time_limit: float = 300.0
    options: dict = field(default_factory=dict)
    none_w: list[float] | None = None
    #: Values per scene-family parameter by name (``{"radius": [0.3, 0.5]}``); ``d`` and ``w`` may
    #: be given here or as the fields above. A family's parameters not given take its defaults.
    params: dict[str, list[float]] = field(default_factory=dict)

    def _family_points(self, lay: str) -> list[dict[str, float]] | None:
        """The designs of a family swept by schema parameter (``None``: the paper's (d, w) path)."""
        from ..sfm.families import get_family

        fam = get_family(lay)
        if _paper_defaults(lay) is not None and not (set(self.params) - {"d", "w"}):
            return None
        axes = dict(self.params)
        for k, v in (("d", self.d), ("w", self.w)):
            if v is not None and k in fam.param_names:
                axes.setdefault(k, v)
        unknown = set(axes) - set(fam.param_names)
        if unknown:
            raise ValueError(f"params: family {lay!r} has no parameter(s) {sorted(unknown)}; "
                             f"its parameters are {fam.param_names}")
        points: list[dict[str, float]] = [{}]
        try:
            for p in fam.params:
                vals = axes.get(p.name, [p.default])
                points = [dict(pt, **{p.name: p.check(v)}) for pt in points for v in vals]
        except ValueError as exc:
            raise ValueError(f"params: {exc}") from None
        return points

    def size(self) -> int:
        """The number of tasks :meth:`tasks` gives (computed without building them)."""
        vest = [x for x in self.layouts if not _is_bare(x)]
        n_geo = 0
        for lay in self.layouts:
            if _paper_defaults(lay) is None or set(self.params) - {"d", "w"}:
                n = 1
                for vals in self.params.values():
                    n *= len(vals)
                n_geo += n * len(self.d or [0]) * len(self.w or [0])  # an upper bound
            elif _is_bare(lay):
                n_geo += len(self.none_w if self.none_w is not None else (self.w if (self.w and not vest) else [0]))
            else:
                n_geo += len(self.d or [0]) * len(self.w or [0])
        return n_geo * len(self.v_d) * len(self.n_agents) * len(self.dt or [0]) * len(self.seeds)

    def tasks(self, max_tasks: int = MAX_TASKS) -> list[Task]:
        """The tasks of the block; ``ValueError`` if there would be more than ``max_tasks``."""
        from ..sfm import make_layout

        _check_plan_size(self.size(), max_tasks)
        for s in self.seeds:
            if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= MAX_SEED:
                raise ValueError(f"seeds must be integers in [0, 2**63 - 1], got {s!r}")
        dts = self.dt if self.dt else [engine_default_dt()]
        for dt in dts:
            if not 1e-6 <= dt <= 0.05:  # below 1e-6 s a run is millions of steps per simulated second
                raise ValueError(f"dt must be in [1e-06, 0.05] s, got {dt!r}")
        for v in self.v_d:
            if not 0 < v <= 20:
                raise ValueError(f"v_d must be in (0, 20] m/s, got {v!r}")
        for n in self.n_agents:
            if n < 1 or n > 100_000:
                raise ValueError(f"n_agents must be in [1, 100000], got {n!r}")
        if not 0 < self.time_limit <= 1e5:
            raise ValueError(f"time_limit must be in (0, 1e5] s, got {self.time_limit!r}")
        opts = tuple(sorted(check_options(self.options).items()))
        version = engine_version()
        geo: list[tuple[str, float | None, float | None, tuple]] = []
        vest = [x for x in self.layouts if not _is_bare(x)]
        for lay in self.layouts:
            points = self._family_points(lay)
            if points is not None:  # a family swept by schema parameter
                for pt in points:
                    try:
                        make_layout(lay, **pt)  # the builder's own checks (ValueError naming the parameter)
                    except ValueError as exc:
                        raise ValueError(f"params ({lay} {pt}): {exc}") from None
                    rest = tuple(sorted((k, v) for k, v in pt.items() if k not in ("d", "w")))
                    geo.append((lay, pt.get("d"), pt.get("w"), rest))
                continue
            d0, w0 = _paper_defaults(lay)
            if "d" in self.params or "w" in self.params:
                raise ValueError(f"--param d/w for {lay!r}: give them as --d / --w")
            if _is_bare(lay):
                ws = self.none_w if self.none_w is not None else (self.w if (self.w and not vest) else [w0])
                pairs = [(None, w) for w in ws]
            else:
                pairs = [(d, w) for d in (self.d or [d0]) for w in (self.w or [w0])]
            for d, w in pairs:
                try:
                    make_layout(lay, d, w)  # validates d and w (ValueError naming them)
                except ValueError as exc:
                    msg = str(exc)
                    if not re.match(r"(d|w|door_width)\b", msg):  # e.g. a tiny d whose region is empty
                        culprit = "w"
                        if d is not None:
                            try:  # w fine with the layout's default d: then d is at fault
                                make_layout(lay, d0, w)
                                culprit = "d"
                            except ValueError:
                                pass
                        geo_s = f"w={w!r}" if d is None else f"d={d!r}, w={w!r}"
                        msg = f"{culprit} ({lay} {geo_s}): {msg}"
                    if _is_bare(lay) and self.none_w is not None:
                        raise ValueError(f"none_w: {msg}") from None
                    raise ValueError(msg) from None
                geo.append((lay, d, w, ()))
        out = []
        for lay, d, w, rest in geo:
            for v in self.v_d:
                for n in self.n_agents:
                    for dt in dts:
                        for s in self.seeds:
                            out.append(Task(layout=lay, d=d, w=w, v_d=v, n_agents=n, seed=s, dt=dt,
                                            time_limit=self.time_limit, options=opts, engine_version=version,
                                            design=rest))
        return out


_GRID_KEYS = {"layout", "layouts", "family", "d", "w", "none_w", "params", "v_d", "vd", "n", "n_agents", "seeds",
              "seed_base", "dt", "time_limit", "options"}


def grid_from_mapping(m: Mapping[str, Any], defaults: Mapping[str, Any] | None = None) -> Grid:
    """Build a :class:`Grid` from a mapping (a sweep-file block over its file's defaults)."""
    if not isinstance(m, Mapping):
        raise ValueError(f"grid: each block must be a table/object, got {type(m).__name__} {m!r}")
    merged = dict(defaults or {})
    for src in (merged, m):
        o = src.get("options")
        if o is not None and not isinstance(o, Mapping):
            raise ValueError(f"options must be a table/object of engine options (KEY = VALUE), got "
                             f"{type(o).__name__} {o!r}")
    opts = dict(merged.pop("options", None) or {})
    merged.update({k: v for k, v in m.items() if k != "options"})
    opts.update(m.get("options") or {})
    unknown = set(merged) - _GRID_KEYS - {"grid", "store"}
    if unknown:
        raise ValueError(f"unknown sweep keys: {', '.join(sorted(unknown))}; known: {', '.join(sorted(_GRID_KEYS))}")

    def pick(*names, default=None):
        for n in names:
            if n in merged and merged[n] is not None:
                return merged[n]
        return default

    from ..sfm.paper_families import BARE_ROOM

    layouts = _parse_layouts(pick("family", "layout", "layouts", default=BARE_ROOM.name))
    raw_params = pick("params", default={})
    if not isinstance(raw_params, Mapping):
        raise ValueError(f"params must be a table/object of family parameters (NAME = VALUES), got "
                         f"{type(raw_params).__name__} {raw_params!r}")
    params = {str(k): parse_values(f"params.{k}", v) for k, v in raw_params.items()}
    d = pick("d")
    w = pick("w")
    none_w = pick("none_w")
    dt = pick("dt")
    seed_base = pick("seed_base", default=0)
    if isinstance(seed_base, str) and seed_base.strip().isdigit():
        seed_base = int(seed_base)
    tl = _num("time_limit", pick("time_limit", default=300.0))
    return Grid(
        layouts=layouts,
        d=parse_values("d", d) if d is not None else None,
        w=parse_values("w", w) if w is not None else None,
        none_w=parse_values("none_w", none_w) if none_w is not None else None,
        v_d=parse_values("v_d", pick("v_d", "vd", default=6.0)),
        n_agents=parse_values("n_agents", pick("n", "n_agents", default=200), integer=True),
        seeds=parse_seeds(pick("seeds", default=1), seed_base),
        dt=parse_values("dt", dt) if dt is not None else None,
        time_limit=tl,
        options=opts,
        params=params,
    )


@dataclass
class SweepSpec:
    """A sweep: one or more grid blocks (their tasks are united, duplicates dropped)."""

    grids: list[Grid]

    def size(self) -> int:
        """An upper bound of the number of tasks (duplicates across blocks counted once each)."""
        return sum(g.size() for g in self.grids)

    def tasks(self, max_tasks: int = MAX_TASKS) -> list[Task]:
        """All tasks; ``ValueError`` if the plan holds more than ``max_tasks`` (checked before any
        task is built, so a huge plan fails at once instead of filling the memory)."""
        _check_plan_size(self.size(), max_tasks)
        seen: dict[str, Task] = {}
        for g in self.grids:
            for t in g.tasks(max_tasks):
                seen.setdefault(t.key, t)
        return list(seen.values())

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any]) -> "SweepSpec":
        if not isinstance(m, Mapping):
            raise ValueError("a sweep file must hold a table/object at the top level")
        blocks = m.get("grid")
        store = m.get("store")
        if store is not None and (not isinstance(store, str) or not store.strip()):
            raise ValueError(f"store must be a file path (a non-empty string), got {type(store).__name__} {store!r}")
        defaults = {k: v for k, v in m.items() if k not in ("grid", "store")}
        if blocks is None:
            return cls([grid_from_mapping(defaults)])
        if isinstance(blocks, Mapping):
            blocks = [blocks]
        if not isinstance(blocks, list) or not blocks:
            raise ValueError(f"grid: expected a table or a non-empty list of tables, got {type(blocks).__name__} "
                             f"{blocks!r}")
        return cls([grid_from_mapping(b, defaults) for b in blocks])


def load_spec(path: str | os.PathLike) -> tuple[SweepSpec, dict]:
    """Read a sweep file (``.toml`` or ``.json``); returns the spec and the raw mapping."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"sweep file {str(p)!r} does not exist")
    text = p.read_text()
    try:
        if p.suffix.lower() == ".toml":
            import tomllib

            raw = tomllib.loads(text)
        elif p.suffix.lower() == ".json":
            raw = json.loads(text)
        else:
            raise ValueError(f"sweep file must end in .toml or .json, got {p.name!r}")
    except (json.JSONDecodeError, Exception) as exc:
        if isinstance(exc, ValueError) and "sweep file" in str(exc):
            raise
        raise ValueError(f"sweep file {p.name!r} could not be parsed: {exc}") from None
    try:
        return SweepSpec.from_mapping(raw), raw
    except ValueError as exc:
        raise ValueError(f"sweep file {p.name!r}: {exc}") from None
    except (TypeError, AttributeError) as exc:  # a value of an unexpected type the checks above missed
        raise ValueError(f"sweep file {p.name!r}: a value has the wrong type ({exc})") from None


# ------------------------------------------------------------------------------- running tasks
def _fault_hook(task: Mapping[str, Any]) -> None:
    """Test hook: with ``EVACGYM_FAULT_DIR`` set, the first task to start in that directory kills its
    worker process (``os._exit``), once; used to test that a dead worker's task is retried."""
    d = os.environ.get("EVACGYM_FAULT_DIR")
    if not d:
        return
    try:
        fd = os.open(os.path.join(d, "crashed"), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return
    os.write(fd, f"{os.getpid()} {task.get('seed')}\n".encode())
    os.close(fd)
    os._exit(17)


def run_task(task: Mapping[str, Any] | Task) -> dict:
    """Run one task (a :class:`Task` or its dict) and return its row (JSON-ready scalars).

    A :class:`~evacgym.sfm.SimulationError` (the integration left the physical regime) is a result,
    not a crash: the row gets ``status = "error"`` and the message, and it is not retried.
    """
    claim = task.get("claim") if isinstance(task, Mapping) else getattr(task, "claim", None)
    t = task if isinstance(task, Task) else Task.from_dict(task)
    if claim:  # a concurrent sweep may hold this task, or have stored it meanwhile
        held = _claim_row(t, claim)
        if held is not None:
            return held
    _fault_hook(Task.to_dict(t))
    from ..sfm import SimulationError, simulate

    scene, params, kw = _task_inputs(t)
    t0 = time.perf_counter()
    try:
        res = simulate(scene, seed=t.seed, params=params, dt=t.dt, time_limit=t.time_limit, **kw)
    except SimulationError as exc:
        return _row(t, exc, time.perf_counter() - t0)
    return _row(t, res, 0.0)


def _claim_row(t: Task, claim: Sequence) -> dict | None:
    """Claim ``t`` for this process; ``None`` if claimed, else the row saying who has it."""
    from .store import claim_task

    got = claim_task(claim[0], t.key, claim[1], int(claim[2]))
    if got != "claimed":
        return {"key": t.key, "status": CLAIM_DONE if got == "done" else CLAIM_TAKEN}
    return None


def _task_inputs(t: Task) -> tuple:
    """``(scenario, params, simulate keywords)`` of a task."""
    from ..sfm import Scenario, SFMParams

    sim_opts, par_opts = _engine_option_names()
    opts = dict(t.options)
    kw = {k: v for k, v in opts.items() if k in sim_opts}
    pkw = {k: v for k, v in opts.items() if k in par_opts}
    scene = Scenario(layout=t.layout, d=t.d, w=t.w, v_d=t.v_d, n_agents=t.n_agents, design=dict(t.design))
    return scene, SFMParams.paper(v_d=t.v_d, **pkw), kw


def run_tasks(tasks: Sequence[Mapping[str, Any] | Task], threads: int | None = None) -> list[dict]:
    """Rows of many tasks, run as batches (:func:`evacgym.sfm.batch.simulate_many`: in this process,
    on ``threads`` threads); tasks with the same numerics (step, time limit, engine options) share a
    batch. The rows equal those of :func:`run_task` (wall times aside: each run of a batch gets the
    batch's wall time divided by its runs); claimed tasks are claimed first, as there."""
    from ..sfm.batch import simulate_many

    rows: list[dict | None] = [None] * len(tasks)
    ts: list[Task | None] = []
    for i, task in enumerate(tasks):
        claim = task.get("claim") if isinstance(task, Mapping) else getattr(task, "claim", None)
        t = task if isinstance(task, Task) else Task.from_dict(task)
        if claim:
            rows[i] = _claim_row(t, claim)
        ts.append(t if rows[i] is None else None)
    groups: dict[str, list[int]] = {}
    inputs: dict[int, tuple] = {}
    for i, t in enumerate(ts):
        if t is None:
            continue
        _fault_hook(Task.to_dict(t))
        scene, params, kw = _task_inputs(t)
        inputs[i] = (scene, params)
        groups.setdefault(json.dumps([t.dt, t.time_limit, sorted(kw.items())], sort_keys=True, default=str),
                          []).append(i)
    for idx in groups.values():
        t0 = ts[idx[0]]
        kw = _task_inputs(t0)[2]
        out = simulate_many([inputs[i][0] for i in idx], [ts[i].seed for i in idx],
                            params=[inputs[i][1] for i in idx], dt=t0.dt, time_limit=t0.time_limit,
                            threads=threads, errors="return", **kw)
        for i, res in zip(idx, out):
            rows[i] = _row(ts[i], res, 0.0)
    return rows  # type: ignore[return-value]


def _row(t: Task, res: Any, error_wall: float) -> dict:
    """The store row of a task from its result (or its :class:`~evacgym.sfm.SimulationError`)."""
    from ..sfm import SimulationError

    row: dict[str, Any] = {"key": t.key, **Task.to_dict(t), "options": t.options_json,
                           "engine_source": engine_source_hash(), "design": t.design_json}
    if isinstance(res, SimulationError):
        row.update(status="error", finished=False, flow=None, error=str(res), summary=None, validated=False,
                   validation=f"error: {res.kind}")
        for k in ROW_MEASUREMENTS:
            row.setdefault(k, None)
        row["wall_time_s"] = error_wall
        row["ns_per_agent_step"] = None
        row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
        return row
    s = res.summary()
    pb = s.get("p_block") or {}
    row.update(
        status="ok", finished=bool(s["finished"]), flow=s["flow"], evacuated=int(s["evacuated"]),
        n_target=int(s["n_target"]), t_e=s["t_evac"], t_end=float(s["t_end"]),
        mean_inner_density=s["mean_inner_density"], mean_overlap=s["mean_overlap"],
        p_block_exit=pb.get("exit"), p_block_vestibule_door=pb.get("vestibule_door"),
        p_block_inside_vestibule=pb.get("inside_vestibule"), steps=int(s["steps"]),
        p_block=json.dumps(pb, sort_keys=True),  # every site kind by name (a family may have others)
        agent_steps=int(s["agent_steps"]), error=None, validated=bool(s["validated"]),
        max_step_m=float(s["max_step_m"]), validation=str(s["validation"]),
        wall_time_s=float(s["wall_time_s"]), ns_per_agent_step=float(s["ns_per_agent_step"]),
        worker=f"{socket.gethostname()}:{os.getpid()}",
    )
    # The full summary, minus the wall-clock fields (kept in their own columns), so it is deterministic.
    row["summary"] = json.dumps({k: v for k, v in s.items() if k not in ("wall_time_s", "ns_per_agent_step")},
                                sort_keys=True)
    return row


@dataclass
class SweepReport:
    """What :func:`run_sweep` did: of ``total`` tasks, ``skipped`` were already in the store when it
    started, ``ran`` were run by this process, ``by_other`` were stored meanwhile by another process
    sharing the store, ``other_running`` are still claimed by another live process (not in the
    store yet), ``failed`` could not be run (recorded in the store's ``failures``)."""

    total: int
    skipped: int
    ran: int = 0
    failed: int = 0
    errors: int = 0
    unfinished: int = 0
    wall_time_s: float = 0.0
    failures: list[tuple[str, str]] = field(default_factory=list)
    by_other: int = 0
    other_running: int = 0

    @property
    def complete(self) -> bool:
        return self.failed == 0

    def line(self) -> str:
        rate = self.ran / self.wall_time_s if self.wall_time_s > 0 else 0.0
        shared = ""
        if self.by_other or self.other_running:
            shared = (f", {self.by_other} done by another process"
                      + (f", {self.other_running} still running in another process" if self.other_running else ""))
        return (f"{self.total} tasks: {self.skipped} already in the store, {self.ran} run now "
                f"({rate:.2f}/s over {self.wall_time_s:.1f} s){shared}, {self.failed} failed, "
                f"{self.errors} simulation errors, {self.unfinished} unfinished (time limit)")


def run_sweep(
    tasks: Sequence[Task] | SweepSpec,
    store: Any,
    executor: Any = None,
    *,
    progress: bool | Callable[[int, int], None] = True,
    desc: str = "sweep",
    on_row: Callable[[dict], None] | None = None,
) -> SweepReport:
    """Run the tasks the store does not hold yet and write each row as it finishes.

    Args:
        tasks: the tasks (or a :class:`SweepSpec`).
        store: a :class:`~evacgym.runs.store.ResultStore` (its comparability rule is checked
            for all tasks before anything runs).
        executor: from :mod:`evacgym.runs.executors` (default: local processes on all cores).
        progress: show a tqdm bar (runs done, rate, ETA), or a callback ``(done, total)``.
        on_row: called with each new row.
    """
    from .executors import LocalExecutor, SerialExecutor, TaskFailure

    if isinstance(tasks, SweepSpec):
        tasks = tasks.tasks()
    uniq: dict[str, Task] = {}
    for t in tasks:
        uniq.setdefault(t.key, t)
    tasks = list(uniq.values())
    store.check_tasks(tasks)
    done = store.done_keys()
    todo = [t for t in tasks if t.key not in done]
    # Seed by seed (an interrupted sweep leaves every point with some seeds), longest first within a
    # seed (more agents, smaller dt) so the tail of the sweep is short.
    todo.sort(key=lambda t: (t.seed, -(t.n_agents * t.time_limit / t.dt)))
    report = SweepReport(total=len(tasks), skipped=len(tasks) - len(todo))
    if todo:
        preflight(todo)
    if executor is None:
        executor = LocalExecutor()
    host, pid = socket.gethostname(), os.getpid()
    taken: list[Task] = []
    if isinstance(executor, (LocalExecutor, SerialExecutor)):
        # Workers on this machine claim each task right before running it (see run_task).
        claim = (str(Path(store.path).resolve()), host, pid)
        todo = [_ClaimingTask(**{f: getattr(t, f) for f in Task.__dataclass_fields__}, claim=claim) for t in todo]
    elif todo:
        # Remote workers may not see the store's file: claim everything up front here.
        claimed, done_now, taken_keys = store.claim_all([t.key for t in todo], host, pid)
        report.by_other += len(done_now)
        keep = set(claimed)
        taken = [t for t in todo if t.key in set(taken_keys)]
        todo = [t for t in todo if t.key in keep]
    bar = None
    if progress is True and todo:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(todo), desc=desc, unit="run", file=sys.stderr, dynamic_ncols=True)
    t0 = time.perf_counter()
    try:
        for task, outcome in executor.run(todo):
            if isinstance(outcome, TaskFailure):
                report.failed += 1
                report.failures.append((task.label(), outcome.error))
                store.put_failure(Task(**{f: getattr(task, f) for f in Task.__dataclass_fields__}), outcome.error,
                                  outcome.attempts)
                store.release(task.key, host, pid)
            elif outcome.get("status") == CLAIM_DONE:
                report.by_other += 1
            elif outcome.get("status") == CLAIM_TAKEN:
                taken.append(task)
            else:
                store.put(outcome)
                store.release(task.key, host, pid)
                report.ran += 1
                if outcome.get("status") == "error":
                    report.errors += 1
                elif not outcome.get("finished"):
                    report.unfinished += 1
                if on_row is not None:
                    on_row(outcome)
            n = report.ran + report.failed
            if bar is not None:
                bar.update(1)
                if report.failed or report.errors:
                    bar.set_postfix(failed=report.failed, errors=report.errors)
            elif callable(progress):
                progress(n, len(todo))
    finally:
        if bar is not None:
            bar.close()
        report.wall_time_s = time.perf_counter() - t0
        if not getattr(store, "readonly", False):
            store.release_all(host, pid)
    if taken:  # held by another process when we reached them: stored by now, or still running there
        now = store.done_keys()
        n_done = sum(1 for t in taken if t.key in now)
        report.by_other += n_done
        report.other_running += len(taken) - n_done
    return report
