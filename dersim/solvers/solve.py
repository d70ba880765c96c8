"""One entry point for every method: ``solve(scene, n, method=...)`` and ``solve_batch``.

Methods
-------
``"dr"`` (default)
    Dynamic relaxation of the discrete rod in its own coordinates (``solvers.relax``): FIRE
    pseudo-time steps on the vertex strains, the same number at any ``N`` (docs/solvers.md, "Steps
    and solver time against N").
``"newton"``
    Newton-Krylov on the same discrete equations (``solvers.newton``): GMRES on the exact
    stiffness, from a warm start or the straight rod at ``N``; it agrees with ``"dr"`` to the
    tolerances.
``"bvp"``
    The continuum Kirchhoff rod with ``scipy.integrate.solve_bvp`` (``solvers.bvp``), the reference.
    Its equilibrium gets the verdict of the discrete rod at ``N`` beside it (``bvp_stability``);
    an unstable one is reported, not replaced.

Every discrete equilibrium gets a stability verdict (``solvers.stability``); an unstable one (the
straight upright rod past its buckling weight) is left along its unstable mode by the relaxation,
which settles on a stable state, and the result says so. Every result carries the time of each
stage (``Result.stages``; ``other`` is what no stage measured) and ``wall_time_s`` is their sum: the
elapsed time of the call (a batch's rods share it equally).
"""

from __future__ import annotations

import contextlib
import functools
import os
import time
from dataclasses import dataclass

import numpy as np

from dersim.solvers import kernels
from dersim.loads import LoadAero
from dersim.measure import measure
from dersim.results import Result
from dersim.rod.model import RodModel, min_edges
from dersim.rod.state import RodState
from dersim.scene import Scene
from dersim.solvers import ladder, stability
from dersim.solvers.relax import RelaxOptions
from dersim.solvers.krylov import start_noise
from dersim.solvers.newton import KRYLOV_MAX
from dersim.solvers.stability import DENSE_DOF, KRYLOV_BLOCK, KRYLOV_STEPS, KRYLOV_STEPS_LONG
from dersim.validate import INT32_MAX, check_choice, check_in, check_int, check_tol

__all__ = ["solve", "solve_batch", "WarmStart", "METHODS", "ESCAPE_TRIES"]

METHODS = ("dr", "newton", "bvp")
ESCAPE_TRIES = 3  # pushes along an unstable mode before the result is reported unstable
# A relaxation from a neighbour's equilibrium settles in tens to a few hundred steps (docs/solvers.md,
# "Steps and solver time against N": tens from the straight rod at tol 1e-6). One that has not
# settled after WARM_STEPS was carried by its start into a region without a nearby stable state
# (measured: the untwisted flexible ribbon at C_Y = 40 and 76, warm-started along psi0 by 5 deg, is
# still at a residual of 2.5e-4 and 1.2e-5 after 5,000 steps at psi0 = 115 deg, where a start from
# the straight rod converges in a few hundred); it is solved again from the straight rod.
WARM_STEPS = 5000
# A predicted start (a sweep's extrapolation, ``WarmStart``) that has not settled after this many
# steps overshot, across a fold or a kink of its line (measured: the untwisted cattail's line is
# symmetric about psi0 = 90 deg, and the quadratic through 60, 75 and 90 aims past the kink; from there
# the relaxation is still at a residual of 1.5e-4 after 200 steps, at N = 48 as at 152, where its
# neighbour's equilibrium gives the mirror of 75 deg in about 40); it is relaxed from the neighbour's
# equilibrium instead. A start from the straight rod settles well within PREDICTED_STEPS on every
# scene of docs/solvers.md.
PREDICTED_STEPS = 200
THREAD_MIN_RODS = 8  # a threaded batch gives each thread at least this many rods
BVP_TOL_MAX = 1e-6  # the BVP's collocation tolerance is at most this, whatever tol the discrete rod was asked


@dataclass(frozen=True)
class WarmStart:
    """A start that is not itself an equilibrium: a predicted ``state`` (a sweep extrapolates its
    neighbours' strains), and the ``neighbour`` whose stability check gives the Krylov start of
    this one's (its lowest mode)."""

    state: RodState
    neighbour: Result | None = None


def _start_state(initial, n):
    if initial is None:
        return None
    if isinstance(initial, (Result, WarmStart)):
        initial = initial.state
    if initial is None:
        return None
    if not isinstance(initial, RodState):
        raise ValueError(f"initial must be a Result, a RodState, a WarmStart or None, got {type(initial).__name__}")
    if not np.all(np.isfinite(initial.q)):
        raise ValueError("initial must hold finite strains (a state that did not converge is no start)")
    return initial.resampled(n)


def solve_batch(scenes, n: int = 50, *, method: str = "dr", tol: float = 1e-6, max_iter: int | None = None,
                continuation: int = 1, initial=None, device=None, check_stability: bool = True, progress=None,
                relax_options: RelaxOptions | None = None, model=None, threads: int = 1,
                eigenvalue_rtol: float = stability.RITZ_RTOL) -> list[Result]:
    """The equilibria of several scenes, solved together (shared launches); see ``solve``.

    ``model``: a ``RodModel`` of one's own to solve on, moved to these scenes in place
    (``RodModel.set_scenes``: a sweep keeps one per chunk); by default one lent from the pool
    (``RodModel.lent``).
    ``threads``: split the batch into this many parts solved in as many threads (``0``: one per
    core). A Warp launch runs on one CPU thread and releases the GIL, so two threads launching their
    own parts use two cores (measured in docs/solvers.md, "Both cores").
    ``eigenvalue_rtol``: the share of itself the stability check finds the lowest eigenvalue to
    (``stability.assess``'s ``rtol``); a caller that keeps only the verdicts (a sweep) passes
    ``stability.VERDICT_RTOL``.
    """
    t_call = time.perf_counter()
    if isinstance(scenes, Scene):
        raise ValueError("scenes must be a list of Scenes (solve(scene) solves one)")
    try:
        scenes = list(scenes)  # once: an iterator given here is read once
    except TypeError:
        raise ValueError(f"scenes must be a list of Scenes, got {type(scenes).__name__}") from None
    if relax_options is not None and not isinstance(relax_options, RelaxOptions):
        raise ValueError(f"relax_options must be a RelaxOptions, got {type(relax_options).__name__}")
    if progress is not None and not callable(progress):
        raise ValueError(f"progress must be a callable (or None), got {type(progress).__name__}")
    threads = check_int("threads", threads, 0)
    check_choice("method", method, METHODS)
    tol = check_tol("tol", tol)
    n = check_int("n", n, 2)
    check_int("continuation", continuation, 1)
    eigenvalue_rtol = check_in("eigenvalue_rtol", eigenvalue_rtol, 1e-8, 0.1, closed_high=True)
    if max_iter is not None:
        check_int("max_iter", max_iter, 1, INT32_MAX)
    for sc in scenes:
        if not isinstance(sc, Scene):
            raise ValueError(f"scenes must be Scene objects, got {type(sc).__name__}")
    initial = [None] * len(scenes) if initial is None else list(initial)
    if len(initial) != len(scenes):
        raise ValueError(f"initial must hold one start per scene ({len(scenes)}), got {len(initial)}")
    if threads == 0:
        threads = os.cpu_count() or 1
    if threads > 1 and len(scenes) >= 2 * THREAD_MIN_RODS and model is None:
        return _threaded(scenes, n, threads, method=method, tol=tol, max_iter=max_iter,
                         continuation=continuation, initial=initial, device=device, check_stability=check_stability,
                         relax_options=relax_options, eigenvalue_rtol=eigenvalue_rtol)
    if not scenes:
        return []
    if method == "bvp":
        return _solve_bvp(scenes, tol, initial, progress, n=n, device=device, check_stability=check_stability,
                          rtol=eigenvalue_rtol)
    check_size(method, n, len(scenes), check_stability=check_stability, least=lambda: max(min_edges(sc) for sc in scenes))
    starts = [_start_state(init, n) for init in initial]
    fallbacks = [_start_state(init.neighbour, n) if isinstance(init, WarmStart) else None for init in initial]
    hints = [_warm_mode(init, n) for init in initial]
    # A batch shares one tabulated drag law: scenes with different custom laws are solved apart.
    groups: dict = {}
    for k, sc in enumerate(scenes):
        law = getattr(sc.load(LoadAero), "law", None)
        groups.setdefault(law if law is not None and law.is_table else None, []).append(k)
    out: list[Result | None] = [None] * len(scenes)
    for idx in groups.values():
        own = model if model is not None and len(groups) == 1 else None
        got = _solve_rods([scenes[k] for k in idx], n, method=method, tol=tol, max_iter=max_iter,
                          continuation=continuation, starts=[starts[k] for k in idx], hints=[hints[k] for k in idx],
                          fallbacks=[fallbacks[k] for k in idx],
                          device=device, model=own,
                          check_stability=check_stability, progress=progress, relax_options=relax_options,
                          eigenvalue_rtol=eigenvalue_rtol)
        for k, r in zip(idx, got):
            out[k] = r
    _close_the_books(out, time.perf_counter() - t_call)
    return out


def _threaded(scenes, n, threads, *, initial, **options):
    """``solve_batch`` on ``threads`` contiguous parts of the batch at once (one model each)."""
    from concurrent.futures import ThreadPoolExecutor

    kernels.prepare(options.get("device"))  # loaded once, before the threads share them
    initial = [None] * len(scenes) if initial is None else list(initial)
    parts = [p for p in np.array_split(np.arange(len(scenes)), min(threads, len(scenes) // THREAD_MIN_RODS)) if p.size]
    # A model of its own per part: a model keeps its solvers' buffers, which two threads must not share
    # (each part builds its own, whatever the pool holds).
    own = [RodModel.build([scenes[k] for k in p], n, device=options.get("device")) if options.get("method") != "bvp"
           else None for p in parts]
    with ThreadPoolExecutor(len(parts)) as pool:
        futures = [pool.submit(solve_batch, [scenes[k] for k in p], n, initial=[initial[k] for k in p], threads=1,
                               model=m, **options) for p, m in zip(parts, own)]
        out = []
        for f in futures:
            out += f.result()
    return out


def _close_the_books(results, elapsed):
    """Each result's share of the call's elapsed time that no stage measured (input checks, warm-start
    resampling, the size check) as the stage ``other``: ``wall_time_s``, the sum of the stages, is then
    the clock's own figure (for one scene, the whole call)."""
    share = elapsed / max(len(results), 1)
    for r in results:
        rest = share - r.wall_time_s
        if rest > 0.0:
            r.add_stage("other", rest)


def _warm_mode(initial, n):
    """The lowest mode of a warm start's own stability check (a ``WarmStart``'s neighbour's), where
    it has one at this ``n``."""
    if isinstance(initial, WarmStart):
        initial = initial.neighbour
    st = getattr(initial, "stability", None)
    modes = getattr(st, "modes", None)
    return modes[0] if modes is not None and modes.shape[1] == n else None


_DEFAULT_OPTIONS = RelaxOptions()


def _relax_options(relax_options, tol, max_iter, continuation):
    opts = relax_options or _DEFAULT_OPTIONS
    changes = {"tol": tol, "continuation": continuation}
    if max_iter is not None:
        changes["max_iter"] = max_iter
    return opts.with_(**changes)


def _solve_rods(scenes, n, *, method, tol, max_iter, continuation, starts, hints, device, check_stability,
                progress, relax_options, model=None, fallbacks=None, eigenvalue_rtol=stability.RITZ_RTOL):
    B = len(scenes)
    opts = _relax_options(relax_options, tol, max_iter, continuation)
    t_kernels = kernels.prepare(device)  # compiles on a fresh kernel cache (announced), else ~0
    t0 = time.perf_counter()
    own = model is not None and model.count == B and model.n == n
    if own:
        model.set_scenes(scenes)
    # Else a pooled model, moved to these scenes (it refuses a rod it cannot resolve: rod.model).
    with contextlib.nullcontext(model) if own else RodModel.lent(scenes, n, device=device) as model:
        return _solve_on(model, scenes, opts, time.perf_counter() - t0, t_kernels, method=method, tol=tol,
                         max_iter=max_iter, starts=starts, hints=hints, fallbacks=fallbacks,
                         check_stability=check_stability, progress=progress, eigenvalue_rtol=eigenvalue_rtol)


def _solve_on(model, scenes, opts, t_model, t_kernels, *, method, tol, max_iter, starts, hints, fallbacks,
              check_stability, progress, eigenvalue_rtol=stability.RITZ_RTOL):
    B = len(scenes)
    t0 = time.perf_counter()
    if method == "dr":
        outcomes = _relax_from(model, scenes, starts, opts, progress, fallbacks)
    else:
        outcomes = ladder.newton_rods(model, starts, tol=tol, max_iter=max_iter, relax_options=opts)
    t_solve = time.perf_counter() - t0
    t0 = time.perf_counter()
    results = measure(model, np.stack([o.q for o in outcomes]), method=method, status=[o.status for o in outcomes],
                      reason=[o.reason for o in outcomes], iterations=[o.iterations for o in outcomes],
                      residual=[o.residual for o in outcomes], floor=[o.floor for o in outcomes], tol=tol)
    t_measure = time.perf_counter() - t0
    for r, o, hint in zip(results, outcomes, hints):
        r.mode_hint = hint if hint is not None else o.velocity
        if t_kernels > 0.0:
            r.add_stage("kernels", t_kernels / B)
        r.add_stage("model", t_model / B)
        # The solver's time, split where the outcome timed a fallback (Newton's relaxation) apart.
        own = t_solve / B
        fallback = (o.timing or {}).get("relaxation", 0.0)
        if o.newton_steps:
            r.add_stage("newton", max(own - fallback, 0.0), o.newton_steps)
            if o.relax_steps:
                r.add_stage("relaxation", fallback, o.relax_steps)
        elif o.relax_steps:
            r.add_stage("relaxation", own, o.relax_steps)
        else:
            r.add_stage(method, own)
        r.add_stage("measure", t_measure / B)
    if check_stability:
        results = _stabilise(model, results, opts, eigenvalue_rtol)
    return results


def _relax_from(model, scenes, starts, opts, progress, fallbacks=None):
    """Relax every rod from its start. Cold rods (from the straight rod) get the whole budget and the
    load ramp asked for; warm-started rods start loaded, so at full load, with ``WARM_STEPS``, and
    those that do not settle there are relaxed again from the straight rod with the whole budget
    (``Result.iterations`` counts every run). A predicted start (``WarmStart``, its neighbour's
    state in ``fallbacks``) gets ``PREDICTED_STEPS`` first; one that has not settled by then is
    relaxed from its neighbour's state instead, as a plain warm start."""
    n = model.n
    fallbacks = [None] * len(scenes) if fallbacks is None else fallbacks
    straight = [RodState.straight(sc, n).q for sc in scenes]
    out = [None] * len(scenes)
    cold = np.array([b for b, st in enumerate(starts) if st is None], dtype=int)
    if cold.size:
        for b, o in zip(cold, ladder.relax_rods(model, np.stack([straight[b] for b in cold]), opts, rods=cold,
                                                progress=progress)):
            out[b] = o
    at_full_load = opts.with_(continuation=1)
    earlier = {}  # rod -> the outcome of its predicted start, where that did not settle
    predicted = np.array([b for b, st in enumerate(starts) if st is not None and fallbacks[b] is not None], dtype=int)
    if predicted.size:
        got = ladder.relax_rods(model, np.stack([starts[b].q for b in predicted]),
                                at_full_load.with_(max_iter=min(opts.max_iter, PREDICTED_STEPS)), rods=predicted,
                                progress=progress)
        for b, o in zip(predicted, got):
            if o.status.converged or opts.max_iter <= PREDICTED_STEPS:
                out[b] = o
            else:
                o.reason = (f"the predicted start had not settled after {PREDICTED_STEPS} steps (residual "
                            f"{o.residual:.1e}), so it was relaxed from its neighbour's equilibrium")
                earlier[b] = o
    hot = np.array([b for b, st in enumerate(starts) if st is not None and out[b] is None], dtype=int)
    if not hot.size:
        return out
    first = ladder.relax_rods(model, np.stack([(fallbacks[b] if b in earlier else starts[b]).q for b in hot]),
                              at_full_load.with_(max_iter=min(opts.max_iter, WARM_STEPS)), rods=hot,
                              progress=progress)
    again = [k for k, o in enumerate(first) if not o.status.converged and opts.max_iter > WARM_STEPS]
    for k, o in enumerate(first):
        b = hot[k]
        if b in earlier:
            o.after(earlier[b]).reason += "; " + earlier[b].reason
        out[b] = o
    if again:
        rods = hot[again]
        for k, o in zip(again, ladder.relax_rods(model, np.stack([straight[b] for b in rods]), opts, rods=rods)):
            o.reason += (f"; the warm start had not settled after {WARM_STEPS} steps (residual "
                         f"{first[k].residual:.1e}), so it was relaxed again from the straight rod")
            out[hot[k]] = o.after(out[hot[k]])
    return out


def _mode_hints(results, n):
    """A start for each result's Krylov iteration: the low mode of the state it was warm-started
    from (a sweep's neighbour), else the relaxation's last velocity (mostly its slowest mode)."""
    hints = []
    for r in results:
        h = r.mode_hint
        hints.append(start_noise((n, 3), 1) if h is None or not np.any(h) else h)
    return np.stack(hints)[:, None]


def _stabilise(model, results, opts, rtol=stability.RITZ_RTOL):
    """A verdict for every converged result; unstable ones are left along their unstable mode."""
    todo = np.array([b for b, r in enumerate(results) if r.converged], dtype=int)
    for attempt in range(ESCAPE_TRIES + 1):
        if not len(todo):
            break
        t0 = time.perf_counter()
        verdicts = stability.assess(model, np.stack([results[b].state.q for b in todo]), rods=todo,
                                    start=_mode_hints([results[b] for b in todo], model.n), rtol=rtol)
        dt = (time.perf_counter() - t0) / len(todo)
        unstable = []
        for b, v in zip(todo, verdicts):
            results[b].stability = v
            results[b].add_stage("stability", dt)
            if v.stable is False:
                unstable.append(b)
            elif v.stable is None:
                results[b].notes.append("stability unresolved: " + v.method)
        if not unstable or attempt == ESCAPE_TRIES:
            for b in unstable:
                results[b].reason += (f"; UNSTABLE ({results[b].stability.unstable_modes} unstable modes) after "
                                      f"{ESCAPE_TRIES} pushes along its unstable mode")
            break
        # Damped motion from the state pushed along its unstable mode settles on a stable state.
        t0 = time.perf_counter()
        unstable = np.array(unstable)
        outcomes = _escape(model, [results[b] for b in unstable], unstable, opts)
        again = measure(model, np.stack([o.q for o in outcomes]), method=results[unstable[0]].method,
                        status=[o.status for o in outcomes], reason=[o.reason for o in outcomes],
                        iterations=[o.iterations for o in outcomes], residual=[o.residual for o in outcomes],
                        floor=[o.floor for o in outcomes], tol=opts.tol, rods=unstable)
        dt = (time.perf_counter() - t0) / len(unstable)
        todo = []
        for b, r in zip(unstable, again):
            results[b] = _escaped(results[b], r, dt)
            if r.converged:
                todo.append(b)
        todo = np.array(todo, dtype=int)
    return results


def _escape(model, olds, rods, opts):
    """Relax unstable equilibria pushed along their unstable mode. A push that has not settled after
    ``2 WARM_STEPS`` is tried on the other side (the flow can carry a rod into a region with no
    stable state near, as it carries the untwisted ribbon in flow past psi0 = 115 deg: ``WARM_STEPS``);
    if neither settles, the first side gets the whole budget."""
    # A pushed state is loaded already: it relaxes at full load (a ramp from a fraction of the load
    # could take it back toward the branch it was pushed off).
    opts = opts.with_(continuation=1)
    budget = opts.with_(max_iter=min(opts.max_iter, 2 * WARM_STEPS))
    push = lambda sign, ks: np.stack([stability.kick(olds[k].state.q, olds[k].stability.mode, sign=sign)  # noqa: E731
                                      for k in ks])
    everyone = np.arange(len(olds))
    outcomes = ladder.relax_rods(model, push(1.0, everyone), budget, rods=rods)
    for sign, options, note in ((-1.0, budget, "pushed the other way (the first push had not settled)"),
                                (1.0, opts, "pushed again with the whole budget (neither side had settled)")):
        left = np.array([k for k, o in enumerate(outcomes) if not o.status.converged], dtype=int)
        if not left.size or budget.max_iter >= opts.max_iter:
            break
        for k, o in zip(left, ladder.relax_rods(model, push(sign, left), options, rods=rods[left])):
            o.reason += f"; {note}"
            outcomes[k] = o.after(outcomes[k])
    return outcomes


def _escaped(old: Result, r: Result, seconds: float) -> Result:
    """The result relaxed from ``old``, an unstable equilibrium, with what happened on the way."""
    note = (f"the equilibrium found first was unstable ({old.stability.unstable_modes} unstable modes, lowest "
            f"scaled stiffness eigenvalue {old.stability.lowest_eigenvalue:.3g}); relaxed from it pushed "
            f"along its unstable mode")
    r.unstable_equilibrium = old.unstable_equilibrium or {
        "unstable_modes": old.stability.unstable_modes, "lowest_stiffness_eigenvalue": old.stability.lowest_eigenvalue,
        "root_bending_moment": old.root_bending_moment, "tip": old.tip.tolist()}
    r.stages = old.stages + r.stages
    r.wall_time_s = old.wall_time_s
    r.add_stage("escape", seconds, r.iterations)
    r.iterations += old.iterations
    r.notes = old.notes + [note] + [n for n in r.notes if n not in old.notes]
    r.reason = f"{r.reason}; {note}"
    return r


def _solve_bvp(scenes, tol, initial, progress, *, n, device, check_stability, rtol):
    from dersim.solvers.bvp import solve_bvp  # scipy.integrate: 0.3 s of start-up for the BVP alone

    out = []
    for k, sc in enumerate(scenes):
        init = initial[k] if isinstance(initial[k], Result) and initial[k].method == "bvp" else None
        res = solve_bvp(sc, tol=min(tol, BVP_TOL_MAX), initial=init)
        if check_stability and res.converged:
            bvp_stability(res, n, device=device, rtol=rtol)
        out.append(res)
        if progress is not None:
            progress(k + 1, len(scenes))
    return out


# Tips this far apart (in rod lengths) may be two equilibria, not one with a discretisation error,
# which is second order in 1/N: measured 2.7 / N^2 on the default scene (1.9e-2 at N = 12) and
# 5.4 / N^2 on the column past its buckling load of tests/test_cli.py (3.4e-3 at N = 40); the bound
# is the larger of OTHER_EQUILIBRIUM_TIP and OTHER_EQUILIBRIUM_N2 / N^2, a few times the gap measured.
OTHER_EQUILIBRIUM_TIP = 1e-2
OTHER_EQUILIBRIUM_N2 = 20.0


def tip_distance(a: Result, b: Result) -> float:
    """How far apart two results' tips are, in rod lengths."""
    return float(np.linalg.norm(np.asarray(a.tip) - np.asarray(b.tip)))


def other_equilibrium_tip(n: int) -> float:
    """The distance between a discrete rod's tip at ``n`` edges and the continuum's past which the two
    may be different equilibria (``OTHER_EQUILIBRIUM_TIP``)."""
    return max(OTHER_EQUILIBRIUM_TIP, OTHER_EQUILIBRIUM_N2 / n**2)


def bvp_stability(res: Result, n: int, *, device=None, rtol: float = stability.RITZ_RTOL) -> None:
    """Give a converged BVP result its stability, as the discrete rod of ``n`` edges has it: the rod is
    relaxed from the BVP's strains (sampled at its vertices) to its own equilibrium beside them, and
    that equilibrium is checked (``stability.assess``: the same verdict, and the same meaning, as a
    ``dr`` solve's). A relaxation that ends elsewhere (farther from the BVP's tip than
    ``other_equilibrium_tip(n)``: it left an unstable state) or does not converge, and an ``n`` the
    rod cannot resolve or the machine cannot hold, leave the verdict out, with a note.
    The discrete spectrum converges to the continuum's at second order in 1/N; the neutral tolerance
    covers the discrete state's error only, so near a buckling load the verdict is the discrete
    rod's at ``n``, which a finer ``n`` settles."""
    from dersim.rod.model import check_resolution, vertex_arclength
    from dersim.solvers.bvp import strains_at

    t0 = time.perf_counter()
    try:
        check_resolution(res.scene, n)
        check_size("dr", n, 1)
    except ValueError as exc:
        res.notes.append(f"stability not checked: {exc}")
        return
    q = np.stack(strains_at(res, vertex_arclength(n)), axis=1)
    rod = solve_batch([res.scene], n, method="dr", initial=[RodState(q)], device=device, check_stability=False)[0]
    apart = tip_distance(rod, res)
    if not rod.converged or apart > other_equilibrium_tip(n):
        res.notes.append(f"stability not checked: the discrete rod at N = {n} relaxed from this state "
                         f"{'did not converge' if not rod.converged else f'ended {apart:.2e} from its tip'}")
        res.add_stage("stability", time.perf_counter() - t0)
        return
    with RodModel.lent([res.scene], n, device=device) as model:
        verdict = stability.assess(model, rod.state.q[None], rtol=rtol)[0]
    res.stability = verdict
    res.notes.append(f"stability: that of the discrete rod at N = {n} at its equilibrium beside this one "
                     f"(tips {apart:.1e} apart)")
    if verdict.stable is False:
        modes = f"{verdict.unstable_modes} unstable mode{'s' if verdict.unstable_modes != 1 else ''}"
        res.reason += f"; UNSTABLE: the discrete rod at N = {n} has {modes} there"
    res.add_stage("stability", time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------------
# What fits in memory: checked before a solve, refused with the figure and the largest n that fits.
# ---------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=1)
def machine_memory() -> int:
    """Bytes of physical memory (0 when the system does not say); asked once per process."""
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
        # the linearisation (11 vec3d and 4 mat33d per vertex) and the GMRES basis
        per_rod += (11 * vec + 4 * 72) * n + (KRYLOV_MAX + 2) * 8 * 3 * n
    once = 0
    if check_stability:
        # the operator (twice: the state and its Newton correction) and the Krylov basis, per rod;
        # an assembled check (small rods near zero) holds one rod's matrix and its factors at a time
        per_rod += (KRYLOV_BLOCK * (KRYLOV_STEPS + 1) + 4) * 8 * 3 * n + (11 * vec + 4 * 72) * n * 2
        # a rod that does not settle is checked again on an operator of its own, a longer basis
        per_rod += (KRYLOV_BLOCK * (KRYLOV_STEPS_LONG + 1) + 4) * 8 * 3 * n + (11 * vec + 4 * 72) * n
        if 3 * n <= DENSE_DOF:
            once = 4 * 8 * (3 * n) ** 2
    return per_rod * rods + once


def check_fits(n: int, needed, what: str, least=None) -> None:
    """``ValueError`` with the largest ``n`` that fits where ``needed(n)`` bytes (growing with ``n``)
    are more than half of this machine's memory; ``what`` says what needs them. ``least()``: the
    fewest edges the scenes resolve with (``rod.model.min_edges``), asked only when ``n`` does not
    fit; where even that does not fit, the error says so rather than send the user to an ``n``
    that is refused for its twist."""
    total = machine_memory()
    if not total:
        return
    need = needed(n)
    if need > total // 2:
        most = largest_fitting(needed, n)
        head = (f"n = {n} needs about {need / 2**30:.3g} GiB {what}, more than half of this machine's "
                f"{total / 2**30:.3g} GiB")
        fewest = least() if least is not None else None
        if fewest is not None and fewest > most:
            raise ValueError(f"{head}; the natural twist or curvature needs n >= {fewest}, and n <= {most} fits: "
                             "lower it")
        raise ValueError(f"{head}; use n <= {most}")


def largest_fitting(needed, n: int) -> int | None:
    """The largest ``m <= n`` whose ``needed(m)`` bytes (growing with ``m``) are at most half of this
    machine's memory (``n`` where it fits; ``None`` where the system does not say its memory)."""
    total = machine_memory()
    if not total:
        return None
    if needed(n) <= total // 2:
        return n
    lo, hi = 2, n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if needed(mid) > total // 2:
            hi = mid
        else:
            lo = mid
    return lo


def check_size(method: str, n: int, rods: int, *, check_stability: bool = True, least=None) -> None:
    """``check_fits`` for a solve of ``rods`` rods of ``n`` edges (``memory_needed``)."""
    check_fits(n, lambda m: memory_needed(method, m, rods, check_stability=check_stability),
               f"for method {method!r} with {rods} rod(s)", least)


def solve(scene: Scene, n: int = 50, *, method: str = "dr", tol: float = 1e-6, max_iter: int | None = None,
          continuation: int = 1, initial=None, device=None, check_stability: bool = True,
          relax_options: RelaxOptions | None = None) -> Result:
    """The static equilibrium of ``scene``.

    Parameters
    ----------
    scene : Scene
    n : int
        Edges of the discrete rod (``"dr"``, ``"newton"``); for ``"bvp"``, those of the discrete
        rod that gives its equilibrium a stability verdict (``bvp_stability``).
    method : {"dr", "newton", "bvp"}
        See the module docstring.
    tol : float
        Residual tolerance in (0, 1): the largest moment imbalance per unit length over the load
        scale (``"dr"``, ``"newton"``; a tolerance below the residual's float64 floor ends at the
        floor, and the result says so); the collocation tolerance for ``"bvp"`` (at most 1e-6).
    max_iter : int, optional
        Cap on the pseudo-time steps of each relaxation run (``"dr"``; a retry, a re-run from the
        straight rod and a push off an unstable state each have their own) or on the Newton steps
        of each Newton run (``"newton"``); ``Result.iterations`` counts every run's steps.
    continuation : int
        Load stages of the relaxation.
    initial : Result, RodState or WarmStart, optional
        A warm start (any resolution: its strains are resampled).
    device : str, optional
        Warp device (``"cpu"``, ``"cuda:0"``); the CPU when ``None`` (``rod.model.resolve_device``).
    check_stability : bool
        Give the equilibrium a stability verdict (``Result.stability``); an unstable one is
        replaced by the stable state the relaxation reaches from it along its unstable mode (a BVP
        equilibrium gets the discrete rod's verdict, ``bvp_stability``, and is never replaced).
    relax_options : RelaxOptions, optional
        The relaxation's constants (FIRE's, the masses'), for studies.
    """
    return solve_batch([scene], n, method=method, tol=tol, max_iter=max_iter, continuation=continuation,
                       initial=[initial], device=device, check_stability=check_stability,
                       relax_options=relax_options)[0]
