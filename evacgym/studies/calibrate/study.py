"""``evacgym calibrate``: fit reading options (continuous and categorical) to target observables.

A *reading* (:mod:`evacgym.sfm.readings`) fixes the paper's unstated choices. This command starts
from a base reading (``--base``), lets the options named by ``--option`` vary, and minimises

    χ² = Σ_targets r²,   r = (mean over seeds of the observable − target) / uncertainty

(a one-sided target, ``kind = le`` or ``ge``, counts only when violated), plus, for *shape* targets
(:mod:`evacgym.studies.calibrate.targets`: an argmax over scenes, an order ``X(a) >= X(b) + margin``, a
band ``|X(a) − X(b)| <= x``, scored met / not met / undecided from paired 95 % t intervals), a
penalty ``(gap / uncertainty)²`` each. ``--targets paper-landscape`` is SPEC §6 and the paper's
statements on the landscape as such targets; a ``.json``/``.toml`` file holds value and shape
targets; ``--score-only`` scores one reading (``--reading``) and writes ``targets_report.json``
and ``.md`` instead of searching. A scene may fix its own run settings after ``@``
(``one-door:4:6@vd=3,n=600,tl=600``). Targets are the paper's
(``--targets paper``, SPEC §6: J without vestibule and at the two optima, ρ and the exit blocking
at the 1-door optimum) or a CSV file (UTF-8, a byte-order mark allowed) with the header columns
``scene, observable, value, uncertainty`` and optional ``kind`` (``eq``, ``le``, ``ge``) and ``note``,
read strictly (:func:`load_targets`: extra or missing fields, non-numbers, duplicate or conflicting
rows are one-line errors naming the line and column). Scenes are written ``none``, ``one-door:4:6``,
``two-door:4:8`` (layout, d, w in agent diameters) or as any registered family's scene spec
(:mod:`evacgym.runs.scenes`: ``obstacle:distance=1.5:radius=0.3``, defaults for the parameters not
given); observables are those of :data:`OBSERVABLES`, except those a layout does not have
(:func:`undefined_observables`: no density or vestibule-door blocking without a vestibule).

Search: Optuna ask/tell (``--searcher tpe``, ``random`` or ``grid``; the project's own searchers
only know (d, w)), each trial on ``--seeds`` common initial conditions (seeds ``0..k-1``, the
same for every trial, so differences between trials are not seed noise). The objective is noisy,
so replication is adaptive: a trial that beats the incumbent is re-evaluated on ``--seeds`` more
seeds (up to ``--max-seeds``) before it may replace it, and the incumbent is compared at its own
seed count. At the end the ``--top`` best trials and the ``--compare`` readings are evaluated on
``--final-seeds`` seeds; their residuals and 95 % CIs are reported, and a one-factor-at-a-time
sensitivity table varies each searched option of the best reading over its range (``--sens-seeds``).

Simulations are sweep tasks (:class:`evacgym.runs.sweep.Task`, the reading passed as a JSON
file in ``<out>/readings/``) run by an executor of :mod:`evacgym.runs.executors`: by default
in this process as batches of :func:`evacgym.sfm.batch.simulate_many` on ``--workers`` threads;
with ``--scheduler ADDRESS`` (or ``local``) on a Dask cluster, as ``evacgym sweep`` does (the
workers must import evacgym and see ``--out``). A run depends only on its task, so both give the
same results. Every finished run is appended to ``<out>/runs.jsonl`` (keyed by reading options,
scene, seed and numerics) as one whole line (one ``O_APPEND`` write under a lock, fsynced; a torn
last line is cut off with a warning and its run done again); a rerun with the same arguments
replays the same trials from that store and simulates only what is missing (resume), and
calibrations running at once on one ``--out`` share the runs through claims (each run simulated
and stored once). Every argument and output path is checked before the first simulation; a
symlink in ``--out`` that leads out of it is refused. Outputs, each written atomically:
``calibration.json`` (everything), ``best_reading.json`` (usable as ``--reading``),
``calibration.md`` (tables) and ``calibration.png``, ``sensitivity.png``.

The package splits the command: :mod:`~evacgym.studies.calibrate.config` (:class:`Config`, every
argument checked), this module (targets, the :class:`Calibrator` and :func:`run`, which evaluates
or searches and returns a :class:`Result`; it writes only the run store), :mod:`~evacgym.studies.calibrate.report`
(:func:`~evacgym.studies.calibrate.report.write`: JSON, Markdown, figures) and
:mod:`~evacgym.studies.calibrate.cli` (arguments, output checks, the command).

Example::

    evacgym calibrate --base paper-literal --option kappa_w_exit=0:1 --option kappa_w_panel=0:1 \\
        --option wall_ends=true,false --budget 16 --seeds 4 --final-seeds 20 --out calib/
"""

from __future__ import annotations

import contextlib
import csv
import errno
import fcntl
import hashlib
import itertools
import json
import math
import os
import pathlib
import socket
import time
import uuid
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Iterator, Sequence

from ..._fileio import atomic_write_json
from ...sfm.paper_families import BARE_ROOM, ONE_DOOR, PAPER_FAMILIES, TWO_DOOR
from ...sfm.readings import CATEGORICAL_OPTIONS, CONTINUOUS_OPTIONS, READING_OPTIONS, Reading
from ...runs.stats import mean_ci
from ...runs.store import process_alive
from .config import check_int as _check_int  # noqa: F401  (re-exported)

if TYPE_CHECKING:
    from .config import Config

__all__ = ["Target", "SearchSpace", "PAPER_TARGETS", "OBSERVABLES", "UNDEFINED_OBSERVABLES", "parse_scene",
           "parse_scene_values", "undefined_observables",
           "load_targets", "parse_option", "Calibrator", "RunFailure", "check_inside", "Result", "run", "objective"]

#: Observables a target may name (keys of a run's measurements).
OBSERVABLES = ("flow", "mean_inner_density", "p_block_exit", "p_block_vestibule_door", "p_block_inside_vestibule",
               "mean_overlap")

#: Observables a layout does not have (the run reports no value): ``none`` has no vestibule,
#: ``one-door`` no inner vestibule door.
UNDEFINED_OBSERVABLES: dict[str, tuple[str, ...]] = {
    BARE_ROOM.name: ("mean_inner_density", "p_block_vestibule_door", "p_block_inside_vestibule"),
    ONE_DOOR.name: ("p_block_inside_vestibule",),
    TWO_DOOR.name: (),
}


#: Run settings a scene may carry after ``@`` (``one-door:4:6@vd=3,n=600,tl=600``): key → (run field, range).
SCENE_SETTINGS: dict[str, tuple[str, str]] = {"vd": ("v_d", "(0, 20] m/s"), "n": ("n_agents", "[1, 100000]"),
                                              "tl": ("time_limit", "(0, 1e5] s")}


def split_scene(text: str) -> tuple[str, dict[str, float | int]]:
    """``"one-door:4:6@vd=3,n=600,tl=600"`` → ``("one-door:4:6", {"v_d": 3.0, "n_agents": 600,
    "time_limit": 600.0})``: the scene and the run settings it fixes (the others are the
    calibration's ``--vd``, ``--n``, ``--time-limit``). Without ``@`` the settings are ``{}``."""
    base, sep, rest = str(text).strip().partition("@")
    out: dict[str, float | int] = {}
    if not sep:
        return base, out
    for item in rest.split(","):
        key, eq, val = (x.strip() for x in item.partition("="))
        if key not in SCENE_SETTINGS or not eq:
            raise ValueError(f"scene {text!r}: after '@' give comma-separated settings vd=V_D, n=N, tl=TIME_LIMIT, "
                             f"got {item.strip()!r}")
        field, rng = SCENE_SETTINGS[key]
        if field in out:
            raise ValueError(f"scene {text!r}: setting {key} given twice")
        try:
            v = float(val)
        except ValueError:
            raise ValueError(f"scene {text!r}: {key} must be a number in {rng}, got {val!r}") from None
        ok = {"v_d": 0 < v <= 20, "n_agents": v == int(v) and 1 <= v <= 100_000,
              "time_limit": 0 < v <= 1e5}[field] if math.isfinite(v) else False
        if not ok:
            raise ValueError(f"scene {text!r}: {key} must be {'an integer ' if key == 'n' else ''}in {rng}, got {val!r}")
        out[field] = int(v) if field == "n_agents" else v
    return base, out


def scene_with(text: str, **settings: float | int | None) -> str:
    """``text`` with the settings (``v_d``, ``n_agents``, ``time_limit``; ``None``: not given) that it
    does not fix itself appended after ``@``, in the order ``vd, n, tl``."""
    base, have = split_scene(text)
    fields = {f: k for k, (f, _) in SCENE_SETTINGS.items()}
    unknown = set(settings) - set(fields)
    if unknown:
        raise ValueError(f"unknown scene setting(s) {sorted(unknown)}; known: {', '.join(fields)}")
    merged = {**{k: v for k, v in settings.items() if v is not None}, **have}
    if not merged:
        return base
    text = base + "@" + ",".join(f"{fields[f]}={merged[f]:g}" for f in fields if f in merged)
    split_scene(text)  # checks the ranges
    return text


def parse_scene_values(text: str) -> tuple[str, dict[str, float]]:
    """``(family, values)`` of a scene (:func:`evacgym.runs.scenes.parse_scene_spec`: ``none``,
    ``one-door:4:6``, ``obstacle:distance=1.5:radius=0.3``, any registered family), every parameter
    filled in (the family's defaults for those not given); run settings after ``@``
    (:func:`split_scene`) are checked and left out. The paper's vestibule scenes must give ``d`` and ``w``."""
    from ...runs.scenes import parse_scene_spec
    from ...sfm.families import family_names, get_family

    base, _ = split_scene(text)
    name = base.split(":")[0].strip()
    if name not in family_names():
        raise ValueError(f"scene must be 'none', 'one-door:d:w', 'two-door:d:w' or another registered family "
                         f"FAMILY[:VALUE...][:NAME=VALUE...] ({', '.join(family_names())}), got {text!r}")
    fam, given = parse_scene_spec(base)
    if fam in (ONE_DOOR.name, TWO_DOOR.name) and set(given) != {"d", "w"}:
        raise ValueError(f"scene {text!r}: a vestibule scene needs d and w, e.g. 'one-door:4:6'")
    return fam, get_family(fam).values(given)


def parse_scene(text: str) -> tuple[str, float | None, float | None]:
    """``"none"`` / ``"none:w"`` / ``"one-door:d:w"`` / ``"two-door:d:w"`` → ``(layout, d, w)``
    (``None`` for a parameter the family does not have; a family's other parameters are in
    :func:`parse_scene_values`); run settings after ``@`` (:func:`split_scene`) are checked and left out."""
    fam, values = parse_scene_values(text)
    return fam, values.get("d"), values.get("w")


def scene_identity(text: str) -> tuple:
    """What makes two scene names the same runs: the family, its full values and the scene's own
    settings (``none`` = ``none:4``, ``one-door:4:6`` = ``one-door:4.0:6``)."""
    fam, values = parse_scene_values(text)
    return (fam, tuple(values.items())), tuple(sorted(split_scene(text)[1].items()))


def undefined_observables(family: str) -> tuple[str, ...]:
    """Observables a family's runs do not report: :data:`UNDEFINED_OBSERVABLES` for the paper's,
    else the blocking kinds it lacks and the density without a density region."""
    if family in UNDEFINED_OBSERVABLES:
        return UNDEFINED_OBSERVABLES[family]
    from ...sfm.families import get_family

    fam = get_family(family)
    out = [] if fam.density_region is not None else ["mean_inner_density"]
    out += [o for o in OBSERVABLES if o.startswith("p_block_") and o[len("p_block_"):] not in fam.blocking_kinds]
    return tuple(out)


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
    #: A name for reports (a target file's ``id``; empty: ``scene observable``).
    id: str = ""

    @property
    def scenes(self) -> tuple[str, ...]:
        """The scenes whose runs the target needs."""
        return (self.scene,)

    @property
    def label(self) -> str:
        return self.id or f"{self.scene} {self.observable}"

    def __post_init__(self) -> None:
        parse_scene(self.scene)
        if self.observable not in OBSERVABLES:
            raise ValueError(f"observable must be one of {OBSERVABLES}, got {self.observable!r}")
        if not (math.isfinite(self.value) and math.isfinite(self.uncertainty) and self.uncertainty > 0):
            raise ValueError(f"target {self.scene} {self.observable}: value must be finite and uncertainty > 0, "
                             f"got {self.value!r} ± {self.uncertainty!r}")
        if self.kind not in ("eq", "le", "ge"):
            raise ValueError(f"target kind must be 'eq', 'le' or 'ge', got {self.kind!r}")
        lay, values = parse_scene_values(self.scene)
        from ...sfm import make_layout

        try:
            make_layout(lay, **values)
        except ValueError as exc:
            raise ValueError(f"scene {self.scene!r}: {exc}") from None
        undefined = undefined_observables(lay)
        if self.observable in undefined:
            why = {BARE_ROOM.name: "it has no vestibule", ONE_DOOR.name: "it has no inner vestibule door"}.get(
                lay, "its runs do not report it")
            raise ValueError(f"target {self.scene} {self.observable}: not defined for layout {lay!r} ({why}); "
                             f"observables of {lay!r}: {', '.join(o for o in OBSERVABLES if o not in undefined)}")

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
    Target(BARE_ROOM.name, "flow", 6.5, 0.65, note="J ≈ 6.5 p/s without vestibule"),
    Target(f"{ONE_DOOR.name}:4:6", "flow", 11.0, 1.1, note="best 1-door d = 4, w = 6, J ≈ 11 p/s"),
    Target(f"{TWO_DOOR.name}:4:8", "flow", 11.0, 1.1, note="best 2-doors d = 4, w = 8, J ≈ 11 p/s"),
    Target(f"{ONE_DOOR.name}:4:6", "mean_inner_density", 2.5, 0.5, note="ρ ≈ 2.5 p/m² at the optimum"),
    Target(f"{ONE_DOOR.name}:4:6", "p_block_exit", 0.2, 0.1, kind="le", note="exit BC < 0.2 for w ≤ 6 (d = 4)"),
)


#: Columns of a targets CSV: required, then optional.
TARGET_COLUMNS = ("scene", "observable", "value", "uncertainty")
TARGET_OPTIONAL_COLUMNS = ("kind", "note")


def _csv_number(where: str, column: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{where}, column {column}: expected a number (decimal point '.'), got {text!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{where}, column {column}: expected a finite number, got {text!r}")
    return v


def load_targets(spec: str) -> tuple:
    """``"paper"`` (:data:`PAPER_TARGETS`), ``"paper-landscape"``
    (:data:`evacgym.studies.calibrate.targets.PAPER_LANDSCAPE`: value and shape targets),
    ``"paper-landscape-core"`` (its d = 4 part, :data:`~evacgym.studies.calibrate.targets.PAPER_LANDSCAPE_CORE`), a ``.json`` or
    ``.toml`` target file (:func:`evacgym.studies.calibrate.targets.load_target_file`: value and shape
    targets) or a CSV path of value targets, read strictly.

    The CSV (UTF-8, a byte-order mark allowed) has a header with the columns ``scene, observable,
    value, uncertainty`` and optionally ``kind`` (``eq``/``le``/``ge``, empty: ``eq``) and ``note``,
    in any order. A row with more fields than the header (e.g. a decimal comma ``6,5``) or fewer, a
    value that is not a number, an unknown column, a duplicate row and two rows for the same scene
    and observable are errors (``ValueError`` naming the line, 1-based, and the column). Blank lines
    are skipped. Scenes are compared as parsed (``one-door:4:6`` = ``one-door:4.0:6``).
    """
    if spec == "paper":
        return PAPER_TARGETS
    if spec in ("paper-landscape", "paper-landscape-core") or pathlib.Path(spec).suffix.lower() in (".json", ".toml"):
        from .targets import PAPER_LANDSCAPE, PAPER_LANDSCAPE_CORE, load_target_file

        if spec.startswith("paper-landscape"):
            return PAPER_LANDSCAPE if spec == "paper-landscape" else PAPER_LANDSCAPE_CORE
        return load_target_file(spec)
    path = pathlib.Path(spec)
    if not path.is_file():
        raise ValueError(f"--targets must be 'paper', 'paper-landscape', 'paper-landscape-core', a .json/.toml target "
                         f"file or a CSV file, "
                         f"got {spec!r}")
    name = path.name
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            rows = [(reader.line_num, row) for reader in [csv.reader(f, strict=True)] for row in reader]
    except UnicodeDecodeError as exc:
        raise ValueError(f"{name}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except csv.Error as exc:
        raise ValueError(f"{name}: not a valid CSV file: {exc}") from None
    rows = [(n, r) for n, r in rows if any(c.strip() for c in r)]
    if not rows:
        raise ValueError(f"{name}: empty file; need a header scene,observable,value,uncertainty[,kind][,note]")
    hline, header = rows[0]
    header = [h.strip() for h in header]
    allowed = TARGET_COLUMNS + TARGET_OPTIONAL_COLUMNS
    for i, h in enumerate(header):
        if h not in allowed:
            raise ValueError(f"{name} line {hline} (header), column {i + 1}: unknown column {h!r}; allowed: "
                             f"{', '.join(allowed)}")
        if header.index(h) != i:
            raise ValueError(f"{name} line {hline} (header): column {h!r} given twice")
    missing = [c for c in TARGET_COLUMNS if c not in header]
    if missing:
        raise ValueError(f"{name} line {hline} (header): missing column(s) {', '.join(missing)}; need "
                         f"{', '.join(TARGET_COLUMNS)}[, kind][, note]")
    out: list[Target] = []
    seen: dict[tuple, tuple[int, Target]] = {}
    for line, raw in rows[1:]:
        where = f"{name} line {line}"
        if len(raw) > len(header):
            raise ValueError(f"{where}, column {len(header) + 1}: {len(raw)} fields but the header has {len(header)}, "
                             f"the last {header[-1]!r} (a decimal comma? write numbers with '.', or quote a field "
                             "that holds a comma)")
        if len(raw) < len(header):
            raise ValueError(f"{where}, column {header[len(raw)]}: missing ({len(raw)} fields but the header has "
                             f"{len(header)}: {', '.join(header)})")
        row = {h: c.strip() for h, c in zip(header, raw)}
        for c in ("scene", "observable"):
            if not row[c]:
                raise ValueError(f"{where}, column {c}: empty")
        try:
            scene = parse_scene(row["scene"])
        except ValueError as exc:
            raise ValueError(f"{where}, column scene: {exc}") from None
        if row["observable"] not in OBSERVABLES:
            raise ValueError(f"{where}, column observable: must be one of {', '.join(OBSERVABLES)}, "
                             f"got {row['observable']!r}")
        value = _csv_number(where, "value", row["value"])
        unc = _csv_number(where, "uncertainty", row["uncertainty"])
        if unc <= 0:
            raise ValueError(f"{where}, column uncertainty: must be > 0, got {row['uncertainty']!r}")
        kind = row.get("kind") or "eq"
        if kind not in ("eq", "le", "ge"):
            raise ValueError(f"{where}, column kind: must be eq, le or ge (or empty), got {kind!r}")
        try:
            t = Target(row["scene"], row["observable"], value, unc, kind, row.get("note") or "")
        except ValueError as exc:
            col = "observable" if "not defined" in str(exc) else "scene"
            raise ValueError(f"{where}, column {col}: {exc}") from None
        k = (scene_identity(t.scene), t.observable)
        if k in seen:
            first, other = seen[k]
            if (other.value, other.uncertainty, other.kind) == (t.value, t.uncertainty, t.kind):
                raise ValueError(f"{where}, columns scene, observable: duplicates line {first} ({t.scene}, "
                                 f"{t.observable}); give each target once")
            raise ValueError(f"{where}, columns scene, observable: conflicts with line {first}, another target for "
                             f"{t.scene}, {t.observable}; keep one")
        seen[k] = (line, t)
        out.append(t)
    if not out:
        raise ValueError(f"{name}: no targets (only a header)")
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


def _per_seed(rows: Sequence[dict], observable: str) -> list:
    """The per-seed values of ``observable`` in ``rows`` for the shape-target scoring; the flow of an
    ok run that did not finish is its censored bounds (:func:`~evacgym.studies.calibrate.targets.censored_flow`)."""
    from .targets import censored_flow

    out = []
    for r in rows:
        v = r.get(observable)
        if (observable == "flow" and v is None and r.get("status") == "ok" and r.get("finished") is False
                and r.get("n_agents") and r.get("time_limit")):
            v = censored_flow(r["n_agents"], r["time_limit"])
        out.append(v)
    return out


def objective(targets: Sequence[Target], means: dict[tuple[str, str], float | None]) -> float:
    """χ² of the targets given the means ``{(scene, observable): mean}``."""
    return float(sum(t.residual(means.get((t.scene, t.observable))) ** 2 for t in targets))


def _rkey(options: dict) -> str:
    return json.dumps(options, sort_keys=True, separators=(",", ":"))


#: The engine version whose run keys hash no version: the rows of every store written before the version
#: entered the key were engine 0.2.0's (rows since record ``engine_version``; other versions hash it).
UNKEYED_ENGINE = "0.2.0"

#: Files and folders a calibration writes in its output folder.
STORE_NAME, LOCK_NAME, CLAIMS_NAME, READINGS_DIR = "runs.jsonl", ".calibrate.lock", "claims.json", "readings"
OUTPUT_NAMES = ("calibration.json", "best_reading.json", "calibration.md", "calibration.png", "sensitivity.png",
                "targets_report.json", "targets_report.md")


def check_inside(out: pathlib.Path, path: pathlib.Path) -> pathlib.Path:
    """``path`` (in the output folder ``out``) unless it is a symlink, or lies below one, that leads
    out of ``out``: writing there would change a foreign file (``ValueError``, one line)."""
    root = out.resolve()
    real = path.resolve()
    if real != root and root not in real.parents:
        raise ValueError(f"{path} is a symlink to {real}, outside the output folder {out}; refusing to write "
                         "through it (remove the link or choose another --out)")
    return path


class RunFailure(RuntimeError):
    """Runs that could not be done (a worker died, an exception), after the executor's retries."""


class Calibrator:
    """Evaluates readings on scenes × seeds with a run store, and runs the search.

    The run store ``<out>/runs.jsonl`` holds one JSON line per run. Each line is appended with a
    single ``os.write`` on an ``O_APPEND`` descriptor under an exclusive ``flock`` of
    ``<out>/.calibrate.lock`` and fsynced, so a line is whole or absent; a torn last line (a writer
    killed mid-write, a full disk) is cut off, with a warning, before the next append and when the
    store is opened, and its run is simply done again. Concurrent calibrations on one ``out`` share
    the work through claims (``<out>/claims.json``, read and written under the same lock): a run is
    claimed before it is simulated and released once its line is stored; a run another live process
    (or another :class:`Calibrator`) holds is waited for, and a claim of a dead process is taken
    over (:func:`evacgym.runs.store.process_alive`). Every run is therefore stored once.

    Args:
        targets: the targets.
        base: the reading whose other options stay fixed.
        space: the options to fit.
        out: output directory (holds the run store ``runs.jsonl``).
        n_agents, v_d, time_limit, dt, integrator: the runs' settings (``time_limit``, ``dt`` in s).
        workers: threads of the in-process batch executor (when ``executor`` is not given).
        executor: an executor of :mod:`evacgym.runs.executors` (e.g. a
            :class:`~evacgym.runs.executors.DaskExecutor`); default
            :class:`~evacgym.runs.executors.BatchExecutor` on ``workers`` threads. Runs are
            sweep tasks whose ``reading`` option is a JSON file in ``<out>/readings/`` (so remote
            workers must see ``out``); a run's result depends only on its task, so every executor
            gives the same results.
        runner: replaces the simulations (tests): ``runner(reading, scenes, seeds) -> list[dict]``.
        poll_s: how often [s] to look for runs another process holds.
        log: where progress lines go.
    """

    def __init__(self, targets: Sequence[Target], base: Reading, space: SearchSpace, out: str | os.PathLike, *,
                 n_agents: int = 200, v_d: float = 6.0, time_limit: float = 120.0, dt: float | None = None,
                 integrator: str | None = None, workers: int = 1, executor: Any = None,
                 runner: Callable[[Reading, list[str], list[int]], list[dict]] | None = None,
                 poll_s: float = 0.5, log: Callable[[str], None] = print) -> None:
        self.targets = tuple(targets)
        self.base = base
        self.space = space
        self.out = pathlib.Path(out)
        if self.out.exists() and not self.out.is_dir():
            raise ValueError(f"--out {str(self.out)!r} is a file, not a folder")
        self.out.mkdir(parents=True, exist_ok=True)
        self.n_agents, self.v_d, self.time_limit = int(n_agents), float(v_d), float(time_limit)
        self.dt, self.integrator, self.workers = dt, integrator, int(workers)
        self.executor = executor
        self.runner = runner
        self.poll_s = float(poll_s)
        self.log = log
        self.scenes = sorted({s for t in self.targets for s in t.scenes})
        for name in (STORE_NAME, LOCK_NAME, CLAIMS_NAME, READINGS_DIR):
            check_inside(self.out, self.out / name)
        self.store_path = self.out / STORE_NAME
        self.lock_path = self.out / LOCK_NAME
        self.claims_path = self.out / CLAIMS_NAME
        self.cache: dict[str, dict] = {}
        self.simulated = 0
        self.sim_wall_s = 0.0
        #: Runs another process stored while this one waited for them.
        self.by_other = 0
        #: This calibrator's identity in the claims: (host, pid, token).
        self.owner = (socket.gethostname(), os.getpid(), uuid.uuid4().hex[:12])
        self._offset = 0
        with self._locked():
            self._repair()
            self._refresh()

    # ------------------------------------------------------------------ the store
    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        """Hold the output folder's lock (``flock``, exclusive) for store appends and claims."""
        fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)  # releases the lock

    def _repair(self) -> None:
        """Cut a torn last line off the store (call with the lock held: no writer is mid-line)."""
        try:
            size = self.store_path.stat().st_size
        except FileNotFoundError:
            return
        if size == 0:
            return
        with self.store_path.open("rb+") as f:
            f.seek(size - 1)
            if f.read(1) == b"\n":
                return
            keep = size
            while keep > 0:  # find the end of the last whole line
                step = min(keep, 65536)
                f.seek(keep - step)
                chunk = f.read(step)
                i = chunk.rfind(b"\n")
                if i >= 0:
                    keep = keep - step + i + 1
                    break
                keep -= step
            f.truncate(keep)
            f.flush()
            os.fsync(f.fileno())
        self._offset = min(self._offset, keep)
        warnings.warn(f"{self.store_path}: cut off a torn last line ({size - keep} bytes, a run of an interrupted "
                      "calibration); that run is done again", RuntimeWarning, stacklevel=3)

    def _refresh(self) -> None:
        """Read the whole lines appended to the store since the last read (by any process)."""
        try:
            with self.store_path.open("rb") as f:
                f.seek(self._offset)
                data = f.read()
        except FileNotFoundError:
            return
        end = data.rfind(b"\n") + 1  # a line being written is read next time
        bad = 0
        for line in data[:end].splitlines():
            if not line.strip():
                continue
            try:
                row = json.loads(line)
                self.cache[row["key"]] = row
            except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError):
                bad += 1
        if bad:
            warnings.warn(f"{self.store_path}: skipped {bad} unreadable line(s); their runs are done again",
                          RuntimeWarning, stacklevel=3)
        self._offset += end

    def _append(self, row: dict) -> None:
        """Store one run: one whole line, one ``os.write`` (``O_APPEND``), fsynced, under the lock."""
        data = (json.dumps(row, sort_keys=True) + "\n").encode()
        with self._locked():
            self._repair()
            fd = os.open(self.store_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
            try:
                n = os.write(fd, data)
                if n != len(data):  # a full disk: leave no torn line behind
                    self._repair()
                    raise OSError(errno.ENOSPC, f"short write to the run store ({n} of {len(data)} bytes)",
                                  str(self.store_path))
                os.fsync(fd)
            finally:
                os.close(fd)
        self.cache[row["key"]] = row

    # ------------------------------------------------------------------ claims
    def _read_claims(self) -> dict[str, list]:
        try:
            return json.loads(self.claims_path.read_text())
        except FileNotFoundError:
            return {}
        except (json.JSONDecodeError, UnicodeDecodeError):
            return {}  # claims are advisory: a broken file only costs duplicate work

    def _claim(self, keys: Sequence[str]) -> tuple[list[str], list[str]]:
        """Claim the runs ``keys`` not in the store: ``(claimed, held by another live claimant)``."""
        host, pid, token = self.owner
        with self._locked():
            self._repair()
            self._refresh()
            claims = self._read_claims()
            mine, taken = [], []
            for k in keys:
                if k in self.cache:
                    continue
                c = claims.get(k)
                if c is not None and tuple(c[:3]) != self.owner and process_alive(c[0], int(c[1])):
                    taken.append(k)
                    continue
                claims[k] = [host, pid, token]
                mine.append(k)
            if mine:
                atomic_write_json(self.claims_path, claims, indent=None)
        return mine, taken

    def _release(self, keys: Sequence[str]) -> None:
        if not keys:
            return
        with self._locked():
            claims = self._read_claims()
            drop = [k for k in keys if k in claims and tuple(claims[k][:3]) == self.owner]
            if drop:
                for k in drop:
                    del claims[k]
                atomic_write_json(self.claims_path, claims, indent=None)

    # ------------------------------------------------------------------ runs
    def _numerics(self, scene: str | None = None) -> dict:
        """The run settings of ``scene``: the calibration's, except those the scene fixes after ``@``."""
        out = {"n_agents": self.n_agents, "v_d": self.v_d, "time_limit": self.time_limit, "dt": self.dt,
               "integrator": self.integrator}
        if scene is not None:
            out.update(split_scene(scene)[1])
        return out

    def _key(self, reading: Reading, scene: str, seed: int) -> str:
        # the scene without its settings, and the effective settings: "none@vd=6" with --vd 6 is "none";
        # and the engine version, so that a store never mixes two (engine 0.2.0's rows, written before the
        # version entered the key, hash none: their keys stay valid under 0.2.0 and only there)
        from ...runs.sweep import engine_version

        version = engine_version()
        blob = _rkey({"o": reading.options(), "s": split_scene(scene)[0], "k": int(seed), **self._numerics(scene),
                      **({"engine": version} if version != UNKEYED_ENGINE else {})})
        return hashlib.sha1(blob.encode()).hexdigest()[:20]

    def reading_file(self, reading: Reading) -> pathlib.Path:
        """The reading's JSON file in ``<out>/readings/`` (named by its options; written once)."""
        opts = reading.options()
        h = hashlib.sha1(_rkey(opts).encode()).hexdigest()[:16]
        path = self.out / READINGS_DIR / f"{h}.json"
        if not path.is_file():
            atomic_write_json(path, {"reading": {"name": f"calibrate-{h}", "justification": "a calibration trial",
                                                 **opts}})
        return path.resolve()

    def tasks(self, reading: Reading, scenes: Sequence[str], seeds: Sequence[int]) -> list:
        """The sweep tasks (:class:`evacgym.runs.sweep.Task`) of ``reading`` on ``scenes[i]``, ``seeds[i]``."""
        from ...runs.scenes import split_design
        from ...runs.sweep import Task, engine_default_dt, engine_version

        opts = {"reading": str(self.reading_file(reading))}
        if self.integrator is not None:
            opts["integrator"] = self.integrator
        dt = float(self.dt) if self.dt is not None else engine_default_dt()
        version = engine_version()
        out = []
        for s, k in zip(scenes, seeds):
            lay, values = parse_scene_values(s)
            d, w, design = split_design(values)  # design: () for the paper's families (their tasks as before)
            num = self._numerics(s)
            out.append(Task(layout=lay, d=d, w=w, v_d=float(num["v_d"]), n_agents=int(num["n_agents"]),
                            seed=int(k), dt=dt, time_limit=float(num["time_limit"]),
                            options=tuple(sorted(opts.items())), engine_version=version, design=design))
        return out

    def _executor(self) -> Any:
        if self.executor is None:
            from ...runs.executors import BatchExecutor

            self.executor = BatchExecutor(threads=self.workers)
        return self.executor

    @staticmethod
    def _row_of(sweep_row: dict) -> dict:
        """A calibrate row (status and observables) from a sweep row."""
        if sweep_row.get("status") != "ok":
            return {"status": "error", "error": sweep_row.get("error"), **{k: None for k in OBSERVABLES}}
        return {"status": "ok", "finished": bool(sweep_row["finished"]), **{k: sweep_row.get(k) for k in OBSERVABLES}}

    def _simulate(self, reading: Reading, need: list[tuple[str, int]], store: Callable[[str, int, dict], None]) -> None:
        """Run ``need`` (scene, seed) of ``reading``, storing each run as it arrives."""
        if self.runner is not None:
            rows = self.runner(reading, [s for s, _ in need], [k for _, k in need])
            for (s, k), row in zip(need, rows):
                store(s, k, row)
            return
        from ...runs.executors import TaskFailure

        tasks = self.tasks(reading, [s for s, _ in need], [k for _, k in need])
        where = {t.key: sk for t, sk in zip(tasks, need)}
        failed = []
        for task, outcome in self._executor().run(tasks):
            s, k = where[task.key]
            if isinstance(outcome, TaskFailure):
                failed.append(f"{s} seed {k}: {outcome.error.splitlines()[0] if outcome.error else '?'}")
                continue
            store(s, k, self._row_of(outcome))
        if failed:
            raise RunFailure(f"{len(failed)} run(s) of reading {reading.name!r} could not be done; first: {failed[0]}")

    def runs(self, reading: Reading, seeds: Sequence[int]) -> dict[str, list[dict]]:
        """The runs of ``reading`` on every target scene and ``seeds``: from the store, simulated
        here, or (held by another calibration on the same ``out``) waited for."""
        want = {self._key(reading, s, k): (s, int(k)) for s in self.scenes for k in seeds}

        from ...runs.sweep import engine_version

        def store(s: str, k: int, row: dict) -> None:
            key = self._key(reading, s, k)
            self._append({"key": key, "scene": s, "seed": int(k), "options": reading.options(),
                          **self._numerics(s), "engine_version": engine_version(), **row})
            self._release([key])

        waited = False
        while True:
            missing = [key for key in want if key not in self.cache]
            if not missing:
                break
            mine, taken = self._claim(missing)
            if mine:
                need = [want[key] for key in mine]
                t0 = time.perf_counter()
                try:
                    self._simulate(reading, need, store)
                finally:
                    self.sim_wall_s += time.perf_counter() - t0
                    self._release(mine)
                self.simulated += sum(1 for key in mine if key in self.cache)
            elif taken:
                if not waited:
                    self.log(f"waiting for {len(taken)} run(s) another calibration on {self.out} is doing")
                    waited = True
                time.sleep(self.poll_s)
                with self._locked():
                    self._refresh()
                self.by_other += sum(1 for key in taken if key in self.cache)
        return {s: [self.cache[self._key(reading, s, k)] for k in seeds] for s in self.scenes}

    def evaluate(self, reading: Reading, n_seeds: int) -> dict:
        """Means, 95 % CIs, residuals, shape-target scores and the objective of ``reading`` over seeds
        ``0..n_seeds-1``: ``chi2`` = Σ value r² + Σ shape penalties
        (:func:`evacgym.studies.calibrate.targets.score_shape`)."""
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
        values = [t for t in self.targets if isinstance(t, Target)]
        for t in values:
            m = means.get((t.scene, t.observable))
            st = stats.get(f"{t.scene}|{t.observable}", {})
            res.append({"scene": t.scene, "observable": t.observable, "target": t.value, "kind": t.kind,
                        "uncertainty": t.uncertainty, "mean": m, "ci": st.get("ci"), "residual": t.residual(m),
                        "rel_error": None if m is None else (m - t.value) / t.value})
        chi2_value = objective(values, means)
        shape = []
        if len(values) < len(self.targets):
            from .targets import score_shape

            def per_seed(scene: str, obs: str) -> list:
                return _per_seed(runs[scene], obs)

            shape = [score_shape(t, per_seed) for t in self.targets if not isinstance(t, Target)]
        penalty = float(sum(s["penalty"] for s in shape))
        return {"reading": reading.to_dict(), "n_seeds": n_seeds, "chi2": chi2_value + penalty,
                "chi2_value": chi2_value, "shape_penalty": penalty, "targets": res, "shape": shape,
                "stats": stats}

    def score(self, reading: Reading, n_seeds: int, seed_base: int = 0) -> list[dict]:
        """The report: every target of ``reading`` on seeds ``seed_base .. seed_base + n_seeds - 1``
        scored met / not met / undecided / no data with its numbers
        (:mod:`evacgym.studies.calibrate.targets`), in target order. A ``seed_base`` above every
        seed a calibration used scores a fitted reading on seeds it never saw."""
        from .targets import score_shape, score_value

        runs = self.runs(reading, list(range(seed_base, seed_base + n_seeds)))

        def per_seed(scene: str, obs: str) -> list:
            return _per_seed(runs[scene], obs)

        return [score_value(t, per_seed(t.scene, t.observable)) if isinstance(t, Target) else score_shape(t, per_seed)
                for t in self.targets]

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
    out = {"chi2": ev["chi2"], "n_seeds": ev["n_seeds"], "shape_penalty": ev.get("shape_penalty", 0.0),
           "shape_met": sum(s["status"] == "met" for s in ev.get("shape", ()))}
    for t in ev["targets"]:
        out[f"{t['scene']}|{t['observable']}"] = {"mean": t["mean"], "ci": t["ci"]}
    return out


@dataclass
class Result:
    """What :func:`run` found: ``data`` is the content of ``calibration.json`` (or, with
    ``score_only``, of ``targets_report.json``)."""

    data: dict
    score_only: bool = False


def _preflight(cal: Calibrator, readings: Sequence[Reading]) -> None:
    """The engine's own input checks on every scene and reading (one step, two agents each)."""
    from ...runs.sweep import preflight

    if cal.runner is not None:
        return
    for r in readings:
        preflight(cal.tasks(r, cal.scenes, [0] * len(cal.scenes)))


def _score_only(config: "Config", cal: Calibrator, reading: Reading, t0: float) -> dict:
    """``--score-only``: the report of ``reading`` on ``config.seeds`` seeds."""
    from .targets import STATUSES

    records = cal.score(reading, config.seeds, config.seed_base)
    vals = [r for r in records if r["kind"] == "value"]
    shape = [r for r in records if r["kind"] != "value"]
    return {"targets_spec": config.targets, "reading": reading.to_dict(), "n_seeds": config.seeds,
            **({"seed_base": config.seed_base} if config.seed_base else {}),
            "settings": config.settings,
            "objective": float(sum(r["penalty"] for r in records)),
            "chi2_value": float(sum(r["penalty"] for r in vals)),
            "shape_penalty": float(sum(r["penalty"] for r in shape)),
            "counts": {s: sum(r["status"] == s for r in records) for s in STATUSES},
            "targets": records, "scenes": len(cal.scenes), "simulated": cal.simulated, "by_other": cal.by_other,
            "sim_wall_s": cal.sim_wall_s, "wall_s": time.perf_counter() - t0}


def _calibrate(config: "Config", cal: Calibrator, t0: float) -> dict:
    """The search, the final evaluation of the best trials and the compared readings, and the
    sensitivity table: the content of ``calibration.json``."""
    targets, base, space, extra = config.target_list, config.base_reading, config.space, config.extra
    search = {"trials": [], "incumbent": None}
    if space.names and config.budget > 0:
        search = cal.search(budget=config.budget, seeds=config.seeds, max_seeds=config.max_seeds,
                            searcher=config.searcher, seed=config.seed, grid_points=config.grid_points)
    # the incumbent first, then the next best trials (distinct values) by their search χ²
    ranked, seen = [], set()
    inc = search["incumbent"]
    for t in ([inc] if inc else []) + sorted(search["trials"], key=lambda t: (t["chi2"], -t["n_seeds"])):
        k = _rkey(t["values"])
        if k not in seen:
            seen.add(k)
            ranked.append(t)
    cands = [cal.reading_of(t["values"], config.name if i == 0 else f"{config.name}-{i + 1}")
             for i, t in enumerate(ranked[: config.top])] or [base]
    final = [cal.evaluate(r, config.final_seeds) for r in cands]
    final.sort(key=lambda e: e["chi2"])
    for e in final[1:]:  # the best keeps --name
        if e["reading"]["name"] == config.name:
            e["reading"]["name"] = final[0]["reading"]["name"]
    final[0]["reading"]["name"] = config.name
    best = Reading.from_dict(final[0]["reading"])
    for r in config.compare_readings:
        final.append(cal.evaluate(r, config.final_seeds))
    sens = (cal.sensitivity(best, config.sens_seeds, extra=extra)
            if config.sens_seeds and (space.names or extra.names) else [])
    return {"targets_spec": config.targets, "targets": [t.__dict__ for t in targets if isinstance(t, Target)],
            "shape_targets": [t.to_dict() for t in targets if not isinstance(t, Target)], "base": base.name,
            "space": space.names, "sensitivity_extra": extra.names,
            "settings": {**config.settings, "seeds": config.seeds, "final_seeds": config.final_seeds,
                         "searcher": config.searcher, "budget": config.budget, "scheduler": config.scheduler},
            "search": search, "final": final, "best": best.to_dict(), "sensitivity": sens,
            "simulated": cal.simulated, "by_other": cal.by_other, "sim_wall_s": cal.sim_wall_s,
            "wall_s": time.perf_counter() - t0, "load_avg": os.getloadavg()}


def run(config: "Config", executor: Any = None, *,
        runner: Callable[[Reading, list[str], list[int]], list[dict]] | None = None) -> Result:
    """Score ``config.scored_reading`` (``config.score_only``) or run the calibration, with the run
    store in ``config.out`` (created if missing; nothing else is written: see
    :func:`evacgym.studies.calibrate.report.write`).

    ``executor`` defaults to the in-process batch executor on ``config.workers`` threads, or, with
    ``config.scheduler``, a Dask executor (:func:`evacgym.runs.executors.make_search_executor`,
    closed at the end); ``runner`` replaces the simulations (tests). Raises :class:`RunFailure`
    when runs could not be done.
    """
    t0 = time.perf_counter()
    close: Callable[[], None] = lambda: None  # noqa: E731
    if executor is None and config.scheduler:
        from ...runs.executors import make_search_executor

        executor, close = make_search_executor(config.workers, config.scheduler)  # connects (or fails) here
    try:
        cal = Calibrator(config.target_list, config.base_reading, config.space, config.out, n_agents=config.n,
                         v_d=config.vd, time_limit=config.time_limit, dt=config.dt, integrator=config.integrator,
                         workers=config.workers, executor=executor, runner=runner)
        if config.score_only:
            _preflight(cal, [config.scored_reading])
            return Result(_score_only(config, cal, config.scored_reading, t0), score_only=True)
        _preflight(cal, [config.base_reading, *config.compare_readings])
        return Result(_calibrate(config, cal, t0))
    finally:
        close()
