"""External loads. Each is a small frozen class that a scene includes only when it needs it.

A load carries its parameters, a numpy reference of its law (used by the BVP and the measurement
of results) and, where the kernels need one, a ``wp.func`` of the same law.
"""

from dersim.loads.aero import AeroLaw, LoadAero
from dersim.loads.body import LoadBody
from dersim.loads.terminal import LoadTipForce, LoadTipMoment

LOAD_TYPES = (LoadBody, LoadAero, LoadTipForce, LoadTipMoment)

__all__ = ["AeroLaw", "LoadAero", "LoadBody", "LoadTipForce", "LoadTipMoment", "LOAD_TYPES"]
