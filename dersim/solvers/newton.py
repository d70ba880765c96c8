"""Newton's method on the same discrete equations as the relaxation: Newton-Krylov.

The unknowns are the vertex strains ``q`` and the equations ``G(q) = 0`` of ``rod.forces``, so
Newton and the relaxation solve one discrete rod and agree to their tolerances. Each step solves
``(K + mu D) dq = G`` matrix-free: ``K = -dG/dq`` is applied exactly (``solvers.stiffness``, one
O(N) sweep per product) inside GMRES (``solvers.krylov``), right-preconditioned by the elastic
diagonal ``D = l (EI)``. ``D^-1 K`` is the identity plus the loads' part, whose spectrum clusters
at zero, so GMRES needs a few products per step at any ``N`` (docs/benchmarks-newton.md). The linear
tolerance follows the residual (an inexact Newton method: loose far from the solution, tight near
it, so the convergence stays quadratic). ``mu = 0`` unless a step fails (then a Levenberg-Marquardt
shift). The step is capped so that no vertex turns by more than ``MAX_TURN`` (a trust region),
and a backtracking line search on the ``D^-1`` norm of ``G`` accepts it. The loads are ramped when
a full-load solve stalls (full load first, the increment halved on failure).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dersim.rod.forces import Evaluator
from dersim.rod.model import RodModel, vertex_lengths
from dersim.results import Status
from dersim.solvers.relax import CONVERGED, DIVERGED, FLOOR, MAX_ITER, STATUS, Outcome
from dersim.solvers.krylov import gmres
from dersim.solvers.stiffness import Stiffness

__all__ = ["newton_model", "FAILED"]

FAILED = 5  # the load continuation stalled
MAX_TURN = 0.5  # radians: the largest change of a vertex's turn per step
LINE_SEARCH = (1.0, 0.5, 0.25, 0.125, 0.0625)
STAGE_ITER = 25  # steps per load stage before its increment is halved
STAGE_TOL = 1e-3  # residual that ends an intermediate load stage
MIN_INCREMENT = 1.0 / 256
# A full Newton correction below this (radians of turn per vertex) means the state is exact to
# round-off: the residual is then at its float64 floor.
STEP_FLOOR = 1e-11
KRYLOV_MAX = 80  # GMRES steps per Newton step at most (a few are used: docs/benchmarks-newton.md)
FORCING_MAX = 1e-3  # the linear solve's relative tolerance far from the solution
FORCING_MIN = 1e-12


@dataclass
class _Progress:
    """Each rod's load continuation and Newton bookkeeping."""

    q: np.ndarray
    factor: np.ndarray  # the load factor being solved for
    done_factor: np.ndarray  # the last load factor reached
    increment: np.ndarray
    stage_start: np.ndarray
    stage_iter: np.ndarray
    iters: np.ndarray
    mu: np.ndarray  # Levenberg-Marquardt shift, 0 for a plain Newton step
    res: np.ndarray
    floor: np.ndarray
    status: np.ndarray
    reason: list
    last_step: np.ndarray  # the largest turn of the last undamped correction
    krylov: np.ndarray  # GMRES steps (operator products) taken

    @classmethod
    def start(cls, q0):
        B = q0.shape[0]
        return cls(q=q0.copy(), factor=np.ones(B), done_factor=np.zeros(B), increment=np.ones(B),
                   stage_start=q0.copy(), stage_iter=np.zeros(B, dtype=int), iters=np.zeros(B, dtype=int),
                   mu=np.zeros(B), res=np.full(B, np.inf), floor=np.zeros(B), status=np.zeros(B, dtype=int),
                   reason=[""] * B, last_step=np.full(B, np.inf), krylov=np.zeros(B, dtype=int))


def _needs_step(p: _Progress, b: int, G, r, fl, tol, max_iter) -> bool:
    """Settle rod ``b`` at its current state (converged, at its floor, out of steps, a load stage
    done or stalled); ``True`` if it needs a Newton step instead."""
    if not np.all(np.isfinite(G)):
        p.status[b], p.reason[b] = DIVERGED, "non-finite state (diverged)"
        return False
    stage_tol = tol if p.factor[b] >= 1.0 else max(tol, STAGE_TOL)
    if r < max(stage_tol, fl):
        if p.factor[b] >= 1.0:
            p.status[b] = CONVERGED if r < tol else FLOOR
            p.reason[b] = ("residual below tolerance" if r < tol else
                           f"residual at its float64 floor ({fl:.1e}, above tol = {tol:g})")
            return False
        # A load stage done: ramp further, faster.
        p.done_factor[b] = p.factor[b]
        p.increment[b] = min(2.0 * p.increment[b], 1.0)
        p.factor[b] = min(1.0, p.done_factor[b] + p.increment[b])
        p.stage_start[b], p.stage_iter[b], p.mu[b] = p.q[b], 0, 0.0
        return False
    if p.factor[b] >= 1.0 and p.last_step[b] < STEP_FLOOR:
        p.status[b] = FLOOR
        p.reason[b] = (f"Newton correction below {STEP_FLOOR:g} rad per vertex: exact to round-off "
                       f"(the residual {r:.1e} is its float64 floor)")
        return False
    if p.iters[b] >= max_iter:
        p.status[b] = MAX_ITER
        p.reason[b] = f"iteration cap reached before the residual fell below tolerance (max_iter = {max_iter})"
        return False
    if p.stage_iter[b] >= STAGE_ITER:
        # This load increment is too large for Newton: go back and take half of it.
        p.increment[b] *= 0.5
        if p.increment[b] < MIN_INCREMENT:
            p.status[b] = FAILED
            p.reason[b] = f"load continuation stalled at {p.done_factor[b]:.4f} of the load"
            return False
        p.q[b] = p.stage_start[b]
        p.factor[b] = min(1.0, p.done_factor[b] + p.increment[b])
        p.stage_iter[b], p.mu[b] = 0, 0.0
        return False
    return True


def _operator(model, ops: dict, q, rods, factor) -> Stiffness:
    """The stiffness at ``q`` of ``rods``, reusing the buffers of the last one for the same rods."""
    key = tuple(rods)
    if key in ops:
        return ops[key].update(q, factor)
    ops.clear()
    ops[key] = Stiffness(model, q, rods, factor)
    return ops[key]


def _step(model, ev, p: _Progress, need: np.ndarray, rods: np.ndarray, G: np.ndarray, ops: dict) -> None:
    """One damped Newton-Krylov step with a backtracking line search for the states ``need`` (rods
    ``rods`` of the model)."""
    n = model.n
    l = vertex_lengths(n)
    op = _operator(model, ops, p.q[need], rods, p.factor[need])
    D = op.diagonal.reshape(len(need), -1)
    mu = p.mu[need]
    rhs = G.reshape(len(need), -1)
    forcing = np.clip(p.res[need], FORCING_MIN, FORCING_MAX)
    solve = gmres(lambda V, idx: op.matvec(V, idx) + (mu[idx, None] * D[idx]) * V, rhs, precond=D * (1.0 + mu[:, None]),
                  tol=float(np.min(forcing)), maxiter=KRYLOV_MAX)
    p.krylov[need] += solve.iterations
    dq = np.where(np.isfinite(solve.x), solve.x, np.nan).reshape(len(need), n, 3)
    turn = np.max(l[None, :] * np.linalg.norm(dq, axis=2), axis=1)
    p.last_step[need] = np.where((p.mu[need] == 0.0) & solve.converged, turn, np.inf)
    scale = np.minimum(1.0, MAX_TURN / np.maximum(turn, 1e-300))
    merit0 = np.sqrt(np.sum(G**2 / op.diagonal, axis=(1, 2)))
    pending = [k for k in range(len(need)) if np.all(np.isfinite(dq[k]))]
    accepted = np.zeros(len(need), dtype=bool)
    for alpha in LINE_SEARCH:
        if not pending:
            break
        idx = np.array(pending)
        trial = p.q[need[idx]] + (alpha * scale[idx])[:, None, None] * dq[idx]
        Gt, *_ = ev(trial, rods[idx], p.factor[need[idx]])
        merit = np.sqrt(np.sum(Gt**2 / op.diagonal[idx], axis=(1, 2)))
        still = []
        for j, k in enumerate(pending):
            if np.isfinite(merit[j]) and merit[j] < (1.0 - 1e-4 * alpha) * merit0[k]:
                p.q[need[k]] = trial[j]
                accepted[k] = True
                if alpha == 1.0:
                    p.mu[need[k]] = 0.0
            else:
                still.append(k)
        pending = still
    p.iters[need] += 1
    p.stage_iter[need] += 1
    p.mu[need] = np.where(accepted, p.mu[need], np.maximum(10.0 * p.mu[need], 1e-4))


def newton_model(model: RodModel, q0: np.ndarray, *, tol: float, max_iter: int = 100, rods=None) -> list[Outcome]:
    """Newton from strains ``q0 (B, N, 3)`` for rods of ``model`` (all, or those listed in ``rods``),
    one row of ``q0`` per rod."""
    rods = np.arange(model.count) if rods is None else np.asarray(rods, dtype=int)
    B, n = len(rods), model.n
    ev = Evaluator.of(model)
    ops = {}
    p = _Progress.start(np.array(q0, dtype=float).reshape(B, n, 3))
    while True:
        active = np.nonzero(p.status == 0)[0]
        if len(active) == 0:
            break
        G, r, fl, _, _ = ev(p.q[active], rods[active], p.factor[active])
        p.res[active], p.floor[active] = r, fl
        need = [k for k, b in enumerate(active) if _needs_step(p, b, G[k], r[k], fl[k], tol, max_iter)]
        if need:
            need = active[np.array(need)]
            _step(model, ev, p, need, rods[need], G[np.searchsorted(active, need)], ops)
    status = {**STATUS, FAILED: Status.FAILED}
    return [Outcome(p.q[b], status[int(p.status[b])], int(p.iters[b]), float(p.res[b]), float(p.floor[b]), p.reason[b],
                    newton_steps=int(p.iters[b]), krylov_steps=int(p.krylov[b])) for b in range(B)]
