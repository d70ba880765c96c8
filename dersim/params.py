"""The rod's parameters: its section and its stiffness ratios, twist and natural curvature.

Everything is dimensionless with the rod length ``L = 1`` and the easy bending rigidity
``(EI)_y = 1`` (docs/physics.md, "Dimensionless groups and outputs"). Parameters are frozen dataclasses
validated at construction, so a bad value fails where it is written, with its name and range.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass

import numpy as np

from dersim.profile import Profile
from dersim.validate import check_finite, check_in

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


# The range of the rigidity ratios lambda and eta: the paper's run from 0.0019 to 13.3 and the
# extremes matrix (docs/stability.md) from 0.001 to 20; far beyond, at 1e300, the solvers' linear
# algebra overflows.
RATIO_MIN, RATIO_MAX = 1e-6, 1e6


@dataclass(frozen=True)
class RodParams:
    """A uniform, naturally straight or curved, naturally twisted rod of length 1 with ``(EI)_y = 1``.

    Attributes
    ----------
    lam : float
        ``lambda = (EI)_y/(EI)_x``, in ``(0, 1]`` for the paper's sections (``(EI)_x = 1/lambda``);
        values above 1 are accepted (a rod stiffer about ``e_y``). Both ratios lie in
        ``[RATIO_MIN, RATIO_MAX]`` = ``[1e-6, 1e6]``.
    eta : float
        ``eta = (EI)_y/GJ`` (``GJ = 1/eta``).
    twist_deg : float
        Intrinsic twist ``tau0`` as the total angle over the length, degrees; positive is
        right-handed about ``e_z`` (docs/physics.md, "Frames").
    section : Section
        Sectional shape, which picks the default drag/lift law.
    kx0, ky0 : float
        Natural curvatures in the material frame (dimensionless ``k L``), zero in the paper.
    profile : Profile or None
        Properties varying along the length (``dersim.profile``): factors on the rigidities above,
        on the width that meets the flow and on the body force, and the natural twist and curvature
        as functions of ``s``. A profile's ``twist_deg`` column replaces ``twist_deg`` (which then
        becomes its value at ``s = 1``), its ``kappa0_x``/``kappa0_y`` replace ``kx0``/``ky0``
        (which then become 0); giving both a non-zero uniform value and the column is an error.
    """

    lam: float = 1.0
    eta: float = 1.0
    twist_deg: float = 0.0
    section: Section = Section.RIBBON
    kx0: float = 0.0
    ky0: float = 0.0
    profile: Profile | None = None

    def __post_init__(self):
        object.__setattr__(self, "lam", check_in("lam", self.lam, RATIO_MIN, RATIO_MAX, closed_high=True))
        object.__setattr__(self, "eta", check_in("eta", self.eta, RATIO_MIN, RATIO_MAX, closed_high=True))
        object.__setattr__(self, "twist_deg", check_finite("twist_deg", self.twist_deg))
        object.__setattr__(self, "section", Section.parse(self.section))
        object.__setattr__(self, "kx0", check_finite("kx0", self.kx0))
        object.__setattr__(self, "ky0", check_finite("ky0", self.ky0))
        if self.profile is not None:
            self._take_profile()

    def _take_profile(self) -> None:
        p = self.profile
        if not isinstance(p, Profile):
            raise ValueError(f"profile must be a dersim.profile.Profile or None, got {type(p).__name__}")
        if p.has("twist_deg"):
            total = p.total_twist_deg
            if self.twist_deg != 0.0 and abs(self.twist_deg - total) > 1e-9 * max(1.0, abs(total)):
                raise ValueError(f"twist_deg = {self.twist_deg:g} conflicts with the profile's twist_deg column "
                                 f"(which ends at {total:g}); give one of them")
            object.__setattr__(self, "twist_deg", total)
        for name, column in (("kx0", "kappa0_x"), ("ky0", "kappa0_y")):
            if p.has(column) and getattr(self, name) != 0.0:
                raise ValueError(f"{name} = {getattr(self, name):g} conflicts with the profile's {column} column; "
                                 f"give one of them")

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
    def uniform(self) -> bool:
        """Whether every property is the same all along the rod."""
        return self.profile is None

    def twist_angle(self, s) -> np.ndarray:
        """The natural twist angle (radians) of the section at ``s``, 0 at the clamp."""
        if self.profile is not None and self.profile.has("twist_deg"):
            return np.radians(self.profile("twist_deg", s))
        return self.tau0 * np.asarray(s, dtype=float)

    def twist_rate(self, s) -> np.ndarray:
        """``tau0(s)``, the natural twist rate (radians per unit length)."""
        if self.profile is not None and self.profile.has("twist_deg"):
            return np.radians(self.profile.derivative("twist_deg", s))
        return np.full(np.shape(s), self.tau0)

    def natural_curvature(self, s) -> tuple[np.ndarray, np.ndarray]:
        """``(kx0(s), ky0(s))``."""
        shape = np.shape(s)
        if self.profile is None:
            return np.full(shape, self.kx0), np.full(shape, self.ky0)
        kx = self.profile("kappa0_x", s) if self.profile.has("kappa0_x") else np.full(shape, self.kx0)
        ky = self.profile("kappa0_y", s) if self.profile.has("kappa0_y") else np.full(shape, self.ky0)
        return kx, ky

    def rigidities(self, s) -> np.ndarray:
        """``[(EI)_x, (EI)_y, GJ]`` at ``s``, shape ``(len(s), 3)``."""
        s = np.asarray(s, dtype=float)
        out = np.empty(s.shape + (3,))
        out[..., 0], out[..., 1], out[..., 2] = self.ei_x, self.ei_y, self.gj
        if self.profile is not None:
            for k, name in enumerate(("ei_x", "ei_y", "gj")):
                out[..., k] *= self.profile(name, s)
        return out

    def largest_twist_rate_deg(self) -> float:
        """The largest ``|d twist/ds|``, degrees per unit length (what the rod must resolve)."""
        if self.profile is not None and self.profile.has("twist_deg"):
            return self.profile.largest_rate("twist_deg")
        return abs(self.twist_deg)

    def largest_curvature_deg(self) -> float:
        """The largest natural curvature, degrees per unit length."""
        if self.profile is None:
            return math.degrees(math.hypot(self.kx0, self.ky0))
        grid = np.linspace(0.0, 1.0, 2001)
        kx, ky = self.natural_curvature(grid)
        return math.degrees(float(np.max(np.hypot(kx, ky))))

    @property
    def straight(self) -> bool:
        """Whether the rest state is straight (no natural curvature anywhere)."""
        if self.profile is None:
            return self.kx0 == 0.0 and self.ky0 == 0.0
        return self.largest_curvature_deg() == 0.0

    def untwisted(self) -> "RodParams":
        """The same rod without natural twist (the reference of the relative critical length)."""
        profile = None if self.profile is None else self.profile.without("twist_deg")
        return dataclasses.replace(self, twist_deg=0.0, profile=profile)

    @property
    def turns(self) -> float:
        """Turns of natural twist over the length."""
        return abs(self.twist_deg) / 360.0

    def to_dict(self) -> dict:
        out = {"lam": self.lam, "eta": self.eta, "twist_deg": self.twist_deg, "section": self.section.value,
               "kx0": self.kx0, "ky0": self.ky0}
        if self.profile is not None:
            out["profile"] = self.profile.to_dict()
        return out
