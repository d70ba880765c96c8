"""A static Newton solve of the same discrete rod: the yardstick for the relaxation.

The unknowns are ``q = (x_1, theta_0, x_2, theta_1, ..., x_N, theta_{N-1})``, the forces ``F(q)``
those of the relaxation's Warp kernels (``elastic/forces.py``), and each step solves::

    (K + mu D) dq = F(q),      K = -dF/dq,      D = diag(sum_l |K_kl|)

with ``mu = 0`` (Newton) unless a step fails, when a Levenberg-Marquardt shift ``mu D`` (``D``
the same Gershgorin masses the relaxation uses) damps it. A backtracking line search on the
root-mean-square of the normalised residual accepts the step; the loads are ramped (full load
first, halving the increment on failure) so that every stage starts near its solution.

``K`` is the finite-difference Jacobian of the force kernels, built by colouring: the forces on a
node depend on DOFs at most two nodes away, so DOFs five nodes apart are perturbed together and
40 force evaluations (central differences) give the whole band (half-width 11). The perturbed copies of every rod in a
batch go through one launch.

The correction ``dq`` is not added to the nodes. It is turned into changes of the rod's own
coordinates, the vertex strains ``kx, ky, twist`` and the edge lengths (``_strain_step``), and the
trial state is rebuilt from those by integrating from the clamp (``rod.build_from_strains``).
Both agree to first order, so Newton converges as fast near the solution, but farther away a thin
ribbon's stiff curvature changes only as the step says: moving the nodes straight along ``dq``
gives it a second-order error (twist change times soft curvature) that ``(EI)_x = 1/lambda``
magnifies. Measured on the flexible ribbon (lambda = 0.0022) at tau0 = 510 deg, N = 64: from the
equilibrium of its neighbour 15 deg away in psi0, Newton on the nodes stalled at a residual of
0.4 after 100 steps; in strains it converges in 4.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp
from scipy.linalg import solve_banded

from dersim.elastic.forces import eval_forces_kernel
from dersim.params import check_finite
from dersim.postprocess import cross_rows as _cross
from dersim.postprocess import make_result, vertex_curvatures
from dersim.results import Result
from dersim.rod import (STRETCH_FACTOR, RodCoeffs, RodStateHost, build_from_strains, law_tables, rod_coeffs,
                        state_arrays, straight_state, vertex_lengths)

UNIT_REACH = 2  # the forces on a unit (node u+1, edge u) depend on units at most this far away
COLOURS = 2 * UNIT_REACH + 1  # units this far apart share a colour
DOF = 4  # x, y, z of node u+1 and the angle of edge u
BAND = DOF * UNIT_REACH + DOF - 1  # half-bandwidth of K
MAX_EDGE_TURN = 0.5  # largest change of an edge vector per step, in edge lengths
LINE_SEARCH = (1.0, 0.5, 0.25, 0.125, 0.0625)
STAGE_ITER = 30  # Newton steps allowed per load stage before its increment is halved
STAGE_TOL = 1e-3  # residual that ends an intermediate load stage
MIN_INCREMENT = 1.0 / 1024
# A Newton correction below this fraction of an edge length (and of a radian) means the state is
# exact to round-off; the residual then sits at the float64 floor of the force sums, which grows
# like eps (EI)_x N^4 (about 4e-6 of the load per node for a lambda = 0.0022 ribbon at N = 100).
STEP_TOL = 1e-11
# Where no step length lowers the residual any more, a full correction below this (in edge
# lengths) is taken as the round-off floor rather than a failure.
FLOOR_STEP = 1e-8


class _Forces:
    """Forces of any subset of a batch's rods, ``copies`` states per rod, in one launch."""

    def __init__(self, scenes, n, device, stretch_factor):
        self.n = n
        self.device = wp.get_device(device)
        self.coeffs = np.array([rod_coeffs(sc, n, stretch_factor=stretch_factor) for sc in scenes], dtype=object)
        self.table_cd, self.table_cl = law_tables(scenes, self.device)
        self._cache = {}

    def __call__(self, idx, X, T, ref1, tang, mref, factor):
        """Forces ``(len(idx), copies, N, 4)`` at states ``X (len(idx), copies, N+1, 3)``, ``T``...

        Every copy of rod ``b`` carries ``ref1[b], tang[b], mref[b]`` to its own centreline.
        Returns the forces and the frames of copy 0 (carried to its centreline).
        """
        n = self.n
        m, c = X.shape[0], X.shape[1]
        rep = lambda a: np.repeat(a[:, None], c, axis=1)  # noqa: E731
        key = (tuple(idx), c)
        if key not in self._cache:
            # Device arrays for this subset and copy count, reused while the subset repeats (every
            # Newton step of a batch whose rods are all still running).
            if len(self._cache) > 8:
                self._cache.clear()
            state = state_arrays(X, T, rep(ref1), rep(tang), rep(mref), self.device)
            coeffs = wp.array([self.coeffs[b] for b in idx for _ in range(c)], dtype=RodCoeffs, device=self.device)
            lf = wp.zeros(m * c, dtype=wp.float64, device=self.device)
            energy = wp.zeros(m * c, dtype=wp.float64, device=self.device)
            # A recorded launch, replayed on the same arrays refilled in place: it skips wp.launch's
            # argument packing. Measured, within noise of the plain launch (a 65-point sweep chunk
            # of the flexible ribbon at N = 128: 0.97 s against 0.99 s); the host copies around it
            # cost more.
            cmd = wp.launch(eval_forces_kernel, dim=m * c, device=self.device, record_cmd=True,
                            inputs=[n, coeffs, state, lf, self.table_cd, self.table_cl, 1, 1, energy])
            self._cache[key] = (state, lf, cmd)
        state, lf, cmd = self._cache[key]
        state.x.assign(np.ascontiguousarray(X).reshape(-1, 3))
        state.theta.assign(np.ascontiguousarray(T).reshape(-1))
        state.ref1.assign(np.ascontiguousarray(rep(ref1)).reshape(-1, 3))
        state.tang.assign(np.ascontiguousarray(rep(tang)).reshape(-1, 3))
        state.mref.assign(np.ascontiguousarray(rep(mref)).reshape(-1))
        lf.assign(np.repeat(np.asarray(factor, dtype=float), c))
        cmd.launch()
        f = state.f.numpy().reshape(m, c, n + 1, 3)
        q = state.q.numpy().reshape(m, c, n)
        F = np.concatenate([f[:, :, 1:, :], q[:, :, :, None]], axis=3)
        frames = (state.ref1.numpy().reshape(m, c, n, 3)[:, 0], state.tang.numpy().reshape(m, c, n, 3)[:, 0],
                  state.mref.numpy().reshape(m, c, n)[:, 0])
        return F, frames


def _colour_perturb(x, theta, eps_x, eps_t):
    """Copies ``(B, 1 + 2 * 20, ...)``: the state, then each colour's + and - perturbation."""
    b, n = theta.shape
    X = np.repeat(x[:, None], 1 + 2 * COLOURS * DOF, axis=1)
    T = np.repeat(theta[:, None], 1 + 2 * COLOURS * DOF, axis=1)
    units = np.arange(n)
    for colour in range(COLOURS):
        sel = units[units % COLOURS == colour]
        for k in range(DOF):
            for side, sign in ((0, 1.0), (1, -1.0)):
                idx = 1 + 2 * (colour * DOF + k) + side
                if k < 3:
                    X[:, idx, sel + 1, k] += sign * eps_x
                else:
                    T[:, idx, sel] += sign * eps_t
    return X, T


_BAND_INDEX: dict[int, tuple[np.ndarray, ...]] = {}


def _band_index(n):
    """Where each coloured difference lands in the band: (target flat index, copy, unit, row)."""
    if n not in _BAND_INDEX:
        targets, copies, units_src, rows_src = [], [], [], []
        units = np.arange(n)
        width = DOF * n
        for colour in range(COLOURS):
            cols = units[units % COLOURS == colour]
            for k in range(DOF):
                for off in range(-UNIT_REACH, UNIT_REACH + 1):
                    rows = cols + off
                    ok = (rows >= 0) & (rows < n)
                    for r in range(DOF):
                        band_row = BAND + DOF * off + r - k
                        targets.append(band_row * width + DOF * cols[ok] + k)
                        copies.append(np.full(ok.sum(), colour * DOF + k))
                        units_src.append(rows[ok])
                        rows_src.append(np.full(ok.sum(), r))
        _BAND_INDEX[n] = tuple(np.concatenate(a) for a in (targets, copies, units_src, rows_src))
    return _BAND_INDEX[n]


def _band(dF, eps_x, eps_t, n):
    """``K = -dF/dq`` of one rod in ``scipy.linalg.solve_banded`` storage.

    ``dF`` holds the + and - perturbations of each colour, shape (40, N, 4).
    """
    # Central differences: the stiff stretching and stiff-axis entries are ~1e7 times the
    # softest eigenvalue of K, so a forward difference's O(eps) error would rival it.
    eps = np.where(np.arange(COLOURS * DOF) % DOF < 3, eps_x, eps_t)
    d = (dF[0::2] - dF[1::2]) / (2.0 * eps)[:, None, None]
    target, copy, unit, row = _band_index(n)
    ab = np.zeros((2 * BAND + 1) * DOF * n)
    ab[target] = -d[copy, unit, row]
    return ab.reshape(2 * BAND + 1, DOF * n)


def _residual(F, norm):
    """Largest normalised imbalance (the stopping residual) and its RMS (the line-search merit)."""
    n = F.shape[0]
    w = np.ones(n)
    w[-1] = 0.5
    fx = np.linalg.norm(F[:, :3], axis=1) / (w * norm)
    ft = np.abs(F[:, 3]) / norm
    return float(max(fx.max(), ft.max())), float(np.sqrt(np.mean(fx**2) + np.mean(ft**2)))


def _apply(x, theta, dq, alpha, h):
    """The state moved by ``alpha dq``, edge lengths kept to first order."""
    dx = np.vstack([np.zeros(3), dq[:, :3]])
    e_old = np.diff(x, axis=0)
    de = alpha * np.diff(dx, axis=0)
    length_old = np.linalg.norm(e_old, axis=1)
    t_old = e_old / length_old[:, None]
    e_new = e_old + de
    e_new *= ((length_old + np.einsum("ij,ij->i", t_old, de)) / np.linalg.norm(e_new, axis=1))[:, None]
    x_new = np.vstack([x[:1], x[:1] + np.cumsum(e_new, axis=0)])
    return x_new, theta + alpha * dq[:, 3]


def _rodrigues(v, w):
    """Each row of ``v`` turned by its rotation vector ``w`` (angle ``|w|`` about ``w / |w|``)."""
    angle = np.linalg.norm(w, axis=1)
    safe = np.where(angle > 0.0, angle, 1.0)
    k = w / safe[:, None]
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return v * c + _cross(k, v) * s + k * np.einsum("ij,ij->i", k, v)[:, None] * (1.0 - c)


def _transport(v, t1, t2):
    """Parallel transport of each row of ``v`` from unit ``t1`` to unit ``t2`` (``frames.py``)."""
    b = _cross(t1, t2)
    c = np.einsum("ij,ij->i", t1, t2)
    return v * c[:, None] + _cross(b, v) + b * (np.einsum("ij,ij->i", b, v) / (1.0 + c))[:, None]


def _material(x, theta, ref1, tang):
    """Unit tangents and material directors ``d1`` of each edge, as the kernels read the state."""
    e = np.diff(x, axis=0)
    t = e / np.linalg.norm(e, axis=1)[:, None]
    a1 = _transport(ref1, tang, t)
    return t, np.cos(theta)[:, None] * a1 + np.sin(theta)[:, None] * _cross(t, a1)


def _frame_strains(t, d1, clamp, m_near=None):
    """Vertex strains from the tangents and directors alone (no reference frames): ``(3, N)``.

    Rows ``kx``, ``ky`` (per unit length, ``postprocess.vertex_curvatures``) and the twist angle
    ``m`` at each vertex: the angle from the previous edge's director, carried along by parallel
    transport, to this edge's (on the branch nearest ``m_near``, else the principal one: a twist
    of less than half a turn per edge).
    """
    a = np.vstack([clamp[2], t[:-1]])
    d1_prev = np.vstack([clamp[0], d1[:-1]])
    carried = _transport(d1_prev, a, t)
    m = np.arctan2(np.einsum("ij,ij->i", _cross(carried, d1), t), np.einsum("ij,ij->i", carried, d1))
    if m_near is not None:
        m += 2.0 * np.pi * np.round((m_near - m) / (2.0 * np.pi))
    return np.stack([*vertex_curvatures(t, d1, clamp, m), m])


def _strain_step(x, theta, ref1, tang, dq, clamp):
    """The Newton correction ``dq`` as changes of the vertex strains and edge lengths.

    Returns ``(S, dS, length, dlength)``: the strains ``kx, ky, twist`` ``(3, N)`` of the state and
    their first-order change along ``dq`` (central differences of exact rotations of each edge's
    frame by ``w_j = t_j x de_j / |e_j| + dtheta_j t_j``), the edge lengths and their change.

    The step is then taken in these coordinates (``rod.build_from_strains``), not by moving the
    nodes along ``dq``. Both agree to first order, so Newton's convergence is kept, but the
    stiff-axis curvature of a thin ribbon is one of the coordinates: it changes exactly as
    predicted. Moved along ``dq`` instead, it picks up a second-order term (twist times soft
    curvature) times ``(EI)_x = 1/lambda``. Measured on the flexible ribbon at tau0 = 510 deg,
    N = 64, starting from its neighbour 2.5 deg away in psi0: the second-order part of the
    residual along the full step was 1.9 (normalised) moving the nodes, 30 times the residual
    it was meant to remove, and 0.005 in strains.
    """
    e = np.diff(x, axis=0)
    length = np.linalg.norm(e, axis=1)
    t, d1 = _material(x, theta, ref1, tang)
    de = np.diff(np.vstack([np.zeros(3), dq[:, :3]]), axis=0)
    w = _cross(t, de) / length[:, None] + dq[:, 3][:, None] * t
    S = _frame_strains(t, d1, clamp)
    # Central differences over a turn of at most 1e-5 rad, whatever the size of the step: a step
    # near convergence is tiny and a fixed fraction of it would difference round-off.
    eps = 1e-5 / max(np.max(np.linalg.norm(w, axis=1)), 1e-300)
    plus, minus = (_frame_strains(_rodrigues(t, a * w), _rodrigues(d1, a * w), clamp, S[2]) for a in (eps, -eps))
    l = vertex_lengths(len(theta))
    S[2] /= l
    dS = (plus - minus) / (2.0 * eps)
    dS[2] /= l
    return S, dS, length, np.einsum("ij,ij->i", t, de)


def solve_newton(scenes, n, *, tol=1e-8, max_iter=400, initial=None, device=None,
                 stretch_factor=STRETCH_FACTOR, progress=None, max_turn=MAX_EDGE_TURN) -> list[Result]:
    """Static equilibria of the discrete rods of ``scenes`` by damped Newton with load ramping.

    Parameters
    ----------
    scenes : sequence of Scene
    n : int
        Edges per rod.
    tol : float
        Stop when the largest normalised force or moment imbalance (the relaxation's residual)
        falls below this.
    max_iter : int
        Cap on Newton steps per rod, over all load stages.
    initial : sequence of (RodStateHost or Result or None), optional
        Starting states (a neighbour's equilibrium in a sweep).
    max_turn : float
        Largest change of an edge vector per step, in edge lengths (a trust region): small when
        the start is known to be close, so that round-off in the forces of a fine, stiff rod
        cannot walk the iteration away to another state.

    Returns
    -------
    list of Result (``method = "newton"``).
    """
    tol = check_finite("tol", tol)
    if not 0.0 < tol < 1.0:
        raise ValueError(f"tol must be in (0, 1), got {tol!r}")
    if int(n) < 2:
        raise ValueError(f"n must be >= 2 edges, got {n}")
    scenes = list(scenes)
    B = len(scenes)
    t0 = time.perf_counter()
    h = 1.0 / n
    eps_x, eps_t = 1e-5 * h, 1e-5
    forces = _Forces(scenes, n, device, stretch_factor)
    hosts = [None] * B
    if initial is not None:
        hosts = [st.extra["dr_state"] if isinstance(st, Result) else st for st in initial]
    hosts = [st.copy() if st is not None else straight_state(sc, n) for sc, st in zip(scenes, hosts)]
    x = np.stack([st.x for st in hosts])
    theta = np.stack([st.theta for st in hosts])
    ref1 = np.stack([st.ref1 for st in hosts])
    tang = np.stack([st.tang for st in hosts])
    mref = np.stack([st.mref for st in hosts])
    norm = np.array([sc.load_scale() * h for sc in scenes])
    clamps = np.stack([sc.clamp_frame() for sc in scenes])

    factor = np.ones(B)  # load factor being solved for
    done_factor = np.zeros(B)  # last load factor reached
    increment = np.ones(B)
    stage_start = [None] * B
    bands = {}  # K = -dF/dq at each rod's current state, where the last evaluation gave it
    stage_iter = np.zeros(B, dtype=int)
    iters = np.zeros(B, dtype=int)
    mu = np.zeros(B)
    newton_size = np.full(B, np.inf)  # size of the last undamped Newton correction, in edge lengths
    res = np.full(B, np.inf)
    merit = np.full(B, np.inf)
    status = np.zeros(B, dtype=int)  # 0 running, 1 converged, 2 failed
    reason = [""] * B
    for b in range(B):
        stage_start[b] = tuple(a[b].copy() for a in (x, theta, ref1, tang, mref))

    def evaluate(idx, X, T):
        F, (r1, tg, mr) = forces(idx, X, T, ref1[idx], tang[idx], mref[idx], factor[idx])
        return F, r1, tg, mr

    while True:
        active = np.nonzero(status == 0)[0]
        if progress is not None:
            progress(B - len(active), B)
        if len(active) == 0:
            break
        X, T = _colour_perturb(x[active], theta[active], eps_x, eps_t)
        F, r1, tg, mr = evaluate(active, X, T)
        ref1[active], tang[active], mref[active] = r1, tg, mr
        F0 = F[:, 0]
        dF = F[:, 1:] - F[:, :1]
        steps = {}
        for k, b in enumerate(active):
            res[b], merit[b] = _residual(F0[k], norm[b])
            if not np.isfinite(merit[b]):
                status[b], reason[b] = 2, "non-finite state (diverged)"
                continue
            stage_tol = tol if factor[b] >= 1.0 else max(tol, STAGE_TOL)
            if res[b] < stage_tol:
                if factor[b] >= 1.0:
                    status[b], reason[b] = 1, "residual below tolerance"
                    bands[b] = _band(dF[k], eps_x, eps_t, n)  # K at the equilibrium, for the stability check
                    continue
                # Stage done: ramp further, faster.
                done_factor[b] = factor[b]
                increment[b] = min(2.0 * increment[b], 1.0)
                factor[b] = min(1.0, done_factor[b] + increment[b])
                stage_start[b] = tuple(a[b].copy() for a in (x, theta, ref1, tang, mref))
                stage_iter[b] = 0
                mu[b] = 0.0
                continue  # its Jacobian is re-evaluated at the new load next round
            if iters[b] >= max_iter:
                status[b], reason[b] = 2, f"iteration cap reached before the residual fell below tolerance (max_iter = {max_iter})"
                continue
            if stage_iter[b] >= STAGE_ITER:
                # This load increment is too large for Newton: go back and take half of it.
                increment[b] *= 0.5
                if increment[b] < MIN_INCREMENT:
                    status[b], reason[b] = 2, (f"load continuation stalled at {done_factor[b]:.4f} of the load "
                                               f"(increment below {MIN_INCREMENT:g})")
                    continue
                x[b], theta[b], ref1[b], tang[b], mref[b] = (a.copy() for a in stage_start[b])
                factor[b] = min(1.0, done_factor[b] + increment[b])
                stage_iter[b] = 0
                mu[b] = 0.0
                continue
            ab = _band(dF[k], eps_x, eps_t, n)
            bands[b] = ab  # K at the current state, until a step moves it
            try:
                dq = solve_banded((BAND, BAND), ab, F0[k].reshape(-1), check_finite=False).reshape(n, DOF)
            except (np.linalg.LinAlgError, ValueError):
                dq = None
            if dq is not None:
                newton_size[b] = max(np.max(np.abs(dq[:, :3])) / h, np.max(np.abs(dq[:, 3])))
            if (dq is not None and factor[b] >= 1.0 and newton_size[b] < STEP_TOL):
                # The full Newton correction is below round-off: the state is exact, whatever the
                # residual (its float64 floor) says; a damped step would only hide this.
                status[b] = 1
                reason[b] = (f"Newton correction below {STEP_TOL:g} of an edge length: exact to round-off "
                             f"(the residual {res[b]:.1e} is the float64 floor of the force sums)")
                continue
            if mu[b] > 0.0:
                ab = ab.copy()  # the damped matrix; bands keeps K itself
                ab[BAND] += mu[b] * np.abs(ab).sum(axis=0)
                try:
                    dq = solve_banded((BAND, BAND), ab, F0[k].reshape(-1), check_finite=False).reshape(n, DOF)
                except (np.linalg.LinAlgError, ValueError):
                    dq = None
            if dq is None or not np.all(np.isfinite(dq)):
                mu[b] = max(10.0 * mu[b], 1e-4)
                stage_iter[b] += 1
                iters[b] += 1
                continue
            turn = np.max(np.linalg.norm(np.diff(np.vstack([np.zeros(3), dq[:, :3]]), axis=0), axis=1)) / h
            steps[b] = (_strain_step(x[b], theta[b], ref1[b], tang[b], dq, clamps[b]),
                        min(1.0, max_turn / turn) if turn > 0 else 1.0)
        # Backtracking line search, all rods' trial states in one launch per step length. Each
        # trial is rebuilt from the strains and edge lengths moved along the step (_strain_step).
        pending = list(steps)
        for alpha in LINE_SEARCH:
            if not pending:
                break
            idx = np.array(pending)
            a = np.array([alpha * steps[b][1] for b in pending])[:, None]
            S = np.stack([steps[b][0][0] + a[k] * steps[b][0][1] for k, b in enumerate(pending)])
            lengths = np.stack([steps[b][0][2] + a[k] * steps[b][0][3] for k, b in enumerate(pending)])
            tx, tt, tr, tg0 = build_from_strains(clamps[idx], S[:, 0], S[:, 1], S[:, 2], lengths,
                                                 device=forces.device)
            F, (r1, tg, mr) = forces(idx, tx[:, None], tt[:, None], tr, tg0, np.zeros_like(tt), factor[idx])
            still = []
            for k, b in enumerate(pending):
                _, m_new = _residual(F[k, 0], norm[b])
                if np.isfinite(m_new) and m_new < (1.0 - 1e-4 * alpha) * merit[b]:
                    x[b], theta[b] = tx[k], tt[k]
                    bands.pop(b, None)
                    ref1[b], tang[b], mref[b] = r1[k], tg[k], mr[k]
                    mu[b] = 0.0 if alpha == 1.0 else mu[b]
                else:
                    still.append(b)
            pending = still
        for b in steps:
            iters[b] += 1
            stage_iter[b] += 1
        for b in pending:
            if factor[b] >= 1.0 and newton_size[b] < FLOOR_STEP:
                # No step length lowers the residual and the full Newton correction is tiny: the
                # residual is at its round-off floor (which grows like eps (EI)_x N^4).
                status[b] = 1
                reason[b] = (f"residual at its float64 round-off floor ({res[b]:.1e}): no step lowers it and the "
                             f"Newton correction is {newton_size[b]:.1e} of an edge length")
                continue
            # No step length helped: damp the next step toward the gradient-like direction.
            mu[b] = max(10.0 * mu[b], 1e-4)
    wall = time.perf_counter() - t0
    out = []
    for b, scene in enumerate(scenes):
        st = RodStateHost(x[b].copy(), theta[b].copy(), ref1[b].copy(), tang[b].copy(), mref[b].copy())
        out.append(make_result(scene, st, method="newton", converged=status[b] == 1, reason=reason[b],
                               iterations=int(iters[b]), residual=float(res[b]), wall_time_s=wall / B,
                               extra={"dr_state": st, "tol": tol,
                                      **({"stiffness_band": bands[b]} if b in bands and status[b] == 1 else {})}))
    return out


__all__ = ["solve_newton"]


def stiffness_band(scenes, states, n, *, device=None, stretch_factor=STRETCH_FACTOR, load_factor=None):
    """``K = -dF/dq`` of each rod at its state, in ``solve_banded`` storage, shape (B, 23, 4N).

    ``states`` are ``RodStateHost``; their frames are first carried to their centrelines.
    """
    scenes = list(scenes)
    forces = _Forces(scenes, n, device, stretch_factor)
    h = 1.0 / n
    eps_x, eps_t = 1e-5 * h, 1e-5
    x = np.stack([st.x for st in states])
    theta = np.stack([st.theta for st in states])
    ref1 = np.stack([st.ref1 for st in states])
    tang = np.stack([st.tang for st in states])
    mref = np.stack([st.mref for st in states])
    idx = np.arange(len(scenes))
    factor = np.ones(len(scenes)) if load_factor is None else np.asarray(load_factor, dtype=float)
    _, (ref1, tang, mref) = forces(idx, x[:, None], theta[:, None], ref1, tang, mref, factor)
    X, T = _colour_perturb(x, theta, eps_x, eps_t)
    F, _ = forces(idx, X, T, ref1, tang, mref, factor)
    dF = F[:, 1:] - F[:, :1]
    return np.stack([_band(dF[b], eps_x, eps_t, n) for b in range(len(scenes))])


def band_to_sparse(ab, n):
    """The banded ``K`` as a scipy CSC matrix."""
    from scipy.sparse import diags

    size = DOF * n
    offsets = np.arange(BAND, -BAND - 1, -1)
    data = []
    for row, off in zip(ab, offsets):
        # Storage row r holds K[i, j] at column j with i = j + (BAND - r).
        data.append(row[max(0, off):size + min(0, off)] if off >= 0 else row[: size + off])
    return diags(data, offsets, shape=(size, size), format="csc")


def lowest_stiffness(result: Result, scene, *, device=None, k=3):
    """The eigenvalues of ``K`` nearest zero and the real eigenvector of the lowest one.

    The equilibrium is statically stable (to divergence) when every real eigenvalue of ``K`` is
    positive; a negative one is a direction in which the loads outgrow the stiffness, such as
    the bent shape of an upright rod past its buckling weight (physics.md section 8).
    """
    from scipy.sparse.linalg import eigs

    st = result.extra["dr_state"]
    n = st.n
    # Newton's last Jacobian was taken at this very state when it stopped there.
    ab = result.extra.get("stiffness_band")
    if ab is None:
        ab = stiffness_band([scene], [st], n, device=device)[0]
    K = band_to_sparse(ab, n)
    # Scale so that eigenvalues are comparable across N: K's entries grow like N^3.
    # A fixed start vector: ARPACK's random one would make the sign of the mode, and so the side an
    # unstable equilibrium is left to, differ from run to run.
    vals, vecs = eigs(K, k=min(k, DOF * n - 2), sigma=0.0, v0=np.ones(DOF * n))
    order = np.argsort(vals.real)
    vals, vecs = vals[order], vecs[:, order]
    return vals, np.real(vecs[:, 0]).reshape(n, DOF)
