"""What the discrete rod can resolve: the turn one edge may carry.

A refused input raises ``ValueError`` with one line that names ``n``, what is out of range, and the
smallest ``n`` that works.
"""

from __future__ import annotations

import math

from dersim.scene import Scene

__all__ = ["check_resolution", "min_edges", "MAX_TURN_PER_EDGE_DEG", "turn_note"]

# The largest turn one edge may carry: of the natural twist, of the natural curvature, and (reported,
# not refused) of the deformed rod. Measured in docs/stability.md ("Resolution"): the errors of Mbar, D
# and W_cr against the continuum grow like the square of the twist per edge, 0.2-0.9 % at 30 deg,
# 1-2 % at 45 deg and 4-10 % at 90 deg; far beyond, the discrete rod's answer is aliasing.
MAX_TURN_PER_EDGE_DEG = 30.0


def min_edges(scene: Scene) -> int:
    """The fewest edges that resolve the scene's natural twist and curvature."""
    rod = scene.rod
    bend_deg = math.degrees(math.hypot(rod.kx0, rod.ky0))
    return max(2, math.ceil(max(abs(rod.twist_deg), bend_deg) / MAX_TURN_PER_EDGE_DEG - 1e-9))


def check_resolution(scene: Scene, n: int) -> None:
    """Refuse a rod whose edges carry more natural twist or curvature than ``MAX_TURN_PER_EDGE_DEG``."""
    rod = scene.rod
    twist = abs(rod.twist_deg) / n
    bend = math.degrees(math.hypot(rod.kx0, rod.ky0)) / n
    for what, per_edge in (("natural twist", twist), ("natural curvature", bend)):
        if per_edge > MAX_TURN_PER_EDGE_DEG + 1e-9:
            raise ValueError(f"n = {n} gives {per_edge:.4g} deg of {what} per edge, above the "
                             f"{MAX_TURN_PER_EDGE_DEG:g} deg the discrete rod resolves; use n >= {min_edges(scene)}")


def turn_note(max_turn_deg: float, curvature: float) -> str | None:
    """A note for a result whose deformed rod turns more per vertex than the limit, or ``None``.

    ``curvature`` estimates the rod's largest continuum curvature (per unit length): a vertex of
    Voronoi length ``l`` turns by ``2 atan(l k / 2)`` under the moment that bends the continuum to
    ``k (1 + (l k / 2)^2)``, so that is the curvature a finer rod would see.
    """
    if max_turn_deg <= MAX_TURN_PER_EDGE_DEG:
        return None
    need = math.ceil(math.degrees(curvature) / MAX_TURN_PER_EDGE_DEG)
    return (f"under-resolved: a vertex turns by {max_turn_deg:.3g} deg (more than {MAX_TURN_PER_EDGE_DEG:g}); "
            f"its errors are then above 1 % (docs/stability.md); use n >= {need}")


