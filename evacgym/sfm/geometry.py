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
