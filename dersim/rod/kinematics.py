"""The rod rebuilt from its strains: frames and centreline from the clamp, and the inverse map.

Crossing vertex ``i`` with Voronoi length ``l`` and strains ``q = (kx, ky, tw)`` takes edge
``i - 1``'s frame ``(d1, d2, t)`` (the clamp frame for ``i = 0``) to edge ``i``'s in three turns:

1. about ``t`` by ``(1 - w) m``, ``m = l tw`` the vertex's twist angle, giving the vertex
   directors ``A1, A2`` (``w = 1/2``: the vertex frame lies halfway in angle between its two
   edges'; at the clamp vertex ``w = 1``, so its frame is the clamp's own);
2. about the curvature binormal ``kb = l (kx A1 + ky A2)`` by ``2 atan(|kb| / 2)``: the Cayley
   rotation of Gibbs vector ``g = kb / 2``, ``R v = v + 2 (g x v + g x (g x v)) / (1 + |g|^2)``;
3. about the new tangent by ``w m``.

These are the exact inverse of the discrete strain definitions of Bergou et al. (2008) with a
vertex frame halfway between the edges' (docs/physics.md, "The discrete rod"): ``kb`` is the
curvature binormal ``2 t_{i-1} x t_i / (1 + t_{i-1} . t_i)`` and ``kx = kb . A1 / l``,
``ky = kb . A2 / l`` (``strains_from_frames`` computes them back; a test checks the round trip).

Everything beyond the vertex turns with it. A change ``dq`` of the vertex's strains turns it
(spatially) by ``J dq``; with the composition rule for angular velocities and the Cayley map's
``omega = 2 (dg + g x dg) / (1 + |g|^2)``, the columns of ``J`` are::

    J_kx = l (A1 + g x A1) / (1 + |g|^2),   J_ky = l (A2 + g x A2) / (1 + |g|^2),
    J_tw = l ((1 - w) t_{i-1} + w t_i)

(a test checks them against finite differences of the rebuilt frames).
"""

from __future__ import annotations

import numpy as np
from dersim._warp import wp

from dersim.rod.model import vertex_lengths

wp.set_module_options({"enable_backward": False})

__all__ = ["cayley", "vertex_turn", "strains_from_frames", "curvature_binormals"]


@wp.func
def cayley(g: wp.vec3d, two_den: wp.float64, v: wp.vec3d):
    """``v`` turned by the rotation of Gibbs vector ``g``; ``two_den = 2 / (1 + |g|^2)``."""
    gv = wp.cross(g, v)
    return v + (gv + wp.cross(g, gv)) * two_den


@wp.func
def vertex_turn(d1: wp.vec3d, d2: wp.vec3d, t: wp.vec3d, q: wp.vec3d, l: wp.float64, clamp_vertex: int):
    """Edge ``i``'s frame from edge ``i - 1``'s and vertex ``i``'s strains, and the columns of ``J``.

    Returns ``(d1, d2, t, j_kx, j_ky, j_tw)``.
    """
    half = wp.float64(0.5) * l * q[2]
    c = wp.cos(half)
    s = wp.sin(half)
    one = wp.float64(1.0)
    # Turn 1 by (1 - w) m and turn 3 by w m: m/2 each inside, 0 and m at the clamp vertex.
    ca = c
    sa = s
    cb = c
    sb = s
    w = wp.float64(0.5)
    if clamp_vertex != 0:
        ca = one
        sa = wp.float64(0.0)
        cb = c * c - s * s
        sb = wp.float64(2.0) * c * s
        w = one
    A1 = d1 * ca + d2 * sa
    A2 = d2 * ca - d1 * sa
    g = (A1 * q[0] + A2 * q[1]) * (wp.float64(0.5) * l)
    den = one / (one + wp.dot(g, g))
    two_den = wp.float64(2.0) * den
    tn = cayley(g, two_den, t)
    B1 = cayley(g, two_den, A1)
    B2 = wp.cross(tn, B1)  # the turned frame is right-handed, as (A1, A2, t) is
    n1 = B1 * cb + B2 * sb
    n2 = B2 * cb - B1 * sb
    j1 = (A1 + wp.cross(g, A1)) * (l * den)
    j2 = (A2 + wp.cross(g, A2)) * (l * den)
    j3 = (t * (one - w) + tn * w) * l
    return n1, n2, tn, j1, j2, j3


def _cross(a, b):
    """Row-wise cross product of (K, 3) arrays (``np.cross`` costs ten times more on short rods)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _transport(v, t1, t2):
    """Each row of ``v`` carried from unit ``t1`` to unit ``t2`` by the smallest rotation."""
    b = _cross(t1, t2)
    c = np.einsum("ij,ij->i", t1, t2)
    return v * c[:, None] + _cross(b, v) + b * (np.einsum("ij,ij->i", b, v) / (1.0 + c))[:, None]


def curvature_binormals(t, clamp):
    """``kb_i = 2 t_{i-1} x t_i / (1 + t_{i-1} . t_i)`` at each vertex (``t_{-1}`` the clamp's tangent)."""
    a = np.vstack([clamp[2], t[:-1]])
    return 2.0 * _cross(a, t) / (1.0 + np.einsum("ij,ij->i", a, t))[:, None]


def strains_from_frames(t, d1, clamp, twist_near=None):
    """The vertex strains ``(N, 3)`` of a rod given by its edges' unit tangents and directors ``e_x``.

    The inverse of the rebuild: the twist angle ``m_i`` turns edge ``i - 1``'s ``e_x``, carried to
    edge ``i`` by parallel transport, into edge ``i``'s (on the branch nearest ``twist_near * l``
    when given, else the principal one: less than half a turn per vertex); ``kb`` gives the
    curvatures in the vertex frame, edge ``i``'s frame turned back by ``w m`` about its tangent.

    Parameters
    ----------
    t, d1 : ndarray, shape (N, 3)
    clamp : ndarray, shape (3, 3)
        The clamp frame's rows ``e_x, e_y, e_z``.
    twist_near : ndarray, shape (N,), optional
        Twist rates to pick the branch of each twist angle from.
    """
    t = np.asarray(t, dtype=float)
    d1 = np.asarray(d1, dtype=float)
    n = t.shape[0]
    l = vertex_lengths(n)
    a = np.vstack([clamp[2], t[:-1]])
    d1_prev = np.vstack([clamp[0], d1[:-1]])
    carried = _transport(d1_prev, a, t)
    m = np.arctan2(np.einsum("ij,ij->i", _cross(carried, d1), t), np.einsum("ij,ij->i", carried, d1))
    if twist_near is not None:
        m += 2.0 * np.pi * np.round((np.asarray(twist_near) * l - m) / (2.0 * np.pi))
    kb = curvature_binormals(t, clamp)
    w = np.full(n, 0.5)
    w[0] = 1.0
    d2 = _cross(t, d1)
    c, s = np.cos(w * m)[:, None], np.sin(w * m)[:, None]
    kx = np.einsum("ij,ij->i", kb, c * d1 - s * d2) / l
    ky = np.einsum("ij,ij->i", kb, s * d1 + c * d2) / l
    return np.stack([kx, ky, m / l], axis=1)
