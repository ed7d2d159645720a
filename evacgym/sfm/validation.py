"""Which numerical settings the work–precision study validated, in which domain, and a per-run physical check.

The table :data:`VALIDATED` lists the settings (integrator, time step, social cutoff, multiple-
time-step factor) whose ensemble results agreed with the paper's setting (velocity Verlet,
``dt = 1e-4`` s, cutoff 1 m), each with the **domain** the study ran it in: the reading, the scene
families, and the ranges of ``N`` and ``v_d``. Today's rows come from one study: reading ``spec``
(the engine's defaults), the three paper layouts (no vestibule; 1-door d = 4, w = 6; 2-doors
d = 4, w = 8), ``N = 200``, ``v_d = 6``, 30 paired seeds, under the criterion of that time (every
paired difference's 95 % CI of J, the inner-vestibule density, the mean overlap and the exit
blocking probability contains 0 or lies within 2 % of the reference mean, and no run failed).
The study::

    evacgym accuracy --workers 2 --seeds 30 --traj-seeds 2 --out docs/accuracy.json --plot docs/img/accuracy_layouts.png

(results and the table in ``docs/performance.md``, "Work–precision study"). New settings and new
domains (another reading, family, N or v_d) enter the table only through that study, now under its
equivalence criterion (the whole CI inside ±3 % of the reference, ±0.1 p/m² for ρ).

A second study ran under the paper tasks' reading ``exit-slip`` (:data:`EXIT_SLIP_STUDY_COMMAND`,
120, then up to 400 paired seeds): it validated split 1e-3 in the two vestibule layouts (without
multiple time stepping at 120 seeds, the engine default ``far_every=4`` at 240) and velocity Verlet
5e-4 in all three layouts. Split without a vestibule stays undecided under that reading (J +2.7 %).

A run whose setting is in the table but which lies outside every domain of that setting (e.g. the
default under ``exit-slip``, or at N = 50) says ``validation: "extrapolated"`` and
``validated = False`` (:func:`check_run`, :func:`domain_reasons`).

A run outside the table still runs, but :func:`warn_unvalidated` warns once per process and
setting with :class:`AccuracyWarning`, and its :class:`~evacgym.sfm.EvacuationResult` says
``validated = False``.

The **physical per-run check**: the engine records the largest distance any agent moved in one
step (``Simulation.stats()["max_step_m"]``). The social force falls off over ``B`` (0.08 m in the
paper), so a step that moves an agent a sizeable fraction of ``B`` samples the force too coarsely;
a run whose ``max_step_m`` exceeds ``MAX_STEP_FRACTION · B`` is flagged ``validated = False`` even
at a validated setting (e.g. far above the paper's ``v_d`` range). ``MAX_STEP_FRACTION`` was chosen
from the study's measured ``max_step_m`` (see its comment).
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

from .paper_families import BARE_ROOM, ONE_DOOR, PAPER_FAMILIES, TWO_DOOR

__all__ = ["AccuracyWarning", "ValidatedSetting", "VALIDATED", "MAX_STEP_FRACTION", "STUDY_COMMAND",
           "EXIT_SLIP_STUDY_COMMAND",
           "STUDY_READING", "STUDY_FAMILIES", "STUDY_N", "STUDY_VD", "VALIDATION_SCHEME", "is_validated",
           "validated_rows", "domain_reasons", "domain_text", "max_step_bound", "check_run", "family_of", "run_reading",
           "warn_unvalidated"]

#: The command that produced :data:`VALIDATED` (docs/performance.md, "Work–precision study").
STUDY_COMMAND = ("evacgym accuracy --workers 2 --seeds 30 --traj-seeds 2 --out docs/accuracy.json "
                 "--plot docs/img/accuracy_layouts.png")


class AccuracyWarning(UserWarning):
    """A simulation runs at a numerical setting the work–precision study did not validate."""


#: The domain the study ran every row of :data:`VALIDATED` in: the reading ``spec`` (the engine's
#: defaults), the paper's three families, ``N = 200`` and ``v_d = 6`` m/s only.
STUDY_READING = "spec"
STUDY_FAMILIES = tuple(f.name for f in PAPER_FAMILIES)
STUDY_N = (200, 200)
STUDY_VD = (6.0, 6.0)


class ValidatedSetting(NamedTuple):
    """One row of the validated table: a numerical setting and the domain it was validated in.

    Attributes:
        integrator: ``"velocity_verlet"`` or ``"split"``.
        dt: time step [s].
        social_cutoff: surface-gap cutoff of the social force [m].
        mts: multiple-time-step factor (1 = every force every step).
        reading: name of the reading (:mod:`evacgym.sfm.readings`) the study ran under.
        families: the scene families (:mod:`evacgym.sfm.families` names) it ran.
        n_range: smallest and largest number of agents it ran (inclusive).
        vd_range: smallest and largest desired speed it ran [m/s] (inclusive).
        note: where it comes from.
    """

    integrator: str
    dt: float
    social_cutoff: float
    mts: int
    reading: str
    families: tuple[str, ...]
    n_range: tuple[int, int]
    vd_range: tuple[float, float]
    note: str = ""

    def covers(self, reading: str | None, family: str | None, n_agents: int, v_d: float) -> list[str]:
        """Why a run of this setting lies outside this row's domain (empty: it lies inside)."""
        out = []
        if reading != self.reading:
            out.append(f"reading {reading or 'custom (options of no named reading)'} (validated: {self.reading})")
        if family not in self.families:
            out.append(f"family {family or 'hand-made layout'} (validated: {', '.join(self.families)})")
        if not self.n_range[0] <= int(n_agents) <= self.n_range[1]:
            out.append(f"N = {n_agents} (validated: {_range_text(self.n_range)})")
        if not (self.vd_range[0] - _ABS_TOL <= float(v_d) <= self.vd_range[1] + _ABS_TOL):
            out.append(f"v_d = {v_d:g} m/s (validated: {_range_text(self.vd_range)} m/s)")
        return out


def _range_text(r: tuple) -> str:
    return f"{r[0]:g}" if r[0] == r[1] else f"{r[0]:g}-{r[1]:g}"


_STUDY = dict(reading=STUDY_READING, families=STUDY_FAMILIES, n_range=STUDY_N, vd_range=STUDY_VD)

#: Settings validated by the study (see the module docstring), each with the domain the study ran
#: it in (:data:`STUDY_READING`, :data:`STUDY_FAMILIES`, :data:`STUDY_N`, :data:`STUDY_VD`: exactly
#: what it ran, no wider). The reference is validated by definition; the others passed the study's
#: criterion of that time (CI contains 0 or lies within 2 %) in all three layouts, 30 seeds. They are
#: to be re-run under the equivalence criterion (``evacgym accuracy``, docs/performance.md) before
#: the default changes.
VALIDATED: tuple[ValidatedSetting, ...] = (
    ValidatedSetting("velocity_verlet", 1e-4, 1.0, 1, **_STUDY, note="the paper's setting (the study's reference)"),
    ValidatedSetting("velocity_verlet", 5e-4, 1.0, 1, **_STUDY,
                     note="accurate in all three layouts, 30 seeds (docs/accuracy.json)"),
    ValidatedSetting("split", 1e-3, 1.0, 1, **_STUDY,
                     note="accurate in all three layouts, 30 seeds (docs/accuracy.json); the engine default "
                          "up to engine 0.2.x"),
    ValidatedSetting("split", 1e-3, 1.0, 2, **_STUDY,
                     note="far_every=2 (far_gap 0.3 m): accurate in all three layouts, 30 seeds (docs/accuracy.json)"),
    ValidatedSetting("split", 1e-3, 1.0, 4, **_STUDY,
                     note="far_every=4 (far_gap 0.3 m): accurate in all three layouts, 30 seeds (docs/accuracy.json); "
                          "with far_list and social_exp='inline' the engine default since engine 0.3.0: the same "
                          "verdicts as far_every=1 against velocity Verlet 1e-4 on 400 paired seeds, and equivalent "
                          "to far_every=1 head to head in all three layouts (docs/accuracy_equiv_400.json)"),
)

#: The study that validated settings under the paper tasks' reading ``exit-slip`` (docs/performance.md,
#: "Sixth round"): 120 paired seeds (300–419) per layout, then 240 (its continuation to ``--max-seeds 400``),
#: N = 200, v_d = 6, the equivalence criterion.
EXIT_SLIP_STUDY_COMMAND = (
    "evacgym accuracy --reading exit-slip --seeds 30 --max-seeds 120 --first-seed 300 --traj-seeds 0 --workers 2 "
    "--candidates split:1e-3,split:1e-3:far_every=1:far_list=false:social_exp=libm,velocity_verlet:5e-4 "
    "--bands flow=3%,mean_inner_density=0.1,mean_overlap=3%,p_block_exit=0.03 --out docs/accuracy_exit_slip_120.json"
    " (then the same with --max-seeds 400 --out docs/accuracy_exit_slip_400.json, resumed from its store)")
_EXIT_SLIP = dict(reading="exit-slip", n_range=STUDY_N, vd_range=STUDY_VD)

VALIDATED += (
    ValidatedSetting("velocity_verlet", 1e-4, 1.0, 1, families=STUDY_FAMILIES, **_EXIT_SLIP,
                     note="the paper's setting (the reference of the exit-slip study)"),
    ValidatedSetting("split", 1e-3, 1.0, 1, families=(ONE_DOOR.name, TWO_DOOR.name), **_EXIT_SLIP,
                     note="far_every=1: equivalent in both vestibule layouts, 120 seeds (docs/accuracy_exit_slip_120.json); "
                          "undecided without a vestibule (J +2.2 %, CI to +3.9 %)"),
    ValidatedSetting("split", 1e-3, 1.0, 4, families=(ONE_DOOR.name, TWO_DOOR.name), **_EXIT_SLIP,
                     note="the engine default (far_every=4, far_list, inline): equivalent in both vestibule layouts "
                          "at 240 seeds (the 400-seed study's fourth round; undecided at 120); undecided without a "
                          "vestibule"),
    ValidatedSetting("velocity_verlet", 5e-4, 1.0, 1, families=STUDY_FAMILIES, **_EXIT_SLIP,
                     note="equivalent in all three layouts: without a vestibule at 60 seeds, in the vestibule layouts "
                          "at 400 (docs/accuracy_exit_slip_400.json); the fastest setting equivalent everywhere "
                          "under exit-slip"),
)
# Not in the table under exit-slip: split 1e-3 (either far_every) without a vestibule, undecided at 400
# seeds (J +2.7 % ± 0.9 at the default, +2.3 % ± 0.9 at far_every=1).

#: Version of the meaning of a run's ``validation`` label: 1 (before the domain check): ``"ok"`` =
#: setting in the table and step check passed, whatever the reading, family, N and v_d; 2: ``"ok"``
#: also needs the run inside a validated row's domain, else ``"extrapolated"``. The results store
#: records it per row (:mod:`evacgym.runs.store`, column ``validation_scheme``; NULL = 1).
VALIDATION_SCHEME = 2

#: Largest one-step displacement accepted, as a fraction of the force length ``B``, chosen from the
#: ``max_step_m`` the study measured (v_d = 6, N = 200, three layouts; docs/accuracy.json and
#: docs/performance.md, "Accuracy guard"): split 1e-3 moved agents at most 0.0085 m per step,
#: split 2e-3 at least 0.0131 m; B/7 = 0.0114 m lies between (≈ their geometric mean), so every
#: validated run passes with a margin of ≥ 1.3× and split 2e-3 and coarser (split 1e-2: 0.065–0.079 m,
#: its J biased by +70 % without a vestibule) fail.
MAX_STEP_FRACTION = 1.0 / 7.0

_REL_TOL = 1e-9
_ABS_TOL = 1e-9
_warned: set[tuple] = set()


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= _REL_TOL * max(abs(a), abs(b), 1e-300)


def _same_setting(s: ValidatedSetting, integrator: str, dt: float, social_cutoff: float, mts: int) -> bool:
    dt = float(dt)
    return (s.integrator == integrator and (dt <= s.dt or _close(s.dt, dt))
            and _close(s.social_cutoff, float(social_cutoff)) and s.mts == int(mts))


def validated_rows(integrator: str, dt: float, social_cutoff: float, mts: int = 1) -> list[ValidatedSetting]:
    """The rows of :data:`VALIDATED` whose setting covers ``(integrator, dt [s], social_cutoff [m], mts)``
    (a finer step of a row's step counts, see :func:`is_validated`); their domains may differ."""
    return [s for s in VALIDATED if _same_setting(s, integrator, dt, social_cutoff, mts)]


def is_validated(integrator: str, dt: float, social_cutoff: float, mts: int = 1) -> bool:
    """Whether ``(integrator, dt [s], social_cutoff [m], mts)`` is covered by :data:`VALIDATED` (pure;
    the setting only: :func:`domain_reasons` checks the run's reading, family, N and v_d).

    A step no larger than a validated step of the same integrator, cutoff and multiple-time-step
    factor is covered too: both integrators converge at second order towards the reference
    (trajectory study, docs/performance.md), so a finer step is at least as close to it.
    """
    return bool(validated_rows(integrator, dt, social_cutoff, mts))


def domain_reasons(integrator: str, dt: float, social_cutoff: float, mts: int = 1, *, reading: str | None,
                   family: str | None, n_agents: int, v_d: float) -> list[str]:
    """Why a run of a validated setting lies outside every validated row's domain (pure).

    Args:
        integrator, dt, social_cutoff, mts: the run's setting (as in :func:`is_validated`).
        reading: name of the reading the run's options equal (:func:`run_reading`), ``None``: none.
        family: the run's scene family name (:func:`family_of`), ``None``: a hand-made layout.
        n_agents: agents at the start; v_d: desired speed [m/s].

    Returns:
        ``[]`` when a row of the setting covers the run (or the setting is not in the table: that is
        a failure, not an extrapolation); else the reasons against the closest row.
    """
    rows = validated_rows(integrator, dt, social_cutoff, mts)
    if not rows:
        return []
    why = [r.covers(reading, family, n_agents, v_d) for r in rows]
    return [] if any(not w for w in why) else min(why, key=len)


def domain_text(integrator: str, dt: float, social_cutoff: float, mts: int = 1) -> str:
    """The domains a setting was validated in, for messages (``"reading spec, families none/one-door/
    two-door, N 200, v_d 6 m/s"``; rows joined by ``" or "``); ``""`` for a setting not in the table."""
    return " or ".join(f"reading {r.reading}, families {'/'.join(r.families)}, N {_range_text(r.n_range)}, "
                       f"v_d {_range_text(r.vd_range)} m/s" for r in validated_rows(integrator, dt, social_cutoff, mts))


_UNSET = object()


def max_step_bound(B: float = 0.08) -> float:
    """Largest accepted one-step displacement [m]: ``MAX_STEP_FRACTION · B`` (``B`` [m])."""
    if not (math.isfinite(B) and B > 0):
        raise ValueError(f"B must be a positive length [m], got {B!r}")
    return MAX_STEP_FRACTION * B


def _fraction_text() -> str:
    inv = 1.0 / MAX_STEP_FRACTION
    return f"B/{inv:g}" if abs(inv - round(inv)) < 1e-9 else f"{MAX_STEP_FRACTION:g} B"


def check_run(integrator: str, dt: float, social_cutoff: float, max_step_m: float, B: float = 0.08,
              mts: int = 1, *, reading: "str | None | object" = _UNSET, family: "str | None | object" = _UNSET,
              n_agents: int | None = None, v_d: float | None = None) -> tuple[bool, str]:
    """``(validated, label)`` of a finished run (pure).

    Args:
        integrator, dt, social_cutoff, mts: the run's setting (units as in :func:`is_validated`).
        max_step_m: largest distance an agent moved in one step over the run [m].
        B: the social-force length of the run's parameters [m].
        reading, family, n_agents, v_d: the run's domain (see :func:`domain_reasons`; ``reading`` /
            ``family`` ``None`` = no named reading / a hand-made layout). All four or none: without
            them only the setting and the step are checked (the label's meaning before
            :data:`VALIDATION_SCHEME` 2).

    Returns:
        ``(True, "ok")`` when the setting is in the table, the step check passes and the run lies
        inside a validated row's domain; ``(False, "extrapolated")`` when only the domain fails
        (:func:`domain_reasons` says why); else ``False`` and every failure reason, e.g.
        ``"step too coarse: 0.061 m > B/7 (0.0114 m)"``.
    """
    reasons = []
    if not is_validated(integrator, dt, social_cutoff, mts):
        reasons.append(f"setting not validated: {integrator} dt={dt:g} s cutoff={social_cutoff:g} m"
                       + (f" mts={mts}" if mts != 1 else ""))
    bound = max_step_bound(B)
    if not math.isfinite(max_step_m) or max_step_m > bound:
        reasons.append(f"step too coarse: {max_step_m:.3g} m > {_fraction_text()} ({bound:.3g} m)")
    if reasons:
        return False, "; ".join(reasons)
    given = [reading is not _UNSET, family is not _UNSET, n_agents is not None, v_d is not None]
    if any(given) and not all(given):
        raise TypeError("check_run: give reading, family, n_agents and v_d together (or none of them)")
    if all(given) and domain_reasons(integrator, dt, social_cutoff, mts, reading=reading, family=family,
                                     n_agents=n_agents, v_d=v_d):
        return False, "extrapolated"
    return True, "ok"


def family_of(layout) -> str | None:
    """The registered scene family a :class:`~evacgym.sfm.geometry.Layout` was built by (its name),
    ``None`` for a hand-made layout (no family parameters recorded, or a name no family has)."""
    from .families import family_names

    return layout.name if layout.design and layout.name in family_names() else None


def _eq(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15)
    return a == b


def run_reading(reading, params, removal_distance: float, initial_speed: str, placement: str | None) -> str | None:
    """Name of the registered reading (:data:`evacgym.sfm.readings.READINGS`) whose options a run used,
    ``None`` when no named reading matches (e.g. ``removal_distance`` set by hand, a changed
    ``kappa_t``).

    Args:
        reading: the :class:`~evacgym.sfm.readings.Reading` the run was given (tried first), or ``None``.
        params: the run's :class:`~evacgym.sfm.SFMParams` after the reading was applied.
        removal_distance: the run's removal distance [m]; initial_speed: its initial-speed rule.
        placement: its vestibule placement, ``None`` when the layout has no vestibule.

    The comparison is by value: every :class:`SFMParams` field against the paper's at the run's
    ``v_d`` and social cutoff with the reading applied (a ``None`` friction
    counting as its effective value), plus removal distance, initial speeds and placement.
    """
    from dataclasses import fields

    from .params import SFMParams
    from .readings import READINGS

    def eff(p, name):  # None = the effective default: kappa_w = kappa_t, the exit and panel walls = kappa_w
        v = getattr(p, name)
        if v is None and name in ("kappa_w", "kappa_w_exit", "kappa_w_panel"):
            return p.kappa_t if p.kappa_w is None else p.kappa_w
        return v

    names = list(READINGS)
    if reading is not None and reading.name in READINGS:
        names.remove(reading.name)
        names.insert(0, reading.name)
    for name in names:
        r = READINGS[name]
        want = r.apply(SFMParams.paper(v_d=params.v_d, social_cutoff=params.social_cutoff))
        if not all(_eq(eff(params, f.name), eff(want, f.name)) for f in fields(SFMParams)):
            continue
        removal = want.agent_cutoff if r.removal_distance is None else r.removal_distance
        if not math.isclose(float(removal_distance), removal, rel_tol=0.0, abs_tol=1e-12):
            continue
        if initial_speed != r.initial_speed or (placement is not None and placement != r.placement):
            continue
        return name
    return None


def warn_unvalidated(integrator: str, dt: float, social_cutoff: float, mts: int = 1, stacklevel: int = 3) -> bool:
    """Warn (:class:`AccuracyWarning`) once per process and setting if it is not validated.

    Returns whether the setting is validated.
    """
    if is_validated(integrator, dt, social_cutoff, mts):
        return True
    key = (integrator, float(dt), float(social_cutoff), int(mts))
    if key not in _warned:
        _warned.add(key)
        warnings.warn(f"{integrator} at dt = {dt:g} s, social cutoff {social_cutoff:g} m"
                      + (f", mts {mts}" if mts != 1 else "")
                      + " is not a setting the work-precision study validated (evacgym.sfm.validation."
                      "VALIDATED); results may be biased (the run continues, its result says validated: false)",
                      category=AccuracyWarning, stacklevel=stacklevel)
    return False
