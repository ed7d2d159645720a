"""Sliding leaves for the controlled doors of a layout (used by ``DoorControl-v2`` and its earlier versions).

A controlled door sits in a straight wall line (vertical, horizontal or oblique; each door may sit
in a different wall). Its *opening* ``f ∈ [0, 1]`` is the fraction of its width left open by its
leaves; the leaves are wall segments (walls and panels act the same in the engine) that slide along
the door's own direction and park inside the wall pieces collinear with the door that touch its
jambs. Each door has a leaf mode:

* ``"centre"``: two leaves part at the door centre, so the open part is centred on it;
* ``"from_lo"`` / ``"from_hi"``: one leaf slides out of the wall at the door's first (``lo``) /
  second (``hi``) end point, so the open part is next to the other jamb;
* ``"inner"`` (the default for several doors): ``from_lo`` or ``from_hi``, whichever leaves the
  open part nearer the middle of the door's wall line.

By default one door is ``"centre"`` and several are ``"inner"``: the paper's layouts (the inner
wall, the line ``x = 20`` m) come out as before. With one door (``"one-door"``) at opening ``f``
the scene is the static one-door layout of width ``f·w``; with two (``"two-door"``) the open parts
are next to the middle panel and the scene is the static two-door layout of total width ``f·w``.

The doors and the collinear wall pieces touching their jambs form *lines* (two doors sharing a
piece are one line). Each line is rebuilt as one piece per closed stretch (a leaf joins the wall it
slides out of, so a partly open door has exactly the jambs of the static layout of that width,
with no extra segment joints); a line whose doors are all fully open keeps its own rows. The walls
keep the layout's order (a line's pieces where its first piece was), and at full opening they are
the layout's own arrays, so a fully open door control scene is bit-for-bit the static layout.

Positions along a line are measured by one coordinate (``y`` for a line steeper than 45°, else
``x``), so a point of a vertical (horizontal) line keeps its ``x`` (``y``) exactly.

Door lines of the controlled doors that are doors of the layout (stage doors, exits) follow the
open part (routing aims at it, crossings are counted between its jambs). A closed door's line
shrinks to ``CLOSED_WIDTH`` at the point where its leaves meet; when another controlled door is
open at all, a closed door's line is moved out of the scene (``HIDDEN_Y``) so routing sends the
crowd to the open doors instead. A controlled door that is only an opening in a wall (an inner door
of a floor plan, ``routing="field"``) has no door line: the floor field, rebuilt with the walls,
leads round its leaves.
"""

from __future__ import annotations

from typing import Mapping, NamedTuple

import numba as nb
import numpy as np

from ..sfm import integrate as _int
from ..sfm.geometry import Layout, Region, Segment
from ..sfm.simulate import _set_doors, _slide_walls
from ..sfm.state import Agents, Geometry

__all__ = ["VestibuleDoors", "DoorTables", "leaf_walls", "leaf_door_lines", "misplaced_count", "misplaced_agents",
           "approach", "run_interval", "CLOSED_WIDTH", "HIDDEN_Y", "LEAF_MODES"]

#: Width of a closed door's line [m] (the engine needs distinct jambs; nobody fits through).
CLOSED_WIDTH = 1e-6
#: Where a closed door's line is parked when other controlled doors are open [m].
HIDDEN_Y = -1.0e4
#: The leaf modes of a door (see the module docstring).
LEAF_MODES = ("centre", "from_lo", "from_hi", "inner")

_TOL = 1e-9


#: Open gaps narrower than this [m] count as closed (a leaf a rounding error short of its jamb).
MIN_GAP = 1e-6


class _Line:
    """A straight line through ``p0`` with direction ``d``, positions measured by coordinate ``axis``."""

    def __init__(self, x0: float, y0: float, x1: float, y1: float) -> None:
        self.p0 = (x0, y0)
        self.d = (x1 - x0, y1 - y0)
        self.axis = 0 if abs(self.d[0]) >= abs(self.d[1]) else 1
        self.length = float(np.hypot(*self.d))

    def pos(self, x: float, y: float) -> float:
        return (x, y)[self.axis]

    def point(self, s: float) -> tuple[float, float]:
        """The point of the line at position ``s`` (one coordinate exact, the other on the line)."""
        a, o = self.axis, 1 - self.axis
        other = self.p0[o] + (s - self.p0[a]) * (self.d[o] / self.d[a])
        return (s, other) if a == 0 else (other, s)

    def on(self, x: float, y: float, tol: float) -> bool:
        """Whether ``(x, y)`` lies on the (infinite) line within ``tol`` [m]."""
        cross = (x - self.p0[0]) * self.d[1] - (y - self.p0[1]) * self.d[0]
        return abs(cross) <= tol * self.length


class VestibuleDoors:
    """Geometry of a layout's controlled doors as a function of their openings.

    Args:
        layout: a layout whose controlled doors each lie in a straight wall line.
        names: the doors with sliding leaves (:attr:`evacgym.sfm.families.SceneFamily.sliding_doors`);
            default every inner door of stage 0. A name that is no door of the layout is looked up
            in ``openings`` and then among the layout's blocking sites (an opening in a wall, e.g. a
            floor plan's inner door); a name found nowhere is left out (a design may drop a door).
        modes: leaf mode per door name (:data:`LEAF_MODES`); a door not listed gets ``"centre"``
            when it is the only controlled door, else ``"inner"``.
        openings: ``{name: (segment, normal)}`` of controlled doors that are openings in walls only
            (``normal``: the unit direction agents pass it).
    """

    def __init__(self, layout: Layout, names: tuple[str, ...] | None = None,
                 modes: Mapping[str, str] | None = None,
                 openings: Mapping[str, tuple[Segment, tuple[float, float]]] | None = None) -> None:
        self.layout = layout
        found: list[tuple[int | None, str, Segment, tuple[float, float]]] = []
        if names is None:  # every inner door of stage 0
            found = [(k, d.name, d.segment, d.normal) for k, d in enumerate(layout.doors)
                     if d.stage == 0 and d.role != "exit"]
        else:  # the sliding doors present in this design: layout doors in layout order, then the rest
            found = [(k, d.name, d.segment, d.normal) for k, d in enumerate(layout.doors) if d.name in names]
            have = {f[1] for f in found}
            sites = {s.name: s for s in layout.blocking_sites}
            for n in names:
                if n in have:
                    continue
                if openings and n in openings:
                    seg, nrm = openings[n]
                    found.append((None, n, seg, tuple(nrm)))
                elif n in sites:
                    found.append((None, n, sites[n].line, sites[n].normal))
        if not found:
            raise ValueError(f"layout {layout.name!r} has no controlled doors")
        self.indices = tuple(f[0] for f in found)
        self.names = tuple(f[1] for f in found)
        self.segments = tuple(f[2] for f in found)
        self.normals = tuple((float(f[3][0]), float(f[3][1])) for f in found)
        modes = dict(modes or {})
        bad = {n: m for n, m in modes.items() if m not in LEAF_MODES}
        if bad:
            n, m = next(iter(bad.items()))
            raise ValueError(f"modes[{n!r}] must be one of {LEAF_MODES}, got {m!r}")
        default = "centre" if len(found) == 1 else "inner"
        given = tuple(modes.get(n, default) for n in self.names)

        walls = layout.wall_array()
        self._walls = walls
        self._lines = tuple(_Line(s.x0, s.y0, s.x1, s.y1) for s in self.segments)
        # positions of each door's jambs on its line, low to high
        spans, flipped = [], []
        for ln, s in zip(self._lines, self.segments):
            a, b = ln.pos(s.x0, s.y0), ln.pos(s.x1, s.y1)
            if a == b:
                raise ValueError("a controlled door has zero width")
            spans.append((min(a, b), max(a, b)))
            flipped.append(a > b)
        self.spans = tuple(spans)
        self._flipped = tuple(flipped)

        # the wall pieces each door's leaves extend: collinear with it, an end point at a jamb
        tol = 1e-7
        touch: list[set[int]] = []
        for ln, s in zip(self._lines, self.segments):
            jambs = ((s.x0, s.y0), (s.x1, s.y1))
            mine = set()
            for i, (x0, y0, x1, y1) in enumerate(walls):
                if not (ln.on(x0, y0, tol) and ln.on(x1, y1, tol)):
                    continue
                if any(np.hypot(px - jx, py - jy) <= tol for px, py in ((x0, y0), (x1, y1)) for jx, jy in jambs):
                    mine.add(i)
            touch.append(mine)
        # lines: doors sharing a piece (or collinear and overlapping) are one line
        group = list(range(len(found)))

        def root(i: int) -> int:
            while group[i] != i:
                i = group[i]
            return i

        for i in range(len(found)):
            for j in range(i):
                if touch[i] & touch[j]:
                    group[root(i)] = root(j)
        comps: dict[int, list[int]] = {}
        for i in range(len(found)):
            comps.setdefault(root(i), []).append(i)
        self._groups = []  # (doors, wall rows, line)
        for members in comps.values():
            rows = sorted(set().union(*(touch[k] for k in members)))
            ln = self._lines[members[0]]
            self._groups.append((tuple(members), tuple(rows), ln))
        self._group_of = {k: g for g, (members, _, _) in enumerate(self._groups) for k in members}

        # resolve the modes: where the open part sits ("centre", or next to the low / high jamb)
        self.modes = given
        self.mode = "centre" if all(m == "centre" for m in given) else "inner"
        self._open_at = []
        for k, m in enumerate(given):
            lo, hi = self.spans[k]
            if m == "centre":
                at = "centre"
            elif m == "inner":
                members, rows, ln = self._groups[self._group_of[k]]
                ext = [v for r in rows for v in (ln.pos(walls[r, 0], walls[r, 1]), ln.pos(walls[r, 2], walls[r, 3]))]
                ext += [v for j in members for v in self.spans[j]]
                mid = 0.5 * (min(ext) + max(ext))
                at = "hi" if hi <= mid else "lo"
            else:  # from_lo: the leaf leaves the segment's first end, the open part is next to its second
                first_low = not self._flipped[k]
                at = "hi" if (m == "from_lo") == first_low else "lo"
            self._open_at.append(at)
        # Where each door's leaves meet when closed (its anchor): the centre, or the jamb the open part is next to
        self.anchors = tuple(0.5 * (lo + hi) if at == "centre" else (hi if at == "hi" else lo)
                             for (lo, hi), at in zip(self.spans, self._open_at))

    @property
    def n(self) -> int:
        return len(self.names)

    @property
    def widths(self) -> tuple[float, ...]:
        """Full widths of the doors [m]."""
        return tuple(s.length for s in self.segments)

    @property
    def leaf_counts(self) -> tuple[int, ...]:
        """Leaves per door: 2 for ``"centre"``, else 1."""
        return tuple(2 if at == "centre" else 1 for at in self._open_at)

    def open_span(self, k: int, f: float) -> tuple[float, float] | None:
        """Open part ``(lo, hi)`` of door ``k`` at opening ``f``, as positions along its line
        (``y`` of a steep line, else ``x``; ``None`` when closed)."""
        lo, hi = self.spans[k]
        if f >= 1.0:
            return lo, hi
        length = f * (hi - lo)
        if f <= 0.0 or f * self.widths[k] < MIN_GAP:
            # a leaf that stops a rounding error short of its jamb closes the door: a gap of zero
            # width would be a door line of zero length, which the engine refuses
            return None
        at = self._open_at[k]
        if at == "centre":
            c = 0.5 * (lo + hi)
            return c - 0.5 * length, c + 0.5 * length
        a = self.anchors[k]
        return (a, a + length) if at == "lo" else (a - length, a)

    def _seg(self, k: int, lo: float, hi: float) -> tuple[float, float, float, float]:
        """Door ``k``'s line between positions ``lo`` and ``hi``, in the direction of its segment."""
        ln = self._lines[k]
        p, q = ln.point(lo), ln.point(hi)
        if self._flipped[k]:
            p, q = q, p
        return (p[0], p[1], q[0], q[1])

    def walls(self, openings) -> np.ndarray:
        """Wall segments ``(M, 4)`` at these openings (the layout's own array when all are 1)."""
        op = [float(f) for f in openings]
        if all(f >= 1.0 for f in op):
            return self._walls.copy()
        walls = self._walls
        rebuilt: dict[int, np.ndarray] = {}  # first row of a line -> its pieces
        dropped: set[int] = set()
        tail = []
        for members, rows, ln in self._groups:
            if all(op[k] >= 1.0 for k in members):
                continue
            closed = []  # closed stretches: the wall pieces and the closed parts of the doors
            for r in rows:
                a, b = ln.pos(walls[r, 0], walls[r, 1]), ln.pos(walls[r, 2], walls[r, 3])
                closed.append((min(a, b), max(a, b)))
            for k in members:
                lo, hi = self.spans[k]
                span = self.open_span(k, op[k])
                if span is None:
                    closed.append((lo, hi))
                    continue
                if span[0] > lo:
                    closed.append((lo, span[0]))
                if span[1] < hi:
                    closed.append((span[1], hi))
            closed.sort()
            pieces: list[list[float]] = []
            for a, b in closed:
                if pieces and a <= pieces[-1][1] + _TOL:
                    pieces[-1][1] = max(pieces[-1][1], b)
                else:
                    pieces.append([a, b])
            arr = np.array([(*ln.point(a), *ln.point(b)) for a, b in pieces if b > a],
                           dtype=np.float64).reshape(-1, 4)
            if rows:
                rebuilt[rows[0]] = arr
                dropped.update(rows)
            else:
                tail.append(arr)
        out = []
        for i in range(len(walls)):
            if i in rebuilt:
                out.append(rebuilt[i])
            elif i not in dropped:
                out.append(walls[i:i + 1])
        out += tail
        return np.concatenate(out) if out else np.zeros((0, 4))

    def door_lines(self, openings, *, reroute: bool = True) -> list[tuple[int, tuple[float, float, float, float]]]:
        """``(layout door index, segment)`` for each controlled door that is a door of the layout."""
        op = [float(f) for f in openings]
        any_open = any(f > 0.0 for f in op)
        out = []
        for k, f in enumerate(op):
            idx = self.indices[k]
            if idx is None:
                continue
            span = self.open_span(k, f)
            if span is None:
                seg = self.segments[k]
                if reroute and any_open:
                    y0 = HIDDEN_Y - 10.0 * k
                    ux, uy = (seg.x1 - seg.x0) / seg.length, (seg.y1 - seg.y0) / seg.length
                    out.append((idx, (seg.x0, y0, seg.x0 + CLOSED_WIDTH * ux, y0 + CLOSED_WIDTH * uy)))
                    continue
                # the tiny line where the leaves meet, CLOSED_WIDTH long (positions scaled to metres)
                a, at = self.anchors[k], self._open_at[k]
                lo, hi = self.spans[k]
                cw = CLOSED_WIDTH * (hi - lo) / self.widths[k]
                if at == "centre":
                    span = (a - 0.5 * cw, a + 0.5 * cw)
                else:
                    span = (a, a + cw) if at == "lo" else (a - cw, a)
            elif f >= 1.0:
                seg = self.layout.doors[idx].segment
                out.append((idx, (seg.x0, seg.y0, seg.x1, seg.y1)))
                continue
            out.append((idx, self._seg(k, *span)))
        return out

    def leaves(self, openings) -> list[tuple[float, float, float, float]]:
        """The closed parts of the doorways (for drawing)."""
        out = []
        for k, f in enumerate(openings):
            lo, hi = self.spans[k]
            ln = self._lines[k]
            span = self.open_span(k, float(f))
            if span is None:
                out.append((*ln.point(lo), *ln.point(hi)))
                continue
            if span[0] > lo + _TOL:
                out.append((*ln.point(lo), *ln.point(span[0])))
            if span[1] < hi - _TOL:
                out.append((*ln.point(span[1]), *ln.point(hi)))
        return out

    def tables(self) -> "DoorTables":
        """The leaf geometry as arrays for the compiled :func:`leaf_walls` / :func:`leaf_door_lines`
        (which give exactly what :meth:`walls` / :meth:`door_lines` give, without Python)."""
        if getattr(self, "_tables", None) is not None:
            return self._tables
        walls = self._walls
        m0 = len(walls)
        row_group = np.full(m0, -1, dtype=np.int64)
        row_first = np.zeros(m0, dtype=np.bool_)
        g_line, g_axis, g_row_start, g_lo, g_hi, g_mem_start, g_mem = [], [], [0], [], [], [0], []
        for g, (members, rows, ln) in enumerate(self._groups):
            g_line.append((ln.p0[0], ln.p0[1], ln.d[0], ln.d[1]))
            g_axis.append(ln.axis)
            for r in rows:
                a, b = ln.pos(walls[r, 0], walls[r, 1]), ln.pos(walls[r, 2], walls[r, 3])
                g_lo.append(min(a, b))
                g_hi.append(max(a, b))
                row_group[r] = g
            if rows:
                row_first[rows[0]] = True
            g_row_start.append(len(g_lo))
            g_mem.extend(members)
            g_mem_start.append(len(g_mem))
        at_code = {"centre": 0, "lo": 1, "hi": 2}
        full = []
        for idx in self.indices:
            seg = self.layout.doors[idx].segment if idx is not None else None
            full.append((seg.x0, seg.y0, seg.x1, seg.y1) if seg is not None else (0.0, 0.0, 0.0, 0.0))
        f64 = np.float64
        self._tables = DoorTables(
            walls0=np.ascontiguousarray(walls, dtype=f64), row_group=row_group, row_first=row_first,
            g_line=np.array(g_line, dtype=f64).reshape(-1, 4), g_axis=np.array(g_axis, dtype=np.int64),
            g_row_start=np.array(g_row_start, dtype=np.int64), g_lo=np.array(g_lo, dtype=f64),
            g_hi=np.array(g_hi, dtype=f64), g_mem_start=np.array(g_mem_start, dtype=np.int64),
            g_mem=np.array(g_mem, dtype=np.int64),
            d_lo=np.array([sp[0] for sp in self.spans], dtype=f64),
            d_hi=np.array([sp[1] for sp in self.spans], dtype=f64),
            d_anchor=np.array(self.anchors, dtype=f64), d_width=np.array(self.widths, dtype=f64),
            d_at=np.array([at_code[a] for a in self._open_at], dtype=np.int64),
            d_line=np.array([(ln.p0[0], ln.p0[1], ln.d[0], ln.d[1]) for ln in self._lines], dtype=f64).reshape(-1, 4),
            d_axis=np.array([ln.axis for ln in self._lines], dtype=np.int64),
            d_flip=np.array(self._flipped, dtype=np.bool_),
            d_index=np.array([-1 if i is None else i for i in self.indices], dtype=np.int64),
            d_seg=np.array([(s.x0, s.y0, s.x1, s.y1) for s in self.segments], dtype=f64).reshape(-1, 4),
            d_seglen=np.array([s.length for s in self.segments], dtype=f64),
            d_full=np.array(full, dtype=f64).reshape(-1, 4))
        return self._tables

    def front_regions(self, depth: float) -> tuple[Region, ...]:
        """The rectangle of ``depth`` metres in front of (upstream of) each door, full door width
        (for a door not parallel to an axis: the bounding box of that rectangle)."""
        out = []
        for s, (nx, ny) in zip(self.segments, self.normals):
            xs = (s.x0, s.x1, s.x0 - depth * nx, s.x1 - depth * nx)
            ys = (s.y0, s.y1, s.y0 - depth * ny, s.y1 - depth * ny)
            out.append(Region(min(xs), max(xs), min(ys), max(ys)))
        return tuple(out)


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


class DoorTables(NamedTuple):
    """:class:`VestibuleDoors` as arrays (:meth:`VestibuleDoors.tables`): the layout's walls, the
    lines (groups) of doors and collinear wall pieces, and each door's jambs, leaf mode and line.
    Positions are along a line's measuring coordinate [m] (see the module docstring)."""

    walls0: np.ndarray  #: (M0, 4) the layout's walls [m]
    row_group: np.ndarray  #: (M0,) the line a wall row belongs to, or -1
    row_first: np.ndarray  #: (M0,) whether the row is its line's first (where the rebuilt line goes)
    g_line: np.ndarray  #: (G, 4) each line's point and direction ``p0x, p0y, dx, dy`` [m]
    g_axis: np.ndarray  #: (G,) its measuring coordinate (0: x, 1: y)
    g_row_start: np.ndarray  #: (G + 1,) CSR offsets into ``g_lo`` / ``g_hi``
    g_lo: np.ndarray  #: the wall pieces of each line, low end [m]
    g_hi: np.ndarray  #: high end [m]
    g_mem_start: np.ndarray  #: (G + 1,) CSR offsets into ``g_mem``
    g_mem: np.ndarray  #: the doors of each line
    d_lo: np.ndarray  #: (D,) low jamb of each door [m]
    d_hi: np.ndarray  #: high jamb [m]
    d_anchor: np.ndarray  #: where the leaves meet when closed [m]
    d_width: np.ndarray  #: full width [m]
    d_at: np.ndarray  #: where the open part sits: 0 centre, 1 next to the low jamb, 2 the high one
    d_line: np.ndarray  #: (D, 4) the door's own line
    d_axis: np.ndarray  #: its measuring coordinate
    d_flip: np.ndarray  #: whether the door's segment runs high to low
    d_index: np.ndarray  #: layout door index, or -1 (an opening in a wall only)
    d_seg: np.ndarray  #: (D, 4) the door's segment [m]
    d_seglen: np.ndarray  #: its length [m]
    d_full: np.ndarray  #: (D, 4) the layout door's own segment (the line at full opening) [m]


_NOGIL = dict(cache=True, nogil=True, error_model="numpy")


@nb.njit(**_NOGIL, inline="always")
def _point(s, line, axis):
    """``_Line.point`` with the same arithmetic."""
    if axis == 0:
        return s, line[1] + (s - line[0]) * (line[3] / line[2])
    return line[0] + (s - line[1]) * (line[2] / line[3]), s


@nb.njit(**_NOGIL, inline="always")
def _open_span(t, k, f):
    """``VestibuleDoors.open_span``: ``(open, lo, hi)``; ``open`` False when closed."""
    lo = t.d_lo[k]
    hi = t.d_hi[k]
    if f >= 1.0:
        return True, lo, hi
    length = f * (hi - lo)
    if f <= 0.0 or f * t.d_width[k] < MIN_GAP:
        return False, lo, hi
    at = t.d_at[k]
    if at == 0:
        c = 0.5 * (lo + hi)
        return True, c - 0.5 * length, c + 0.5 * length
    a = t.d_anchor[k]
    if at == 1:
        return True, a, a + length
    return True, a - length, a


@nb.njit(**_NOGIL)
def leaf_walls(op, t):
    """The walls ``(M, 4)`` [m] at openings ``op`` (D,): bit for bit :meth:`VestibuleDoors.walls`."""
    n_groups = t.g_axis.shape[0]
    cap = t.g_lo.shape[0] + 2 * t.g_mem.shape[0] + 1
    pa = np.empty(cap)
    pb = np.empty(cap)
    p_start = np.zeros(n_groups + 1, dtype=np.int64)
    rebuilt = np.zeros(n_groups, dtype=np.bool_)
    ca = np.empty(cap)
    cb = np.empty(cap)
    np_ = 0
    for g in range(n_groups):
        p_start[g] = np_
        for q in range(t.g_mem_start[g], t.g_mem_start[g + 1]):
            if not op[t.g_mem[q]] >= 1.0:
                rebuilt[g] = True
        if not rebuilt[g]:
            continue
        nc = 0
        for r in range(t.g_row_start[g], t.g_row_start[g + 1]):
            ca[nc] = t.g_lo[r]
            cb[nc] = t.g_hi[r]
            nc += 1
        for q in range(t.g_mem_start[g], t.g_mem_start[g + 1]):
            k = t.g_mem[q]
            lo = t.d_lo[k]
            hi = t.d_hi[k]
            is_open, s0, s1 = _open_span(t, k, op[k])
            if not is_open:
                ca[nc] = lo
                cb[nc] = hi
                nc += 1
                continue
            if s0 > lo:
                ca[nc] = lo
                cb[nc] = s0
                nc += 1
            if s1 < hi:
                ca[nc] = s1
                cb[nc] = hi
                nc += 1
        for i in range(1, nc):  # insertion sort by (a, b), as Python sorts the tuples
            a = ca[i]
            b = cb[i]
            j = i - 1
            while j >= 0 and (ca[j] > a or (ca[j] == a and cb[j] > b)):
                ca[j + 1] = ca[j]
                cb[j + 1] = cb[j]
                j -= 1
            ca[j + 1] = a
            cb[j + 1] = b
        first = np_
        for i in range(nc):
            a = ca[i]
            b = cb[i]
            if np_ > first and a <= pb[np_ - 1] + _TOL:
                if b > pb[np_ - 1]:
                    pb[np_ - 1] = b
            else:
                pa[np_] = a
                pb[np_] = b
                np_ += 1
    p_start[n_groups] = np_
    m0 = t.walls0.shape[0]
    rows = 0
    for i in range(m0):
        g = t.row_group[i]
        if g < 0 or not rebuilt[g]:
            rows += 1
    for g in range(n_groups):
        if rebuilt[g]:
            for p in range(p_start[g], p_start[g + 1]):
                if pb[p] > pa[p]:
                    rows += 1
    out = np.empty((rows, 4))
    m = 0
    for i in range(m0 + n_groups):
        if i < m0:
            g = t.row_group[i]
            if g < 0 or not rebuilt[g]:
                for c in range(4):
                    out[m, c] = t.walls0[i, c]
                m += 1
                continue
            if not t.row_first[i]:
                continue
        else:
            g = i - m0  # lines without wall pieces of their own go last
            if not rebuilt[g] or t.g_row_start[g] != t.g_row_start[g + 1]:
                continue
        line = t.g_line[g]
        axis = t.g_axis[g]
        for p in range(p_start[g], p_start[g + 1]):
            if pb[p] > pa[p]:
                x0, y0 = _point(pa[p], line, axis)
                x1, y1 = _point(pb[p], line, axis)
                out[m, 0] = x0
                out[m, 1] = y0
                out[m, 2] = x1
                out[m, 3] = y1
                m += 1
    return out


@nb.njit(**_NOGIL)
def leaf_door_lines(op, t, reroute, door_seg):
    """Write the controlled doors' lines at openings ``op`` into ``door_seg`` (K, 4) [m] (the
    layout's door order), bit for bit :meth:`VestibuleDoors.door_lines`; returns whether any changed."""
    any_open = False
    for k in range(op.shape[0]):
        if op[k] > 0.0:
            any_open = True
    changed = False
    seg = np.empty(4)
    for k in range(op.shape[0]):
        idx = t.d_index[k]
        if idx < 0:
            continue
        f = op[k]
        is_open, lo, hi = _open_span(t, k, f)
        done = False
        if not is_open:
            if reroute and any_open:
                y0 = HIDDEN_Y - 10.0 * k
                ux = (t.d_seg[k, 2] - t.d_seg[k, 0]) / t.d_seglen[k]
                uy = (t.d_seg[k, 3] - t.d_seg[k, 1]) / t.d_seglen[k]
                seg[0] = t.d_seg[k, 0]
                seg[1] = y0
                seg[2] = t.d_seg[k, 0] + CLOSED_WIDTH * ux
                seg[3] = y0 + CLOSED_WIDTH * uy
                done = True
            else:
                a = t.d_anchor[k]
                cw = CLOSED_WIDTH * (t.d_hi[k] - t.d_lo[k]) / t.d_width[k]
                if t.d_at[k] == 0:
                    lo, hi = a - 0.5 * cw, a + 0.5 * cw
                elif t.d_at[k] == 1:
                    lo, hi = a, a + cw
                else:
                    lo, hi = a - cw, a
        elif f >= 1.0:
            for c in range(4):
                seg[c] = t.d_full[k, c]
            done = True
        if not done:
            px, py = _point(lo, t.d_line[k], t.d_axis[k])
            qx, qy = _point(hi, t.d_line[k], t.d_axis[k])
            if t.d_flip[k]:
                px, py, qx, qy = qx, qy, px, py
            seg[0] = px
            seg[1] = py
            seg[2] = qx
            seg[3] = qy
        for c in range(4):
            if door_seg[idx, c] != seg[c]:
                changed = True
                door_seg[idx, c] = seg[c]
    return changed


@nb.njit(**_NOGIL)
def misplaced_count(n, x, y, stage, room, vest):
    """Agents among slots ``0..n-1`` still inside whose centre is outside the region of their
    stage (``room``, ``vest``: ``xmin, xmax, ymin, ymax`` [m]): :func:`misplaced_agents`, counted."""
    bad = 0
    for i in range(n):
        s = stage[i]
        if s == 0:
            r = room
        elif s == 1:
            r = vest
        else:
            continue
        if not (x[i] >= r[0] and x[i] <= r[1] and y[i] >= r[2] and y[i] <= r[3]):
            bad += 1
    return bad


# The fields of the engine's state as run_interval rebuilds them (positional constructors in numba).
assert Agents._fields[-1] == "wall_side" and len(Agents._fields) == 13, "update run_interval to state.Agents"
assert Geometry._fields == (
    "walls", "wall_start", "wall_idx", "wall_x0", "wall_y0", "wall_inv", "wall_nx", "wall_ny", "cell_x0", "cell_y0",
    "cell_inv", "cell_nx", "cell_ny", "grid_wall_start", "grid_wall_idx", "door_seg", "door_nrm", "door_stage",
    "door_exit", "door_geo", "stage_doors", "n_stages", "wall_group", "field_ex", "field_ey", "field_x0", "field_y0",
    "field_h"), "update run_interval to state.Geometry"

#: ``run_interval`` return codes: the interval is over; a buffer must grow (grow it, call again:
#: it resumes); a guard failed (``fault`` says which).
INTERVAL_DONE, INTERVAL_GROW, INTERVAL_FAULT = 0, 1, 2


@nb.njit(**_NOGIL)
def run_interval(agents, control, geometry, scratch, settings, tally, fault, state, leaves, guard, grids, cells,
                 plan):
    """One control interval of a door control env in compiled code, the GIL released: what
    ``begin_step`` / ``next_chunk`` / ``Simulation.step`` / ``advanced`` do, bit for bit.

    At the start of each chunk of ``panel_steps`` steps (until ``todo`` steps are done or
    ``n_target`` agents are out) the leaves move from ``op`` towards ``targets`` by at most
    ``max_delta`` (:func:`approach`), unless an agent is pressed past a wall line (``check_misplaced``:
    :func:`misplaced_count` with the ``room`` and ``vest`` boxes; the move is counted as a stall);
    a move installs :func:`leaf_walls` and :func:`leaf_door_lines` as ``Simulation.slide_walls``
    does (``grids``: ``x0, y0, size, nx, ny`` of the agent grid then the wall grid, and the wall
    cutoff; ``cells``: the wall lookup is by cells) and refreshes the forces.

    ``state`` (int64, 4): steps done, stalls, phase (0 chunk start, 1 refresh, 2 stepping) and
    steps left in the chunk; it and ``op`` are updated in place, so a call interrupted by
    ``INTERVAL_GROW`` resumes. Returns ``(code, agents, geometry)``: the state's walls may be new
    arrays.

    Grouped arguments: ``leaves = (t, op, targets, max_delta, reroute)`` (the tables, the openings
    now, their targets and largest change per chunk, the closed-door rerouting); ``guard =
    (check_misplaced, room, vest)``; ``plan = (panel_steps, todo, n_target)``."""
    t, op, targets, max_delta, reroute = leaves
    check_misplaced, room, vest = guard
    panel_steps, todo, n_target = plan
    while True:
        phase = state[2]
        if phase == 0:
            if not (state[0] < todo and tally.evacuated[0] < n_target):
                return INTERVAL_DONE, agents, geometry
            moving = False
            for k in range(op.shape[0]):
                if op[k] != targets[k]:
                    moving = True
            state[2] = 2
            if moving:
                new = np.empty_like(op)
                for k in range(op.shape[0]):
                    d = targets[k] - op[k]
                    m = max_delta[k]
                    if abs(d) <= m:
                        new[k] = targets[k]
                    else:
                        new[k] = op[k] + min(max(d, -m), m)
                if check_misplaced and misplaced_count(tally.active[0], agents.x, agents.y, agents.stage, room,
                                                       vest) > 0:
                    state[1] += 1
                else:
                    walls = leaf_walls(new, t)
                    doors = geometry.door_seg.copy()
                    leaf_door_lines(new, t, reroute, doors)
                    side, grp, gs, gi, ws, wi = _slide_walls(geometry.walls, walls, geometry.wall_group,
                                                             agents.wall_side, grids, cells)
                    _set_doors(geometry.door_seg, doors, geometry.door_geo)
                    a = agents
                    agents = Agents(a.x, a.y, a.vx, a.vy, a.fx, a.fy, a.rad, a.xref, a.yref, a.ids, a.stage,
                                    a.last_door, side)
                    g = geometry
                    geometry = Geometry(walls, ws, wi, g.wall_x0, g.wall_y0, g.wall_inv, g.wall_nx, g.wall_ny,
                                        g.cell_x0, g.cell_y0, g.cell_inv, g.cell_nx, g.cell_ny, gs, gi, g.door_seg,
                                        g.door_nrm, g.door_stage, g.door_exit, g.door_geo, g.stage_doors, g.n_stages,
                                        grp, g.field_ex, g.field_ey, g.field_x0, g.field_y0, g.field_h)
                    for k in range(op.shape[0]):
                        op[k] = new[k]
                    state[2] = 1
            state[3] = min(panel_steps, todo - state[0])
        elif phase == 1:
            _int.refresh(agents, control, geometry, scratch, settings, tally)
            if tally.need_pairs[0] > 0 or tally.need_contacts[0] > 0:
                return INTERVAL_GROW, agents, geometry
            state[2] = 2
        else:
            taken = _int.advance(agents, control, geometry, scratch, settings, tally, fault, state[3], n_target)
            state[0] += taken
            state[3] -= taken
            if tally.need_pairs[0] > 0 or tally.need_contacts[0] > 0:
                return INTERVAL_GROW, agents, geometry
            state[2] = 0
            if fault.code[0] != 0:
                return INTERVAL_FAULT, agents, geometry
