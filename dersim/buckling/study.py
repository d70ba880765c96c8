"""Convergence of the discrete critical weight with N against the continuum's."""

from __future__ import annotations

import math
import time

from dersim.buckling.critical import GREENHILL, critical_weight
from dersim.params import RodParams
from dersim.solvers.bvp import critical_weight_bvp

__all__ = ["convergence_study"]


def convergence_study(rod: RodParams, ns=(16, 32, 64, 128, 256), *, psi0_deg: float = 0.0, device=None) -> dict:
    """``|W_cr|`` of the discrete rod for each ``n`` against ``critical_weight_bvp``.

    Returns a dict: ``W_bvp``, ``bvp_time_s`` and ``rows`` of ``n, W_cr, rel_error, order, L_r,
    L_r_bvp, wall_time_s, converged`` (``order`` the observed order between consecutive ``n``).
    """
    t0 = time.perf_counter()
    W_bvp = critical_weight_bvp(rod, psi0_deg=psi0_deg)
    t_bvp = time.perf_counter() - t0
    untwisted = rod.untwisted()
    W_bvp0 = GREENHILL if untwisted == rod and rod.uniform else critical_weight_bvp(untwisted)
    rows = []
    prev = None
    for n in ns:
        r = critical_weight(rod, n, psi0_deg=psi0_deg, device=device)
        err = (r.W_cr - W_bvp) / W_bvp
        order = math.nan
        if prev is not None and err != 0.0 and prev[1] != 0.0:
            order = math.log(abs(prev[1]) / abs(err)) / math.log(n / prev[0])
        rows.append(dict(n=n, W_cr=r.W_cr, rel_error=err, order=order, L_r=r.L_r,
                         L_r_bvp=(W_bvp / W_bvp0) ** (1.0 / 3.0), wall_time_s=r.wall_time_s, converged=r.converged))
        prev = (n, err)
    return dict(rod=rod, W_bvp=W_bvp, bvp_time_s=t_bvp, rows=rows)
