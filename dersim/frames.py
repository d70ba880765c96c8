"""Frames of the discrete rod: parallel transport, signed angles, material directors.

Each edge ``j`` carries a reference frame ``(a1_j, a2_j = t_j x a1_j)`` adapted to its tangent and
carried along in pseudo-time by parallel transport (Bergou et al. 2010, "time-parallel" reference
frames). Its material frame ``(d1, d2) = (e_x, e_y)`` is the reference frame turned by the edge
angle ``theta_j`` about ``t_j``, right-handed (``physics.md`` section 7).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

F64_ONE = wp.constant(wp.float64(1.0))


@wp.func
def parallel_transport(v: wp.vec3d, t1: wp.vec3d, t2: wp.vec3d):
    """Rotate ``v`` by the smallest rotation taking unit ``t1`` to unit ``t2``.

    Rodrigues' formula with the unnormalised axis ``b = t1 x t2`` (``|b| = sin phi``):
    ``R v = cos(phi) v + b x v + (b.v) b / (1 + cos phi)``. Antiparallel tangents (a rod folded
    back on itself within one step) have no unique transport; ``v`` is returned unchanged.
    """
    b = wp.cross(t1, t2)
    c = wp.dot(t1, t2)
    if c <= wp.float64(-1.0) + wp.float64(1.0e-14):
        return v
    return v * c + wp.cross(b, v) + b * (wp.dot(b, v) / (F64_ONE + c))


@wp.func
def signed_angle(u: wp.vec3d, v: wp.vec3d, axis: wp.vec3d):
    """Angle that turns ``u`` into ``v`` about ``axis`` (both perpendicular to it), in ``(-pi, pi]``."""
    return wp.atan2(wp.dot(wp.cross(u, v), axis), wp.dot(u, v))


@wp.func
def wrap_angle(a: wp.float64):
    """``a`` brought into ``(-pi, pi]``."""
    two_pi = wp.float64(6.283185307179586)
    return a - two_pi * wp.floor((a + wp.float64(3.141592653589793)) / two_pi)


@wp.func
def material_d1(a1: wp.vec3d, t: wp.vec3d, theta: wp.float64):
    """``e_x = cos(theta) a1 + sin(theta) (t x a1)``."""
    return a1 * wp.cos(theta) + wp.cross(t, a1) * wp.sin(theta)


@wp.func
def material_d2(a1: wp.vec3d, t: wp.vec3d, theta: wp.float64):
    """``e_y = -sin(theta) a1 + cos(theta) (t x a1)``."""
    return a1 * (-wp.sin(theta)) + wp.cross(t, a1) * wp.cos(theta)
