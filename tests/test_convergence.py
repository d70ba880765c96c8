"""The discrete rod converges to the continuum (the embedded BVP) at second order.

A fast subset of benchmarks/convergence.py (docs/convergence.md has the full table to N = 800).
The order is the least-squares slope of log(error) against log(N) over N = 25, 50, 100; second
order is the design target (docs/physics.md, "The discrete rod"), and the errors at N = 100 are the issue's
acceptance level (1e-3 relative in Mbar and D for the upright ribbon).
"""

import numpy as np
import pytest

from dersim import AeroLaw, LoadAero, LoadBody, RodParams, Scene, get_case
from dersim.solvers.bvp import solve_bvp
from dersim.solvers import solve

NS = np.array([25, 50, 100])


def order(errors):
    return -np.polyfit(np.log(NS), np.log(errors), 1)[0]


def errors(scene):
    ref = solve_bvp(scene, tol=1e-8)
    assert ref.converged, ref.reason
    out = {"Mbar": [], "D": [], "tip": []}
    for n in NS:
        r = solve(scene, int(n), tol=1e-9)
        assert r.converged, r.reason
        out["Mbar"].append(abs(r.root_bending_moment / ref.root_bending_moment - 1))
        if ref.drag:
            out["D"].append(abs(r.drag / ref.drag - 1))
        out["tip"].append(np.linalg.norm(r.tip - ref.tip))
    return {k: np.array(v) for k, v in out.items() if v}


@pytest.mark.parametrize("twist", [0.0, 360.0])
def test_upright_ribbon_converges_to_bvp(twist):
    scene = Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=twist, section="ribbon"),
                  loads=(LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon())))
    e = errors(scene)
    assert e["Mbar"][-1] < 1e-3 and e["D"][-1] < 1e-3
    assert order(e["Mbar"]) > 1.8
    assert order(e["tip"]) > 1.8
    # The drag integrand has corners where |cos psi| does (psi = 90 deg along a twisted ribbon),
    # so its error is second order on average but not monotone; bound it by the h^2 envelope.
    assert np.all(e["D"] < 3.0 / NS**2)


def test_horizontal_circular_cantilever_c3_converges_to_bvp():
    c3 = get_case("C3")
    scene = Scene(c3.rod(), loads=(LoadBody((-c3.W, 0.0, 0.0)),))
    e = errors(scene)
    assert order(e["Mbar"]) > 1.8 and order(e["tip"]) > 1.8
    assert e["tip"][-1] < 1e-4


def test_the_flow_normal_lift_axis_converges_to_the_bvp_with_it():
    # The twisted ribbon at psi0 = 45 deg leans along and across the flow (c31 c32 != 0), where the
    # flow-normal lift axis differs from the paper's: by 0.24 % in Mbar here, far above the discrete
    # rod's error at N = 100. The kernels and the BVP's numpy law (LoadAero.per_length) are written
    # apart, so the discrete rod converging at second order to this BVP checks both.
    def scene(axis):
        return Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=360.0), 45.0,
                     (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon(lift_axis=axis))))

    e = errors(scene("flow-normal"))
    assert order(e["tip"]) > 1.8 and e["Mbar"][-1] < 1e-4
    # D's integrand has corners of |cos psi|: at this incidence its error falls unevenly (order 1.2
    # over these N, with the paper's axis as with this one); it meets the 1e-3 acceptance level.
    assert e["D"][-1] < 1e-3
    ref = solve_bvp(scene("flow-normal"), tol=1e-8)
    paper = solve(scene("paper"), 100, tol=1e-9)
    assert abs(paper.root_bending_moment / ref.root_bending_moment - 1) > 10 * e["Mbar"][-1]
