"""The generalized forces of the discrete rod: the equilibrium equations in its own coordinates.

The rod's unknowns are its vertex strains ``q_i = (kx, ky, tw)`` (``rod.model``). The generalized
force on them is minus the derivative of the elastic energy plus the virtual work of the loads::

    G_i = J_i^T M_i - l_i [ (EI)_x (kx - kx0), (EI)_y (ky - ky0), GJ (tw - tau0) ]_i

where ``J_i`` turns a change of vertex ``i``'s strains into the rotation of everything beyond it
(``rod.kinematics``) and ``M_i`` is the moment about ``x_i`` of every load beyond vertex ``i``.
``G = 0`` is the discrete rod's equilibrium; ``G_i / l_i`` is the moment imbalance of vertex ``i``
(its internal moment against the loads it carries), and for conservative loads ``G = -dPi/dq``
with ``Pi`` the total potential energy (a test checks both by central differences).

One evaluation is two sweeps along the rod, O(N):

* root to tip: the frames and nodes, vertex by vertex (``vertex_turn``), and each edge's load
  (its weight and its drag and lift, evaluated with the edge's own frame, acting at its midpoint:
  the same as half of it at each end node);
* tip to root: the force and moment carried across each vertex, ``S_i = S_{i+1} + F_i`` and
  ``M_i = M_{i+1} + h t_i x (S_{i+1} + F_i / 2)``, starting from the tip force and moment. They
  also give the root reactions ``n(0) = S_0`` and ``m(0) = M_0`` directly.

The residual is the largest moment imbalance per unit Voronoi length over the load scale of the
scene, ``max_i |G_i| / (l_i C)``. Its float64 floor is estimated along the way: the frames carry
round-off that grows with the number of vertices crossed and the moments with the number of
loads summed, so ``G_i / l_i`` is known to about ``eps (N + 1) |M_i|`` plus ``eps`` times the
elastic moment; ``FLOOR_FACTOR`` times ``eps (N + 1) max_i |M_i| + eps max_i |elastic_i|`` (the two
maxima taken apart: at most twice the largest sum, and no square root per vertex), over ``C``, is
the floor reported (measured in docs/solvers.md). The residual's maximum is taken over squares for
the same reason: the sweep is the relaxation's whole cost, and a square root and a division per
vertex were a quarter of it (measured here on the cattail at N = 152).
"""

from __future__ import annotations

import numpy as np
from dersim._warp import wp

from dersim.loads.aero import aero_force
from dersim.rod.buffers import HostArray, launch_first, record
from dersim.rod.kinematics import vertex_turn
from dersim.loads.aero import MODE_FLOW_NORMAL, MODE_TABLE
from dersim.rod.model import (AERO_TABLE, HAS_AERO, HAS_BODY, HAS_TIP_FORCE, HAS_TIP_MOMENT, LIFT_FLOW_NORMAL,
                              RodArrays, RodLoads, vertex_length)

wp.set_module_options({"enable_backward": False})

__all__ = ["RodWork", "rod_forces", "Evaluator", "geometry", "FLOOR_FACTOR"]

_HAS_BODY = wp.constant(HAS_BODY)
_HAS_AERO = wp.constant(HAS_AERO)
_HAS_TIP_FORCE = wp.constant(HAS_TIP_FORCE)
_HAS_TIP_MOMENT = wp.constant(HAS_TIP_MOMENT)
_AERO_TABLE = wp.constant(AERO_TABLE)
_LIFT_FLOW_NORMAL = wp.constant(LIFT_FLOW_NORMAL)
_MODE_TABLE = wp.constant(MODE_TABLE)
_MODE_FLOW_NORMAL = wp.constant(MODE_FLOW_NORMAL)
_EPS = wp.constant(wp.float64(2.220446049250313e-16))
FLOOR_FACTOR = 4.0
_FLOOR_FACTOR = wp.constant(wp.float64(FLOOR_FACTOR))


@wp.struct
class RodWork:
    """Scratch arrays of the two sweeps, for ``C`` states of ``N`` edges."""

    x: wp.array(dtype=wp.vec3d)  # nodes [C (N+1)]
    t: wp.array(dtype=wp.vec3d)  # edge tangents [C N]
    d1: wp.array(dtype=wp.vec3d)  # edge directors e_x [C N]
    d2: wp.array(dtype=wp.vec3d)  # edge directors e_y [C N]
    j1: wp.array(dtype=wp.vec3d)  # columns of each vertex's J [C N]
    j2: wp.array(dtype=wp.vec3d)
    j3: wp.array(dtype=wp.vec3d)
    fe: wp.array(dtype=wp.vec3d)  # each edge's load (at its midpoint) [C N]
    s: wp.array(dtype=wp.vec3d)  # force carried across each vertex, S_i [C N]
    m: wp.array(dtype=wp.vec3d)  # moment carried across each vertex (about x_i), M_i [C N]


def work_arrays(count: int, n: int, device) -> RodWork:
    w = RodWork()
    w.x = wp.zeros(count * (n + 1), dtype=wp.vec3d, device=device)
    for name in ("t", "d1", "d2", "j1", "j2", "j3", "fe", "s", "m"):
        setattr(w, name, wp.zeros(count * n, dtype=wp.vec3d, device=device))
    return w


@wp.func
def law_mode(L: RodLoads):
    """The rod's flow law as ``aero_force``'s ``mode``: a tabulated law (``AeroLaw.custom``), the
    flow-normal lift axis."""
    mode = int(0)
    if (L.flags & _AERO_TABLE) != 0:
        mode = mode | _MODE_TABLE
    if (L.flags & _LIFT_FLOW_NORMAL) != 0:
        mode = mode | _MODE_FLOW_NORMAL
    return mode


@wp.func
def _edge_flow(ar: RodArrays, L: RodLoads, mode: int, width: wp.float64, t: wp.vec3d, d1: wp.vec3d,
               d2: wp.vec3d):
    """The flow's load per unit length on an edge of width factor ``width`` and frame ``d1, d2, t``."""
    return aero_force(t, d1, d2, L.cauchy * width, L.cd_cos, L.cd_const, L.cl_sin2, mode, ar.table_cd,
                      ar.table_cl)


@wp.func
def rod_forces(ar: RodArrays, rod: int, c: int, q: wp.array(dtype=wp.vec3d), w: RodWork,
               g: wp.array(dtype=wp.vec3d), load_factor: wp.float64, frames: int):
    """Generalized forces ``g`` of state ``c`` (of rod ``rod``) at strains ``q``, loads times ``load_factor``.

    The sweeps leave each edge's tangent, ``J``'s columns, loads and carried force and moment in
    ``w``; with ``frames`` nonzero also the directors and the nodes (the relaxation needs neither).
    Returns ``(residual, floor, root_force, root_moment)``.
    """
    n = ar.n
    h = ar.h
    L = ar.loads[rod]
    vb = rod * n  # the rod's vertices in the model arrays
    cb = c * n  # the state's vertices in q, g and the work arrays
    nb = c * (n + 1)
    zero = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    half = wp.float64(0.5)
    mode = law_mode(L)
    e1 = L.clamp_d1
    e2 = L.clamp_d2
    et = L.clamp_t
    pos = zero
    w.x[nb] = pos
    for i in range(n):
        l = vertex_length(i, h)
        clamp_vertex = int(0)
        if i == 0:
            clamp_vertex = 1
        e1, e2, et, j1, j2, j3 = vertex_turn(e1, e2, et, q[cb + i], l, clamp_vertex)
        w.j1[cb + i] = j1
        w.j2[cb + i] = j2
        w.j3[cb + i] = j3
        w.t[cb + i] = et
        if frames != 0:
            w.d1[cb + i] = e1
            w.d2[cb + i] = e2
        f = zero
        factor = ar.edge_factor[vb + i]
        if (L.flags & _HAS_BODY) != 0:
            f = f + L.body * (h * factor[1])
        if (L.flags & _HAS_AERO) != 0:
            f = f + _edge_flow(ar, L, mode, factor[0], et, e1, e2) * h
        w.fe[cb + i] = f * load_factor
        if frames != 0:
            pos = pos + et * h
            w.x[nb + i + 1] = pos
    S = zero
    M = zero
    if (L.flags & _HAS_TIP_FORCE) != 0:
        S = L.tip_force * load_factor
    if (L.flags & _HAS_TIP_MOMENT) != 0:
        M = L.tip_moment * load_factor
    res2 = wp.float64(0.0)  # the largest |G_i / l_i|^2
    moment2 = wp.float64(0.0)  # the largest |M_i|^2
    elastic2 = wp.float64(0.0)
    rounding = _EPS * wp.float64(n + 1)
    for k in range(n):
        i = n - 1 - k
        f = w.fe[cb + i]
        M = M + wp.cross(w.t[cb + i], S + f * half) * h
        S = S + f
        w.s[cb + i] = S
        w.m[cb + i] = M
        l = vertex_length(i, h)
        dq = q[cb + i] - ar.rest[vb + i]
        ei = ar.stiffness[vb + i]
        elastic = wp.vec3d(ei[0] * dq[0], ei[1] * dq[1], ei[2] * dq[2])
        gi = wp.vec3d(wp.dot(w.j1[cb + i], M), wp.dot(w.j2[cb + i], M), wp.dot(w.j3[cb + i], M)) - elastic * l
        g[cb + i] = gi
        res2 = wp.max(res2, wp.dot(gi, gi) / (l * l))
        moment2 = wp.max(moment2, wp.dot(M, M))
        elastic2 = wp.max(elastic2, wp.dot(elastic, elastic))
    floor = rounding * wp.sqrt(moment2) + _EPS * wp.sqrt(elastic2)
    return wp.sqrt(res2) / L.scale, _FLOOR_FACTOR * floor / L.scale, S, M


@wp.kernel
def _forces_kernel(ar: RodArrays, rod_of: wp.array(dtype=int), load_factor: wp.array(dtype=wp.float64),
                   q: wp.array(dtype=wp.vec3d), w: RodWork, g: wp.array(dtype=wp.vec3d),
                   residual: wp.array(dtype=wp.float64), floor: wp.array(dtype=wp.float64),
                   root_force: wp.array(dtype=wp.vec3d), root_moment: wp.array(dtype=wp.vec3d)):
    c = wp.tid()
    r, fl, S, M = rod_forces(ar, rod_of[c], c, q, w, g, load_factor[c], 1)
    residual[c] = r
    floor[c] = fl
    root_force[c] = S
    root_moment[c] = M


@wp.kernel
def _summary_kernel(ar: RodArrays, rod_of: wp.array(dtype=int), load_factor: wp.array(dtype=wp.float64),
                    q: wp.array(dtype=wp.vec3d), w: RodWork, summary: wp.array(dtype=wp.vec4d),
                    kappa: wp.array(dtype=wp.float64), psi: wp.array(dtype=wp.float64)):
    """What ``measure`` reports of each state of the last force sweep, from the strains ``q`` and
    the frames and nodes the sweep left in ``w``: ``summary[c] = (D, largest turn [deg], largest
    k_t (1 + (l k_t / 2)^2), largest axial strain)``, ``kappa = k_t`` per vertex and the local
    incidence ``psi = atan2(-e_y . e_X, e_x . e_X)`` per edge. ``D`` is the edges' flow load along
    ``e_X`` (the same ``aero_force`` the sweep applied)."""
    c = wp.tid()
    rod = rod_of[c]
    n = ar.n
    h = ar.h
    L = ar.loads[rod]
    use_aero = (L.flags & _HAS_AERO) != 0
    mode = law_mode(L)
    drag = wp.float64(0.0)
    half_max = wp.float64(0.0)
    curv = wp.float64(0.0)
    strain = wp.float64(0.0)
    for i in range(n):
        k = c * n + i
        e = q[k]
        kt = wp.sqrt(e[0] * e[0] + e[1] * e[1])
        kappa[k] = kt
        half = wp.float64(0.5) * vertex_length(i, h) * kt
        half_max = wp.max(half_max, half)
        curv = wp.max(curv, kt * (wp.float64(1.0) + half * half))
        psi[k] = wp.atan2(-w.d2[k][0], w.d1[k][0])
        seg = w.x[c * (n + 1) + i + 1] - w.x[c * (n + 1) + i]
        strain = wp.max(strain, wp.abs(wp.length(seg) / h - wp.float64(1.0)))
        if use_aero:
            drag = drag + _edge_flow(ar, L, mode, ar.edge_factor[rod * n + i][0], w.t[k], w.d1[k], w.d2[k])[0]
    turn = wp.float64(2.0) * wp.atan(half_max) * wp.float64(57.29577951308232)
    summary[c] = wp.vec4d(drag * h * load_factor[c], turn, curv, strain)


class Evaluator:
    """Generalized forces of many states of a model's rods in one launch each call.

    The states are copies: state ``c`` belongs to rod ``rods[c]`` (several copies of a rod at
    perturbed strains give its Jacobian by differences, ``solvers.stiffness.jacobian_fd``). Device
    arrays and recorded launches are kept for up to ``model.count`` copies, and for each larger
    number asked (``rod.buffers``);
    ``Evaluator.of(model)`` is the model's own, shared.
    """

    def __init__(self, model):
        self.model = model
        self._arrays = {}

    @classmethod
    def of(cls, model) -> "Evaluator":
        """The evaluator kept with ``model`` (built on first use)."""
        ev = getattr(model, "_evaluator", None)
        if ev is None:
            ev = cls(model)
            model._evaluator = ev
        return ev

    def _buffers(self, states):
        """The arrays and launches for ``states`` states: one set of ``model.count`` serves every call
        of at most that many (``launch_first`` runs the first ``states`` threads), a larger call has
        its own."""
        count = max(states, self.model.count)
        if count not in self._arrays:
            if len(self._arrays) > 6:
                self._arrays.clear()
            dev = self.model.device
            n = self.model.n
            b = dict(rods=HostArray(count, int, dev), lf=HostArray(count, wp.float64, dev),
                     q=HostArray(count * n, wp.vec3d, dev), g=HostArray(count * n, wp.vec3d, dev, shape=(count, n, 3)),
                     work=work_arrays(count, n, dev), res=HostArray(count, wp.float64, dev),
                     floor=HostArray(count, wp.float64, dev), force=HostArray(count, wp.vec3d, dev),
                     moment=HostArray(count, wp.vec3d, dev))
            b["summary"] = HostArray(count, wp.vec4d, dev)
            b["kappa"] = HostArray(count * n, wp.float64, dev)
            b["psi"] = HostArray(count * n, wp.float64, dev)
            b["summary_launch"] = record(_summary_kernel, count, [
                self.model.arrays, b["rods"].array, b["lf"].array, b["q"].array, b["work"], b["summary"].array,
                b["kappa"].array, b["psi"].array], dev)
            b["launch"] = record(_forces_kernel, count, [
                self.model.arrays, b["rods"].array, b["lf"].array, b["q"].array, b["work"], b["g"].array,
                b["res"].array, b["floor"].array, b["force"].array, b["moment"].array], dev)
            self._arrays[count] = b
        return self._arrays[count]

    def __call__(self, q, rods=None, load_factor=1.0):
        """``G`` at strains ``q (C, N, 3)``; returns ``(G (C, N, 3), residual (C,), floor (C,),
        root force (C, 3), root moment (C, 3))``, copies."""
        q = np.asarray(q, dtype=float)
        C = q.shape[0]
        rods = np.arange(C) if rods is None else np.asarray(rods)
        buf = self._buffers(C)
        buf["rods"].write(rods.astype(np.int32))
        lf = np.asarray(load_factor, dtype=float)
        buf["lf"].write(np.full(C, float(lf)) if lf.ndim == 0 else lf)
        buf["q"].write(q)
        launch_first(buf["launch"], C)
        self._last = (buf, C)
        n = self.model.n
        return (buf["g"].read(C * n).reshape(C, n, 3), buf["res"].read(C), buf["floor"].read(C),
                buf["force"].read(C).reshape(C, 3), buf["moment"].read(C).reshape(C, 3))

    def last_summary(self):
        """What ``measure`` reports of the states of the last call (``_summary_kernel``): ``summary
        (C, 4)`` (drag at its load factors, largest turn in degrees, the curvature that ``turn_note``
        reads, largest axial strain), ``kappa (C, N)`` (``k_t``) and ``psi (C, N)``. One launch."""
        buf, C = self._last
        n = self.model.n
        launch_first(buf["summary_launch"], C)
        return (buf["summary"].read(C).reshape(C, 4), buf["kappa"].read(C * n).reshape(C, n),
                buf["psi"].read(C * n).reshape(C, n))

    def last_drag(self) -> np.ndarray:
        """``D (C,)`` of the states of the last call, at its load factors (``last_summary``)."""
        return self.last_summary()[0][:, 0].copy()

    def last_geometry(self):
        """The centrelines ``(C, N + 1, 3)`` and frames ``(C, N, 3, 3)`` (rows ``e_x, e_y, e_z``) of the
        states of the last call: the root-to-tip sweep of ``rod_forces`` leaves them in its work arrays."""
        buf, C = self._last
        n = self.model.n
        x, d1, d2, t = self._work_views(buf)
        frames = np.empty((C, n, 3, 3))
        for k, d in enumerate((d1, d2, t)):
            frames[:, :, k] = d[: C * n].reshape(C, n, 3)
        return x[: C * (n + 1)].reshape(C, n + 1, 3).copy(), frames

    def _work_views(self, buf):
        """Host views of the work arrays' centreline and directors: kept on the CPU (Warp's
        ``numpy()`` costs tens of microseconds a call), copied afresh elsewhere."""
        w = buf["work"]
        views = buf.get("views")
        if views is None:
            views = tuple(getattr(w, k).numpy() for k in ("x", "d1", "d2", "t"))
            if self.model.device.is_cpu:
                buf["views"] = views
        return views


def geometry(model, q, rods=None):
    """Centrelines and frames of rods of ``model`` at strains ``q``: the root-to-tip sweep of the
    force kernel, one launch.

    Parameters
    ----------
    model : RodModel
    q : array_like, shape (C, N, 3)
        Strains of ``C`` states.
    rods : array_like of int, shape (C,), optional
        The rod of ``model`` each state belongs to (default ``0..C-1``).

    Returns
    -------
    x : ndarray, shape (C, N + 1, 3)
        Node positions.
    frames : ndarray, shape (C, N, 3, 3)
        Each edge's ``e_x, e_y, e_z`` as rows.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[1] != model.n:
        raise ValueError(f"the strains have {q.shape[1]} vertices, the model {model.n}")
    ev = Evaluator.of(model)
    ev(q, rods)
    return ev.last_geometry()
