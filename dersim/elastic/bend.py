"""Bending energy at a vertex, anisotropic, with natural curvature, in the vertex's own frame.

Vertex ``i`` joins edge ``a = e^{i-1}`` and edge ``b = e^i`` (for the clamp vertex, ``a`` is the
clamp tangent and does not move). The curvature binormal (Bergou et al. 2008, Eq. 1)::

    kb = 2 a x b / (|a||b| + a.b)                 (|kb| = 2 tan(phi/2), phi the turning angle)

approximates ``l (kx e_x + ky e_y)`` with the Voronoi length ``l`` (``physics.md`` section 7:
``kx`` is the rate of rotation about ``e_x`` and pairs with ``(EI)_x``).

Which frame ``e_x, e_y`` at the vertex? Bergou averages the energies taken with each adjacent
edge's directors. For a naturally twisted ribbon with ``lambda << 1`` that locks: edges whose
frames differ by the twist ``m`` per edge mix ``EIx sin^2(m/2)`` into the easy bending, so at
``tau0 = 360 deg``, ``lambda = 0.0022`` and N = 100 the easy stiffness comes out 45 % too high
(measured: the tip of the terminal-moment ribbon moved by a factor 8 from N = 12 to N = 50).
Here the vertex has its own directors, halfway in angle between the two edges' (and at the
clamp vertex, which lives at ``s = 0``, the clamp's own: ``m/2`` becomes ``m`` there, so that
its stiffness is the root section's; measured, this makes the root curvature second order)::

    D1 = cos(m/2) d1_i - sin(m/2) d2_i,   D2 = sin(m/2) d1_i + cos(m/2) d2_i
    kappa_x = kb.D1,   kappa_y = kb.D2,   E_b = 1/(2 l) [EIx (kappa_x - l kx0)^2 + EIy (kappa_y - l ky0)^2]

with ``m = theta_i - theta_{i-1} + m_ref`` the integrated twist (``twist.py``). Rotating edge
``i``'s directors back by ``m/2`` about ``t_i`` and carrying them to the vertex changes no
component along ``kb``, which is perpendicular to both tangents.

Gradients. With ``U = dE_b/dkb`` (directors held fixed) the chain rule through ``kb`` is exact,
because moving an edge turns its directors only along its own tangent (parallel transport) and
``kb`` is perpendicular to it. For fixed ``U``, with ``chi = |a||b| + a.b``::

    d(kb.U)/da = [2 b x U - (kb.U)(|b| a/|a| + b)] / chi
    d(kb.U)/db = [2 U x a - (kb.U)(|a| b/|b| + a)] / chi

The twist enters through ``dD1/dm = -D2/2``, ``dD2/dm = D1/2``; turning edge ``i`` by ``dtheta``
also turns ``D`` by ``dtheta`` directly, so ``E_b`` depends on ``theta_{i-1}`` and ``theta_i``
symmetrically: ``dE_b/dtheta_{i-1} = dE_b/dtheta_i = -dE_b/dm|_kb =
[EIx (kappa_x - l kx0) kappa_y - EIy (kappa_y - l ky0) kappa_x] / (2 l)``, and ``dE_b/dm`` at
fixed edge angles moves the nodes through the reference twist like the twisting moment does.
"""

import warp as wp


@wp.func
def curvature_binormal(a: wp.vec3d, b: wp.vec3d):
    return wp.cross(a, b) * (wp.float64(2.0) / (wp.length(a) * wp.length(b) + wp.dot(a, b)))


@wp.func
def kb_dot_grad_a(a: wp.vec3d, b: wp.vec3d, kb: wp.vec3d, u: wp.vec3d):
    """``d(kb.u)/da`` with ``u`` fixed."""
    la = wp.length(a)
    lb = wp.length(b)
    chi = la * lb + wp.dot(a, b)
    return (wp.cross(b, u) * wp.float64(2.0) - (a * (lb / la) + b) * wp.dot(kb, u)) / chi


@wp.func
def kb_dot_grad_b(a: wp.vec3d, b: wp.vec3d, kb: wp.vec3d, u: wp.vec3d):
    """``d(kb.u)/db`` with ``u`` fixed."""
    la = wp.length(a)
    lb = wp.length(b)
    chi = la * lb + wp.dot(a, b)
    return (wp.cross(u, a) * wp.float64(2.0) - (b * (la / lb) + a) * wp.dot(kb, u)) / chi


@wp.func
def vertex_d1(d1: wp.vec3d, d2: wp.vec3d, m: wp.float64):
    """The vertex director ``D1``: edge ``i``'s ``d1`` turned back by half the twist ``m``."""
    h = wp.float64(0.5) * m
    return d1 * wp.cos(h) - d2 * wp.sin(h)


@wp.func
def vertex_d2(d1: wp.vec3d, d2: wp.vec3d, m: wp.float64):
    h = wp.float64(0.5) * m
    return d1 * wp.sin(h) + d2 * wp.cos(h)


@wp.func
def bend_energy(kb: wp.vec3d, D1: wp.vec3d, D2: wp.vec3d, l: wp.float64,
                ei_x: wp.float64, ei_y: wp.float64, kx0: wp.float64, ky0: wp.float64):
    cx = wp.dot(kb, D1) - l * kx0
    cy = wp.dot(kb, D2) - l * ky0
    return (ei_x * cx * cx + ei_y * cy * cy) / (wp.float64(2.0) * l)


@wp.func
def bend_moment(kb: wp.vec3d, D1: wp.vec3d, D2: wp.vec3d, l: wp.float64,
                ei_x: wp.float64, ei_y: wp.float64, kx0: wp.float64, ky0: wp.float64):
    """``U = dE_b/dkb`` with the directors held fixed."""
    cx = wp.dot(kb, D1) - l * kx0
    cy = wp.dot(kb, D2) - l * ky0
    return (D1 * (ei_x * cx) + D2 * (ei_y * cy)) / l


@wp.func
def bend_dtheta(kb: wp.vec3d, D1: wp.vec3d, D2: wp.vec3d, l: wp.float64,
                ei_x: wp.float64, ei_y: wp.float64, kx0: wp.float64, ky0: wp.float64):
    """``dE_b/dtheta`` of either adjacent edge angle (and minus ``dE_b/dm`` at fixed angles)."""
    kx = wp.dot(kb, D1)
    ky = wp.dot(kb, D2)
    return (ei_x * (kx - l * kx0) * ky - ei_y * (ky - l * ky0) * kx) / (wp.float64(2.0) * l)
