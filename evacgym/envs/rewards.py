"""Pure reward functions of the environments (no simulation, no state): one definition each.

* :func:`design_reward` — the reward of ``evacgym/VestibuleDesign-v0`` (also what the design
  searchers of :mod:`evacgym.agents` optimise);
* :func:`effective_flow` — the flow a run counts with in that reward (unfinished and failed runs).
"""

from __future__ import annotations

import math

from ..sfm import DIAMETER

__all__ = ["design_reward", "effective_flow", "OVERLAP_FLOOR"]

#: Floor of the reference overlap used in the normalisation [m] (a reference crowd that never
#: overlaps would otherwise divide by zero).
OVERLAP_FLOOR = 1e-3


def _nonneg(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def effective_flow(flow: float | None, finished: bool, evacuated: int | None, time_limit: float,
                   ok: bool = True) -> float:
    """The flow [agents/s] a run counts with in :func:`design_reward`.

    * a run that finished (``evac_fraction`` of the agents left in time): its flow ``J``;
    * a run that hit ``time_limit`` [s] first: ``evacuated / time_limit``, below the flow of any run
      that finishes in time, so unfinished runs rank last with a finite reward;
    * a run that raised a simulation error (``ok=False``): 0.
    """
    if not ok:
        return 0.0
    if finished:
        if flow is None:
            raise ValueError("flow must be given for a finished run, got None")
        return _nonneg("flow", flow)
    tl = float(time_limit)
    if not math.isfinite(tl) or tl <= 0:
        raise ValueError(f"time_limit must be a finite number > 0 s, got {time_limit!r}")
    return _nonneg("evacuated", evacuated or 0) / tl


def design_reward(flow: float, overlap: float, ref_flow: float | None, ref_overlap: float | None, *,
                  flow_weight: float = 1.0, overlap_weight: float = 0.5) -> tuple[float, float]:
    """The vestibule-design reward as its two terms ``(flow_term, overlap_term)``; the reward is their sum.

    Args:
        flow: mean flow ``J`` of the design's runs [agents/s] (unfinished runs counted with
            :func:`effective_flow`).
        overlap: their mean overlap ``O`` [m].
        ref_flow: mean flow ``J₀`` of the no-vestibule reference runs on the same initial conditions
            [agents/s], or ``None`` for the raw reward.
        ref_overlap: their mean overlap ``O₀`` [m] (``None`` counts as 0; floored at
            :data:`OVERLAP_FLOOR` = 1 mm).
        flow_weight, overlap_weight: the weights (dimensionless, >= 0).

    Returns:
        With a reference: ``flow_weight · (J/J₀ − 1)`` and ``−overlap_weight · (O / max(O₀, 1 mm) − 1)``
        (dimensionless; 0 means "as good as no vestibule"). Without (``ref_flow=None``):
        ``flow_weight · J`` [agents/s] and ``−overlap_weight · O / D`` [agent diameters, D = 0.46 m].
        With both weights 0 the terms are ``(0.0, 0.0)`` whatever the measurements (nothing is divided).

    Raises:
        ValueError: a negative or non-finite measurement or weight, or a reference flow ``<= 0``
            (the reference evacuated nobody in time: raise ``time_limit``).
    """
    fw = _nonneg("flow_weight", flow_weight)
    ow = _nonneg("overlap_weight", overlap_weight)
    J = _nonneg("flow", flow)
    O = _nonneg("overlap", overlap)
    if ref_flow is None:
        return fw * J, -ow * O / DIAMETER
    J0 = float(ref_flow)
    if not math.isfinite(J0) or J0 <= 0:
        raise ValueError(f"ref_flow must be > 0 agents/s (the no-vestibule reference evacuated nobody in time; "
                         f"raise time_limit), got {ref_flow!r}")
    O0 = _nonneg("ref_overlap", 0.0 if ref_overlap is None else ref_overlap)
    if fw == 0 and ow == 0:
        return 0.0, 0.0
    return fw * (J / J0 - 1.0), -ow * (O / max(O0, OVERLAP_FLOOR) - 1.0)
