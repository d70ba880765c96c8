"""Invariances of the model, checked on random scenes (hypothesis), and representative extremes.

Symmetries hold exactly for the discrete rod, so two solves agree to the solver tolerance
(residual 1e-9 here, giving ~1e-7 in the outputs), far below the discretisation error.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dersim import AeroLaw, LoadAero, LoadBody, RodParams, Scene
from dersim.solvers.bvp import solve_bvp
from dersim.solvers import solve

N = 16
TOL = 1e-9
SETTINGS = settings(max_examples=5, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


def scene(lam, eta, twist, psi0, cauchy, W, section):
    return Scene(RodParams(lam=lam, eta=eta, twist_deg=twist, section=section), psi0,
                 (LoadBody.weight(W), LoadAero(cauchy, AeroLaw.for_section(section))))


@SETTINGS
@given(twist=st.floats(0, 360), psi_a=st.floats(0, 180), psi_b=st.floats(0, 180), cauchy=st.floats(1, 10),
       W=st.floats(-2, 5))
def test_isotropic_circular_rod_ignores_incidence(twist, psi_a, psi_b, cauchy, W):
    # lambda = 1 and a drag law without lift: turning the clamp about the rod's axis changes
    # nothing but the material frame, which neither the bending energy nor the loads see.
    a = solve(scene(1.0, 1.3, twist, psi_a, cauchy, W, "circular"), N, tol=TOL)
    b = solve(scene(1.0, 1.3, twist, psi_b, cauchy, W, "circular"), N, tol=TOL)
    assert a.converged and b.converged
    assert b.root_bending_moment == pytest.approx(a.root_bending_moment, rel=1e-6)
    assert b.drag == pytest.approx(a.drag, rel=1e-6)


@SETTINGS
@given(lam=st.floats(0.01, 1.0), twist=st.floats(0, 360), psi0=st.floats(0, 180), cauchy=st.floats(1, 10))
def test_ribbon_is_the_same_turned_half_a_turn(lam, twist, psi0, cauchy):
    # The rectangular section is symmetric under a half turn, and C_D, C_L have period 180 deg.
    a = solve(scene(lam, 0.8, twist, psi0, cauchy, -1.0, "ribbon"), N, tol=TOL)
    b = solve(scene(lam, 0.8, twist, psi0 + 180.0, cauchy, -1.0, "ribbon"), N, tol=TOL)
    assert a.converged and b.converged
    assert b.root_bending_moment == pytest.approx(a.root_bending_moment, rel=1e-6)
    assert b.drag == pytest.approx(a.drag, rel=1e-6)
    assert np.max(np.abs(a.positions - b.positions)) < 1e-6


@SETTINGS
@given(lam=st.floats(0.01, 1.0), twist=st.floats(0, 360), psi0=st.floats(0, 90), cauchy=st.floats(1, 10))
def test_mirror_image(lam, twist, psi0, cauchy):
    # Reflecting Y -> -Y turns a right-handed twist into a left-handed one and psi0 into -psi0;
    # the lift C_L = 0.8 sin(2 psi) changes sign with psi and with e_l, so the shape mirrors.
    a = solve(scene(lam, 0.8, twist, psi0, cauchy, -1.0, "ribbon"), N, tol=TOL)
    b = solve(scene(lam, 0.8, -twist, -psi0, cauchy, -1.0, "ribbon"), N, tol=TOL)
    assert a.converged and b.converged
    mirrored = b.positions * np.array([1.0, -1.0, 1.0])
    assert np.max(np.abs(a.positions - mirrored)) < 1e-6
    assert b.root_bending_moment == pytest.approx(a.root_bending_moment, rel=1e-6)
    assert b.drag == pytest.approx(a.drag, rel=1e-6)


def test_gale_on_a_many_turn_thin_ribbon_agrees_with_bvp():
    # C_Y = 1000 on the thin ribbon (lambda = 0.0022) with two turns of twist: 33 times the
    # paper's flow. The discrete rod converges and matches the continuum to its O(h^2) error,
    # measured as 3.5e-3, 9e-4, 2e-4 in Mbar at N = 100, 200, 400 (a sharp root curvature).
    sc = scene(0.0022, 0.675, 720.0, 0.0, 1000.0, -1.93, "ribbon")
    r = solve(sc, 200, tol=1e-8)
    # The reference at collocation tolerance 1e-6: Mbar and D agree with tol 1e-7 to 1e-11 (measured),
    # far inside the 2e-3 compared; tol 1e-8 only makes it three times slower (50 s against 15 s).
    ref = solve_bvp(sc, tol=1e-6)
    assert r.converged and ref.converged, (r.reason, ref.reason)
    assert r.stable
    assert r.root_bending_moment == pytest.approx(ref.root_bending_moment, rel=2e-3)
    assert r.drag == pytest.approx(ref.drag, rel=2e-3)


def test_thousand_edges_agrees_with_bvp():
    # N = 1000 relaxes in as many steps as N = 50, its residual's float64 floor far below 1e-8
    # (~eps N |M|); the answer is then within the O(h^2) error.
    sc = scene(0.0022, 0.675, 360.0, 0.0, 30.0, -1.93, "ribbon")
    r = solve(sc, 1000, tol=1e-8)
    ref = solve_bvp(sc, tol=1e-8)
    assert r.converged and ref.converged
    assert r.root_bending_moment == pytest.approx(ref.root_bending_moment, rel=2e-5)
    assert r.drag == pytest.approx(ref.drag, rel=2e-5)


def test_past_buckling_the_straight_rod_is_reported_unstable_and_left():
    # W = -20, beyond Greenhill's 7.837: the straight rod is an equilibrium but unstable; the
    # solver says so and returns the bent, stable state.
    sc = Scene(RodParams(lam=1.0, eta=1.0), 0.0, (LoadBody.weight(-20.0),))
    r = solve(sc, 40, tol=1e-7)
    assert r.converged and r.stable
    assert r.unstable_equilibrium["lowest_stiffness_eigenvalue"] < 0
    assert np.hypot(r.tip[0], r.tip[1]) > 0.5
    assert "unstable" in r.reason
