"""The relaxed discrete rod against exact and planar-elastica solutions (physics.md section 9).

Each test states its reference in a comment. Tolerances come from the discretisation: the rod is
second order in h = 1/N (docs/convergence.md), with an error constant measured below 0.2, so at
N = 100 the fields are good to ~2e-5 and at N = 50 to ~1e-4.
"""

import numpy as np
import pytest
from scipy.integrate import solve_bvp

from dersim import LoadBody, LoadTipForce, LoadTipMoment, RodParams, Scene
from dersim.relax import RelaxOptions, relax
from dersim.solve import solve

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


@pytest.mark.parametrize("method", ["dr", "newton"])
def test_terminal_moment_gives_a_circular_arc(method):
    # m = M_Y e_Y on an untwisted rod with e_y(0) = e_Y: ky = M_Y everywhere and kx = 0, so the
    # rod is a circle of radius 1/1.2 in the X-Z plane; e_z' = ky e_x bends it toward +X and the
    # tip is at ((1 - cos 1.2)/1.2, 0, sin(1.2)/1.2).
    scene = Scene(RodParams(lam=1.0, eta=0.675), loads=(LoadTipMoment((0.0, 1.2, 0.0)),))
    r = solve(scene, 100, method=method, tol=TOL)
    assert r.converged and r.residual < TOL
    assert np.max(np.abs(r.kappa_t - 1.2)) < 1e-3
    exact = np.array([(1 - np.cos(1.2)) / 1.2, 0.0, np.sin(1.2) / 1.2])
    assert np.max(np.abs(r.tip - exact)) < 5e-5
    # The root holds the applied moment exactly (global balance).
    assert r.root_bending_moment == pytest.approx(1.2, abs=1e-9)
    assert len(r.curvature_nodes) == 0  # a uniform arc has no concentrated curvature


@pytest.mark.parametrize("method", ["dr", "newton"])
def test_tip_force_cantilever_matches_planar_elastica(method):
    # P = e_X at the tip, P L^2/EI = 1: n = P, theta'' = -cos(theta). Bisshopp & Drucker (1945):
    # tip deflection ~0.302 across and ~0.056 along.
    scene = Scene(RodParams(lam=1.0, eta=1.0), loads=(LoadTipForce((1.0, 0.0, 0.0)),))
    r = solve(scene, 50, method=method, tol=TOL)
    assert r.converged and r.residual < TOL
    x, z = planar_cantilever(lambda s, th: -np.cos(th))
    assert x == pytest.approx(0.3017, abs=5e-4)
    assert r.tip[0] == pytest.approx(x, rel=5e-3)
    shortening = 1 - r.tip[2]
    assert shortening == pytest.approx(1 - z, rel=5e-3)
    assert abs(r.tip[1]) < 1e-9


@pytest.mark.parametrize("method", ["dr", "newton"])
def test_horizontal_cantilever_under_its_own_weight(method):
    # Body force W (-e_X), W = 3, perpendicular to the rest tangent. n(s) = -W (1 - s) e_X, so
    # theta'' = -(t x n).e_Y = W (1 - s) cos(theta), bending toward -X.
    W = 3.0
    scene = Scene(RodParams(lam=0.5, eta=1.25, section="circular"), loads=(LoadBody((-W, 0.0, 0.0)),))
    r = solve(scene, 50, method=method, tol=TOL)
    assert r.converged and r.residual < TOL
    x, z = planar_cantilever(lambda s, th: W * (1 - s) * np.cos(th))
    assert r.tip[0] == pytest.approx(x, rel=5e-3)
    assert r.tip[2] == pytest.approx(z, rel=5e-3)
    # Root force is the whole weight; root moment the weight's moment about the clamp.
    assert np.allclose(r.root_force, [-W, 0.0, 0.0], atol=1e-9)
    # The stretching penalty EA = max(EI)/h^2 leaves a strain of at most T h^2/max(EI), with
    # the tension T at most W at the root.
    assert r.max_strain < 1.05 * W / (50**2 * 2.0)


def test_result_reports_failure_honestly():
    # Ten steps cannot relax a bent rod: the result must say so, with its residual and reason.
    scene = Scene(RodParams(lam=1.0), loads=(LoadTipForce((1.0, 0.0, 0.0)),))
    r = relax(scene, 20, options=RelaxOptions(tol=TOL, max_iter=10))
    assert not r.converged
    assert r.iterations == 10
    assert r.residual > TOL
    assert "iteration cap" in r.reason


def test_newton_and_relaxation_reach_the_same_discrete_equilibrium():
    # Both solve the same discrete equations (the fused force kernel): at a residual of 1e-8
    # their root moment, drag and shape agree far below the discretisation error.
    from dersim import AeroLaw, LoadAero

    scene = Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=360.0),
                  loads=(LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon())))
    a = solve(scene, 24, method="dr", tol=1e-8)
    b = solve(scene, 24, method="newton", tol=1e-8)
    assert a.converged and b.converged
    assert b.root_bending_moment == pytest.approx(a.root_bending_moment, rel=1e-6)
    assert b.drag == pytest.approx(a.drag, rel=1e-6)
    assert np.max(np.abs(a.positions - b.positions)) < 1e-6


def test_divergence_is_detected_and_recovered():
    # A pseudo-time step 40 times the stable one blows the relaxation up; the solver must see
    # it (a node far beyond the rod's reach) and restart with a smaller step, not report junk.
    scene = Scene(RodParams(lam=1.0, eta=1.0), loads=(LoadTipForce((1.0, 0.0, 0.0)),))
    r = relax(scene, 20, options=RelaxOptions(tol=1e-7, dt_max=40.0, dt0=40.0))
    assert r.converged and "after divergence" in r.reason
    x, z = planar_cantilever(lambda s, th: -np.cos(th))
    assert r.tip[0] == pytest.approx(x, rel=5e-3)
