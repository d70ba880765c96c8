"""How each discrete-rod method gets from its start to the equilibrium: retries, the coarse-to-fine
ladder and the fallbacks, in one place.

* ``dr``: one relaxation from the start (the straight rod, or a warm start). Its step count does
  not depend on ``N`` (docs/solvers.md), so there is no ladder. A rod that blows up is relaxed
  again from its start with half the largest step and twice the load stages, up to
  ``RECOVERY_TRIES`` times.
* ``newton``: a warm start goes to Newton at ``N`` directly; a cold start (or a warm one Newton
  cannot finish) climbs the ladder: Newton from the straight rod at ``N0 = N / 2^k`` (at least
  ``LADDER_MIN`` edges, and as many as resolve the natural twist: ``rod.model.min_edges``), then Newton at each
  doubling from the coarser equilibrium's resampled strains. A rod Newton cannot finish is relaxed
  (``dr``) and Newton polishes the relaxed state.

Each function returns ``Outcome``s: the strains, a ``Status``, the iterations, residual, floor and
the reason in words.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from dersim.results import Status
from dersim.rod.model import RodModel, min_edges
from dersim.rod.state import RodState
from dersim.solvers.newton import newton_model
from dersim.solvers.relax import Outcome, RelaxOptions, relax_model

__all__ = ["relax_rods", "newton_rods", "ladder_start", "nested", "RECOVERY_TRIES", "LADDER_MIN"]

RECOVERY_TRIES = 2
LADDER_MIN = 12  # the coarsest rod of the Newton ladder
LADDER_MAX = 24
WARM_ITER = 15  # Newton steps a warm start gets before the rod climbs the ladder instead
NEWTON_ITER = 60


def relax_rods(model: RodModel, starts: np.ndarray, options: RelaxOptions, *, rods=None,
               progress=None) -> list[Outcome]:
    """Relax rods of ``model`` (all, or ``rods``) from ``starts (B, N, 3)``, restarting those that
    blow up."""
    rods = np.arange(model.count) if rods is None else np.asarray(rods, dtype=int)
    out = relax_model(model, starts, options, rods=rods, progress=progress)
    for attempt in range(1, RECOVERY_TRIES + 1):
        bad = [b for b, o in enumerate(out) if o.status is Status.DIVERGED]
        if not bad:
            break
        retry = replace(options, dt_max=options.dt_max / 2**attempt, dt0=min(options.dt0, options.dt_max / 2**attempt),
                        continuation=options.continuation * 2**attempt)
        for b, o in zip(bad, relax_model(model, starts[bad], retry, rods=rods[bad])):
            o.reason += f" (after a blow-up, relaxed again with dt_max = {retry.dt_max:g} and {retry.continuation} load stages)"
            o.iterations += out[b].iterations
            o.relax_steps += out[b].relax_steps
            out[b] = o
    return out


def nested(n: int) -> int:
    """The least ``N' >= n`` of the form ``n0 2^k`` with ``LADDER_MIN <= n0 <= LADDER_MAX``."""
    m = n
    while True:
        k = m
        while k > LADDER_MAX and k % 2 == 0:
            k //= 2
        if LADDER_MIN <= k <= LADDER_MAX:
            return m
        m += 1


def ladder_start(n: int, fewest: int = 2) -> int:
    """The coarse ``N0`` that doubles up to ``n`` exactly, with at least ``LADDER_MIN`` edges and
    ``fewest`` (what resolves the natural twist: a coarser rod is a different rod), or ``n`` itself."""
    lower = max(LADDER_MIN, fewest)
    k = n
    while k % 2 == 0 and k // 2 >= lower:
        k //= 2
    return k if k <= 3 * lower else n


def _newton(model, starts, tol, max_iter, rods):
    return newton_model(model, starts, tol=tol, max_iter=max_iter, rods=rods)


def _level(model: RodModel, rods, level: int) -> tuple[RodModel, np.ndarray]:
    """The model of the ladder's ``level`` and the rods of it to solve: ``model`` itself at its own N,
    else the same scenes at ``level`` edges."""
    if level == model.n:
        return model, np.asarray(rods)
    return RodModel.cached([model.scenes[b] for b in rods], level, device=model.device), np.arange(len(rods))


def newton_rods(model: RodModel, starts: list, *, tol: float, max_iter: int | None,
                relax_options: RelaxOptions) -> list[Outcome]:
    """Newton for each rod of ``model``; ``starts[b]`` a ``RodState`` (warm) or ``None`` (cold)."""
    B, n = model.count, model.n
    max_iter = max_iter or NEWTON_ITER
    out: list[Outcome | None] = [None] * B
    spent = np.zeros(B, dtype=int)
    warm = [b for b in range(B) if starts[b] is not None]
    if warm:
        got = _newton(model, np.stack([starts[b].resampled(n).q for b in warm]), tol, min(max_iter, WARM_ITER),
                      np.array(warm))
        for b, o in zip(warm, got):
            spent[b] += o.iterations
            if o.status.converged:
                out[b] = o
    cold = [b for b in range(B) if out[b] is None]
    if cold:
        n0 = ladder_start(n, max(min_edges(model.scenes[b]) for b in cold))
        level = n0
        lmodel, lrods = _level(model, cold, level)
        results = _newton(lmodel, np.stack([RodState.straight(model.scenes[b], level).q for b in cold]), tol,
                          max_iter, lrods)
        while True:
            failed = [k for k, o in enumerate(results) if not o.status.converged]
            if failed:
                # Newton could not finish on this level: relax, then let Newton polish.
                start = np.stack([RodState.straight(model.scenes[cold[k]], level).q if level == n0 else results[k].q
                                  for k in failed])
                relaxed = relax_rods(lmodel, start, replace(relax_options, tol=max(tol, 1e-4)), rods=lrods[failed])
                polished = _newton(lmodel, np.stack([o.q for o in relaxed]), tol, max_iter, lrods[failed])
                for k, o, r in zip(failed, polished, relaxed):
                    o.relax_steps = r.relax_steps + results[k].relax_steps
                    o.newton_steps += results[k].newton_steps
                    o.iterations = o.relax_steps + o.newton_steps
                    o.reason += " (Newton could not finish alone: relaxed first, then polished)"
                    results[k] = o
            if level >= n:
                break
            prev = results
            level = min(2 * level, n)
            lmodel, lrods = _level(model, cold, level)
            results = _newton(lmodel, np.stack([RodState(o.q).resampled(level).q for o in prev]), tol, max_iter, lrods)
            for o, p in zip(results, prev):
                o.newton_steps += p.newton_steps
                o.relax_steps += p.relax_steps
                o.iterations = o.newton_steps + o.relax_steps
        for b, o in zip(cold, results):
            o.newton_steps += spent[b]
            o.iterations = o.newton_steps + o.relax_steps
            out[b] = o
    return out
