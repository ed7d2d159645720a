"""Building instances for contextual design: a seeded generator of ``building``-like plans.

A *context* (:class:`BuildingContext`) is one building the designer is handed: the crowd size ``N``,
the width budget of its openings (``width_total`` [m]: the two exits and the three room doors share
it, as the packaged ``building`` shares 9 m), the three rooms' widths along the corridor
(``room_a``, ``room_b``, ``room_c`` [m]), the rooms' depth (``depth`` [m]) and the corridor's width
(``corridor`` [m]). The plan is the packaged ``building`` (:data:`evacgym.sfm.more_families.BUILDING_PLAN`)
with those dimensions: three rooms side by side on ``y ∈ [0, depth]``, a corridor above them, two
exits in the corridor's north facade (the west exit in the facade's west half, the east exit in
its east half), one sliding door per room in the corridor wall; agents shared by room area (one
weight per m², so the packaged 10 m × 10 m rooms get equal shares); ``routing = "field"``.

The **design** is the building's ten numbers: the five width shares ``share_a … share_east`` (as in
``building``: each opening gets ``min_width = 1 m`` plus its share of the rest of ``width_total``)
and the five positions, here as fractions ``u_a … u_east ∈ [0, 1]`` of each opening's admissible
span, so that one design box serves every building:

* room door ``r``: centre ``x = x0_r + m + u_r (W_r - 2 m)`` on the corridor wall (``x0_r`` the
  room's west wall, ``W_r`` its width);
* west exit: ``x = m + u_west (L/2 - 2 m)``, east exit: ``x = L/2 + m + u_east (L/2 - 2 m)``
  (``L = room_a + room_b + room_c``);
* the margin ``m = 0.5 (w_max + 1 m)``, ``w_max = 1 + (width_total - 5)/2`` m the widest an
  opening can get (shares 2 against four 0.5), so no opening ever runs into a corner.

At the packaged context (``width_total = 9``, rooms 10 m, depth 10 m, corridor 4 m) ``m = 2`` m and
the spans are ``building``'s own bounds (``x_a ∈ [2, 8]``, ``x_west ∈ [2, 13]``, …): the layout
built from ``u = (x - low)/(high - low)`` is ``building``'s (tested).

Two ways to use a context:

* :meth:`BuildingContext.family` — a standalone :class:`~evacgym.sfm.plan_file.PlanFamily` of that
  building with the ten numbers in ``building``'s own form (``x_*`` in metres, bounds per context);
* the registered family :data:`BUILDING_CTX` (``"building-ctx"``) — one family for every building,
  its parameters the six context lengths (:data:`CONTEXT_PARAMS`) then the ten design numbers
  (:data:`DESIGN_PARAMS`, the ``u_*`` form); it runs wherever a family runs (sweep tasks in worker
  processes look it up by name), which is what the contextual study uses. ``N`` is the run's
  ``n_agents``, not a parameter.

:class:`BuildingContextGenerator` (a small strategy object, as Jumanji's ``Generator``) draws
contexts uniformly from documented ranges (:data:`DEFAULT_RANGES`, inside :data:`LIMITS`) with a
seeded ``numpy`` generator: same seed, same contexts. Lengths are rounded to 1 cm and ``N`` to an
integer, so two contexts are equal exactly when they are the same building.

The engine layer: no Gymnasium. Needs shapely (the plan reader), as ``building`` does.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from .families import Param, SceneFamily, register_family
from .geometry import Layout

__all__ = ["BuildingContext", "BuildingContextGenerator", "building_plan_dict", "building_ctx_layout", "BUILDING_CTX",
           "CONTEXT_PARAMS", "DESIGN_PARAMS", "CONTEXT_NAMES", "LIMITS", "DEFAULT_RANGES", "PACKAGED", "MIN_WIDTH",
           "MAX_DENSITY", "margin_of", "positions_of", "fractions_of"]

#: Every opening's minimum width [m] (``building``'s ``budget.min_width``).
MIN_WIDTH = 1.0
#: The most agents per m² of room floor a context may ask for.
MAX_DENSITY = 3.0
#: Names of the context numbers, in order (``n_agents`` first; the rest are the family's lengths).
CONTEXT_NAMES = ("n_agents", "width_total", "room_a", "room_b", "room_c", "depth", "corridor")
#: Hard limits of each context number (units: agents, then metres). ``width_total`` must leave the
#: five openings more than their 1 m each; rooms must hold the widest door with its margins.
LIMITS: dict[str, tuple[float, float]] = {
    "n_agents": (10, 900), "width_total": (6.0, 12.0), "room_a": (6.0, 16.0), "room_b": (6.0, 16.0),
    "room_c": (6.0, 16.0), "depth": (6.0, 16.0), "corridor": (2.5, 8.0)}
#: The generator's default ranges (a box around the packaged building).
DEFAULT_RANGES: dict[str, tuple[float, float]] = {
    "n_agents": (150, 450), "width_total": (7.0, 11.0), "room_a": (8.0, 12.0), "room_b": (8.0, 12.0),
    "room_c": (8.0, 12.0), "depth": (8.0, 12.0), "corridor": (3.0, 5.0)}
_UNITS = {"n_agents": "agents", "width_total": "m", "room_a": "m", "room_b": "m", "room_c": "m", "depth": "m",
          "corridor": "m"}
_DOCS = {"width_total": "total width of the five openings (two exits, three room doors)",
         "room_a": "room A's width along the corridor", "room_b": "room B's width along the corridor",
         "room_c": "room C's width along the corridor", "depth": "the rooms' depth (south wall to corridor)",
         "corridor": "the corridor's width (corridor wall to facade)"}
_ROOMS = ("a", "b", "c")
_OPENINGS = ("a", "b", "c", "west", "east")


def margin_of(width_total: float) -> float:
    """The free wall [m] kept between an opening's centre and the end of its span: half the widest
    opening (``1 + (width_total - 5)/2`` m) plus 0.5 m."""
    w_max = MIN_WIDTH + (width_total - 5 * MIN_WIDTH) * 2.0 / (2.0 + 4 * 0.5)
    return 0.5 * w_max + 0.5


@dataclass(frozen=True)
class BuildingContext:
    """One building instance (see the module doc). Units: agents, metres."""

    n_agents: int = 300
    width_total: float = 9.0
    room_a: float = 10.0
    room_b: float = 10.0
    room_c: float = 10.0
    depth: float = 10.0
    corridor: float = 4.0

    def __post_init__(self) -> None:
        for name in CONTEXT_NAMES:
            lo, hi = LIMITS[name]
            v = getattr(self, name)
            if name == "n_agents":
                if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                    raise ValueError(f"n_agents must be an integer in [{lo:g}, {hi:g}], got {v!r}")
                object.__setattr__(self, name, int(v))
                continue
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(float(v)) or not lo <= float(v) <= hi:
                raise ValueError(f"{name} must be in [{lo:g}, {hi:g}] m, got {v!r}")
            object.__setattr__(self, name, float(v))
        m = margin_of(self.width_total)
        for r in _ROOMS:
            w = getattr(self, f"room_{r}")
            if w < 2 * m + 0.5:
                raise ValueError(f"room_{r} must be >= {2 * m + 0.5:g} m for width_total={self.width_total:g} m "
                                 f"(a door of up to {2 * m - 1:g} m with its margins), got {w:g}")
        dens = self.n_agents / self.area
        if dens > MAX_DENSITY:
            raise ValueError(f"n_agents must be <= {MAX_DENSITY:g} per m² of room floor "
                             f"({int(MAX_DENSITY * self.area)} here), got {self.n_agents}")

    @property
    def length(self) -> float:
        """The building's length ``L`` [m] (the three rooms side by side)."""
        return self.room_a + self.room_b + self.room_c

    @property
    def area(self) -> float:
        """Room floor where agents start [m²]."""
        return self.length * self.depth

    def lengths(self) -> dict[str, float]:
        """The six lengths as :data:`BUILDING_CTX` parameters ``{name: value}``."""
        return {n: float(getattr(self, n)) for n in CONTEXT_NAMES[1:]}

    def as_tuple(self) -> tuple:
        return tuple(getattr(self, n) for n in CONTEXT_NAMES)

    def vector(self) -> np.ndarray:
        """The seven numbers in :data:`CONTEXT_NAMES` order (float)."""
        return np.array(self.as_tuple(), dtype=float)

    def to_dict(self) -> dict:
        return {n: getattr(self, n) for n in CONTEXT_NAMES}

    @classmethod
    def from_dict(cls, d: Mapping) -> "BuildingContext":
        unknown = set(d) - set(CONTEXT_NAMES)
        if unknown:
            raise ValueError(f"a building context has the keys {CONTEXT_NAMES}, got unknown {sorted(unknown)}")
        return cls(**{k: (int(v) if k == "n_agents" else float(v)) for k, v in d.items()})

    def spans(self) -> dict[str, tuple[float, float]]:
        """Each opening's admissible centre span ``(low, high)`` [m] along its wall (``x``)."""
        m, L = margin_of(self.width_total), self.length
        out, x0 = {}, 0.0
        for r in _ROOMS:
            w = getattr(self, f"room_{r}")
            out[r] = (x0 + m, x0 + w - m)
            x0 += w
        out["west"] = (m, L / 2 - m)
        out["east"] = (L / 2 + m, L - m)
        return out

    def plan(self) -> dict:
        """The plan dict (:func:`evacgym.sfm.plan_file.plan_from_dict`) of this building."""
        return building_plan_dict(self)

    def family(self, name: str | None = None):
        """This building as a :class:`~evacgym.sfm.plan_file.PlanFamily` with ``building``'s ten
        design numbers (``x_*`` in metres over :meth:`spans`); not registered."""
        from .plan_file import plan_from_dict

        plan = self.plan()
        if name is not None:
            plan["name"] = name
        return plan_from_dict(plan, check_corners=False)

    def layout(self, design: Mapping[str, float] | None = None) -> Layout:
        """The layout of this building at a design of :data:`DESIGN_PARAMS` (``u_*`` form; defaults
        for the numbers not given)."""
        return BUILDING_CTX.build(dict(self.lengths(), **dict(design or {})))


def positions_of(ctx: BuildingContext, design: Mapping[str, float]) -> dict[str, float]:
    """``building``'s ``x_*`` [m] of the ``u_*`` fractions of ``design`` in building ``ctx``."""
    sp = ctx.spans()
    return {f"x_{o}": min(max(sp[o][0] + float(design[f"u_{o}"]) * (sp[o][1] - sp[o][0]), sp[o][0]), sp[o][1])
            for o in _OPENINGS}


def fractions_of(ctx: BuildingContext, x: Mapping[str, float]) -> dict[str, float]:
    """The inverse of :func:`positions_of`: ``u_*`` of ``building``'s ``x_*`` [m]."""
    sp = ctx.spans()
    return {f"u_{o}": (float(x[f"x_{o}"]) - sp[o][0]) / (sp[o][1] - sp[o][0]) for o in _OPENINGS}


def building_plan_dict(ctx: BuildingContext) -> dict:
    """The plan of building ``ctx``: ``building.toml`` with its dimensions (see the module doc)."""
    D, C, L = ctx.depth, ctx.corridor, ctx.length
    top = D + C
    xs = [0.0, ctx.room_a, ctx.room_a + ctx.room_b, L]
    sp = ctx.spans()
    walls = [{"name": "shell", "polyline": [[0, top], [0, 0], [L, 0], [L, top]]},
             {"name": "facade", "polyline": [[0, top], [L, top]], "group": "exit"},
             {"name": "corridor", "polyline": [[0, D], [L, D]], "group": "panel"},
             {"name": "wall_ab", "polyline": [[xs[1], 0], [xs[1], D]]},
             {"name": "wall_bc", "polyline": [[xs[2], 0], [xs[2], D]]}]
    w0 = MIN_WIDTH + (ctx.width_total - 5 * MIN_WIDTH) / 5  # equal shares
    doors = [{"name": f"door_{r}", "wall": "corridor", "at": 0.5 * (xs[i] + xs[i + 1]), "width": w0,
              "normal": [0, 1], "blocking": True, "sliding": "centre"} for i, r in enumerate(_ROOMS)]
    exits = [{"name": f"exit_{o}", "wall": "facade", "at": 0.5 * sum(sp[o]), "width": w0} for o in ("west", "east")]
    spawn = [{"name": f"room_{r}", "rect": [xs[i], 0, xs[i + 1], D], "n": max(1, int(round((xs[i + 1] - xs[i]) * D)))}
             for i, r in enumerate(_ROOMS)]
    params = []
    for key, o in [("doors", r) for r in _ROOMS] + [("exits", o) for o in ("west", "east")]:
        el = f"door_{o}" if key == "doors" else f"exit_{o}"
        params.append({"name": f"share_{o}", "target": f"{key}.{el}.share", "low": 0.5, "high": 2.0, "default": 1.0,
                       "doc": f"{el}'s share of the width budget"})
    for key, o in [("doors", r) for r in _ROOMS] + [("exits", o) for o in ("west", "east")]:
        el = f"door_{o}" if key == "doors" else f"exit_{o}"
        lo, hi = sp[o]
        params.append({"name": f"x_{o}", "target": f"{key}.{el}.at", "unit": "m", "low": lo,
                       "high": hi, "default": round(0.5 * (lo + hi), 9) if key == "doors" else
                       round(_PACKAGED_U[o] * (hi - lo) + lo, 9), "doc": f"{el} centre along its wall (x)"})
    return {"name": "building-instance", "description": f"building {L:g} m x {top:g} m, width budget "
                                                        f"{ctx.width_total:g} m", "routing": "field",
            "walls": walls, "doors": doors, "exits": exits, "spawn": spawn,
            "regions": [{"name": "hall", "rect": [0, D, L, top]}],
            "budget": {"total": ctx.width_total, "min_width": MIN_WIDTH,
                       "elements": ["doors.door_a", "doors.door_b", "doors.door_c", "exits.exit_west",
                                    "exits.exit_east"]},
            "params": params}


# The packaged building's default positions as fractions of its spans (x_west 7 of [2, 13], …).
_PACKAGED_U = {"a": 0.5, "b": 0.5, "c": 0.5, "west": 5.0 / 11.0, "east": 6.0 / 11.0}

#: The packaged building's context (its own N is 300: 100 per room).
PACKAGED = BuildingContext()


@functools.lru_cache(maxsize=256)
def _instance(lengths: tuple[float, ...]):
    from .plan_file import plan_from_dict

    ctx = BuildingContext(LIMITS["n_agents"][0], *lengths)  # N is the run's: the fewest agents pass every check
    return ctx, plan_from_dict(building_plan_dict(ctx), check_corners=False)


def building_ctx_layout(**values: float) -> Layout:
    """The builder of :data:`BUILDING_CTX`: the six lengths choose the building, the ten design
    numbers (``u_*`` form) place and size its openings."""
    lengths = tuple(float(values[n]) for n in CONTEXT_NAMES[1:])
    ctx, fam = _instance(lengths)
    design = {f"share_{o}": float(values[f"share_{o}"]) for o in _OPENINGS}
    design.update(positions_of(ctx, values))
    return fam.builder(**design)


#: The six context lengths as family parameters (design box = the hard limits; defaults packaged).
CONTEXT_PARAMS = tuple(Param(n, _UNITS[n], LIMITS[n][0], LIMITS[n][1], float(getattr(PACKAGED, n)), doc=_DOCS[n])
                       for n in CONTEXT_NAMES[1:])
#: The ten design numbers: ``building``'s five shares, and its five positions as span fractions.
DESIGN_PARAMS = tuple(
    [Param(f"share_{o}", "1", 0.5, 2.0, 1.0, doc=f"{'room ' + o.upper() + ' door' if o in _ROOMS else o + ' exit'}'s "
                                                 "share of the width budget") for o in _OPENINGS]
    + [Param(f"u_{o}", "1", 0.0, 1.0, _PACKAGED_U[o], doc=f"{'room ' + o.upper() + ' door' if o in _ROOMS else o + ' exit'}"
                                                          "'s centre as a fraction of its span") for o in _OPENINGS])

#: Every building of the generator as one family (see the module doc).
BUILDING_CTX = SceneFamily(
    name="building-ctx",
    params=CONTEXT_PARAMS + DESIGN_PARAMS,
    builder=building_ctx_layout,
    description="the building with its dimensions as parameters (6 context lengths, then 10 design numbers)",
    blocking_kinds=("exit", "door"),
    routing="field",
)


class BuildingContextGenerator:
    """Draws building contexts uniformly from ranges (Jumanji-style ``Generator``).

    Args:
        ranges: ``{name: (low, high)}`` for any of :data:`CONTEXT_NAMES` (the rest from
            :data:`DEFAULT_RANGES`); each inside :data:`LIMITS`, ``low <= high`` (equal: fixed).
            ``n_agents`` is drawn as an integer, the lengths to 1 cm.

    ``generator(rng)`` draws one :class:`BuildingContext` (``rng`` a ``numpy.random.Generator`` or
    an integer seed); :meth:`sample` draws several distinct ones. Ranges whose worst corner breaks a
    context rule (the narrowest room too narrow for its door at the largest width budget, or the
    largest ``N`` above :data:`MAX_DENSITY` agents per m² of the smallest rooms) raise at
    construction, so every draw is a valid building.
    """

    def __init__(self, ranges: Mapping[str, Sequence[float]] | None = None) -> None:
        given = dict(ranges or {})
        unknown = set(given) - set(CONTEXT_NAMES)
        if unknown:
            raise ValueError(f"ranges: unknown context(s) {sorted(unknown)}; the contexts are {CONTEXT_NAMES}")
        self.ranges: dict[str, tuple[float, float]] = {}
        for n in CONTEXT_NAMES:
            v = given.get(n, DEFAULT_RANGES[n])
            lim = LIMITS[n]
            unit = _UNITS[n]
            try:
                lo, hi = (float(x) for x in v)
            except (TypeError, ValueError):
                raise ValueError(f"ranges[{n!r}] must be a pair (low, high) within [{lim[0]:g}, {lim[1]:g}] {unit}, "
                                 f"got {v!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lim[0] <= lo <= hi <= lim[1]):
                raise ValueError(f"ranges[{n!r}] must be (low, high) with {lim[0]:g} <= low <= high <= {lim[1]:g} "
                                 f"{unit}, got {tuple(v)!r}")
            if n == "n_agents" and (lo != int(lo) or hi != int(hi)):
                raise ValueError(f"ranges['n_agents'] must be whole numbers of agents, got {tuple(v)!r}")
            self.ranges[n] = (lo, hi)
        worst = {n: self.ranges[n][0] for n in CONTEXT_NAMES}
        worst["n_agents"], worst["width_total"] = int(self.ranges["n_agents"][1]), self.ranges["width_total"][1]
        try:
            BuildingContext(**worst)
        except ValueError as exc:
            raise ValueError(f"ranges: the smallest rooms with the largest N and width budget break a context rule: "
                             f"{exc}") from None

    def __call__(self, rng: np.random.Generator | int) -> BuildingContext:
        if not isinstance(rng, np.random.Generator):
            rng = np.random.default_rng(int(rng))
        u = rng.random(len(CONTEXT_NAMES))
        vals = {}
        for x, n in zip(u, CONTEXT_NAMES):
            lo, hi = self.ranges[n]
            if n == "n_agents":
                vals[n] = int(lo + min(int(x * (hi - lo + 1)), int(hi - lo)))
            else:
                vals[n] = min(max(round(lo + x * (hi - lo), 2), lo), hi)
        return BuildingContext(**vals)

    def sample(self, n: int, seed: int | Sequence[int], exclude: Sequence[BuildingContext] = ()) -> list[BuildingContext]:
        """``n`` distinct contexts from ``numpy.random.default_rng(seed)``, none in ``exclude``."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 100_000:
            raise ValueError(f"n must be an integer in [1, 100000], got {n!r}")
        rng = np.random.default_rng(seed)
        seen = set(exclude)
        out: list[BuildingContext] = []
        for _ in range(100 * n + 100):
            c = self(rng)
            if c not in seen:
                seen.add(c)
                out.append(c)
                if len(out) == n:
                    return out
        raise ValueError(f"n: the ranges hold fewer than {n} distinct contexts outside exclude")

    def to_dict(self) -> dict:
        return {n: list(v) for n, v in self.ranges.items()}


def _register() -> SceneFamily:
    return register_family(BUILDING_CTX)
