"""Self-weight buckling of the upright, naturally twisted discrete rod (the paper's Fig. 2b).

Under the body force ``-|W| e_Z`` the straight, naturally twisted rod (strains ``q0 = (0, 0, tau0)``)
is an equilibrium for every ``|W|``: every load lies on the rod's axis, so no vertex carries a
moment. The rod is inextensible, so that state does not change with ``|W|`` either, and its
stiffness is exactly linear in the load::

    K(|W|) = D - |W| A,      D = diag(l_i (EI)_k),   A = d(J^T M)/dq at unit weight

(``rod.forces``: ``D`` is the elastic part, ``A`` the load's, from the exact stiffness operator
assembled, ``solvers.stiffness``). The weight is a dead load, so ``A`` is symmetric (to round-off,
reported). The straight rod loses stability where ``K`` becomes
singular: the critical weights are ``|W|_k = 1 / mu_k`` for the positive eigenvalues of the
symmetric-definite problem ``A v = mu D v``, and ``v_k`` their modes. The first is ``|W_cr|``; the
next ones are the rest of the self-weight sequence (for an untwisted rod, Greenhill's
``(9/4) j_k^2``, ``j_k`` the zeros of ``J_{-1/3}``, about each axis).

The relative critical length follows the paper (Section 3.2): ``L_r = L_cr / L_cr,0 = (W_cr /
W_cr,0)^(1/3)``, with ``W_cr,0`` the *discrete* rod's own ``tau0 = 0`` value at the same ``N``, so
that ``L_r = 1`` exactly at ``tau0 = 0`` and the discretisation error common to both (second
order in ``1/N``) drops out of the ratio. ``L_r_greenhill`` divides by the continuum constant.

Why ``eta`` does not matter: at the straight state the loads have no moment about the axis under a
twist of any vertex (everything beyond turns about ``e_Z``, along which all the loads act), so the
twist block of ``A`` vanishes and ``GJ`` only enters ``D``'s twist block, which has no critical weight.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.special

from dersim.loads import LoadBody
from dersim.params import RodParams
from dersim.results import jsonable
from dersim.rod.forces import geometry
from dersim.rod.model import RodModel, check_resolution, min_edges, vertex_lengths
from dersim.rod.state import RodState
from dersim.scene import Scene
from dersim.solvers.stiffness import Stiffness
from dersim.validate import check_finite, check_int, check_positive

__all__ = ["GREENHILL", "greenhill_sequence", "BucklingResult", "critical_weight", "critical_weights",
           "stiffness_eigenvalues", "weight_scene", "straight_stiffness"]


def greenhill_sequence(count: int) -> np.ndarray:
    """``(9/4) j_k^2`` for the first ``count`` zeros ``j_k`` of ``J_{-1/3}``: the critical weights of
    the untwisted column about an axis of unit rigidity.

    For the tangent angle, ``theta'' + |W| (1 - s) theta = 0`` with ``theta(0) = 0`` (clamp) and
    ``theta'(1) = 0`` (free top) is solved by ``sqrt(1 - s) J_{-1/3}((2/3) sqrt(|W|) (1 - s)^{3/2})``;
    ``theta(0) = 0`` puts ``(2/3) sqrt(|W|)`` on a zero of ``J_{-1/3}``.
    """
    f = lambda x: scipy.special.jv(-1.0 / 3.0, x)  # noqa: E731
    grid = np.linspace(0.5, 4.0 * count + 4.0, 4000 * count)
    vals = f(grid)
    zeros = []
    for k in np.nonzero(vals[:-1] * vals[1:] < 0)[0]:
        zeros.append(scipy.optimize.brentq(f, grid[k], grid[k + 1], xtol=1e-15))
        if len(zeros) == count:
            break
    return 2.25 * np.array(zeros) ** 2


GREENHILL = float(greenhill_sequence(1)[0])  # 7.837347...: |W_cr| of the untwisted column about its easy axis


def weight_scene(rod: RodParams, psi0_deg: float, W: float) -> Scene:
    """The upright rod under its own weight ``|W|`` (the load ``-|W| e_Z``)."""
    return Scene(rod=rod, psi0_deg=psi0_deg, loads=(LoadBody.weight(-W),))


@functools.lru_cache(maxsize=256)
def straight_stiffness(rod: RodParams, n: int, psi0_deg: float = 0.0, device=None):
    """``(D, A, asymmetry)`` of the straight rod: ``K(|W|) = D - |W| A`` (``D`` the diagonal, as a
    vector of length ``3N``; ``A`` symmetrised; ``asymmetry`` its ``|A - A^T| / |A|`` before that)."""
    if not rod.straight:
        raise ValueError("buckling needs a straight rest state (kx0 = ky0 = 0 and no kappa0 column in the profile)")
    scene = weight_scene(rod, psi0_deg, 1.0)
    with RodModel.lent([scene], n, device=device) as model:
        q0 = RodState.straight(scene, n).q[None]
        J = -Stiffness(model, q0).dense()[0]  # dG/dq, exact (rod.tangent)
        D = (vertex_lengths(n)[:, None] * model.stiffness[0]).reshape(-1)
    A = J + np.diag(D)
    scale = np.abs(A).max()
    asym = float(np.abs(A - A.T).max() / scale) if scale > 0 else 0.0
    return D, 0.5 * (A + A.T), asym


@functools.lru_cache(maxsize=256)
def _spectrum(rod: RodParams, n: int, psi0_deg: float, device):
    D, A, asym = straight_stiffness(rod, n, psi0_deg, device)
    mu, V = scipy.linalg.eigh(A, np.diag(D), check_finite=False)
    order = np.argsort(-mu)
    return mu[order], V[:, order], asym


def stiffness_eigenvalues(rod: RodParams, W: float, n: int = 100, *, psi0_deg: float = 0.0, count: int = 3,
                          device=None) -> np.ndarray:
    """The lowest ``count`` eigenvalues of ``K(|W|)`` relative to its elastic part ``D``,
    ``K v = lambda D v``: ``lambda_k = 1 - |W| / |W|_k``, positive while the straight rod is stable."""
    W = check_finite("W", W)
    count = check_int("count", count, 1)
    mu, _, _ = _spectrum(rod, check_int("n", n, 5), check_finite("psi0_deg", psi0_deg), device)
    return np.sort(1.0 - W * mu)[:count]


@dataclass
class BucklingResult:
    """The self-weight buckling loads of one discrete rod and its first mode.

    Attributes
    ----------
    W_cr : float
        ``|W_cr|``, the magnitude of the first critical weight (the load is ``W_cr (-e_Z)``).
    W_cr0 : float
        The same discrete rod (same ``lambda``, ``eta``, ``N``) without twist: the denominator of ``L_r``.
    L_r : float
        ``(W_cr / W_cr0)^(1/3)``, the paper's relative critical length.
    L_r_greenhill : float
        ``(W_cr / 7.8373)^(1/3)``, relative to the continuum Greenhill value instead.
    critical_weights : ndarray
        The first critical weights ``|W|_1 <= |W|_2 <= ...`` (the loss of stability of the straight
        rod to its first, second... mode).
    n : int
    rod : RodParams
    psi0_deg : float
    converged : bool
        Whether a critical weight below ``w_max`` exists.
    reason : str
    mode : ndarray (N, 3)
        The first mode in strains (``kx, ky, tw`` per vertex), scaled with the displacement below.
    mode_s_nodes, mode_displacement : (N+1,), (N+1, 3)
        The mode's nodal displacements (the clamp node is fixed), scaled so the largest lateral
        displacement is 1 and the tip's points along ``+X`` as far as the sign allows.
    mode_lateral : (N+1,)
        ``hypot`` of the displacement's ``X`` and ``Y`` components.
    mode_plane_deg : (N+1,)
        Direction of the lateral displacement in the ``X-Y`` plane, degrees from ``e_X``.
    max_asymmetry : float
        ``|A - A^T| / |A|`` (the load is conservative: round-off only).
    wall_time_s : float
    """

    W_cr: float
    W_cr0: float
    L_r: float
    L_r_greenhill: float
    critical_weights: np.ndarray
    n: int
    rod: RodParams
    psi0_deg: float
    converged: bool
    reason: str
    mode: np.ndarray
    mode_s_nodes: np.ndarray
    mode_displacement: np.ndarray
    mode_lateral: np.ndarray
    mode_plane_deg: np.ndarray
    max_asymmetry: float
    wall_time_s: float
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        out = {name: getattr(self, name) for name in self.__dataclass_fields__ if name != "extra"}
        return jsonable(out)

    def summary(self) -> str:
        status = "converged" if self.converged else "NOT converged"
        r = self.rod
        seq = ", ".join(f"{w:.6g}" for w in self.critical_weights[:4])
        return (
            f"buckling n={self.n}, lambda={r.lam:g}, eta={r.eta:g}, tau0={r.twist_deg:g} deg: {status} ({self.reason})\n"
            f"  |W_cr| = {self.W_cr:.8g}   (untwisted, same n: {self.W_cr0:.8g}; Greenhill {GREENHILL:.6f})\n"
            f"  L_r = {self.L_r:.6f}   (against Greenhill: {self.L_r_greenhill:.6f})\n"
            f"  critical weights of the first modes: {seq}\n"
            f"  {self.wall_time_s:.3f} s"
        )


def _mode_displacement(rod, n, psi0_deg, v, device):
    """Nodal displacement of the strain mode ``v`` (a directional difference of the rebuild), scaled
    as ``BucklingResult.mode_displacement`` says; returns it and the strain mode with that scale."""
    scene = weight_scene(rod, psi0_deg, 1.0)
    q0 = RodState.straight(scene, n).q
    v = v.reshape(n, 3)
    eps = 1e-6 / max(np.max(np.abs(v)), 1e-300)
    with RodModel.lent([scene], n, device=device) as model:
        x, _ = geometry(model, np.stack([q0 + eps * v, q0 - eps * v]), rods=[0, 0])
    disp = (x[0] - x[1]) / (2 * eps)
    lateral = np.hypot(disp[:, 0], disp[:, 1])
    scale = lateral.max() or np.abs(disp).max() or 1.0
    k = int(np.argmax(lateral))
    ref = disp[k, 0] if abs(disp[k, 0]) >= abs(disp[k, 1]) else disp[k, 1]
    sign = -1.0 if ref < 0 else 1.0
    return sign * disp / scale, sign * v / scale


def _check_dense_size(n: int, least=None) -> None:
    """``solve.check_fits`` for the assembled ``3N x 3N`` stiffness, its elastic part and the
    eigenproblem's copies (about four such matrices); ``least()``: the fewest edges the rod needs."""
    from dersim.solvers.solve import check_fits

    check_fits(n, lambda m: 4 * 8 * (3 * m) ** 2, "for the assembled buckling eigenproblem", least)


def _first_weights(rod, n, psi0_deg, device, count):
    mu, V, asym = _spectrum(rod, n, psi0_deg, device)
    positive = mu > 0
    return 1.0 / mu[positive][:count], V[:, positive][:, :count], asym


def critical_weight(rod: RodParams, n: int = 100, *, psi0_deg: float = 0.0, device=None, w_max: float = 1e4,
                    reference: bool = True, count: int = 6) -> BucklingResult:
    """The critical self-weights of the upright discrete rod, its first mode, and ``L_r``.

    Parameters
    ----------
    rod : RodParams
        ``lam``, ``eta``, ``twist_deg``; natural curvatures must be zero.
    n : int
        Edges of the discrete rod (>= 5).
    psi0_deg : float
        Root incidence (a rigid rotation about ``e_Z``: it does not change the weights).
    w_max : float
        ``converged = False`` if the straight rod is still stable at ``|W| = w_max``.
    reference : bool
        Compute ``W_cr0`` (the untwisted rod at the same ``n``) for ``L_r``; otherwise ``W_cr0 = GREENHILL``.
    count : int
        Critical weights reported.
    """
    t0 = time.perf_counter()
    if not isinstance(rod, RodParams):
        raise ValueError(f"rod must be a RodParams, got {type(rod).__name__}")
    n = check_int("n", n, 5)
    psi0_deg = check_finite("psi0_deg", psi0_deg)
    w_max = check_positive("w_max", w_max)
    count = check_int("count", count, 1)
    check_resolution(weight_scene(rod, psi0_deg, 1.0), n)  # before any cached work
    _check_dense_size(n, lambda: min_edges(weight_scene(rod, psi0_deg, 1.0)))
    weights, modes, asym = _first_weights(rod, n, psi0_deg, device, count)
    converged = bool(weights.size and weights[0] <= w_max)
    if converged:
        W = float(weights[0])
        disp, mode = _mode_displacement(rod, n, psi0_deg, modes[:, 0], device)
        reason = "first positive eigenvalue of A v = mu D v at the straight state (|W_cr| = 1/mu)"
    else:
        W = math.nan
        disp, mode = np.full((n + 1, 3), np.nan), np.full((n, 3), np.nan)
        reason = (f"straight state still stable at |W| = w_max = {w_max:g} (no buckling below it)" if weights.size
                  else "the weight cannot destabilise this rod (no positive eigenvalue)")
    if reference and rod.untwisted() != rod:
        w0, _, _ = _first_weights(rod.untwisted(), n, psi0_deg, device, 1)
        W0 = float(w0[0]) if w0.size else math.nan
    elif reference:
        W0 = W
    else:
        W0 = GREENHILL
    return BucklingResult(
        W_cr=W, W_cr0=W0,
        L_r=(W / W0) ** (1.0 / 3.0) if W > 0 and W0 > 0 else math.nan,
        L_r_greenhill=(W / GREENHILL) ** (1.0 / 3.0) if W > 0 else math.nan,
        critical_weights=weights, n=n, rod=rod, psi0_deg=psi0_deg, converged=converged, reason=reason, mode=mode,
        mode_s_nodes=np.arange(n + 1) / n, mode_displacement=disp, mode_lateral=np.hypot(disp[:, 0], disp[:, 1]),
        mode_plane_deg=np.degrees(np.arctan2(disp[:, 1], disp[:, 0])), max_asymmetry=asym,
        wall_time_s=time.perf_counter() - t0)


def critical_weights(rods, n: int = 100, **kwargs) -> list[BucklingResult]:
    """``critical_weight`` of each rod (a sweep); the untwisted references are shared (cached)."""
    return [critical_weight(rod, n, **kwargs) for rod in rods]
