"""Warp, started quietly: every dersim module that uses Warp imports it from here (``from
dersim._warp import wp``), so that Warp's log level is set and its harmless start-up line dropped
before its first use, whichever module comes first. ``import dersim`` itself does not import Warp
(about a second of start-up): the CLI parses its arguments, and answers ``--help``, without it."""

import os as _os
import sys as _sys

import warp as wp

from dersim import library_loads

__all__ = ["wp", "CUDA_DRIVER_MISSING", "drop_harmless_warp_lines"]

_VERBOSE = _os.environ.get("DERSIM_WARP_VERBOSE", "") in ("1", "true", "yes")

# Warp's banner and module-load lines go to stdout, where they would mix with results (and
# break ``--json``); DERSIM_WARP_VERBOSE=1 brings them back.
if not _VERBOSE:
    wp.config.log_level = wp.LOG_WARNING

# What Warp's native library prints while it starts on a machine without the NVIDIA driver. It is
# harmless where no CUDA device is asked for, and one that is asked for is refused anyway
# ("Invalid device identifier: cuda:0").
CUDA_DRIVER_MISSING = "Warp CUDA warning: Could not find or load the NVIDIA CUDA driver"


def _cuda_driver_loadable() -> bool:
    """Whether Warp will find a CUDA driver: its own search (``libcuda.so``, ``libcuda.so.1``;
    ``nvcuda.dll``)."""
    names = {"linux": ("libcuda.so", "libcuda.so.1"), "win32": ("nvcuda.dll",)}.get(_sys.platform)
    return True if names is None else library_loads(names)  # None: macOS, where Warp has no CUDA and says nothing


def drop_harmless_warp_lines(text: str) -> str:
    """``text`` (what Warp printed to stderr while starting) without the missing-driver line."""
    return "".join(line for line in text.splitlines(keepends=True) if not line.startswith(CUDA_DRIVER_MISSING))


def _init_warp_quietly() -> None:
    """Start Warp with its native stderr captured, and pass on everything but the missing-driver line.

    Warp's C library writes that line with ``fprintf(stderr)`` when it starts, which no Warp setting
    turns off, so dersim starts Warp itself (about 50 ms that the first solve would pay anyway),
    only where the driver is missing: with a driver Warp says nothing and starts on first use."""
    import tempfile

    try:
        saved = _os.dup(2)
    except OSError:  # no stderr to redirect
        wp.init()
        return
    with tempfile.TemporaryFile() as capture:
        try:
            _sys.stderr.flush()
            _os.dup2(capture.fileno(), 2)
            wp.init()
        finally:
            _os.dup2(saved, 2)
            _os.close(saved)
        capture.seek(0)
        rest = drop_harmless_warp_lines(capture.read().decode(errors="replace"))
    if rest:
        _sys.stderr.write(rest)
        _sys.stderr.flush()


if not _VERBOSE and not _cuda_driver_loadable():
    _init_warp_quietly()
