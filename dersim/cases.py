"""The paper's study cases (Table 2) and wind-tunnel specimens (Table 1), and SI to dimensionless.

``W`` and ``C_Y`` follow docs/physics.md, "Dimensionless groups and outputs": ``W = m g L^2/(EI)_y`` with its
sign giving the direction along ``e_Z`` (``W < 0`` upright under gravity, ``W > 0`` buoyant or
hanging) and ``C_Y = rho U^2 L^3 d / (2 (EI)_y)``.
"""

from __future__ import annotations

from dataclasses import dataclass

from dersim.loads import AeroLaw, LoadAero, LoadBody
from dersim.params import RodParams, Section
from dersim.profile import Profile
from dersim.scene import Scene
from dersim.validate import check_finite, check_positive

__all__ = ["Case", "CASES", "SPECIMENS", "get_case", "case_names", "dimensionless", "G", "RHO_AIR", "RHO_WATER"]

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
    """Map SI specimen data to the dimensionless groups of docs/physics.md, "Dimensionless groups and outputs".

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
    g = check_positive("g", g)
    if mass < 0:
        raise ValueError(f"mass must be >= 0, got {mass}")
    return {
        "W": mass * g * length**2 / ei_y,
        "C_Y": fluid_density * flow_speed**2 * length**3 * width / (2.0 * ei_y),
    }


@dataclass(frozen=True)
class Case:
    """A named case: the rod, its signed weight ``W`` along ``e_Z`` and its Cauchy number.

    ``W < 0`` is upright under its own weight, ``W > 0`` buoyant or hanging (docs/physics.md, "Loads").
    SI data are kept for reference (``length`` [m], ``width`` [m], ``ei_y`` [N m^2], ``mass`` [kg]).
    ``profile`` (``dersim.profile.Profile``) makes its properties vary along the length; a profile
    with a ``twist_deg`` column fixes the twist (``scene``'s ``twist_deg`` must then be left out).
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
    profile: Profile | None = None

    def rod(self, **overrides) -> RodParams:
        twist = 0.0 if self.profile is not None and self.profile.has("twist_deg") else self.twist_deg
        kw = dict(lam=self.lam, eta=self.eta, twist_deg=twist, section=self.section, profile=self.profile)
        kw.update(overrides)
        return RodParams(**kw)

    def scene(self, *, twist_deg: float | None = None, psi0_deg: float = 0.0, cauchy: float | None = None) -> Scene:
        """The case's rod at ``twist_deg`` (default its own), its weight, and flow only when ``C_Y > 0``."""
        rod = self.rod(**({} if twist_deg is None else {"twist_deg": twist_deg}))
        cy = self.cauchy if cauchy is None else check_finite("cauchy", cauchy)
        if cy < 0.0:
            raise ValueError(f"cauchy must be >= 0, got {cauchy!r}")
        loads = []
        if self.W != 0.0:
            loads.append(LoadBody.weight(self.W))
        if cy > 0.0:
            loads.append(LoadAero(cy, AeroLaw.for_section(self.section)))
        return Scene(rod, psi0_deg, tuple(loads))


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
    if not isinstance(name, str):
        raise ValueError(f"case must be one of {case_names()}, got {name!r}")
    if name in CASES:
        return CASES[name]
    if name.upper() in SPECIMENS:
        return SPECIMENS[name.upper()]
    raise ValueError(f"case must be one of {case_names()}, got {name!r}")
