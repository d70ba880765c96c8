"""dersim: discrete elastic rods for chiral plants under wind, water and gravity."""

from dersim.params import CASES, SPECIMENS, Case, RodParams, Scene, Section, dimensionless, get_case
from dersim.loads import AeroLaw, LoadAero, LoadBody, LoadTipForce, LoadTipMoment
from dersim.results import Result

__version__ = "0.1.0"

__all__ = [
    "CASES", "SPECIMENS", "Case", "RodParams", "Scene", "Section", "dimensionless", "get_case",
    "AeroLaw", "LoadAero", "LoadBody", "LoadTipForce", "LoadTipMoment", "Result",
]
