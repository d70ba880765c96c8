"""The exact linearisation of the generalized forces: ``K v`` and ``K^T v`` in O(N), to round-off.

``K = -dG/dq`` is the stiffness of the discrete rod in its own coordinates (``rod.forces``). It is
dense (a change of one vertex's strains turns everything beyond it), but its action on a vector
follows the two sweeps of ``G`` and costs the same, O(N). This module differentiates those sweeps
by hand.

The variation of the state
--------------------------
A change ``dq`` of the strains turns edge ``i``'s frame, spatially, by

    Theta_i = Theta_{i-1} + J_i dq_i,        Theta_{-1} = the clamp's own turn (0; ``e_Z`` for ``d/dpsi0``)

(``rod.kinematics``: ``J_i`` turns everything beyond vertex ``i``), so ``dt_i = Theta_i x t_i`` and
the same for ``e_x, e_y``. The columns ``j_k`` of ``J_i`` turn with the frame of edge ``i - 1`` and
change with the vertex's own strains:

    dj_k = Theta_{i-1} x j_k + L_k dq_i,     L_k = d j_k / d q_i  (the previous frame held)

(``turn_derivatives``). An edge's load changes as ``df_i = A_i Theta_i``: zero for the weight and
the dead tip force; for the flow, ``A_i`` is the derivative of the sectional law with respect to a
turn of the section (``aero_rotation_jacobian``).

The tip-to-root sweep ``M_i = M_{i+1} + h t_i x (S_{i+1} + f_i / 2)``, ``S_i = S_{i+1} + f_i`` varies as

    dM_i = dM_{i+1} + h [ (Theta_i x t_i) x Y_i + t_i x (dS_{i+1} + df_i / 2) ],   Y_i = S_{i+1} + f_i / 2
    dS_i = dS_{i+1} + df_i,                    dS_N = 0,  dM_N = 0   (dead tip force, fixed tip moment)

and ``G_i = J_i^T M_i - l_i E (q_i - q0_i)`` as ``dG_i = [dj_k . M_i + j_k . dM_i]_k - l_i E dq_i``.
That is ``-K dq`` (``rod_jvp``).

The transpose
-------------
``K^T w`` is the adjoint of the same steps taken in reverse (``rod_vjp``): with ``w`` the seed of
``dG``, ``Mb_i = Mb_{i-1} + J_i w_i`` and ``Sb_i = Sb_{i-1} + h Mb_{i-1} x t_{i-1}`` (root to tip),
``Fb_i = Sb_i + (h/2) Mb_i x t_i``; each edge's turn collects
``h t_i x (Y_i x Mb_i) + A_i^T Fb_i + sum_k j_k,i+1 x (w_{i+1,k} M_{i+1})``, and tip to root the turns'
adjoints add up, ``Tb_i = Tb_{i+1} + (that)``, giving ``dqb_i = J_i^T Tb_i + sum_k L_k^T (w_ik M_i) - l_i E w_i``.

Tests check ``K v`` against central differences of ``G`` and the dense Jacobian, and ``K^T`` against
the transpose of the dense ``K`` (tests/test_tangent.py).
"""

from __future__ import annotations

from dersim._warp import wp

from dersim.loads.aero import LIFT_GUARD, MODE_FLOW_NORMAL, MODE_TABLE, aero_coefficient_table
from dersim.rod.forces import RodWork, law_mode, rod_forces
from dersim.rod.model import HAS_AERO, RodArrays, vertex_length

wp.set_module_options({"enable_backward": False})

__all__ = ["RodLinear", "linear_arrays", "turn_derivatives", "aero_tangent", "aero_rotation_jacobian",
           "rod_linearize", "rod_jvp", "rod_vjp", "KINK"]

_HAS_AERO = wp.constant(HAS_AERO)
_MODE_TABLE = wp.constant(MODE_TABLE)
_MODE_FLOW_NORMAL = wp.constant(MODE_FLOW_NORMAL)
# |cos psi| has a corner at psi = 90 deg (an edge-on section): within KINK of it (relative) the drag
# law's derivative in c11 is taken as the mean of its two one-sided values, 0, as a central
# difference across the corner gives.
KINK = 1e-12
_KINK = wp.constant(wp.float64(KINK))
_TWO_PI = wp.constant(wp.float64(6.283185307179586))


@wp.struct
class RodLinear:
    """What the linearisation keeps per vertex, for ``C`` states of ``N`` edges (``[C N]`` each)."""

    jm: wp.array(dtype=wp.mat33d)  # rows j_k x M_i: dj_k . M_i = Theta_{i-1} . (j_k x M_i) + ...
    lm: wp.array(dtype=wp.mat33d)  # rows L_k^T M_i: ... + dq_i . (L_k^T M_i)
    aero: wp.array(dtype=wp.mat33d)  # df_i = aero_i Theta_i (the flow's load on edge i, per turn)


def linear_arrays(count: int, n: int, device) -> RodLinear:
    lin = RodLinear()
    for name in ("jm", "lm", "aero"):
        setattr(lin, name, wp.zeros(count * n, dtype=wp.mat33d, device=device))
    return lin


@wp.func
def turn_derivatives(d1: wp.vec3d, d2: wp.vec3d, t: wp.vec3d, q: wp.vec3d, l: wp.float64, clamp_vertex: int):
    """``d j_k / d q`` of ``vertex_turn`` (``rod.kinematics``) with the incoming frame held: three
    matrices whose columns are the derivatives in ``kx``, ``ky``, ``tw``."""
    one = wp.float64(1.0)
    half = wp.float64(0.5) * l * q[2]
    ca = wp.cos(half)
    sa = wp.sin(half)
    w = wp.float64(0.5)
    if clamp_vertex != 0:
        ca = one
        sa = wp.float64(0.0)
        w = one
    a1 = (one - w) * l  # d(first turn angle)/d tw
    A1 = d1 * ca + d2 * sa
    A2 = d2 * ca - d1 * sa
    dA1 = A2 * a1  # per unit d tw
    dA2 = A1 * (-a1)
    hl = wp.float64(0.5) * l
    g = (A1 * q[0] + A2 * q[1]) * hl
    gx = A1 * hl
    gy = A2 * hl
    gt = (dA1 * q[0] + dA2 * q[1]) * hl
    den = one / (one + wp.dot(g, g))
    two_den = wp.float64(2.0) * den
    tn = t + (wp.cross(g, t) + wp.cross(g, wp.cross(g, t))) * two_den
    c1 = A1 + wp.cross(g, A1)
    c2 = A2 + wp.cross(g, A2)
    # d den = -2 den^2 (g . dg)
    ex = wp.float64(-2.0) * den * den * wp.dot(g, gx)
    ey = wp.float64(-2.0) * den * den * wp.dot(g, gy)
    et = wp.float64(-2.0) * den * den * wp.dot(g, gt)
    j1x = (c1 * ex + wp.cross(gx, A1) * den) * l
    j1y = (c1 * ey + wp.cross(gy, A1) * den) * l
    j1t = (c1 * et + (dA1 + wp.cross(gt, A1) + wp.cross(g, dA1)) * den) * l
    j2x = (c2 * ex + wp.cross(gx, A2) * den) * l
    j2y = (c2 * ey + wp.cross(gy, A2) * den) * l
    j2t = (c2 * et + (dA2 + wp.cross(gt, A2) + wp.cross(g, dA2)) * den) * l
    # the new tangent turns by the Cayley map's omega = 2 den (dg + g x dg)
    ox = (gx + wp.cross(g, gx)) * two_den
    oy = (gy + wp.cross(g, gy)) * two_den
    ot = (gt + wp.cross(g, gt)) * two_den
    j3x = wp.cross(ox, tn) * (w * l)
    j3y = wp.cross(oy, tn) * (w * l)
    j3t = wp.cross(ot, tn) * (w * l)
    L1 = wp.matrix_from_cols(j1x, j1y, j1t)
    L2 = wp.matrix_from_cols(j2x, j2y, j2t)
    L3 = wp.matrix_from_cols(j3x, j3y, j3t)
    return L1, L2, L3


@wp.func
def _table_slope(table: wp.array(dtype=wp.float64), psi: wp.float64):
    """The slope of ``aero.aero_coefficient_table``'s linear interpolation at ``psi``."""
    k = table.shape[0]
    u = psi / _TWO_PI * wp.float64(k)
    u = u - wp.float64(k) * wp.floor(u / wp.float64(k))
    i0 = int(wp.floor(u)) % k
    i1 = (i0 + 1) % k
    return (table[i1] - table[i0]) * wp.float64(k) / _TWO_PI


@wp.func
def aero_tangent(t: wp.vec3d, d1: wp.vec3d, d2: wp.vec3d, dt: wp.vec3d, dd1: wp.vec3d, dd2: wp.vec3d,
                 cauchy: wp.float64, cd_cos: wp.float64, cd_const: wp.float64, cl_sin2: wp.float64, mode: int,
                 table_cd: wp.array(dtype=wp.float64), table_cl: wp.array(dtype=wp.float64)):
    """The change of ``aero.aero_force`` when the section's ``t, e_x, e_y`` change by ``dt, dd1, dd2``."""
    zero = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    one = wp.float64(1.0)
    c11 = d1[0]
    c21 = d2[0]
    c31 = t[0]
    c32 = t[1]
    dc11 = dd1[0]
    dc21 = dd2[0]
    dc31 = dt[0]
    dc32 = dt[1]
    s31 = wp.max(one - c31 * c31, wp.float64(0.0))
    rr = c11 * c11 + c21 * c21
    if rr <= wp.float64(0.0) or s31 <= wp.float64(0.0):
        return zero
    cd = wp.float64(0.0)
    cl = wp.float64(0.0)
    dcd = wp.float64(0.0)
    dcl = wp.float64(0.0)
    if (mode & _MODE_TABLE) != 0:
        psi = wp.atan2(-c21, c11)
        dpsi = (c21 * dc11 - c11 * dc21) / rr
        cd = aero_coefficient_table(table_cd, psi)
        cl = aero_coefficient_table(table_cl, psi)
        dcd = _table_slope(table_cd, psi) * dpsi
        dcl = _table_slope(table_cl, psi) * dpsi
    else:
        r = wp.sqrt(rr)
        sign = wp.float64(0.0)
        if c11 > _KINK * r:
            sign = one
        elif c11 < -_KINK * r:
            sign = -one
        dr = (c11 * dc11 + c21 * dc21) / rr  # d r / r
        cd = cd_cos * wp.abs(c11) / r + cd_const
        dcd = cd_cos * (sign * dc11 - wp.abs(c11) * dr) / r
        cl = cl_sin2 * (wp.float64(-2.0) * c11 * c21 / rr)
        dcl = cl_sin2 * wp.float64(-2.0) * ((dc11 * c21 + c11 * dc21) - wp.float64(2.0) * c11 * c21 * dr) / rr
    ex = wp.vec3d(one, wp.float64(0.0), wp.float64(0.0))
    ey = wp.vec3d(wp.float64(0.0), one, wp.float64(0.0))
    sq31 = wp.sqrt(s31)
    dsq31 = -c31 * dc31 / sq31
    out = (dt * (-c31) - t * dc31) * (cauchy * cd * sq31) + (ex - t * c31) * (cauchy * (dcd * sq31 + cd * dsq31))
    s32 = wp.max(one - c32 * c32, wp.float64(0.0))
    if (mode & _MODE_FLOW_NORMAL) != 0:
        out = out + wp.cross(dt, ex) * (cauchy * cl * sq31) + wp.cross(t, ex) * (cauchy * (dcl * sq31 + cl * dsq31))
    elif s32 > wp.float64(LIFT_GUARD):
        r32 = one / wp.sqrt(s32)
        fac = s31 * r32
        dfac = wp.float64(-2.0) * c31 * dc31 * r32 + s31 * c32 * dc32 * r32 * r32 * r32
        out = out + (dt * (-c32) - t * dc32) * (cauchy * cl * fac) + (ey - t * c32) * (cauchy * (dcl * fac + cl * dfac))
    return out


@wp.func
def aero_rotation_jacobian(t: wp.vec3d, d1: wp.vec3d, d2: wp.vec3d, cauchy: wp.float64, cd_cos: wp.float64,
                           cd_const: wp.float64, cl_sin2: wp.float64, mode: int,
                           table_cd: wp.array(dtype=wp.float64), table_cl: wp.array(dtype=wp.float64)):
    """``A`` with ``d aero_force = A Theta`` when the section turns by the small rotation ``Theta``."""
    z = wp.float64(0.0)
    o = wp.float64(1.0)
    ex = wp.vec3d(o, z, z)
    ey = wp.vec3d(z, o, z)
    ez = wp.vec3d(z, z, o)
    a = aero_tangent(t, d1, d2, wp.cross(ex, t), wp.cross(ex, d1), wp.cross(ex, d2), cauchy, cd_cos, cd_const, cl_sin2,
                     mode, table_cd, table_cl)
    b = aero_tangent(t, d1, d2, wp.cross(ey, t), wp.cross(ey, d1), wp.cross(ey, d2), cauchy, cd_cos, cd_const, cl_sin2,
                     mode, table_cd, table_cl)
    c = aero_tangent(t, d1, d2, wp.cross(ez, t), wp.cross(ez, d1), wp.cross(ez, d2), cauchy, cd_cos, cd_const, cl_sin2,
                     mode, table_cd, table_cl)
    return wp.matrix_from_cols(a, b, c)


@wp.func
def rod_linearize(ar: RodArrays, rod: int, c: int, q: wp.array(dtype=wp.vec3d), w: RodWork, lin: RodLinear,
                  g: wp.array(dtype=wp.vec3d), load_factor: wp.float64):
    """``G`` at ``q`` (``rod_forces``, whose sweeps fill ``w``) and what ``rod_jvp``/``rod_vjp`` need
    besides: each vertex's ``j_k x M_i`` and ``L_k^T M_i`` (the only way ``dj_k`` enters ``dG``) and
    each edge's ``A``. Returns ``rod_forces``' values."""
    r, fl, S, M = rod_forces(ar, rod, c, q, w, g, load_factor, 1)
    n = ar.n
    h = ar.h
    L = ar.loads[rod]
    vb = rod * n
    cb = c * n
    mode = law_mode(L)
    e1 = L.clamp_d1
    e2 = L.clamp_d2
    et = L.clamp_t
    for i in range(n):
        l = vertex_length(i, h)
        clamp_vertex = int(0)
        if i == 0:
            clamp_vertex = 1
        L1, L2, L3 = turn_derivatives(e1, e2, et, q[cb + i], l, clamp_vertex)
        Mi = w.m[cb + i]
        lin.jm[cb + i] = wp.matrix_from_rows(wp.cross(w.j1[cb + i], Mi), wp.cross(w.j2[cb + i], Mi),
                                             wp.cross(w.j3[cb + i], Mi))
        lin.lm[cb + i] = wp.matrix_from_rows(wp.transpose(L1) * Mi, wp.transpose(L2) * Mi, wp.transpose(L3) * Mi)
        e1 = w.d1[cb + i]
        e2 = w.d2[cb + i]
        et = w.t[cb + i]
        A = wp.mat33d()
        if (L.flags & _HAS_AERO) != 0:
            factor = ar.edge_factor[vb + i]
            A = aero_rotation_jacobian(et, e1, e2, L.cauchy * factor[0], L.cd_cos, L.cd_const, L.cl_sin2, mode,
                                       ar.table_cd, ar.table_cl) * (h * load_factor)
        lin.aero[cb + i] = A
    return r, fl, S, M


@wp.func
def rod_jvp(ar: RodArrays, rod: int, c: int, w: RodWork, lin: RodLinear, v: wp.array(dtype=wp.vec3d), k: int,
            theta0: wp.vec3d, turn: wp.array(dtype=wp.vec3d), out: wp.array(dtype=wp.vec3d)):
    """``out_k = -(dG/dq) v_k`` (``K v``) for vector ``k`` (entries ``k N ... k N + N - 1`` of ``v``,
    ``out`` and the scratch ``turn``) at state ``c`` of rod ``rod``; ``theta0`` turns the clamp."""
    n = ar.n
    h = ar.h
    half = wp.float64(0.5)
    vb = rod * n
    cb = c * n
    kb = k * n
    theta = theta0
    for i in range(n):
        dq = v[kb + i]
        theta = theta + w.j1[cb + i] * dq[0] + w.j2[cb + i] * dq[1] + w.j3[cb + i] * dq[2]
        turn[kb + i] = theta
    zero = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    dS = zero
    dM = zero
    for kk in range(n):
        i = n - 1 - kk
        th = turn[kb + i]
        prev = theta0
        if i > 0:
            prev = turn[kb + i - 1]
        t = w.t[cb + i]
        f = w.fe[cb + i]
        df = lin.aero[cb + i] * th
        Y = w.s[cb + i] - f * half
        dM = dM + (wp.cross(wp.cross(th, t), Y) + wp.cross(t, dS + df * half)) * h
        dS = dS + df
        dq = v[kb + i]
        l = vertex_length(i, h)
        ei = ar.stiffness[vb + i]
        # dj_k . M_i = Theta_{i-1} . (j_k x M_i) + dq_i . (L_k^T M_i), both kept by the linearisation
        dg = (lin.jm[cb + i] * prev + lin.lm[cb + i] * dq
              + wp.vec3d(wp.dot(w.j1[cb + i], dM), wp.dot(w.j2[cb + i], dM), wp.dot(w.j3[cb + i], dM)))
        dg = dg - wp.vec3d(ei[0] * dq[0], ei[1] * dq[1], ei[2] * dq[2]) * l
        out[kb + i] = -dg


@wp.func
def rod_vjp(ar: RodArrays, rod: int, c: int, w: RodWork, lin: RodLinear, v: wp.array(dtype=wp.vec3d), k: int,
            turn: wp.array(dtype=wp.vec3d), out: wp.array(dtype=wp.vec3d)):
    """``out_k = -(dG/dq)^T v_k`` (``K^T v``) for vector ``k`` at state ``c`` of rod ``rod``."""
    n = ar.n
    h = ar.h
    half = wp.float64(0.5)
    vb = rod * n
    cb = c * n
    kb = k * n
    zero = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    # Root to tip: the adjoints of the moments and forces carried, and each edge's own turn adjoint
    # (kept in ``turn``), and each vertex's local strain adjoint (kept in ``out``).
    Mb = zero
    Sb = zero
    for i in range(n):
        if i > 0:
            Sb = Sb + wp.cross(Mb, w.t[cb + i - 1]) * h
        wi = v[kb + i]
        j1 = w.j1[cb + i]
        j2 = w.j2[cb + i]
        j3 = w.j3[cb + i]
        Mb = Mb + j1 * wi[0] + j2 * wi[1] + j3 * wi[2]
        t = w.t[cb + i]
        Fb = Sb + wp.cross(Mb, t) * (half * h)
        Y = w.s[cb + i] - w.fe[cb + i] * half
        tb = wp.cross(t, wp.cross(Y, Mb)) * h + wp.transpose(lin.aero[cb + i]) * Fb
        # dj_k = Theta_{i-1} x j_k + L_k dq_i with seed w_ik M_i: Theta_{i-1} collects j_k x (w_ik M_i)
        # and dq_i collects L_k^T (w_ik M_i), the rows the linearisation kept.
        if i > 0:
            turn[kb + i - 1] = turn[kb + i - 1] + wp.transpose(lin.jm[cb + i]) * wi
        turn[kb + i] = tb
        l = vertex_length(i, h)
        ei = ar.stiffness[vb + i]
        out[kb + i] = wp.transpose(lin.lm[cb + i]) * wi - wp.vec3d(ei[0] * wi[0], ei[1] * wi[1], ei[2] * wi[2]) * l
    # Tip to root: the turn of edge i moves everything beyond, so its adjoint sums the edges' beyond.
    Tb = zero
    for kk in range(n):
        i = n - 1 - kk
        Tb = Tb + turn[kb + i]
        j1 = w.j1[cb + i]
        j2 = w.j2[cb + i]
        j3 = w.j3[cb + i]
        gq = out[kb + i] + wp.vec3d(wp.dot(j1, Tb), wp.dot(j2, Tb), wp.dot(j3, Tb))
        out[kb + i] = -gq


@wp.kernel
def _linearize_kernel(ar: RodArrays, rod_of: wp.array(dtype=int), load_factor: wp.array(dtype=wp.float64),
                      q: wp.array(dtype=wp.vec3d), w: RodWork, lin: RodLinear, g: wp.array(dtype=wp.vec3d),
                      residual: wp.array(dtype=wp.float64), floor: wp.array(dtype=wp.float64),
                      root_force: wp.array(dtype=wp.vec3d), root_moment: wp.array(dtype=wp.vec3d)):
    c = wp.tid()
    r, fl, S, M = rod_linearize(ar, rod_of[c], c, q, w, lin, g, load_factor[c])
    residual[c] = r
    floor[c] = fl
    root_force[c] = S
    root_moment[c] = M


@wp.kernel
def _jvp_kernel(ar: RodArrays, rod_of: wp.array(dtype=int), state_of: wp.array(dtype=int), w: RodWork,
                lin: RodLinear, v: wp.array(dtype=wp.vec3d), theta0: wp.array(dtype=wp.vec3d),
                turn: wp.array(dtype=wp.vec3d), out: wp.array(dtype=wp.vec3d)):
    k = wp.tid()
    c = state_of[k]
    rod_jvp(ar, rod_of[c], c, w, lin, v, k, theta0[k], turn, out)


@wp.kernel
def _vjp_kernel(ar: RodArrays, rod_of: wp.array(dtype=int), state_of: wp.array(dtype=int), w: RodWork,
                lin: RodLinear, v: wp.array(dtype=wp.vec3d), turn: wp.array(dtype=wp.vec3d),
                out: wp.array(dtype=wp.vec3d)):
    k = wp.tid()
    c = state_of[k]
    rod_vjp(ar, rod_of[c], c, w, lin, v, k, turn, out)
