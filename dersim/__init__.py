"""dersim: discrete elastic rods for chiral plants under wind, water and gravity."""

import os as _os

import warp as _wp

# Warp's banner and module-load lines go to stdout, where they would mix with results (and
# break ``--json``); DERSIM_WARP_VERBOSE=1 brings them back.
if _os.environ.get("DERSIM_WARP_VERBOSE", "") not in ("1", "true", "yes"):
    _wp.config.log_level = _wp.LOG_WARNING

from dersim.params import RodParams, Section  # noqa: E402
from dersim.loads import AeroLaw, LoadAero, LoadBody, LoadTipForce, LoadTipMoment  # noqa: E402
from dersim.scene import Scene  # noqa: E402
from dersim.cases import CASES, SPECIMENS, Case, dimensionless, get_case  # noqa: E402

__version__ = "0.2.0"

__all__ = [
    "CASES", "SPECIMENS", "Case", "RodParams", "Scene", "Section", "dimensionless", "get_case",
    "AeroLaw", "LoadAero", "LoadBody", "LoadTipForce", "LoadTipMoment",
]
