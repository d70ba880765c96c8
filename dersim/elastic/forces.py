"""The fused force evaluation of one rod: frames, elastic forces and external loads.

Launch overhead dominates a 100-node rod on the CPU (``solver-notes.md``), so all terms are
``wp.func``s evaluated by one thread per rod inside a single kernel; the relaxation kernel
(``relax.py``) calls the same functions in its pseudo-time loop. Each external load is guarded
by its flag, so a scene without flow never evaluates the drag law.
"""

import warp as wp

from dersim.elastic.bend import (
    bend_dtheta,
    bend_energy,
    bend_moment,
    curvature_binormal,
    kb_dot_grad_a,
    kb_dot_grad_b,
    vertex_d1,
    vertex_d2,
)
from dersim.elastic.stretch import stretch_energy, stretch_gradient
from dersim.elastic.twist import twist_energy, twist_moment
from dersim.frames import material_d1, material_d2, parallel_transport, signed_angle, wrap_angle
from dersim.loads.aero import aero_force
from dersim.loads.body import body_nodal_force
from dersim.loads.terminal import tip_moment_edge_force
from dersim.rod import (
    AERO_TABLE,
    HAS_AERO,
    HAS_BODY,
    HAS_TIP_FORCE,
    HAS_TIP_MOMENT,
    RodArrays,
    RodCoeffs,
)

wp.set_module_options({"enable_backward": False})

_HAS_BODY = wp.constant(HAS_BODY)
_HAS_AERO = wp.constant(HAS_AERO)
_HAS_TIP_FORCE = wp.constant(HAS_TIP_FORCE)
_HAS_TIP_MOMENT = wp.constant(HAS_TIP_MOMENT)
_AERO_TABLE = wp.constant(AERO_TABLE)


@wp.func
def e_z():
    return wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(1.0))


@wp.func
def rod_update_frames(n: int, nb: int, eb: int, c: RodCoeffs, s: RodArrays):
    """Carry each reference frame to its edge's new tangent, rebuild directors and reference twist.

    The reference twist is unwrapped against its previous value, so a vertex that twists past
    ``pi`` between two updates keeps counting instead of jumping by ``2 pi``.
    """
    for j in range(n):
        t = wp.normalize(s.x[nb + j + 1] - s.x[nb + j])
        a1 = parallel_transport(s.ref1[eb + j], s.tang[eb + j], t)
        a1 = wp.normalize(a1 - t * wp.dot(a1, t))
        s.ref1[eb + j] = a1
        s.tang[eb + j] = t
        th = s.theta[eb + j]
        s.d1[eb + j] = material_d1(a1, t, th)
        s.d2[eb + j] = material_d2(a1, t, th)
    for j in range(n):
        t = s.tang[eb + j]
        u = parallel_transport(c.clamp_d1, e_z(), t)
        if j > 0:
            u = parallel_transport(s.ref1[eb + j - 1], s.tang[eb + j - 1], t)
        ang = signed_angle(u, s.ref1[eb + j], t)
        prev = s.mref[eb + j]
        s.mref[eb + j] = prev + wrap_angle(ang - prev)


@wp.func
def rod_elastic_forces(n: int, nb: int, eb: int, c: RodCoeffs, s: RodArrays):
    """Zero the forces, add ``-dE/dq`` of stretching, bending and twisting; return ``E``."""
    h = c.h
    zero = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    for i in range(n + 1):
        s.f[nb + i] = zero
    for j in range(n):
        s.q[eb + j] = wp.float64(0.0)
    energy = wp.float64(0.0)
    for j in range(n):
        e = s.x[nb + j + 1] - s.x[nb + j]
        energy = energy + stretch_energy(e, s.rest[eb + j], c.ea)
        g = stretch_gradient(e, s.rest[eb + j], c.ea)
        s.f[nb + j] = s.f[nb + j] + g
        s.f[nb + j + 1] = s.f[nb + j + 1] - g
    for i in range(n):
        b = s.x[nb + i + 1] - s.x[nb + i]
        # Vertex 0 joins the clamp (a fixed ghost edge along e_Z with the clamp frame) over h/2.
        a = e_z() * h
        l = wp.float64(0.5) * h
        theta_p = wp.float64(0.0)
        if i > 0:
            a = s.x[nb + i] - s.x[nb + i - 1]
            l = h
            theta_p = s.theta[eb + i - 1]
        kb = curvature_binormal(a, b)
        m = s.theta[eb + i] - theta_p + s.mref[eb + i]
        # The vertex frame is edge i's turned back by w m: halfway (w = 1/2) at an interior
        # vertex, the clamp frame itself (w = 1) at the clamp vertex, which lives at s = 0.
        w = wp.float64(0.5)
        if i == 0:
            w = wp.float64(1.0)
        D1 = vertex_d1(s.d1[eb + i], s.d2[eb + i], wp.float64(2.0) * w * m)
        D2 = vertex_d2(s.d1[eb + i], s.d2[eb + i], wp.float64(2.0) * w * m)
        energy = energy + bend_energy(kb, D1, D2, l, c.ei_x, c.ei_y, c.kx0, c.ky0)
        energy = energy + twist_energy(m, l, c.gj, c.tau0)
        u = bend_moment(kb, D1, D2, l, c.ei_x, c.ei_y, c.kx0, c.ky0)
        # gt = dE_b/d(angle of D): D turns with theta_i by (1 - w) and with theta_{i-1} by w.
        gt = wp.float64(2.0) * bend_dtheta(kb, D1, D2, l, c.ei_x, c.ei_y, c.kx0, c.ky0)
        tq = twist_moment(m, l, c.gj, c.tau0)
        # dE/dm at fixed edge angles: the twisting moment and the bending's -w gt; it moves the
        # nodes through the reference twist, d m_ref/da = kb/(2|a|), d m_ref/db = kb/(2|b|).
        dm = tq - w * gt
        ga = kb_dot_grad_a(a, b, kb, u) + kb * (dm / (wp.float64(2.0) * wp.length(a)))
        gb = kb_dot_grad_b(a, b, kb, u) + kb * (dm / (wp.float64(2.0) * wp.length(b)))
        # dE/dx_{i-1} = -ga, dE/dx_i = ga - gb, dE/dx_{i+1} = gb; forces are minus these.
        if i > 0:
            s.f[nb + i - 1] = s.f[nb + i - 1] + ga
            s.q[eb + i - 1] = s.q[eb + i - 1] - (w * gt - tq)
        s.f[nb + i] = s.f[nb + i] + gb - ga
        s.f[nb + i + 1] = s.f[nb + i + 1] - gb
        s.q[eb + i] = s.q[eb + i] - ((wp.float64(1.0) - w) * gt + tq)
    return energy


@wp.func
def rod_external_forces(
    n: int, nb: int, eb: int, c: RodCoeffs, s: RodArrays, load_factor: wp.float64,
    table_cd: wp.array(dtype=wp.float64), table_cl: wp.array(dtype=wp.float64),
):
    """Add the scene's loads, scaled by ``load_factor`` (continuation), to the nodal forces."""
    h = c.h
    if (c.flags & _HAS_BODY) != 0:
        for i in range(n + 1):
            w = h
            if i == 0 or i == n:
                w = wp.float64(0.5) * h
            s.f[nb + i] = s.f[nb + i] + body_nodal_force(c.body, w * load_factor)
    if (c.flags & _HAS_AERO) != 0:
        use_table = int(0)
        if (c.flags & _AERO_TABLE) != 0:
            use_table = 1
        for j in range(n):
            fa = aero_force(s.tang[eb + j], s.d1[eb + j], s.d2[eb + j], c.cauchy, c.cd_cos, c.cd_const,
                            c.cl_sin2, use_table, table_cd, table_cl)
            # The edge's load h f, evaluated with its own tangent and frame, split to its ends.
            fa = fa * (wp.float64(0.5) * h * load_factor)
            s.f[nb + j] = s.f[nb + j] + fa
            s.f[nb + j + 1] = s.f[nb + j + 1] + fa
    if (c.flags & _HAS_TIP_FORCE) != 0:
        s.f[nb + n] = s.f[nb + n] + c.tip_force * load_factor
    if (c.flags & _HAS_TIP_MOMENT) != 0:
        e = s.x[nb + n] - s.x[nb + n - 1]
        fm = tip_moment_edge_force(c.tip_moment, e) * load_factor
        s.f[nb + n] = s.f[nb + n] + fm
        s.f[nb + n - 1] = s.f[nb + n - 1] - fm
        s.q[eb + n - 1] = s.q[eb + n - 1] + wp.dot(c.tip_moment, s.tang[eb + n - 1]) * load_factor


@wp.kernel
def eval_forces_kernel(
    n: int,
    coeffs: wp.array(dtype=RodCoeffs),
    s: RodArrays,
    load_factor: wp.array(dtype=wp.float64),
    table_cd: wp.array(dtype=wp.float64),
    table_cl: wp.array(dtype=wp.float64),
    update_frames: int,
    with_loads: int,
    energy: wp.array(dtype=wp.float64),
):
    """Frames (optionally), elastic energy and forces, and (optionally) the loads of each rod."""
    b = wp.tid()
    c = coeffs[b]
    nb = b * (n + 1)
    eb = b * n
    if update_frames != 0:
        rod_update_frames(n, nb, eb, c, s)
    energy[b] = rod_elastic_forces(n, nb, eb, c, s)
    if with_loads != 0:
        rod_external_forces(n, nb, eb, c, s, load_factor[b], table_cd, table_cl)
