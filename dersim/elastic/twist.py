"""Twisting energy at a vertex, with natural twist.

The integrated twist between edges ``i-1`` and ``i`` is ``m = theta_i - theta_{i-1} + m_ref``,
where the reference twist ``m_ref`` is the angle from the parallel-transported reference
director of edge ``i-1`` to that of edge ``i`` (Bergou et al. 2010, section 6). Its rest value is
``tau0 l`` (``tau0`` the natural twist per unit length, ``l`` the Voronoi length)::

    E_t = GJ / (2 l) (m - tau0 l)^2

The reference twist moves with the vertex's edges (Bergou 2010, Eq. 9): with time-parallel
reference frames, ``d m_ref/da = kb / (2 |a|)`` and ``d m_ref/db = kb / (2 |b|)``, for the edge
vectors ``a = e^{i-1}`` and ``b = e^i``.
"""

import warp as wp


@wp.func
def twist_energy(m: wp.float64, l: wp.float64, gj: wp.float64, tau0: wp.float64):
    dm = m - tau0 * l
    return wp.float64(0.5) * gj * dm * dm / l


@wp.func
def twist_moment(m: wp.float64, l: wp.float64, gj: wp.float64, tau0: wp.float64):
    """``dE_t/dm``: the twisting moment carried by the vertex."""
    return gj * (m - tau0 * l) / l
