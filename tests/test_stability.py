"""Stability from the low end of the spectrum, against closed forms, and what the solver returns.

The verdict counts the unstable modes (for conservative loads exactly: the inertia of the stiffness)
and the solver leaves an unstable equilibrium for the stable state damped motion reaches. The
references are closed forms: a clamped-free column under a dead compressive tip force buckles at
``P_k = (2k - 1)^2 pi^2 / 4 EI`` about each axis; under its own weight at Greenhill's
``|W|_k = (9/4) j_k^2 EI`` (``j_k`` the zeros of ``J_{-1/3}``). The rod has ``lambda = 0.25``: easy
``EI = 1`` and stiff ``EI = 4``, so the critical loads of the two axes interleave.
"""

import numpy as np
import pytest

from dersim import AeroLaw, LoadAero, LoadBody, LoadTipForce, RodParams, Scene
from dersim.buckling import critical_weight, greenhill_sequence
from dersim.cases import CASES
from dersim.rod.model import RodModel
from dersim.rod.state import RodState
from dersim.solvers import solve
from dersim.solvers.stability import RITZ_RTOL, VERDICT_RTOL, assess

N = 100
ROD = RodParams(lam=0.25, eta=1.0)
EULER = np.sort(np.concatenate([(2 * np.arange(1, 4) - 1) ** 2 * np.pi**2 / 4 * ei for ei in (1.0, 4.0)]))
GREENHILL = np.sort(np.concatenate([greenhill_sequence(3) * ei for ei in (1.0, 4.0)]))


def _straight_verdict(scene, n=N):
    model = RodModel.build([scene], n)
    return assess(model, RodState.straight(scene, n).q[None])[0]


@pytest.mark.parametrize("k", [1, 2, 3])
def test_column_under_a_tip_force_has_one_more_unstable_mode_past_each_euler_load(k):
    # 2 % either side of the k-th critical load (easy 2.47, stiff 9.87, easy 22.2): the discrete
    # loads are within O(h^2) ~ 1e-4 of the closed form, far inside the margin.
    P = EULER[k - 1]
    below = _straight_verdict(Scene(ROD, loads=(LoadTipForce((0.0, 0.0, -0.98 * P)),)))
    above = _straight_verdict(Scene(ROD, loads=(LoadTipForce((0.0, 0.0, -1.02 * P)),)))
    # Past the load an eigenvalue is below zero: the stiffness is assembled and its inertia counted.
    assert above.exact and above.kind == "energy"
    assert below.unstable_modes == k - 1 and above.unstable_modes == k
    assert above.lowest_eigenvalue < 0.0 and above.mode.shape == (N, 3)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_upright_column_has_one_more_unstable_mode_past_each_greenhill_load(k):
    W = GREENHILL[k - 1]  # easy 7.84, stiff 31.3, easy 56.0
    below = _straight_verdict(Scene(ROD, loads=(LoadBody.weight(-0.98 * W),)))
    above = _straight_verdict(Scene(ROD, loads=(LoadBody.weight(-1.02 * W),)))
    assert below.unstable_modes == k - 1 and above.unstable_modes == k


@pytest.mark.parametrize("P, modes", [(5.0, 1), (15.0, 2)])
def test_solver_leaves_the_unstable_straight_column_for_a_stable_bent_one(P, modes):
    # P = 5 is past the first Euler load (2.47), 15 past the first two (2.47 and 9.87): the straight
    # state is an exact equilibrium the relaxation starts on, with that many unstable modes; the
    # state returned is bent and stable.
    r = solve(Scene(ROD, loads=(LoadTipForce((0.0, 0.0, -P)),)), N, tol=1e-8)
    assert r.converged and r.stable and r.stability.unstable_modes == 0
    assert r.unstable_equilibrium["unstable_modes"] == modes
    assert np.hypot(*r.tip[:2]) > 0.3  # the elastica past buckling
    assert "unstable" in r.reason


def test_twisted_ribbon_past_its_first_and_second_critical_weights():
    # The critical weights of the discrete ribbon (lambda = 0.0022, 360 deg) from its own
    # eigenproblem; between the first two the straight state has one unstable mode, between the
    # second and third two, and the solver returns a bent, stable ribbon either way.
    rod = RodParams(lam=0.0022, eta=0.675, twist_deg=360.0)
    w = critical_weight(rod, N).critical_weights
    for W, modes in ((0.5 * (w[0] + w[1]), 1), (0.5 * (w[1] + w[2]), 2)):
        scene = Scene(rod, loads=(LoadBody.weight(-W),))
        assert _straight_verdict(scene).unstable_modes == modes
        r = solve(scene, N, tol=1e-8)
        assert r.converged and r.stable and r.unstable_equilibrium["unstable_modes"] == modes


def test_flow_verdict_matches_the_dense_spectrum():
    # The edge-on untwisted cattail leaf (psi0 = 90 deg): its straight state in flow has one
    # unstable mode. Arnoldi (non-symmetric K) and the dense eigenvalues agree on the count and on
    # the lowest eigenvalue; the solver returns the stable, bent state.
    scene = CASES["cattail"].scene(twist_deg=0.0, psi0_deg=90.0)
    first = solve(scene, 64, tol=1e-9, check_stability=False)
    model = RodModel.build([scene], 64)
    krylov = assess(model, first.state.q[None], dense=False)[0]
    dense = assess(model, first.state.q[None], dense=True)[0]
    assert dense.unstable_modes == 1 and krylov.unstable_modes == 1
    # The Krylov iteration stops once the Ritz values below WATCH are known to RITZ_RTOL of
    # themselves (their residuals; a bound for a normal operator, an estimate for this one).
    assert krylov.lowest_eigenvalue == pytest.approx(dense.lowest_eigenvalue, rel=3 * RITZ_RTOL)
    r = solve(scene, 64, tol=1e-9)
    assert r.stable and r.unstable_equilibrium["unstable_modes"] == 1
    assert r.root_bending_moment > 3.0 > first.root_bending_moment  # 3.76 bent against 0.77 straight


def test_stable_states_in_flow_agree_with_the_dense_check():
    # A twisted ribbon in wind and a circular rod: Arnoldi's lowest Ritz value against the lowest
    # real part of all eigenvalues.
    for scene in (Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=360.0), 30.0,
                        (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon()))),
                  CASES["daffodil"].scene(twist_deg=210.0, psi0_deg=75.0)):
        r = solve(scene, 50, tol=1e-10, check_stability=False)
        model = RodModel.build([scene], 50)
        krylov = assess(model, r.state.q[None], dense=False)[0]
        dense = assess(model, r.state.q[None], dense=True)[0]
        assert krylov.stable and dense.stable
        assert krylov.lowest_eigenvalue == pytest.approx(dense.lowest_eigenvalue, rel=3 * RITZ_RTOL)


def test_a_krylov_verdict_that_does_not_settle_is_iterated_longer_then_assembled(monkeypatch):
    # The untwisted eelgrass at psi0 = 60 deg, N = 50: its lowest eigenvalues (about 0.96) sit in the
    # cluster near 1 of the non-symmetric scaled stiffness, and Arnoldi's lowest Ritz value has not
    # converged in KRYLOV_STEPS steps (without the second pass and dense=False: unresolved). The
    # default check iterates that rod again for up to KRYLOV_STEPS_LONG steps, which settles it on
    # the dense spectrum's lowest eigenvalue; where even that is not enough (the second pass
    # switched off), A is assembled (150 unknowns) and counted exactly.
    from dersim.options import SceneOptions
    from dersim.solvers import stability
    from dersim.sweep import SweepPoint, scene_for

    scene = scene_for(SceneOptions(case="eelgrass"), SweepPoint.of(twist_deg=0.0, psi0_deg=60.0))
    r = solve(scene, 50, tol=1e-6, check_stability=False)
    model = RodModel.build([scene], 50)
    q = r.state.q[None]
    dense = assess(model, q, dense=True)[0]
    assert dense.stable is True and dense.unstable_modes == 0
    with monkeypatch.context() as m:
        m.setattr(stability, "KRYLOV_STEPS_LONG", stability.KRYLOV_STEPS)  # no second pass
        krylov = assess(model, q, dense=False)[0]
        assert krylov.stable is None and "had not converged" in krylov.method
        assembled = assess(model, q)[0]
        assert assembled.exact and assembled.stable is True
        assert assembled.lowest_eigenvalue == dense.lowest_eigenvalue
    longer = assess(model, q)[0]
    assert longer.stable is True and not longer.exact
    assert int(longer.method.split(", ")[1].split()[0]) > stability.KRYLOV_STEPS  # the steps it took
    assert longer.lowest_eigenvalue == pytest.approx(dense.lowest_eigenvalue, rel=RITZ_RTOL)
    assert solve(scene, 50, tol=1e-6).stable is True


ISOTROPIC = RodParams(lam=1.0, eta=0.667, section="circular")


@pytest.mark.parametrize("n", [100, 400])
def test_straight_isotropic_column_counts_its_double_modes(n):
    # Isotropic: each critical weight (Greenhill's 7.84 and 56.0) is double, one mode per plane.
    # Past the first the straight column has 2 unstable modes, past the second 4; below, none.
    w1, w2 = greenhill_sequence(2)
    counts = [_straight_verdict(Scene(ISOTROPIC, loads=(LoadBody.weight(-f * w),)), n).unstable_modes
              for f, w in ((0.98, w1), (1.02, w1), (1.02, w2))]
    assert counts == [0, 2, 4]


@pytest.mark.parametrize("W", [-7.9, -8.0, -8.5, -10.0])
def test_bent_isotropic_column_is_stable_with_one_neutral_mode_and_no_push(W):
    # Past Greenhill's load the bent isotropic column can turn its plane of bending about the
    # vertical at no cost: an exact zero mode. It is neutral (within the tolerance derived from
    # the eigenvalues' error), not unstable, so the bent state is kept as it is: pushing the bent
    # state again would mean an escape after the one from the straight column.
    scene = Scene(ISOTROPIC, loads=(LoadBody.weight(W),))
    r = solve(scene, N)
    st = r.stability
    assert r.converged and r.stable and st.unstable_modes == 0 and st.neutral_modes == 1
    assert st.kind == "energy" and abs(st.lowest_eigenvalue) <= st.tolerance
    assert r.reason.count("pushed along its unstable mode") == 1  # only off the straight column
    assert [s.name for s in r.stages].count("escape") == 1
    assert np.hypot(*r.tip[:2]) > 0.1  # bent


def test_the_neutral_tolerance_comes_from_the_state_error():
    # The same bent column relaxed to 1e-6 and to 1e-10. Its lowest eigenvalue is exactly 0 (the
    # free turn about the vertical), so the computed one's size is its error. At both residuals the
    # tolerance (10 e_state) holds that error and is at most 30 e_state-sized multiples of it
    # (measured e_state / |lambda| = 2.8 to 13 from tol 1e-6 to 1e-10), and it falls with the
    # residual (by 600 to 1e4 over these 4 decades; how much depends on the error's direction,
    # which the relaxation's path sets).
    scene = Scene(ISOTROPIC, loads=(LoadBody.weight(-8.5),))
    loose, tight = (solve(scene, N, tol=tol).stability for tol in (1e-6, 1e-10))
    for st in (loose, tight):
        assert st.neutral_modes == 1
        assert abs(st.lowest_eigenvalue) <= st.tolerance <= 300.0 * abs(st.lowest_eigenvalue)
    assert tight.tolerance < loose.tolerance / 100.0


def test_flow_verdicts_say_divergence_and_that_flutter_is_not_assessed():
    scene = CASES["cattail"].scene(twist_deg=120.0, psi0_deg=45.0)
    r = solve(scene, 48)
    d = r.to_dict()
    assert d["stability_kind"] == "divergence" and d["flutter_assessed"] is False
    assert "flutter not assessed" in r.summary()
    conservative = solve(Scene(ISOTROPIC, loads=(LoadBody.weight(-3.0),)), 48).to_dict()
    assert conservative["stability_kind"] == "energy" and conservative["neutral_modes"] == 0


@pytest.mark.parametrize("n", [24, 48])
def test_a_symmetric_warm_start_does_not_hide_an_antisymmetric_unstable_mode(n):
    # The edge-on untwisted cattail relaxed from the straight rod stays straight: its motion (and its
    # last velocity, the Krylov start) is mirror-symmetric, while its unstable mode is not. The start
    # is mixed with a random vector, so the check still sees the unstable mode (-0.297) and the
    # solver returns the bent, stable state.
    scene = CASES["cattail"].scene(twist_deg=0.0, psi0_deg=90.0)
    r = solve(scene, n, tol=1e-5)
    assert r.unstable_equilibrium["unstable_modes"] == 1 and r.stable
    assert r.root_bending_moment > 3.0


def test_a_batch_state_that_converges_first_stops_and_keeps_its_own_ritz_pair():
    # Five cattail leaves of different twist in one Krylov launch: each stops at the check where its
    # own Ritz values have settled, so their step counts differ. A stopped state's lowest Ritz pair
    # is still its own: its residual |A y - theta y|, recomputed here through the operator, is the
    # one reported, and its eigenvalue agrees with the dense spectrum of that leaf.
    scenes = [CASES["cattail"].scene(twist_deg=t, psi0_deg=60.0) for t in (0.0, 150.0, 300.0, 450.0, 600.0)]
    first = [solve(sc, 40, tol=1e-9, check_stability=False) for sc in scenes]
    model = RodModel.build(scenes, 40)
    q = np.stack([r.state.q for r in first])
    from dersim.solvers import lanczos
    from dersim.solvers.stiffness import Stiffness

    op = Stiffness(model, q)
    w = 1.0 / np.sqrt(op.diagonal)
    start = np.random.default_rng(3).standard_normal((5, 1, 120))
    spec = lanczos.low_spectrum_kernel(op, w, op.symmetric, steps=15, count=6, start=start, rtol=RITZ_RTOL,
                                       watch=0.1, block=1)
    assert len(set(spec.state_steps.tolist())) > 1 and spec.state_steps.max() == spec.steps
    for b in range(5):
        y = spec.vectors[b, 0] / np.linalg.norm(spec.vectors[b, 0])
        theta = spec.values[b, 0].real
        Ay = op.matvec((y * w[b].reshape(-1))[None], [b])[0].reshape(-1) * w[b].reshape(-1)
        assert np.linalg.norm(Ay - theta * y) == pytest.approx(spec.residuals[b, 0], rel=1e-3, abs=1e-9)
        dense = assess(model, q[b:b + 1], rods=[b], dense=True)[0]
        assert theta == pytest.approx(dense.lowest_eigenvalue, rel=3 * RITZ_RTOL)


def test_a_verdict_alone_counts_what_the_dense_spectrum_counts():
    # A sweep keeps only the verdicts: its checks stop once the lowest Ritz value is known to
    # VERDICT_RTOL of itself (about 8 steps for 11 on the cattail's sweep). The states: the
    # straight column past its first and second Euler loads (symmetric, 1 and 2 unstable modes);
    # the edge-on cattail leaf relaxed without a check, straight still (flow, 1 unstable mode); and
    # stable bent states in flow. The Krylov counts are the dense ones, and the lowest eigenvalue is
    # within 3 VERDICT_RTOL of the dense one (the residual bound for a normal operator, an estimate
    # for a non-normal one, as at RITZ_RTOL).
    column = [(Scene(ROD, loads=(LoadTipForce((0.0, 0.0, -P)),)), None) for P in (5.0, 15.0)]
    flow = [(CASES["cattail"].scene(twist_deg=0.0, psi0_deg=90.0), "unchecked")]
    flow += [(CASES["cattail"].scene(twist_deg=t, psi0_deg=p), "solved") for t, p in ((0.0, 90.0), (60.0, 105.0))]
    flow.append((CASES["daffodil"].scene(twist_deg=210.0, psi0_deg=75.0), "solved"))
    counts = []
    for scene, how in column + flow:
        q = (RodState.straight(scene, 64) if how is None else
             solve(scene, 64, tol=1e-9, check_stability=how == "solved").state).q[None]
        model = RodModel.build([scene], 64)
        krylov = assess(model, q, dense=False, rtol=VERDICT_RTOL)[0]
        dense = assess(model, q, dense=True)[0]
        assert krylov.stable is dense.stable and krylov.unstable_modes == dense.unstable_modes
        assert krylov.lowest_eigenvalue == pytest.approx(dense.lowest_eigenvalue, rel=3 * VERDICT_RTOL)
        counts.append(dense.unstable_modes)
    assert counts == [1, 2, 1, 0, 0, 0]
