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
