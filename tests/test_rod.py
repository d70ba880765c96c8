"""The discrete rod in its own coordinates: the strain map, the generalized forces, the state.

The generalized forces are the truth of every solver, so they are checked against derivatives
of independent quantities: ``G = -dPi/dq`` (the total potential) for conservative loads, and the
virtual work of the loads on finite-difference displacements for the flow and the tip moment.
"""

import numpy as np
import pytest

from dersim import AeroLaw, LoadAero, LoadBody, LoadTipForce, LoadTipMoment, RodParams, Scene
from dersim.cases import CASES
from dersim.results import Status
from dersim.rod.forces import Evaluator
from dersim.rod.forces import geometry
from dersim.rod.kinematics import strains_from_frames
from dersim.rod.model import RodModel, vertex_lengths
from dersim.rod.state import RodState
from dersim.solvers import solve

RNG = np.random.default_rng(11)


def _random_state(n, scale=2.0):
    return RNG.normal(0.0, scale, (n, 3))


def _central_differences(f, q, eps=1e-6):
    """``df/dq`` of a scalar function of the strains ``q (N, 3)``, shape (N, 3)."""
    out = np.zeros(q.shape)
    for i in range(q.shape[0]):
        for k in range(3):
            up, down = q.copy(), q.copy()
            up[i, k] += eps
            down[i, k] -= eps
            out[i, k] = (f(up) - f(down)) / (2 * eps)
    return out


def test_strains_frames_strains_is_the_identity():
    # The rebuild is the exact inverse of the discrete strain definitions (curvature binormal in
    # the vertex frame halfway between its edges'), not an approximation of them.
    sc = Scene(RodParams(lam=0.0022, twist_deg=360), 30.0)
    n = 40
    q = _random_state(n, 3.0)
    x, frames = geometry(RodModel.build([sc], n), q[None])
    back = strains_from_frames(frames[0, :, 2], frames[0, :, 0], sc.clamp_frame(), q[:, 2])
    assert np.max(np.abs(back - q)) < 1e-11
    # Edges keep their length and frames stay orthonormal.
    assert np.max(np.abs(np.linalg.norm(np.diff(x[0], axis=0), axis=1) * n - 1.0)) < 1e-13
    gram = np.einsum("kij,klj->kil", frames[0], frames[0]) - np.eye(3)
    assert np.max(np.abs(gram)) < 1e-13


def test_straight_twisted_rod_is_rebuilt_exactly():
    # q = (0, 0, tau0): nodes at (0, 0, s) and e_x turned by psi0 + tau0 s at each edge's far end
    # (the vertex frames lie halfway, so edge j's frame is turned by tau0 s_{j+1/2}... from the clamp).
    sc = Scene(RodParams(twist_deg=720), 20.0)
    n = 24
    x, frames = geometry(RodModel.build([sc], n), RodState.straight(sc, n).q[None])
    assert np.max(np.abs(x[0, :, :2])) < 1e-15
    assert np.max(np.abs(x[0, :, 2] - np.arange(n + 1) / n)) < 1e-14
    angle = np.radians(20.0) + sc.rod.tau0 * (np.arange(n) + 0.5) / n
    assert np.max(np.abs(frames[0, :, 0, 0] - np.cos(angle))) < 1e-13
    assert np.max(np.abs(frames[0, :, 0, 1] - np.sin(angle))) < 1e-13


def _conservative_scene():
    return Scene(RodParams(lam=0.3, eta=0.7, twist_deg=200, kx0=0.3, ky0=-0.2), 30.0,
                 (LoadBody((0.3, -1.0, -2.0)), LoadTipForce((0.5, 0.2, -0.4))))


@pytest.mark.parametrize("seed", [0, 1])
def test_generalized_forces_are_minus_the_potential_gradient(seed):
    # Weight and a dead tip force: Pi = E - sum_j h f . c_j - P . x_N, E the diagonal elastic energy.
    rng = np.random.default_rng(seed)
    sc = _conservative_scene()
    n = 12
    model = RodModel.build([sc], n)
    q = rng.normal(0.0, 2.0, (n, 3))
    l = vertex_lengths(n)
    f = np.array([0.3, -1.0, -2.0])
    P = np.array([0.5, 0.2, -0.4])

    def potential(qq):
        x, _ = geometry(model, qq[None])
        E = 0.5 * np.sum(l[:, None] * model.stiffness[0] * (qq - model.rest[0]) ** 2)
        mid = 0.5 * (x[0, 1:] + x[0, :-1])
        return E - np.sum(mid @ f) / n - x[0, -1] @ P

    G, *_ = Evaluator(model)(q[None])
    fd = -_central_differences(potential, q)
    assert np.max(np.abs(G[0] - fd)) < 1e-7 * np.max(np.abs(fd))


def test_generalized_forces_are_the_virtual_work_of_flow_and_tip_moment():
    # Non-conservative loads: G_i = sum_j F_j . dc_j/dq_i + M . dphi_tip/dq_i - dE/dq_i, with the
    # loads F_j held at their values (the aero law evaluated on the edges' frames, as the kernel
    # does) and the displacements by central differences of the rebuild.
    sc = Scene(RodParams(lam=0.01, eta=0.8, twist_deg=300), 40.0,
               (LoadAero(20.0, AeroLaw.ribbon()), LoadTipMoment((0.3, -0.7, 0.4))))
    n = 10
    model = RodModel.build([sc], n)
    q = _random_state(n, 1.5)
    x, frames = geometry(model, q[None])
    F = sc.load(LoadAero).per_length(frames[0, :, 2], frames[0, :, 0], frames[0, :, 1]) / n
    M = np.array([0.3, -0.7, 0.4])
    l = vertex_lengths(n)
    elastic = l[:, None] * model.stiffness[0] * (q - model.rest[0])

    def work(qq):
        # The loads' work on the displacement from q to qq, to first order: F . (c(qq) - c(q)) for the
        # edges, and M . phi for the tip edge's small rotation phi (from R(qq) R(q)^T - I, skew).
        xx, ff = geometry(model, qq[None])
        dc = 0.5 * ((xx[0, 1:] + xx[0, :-1]) - (x[0, 1:] + x[0, :-1]))
        W = ff[0, -1].T @ frames[0, -1]
        return np.sum(F * dc) + M @ (0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]))

    expected = _central_differences(work, q) - elastic
    G, *_ = Evaluator(model)(q[None])
    assert np.max(np.abs(G[0] - expected)) < 1e-7 * np.max(np.abs(expected))


def test_root_reactions_balance_the_loads():
    # n(0) = P + sum_j h f_j and m(0) = M + x_N x P + sum_j c_j x h f_j, exactly.
    sc = Scene(RodParams(lam=0.1, twist_deg=90), 10.0,
               (LoadBody((0.0, 0.5, -3.0)), LoadTipForce((1.0, 0.0, 0.5)), LoadTipMoment((0.0, 0.4, 0.0))))
    n = 16
    model = RodModel.build([sc], n)
    q = _random_state(n, 1.0)
    _, _, _, S, Mroot = Evaluator(model)(q[None])
    x, _ = geometry(model, q[None])
    mid = 0.5 * (x[0, 1:] + x[0, :-1])
    f = np.array([0.0, 0.5, -3.0]) / n
    P, M = np.array([1.0, 0.0, 0.5]), np.array([0.0, 0.4, 0.0])
    assert np.allclose(S[0], P + n * f, atol=1e-14)
    assert np.allclose(Mroot[0], M + np.cross(x[0, -1], P) + np.cross(mid, f).sum(axis=0), atol=1e-13)


def test_mbar_is_the_root_moment_without_its_twisting_part_at_any_incidence():
    # Mbar = hypot(m(0) . e_x(0), m(0) . e_y(0)) (docs/physics.md, "Dimensionless groups and
    # outputs"); measure takes the horizontal part of m(0), which is the same because every clamp
    # frame turns about e_Z.
    from dersim.measure import measure
    from dersim.results import bending_moment

    scenes = [Scene(RodParams(lam=0.1, twist_deg=90), psi0, (LoadBody((0.3, 0.5, -3.0)), LoadTipMoment((0.2, 0.4, 0.7))))
              for psi0 in (0.0, 37.0, 90.0, 161.0)]
    n = 16
    model = RodModel.build(scenes, n)
    q = np.stack([_random_state(n, 1.0) for _ in scenes])
    got = measure(model, q, method="dr", status=Status.CONVERGED, reason="", iterations=0, tol=1e-6)
    for sc, r in zip(scenes, got):
        assert abs(r.root_bending_moment - bending_moment(r.root_moment, sc.clamp_frame())) <= 1e-14 * r.root_bending_moment
        assert r.root_bending_moment < np.linalg.norm(r.root_moment)  # the twisting part is left out


def test_lagrange4_is_exact_for_cubics_and_fourth_order():
    # The cubic through four neighbours reproduces a cubic to round-off, and the error on a smooth
    # function falls by 2^4 per halving of h (measured order within 0.3 of 4).
    from dersim.rod.state import lagrange4

    x = np.sort(np.r_[0.0, np.random.default_rng(3).uniform(0, 1, 11), 1.0])
    at = np.linspace(0.0, 1.0, 57)
    cubic = lambda s: np.stack([2 * s**3 - s + 0.5, -s**2 + 3 * s], axis=1)
    assert np.max(np.abs(lagrange4(x, cubic(x), at) - cubic(at))) < 1e-13
    f = lambda s: np.stack([np.sin(3 * s), np.exp(s), np.cos(5 * s)], axis=1)
    errs = []
    for m in (40, 80, 160):
        xs = np.linspace(0.0, 1.0, m + 1)
        errs.append(np.max(np.abs(lagrange4(xs, f(xs), at) - f(at))))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - 4.0) < 0.3), orders


def test_resampled_state_is_a_close_start():
    # Strains resampled piecewise cubic: to 2N and back moves them by the interpolation error
    # (fourth order in h for smooth strains), and the equilibrium at N is a warm start that the
    # relaxation at 2N finishes in fewer steps than from straight.
    sc = CASES["flexible-ribbon"].scene(twist_deg=360.0, psi0_deg=45.0)
    r = solve(sc, 48, tol=1e-9, check_stability=False)
    back = r.state.resampled(96).resampled(48)
    assert np.max(np.abs(back.q - r.state.q)) < 1e-2 * np.max(np.abs(r.state.q))
    assert r.state.resampled(48).q == pytest.approx(r.state.q, abs=0)
    cold = solve(sc, 96, tol=1e-9, check_stability=False)
    warm = solve(sc, 96, tol=1e-9, initial=r, check_stability=False)
    assert warm.converged and cold.converged
    assert warm.iterations < cold.iterations
    assert warm.root_bending_moment == pytest.approx(cold.root_bending_moment, rel=1e-8)


@pytest.mark.parametrize("n", [32, 64])
def test_thin_twisted_ribbon_by_newton_krylov_from_the_straight_rod(n):
    # The flexible ribbon at tau0 = 480 deg, psi0 = 30 deg (a thin ribbon, lambda = 0.0022, with
    # more than a turn of twist): Newton-Krylov from the short relaxation of the straight rod (its
    # globalisation) finishes without the fallback (a full relaxation and a polish), in few steps.
    sc = CASES["flexible-ribbon"].scene(twist_deg=480.0, psi0_deg=30.0)
    r = solve(sc, n, method="newton", check_stability=False)
    assert r.converged
    assert "relaxed first" not in r.reason
    assert r.iterations < 40


def test_a_tolerance_below_the_float64_floor_ends_at_the_floor_and_says_so():
    # The residual's floor is estimated from the moments and the number of vertices; asked for
    # less, the relaxation stops there with status FLOOR and a reason naming both.
    sc = CASES["eelgrass"].scene(twist_deg=180.0, psi0_deg=30.0)
    r = solve(sc, 200, tol=1e-17, check_stability=False)
    assert r.status is Status.FLOOR and r.converged
    assert "floor" in r.reason and "tol = 1e-17" in r.reason
    assert 1e-17 < r.floor < 1e-12
    assert r.residual <= r.floor
    ok = solve(sc, 200, tol=1e-10, check_stability=False)
    assert ok.status is Status.CONVERGED and ok.residual < 1e-10


def test_a_model_moved_by_set_scenes_is_the_model_built_for_its_scenes():
    """``set_scenes`` (a sweep's next incidence, a continuation's next parameter) must leave the
    device arrays exactly as ``build`` makes them for the new scenes: moved the clamp alone, the
    loads, and the rod, each against a model built afresh."""
    n = 30
    first = [Scene(RodParams(lam=0.05, eta=0.7, twist_deg=300), 30.0, (LoadBody.weight(-1.5),)),
             Scene(RodParams(lam=0.2, eta=0.7, twist_deg=90), 0.0, (LoadAero(10.0, AeroLaw.ribbon()),))]
    moves = [
        [Scene(first[0].rod, 75.0, first[0].loads), Scene(first[1].rod, 45.0, first[1].loads)],  # the clamp
        [Scene(first[0].rod, 75.0, (LoadBody.weight(-3.0), LoadTipMoment((0.0, 0.5, 0.0)))),
         Scene(first[1].rod, 45.0, (LoadAero(25.0, AeroLaw.ribbon()), LoadBody.weight(-1.0)))],  # the loads
        [Scene(RodParams(lam=0.5, eta=1.0, twist_deg=30), 75.0, (LoadBody.weight(-3.0),)),
         Scene(first[1].rod, 45.0, (LoadAero(25.0, AeroLaw.ribbon()),))],  # one rod
    ]
    model = RodModel.build(first, n)
    for scenes in moves:
        model.set_scenes(scenes)
        fresh = RodModel.build(scenes, n)
        got, want = model.arrays.loads.numpy(), fresh.arrays.loads.numpy()
        for name in want.dtype.names:
            np.testing.assert_array_equal(got[name], want[name], err_msg=name)
        for name in ("stiffness", "rest", "edge_factor", "load_bound"):
            np.testing.assert_array_equal(getattr(model.arrays, name).numpy(), getattr(fresh.arrays, name).numpy(),
                                          err_msg=name)
        np.testing.assert_array_equal(model.symmetric, fresh.symmetric)


def test_a_lent_model_is_reused_never_shared_and_solves_as_a_fresh_one():
    # The pool lends an idle model of the same N and batch size, moved to the new scenes; one in use
    # is not lent again; a solve on a model moved through other scenes gives the numbers of a solve
    # on a model built for its scene alone (the solvers' buffers it keeps carry nothing over).
    from dersim.solvers.solve import solve_batch

    a = CASES["cattail"].scene(twist_deg=300.0, psi0_deg=60.0)
    b = CASES["daffodil"].scene(twist_deg=90.0, psi0_deg=15.0)
    with RodModel.lent([a], 37) as first:
        with RodModel.lent([a], 37) as second:
            assert second is not first  # in use: not lent twice
    with RodModel.lent([b], 37) as again:
        assert again in (first, second) and again.scenes == [b]
    with RodModel.lent([a, b], 37) as pair:
        assert pair not in (first, second)  # another batch size
    fresh = solve_batch([a], 37, tol=1e-9, model=RodModel.build([a], 37))[0]
    solve_batch([b], 37, tol=1e-9)  # moves a pooled model through another scene first
    pooled = solve_batch([a], 37, tol=1e-9)[0]
    assert pooled.iterations == fresh.iterations
    np.testing.assert_array_equal(pooled.state.q, fresh.state.q)
    assert pooled.stability.lowest_eigenvalue == fresh.stability.lowest_eigenvalue


def test_drag_from_the_kernel_is_the_numpy_sum_of_the_edges_flow_loads():
    # D from the force sweep's own frames (Evaluator.last_drag) against the numpy law on the same
    # frames, width factors and load factor: an independent evaluation of sum_i f_x(e_i) h.
    from dersim.results import curvature_nodes

    scenes = [CASES[c].scene(twist_deg=t, psi0_deg=p) for c in ("flexible-ribbon", "eelgrass", "daffodil")
              for t, p in ((0.0, 0.0), (360.0, 75.0))]
    n = 40
    model = RodModel.build(scenes, n)
    q = np.stack([_random_state(n, 0.5) for _ in scenes])
    ev = Evaluator(model)
    ev(q, np.arange(len(scenes)), 0.7)
    _, frames = ev.last_geometry()
    got = ev.last_drag()
    for b, sc in enumerate(scenes):
        aero = sc.load(LoadAero)
        fx = aero.per_length(frames[b, :, 2], frames[b, :, 0], frames[b, :, 1])[:, 0]
        want = 0.7 * np.sum(model.edge_factor[b, :, 0] * fx) / n
        assert got[b] == pytest.approx(want, rel=1e-13, abs=1e-15)
    # A result's curvature nodes, found when first read, are those of its own curvature.
    r = solve(scenes[1], 48, check_stability=False)
    np.testing.assert_array_equal(r.curvature_nodes, curvature_nodes(r.s, r.kappa_t))


def test_the_summary_kernel_matches_numpy_on_the_sweeps_own_geometry():
    # measure's per-rod numbers from one launch (Evaluator.last_summary) against numpy on the same
    # strains, nodes and frames: k_t, the local incidence, the largest turn 2 atan(l k_t / 2), the
    # curvature turn_note reads and the largest axial strain (round-off: the rod is inextensible).
    from dersim.rod.model import vertex_lengths

    scenes = [CASES[c].scene(twist_deg=t, psi0_deg=p) for c in ("cattail", "daffodil") for t, p in ((0.0, 30.0),
                                                                                                   (540.0, 120.0))]
    n = 36
    model = RodModel.build(scenes, n)
    q = np.stack([_random_state(n, 2.0) for _ in scenes])
    ev = Evaluator(model)
    ev(q, np.arange(len(scenes)))
    x, frames = ev.last_geometry()
    summary, kappa, psi = ev.last_summary()
    kt = np.hypot(q[:, :, 0], q[:, :, 1])
    half = 0.5 * vertex_lengths(n) * kt
    np.testing.assert_allclose(kappa, kt, rtol=1e-15)
    np.testing.assert_allclose(psi, np.arctan2(-frames[:, :, 1, 0], frames[:, :, 0, 0]), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(summary[:, 1], np.degrees(np.max(2.0 * np.arctan(half), axis=1)), rtol=1e-14)
    np.testing.assert_allclose(summary[:, 2], np.max(kt * (1.0 + half**2), axis=1), rtol=1e-14)
    strain = np.max(np.abs(np.linalg.norm(np.diff(x, axis=1), axis=2) * n - 1.0), axis=1)
    np.testing.assert_allclose(summary[:, 3], strain, rtol=0, atol=1e-14)
    assert np.all(summary[:, 1] > 1.0)  # the random strains turn the rod: the maxima are not trivial


def test_the_flow_normal_lift_is_regular_across_e_y_and_perpendicular_to_the_normal_flow():
    # An edge passing through e_Y (tilted by +-1e-6 toward e_Z; its lift's size there, C_Y C_L, is
    # not zero): the paper's lift axis (the section's projection of e_Y) turns by half a turn
    # across it, the flow-normal axis (e_z x e_n) does not. Both lifts have the size
    # C_Y C_L (1 - c31^2) everywhere, and the flow-normal one is perpendicular to the edge and to
    # the normal flow.
    from dersim.loads.aero import AeroLaw, LoadAero

    def frame(t):
        t = t / np.linalg.norm(t)
        d1 = np.cross(t, [0.3, 0.2, 1.0])
        d1 /= np.linalg.norm(d1)
        return t, d1, np.cross(t, d1)

    def lift(axis, t):
        load = LoadAero(10.0, AeroLaw.ribbon(lift_axis=axis))
        t, d1, d2 = frame(np.asarray(t, dtype=float))
        drag_only = LoadAero(10.0, AeroLaw(1.37, 0.05, 0.0, lift_axis=axis))
        return load.per_length(t, d1, d2) - drag_only.per_length(t, d1, d2), t

    e = 1e-6
    (pa, _), (pb, _) = lift("paper", [0.0, 1.0, e]), lift("paper", [0.0, 1.0, -e])
    (na, _), (nb, _) = lift("flow-normal", [0.0, 1.0, e]), lift("flow-normal", [0.0, 1.0, -e])
    assert np.linalg.norm(na) > 1.0 and np.linalg.norm(na - nb) < 1e-5 * np.linalg.norm(na)
    assert np.linalg.norm(pa + pb) < 1e-5 * np.linalg.norm(pa)  # the paper's axis flips
    rng = np.random.default_rng(4)
    for _ in range(20):
        t0 = rng.normal(size=3)
        (p, t), (f, _) = lift("paper", t0), lift("flow-normal", t0)
        assert np.linalg.norm(f) == pytest.approx(np.linalg.norm(p), rel=1e-12)
        normal_flow = np.array([1.0, 0.0, 0.0]) - t[0] * t
        assert abs(f @ t) < 1e-12 * np.linalg.norm(f) and abs(f @ normal_flow) < 1e-12 * np.linalg.norm(f)
    # The same section described with its tangent the other way (t, e_x, e_y -> -t, e_x, -e_y: psi
    # changes sign, so C_L does): the flow-normal lift is the same force, the paper's is reversed.
    t, d1, d2 = frame(np.array([0.4, -0.3, 0.8]))
    for axis, sign in (("flow-normal", 1.0), ("paper", -1.0)):
        load = LoadAero(10.0, AeroLaw.ribbon(lift_axis=axis))
        drag = LoadAero(10.0, AeroLaw(1.37, 0.05, 0.0, lift_axis=axis))
        one = load.per_length(t, d1, d2) - drag.per_length(t, d1, d2)
        other = load.per_length(-t, d1, -d2) - drag.per_length(-t, d1, -d2)
        assert np.linalg.norm(other - sign * one) < 1e-12 * np.linalg.norm(one)
