"""The forces of the paper (Eqs. 1–4, SPEC §3), as numba kernels.

For agent ``i``: ``m dv_i/dt = f_d + Σ_j f_s + Σ_j f_p`` over agents and walls ``j``:

* desire  ``f_d = m (v_d ê_d − v_i) / τ``                               (Eq. 2, :func:`desire_force`)
* social  ``f_s = A exp((R_ij − r_ij)/B) n_ij``                         (Eq. 3)
* physical, when ``g = R_ij − r_ij > 0``:
  ``f_p = κ_t g (Δv_ji · t_ij) t_ij + k_n g n_ij``                      (Eq. 4)

``n_ij`` points from ``j`` to ``i``, ``t_ij`` is ``n_ij`` turned +90°, ``Δv_ji = v_j − v_i``.
Walls are segments at rest: ``r`` is the distance to the closest point of the segment,
``R_ij = R_i``, the same ``A``, ``B``, ``k_n``, and friction ``−κ_w g (v_i · t) t`` opposing the
agent's sliding. Each wall segment acts on its own (per-segment walls, as LAMMPS-style segment
walls do): where two segments meet at a concave corner an agent in the corner feels both; at a
free end (a door jamb) the closest point is the end point, which then acts as a point obstacle.

The social force is dropped beyond a surface gap of ``social_cutoff`` (``SFMParams``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .neighbours import cell_of
from .params import SFMParams

__all__ = ["param_vector", "desire_force", "pair_force", "wall_force", "wall_pass", "pair_kernel"]

# Indices into the parameter vector handed to kernels.
P_A, P_B, P_KT, P_KN, P_KW, P_TAU, P_M, P_VD, P_CUT, P_VMAX, P_OMAX = range(11)


def param_vector(p: SFMParams) -> np.ndarray:
    """Pack :class:`SFMParams` into the float vector the kernels read."""
    return np.array(
        [p.A, p.B, p.kappa_t, p.k_n, p.wall_friction, p.tau, p.mass, p.v_d, p.social_cutoff, p.speed_limit,
         p.overlap_limit],
        dtype=np.float64,
    )


@nb.njit(cache=True, error_model="numpy", inline="always")
def desire_force(vx: float, vy: float, ex: float, ey: float, v_des: float, m: float, tau: float):
    """Eq. 2: ``m (v_des ê − v) / τ`` [N]."""
    return m * (v_des * ex - vx) / tau, m * (v_des * ey - vy) / tau


@nb.njit(cache=True, error_model="numpy", inline="always")
def pair_force(dx, dy, r, rij, dvx, dvy, A, B, kn, kt):
    """Force on ``i`` from ``j`` at centre distance ``r`` [m] (Eqs. 3–4), friction included.

    ``(dx, dy) = x_i − x_j``; ``(dvx, dvy) = v_j − v_i``. Returns ``(fx, fy)`` [N]. The same
    arithmetic as the engine's :func:`pair_kernel` (mode 0), which it calls.
    """
    fx, fy, _, _, _ = pair_kernel(dx, dy, r * r, rij, dvx, dvy, A, 1.0 / B, kn, kt, 0)
    return fx, fy


@nb.njit(cache=True, error_model="numpy", inline="always")
def closest_on_segment(px, py, x0, y0, x1, y1):
    """Closest point of segment ``(x0, y0)–(x1, y1)`` to ``(px, py)``."""
    sx = x1 - x0
    sy = y1 - y0
    l2 = sx * sx + sy * sy
    t = 0.0
    if l2 > 0.0:
        t = ((px - x0) * sx + (py - y0) * sy) / l2
        t = min(1.0, max(0.0, t))
    return x0 + t * sx, y0 + t * sy


@nb.njit(cache=True, error_model="numpy", inline="always")
def wall_force(nx, ny, r, ri, vx, vy, A, B, kn, kw):
    """Force on an agent of radius ``ri`` at distance ``r`` [m] from a wall at rest, ``(nx, ny)``
    the unit normal from the wall to the agent; ``r`` may be negative (centre pushed past the
    line, see :func:`wall_pass`). Returns ``(fx, fy)`` [N]."""
    g = ri - r
    fn = A * math.exp(g / B)
    fx = 0.0
    fy = 0.0
    if g > 0.0:
        fn += kn * g
        tx = -ny
        ty = nx
        ft = -kw * g * (vx * tx + vy * ty)
        fx = ft * tx
        fy = ft * ty
    return fx + fn * nx, fy + fn * ny


@nb.njit(cache=True, error_model="numpy", inline="always")
def wall_pass(i, xi, yi, vxi, vyi, ri, walls, cw_start, cw_idx, c, par, wall_side, k_eval, mode):
    """Forces of the walls listed for wall-grid cell ``c`` on agent ``i``.

    Returns ``(fx, fy, pierced wall or -1, wxx, wxy, wyy)``; ``W = Σ κ_w g t tᵀ`` is the wall
    sliding-friction matrix (mode 1; zero in mode 0 where friction is in the force).

    Walls are impenetrable from the side the agent is on. ``wall_side[i, w]`` remembers that side
    as ``±(k + 1)``, ``k`` the evaluation counter ``k_eval``; it is trusted only if written at the
    previous evaluation (``|value| >= k_eval``), and it is written only while the centre projects
    inside the segment and is in contact. If a crowd pushes a centre past a wall line, the distance
    is continued to negative values, so the wall force keeps growing (``A e^{(R + depth)/B}``)
    instead of saturating at ``A e^{R/B}`` ≈ 35 kN, which dense crowds at ``v_d = 6`` exceed. A
    centre more than ``R`` past the line is reported as pierced.
    """
    A = par[P_A]
    inv_b = 1.0 / par[P_B]
    kn = par[P_KN]
    kw = par[P_KW]
    cut = par[P_CUT]
    fx = 0.0
    fy = 0.0
    wxx = 0.0
    wxy = 0.0
    wyy = 0.0
    pierced = -1
    rcw = ri + cut
    for k in range(cw_start[c], cw_start[c + 1]):
        w = cw_idx[k]
        x0 = walls[w, 0]
        y0 = walls[w, 1]
        sx = walls[w, 2] - x0
        sy = walls[w, 3] - y0
        l2 = sx * sx + sy * sy
        px = xi - x0
        py = yi - y0
        t = (px * sx + py * sy) / l2 if l2 > 0.0 else -1.0
        if t <= 0.0 or t >= 1.0:
            # Closest point is an end (a jamb): a point obstacle; sides do not apply.
            if t >= 1.0:
                px -= sx
                py -= sy
            r2 = px * px + py * py
            wall_side[i, w] = 0
            if r2 >= rcw * rcw or r2 == 0.0:
                continue
            r = math.sqrt(r2)
            nxw = px / r
            nyw = py / r
        else:
            inv = 1.0 / math.sqrt(l2)
            lnx = -sy * inv
            lny = sx * inv
            sd = px * lnx + py * lny
            mem = wall_side[i, w]
            if mem != 0 and abs(mem) >= k_eval:
                side = 1.0 if mem > 0 else -1.0
            else:
                side = 1.0 if sd >= 0.0 else -1.0
            r = sd * side
            if r < -ri:
                pierced = w
            wall_side[i, w] = int(side) * (k_eval + 1) if r < ri else 0
            if r >= rcw:
                continue
            nxw = side * lnx
            nyw = side * lny
        g = ri - r
        fn = A * math.exp(g * inv_b)
        if g > 0.0:
            fn += kn * g
            cw = kw * g
            if mode == 0:
                ft = -cw * (vxi * -nyw + vyi * nxw)
                fx -= ft * nyw
                fy += ft * nxw
            else:
                wxx += cw * nyw * nyw
                wxy -= cw * nxw * nyw
                wyy += cw * nxw * nxw
        fx += fn * nxw
        fy += fn * nyw
    return fx, fy, pierced, wxx, wxy, wyy


@nb.njit(cache=True, error_model="numpy", inline="always")
def pair_kernel(dx, dy, r2, rij, dvx, dvy, A, inv_b, kn, kt, mode):
    """Force on ``i`` from ``j`` (``r2 = |x_i − x_j|²``) and, for mode 1, the contact data.

    Returns ``(fx, fy, g, tx, ty)``: the overlap ``g = R_ij − r`` (negative without contact) and the
    tangent ``t``. Mode 0 includes the sliding friction ``κ_t g (Δv·t) t`` in the force; mode 1
    does not (the caller integrates it exactly).
    """
    r = math.sqrt(r2)
    inv = 1.0 / r
    nx = dx * inv
    ny = dy * inv
    g = rij - r
    fn = A * math.exp(g * inv_b)
    fx = 0.0
    fy = 0.0
    if g > 0.0:
        fn += kn * g
        if mode == 0:
            ft = kt * g * (dvx * -ny + dvy * nx)
            fx = -ft * ny
            fy = ft * nx
    return fx + fn * nx, fy + fn * ny, g, -ny, nx
