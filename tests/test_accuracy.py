"""The accuracy knob keeps its promise against the BVP, on cases not used to tune it.

``solve_to_accuracy`` was tuned on the upright ribbon, eelgrass and the C3 cantilever
(docs/convergence.md); here it is judged on the other Table 2 cases and an oblique ribbon.
"""

import numpy as np
import pytest

from dersim import AeroLaw, LoadAero, LoadBody, RodParams, Scene, get_case
from dersim.solvers.bvp import solve_bvp
from dersim.solvers import solve_to_accuracy

CASES = {
    "cattail, tau0 = 380 deg": Scene(get_case("cattail").rod(twist_deg=380), 0.0,
                                     (LoadBody.weight(-6.6), LoadAero(30.0, AeroLaw.ribbon()))),
    "daffodil, psi0 = 30 deg": Scene(get_case("daffodil").rod(), 30.0,
                                     (LoadBody.weight(-0.92), LoadAero(30.0, AeroLaw.circular()))),
    "weightless rod, tau0 = 180, psi0 = 45": Scene(get_case("weightless-rod").rod(twist_deg=180), 45.0,
                                                   (LoadAero(30.0, AeroLaw.circular()),)),
}


@pytest.mark.parametrize("name", list(CASES))
def test_accuracy_promise_is_kept(name):
    scene = CASES[name]
    accuracy = 1e-3
    r = solve_to_accuracy(scene, accuracy)
    ref = solve_bvp(scene, tol=1e-9)
    assert r.converged and ref.converged
    assert r.error_estimate <= accuracy / 2
    assert abs(r.root_bending_moment / ref.root_bending_moment - 1) < accuracy
    assert abs(r.drag / ref.drag - 1) < accuracy


def test_accuracy_out_of_range():
    with pytest.raises(ValueError, match="accuracy must be in"):
        solve_to_accuracy(Scene(RodParams()), 0.0)


def test_accuracy_past_buckling_is_measured_on_the_bent_branch():
    # W = -20 > Greenhill's 7.84: the straight rod is an exact (unstable) equilibrium at every N.
    # Compared with itself it gave an estimate of 0 for the bent state that replaced it; now each
    # resolution is stable, and the estimate must match the bent rod's own convergence.
    from dersim.solvers import solve
    from dersim.solvers.accuracy import relative_change

    scene = Scene(RodParams(lam=1.0, eta=1.0), 0.0, (LoadBody.weight(-20.0),))
    accuracy = 1e-3
    r = solve_to_accuracy(scene, accuracy)
    assert r.converged and r.stable and np.hypot(*r.tip[:2]) > 0.5  # bent (the isotropic rod in any direction)
    est = r.error_estimate
    assert 0.0 < est <= accuracy / 2
    fine = solve(scene, 4 * r.n, tol=1e-9, initial=r)
    actual = relative_change(r.root_bending_moment, fine.root_bending_moment) / (1.0 - 1.0 / 16.0)
    assert 0.5 * est < actual < 2.0 * est  # the Richardson estimate of a second-order error


def test_a_batch_to_accuracy_gives_each_scene_its_own_result():
    # The accuracy probes of a sweep run as one batch: each scene climbs its own resolutions, those
    # at the same N solved together. A rod's solve does not depend on its batch, so every result is
    # the one the scene gets alone, to the bit: the same N, the same resolutions, the same numbers.
    from dersim.solvers.accuracy import solve_to_accuracy_batch

    scenes = list(CASES.values()) + [Scene(RodParams(lam=1.0, eta=1.0), 0.0, (LoadBody.weight(-20.0),))]
    together = solve_to_accuracy_batch(scenes, 1e-3)
    for scene, r in zip(scenes, together):
        alone = solve_to_accuracy(scene, 1e-3)
        assert r.converged and (r.n, r.notes, r.iterations) == (alone.n, alone.notes, alone.iterations)
        assert (r.root_bending_moment, r.drag, r.error_estimate) == (alone.root_bending_moment, alone.drag,
                                                                     alone.error_estimate)
    assert len({r.n for r in together}) >= 2  # they did climb apart
    with pytest.raises(ValueError, match="method"):
        solve_to_accuracy_batch(scenes, 1e-3, method="bvp")
