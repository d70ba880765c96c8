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

import math

import numpy as np

from dersim.branch.params import UNITS, check_param, get_param, with_param
from dersim.rod.forces import Evaluator
from dersim.loads import LoadAero
from dersim.rod.model import RodModel, min_edges, vertex_lengths
from dersim.scene import Scene
from dersim.solvers.solve import check_size
from dersim.solvers.stiffness import Stiffness, elastic_diagonal

__all__ = ["BranchProblem"]

# Step of the central differences in a parameter where one is still taken (the two-parameter
# locus's derivatives of sigma): relative, error O(P_STEP^2).
P_STEP = 1e-6
# Step in the profile's scale of its derivative's differences: G is a quadratic in the scale, so any
# step is exact but for round-off (eps |G| / step).
SCALE_STEP = 1e-3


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
        check_size("newton", self.n, 1, least=lambda: min_edges(scene))  # the corrector's Newton-Krylov and the stability checks
        self.model = RodModel.build([scene], self.n, device=device)
        self.evaluator = Evaluator(self.model)
        self.p = get_param(scene, param)
        self.d = elastic_diagonal(self.model)[0].reshape(-1)  # D at the start: the metric's weights
        self.sqrt_d = np.sqrt(self.d)
        self._op = None
        self._op_key = None
        self._f_r = None
        self._f_r_key = None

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
        key = x.tobytes()
        if self._f_r_key != key:  # the corrector's last state is the tangent's first: computed once
            self._f_r, self._f_r_key = self.param_derivative(x), key
        f_r = self._f_r

        def apply(V, states=None):
            V = np.atleast_2d(V)
            return op.matvec(V / s, np.zeros(V.shape[0], dtype=int)) / s

        return apply, F, res, f_r

    def param_derivative(self, x: np.ndarray) -> np.ndarray:
        """``dF/dr`` at ``x`` (scaled: ``u D^-1/2 dG/dp``), exact.

        ``G = -l E (q - q0) + (the loads' moments)`` with every load linear in its magnitude, so:
        a load parameter's derivative is ``G`` of the unit load alone on a rod without elastic
        stiffness (``_unit_model``); the natural twist enters ``q0`` only,
        ``dG_tw/dtau0 = l GJ``; ``lam`` and ``eta`` enter the rigidities, ``(EI)_x = f/lam``,
        ``GJ = f/eta``; ``psi0`` turns the clamp (``Stiffness.clamp_turn``). The profile's scale
        enters the rigidities, the rest strains and the loads' factors, each linearly, so ``G`` is a
        quadratic in it: a three-point difference (``_scale_derivative``) is exact but for round-off.
        """
        q, p = self.from_scaled(x)
        self.set(p)
        m = self.model
        l = self.lengths[:, None]
        out = np.zeros((self.n, 3))
        if self.param == "psi0_deg":
            out = self.operator(x).clamp_turn()[0] * math.radians(1.0)
        elif self.param == "twist_deg":
            out[:, 2] = self.lengths * m.stiffness[0, :, 2] * math.radians(1.0)
        elif self.param in ("lam", "eta"):
            k = 0 if self.param == "lam" else 2
            out[:, k] = (l[:, 0] * m.stiffness[0, :, k] / p) * (q[:, k] - m.rest[0, :, k])
        elif self.param == "profile_scale":
            out = self._scale_derivative(q, p)
        else:
            out = Evaluator.of(self._unit_model())(q[None])[0][0]
        return out.reshape(-1) * self.unit / self.sqrt_d

    def _scale_derivative(self, q: np.ndarray, p: float) -> np.ndarray:
        """``dG/dp`` in the profile's scale at strains ``q``: the central difference of step
        ``SCALE_STEP``, or the one-sided three-point one where ``p +- SCALE_STEP`` leaves the scales
        the profile allows; exact for the quadratic ``G`` (``param_derivative``)."""
        h = SCALE_STEP
        if "_scale_range" not in self.__dict__:  # the base profile's: fixed along the branch
            self._scale_range = self.base.rod.profile.scale_range()
        low, high = self._scale_range
        if low < p - h and p + h < high:
            stencil = ((h, 0.5 / h), (-h, -0.5 / h))
        elif low < p - 2 * h:
            stencil = ((0.0, 1.5 / h), (-h, -2.0 / h), (-2 * h, 0.5 / h))
        else:
            stencil = ((0.0, -1.5 / h), (h, 2.0 / h), (2 * h, -0.5 / h))
        models = self.__dict__.setdefault("_scale_models", {})
        out = np.zeros((self.n, 3))
        for k, (offset, weight) in enumerate(stencil):
            scene = self.scene_at(p + offset)
            if k not in models:
                models[k] = RodModel.build([scene], self.n, device=self.model.device)
            else:
                models[k].set_scene(0, scene)
            out += weight * Evaluator.of(models[k])(q[None])[0][0]
        return out

    def _unit_model(self):
        """A rod with the scene's clamp and profile, the unit load of the parameter alone, and no
        elastic stiffness: its ``G`` is the parameter's derivative."""
        if getattr(self, "_unit", None) is None:
            base = self.base
            zero = with_param(Scene(base.rod, base.psi0_deg, ()), self.param, 1.0)
            if self.param == "cauchy":  # the scene's own law (or its section's)
                aero = base.load(LoadAero)
                if aero is not None:
                    zero = Scene(base.rod, base.psi0_deg, (LoadAero(1.0, aero.law),))
            unit = RodModel.build([zero], self.n, device=self.model.device)
            unit.arrays.stiffness.zero_()
            self._unit = unit
        return self._unit

    @property
    def lengths(self) -> np.ndarray:
        return vertex_lengths(self.n)
