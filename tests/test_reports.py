"""What a result reports about itself: its time, its steps, its verdict, its exit code."""

import time

import numpy as np
import pytest

from dersim import LoadBody, LoadTipForce, RodParams, Scene
from dersim.cli import EXIT_UNSTABLE, EXIT_UNRESOLVED, exit_code, main
from dersim.options import SceneOptions
from dersim.solvers import solve, solve_batch, solve_to_accuracy

ISOTROPIC = RodParams(lam=1.0, eta=0.667, section="circular")


@pytest.mark.parametrize("method", ["dr", "newton"])
def test_wall_time_is_the_clock_around_the_call(method):
    # Every stage is measured and the rest of the call is the stage "other": the sum equals the
    # elapsed time of solve() but for the call's own entry and return (microseconds).
    scene = SceneOptions().scene()
    solve(scene, 50, method=method)  # kernels loaded
    t0 = time.perf_counter()
    r = solve(scene, 50, method=method)
    elapsed = time.perf_counter() - t0
    assert r.wall_time_s == pytest.approx(sum(s.wall_time_s for s in r.stages), rel=1e-12)
    assert 0.97 * elapsed - 1e-4 <= r.wall_time_s <= elapsed


def test_accuracy_mode_reports_every_resolution():
    scene = SceneOptions().scene()
    t0 = time.perf_counter()
    r = solve_to_accuracy(scene, 1e-3)
    elapsed = time.perf_counter() - t0
    tried = {s.name.split()[0] for s in r.stages}
    assert len(tried) >= 2 and all(t.startswith("n=") for t in tried)  # stages of every N, named
    assert 0.9 * elapsed <= r.wall_time_s <= elapsed
    assert r.iterations == sum(s.iterations for s in r.stages if "relaxation" in s.name or "escape" in s.name)


def test_a_cold_rod_beside_warm_ones_is_relaxed_once():
    # In a batch a cold rod gets the whole budget at once: its steps are those of a lone cold solve,
    # not a capped run and a repeat of it.
    scenes = [SceneOptions().scene(), SceneOptions(psi0_deg=30.0).scene()]
    warm = solve(scenes[0], 40)
    lone = solve(scenes[1], 40, check_stability=False)
    both = solve_batch(scenes, 40, initial=[warm, None], check_stability=False)
    assert both[1].iterations == lone.iterations
    assert both[0].iterations < lone.iterations  # warm: its own (fewer) steps


def test_a_pushed_state_relaxes_at_full_load_even_with_a_load_ramp():
    # The straight isotropic column past Greenhill's load, asked for an 8-stage ramp: the ramp
    # applies to the cold start; the state pushed off the straight column relaxes at full load and
    # stays bent (a ramp from 1/8 of the load would unbend it first).
    r = solve(Scene(ISOTROPIC, loads=(LoadBody.weight(-9.0),)), 60, continuation=8)
    assert r.stable and r.unstable_equilibrium is not None
    assert np.hypot(*r.tip[:2]) > 0.3


def test_still_unstable_after_the_pushes_exits_with_3(monkeypatch, capsys):
    # With the push disabled the straight column past its critical tip load stays straight and
    # unstable: the result says so and the command exits with 3 (converged, unstable).
    from dersim.solvers import stability

    monkeypatch.setattr(stability, "kick", lambda q, mode, sign=1.0: q)
    rc = main(["solve", "--section", "circular", "--lam", "1", "--eta", "0.667", "--twist-deg", "0", "--tip-force",
               "0", "0", "-5", "--n", "30"])
    out = capsys.readouterr().out
    assert rc == EXIT_UNSTABLE and "UNSTABLE" in out


def test_an_unresolved_verdict_is_reported_as_such():
    # A Krylov verdict whose residual leaves the sign of an eigenvalue open (one step only, no second
    # pass, no assembled check) is not called stable: stable is None, the summary and the exit code
    # say so.
    from dersim.rod.model import RodModel
    from dersim.solvers import stability

    scene = Scene(ISOTROPIC, loads=(LoadTipForce((0.0, 0.0, -2.467)),))  # at the Euler load
    r = solve(scene, 40, check_stability=False)
    old = stability.KRYLOV_STEPS, stability.KRYLOV_STEPS_LONG
    try:
        stability.KRYLOV_STEPS = stability.KRYLOV_STEPS_LONG = 1
        v = stability.assess(RodModel.build([scene], 40), r.state.q[None], dense=False, steps=1)[0]
    finally:
        stability.KRYLOV_STEPS, stability.KRYLOV_STEPS_LONG = old
    assert v.stable is None and not v.resolved and "UNRESOLVED" in v.words()
    r.stability = v
    assert exit_code(r) == EXIT_UNRESOLVED
    assert r.to_dict()["stability_resolved"] is False
