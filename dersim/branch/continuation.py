"""Pseudo-arclength continuation of the discrete rod's equilibria, with folds and branch points.

The iterator follows a branch of ``F(y, r) = 0`` (``branch.problem``: scaled strains ``y`` and
parameter ``r``) by Keller's pseudo-arclength method: from a point ``x`` with unit tangent ``t``
it predicts ``x + ds t`` and corrects on the hyperplane ``t . (x' - x - ds t) = 0`` by Newton's
method on the bordered system

    [ A     -f_r ] [dy]   [ F  ]          A = -dF/dy = D^-1/2 K D^-1/2 (exact, O(N) per product)
    [ t_y^T  t_r ] [dr] = [ -g ],         f_r = dF/dr,  g = t . (x' - x - ds t)

solved by GMRES (``solvers.krylov``): the border keeps it regular at folds, where ``A`` is
singular, and ``A`` itself has a spectrum clustered at 1, so each solve takes about ten products
whatever ``N``. The new tangent solves the same matrix with right-hand side ``(0, 1)``, which
keeps its orientation. The step grows after easy corrections and shrinks after hard ones or a
sharp turn of the tangent.

Events between consecutive points (AUTO's labels in brackets):

* a fold [LP]: the tangent's parameter component changes sign;
* a branch point [BP]: the number of unstable modes changes (a real eigenvalue of the stiffness
  crosses zero) while the parameter goes on; ``multiplicity`` is the number crossing at once (2
  for an isotropic column, which buckles in any plane).

Each is located by bisection along the arclength until the parameter is pinned to
``locate_tol``, then refined by interpolation (of the tangent's parameter component at a fold,
where ``p`` is quadratic in the arclength; of the crossing eigenvalue at a branch point), and
reported with its null vector(s).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from dersim.branch.params import check_param, get_param
from dersim.branch.problem import BranchProblem
from dersim.measure import measure
from dersim.results import Status, jsonable
from dersim.rod.state import RodState
from dersim.scene import Scene
from dersim.solvers.dense import one_thread
from dersim.solvers.krylov import gmres, start_noise
from dersim.solvers.lanczos import low_spectrum_kernel
from dersim.solvers.stability import assess
from dersim.validate import TOL_MAX, check_finite, check_in, check_int, check_positive

__all__ = ["BranchPoint", "BranchEvent", "Branch", "continuation", "Continuer"]

MAX_NEWTON = 8  # corrector iterations before the step is halved
# The tightest residual tolerance of a branch's points: the residual has a float64 floor of about
# eps (N + 1) |M| (docs/solvers.md, "The residual's float64 floor"), and Newton cannot go below it.
BRANCH_TOL_MIN = 1e-12
GMRES_TOL = 1e-10
GMRES_MAX = 120
MAX_TURN_COS = math.cos(math.radians(25.0))  # the tangent may turn by at most this much per step
GROW, SHRINK = 1.5, 0.5
EASY, HARD = 3, 6  # corrector iterations at or below which the step grows, at or above which it shrinks
SPECTRUM_STEPS = 15
# An event whose nearest eigenvalue is farther than this from zero is not smooth (a corner).
CORNER_EIGENVALUE = 1e-3


@dataclass
class BranchPoint:
    """One equilibrium on a branch.

    ``value`` is the parameter; ``tangent_p`` the parameter component of the unit tangent (in the
    scaled metric; its sign flips at a fold); ``label`` is ``"LP"`` or ``"BP"`` for a located
    event, ``"EP"`` for the ends, ``""`` otherwise.
    """

    index: int
    value: float
    Mbar: float
    D: float
    tip: np.ndarray
    stable: bool | None
    unstable_modes: int
    neutral_modes: int
    lowest_eigenvalue: float
    stability_kind: str
    tangent_p: float
    ds: float
    newton: int
    residual: float
    state: np.ndarray = field(repr=False, default=None)
    label: str = ""
    branch: int = 0

    def row(self, param: str) -> dict:
        return {"branch": self.branch, "index": self.index, "label": self.label, param: self.value,
                "Mbar": self.Mbar, "D": self.D, "tip_x": self.tip[0], "tip_y": self.tip[1], "tip_z": self.tip[2],
                "stable": "" if self.stable is None else int(bool(self.stable)), "unstable_modes": self.unstable_modes,
                "neutral_modes": self.neutral_modes, "lowest_eigenvalue": self.lowest_eigenvalue,
                "stability_kind": self.stability_kind, "tangent_p": self.tangent_p, "ds": self.ds,
                "newton": self.newton, "residual": self.residual}

    def to_dict(self) -> dict:
        out = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "state"}
        out["tip"] = self.tip.tolist()
        return jsonable(out)


@dataclass
class BranchEvent:
    """A fold (``type = "fold"``, AUTO's LP) or a branch point (``"branch_point"``, BP).

    ``value`` is the parameter where it lies (to ``locate_tol``); ``null_vector`` the kernel of the
    stiffness there, ``(multiplicity, N, 3)`` in strains; ``unstable_before``/``after`` the unstable
    modes on either side; ``bracket`` the last parameter interval of the bisection.
    """

    type: str
    label: str
    value: float
    Mbar: float
    tip: np.ndarray
    multiplicity: int
    null_vector: np.ndarray
    unstable_before: int
    unstable_after: int
    bracket: tuple
    state: np.ndarray = field(repr=False, default=None)
    tangent: np.ndarray = field(repr=False, default=None)  # the branch's scaled tangent there
    x: np.ndarray = field(repr=False, default=None)  # the scaled state (y, r) there
    eigenvalue: float = 0.0  # the eigenvalue of the scaled stiffness nearest zero there
    smooth: bool = True  # False: a turn of the branch at a corner of the drag law, no eigenvalue at zero
    branch: int = 0
    index: int = 0  # the branch point after which it lies

    def to_dict(self) -> dict:
        return jsonable({"type": self.type, "label": self.label, "value": self.value, "Mbar": self.Mbar,
                         "tip": self.tip, "multiplicity": self.multiplicity,
                         "double": self.multiplicity == 2, "unstable_before": self.unstable_before,
                         "unstable_after": self.unstable_after, "bracket": list(self.bracket),
                         "branch": self.branch, "index": self.index, "eigenvalue": self.eigenvalue,
                         "smooth": self.smooth, "null_vector": self.null_vector})


@dataclass
class Branch:
    """A continued branch: its points, its events, and why it stopped."""

    param: str
    scene: Scene
    n: int
    points: list
    events: list
    reason: str
    completed: bool
    wall_time_s: float
    id: int = 0
    parent: str | None = None  # the event this branch was switched onto from

    @property
    def values(self) -> np.ndarray:
        return np.array([p.value for p in self.points])

    def to_dict(self) -> dict:
        return jsonable({"param": self.param, "n": self.n, "id": self.id, "parent": self.parent,
                         "completed": self.completed, "reason": self.reason, "wall_time_s": self.wall_time_s,
                         "scene": self.scene.to_dict(), "points": [p.to_dict() for p in self.points],
                         "events": [e.to_dict() for e in self.events]})


def _bordered(apply, f_r, t):
    """The bordered matrix ``[[A, -f_r], [t^T]]`` as ``apply`` for ``gmres``."""
    def op(V, idx=None):
        V = np.atleast_2d(V)
        out = np.empty_like(V)
        out[:, :-1] = apply(V[:, :-1]) - np.outer(V[:, -1], f_r)
        out[:, -1] = V @ t
        return out
    return op


class Continuer:
    """The continuation iterator on one ``BranchProblem`` (the points, the step, the events).

    ``continuation`` is the usual front door; a ``Continuer`` can be driven point by point.
    """

    def __init__(self, problem: BranchProblem, *, tol: float = 1e-9, locate_tol: float = 1e-8):
        self.problem = problem
        self.tol = tol
        self.locate_tol = locate_tol
        self.products = 0
        self._modes = None

    # --- linear algebra ----------------------------------------------------------------------
    def _solve(self, x, t, rhs_last, F=None):
        apply, F0, res, f_r = self.problem.jacobian_apply(x)
        F = F0 if F is None else F
        b = np.concatenate([F, [rhs_last]])
        sol = gmres(_bordered(apply, f_r, t), b[None], tol=GMRES_TOL, maxiter=GMRES_MAX)
        self.products += int(sol.iterations[0])
        return sol.x[0], res, f_r, apply

    def tangent(self, x, t_prev):
        """The unit tangent at ``x``, oriented along ``t_prev``."""
        apply, _, _, f_r = self.problem.jacobian_apply(x)
        b = np.zeros(x.size)
        b[-1] = 1.0
        sol = gmres(_bordered(apply, f_r, t_prev), b[None], tol=GMRES_TOL, maxiter=GMRES_MAX)
        self.products += int(sol.iterations[0])
        t = sol.x[0]
        return t / np.linalg.norm(t)

    def correct(self, x_pred, t, *, fix_r: float | None = None):
        """Newton on the branch from ``x_pred`` on the hyperplane through it normal to ``t`` (or at
        the parameter ``fix_r``): ``(x, iterations, converged, residual)``."""
        x = x_pred.copy()
        border = t if fix_r is None else np.eye(x.size)[-1]
        anchor = x_pred if fix_r is None else np.concatenate([x_pred[:-1], [fix_r]])
        if fix_r is not None:
            x[-1] = fix_r
        first = None
        for it in range(MAX_NEWTON + 1):
            g = float(border @ (x - anchor))
            delta, res, _, _ = self._solve(x, border, -g)
            if first is None:
                first = res
            if res < self.tol and abs(g) < 1e-12:
                return x, it, True, res
            if not np.isfinite(res) or res > 1e3 * max(first, self.tol) or it == MAX_NEWTON:
                return x, it, False, res
            x = x + delta
            turn = np.max(self.problem.lengths * np.linalg.norm((delta[:-1] / self.problem.sqrt_d).reshape(-1, 3),
                                                                axis=1))
            if turn > 0.5:  # a correction turning a vertex by half a radian has left the branch
                return x, it, False, res
        return x, MAX_NEWTON, False, res

    # --- what is recorded at a point --------------------------------------------------------
    def stability(self, x, *, expect: int | None = None):
        """The verdict at ``x``, by a Krylov count started from the last point's low modes; where the
        count differs from ``expect`` (the last point's) it is checked again exactly (the stiffness
        assembled, or every Krylov step on a rod too large for that)."""
        q, _ = self.problem.from_scaled(x)
        op = self.problem.operator(x)
        v = assess(self.problem.model, q[None], operator=op, start=self._modes, exact_counts=False)[0]
        if expect is not None and v.unstable_modes != expect:
            v = assess(self.problem.model, q[None], operator=op, exact_counts=True, thorough=True)[0]
        self._modes = v.modes
        return v

    def point(self, x, t, *, index, ds, newton, residual, branch, label="", verdict=None) -> BranchPoint:
        q, p = self.problem.from_scaled(x)
        self.problem.set(p)
        r = measure(self.problem.model, q[None], method="dr", status=[Status.CONVERGED], reason=[""], iterations=[0],
                    tol=self.tol)[0]
        st = verdict or self.stability(x)
        return BranchPoint(index=index, value=p, Mbar=r.root_bending_moment, D=r.drag, tip=r.tip.copy(),
                           stable=st.stable, unstable_modes=st.unstable_modes, neutral_modes=st.neutral_modes,
                           lowest_eigenvalue=st.lowest_eigenvalue, stability_kind=st.kind, tangent_p=float(t[-1]),
                           ds=float(ds), newton=int(newton), residual=float(residual), state=q.copy(), label=label,
                           branch=branch)

    # --- events -------------------------------------------------------------------------------
    def _bisect(self, xa, ta, span, side_of, values):
        """Bisect ``[0, span]`` along ``ta`` from ``xa`` where ``side_of(x)`` changes from its value
        at 0; stops when the parameter is pinned to ``locate_tol``. Returns ``(lo, hi)`` as
        ``(sigma, x, extra)`` and the number of corrections."""
        left = side_of(xa)
        lo = (0.0, xa, left[1])
        xb, _, ok, _ = self.correct(xa + span * ta, ta)
        hi = (span, xb, side_of(xb)[1])
        u = self.problem.unit
        for it in range(80):
            if abs(hi[1][-1] - lo[1][-1]) * u < self.locate_tol and values(lo, hi) < self.locate_tol:
                return lo, hi, it
            mid = 0.5 * (lo[0] + hi[0])
            xm, _, ok, _ = self.correct(xa + mid * ta, ta)
            if not ok:
                break
            side = side_of(xm)
            if side[0] == left[0]:
                lo = (mid, xm, side[1])
            else:
                hi = (mid, xm, side[1])
        return lo, hi, 80

    def locate_fold(self, xa, ta, span):
        """The fold between ``xa`` and the point ``span`` along ``ta``: ``(x, t, value, null)``."""
        u = self.problem.unit

        def side(x):
            t = self.tangent(x, ta)
            return (t[-1] > 0, t)

        def pinned(lo, hi):
            # p is quadratic in sigma at a fold: its top lies within u |t_r| (hi - lo) of the bracket
            return u * max(abs(lo[2][-1]), abs(hi[2][-1])) * (hi[0] - lo[0])

        lo, hi, _ = self._bisect(xa, ta, span, side, pinned)
        a, b = lo[2][-1], hi[2][-1]
        w = a / (a - b) if a != b else 0.5
        sigma = lo[0] + w * (hi[0] - lo[0])
        x, _, ok, _ = self.correct(xa + sigma * ta, ta)
        if not ok:
            x = lo[1]
        t = self.tangent(x, ta)
        # dp/dsigma = u t_r, linear in sigma across the bracket: the top of p is at its zero.
        value = (lo[1][-1] + 0.5 * lo[2][-1] * (sigma - lo[0])) * u
        null = t[:-1] / self.problem.sqrt_d
        return x, t, value, null / np.max(np.abs(null)), (lo[1][-1] * u, hi[1][-1] * u)

    def locate_branch_point(self, xa, ta, span, before: int, after: int):
        """The branch point where the unstable count goes from ``before`` to ``after``."""
        u = self.problem.unit
        count = abs(after - before)

        def side(x):
            st = self.stability(x, expect=before)
            return (st.unstable_modes == before, st)

        lo, hi, _ = self._bisect(xa, ta, span, side, lambda lo, hi: 0.0)
        # p is linear in sigma through a branch point: interpolate the crossing eigenvalue.
        lam_lo, lam_hi = self._nearest(lo[1]), self._nearest(hi[1])
        w = lam_lo / (lam_lo - lam_hi) if lam_lo * lam_hi < 0.0 else 0.5
        sigma = lo[0] + w * (hi[0] - lo[0])
        x, _, ok, _ = self.correct(xa + sigma * ta, ta)
        if not ok:
            x = lo[1]
        value = (lo[1][-1] + w * (hi[1][-1] - lo[1][-1])) * u
        _, vecs = self._kernel(x, count)
        if count > 1:
            vecs = _ordered_kernel(vecs, self.problem.n)
        null = vecs / self.problem.sqrt_d
        null = null / np.max(np.abs(null), axis=1, keepdims=True)
        t = self.tangent(x, ta)
        return x, t, value, null.reshape(count, -1, 3), (lo[1][-1] * u, hi[1][-1] * u)

    def _spectrum(self, x, count):
        op = self.problem.operator(x)
        m = x.size - 1
        start = start_noise((1, 2, m), 12345)
        with one_thread():
            sp = low_spectrum_kernel(op, (1.0 / self.problem.sqrt_d).reshape(1, -1, 3), op.symmetric,
                                     steps=SPECTRUM_STEPS, count=max(count + 2, 4), start=start, rtol=0.0,
                                     tol=1e-12, watch=np.inf, block=2)
        self.products += sp.products
        return sp.values[0], sp.vectors[0]

    def _kernel(self, x, count):
        vals, vecs = self._spectrum(x, count)
        order = np.argsort(np.abs(vals.real))[:count]
        return vals[order].real, vecs[order]

    def _nearest(self, x):
        vals, _ = self._spectrum(x, 1)
        real = vals[np.abs(vals.imag) < 1e-8].real
        # the crossing one: the smallest in magnitude that is not a neutral (symmetry) mode
        return float(real[np.argmin(np.abs(real))]) if real.size else 0.0


def _ordered_kernel(vecs, n):
    """A basis of a multiple kernel that does not depend on how the eigensolver picked one: first
    the member closest to bending about each vertex's ``e_y`` alone (for an upright isotropic
    column at ``psi0 = 0``, bending in the ``X``-``Z`` plane), then the rest, orthonormal."""
    basis = np.linalg.qr(vecs.T)[0]  # (m, k)
    ref = np.zeros((n, 3))
    ref[:, 1] = 1.0
    first = basis @ (basis.T @ ref.reshape(-1))
    if not np.any(first):
        return vecs
    cols = [first / np.linalg.norm(first)]
    for v in basis.T:
        for c in cols:
            v = v - (c @ v) * c
        if len(cols) < vecs.shape[0] and np.linalg.norm(v) > 1e-8:
            cols.append(v / np.linalg.norm(v))
    return np.array(cols)


def _start_state(problem, p0, initial, tol, device):
    """The equilibrium the branch starts from: a given state or Result polished by Newton, or the
    relaxation's stable state at ``p0``."""
    from dersim.results import Result
    from dersim.solvers import solve

    if isinstance(initial, Result):
        initial = initial.state
    if initial is None:
        r = solve(problem.scene_at(p0), problem.n, tol=min(1e-8, max(tol, 1e-12)), device=device)
        if not r.converged:
            raise RuntimeError(f"the start equilibrium at {problem.param} = {p0:g} did not converge: {r.reason}")
        initial = r.state
    if not isinstance(initial, RodState):
        raise ValueError(f"initial must be a Result, a RodState or None, got {type(initial).__name__}")
    return initial.resampled(problem.n).q


def continuation(scene: Scene, param: str, to: float, *, start: float | None = None, n: int = 100, initial=None,
                 ds: float = 0.05, ds_min: float = 1e-7, ds_max: float = 0.5, max_points: int = 200,
                 tol: float = 1e-9, locate_tol: float = 1e-8, detect: bool = True, on_point=None, on_event=None,
                 device=None, branch_id: int = 0, start_point=None, start_tangent=None, bounds=None,
                 parent: str | None = None, problem: BranchProblem | None = None) -> Branch:
    """Follow the equilibrium of ``scene`` as ``param`` goes from ``start`` (the scene's own value by
    default) to ``to``, through folds, detecting folds and branch points.

    Parameters
    ----------
    scene : Scene
    param : str
        ``W``, ``cauchy``, ``twist_deg``, ``psi0_deg``, ``lam``, ``eta``, ``tip_force_x|y|z``,
        ``moment_x|y|z`` or, for a rod with a profile, ``profile_scale`` (``branch.params``).
    to : float
        Where the branch should end. The continuation stops there, or when the branch turns back
        at a fold and leaves the range, or after ``max_points``.
    start : float, optional
    n : int
        Edges of the discrete rod.
    initial : Result or RodState, optional
        A state at ``start`` to follow (polished by Newton); by default the relaxation's stable one.
    ds, ds_min, ds_max : float
        First, least and largest arclength step, in the scaled metric (a unit of strain energy
        norm, or of the parameter's unit, ``params.UNITS``).
    max_points : int
    tol : float
        Residual tolerance of every point (``rod.forces``' measure).
    locate_tol : float
        How closely events are pinned in the parameter.
    detect : bool
        Detect and locate folds and branch points (and compute each point's stability).
    on_point, on_event : callable, optional
        Called with each ``BranchPoint`` / ``BranchEvent`` as it is found (a CSV written as it goes).
    """
    t_start = time.perf_counter()
    check_param(param)
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a Scene, got {type(scene).__name__}")
    to = check_finite("to", to)
    p0 = get_param(scene, param) if start is None else check_finite("from", start)
    if start_point is None and to == p0:
        raise ValueError(f"the range is empty: --from and --to are both {p0:g}; give --to a different value")
    check_int("n", n, 4)
    check_int("max_points", max_points, 2)
    for name, v in (("ds", ds), ("ds_min", ds_min), ("ds_max", ds_max), ("tol", tol), ("locate_tol", locate_tol)):
        check_positive(name, v)
    # Newton's corrector stops at the residual's float64 floor (about eps N |M|): a tighter tol fails.
    check_in("tol", tol, BRANCH_TOL_MIN, TOL_MAX, closed_high=True)
    if not ds_min <= ds <= ds_max:
        raise ValueError(f"ds must lie in [ds_min, ds_max] = [{ds_min:g}, {ds_max:g}], got {ds:g}")
    problem = problem or BranchProblem(scene, param, n, device=device)
    lo, hi = bounds if bounds is not None else (min(p0, to), max(p0, to))
    for value in (p0, to):
        try:
            problem.check(value)
        except ValueError as exc:
            raise ValueError(f"{param} = {value:g} is outside what the rod resolves: {exc}") from None
    it = Continuer(problem, tol=tol, locate_tol=locate_tol)
    if start_point is None:
        problem.set(p0)
        q0 = _start_state(problem, p0, initial, tol, device)
        x = problem.to_scaled(q0, p0)
        x, newton, ok, res = it.correct(x, None, fix_r=p0 / problem.unit)
        if not ok:
            raise RuntimeError(f"Newton could not polish the start equilibrium at {param} = {p0:g} (residual {res:.1e})")
        guide = np.zeros(x.size)
        guide[-1] = 1.0 if to > p0 else -1.0
        t = it.tangent(x, guide)
        if t[-1] * guide[-1] < 0:
            t = -t
    else:
        x = np.asarray(start_point, dtype=float).copy()
        t = np.asarray(start_tangent, dtype=float)
        t = t / np.linalg.norm(t)
        newton, res = 0, 0.0
    points, events = [], []

    def emit(pt):
        points.append(pt)
        if on_point is not None:
            on_point(pt)

    first = it.point(x, t, index=0, ds=0.0, newton=newton, residual=res, branch=branch_id, label="EP") \
        if detect else it.point(x, t, index=0, ds=0.0, newton=newton, residual=res, branch=branch_id, label="EP",
                                verdict=_no_verdict())
    emit(first)
    prev_count = first.unstable_modes
    skip_detection = start_point is not None  # a switched branch starts on its branch point
    reason, completed = f"max_points = {max_points} reached", False
    h = ds
    while len(points) < max_points:
        try:
            x_new, newton, ok, res = it.correct(x + h * t, t)
        except ValueError as exc:  # the predicted point lies outside the parameter's range (a profile's scale)
            h *= SHRINK
            if h < ds_min:
                reason = (f"stopped at {param} = {x[-1] * problem.unit:.8g}: the next point is outside the "
                          f"parameter's range ({exc})")
                break
            continue
        t_new = it.tangent(x_new, t) if ok else None
        if not ok or float(t_new @ t) < MAX_TURN_COS:
            h *= SHRINK
            if h < ds_min:
                reason = (f"the corrector failed at {param} = {x[-1] * problem.unit:.8g} with the step at its "
                          f"least (ds_min = {ds_min:g})") + _lift_note(problem, x)
                break
            continue
        p_old, p_new = x[-1] * problem.unit, x_new[-1] * problem.unit
        crossed = (p_new - to) * (p_old - to) <= 0.0 and p_new != p_old
        if crossed:
            # Land on ``to`` exactly: the same branch at the parameter ``to``.
            w = (to - p_old) / (p_new - p_old)
            x_end, newton, ok, res = it.correct(x + w * (x_new - x), t, fix_r=to / problem.unit)
            if ok:
                x_new, t_new = x_end, it.tangent(x_end, t)
        try:
            problem.check(x_new[-1] * problem.unit)
        except ValueError as exc:
            reason = f"stopped at {param} = {p_old:.8g}: the next point is outside what the rod resolves ({exc})"
            break
        verdict = it.stability(x_new, expect=prev_count) if detect else _no_verdict()
        if detect and not skip_detection:
            fold = t[-1] * t_new[-1] < 0.0
            count = verdict.unstable_modes
            if fold:
                xf, tf, value, null, bracket = it.locate_fold(x, t, h)
                ev = _event(it, "fold", "LP", xf, tf, value, null[None], prev_count, count, bracket, branch_id,
                            len(points) - 1, len([e for e in events if e.type == "fold"]) + 1)
            elif count != prev_count and verdict.resolved:
                xb, tb, value, null, bracket = it.locate_branch_point(x, t, h, prev_count, count)
                ev = _event(it, "branch_point", "BP", xb, tb, value, null, prev_count, count, bracket, branch_id,
                            len(points) - 1, len([e for e in events if e.type == "branch_point"]) + 1)
            else:
                ev = None
            if ev is not None:
                events.append(ev)
                if on_event is not None:
                    on_event(ev)
                emit(it.point(ev.x, ev.tangent, index=len(points), ds=0.0, newton=0, residual=0.0,
                              branch=branch_id, label=ev.label))
            prev_count = count
        skip_detection = False
        emit(it.point(x_new, t_new, index=len(points), ds=h, newton=newton, residual=res, branch=branch_id,
                      verdict=verdict))
        x, t = x_new, t_new
        if crossed:
            points[-1].label = "EP"
            reason, completed = f"reached {param} = {to:g}", True
            break
        p = x[-1] * problem.unit
        if p < lo - 1e-12 * max(1.0, abs(lo)) or p > hi + 1e-12 * max(1.0, abs(hi)):
            reason = f"the branch left the range [{lo:g}, {hi:g}] at {param} = {p:.8g} (it turned back at a fold)"
            points[-1].label = "EP"
            completed = True
            break
        h = min(h * GROW, ds_max) if newton <= EASY else (max(h * SHRINK, ds_min) if newton >= HARD else h)
    else:
        points[-1].label = "EP"
    return Branch(param=param, scene=scene, n=problem.n, points=points, events=events, reason=reason,
                  completed=completed, wall_time_s=time.perf_counter() - t_start, id=branch_id, parent=parent)


def _lift_note(problem, x) -> str:
    """Why a corrector can fail in flow: the sectional lift's direction ``e_Y - (t . e_Y) t`` is
    undefined where an edge points along ``e_Y`` (docs/physics.md, "Loads"), and the residual jumps
    as an edge's tangent passes it."""
    from dersim.loads import LoadAero
    from dersim.rod.forces import geometry

    aero = problem.scene_at(x[-1] * problem.unit).load(LoadAero)
    if aero is None or aero.cauchy == 0.0:
        return ""
    q, _ = problem.from_scaled(x)
    _, frames = geometry(problem.model, q[None])
    closest = float(np.min(1.0 - frames[0, :, 2, 1] ** 2))
    if closest < 1e-4:
        return (f"; an edge points along e_Y there (1 - t_Y^2 = {closest:.1e}), where the lift's direction is "
                "undefined and the residual jumps: the branch cannot be followed through it")
    return ""


def _no_verdict():
    from dersim.results import Stability

    return Stability(stable=None, unstable_modes=0, lowest_eigenvalue=math.nan, method="not assessed", exact=False,
                     kind="energy")


def _event(it: Continuer, kind, label, x, t, value, null, before, after, bracket, branch_id, index, number):
    q, _ = it.problem.from_scaled(x)
    pt = it.point(x, t, index=0, ds=0.0, newton=0, residual=0.0, branch=branch_id)
    nearest = it._nearest(x)
    # At a corner of the ribbon's |cos psi| drag law (an edge's incidence passing 90 deg) a branch can
    # turn back with its lowest eigenvalue jumping across zero instead of passing through it.
    smooth = abs(nearest) <= CORNER_EIGENVALUE
    ev = BranchEvent(type=kind, label=f"{label}{number}", value=float(value), Mbar=pt.Mbar, tip=pt.tip,
                     multiplicity=int(null.shape[0]), null_vector=null, unstable_before=int(before),
                     unstable_after=int(after), bracket=tuple(float(b) for b in bracket), state=q.copy(),
                     tangent=t.copy(), x=x.copy(), branch=branch_id, index=index, eigenvalue=float(nearest),
                     smooth=bool(smooth))
    return ev
