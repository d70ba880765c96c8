"""Self-weight buckling of the upright discrete rod (dersim.buckling) against Greenhill, the
continuum eigenproblem (dersim.solvers.bvp.critical_weight_bvp) and an independent shooting check."""

import json
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

from dersim.buckling import GREENHILL, critical_weight, post_buckling, stiffness_eigenvalues, straight_stiffness
from dersim.params import RodParams
from dersim.solvers.bvp import critical_weight_bvp

GREENHILL_PUBLISHED = 7.837  # docs/physics.md, "Verification anchors"


def _bvp(rod):
    return critical_weight_bvp(rod)


def _shooting_wcr(lam, twist_deg, w_lo=5.0, w_hi=20.0):
    """|W_cr| of the linearised continuum by shooting, independent of bvp.py.

    Small rotation theta and moment mu in the X-Y plane (fixed frame): theta' = A(s) mu with
    A = lam e_x e_x^T + e_y e_y^T, e_x = (cos tau0 s, sin tau0 s); mu' = -|W| (1 - s) theta
    (from m' + e_z x n = 0 with n = -|W| (1 - s) e_Z). theta(0) = 0 at the clamp, mu(1) = 0 at
    the free end: integrate two solutions down from s = 1 and find where det theta(0) vanishes.
    """
    tau0 = math.radians(twist_deg)

    def rhs(s, y, W):
        c, sn = math.cos(tau0 * s), math.sin(tau0 * s)
        a11 = lam * c * c + sn * sn
        a12 = (lam - 1.0) * c * sn
        a22 = lam * sn * sn + c * c
        th1, th2, mu1, mu2 = y
        return [a11 * mu1 + a12 * mu2, a12 * mu1 + a22 * mu2, -W * (1 - s) * th1, -W * (1 - s) * th2]

    def det(W):
        cols = []
        for y1 in ([1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]):
            sol = scipy.integrate.solve_ivp(rhs, (1.0, 0.0), y1, args=(W,), rtol=1e-11, atol=1e-13, method="DOP853")
            cols.append(sol.y[:2, -1])
        return float(np.linalg.det(np.array(cols).T))

    grid = np.linspace(w_lo, w_hi, 61)
    vals = [det(w) for w in grid]
    for k in range(len(grid) - 1):
        if vals[k] == 0.0 or vals[k] * vals[k + 1] < 0.0:
            return scipy.optimize.brentq(det, grid[k], grid[k + 1], xtol=1e-12)
    raise AssertionError("no sign change of the shooting determinant")


def test_greenhill_constant():
    assert GREENHILL == pytest.approx(7.8373474389, rel=1e-10)
    assert GREENHILL == pytest.approx(GREENHILL_PUBLISHED, abs=5e-4)
    assert _shooting_wcr(0.16, 0.0) == pytest.approx(GREENHILL, rel=1e-8)


def test_untwisted_rod_buckles_at_greenhill():
    """tau0 = 0: |W_cr| = 7.837 within 0.2 % at n = 100.

    The discrete rod is second order in h = 1/N (clamp as a ghost edge at s = 0, edge loads at the
    edges' midpoints), so the error is C/N^2 with C of order 1 (-0.52 measured): ~5e-5 at N = 100,
    far inside the 0.2 % demanded.
    """
    r = critical_weight(RodParams(lam=0.16), 100)
    assert r.converged, r.reason
    assert abs(r.W_cr - GREENHILL) / GREENHILL < 2e-3
    assert abs(r.W_cr - GREENHILL_PUBLISHED) / GREENHILL_PUBLISHED < 2e-3
    assert r.L_r == 1.0  # the untwisted rod is its own reference
    assert stiffness_eigenvalues(RodParams(lam=0.16), 0.0, 100)[0] == pytest.approx(1.0)  # K(0) = D
    assert r.max_asymmetry < 1e-7  # conservative load: K symmetric to round-off
    # The mode bends about the easy axis e_y: at psi0 = 0 the centreline moves along e_x = e_X.
    d = r.mode_displacement
    assert np.max(np.abs(d[:, 0])) == pytest.approx(1.0, rel=1e-9)
    assert np.max(np.abs(d[:, 1])) < 1e-6
    assert np.max(np.abs(d[:, 2])) < 1e-6  # no axial part at the straight state
    assert d[0] == pytest.approx(np.zeros(3))
    assert np.argmax(r.mode_lateral) == len(r.mode_lateral) - 1  # largest at the tip
    json.dumps(r.to_dict())


def test_second_order_convergence():
    errs = [critical_weight(RodParams(lam=0.16), n, reference=False).W_cr - GREENHILL for n in (25, 50, 100)]
    orders = [math.log(abs(errs[k] / errs[k + 1])) / math.log(2.0) for k in range(2)]
    assert all(1.8 < p < 2.2 for p in orders), orders


@pytest.fixture(scope="module")
def sweep():
    """Discrete W_cr (n = 100) and the continuum one for two lambdas and three twists."""
    out = {}
    for lam in (0.0022, 0.16):
        for tw in (0.0, 180.0, 360.0):
            rod = RodParams(lam=lam, eta=1.0, twist_deg=tw)
            out[lam, tw] = (critical_weight(rod, 100), _bvp(rod))
    return out


def test_discrete_matches_continuum_for_twisted_rods(sweep):
    for (lam, tw), (r, w_bvp) in sweep.items():
        assert r.converged, r.reason
        assert abs(r.W_cr - w_bvp) / w_bvp < 5e-3, (lam, tw, r.W_cr, w_bvp)


def test_lr_grows_with_twist_and_more_for_small_lambda(sweep):
    for lam in (0.0022, 0.16):
        lr = [sweep[lam, tw][0].L_r for tw in (0.0, 180.0, 360.0)]
        assert lr[0] == 1.0
        assert lr[0] < lr[1] < lr[2], (lam, lr)
        # The continuum ratio says the same, and the discrete one agrees with it.
        lr_bvp = [(sweep[lam, tw][1] / GREENHILL) ** (1 / 3) for tw in (0.0, 180.0, 360.0)]
        assert lr_bvp[0] < lr_bvp[1] < lr_bvp[2]
        assert np.allclose(lr, lr_bvp, rtol=2e-3)
    for tw in (180.0, 360.0):
        assert sweep[0.0022, tw][0].L_r > sweep[0.16, tw][0].L_r > 1.0


def test_shooting_agrees_with_discrete_and_bvp(sweep):
    r, w_bvp = sweep[0.0022, 360.0]
    w_shoot = _shooting_wcr(0.0022, 360.0)
    assert w_shoot == pytest.approx(w_bvp, rel=1e-6)
    assert abs(r.W_cr - w_shoot) / w_shoot < 5e-3


def test_eta_leaves_wcr_unchanged():
    """eta changes only the twist block of the elastic part D.

    At the straight state a twist of any vertex turns everything beyond it about e_Z, along which
    every load acts, so the load part A has no twist rows or columns: GJ sets eigenvalues that do
    not move with W. Checked on the matrix itself and on W_cr.
    """
    for lam in (0.0022, 0.16):
        a = critical_weight(RodParams(lam=lam, eta=0.675, twist_deg=360), 100, reference=False)
        b = critical_weight(RodParams(lam=lam, eta=5.0, twist_deg=360), 100, reference=False)
        assert abs(a.W_cr - b.W_cr) / b.W_cr < 1e-9, (lam, a.W_cr, b.W_cr)
    D, A, _ = straight_stiffness(RodParams(lam=0.0022, eta=0.675, twist_deg=360), 40)
    twist = np.arange(A.shape[0]) % 3 == 2
    # Zero up to the differencing round-off of the elastic part, ~eps |D q| / FD_STEP ~ 1e-10 max D.
    assert np.abs(A[twist]).max() < 1e-9 * D.max()


def test_psi0_is_a_rigid_rotation():
    rod = RodParams(lam=0.0022, twist_deg=180)
    a = critical_weight(rod, 50, reference=False)
    b = critical_weight(rod, 50, psi0_deg=30.0, reference=False)
    assert b.W_cr == pytest.approx(a.W_cr, rel=1e-9)


def test_stability_changes_sign_at_wcr():
    # K(W) = D - W A exactly (the inextensible straight state does not change with W), so the
    # lowest eigenvalue relative to D is 1 - W / W_cr.
    rod = RodParams(lam=0.0022, twist_deg=360)
    r = critical_weight(rod, 40)
    assert stiffness_eigenvalues(rod, 0.99 * r.W_cr, 40)[0] == pytest.approx(0.01, rel=1e-6)
    assert stiffness_eigenvalues(rod, 1.01 * r.W_cr, 40)[0] == pytest.approx(-0.01, rel=1e-6)


@pytest.mark.parametrize("rod", [RodParams(lam=0.16), RodParams(lam=0.0022, eta=0.675, twist_deg=360)],
                         ids=["untwisted", "ribbon-360"])
def test_post_buckling_supercritical(rod):
    n = 50
    b = critical_weight(rod, n)
    ratios = (0.95, 1.01, 1.04, 1.1)
    pb = post_buckling(rod, [f * b.W_cr for f in ratios], n=n, buckling=b)
    below, p101, p104, p110 = pb.points
    for p in pb.points:
        assert p.converged, p.reason
        assert p.stable, (p.W_ratio, p.lowest_eigenvalue)
    assert below.tip_deflection < 1e-6 and not below.bent  # just below W_cr it stays straight
    assert p110.tip_deflection > 0.05 and p110.bent  # just beyond, it is bent
    # Pitchfork: tip ~ C sqrt(W/W_cr - 1), so 4x the excess load doubles the deflection.
    assert p104.tip_deflection / p101.tip_deflection == pytest.approx(2.0, rel=0.08)
    assert 0.42 < pb.sqrt_exponent < 0.55
    assert pb.supercritical
    assert pb.bent_result() is p110.result


def test_post_buckled_tip_matches_the_continuum():
    """The discrete bent state converges to the continuum's: solve_bvp, started from the discrete
    state at the same |W| / |W_cr| (its own W_cr), lands within ~1e-3 of its tip at N = 50
    (second order: 4x closer at N = 100)."""
    from dersim.solvers.bvp import solve_bvp
    from dersim.loads import LoadBody
    from dersim.scene import Scene

    rod = RodParams(lam=0.16)
    n = 50
    b = critical_weight(rod, n, reference=False)
    p = post_buckling(rod, [1.1 * b.W_cr], n=n, buckling=b).points[0]
    rb = solve_bvp(Scene(rod=rod, loads=(LoadBody.weight(-1.1 * GREENHILL),)), initial=p.result, continuation=1)
    assert rb.converged
    tip_bvp = float(np.hypot(*rb.tip[:2]))
    assert tip_bvp > 0.5  # the continuum stays on the bent branch
    assert abs(p.tip_deflection - tip_bvp) / tip_bvp < 1e-2


def test_post_buckling_by_newton_agrees():
    # Newton from the pushed straight state may fall back onto it (Newton does not care about
    # stability); the stability check then leaves it along its unstable mode, to the same bent state.
    rod = RodParams(lam=0.16)
    n = 30
    b = critical_weight(rod, n)
    pb = post_buckling(rod, [0.95 * b.W_cr, 1.1 * b.W_cr], n=n, method="newton", buckling=b)
    below, above = pb.points
    assert below.converged and above.converged
    assert below.tip_deflection < 1e-6
    assert above.tip_deflection > 0.05 and above.stable
    relaxed = post_buckling(rod, [1.1 * b.W_cr], n=n, buckling=b).points[0]
    assert above.tip_deflection == pytest.approx(relaxed.tip_deflection, rel=1e-5)


def test_no_buckling_below_w_max():
    r = critical_weight(RodParams(lam=0.16), 20, w_max=5.0)
    assert not r.converged
    assert "w_max" in r.reason
    assert math.isnan(r.W_cr)


@pytest.mark.parametrize("kwargs", [dict(n=3), dict(n=20.5), dict(w_max=-1.0), dict(count=0)])
def test_bad_arguments(kwargs):
    n = kwargs.pop("n", 20)
    with pytest.raises(ValueError):
        critical_weight(RodParams(), n, **kwargs)


def test_bad_post_buckling_arguments():
    rod = RodParams(lam=0.16)
    with pytest.raises(ValueError):
        post_buckling(rod, [-1.0], n=20)
    with pytest.raises(ValueError):
        post_buckling(rod, [8.0], n=20, method="bvp")
    with pytest.raises(ValueError):
        critical_weight(RodParams(kx0=1.0), 20)
