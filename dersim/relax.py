"""Dynamic relaxation: static equilibria of the discrete rod by damped pseudo-time motion.

``M v' = F(x) - damping`` is integrated until the residual ``F`` vanishes (``solver-notes.md``):

* Fictitious masses per node (3x3 blocks) and per edge angle, from Gershgorin bounds of the
  stiffness (Underwood's mass scaling), so that one pseudo-time step ``dt = 1`` is stable for
  every degree of freedom. A node's block follows the material frame: the easy and the stiff
  bending directions and the tangent get their own masses, which keeps a thin ribbon's stiff
  axis (``(EI)_x = 1/lambda``) from setting the pace of its easy one.
* FIRE (Bitzek et al., PRL 97, 170201, 2006) as the damping: velocities are steered toward the
  force and zeroed when the power ``F.v`` turns negative; the step grows while it goes downhill.
  It needs no damping constant, and its step control also absorbs an under-estimated mass.
* Stopping on the normalised residual: the largest nodal force over the load a node carries,
  and the largest edge moment over the same scale times the edge length, below ``tol``; or on
  the iteration cap; or on a non-finite state. The result says which.
* Load continuation: the loads are ramped in stages, each relaxed from the last.

One thread relaxes one rod for many steps inside one launch, so launch overhead is paid once
per chunk of steps; a batch of rods (sweep points) shares the launch.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from dersim.elastic.bend import curvature_binormal
from dersim.elastic.forces import e_z, rod_elastic_forces, rod_external_forces, rod_update_frames
from dersim.params import Scene, check_finite
from dersim.postprocess import make_result
from dersim.results import Result
from dersim.rod import STRETCH_FACTOR, RodArrays, RodBatch, RodCoeffs

wp.set_module_options({"enable_backward": False})

# Status codes of a rod in a batch.
RUNNING = 0
CONVERGED = 1
MAX_ITER = 2
DIVERGED = 3

REASONS = {
    CONVERGED: "residual below tolerance",
    MAX_ITER: "iteration cap reached before the residual fell below tolerance",
    DIVERGED: "diverged (non-finite state, or a node beyond 4 rod lengths)",
}


@wp.struct
class FireParams:
    """FIRE's constants (Bitzek et al. 2006, their recommended values)."""

    dt_max: wp.float64  # largest pseudo-time step (masses make dt = 1 stable)
    dt_min: wp.float64
    n_min: int  # steps downhill before the step may grow
    f_inc: wp.float64
    f_dec: wp.float64
    alpha0: wp.float64
    f_alpha: wp.float64


@wp.struct
class FireState:
    dt: wp.array(dtype=wp.float64)
    alpha: wp.array(dtype=wp.float64)
    n_pos: wp.array(dtype=int)
    status: wp.array(dtype=int)
    iters: wp.array(dtype=int)
    residual: wp.array(dtype=wp.float64)


@wp.func
def voronoi_length(h: wp.float64, v: int):
    """Vertex ``v``'s Voronoi length: ``h``, and ``h/2`` at the clamp vertex."""
    l = h
    if v == 0:
        l = wp.float64(0.5) * h
    return l


@wp.func
def vertex_binormal(eb: int, v: int, s: RodArrays):
    """The curvature binormal at vertex ``v`` from the stored unit tangents (the clamp's is e_Z)."""
    a = e_z()
    if v > 0:
        a = s.tang[eb + v - 1]
    return curvature_binormal(a, s.tang[eb + v])


@wp.func
def rod_masses(n: int, nb: int, eb: int, c: RodCoeffs, s: RodArrays, load_factor: wp.float64):
    """Gershgorin bounds of each node's and each angle's stiffness row, as fictitious masses.

    Bending: a node's displacement enters the three vertices around it with the stencil
    (1, -2, 1)/h, so its row of ``EI/h^3 D2^T D2`` sums to ``16 EI/h^3``; it is split over the
    four edges that touch those vertices (2, 6, 6, 2) with each edge's frame, ``EIy`` along
    ``d1`` (bending about ``e_y``) and ``EIx`` along ``d2``. Stretching adds ``4 EA/h`` along
    the tangents; tension, stored bending and twisting stress and the loads add isotropic terms.
    """
    h = c.h
    h3 = h * h * h
    ei_max = wp.max(c.ei_x, c.ei_y)
    eye = wp.identity(n=3, dtype=wp.float64)
    for i in range(1, n + 1):
        k = wp.mat33d()
        iso = wp.float64(0.0)
        for j in range(i - 2, i + 2):
            if j >= 0 and j < n:
                coef = wp.float64(6.0)
                if j == i - 2 or j == i + 1:
                    coef = wp.float64(2.0)
                if i == 1 and j == 0:
                    coef = coef + wp.float64(4.0)  # the clamp vertex has half the Voronoi length
                d1 = s.d1[eb + j]
                d2 = s.d2[eb + j]
                k = k + (wp.outer(d1, d1) * c.ei_y + wp.outer(d2, d2) * c.ei_x) * (coef / h3)
        for j in range(i - 1, i + 1):
            if j >= 0 and j < n:
                t = s.tang[eb + j]
                k = k + wp.outer(t, t) * (wp.float64(2.0) * c.ea / h)
                strain = wp.length(s.x[nb + j + 1] - s.x[nb + j]) / h - wp.float64(1.0)
                iso = iso + wp.float64(2.0) * c.ea * wp.abs(strain) / h
        for v in range(i - 1, i + 2):
            if v >= 0 and v < n:
                l = voronoi_length(h, v)
                kbl = wp.length(vertex_binormal(eb, v, s))
                iso = iso + wp.float64(4.0) * (ei_max * kbl + c.gj * wp.abs(s.mref[eb + v])) / (l * h * h)
        iso = iso + wp.float64(2.0) * load_factor * c.load_norm
        if i >= n - 1:
            iso = iso + wp.float64(2.0) * load_factor * wp.length(c.tip_moment) / (h * h)
        k = k + eye * iso
        s.mass[nb + i] = k
        s.minv[nb + i] = wp.inverse(k)
    for j in range(n):
        kt = wp.float64(0.0)
        for v in range(j, j + 2):
            if v < n:
                l = voronoi_length(h, v)
                kbl = wp.length(vertex_binormal(eb, v, s))
                kt = kt + wp.float64(2.0) * c.gj / l + (c.ei_x + c.ei_y) * (kbl * kbl + wp.float64(2.0) * kbl) / l
        if j == n - 1:
            kt = kt + load_factor * wp.length(c.tip_moment)
        s.inertia[eb + j] = kt


@wp.kernel
def prepare_kernel(
    n: int, coeffs: wp.array(dtype=RodCoeffs), s: RodArrays, load_factor: wp.array(dtype=wp.float64),
    table_cd: wp.array(dtype=wp.float64), table_cl: wp.array(dtype=wp.float64),
    fp: FireParams, fs: FireState, dt0: wp.float64,
):
    """Frames, forces and masses at the starting state; velocities and FIRE's state reset."""
    b = wp.tid()
    c = coeffs[b]
    nb = b * (n + 1)
    eb = b * n
    zero = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    for i in range(n + 1):
        s.v[nb + i] = zero
    for j in range(n):
        s.omega[eb + j] = wp.float64(0.0)
    rod_update_frames(n, nb, eb, c, s)
    rod_elastic_forces(n, nb, eb, c, s)
    rod_external_forces(n, nb, eb, c, s, load_factor[b], table_cd, table_cl)
    rod_masses(n, nb, eb, c, s, load_factor[b])
    fs.dt[b] = dt0
    fs.alpha[b] = fp.alpha0
    fs.n_pos[b] = 0
    fs.status[b] = 0
    fs.residual[b] = wp.float64(1.0e300)


@wp.kernel
def relax_kernel(
    n: int, steps: int, tol: wp.float64, max_iter: int, mass_every: int,
    coeffs: wp.array(dtype=RodCoeffs), s: RodArrays, load_factor: wp.array(dtype=wp.float64),
    table_cd: wp.array(dtype=wp.float64), table_cl: wp.array(dtype=wp.float64),
    fp: FireParams, fs: FireState,
):
    """Up to ``steps`` FIRE steps of each rod that is still running."""
    b = wp.tid()
    if fs.status[b] != 0:
        return
    c = coeffs[b]
    nb = b * (n + 1)
    eb = b * n
    h = c.h
    lf = load_factor[b]
    norm = c.load_norm * h
    dt = fs.dt[b]
    alpha = fs.alpha[b]
    n_pos = fs.n_pos[b]
    iters = fs.iters[b]
    status = int(0)
    res = wp.float64(0.0)
    for step in range(steps):
        # Residual, power and the norms FIRE mixes with, in the mass metric.
        res = wp.float64(0.0)
        power = wp.float64(0.0)
        vv = wp.float64(0.0)
        ff = wp.float64(0.0)
        reach = wp.float64(0.0)
        for i in range(1, n + 1):
            fi = s.f[nb + i]
            vi = s.v[nb + i]
            reach = wp.max(reach, wp.length(s.x[nb + i]))
            w = wp.float64(1.0)
            if i == n:
                w = wp.float64(0.5)
            res = wp.max(res, wp.length(fi) / (w * norm))
            power = power + wp.dot(fi, vi)
            vv = vv + wp.dot(vi, s.mass[nb + i] * vi)
            ff = ff + wp.dot(fi, s.minv[nb + i] * fi)
        for j in range(n):
            qj = s.q[eb + j]
            oj = s.omega[eb + j]
            ij = s.inertia[eb + j]
            res = wp.max(res, wp.abs(qj) / norm)
            power = power + qj * oj
            vv = vv + ij * oj * oj
            ff = ff + qj * qj / ij
        # A rod of length 1 cannot reach beyond ~1 from its clamp; far beyond, the motion has
        # blown up (an unstable step) even if the numbers are still finite.
        if not wp.isfinite(res) or reach > wp.float64(4.0):
            status = 3
            break
        if res < tol:
            status = 1
            break
        if iters >= max_iter:
            status = 2
            break
        mix = wp.float64(0.0)
        if power > wp.float64(0.0):
            if ff > wp.float64(0.0):
                mix = alpha * wp.sqrt(vv / ff)
            n_pos = n_pos + 1
            if n_pos > fp.n_min:
                dt = wp.min(dt * fp.f_inc, fp.dt_max)
                alpha = alpha * fp.f_alpha
        else:
            n_pos = 0
            dt = wp.max(dt * fp.f_dec, fp.dt_min)
            alpha = fp.alpha0
            zero = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
            for i in range(1, n + 1):
                s.v[nb + i] = zero
            for j in range(n):
                s.omega[eb + j] = wp.float64(0.0)
        keep = wp.float64(1.0)
        if mix > wp.float64(0.0):
            keep = wp.float64(1.0) - alpha
        # FIRE mixing, then a semi-implicit Euler step.
        for i in range(1, n + 1):
            acc = s.minv[nb + i] * s.f[nb + i]
            vi = s.v[nb + i] * keep + acc * mix
            vi = vi + acc * dt
            s.v[nb + i] = vi
            s.x[nb + i] = s.x[nb + i] + vi * dt
        for j in range(n):
            acc_t = s.q[eb + j] / s.inertia[eb + j]
            oj = s.omega[eb + j] * keep + acc_t * mix
            oj = oj + acc_t * dt
            s.omega[eb + j] = oj
            s.theta[eb + j] = s.theta[eb + j] + oj * dt
        rod_update_frames(n, nb, eb, c, s)
        rod_elastic_forces(n, nb, eb, c, s)
        rod_external_forces(n, nb, eb, c, s, lf, table_cd, table_cl)
        iters = iters + 1
        if iters % mass_every == 0:
            rod_masses(n, nb, eb, c, s, lf)
    fs.dt[b] = dt
    fs.alpha[b] = alpha
    fs.n_pos[b] = n_pos
    fs.iters[b] = iters
    fs.residual[b] = res
    fs.status[b] = status


@dataclass(frozen=True)
class RelaxOptions:
    """Options of the relaxation.

    Attributes
    ----------
    tol : float
        Stop when the normalised residual falls below this.
    max_iter : int
        Cap on pseudo-time steps per rod, summed over continuation stages.
    continuation : int
        Load stages: the loads are ramped as ``k / continuation``, ``k = 1..continuation``;
        intermediate stages stop at ``stage_tol``.
    stage_tol : float
    chunk : int
        Steps per kernel launch (between checks of the batch's progress).
    mass_every : int
        Steps between updates of the fictitious masses.
    stretch_factor : float
        ``EA = stretch_factor max(EI) / h^2``.
    dt0, dt_max : float
        FIRE's first and largest pseudo-time step (the masses make ``dt = 1`` stable).
    """

    tol: float = 1.0e-8
    max_iter: int = 2_000_000
    continuation: int = 1
    stage_tol: float = 1.0e-3
    chunk: int = 2000
    mass_every: int = 10
    stretch_factor: float = STRETCH_FACTOR
    dt0: float = 0.1
    dt_max: float = 1.0

    def __post_init__(self):
        tol = check_finite("tol", self.tol)
        if not 0.0 < tol < 1.0:
            raise ValueError(f"tol must be in (0, 1), got {self.tol!r}")
        for name in ("max_iter", "continuation", "chunk", "mass_every"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        check_finite("stage_tol", self.stage_tol)
        if check_finite("stretch_factor", self.stretch_factor) <= 0:
            raise ValueError(f"stretch_factor must be > 0, got {self.stretch_factor!r}")


def _fire_params(opts: RelaxOptions) -> FireParams:
    fp = FireParams()
    fp.dt_max = opts.dt_max
    fp.dt_min = 1.0e-3 * opts.dt_max
    fp.n_min = 5
    fp.f_inc = 1.1
    fp.f_dec = 0.5
    fp.alpha0 = 0.1
    fp.f_alpha = 0.99
    return fp


RECOVERY_TRIES = 2  # restarts of a diverged rod, each with half the step and twice the load stages


def relax_batch(
    scenes, n: int, *, options: RelaxOptions | None = None, initial=None, device=None, progress=None,
) -> list[Result]:
    """Relax a batch of scenes, all with ``n`` edges, in shared launches.

    A rod whose state turns non-finite is restarted from its initial state with half the largest
    pseudo-time step and twice the continuation stages, up to twice, before its divergence is
    reported; a recovered result says so in its ``reason``.

    Parameters
    ----------
    scenes : sequence of Scene
    n : int
        Edges per rod (``n >= 2``).
    options : RelaxOptions
    initial : sequence of (RodStateHost or Result or None), optional
        Warm starts, e.g. each sweep point's converged neighbour.
    device : str, optional
        Warp device (``"cpu"``, ``"cuda:0"``); Warp's default when ``None``.
    progress : callable, optional
        Called as ``progress(done, total)`` after each chunk.

    Returns
    -------
    list of Result, in the order of ``scenes``.
    """
    from dataclasses import replace

    opts = options or RelaxOptions()
    scenes = list(scenes)
    results = _relax_once(scenes, n, options=opts, initial=initial, device=device, progress=progress)
    for attempt in range(1, RECOVERY_TRIES + 1):
        bad = [k for k, r in enumerate(results) if r.extra.get("status") == DIVERGED]
        if not bad:
            break
        retry = replace(opts, dt_max=opts.dt_max / 2**attempt, dt0=min(opts.dt0, opts.dt_max / 2**attempt),
                        continuation=opts.continuation * 2**attempt)
        again = _relax_once([scenes[k] for k in bad], n, options=retry,
                            initial=None if initial is None else [initial[k] for k in bad], device=device)
        for k, r in zip(bad, again):
            r.reason += (f" (after divergence, restarted with dt_max = {retry.dt_max:g} and "
                         f"{retry.continuation} load stages)")
            r.iterations += results[k].iterations
            results[k] = r
    return results


def _relax_once(
    scenes, n: int, *, options: RelaxOptions | None = None, initial=None, device=None, progress=None,
) -> list[Result]:
    """One relaxation of the batch; ``relax_batch`` adds the recovery from divergence."""
    opts = options or RelaxOptions()
    scenes = list(scenes)
    if not scenes:
        return []
    t0 = time.perf_counter()
    states = None
    if initial is not None:
        states = [st.extra["dr_state"] if isinstance(st, Result) else st for st in initial]
    batch = RodBatch(scenes, n, states, device=device, stretch_factor=opts.stretch_factor)
    dev = batch.device
    count = batch.count
    fs = FireState()
    fs.dt = wp.zeros(count, dtype=wp.float64, device=dev)
    fs.alpha = wp.zeros(count, dtype=wp.float64, device=dev)
    fs.n_pos = wp.zeros(count, dtype=int, device=dev)
    fs.status = wp.zeros(count, dtype=int, device=dev)
    fs.iters = wp.zeros(count, dtype=int, device=dev)
    fs.residual = wp.zeros(count, dtype=wp.float64, device=dev)
    fp = _fire_params(opts)
    stages = opts.continuation
    status = np.zeros(count, dtype=int)
    for stage in range(1, stages + 1):
        factor = stage / stages
        tol = opts.tol if stage == stages else max(opts.tol, opts.stage_tol)
        load_factor = wp.full(count, factor, dtype=wp.float64, device=dev)
        wp.launch(prepare_kernel, dim=count, device=dev,
                  inputs=[n, batch.coeffs, batch.state, load_factor, batch.table_cd, batch.table_cl, fp, fs,
                          opts.dt0])
        if stage > 1:
            # Rods that failed an earlier stage stay stopped with their reason.
            fs.status.assign(np.where(status >= MAX_ITER, status, 0).astype(np.int32))
        while True:
            wp.launch(relax_kernel, dim=count, device=dev,
                      inputs=[n, opts.chunk, tol, opts.max_iter, opts.mass_every, batch.coeffs, batch.state,
                              load_factor, batch.table_cd, batch.table_cl, fp, fs])
            status = fs.status.numpy()
            if progress is not None:
                progress(int(np.count_nonzero(status)), count)
            if np.all(status != RUNNING):
                break
    wall = time.perf_counter() - t0
    hosts = batch.host_states()
    iters = fs.iters.numpy()
    resid = fs.residual.numpy()
    results = []
    for b, scene in enumerate(scenes):
        code = int(status[b])
        reason = REASONS[code]
        if code == MAX_ITER:
            reason += f" (max_iter = {opts.max_iter})"
        results.append(make_result(
            scene, hosts[b], method="dr", converged=code == CONVERGED, reason=reason,
            iterations=int(iters[b]), residual=float(resid[b]), wall_time_s=wall / count,
            extra={"dr_state": hosts[b], "tol": opts.tol, "status": code},
        ))
    return results


def relax(scene: Scene, n: int = 100, *, options: RelaxOptions | None = None, initial=None, device=None) -> Result:
    """Relax one scene to its static equilibrium on a rod of ``n`` edges. See ``relax_batch``."""
    return relax_batch([scene], n, options=options, initial=None if initial is None else [initial],
                       device=device)[0]


__all__ = ["RelaxOptions", "relax", "relax_batch", "RUNNING", "CONVERGED", "MAX_ITER", "DIVERGED"]
