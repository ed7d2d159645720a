"""General scene geometry: wall segments, doors with roles, regions and blocking sites.

A :class:`Layout` is pure data. Agents pass through *stages*: stage 0 is where they start; the
doors of stage ``s`` lead to stage ``s + 1``; the doors of the last inside stage are exits, and
crossing one evacuates the agent. Routing (``routing.py``) aims each agent at the nearest door of
its stage. The three paper layouts are built on top of this in ``layouts.py``.

All lengths are metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .params import is_real

__all__ = ["WALL_GROUPS", "wall_group_code", "Segment", "Door", "Region", "PolygonArea", "SpawnAreas", "BlockingSite",
           "Layout"]


#: Wall groups, each with its own wall friction (``SFMParams.kappa_w``, ``kappa_w_exit``,
#: ``kappa_w_panel``): the room's outer shell, the wall holding the exit door, and the vestibule's
#: panels (the inner wall with the vestibule door(s)). The index is the code the kernels read.
WALL_GROUPS = ("room", "exit", "panel")


def wall_group_code(group: str) -> int:
    """Kernel code of a wall group name (index in :data:`WALL_GROUPS`)."""
    try:
        return WALL_GROUPS.index(group)
    except ValueError:
        raise ValueError(f"wall group must be one of {WALL_GROUPS}, got {group!r}") from None


@dataclass(frozen=True)
class Segment:
    """A zero-thickness line segment from ``(x0, y0)`` to ``(x1, y1)`` [m].

    ``group`` (one of :data:`WALL_GROUPS`) selects the wall friction of a wall; it does not
    matter for door lines and measurement pieces.
    """

    x0: float
    y0: float
    x1: float
    y1: float
    group: str = "room"

    def __post_init__(self) -> None:
        wall_group_code(self.group)

    @property
    def length(self) -> float:
        return math.hypot(self.x1 - self.x0, self.y1 - self.y0)

    def as_array(self) -> np.ndarray:
        return np.array([self.x0, self.y0, self.x1, self.y1], dtype=np.float64)


@dataclass(frozen=True)
class Door:
    """An opening an agent passes through.

    Attributes:
        segment: the door line, jamb to jamb.
        stage: agents in this stage head for this door; crossing it along ``normal`` moves them to
            ``stage + 1``.
        role: ``"exit"`` (crossing evacuates) or ``"vestibule"`` (or any other name for inner doors).
        normal: unit vector pointing downstream (the direction of travel through the door).
        name: a label used in measurements, e.g. ``"exit"``, ``"vestibule_upper"``.
    """

    segment: Segment
    stage: int
    role: str
    normal: tuple[float, float]
    name: str

    def __post_init__(self) -> None:
        if self.segment.length <= 0:
            raise ValueError(f"door {self.name!r} has zero width")
        nx, ny = self.normal
        if not math.isclose(math.hypot(nx, ny), 1.0, rel_tol=1e-9):
            raise ValueError(f"door {self.name!r}: normal must be a unit vector, got {self.normal}")
        s = self.segment
        if abs((s.x1 - s.x0) * nx + (s.y1 - s.y0) * ny) > 1e-9 * s.length:
            raise ValueError(f"door {self.name!r}: normal must be perpendicular to the door line")

    @property
    def width(self) -> float:
        return self.segment.length

    @property
    def centre(self) -> tuple[float, float]:
        s = self.segment
        return (0.5 * (s.x0 + s.x1), 0.5 * (s.y0 + s.y1))


@dataclass(frozen=True)
class Region:
    """An axis-aligned rectangle ``[xmin, xmax] × [ymin, ymax]`` [m]."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float

    def __post_init__(self) -> None:
        if not (self.xmax > self.xmin and self.ymax > self.ymin):
            raise ValueError(f"empty region {self}")

    @property
    def area(self) -> float:
        return (self.xmax - self.xmin) * (self.ymax - self.ymin)

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return (x >= self.xmin) & (x <= self.xmax) & (y >= self.ymin) & (y <= self.ymax)

    def vertices(self) -> tuple[tuple[float, float], ...]:
        """The corners, counter-clockwise from ``(xmin, ymin)`` [m]."""
        return ((self.xmin, self.ymin), (self.xmax, self.ymin), (self.xmax, self.ymax), (self.xmin, self.ymax))


@dataclass(frozen=True)
class PolygonArea(Region):
    """A simple polygon (a spawn area of a floor plan); ``xmin..ymax`` is its bounding box [m].

    Build it with :meth:`of`; ``points`` are the vertices, counter-clockwise, not repeated at the end.
    """

    points: tuple[tuple[float, float], ...] = ()

    @classmethod
    def of(cls, points) -> "PolygonArea":
        pts = [(float(x), float(y)) for x, y in points]
        if len(pts) > 1 and pts[0] == pts[-1]:
            pts = pts[:-1]
        if len(pts) < 3:
            raise ValueError(f"a polygon area needs at least 3 vertices, got {len(pts)}")
        if _shoelace(pts) < 0:
            pts = pts[::-1]
        xs, ys = [p[0] for p in pts], [p[1] for p in pts]
        return cls(min(xs), max(xs), min(ys), max(ys), tuple(pts))

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.points) < 3 or not _shoelace(self.points) > 0:
            raise ValueError(f"a polygon area needs >= 3 counter-clockwise vertices enclosing an area, got {self.points}")

    @property
    def area(self) -> float:
        return _shoelace(self.points)

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether the points lie inside the polygon (even–odd rule; the boundary may go either way)."""
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        inside = np.zeros(np.broadcast(x, y).shape, dtype=bool)
        pts = self.points
        for k in range(len(pts)):
            (x0, y0), (x1, y1) = pts[k - 1], pts[k]
            if y0 == y1:
                continue
            cross = (y0 > y) != (y1 > y)
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            inside ^= cross & (x < xc)
        return inside

    def vertices(self) -> tuple[tuple[float, float], ...]:
        return self.points

    def edge_distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Distance [m] of the points to the polygon's boundary."""
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        best = np.full(np.broadcast(x, y).shape, np.inf)
        pts = self.points
        for k in range(len(pts)):
            (x0, y0), (x1, y1) = pts[k - 1], pts[k]
            sx, sy = x1 - x0, y1 - y0
            t = np.clip(((x - x0) * sx + (y - y0) * sy) / (sx * sx + sy * sy), 0.0, 1.0)
            best = np.minimum(best, np.hypot(x0 + t * sx - x, y0 + t * sy - y))
        return best


@dataclass(frozen=True)
class SpawnAreas(Region):
    """Several spawn areas (rooms of a floor plan), as one :class:`Region`: ``xmin..ymax`` is their
    bounding box, so code that reads ``layout.spawn`` as a rectangle still gets one; placement
    (:func:`evacgym.sfm.initial.random_positions`) and the layout checks use the ``parts``.

    Agents are shared among the parts in proportion to ``weights`` (default: their areas) by the
    largest remainder (:func:`evacgym.sfm.initial.split_agents`). Build it with :meth:`of`.
    """

    parts: tuple[Region, ...] = ()
    weights: tuple[float, ...] = ()

    @classmethod
    def of(cls, parts, weights=None) -> "SpawnAreas":
        parts = tuple(parts)
        if not parts:
            raise ValueError("spawn areas: at least one area is needed")
        for i, p in enumerate(parts):
            if not isinstance(p, Region) or isinstance(p, SpawnAreas):
                raise ValueError(f"spawn areas[{i}] must be a Region or PolygonArea, got {p!r}")
        w = tuple(float(p.area) for p in parts) if weights is None else tuple(float(v) for v in weights)
        return cls(min(p.xmin for p in parts), max(p.xmax for p in parts), min(p.ymin for p in parts),
                   max(p.ymax for p in parts), parts, w)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.parts:
            raise ValueError("spawn areas: at least one area is needed")
        if len(self.weights) != len(self.parts):
            raise ValueError(f"spawn areas: {len(self.weights)} weights for {len(self.parts)} areas")
        for i, v in enumerate(self.weights):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"spawn areas[{i}]: weight must be a finite number >= 0, got {v!r}")
        if not sum(self.weights) > 0:
            raise ValueError("spawn areas: the weights must not all be 0")
        for i, a in enumerate(self.parts):
            for j in range(i):
                b = self.parts[j]
                if (type(a) is Region and type(b) is Region and min(a.xmax, b.xmax) > max(a.xmin, b.xmin)
                        and min(a.ymax, b.ymax) > max(a.ymin, b.ymin)):
                    raise ValueError(f"spawn areas[{i}] {_reg(a)} overlaps spawn areas[{j}] {_reg(b)}")

    @property
    def area(self) -> float:
        return float(sum(p.area for p in self.parts))

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        out = self.parts[0].contains(x, y)
        for p in self.parts[1:]:
            out = out | p.contains(x, y)
        return out


@dataclass(frozen=True)
class BlockingSite:
    """Where a blocking cluster (paper Sec. 2.2) is looked for.

    The site is a line (a door, or a cross-section of the vestibule) with a downstream ``normal``.
    Candidate agents are upstream of the line, at most ``band`` metres from it. ``side_a`` and
    ``side_b`` are the wall pieces at the two sides (near the two jambs): an agent touching a piece
    of a side is linked to that side. A blocking cluster exists when a chain of agents in contact
    links the two sides.

    Attributes:
        name: label, e.g. ``"exit"``, ``"vestibule_upper"``, ``"inside_upper"``.
        kind: ``"exit"``, ``"vestibule_door"`` or ``"inside_vestibule"`` (probabilities are per kind).
        line: the site's line, from the side-a jamb to the side-b jamb.
        normal: downstream unit vector.
        side_a, side_b: wall pieces an agent must touch to be linked to each side.
    """

    name: str
    kind: str
    line: Segment
    normal: tuple[float, float]
    side_a: tuple[Segment, ...]
    side_b: tuple[Segment, ...]


@dataclass(frozen=True)
class Layout:
    """A complete scene.

    Attributes:
        name: ``"none"``, ``"one-door"``, ``"two-door"`` or a user label.
        walls: wall segments (walls and panels act the same).
        doors: doors with their stages; the highest stage's doors must all be exits.
        spawn: rectangle where agents start (centres at least ``R`` from its sides), or several areas
            (:class:`SpawnAreas`, rectangles or :class:`PolygonArea` polygons) of a floor plan.
        regions: named measurement regions, e.g. ``"inner_vestibule"``.
        blocking_sites: where blocking clusters are detected.
        d, w: structural parameters in agent diameters (``None`` when not applicable).
        exit_width: exit door width [m].
        placement: where a vestibule sits, ``"appended"`` beyond the room or ``"inside"`` it.
        design: the scene family's parameters it was built from (``{name: value}``; filled by
            :meth:`evacgym.sfm.families.SceneFamily.build`, empty for a hand-made layout).
    """

    name: str
    walls: tuple[Segment, ...]
    doors: tuple[Door, ...]
    spawn: Region
    regions: dict[str, Region] = field(default_factory=dict)
    blocking_sites: tuple[BlockingSite, ...] = ()
    d: float | None = None
    w: float | None = None
    exit_width: float | None = None
    placement: str = "appended"
    design: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.doors:
            raise ValueError("a layout needs at least one door")
        stages = sorted({door.stage for door in self.doors})
        if stages != list(range(len(stages))):
            raise ValueError(f"door stages must be 0..S-1 without gaps, got {stages}")
        last = stages[-1]
        for door in self.doors:
            if (door.stage == last) != (door.role == "exit"):
                raise ValueError(
                    f"door {door.name!r}: exits must be exactly the doors of the last stage ({last})"
                )
        self.validate()

    def validate(self) -> None:
        """Check the scene's geometry; a one-line ``ValueError`` names the first bad element.

        * every coordinate (walls, doors, spawn, regions, blocking sites) is a finite number;
        * no wall segment is listed twice (same end points, either direction): it would act twice;
        * no wall crosses the interior of the spawn region (agents start inside the walls);
        * the spawn region lies on the back side (``normal · (p − door point) <= 0``) of every
          stage-0 door, and the doors of each stage ``s`` leading to stage ``s`` lie on the back side
          of every door of stage ``s``: a door's normal points out of the region it leaves;
        * no part of the spawn region lies past a door between its jambs (e.g. past the exit).

        Why the two door rules: crossings are position-based (a centre past the door line between
        the jambs has crossed, :mod:`.crossing`) and routing walks straight at the door
        (:mod:`.routing`), so an agent that starts, or enters a stage, on a door's front side is
        counted as having passed it without having walked through it.
        """
        _check_finite(self)
        tol = 1e-9 * max(1.0, *(abs(v) for v in self.bounds()))
        _check_duplicate_walls(self.walls, tol)
        multi = isinstance(self.spawn, SpawnAreas)
        areas = [(f"spawn areas[{a}]" if multi else "spawn region", sp,
                  ((sp.xmin, sp.ymin), (sp.xmax, sp.ymin), (sp.xmin, sp.ymax), (sp.xmax, sp.ymax))
                  if type(sp) is Region else sp.vertices()) for a, sp in enumerate(self.spawns)]
        for what, sp, _ in areas:
            for i, wall in enumerate(self.walls):
                if _crosses_area(wall, sp, tol):
                    raise ValueError(f"walls[{i}] {_seg(wall)} crosses the interior of the {what} "
                                     f"{_reg(sp)}: agents must start inside the walls")
        for k, door in enumerate(self.doors):
            if door.stage == 0:
                for what, sp, corners in areas:
                    c, ahead = max(((c, _ahead(door, c)) for c in corners), key=lambda t: t[1])
                    if ahead > tol:
                        raise ValueError(f"doors[{k}] {door.name!r}: the {what} {_reg(sp)} reaches {ahead:.3g} m "
                                         f"past the door line along its normal {door.normal} (corner {c}); the "
                                         "normal must point out of the region the door leaves, and agents may not "
                                         "start past it")
            else:
                for j, entry in enumerate(self.doors):
                    if entry.stage != door.stage - 1:
                        continue
                    s = entry.segment
                    ends = max(_ahead(door, (s.x0, s.y0)), _ahead(door, (s.x1, s.y1)))
                    if ends > tol or _ahead(door, entry.centre) > -tol:
                        raise ValueError(f"doors[{k}] {door.name!r}: normal {door.normal} points back into stage "
                                         f"{door.stage}, towards doors[{j}] {entry.name!r} through which agents "
                                         "enter it; a door's normal must point out of the region it leaves")
            for what, sp, _ in areas:
                past = _past_between_jambs(door, sp, tol)
                if past > tol:
                    raise ValueError(f"{what} {_reg(sp)} lies past doors[{k}] {door.name!r} (up to {past:.3g} m "
                                     "beyond its line, between its jambs): agents there would count as having "
                                     "crossed it at t = 0")

    @property
    def spawns(self) -> tuple[Region, ...]:
        """The spawn areas: ``spawn``'s parts for :class:`SpawnAreas`, else ``(spawn,)``."""
        return self.spawn.parts if isinstance(self.spawn, SpawnAreas) else (self.spawn,)

    @property
    def n_stages(self) -> int:
        """Number of inside stages (stage ``n_stages`` means evacuated)."""
        return 1 + max(door.stage for door in self.doors)

    @property
    def exits(self) -> tuple[Door, ...]:
        return tuple(d for d in self.doors if d.role == "exit")

    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of walls, doors and spawn area [m]."""
        xs = [self.spawn.xmin, self.spawn.xmax]
        ys = [self.spawn.ymin, self.spawn.ymax]
        for s in list(self.walls) + [d.segment for d in self.doors]:
            xs += [s.x0, s.x1]
            ys += [s.y0, s.y1]
        return min(xs), max(xs), min(ys), max(ys)

    def wall_array(self) -> np.ndarray:
        """Walls as a ``(M, 4)`` float array of ``x0, y0, x1, y1``."""
        if not self.walls:
            return np.zeros((0, 4))
        return np.array([s.as_array() for s in self.walls])

    def wall_group_array(self) -> np.ndarray:
        """``(M,)`` int64 group codes of the walls (index in :data:`WALL_GROUPS`)."""
        return np.array([wall_group_code(s.group) for s in self.walls], dtype=np.int64)

    def door_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(segments (K,4), normals (K,2), stages (K,), is_exit (K,))`` for the kernels."""
        seg = np.array([d.segment.as_array() for d in self.doors])
        nrm = np.array([d.normal for d in self.doors], dtype=np.float64)
        stg = np.array([d.stage for d in self.doors], dtype=np.int64)
        ext = np.array([d.role == "exit" for d in self.doors], dtype=np.bool_)
        return seg, nrm, stg, ext


# ---------------------------------------------------------------------------- layout checks
def _seg(s: Segment) -> str:
    return f"({s.x0!r}, {s.y0!r}, {s.x1!r}, {s.y1!r})"


def _reg(r: Region) -> str:
    return f"[{r.xmin!r}, {r.xmax!r}] x [{r.ymin!r}, {r.ymax!r}]"


def _finite(*values: object) -> bool:
    return all(is_real(v) and math.isfinite(v) for v in values)


def _check_finite(lay: Layout) -> None:
    """Every coordinate of ``lay`` a finite real number, else ``ValueError`` naming the element."""
    def seg_ok(s: object) -> bool:
        return isinstance(s, Segment) and _finite(s.x0, s.y0, s.x1, s.y1)

    def reg_ok(r: object) -> bool:
        return isinstance(r, Region) and _finite(r.xmin, r.xmax, r.ymin, r.ymax)

    for i, w in enumerate(lay.walls):
        if not seg_ok(w):
            raise ValueError(f"walls[{i}] must be a Segment with finite coordinates [m], got {w!r}")
    for k, d in enumerate(lay.doors):
        if not isinstance(d, Door):
            raise ValueError(f"doors[{k}] must be a Door, got {d!r}")
        if not seg_ok(d.segment):
            raise ValueError(f"doors[{k}] {d.name!r}: segment coordinates must be finite [m], got {d.segment!r}")
    if not reg_ok(lay.spawn):
        raise ValueError(f"spawn must be a Region with finite bounds [m], got {lay.spawn!r}")
    for a, part in enumerate(lay.spawns if isinstance(lay.spawn, SpawnAreas) else ()):
        if not reg_ok(part) or not _finite(*(v for p in part.vertices() for v in p)):
            raise ValueError(f"spawn areas[{a}] must be a Region or PolygonArea with finite coordinates [m], "
                             f"got {part!r}")
    for name, r in lay.regions.items():
        if not reg_ok(r):
            raise ValueError(f"regions[{name!r}] must be a Region with finite bounds [m], got {r!r}")
    for j, site in enumerate(lay.blocking_sites):
        pieces = [("line", site.line)] + [(f"side_a[{m}]", p) for m, p in enumerate(site.side_a)] + [
            (f"side_b[{m}]", p) for m, p in enumerate(site.side_b)]
        for what, p in pieces:
            if not seg_ok(p):
                raise ValueError(f"blocking_sites[{j}] {site.name!r}: {what} must be a Segment with finite "
                                 f"coordinates [m], got {p!r}")
        if not _finite(*site.normal):
            raise ValueError(f"blocking_sites[{j}] {site.name!r}: normal must be finite, got {site.normal!r}")
    for name in ("d", "w", "exit_width"):
        v = getattr(lay, name)
        if v is not None and not _finite(v):
            raise ValueError(f"{name} must be a finite number or None, got {v!r}")


def _check_duplicate_walls(walls: tuple[Segment, ...], tol: float) -> None:
    """No wall listed twice (same end points, either direction)."""
    if len(walls) < 2:
        return
    a = np.array([w.as_array() for w in walls])
    for rev, b in ((False, a), (True, a[:, [2, 3, 0, 1]])):
        same = np.abs(a[:, None, :] - b[None, :, :]).max(axis=-1) <= tol
        i, j = np.nonzero(np.triu(same, k=1))
        if len(i):
            i, j = int(i[0]), int(j[0])
            how = "the same end points reversed" if rev else "the same end points"
            raise ValueError(f"walls[{j}] {_seg(walls[j])} duplicates walls[{i}] ({how}): a wall listed twice acts "
                             "twice on the agents")


def _crosses_interior(s: Segment, r: Region, tol: float) -> bool:
    """Whether segment ``s`` has points inside ``r`` farther than ``tol`` from its sides."""
    # Liang–Barsky: the part of s inside the closed rectangle; it meets the open interior iff its
    # midpoint does (the open part of a segment inside a convex set is all interior or all boundary)
    t0, t1 = 0.0, 1.0
    dx, dy = s.x1 - s.x0, s.y1 - s.y0
    for p, q in ((-dx, s.x0 - r.xmin), (dx, r.xmax - s.x0), (-dy, s.y0 - r.ymin), (dy, r.ymax - s.y0)):
        if p == 0.0:
            if q < 0.0:
                return False
        elif p < 0.0:
            t0 = max(t0, q / p)
        else:
            t1 = min(t1, q / p)
    if t0 > t1:
        return False
    t = 0.5 * (t0 + t1)
    mx, my = s.x0 + t * dx, s.y0 + t * dy
    return r.xmin + tol < mx < r.xmax - tol and r.ymin + tol < my < r.ymax - tol


def _crosses_area(s: Segment, r: Region, tol: float) -> bool:
    """Whether segment ``s`` has points inside the spawn area ``r`` (a rectangle or a polygon)
    farther than ``tol`` from its boundary."""
    if not isinstance(r, PolygonArea):
        return _crosses_interior(s, r, tol)
    if not _crosses_interior(s, Region(r.xmin, r.xmax, r.ymin, r.ymax), tol):
        return False
    # split s where it meets the polygon's edges; each piece is all inside or all outside
    dx, dy = s.x1 - s.x0, s.y1 - s.y0
    ts = [0.0, 1.0]
    pts = r.points
    for k in range(len(pts)):
        (ax, ay), (bx, by) = pts[k - 1], pts[k]
        ex, ey = bx - ax, by - ay
        den = dx * ey - dy * ex
        if den == 0.0:
            continue
        t = ((ax - s.x0) * ey - (ay - s.y0) * ex) / den
        u = ((ax - s.x0) * dy - (ay - s.y0) * dx) / den
        if 0.0 < t < 1.0 and -1e-12 <= u <= 1.0 + 1e-12:
            ts.append(t)
    ts.sort()
    mid = np.array([0.5 * (a + b) for a, b in zip(ts[:-1], ts[1:]) if b - a > 1e-12])
    if not len(mid):
        return False
    mx, my = s.x0 + mid * dx, s.y0 + mid * dy
    return bool(np.any(r.contains(mx, my) & (r.edge_distance(mx, my) > tol)))


def _shoelace(pts) -> float:
    """Signed area [m²] of a polygon (positive counter-clockwise)."""
    return 0.5 * sum(pts[k - 1][0] * pts[k][1] - pts[k][0] * pts[k - 1][1] for k in range(len(pts)))


def _ahead(door: Door, p: tuple[float, float]) -> float:
    """Signed distance [m] of point ``p`` past the line of ``door`` (along its normal)."""
    s = door.segment
    return (p[0] - s.x0) * door.normal[0] + (p[1] - s.y0) * door.normal[1]


def _past_between_jambs(door: Door, r: Region, tol: float) -> float:
    """How far [m] the part of ``r`` between the jambs of ``door`` (strictly) reaches past its line
    (``-inf`` when no part of ``r`` lies between them)."""
    s = door.segment
    ux, uy = (s.x1 - s.x0) / door.width, (s.y1 - s.y0) / door.width
    poly = list(r.vertices())
    # clip the rectangle to the slab tol < lateral < width - tol (Sutherland–Hodgman, two planes)
    for sign, bound in ((1.0, tol), (-1.0, -(door.width - tol))):
        def inside(p: tuple[float, float]) -> float:
            return sign * ((p[0] - s.x0) * ux + (p[1] - s.y0) * uy) - bound

        out = []
        for m, p in enumerate(poly):
            q = poly[m - 1]
            fp, fq = inside(p), inside(q)
            if (fp >= 0.0) != (fq >= 0.0):
                t = fq / (fq - fp)
                out.append((q[0] + t * (p[0] - q[0]), q[1] + t * (p[1] - q[1])))
            if fp >= 0.0:
                out.append(p)
        poly = out
        if not poly:
            return -math.inf
    return max(_ahead(door, p) for p in poly)
