"""Which numerical settings the work–precision study validated, and a per-run physical check.

The table :data:`VALIDATED` lists the settings (integrator, time step, social cutoff, multiple-
time-step factor) whose ensemble results agreed with the paper's setting (velocity Verlet,
``dt = 1e-4`` s, cutoff 1 m) in **all three layouts** (no vestibule; 1-door d = 4, w = 6; 2-doors
d = 4, w = 8) at ``N = 200``, ``v_d = 6``, on 30 paired seeds: every paired difference's 95 % CI of
the flow ``J``, the inner-vestibule density, the mean overlap and the exit blocking probability
contains 0 or lies within 2 % of the reference mean, and no run failed. The study::

    evacgym accuracy --workers 2 --seeds 30 --traj-seeds 2 --out docs/accuracy.json --plot docs/img/accuracy_layouts.png

(results and the table in ``docs/performance.md``, "Work–precision study"). New settings (a
cheaper integrator, a multiple-time-stepping factor) enter the table only through that study
(``--candidates``).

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

__all__ = ["AccuracyWarning", "ValidatedSetting", "VALIDATED", "MAX_STEP_FRACTION", "STUDY_COMMAND",
           "is_validated", "max_step_bound", "check_run", "warn_unvalidated"]

#: The command that produced :data:`VALIDATED` (docs/performance.md, "Work–precision study").
STUDY_COMMAND = ("evacgym accuracy --workers 2 --seeds 30 --traj-seeds 2 --out docs/accuracy.json "
                 "--plot docs/img/accuracy_layouts.png")


class AccuracyWarning(UserWarning):
    """A simulation runs at a numerical setting the work–precision study did not validate."""


class ValidatedSetting(NamedTuple):
    """One row of the validated table.

    Attributes:
        integrator: ``"velocity_verlet"`` or ``"split"``.
        dt: time step [s].
        social_cutoff: surface-gap cutoff of the social force [m].
        mts: multiple-time-step factor (1 = every force every step).
        note: where it comes from.
    """

    integrator: str
    dt: float
    social_cutoff: float
    mts: int = 1
    note: str = ""


#: Settings validated by the study (see the module docstring). The reference is validated by
#: definition; the others passed the study in all three layouts.
VALIDATED: tuple[ValidatedSetting, ...] = (
    ValidatedSetting("velocity_verlet", 1e-4, 1.0, 1, "the paper's setting (the study's reference)"),
    ValidatedSetting("velocity_verlet", 5e-4, 1.0, 1, "accurate in all three layouts, 30 seeds (docs/accuracy.json)"),
    ValidatedSetting("split", 1e-3, 1.0, 1, "accurate in all three layouts, 30 seeds (docs/accuracy.json); "
                     "the engine default"),
    ValidatedSetting("split", 1e-3, 1.0, 2, "far_every=2 (far_gap 0.3 m): accurate in all three layouts, 30 seeds "
                     "(docs/accuracy.json)"),
    ValidatedSetting("split", 1e-3, 1.0, 4, "far_every=4 (far_gap 0.3 m): accurate in all three layouts, 30 seeds "
                     "(docs/accuracy.json); the fastest accurate setting, 1.24x the default's time to solution"),
)

#: Largest one-step displacement accepted, as a fraction of the force length ``B``, chosen from the
#: ``max_step_m`` the study measured (v_d = 6, N = 200, three layouts; docs/accuracy.json and
#: docs/performance.md, "Accuracy guard"): split 1e-3 moved agents at most 0.0085 m per step,
#: split 2e-3 at least 0.0131 m; B/7 = 0.0114 m lies between (≈ their geometric mean), so every
#: validated run passes with a margin of ≥ 1.3× and split 2e-3 and coarser (split 1e-2: 0.065–0.079 m,
#: its J biased by +70 % without a vestibule) fail.
MAX_STEP_FRACTION = 1.0 / 7.0

_REL_TOL = 1e-9
_warned: set[tuple] = set()


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= _REL_TOL * max(abs(a), abs(b), 1e-300)


def is_validated(integrator: str, dt: float, social_cutoff: float, mts: int = 1) -> bool:
    """Whether ``(integrator, dt [s], social_cutoff [m], mts)`` is covered by :data:`VALIDATED` (pure).

    A step no larger than a validated step of the same integrator, cutoff and multiple-time-step
    factor is covered too: both integrators converge at second order towards the reference
    (trajectory study, docs/performance.md), so a finer step is at least as close to it.
    """
    dt = float(dt)
    return any(s.integrator == integrator and (dt <= s.dt or _close(s.dt, dt))
               and _close(s.social_cutoff, float(social_cutoff)) and s.mts == int(mts) for s in VALIDATED)


def max_step_bound(B: float = 0.08) -> float:
    """Largest accepted one-step displacement [m]: ``MAX_STEP_FRACTION · B`` (``B`` [m])."""
    if not (math.isfinite(B) and B > 0):
        raise ValueError(f"B must be a positive length [m], got {B!r}")
    return MAX_STEP_FRACTION * B


def _fraction_text() -> str:
    inv = 1.0 / MAX_STEP_FRACTION
    return f"B/{inv:g}" if abs(inv - round(inv)) < 1e-9 else f"{MAX_STEP_FRACTION:g} B"


def check_run(integrator: str, dt: float, social_cutoff: float, max_step_m: float, B: float = 0.08,
              mts: int = 1) -> tuple[bool, str]:
    """``(validated, reason)`` of a finished run (pure).

    Args:
        integrator, dt, social_cutoff, mts: the run's setting (units as in :func:`is_validated`).
        max_step_m: largest distance an agent moved in one step over the run [m].
        B: the social-force length of the run's parameters [m].

    Returns:
        ``(True, "ok")`` when the setting is in the table and the step check passes, else
        ``False`` and every reason, e.g. ``"step too coarse: 0.061 m > B/7 (0.0114 m)"``.
    """
    reasons = []
    if not is_validated(integrator, dt, social_cutoff, mts):
        reasons.append(f"setting not validated: {integrator} dt={dt:g} s cutoff={social_cutoff:g} m"
                       + (f" mts={mts}" if mts != 1 else ""))
    bound = max_step_bound(B)
    if not math.isfinite(max_step_m) or max_step_m > bound:
        reasons.append(f"step too coarse: {max_step_m:.3g} m > {_fraction_text()} ({bound:.3g} m)")
    return (not reasons), ("; ".join(reasons) if reasons else "ok")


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
