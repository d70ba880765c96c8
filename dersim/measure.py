"""From a discrete rod's strains to the quantities the paper reports (a ``Result``).

The root reactions come from the rod's own balance of the loads (``rod.forces``): the force and
moment carried across the clamp vertex, ``n(0) = S_0`` and ``m(0) = M_0``, which are the sums
``n(0) = n(L) + sum F`` and ``m(0) = m(L) + sum x x F`` of docs/physics.md, "Equilibrium", exact
for the discrete rod's own loads. The drag ``D`` is the sum of the edges' flow loads along ``e_X``
as that sweep applied them (``Evaluator.last_drag``).
"""

from __future__ import annotations

import numpy as np

from dersim.results import Result, Status, bending_moment
from dersim.rod.forces import Evaluator
from dersim.rod.model import RodModel, edge_arclength, turn_note, vertex_arclength, vertex_lengths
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
    s_v = vertex_arclength(n)
    l = vertex_lengths(n)
    out = []
    per = lambda v, b: v[b] if isinstance(v, (list, tuple, np.ndarray)) else v  # noqa: E731
    scenes = [model.scenes[r] for r in rods]
    drags = ev.last_drag()
    # What every rod needs, for the whole batch at once.
    kappa = np.hypot(q[:, :, 0], q[:, :, 1])
    halves = 0.5 * l[None, :] * kappa
    turns = np.degrees(np.max(2.0 * np.arctan(halves), axis=1))
    strains = np.max(np.abs(np.linalg.norm(np.diff(x, axis=1), axis=2) * n - 1.0), axis=1)
    curv = np.max(kappa * (1.0 + halves**2), axis=1)
    psis = np.arctan2(-frames[:, :, 1, 0], frames[:, :, 0, 0])
    for b, (rod, scene) in enumerate(zip(rods, scenes)):
        kx, ky, tw = q[b, :, 0], q[b, :, 1], q[b, :, 2]
        kappa_t = kappa[b]
        drag = float(drags[b])
        turn = float(turns[b])
        st = per(status, b)
        note = turn_note(turn, float(curv[b]))
        out.append(Result(
            method=method, status=st if isinstance(st, Status) else Status(st), reason=per(reason, b),
            iterations=int(per(iterations, b)), residual=float(residual[b]), floor=float(floor[b]), tol=float(tol),
            wall_time_s=float(per(wall_time_s, b)), n=n,
            s_nodes=np.arange(n + 1) / n, positions=x[b], s_frames=edge_arclength(n), frames=frames[b],
            s=s_v, kx=kx.copy(), ky=ky.copy(), twist=tw.copy(), kappa_t=kappa_t,
            psi=psis[b], root_force=root_force[b], root_moment=root_moment[b],
            root_bending_moment=bending_moment(root_moment[b], scene.clamp_frame()), drag=drag, tip=x[b, -1].copy(),
            max_strain=float(strains[b]),
            max_turn_deg=turn, scene=scene, state=RodState(q[b].copy()), notes=[note] if note else [],
        ))
    return out
