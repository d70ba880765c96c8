"""The discrete rod's model: everything about a batch of rods that does not change while it relaxes.

Discretisation (docs/physics.md, "The discrete rod"). ``N`` edges of length ``h = 1/N`` join the
nodes ``x_0 = 0, ..., x_N``; edge ``j`` runs from ``x_j`` to ``x_{j+1}``. Vertex ``i`` (``0 <= i < N``)
sits at node ``x_i`` and joins edge ``i - 1`` to edge ``i``; vertex 0 joins the clamp (a fixed
ghost edge along ``e_Z`` with the clamp frame) to edge 0 over half a Voronoi length, so the clamp
condition sits at ``s = 0``. Every other vertex has Voronoi length ``h``; the free end has none.

The rod's unknowns are its strains at the vertices, ``q_i = (kx, ky, tw)`` per unit length (the
curvatures about the vertex's ``e_x`` and ``e_y`` and the twist rate); the edges keep their length
``h`` exactly (inextensible) and the centreline and frames follow from the clamp
(``rod.kinematics``). The elastic energy is then diagonal::

    E = sum_i l_i / 2 [ (EI)_x (kx_i - kx0_i)^2 + (EI)_y (ky_i - ky0_i)^2 + GJ (tw_i - tau0_i)^2 ]

A batch holds ``B`` rods of the same ``N`` side by side in flat arrays (rod ``b`` owns vertices
``b N ... b N + N - 1``) so that one launch serves all of them. The stiffnesses and rest strains
are stored per vertex and the load factors per edge, so a rod whose properties vary along its
length needs no other code.
"""

from __future__ import annotations

import contextlib
import functools
import math
import threading
from dataclasses import dataclass, field

import numpy as np
from dersim._warp import wp

from dersim.loads import LoadAero, LoadBody, LoadTipForce, LoadTipMoment
from dersim.scene import Scene

wp.set_module_options({"enable_backward": False})

__all__ = ["resolve_device", "DEFAULT_DEVICE", "vertex_length", "RodLoads", "RodArrays", "RodModel",
           "vertex_arclength", "vertex_lengths", "edge_arclength", "node_arclength", "vertex_cells", "rest_strains", "vertex_stiffness", "edge_factors",
           "check_resolution", "check_reachable", "min_edges", "turn_note", "MAX_TURN_PER_EDGE_DEG",
           "HAS_BODY", "HAS_AERO", "HAS_TIP_FORCE", "HAS_TIP_MOMENT", "AERO_TABLE", "FOLLOWER_FACTOR", "POOL_IDLE"]

# Load flags (a bit mask per rod): a load absent from a scene is never evaluated.
HAS_BODY = 1
HAS_AERO = 2
HAS_TIP_FORCE = 4
HAS_TIP_MOMENT = 8
AERO_TABLE = 16
LIFT_FLOW_NORMAL = 32  # the lift along e_z x e_n (loads.aero.AeroLaw.lift_axis)

# The aerodynamic load turns with the section: its change per radian of the edge's rotation is
# bounded by this multiple of its largest magnitude (drag ~ (1 - c31^2) |cos psi|, lift ~ sin 2 psi:
# their derivatives are at most about twice the largest value). Enters the masses' load bound.
FOLLOWER_FACTOR = 2.0


DEFAULT_DEVICE = "cpu"


def resolve_device(device=None):
    """The Warp device a solve runs on: ``device`` ("cpu", "cuda:0", ...), the CPU when ``None``.

    The CPU is the default even where a GPU exists: the kernels give each rod one thread, so one rod
    (or a few) runs faster on a CPU core than on one GPU thread; a batch of thousands of rods is what
    fills a GPU (docs/solvers.md, "Both cores"; docs/benchmarks-device.md). ``--device cuda:0`` asks for it."""
    try:
        return wp.get_device(DEFAULT_DEVICE if device is None else device)
    except (RuntimeError, ValueError) as exc:
        extra = "" if wp.get_cuda_device_count() else " (no CUDA device: no NVIDIA driver was found)"
        raise ValueError(f"device must be cpu or an available CUDA device, got {device!r}{extra}: {exc}") from None


@wp.func
def vertex_length(i: int, h: wp.float64):
    """The Voronoi length of vertex ``i``: ``h``, half of it at the clamp vertex (``vertex_lengths``)."""
    if i == 0:
        return wp.float64(0.5) * h
    return h


@wp.struct
class RodLoads:
    """One rod's clamp and loads (dimensionless, ``L = 1``, ``(EI)_y = 1``)."""

    clamp_d1: wp.vec3d  # e_x(0)
    clamp_d2: wp.vec3d  # e_y(0)
    clamp_t: wp.vec3d  # e_z(0) = e_Z
    body: wp.vec3d  # body force per unit length (fixed frame)
    cauchy: wp.float64  # C_Y
    cd_cos: wp.float64  # C_D = cd_cos |cos psi| + cd_const
    cd_const: wp.float64
    cl_sin2: wp.float64  # C_L = cl_sin2 sin(2 psi)
    tip_force: wp.vec3d
    tip_moment: wp.vec3d
    flags: int
    scale: wp.float64  # load per unit length that normalises the residual (at least 1)


@wp.struct
class RodArrays:
    """A batch's model as device arrays (what the kernels read)."""

    n: int  # edges per rod
    h: wp.float64  # edge length 1/N
    loads: wp.array(dtype=RodLoads)  # [B]
    stiffness: wp.array(dtype=wp.vec3d)  # [(EI)_x, (EI)_y, GJ] per vertex, [B N]
    rest: wp.array(dtype=wp.vec3d)  # [kx0, ky0, tau0] per vertex, [B N]
    edge_factor: wp.array(dtype=wp.vec2d)  # [width factor of the flow load, body-force factor] per edge, [B N]
    load_bound: wp.array(dtype=wp.float64)  # the masses' bound of the load stiffness at full load, per vertex [B N]
    table_cd: wp.array(dtype=wp.float64)  # a user's C_D(psi), C_L(psi) sampled (AeroLaw.custom), or one zero
    table_cl: wp.array(dtype=wp.float64)


# ---------------------------------------------------------------------------------------------
# What the discrete rod can resolve. A refused input raises ValueError with one line that names n,
# what is out of range, and the smallest n that works.
# ---------------------------------------------------------------------------------------------

# The largest turn one edge may carry: of the natural twist, of the natural curvature, and (reported,
# not refused) of the deformed rod. Measured in docs/stability.md ("Resolution", at 30, 45 and 90 deg
# per edge): the errors of Mbar, D and W_cr against the continuum grow like the square of the twist
# per edge, below 1 % at 30 deg; far beyond, the discrete rod's answer is aliasing.
MAX_TURN_PER_EDGE_DEG = 30.0


def min_edges(scene: Scene) -> int:
    """The fewest edges that resolve the scene's natural twist and curvature."""
    rod = scene.rod
    largest = max(rod.largest_twist_rate_deg(), rod.largest_curvature_deg())
    return max(2, math.ceil(largest / MAX_TURN_PER_EDGE_DEG - 1e-9))


def check_resolution(scene: Scene, n: int) -> None:
    """Refuse a rod whose edges carry more natural twist or curvature than ``MAX_TURN_PER_EDGE_DEG``."""
    rod = scene.rod
    twist = rod.largest_twist_rate_deg() / n
    bend = rod.largest_curvature_deg() / n
    for what, per_edge in (("natural twist", twist), ("natural curvature", bend)):
        if per_edge > MAX_TURN_PER_EDGE_DEG + 1e-9:
            check_reachable(scene)
            raise ValueError(f"n = {n} gives {per_edge:.4g} deg of {what} per edge, above the "
                             f"{MAX_TURN_PER_EDGE_DEG:g} deg the discrete rod resolves; use n >= {min_edges(scene)}")


def check_reachable(scene: Scene) -> None:
    """Refuse a scene whose natural twist or curvature needs more edges (``min_edges``) than one
    rod can have in this machine's memory (``solvers.solve.largest_fitting``)."""
    need = min_edges(scene)
    from dersim.solvers.solve import largest_fitting, memory_needed  # here: the solvers build on the model

    most = largest_fitting(lambda m: memory_needed("dr", m, 1), need)
    if most is not None and most < need:
        rod = scene.rod
        twist, bend = rod.largest_twist_rate_deg(), rod.largest_curvature_deg()
        what, total = ("natural twist", twist) if twist >= bend else ("natural curvature", bend)
        raise ValueError(f"{total:.4g} deg of {what} over the rod needs n >= {need:.4g} edges of at most "
                         f"{MAX_TURN_PER_EDGE_DEG:g} deg, more than one rod can have in this machine's memory "
                         f"(n <= {most}): lower the {what}")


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




def _frozen(f):
    """``f(n)`` remembered per ``n``, its arrays read-only (they are shared by every caller)."""
    @functools.lru_cache(maxsize=16)
    def kept(n: int) -> np.ndarray:
        out = f(n)
        out.setflags(write=False)
        return out

    return functools.update_wrapper(kept, f)


@_frozen
def vertex_arclength(n: int) -> np.ndarray:
    """Where vertex ``i``'s strains live: ``s_i = i h``, the clamp vertex at ``s = 0``.

    The clamp vertex carries the root's reaction moment, so its curvature is ``m(0)/EI`` to second
    order (docs/convergence.md).
    """
    return np.arange(n) / n


@_frozen
def vertex_lengths(n: int) -> np.ndarray:
    """The Voronoi length of each vertex: ``h``, and ``h/2`` at the clamp vertex."""
    l = np.full(n, 1.0 / n)
    l[0] = 0.5 / n
    return l


@_frozen
def node_arclength(n: int) -> np.ndarray:
    """The nodes' arclengths ``s = j h``, ``j = 0 .. N``."""
    return np.arange(n + 1) / n


@_frozen
def edge_arclength(n: int) -> np.ndarray:
    return (np.arange(n) + 0.5) / n


def vertex_cells(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Each vertex's Voronoi cell ``[a_i, b_i]``: ``[0, h/2]`` at the clamp, ``[s_i - h/2, s_i + h/2]`` else."""
    a = np.maximum(vertex_arclength(n) - 0.5 / n, 0.0)
    return a, edge_arclength(n)


def rest_strains(rod, n: int) -> np.ndarray:
    """``[kx0, ky0, tau0]`` at each vertex, shape ``(n, 3)``: the turn of the stress-free rod
    across the vertex's cell divided by its length. For the twist that is exact (the difference of
    the natural twist angles at the two edge midpoints); the natural curvature is its cell mean."""
    q = np.empty((n, 3))
    if rod.uniform:
        q[:] = (rod.kx0, rod.ky0, rod.tau0)
        return q
    a, b = vertex_cells(n)
    q[:, 2] = (rod.twist_angle(b) - rod.twist_angle(a)) / (b - a)
    for k, (name, uniform) in enumerate((("kappa0_x", rod.kx0), ("kappa0_y", rod.ky0))):
        q[:, k] = rod.profile.mean(name, a, b) if rod.profile.has(name) else uniform
    return q


def vertex_stiffness(rod, n: int) -> np.ndarray:
    """``[(EI)_x, (EI)_y, GJ]`` at each vertex's arclength ``s_i``, shape ``(n, 3)``."""
    if rod.uniform:
        return np.tile([rod.ei_x, rod.ei_y, rod.gj], (n, 1))
    return rod.rigidities(vertex_arclength(n))


def edge_factors(rod, n: int) -> np.ndarray:
    """``[d, w]`` per edge, shape ``(n, 2)``: the means over the edge of the profile's width factor
    (which scales the flow load) and body-force factor; ones for a uniform rod."""
    out = np.ones((n, 2))
    if rod.uniform:
        return out
    a = np.arange(n) / n
    b = a + 1.0 / n
    out[:, 0] = rod.profile.mean("d", a, b)
    out[:, 1] = rod.profile.mean("w", a, b)
    return out


class _LoadsWriter:
    """Writes the ``RodLoads`` of a batch's scenes into its device array through a numpy record
    array: on the CPU a view of the device array itself, elsewhere copied over. (Setting a Warp
    struct's fields one by one from Python and building an array of the structs made
    ``set_scenes`` of five rods take twice as long, measured: 1.6 ms against 0.8 ms.)"""

    def __init__(self, array):
        self.array = array
        self._cpu = array.device.is_cpu
        self._host = array.numpy() if self._cpu else np.zeros(array.shape[0], dtype=RodLoads.numpy_dtype())

    def write(self, scenes, whole=None, clamps=()) -> None:
        """The records of rods ``whole`` (all by default) from their scenes, and the clamp frame
        alone of rods ``clamps`` (a sweep's next incidence: nothing else of theirs changed)."""
        rec = self._host
        whole = range(len(scenes)) if whole is None else whole
        for b in whole:
            rec[b:b + 1].view(np.uint8)[:] = 0
        for b in (*clamps, *whole):
            rec[b]["clamp_d1"], rec[b]["clamp_d2"], rec[b]["clamp_t"] = scenes[b].clamp_frame()
        for b in whole:
            scene = scenes[b]
            r = rec[b]
            flags = 0
            body = scene.load(LoadBody)
            if body is not None:
                r["body"] = body.force
                flags |= HAS_BODY
            aero = scene.load(LoadAero)
            if aero is not None and aero.cauchy > 0.0:
                flags |= HAS_AERO
                r["cauchy"] = aero.cauchy
                r["cd_cos"], r["cd_const"], r["cl_sin2"] = aero.law.cd_cos, aero.law.cd_const, aero.law.cl_sin2
                if aero.law.is_table:
                    flags |= AERO_TABLE
                if aero.law.lift_axis == "flow-normal":
                    flags |= LIFT_FLOW_NORMAL
            tip_f = scene.load(LoadTipForce)
            if tip_f is not None:
                r["tip_force"] = tip_f.force
                flags |= HAS_TIP_FORCE
            tip_m = scene.load(LoadTipMoment)
            if tip_m is not None:
                r["tip_moment"] = tip_m.moment
                flags |= HAS_TIP_MOMENT
            r["flags"] = flags
            r["scale"] = scene.load_scale()
        if not self._cpu:
            self.array.assign(wp.array(rec, dtype=RodLoads, device="cpu"))


def load_stiffness_bound(scene: Scene, n: int, edge_factor: np.ndarray) -> np.ndarray:
    """A Gershgorin bound, per vertex and per unit Voronoi length, of the loads' stiffness.

    A change ``dq_k`` of the strains at vertex ``k`` turns everything beyond it about ``x_k`` by
    ``J_k dq_k`` (``|J_k| <= l_k``), which moves the loads beyond, turns those that follow the
    section (the flow) and turns vertex ``i``'s own axes. Each effect changes the moment about
    ``x_i`` by at most a lever times a load: with ``b_i = sum_{j >= i} L_j (s_j - s_i) + |P| (1 - s_i)
    + |M|`` (``L_j`` the largest possible load on edge ``j``, ``P`` and ``M`` the tip loads), the row
    of vertex ``i`` sums to at most ``l_i (2 + FOLLOWER_FACTOR) b_i``.
    """
    h = 1.0 / n
    s_edge = edge_arclength(n)
    s_vert = vertex_arclength(n)
    largest = np.zeros(n)
    body = scene.load(LoadBody)
    if body is not None:
        largest += h * body.magnitude() * edge_factor[:, 1]
    aero = scene.load(LoadAero)
    follower = 0.0
    if aero is not None and aero.cauchy > 0.0:
        largest += h * aero.bound() * edge_factor[:, 0]
        follower = FOLLOWER_FACTOR
    tip_f = scene.load(LoadTipForce)
    tip_m = scene.load(LoadTipMoment)
    # b_i = sum_{j >= i} L_j s_j - s_i sum_{j >= i} L_j, by suffix sums.
    moment_sum = np.cumsum((largest * s_edge)[::-1])[::-1]
    force_sum = np.cumsum(largest[::-1])[::-1]
    b = moment_sum - s_vert * force_sum
    if tip_f is not None:
        b += tip_f.magnitude() * (1.0 - s_vert)
    if tip_m is not None:
        b += tip_m.magnitude()
    return (2.0 + follower) * b


@dataclass
class RodModel:
    """A batch of ``B`` rods of ``N`` edges: the scenes, and their model as device arrays.

    Built once per batch of scenes and ``N`` (``RodModel.build``) and read by every solver, the
    stiffness toolkit and the measurement of results.

    Attributes
    ----------
    scenes : list of Scene
    n : int
        Edges per rod.
    device : warp.context.Device
    arrays : RodArrays
        The device arrays.
    stiffness, rest : ndarray, shape (B, N, 3)
        Host copies: ``[(EI)_x, (EI)_y, GJ]`` and ``[kx0, ky0, tau0]`` at each vertex.
    edge_factor : ndarray, shape (B, N, 2)
        Host copy: the width factor of the flow load and the body-force factor on each edge.
    load_bound : ndarray, shape (B, N)
        The loads' stiffness bound per unit Voronoi length at full load (``load_stiffness_bound``).
    symmetric : ndarray of bool, shape (B,)
        Whether the rod's loads are conservative (weight and dead tip force only): its stiffness is
        then the Hessian of a potential, symmetric.
    isotropic : ndarray of bool, shape (B,)
        Whether the rod bends as stiffly about ``e_x`` as about ``e_y`` at every vertex (a circular
        section): its bending eigenvalues can then be double.
    lease : int
        How many times the model has been lent (``lent``): what a solver learnt on it for its next
        solve (the stability check's step to stop at) holds within one lease only, so that a
        borrower's numbers do not depend on what the model solved before.
    """

    scenes: list
    n: int
    device: object
    arrays: RodArrays
    stiffness: np.ndarray
    rest: np.ndarray
    edge_factor: np.ndarray
    load_bound: np.ndarray
    symmetric: np.ndarray
    _loads: _LoadsWriter | None = field(default=None, repr=False, compare=False)
    isotropic: np.ndarray | None = field(default=None, repr=False, compare=False)
    lease: int = field(default=0, repr=False, compare=False)

    def __post_init__(self):
        if self.isotropic is None:
            self.isotropic = _isotropic(self.stiffness)

    @classmethod
    def build(cls, scenes, n: int, *, device=None) -> "RodModel":
        scenes = list(scenes)
        n = int(n)
        if n < 2:
            raise ValueError(f"n must be an integer >= 2, got {n}")
        if not scenes:
            raise ValueError("scenes must hold at least one Scene")
        for sc in scenes:
            if not isinstance(sc, Scene):
                raise ValueError(f"scenes must be Scene objects, got {type(sc).__name__}")
            check_resolution(sc, n)
        dev = resolve_device(device)
        B = len(scenes)
        stiffness = np.empty((B, n, 3))
        rest = np.empty((B, n, 3))
        edge_factor = np.empty((B, n, 2))
        bound = np.empty((B, n))
        for b, sc in enumerate(scenes):
            stiffness[b] = vertex_stiffness(sc.rod, n)
            rest[b] = rest_strains(sc.rod, n)
            edge_factor[b] = edge_factors(sc.rod, n)
            bound[b] = load_stiffness_bound(sc, n, edge_factor[b])
        arrays = RodArrays()
        arrays.n = n
        arrays.h = 1.0 / n
        arrays.loads = wp.zeros(B, dtype=RodLoads, device=dev)
        arrays.stiffness = wp.array(stiffness.reshape(-1, 3), dtype=wp.vec3d, device=dev)
        arrays.rest = wp.array(rest.reshape(-1, 3), dtype=wp.vec3d, device=dev)
        arrays.edge_factor = wp.array(edge_factor.reshape(-1, 2), dtype=wp.vec2d, device=dev)
        arrays.load_bound = wp.array(bound.reshape(-1), dtype=wp.float64, device=dev)
        arrays.table_cd, arrays.table_cl = _law_tables(scenes, dev)
        symmetric = np.array([_conservative(sc) for sc in scenes])
        model = cls(scenes, n, dev, arrays, stiffness, rest, edge_factor, bound, symmetric,
                    _LoadsWriter(arrays.loads))
        model._loads.write(scenes)
        return model

    def set_scene(self, b: int, scene: Scene) -> None:
        """Make rod ``b`` the rod of ``scene``, in place (``set_scenes``)."""
        scenes = list(self.scenes)
        scenes[b] = scene
        self.set_scenes(scenes)

    def set_scenes(self, scenes) -> None:
        """Make the model's rods those of ``scenes`` (as many as it has), in place: the device arrays
        keep their memory, so launches recorded on this model stay valid. For a model of one's own
        (``build``, or one ``lent`` while it is lent): a continuation moves its parameter this way, a
        sweep its incidence. A rod whose ``RodParams`` did not change keeps its arrays."""
        scenes = list(scenes)
        if len(scenes) != self.count:
            raise ValueError(f"set_scenes needs {self.count} scenes, got {len(scenes)}")
        n = self.n
        a = self.arrays
        rods_changed = bounds_changed = False
        whole, clamps = [], []  # the rods whose loads record is written again, whose clamp alone turned
        for b, scene in enumerate(scenes):
            if not isinstance(scene, Scene):
                raise ValueError(f"scenes must be Scene objects, got {type(scene).__name__}")
            if scene is self.scenes[b]:
                continue
            aero, old = scene.load(LoadAero), self.scenes[b].load(LoadAero)
            if (aero is not None and aero.law.is_table) or (old is not None and old.law.is_table):
                if aero is None or old is None or aero.law != old.law:
                    raise ValueError("set_scenes keeps the model's tabulated drag law; build a new model for another")
            before = self.scenes[b]
            if scene.rod != before.rod:
                check_resolution(scene, n)
                self.stiffness[b] = vertex_stiffness(scene.rod, n)
                self.rest[b] = rest_strains(scene.rod, n)
                self.edge_factor[b] = edge_factors(scene.rod, n)
                rods_changed = True
            if scene.rod != before.rod or scene.loads != before.loads:  # not the clamp's incidence alone
                self.load_bound[b] = load_stiffness_bound(scene, n, self.edge_factor[b])
                bounds_changed = True
                whole.append(b)
                self.symmetric[b] = _conservative(scene)
            else:
                clamps.append(b)
            self.scenes[b] = scene
        if rods_changed:
            self.isotropic = _isotropic(self.stiffness)
            a.stiffness.assign(self.stiffness.reshape(-1, 3))
            a.rest.assign(self.rest.reshape(-1, 3))
            a.edge_factor.assign(self.edge_factor.reshape(-1, 2))
        if bounds_changed:
            a.load_bound.assign(self.load_bound.reshape(-1))
        if whole or clamps:
            self._loads.write(self.scenes, whole, clamps)

    @classmethod
    @contextlib.contextmanager
    def lent(cls, scenes, n: int, *, device=None):
        """A model of ``scenes`` at ``n``, lent for a ``with`` block: an idle one of the same ``N``,
        batch size, device and tabulated drag law, moved to these scenes (``set_scenes``), else a
        new one; it goes back to the pool afterwards. A model keeps its solvers' buffers and
        recorded launches (the relaxation's batch, the evaluator, the stiffness and its Krylov
        iteration), so a solve on a lent model allocates nothing: a sweep's chunks, an accuracy
        ladder's probes and repeated ``solve`` calls reuse them (docs/solvers.md, "A model built or
        lent"). A model in use is out of the pool: no other caller, and no other thread, moves it."""
        scenes = list(scenes)
        key = _pool_key(scenes, n, device)
        model = None
        if key is not None:
            with _POOL_LOCK:
                idle = _POOL.get(key)
                if idle:
                    model = idle.pop()
        if model is None:
            model = cls.build(scenes, n, device=device)
        else:
            model.set_scenes(scenes)  # a scene it refuses leaves the model half moved: it is dropped
            model.lease += 1
        try:
            yield model
        finally:
            if key is not None:
                _give_back(key, model)

    @property
    def count(self) -> int:
        return len(self.scenes)

    def masses(self, load_factor=1.0, load_weight: float = 1.0) -> np.ndarray:
        """Per-DOF masses ``(B, N, 3)``: each vertex's elastic stiffness ``l_i (EI)_k`` plus
        ``load_weight`` times the loads' bound. With ``load_weight = 1`` (a Gershgorin bound) the
        mass-scaled stiffness has its spectrum in ``(0, 1]``; the relaxation uses a much smaller
        weight (``RelaxOptions.mass_load``, measured in docs/solvers.md)."""
        lf = np.broadcast_to(np.asarray(load_factor, dtype=float), (self.count,))
        l = vertex_lengths(self.n)[None, :, None]
        return l * (self.stiffness + (load_weight * lf[:, None] * self.load_bound)[:, :, None])


def _isotropic(stiffness: np.ndarray) -> np.ndarray:
    """Per rod: ``(EI)_x`` equal to ``(EI)_y`` at every vertex, to ``np.isclose``'s tolerance."""
    ex, ey = stiffness[:, :, 0], stiffness[:, :, 1]
    return np.all(np.abs(ex - ey) <= 1e-8 + 1e-12 * np.abs(ey), axis=1)


def _conservative(scene: Scene) -> bool:
    """Whether the scene's loads derive from a potential (weight, a dead tip force): no flow and no
    fixed-direction tip moment."""
    aero = scene.load(LoadAero)
    return (aero is None or aero.cauchy == 0.0) and scene.load(LoadTipMoment) is None


POOL_IDLE = 24  # idle lent models kept (the oldest go first): a few MB each at the sizes of a sweep
_POOL: dict = {}  # (N, batch size, device, tabulated law) -> idle models
_POOL_LOCK = threading.Lock()


def _pool_key(scenes, n, device):
    """The pool's key for a batch, or ``None`` where it has none (an unhashable custom law)."""
    dev = str(resolve_device(device))
    try:
        laws = frozenset(a.law for a in (sc.load(LoadAero) for sc in scenes if isinstance(sc, Scene))
                         if a is not None and a.law.is_table)
    except TypeError:
        return None
    return int(n), len(scenes), dev, laws


def _give_back(key, model) -> None:
    with _POOL_LOCK:
        _POOL.setdefault(key, []).append(model)
        _POOL[key] = _POOL.pop(key)  # the most recently used last
        while sum(len(v) for v in _POOL.values()) > POOL_IDLE:
            oldest = next(iter(_POOL))
            _POOL[oldest].pop(0)
            if not _POOL[oldest]:
                del _POOL[oldest]


def _law_tables(scenes, device):
    """A batch's tabulated drag and lift law (one per batch: ``solvers`` split batches that mix
    custom laws), or one-element placeholders."""
    table_cd = np.zeros(1)
    table_cl = np.zeros(1)
    laws = {sc.load(LoadAero).law for sc in scenes if sc.load(LoadAero) is not None and sc.load(LoadAero).law.is_table}
    if len(laws) > 1:
        raise ValueError("a batch can hold one custom drag/lift law; solve scenes with different laws apart")
    if laws:
        table_cd, table_cl = next(iter(laws)).table()
    return wp.array(table_cd, dtype=wp.float64, device=device), wp.array(table_cl, dtype=wp.float64, device=device)
