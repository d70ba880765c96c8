"""The result type shared by the relaxation and the BVP, and the quantities the paper reports."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import find_peaks

__all__ = ["Result", "curvature_nodes", "bending_moment"]

# A local maximum of k_t counts as a curvature node when it stands out from its surroundings by
# this fraction of the largest k_t (scipy's peak prominence); smaller wiggles are not nodes.
NODE_PROMINENCE = 0.05


def curvature_nodes(s: np.ndarray, kappa_t: np.ndarray, prominence: float = NODE_PROMINENCE) -> np.ndarray:
    """Arclengths of the curvature nodes: local maxima of ``k_t(s)`` (``physics.md`` section 5).

    An end counts when ``k_t`` falls away from it (the root often; the tip only when a terminal
    moment holds curvature there). A maximum counts only if its prominence exceeds
    ``prominence * max(k_t)``, so a uniform arc has no nodes.
    """
    s = np.asarray(s, dtype=float)
    k = np.asarray(kappa_t, dtype=float)
    if k.size < 3 or not np.all(np.isfinite(k)):
        return np.zeros(0)
    kmax = float(np.max(k))
    if kmax <= 0.0:
        return np.zeros(0)
    threshold = prominence * kmax
    # Candidates: interior local maxima, and an end that k_t falls away from.
    candidates = [i for i in range(1, k.size - 1) if k[i] > k[i - 1] and k[i] >= k[i + 1]]
    if k[0] > k[1]:
        candidates.insert(0, 0)
    if k[-1] > k[-2]:
        candidates.append(k.size - 1)
    peaks = [i for i in candidates if _prominence(k, i) > threshold]
    return s[np.array(peaks, dtype=int)]


def _prominence(k: np.ndarray, i: int) -> float:
    """How far ``k_t`` must fall from ``k[i]`` before rising above it again.

    Each side is followed to the first higher value; a side that reaches the end of the rod
    first does not bound the peak (the end is no lower ground to measure against), so a peak
    beside the free end counts by its inward side. A global maximum counts by its larger drop.
    """
    drops, bounded = [], []
    for side in (k[:i][::-1], k[i + 1:]):
        higher = np.nonzero(side > k[i])[0]
        seg = side[: higher[0]] if higher.size else side
        drops.append(k[i] - seg.min() if seg.size else 0.0)
        bounded.append(bool(higher.size))
    if any(bounded):
        return min(d for d, b in zip(drops, bounded) if b)
    return max(drops)


def bending_moment(root_moment: np.ndarray, clamp_frame: np.ndarray) -> float:
    """``Mbar = sqrt((m(0).e_x(0))^2 + (m(0).e_y(0))^2)``, the twisting part excluded."""
    m = np.asarray(root_moment, dtype=float)
    return float(np.hypot(m @ clamp_frame[0], m @ clamp_frame[1]))


@dataclass
class Result:
    """A static equilibrium (or the best state a solver reached) and its reported quantities.

    Arrays are numpy; ``s`` is the arclength (``L = 1``) where each field lives.

    Attributes
    ----------
    method : str
        ``"dr"`` (dynamic relaxation of the discrete rod) or ``"bvp"``.
    converged : bool
        Whether the stopping criterion was met. A result with ``converged = False`` is the last
        state reached, never a solution.
    reason : str
        Why the solver stopped, in words.
    iterations : int
        Pseudo-time steps (DR) or Newton iterations summed over continuation (BVP).
    residual : float
        DR: the largest nodal force or moment imbalance over the load scale per node.
        BVP: the largest relative residual of the collocation.
    wall_time_s : float
    n : int
        DR: number of edges. BVP: number of mesh nodes.
    s_nodes, positions : (P,), (P, 3)
        Centreline points.
    s_frames, frames : (Q,), (Q, 3, 3)
        Material frames; ``frames[k]`` has rows ``e_x, e_y, e_z``.
    s, kx, ky, twist, kappa_t : (K,)
        Curvatures about ``e_x`` and ``e_y``, twist rate, and ``k_t = sqrt(kx^2 + ky^2)``.
    psi : (Q,)
        Local incidence ``atan2(-c21, c11)`` at ``s_frames``, radians.
    root_force, root_moment : (3,)
        Internal force ``n(0)`` and moment ``m(0)`` at the clamp (fixed frame).
    root_bending_moment : float
        ``Mbar``.
    drag : float
        ``D``, the aerodynamic force along ``e_X``.
    tip : (3,)
        ``r(L)``.
    curvature_nodes : (J,)
        Arclengths of the local maxima of ``k_t``.
    max_strain : float
        Largest edge strain (DR; zero for the inextensible BVP).
    """

    method: str
    converged: bool
    reason: str
    iterations: int
    residual: float
    wall_time_s: float
    n: int
    s_nodes: np.ndarray
    positions: np.ndarray
    s_frames: np.ndarray
    frames: np.ndarray
    s: np.ndarray
    kx: np.ndarray
    ky: np.ndarray
    twist: np.ndarray
    kappa_t: np.ndarray
    psi: np.ndarray
    root_force: np.ndarray
    root_moment: np.ndarray
    root_bending_moment: float
    drag: float
    tip: np.ndarray
    curvature_nodes: np.ndarray
    max_strain: float
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready: arrays become lists (``extra``, the solvers' internal state, is left out)."""
        out = {}
        for name in self.__dataclass_fields__:
            if name == "extra":
                continue
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                value = value.tolist()
            elif isinstance(value, (np.floating, np.integer, np.bool_)):
                value = value.item()
            out[name] = value
        out["kappa_t"] = out.pop("kappa_t")
        return out

    def summary(self) -> str:
        status = "converged" if self.converged else "NOT converged"
        nodes = ", ".join(f"{v:.3f}" for v in self.curvature_nodes) or "none"
        return (
            f"{self.method} n={self.n}: {status} ({self.reason}) after {self.iterations} iterations, "
            f"residual {self.residual:.2e}, {self.wall_time_s:.3f} s\n"
            f"  root bending moment Mbar = {self.root_bending_moment:.6f}\n"
            f"  drag D = {self.drag:.6f}\n"
            f"  tip = ({self.tip[0]:.6f}, {self.tip[1]:.6f}, {self.tip[2]:.6f})\n"
            f"  curvature nodes at s = {nodes}\n"
            f"  largest strain = {self.max_strain:.2e}"
        )
