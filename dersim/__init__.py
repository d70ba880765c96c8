"""dersim: discrete elastic rods for chiral plants under wind, water and gravity.

The public names below are loaded on first use (PEP 562): ``import dersim`` costs a few
milliseconds, and Warp (``dersim._warp``) is imported by the first module that computes with it."""

import importlib as _importlib

# Where each public name lives.
_PUBLIC = {
    "RodParams": "dersim.params", "Section": "dersim.params",
    "AeroLaw": "dersim.loads", "LoadAero": "dersim.loads", "LoadBody": "dersim.loads",
    "LoadTipForce": "dersim.loads", "LoadTipMoment": "dersim.loads",
    "Scene": "dersim.scene",
    "CASES": "dersim.cases", "SPECIMENS": "dersim.cases", "Case": "dersim.cases",
    "dimensionless": "dersim.cases", "get_case": "dersim.cases",
    "CUDA_DRIVER_MISSING": "dersim._warp", "drop_harmless_warp_lines": "dersim._warp",
}

__all__ = [
    "CASES", "SPECIMENS", "Case", "RodParams", "Scene", "Section", "dimensionless", "get_case",
    "AeroLaw", "LoadAero", "LoadBody", "LoadTipForce", "LoadTipMoment",
]


def __getattr__(name):
    if name == "__version__":
        # One source of the version: pyproject.toml, through the installed package's metadata.
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("dersim")
        except PackageNotFoundError:  # a source tree on sys.path, never installed
            value = "0+unknown"
    elif name in _PUBLIC:
        value = getattr(_importlib.import_module(_PUBLIC[name]), name)
    else:
        raise AttributeError(f"module 'dersim' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_PUBLIC) | {"__version__"})


def library_loads(names) -> bool:
    """Whether a shared library of one of ``names`` loads (``ctypes``; a failed load costs well
    under a millisecond)."""
    import ctypes

    for name in names:
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return False
