"""Three scene families beyond the paper's: a pillar in front of the exit, a free vestibule, and a
building read from a plan file.

* ``obstacle``: the bare room (:func:`evacgym.sfm.layouts.no_vestibule`, exit 4 diameters wide) with
  a round pillar (a 16-sided polygon circumscribing the circle) ``distance`` m in front of the exit
  wall and ``offset`` m beside the exit's axis, of ``radius`` m. Agents start anywhere in the room
  except a square around the pillar (up to four rectangles, :class:`~evacgym.sfm.geometry.SpawnAreas`,
  agents shared by area). Stage routing (the exit is in sight from everywhere but behind the pillar,
  where agents slide round it); the floor field is the alternative.
* ``free-vestibule``: the 1-door vestibule (:func:`evacgym.sfm.layouts.one_door_vestibule`) with
  depth ``d``, its door's width ``w`` and ``offset`` (its centre from the exit's axis ``y = 10``
  along the panel), and a second door's width ``w2`` and ``offset2`` (``w2 < 1``: no second door):
  five numbers in agent diameters. A door is shifted to keep at least one diameter of panel at each
  corner; two doors that overlap merge into one opening (named ``vestibule``). At the default
  ``(4, 6, 0, 0, 0)`` it is the paper's one-door optimum.
* ``building``: ``evacgym/sfm/data/building.toml`` (:mod:`evacgym.sfm.plan_file`): three 10 m × 10 m
  rooms on a 4 m corridor with two exits in the facade, 100 agents per room, ``routing="field"``. The
  design is ten numbers: the shares of a 9 m total width of the three room doors and two exits
  (each gets 1 m plus its share of the remaining 4 m, shares normalised inside the builder) and the
  position of each along its wall. The three room doors have sliding leaves (``sliding = "centre"``),
  so ``DoorControl-v2`` runs on it with one action per room door.

They are registered when :mod:`evacgym.sfm.families` first looks a family up (its ``_ensure_paper``
imports this module after the paper's three). ``building`` needs shapely (the plan reader); without
it the other two are registered and ``building`` is not. After ``building`` comes ``building-ctx``
(:mod:`evacgym.sfm.building_contexts`): the same plan with its room sizes, corridor and width
budget as parameters, for the contextual design benchmark. :func:`draw_family` draws a family's layout
with its design parameters annotated (``docs/img/families_*.png``).
"""

from __future__ import annotations

import math
import os

from . import paper_families  # noqa: F401  (the paper's three come first in the registry)
from .families import Param, SceneFamily, register_family
from .geometry import BlockingSite, Door, Layout, Region, Segment, SpawnAreas
from .layouts import EXIT_WIDTH, JAMB_WINDOW, ROOM_SIZE, no_vestibule
from .params import DIAMETER, SFMParams

__all__ = ["OBSTACLE", "FREE_VESTIBULE", "BUILDING_PLAN", "MORE_FAMILIES", "obstacle_room", "free_vestibule",
           "building_family", "draw_family"]

#: The plan file of the ``building`` family (package data).
BUILDING_PLAN = os.path.join(os.path.dirname(__file__), "data", "building.toml")
#: Sides of the pillar's polygon.
PILLAR_SIDES = 16
#: Free margin [m] between the pillar and the spawn areas around it.
PILLAR_MARGIN = 0.1
_EAST = (1.0, 0.0)
_UNIT = "agent diameters"


# ------------------------------------------------------------------------------------------ obstacle
def obstacle_room(distance: float, offset: float, radius: float) -> Layout:
    """The bare room with a round pillar of ``radius`` [m] centred ``distance`` [m] in front of the
    exit wall (``x = 20``) and ``offset`` [m] from the exit's axis (``y = 10``)."""
    rc = radius / math.cos(math.pi / PILLAR_SIDES)
    if distance - rc < 2 * SFMParams.paper().radius:
        raise ValueError(f"distance - radius must leave an agent's width to the exit wall, got "
                         f"distance={distance:g} m, radius={radius:g} m")
    base = no_vestibule(4.0)
    cx, cy = ROOM_SIZE - distance, ROOM_SIZE / 2 + offset
    pts = [(cx + rc * math.cos(2 * math.pi * (k + 0.5) / PILLAR_SIDES),
            cy + rc * math.sin(2 * math.pi * (k + 0.5) / PILLAR_SIDES)) for k in range(PILLAR_SIDES)]
    pillar = tuple(Segment(*pts[k], *pts[(k + 1) % PILLAR_SIDES]) for k in range(PILLAR_SIDES))
    x0, x1 = cx - rc - PILLAR_MARGIN, min(ROOM_SIZE, cx + rc + PILLAR_MARGIN)
    y0, y1 = max(0.0, cy - rc - PILLAR_MARGIN), min(ROOM_SIZE, cy + rc + PILLAR_MARGIN)
    thick = 2 * SFMParams.paper().radius + 0.05  # thinner strips hold no agent
    parts = [Region(0.0, x0, 0.0, ROOM_SIZE)]
    if ROOM_SIZE - x1 > thick:
        parts.append(Region(x1, ROOM_SIZE, 0.0, ROOM_SIZE))
    if y0 > thick:
        parts.append(Region(x0, x1, 0.0, y0))
    if ROOM_SIZE - y1 > thick:
        parts.append(Region(x0, x1, y1, ROOM_SIZE))
    c = ROOM_SIZE / 2
    regions = {"room": Region(0.0, ROOM_SIZE, 0.0, ROOM_SIZE),
               "front": Region(ROOM_SIZE - 3.0, ROOM_SIZE, c - 3.0, c + 3.0)}
    return Layout(name="obstacle", walls=base.walls + pillar, doors=base.doors, spawn=SpawnAreas.of(parts),
                  regions=regions, blocking_sites=base.blocking_sites, w=4.0, exit_width=base.exit_width)


OBSTACLE = SceneFamily(
    name="obstacle",
    params=(Param("distance", "m", 1.5, 5.0, 2.5, doc="pillar centre to the exit wall"),
            Param("offset", "m", -3.0, 3.0, 0.0, doc="pillar centre from the exit's axis (y = 10)"),
            Param("radius", "m", 0.2, 1.0, 0.5, doc="pillar radius")),
    builder=obstacle_room,
    description="the bare room with a round pillar in front of the exit (distance, offset, radius)",
    blocking_kinds=("exit",),
    density_region="front",
    reference=(paper_families.BARE_ROOM.name, {"w": 4.0}),
)


# ------------------------------------------------------------------------------------ free vestibule
def _span(centre: float, width: float) -> tuple[float, float]:
    """A door of ``width`` [m] centred at ``centre`` [m], shifted to leave ``DIAMETER`` of panel at each end."""
    half = 0.5 * width
    c = min(max(centre, DIAMETER + half), ROOM_SIZE - DIAMETER - half)
    return c - half, c + half


def free_vestibule(d: float, w: float, offset: float, w2: float, offset2: float) -> Layout:
    """The 1-door vestibule of depth ``d`` with a door of width ``w`` centred ``offset`` from the
    exit's axis, and a second door ``(w2, offset2)`` when ``w2 >= 1`` (all in agent diameters)."""
    depth = d * DIAMETER
    x_exit = ROOM_SIZE + depth
    c = ROOM_SIZE / 2
    spans = [("vestibule", _span(c + offset * DIAMETER, w * DIAMETER))]
    if w2 >= 1.0:
        spans.append(("vestibule_2", _span(c + offset2 * DIAMETER, w2 * DIAMETER)))
        (na, a), (nb, b) = spans
        if a[0] < b[1] and b[0] < a[1]:  # overlapping doors are one opening
            spans = [("vestibule", (min(a[0], b[0]), max(a[1], b[1])))]
    spans.sort(key=lambda t: t[1][0])
    lo_e, hi_e = c - EXIT_WIDTH / 2, c + EXIT_WIDTH / 2
    walls = [Segment(0.0, 0.0, 0.0, ROOM_SIZE), Segment(0.0, 0.0, x_exit, 0.0), Segment(0.0, ROOM_SIZE, x_exit, ROOM_SIZE)]
    y = 0.0
    for _, (lo, hi) in spans:
        walls.append(Segment(ROOM_SIZE, y, ROOM_SIZE, lo, "panel"))
        y = hi
    walls.append(Segment(ROOM_SIZE, y, ROOM_SIZE, ROOM_SIZE, "panel"))
    walls += [Segment(x_exit, 0.0, x_exit, lo_e, "exit"), Segment(x_exit, hi_e, x_exit, ROOM_SIZE, "exit")]
    doors = [Door(Segment(ROOM_SIZE, lo, ROOM_SIZE, hi), stage=0, role="vestibule", normal=_EAST, name=n)
             for n, (lo, hi) in spans]
    doors.append(Door(Segment(x_exit, lo_e, x_exit, hi_e), stage=1, role="exit", normal=_EAST, name="exit"))

    def site(name: str, kind: str, x: float, lo: float, hi: float) -> BlockingSite:
        return BlockingSite(name, kind, Segment(x, lo, x, hi), _EAST, (Segment(x, max(0.0, lo - JAMB_WINDOW), x, lo),),
                            (Segment(x, hi, x, min(ROOM_SIZE, hi + JAMB_WINDOW)),))

    sites = [site("exit", "exit", x_exit, lo_e, hi_e)] + [site(n, "vestibule_door", ROOM_SIZE, lo, hi)
                                                         for n, (lo, hi) in spans]
    regions = {"room": Region(0.0, ROOM_SIZE, 0.0, ROOM_SIZE), "vestibule": Region(ROOM_SIZE, x_exit, 0.0, ROOM_SIZE),
               "inner_vestibule": Region(ROOM_SIZE, x_exit, lo_e, hi_e)}
    return Layout(name="free-vestibule", walls=tuple(walls), doors=tuple(doors),
                  spawn=Region(0.0, ROOM_SIZE, 0.0, ROOM_SIZE), regions=regions, blocking_sites=tuple(sites),
                  d=float(d), w=float(w + (w2 if w2 >= 1.0 else 0.0)), exit_width=EXIT_WIDTH)


_OFF = 14.0  # offsets up to ±14 D (6.4 m): a door may sit anywhere along the 20 m panel
FREE_VESTIBULE = SceneFamily(
    name="free-vestibule",
    params=(Param("d", _UNIT, 2.0, 5.0, 4.0, limits=(0.0, 2 * ROOM_SIZE / DIAMETER), doc="vestibule depth"),
            Param("w", _UNIT, 2.0, 14.0, 6.0, doc="first door's width"),
            Param("offset", _UNIT, -_OFF, _OFF, 0.0, doc="first door's centre from the exit's axis, along the panel"),
            Param("w2", _UNIT, 0.0, 14.0, 0.0, doc="second door's width (below 1: no second door)"),
            Param("offset2", _UNIT, -_OFF, _OFF, 0.0, doc="second door's centre from the exit's axis")),
    builder=free_vestibule,
    description="the 1-door vestibule with a movable door and an optional second door (5 numbers)",
    blocking_kinds=("exit", "vestibule_door"),
    density_region="inner_vestibule",
    sliding_doors=("vestibule", "vestibule_2"),  # the second only when w2 >= 1
    reference=(paper_families.BARE_ROOM.name, {"w": 4.0}),
)


# ------------------------------------------------------------------------------------------ building
def building_family() -> SceneFamily:
    """The ``building`` family from its packaged plan file (checked by the test suite, so its
    design-box corners are not rebuilt on every import)."""
    from .plan_file import load_plan

    return load_plan(BUILDING_PLAN, check_corners=False)


# ------------------------------------------------------------------------------------------ figures
def draw_family(family: SceneFamily | str, path: str | os.PathLike, values=None, *, title: str | None = None) -> None:
    """Write a PNG of ``family``'s layout at ``values`` (default its defaults): walls, exits (green),
    other doors (orange), spawn areas (blue), measurement regions (dashed), with a box listing each
    design parameter's value, bounds and unit, and the parameters' elements labelled in the plan."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon as MplPolygon, Rectangle

    from .._fileio import atomic_savefig
    from .families import get_family

    fam = get_family(family) if isinstance(family, str) else family
    v = fam.values(values)
    lay = fam.build(v)
    fig, ax = plt.subplots(figsize=(8.0, 5.2))
    for sp in lay.spawns:
        pts = sp.vertices()
        ax.add_patch(MplPolygon(pts, closed=True, facecolor="#cfe3ff", edgecolor="#6fa0e0", lw=0.6, zorder=0))
    for name, r in lay.regions.items():
        if name == "room":
            continue
        ax.add_patch(Rectangle((r.xmin, r.ymin), r.xmax - r.xmin, r.ymax - r.ymin, fill=False, ls="--",
                               ec="0.5", lw=0.8, zorder=1))
        ax.text(r.xmin + 0.1, r.ymax - 0.1, name, fontsize=7, color="0.4", va="top")
    for s in lay.walls:
        ax.plot([s.x0, s.x1], [s.y0, s.y1], color="k", lw=1.6, solid_capstyle="butt", zorder=3)
    labelled = set()
    for dr in lay.doors:
        s = dr.segment
        col = "tab:green" if dr.role == "exit" else "tab:orange"
        ax.plot([s.x0, s.x1], [s.y0, s.y1], color=col, lw=3.0, zorder=2)
        ax.annotate(dr.name, dr.centre, xytext=(6 * dr.normal[0], 6 * dr.normal[1]), textcoords="offset points",
                    fontsize=7, color=col, ha="left" if dr.normal[0] >= 0 else "right")
        labelled.add(dr.name)
    for site in lay.blocking_sites:
        if site.name in labelled:
            continue
        s = site.line
        ax.plot([s.x0, s.x1], [s.y0, s.y1], color="tab:orange", lw=3.0, zorder=2)
        ax.annotate(site.name, ((s.x0 + s.x1) / 2, (s.y0 + s.y1) / 2), xytext=(3, -10), textcoords="offset points",
                    fontsize=7, color="tab:orange")
    lines = [f"{p.name} = {v[p.name]:g}  [{p.low:g}, {p.high:g}] {p.unit}" for p in fam.params]
    ax.text(1.02, 1.0, "design parameters\n" + "\n".join(lines), transform=ax.transAxes, va="top", fontsize=7,
            family="monospace", bbox=dict(boxstyle="round", fc="white", ec="0.7"))
    xmin, xmax, ymin, ymax = lay.bounds()
    ax.set_xlim(xmin - 1.0, xmax + 1.0)
    ax.set_ylim(ymin - 1.0, ymax + 1.0)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"{fam.name}: {fam.description}", fontsize=9)
    _annotate(ax, fam.name, v)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def _annotate(ax, name: str, v: dict) -> None:
    """Arrows for the geometric parameters of the built-in families."""
    arrow = dict(arrowstyle="<->", color="tab:red", lw=0.9)
    if name == "obstacle":
        cx, cy = ROOM_SIZE - v["distance"], ROOM_SIZE / 2 + v["offset"]
        ax.annotate("", (cx, cy), (ROOM_SIZE, cy), arrowprops=arrow)
        ax.text((cx + ROOM_SIZE) / 2, cy + 0.3, "distance", fontsize=7, color="tab:red", ha="center")
        ax.annotate("", (cx - 1.5, ROOM_SIZE / 2), (cx - 1.5, cy), arrowprops=arrow)
        ax.text(cx - 1.7, (cy + ROOM_SIZE / 2) / 2, "offset", fontsize=7, color="tab:red", ha="right")
        ax.annotate("", (cx, cy), (cx + v["radius"] * 0.7, cy - v["radius"] * 0.7), arrowprops=dict(arrowstyle="-", color="tab:red"))
        ax.text(cx, cy - v["radius"] - 0.5, "radius", fontsize=7, color="tab:red", ha="center")
        ax.axhline(ROOM_SIZE / 2, color="tab:red", lw=0.5, ls=":")
    elif name == "free-vestibule":
        x = ROOM_SIZE + v["d"] * DIAMETER
        ax.annotate("", (ROOM_SIZE, 1.0), (x, 1.0), arrowprops=arrow)
        ax.text((ROOM_SIZE + x) / 2, 1.3, "d", fontsize=8, color="tab:red", ha="center")
        ax.axhline(ROOM_SIZE / 2, color="tab:red", lw=0.5, ls=":")
        ax.text(ROOM_SIZE - 0.3, ROOM_SIZE / 2 + 0.3, "axis (offset 0)", fontsize=7, color="tab:red", ha="right")
    elif name == "building":
        ax.text(15.0, 12.0, "corridor", fontsize=8, color="0.3", ha="center")
        for xr, room in ((5.0, "A"), (15.0, "B"), (25.0, "C")):
            ax.text(xr, 3.0, f"room {room}\n100 agents", fontsize=8, color="0.3", ha="center")
        ax.text(15.0, -0.8, "widths: 5 shares of 9 m (1 m each + share of 4 m); x_*: door centres", fontsize=7,
                color="tab:red", ha="center")


# ------------------------------------------------------------------------------------------ registry
def _register() -> tuple[SceneFamily, ...]:
    out = [register_family(OBSTACLE), register_family(FREE_VESTIBULE)]
    try:
        out.append(register_family(building_family()))
    except ImportError:  # shapely missing: the plan reader cannot run
        return tuple(out)
    from .building_contexts import BUILDING_CTX  # the building with its dimensions as parameters

    out.append(register_family(BUILDING_CTX))
    return tuple(out)


#: The families this module registers (``building`` only where shapely is installed).
MORE_FAMILIES = _register()
