"""Folds (limit points) of the continuum equilibrium in a scalar parameter.

The Kirchhoff rod of ``dersim.solvers.bvp`` is ``y' = F(s, y; p)``, ``g(y(0), y(1); p) = 0``
(19 ODEs, 19 boundary conditions), with ``p`` a scalar that enters the scene in any way:
``scene_of(p)`` builds the ``Scene``. A fold of the branch ``y(p)`` is a point where the
linearised problem has a nontrivial solution ``phi`` (the branch turns back in ``p`` there).
It is found directly, as the regular solution of the extended (standard augmented) system::

    y'   = F(s, y; p)                  g(y(0), y(1); p) = 0                19 ODEs, 19 BCs
    phi' = F_y(s, y; p) phi            B_a phi(0) + B_b phi(1) = 0         19 ODEs, 19 BCs
    z'   = phi . phi                   z(0) = 0,  z(1) = 1                  1 ODE,   2 BCs

with ``p`` an unknown parameter of ``scipy.integrate.solve_bvp``: 39 ODEs, 40 boundary conditions,
one unknown. ``B_a = dg/dy(0)`` and ``B_b = dg/dy(1)`` (``_RodBVP.bc_jac``); the rod's boundary
conditions are affine in the state (``r, e_i, D`` given at the clamp, ``n, m`` at the tip), so the
linearised ones are exactly homogeneous. ``z`` normalises ``int_0^1 |phi|^2 ds = 1``, which
excludes ``phi = 0``. At a simple (quadratic) fold the extended system is nonsingular, so Newton
converges quadratically to it and the collocation locates ``p`` to the collocation's own accuracy
(``solve_bvp``'s 4th-order Lobatto IIIA method: a relative residual ``tol``).

``phi' = F_y phi`` uses ``_RodBVP.jac``, which is exact for the elastic part (the aerodynamic part
is a central difference of the flow law, ~1e-10 relative). Only Newton's Jacobian of the extended
system is differentiated numerically (the second derivative ``F_yy phi`` and ``d/dp``); that
changes the rate of Newton's convergence, never the solution it converges to.

``bvp_branch`` gives the guess: natural-parameter continuation of the BVP over a list of values,
which stops at the first value where a warm-started solve fails (past a fold, typically).
"""

from __future__ import annotations

import math
import time
import types
from dataclasses import dataclass, field

import numpy as np
import scipy.integrate
from scipy.interpolate import CubicHermiteSpline

from dersim.results import Result
from dersim.scene import Scene
from dersim.validate import check_finite, check_tol
from dersim.solvers.bvp import N_STATE, _RodBVP, _make_result, _solve_at_load, _state_from_result, solve_bvp

__all__ = ["bvp_fold", "bvp_branch", "shooting_singularity", "BvpFold", "BvpBranch"]

# Relative step of the central difference in the parameter p (for Newton's Jacobian only). Its
# error is ~ h^2 |F_ppp| + eps |F| / h, smallest near h = eps^(1/3) ~ 6e-6; a loading linear in p
# (a weight, a tip force) is differentiated exactly up to that round-off, ~1e-11 relative.
P_FD_STEP = 1.0e-5
# The second derivative F_yy phi is a central difference of the analytic Jacobian along phi, with
# the step scaled so that |t phi| = PHI_FD_STEP * max(1, |y|). The elastic Jacobian is quadratic in
# y, so that difference is exact up to round-off (~1e-13 here); the flow law's (itself a central
# difference with step 1e-6, noise ~1e-10) is then good to ~1e-6, ample for Newton.
PHI_FD_STEP = 1.0e-3
# Points of the uniform grid on which the fold's Result gives its fields (as solve_bvp's n_mesh).
N_FIELD = 201
# Nodes of the uniform mesh a warm start is interpolated onto (bvp_fold, bvp_branch): solve_bvp
# refines from there to the tolerance, and never coarsens a mesh it is given.
N_START = 51
# Tolerances of the shooting integration that gives the guess of the null vector and the
# singularity check: far below the collocation's, so that its error does not show.
SHOOT_RTOL = 1.0e-10
SHOOT_ATOL = 1.0e-12

_Y = slice(0, N_STATE)
_PHI = slice(N_STATE, 2 * N_STATE)
_Z = 2 * N_STATE
N_EXT = 2 * N_STATE + 1


@dataclass
class BvpFold:
    """A fold of the continuum equilibrium in a parameter (``bvp_fold``).

    Attributes
    ----------
    value : float
        The parameter ``p*`` at the fold.
    result : Result
        The equilibrium at the fold (``method = "bvp"``, the scene ``scene_of(p*)``), built from
        the first 19 components of the extended solution; ``result.bvp`` holds its collocation
        mesh and state, so ``solution_spline(result)`` works as for any BVP result.
    null : ndarray, shape (19, M)
        The null vector ``phi`` on the mesh ``result.bvp.s``: ``phi' = F_y phi`` with the
        linearised, homogeneous boundary conditions, ``int |phi|^2 ds = 1``, its sign fixed so that
        the largest component of the tip displacement ``phi_r(1)`` is positive.
    null_yp : ndarray, shape (19, M)
        ``phi'`` on the mesh (with ``null``, a C1 cubic Hermite interpolant: ``null_spline``).
    tip : ndarray, shape (3,)
        ``r(1)`` at the fold.
    mbar : float
        The root bending moment ``Mbar`` at the fold.
    status, message : int, str
        ``scipy.integrate.solve_bvp``'s verdict on the extended system (status 0: converged).
    niter : int
        Newton iterations of the extended solve.
    residual : float
        Its largest relative rms collocation residual.
    tol : float
        The tolerance asked.
    sigma_ratio : float
        ``sigma_min / sigma_max`` of the shooting matrix of the linearised problem along the
        fold's state (``shooting_singularity``): an independent check that it is singular there
        (of the order of the collocation error at a fold, of order one away from one).
    wall_time_s : float
        The whole of ``bvp_fold``: the guess, the extended solve, the check.
    """

    value: float
    result: Result
    null: np.ndarray
    null_yp: np.ndarray
    tip: np.ndarray
    mbar: float
    status: int
    message: str
    niter: int
    residual: float
    tol: float
    sigma_ratio: float
    wall_time_s: float

    @property
    def converged(self) -> bool:
        return self.status == 0

    def null_spline(self) -> CubicHermiteSpline:
        """``phi`` as a callable ``s -> (19, len(s))`` (the collocation's own interpolant)."""
        return CubicHermiteSpline(self.result.bvp.s, self.null, self.null_yp, axis=1)


@dataclass
class BvpBranch:
    """A branch of equilibria from natural-parameter continuation (``bvp_branch``).

    ``values[k]`` and ``results[k]`` are the converged points, in the order solved; ``reason`` is
    ``None`` when every value was solved, otherwise why the continuation stopped, at
    ``failed_value`` (that solve's result is ``failed``, not in ``results``).
    """

    values: list = field(default_factory=list)
    results: list = field(default_factory=list)
    reason: str | None = None
    failed_value: float | None = None
    failed: Result | None = None

    @property
    def last(self) -> Result | None:
        return self.results[-1] if self.results else None

    @property
    def complete(self) -> bool:
        return self.reason is None


# -------------------------------------------------------------------------------------------
# Input checks
# -------------------------------------------------------------------------------------------

def _check_scene_of(scene_of):
    if not callable(scene_of):
        raise ValueError(f"scene_of must be a callable p -> Scene, got {type(scene_of).__name__}")
    return scene_of


def _scene(scene_of, p: float, name: str) -> Scene:
    try:
        scene = scene_of(p)
    except Exception as exc:  # the user's function: say which parameter value broke it
        raise ValueError(f"scene_of({name} = {p!r}) raised {type(exc).__name__}: {exc}") from exc
    if not isinstance(scene, Scene):
        raise ValueError(f"scene_of({name} = {p!r}) must return a Scene, got {type(scene).__name__}")
    return scene


def _check_tol(tol) -> float:
    return check_tol("tol", tol)


def _check_count(name: str, value, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _check_initial(initial, name: str = "initial") -> Result:
    if not isinstance(initial, Result) or initial.bvp is None:
        raise ValueError(f"{name} must be a BVP Result (from solve_bvp), got {type(initial).__name__}"
                         + ("" if not isinstance(initial, Result) else f" of method {initial.method!r}"))
    if np.shape(initial.bvp.y)[0] != N_STATE:
        raise ValueError(f"{name}.bvp.y must have {N_STATE} components, got {np.shape(initial.bvp.y)[0]}")
    return initial


# -------------------------------------------------------------------------------------------
# The extended system
# -------------------------------------------------------------------------------------------

class _FoldBVP:
    """Right-hand side, boundary conditions and Jacobians of the extended system (module docstring).

    The extended state is ``Y = [y (19), phi (19), z (1)]``; ``p`` is ``solve_bvp``'s unknown
    parameter (an array of one). The rod model ``_RodBVP(scene_of(p))`` is rebuilt for each
    new ``p`` (cheap) and kept for the last few values Newton asked for.
    """

    def __init__(self, scene_of):
        self.scene_of = scene_of
        self._models: dict = {}

    def model(self, p: float) -> _RodBVP:
        p = float(p)
        m = self._models.get(p)
        if m is None:
            if len(self._models) > 8:  # Newton asks for p and p +- h at each iterate: keep a few
                self._models.clear()
            m = self._models[p] = _RodBVP(_scene(self.scene_of, p, "p"))
        return m

    @staticmethod
    def _h(p: float) -> float:
        return P_FD_STEP * max(1.0, abs(p))

    # -- ODE -----------------------------------------------------------------------------------
    def fun(self, x, Y, p):
        model = self.model(p[0])
        y, phi = Y[_Y], Y[_PHI]
        out = np.empty_like(Y)
        out[_Y] = model.rhs(x, y)
        out[_PHI] = np.einsum("ijm,jm->im", model.jac(x, y), phi)
        out[_Z] = np.einsum("im,im->m", phi, phi)
        return out

    def fun_jac(self, x, Y, p):
        """``dF/dY`` (39, 39, m) and ``dF/dp`` (39, 1, m) of the extended right-hand side::

            d/dY [F; F_y phi; phi.phi] = [[F_y, 0, 0], [F_yy phi, F_y, 0], [0, 2 phi^T, 0]]
            d/dp [F; F_y phi; phi.phi] = [F_p; F_yp phi; 0]

        ``F_yy phi`` (the Hessian is symmetric, so it is the derivative of ``F_y`` along ``phi``)
        is a central difference of ``_RodBVP.jac`` along ``phi``, the ``p``-derivatives central
        differences in ``p`` (module constants for their accuracy).
        """
        pv = float(p[0])
        model = self.model(pv)
        y, phi = Y[_Y], Y[_PHI]
        m = x.size
        J = model.jac(x, y)
        JJ = np.zeros((N_EXT, N_EXT, m))
        JJ[_Y, _Y] = J
        JJ[_PHI, _PHI] = J
        big = float(np.max(np.abs(phi)))
        if big > 0.0:
            t = PHI_FD_STEP * max(1.0, float(np.max(np.abs(y)))) / big
            JJ[_PHI, _Y] = (model.jac(x, y + t * phi) - model.jac(x, y - t * phi)) / (2.0 * t)
        JJ[_Z, _PHI] = 2.0 * phi
        h = self._h(pv)
        up, down = self.model(pv + h), self.model(pv - h)
        dp = np.zeros((N_EXT, 1, m))
        dp[_Y, 0] = (up.rhs(x, y) - down.rhs(x, y)) / (2.0 * h)
        dp[_PHI, 0] = np.einsum("ijm,jm->im", up.jac(x, y) - down.jac(x, y), phi) / (2.0 * h)
        return JJ, dp

    # -- boundary conditions ----------------------------------------------------------------------
    def bc(self, Ya, Yb, p):
        model = self.model(p[0])
        ya, yb = Ya[_Y], Yb[_Y]
        Ba, Bb = model.bc_jac(ya, yb)
        return np.concatenate([
            model.bc(ya, yb),
            Ba @ Ya[_PHI] + Bb @ Yb[_PHI],  # the linearised conditions: homogeneous (g is affine)
            [Ya[_Z], Yb[_Z] - 1.0],  # int_0^1 |phi|^2 = 1
        ])

    def bc_jac(self, Ya, Yb, p):
        """``d bc / d Ya``, ``d bc / d Yb`` (40, 39) and ``d bc / dp`` (40, 1). The rod's
        boundary conditions are affine in the state, so ``B_a, B_b`` do not depend on it and the
        linearised rows depend on ``phi`` alone; the ``p`` column is a central difference."""
        pv = float(p[0])
        model = self.model(pv)
        ya, yb = Ya[_Y], Yb[_Y]
        Ba, Bb = model.bc_jac(ya, yb)
        n = N_STATE
        dA = np.zeros((N_EXT + 1, N_EXT))
        dB = np.zeros((N_EXT + 1, N_EXT))
        dA[:n, :n] = Ba
        dB[:n, :n] = Bb
        dA[n:2 * n, n:2 * n] = Ba
        dB[n:2 * n, n:2 * n] = Bb
        dA[2 * n, _Z] = 1.0
        dB[2 * n + 1, _Z] = 1.0
        h = self._h(pv)
        up, down = self.model(pv + h), self.model(pv - h)
        dp = np.zeros((N_EXT + 1, 1))
        dp[:n, 0] = (up.bc(ya, yb) - down.bc(ya, yb)) / (2.0 * h)
        Ba_u, Bb_u = up.bc_jac(ya, yb)
        Ba_d, Bb_d = down.bc_jac(ya, yb)
        dp[n:2 * n, 0] = ((Ba_u - Ba_d) @ Ya[_PHI] + (Bb_u - Bb_d) @ Yb[_PHI]) / (2.0 * h)
        return dA, dB, dp


# -------------------------------------------------------------------------------------------
# Shooting: the linearised problem along a given state
# -------------------------------------------------------------------------------------------

def _fundamental(model: _RodBVP, spline, s_eval: np.ndarray) -> np.ndarray:
    """The fundamental matrix ``Y(s)`` of ``Y' = F_y(s, y(s)) Y``, ``Y(0) = I`` along the state
    ``y = spline(s)``, at ``s_eval``: shape ``(len(s_eval), 19, 19)``. Integrated by DOP853 to
    ``SHOOT_RTOL``."""
    n = N_STATE

    def rhs(s, v):
        J = model.jac(np.array([s]), spline(np.array([s])))[:, :, 0]
        return (J @ v.reshape(n, n)).ravel()

    sol = scipy.integrate.solve_ivp(rhs, (0.0, 1.0), np.eye(n).ravel(), method="DOP853",
                                    rtol=SHOOT_RTOL, atol=SHOOT_ATOL, t_eval=s_eval)
    if not sol.success:
        raise RuntimeError(f"the shooting integration failed: {sol.message}")
    return sol.y.T.reshape(-1, n, n)


def _shooting(model: _RodBVP, spline, s_eval: np.ndarray):
    """The near-null vector of the linearised problem along ``spline``, by shooting.

    With ``phi(s) = Y(s) phi(0)`` the boundary conditions read ``(B_a + B_b Y(1)) phi(0) = 0``;
    the right singular vector of the smallest singular value of that 19 x 19 matrix gives
    ``phi(0)``. Returns ``(sigma_min / sigma_max, phi)`` with ``phi`` of shape ``(19, len(s_eval))``
    (``s_eval`` must end at 1).
    """
    Yf = _fundamental(model, spline, s_eval)
    y0, y1 = spline(np.array([0.0, 1.0])).T
    Ba, Bb = model.bc_jac(y0, y1)
    _, sv, vt = np.linalg.svd(Ba + Bb @ Yf[-1])
    phi = np.einsum("kij,j->ik", Yf, vt[-1])
    return float(sv[-1] / sv[0]), phi


def shooting_singularity(result: Result) -> float:
    """``sigma_min / sigma_max`` of the shooting matrix ``B_a + B_b Y(1)`` of the BVP linearised
    about ``result`` (``Y`` the fundamental matrix of ``Y' = F_y Y``, ``Y(0) = I``).

    Zero exactly where the linearised problem has a nontrivial solution (a fold or a
    bifurcation); independent of the collocation (an ODE integration along the state's spline to
    ``SHOOT_RTOL``), so at a fold found by collocation it is of the order of that state's error.
    """
    _check_initial(result, "result")
    b = result.bvp
    spline = CubicHermiteSpline(b.s, b.y, b.yp, axis=1)
    return _shooting(_RodBVP(result.scene), spline, np.array([0.0, 1.0]))[0]


def _normalise(s: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """``phi`` scaled to ``int |phi|^2 = 1`` (trapezoid on the mesh; only a guess needs it) with
    the sign convention of ``BvpFold.null``."""
    q = np.einsum("im,im->m", phi, phi)
    phi = phi / math.sqrt(float(np.sum(0.5 * (q[1:] + q[:-1]) * np.diff(s))))
    return phi * _sign(phi[:, -1])


def _sign(phi_tip: np.ndarray) -> float:
    """+1 or -1, making the largest component of ``phi_r(1)`` positive (of all of ``phi(1)`` if
    the tip does not move)."""
    r = phi_tip[0:3]
    v = r if np.max(np.abs(r)) > 0.0 else phi_tip
    return 1.0 if v[int(np.argmax(np.abs(v)))] >= 0.0 else -1.0


# -------------------------------------------------------------------------------------------
# Public functions
# -------------------------------------------------------------------------------------------

def bvp_fold(scene_of, value, initial: Result, *, tol: float = 1e-8, n_mesh: int | None = N_START,
             max_nodes: int = 50000) -> BvpFold:
    """The fold (limit point) of the continuum equilibrium in a scalar parameter ``p``.

    Solves the extended system of the module docstring,

    .. math::

        y' = F(s, y; p),\\quad \\varphi' = F_y(s, y; p)\\,\\varphi,\\quad z' = \\varphi\\cdot\\varphi,

        g(y(0), y(1); p) = 0,\\quad B_a \\varphi(0) + B_b \\varphi(1) = 0,\\quad z(0) = 0,\\ z(1) = 1,

    by ``scipy.integrate.solve_bvp`` with ``p`` an unknown parameter (39 ODEs, 40 boundary
    conditions). Its regular solutions are the simple folds: ``(y, p)`` an equilibrium whose
    linearisation has the nontrivial solution ``phi``, normalised by ``int |phi|^2 ds = 1``.

    Parameters
    ----------
    scene_of : callable
        ``p -> Scene``: the scene at parameter value ``p``. ``p`` may enter the loads or the rod
        in any smooth way (its derivative is taken by central differences, ``P_FD_STEP``).
    value : float
        A guess of the fold's ``p`` (e.g. the last value ``bvp_branch`` solved).
    initial : Result
        A BVP equilibrium near the fold (from ``solve_bvp`` or ``bvp_branch``), the guess of
        ``y`` and of the mesh. The guess of ``phi`` is the near-null vector of the linearisation
        about it, by shooting (``shooting_singularity``).
    tol : float
        ``solve_bvp``'s tolerance on the relative rms collocation residual of the extended system
        (and on its boundary conditions).
    n_mesh : int or None
        The guess is interpolated onto a uniform mesh of this many nodes (``None``: the mesh of
        ``initial``). ``solve_bvp`` only ever refines a mesh, and while Newton has not converged
        it refines everywhere, so a coarse start ends on a far smaller mesh for the same ``tol``.
    max_nodes : int
        Largest mesh ``solve_bvp`` may build.

    Returns
    -------
    BvpFold
        ``value`` the fold's ``p``, ``result`` the equilibrium there (its ``status`` CONVERGED only
        when the extended solve ended with scipy's status 0), ``null`` the null vector, ``tip``,
        ``mbar``, scipy's ``status`` and ``message``, ``sigma_ratio`` and the wall time.

    Raises
    ------
    ValueError
        ``scene_of`` not callable or not returning a ``Scene``, ``value`` not finite, ``initial``
        not a BVP result, ``tol`` not in (0, 1), ``max_nodes`` not a positive integer.
    """
    t0 = time.perf_counter()
    _check_scene_of(scene_of)
    p0 = check_finite("value", value)
    _check_initial(initial)
    tol = _check_tol(tol)
    _check_count("max_nodes", max_nodes)
    if n_mesh is not None:
        _check_count("n_mesh", n_mesh, 3)
    _scene(scene_of, p0, "value")

    ext = _FoldBVP(scene_of)
    model = ext.model(p0)
    b = initial.bvp
    spline = CubicHermiteSpline(b.s, b.y, b.yp, axis=1)
    s = b.s.copy() if n_mesh is None else np.linspace(0.0, 1.0, int(n_mesh))
    y = spline(s)
    _, phi = _shooting(model, spline, s)
    phi = _normalise(s, phi)
    q = np.einsum("im,im->m", phi, phi)
    z = np.concatenate([[0.0], np.cumsum(0.5 * (q[1:] + q[:-1]) * np.diff(s))])
    Y = np.vstack([y, phi, z[None] / z[-1]])

    sol = scipy.integrate.solve_bvp(ext.fun, ext.bc, s, Y, p=np.array([p0]), fun_jac=ext.fun_jac,
                                    bc_jac=ext.bc_jac, tol=tol, max_nodes=int(max_nodes))
    p_star = float(sol.p[0])
    status = int(sol.status)
    scene = _scene(scene_of, p_star, "p")
    rod_model = _RodBVP(scene)
    state = types.SimpleNamespace(
        x=sol.x, y=sol.y[_Y], yp=sol.yp[_Y], rms_residuals=sol.rms_residuals,
        sol=CubicHermiteSpline(sol.x, sol.y[_Y], sol.yp[_Y], axis=1))
    reason = (f"fold of the extended system: solve_bvp status {status}: {sol.message} "
              f"(p = {p_star:.12g})")
    res = _make_result(scene, rod_model, state, N_FIELD, status == 0, reason, int(sol.niter), tol)
    res.bvp.status, res.bvp.message = status, sol.message
    sign = _sign(sol.y[_PHI, -1])
    null, null_yp = sign * sol.y[_PHI], sign * sol.yp[_PHI]
    sigma = _shooting(rod_model, state.sol, np.array([0.0, 1.0]))[0]
    wall = time.perf_counter() - t0
    res.add_stage("bvp_fold", wall, int(sol.niter))
    return BvpFold(value=p_star, result=res, null=null, null_yp=null_yp, tip=res.tip.copy(),
                   mbar=float(res.root_bending_moment), status=status, message=str(sol.message),
                   niter=int(sol.niter), residual=float(np.max(sol.rms_residuals)), tol=tol,
                   sigma_ratio=sigma, wall_time_s=wall)


def _warm_solve(scene: Scene, previous: Result, tol: float, max_nodes: int,
                n_mesh: int | None) -> Result:
    """``solve_bvp`` at ``scene`` from ``previous`` alone, with no fallback.

    ``solve_bvp(initial=...)`` falls back, when the warm-started solve fails, to a load ramp from
    the unloaded rod, which may converge on another branch (the primary one, past a fold of the
    complementary one) and return it as converged. A continuation must never jump branches
    silently, so the warm-started solve (``_solve_at_load``, the step ``solve_bvp`` is built of)
    is run alone and its verdict kept.
    """
    t0 = time.perf_counter()
    model = _RodBVP(scene)
    s, y = _state_from_result(previous, model)
    if n_mesh is not None:
        b = previous.bvp
        s = np.linspace(0.0, 1.0, int(n_mesh))
        y = CubicHermiteSpline(b.s, b.y, b.yp, axis=1)(s)
    sol, its, corners = _solve_at_load(model, s, y, model.rhs(s, y), tol, max_nodes)
    status = int(sol.status)
    reason = f"solve_bvp status {status}: {sol.message} (warm-started, no fallback)"
    res = _make_result(scene, model, sol, N_FIELD, status == 0, reason, its, tol)
    res.bvp.corners, res.bvp.load_factor = corners, 1.0 if status == 0 else 0.0
    res.bvp.steps = [dict(factor=1.0, status=status, niter=its, nodes=int(sol.x.size),
                          residual=float(np.max(sol.rms_residuals)))]
    res.bvp.status, res.bvp.message = status, sol.message
    res.add_stage("bvp", time.perf_counter() - t0, its)
    return res


def bvp_branch(scene_of, values, initial: Result | None = None, *, tol: float = 1e-8,
               n_mesh: int | None = N_START, max_nodes: int = 20000) -> BvpBranch:
    """Natural-parameter continuation of the BVP equilibrium over ``values``.

    Each ``scene_of(values[k])`` is solved from the equilibrium at ``values[k - 1]`` (the first
    from ``initial``, or, without one, by ``solve_bvp``'s own load ramp from the unloaded rod).
    The warm-started solves have no fallback (``_warm_solve``), so the branch is followed, not
    jumped; the continuation stops at the first value that fails, which past a fold (where the
    branch turns back and no solution is near) is the first value beyond it. Make the steps small
    where the branch bends sharply; a step too large may also converge onto another branch (check
    ``tip`` along the results).

    Parameters
    ----------
    scene_of : callable
        ``p -> Scene``.
    values : sequence of float
        The parameter values, in the order to solve them (monotone, in small steps).
    initial : Result, optional
        A BVP equilibrium near ``scene_of(values[0])``.
    tol, max_nodes
        As for ``solve_bvp``.
    n_mesh : int or None
        Each warm start is interpolated onto a uniform mesh of this many nodes (``None``: the
        previous point's mesh), so that the meshes do not only grow along the branch.

    Returns
    -------
    BvpBranch
        The converged points, and why it stopped (``reason``, ``None`` if it did not).
    """
    _check_scene_of(scene_of)
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(f"values must be a non-empty 1-D sequence of finite numbers, got {values!r}")
    vals = [float(v) for v in arr]
    if initial is not None:
        _check_initial(initial)
    tol = _check_tol(tol)
    _check_count("max_nodes", max_nodes)
    if n_mesh is not None:
        _check_count("n_mesh", n_mesh, 3)
    branch = BvpBranch()
    previous = initial
    for v in vals:
        scene = _scene(scene_of, v, "values")
        if previous is None:
            res = solve_bvp(scene, tol=tol, max_nodes=max_nodes)
        else:
            res = _warm_solve(scene, previous, tol, max_nodes, n_mesh)
        if not res.converged:
            if previous is None:
                where = "ramped from the unloaded rod"
            elif branch.values:
                where = f"warm-started from p = {branch.values[-1]:.12g}"
            else:
                where = "warm-started from initial"
            branch.reason = (f"the solve at p = {v:.12g} ({where}) failed: {res.reason}; past a "
                             f"fold, or a step too large")
            branch.failed_value, branch.failed = v, res
            break
        branch.values.append(v)
        branch.results.append(res)
        previous = res
    return branch
