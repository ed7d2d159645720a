"""Driver: a stepped :class:`Simulation` object and the one-call :func:`simulate`.

The per-step loop runs entirely in numba (:func:`evacgym.sfm.integrate.advance`); Python only
runs between sample times (every 0.5 s of simulated time by default) to take measurements.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import asdict, dataclass, field
from typing import Iterable

import numpy as np
from numba.core import config as _numba_config

from . import integrate as _int
from .errors import SimulationError
from .forces import param_vector
from .geometry import BlockingSite, Layout, Region
from .initial import random_positions, random_velocities
from .layouts import LAYOUT_KINDS, make_layout
from .measure import BLOCK_KINDS, blocking_cluster, overlaps, site_arrays
from .neighbours import build_cells, make_grid, wall_cells
from .verlet_list import list_capacity
from .params import SFMParams
from .routing import door_geometry, routing_code, stage_doors

__all__ = ["Scenario", "Simulation", "EvacuationResult", "simulate", "MEASUREMENTS", "Trajectory", "ACCURATE_FAST",
           "PAPER_DT", "DEFAULT_DT", "DEFAULT_INTEGRATOR"]

#: Measurements :func:`simulate` can take; each is computed only when asked for.
MEASUREMENTS = ("density", "overlap", "blocking")

#: Default reference step of the paper [s].
PAPER_DT = 1e-4
#: The fastest setting the work–precision study (docs/performance.md) found inside the 95 % CI of
#: the paper's setup (velocity Verlet, dt = 1e-4) on J, inner density and overlap, with no failure
#: over 30 seeds: ``simulate(scene, **ACCURATE_FAST)`` (≈ 10× fewer force evaluations).
ACCURATE_FAST = {"integrator": "split", "dt": 1e-3}
#: The engine's defaults: ``ACCURATE_FAST``, validated against the paper's setting on 30 seeds in
#: each of the three layouts (README, "Accuracy"). Pass ``integrator="velocity_verlet",
#: dt=PAPER_DT`` for the paper's own integrator and step.
DEFAULT_DT = ACCURATE_FAST["dt"]
DEFAULT_INTEGRATOR = ACCURATE_FAST["integrator"]
#: Default Verlet-list skin [m] (see docs/performance.md).
DEFAULT_SKIN = 0.2
#: Side of the wall-lookup cells [m].
WALL_CELL = 0.5


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A serialisable description of one evacuation scene.

    Attributes:
        layout: ``"none"``, ``"one-door"`` or ``"two-door"``.
        d: vestibule width in agent diameters (ignored for ``"none"``).
        w: vestibule door width in agent diameters; for ``"none"`` the exit width (default 4).
        v_d: desired speed [m/s].
        n_agents: number of agents in the room.
    """

    layout: str = "none"
    d: float | None = None
    w: float | None = None
    v_d: float = 6.0
    n_agents: int = 200

    def __post_init__(self) -> None:
        if self.layout not in LAYOUT_KINDS:
            raise ValueError(f"layout must be one of {LAYOUT_KINDS}, got {self.layout!r}")
        if isinstance(self.n_agents, bool) or not isinstance(self.n_agents, (int, np.integer)) or self.n_agents < 1:
            raise ValueError(f"n_agents must be an integer >= 1, got {self.n_agents!r}")

    def build_layout(self) -> Layout:
        return make_layout(self.layout, self.d, self.w)

    def params(self, **overrides: float) -> SFMParams:
        return SFMParams.paper(v_d=self.v_d, **overrides)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Trajectory:
    """Recorded samples in long format: one row per (sample time, agent inside)."""

    time: np.ndarray
    agent: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray

    def as_array(self) -> np.ndarray:
        """``(rows, 6)`` array of ``time, agent, x, y, vx, vy``."""
        return np.column_stack([self.time, self.agent, self.x, self.y, self.vx, self.vy])


@dataclass
class EvacuationResult:
    """Outcome of :func:`simulate`.

    Attributes:
        finished: whether ``n_target`` agents left before the time limit.
        flow: ``J = n / t_e`` [agents/s] (``None`` when not finished).
        n_target: agents that had to leave (90 % of ``n_agents``, rounded up).
        evacuated: agents that left.
        t_evac: evacuation time [s] of each agent id (NaN if it did not leave).
        t_end: simulated time at the stop [s].
        sample_times: times of the samples [s].
        inner_density: inner-vestibule density per sample [1/m²] (empty if not measured or no vestibule).
        mean_inner_density: its mean (``None`` if not measured or no vestibule).
        overlap: mean overlap per agent inside, per sample [m].
        mean_overlap: mean of ``overlap`` over samples (``None`` if not measured).
        blocking: per site name, minimal blocking-cluster size per sample (0 = none).
        p_block: per kind, fraction of samples with a blocking cluster at any site of that kind.
        steps, agent_steps: integration work done.
        wall_time_s: wall-clock time of the integration and measurements [s].
    """

    finished: bool
    flow: float | None
    n_agents: int
    n_target: int
    evacuated: int
    t_evac: np.ndarray
    t_end: float
    dt: float
    seed: int | None
    layout: str
    d: float | None
    w: float | None
    v_d: float
    sample_times: np.ndarray
    inner_density: np.ndarray
    mean_inner_density: float | None
    overlap: np.ndarray
    mean_overlap: float | None
    blocking: dict[str, np.ndarray]
    p_block: dict[str, float]
    steps: int
    agent_steps: int
    wall_time_s: float
    trajectory: Trajectory | None = None
    options: dict = field(default_factory=dict)

    @property
    def t_e(self) -> float | None:
        """Time at which the ``n_target``-th agent left [s]."""
        return self.n_target / self.flow if self.flow else None

    def summary(self) -> dict:
        """JSON-ready scalars (the CLI's ``--json`` output)."""
        t = np.sort(self.t_evac[np.isfinite(self.t_evac)])
        return {
            "layout": self.layout,
            "d": self.d,
            "w": self.w,
            "v_d": self.v_d,
            "n_agents": self.n_agents,
            "seed": self.seed,
            "dt": self.dt,
            "finished": self.finished,
            "flow": self.flow,
            "evacuated": self.evacuated,
            "n_target": self.n_target,
            "t_evac": float(t[self.n_target - 1]) if self.finished else None,
            "t_end": self.t_end,
            "mean_inner_density": self.mean_inner_density,
            "mean_overlap": self.mean_overlap,
            "p_block": dict(self.p_block),
            "steps": self.steps,
            "agent_steps": self.agent_steps,
            "wall_time_s": self.wall_time_s,
            "ns_per_agent_step": 1e9 * self.wall_time_s / max(self.agent_steps, 1),
            **self.options,
        }


def _as_layout(scene: Scenario | Layout) -> tuple[Layout, Scenario | None]:
    if isinstance(scene, Scenario):
        return scene.build_layout(), scene
    if isinstance(scene, Layout):
        return scene, None
    raise TypeError(f"expected a Scenario or a Layout, got {type(scene).__name__}")


class Simulation:
    """A stepped SFM simulation of one layout.

    Args:
        layout: the scene (:class:`Layout`).
        params: model parameters (default :meth:`SFMParams.paper`).
        seed: seed of the initial condition (ignored for what ``positions``/``velocities`` give).
        n_agents: number of agents when positions are drawn.
        positions: ``(N, 2)`` initial centres [m]; default uniformly random in ``layout.spawn``.
        velocities: ``(N, 2)`` initial velocities [m/s]; default per ``initial_speed``.
        initial_speed: ``"uniform"`` (random direction, speed in ``[0, v_d]``) or ``"zero"``.
        dt: time step [s], in ``(0, 0.05]``.
        routing: ``"nearest"`` or ``"centre"`` (see :mod:`evacgym.sfm.routing`).
        removal_distance: an evacuated agent is removed this far past the exit line [m];
            default the agent interaction range ``2R + social_cutoff``.
        parallel: compute forces with numba threads (identical results, faster for large N).
        integrator: ``"velocity_verlet"`` (the paper's) or ``"split"`` (exact friction and
            desire relaxation, see :mod:`evacgym.sfm.integrate`); ``fx, fy`` then hold only the
            conservative force.
        skin: Verlet-list skin [m], in ``[0, 2]``; the list is rebuilt when an agent moved more
            than ``skin/2``; 0 rebuilds every step. Results do not depend on it (up to rounding).
        reorder: sort slots by cell at each list rebuild (memory locality; slots move, ``ids``
            stay); default on for ``N >= 5000``.
        threads: numba threads for ``parallel`` (default: numba's setting).
    """

    def __init__(
        self,
        layout: Layout,
        params: SFMParams | None = None,
        *,
        seed: int | None = 0,
        n_agents: int = 200,
        positions: np.ndarray | None = None,
        velocities: np.ndarray | None = None,
        initial_speed: str = "uniform",
        dt: float = DEFAULT_DT,
        routing: str = "nearest",
        removal_distance: float | None = None,
        parallel: bool = False,
        integrator: str = DEFAULT_INTEGRATOR,
        skin: float = DEFAULT_SKIN,
        reorder: bool | None = None,
        threads: int | None = None,
    ) -> None:
        self.layout = layout
        self.params = params if params is not None else SFMParams.paper()
        p = self.params
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (0.0 < dt <= 0.05):
            raise ValueError(f"dt must be in (0, 0.05] s, got {dt!r}")
        self.dt = float(dt)
        self.rule = routing_code(routing)
        self.routing = routing
        self.seed = seed
        rng = np.random.default_rng(seed)
        if positions is None:
            if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)) or n_agents < 1:
                raise ValueError(f"n_agents must be an integer >= 1, got {n_agents!r}")
            pos = random_positions(rng, int(n_agents), layout.spawn, p.radius)
        else:
            pos = np.array(positions, dtype=np.float64)
            if pos.ndim != 2 or pos.shape[1] != 2 or len(pos) < 1 or not np.isfinite(pos).all():
                raise ValueError("positions must be a finite (N, 2) array with N >= 1")
        n = len(pos)
        if velocities is None:
            vel = random_velocities(rng, n, p.v_d, initial_speed)
        else:
            vel = np.array(velocities, dtype=np.float64)
            if vel.shape != (n, 2) or not np.isfinite(vel).all():
                raise ValueError(f"velocities must be a finite ({n}, 2) array")
        if removal_distance is None:
            removal_distance = p.agent_cutoff
        if not (isinstance(removal_distance, (int, float)) and 0.0 <= removal_distance < 1e3):
            raise ValueError(f"removal_distance must be in [0, 1000) m, got {removal_distance!r}")
        self.removal_distance = float(removal_distance)
        self.parallel = bool(parallel)
        if threads is not None:
            if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or not (
                    1 <= threads <= _numba_config.NUMBA_NUM_THREADS):
                raise ValueError(f"threads must be in [1, {_numba_config.NUMBA_NUM_THREADS}], got {threads!r}")
            threads = int(threads)
        self.threads = threads
        self.integrator = integrator
        self._mode = _int.integrator_code(integrator)
        self.integrator = _int.INTEGRATORS[self._mode]
        if isinstance(skin, bool) or not isinstance(skin, (int, float)) or not (0.0 <= skin <= 2.0):
            raise ValueError(f"skin must be in [0, 2] m, got {skin!r}")
        self.skin = float(skin)
        self.reorder = bool(n >= 5000) if reorder is None else bool(reorder)
        self.n_agents = n
        self.initial_positions = pos.copy()
        self.initial_velocities = vel.copy()

        # Per-slot state (compacted as agents are removed).
        self.x = pos[:, 0].copy()
        self.y = pos[:, 1].copy()
        self.vx = vel[:, 0].copy()
        self.vy = vel[:, 1].copy()
        self.fx = np.zeros(n)
        self.fy = np.zeros(n)
        self.rad = np.full(n, p.radius)
        self.ids = np.arange(n, dtype=np.int64)
        self.stage = np.zeros(n, dtype=np.int64)
        self.last_door = np.zeros(n, dtype=np.int64)
        # Per-id state.
        self.t_evac = np.full(n, np.nan)
        self.heading_cos = np.ones(n)
        self.heading_sin = np.zeros(n)
        self.speed_factor = np.ones(n)
        self.absolute = np.zeros(n, dtype=np.bool_)
        self.counters = np.zeros(_int.N_COUNTERS, dtype=np.int64)
        self.counters[_int.C_ACTIVE] = n
        self._err = np.zeros(4, dtype=np.int64)
        self._omax = np.zeros(3)  # largest pair overlap [m] at the last evaluation, and its slots
        self._flag = np.full(n, -1, dtype=np.int64)

        self._par = param_vector(p)
        seg, nrm, stg, ext = layout.door_arrays()
        self._door_seg, self._door_nrm, self._door_stage, self._door_exit = seg, nrm, stg, ext
        self.n_stages = layout.n_stages
        self._door_geo = np.zeros((len(seg), 7))
        door_geometry(self._door_seg, self._door_geo)
        self._stage_doors = stage_doors(stg, self.n_stages)
        # Cells no smaller than the neighbour-list reach; margin so that agents walking out
        # stay on the grid until removal (agents off the grid are clamped into border cells,
        # which stays correct, only slower).
        cell = p.agent_cutoff + self.skin
        margin = self.removal_distance + 2 * cell
        self.grid = make_grid(layout.bounds(), cell, margin)
        self._grid_f = np.array([self.grid.x0, self.grid.y0, 1.0 / self.grid.size])
        self._grid_i = np.array([self.grid.nx, self.grid.ny], dtype=np.int64)
        # A finer grid for the walls: an agent only looks at the walls listed for its cell.
        self.wall_grid = make_grid(layout.bounds(), WALL_CELL, margin)
        self._wgrid_f = np.array([self.wall_grid.x0, self.wall_grid.y0, 1.0 / self.wall_grid.size])
        self._wgrid_i = np.array([self.wall_grid.nx, self.wall_grid.ny], dtype=np.int64)
        self._cell_start = np.zeros(self.grid.n_cells + 1, dtype=np.int64)
        self._cell_items = np.zeros(n, dtype=np.int64)
        self._agent_cell = np.zeros(n, dtype=np.int64)
        self._fset = np.array([self.dt, self.skin, self.removal_distance])
        self._xref = np.zeros(n)
        self._yref = np.zeros(n)
        self._udx = np.zeros(n)
        self._udy = np.zeros(n)
        self._wprop = np.zeros((n, 3))
        self._fbuf = np.zeros(n)
        self._ibuf = np.zeros(n, dtype=np.int64)
        self._alloc_pairs(list_capacity(n, p.social_cutoff + self.skin, p.radius))
        self._alloc_contacts(4 * n + 64)
        self.set_walls(layout.wall_array())

    # ----------------------------------------------------------------- geometry updates
    def set_walls(self, walls: np.ndarray) -> None:
        """Replace the wall segments ``(M, 4)`` [m] (e.g. a sliding door panel) and recompute forces."""
        walls = np.ascontiguousarray(walls, dtype=np.float64).reshape(-1, 4)
        if not np.isfinite(walls).all():
            raise ValueError("walls must be finite")
        side = np.zeros((self.n_agents, max(len(walls), 1)), dtype=np.int64)
        if getattr(self, "walls", None) is not None:
            for k, j in _same_lines(self.walls, walls):
                side[:, k] = self._wall_side[:, j]  # the agents stay on their side of a kept/sliding wall
        self.walls = walls
        self._wall_side = side
        self._wbuf = np.zeros_like(self._wall_side) if self.reorder else np.zeros((1, 1), dtype=np.int64)
        # walls per cell of the agent grid (overlap measurement) and of the wall grid (forces)
        self._cw_start, self._cw_idx = wall_cells(walls, self.grid, self.params.wall_cutoff)
        self._ww_start, self._ww_idx = wall_cells(walls, self.wall_grid, self.params.wall_cutoff)
        self._forces()

    def _alloc_pairs(self, cap: int) -> None:
        n = self.n_agents
        self._nb_start = np.zeros(n + 1, dtype=np.int64)
        self._nb_j = np.zeros(cap, dtype=np.int64)
        big = cap if self.parallel else 1
        self._pfx = np.zeros(big)
        self._pfy = np.zeros(big)
        self._pc = np.zeros(big)

    def _alloc_contacts(self, cap: int) -> None:
        self._ci = np.zeros(cap, dtype=np.int64)
        self._cj = np.zeros(cap, dtype=np.int64)
        self._cfac = np.zeros(cap)
        self._ctx = np.zeros(cap)
        self._cty = np.zeros(cap)

    def _grow(self) -> None:
        need = int(self.counters[_int.C_NEED])
        if need > 0:
            self._alloc_pairs(int(need * 1.3) + 64)
        else:
            self._alloc_contacts(int(-need * 1.3) + 64)

    def _set_threads(self) -> None:
        if self.threads is not None and self.parallel:
            import numba

            numba.set_num_threads(self.threads)

    @property
    def memory_bytes(self) -> int:
        """Bytes held by the per-agent and per-pair arrays of the engine."""
        return int(sum(v.nbytes for v in vars(self).values() if isinstance(v, np.ndarray)))

    def set_door(self, index: int, segment: tuple[float, float, float, float]) -> None:
        """Move door ``index``'s line to ``segment = (x0, y0, x1, y1)`` [m] (e.g. the part of a
        vestibule door a sliding panel leaves open). Routing aims at it and crossings are counted
        between its new jambs; the normal and stage stay. Walls are not changed (see
        :meth:`set_walls`)."""
        if not 0 <= index < len(self._door_seg):
            raise ValueError(f"door index must be in [0, {len(self._door_seg)}), got {index!r}")
        seg = np.asarray(segment, dtype=np.float64)
        if seg.shape != (4,) or not np.isfinite(seg).all() or np.hypot(seg[2] - seg[0], seg[3] - seg[1]) <= 0:
            raise ValueError("segment must be four finite numbers with distinct end points")
        self._door_seg[index] = seg
        door_geometry(self._door_seg, self._door_geo)
        self._forces()

    @property
    def door_segments(self) -> np.ndarray:
        """Current door lines ``(K, 4)`` [m] (a copy), in ``layout.doors`` order."""
        return self._door_seg.copy()

    def _forces(self) -> None:
        """Rebuild the neighbour list and evaluate the forces at the current state."""
        self._set_threads()
        while True:
            code = _int.refresh(
                int(self.counters[_int.C_ACTIVE]), self.x, self.y, self.vx, self.vy, self.fx, self.fy, self.rad,
                self.ids, self.stage, self.last_door, self.heading_cos, self.heading_sin, self.speed_factor,
                self.absolute, self.walls, self._ww_start, self._ww_idx, self._wgrid_f, self._wgrid_i,
                self._door_geo, self._door_nrm, self._stage_doors, self.n_stages, self._par, self.rule,
                self._wall_side, self.steps + 1, self._flag, self._mode, 0.5 * self.dt, self._udx, self._udy,
                self._wprop, self._nb_start, self._nb_j, self._pfx, self._pfy,
                self._pc, self._ci, self._cj, self._cfac, self._ctx, self._cty, self._omax, self.parallel,
                self.params.social_cutoff + self.skin, self._grid_f, self._grid_i, self._cell_start,
                self._cell_items, self._agent_cell, self._xref, self._yref, self.counters,
            )
            if code != _int.ERR_CAPACITY:
                return
            self._grow()

    def set_desire(self, heading: np.ndarray | None = None, speed_factor: np.ndarray | None = None,
                   *, absolute: bool | np.ndarray = False) -> None:
        """Override desired velocities per agent id (for multi-agent control).

        ``heading`` [rad] rotates the routed direction ``ê_d`` (``absolute=False``) or replaces it
        by ``(cos, sin)`` of the heading (``absolute=True``); ``speed_factor`` scales ``v_d``.
        Takes effect from the next step (forces are recomputed now).
        """
        if heading is not None:
            h = np.asarray(heading, dtype=np.float64)
            if h.shape != (self.n_agents,) or not np.isfinite(h).all():
                raise ValueError(f"heading must be a finite array of shape ({self.n_agents},)")
            self.heading_cos[:] = np.cos(h)
            self.heading_sin[:] = np.sin(h)
        if speed_factor is not None:
            s = np.asarray(speed_factor, dtype=np.float64)
            if s.shape != (self.n_agents,) or not np.isfinite(s).all() or (s < 0).any():
                raise ValueError(f"speed_factor must be a finite, non-negative array of shape ({self.n_agents},)")
            self.speed_factor[:] = s
        self.absolute[:] = absolute
        self._forces()

    # ----------------------------------------------------------------------- stepping
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.counters[_int.C_STEP]) * self.dt

    @property
    def n_active(self) -> int:
        """Agents still simulated (inside, or evacuated but not yet removed)."""
        return int(self.counters[_int.C_ACTIVE])

    @property
    def n_evacuated(self) -> int:
        return int(self.counters[_int.C_EVAC])

    @property
    def steps(self) -> int:
        return int(self.counters[_int.C_STEP])

    @property
    def agent_steps(self) -> int:
        return int(self.counters[_int.C_AGENT_STEPS])

    def step(self, n_steps: int = 1, *, stop_at_evacuated: int | None = None) -> int:
        """Advance ``n_steps`` steps (fewer if ``stop_at_evacuated`` agents have left).

        Returns the steps taken. Raises :class:`SimulationError` if a guard fails.
        """
        target = self.n_agents + 1 if stop_at_evacuated is None else int(stop_at_evacuated)
        self._set_threads()
        taken = 0
        n_steps = int(n_steps)
        while True:
            taken += _int.advance(
                self.x, self.y, self.vx, self.vy, self.fx, self.fy, self.rad, self.ids, self.stage,
                self.last_door, self.t_evac, self.heading_cos, self.heading_sin, self.speed_factor, self.absolute,
                self.counters, self._err, self.walls, self._ww_start, self._ww_idx, self._wgrid_f, self._wgrid_i,
                self._door_seg, self._door_nrm, self._door_stage, self._door_exit, self._door_geo,
                self._stage_doors, self.n_stages, self._par,
                self.rule, self._fset, n_steps - taken, target, self.parallel, self._flag, self._wall_side,
                self._mode, self._udx, self._udy, self._wprop, self._nb_start, self._nb_j, self._pfx, self._pfy,
                self._pc, self._ci, self._cj, self._cfac, self._ctx, self._cty, self._omax, self._grid_f,
                self._grid_i, self._cell_start, self._cell_items, self._agent_cell, self._xref, self._yref,
                self.reorder, self._fbuf, self._ibuf, self._wbuf,
            )
            if self._err[0] != _int.ERR_CAPACITY:
                break
            self._err[0] = _int.ERR_NONE
            self._grow()
        if self._err[0] != _int.ERR_NONE:
            self._raise()
        return int(taken)

    def _raise(self) -> None:
        code, agent, step, extra = (int(v) for v in self._err)  # extra: the wall, or the other agent
        t = step * self.dt
        slot = int(np.nonzero(self.ids[: self.n_active] == agent)[0][0])
        where = f"at step {step} (t = {t:.4f} s), agent {agent} at ({self.x[slot]:.3f}, {self.y[slot]:.3f}) m"
        speed = math.hypot(self.vx[slot], self.vy[slot])
        wall = other = -1
        if code == _int.ERR_NONFINITE:
            msg, kind = f"non-finite position or velocity {where}", "nonfinite"
        elif code == _int.ERR_SPEED:
            msg = (f"speed {speed:.3g} m/s above the bound {self.params.speed_limit:g} m/s {where}; "
                   f"dt = {self.dt:g} s is probably too large")
            kind = "speed"
        elif code == _int.ERR_OVERLAP:
            other = extra
            msg = (f"agents {agent} and {other} overlap by {self._omax[0]:.3g} m, above max_overlap = "
                   f"{self.params.overlap_limit:g} m, {where}; the crowd is compressed beyond the model's "
                   f"range (v_d too high or dt too large)")
            kind = "overlap"
        else:
            wall = extra
            msg = f"agent pushed through wall segment {wall} {self.walls[wall].tolist()} {where}"
            kind = "wall"
        raise SimulationError(msg, kind=kind, step=step, time=t, agent=agent, wall=wall, other=other)

    # -------------------------------------------------------------------- observation
    def active(self) -> dict[str, np.ndarray]:
        """Copies of the active agents' ``id, x, y, vx, vy, stage``."""
        n = self.n_active
        return {
            "id": self.ids[:n].copy(), "x": self.x[:n].copy(), "y": self.y[:n].copy(),
            "vx": self.vx[:n].copy(), "vy": self.vy[:n].copy(), "stage": self.stage[:n].copy(),
        }

    def inside_mask(self) -> np.ndarray:
        """Over active slots: agents not yet evacuated."""
        return self.stage[: self.n_active] < self.n_stages

    def overlaps(self) -> np.ndarray:
        """Overlap ``o_i`` [m] of each active slot."""
        n = self.n_active
        out = np.zeros(n)
        g = self.grid
        build_cells(self.x, self.y, n, g.x0, g.y0, 1.0 / g.size, g.nx, g.ny, self._cell_start, self._cell_items,
                    self._agent_cell)
        overlaps(n, self.x, self.y, self.rad, self._cell_start, self._cell_items, self._agent_cell,
                 self.grid.nx, self.grid.ny, self.walls, self._cw_start, self._cw_idx, out)
        return out

    def density(self, region: Region) -> float:
        """Agents inside (not evacuated) per m² in ``region``."""
        n = self.n_active
        m = self.inside_mask() & region.contains(self.x[:n], self.y[:n])
        return float(m.sum()) / region.area

    def blocking(self, site: BlockingSite, *, band: float = 1.5, contact_tol: float = 0.0,
                 touch_tol: float = 0.0) -> int:
        """Size of the minimal blocking cluster at ``site`` (0 if none); see :mod:`.measure`."""
        line, nrm, pieces, side = site_arrays(site)
        return int(blocking_cluster(self.n_active, self.x, self.y, self.rad, self.stage, self.n_stages,
                                    line, nrm, pieces, side, band, contact_tol, touch_tol))


def _same_lines(old: np.ndarray, new: np.ndarray, tol: float = 1e-9) -> list[tuple[int, int]]:
    """Pairs ``(new index, old index)`` of walls that lie on the same oriented line: an identical
    wall, or a panel that slid along its own line. Their wall-side memory carries over."""
    pairs = []
    exact = {tuple(w): j for j, w in enumerate(old)}
    for k, w in enumerate(new):
        j = exact.get(tuple(w))
        if j is None and k < len(old):
            a = old[k]
            u = a[2:] - a[:2]
            v = w[2:] - w[:2]
            lu = float(np.hypot(*u))
            if lu > 0 and np.dot(u, v) > 0:
                cross = lambda p: abs(u[0] * (p[1] - a[1]) - u[1] * (p[0] - a[0])) / lu  # noqa: E731
                if cross(w[:2]) < tol and cross(w[2:]) < tol:
                    j = k
        if j is not None:
            pairs.append((k, j))
    return pairs


def _sample_steps(interval: float, dt: float, name: str) -> int:
    k = round(interval / dt)
    if k < 1 or abs(k * dt - interval) > 1e-9 * max(interval, 1.0):
        raise ValueError(f"{name} ({interval} s) must be a positive multiple of dt ({dt} s)")
    return k


def simulate(
    scene: Scenario | Layout,
    *,
    seed: int | None = 0,
    params: SFMParams | None = None,
    n_agents: int | None = None,
    dt: float = DEFAULT_DT,
    time_limit: float = 300.0,
    evac_fraction: float = 0.9,
    sample_interval: float = 0.5,
    measure: Iterable[str] = MEASUREMENTS,
    record: bool = False,
    positions: np.ndarray | None = None,
    velocities: np.ndarray | None = None,
    initial_speed: str = "uniform",
    routing: str = "nearest",
    removal_distance: float | None = None,
    parallel: bool = False,
    blocking_band: float = 1.5,
    progress: bool = False,
    integrator: str = DEFAULT_INTEGRATOR,
    skin: float = DEFAULT_SKIN,
    reorder: bool | None = None,
    threads: int | None = None,
) -> EvacuationResult:
    """Run one evacuation until ``evac_fraction`` of the agents left or ``time_limit`` [s].

    Args:
        scene: a :class:`Scenario` (which also sets ``v_d`` and ``n_agents``) or a :class:`Layout`.
        seed: seed of the initial condition.
        params: model parameters; default the paper's at the scenario's ``v_d``.
        n_agents: overrides the scenario's ``n_agents`` (default 200 for a bare layout).
        dt: time step [s] (default ``DEFAULT_DT`` = 1e-3 with the ``split`` integrator; the
            paper's setting is ``integrator="velocity_verlet", dt=PAPER_DT``).
        measure: which of ``MEASUREMENTS`` to take every ``sample_interval`` seconds.
        record: keep positions and velocities at every sample (:class:`Trajectory`).
        blocking_band: how far upstream of a site's line agents are candidates [m].
        progress: show a tqdm bar over simulated time.
        integrator, skin, reorder, threads: numerics, see :class:`Simulation`.
        Other arguments: see :class:`Simulation`.

    Returns:
        :class:`EvacuationResult`; when the time limit is hit, ``finished`` is False and ``flow`` None.
    """
    layout, scenario = _as_layout(scene)
    if params is None:
        params = scenario.params() if scenario is not None else SFMParams.paper()
    if n_agents is None:
        n_agents = scenario.n_agents if scenario is not None else 200
    measure = tuple(measure)
    for m in measure:
        if m not in MEASUREMENTS:
            raise ValueError(f"measure entries must be among {MEASUREMENTS}, got {m!r}")
    if not (isinstance(time_limit, (int, float)) and 0 < time_limit <= 1e5):
        raise ValueError(f"time_limit must be in (0, 1e5] s, got {time_limit!r}")
    if not (isinstance(evac_fraction, (int, float)) and 0 < evac_fraction <= 1):
        raise ValueError(f"evac_fraction must be in (0, 1], got {evac_fraction!r}")
    sim = Simulation(layout, params, seed=seed, n_agents=n_agents, positions=positions, velocities=velocities,
                     initial_speed=initial_speed, dt=dt, routing=routing, removal_distance=removal_distance,
                     parallel=parallel, integrator=integrator, skin=skin, reorder=reorder, threads=threads)
    k = _sample_steps(sample_interval, sim.dt, "sample_interval")
    n = sim.n_agents
    n_target = max(1, math.ceil(evac_fraction * n - 1e-9))
    max_steps = int(math.ceil(time_limit / sim.dt - 1e-9))
    inner = layout.regions.get("inner_vestibule")
    do_density = "density" in measure and inner is not None
    do_overlap = "overlap" in measure
    do_block = "blocking" in measure
    sites = layout.blocking_sites if do_block else ()

    times, dens, over = [], [], []
    blocks: dict[str, list[int]] = {s.name: [] for s in sites}
    traj: list[tuple] = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=round(time_limit, 1), unit="s sim", desc=f"{layout.name} evacuation", leave=False)
    t0 = _time.perf_counter()
    while sim.n_evacuated < n_target and sim.steps < max_steps:
        todo = min(k - sim.steps % k, max_steps - sim.steps)
        sim.step(todo, stop_at_evacuated=n_target)
        if bar is not None:
            bar.update(round(sim.time - bar.n, 1))
        if sim.steps % k or sim.n_evacuated >= n_target:
            continue  # stopped between samples: the run is over
        times.append(sim.time)
        inside = sim.inside_mask()
        if do_density:
            dens.append(sim.density(inner))
        if do_overlap:
            o = sim.overlaps()[inside]
            over.append(float(o.mean()) if len(o) else 0.0)
        for s in sites:
            blocks[s.name].append(sim.blocking(s, band=blocking_band))
        if record:
            a = sim.active()
            mk = a["stage"] < sim.n_stages
            traj.append((np.full(mk.sum(), sim.time), a["id"][mk], a["x"][mk], a["y"][mk], a["vx"][mk], a["vy"][mk]))
    wall = _time.perf_counter() - t0
    if bar is not None:
        bar.close()

    finished = sim.n_evacuated >= n_target
    flow = None
    if finished:
        t_e = float(np.sort(sim.t_evac[np.isfinite(sim.t_evac)])[n_target - 1])
        flow = n_target / t_e
    block_arr = {name: np.array(v, dtype=np.int64) for name, v in blocks.items()}
    p_block: dict[str, float] = {}
    if do_block and times:
        for kind in BLOCK_KINDS:
            names = [s.name for s in sites if s.kind == kind]
            if names:
                any_block = np.any(np.stack([block_arr[nm] > 0 for nm in names]), axis=0)
                p_block[kind] = float(any_block.mean())
    trajectory = None
    if record:
        cols = [np.concatenate(c) if traj else np.zeros(0) for c in zip(*traj)] if traj else [np.zeros(0)] * 6
        trajectory = Trajectory(*cols)
        trajectory.agent = trajectory.agent.astype(np.int64)
    return EvacuationResult(
        finished=finished,
        flow=flow,
        n_agents=n,
        n_target=n_target,
        evacuated=sim.n_evacuated,
        t_evac=sim.t_evac.copy(),
        t_end=sim.time,
        dt=sim.dt,
        seed=seed,
        layout=layout.name,
        d=layout.d,
        w=layout.w,
        v_d=params.v_d,
        sample_times=np.array(times),
        inner_density=np.array(dens),
        mean_inner_density=float(np.mean(dens)) if dens else None,
        overlap=np.array(over),
        mean_overlap=float(np.mean(over)) if over else None,
        blocking=block_arr,
        p_block=p_block,
        steps=sim.steps,
        agent_steps=sim.agent_steps,
        wall_time_s=wall,
        trajectory=trajectory,
        options={"routing": routing, "integrator": sim.integrator, "skin": sim.skin,
                 "social_cutoff": params.social_cutoff},
    )
