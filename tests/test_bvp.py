"""The continuum reference (``dersim.bvp``): closed forms, independent references, identities,
failure reporting and the self-weight buckling load. docs/physics.md ("Equilibrium" to "Verification anchors")."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
import scipy.special

from dersim import (AeroLaw, LoadAero, LoadBody, LoadTipForce, LoadTipMoment, RodParams, Scene,
                    Section)
from dersim.solvers.bvp import (N_STATE, _RodBVP, _unloaded_state, critical_weight_bvp, solution_spline,
                        solve_bvp)

RIBBON = dict(lam=0.0022, eta=0.675)


def upright_ribbon(twist_deg=360.0, psi0_deg=0.0):
    """The paper's flexible ribbon upright in flow: W = -1.93, C_Y = 30 (Table 2, Fig. 4d)."""
    rod = RodParams(twist_deg=twist_deg, section=Section.RIBBON, **RIBBON)
    return Scene(rod, psi0_deg, (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon())))


@pytest.fixture(scope="module")
def ribbon360():
    return solve_bvp(upright_ribbon(360.0))


def integrate(result, scene, integrand, per_segment=4001):
    """``int_0^1 integrand(y, f, f_aero) ds`` by Simpson's rule on the collocation interpolant.

    The ribbon's drag has corners where ``c11 = e_x.e_X`` changes sign; Simpson across a corner
    errs by ~ jump * h^2 (5e-8 here), so the panels are split there, at corners located
    independently of the solver (roots of the interpolated c11), which restores O(h^4).
    """
    spline = solution_spline(result)
    probe = np.linspace(0.0, 1.0, 4001)
    c11 = spline(probe)[3]
    cuts = [scipy.optimize.brentq(lambda x: spline(x)[3], probe[i], probe[i + 1], xtol=1e-15)
            for i in np.nonzero(c11[:-1] * c11[1:] < 0)[0]]
    edges = np.concatenate([[0.0], cuts, [1.0]])
    total = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        s = np.linspace(a, b, per_segment)
        y = spline(s)
        f_aero = scene.load(LoadAero).per_length(y[9:12].T, y[3:6].T, y[6:9].T)
        f = f_aero + np.asarray(scene.load(LoadBody).force)
        total = total + scipy.integrate.simpson(integrand(y, f, f_aero), x=s, axis=0)
    return total


# --------------------------------------------------------------------------------------------
# Closed forms and independent references
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("lam", [1.0, 0.0022])
def test_terminal_moment_gives_a_circular_arc(lam):
    # With n = 0, m' = 0, so m = M = 1.2 e_Y everywhere. e_y(0) = e_Y and the bending keeps it
    # there, so ky = m.e_y = 1.2, kx = lam m.e_x = 0, tw = eta m.e_z = 0, and e_z' = ky e_x with
    # e_x = e_y x e_z: e_z = (sin 1.2 s, 0, cos 1.2 s), a circle of radius 1/1.2 bending toward +X.
    # Tip: ((1 - cos 1.2)/1.2, 0, sin 1.2/1.2). Exact, so only the collocation error (tol 1e-8,
    # 4th order) remains: 1e-7 is generous.
    scene = Scene(RodParams(lam=lam, eta=0.675), 0.0, (LoadTipMoment((0.0, 1.2, 0.0)),))
    res = solve_bvp(scene)
    assert res.converged, res.reason
    k = 1.2
    np.testing.assert_allclose(res.kappa_t, k, atol=1e-7)
    np.testing.assert_allclose(res.ky, k, atol=1e-7)
    np.testing.assert_allclose(res.kx, 0.0, atol=1e-7)
    np.testing.assert_allclose(res.twist, 0.0, atol=1e-7)
    np.testing.assert_allclose(res.tip, [(1 - math.cos(k)) / k, 0.0, math.sin(k) / k], atol=1e-8)
    np.testing.assert_allclose(res.root_moment, [0.0, k, 0.0], atol=1e-10)
    assert res.root_bending_moment == pytest.approx(k, abs=1e-10)
    np.testing.assert_allclose(res.root_force, 0.0, atol=1e-12)
    assert res.drag == 0.0  # no flow
    # A uniform arc has no curvature node.
    assert res.curvature_nodes.size == 0


def planar_elastica_tip(P):
    """Independent reference: the cantilever under a tip force P e_X stays in the X-Z plane.

    theta = angle of e_z from e_Z toward e_X; ky = theta' = m_Y; m' = n x e_z with n = P e_X gives
    m_Y' = -P cos(theta). So theta'' = -P cos theta, theta(0) = 0, theta'(1) = 0 (free end);
    shooting on theta'(0), tip = (int sin theta, 0, int cos theta).
    """

    def shoot(q):
        sol = scipy.integrate.solve_ivp(
            lambda s, u: [u[1], -P * math.cos(u[0]), math.sin(u[0]), math.cos(u[0])],
            (0.0, 1.0), [0.0, q, 0.0, 0.0], rtol=1e-13, atol=1e-14, method="DOP853")
        return sol.y[:, -1]

    q = scipy.optimize.brentq(lambda q: shoot(q)[1], 0.1 * P, 1.5 * P, xtol=1e-15)
    end = shoot(q)
    return np.array([end[2], 0.0, end[3]]), q


def test_tip_force_elastica_matches_planar_shooting_and_bisshopp_drucker():
    scene = Scene(RodParams(lam=1.0, eta=1.0), 0.0, (LoadTipForce((1.0, 0.0, 0.0)),))
    res = solve_bvp(scene)
    assert res.converged, res.reason
    tip_ref, q = planar_elastica_tip(1.0)
    # Two independent solutions of the same problem; both errors are ~1e-10, so 1e-6 is loose.
    np.testing.assert_allclose(res.tip, tip_ref, atol=1e-6)
    # m_Y(0) = theta'(0) and n(0) = P (no distributed load).
    np.testing.assert_allclose(res.root_moment, [0.0, q, 0.0], atol=1e-6)
    np.testing.assert_allclose(res.root_force, [1.0, 0.0, 0.0], atol=1e-12)
    # Bisshopp & Drucker (1945), P L^2/EI = 1: deflection 0.302 L, shortening 0.056 L (3 digits).
    assert res.tip[0] == pytest.approx(0.302, abs=1e-3)
    shortening = 1.0 - res.tip[2]
    assert shortening == pytest.approx(0.056, abs=1e-3)


def test_unloaded_rod_is_straight_and_twisted():
    # No load: n = m = 0 and the frame turns at tau0 about e_Z, so psi(s) = psi0 + tau0 s
    # (docs/physics.md, "Frames"), exactly; the guess is already the solution.
    scene = Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=360.0), 30.0, ())
    res = solve_bvp(scene)
    assert res.converged, res.reason
    np.testing.assert_allclose(res.positions, np.outer(res.s, [0, 0, 1]), atol=1e-12)
    expected = np.angle(np.exp(1j * (math.radians(30.0) + 2 * math.pi * res.s)))
    np.testing.assert_allclose(np.angle(np.exp(1j * (res.psi - expected))), 0.0, atol=1e-9)
    np.testing.assert_allclose(res.twist, 2 * math.pi, atol=1e-9)
    assert res.root_bending_moment == pytest.approx(0.0, abs=1e-12)


def test_natural_curvature_is_the_rest_shape():
    # ky0 = 1.2 and no load: m = 0, so ky = ky0, the same arc as the terminal-moment test but with
    # zero root moment: checks the sign of the constitutive law ky = ky0 + m.e_y/(EI)_y.
    scene = Scene(RodParams(lam=0.5, eta=1.0, ky0=1.2), 0.0, ())
    res = solve_bvp(scene)
    assert res.converged, res.reason
    k = 1.2
    np.testing.assert_allclose(res.tip, [(1 - math.cos(k)) / k, 0.0, math.sin(k) / k], atol=1e-10)
    np.testing.assert_allclose(res.root_moment, 0.0, atol=1e-12)


# --------------------------------------------------------------------------------------------
# The upright ribbon: identities of docs/physics.md, "Equilibrium", frames, curvature nodes
# --------------------------------------------------------------------------------------------

def test_upright_ribbon_root_reactions_satisfy_the_integral_identities(ribbon360):
    scene = upright_ribbon(360.0)
    res = ribbon360
    assert res.converged, res.reason
    assert res.residual <= 1e-8  # scipy's own verdict at tol = 1e-8
    # n(0) = n(1) + int f ds with n(1) = 0. Quadrature error ~1e-13, collocation ~1e-12.
    root_force = integrate(res, scene, lambda y, f, fa: f)
    np.testing.assert_allclose(res.root_force, root_force, atol=1e-9 * np.abs(root_force).max())
    # m(0) = m(1) + r(1) x n(1) + int r x f ds, here just int r x f ds (docs/physics.md, "Equilibrium").
    root_moment = integrate(res, scene, lambda y, f, fa: np.cross(y[0:3].T, f))
    np.testing.assert_allclose(res.root_moment, root_moment, atol=1e-6)
    assert np.abs(res.root_moment - root_moment).max() < 1e-9  # what it actually reaches
    # D = int f_aero . e_X ds (docs/physics.md, "Dimensionless groups and outputs"): the ODE's extra
    # component against quadrature.
    drag = integrate(res, scene, lambda y, f, fa: fa[:, 0])
    assert res.drag == pytest.approx(drag, rel=1e-10)
    # The clamp reaction's X part is the whole drag (the weight is along Z).
    assert res.root_force[0] == pytest.approx(res.drag, rel=1e-10)


def test_frames_stay_orthonormal_on_a_twisted_bent_rod(ribbon360):
    # The ODE keeps E E^T = I exactly; the collocation keeps it to its own error. On the mesh the
    # deviation is ~1e-12; the uniform output grid comes from the cubic interpolant (~tol).
    res = ribbon360
    E = res.frames
    err_grid = np.abs(np.einsum("kij,klj->kil", E, E) - np.eye(3)).max()
    assert err_grid < 1e-6
    assert res.bvp.frame_error < 1e-9
    # The rows are right-handed: e_x x e_y = e_z.
    np.testing.assert_allclose(np.cross(E[:, 0], E[:, 1]), E[:, 2], atol=1e-6)
    # And e_z = r' (unshearable), between the mesh nodes too: the derivative of the interpolated
    # centreline against the interpolated tangent, both within the collocation error.
    spline = solution_spline(res)
    s = np.linspace(0.0, 1.0, 3001)
    np.testing.assert_allclose(spline.derivative()(s)[0:3], spline(s)[9:12], atol=1e-6)


def test_upright_ribbon_has_the_papers_two_curvature_nodes(ribbon360):
    # Paper, Fig. 4d/f: tau0 = 360 deg, C_Y = 30, psi0 = 0: nodes at s ~ 0 and 0.4.
    res = ribbon360
    assert res.curvature_nodes.size == 2
    np.testing.assert_allclose(res.curvature_nodes, [0.0, 0.4], atol=0.05)
    # Fields of the Result are consistent with each other.
    np.testing.assert_allclose(res.kappa_t, np.hypot(res.kx, res.ky))
    c11, c21 = res.frames[:, 0, 0], res.frames[:, 1, 0]
    np.testing.assert_allclose(res.psi, np.arctan2(-c21, c11))
    np.testing.assert_allclose(res.tip, res.positions[-1], atol=1e-14)
    assert res.n == res.bvp.s.size and res.method == "bvp" and res.max_strain == 0.0


def test_tolerance_study_shows_the_reference_accuracy():
    # scipy's tol bounds the relative residual; the 4th-order collocation makes the error in the
    # reported numbers far smaller. Measured (docs/bvp.md): tol 1e-6 vs 1e-10 differ by ~1e-9 in
    # Mbar and D, tol 1e-8 vs 1e-10 by ~1e-12. Assert the 1e-6 / 1e-8 gap is below 1e-8, so the
    # default is far below the ~1e-7 the discrete rod is compared at.
    scene = upright_ribbon(0.0)
    coarse = solve_bvp(scene, tol=1e-6)
    fine = solve_bvp(scene, tol=1e-8)
    assert coarse.converged and fine.converged
    assert coarse.root_bending_moment == pytest.approx(fine.root_bending_moment, rel=1e-8)
    assert coarse.drag == pytest.approx(fine.drag, rel=1e-8)
    np.testing.assert_allclose(coarse.tip, fine.tip, atol=1e-8)


# --------------------------------------------------------------------------------------------
# Solver mechanics: Jacobian, warm starts, continuation, failure
# --------------------------------------------------------------------------------------------

def test_analytic_jacobian_matches_central_differences():
    # A random, non-orthonormal state (Newton iterates are not frames either) with all loads on.
    scene = Scene(RodParams(lam=0.3, eta=0.7, twist_deg=200, kx0=0.2, ky0=-0.4), 20.0,
                  (LoadBody((0.5, -1.0, -2.0)), LoadAero(30.0, AeroLaw.ribbon())))
    model = _RodBVP(scene, 0.8)
    s = np.linspace(0.0, 1.0, 9)
    rng = np.random.default_rng(3)
    y = _unloaded_state(scene, s) + 0.2 * rng.standard_normal((N_STATE, s.size))
    J = model.jac(s, y)
    h = 1e-6
    for j in range(N_STATE):
        dy = np.zeros_like(y)
        dy[j] = h
        fd = (model.rhs(s, y + dy) - model.rhs(s, y - dy)) / (2 * h)
        # Central differences err by ~h^2 |f'''| + eps |f|/h ~ 1e-9 on entries of O(10).
        np.testing.assert_allclose(J[:, j], fd, atol=1e-7, err_msg=f"column {j}")


def test_warm_start_reproduces_the_cold_solution(ribbon360):
    # A neighbouring psi0 from the stored 19-component state, and from positions and frames only
    # (n, m integrated from the tip): both must land on the cold-start equilibrium to ~tol.
    scene = upright_ribbon(360.0, psi0_deg=5.0)
    cold = solve_bvp(scene)
    warm = solve_bvp(scene, initial=ribbon360)
    stripped = dataclasses.replace(ribbon360, bvp=None)
    geometric = solve_bvp(scene, initial=stripped)
    for res in (cold, warm, geometric):
        assert res.converged, res.reason
        assert res.root_bending_moment == pytest.approx(cold.root_bending_moment, rel=1e-9)
        assert res.drag == pytest.approx(cold.drag, rel=1e-9)
    # The warm start went straight to the full load.
    assert len(warm.bvp.steps) == 1


def test_ramped_continuation_reaches_the_same_equilibrium():
    scene = Scene(RodParams(lam=0.16, eta=1.25, twist_deg=180, section=Section.CIRCULAR), 0.0,
                  (LoadBody((-4.605, 0.0, 0.0)),))
    direct = solve_bvp(scene)
    ramped = solve_bvp(scene, continuation=3)
    assert direct.converged and ramped.converged
    factors = [st["factor"] for st in ramped.bvp.steps]
    np.testing.assert_allclose(factors, [1 / 3, 2 / 3, 1.0], rtol=1e-12)
    # Same equilibrium to the solver's accuracy (tol 1e-8 gives ~1e-12 here).
    np.testing.assert_allclose(ramped.root_moment, direct.root_moment, atol=1e-9)
    np.testing.assert_allclose(ramped.tip, direct.tip, atol=1e-9)
    assert ramped.iterations > direct.iterations


def test_failure_is_reported_with_scipys_message():
    scene = Scene(RodParams(lam=1.0, eta=0.675), 0.0, (LoadTipMoment((0.0, 1.2, 0.0)),))
    # The 201-node initial mesh alone exceeds max_nodes = 5: scipy's status 1.
    res = solve_bvp(scene, max_nodes=5)
    assert res.converged is False
    assert "The maximum number of mesh nodes is exceeded." in res.reason
    assert res.bvp.status == 1
    # A tolerance at scipy's floor (100 eps) needs more nodes than allowed; the solver stops
    # without a pointless load ramp, and still says why. One below the floor is refused.
    res = solve_bvp(scene, tol=3e-14, max_nodes=1500)
    assert res.converged is False
    assert "solve_bvp status 1" in res.reason and "mesh nodes is exceeded" in res.reason
    assert res.residual > 3e-14
    assert len(res.bvp.steps) == 1
    with pytest.raises(ValueError, match="tol must be >= 2.2e-14"):
        solve_bvp(scene, tol=1e-15)


def test_a_load_step_newton_cannot_take_fails_quietly_and_says_where():
    # The daffodil at tau0 = 270, psi0 = 45 deg from the unloaded rod: the full load and half of it
    # are too far for Newton, whose iterates overflow on the way (scipy's status 1 and 2), and the
    # ramp's mesh outgrows max_nodes before the full load. The result says so, with the load
    # factors; numpy's overflow warnings on the rejected iterates are not shown.
    import warnings

    from dersim.cases import CASES
    from dersim.options import SceneOptions
    from dersim.sweep import SweepPoint, scene_for

    scene = scene_for(SceneOptions(case=CASES["daffodil"]), SweepPoint.of(twist_deg=270.0, psi0_deg=45.0))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = solve_bvp(scene, tol=1e-8, max_nodes=700)
    assert [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)] == []
    assert res.converged is False and "last converged load factor" in res.reason
    assert [s["status"] != 0 for s in res.bvp.steps][:3] == [True, True, False]
    assert np.all(np.isfinite(res.positions))


def test_the_load_ramps_meshes_do_not_grow_from_step_to_step():
    # The same daffodil point: each accepted step's mesh is refined where its first Newton solves
    # failed and ends far below its tolerance there; its start for the next step is coarsened back
    # (bvp._coarsened). So the accepted steps' meshes stay at the first one's size, and within
    # max_nodes = 1500 the ramp gets to 0.95 of the load, next to where it stalls (near 0.96)
    # (carried on unchanged, the meshes doubled from step to step and the ramp stopped at 0.75).
    import warnings

    from dersim.cases import CASES
    from dersim.options import SceneOptions
    from dersim.sweep import SweepPoint, scene_for

    scene = scene_for(SceneOptions(case=CASES["daffodil"]), SweepPoint.of(twist_deg=270.0, psi0_deg=45.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = solve_bvp(scene, tol=1e-8, max_nodes=1500)
    accepted = [s["nodes"] for s in res.bvp.steps if s["status"] == 0]
    assert len(accepted) >= 5 and max(accepted[1:]) <= accepted[0]
    assert res.bvp.load_factor >= 0.95 and not res.converged


def test_bad_arguments_raise():
    scene = Scene(RodParams(), 0.0, ())
    with pytest.raises(ValueError, match="n_mesh"):
        solve_bvp(scene, n_mesh=2)
    with pytest.raises(ValueError, match="continuation"):
        solve_bvp(scene, continuation=0)
    with pytest.raises(ValueError, match="kx0"):
        critical_weight_bvp(RodParams(kx0=0.1))


# --------------------------------------------------------------------------------------------
# Self-weight buckling
# --------------------------------------------------------------------------------------------

def greenhill():
    """theta'' + q (1 - s) theta = 0, theta(0) = 0, theta'(1) = 0 is solved by
    theta = sqrt(u) J_{-1/3}(2/3 sqrt(q) u^{3/2}), u = 1 - s, so q = (9/4) j^2 with j the first
    zero of J_{-1/3}: 7.83734744..."""
    j = scipy.optimize.brentq(lambda x: scipy.special.jv(-1.0 / 3.0, x), 1.0, 2.5, xtol=1e-15)
    return 2.25 * j * j


def test_greenhill_load_without_twist():
    q = greenhill()
    assert q == pytest.approx(7.837, rel=1e-3)
    w = critical_weight_bvp(RodParams(lam=1.0, eta=1.0))
    # Chebyshev collocation converges spectrally; the check is against the Bessel zero.
    assert w == pytest.approx(q, rel=1e-10)
    # Without twist the easy axis buckles first whatever lam <= 1 and eta are.
    assert critical_weight_bvp(RodParams(lam=0.0022, eta=5.0)) == pytest.approx(q, rel=1e-10)


def shooting_matrix(lam, eta, tau0, W):
    """Independent check: integrate the full linearised system (with the e_Z rows and eta) from
    theta(0) = 0, mu(0) = e_J and return mu(1) for J = X, Y, Z as a 3x3 matrix."""

    def rhs(s, u):
        th, mu = u[:3], u[3:]
        c, sn = math.cos(tau0 * s), math.sin(tau0 * s)
        ex, ey, ez = np.array([c, sn, 0.0]), np.array([-sn, c, 0.0]), np.array([0.0, 0.0, 1.0])
        dth = lam * (mu @ ex) * ex + (mu @ ey) * ey + eta * (mu @ ez) * ez
        dmu = W * (1.0 - s) * np.array([th[0], th[1], 0.0])
        return np.concatenate([dth, dmu])

    cols = []
    for J in range(3):
        u0 = np.zeros(6)
        u0[3 + J] = 1.0
        sol = scipy.integrate.solve_ivp(rhs, (0, 1), u0, rtol=1e-12, atol=1e-13, method="DOP853")
        cols.append(sol.y[3:, -1])
    return np.array(cols).T


def test_twist_raises_the_buckling_load_more_for_small_lambda_and_eta_does_not_matter():
    q = greenhill()
    tw = 360.0
    ribbon = critical_weight_bvp(RodParams(lam=0.0022, eta=0.675, twist_deg=tw))
    rod = critical_weight_bvp(RodParams(lam=0.16, eta=0.675, twist_deg=tw))
    # Paper Fig. 2b: L_r grows with tau0, more for small lambda.
    assert ribbon > rod > q
    # eta does not change it (paper Fig. 2b; the e_Z rows decouple).
    stiff_torsion = critical_weight_bvp(RodParams(lam=0.0022, eta=5.0, twist_deg=tw))
    assert stiff_torsion == pytest.approx(ribbon, rel=1e-6)
    # Neither does the clamp incidence (a rigid rotation about e_Z).
    assert critical_weight_bvp(RodParams(lam=0.0022, eta=0.675, twist_deg=tw), psi0_deg=37.0) == \
        pytest.approx(ribbon, rel=1e-9)
    # More twist, stronger (0 < 180 < 360 < 720 deg).
    loads = [critical_weight_bvp(RodParams(lam=0.0022, eta=0.675, twist_deg=t))
             for t in (0, 180, 360, 720)]
    assert np.all(np.diff(loads) > 0)
    # Independent shooting with the full 3-D system (eta = 5): det mu(1) changes sign at -W_cr
    # (a simple root for lam < 1, twisted) and not below it.
    tau0 = math.radians(tw)

    def det(W):
        return np.linalg.det(shooting_matrix(0.0022, 5.0, tau0, W))

    assert det(-ribbon * (1 - 1e-6)) * det(-ribbon * (1 + 1e-6)) < 0
    grid = np.linspace(0.05, 0.999, 12) * ribbon
    signs = np.sign([det(-w) for w in grid])
    assert np.all(signs == signs[0])


def test_nonlinear_solver_sees_the_pole_at_the_buckling_load():
    # Southwell's idea, with the nonlinear BVP: under a tiny lateral imperfection eps e_X, the
    # deflection of the upright rod grows like 1/(1 - |W|/W_cr), so 1/deflection is linear in W
    # near W_cr and vanishes there. Extrapolating from 98.5% and 99.5% of the linearised W_cr
    # must land on it; the other modes shift the zero by ~(1 - W/W_cr)^2 (measured 6e-6).
    rod = RodParams(lam=0.16, eta=1.0, twist_deg=360.0)
    w_cr = critical_weight_bvp(rod)
    eps = 1e-5
    W = np.array([0.985, 0.995]) * w_cr
    inv = []
    for w in W:
        res = solve_bvp(Scene(rod, 0.0, (LoadBody((eps, 0.0, -w)),)))
        assert res.converged, res.reason
        inv.append(eps / np.hypot(res.tip[0], res.tip[1]))
    pole = W[0] - inv[0] * (W[1] - W[0]) / (inv[1] - inv[0])
    assert pole == pytest.approx(w_cr, rel=1e-4)


def test_a_bvp_equilibrium_has_the_discrete_rods_stability_verdict():
    # An upright untwisted ribbon past its self-weight buckling load (W = -12 > Greenhill's 7.837):
    # the BVP stays on the straight state, which the discrete rod at the same N has unstable with
    # one mode, with the very eigenvalue the relaxation saw there before it left it (the same
    # straight state: to round-off). A stable state (the default scene) gets the verdict of the
    # relaxation's own equilibrium beside it: the lowest eigenvalue to the Krylov iteration's
    # RITZ_RTOL = 1e-3 of itself in each of the two checks (they agree to 3e-6 here).
    from dersim.solvers import solve

    column = Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=0.0), 0.0, (LoadBody.weight(-12.0),))
    bvp = solve(column, 40, method="bvp")
    dr = solve(column, 40)
    assert bvp.converged and bvp.stable is False and bvp.stability.unstable_modes == 1
    assert "UNSTABLE: the discrete rod at N = 40 has 1 unstable mode there" in bvp.reason
    assert bvp.stability.lowest_eigenvalue == pytest.approx(dr.unstable_equilibrium["lowest_stiffness_eigenvalue"],
                                                             rel=1e-9)
    default = Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=360.0), 0.0,
                    (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon())))
    bvp, dr = solve(default, 60, method="bvp"), solve(default, 60)
    assert bvp.stable is True and dr.stable is True
    assert bvp.stability.lowest_eigenvalue == pytest.approx(dr.stability.lowest_eigenvalue, rel=2e-3)
    assert solve(default, 60, method="bvp", check_stability=False).stability is None
