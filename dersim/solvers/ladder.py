"""How each discrete-rod method gets from its start to the equilibrium: retries, the coarse-to-fine
ladder and the fallbacks, in one place.

* ``dr``: one relaxation from the start (the straight rod, or a warm start). Its step count does
  not depend on ``N`` (docs/solvers.md), so there is no ladder. A rod that blows up is relaxed
  again from its start with half the largest step and twice the load stages, up to
  ``RECOVERY_TRIES`` times.
* ``newton``: a warm start goes to Newton at ``N`` directly; a cold start (or a warm one Newton
  cannot finish) climbs the ladder: Newton from the straight rod at ``N0 = N / 2^k`` (at least
  ``LADDER_MIN`` edges, and ``EDGES_PER_TURN`` per turn of natural twist), then Newton at each
  doubling from the coarser equilibrium's resampled strains. A rod Newton cannot finish is relaxed
  (``dr``) and Newton polishes the relaxed state.

Each function returns ``Outcome``s: the strains, a ``Status``, the iterations, residual, floor and
the reason in words.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from dersim.results import Status
from dersim.rod.model import RodModel
from dersim.rod.state import RodState
from dersim.solvers.newton import FAILED, newton_model
from dersim.solvers.relax import CONVERGED, DIVERGED, FLOOR, MAX_ITER, RelaxOptions, relax_model

__all__ = ["Outcome", "relax_rods", "newton_rods", "ladder_start", "nested", "RECOVERY_TRIES", "LADDER_MIN",
           "EDGES_PER_TURN"]

RECOVERY_TRIES = 2
LADDER_MIN = 12  # the coarsest rod of the Newton ladder
LADDER_MAX = 24
EDGES_PER_TURN = 12  # a coarse rod with fewer edges per turn of natural twist is a different rod
WARM_ITER = 15  # Newton steps a warm start gets before the rod climbs the ladder instead
NEWTON_ITER = 60

_STATUS = {CONVERGED: Status.CONVERGED, FLOOR: Status.FLOOR, MAX_ITER: Status.MAX_ITER, DIVERGED: Status.DIVERGED,
           FAILED: Status.FAILED}
_RELAX_REASONS = {
    CONVERGED: "residual below tolerance",
    FLOOR: "residual at its float64 floor, above the tolerance asked",
    MAX_ITER: "iteration cap reached before the residual fell below tolerance",
    DIVERGED: "diverged (a non-finite state, or a vertex turning by more than 2 rad)",
}


@dataclass
class Outcome:
    q: np.ndarray  # (N, 3)
    status: Status
    iterations: int
    residual: float
    floor: float
    reason: str
    relax_steps: int = 0
    newton_steps: int = 0


def _relax_reason(code, run, b, opts):
    text = _RELAX_REASONS[int(code)]
    if code == FLOOR:
        text = f"residual {run.residual[b]:.1e} at its float64 floor ({run.floor[b]:.1e} > tol = {opts.tol:g})"
    if code == MAX_ITER:
        text += f" (max_iter = {opts.max_iter}, residual {run.residual[b]:.1e})"
    return text


def relax_rods(model: RodModel, starts: np.ndarray, options: RelaxOptions, *, progress=None) -> list[Outcome]:
    """Relax every rod of ``model`` from ``starts (B, N, 3)``, restarting those that blow up."""
    run = relax_model(model, starts, options, progress=progress)
    out = [Outcome(run.q[b], _STATUS[int(run.status[b])], int(run.iterations[b]), float(run.residual[b]),
                   float(run.floor[b]), _relax_reason(run.status[b], run, b, options), relax_steps=int(run.iterations[b]))
           for b in range(model.count)]
    for attempt in range(1, RECOVERY_TRIES + 1):
        bad = [b for b, o in enumerate(out) if o.status is Status.DIVERGED]
        if not bad:
            break
        retry = replace(options, dt_max=options.dt_max / 2**attempt, dt0=min(options.dt0, options.dt_max / 2**attempt),
                        continuation=options.continuation * 2**attempt)
        sub = RodModel.cached([model.scenes[b] for b in bad], model.n, device=model.device)
        again = relax_model(sub, starts[bad], retry)
        for k, b in enumerate(bad):
            code = int(again.status[k])
            out[b] = Outcome(again.q[k], _STATUS[code], out[b].iterations + int(again.iterations[k]),
                             float(again.residual[k]), float(again.floor[k]),
                             _relax_reason(code, again, k, retry) + f" (after a blow-up, relaxed again with dt_max = "
                             f"{retry.dt_max:g} and {retry.continuation} load stages)",
                             relax_steps=out[b].relax_steps + int(again.iterations[k]))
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


def ladder_start(n: int, turns: float = 0.0) -> int:
    """The coarse ``N0`` that doubles up to ``n`` exactly, with at least ``LADDER_MIN`` edges and
    ``EDGES_PER_TURN`` edges per turn of natural twist (or ``n`` itself)."""
    lower = max(LADDER_MIN, int(np.ceil(EDGES_PER_TURN * turns)))
    k = n
    while k % 2 == 0 and k // 2 >= lower:
        k //= 2
    return k if k <= 3 * lower else n


def _newton(model, starts, tol, max_iter):
    run = newton_model(model, starts, tol=tol, max_iter=max_iter)
    return [Outcome(run.q[b], _STATUS[int(run.status[b])], int(run.iterations[b]), float(run.residual[b]),
                    float(run.floor[b]), run.reason[b], newton_steps=int(run.iterations[b])) for b in range(model.count)]


def newton_rods(scenes, n: int, starts: list, *, tol: float, max_iter: int | None, device, relax_options: RelaxOptions,
                model: RodModel | None = None) -> list[Outcome]:
    """Newton for each scene at ``n`` edges; ``starts[b]`` a ``RodState`` (warm) or ``None`` (cold)."""
    B = len(scenes)
    max_iter = max_iter or NEWTON_ITER
    model = model or RodModel.cached(scenes, n, device=device)
    out: list[Outcome | None] = [None] * B
    spent = np.zeros(B, dtype=int)
    warm = [b for b in range(B) if starts[b] is not None]
    if warm:
        sub = RodModel.cached([scenes[b] for b in warm], n, device=device)
        got = _newton(sub, np.stack([starts[b].resampled(n).q for b in warm]), tol, min(max_iter, WARM_ITER))
        for b, o in zip(warm, got):
            spent[b] += o.iterations
            if o.status.converged:
                out[b] = o
    cold = [b for b in range(B) if out[b] is None]
    if cold:
        turns = max(scenes[b].rod.turns for b in cold)
        n0 = ladder_start(n, turns)
        level = n0
        sub_scenes = [scenes[b] for b in cold]
        sub = RodModel.cached(sub_scenes, level, device=device)
        results = _newton(sub, np.stack([RodState.straight(sc, level).q for sc in sub_scenes]), tol, max_iter)
        while True:
            failed = [k for k, o in enumerate(results) if not o.status.converged]
            if failed:
                # Newton could not finish on this level: relax, then let Newton polish.
                fsub = RodModel.cached([sub_scenes[k] for k in failed], level, device=device)
                start = np.stack([RodState.straight(sub_scenes[k], level).q if level == n0 else results[k].q for k in failed])
                relaxed = relax_rods(fsub, start, replace(relax_options, tol=max(tol, 1e-4)))
                polished = _newton(fsub, np.stack([o.q for o in relaxed]), tol, max_iter)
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
            sub = RodModel.cached(sub_scenes, level, device=device)
            results = _newton(sub, np.stack([RodState(o.q).resampled(level).q for o in prev]), tol, max_iter)
            for o, p in zip(results, prev):
                o.newton_steps += p.newton_steps
                o.relax_steps += p.relax_steps
                o.iterations = o.newton_steps + o.relax_steps
        for b, o in zip(cold, results):
            o.newton_steps += spent[b]
            o.iterations = o.newton_steps + o.relax_steps
            out[b] = o
    return out
