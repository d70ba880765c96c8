"""Stability of discrete equilibria from the low end of the stiffness spectrum.

An equilibrium is stable (to divergence) when the stiffness ``K = -dG/dq`` has no eigenvalue with
negative real part. The check works on the mass-scaled ``A = M^-1/2 K M^-1/2`` with the
relaxation's masses ``M`` (the elastic diagonal and a small share of the loads' bound,
``solvers.relax.MASS_LOAD``): its low end is then well separated (measured: 0.11 against 0.67 for
the next eigenvalue of a cattail leaf in wind, 0.24 against 0.81 for eelgrass), so a Krylov
iteration resolves it in a few tens of steps. Eigenvalues above ``-NEUTRAL`` count as neutral, not
unstable: an isotropic rod's bent state can turn about ``e_Z`` freely, a zero mode that the finite
differences leave at about 1e-9 either side of zero.

* Conservative loads (weight, a dead tip force; ``RodModel.symmetric``), up to ``DENSE_DOF``
  unknowns: ``K`` is formed (``solvers.stiffness.jacobian``) and the number of unstable modes is
  the inertia of ``K + NEUTRAL M`` (``LDL^T``, Sylvester's law of inertia): exact. The lowest
  eigenvalue and its mode come from ``eigh``.
* Otherwise, an Arnoldi iteration (Lanczos where symmetric) on ``A``, without forming ``K``, every
  rod of a batch at once, ``KRYLOV_STEPS`` steps: the Ritz values of smallest real part and their
  residuals. A rod whose lowest Ritz value is positive beyond its residual is stable. One whose
  lowest Ritz value is negative, or within its residual of zero, is checked densely (all
  eigenvalues of ``A``) when it has at most ``DENSE_DOF`` unknowns: a follower load (the flow, a
  tip moment of fixed direction) makes ``K`` non-normal, and then a Ritz value with a small
  residual can lie below every eigenvalue (measured: 0.94 for a terminal-moment arc whose lowest
  eigenvalue is 0.98). Larger rods keep the Krylov verdict, marked not exact.

``kick`` pushes an unstable equilibrium along its unstable mode; the relaxation from there settles
on a stable state the way damped motion would (docs/physics.md, "More than one equilibrium").
"""

from __future__ import annotations

import numpy as np

from dersim.results import Stability
from dersim.rod.forces import Evaluator
from dersim.rod.model import RodModel
from dersim.solvers.relax import MASS_LOAD
from dersim.solvers.stiffness import inertia, jacobian, lowest_dense, lowest_krylov

__all__ = ["assess", "NEUTRAL", "DENSE_DOF", "KRYLOV_STEPS", "kick"]

NEUTRAL = 1e-6  # scaled eigenvalues above -NEUTRAL count as neutral, not unstable
DENSE_DOF = 1200  # K is formed (3N unknowns) up to this size: N <= 400
KRYLOV_STEPS = 30
KICK = 0.05  # largest change of curvature (per unit length) of the push along an unstable mode
DEGENERATE = 1e-6  # eigenvalues this close (relative) span one mode for the push
DEGENERATE_COUNT = 4


def _fixed_combination(vals, vecs):
    """The lowest mode, made independent of how LAPACK picks a basis of a degenerate eigenspace
    (an isotropic rod buckles in any direction): a fixed vector projected onto the eigenvectors
    whose eigenvalues are within ``DEGENERATE`` of the lowest."""
    close = np.abs(vals - vals[0]) <= DEGENERATE * max(1.0, abs(vals[0]))
    basis = vecs[:, close]
    ref = np.ones(basis.shape[0])
    mode = basis @ np.linalg.lstsq(basis, ref, rcond=None)[0]
    return mode if np.any(mode) else vecs[:, 0]


def _dense(evaluator, model, rod, q, masses) -> Stability:
    """The verdict of rod ``rod`` of ``model`` at strains ``q (N, 3)`` from its whole stiffness."""
    K = -jacobian(evaluator, q[None], rods=[rod])[0]
    m = masses[rod].reshape(-1)
    symmetric = bool(model.symmetric[rod])
    if symmetric:
        count = inertia(K, m, NEUTRAL)
        vals, vecs = lowest_dense(K, m, True, count=DEGENERATE_COUNT, vectors=True)
        vec = _fixed_combination(vals, vecs)
        method = "inertia of K + 1e-6 M (LDL^T), lowest eigenvalue by eigh"
    else:
        vals, vec = lowest_dense(K, m, False, count=3 * model.n)
        count = int(np.sum(vals.real < -NEUTRAL))
        method = "all eigenvalues of the mass-scaled K (dense)"
    lowest = float(np.real(vals[0]))
    return Stability(stable=count == 0, unstable_modes=count, lowest_eigenvalue=lowest, method=method, exact=True,
                     mode=vec.reshape(model.n, 3))


def assess(model: RodModel, q: np.ndarray, *, rods=None, dense: bool | None = None) -> list[Stability]:
    """The stability of rods of ``model`` (all, or those listed in ``rods``) at strains ``q (B, N, 3)``,
    one row of ``q`` per rod.

    ``dense=True`` forms every stiffness (exact counts); ``False`` uses only the Krylov iteration;
    ``None`` picks as described in the module docstring.
    """
    q = np.asarray(q, dtype=float)
    rods = np.arange(model.count) if rods is None else np.asarray(rods, dtype=int)
    B, n = len(rods), model.n
    ev = Evaluator(model)
    masses = model.masses(load_weight=MASS_LOAD)
    small = 3 * n <= DENSE_DOF
    out: list[Stability | None] = [None] * B
    if dense is True or (dense is None and small):
        for b in range(B):
            if dense is True or model.symmetric[rods[b]]:
                out[b] = _dense(ev, model, rods[b], q[b], masses)
    krylov_rods = [b for b in range(B) if out[b] is None]
    if not krylov_rods:
        return out
    idx = np.array(krylov_rods)
    vals, res, mode = lowest_krylov(ev, q[idx], masses[rods[idx]], model.symmetric[rods[idx]], rods=rods[idx],
                                    steps=KRYLOV_STEPS)
    for k, b in enumerate(krylov_rods):
        theta, r = vals[k], res[k]
        lowest = float(theta[0].real)
        stable = lowest > r[0] + NEUTRAL
        if not stable and small and dense is None:
            out[b] = _dense(ev, model, rods[b], q[b], masses)
            continue
        count = int(np.sum(theta.real + r < -NEUTRAL))
        if lowest < -NEUTRAL:
            count = max(count, 1)
        kind = "Lanczos" if model.symmetric[rods[b]] else "Arnoldi"
        method = f"{kind}, {KRYLOV_STEPS} steps on the mass-scaled K (Ritz residual {r[0]:.1e})"
        if not stable and lowest >= -NEUTRAL:
            method += "; not resolved: the lowest Ritz value is within its residual of zero"
        out[b] = Stability(stable=lowest >= -NEUTRAL, unstable_modes=count, lowest_eigenvalue=lowest,
                           method=method, exact=False, mode=mode[k].reshape(n, 3))
    return out


def kick(q: np.ndarray, mode: np.ndarray, sign: float = 1.0) -> np.ndarray:
    """The strains pushed along ``mode`` so that the largest curvature changes by ``KICK``.

    The sign is fixed (the largest bending component positive, times ``sign``) so that a repeated
    solve leaves an unstable state to the same side.
    """
    bend = mode[:, :2]
    k = np.unravel_index(np.argmax(np.abs(bend)), bend.shape)
    size = bend[k]
    if size == 0.0:
        size = np.max(np.abs(mode)) or 1.0
    return q + (sign * KICK / size) * mode
