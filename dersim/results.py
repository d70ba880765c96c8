"""What every solver returns: the equilibrium, its status, and the quantities the paper reports."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, fields

import numpy as np

__all__ = ["Status", "Stability", "Stage", "Result", "curvature_nodes", "bending_moment", "jsonable"]

# A local maximum of k_t counts as a curvature node when it stands out from its surroundings by
# this fraction of the largest k_t (its prominence); smaller wiggles are not nodes.
NODE_PROMINENCE = 0.05


class Status(enum.Enum):
    """Why a solver stopped."""

    CONVERGED = "converged"  # the residual fell below the tolerance
    FLOOR = "floor"  # the residual reached its float64 floor, above the tolerance asked: exact to round-off
    MAX_ITER = "max_iter"  # the iteration cap came first
    DIVERGED = "diverged"  # the state blew up (non-finite, or a vertex turning by more than a resolved rod can)
    FAILED = "failed"  # the method could not go on (Newton's continuation stalled, the BVP's own status)

    @property
    def converged(self) -> bool:
        return self in (Status.CONVERGED, Status.FLOOR)


# The two kinds of stability verdict (solvers.stability), in the words every report uses.
KIND_WORDS = {
    "energy": "a minimum of the potential energy (conservative loads: the inertia of the stiffness)",
    "divergence": ("no real eigenvalue of the stiffness at or below zero (static, divergence); flutter not "
                   "assessed (it needs the plant's inertia and the flow's damping)"),
}


@dataclass
class Stability:
    """The stability of an equilibrium, from the low end of its stiffness (``solvers.stability``).

    Attributes
    ----------
    stable : bool or None
        No unstable mode; ``None`` when the verdict is unresolved (a Krylov estimate whose
        residual leaves the sign of an eigenvalue open, on a rod too large to assemble).
    unstable_modes : int
        Eigenvalues of the scaled stiffness below ``-tolerance`` (real ones, for ``kind =
        "divergence"``; for a symmetric stiffness: its negative inertia, by Sylvester's law).
    neutral_modes : int
        Eigenvalues within ``tolerance`` of zero (e.g. the free turn of an isotropic bent column
        about the vertical): neither stable nor unstable directions, never pushed along.
    lowest_eigenvalue : float
        The lowest eigenvalue (real part) of ``D^-1/2 K D^-1/2``, ``D = l (EI)`` the rod's elastic
        diagonal: 1 for an unloaded rod, below 1 as the loads soften it, negative past a loss of
        stability; it does not depend on N.
    kind : str
        ``"energy"`` (conservative loads: a minimum of the potential energy) or ``"divergence"``
        (flow or a fixed-direction tip moment: no real eigenvalue at or below zero; flutter not
        assessed).
    tolerance : float
        The neutral tolerance, derived from the eigenvalues' error (docs/stability.md).
    det_sign : int or None
        The sign of ``det K`` (independent of any scaling), when known.
    method : str
        How it was found.
    exact : bool
        Whether the counts come from every eigenvalue (an assembled stiffness) rather than from
        converged Ritz values.
    resolved : bool
        Whether there is a verdict (``stable`` is not ``None``).
    mode : ndarray, shape (N, 3), optional
        The unstable mode pushed along (strains), when there is one.
    modes : ndarray, shape (k, N, 3), optional
        The lowest eigenvectors found (strains): the start of a neighbouring state's check.
    """

    stable: bool | None
    unstable_modes: int
    lowest_eigenvalue: float
    method: str
    exact: bool
    mode: np.ndarray | None = None
    neutral_modes: int = 0
    kind: str = "energy"
    tolerance: float = 0.0
    det_sign: int | None = None
    modes: np.ndarray | None = field(default=None, repr=False)

    @property
    def resolved(self) -> bool:
        return self.stable is not None

    def words(self) -> str:
        """The verdict in words, as the summary prints it."""
        if not self.resolved:
            head = "stability UNRESOLVED"
        elif self.stable:
            head = "stable"
        else:
            head = f"UNSTABLE ({self.unstable_modes} unstable mode{'s' if self.unstable_modes != 1 else ''})"
        neutral = f", {self.neutral_modes} neutral mode{'s' if self.neutral_modes != 1 else ''}" if self.neutral_modes else ""
        return f"{head}{neutral} [{self.kind}: {KIND_WORDS[self.kind]}]"

    def to_dict(self) -> dict:
        return {"stable": self.stable, "stability_resolved": self.resolved, "stability_kind": self.kind,
                "unstable_modes": self.unstable_modes, "neutral_modes": self.neutral_modes,
                "lowest_stiffness_eigenvalue": self.lowest_eigenvalue, "neutral_tolerance": self.tolerance,
                "det_sign": self.det_sign, "stability_method": self.method, "unstable_modes_exact": self.exact,
                "flutter_assessed": False if self.kind == "divergence" else None}


@dataclass
class Stage:
    """One stage of a solve (a relaxation, a Newton solve at one N, a stability check...)."""

    name: str
    wall_time_s: float
    iterations: int = 0

    def to_dict(self) -> dict:
        return {"stage": self.name, "wall_time_s": self.wall_time_s, "iterations": self.iterations}


def curvature_nodes(s: np.ndarray, kappa_t: np.ndarray, prominence: float = NODE_PROMINENCE) -> np.ndarray:
    """Arclengths of the curvature nodes: local maxima of ``k_t(s)`` (docs/physics.md, "Dimensionless groups and outputs").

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
    candidates = list(np.nonzero((k[1:-1] > k[:-2]) & (k[1:-1] >= k[2:]))[0] + 1)
    if k[0] > k[1]:
        candidates.insert(0, 0)
    if k[-1] > k[-2]:
        candidates.append(k.size - 1)
    peaks = [i for i in candidates if _prominence(k, i) > threshold]
    return s[np.array(peaks, dtype=int)]


def _prominence(k: np.ndarray, i: int) -> float:
    """How far ``k_t`` must fall from ``k[i]`` before rising above it again.

    Each side is followed to the first higher value; a side that reaches the end of the rod
    first does not bound the peak, so a peak beside the free end counts by its inward side. A
    global maximum counts by its larger drop.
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


def bending_moment(root_moment: np.ndarray, clamp_frame: np.ndarray):
    """``Mbar = sqrt((m(0).e_x(0))^2 + (m(0).e_y(0))^2)``, the twisting part excluded: a float for one
    moment ``(3,)`` and frame ``(3, 3)``, an array for stacks ``(..., 3)`` and ``(..., 3, 3)``."""
    m = np.asarray(root_moment, dtype=float)
    F = np.asarray(clamp_frame, dtype=float)
    out = np.hypot(np.einsum("...j,...j->...", m, F[..., 0, :]), np.einsum("...j,...j->...", m, F[..., 1, :]))
    return float(out) if out.ndim == 0 else out


def jsonable(v):
    """``v`` with numpy values, enums and dataclasses turned into JSON types (non-finite floats: None)."""
    if hasattr(v, "to_dict"):
        return jsonable(v.to_dict())
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, enum.Enum):
        return v.value
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if np.isfinite(v) else None
    return v


class _CurvatureNodes:
    """``Result.curvature_nodes``: as given, or found from ``s`` and ``kappa_t`` when first read (a
    sweep writes a thousand rows that never read them; finding them costs a tenth of a millisecond
    a rod)."""

    def __set_name__(self, owner, name):
        self.slot = "_" + name

    def __get__(self, obj, objtype=None):
        if obj is None:
            return None  # the dataclass default: not given
        value = obj.__dict__.get(self.slot)
        if value is None:
            value = curvature_nodes(obj.s, obj.kappa_t)
            obj.__dict__[self.slot] = value
        return value

    def __set__(self, obj, value):
        obj.__dict__[self.slot] = None if value is None else np.asarray(value, dtype=float)


@dataclass
class Result:
    """A static equilibrium (or the last state a solver reached) and its reported quantities.

    Arrays are numpy; ``s`` is the arclength (``L = 1``) where each field lives.

    Attributes
    ----------
    method : str
        ``"dr"``, ``"newton"`` or ``"bvp"``.
    status : Status
        Why the solver stopped; ``converged`` is ``status.converged``. A result that did not
        converge is the last state reached, never a solution.
    reason : str
        The same in words, with what the solver did on the way (fallbacks, escapes).
    iterations : int
        Pseudo-time steps plus Newton steps (BVP: Newton iterations over its continuation).
    residual : float
        The discrete rod's largest moment imbalance per unit length over the load scale
        (``rod.forces``); the BVP's largest relative collocation residual.
    floor : float
        The residual's estimated float64 floor (discrete rod; 0 for the BVP).
    tol : float
        The tolerance asked.
    wall_time_s : float
        Every stage of the solve, escapes and stability checks included (``stages``).
    n : int
        Edges of the discrete rod; mesh nodes of the BVP.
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
        Arclengths of the local maxima of ``k_t`` (``curvature_nodes``; found from ``s`` and
        ``kappa_t`` when first read, unless given).
    max_strain : float
        Largest axial strain of an edge (round-off: the discrete rod is inextensible; 0 for the BVP).
    max_turn_deg : float
        The largest turn of the discrete rod at a vertex, ``2 atan(l k_t / 2)`` in degrees: above 30 deg
        the rod is under-resolved (``notes`` then says so, with the N that would resolve it).
    scene : Scene
        What was solved.
    state : RodState, optional
        The discrete rod's strains (a warm start for another solve).
    stability : Stability, optional
        From the low end of the stiffness spectrum (discrete rod).
    error_estimate : float, optional
        A Richardson estimate of the relative error in ``Mbar`` and ``D`` (accuracy mode).
    stages : list of Stage
    notes : list of str
        What happened on the way, for a reader (escapes from unstable equilibria, refinements).
    unstable_equilibrium : dict, optional
        The unstable equilibrium found first, when the one returned was relaxed from it.
    mode_hint : ndarray, shape (N, 3), optional
        Where the stability check's Krylov iteration starts: the warm start's lowest mode, or the
        relaxation's last velocity.
    """

    method: str
    status: Status
    reason: str
    iterations: int
    residual: float
    floor: float
    tol: float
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
    max_strain: float
    curvature_nodes: np.ndarray = _CurvatureNodes()
    max_turn_deg: float = 0.0
    scene: object = None
    state: object = None
    stability: Stability | None = None
    error_estimate: float | None = None
    stages: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    unstable_equilibrium: dict | None = None
    bvp: object = None  # the BVP's own solution object (method "bvp")
    mode_hint: np.ndarray | None = field(default=None, repr=False)

    @property
    def converged(self) -> bool:
        return self.status.converged

    @property
    def stable(self) -> bool | None:
        return None if self.stability is None else self.stability.stable

    def add_stage(self, name: str, seconds: float, iterations: int = 0) -> None:
        self.stages.append(Stage(name, float(seconds), int(iterations)))
        self.wall_time_s += float(seconds)

    def to_dict(self) -> dict:
        """JSON-ready: every field (arrays as lists), the stability keys at the top level, the
        scene that was solved, the per-stage times. The state and the BVP object are left out."""
        out = {}
        for f in fields(self):
            if f.name in ("state", "bvp", "stability", "mode_hint"):
                continue
            out[f.name] = jsonable(getattr(self, f.name))
        out["converged"] = self.converged
        if self.stability is not None:
            out.update(jsonable(self.stability.to_dict()))
        else:
            out.update(stable=None, stability_kind=None, unstable_modes=None, neutral_modes=None,
                       lowest_stiffness_eigenvalue=None)
        return out

    def summary(self) -> str:
        status = "converged" if self.converged else "NOT converged"
        nodes = ", ".join(f"{v:.3f}" for v in self.curvature_nodes) or "none"
        lines = [
            f"{self.method} n={self.n}: {status} ({self.reason}) after {self.iterations} iterations, "
            f"residual {self.residual:.2e}, {self.wall_time_s:.3f} s",
            f"  root bending moment Mbar = {self.root_bending_moment:.6f}",
            f"  drag D = {self.drag:.6f}",
            f"  tip = ({self.tip[0]:.6f}, {self.tip[1]:.6f}, {self.tip[2]:.6f})",
            f"  curvature nodes at s = {nodes}",
        ]
        if self.stability is not None:
            st = self.stability
            lines.append(f"  {st.words()}")
            lines.append(f"  lowest scaled stiffness eigenvalue {st.lowest_eigenvalue:.4g}, neutral tolerance "
                         f"{st.tolerance:.1e} ({st.method})")
        if self.error_estimate is not None:
            lines.append(f"  estimated relative error in Mbar and D: {self.error_estimate:.1e}")
        lines += [f"  note: {note}" for note in self.notes]
        return "\n".join(lines)
