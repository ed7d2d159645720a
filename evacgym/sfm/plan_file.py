"""Floor plans from files: a documented scene file (TOML or JSON, optionally DXF) read as a
:class:`~evacgym.sfm.families.SceneFamily`.

A plan file lists walls (polylines or closed polygons, as coordinate lists or WKT strings), exits and
inner doors (openings cut into the walls), round obstacles and straight panels, spawn areas
(rectangles or polygons, each with a number of agents or a density), measurement regions, blocking
sites and named design parameters that move or resize elements (a door's width and its position
along its wall, an obstacle's centre and radius, a panel's centre, length and angle), each with
bounds and a unit, and an optional fixed total door width shared among doors. The format is in
``docs/plans.md``.

:func:`load_plan` reads, checks and returns the family (a :class:`PlanFamily`); :func:`register_plan`
also registers it, so it runs wherever a family runs (``simulate`` with the family's routing,
sweeps, ``evacgym/Design-v0``). Every error is one line that names the element (``exits[1] 'east':
...``). All lengths are metres.

Model notes:

* exits are the plan's :class:`~evacgym.sfm.geometry.Door` objects (all stage 0, role ``"exit"``);
  inner doors are openings in the walls only: with ``routing="field"`` (the default of a plan) the
  floor field walks agents through them, and they carry blocking sites when asked, but they are not
  stages of the stage rule;
* a door (exit or inner door) may declare ``sliding = "centre" | "from_lo" | "from_hi"``: its leaves
  are moved by ``DoorControl-v2`` (:mod:`evacgym.envs._doors`); the family lists them in
  ``sliding_doors`` / ``sliding_modes`` and :meth:`PlanFamily.sliding_openings` places the inner ones;
* several spawn areas make a :class:`~evacgym.sfm.geometry.SpawnAreas`: agents are shared among the
  areas in proportion to their ``n`` (or ``density × area``, or area).
"""

from __future__ import annotations

import itertools
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .families import Param, SceneFamily, register_family
from .geometry import WALL_GROUPS, BlockingSite, Door, Layout, PolygonArea, Region, Segment, SpawnAreas
from .initial import MAX_COVERAGE, max_agents, split_agents
from .params import DIAMETER, SFMParams

__all__ = ["PlanFamily", "PlanError", "load_plan", "register_plan", "read_plan", "plan_from_dict", "read_dxf",
           "PLAN_FORMATS", "LENGTH_UNITS", "MAX_CORNERS", "SLIDING_MODES"]

#: File suffixes :func:`load_plan` reads.
PLAN_FORMATS = (".toml", ".json", ".dxf")
#: Units a length parameter may have, with their size in metres.
LENGTH_UNITS = {"m": 1.0, "agent diameters": DIAMETER}
_ANGLE_UNITS = {"deg": math.pi / 180.0, "rad": 1.0}
#: At most this many corners of the design box are built at load (all of them up to 10 parameters;
#: beyond, the all-low and all-high corners and a fixed pseudo-random sample).
MAX_CORNERS = 1024
#: The leaf modes a plan's door may declare with ``sliding = ...`` (:mod:`evacgym.envs._doors`).
SLIDING_MODES = ("centre", "from_lo", "from_hi")
#: Length of wall beside a jamb that anchors a blocking cluster [m] (the paper scenes' ``2R``).
JAMB_WINDOW = DIAMETER
_TOL = 1e-7
_SIDES = 16

# what each element kind's attributes are, and their kind of unit
_ATTRS = {
    "exits": {"width": "length", "at": "length", "share": "share"},
    "doors": {"width": "length", "at": "length", "share": "share"},
    "obstacles": {"x": "length", "y": "length", "radius": "length"},
    "panels": {"x": "length", "y": "length", "length": "length", "angle": "angle"},
}


class PlanError(ValueError):
    """A bad plan file (a one-line message naming the element)."""


def _fail(msg: str) -> None:
    raise PlanError(msg)


@dataclass(frozen=True)
class PlanFamily(SceneFamily):
    """A scene family read from a plan file.

    Attributes (beyond :class:`SceneFamily`):
        n_agents: the plan's number of agents (the sum of its spawn areas' ``n``, or its ``n_agents``).
        source: the file it was read from (``""`` for a dict).
        plan: the normalised plan (dicts of the file's sections), what the builder reads.
    """

    n_agents: int = 200
    source: str = ""
    plan: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def sliding_openings(self, layout: Layout) -> dict[str, tuple[Segment, tuple[float, float]]]:
        """``{name: (segment, normal)}`` of the sliding inner doors (openings in walls, no
        :class:`~evacgym.sfm.geometry.Door`) of ``layout``, built from this family at
        ``layout.design``; the segment runs from the door's low end along its wall to its high end."""
        values = self.values(layout.design) if self.params else {}
        return _opening_segments(self.plan, values, sliding_inner=True)


# ------------------------------------------------------------------------------------------ reading
def read_plan(path: str | os.PathLike) -> dict:
    """The raw plan of a ``.toml``, ``.json`` or ``.dxf`` file (a dict of its sections)."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in PLAN_FORMATS:
        _fail(f"plan file {path!r}: the suffix must be one of {PLAN_FORMATS}")
    if not os.path.isfile(path):
        _fail(f"plan file {path!r} does not exist")
    if ext == ".dxf":
        return read_dxf(path)
    with open(path, "rb") as fh:
        raw = fh.read()
    try:
        if ext == ".json":
            data = json.loads(raw.decode("utf-8"))
        else:
            try:
                import tomllib
            except ImportError:  # Python 3.10
                import tomli as tomllib  # type: ignore[no-redef]
            data = tomllib.loads(raw.decode("utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        _fail(f"plan file {path!r}: not valid {ext[1:].upper()}: {str(exc).splitlines()[0]}")
    if not isinstance(data, dict):
        _fail(f"plan file {path!r}: the top level must be a table/object")
    if "dxf" in data:  # walls, exits and spawn areas drawn in CAD, the rest in this file
        dxf = os.path.join(os.path.dirname(path), str(data.pop("dxf")))
        drawn = read_dxf(dxf)
        for key in ("walls", "exits", "spawn"):
            data[key] = list(drawn.get(key, [])) + list(data.get(key, []))
    return data


def read_dxf(path: str | os.PathLike) -> dict:
    """Walls, exits and spawn areas of a DXF drawing (the extra ``evacgym[dxf]``, ezdxf).

    Layers: ``WALLS`` (LINE, LWPOLYLINE, POLYLINE: walls; closed polylines are polygons), ``EXITS``
    (LINE: an exit segment on a wall), ``SPAWN`` (closed LWPOLYLINE: a spawn area; agents are shared
    by area, so give ``n_agents`` in a TOML file that names this drawing with ``dxf = "..."``).
    Drawing units are taken as metres."""
    try:
        import ezdxf
    except ImportError:
        _fail("reading DXF needs ezdxf: pip install 'evacgym[dxf]'")
    try:
        doc = ezdxf.readfile(os.fspath(path))
    except (OSError, ezdxf.DXFError) as exc:
        _fail(f"DXF file {os.fspath(path)!r}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")
    walls, exits, spawn = [], [], []
    for e in doc.modelspace():
        layer = e.dxf.layer.upper()
        kind = e.dxftype()
        if kind == "LINE":
            pts = [[e.dxf.start.x, e.dxf.start.y], [e.dxf.end.x, e.dxf.end.y]]
            closed = False
        elif kind in ("LWPOLYLINE", "POLYLINE"):
            pts = ([[p[0], p[1]] for p in e.get_points("xy")] if kind == "LWPOLYLINE"
                   else [[v.dxf.location.x, v.dxf.location.y] for v in e.vertices])
            closed = bool(e.closed)
        else:
            continue
        if layer == "WALLS":
            if closed:
                walls.append({"name": f"dxf_wall_{len(walls)}", "polygon": pts + [pts[0]]})
            else:
                walls.append({"name": f"dxf_wall_{len(walls)}", "polyline": pts})
        elif layer == "EXITS":
            if len(pts) != 2:
                _fail(f"DXF {os.fspath(path)!r}: an exit on layer EXITS must be a LINE, got a {kind} of {len(pts)} points")
            exits.append({"name": f"exit_{len(exits)}", "segment": pts})
        elif layer == "SPAWN":
            if not closed:
                _fail(f"DXF {os.fspath(path)!r}: spawn area {len(spawn)} on layer SPAWN is an open polyline; close it")
            spawn.append({"name": f"spawn_{len(spawn)}", "polygon": pts + [pts[0]]})
    return {"name": os.path.splitext(os.path.basename(os.fspath(path)))[0], "walls": walls, "exits": exits,
            "spawn": spawn}


# ------------------------------------------------------------------------------------------ checks
def _num(where: str, v, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        _fail(f"{where} must be a finite number, got {v!r}")
    if not low <= v <= high:
        _fail(f"{where} must be in [{low:g}, {high:g}], got {v!r}")
    return float(v)


def _points(where: str, pts, min_n: int = 2) -> list[tuple[float, float]]:
    if not isinstance(pts, (list, tuple)) or len(pts) < min_n:
        _fail(f"{where} must be a list of at least {min_n} [x, y] points, got {pts!r}")
    out = []
    for i, p in enumerate(pts):
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            _fail(f"{where}[{i}] must be an [x, y] point, got {p!r}")
        out.append((_num(f"{where}[{i}].x", p[0]), _num(f"{where}[{i}].y", p[1])))
    return out


def _name(where: str, el: Mapping, taken: set) -> str:
    n = el.get("name")
    if not isinstance(n, str) or not n or any(c.isspace() or c == "." for c in n):
        _fail(f"{where}: name must be a non-empty string without spaces or dots, got {n!r}")
    if n in taken:
        _fail(f"{where}: the name {n!r} is used twice")
    taken.add(n)
    return n


def _rings_of_wkt(where: str, text) -> list[tuple[list[tuple[float, float]], bool]]:
    """``(points, closed)`` lines of a WKT LINESTRING, MULTILINESTRING, POLYGON or MULTIPOLYGON."""
    import shapely.wkt
    from shapely.errors import ShapelyError

    if not isinstance(text, str):
        _fail(f"{where}: wkt must be a string, got {text!r}")
    try:
        g = shapely.wkt.loads(text)
    except (ShapelyError, ValueError) as exc:
        msg = str(exc).splitlines()[0]
        if "closed" in msg:
            _fail(f"{where}: open polygon in WKT (first point != last point); close the ring")
        _fail(f"{where}: bad WKT: {msg}")
    out = []
    for part in getattr(g, "geoms", [g]):
        if part.geom_type == "LineString":
            out.append(([tuple(map(float, c)) for c in part.coords], False))
        elif part.geom_type == "Polygon":
            for ring in [part.exterior, *part.interiors]:
                out.append(([tuple(map(float, c)) for c in ring.coords], True))
        else:
            _fail(f"{where}: WKT must be a (multi)linestring or (multi)polygon, got {part.geom_type}")
    return out


def _closed(where: str, pts: list) -> list:
    if len(pts) < 4:
        _fail(f"{where}: a polygon needs at least 3 corners and the first point repeated at the end, got {len(pts)} points")
    if pts[0] != pts[-1]:
        _fail(f"{where}: open polygon: first point {pts[0]} != last point {pts[-1]}; repeat the first point at the "
              "end (or use 'polyline' for an open wall)")
    return pts


def _area_shape(where: str, el: Mapping) -> tuple[str, list[tuple[float, float]]]:
    """``("rect" | "polygon", ring)`` of a spawn area or region (ring closed)."""
    keys = [k for k in ("rect", "polygon", "wkt") if k in el]
    if len(keys) != 1:
        _fail(f"{where}: give exactly one of 'rect' [xmin, ymin, xmax, ymax], 'polygon' or 'wkt', got {keys}")
    k = keys[0]
    if k == "rect":
        r = el["rect"]
        if not isinstance(r, (list, tuple)) or len(r) != 4:
            _fail(f"{where}: rect must be [xmin, ymin, xmax, ymax], got {r!r}")
        x0, y0, x1, y1 = (_num(f"{where}.rect[{i}]", v) for i, v in enumerate(r))
        if not (x1 > x0 and y1 > y0):
            _fail(f"{where}: rect must have xmax > xmin and ymax > ymin, got {list(r)}")
        return "rect", [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]
    if k == "polygon":
        return "polygon", _closed(where, _points(f"{where}.polygon", el["polygon"], 4))
    rings = _rings_of_wkt(where, el["wkt"])
    if len(rings) != 1 or not rings[0][1]:
        _fail(f"{where}: wkt must be one POLYGON without holes")
    return "polygon", rings[0][0]


# ------------------------------------------------------------------------------------------ the plan
def plan_from_dict(data: Mapping, source: str = "", *, check_corners: bool = True) -> PlanFamily:
    """The family of a plan given as a dict (the parsed file); checks it (see :func:`load_plan`)."""
    if not isinstance(data, Mapping):
        _fail("a plan must be a table/object")
    known = {"name", "description", "n_agents", "routing", "walls", "exits", "doors", "obstacles", "panels", "spawn",
             "regions", "params", "budget", "density_region", "unit"}
    extra = set(data) - known
    if extra:
        _fail(f"plan: unknown key(s) {sorted(extra)}; the keys are {sorted(known)}")
    if data.get("unit", "m") != "m":
        _fail(f"plan: unit must be 'm' (coordinates in metres), got {data.get('unit')!r}")
    name = data.get("name")
    if not isinstance(name, str) or not name or any(c.isspace() for c in name):
        _fail(f"plan: name must be a non-empty string without spaces, got {name!r}")
    plan: dict[str, Any] = {"name": name, "description": str(data.get("description", f"floor plan {name}"))}
    taken: set[str] = set()

    def section(key: str) -> list:
        v = data.get(key, [])
        if not isinstance(v, list) or not all(isinstance(e, Mapping) for e in v):
            _fail(f"plan: {key!r} must be a list of tables ([[{key}]] in TOML)")
        return v

    # walls: each element one polyline (a WKT with several rings makes several)
    walls = []
    for i, el in enumerate(section("walls")):
        where = f"walls[{i}]"
        n = _name(where, el, taken)
        where = f"walls[{i}] {n!r}"
        group = el.get("group", "room")
        if group not in WALL_GROUPS:
            _fail(f"{where}: group must be one of {WALL_GROUPS}, got {group!r}")
        keys = [k for k in ("polyline", "polygon", "wkt") if k in el]
        if len(keys) != 1:
            _fail(f"{where}: give exactly one of 'polyline', 'polygon' or 'wkt', got {keys}")
        if keys[0] == "polyline":
            rings = [(_points(f"{where}.polyline", el["polyline"]), False)]
        elif keys[0] == "polygon":
            rings = [(_closed(where, _points(f"{where}.polygon", el["polygon"], 4)), True)]
        else:
            rings = _rings_of_wkt(where, el["wkt"])
        for r, (pts, closed) in enumerate(rings):
            for k in range(len(pts) - 1):
                if pts[k] == pts[k + 1]:
                    _fail(f"{where}: points {k} and {k + 1} coincide at {pts[k]}")
            label = n if len(rings) == 1 else f"{n}#{r}"
            walls.append({"name": label, "points": pts, "closed": closed, "group": group, "where": where})
    if not walls:
        _fail("plan: no walls")
    plan["walls"] = walls
    plan["_interior"] = _interior(walls)

    # openings: exits and inner doors
    for key in ("exits", "doors"):
        out = []
        for i, el in enumerate(section(key)):
            n = _name(f"{key}[{i}]", el, taken)
            where = f"{key}[{i}] {n!r}"
            out.append(_opening(where, el, walls, plan["_interior"], exit_=key == "exits"))
        plan[key] = out
    if not plan["exits"]:
        _fail("plan: no exits")

    obstacles = []
    for i, el in enumerate(section("obstacles")):
        n = _name(f"obstacles[{i}]", el, taken)
        where = f"obstacles[{i}] {n!r}"
        c = _points(f"{where}.centre", [el.get("centre")], 1)[0] if "centre" in el else _fail(f"{where}: centre [x, y] is required")
        obstacles.append({"name": n, "where": where, "x": c[0], "y": c[1],
                          "radius": _num(f"{where}.radius", el.get("radius"), 1e-3),
                          "sides": int(_num(f"{where}.sides", el.get("sides", _SIDES), 6, 256))})
    plan["obstacles"] = obstacles
    panels = []
    for i, el in enumerate(section("panels")):
        n = _name(f"panels[{i}]", el, taken)
        where = f"panels[{i}] {n!r}"
        c = _points(f"{where}.centre", [el.get("centre")], 1)[0] if "centre" in el else _fail(f"{where}: centre [x, y] is required")
        panels.append({"name": n, "where": where, "x": c[0], "y": c[1],
                       "length": _num(f"{where}.length", el.get("length"), 1e-3),
                       "angle": _num(f"{where}.angle", el.get("angle", 90.0)) * math.pi / 180.0})
    plan["panels"] = panels

    # spawn areas and regions
    spawn = []
    for i, el in enumerate(section("spawn")):
        n = _name(f"spawn[{i}]", el, taken)
        where = f"spawn[{i}] {n!r}"
        kind, ring = _area_shape(where, el)
        if "n" in el and "density" in el:
            _fail(f"{where}: give 'n' or 'density', not both")
        cnt = None
        if "n" in el:
            if isinstance(el["n"], bool) or not isinstance(el["n"], int) or el["n"] < 0:
                _fail(f"{where}: n must be a whole number of agents >= 0, got {el['n']!r}")
            cnt = el["n"]
        dens = _num(f"{where}.density", el["density"], 0.0, 6.0) if "density" in el else None
        spawn.append({"name": n, "where": where, "kind": kind, "ring": ring, "n": cnt, "density": dens})
    if not spawn:
        _fail("plan: no spawn areas")
    plan["spawn"] = spawn
    regions = {}
    for i, el in enumerate(section("regions")):
        n = _name(f"regions[{i}]", el, taken)
        kind, ring = _area_shape(f"regions[{i}] {n!r}", el)
        if kind != "rect":
            _fail(f"regions[{i}] {n!r}: a measurement region must be a rect [xmin, ymin, xmax, ymax]")
        regions[n] = Region(ring[0][0], ring[2][0], ring[0][1], ring[2][1])
    plan["regions"] = regions
    dr = data.get("density_region")
    if dr is not None and dr not in regions:
        _fail(f"plan: density_region {dr!r} is not one of the regions {sorted(regions)}")

    plan["n_agents"] = _n_agents(data, spawn)
    plan["budget"] = _budget(data.get("budget"), plan)
    params = _params(data.get("params", []), plan)
    plan["params"] = params
    _check_spawn_inside(plan)

    routing = data.get("routing", "field")
    kinds = tuple(dict.fromkeys(["exit"] * any(e["blocking"] for e in plan["exits"])
                                + ["door"] * any(d["blocking"] for d in plan["doors"]))) or ("exit",)
    slide = {o["name"]: o["sliding"] for k in ("exits", "doors") for o in plan[k] if o["sliding"] is not None}
    fam = PlanFamily(
        name=name, params=tuple(p["param"] for p in params), builder=_Builder(plan),
        description=plan["description"], blocking_kinds=kinds, density_region=dr, routing=routing,
        sliding_doors=tuple(slide), sliding_modes=slide,
        n_agents=plan["n_agents"], source=source, plan=plan)
    lay = fam.build()
    _check_capacity(plan, lay)
    if check_corners:
        _check_corners(fam)
    return fam


def load_plan(path: str | os.PathLike, *, check_corners: bool = True) -> PlanFamily:
    """Read and check a plan file (``.toml``, ``.json``, ``.dxf``) and return its scene family.

    Checked (``PlanError``, a ``ValueError``, with one line naming the element): open polygons, exits
    and doors not on a wall or running past a wall's corner, overlapping openings, spawn areas outside
    the walls or crossed by a wall, obstacle or panel, more agents than a spawn area holds
    (:func:`evacgym.sfm.initial.max_agents`), parameters whose targets do not exist, and every corner
    of the design box (up to :data:`MAX_CORNERS`, about 2 ms each) builds without walls crossing
    (``check_corners=False`` skips that, for a plan already checked)."""
    return plan_from_dict(read_plan(path), source=os.fspath(path), check_corners=check_corners)


def register_plan(path: str | os.PathLike, *, override: bool = False, check_corners: bool = True) -> PlanFamily:
    """:func:`load_plan` and register the family under the plan's ``name``."""
    fam = load_plan(path, check_corners=check_corners)
    register_family(fam, override=override)
    return fam


# ------------------------------------------------------------------------------------------ geometry
def _edges(wall: Mapping) -> list[tuple[float, tuple[float, float], tuple[float, float]]]:
    """``(s0, p0, p1)`` of each edge of a wall polyline (``s0`` its arc length at ``p0``) [m]."""
    pts, s, out = wall["points"], 0.0, []
    for k in range(len(pts) - 1):
        out.append((s, pts[k], pts[k + 1]))
        s += math.dist(pts[k], pts[k + 1])
    return out


def _interior(walls: list):
    """The building's inside: the union of the faces the walls enclose (shapely)."""
    from shapely.geometry import LineString
    from shapely.ops import polygonize, unary_union

    lines = unary_union([LineString(w["points"]) for w in walls])
    faces = list(polygonize(lines))
    return unary_union(faces) if faces else None


def _locate(where: str, seg: list, walls: list) -> tuple[int, float, float]:
    """``(wall index, at, width)`` of a segment lying on a wall edge."""
    (ax, ay), (bx, by) = seg
    best = (math.inf, None)
    for wi, w in enumerate(walls):
        for s0, p0, p1 in _edges(w):
            ex, ey = p1[0] - p0[0], p1[1] - p0[1]
            length = math.hypot(ex, ey)
            ux, uy = ex / length, ey / length
            off = max(abs((ax - p0[0]) * uy - (ay - p0[1]) * ux), abs((bx - p0[0]) * uy - (by - p0[1]) * ux))
            ta, tb = (ax - p0[0]) * ux + (ay - p0[1]) * uy, (bx - p0[0]) * ux + (by - p0[1]) * uy
            lo, hi = min(ta, tb), max(ta, tb)
            miss = max(off, -lo, hi - length, 0.0)
            if miss <= _TOL * max(1.0, length):
                return wi, s0 + 0.5 * (lo + hi), hi - lo
            if miss < best[0]:
                best = (miss, w["name"])
    _fail(f"{where}: segment {[list(p) for p in seg]} does not lie on a wall (nearest wall {best[1]!r}, "
          f"{best[0]:.3g} m off); an opening must lie on one straight piece of a wall")


def _outward(interior, p: tuple[float, float], n: tuple[float, float]) -> int:
    """+1 when ``p + ε n`` is outside the building and ``p − ε n`` inside, −1 for the reverse, 0 otherwise."""
    from shapely.geometry import Point

    if interior is None:
        return 0
    eps = 1e-3
    fwd = interior.contains(Point(p[0] + eps * n[0], p[1] + eps * n[1]))
    back = interior.contains(Point(p[0] - eps * n[0], p[1] - eps * n[1]))
    return 0 if fwd == back else (1 if back else -1)


def _opening(where: str, el: Mapping, walls: list, interior, exit_: bool) -> dict:
    keys = set(el) - {"name"}
    allowed = {"segment", "wall", "at", "width", "normal", "blocking", "sliding"}
    if keys - allowed:
        _fail(f"{where}: unknown key(s) {sorted(keys - allowed)}; the keys are {sorted(allowed)}")
    sliding = el.get("sliding")
    if sliding is not None and sliding not in SLIDING_MODES:
        _fail(f"{where}: sliding must be one of {list(SLIDING_MODES)} (the leaf mode), got {sliding!r}")
    names = [w["name"] for w in walls]
    if "segment" in el:
        if "at" in el or "width" in el:
            _fail(f"{where}: give 'segment' or 'wall' + 'at' + 'width', not both")
        seg = _points(f"{where}.segment", el["segment"], 2)
        if len(seg) != 2 or seg[0] == seg[1]:
            _fail(f"{where}: segment must be two distinct points, got {el['segment']!r}")
        wi, at, width = _locate(where, seg, walls)
        if "wall" in el and el["wall"] != walls[wi]["name"]:
            _fail(f"{where}: the segment lies on wall {walls[wi]['name']!r}, not on {el['wall']!r}")
    else:
        if el.get("wall") not in names:
            _fail(f"{where}: wall must be one of the walls {names}, got {el.get('wall')!r}")
        wi = names.index(el["wall"])
        at = _num(f"{where}.at", el.get("at"))
        width = _num(f"{where}.width", el.get("width"), 1e-3)
    normal = None
    if "normal" in el:
        nx, ny = _points(f"{where}.normal", [el["normal"]], 1)[0]
        ln = math.hypot(nx, ny)
        if ln == 0:
            _fail(f"{where}: normal must not be [0, 0]")
        normal = (nx / ln, ny / ln)
    blocking = el.get("blocking", exit_)
    if not isinstance(blocking, bool):
        _fail(f"{where}: blocking must be true or false, got {blocking!r}")
    if blocking and not exit_ and normal is None:
        _fail(f"{where}: a blocking site at an inner door needs its 'normal' (the direction agents pass it)")
    if sliding is not None and not exit_ and normal is None:
        _fail(f"{where}: a sliding inner door needs its 'normal' (the direction agents pass it)")
    op = {"name": el["name"], "where": where, "wall": wi, "at": at, "width": width, "normal": normal,
          "blocking": blocking, "exit": exit_, "sliding": sliding}
    _place(op, walls, interior)  # fails here when the file's own position is off the wall
    return op


def _place(op: Mapping, walls: list, interior) -> tuple[int, float, float, tuple[float, float], tuple[float, float]]:
    """``(edge index, lo, hi, unit vector, normal)`` of an opening at its current ``at``/``width``."""
    w = walls[op["wall"]]
    lo, hi = op["at"] - 0.5 * op["width"], op["at"] + 0.5 * op["width"]
    for k, (s0, p0, p1) in enumerate(_edges(w)):
        length = math.dist(p0, p1)
        if s0 - _TOL <= lo and hi <= s0 + length + _TOL:
            ux, uy = (p1[0] - p0[0]) / length, (p1[1] - p0[1]) / length
            n = op["normal"]
            if op["exit"]:
                mid = (p0[0] + (op["at"] - s0) * ux, p0[1] + (op["at"] - s0) * uy)
                side = _outward(interior, mid, (uy, -ux))
                if n is None:
                    if side == 0:
                        _fail(f"{op['where']}: cannot tell which side of wall {w['name']!r} is outside the building "
                              "(both or neither side is enclosed by walls); give the exit's 'normal'")
                    n = (side * uy + 0.0, -side * ux + 0.0)
                elif abs(n[0] * ux + n[1] * uy) > 1e-6:
                    _fail(f"{op['where']}: normal {list(n)} is not perpendicular to wall {w['name']!r} there")
            return k, lo - s0, hi - s0, (ux, uy), n
    total = _edges(w)[-1][0] + math.dist(*w["points"][-2:])
    _fail(f"{op['where']}: the opening [{lo:.4g}, {hi:.4g}] m along wall {w['name']!r} does not fit on one straight "
          f"piece of it (the wall is {total:.4g} m long; corners at "
          f"{[round(e[0], 4) for e in _edges(w)[1:]]} m)")


def _n_agents(data: Mapping, spawn: list) -> int:
    counts = [s["n"] for s in spawn]
    total = data.get("n_agents")
    if total is not None:
        if isinstance(total, bool) or not isinstance(total, int) or total < 1:
            _fail(f"plan: n_agents must be a whole number >= 1, got {total!r}")
    if all(c is not None for c in counts):
        if total is not None and total != sum(counts):
            _fail(f"plan: n_agents {total} differs from the sum {sum(counts)} of the spawn areas' n")
        if sum(counts) < 1:
            _fail("plan: the spawn areas hold no agents (every n is 0)")
        return sum(counts)
    if total is None:
        from shapely.geometry import Polygon

        dens = [s["density"] * Polygon(s["ring"]).area if s["density"] is not None else None for s in spawn]
        if any(c is None and d is None for c, d in zip(counts, dens)):
            _fail("plan: give n_agents, or 'n' or 'density' for every spawn area")
        total = int(round(sum(c if c is not None else d for c, d in zip(counts, dens))))
        if total < 1:
            _fail("plan: the spawn areas hold no agents")
    return total


def _weights(plan: Mapping) -> list[float]:
    from shapely.geometry import Polygon

    out = []
    for s in plan["spawn"]:
        area = Polygon(s["ring"]).area
        out.append(float(s["n"]) if s["n"] is not None else (s["density"] * area if s["density"] is not None else area))
    return out


def _budget(b, plan: Mapping) -> dict | None:
    if b is None:
        return None
    if not isinstance(b, Mapping):
        _fail("budget must be a table with total, min_width and elements")
    extra = set(b) - {"total", "min_width", "elements"}
    if extra:
        _fail(f"budget: unknown key(s) {sorted(extra)}; the keys are ['elements', 'min_width', 'total']")
    els = b.get("elements")
    names = {f"{k}.{o['name']}": o for k in ("exits", "doors") for o in plan[k]}
    if not isinstance(els, list) or len(els) < 2 or len(set(els)) != len(els):
        _fail(f"budget.elements must list at least two distinct openings ('exits.NAME' or 'doors.NAME'), got {els!r}")
    for e in els:
        if e not in names:
            _fail(f"budget.elements: {e!r} is not an opening of the plan; they are {sorted(names)}")
    total = _num("budget.total", b.get("total"), 1e-3)
    mw = _num("budget.min_width", b.get("min_width", DIAMETER * 2), 0.0)
    if len(els) * mw >= total:
        _fail(f"budget: {len(els)} openings of min_width {mw:g} m leave nothing of total {total:g} m to share")
    return {"total": total, "min_width": mw, "elements": list(els)}


def _params(items, plan: Mapping) -> list[dict]:
    if not isinstance(items, list):
        _fail("plan: 'params' must be a list of tables ([[params]] in TOML)")
    elements = {f"{k}.{e['name']}": (k, e) for k in _ATTRS for e in plan.get(k, [])}
    out, seen_targets = [], set()
    budget = plan["budget"]
    for i, el in enumerate(items):
        if not isinstance(el, Mapping):
            _fail(f"params[{i}] must be a table")
        pname = el.get("name")
        where = f"params[{i}] {pname!r}"
        extra = set(el) - {"name", "target", "unit", "low", "high", "default", "doc", "step"}
        if extra:
            _fail(f"{where}: unknown key(s) {sorted(extra)}")
        tgt = el.get("target")
        if not isinstance(tgt, str) or tgt.count(".") != 2:
            _fail(f"{where}: target must be 'KIND.NAME.ATTRIBUTE' (e.g. 'exits.east.width'), got {tgt!r}")
        kind, ename, attr = tgt.split(".")
        if f"{kind}.{ename}" not in elements:
            _fail(f"{where}: target {tgt!r}: no element {kind}.{ename}; the elements are {sorted(elements)}")
        if attr not in _ATTRS[kind]:
            _fail(f"{where}: target {tgt!r}: {kind} have the attributes {sorted(_ATTRS[kind])}, not {attr!r}")
        if tgt in seen_targets:
            _fail(f"{where}: target {tgt!r} is set by two parameters")
        seen_targets.add(tgt)
        in_budget = budget is not None and f"{kind}.{ename}" in budget["elements"]
        if attr == "width" and in_budget:
            _fail(f"{where}: {kind}.{ename} shares the width budget; its parameter is 'share', not 'width'")
        if attr == "share" and not in_budget:
            _fail(f"{where}: {kind}.{ename} is not in budget.elements; only budget openings have a 'share'")
        dim = _ATTRS[kind][attr]
        unit = el.get("unit", {"length": "m", "angle": "deg", "share": "1"}[dim])
        allowed = {"length": LENGTH_UNITS, "angle": _ANGLE_UNITS, "share": {"1": 1.0}}[dim]
        if unit not in allowed:
            _fail(f"{where}: unit of a {dim} must be one of {sorted(allowed)}, got {unit!r}")
        low = _num(f"{where}.low", el.get("low"))
        high = _num(f"{where}.high", el.get("high"))
        if attr in ("width", "radius", "length", "share") and low <= 0:
            _fail(f"{where}: low must be > 0 for a {attr}, got {low!r}")
        default = el.get("default")
        if default is None:
            default = _current(elements[f"{kind}.{ename}"][1], attr, budget, f"{kind}.{ename}") / allowed[unit]
        try:
            param = Param(pname if isinstance(pname, str) else "", unit, low, high, float(_num(f"{where}.default", default)),
                          step=el.get("step"), doc=str(el.get("doc", f"{tgt} [{unit}]")))
        except ValueError as exc:
            _fail(f"{where}: {exc}")
        out.append({"param": param, "kind": kind, "element": ename, "attr": attr, "scale": allowed[unit]})
    if len({p["param"].name for p in out}) != len(out):
        _fail("params: two parameters have the same name")
    return out


def _current(el: Mapping, attr: str, budget, key: str) -> float:
    if attr == "share":
        return 1.0
    if attr == "angle":
        return el["angle"]
    return el[attr]


# ------------------------------------------------------------------------------------------ building
class _Builder:
    """``builder(**values) -> Layout`` of a plan (a class so the family pickles with its plan)."""

    def __init__(self, plan: dict) -> None:
        self.plan = plan

    def __call__(self, **values: float) -> Layout:
        return _build(self.plan, values)


def _elements(plan: Mapping, values: Mapping[str, float]) -> dict:
    """The plan's elements with the design ``values`` applied (widths from the budget)."""
    els = {k: {e["name"]: dict(e) for e in plan.get(k, [])} for k in _ATTRS}
    shares: dict[str, float] = {}
    for p in plan["params"]:
        v = float(values[p["param"].name]) * p["scale"]
        if p["attr"] == "share":
            shares[f"{p['kind']}.{p['element']}"] = v
        else:
            els[p["kind"]][p["element"]][p["attr"]] = v
    b = plan["budget"]
    if b is not None:
        sh = [shares.get(e, 1.0) for e in b["elements"]]
        rest = b["total"] - len(sh) * b["min_width"]
        for e, s in zip(b["elements"], sh):
            kind, n = e.split(".")
            els[kind][n]["width"] = b["min_width"] + rest * s / sum(sh)
    return els


def _opening_segments(plan: Mapping, values: Mapping[str, float], *, sliding_inner: bool = False) -> dict:
    """``{name: (segment, normal)}`` of the openings at ``values`` (``sliding_inner``: only the inner
    doors that declare ``sliding``)."""
    els = _elements(plan, values)
    walls, interior = plan["walls"], plan["_interior"]
    out = {}
    for kind in ("exits", "doors"):
        for op in els[kind].values():
            if sliding_inner and (op["exit"] or op.get("sliding") is None):
                continue
            k, lo, hi, (ux, uy), n = _place(op, walls, interior)
            s0, p0, p1 = _edges(walls[op["wall"]])[k]
            out[op["name"]] = (Segment(p0[0] + lo * ux, p0[1] + lo * uy, p0[0] + hi * ux, p0[1] + hi * uy), n)
    return out


def _build(plan: Mapping, values: Mapping[str, float]) -> Layout:
    els = _elements(plan, values)
    walls, interior = plan["walls"], plan["_interior"]

    # openings: where they sit, no two overlapping
    cuts: dict[tuple[int, int], list[tuple[float, float, str]]] = {}
    placed = []
    for kind in ("exits", "doors"):
        for op in els[kind].values():
            k, lo, hi, u, n = _place(op, walls, interior)
            key = (op["wall"], k)
            for lo2, hi2, other in cuts.get(key, []):
                if lo < hi2 - _TOL and lo2 < hi - _TOL:
                    _fail(f"{op['where']} overlaps {other} on wall {walls[op['wall']]['name']!r} "
                          f"([{lo:.4g}, {hi:.4g}] and [{lo2:.4g}, {hi2:.4g}] m along its piece {k})")
            cuts.setdefault(key, []).append((lo, hi, op["where"]))
            placed.append((op, k, lo, hi, u, n))
    segs: list[Segment] = []
    owner: list[str] = []
    for wi, w in enumerate(walls):
        for k, (s0, p0, p1) in enumerate(_edges(w)):
            length = math.dist(p0, p1)
            ux, uy = (p1[0] - p0[0]) / length, (p1[1] - p0[1]) / length
            t = 0.0
            for lo, hi, _ in sorted(cuts.get((wi, k), [])):
                if lo > t + _TOL:
                    segs.append(Segment(p0[0] + t * ux, p0[1] + t * uy, p0[0] + lo * ux, p0[1] + lo * uy, w["group"]))
                    owner.append(w["where"])
                t = max(t, hi)
            if t < length - _TOL:
                segs.append(Segment(p0[0] + t * ux, p0[1] + t * uy, p1[0], p1[1], w["group"]))
                owner.append(w["where"])
    n_fixed = len(segs)
    for ob in els["obstacles"].values():
        rc = ob["radius"] / math.cos(math.pi / ob["sides"])  # the polygon circumscribes the circle
        m = ob["sides"]
        pts = [(ob["x"] + rc * math.cos(2 * math.pi * (j + 0.5) / m), ob["y"] + rc * math.sin(2 * math.pi * (j + 0.5) / m))
               for j in range(m)]
        for j in range(m):
            segs.append(Segment(*pts[j], *pts[(j + 1) % m], "room"))
            owner.append(ob["where"])
    for pa in els["panels"].values():
        dx, dy = 0.5 * pa["length"] * math.cos(pa["angle"]), 0.5 * pa["length"] * math.sin(pa["angle"])
        segs.append(Segment(pa["x"] - dx, pa["y"] - dy, pa["x"] + dx, pa["y"] + dy, "panel"))
        owner.append(pa["where"])
    _check_crossings(segs, owner, n_fixed, interior)

    doors, sites = [], []
    for op, k, lo, hi, (ux, uy), n in placed:
        s0, p0, p1 = _edges(walls[op["wall"]])[k]
        a = (p0[0] + lo * ux, p0[1] + lo * uy)
        c = (p0[0] + hi * ux, p0[1] + hi * uy)
        seg = Segment(*a, *c)
        if op["exit"]:
            doors.append(Door(seg, stage=0, role="exit", normal=n, name=op["name"]))
        if op["blocking"]:
            length = math.dist(p0, p1)
            wa = max(0.0, lo - JAMB_WINDOW)
            wb = min(length, hi + JAMB_WINDOW)
            sites.append(BlockingSite(
                name=op["name"], kind="exit" if op["exit"] else "door", line=seg, normal=n,
                side_a=(Segment(p0[0] + wa * ux, p0[1] + wa * uy, *a),) if lo > 0 else (),
                side_b=(Segment(*c, p0[0] + wb * ux, p0[1] + wb * uy),) if hi < length else ()))
    spawn = _spawn(plan)
    _check_spawn_clear(plan, segs, owner)
    exits = [d for d in doors]
    return Layout(name=plan["name"], walls=tuple(segs), doors=tuple(exits), spawn=spawn, regions=dict(plan["regions"]),
                  blocking_sites=tuple(sites), exit_width=float(sum(d.width for d in exits)))


def _spawn(plan: Mapping) -> Region:
    parts = []
    for s in plan["spawn"]:
        ring = s["ring"]
        if s["kind"] == "rect":
            parts.append(Region(ring[0][0], ring[2][0], ring[0][1], ring[2][1]))
        else:
            parts.append(PolygonArea.of(ring))
    if len(parts) == 1:
        return parts[0]
    return SpawnAreas.of(parts, _weights(plan))


def _seg_cross(a: Segment, b: Segment) -> bool:
    """Whether two segments meet (touching counts)."""
    if (max(a.x0, a.x1) < min(b.x0, b.x1) - 1e-9 or max(b.x0, b.x1) < min(a.x0, a.x1) - 1e-9
            or max(a.y0, a.y1) < min(b.y0, b.y1) - 1e-9 or max(b.y0, b.y1) < min(a.y0, a.y1) - 1e-9):
        return False

    def orient(px, py, qx, qy, rx, ry):
        return (qx - px) * (ry - py) - (qy - py) * (rx - px)

    d1 = orient(a.x0, a.y0, a.x1, a.y1, b.x0, b.y0)
    d2 = orient(a.x0, a.y0, a.x1, a.y1, b.x1, b.y1)
    d3 = orient(b.x0, b.y0, b.x1, b.y1, a.x0, a.y0)
    d4 = orient(b.x0, b.y0, b.x1, b.y1, a.x1, a.y1)
    eps = 1e-12
    if ((d1 > eps and d2 < -eps) or (d1 < -eps and d2 > eps)) and ((d3 > eps and d4 < -eps) or (d3 < -eps and d4 > eps)):
        return True
    from shapely.geometry import LineString

    return bool(LineString([(a.x0, a.y0), (a.x1, a.y1)]).distance(LineString([(b.x0, b.y0), (b.x1, b.y1)])) < 1e-9)


def _check_crossings(segs: list, owner: list, n_fixed: int, interior) -> None:
    """Moving elements (obstacles, panels) touch no wall nor each other and stay inside the building."""
    from shapely.geometry import LineString

    movers = range(n_fixed, len(segs))
    for i in movers:
        for j in range(i):
            if owner[j] == owner[i]:
                continue
            if _seg_cross(segs[i], segs[j]):
                _fail(f"{owner[i]} crosses {owner[j]} (walls may not cross: move it or narrow its parameter bounds)")
    for i in movers:
        s = segs[i]
        if interior is not None and not interior.buffer(1e-9).covers(LineString([(s.x0, s.y0), (s.x1, s.y1)])):
            _fail(f"{owner[i]} lies (partly) outside the building's walls")


def _spawn_shapes(plan: Mapping):
    from shapely.geometry import Polygon

    return [(s, Polygon(s["ring"])) for s in plan["spawn"]]


def _check_spawn_inside(plan: Mapping) -> None:
    interior = plan["_interior"]
    shapes = _spawn_shapes(plan)
    for s, poly in shapes:
        if not poly.is_valid:
            _fail(f"{s['where']}: the polygon crosses itself")
        if interior is None or not interior.buffer(1e-9).covers(poly):
            _fail(f"{s['where']}: the spawn area lies (partly) outside the walls (the walls must enclose it)")
    for (a, pa), (b, pb) in itertools.combinations(shapes, 2):
        if pa.intersection(pb).area > 1e-9:
            _fail(f"{b['where']} overlaps {a['where']}")


def _check_spawn_clear(plan: Mapping, segs: list, owner: list) -> None:
    from shapely.geometry import LineString

    for s, poly in _spawn_shapes(plan):
        inner = poly.buffer(-1e-7)
        for seg, who in zip(segs, owner):
            if inner.intersects(LineString([(seg.x0, seg.y0), (seg.x1, seg.y1)])):
                _fail(f"{s['where']}: {who} crosses the spawn area (agents must start clear of walls)")


def _check_capacity(plan: Mapping, lay: Layout) -> None:
    radius = SFMParams.paper().radius
    parts = lay.spawns
    n = plan["n_agents"]
    counts = split_agents(n, _weights(plan)) if len(parts) > 1 else [n]
    for s, part, c in zip(plan["spawn"], parts, counts):
        cap = max_agents(part, radius)
        if c > cap:
            _fail(f"{s['where']}: {c} agents is more than the {cap} its {part.area:.4g} m² hold at random "
                  f"(coverage <= {MAX_COVERAGE}, agent radius {radius} m)")


def _corners(fam: SceneFamily) -> list[dict[str, float]]:
    lo, hi = fam.box()
    k = len(lo)
    names = fam.param_names
    if 2 ** k <= MAX_CORNERS:
        combos = itertools.product((0, 1), repeat=k)
    else:
        rng = np.random.default_rng(0)
        combos = [(0,) * k, (1,) * k] + [tuple(rng.integers(0, 2, k)) for _ in range(MAX_CORNERS - 2)]
    return [{n: float(hi[i] if b else lo[i]) for i, (n, b) in enumerate(zip(names, c))} for c in combos]


def _check_corners(fam: SceneFamily) -> None:
    """Every corner of the design box builds (no crossing walls, openings on their walls, spawn clear)."""
    if not fam.params:
        return
    for corner in _corners(fam):
        try:
            fam.build(corner)
        except ValueError as exc:
            where = ", ".join(f"{k}={v:g}" for k, v in corner.items())
            _fail(f"plan {fam.name!r}: at the design-box corner ({where}): {str(exc).splitlines()[0]}")
