"""What fits in memory: checked before a solve.

A refused input raises ``ValueError`` with one line that names ``n``, the memory it needs, the
machine's, and the largest ``n`` that fits. (What the discrete rod can resolve is checked by
``dersim.rod.resolution``.)
"""

from __future__ import annotations

import os

from dersim.solvers.stability import DENSE_DOF, KRYLOV_STEPS

__all__ = ["check_size", "machine_memory", "memory_needed"]


def machine_memory() -> int:
    """Bytes of physical memory (0 when the system does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 0


def memory_needed(method: str, n: int, rods: int, *, check_stability: bool = True) -> int:
    """Bytes a solve holds at its peak (a generous estimate: 8-byte floats, the arrays named)."""
    vec = 24
    per_rod = 12 * vec * n  # relaxation: strains, velocities, forces, masses, 8 scratch arrays
    per_rod += 10 * vec * (n + 1)  # results: nodes, frames, fields
    if method == "newton":
        per_rod += 4 * 8 * (3 * n) ** 2  # the Jacobian, its shifted copy and the LU factors
    if check_stability:
        if 3 * n <= DENSE_DOF:
            per_rod += 4 * 8 * (3 * n) ** 2
        else:
            per_rod += (KRYLOV_STEPS + 4) * 8 * 3 * n * 3
    return per_rod * rods


def check_size(method: str, n: int, rods: int, *, check_stability: bool = True) -> None:
    total = machine_memory()
    if not total:
        return
    need = memory_needed(method, n, rods, check_stability=check_stability)
    if need > total // 2:
        lo, hi = 2, n
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if memory_needed(method, mid, rods, check_stability=check_stability) > total // 2:
                hi = mid
            else:
                lo = mid
        raise ValueError(f"n = {n} needs about {need / 2**30:.3g} GiB for method {method!r} with {rods} rod(s), more "
                         f"than half of this machine's {total / 2**30:.3g} GiB; use n <= {lo}")
