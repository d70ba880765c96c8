"""Terminal loads at the free end: a fixed-frame moment and a fixed-frame (dead) force."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dersim.validate import LOAD_MAX, check_vec3


@dataclass(frozen=True)
class LoadTipMoment:
    """A moment ``M`` (fixed frame) at ``s = L``: ``m(L) = M``. The paper's case is ``(0, 1.2, 0)``.

    Its vector stays fixed while the tip turns, so it is not the gradient of a potential in
    general (a fixed-axis moment is conservative only about a fixed axis): a scene with it has a
    non-symmetric stiffness (docs/stability.md, "How stability is judged").
    """

    moment: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "moment", check_vec3("tip moment", self.moment, LOAD_MAX))

    def magnitude(self) -> float:
        return float(np.linalg.norm(self.moment))

    def to_dict(self) -> dict:
        return {"load": "tip_moment", "moment": list(self.moment)}


@dataclass(frozen=True)
class LoadTipForce:
    """A dead force ``P`` (fixed frame) at ``s = L``: ``n(L) = P``."""

    force: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "force", check_vec3("tip force", self.force, LOAD_MAX))

    def magnitude(self) -> float:
        return float(np.linalg.norm(self.force))

    def to_dict(self) -> dict:
        return {"load": "tip_force", "force": list(self.force)}
