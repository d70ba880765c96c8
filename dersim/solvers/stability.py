"""Stability of discrete equilibria, from the low end of the exact stiffness.

The stiffness ``K = -dG/dq`` (``solvers.stiffness``, exact to round-off) is scaled by the rod's own
elastic diagonal ``D = l (EI)`` (the plant's stiffness, not a solver's choice):
``A = D^-1/2 K D^-1/2`` has eigenvalue 1 for an unloaded rod, falls as the loads soften it, and
crosses zero where an equilibrium loses stability. Two kinds of verdict, said in the result:

* **Conservative loads** (weight, a dead tip force; ``RodModel.symmetric``): ``K`` is the Hessian of
  the total potential, ``A`` is symmetric and the equilibrium is stable when it is a minimum of
  the potential: no eigenvalue below zero (``kind = "energy"``). The count of unstable modes is the
  inertia of ``A``, which does not depend on the scaling (Sylvester's law).
* **Flow or a fixed-direction tip moment**: the loads are not conservative, ``K`` is not
  symmetric, and its complex eigenvalues depend on the masses a dynamics would give the plant
  (which the static model does not have). What does not depend on them is a real eigenvalue of
  ``K`` crossing zero (divergence: ``det K`` changes sign). The verdict is divergence stability:
  no real eigenvalue of ``A`` below zero, with the sign of ``det K``; flutter (a complex pair
  crossing) is not assessed: it needs the plant's inertia and the flow's damping
  (``kind = "divergence"``).

Neutral modes (eigenvalues indistinguishable from zero, such as the free turn of an isotropic
bent column about the vertical) are counted apart from unstable ones, by a tolerance derived from
the error of the computed eigenvalues (docs/stability.md, "The neutral tolerance"):

    tau = STATE_FACTOR * e_state + ROUND_FACTOR * eps (N + 1) max(1, |theta|)

``e_state`` is the effect of the state's error: the equilibrium ``q`` is exact only to its
residual, and one Newton correction ``dq = K^-1 G`` (GMRES) moves it most of the way to the exact
one, ``q*``; the quadratic form of the low Ritz vectors ``y`` changes between ``A(q)`` and
``A(q + dq)`` by about what the eigenvalues of ``A(q)`` are wrong by,
``e_state = max |y^T (A(q + dq) - A(q)) y|``. The second term is the operator's own round-off (a
sum over ``N`` vertices, ``|theta|`` the largest of the rod's ``COUNT`` lowest Ritz values in
magnitude). An eigenvalue below ``-tau`` is unstable, one within ``tau`` of zero
neutral. Where every Ritz value is farther from zero than ``CLEAR`` times the tolerance that the
bound ``e_state <= STATE_BOUND |dy|`` gives, no tolerance up to that one changes a count, and the
bound stands for the measurement.

How the low end is found: block Arnoldi (block Lanczos where symmetric) on ``A``, every rod of a
batch at once, ``KRYLOV_BLOCK`` start vectors where a double eigenvalue can occur (a conservative
isotropic rod: ``_block_size``), so that it is resolved, one otherwise; a rod whose lowest Ritz
value has not converged in ``KRYLOV_STEPS`` is iterated again for up to ``KRYLOV_STEPS_LONG``.
Where its lowest Ritz value less its residual is below ``tau`` (near zero or negative), or its
verdict is still not settled, and the rod has at most ``DENSE_DOF`` unknowns, ``A``
is assembled (``3N`` products) and every eigenvalue computed: the counts are then exact. A
non-symmetric ``A`` can have Ritz values below all its eigenvalues (measured: 0.94 for a
terminal-moment arc whose lowest eigenvalue is 0.98), which the dense check also settles. Larger
rods keep the Krylov counts (``exact = False``); a Ritz value whose sign its residual leaves open
makes the verdict unresolved (``stable = None``).

``kick`` pushes an unstable equilibrium along its unstable mode (never along a neutral one); the
relaxation from there settles on a stable state the way damped motion would (docs/physics.md,
"More than one equilibrium").
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from dersim.results import Stability
from dersim.rod.model import RodModel
from dersim.solvers.dense import one_thread
from dersim.solvers.krylov import gmres, start_noise
from dersim.solvers.lanczos import low_spectrum_kernel
from dersim.solvers.stiffness import Stiffness

__all__ = ["assess", "kick", "DENSE_DOF", "KRYLOV_STEPS", "KRYLOV_BLOCK", "STATE_FACTOR", "ROUND_FACTOR",
           "RITZ_RTOL", "VERDICT_RTOL", "ENERGY", "DIVERGENCE"]

ENERGY = "energy"
DIVERGENCE = "divergence"
DENSE_DOF = 1200  # A is assembled (3N unknowns) up to this size, N <= 400, where the Krylov verdict is close
KRYLOV_BLOCK = 2
KRYLOV_STEPS = 15  # block steps: a space of 30 vectors
# A rod whose lowest Ritz value has not converged in KRYLOV_STEPS steps is iterated again, alone with
# the others like it, for up to this many (a non-symmetric A whose lowest eigenvalues sit in the
# cluster near 1: the untwisted eelgrass settles in 16 to 20), before an assembled check.
KRYLOV_STEPS_LONG = 45
COUNT = 6  # Ritz values kept per rod
# The Krylov iteration stops once the lowest Ritz value, and every one below WATCH (those a count
# could depend on), is known to RITZ_RTOL of itself: its sign is then certain, its value good to
# three digits.
WATCH = 0.1
# Block steps before the first check (then every second step). The scenes of docs/solvers.md settle
# in 8 to 14 steps, and a check (the small eigenproblems through numpy, and their Python) costs more
# than a few steps of a rod of a few hundred edges: docs/solvers.md, "The stability check's first
# check", measures 4, 6, 8 and 10. A sweep's next incidence starts where its neighbour settled.
FIRST_CHECK = 8
WARM_MIX = 0.3  # the share of a random vector in a warm Krylov start
RITZ_RTOL = 1e-3
# A check whose caller keeps only the verdict (a sweep's rows carry no eigenvalue) stops once the
# lowest Ritz value is known to this share of itself: its sign is as certain (the counts still take
# each Ritz value's residual against the neutral tolerance), the value good to about two digits.
# Measured on a chunk of each Fig. 5 case: the same verdicts wherever both rules resolve one, the
# same rows, 8 to 11 Krylov steps a state for 11 to 13 (docs/solvers.md, "A sweep's verdicts").
VERDICT_RTOL = 1e-2
STATE_FACTOR = 10.0
# The state's error moves the eigenvalues by e_state <= STATE_BOUND |dy| (dy the Newton correction,
# scaled, |dy| <= |g| / |lambda_min|): the ratio e_state / |dy| measured on the ten scenes of
# docs/solvers.md at tol 1e-6 and 1e-9 is below 1.1 (docs/stability.md).
STATE_BOUND = 10.0
# A Ritz value farther than tau from zero (|theta| - r > tau) is counted the same by every tolerance
# up to tau: it is neither neutral nor undecided, and unstable exactly when negative. So where every
# Ritz value of a rod is farther from zero than CLEAR times the tolerance the bound gives, the bound
# stands for e_state (the verdict is the one a measured e_state up to CLEAR times the bound would
# give, the tolerance reported an upper bound); otherwise e_state is measured.
CLEAR = 2.0
ROUND_FACTOR = 100.0
EPS = np.finfo(float).eps
# GMRES tolerance of the Newton correction that measures the state's error: e_state is a tolerance's
# size, and at 1e-3 it is within 0.05% of e_state at 1e-6 (the daffodil's sweep), in 9 steps for 13.
CORRECTION_TOL = 1e-3
KICK = 0.05  # largest change of curvature (per unit length) of the push along an unstable mode
DEGENERATE = 1e-6  # eigenvalues this close (relative) span one mode for the push


def _fixed_combination(vals, vecs):
    """The lowest mode, made independent of how LAPACK picks a basis of a degenerate eigenspace
    (an isotropic rod buckles in any direction): a fixed vector projected onto the eigenvectors
    whose eigenvalues are within ``DEGENERATE`` of the lowest. ``vecs`` has the vectors as columns."""
    close = np.abs(vals - vals[0]) <= DEGENERATE * max(1.0, abs(vals[0]))
    basis = vecs[:, close]
    ref = np.ones(basis.shape[0])
    mode = basis @ np.linalg.lstsq(basis, ref, rcond=None)[0]
    return mode if np.any(mode) else vecs[:, 0]


def _state_error(model, op: Stiffness, rods, w, vectors, states) -> np.ndarray:
    """``e_state`` of the listed ``states`` (indices into ``op``'s, shape ``(S,)``; module docstring):
    the change of ``y^T A y`` for each one's low Ritz vectors ``vectors (C, k, m)`` (scaled
    coordinates, unit norm) under one Newton correction. Only those states are solved for and
    multiplied; the second operator is linearised at every state, the others unmoved (one launch)."""
    states = np.asarray(states, dtype=int)
    S, (C, k, m) = len(states), vectors.shape
    D = op.diagonal.reshape(C, -1)[states]
    corr = gmres(lambda V, idx: op.matvec(V, states[idx]), op.G.reshape(C, -1)[states], precond=D,
                 tol=CORRECTION_TOL, maxiter=60)
    q = op.q.copy()
    q[states] += corr.x.reshape((S,) + op.q.shape[1:])
    moved = _spare(model, rods, q)
    of = np.repeat(states, k)
    Y = (vectors[states] * w[states, None, :]).reshape(S * k, m)
    before = np.einsum("km,km->k", Y, op.matvec(Y, of)).reshape(S, k)
    after = np.einsum("km,km->k", Y, moved.matvec(Y, of)).reshape(S, k)
    return np.max(np.abs(after - before), axis=1)


def _spare(model, rods, q) -> Stiffness:
    """A second operator kept with ``model`` for these rods, linearised again at ``q``."""
    return _kept(model, rods, q, "_spare_operators")


def _kept(model, rods, q, slot) -> Stiffness:
    """An operator kept with ``model`` (in ``slot``) for these rods, linearised again at ``q``: its
    buffers and recorded launches are reused from one check to the next."""
    spares = model.__dict__.setdefault(slot, {})
    key = tuple(int(r) for r in rods)
    if key not in spares:
        if len(spares) > 8:
            spares.clear()
        spares[key] = Stiffness(model, q, rods)
        return spares[key]
    return spares[key].update(q)


def _block_size(model, op) -> int:
    """Two start vectors where a double eigenvalue can occur (a conservative isotropic rod buckles
    in any plane), one otherwise: a flow or a fixed tip moment picks a direction, and an anisotropic
    rod's two bending planes differ."""
    return KRYLOV_BLOCK if np.any(op.symmetric & model.isotropic[op.rods]) else 1


@functools.lru_cache(maxsize=8)
def _random_start(shape) -> tuple[np.ndarray, np.ndarray]:
    """A fixed random block of this shape and its first vectors normalised (read-only)."""
    block = start_noise(shape, 12345)
    unit = block[:, 0] / np.linalg.norm(block[:, 0], axis=1, keepdims=True)
    block.setflags(write=False)
    unit.setflags(write=False)
    return block, unit


def _state_bound(values, resid, g_norm: float) -> float:
    """``STATE_BOUND |dy|`` with ``|dy| <= |g| / |lambda_min|`` the Newton correction's size (``g`` the
    scaled residual, ``values`` and ``resid`` a rod's Ritz values and residuals): a bound of the
    state's error's effect on the eigenvalues (module docstring)."""
    gap = max(abs(values[0].real) - resid[0], 1e-300)
    return STATE_BOUND * g_norm / gap


def _tolerance(e_state: float, values, n: int) -> float:
    """The neutral tolerance ``tau`` of a rod of ``n`` edges (module docstring) from its ``e_state``
    and its Ritz values."""
    return STATE_FACTOR * e_state + ROUND_FACTOR * EPS * (n + 1) * max(1.0, max(abs(v) for v in values))


@dataclass
class _Counts:
    """A rod's Krylov counts at tolerance ``tau``: ``unstable`` (the indices ``below``), ``neutral``,
    ``undecided`` (a real Ritz value whose residual leaves its side of ``-tau`` or ``+tau`` open), and
    ``open_sign`` (any Ritz value so, real or not)."""

    unstable: int
    neutral: int
    undecided: int
    open_sign: bool
    below: tuple


def _krylov_counts(values, resid, tau: float) -> _Counts:
    unstable = neutral = undecided = 0
    below = []
    open_any = False
    for i, (v, r) in enumerate(zip(values, resid)):
        lo, hi = v.real - r, v.real + r
        open_sign = abs(abs(v.real) - tau) <= r
        open_any = open_any or open_sign
        if abs(v.imag) > max(r, tau):  # a complex pair: neither counted nor undecided
            continue
        if hi < -tau:
            unstable += 1
            below.append(i)
        if abs(v.real) + r <= tau:
            neutral += 1
        if open_sign and lo <= tau:
            undecided += 1
    return _Counts(unstable, neutral, undecided, open_any, tuple(below))


def _inertia(A, shift: float) -> int:
    """The number of eigenvalues of the symmetric ``A`` below ``-shift``: the negative inertia of
    ``A + shift I`` by ``LDL^T`` (Bunch-Kaufman; Sylvester's law of inertia), a third of an ``eigh``."""
    import scipy.linalg  # a tenth of a second of start-up, for the assembled checks only

    _, D, _ = scipy.linalg.ldl(A + shift * np.eye(A.shape[0]), lower=True, check_finite=False)
    count, k, m = 0, 0, D.shape[0]
    while k < m:
        if k + 1 < m and D[k + 1, k] != 0.0:
            count += int(np.sum(np.linalg.eigvalsh(D[k:k + 2, k:k + 2]) < 0.0))
            k += 2
        else:
            count += int(D[k, k] < 0.0)
            k += 1
    return count


def _dense_verdict(A, symmetric: bool, tau: float, vectors: bool = False):
    """``_dense_counts`` on one BLAS thread (``one_thread``; scipy's own BLAS is loaded by the import
    before the block, so the block limits it too)."""
    if symmetric:
        import scipy.linalg  # noqa: F401  (a tenth of a second of start-up, for the assembled checks only)
    with one_thread():
        return _dense_counts(A, symmetric, tau, vectors)


def _dense_counts(A, symmetric: bool, tau: float, vectors: bool = False):
    """The counts of the assembled, scaled ``A``, exact: ``(unstable, neutral, vals, vecs, det_sign)``
    with ``vals, vecs`` its lowest eigenpairs (at least those counted, and the next one).

    Symmetric: the inertia of ``A + tau I`` and ``A - tau I`` (two ``LDL^T``) and the lowest pairs by
    a subset ``eigh``. Otherwise every eigenvalue, the vectors only where one is unstable: at once
    where ``vectors`` (the Krylov estimate says so already), else by a second decomposition when the
    eigenvalues show one; the sign of ``det A`` is that of the product of the eigenvalues (a pair of
    complex ones adds a positive factor)."""
    if symmetric:
        import scipy.linalg

        S = 0.5 * (A + A.T)
        unstable = _inertia(S, tau)
        below = _inertia(S, -tau)  # eigenvalues below +tau
        k = min(below + 1, S.shape[0] - 1)
        vals, vecs = scipy.linalg.eigh(S, subset_by_index=[0, k], check_finite=False)
        det_sign = -1 if unstable % 2 else 1
        return unstable, below - unstable, vals.astype(complex), vecs, det_sign
    vals, vecs = np.linalg.eig(A) if vectors else (np.linalg.eigvals(A), None)
    real = np.abs(vals.imag) <= tau
    unstable = int(np.sum(real & (vals.real < -tau)))
    neutral = int(np.sum(real & (np.abs(vals.real) <= tau)))
    det_sign = -1 if np.sum((vals.imag == 0.0) & (vals.real < 0.0)) % 2 else 1
    if unstable and vecs is None:
        vals, vecs = np.linalg.eig(A)
    elif not unstable:
        vecs = np.zeros((A.shape[0], vals.size))
    order = np.argsort(vals.real, kind="stable")
    return unstable, neutral, vals[order], vecs[:, order], det_sign


def _verdict(kind, unstable, neutral, lowest, method, exact, mode, tau, det_sign, resolved) -> Stability:
    stable = (unstable == 0) if resolved else None
    return Stability(stable=stable, unstable_modes=unstable, lowest_eigenvalue=float(lowest), method=method,
                     exact=exact, mode=mode, neutral_modes=neutral, kind=kind, tolerance=float(tau),
                     det_sign=det_sign)


def _settled(theta, res: float, rtol: float) -> bool:
    """Whether a rod's lowest Ritz value ``theta`` has converged: its residual below ``rtol`` of itself."""
    return res <= max(1e-10, rtol * abs(theta))


def assess(model: RodModel, q: np.ndarray, *, rods=None, dense: bool | None = None,
           operator: Stiffness | None = None, start=None, exact_counts: bool = True,
           thorough: bool = False, rtol: float = RITZ_RTOL, steps: int | None = None) -> list[Stability]:
    """The stability of rods of ``model`` (all, or those listed in ``rods``) at strains ``q (B, N, 3)``,
    one row of ``q`` per rod.

    ``dense=True`` assembles every stiffness (exact counts); ``False`` keeps the Krylov verdict;
    ``None`` picks as the module docstring says; with ``exact_counts=False`` a symmetric stiffness
    is assembled only where a Ritz value's sign is undecided (a continuation counts by Krylov and
    assembles near its events); ``thorough`` takes every Krylov step (no early stop) where the
    stiffness is not assembled. ``operator``: the stiffness already linearised at
    ``q`` (of those rods), to reuse; ``start (B, k, N, 3)``: modes to start the Krylov iteration
    from (the low modes of a neighbouring state: a continuation's previous point). ``rtol``: the
    Krylov iteration's stopping rule, the lowest Ritz value (and each below ``WATCH``) known to this
    share of itself (``RITZ_RTOL``; ``VERDICT_RTOL`` where only the verdict is kept). ``steps``: the
    block steps at most (``KRYLOV_STEPS``); the rods whose lowest Ritz value has not converged by then are checked
    again with ``KRYLOV_STEPS_LONG`` (and assembled after that where they still have not and are small).
    """
    q = np.asarray(q, dtype=float)
    rods = np.arange(model.count) if rods is None else np.asarray(rods, dtype=int)
    B, n = len(rods), model.n
    m = 3 * n
    steps = KRYLOV_STEPS if steps is None else int(steps)
    slot = "_stability_operators" if steps == KRYLOV_STEPS else f"_stability_operators_{steps}"
    op = operator if operator is not None else _kept(model, rods, q, slot)
    w = 1.0 / np.sqrt(op.diagonal.reshape(B, m))
    g = op.G.reshape(B, m) * w
    bs = _block_size(model, op)
    # The start block: a neighbour's lowest mode where one is given (a sweep's previous incidence, a
    # continuation's previous point, the relaxation's last velocity), then random vectors.
    block, rand = _random_start((B, bs, m))
    if start is not None:
        # The warm vector mixed with a random one: a warm start from a symmetric state (an edge-on
        # straight leaf relaxed from the straight rod moves only within its mirror symmetry) spans
        # only symmetric modes, and a Krylov space grown from it never sees an antisymmetric one.
        warm = np.asarray(start, dtype=float).reshape(B, -1, m)[:, 0] / w
        size = np.sqrt(np.einsum("bm,bm->b", warm, warm))
        first = np.where((size > 0)[:, None], warm / np.where(size > 0, size, 1.0)[:, None] + WARM_MIX * rand, rand)
        block = np.concatenate([first[:, None], block[:, 1:]], axis=1) if bs > 1 else first[:, None]
    spec = low_spectrum_kernel(op, w.reshape(B, n, 3), op.symmetric, steps=steps, count=COUNT, start=block,
                               rtol=0.0 if thorough else rtol, tol=0.0 if thorough else 1e-10, watch=WATCH,
                               first=FIRST_CHECK, block=bs)
    # The verdicts in Python floats: a handful of Ritz values per rod, where numpy's call overhead
    # on arrays this small would cost more than the arithmetic.
    values, resid = spec.values.tolist(), spec.residuals.tolist()
    # Not converged within ``steps``: those rods again, together, with a longer iteration.
    longer = {}
    if steps < KRYLOV_STEPS_LONG and not thorough and dense is not True:
        late = [b for b in range(B) if not _settled(values[b][0], resid[b][0], rtol)]
        if late:
            again = assess(model, q[late], rods=rods[late], dense=dense, exact_counts=exact_counts, rtol=rtol,
                           start=None if start is None else np.asarray(start)[late], steps=KRYLOV_STEPS_LONG)
            longer = dict(zip(late, again))
    e_state = [_state_bound(v, r, gn) for v, r, gn in zip(values, resid, np.sqrt(np.einsum("bm,bm->b", g, g)).tolist())]
    clear = [CLEAR * _tolerance(e, v, n) for e, v in zip(e_state, values)]
    far = [b for b in range(B) if b not in longer and not all(abs(v.real) - r > clear[b] for v, r in zip(values[b], resid[b]))]
    if far:
        measured = _state_error(model, op, rods, w, spec.vectors, far)
        for b, e in zip(far, measured.tolist()):
            e_state[b] = e
    small = m <= DENSE_DOF
    # The low Ritz vectors in strains, every rod at once (a neighbour's Krylov start; read only).
    low_modes = (spec.vectors[:, :KRYLOV_BLOCK] * w[:, None, :]).reshape(B, -1, n, 3)
    state_steps = spec.state_steps.tolist()
    out = []
    for b in range(B):
        if b in longer:
            out.append(longer[b])
            continue
        sym = bool(op.symmetric[b])
        kind = ENERGY if sym else DIVERGENCE
        theta, res = values[b], resid[b]
        t = _tolerance(e_state[b], theta, n)
        counts = _krylov_counts(theta, res, t)
        close = theta[0].real - res[0] <= t
        if not exact_counts and sym:
            close = counts.open_sign
        # The Krylov verdict stands where it is resolved: a Ritz value's sign left open by its residual
        # (``undecided``), or an iteration that ended before the lowest Ritz value converged (a lower
        # eigenvalue may not be found yet: a non-symmetric ``A`` whose lowest eigenvalues sit in the
        # cluster near 1), is not.
        settled = _settled(theta[0], res[0], rtol)
        resolved = counts.undecided == 0 and settled
        if dense is True or (dense is None and small and (close or not resolved)):
            A = op.dense([b])[0] * w[b][:, None] * w[b][None, :]
            unstable, neutral, vals, vecs, det_sign = _dense_verdict(A, sym, t, vectors=theta[0].real + res[0] < -t)
            mode = None
            if unstable:
                sel = np.nonzero((np.abs(vals.imag) <= t) & (vals.real < -t))[0]
                mode = (_fixed_combination(np.real(vals[sel]), np.real(vecs[:, sel])) * w[b]).reshape(n, 3)
            method = (("inertia of the assembled scaled stiffness D^-1/2 K D^-1/2 +- tau (LDL^T, exact count)" if sym
                       else "all eigenvalues of the assembled scaled stiffness D^-1/2 K D^-1/2 (exact count)")
                      + ("" if sym else f"; sign of det K {det_sign:+d}"))
            out.append(_verdict(kind, unstable, neutral, np.min(vals.real), method, True, mode, t, det_sign, True))
            if np.any(vecs):
                out[-1].modes = (np.real(vecs[:, :KRYLOV_BLOCK]).T * w[b]).reshape(-1, n, 3)
            else:
                out[-1].modes = low_modes[b]
            continue
        # Unresolved and too large to assemble (or ``dense=False``): the counts are the Krylov ones,
        # and the verdict says it is not settled.
        unstable = counts.unstable
        det_sign = (-1) ** unstable if resolved else None
        mode = None
        if unstable:
            sel = list(counts.below)
            mode = (_fixed_combination(np.real(spec.values[b, sel]), spec.vectors[b, sel].T) * w[b]).reshape(n, 3)
        word = "Lanczos" if sym else "Arnoldi"
        method = (f"{'block ' if bs > 1 else ''}{word}, {state_steps[b]} steps of {bs} on the scaled stiffness "
                  f"(Ritz residual {res[0]:.1e})")
        if not resolved:
            method += ("; not resolved: a Ritz value is within its residual of the neutral tolerance" if settled else
                       "; not resolved: the lowest Ritz value had not converged")
        out.append(_verdict(kind, unstable, counts.neutral, theta[0].real, method, False, mode, t, det_sign, resolved))
        out[-1].modes = low_modes[b]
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
