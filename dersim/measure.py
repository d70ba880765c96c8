"""From a discrete rod's strains to the quantities the paper reports (a ``Result``).

The root reactions come from the rod's own balance of the loads (``rod.forces``): the force and
moment carried across the clamp vertex, ``n(0) = S_0`` and ``m(0) = M_0``, which are the sums
``n(0) = n(L) + sum F`` and ``m(0) = m(L) + sum x x F`` of docs/physics.md, "Equilibrium", exact
for the discrete rod's own loads. The drag ``D`` is the sum of the edges' flow loads along ``e_X``
as that sweep applied them, and the largest turn, curvature and strain are taken over the rod, in
one more launch on the sweep's own frames (``Evaluator.last_summary``).
"""

from __future__ import annotations

import numpy as np

from dersim.results import Result, Status
from dersim.rod.forces import Evaluator
from dersim.rod.model import RodModel, edge_arclength, node_arclength, turn_note, vertex_arclength
from dersim.rod.state import RodState

__all__ = ["measure"]


def measure(model: RodModel, q, *, method: str, status, reason, iterations, residual=None, floor=None, tol: float,
            wall_time_s=0.0, load_factor=1.0, rods=None) -> list[Result]:
    """Results of rods of ``model`` (all, or ``rods``) at strains ``q (B, N, 3)``, one row per rod;
    one force launch (its sweep gives the geometry too).

    ``status``, ``reason``, ``iterations`` (and ``residual``, ``floor`` when the solver has them)
    are per rod; the residual is evaluated here otherwise.
    """
    q = np.asarray(q, dtype=float)
    rods = np.arange(model.count) if rods is None else np.asarray(rods, dtype=int)
    n = model.n
    ev = Evaluator.of(model)
    _, res, fl, root_force, root_moment = ev(q, rods, load_factor)
    x, frames = ev.last_geometry()
    residual = res if residual is None else np.asarray(residual)
    floor = fl if floor is None else np.asarray(floor)
    s_v, s_edges, s_nodes = vertex_arclength(n), edge_arclength(n), node_arclength(n)
    per = lambda v, b: v[b] if isinstance(v, (list, tuple, np.ndarray)) else v  # noqa: E731
    scenes = [model.scenes[r] for r in rods]
    summary, kappa, psis = ev.last_summary()  # drag, largest turn, curvature, strain; k_t; psi
    drags, turns, curv, strains = (summary[:, k].tolist() for k in range(4))
    # Mbar (results.bending_moment) leaves out m(0)'s component along e_z(0); every clamp frame turns
    # about e_Z (Scene.clamp_frame), so e_z(0) = e_Z and Mbar is the horizontal part of m(0).
    bending = np.hypot(root_moment[:, 0], root_moment[:, 1]).tolist()
    strains_t = q.transpose(0, 2, 1).copy()  # (B, 3, N): kx, ky, twist of each rod, contiguous
    tips = x[:, -1].copy()
    residual, floor = np.asarray(residual, dtype=float).tolist(), np.asarray(floor, dtype=float).tolist()
    out = []
    for b, scene in enumerate(scenes):
        st = per(status, b)
        turn = turns[b]
        note = turn_note(turn, curv[b])
        out.append(Result(
            method=method, status=st if isinstance(st, Status) else Status(st), reason=per(reason, b),
            iterations=int(per(iterations, b)), residual=residual[b], floor=floor[b], tol=float(tol),
            wall_time_s=float(per(wall_time_s, b)), n=n,
            s_nodes=s_nodes, positions=x[b], s_frames=s_edges, frames=frames[b],
            s=s_v, kx=strains_t[b, 0], ky=strains_t[b, 1], twist=strains_t[b, 2], kappa_t=kappa[b],
            psi=psis[b], root_force=root_force[b], root_moment=root_moment[b],
            root_bending_moment=bending[b], drag=drags[b], tip=tips[b],
            max_strain=strains[b],
            max_turn_deg=turn, scene=scene, state=RodState(q[b].copy()), notes=[note] if note else [],
        ))
    return out
