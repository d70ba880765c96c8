"""The discrete rod's state: its vertex strains, from which everything else follows."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dersim.rod.model import rest_strains, vertex_arclength
from dersim.scene import Scene

__all__ = ["RodState"]


@dataclass
class RodState:
    """A rod's strains ``q (N, 3)``: ``kx, ky, tw`` per unit length at vertices ``s_i = i / N``.

    With the clamp and the edge length ``1/N`` they fix the centreline and the frames
    (``rod.kinematics``). A state does not depend on the clamp's incidence: turning the clamp about
    ``e_Z`` turns the whole rod rigidly with the same strains, which makes a state the natural warm
    start along a sweep in ``psi0``.
    """

    q: np.ndarray

    def __post_init__(self):
        self.q = np.array(self.q, dtype=float).reshape(-1, 3)

    @property
    def n(self) -> int:
        return self.q.shape[0]

    def copy(self) -> "RodState":
        return RodState(self.q.copy())

    @classmethod
    def straight(cls, scene: Scene, n: int) -> "RodState":
        """The stress-free rod (naturally twisted and curved): strains at their rest values."""
        return cls(rest_strains(scene.rod, n))

    def resampled(self, n: int) -> "RodState":
        """The same strains on a rod of ``n`` edges: a cubic spline in arclength through the vertices.

        Interpolating the strains, not the centreline, keeps a thin ribbon's stiff curvature smooth:
        a centreline's interpolation error would go into every direction of curvature, and the stiff
        axis (``(EI)_x = 1/lambda``) turns it into large forces.
        """
        if n == self.n:
            return self.copy()
        if self.n % n == 0:  # a coarser rod of the same family: its vertices are every (N/n)-th of these
            return RodState(self.q[:: self.n // n].copy())
        from scipy.interpolate import CubicSpline  # scipy.interpolate: a tenth of a second of start-up
        s_old = vertex_arclength(self.n)
        s_new = vertex_arclength(n)
        if self.n >= 4:
            return RodState(CubicSpline(s_old, self.q, axis=0)(s_new))
        return RodState(np.stack([np.interp(s_new, s_old, self.q[:, k]) for k in range(3)], axis=1))
