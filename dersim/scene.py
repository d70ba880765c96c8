"""A scene: one rod, its clamp, and the loads on it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from dersim.loads import LOAD_TYPES
from dersim.params import RodParams
from dersim.validate import check_finite

__all__ = ["Scene"]


def turn_radians(degrees: float) -> float:
    """An angle in radians, reduced to one turn first (exactly: ``fmod``), so that a large angle is
    the angle it names (``radians(1e20)`` keeps none of its digits)."""
    return math.radians(math.fmod(degrees, 360.0))


@dataclass(frozen=True)
class Scene:
    """A rod, its clamp and the loads on it.

    Attributes
    ----------
    rod : RodParams
    psi0_deg : float
        Root incidence ``psi0``, degrees: the clamp frame is
        ``e_x(0) = (cos psi0, sin psi0, 0)``, ``e_y(0) = (-sin psi0, cos psi0, 0)``, ``e_z(0) = e_Z``.
    loads : tuple
        The load terms (``dersim.loads``), each present only when the scene needs it: a scene
        without a load never evaluates it. One load may be given alone.
    """

    rod: RodParams = field(default_factory=RodParams)
    psi0_deg: float = 0.0
    loads: tuple = ()

    def __post_init__(self):
        if not isinstance(self.rod, RodParams):
            raise ValueError(f"rod must be a RodParams, got {type(self.rod).__name__}")
        object.__setattr__(self, "psi0_deg", check_finite("psi0_deg", self.psi0_deg))
        if isinstance(self.loads, LOAD_TYPES):  # one load given alone
            loads = (self.loads,)
        else:
            try:
                loads = tuple(self.loads)
            except TypeError:
                raise ValueError(f"loads must be a tuple of dersim load objects, got {type(self.loads).__name__}") from None
        seen = set()
        for load in loads:
            if not isinstance(load, LOAD_TYPES):
                raise ValueError(f"loads must be dersim load objects, got {type(load).__name__}")
            if type(load) in seen:
                raise ValueError(f"loads holds two {type(load).__name__}; combine them into one")
            seen.add(type(load))
        object.__setattr__(self, "loads", loads)

    @property
    def psi0(self) -> float:
        return turn_radians(self.psi0_deg)

    def clamp_frame(self) -> np.ndarray:
        """Rows ``e_x(0), e_y(0), e_z(0)`` of the clamp (docs/physics.md, "Frames")."""
        c, s = math.cos(self.psi0), math.sin(self.psi0)
        return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])

    def load(self, kind):
        """The load of type ``kind`` in this scene, or ``None``."""
        for load in self.loads:
            if isinstance(load, kind):
                return load
        return None

    def with_(self, **changes) -> "Scene":
        """A copy with rod fields (``lam``, ``twist_deg``...) or scene fields replaced."""
        unknown = [k for k in changes if k not in RodParams.__dataclass_fields__ and k not in Scene.__dataclass_fields__]
        if unknown:
            raise ValueError(f"with_ takes the fields of RodParams and Scene, got {unknown}")
        rod_fields = {k: changes.pop(k) for k in list(changes) if k in RodParams.__dataclass_fields__}
        rod = replace(self.rod, **rod_fields) if rod_fields else self.rod
        return replace(self, rod=rod, **changes)

    def load_scale(self) -> float:
        """A per-unit-length load magnitude that normalises residuals (at least 1)."""
        return max([1.0] + [load.magnitude() for load in self.loads])

    def to_dict(self) -> dict:
        """Every input of the scene, defaults included, and its list of loads (JSON-ready)."""
        return {"rod": self.rod.to_dict(), "psi0_deg": self.psi0_deg, "loads": [load.to_dict() for load in self.loads]}
