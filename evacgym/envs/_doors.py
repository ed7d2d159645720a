"""Sliding leaves for the vestibule doors of a layout (used by ``DoorControl-v1``).

Every vestibule door (a door of stage 0) lies in the inner wall, the line ``x = 20`` m. A door's
*opening* ``f ∈ [0, 1]`` is the fraction of its width left open by its leaves; the leaves are wall
segments (walls and panels act the same in the engine) that slide along the wall line and park
inside it when open:

* one door (``"one-door"``): two leaves part at the door centre, so the open part is centred on
  ``y = 10``: at opening ``f`` the scene is the static one-door layout of width ``f·w``;
* two doors (``"two-door"``): one leaf per door slides from the door's outer jamb towards the
  middle panel, so the open part is next to the panel: at openings ``f`` the scene is the static
  two-door layout of total width ``f·w``.

The inner wall is rebuilt as one piece per closed stretch (a leaf joins the wall it slides out of,
so a partly open door has exactly the jambs of the static layout of that width, with no extra
segment joints). The walls keep the layout's order, and at full opening they are the layout's own
arrays, so a fully open door control scene is bit-for-bit the static layout.

Door lines follow the open part (routing aims at it, crossings are counted between its jambs).
A closed door's line shrinks to ``CLOSED_WIDTH`` at the point where its leaves meet; when another
vestibule door is open at all, a closed door's line is moved out of the scene
(``HIDDEN_Y``) so routing sends the crowd to the open doors instead.
"""

from __future__ import annotations

import numpy as np

from ..sfm.geometry import Layout, Region

__all__ = ["VestibuleDoors", "misplaced_agents", "approach", "CLOSED_WIDTH", "HIDDEN_Y"]

#: Width of a closed door's line [m] (the engine needs distinct jambs; nobody fits through).
CLOSED_WIDTH = 1e-6
#: Where a closed door's line is parked when other vestibule doors are open [m].
HIDDEN_Y = -1.0e4

_TOL = 1e-9


#: Open gaps narrower than this [m] count as closed (a leaf a rounding error short of its jamb).
MIN_GAP = 1e-6

class VestibuleDoors:
    """Geometry of a layout's vestibule doors as a function of their openings.

    Args:
        layout: a layout whose controlled doors lie in one vertical wall line (the paper's
            vestibules).
        names: the doors with sliding leaves (:attr:`evacgym.sfm.families.SceneFamily.sliding_doors`);
            default every inner door of stage 0.
    """

    def __init__(self, layout: Layout, names: tuple[str, ...] | None = None) -> None:
        self.layout = layout
        if names is None:  # every inner door of stage 0
            self.indices = tuple(k for k, d in enumerate(layout.doors) if d.stage == 0 and d.role != "exit")
        else:  # the scene family's sliding doors present in this design, in layout order (a design may
            # leave one out, e.g. free-vestibule's second door at width 0)
            self.indices = tuple(k for k, d in enumerate(layout.doors) if d.name in names)
        if not self.indices:
            raise ValueError(f"layout {layout.name!r} has no vestibule doors to control")
        segs = [layout.doors[k].segment for k in self.indices]
        x = segs[0].x0
        for s in segs:
            if abs(s.x0 - x) > _TOL or abs(s.x1 - x) > _TOL or s.y1 <= s.y0:
                raise ValueError("controlled doors must lie in one vertical wall, listed bottom to top")
        self.x = x
        self.spans = tuple((s.y0, s.y1) for s in segs)
        self.names = tuple(layout.doors[k].name for k in self.indices)
        self.mode = "centre" if len(segs) == 1 else "inner"
        mid = 0.5 * (layout.spawn.ymin + layout.spawn.ymax)
        # Where each door's leaves meet when closed (its anchor): the centre, or the jamb nearest the
        # middle of the wall (the middle panel of the two-door layout).
        self.anchors = tuple(0.5 * (lo + hi) if self.mode == "centre" else (hi if hi <= mid else lo)
                             for lo, hi in self.spans)
        walls = layout.wall_array()
        on_line = (np.abs(walls[:, 0] - x) < _TOL) & (np.abs(walls[:, 2] - x) < _TOL)
        if not on_line.any():
            raise ValueError("no wall pieces found on the controlled doors' wall line")
        self._walls = walls
        self._insert = int(np.argmax(on_line))
        self._others_before = walls[: self._insert][~on_line[: self._insert]]
        self._others_after = walls[self._insert:][~on_line[self._insert:]]
        line = walls[on_line]
        ys = np.concatenate([line[:, 1], line[:, 3], [v for sp in self.spans for v in sp]])
        self.line_range = (float(ys.min()), float(ys.max()))

    @property
    def n(self) -> int:
        return len(self.indices)

    @property
    def widths(self) -> tuple[float, ...]:
        """Full widths of the doors [m]."""
        return tuple(hi - lo for lo, hi in self.spans)

    def open_span(self, k: int, f: float) -> tuple[float, float] | None:
        """Open part ``(y_lo, y_hi)`` of door ``k`` at opening ``f`` (``None`` when closed)."""
        lo, hi = self.spans[k]
        if f >= 1.0:
            return lo, hi
        length = f * (hi - lo)
        if f <= 0.0 or length < MIN_GAP:
            # a leaf that stops a rounding error short of its jamb closes the door: a gap of zero
            # width would be a door line of zero length, which the engine refuses
            return None
        if self.mode == "centre":
            c = 0.5 * (lo + hi)
            return c - 0.5 * length, c + 0.5 * length
        a = self.anchors[k]
        return (a, a + length) if a == lo else (a - length, a)

    def walls(self, openings) -> np.ndarray:
        """Wall segments ``(M, 4)`` at these openings (the layout's own array when all are 1)."""
        op = [float(f) for f in openings]
        if all(f >= 1.0 for f in op):
            return self._walls.copy()
        gaps = sorted(s for s in (self.open_span(k, f) for k, f in enumerate(op)) if s is not None)
        pieces, y = [], self.line_range[0]
        for lo, hi in gaps:
            if lo > y:
                pieces.append((self.x, y, self.x, lo))
            y = hi
        if y < self.line_range[1]:
            pieces.append((self.x, y, self.x, self.line_range[1]))
        mid = np.array(pieces, dtype=np.float64).reshape(-1, 4)
        return np.concatenate([self._others_before, mid, self._others_after])

    def door_lines(self, openings, *, reroute: bool = True) -> list[tuple[int, tuple[float, float, float, float]]]:
        """``(layout door index, segment)`` for each controlled door at these openings."""
        op = [float(f) for f in openings]
        any_open = any(f > 0.0 for f in op)
        out = []
        for k, f in enumerate(op):
            span = self.open_span(k, f)
            if span is None:
                if reroute and any_open:
                    y0 = HIDDEN_Y - 10.0 * k
                    span = (y0, y0 + CLOSED_WIDTH)
                else:
                    a = self.anchors[k]
                    lo, hi = self.spans[k]
                    if self.mode == "centre":
                        span = (a - 0.5 * CLOSED_WIDTH, a + 0.5 * CLOSED_WIDTH)
                    else:
                        span = (a, a + CLOSED_WIDTH) if a == lo else (a - CLOSED_WIDTH, a)
            elif f >= 1.0:
                seg = self.layout.doors[self.indices[k]].segment
                out.append((self.indices[k], (seg.x0, seg.y0, seg.x1, seg.y1)))
                continue
            out.append((self.indices[k], (self.x, span[0], self.x, span[1])))
        return out

    def leaves(self, openings) -> list[tuple[float, float, float, float]]:
        """The closed parts of the doorways (for drawing)."""
        out = []
        for k, f in enumerate(openings):
            lo, hi = self.spans[k]
            span = self.open_span(k, float(f))
            if span is None:
                out.append((self.x, lo, self.x, hi))
                continue
            if span[0] > lo + _TOL:
                out.append((self.x, lo, self.x, span[0]))
            if span[1] < hi - _TOL:
                out.append((self.x, span[1], self.x, hi))
        return out

    def front_regions(self, depth: float) -> tuple[Region, ...]:
        """The rectangle of ``depth`` metres in front of (upstream of) each door, full door width."""
        return tuple(Region(self.x - depth, self.x, lo, hi) for lo, hi in self.spans)


def misplaced_agents(sim, layout: Layout) -> np.ndarray:
    """Ids of agents still inside whose centre is outside the region of their stage (the room for
    stage 0, the vestibule for stage 1): agents a crowd pressed past a wall line.

    The engine remembers which side of each wall an agent is on, but that memory is reset when the
    walls are replaced (``Simulation.set_walls``), so walls are only replaced while this is empty.
    """
    room = layout.regions.get("room")
    vest = layout.regions.get("vestibule")
    if room is None or vest is None:
        return np.zeros(0, dtype=np.int64)
    a = sim.active()
    st = a["stage"]
    x, y = a["x"], a["y"]
    bad = ((st == 0) & ~room.contains(x, y)) | ((st == 1) & ~vest.contains(x, y))
    return a["id"][bad]


def approach(current: np.ndarray, target: np.ndarray, max_delta: np.ndarray) -> np.ndarray:
    """Move ``current`` towards ``target`` by at most ``max_delta`` (per component); a component
    within reach lands exactly on its target (so fully open means exactly 1.0)."""
    step = np.clip(target - current, -max_delta, max_delta)
    return np.where(np.abs(target - current) <= max_delta, target, current + step)
