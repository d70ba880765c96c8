"""The discrete rod's state: its vertex strains, from which everything else follows."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dersim.rod.model import rest_strains, vertex_arclength
from dersim.scene import Scene

__all__ = ["RodState", "lagrange4", "lagrange_weights"]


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
        q = np.array(self.q, dtype=float)
        if not ((q.ndim == 2 and q.shape[1] == 3) or (q.ndim == 1 and q.size % 3 == 0)) or q.size < 6:
            raise ValueError(f"a RodState's strains must have shape (N, 3) with N >= 2 (kx, ky, tw at each "
                             f"vertex), got shape {q.shape}")
        self.q = q.reshape(-1, 3)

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
        """The same strains on a rod of ``n`` edges: piecewise cubic in arclength (``lagrange4``).

        Interpolating the strains, not the centreline, keeps a thin ribbon's stiff curvature smooth:
        a centreline's interpolation error would go into every direction of curvature, and the stiff
        axis (``(EI)_x = 1/lambda``) turns it into large forces.
        """
        if n == self.n:
            return self.copy()
        if self.n % n == 0:  # a coarser rod of the same family: its vertices are every (N/n)-th of these
            return RodState(self.q[:: self.n // n].copy())
        return RodState(lagrange4(vertex_arclength(self.n), self.q, vertex_arclength(n)))


def lagrange4(x: np.ndarray, y: np.ndarray, at: np.ndarray) -> np.ndarray:
    """``y (M, ...)`` sampled at increasing ``x (M,)``, interpolated at ``at``: the cubic through the
    four samples around each point (two on each side; the end intervals use the four end samples).

    Exact for cubics, with an error of order ``h^4`` for smooth ``y`` (a test measures it); linear
    where there are fewer than four samples. A warm start needs no smoother curve, and this costs
    tens of microseconds where a spline's module alone takes half a second to import.
    """
    x, y, at = np.asarray(x, dtype=float), np.asarray(y, dtype=float), np.asarray(at, dtype=float)
    m = x.shape[0]
    if m < 4:
        flat = y.reshape(m, -1)
        return np.stack([np.interp(at, x, flat[:, k]) for k in range(flat.shape[1])], axis=1).reshape(
            (at.shape[0],) + y.shape[1:])
    first = np.clip(np.searchsorted(x, at, side="right") - 2, 0, m - 4)
    idx = first[:, None] + np.arange(4)
    w = lagrange_weights(x[idx], at)  # (K, 4)
    return np.einsum("kj,kj...->k...", w, y[idx])


def lagrange_weights(xs, at) -> np.ndarray:
    """The weights ``w (..., m)`` of the values at the nodes ``xs (..., m)`` in the Lagrange
    polynomial through them, evaluated at ``at (...)``: ``p(at) = sum_j w_j y_j``."""
    if np.ndim(at) == 0 and np.ndim(xs) == 1:  # one point (a sweep's next incidence): in Python floats,
        at, xs = float(at), [float(x) for x in xs]  # where numpy's call overhead would be most of the cost
        w = [1.0] * len(xs)
        for j, xj in enumerate(xs):
            for k, xk in enumerate(xs):
                if k != j:
                    w[j] *= (at - xk) / (xj - xk)
        return np.array(w)
    xs, at = np.asarray(xs, dtype=float), np.asarray(at, dtype=float)
    m = xs.shape[-1]
    w = np.ones_like(xs)
    for j in range(m):
        for k in range(m):
            if k != j:
                w[..., j] *= (at - xs[..., k]) / (xs[..., j] - xs[..., k])
    return w
