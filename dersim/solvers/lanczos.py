"""Block Arnoldi (Lanczos where symmetric) on the scaled stiffness, inside one Warp launch.

Run from Python, the iteration would cost a launch and a dozen numpy calls per step; on a batch
of short rods that overhead would be most of the cost of a stability check (docs/solvers.md,
"Where the time goes"). Here each thread advances one state's whole block iteration: the
products ``S K S v`` (``S = D^-1/2``) by the exact tangent sweep (``rod.tangent``), modified
Gram-Schmidt twice against the basis (each pass finding the next one's coefficient in its own
loop), and a Gram-Schmidt QR of the new block, writing the projected matrix ``H``. Python then
solves the small eigenproblems of all states in one stacked call (``krylov._ritz``), and launches
more steps only for the states still needing them.
"""

from __future__ import annotations

import numpy as np
from dersim._warp import wp

from dersim.rod.buffers import HostArray, record
from dersim.rod.forces import RodWork
from dersim.rod.model import RodArrays
from dersim.rod.tangent import RodLinear, rod_jvp
from dersim.solvers.krylov import Spectrum, _ritz

wp.set_module_options({"enable_backward": False})

__all__ = ["BlockKrylov", "BLOCK"]

BLOCK = 2  # vectors per block: resolves eigenvalues of multiplicity up to 2
J0 = 13  # the index of the kernel's argument j0 (j1 follows)


@wp.func
def _dot(a: wp.array(dtype=wp.vec3d), ia: int, b: wp.array(dtype=wp.vec3d), ib: int, n: int):
    s = wp.float64(0.0)
    for i in range(n):
        s = s + wp.dot(a[ia + i], b[ib + i])
    return s


@wp.func
def _orthonormalise(src: wp.array(dtype=wp.vec3d), a: int, basis: wp.array(dtype=wp.vec3d), dst: int, n: int,
                    bs: int):
    """The ``bs`` vectors at ``src[a ...]`` (overwritten) orthonormalised into ``basis[dst ...]`` by
    Gram-Schmidt (twice for the second vector); returns their ``R`` as ``(r11, r12, r22)``."""
    r11 = wp.sqrt(_dot(src, a, src, a, n))
    inv1 = wp.float64(0.0)
    if r11 > wp.float64(0.0):
        inv1 = wp.float64(1.0) / r11
    for v in range(n):
        basis[dst + v] = src[a + v] * inv1
    r12 = wp.float64(0.0)
    r22 = wp.float64(0.0)
    if bs == 2:
        b = a + n
        for sweep in range(2):
            p = _dot(basis, dst, src, b, n)
            r12 = r12 + p
            for v in range(n):
                src[b + v] = src[b + v] - basis[dst + v] * p
        r22 = wp.sqrt(_dot(src, b, src, b, n))
        inv2 = wp.float64(0.0)
        if r22 > wp.float64(0.0):
            inv2 = wp.float64(1.0) / r22
        for v in range(n):
            basis[dst + n + v] = src[b + v] * inv2
    return wp.vec3d(r11, r12, r22)


@wp.kernel
def _block_steps_kernel(ar: RodArrays, rod_of: wp.array(dtype=int), w: RodWork, lin: RodLinear,
                        scale: wp.array(dtype=wp.vec3d), basis: wp.array(dtype=wp.vec3d),
                        H: wp.array(dtype=wp.float64), vin: wp.array(dtype=wp.vec3d),
                        vout: wp.array(dtype=wp.vec3d), turn: wp.array(dtype=wp.vec3d),
                        theta0: wp.array(dtype=wp.vec3d), start: wp.array(dtype=wp.vec3d),
                        active: wp.array(dtype=int), j0: int, j1: int, kb: int, bs: int):
    """Block steps ``j0 .. j1 - 1`` (blocks of ``bs`` = 1 or 2 vectors) for state ``c``: basis vector
    ``l`` at ``(c kb + l) N``, ``H`` row-major ``(kb, kb - bs)`` per state. From ``j0 = 0`` the first
    block is the start block ``start[c bs N ...]`` orthonormalised, and ``H`` starts from zero. A
    state whose ``active`` flag is 0 has converged and is left as it is."""
    c = wp.tid()
    if active[c] == 0:
        return
    n = ar.n
    rod = rod_of[c]
    cols = kb - bs
    if j0 == 0:
        for e in range(kb * cols):
            H[c * kb * cols + e] = wp.float64(0.0)
        for v in range(bs * n):
            vout[c * bs * n + v] = start[c * bs * n + v]
        _orthonormalise(vout, c * bs * n, basis, c * kb * n, n, bs)
    for j in range(j0, j1):
        for i in range(bs):
            src = (c * kb + j * bs + i) * n
            k = c * bs + i
            for v in range(n):
                s = scale[c * n + v]
                x = basis[src + v]
                vin[k * n + v] = wp.vec3d(x[0] * s[0], x[1] * s[1], x[2] * s[2])
            rod_jvp(ar, rod, c, w, lin, vin, k, theta0[c], turn, vout)
            # Scaled, and its coefficient along the first basis vector found in the same loop.
            coef = wp.float64(0.0)
            for v in range(n):
                s = scale[c * n + v]
                y = vout[k * n + v]
                y = wp.vec3d(y[0] * s[0], y[1] * s[1], y[2] * s[2])
                vout[k * n + v] = y
                coef = coef + wp.dot(basis[c * kb * n + v], y)
            col = j * bs + i
            used = (j + 1) * bs
            # Modified Gram-Schmidt, twice over the basis: pass p takes out basis vector l = p mod used
            # and, in the same loop over the vertices, finds the next pass's coefficient (the dot of
            # the next basis vector with the vector as it is left), so each pass reads it once.
            for p in range(2 * used):
                l = p % used
                H[(c * kb + l) * cols + col] = H[(c * kb + l) * cols + col] + coef
                a = (c * kb + l) * n
                if p + 1 < 2 * used:
                    b = (c * kb + (p + 1) % used) * n
                    nxt = wp.float64(0.0)
                    for v in range(n):
                        x = vout[k * n + v] - basis[a + v] * coef
                        vout[k * n + v] = x
                        nxt = nxt + wp.dot(basis[b + v], x)
                    coef = nxt
                else:
                    for v in range(n):
                        vout[k * n + v] = vout[k * n + v] - basis[a + v] * coef
        # QR of the new block: its R is the next block row of H
        R = _orthonormalise(vout, c * bs * n, basis, (c * kb + (j + 1) * bs) * n, n, bs)
        row = (c * kb + (j + 1) * bs) * cols
        H[row + j * bs] = R[0]
        if bs == 2:
            H[row + j * 2 + 1] = R[1]
            H[row + cols + j * 2] = wp.float64(0.0)
            H[row + cols + j * 2 + 1] = R[2]


class BlockKrylov:
    """The block iteration of ``C`` states of a ``Stiffness`` operator, ``steps`` blocks at most."""

    def __init__(self, op, scale: np.ndarray, steps: int, block: int = BLOCK):
        self.op = op
        C, n = op.count, op.n
        self.C, self.n, self.steps, self.block = C, n, int(steps), int(block)
        if self.block not in (1, 2):
            raise ValueError(f"block must be 1 or 2, got {block}")
        self.kb = self.block * (self.steps + 1)
        dev = op.model.device
        self._scale = HostArray(C * n, wp.vec3d, dev)
        self._scale.write(np.asarray(scale, dtype=float).reshape(C, n, 3))
        self._basis = HostArray(C * self.kb * n, wp.vec3d, dev)
        self._H = HostArray(C * self.kb * (self.kb - self.block), wp.float64, dev)
        self._vin = wp.zeros(C * self.block * n, dtype=wp.vec3d, device=dev)
        self._vout = wp.zeros(C * self.block * n, dtype=wp.vec3d, device=dev)
        self._turn = wp.zeros(C * self.block * n, dtype=wp.vec3d, device=dev)
        self._theta = wp.zeros(C, dtype=wp.vec3d, device=dev)
        self._start = HostArray(C * self.block * n, wp.vec3d, dev)
        self._active = HostArray(C, int, dev)
        self._active.write(np.ones(C, dtype=np.int32))
        self.running = np.ones(C, bool)  # the states still iterating (a converged one stops: ``stop``)
        self.state_steps = np.zeros(C, int)  # the block steps each state has taken
        self.done = 0  # the steps of the states still running
        self.products = 0
        self.converged_at = None  # the step at which the last iteration stopped converged (a warm hint)
        self.lease = op.model.lease  # the model's lease the hint was learnt in
        self._parts = None  # the running states' last decomposition: (key, (theta, Y, res))
        self._stopped = {}  # a stopped state's (theta, Y, res) from its last check
        # One launch recorded and replayed (its structs are not packed again): steps j0 .. j1 - 1.
        self._launch = record(_block_steps_kernel, self.C, [op.model.arrays, op._rod_of.array, op._work, op._lin,
                                                            self._scale.array, self._basis.array, self._H.array,
                                                            self._vin, self._vout, self._turn, self._theta,
                                                            self._start.array, self._active.array, 0, 0, self.kb,
                                                            self.block], dev)
        self._steps_set = (0, 0)  # the launch's j0 and j1

    def set_scale(self, scale) -> None:
        self._scale.write(np.asarray(scale, dtype=float).reshape(self.C, self.n, 3))
        self.products = 0

    def start(self, block: np.ndarray) -> None:
        """The first block ``(C, block, m)`` (extra vectors are dropped): the first launch
        orthonormalises it and clears ``H``. Every state runs."""
        C, m, b = self.C, 3 * self.n, self.block
        self._start.write(np.asarray(block, dtype=float).reshape(C, -1, m)[:, :b])
        if not self.running.all():
            self.running[:] = True
            self._active.write(np.ones(C, dtype=np.int32))
        self.state_steps[:] = 0
        self.done = 0
        self._parts = None
        self._stopped = {}

    def stop(self, states) -> None:
        """Leave these states (of those running) where they are, their Ritz pairs those of the last
        check: later steps skip them."""
        states = np.asarray(states)
        if not np.all(self.running[states]):
            raise ValueError("stop takes states that are running")
        _, (theta, Y, res) = self._parts
        run = np.nonzero(self.running)[0]
        for c in states:
            i = int(np.searchsorted(run, c))
            self._stopped[int(c)] = (theta[i], Y[i], res[i])
        self.running[states] = False
        self._active.write(self.running.astype(np.int32))

    def advance(self, to: int) -> None:
        """Run block steps ``done .. to - 1`` of the states still running."""
        to = min(int(to), self.steps)
        if to <= self.done:
            return
        if self._steps_set != (self.done, to):  # setting a parameter costs tens of microseconds
            self._launch.set_param_at_index(J0, self.done)
            self._launch.set_param_at_index(J0 + 1, to)
            self._steps_set = (self.done, to)
        self._launch.launch()
        self.products += int(np.count_nonzero(self.running)) * self.block * (to - self.done)
        self.state_steps[self.running] = to
        self.done = to

    def _decomposed(self, symmetric, count):
        """``(theta (C, k), Y, res (C, k))`` of each state's blocks so far (``krylov._ritz``): the
        running states' kept until the next step, a stopped state's from its last check. ``Y`` is
        ``(C, d, k)`` while every state runs, else a list of each state's."""
        sym = np.asarray(symmetric, bool)
        if sym.shape != (self.C,):
            sym = np.full(self.C, bool(sym))
        all_running = not self._stopped
        key = (self.done, sym.tobytes(), count, self.running.tobytes())
        if self._parts is None or self._parts[0] != key:
            H = self._H.read().reshape(self.C, self.kb, self.kb - self.block)
            if not all_running:
                H, sym = H[self.running], sym[self.running]
            self._parts = (key, _ritz(H, self.done, self.block, sym, min(count, self.done * self.block)))
        theta, Y, res = self._parts[1]
        if all_running:
            return theta, Y, res
        run = np.nonzero(self.running)[0]
        all_theta = np.empty((self.C, theta.shape[1]), dtype=complex)
        all_res = np.empty((self.C, theta.shape[1]))
        all_Y = [None] * self.C
        all_theta[run], all_res[run] = theta, res
        for i, c in enumerate(run):
            all_Y[c] = Y[i]
        for c, (t, y, r) in self._stopped.items():
            all_theta[c], all_Y[c], all_res[c] = t, y, r
        return all_theta, all_Y, all_res

    def ritz_values(self, symmetric, count: int):
        """Ritz values and residuals of the blocks done so far (the projected matrix alone)."""
        vals, _, res = self._decomposed(symmetric, count)
        return vals, res

    def spectrum(self, symmetric, count: int) -> Spectrum:
        """Ritz values, vectors and residuals of the blocks done so far (``krylov.Spectrum``); the
        small eigenproblems of the last check are reused where no step was taken since."""
        vals, Y, res = self._decomposed(symmetric, count)
        basis = self._basis.view().reshape(self.C, self.kb, 3 * self.n)
        if not self._stopped:
            vecs = np.swapaxes(Y.real, 1, 2) @ basis[:, :self.done * self.block]  # the basis is real
        else:
            vecs = np.empty((self.C, vals.shape[1], 3 * self.n))
            for k in sorted(set(self.state_steps.tolist())):  # np.unique's first call imports numpy.ma: 18 ms
                group = np.nonzero(self.state_steps == k)[0]
                Yg = np.stack([Y[c].real for c in group])
                vecs[group] = np.swapaxes(Yg, 1, 2) @ basis[group, :k * self.block]
        return Spectrum(vals, vecs, res, self.done, self.products, self.state_steps.copy())


def low_spectrum_kernel(op, scale, symmetric, *, steps: int, count: int, start, rtol: float, watch: float,
                        tol: float = 1e-10, first: int = 4, every: int = 2, block: int = BLOCK) -> Spectrum:
    """The eigenvalues of smallest real part of ``S K S`` (``op`` the stiffness ``K``, ``scale`` = ``S``
    per DOF, ``(C, N, 3)``), by ``block``-vector block Arnoldi from ``start (C, block, m)``, at most
    ``steps`` blocks. It stops when the lowest Ritz value, and every one its residual leaves below
    ``watch``, has a residual below ``max(tol, rtol |theta|)``, checked every ``every`` steps from
    ``first``, or from where the last iteration on the same operator converged (one step earlier
    where that was its first check). The states of a batch advance together in one launch; one that
    has settled (with ``count`` Ritz values) stops there while the others go on."""
    kr = getattr(op, "_block_krylov", None)
    if kr is None or kr.steps != steps or kr.block != block:
        kr = op._block_krylov = BlockKrylov(op, scale, steps, block)
    else:
        kr.set_scale(scale)
    kr.start(start)
    # The first check: where the last iteration on these rods (a sweep's neighbour, a continuation's
    # previous point) says to, else at ``first``. Starting later only skips checks that would have
    # failed on a like problem; the stopping rule is the same. A check costs several block steps
    # (small dense eigenproblems through numpy), so the hint is the step that converged, one earlier
    # when the first check already did (so that it follows a problem that needs fewer steps).
    # (Within the model's lease only: a model lent to another solve starts without it.)
    if kr.lease != op.model.lease:
        kr.converged_at, kr.lease = None, op.model.lease
    first_check = step = min(max(first, kr.converged_at or first), steps)
    while True:
        kr.advance(step)
        vals, res = kr.ritz_values(symmetric, count)
        matter = vals.real - res < watch
        matter[:, 0] = True
        settled = np.all(~matter | (res <= np.maximum(tol, rtol * np.abs(vals))), axis=1)
        converged = bool(np.all(settled))
        if converged or step >= steps:
            kr.converged_at = (step - 1 if step == first_check else step) if converged else None
            return kr.spectrum(symmetric, count)
        # A state that has settled, with all ``count`` Ritz values it reports, stops here: the rest of
        # the batch goes on without it (the states of a sweep's batch need 6 to 14 steps).
        if step * block >= count and np.any(settled & kr.running):
            kr.stop(np.nonzero(settled & kr.running)[0])
        step = min(step + every, steps)
