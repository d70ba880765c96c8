"""Self-weight buckling of the upright, naturally twisted discrete rod (the paper's Fig. 2b).

Method
------
Under the body force ``f = W e_Z`` (``W < 0``: an upright plant under its own weight; here
``W`` is written as the positive magnitude ``|W|`` and the load is ``-|W| e_Z``) the straight,
naturally twisted rod is an equilibrium for every ``|W|``: on the discrete rod it is the
straight state of ``rod.straight_state`` with each edge shortened by its axial force,
``EA eps_j = -|W| (1 - s_{j+1/2})`` (the stretching penalty of ``elastic/stretch.py``; the load
above edge ``j`` is exactly ``1 - s_{j+1/2}`` with the kernels' Voronoi weights). Bending and
twisting forces vanish there, so the state is exact to round-off; its residual is reported.

Its stability is the sign of the lowest eigenvalue of the stiffness ``K(|W|) = -dF/dq`` at that
state, ``q = (x_1, theta_0, ..., x_N, theta_{N-1})``, built by ``newton.py``'s coloured
central-difference Jacobian of the same Warp force kernels the solvers use. The weight is a
dead (conservative) load, so ``K`` is symmetric up to the differencing error (about 1e-11 of
its largest entry, reported); its symmetric part is used. The rod is clamped: there is no
rigid or zero mode, and the lowest eigenvalue at ``W = 0`` is checked to be positive.

``K`` decreases with ``|W|`` (the geometric stiffness of a compressed column is negative
semi-definite), so the lowest eigenvalue crosses zero once, at ``|W_cr|``. A predictor (Newton
steps on the few lowest eigenvalues of ``K(|W|)``, their slopes by Hellmann-Feynman with
``dK/d|W| ~ (K(W_1) - K(0)) / W_1``) gives a first estimate; a bracket of +-0.2 % around it is
widened until the sign changes and Brent's method refines it to ``rtol``. Each evaluation of
the lowest eigenvalue is a banded estimate (``eig_banded``) refined by shifted inverse
iteration and a Rayleigh quotient: the stretching and stiff-axis entries of ``K`` are ~1e11 times
its soft eigenvalue at N = 200, where the banded solver alone is noisy at 1e-4 of ``W_cr``.

The differencing step is ``EPS_REL = 3e-7`` (of an edge length; radians), smaller than
``newton.py``'s 1e-5: the soft eigenvalue is ~N^4 times smaller than the stiff entries, and the
central difference's O(eps^2) truncation of the stiff terms shifted ``W_cr`` by ~1e-5 at N = 200
with 1e-5 (measured; ``docs/buckling.md``).

The relative critical length follows the paper (Section 3.2): ``L_r = L_cr / L_cr,0 =
(W_cr / W_cr,0)^(1/3)``, where ``W_cr,0`` is the untwisted rod (same ``lambda``, ``eta``) buckling
in its plane of least resistance, Greenhill's ``7.8373`` in the continuum for any
``lambda <= 1``. Here ``W_cr,0`` is the *discrete* rod's own ``tau0 = 0`` value at the same ``N``
(and the same stretching penalty), so that ``L_r = 1`` exactly at ``tau0 = 0`` and the
discretisation error common to both (second order in ``1/N``) drops out of the ratio.
It does not cancel entirely: the error's coefficient depends on the twist (``docs/buckling.md``
tabulates both). ``L_r_greenhill`` divides by the continuum constant instead.

Why ``eta`` does not matter: at the straight state the twist angles decouple from the
centreline at linear order (bending-twist coupling terms are proportional to the curvature,
zero there, and the reference twist changes only at second order), so ``K`` is block diagonal
and ``GJ`` only sets the torsion block, whose eigenvalues do not depend on ``W``. The one way
``eta`` enters the discrete rod is the stretching penalty ``EA = max((EI)_x, (EI)_y, GJ) / h^2``
when ``GJ`` is the largest rigidity (``lambda > eta``): the straight state's compression changes,
by O(W/EA) = O(h^2).

Post-buckling (``post_buckling``): past ``|W_cr|`` the straight state is unstable and a bent
equilibrium branches off (a supercritical pitchfork). A Newton solve started next to the
straight state would go back to it (Newton does not care about stability), so the start is
followed out along the unstable eigenvector by amplitude-controlled continuation (an extra
force along the mode holds the amplitude; the bent state is where that force vanishes), and the
package's Newton polishes it, with a FIRE relaxation as fall-back; ``method="dr"`` relaxes from the straight state plus
``imperfection`` times the mode instead (damped motion settles on a stable state) and Newton
polishes the result. Each equilibrium's stability is checked by the lowest eigenvalue of its
stiffness.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.special

from dersim.loads import LoadBody
from dersim.params import RodParams, Scene, check_finite, check_positive
from dersim.rod import STRETCH_FACTOR, RodStateHost, rod_coeffs, straight_state

__all__ = [
    "GREENHILL",
    "BucklingResult",
    "PostBucklingPoint",
    "PostBucklingResult",
    "critical_weight",
    "critical_weights",
    "post_buckling",
    "convergence_study",
    "lowest_eigenvalue",
    "straight_equilibrium",
    "stiffness_matrix",
    "residual_floor",
]


def _greenhill() -> float:
    """Greenhill's constant ``(9/4) j^2``, ``j`` the first zero of ``J_{-1/3}``.

    For the tangent angle, ``theta'' + |W| (1 - s) theta = 0`` with ``theta(0) = 0`` (clamp) and
    ``theta'(1) = 0`` (free top) is solved by ``theta ~ sqrt(1-s) J_{-1/3}((2/3) sqrt(|W|) (1-s)^{3/2})``
    (the ``J_{-1/3}`` branch has ``theta' = 0`` at the top); ``theta(0) = 0`` puts the argument at
    ``s = 0`` on the first zero of ``J_{-1/3}``.
    """
    j = scipy.optimize.brentq(lambda x: scipy.special.jv(-1.0 / 3.0, x), 1.0, 2.5, xtol=1e-15)
    return 2.25 * j * j


GREENHILL = _greenhill()  # 7.837347...: |W_cr| of the untwisted column about its easy axis

# Central-difference steps (of an edge length, and radians). newton.py's 1e-5 is right for a
# Newton step but not for the soft eigenvalue: the O(eps^2) truncation of the stiff stretching and
# stiff-axis terms shifted W_cr at N = 200 by -2.6e-4 (lambda = 0.0022, 360 deg) and 1.5e-6
# (lambda = 0.16, untwisted) (docs/buckling.md); at 3e-7 it is below the round-off floor for N <= 200.
EPS_REL = 3e-7
BRACKET_START = 2e-3  # half-width of the first bracket around the predicted W_cr, relative
MAX_BRACKET_STEPS = 40


# ---------------------------------------------------------------------------------------------
# The straight equilibrium and its stiffness
# ---------------------------------------------------------------------------------------------

def _weight_scene(rod: RodParams, psi0_deg: float) -> Scene:
    """The rod under a unit downward body force; the kernels' load factor sets ``|W|``."""
    return Scene(rod=rod, psi0_deg=psi0_deg, loads=(LoadBody.weight(-1.0),))


class _Straight:
    """One discrete rod's straight equilibrium under ``|W|`` and its stiffness ``K(|W|)``."""

    def __init__(self, rod: RodParams, n: int, psi0_deg: float = 0.0, device=None,
                 stretch_factor: float = STRETCH_FACTOR):
        from dersim.newton import _Forces

        if rod.kx0 != 0.0 or rod.ky0 != 0.0:
            raise ValueError("buckling needs kx0 = ky0 = 0 (a straight rest state)")
        self.rod = rod
        self.n = int(n)
        self.h = 1.0 / self.n
        self.psi0_deg = float(psi0_deg)
        self.scene = _weight_scene(rod, psi0_deg)
        self.ea = float(rod_coeffs(self.scene, self.n, stretch_factor=stretch_factor).ea)
        self.forces = _Forces([self.scene], self.n, device, stretch_factor)
        self.base = straight_state(self.scene, self.n)
        self.eps_x, self.eps_t = EPS_REL * self.h, EPS_REL
        self.evaluations = 0  # stiffness builds
        self.max_residual = 0.0  # largest normalised force imbalance of the straight states
        self.max_asymmetry = 0.0  # largest |K - K^T| over max |K|

    def state(self, W: float) -> RodStateHost:
        """The straight equilibrium under ``-|W| e_Z``: edges shortened by their axial force."""
        st = self.base.copy()
        s_mid = (np.arange(self.n) + 0.5) * self.h
        tension = -W * (1.0 - s_mid)
        st.x[1:, 2] = np.cumsum(self.h * (1.0 + tension / self.ea))
        return st

    def forces_at(self, W: float, X: np.ndarray, T: np.ndarray, st: RodStateHost) -> np.ndarray:
        """Forces ``(copies, N, 4)`` at the states ``X (copies, N+1, 3)``, ``T (copies, N)``."""
        F, _ = self.forces(np.array([0]), X[None], T[None], st.ref1[None], st.tang[None], st.mref[None],
                           np.array([float(W)]))
        return F[0]

    def stiffness(self, W: float, st: RodStateHost | None = None) -> np.ndarray:
        """Dense symmetric part of ``K = -dF/dq`` at ``st`` (by default the straight state)."""
        from dersim.newton import BAND, _band, _colour_perturb, _residual

        st = self.state(W) if st is None else st
        X, T = _colour_perturb(st.x[None], st.theta[None], self.eps_x, self.eps_t)
        F = self.forces_at(W, X[0], T[0], st)
        self.evaluations += 1
        res, _ = _residual(F[0], max(1.0, abs(W)) * self.h)
        self.max_residual = max(self.max_residual, res)
        ab = _band(F[1:] - F[:1], self.eps_x, self.eps_t, self.n)
        K = _dense_from_band(ab, BAND)
        scale = np.abs(K).max()
        if scale > 0:
            self.max_asymmetry = max(self.max_asymmetry, float(np.abs(K - K.T).max() / scale))
        return 0.5 * (K + K.T)

    def lowest(self, W: float, st: RodStateHost | None = None, vectors: bool = False):
        """Lowest eigenvalue of the symmetric stiffness, per unit length (``lambda_min / h``).

        The banded eigensolver's estimate is only accurate to about ``1e-16 max|K|`` (the
        stretching and stiff-axis entries are ~1e11 times the soft eigenvalue at N = 200), so
        the eigenpair is refined by shifted inverse iteration (banded LU) and the eigenvalue
        taken as the Rayleigh quotient of the refined vector: ten times less noisy.
        """
        from dersim.newton import BAND

        S = self.stiffness(W, st)
        w = scipy.linalg.eig_banded(_upper_band(S, BAND), select="i", select_range=(0, 1), eigvals_only=True,
                                    check_finite=False)
        lam = float(w[0])
        gap = float(w[1] - w[0])
        x = np.random.default_rng(12345).standard_normal(S.shape[0])
        # Shift just below the estimate: the lowest eigenvalue is the nearest to it by far.
        sigma = lam - 1e-3 * gap
        ab = _general_band(S, BAND)
        ab[BAND] -= sigma
        for _ in range(4):
            try:
                y = scipy.linalg.solve_banded((BAND, BAND), ab, x, check_finite=False)
            except (np.linalg.LinAlgError, ValueError):
                break
            if not np.all(np.isfinite(y)):
                break
            x = y / np.linalg.norm(y)
        lam = float(x @ (S @ x))
        if vectors:
            return lam / self.h, x
        return lam / self.h


def _dense_from_band(ab: np.ndarray, bw: int) -> np.ndarray:
    """The matrix whose ``solve_banded`` storage is ``ab`` (``ab[bw + i - j, j] = K[i, j]``)."""
    m = ab.shape[1]
    r = np.arange(ab.shape[0])[:, None]
    j = np.broadcast_to(np.arange(m)[None, :], ab.shape)
    i = j + r - bw
    ok = (i >= 0) & (i < m)
    K = np.zeros((m, m))
    K[i[ok], j[ok]] = ab[ok]
    return K


def _general_band(S: np.ndarray, bw: int) -> np.ndarray:
    """``solve_banded`` storage of a matrix with half-bandwidth ``bw``."""
    m = S.shape[0]
    ab = np.zeros((2 * bw + 1, m))
    for d in range(-bw, bw + 1):
        if d >= 0:
            ab[bw - d, d:] = np.diagonal(S, d)
        else:
            ab[bw - d, :m + d] = np.diagonal(S, d)
    return ab


def _upper_band(S: np.ndarray, bw: int) -> np.ndarray:
    """Upper band storage of a symmetric matrix for ``scipy.linalg.eig_banded``."""
    m = S.shape[0]
    band = np.zeros((bw + 1, m))
    for d in range(bw + 1):
        band[bw - d, d:] = np.diagonal(S, d)
    return band


def _mode_arrays(v: np.ndarray, n: int):
    """Node displacements ``(N+1, 3)`` (clamp node zero) and edge angles ``(N,)`` of a DOF vector,
    scaled so that the largest lateral (perpendicular to ``e_Z``) nodal displacement is 1 and the
    tip's lateral displacement points along ``+X`` as far as the sign allows."""
    q = np.asarray(v, dtype=float).reshape(n, 4)
    disp = np.vstack([np.zeros(3), q[:, :3]])
    dtheta = q[:, 3].copy()
    lateral = np.hypot(disp[:, 0], disp[:, 1])
    scale = lateral.max()
    if scale <= 0.0:
        scale = np.abs(q).max() or 1.0
    k = int(np.argmax(lateral))
    ref = disp[k, 0] if abs(disp[k, 0]) >= abs(disp[k, 1]) else disp[k, 1]
    sign = -1.0 if ref < 0 else 1.0
    return sign * disp / scale, sign * dtheta / scale


# ---------------------------------------------------------------------------------------------
# Critical weight
# ---------------------------------------------------------------------------------------------

@dataclass
class BucklingResult:
    """The self-weight buckling load of one discrete rod and its mode.

    Attributes
    ----------
    W_cr : float
        ``|W_cr|``, the positive magnitude of the critical weight (the load is ``W_cr (-e_Z)``).
    W_cr0 : float
        The same discrete rod (same ``lambda``, ``eta``, ``N``) without twist: the denominator
        of ``L_r``.
    L_r : float
        ``(W_cr / W_cr0)^(1/3)``, the paper's relative critical length.
    L_r_greenhill : float
        ``(W_cr / 7.8373)^(1/3)``, relative to the continuum Greenhill value instead.
    n : int
        Edges of the discrete rod.
    rod : RodParams
    psi0_deg : float
    converged : bool
        Whether ``W_cr`` was bracketed and refined to ``rtol``.
    reason : str
    lowest_eigenvalue_W0 : float
        Lowest eigenvalue of ``K(0)`` per unit length (positive: the clamped rod has no zero mode).
    mode_s_nodes, mode_displacement : (N+1,), (N+1, 3)
        The lowest eigenvector at ``W_cr``: nodal displacements (the clamp node is fixed),
        scaled so the largest lateral displacement is 1.
    mode_s_edges, mode_theta : (N,), (N,)
        Its edge-angle part, same scaling (radians per unit lateral displacement).
    mode_lateral : (N+1,)
        ``hypot`` of the displacement's ``X`` and ``Y`` components.
    mode_plane_deg : (N+1,)
        Direction of the lateral displacement in the ``X-Y`` plane, degrees from ``e_X``.
    bracket : (float, float)
        The bracket Brent's method refined.
    bracket_steps : int
        Bracket widenings needed after the linear prediction.
    iterations : int
        Brent iterations.
    evaluations : int
        Stiffness builds (each one Warp launch of ``1 + 40`` perturbed rods and one banded eigenvalue).
    W_predicted : float
        The linear predictor's estimate.
    max_residual : float
        Largest normalised force imbalance of the straight states used (exactness check).
    max_asymmetry : float
        Largest ``|K - K^T|`` over ``max |K|`` (the load is conservative: round-off only).
    max_strain : float
        Axial strain at the clamp at ``W_cr`` (the penalty's compression).
    wall_time_s : float
        For this rod, including ``W_cr0`` when it had to be computed.
    """

    W_cr: float
    W_cr0: float
    L_r: float
    L_r_greenhill: float
    n: int
    rod: RodParams
    psi0_deg: float
    converged: bool
    reason: str
    lowest_eigenvalue_W0: float
    mode_s_nodes: np.ndarray
    mode_displacement: np.ndarray
    mode_s_edges: np.ndarray
    mode_theta: np.ndarray
    mode_lateral: np.ndarray
    mode_plane_deg: np.ndarray
    bracket: tuple
    bracket_steps: int
    iterations: int
    evaluations: int
    W_predicted: float
    max_residual: float
    max_asymmetry: float
    max_strain: float
    wall_time_s: float
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready: arrays become lists, the rod its fields."""
        out = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                value = value.tolist()
            elif isinstance(value, RodParams):
                value = {k: getattr(value, k) for k in value.__dataclass_fields__}
                value["section"] = value["section"].value
            elif isinstance(value, tuple):
                value = [float(v) for v in value]
            elif isinstance(value, (np.floating, np.integer, np.bool_)):
                value = value.item()
            out[name] = value
        return out

    def summary(self) -> str:
        status = "converged" if self.converged else "NOT converged"
        r = self.rod
        return (
            f"buckling n={self.n}, lambda={r.lam:g}, eta={r.eta:g}, tau0={r.twist_deg:g} deg: {status} "
            f"({self.reason})\n"
            f"  |W_cr| = {self.W_cr:.8g}   (untwisted, same n: {self.W_cr0:.8g}; Greenhill {GREENHILL:.6f})\n"
            f"  L_r = {self.L_r:.6f}   (against Greenhill: {self.L_r_greenhill:.6f})\n"
            f"  {self.iterations} Brent iterations, {self.bracket_steps} bracket steps, "
            f"{self.evaluations} stiffness builds, {self.wall_time_s:.3f} s"
        )


def _check_n(n) -> int:
    if int(n) != n or n < 5:
        raise ValueError(f"n must be an integer >= 5, got {n!r}")
    return int(n)


@functools.lru_cache(maxsize=256)
def _critical_cached(rod: RodParams, n: int, psi0_deg: float, device, w_max: float, rtol: float,
                     stretch_factor: float):
    return _critical_core(rod, n, psi0_deg, device, w_max, rtol, stretch_factor)


def _critical_core(rod, n, psi0_deg, device, w_max, rtol, stretch_factor) -> dict:
    """``|W_cr|`` of one rod (no reference ratio): the bracket, Brent, and the mode."""
    t0 = time.perf_counter()
    sr = _Straight(rod, n, psi0_deg, device, stretch_factor)
    out = dict(W_cr=math.nan, converged=False, reason="", bracket=(math.nan, math.nan), bracket_steps=0,
               iterations=0, W_predicted=math.nan, lowest_eigenvalue_W0=math.nan, mode=None)

    def finish():
        out.update(evaluations=sr.evaluations, max_residual=sr.max_residual, max_asymmetry=sr.max_asymmetry,
                   ea=sr.ea, wall_time_s=time.perf_counter() - t0)
        return out

    S0 = sr.stiffness(0.0)
    from dersim.newton import BAND

    lam0 = float(scipy.linalg.eig_banded(_upper_band(S0, BAND), select="i", select_range=(0, 0),
                                         eigvals_only=True, check_finite=False)[0]) / sr.h
    out["lowest_eigenvalue_W0"] = lam0
    if not lam0 > 0.0:
        out["reason"] = f"the unloaded straight rod is not stable (lowest eigenvalue {lam0:.3e} <= 0)"
        return finish()

    # Predictor: Newton steps on the lowest eigenvalues, the slope from Hellmann-Feynman with
    # dK/dW ~ -(K(0) - K(W_1)) / W_1 (the geometric stiffness is linear in W; the compression of
    # the penalty adds a relative O(W/EA)). A few eigenpairs are followed, since the lowest one
    # may be a torsion mode that the weight does not soften.
    W1 = GREENHILL
    S1 = sr.stiffness(W1)
    G = (S0 - S1) / W1  # -dK/dW
    W_pred, Wk, Sk = math.nan, W1, S1
    for _ in range(3):
        w, v = scipy.linalg.eig_banded(_upper_band(Sk, BAND), select="i", select_range=(0, 3),
                                       check_finite=False)
        slope = np.einsum("ik,ij,jk->k", v, G, v)  # -d lambda_k / dW
        steps = np.where(slope > 0.0, w / np.where(slope > 0.0, slope, 1.0), np.inf)
        if not np.any(np.isfinite(steps)):
            break
        W_next = Wk + float(np.min(steps))
        if not (np.isfinite(W_next) and 0.0 < W_next <= 4.0 * w_max):
            break
        W_pred = W_next
        if abs(W_next - Wk) <= 1e-4 * W_next:
            break
        Wk, Sk = W_next, sr.stiffness(W_next)
    out["W_predicted"] = W_pred
    if not (np.isfinite(W_pred) and 0.0 < W_pred <= w_max):
        W_pred = min(W1, w_max)

    f = lambda W: sr.lowest(W)  # noqa: E731
    delta = BRACKET_START
    lo, hi = W_pred * (1.0 - delta), min(W_pred * (1.0 + delta), w_max)
    f_lo, f_hi = f(lo), f(hi)
    steps = 0
    while not f_lo > 0.0:
        steps += 1
        delta *= 4.0
        hi, f_hi = lo, f_lo
        lo = W_pred * max(1.0 - delta, 0.0)
        f_lo = lam0 if lo == 0.0 else f(lo)
        if steps > MAX_BRACKET_STEPS:
            out["reason"] = "could not bracket the loss of stability from below"
            return finish()
    while not f_hi < 0.0:
        steps += 1
        if hi >= w_max:
            out.update(bracket_steps=steps,
                       reason=f"straight state still stable at |W| = w_max = {w_max:g} (no buckling below it)")
            return finish()
        delta *= 4.0
        lo, f_lo = hi, f_hi
        hi = min(W_pred * (1.0 + delta), w_max)
        f_hi = f(hi)
        if steps > MAX_BRACKET_STEPS:
            out["reason"] = "could not bracket the loss of stability from above"
            return finish()
    out["bracket"] = (lo, hi)
    out["bracket_steps"] = steps
    W_cr, info = scipy.optimize.brentq(f, lo, hi, xtol=1e-14, rtol=max(rtol, 4.5e-16), maxiter=200,
                                       full_output=True, disp=False)
    out["iterations"] = int(info.iterations)
    out["W_cr"] = float(W_cr)
    lam_cr, vec = sr.lowest(W_cr, vectors=True)
    out["mode"] = _mode_arrays(vec, n)
    out["lowest_at_W_cr"] = lam_cr
    out["max_strain"] = W_cr * (1.0 - 0.5 * sr.h) / sr.ea
    if info.converged:
        out["converged"] = True
        out["reason"] = f"lowest stiffness eigenvalue changes sign; Brent to rtol {rtol:g}"
    else:
        out["reason"] = f"Brent did not converge ({info.flag})"
    return finish()


def critical_weight(rod: RodParams, n: int = 100, *, psi0_deg: float = 0.0, device=None, w_max: float = 200.0,
                    rtol: float = 1e-6, reference: bool = True,
                    stretch_factor: float = STRETCH_FACTOR) -> BucklingResult:
    """The critical self-weight ``|W_cr|`` of the upright discrete rod, and ``L_r``.

    Parameters
    ----------
    rod : RodParams
        ``lam``, ``eta``, ``twist_deg``; natural curvatures must be zero.
    n : int
        Edges of the discrete rod (>= 5).
    psi0_deg : float
        Root incidence (a rigid rotation about ``e_Z``: it does not change ``W_cr``).
    device : str, optional
        Warp device of the force kernels.
    w_max : float
        Give up (``converged = False``) if the rod is still stable at ``|W| = w_max``.
    rtol : float
        Relative tolerance of Brent's method on ``|W_cr|``.
    reference : bool
        Compute ``W_cr0`` (the untwisted rod at the same ``n``) for ``L_r``; otherwise
        ``W_cr0 = GREENHILL``.
    stretch_factor : float
        The stretching penalty (``rod.STRETCH_FACTOR``), as in the solvers.

    Returns
    -------
    BucklingResult
    """
    if not isinstance(rod, RodParams):
        raise ValueError(f"rod must be a RodParams, got {type(rod).__name__}")
    n = _check_n(n)
    psi0_deg = check_finite("psi0_deg", psi0_deg)
    w_max = check_positive("w_max", w_max)
    rtol = check_finite("rtol", rtol)
    if not 0.0 < rtol < 0.1:
        raise ValueError(f"rtol must be in (0, 0.1), got {rtol!r}")
    stretch_factor = check_positive("stretch_factor", stretch_factor)
    t0 = time.perf_counter()
    core = _critical_cached(rod, n, psi0_deg, device, w_max, rtol, stretch_factor)
    if reference and rod.twist_deg != 0.0:
        ref = _critical_cached(replace(rod, twist_deg=0.0), n, psi0_deg, device, w_max, rtol, stretch_factor)
        W0 = ref["W_cr"]
    elif reference:
        W0 = core["W_cr"]
    else:
        W0 = GREENHILL
    W = core["W_cr"]
    if core["mode"] is not None:
        disp, dth = core["mode"]
    else:
        disp, dth = np.full((n + 1, 3), np.nan), np.full(n, np.nan)
    return BucklingResult(
        W_cr=W,
        W_cr0=W0,
        L_r=(W / W0) ** (1.0 / 3.0) if W > 0 and W0 > 0 else math.nan,
        L_r_greenhill=(W / GREENHILL) ** (1.0 / 3.0) if W > 0 else math.nan,
        n=n,
        rod=rod,
        psi0_deg=psi0_deg,
        converged=bool(core["converged"] and np.isfinite(W0)),
        reason=core["reason"] if np.isfinite(W0) else core["reason"] + "; the untwisted reference failed",
        lowest_eigenvalue_W0=core["lowest_eigenvalue_W0"],
        mode_s_nodes=np.arange(n + 1) / n,
        mode_displacement=disp.copy(),
        mode_s_edges=(np.arange(n) + 0.5) / n,
        mode_theta=dth.copy(),
        mode_lateral=np.hypot(disp[:, 0], disp[:, 1]),
        mode_plane_deg=np.degrees(np.arctan2(disp[:, 1], disp[:, 0])),
        bracket=tuple(core["bracket"]),
        bracket_steps=core["bracket_steps"],
        iterations=core["iterations"],
        evaluations=core["evaluations"],
        W_predicted=core["W_predicted"],
        max_residual=core["max_residual"],
        max_asymmetry=core["max_asymmetry"],
        max_strain=core.get("max_strain", math.nan),
        wall_time_s=core["wall_time_s"] + (ref["wall_time_s"] if reference and rod.twist_deg != 0.0 else 0.0),
        extra={"ea": core["ea"], "lowest_at_W_cr": core.get("lowest_at_W_cr", math.nan),
               "call_s": time.perf_counter() - t0},
    )


def critical_weights(rods, n: int = 100, **kwargs) -> list[BucklingResult]:
    """``critical_weight`` of each rod (a sweep); the untwisted references are shared."""
    return [critical_weight(rod, n, **kwargs) for rod in rods]


def lowest_eigenvalue(rod: RodParams, W: float, n: int = 100, *, psi0_deg: float = 0.0, device=None) -> float:
    """Lowest eigenvalue (per unit length) of the stiffness of the straight rod under ``-|W| e_Z``."""
    return _Straight(rod, _check_n(n), psi0_deg, device).lowest(check_finite("W", W))


def straight_equilibrium(rod: RodParams, W: float, n: int = 100, *, psi0_deg: float = 0.0) -> RodStateHost:
    """The straight discrete equilibrium under ``-|W| e_Z`` (edges shortened by the axial force)."""
    return _Straight(rod, _check_n(n), psi0_deg).state(check_finite("W", W))


def stiffness_matrix(rod: RodParams, W: float, n: int = 100, *, psi0_deg: float = 0.0, device=None,
                     state: RodStateHost | None = None) -> np.ndarray:
    """Dense symmetric stiffness ``-dF/dq`` (DOFs ``x_1, theta_0, x_2, theta_1, ...``) under
    ``-|W| e_Z``, at the straight equilibrium or at ``state``."""
    return _Straight(rod, _check_n(n), psi0_deg, device).stiffness(check_finite("W", W), state)


# ---------------------------------------------------------------------------------------------
# Post-buckling
# ---------------------------------------------------------------------------------------------

@dataclass
class PostBucklingPoint:
    """One equilibrium at ``|W|``: its tip deflection and stability."""

    W: float
    W_ratio: float  # |W| / |W_cr|
    tip_deflection: float  # lateral distance of the tip from the Z axis
    tip_height: float  # Z of the tip
    bent: bool
    stable: bool
    lowest_eigenvalue: float  # of the equilibrium's symmetric stiffness, per unit length
    converged: bool
    reason: str
    amplitude: float  # start amplitude along the mode: a* of the branch continuation, or the imperfection
    wall_time_s: float
    result: object = None  # the dersim Result

    def to_dict(self) -> dict:
        return {k: (getattr(self, k).item() if isinstance(getattr(self, k), np.generic) else getattr(self, k))
                for k in self.__dataclass_fields__ if k != "result"}


@dataclass
class PostBucklingResult:
    """Equilibria past (and before) ``|W_cr|`` and the check of the pitchfork.

    ``sqrt_coefficient`` is ``C`` in ``tip = C sqrt(|W|/|W_cr| - 1)`` fitted to the bent points with
    ``|W|/|W_cr| - 1 <= near``; ``sqrt_spread`` the largest relative deviation of those points
    from the fit; ``sqrt_exponent`` the log-log slope of tip against ``|W|/|W_cr| - 1`` over the
    same points (1/2 for a pitchfork). ``supercritical``: straight below ``W_cr``, bent and stable above, the
    amplitude vanishing like a square root at ``W_cr``.
    """

    rod: RodParams
    n: int
    W_cr: float
    points: list
    sqrt_coefficient: float
    sqrt_spread: float
    sqrt_exponent: float
    supercritical: bool
    wall_time_s: float

    @property
    def W(self) -> np.ndarray:
        return np.array([p.W for p in self.points])

    @property
    def tip_deflection(self) -> np.ndarray:
        return np.array([p.tip_deflection for p in self.points])

    def bent_result(self):
        """The most deflected converged bent equilibrium's Result (for pictures), or None."""
        bent = [p for p in self.points if p.bent and p.converged]
        return max(bent, key=lambda p: p.tip_deflection).result if bent else None


BENT_TOL = 1e-4  # lateral tip deflection above which an equilibrium counts as bent


AMP_STEP = 0.02  # first amplitude step of the branch continuation (lateral tip displacement, L = 1)
AMP_STEP_MAX = 0.08
AMP_STEP_MIN = 1e-4
AMP_ROOT_BRACKET = 0.005  # amplitude steps are shortened to this before the root of mu(a) is refined
AMP_MAX = 2.0  # give up beyond this amplitude (the bent state of |W| < 2 |W_cr| is well inside)
CORRECTOR_ITER = 12
CORRECTOR_TOL = 1e-7  # normalised residual of a corrector (the final polish is solve_newton's)
ATTEMPT_ITER = 100  # Newton steps of the final polish


class _Branch:
    """The bent branch at fixed ``|W|`` by amplitude-controlled continuation from the straight state.

    Unknowns ``q`` and a multiplier ``mu``: ``F(q) + mu v = 0`` (an extra force ``mu v`` along the
    unstable mode ``v`` holds the amplitude) and ``v.(q - q_0) / v.v = a``. Starting at ``a = 0``
    (the straight state, ``mu = 0``), ``a`` grows in steps, each predicted along the secant and
    corrected by Newton on the bordered system (two banded solves with ``K``). Past ``W_cr``,
    ``mu < 0`` for small ``a`` (the rod must be held back) and turns positive beyond the bent
    equilibrium; the root ``mu(a*) = 0`` is the bent state, found by Brent on ``mu(a)``. The steps
    stay small (predictions within a few 1e-3), which a full Newton step from a perturbed
    straight state is not: for a stiff ribbon that step excites the stiff axis at second order
    and Newton returns to the straight root.
    """

    def __init__(self, sr: _Straight, W: float, st0: RodStateHost, mode: np.ndarray, *, tol: float = CORRECTOR_TOL):
        self.sr, self.W = sr, float(W)
        self.tol = tol
        self.st0 = st0
        self.v = mode.reshape(-1).copy()
        self.vv = float(self.v @ self.v)
        self.norm = max(1.0, self.W) * sr.h
        self.steps = 0
        self.newton_iterations = 0

    def amplitude(self, st: RodStateHost) -> float:
        dq = np.column_stack([st.x[1:] - self.st0.x[1:], st.theta - self.st0.theta]).reshape(-1)
        return float(dq @ self.v) / self.vv

    def correct(self, st: RodStateHost, mu: float, a: float | None):
        """Newton on the bordered system at amplitude ``a``; returns ``(state, mu, ok)``.

        With ``a = None``: plain Newton on ``F(q) = 0`` (no constraint, ``mu`` unused), full
        steps, which below ``W_cr`` takes a slightly perturbed straight state back to the straight
        equilibrium to round-off in a few iterations.
        """
        from dersim.newton import BAND, _apply, _band, _colour_perturb, _residual

        sr = self.sr
        n, h = sr.n, sr.h
        st = st.copy()
        eps_x, eps_t = 1e-6 * h, 1e-6
        for _ in range(CORRECTOR_ITER):
            X, T = _colour_perturb(st.x[None], st.theta[None], eps_x, eps_t)
            F, frames = sr.forces(np.array([0]), X, T, st.ref1[None], st.tang[None], st.mref[None],
                                  np.array([self.W]))
            st.ref1, st.tang, st.mref = (f[0].copy() for f in frames)
            self.newton_iterations += 1
            free = a is None
            R = F[0, 0].reshape(-1) + (0.0 if free else mu) * self.v
            c = 0.0 if free else self.amplitude(st) - a
            res = _residual(R.reshape(n, 4), self.norm)[0]
            if not np.isfinite(res):
                return st, mu, False
            if res < self.tol and abs(c) < 1e-10 and not free:
                return st, mu, True
            ab = _band(F[0, 1:] - F[0, :1], eps_x, eps_t, n)
            try:
                y = scipy.linalg.solve_banded((BAND, BAND), ab, np.column_stack([R, self.v]), check_finite=False)
            except (np.linalg.LinAlgError, ValueError):
                return st, mu, False
            den = float(self.v @ y[:, 1])
            if free:
                dmu = 0.0
            elif not np.isfinite(den) or den == 0.0:
                return st, mu, False
            else:
                dmu = (-c * self.vv - float(self.v @ y[:, 0])) / den
            dq = (y[:, 0] + dmu * y[:, 1]).reshape(n, 4)
            if np.max(np.abs(dq[:, :3])) > 0.25 * h:  # a corrector this large means the step was too long
                return st, mu, False
            st.x, st.theta = _apply(st.x, st.theta, dq, 1.0, h)
            mu += dmu
            if np.max(np.abs(dq[:, :3])) < 1e-12 * h and abs(dmu) < 1e-14 * max(1.0, abs(mu)):
                return st, mu, True
        return st, mu, False

    @staticmethod
    def _extrapolate(st_a: RodStateHost, st_b: RodStateHost, frac: float, h: float) -> RodStateHost:
        """``st_b`` moved by ``frac`` times the step from ``st_a`` to it (edge lengths kept)."""
        from dersim.newton import _apply

        dq = np.column_stack([st_b.x[1:] - st_a.x[1:], st_b.theta - st_a.theta])
        out = st_b.copy()
        out.x, out.theta = _apply(st_b.x, st_b.theta, dq, frac, h)
        return out

    def find(self):
        """March ``a`` up to the bent equilibrium; returns ``(state, a*, ok, reason)``."""
        sr = self.sr
        h = sr.h
        mode = self.v.reshape(sr.n, 4)
        prev = (0.0, 0.0, self.st0.copy())  # (a, mu, state)
        prev2 = None
        da = AMP_STEP
        while prev[0] < AMP_MAX:
            a_new = prev[0] + da
            if prev2 is None:
                guess = _seeded(prev[2], mode, da, h)
                mu_guess = prev[1]
            else:
                frac = da / (prev[0] - prev2[0])
                guess = self._extrapolate(prev2[2], prev[2], frac, h)
                mu_guess = prev[1] + frac * (prev[1] - prev2[1])
            st, mu, ok = self.correct(guess, mu_guess, a_new)
            self.steps += 1
            if not ok:
                da *= 0.5
                if da < AMP_STEP_MIN:
                    return prev[2], prev[0], False, f"amplitude continuation stalled at a = {prev[0]:.4f}"
                continue
            if prev[1] < 0.0 <= mu:
                if da > AMP_ROOT_BRACKET:
                    # Past the root: come back and approach it in smaller steps, so that the
                    # bracket the root finder interpolates in is short.
                    da = max(0.25 * da, AMP_ROOT_BRACKET)
                    continue
                return self._root(prev, (a_new, mu, st))
            prev2, prev = prev, (a_new, mu, st)
            da = min(1.5 * da, AMP_STEP_MAX)
        return prev[2], prev[0], False, f"no bent equilibrium up to amplitude {AMP_MAX:g}"

    def _root(self, lo, hi):
        """Illinois regula falsi on ``mu(a)`` between two corrected points of opposite sign.

        Each trial state interpolates the bracket's two states (edge lengths kept); a trial the
        corrector cannot finish is replaced by the bracket's midpoint. If the bracket cannot be
        refined, its end with the smaller ``|mu|`` is returned for the Newton polish to finish.
        """
        h = self.sr.h
        f_lo, f_hi = lo[1], hi[1]  # Illinois: the end kept twice in a row has its value halved
        last = 0
        for _ in range(60):
            (a_lo, mu_lo, st_lo), (a_hi, mu_hi, st_hi) = lo, hi
            if abs(a_hi - a_lo) < 1e-9 or min(abs(mu_lo), abs(mu_hi)) < 1e-13 * max(1.0, self.W):
                break
            for a in (a_lo - f_lo * (a_hi - a_lo) / (f_hi - f_lo), 0.5 * (a_lo + a_hi)):
                frac = (a - a_lo) / (a_hi - a_lo)
                guess = self._extrapolate(st_hi, st_lo, -frac, h)
                st, mu, ok = self.correct(guess, mu_lo + frac * (mu_hi - mu_lo), a)
                if ok:
                    break
            else:
                best = lo if abs(mu_lo) < abs(mu_hi) else hi
                return best[2], best[0], True, "bent branch by amplitude continuation (root not refined)"
            if mu < 0.0:
                lo, f_lo = (a, mu, st), mu
                if last == -1:
                    f_hi *= 0.5
                last = -1
            else:
                hi, f_hi = (a, mu, st), mu
                if last == 1:
                    f_lo *= 0.5
                last = 1
        best = lo if abs(lo[1]) < abs(hi[1]) else hi
        return best[2], best[0], True, "bent branch by amplitude continuation"


def post_buckling(rod: RodParams, W_values, n: int = 50, *, imperfection: float = 1e-3, method: str = "newton",
                  psi0_deg: float = 0.0, tol: float | None = None, buckling: BucklingResult | None = None, device=None,
                  near: float = 0.05) -> PostBucklingResult:
    """Equilibria of the upright rod under ``-|W| e_Z`` for each ``|W|`` in ``W_values``, reached
    from the straight state perturbed along its lowest eigenvector.

    Parameters
    ----------
    rod : RodParams
    W_values : sequence of float
        Weight magnitudes ``|W|`` (positive), below and above ``|W_cr|``.
    n : int
        Edges of the discrete rod.
    imperfection : float
        Lateral tip amplitude of the perturbation along the lowest eigenvector of ``K(|W|)``
        (the unstable direction above ``W_cr``): the start of ``"dr"``, of ``"newton"`` below
        ``W_cr``, and of its FIRE fall-back.
    method : {"newton", "dr"}
        ``"newton"``: past ``W_cr``, the bent branch by amplitude-controlled continuation from
        the straight state along the unstable eigenvector (``_Branch``), polished by the
        package's Newton (``newton.solve_newton``) from that state; below ``W_cr``, Newton from
        the perturbed straight state. (A plain Newton solve from the perturbed straight state
        past ``W_cr`` returns to the straight, unstable root: Newton does not care about
        stability; and for stiff ribbons, ``lambda`` ~ 0.002, the Newton basin of the bent state
        is narrow, because a soft easy-axis step excites the stiff axis at second order.) If
        that fails, FIRE relaxes from the perturbed straight state and Newton polishes.
        ``"dr"``: FIRE relaxation (``solve(..., method="dr")``) from the straight state plus
        ``imperfection`` times the mode, then a Newton polish. Slow, and just past ``W_cr``,
        where the instability grows slowly, it can stop next to the straight state (the
        ``stable`` flag then says so).
    tol : float, optional
        Residual tolerance of the solves (newton.py's stopping residual). Default
        ``max(1e-8, 30 x floor)``: the float64 floor of that residual grows like
        ``1e-17 max((EI)_x, GJ) N^4`` (measured: 2.4e-8 for a ``lambda = 0.0022`` ribbon at N = 50,
        4.4e-7 at N = 100), and a tolerance below it leaves Newton creeping at the floor.
    buckling : BucklingResult, optional
        A precomputed ``critical_weight(rod, n)`` (same ``n``, ``psi0_deg``).
    near : float
        Points with ``0 < |W|/|W_cr| - 1 <= near`` enter the square-root fit.

    Returns
    -------
    PostBucklingResult
    """

    if not isinstance(rod, RodParams):
        raise ValueError(f"rod must be a RodParams, got {type(rod).__name__}")
    if method not in ("newton", "dr"):
        raise ValueError(f"method must be 'newton' or 'dr', got {method!r}")
    n = _check_n(n)
    imperfection = check_positive("imperfection", imperfection)
    near = check_positive("near", near)
    floor = residual_floor(rod, n)
    tol = max(1e-8, 30.0 * floor) if tol is None else check_positive("tol", tol)
    W_values = [check_positive("W_values[]", w) for w in np.atleast_1d(np.asarray(W_values, dtype=float))]
    t0 = time.perf_counter()
    if buckling is None:
        buckling = critical_weight(rod, n, psi0_deg=psi0_deg, device=device, reference=False)
    elif buckling.n != n:
        raise ValueError(f"buckling was computed with n = {buckling.n}, not {n}")
    W_cr = buckling.W_cr
    sr = _Straight(rod, n, psi0_deg, device)
    # lambda = 1 without twist: a bent state can be turned about e_Z (a zero mode); eigenvalues
    # down to the differencing noise count as stable.
    stab_tol = 1e-5 * max(1.0, abs(buckling.lowest_eigenvalue_W0))
    points = []
    for W in W_values:
        t1 = time.perf_counter()
        st = sr.state(W)
        lam, vec = sr.lowest(W, vectors=True)
        disp, dth = _mode_arrays(vec, n)
        mode = np.column_stack([disp[1:], dth])
        start = _seeded(st, mode, imperfection, sr.h)
        scene = _upright_scene(rod, psi0_deg, W)
        notes = []
        amp = imperfection
        if method == "newton" and lam < 0.0:
            branch = _Branch(sr, W, st, mode, tol=max(CORRECTOR_TOL, 10.0 * floor))
            bent, amp, ok, why = branch.find()
            notes.append(f"{why} ({branch.steps} steps, {branch.newton_iterations} corrector iterations, "
                         f"a* = {amp:.4f})")
            res = _newton_attempt(scene, n, bent, tol, device) if ok else None
            if res is None or not res.converged or np.hypot(*res.tip[:2]) < BENT_TOL:
                notes.append("the branch continuation did not give a converged bent state; relaxed by FIRE "
                             "from the perturbed straight state and polished")
                res = _relax_then_polish(scene, n, start, tol, device)
        elif method == "newton":
            # Below W_cr: plain full Newton steps take the perturbed straight state back to the
            # straight equilibrium to round-off (newton.py stops at its tolerance, which near the
            # residual floor can leave a fraction of the perturbation), then the package's Newton.
            back, _, ok = _Branch(sr, W, st, mode).correct(start, 0.0, None)
            res = _newton_attempt(scene, n, back if ok else start, tol, device)
            if not res.converged:
                notes.append("Newton did not converge; relaxed by FIRE and polished")
                res = _relax_then_polish(scene, n, start, tol, device)
        else:
            res = _relax_then_polish(scene, n, start, tol, device)
        tip = float(np.hypot(*res.tip[:2]))
        lowest = sr.lowest(W, res.extra["dr_state"])
        stable = lowest > -stab_tol
        points.append(PostBucklingPoint(
            W=W, W_ratio=W / W_cr, tip_deflection=tip, tip_height=float(res.tip[2]), bent=tip > BENT_TOL,
            stable=bool(stable), lowest_eigenvalue=lowest, converged=bool(res.converged),
            reason="; ".join(notes + [res.reason]), amplitude=amp, wall_time_s=time.perf_counter() - t1,
            result=res))
    C, spread, exponent = _sqrt_fit(points, near)
    below = [p for p in points if p.W_ratio < 1.0]
    above = [p for p in points if p.W_ratio > 1.0]
    supercritical = bool(
        above and all(p.converged for p in points)
        and all(not p.bent for p in below)
        and all(p.bent and p.stable for p in above)
        and np.isfinite(C) and C > 0 and spread < 0.1
    )
    return PostBucklingResult(rod=rod, n=n, W_cr=W_cr, points=points, sqrt_coefficient=C, sqrt_spread=spread,
                              sqrt_exponent=exponent, supercritical=supercritical,
                              wall_time_s=time.perf_counter() - t0)


def residual_floor(rod: RodParams, n: int) -> float:
    """Estimated float64 floor of ``newton.py``'s normalised residual for this rod at ``n`` edges.

    Forces are sums of terms of size ``(EI) N^3 x`` that cancel to ``~ |W| / N``; measured here,
    the floor is about ``1e-17 max((EI)_x, (EI)_y, GJ) N^4`` (2.4e-8 for ``lambda = 0.0022`` at
    N = 50, 4.4e-7 at N = 100).
    """
    return 1e-17 * max(rod.ei_x, rod.ei_y, rod.gj) * float(n) ** 4


def _upright_scene(rod, psi0_deg, W):
    return Scene(rod=rod, psi0_deg=psi0_deg, loads=(LoadBody.weight(-W),))


def _seeded(st, mode, amp, h):
    from dersim.newton import _apply

    out = st.copy()
    out.x, out.theta = _apply(st.x, st.theta, mode, amp, h)
    return out


def _newton_attempt(scene, n, start, tol, device):
    from dersim.newton import solve_newton

    return solve_newton([scene], n, tol=tol, max_iter=ATTEMPT_ITER, initial=[start], device=device)[0]


def _relax_then_polish(scene, n, start, tol, device):
    from dersim.solve import solve

    # The solver's own stability check is skipped: post_buckling makes its own (symmetric,
    # refined) one at every point.
    relaxed = solve(scene, n, method="dr", tol=max(tol, 1e-6), initial=start, device=device, check_stability=False)
    res = solve(scene, n, method="newton", tol=tol, initial=relaxed, device=device, check_stability=False)
    res.iterations += relaxed.iterations
    res.extra["relaxed_by"] = "fire"
    return res


def _sqrt_fit(points, near):
    """Least squares ``tip = C sqrt(r - 1)`` over bent points with ``0 < r - 1 <= near``, the
    largest relative deviation from it, and the log-log slope ``d log(tip) / d log(r - 1)``
    (0.5 for a pitchfork)."""
    pts = [p for p in points if p.bent and p.converged and 0.0 < p.W_ratio - 1.0 <= near]
    if len(pts) < 2:
        return math.nan, math.nan, math.nan
    eps = np.array([p.W_ratio - 1.0 for p in pts])
    y = np.array([p.tip_deflection for p in pts])
    x = np.sqrt(eps)
    C = float(x @ y / (x @ x))
    spread = float(np.max(np.abs(y / (C * x) - 1.0)))
    exponent = float(np.polyfit(np.log(eps), np.log(y), 1)[0]) if np.ptp(eps) > 0 else math.nan
    return C, spread, exponent


# ---------------------------------------------------------------------------------------------
# Convergence with N against the continuum
# ---------------------------------------------------------------------------------------------

def convergence_study(rod: RodParams, ns=(12, 25, 50, 100, 200), *, psi0_deg: float = 0.0, device=None,
                      rtol: float = 1e-10) -> dict:
    """``|W_cr|`` of the discrete rod for each ``n`` against ``critical_weight_bvp``.

    Returns a dict: ``W_bvp``, and ``rows`` of ``n, W_cr, rel_error, order, L_r, wall_time_s``
    (``order`` the observed order between consecutive ``n``: ``log(e_1/e_2)/log(n_2/n_1)``).
    """
    from dersim.bvp import critical_weight_bvp

    t0 = time.perf_counter()
    W_bvp = critical_weight_bvp(rod, psi0_deg=psi0_deg)
    t_bvp = time.perf_counter() - t0
    W_bvp0 = GREENHILL if rod.twist_deg == 0.0 else critical_weight_bvp(replace(rod, twist_deg=0.0))
    rows = []
    prev = None
    for n in ns:
        r = critical_weight(rod, n, psi0_deg=psi0_deg, device=device, rtol=rtol)
        err = (r.W_cr - W_bvp) / W_bvp
        order = math.nan
        if prev is not None and err != 0.0 and prev[1] != 0.0:
            order = math.log(abs(prev[1]) / abs(err)) / math.log(n / prev[0])
        rows.append(dict(n=n, W_cr=r.W_cr, rel_error=err, order=order, L_r=r.L_r,
                         L_r_bvp=(W_bvp / W_bvp0) ** (1.0 / 3.0), wall_time_s=r.wall_time_s,
                         converged=r.converged))
        prev = (n, err)
    return dict(rod=rod, W_bvp=W_bvp, bvp_time_s=t_bvp, rows=rows)
