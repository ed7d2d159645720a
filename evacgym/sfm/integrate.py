"""Time integration, the whole step loop in numba (SPEC §4).

Two integrators (``INTEGRATORS``):

``"velocity_verlet"`` (code 0, alias ``"verlet"``) — velocity Verlet as LAMMPS does it, the paper's reference::

    v ← v + (dt/2) F/m          half kick with the forces of the last step
    x ← x + dt v                drift
    door crossings → stages, evacuation times (interpolated inside the step), removals
    neighbour list (rebuilt only if needed), F(x, v) at the half-step velocity (as LAMMPS)
    v ← v + (dt/2) F/m          second half kick
    guards: NaN/inf, speed bound, wall crossing, pair overlap → error code, the caller raises

``"split"`` (code 1) — Strang splitting of the force into a conservative part ``F_c(x)`` (social
and body forces of agents and walls) and the linear, velocity-dependent part (sliding friction of
Eq. 4 and the desire relaxation ``m (v_d ê − v)/τ`` of Eq. 2), which is the stiff part
(``κ_t g / m`` is hundreds per second per contact)::

    D(dt/2) → velocity Verlet with F_c → D(dt/2)

``D(s)`` integrates the linear part *exactly* for frozen positions, one interaction at a time
(Shardlow's splitting for dissipative particle dynamics): each contact ``(i, j)`` relaxes the
tangential relative velocity ``u = (v_j − v_i)·t`` as ``u ← u e^{−2 κ_t g s / m}`` (momentum
conserved), each agent's wall contacts apply ``v ← exp(−W s/m) v`` with ``W = Σ κ_w g t tᵀ``, and
the desire relaxes ``v ← u_d + (v − u_d) e^{−s/τ}``. The first ``D`` runs contacts in increasing
order, then walls, then desire; the second runs them in reverse, so the step is symmetric
(second order for smooth motion). Every sub-step is a contraction of the sliding velocities, so
the friction cannot go unstable at any ``dt``; the step is then limited only by the soft
conservative forces and by how far agents move per step.

Evacuated agents keep walking along the exit normal and are removed (compacted out of the arrays,
so they cost nothing) once their centre is ``removal_distance`` past the exit line. With the
default ``removal_distance`` equal to the agent interaction range, a removed agent is out of
reach of every agent still inside, so removal does not change their forces.

Neighbours come from a half Verlet list with a skin (:mod:`.verlet_list`), rebuilt only when an
agent moved more than ``skin/2`` since the last build (``skin = 0``: every step), when agents are
removed, or when the caller asks. Forces use Newton's third law; the parallel version computes
the pair forces (the expensive part) in parallel and scatters them serially in the serial order,
so results are bitwise identical for any thread count. The contact sweep of ``"split"`` is serial
(it is cheap).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .forces import P_KT, P_M, P_TAU, P_VD, P_VMAX, P_OMAX, P_A, P_B, P_KN, P_CUT, pair_kernel, wall_pass
from .neighbours import build_cells, cell_of
from .routing import desired_direction
from .verlet_list import build_half_list, permute_slots

__all__ = ["ERR_NONE", "ERR_NONFINITE", "ERR_SPEED", "ERR_WALL", "ERR_CAPACITY", "ERR_OVERLAP", "INTEGRATORS",
           "integrator_code", "compute_forces", "refresh", "advance"]

ERR_NONE, ERR_NONFINITE, ERR_SPEED, ERR_WALL, ERR_CAPACITY, ERR_OVERLAP = 0, 1, 2, 3, 4, 5

#: Integrator names, by code.
INTEGRATORS = ("velocity_verlet", "split")
_ALIASES = {"verlet": "velocity_verlet", "vv": "velocity_verlet"}

# Layout of the integer counter vector shared with Python.
(C_ACTIVE, C_EVAC, C_STEP, C_AGENT_STEPS, C_REBUILDS, C_PAIRS, C_CONTACTS, C_PHASE, C_DIRTY,
 C_NEED) = range(10)
N_COUNTERS = 10

# Float settings vector: dt, skin, removal distance.
F_DT, F_SKIN, F_REMOVAL = range(3)


def integrator_code(name: str) -> int:
    """Code of an integrator name (``"verlet"`` is accepted for ``"velocity_verlet"``)."""
    name = _ALIASES.get(name, name)
    if name not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {name!r}")
    return INTEGRATORS.index(name)


# ------------------------------------------------------------------------------ force pieces
@nb.njit(cache=True, error_model="numpy")
def _agents_range(lo, hi, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                  walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages, par, rule,
                  wall_side, k_eval, flag, mode, hstep, udx, udy, wprop):
    """Desire and wall forces of agents ``lo..hi-1`` (mode 1: their desired velocities and wall
    propagators ``exp(−W s/m)``)."""
    m_tau = par[P_M] / par[P_TAU]
    for i in range(lo, hi):
        a = ids[i]
        xi = x[i]
        yi = y[i]
        ex, ey = desired_direction(xi, yi, stage[i], last_door[i], door_geo, door_nrm, stage_doors,
                                   n_stages, rad[i], rule)
        if absolute[a]:
            dxe = hc[a]
            dye = hs[a]
        else:
            dxe = hc[a] * ex - hs[a] * ey
            dye = hs[a] * ex + hc[a] * ey
        # walls: only if the agent's wall cell lists any (most agents are far from walls)
        c = cell_of(xi, yi, wgf[0], wgf[1], wgf[2], wgi[0], wgi[1])
        gx = 0.0
        gy = 0.0
        pierced = -1
        wxx = 0.0
        wxy = 0.0
        wyy = 0.0
        if cw_start[c + 1] > cw_start[c]:
            gx, gy, pierced, wxx, wxy, wyy = wall_pass(i, xi, yi, vx[i], vy[i], rad[i], walls, cw_start, cw_idx,
                                                       c, par, wall_side, k_eval, mode)
        flag[i] = pierced
        if mode == 0:
            vdes = par[P_VD] * sf[a]
            fx[i] = m_tau * (vdes * dxe - vx[i]) + gx
            fy[i] = m_tau * (vdes * dye - vy[i]) + gy
        else:
            vdes = par[P_VD] * sf[a]
            udx[i] = vdes * dxe
            udy[i] = vdes * dye
            fx[i] = gx
            fy[i] = gy
            # exp(−W s/m) for the symmetric 2×2 W, s = hstep, by its eigenvalues
            s = hstep / par[P_M]
            if wxx + wyy > 0.0:
                mu = 0.5 * (wxx + wyy)
                dd = math.sqrt(0.25 * (wxx - wyy) ** 2 + wxy * wxy)
                e1 = math.exp(-s * (mu - dd))
                e2 = math.exp(-s * (mu + dd))
                ch = 0.5 * (e1 + e2)
                if dd > 1e-12 * mu:
                    sh = 0.5 * (e1 - e2) / dd
                else:
                    sh = s * math.exp(-s * mu)
                wprop[i, 0] = ch - sh * (wxx - mu)
                wprop[i, 1] = -sh * wxy
                wprop[i, 2] = ch - sh * (wyy - mu)
            else:
                wprop[i, 0] = 1.0
                wprop[i, 1] = 0.0
                wprop[i, 2] = 1.0


@nb.njit(cache=True, error_model="numpy")
def _agents_serial(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                   walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages, par, rule,
                   wall_side, k_eval, flag, mode, hstep, udx, udy, wprop):
    _agents_range(0, n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                  walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages, par, rule,
                  wall_side, k_eval, flag, mode, hstep, udx, udy, wprop)


@nb.njit(cache=True, error_model="numpy", parallel=True)
def _agents_parallel(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                     walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages, par, rule,
                     wall_side, k_eval, flag, mode, hstep, udx, udy, wprop):
    chunk = 256
    nchunks = (n + chunk - 1) // chunk
    for c in nb.prange(nchunks):
        _agents_range(c * chunk, min(n, (c + 1) * chunk), x, y, vx, vy, fx, fy, rad, ids, stage, last_door,
                      hc, hs, sf, absolute, walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors,
                      n_stages, par, rule, wall_side, k_eval, flag, mode, hstep, udx, udy, wprop)


@nb.njit(cache=True, error_model="numpy")
def _pairs_serial(n, x, y, vx, vy, fx, fy, rad, nb_start, nb_j, par, mode, hstep,
                  ci, cj, cfac, ctx, cty, omax):
    """Pair forces by Newton's third law, scattered in increasing pair order; contacts recorded
    (mode 1) in the same order; the largest overlap and its pair in ``omax = [g, i, j]``. Returns the
    number of contacts (may exceed the capacity)."""
    A = par[P_A]
    inv_b = 1.0 / par[P_B]
    kn = par[P_KN]
    kt = par[P_KT]
    cut = par[P_CUT]
    s2 = -2.0 * hstep / par[P_M]
    cap = ci.shape[0]
    nc = 0
    gmax = 0.0
    gi = -1
    gj = -1
    for i in range(n):
        xi = x[i]
        yi = y[i]
        vxi = vx[i]
        vyi = vy[i]
        ri = rad[i]
        fxi = fx[i]
        fyi = fy[i]
        for k in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[k]
            dx = xi - x[j]
            dy = yi - y[j]
            rij = ri + rad[j]
            rc = rij + cut
            r2 = dx * dx + dy * dy
            if r2 >= rc * rc or r2 == 0.0:
                continue
            gx, gy, g, tx, ty = pair_kernel(dx, dy, r2, rij, vx[j] - vxi, vy[j] - vyi, A, inv_b, kn, kt, mode)
            fxi += gx
            fyi += gy
            fx[j] -= gx
            fy[j] -= gy
            if g > 0.0:
                if g > gmax:
                    gmax = g
                    gi = i
                    gj = j
                if mode == 1:
                    if nc < cap:
                        ci[nc] = i
                        cj[nc] = j
                        cfac[nc] = math.exp(s2 * (kt * g))
                        ctx[nc] = tx
                        cty[nc] = ty
                    nc += 1
        fx[i] = fxi
        fy[i] = fyi
    omax[0] = gmax
    omax[1] = gi
    omax[2] = gj
    return nc


@nb.njit(cache=True, error_model="numpy", parallel=True)
def _pairs_parallel(n, x, y, vx, vy, fx, fy, rad, nb_start, nb_j, pfx, pfy, pc, par,
                    mode, hstep, ci, cj, cfac, ctx, cty, omax):
    """Same numbers as :func:`_pairs_serial`: the pair forces are computed in parallel into
    ``pfx, pfy`` (``pc`` holds the overlap, ``-inf`` for pairs beyond the cutoff), then scattered
    serially in increasing pair order, which is exactly the serial summation order; the contacts
    and the largest overlap are recorded in the same pass.

    The contact bookkeeping repeats that of :func:`_pairs_serial` on purpose: factored into an
    inlined helper returning a tuple it made the whole serial step 15 % slower (284 vs 244 ns per
    agent-step at N = 200)."""
    A = par[P_A]
    inv_b = 1.0 / par[P_B]
    kn = par[P_KN]
    kt = par[P_KT]
    cut = par[P_CUT]
    s2 = -2.0 * hstep / par[P_M]
    for i in nb.prange(n):
        xi = x[i]
        yi = y[i]
        vxi = vx[i]
        vyi = vy[i]
        ri = rad[i]
        for k in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[k]
            dx = xi - x[j]
            dy = yi - y[j]
            rij = ri + rad[j]
            rc = rij + cut
            r2 = dx * dx + dy * dy
            if r2 >= rc * rc or r2 == 0.0:
                pc[k] = -math.inf  # no interaction
                continue
            gx, gy, g, tx, ty = pair_kernel(dx, dy, r2, rij, vx[j] - vxi, vy[j] - vyi, A, inv_b, kn, kt, mode)
            pfx[k] = gx
            pfy[k] = gy
            pc[k] = g
    cap = ci.shape[0]
    nc = 0
    gmax = 0.0
    gi = -1
    gj = -1
    for i in range(n):
        fxi = fx[i]
        fyi = fy[i]
        for k in range(nb_start[i], nb_start[i + 1]):
            g = pc[k]
            if g == -math.inf:
                continue
            j = nb_j[k]
            gx = pfx[k]
            gy = pfy[k]
            fxi += gx
            fyi += gy
            fx[j] -= gx
            fy[j] -= gy
            if g > 0.0:
                if g > gmax:
                    gmax = g
                    gi = i
                    gj = j
                if mode == 1:
                    if nc < cap:
                        ci[nc] = i
                        cj[nc] = j
                        cfac[nc] = math.exp(s2 * (kt * g))
                        # the tangent, as pair_kernel computes it
                        dx = x[i] - x[j]
                        dy = y[i] - y[j]
                        inv = 1.0 / math.sqrt(dx * dx + dy * dy)
                        ctx[nc] = -(dy * inv)
                        cty[nc] = dx * inv
                    nc += 1
        fx[i] = fxi
        fy[i] = fyi
    omax[0] = gmax
    omax[1] = gi
    omax[2] = gj
    return nc


@nb.njit(cache=True, error_model="numpy")
def compute_forces(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                   walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages, par, rule,
                   wall_side, k_eval, flag, mode, hstep, udx, udy, wprop,
                   nb_start, nb_j, pfx, pfy, pc, ci, cj, cfac, ctx, cty, omax, parallel):
    """Fill ``fx, fy`` for agents ``0..n-1`` from the current neighbour list [N] (mode 0: total
    force; mode 1: conservative part, plus the contact and wall data of the dissipative step).

    ``door_geo`` and ``stage_doors`` are the routing tables (:func:`.routing.door_geometry`,
    :func:`.routing.stage_doors`). ``k_eval`` must grow by one per evaluation (it dates the
    wall-side memory); ``flag[i]`` is set
    to a wall that agent ``i`` pierced by more than its radius, else -1. Returns the number of
    contacts (mode 1; a value above ``len(ci)`` means the contact arrays must grow).
    """
    if parallel:
        _agents_parallel(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                         walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages, par,
                         rule, wall_side, k_eval, flag, mode, hstep, udx, udy, wprop)
        return _pairs_parallel(n, x, y, vx, vy, fx, fy, rad, nb_start, nb_j, pfx, pfy, pc,
                               par, mode, hstep, ci, cj, cfac, ctx, cty, omax)
    _agents_serial(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                   walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages, par,
                   rule, wall_side, k_eval, flag, mode, hstep, udx, udy, wprop)
    return _pairs_serial(n, x, y, vx, vy, fx, fy, rad, nb_start, nb_j, par, mode, hstep, ci, cj, cfac, ctx, cty,
                         omax)


@nb.njit(cache=True, error_model="numpy")
def rebuild(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, wall_side, reach, agf, agi,
            cell_start, cell_items, agent_cell, nb_start, nb_j, xref, yref, reorder, fbuf, ibuf, wbuf):
    """Rebuild the half list (after sorting slots by cell if ``reorder``). Returns the number of
    pairs (above ``len(nb_j)``: grow and call again)."""
    if reorder and n > 1:
        build_cells(x, y, n, agf[0], agf[1], agf[2], agi[0], agi[1], cell_start, cell_items, agent_cell)
        permute_slots(n, cell_items, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, wall_side, fbuf, ibuf,
                      wbuf)
    p = build_half_list(n, x, y, rad, reach, agf[0], agf[1], agf[2], agi[0], agi[1], cell_start, cell_items,
                        agent_cell, nb_start, nb_j, xref, yref)
    return p


# ------------------------------------------------------------------------ dissipative step
@nb.njit(cache=True, error_model="numpy")
def dissipate(n, vx, vy, udx, udy, wprop, nc, ci, cj, cfac, ctx, cty, edes, forward):
    """Exact linear part over half a step (see the module docstring); ``edes = e^{−(dt/2)/τ}``."""
    if forward:
        for q in range(nc):
            i = ci[q]
            j = cj[q]
            tx = ctx[q]
            ty = cty[q]
            u = (vx[j] - vx[i]) * tx + (vy[j] - vy[i]) * ty
            du = 0.5 * u * (1.0 - cfac[q])
            vx[i] += du * tx
            vy[i] += du * ty
            vx[j] -= du * tx
            vy[j] -= du * ty
    for i in range(n):
        a = vx[i]
        b = vy[i]
        if forward:
            a2 = wprop[i, 0] * a + wprop[i, 1] * b
            b2 = wprop[i, 1] * a + wprop[i, 2] * b
            vx[i] = udx[i] + (a2 - udx[i]) * edes
            vy[i] = udy[i] + (b2 - udy[i]) * edes
        else:
            a2 = udx[i] + (a - udx[i]) * edes
            b2 = udy[i] + (b - udy[i]) * edes
            vx[i] = wprop[i, 0] * a2 + wprop[i, 1] * b2
            vy[i] = wprop[i, 1] * a2 + wprop[i, 2] * b2
    if not forward:
        for q in range(nc - 1, -1, -1):
            i = ci[q]
            j = cj[q]
            tx = ctx[q]
            ty = cty[q]
            u = (vx[j] - vx[i]) * tx + (vy[j] - vy[i]) * ty
            du = 0.5 * u * (1.0 - cfac[q])
            vx[i] += du * tx
            vy[i] += du * ty
            vx[j] -= du * tx
            vy[j] -= du * ty


@nb.njit(cache=True, error_model="numpy")
def refresh(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
            walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages, par, rule,
            wall_side, k_eval, flag, mode, hstep, udx, udy, wprop,
            nb_start, nb_j, pfx, pfy, pc, ci, cj, cfac, ctx, cty, omax, parallel,
            reach, agf, agi, cell_start, cell_items, agent_cell, xref, yref, counters):
    """Rebuild the neighbour list and evaluate the forces at the current state. Returns
    ``ERR_NONE`` or ``ERR_CAPACITY`` (``counters[C_NEED]`` says how much is needed)."""
    p = rebuild(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, wall_side, reach, agf, agi,
                cell_start, cell_items, agent_cell, nb_start, nb_j, xref, yref, False, fx, ids, wall_side)
    counters[C_REBUILDS] += 1
    counters[C_PAIRS] = p
    if p > nb_j.shape[0]:
        counters[C_NEED] = p
        counters[C_DIRTY] = 1
        return ERR_CAPACITY
    nc = compute_forces(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                        walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages, par, rule,
                        wall_side, k_eval, flag, mode, hstep, udx, udy, wprop,
                        nb_start, nb_j, pfx, pfy, pc, ci, cj, cfac, ctx, cty, omax, parallel)
    counters[C_CONTACTS] = nc
    counters[C_DIRTY] = 0
    if nc > ci.shape[0]:
        counters[C_NEED] = -nc
        counters[C_DIRTY] = 1
        return ERR_CAPACITY
    return ERR_NONE


# -------------------------------------------------------------------------------- the loop
@nb.njit(cache=True, error_model="numpy")
def advance(x, y, vx, vy, fx, fy, rad, ids, stage, last_door, t_evac, hc, hs, sf, absolute,
            counters, err, walls, cw_start, cw_idx, wgf, wgi,
            door_seg, door_nrm, door_stage, door_exit, door_geo, stage_doors, n_stages, par, rule, fset, n_steps,
            n_target,
            parallel, flag, wall_side, mode, udx, udy, wprop,
            nb_start, nb_j, pfx, pfy, pc, ci, cj, cfac, ctx, cty, omax,
            agf, agi, cell_start, cell_items, agent_cell, xref, yref, reorder, fbuf, ibuf, wbuf):
    """Advance up to ``n_steps`` steps in place.

    Stops early once ``counters[C_EVAC] >= n_target`` or on a guard failure, which fills
    ``err = [code, agent id, step, wall or the other agent's id (ERR_OVERLAP)]`` and returns with
    the state of the failing step. With ``ERR_CAPACITY`` the neighbour or contact arrays are too
    small: the caller grows them and calls again; the interrupted step resumes
    (``counters[C_PHASE]``). Returns the number of steps taken.
    """
    dt = fset[F_DT]
    skin = fset[F_SKIN]
    removal_distance = fset[F_REMOVAL]
    reach = par[P_CUT] + skin
    lim2 = 0.25 * skin * skin
    m = par[P_M]
    vmax2 = par[P_VMAX] * par[P_VMAX]
    h = 0.5 * dt / m
    hstep = 0.5 * dt
    edes = math.exp(-hstep / par[P_TAU])
    n_doors = door_seg.shape[0]
    n = counters[C_ACTIVE]
    taken = 0
    for _ in range(n_steps):
        step = counters[C_STEP]
        t = step * dt
        if counters[C_PHASE] == 0:
            if mode == 1:
                dissipate(n, vx, vy, udx, udy, wprop, counters[C_CONTACTS], ci, cj, cfac, ctx, cty, edes, True)
            # Half kick, drift, door crossings.
            disp2 = 0.0
            for i in range(n):
                vx[i] += h * fx[i]
                vy[i] += h * fy[i]
                ox = x[i]
                oy = y[i]
                x[i] = ox + dt * vx[i]
                y[i] = oy + dt * vy[i]
                ddx = x[i] - xref[i]
                ddy = y[i] - yref[i]
                d2 = ddx * ddx + ddy * ddy
                if d2 > disp2:
                    disp2 = d2
                s = stage[i]
                if s >= n_stages:
                    continue
                for k in range(n_doors):
                    ks = door_stage[k]
                    if ks != s and ks != s - 1:
                        continue
                    # Position-based: past the door line and between its jambs.
                    ax = door_seg[k, 0]
                    ay = door_seg[k, 1]
                    ux = door_seg[k, 2] - ax
                    uy = door_seg[k, 3] - ay
                    lat = (x[i] - ax) * ux + (y[i] - ay) * uy
                    if lat <= 0.0 or lat >= ux * ux + uy * uy:
                        continue
                    s_new = (x[i] - ax) * door_nrm[k, 0] + (y[i] - ay) * door_nrm[k, 1]
                    if ks == s and s_new > 0.0:
                        stage[i] = s + 1
                        last_door[i] = k
                        if door_exit[k]:
                            s_old = (ox - ax) * door_nrm[k, 0] + (oy - ay) * door_nrm[k, 1]
                            frac = 0.0 if s_old >= 0.0 else -s_old / (s_new - s_old)
                            t_evac[ids[i]] = t + frac * dt
                            counters[C_EVAC] += 1
                        break
                    if ks == s - 1 and s_new < 0.0:
                        stage[i] = s - 1
                        break
            if disp2 > lim2:
                counters[C_DIRTY] = 1
            # Removal of agents far enough past their exit (swap with the last active slot).
            i = 0
            while i < n:
                if stage[i] >= n_stages:
                    k = last_door[i]
                    past = (x[i] - door_seg[k, 0]) * door_nrm[k, 0] + (y[i] - door_seg[k, 1]) * door_nrm[k, 1]
                    if past > removal_distance:
                        j = n - 1
                        x[i] = x[j]
                        y[i] = y[j]
                        vx[i] = vx[j]
                        vy[i] = vy[j]
                        fx[i] = fx[j]
                        fy[i] = fy[j]
                        rad[i] = rad[j]
                        ids[i] = ids[j]
                        stage[i] = stage[j]
                        last_door[i] = last_door[j]
                        xref[i] = xref[j]
                        yref[i] = yref[j]
                        wall_side[i, :] = wall_side[j, :]
                        n -= 1
                        counters[C_DIRTY] = 1
                        continue
                i += 1
            counters[C_ACTIVE] = n
            counters[C_AGENT_STEPS] += n
            counters[C_PHASE] = 1
        # Neighbour list, forces.
        if counters[C_DIRTY] != 0 or skin <= 0.0:
            p = rebuild(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, wall_side, reach, agf, agi,
                        cell_start, cell_items, agent_cell, nb_start, nb_j, xref, yref, reorder, fbuf, ibuf, wbuf)
            counters[C_REBUILDS] += 1
            counters[C_PAIRS] = p
            if p > nb_j.shape[0]:
                counters[C_NEED] = p
                err[0] = ERR_CAPACITY
                return taken
            counters[C_DIRTY] = 0
        nc = compute_forces(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                            walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages, par,
                            rule, wall_side, step + 1, flag, mode, hstep, udx, udy, wprop,
                            nb_start, nb_j, pfx, pfy, pc, ci, cj, cfac, ctx, cty, omax, parallel)
        if nc > ci.shape[0]:
            counters[C_NEED] = -nc
            err[0] = ERR_CAPACITY
            return taken
        counters[C_CONTACTS] = nc
        counters[C_PHASE] = 0
        for i in range(n):
            vx[i] += h * fx[i]
            vy[i] += h * fy[i]
        if mode == 1:
            dissipate(n, vx, vy, udx, udy, wprop, nc, ci, cj, cfac, ctx, cty, edes, False)
        for i in range(n):
            v2 = vx[i] * vx[i] + vy[i] * vy[i]
            if not (math.isfinite(x[i]) and math.isfinite(y[i]) and math.isfinite(v2)):
                err[0] = ERR_NONFINITE
            elif v2 > vmax2:
                err[0] = ERR_SPEED
            elif flag[i] >= 0:
                err[0] = ERR_WALL
                err[3] = flag[i]
            if err[0] != ERR_NONE:
                err[1] = ids[i]
                err[2] = step
                counters[C_STEP] = step + 1
                return taken + 1
        if omax[0] > par[P_OMAX]:
            err[0] = ERR_OVERLAP
            err[1] = ids[int(omax[1])]
            err[2] = step
            err[3] = ids[int(omax[2])]
            counters[C_STEP] = step + 1
            return taken + 1
        counters[C_STEP] = step + 1
        taken += 1
        if counters[C_EVAC] >= n_target:
            break
    return taken
