"""The stiffness of the discrete rod in its own coordinates, and its low end.

``K = -dG/dq`` (``rod.forces``), with ``q`` the vertex strains. It is dense (a change at one vertex
turns everything beyond it) but dominated by its diagonal elastic part ``l_i (EI)_k``: scaled by
masses ``M`` from that diagonal (``RodModel.masses``), ``M^-1/2 K M^-1/2`` has a spectrum that does
not depend on ``N`` or ``lambda`` (with the loads' full Gershgorin bound in ``M``, it lies in
``(0, 1]``). For conservative loads (weight, a dead tip force) ``K`` is the Hessian of the total
potential: symmetric.

What this module gives (used by Newton, the stability check and buckling):

* ``jacobian``: ``dG/dq`` by central differences of the force kernel, ``6 N`` perturbed copies of
  each rod evaluated in launches of many copies (``O(N^2)`` work, ``O(N)`` memory per copy);
* ``jvp``: ``dG/dq`` times vectors by a directional central difference, two evaluations each;
* ``inertia``: the number of eigenvalues of a symmetric ``K`` below ``-sigma`` relative to ``M``,
  exactly, by an ``LDL^T`` factorisation of ``K + sigma M`` (Sylvester's law of inertia);
* ``lowest_dense``: the eigenvalues of the mass-scaled stiffness with the smallest real part;
* ``lowest_krylov``: the same without forming ``K``, by a Lanczos (symmetric) or Arnoldi
  iteration on the mass-scaled operator, every rod of a batch advanced in one launch per step.
"""

from __future__ import annotations

import numpy as np

from dersim.rod.forces import Evaluator

__all__ = ["jacobian", "jvp", "inertia", "lowest_dense", "lowest_krylov", "FD_STEP", "COPY_BUDGET"]

# Central-difference step in the strains (per unit length). G is smooth in q except at the corners
# of the ribbon's |cos psi| drag law; its third derivative is O(load), so the truncation error is
# ~1e-12 of the load and the round-off ~eps |M| / FD_STEP ~ 1e-10.
FD_STEP = 1e-6
# Largest number of perturbed copies evaluated in one launch (each needs ~10 N vec3d of scratch).
COPY_BUDGET = 2_000_000  # vertices per launch, i.e. about 0.5 GB of scratch


def jacobian(evaluator: Evaluator, q: np.ndarray, rods=None, load_factor=1.0, *, eps: float = FD_STEP) -> np.ndarray:
    """``dG/dq`` of each state, dense, shape ``(C, 3N, 3N)`` (rows: components of ``G``).

    Parameters
    ----------
    evaluator : Evaluator
    q : ndarray, shape (C, N, 3)
    rods : array_like of int, optional
        The model rod of each state (default ``0..C-1``).
    load_factor : float or array (C,)
    """
    q = np.asarray(q, dtype=float)
    C, n = q.shape[0], q.shape[1]
    rods = np.arange(C) if rods is None else np.asarray(rods)
    lf = np.broadcast_to(np.asarray(load_factor, dtype=float), (C,))
    m = 3 * n
    J = np.empty((C, m, m))
    per_launch = max(2, (COPY_BUDGET // n) // 2 * 2)
    # Copy 2k perturbs DOF k up, copy 2k + 1 down; DOFs of all states are laid out one after another.
    total = C * m
    flat_q = q.reshape(C, m)
    for start in range(0, total, per_launch // 2):
        stop = min(total, start + per_launch // 2)
        idx = np.arange(start, stop)
        state, dof = idx // m, idx % m
        Q = np.repeat(flat_q[state], 2, axis=0)
        rows = np.arange(len(idx))
        Q[2 * rows, dof] += eps
        Q[2 * rows + 1, dof] -= eps
        G, *_ = evaluator(Q.reshape(-1, n, 3), np.repeat(rods[state], 2), np.repeat(lf[state], 2))
        G = G.reshape(len(idx), 2, m)
        J[state, :, dof] = (G[:, 0] - G[:, 1]) / (2.0 * eps)
    return J


def jvp(evaluator: Evaluator, q: np.ndarray, V: np.ndarray, rods=None, load_factor=1.0, *, eps: float = FD_STEP):
    """``dG/dq @ V[c]`` for each state ``c``: ``V (C, 3N)``, returns ``(C, 3N)``. One launch."""
    q = np.asarray(q, dtype=float)
    C, n = q.shape[0], q.shape[1]
    rods = np.arange(C) if rods is None else np.asarray(rods)
    lf = np.broadcast_to(np.asarray(load_factor, dtype=float), (C,))
    V = np.asarray(V, dtype=float).reshape(C, 3 * n)
    size = np.maximum(np.max(np.abs(V), axis=1), 1e-300)
    step = (eps / size)[:, None]
    Q = np.stack([q.reshape(C, -1) + step * V, q.reshape(C, -1) - step * V], axis=1).reshape(2 * C, n, 3)
    G, *_ = evaluator(Q, np.repeat(rods, 2), np.repeat(lf, 2))
    G = G.reshape(C, 2, 3 * n)
    return (G[:, 0] - G[:, 1]) / (2.0 * step)


def inertia(K: np.ndarray, masses: np.ndarray, sigma: float) -> int:
    """The number of eigenvalues of ``M^-1 K`` below ``-sigma`` for a symmetric ``K``, exactly.

    Sylvester's law of inertia: ``K + sigma M = L D L^T`` (Bunch-Kaufman, ``scipy.linalg.ldl``) has
    as many negative eigenvalues as ``D``, which are those of its 1x1 and 2x2 blocks, and as many
    as ``M^-1/2 (K + sigma M) M^-1/2`` (a congruence), whose eigenvalues are ``lambda + sigma``.
    """
    import scipy.linalg  # a tenth of a second of start-up, for the dense checks only

    A = 0.5 * (K + K.T) + sigma * np.diag(np.asarray(masses, dtype=float).reshape(-1))
    _, D, _ = scipy.linalg.ldl(A, lower=True, check_finite=False)
    count = 0
    k = 0
    m = D.shape[0]
    while k < m:
        if k + 1 < m and D[k + 1, k] != 0.0:
            count += int(np.sum(np.linalg.eigvalsh(D[k:k + 2, k:k + 2]) < 0.0))
            k += 2
        else:
            count += int(D[k, k] < 0.0)
            k += 1
    return count


def lowest_dense(K: np.ndarray, masses: np.ndarray, symmetric: bool, count: int = 1, vectors: bool = False):
    """The ``count`` eigenvalues of ``M^-1/2 K M^-1/2`` with the smallest real part, and the
    eigenvector of the lowest (all ``count`` with ``vectors``) in the original coordinates
    (``M^-1/2 y``), dense."""
    import scipy.linalg  # a tenth of a second of start-up, for the dense checks only

    w = 1.0 / np.sqrt(np.asarray(masses, dtype=float).reshape(-1))
    A = K * w[:, None] * w[None, :]
    count = min(count, A.shape[0])
    if symmetric:
        vals, vecs = scipy.linalg.eigh(0.5 * (A + A.T), subset_by_index=[0, count - 1], check_finite=False)
    else:
        vals, vecs = scipy.linalg.eig(A, check_finite=False)
        order = np.argsort(vals.real)[:count]
        vals, vecs = vals[order], np.real(vecs[:, order])
    vecs = vecs * w[:, None]
    return (vals, vecs) if vectors else (vals, vecs[:, 0])


def lowest_krylov(evaluator: Evaluator, q: np.ndarray, masses: np.ndarray, symmetric: np.ndarray, rods=None,
                  load_factor=1.0, *, steps: int = 40, count: int = 4, seed: int = 12345):
    """The low end of the mass-scaled stiffness of each state by a Krylov iteration, matrix-free.

    ``A = -M^-1/2 (dG/dq) M^-1/2``, applied by ``jvp``: the states of a batch advance together, one
    launch per step. Lanczos (full reorthogonalisation) where ``symmetric``, Arnoldi otherwise;
    the start vector is fixed (``seed``) so that results repeat. With the relaxation's masses the
    low end (an isolated negative eigenvalue, or the smallest positive) is well separated from the
    rest, the extreme the iteration converges to first.

    Returns
    -------
    vals : ndarray (C, count), complex
        Ritz values with the smallest real part.
    residuals : ndarray (C, count)
        Their residual norms ``|A y - theta y|`` (the Ritz value is within this of an eigenvalue
        for a symmetric ``A``).
    mode : ndarray (C, 3N)
        The lowest Ritz vector in the original coordinates.
    """
    q = np.asarray(q, dtype=float)
    C, n = q.shape[0], q.shape[1]
    m = 3 * n
    k = min(steps, m)
    w = 1.0 / np.sqrt(np.asarray(masses, dtype=float).reshape(C, m))
    rng = np.random.default_rng(seed)
    V = np.zeros((C, k + 1, m))
    H = np.zeros((C, k + 1, k))
    v = rng.standard_normal(m)
    V[:, 0] = v / np.linalg.norm(v)
    for j in range(k):
        u = -jvp(evaluator, q, w * V[:, j], rods, load_factor) * w
        # Modified Gram-Schmidt, twice (full reorthogonalisation).
        for _ in range(2):
            coef = np.einsum("cim,cm->ci", V[:, :j + 1], u)
            H[:, :j + 1, j] += coef
            u = u - np.einsum("ci,cim->cm", coef, V[:, :j + 1])
        beta = np.linalg.norm(u, axis=1)
        H[:, j + 1, j] = beta
        V[:, j + 1] = u / np.maximum(beta, 1e-300)[:, None]
    vals = np.zeros((C, count), dtype=complex)
    res = np.zeros((C, count))
    mode = np.zeros((C, m))
    sym = np.broadcast_to(np.asarray(symmetric, dtype=bool), (C,))
    for c in range(C):
        Hk = H[c, :k, :k]
        if sym[c]:
            theta, Y = np.linalg.eigh(0.5 * (Hk + Hk.T))
            theta = theta.astype(complex)
        else:
            theta, Y = np.linalg.eig(Hk)
        order = np.argsort(theta.real)
        theta, Y = theta[order], Y[:, order]
        r = np.abs(H[c, k, k - 1] * Y[k - 1, :])
        vals[c] = theta[:count]
        res[c] = r[:count]
        mode[c] = np.real(V[c, :k].T @ Y[:, 0]) * w[c]
    return vals, res, mode
