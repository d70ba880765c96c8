"""Dense linear algebra on one thread.

The dense matrices of a rod (at most a few thousand unknowns) are factorised fastest on one
thread: OpenBLAS's own threads, on a machine whose cores are busy with other work (a sweep's
workers, a second solve), spin against them and can make a 300 x 300 ``eigh`` 20 times slower
(measured on this project's 2-core machine: 0.82 s against 0.035 s). ``one_thread()`` limits the
BLAS threads for the block it guards (threadpoolctl, about 50-130 microseconds a block; nothing
for a block inside another).
"""

from __future__ import annotations

import contextlib
import functools

__all__ = ["one_thread"]

_depth = 0  # one_thread blocks entered and not left: an inner one has nothing to set


@functools.lru_cache(maxsize=1)
def _controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


@contextlib.contextmanager
def one_thread():
    """A context in which BLAS and LAPACK run on one thread; inside another such block it costs
    nothing (a sweep's chunk holds one around every stability check it makes)."""
    global _depth
    outer = _controller().limit(limits=1, user_api="blas") if _depth == 0 else contextlib.nullcontext()
    with outer:
        _depth += 1
        try:
            yield
        finally:
            _depth -= 1
