"""The exact stiffness operator (``rod.tangent``, ``solvers.stiffness.Stiffness``).

``K v`` is a hand linearisation of the force sweeps. It is held to three independent facts:

* central differences of ``G`` converge to it at second order in their step (their error falls
  100-fold for a 10-fold smaller step, so what they converge to is ``K``), and a fourth-order
  difference stencil agrees with it to 1e-10 relative;
* for conservative loads ``K`` is the Hessian of the total potential, symmetric to round-off
  (the differences are symmetric only to their own error, about 1e-10);
* ``K^T w`` is the transpose of the assembled ``K`` to round-off.
"""

import numpy as np
import pytest

from dersim import AeroLaw, LoadAero, LoadBody, LoadTipForce, LoadTipMoment, RodParams, Scene
from dersim.rod.forces import Evaluator
from dersim.rod.model import RodModel
from dersim.solvers.stiffness import Stiffness, jacobian_fd

N = 14
RNG = np.random.default_rng(2026)

SCENES = {
    "weight and dead tip force, natural curvature": Scene(
        RodParams(lam=0.3, eta=0.7, twist_deg=200, kx0=0.5), 20.0,
        (LoadBody((0.3, -1.0, -2.0)), LoadTipForce((0.5, 0.2, -1.0)))),
    "ribbon in flow with weight and tip moment": Scene(
        RodParams(lam=0.05, eta=0.7, twist_deg=300), 30.0,
        (LoadBody.weight(-1.5), LoadAero(10.0, AeroLaw.ribbon()), LoadTipMoment((0.2, 1.0, 0.1)))),
    "ribbon in flow, the flow-normal lift axis": Scene(
        RodParams(lam=0.05, eta=0.7, twist_deg=300), 30.0,
        (LoadBody.weight(-1.5), LoadAero(10.0, AeroLaw.ribbon(lift_axis="flow-normal")),
         LoadTipMoment((0.2, 1.0, 0.1)))),
    "circular rod in flow": Scene(
        RodParams(lam=1.0, eta=1.2, twist_deg=100, section="circular"), 60.0, (LoadAero(20.0, AeroLaw.circular()),)),
}
CONSERVATIVE = "weight and dead tip force, natural curvature"


def _state(n=N, scale=1.5):
    return RNG.normal(0.0, scale, (1, n, 3))


def _fd(model, q, eps, order=2):
    """``-dG/dq`` by central differences of step ``eps`` (second order) or Richardson's fourth-order
    combination of steps ``eps`` and ``2 eps``."""
    ev = Evaluator(model)
    if order == 2:
        return -jacobian_fd(ev, q, eps=eps)[0]
    return -(4.0 * jacobian_fd(ev, q, eps=eps)[0] - jacobian_fd(ev, q, eps=2 * eps)[0]) / 3.0


@pytest.mark.parametrize("name", list(SCENES))
def test_central_differences_converge_to_the_operator_at_second_order(name):
    model = RodModel.build([SCENES[name]], N)
    q = _state()
    K = Stiffness(model, q).dense()[0]
    scale = np.abs(K).max()
    errors = [np.abs(_fd(model, q, eps) - K).max() / scale for eps in (1e-2, 1e-3)]
    # error = c eps^2: a 10-fold smaller step gives a 100-fold smaller error (within 30 %)
    assert 70.0 < errors[0] / errors[1] < 130.0
    # a fourth-order stencil (truncation ~eps^4, round-off ~1e-16 / eps) pins K to 1e-10
    assert np.abs(_fd(model, q, 1e-3, order=4) - K).max() / scale < 1e-10


@pytest.mark.parametrize("name", list(SCENES))
def test_products_agree_with_the_assembled_matrix_and_its_transpose(name):
    model = RodModel.build([SCENES[name]], N)
    op = Stiffness(model, _state())
    K = op.dense()[0]
    V = RNG.normal(size=(5, N, 3))
    KV = op.matvec(V, np.zeros(5, dtype=int)).reshape(5, -1)
    KTV = op.rmatvec(V, np.zeros(5, dtype=int)).reshape(5, -1)
    flat = V.reshape(5, -1)
    assert np.abs(KV - flat @ K.T).max() < 1e-13 * np.abs(KV).max()
    assert np.abs(KTV - flat @ K).max() < 1e-13 * np.abs(KTV).max()


def test_conservative_stiffness_is_symmetric_to_round_off():
    # The Hessian of the potential (weight and a dead tip force); the flow's is not symmetric.
    for name, symmetric in ((CONSERVATIVE, True), ("ribbon in flow with weight and tip moment", False)):
        model = RodModel.build([SCENES[name]], N)
        K = Stiffness(model, _state()).dense()[0]
        asym = np.abs(K - K.T).max() / np.abs(K).max()
        assert (asym < 1e-13) if symmetric else (asym > 1e-3)
        assert bool(model.symmetric[0]) == symmetric


def test_tabulated_law_is_linearised_with_its_table():
    # A user's C_D(psi), C_L(psi) are read from a table with linear interpolation: the operator uses
    # the table's own slopes, so it matches small central differences (that stay inside a cell).
    law = AeroLaw.custom(lambda p: 1.0 + 0.3 * np.cos(p) ** 2, lambda p: 0.5 * np.sin(2 * p))
    model = RodModel.build([Scene(RodParams(lam=0.2, eta=1.2, twist_deg=100), 60.0, (LoadAero(20.0, law),))], N)
    q = _state()
    K = Stiffness(model, q).dense()[0]
    assert np.abs(_fd(model, q, 1e-7) - K).max() / np.abs(K).max() < 1e-7


def test_clamp_turn_is_the_derivative_in_psi0():
    sc = SCENES["ribbon in flow with weight and tip moment"]
    q = _state()
    op = Stiffness(RodModel.build([sc], N), q)
    eps = 1e-4
    G = [Evaluator(RodModel.build([sc.with_(psi0_deg=sc.psi0_deg + np.degrees(s))], N))(q)[0] for s in (eps, -eps)]
    fd = (G[0] - G[1]) / (2 * eps)
    assert np.abs(op.clamp_turn() - fd).max() < 1e-7 * np.abs(fd).max()


def test_a_batch_of_states_and_vectors_is_the_same_as_one_at_a_time():
    scenes = list(SCENES.values())
    model = RodModel.build(scenes, N)
    q = np.concatenate([_state() for _ in scenes])
    together = Stiffness(model, q)
    V = RNG.normal(size=(2 * len(scenes), N, 3))
    states = np.repeat(np.arange(len(scenes)), 2)
    KV = together.matvec(V, states)
    for c, sc in enumerate(scenes):
        alone = Stiffness(RodModel.build([sc], N), q[c:c + 1])
        np.testing.assert_allclose(alone.G[0], together.G[c], rtol=0, atol=1e-14 * np.abs(alone.G).max())
        np.testing.assert_allclose(alone.matvec(V[states == c], [0, 0]), KV[states == c], rtol=1e-13, atol=1e-13)


def test_an_operator_linearised_again_after_set_scenes_is_a_fresh_one():
    """A kept operator follows the model's rods: after ``set_scenes`` moves a rod's rigidity and turns
    its flow on, ``update`` gives the scaling, the kind of loads and the products of an operator
    built afresh (a continuation in a rigidity or from zero flow relies on it)."""
    still = Scene(RodParams(lam=0.3, eta=0.7, twist_deg=200), 20.0, (LoadBody.weight(-2.0),))
    moved = Scene(RodParams(lam=0.6, eta=0.7, twist_deg=200), 20.0,
                  (LoadBody.weight(-2.0), LoadAero(10.0, AeroLaw.ribbon())))
    model = RodModel.build([still], N)
    q = _state()
    kept = Stiffness(model, q)
    assert kept.symmetric[0]
    model.set_scenes([moved])
    kept.update(q)
    fresh = Stiffness(model, q)
    assert not kept.symmetric[0]
    np.testing.assert_array_equal(kept.diagonal, fresh.diagonal)
    v = RNG.normal(size=(1, N, 3))
    np.testing.assert_allclose(kept.matvec(v), fresh.matvec(v), rtol=0, atol=1e-13 * np.abs(fresh.matvec(v)).max())
