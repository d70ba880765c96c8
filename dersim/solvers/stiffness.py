"""The stiffness of the discrete rod in its own coordinates: one operator, exact, O(N) per product.

``K = -dG/dq`` (``rod.forces``), with ``q`` the vertex strains. It is dense (a change at one vertex
turns everything beyond it) but its product with a vector costs one sweep along the rod
(``rod.tangent``, a hand linearisation of the force sweeps, exact to round-off). It is dominated
by its diagonal elastic part ``D = diag(l_i (EI)_k)``: ``D^-1 K`` is the identity plus the loads'
part, an integral operator whose spectrum clusters at 0, so Krylov methods on it converge in a
number of products that does not grow with ``N`` (docs/solvers.md). For conservative loads
(weight, a dead tip force) ``K`` is the Hessian of the total potential: symmetric.

``Stiffness`` is built once per state (a batch of states of a model's rods) and serves Newton, the
stability check, the escape from unstable states and continuation:

* ``matvec`` (``K v``), ``rmatvec`` (``K^T v``), many vectors of many states in one launch;
* ``dense``: ``K`` itself from ``3N`` products (one launch), where a dense matrix is wanted;
* ``G``, ``residual``, ``floor``, ``root_force``, ``root_moment`` at the state (the same sweep);
* ``clamp_turn``: ``dG/dpsi0``, the forces' change when the clamp turns about ``e_Z``.

``jacobian_fd`` (central differences of the force kernel) is kept as the independent reference the
tests hold the operator to.
"""

from __future__ import annotations

import numpy as np
from dersim._warp import wp

from dersim.rod.buffers import HostArray, record
from dersim.rod.forces import Evaluator, work_arrays
from dersim.rod.model import vertex_lengths
from dersim.rod.tangent import _jvp_kernel, _linearize_kernel, _vjp_kernel, linear_arrays

__all__ = ["Stiffness", "elastic_diagonal", "jacobian_fd", "FD_STEP", "COPY_BUDGET"]

# Central-difference step in the strains (per unit length) of the reference Jacobian.
FD_STEP = 1e-6
# Largest number of perturbed copies (or product vectors) in one launch (each needs ~10 N vec3d).
COPY_BUDGET = 2_000_000


def elastic_diagonal(model, rods=None) -> np.ndarray:
    """``D = l_i (EI)_k`` per DOF, shape ``(B, N, 3)``: the rod's own elastic stiffness."""
    rods = np.arange(model.count) if rods is None else np.asarray(rods, dtype=int)
    return vertex_lengths(model.n)[None, :, None] * model.stiffness[rods]


class Stiffness:
    """``K = -dG/dq`` of ``C`` states of rods of ``model``, linearised once (and again by ``update``).

    Parameters
    ----------
    model : RodModel
    q : ndarray, shape (C, N, 3)
        The states' strains.
    rods : array_like of int, shape (C,), optional
        The model rod of each state (default ``0..C-1``).
    load_factor : float or ndarray (C,)
        Multiplies every load.

    Attributes
    ----------
    G : ndarray, shape (C, N, 3)
        The generalized forces at the states.
    residual, floor : ndarray, shape (C,)
        ``rod.forces``' residual and its float64 floor.
    root_force, root_moment : ndarray, shape (C, 3)
    symmetric : ndarray of bool, shape (C,)
        Whether the state's loads are conservative (``K`` symmetric).
    diagonal : ndarray, shape (C, N, 3)
        The elastic diagonal ``D`` (``elastic_diagonal``).
    products : int
        Vectors multiplied so far (``matvec`` and ``rmatvec``; ``dense`` counts ``3N`` per state).
    """

    def __init__(self, model, q, rods=None, load_factor=1.0):
        q = np.asarray(q, dtype=float)
        if q.ndim == 2:
            q = q[None]
        C, n = q.shape[0], model.n
        self.model, self.n, self.count = model, n, C
        self.rods = np.arange(C) if rods is None else np.asarray(rods, dtype=int)
        if self.rods.shape != (C,):
            raise ValueError(f"rods must name one model rod per state ({C}), got {self.rods.shape[0]}")
        self.products = 0
        dev = model.device
        self._dev = dev
        self._rod_of = HostArray(C, int, dev)
        self._rod_of.write(self.rods.astype(np.int32))
        self._lf = HostArray(C, wp.float64, dev)
        self._q = HostArray(C * n, wp.vec3d, dev, shape=(C, n, 3))
        self._g = HostArray(C * n, wp.vec3d, dev, shape=(C, n, 3))
        self._res, self._floor = HostArray(C, wp.float64, dev), HostArray(C, wp.float64, dev)
        self._force, self._moment = HostArray(C, wp.vec3d, dev), HostArray(C, wp.vec3d, dev)
        self._work = work_arrays(C, n, dev)
        self._lin = linear_arrays(C, n, dev)
        self._linearize = record(_linearize_kernel, C, [
            model.arrays, self._rod_of.array, self._lf.array, self._q.array, self._work, self._lin, self._g.array,
            self._res.array, self._floor.array, self._force.array, self._moment.array], dev)
        self._buffers = {}
        self.update(q, load_factor)

    def update(self, q, load_factor=None) -> "Stiffness":
        """Linearise again at new strains ``q (C, N, 3)`` of the same rods (and load factors)."""
        q = np.asarray(q, dtype=float).reshape(self.count, self.n, 3)
        if load_factor is not None:
            self.load_factor = np.broadcast_to(np.asarray(load_factor, dtype=float), (self.count,)).copy()
        self.q = q.copy()
        # The model's rods may have moved since (set_scenes: a continuation in a rigidity or in the
        # flow speed from zero), and with them the scaling and the kind of the loads.
        self.symmetric = np.asarray(self.model.symmetric)[self.rods]
        self.diagonal = elastic_diagonal(self.model, self.rods)
        self._lf.write(self.load_factor)
        self._q.write(q)
        self._linearize.launch()
        self.G = self._g.read()
        return self

    # Read from the linearisation's own outputs when asked (only it writes them).
    residual = property(lambda self: self._res.read(), doc="``rod.forces``' residual at the states, (C,)")
    floor = property(lambda self: self._floor.read(), doc="the residual's float64 floor, (C,)")
    root_force = property(lambda self: self._force.read().reshape(-1, 3), doc="(C, 3)")
    root_moment = property(lambda self: self._moment.read().reshape(-1, 3), doc="(C, 3)")

    @property
    def size(self) -> int:
        """Unknowns per state, ``3N``."""
        return 3 * self.n

    def _buf(self, k):
        """Buffers and recorded launches for ``k`` vectors."""
        if k not in self._buffers:
            if len(self._buffers) > 6:
                self._buffers.clear()
            dev, n = self._dev, self.n
            b = dict(state=HostArray(k, int, dev), v=HostArray(k * n, wp.vec3d, dev),
                     theta=HostArray(k, wp.vec3d, dev), turn=HostArray(k * n, wp.vec3d, dev),
                     out=HostArray(k * n, wp.vec3d, dev))
            common = [self.model.arrays, self._rod_of.array, b["state"].array, self._work, self._lin, b["v"].array]
            b["jvp"] = record(_jvp_kernel, k, common + [b["theta"].array, b["turn"].array, b["out"].array], dev)
            b["vjp"] = record(_vjp_kernel, k, common + [b["turn"].array, b["out"].array], dev)
            self._buffers[k] = b
        return self._buffers[k]

    def _load(self, V, states):
        V = np.asarray(V, dtype=float)
        k = V.shape[0]
        if V.size != k * self.size:
            raise ValueError(f"vectors must have 3N = {self.size} entries each, got shape {V.shape}")
        if states is None:
            if k != self.count:
                raise ValueError(f"{k} vectors for {self.count} states: say which state each belongs to")
            states = np.arange(k)
        buf = self._buf(k)
        buf["state"].write(np.asarray(states, dtype=np.int32))
        buf["v"].write(V)
        self.products += k
        return buf, k

    def matvec(self, V, states=None, *, clamp_turn=None) -> np.ndarray:
        """``K v`` for each vector ``V[k]`` (shape ``(K, N, 3)`` or ``(K, 3N)``) of state ``states[k]``
        (default: one vector per state). ``clamp_turn (K,)`` adds the clamp turned by that angle about
        ``e_Z`` (``-dG/dpsi0`` per radian). Returns the shape of ``V``. One launch."""
        buf, k = self._load(V, states)
        theta = np.zeros((k, 3))
        if clamp_turn is not None:
            theta[:, 2] = np.broadcast_to(np.asarray(clamp_turn, dtype=float), (k,))
        buf["theta"].write(theta)
        buf["jvp"].launch()
        return buf["out"].read().reshape(np.shape(V))

    def rmatvec(self, V, states=None) -> np.ndarray:
        """``K^T v`` for each vector (as ``matvec``). One launch."""
        buf, k = self._load(V, states)
        buf["turn"].zero()
        buf["vjp"].launch()
        return buf["out"].read().reshape(np.shape(V))

    def clamp_turn(self) -> np.ndarray:
        """``dG/dpsi0`` of each state (per radian of the clamp's incidence), shape ``(C, N, 3)``."""
        return -self.matvec(np.zeros((self.count, self.n, 3)), clamp_turn=np.ones(self.count))

    def dense(self, states=None) -> np.ndarray:
        """``K`` of each state (all, or those listed), shape ``(S, 3N, 3N)``: ``3N`` products per
        state in launches of at most ``COPY_BUDGET`` vertices."""
        states = np.arange(self.count) if states is None else np.asarray(states, dtype=int)
        m = self.size
        out = np.empty((len(states), m, m))
        per_launch = max(1, COPY_BUDGET // (self.n * m))
        eye = np.eye(m)
        for start in range(0, len(states), per_launch):
            block = states[start:start + per_launch]
            V = np.tile(eye, (len(block), 1))
            cols = self.matvec(V, np.repeat(block, m)).reshape(len(block), m, m)
            out[start:start + len(block)] = np.swapaxes(cols, 1, 2)
        return out


def jacobian_fd(evaluator: Evaluator, q: np.ndarray, rods=None, load_factor=1.0, *, eps: float = FD_STEP) -> np.ndarray:
    """``dG/dq`` of each state by central differences, dense, shape ``(C, 3N, 3N)`` (rows: components
    of ``G``): the reference ``Stiffness`` is tested against. Its error is about ``eps^2 |G'''|``
    (truncation) plus ``eps_64 |M| / eps`` (round-off), about 1e-10 of the load."""
    q = np.asarray(q, dtype=float)
    C, n = q.shape[0], q.shape[1]
    rods = np.arange(C) if rods is None else np.asarray(rods)
    lf = np.broadcast_to(np.asarray(load_factor, dtype=float), (C,))
    m = 3 * n
    J = np.empty((C, m, m))
    per_launch = max(2, (COPY_BUDGET // n) // 2 * 2)
    # Copy 2k perturbs DOF k up, copy 2k + 1 down; DOFs of all states are laid out one after another.
    total = C * m
    flat_q = q.reshape(C, m)
    for start in range(0, total, per_launch // 2):
        stop = min(total, start + per_launch // 2)
        idx = np.arange(start, stop)
        state, dof = idx // m, idx % m
        Q = np.repeat(flat_q[state], 2, axis=0)
        rows = np.arange(len(idx))
        Q[2 * rows, dof] += eps
        Q[2 * rows + 1, dof] -= eps
        G, *_ = evaluator(Q.reshape(-1, n, 3), np.repeat(rods[state], 2), np.repeat(lf[state], 2))
        G = G.reshape(len(idx), 2, m)
        J[state, :, dof] = (G[:, 0] - G[:, 1]) / (2.0 * eps)
    return J
