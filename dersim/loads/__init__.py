"""External loads. Each is a small frozen class that a scene includes only when it needs it.

A load carries its parameters, a numpy reference of its force law (used by the BVP and by the
post-processing), and a ``wp.func`` of the same law used by the fused relaxation kernel.
"""

from dersim.loads.aero import AeroLaw, LoadAero
from dersim.loads.body import LoadBody
from dersim.loads.terminal import LoadTipForce, LoadTipMoment

LOAD_TYPES = (LoadBody, LoadAero, LoadTipForce, LoadTipMoment)

__all__ = ["AeroLaw", "LoadAero", "LoadBody", "LoadTipForce", "LoadTipMoment", "LOAD_TYPES"]
