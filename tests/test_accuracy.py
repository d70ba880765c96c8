"""The accuracy knob keeps its promise against the BVP, on cases not used to tune it.

``solve_to_accuracy`` was tuned on the upright ribbon, eelgrass and the C3 cantilever
(docs/convergence.md); here it is judged on the other Table 2 cases and an oblique ribbon.
"""

import pytest

from dersim import AeroLaw, LoadAero, LoadBody, RodParams, Scene, get_case
from dersim.bvp import solve_bvp
from dersim.solve import solve_to_accuracy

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
    assert r.extra["error_estimate"] <= accuracy / 2
    assert abs(r.root_bending_moment / ref.root_bending_moment - 1) < accuracy
    assert abs(r.drag / ref.drag - 1) < accuracy


def test_accuracy_out_of_range():
    with pytest.raises(ValueError, match="accuracy must be in"):
        solve_to_accuracy(Scene(RodParams()), 0.0)
