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
    """A state of another resolution with the same strains: a start for the rod at ``n`` edges.

    The old rod's curvatures and twist at its vertices are interpolated (a cubic spline in arc
    length) to the new vertices and the new rod is built from them (``state_from_strains``).
    Interpolating the centreline instead puts its error into every direction of curvature; for
    a thin ribbon the stiff axis (``(EI)_x = 1/lambda``, 2e5 times the easy one) turns that
    error into forces far from equilibrium, and Newton from there lost the branch (measured:
    the flexible ribbon at tau0 = 480 deg, psi0 = 30 deg from 16 to 32 edges). Built from the
    strains, the new rod's stiff curvature is the old one's, smoothly resampled, and what does
    not match (the tip moves by O(h^2)) is in the soft directions that Newton corrects cheaply.
    """
    if state.n == n:
        return state.copy()
    from scipy.interpolate import CubicSpline

    from dersim.postprocess import vertex_strains

    s_old, kx, ky, twist = vertex_strains(scene, state)
    s_new = vertex_arclength(n)
    strains = np.stack([kx, ky, twist], axis=1)
    if state.n >= 4:
        new = CubicSpline(s_old, strains, axis=0)(s_new)
    else:
        new = np.stack([np.interp(s_new, s_old, strains[:, k]) for k in range(3)], axis=1)
    return state_from_strains(scene, new[:, 0], new[:, 1], new[:, 2])


def state_from_strains(scene: Scene, kx, ky, twist, lengths=None) -> RodStateHost:
    """The discrete rod whose vertex strains are ``kx, ky, twist`` (per unit length), from the clamp.

    The exact inverse of ``postprocess.vertex_strains`` (the kernels' definitions, ``bend.py``);
    see ``build_from_strains``. Edges have their rest length ``1/N`` unless ``lengths`` is given.
    """
    kx, ky, twist = (np.asarray(a, dtype=float)[None] for a in (kx, ky, twist))
    x, theta, ref1, tang = build_from_strains(scene.clamp_frame()[None], kx, ky, twist,
                                              None if lengths is None else np.asarray(lengths, dtype=float)[None])
    return RodStateHost(x[0], theta[0], ref1[0], tang[0], np.zeros(kx.shape[1]))


def build_from_strains(clamp, kx, ky, twist, lengths=None, device=None):
    """Rods rebuilt from their vertex strains, a batch at once: arrays ``(B, N)``, clamps ``(B, 3, 3)``.

    At vertex ``i`` with Voronoi length ``l`` and twist ``m = l twist``, the vertex directors are
    the previous edge's turned by ``(1 - w) m`` (``w = 1/2``; at the clamp vertex, ``w = 1``); the
    curvature binormal ``kb = l (kx D1 + ky D2)`` fixes the turn to the next edge, by
    ``2 atan(|kb| / 2)`` about ``kb``, which carries the vertex directors along; the edge's own
    directors are those turned by ``w m``. Reference frames are space-parallel (zero reference
    twist), so ``theta`` is the running sum of ``m``. Returns ``x (B, N+1, 3)``, ``theta``,
    ``ref1`` and ``tang``. One Warp thread per rod, on ``device`` (Warp's default if ``None``).
    """
    kx = np.ascontiguousarray(kx, dtype=float)
    B, n = kx.shape
    if lengths is None:
        lengths = np.full((B, n), 1.0 / n)
    dev = wp.get_device(device)
    clamp = np.ascontiguousarray(clamp, dtype=float)
    x = wp.zeros(B * (n + 1), dtype=wp.vec3d, device=dev)
    theta = wp.zeros(B * n, dtype=wp.float64, device=dev)
    ref1 = wp.zeros(B * n, dtype=wp.vec3d, device=dev)
    tang = wp.zeros(B * n, dtype=wp.vec3d, device=dev)
    flat = lambda a: wp.array(np.ascontiguousarray(a, dtype=float).reshape(-1), dtype=wp.float64, device=dev)  # noqa: E731
    wp.launch(_build_kernel, dim=B, device=dev,
              inputs=[n, wp.array(clamp[:, 0], dtype=wp.vec3d, device=dev), wp.array(clamp[:, 1], dtype=wp.vec3d, device=dev),
                      wp.array(clamp[:, 2], dtype=wp.vec3d, device=dev), flat(kx), flat(ky), flat(twist), flat(lengths)],
              outputs=[x, theta, ref1, tang])
    return (x.numpy().reshape(B, n + 1, 3), theta.numpy().reshape(B, n), ref1.numpy().reshape(B, n, 3),
            tang.numpy().reshape(B, n, 3))


@wp.func
def _turn(v: wp.vec3d, axis: wp.vec3d, c: wp.float64, s: wp.float64):
    """``v`` turned about the unit ``axis`` by the angle of cosine ``c`` and sine ``s`` (Rodrigues)."""
    return v * c + wp.cross(axis, v) * s + axis * (wp.dot(axis, v) * (wp.float64(1.0) - c))


@wp.kernel
def _build_kernel(n: int, clamp_d1: wp.array(dtype=wp.vec3d), clamp_d2: wp.array(dtype=wp.vec3d),
                  clamp_t: wp.array(dtype=wp.vec3d), kx: wp.array(dtype=wp.float64), ky: wp.array(dtype=wp.float64),
                  twist: wp.array(dtype=wp.float64), lengths: wp.array(dtype=wp.float64),
                  x: wp.array(dtype=wp.vec3d), theta: wp.array(dtype=wp.float64), ref1: wp.array(dtype=wp.vec3d),
                  tang: wp.array(dtype=wp.vec3d)):
    b = wp.tid()
    h = wp.float64(1.0) / wp.float64(n)
    d1 = clamp_d1[b]
    d2 = clamp_d2[b]
    t = clamp_t[b]
    ref = clamp_d1[b]
    pos = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    x[b * (n + 1)] = pos
    angle = wp.float64(0.0)
    for i in range(n):
        k = b * n + i
        l = h
        w = wp.float64(0.5)
        if i == 0:
            l = wp.float64(0.5) * h
            w = wp.float64(1.0)
        m = l * twist[k]
        a = (wp.float64(1.0) - w) * m
        A1 = d1 * wp.cos(a) + d2 * wp.sin(a)
        A2 = d2 * wp.cos(a) - d1 * wp.sin(a)
        kb = (A1 * kx[k] + A2 * ky[k]) * l
        size = wp.length(kb)
        if size > wp.float64(0.0):
            axis = kb / size
            # The turn phi = 2 atan(|kb| / 2): cos phi = (4 - |kb|^2) / (4 + |kb|^2), sin phi = 4 |kb| / (4 + |kb|^2).
            q = wp.float64(4.0) + size * size
            c = (wp.float64(4.0) - size * size) / q
            s = wp.float64(4.0) * size / q
            t = _turn(t, axis, c, s)
            A1 = _turn(A1, axis, c, s)
            A2 = _turn(A2, axis, c, s)
            ref = _turn(ref, axis, c, s)
        bm = w * m
        d1 = A1 * wp.cos(bm) + A2 * wp.sin(bm)
        d2 = A2 * wp.cos(bm) - A1 * wp.sin(bm)
        angle += m
        theta[k] = angle
        ref1[k] = ref
        tang[k] = t
        pos = pos + t * lengths[k]
        x[b * (n + 1) + i + 1] = pos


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
        self.table_cd, self.table_cl = law_tables(self.scenes, dev)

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


def law_tables(scenes, device):
    """The user drag and lift tables of a batch as device arrays (one law per batch; a batch
    mixing custom laws is split by the caller), or one-element placeholders."""
    table_cd = np.zeros(1)
    table_cl = np.zeros(1)
    for sc in scenes:
        aero = sc.load(LoadAero)
        if aero is not None and aero.law.is_table:
            table_cd, table_cl = aero.law.table()
            break
    return wp.array(table_cd, dtype=wp.float64, device=device), wp.array(table_cl, dtype=wp.float64, device=device)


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


def vertex_lengths(n: int) -> np.ndarray:
    """The Voronoi length of each vertex: ``h``, and ``h/2`` at the clamp vertex."""
    l = np.full(n, 1.0 / n)
    l[0] = 0.5 / n
    return l


def edge_arclength(n: int) -> np.ndarray:
    return (np.arange(n) + 0.5) / n


__all__ = [
    "RodBatch", "RodCoeffs", "RodArrays", "RodStateHost", "rod_coeffs", "straight_state",
    "resample_state", "state_from_strains", "build_from_strains", "rotate_state", "state_arrays", "voronoi_weights", "vertex_arclength", "vertex_lengths", "edge_arclength",
    "HAS_BODY", "HAS_AERO", "HAS_TIP_FORCE", "HAS_TIP_MOMENT", "AERO_TABLE", "STRETCH_FACTOR",
]
