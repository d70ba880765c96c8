"""The discrete rod against exact and planar-elastica solutions (docs/physics.md, "Verification anchors").

Each test states its reference in a comment. Tolerances come from the discretisation: the rod is
second order in h = 1/N (docs/convergence.md), with an error constant measured below 0.3, so at
N = 100 the fields are good to ~3e-5 and at N = 400 to ~2e-6. The default method (the relaxation)
runs at N = 100 and 400; Newton, which solves the same equations, at N = 100.
"""

import numpy as np
import pytest
from scipy.integrate import solve_bvp

from dersim import AeroLaw, LoadAero, LoadBody, LoadTipForce, LoadTipMoment, RodParams, Scene
from dersim.cases import CASES
from dersim.solvers import solve
from dersim.solvers.relax import RelaxOptions

TOL = 1e-7


def planar_cantilever(load, n_mesh=400):
    """Planar elastica ``theta'' = g(s, theta)`` with ``theta(0) = 0``, ``theta'(1) = 0``.

    ``theta`` is the tangent's angle from e_Z toward e_X, so the tangent is (sin, 0, cos) and the
    moment is ``theta' e_Y`` with EI = 1. From ``m' + e_z x n = 0``: ``theta'' = -(t x n).e_Y``.
    Returns the tip (x, z).
    """
    def rhs(s, y):
        return np.vstack([y[1], load(s, y[0])])

    s = np.linspace(0, 1, n_mesh)
    sol = solve_bvp(rhs, lambda a, b: np.array([a[0], b[1]]), s, np.zeros((2, s.size)), tol=1e-10,
                    max_nodes=100000)
    assert sol.status == 0
    fine = np.linspace(0, 1, 20001)
    th = sol.sol(fine)[0]
    x = np.trapezoid(np.sin(th), fine)
    z = np.trapezoid(np.cos(th), fine)
    return x, z



CASES_N = [("dr", 100), ("dr", 400), ("newton", 100)]


@pytest.mark.parametrize("method, n", CASES_N)
def test_terminal_moment_gives_a_circular_arc(method, n):
    # m = M_Y e_Y on an untwisted rod with e_y(0) = e_Y: ky = M_Y everywhere and kx = 0, so the
    # rod is a circle of radius 1/1.2 in the X-Z plane; e_z' = ky e_x bends it toward +X and the
    # tip is at ((1 - cos 1.2)/1.2, 0, sin(1.2)/1.2). The discrete arc's turn per vertex is
    # 2 atan(l ky / 2), which makes ky = 1.2 (1 - (0.6 h)^2 + ...): second order.
    scene = Scene(RodParams(lam=1.0, eta=0.675), loads=(LoadTipMoment((0.0, 1.2, 0.0)),))
    r = solve(scene, n, method=method, tol=TOL)
    assert r.converged and r.residual < TOL
    h = 1.0 / n
    assert np.max(np.abs(r.kappa_t - 1.2)) < 0.5 * h**2 * 1.2 + 1e-7
    exact = np.array([(1 - np.cos(1.2)) / 1.2, 0.0, np.sin(1.2) / 1.2])
    assert np.max(np.abs(r.tip - exact)) < 0.3 * h**2
    # The root holds the applied moment exactly (global balance).
    assert r.root_bending_moment == pytest.approx(1.2, abs=1e-9)
    assert len(r.curvature_nodes) == 0  # a uniform arc has no concentrated curvature
    assert r.stable


@pytest.mark.parametrize("method, n", CASES_N)
def test_tip_force_cantilever_matches_planar_elastica(method, n):
    # P = e_X at the tip, P L^2/EI = 1: n = P, theta'' = -cos(theta). Bisshopp & Drucker (1945):
    # tip deflection ~0.302 across and ~0.056 along.
    scene = Scene(RodParams(lam=1.0, eta=1.0), loads=(LoadTipForce((1.0, 0.0, 0.0)),))
    r = solve(scene, n, method=method, tol=TOL)
    assert r.converged and r.residual < TOL
    x, z = planar_cantilever(lambda s, th: -np.cos(th))
    assert x == pytest.approx(0.3017, abs=5e-4)
    h = 1.0 / n
    assert abs(r.tip[0] - x) < 0.3 * h**2
    assert abs(r.tip[2] - z) < 0.3 * h**2
    assert abs(r.tip[1]) < 1e-9
    assert r.stable


@pytest.mark.parametrize("method, n", CASES_N)
def test_horizontal_cantilever_under_its_own_weight(method, n):
    # Body force W (-e_X), W = 3, perpendicular to the rest tangent. n(s) = -W (1 - s) e_X, so
    # theta'' = -(t x n).e_Y = W (1 - s) cos(theta), bending toward -X.
    W = 3.0
    scene = Scene(RodParams(lam=0.5, eta=1.25, section="circular"), loads=(LoadBody((-W, 0.0, 0.0)),))
    r = solve(scene, n, method=method, tol=TOL)
    assert r.converged and r.residual < TOL
    x, z = planar_cantilever(lambda s, th: W * (1 - s) * np.cos(th))
    h = 1.0 / n
    assert abs(r.tip[0] - x) < 0.3 * h**2
    assert abs(r.tip[2] - z) < 0.3 * h**2
    # Root force is the whole weight (global balance, exact).
    assert np.allclose(r.root_force, [-W, 0.0, 0.0], atol=1e-12)
    # The rod is inextensible: its edges keep their length to round-off.
    assert r.max_strain < 1e-12


def test_result_reports_failure_honestly():
    # Ten steps cannot relax a bent rod: the result must say so, with its residual and reason.
    scene = Scene(RodParams(lam=1.0), loads=(LoadTipForce((1.0, 0.0, 0.0)),))
    r = solve(scene, 20, tol=TOL, max_iter=10, check_stability=False)
    assert not r.converged
    assert r.iterations == 10
    assert r.residual > TOL
    assert "iteration cap" in r.reason


def _must_show_scenes():
    out = {"default": Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=360.0), 0.0,
                            (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon())))}
    out.update({name: c.scene() for name, c in CASES.items()})
    out["arc-0"] = Scene(RodParams(lam=0.0022, eta=0.675), loads=(LoadTipMoment((0.0, 1.2, 0.0)),))
    out["arc-360"] = Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=360.0), loads=(LoadTipMoment((0.0, 1.2, 0.0)),))
    out["elastica"] = Scene(RodParams(lam=1.0, eta=1.0), loads=(LoadTipForce((1.0, 0.0, 0.0)),))
    out["cantilever"] = Scene(RodParams(lam=0.5, eta=1.25, section="circular"), loads=(LoadBody((-3.0, 0.0, 0.0)),))
    return out


MUST_SHOW = _must_show_scenes()


@pytest.mark.parametrize("name", list(MUST_SHOW))
def test_newton_and_relaxation_reach_the_same_discrete_equilibrium(name):
    # Both solve G(q) = 0 of one force kernel: at residuals of 1e-11 their root moment, drag and
    # tip agree to 1e-8 relative, far below the discretisation error (~1e-4 at N = 50).
    scene = MUST_SHOW[name]
    a = solve(scene, 50, method="dr", tol=1e-11)
    b = solve(scene, 50, method="newton", tol=1e-11)
    assert a.converged and b.converged
    scale = max(1.0, abs(a.root_bending_moment))
    assert abs(a.root_bending_moment - b.root_bending_moment) < 1e-8 * scale
    assert abs(a.drag - b.drag) < 1e-8 * max(1.0, abs(a.drag))
    assert np.max(np.abs(a.tip - b.tip)) < 1e-8


@pytest.mark.parametrize("n", [50, 1000])
@pytest.mark.parametrize("name", ["default", "eelgrass", "arc-360", "cantilever"])
def test_relaxation_steps_do_not_grow_with_n(name, n):
    # In strain coordinates the mass-scaled stiffness has a condition number independent of N
    # (docs/solvers.md): every scene of the table relaxes to 1e-6 in at most 1,000 steps, at
    # N = 50 as at N = 1000 (measured: tens; docs/solvers.md, "Steps and solver time against N").
    r = solve(MUST_SHOW[name], n, tol=1e-6, check_stability=False)
    assert r.converged and r.iterations <= 1000


def test_blow_up_is_detected_and_recovered():
    # A pseudo-time step 13 times the largest stable one blows the relaxation up; the solver must see
    # it (a vertex turning by more than 2 rad) and restart with a smaller step, not report junk.
    scene = Scene(RodParams(lam=1.0, eta=1.0), loads=(LoadTipForce((1.0, 0.0, 0.0)),))
    r = solve(scene, 20, tol=1e-7, relax_options=RelaxOptions(dt_max=20.0, dt0=20.0))
    assert r.converged and "after a blow-up" in r.reason
    x, z = planar_cantilever(lambda s, th: -np.cos(th))
    assert abs(r.tip[0] - x) < 0.3 / 20**2
