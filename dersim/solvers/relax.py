"""Dynamic relaxation in the rod's own coordinates: the default solver (``method="dr"``).

The equilibrium ``G(q) = 0`` (``rod.forces``) is reached by integrating a fictitious, damped
motion ``M q'' = G(q) - damping`` in pseudo-time until the residual vanishes:

* The unknowns are the vertex strains ``q``; the edges keep their length, so the rod is exactly
  inextensible and the stiff stretching mode of a nodal formulation does not exist. In these
  coordinates the elastic stiffness is diagonal, ``l_i (EI)_k``, whatever ``N`` and ``lambda``.
* Fictitious masses per degree of freedom (Underwood's mass scaling): that diagonal plus a
  Gershgorin bound of the loads' stiffness (``rod.model.load_stiffness_bound``) times
  ``RelaxOptions.mass_load``. The bound is safe but pessimistic: weighted by 1 it makes a step
  ``dt = 1`` stable for every mode, but the steps taken grow with the load (to hundreds on the
  scenes of docs/solvers.md); weighted by 0.001 FIRE's own step control keeps the motion stable and
  the steps stay several times fewer (docs/solvers.md, "The loads' share in the masses", measures
  both).
  Either way the mass-scaled condition number, and so the number of steps, does not grow with ``N``.
* FIRE 2.0 as the damping (Bitzek et al., PRL 97, 170201, 2006; Guenole et al., Comput. Mater. Sci.
  173, 109584, 2020): the velocity is steered toward the force and zeroed, half a step back, when
  the power ``G.v`` turns negative; the step grows while the motion goes downhill. It needs no
  damping constant. Measured against kinetic and viscous damping in docs/solvers.md.
* Load continuation in stages (``continuation``): the loads are ramped as ``k / K``; each stage but
  the last stops at ``stage_tol``.
* Stopping: the residual (the largest moment imbalance per unit length over the load scale) below
  ``tol``; or below its own float64 floor (``rod.forces``), which ends a run whose ``tol`` is out
  of reach, and says so; or the iteration cap; or a blow-up (a non-finite state, or a vertex
  turning by more than ``BLOWUP_TURN``).

Everything runs inside Warp launches, one thread per rod and ``chunk`` steps per launch; Python
only checks between launches whether every rod of the batch has stopped.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import numpy as np
from dersim._warp import wp

from dersim.results import Status
from dersim.rod.buffers import HostArray, launch_first, record
from dersim.rod.forces import RodWork, rod_forces, work_arrays
from dersim.rod.model import RodArrays, RodModel, vertex_length
from dersim.validate import INT32_MAX, check_in, check_int, check_positive, check_tol

wp.set_module_options({"enable_backward": False})

__all__ = ["RelaxOptions", "Outcome", "relax_model", "RUNNING", "CONVERGED", "FLOOR", "MAX_ITER", "DIVERGED"]

# Status codes of a rod in the kernel (results.Status names them).
RUNNING = 0
CONVERGED = 1
FLOOR = 2
MAX_ITER = 3
DIVERGED = 4

DAMPING = {"fire": 0, "kinetic": 1, "viscous": 2}
_CONVERGED, _FLOOR, _MAX_ITER, _DIVERGED = (wp.constant(v) for v in (1, 2, 3, 4))
_FIRE, _KINETIC, _VISCOUS = (wp.constant(DAMPING[k]) for k in ("fire", "kinetic", "viscous"))
# The share of the loads' stiffness bound in the masses (docs/solvers.md: a scan from 1e-4 to 1).
MASS_LOAD = 0.001

# A vertex that turns by more than this (radians) between its edges means the motion has blown up:
# no resolved rod bends by 2 rad over one edge.
BLOWUP_TURN = 2.0


@dataclass(frozen=True)
class RelaxOptions:
    """Options of the relaxation; the defaults are measured (docs/solvers.md).

    Attributes
    ----------
    tol : float
        Stop when the residual falls below this (in (0, 1)).
    max_iter : int
        Cap on the pseudo-time steps of one relaxation run of a rod, over all its continuation
        stages. Each run has its own: a retry after a blow-up, a re-run from the straight rod after a
        warm start that did not settle, a push off an unstable state (``solvers.solve``);
        ``Result.iterations`` counts the steps of every run.
    continuation : int
        Load stages: the loads are ramped as ``k / continuation``; stages before the last stop at
        ``stage_tol``.
    stage_tol : float
    chunk : int
        Steps per kernel launch (between checks of the batch's progress).
    dt0, dt_max : float
        FIRE's first and largest pseudo-time steps. Scaled by the relaxation's masses (the elastic
        diagonal plus ``mass_load`` times the loads' bound) the stiffness tops out at about 2.81,
        so an explicit step is stable up to ``dt = 2 / sqrt(2.81) = 1.19``; ``dt_max = 1.5`` lies above it: the top modes are few and
        fast, and FIRE's uphill test catches their growth within a step and cuts ``dt``. On the
        scenes of docs/solvers.md ("FIRE's largest step") the step stays below 1 throughout, so the
        steps are the same for any ``dt_max`` from 1 to 2. The first step taken is ``dt0 f_dec``:
        the motion starts at rest, and ``G . v = 0`` counts as uphill (docs/solvers.md, "FIRE's
        first step and delay").
    n_delay : int
        Steps downhill before the step may grow and FIRE's mixing weight ``alpha`` may decay.
        ``0``: from the first downhill step. In molecular dynamics the delay keeps a start far from
        a minimum from running uphill; here the uphill test stops such a motion within one step,
        and the delay only held ``alpha`` at ``alpha0``, steering the velocity toward the force and
        so slowing the slow modes (docs/solvers.md, "FIRE's first step and delay": fewer steps without
        it, from the straight rod and from a neighbour's equilibrium, to the same equilibria).
    f_inc, f_dec : float
        Growth and cut of the step. ``f_dec = 0.7``, milder than FIRE 2.0's 0.5: the motion is stopped
        at every uphill turn anyway, and a milder cut keeps more of the step the slow modes need
        (docs/solvers.md, "FIRE's cut of the step", measures the cuts from 0.5 to 0.9: too mild a cut
        lets the fast modes grow back).
    alpha0, f_alpha : float
        FIRE's first mixing weight and its decay per step downhill.
    mass_load : float
        Multiple of the loads' stiffness bound in the masses.
    damping : {"fire", "kinetic", "viscous"}
        FIRE 2.0 (the default); kinetic damping (undamped steps, the velocities zeroed at each peak
        of the kinetic energy: Cundall 1976, Barnes 1988); or viscous damping ``v' = a - c v`` with
        the constant ``viscous_c`` (critical for the slowest mode at ``c = 2 sqrt(lambda_min)`` of the
        mass-scaled stiffness). Compared in docs/solvers.md.
    viscous_c : float
    floor_stop : bool
        Stop when the residual falls below its estimated float64 floor (a study turns it off to
        see where the residual really stalls).
    """

    tol: float = 1.0e-6
    max_iter: int = 200_000
    continuation: int = 1
    stage_tol: float = 1.0e-3
    chunk: int = 500
    dt0: float = 1.0
    dt_max: float = 1.5
    n_delay: int = 0
    f_inc: float = 1.1
    f_dec: float = 0.7
    alpha0: float = 0.25
    f_alpha: float = 0.99
    mass_load: float = MASS_LOAD
    damping: str = "fire"
    viscous_c: float = 0.2
    floor_stop: bool = True

    def __post_init__(self):
        if self.damping not in DAMPING:
            raise ValueError(f"damping must be one of {list(DAMPING)}, got {self.damping!r}")
        check_positive("viscous_c", self.viscous_c)
        check_tol("tol", self.tol)
        check_tol("stage_tol", self.stage_tol)
        check_int("max_iter", self.max_iter, 1, INT32_MAX)  # the kernels count steps in int32
        check_int("continuation", self.continuation, 1)
        check_int("chunk", self.chunk, 1)
        check_int("n_delay", self.n_delay, 0)
        for name in ("dt0", "dt_max", "f_inc", "mass_load"):
            check_positive(name, getattr(self, name))
        check_in("f_dec", self.f_dec, 0.0, 1.0, closed_low=False)
        check_in("alpha0", self.alpha0, 0.0, 1.0, closed_low=False)
        check_in("f_alpha", self.f_alpha, 0.0, 1.0, closed_low=False, closed_high=True)

    def with_(self, **changes) -> "RelaxOptions":
        """``dataclasses.replace(self, **changes)``, each distinct one built (and checked) once: a
        solve derives the same few options on every call."""
        return _derived(self, tuple(sorted(changes.items())))


@functools.lru_cache(maxsize=64)
def _derived(options: RelaxOptions, changes: tuple) -> RelaxOptions:
    return replace(options, **dict(changes))


@wp.struct
class FireParams:
    dt0: wp.float64
    dt_max: wp.float64
    dt_min: wp.float64
    n_delay: int
    f_inc: wp.float64
    f_dec: wp.float64
    alpha0: wp.float64
    f_alpha: wp.float64
    mass_load: wp.float64
    damping: int
    viscous_c: wp.float64
    floor_stop: int


@wp.struct
class RelaxState:
    """The batch's state and FIRE's bookkeeping, one rod per thread."""

    rod_of: wp.array(dtype=int)  # the model's rod that state b relaxes [B]
    q: wp.array(dtype=wp.vec3d)  # strains [B N]
    v: wp.array(dtype=wp.vec3d)  # their pseudo-velocities
    g: wp.array(dtype=wp.vec3d)  # generalized forces at q
    mass: wp.array(dtype=wp.vec3d)  # fictitious masses
    work: RodWork
    dt: wp.array(dtype=wp.float64)  # per rod [B]
    alpha: wp.array(dtype=wp.float64)
    kinetic: wp.array(dtype=wp.float64)  # kinetic energy of the last step (kinetic damping)
    n_pos: wp.array(dtype=int)
    status: wp.array(dtype=int)
    iters: wp.array(dtype=int)
    stage: wp.array(dtype=int)
    residual: wp.array(dtype=wp.float64)
    floor: wp.array(dtype=wp.float64)
    root_force: wp.array(dtype=wp.vec3d)
    root_moment: wp.array(dtype=wp.vec3d)


@wp.func
def _evaluate(ar: RodArrays, b: int, st: RelaxState, lf: wp.float64):
    r, fl, S, M = rod_forces(ar, st.rod_of[b], b, st.q, st.work, st.g, lf, 0)
    st.residual[b] = r
    st.floor[b] = fl
    st.root_force[b] = S
    st.root_moment[b] = M
    return r


@wp.func
def _start_stage(ar: RodArrays, b: int, st: RelaxState, fp: FireParams, lf: wp.float64):
    """Masses at this load, velocities zero, FIRE reset, forces evaluated; returns the residual."""
    n = ar.n
    h = ar.h
    zero = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    vb = st.rod_of[b] * n
    for i in range(n):
        k = b * n + i
        l = vertex_length(i, h)
        bound = lf * fp.mass_load * ar.load_bound[vb + i]
        ei = ar.stiffness[vb + i]
        st.mass[k] = wp.vec3d(ei[0] + bound, ei[1] + bound, ei[2] + bound) * l
        st.v[k] = zero
    st.dt[b] = fp.dt0
    st.alpha[b] = fp.alpha0
    st.n_pos[b] = 0
    st.kinetic[b] = wp.float64(0.0)
    return _evaluate(ar, b, st, lf)


@wp.kernel
def _prepare_kernel(ar: RodArrays, st: RelaxState, fp: FireParams, stages: int):
    b = wp.tid()
    st.stage[b] = 1
    st.iters[b] = 0
    st.status[b] = 0
    _start_stage(ar, b, st, fp, wp.float64(1.0) / wp.float64(stages))


@wp.func
def _move(ar: RodArrays, b: int, st: RelaxState, dt: wp.float64):
    """The strains moved by ``dt`` times their velocities; 1 if a vertex now turns by more than
    ``BLOWUP_TURN`` (the motion has blown up), else 0."""
    n = ar.n
    half = wp.float64(0.5)
    turn_limit = wp.float64(2.0) * wp.tan(half * wp.float64(BLOWUP_TURN))
    blown = int(0)
    for i in range(n):
        k = b * n + i
        qk = st.q[k] + st.v[k] * dt
        st.q[k] = qk
        l = vertex_length(i, ar.h)
        if l * wp.sqrt(qk[0] * qk[0] + qk[1] * qk[1]) > turn_limit:
            blown = 1
    return blown


@wp.func
def _fire_step(ar: RodArrays, b: int, st: RelaxState, fp: FireParams, dt_in: wp.float64, alpha_in: wp.float64,
               n_pos_in: int):
    """One FIRE 2.0 step (semi-implicit Euler); returns the new ``dt, alpha, n_pos`` and a blow-up flag."""
    n = ar.n
    half = wp.float64(0.5)
    zero = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    dt = dt_in
    alpha = alpha_in
    n_pos = n_pos_in
    power = wp.float64(0.0)
    for i in range(n):
        power = power + wp.dot(st.g[b * n + i], st.v[b * n + i])
    if power > wp.float64(0.0):
        n_pos = n_pos + 1
        if n_pos > fp.n_delay:
            dt = wp.min(dt * fp.f_inc, fp.dt_max)
            alpha = alpha * fp.f_alpha
    else:
        # Uphill: take back half the last step, stop, and shorten the step.
        n_pos = 0
        dt = wp.max(dt * fp.f_dec, fp.dt_min)
        alpha = fp.alpha0
        for i in range(n):
            k = b * n + i
            st.q[k] = st.q[k] - st.v[k] * (half * dt)
            st.v[k] = zero
    # Semi-implicit Euler, then FIRE's mixing of the velocity toward the force (mass metric).
    vv = wp.float64(0.0)
    ff = wp.float64(0.0)
    for i in range(n):
        k = b * n + i
        m = st.mass[k]
        gk = st.g[k]
        a = wp.vec3d(gk[0] / m[0], gk[1] / m[1], gk[2] / m[2])
        vk = st.v[k] + a * dt
        st.v[k] = vk
        vv = vv + m[0] * vk[0] * vk[0] + m[1] * vk[1] * vk[1] + m[2] * vk[2] * vk[2]
        ff = ff + gk[0] * a[0] + gk[1] * a[1] + gk[2] * a[2]
    mix = wp.float64(0.0)
    if ff > wp.float64(0.0):
        mix = alpha * wp.sqrt(vv / ff)
    for i in range(n):
        k = b * n + i
        m = st.mass[k]
        gk = st.g[k]
        a = wp.vec3d(gk[0] / m[0], gk[1] / m[1], gk[2] / m[2])
        st.v[k] = st.v[k] * (wp.float64(1.0) - alpha) + a * mix
    return dt, alpha, n_pos, _move(ar, b, st, dt)


@wp.func
def _damped_step(ar: RodArrays, b: int, st: RelaxState, fp: FireParams):
    """One step of kinetic damping (velocities zeroed at each peak of the kinetic energy) or of
    viscous damping ``v' = a - c v`` at the largest step ``dt_max``; returns a blow-up flag."""
    n = ar.n
    zero = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    dt = fp.dt_max
    keep = wp.float64(1.0)
    if fp.damping == _VISCOUS:
        keep = wp.exp(-fp.viscous_c * dt)  # the exact decay of v' = -c v over the step
    energy = wp.float64(0.0)
    for i in range(n):
        k = b * n + i
        m = st.mass[k]
        gk = st.g[k]
        vk = st.v[k] * keep + wp.vec3d(gk[0] / m[0], gk[1] / m[1], gk[2] / m[2]) * dt
        st.v[k] = vk
        energy = energy + m[0] * vk[0] * vk[0] + m[1] * vk[1] * vk[1] + m[2] * vk[2] * vk[2]
    if fp.damping == _KINETIC and energy < st.kinetic[b]:
        # Past a peak of the kinetic energy: the state is near the energy's minimum along the path.
        for i in range(n):
            st.v[b * n + i] = zero
        energy = wp.float64(0.0)
    st.kinetic[b] = energy
    return _move(ar, b, st, dt)


@wp.kernel
def _relax_kernel(ar: RodArrays, st: RelaxState, fp: FireParams, steps: int, tol: wp.float64,
                  stage_tol: wp.float64, stages: int, max_iter: int):
    """Up to ``steps`` pseudo-time steps of each rod that is still running."""
    b = wp.tid()
    if st.status[b] != 0:
        return
    stage = st.stage[b]
    lf = wp.float64(stage) / wp.float64(stages)
    dt = st.dt[b]
    alpha = st.alpha[b]
    n_pos = st.n_pos[b]
    iters = st.iters[b]
    status = int(0)
    res = st.residual[b]
    for step in range(steps):
        if not wp.isfinite(res):
            status = _DIVERGED
            break
        target = tol
        if stage < stages:
            target = stage_tol
        floor = wp.float64(0.0)
        if fp.floor_stop != 0:
            floor = st.floor[b]
        if res < wp.max(target, floor):
            if stage < stages:
                stage = stage + 1
                lf = wp.float64(stage) / wp.float64(stages)
                res = _start_stage(ar, b, st, fp, lf)
                dt = fp.dt0
                alpha = fp.alpha0
                n_pos = 0
                continue
            status = _CONVERGED
            if res >= tol:
                status = _FLOOR
            break
        if iters >= max_iter:
            status = _MAX_ITER
            break
        blown = int(0)
        if fp.damping == _FIRE:
            dt, alpha, n_pos, blown = _fire_step(ar, b, st, fp, dt, alpha, n_pos)
        else:
            blown = _damped_step(ar, b, st, fp)
        iters = iters + 1
        if blown != 0:
            status = _DIVERGED
            break
        res = _evaluate(ar, b, st, lf)
    st.dt[b] = dt
    st.alpha[b] = alpha
    st.n_pos[b] = n_pos
    st.iters[b] = iters
    st.stage[b] = stage
    st.status[b] = status


@dataclass
class Outcome:
    """What a solver of the discrete rod returns for one rod: its strains and how it stopped."""

    q: np.ndarray  # (N, 3)
    status: Status
    iterations: int
    residual: float
    floor: float  # the residual's estimated float64 floor
    reason: str
    relax_steps: int = 0
    newton_steps: int = 0
    krylov_steps: int = 0  # operator products of Newton-Krylov's linear solves
    velocity: np.ndarray | None = None  # the relaxation's last pseudo-velocity: mostly its slowest mode
    timing: dict | None = None  # seconds of a part timed apart (Newton's fallback relaxation)

    def after(self, earlier: "Outcome") -> "Outcome":
        """This outcome, run after ``earlier`` on the same rod: the counts of both."""
        self.iterations += earlier.iterations
        self.relax_steps += earlier.relax_steps
        self.newton_steps += earlier.newton_steps
        self.krylov_steps += earlier.krylov_steps
        return self


STATUS = {CONVERGED: Status.CONVERGED, FLOOR: Status.FLOOR, MAX_ITER: Status.MAX_ITER, DIVERGED: Status.DIVERGED}
_REASONS = {
    CONVERGED: "residual below tolerance",
    MAX_ITER: "iteration cap reached before the residual fell below tolerance",
    DIVERGED: "diverged (a non-finite state, or a vertex turning by more than 2 rad)",
}


def _reason(code: int, residual: float, floor: float, opts: RelaxOptions) -> str:
    if code == FLOOR:
        return f"residual {residual:.1e} at its float64 floor ({floor:.1e} > tol = {opts.tol:g})"
    if code == MAX_ITER:
        return f"{_REASONS[code]} (max_iter = {opts.max_iter}, residual {residual:.1e})"
    return _REASONS[code]


def _fire_params(opts: RelaxOptions) -> FireParams:
    fp = FireParams()
    fp.dt0 = opts.dt0
    fp.dt_max = opts.dt_max
    fp.dt_min = 1e-3 * opts.dt_max
    fp.n_delay = opts.n_delay
    fp.f_inc = opts.f_inc
    fp.f_dec = opts.f_dec
    fp.alpha0 = opts.alpha0
    fp.f_alpha = opts.f_alpha
    fp.mass_load = opts.mass_load
    fp.damping = DAMPING[opts.damping]
    fp.viscous_c = opts.viscous_c
    fp.floor_stop = int(bool(opts.floor_stop))
    return fp


class _Batch:
    """A relaxation's device state for up to ``model.count`` rods, kept with the model and reused by
    every relaxation on it, of any number of its rods (a sweep relaxes its chunk's rods a few dozen
    times, all of them or a few): the arrays are allocated and the launches recorded once, and a
    relaxation of ``B`` rods runs the first ``B`` threads (a relaxation of five rods at N = 152 had
    1.3 ms of fixed cost more without). The prepare kernel sets every value a relaxation reads, so
    nothing needs zeroing between uses. Like the model's other buffers, one thread at a time."""

    def __init__(self, model: RodModel):
        dev, n, B = model.device, model.n, model.count
        self.model = model
        st = RelaxState()
        self.rod_of = HostArray(B, int, dev)
        self.q = HostArray(B * n, wp.vec3d, dev, shape=(B, n, 3))
        st.rod_of, st.q = self.rod_of.array, self.q.array
        self.v = HostArray(B * n, wp.vec3d, dev, shape=(B, n, 3))
        st.v = self.v.array
        for name in ("g", "mass"):
            setattr(st, name, wp.zeros(B * n, dtype=wp.vec3d, device=dev))
        st.work = work_arrays(B, n, dev)
        self.out = {}
        for name, dtype in (("dt", wp.float64), ("alpha", wp.float64), ("kinetic", wp.float64),
                            ("residual", wp.float64), ("floor", wp.float64), ("n_pos", int), ("status", int),
                            ("iters", int), ("stage", int)):
            self.out[name] = HostArray(B, dtype, dev)
            setattr(st, name, self.out[name].array)
        st.root_force = wp.zeros(B, dtype=wp.vec3d, device=dev)
        st.root_moment = wp.zeros(B, dtype=wp.vec3d, device=dev)
        self.st = st
        self._launches = {}

    def launches(self, options: RelaxOptions):
        """The prepare and step launches for ``options``, recorded on first use over all the rods
        (``launch_first`` runs the first ones)."""
        if options not in self._launches:
            if len(self._launches) > 4:
                self._launches.clear()
            fp, dev, ar = _fire_params(options), self.model.device, self.model.arrays
            count = self.rod_of.array.shape[0]
            self._launches[options] = (
                record(_prepare_kernel, count, [ar, self.st, fp, options.continuation], dev),
                record(_relax_kernel, count, [ar, self.st, fp, options.chunk, options.tol, options.stage_tol,
                                              options.continuation, options.max_iter], dev))
        return self._launches[options]

    @classmethod
    def of(cls, model: RodModel) -> "_Batch":
        batch = model.__dict__.get("_relax_batch")
        if batch is None:
            batch = model.__dict__["_relax_batch"] = cls(model)
        return batch


def relax_model(model: RodModel, q0: np.ndarray, options: RelaxOptions, *, rods=None, progress=None) -> list[Outcome]:
    """Relax rods of ``model`` (all, or those listed in ``rods``) from the strains ``q0 (B, N, 3)``,
    one row of ``q0`` per rod relaxed."""
    rods = np.arange(model.count) if rods is None else np.asarray(rods, dtype=int)
    B, n = len(rods), model.n
    batch = _Batch.of(model)
    batch.rod_of.write(rods.astype(np.int32))
    batch.q.write(np.ascontiguousarray(q0, dtype=float).reshape(B * n, 3))
    prepare, steps = batch.launches(options)
    launch_first(prepare, B)
    out = batch.out
    while True:
        launch_first(steps, B)
        status = out["status"].read(B)
        if progress is not None:
            progress(int(np.count_nonzero(status)), B)
        if np.all(status != RUNNING):
            break
    q, v = (a.view()[:B * n].reshape(B, n, 3) for a in (batch.q, batch.v))
    iters, res, floor = out["iters"].read(B), out["residual"].read(B), out["floor"].read(B)
    return [Outcome(q[b].copy(), STATUS[int(status[b])], int(iters[b]), float(res[b]), float(floor[b]),
                    _reason(int(status[b]), float(res[b]), float(floor[b]), options), relax_steps=int(iters[b]),
                    velocity=v[b].copy())
            for b in range(B)]
