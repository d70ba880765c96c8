"""Bad input gets a ValueError that names the parameter and its valid range (the API side;
tests/test_cli.py checks the command line's one-line messages and exit code 2)."""

import math

import pytest

from dersim import AeroLaw, LoadAero, LoadBody, LoadTipMoment, RodParams, Scene, dimensionless, get_case
from dersim.solvers.relax import RelaxOptions
from dersim.solvers import solve


@pytest.mark.parametrize("make, words", [
    (lambda: RodParams(lam=0.0), ["lam", "> 0"]),
    (lambda: RodParams(lam=-1.0), ["lam", "> 0"]),
    (lambda: RodParams(eta=0.0), ["eta", "> 0"]),
    (lambda: RodParams(eta=math.inf), ["eta", "finite"]),
    (lambda: RodParams(twist_deg=math.nan), ["twist_deg", "finite"]),
    (lambda: RodParams(section="square"), ["section", "ribbon", "circular"]),
    (lambda: Scene(psi0_deg=math.nan), ["psi0_deg", "finite"]),
    (lambda: Scene(loads=(LoadBody.weight(1.0), LoadBody.weight(2.0))), ["two LoadBody"]),
    (lambda: Scene(loads=("wind",)), ["loads"]),
    (lambda: LoadAero(-1.0), ["cauchy", ">= 0"]),
    (lambda: LoadAero(math.nan), ["cauchy", "finite"]),
    (lambda: LoadBody((1.0, 2.0)), ["body force", "3"]),
    (lambda: LoadTipMoment((0.0, math.inf, 0.0)), ["tip moment", "finite"]),
    (lambda: AeroLaw.custom(lambda p: 1.0 / (p - p), lambda p: 0 * p), ["finite"]),
    (lambda: get_case("oak"), ["case", "flexible-ribbon"]),
    (lambda: dimensionless(length=0.0, width=0.01, ei_y=1e-3), ["length", "> 0"]),
    (lambda: dimensionless(length=0.4, width=0.01, ei_y=1e-3, mass=-1.0), ["mass", ">= 0"]),
    (lambda: RelaxOptions(tol=0.0), ["tol", "(0, 1)"]),
    (lambda: RelaxOptions(max_iter=0), ["max_iter", ">= 1"]),
    (lambda: solve(Scene(), 1), ["n", ">= 2"]),
    (lambda: solve(Scene(), 10, tol=2.0), ["tol", "(0, 1)"]),
    (lambda: solve(Scene(), 10, method="magic"), ["method", "dr", "newton", "bvp"]),
])
def test_bad_input_names_parameter_and_range(make, words):
    with pytest.raises(ValueError) as info:
        make()
    for word in words:
        assert word in str(info.value)


def test_under_resolved_twist_is_refused_with_the_n_that_works():
    # 1e5 deg over N = 100 edges: 1,000 deg per edge, aliasing rather than a rod (docs/stability.md).
    scene = Scene(RodParams(lam=0.0022, twist_deg=1e5))
    with pytest.raises(ValueError) as info:
        solve(scene, 100)
    msg = str(info.value)
    assert "n = 100" in msg and "1000 deg of natural twist per edge" in msg and "n >= 3334" in msg
    from dersim.buckling import critical_weight

    with pytest.raises(ValueError, match="natural twist per edge"):
        critical_weight(RodParams(lam=0.0022, twist_deg=1e5), 100)
    # Natural curvature the same way: kx0 = 30 rad per length over 20 edges turns 86 deg per edge.
    with pytest.raises(ValueError, match="natural curvature per edge"):
        solve(Scene(RodParams(kx0=30.0)), 20)
    assert solve(Scene(RodParams(lam=0.0022, twist_deg=3000)), 100, check_stability=False).converged


def test_accuracy_mode_starts_where_the_twist_is_resolved():
    # Five turns of twist: the knob's first resolution is the least ladder N with 30 deg per edge.
    from dersim.solvers import solve_to_accuracy

    scene = Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=1800.0), 0.0,
                  (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon())))
    r = solve_to_accuracy(scene, 1e-2)
    assert r.converged and r.n >= 120
    assert "resolutions tried: [" in r.notes[-1] and int(r.notes[-1].split("[")[1].split(",")[0]) >= 60


def test_deformed_rod_beyond_the_resolution_says_so():
    # A terminal moment of 20 on an untwisted rod: the discrete arc's curvature solves
    # k (1 + (l k / 2)^2) = 20 (the Cayley turn 2 atan(l k / 2) saturates), so 10 edges (l = 0.1)
    # turn each vertex by 2 atan(0.685) = 69 deg. The note asks for the N whose vertices turn by at
    # most 30 deg under the continuum's k = 20: ceil(degrees(20) / 30) = 39.
    from dersim import LoadTipMoment

    scene = Scene(RodParams(lam=1.0), loads=(LoadTipMoment((0.0, 20.0, 0.0)),))
    r = solve(scene, 10, check_stability=False)
    assert r.converged and r.max_turn_deg == pytest.approx(68.6, abs=0.2)
    assert any("under-resolved" in note and "n >= 39" in note for note in r.notes)
    fine = solve(scene, 39, check_stability=False)
    assert fine.max_turn_deg <= 30.0 and not fine.notes


def test_a_custom_law_that_divides_by_zero_is_refused_without_numpys_warning():
    import warnings

    from dersim import AeroLaw

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(ValueError, match="finite for every psi"):
            AeroLaw.custom(lambda p: 1.0 / (p - p), lambda p: 0 * p)
    assert [str(w.message) for w in caught] == []
