"""The accuracy knob: the cheapest solve whose root moment and drag meet a relative accuracy.

The discrete rod converges at second order in ``h = 1/N`` (docs/convergence.md), so two
resolutions give Richardson's estimate of the finer one's error,
``e(N) ~ |q(N) - q(N')| / ((N/N')^2 - 1)`` for ``q = Mbar, D``. The BVP is adaptive: its error
follows its collocation tolerance, and two tolerances a decade apart give the estimate.
"""

from __future__ import annotations

import numpy as np

from dersim.results import Result, Stage, Status
from dersim.scene import Scene
from dersim.solvers.solve import largest_fitting, machine_memory, memory_needed, solve_batch
from dersim.rod.model import check_reachable, min_edges
from dersim.solvers.ladder import nested
from dersim.solvers.stability import RITZ_RTOL
from dersim.validate import TOL_MAX, check_choice, check_in, check_int

__all__ = ["solve_to_accuracy", "solve_to_accuracy_batch", "relative_change", "richardson", "ACCURACY_N0",
           "ACCURACY_MARGIN", "ACCURACY_SAFETY", "ACCURACY_N_MAX", "accuracy_tol", "solve_grouped"]

ACCURACY_N0 = 24  # the first pair of resolutions is (N0, 2 N0)
BVP_VERDICT_N = 96  # the discrete rod that gives a BVP solved to an accuracy its stability (bvp_stability)
ACCURACY_MARGIN = 2.0  # the estimate must be below accuracy / MARGIN: it is itself only ~30 % accurate
ACCURACY_SAFETY = 1.2  # the next resolution aims 1.2^2 below that
ACCURACY_N_MAX = 4096  # the finest rod the knob tries
BVP_TOL_RATIO = 10.0  # the BVP's two tolerances, accuracy / 10 and accuracy / 100
BVP_TOL_MIN = 1e-10


def relative_change(a: float, b: float) -> float:
    """``|a - b|`` relative to the larger of the two (0 when both are 0)."""
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale > 0 else 0.0


def richardson(fine: Result, coarse: Result, ratio: float) -> float:
    """The estimated relative error of ``fine`` in ``Mbar`` and ``D`` from a coarser second-order
    solve, ``ratio = N_fine / N_coarse``."""
    return max(relative_change(fine.root_bending_moment, coarse.root_bending_moment),
               relative_change(fine.drag, coarse.drag)) / (ratio**2 - 1.0)


def accuracy_tol(accuracy: float) -> float:
    """The residual tolerance of the solves behind an accuracy: far below the error to resolve."""
    return min(1e-6, accuracy / 100.0)


def next_resolution(n: int, estimate: float, accuracy: float) -> int:
    """The resolution whose second-order error should be ``accuracy / MARGIN / SAFETY^2``."""
    return nested(int(np.ceil(n * np.sqrt(estimate * ACCURACY_MARGIN / accuracy) * ACCURACY_SAFETY)))


def solve_to_accuracy(scene: Scene, accuracy: float, *, method: str = "dr", n_max: int = ACCURACY_N_MAX,
                      device=None) -> Result:
    """The discrete rod at the least ``N`` (or the BVP at the loosest tolerance) whose root moment
    and drag meet ``accuracy``, relative.

    Starting from ``(24, 48)`` edges (or the fewest that resolve the natural twist), ``N`` grows to
    ``1.2 N sqrt(2 e / accuracy)`` until the estimate for the last pair is below ``accuracy / 2``
    (the estimate is itself rough on coarse rods). Each finer rod starts from the coarser
    equilibrium. Every resolution gets a stability verdict, so that the pair compared is on the
    stable branch: the straight rod past buckling is an exact equilibrium at every ``N`` and,
    compared with itself, would claim no error for the bent state that replaces it.

    The result reports ``error_estimate`` and, in ``notes``, the resolutions tried; a target not
    reached by ``n_max`` makes it not converged.
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a Scene, got {type(scene).__name__}")
    accuracy = check_in("accuracy", accuracy, 1e-7, 1.0)
    check_choice("method", method, ("dr", "newton", "bvp"))
    if method == "bvp":
        from dersim.solvers.solve import bvp_stability

        res = _bvp_to_accuracy(scene, accuracy)
        if res.converged:
            bvp_stability(res, nested(max(BVP_VERDICT_N, min_edges(scene))), device=device)
        return res
    return solve_to_accuracy_batch([scene], accuracy, method=method, n_max=n_max, device=device)[0]


def solve_to_accuracy_batch(scenes, accuracy: float, *, method: str = "dr", n_max: int = ACCURACY_N_MAX,
                            device=None, eigenvalue_rtol: float = RITZ_RTOL) -> list[Result]:
    """``solve_to_accuracy`` of each scene, the discrete rod only: each follows its own resolutions,
    and those at the same ``N`` in the same round are solved as one batch (a rod's solve does not
    depend on the others of its batch, so each result is the one it would get alone).
    ``eigenvalue_rtol``: as ``solve_batch``'s (the stability checks on the way)."""
    accuracy = check_in("accuracy", accuracy, 1e-7, 1.0)
    check_choice("method", method, ("dr", "newton"))
    n_max = check_int("n_max", n_max, 8)
    tol = accuracy_tol(accuracy)
    if isinstance(scenes, Scene):
        raise ValueError("scenes must be a list of Scenes (solve_to_accuracy(scene, ...) solves one)")
    scenes = list(scenes)
    for sc in scenes:
        if not isinstance(sc, Scene):
            raise ValueError(f"scenes must be Scene objects, got {type(sc).__name__}")
        check_reachable(sc)
    n_prev = [nested(max(ACCURACY_N0, min_edges(sc))) for sc in scenes]
    for sc, m in zip(scenes, n_prev):
        _check_pair_fits(sc, m, method)
    prev = solve_grouped(scenes, n_prev, [None] * len(scenes), method, tol, device, eigenvalue_rtol)
    n = [2 * m for m in n_prev]
    tried = [[m] for m in n_prev]
    solves = [[r] for r in prev]
    out: list[Result | None] = [None] * len(scenes)
    active = list(range(len(scenes)))
    while active:
        cur = dict(zip(active, solve_grouped([scenes[i] for i in active], [n[i] for i in active],
                                              [prev[i] if prev[i].converged else None for i in active],
                                              method, tol, device, eigenvalue_rtol)))
        cold = [i for i in active if not cur[i].converged and prev[i].converged]
        for i in cold:
            solves[i].append(cur[i])  # the warm attempt's time and steps count too
        cur.update(zip(cold, solve_grouped([scenes[i] for i in cold], [n[i] for i in cold], [None] * len(cold),
                                            method, tol, device, eigenvalue_rtol)))
        going = []
        for i in active:
            c = cur[i]
            solves[i].append(c)
            tried[i].append(n[i])
            if not (c.converged and prev[i].converged):
                c.error_estimate = float("nan")
                c.notes.append(f"resolutions tried: {tried[i]}")
                c.reason += "; accuracy not established (a solve on the way did not converge)"
                if c.converged:
                    c.status = Status.FAILED
                out[i] = _with_every_stage(c, solves[i])
                continue
            est = richardson(c, prev[i], n[i] / n_prev[i])
            if est <= accuracy / ACCURACY_MARGIN or n[i] >= n_max:
                c.error_estimate = float(est)
                c.notes.append(f"resolutions tried: {tried[i]}")
                if est > accuracy / ACCURACY_MARGIN:
                    not_reached(c, accuracy, n_max)
                out[i] = _with_every_stage(c, solves[i])
                continue
            n_prev[i], prev[i] = n[i], c
            n[i] = min(max(next_resolution(n[i], est, accuracy), n[i] + 2), n_max)
            going.append(i)
        active = going
    return out


def _check_pair_fits(scene: Scene, n: int, method: str) -> None:
    """``ValueError`` where the first pair of resolutions, ``n`` and ``2 n``, is more than half of this
    machine's memory: the twist sets ``n``, and no smaller ``N`` is a choice the user can make here."""
    total = machine_memory()
    need = memory_needed(method, 2 * n, 1)
    if total and need > total // 2:
        most = largest_fitting(lambda m: memory_needed(method, m, 1), 2 * n)
        raise ValueError(f"the natural twist or curvature needs n >= {min_edges(scene)}, so the accuracy mode "
                         f"compares n = {n} with n = {2 * n}, which needs about {need / 2**30:.3g} GiB, more than half "
                         f"of this machine's {total / 2**30:.3g} GiB: lower it, or solve at one n (n <= {most} fits)")


def not_reached(result: Result, accuracy: float, n_max: int) -> None:
    """Mark ``result``, at ``n_max`` with its ``error_estimate`` past ``accuracy``, as failed, and say why."""
    result.status = Status.FAILED
    result.reason += (f"; accuracy {accuracy:g} not reached by n_max = {n_max} "
                      f"(estimate {result.error_estimate:.1e})")


def solve_grouped(scenes, ns, initial, method, tol, device, eigenvalue_rtol=RITZ_RTOL) -> list[Result]:
    """Each scene solved at its own N (``ns``) from its own start (``initial``): those at the same N
    in one batch, in increasing N."""
    by_n: dict[int, list[int]] = {}
    for k, m in enumerate(ns):
        by_n.setdefault(m, []).append(k)
    out: list[Result | None] = [None] * len(scenes)
    for m, idx in sorted(by_n.items()):
        got = solve_batch([scenes[k] for k in idx], m, method=method, tol=tol, device=device,
                          initial=[initial[k] for k in idx], eigenvalue_rtol=eigenvalue_rtol)
        for k, r in zip(idx, got):
            out[k] = r
    return out


def _with_every_stage(result: Result, solves) -> Result:
    """``result`` with the stages and steps of every solve behind it, each stage named with its N."""
    result.stages = [Stage(f"n={r.n} {st.name}", st.wall_time_s, st.iterations)
                     for r in solves for st in (r.stages or [Stage(r.method, r.wall_time_s, r.iterations)])]
    result.wall_time_s = sum(st.wall_time_s for st in result.stages)
    result.iterations = sum(r.iterations for r in solves)
    return result


def _bvp_to_accuracy(scene: Scene, accuracy: float) -> Result:
    from dersim.solvers.bvp import solve_bvp  # scipy.integrate: 0.3 s of start-up for the BVP alone

    loose = solve_bvp(scene, tol=min(max(accuracy / BVP_TOL_RATIO, BVP_TOL_MIN), TOL_MAX))
    tight = solve_bvp(scene, tol=min(max(accuracy / BVP_TOL_RATIO**2, BVP_TOL_MIN), TOL_MAX), initial=loose if loose.converged else None)
    tight = _with_every_stage(tight, [loose, tight])
    if not (loose.converged and tight.converged):
        tight.error_estimate = float("nan")
        if tight.converged:
            tight.status = Status.FAILED
        tight.reason += "; accuracy not established (a solve on the way did not converge)"
        return tight
    # The tighter solve's error is at most about the difference of the two (its own is ~10x smaller).
    est = max(relative_change(tight.root_bending_moment, loose.root_bending_moment),
              relative_change(tight.drag, loose.drag)) / BVP_TOL_RATIO
    tight.error_estimate = float(est)
    tight.notes.append(f"collocation tolerances {accuracy / BVP_TOL_RATIO:g} and {accuracy / BVP_TOL_RATIO**2:g}")
    if est > accuracy / ACCURACY_MARGIN:
        tight.status = Status.FAILED
        tight.reason += f"; accuracy {accuracy:g} not reached (estimate {est:.1e})"
    return tight
