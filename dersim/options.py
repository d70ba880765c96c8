"""A scene described the way a user gives it: a named case, or none, and options that override it.

``SceneOptions`` is what ``dersim solve`` and ``dersim sweep`` take on the command line, as one
frozen, picklable value (a sweep ships it to its workers and keeps it in its settings file). Its
``scene()`` applies the rule for loads:

* without a case, the default scene's loads (the upright ribbon's weight ``W = -1.93`` and its flow
  ``C_Y = 30``) apply only when no load option is given; any of ``W``, ``body_force``, ``cauchy``,
  ``moment``, ``tip_force`` makes the loads exactly those given;
* with a case, the case's loads apply and an explicit option replaces the load it names (``W`` and
  ``body_force`` the weight, ``cauchy`` the flow); ``W`` and ``body_force`` together give
  ``body force + W e_Z``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from dersim.cases import Case, get_case
from dersim.loads import AeroLaw, LoadAero, LoadBody, LoadTipForce, LoadTipMoment
from dersim.params import RodParams
from dersim.profile import Profile
from dersim.scene import Scene
from dersim.validate import LOAD_MAX, check_in, check_vec3

__all__ = ["SceneOptions", "DEFAULT_ROD", "DEFAULT_LOADS", "LOAD_OPTIONS", "AXES"]

# The paper's upright chiral ribbon in wind (Table 2 "flexible ribbon", tau0 = 360 deg, Fig. 4d).
DEFAULT_ROD = dict(section="ribbon", lam=0.0022, eta=0.675, twist_deg=360.0, psi0_deg=0.0)
DEFAULT_LOADS = dict(W=-1.93, cauchy=30.0)
LOAD_OPTIONS = ("W", "body_force", "cauchy", "moment", "tip_force")
# The options a sweep may vary (each a number).
AXES = ("twist_deg", "psi0_deg", "cauchy", "W", "lam", "eta")


@dataclass(frozen=True)
class SceneOptions:
    """A case (a name, a ``Case``, or ``None``) and the options given over it (``None``: not given).

    ``lift`` is ``"physical"`` (the default) or ``"paper"``, ``lift_axis`` ``"paper"`` (the default)
    or ``"flow-normal"`` (docs/physics.md, "Loads"); ``profile`` a ``Profile`` or ``None``.
    """

    case: str | Case | None = None
    section: str | None = None
    lam: float | None = None
    eta: float | None = None
    twist_deg: float | None = None
    psi0_deg: float | None = None
    W: float | None = None
    body_force: tuple | None = None
    cauchy: float | None = None
    moment: tuple | None = None
    tip_force: tuple | None = None
    lift: str = "physical"
    lift_axis: str = "paper"
    profile: Profile | None = None

    @classmethod
    def from_args(cls, args) -> "SceneOptions":
        """From an ``argparse`` namespace with the scene options (``cli.add_scene_arguments``)."""
        values = {f.name: getattr(args, f.name, None) for f in dataclasses.fields(cls)}
        values["lift"] = values["lift"] or "physical"
        values["lift_axis"] = values["lift_axis"] or "paper"
        profile_path = values["profile"]
        values["profile"] = Profile.read_csv(profile_path) if profile_path is not None else None
        for vec in ("body_force", "moment", "tip_force"):
            if values[vec] is not None:
                values[vec] = tuple(float(v) for v in values[vec])
        return cls(**values)

    def with_(self, **values) -> "SceneOptions":
        return dataclasses.replace(self, **values)

    @property
    def label(self) -> str:
        """The case's name, or ``"custom"``."""
        if self.case is None:
            return "custom"
        return self.case.name if isinstance(self.case, Case) else get_case(self.case).name

    def _case(self) -> Case | None:
        if self.case is None or isinstance(self.case, Case):
            return self.case
        return get_case(self.case)

    def scene(self) -> Scene:
        """The Scene these options describe (the rule for loads is in the module docstring)."""
        case = self._case()
        rod_values = dict(DEFAULT_ROD)
        loads = dict(DEFAULT_LOADS)
        explicit = any(getattr(self, k) is not None for k in LOAD_OPTIONS)
        profile = self.profile
        if case is not None:
            rod_values.update(section=case.section.value, lam=case.lam, eta=case.eta, twist_deg=case.twist_deg)
            loads = dict(W=case.W, cauchy=case.cauchy)
            profile = profile if profile is not None else case.profile
        elif explicit:
            loads = dict(W=0.0, cauchy=0.0)
        for key in ("section", "lam", "eta", "twist_deg", "psi0_deg"):
            if getattr(self, key) is not None:
                rod_values[key] = getattr(self, key)
        twist = rod_values["twist_deg"]
        if profile is not None and profile.has("twist_deg"):
            # The profile fixes the twist; an explicit twist_deg that disagrees is refused by RodParams.
            twist = 0.0 if self.twist_deg is None else self.twist_deg
        rod = RodParams(lam=rod_values["lam"], eta=rod_values["eta"], twist_deg=twist,
                        section=rod_values["section"], profile=profile)
        # Each load option checked under its own name (the CLI's), before the loads check their sum.
        if self.W is not None:
            check_in("--W", self.W, -LOAD_MAX, LOAD_MAX, closed_high=True)
        for name, value in (("--body-force", self.body_force), ("--moment", self.moment), ("--tip-force", self.tip_force)):
            if value is not None:
                check_vec3(name, value, LOAD_MAX)
        if self.W is not None or self.body_force is not None:
            body = list(self.body_force) if self.body_force is not None else [0.0, 0.0, 0.0]
            body[2] += self.W if self.W is not None else 0.0
        else:
            body = [0.0, 0.0, loads["W"]]
        cauchy = check_in("--cauchy", loads["cauchy"] if self.cauchy is None else self.cauchy, 0.0, LOAD_MAX,
                          closed_high=True)
        out = []
        if any(v != 0.0 for v in body):
            out.append(LoadBody(tuple(body)))
        if cauchy > 0:
            out.append(LoadAero(cauchy, AeroLaw.for_section(rod.section, self.lift, self.lift_axis)))
        if self.moment is not None:
            out.append(LoadTipMoment(tuple(self.moment)))
        if self.tip_force is not None:
            out.append(LoadTipForce(tuple(self.tip_force)))
        return Scene(rod, rod_values["psi0_deg"], tuple(out))

    def to_dict(self) -> dict:
        """The options given (for a sweep's settings file), the profile as its table."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None or (f.name == "lift_axis" and v == "paper"):  # the default, as files before it say
                continue
            if f.name == "case":
                v = self.label
            elif f.name == "profile":
                v = v.to_dict()
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out
