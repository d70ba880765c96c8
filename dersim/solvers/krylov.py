"""Krylov methods for many small systems at once, on the stiffness operator.

The rods of a batch (or the states of a continuation) each have their own operator, but their
products share one launch (``Stiffness.matvec`` takes vectors of several states), so these
routines advance every system together and multiply only those still running.

* ``gmres``: right-preconditioned GMRES without restarts for ``A x = b`` (Saad and Schultz 1986),
  the small least-squares problem kept in QR form by Givens rotations accumulated into one
  orthogonal matrix per system (one batched product per step instead of a loop over rotations).
* ``low_spectrum``: block Arnoldi (block Lanczos with full reorthogonalisation where the operator
  is symmetric) for the eigenvalues of smallest real part, with Ritz residuals. A block of ``b``
  start vectors resolves eigenvalues of multiplicity up to ``b`` (an isotropic column buckles in
  any plane: its eigenvalues are double).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dersim.solvers.dense import one_thread

__all__ = ["gmres", "GmresResult", "low_spectrum", "Spectrum"]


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
    Krylov ``steps`` taken and the products used."""

    values: np.ndarray
    vectors: np.ndarray
    residuals: np.ndarray
    steps: int
    products: int
    basis: np.ndarray = None  # (C, m, block * steps): the orthonormal Krylov basis
    projected: np.ndarray = None  # (C, block * steps, block * steps): the operator in that basis

    def solve(self, rhs_coefficients):
        """The Galerkin solution ``V H^-1 c`` of ``A x = V c`` in the Krylov space (``c (C, d)``),
        ``inf`` where the projected matrix is singular."""
        d = self.projected.shape[1]
        try:
            y = np.linalg.solve(self.projected, rhs_coefficients[:, :d, None])[:, :, 0]
        except np.linalg.LinAlgError:
            return np.full((self.basis.shape[0], self.basis.shape[1]), np.inf)
        return (self.basis[:, :, :d] @ y[:, :, None])[:, :, 0]


def low_spectrum(apply, C: int, m: int, **options) -> Spectrum:
    """Eigenvalues of smallest real part of ``C`` operators of size ``m``, by block Arnoldi.

    Parameters
    ----------
    apply : callable
        ``apply(V, idx)`` as for ``gmres``.
    symmetric : array_like of bool, shape (C,)
        Where the operator is symmetric the small projected matrix is symmetrised (Lanczos with full
        reorthogonalisation) and its eigenvalues are real.
    block : int
        Start vectors per system (the largest multiplicity resolved).
    steps : int
        Block steps at most (a space of ``block * steps`` vectors).
    count : int
        Ritz values returned.
    start : ndarray, shape (C, m) or (C, k, m), optional
        Vectors to start each block with (e.g. the previous state's lowest modes, ``k <= block``).
    tol, rtol : float
        Stop early when the Ritz values that matter (the lowest, and those below ``watch`` among the
        ``count`` lowest) of every system have residuals below ``max(tol, rtol |theta|)``; the projected
        eigenproblem is solved every other step from the fourth (each solve costs more than a
        product on a short rod).
    watch : float
    """
    with one_thread():
        return _low_spectrum(apply, C, m, **options)


def _low_spectrum(apply, C: int, m: int, *, symmetric, block: int = 2, steps: int = 12, count: int = 6,
                  start=None, seed: int = 12345, tol: float = 1e-10, rtol: float = 0.0,
                  watch: float = np.inf) -> Spectrum:
    rng = np.random.default_rng(seed)
    sym = np.broadcast_to(np.asarray(symmetric, dtype=bool), (C,))
    b = int(block)
    kmax = int(min(steps, max(1, m // b - 1)))
    S0 = rng.standard_normal((C, m, b))
    if start is not None:
        start = np.asarray(start, dtype=float).reshape(C, -1, m)[:, :b]
        S0[:, :, :start.shape[1]] = np.swapaxes(start, 1, 2)
    Q0, _ = np.linalg.qr(S0)
    basis = np.zeros((C, m, b * (kmax + 1)))
    H = np.zeros((C, b * (kmax + 1), b * kmax))
    basis[:, :, :b] = Q0
    products = 0
    count = min(count, b * kmax)
    for j in range(kmax):
        cols = slice(j * b, (j + 1) * b)
        V = np.swapaxes(basis[:, :, cols], 1, 2).reshape(C * b, m)
        W = apply(V, np.repeat(np.arange(C), b)).reshape(C, b, m).swapaxes(1, 2)
        products += C * b
        used = basis[:, :, :(j + 1) * b]
        usedT = np.swapaxes(used, 1, 2)
        for _ in range(2):  # block classical Gram-Schmidt, twice (batched matrix products: BLAS)
            coef = usedT @ W
            W = W - used @ coef
            H[:, :(j + 1) * b, cols] += coef
        Qn, Rn = np.linalg.qr(W)
        basis[:, :, (j + 1) * b:(j + 2) * b] = Qn
        H[:, (j + 1) * b:(j + 2) * b, cols] = Rn
        if j + 1 >= 4 and (j + 1) % 2 == 0 and (j + 1) * b >= count and j + 1 < kmax:
            vals, vecs, res = _ritz(H, basis, j + 1, b, sym, count)
            matter = vals.real - res < watch  # anything its residual leaves below ``watch``
            matter[:, 0] = True  # the lowest always, the rest where they lie below ``watch``
            if np.all(~matter | (res <= np.maximum(tol, rtol * np.abs(vals)))):
                return _spectrum(H, basis, j + 1, b, vals, vecs, res, products)
    vals, vecs, res = _ritz(H, basis, kmax, b, sym, count)
    return _spectrum(H, basis, kmax, b, vals, vecs, res, products)


def _spectrum(H, basis, k, b, vals, vecs, res, products):
    d = k * b
    return Spectrum(vals, vecs, res, k, products, basis=basis[:, :, :d], projected=H[:, :d, :d])


def _ritz(H, basis, k, b, sym, count):
    """Ritz values, vectors and residuals of the first ``k`` blocks, every system at once
    (``basis=None``: values and residuals only)."""
    C = H.shape[0]
    d = k * b
    Hk = H[:, :d, :d]
    theta = np.zeros((C, d), dtype=complex)
    Y = np.zeros((C, d, d), dtype=complex)
    for group in (np.nonzero(sym)[0], np.nonzero(~sym)[0]):  # one stacked LAPACK call per kind
        if not group.size:
            continue
        if sym[group[0]]:
            w, v = np.linalg.eigh(0.5 * (Hk[group] + np.swapaxes(Hk[group], 1, 2)))
        else:
            w, v = np.linalg.eig(Hk[group])
        theta[group], Y[group] = w, v
    order = np.argsort(theta.real, axis=1, kind="stable")[:, :count]
    theta = np.take_along_axis(theta, order, axis=1)
    Y = np.take_along_axis(Y, order[:, None, :], axis=2)
    tail = H[:, d:d + b, d - b:d] @ Y[:, d - b:d]  # the residual lives in the next block
    res = np.linalg.norm(tail, axis=1)
    if basis is None:
        return theta, None, res
    vecs = np.swapaxes(np.real(basis[:, :, :d] @ Y), 1, 2)
    return theta, vecs, res
