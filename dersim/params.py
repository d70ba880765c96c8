"""The rod's parameters: its section and its stiffness ratios, twist and natural curvature.

Everything is dimensionless with the rod length ``L = 1`` and the easy bending rigidity
``(EI)_y = 1`` (docs/physics.md, "Dimensionless groups and outputs"). Parameters are frozen dataclasses
validated at construction, so a bad value fails where it is written, with its name and range.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from dersim.validate import check_finite, check_positive

__all__ = ["Section", "RodParams"]


class Section(enum.Enum):
    """Cross-section shape: it picks the sectional drag/lift law (docs/physics.md, "Loads")."""

    RIBBON = "ribbon"
    CIRCULAR = "circular"

    @classmethod
    def parse(cls, value: "Section | str") -> "Section":
        if isinstance(value, Section):
            return value
        try:
            return cls(str(value).lower())
        except ValueError:
            raise ValueError(f"section must be one of {[s.value for s in cls]}, got {value!r}") from None


@dataclass(frozen=True)
class RodParams:
    """A uniform, naturally straight or curved, naturally twisted rod of length 1 with ``(EI)_y = 1``.

    Attributes
    ----------
    lam : float
        ``lambda = (EI)_y/(EI)_x`` > 0, in ``(0, 1]`` for the paper's sections (``(EI)_x = 1/lambda``);
        values above 1 are accepted (a rod stiffer about ``e_y``).
    eta : float
        ``eta = (EI)_y/GJ`` > 0 (``GJ = 1/eta``).
    twist_deg : float
        Intrinsic twist ``tau0`` as the total angle over the length, degrees; positive is
        right-handed about ``e_z`` (docs/physics.md, "Frames").
    section : Section
        Sectional shape, which picks the default drag/lift law.
    kx0, ky0 : float
        Natural curvatures in the material frame (dimensionless ``k L``), zero in the paper.
    """

    lam: float = 1.0
    eta: float = 1.0
    twist_deg: float = 0.0
    section: Section = Section.RIBBON
    kx0: float = 0.0
    ky0: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "lam", check_positive("lam", self.lam))
        object.__setattr__(self, "eta", check_positive("eta", self.eta))
        object.__setattr__(self, "twist_deg", check_finite("twist_deg", self.twist_deg))
        object.__setattr__(self, "section", Section.parse(self.section))
        object.__setattr__(self, "kx0", check_finite("kx0", self.kx0))
        object.__setattr__(self, "ky0", check_finite("ky0", self.ky0))

    @property
    def ei_x(self) -> float:
        """Stiff bending rigidity ``(EI)_x = 1/lambda``."""
        return 1.0 / self.lam

    @property
    def ei_y(self) -> float:
        """Easy bending rigidity ``(EI)_y = 1`` (the unit of the problem)."""
        return 1.0

    @property
    def gj(self) -> float:
        """Torsional rigidity ``GJ = 1/eta``."""
        return 1.0 / self.eta

    @property
    def tau0(self) -> float:
        """Intrinsic twist rate in radians per unit length (``L = 1``)."""
        return math.radians(self.twist_deg)

    @property
    def turns(self) -> float:
        """Turns of natural twist over the length."""
        return abs(self.twist_deg) / 360.0

    def to_dict(self) -> dict:
        return {"lam": self.lam, "eta": self.eta, "twist_deg": self.twist_deg, "section": self.section.value,
                "kx0": self.kx0, "ky0": self.ky0}
