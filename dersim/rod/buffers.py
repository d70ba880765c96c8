"""Device arrays a solver writes and reads many times, and launches recorded once.

On the CPU a Warp array's ``numpy()`` is a view of its own memory, so writing into that view and
copying out of it costs what numpy costs (a few microseconds for a rod), where ``assign`` and a
fresh ``numpy()`` cost tens; a launch recorded once (``record_cmd=True``) and replayed skips the
packing of its arguments, about 100 microseconds for the rod's structs (docs/solvers.md, "Where
the time goes"). On a GPU the same calls copy explicitly.
"""

from __future__ import annotations

import numpy as np
from dersim._warp import wp

__all__ = ["HostArray", "record", "launch_first"]


class HostArray:
    """A device array with a host window: ``write(values)``, ``read()`` (a copy) and ``view()``."""

    def __init__(self, count: int, dtype, device, shape=None):
        self.array = wp.zeros(count, dtype=dtype, device=device)
        self._cpu = self.array.device.is_cpu
        self._view = self.array.numpy() if self._cpu else None
        self.shape = shape

    def write(self, values) -> None:
        values = np.asarray(values)
        if self._cpu:
            self._view.reshape(-1)[: values.size] = values.reshape(-1)
        else:
            host = self.array.numpy()
            host.reshape(-1)[: values.size] = values.reshape(-1)
            self.array.assign(host)

    def read(self, count: int | None = None) -> np.ndarray:
        """A copy of the first ``count`` elements (all by default), shaped ``shape`` when given."""
        host = self._view if self._cpu else self.array.numpy()
        out = np.array(host[:count] if count is not None else host)
        return out.reshape(self.shape) if self.shape is not None and count is None else out

    def view(self) -> np.ndarray:
        """The host window itself on the CPU (no copy: valid until the next launch writes it), a
        copy elsewhere."""
        return self._view if self._cpu else self.array.numpy()

    def zero(self) -> None:
        self.array.zero_()


def record(kernel, dim: int, inputs, device):
    """A launch of ``kernel`` over ``dim`` threads, recorded once: ``.launch()`` replays it and
    ``.set_dim(k)`` runs the first ``k`` threads."""
    return wp.launch(kernel, dim=dim, inputs=inputs, device=device, record_cmd=True)


def launch_first(launch, threads: int) -> None:
    """Replay a recorded launch over its first ``threads`` threads (a batch of fewer rods than its
    arrays hold); its size is changed only where it differs (``set_dim`` costs microseconds)."""
    if launch.bounds.size != threads:
        launch.set_dim(threads)
    launch.launch()
