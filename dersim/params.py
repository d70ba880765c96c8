"""Rod and scene parameters, and the paper's specimens and study cases.

Everything here is dimensionless with the rod length ``L = 1`` and the easy bending rigidity
``(EI)_y = 1`` (``physics.md`` section 5). Parameters are frozen dataclasses validated at
construction, so a bad value fails where it is written, with the parameter's name and range.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = [
    "Section",
    "RodParams",
    "Scene",
    "Case",
    "CASES",
    "SPECIMENS",
    "get_case",
    "case_names",
    "dimensionless",
    "check_finite",
    "check_positive",
]


class Section(enum.Enum):
    """Cross-section shape: it picks the sectional drag/lift law (``physics.md`` section 4)."""

    RIBBON = "ribbon"
    CIRCULAR = "circular"

    @classmethod
    def parse(cls, value: "Section | str") -> "Section":
        if isinstance(value, Section):
            return value
        try:
            return cls(str(value).lower())
        except ValueError:
            raise ValueError(
                f"section must be one of {[s.value for s in cls]}, got {value!r}"
            ) from None


def check_finite(name: str, value) -> float:
    """Return ``value`` as a float, or raise ``ValueError`` naming ``name`` if it is not finite."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return v


def check_positive(name: str, value) -> float:
    v = check_finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def check_vec3(name: str, value) -> tuple[float, float, float]:
    try:
        vals = tuple(value)
    except TypeError:
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}") from None
    if len(vals) != 3:
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return tuple(check_finite(f"{name}[{i}]", v) for i, v in enumerate(vals))


@dataclass(frozen=True)
class RodParams:
    """A uniform, naturally straight or curved, naturally twisted rod of length 1 with ``(EI)_y = 1``.

    Attributes
    ----------
    lam : float
        ``lambda = (EI)_y/(EI)_x`` in ``(0, 1]`` for the paper's sections (``(EI)_x = 1/lambda``);
        values above 1 are accepted (a rod stiffer about ``e_y``).
    eta : float
        ``eta = (EI)_y/GJ`` > 0 (``GJ = 1/eta``).
    twist_deg : float
        Intrinsic twist ``tau0`` as the total angle over the length, degrees; positive is
        right-handed about ``e_z`` (``physics.md`` section 2).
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
        The load terms (``dersim.loads``), each present only when the scene needs it.
    """

    rod: RodParams = field(default_factory=RodParams)
    psi0_deg: float = 0.0
    loads: tuple = ()

    def __post_init__(self):
        from dersim.loads import LOAD_TYPES

        if not isinstance(self.rod, RodParams):
            raise ValueError(f"rod must be a RodParams, got {type(self.rod).__name__}")
        object.__setattr__(self, "psi0_deg", check_finite("psi0_deg", self.psi0_deg))
        loads = tuple(self.loads)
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
        return math.radians(self.psi0_deg)

    def clamp_frame(self) -> np.ndarray:
        """Rows ``e_x(0), e_y(0), e_z(0)`` of the clamp (``physics.md`` section 2)."""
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
        rod_fields = {k: changes.pop(k) for k in list(changes) if k in RodParams.__dataclass_fields__}
        rod = replace(self.rod, **rod_fields) if rod_fields else self.rod
        return replace(self, rod=rod, **changes)

    def load_scale(self) -> float:
        """A per-unit-length load magnitude used to normalise residuals (at least 1)."""
        return max([1.0] + [load.magnitude() for load in self.loads])


# ---------------------------------------------------------------------------------------------
# The paper's cases (Table 2) and specimens (Table 1)
# ---------------------------------------------------------------------------------------------

G = 9.81
RHO_AIR = 1.2
RHO_WATER = 1000.0


def dimensionless(
    *,
    length: float,
    width: float,
    ei_y: float,
    mass: float = 0.0,
    flow_speed: float = 0.0,
    fluid_density: float = RHO_AIR,
    g: float = G,
) -> dict:
    """Map SI specimen data to the dimensionless groups of ``physics.md`` section 5.

    Parameters
    ----------
    length : float
        ``L`` [m].
    width : float
        ``d`` [m], the width that meets the flow (ribbon width or rod diameter).
    ei_y : float
        Easy bending rigidity ``(EI)_y`` [N m^2].
    mass : float
        Whole mass ``m`` [kg] (net of buoyancy for a submerged plant).
    flow_speed : float
        ``U`` [m/s].
    fluid_density : float
        ``rho`` [kg/m^3].

    Returns
    -------
    dict with ``W = m g L^2/(EI)_y`` (magnitude; the scene gives its direction) and
    ``C_Y = rho U^2 L^3 d / (2 (EI)_y)``.
    """
    length = check_positive("length", length)
    width = check_positive("width", width)
    ei_y = check_positive("ei_y", ei_y)
    mass = check_finite("mass", mass)
    flow_speed = check_finite("flow_speed", flow_speed)
    fluid_density = check_positive("fluid_density", fluid_density)
    if mass < 0:
        raise ValueError(f"mass must be >= 0, got {mass}")
    return {
        "W": mass * g * length**2 / ei_y,
        "C_Y": fluid_density * flow_speed**2 * length**3 * width / (2.0 * ei_y),
    }


@dataclass(frozen=True)
class Case:
    """A named case: the rod, its signed weight ``W`` along ``e_Z`` and its Cauchy number.

    ``W < 0`` is upright under its own weight, ``W > 0`` buoyant or hanging (``physics.md`` s. 4).
    SI data are kept for reference (``length`` [m], ``width`` [m], ``ei_y`` [N m^2], ``mass`` [kg]).
    """

    name: str
    description: str
    lam: float
    eta: float
    W: float
    cauchy: float
    section: Section
    twist_deg: float = 0.0
    length: float | None = None
    width: float | None = None
    ei_y: float | None = None
    mass: float | None = None

    def rod(self, **overrides) -> RodParams:
        kw = dict(lam=self.lam, eta=self.eta, twist_deg=self.twist_deg, section=self.section)
        kw.update(overrides)
        return RodParams(**kw)


# Table 2: study cases of Fig. 5 (W and C_Y as printed in the paper).
CASES = {
    c.name: c
    for c in [
        Case("flexible-ribbon", "ABS ribbon, upright (Table 2)", 0.0022, 0.675, -1.93, 30.0,
             Section.RIBBON, length=0.40, width=0.0254, ei_y=0.01),
        Case("eelgrass", "Zostera blade, buoyant in current (Table 2)", 0.0019, 1.0, 20.0, 30.0,
             Section.RIBBON, length=0.40, width=0.008, ei_y=2.8e-5),
        Case("cattail", "Typha leaf, upright (Table 2)", 0.032, 1.0, -6.6, 30.0,
             Section.RIBBON, length=0.65, width=0.0076, ei_y=0.87e-3),
        Case("weightless-rod", "reinforced foam rod without weight (Table 2)", 0.16, 1.25, 0.0, 30.0,
             Section.CIRCULAR, length=0.26, width=0.019, ei_y=0.0033),
        Case("daffodil", "daffodil stem, circular drag law (Table 2)", 0.5, 13.3, -0.92, 30.0,
             Section.CIRCULAR, length=0.27, width=0.0085, ei_y=0.012),
    ]
}


def _specimen(name, L_cm, d_cm, ei_y, eta, lam, mass_g, twist_deg, section):
    groups = dimensionless(length=L_cm / 100, width=d_cm / 100, ei_y=ei_y, mass=mass_g / 1000)
    return Case(
        name,
        f"Table 1 specimen {name} ({section.value}, tau0 = {twist_deg:g} deg), hanging, no flow",
        lam, eta, groups["W"], 0.0, section, twist_deg,
        length=L_cm / 100, width=d_cm / 100, ei_y=ei_y, mass=mass_g / 1000,
    )


# Table 1: the wind-tunnel specimens. The specimens hang from the balance, so their weight
# pulls along the rod (+W); the horizontal cantilever of Fig. 2a turns it with a scene body force.
SPECIMENS = {
    c.name: c
    for c in [
        _specimen("C1", 26, 1.9, 0.0036, 1.25, 0.16, 25, 0, Section.CIRCULAR),
        _specimen("C2", 26, 1.9, 0.0036, 1.25, 0.16, 25, 90, Section.CIRCULAR),
        _specimen("C3", 26, 1.9, 0.0036, 1.25, 0.16, 25, 180, Section.CIRCULAR),
        _specimen("C4", 26, 1.9, 0.0029, 1.25, 0.13, 20, 270, Section.CIRCULAR),
        _specimen("C5", 26, 1.9, 0.0029, 1.25, 0.13, 20, 360, Section.CIRCULAR),
        _specimen("C6", 26, 1.9, 0.0029, 1.25, 0.13, 20, 720, Section.CIRCULAR),
        _specimen("S1", 40, 2.5, 0.010, 0.675, 0.0022, 13, 0, Section.RIBBON),
        _specimen("S2", 40, 2.5, 0.010, 0.675, 0.0022, 13, 90, Section.RIBBON),
        _specimen("S3", 40, 2.5, 0.010, 0.675, 0.0022, 13, 180, Section.RIBBON),
        _specimen("S4", 40, 2.5, 0.010, 0.675, 0.0022, 13, 270, Section.RIBBON),
        _specimen("S5", 40, 2.5, 0.010, 0.675, 0.0022, 13, 360, Section.RIBBON),
    ]
}


def case_names() -> list[str]:
    return list(CASES) + list(SPECIMENS)


def get_case(name: str) -> Case:
    """A Table 2 case or Table 1 specimen by name (``flexible-ribbon``, ``C3``...)."""
    if name in CASES:
        return CASES[name]
    if name.upper() in SPECIMENS:
        return SPECIMENS[name.upper()]
    raise ValueError(f"case must be one of {case_names()}, got {name!r}")
