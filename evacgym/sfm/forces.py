"""The forces of the paper (Eqs. 1–4, SPEC §3), one small numba function per term.

For agent ``i``: ``m dv_i/dt = f_d + Σ_j f_s + Σ_j f_p`` over agents and walls ``j`` (Eq. 1):

=====================  ==========================================  ==========================
term                   formula                                     function
=====================  ==========================================  ==========================
desire (Eq. 2)         ``m (v_d ê_d − v_i) / τ``                   :func:`desire`
social (Eq. 3)         ``A exp(g/B) n_ij``, ``g = R_ij − r_ij``    :func:`social`
body (Eq. 4, 2nd)      ``k_n g n_ij`` when ``g > 0``               :func:`body`
sliding (Eq. 4, 1st)   ``κ_t g (Δv_ji · t_ij) t_ij`` when ``g > 0``  :func:`sliding`
wall social, body      the same with ``R_ij = R_i``, walls at rest  :func:`social`, :func:`body`
wall sliding           ``−κ_w g (v_i · t) t``                      :func:`wall_sliding`
=====================  ==========================================  ==========================

``n_ij`` points from ``j`` to ``i``, ``t_ij`` is ``n_ij`` turned +90°, ``Δv_ji = v_j − v_i``.
For walls, ``r`` is the distance to the closest point of the segment. Each wall segment acts on
its own (per-segment walls, as LAMMPS-style segment walls do): where two segments meet at a
concave corner an agent in the corner feels both; at a free end (a door jamb) the closest point
is the end point, which then acts as a point obstacle. The social force is dropped beyond a
surface gap of ``social_cutoff`` (``SFMParams``).

Options of the paper's unstated choices (``docs/fidelity.md``; defaults keep the behaviour above):
each wall has a group (room / exit / panel) with its own ``κ_w`` (``Settings.kappa_w``,
``kappa_w_exit``, ``kappa_w_panel``); ``Settings.wall_ends = False`` drops the end-point (jamb)
interaction; ``Settings.coulomb_mu >= 0`` caps the sliding friction at ``μ |f_n|`` (velocity Verlet,
mode 0, only).

How ``e^{g/B}`` of the social forces is evaluated is a numerical choice (``Numerics.social_exp``,
``Settings.social_exp``): :func:`exp_inline` (the default since engine 0.3.0: glibc's algorithm
inlined, the same bits as ``math.exp`` on x86-64 glibc with FMA), ``math.exp`` (engine 0.2's), or
:func:`exp_table` (cheaper, relative error ≤ 2.4e-12).

The engine's loops (:mod:`.integrate`) call :func:`pair_kernel` (one agent pair) and
:func:`wall_pass` (the walls near one agent), which compose the terms; tests call the same
functions. To add a term, write it here as an ``inline="always"`` function and add it where
``pair_kernel`` or ``wall_pass`` sums the others (docs/performance.md walks through an example).
"""

from __future__ import annotations

import math
import struct
from decimal import Decimal, localcontext

import llvmlite.ir as _ir
import numba as nb
import numpy as np
from numba import types as _types
from numba.extending import intrinsic as _intrinsic

from .neighbours import cell_of

__all__ = ["SOCIAL_EXPS", "exp_inline", "exp_table", "social_exp", "desire", "social", "body", "sliding", "wall_sliding", "coulomb_cap", "sliding_decay", "wall_propagator",
           "near_weight", "pair_kernel", "wall_pass", "closest_on_segment"]

_INLINE = dict(cache=True, error_model="numpy", inline="always")


# ------------------------------------------------------------------------- exponentials
#: ``social_exp`` settings (``Numerics``): how ``e^{g/B}`` is evaluated, by code.
SOCIAL_EXPS = ("libm", "inline", "table")


@_intrinsic
def _fma(typingctx, a, b, c):
    """``a b + c`` rounded once (LLVM ``llvm.fma.f64``; one instruction on CPUs with FMA)."""
    def codegen(context, builder, signature, args):
        d = _ir.DoubleType()
        return builder.call(builder.module.declare_intrinsic("llvm.fma", [d], _ir.FunctionType(d, [d, d, d])), args)
    return _types.float64(_types.float64, _types.float64, _types.float64), codegen


@_intrinsic
def _bits(typingctx, a):
    """The IEEE bits of a double as a uint64."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], _ir.IntType(64))
    return _types.uint64(_types.float64), codegen


@_intrinsic
def _from_bits(typingctx, a):
    """The double of IEEE bits (uint64)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], _ir.DoubleType())
    return _types.float64(_types.uint64), codegen


_EXP_BITS = 7
_EXP_N = 1 << _EXP_BITS


def _exp_table() -> np.ndarray:
    """``2^(k/N) ≈ H_k (1 + T_k)``, ``k < N = 128``: ``[bits(T_k), bits(H_k) − (k << 52)/N]`` for each
    ``k`` (the table of the ARM optimized-routines / glibc ``exp``, computed here in 60-digit
    decimal arithmetic; ``H_k`` and ``T_k`` correctly rounded)."""
    out = np.zeros(2 * _EXP_N, dtype=np.uint64)
    u = lambda d: struct.unpack("<Q", struct.pack("<d", d))[0]  # noqa: E731
    with localcontext() as ctx:
        ctx.prec = 60
        ln2 = Decimal(2).ln()
        for k in range(_EXP_N):
            e = (ln2 * k / _EXP_N).exp()
            h = float(e)
            out[2 * k] = u(float((e - Decimal(h)) / Decimal(h)))
            out[2 * k + 1] = (u(h) - ((k << 52) // _EXP_N)) % (1 << 64)
    return out


_EXP_TAB = _exp_table()
_INV_LN2_N = float.fromhex("0x1.71547652b82fep0") * _EXP_N
_NEG_LN2_HI_N = float.fromhex("-0x1.62e42fefa0000p-8")
_NEG_LN2_LO_N = float.fromhex("-0x1.cf79abc9e3b3ap-47")
_SHIFT = float.fromhex("0x1.8p52")
_C2 = float.fromhex("0x1.ffffffffffdbdp-2")
_C3 = float.fromhex("0x1.555555555543cp-3")
_C4 = float.fromhex("0x1.55555cf172b91p-5")
_C5 = float.fromhex("0x1.1111167a4d017p-7")


@nb.njit(cache=True, error_model="numpy", inline="always")
def exp_inline(x):
    """``e^x`` by the algorithm of glibc's (ARM optimized-routines) ``exp`` with fused multiply-adds,
    inlined into the caller (no library call): ``x = k ln2/128 + r``, ``e^x = 2^(k/128) e^r``, a
    128-entry table and a degree-5 polynomial in ``r``; error ≤ 0.51 ulp. On x86-64 glibc with FMA
    (the ``__exp_fma`` variant) it gives the same bits as ``math.exp`` (tested on millions of
    arguments, tests/sfm/test_pair_speed_options.py). ``|x| ≥ 512`` and NaN go to ``math.exp``."""
    if not abs(x) < 512.0:
        return math.exp(x)
    kd = _fma(_INV_LN2_N, x, _SHIFT)
    ki = _bits(kd)
    kd -= _SHIFT
    r = _fma(kd, _NEG_LN2_LO_N, _fma(kd, _NEG_LN2_HI_N, x))
    idx = 2 * (ki % _EXP_N)
    tail = _from_bits(_EXP_TAB[idx])
    scale = _from_bits(_EXP_TAB[idx + 1] + (ki << (52 - _EXP_BITS)))
    r2 = r * r
    tmp = _fma(r2 * r2, _fma(r, _C5, _C4), _fma(r2, _fma(r, _C3, _C2), tail + r))
    return _fma(scale, tmp, scale)


@nb.njit(cache=True, error_model="numpy", inline="always")
def exp_table(x):
    """A cheaper ``e^x``: the table and two-part reduction of :func:`exp_inline`, without the
    table's correction term and with a degree-3 polynomial in ``|r| ≤ ln2/256``: relative error
    ≤ ``r⁴/24`` ≈ 2.4e-12 against ``math.exp`` (measured:
    tests/sfm/test_pair_speed_options.py). ``|x| ≥ 512`` and NaN go to ``math.exp``."""
    if not abs(x) < 512.0:
        return math.exp(x)
    kd = _fma(_INV_LN2_N, x, _SHIFT)
    ki = _bits(kd)
    kd -= _SHIFT
    r = _fma(kd, _NEG_LN2_LO_N, _fma(kd, _NEG_LN2_HI_N, x))
    scale = _from_bits(_EXP_TAB[2 * (ki % _EXP_N) + 1] + (ki << (52 - _EXP_BITS)))
    return _fma(scale, _fma(r * r, _fma(r, 1.0 / 6.0, 0.5), r), scale)


@nb.njit(cache=True, error_model="numpy", inline="always")
def social_exp(u, how):
    """``e^u`` for the social force by ``Numerics.social_exp`` code ``how`` (:data:`SOCIAL_EXPS`):
    0 ``math.exp`` (the platform's libm), 1 :func:`exp_inline`, 2 :func:`exp_table`."""
    if how == 1:
        return exp_inline(u)
    if how == 2:
        return exp_table(u)
    return math.exp(u)


# ----------------------------------------------------------------------------------- terms
@nb.njit(**_INLINE)
def desire(v_des, ex, ey, vx, vy, m_tau):
    """Eq. 2: desire force ``(m/τ) (v_des ê − v)`` [N]; ``m_tau = m/τ`` [kg/s], ``v_des`` [m/s]."""
    return m_tau * (v_des * ex - vx), m_tau * (v_des * ey - vy)


@nb.njit(**_INLINE)
def social(g, A, inv_b, how=0):
    """Eq. 3: magnitude of the social force ``A e^{g/B}`` [N] along ``n``; ``g = R_ij − r_ij`` [m],
    ``inv_b = 1/B`` [1/m]; ``how``: how the exponential is evaluated (:func:`social_exp`)."""
    return A * social_exp(g * inv_b, how)


@nb.njit(**_INLINE)
def body(g, kn):
    """Eq. 4, second term: magnitude of the body force ``k_n g`` [N] along ``n`` (for ``g > 0``)."""
    return kn * g


@nb.njit(**_INLINE)
def sliding(g, kt, dvx, dvy, tx, ty):
    """Eq. 4, first term: tangential component ``κ_t g (Δv_ji · t)`` [N] of the sliding friction on
    ``i`` (for ``g > 0``), ``Δv_ji = v_j − v_i`` [m/s]; the force is this times ``t``."""
    return kt * g * (dvx * tx + dvy * ty)


@nb.njit(**_INLINE)
def wall_sliding(g, kw, vx, vy, tx, ty):
    """Wall friction: tangential component ``−κ_w g (v_i · t)`` [N] (for ``g > 0``); the wall is at
    rest, so it opposes the agent's own sliding."""
    return -(kw * g) * (vx * tx + vy * ty)


@nb.njit(**_INLINE)
def coulomb_cap(ft, fn, mu):
    """Coulomb cap on a sliding-friction component: ``ft`` clipped to ``[−μ |f_n|, μ |f_n|]`` [N];
    ``mu < 0`` means no cap (``ft`` returned unchanged, the paper's Eq. 4)."""
    if mu >= 0.0:
        cap = mu * abs(fn)
        if ft > cap:
            return cap
        if ft < -cap:
            return -cap
    return ft


@nb.njit(**_INLINE)
def sliding_decay(g, kt, s2):
    """Exact decay factor of a contact's relative sliding velocity over a sub-step ``s``
    (split integrator): ``exp(−2 κ_t g s / m)``, with ``s2 = −2 s/m`` [s/kg]."""
    return math.exp(s2 * (kt * g))


@nb.njit(**_INLINE)
def wall_propagator(wxx, wxy, wyy, s):
    """``exp(−W s)`` of the symmetric wall-friction matrix ``W = Σ κ_w g t tᵀ / m`` [1/s] as
    ``(xx, xy, yy)``, ``s`` [s] (by its eigenvalues; the identity without wall contact)."""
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
        return ch - sh * (wxx - mu), -sh * wxy, ch - sh * (wyy - mu)
    return 1.0, 0.0, 1.0


@nb.njit(**_INLINE)
def near_weight(gap, g0, g1):
    """Multiple time stepping: the share of a pair's social force that is *near* (computed every
    step) at surface gap ``gap`` [m]: 1 below ``g0``, 0 above ``g1``, a smoothstep in between; the
    rest, ``1 − weight``, is *far* (applied as an impulse every few steps)."""
    if gap <= g0:
        return 1.0
    if gap >= g1:
        return 0.0
    u = (g1 - gap) / (g1 - g0)
    return u * u * (3.0 - 2.0 * u)


@nb.njit(**_INLINE)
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


# ------------------------------------------------------------------------------ composed
@nb.njit(**_INLINE)
def pair_kernel(dx, dy, r2, rij, dvx, dvy, A, inv_b, kn, kt, mode, mu=-1.0, how=0):
    """Force on ``i`` from ``j`` (``(dx, dy) = x_i − x_j``, ``r2 = |x_i − x_j|²`` [m²],
    ``(dvx, dvy) = v_j − v_i`` [m/s]) and the contact data.

    Returns ``(fx, fy, g, tx, ty)``: the force [N], the overlap ``g = R_ij − r`` [m] (negative
    without contact) and the tangent ``t``. Mode 0 includes the sliding friction (Eq. 4, first
    term) in the force; mode 1 does not (the split integrator integrates it exactly). ``mu >= 0``
    caps the sliding friction at ``μ |f_n|`` (:func:`coulomb_cap`, mode 0); ``mu < 0``: no cap.
    ``how`` picks the exponential of the social force (:func:`social_exp`; 0: ``math.exp``).
    """
    r = math.sqrt(r2)
    inv = 1.0 / r
    nx = dx * inv
    ny = dy * inv
    g = rij - r
    fn = social(g, A, inv_b, how)
    fx = 0.0
    fy = 0.0
    if g > 0.0:
        fn += body(g, kn)
        if mode == 0:
            ft = coulomb_cap(sliding(g, kt, dvx, dvy, -ny, nx), fn, mu)
            fx = -ft * ny
            fy = ft * nx
    return fx + fn * nx, fy + fn * ny, g, -ny, nx


@nb.njit(**_INLINE)
def wall_pass(i, xi, yi, vxi, vyi, ri, geometry, settings, wall_side, k_eval, mode):
    """Forces of the walls near agent (slot) ``i`` at ``(xi, yi)`` [m], velocity [m/s], radius [m].

    Returns ``(fx, fy, pierced wall or -1, wxx, wxy, wyy)``; ``W = Σ κ_w g t tᵀ`` is the wall
    sliding-friction matrix (mode 1; zero in mode 0 where friction is in the force).

    Walls are impenetrable from the side the agent is on. ``wall_side[i, w]`` remembers that side
    as ``±(k + 1)``, ``k`` the evaluation counter ``k_eval``; it is trusted only if written at the
    previous evaluation (``|value| >= k_eval``), and it is written only while the centre projects
    inside the segment and is in contact. If a crowd pushes a centre past a wall line, the distance
    is continued to negative values, so the wall force keeps growing (``A e^{(R + depth)/B}``)
    instead of saturating at ``A e^{R/B}`` ≈ 35 kN, which dense crowds at ``v_d = 6`` exceed. A
    centre more than ``R`` past the line is reported as pierced.

    Each wall's friction is its group's (``geometry.wall_group``: 0 room ``settings.kappa_w``, 1 exit
    ``kappa_w_exit``, 2 panel ``kappa_w_panel``). With ``settings.wall_ends`` false the end points
    (jambs) do not act. ``settings.coulomb_mu >= 0`` caps the friction (mode 0).
    """
    A = settings.A
    inv_b = 1.0 / settings.B
    kn = settings.k_n
    kw_room = settings.kappa_w
    kw_exit = settings.kappa_w_exit
    kw_panel = settings.kappa_w_panel
    ends = settings.wall_ends
    mu = settings.coulomb_mu
    how = settings.social_exp
    groups = geometry.wall_group
    cut = settings.cutoff
    walls = geometry.walls
    cw_start = geometry.wall_start
    cw_idx = geometry.wall_idx
    g = geometry
    c = cell_of(xi, yi, g.wall_x0, g.wall_y0, g.wall_inv, g.wall_nx, g.wall_ny)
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
            wall_side[i, w] = 0
            if not ends:
                continue
            if t >= 1.0:
                px -= sx
                py -= sy
            r2 = px * px + py * py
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
        fn = social(g, A, inv_b, how)
        if g > 0.0:
            fn += body(g, kn)
            grp = groups[w]
            kw = kw_room if grp == 0 else (kw_exit if grp == 1 else kw_panel)
            if mode == 0:
                ft = coulomb_cap(wall_sliding(g, kw, vxi, vyi, -nyw, nxw), fn, mu)
                fx -= ft * nyw
                fy += ft * nxw
            else:
                cw = kw * g
                wxx += cw * nyw * nyw
                wxy -= cw * nxw * nyw
                wyy += cw * nxw * nxw
        fx += fn * nxw
        fy += fn * nyw
    return fx, fy, pierced, wxx, wxy, wyy
