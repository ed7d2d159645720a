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

from .crossing import cross_doors, remove_evacuated
from .forces import desire, near_weight, pair_kernel, sliding_decay, wall_pass, wall_propagator
from .floor_field import field_direction
from .routing import FIELD_RULE, desired_direction
from .state import FAULT_NONE, FAULT_NONFINITE, FAULT_OVERLAP, FAULT_SPEED, FAULT_WALL
from .verlet_list import build_half_list, sort_by_cell, split_far_list

__all__ = ["INTEGRATORS", "integrator_code", "compute_forces", "rebuild", "refresh", "dissipate", "advance"]

#: Integrator names, by code.
INTEGRATORS = ("velocity_verlet", "split")
_ALIASES = {"verlet": "velocity_verlet", "vv": "velocity_verlet"}
_JIT = dict(cache=True, error_model="numpy")


def integrator_code(name: str) -> int:
    """Code of an integrator name (``"verlet"`` is accepted for ``"velocity_verlet"``)."""
    name = _ALIASES.get(name, name)
    if name not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {name!r}")
    return INTEGRATORS.index(name)


# ------------------------------------------------------------------------------ force loops
@nb.njit(**_JIT)
def agents_range(lo, hi, agents, control, geometry, scratch, settings, k_eval):
    """Routing, desire and wall forces of slots ``lo..hi-1`` into ``agents.fx, fy``; in the split
    integrator (code 1) the desire goes to ``scratch.udx, udy`` (the desired velocity) and the wall
    friction to the propagators ``scratch.wprop`` instead. ``scratch.flag[i]`` is set to a wall
    slot ``i`` pierced, else -1."""
    mode = settings.integrator
    m_tau = settings.mass / settings.tau
    s_prop = 0.5 * settings.dt / settings.mass
    x = agents.x
    y = agents.y
    vx = agents.vx
    vy = agents.vy
    fx = agents.fx
    fy = agents.fy
    rad = agents.rad
    ids = agents.ids
    hc = control.heading_cos
    hs = control.heading_sin
    sf = control.speed_factor
    absolute = control.absolute
    for i in range(lo, hi):
        a = ids[i]
        xi = x[i]
        yi = y[i]
        ex = 0.0
        ey = 0.0
        if settings.routing == FIELD_RULE and agents.stage[i] < geometry.n_stages:
            ex, ey = field_direction(xi, yi, geometry.field_x0, geometry.field_y0, geometry.field_h,
                                     geometry.field_ex, geometry.field_ey)
        if ex == 0.0 and ey == 0.0:
            ex, ey = desired_direction(xi, yi, agents.stage[i], agents.last_door[i], geometry.door_geo,
                                       geometry.door_nrm, geometry.stage_doors, geometry.n_stages, rad[i],
                                       settings.routing)
        if absolute[a]:
            dxe = hc[a]
            dye = hs[a]
        else:
            dxe = hc[a] * ex - hs[a] * ey
            dye = hs[a] * ex + hc[a] * ey
        gx, gy, pierced, wxx, wxy, wyy = wall_pass(i, xi, yi, vx[i], vy[i], rad[i], geometry, settings,
                                                   agents.wall_side, k_eval, mode)
        scratch.flag[i] = pierced
        vdes = settings.v_d * sf[a]
        if mode == 0:
            fdx, fdy = desire(vdes, dxe, dye, vx[i], vy[i], m_tau)
            fx[i] = fdx + gx
            fy[i] = fdy + gy
        else:
            scratch.udx[i] = vdes * dxe
            scratch.udy[i] = vdes * dye
            fx[i] = gx
            fy[i] = gy
            pxx, pxy, pyy = wall_propagator(wxx, wxy, wyy, s_prop)
            scratch.wprop[i, 0] = pxx
            scratch.wprop[i, 1] = pxy
            scratch.wprop[i, 2] = pyy


@nb.njit(**_JIT, parallel=True)
def agents_parallel(n, agents, control, geometry, scratch, settings, k_eval):
    """:func:`agents_range` over slots ``0..n-1`` in chunks on numba threads (per-slot work only)."""
    chunk = 256
    nchunks = (n + chunk - 1) // chunk
    for c in nb.prange(nchunks):
        agents_range(c * chunk, min(n, (c + 1) * chunk), agents, control, geometry, scratch, settings, k_eval)


@nb.njit(**_JIT)
def pairs_serial(n, agents, scratch, settings, tally):
    """Pair forces by Newton's third law, scattered in increasing pair order; contacts recorded
    (split) in the same order; the largest overlap and its slots in ``tally``. Returns the number
    of contacts (may exceed the capacity)."""
    mode = settings.integrator
    A = settings.A
    inv_b = 1.0 / settings.B
    kn = settings.k_n
    kt = settings.kappa_t
    mu = settings.coulomb_mu
    how = settings.social_exp
    mts = settings.far_every > 1
    cut = settings.far_gap1 if mts else settings.cutoff
    g0 = settings.far_gap0
    g1 = settings.far_gap1
    s2 = -2.0 * (0.5 * settings.dt) / settings.mass
    x = agents.x
    y = agents.y
    vx = agents.vx
    vy = agents.vy
    fx = agents.fx
    fy = agents.fy
    rad = agents.rad
    nb_start = scratch.nb_start
    nb_j = scratch.nb_j
    ci = scratch.ci
    cj = scratch.cj
    cfac = scratch.cfac
    ctx = scratch.ctx
    cty = scratch.cty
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
            gx, gy, g, tx, ty = pair_kernel(dx, dy, r2, rij, vx[j] - vxi, vy[j] - vyi, A, inv_b, kn, kt, mode, mu,
                                            how)
            if mts and -g > g0:  # part of this social force is far (see pairs_far)
                wn = near_weight(-g, g0, g1)
                gx *= wn
                gy *= wn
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
                        cfac[nc] = sliding_decay(g, kt, s2)
                        ctx[nc] = tx
                        cty[nc] = ty
                    nc += 1
        fx[i] = fxi
        fy[i] = fyi
    tally.max_overlap[0] = gmax
    tally.overlap_i[0] = gi
    tally.overlap_j[0] = gj
    return nc


@nb.njit(**_JIT, parallel=True)
def _pair_forces_parallel(n, agents, scratch, settings):
    """Each listed pair's force into ``scratch.pfx, pfy`` and overlap into ``scratch.pc`` (``-inf``
    beyond the cutoff), in parallel over rows."""
    mode = settings.integrator
    A = settings.A
    inv_b = 1.0 / settings.B
    kn = settings.k_n
    kt = settings.kappa_t
    mu = settings.coulomb_mu
    how = settings.social_exp
    mts = settings.far_every > 1
    cut = settings.far_gap1 if mts else settings.cutoff
    g0 = settings.far_gap0
    g1 = settings.far_gap1
    x = agents.x
    y = agents.y
    vx = agents.vx
    vy = agents.vy
    rad = agents.rad
    nb_start = scratch.nb_start
    nb_j = scratch.nb_j
    pfx = scratch.pfx
    pfy = scratch.pfy
    pc = scratch.pc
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
            gx, gy, g, tx, ty = pair_kernel(dx, dy, r2, rij, vx[j] - vxi, vy[j] - vyi, A, inv_b, kn, kt, mode, mu,
                                            how)
            if mts and -g > g0:
                wn = near_weight(-g, g0, g1)
                gx *= wn
                gy *= wn
            pfx[k] = gx
            pfy[k] = gy
            pc[k] = g


@nb.njit(**_JIT)
def pairs_parallel(n, agents, scratch, settings, tally):
    """Same numbers as :func:`pairs_serial`: the pair forces are computed in parallel
    (:func:`_pair_forces_parallel`), then scattered serially in increasing pair order, which is
    exactly the serial summation order; the contacts and the largest overlap are recorded in the
    same pass.

    The contact bookkeeping repeats that of :func:`pairs_serial` on purpose: factored into an
    inlined helper returning a tuple it made the whole serial step 15 % slower (284 vs 244 ns per
    agent-step at N = 200)."""
    _pair_forces_parallel(n, agents, scratch, settings)
    mode = settings.integrator
    kt = settings.kappa_t
    s2 = -2.0 * (0.5 * settings.dt) / settings.mass
    x = agents.x
    y = agents.y
    fx = agents.fx
    fy = agents.fy
    nb_start = scratch.nb_start
    nb_j = scratch.nb_j
    pfx = scratch.pfx
    pfy = scratch.pfy
    pc = scratch.pc
    ci = scratch.ci
    cj = scratch.cj
    cfac = scratch.cfac
    ctx = scratch.ctx
    cty = scratch.cty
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
                        cfac[nc] = sliding_decay(g, kt, s2)
                        # the tangent, as pair_kernel computes it
                        dx = x[i] - x[j]
                        dy = y[i] - y[j]
                        inv = 1.0 / math.sqrt(dx * dx + dy * dy)
                        ctx[nc] = -(dy * inv)
                        cty[nc] = dx * inv
                    nc += 1
        fx[i] = fxi
        fy[i] = fyi
    tally.max_overlap[0] = gmax
    tally.overlap_i[0] = gi
    tally.overlap_j[0] = gj
    return nc


@nb.njit(**_JIT)
def pairs_far(n, agents, scratch, settings):
    """Multiple time stepping (r-RESPA with impulses): the *far* part ``(1 − w) f_s`` of the social
    forces (Eq. 3, ``w`` = :func:`.forces.near_weight` of the surface gap, so pairs closer than
    ``far_gap0`` have none) of slots ``0..n-1`` into ``scratch.ffx, ffy`` [N], by Newton's third
    law in increasing pair order. The step loop applies it as a kick of ``far_every · dt`` every
    ``far_every`` steps; every step's pair forces carry only the near part ``w f_s`` (and all contact
    forces). Far pairs are never in contact, so this part is conservative and smooth.

    With ``settings.far_list`` it walks the far list (:func:`.verlet_list.split_far_list`) instead
    of the whole half list: the same pairs contribute, in the same order (same bits)."""
    A = settings.A
    how = settings.social_exp
    inv_b = 1.0 / settings.B
    cut = settings.cutoff
    g0 = settings.far_gap0
    g1 = settings.far_gap1
    x = agents.x
    y = agents.y
    rad = agents.rad
    if settings.far_list:
        nb_start = scratch.far_start
        nb_j = scratch.far_j
    else:
        nb_start = scratch.nb_start
        nb_j = scratch.nb_j
    ffx = scratch.ffx
    ffy = scratch.ffy
    for i in range(n):
        ffx[i] = 0.0
        ffy[i] = 0.0
    for i in range(n):
        xi = x[i]
        yi = y[i]
        ri = rad[i]
        fxi = ffx[i]
        fyi = ffy[i]
        for k in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[k]
            dx = xi - x[j]
            dy = yi - y[j]
            rij = ri + rad[j]
            lo = rij + g0
            rc = rij + cut
            r2 = dx * dx + dy * dy
            if r2 >= rc * rc or r2 <= lo * lo:
                continue
            gx, gy, g, tx, ty = pair_kernel(dx, dy, r2, rij, 0.0, 0.0, A, inv_b, 0.0, 0.0, 1, -1.0, how)
            wf = 1.0 - near_weight(-g, g0, g1)
            gx *= wf
            gy *= wf
            fxi += gx
            fyi += gy
            ffx[j] -= gx
            ffy[j] -= gy
        ffx[i] = fxi
        ffy[i] = fyi


@nb.njit(**_JIT)
def far_kick(n, agents, scratch, settings, span):
    """``v += span · f_far / m`` for slots ``0..n-1`` (``span`` [s]), after :func:`pairs_far`."""
    pairs_far(n, agents, scratch, settings)
    c = span / settings.mass
    for i in range(n):
        agents.vx[i] += c * scratch.ffx[i]
        agents.vy[i] += c * scratch.ffy[i]


@nb.njit(**_JIT)
def compute_forces(n, agents, control, geometry, scratch, settings, tally, k_eval):
    """Fill ``agents.fx, fy`` for slots ``0..n-1`` from the current neighbour list [N]
    (velocity Verlet: the total force; split: the conservative part, plus the contact and wall
    data of the dissipative step).

    ``k_eval`` must grow by one per evaluation (it dates the wall-side memory). Returns the number
    of contacts (split; a value above ``len(scratch.ci)`` means the contact arrays must grow).
    """
    if settings.parallel:
        agents_parallel(n, agents, control, geometry, scratch, settings, k_eval)
        return pairs_parallel(n, agents, scratch, settings, tally)
    agents_range(0, n, agents, control, geometry, scratch, settings, k_eval)
    return pairs_serial(n, agents, scratch, settings, tally)


@nb.njit(**_JIT)
def rebuild(n, agents, geometry, scratch, settings, tally, reorder):
    """Rebuild the half list (after sorting slots by cell if ``reorder``; split into a near and a
    far list with ``settings.far_list``); counts the build. Returns the number of pairs of the
    whole half list (above ``len(scratch.nb_j)``: grow and call again); ``tally.pairs`` counts
    them too (the near list may be shorter)."""
    if reorder and n > 1:
        sort_by_cell(n, agents, geometry, scratch)
    p = build_half_list(n, agents, geometry, scratch, settings.cutoff + settings.skin)
    if settings.far_list and p <= scratch.nb_j.shape[0]:
        split_far_list(n, agents, scratch, settings.far_gap1 + settings.skin, settings.far_gap0 - settings.skin)
    tally.rebuilds[0] += 1
    tally.pairs[0] = p
    return p


# ------------------------------------------------------------------------ dissipative step
@nb.njit(**_JIT)
def dissipate(n, agents, scratch, nc, edes, forward):
    """Exact linear part over half a step (see the module docstring); ``edes = e^{−(dt/2)/τ}``."""
    vx = agents.vx
    vy = agents.vy
    udx = scratch.udx
    udy = scratch.udy
    wprop = scratch.wprop
    ci = scratch.ci
    cj = scratch.cj
    cfac = scratch.cfac
    ctx = scratch.ctx
    cty = scratch.cty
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


@nb.njit(**_JIT)
def refresh(agents, control, geometry, scratch, settings, tally):
    """Rebuild the neighbour list and evaluate the forces at the current state (after a change of
    state, geometry or control). If an array is too small, ``tally.need_pairs`` or
    ``tally.need_contacts`` says how large it must be: grow it and call again."""
    n = tally.active[0]
    p = rebuild(n, agents, geometry, scratch, settings, tally, False)
    if p > scratch.nb_j.shape[0]:
        tally.need_pairs[0] = p
        tally.dirty[0] = 1
        return
    nc = compute_forces(n, agents, control, geometry, scratch, settings, tally, tally.step[0] + 1)
    tally.contacts[0] = nc
    tally.dirty[0] = 0
    if nc > scratch.ci.shape[0]:
        tally.need_contacts[0] = nc
        tally.dirty[0] = 1


# -------------------------------------------------------------------------------- the loop
@nb.njit(**_JIT, nogil=True)
def advance(agents, control, geometry, scratch, settings, tally, fault, n_steps, n_target):
    """Advance up to ``n_steps`` steps in place; returns the number of steps taken.

    Stops early once ``tally.evacuated[0] >= n_target`` or on a guard failure, which fills
    ``fault`` and returns with the state of the failing step. If an array is too small it returns
    with ``tally.need_pairs`` or ``need_contacts`` set: the caller grows it and calls again, and
    the interrupted step resumes (``tally.phase``).
    """
    dt = settings.dt
    skin = settings.skin
    lim2 = 0.25 * skin * skin
    vmax2 = settings.v_max * settings.v_max
    h = 0.5 * dt / settings.mass
    edes = math.exp(-(0.5 * dt) / settings.tau)
    split = settings.integrator == 1
    far_every = settings.far_every
    x = agents.x
    y = agents.y
    vx = agents.vx
    vy = agents.vy
    fx = agents.fx
    fy = agents.fy
    xref = agents.xref
    yref = agents.yref
    xold = scratch.xold
    yold = scratch.yold
    n = tally.active[0]
    taken = 0
    for _ in range(n_steps):
        step = tally.step[0]
        t = step * dt
        if tally.phase[0] == 0:
            if far_every > 1 and step == 0:
                far_kick(n, agents, scratch, settings, 0.5 * far_every * dt)  # the first outer half kick
            if split:
                dissipate(n, agents, scratch, tally.contacts[0], edes, True)
            # Half kick, drift, door crossings.
            disp2 = 0.0
            step2 = 0.0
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
                sx = x[i] - ox
                sy = y[i] - oy
                s2 = sx * sx + sy * sy
                if s2 > step2:
                    step2 = s2
                xold[i] = ox
                yold[i] = oy
            cross_doors(n, agents, scratch, geometry, tally, t, dt)
            if disp2 > lim2:
                tally.dirty[0] = 1
            if step2 > tally.max_step[0] * tally.max_step[0]:
                tally.max_step[0] = math.sqrt(step2)
            n = remove_evacuated(agents, n, geometry, settings.removal_distance, tally)
            tally.active[0] = n
            tally.agent_steps[0] += n
            tally.phase[0] = 1
        # Neighbour list, forces.
        if tally.dirty[0] != 0 or skin <= 0.0:
            p = rebuild(n, agents, geometry, scratch, settings, tally, settings.reorder)
            if p > scratch.nb_j.shape[0]:
                tally.need_pairs[0] = p
                return taken
            tally.dirty[0] = 0
        nc = compute_forces(n, agents, control, geometry, scratch, settings, tally, step + 1)
        if nc > scratch.ci.shape[0]:
            tally.need_contacts[0] = nc
            return taken
        tally.contacts[0] = nc
        tally.phase[0] = 0
        for i in range(n):
            vx[i] += h * fx[i]
            vy[i] += h * fy[i]
        if split:
            dissipate(n, agents, scratch, nc, edes, False)
        if _check_guards(n, agents, scratch, settings, tally, fault, step, vmax2):
            tally.step[0] = step + 1
            return taken + 1
        tally.step[0] = step + 1
        taken += 1
        if far_every > 1 and (step + 1) % far_every == 0:
            # outer kicks of two outer steps at the same positions: one kick of far_every * dt
            far_kick(n, agents, scratch, settings, far_every * dt)
        if tally.evacuated[0] >= n_target:
            break
    return taken


@nb.njit(**_JIT, inline="always")
def _check_guards(n, agents, scratch, settings, tally, fault, step, vmax2):
    """NaN/inf, speed bound, wall piercing, pair overlap: fill ``fault`` and return True on the
    first failure."""
    vx = agents.vx
    vy = agents.vy
    code = FAULT_NONE
    for i in range(n):
        v2 = vx[i] * vx[i] + vy[i] * vy[i]
        if not (math.isfinite(agents.x[i]) and math.isfinite(agents.y[i]) and math.isfinite(v2)):
            code = FAULT_NONFINITE
        elif v2 > vmax2:
            code = FAULT_SPEED
        elif scratch.flag[i] >= 0:
            code = FAULT_WALL
            fault.wall[0] = scratch.flag[i]
        if code != FAULT_NONE:
            fault.code[0] = code
            fault.agent[0] = agents.ids[i]
            fault.step[0] = step
            return True
    if tally.max_overlap[0] > settings.max_overlap:
        fault.code[0] = FAULT_OVERLAP
        fault.agent[0] = agents.ids[tally.overlap_i[0]]
        fault.step[0] = step
        fault.other[0] = agents.ids[tally.overlap_j[0]]
        return True
    return False
