"""Geometrically scaled copies of the paper's 1-door vestibule for large-``N`` benchmarks.

The paper's scene is 200 agents in a 20 m × 20 m room (0.5 agents/m²). To keep that density for
``N`` agents the room side becomes ``L = 20 √(N/200)`` m, and every other length of the layout
(vestibule depth ``d·D``, door widths ``w·D`` and ``DS``) scales by ``L / 20`` so the scene stays
similar. The agents keep their size. Built from :mod:`evacgym.sfm.geometry` primitives.
"""

from __future__ import annotations

import math

from .geometry import Door, Layout, Region, Segment
from .params import DIAMETER

__all__ = ["room_side", "scaled_one_door", "scaled_no_vestibule"]

_EAST = (1.0, 0.0)


def room_side(n_agents: int, density: float = 0.5) -> float:
    """Side [m] of the square room holding ``n_agents`` at ``density`` agents/m²."""
    if isinstance(n_agents, bool) or not isinstance(n_agents, int) or n_agents < 1:
        raise ValueError(f"n_agents must be an integer >= 1, got {n_agents!r}")
    if not (isinstance(density, (int, float)) and 0 < density <= 5):
        raise ValueError(f"density must be in (0, 5] agents/m^2, got {density!r}")
    return math.sqrt(n_agents / density)


def _wall_x(x: float, lo: float, hi: float, side: float) -> list[Segment]:
    return [Segment(x, 0.0, x, lo), Segment(x, hi, x, side)]


def scaled_one_door(n_agents: int, d: float = 4.0, w: float = 6.0, density: float = 0.5) -> Layout:
    """The 1-door vestibule scaled to hold ``n_agents`` at ``density`` (paper: 200 at 0.5)."""
    side = room_side(n_agents, density)
    s = side / 20.0
    depth = d * DIAMETER * s
    x_exit = side + depth
    c = side / 2
    wv = w * DIAMETER * s
    ds = 4 * DIAMETER * s
    walls = [Segment(0.0, 0.0, 0.0, side), Segment(0.0, 0.0, x_exit, 0.0), Segment(0.0, side, x_exit, side)]
    walls += _wall_x(side, c - wv / 2, c + wv / 2, side) + _wall_x(x_exit, c - ds / 2, c + ds / 2, side)
    doors = (
        Door(Segment(side, c - wv / 2, side, c + wv / 2), stage=0, role="vestibule", normal=_EAST, name="vestibule"),
        Door(Segment(x_exit, c - ds / 2, x_exit, c + ds / 2), stage=1, role="exit", normal=_EAST, name="exit"),
    )
    regions = {"room": Region(0.0, side, 0.0, side),
               "inner_vestibule": Region(side, x_exit, c - ds / 2, c + ds / 2)}
    return Layout(name=f"one-door-x{s:.3g}", walls=tuple(walls), doors=doors, spawn=Region(0.0, side, 0.0, side),
                  regions=regions, d=d, w=w, exit_width=ds)


def scaled_no_vestibule(n_agents: int, w: float = 4.0, density: float = 0.5) -> Layout:
    """The bare room scaled to hold ``n_agents`` at ``density``; exit ``w·D·L/20`` wide."""
    side = room_side(n_agents, density)
    s = side / 20.0
    c = side / 2
    wd = w * DIAMETER * s
    walls = [Segment(0.0, 0.0, 0.0, side), Segment(0.0, 0.0, side, 0.0), Segment(0.0, side, side, side)]
    walls += _wall_x(side, c - wd / 2, c + wd / 2, side)
    door = Door(Segment(side, c - wd / 2, side, c + wd / 2), stage=0, role="exit", normal=_EAST, name="exit")
    return Layout(name=f"none-x{s:.3g}", walls=tuple(walls), doors=(door,), spawn=Region(0.0, side, 0.0, side),
                  regions={"room": Region(0.0, side, 0.0, side)}, w=w, exit_width=wd)
