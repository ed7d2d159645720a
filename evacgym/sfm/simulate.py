"""Driver: a stepped :class:`Simulation` object and the one-call :func:`simulate`.

The per-step loop runs entirely in numba (:func:`evacgym.sfm.integrate.advance`); Python only
runs between sample times (every 0.5 s of simulated time by default) to take measurements.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import asdict, dataclass, field
from typing import Iterable, Mapping

import numba as nb
import numpy as np

from .._checks import real
from . import integrate as _int
from . import validation as _validation
from .errors import SimulationError
from .geometry import BlockingSite, Layout, Region
from .initial import random_positions, random_velocities
from .layouts import LAYOUT_KINDS, make_layout
from .measure import BLOCK_KINDS, blocking_cluster, overlaps, site_arrays
from .neighbours import Grid, build_cells, make_grid, wall_cells
from .verlet_list import list_capacity
from .numerics import (ACCURATE_FAST, DEFAULT_DT, DEFAULT_FAR_GAP, DEFAULT_INTEGRATOR, DEFAULT_SKIN, NUMERICS_FIELDS, PAPER_DT,
                       SOCIAL_EXPS, WALL_LOOKUPS, Numerics, resolve_numerics)
from .paper_families import BARE_ROOM
from .params import SFMParams
from .readings import Reading, get_reading
from .routing import door_geometry, routing_code, stage_doors
from .state import (FAULT_KINDS, FAULT_NONE, FAULT_NONFINITE, FAULT_OVERLAP, FAULT_SPEED, Control, Geometry,
                    Scratch, alloc_agents, alloc_fault, alloc_tally, make_settings)

__all__ = ["Scenario", "Simulation", "EvacuationResult", "simulate", "MEASUREMENTS", "Trajectory", "ACCURATE_FAST",
           "PAPER_DT", "DEFAULT_DT", "DEFAULT_INTEGRATOR", "Snapshot", "infer_stages", "WALL_LOOKUPS",
           "Evacuation", "Numerics", "simulate_options"]

#: Measurements :func:`simulate` can take; each is computed only when asked for.
MEASUREMENTS = ("density", "overlap", "blocking")

#: Side of the wall-lookup cells [m].
WALL_CELL = 0.5


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A serialisable description of one evacuation scene.

    Attributes:
        layout: the name of a registered scene family (:mod:`evacgym.sfm.families`): the paper's
            ``"none"``, ``"one-door"``, ``"two-door"``, or any family registered since.
        d: vestibule width in agent diameters (the paper's families; ignored for ``"none"``).
        w: vestibule door width in agent diameters; for ``"none"`` the exit width (default 4).
        v_d: desired speed [m/s].
        n_agents: number of agents in the room.
        design: the other parameters of the family by name (``{"radius": 0.5}``); with ``d``/``w``
            they make :meth:`values`. Stored as sorted ``(name, value)`` pairs, so a Scenario hashes.
    """

    layout: str = BARE_ROOM.name
    d: float | None = None
    w: float | None = None
    v_d: float = 6.0
    n_agents: int = 200
    design: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        from .families import get_family

        family = get_family(self.layout)  # ValueError naming the registered families
        if isinstance(self.n_agents, bool) or not isinstance(self.n_agents, (int, np.integer)) or self.n_agents < 1:
            raise ValueError(f"n_agents must be an integer >= 1, got {self.n_agents!r}")
        design = self.design
        if isinstance(design, Mapping):
            design = tuple(sorted(design.items()))
        elif not isinstance(design, tuple):
            design = tuple(sorted(dict(design).items()))
        for k, _ in design:
            if k in ("d", "w"):
                raise ValueError(f"design: give {k!r} as Scenario({k}=...), not in design")
            family.param(k)  # ValueError naming the family's parameters
        object.__setattr__(self, "design", design)

    def values(self) -> dict[str, float]:
        """The family parameters this scenario sets (``d``, ``w`` where the family has them, then
        ``design``); the others take the family's defaults."""
        from .families import get_family

        names = get_family(self.layout).param_names
        out = {k: v for k, v in (("d", self.d), ("w", self.w)) if v is not None and k in names}
        out.update(self.design)
        return out

    def build_layout(self, placement: str = "appended") -> Layout:
        return make_layout(self.layout, placement=placement, **self.values())

    def params(self, **overrides: float) -> SFMParams:
        return SFMParams.paper(v_d=self.v_d, **overrides)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["design"] = dict(self.design)
        if not out["design"]:
            del out["design"]  # the paper's scenes serialise as before
        return out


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
        validated: whether the run's setting is in :data:`evacgym.sfm.validation.VALIDATED`, its
            largest one-step displacement passed the step check and the run lies in the domain the
            setting was validated in (reading, family, N, v_d); ``options["validation"]`` is ``"ok"``,
            ``"extrapolated"`` (outside the domain) or the failure reasons.
        max_step_m: largest distance any agent moved in one step over the run [m].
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
    validated: bool = False
    max_step_m: float = math.nan
    design: dict = field(default_factory=dict)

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
            "validated": self.validated,
            "max_step_m": self.max_step_m,
            **self.options,
            # a family's parameters beyond the paper's d and w (the paper's scenes print as before)
            **({"design": dict(self.design)} if set(self.design) - {"d", "w"} else {}),
        }


def scenario_params(scenario: Scenario | None, params: SFMParams | None) -> SFMParams:
    """The parameters of a run of ``scenario`` (``None``: a bare layout): ``params``, or the paper's
    at the scenario's ``v_d`` when ``params`` is ``None``. ``params.v_d`` [m/s] different from the
    scenario's ``v_d`` is a ``ValueError`` rather than a silent override."""
    if params is None:
        return scenario.params() if scenario is not None else SFMParams.paper()
    if scenario is not None and isinstance(params, SFMParams):
        want = scenario.params().v_d  # validates the scenario's v_d
        if not math.isclose(params.v_d, want, rel_tol=1e-12, abs_tol=0.0):
            raise ValueError(f"params.v_d={params.v_d!r} contradicts the scenario's v_d={scenario.v_d!r} [m/s]; "
                             "set one or the other (e.g. params=scenario.params(...))")
    return params


def _as_layout(scene: Scenario | Layout) -> tuple[Layout, Scenario | None]:
    if isinstance(scene, Scenario):
        return scene.build_layout(), scene
    if isinstance(scene, Layout):
        return scene, None
    raise TypeError(f"expected a Scenario or a Layout, got {type(scene).__name__}")


@dataclass(frozen=True)
class Snapshot:
    """The active agents of a :class:`Simulation` at one time (copies), in id order.

    Attributes:
        time: simulated time [s].
        ids: agent ids.
        positions: ``(n, 2)`` centres [m].
        velocities: ``(n, 2)`` velocities [m/s].
        stages: doors crossed (``n_stages``: evacuated, not yet removed).
        n_stages: the layout's number of stages.
    """

    time: float
    ids: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    stages: np.ndarray
    n_stages: int

    @property
    def inside(self) -> np.ndarray:
        """Mask of the agents not yet evacuated."""
        return self.stages < self.n_stages


def _positive_real(name: str, value: object, low: float, high: float, *, low_open: bool = True) -> float:
    """``value`` as a float if it is a finite real number in ``(low, high]`` (``[low, high]`` with
    ``low_open=False``), else a one-line ``ValueError`` (:func:`evacgym._checks.real`)."""
    return real(name, value, low, high, low_open=low_open)


def infer_stages(layout: Layout, positions: np.ndarray) -> np.ndarray:
    """Stage of each centre from its position: stage ``s + 1`` when the centre is past (on the
    downstream side of the infinite line through) a door of stage ``s``, counted from stage 0 up.
    Right for layouts whose doors of one stage lie on one wall line, as the paper's three do."""
    seg, nrm, stg, _ = layout.door_arrays()
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(pos), dtype=np.int64)
    for s in range(layout.n_stages):
        doors = np.nonzero(stg == s)[0]
        past = np.zeros(len(pos), dtype=bool)
        for k in doors:
            past |= (pos[:, 0] - seg[k, 0]) * nrm[k, 0] + (pos[:, 1] - seg[k, 1]) * nrm[k, 1] > 0.0
        out += (out == s) & past
    return out


class Simulation:
    """A stepped SFM simulation of one layout.

    Args:
        layout: the scene (:class:`Layout`).
        params: model parameters (default :meth:`SFMParams.paper`).
        seed: seed of the initial condition (ignored for what ``positions``/``velocities`` give).
        n_agents: number of agents when positions are drawn.
        positions: ``(N, 2)`` initial centres [m]; default uniformly random in ``layout.spawn``.
            Each centre must lie inside the layout's bounds, off every wall line and off every exit
            line (between its jambs).
        velocities: ``(N, 2)`` initial velocities [m/s]; default per ``initial_speed``.
        stages: ``(N,)`` doors already crossed by each agent given by ``positions`` (to start from
            a state with agents in a vestibule); default inferred from the positions
            (:func:`infer_stages`). An agent may not start evacuated.
        initial_speed: ``"uniform"`` (random direction, speed in ``[0, v_d]``; the default),
            ``"zero"`` or ``"gaussian"`` (null mean, s.d. ``params.initial_sigma``).
        reading: a named reading of the paper's unstated choices (:mod:`evacgym.sfm.readings`),
            applied to ``params``, ``removal_distance`` and ``initial_speed``; ``None``: as given.
        routing: ``"nearest"``, ``"centre"`` or ``"field"`` (see :mod:`evacgym.sfm.routing`); default
            the rule of the scene family the layout was built by (``SceneFamily.routing``), else
            ``"nearest"``.
        removal_distance: an evacuated agent is removed this far past the exit line [m];
            default the agent interaction range ``2R + social_cutoff``.
        numerics: the numerical choices (:class:`~evacgym.sfm.numerics.Numerics`, or a dict of its
            fields); default ``Numerics()`` (``split`` at ``dt = 1e-3`` s, ``far_every`` 4 with a
            far list, the exponential inlined).
        **numerics_options: the historical keywords, each a field of :class:`Numerics` (units,
            ranges and defaults there): ``dt`` [s], ``integrator``, ``skin`` [m], ``far_every``,
            ``far_gap`` [m], ``wall_lookup``, ``parallel``, ``threads``, ``reorder``, ``social_exp``,
            ``far_list``. They are folded
            into ``numerics``; one that contradicts a given ``numerics`` is a ``ValueError``, an
            unknown name a ``TypeError``.

    With ``integrator="split"`` ``forces`` holds only the conservative force. ``far_gap`` must be at
    most ``params.social_cutoff`` when given with ``far_every > 1`` (unused, and clipped to it,
    otherwise; the default 0.3 m is clipped too).
    The resolved choices are attributes: ``numerics``, and ``dt``, ``integrator``, ``skin``,
    ``far_every``, ``far_gap``, ``wall_lookup``, ``parallel``, ``threads``, ``reorder``, ``social_exp``,
    ``far_list`` (``reorder`` resolved for this ``N``, ``far_gap`` as used).

    The state lives in typed containers (:mod:`evacgym.sfm.state`); read it through
    :meth:`snapshot`, :meth:`active` and the read-only views ``x, y, vx, vy, ids, stage``.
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
        stages: np.ndarray | None = None,
        initial_speed: str | None = None,
        routing: str | None = None,
        removal_distance: float | None = None,
        reading: "Reading | str | None" = None,
        numerics: "Numerics | Mapping | None" = None,
        **numerics_options,
    ) -> None:
        num = resolve_numerics(numerics, numerics_options, "Simulation")
        if not isinstance(layout, Layout):
            raise TypeError(f"layout must be a Layout, got {type(layout).__name__}")
        self.layout = layout
        self.params = params if params is not None else SFMParams.paper()
        if not isinstance(self.params, SFMParams):
            raise TypeError(f"params must be an SFMParams, got {type(self.params).__name__}")
        # A reading (evacgym.sfm.readings) fixes the paper's unstated choices; None leaves them as given.
        self.reading = get_reading(reading)
        if self.reading is not None:
            if layout.d is not None and layout.placement != self.reading.placement:
                raise ValueError(f"reading {self.reading.name!r} places the vestibule {self.reading.placement!r} but "
                                 f"the layout's is {layout.placement!r}: build it with make_layout(..., "
                                 f"placement={self.reading.placement!r}) or pass a Scenario to simulate()")
            self.params = self.reading.apply(self.params)
            rk = self.reading.sim_kwargs(removal_distance, initial_speed, self.params.agent_cutoff)
            removal_distance, initial_speed = rk["removal_distance"], rk["initial_speed"]
        if initial_speed is None:
            initial_speed = "uniform"
        p = self.params
        self.numerics = num
        self.dt = num.dt
        if routing is None:
            from .families import routing_of

            routing = routing_of(layout)
        rule = routing_code(routing)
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
            self._check_positions(pos)
        n = len(pos)
        if velocities is None:
            vel = random_velocities(rng, n, p.v_d, initial_speed, p.initial_sigma)
        else:
            vel = np.array(velocities, dtype=np.float64)
            if vel.shape != (n, 2) or not np.isfinite(vel).all():
                raise ValueError(f"velocities must be a finite ({n}, 2) array")
        if stages is None:
            stg = infer_stages(layout, pos) if positions is not None else np.zeros(n, dtype=np.int64)
        else:
            stg = np.asarray(stages)
            if stg.shape != (n,) or not np.issubdtype(stg.dtype, np.integer):
                raise ValueError(f"stages must be an integer array of shape ({n},)")
            stg = stg.astype(np.int64)
        if ((stg < 0) | (stg >= layout.n_stages)).any():
            k = int(np.nonzero((stg < 0) | (stg >= layout.n_stages))[0][0])
            raise ValueError(f"stages must be in [0, {layout.n_stages - 1}] (agents may not start evacuated); "
                             f"agent {k} at {pos[k].tolist()} has stage {int(stg[k])}")
        if removal_distance is None:
            removal_distance = p.agent_cutoff
        self.removal_distance = _positive_real("removal_distance", removal_distance, 0.0, 1e3, low_open=False)
        self.parallel = num.parallel
        self.threads = num.threads
        self.integrator = num.integrator
        mode = _int.integrator_code(self.integrator)
        if p.coulomb_mu is not None and self.integrator != "velocity_verlet":
            raise ValueError(f"coulomb_mu (the Coulomb cap on sliding friction) needs integrator='velocity_verlet', "
                             f"got integrator={self.integrator!r}: the split integrator's exact friction decay "
                             "assumes friction linear in the sliding velocity")
        self.skin = num.skin
        self.reorder = bool(n >= 5000) if num.reorder is None else num.reorder
        self.wall_lookup = num.wall_lookup
        self.far_every = num.mts
        far_gap = DEFAULT_FAR_GAP if num.far_gap is None else num.far_gap
        if far_gap > p.social_cutoff and (self.far_every == 1 or num.far_gap is None):
            far_gap = p.social_cutoff  # unused without multiple time stepping, and the default 0.3 m must
            # not refuse a social cutoff below it (runs that passed before are unchanged)
        if far_gap > p.social_cutoff:  # the one numerics check that needs the parameters
            raise ValueError(f"far_gap must be in (0.1, social_cutoff = {p.social_cutoff:g}] m with far_every > 1, "
                             f"got {far_gap!r}")
        self.far_gap = far_gap
        self.social_exp = num.social_exp
        self.far_list = bool(num.far_list and self.far_every > 1)
        self.n_agents = n
        self.initial_positions = pos.copy()
        self.initial_velocities = vel.copy()

        self._settings = make_settings(p, dt=self.dt, skin=self.skin, removal_distance=self.removal_distance,
                                       integrator=mode, parallel=self.parallel, reorder=self.reorder, routing=rule,
                                       far_every=self.far_every, far_gap=self.far_gap,
                                       social_exp=SOCIAL_EXPS.index(self.social_exp), far_list=self.far_list)
        walls = layout.wall_array()
        ag = alloc_agents(n, len(walls))
        ag.x[:] = pos[:, 0]
        ag.y[:] = pos[:, 1]
        ag.vx[:] = vel[:, 0]
        ag.vy[:] = vel[:, 1]
        ag.rad[:] = p.radius
        ag.ids[:] = np.arange(n)
        ag.stage[:] = stg
        self._agents = ag
        self._control = Control(heading_cos=np.ones(n), heading_sin=np.zeros(n), speed_factor=np.ones(n),
                                absolute=np.zeros(n, dtype=np.bool_))
        self._tally = alloc_tally(n)
        self._fault = alloc_fault()

        # Cells no smaller than the neighbour-list reach; margin so that agents walking out
        # stay on the grid until removal (agents off the grid are clamped into border cells,
        # which stays correct, only slower).
        cell = p.agent_cutoff + self.skin
        margin = self.removal_distance + 2 * cell
        self.grid = make_grid(layout.bounds(), cell, margin)
        self.wall_grid = make_grid(layout.bounds(), WALL_CELL, margin)
        seg, nrm, stg_d, ext = layout.door_arrays()
        door_geo = np.zeros((len(seg), 7))
        door_geometry(seg, door_geo)
        empty = np.zeros(1, dtype=np.int64)
        self._geometry = Geometry(
            walls=np.zeros((0, 4)), wall_start=empty, wall_idx=empty, **_grid_fields("wall", self.wall_grid),
            **_grid_fields("cell", self.grid), grid_wall_start=empty, grid_wall_idx=empty, door_seg=seg,
            door_nrm=nrm, door_stage=stg_d, door_exit=ext, door_geo=door_geo,
            stage_doors=stage_doors(stg_d, layout.n_stages), n_stages=int(layout.n_stages),
            wall_group=np.zeros(1, dtype=np.int64))
        big = 1  # pair buffers of the parallel path, sized by _alloc_pairs
        self._scratch = Scratch(
            nb_start=np.zeros(n + 1, dtype=np.int64), nb_j=np.zeros(1, dtype=np.int64), pfx=np.zeros(big),
            pfy=np.zeros(big), pc=np.zeros(big), ci=np.zeros(1, dtype=np.int64), cj=np.zeros(1, dtype=np.int64),
            cfac=np.zeros(1), ctx=np.zeros(1), cty=np.zeros(1),
            cell_start=np.zeros(self.grid.n_cells + 1, dtype=np.int64), cell_items=np.zeros(n, dtype=np.int64),
            agent_cell=np.zeros(n, dtype=np.int64), udx=np.zeros(n), udy=np.zeros(n), wprop=np.zeros((n, 3)),
            flag=np.full(n, -1, dtype=np.int64), ffx=np.zeros(n if self.far_every > 1 else 1),
            ffy=np.zeros(n if self.far_every > 1 else 1), far_start=np.zeros(1, dtype=np.int64),
            far_j=np.zeros(1, dtype=np.int64), xold=np.zeros(n), yold=np.zeros(n))
        self._alloc_pairs(list_capacity(n, p.social_cutoff + self.skin, p.radius))
        self._alloc_contacts(4 * n + 64)
        self.set_walls(walls, layout.wall_group_array())
        _validation.warn_unvalidated(self.integrator, self.dt, p.social_cutoff, mts=self.far_every)

    def _check_positions(self, pos: np.ndarray) -> None:
        """Centres must lie inside the layout's bounds, off every wall line and off every exit
        line: a centre on an exit line (between its jambs) would cross it at the step's start, with
        an evacuation time of no duration (``J = n / 0`` when it is the last to leave)."""
        xmin, xmax, ymin, ymax = self.layout.bounds()
        out = (pos[:, 0] < xmin) | (pos[:, 0] > xmax) | (pos[:, 1] < ymin) | (pos[:, 1] > ymax)
        if out.any():
            k = int(np.nonzero(out)[0][0])
            raise ValueError(f"positions must lie inside the layout's bounds x in [{xmin:g}, {xmax:g}], "
                             f"y in [{ymin:g}, {ymax:g}] m; agent {k} is at {pos[k].tolist()}")
        w = self.layout.wall_array()
        if len(w):
            a, b = w[None, :, :2], w[None, :, 2:]
            u = b - a
            l2 = np.maximum((u * u).sum(-1), 1e-300)
            t = np.clip(((pos[:, None, :] - a) * u).sum(-1) / l2, 0.0, 1.0)
            d = np.hypot(*np.moveaxis(pos[:, None, :] - (a + t[..., None] * u), -1, 0))
            on = d < 1e-9
            if on.any():
                k, s = (int(v) for v in np.argwhere(on)[0])
                raise ValueError(f"positions must be off the wall lines (a centre on a wall has no side); agent "
                                 f"{k} at {pos[k].tolist()} lies on wall segment {s} {w[s].tolist()}")
        geo = getattr(self, "_geometry", None)  # the current door lines (set_door), once built
        seg, nrm, _, ext = self.layout.door_arrays() if geo is None else (geo.door_seg, geo.door_nrm, None,
                                                                          geo.door_exit)
        for j in np.nonzero(ext)[0]:
            x0, y0, x1, y1 = seg[j]
            ux, uy = x1 - x0, y1 - y0
            lat = (pos[:, 0] - x0) * ux + (pos[:, 1] - y0) * uy
            off = (pos[:, 0] - x0) * nrm[j, 0] + (pos[:, 1] - y0) * nrm[j, 1]
            on = (np.abs(off) < 1e-9) & (lat >= 0.0) & (lat <= ux * ux + uy * uy)
            if on.any():
                k = int(np.nonzero(on)[0][0])
                raise ValueError(f"positions must be off the exit lines (a centre on one is neither in nor out); "
                                 f"agent {k} at {pos[k].tolist()} lies on door {int(j)} "
                                 f"{self.layout.doors[j].name!r} {seg[j].tolist()}: start it upstream of the line")

    # ------------------------------------------------------------------ state, read-only
    @property
    def x(self) -> np.ndarray:
        """Centre x of each slot [m] (slots ``0..n_active-1`` are in use; see ``ids``)."""
        return self._agents.x

    @property
    def y(self) -> np.ndarray:
        return self._agents.y

    @property
    def vx(self) -> np.ndarray:
        return self._agents.vx

    @property
    def vy(self) -> np.ndarray:
        return self._agents.vy

    @property
    def fx(self) -> np.ndarray:
        """Force x on each slot at the last evaluation [N] (split: the conservative part)."""
        return self._agents.fx

    @property
    def fy(self) -> np.ndarray:
        return self._agents.fy

    @property
    def rad(self) -> np.ndarray:
        return self._agents.rad

    @property
    def ids(self) -> np.ndarray:
        """Agent id held by each slot."""
        return self._agents.ids

    @property
    def stage(self) -> np.ndarray:
        """Doors crossed by each slot (``n_stages``: evacuated)."""
        return self._agents.stage

    @property
    def t_evac(self) -> np.ndarray:
        """Evacuation time of each agent id [s] (NaN until it leaves)."""
        return self._tally.t_evac

    @property
    def n_stages(self) -> int:
        return self._geometry.n_stages

    @property
    def walls(self) -> np.ndarray:
        """Current wall segments ``(M, 4)`` [m]."""
        return self._geometry.walls

    @property
    def heading_cos(self) -> np.ndarray:
        return self._control.heading_cos

    @property
    def heading_sin(self) -> np.ndarray:
        return self._control.heading_sin

    @property
    def speed_factor(self) -> np.ndarray:
        return self._control.speed_factor

    @property
    def absolute(self) -> np.ndarray:
        return self._control.absolute

    def snapshot(self) -> Snapshot:
        """Copies of the active agents' state, in id order (:class:`Snapshot`); feed it back with
        ``Simulation(layout, positions=s.positions[s.inside], velocities=..., stages=...)``."""
        n = self.n_active
        a = self._agents
        order = np.argsort(a.ids[:n], kind="stable")
        return Snapshot(time=self.time, ids=a.ids[:n][order].copy(),
                        positions=np.column_stack([a.x[:n], a.y[:n]])[order],
                        velocities=np.column_stack([a.vx[:n], a.vy[:n]])[order],
                        stages=a.stage[:n][order].copy(), n_stages=self.n_stages)

    def set_state(self, ids: np.ndarray, *, positions: np.ndarray | None = None,
                  velocities: np.ndarray | None = None) -> None:
        """Move or re-launch active agents ``ids``: new ``positions`` ``(k, 2)`` [m] (inside the
        bounds, off wall lines; stages are kept) and/or ``velocities`` ``(k, 2)`` [m/s]; forces
        are recomputed."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        n = self.n_active
        slot_of = {int(a): s for s, a in enumerate(self._agents.ids[:n])}
        missing = [int(a) for a in ids if int(a) not in slot_of]
        if missing:
            raise ValueError(f"ids must be active agents; not active: {missing[:5]}")
        slots = np.array([slot_of[int(a)] for a in ids], dtype=np.int64)
        if positions is not None:
            pos = np.asarray(positions, dtype=np.float64)
            if pos.shape != (len(ids), 2) or not np.isfinite(pos).all():
                raise ValueError(f"positions must be a finite ({len(ids)}, 2) array")
            self._check_positions(pos)
            self._agents.x[slots] = pos[:, 0]
            self._agents.y[slots] = pos[:, 1]
        if velocities is not None:
            vel = np.asarray(velocities, dtype=np.float64)
            if vel.shape != (len(ids), 2) or not np.isfinite(vel).all():
                raise ValueError(f"velocities must be a finite ({len(ids)}, 2) array")
            self._agents.vx[slots] = vel[:, 0]
            self._agents.vy[slots] = vel[:, 1]
        self._forces()

    def stats(self) -> dict[str, float]:
        """Work counters: steps, agent-steps, neighbour-list builds, listed pairs and contacts (at
        the last build / evaluation), active and evacuated agents, and ``max_step_m``, the
        largest distance any agent moved in one step so far [m]."""
        t = self._tally
        return {"steps": int(t.step[0]), "agent_steps": int(t.agent_steps[0]), "rebuilds": int(t.rebuilds[0]),
                "pairs": int(t.pairs[0]), "contacts": int(t.contacts[0]), "active": int(t.active[0]),
                "evacuated": int(t.evacuated[0]), "max_step_m": float(t.max_step[0])}

    # ----------------------------------------------------------------- geometry updates
    def set_walls(self, walls: np.ndarray, groups: np.ndarray | None = None) -> None:
        """Replace the wall segments ``(M, 4)`` [m] (e.g. a sliding door panel) and recompute forces.

        ``groups``: ``(M,)`` wall-group codes (``geometry.WALL_GROUPS``: 0 room, 1 exit, 2 panel);
        by default a kept or sliding wall keeps its group and a new wall is a panel (2).
        """
        walls = np.ascontiguousarray(walls, dtype=np.float64).reshape(-1, 4)
        if not np.isfinite(walls).all():
            raise ValueError("walls must be finite")
        old = self._geometry.walls
        side = np.zeros((self.n_agents, max(len(walls), 1)), dtype=np.int64)
        same = _same_lines(old, walls)
        if groups is None:
            grp = np.full(max(len(walls), 1), 2, dtype=np.int64)
            old_grp = self._geometry.wall_group
            for k, j in same:
                grp[k] = old_grp[j]
        else:
            grp = np.array(groups, dtype=np.int64).reshape(-1)
            if grp.shape != (len(walls),) or ((grp < 0) | (grp > 2)).any():
                raise ValueError(f"groups must be {len(walls)} wall-group codes in [0, 2]")
            grp = np.concatenate([grp, np.zeros(max(0, 1 - len(grp)), dtype=np.int64)])
        for k, j in same:
            side[:, k] = self._agents.wall_side[:, j]  # the agents stay on their side of a kept/sliding wall
        self._agents = self._agents._replace(wall_side=side)
        # walls per cell of the agent grid (overlap measurement) and of the wall grid (forces)
        gs, gi = wall_cells(walls, self.grid, self.params.wall_cutoff)
        if self.wall_lookup == "cells":
            ws, wi = wall_cells(walls, self.wall_grid, self.params.wall_cutoff)
            wgrid = _grid_fields("wall", self.wall_grid)
        else:  # one cell holding every wall
            ws, wi = np.array([0, len(walls)], dtype=np.int64), np.arange(len(walls), dtype=np.int64)
            wgrid = {"wall_x0": -1e9, "wall_y0": -1e9, "wall_inv": 1e-12, "wall_nx": 1, "wall_ny": 1}
        self._geometry = self._geometry._replace(walls=walls, wall_start=ws, wall_idx=wi, grid_wall_start=gs,
                                                 grid_wall_idx=gi, wall_group=grp, **wgrid)
        if self.routing == "field":  # the walking distance follows the walls
            self._build_field()
        self._forces()

    def slide_walls(self, walls: np.ndarray, doors: np.ndarray | None = None) -> None:
        """What ``set_walls(walls)`` and then ``set_door(k, doors[k])`` for each changed door line
        do, in one compiled call that releases the GIL (a vector env steps many scenes on threads):
        the same wall groups, wall-side memory, cell lists, door lines and (``routing="field"``)
        floor field, and one force refresh, so the state after it is bit for bit that of those calls.

        ``walls``: ``(M, 4)`` segments [m], finite (not checked here: the caller builds them, e.g.
        :func:`evacgym.envs._doors.leaf_walls`); ``doors``: ``(K, 4)`` door lines [m] in
        ``layout.doors`` order, or ``None`` to keep them.
        """
        walls = np.ascontiguousarray(walls, dtype=np.float64).reshape(-1, 4)
        geo = self._geometry
        g, wg = self.grid, self.wall_grid
        cells = self.wall_lookup == "cells"
        side, grp, gs, gi, ws, wi = _slide_walls(geo.walls, walls, geo.wall_group, self._agents.wall_side,
                                                 slide_grids(g, wg, self.params.wall_cutoff), cells)
        if cells:
            wgrid = _grid_fields("wall", wg)
        else:  # one cell holding every wall (as set_walls)
            wgrid = {"wall_x0": -1e9, "wall_y0": -1e9, "wall_inv": 1e-12, "wall_nx": 1, "wall_ny": 1}
        self._agents = self._agents._replace(wall_side=side)
        self._geometry = geo._replace(walls=walls, wall_start=ws, wall_idx=wi, grid_wall_start=gs, grid_wall_idx=gi,
                                      wall_group=grp, **wgrid)
        if self.routing == "field":  # from the door lines before the move, as set_walls then set_door do
            self._build_field_released()
        if doors is not None:
            _set_doors(self._geometry.door_seg, np.ascontiguousarray(doors, dtype=np.float64), self._geometry.door_geo)
        if self.parallel:
            self._forces()
            return
        while True:  # _forces, with the GIL released
            _refresh(self._agents, self._control, self._geometry, self._scratch, self._settings, self._tally)
            if not self._grow():
                return

    def step_compiled(self, kernel, *args) -> None:
        """Advance with a compiled ``kernel(agents, control, geometry, scratch, settings, tally,
        fault, *args) -> (code, agents, geometry)`` that steps this (serial) simulation and may
        install new walls as :meth:`slide_walls` does (a door control env's leaf moves between
        chunks: :func:`evacgym.envs._doors.run_interval`). ``code`` 0: done; 1: a buffer must
        grow (it is grown and the kernel called again, which must resume); 2: a guard failed,
        raised as :meth:`step` raises it. The returned state replaces this simulation's."""
        if self.parallel:
            raise ValueError("step_compiled needs a serial simulation (parallel=False)")
        while True:
            code, self._agents, self._geometry = kernel(self._agents, self._control, self._geometry, self._scratch,
                                                        self._settings, self._tally, self._fault, *args)
            if code != 1 or not self._grow():
                break
        if self._fault.code[0] != FAULT_NONE:
            self._raise()

    def measure_boxes(self, boxes: np.ndarray, sites: tuple, band: float = 1.5
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """An env's measurements in one compiled call that releases the GIL
        (:func:`evacgym.sfm.measure.observe`): ``(overlaps, counts, blocks)`` with the overlaps [m]
        of the agents inside in slot order (``overlaps()[inside_mask()]``), the agents inside each
        of ``boxes`` ``(B, 4)`` (``xmin, xmax, ymin, ymax`` [m]; ``count / area`` is
        :meth:`density`) and the minimal blocking cluster at each site of ``sites``
        (:func:`evacgym.sfm.measure.sites_arrays`; :meth:`blocking` with ``band`` [m])."""
        g, s, geo = self.grid, self._scratch, self._geometry
        return observe(self.n_active, self.x, self.y, self.rad, self.stage, self.n_stages,
                       (float(g.x0), float(g.y0), 1.0 / g.size, int(g.nx), int(g.ny)),
                       (s.cell_start, s.cell_items, s.agent_cell), (geo.walls, geo.grid_wall_start, geo.grid_wall_idx),
                       boxes, tuple(sites), float(band))

    def _build_field_released(self) -> None:
        """:meth:`_build_field` (the same arrays, bit for bit: the same kernels of
        :func:`~evacgym.sfm.floor_field.build_floor_field` in the same order) in one compiled call
        that releases the GIL, so that the envs of a vector env rebuild their fields in parallel."""
        from .floor_field import FIELD_SPACING, FloorField

        geo = self._geometry
        exits = np.ascontiguousarray(geo.door_seg[geo.door_exit], dtype=np.float64).reshape(-1, 4)
        xmin, xmax, ymin, ymax = self.layout.bounds()
        m = self.removal_distance + 1.0
        x0, x1, y0, y1 = map(float, (xmin - m, xmax + m, ymin - m, ymax + m))
        h = float(FIELD_SPACING)
        nx = int(math.ceil((x1 - x0) / h)) + 1
        ny = int(math.ceil((y1 - y0) / h)) + 1
        if not len(exits):
            raise ValueError("a floor field needs at least one target (an open exit)")
        T, ex, ey, ok = _field_arrays(geo.walls, exits, x0, y0, h, nx, ny, float(self.params.radius), 0.2)
        if not ok:
            raise ValueError("no exit cell is free of walls at this spacing: lower spacing")
        ff = FloorField(x0, y0, h, T, ex, ey)
        self.floor_field = ff
        self._geometry = geo._replace(field_ex=ff.ex, field_ey=ff.ey, field_x0=ff.ox, field_y0=ff.oy, field_h=ff.h)

    def _build_field(self) -> None:
        """The floor field of the current walls towards the exits (``routing="field"``)."""
        from .floor_field import FIELD_SPACING, build_floor_field

        geo = self._geometry
        exits = geo.door_seg[geo.door_exit]
        xmin, xmax, ymin, ymax = self.layout.bounds()
        m = self.removal_distance + 1.0  # agents past an exit walk along its normal, off the field
        ff = build_floor_field(walls=geo.walls, targets=exits, bounds=(xmin - m, xmax + m, ymin - m, ymax + m),
                               spacing=FIELD_SPACING, clearance=self.params.radius)
        self.floor_field = ff
        self._geometry = geo._replace(field_ex=ff.ex, field_ey=ff.ey, field_x0=ff.ox, field_y0=ff.oy, field_h=ff.h)

    def set_door(self, index: int, segment: tuple[float, float, float, float]) -> None:
        """Move door ``index``'s line to ``segment = (x0, y0, x1, y1)`` [m] (e.g. the part of a
        vestibule door a sliding panel leaves open). Routing aims at it and crossings are counted
        between its new jambs; the normal and stage stay. Walls are not changed (see
        :meth:`set_walls`)."""
        geo = self._geometry
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < len(geo.door_seg):
            raise ValueError(f"door index must be an integer in [0, {len(geo.door_seg)}), got {index!r}")
        seg = np.asarray(segment, dtype=np.float64)
        if seg.shape != (4,) or not np.isfinite(seg).all() or np.hypot(seg[2] - seg[0], seg[3] - seg[1]) <= 0:
            raise ValueError("segment must be four finite numbers with distinct end points")
        geo.door_seg[index] = seg
        door_geometry(geo.door_seg, geo.door_geo)
        self._forces()

    @property
    def door_segments(self) -> np.ndarray:
        """Current door lines ``(K, 4)`` [m] (a copy), in ``layout.doors`` order."""
        return self._geometry.door_seg.copy()

    def set_desire(self, heading: np.ndarray | None = None, speed_factor: np.ndarray | None = None,
                   *, absolute: bool | np.ndarray = False) -> None:
        """Override desired velocities per agent id (for multi-agent control).

        ``heading`` [rad] rotates the routed direction ``ê_d`` (``absolute=False``) or replaces it
        by ``(cos, sin)`` of the heading (``absolute=True``); ``speed_factor`` scales ``v_d``.
        Takes effect from the next step (forces are recomputed now).
        """
        c = self._control
        if heading is not None:
            h = np.asarray(heading, dtype=np.float64)
            if h.shape != (self.n_agents,) or not np.isfinite(h).all():
                raise ValueError(f"heading must be a finite array of shape ({self.n_agents},)")
            c.heading_cos[:] = np.cos(h)
            c.heading_sin[:] = np.sin(h)
        if speed_factor is not None:
            s = np.asarray(speed_factor, dtype=np.float64)
            if s.shape != (self.n_agents,) or not np.isfinite(s).all() or (s < 0).any():
                raise ValueError(f"speed_factor must be a finite, non-negative array of shape ({self.n_agents},)")
            c.speed_factor[:] = s
        c.absolute[:] = absolute
        self._forces()

    # -------------------------------------------------------------------- buffers
    def _alloc_pairs(self, cap: int) -> None:
        big = cap if self.parallel else 1
        far = self._settings.far_list  # the far list may hold every pair of the half list
        self._scratch = self._scratch._replace(
            nb_start=np.zeros(self.n_agents + 1, dtype=np.int64), nb_j=np.zeros(cap, dtype=np.int64),
            pfx=np.zeros(big), pfy=np.zeros(big), pc=np.zeros(big),
            far_start=np.zeros(self.n_agents + 1 if far else 1, dtype=np.int64),
            far_j=np.zeros(cap if far else 1, dtype=np.int64))

    def _alloc_contacts(self, cap: int) -> None:
        self._scratch = self._scratch._replace(
            ci=np.zeros(cap, dtype=np.int64), cj=np.zeros(cap, dtype=np.int64), cfac=np.zeros(cap),
            ctx=np.zeros(cap), cty=np.zeros(cap))

    def _grow(self) -> bool:
        """Grow what the last kernel call asked for; False if it asked for nothing."""
        t = self._tally
        if t.need_pairs[0] > 0:
            self._alloc_pairs(int(t.need_pairs[0] * 1.3) + 64)
        elif t.need_contacts[0] > 0:
            self._alloc_contacts(int(t.need_contacts[0] * 1.3) + 64)
        else:
            return False
        t.need_pairs[0] = t.need_contacts[0] = 0
        return True

    def _set_threads(self) -> None:
        if self.threads is not None and self.parallel:
            import numba

            numba.set_num_threads(self.threads)

    @property
    def memory_bytes(self) -> int:
        """Bytes held by the engine's arrays (per-agent, per-pair, geometry)."""
        parts = (self._agents, self._control, self._geometry, self._scratch, self._tally, self._fault)
        return int(sum(v.nbytes for part in parts for v in part if isinstance(v, np.ndarray)))

    def _forces(self) -> None:
        """Rebuild the neighbour list and evaluate the forces at the current state."""
        self._set_threads()
        while True:
            _int.refresh(self._agents, self._control, self._geometry, self._scratch, self._settings, self._tally)
            if not self._grow():
                return

    # ----------------------------------------------------------------------- stepping
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self._tally.step[0]) * self.dt

    @property
    def n_active(self) -> int:
        """Agents still simulated (inside, or evacuated but not yet removed)."""
        return int(self._tally.active[0])

    @property
    def n_evacuated(self) -> int:
        return int(self._tally.evacuated[0])

    @property
    def steps(self) -> int:
        return int(self._tally.step[0])

    @property
    def agent_steps(self) -> int:
        return int(self._tally.agent_steps[0])

    def step(self, n_steps: int = 1, *, stop_at_evacuated: int | None = None) -> int:
        """Advance ``n_steps`` steps (fewer if ``stop_at_evacuated`` agents have left).

        Returns the steps taken. Raises :class:`SimulationError` if a guard fails.
        """
        if isinstance(n_steps, (bool, np.bool_)) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ValueError(f"n_steps must be an integer >= 0, got {n_steps!r}")
        if stop_at_evacuated is None:
            target = self.n_agents + 1
        elif isinstance(stop_at_evacuated, (bool, np.bool_)) or not isinstance(stop_at_evacuated, (int, np.integer)):
            raise ValueError(f"stop_at_evacuated must be an integer or None, got {stop_at_evacuated!r}")
        else:
            target = int(stop_at_evacuated)
        self._set_threads()
        taken = 0
        n_steps = int(n_steps)
        while True:
            taken += _int.advance(self._agents, self._control, self._geometry, self._scratch, self._settings,
                                  self._tally, self._fault, n_steps - taken, target)
            if not self._grow():
                break
        if self._fault.code[0] != FAULT_NONE:
            self._raise()
        return int(taken)

    def _raise(self) -> None:
        f = self._fault
        code, agent, step = int(f.code[0]), int(f.agent[0]), int(f.step[0])
        t = step * self.dt
        slot = int(np.nonzero(self.ids[: self.n_active] == agent)[0][0])
        where = f"at step {step} (t = {t:.4f} s), agent {agent} at ({self.x[slot]:.3f}, {self.y[slot]:.3f}) m"
        speed = math.hypot(self.vx[slot], self.vy[slot])
        wall = other = -1
        kind = FAULT_KINDS[code]
        if code == FAULT_NONFINITE:
            msg = f"non-finite position or velocity {where}"
        elif code == FAULT_SPEED:
            msg = (f"speed {speed:.3g} m/s above the bound {self.params.speed_limit:g} m/s {where}; "
                   f"dt = {self.dt:g} s is probably too large")
        elif code == FAULT_OVERLAP:
            other = int(f.other[0])
            msg = (f"agents {agent} and {other} overlap by {self._tally.max_overlap[0]:.3g} m, above max_overlap = "
                   f"{self.params.overlap_limit:g} m, {where}; the crowd is compressed beyond the model's "
                   f"range (v_d too high or dt too large)")
        else:
            wall = int(f.wall[0])
            msg = f"agent pushed through wall segment {wall} {self.walls[wall].tolist()} {where}"
        raise SimulationError(msg, kind=kind, step=step, time=t, agent=agent, wall=wall, other=other)

    # -------------------------------------------------------------------- observation
    def active(self) -> dict[str, np.ndarray]:
        """Copies of the active agents' ``id, x, y, vx, vy, stage``, in slot order."""
        n = self.n_active
        a = self._agents
        return {
            "id": a.ids[:n].copy(), "x": a.x[:n].copy(), "y": a.y[:n].copy(),
            "vx": a.vx[:n].copy(), "vy": a.vy[:n].copy(), "stage": a.stage[:n].copy(),
        }

    def inside_mask(self) -> np.ndarray:
        """Over active slots: agents not yet evacuated."""
        return self.stage[: self.n_active] < self.n_stages

    def overlaps(self) -> np.ndarray:
        """Overlap ``o_i`` [m] of each active slot."""
        n = self.n_active
        out = np.zeros(n)
        g = self.grid
        s = self._scratch
        geo = self._geometry
        build_cells(self.x, self.y, n, g.x0, g.y0, 1.0 / g.size, g.nx, g.ny, s.cell_start, s.cell_items,
                    s.agent_cell)
        overlaps(n, self.x, self.y, self.rad, s.cell_start, s.cell_items, s.agent_cell, g.nx, g.ny, geo.walls,
                 geo.grid_wall_start, geo.grid_wall_idx, out)
        return out

    def density(self, region: Region) -> float:
        """Agents inside (not evacuated) per m² in ``region``."""
        n = self.n_active
        m = self.inside_mask() & region.contains(self.x[:n], self.y[:n])
        return float(m.sum()) / region.area

    def blocking(self, site: BlockingSite, *, band: float = 1.5, contact_tol: float = 0.0,
                 touch_tol: float = 0.0) -> int:
        """Size of the minimal blocking cluster at ``site`` (0 if none); see :mod:`.measure`."""
        band = _positive_real("band", band, 0.0, 1e3)
        line, nrm, pieces, side = site_arrays(site)
        return int(blocking_cluster(self.n_active, self.x, self.y, self.rad, self.stage, self.n_stages,
                                    line, nrm, pieces, side, band, contact_tol, touch_tol))


def _grid_fields(prefix: str, grid: Grid) -> dict:
    """The :class:`Geometry` fields of a grid: origin, inverse cell side, cells."""
    return {f"{prefix}_x0": float(grid.x0), f"{prefix}_y0": float(grid.y0), f"{prefix}_inv": 1.0 / grid.size,
            f"{prefix}_nx": int(grid.nx), f"{prefix}_ny": int(grid.ny)}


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
    interval = _positive_real(name, interval, 0.0, 1e5)
    k = round(interval / dt)
    if k < 1 or abs(k * dt - interval) > 1e-9 * max(interval, 1.0):
        raise ValueError(f"{name} ({interval} s) must be a positive multiple of dt ({dt} s)")
    return k


class Evacuation:
    """One measured evacuation: a :class:`Simulation` and the sampling :func:`simulate` does.

    :func:`simulate` drives one; :func:`evacgym.sfm.batch.simulate_many` drives many through one
    compiled call. The arguments are those of :func:`simulate`.
    """

    def __init__(self, scene: Scenario | Layout, *, seed: int | None = 0, params: SFMParams | None = None,
                 n_agents: int | None = None, time_limit: float = 300.0, evac_fraction: float = 0.9,
                 sample_interval: float = 0.5, measure: Iterable[str] = MEASUREMENTS, record: bool = False,
                 blocking_band: float = 1.5, **sim_kwargs) -> None:
        layout, scenario = _as_layout(scene)
        reading = get_reading(sim_kwargs.get("reading"))
        if reading is not None and scenario is not None and layout.placement != reading.placement:
            layout = scenario.build_layout(placement=reading.placement)
        params = scenario_params(scenario, params)
        if n_agents is None:
            n_agents = scenario.n_agents if scenario is not None else 200
        measure = tuple(measure)
        for m in measure:
            if m not in MEASUREMENTS:
                raise ValueError(f"measure entries must be among {MEASUREMENTS}, got {m!r}")
        time_limit = _positive_real("time_limit", time_limit, 0.0, 1e5)
        evac_fraction = _positive_real("evac_fraction", evac_fraction, 0.0, 1.0)
        self.blocking_band = _positive_real("blocking_band", blocking_band, 0.0, 1e3)
        self.sim = sim = Simulation(layout, params, seed=seed, n_agents=n_agents, **sim_kwargs)
        params = sim.params  # with the reading's options
        self.layout, self.params, self.seed, self.record = layout, params, seed, bool(record)
        # the validation domain of the run (evacgym.sfm.validation.check_run): the named reading its options equal
        self.reading_name = _validation.run_reading(
            sim.reading, params, sim.removal_distance,
            sim.reading.initial_speed if sim.reading is not None else (sim_kwargs.get("initial_speed") or "uniform"),
            layout.placement if layout.d is not None else None)
        self.k = _sample_steps(sample_interval, sim.dt, "sample_interval")
        self.n_target = max(1, math.ceil(evac_fraction * sim.n_agents - 1e-9))
        self.max_steps = int(math.ceil(time_limit / sim.dt - 1e-9))
        self.time_limit = time_limit
        self.inner = layout.regions.get("inner_vestibule")
        self.do_density = "density" in measure and self.inner is not None
        self.do_overlap = "overlap" in measure
        self.do_block = "blocking" in measure
        self.sites = layout.blocking_sites if self.do_block else ()
        self.times: list[float] = []
        self.dens: list[float] = []
        self.over: list[float] = []
        self.blocks: dict[str, list[int]] = {s.name: [] for s in self.sites}
        self.traj: list[tuple] = []
        self.wall_time_s = 0.0

    @property
    def done(self) -> bool:
        """Whether the run is over (its target left or the time limit reached)."""
        return self.sim.n_evacuated >= self.n_target or self.sim.steps >= self.max_steps

    def steps_to_sample(self) -> int:
        """Steps to the next sample time (or the time limit)."""
        s = self.sim.steps
        return min(self.k - s % self.k, self.max_steps - s)

    def sample(self) -> None:
        """Take the measurements if the run stands at a sample time (call after each advance)."""
        sim = self.sim
        if sim.steps % self.k or sim.n_evacuated >= self.n_target:
            return  # stopped between samples: the run is over
        self.times.append(sim.time)
        inside = sim.inside_mask()
        if self.do_density:
            self.dens.append(sim.density(self.inner))
        if self.do_overlap:
            o = sim.overlaps()[inside]
            self.over.append(float(o.mean()) if len(o) else 0.0)
        for s in self.sites:
            self.blocks[s.name].append(sim.blocking(s, band=self.blocking_band))
        if self.record:
            a = sim.active()
            mk = a["stage"] < sim.n_stages
            self.traj.append((np.full(mk.sum(), sim.time), a["id"][mk], a["x"][mk], a["y"][mk], a["vx"][mk],
                              a["vy"][mk]))

    def run(self, progress: bool = False) -> EvacuationResult:
        """Run to the end and return the result."""
        sim = self.sim
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=round(self.time_limit, 1), unit="s sim", desc=f"{self.layout.name} evacuation",
                       leave=False)
        t0 = _time.perf_counter()
        while not self.done:
            sim.step(self.steps_to_sample(), stop_at_evacuated=self.n_target)
            if bar is not None:
                bar.update(round(sim.time - bar.n, 1))
            self.sample()
        self.wall_time_s += _time.perf_counter() - t0
        if bar is not None:
            bar.close()
        return self.result()

    def result(self) -> EvacuationResult:
        """The :class:`EvacuationResult` of the run so far."""
        sim, layout, params = self.sim, self.layout, self.params
        n_target = self.n_target
        finished = sim.n_evacuated >= n_target
        flow = None
        if finished:
            t_e = float(np.sort(sim.t_evac[np.isfinite(sim.t_evac)])[n_target - 1])
            flow = n_target / t_e
        block_arr = {name: np.array(v, dtype=np.int64) for name, v in self.blocks.items()}
        p_block: dict[str, float] = {}
        if self.do_block and self.times:
            for kind in BLOCK_KINDS:
                names = [s.name for s in self.sites if s.kind == kind]
                if names:
                    any_block = np.any(np.stack([block_arr[nm] > 0 for nm in names]), axis=0)
                    p_block[kind] = float(any_block.mean())
        trajectory = None
        if self.record:
            traj = self.traj
            cols = [np.concatenate(c) for c in zip(*traj)] if traj else [np.zeros(0)] * 6
            trajectory = Trajectory(*cols)
            trajectory.agent = trajectory.agent.astype(np.int64)
        dens, over = self.dens, self.over
        max_step_m = sim.stats()["max_step_m"]
        validated, validation = _validation.check_run(sim.integrator, sim.dt, params.social_cutoff, max_step_m,
                                                      params.B, mts=sim.far_every, reading=self.reading_name,
                                                      family=_validation.family_of(layout),
                                                      n_agents=sim.n_agents, v_d=params.v_d)
        return EvacuationResult(
            finished=finished,
            flow=flow,
            n_agents=sim.n_agents,
            n_target=n_target,
            evacuated=sim.n_evacuated,
            t_evac=sim.t_evac.copy(),
            t_end=sim.time,
            dt=sim.dt,
            seed=self.seed,
            layout=layout.name,
            d=layout.d,
            w=layout.w,
            v_d=params.v_d,
            sample_times=np.array(self.times),
            inner_density=np.array(dens),
            mean_inner_density=float(np.mean(dens)) if dens else None,
            overlap=np.array(over),
            mean_overlap=float(np.mean(over)) if over else None,
            blocking=block_arr,
            p_block=p_block,
            steps=sim.steps,
            agent_steps=sim.agent_steps,
            wall_time_s=self.wall_time_s,
            trajectory=trajectory,
            validated=validated,
            max_step_m=max_step_m,
            design=dict(layout.design),
            options={"routing": sim.routing, "integrator": sim.integrator, "skin": sim.skin,
                     "social_cutoff": params.social_cutoff, "validation": validation,
                     **({"far_every": sim.far_every, "far_gap": sim.far_gap} if sim.far_every > 1 else {}),
                     **({"social_exp": sim.social_exp} if sim.social_exp != "libm" else {}),
                     **({"far_list": True} if sim.far_list and sim.far_every > 1 else {}),
                     **({"reading": sim.reading.name} if sim.reading is not None else {})},
        )


def simulate(
    scene: Scenario | Layout,
    *,
    seed: int | None = 0,
    params: SFMParams | None = None,
    n_agents: int | None = None,
    numerics: "Numerics | Mapping | None" = None,
    reading: "Reading | str | None" = None,
    time_limit: float = 300.0,
    evac_fraction: float = 0.9,
    sample_interval: float = 0.5,
    measure: Iterable[str] = MEASUREMENTS,
    record: bool = False,
    blocking_band: float = 1.5,
    progress: bool = False,
    **options,
) -> EvacuationResult:
    """Run one evacuation until ``evac_fraction`` of the agents left or ``time_limit`` [s].

    Args:
        scene: a :class:`Scenario` (which also sets ``v_d`` and ``n_agents``) or a :class:`Layout`.
        seed: seed of the initial condition.
        params: model parameters; default the paper's at the scenario's ``v_d`` (with a
            :class:`Scenario`, ``params.v_d`` must equal its ``v_d``).
        n_agents: overrides the scenario's ``n_agents`` (default 200 for a bare layout).
        numerics: the numerical choices (:class:`~evacgym.sfm.numerics.Numerics` or a dict of its
            fields); default ``Numerics()``: the ``split`` integrator at ``DEFAULT_DT`` = 1e-3 s.
            The paper's setting is ``Numerics.paper()`` (velocity Verlet, ``dt = PAPER_DT``).
        reading: a named reading of the paper's unstated choices (:mod:`evacgym.sfm.readings`:
            ``"spec"``, ``"paper-literal"``, ...), a :class:`~evacgym.sfm.readings.Reading` or a
            reading JSON path; ``None`` (default) leaves the options as given. With a
            :class:`Scenario` the reading's vestibule placement builds the layout.
        time_limit: simulated time after which the run stops unfinished [s].
        evac_fraction: fraction of the agents that must leave, in ``(0, 1]``.
        sample_interval: time between measurements [s], a multiple of ``dt``.
        measure: which of ``MEASUREMENTS`` to take every ``sample_interval`` seconds.
        record: keep positions and velocities at every sample (:class:`Trajectory`).
        blocking_band: how far upstream of a site's line agents are candidates [m].
        progress: show a tqdm bar over simulated time.
        **options: keywords of :class:`Simulation`: the modelling choices ``routing``,
            ``removal_distance`` [m], ``initial_speed``, and the initial state ``positions`` [m],
            ``velocities`` [m/s], ``stages``; and the historical numerics keywords ``dt`` [s],
            ``integrator``, ``skin`` [m], ``far_every``, ``far_gap`` [m], ``wall_lookup``,
            ``parallel``, ``threads``, ``reorder``, ``social_exp``, ``far_list`` (fields of
            :class:`Numerics`, folded into ``numerics``; a contradiction is a ``ValueError``).
            :func:`simulate_options` lists them all with their types; an unknown name is a
            ``TypeError``.

    Returns:
        :class:`EvacuationResult`; when the time limit is hit, ``finished`` is False and ``flow`` None.
    """
    _check_options("simulate", options)
    numerics = resolve_numerics(numerics, {k: options.pop(k) for k in NUMERICS_FIELDS if k in options}, "simulate")
    run = Evacuation(scene, seed=seed, params=params, n_agents=n_agents, time_limit=time_limit,
                     evac_fraction=evac_fraction, sample_interval=sample_interval, measure=measure, record=record,
                     blocking_band=blocking_band, numerics=numerics, reading=reading, **options)
    return run.run(progress)


def _keywords(fn) -> dict[str, str]:
    """Keyword parameter name -> annotation text of ``fn`` (no ``self``, positional-only or ``**``)."""
    import inspect

    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return {n: str(p.annotation) for n, p in inspect.signature(fn).parameters.items()
            if p.kind in kinds and n not in ("self", "scene", "layout")}


def simulate_options() -> dict[str, str]:
    """Every keyword :func:`simulate` accepts -> its annotation text (``"float"``, ``"int | None"``,
    ...): its own parameters, :class:`Simulation`'s (which it forwards) and the fields of
    :class:`~evacgym.sfm.numerics.Numerics` by name (the flat form of ``numerics=``, which is left
    out: a setting has one spelling). What a sweep may set as an engine option."""
    from dataclasses import fields

    out = {k: v for k, v in _keywords(simulate).items() if k != "numerics"}
    for k, v in _keywords(Simulation.__init__).items():
        out.setdefault(k, v)
    out.pop("numerics", None)
    for f in fields(Numerics):
        out.setdefault(f.name, str(f.type))
    return out


def _check_options(where: str, options: Mapping) -> None:
    """A one-line ``TypeError`` naming the keywords that are not among :func:`simulate_options`."""
    known = simulate_options()
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise TypeError(f"{where}() got unknown keyword(s) {', '.join(map(repr, unknown))}; known: "
                        f"{', '.join(sorted(known))}")


# The compiled in-place wall update of Simulation.slide_walls (the cell-list kernel of neighbours).
from .neighbours import _wall_cells  # noqa: E402


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _wall_csr(walls, x0, y0, size, nx, ny, cutoff):
    """:func:`evacgym.sfm.neighbours.wall_cells` in compiled code: ``(start, index)``."""
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    _wall_cells(walls, x0, y0, size, nx, ny, cutoff, start, np.zeros(0, dtype=np.int64), False)
    start = np.cumsum(start)
    index = np.zeros(start[-1], dtype=np.int64)
    _wall_cells(walls, x0, y0, size, nx, ny, cutoff, start, index, True)
    return start, index



def slide_grids(grid, wall_grid, wall_cutoff: float) -> np.ndarray:
    """The ``grids`` argument of :func:`_slide_walls` (and of the door kernels): float64 ``(11,)``,
    ``x0, y0, size, nx, ny`` of ``grid`` and of ``wall_grid``, then ``wall_cutoff`` [m]."""
    return np.array([grid.x0, grid.y0, grid.size, grid.nx, grid.ny, wall_grid.x0, wall_grid.y0, wall_grid.size,
                     wall_grid.nx, wall_grid.ny, wall_cutoff], dtype=np.float64)

@nb.njit(cache=True, nogil=True, error_model="numpy")
def _slide_walls(old, new, old_grp, old_side, grids, cells):
    """The compiled part of :meth:`Simulation.slide_walls`: wall groups and side memory carried
    over as :func:`_same_lines` pairs them (an identical wall: the last identical old one; else a
    wall at the same index on the same oriented line) and the two cell lists. ``grids``: float64
    ``(11,)``: ``x0, y0, size, nx, ny`` of the agent grid, the same of the wall grid, the wall
    cutoff [m] (:func:`slide_grids`)."""
    gx0, gy0, gsize, gnx, gny = grids[0], grids[1], grids[2], int(grids[3]), int(grids[4])
    wx0, wy0, wsize, wnx, wny = grids[5], grids[6], grids[7], int(grids[8]), int(grids[9])
    cutoff = grids[10]
    m = new.shape[0]
    mo = old.shape[0]
    n = old_side.shape[0]
    side = np.zeros((n, max(m, 1)), dtype=np.int64)
    grp = np.full(max(m, 1), 2, dtype=np.int64)
    for k in range(m):
        j = -1
        for jj in range(mo - 1, -1, -1):  # the dict of _same_lines keeps the last identical wall
            if old[jj, 0] == new[k, 0] and old[jj, 1] == new[k, 1] and old[jj, 2] == new[k, 2] \
                    and old[jj, 3] == new[k, 3]:
                j = jj
                break
        if j < 0 and k < mo:
            ux = old[k, 2] - old[k, 0]
            uy = old[k, 3] - old[k, 1]
            vx = new[k, 2] - new[k, 0]
            vy = new[k, 3] - new[k, 1]
            lu = math.hypot(ux, uy)
            if lu > 0 and ux * vx + uy * vy > 0:
                c0 = abs(ux * (new[k, 1] - old[k, 1]) - uy * (new[k, 0] - old[k, 0])) / lu
                c1 = abs(ux * (new[k, 3] - old[k, 1]) - uy * (new[k, 2] - old[k, 0])) / lu
                if c0 < 1e-9 and c1 < 1e-9:
                    j = k
        if j >= 0:
            grp[k] = old_grp[j]
            for i in range(n):
                side[i, k] = old_side[i, j]
    gs, gi = _wall_csr(new, gx0, gy0, gsize, gnx, gny, cutoff)
    if cells:
        ws, wi = _wall_csr(new, wx0, wy0, wsize, wnx, wny, cutoff)
    else:
        ws = np.array([0, m], dtype=np.int64)
        wi = np.arange(m).astype(np.int64)
    return side, grp, gs, gi, ws, wi


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _set_doors(door_seg, new_doors, door_geo):
    """Copy the door lines ``new_doors`` into ``door_seg`` and redo their geometry if one changed."""
    changed = False
    for k in range(door_seg.shape[0]):
        for c in range(4):
            if door_seg[k, c] != new_doors[k, c]:
                door_seg[k, c] = new_doors[k, c]
                changed = True
    if changed:
        door_geometry(door_seg, door_geo)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _refresh(agents, control, geometry, scratch, settings, tally):
    """:func:`evacgym.sfm.integrate.refresh` with the GIL released (serial scenes)."""
    _int.refresh(agents, control, geometry, scratch, settings, tally)


from .floor_field import _KNOWN, _directions, _march, _rasterise, _seed_targets  # noqa: E402
from .measure import observe  # noqa: E402


@nb.njit(cache=True, nogil=True)
def _field_arrays(walls, targets, x0, y0, h, nx, ny, clearance, wall_speed):
    """The arrays of :func:`~evacgym.sfm.floor_field.build_floor_field` on the grid ``x0 + i h``,
    ``y0 + j h`` (``nx × ny``): ``(T, ex, ey, ok)``, ``ok`` False when no exit cell is free."""
    speed = np.ones((nx, ny))
    _rasterise(speed, x0, y0, h, walls, h, clearance, wall_speed)
    T = np.full((nx, ny), math.inf)
    state = np.zeros((nx, ny), dtype=np.int8)
    _seed_targets(T, state, speed, x0, y0, h, targets, 1.5 * h)
    ok = False
    for i in range(nx):
        for j in range(ny):
            if state[i, j] == _KNOWN:
                ok = True
    ex = np.zeros_like(T)
    ey = np.zeros_like(T)
    if ok:
        _march(T, state, speed, h)
        _directions(T, h, ex, ey)
    return T, ex, ey, ok
