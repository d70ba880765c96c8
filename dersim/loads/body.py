"""Body force per unit length: weight, buoyancy, any fixed direction (docs/physics.md, "Loads")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dersim.validate import LOAD_MAX, check_vec3


@dataclass(frozen=True)
class LoadBody:
    """A uniform force per unit length ``f`` in the fixed frame, dimensionless (``W e_Z`` for weight).

    ``LoadBody.weight(W)`` is the paper's ``W e_Z``: ``W < 0`` upright under gravity, ``W > 0``
    buoyant or hanging. A horizontal cantilever is ``LoadBody((-W, 0, 0))``.
    """

    force: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "force", check_vec3("body force", self.force, LOAD_MAX))

    @classmethod
    def weight(cls, W: float) -> "LoadBody":
        return cls((0.0, 0.0, W))

    def magnitude(self) -> float:
        return float(np.linalg.norm(self.force))

    def per_length(self, shape) -> np.ndarray:
        """The force per unit length at points of ``shape`` (numpy reference), shape ``shape + (3,)``."""
        return np.broadcast_to(np.asarray(self.force, dtype=float), tuple(shape) + (3,))

    def to_dict(self) -> dict:
        return {"load": "body", "force": list(self.force)}
