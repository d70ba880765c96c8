"""Continuation of equilibria (``dersim.branch``) against closed forms and the continuum.

* A clamped-free column under a compressive dead tip force ``P`` buckles at the Euler loads
  ``P_k = (2k - 1)^2 pi^2 / 4`` (EI = 1); under its own weight at Greenhill's ``|W| = 7.8373``
  and the second self-weight load 55.977 (``(9/4) j_k^2``, ``j_k`` the zeros of ``J_{-1/3}``).
  The isotropic column's branch points are double (it buckles in any plane). The discrete loads
  converge to these at second order in ``h = 1/N``.
* The branch switched onto at the first branch point is the post-buckled column: stable, with the
  neutral mode of its free plane of bending, and its tip agrees with the continuum BVP.
* An imperfect column (a small lateral tip force) has a fold on its complementary branch; the
  fold of the discrete rod converges at second order to the continuum's (``solvers.bvp_fold``).
"""

import functools

import numpy as np
import pytest

from dersim import AeroLaw, LoadAero, LoadBody, LoadTipForce, RodParams, Scene
from dersim.branch import continuation
from dersim.branch.switching import switch
from dersim.buckling import greenhill_sequence
from dersim.profile import Profile
from dersim.solvers import solve

ISOTROPIC = RodParams(lam=1.0, eta=0.667, section="circular")
EULER = [(2 * k - 1) ** 2 * np.pi**2 / 4 for k in (1, 2)]
GREENHILL = list(greenhill_sequence(2))  # 7.8373, 55.977


def _order(errors, ns):
    return float(-np.polyfit(np.log(ns), np.log(np.abs(errors)), 1)[0])


@functools.lru_cache(maxsize=None)
def _column_branch(param, to, n):
    load = LoadTipForce((0.0, 0.0, 0.0)) if param == "tip_force_z" else LoadBody.weight(0.0)
    return continuation(Scene(ISOTROPIC, 0.0, (load,)), param, to, n=n, ds=0.1, ds_max=4.0, max_points=120)


@pytest.mark.parametrize("param, to, exact", [("tip_force_z", -25.0, EULER), ("W", -60.0, GREENHILL)])
def test_column_branch_points_are_the_euler_and_greenhill_loads(param, to, exact):
    errors = []
    ns = (25, 50, 100)
    for n in ns:
        b = _column_branch(param, to, n)
        bps = [e for e in b.events if e.type == "branch_point"]
        assert b.completed and [e.multiplicity for e in bps] == [2, 2], b.reason  # double: any plane
        assert [(e.unstable_before, e.unstable_after) for e in bps] == [(0, 2), (2, 4)]
        errors.append([abs(e.value) - x for e, x in zip(bps, exact)])
    errors = np.array(errors)
    # within 2e-3 of the closed form at N = 100 (measured 2e-5 to 3e-4 relative)
    assert np.all(np.abs(errors[-1]) < 2e-3 * np.array(exact))
    # Second order in h: each halving of h divides the error by 4 (measured 3.997 to 4.002; the next
    # term, O(h^4), moves the ratio by a few parts in 1e3 at these N), and the fitted slope is 2.
    for k in range(2):
        ratios = errors[:-1, k] / errors[1:, k]
        assert np.all(np.abs(ratios - 4.0) < 0.02), ratios
        assert abs(_order(errors[:, k], ns) - 2.0) < 0.005


def test_events_are_pinned_in_the_parameter():
    b = _column_branch("tip_force_z", -25.0, 50)
    for e in b.events:
        lo, hi = sorted(e.bracket)
        assert hi - lo < 1e-8 and lo - 1e-8 <= e.value <= hi + 1e-8


def test_switched_branch_is_the_stable_post_buckled_column_and_agrees_with_the_bvp():
    b = _column_branch("W", -60.0, 50)
    bp = b.events[0]
    up, down = switch(b, bp, to=-12.0, max_points=40, ds=0.1)
    for nb in (up, down):
        assert nb.completed and nb.points[-1].value == pytest.approx(-12.0, abs=1e-12)
        bent = [p for p in nb.points[1:]]
        # stable, with the free turn of the bending plane as its one neutral mode
        assert all(p.stable and p.unstable_modes == 0 and p.neutral_modes == 1 for p in bent)
        assert "double" in nb.parent
    # the two directions are mirror images
    np.testing.assert_allclose(up.points[-1].tip[:2], -down.points[-1].tip[:2], atol=1e-8)
    # The continuum post-buckled column at W = -12 (the BVP started from the discrete state):
    # the tip's height and lateral distance agree to the discretisation error (~1e-3 at N = 50).
    end = up.points[-1]
    scene = Scene(ISOTROPIC, 0.0, (LoadBody.weight(-12.0),))
    from dersim.measure import measure
    from dersim.rod.model import RodModel
    from dersim.results import Status

    start = measure(RodModel.build([scene], 50), end.state[None], method="dr", status=[Status.CONVERGED],
                    reason=[""], iterations=[0], tol=1e-9)[0]
    ref = solve(scene, 50, method="bvp", tol=1e-8, initial=None)
    ref = _bvp_from(scene, start) if np.hypot(*ref.tip[:2]) < 0.1 else ref
    assert ref.converged
    assert abs(end.tip[2] - ref.tip[2]) < 3e-3
    assert abs(np.hypot(*end.tip[:2]) - np.hypot(*ref.tip[:2])) < 3e-3


def _bvp_from(scene, result):
    from dersim.solvers.bvp import solve_bvp

    return solve_bvp(scene, tol=1e-8, initial=result)


IMPERFECT = RodParams(lam=0.25, eta=1.0)
# A tapered, twisted, curved ribbon: every kind of profile column (rigidities, width, weight, twist,
# natural curvature).
PROFILED = RodParams(lam=0.0022, eta=0.675, profile=Profile.stations(
    [0.0, 0.4, 1.0], ei_y=[1.0, 0.6, 0.3], ei_x=[1.0, 0.7, 0.4], gj=[1.0, 0.8, 0.5], d=[1.0, 0.7, 0.3],
    w=[1.0, 0.8, 0.5], twist_deg=[0.0, 120.0, 360.0], kappa0_y=[0.0, 0.5, 1.0]))


def test_fold_converges_at_second_order_to_the_continuum_fold():
    from dersim.solvers.bvp_fold import bvp_branch, bvp_fold
    from dersim.solvers.bvp import solve_bvp

    eps = 0.02

    def scene_of(W, e=eps):
        return Scene(IMPERFECT, 0.0, (LoadBody.weight(W), LoadTipForce((e, 0.0, 0.0))))

    # The continuum fold, from the complementary branch (bent against the imperfection).
    guess = solve_bvp(scene_of(-12.0, -eps), tol=1e-4, continuation=8, n_mesh=51)
    near = bvp_branch(scene_of, [-12.0, -11.0, -10.0, -9.0, -8.5], initial=guess, tol=1e-6)
    exact = bvp_fold(scene_of, near.values[-1], near.last, tol=1e-9).value
    errors, ns = [], (25, 50, 100)
    for n in ns:
        mirror = solve(scene_of(-12.0, -eps), n, tol=1e-10)  # a state on the complementary branch
        b = continuation(scene_of(-12.0), "W", -1.0, n=n, initial=mirror, ds=0.05, max_points=80)
        folds = [e for e in b.events if e.type == "fold"]
        assert len(folds) == 1 and folds[0].unstable_before != folds[0].unstable_after
        errors.append(folds[0].value - exact)
    # errors 5.0e-3, 1.24e-3, 3.08e-4 measured: each halving of h divides the error by about 4
    # (4.05, then 4.02: the O(h^4) term fading), so the fitted slope is 2 within 0.03
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(np.abs(ratios - 4.0) < 0.1), ratios
    assert abs(_order(errors, ns) - 2.0) < 0.03
    assert abs(errors[-1]) < 1e-3


def test_parameter_derivatives_are_exact():
    # dF/dp of every parameter (analytic: unit loads, the rest twist, the rigidities, the clamp's
    # turn; the profile's scale by a difference exact for its quadratic G, on a profiled rod)
    # against central differences of G between models built at p +- e: they agree to the
    # differences' own error (round-off ~1e-11 / e, truncation ~e^2 where G is not linear in p).
    from dersim import LoadTipMoment
    from dersim.branch.params import PARAMETERS, get_param, with_param
    from dersim.branch.problem import BranchProblem
    from dersim.cases import CASES
    from dersim.rod.forces import Evaluator
    from dersim.rod.model import RodModel

    base = CASES["cattail"].scene(twist_deg=120.0, psi0_deg=30.0)
    sc = Scene(base.rod, base.psi0_deg, base.loads + (LoadTipForce((0.1, 0.2, -0.3)), LoadTipMoment((0.1, 0.3, 0.2))))
    profiled = Scene(PROFILED, base.psi0_deg, sc.loads)
    n = 20
    q = np.random.default_rng(1).normal(0.0, 1.0, (n, 3))
    for name in PARAMETERS:
        scene = profiled if name == "profile_scale" else sc
        pb = BranchProblem(scene, name, n)
        p = get_param(scene, name)
        exact = pb.param_derivative(pb.to_scaled(q, p))
        e = 1e-5 * max(1.0, abs(p))
        G = [Evaluator(RodModel.build([with_param(scene, name, p + s)], n))(q[None])[0].reshape(-1)
             for s in (e, -e)]
        fd = (G[0] - G[1]) / (2 * e) * pb.unit / pb.sqrt_d
        assert np.abs(exact - fd).max() < 1e-6 * np.abs(fd).max(), name


def test_a_profile_is_reached_from_the_uniform_rod_along_its_scale():
    # profile_scale blends the uniform rod (0) into the profile (1). The rigidities, rest strains and
    # loads' factors are each linear in it, so G at fixed strains is a quadratic in it: the quadratic
    # through 0, 0.5 and 1 gives G at 0.3 to round-off (what makes the derivative's three-point
    # difference exact). The branch from the uniform rod ends on the profiled rod's own equilibrium.
    from dersim.branch.params import with_param
    from dersim.rod.forces import Evaluator
    from dersim.rod.model import RodModel

    scene = Scene(PROFILED, 30.0, (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon())))
    n = 48
    q = np.random.default_rng(2).normal(0.0, 1.0, (n, 3))
    G = {s: Evaluator(RodModel.build([with_param(scene, "profile_scale", s)], n))(q[None])[0].reshape(-1)
         for s in (0.0, 0.5, 1.0, 0.3)}
    lagrange = 0.28 * G[0.0] + 0.84 * G[0.5] - 0.12 * G[1.0]  # the weights of 0, 0.5, 1 at 0.3
    assert np.abs(lagrange - G[0.3]).max() < 1e-13 * np.abs(G[0.3]).max()
    b = continuation(scene, "profile_scale", 1.0, start=0.0, n=n)
    assert b.points[0].value == 0.0 and b.points[-1].value == pytest.approx(1.0, abs=1e-12)
    uniform = solve(with_param(scene, "profile_scale", 0.0), n, tol=1e-10)
    organ = solve(scene, n, tol=1e-10)
    assert b.points[0].Mbar == pytest.approx(uniform.root_bending_moment, rel=1e-8)
    assert b.points[-1].Mbar == pytest.approx(organ.root_bending_moment, rel=1e-8)
    assert abs(organ.root_bending_moment - uniform.root_bending_moment) > 0.1  # the profile matters


def test_a_profile_scale_out_of_its_range_or_without_a_profile_is_refused():
    from dersim.branch.params import get_param, with_param

    scene = Scene(PROFILED, 0.0, (LoadBody.weight(-1.0),))
    low, high = PROFILED.profile.scale_range()
    assert low == -np.inf and high == pytest.approx(1.0 / 0.7)  # ei_y's and d's 0.3 end first: 1 / (1 - 0.3)
    with pytest.raises(ValueError, match="profile_scale must lie between"):
        with_param(scene, "profile_scale", 1.5)
    with pytest.raises(ValueError, match="needs a rod with a profile"):
        get_param(Scene(RodParams(), 0.0, ()), "profile_scale")
    with pytest.raises(ValueError, match="outside what the rod resolves"):
        continuation(scene, "profile_scale", 2.0, n=24)
