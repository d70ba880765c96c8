"""Krylov methods for many small systems at once, on the stiffness operator.

The rods of a batch (or the states of a continuation) each have their own operator, but their
products share one launch (``Stiffness.matvec`` takes vectors of several states), so these
routines advance every system together and multiply only those still running.

* ``gmres``: right-preconditioned GMRES without restarts for ``A x = b`` (Saad and Schultz 1986),
  the small least-squares problem kept in QR form by Givens rotations accumulated into one
  orthogonal matrix per system (one batched product per step instead of a loop over rotations).
* ``Spectrum`` and ``_ritz``: the Ritz values and residuals of a block Arnoldi iteration
  (block Lanczos with full reorthogonalisation where the operator is symmetric), which
  ``solvers.lanczos`` runs inside one launch. A block of ``b`` start vectors resolves eigenvalues
  of multiplicity up to ``b`` (an isotropic column buckles in any plane: its eigenvalues are double).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dersim.solvers.dense import one_thread

__all__ = ["gmres", "GmresResult", "Spectrum", "start_noise"]

_GOLDEN = 0x9E3779B97F4A7C15


def start_noise(shape, seed: int) -> np.ndarray:
    """Numbers uniform in ``[-1, 1)``, the same for every call with this shape and seed: the
    splitmix64 hash of each element's index (Steele, Lea and Flood 2014). A Krylov start needs a
    component along every mode, not a random generator: importing ``numpy.random`` would cost a
    solve's process about 20 ms."""
    size = int(np.prod(shape))
    z = np.arange(size, dtype=np.uint64) + np.uint64((seed * _GOLDEN) % 2**64)
    z = z * np.uint64(_GOLDEN)  # arithmetic modulo 2^64
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return ((z >> np.uint64(11)).astype(float) * 2.0**-52 - 1.0).reshape(shape)


@dataclass
class GmresResult:
    """``x (C, m)``; ``iterations (C,)``; ``residual (C,)``, ``|b - A x| / |b|``; ``converged (C,)``."""

    x: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    converged: np.ndarray


def gmres(apply, b, *, precond=None, tol=1e-8, maxiter=100) -> GmresResult:
    """Solve ``A_c x_c = b_c`` for ``C`` systems.

    Parameters
    ----------
    apply : callable
        ``apply(V, idx)``: ``A_{idx[k]} V[k]`` for vectors ``V (K, m)`` of systems ``idx (K,)``.
    b : ndarray, shape (C, m)
    precond : ndarray, shape (C, m), optional
        A positive diagonal ``P`` of each system: GMRES works on ``A P^-1`` (right preconditioning,
        so the residual it minimises is the system's own).
    tol : float
        Stop a system when ``|b - A x| <= tol |b|``.
    maxiter : int
        Krylov steps at most.
    """
    with one_thread():
        return _gmres(apply, b, precond=precond, tol=tol, maxiter=maxiter)


def _gmres(apply, b, *, precond=None, tol=1e-8, maxiter=100) -> GmresResult:
    b = np.asarray(b, dtype=float)
    C, m = b.shape
    P = np.ones((C, m)) if precond is None else np.asarray(precond, dtype=float)
    mx = int(min(maxiter, m))
    beta = np.linalg.norm(b, axis=1)
    V = np.zeros((C, mx + 1, m))
    R = np.zeros((C, mx + 1, mx))  # the Hessenberg matrix, then its triangular factor
    Qt = np.tile(np.eye(mx + 1), (C, 1, 1))  # accumulated rotations: R = Qt H
    nonzero = beta > 0
    V[nonzero, 0] = b[nonzero] / beta[nonzero, None]
    steps = np.zeros(C, dtype=int)
    res = np.where(nonzero, 1.0, 0.0)
    active = nonzero.copy()
    for j in range(mx):
        idx = np.nonzero(active)[0]
        if not idx.size:
            break
        w = apply(V[idx, j] / P[idx], idx)
        h = np.zeros((idx.size, j + 2))
        used = V[idx, :j + 1]
        for _ in range(2):  # classical Gram-Schmidt, twice: orthogonal to round-off
            coef = (used @ w[:, :, None])[:, :, 0]
            w = w - (coef[:, None, :] @ used)[:, 0, :]
            h[:, :j + 1] += coef
        norm = np.linalg.norm(w, axis=1)
        h[:, j + 1] = norm
        V[idx, j + 1] = w / np.where(norm > 0, norm, 1.0)[:, None]
        r = (Qt[idx, :j + 2, :j + 2] @ h[:, :, None])[:, :, 0]
        rho = np.hypot(r[:, j], r[:, j + 1])
        safe = np.where(rho > 0, rho, 1.0)
        cs, sn = np.where(rho > 0, r[:, j] / safe, 1.0), np.where(rho > 0, r[:, j + 1] / safe, 0.0)
        top, bottom = Qt[idx, j].copy(), Qt[idx, j + 1].copy()
        Qt[idx, j] = cs[:, None] * top + sn[:, None] * bottom
        Qt[idx, j + 1] = -sn[:, None] * top + cs[:, None] * bottom
        r[:, j], r[:, j + 1] = rho, 0.0
        R[idx, :j + 2, j] = r
        steps[idx] = j + 1
        res[idx] = np.abs(Qt[idx, j + 1, 0])  # |g_{j+1}| / beta
        done = (res[idx] <= tol) | (norm <= 1e-14 * beta[idx])
        active[idx[done]] = False
    x = np.zeros((C, m))
    for c in np.nonzero(nonzero)[0]:
        k = steps[c]
        if k == 0:
            continue
        g = Qt[c, :k, 0] * beta[c]
        y = np.linalg.solve(np.triu(R[c, :k, :k]), g)
        x[c] = (y @ V[c, :k]) / P[c]
    return GmresResult(x=x, iterations=steps, residual=res, converged=res <= tol)


@dataclass
class Spectrum:
    """The low end of ``C`` operators: ``values (C, k)`` (complex, by increasing real part), Ritz
    vectors ``vectors (C, k, m)`` (real parts), ``residuals (C, k)`` (``|A y - theta y|``), the
    Krylov ``steps`` taken (the most of any state; ``state_steps (C,)`` each one's) and the products
    used (``solvers.lanczos``)."""

    values: np.ndarray
    vectors: np.ndarray
    residuals: np.ndarray
    steps: int
    products: int
    state_steps: np.ndarray | None = None


def _lowest(Hk, symmetric: bool, count: int):
    """The ``count`` eigenvalues of smallest real part of a stack of small matrices and their
    eigenvectors (complex), by ``eigh`` of the symmetric part where ``symmetric`` (ascending
    already), else ``eig`` and a sort."""
    if symmetric:
        w, v = np.linalg.eigh(0.5 * (Hk + np.swapaxes(Hk, 1, 2)))
        w, v = w[:, :count], v[:, :, :count]
    else:
        w, v = np.linalg.eig(Hk)
        order = np.argsort(w.real, axis=1, kind="stable")[:, :count]
        if len(w) == 1:
            w, v = w[:, order[0]], v[:, :, order[0]]
        else:
            w, v = np.take_along_axis(w, order, axis=1), np.take_along_axis(v, order[:, None, :], axis=2)
    return w.astype(complex, copy=False), v.astype(complex, copy=False)


def _ritz(H, k, b, sym, count):
    """The lowest ``count`` Ritz values ``theta`` of the first ``k`` blocks, every system at once: the
    eigenvalues of the projected matrices, their eigenvectors ``Y`` (coordinates in the Krylov basis;
    the Ritz vectors are ``basis @ Y``) and their residuals."""
    C = H.shape[0]
    d = k * b
    Hk = H[:, :d, :d]
    if sym.all() or not sym.any():  # one stacked LAPACK call per kind
        theta, Y = _lowest(Hk, bool(sym[0]), count)
    else:
        theta = np.zeros((C, count), dtype=complex)
        Y = np.zeros((C, d, count), dtype=complex)
        for group in (np.nonzero(sym)[0], np.nonzero(~sym)[0]):
            theta[group], Y[group] = _lowest(Hk[group], bool(sym[group[0]]), count)
    tail = H[:, d:d + b, d - b:d] @ Y[:, d - b:d]  # the residual lives in the next block
    res = np.abs(tail[:, 0]) if b == 1 else np.sqrt(np.sum(np.abs(tail) ** 2, axis=1))
    return theta, Y, res
