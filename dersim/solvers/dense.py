"""Dense linear algebra on one thread.

The dense matrices of a rod (at most a few thousand unknowns) are factorised fastest on one
thread: OpenBLAS's own threads, on a machine whose cores are busy with other work (a sweep's
workers, a second solve), spin against them and can make a 300 x 300 ``eigh`` 20 times slower
(measured on this project's 2-core machine: 0.82 s against 0.035 s). ``one_thread()`` limits the
BLAS threads for the block it guards. numpy and scipy each load an OpenBLAS of their own, scipy's
only when ``scipy.linalg`` is first imported (the assembled checks do that late, inside a block),
so every entry, an inner one too, limits any BLAS loaded since the outer block began; the outer
block's exit gives each its threads back. An entry costs a few microseconds (the first in a process
about 20 ms: threadpoolctl looks through the loaded libraries), so only the dense checks use it:
the Krylov check's eigenproblems are too small for BLAS to start its threads.
"""

from __future__ import annotations

import contextlib
import functools
import sys
import threading

__all__ = ["one_thread"]

_limited: list = []  # (library, its threads before) of the blocks entered and not left
_depth = 0
_lock = threading.Lock()  # threads of one process (a threaded batch) share the count and the limits


@functools.lru_cache(maxsize=4)
def _blas(with_scipy: bool) -> tuple:
    """The BLAS libraries loaded in the process (threadpoolctl); looked again once scipy's is."""
    from threadpoolctl import ThreadpoolController

    return tuple(lib for lib in ThreadpoolController().lib_controllers if lib.user_api == "blas")


def _limit_new() -> None:
    libs = _blas("scipy.linalg" in sys.modules)
    if len(libs) == len(_limited):
        return
    for lib in libs:
        if all(lib.filepath != done.filepath for done, _ in _limited):
            _limited.append((lib, lib.num_threads))
            lib.set_num_threads(1)


@contextlib.contextmanager
def one_thread():
    """A context in which BLAS and LAPACK run on one thread (a sweep's chunk holds one around every
    stability check it makes; the checks' own blocks inside it limit only what was loaded since)."""
    global _depth
    with _lock:
        _limit_new()
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                while _limited:
                    lib, threads = _limited.pop()
                    lib.set_num_threads(threads)
