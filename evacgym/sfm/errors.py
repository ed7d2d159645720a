"""Errors raised by the engine."""

from __future__ import annotations

__all__ = ["SimulationError"]


class SimulationError(RuntimeError):
    """The integration left the physical regime: a non-finite value (``kind="nonfinite"``), a speed
    above the bound (``"speed"``), an agent that crossed a wall (``"wall"``, ``wall`` its segment) or
    a pair overlapping by more than ``max_overlap`` (``"overlap"``, ``other`` the second agent's id).
    ``step``, ``time`` [s] and ``agent`` (its id) say where."""

    def __init__(self, message: str, *, kind: str, step: int, time: float, agent: int, wall: int = -1,
                 other: int = -1):
        super().__init__(message)
        self.kind = kind
        self.step = step
        self.time = time
        self.agent = agent
        self.wall = wall
        self.other = other
