"""The paper's three layouts (SPEC §1), built on :mod:`evacgym.sfm.geometry`.

``d`` (vestibule width) and ``w`` (total vestibule door width) are in **agent diameters**
(``D = 0.46 m``): ``d = 4`` is 1.84 m. The room is ``[0, 20] × [0, 20]`` m in every layout, so
one seed gives one initial condition for all of them. The vestibule is a corridor
``x ∈ [20, 20 + d·D]`` as long as the room; the exit door (``DS = 1.84 m``) is centred on
``y = 10`` in the wall ``x = 20 + d·D`` (``x = 20`` without vestibule).

``placement="inside"`` (a reading option, :data:`VESTIBULE_PLACEMENTS`) puts the vestibule inside
the 20 × 20 m square instead: exit wall at ``x = 20``, inner wall at ``x = 20 − d·D``, agents start
in the ``(20 − d·D) × 20`` m rest. It reads the paper's "Initially, the agents are placed in a
20 m × 20 m area" as the whole floor, vestibule included; the default ("appended") reads it as the
room the agents start in, with the vestibule "the room next to the exit door" added beyond it.

Wall groups (:data:`.geometry.WALL_GROUPS`, each with its own wall friction): the outer shell is
``"room"`` (its top and bottom walls run along the vestibule corridor too), the wall holding the
exit door is ``"exit"``, the inner wall with the vestibule door(s) is ``"panel"``.
"""

from __future__ import annotations

from .._checks import real
from .geometry import BlockingSite, Door, Layout, Region, Segment
from .params import DIAMETER

__all__ = [
    "ROOM_SIZE",
    "EXIT_WIDTH",
    "JAMB_WINDOW",
    "no_vestibule",
    "one_door_vestibule",
    "two_door_vestibule",
    "make_layout",
    "LAYOUT_KINDS",
    "VESTIBULE_PLACEMENTS",
    "vestibule_inside",
]

#: Side of the square main room [m].
ROOM_SIZE: float = 20.0
#: Exit door width DS [m] (4 agent diameters).
EXIT_WIDTH: float = 4 * DIAMETER
#: Length of wall next to a jamb that an agent must touch to anchor a blocking cluster [m] (2R).
JAMB_WINDOW: float = DIAMETER

LAYOUT_KINDS = ("none", "one-door", "two-door")
#: Where the vestibule sits: beyond the 20 × 20 m room (default) or inside it.
VESTIBULE_PLACEMENTS = ("appended", "inside")

_EAST = (1.0, 0.0)


def _positive(name: str, value: float, high: float) -> float:
    """``value`` [agent diameters] as a float if it is a real number (numpy scalars included, bools
    not) in ``(0, high)``, else a one-line ``ValueError`` naming ``name``."""
    return real(name, value, 0.0, high, low_open=True, high_open=True, unit="agent diameters", fmt=".4g",
                what="number")


def _vertical_wall_with_openings(x: float, openings: list[tuple[float, float]], group: str) -> list[Segment]:
    """Pieces of the wall ``x = const, y ∈ [0, ROOM_SIZE]`` left between sorted openings."""
    pieces, y = [], 0.0
    for lo, hi in openings:
        if lo > y:
            pieces.append(Segment(x, y, x, lo, group))
        y = hi
    if y < ROOM_SIZE:
        pieces.append(Segment(x, y, x, ROOM_SIZE, group))
    return pieces


def _door_site(name: str, kind: str, x: float, lo: float, hi: float, window: float) -> BlockingSite:
    """Blocking site of a door in a vertical wall at ``x`` spanning ``y ∈ [lo, hi]``."""
    return BlockingSite(
        name=name,
        kind=kind,
        line=Segment(x, lo, x, hi),
        normal=_EAST,
        side_a=(Segment(x, max(0.0, lo - window), x, lo),),
        side_b=(Segment(x, hi, x, min(ROOM_SIZE, hi + window)),),
    )


def _shell(x_exit: float) -> list[Segment]:
    """Back, bottom and top walls of room plus vestibule."""
    return [
        Segment(0.0, 0.0, 0.0, ROOM_SIZE),
        Segment(0.0, 0.0, x_exit, 0.0),
        Segment(0.0, ROOM_SIZE, x_exit, ROOM_SIZE),
    ]


def _exit(x: float, stage: int) -> tuple[Door, BlockingSite, list[Segment]]:
    lo, hi = ROOM_SIZE / 2 - EXIT_WIDTH / 2, ROOM_SIZE / 2 + EXIT_WIDTH / 2
    door = Door(Segment(x, lo, x, hi), stage=stage, role="exit", normal=_EAST, name="exit")
    site = _door_site("exit", "exit", x, lo, hi, JAMB_WINDOW)
    return door, site, _vertical_wall_with_openings(x, [(lo, hi)], "exit")


def no_vestibule(door_width: float = 4.0) -> Layout:
    """The bare room: exit of ``door_width`` agent diameters centred in the wall ``x = 20``."""
    width = _positive("door_width", door_width, ROOM_SIZE / DIAMETER) * DIAMETER
    lo, hi = ROOM_SIZE / 2 - width / 2, ROOM_SIZE / 2 + width / 2
    door = Door(Segment(ROOM_SIZE, lo, ROOM_SIZE, hi), stage=0, role="exit", normal=_EAST, name="exit")
    site = _door_site("exit", "exit", ROOM_SIZE, lo, hi, JAMB_WINDOW)
    walls = _shell(ROOM_SIZE) + _vertical_wall_with_openings(ROOM_SIZE, [(lo, hi)], "exit")
    return Layout(
        name="none",
        walls=tuple(walls),
        doors=(door,),
        spawn=Region(0.0, ROOM_SIZE, 0.0, ROOM_SIZE),
        regions={"room": Region(0.0, ROOM_SIZE, 0.0, ROOM_SIZE)},
        blocking_sites=(site,),
        w=float(door_width),
        exit_width=width,
    )


def _vestibule_common(d: float) -> tuple[float, dict[str, Region]]:
    depth = _positive("d", d, 2 * ROOM_SIZE / DIAMETER) * DIAMETER
    x_exit = ROOM_SIZE + depth
    c = ROOM_SIZE / 2
    regions = {
        "room": Region(0.0, ROOM_SIZE, 0.0, ROOM_SIZE),
        "vestibule": Region(ROOM_SIZE, x_exit, 0.0, ROOM_SIZE),
        "inner_vestibule": Region(ROOM_SIZE, x_exit, c - EXIT_WIDTH / 2, c + EXIT_WIDTH / 2),
    }
    return x_exit, regions


def one_door_vestibule(d: float = 4.0, w: float = 6.0) -> Layout:
    """Closed vestibule with one door of width ``w`` centred in front of the exit (Fig. 1).

    Args:
        d: vestibule width (corridor depth) in agent diameters, ``0 < d < 87``.
        w: vestibule door width in agent diameters, ``0 < w < 43.5`` (it must fit the 20 m wall).
    """
    x_exit, regions = _vestibule_common(d)
    width = _positive("w", w, ROOM_SIZE / DIAMETER) * DIAMETER
    c = ROOM_SIZE / 2
    lo, hi = c - width / 2, c + width / 2
    vdoor = Door(Segment(ROOM_SIZE, lo, ROOM_SIZE, hi), stage=0, role="vestibule", normal=_EAST, name="vestibule")
    exit_door, exit_site, exit_walls = _exit(x_exit, stage=1)
    walls = _shell(x_exit) + _vertical_wall_with_openings(ROOM_SIZE, [(lo, hi)], "panel") + exit_walls
    sites = (exit_site, _door_site("vestibule", "vestibule_door", ROOM_SIZE, lo, hi, JAMB_WINDOW))
    return Layout(
        name="one-door",
        walls=tuple(walls),
        doors=(vdoor, exit_door),
        spawn=Region(0.0, ROOM_SIZE, 0.0, ROOM_SIZE),
        regions=regions,
        blocking_sites=sites,
        d=float(d),
        w=float(w),
        exit_width=EXIT_WIDTH,
    )


def two_door_vestibule(d: float = 4.0, w: float = 8.0) -> Layout:
    """Closed vestibule with two doors of ``w/2`` each beside a middle panel of length DS (Fig. 2).

    The panel is fixed in front of the exit; the doors widen outwards as ``w`` grows.

    Args:
        d: vestibule width in agent diameters, ``0 < d < 87``.
        w: total door width in agent diameters, ``0 < w < 39.5`` (the doors and the panel must fit
            the 20 m wall).
    """
    x_exit, regions = _vestibule_common(d)
    c = ROOM_SIZE / 2
    half_panel = EXIT_WIDTH / 2
    w_max = (ROOM_SIZE - EXIT_WIDTH) / DIAMETER
    half = _positive("w", w, w_max) * DIAMETER / 2
    upper = (c + half_panel, c + half_panel + half)
    lower = (c - half_panel - half, c - half_panel)
    doors = (
        Door(Segment(ROOM_SIZE, *_ys(lower)), stage=0, role="vestibule", normal=_EAST, name="vestibule_lower"),
        Door(Segment(ROOM_SIZE, *_ys(upper)), stage=0, role="vestibule", normal=_EAST, name="vestibule_upper"),
    )
    exit_door, exit_site, exit_walls = _exit(x_exit, stage=1)
    walls = _shell(x_exit) + _vertical_wall_with_openings(ROOM_SIZE, [lower, upper], "panel") + exit_walls
    win = JAMB_WINDOW
    # "Inside vestibule": a cluster across the corridor between a door and the inner vestibule,
    # anchored on the middle panel's end and on the exit wall beside the exit jamb.
    inside = (
        BlockingSite(
            name="inside_upper",
            kind="inside_vestibule",
            line=Segment(ROOM_SIZE, c + half_panel, x_exit, c + half_panel),
            normal=(0.0, -1.0),
            side_a=(Segment(ROOM_SIZE, c + half_panel - win, ROOM_SIZE, c + half_panel),),
            side_b=(Segment(x_exit, c + half_panel, x_exit, c + half_panel + win),),
        ),
        BlockingSite(
            name="inside_lower",
            kind="inside_vestibule",
            line=Segment(ROOM_SIZE, c - half_panel, x_exit, c - half_panel),
            normal=(0.0, 1.0),
            side_a=(Segment(ROOM_SIZE, c - half_panel, ROOM_SIZE, c - half_panel + win),),
            side_b=(Segment(x_exit, c - half_panel - win, x_exit, c - half_panel),),
        ),
    )
    sites = (
        exit_site,
        _door_site("vestibule_lower", "vestibule_door", ROOM_SIZE, *lower, win),
        _door_site("vestibule_upper", "vestibule_door", ROOM_SIZE, *upper, win),
    ) + inside
    return Layout(
        name="two-door",
        walls=tuple(walls),
        doors=(*doors, exit_door),
        spawn=Region(0.0, ROOM_SIZE, 0.0, ROOM_SIZE),
        regions=regions,
        blocking_sites=sites,
        d=float(d),
        w=float(w),
        exit_width=EXIT_WIDTH,
    )


def _ys(span: tuple[float, float]) -> tuple[float, float, float]:
    """``(y0, x1, y1)`` for a vertical door at ``x = ROOM_SIZE``: helper for ``Segment(x, *...)``."""
    return span[0], ROOM_SIZE, span[1]


def _shift(seg: Segment, dx: float) -> Segment:
    """``seg`` moved by ``dx`` along x, with x clamped at 0 (the room's back wall stays at x = 0)."""
    return Segment(max(0.0, seg.x0 + dx), seg.y0, max(0.0, seg.x1 + dx), seg.y1, seg.group)


def vestibule_inside(layout: Layout) -> Layout:
    """The vestibule layout ``layout`` (built appended) with its vestibule moved inside the
    20 × 20 m square: everything moves ``d·D`` towards ``x = 0`` except the back wall, and agents
    start in ``[0, 20 − d·D] × [0, 20]``."""
    if layout.d is None or "vestibule" not in layout.regions:
        raise ValueError("placement='inside' needs a vestibule layout ('one-door' or 'two-door')")
    dx = -layout.d * DIAMETER
    room_x = ROOM_SIZE + dx
    if room_x < 4 * DIAMETER:
        raise ValueError(f"d must leave a room: with placement='inside' d < {(ROOM_SIZE / DIAMETER) - 4:.4g}, "
                         f"got {layout.d!r}")

    def reg(r: Region) -> Region:
        return Region(max(0.0, r.xmin + dx), r.xmax + dx, r.ymin, r.ymax)

    doors = tuple(Door(_shift(dr.segment, dx), dr.stage, dr.role, dr.normal, dr.name) for dr in layout.doors)
    sites = tuple(BlockingSite(s.name, s.kind, _shift(s.line, dx), s.normal,
                               tuple(_shift(p, dx) for p in s.side_a), tuple(_shift(p, dx) for p in s.side_b))
                  for s in layout.blocking_sites)
    return Layout(name=layout.name, walls=tuple(_shift(s, dx) for s in layout.walls), doors=doors,
                  spawn=Region(0.0, room_x, 0.0, ROOM_SIZE), regions={k: reg(r) for k, r in layout.regions.items()},
                  blocking_sites=sites, d=layout.d, w=layout.w, exit_width=layout.exit_width, placement="inside",
                  design=dict(layout.design))


def make_layout(kind: str, d: float | None = None, w: float | None = None, placement: str = "appended",
                **values: float) -> Layout:
    """Build a layout of the registered scene family ``kind`` (:mod:`evacgym.sfm.families`).

    For the paper's families: ``"none"`` (``w`` = exit width, default 4), ``"one-door"`` or
    ``"two-door"`` (``d``, ``w`` in agent diameters, defaults the paper's optima); ``d`` or ``w``
    given to a family without that parameter is ignored (the bare room has no ``d``). Any other
    family takes its parameters by name in ``values``. ``placement``
    (:data:`VESTIBULE_PLACEMENTS`) puts a vestibule beyond the 20 × 20 m room (default) or inside it
    (no effect without a vestibule)."""
    from .families import get_family

    if placement not in VESTIBULE_PLACEMENTS:
        raise ValueError(f"placement must be one of {VESTIBULE_PLACEMENTS}, got {placement!r}")
    family = get_family(kind)
    given = {k: v for k, v in (("d", d), ("w", w)) if v is not None and k in family.param_names}
    given.update(values)
    lay = family.build(given)
    if placement == "inside" and lay.d is not None and "vestibule" in lay.regions:
        return vestibule_inside(lay)
    return lay
