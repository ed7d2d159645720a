"""The engine's state: a few named containers of arrays that the numba kernels take as they are.

Each container is a ``typing.NamedTuple`` (numba compiles attribute access on it to a plain load,
caches functions that take it, and unrolls a loop over its fields with ``literal_unroll``):

* :class:`Agents` — per *slot* (compacted as agents are removed): positions, velocities, forces,
  radius, identity, stage, and the wall-side memory. ``SLOT_FIELDS`` declares them once; it
  drives allocation (:func:`alloc_agents`), resizing (:func:`resize_agents`), the removal swap
  (:func:`move_slot`) and the cell-order permutation (:func:`permute_slots`).
* :class:`Control` — per agent *id*: the desired-velocity overrides of multi-agent control.
* :class:`Geometry` — walls, their cell lists, the doors and the routing tables.
* :class:`Scratch` — buffers one step reuses: neighbour list, contacts, cell list, propagators.
* :class:`Settings` — scalars fixed for a run: step, skin, removal, integrator, and the model
  constants.
* :class:`Tally` — what the run counts (step, evacuated, work, list rebuilds, the largest pair
  overlap and its slots, capacity requests) and each id's evacuation time.
* :class:`Fault` — the record a failing guard leaves (code, agent, step, wall or other agent).

Scalars that a kernel writes live in one-element arrays (``tally.step[0]``). No container holds
another: numba's parallel loops accept flat tuples only.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np
from numba import literal_unroll

from .params import SFMParams

__all__ = ["Agents", "Control", "Geometry", "Scratch", "Settings", "Tally", "Fault",
           "SLOT_FIELDS", "alloc_agents", "resize_agents", "move_slot", "permute_slots", "make_settings",
           "alloc_tally", "alloc_fault", "FAULT_NONE", "FAULT_NONFINITE", "FAULT_SPEED", "FAULT_WALL",
           "FAULT_OVERLAP", "FAULT_KINDS"]

#: Fault codes (``fault.code[0]``) and their names (``SimulationError.kind``).
FAULT_NONE, FAULT_NONFINITE, FAULT_SPEED, FAULT_WALL, FAULT_OVERLAP = range(5)
FAULT_KINDS = ("none", "nonfinite", "speed", "wall", "overlap")


class Agents(NamedTuple):
    """Per-slot arrays; slot ``i < tally.active[0]`` holds agent ``ids[i]``."""

    x: np.ndarray  #: centre x [m]
    y: np.ndarray  #: centre y [m]
    vx: np.ndarray  #: velocity x [m/s]
    vy: np.ndarray  #: velocity y [m/s]
    fx: np.ndarray  #: force x [N] (split integrator: the conservative part only)
    fy: np.ndarray  #: force y [N]
    rad: np.ndarray  #: radius [m]
    xref: np.ndarray  #: x at the last neighbour-list build [m]
    yref: np.ndarray  #: y at the last neighbour-list build [m]
    ids: np.ndarray  #: agent id (index into the per-id arrays)
    stage: np.ndarray  #: doors crossed so far (``n_stages``: evacuated)
    last_door: np.ndarray  #: the last door crossed
    wall_side: np.ndarray  #: (n, walls) side memory of each wall, see :func:`.forces.wall_pass`


#: The per-slot fields, their dtypes and whether they have one column per wall. The one list that
#: allocation, resizing, the removal swap and the slot permutation follow.
SLOT_FIELDS: dict[str, tuple[type, bool]] = {
    "x": (np.float64, False), "y": (np.float64, False), "vx": (np.float64, False), "vy": (np.float64, False),
    "fx": (np.float64, False), "fy": (np.float64, False), "rad": (np.float64, False),
    "xref": (np.float64, False), "yref": (np.float64, False),
    "ids": (np.int64, False), "stage": (np.int64, False), "last_door": (np.int64, False),
    "wall_side": (np.int64, True),
}
assert tuple(SLOT_FIELDS) == Agents._fields


def alloc_agents(n: int, n_walls: int) -> Agents:
    """Zeroed :class:`Agents` for ``n`` slots and ``n_walls`` walls."""
    return Agents(**{k: np.zeros((n, max(n_walls, 1)) if per_wall else n, dtype=dt)
                     for k, (dt, per_wall) in SLOT_FIELDS.items()})


def resize_agents(agents: Agents, n: int | None = None, n_walls: int | None = None) -> Agents:
    """A copy with ``n`` slots and ``n_walls`` wall columns; kept slots and columns are copied."""
    n_old, w_old = agents.wall_side.shape
    n = n_old if n is None else n
    out = alloc_agents(n, w_old if n_walls is None else n_walls)
    for k, (_, per_wall) in SLOT_FIELDS.items():
        src, dst = getattr(agents, k), getattr(out, k)
        m = min(n, n_old)
        if per_wall:
            c = min(src.shape[1], dst.shape[1])
            dst[:m, :c] = src[:m, :c]
        else:
            dst[:m] = src[:m]
    return out


@nb.njit(cache=True, error_model="numpy")
def move_slot(agents, dst, src):
    """Copy every per-slot field of slot ``src`` into slot ``dst`` (removal by swap with the last)."""
    for arr in literal_unroll(agents):
        arr[dst] = arr[src]


@nb.njit(cache=True, error_model="numpy")
def permute_slots(agents, order, n):
    """Reorder slots ``0..n-1`` so that new slot ``s`` holds old slot ``order[s]``."""
    for arr in literal_unroll(agents):
        arr[:n] = arr[order[:n]]


class Control(NamedTuple):
    """Per-id overrides of the desired velocity (multi-agent control, :meth:`Simulation.set_desire`)."""

    heading_cos: np.ndarray  #: cos of the heading offset (or absolute heading)
    heading_sin: np.ndarray  #: sin of it
    speed_factor: np.ndarray  #: factor on ``v_d``
    absolute: np.ndarray  #: bool: heading replaces the routed direction instead of rotating it


class Geometry(NamedTuple):
    """Walls, doors and the lookup tables built from them."""

    walls: np.ndarray  #: (M, 4) segments ``x0, y0, x1, y1`` [m]
    wall_start: np.ndarray  #: CSR offsets of the walls near each cell of ``wall_grid``
    wall_idx: np.ndarray  #: CSR entries (wall indices)
    wall_x0: float  #: origin x of the fine grid the wall forces look walls up in [m]
    wall_y0: float  #: its origin y [m]
    wall_inv: float  #: its inverse cell side [1/m]
    wall_nx: int  #: its cells along x
    wall_ny: int  #: its cells along y
    cell_x0: float  #: origin x of the grid of the neighbour (cell) list [m]
    cell_y0: float
    cell_inv: float
    cell_nx: int
    cell_ny: int
    grid_wall_start: np.ndarray  #: walls near each cell of the neighbour grid (overlap measurement)
    grid_wall_idx: np.ndarray
    door_seg: np.ndarray  #: (K, 4) door lines [m]
    door_nrm: np.ndarray  #: (K, 2) unit normals pointing downstream
    door_stage: np.ndarray  #: (K,) stage of the agents a door is for
    door_exit: np.ndarray  #: (K,) bool: crossing it evacuates
    door_geo: np.ndarray  #: (K, 7) routing table, :func:`.routing.door_geometry`
    stage_doors: np.ndarray  #: doors of each stage, :func:`.routing.stage_doors`
    n_stages: int
    wall_group: np.ndarray  #: (M,) group of each wall (``geometry.WALL_GROUPS``: 0 room, 1 exit, 2 panel)
    #: The floor field's unit direction grids (``routing="field"``; 2 × 2 zeros otherwise) and
    #: their origin and spacing [m] (:mod:`.floor_field`).
    field_ex: np.ndarray = np.zeros((2, 2))
    field_ey: np.ndarray = np.zeros((2, 2))
    field_x0: float = 0.0
    field_y0: float = 0.0
    field_h: float = 1.0


class Scratch(NamedTuple):
    """Buffers a step reuses (sizes may grow: see ``Tally.need_pairs`` / ``need_contacts``)."""

    nb_start: np.ndarray  #: (n+1,) half Verlet list offsets
    nb_j: np.ndarray  #: (P,) half Verlet list partners
    pfx: np.ndarray  #: (P,) pair forces of the parallel path [N] (size 1 when serial)
    pfy: np.ndarray
    pc: np.ndarray  #: (P,) pair overlaps of the parallel path [m]
    ci: np.ndarray  #: (C,) contacts: first slot
    cj: np.ndarray  #: (C,) contacts: second slot
    cfac: np.ndarray  #: (C,) contacts: friction decay factor over half a step
    ctx: np.ndarray  #: (C,) contacts: tangent x
    cty: np.ndarray  #: (C,) contacts: tangent y
    cell_start: np.ndarray  #: cell list offsets (agent grid)
    cell_items: np.ndarray  #: cell list entries (slots)
    agent_cell: np.ndarray  #: cell of each slot
    udx: np.ndarray  #: desired velocity x of the split integrator [m/s]
    udy: np.ndarray
    wprop: np.ndarray  #: (n, 3) wall friction propagators ``exp(−W s/m)`` (xx, xy, yy)
    flag: np.ndarray  #: wall pierced by each slot at the last evaluation, or -1
    ffx: np.ndarray  #: far social force x of each slot at the last far evaluation [N] (size 1 if off)
    ffy: np.ndarray
    far_start: np.ndarray  #: (n+1,) far pair list offsets (``Settings.far_list``; size 1 if off)
    far_j: np.ndarray  #: (P,) far pair list partners (size 1 if off)
    xold: np.ndarray  #: position x of each slot before this step's drift [m] (door crossings)
    yold: np.ndarray


class Settings(NamedTuple):
    """Numerics and model constants fixed for a run (the constants from :class:`SFMParams`).

    Flat on purpose: numba's parallel loops take tuples of scalars and arrays, not nested tuples.
    """

    dt: float  #: time step [s]
    skin: float  #: Verlet skin [m]
    removal_distance: float  #: evacuated agents are removed this far past the exit line [m]
    integrator: int  #: code in :data:`.integrate.INTEGRATORS`
    parallel: bool  #: pair and agent forces on numba threads
    reorder: bool  #: sort slots by cell at list rebuilds
    routing: int  #: code in :data:`.routing.ROUTING_RULES`
    A: float  #: social intensity [N]
    B: float  #: social fall-off [m]
    kappa_t: float  #: agent sliding friction [kg/(m s)]
    k_n: float  #: body stiffness [N/m]
    kappa_w: float  #: wall sliding friction of the room walls (group 0) [kg/(m s)]
    tau: float  #: relaxation time [s]
    mass: float  #: mass [kg]
    v_d: float  #: desired speed [m/s]
    cutoff: float  #: social cutoff (surface gap) [m]
    v_max: float  #: speed guard [m/s]
    max_overlap: float  #: pair-overlap guard [m]
    far_every: int  #: multiple time stepping: far social forces every this many steps (1: off)
    far_gap0: float  #: surface gap where the far part starts to take over [m]
    far_gap1: float  #: surface gap beyond which a pair's force is all far [m]
    kappa_w_exit: float  #: sliding friction of the exit-door wall (group 1) [kg/(m s)]
    kappa_w_panel: float  #: sliding friction of the vestibule panels (group 2) [kg/(m s)]
    wall_ends: bool  #: segment end points (jambs) act on agents
    coulomb_mu: float  #: Coulomb cap ``|f_t| <= μ |f_n|`` on sliding friction; ``-1``: off
    social_exp: int = 0  #: exponential of the social force, code in :data:`.forces.SOCIAL_EXPS` (0: libm)
    far_list: bool = False  #: multiple time stepping: near and far pairs in lists of their own


def make_settings(p: SFMParams, *, dt: float, skin: float, removal_distance: float, integrator: int,
                  parallel: bool, reorder: bool, routing: int, far_every: int = 1, far_gap: float = 0.3,
                  far_band: float = 0.1, social_exp: int = 0, far_list: bool = False) -> Settings:
    """The :class:`Settings` of a parameter set and the numerics (``far_*``: see
    :func:`.integrate.pairs_far`; ``social_exp``: :func:`.forces.social_exp`; ``far_list`` only
    with ``far_every > 1``)."""
    return Settings(float(dt), float(skin), float(removal_distance), int(integrator), bool(parallel), bool(reorder),
                    int(routing), float(p.A), float(p.B), float(p.kappa_t), float(p.k_n), float(p.wall_friction),
                    float(p.tau), float(p.mass), float(p.v_d), float(p.social_cutoff), float(p.speed_limit),
                    float(p.overlap_limit), int(far_every), float(far_gap - far_band), float(far_gap),
                    float(p.wall_friction_groups[1]), float(p.wall_friction_groups[2]),
                    bool(p.wall_ends), -1.0 if p.coulomb_mu is None else float(p.coulomb_mu), int(social_exp),
                    bool(far_list) and int(far_every) > 1)


class Tally(NamedTuple):
    """Counts of the run (one-element arrays) and each id's evacuation time."""

    active: np.ndarray  #: slots in use
    evacuated: np.ndarray  #: agents that crossed an exit
    step: np.ndarray  #: steps taken
    agent_steps: np.ndarray  #: Σ active slots over steps
    rebuilds: np.ndarray  #: neighbour-list builds
    pairs: np.ndarray  #: pairs in the list at the last build
    contacts: np.ndarray  #: contacts at the last force evaluation
    phase: np.ndarray  #: 1 while a step is between its drift and its forces (resumable)
    dirty: np.ndarray  #: 1 when the neighbour list must be rebuilt
    need_pairs: np.ndarray  #: > 0: the list needs this many pairs (grow and call again)
    need_contacts: np.ndarray  #: > 0: the contact arrays need this many entries
    max_overlap: np.ndarray  #: largest pair overlap at the last evaluation [m]
    max_step: np.ndarray  #: largest distance an agent moved in one step, over the run [m]
    overlap_i: np.ndarray  #: its slots (-1: none)
    overlap_j: np.ndarray
    t_evac: np.ndarray  #: (n_agents,) evacuation time of each id [s], NaN until it leaves


def alloc_tally(n_agents: int) -> Tally:
    ints = {k: np.zeros(1, dtype=np.int64) for k in Tally._fields if k not in ("max_overlap", "max_step", "t_evac")}
    t = Tally(max_overlap=np.zeros(1), max_step=np.zeros(1), t_evac=np.full(n_agents, np.nan), **ints)
    t.active[0] = n_agents
    t.overlap_i[0] = t.overlap_j[0] = -1
    return t


class Fault(NamedTuple):
    """What a failing guard records (one-element int arrays)."""

    code: np.ndarray  #: ``FAULT_*``
    agent: np.ndarray  #: the agent's id
    step: np.ndarray  #: the step
    wall: np.ndarray  #: the wall pierced (``FAULT_WALL``), else -1
    other: np.ndarray  #: the other agent's id (``FAULT_OVERLAP``), else -1


def alloc_fault() -> Fault:
    f = Fault(*(np.zeros(1, dtype=np.int64) for _ in Fault._fields))
    f.wall[0] = f.other[0] = -1
    return f
