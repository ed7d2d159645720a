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

__all__ = ["WALL_GROUPS", "wall_group_code", "Segment", "Door", "Region", "BlockingSite", "Layout"]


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
        spawn: rectangle where agents start (centres at least ``R`` from its sides).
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
        sp = self.spawn
        for i, wall in enumerate(self.walls):
            if _crosses_interior(wall, sp, tol):
                raise ValueError(f"walls[{i}] {_seg(wall)} crosses the interior of the spawn region "
                                 f"{_reg(sp)}: agents must start inside the walls")
        corners = ((sp.xmin, sp.ymin), (sp.xmax, sp.ymin), (sp.xmin, sp.ymax), (sp.xmax, sp.ymax))
        for k, door in enumerate(self.doors):
            if door.stage == 0:
                c, ahead = max(((c, _ahead(door, c)) for c in corners), key=lambda t: t[1])
                if ahead > tol:
                    raise ValueError(f"doors[{k}] {door.name!r}: the spawn region {_reg(sp)} reaches {ahead:.3g} m "
                                     f"past the door line along its normal {door.normal} (corner {c}); the normal "
                                     "must point out of the region the door leaves, and agents may not start past it")
            else:
                for j, entry in enumerate(self.doors):
                    if entry.stage != door.stage - 1:
                        continue
                    s = entry.segment
                    ends = max(_ahead(door, (s.x0, s.y0)), _ahead(door, (s.x1, s.y1)))
                    if ends > tol or _ahead(door, entry.centre) > -tol:
                        raise ValueError(f"doors[{k}] {door.name!r}: normal {door.normal} points back into stage "
                                         f"{door.stage}, towards doors[{j}] {entry.name!r} through which agents enter "
                                         "it; a door's normal must point out of the region it leaves")
            past = _past_between_jambs(door, sp, tol)
            if past > tol:
                raise ValueError(f"spawn region {_reg(sp)} lies past doors[{k}] {door.name!r} (up to {past:.3g} m "
                                 "beyond its line, between its jambs): agents there would count as having crossed "
                                 "it at t = 0")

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


def _ahead(door: Door, p: tuple[float, float]) -> float:
    """Signed distance [m] of point ``p`` past the line of ``door`` (along its normal)."""
    s = door.segment
    return (p[0] - s.x0) * door.normal[0] + (p[1] - s.y0) * door.normal[1]


def _past_between_jambs(door: Door, r: Region, tol: float) -> float:
    """How far [m] the part of ``r`` between the jambs of ``door`` (strictly) reaches past its line
    (``-inf`` when no part of ``r`` lies between them)."""
    s = door.segment
    ux, uy = (s.x1 - s.x0) / door.width, (s.y1 - s.y0) / door.width
    poly = [(r.xmin, r.ymin), (r.xmax, r.ymin), (r.xmax, r.ymax), (r.xmin, r.ymax)]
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
