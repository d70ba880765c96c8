"""dersim's Warp kernels: loaded once per process and device, compiled on first use (announced).

Warp compiles a module the first time it is used on a device and keeps the binary in its kernel
cache (``warp.config.kernel_cache_dir``); a fresh cache makes the first solve wait several seconds
per module (docs/solvers.md, "Where the time goes"). ``prepare`` loads every module a solve needs,
says so on stderr in one line when any must be compiled, and returns the time it took, so that a
result can report it apart from the solver's own (``Result.stages``: ``kernels``).
"""

from __future__ import annotations

import importlib
import os
import sys
import time

from dersim._warp import wp

__all__ = ["prepare", "KERNEL_MODULES", "COMPILING"]

KERNEL_MODULES = ("dersim.rod.forces", "dersim.rod.tangent", "dersim.solvers.relax", "dersim.solvers.lanczos")
COMPILING = "dersim: compiling kernels (first run only; they are cached for later runs)"
_READY: set = set()


def _cached(module, device) -> bool:
    block_dim = 1 if device.is_cpu else 256
    ident = module.get_module_identifier(block_dim=block_dim)
    return os.path.isdir(os.path.join(wp.config.kernel_cache_dir, ident))


def prepare(device=None) -> float:
    """Load the kernel modules on ``device`` (the CPU when ``None``); the seconds it took,
    0 when they were loaded already in this process."""
    from dersim.rod.model import resolve_device

    dev = resolve_device(device)
    key = str(dev)
    if key in _READY:
        return 0.0
    t0 = time.perf_counter()
    modules = []
    for name in KERNEL_MODULES:
        importlib.import_module(name)
        modules.append(wp.get_module(name))
    if not all(_cached(m, dev) for m in modules):
        print(COMPILING, file=sys.stderr, flush=True)
    for m in modules:
        wp.load_module(m, device=dev)
    _READY.add(key)
    return time.perf_counter() - t0
