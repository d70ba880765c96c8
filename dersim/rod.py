"""The discrete rod: its immutable model (coefficients) and its state, laid out for batches.

A batch holds ``B`` rods of ``N`` edges each, sweep points side by side, so that one kernel
launch relaxes all of them (one thread per rod). Rod ``b`` owns nodes ``b (N+1) ... b (N+1) + N``
and edges ``b N ... b N + N - 1`` of the flat arrays.

Discretisation (``physics.md`` section 7). Nodes ``x_0..x_N`` at ``s_i = i h``, ``h = 1/N``;
edge ``j`` joins ``x_j`` and ``x_{j+1}``; vertex ``i`` (``0 <= i < N``) joins edge ``i-1`` and edge
``i``. The clamp is a fixed ghost edge: ``x_0 = 0`` is held and vertex 0 joins the clamp tangent
``e_Z`` (with the clamp frame as its material frame) to edge 0, over the half Voronoi length
``h/2``, so the clamp condition ``r'(0) = e_Z`` sits at ``s = 0`` and not half an edge away.
Every other vertex has Voronoi length ``h``; the free end carries no vertex.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from dersim.loads import LoadAero, LoadBody, LoadTipForce, LoadTipMoment
from dersim.loads.aero import TABLE_SIZE
from dersim.params import Scene

wp.set_module_options({"enable_backward": False})

# Load flags (bit mask per rod): a term absent from a scene costs nothing in the kernels.
HAS_BODY = 1
HAS_AERO = 2
HAS_TIP_FORCE = 4
HAS_TIP_MOMENT = 8
AERO_TABLE = 16

# Stretching stiffness as a multiple of the largest rigidity over h^2. With EA ~ EI/h^2 the
# strain under a tension T is ~ T h^2 / EI: it falls at second order with the bending error, and
# the tangential masses it implies stay of the order of the stiff bending ones. Larger factors
# shrink the strain and slow the relaxation (measured in docs/).
STRETCH_FACTOR = 1.0


@wp.struct
class RodCoeffs:
    """Per-rod coefficients (dimensionless, ``L = 1``, ``(EI)_y = 1``)."""

    h: wp.float64  # rest edge length 1/N
    ei_x: wp.float64  # (EI)_x = 1/lambda
    ei_y: wp.float64  # (EI)_y = 1
    gj: wp.float64  # GJ = 1/eta
    ea: wp.float64  # stretching stiffness (penalty)
    tau0: wp.float64  # natural twist per unit length [rad]
    kx0: wp.float64  # natural curvatures
    ky0: wp.float64
    clamp_d1: wp.vec3d  # e_x(0)
    clamp_d2: wp.vec3d  # e_y(0)
    body: wp.vec3d  # body force per unit length
    cauchy: wp.float64  # C_Y
    cd_cos: wp.float64  # C_D = cd_cos |cos psi| + cd_const
    cd_const: wp.float64
    cl_sin2: wp.float64  # C_L = cl_sin2 sin(2 psi)
    tip_force: wp.vec3d
    tip_moment: wp.vec3d
    flags: int
    load_norm: wp.float64  # load scale per unit length, for the residual


@wp.struct
class RodArrays:
    """The state of a batch of rods (flat arrays) and the solver's per-DOF masses."""

    x: wp.array(dtype=wp.vec3d)  # node positions, shape [B (N+1)]
    v: wp.array(dtype=wp.vec3d)  # pseudo-velocities
    f: wp.array(dtype=wp.vec3d)  # nodal forces (elastic + external)
    theta: wp.array(dtype=wp.float64)  # edge angles from the reference frame, shape [B N]
    omega: wp.array(dtype=wp.float64)  # their pseudo-velocities
    q: wp.array(dtype=wp.float64)  # generalised forces (moments about the tangent)
    ref1: wp.array(dtype=wp.vec3d)  # reference director a1 of each edge
    tang: wp.array(dtype=wp.vec3d)  # unit tangent that ref1 is adapted to
    d1: wp.array(dtype=wp.vec3d)  # material director e_x
    d2: wp.array(dtype=wp.vec3d)  # material director e_y
    mref: wp.array(dtype=wp.float64)  # reference twist at each vertex
    rest: wp.array(dtype=wp.float64)  # rest length of each edge's stretching penalty
    mass: wp.array(dtype=wp.mat33d)  # fictitious mass block of each node
    minv: wp.array(dtype=wp.mat33d)  # its inverse
    inertia: wp.array(dtype=wp.float64)  # fictitious inertia of each edge angle


def rod_coeffs(scene: Scene, n: int, *, stretch_factor: float = STRETCH_FACTOR) -> RodCoeffs:
    """Pack a scene's rod and loads into the kernel's per-rod coefficients."""
    rod = scene.rod
    h = 1.0 / n
    c = RodCoeffs()
    c.h = h
    c.ei_x = rod.ei_x
    c.ei_y = rod.ei_y
    c.gj = rod.gj
    c.ea = stretch_factor * max(rod.ei_x, rod.ei_y, rod.gj) / h**2
    c.tau0 = rod.tau0
    c.kx0 = rod.kx0
    c.ky0 = rod.ky0
    frame = scene.clamp_frame()
    c.clamp_d1 = wp.vec3d(*frame[0])
    c.clamp_d2 = wp.vec3d(*frame[1])
    flags = 0
    body = scene.load(LoadBody)
    c.body = wp.vec3d(*(body.force if body else (0.0, 0.0, 0.0)))
    if body is not None:
        flags |= HAS_BODY
    aero = scene.load(LoadAero)
    c.cauchy, c.cd_cos, c.cd_const, c.cl_sin2 = 0.0, 0.0, 0.0, 0.0
    if aero is not None and aero.cauchy > 0.0:
        flags |= HAS_AERO
        c.cauchy = aero.cauchy
        c.cd_cos, c.cd_const, c.cl_sin2 = aero.law.cd_cos, aero.law.cd_const, aero.law.cl_sin2
        if aero.law.is_table:
            flags |= AERO_TABLE
    tip_f = scene.load(LoadTipForce)
    c.tip_force = wp.vec3d(*(tip_f.force if tip_f else (0.0, 0.0, 0.0)))
    if tip_f is not None:
        flags |= HAS_TIP_FORCE
    tip_m = scene.load(LoadTipMoment)
    c.tip_moment = wp.vec3d(*(tip_m.moment if tip_m else (0.0, 0.0, 0.0)))
    if tip_m is not None:
        flags |= HAS_TIP_MOMENT
    c.flags = flags
    c.load_norm = scene.load_scale()
    return c


@dataclass
class RodStateHost:
    """One rod's state as numpy arrays (what a warm start or a result keeps)."""

    x: np.ndarray  # (N+1, 3)
    theta: np.ndarray  # (N,)
    ref1: np.ndarray  # (N, 3)
    tang: np.ndarray  # (N, 3)
    mref: np.ndarray  # (N,)

    @property
    def n(self) -> int:
        return self.theta.shape[0]

    def copy(self) -> "RodStateHost":
        return RodStateHost(*(a.copy() for a in (self.x, self.theta, self.ref1, self.tang, self.mref)))


def straight_state(scene: Scene, n: int) -> RodStateHost:
    """The stress-free straight rod along ``e_Z``, naturally twisted: ``theta_j = tau0 s_{j+1/2}``.

    Reference frames are the clamp frame carried along the straight rod, so the twist lives in
    the edge angles and every reference twist is zero.
    """
    h = 1.0 / n
    x = np.zeros((n + 1, 3))
    x[:, 2] = np.arange(n + 1) * h
    theta = scene.rod.tau0 * (np.arange(n) + 0.5) * h
    frame = scene.clamp_frame()
    ref1 = np.tile(frame[0], (n, 1))
    tang = np.tile([0.0, 0.0, 1.0], (n, 1))
    return RodStateHost(x, theta, ref1, tang, np.zeros(n))


def resample_state(state: RodStateHost, scene: Scene, n: int) -> RodStateHost:
    """A state of another resolution with the same centreline and twist (coarse-to-fine starts)."""
    if state.n == n:
        return state.copy()
    from dersim.postprocess import edge_frames

    from scipy.interpolate import CubicSpline

    s_old = np.linspace(0.0, 1.0, state.n + 1)
    s_new = np.linspace(0.0, 1.0, n + 1)
    # A cubic through the old nodes, not the polygon: on a grid that does not nest in the old
    # one, linear interpolation cuts corners unevenly and aliases the curvature, which the stiff
    # axis of a thin ribbon turns into huge forces (measured: a residual of 1e5 from 256 to 400).
    x = CubicSpline(s_old, state.x, axis=0)(s_new) if state.n >= 3 else np.stack(
        [np.interp(s_new, s_old, state.x[:, k]) for k in range(3)], axis=1)
    # Carry the material frame: interpolate the unwrapped material angle relative to a
    # space-parallel frame of the new centreline.
    d1_old, _, _ = edge_frames(state)
    out = straight_state(scene, n)
    t = x[1:] - x[:-1]
    t /= np.linalg.norm(t, axis=1)[:, None]
    # New edges that span an old vertex are chords, shorter than 1/n: rebuild the centreline from
    # the edge directions at the exact rest length, or the stiff stretching penalty would start
    # the solver far from equilibrium.
    x = np.vstack([state.x[:1], state.x[:1] + np.cumsum(t / n, axis=0)])
    out.x = x
    ref = np.empty((n, 3))
    prev_t = np.array([0.0, 0.0, 1.0])
    prev_a = scene.clamp_frame()[0]
    for j in range(n):
        prev_a = _transport(prev_a, prev_t, t[j])
        prev_a -= t[j] * (prev_a @ t[j])
        prev_a /= np.linalg.norm(prev_a)
        ref[j] = prev_a
        prev_t = t[j]
    se_old = (np.arange(state.n) + 0.5) / state.n
    se_new = (np.arange(n) + 0.5) / n
    # Material angle of the old frames relative to a space-parallel frame of the old rod.
    ref_old = np.empty((state.n, 3))
    t_old = state.x[1:] - state.x[:-1]
    t_old /= np.linalg.norm(t_old, axis=1)[:, None]
    prev_t = np.array([0.0, 0.0, 1.0])
    prev_a = scene.clamp_frame()[0]
    for j in range(state.n):
        prev_a = _transport(prev_a, prev_t, t_old[j])
        prev_a -= t_old[j] * (prev_a @ t_old[j])
        prev_a /= np.linalg.norm(prev_a)
        ref_old[j] = prev_a
        prev_t = t_old[j]
    ang = np.arctan2(np.einsum("ij,ij->i", np.cross(ref_old, d1_old), t_old), np.einsum("ij,ij->i", ref_old, d1_old))
    ang = np.unwrap(ang)
    out.theta = np.interp(se_new, se_old, ang, left=None, right=None)
    # Extrapolate linearly at the ends rather than holding the end values.
    if n > 1 and state.n > 1:
        slope0 = (ang[1] - ang[0]) / (se_old[1] - se_old[0])
        slope1 = (ang[-1] - ang[-2]) / (se_old[-1] - se_old[-2])
        lo = se_new < se_old[0]
        hi = se_new > se_old[-1]
        out.theta[lo] = ang[0] + slope0 * (se_new[lo] - se_old[0])
        out.theta[hi] = ang[-1] + slope1 * (se_new[hi] - se_old[-1])
    out.ref1 = ref
    out.tang = t
    out.mref = np.zeros(n)  # space-parallel frames: no reference twist
    return out


def rotate_state(state: RodStateHost, angle_deg: float) -> RodStateHost:
    """The state turned rigidly by ``angle_deg`` about ``e_Z`` (the clamp axis).

    A neighbour in incidence ``psi0`` turned by the change of ``psi0`` satisfies the new clamp
    exactly and carries the same elastic state; only the loads that depend on direction (the
    flow) differ, so it is the right warm start along a ``psi0`` sweep.
    """
    a = np.radians(angle_deg)
    c, s = np.cos(a), np.sin(a)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out = state.copy()
    out.x = state.x @ R.T
    out.ref1 = state.ref1 @ R.T
    out.tang = state.tang @ R.T
    return out


def _transport(v, t1, t2):
    b = np.cross(t1, t2)
    c = float(t1 @ t2)
    if c <= -1.0 + 1e-14:
        return v.copy()
    return v * c + np.cross(b, v) + b * (b @ v) / (1.0 + c)


class RodBatch:
    """``B`` rods of ``N`` edges as Warp arrays on ``device``.

    Parameters
    ----------
    scenes : sequence of Scene
    n : int
        Edges per rod.
    states : sequence of RodStateHost or None
        Starting states (warm starts); ``None`` entries start straight.
    device : str or None
        Warp device; ``None`` is Warp's default.
    """

    def __init__(self, scenes, n: int, states=None, *, device=None, stretch_factor: float = STRETCH_FACTOR):
        n = int(n)
        if n < 2:
            raise ValueError(f"n must be >= 2 edges, got {n}")
        self.scenes = list(scenes)
        self.n = n
        self.count = len(self.scenes)
        self.device = wp.get_device(device)
        states = list(states) if states is not None else [None] * self.count
        hosts = [st if st is not None else straight_state(sc, n) for sc, st in zip(self.scenes, states)]
        for st in hosts:
            if st.n != n:
                raise ValueError(f"warm-start state has {st.n} edges, the batch {n}")
        dev = self.device
        self.coeffs = wp.array([rod_coeffs(sc, n, stretch_factor=stretch_factor) for sc in self.scenes],
                               dtype=RodCoeffs, device=dev)
        self.state = state_arrays(np.stack([st.x for st in hosts]), np.stack([st.theta for st in hosts]),
                                  np.stack([st.ref1 for st in hosts]), np.stack([st.tang for st in hosts]),
                                  np.stack([st.mref for st in hosts]), dev)
        # User drag/lift tables (one law per batch; a batch mixing custom laws is split by the caller).
        table_cd = np.zeros(1)
        table_cl = np.zeros(1)
        for sc in self.scenes:
            aero = sc.load(LoadAero)
            if aero is not None and aero.law.is_table:
                table_cd, table_cl = aero.law.table()
                break
        self.table_cd = wp.array(table_cd, dtype=wp.float64, device=dev)
        self.table_cl = wp.array(table_cl, dtype=wp.float64, device=dev)

    def host_states(self) -> list[RodStateHost]:
        """Copy each rod's state back to numpy."""
        n = self.n
        s = self.state
        x = s.x.numpy().reshape(self.count, n + 1, 3)
        th = s.theta.numpy().reshape(self.count, n)
        r1 = s.ref1.numpy().reshape(self.count, n, 3)
        tg = s.tang.numpy().reshape(self.count, n, 3)
        mr = s.mref.numpy().reshape(self.count, n)
        return [RodStateHost(x[b].copy(), th[b].copy(), r1[b].copy(), tg[b].copy(), mr[b].copy())
                for b in range(self.count)]


def state_arrays(x, theta, ref1, tang, mref, device) -> RodArrays:
    """Device arrays of a batch's state from stacked numpy arrays (B, N+1, 3), (B, N), ...

    Velocities, forces and masses start at zero; ``rest`` lengths at ``1/N``.
    """
    x = np.ascontiguousarray(x, dtype=float).reshape(-1, 3)
    theta = np.ascontiguousarray(theta, dtype=float).reshape(-1)
    nn, ne = x.shape[0], theta.shape[0]
    n = ne // (nn - ne)
    s = RodArrays()
    s.x = wp.array(x, dtype=wp.vec3d, device=device)
    s.v = wp.zeros(nn, dtype=wp.vec3d, device=device)
    s.f = wp.zeros(nn, dtype=wp.vec3d, device=device)
    s.theta = wp.array(theta, dtype=wp.float64, device=device)
    s.omega = wp.zeros(ne, dtype=wp.float64, device=device)
    s.q = wp.zeros(ne, dtype=wp.float64, device=device)
    s.ref1 = wp.array(np.ascontiguousarray(ref1, dtype=float).reshape(-1, 3), dtype=wp.vec3d, device=device)
    s.tang = wp.array(np.ascontiguousarray(tang, dtype=float).reshape(-1, 3), dtype=wp.vec3d, device=device)
    s.d1 = wp.zeros(ne, dtype=wp.vec3d, device=device)
    s.d2 = wp.zeros(ne, dtype=wp.vec3d, device=device)
    s.mref = wp.array(np.ascontiguousarray(mref, dtype=float).reshape(-1), dtype=wp.float64, device=device)
    s.rest = wp.full(ne, 1.0 / n, dtype=wp.float64, device=device)
    s.mass = wp.zeros(nn, dtype=wp.mat33d, device=device)
    s.minv = wp.zeros(nn, dtype=wp.mat33d, device=device)
    s.inertia = wp.zeros(ne, dtype=wp.float64, device=device)
    return s


def voronoi_weights(n: int) -> np.ndarray:
    """Each node's share of a uniform line load: ``h`` inside, ``h/2`` at both ends."""
    w = np.full(n + 1, 1.0 / n)
    w[0] = w[-1] = 0.5 / n
    return w


def vertex_arclength(n: int) -> np.ndarray:
    """Where vertex ``i``'s curvature lives: ``s_i = i h``, the clamp vertex at ``s = 0``.

    The clamp vertex carries the root's reaction moment, so its curvature is ``m(0)/EI`` to
    second order (measured against the BVP: at ``s = h/4``, where its turning angle is centred,
    it would be a first-order sample; docs/convergence.md).
    """
    return np.arange(n) / n


def edge_arclength(n: int) -> np.ndarray:
    return (np.arange(n) + 0.5) / n


__all__ = [
    "RodBatch", "RodCoeffs", "RodArrays", "RodStateHost", "rod_coeffs", "straight_state",
    "resample_state", "rotate_state", "state_arrays", "voronoi_weights", "vertex_arclength", "edge_arclength",
    "HAS_BODY", "HAS_AERO", "HAS_TIP_FORCE", "HAS_TIP_MOMENT", "AERO_TABLE", "STRETCH_FACTOR",
]
