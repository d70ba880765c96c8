"""Two-parameter continuation of a fold or a branch point (a minimally augmented system).

A fold of a branch in ``p1`` moves when a second parameter ``p2`` changes; so does a branch point.
Their locus in ``(p1, p2)`` is a curve: the self-weight critical load against the twist (the
paper's Fig. 2b as one curve), or the fold curves that bound where a plant has several
equilibria. The curve is followed by pseudo-arclength continuation of the minimally augmented
system (Govaerts 2000; BifurcationKit's fold and branch-point continuation):

    F(y, r1, r2) + mu psi = 0,     sigma(y, r1, r2) = 0,

with ``sigma`` from the bordered system ``[[A, b], [c^T, 0]] [v; sigma] = [0; 1]`` (``A`` the
scaled stiffness, ``b`` and ``c`` the last left and right null vectors): ``sigma = 0`` exactly
where ``A`` is singular, and its gradient is ``sigma_x = -w^T A_x v`` with ``w`` from the
transposed system. The derivative of ``w^T A(y) v`` in ``y`` is ``d/de [A(y + e v)^T w]`` (the
second derivatives of ``F`` are symmetric), a difference of two exact transposed products.

At a fold ``mu`` is not needed (``mu = 0`` is left out). A branch point of a symmetric branch
(the straight column losing its symmetry) is not a regular solution of ``F = 0, sigma = 0``: the
null vector ``phi`` is a direction of the Jacobian's kernel too. The unfolding ``mu psi``
(``psi`` the left null vector) with the phase condition ``phi . (y - y0) = 0`` makes it regular
(Werner and Spence 1984); ``mu`` is zero at every solution, to round-off, which the points report.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from dersim.branch.continuation import BranchEvent
from dersim.branch.params import UNITS, check_param, with_param
from dersim.branch.problem import P_STEP, BranchProblem
from dersim.measure import measure
from dersim.results import Status, jsonable
from dersim.rod.model import check_resolution
from dersim.scene import Scene
from dersim.solvers.krylov import gmres
from dersim.validate import check_finite, check_int, check_positive

__all__ = ["LocusPoint", "Locus", "locus"]

GMRES_TOL = 1e-10
GMRES_MAX = 150
MAX_NEWTON = 10
MAX_TURN_COS = 0.9063  # cos 25 deg: the tangent may turn by at most this much per step
DIFF_STEP = 1e-5  # relative step of the difference of transposed products (error ~1e-10)


@dataclass
class LocusPoint:
    index: int
    values: tuple  # (p1, p2)
    Mbar: float
    tip: np.ndarray
    mu: float  # the unfolding parameter (0 at a solution; branch points only)
    newton: int
    state: np.ndarray = field(repr=False, default=None)

    def row(self, params) -> dict:
        return {"index": self.index, params[0]: self.values[0], params[1]: self.values[1], "Mbar": self.Mbar,
                "tip_x": self.tip[0], "tip_y": self.tip[1], "tip_z": self.tip[2], "mu": self.mu,
                "newton": self.newton}


@dataclass
class Locus:
    """The curve of a fold (``kind = "fold"``) or a branch point (``"branch_point"``) in two parameters."""

    kind: str
    params: tuple
    n: int
    points: list
    reason: str
    completed: bool
    wall_time_s: float

    def to_dict(self) -> dict:
        return jsonable({"kind": self.kind, "params": list(self.params), "n": self.n, "reason": self.reason,
                         "completed": self.completed, "wall_time_s": self.wall_time_s,
                         "points": [{**p.row(self.params), "tip": p.tip} for p in self.points]})


class _LocusProblem:
    """The augmented system in ``X = (y, r1, r2[, mu])`` on one model moved in place."""

    def __init__(self, scene: Scene, params, n: int, kind: str, null_q, state_q):
        """``null_q``, ``state_q``: the event's null vector and state in strains ``(N, 3)``, scaled here
        with this problem's own metric."""
        self.params = params
        self.units = np.array([UNITS[p] for p in params])
        self.base = scene
        self.kind = kind
        self.inner = BranchProblem(scene, params[0], n)  # owns the model, the metric and the operator
        self.n = n
        self.m = 3 * n
        phi = np.asarray(null_q, dtype=float).reshape(-1) * self.inner.sqrt_d
        self.phi = phi / np.linalg.norm(phi)
        self.psi = self.phi.copy()  # the left null vector: the same for a symmetric stiffness
        self.b = self.psi.copy()  # border: left null vector
        self.c = self.phi.copy()  # border: right null vector
        self.y0 = np.asarray(state_q, dtype=float).reshape(-1) * self.inner.sqrt_d
        self.unfold = kind == "branch_point"

    def scene_at(self, r):
        p = r * self.units
        return with_param(with_param(self.base, self.params[0], p[0]), self.params[1], p[1])

    def _set(self, r):
        pb = self.inner
        key = tuple(r)
        if getattr(self, "_at", None) != key:
            pb.model.set_scene(0, self.scene_at(r))
            pb.p = float(r[0] * self.units[0])
            self._at = key

    def _op(self, y, r):
        self._set(r)
        pb = self.inner
        q = (y / pb.sqrt_d).reshape(self.n, 3)
        from dersim.solvers.stiffness import Stiffness

        if pb._op is None:
            pb._op = Stiffness(pb.model, q[None])
        else:
            pb._op.update(q[None])
        return pb._op

    def _A(self, op):
        s = self.inner.sqrt_d
        return (lambda V: op.matvec(np.atleast_2d(V) / s, np.zeros(np.atleast_2d(V).shape[0], dtype=int)) / s,
                lambda V: op.rmatvec(np.atleast_2d(V) / s, np.zeros(np.atleast_2d(V).shape[0], dtype=int)) / s)

    def _F(self, y, r):
        op = self._op(y, r)
        return op.G.reshape(-1) / self.inner.sqrt_d, float(op.residual[0])

    def _sigma(self, A, AT):
        """``(sigma, v, w)`` from the bordered systems (and their transposes)."""
        m = self.m

        def bordered(apply, border_col, border_row):
            def op(V, idx=None):
                V = np.atleast_2d(V)
                out = np.empty_like(V)
                out[:, :m] = apply(V[:, :m]) + np.outer(V[:, m], border_col)
                out[:, m] = V[:, :m] @ border_row
                return out
            return op

        rhs = np.zeros((1, m + 1))
        rhs[0, m] = 1.0
        sv = gmres(bordered(A, self.b, self.c), rhs, tol=GMRES_TOL, maxiter=GMRES_MAX).x[0]
        sw = gmres(bordered(AT, self.c, self.b), rhs, tol=GMRES_TOL, maxiter=GMRES_MAX).x[0]
        return float(sv[m]), sv[:m], sw[:m]

    def evaluate(self, X):
        """``H(X)`` (the ``F + mu psi`` rows, ``sigma``, and the phase row for a branch point), the rod's
        residual, and what the Jacobian needs."""
        m = self.m
        y, r = X[:m], X[m:m + 2]
        mu = X[m + 2] if self.unfold else 0.0
        op = self._op(y, r)
        F = op.G.reshape(-1) / self.inner.sqrt_d
        A, AT = self._A(op)
        sigma, v, w = self._sigma(A, AT)
        H = [F + mu * self.psi, [sigma]]
        if self.unfold:
            H.append([self.phi @ (y - self.y0)])
        return np.concatenate(H), float(op.residual[0]), (y, r, mu, A, v, w, sigma)

    def jacobian(self, X, parts):
        """The Jacobian's action on vectors, built from exact products and differences of them."""
        m = self.m
        y, r, mu, A, v, w, sigma = parts
        # F's parameter derivatives (central differences: exact for loads and the twist)
        f_r = []
        for k in range(2):
            step = P_STEP * max(1.0, abs(r[k] * self.units[k])) / self.units[k]
            Fs = []
            for sgn in (1.0, -1.0):
                rr = r.copy()
                rr[k] += sgn * step
                Fs.append(self._F(y, rr)[0])
            f_r.append((Fs[0] - Fs[1]) / (2 * step))
        # sigma's gradient: sigma_y = -d/de [A(y + e v)^T w], sigma_r = -w^T dA/dr v
        e = DIFF_STEP / max(np.max(np.abs(v)), 1e-300) * max(1.0, np.max(np.abs(y)))
        grads = []
        for sgn in (1.0, -1.0):
            op = self._op(y + sgn * e * v, r)
            grads.append(self._A(op)[1](w)[0])
        sigma_y = -(grads[0] - grads[1]) / (2 * e)
        sigma_r = []
        for k in range(2):
            step = 1e-5 * max(1.0, abs(r[k] * self.units[k])) / self.units[k]
            vals = []
            for sgn in (1.0, -1.0):
                rr = r.copy()
                rr[k] += sgn * step
                op = self._op(y, rr)
                vals.append(float(w @ self._A(op)[0](v)[0]))
            sigma_r.append(-(vals[0] - vals[1]) / (2 * step))
        op = self._op(y, r)  # back to X
        A, _ = self._A(op)
        unfold = self.unfold
        psi, phi = self.psi, self.phi

        def apply(V):
            V = np.atleast_2d(V)
            out = np.zeros((V.shape[0], m + 1 + (1 if unfold else 0)))
            dy = V[:, :m]
            out[:, :m] = -A(dy) + np.outer(V[:, m], f_r[0]) + np.outer(V[:, m + 1], f_r[1])
            if unfold:
                out[:, :m] += np.outer(V[:, m + 2], psi)
            out[:, m] = dy @ sigma_y + V[:, m] * sigma_r[0] + V[:, m + 1] * sigma_r[1]
            if unfold:
                out[:, m + 1] = dy @ phi
            return out

        return apply, v, w

    def update_borders(self, v, w):
        self.c = v / np.linalg.norm(v)
        self.b = w / np.linalg.norm(w)


def _solve(apply, rhs, t):
    def op(V, idx=None):
        V = np.atleast_2d(V)
        return np.concatenate([apply(V), (V @ t)[:, None]], axis=1)
    return gmres(op, rhs[None], tol=GMRES_TOL, maxiter=GMRES_MAX)


def locus(event: BranchEvent, scene: Scene, param: str, param2: str, to2: float, *, n: int, ds: float = 0.05,
          ds_max: float = 0.5, max_points: int = 100, tol: float = 1e-9, on_point=None) -> Locus:
    """The curve in ``(param, param2)`` of the fold or branch point ``event`` (found on a branch of
    ``scene`` in ``param`` at ``n`` edges), followed until ``param2`` reaches ``to2``.

    A double branch point (an isotropic rod) is refused: its kernel needs a two-dimensional border.
    """
    t0 = time.perf_counter()
    check_param(param)
    check_param(param2)
    if param2 == param:
        raise ValueError(f"the locus needs a second parameter different from {param!r}")
    if event.multiplicity != 1:
        raise ValueError(f"{event.label} is a double branch point (an isotropic rod buckles in any plane); its "
                         f"locus needs a two-dimensional border, which is not supported: make the rod anisotropic")
    to2 = check_finite("to2", to2)
    check_int("max_points", max_points, 2)
    check_positive("ds", ds)
    from dersim.branch.params import get_param

    p1 = event.value
    p2 = get_param(scene, param2)
    if to2 == p2:
        raise ValueError(f"the range is empty: {param2} starts at {p2:g}, the value asked for")
    kind = event.type
    lp = _LocusProblem(with_param(scene, param, p1), (param, param2), n, kind, event.null_vector[0], event.state)
    y_event = lp.y0
    # The left null vector: from the transposed system where the stiffness is not symmetric.
    op = lp._op(y_event, np.array([p1 / lp.units[0], p2 / lp.units[1]]))
    if not bool(op.symmetric[0]):
        A, AT = lp._A(op)
        _, v, w = lp._sigma(A, AT)
        lp.update_borders(v, w)
        lp.psi = lp.b.copy()
    X = np.concatenate([y_event, [p1 / lp.units[0], p2 / lp.units[1]], [0.0] if lp.unfold else []])
    # tangent: the kernel of the Jacobian with the border pointing along +-param2 toward to2
    guide = np.zeros(X.size)
    guide[lp.m + 1] = 1.0 if to2 > p2 else -1.0
    points = []
    reason, completed = f"max_points = {max_points} reached", False

    X_anchor = [None]

    def corrected(Xp, t):
        Xc = Xp.copy()
        parts = None
        for it in range(MAX_NEWTON + 1):
            try:
                H, res, parts = lp.evaluate(Xc)
            except ValueError:  # a Newton step took the rod outside what it resolves
                return Xc, it, False, parts
            g = float(t @ (Xc - Xp))
            if res < tol and abs(H[lp.m]) < tol and abs(g) < 1e-12:
                return Xc, it, True, parts
            if it == MAX_NEWTON or not np.isfinite(res):
                return Xc, it, False, parts
            apply, _, _ = lp.jacobian(Xc, parts)
            sol = _solve(apply, -np.concatenate([H, [g]]), t)
            if np.linalg.norm(sol.x[0]) > 10.0 * max(np.linalg.norm(Xp - X_anchor[0]), 0.1):
                return Xc, it, False, parts  # a wild step: the predictor was too far
            Xc = Xc + sol.x[0]
        return Xc, MAX_NEWTON, False, parts

    def tangent(Xc, parts, t_prev):
        apply, v, w = lp.jacobian(Xc, parts)
        rhs = np.zeros(Xc.size)
        rhs[-1] = 1.0
        t = _solve(apply, rhs, t_prev).x[0]
        return t / np.linalg.norm(t), v, w

    X_anchor[0] = X
    X, it, ok, parts = corrected(X, np.eye(X.size)[lp.m + 1])  # pin param2 at its start value
    if not ok:
        raise RuntimeError(f"the {kind} could not be converged as a point of its locus at {param2} = {p2:g}")
    t, v, w = tangent(X, parts, guide)
    if t @ guide < 0:
        t = -t

    def record(Xc, newton):
        y, r = Xc[:lp.m], Xc[lp.m:lp.m + 2] * lp.units
        q = (y / lp.inner.sqrt_d).reshape(n, 3)
        res = measure(lp.inner.model, q[None], method="dr", status=[Status.CONVERGED], reason=[""], iterations=[0],
                      tol=tol)[0]
        pt = LocusPoint(index=len(points), values=(float(r[0]), float(r[1])), Mbar=res.root_bending_moment,
                        tip=res.tip.copy(), mu=float(Xc[lp.m + 2]) if lp.unfold else 0.0, newton=newton, state=q)
        points.append(pt)
        if on_point is not None:
            on_point(pt)

    record(X, it)
    h = ds
    while len(points) < max_points:
        X_anchor[0] = X
        Xn, it, ok, parts = corrected(X + h * t, t)
        if not ok:
            h *= 0.5
            if h < 1e-6:
                reason = f"the corrector failed near {param2} = {X[lp.m + 1] * lp.units[1]:.8g}"
                break
            continue
        tn, v, w = tangent(Xn, parts, t)
        if float(tn @ t) < MAX_TURN_COS:  # a sharp turn: the step jumped across the curve or past a cusp
            h *= 0.5
            if h < 1e-6:
                reason = f"the locus turns too sharply near {param2} = {X[lp.m + 1] * lp.units[1]:.8g} (a cusp?)"
                break
            continue
        lp.update_borders(v, w)
        p_old, p_new = X[lp.m + 1] * lp.units[1], Xn[lp.m + 1] * lp.units[1]
        if (p_new - to2) * (p_old - to2) <= 0 and p_new != p_old:
            pin = np.eye(X.size)[lp.m + 1]
            wgt = (to2 - p_old) / (p_new - p_old)
            Xe = X + wgt * (Xn - X)
            Xe[lp.m + 1] = to2 / lp.units[1]
            Xe, it, ok, parts = corrected(Xe, pin)
            if ok:
                record(Xe, it)
                reason, completed = f"reached {param2} = {to2:g}", True
                break
        try:
            check_resolution(lp.scene_at(Xn[lp.m:lp.m + 2]), n)
        except ValueError as exc:
            reason = f"stopped: the next point is outside what the rod resolves ({exc})"
            break
        record(Xn, it)
        X, t = Xn, tn
        start = np.array([points[0].values[0] / lp.units[0], points[0].values[1] / lp.units[1]])
        if len(points) > 10 and np.linalg.norm(X[lp.m:lp.m + 2] - start) < 0.5 * h:
            reason, completed = "the locus closed on itself (a closed curve)", True
            break
        h = min(h * 1.5, ds_max) if it <= 3 else (h * 0.5 if it >= 7 else h)
    return Locus(kind=kind, params=(param, param2), n=n, points=points, reason=reason, completed=completed,
                 wall_time_s=time.perf_counter() - t0)
