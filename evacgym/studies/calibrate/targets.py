"""Shape targets of ``evacgym calibrate``: statements that compare scenes, scored with confidence intervals.

A *value* target (:class:`evacgym.studies.calibrate.Target`) asks for a number. A *shape* target
(:class:`ShapeTarget`) asks for a relation between scenes of the same observable ``X``:

* ``order``: ``X(a) − X(b) >= margin`` (``margin`` signed, in the observable's unit: ``0`` "a is at
  least b", ``> 0`` "a is above b by at least", ``< 0`` "a is not below b by more than");
* ``band``: ``|X(a) − X(b)| <= x``;
* ``argmax``: over a set of scenes, the largest ``X`` is at the expected ``winner``, or at a scene
  of the winner's layout within ``tolerance`` (agent diameters; Chebyshev distance in (d, w), so
  1 = one step of the paper's lattice; for another family the largest change of one of its
  parameters, in that parameter's unit) of it. The scenes within the tolerance are the *accepted* set.

``a`` and ``b`` may each be a scene or a list of scenes: two lists of one length are paired element
by element, a single scene is paired with every scene of the other list; the statement then holds
for every pair.

Scoring (:func:`score_shape`, :func:`score_value`). Every scene is run on the same seeds
``0..k−1``, so differences are *paired*: ``D_k = X(a, seed k) − X(b, seed k)`` over the seeds where
both are defined (a flow is undefined for a run that did not finish); ``[lo, hi]`` is the 95 %
Student-t interval of the mean of ``D`` (:func:`evacgym.runs.stats.mean_ci`; unbounded with
fewer than two pairs). A target is **met** when its interval says so, **not met** when its
interval says the opposite, and **undecided** when the interval straddles the boundary
(more seeds decide it); **no data** when some pair has no seed with both values.

* ``order``: met ``lo >= margin``; not met ``hi < margin``; gap ``max(0, margin − lo)``.
* ``band``: met ``−x <= lo`` and ``hi <= x``; not met ``lo > x`` or ``hi < −x``;
  gap ``max(0, hi − x, −x − lo)``.
* ``argmax``: ``a*`` = the accepted scene with the largest mean. Met: for every scene ``s`` outside
  the accepted set, ``X(a*) − X(s)`` has ``lo > 0`` (a* significantly above all of them). Not met:
  some scene outside the accepted set is significantly above *every* accepted scene
  (``X(s) − X(a)`` has ``lo > 0`` for each accepted ``a``). Otherwise undecided. Gap
  ``max_s max(0, −lo(X(a*) − X(s)))``.
* several pairs: met when every pair is met, not met when any pair is not met, otherwise
  undecided; the gap is the largest pair gap and the reported numbers are that pair's.
* ``value`` (in the report; its objective term is the χ² residual): ``eq`` met when the mean's
  CI lies inside ``[value − u, value + u]``, not met when it misses it; ``le`` met ``hi <= value``,
  not met ``lo > value``; ``ge`` mirrored.

With fewer than two paired seeds the interval is unbounded (status undecided) and the gap is taken
at the mean.

**Unfinished runs (censored values).** A run that does not reach its evacuated fraction within the
time limit ``T`` has no flow, but a bound on it: its ``n_target`` agents would need a time
``t_e > T``, so ``0 <= J < n_target / T`` (``n_target = ⌈0.9 N⌉``). Such a value is passed as a pair
``(low, high)`` (:func:`censored_flow`) and every rule above is applied to the bounds, on the
conservative side: a difference ``X(a) − X(b)`` becomes the pair ``(a_low − b_high, a_high − b_low)``;
"met" is decided on the interval of the pessimistic ends (``lo`` of the low ends for "at least",
``hi`` of the high ends for "at most") and "not met" on the optimistic ends, so a censored run can
make a statement undecided but never met or not met by chance of where its flow would have been.
This is a valid bound: the mean of the low ends is at most the true mean, so its interval's lower
end is a 95 % lower bound of the true mean too. Exact values give both ends equal, and the rules
reduce to the ones above. Reports give ``lo`` (pessimistic) and ``hi`` (optimistic) and the number
of censored seeds. Objective (:func:`penalty`): each shape target adds ``(gap / uncertainty)²`` (0 when
met), next to the value targets' ``r²``; ``uncertainty`` defaults to :data:`DEFAULT_UNCERTAINTY`
(the value targets' 10 % of J, 20 % of ρ). No data gives ``∞``, as a value target without a mean.

Files (:func:`load_target_file`): JSON or TOML; see ``docs/fidelity.md`` §3 for the format.
:data:`PAPER_LANDSCAPE` (``--targets paper-landscape``) is SPEC §6 and the paper's sentences on the
J(w) landscape as value and shape targets, each with an ``id`` and the sentence it encodes.
"""

from __future__ import annotations

import functools
import json
import math
import pathlib
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

from ...runs.stats import mean_ci
from ...sfm.paper_families import BARE_ROOM, ONE_DOOR, TWO_DOOR
from .study import OBSERVABLES, Target, parse_scene, parse_scene_values, scene_identity, scene_with, undefined_observables

__all__ = ["ShapeTarget", "censored_flow", "SHAPE_KINDS", "KINDS", "DEFAULT_UNCERTAINTY", "score_shape", "score_value", "penalty",
           "load_target_file", "parse_target_doc", "PAPER_LANDSCAPE", "PAPER_LANDSCAPE_CORE", "STATUSES", "format_report"]

SHAPE_KINDS = ("argmax", "order", "band")
KINDS = ("value",) + SHAPE_KINDS
STATUSES = ("met", "not met", "undecided", "no data")

#: Penalty scale of a shape target per observable (its unit): 10 % of the paper's bare-room J,
#: 20 % of ρ = 2.5, the exit-blocking scale of ``--targets paper``, ~15 % of a bare-room overlap.
DEFAULT_UNCERTAINTY = {"flow": 0.65, "mean_inner_density": 0.5, "p_block_exit": 0.1, "p_block_vestibule_door": 0.1,
                       "p_block_inside_vestibule": 0.1, "mean_overlap": 0.01}

#: (scene, observable) -> per-seed values: a number, ``None`` (undefined), or ``(low, high)`` bounds (censored)
Values = Callable[[str, str], Sequence["float | None | tuple[float, float]"]]


def censored_flow(n_agents: int, time_limit: float, evac_fraction: float = 0.9) -> tuple[float, float]:
    """Bounds ``(0, n_target / T)`` [agents/s] of the flow of a run that did not finish within
    ``time_limit`` ``T`` [s] (``n_target = ⌈evac_fraction · N⌉``, as the engine counts it)."""
    n_target = max(1, math.ceil(evac_fraction * int(n_agents) - 1e-9))
    return (0.0, n_target / float(time_limit))


def _check_scene(scene: str, observable: str, where: str) -> str:
    try:
        return _checked_scene(scene, observable)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


@functools.lru_cache(maxsize=4096)
def _checked_scene(scene: str, observable: str) -> str:
    if not isinstance(scene, str) or not scene.strip():
        raise ValueError(f"a scene must be a non-empty string such as 'one-door:4:6', got {scene!r}")
    try:
        lay, values = parse_scene_values(scene)
        from ...sfm import make_layout

        make_layout(lay, **values)
    except ValueError as exc:
        raise ValueError(str(exc) if str(exc).startswith("scene") else f"scene {scene!r}: {exc}") from None
    if observable in undefined_observables(lay):
        raise ValueError(f"{observable} is not defined for layout {lay!r} (scene {scene!r})")
    return scene.strip()


@dataclass(frozen=True)
class ShapeTarget:
    """A statement comparing scenes (see the module docstring for the rules).

    Attributes:
        id: a unique name (reports).
        kind: ``argmax``, ``order`` or ``band``.
        observable: one of :data:`evacgym.studies.calibrate.OBSERVABLES`.
        a, b: ``order``/``band``: the scenes (tuples; paired element by element, or one broadcast).
        scenes: ``argmax``: the set of scenes.
        winner: ``argmax``: the expected winner (one of ``scenes``).
        tolerance: ``argmax``: accepted distance from the winner [agent diameters], ≥ 0.
        margin: ``order``: ``X(a) − X(b) >= margin`` [observable's unit].
        x: ``band``: the half-width [observable's unit], > 0.
        uncertainty: the penalty scale [observable's unit], > 0 (default per observable).
        statement: the sentence the target encodes.
    """

    id: str
    kind: str
    observable: str = "flow"
    a: tuple[str, ...] = ()
    b: tuple[str, ...] = ()
    scenes_set: tuple[str, ...] = ()
    winner: str = ""
    tolerance: float = 0.0
    margin: float = 0.0
    x: float = 0.0
    uncertainty: float = 0.0
    statement: str = ""
    pairs: tuple[tuple[str, str], ...] = field(init=False, repr=False, compare=False, default=())

    def __post_init__(self) -> None:
        where = f"target {self.id!r}"
        if not isinstance(self.id, str) or not self.id.strip():
            raise ValueError(f"target id must be a non-empty string, got {self.id!r}")
        if self.kind not in SHAPE_KINDS:
            raise ValueError(f"{where}: kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.observable not in OBSERVABLES:
            raise ValueError(f"{where}: observable must be one of {', '.join(OBSERVABLES)}, got {self.observable!r}")
        unc = self.uncertainty or DEFAULT_UNCERTAINTY[self.observable]
        if not (isinstance(unc, (int, float)) and math.isfinite(unc) and unc > 0):
            raise ValueError(f"{where}: uncertainty must be a finite number > 0, got {self.uncertainty!r}")
        object.__setattr__(self, "uncertainty", float(unc))
        if self.kind == "argmax":
            if self.a or self.b:
                raise ValueError(f"{where}: argmax takes 'scenes' and 'winner', not 'a'/'b'")
            sc = tuple(_check_scene(s, self.observable, f"{where}, scenes") for s in self.scenes_set)
            if len(sc) < 2:
                raise ValueError(f"{where}, scenes: an argmax needs at least 2 scenes, got {len(sc)}")
            ids = [scene_identity(s) for s in sc]
            for i, s in enumerate(ids):
                if ids.index(s) != i:
                    raise ValueError(f"{where}, scenes: {sc[i]!r} is the same scene as {sc[ids.index(s)]!r}")
            if not self.winner or scene_identity(_check_scene(self.winner, self.observable, f"{where}, winner")) \
                    not in ids:
                raise ValueError(f"{where}, winner: must be one of the scenes, got {self.winner!r}")
            object.__setattr__(self, "scenes_set", sc)
            t = self.tolerance
            if not (isinstance(t, (int, float)) and math.isfinite(t) and t >= 0):
                raise ValueError(f"{where}, tolerance: must be a number >= 0 (agent diameters), got {t!r}")
            if len(self.accepted()) == len(sc):
                raise ValueError(f"{where}, tolerance: {t:g} accepts every scene; the target would always hold")
            return
        if self.scenes_set or self.winner:
            raise ValueError(f"{where}: {self.kind} takes 'a' and 'b', not 'scenes'/'winner'")
        a = tuple(_check_scene(s, self.observable, f"{where}, a") for s in self.a)
        b = tuple(_check_scene(s, self.observable, f"{where}, b") for s in self.b)
        if not a or not b:
            raise ValueError(f"{where}: {self.kind} needs scenes 'a' and 'b' (a scene or a list)")
        if len(a) == len(b):
            pairs = tuple(zip(a, b))
        elif len(a) == 1 or len(b) == 1:
            pairs = tuple((a[0], y) for y in b) if len(a) == 1 else tuple((y, b[0]) for y in a)
        else:
            raise ValueError(f"{where}: a ({len(a)} scenes) and b ({len(b)}) must have one length, or one be a "
                             "single scene")
        for p, q in pairs:
            if scene_identity(p) == scene_identity(q):
                raise ValueError(f"{where}: pair ({p!r}, {q!r}) compares a scene with itself")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "pairs", pairs)
        if self.kind == "order" and not (isinstance(self.margin, (int, float)) and math.isfinite(self.margin)):
            raise ValueError(f"{where}, margin: must be a finite number, got {self.margin!r}")
        if self.kind == "band" and not (isinstance(self.x, (int, float)) and math.isfinite(self.x) and self.x > 0):
            raise ValueError(f"{where}, x: must be a finite number > 0, got {self.x!r}")

    @property
    def scenes(self) -> tuple[str, ...]:
        """Every scene the target needs runs of."""
        return self.scenes_set if self.kind == "argmax" else tuple(dict.fromkeys(self.a + self.b))

    @property
    def label(self) -> str:
        return self.id

    def accepted(self) -> list[str]:
        """``argmax``: the scenes within ``tolerance`` of the winner (same layout and settings)."""
        (wl, wvals), wset = scene_identity(self.winner)
        wv = dict(wvals)
        out = []
        for s in self.scenes_set:
            (lay, vals), sset = scene_identity(s)
            if lay != wl or sset != wset:
                continue
            # the largest change of one parameter (agent diameters for the paper's d, w)
            dist = max((abs(v - wv[k]) for k, v in vals), default=0.0)
            if dist <= self.tolerance + 1e-9:
                out.append(s)
        return out

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"id": self.id, "kind": self.kind, "observable": self.observable}
        if self.kind == "argmax":
            d.update(scenes=list(self.scenes_set), winner=self.winner, tolerance=self.tolerance)
        else:
            d.update(a=list(self.a), b=list(self.b))
            d.update(margin=self.margin) if self.kind == "order" else d.update(x=self.x)
        d.update(uncertainty=self.uncertainty, statement=self.statement)
        return d


# ----------------------------------------------------------------------------------- scoring
def _interval(values: Sequence[float]) -> dict:
    """Mean and 95 % t interval (unbounded with fewer than two values; gap bounds at the mean)."""
    st = mean_ci(values)
    n, m, ci = st["n"], st["mean"], st["ci"]
    if n == 0:
        return {"n": 0, "mean": None, "lo": None, "hi": None}
    if ci is None:
        return {"n": n, "mean": m, "lo": -math.inf, "hi": math.inf, "_glo": m, "_ghi": m}
    return {"n": n, "mean": m, "lo": m - ci, "hi": m + ci}


def _bounds(v: Any) -> tuple[float, float] | None:
    """``(low, high)`` of one per-seed value: equal ends for a number, ``None`` when undefined."""
    if v is None:
        return None
    if isinstance(v, (tuple, list)):
        lo, hi = float(v[0]), float(v[1])
    else:
        lo = hi = float(v)
    return (lo, hi) if math.isfinite(lo) and math.isfinite(hi) else None


def _paired(xa: Sequence[Any], xb: Sequence[Any]) -> tuple[list[float], list[float], int]:
    """Paired differences ``a − b`` over the seeds where both are defined, as pessimistic ends
    ``a_low − b_high``, optimistic ends ``a_high − b_low`` and the number of censored pairs."""
    low, high, censored = [], [], 0
    for p, q in zip(xa, xb):
        p, q = _bounds(p), _bounds(q)
        if p is None or q is None:
            continue
        low.append(p[0] - q[1])
        high.append(p[1] - q[0])
        censored += p[0] != p[1] or q[0] != q[1]
    return low, high, censored


def _ends(values: Sequence[Any]) -> tuple[list[float], list[float], int]:
    """Low ends, high ends and censored count of one scene's per-seed values."""
    b = [x for x in map(_bounds, values) if x is not None]
    return [x[0] for x in b], [x[1] for x in b], sum(x[0] != x[1] for x in b)


def _bounded(low: Sequence[float], high: Sequence[float], censored: int) -> dict:
    """The interval of ``low`` for the lower end and of ``high`` for the upper end (equal lists:
    :func:`_interval`); the mean is the midpoints' mean."""
    il = _interval(low)
    if not censored:
        return il
    ih = _interval(high)
    if il["n"] == 0:
        return il
    out = {"n": il["n"], "mean": 0.5 * (il["mean"] + ih["mean"]), "lo": il["lo"], "hi": ih["hi"],
           "censored": censored}
    if "_glo" in il:
        out["_glo"], out["_ghi"] = il["_glo"], ih["_ghi"]
    return out


def _public(iv: dict) -> dict:
    return {k: v for k, v in iv.items() if not k.startswith("_")}


def _pair(t: ShapeTarget, a: str, b: str, values: Values) -> dict:
    iv = _bounded(*_paired(values(a, t.observable), values(b, t.observable)))
    rec = {"a": a, "b": b, **_public(iv)}
    if iv["n"] == 0:
        return {**rec, "status": "no data", "gap": math.inf}
    lo, hi = iv["lo"], iv["hi"]
    glo, ghi = iv.get("_glo", lo), iv.get("_ghi", hi)
    if t.kind == "order":
        status = "met" if lo >= t.margin else "not met" if hi < t.margin else "undecided"
        gap = max(0.0, t.margin - glo)
    else:
        status = "met" if lo >= -t.x and hi <= t.x else "not met" if lo > t.x or hi < -t.x else "undecided"
        gap = max(0.0, ghi - t.x, -t.x - glo)
    return {**rec, "status": status, "gap": gap}


def _combine(statuses: Sequence[str]) -> str:
    if "no data" in statuses:
        return "no data"
    if "not met" in statuses:
        return "not met"
    return "met" if all(s == "met" for s in statuses) else "undecided"


def score_shape(t: ShapeTarget, values: Values) -> dict:
    """Status, gap, penalty and the numbers of a shape target; ``values(scene, observable)`` gives the
    per-seed values of a scene (one per seed, aligned by seed; ``None`` where undefined)."""
    out: dict[str, Any] = {"id": t.id, "kind": t.kind, "observable": t.observable, "statement": t.statement,
                           "uncertainty": t.uncertainty}
    if t.kind in ("order", "band"):
        pairs = [_pair(t, a, b, values) for a, b in t.pairs]
        worst = max(pairs, key=lambda p: (p["gap"], -(p["lo"] if p["lo"] is not None else -math.inf)))
        out.update(status=_combine([p["status"] for p in pairs]), gap=worst["gap"], worst=worst, pairs=pairs,
                   counts={s: sum(p["status"] == s for p in pairs) for s in STATUSES})
        if t.kind == "order":
            out["margin"] = t.margin
        else:
            out["x"] = t.x
    else:
        acc = t.accepted()
        others = [s for s in t.scenes_set if s not in acc]
        means = {s: _public(_bounded(*_ends(values(s, t.observable)))) for s in t.scenes_set}
        have = [s for s in acc if means[s]["n"]]
        best = max((s for s in t.scenes_set if means[s]["n"]), key=lambda s: means[s]["mean"], default=None)
        out.update(winner=t.winner, tolerance=t.tolerance, accepted=acc, best=best, means=means)
        if not have or any(not means[s]["n"] for s in others):
            out.update(status="no data", gap=math.inf, best_accepted=None, worst=None)
        else:
            star = max(have, key=lambda s: means[s]["mean"])
            vs = [dict(_pair_raw(t, star, s, values), other=s) for s in others]
            beaten = [s for s in others
                      if all((iv := _bounded(*_paired(values(s, t.observable), values(a, t.observable))))["n"]
                             and iv["lo"] > 0 for a in acc)]
            if any(v["n"] == 0 for v in vs):
                status, gap = "no data", math.inf
            else:
                status = "not met" if beaten else "met" if all(v["lo"] > 0 for v in vs) else "undecided"
                gap = max(max(0.0, -v["_glo"]) for v in vs)
            worst = min(vs, key=lambda v: v["_glo"] if v["n"] else -math.inf)
            out.update(status=status, gap=gap, best_accepted=star, above_every_accepted=beaten,
                       worst=_public(worst), versus=[_public(v) for v in vs])
    out["penalty"] = penalty(out["gap"], t.uncertainty)
    return out


def _pair_raw(t: ShapeTarget, a: str, b: str, values: Values) -> dict:
    iv = _bounded(*_paired(values(a, t.observable), values(b, t.observable)))
    if iv["n"]:
        iv.setdefault("_glo", iv["lo"])
    return iv


def penalty(gap: float, uncertainty: float) -> float:
    """A shape target's objective term ``(gap / uncertainty)²`` (``∞`` without data)."""
    return math.inf if not math.isfinite(gap) else (gap / uncertainty) ** 2


def score_value(t: Target, values: Sequence[float | None]) -> dict:
    """The report's status of a value target from its per-seed values (rules in the module docstring)."""
    iv = _bounded(*_ends(values))
    rec: dict[str, Any] = {"id": t.label, "kind": "value", "observable": t.observable, "scene": t.scene,
                           "op": t.kind, "value": t.value, "uncertainty": t.uncertainty, "statement": t.note,
                           **_public(iv)}
    if iv["n"] == 0:
        return {**rec, "status": "no data", "residual": math.inf, "penalty": math.inf}
    lo, hi = iv["lo"], iv["hi"]
    if t.kind == "eq":
        blo, bhi = t.value - t.uncertainty, t.value + t.uncertainty
        status = "met" if blo <= lo and hi <= bhi else "not met" if hi < blo or lo > bhi else "undecided"
    elif t.kind == "le":
        status = "met" if hi <= t.value else "not met" if lo > t.value else "undecided"
    else:
        status = "met" if lo >= t.value else "not met" if hi < t.value else "undecided"
    r = t.residual(iv["mean"])
    return {**rec, "status": status, "residual": r, "penalty": r * r}


# ----------------------------------------------------------------------------------- files
_COMMON = ("id", "kind", "observable", "statement", "uncertainty", "v_d", "n", "time_limit")
_FIELDS = {"value": _COMMON + ("scene", "value", "op"), "argmax": _COMMON + ("scenes", "winner", "tolerance"),
           "order": _COMMON + ("a", "b", "margin"), "band": _COMMON + ("a", "b", "x")}
_REQUIRED = {"value": ("id", "kind", "observable", "scene", "value", "uncertainty"),
             "argmax": ("id", "kind", "observable", "scenes", "winner"),
             "order": ("id", "kind", "observable", "a", "b"), "band": ("id", "kind", "observable", "a", "b", "x")}


def _num(where: str, name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{where}, field {name!r}: must be a finite number, got {v!r}")
    return float(v)


def _scenes(where: str, name: str, v: Any, settings: dict) -> tuple[str, ...]:
    items = [v] if isinstance(v, str) else v
    if not isinstance(items, list) or not items or not all(isinstance(s, str) for s in items):
        raise ValueError(f"{where}, field {name!r}: must be a scene ('one-door:4:6') or a non-empty list of scenes, "
                         f"got {v!r}")
    out = []
    for s in items:
        try:
            parse_scene(s)
            out.append(scene_with(s, **settings))
        except ValueError as exc:
            raise ValueError(f"{where}, field {name!r}: {exc}") from None
    return tuple(out)


def _one(where: str, d: Any) -> list:
    """One entry of a target file → ``[ShapeTarget]`` or value :class:`Target`\\ s (one per scene)."""
    if not isinstance(d, dict):
        raise ValueError(f"{where}: must be a table/object with fields id, kind, observable, ..., got {d!r}")
    kind = d.get("kind")
    if kind is None:
        raise ValueError(f"{where}: missing field 'kind' (one of {', '.join(KINDS)})")
    if kind not in KINDS:
        raise ValueError(f"{where}, field 'kind': must be one of {', '.join(KINDS)}, got {kind!r}")
    for k in d:
        if k not in _FIELDS[kind]:
            raise ValueError(f"{where}, field {k!r}: unknown for kind {kind}; allowed: {', '.join(_FIELDS[kind])}")
    for k in _REQUIRED[kind]:
        if k not in d:
            raise ValueError(f"{where}: missing field {k!r} (kind {kind} needs {', '.join(_REQUIRED[kind])})")
    tid = d["id"]
    if not isinstance(tid, str) or not tid.strip():
        raise ValueError(f"{where}, field 'id': must be a non-empty string, got {tid!r}")
    obs = d["observable"]
    if obs not in OBSERVABLES:
        raise ValueError(f"{where}, field 'observable': must be one of {', '.join(OBSERVABLES)}, got {obs!r}")
    statement = d.get("statement", "")
    if not isinstance(statement, str):
        raise ValueError(f"{where}, field 'statement': must be a string, got {statement!r}")
    settings = {}
    for k, f in (("v_d", "v_d"), ("n", "n_agents"), ("time_limit", "time_limit")):
        if k in d:
            settings[f] = _num(where, k, d[k])
    try:
        scene_with(BARE_ROOM.name, **settings)  # checks the ranges
    except ValueError as exc:
        raise ValueError(f"{where}: {exc.args[0].replace(chr(39) + BARE_ROOM.name + chr(39), 'settings')}") from None
    unc = _num(where, "uncertainty", d["uncertainty"]) if "uncertainty" in d else 0.0
    if "uncertainty" in d and unc <= 0:
        raise ValueError(f"{where}, field 'uncertainty': must be > 0, got {d['uncertainty']!r}")
    try:
        if kind == "value":
            op = d.get("op", "eq")
            if op not in ("eq", "le", "ge"):
                raise ValueError(f"{where}, field 'op': must be eq, le or ge, got {op!r}")
            value = _num(where, "value", d["value"])
            scenes = _scenes(where, "scene", d["scene"], settings)
            out = []
            for s in scenes:
                try:
                    out.append(Target(s, obs, value, unc, op, statement, tid if len(scenes) == 1 else f"{tid}[{s}]"))
                except ValueError as exc:
                    raise ValueError(f"{where}, field 'scene': {exc}") from None
            return out
        if kind == "argmax":
            sc = _scenes(where, "scenes", d["scenes"], settings)
            if not isinstance(d["winner"], str):
                raise ValueError(f"{where}, field 'winner': must be a scene, got {d['winner']!r}")
            (winner,) = _scenes(where, "winner", d["winner"], settings)
            return [ShapeTarget(tid, kind, obs, scenes_set=sc, winner=winner,
                                tolerance=_num(where, "tolerance", d.get("tolerance", 0)), uncertainty=unc,
                                statement=statement)]
        a = _scenes(where, "a", d["a"], settings)
        b = _scenes(where, "b", d["b"], settings)
        extra = {"margin": _num(where, "margin", d.get("margin", 0))} if kind == "order" else \
            {"x": _num(where, "x", d["x"])}
        return [ShapeTarget(tid, kind, obs, a=a, b=b, uncertainty=unc, statement=statement, **extra)]
    except ValueError as exc:
        msg = str(exc)
        if msg.startswith(where):
            raise
        raise ValueError(f"{where}: {msg.replace(f'target {tid!r}, ', '').replace(f'target {tid!r}: ', '')}") \
            from None


def parse_target_doc(doc: Any, name: str = "targets") -> tuple:
    """Targets from a parsed file: ``{"targets": [entry, ...]}`` (optional ``"description"``)."""
    if not isinstance(doc, dict) or "targets" not in doc:
        raise ValueError(f"{name}: the top level must hold a list 'targets' (and optionally 'description')")
    for k in doc:
        if k not in ("targets", "description"):
            raise ValueError(f"{name}: unknown top-level key {k!r}; allowed: targets, description")
    items = doc["targets"]
    if not isinstance(items, list) or not items:
        raise ValueError(f"{name}: 'targets' must be a non-empty list")
    out: list = []
    seen: dict[str, int] = {}
    for i, d in enumerate(items, 1):
        tid = d.get("id") if isinstance(d, dict) else None
        where = f"{name} target {i}" + (f" (id {tid!r})" if isinstance(tid, str) else "")
        if isinstance(tid, str) and tid in seen:
            raise ValueError(f"{where}, field 'id': already used by target {seen[tid]}")
        if isinstance(tid, str):
            seen[tid] = i
        out.extend(_one(where, d))
    return tuple(out)


def load_target_file(path: str | pathlib.Path) -> tuple:
    """Value and shape targets from a ``.json`` or ``.toml`` file (read strictly; one-line errors
    naming the file, the target's position and id, and the field)."""
    p = pathlib.Path(path)
    if not p.is_file():
        raise ValueError(f"--targets {str(path)!r}: no such file")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{p.name}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    if p.suffix.lower() == ".toml":
        import tomllib

        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{p.name}: not valid TOML: {exc}") from None
    else:
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{p.name} line {exc.lineno}, column {exc.colno}: not valid JSON: {exc.msg}") from None
    return parse_target_doc(doc, p.name)


# ----------------------------------------------------------------------------------- report
def _g(v: Any, f: str = ".3g") -> str:
    if v is None:
        return "–"
    if isinstance(v, float) and not math.isfinite(v):
        return "∞" if v > 0 else "−∞"
    return format(v, f)


def _cens(iv: Mapping[str, Any] | None) -> str:
    return f", {iv['censored']} censored" if iv and iv.get("censored") else ""


def numbers(rec: dict) -> str:
    """A short text of a scored target's numbers (the report's column)."""
    if rec["kind"] == "value":
        rel = {"eq": "=", "le": "≤", "ge": "≥"}[rec["op"]]
        return (f"{rec['scene']}: {_g(rec['mean'])} [{_g(rec['lo'])}, {_g(rec['hi'])}] (n {rec['n']}{_cens(rec)}) "
                f"vs {rel} {rec['value']:g}" + (f" ± {rec['uncertainty']:g}" if rec["op"] == "eq" else ""))
    w = rec.get("worst")
    if rec["kind"] == "argmax":
        if w is None:
            return f"best {rec['best']}; no data for some scene"
        return (f"best {rec['best']} ({_g(rec['means'][rec['best']]['mean'])}); expected {rec['winner']}"
                f" ± {rec['tolerance']:g}: {rec['best_accepted']} − {w['other']} = {_g(w['mean'])} "
                f"[{_g(w['lo'])}, {_g(w['hi'])}] (n {w['n']}{_cens(w)}) vs > 0")
    c = rec["counts"]
    rel = f"≥ {rec['margin']:g}" if rec["kind"] == "order" else f"within ± {rec['x']:g}"
    return (f"worst {w['a']} − {w['b']} = {_g(w['mean'])} [{_g(w['lo'])}, {_g(w['hi'])}] (n {w['n']}{_cens(w)}) "
            f"vs {rel}; pairs met {c['met']}/{sum(c.values())}")


def format_report(records: Sequence[Mapping[str, Any]], title: str = "Targets") -> str:
    """A markdown table: id, kind, status, penalty, numbers, statement."""
    lines = [f"## {title}", "", "| id | kind | status | penalty | numbers (95 % CI) | statement |",
             "|---|---|---|---|---|---|"]
    for r in records:
        st = str(r.get("statement", "")).replace("|", "/")
        lines.append(f"| {r['id']} | {r['kind']} | **{r['status']}** | {_g(r['penalty'], '.2f')} | "
                     f"{numbers(r).replace('|', '/')} | {st} |")
    counts = {s: sum(r["status"] == s for r in records) for s in STATUSES}
    lines += ["", ", ".join(f"{k}: {v}" for k, v in counts.items())]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------- paper-landscape
def _sc(layout: str, d: float | None, w: float, vd: float, n: int = 200) -> str:
    base = BARE_ROOM.name if layout == BARE_ROOM.name else f"{layout}:{d:g}:{w:g}"
    return scene_with(base, v_d=vd, n_agents=n, time_limit=600.0 if n > 200 else None)


def _landscape() -> tuple:
    J = DEFAULT_UNCERTAINTY["flow"]  # 0.65 p/s: 10 % of the bare room's 6.5 p/s, the "≈" of a flow
    D1, D2 = (2, 3, 4, 5), (2, 3, 4, 5)
    W1, W2 = range(2, 13), range(2, 15)  # the paper's lattice (reproduce --preset full)
    out: list = []

    def order(i, a, b, margin=0.0, obs="flow", s="", unc=0.0):
        out.append(ShapeTarget(i, "order", obs, a=tuple(a), b=tuple(b), margin=margin, uncertainty=unc, statement=s))

    def band(i, a, b, x=J, obs="flow", s=""):
        out.append(ShapeTarget(i, "band", obs, a=tuple(a), b=tuple(b), x=x, statement=s))

    def argmax(i, scenes, winner, tol=0.0, obs="flow", s=""):
        out.append(ShapeTarget(i, "argmax", obs, scenes_set=tuple(scenes), winner=winner, tolerance=tol, statement=s))

    def value(i, scenes, obs, v, u, op="eq", s=""):
        for sc in scenes:
            out.append(Target(sc, obs, v, u, op, s, i if len(scenes) == 1 else f"{i}[{sc.split('@')[0]}]"))

    small = "If w is small (w ≤ 4), the evacuation flow of the vestibule situation is equal to (or less than) " \
            "the no-vestibule situation."
    large = "On the opposite limit (w > 10), the evacuation flow also converges to the no-vestibule situation."
    inter = "Notably, intermediate w values yield an evacuation flow that is much higher than the no-vestibule " \
            "situation."
    holds = " [at v_d = 3: 'This behavior holds for any v_d in the range 2.5 m/s ≤ v_d ≤ 6 m/s.']"
    # --- SPEC §6 values (as --targets paper)
    value("spec.J-bare", [_sc(BARE_ROOM.name, None, 4, 6)], "flow", 6.5, 0.65, s="SPEC §6: flow, no vestibule, v_d = 6: "
          "J ≈ 6.5 p/s")
    value("spec.J-best-one-door", [_sc(ONE_DOOR.name, 4, 6, 6)], "flow", 11.0, 1.1,
          s="SPEC §6: best 1-door vestibule, v_d = 6: d = 4, w = 6, J ≈ 11 p/s")
    value("spec.J-best-two-door", [_sc(TWO_DOOR.name, 4, 8, 6)], "flow", 11.0, 1.1,
          s="SPEC §6: best 2-doors vestibule, v_d = 6: d = 4, w = 8, J ≈ 11 p/s")
    for vd, pre, tail in ((6, "", ""), (3, "vd3.", holds)):
        none = [_sc(BARE_ROOM.name, None, 4, vd)]
        ds = D1 if vd == 6 else (4,)
        # --- 1-door, J(w)
        order(f"{pre}one-door.small-w", none, [_sc(ONE_DOOR.name, d, w, vd) for d in ds for w in (2, 3, 4)], -J,
              s=small + tail)
        band(f"{pre}one-door.large-w", [_sc(ONE_DOOR.name, d, w, vd) for d in ds for w in (11, 12)], none, s=large + tail)
        order(f"{pre}one-door.intermediate-w", [_sc(ONE_DOOR.name, d, w, vd) for d in ds for w in (5, 6, 7)], none, J,
              s=inter + tail)
        # --- 2-doors
        order(f"{pre}two-door.d2-worse", none, [_sc(TWO_DOOR.name, 2, w, vd) for w in W2],
              s="As a first inspection, we can notice that d = 2 worsens the evacuation performance [SPEC §6: worse "
                "than no vestibule for all w]" + ("" if vd == 6 else " [v_d = 3: the same figure]"))
        order(f"{pre}two-door.d3-plateau-above-bare", [_sc(TWO_DOOR.name, 3, w, vd) for w in (12, 13, 14)], none,
              s="... but d = 3 increases the evacuation flow until reaching a plateau above the no-vestibule "
                "situation." + ("" if vd == 6 else " [v_d = 3: the same figure]"))
    n6 = _sc(BARE_ROOM.name, None, 4, 6)
    one = {(d, w): _sc(ONE_DOOR.name, d, w, 6) for d in D1 for w in W1}
    two = {(d, w): _sc(TWO_DOOR.name, d, w, 6) for d in D2 for w in W2}
    argmax("one-door.largest-gain", one.values(), one[4, 6],
           s="The largest difference between the 1-door vestibule situation and the no-vestibule scenario is given "
             "in d = 4, w = 6 and v_d = 6 m/s.")
    order("one-door.gain-4ps", [one[4, 6]], [n6], 4.0,
          s="In this case, the flow increment is more than 4 p/s (which represents a 70 % increment).")
    for d in (2, 3, 5):
        argmax(f"one-door.same-shape.d{d}", [one[d, w] for w in W1], one[d, 6], 1.0,
               s="Notice that, regardless of v_d, varying d does not affect the qualitative behavior of the flow "
                 "curves. However, the evacuation flow strongly depends on w. [encoded: the peak over w at this d "
                 "is at w = 6 ± 1, as at d = 4]")
    value("one-door.rho-optimum", [one[4, 6]], "mean_inner_density", 2.5, 0.5,
          s="Notice that w = 6 is the door width for intermediate densities (ρ ∼ 2.5 p/m²) and the maximum "
            "evacuation flow.")
    fd = "The lowest w values yield a free-flow regime, while the largest w produce a congested regime."
    order("one-door.low-w-free-flow", [one[4, 6]], [one[4, 2], one[4, 3]], obs="mean_inner_density",
          s=fd + " [encoded: ρ at w = 2, 3 at most ρ at the optimum w = 6, d = 4]")
    order("one-door.large-w-congested", [one[4, 11], one[4, 12]], [one[4, 6]], obs="mean_inner_density",
          s=fd + " [encoded: ρ at w = 11, 12 at least ρ at w = 6, d = 4]")
    value("one-door.exit-bc-low", [one[4, w] for w in range(2, 7)], "p_block_exit", 0.2, 0.1, "le",
          s="This is why, for small w, the presence of blocking clusters at the exit door is almost negligible "
            "(< 0.2). [SPEC §6: exit-door BC < 0.2 for w ≤ 6, d = 4]")
    order("one-door.exit-bc-jump", [one[4, 7]], [one[4, 6]], 0.1, obs="p_block_exit",
          s="As a consequence, the exit door blocking cluster probability exhibits a sharp increase at w = 7. "
            "[encoded: by at least 0.1]")
    order("one-door.vestibule-bc-falls", [one[4, 6]], [one[4, 8]], obs="p_block_vestibule_door",
          s="Increasing w reduces the blocking clusters at the vestibule door")
    value("two-door.d2-low-density", [two[2, w] for w in range(2, 15, 2)], "mean_inner_density", 1.0, 0.2, "le",
          s="The narrowest vestibule explored is d = 2. Under this condition, the density in the inner vestibule "
            "remains very low (ρ < 1) regardless of the size of the vestibule door")
    order("two-door.d3-rises", [two[3, 10]], [two[3, 4]],
          s="... d = 3 increases the evacuation flow until reaching a plateau [encoded: J(w = 10) ≥ J(w = 4)]")
    band("two-door.d3-plateau-flat", [two[3, 12]], [two[3, 14]],
          s="... until reaching a plateau above the no-vestibule situation. [encoded: |J(12) − J(14)| ≤ 0.65]")
    argmax("two-door.best", two.values(), two[4, 8], s="SPEC §6: best 2-doors vestibule, v_d = 6: d = 4, w = 8")
    argmax("two-door.d4-peak", [two[4, w] for w in W2], two[4, 8],
           s="In the case of v_d = 6 m/s, the vestibule of size d = 4 produces the maximum flow at w = 8")
    order("two-door.d4-falls-after-peak", [two[4, 8]], [two[4, 14]],
          s="After this peak, the flow slowly diminishes for increasing values of w.")
    order("two-door.d4-above-bare", [two[4, w] for w in range(7, 15)], [n6], J,
          s="It is worth noting that, for w > 6, the evacuation flow is substantially higher than the no-vestibule "
            "situation.")
    argmax("two-door.d5-peak", [two[5, w] for w in W2], two[5, 8], 1.0,
           s="The peak of flow is around w = 8 and the flow converges to the no-vestibule scenario as w increases.")
    band("two-door.d5-converges", [two[5, 13], two[5, 14]], [n6],
         s="The peak of flow is around w = 8 and the flow converges to the no-vestibule scenario as w increases.")
    order("two-door.d5-much-higher", [two[5, 8]], [n6], J,
          s="If the vestibule is wider (d = 5) and v_d = 6 m/s, the curve also exhibits an interval in which the "
            "evacuation flow is much higher than the no-vestibule situation.")
    order("one-door-beats-two-halves", [one[4, 6]], [two[4, 6]],
          s="It means that a single door of size w yields more flow than 2 doors of size w/2. [encoded at d = 4, "
            "w = 6, the 1-door optimum]")
    # --- overlap (v_d = 6, every vestibule scene of the lattice)
    ov = "mean_overlap"
    order("overlap.vestibules-below-bare", [n6], list(one.values()) + list(two.values()), obs=ov,
          s="For all the explored conditions, the vestibule produces a lower mean overlap than the no-vestibule "
            "situation")
    order("overlap.two-door-below-one-door", [one[k] for k in one], [two[k] for k in one], obs=ov,
          s="The 2-door vestibule scenario exhibits less pressure than the 1-door vestibule scenario for any of the "
            "structural condition explored.")
    order("overlap.two-door-falls-with-w", [two[d, 2] for d in D2], [two[d, 14] for d in D2], obs=ov,
          s="Roughly, the 2-door vestibule shows a decreasing mean overlap as w increases [encoded: w = 2 ≥ w = 14 "
            "at each d]")
    # --- v_d = 3, 2-doors d = 4, 5
    n3 = _sc(BARE_ROOM.name, None, 4, 3)
    for d in (4, 5):
        t3 = {w: _sc(TWO_DOOR.name, d, w, 3) for w in W2}
        s3 = ("In the case of v_d = 3 m/s, the widest vestibules (d = 4 and d = 5) exhibit similar patterns. Small w "
              "values worsen the evacuation performance but, the evacuation flow improves for w ≥ 6.")
        order(f"vd3.two-door.d{d}-small-w-worse", [n3], [t3[w] for w in (2, 3, 4)],
              s=s3 + " [encoded: J(none) ≥ J(w) for w = 2, 3, 4]")
        order(f"vd3.two-door.d{d}-improves", [t3[w] for w in (6, 7, 8)], [n3],
              s=s3 + " [encoded: J(w) ≥ J(none) for w = 6, 7, 8]")
        argmax(f"vd3.two-door.d{d}-peak", t3.values(), t3[8],
               s="In both cases, the curves reach a maximum at w = 8 and then reduce the flow as w increases.")
        order(f"vd3.two-door.d{d}-falls-after-peak", [t3[8]], [t3[14]],
              s="In both cases, the curves reach a maximum at w = 8 and then reduce the flow as w increases.")
    vd3_vest = sorted({s for t in out if isinstance(t, ShapeTarget) for s in t.scenes
                       if "vd=3" in s and not s.startswith(BARE_ROOM.name)})
    order("vd3.overlap.vestibules-below-bare", [n3], vd3_vest, obs=ov,
          s="Although the results presented in Fig. 11 correspond to v_d = 6 m/s, we obtained similar patterns for "
            "desired velocities in the interval v_d > 2.5 m/s. [encoded: every v_d = 3 vestibule scene of this set "
            "below the bare room]")
    # --- N = 600 (v_d = 6, time limit 600 s as reproduce's large runs)
    n600 = _sc(BARE_ROOM.name, None, 4, 6, 600)
    o600, t600 = _sc(ONE_DOOR.name, 4, 6, 6, 600), _sc(TWO_DOOR.name, 4, 8, 6, 600)
    order("n600.vestibules-raise-J", [o600, t600], [n600], J,
          s="The most remarkable characteristic is that the vestibule still proves to achieve a considerable flow "
            "increment for a crowd as large as N = 600. [encoded at the N = 200 optima]")
    order("n600.two-door-above-one-door", [t600], [o600],
          s="However, the 2-doors vestibule yields higher flow values than the 1-door vestibule. [encoded: the "
            "N = 200 optima, two-door:4:8 vs one-door:4:6]")
    return tuple(out)


#: ``--targets paper-landscape``: SPEC §6 and the paper's sentences on the landscape (v_d = 6 and 3,
#: N = 200, and N = 600), as value and shape targets; every scene fixes its v_d and N.
PAPER_LANDSCAPE: tuple = _landscape()


def _core() -> tuple:
    """The statements of :data:`PAPER_LANDSCAPE` on the bare room and ``d = 4`` at v_d = 6, N = 200,
    plus the 1-door peak over w at d = 4; 25 scenes, a sixth of the landscape's runs."""
    def at_core(scene: str) -> bool:
        base, settings = scene.split("@")
        return settings == "vd=6,n=200" and (base == BARE_ROOM.name or base.split(":")[1] == "4")

    kept = [t for t in PAPER_LANDSCAPE
            if all(at_core(sc) for sc in ((t.scene,) if isinstance(t, Target) else t.scenes))]
    one = [_sc(ONE_DOOR.name, 4, w, 6) for w in range(2, 13)]
    peak = ShapeTarget("one-door.d4-peak", "argmax", "flow", scenes_set=tuple(one), winner=_sc(ONE_DOOR.name, 4, 6, 6),
                       statement="The largest difference between the 1-door vestibule situation and the no-vestibule "
                                 "scenario is given in d = 4, w = 6 and v_d = 6 m/s. [core: the peak over w at d = 4]")
    return tuple(kept) + (peak,)


#: ``--targets paper-landscape-core``: the part of :data:`PAPER_LANDSCAPE` at the bare room and
#: d = 4 (v_d = 6, N = 200) and the 1-door peak over w at d = 4 — for searching readings at a sixth
#: of the cost; a reading is then scored on the whole landscape.
PAPER_LANDSCAPE_CORE: tuple = _core()
