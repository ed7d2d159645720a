"""Scene families: named, parametrised layouts as data, and the registry that holds them.

A :class:`SceneFamily` is what every part of the project needs to know about a kind of scene: its
name, a parameter schema (:class:`Param`: name, unit, design bounds, hard limits, default, the
lattice step and the paper's optimum where there is one), a builder ``values -> Layout``, the
blocking-site kinds and the density region its layouts carry, which doors have sliding leaves (what
a door controller may move), and the reference scene its designs are compared with (the bare room).

The paper's three layouts are three entries (:mod:`evacgym.sfm.paper_families`); a new family is
one call to :func:`register_family` (as :func:`gymnasium.register` does for envs) or an entry point
in the group ``"evacgym.families"`` whose object is a :class:`SceneFamily` (or a callable returning
one, or a list of them)::

    [project.entry-points."evacgym.families"]
    my-room = "mypackage.scenes:MY_ROOM"

Everything that takes a family — :class:`~evacgym.sfm.simulate.Scenario`, sweeps, the design env —
looks it up here by name, so no module outside the family definitions needs a layout's name.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, Iterable, Mapping

import numpy as np

from .geometry import Layout

__all__ = ["Param", "SceneFamily", "register_family", "get_family", "family_names", "unregister_family", "routing_of",
           "ENTRY_POINT_GROUP"]

#: The package entry-point group scanned for families on the first lookup of an unknown name.
ENTRY_POINT_GROUP = "evacgym.families"


def _real(name: str, value) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class Param:
    """One design number of a family.

    Attributes:
        name: the parameter's name (a keyword of the family's builder).
        unit: its unit, e.g. ``"agent diameters"``, ``"m"``.
        low, high: the design box searchers and the design env explore (``low <= high``).
        default: the value used when none is given (inside the hard limits).
        limits: the open interval ``(lo, hi)`` of values the builder accepts; defaults to
            ``(low, high)`` closed. The design box must lie inside it.
        step: the lattice step (the paper's integer grid), or ``None`` for a continuous parameter.
        paper_optimum: the paper's best value, where the paper reports one.
        doc: one line saying what the number is.
    """

    name: str
    unit: str
    low: float
    high: float
    default: float
    limits: tuple[float, float] | None = None
    step: float | None = None
    paper_optimum: float | None = None
    doc: str = ""

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"Param name must be an identifier, got {self.name!r}")
        lo, hi = _real(f"{self.name}.low", self.low), _real(f"{self.name}.high", self.high)
        if hi < lo:
            raise ValueError(f"Param {self.name!r}: low must be <= high, got ({lo}, {hi})")
        if self.limits is not None:
            a, b = self.limits
            if not (a <= lo and hi <= b):
                raise ValueError(f"Param {self.name!r}: the design box [{lo}, {hi}] must lie within limits {self.limits}")
        if self.step is not None and not _real(f"{self.name}.step", self.step) > 0:
            raise ValueError(f"Param {self.name!r}: step must be > 0, got {self.step!r}")
        self.check(self.default)

    def check(self, value) -> float:
        """``value`` as a float, or ``ValueError`` naming the parameter and its allowed range."""
        v = _real(self.name, value)
        if self.limits is None:
            if not self.low <= v <= self.high:
                raise ValueError(f"{self.name} must be in [{self.low:g}, {self.high:g}] {self.unit}, got {value!r}")
        else:
            a, b = self.limits
            if not a < v < b:
                raise ValueError(f"{self.name} must be in ({a:.4g}, {b:.4g}) {self.unit}, got {value!r}")
        return v

    def lattice(self) -> tuple[float, ...]:
        """The values ``low, low + step, …, high`` (``(default,)`` without a step)."""
        if self.step is None:
            return (float(self.default),)
        n = int(math.floor((self.high - self.low) / self.step + 1e-9))
        return tuple(float(self.low + i * self.step) for i in range(n + 1))


@dataclass(frozen=True)
class SceneFamily:
    """A kind of scene with named design numbers.

    Attributes:
        name: the registry key, e.g. ``"one-door"``.
        params: the schema, in the order of a design vector.
        builder: ``builder(**values) -> Layout`` with every parameter given by name.
        description: one line for listings and docs.
        blocking_kinds: the kinds of blocking site its layouts carry (measurement keys).
        density_region: the region whose density is measured, or ``None``.
        sliding_doors: names of the doors whose leaves a door controller may move.
        sliding_modes: leaf mode of a sliding door by name (``"centre"``, ``"from_lo"``,
            ``"from_hi"``; :mod:`evacgym.envs._doors`); empty: one door ``"centre"``, several doors
            with their open parts towards the middle of their wall line (the paper's vestibules).
        reference: ``(family, values)`` of the scene designs are compared with, or ``None``.
        paper_optimum: the paper's best design where it reports one (``{name: value}``).
        routing: the routing rule its scenes use by default (:data:`evacgym.sfm.routing.ROUTING_RULES`):
            ``"nearest"`` (the paper's stage rule) or ``"field"`` (the floor field, for plans whose
            way out is not the nearest door of a stage).
    """

    name: str
    params: tuple[Param, ...]
    builder: Callable[..., Layout]
    description: str = ""
    blocking_kinds: tuple[str, ...] = ("exit",)
    density_region: str | None = None
    sliding_doors: tuple[str, ...] = ()
    sliding_modes: Mapping[str, str] = field(default_factory=dict, compare=False)
    reference: tuple[str, Mapping[str, float]] | None = None
    paper_optimum: Mapping[str, float] | None = field(default=None)
    routing: str = "nearest"

    def __post_init__(self) -> None:
        from .routing import ROUTING_RULES

        if self.routing not in ROUTING_RULES:
            raise ValueError(f"family {self.name!r}: routing must be one of {ROUTING_RULES}, got {self.routing!r}")
        if not isinstance(self.name, str) or not self.name or any(c.isspace() for c in self.name):
            raise ValueError(f"family name must be a non-empty string without spaces, got {self.name!r}")
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise ValueError(f"family {self.name!r}: duplicate parameter names {names}")
        if not callable(self.builder):
            raise ValueError(f"family {self.name!r}: builder must be callable")

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise ValueError(f"family {self.name!r} has no parameter {name!r}; its parameters are {self.param_names}")

    def defaults(self) -> dict[str, float]:
        return {p.name: float(p.default) for p in self.params}

    def values(self, values: Mapping[str, float] | None = None, **kw: float) -> dict[str, float]:
        """The canonical design: every parameter by name in schema order, defaults filled in,
        each checked (``ValueError`` naming an unknown or out-of-range parameter)."""
        given = dict(values or {}, **kw)
        unknown = set(given) - set(self.param_names)
        if unknown:
            raise ValueError(f"family {self.name!r} has no parameter(s) {sorted(unknown)}; "
                             f"its parameters are {self.param_names}")
        return {p.name: (p.check(given[p.name]) if given.get(p.name) is not None else float(p.default))
                for p in self.params}

    def build(self, values: Mapping[str, float] | None = None, **kw: float) -> Layout:
        """The layout of a design (defaults for the parameters not given); its ``design`` holds the
        canonical values and its ``name`` is the family's."""
        v = self.values(values, **kw)
        lay = self.builder(**v)
        if not isinstance(lay, Layout):
            raise TypeError(f"family {self.name!r}: builder returned {type(lay).__name__}, not a Layout")
        return dataclasses.replace(lay, name=self.name, design=dict(v))

    def lattice(self) -> list[dict[str, float]]:
        """Every design of the product of the parameters' lattices (schema order, last fastest)."""
        out: list[dict[str, float]] = [{}]
        for p in self.params:
            out = [dict(d, **{p.name: v}) for d in out for v in p.lattice()]
        return out

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` arrays of the design box, in schema order."""
        return (np.array([p.low for p in self.params], dtype=np.float64),
                np.array([p.high for p in self.params], dtype=np.float64))


_FAMILIES: dict[str, SceneFamily] = {}
_ENTRY_POINTS_LOADED = False


def register_family(family: SceneFamily, *, override: bool = False) -> SceneFamily:
    """Add ``family`` to the registry under ``family.name``; a taken name raises ``ValueError``
    unless ``override=True``. Returns the family."""
    if not isinstance(family, SceneFamily):
        raise TypeError(f"register_family takes a SceneFamily, got {type(family).__name__}")
    if family.name in _FAMILIES and not override and _FAMILIES[family.name] is not family:
        raise ValueError(f"a scene family named {family.name!r} is already registered (pass override=True)")
    _FAMILIES[family.name] = family
    return family


def unregister_family(name: str) -> None:
    """Remove a family registered at runtime (tests, notebooks)."""
    _FAMILIES.pop(name, None)


def _load_entry_points() -> None:
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return
    _ENTRY_POINTS_LOADED = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        obj = ep.load()
        if callable(obj) and not isinstance(obj, SceneFamily):
            obj = obj()
        for fam in (obj if isinstance(obj, (list, tuple)) else [obj]):
            if fam.name not in _FAMILIES:
                register_family(fam)


def _ensure_paper() -> None:
    from . import paper_families  # noqa: F401  (registers the paper's three on import)
    from . import more_families  # noqa: F401  (then obstacle, free-vestibule, building)


def get_family(name: str) -> SceneFamily:
    """The family registered as ``name`` (entry points are scanned on the first unknown name)."""
    _ensure_paper()
    if isinstance(name, SceneFamily):
        return name
    if name not in _FAMILIES:
        _load_entry_points()
    try:
        return _FAMILIES[name]
    except (KeyError, TypeError):
        raise ValueError(f"layout must be a registered scene family {family_names()}, got {name!r}") from None


def routing_of(layout: Layout) -> str:
    """The routing rule of the registered family that built ``layout`` (``"nearest"`` for a layout
    made by hand or by an unregistered family)."""
    fam = _FAMILIES.get(layout.name)
    return fam.routing if fam is not None and layout.design else "nearest"


def family_names() -> tuple[str, ...]:
    """Names of the registered families, in registration order."""
    _ensure_paper()
    return tuple(_FAMILIES)


def families() -> Iterable[SceneFamily]:
    _ensure_paper()
    return tuple(_FAMILIES.values())
