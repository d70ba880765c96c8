"""From a discrete rod's state to the paper's quantities (numpy, on the host).

The root reactions come from the global balance of the loads (``physics.md`` section 3):
``n(0) = n(L) + sum F_i`` and ``m(0) = m(L) + sum x_i x F_i`` over the nodal loads, which on the
discrete rod is exact for its own equilibrium.
"""

from __future__ import annotations

import numpy as np

from dersim.loads import LoadAero, LoadBody, LoadTipForce, LoadTipMoment
from dersim.params import Scene
from dersim.results import Result, bending_moment, curvature_nodes
from dersim.rod import RodStateHost, edge_arclength, vertex_arclength, vertex_lengths, voronoi_weights


def edge_frames(state: RodStateHost) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Directors ``d1 = e_x``, ``d2 = e_y`` and unit tangents ``t`` of each edge, shape (N, 3) each."""
    t = state.x[1:] - state.x[:-1]
    t = t / np.linalg.norm(t, axis=1)[:, None]
    a1 = state.ref1 - t * np.einsum("ij,ij->i", state.ref1, t)[:, None]
    a1 /= np.linalg.norm(a1, axis=1)[:, None]
    a2 = np.cross(t, a1)
    c, s = np.cos(state.theta)[:, None], np.sin(state.theta)[:, None]
    return c * a1 + s * a2, -s * a1 + c * a2, t


def vertex_strains(scene: Scene, state: RodStateHost):
    """``kx, ky, twist`` at each vertex (per unit length) and where they live."""
    d1, _, t = edge_frames(state)
    theta_p = np.concatenate([[0.0], state.theta[:-1]])
    m = state.theta - theta_p + state.mref
    kx, ky = vertex_curvatures(t, d1, scene.clamp_frame(), m)
    return vertex_arclength(state.n), kx, ky, m / vertex_lengths(state.n)


def vertex_curvatures(t, d1, clamp, m):
    """``kx, ky`` at each vertex from the edges' unit tangents ``t``, directors ``d1`` and the
    twist angle ``m`` at each vertex (the definitions of ``elastic/bend.py``).

    Vertex ``i`` joins edge ``i-1`` (the clamp's tangent for ``i = 0``) to edge ``i``; its frame is
    halfway in angle between its edges', and the clamp frame at the clamp vertex.
    """
    a = np.vstack([clamp[2], t[:-1]])
    kb = 2.0 * cross_rows(a, t) / (1.0 + np.einsum("ij,ij->i", a, t))[:, None]
    w = np.full(len(m), 0.5)
    w[0] = 1.0
    d2 = cross_rows(t, d1)
    c, s = np.cos(w * m)[:, None], np.sin(w * m)[:, None]
    l = vertex_lengths(len(m))
    return np.einsum("ij,ij->i", kb, c * d1 - s * d2) / l, np.einsum("ij,ij->i", kb, s * d1 + c * d2) / l


def cross_rows(a, b):
    """Row-wise cross product of (N, 3) arrays (``np.cross`` costs ten times more on short rods)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def nodal_loads(scene: Scene, state: RodStateHost) -> tuple[np.ndarray, np.ndarray]:
    """External nodal forces (N+1, 3) and the drag-only nodal forces, as the kernels apply them."""
    n = state.n
    h = 1.0 / n
    forces = np.zeros((n + 1, 3))
    aero_nodal = np.zeros((n + 1, 3))
    body = scene.load(LoadBody)
    if body is not None:
        forces += voronoi_weights(n)[:, None] * np.asarray(body.force)
    aero = scene.load(LoadAero)
    if aero is not None and aero.cauchy > 0.0:
        d1, d2, t = edge_frames(state)
        fe = aero.per_length(t, d1, d2) * (0.5 * h)
        aero_nodal[:-1] += fe
        aero_nodal[1:] += fe
        forces += aero_nodal
    tip = scene.load(LoadTipForce)
    if tip is not None:
        forces[-1] += np.asarray(tip.force)
    return forces, aero_nodal


def make_result(
    scene: Scene, state: RodStateHost, *, method: str, converged: bool, reason: str, iterations: int,
    residual: float, wall_time_s: float, extra: dict | None = None,
) -> Result:
    n = state.n
    d1, d2, t = edge_frames(state)
    s, kx, ky, twist = vertex_strains(scene, state)
    kappa_t = np.hypot(kx, ky)
    forces, aero_nodal = nodal_loads(scene, state)
    root_force = forces.sum(axis=0)
    root_moment = np.cross(state.x, forces).sum(axis=0)
    tip_m = scene.load(LoadTipMoment)
    if tip_m is not None:
        root_moment = root_moment + np.asarray(tip_m.moment)
    lengths = np.linalg.norm(state.x[1:] - state.x[:-1], axis=1)
    return Result(
        method=method,
        converged=bool(converged),
        reason=reason,
        iterations=int(iterations),
        residual=float(residual),
        wall_time_s=float(wall_time_s),
        n=n,
        s_nodes=np.arange(n + 1) / n,
        positions=state.x.copy(),
        s_frames=edge_arclength(n),
        frames=np.stack([d1, d2, t], axis=1),
        s=s,
        kx=kx,
        ky=ky,
        twist=twist,
        kappa_t=kappa_t,
        psi=np.arctan2(-d2[:, 0], d1[:, 0]),
        root_force=root_force,
        root_moment=root_moment,
        root_bending_moment=bending_moment(root_moment, scene.clamp_frame()),
        drag=float(aero_nodal[:, 0].sum()),
        tip=state.x[-1].copy(),
        curvature_nodes=curvature_nodes(s, kappa_t),
        max_strain=float(np.max(np.abs(lengths * n - 1.0))),
        extra=dict(extra or {}),
    )
