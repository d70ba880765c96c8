"""Properties varying along the rod (dersim.profile): exact solutions, the BVP, uniform profiles,
buckling, resolution and bad input.

References: a terminal moment bends a rod to ``k(s) = M / EI(s)`` exactly (the moment is the same
at every section); linear beam theory gives a cantilever's tip deflection under a small tip force
``P`` as ``P int_0^1 (1 - s)^2 / EI(s) ds`` (unit-load method), with a geometric correction of
relative order ``P^2`` (1e-8 here). The discrete rod is second order (docs/convergence.md), so at
N = 100 its error is a few 1e-4 or less; the BVP is solved to 1e-8.
"""

import json
import math

import numpy as np
import pytest
from scipy.integrate import quad

from dersim import LoadAero, LoadBody, LoadTipForce, LoadTipMoment, RodParams, Scene
from dersim.buckling import critical_weight
from dersim.cli import main
from dersim.profile import Profile
from dersim.render import ribbon_surface
from dersim.rod.model import RodModel, check_resolution, min_edges, rest_strains
from dersim.solvers import solve
from dersim.solvers.bvp import _unloaded_state, critical_weight_bvp, solve_bvp

STATIONS = np.array([0.0, 0.3, 0.7, 1.0])
TAPER = Profile.stations(STATIONS, ei_y=[1.0, 0.7, 0.35, 0.2], ei_x=[1.0, 0.7, 0.35, 0.2])


def taper_ei(s):
    return TAPER("ei_y", s)


@pytest.mark.parametrize("method", ["dr", "newton"])
def test_terminal_moment_gives_m_over_ei(method):
    """k_t(s) = M / EI(s) at every vertex, within 1e-3 at N = 100 (measured 3.9e-4; 2.5e-5 at N = 400)."""
    M = 0.8
    scene = Scene(RodParams(lam=1.0, eta=1.3, profile=TAPER), 0.0, (LoadTipMoment((0.0, M, 0.0)),))
    r = solve(scene, 100, method=method, tol=1e-10)
    assert r.converged
    exact = M / taper_ei(r.s)
    assert np.max(np.abs(r.kappa_t - exact) / exact) < 1e-3
    # Global balance holds exactly for any rigidity: the root carries M.
    assert r.root_bending_moment == pytest.approx(M, rel=1e-9)


def test_terminal_moment_bvp_gives_m_over_ei():
    M = 0.8
    scene = Scene(RodParams(lam=1.0, eta=1.3, profile=TAPER), 0.0, (LoadTipMoment((0.0, M, 0.0)),))
    r = solve_bvp(scene, tol=1e-8)
    assert r.converged
    exact = M / taper_ei(r.s)
    assert np.max(np.abs(r.kappa_t - exact) / exact) < 1e-6
    # The mesh holds a node on every station (where the interpolant's curvature jumps).
    assert all(np.min(np.abs(r.bvp.s - b)) == 0.0 for b in STATIONS[1:-1])


def test_tapered_cantilever_tip_deflection():
    P = 1e-4
    scene = Scene(RodParams(lam=1.0, eta=1.0, profile=TAPER), 0.0, (LoadTipForce((P, 0.0, 0.0)),))
    beam = P * quad(lambda s: (1 - s) ** 2 / taper_ei(s), 0, 1, points=list(STATIONS[1:-1]), epsabs=1e-16)[0]
    dr = solve(scene, 100, tol=1e-12)
    assert dr.converged
    assert dr.tip[0] / beam - 1 == pytest.approx(0.0, abs=1e-3)
    bvp = solve_bvp(scene, tol=1e-9)
    assert bvp.tip[0] / beam - 1 == pytest.approx(0.0, abs=1e-6)


def _uniform_pair(**loads):
    rod = RodParams(lam=0.0022, eta=0.675, twist_deg=360.0)
    ones = Profile.stations(STATIONS, ei_y=np.ones(4), ei_x=np.ones(4), gj=np.ones(4), d=np.ones(4), w=np.ones(4),
                            twist_deg=360.0 * STATIONS)
    profiled = RodParams(lam=0.0022, eta=0.675, profile=ones)
    assert profiled.twist_deg == 360.0
    load = (LoadBody.weight(-1.93), LoadAero(30.0))
    return Scene(rod, 20.0, load), Scene(profiled, 20.0, load)


def test_uniform_profile_reproduces_the_uniform_rod():
    """All-ones factors and a linear twist: the same model to round-off, the same results."""
    plain, profiled = _uniform_pair()
    a, b = RodModel.build([plain], 64), RodModel.build([profiled], 64)
    assert np.max(np.abs(a.rest - b.rest)) < 1e-12
    assert np.max(np.abs(a.stiffness - b.stiffness)) < 1e-12
    assert np.max(np.abs(a.edge_factor - b.edge_factor)) < 1e-14
    for method in ("dr", "newton"):
        ra, rb = solve(plain, 64, method=method, tol=1e-10), solve(profiled, 64, method=method, tol=1e-10)
        assert rb.root_bending_moment == pytest.approx(ra.root_bending_moment, rel=1e-9)
        assert rb.drag == pytest.approx(ra.drag, rel=1e-9)
        assert np.max(np.abs(rb.tip - ra.tip)) < 1e-9
        assert rb.stable == ra.stable
    ba, bb = solve_bvp(plain, tol=1e-8), solve_bvp(profiled, tol=1e-8)
    assert bb.root_bending_moment == pytest.approx(ba.root_bending_moment, rel=1e-7)
    assert bb.drag == pytest.approx(ba.drag, rel=1e-7)
    rod, prod = plain.rod, profiled.rod
    assert critical_weight_bvp(prod) == pytest.approx(critical_weight_bvp(rod), rel=1e-9)
    assert critical_weight(prod, 60).W_cr == pytest.approx(critical_weight(rod, 60).W_cr, rel=1e-10)


def _leaf_scene():
    s = np.linspace(0.0, 1.0, 6)
    taper = 1.0 - 0.7 * s
    p = Profile.stations(s, ei_y=taper**3, ei_x=taper**3, gj=taper**3, d=taper, w=taper,
                         twist_deg=360.0 * (1.0 - (1.0 - s) ** 2))
    return Scene(RodParams(lam=0.05, eta=0.675, profile=p), 20.0, (LoadBody.weight(-1.0), LoadAero(10.0)))


def test_tapered_twisted_ribbon_converges_to_the_bvp():
    """The tip error falls by more than 10 from N = 50 to 200 (second order: 16; measured 18) and
    Mbar and D are within 1e-3 of the BVP at N = 100 (docs/convergence.md has the full table)."""
    scene = _leaf_scene()
    ref = solve_bvp(scene, tol=1e-9)
    assert ref.converged
    errs = {}
    for n in (50, 100, 200):
        r = solve(scene, n, tol=1e-10)
        assert r.converged and r.stable
        errs[n] = (abs(r.root_bending_moment / ref.root_bending_moment - 1), abs(r.drag / ref.drag - 1),
                   float(np.linalg.norm(r.tip - ref.tip)))
    assert errs[50][2] / errs[200][2] > 10.0
    assert errs[100][0] < 1e-3 and errs[100][1] < 1e-3


def test_rest_twist_is_exact_per_cell():
    """The rest twist of each vertex is the exact change of the twist angle across its cell."""
    p = Profile.functions(twist_deg=lambda s: 400.0 * s**2)
    rod = RodParams(profile=p)
    n = 40
    q = rest_strains(rod, n)
    h = 1.0 / n
    cells = np.concatenate([[h / 2], np.full(n - 1, h)])
    turns = np.cumsum(q[:, 2] * cells)  # the twist angle at each edge midpoint
    mid = (np.arange(n) + 0.5) * h
    assert np.max(np.abs(turns - np.radians(400.0 * mid**2))) < 1e-12


def test_naturally_curved_rod_rests_where_the_bvp_says():
    """Unloaded, a rod with a natural curvature profile is in equilibrium in its rest shape; the
    discrete rest shape converges to the continuum one at second order."""
    p = Profile.stations([0.0, 0.5, 1.0], kappa0_y=[0.0, 1.5, 2.5], ei_y=[1.0, 0.6, 0.3])
    scene = Scene(RodParams(lam=0.5, eta=1.0, profile=p), 0.0, ())
    exact = _unloaded_state(scene, np.array([1.0]))[0:3, 0]
    errors = []
    for n in (40, 80, 160):
        r = solve(scene, n, tol=1e-12)
        assert r.converged and r.residual < 1e-12
        errors.append(np.linalg.norm(r.tip - exact))
    order = math.log2(errors[0] / errors[1]), math.log2(errors[1] / errors[2])
    assert min(order) > 1.8


def test_tapered_buckling_converges_to_the_continuum():
    """W_cr of a tapered, non-uniformly twisted, lighter-at-the-top rod: discrete -> Chebyshev at
    second order (measured 15.9572 / 15.9555 / 15.9551 -> 15.95494)."""
    s = np.linspace(0.0, 1.0, 6)
    taper = (1.0 - 0.6 * s) ** 3
    p = Profile.stations(s, ei_y=taper, ei_x=taper, w=1.0 - 0.6 * s, twist_deg=360.0 * (1.0 - (1.0 - s) ** 2))
    rod = RodParams(lam=0.01, eta=0.675, profile=p)
    ref = critical_weight_bvp(rod)
    e = [abs(critical_weight(rod, n, reference=False).W_cr / ref - 1) for n in (50, 100, 200)]
    assert e[0] / e[1] > 3.5 and e[1] / e[2] > 3.5
    assert e[1] < 5e-4


def test_resolution_uses_the_largest_twist_rate():
    # 360 deg in the first tenth: at least 3600 deg per unit length there, so at least 120 edges (not 12);
    # PCHIP through these stations peaks higher (161).
    p = Profile.stations([0.0, 0.1, 1.0], twist_deg=[0.0, 360.0, 360.0])
    scene = Scene(RodParams(profile=p), 0.0, ())
    assert min_edges(scene) >= 120
    with pytest.raises(ValueError, match="natural twist per edge"):
        check_resolution(scene, 60)


def test_tapered_ribbon_surface_has_the_local_width():
    pos = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, 0.0, 1.0]])
    frames = np.tile(np.eye(3), (3, 1, 1))
    widths = np.array([0.1, 0.06, 0.02])
    mesh = ribbon_surface(pos, frames, widths, 0.01)
    pts = np.asarray(mesh.points).reshape(3, 4, 3)
    assert np.allclose(np.abs(pts[:, :, 1]).max(axis=1), widths / 2)


@pytest.mark.parametrize("rows, message", [
    ("s,ei_y\n0,1\n0.6,1\n0.5,1\n1,1\n", "strictly increasing"),
    ("s,ei_y\n0,1\n0.9,1\n", r"span \[0, 1\]"),
    ("s,ei_y\n0,1\n1,0\n", "'ei_y' must be > 0"),
    ("s,d\n0,1\n1,-0.5\n", "'d' must be > 0"),
    ("s,gj\n0,1\n1,nan\n", "'gj' must be finite"),
    ("s,width\n0,1\n1,1\n", "'width' is unknown"),
    ("ei_y\n1\n1\n", "needs a column 's'"),
    ("s,ei_y\n0,1\n1,stiff\n", "must be a number"),
    ("s,twist_deg\n0,10\n1,100\n", "must be 0 at s = 0"),
    ("s,w\n0,1\n1,-0.5\n", "'w' must be >= 0"),
])
def test_bad_profiles_are_refused(tmp_path, capsys, rows, message):
    path = tmp_path / "p.csv"
    path.write_text(rows)
    with pytest.raises(ValueError, match=message):
        Profile.read_csv(path)
    for command in (["solve"], ["compare"], ["buckling"], ["sweep", "--case", "eelgrass", "--out", str(tmp_path / "x.csv")]):
        capsys.readouterr()
        assert main(command + ["--profile", str(path)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("dersim: error: ") and "\n" not in err and "profile" in err


def test_unreadable_profile_is_refused(tmp_path, capsys):
    for path in (tmp_path / "missing.csv", tmp_path):  # no such file; a directory
        with pytest.raises(ValueError, match="cannot be read"):
            Profile.read_csv(path)
        capsys.readouterr()
        assert main(["solve", "--profile", str(path)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("dersim: error: profile ") and "cannot be read" in err and "\n" not in err


def test_profile_conflicts_are_refused():
    p = Profile.stations([0.0, 1.0], twist_deg=[0.0, 90.0], kappa0_x=[0.0, 1.0])
    with pytest.raises(ValueError, match="twist_deg = 45 conflicts"):
        RodParams(twist_deg=45.0, profile=p)
    with pytest.raises(ValueError, match="kx0 = 0.5 conflicts"):
        RodParams(kx0=0.5, profile=p)
    with pytest.raises(ValueError, match="straight rest state"):
        critical_weight_bvp(RodParams(profile=p))
    with pytest.raises(ValueError, match="must be a callable"):
        Profile.functions(ei_y=2.0)
    with pytest.raises(ValueError, match="'d' must be > 0"):
        Profile.functions(d=lambda s: 1.0 - s)


def test_cli_profile_solve_reports_it(tmp_path, capsys):
    path = tmp_path / "leaf.csv"
    path.write_text("# a leaf\ns,ei_y,ei_x,d,twist_deg\n0,1,1,1,0\n0.5,0.5,0.5,0.7,300\n1,0.2,0.2,0.3,360\n")
    assert main(["solve", "--profile", str(path), "--n", "40", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scene"]["rod"]["twist_deg"] == 360.0
    assert out["scene"]["rod"]["profile"]["d"] == [1.0, 0.7, 0.3]
    assert main(["solve", "--profile", str(path), "--twist-deg", "100"]) == 2
    assert "conflicts" in capsys.readouterr().err


def test_a_scaled_profile_is_the_profile_of_its_scaled_stations():
    # Profile.scaled(sigma): default + sigma (value - default). PCHIP's slopes are homogeneous of
    # degree one in the data and it commutes with adding a constant, so the scaled interpolant is
    # the interpolant of the scaled stations: values, slopes and cell means agree to round-off.
    # Scale 0 is the uniform rod, and the rod's twist follows the scaled twist column.
    from dersim.profile import DEFAULTS

    s = [0.0, 0.3, 0.7, 1.0]
    cols = dict(ei_y=[1.0, 0.5, 0.3, 0.2], d=[1.0, 1.2, 0.6, 0.4], w=[1.0, 0.9, 0.5, 0.0],
                twist_deg=[0.0, 40.0, 250.0, 360.0], kappa0_y=[0.0, 0.4, -0.2, 0.8])
    prof = Profile.stations(s, **cols)
    x = np.linspace(0.0, 1.0, 41)
    for sigma in (0.5, -0.4, 0.9):
        scaled = prof.scaled(sigma)
        direct = Profile.stations(s, **{k: [DEFAULTS[k] + sigma * (v - DEFAULTS[k]) for v in vals]
                                        for k, vals in cols.items()})
        for name in cols:  # round-off: relative to the largest value
            for f in (lambda p: p(name, x), lambda p: p.derivative(name, x), lambda p: p.mean(name, x[:-1], x[1:])):
                ref = f(direct)
                assert np.abs(f(scaled) - ref).max() < 1e-13 * max(1.0, np.abs(ref).max()), (sigma, name)
        assert RodParams(profile=scaled).twist_deg == pytest.approx(360.0 * sigma)
    flat = prof.scaled(0.0)
    for name, default in (("ei_y", 1.0), ("d", 1.0), ("w", 1.0), ("twist_deg", 0.0), ("kappa0_y", 0.0)):
        assert np.all(flat(name, x) == default)
    assert prof.scaled(1.0) == prof and prof.scaled(0.5).to_dict()["scale"] == 0.5
    # w's 0 at s = 1 would go negative above scale 1; d's 1.2 takes d to 0 at scale -5.
    assert prof.scale_range() == (pytest.approx(-5.0), 1.0)
    with pytest.raises(ValueError, match="profile_scale must lie between -5 and 1"):
        prof.scaled(1.01)
