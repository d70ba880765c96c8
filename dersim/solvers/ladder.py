"""How each discrete-rod method gets from its start to the equilibrium: retries and fallbacks, in
one place, and the nested resolutions of the accuracy knob.

* ``dr``: one relaxation from the start (the straight rod, or a warm start). Its step count does
  not depend on ``N`` (docs/solvers.md), so there is no ladder. A rod that blows up is relaxed
  again from its start with half the largest step and twice the load stages, up to
  ``RECOVERY_TRIES`` times.
* ``newton``: Newton-Krylov at ``N`` from a warm start, or, cold, from a short relaxation of the
  straight rod (to ``NEWTON_START_TOL``: its globalisation); a rod Newton cannot finish is relaxed
  (``dr``) and Newton polishes the relaxed state.

Each function returns ``Outcome``s: the strains, a ``Status``, the iterations, residual, floor and
the reason in words.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from dersim.results import Status
from dersim.rod.model import RodModel
from dersim.rod.state import RodState
from dersim.solvers.newton import newton_model
from dersim.solvers.relax import Outcome, RelaxOptions, relax_model

__all__ = ["relax_rods", "newton_rods", "nested", "RECOVERY_TRIES", "LADDER_MIN"]

RECOVERY_TRIES = 2
# The accuracy knob's resolutions are n0 2^k with n0 in [LADDER_MIN, LADDER_MAX], so that a rod and
# its half share every second vertex (``nested``).
LADDER_MIN = 12
LADDER_MAX = 24
WARM_ITER = 15  # Newton steps a warm start gets before Newton starts again from the straight rod
NEWTON_START_TOL = 1e-2  # a cold Newton solve starts from the relaxation at this residual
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
            out[b] = o.after(out[b])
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


def _newton(model, starts, tol, max_iter, rods):
    return newton_model(model, starts, tol=tol, max_iter=max_iter, rods=rods)


def newton_rods(model: RodModel, starts: list, *, tol: float, max_iter: int | None,
                relax_options: RelaxOptions) -> list[Outcome]:
    """Newton-Krylov for each rod of ``model``; ``starts[b]`` a ``RodState`` (warm) or ``None`` (cold).

    A warm start gets ``WARM_ITER`` steps; a cold one (or a warm one Newton cannot finish there)
    starts from the straight rod relaxed to ``NEWTON_START_TOL`` at the model's own ``N``
    (Newton-Krylov's steps do not grow with ``N``: docs/benchmarks-newton.md); a rod Newton cannot
    finish is relaxed and Newton polishes the relaxed state.
    """
    B, n = model.count, model.n
    max_iter = max_iter or NEWTON_ITER
    out: list[Outcome | None] = [None] * B
    tried: dict = {}  # the warm attempts Newton could not finish, counted into the cold run's outcome
    warm = [b for b in range(B) if starts[b] is not None]
    if warm:
        got = _newton(model, np.stack([starts[b].resampled(n).q for b in warm]), tol, min(max_iter, WARM_ITER),
                      np.array(warm))
        for b, o in zip(warm, got):
            if o.status.converged:
                out[b] = o
            else:
                tried[b] = o
    cold = [b for b in range(B) if out[b] is None]
    if not cold:
        return out
    straight = np.stack([RodState.straight(model.scenes[b], n).q for b in cold])
    # The globalisation: a short relaxation (to NEWTON_START_TOL) brings the rod into the basin of
    # the stable state damped motion reaches, where Newton converges in a few steps; from the straight
    # rod itself Newton can take many damped steps and end on an unstable branch (measured on the
    # cattail at N = 1000: 15 steps and an escape, docs/benchmarks-newton.md).
    t0 = time.perf_counter()
    rough = relax_rods(model, straight, replace(relax_options, tol=max(tol, NEWTON_START_TOL)), rods=np.array(cold))
    t_rough = time.perf_counter() - t0
    starts_q = np.stack([o.q if o.status.converged else q for o, q in zip(rough, straight)])
    results = _newton(model, starts_q, tol, max_iter, np.array(cold))
    for k, (o, r) in enumerate(zip(results, rough)):
        if r.status.converged:
            o.reason += f" (from the relaxation's state at residual {NEWTON_START_TOL:g})"
            o.timing = {"relaxation": t_rough / len(cold)}
            results[k] = o.after(r)
    failed = [k for k, o in enumerate(results) if not o.status.converged]
    if failed:
        # Newton could not finish alone: relax, then let Newton polish.
        rods = np.array([cold[k] for k in failed])
        t0 = time.perf_counter()
        relaxed = relax_rods(model, straight[failed], replace(relax_options, tol=max(tol, 1e-4)), rods=rods)
        t_relax = (time.perf_counter() - t0) / len(failed)
        polished = _newton(model, np.stack([o.q for o in relaxed]), tol, max_iter, rods)
        for k, o, r in zip(failed, polished, relaxed):
            o.reason += " (Newton could not finish alone: relaxed first, then polished)"
            o.timing = {"relaxation": t_relax}
            results[k] = o.after(r).after(results[k])
    for b, o in zip(cold, results):
        out[b] = o.after(tried[b]) if b in tried else o
    return out
