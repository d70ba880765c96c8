"""Several equilibria at one point: the distinct states a scene has, each with its stability.

Which equilibrium a solve returns depends on its path. ``all_states`` collects the states that
several paths reach and then looks for more by deflation:

1. the relaxation from the straight rod (a load ramp's stable state);
2. continuations in a parameter (``via``, by default ``psi0_deg`` for a scene in flow) that reach
   the point from either end of its range, following the branch through its folds;
3. deflated Newton (Farrell, Birkisson and Funke, SIAM J. Sci. Comput. 37, A2026, 2015) from the
   straight rod and from each state found: Newton on ``M(q) G(q)`` with
   ``M(q) = prod_i (1 / |q - q_i|^2 + 1)`` (``|.|`` the energy norm), which is not zero at the known
   states ``q_i``, so Newton cannot converge to them again. The deflated step is the plain Newton
   step ``dq`` scaled by ``1 / (1 - grad(M) . dq / M)`` (Sherman-Morrison).

A state counts as new when it lies farther than ``DISTINCT`` (relative, energy norm) from every
state kept. Each state carries how it was found and its stability verdict.
"""

from __future__ import annotations

import numpy as np

from dersim.branch.continuation import continuation
from dersim.branch.params import get_param
from dersim.loads import LoadAero
from dersim.measure import measure
from dersim.results import Result, Status
from dersim.rod.model import RodModel, vertex_lengths
from dersim.rod.state import RodState
from dersim.scene import Scene
from dersim.solvers.krylov import gmres
from dersim.solvers.stability import assess
from dersim.solvers.stiffness import Stiffness
from dersim.validate import check_int, check_tol

__all__ = ["all_states", "deflated_newton", "DISTINCT"]

DISTINCT = 1e-4  # relative energy-norm distance above which two equilibria are different states
POWER = 2.0
SHIFT = 1.0
MAX_TURN = 0.5  # radians per vertex per step (a trust region)
NEWTON_MAX = 60


def deflated_newton(model: RodModel, q0: np.ndarray, known: list, *, tol: float = 1e-9, max_iter: int = NEWTON_MAX):
    """Newton-Krylov from ``q0`` on the residual deflated at the ``known`` states; ``(q, converged)``."""
    n = model.n
    l = vertex_lengths(n)
    op = Stiffness(model, q0[None])
    D = op.diagonal.reshape(-1)
    q = q0.copy()
    for _ in range(max_iter):
        if op.residual[0] < tol:
            return q, True
        sol = gmres(op.matvec, op.G.reshape(1, -1), precond=D[None], tol=1e-8, maxiter=80)
        dq = sol.x[0]
        # grad(M) . dq / M = sum_i -p |e_i|^(-p-2) (e_i . dq)_D / m_i, e_i = q - q_i
        ratio = 0.0
        for r in known:
            e = q.reshape(-1) - r.reshape(-1)
            dist = np.sqrt(np.sum(D * e * e))
            m_i = dist**-POWER + SHIFT
            ratio += -POWER * dist ** (-POWER - 2.0) * float(np.sum(D * e * dq)) / m_i
        dq = dq / (1.0 - ratio) if abs(1.0 - ratio) > 1e-12 else dq
        turn = float(np.max(l * np.linalg.norm(dq.reshape(n, 3), axis=1)))
        if not np.isfinite(turn):
            return q, False
        q = q + min(1.0, MAX_TURN / max(turn, 1e-300)) * dq.reshape(n, 3)
        op.update(q[None])
    return q, bool(op.residual[0] < tol)


def _distinct(q, kept, D):
    for r in kept:
        e = (q - r).reshape(-1)
        scale = max(np.sqrt(np.sum(D * r.reshape(-1) ** 2)), 1.0)
        if np.sqrt(np.sum(D * e * e)) <= DISTINCT * scale:
            return False
    return True


def all_states(scene: Scene, n: int = 50, *, via: str | None = None, tol: float = 1e-9, max_states: int = 8,
               deflation: bool = True, device=None) -> list[Result]:
    """The distinct equilibria of ``scene`` at ``n`` edges that the paths above reach.

    Returns one ``Result`` per state (stable ones first, then by root moment), each with
    ``stability`` and a note saying how it was found.
    """
    n = check_int("n", n, 4)
    tol = check_tol("tol", tol)
    check_int("max_states", max_states, 1)
    from dersim.solvers import solve

    model = RodModel.build([scene], n, device=device)
    D = Stiffness(model, RodState.straight(scene, n).q[None]).diagonal.reshape(-1)
    kept, how = [], []

    def keep(q, label):
        if len(kept) < max_states and _distinct(q, kept, D):
            kept.append(np.array(q))
            how.append(label)

    ramp = solve(scene, n, tol=tol, device=device)
    if ramp.converged:
        keep(ramp.state.q, "the relaxation from the straight rod")
    if via is None and scene.load(LoadAero) is not None and scene.load(LoadAero).cauchy > 0:
        via = "psi0_deg"
    if via is not None:
        target = get_param(scene, via)
        ends = {"psi0_deg": (0.0, 180.0)}.get(via)
        if ends is None:
            raise ValueError(f"via must be 'psi0_deg' (continuation across the incidences), got {via!r}")
        for end in ends:
            if end == target:
                continue
            br = continuation(scene.with_(psi0_deg=end), via, target, n=n, tol=tol, max_points=400, ds=0.05,
                              ds_max=0.3, device=device)
            if br.completed and abs(br.points[-1].value - target) < 1e-9:
                keep(br.points[-1].state, f"continuation in {via} from {end:g}")
    if deflation:
        starts = [RodState.straight(scene, n).q] + [q.copy() for q in kept]
        for start in starts:
            if len(kept) >= max_states:
                break
            q, ok = deflated_newton(model, start, kept, tol=tol)
            if ok:
                keep(q, "deflated Newton")
    if not kept:
        return [ramp]
    results = measure(model, np.stack(kept), method="dr", status=[Status.CONVERGED] * len(kept),
                      reason=["equilibrium"] * len(kept), iterations=[0] * len(kept), tol=tol,
                      rods=np.zeros(len(kept), dtype=int))
    verdicts = assess(model, np.stack(kept), rods=np.zeros(len(kept), dtype=int))
    for r, v, label in zip(results, verdicts, how):
        r.stability = v
        r.notes.append(f"found by {label}")
        r.reason = f"equilibrium found by {label}"
    order = sorted(range(len(results)), key=lambda k: (results[k].stable is not True, -results[k].root_bending_moment))
    return [results[k] for k in order]
