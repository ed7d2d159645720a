"""The engine's numerical choices in one place: :class:`Numerics`.

A *numerical* choice changes how the equations are solved, not which equations: with a fine
enough step every setting converges to the same dynamics (the work–precision study,
docs/performance.md). Everything else stays where it was:

================================  ==========================================================
where                             what
================================  ==========================================================
:class:`Numerics` (this module)   integrator, dt, skin, far_every, far_gap, wall_lookup,
                                  parallel, threads, reorder, social_exp, far_list — how the
                                  ODE is integrated and how the force sums are organised
:class:`~evacgym.sfm.SFMParams`   the paper's physical constants (A, B, κ, k_n, R, v_d, τ, the
                                  cutoffs, ...)
:class:`~evacgym.sfm.Reading` /   the paper's unstated *modelling* choices: ``routing`` (how
Simulation keywords               an agent picks its door), ``removal_distance`` (when a
                                  leaver vanishes), ``initial_speed`` (the initial
                                  velocities), the vestibule placement — each changes the
                                  modelled dynamics, whatever the step
:func:`~evacgym.sfm.simulate`     what is measured and when: ``time_limit``,
keywords                          ``evac_fraction``, ``sample_interval``, ``measure``,
                                  ``blocking_band``, ``record``
================================  ==========================================================

``social_cutoff`` is a parameter of the force law (it is in the validated table because the
study varied it) and stays in :class:`~evacgym.sfm.SFMParams`; ``far_gap`` must lie below it,
which :class:`~evacgym.sfm.Simulation` checks (the one check that needs both).

``Numerics()`` is the engine's validated default (``split``, ``dt = 1e-3`` s, the far social forces
every 4 steps from a far list of their own, the exponential inlined; engine 0.3.0, see
:data:`DEFAULT_FAR_EVERY`);
``Numerics.paper()`` is the paper's setting (velocity Verlet, ``dt = PAPER_DT = 1e-4`` s).
The engine's entry points take ``numerics=``; the historical keywords (``dt=``,
``integrator=``, ...) still work and are folded into one :class:`Numerics`
(:func:`resolve_numerics`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Mapping

import numpy as np
from numba.core import config as _numba_config

from .forces import SOCIAL_EXPS
from .integrate import INTEGRATORS, integrator_code

__all__ = ["Numerics", "NUMERICS_FIELDS", "resolve_numerics", "given_numerics", "PAPER_DT", "ACCURATE_FAST", "DEFAULT_DT",
           "DEFAULT_INTEGRATOR", "DEFAULT_SKIN", "DEFAULT_FAR_EVERY", "DEFAULT_FAR_GAP", "ENGINE_0_2_NUMERICS", "WALL_LOOKUPS",
           "SOCIAL_EXPS"]

#: Default reference step of the paper [s].
PAPER_DT = 1e-4
#: The integrator and step of the engine's default: the fastest pair the work–precision study
#: (docs/performance.md) found accurate against the paper's setup (velocity Verlet, dt = 1e-4) on J,
#: inner density and overlap, with no failure over 30 seeds: ``simulate(scene, **ACCURATE_FAST)``
#: (≈ 10× fewer force evaluations; with the default ``far_every`` of the split integrator).
ACCURATE_FAST = {"integrator": "split", "dt": 1e-3}
#: The engine's defaults: ``ACCURATE_FAST``, validated against the paper's setting on 30 seeds in
#: each of the three layouts (README, "Accuracy"). ``Numerics.paper()`` is the paper's own
#: integrator and step.
DEFAULT_DT = ACCURATE_FAST["dt"]
DEFAULT_INTEGRATOR = ACCURATE_FAST["integrator"]
#: Default Verlet-list skin [m] (see docs/performance.md).
DEFAULT_SKIN = 0.2
#: ``far_every`` when not given (``Numerics(far_every=None)``), per integrator [steps]. Engine 0.3.0:
#: 4 for ``split`` — at 1e-3 s equivalent to ``far_every=1`` head to head in all three layouts
#: (400 paired seeds, docs/performance.md, "Fifth round"), 1.6× faster — and 1 for velocity Verlet,
#: whose validated steps were studied without multiple time stepping. Engine 0.2.x: 1 for both.
DEFAULT_FAR_EVERY = {"split": 4, "velocity_verlet": 1}
#: The fields that give engine 0.2.x's default today (``Numerics(**ENGINE_0_2_NUMERICS)``): no multiple
#: time stepping, one pair list, ``math.exp``.
ENGINE_0_2_NUMERICS = {"far_every": 1, "far_list": False, "social_exp": "libm"}
#: ``far_gap`` when not given [m]; lowered to the social cutoff of a run whose cutoff is smaller.
DEFAULT_FAR_GAP = 0.3
#: How walls are found for the wall forces (``Numerics(wall_lookup=...)``).
WALL_LOOKUPS = ("cells", "all")


def real_in(name: str, value: Any, low: float, high: float, *, low_open: bool = True) -> float:
    """``value`` as a float if it is a finite real number in the range, else a one-line
    ``ValueError`` naming ``name`` and the range."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    ok = (v > low if low_open else v >= low) and v <= high
    if not (math.isfinite(v) and ok):
        raise ValueError(f"{name} must be in {'(' if low_open else '['}{low:g}, {high:g}], got {value!r}")
    return v


def _flag(name: str, value: Any, *, none: bool = False) -> bool | None:
    """A boolean (``True``/``False``, numpy bools, 0 or 1; ``None`` where allowed)."""
    if value is None and none:
        return None
    if isinstance(value, (bool, np.bool_)) or (isinstance(value, (int, np.integer)) and value in (0, 1)):
        return bool(value)
    raise ValueError(f"{name} must be True or False{' or None' if none else ''}, got {value!r}")


def _count(name: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


@dataclass(frozen=True, kw_only=True)
class Numerics:
    """How the engine integrates the model (no field changes the physics; see the module docstring).

    =============  ===============  ======  ==========================  ===========================================
    field          type             unit    default                     range, meaning
    =============  ===============  ======  ==========================  ===========================================
    ``integrator`` str              —       ``"split"``                 ``"velocity_verlet"`` (the paper's; alias
                                                                        ``"verlet"``) or ``"split"`` (exact friction
                                                                        and desire relaxation, :mod:`.integrate`)
    ``dt``         float            s       ``1e-3`` (``DEFAULT_DT``)   ``(0, 0.05]``: the time step
    ``skin``       float            m       ``0.2``                     ``[0, 2]``: Verlet-list skin; the list is
                                                                        rebuilt once an agent moved ``skin/2``
                                                                        (0: every step); results do not depend on
                                                                        it up to rounding
    ``far_every``  int | None       steps   ``None``: 4 for ``split``,  ``[1, 64]``: multiple time stepping (r-RESPA):
                                            1 for velocity Verlet       the far part of the social forces is
                                            (``DEFAULT_FAR_EVERY``)     evaluated every ``far_every`` steps
                                                                        (:attr:`mts` is the value a run uses)
    ``far_gap``    float | None     m       ``None``: 0.3               ``(0.1, 1000]``, and at most the run's
                                            (``DEFAULT_FAR_GAP``), or   ``social_cutoff`` when given with
                                            a smaller social cutoff     ``far_every > 1``: surface gap beyond
                                                                        which a pair's social force is all far
                                                                        (smooth switch over the 0.1 m below it)
    ``wall_lookup`` str             —       ``"cells"``                 ``"cells"`` (walls listed per 0.5 m cell) or
                                                                        ``"all"`` (every wall; same forces, for
                                                                        benchmarking the lookup)
    ``parallel``   bool             —       ``False``                   forces on numba threads (identical results)
    ``threads``    int | None       —       ``None`` (numba's)          ``[1, NUMBA_NUM_THREADS]``: threads of
                                                                        ``parallel`` (a :class:`~.batch.Batch`: of
                                                                        the batch)
    ``reorder``    bool | None      —       ``None`` (on for N ≥ 5000)  sort slots by cell at each list rebuild
                                                                        (memory locality; ``ids`` stay)
    ``social_exp`` str              —       ``"inline"``                how ``e^{g/B}`` of the social forces is
                                                                        evaluated (``SOCIAL_EXPS``): ``"libm"``
                                                                        (``math.exp``), ``"inline"`` (glibc's
                                                                        algorithm inlined: the same bits as
                                                                        ``math.exp`` on x86-64 glibc with FMA),
                                                                        ``"table"`` (cheaper, relative error
                                                                        ≤ 2.4e-12); see :mod:`.forces`
    ``far_list``   bool             —       ``True``                    with ``far_every > 1``: near and far pairs
                                                                        in lists of their own, split at each list
                                                                        build (same bits, less work per step)
    =============  ===============  ======  ==========================  ===========================================

    A bad value is a one-line ``ValueError`` naming the field and its range. The instance is
    frozen and hashable; :meth:`replace` gives a modified copy, :meth:`to_dict` its fields.
    """

    integrator: str = DEFAULT_INTEGRATOR
    dt: float = DEFAULT_DT
    skin: float = DEFAULT_SKIN
    far_every: int | None = None
    far_gap: float | None = None
    wall_lookup: str = "cells"
    parallel: bool = False
    threads: int | None = None
    reorder: bool | None = None
    social_exp: str = "inline"
    far_list: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.integrator, str):
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {self.integrator!r}")
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen: normalise in place)
        put("integrator", INTEGRATORS[integrator_code(self.integrator)])  # the alias "verlet" -> canonical
        put("dt", real_in("dt", self.dt, 0.0, 0.05))
        put("skin", real_in("skin", self.skin, 0.0, 2.0, low_open=False))
        if self.far_every is not None:
            put("far_every", _count("far_every", self.far_every, 1, 64))
        if self.far_gap is not None:
            put("far_gap", real_in("far_gap", self.far_gap, 0.1, 1e3))
        if not isinstance(self.wall_lookup, str) or self.wall_lookup not in WALL_LOOKUPS:
            raise ValueError(f"wall_lookup must be one of {WALL_LOOKUPS}, got {self.wall_lookup!r}")
        put("parallel", _flag("parallel", self.parallel))
        if self.threads is not None:
            n = _numba_config.NUMBA_NUM_THREADS
            if isinstance(self.threads, (bool, np.bool_)) or not isinstance(self.threads, (int, np.integer)) or not (
                    1 <= self.threads <= n):
                raise ValueError(f"threads must be in [1, {n}], got {self.threads!r}")
            put("threads", int(self.threads))
        put("reorder", _flag("reorder", self.reorder, none=True))
        if not isinstance(self.social_exp, str) or self.social_exp not in SOCIAL_EXPS:
            raise ValueError(f"social_exp must be one of {SOCIAL_EXPS}, got {self.social_exp!r}")
        put("far_list", _flag("far_list", self.far_list))

    @property
    def mts(self) -> int:
        """``far_every`` as a run uses it: the given value, else ``DEFAULT_FAR_EVERY[integrator]``."""
        return DEFAULT_FAR_EVERY[self.integrator] if self.far_every is None else self.far_every

    @classmethod
    def paper(cls, **overrides: Any) -> "Numerics":
        """The paper's setting: velocity Verlet at ``dt = PAPER_DT`` (1e-4 s), the reference of the
        work–precision study; ``overrides`` set other fields."""
        return cls(**{"integrator": "velocity_verlet", "dt": PAPER_DT, **overrides})

    def replace(self, **changes: Any) -> "Numerics":
        """A copy with ``changes`` (validated)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields by name (JSON-ready)."""
        return asdict(self)


#: The field names of :class:`Numerics`, in order (the historical keywords of the engine).
NUMERICS_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(Numerics))


def _as_numerics(value: Numerics | Mapping[str, Any], name: str = "numerics") -> Numerics:
    if isinstance(value, Numerics):
        return value
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(NUMERICS_FIELDS))
        if unknown:
            raise ValueError(f"{name}: unknown field(s) {', '.join(map(repr, unknown))}; "
                             f"Numerics has {', '.join(NUMERICS_FIELDS)}")
        return Numerics(**value)
    raise TypeError(f"{name} must be a Numerics, a dict of its fields or None, got {type(value).__name__}")


def resolve_numerics(numerics: Numerics | Mapping[str, Any] | None, legacy: Mapping[str, Any], where: str
                     ) -> Numerics:
    """One :class:`Numerics` from ``numerics=`` and the historical keywords ``legacy``
    (``dt=``, ``integrator=``, ... as given to ``where``, e.g. ``"simulate"``).

    ``legacy`` may only hold :data:`NUMERICS_FIELDS` (else ``TypeError`` naming the others). With
    ``numerics`` given, a legacy keyword must agree with its field (after normalisation:
    ``"verlet"`` equals ``"velocity_verlet"``), else a one-line ``ValueError``; the fields it does
    not name keep ``numerics``' values.
    """
    unknown = sorted(set(legacy) - set(NUMERICS_FIELDS))
    if unknown:
        raise TypeError(f"{where}() got unknown keyword(s) {', '.join(map(repr, unknown))}; "
                        f"numerical options are {', '.join(NUMERICS_FIELDS)} (or numerics=Numerics(...))")
    if numerics is None:
        return Numerics(**legacy)
    base = _as_numerics(numerics)
    if legacy:
        given = Numerics(**legacy)  # validates and normalises the legacy values
        for k in legacy:
            if k in ("far_every", "far_gap") and legacy[k] is None:
                continue  # "not given": the numerics' own (resolved for its integrator / cutoff)
            a, b = (base.mts, given.mts) if k == "far_every" else (getattr(base, k), getattr(given, k))
            if a != b:
                raise ValueError(f"{where}(): {k}={legacy[k]!r} conflicts with numerics.{k}={a!r}; "
                                 f"give {k} in one place")
    return base


def given_numerics(numerics: Numerics | Mapping[str, Any] | None, where: str, **given: Any) -> Numerics:
    """:func:`resolve_numerics` for an API whose own numerics keywords default to ``None`` (an
    environment's ``dt=None``, ``threads=None``): ``given`` holds them, ``None`` meaning "not given"."""
    return resolve_numerics(numerics, {k: v for k, v in given.items() if v is not None}, where)
