"""Newton's method on the same discrete equations as the relaxation: the yardstick.

The unknowns are the vertex strains ``q`` and the equations ``G(q) = 0`` of ``rod.forces``, so
Newton and the relaxation solve one discrete rod and agree to their tolerances. Each step solves
``(K + mu M) dq = G`` with ``K = -dG/dq`` the dense Jacobian of ``solvers.stiffness`` (central
differences of the force kernel, every copy of every rod of a batch in one launch; ``O(N^2)`` work
and an ``O(N^3)`` solve), ``M`` the relaxation's masses and ``mu = 0`` unless a step fails (then a
Levenberg-Marquardt shift). The step is capped so that no vertex turns by more than ``MAX_TURN``
(a trust region), and a backtracking line search on the mass-scaled norm of ``G`` accepts it. The
loads are ramped when a full-load solve stalls (full load first, the increment halved on failure).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dersim.rod.forces import Evaluator
from dersim.rod.model import RodModel, vertex_lengths
from dersim.solvers.relax import CONVERGED, DIVERGED, FLOOR, MAX_ITER
from dersim.solvers.stiffness import jacobian

__all__ = ["newton_model", "NewtonRun", "FAILED"]

FAILED = 5  # the load continuation stalled
MAX_TURN = 0.5  # radians: the largest change of a vertex's turn per step
LINE_SEARCH = (1.0, 0.5, 0.25, 0.125, 0.0625)
STAGE_ITER = 25  # steps per load stage before its increment is halved
STAGE_TOL = 1e-3  # residual that ends an intermediate load stage
MIN_INCREMENT = 1.0 / 256
# A full Newton correction below this (radians of turn per vertex) means the state is exact to
# round-off: the residual is then at its float64 floor.
STEP_FLOOR = 1e-11


@dataclass
class NewtonRun:
    q: np.ndarray  # (B, N, 3)
    status: np.ndarray  # (B,) codes of solvers.relax, or FAILED
    iterations: np.ndarray
    residual: np.ndarray
    floor: np.ndarray
    reason: list


def newton_model(model: RodModel, q0: np.ndarray, *, tol: float, max_iter: int = 100) -> NewtonRun:
    """Newton from strains ``q0 (B, N, 3)`` for every rod of ``model``."""
    B, n = model.count, model.n
    ev = Evaluator(model)
    l = vertex_lengths(n)
    q = np.array(q0, dtype=float).reshape(B, n, 3)
    factor = np.ones(B)
    done_factor = np.zeros(B)
    increment = np.ones(B)
    stage_start = q.copy()
    stage_iter = np.zeros(B, dtype=int)
    iters = np.zeros(B, dtype=int)
    mu = np.zeros(B)
    res = np.full(B, np.inf)
    floor = np.zeros(B)
    status = np.zeros(B, dtype=int)
    reason = [""] * B
    last_step = np.full(B, np.inf)

    def merit(G, b_idx, lf):
        mass = model.masses(1.0)[b_idx]  # the Gershgorin-scaled metric
        return np.sqrt(np.sum(G**2 / mass, axis=(1, 2)))

    while True:
        active = np.nonzero(status == 0)[0]
        if len(active) == 0:
            break
        G_all, r, fl, _, _ = ev(q[active], active, factor[active])
        res[active], floor[active] = r, fl
        G = G_all
        need = []
        for k, b in enumerate(active):
            if not np.all(np.isfinite(G[k])):
                status[b], reason[b] = DIVERGED, "non-finite state (diverged)"
                continue
            stage_tol = tol if factor[b] >= 1.0 else max(tol, STAGE_TOL)
            if r[k] < max(stage_tol, fl[k]):
                if factor[b] >= 1.0:
                    status[b] = CONVERGED if r[k] < tol else FLOOR
                    reason[b] = ("residual below tolerance" if r[k] < tol else
                                 f"residual at its float64 floor ({fl[k]:.1e}, above tol = {tol:g})")
                    continue
                done_factor[b] = factor[b]
                increment[b] = min(2.0 * increment[b], 1.0)
                factor[b] = min(1.0, done_factor[b] + increment[b])
                stage_start[b] = q[b]
                stage_iter[b] = 0
                mu[b] = 0.0
                continue
            if factor[b] >= 1.0 and last_step[b] < STEP_FLOOR:
                status[b] = FLOOR
                reason[b] = (f"Newton correction below {STEP_FLOOR:g} rad per vertex: exact to round-off "
                             f"(the residual {r[k]:.1e} is its float64 floor)")
                continue
            if iters[b] >= max_iter:
                status[b], reason[b] = MAX_ITER, f"iteration cap reached before the residual fell below tolerance (max_iter = {max_iter})"
                continue
            if stage_iter[b] >= STAGE_ITER:
                increment[b] *= 0.5
                if increment[b] < MIN_INCREMENT:
                    status[b] = FAILED
                    reason[b] = f"load continuation stalled at {done_factor[b]:.4f} of the load"
                    continue
                q[b] = stage_start[b]
                factor[b] = min(1.0, done_factor[b] + increment[b])
                stage_iter[b] = 0
                mu[b] = 0.0
                continue
            need.append(k)
        if not need:
            continue
        G = G_all[need]
        need = active[np.array(need)]
        J = jacobian(ev, q[need], need, factor[need])
        mass = model.masses(1.0)[need].reshape(len(need), -1)
        K = -J
        K[:, np.arange(3 * n), np.arange(3 * n)] += mu[need, None] * mass
        rhs = G.reshape(len(need), -1)
        try:
            dq = np.linalg.solve(K, rhs[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            dq = np.full_like(rhs, np.nan)
        dq = dq.reshape(len(need), n, 3)
        turn = np.max(l[None, :] * np.linalg.norm(dq, axis=2), axis=1)
        last_step[need] = np.where(mu[need] == 0.0, turn, np.inf)
        scale = np.minimum(1.0, MAX_TURN / np.maximum(turn, 1e-300))
        m0 = merit(G, need, factor[need])
        pending = list(range(len(need)))
        accepted = np.zeros(len(need), dtype=bool)
        for alpha in LINE_SEARCH:
            pending = [k for k in pending if np.all(np.isfinite(dq[k]))]
            if not pending:
                break
            idx = np.array(pending)
            trial = q[need[idx]] + (alpha * scale[idx])[:, None, None] * dq[idx]
            Gt, *_ = ev(trial, need[idx], factor[need[idx]])
            mt = merit(Gt, need[idx], factor[need[idx]])
            still = []
            for j, k in enumerate(pending):
                if np.isfinite(mt[j]) and mt[j] < (1.0 - 1e-4 * alpha) * m0[k]:
                    q[need[k]] = trial[j]
                    accepted[k] = True
                    mu[need[k]] = 0.0 if alpha == 1.0 else mu[need[k]]
                else:
                    still.append(k)
            pending = still
        for k, b in enumerate(need):
            iters[b] += 1
            stage_iter[b] += 1
            if not accepted[k]:
                mu[b] = max(10.0 * mu[b], 1e-4)
    return NewtonRun(q=q, status=status, iterations=iters, residual=res, floor=floor, reason=reason)
