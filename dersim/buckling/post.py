"""Past the critical weight: the bent equilibria of the upright rod, and the pitchfork they form.

Past ``|W_cr|`` the straight state is unstable and a bent equilibrium branches off (a
supercritical pitchfork). Each point is solved from the straight state pushed along the first
mode by ``imperfection`` (lateral tip displacement): the relaxation follows damped motion and
settles on the stable state (bent above ``W_cr``, straight below); ``method="newton"`` may stop on
the unstable straight state, which the stability check then leaves along its unstable mode
(``solvers.solve``). Each equilibrium carries its stability verdict.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from dersim.buckling.critical import BucklingResult, critical_weight, weight_scene
from dersim.params import RodParams
from dersim.rod.state import RodState
from dersim.solvers.solve import solve
from dersim.validate import check_choice, check_int, check_positive

__all__ = ["PostBucklingPoint", "PostBucklingResult", "post_buckling", "BENT_TOL"]

BENT_TOL = 1e-4  # lateral tip deflection above which an equilibrium counts as bent


@dataclass
class PostBucklingPoint:
    """One equilibrium at ``|W|``: its tip deflection and stability."""

    W: float
    W_ratio: float  # |W| / |W_cr|
    tip_deflection: float  # lateral distance of the tip from the Z axis
    tip_height: float  # Z of the tip
    bent: bool
    stable: bool
    lowest_eigenvalue: float  # of the equilibrium's mass-scaled stiffness
    converged: bool
    reason: str
    wall_time_s: float
    result: object = None  # the Result

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "result"}


@dataclass
class PostBucklingResult:
    """Equilibria past (and before) ``|W_cr|`` and the check of the pitchfork.

    ``sqrt_coefficient`` is ``C`` in ``tip = C sqrt(|W|/|W_cr| - 1)`` fitted to the bent points with
    ``|W|/|W_cr| - 1 <= near``; ``sqrt_spread`` the largest relative deviation of those points from
    the fit; ``sqrt_exponent`` the log-log slope of tip against ``|W|/|W_cr| - 1`` (1/2 for a
    pitchfork). ``supercritical``: straight below ``W_cr``, bent and stable above, the amplitude
    vanishing like a square root at ``W_cr``.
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


def post_buckling(rod: RodParams, W_values, n: int = 50, *, imperfection: float = 1e-3, method: str = "dr",
                  psi0_deg: float = 0.0, tol: float = 1e-9, buckling: BucklingResult | None = None, device=None,
                  near: float = 0.05) -> PostBucklingResult:
    """Equilibria of the upright rod under ``-|W| e_Z`` for each ``|W|`` in ``W_values``.

    Parameters
    ----------
    rod : RodParams
    W_values : sequence of float
        Weight magnitudes ``|W|`` (positive), below and above ``|W_cr|``.
    n : int
    imperfection : float
        Lateral tip amplitude of the push along the first mode that each solve starts from.
    method : {"dr", "newton"}
    tol : float
        Residual tolerance of the solves.
    buckling : BucklingResult, optional
        A precomputed ``critical_weight(rod, n)`` (same ``n`` and ``psi0_deg``).
    near : float
        Points with ``0 < |W|/|W_cr| - 1 <= near`` enter the square-root fit.
    """
    if not isinstance(rod, RodParams):
        raise ValueError(f"rod must be a RodParams, got {type(rod).__name__}")
    check_choice("method", method, ("dr", "newton"))
    n = check_int("n", n, 5)
    imperfection = check_positive("imperfection", imperfection)
    near = check_positive("near", near)
    W_values = [check_positive("W_values[]", w) for w in np.atleast_1d(np.asarray(W_values, dtype=float))]
    t0 = time.perf_counter()
    if buckling is None:
        buckling = critical_weight(rod, n, psi0_deg=psi0_deg, device=device, reference=False)
    elif not isinstance(buckling, BucklingResult):
        raise ValueError(f"buckling must be a BucklingResult (critical_weight's), got {type(buckling).__name__}")
    elif buckling.n != n:
        raise ValueError(f"buckling was computed with n = {buckling.n}, not {n}")
    elif buckling.rod != rod or getattr(buckling, "psi0_deg", psi0_deg) != psi0_deg:
        raise ValueError("buckling was computed for another rod than this one: give critical_weight(rod, n)'s "
                         "result for the same rod, or none")
    W_cr = buckling.W_cr
    scene0 = weight_scene(rod, psi0_deg, 1.0)
    start = RodState(RodState.straight(scene0, n).q + imperfection * buckling.mode)
    points = []
    for W in W_values:
        t1 = time.perf_counter()
        res = solve(weight_scene(rod, psi0_deg, W), n, method=method, tol=tol, initial=start, device=device)
        tip = float(np.hypot(*res.tip[:2]))
        st = res.stability
        points.append(PostBucklingPoint(
            W=W, W_ratio=W / W_cr, tip_deflection=tip, tip_height=float(res.tip[2]), bent=tip > BENT_TOL,
            stable=bool(st is not None and st.stable), lowest_eigenvalue=math.nan if st is None else st.lowest_eigenvalue,
            converged=bool(res.converged), reason=res.reason, wall_time_s=time.perf_counter() - t1, result=res))
    C, spread, exponent = _sqrt_fit(points, near)
    below = [p for p in points if p.W_ratio < 1.0]
    above = [p for p in points if p.W_ratio > 1.0]
    supercritical = bool(
        above and all(p.converged for p in points) and all(not p.bent for p in below)
        and all(p.bent and p.stable for p in above) and np.isfinite(C) and C > 0 and spread < 0.1)
    return PostBucklingResult(rod=rod, n=n, W_cr=W_cr, points=points, sqrt_coefficient=C, sqrt_spread=spread,
                              sqrt_exponent=exponent, supercritical=supercritical, wall_time_s=time.perf_counter() - t0)


def _sqrt_fit(points, near):
    """Least squares ``tip = C sqrt(r - 1)`` over bent points with ``0 < r - 1 <= near``, the
    largest relative deviation from it, and the log-log slope (0.5 for a pitchfork)."""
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
