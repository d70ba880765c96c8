"""Bad input gets a ValueError that names the parameter and its valid range (the API side;
tests/test_cli.py checks the command line's one-line messages and exit code 2)."""

import math

import numpy as np
import pytest

from dersim import AeroLaw, LoadAero, LoadBody, LoadTipForce, LoadTipMoment, RodParams, Scene, dimensionless, get_case
from dersim.buckling import stiffness_eigenvalues
from dersim.options import SceneOptions
from dersim.rod.state import RodState
from dersim.solvers.bvp import critical_weight_bvp, solve_bvp
from dersim.solvers.relax import RelaxOptions
from dersim.solvers import solve, solve_batch, solve_to_accuracy


@pytest.mark.parametrize("make, words", [
    (lambda: RodParams(lam=0.0), ["lam", "[1e-06, 1e+06]"]),
    (lambda: RodParams(lam=-1.0), ["lam", "[1e-06, 1e+06]"]),
    (lambda: RodParams(eta=0.0), ["eta", "[1e-06, 1e+06]"]),
    (lambda: RodParams(eta=1e300), ["eta", "[1e-06, 1e+06]"]),
    (lambda: RodParams(eta=math.inf), ["eta", "finite"]),
    (lambda: RodParams(twist_deg=math.nan), ["twist_deg", "finite"]),
    (lambda: RodParams(section="square"), ["section", "ribbon", "circular"]),
    (lambda: Scene(psi0_deg=math.nan), ["psi0_deg", "finite"]),
    (lambda: Scene(loads=(LoadBody.weight(1.0), LoadBody.weight(2.0))), ["two LoadBody"]),
    (lambda: Scene(loads=("wind",)), ["loads"]),
    (lambda: LoadAero(-1.0), ["cauchy", "[0, 1e+08]"]),
    # A load near 1e154 overflows the square the load scale is built from: the residual read 0 and
    # the straight rod came back "converged, stable".
    (lambda: LoadBody.weight(-1e160), ["body force[2]", "[-1e+08, 1e+08]"]),
    (lambda: LoadTipForce((0.0, 0.0, -1e160)), ["tip force[2]", "[-1e+08, 1e+08]"]),
    (lambda: LoadTipMoment((0.0, 1e9, 0.0)), ["tip moment[1]", "[-1e+08, 1e+08]"]),
    (lambda: LoadAero(1e9), ["cauchy", "[0, 1e+08]"]),
    (lambda: AeroLaw(1.37, -5.0, 0.8), ["C_D", ">= 0", "cd_const"]),
    (lambda: AeroLaw(-2.0, 1.0, 0.8), ["C_D", ">= 0", "cd_cos"]),
    (lambda: AeroLaw(math.nan, 0.05, 0.8), ["cd_cos", "finite"]),
    (lambda: AeroLaw("a", 0.05, 0.8), ["cd_cos", "finite"]),
    (lambda: AeroLaw.custom(lambda p: 0.5 * np.cos(p), lambda p: 0 * p), ["C_D", ">= 0"]),
    (lambda: AeroLaw.custom(5, lambda p: 0 * p), ["cd", "function"]),
    (lambda: AeroLaw.custom(lambda p: math.cos(p), lambda p: 0 * p), ["C_D and C_L functions", "TypeError"]),
    (lambda: get_case(None), ["case", "flexible-ribbon"]),
    (lambda: get_case("flexible-ribbon").scene(cauchy=math.nan), ["cauchy", "finite"]),
    (lambda: get_case("flexible-ribbon").scene(cauchy=-5.0), ["cauchy", ">= 0"]),
    (lambda: SceneOptions(cauchy=math.nan).scene(), ["--cauchy", "finite"]),
    (lambda: SceneOptions(W=-1e160).scene(), ["--W", "[-1e+08, 1e+08]"]),
    (lambda: dimensionless(length=0.4, width=0.02, ei_y=0.01, mass=0.01, g=math.nan), ["g", "finite"]),
    (lambda: dimensionless(length=0.4, width=0.02, ei_y=0.01, mass=0.01, g=-9.81), ["g", "> 0"]),
    (lambda: Scene().with_(foo=1), ["with_", "foo"]),
    (lambda: RodState(np.zeros((24, 2))), ["shape (N, 3)", "(24, 2)"]),
    (lambda: RodState(np.zeros((0, 3))), ["shape (N, 3)", "N >= 2"]),
    (lambda: solve(Scene(), 12, initial=RodState(np.full((12, 3), math.nan))), ["initial", "finite"]),
    (lambda: solve_batch(Scene(), 12), ["list of Scenes"]),
    (lambda: solve(Scene(), 12, relax_options="x"), ["relax_options", "RelaxOptions"]),
    (lambda: solve_to_accuracy(None, 1e-2), ["scene", "Scene"]),
    (lambda: solve_bvp(Scene(), tol=math.inf), ["tol", "finite"]),
    (lambda: solve_bvp(Scene(), tol=5.0), ["tol", "(0, 0.01]"]),
    (lambda: solve_bvp(Scene(), n_mesh=3.9), ["n_mesh", "integer"]),
    (lambda: solve_bvp(Scene(), max_nodes=-1), ["max_nodes", ">= 1"]),
    (lambda: critical_weight_bvp(RodParams(lam=0.0022, twist_deg=1e5)), ["7200 deg", "20 turns"]),
    (lambda: critical_weight_bvp(RodParams(lam=0.0022), psi0_deg=math.nan), ["psi0_deg", "finite"]),
    (lambda: stiffness_eigenvalues(RodParams(lam=0.0022), 5.0, 24, count=0), ["count", ">= 1"]),
    (lambda: LoadAero(math.nan), ["cauchy", "finite"]),
    (lambda: LoadBody((1.0, 2.0)), ["body force", "3"]),
    (lambda: LoadTipMoment((0.0, math.inf, 0.0)), ["tip moment", "finite"]),
    (lambda: AeroLaw.custom(lambda p: 1.0 / (p - p), lambda p: 0 * p), ["finite"]),
    (lambda: get_case("oak"), ["case", "flexible-ribbon"]),
    (lambda: dimensionless(length=0.0, width=0.01, ei_y=1e-3), ["length", "> 0"]),
    (lambda: dimensionless(length=0.4, width=0.01, ei_y=1e-3, mass=-1.0), ["mass", ">= 0"]),
    (lambda: RelaxOptions(tol=0.0), ["tol", "(0, 0.01]"]),
    (lambda: RelaxOptions(max_iter=0), ["max_iter", "[1, 2147483647]"]),
    (lambda: RelaxOptions(max_iter=2**31), ["max_iter", "[1, 2147483647]"]),
    (lambda: solve(Scene(), 1), ["n", ">= 2"]),
    (lambda: solve(Scene(), 10, tol=2.0), ["tol", "(0, 0.01]"]),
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


def test_one_load_may_be_given_alone():
    weight = LoadBody.weight(-1.93)
    assert Scene(RodParams(), 0.0, weight).loads == (weight,)
    with pytest.raises(ValueError, match="loads must be a tuple"):
        Scene(RodParams(), 0.0, 5)


def test_a_custom_law_is_the_same_law_on_every_path():
    # A law written for psi in [0, 2 pi), not periodic: the kernels read it from a table over
    # [0, 2 pi), and the BVP's numpy law now takes psi modulo 2 pi as well. At psi0 = -30 deg the
    # section's incidence is negative along the rod; the discrete rod at N = 40 then agrees with
    # the BVP to its discretisation error (it differed by 25 % when the BVP read the function at
    # negative psi).
    law = AeroLaw.custom(lambda p: 1.0 + 0.1 * p, lambda p: 0.0 * p)
    scene = Scene(RodParams(lam=0.0022, eta=0.675), -30.0, (LoadAero(10.0, law),))
    rod = solve(scene, 40, tol=1e-8, check_stability=False)
    ref = solve_bvp(scene)
    assert rod.converged and ref.converged
    assert rod.root_bending_moment == pytest.approx(ref.root_bending_moment, rel=5e-3)
    assert rod.drag == pytest.approx(ref.drag, rel=5e-3)


def test_a_sweep_refuses_points_that_would_write_the_same_row(tmp_path):
    # Two incidences equal to 12 digits would give one row key: a resume could not tell them
    # apart, and the sweep used to write one row for two points. Values that differ in the sixth
    # digit (which the old %g key dropped) are two rows.
    from dersim.sweep import run_sweep

    options = SceneOptions(lam=0.5, eta=0.667, section="circular", twist_deg=0.0, W=-1.0, cauchy=5.0)
    with pytest.raises(ValueError, match="give the same row"):
        run_sweep(options, {"cauchy": [5.0, 5.0 + 1e-13]}, n=12, method="dr", tol=1e-6, out=str(tmp_path / "a.csv"))
    counts = run_sweep(options, {"cauchy": [5.0, 5.000001]}, n=12, method="dr", tol=1e-6, out=str(tmp_path / "b.csv"),
                       chunk_lines=1)
    assert counts["written"] == 2
    rows = (tmp_path / "b.csv").read_text().splitlines()[1:]
    assert sorted(r.split(",")[3] for r in rows) == ["5", "5.000001"]


def test_a_sweep_checks_its_arguments_before_any_work(tmp_path):
    from dersim.sweep import run_sweep

    options = SceneOptions(case="weightless-rod")
    out = str(tmp_path / "s.csv")
    for kwargs, words in ((dict(n=0), "n must be an integer >= 2"), (dict(n=12, workers=-1), "workers"),
                          (dict(n=12, progress=5), "progress")):
        with pytest.raises(ValueError, match=words):
            run_sweep(options, {"psi0_deg": [0.0]}, method="dr", tol=1e-6, out=out, **kwargs)
    with pytest.raises(ValueError, match="psi0_deg axis"):
        run_sweep(options, {"psi0_deg": 5.0}, n=12, method="dr", tol=1e-6, out=out)
    # An axis given as text is read as on the command line.
    assert run_sweep(options, {"psi0_deg": "0:90:45"}, n=12, method="dr", tol=1e-6, out=out)["written"] == 3


def test_post_buckling_refuses_another_rods_buckling_result():
    from dersim.buckling import critical_weight, post_buckling

    twisted = RodParams(lam=0.0022, eta=0.675, twist_deg=360.0)
    with pytest.raises(ValueError, match="another rod"):
        post_buckling(RodParams(lam=0.0022, eta=0.675), [8.0], 24, buckling=critical_weight(twisted, 24))


def test_a_branch_in_a_profiles_scale_ends_at_its_target_near_the_bound():
    # The tapered leaf's scale may not pass 1.0137 (its width would reach zero). A branch to 1.013
    # with a long step used to raise that refusal mid-branch, from the predictor's overshoot; the
    # corrector now shortens the step and the branch lands on its target.
    from dersim.branch import continuation
    from dersim.profile import Profile

    profile = Profile.read_csv("profiles/tapered-leaf.csv")
    scene = SceneOptions(case="cattail", profile=profile).scene()
    b = continuation(scene, "profile_scale", 1.013, start=0.0, n=40, ds=0.3)
    assert b.reason == "reached profile_scale = 1.013"
    assert b.points[-1].value == pytest.approx(1.013, abs=1e-12)


def test_a_twist_that_fits_no_solve_here_says_so_not_another_n(monkeypatch):
    """On a machine of 1 GiB (monkeypatched): a twist whose fewest edges fit a relaxation but not a
    Newton solve, or whose accuracy pair (n, 2 n) does not fit, is refused as such. The memory check
    said "use n <= M" and the resolution check "use n >= R > M", one after the other."""
    import importlib

    acc_mod = importlib.import_module("dersim.solvers.accuracy")
    solve_mod = importlib.import_module("dersim.solvers.solve")  # the package's ``solve`` is the function
    from dersim.rod.model import MAX_TURN_PER_EDGE_DEG, min_edges
    from dersim.solvers.ladder import nested
    from dersim.solvers.solve import largest_fitting, memory_needed

    monkeypatch.setattr(solve_mod, "machine_memory", lambda: 2**30)
    monkeypatch.setattr(acc_mod, "machine_memory", lambda: 2**30)
    most_dr = largest_fitting(lambda m: memory_needed("dr", m, 1), 10**9)
    most_newton = largest_fitting(lambda m: memory_needed("newton", m, 1), 10**9)
    assert most_newton < most_dr
    need = (most_newton + most_dr) // 2
    scene = Scene(rod=RodParams(twist_deg=need * MAX_TURN_PER_EDGE_DEG), loads=(LoadBody.weight(-1.0),))
    assert min_edges(scene) == need
    with pytest.raises(ValueError) as info:
        solve(scene, need, method="newton")
    assert f"the natural twist or curvature needs n >= {need}, and n <= {most_newton} fits: lower it" in str(info.value)
    # The accuracy mode's first pair starts at the twist's N: where its second member does not fit.
    half = nested(most_dr) // 2 + 1
    scene = Scene(rod=RodParams(twist_deg=half * MAX_TURN_PER_EDGE_DEG), loads=(LoadBody.weight(-1.0),))
    first = nested(min_edges(scene))
    assert first <= most_dr < 2 * first
    with pytest.raises(ValueError, match=rf"the accuracy mode compares n = {first} with n = {2 * first}, which needs "):
        solve_to_accuracy(scene, 1e-3)
