"""Folds of the continuum equilibrium (``dersim.solvers.bvp_fold``).

The case is the upright heavy column (lambda = 0.25, so the easy axis buckles first, at Greenhill's
|W| = 7.8373) with a small lateral tip force ``eps e_X``, the imperfection. The branch bent toward
-X, against the imperfection, exists only beyond a fold at |W_fold| > 7.8373; it is reached at
W = -12 from the column under the opposite imperfection (bent toward -X), followed toward smaller
|W| by ``bvp_branch`` until it fails, and the fold is then solved for by ``bvp_fold``.
"""

import functools
import math
import types

import numpy as np
import pytest
import scipy.integrate

from dersim import LoadBody, LoadTipForce, RodParams, Scene
from dersim.solvers.bvp import _RodBVP, critical_weight_bvp, solution_spline, solve_bvp
from dersim.solvers.bvp_fold import (_FoldBVP, _fundamental, BvpFold, bvp_branch, bvp_fold,
                                     shooting_singularity)

ROD = RodParams(lam=0.25, eta=1.0)
# |W_fold| from bvp_fold at tol 1e-10 (1790 and 1843 nodes); tol 1e-11 (4442, 4553 nodes) agrees
# to 1.1e-13, so these are exact to about 1e-12.
W_FOLD = {0.02: 8.143751431308711, 0.05: 8.392907486557414}
# The branch from W = -12 toward smaller |W| in steps of 0.5: -8.5 is the last point before both
# folds (|W_fold| = 8.14 and 8.39), -8.0 the first beyond them.
VALUES = np.arange(-12.0, -7.8, 0.5)


def column(eps):
    """``W -> Scene``: the upright column under its weight ``W`` and the tip force ``eps e_X``."""
    def scene_of(W):
        return Scene(ROD, 0.0, (LoadBody.weight(W), LoadTipForce((eps, 0.0, 0.0))))
    return scene_of


@functools.lru_cache(maxsize=None)
def case(eps):
    """The complementary branch of ``eps`` and its fold at tol 1e-6 and 1e-7 (computed once)."""
    scene_of = column(eps)
    # Under -eps the column's ramped equilibrium at W = -12 is bent toward -X: a guess on the
    # complementary branch of +eps (a loose tol: only a guess; the branch solves at 1e-6).
    start = solve_bvp(column(-eps)(-12.0), continuation=8, tol=1e-4, n_mesh=51)
    branch = bvp_branch(scene_of, VALUES, initial=start, tol=1e-6)
    folds = {tol: bvp_fold(scene_of, branch.values[-1], branch.last, tol=tol) for tol in (1e-6, 1e-7)}
    return types.SimpleNamespace(scene_of=scene_of, branch=branch, folds=folds)


@pytest.mark.parametrize("eps", [0.02, 0.05])
def test_branch_stops_past_the_fold(eps):
    br = case(eps).branch
    # The natural-parameter continuation cannot pass the fold: it solves down to W = -8.5 and
    # fails at the first value beyond the fold, saying where.
    assert br.values == list(VALUES[:-1]), br.reason
    assert br.failed_value == -8.0 and br.reason is not None and "-8" in br.reason
    # It stays on the complementary branch (bent toward -X, against the imperfection): the
    # warm-started solves have no fallback that could jump to the primary one. Its bend lessens
    # toward the fold (tip x rises monotonically, from -0.85 at W = -12 to -0.47 at -8.5).
    tips = np.array([r.tip[0] for r in br.results])
    assert np.all(tips < -0.3) and np.all(np.diff(tips) > 0)


@pytest.mark.parametrize("eps", [0.02, 0.05])
def test_fold_is_converged_in_tol(eps):
    folds = case(eps).folds
    for f in folds.values():
        assert isinstance(f, BvpFold) and f.converged and f.result.converged, f.message
        # The fold is beyond Greenhill's load and before the branch's last point (W = -8.5).
        assert -8.5 < f.value < -7.8373
    # tol 1e-6 -> 1e-7 moves the fold by 1.6e-9 (eps 0.02) and 5.8e-9 (0.05): the fold's value is
    # far more accurate than the residual tolerance (the collocation is 4th order).
    assert abs(folds[1e-6].value - folds[1e-7].value) < 2e-8
    # Against the tol-1e-10 value: measured errors 6.4e-10 and 1.0e-9; 1e-8 leaves a factor 10.
    assert abs(-folds[1e-7].value - W_FOLD[eps]) < 1e-8
    # The tip and Mbar are reported from the fold's state.
    f = folds[1e-7]
    np.testing.assert_array_equal(f.tip, f.result.tip)
    assert f.mbar == f.result.root_bending_moment > 0.5  # bent: 0.75 and 1.02 measured


@pytest.mark.parametrize("eps", [0.02, 0.05])
def test_null_vector_solves_the_linearised_problem(eps):
    c = case(eps)
    f = c.folds[1e-6]
    phi = f.null_spline()
    y = solution_spline(f.result)
    s = np.linspace(0.0, 1.0, 2001)
    P = phi(s)
    # The normalisation z(1) = int |phi|^2 = 1 (Simpson on 2001 points of the C1 interpolant:
    # its own error ~1e-10; the collocation meets z(1) = 1 to tol = 1e-6).
    assert scipy.integrate.simpson(np.einsum("im,im->m", P, P), x=s) == pytest.approx(1.0, abs=1e-6)
    # Nontrivial where it matters: the fold moves the tip sideways (phi_x(1) = 0.38 and 0.39
    # measured), in the bending plane X-Z only: the problem is planar, so the out-of-plane
    # parts (r_Y, e_x.e_Y, all of e_y's change, e_z.e_Y, n_Y, m_X, m_Z) vanish to round-off.
    assert phi(1.0)[0] > 0.1
    assert np.max(np.abs(P[[1, 4, 6, 7, 8, 10, 13, 15, 17]])) < 1e-10
    # The linearised equations, checked independently of the collocation (whose Lobatto IIIA
    # interpolant satisfies them exactly at nodes and midpoints, so those would prove nothing):
    # phi(0) shot along the fold's state by DOP853 to 1e-10 reproduces phi everywhere (measured
    # 3.7e-9 at tol 1e-6), and meets the tip conditions n(1) = m(1) = 0 linearised.
    shot = np.einsum("kij,j->ik", _fundamental(_RodBVP(f.result.scene), y, s), phi(0.0))
    assert np.max(np.abs(shot - P)) < 1e-7
    assert np.max(np.abs(shot[12:18, -1])) < 1e-7
    # The clamp's linearised conditions hold exactly (they are rows of the collocation's BCs).
    assert np.max(np.abs(phi(0.0)[:13])) < 1e-6
    # The linearisation is singular at the fold and not at the branch's last point 0.1-0.25 away:
    # the shooting matrix's sigma_min/sigma_max (measured 2e-11 and 8e-11 vs 4e-3 and 1e-2).
    assert f.sigma_ratio < 1e-8
    assert shooting_singularity(c.branch.last) > 1e-3


@pytest.mark.parametrize("eps", [0.02, 0.05])
def test_two_solutions_beyond_the_fold_none_before(eps):
    # Independent of the extended system: plain BVP solves at W_fold -+ delta. Near a quadratic
    # fold the branch is y = y* +- a sqrt(|W - W*|) phi beyond it, nothing before it.
    c = case(eps)
    f = c.folds[1e-6]
    y, phi = solution_spline(f.result), f.null_spline()
    s = np.linspace(0.0, 1.0, 2001)
    # a from the branch's last point (W = -8.5), projected on phi.
    d = solution_spline(c.branch.last)(s) - y(s)
    a = scipy.integrate.simpson(np.einsum("im,im->m", d, phi(s)), x=s)
    a /= math.sqrt(abs(c.branch.values[-1] - f.value))
    delta = 1e-3  # far above the fold's error (1e-8), small enough for the sqrt law (1 %)
    x0 = np.linspace(0.0, 1.0, 101)

    def solve(W, sign):
        m = _RodBVP(c.scene_of(W))
        guess = y(x0) + sign * a * math.sqrt(delta) * phi(x0)
        return scipy.integrate.solve_bvp(m.rhs, m.bc, x0, guess, fun_jac=m.jac, bc_jac=m.bc_jac,
                                         tol=1e-6, max_nodes=800)

    beyond = [solve(f.value - delta, sign) for sign in (1, -1)]
    assert all(sol.status == 0 for sol in beyond)
    tips = sorted(sol.y[0, -1] for sol in beyond)
    # Two distinct solutions, one on each side of the fold's tip, as far apart as the sqrt law
    # says (2 |a| sqrt(delta) phi_x(1); measured within 10 %, so 25 % leaves room).
    assert tips[0] < f.tip[0] < tips[1]
    predicted = 2.0 * abs(a) * math.sqrt(delta) * phi(1.0)[0]
    assert tips[1] - tips[0] == pytest.approx(predicted, rel=0.25)
    # Before the fold no solution is near: the same guesses fail (or, were they to converge,
    # would have to land far away, on another branch).
    for sign in (1, -1):
        sol = solve(f.value + delta, sign)
        assert sol.status != 0 or abs(sol.y[0, -1] - f.tip[0]) > 0.1


def test_koiter_scaling():
    # The imperfect symmetric bifurcation: |W_fold| - W_cr ~ eps^(2/3). From eps = 0.02 and 0.05
    # the exponent is 0.649 (0.306 and 0.556 above W_cr): the next term of the expansion is
    # O(eps^(2/3)) smaller, a few per cent here; 0.04 excludes 1/2 and 1 by far.
    w_cr = critical_weight_bvp(ROD)
    assert w_cr == pytest.approx(7.8373, abs=1e-4)
    rise = {eps: -case(eps).folds[1e-7].value - w_cr for eps in (0.02, 0.05)}
    exponent = math.log(rise[0.05] / rise[0.02]) / math.log(0.05 / 0.02)
    assert exponent == pytest.approx(2.0 / 3.0, abs=0.04)


def test_parameter_entering_nonlinearly():
    # p = q with W = -q^2: the same fold, at q* = sqrt(|W_fold|). This exercises the central
    # differences in p of a parameter that enters nonlinearly (Newton would stall on a wrong
    # d/dp); the fold value agrees with W's to the collocation error (tol 1e-6: ~1e-8).
    c = case(0.05)
    f = bvp_fold(lambda q: c.scene_of(-q * q), math.sqrt(8.5), c.branch.last, tol=1e-6)
    assert f.converged, f.message
    assert f.value ** 2 == pytest.approx(W_FOLD[0.05], abs=2e-8)


def test_extended_jacobian_matches_differences():
    # Newton's Jacobian of the extended system against central differences of its right-hand side
    # and boundary conditions (step 1e-6: error ~1e-11 on entries of order 10). The analytic
    # blocks are exact, the p-derivative and F_yy phi differences of their own: 1e-6 relative is
    # far below anything that would slow Newton.
    c = case(0.05)
    f = c.folds[1e-6]
    ext = _FoldBVP(c.scene_of)
    x = np.linspace(0.0, 1.0, 7)
    Y = np.vstack([solution_spline(f.result)(x), f.null_spline()(x), np.linspace(0.0, 1.0, 7)[None]])
    p = np.array([f.value])
    JJ, dp = ext.fun_jac(x, Y, p)
    h = 1e-6
    num = np.empty_like(JJ)
    for j in range(Y.shape[0]):
        e = np.zeros_like(Y)
        e[j] = h
        num[:, j] = (ext.fun(x, Y + e, p) - ext.fun(x, Y - e, p)) / (2 * h)
    num_p = (ext.fun(x, Y, p + h) - ext.fun(x, Y, p - h)) / (2 * h)
    scale = np.max(np.abs(JJ))
    assert np.max(np.abs(JJ - num)) < 1e-6 * scale
    assert np.max(np.abs(dp[:, 0] - num_p)) < 1e-6 * scale
    dA, dB, dbp = ext.bc_jac(Y[:, 0], Y[:, -1], p)
    numA = np.array([(ext.bc(Y[:, 0] + h * e, Y[:, -1], p) - ext.bc(Y[:, 0] - h * e, Y[:, -1], p)) / (2 * h)
                     for e in np.eye(Y.shape[0])]).T
    numB = np.array([(ext.bc(Y[:, 0], Y[:, -1] + h * e, p) - ext.bc(Y[:, 0], Y[:, -1] - h * e, p)) / (2 * h)
                     for e in np.eye(Y.shape[0])]).T
    # The boundary conditions are affine in the state: the differences are exact to round-off.
    np.testing.assert_allclose(dA, numA, atol=1e-8)
    np.testing.assert_allclose(dB, numB, atol=1e-8)
    numbp = (ext.bc(Y[:, 0], Y[:, -1], p + h) - ext.bc(Y[:, 0], Y[:, -1], p - h)) / (2 * h)
    np.testing.assert_allclose(dbp[:, 0], numbp, atol=1e-8)  # zero here: W is not in the BCs


def test_bad_input_is_refused():
    # Each bad argument raises ValueError naming it, before any solve.
    c = case(0.05)
    good = c.branch.last
    with pytest.raises(ValueError, match="scene_of"):
        bvp_fold(3.0, -8.4, good)
    with pytest.raises(ValueError, match="value"):
        bvp_fold(c.scene_of, float("nan"), good)
    with pytest.raises(ValueError, match="initial"):
        bvp_fold(c.scene_of, -8.4, None)
    with pytest.raises(ValueError, match="tol"):
        bvp_fold(c.scene_of, -8.4, good, tol=0.0)
    with pytest.raises(ValueError, match="n_mesh"):
        bvp_fold(c.scene_of, -8.4, good, n_mesh=2)
    with pytest.raises(ValueError, match="scene_of"):
        bvp_fold(lambda p: "not a scene", -8.4, good)
    with pytest.raises(ValueError, match="values"):
        bvp_branch(c.scene_of, [])
    with pytest.raises(ValueError, match="values"):
        bvp_branch(c.scene_of, [-8.0, float("inf")])
    with pytest.raises(ValueError, match="values"):
        bvp_branch(c.scene_of, [[-8.0, -8.1]])
    with pytest.raises(ValueError, match="initial"):
        bvp_branch(c.scene_of, [-8.0], initial="guess")
    with pytest.raises(ValueError, match="result"):
        shooting_singularity(None)
