"""The scene parameters a branch can be continued in, as lenses on a ``Scene``.

Each parameter reads one number of a scene and writes it back (BifurcationKit calls this a lens):

``W``                  the body force's ``Z`` component (``W e_Z``: ``W < 0`` upright under weight)
``cauchy``             the Cauchy number ``C_Y`` (the flow; the section's drag/lift law when added)
``twist_deg``          the natural twist ``tau0`` over the length, degrees
``psi0_deg``           the root incidence ``psi0``, degrees
``lam``, ``eta``       ``(EI)_y/(EI)_x`` and ``(EI)_y/GJ``
``tip_force_x|y|z``    a component of the dead tip force
``moment_x|y|z``       a component of the fixed-direction tip moment
``profile_scale``      how much of the rod's profile applies (``Profile.scaled``): 0 the uniform
                       rod, 1 the profile as given; a homotopy from the one to the other

``UNITS`` gives the change of each that the continuation's metric weighs like a unit change of
the strains' energy norm: a load unit for loads, a radian for angles, 0.1 for the ratios and the
profile's scale.
"""

from __future__ import annotations

import dataclasses
import math

from dersim.loads import AeroLaw, LoadAero, LoadBody, LoadTipForce, LoadTipMoment
from dersim.scene import Scene

__all__ = ["PARAMETERS", "UNITS", "get_param", "with_param", "check_param"]

_AXIS = {"x": 0, "y": 1, "z": 2}
PARAMETERS = ("W", "cauchy", "twist_deg", "psi0_deg", "lam", "eta",
              "tip_force_x", "tip_force_y", "tip_force_z", "moment_x", "moment_y", "moment_z", "profile_scale")
UNITS = {"W": 1.0, "cauchy": 1.0, "twist_deg": math.degrees(1.0), "psi0_deg": math.degrees(1.0), "lam": 0.1,
         "eta": 0.1, **{f"{k}_{a}": 1.0 for k in ("tip_force", "moment") for a in "xyz"}, "profile_scale": 0.1}


def check_param(name: str) -> str:
    if name not in PARAMETERS:
        raise ValueError(f"param must be one of {', '.join(PARAMETERS)}, got {name!r}")
    return name


def _vector_load(name):
    kind, axis = name.rsplit("_", 1)
    return (LoadTipForce if kind == "tip_force" else LoadTipMoment), _AXIS[axis]


def _profile(scene: Scene):
    profile = scene.rod.profile
    if profile is None:
        raise ValueError("profile_scale needs a rod with a profile (--profile CSV, or RodParams(profile=...))")
    return profile


def get_param(scene: Scene, name: str) -> float:
    """The value of parameter ``name`` in ``scene`` (0 for an absent load)."""
    check_param(name)
    if name == "profile_scale":
        return float(_profile(scene).scale)
    if name in ("twist_deg", "lam", "eta"):
        return float(getattr(scene.rod, name))
    if name == "psi0_deg":
        return float(scene.psi0_deg)
    if name == "W":
        body = scene.load(LoadBody)
        return 0.0 if body is None else float(body.force[2])
    if name == "cauchy":
        aero = scene.load(LoadAero)
        return 0.0 if aero is None else float(aero.cauchy)
    kind, axis = _vector_load(name)
    load = scene.load(kind)
    if load is None:
        return 0.0
    return float((load.force if kind is LoadTipForce else load.moment)[axis])


def _replace_load(scene: Scene, kind, new) -> Scene:
    loads = tuple(load for load in scene.loads if not isinstance(load, kind))
    return Scene(scene.rod, scene.psi0_deg, loads + ((new,) if new is not None else ()))


def with_param(scene: Scene, name: str, value: float) -> Scene:
    """``scene`` with parameter ``name`` set to ``value`` (a load absent from it is added)."""
    check_param(name)
    value = float(value)
    if name == "profile_scale":
        profile = _profile(scene).scaled(value)
        # A profile's twist column sets the rod's twist (RodParams takes it from the profile).
        twist = 0.0 if profile.has("twist_deg") else scene.rod.twist_deg
        rod = dataclasses.replace(scene.rod, profile=profile, twist_deg=twist)
        return Scene(rod, scene.psi0_deg, scene.loads)
    if name in ("twist_deg", "lam", "eta", "psi0_deg"):
        return scene.with_(**{name: value})
    if name == "W":
        body = scene.load(LoadBody)
        force = list(body.force) if body is not None else [0.0, 0.0, 0.0]
        force[2] = value
        return _replace_load(scene, LoadBody, LoadBody(tuple(force)))
    if name == "cauchy":
        aero = scene.load(LoadAero)
        law = aero.law if aero is not None else AeroLaw.for_section(scene.rod.section)
        return _replace_load(scene, LoadAero, LoadAero(value, law))
    kind, axis = _vector_load(name)
    load = scene.load(kind)
    vec = list((load.force if kind is LoadTipForce else load.moment) if load is not None else (0.0, 0.0, 0.0))
    vec[axis] = value
    return _replace_load(scene, kind, kind(tuple(vec)))
