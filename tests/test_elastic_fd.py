"""Forces are minus the gradient of the energy: central differences in float64.

Each elastic term (stretching, bending, twisting) is checked on its own and all together, on a
random bent and twisted rod with natural curvature, for every node coordinate and edge angle.
The reference frames of a perturbed copy are parallel-transported from the base state, as the
solver does, so the finite difference sees the same energy function as the analytic gradient.
"""

import numpy as np
import pytest
import warp as wp

from dersim import RodParams, Scene
from dersim.elastic.forces import eval_forces_kernel
from dersim.rod import RodBatch, rod_coeffs, RodCoeffs, straight_state

N = 7
EPS = 1.0e-6


def _batch(scene, states, term):
    batch = RodBatch([scene] * len(states), N, states)
    c = rod_coeffs(scene, N)
    if term != "all":
        keep = {"stretch": "ea", "bend": ("ei_x", "ei_y"), "twist": "gj"}[term]
        keep = (keep,) if isinstance(keep, str) else keep
        for name in ("ea", "ei_x", "ei_y", "gj"):
            if name not in keep:
                setattr(c, name, 0.0)
    batch.coeffs = wp.array([c] * len(states), dtype=RodCoeffs)
    return batch


def _evaluate(batch):
    count = batch.count
    energy = wp.zeros(count, dtype=wp.float64)
    ones = wp.ones(count, dtype=wp.float64)
    wp.launch(eval_forces_kernel, dim=count,
              inputs=[N, batch.coeffs, batch.state, ones, batch.table_cd, batch.table_cl, 1, 0, energy])
    return energy.numpy()


@pytest.mark.parametrize("term", ["stretch", "bend", "twist", "all"])
@pytest.mark.parametrize("seed", [0, 1])
def test_forces_are_minus_energy_gradient(term, seed):
    rng = np.random.default_rng(seed)
    scene = Scene(RodParams(lam=0.3, eta=0.7, twist_deg=200.0, kx0=0.5, ky0=-0.8), psi0_deg=20.0)
    st = straight_state(scene, N)
    st.x[1:] += rng.normal(scale=0.3 / N, size=(N, 3))
    st.theta += rng.normal(scale=0.5, size=N)
    base_batch = _batch(scene, [st], term)
    _evaluate(base_batch)  # adapts the frames to the bent rod
    base = base_batch.host_states()[0]
    f = base_batch.state.f.numpy()
    q = base_batch.state.q.numpy()

    copies, analytic = [], []
    for i in range(1, N + 1):
        for k in range(3):
            for sign in (1.0, -1.0):
                c = base.copy()
                c.x[i, k] += sign * EPS
                copies.append(c)
            analytic.append(-f[i, k])
    for j in range(N):
        for sign in (1.0, -1.0):
            c = base.copy()
            c.theta[j] += sign * EPS
            copies.append(c)
        analytic.append(-q[j])
    energy = _evaluate(_batch(scene, copies, term))
    fd = (energy[0::2] - energy[1::2]) / (2.0 * EPS)
    analytic = np.array(analytic)
    scale = np.max(np.abs(analytic))
    assert scale > 1e-3  # the configuration really is loaded by this term
    # Central differences: truncation ~ EPS^2 |E'''| and round-off ~ 1e-16 |E| / EPS, both far
    # below 1e-6 of the largest force here.
    assert np.max(np.abs(fd - analytic)) / scale < 1e-6
