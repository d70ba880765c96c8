"""Coarse-to-fine starts: the rod rebuilt from its strains (rod.state_from_strains)."""

import numpy as np
import pytest

from dersim.params import CASES
from dersim.postprocess import edge_frames, vertex_strains
from dersim.rod import resample_state, state_from_strains, straight_state, vertex_lengths
from dersim.solve import solve
from dersim.sweep import SweepPoint, scene_for


def _scene(name, twist, psi0):
    case = CASES[name]
    return scene_for(case, SweepPoint(name, twist, psi0, case.cauchy))


def test_state_from_strains_inverts_vertex_strains():
    # Random strains -> rod -> strains must come back to round-off: the construction is the exact
    # inverse of the kernels' discrete definitions, not an approximation of them.
    rng = np.random.default_rng(3)
    sc = _scene("flexible-ribbon", 360.0, 30.0)
    n = 40
    kx, ky = rng.normal(0.0, 2.0, n), rng.normal(0.0, 5.0, n)
    twist = sc.rod.tau0 + rng.normal(0.0, 3.0, n)
    st = state_from_strains(sc, kx, ky, twist)
    _, kx2, ky2, tw2 = vertex_strains(sc, st)
    assert np.max(np.abs(kx2 - kx)) < 1e-11
    assert np.max(np.abs(ky2 - ky)) < 1e-11
    assert np.max(np.abs(tw2 - twist)) < 1e-11
    assert np.max(np.abs(np.linalg.norm(np.diff(st.x, axis=0), axis=1) * n - 1.0)) < 1e-13


def test_straight_rod_rebuilt_exactly():
    sc = _scene("flexible-ribbon", 720.0, 0.0)
    st = straight_state(sc, 24)
    _, kx, ky, tw = vertex_strains(sc, st)
    again = state_from_strains(sc, kx, ky, tw)
    assert np.max(np.abs(again.x - st.x)) < 1e-14
    assert np.max(np.abs(again.theta - st.theta)) < 1e-12


def test_resample_keeps_the_equilibrium_frames():
    # Same N: the rebuilt rod of an equilibrium has its frames to round-off; to 2N and back
    # the shape moves by the O(h^2) interpolation error only.
    sc = _scene("flexible-ribbon", 360.0, 45.0)
    r = solve(sc, 32, method="newton", check_stability=False)
    st = r.extra["dr_state"]
    _, kx, ky, tw = vertex_strains(sc, st)
    rebuilt = state_from_strains(sc, kx, ky, tw)
    assert max(np.max(np.abs(a - b)) for a, b in zip(edge_frames(st), edge_frames(rebuilt))) < 1e-12
    back = resample_state(resample_state(st, sc, 64), sc, 32)
    assert np.max(np.abs(back.x - st.x)) < 1e-3


@pytest.mark.parametrize("n", [32, 64])
def test_thin_twisted_ribbon_climbs_the_ladder_by_newton(n):
    # Measured before the strain-based resampling: the flexible ribbon at tau0 = 480 deg,
    # psi0 = 30 deg lost its branch from 16 to 32 edges and needed 8e4 (N = 32) and 3e5
    # (N = 64) FIRE steps of the fallback. Now each level is a few Newton steps.
    sc = _scene("flexible-ribbon", 480.0, 30.0)
    r = solve(sc, n, method="newton", check_stability=False)
    assert r.converged
    assert "fallback" not in r.extra
    assert r.extra["newton_steps"] < 20
    assert r.extra["fire_steps"] < 3e4  # the coarse start's own relaxation (13018 steps at N = 16), no fallback


def test_strain_step_is_the_linearisation_of_the_nodal_step():
    # Newton's correction dq (nodes and edge angles) and its image in strain coordinates must
    # agree to first order, or Newton would lose its quadratic convergence: compare dS with
    # central differences of the strains of the state moved along dq by the nodes.
    from dersim import newton as nw

    sc = _scene("flexible-ribbon", 360.0, 45.0)
    n = 24
    st = solve(sc, n, method="newton", check_stability=False).extra["dr_state"]
    rng = np.random.default_rng(7)
    dq = np.column_stack([rng.normal(0.0, 1e-2 / n, (n, 3)), rng.normal(0.0, 1e-2, n)])
    clamp = sc.clamp_frame()
    S, dS, length, dlength = nw._strain_step(st.x, st.theta, st.ref1, st.tang, dq, clamp)

    def strains(a):
        x, th = nw._apply(st.x, st.theta, dq, a, 1.0 / n)
        t, d1 = nw._material(x, th, st.ref1, st.tang)
        out = nw._frame_strains(t, d1, clamp, S[2] * vertex_lengths(n))
        out[2] /= vertex_lengths(n)
        return out

    eps = 1e-4
    fd = (strains(eps) - strains(-eps)) / (2 * eps)
    assert np.max(np.abs(fd - dS)) < 1e-5 * np.max(np.abs(dS))
    assert np.max(np.abs(strains(0.0) - S)) < 1e-9
    # Edge lengths: the nodal step's stretch, to first order.
    e = np.diff(st.x, axis=0)
    de = np.diff(np.vstack([np.zeros(3), dq[:, :3]]), axis=0)
    fd_len = (np.linalg.norm(e + eps * de, axis=1) - np.linalg.norm(e - eps * de, axis=1)) / (2 * eps)
    assert np.max(np.abs(fd_len - dlength)) < 1e-8 * np.max(np.abs(dlength)) + 1e-15
