"""Stability of discrete equilibria from the low end of the stiffness spectrum.

An equilibrium is stable (to divergence) when the stiffness ``K = -dG/dq`` has no eigenvalue
with negative real part. The check uses the mass-scaled ``A = M^-1/2 K M^-1/2`` (``M`` the
relaxation's masses), whose stable spectrum lies in ``(0, ~1]`` (``solvers.stiffness``), and counts
the eigenvalues below ``-NEUTRAL``: an isotropic rod's bent state can turn about ``e_Z`` freely, a
zero mode that the finite differences leave at about 1e-8 either side of zero.

* Conservative loads (weight, a dead tip force; ``RodModel.symmetric``), up to ``DENSE_DOF``
  unknowns: ``K`` is formed and the number of unstable modes is the inertia of ``K + NEUTRAL M``
  (``LDL^T``, Sylvester's law): exact. The lowest eigenvalue and its mode come from ``eigh``.
* Otherwise (the flow makes ``K`` non-symmetric, or the rod is long), an Arnoldi iteration
  (Lanczos where symmetric) gives the Ritz values of smallest real part, every rod of a batch at
  once, without forming ``K``. A verdict stands when the lowest Ritz value is farther from zero
  than its residual; otherwise (near a bifurcation) the rod is checked densely when it is small
  enough, and the verdict is marked not exact when it is not.

``escape`` leaves an unstable equilibrium the way damped motion would: from the state pushed
along its unstable mode, the relaxation settles on a stable state (docs/physics.md, "More than one
equilibrium").
"""

from __future__ import annotations

import numpy as np

from dersim.results import Stability
from dersim.rod.forces import Evaluator
from dersim.rod.model import RodModel
from dersim.solvers.stiffness import inertia, jacobian, lowest_dense, lowest_krylov

__all__ = ["assess", "NEUTRAL", "DENSE_DOF", "KRYLOV_STEPS", "kick"]

NEUTRAL = 1e-6  # scaled eigenvalues above -NEUTRAL count as neutral, not unstable
DENSE_DOF = 1200  # K is formed (3N unknowns) up to this size: N <= 400
KRYLOV_STEPS = 40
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


def _dense(evaluator, model, b, q, masses) -> Stability:
    J = jacobian(evaluator, q[b:b + 1], rods=[b])[0]
    K = -J
    m = masses[b].reshape(-1)
    symmetric = bool(model.symmetric[b])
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


def assess(model: RodModel, q: np.ndarray, *, dense: bool | None = None) -> list[Stability]:
    """The stability of every rod of ``model`` at strains ``q (B, N, 3)``.

    ``dense=True`` forms every stiffness (exact counts); ``False`` uses only the Krylov iteration;
    ``None`` picks as described in the module docstring.
    """
    q = np.asarray(q, dtype=float)
    B, n = model.count, model.n
    ev = Evaluator(model)
    masses = model.masses()
    small = 3 * n <= DENSE_DOF
    out: list[Stability | None] = [None] * B
    if dense or (dense is None and small):
        krylov_rods = [b for b in range(B) if not model.symmetric[b] and dense is None]
        for b in range(B):
            if b not in krylov_rods:
                out[b] = _dense(ev, model, b, q, masses)
    else:
        krylov_rods = list(range(B))
    if krylov_rods:
        idx = np.array(krylov_rods)
        vals, res, mode = lowest_krylov(ev, q[idx], masses[idx], model.symmetric[idx], rods=idx,
                                        steps=KRYLOV_STEPS)
        for k, b in enumerate(krylov_rods):
            theta, r = vals[k], res[k]
            lowest = float(theta[0].real)
            resolved = abs(lowest) > r[0] + NEUTRAL
            if not resolved and small:
                out[b] = _dense(ev, model, b, q, masses)
                continue
            count = int(np.sum(theta.real + r < -NEUTRAL))
            if lowest < -NEUTRAL:
                count = max(count, 1)
            kind = "Lanczos" if model.symmetric[b] else "Arnoldi"
            method = f"{kind}, {KRYLOV_STEPS} steps on the mass-scaled K (Ritz residual {r[0]:.1e})"
            if not resolved:
                method += "; not resolved: the lowest Ritz value is within its residual of zero"
            out[b] = Stability(stable=lowest >= -NEUTRAL, unstable_modes=count, lowest_eigenvalue=lowest,
                               method=method, exact=False, mode=mode[k].reshape(n, 3))
    return out


def kick(q: np.ndarray, mode: np.ndarray) -> np.ndarray:
    """The strains pushed along ``mode`` so that the largest curvature changes by ``KICK``.

    The sign is fixed (the largest bending component positive) so that a repeated solve leaves an
    unstable state to the same side.
    """
    bend = mode[:, :2]
    k = np.unravel_index(np.argmax(np.abs(bend)), bend.shape)
    size = bend[k]
    if size == 0.0:
        size = np.max(np.abs(mode)) or 1.0
    return q + (KICK / size) * mode
