"""The continuation problem: the discrete rod's equilibrium ``G(q, p) = 0`` in one parameter.

Following BifurcationKit's split, the *problem* (this module) is the residual, its Jacobian as an
operator and the parameter chosen by a lens (``branch.params``); the *iterator* is the
continuation (``branch.continuation``). The problem works in scaled variables, so that the
continuation's metric, its linear algebra and its tolerances do not depend on ``N`` or on the
rod's stiffness ratios:

    y = D^{1/2} q,    r = p / u,    F(y, r) = D^{-1/2} G(D^{-1/2} y, u r)

with ``D = l (EI)`` the elastic diagonal at the start and ``u`` the parameter's unit
(``params.UNITS``). Then ``dF/dy = -D^{-1/2} K D^{-1/2}`` (``K`` the exact stiffness), whose
spectrum is 1 for an unloaded rod, and the Euclidean norm of ``(dy, dr)`` weighs a change of the
strains by its elastic energy.

The problem owns one model of its own, changed in place as the parameter moves
(``RodModel.set_scene``), one evaluator and one stiffness operator: the launches recorded on them
stay valid along the whole branch.
"""

from __future__ import annotations

import numpy as np

from dersim.branch.params import UNITS, check_param, get_param, with_param
from dersim.rod.forces import Evaluator
from dersim.rod.model import RodModel, vertex_lengths
from dersim.scene import Scene
from dersim.solvers.stiffness import Stiffness, elastic_diagonal

__all__ = ["BranchProblem"]

# The parameter derivative is a central difference of step P_STEP * max(1, |p|): exact to
# round-off where G is linear in p (every load, the natural twist), O(P_STEP^2) otherwise.
P_STEP = 1e-6


class BranchProblem:
    """``G(q, p) = 0`` for ``scene`` with parameter ``param`` at ``n`` edges.

    Parameters
    ----------
    scene : Scene
        The scene; its own value of ``param`` is where a branch starts by default.
    param : str
        One of ``params.PARAMETERS``.
    n : int
        Edges of the discrete rod.
    device : str, optional
    """

    def __init__(self, scene: Scene, param: str, n: int, *, device=None):
        self.param = check_param(param)
        self.base = scene
        self.n = int(n)
        self.unit = UNITS[param]
        self.model = RodModel.build([scene], self.n, device=device)
        self.evaluator = Evaluator(self.model)
        self.p = get_param(scene, param)
        self.d = elastic_diagonal(self.model)[0].reshape(-1)  # D at the start: the metric's weights
        self.sqrt_d = np.sqrt(self.d)
        self._op = None
        self._op_key = None

    # --- the parameter ----------------------------------------------------------------------
    def scene_at(self, p: float) -> Scene:
        return with_param(self.base, self.param, p)

    def set(self, p: float) -> None:
        """Move the model to parameter value ``p`` (refuses a rod it cannot resolve there)."""
        p = float(p)
        if p != self.p:
            self.model.set_scene(0, self.scene_at(p))
            self.p = p

    def check(self, p: float) -> None:
        """``ValueError`` if the rod cannot resolve the scene at ``p`` (``rod.model.check_resolution``)."""
        from dersim.rod.model import check_resolution

        check_resolution(self.scene_at(p), self.n)

    # --- scaled variables -------------------------------------------------------------------
    def to_scaled(self, q: np.ndarray, p: float) -> np.ndarray:
        """``x = (y, r)`` of strains ``q (N, 3)`` at ``p``: a vector of ``3N + 1``."""
        return np.concatenate([np.asarray(q, dtype=float).reshape(-1) * self.sqrt_d, [p / self.unit]])

    def from_scaled(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        return (x[:-1] / self.sqrt_d).reshape(self.n, 3), float(x[-1] * self.unit)

    # --- the residual and its derivatives ---------------------------------------------------
    def residual(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        """``F(x)`` (scaled, ``3N``) and the rod's own residual measure (``rod.forces``)."""
        q, p = self.from_scaled(x)
        self.set(p)
        G, res, *_ = self.evaluator(q[None])
        return G.reshape(-1) / self.sqrt_d, float(res[0])

    def operator(self, x: np.ndarray) -> Stiffness:
        """The stiffness at ``x``, linearised once per state (its ``G``, ``residual`` too)."""
        q, p = self.from_scaled(x)
        self.set(p)
        key = x.tobytes()  # the linearisation holds the state; the model is at p whenever it is used
        if self._op is None:
            self._op = Stiffness(self.model, q[None])
        elif key != self._op_key:
            self._op.update(q[None])
        self._op_key = key
        return self._op

    def jacobian_apply(self, x: np.ndarray):
        """``(A, F, res, f_r)``: ``A(v) = -dF/dy v`` (``D^-1/2 K D^-1/2``) for vectors ``(k, 3N)``, the
        residual ``F``, the rod's residual measure and ``f_r = dF/dr``."""
        op = self.operator(x)
        s = self.sqrt_d
        F = op.G.reshape(-1) / s
        res = float(op.residual[0])
        f_r = self.param_derivative(x)

        def apply(V, states=None):
            V = np.atleast_2d(V)
            return op.matvec(V / s, np.zeros(V.shape[0], dtype=int)) / s

        self.operator(x)  # param_derivative moved the model: back to x
        return apply, F, res, f_r

    def param_derivative(self, x: np.ndarray) -> np.ndarray:
        """``dF/dr`` at ``x`` (scaled: ``u D^-1/2 dG/dp``)."""
        q, p = self.from_scaled(x)
        if self.param == "psi0_deg":
            op = self.operator(x)
            return op.clamp_turn()[0].reshape(-1) / self.sqrt_d  # per radian = per unit of r
        step = P_STEP * max(1.0, abs(p))
        out = []
        for value in (p + step, p - step):
            self.set(value)
            out.append(self.evaluator(q[None])[0].reshape(-1))
        self.set(p)
        return (out[0] - out[1]) / (2.0 * step) * self.unit / self.sqrt_d

    def load_scale(self, p: float | None = None) -> float:
        return self.scene_at(self.p if p is None else p).load_scale()

    @property
    def lengths(self) -> np.ndarray:
        return vertex_lengths(self.n)
