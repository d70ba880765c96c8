"""The continuum reference: the Kirchhoff rod as a two-point boundary-value problem.

The equilibrium of docs/physics.md, "Equilibrium" is solved in its vector form with
``scipy.integrate.solve_bvp`` (4th-order Lobatto IIIA collocation with residual control and
mesh refinement). Everything is dimensionless with ``L = 1`` and ``(EI)_y = 1``, so
``(EI)_x = 1/lambda``, ``GJ = 1/eta`` and ``tau0`` is the twist rate in radians per unit length.

State, 19 components along ``s`` in ``[0, 1]`` (all vectors in the fixed frame)::

    y = [r (3), e_x (3), e_y (3), e_z (3), n (3), m (3), D (1)]

    r'   = e_z
    e_i' = Omega x e_i,   Omega = kx e_x + ky e_y + tw e_z
    kx   = kx0 + lambda (m . e_x),  ky = ky0 + (m . e_y),  tw = tau0 + eta (m . e_z)
    n'   = -f,            f = f_body + f_aero(e_z, e_x, e_y)
    m'   = -e_z x n = n x e_z
    D'   = f_aero . e_X   (the running drag, so that D(1) is the drag to collocation accuracy)

Boundary conditions, 19: at ``s = 0`` the clamp ``r = 0``, the three clamp directors (9, which fix
the frame: the ODE keeps an orthonormal frame orthonormal) and ``D = 0``; at ``s = 1`` ``n = P``
and ``m = M`` (the terminal loads, zero when absent).

The ribbon drag law has corners (where ``cos psi`` changes sign) that defeat ``solve_bvp``'s own
mesh refinement at tight tolerances, so the refinement loop is run here with a mesh node kept on
each corner (``_solve_at_load``); convergence is still scipy's status 0 on the final mesh.

The module also gives the self-weight buckling load of the upright, straight, naturally twisted
rod (``critical_weight_bvp``), from the equilibrium equations linearised about that state.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.integrate
import scipy.optimize
from scipy.interpolate import CubicHermiteSpline

from dataclasses import dataclass, field

from dersim.loads import LoadAero, LoadBody, LoadTipForce, LoadTipMoment
from dersim.params import RodParams
from dersim.results import Result, Status, bending_moment, curvature_nodes
from dersim.scene import Scene, turn_radians
from dersim.validate import check_finite, check_int, check_tol

__all__ = ["solve_bvp", "critical_weight_bvp", "solution_spline", "strains_at", "BvpSolution", "N_STATE"]


@dataclass
class BvpSolution:
    """The collocation solution behind a BVP ``Result`` (``Result.bvp``).

    ``s, y, yp``: the final mesh, the 19-component state and its derivative there (see
    ``solution_spline``); ``corners``: the mesh nodes pinned on the drag law's corners;
    ``load_factor``: the last converged factor; ``steps``: one dict per load factor tried;
    ``frame_error``: the largest ``|E E^T - I|`` on the mesh; scipy's ``status`` and ``message``.
    """

    s: np.ndarray
    y: np.ndarray
    yp: np.ndarray
    frame_error: float
    corners: np.ndarray = field(default_factory=lambda: np.zeros(0))
    load_factor: float = 0.0
    steps: list = field(default_factory=list)
    status: int = 0
    message: str = ""

N_STATE = 19
_R, _EX, _EY, _EZ, _N, _M = (slice(3 * k, 3 * k + 3) for k in range(6))
_D = 18

# Smallest load-factor step of the continuation before it gives up.
MIN_STEP = 1.0 / 1024
# Intermediate continuation steps only provide a warm start, so they are solved to this looser
# tolerance (or the requested one, if looser); the last step always uses the requested tolerance.
INTERMEDIATE_TOL = 1.0e-5
BVP_TOL_FLOOR = 100 * np.finfo(float).eps  # scipy's solve_bvp raises a tighter tol to this, with a warning
# A failed solve whose largest relative residual is below this had a converged Newton iteration and
# was stopped by the mesh limit; continuation cannot help it, so the solver reports it at once.
RESOLVED_RESIDUAL = 1.0e-2
# Central-difference step for the derivative of the aerodynamic law with respect to the frame.
# The law is O(C_Y) and smooth away from its kinks, so the error is about h^2 C_Y, far below what
# Newton needs, and the round-off eps C_Y / h stays near 1e-10 C_Y.
AERO_FD_STEP = 1.0e-6


def _skew(v: np.ndarray) -> np.ndarray:
    """``[v]_x`` with ``[v]_x w = v x w``; ``v`` of shape ``(3, m)`` gives shape ``(3, 3, m)``."""
    z = np.zeros_like(v[0])
    return np.array([[z, -v[2], v[1]], [v[2], z, -v[0]], [-v[1], v[0], z]])


def _outer(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a b^T`` for each mesh point: ``(3, m), (3, m) -> (3, 3, m)``."""
    return a[:, None, :] * b[None, :, :]


class _RodBVP:
    """The right-hand side, boundary conditions and their Jacobians for one scene and load factor.

    Every load of the scene is multiplied by ``factor`` (the continuation parameter).
    """

    def __init__(self, scene: Scene, factor: float = 1.0):
        rod = scene.rod
        self.rod = rod
        self.uniform = rod.uniform
        # Compliances and rest strains (scalars for a uniform rod, else evaluated at the mesh's s).
        self.lam = rod.lam  # 1/(EI)_x
        self.cy = 1.0 / rod.ei_y  # 1/(EI)_y = 1, kept so the formulas read like docs/physics.md
        self.eta = rod.eta  # 1/GJ
        self.tau0 = rod.tau0
        self.kx0 = rod.kx0
        self.ky0 = rod.ky0
        self.factor = float(factor)
        body = scene.load(LoadBody)
        self.body = np.zeros(3) if body is None else np.asarray(body.force, dtype=float)
        self.aero = scene.load(LoadAero)
        tip_force = scene.load(LoadTipForce)
        tip_moment = scene.load(LoadTipMoment)
        self.tip_force = np.zeros(3) if tip_force is None else np.asarray(tip_force.force, float)
        self.tip_moment = (np.zeros(3) if tip_moment is None
                           else np.asarray(tip_moment.moment, float))
        self.clamp = scene.clamp_frame()

    def coefficients(self, s: np.ndarray):
        """``(lam, cy, eta, tau0, kx0, ky0, d, w)`` at ``s``: the compliances ``1/(EI)_x, 1/(EI)_y,
        1/GJ``, the rest strains, the width factor of the flow load and the body-force factor. Scalars
        for a uniform rod (so its arithmetic is unchanged), arrays of ``len(s)`` for a profiled one."""
        if self.uniform:
            return self.lam, self.cy, self.eta, self.tau0, self.kx0, self.ky0, 1.0, 1.0
        key = (s.size, s.tobytes()) if s.size < 4096 else None
        if key is not None and getattr(self, "_key", None) == key:
            return self._coef
        rod, p = self.rod, self.rod.profile
        stiff = rod.rigidities(s)
        kx0, ky0 = rod.natural_curvature(s)
        coef = (1.0 / stiff[:, 0], 1.0 / stiff[:, 1], 1.0 / stiff[:, 2], rod.twist_rate(s), kx0, ky0,
                p("d", s), p("w", s))
        if key is not None:
            self._key, self._coef = key, coef
        return coef

    # -- constitutive law --------------------------------------------------------------------
    def curvatures(self, s: np.ndarray, y: np.ndarray):
        """``kx, ky, tw`` from ``m = EIx (kx-kx0) e_x + EIy (ky-ky0) e_y + GJ (tw-tau0) e_z``."""
        lam, cy, eta, tau0, kx0, ky0, _, _ = self.coefficients(s)
        ex, ey, ez, m = y[_EX], y[_EY], y[_EZ], y[_M]
        kx = kx0 + lam * np.einsum("i...,i...->...", m, ex)
        ky = ky0 + cy * np.einsum("i...,i...->...", m, ey)
        tw = tau0 + eta * np.einsum("i...,i...->...", m, ez)
        return kx, ky, tw

    def aero_force(self, s: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Unscaled aerodynamic force per length, shape ``(3, m)``, times the width factor ``d(s)``
        (zero without flow)."""
        if self.aero is None:
            return np.zeros((3,) + y.shape[1:])
        d = self.coefficients(s)[6]
        return d * self.aero.per_length(y[_EZ].T, y[_EX].T, y[_EY].T).T

    def body_force(self, s: np.ndarray) -> np.ndarray:
        """The body force per length, ``(3, m)`` (or ``(3, 1)`` for a uniform rod)."""
        w = self.coefficients(s)[7]
        return self.body[:, None] * w

    # -- ODE -------------------------------------------------------------------------------------
    def rhs(self, s: np.ndarray, y: np.ndarray) -> np.ndarray:
        ex, ey, ez, n = y[_EX], y[_EY], y[_EZ], y[_N]
        kx, ky, tw = self.curvatures(s, y)
        fa = self.aero_force(s, y)
        dy = np.empty_like(y)
        dy[_R] = ez
        # Omega x e_i written out in the frame itself (e_x x e_y = e_z and cyclic).
        dy[_EX] = tw * ey - ky * ez
        dy[_EY] = kx * ez - tw * ex
        dy[_EZ] = ky * ex - kx * ey
        dy[_N] = -self.factor * (self.body_force(s) + fa)
        dy[_M] = np.cross(n, ez, axis=0)
        dy[_D] = self.factor * fa[0]
        return dy

    def jac(self, s: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``d rhs / d y``, shape ``(19, 19, m)``: exact for the elastic part, central differences
        of ``LoadAero.per_length`` for the aerodynamic part (keeps that law the single source)."""
        ex, ey, ez, n, m = y[_EX], y[_EY], y[_EZ], y[_N], y[_M]
        kx, ky, tw = self.curvatures(s, y)
        npts = y.shape[1]
        eye = np.eye(3)[:, :, None]
        lam, cy, eta = self.coefficients(s)[:3]
        J = np.zeros((N_STATE, N_STATE, npts))
        J[_R, _EZ] = eye
        # e_x' = tw e_y - ky e_z, with tw = tau0 + eta m.e_z and ky = ky0 + cy m.e_y
        J[_EX, _EY] = tw * eye - cy * _outer(ez, m)
        J[_EX, _EZ] = eta * _outer(ey, m) - ky * eye
        J[_EX, _M] = eta * _outer(ey, ez) - cy * _outer(ez, ey)
        # e_y' = kx e_z - tw e_x, with kx = kx0 + lam m.e_x
        J[_EY, _EX] = lam * _outer(ez, m) - tw * eye
        J[_EY, _EZ] = kx * eye - eta * _outer(ex, m)
        J[_EY, _M] = lam * _outer(ez, ex) - eta * _outer(ex, ez)
        # e_z' = ky e_x - kx e_y
        J[_EZ, _EX] = ky * eye - lam * _outer(ey, m)
        J[_EZ, _EY] = cy * _outer(ex, m) - kx * eye
        J[_EZ, _M] = cy * _outer(ex, ey) - lam * _outer(ey, ex)
        # m' = n x e_z
        J[_M, _N] = -_skew(ez)
        J[_M, _EZ] = _skew(n)
        if self.aero is not None:
            dfa = self._aero_jac(y) * self.coefficients(s)[6]  # (3, 9, m) with respect to [e_x, e_y, e_z]
            J[_N, 3:12] = -self.factor * dfa
            J[_D, 3:12] = self.factor * dfa[0]
        return J

    def _aero_jac(self, y: np.ndarray) -> np.ndarray:
        h = AERO_FD_STEP
        frame = y[3:12]  # e_x, e_y, e_z stacked, (9, m)
        npts = y.shape[1]
        # All 18 perturbed frames in one vectorised call of the law.
        pert = np.repeat(frame[None], 18, axis=0)  # (18, 9, m)
        for j in range(9):
            pert[2 * j, j] += h
            pert[2 * j + 1, j] -= h
        t = np.moveaxis(pert[:, 6:9], 1, -1)
        d1 = np.moveaxis(pert[:, 0:3], 1, -1)
        d2 = np.moveaxis(pert[:, 3:6], 1, -1)
        f = self.aero.per_length(t, d1, d2)  # (18, m, 3)
        df = (f[0::2] - f[1::2]) / (2.0 * h)  # (9, m, 3)
        return np.transpose(df, (2, 0, 1)).reshape(3, 9, npts)

    # -- boundary conditions ------------------------------------------------------------------
    def bc(self, ya: np.ndarray, yb: np.ndarray) -> np.ndarray:
        c = self.clamp
        return np.concatenate([
            ya[_R],
            ya[_EX] - c[0],
            ya[_EY] - c[1],
            ya[_EZ] - c[2],
            [ya[_D]],
            yb[_N] - self.factor * self.tip_force,
            yb[_M] - self.factor * self.tip_moment,
        ])

    def bc_jac(self, ya: np.ndarray, yb: np.ndarray):
        dya = np.zeros((N_STATE, N_STATE))
        dyb = np.zeros((N_STATE, N_STATE))
        dya[0:12, 0:12] = np.eye(12)
        dya[12, _D] = 1.0
        dyb[13:19, 12:18] = np.eye(6)
        return dya, dyb


def _unloaded_state(scene: Scene, s: np.ndarray) -> np.ndarray:
    """The exact unloaded rod: the frame turns at the constant material rate
    ``w = (kx0, ky0, tau0)`` from the clamp frame (straight and twisted when ``kx0 = ky0 = 0``),
    ``n = m = 0``. Shape ``(19, len(s))``. A profiled rod's is integrated (``_unloaded_profiled``)."""
    rod = scene.rod
    if not rod.uniform:
        return _unloaded_profiled(scene, s)
    w = np.array([rod.kx0, rod.ky0, rod.tau0])
    W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    a = float(np.linalg.norm(w))
    Q0 = scene.clamp_frame().T  # columns e_x, e_y, e_z
    y = np.zeros((N_STATE, s.size))
    for k, sk in enumerate(s):
        # Rodrigues for exp(s W) and for its integral, which gives the centreline exactly.
        if a * sk < 1e-8:
            expo = np.eye(3) + sk * W
            integ = sk * np.eye(3) + 0.5 * sk**2 * W
        else:
            expo = np.eye(3) + math.sin(a * sk) / a * W + (1 - math.cos(a * sk)) / a**2 * (W @ W)
            integ = (sk * np.eye(3) + (1 - math.cos(a * sk)) / a**2 * W
                     + (a * sk - math.sin(a * sk)) / a**3 * (W @ W))
        Q = Q0 @ expo
        y[_R, k] = Q0 @ integ[:, 2]
        y[_EX, k], y[_EY, k], y[_EZ, k] = Q[:, 0], Q[:, 1], Q[:, 2]
    return y


def _unloaded_profiled(scene: Scene, s: np.ndarray) -> np.ndarray:
    """The unloaded profiled rod: ``r' = e_z``, ``e_i' = Omega x e_i`` with the rest strains of
    ``s`` integrated from the clamp by an 8th-order Runge-Kutta method to 1e-13, one station
    interval at a time (the rest strains are smooth inside each)."""
    rod = scene.rod

    def rhs(si, z):
        ex, ey, ez = z[3:6], z[6:9], z[9:12]
        kx0, ky0 = (float(v[0]) for v in rod.natural_curvature(np.array([si])))
        tw = float(rod.twist_rate(np.array([si]))[0])
        return np.concatenate([ez, tw * ey - ky0 * ez, kx0 * ez - tw * ex, ky0 * ex - kx0 * ey])

    z = np.concatenate([np.zeros(3), scene.clamp_frame().ravel()])
    edges = np.unique(np.concatenate([[0.0, 1.0], rod.profile.breaks]))
    y = np.zeros((N_STATE, s.size))
    for a, b in zip(edges[:-1], edges[1:]):
        inside = (s >= a) & ((s < b) | (b == 1.0))
        sol = scipy.integrate.solve_ivp(rhs, (a, b), z, method="DOP853", rtol=1e-13, atol=1e-13,
                                        dense_output=True)
        if inside.any():
            y[:12, inside] = sol.sol(s[inside])
        z = sol.y[:, -1]
    return y


def _with_breaks(x: np.ndarray, model: "_RodBVP") -> np.ndarray:
    """The mesh ``x`` with a node on each of the profile's stations (where its coefficients'
    second derivatives jump), so that no collocation interval straddles one."""
    if model.uniform or model.rod.profile.breaks.size == 0:
        return x
    x = x.copy()
    fresh = []
    for b in model.rod.profile.breaks:
        j = int(np.argmin(np.abs(x - b)))
        if abs(x[j] - b) <= 1e-9:  # a node already there, up to round-off: put it exactly on the station
            x[j] = b
        else:
            fresh.append(b)
    return np.sort(np.concatenate([x, fresh]))


def _state_from_result(result: Result, model: _RodBVP) -> tuple[np.ndarray, np.ndarray]:
    """A 19-component guess from any ``Result``: its own BVP state when it has one, otherwise
    its positions and frames, with ``n`` and ``m`` integrated from the tip under the loads."""
    if result.bvp is not None:
        return result.bvp.s.copy(), result.bvp.y.copy()
    s_nodes = np.asarray(result.s_nodes, float)
    s_frames = np.asarray(result.s_frames, float)
    s = np.unique(np.concatenate([[0.0, 1.0], s_nodes]))
    y = np.zeros((N_STATE, s.size))
    for i in range(3):
        y[i] = np.interp(s, s_nodes, result.positions[:, i])
    frames = np.asarray(result.frames, float)
    for row in range(3):
        for i in range(3):
            y[3 + 3 * row + i] = np.interp(s, s_frames, frames[:, row, i])
    # Re-orthonormalise (polar factor) so the guess is a proper frame; pin the clamp.
    for k in range(s.size):
        u, _, vt = np.linalg.svd(y[3:12, k].reshape(3, 3))
        y[3:12, k] = (u @ vt).ravel()
    y[3:12, 0] = model.clamp.ravel()
    f = model.factor * model.body_force(s) + model.factor * model.aero_force(s, y)

    def from_tip(g):  # integral over [s, 1] by the trapezoid rule
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(s))])
        return cum[-1] - cum

    n = model.factor * model.tip_force[:, None] + np.array([from_tip(fi) for fi in f])
    y[_N] = n
    torque = np.cross(y[_EZ], n, axis=0)  # m' = -e_z x n, so m(s) = m(1) + int_s^1 e_z x n
    y[_M] = model.factor * model.tip_moment[:, None] + np.array([from_tip(t) for t in torque])
    fa = model.factor * model.aero_force(s, y)[0]
    y[_D] = from_tip(fa)[0] - from_tip(fa)
    return s, y


def solution_spline(result: Result) -> CubicHermiteSpline:
    """The BVP solution as a callable ``s -> y(s)`` of shape ``(19, len(s))``.

    It is the same C1 cubic Hermite interpolant that ``scipy.integrate.solve_bvp`` returns as
    ``sol.sol``, rebuilt from ``result.bvp`` (``BvpSolution``), so a result stays a plain data
    object while any field can still be read anywhere along the rod.
    """
    b = result.bvp
    return CubicHermiteSpline(b.s, b.y, b.yp, axis=1)


def strains_at(result: Result, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The BVP solution's ``kx, ky, tw`` at arclengths ``s`` (the constitutive law applied to the
    interpolated moment and frame, with the rod's rigidities and rest strains at ``s``)."""
    s = np.asarray(s, dtype=float)
    return _RodBVP(result.scene).curvatures(s, solution_spline(result)(s))


def _has_corners(model: _RodBVP) -> bool:
    """Whether the loads have the ribbon drag law's corner at ``cos psi = 0``."""
    aero = model.aero
    return (aero is not None and model.factor != 0.0 and aero.cauchy != 0.0
            and not aero.law.is_table and aero.law.cd_cos != 0.0)


def _corners(x: np.ndarray, y: np.ndarray, spline) -> np.ndarray:
    """Interior arclengths where ``c11 = e_x . e_X`` (hence ``cos psi``) changes sign, found as
    roots of the interpolant ``spline`` of the state ``y`` on the mesh ``x``."""
    c11 = y[3]
    out = []
    for i in np.nonzero(c11[:-1] * c11[1:] < 0.0)[0]:
        f = lambda s: float(spline(s)[3])  # noqa: E731
        if f(x[i]) * f(x[i + 1]) < 0.0:
            root = scipy.optimize.brentq(f, x[i], x[i + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps)
        else:  # the interpolant does not bracket what the nodes do (a far-off Newton iterate): the chord's root
            root = x[i] - c11[i] * (x[i + 1] - x[i]) / (c11[i + 1] - c11[i])
        out.append(root)
    out = np.array(out)
    # A corner at an end is no corner of the interior (psi0 = 90 deg starts on one).
    return out[(out > 1e-9) & (out < 1.0 - 1e-9)] if out.size else out


def _snap(x: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """The mesh ``x`` with a node on each corner: the nearest interior node is moved there when it
    is within a quarter of its intervals, otherwise a node is inserted."""
    x = x.copy()
    for c in corners:
        j = int(np.argmin(np.abs(x - c)))
        if x[j] == c:
            continue
        if 0 < j < x.size - 1 and abs(x[j] - c) < 0.25 * min(x[j] - x[j - 1], x[j + 1] - x[j]):
            x[j] = c
        else:
            x = np.sort(np.append(x, c))
    return x


def _refine(x: np.ndarray, rms: np.ndarray, tol: float) -> np.ndarray:
    """``solve_bvp``'s own refinement rule: one node in the middle of each interval with
    ``tol < r < 100 tol``, two nodes (at the thirds) where ``r >= 100 tol``."""
    h = np.diff(x)
    one = np.nonzero((rms > tol) & (rms < 100 * tol))[0]
    two = np.nonzero(rms >= 100 * tol)[0]
    new = [x, x[one] + 0.5 * h[one], x[two] + h[two] / 3.0, x[two] + 2.0 * h[two] / 3.0]
    return np.sort(np.concatenate(new))


# An accepted step's pair of intervals whose residuals are both below its tolerance over this is
# merged for the next step's start: the collocation's rms residual grows about h^3 (8x, measured)
# when h doubles, so a merged pair starts below a quarter of the tolerance.
COARSEN_MARGIN = 32.0


def _coarsened(sol, model: "_RodBVP", tol: float, n_mesh: int):
    """An accepted intermediate step's solution on a coarser mesh, the next step's start.

    A step's mesh is refined where its first Newton solves did not converge (a load step far from
    the start), and its residual then ends far below the tolerance there; carried on unchanged, the
    ramp's meshes only grow (to tens of thousands of nodes near a fold of the ramp). Here each pair
    of adjacent intervals with both residuals below ``tol / COARSEN_MARGIN`` loses its middle node,
    unless the merged interval would be longer than the initial mesh's ``1 / (n_mesh - 1)`` or the
    node is a profile's station; the values are the solution's own at the nodes kept."""
    x, r = sol.x, sol.rms_residuals
    h_max = 1.0 / (n_mesh - 1) * (1.0 + 1e-9)
    stations = np.zeros(0) if model.uniform else model.rod.profile.breaks
    keep = [0]
    i = 0
    while i < x.size - 1:
        if (i + 2 < x.size and r[i] < tol / COARSEN_MARGIN and r[i + 1] < tol / COARSEN_MARGIN
                and x[i + 2] - x[i] <= h_max and not np.any(np.abs(stations - x[i + 1]) <= 1e-9)):
            keep.append(i + 2)
            i += 2
        else:
            keep.append(i + 1)
            i += 1
    keep = np.asarray(keep)
    return x[keep], sol.y[:, keep], sol.yp[:, keep]


# The refinement loop gives up after this many Newton solves at one load factor.
MAX_REFINEMENTS = 40


def _solve_at_load(model: _RodBVP, guess_s, guess_y, guess_yp, tol: float, max_nodes: int):
    """``solve_bvp`` at one load factor, with the ribbon drag law's corners kept on mesh nodes.

    The ribbon's ``C_D = 1.37 |cos psi| + 0.05`` has a corner where ``cos psi`` (that is
    ``c11 = e_x . e_X``) changes sign, so the load, and ``n''``, jump in slope there. Inside a
    collocation interval such a corner leaves a residual of order ``h`` times the jump that
    refinement cannot remove (the corner moves with the solution); ``solve_bvp`` then piles up
    nodes around it and fails at ``tol = 1e-8`` although the solution is fine. So the mesh
    refinement is driven from here: each ``solve_bvp`` call gets ``max_nodes`` equal to its mesh
    size, which makes it one Newton solve and one residual estimate on that mesh (status 0 when
    every interval meets ``tol``, else status 1, 2 or 3); between calls, the intervals scipy
    flags are refined by scipy's own rule and a node is put on each corner of the current
    solution. The result is scipy's verdict on the last mesh.

    Returns ``(sol, iterations, corners)``; ``sol.status`` may be 1 also when ``max_nodes`` or
    ``MAX_REFINEMENTS`` is reached.
    """
    spline = CubicHermiteSpline(guess_s, guess_y, guess_yp, axis=1)
    x = guess_s.copy()
    corners = np.zeros(0)
    if _has_corners(model):
        corners = _corners(guess_s, guess_y, spline)
        x = _snap(x, corners)
    x = _with_breaks(x, model)
    y = spline(x)
    iterations = 0
    previous = np.inf
    for _ in range(MAX_REFINEMENTS):
        # A load step too large for Newton sends its iterates far off, where the rod's functions
        # overflow: scipy then fails the solve (status 1 or 2) and the continuation shortens the
        # step, so numpy's warnings on the way say nothing the result does not.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            sol = scipy.integrate.solve_bvp(
                model.rhs, model.bc, x, y, fun_jac=model.jac, bc_jac=model.bc_jac,
                tol=tol, max_nodes=min(x.size, int(max_nodes)),
            )
        iterations += int(sol.niter)
        if not (np.all(np.isfinite(sol.y)) and np.all(np.isfinite(sol.rms_residuals))):
            # Refining cannot help a Newton solve that ran off: a smaller load step can.
            sol.status, sol.message = 2, "the Newton iterate is not finite"
            return sol, iterations, corners
        if sol.status != 1:
            return sol, iterations, corners
        worst = float(np.max(sol.rms_residuals))
        if worst > RESOLVED_RESIDUAL and worst > 0.5 * previous:
            # Newton is not converging on this mesh and refining did not help: a finer mesh
            # would only make the next failure dearer. A smaller load step is the remedy.
            sol.message = (f"{sol.message} (refinement stopped: the largest residual "
                           f"{worst:.2e} is not decreasing; Newton does not converge)")
            return sol, iterations, corners
        previous = worst
        new_x = _refine(sol.x, sol.rms_residuals, tol)
        if _has_corners(model):
            corners = _corners(sol.x, sol.y, sol.sol)
            new_x = _snap(new_x, corners)
        new_x = _with_breaks(new_x, model)
        if new_x.size > max_nodes:
            return sol, iterations, corners
        x, y = new_x, sol.sol(new_x)
    sol.message = (f"{sol.message} (the refinement loop stopped after {MAX_REFINEMENTS} "
                   f"solves without meeting the tolerance)")
    return sol, iterations, corners


def solve_bvp(
    scene: Scene,
    *,
    n_mesh: int = 201,
    tol: float = 1e-8,
    max_nodes: int = 20000,
    continuation: int | None = None,
    initial: Result | None = None,
) -> Result:
    """Static equilibrium of the Kirchhoff rod of ``scene`` by collocation (docs/physics.md, "Equilibrium").

    Parameters
    ----------
    scene : Scene
        Rod, clamp incidence and loads (``LoadBody``, ``LoadAero``, ``LoadTipForce``,
        ``LoadTipMoment``).
    n_mesh : int
        Nodes of the uniform initial mesh, and points of the uniform grid on which the returned
        fields are given.
    tol : float
        ``solve_bvp``'s tolerance on the relative rms residual of the collocation in each mesh
        interval (also its boundary-condition tolerance).
    max_nodes : int
        Largest mesh the refinement may build.
    continuation : int or None
        How to reach the full load, all loads scaled by one factor ramped from 0 to 1. ``None``
        (automatic): solve at full load first; if that fails, ramp from the unloaded rod, halving
        the step after each failure and doubling it after two successes in a row. ``k``: ramp
        from the unloaded rod in steps of ``1/k`` (halved after a failure, never above ``1/k``).
        Either way the ramp gives up below a step of ``MIN_STEP``.
    initial : Result, optional
        Guess for the first solve when that solve is at full load (``continuation`` ``None`` or
        1), e.g. the equilibrium of a neighbouring scene. Its BVP solution (``result.bvp``) is used when
        present; otherwise its positions and frames, with ``n`` and ``m`` integrated from the tip.
        Default: the unloaded rod (straight and naturally twisted).

    Returns
    -------
    Result
        ``method = "bvp"``. The fields (``positions``, ``frames``, ``kx``...) are evaluated with
        the collocation interpolant on a uniform grid of ``n_mesh`` points,
        ``s_nodes = s_frames = s``; ``n`` is the number of nodes of the final collocation mesh.
        ``root_force, root_moment`` are ``n(0), m(0)``; ``drag`` is ``D(1)`` from the extra ODE
        component; ``residual`` the largest relative rms residual of the final solve;
        ``iterations`` the number of Newton solves (``solve_bvp``'s ``niter``) over all meshes
        and load factors, failed ones included. ``bvp`` holds the collocation solution
        (``BvpSolution``). ``converged`` is true only when the solve at load factor 1 ended with
        scipy's status 0.
    """
    t_start = time.perf_counter()
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a Scene, got {type(scene).__name__}")
    n_mesh = check_int("n_mesh", n_mesh, 3)
    max_nodes = check_int("max_nodes", max_nodes, 1)
    tol = check_tol("tol", tol)
    if tol < BVP_TOL_FLOOR:
        raise ValueError(f"tol must be >= {BVP_TOL_FLOOR:.2g} for the BVP (scipy's collocation takes no tighter: "
                         f"100 eps), got {tol!r}")
    if continuation is None:
        max_step = step = 1.0
    else:
        max_step = step = 1.0 / check_int("continuation", continuation, 1)

    run = _continuation(scene, n_mesh, tol, max_nodes, step, max_step, initial)
    sol, model, factor, steps = run.sol, run.model, run.factor, run.steps
    converged, iterations, corners = run.converged, run.iterations, run.corners
    status = int(sol.status)
    if converged:
        reason = f"solve_bvp status 0: {sol.message}"
    else:
        reason = (f"solve_bvp status {status}: {sol.message} (at load factor "
                  f"{steps[-1]['factor']:.6g}; last converged load factor {factor:.6g})")
    res = _make_result(scene, model, sol, n_mesh, converged, reason, iterations, tol)
    res.bvp.corners, res.bvp.load_factor, res.bvp.steps = corners, factor, steps
    res.bvp.status, res.bvp.message = status, sol.message
    res.add_stage("bvp", time.perf_counter() - t_start, iterations)
    return res


@dataclass
class _Continuation:
    sol: object
    model: _RodBVP
    factor: float
    steps: list
    iterations: int
    converged: bool
    corners: np.ndarray


def _continuation(scene, n_mesh, tol, max_nodes, step, max_step, initial) -> _Continuation:
    """All loads ramped by one factor from the unloaded rod (or the full load first) to 1; each step
    solved from the last accepted one, halved after a failure and doubled after two successes."""
    s0 = np.linspace(0.0, 1.0, n_mesh)
    y0 = _unloaded_state(scene, s0)
    accepted = (s0, y0, _RodBVP(scene, 0.0).rhs(s0, y0))
    factor, steps, iterations = 0.0, [], 0
    first, converged, last_ok = True, False, True
    while True:
        target = 1.0 if factor + step >= 1.0 - 1e-12 else factor + step
        model = _RodBVP(scene, target)
        guess = accepted
        if first and initial is not None and target == 1.0:
            gs, gy = _state_from_result(initial, model)
            guess = (gs, gy, model.rhs(gs, gy))
        first = False
        step_tol = tol if target == 1.0 else max(tol, INTERMEDIATE_TOL)
        sol, its, corners = _solve_at_load(model, *guess, step_tol, max_nodes)
        iterations += its
        steps.append(dict(factor=target, status=int(sol.status), niter=its, nodes=int(sol.x.size),
                          residual=float(np.max(sol.rms_residuals))))
        if sol.status == 0:
            factor = target
            accepted = (sol.x, sol.y, sol.yp) if factor == 1.0 else _coarsened(sol, model, step_tol, n_mesh)
            if factor == 1.0:
                converged = True
                break
            if last_ok:
                step = min(2.0 * step, max_step)
            last_ok = True
        else:
            if sol.status == 1 and steps[-1]["residual"] < RESOLVED_RESIDUAL:
                # Newton converged but the mesh may not grow enough: the tolerance needs more
                # nodes than allowed, and a smaller load step would not change that.
                break
            step = 0.5 * step
            last_ok = False
            if step < MIN_STEP:
                break
    return _Continuation(sol, model, factor, steps, iterations, converged, corners)


def _make_result(scene: Scene, model: _RodBVP, sol, n_mesh: int, converged: bool, reason: str,
                 iterations: int, tol: float) -> Result:
    s = np.linspace(0.0, 1.0, n_mesh)
    y = sol.sol(s)
    frames = np.stack([y[_EX].T, y[_EY].T, y[_EZ].T], axis=1)  # (K, 3, 3), rows e_x, e_y, e_z
    kx, ky, tw = model.curvatures(s, y)
    kappa_t = np.hypot(kx, ky)
    psi = np.arctan2(-y[_EY][0], y[_EX][0])
    mesh_frames = np.stack([sol.y[_EX].T, sol.y[_EY].T, sol.y[_EZ].T], axis=1)
    gram = np.einsum("kij,klj->kil", mesh_frames, mesh_frames) - np.eye(3)
    root_moment = sol.y[_M, 0].copy()
    return Result(
        method="bvp",
        status=Status.CONVERGED if converged else Status.FAILED,
        reason=reason,
        iterations=int(iterations),
        residual=float(np.max(sol.rms_residuals)),
        floor=0.0,
        tol=float(tol),
        wall_time_s=0.0,
        n=int(sol.x.size),
        s_nodes=s,
        positions=y[_R].T.copy(),
        s_frames=s,
        frames=frames,
        s=s,
        kx=kx,
        ky=ky,
        twist=tw,
        kappa_t=kappa_t,
        psi=psi,
        root_force=sol.y[_N, 0].copy(),
        root_moment=root_moment,
        root_bending_moment=bending_moment(root_moment, scene.clamp_frame()),
        drag=float(sol.y[_D, -1]),
        tip=sol.y[_R, -1].copy(),
        curvature_nodes=curvature_nodes(s, kappa_t),
        max_strain=0.0,
        scene=scene,
        bvp=BvpSolution(sol.x.copy(), sol.y.copy(), sol.yp.copy(), float(np.max(np.abs(gram)))),
    )


# ---------------------------------------------------------------------------------------------
# Self-weight buckling of the upright rod
# ---------------------------------------------------------------------------------------------

def _cheb(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev points ``x_j = cos(pi j / N)`` and the differentiation matrix (Trefethen 2000,
    *Spectral Methods in MATLAB*, ch. 6)."""
    j = np.arange(N + 1)
    x = np.cos(np.pi * j / N)
    c = np.where((j == 0) | (j == N), 2.0, 1.0) * (-1.0) ** j
    dx = x[:, None] - x[None, :]
    D = np.outer(c, 1.0 / c) / (dx + np.eye(N + 1))
    D -= np.diag(D.sum(axis=1))
    return x, D


def _buckling_eigenvalue(rod: RodParams, psi0: float, N: int) -> float:
    """Smallest ``|W|`` of the linearised problem on ``N + 1`` Chebyshev points.

    Collocation of ``theta' = A mu`` (boundary row ``theta(0) = 0``) and ``mu' = W F(s) theta``
    (boundary row ``mu(1) = 0``), with ``F(s) = int_s^1 w`` the axial force per unit ``W``
    (``1 - s`` for a uniform rod). The first is free of ``W``, so ``theta = G mu`` with
    ``G = Dt^-1 A``, and the second becomes ``Dm mu = W F G mu``: a standard eigenproblem for
    ``1/W`` of size ``2 (N + 1)`` with no spurious infinite eigenvalues.
    """
    x, Dx = _cheb(N)
    s = 0.5 * (1.0 - x)  # s = 0 at j = 0, s = 1 at j = N
    D = -2.0 * Dx
    phi = psi0 + rod.twist_angle(s)
    c, sn = np.cos(phi), np.sin(phi)
    stiff = rod.rigidities(s)
    cx, cy = 1.0 / stiff[:, 0], 1.0 / stiff[:, 1]  # 1/(EI)_x = lam and 1/(EI)_y = 1 when uniform
    # A = cx e_x e_x^T + cy e_y e_y^T restricted to the X-Y plane, with e_x = (c, s), e_y = (-s, c).
    a11 = cx * c * c + cy * sn * sn
    a12 = (cx - cy) * c * sn
    a22 = cx * sn * sn + cy * c * c
    if rod.profile is None or not rod.profile.has("w"):
        axial = 1.0 - s
    else:
        axial = np.zeros_like(s)
        inner = s < 1.0
        axial[inner] = rod.profile.mean("w", s[inner], np.ones(inner.sum())) * (1.0 - s[inner])
    P = N + 1
    Z = np.zeros((P, P))
    Dt, Dm = D.copy(), D.copy()
    Dt[0] = 0.0
    Dt[0, 0] = 1.0  # theta(0) = 0
    Dm[N] = 0.0
    Dm[N, N] = 1.0  # mu(1) = 0
    A = np.block([[np.diag(a11), np.diag(a12)], [np.diag(a12), np.diag(a22)]])
    A[[0, P]] = 0.0  # the boundary rows of the theta equations have no right-hand side
    Dt2 = np.block([[Dt, Z], [Z, Dt]])
    Dm2 = np.block([[Dm, Z], [Z, Dm]])
    w = np.diag(np.concatenate([axial, axial]))
    w[[N, P + N]] = 0.0  # nor those of the mu equations
    G = np.linalg.solve(Dt2, A)
    K = np.linalg.solve(Dm2, w @ G)  # K mu = (1/W) mu
    inv = np.linalg.eigvals(K)
    real = inv[np.abs(inv.imag) <= 1e-8 * np.abs(inv)].real
    neg = real[real < 0]
    if neg.size == 0:
        raise RuntimeError("no buckling eigenvalue found")
    return float(1.0 / np.max(np.abs(neg)))


def critical_weight_bvp(rod: RodParams, *, psi0_deg: float = 0.0) -> float:
    """Self-weight buckling load ``|W_cr|`` of the upright, straight, naturally twisted rod.

    About the straight state (``r = s e_Z``, frame turning by ``tau0 s`` about ``e_Z``,
    ``n = W (1 - s) e_Z`` under ``f = W e_Z``, ``m = 0``) a small rotation ``theta(s)`` of the
    frame and a small moment ``mu(s)`` obey (the force perturbation vanishes: the load is dead and
    ``n(1) = 0``)::

        theta' = lam (mu.e_x) e_x + (mu.e_y) e_y + eta (mu.e_z) e_z
        mu'    = W (1 - s) (theta - (theta.e_Z) e_Z)
        theta(0) = 0,  mu(1) = 0

    The ``e_Z`` components decouple (``mu_Z`` is constant, hence zero), which is why ``eta`` and
    ``psi0`` (a rigid rotation of the whole problem about ``e_Z``) do not change ``W_cr``. The
    in-plane eigenproblem (4 unknowns) is solved by Chebyshev collocation, doubling the points
    until the smallest eigenvalue changes by less than 1e-10 relative (spectral convergence makes
    it then good to ~1e-12, the round-off level). ``tau0 = 0``, ``lam <= 1`` gives
    Greenhill's ``7.8373`` (``theta'' + |W| (1 - s) theta = 0`` about the easy axis).

    Parameters
    ----------
    rod : RodParams
        Its natural curvatures must be zero (otherwise the rest state is not straight).
    psi0_deg : float
        Root incidence; kept for symmetry with the scenes, it does not change the result.

    Returns
    -------
    float
        The smallest ``|W|`` (``W < 0``: weight toward the clamp) at which the straight state
        has a nontrivial neighbour.
    """
    if not isinstance(rod, RodParams):
        raise ValueError(f"rod must be a RodParams, got {type(rod).__name__}")
    if not rod.straight:
        raise ValueError("critical_weight_bvp needs a straight rest state (kx0 = ky0 = 0, no kappa0 column)")
    turns = rod.largest_twist_rate_deg() / 360.0
    if turns > CRITICAL_TURNS_MAX:
        raise ValueError(f"critical_weight_bvp resolves natural twist rates up to {360 * CRITICAL_TURNS_MAX:g} deg per "
                         f"length ({CRITICAL_TURNS_MAX} turns: its collocation grows with the turns), got "
                         f"{rod.largest_twist_rate_deg():g}")
    psi0 = turn_radians(check_finite("psi0_deg", psi0_deg))
    prev = None
    # The eigenfunction turns with the twist, so start with enough points per turn.
    N = 24 + 8 * int(math.radians(rod.largest_twist_rate_deg()) / (2 * math.pi))
    # A profile's interpolant has jumps in its second derivative at the stations, which leaves
    # Chebyshev collocation algebraic (measured: about N^-3) instead of spectral; its answer is
    # then converged to PROFILED_TOL.
    tol = 1e-10 if rod.uniform else PROFILED_TOL
    for _ in range(6):
        val = _buckling_eigenvalue(rod, psi0, N)
        if prev is not None and abs(val - prev) <= tol * abs(val):
            return val
        prev = val
        N *= 2
    raise RuntimeError(f"buckling eigenvalue did not converge to {tol:g} relative (last {prev}, N = {N // 2})")


PROFILED_TOL = 1e-7
# The most turns of natural twist (per unit length) the critical-weight collocation takes on: its
# points start at 24 + 8 per turn and double, and 20 turns (7200 deg) takes seconds.
CRITICAL_TURNS_MAX = 20
