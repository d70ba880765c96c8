"""One entry point for every solver: ``solve(scene, n, method=...)``.

Methods
-------
``"dr"``
    Dynamic relaxation of the discrete rod (``relax.py``): explicit FIRE pseudo-time steps.
``"newton"``
    The same discrete rod solved coarse to fine: on a coarse rod (``N0 = N / 2^k`` in [12, 24]
    when there is one, at least 12 edges a turn of natural twist), Newton from the straight rod
    (``newton.py``), or where that fails, FIRE to a loose residual and Newton from there; each
    doubling of N starts Newton from the coarser equilibrium's interpolated strains. A warm
    start (a sweep's neighbour) goes to Newton at N directly. Same answer as ``"dr"`` (the same
    equations), in a fraction of the time; the stability check then leaves any unstable
    equilibrium Newton stopped on.
``"bvp"``
    The continuum Kirchhoff rod with ``scipy.integrate.solve_bvp`` (``bvp.py``), the reference.
"""

from __future__ import annotations

import time

import numpy as np

from dersim.params import Scene, check_finite
from dersim.relax import RelaxOptions, relax_batch
from dersim.results import Result

METHODS = ("dr", "newton", "bvp")
COARSE_N = 16  # edges of the rod that FIRE relaxes first in the "newton" method
COARSE_TOL = 1e-3  # residual FIRE stops at before Newton takes over
FALLBACK_ITER = 400_000  # FIRE steps a failed Newton solve gets before the failure is reported
WARM_ITER = 15  # Newton steps a warm start gets before the point starts again cold
COLD_ITER = 40  # Newton steps from the straight coarse rod before FIRE relaxes it instead
NEUTRAL = 1e-6  # relative size below which a stiffness eigenvalue counts as zero
STABILITY_KICK = 0.02  # largest nodal displacement of the step along an unstable mode (L = 1)
ESCAPE_TOL = 1e-4  # residual at which FIRE, leaving an unstable equilibrium, hands over to Newton


def _check(n, tol, method):
    if method not in METHODS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
    if int(n) != n or n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    tol = check_finite("tol", tol)
    if not 0.0 < tol < 1.0:
        raise ValueError(f"tol must be in (0, 1), got {tol!r}")


def solve_batch(scenes, n: int = 50, *, method: str = "dr", tol: float = 1e-6, max_iter: int | None = None,
                continuation: int = 1, initial=None, device=None, progress=None,
                check_stability: bool = True) -> list[Result]:
    """Equilibria of several scenes; see ``solve``."""
    results = _solve_batch(scenes, n, method=method, tol=tol, max_iter=max_iter, continuation=continuation,
                           initial=initial, device=device, progress=progress)
    if check_stability and method != "bvp":
        results = [_stabilise(sc, r, n, method=method, tol=tol, max_iter=max_iter, device=device)
                   for sc, r in zip(scenes, results)]
    return results


def _stabilise(scene, result, n, *, method, tol, max_iter, device):
    """Report whether ``result`` is stable; if it is not, relax from it along its unstable mode.

    An equilibrium reached from a symmetric start, or followed along a sweep past a
    bifurcation, can be unstable (the straight upright rod past its buckling weight:
    physics.md section 8). Damped motion from a small step along the mode of the negative
    stiffness eigenvalue settles on a stable state, which replaces it; the result says so in
    ``reason`` and keeps the unstable one's eigenvalue in ``extra``.

    The damped motion runs on the coarse rod of the coarse-to-fine ladder when ``n`` has one
    (``method="newton"``), and Newton carries the stable state it finds back up to ``n``: FIRE
    on a fine thin ribbon is the slow part of the whole solver (measured: the eelgrass blade at
    N = 128, tau0 = 60 deg, psi0 = 45 deg, did not settle in 2e6 steps, 62 s).
    """
    from dersim.newton import lowest_stiffness

    if not result.converged:
        return result
    vals, mode = lowest_stiffness(result, scene, device=device)
    lowest = float(vals[0].real)
    result.extra["lowest_stiffness_eigenvalue"] = lowest
    result.extra["stable"] = _is_stable(vals)
    if result.extra["stable"]:
        return result
    st = result.extra["dr_state"].copy()
    dx = mode[:, :3]
    scale = STABILITY_KICK / max(np.max(np.abs(dx)), 1e-300)
    st.x[1:] += scale * dx
    st.theta += scale * mode[:, 3]
    again = _escape(scene, st, n, method=method, tol=tol, device=device)
    if not again.converged:
        result.reason += (f"; UNSTABLE (lowest stiffness eigenvalue {lowest:.3g}) and the relaxation from its "
                          f"unstable mode did not converge: {again.reason}")
        return result
    vals2, _ = lowest_stiffness(again, scene, device=device)
    again.extra["lowest_stiffness_eigenvalue"] = float(vals2[0].real)
    again.extra["stable"] = _is_stable(vals2)
    again.extra["unstable_equilibrium"] = {"lowest_stiffness_eigenvalue": lowest, "tip": result.tip.tolist(),
                                           "root_bending_moment": result.root_bending_moment}
    again.reason += (f"; the first equilibrium found was unstable (lowest stiffness eigenvalue {lowest:.3g}), "
                     f"this one was relaxed from it along its unstable mode")
    if not again.extra["stable"]:
        again.reason += " and is itself unstable"
    again.iterations += result.iterations
    again.wall_time_s += result.wall_time_s
    return again


def _escape(scene, kicked, n, *, method, tol, device):
    """Damped motion from a state pushed off a saddle, to the stable equilibrium it falls to."""
    from dersim.newton import solve_newton
    from dersim.rod import resample_state

    n0 = _ladder_start(n, abs(scene.rod.twist_deg) / 360.0) if method == "newton" else n
    # Damped motion all the way at the coarse level: Newton from a loose state could fall back
    # onto the saddle. Rebuilding the kicked state from its strains also restores edge lengths.
    if n0 == n:
        from dersim.postprocess import vertex_strains
        from dersim.rod import state_from_strains

        start = state_from_strains(scene, *vertex_strains(scene, kicked)[1:])
    else:
        start = resample_state(kicked, scene, n0)
    coarse = _settle(scene, start, n0, tol=tol, device=device)
    if n0 == n or not coarse.converged:
        return coarse
    level, r = n0, coarse
    while level < n:
        level = min(2 * level, n)
        r = solve_newton([scene], level, tol=tol, initial=[resample_state(r.extra["dr_state"], scene, level)],
                         device=device)[0]
        if not r.converged:
            return r
    r.iterations += coarse.iterations
    return r


def _settle(scene, start, n, *, tol, device):
    """Damped motion from ``start`` to a stable equilibrium of the rod of ``n`` edges.

    FIRE runs only until the residual is below ``ESCAPE_TOL`` (its last digits are the slow
    part; measured: three escapes with FIRE to 1e-6 took 6.5 s of a 9.4 s cattail sweep chunk
    at N = 64), and Newton finishes. Should Newton have fallen back onto the saddle, FIRE is run
    to the end instead.
    """
    from dersim.newton import lowest_stiffness, solve_newton

    loose = relax_batch([scene], n, options=RelaxOptions(tol=max(tol, ESCAPE_TOL)), initial=[start],
                        device=device)[0]
    if loose.converged:
        r = solve_newton([scene], n, tol=tol, initial=[loose], device=device)[0]
        if r.converged and _is_stable(lowest_stiffness(r, scene, device=device)[0]):
            r.iterations += loose.iterations
            return r
    return relax_batch([scene], n, options=RelaxOptions(tol=tol), initial=[start], device=device)[0]


def _is_stable(vals) -> bool:
    """No eigenvalue of K clearly negative. A neutral mode (an isotropic rod's buckled shape
    can turn about e_Z freely) sits at zero within the Jacobian's finite-difference error, so
    "clearly" is below -1e-6 of the largest of the eigenvalues nearest zero."""
    return bool(vals[0].real > -NEUTRAL * np.max(np.abs(vals)))


def _solve_batch(scenes, n, *, method, tol, max_iter, continuation, initial, device, progress):
    _check(n, tol, method)
    scenes = list(scenes)
    for sc in scenes:
        if not isinstance(sc, Scene):
            raise ValueError(f"scenes must be Scene objects, got {type(sc).__name__}")
    if method == "dr":
        opts = RelaxOptions(tol=tol, continuation=continuation,
                            **({} if max_iter is None else {"max_iter": max_iter}))
        return relax_batch(scenes, n, options=opts, initial=initial, device=device, progress=progress)
    if method == "newton":
        return _coarse_to_fine(scenes, int(n), tol=tol, max_iter=max_iter or 400, initial=initial,
                               device=device, progress=progress)
    from dersim.bvp import solve_bvp

    out = []
    for k, sc in enumerate(scenes):
        init = None if initial is None else initial[k]
        out.append(solve_bvp(sc, tol=min(tol, 1e-6), initial=init if isinstance(init, Result) and init.method == "bvp" else None))
        if progress is not None:
            progress(k + 1, len(scenes))
    return out


def _coarse_to_fine(scenes, n, *, tol, max_iter, initial, device, progress):
    from dersim.newton import solve_newton
    from dersim.rod import resample_state

    t0 = time.perf_counter()
    results = [None] * len(scenes)
    # The work of every stage, failed attempts included: Newton steps (each one Jacobian, 40
    # force evaluations in one launch) and FIRE steps (one force evaluation each).
    newton_steps = np.zeros(len(scenes), dtype=int)
    fire_steps = np.zeros(len(scenes), dtype=int)
    cold = list(range(len(scenes)))
    if initial is not None:
        # A warm start (a sweep neighbour) is usually close: Newton directly at N. Those it
        # does not bring home start again cold.
        warm = [k for k in cold if initial[k] is not None]
        if warm:
            states = [resample_state(initial[k].extra["dr_state"] if isinstance(initial[k], Result) else initial[k],
                                     scenes[k], n) for k in warm]
            for k, r in zip(warm, solve_newton([scenes[k] for k in warm], n, tol=tol,
                                               max_iter=min(max_iter, WARM_ITER), initial=states, device=device)):
                results[k] = r
                newton_steps[k] += r.iterations
            cold = [k for k in cold if results[k] is None or not results[k].converged]
    if cold:
        sub = [scenes[k] for k in cold]
        n0 = _ladder_start(n, max(abs(sc.rod.twist_deg) for sc in sub) / 360.0)
        level_results = [None] * len(sub)
        if initial is not None:
            # A warm start that Newton could not finish at N may still be close on the coarse rod:
            # try it there before relaxing that rod from straight.
            hint = [j for j, k in enumerate(cold) if initial[k] is not None]
            if hint:
                states = [resample_state(initial[cold[j]].extra["dr_state"] if isinstance(initial[cold[j]], Result)
                                         else initial[cold[j]], sub[j], n0) for j in hint]
                for j, r in zip(hint, solve_newton([sub[j] for j in hint], n0, tol=tol,
                                                   max_iter=min(max_iter, WARM_ITER), initial=states, device=device)):
                    newton_steps[cold[j]] += r.iterations
                    if r.converged:
                        level_results[j] = r
        need = [j for j, r in enumerate(level_results) if r is None]
        if need:
            # Newton from the straight rod, its loads ramped if a full step fails: with steps in
            # strain coordinates it converges in 5-8 steps on every Table 2 case at N = 24
            # (measured, 12 ms against 13-330 ms for FIRE to 1e-3 first). It can stop on an
            # unstable equilibrium (the straight rod past buckling); the stability check leaves it.
            for j, r in zip(need, solve_newton([sub[j] for j in need], n0, tol=tol, max_iter=min(max_iter, COLD_ITER),
                                               device=device)):
                newton_steps[cold[j]] += r.iterations
                if r.converged:
                    level_results[j] = r
        need = [j for j, r in enumerate(level_results) if r is None]
        if need:
            coarse = relax_batch([sub[j] for j in need], n0, options=RelaxOptions(tol=max(tol, COARSE_TOL)),
                                 device=device)
            for j, r, c in zip(need, solve_newton([sub[j] for j in need], n0, tol=tol, max_iter=max_iter,
                                                  initial=coarse, device=device), coarse):
                level_results[j] = r
                fire_steps[cold[j]] += c.iterations
                newton_steps[cold[j]] += r.iterations
        level = n0
        while level < n:
            level = min(2 * level, n)
            states = [resample_state(r.extra["dr_state"], sc, level) for r, sc in zip(level_results, sub)]
            level_results = solve_newton(sub, level, tol=tol, max_iter=max_iter, initial=states, device=device)
            for k, r in zip(cold, level_results):
                newton_steps[k] += r.iterations
        for k, r in zip(cold, level_results):
            results[k] = r
    for k, r in enumerate(results):
        r.extra["newton_steps"], r.extra["fire_steps"] = int(newton_steps[k]), int(fire_steps[k])
        r.iterations = int(newton_steps[k] + fire_steps[k])
    if progress is not None:
        progress(len(scenes), len(scenes))
    return _retry_failed(scenes, n, results, tol=tol, max_iter=max_iter, device=device, t0=t0)


def _nested(n: int) -> int:
    """The least N >= n of the form n0 2^k with 12 <= n0 <= 24 (a clean coarse-to-fine ladder)."""
    m = n
    while _ladder_base(m) is None:
        m += 1
    return m


def _ladder_base(n: int):
    """``n0`` if ``n = n0 2^k`` with ``12 <= n0 <= 24``, else ``None``."""
    k = n
    while k > 24 and k % 2 == 0:
        k //= 2
    return k if 12 <= k <= 24 else None


EDGES_PER_TURN = 12  # the coarse rod must resolve the natural twist: at least this many edges a turn


def _ladder_start(n: int, turns: float = 0.0) -> int:
    """The coarse N that doubles up to ``n`` exactly, at least 12 and 12 edges per turn of twist.

    A coarse rod with too few edges per turn of natural twist is a different rod: its equilibrium
    is no start for the fine one (measured: tau0 = 1440 deg from 25 edges failed at N = 100).
    """
    lower = max(12, int(np.ceil(EDGES_PER_TURN * turns)))
    k = n
    while k % 2 == 0 and k // 2 >= lower:
        k //= 2
    if k <= 3 * lower:
        return k
    return min(n, max(lower, COARSE_N))


def _retry_failed(scenes, n, results, *, tol, max_iter, device, t0):
    """Rods Newton could not finish are relaxed by FIRE from where Newton left them, then polished."""
    from dersim.newton import solve_newton

    failed = [k for k, r in enumerate(results) if not r.converged]
    if failed:
        sub = [scenes[k] for k in failed]
        relaxed = relax_batch(sub, n, options=RelaxOptions(tol=max(tol, COARSE_TOL), max_iter=FALLBACK_ITER),
                              device=device, initial=[results[k] for k in failed])
        polished = solve_newton(sub, n, tol=tol, max_iter=max_iter, initial=relaxed, device=device)
        for k, r, rr in zip(failed, polished, relaxed):
            r.extra["newton_steps"] = results[k].extra.get("newton_steps", 0) + r.iterations
            r.extra["fire_steps"] = results[k].extra.get("fire_steps", 0) + rr.iterations
            r.iterations = r.extra["newton_steps"] + r.extra["fire_steps"]
            r.extra["fallback"] = "fire"
            results[k] = r
    wall = time.perf_counter() - t0
    for r in results:
        r.wall_time_s = wall / len(results)
    return results


def solve(scene: Scene, n: int = 50, *, method: str = "dr", tol: float = 1e-6, max_iter: int | None = None,
          continuation: int = 1, initial=None, device=None, check_stability: bool = True) -> Result:
    """The static equilibrium of ``scene``.

    Parameters
    ----------
    scene : Scene
    n : int
        Edges of the discrete rod (``"dr"``, ``"newton"``); ignored by ``"bvp"``.
    method : {"dr", "newton", "bvp"}
        See the module docstring.
    tol : float
        Residual tolerance: the largest nodal force or moment imbalance over the load a node
        carries (``"dr"``, ``"newton"``); the collocation tolerance for ``"bvp"``.
    max_iter : int, optional
        Cap on pseudo-time steps (``"dr"``) or Newton steps (``"newton"``).
    continuation : int
        Load stages of the relaxation (``"dr"``).
    initial : Result, optional
        A warm start.
    device : str, optional
        Warp device.
    check_stability : bool
        Compute the eigenvalues of the discrete stiffness nearest zero (``extra["stable"]``,
        ``extra["lowest_stiffness_eigenvalue"]``); an unstable equilibrium is replaced by the
        stable one that damped motion reaches from it along its unstable mode.
    """
    return solve_batch([scene], n, method=method, tol=tol, max_iter=max_iter, continuation=continuation,
                       initial=None if initial is None else [initial], device=device,
                       check_stability=check_stability)[0]


ACCURACY_N0 = 24  # the first pair of resolutions is (N0, 2 N0)
ACCURACY_MARGIN = 2.0  # the estimate must be below accuracy / MARGIN: it is itself only ~30 % accurate
ACCURACY_SAFETY = 1.2  # the next resolution aims 1.2^2 below that


def solve_to_accuracy(scene: Scene, accuracy: float, *, method: str = "newton", n_max: int = 800,
                      device=None) -> Result:
    """The discrete rod at the least N whose root moment and drag meet ``accuracy`` (relative).

    The error is estimated by Richardson's comparison of two resolutions: the rod converges at
    second order (docs/convergence.md), so ``e(N) ~ |q(N) - q(N')| / ((N/N')^2 - 1)`` for
    ``q = Mbar, D``. Starting from ``(24, 48)``, N is raised to ``1.2 N sqrt(2 e / accuracy)`` until the
    estimate for the last pair is below ``accuracy / 2`` (the estimate is itself rough on coarse
    rods). The tolerance of each solve is ``accuracy / 100``, far
    below the error it has to resolve. The result reports ``extra["error_estimate"]`` (the larger
    of the two relative estimates) and the resolutions tried.
    """
    accuracy = check_finite("accuracy", accuracy)
    if not 1e-7 <= accuracy < 1.0:
        raise ValueError(f"accuracy must be in [1e-7, 1), got {accuracy!r}")
    tol = min(1e-6, accuracy / 100.0)
    n_prev = ACCURACY_N0
    # Every resolution is checked for stability, so that the pair compared is on the stable
    # branch: an unstable straight rod past buckling is an exact equilibrium at every N, and
    # compared with itself it would claim an error of 0 for the bent state that replaces it.
    prev = solve(scene, n_prev, method=method, tol=tol, device=device)
    n = 2 * n_prev
    tried = [n_prev]
    while True:
        # Each finer rod starts from the coarser equilibrium, interpolated (Newton polishes it in
        # a few steps); only if that fails does it start again from the straight rod.
        cur = solve(scene, n, method=method, tol=tol, device=device, initial=prev if prev.converged else None)
        if not cur.converged and prev.converged:
            cur = solve(scene, n, method=method, tol=tol, device=device)
        tried.append(n)
        if not (cur.converged and prev.converged):
            cur.extra["error_estimate"] = float("nan")
            cur.extra["resolutions"] = tried
            cur.reason += "; accuracy not established (a solve on the way did not converge)"
            cur.converged = False
            return cur
        ratio = (n / n_prev) ** 2
        est = max(relative_change(cur.root_bending_moment, prev.root_bending_moment), relative_change(cur.drag, prev.drag)) / (ratio - 1)
        if est <= accuracy / ACCURACY_MARGIN or n >= n_max:
            break
        n_next = _nested(int(np.ceil(n * np.sqrt(est * ACCURACY_MARGIN / accuracy) * ACCURACY_SAFETY)))
        n_prev, prev = n, cur
        n = min(max(n_next, n + 2), n_max)
    cur.extra["error_estimate"] = float(est)
    cur.extra["resolutions"] = tried
    if est > accuracy / ACCURACY_MARGIN:
        cur.converged = False
        cur.reason += f"; accuracy {accuracy:g} not reached by n_max = {n_max} (estimate {est:.1e})"
    return cur


def relative_change(a, b):
    """``|a - b|`` relative to the larger of the two (0 when both are 0)."""
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale > 0 else 0.0


__all__ = ["solve", "solve_batch", "solve_to_accuracy", "METHODS"]
