"""Branch switching at a branch point, and the automatic bifurcation diagram.

At a simple branch point the equilibria near ``x*`` form two curves; the one being followed has
the tangent ``t``, and the stiffness has a null vector ``phi``. The other leaves ``x*`` with a
tangent in the plane of ``t`` and ``(phi, 0)`` (the algebraic bifurcation equation picks the
combination); for the symmetry-breaking branch points of buckling (pitchforks), it is ``(phi, 0)``
itself. So the new branch is started from ``x* +- ds (phi, 0)`` and corrected on the hyperplane
normal to ``(phi, 0)``: the old branch, tangent to that hyperplane at ``x*``, does not meet it
near ``x* +- ds phi``, and the new one does. Where the kernel is double (an isotropic column
buckles in any plane) the branches form a family turned about the vertical into each other; one
member, along the first null vector, is followed and the result says the kernel was double.
"""

from __future__ import annotations

import numpy as np

from dersim.branch.continuation import Branch, BranchEvent, continuation

__all__ = ["switch", "diagram"]


def switch(branch: Branch, event: BranchEvent, *, to: float | None = None, ds: float = 0.05, directions=(1, -1),
           max_points: int = 200, first_id: int | None = None, on_point=None, on_event=None, **options) -> list[Branch]:
    """The branches through the branch point ``event`` of ``branch``, one per direction along its
    (first) null vector, followed to ``to`` (the parent's end by default) or out of the parent's
    range."""
    if event.type != "branch_point":
        raise ValueError(f"branch switching needs a branch point, got a {event.type} ({event.label})")
    from dersim.branch.problem import BranchProblem

    values = branch.values
    lo, hi = float(np.min(values)), float(np.max(values))
    end = branch.points[-1].value if to is None else float(to)
    problem = BranchProblem(branch.scene, branch.param, branch.n)
    phi = event.null_vector[0].reshape(-1) * problem.sqrt_d
    tangent = np.concatenate([phi / np.linalg.norm(phi), [0.0]])
    out = []
    next_id = (branch.id * 10 + 1) if first_id is None else first_id
    for k, sign in enumerate(directions):
        b = continuation(branch.scene, branch.param, end, n=branch.n, ds=ds, max_points=max_points,
                         start_point=event.x, start_tangent=sign * tangent, bounds=(min(lo, end), max(hi, end)),
                         branch_id=next_id + k, parent=event.label + (" (double kernel: one of a family)"
                                                                      if event.multiplicity == 2 else ""),
                         problem=problem, on_point=on_point, on_event=on_event, **options)
        out.append(b)
    return out


def diagram(scene, param: str, to: float, *, depth: int = 1, on_point=None, on_event=None, **options) -> list[Branch]:
    """The branch from ``scene`` to ``to`` and, to ``depth`` levels, the branches switched onto at
    each of its branch points (both directions, each followed to ``to`` too): AUTO's and
    BifurcationKit's automatic diagram. ``depth = 0`` is the branch alone."""
    root = continuation(scene, param, to, on_point=on_point, on_event=on_event, **options)
    out = [root]
    frontier = [root]
    keep = {k: v for k, v in options.items() if k in ("n", "tol", "locate_tol", "ds_max", "ds_min", "detect")}
    for _ in range(int(depth)):
        nxt = []
        for b in frontier:
            for ev in b.events:
                if ev.type == "branch_point":
                    nxt += switch(b, ev, to=to, ds=options.get("ds", 0.05), max_points=options.get("max_points", 200),
                                  on_point=on_point, on_event=on_event,
                                  **{k: v for k, v in keep.items() if k != "n"})
        out += nxt
        frontier = nxt
    return out
