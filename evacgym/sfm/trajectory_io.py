"""Trajectories in JuPedSim's SQLite format, which PedPy loads with its geometry.

:func:`record_trajectory` steps a :class:`~evacgym.sfm.simulate.Simulation` and keeps every active
agent at ``fps`` frames per second — including agents that have crossed the exit line but are not
yet removed (``removal_distance`` past it), so analysis tools see each crossing. The stepping is
chunked at frame boundaries only, so the trajectory is the one :func:`~evacgym.sfm.simulate` computes
for the same seed (:attr:`RecordedTrajectory.t_evac` equals its ``t_evac``).

:func:`write_jupedsim_sqlite` writes database version 2 of JuPedSim's trajectory format, the
newest that PedPy (>= 1.1) reads:

* ``trajectory_data(frame, id, pos_x, pos_y, ori_x, ori_y)`` [m]; the orientation is the unit
  velocity (``(1, 0)`` at rest); ``id`` is the engine's agent id (0-based);
* ``metadata(key, value)``: ``version = 2``, ``fps``, ``xmin``/``xmax``/``ymin``/``ymax``, plus
  ``evacgym_*`` keys (scenario, seed, dt, engine version, exit line);
* ``geometry(hash, wkt)`` with the walkable area as a WKT polygon, ``frame_data(frame, geometry_hash)``;
* ``evacgym_agents(id, t_evac)``: the engine's crossing time of each agent (NULL if it did not leave).

The walkable area (:func:`walkable_area_wkt`) is the floor of room + vestibule, with each zero-thickness
wall replaced by a thin strip (``wall_thickness``, default 2 cm, centred on the wall line): a wall piece
that touches the outer shell becomes a notch in the outer ring, a free-standing one (the 2-doors
middle panel) a hole. Outside the exit an *apron* (``removal_distance`` + 1 m deep) holds the agents
that have just left, so every recorded point lies in the walkable area. Only layouts whose inner walls
are vertical segments between an axis-aligned outer shell are supported (all paper layouts).

This module uses only the standard library and the engine's layout (no PedPy import).
"""

from __future__ import annotations

import json
import math
import os
import sqlite3
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .geometry import Layout

__all__ = ["RecordedTrajectory", "record_trajectory", "walkable_area_wkt", "write_jupedsim_sqlite",
           "exit_line", "JUPEDSIM_DB_VERSION"]

#: Version of JuPedSim's SQLite trajectory schema written here (PedPy 1.x reads 1 and 2).
JUPEDSIM_DB_VERSION = 2

_EPS = 1e-9


@dataclass
class RecordedTrajectory:
    """Frames of a run in long format (one row per frame and active agent)."""

    frame: np.ndarray
    id: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    fps: float
    t_evac: np.ndarray
    n_target: int
    layout: Layout
    removal_distance: float
    meta: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.frame.max()) + 1 if len(self.frame) else 0


def exit_line(layout: Layout) -> tuple[tuple[float, float], tuple[float, float]]:
    """End points of the (first) exit door line [m]."""
    s = layout.exits[0].segment
    return (s.x0, s.y0), (s.x1, s.y1)


def record_trajectory(
    scene: Any,
    *,
    seed: int | None = 0,
    fps: float = 10.0,
    dt: float | None = None,
    time_limit: float = 300.0,
    evac_fraction: float = 0.9,
    params: Any = None,
    numerics: Any = None,
    **sim_options: Any,
) -> RecordedTrajectory:
    """Run one evacuation and keep all active agents every ``1/fps`` s until ``evac_fraction`` left
    (and one frame more). ``t_evac`` is recorded by the engine when each centre crosses the exit line.

    Args:
        scene: a :class:`~evacgym.sfm.simulate.Scenario` or a :class:`Layout`.
        fps: frames per second; ``1 / fps`` must be a multiple of ``dt``.
        dt: step [s] (default: :func:`~evacgym.sfm.simulate`'s default); the same as ``numerics.dt``.
        numerics: the numerical choices (:class:`~evacgym.sfm.numerics.Numerics` or a dict of its
            fields); the historical keywords (``integrator=``, ...) in ``sim_options`` and ``dt``
            are folded into it, a contradiction is a ``ValueError``.
        sim_options: further :class:`~evacgym.sfm.simulate.Simulation` arguments (``routing``, ...).
    """
    from .numerics import NUMERICS_FIELDS, resolve_numerics
    from .simulate import Scenario, Simulation, scenario_params

    legacy = {k: sim_options.pop(k) for k in NUMERICS_FIELDS if k in sim_options}
    if dt is not None:
        legacy["dt"] = dt
    numerics = resolve_numerics(numerics, legacy, "record_trajectory")
    dt = numerics.dt
    if not (isinstance(fps, (int, float)) and 0 < fps <= 1000):
        raise ValueError(f"fps must be in (0, 1000], got {fps!r}")
    k = round(1.0 / (fps * dt))
    if k < 1 or abs(k * dt * fps - 1.0) > 1e-6:
        raise ValueError(f"fps: 1/fps ({1 / fps:g} s) must be a multiple of dt ({dt:g} s)")
    if isinstance(scene, Scenario):
        layout = scene.build_layout()
        params = scenario_params(scene, params)  # refuses a params.v_d contradicting the scenario
        n_agents = scene.n_agents
        meta = {"scenario": scene.to_dict()}
    elif isinstance(scene, Layout):
        layout, n_agents, meta = scene, sim_options.pop("n_agents", 200), {}
    else:
        raise TypeError(f"expected a Scenario or a Layout, got {type(scene).__name__}")
    sim = Simulation(layout, params, seed=seed, n_agents=n_agents, numerics=numerics, **sim_options)
    n_target = max(1, math.ceil(evac_fraction * sim.n_agents - 1e-9))
    max_steps = int(math.ceil(time_limit / sim.dt - 1e-9))
    cols: list[tuple] = []

    def keep(frame: int) -> None:
        a = sim.active()
        n = len(a["id"])
        cols.append((np.full(n, frame, dtype=np.int64), a["id"], a["x"], a["y"], a["vx"], a["vy"]))

    frame = 0
    keep(frame)
    while sim.n_evacuated < n_target and sim.steps < max_steps:
        sim.step(min(k, max_steps - sim.steps))
        frame += 1
        keep(frame)
    if sim.n_evacuated >= n_target:
        # One frame more, so that the last crossing has a movement on both sides of the line (PedPy
        # assigns a crossing to the frame after it).
        sim.step(k)
        frame += 1
        keep(frame)
    frame_, id_, x, y, vx, vy = (np.concatenate(c) for c in zip(*cols))
    meta.update(seed=seed, dt=sim.dt, routing=sim.routing, removal_distance=sim.removal_distance)
    return RecordedTrajectory(frame=frame_, id=id_.astype(np.int64), x=x, y=y, vx=vx, vy=vy, fps=float(fps),
                              t_evac=sim.t_evac.copy(), n_target=n_target, layout=layout,
                              removal_distance=sim.removal_distance, meta=meta)


# ------------------------------------------------------------------------------------ geometry
def _fmt(v: float) -> str:
    return repr(round(float(v), 9))


def _ring(points: list[tuple[float, float]]) -> str:
    pts = points + [points[0]]
    return "(" + ", ".join(f"{_fmt(x)} {_fmt(y)}" for x, y in pts) + ")"


def _merge(spans: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[list[float]] = []
    for lo, hi in sorted(spans):
        if out and lo <= out[-1][1] + _EPS:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return [(a, b) for a, b in out]


def walkable_area_wkt(layout: Layout, *, wall_thickness: float = 0.02, apron: float | None = 2.5) -> str:
    """The walkable area of ``layout`` as a WKT ``POLYGON`` (see the module docstring).

    Args:
        wall_thickness: width of the strip that stands for each zero-thickness wall [m].
        apron: depth of the area outside the exit that is kept walkable [m] (``None`` or 0: none).
    """
    if not 0 < wall_thickness < 0.2:
        raise ValueError(f"wall_thickness must be in (0, 0.2) m, got {wall_thickness!r}")
    h = wall_thickness / 2
    xs = [c for s in layout.walls for c in (s.x0, s.x1)]
    ys = [c for s in layout.walls for c in (s.y0, s.y1)]
    if not xs:
        raise ValueError("layout has no walls to build a walkable area from")
    xmin, xmax, ymin, ymax = min(xs), max(xs), min(ys), max(ys)
    ex = layout.exits
    (ex0, ey0), (ex1, ey1) = exit_line(layout)
    exit_x = ex0 if abs(ex0 - ex1) < _EPS else None
    if exit_x is None or len(ex) != 1 or abs(exit_x - xmax) > _EPS:
        raise ValueError("walkable_area_wkt supports layouts with one exit in the wall x = xmax")
    outer_x = xmax + (apron or 0.0)
    # Vertical walls strictly inside the shell (and the exit wall when there is an apron).
    inner: dict[float, list[tuple[float, float]]] = {}
    for s in layout.walls:
        vertical = abs(s.x0 - s.x1) < _EPS
        horizontal = abs(s.y0 - s.y1) < _EPS
        if vertical and (abs(s.x0 - xmin) < _EPS or (abs(s.x0 - xmax) < _EPS and not apron)):
            continue  # outer shell
        if horizontal and (abs(s.y0 - ymin) < _EPS or abs(s.y0 - ymax) < _EPS):
            continue  # outer shell
        if not vertical:
            raise ValueError(f"walkable_area_wkt supports only vertical inner walls; got {s}")
        x = round(s.x0, 9)
        inner.setdefault(x, []).append((min(s.y0, s.y1), max(s.y0, s.y1)))
    bottom: list[tuple[float, float]] = []  # (x, notch top)
    top: list[tuple[float, float]] = []  # (x, notch bottom)
    holes: list[list[tuple[float, float]]] = []
    for x in sorted(inner):
        for lo, hi in _merge(inner[x]):
            at_bottom, at_top = lo <= ymin + _EPS, hi >= ymax - _EPS
            if at_bottom and at_top:
                raise ValueError(f"the wall at x = {x} closes the whole cross-section: no walkable polygon")
            if at_bottom:
                bottom.append((x, hi))
            elif at_top:
                top.append((x, lo))
            else:  # a free-standing panel: a hole, clockwise
                holes.append([(x - h, lo), (x - h, hi), (x + h, hi), (x + h, lo)])
    ring = [(xmin, ymin)]
    for x, yt in bottom:
        ring += [(x - h, ymin), (x - h, yt), (x + h, yt), (x + h, ymin)]
    ring += [(outer_x, ymin), (outer_x, ymax)]
    for x, yb in sorted(top, reverse=True):
        ring += [(x + h, ymax), (x + h, yb), (x - h, yb), (x - h, ymax)]
    ring += [(xmin, ymax)]
    return "POLYGON (" + ", ".join([_ring(ring)] + [_ring(hh) for hh in holes]) + ")"


# -------------------------------------------------------------------------------------- writer
def write_jupedsim_sqlite(
    path: str | os.PathLike,
    traj: RecordedTrajectory,
    *,
    wall_thickness: float = 0.02,
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``traj`` to ``path`` in JuPedSim's SQLite trajectory format (version 2), atomically."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    apron = traj.removal_distance + 1.0
    wkt = walkable_area_wkt(traj.layout, wall_thickness=wall_thickness, apron=apron)
    geo_hash = zlib.crc32(wkt.encode())
    speed = np.hypot(traj.vx, traj.vy)
    moving = speed > 1e-12
    ox = np.where(moving, traj.vx / np.where(moving, speed, 1.0), 1.0)
    oy = np.where(moving, traj.vy / np.where(moving, speed, 1.0), 0.0)
    xs = [c for s in traj.layout.walls for c in (s.x0, s.x1)]
    ys = [c for s in traj.layout.walls for c in (s.y0, s.y1)]
    (lx0, ly0), (lx1, ly1) = exit_line(traj.layout)
    meta = {
        "version": JUPEDSIM_DB_VERSION, "fps": traj.fps,
        "xmin": min(xs), "xmax": max(xs) + apron, "ymin": min(ys), "ymax": max(ys),
        "evacgym_layout": traj.layout.name, "evacgym_exit_line": json.dumps([[lx0, ly0], [lx1, ly1]]),
        "evacgym_n_target": traj.n_target,
    }
    for k, v in traj.meta.items():
        meta[f"evacgym_{k}"] = json.dumps(v) if isinstance(v, (dict, list)) else v
    for k, v in (metadata or {}).items():
        meta[str(k)] = json.dumps(v) if isinstance(v, (dict, list)) else v
    from .._fileio import atomic_path

    with atomic_path(out, suffix=".sqlite") as tmp:
        con = sqlite3.connect(tmp)
        try:
            with con:
                con.execute("CREATE TABLE trajectory_data (frame INTEGER NOT NULL, id INTEGER NOT NULL, "
                            "pos_x REAL NOT NULL, pos_y REAL NOT NULL, ori_x REAL NOT NULL, ori_y REAL NOT NULL)")
                con.execute("CREATE TABLE metadata (key TEXT NOT NULL UNIQUE PRIMARY KEY, value TEXT NOT NULL)")
                con.execute("CREATE TABLE geometry (hash INTEGER NOT NULL, wkt TEXT NOT NULL)")
                con.execute("CREATE UNIQUE INDEX geometry_hash ON geometry(hash)")
                con.execute("CREATE TABLE frame_data (frame INTEGER NOT NULL, geometry_hash INTEGER NOT NULL)")
                con.execute("CREATE TABLE evacgym_agents (id INTEGER PRIMARY KEY, t_evac REAL)")
                con.executemany("INSERT INTO trajectory_data VALUES (?, ?, ?, ?, ?, ?)",
                                zip(traj.frame.tolist(), traj.id.tolist(), traj.x.tolist(), traj.y.tolist(),
                                    ox.tolist(), oy.tolist()))
                con.execute("CREATE INDEX frame_id_idx ON trajectory_data(frame, id)")
                con.executemany("INSERT INTO metadata VALUES (?, ?)", [(k, str(v)) for k, v in meta.items()])
                con.execute("INSERT INTO geometry VALUES (?, ?)", (geo_hash, wkt))
                con.executemany("INSERT INTO frame_data VALUES (?, ?)",
                                [(f, geo_hash) for f in range(traj.n_frames)])
                con.executemany("INSERT INTO evacgym_agents VALUES (?, ?)",
                                [(i, float(t) if np.isfinite(t) else None) for i, t in enumerate(traj.t_evac)])
        finally:
            con.close()
    return out
