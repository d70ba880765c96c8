"""Terminal loads at the free end: a fixed-frame moment and a fixed-frame force."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dersim.params import check_vec3


@dataclass(frozen=True)
class LoadTipMoment:
    """A moment ``M`` (fixed frame) at ``s = L``: ``m(L) = M``. The paper's case is ``(0, 1.2, 0)``."""

    moment: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "moment", check_vec3("tip moment", self.moment))

    def magnitude(self) -> float:
        return float(np.linalg.norm(self.moment))


@dataclass(frozen=True)
class LoadTipForce:
    """A dead force ``P`` (fixed frame) at ``s = L``: ``n(L) = P``."""

    force: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "force", check_vec3("tip force", self.force))

    def magnitude(self) -> float:
        return float(np.linalg.norm(self.force))


# --- kernel side -------------------------------------------------------------------------------
import warp as wp  # noqa: E402


@wp.func
def tip_moment_edge_force(moment: wp.vec3d, e: wp.vec3d):
    """Force couple ``+-F`` on the last edge's nodes equivalent to the moment's bending part.

    A moment ``M`` turns the edge ``e = |e| t``; the virtual work of the rotation ``t x dt`` is
    ``M.(t x dt) = dt.(M x t)``, so ``F = (M x t)/|e|`` at the tip node and ``-F`` at the other;
    the twisting part ``M.t`` acts on the edge angle.
    """
    le = wp.length(e)
    return wp.cross(moment, e / le) / le
