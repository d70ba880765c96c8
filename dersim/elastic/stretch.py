"""Stretching energy: a stiff penalty that keeps the rod nearly inextensible.

``E_s = 1/2 EA |e_bar| (|e| / |e_bar| - 1)^2`` per edge, so ``dE_s/de = EA eps e/|e|`` with the
strain ``eps = |e|/|e_bar| - 1``. The stiffness ``EA`` is chosen by the solver (``relax.py``)
so that the strain stays far below the discretisation error; results report the largest strain.
"""

import warp as wp


@wp.func
def stretch_energy(e: wp.vec3d, rest: wp.float64, ea: wp.float64):
    eps = wp.length(e) / rest - wp.float64(1.0)
    return wp.float64(0.5) * ea * rest * eps * eps


@wp.func
def stretch_gradient(e: wp.vec3d, rest: wp.float64, ea: wp.float64):
    """``dE_s/de`` for the edge vector ``e``."""
    le = wp.length(e)
    eps = le / rest - wp.float64(1.0)
    return e * (ea * eps / le)
