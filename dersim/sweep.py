"""Sweeps of equilibria over any of the scene's numbers, written durably and resumable.

A sweep is a grid: the product of axes (any of ``twist_deg``, ``psi0_deg``, ``cauchy``, ``W``,
``lam``, ``eta``) given over one scene (``SceneOptions``: a case or none, and any options). The
points that differ only in ``psi0`` form a line; chunks hold a few whole lines and each chunk is
solved as one batch: the rods of different lines share the launches, and each incidence starts
from the equilibria of the previous ones, extrapolated (a warm start: ``predict``). Chunks run in this process, on a pool of
processes, on any ``concurrent.futures``-style executor, or on a Dask cluster (``--scheduler``):
``solve_chunk`` is a plain top-level function of picklable arguments, and a chunk gives the same
rows wherever it runs.

Each finished row is appended to the CSV and flushed to disk at once, so an interrupted sweep
loses only the chunk in flight; running the same command again skips the rows already written
(keyed by their inputs) and drops a half-written last line if the interruption left one. One
sweep writes a file at a time: it locks ``FILE.lock`` for its life, and a second one is refused.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import functools
import io
import itertools
import json
import math
import os
import signal
import sys
import threading
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import numpy as np

from dersim.solvers import kernels
from dersim.cases import Case
from dersim.loads import LoadAero, LoadBody
from dersim.options import AXES, SceneOptions
from dersim.rod.model import RodModel, check_resolution, min_edges
from dersim.scene import Scene
from dersim.solvers.dense import one_thread

from dersim.solvers.accuracy import (ACCURACY_MARGIN, ACCURACY_N_MAX, next_resolution, not_reached, richardson, solve_grouped,
                                     solve_to_accuracy, solve_to_accuracy_batch)
from dersim.solvers.ladder import nested
from dersim.rod.state import RodState, lagrange_weights
from dersim.solvers.solve import WarmStart, check_size, solve_batch
from dersim.solvers.stability import VERDICT_RTOL
from dersim.validate import check_finite, check_in, check_int

COLUMNS = ["case", "twist_deg", "psi0_deg", "cauchy", "W", "lam", "eta", "n", "method", "accuracy", "Mbar", "D",
           "error_estimate", "tip_x", "tip_y", "tip_z", "converged", "residual", "iterations", "states", "Mbar_other",
           "reason"]
# Two equilibria farther apart than this (relative, in the energy norm of the strains) are two states.
DISTINCT_STATES = 1e-4
# The columns that say which scene a row is (with the method and the resolution: its key).
IDENTITY = ("case", "twist_deg", "psi0_deg", "cauchy", "W", "lam", "eta")
# The order of the grid: psi0 innermost (the warm-start chain of a line), twist next, so that a
# chunk of lines holds neighbouring twists at the same values of the other axes.
GRID_ORDER = ("cauchy", "W", "lam", "eta", "twist_deg", "psi0_deg")
COMPANION = 2  # accuracy mode: each row's error comes from a second solve at N / COMPANION


def row_key(row: dict) -> tuple:
    """What identifies a row: its scene, its method and the resolution asked for (``n``, or the accuracy)."""
    return tuple(row[k] for k in IDENTITY) + (
        row["method"], f"accuracy={row['accuracy']}" if row["accuracy"] else f"n={row['n']}")


MAX_AXIS_VALUES = 100_000  # an axis longer than this is a typo in STEP, not a sweep


def parse_range(text: str, name: str) -> list[float]:
    """``"A:B:STEP"`` from A to B by STEP (B included when it falls on the grid; a negative STEP
    runs down, ``"-5:-25:-5"``), ``"A,B,C"`` (in that order) or ``"A"``."""
    bad = ValueError(f"{name} must be A:B:STEP with a non-zero STEP that goes from A towards B (STEP > 0 for "
                     f"B >= A, STEP < 0 for B <= A), a list A,B,C or one finite number, got {text!r}")
    try:
        values = [float(p) for p in text.split(":" if ":" in text else ",")]
    except ValueError:
        raise bad from None
    if not all(math.isfinite(v) for v in values):
        raise bad
    if ":" not in text:
        return [v + 0.0 for v in values]  # + 0.0: -0 is 0 (a row would say "-0")
    if len(values) != 3:
        raise bad
    a, b, step = values
    if step == 0 or (b - a) * step < 0:
        raise bad  # no step, or one that points away from B
    count = int(math.floor((b - a) / step + 1e-9)) + 1  # B included when it falls on the grid
    if count > MAX_AXIS_VALUES:
        raise ValueError(f"{name} {text!r} has {count} values, more than the {MAX_AXIS_VALUES} an axis may have; "
                         "give a larger STEP")
    return [round(a + k * step, 10) + 0.0 for k in range(count)]  # + 0.0: as above


@dataclass(frozen=True)
class SweepPoint:
    """One point of the grid: its axis values, ``(name, value)`` pairs in ``GRID_ORDER``."""

    values: tuple

    @classmethod
    def of(cls, **values) -> "SweepPoint":
        return cls(tuple((k, float(values[k])) for k in GRID_ORDER if k in values))

    def get(self, name: str, default=None):
        return dict(self.values).get(name, default)

    @property
    def line(self) -> tuple:
        """Everything but the incidence: the points of one line differ only in ``psi0``."""
        return tuple(kv for kv in self.values if kv[0] != "psi0_deg")


def scene_for(options: SceneOptions, point: SweepPoint) -> Scene:
    """The scene of ``options`` with the point's axis values given over them."""
    return options.with_(**dict(point.values)).scene()


def _line_scene(line_scenes: dict, options: SceneOptions, key, point: SweepPoint) -> Scene:
    """``scene_for(options, point)`` for a point of line ``key``: the line's first scene with the
    point's incidence (the points of a line differ in ``psi0`` alone; building a scene from the
    options costs several times what replacing its incidence does)."""
    first = line_scenes.get(key)
    if first is None:
        first = line_scenes[key] = scene_for(options, point)
    psi0 = point.get("psi0_deg")
    if psi0 is None or float(psi0) == first.psi0_deg:
        return first
    return dataclasses.replace(first, psi0_deg=float(psi0))


def axis_values(axes: dict) -> dict:
    """``axes`` (name -> a list of numbers, or text ``"A:B:STEP"``, ``"A,B,C"``, ``"A"`` as on the
    command line) as name -> list of floats, checked."""
    if not isinstance(axes, dict):
        raise ValueError(f"axes must be a dict of axis name -> values, got {type(axes).__name__}")
    unknown = [k for k in axes if k not in AXES]
    if unknown:
        raise ValueError(f"a sweep's axes are {list(AXES)}, got {unknown}")
    out = {}
    for k, given in axes.items():
        if isinstance(given, str):
            out[k] = parse_range(given, k)
            continue
        try:
            out[k] = [check_finite(f"the {k} axis's values", v) for v in given]
        except TypeError:
            raise ValueError(f"the {k} axis must be a list of numbers or a string A:B:STEP, got {given!r}") from None
    return out


def grid(axes: dict) -> list[SweepPoint]:
    """Every point of the product of ``axes`` (name -> values, as ``axis_values`` reads them),
    lines contiguous and each in incidence order."""
    return _grid(axis_values(axes))


def _grid(axes: dict) -> list[SweepPoint]:
    """``grid`` of axes ``axis_values`` has read."""
    names = [k for k in GRID_ORDER if k in axes]
    values = [axes[k] for k in names]
    for name, vals in zip(names, values):
        if not vals:
            raise ValueError(f"the {name} axis has no values")
        if len(set(vals)) != len(vals):
            raise ValueError(f"the {name} axis repeats a value: {vals}")
    return [SweepPoint(tuple(zip(names, combo))) for combo in itertools.product(*values)]


KEY_DIGITS = 12  # significant digits of a row's identifying values: enough to tell any two grid values apart


def key_text(value: float) -> str:
    """An identifying value as a row writes it: ``KEY_DIGITS`` significant digits, no trailing zeros
    (``30``, ``0.0022``, ``5.000001``), so that values a few ulps apart (``0.1 + 0.2``) read alike
    and distinct grid values do not."""
    return f"{value:.{KEY_DIGITS}g}"


def identity(options: SceneOptions, scene: Scene) -> dict:
    """The identifying columns of a row, from the scene it solves."""
    body = scene.load(LoadBody)
    aero = scene.load(LoadAero)
    return {"case": options.label, "twist_deg": key_text(scene.rod.twist_deg), "psi0_deg": key_text(scene.psi0_deg),
            "cauchy": key_text(aero.cauchy if aero is not None else 0.0),
            "W": key_text(body.force[2] if body is not None else 0.0), "lam": key_text(scene.rod.lam),
            "eta": key_text(scene.rod.eta)}


def _check_distinct(points, idents) -> None:
    """Refuse a grid two of whose points would write the same row (their values agree to
    ``KEY_DIGITS`` digits, or give the same scene): a resume could not tell them apart."""
    seen = {}
    for p, ident in zip(points, idents):
        key = tuple(ident[k] for k in IDENTITY)
        if key in seen:
            raise ValueError(f"the sweep's points {dict(seen[key].values)} and {dict(p.values)} give the same row "
                             f"({', '.join(f'{k} = {ident[k]}' for k in IDENTITY if k != 'case')}): give axis values "
                             f"that differ within their first {KEY_DIGITS} significant digits")
        seen[key] = p


def _key(ident: dict, n, method, accuracy) -> tuple:
    return tuple(ident[k] for k in IDENTITY) + (method, f"accuracy={accuracy:g}" if accuracy else f"n={n}")


def solve_chunk(options: SceneOptions, points: list[SweepPoint], n: int, method: str, tol: float,
                device: str | None = None, accuracy: float | None = None, results: dict | None = None,
                states: bool = False) -> list[dict]:
    """Solve a chunk: one batch per incidence, each warm-started from the line's previous
    incidences (``predict``: the quadratic through the last three converged ones).

    ``points`` holds whole lines (points that differ only in ``psi0``), each in incidence order;
    the lines are batched together. Returns one row (dict of ``COLUMNS``) per point.

    With ``accuracy``, each row also gets its error: the batch is solved again at ``n / 2``,
    starting from its own equilibria, and Richardson's comparison of the two resolutions (second
    order) estimates the relative error of ``Mbar`` and ``D`` at ``n``. A row whose estimate is
    above ``accuracy / ACCURACY_MARGIN`` is solved again from its own equilibrium at the first N of
    the ladder ``refine_resolution`` at or above what its estimate asks for (the chunk's such rows
    together, one batch per N), and again from there while it misses (``_refine``).

    ``results``, a dict given in the same process, receives each point's ``Result`` (its state).

    With ``states``, each point is also solved from the straight rod (a load ramp), the other path
    to it: where the two give distinct stable equilibria the row says ``states = 2`` and gives the
    other's root moment (``Mbar_other``), so that a maximum over a line can say which branch it is
    on (docs/branches.md); ``states = 1`` where both paths reach one state.
    """
    # One BLAS thread: the chunks are the parallelism. Several worker processes each running
    # OpenBLAS's default pool fight over the cores (measured: the cattail sweep at N = 128 on 2
    # workers took 22 s with it, 9.5 s without; one process alone is not slower).
    with one_thread():
        return _solve_chunk(options, points, n, method, tol, device, accuracy, results, states)


def _solve_chunk(options, points, n, method, tol, device, accuracy, keep, states=False):
    # The chunk's models are lent from the pool (``RodModel.lent``): the next chunk of this worker
    # at the same N reuses them, their solvers' buffers and recorded launches included.
    with contextlib.ExitStack() as lent:
        return _solve_lines(options, points, n, method, tol, device, accuracy, keep, states, lent)


def _solve_lines(options, points, n, method, tol, device, accuracy, keep, states, lent):
    lines: dict[tuple, list[SweepPoint]] = {}
    for p in points:
        lines.setdefault(p.line, []).append(p)
    keys = list(lines)
    depth = max(len(v) for v in lines.values())
    solved = {}  # point -> [scene, result, the other path's result]
    finer = []  # points whose estimate asks for a finer rod: solved together once the chunk is done
    chains: dict[tuple, list] = {key: [] for key in keys}  # each line's converged (psi0, result), last first
    models = {}  # one model per batch size, moved from incidence to incidence (only the clamp moves)
    line_scenes = {}  # each line's scene at its first incidence: the others differ in psi0 alone
    for k in range(depth):
        batch = [(key, lines[key][k]) for key in keys if k < len(lines[key])]
        scenes = [_line_scene(line_scenes, options, key, p) for key, p in batch]
        # From the line's converged neighbours in incidence: a state does not depend on the clamp's
        # incidence, so the neighbours' strains, extrapolated to this psi0, are this rod's start.
        if method == "bvp":
            initial = [chains[key][0][1] if chains[key] else None for key, _ in batch]
        else:
            initial = [predict(chains[key], p.get("psi0_deg", 0.0)) for key, p in batch]
        if method != "bvp" and len(scenes) not in models:
            models[len(scenes)] = lent.enter_context(RodModel.lent(scenes, n, device=device))
        # A row carries the verdict (its state is stable: an unstable one is left for the stable
        # state beside it), not the eigenvalue: the checks stop at VERDICT_RTOL.
        results = solve_batch(scenes, n, method=method, tol=tol, initial=initial, device=device,
                              model=models.get(len(scenes)), eigenvalue_rtol=VERDICT_RTOL)
        for (key, p), r in zip(batch, results):
            if r.converged:  # warm-start the next incidence from converged neighbours only
                _extend(chains[key], p.get("psi0_deg", 0.0), r)
        if accuracy is not None:
            half = ("half", len(scenes))
            if method != "bvp" and half not in models:
                models[half] = lent.enter_context(RodModel.lent(scenes, n // COMPANION, device=device))
            missed = _estimate_errors(scenes, results, n, accuracy, method=method, tol=tol, device=device,
                                      model=models.get(half))
            finer += [batch[i][1] for i in missed]
        others = [None] * len(scenes)
        if states and method != "bvp":
            others = solve_batch(scenes, n, method=method, tol=tol, device=device, model=models.get(len(scenes)),
                                 eigenvalue_rtol=VERDICT_RTOL)
        for (key, p), sc, r, other in zip(batch, scenes, results, others):
            solved[p] = [sc, r, other]
    if finer:
        refined = _refine([solved[p][0] for p in finer], [solved[p][1] for p in finer], n, accuracy,
                          method=method, tol=tol, device=device)
        for p, r in zip(finer, refined):
            solved[p][1] = r
    rows = {}
    for p, (sc, r, other) in solved.items():
        if keep is not None:
            keep[p] = r
        est = r.error_estimate
        count, other_mbar = _states(r, other) if states else ("", "")
        rows[p] = {
            **identity(options, sc), "n": str(r.n), "method": method,
            "accuracy": "" if accuracy is None else f"{accuracy:g}",
            "Mbar": repr(r.root_bending_moment), "D": repr(r.drag),
            "error_estimate": "" if est is None else f"{est:.2e}",
            "tip_x": repr(float(r.tip[0])), "tip_y": repr(float(r.tip[1])), "tip_z": repr(float(r.tip[2])),
            "converged": str(bool(r.converged)), "residual": f"{r.residual:.3e}",
            "iterations": str(r.iterations), "states": count, "Mbar_other": other_mbar, "reason": r.reason,
        }
    return [rows[p] for p in points]


PREDICTOR_POINTS = 3  # the warm start extrapolates the last three neighbours: a quadratic in psi0
# A neighbour that moved this many times farther than the one before it jumped to another state:
# the chain starts again from it (an extrapolation across a jump would aim at neither state).
PREDICTOR_JUMP = 4.0


def predict(chain: list, psi0: float):
    """The warm start of a line's next incidence: its neighbours' strains (``chain``, converged
    ``(psi0, Result)``, the nearest first) extrapolated to ``psi0`` by the Lagrange polynomial
    through them, with the nearest neighbour's stability check for the Krylov start; ``None``
    without a neighbour.

    The strains of a line's equilibria are smooth in ``psi0`` away from folds, so the quadratic
    through three neighbours is off by ``O(dpsi^3)`` where the nearest alone is off by ``O(dpsi)``:
    the relaxation starts closer and settles in fewer steps (docs/solvers.md, "The warm start along a
    sweep line"). A start that overshoots (a fold or a kink between the neighbours and ``psi0``) is
    caught by ``solve.PREDICTED_STEPS``.
    """
    if not chain:
        return None
    nearest = chain[0][1]
    if len(chain) == 1:
        return nearest
    w = _weights(tuple(c[0] for c in chain), float(psi0))
    q = w[0] * nearest.state.q
    for wj, (_, r) in zip(w[1:], chain[1:]):
        q = q + wj * r.state.q
    return WarmStart(RodState(q), nearest)


@functools.lru_cache(maxsize=256)
def _weights(nodes: tuple, psi0: float) -> list:
    """``lagrange_weights`` as a list, once per incidence and neighbours: a batch's lines share them."""
    return lagrange_weights(nodes, psi0).tolist()


def _extend(chain: list, psi0: float, result) -> None:
    """Put a converged ``result`` at the head of its line's ``chain``; a jump (``PREDICTOR_JUMP``)
    or another resolution starts the chain again from it."""
    if chain and result.state is not None and chain[0][1].state is not None:
        q, q1 = result.state.q, chain[0][1].state.q
        if q.shape != q1.shape:
            chain.clear()
        elif len(chain) >= 2:
            d, d1 = (q - q1).ravel(), (q1 - chain[1][1].state.q).ravel()
            if d @ d > PREDICTOR_JUMP**2 * (d1 @ d1):  # |step| > PREDICTOR_JUMP |the step before|
                chain.clear()
    chain.insert(0, (psi0, result))
    del chain[PREDICTOR_POINTS:]


def _states(r, other):
    """``(states, Mbar_other)`` of a row from its result and the one the other path reached."""
    if other is None or not (other.converged and r.converged and other.stable and r.stable):
        return "1", ""
    a, b = r.state.q, other.state.q
    if a.shape != b.shape:
        return "1", ""
    weight = np.ones(3) if r.scene is None else np.array([r.scene.rod.ei_x, r.scene.rod.ei_y, r.scene.rod.gj])
    dist = np.sqrt(np.sum(weight * (a - b) ** 2))
    size = max(np.sqrt(np.sum(weight * a**2)), np.sqrt(np.sum(weight * b**2)), 1.0)
    if dist <= DISTINCT_STATES * size:
        return "1", ""
    return "2", repr(other.root_bending_moment)


def _estimate_errors(scenes, results, n, accuracy, *, method, tol, device, model=None) -> list[int]:
    """Set each converged result's ``error_estimate``; the indices of those that miss ``accuracy``."""
    ok = [k for k, r in enumerate(results) if r.converged]
    coarse = {}
    if ok:
        # From the fine equilibria themselves, resampled: a few steps each.
        got = solve_batch([scenes[k] for k in ok], n // COMPANION, method=method, tol=tol, device=device,
                          initial=[results[k].state for k in ok], check_stability=False,
                          model=model if len(ok) == len(scenes) else None)
        coarse = dict(zip(ok, got))
    missed = []
    for k, r in enumerate(results):
        c = coarse.get(k)
        if c is not None and c.converged:
            r.error_estimate = richardson(r, c, COMPANION)
        estimate = r.error_estimate if r.error_estimate is not None else float("inf")
        if r.converged and estimate > accuracy / ACCURACY_MARGIN:
            missed.append(k)
    return missed


# A row past its accuracy is refined at the first N of the ladder nested(n REFINE_SPREAD^k) at or
# above the N its estimate asks for: the chunk's rows that ask for nearby N share one batch (and
# one model) at most about this much finer than they asked, and a row's N depends on its own
# estimate alone, not on the chunk it is in.
REFINE_SPREAD = 1.25
REFINE_ROUNDS = 3  # each round refines from the last one's equilibrium at the N its estimate asks for


def refine_resolution(n: int, ask: int) -> int:
    """The N a row of a sweep at ``n`` edges is refined at when its estimate asks for ``ask``."""
    k = 1
    while (m := nested(math.ceil(n * REFINE_SPREAD**k))) < ask:
        k += 1
    return m


def _refine(scenes, results, n, accuracy, *, method, tol, device):
    """Rows past what N resolves: solved again finer from their own equilibria, at the N each
    estimate asks for on the ladder of ``refine_resolution`` (the rows at one N in one batch), the
    pair of the last two resolutions giving the estimate, for up to ``REFINE_ROUNDS`` rounds; a row
    still past it, or without an estimate, by ``solve_to_accuracy``."""
    out = list(results)
    last = {}  # row -> (N, result) of the finest converged resolution so far
    asks = {}
    again = []
    for i, r in enumerate(results):
        est = r.error_estimate
        if est is not None and np.isfinite(est):
            last[i] = (n, r)
            ask = min(refine_resolution(n, next_resolution(n, est, accuracy)), ACCURACY_N_MAX)
            if ask > n:
                asks[i] = ask
            else:  # already at the finest N the knob takes: the estimate stands, and says it misses
                not_reached(r, accuracy, ACCURACY_N_MAX)
        else:
            again.append(i)
    for _ in range(REFINE_ROUNDS):
        if not asks:
            break
        missed = {}
        rows = list(asks)
        fine = solve_grouped([scenes[i] for i in rows], [asks[i] for i in rows], [last[i][1].state for i in rows],
                             method, tol, device, VERDICT_RTOL)
        for i, f in zip(rows, fine):
            if not f.converged:
                again.append(i)
                continue
            m0, prev = last[i]
            m = asks[i]
            f.error_estimate = richardson(f, prev, m / m0)
            if prev is not results[i]:
                f.iterations += prev.iterations  # the rounds before this one
            last[i] = (m, f)
            if f.error_estimate <= accuracy / ACCURACY_MARGIN:
                out[i] = _refined(f, results[i], n)
            elif m < ACCURACY_N_MAX:
                ask = max(next_resolution(m, f.error_estimate, accuracy), m + 2)
                missed[i] = min(refine_resolution(n, ask), ACCURACY_N_MAX)
            else:
                again.append(i)
        asks = missed
    for i in sorted(again + list(asks)):
        r = solve_to_accuracy(scenes[i], accuracy, method=method, device=device)
        if i in last and last[i][1] is not results[i]:
            r.iterations += last[i][1].iterations  # the rounds that did not reach it
        out[i] = _refined(r, results[i], n)
    return out


def _refined(fine, r, n):
    est = r.error_estimate
    fine.reason += f"; refined from n = {n} (estimate there {float('nan') if est is None else est:.1e})"
    fine.iterations += r.iterations
    return fine


def _probe_plan(options: SceneOptions, axes: dict):
    """The probes of ``pick_resolution`` (the grid's corners with the other axes at their hardest:
    the fastest flow, the heaviest body force, the smallest ``lambda``, the largest ``eta``) and the
    N the companion solves at N / 2 need to resolve the grid's largest twist."""
    hardest = {}
    for name, pick in (("cauchy", max), ("W", lambda v: max(v, key=abs)), ("lam", min), ("eta", max)):
        if name in axes:
            hardest[name] = pick(axes[name])
    twists = sorted(set(axes.get("twist_deg", []))) or [None]
    psis = sorted(set(axes.get("psi0_deg", []))) or [None]
    probes = []
    for tw in {twists[0], twists[-1]}:
        for ps in {psis[0], psis[len(psis) // 2], psis[-1]}:
            values = dict(hardest, **({} if tw is None else {"twist_deg": tw}), **({} if ps is None else {"psi0_deg": ps}))
            probes.append(SweepPoint.of(**values))
    resolved = COMPANION * max(min_edges(scene_for(options, SweepPoint.of(**({} if tw is None else {"twist_deg": tw}))))
                               for tw in twists)
    return probes, resolved


def pick_resolution(options: SceneOptions, axes: dict, accuracy: float, *, method: str = "dr",
                    executor=None, device=None) -> int:
    """The N a sweep at ``accuracy`` runs at: the largest that ``solve_to_accuracy`` needs at the
    corners of the grid (first and last twist, first, middle and last incidence; ``_probe_plan``),
    made even so that the rows' companion solves at N / 2 are on the ladder."""
    return pick_resolutions([options], axes, accuracy, method=method, executor=executor, device=device)[0]


def pick_resolutions(cases, axes: dict, accuracy: float, *, method: str = "dr", executor=None,
                     device=None) -> list[int]:
    """``pick_resolution`` for each of ``cases``: their probes together, split into one part per
    worker of ``executor`` (all in this process without one), each part one
    ``solve_to_accuracy_batch``."""
    plans = [_probe_plan(o, axes) for o in cases]
    probes = [(c, pt) for c, (pts, _) in enumerate(plans) for pt in pts]
    parts = 1 if executor is None else max(1, min(getattr(executor, "_max_workers", 1) or 1, len(probes)))
    # Every part gets probes of every case (round robin): the cases' costs differ.
    split = [probes[k::parts] for k in range(parts)]
    args = [([cases[c] for c, _ in part], [pt for _, pt in part], accuracy, method, device) for part in split]
    needed = [_probe(*a) for a in args] if executor is None else list(executor.map(_probe, *zip(*args)))
    most = [0] * len(cases)
    for part, got in zip(split, needed):
        for (c, _), m in zip(part, got):
            most[c] = max(most[c], m)
    out = []
    for c, (_, resolved) in enumerate(plans):
        n = nested(max(most[c], resolved))
        out.append(n + n % 2)
    return out


def _probe(options, points, accuracy, method, device) -> list[int]:
    """The N ``solve_to_accuracy`` needs at each of ``points`` (of ``options``, one each)."""
    scenes = [scene_for(o, p) for o, p in zip(options, points)]
    with one_thread():
        if method == "bvp":
            return [solve_to_accuracy(sc, accuracy, method=method, device=device).n for sc in scenes]
        return [r.n for r in solve_to_accuracy_batch(scenes, accuracy, method=method, device=device,
                                                     eigenvalue_rtol=VERDICT_RTOL)]


def _read_done(path: str) -> set:
    """Keys of the complete rows of an existing sweep file; a torn last line is cut off."""
    if not os.path.exists(path):
        return set()
    with open(path, "rb") as fh:
        data = fh.read()
    if data and not data.endswith(b"\n"):
        # An interruption mid-row: keep only the complete lines.
        cut = data.rfind(b"\n") + 1
        with open(path, "r+b") as fh:
            fh.truncate(cut)
            os.fsync(fh.fileno())
        data = data[:cut]
    if not data:
        return set()
    reader = csv.DictReader(io.StringIO(data.decode()))
    if reader.fieldnames != COLUMNS:
        raise ValueError(f"--out {path!r} exists with other columns; give a new file to start a new sweep")
    return {row_key(row) for row in reader}


def rows_on_disk(path: str) -> int:
    """How many complete rows ``path`` holds (0 where it does not exist or is not a sweep's file)."""
    try:
        return len(_read_done(path))
    except (OSError, ValueError):
        return 0


def lock_path(out: str) -> str:
    """The file whose lock says that a sweep is writing ``out``: beside it."""
    return out + ".lock"


# The lock files this process holds (their descriptors). A process forked from it (a worker of a
# pool) closes its copies at once, so the lock lives exactly as long as the sweep that took it;
# closing a copy does not release the parent's lock (``flock`` belongs to the open file).
_HELD: set[int] = set()


def _close_held_in_child() -> None:
    for fd in list(_HELD):
        try:
            os.close(fd)
        except OSError:
            pass
    _HELD.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_held_in_child)


class OutputLock:
    """An exclusive lock on a sweep's output for the life of the sweep (``fcntl.flock`` on
    ``FILE.lock``, which holds the writer's PID).

    A second writer is refused with a ``ValueError`` naming the file and the holder. The kernel drops
    the lock when its process ends, however it ends, so a resume after a killed sweep takes it at
    once; the lock file itself stays (removing it would let a third process lock a new file while a
    second still holds the old one). Where ``fcntl`` is missing (Windows) sweeps are not locked.
    """

    def __init__(self, out: str):
        self.out = str(out)
        self.path = lock_path(self.out)
        self.fd = None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:
            return self
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip()
            os.close(fd)
            who = f"PID {holder}" if holder.isdigit() else "another process"
            raise ValueError(f"--out {self.out!r} is being written by another sweep ({who}, lock {self.path!r}); "
                             "wait for it to end or stop it, then run the same command again to resume") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd
        _HELD.add(fd)
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            _HELD.discard(self.fd)
            os.close(self.fd)  # releases the lock
            self.fd = None
        return False


def settings_path(out: str) -> str:
    """Where a sweep keeps the arguments it was started with: beside its CSV."""
    return out + ".settings.json"


def _check_settings(out: str, settings: dict) -> None:
    """A resume must have the arguments its file was started with: never two sweeps in one file."""
    meta = settings_path(out)
    if os.path.exists(meta):
        with open(meta) as fh:
            before = json.load(fh)
        before.pop("chunk_lines", None)  # a settings file may name it: the rows do not depend on it
        differ = [k for k in sorted(set(before) | set(settings)) if before.get(k) != settings.get(k)]
        if differ:
            k = differ[0]
            raise ValueError(f"--out {out!r} holds a sweep with {k} = {before.get(k)!r}, this run has {k} = "
                             f"{settings.get(k)!r} ({len(differ)} setting(s) differ: {', '.join(differ)}); resume it "
                             "with the same arguments, or give a new --out")
    elif os.path.exists(out) and os.path.getsize(out) > 0:
        raise ValueError(f"--out {out!r} exists without its settings file {meta!r}: it was not written by this "
                         "sweep; give a new --out")


def _write_settings(out: str, settings: dict) -> None:
    meta = settings_path(out)
    if os.path.exists(meta):
        return
    tmp = meta + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(settings, fh, indent=1)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, meta)


def _append(fh, rows) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    for row in rows:
        writer.writerow(row)
    fh.write(buf.getvalue())
    fh.flush()
    os.fsync(fh.fileno())


POOL_RESTARTS = 3  # a pool whose worker died is started again this many times before the sweep gives up


def _results(chunks, run, executor, workers, scheduler, pool=None):
    """Each chunk's rows: in chunk order from this process, the given executor or a pool of
    ``workers`` processes (started again, with the unfinished chunks, when a worker dies); in the
    order they finish from a Dask scheduler (``dask_results``)."""
    if scheduler is not None:
        yield from dask_results(chunks, run, scheduler)
        return
    if executor is None and not workers:
        for ch in chunks:
            yield run(ch)
        return
    if executor is not None:
        futures = [executor.submit(run, ch) for ch in chunks]
        for f in futures:
            yield f.result()
        return
    pending = list(chunks)
    restarts = 0
    while pending:
        pool = pool if pool is not None else worker_pool(workers)
        futures = [pool.submit(run, ch) for ch in pending]
        try:
            for k, f in enumerate(futures):
                rows = f.result()
                pending = pending[1:]
                yield rows
        except BrokenProcessPool:
            _close(pool, finished=False)
            restarts += 1
            if restarts > POOL_RESTARTS:
                raise RuntimeError(f"sweep workers died {restarts} times; the rows finished so far are kept") from None
            print(f"[sweep] a worker process died; starting the pool again for the {len(pending)} unfinished "
                  "chunk(s)", file=sys.stderr)
        except BaseException:
            _close(pool, finished=False)
            raise
        else:
            _close(pool, finished=True)
        pool = None


def usable_cores() -> int:
    """The cores this process may run on (its affinity where the system says, else all)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes for a sweep's chunks. The workers ignore SIGINT: a Ctrl-C
    (which a terminal sends to every process of the group) is the sweep's to handle, which stops
    them (``_close``) and keeps the rows written."""
    return ProcessPoolExecutor(workers, initializer=_ignore_interrupts)


def _ignore_interrupts() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _close(pool, finished: bool) -> None:
    """Shut ``pool`` down: after its last chunk, waiting for its workers to exit (they are idle; a
    pool left to the interpreter's exit can race it, which then prints a traceback: CPython's
    ``shutdown(wait=False)`` issue 83279); otherwise (an error, an interruption) at once, its
    unstarted chunks cancelled and its workers stopped mid-chunk (their rows are not written)."""
    if not finished:
        stop = getattr(pool, "terminate_workers", None)  # Python 3.14
        if stop is not None:
            stop()
        else:
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                process.terminate()
    pool.shutdown(wait=finished, cancel_futures=not finished)


def parse_scheduler(text: str):
    """``"local:K"`` (a ``LocalCluster`` of K worker processes for the run) or a scheduler's address
    (``tcp://host:8786``, ``host:8786``)."""
    text = str(text).strip()
    if text.startswith("local"):
        _, _, k = text.partition(":")
        try:
            workers = int(k)
        except ValueError:
            workers = 0
        if workers < 1:
            raise ValueError(f"--scheduler local:K needs K >= 1 worker processes, got {text!r}")
        return ("local", workers)
    host, sep, port = text.rpartition("://")[2].rpartition(":")
    if not text or " " in text or not sep or not host or not port.isdigit():
        raise ValueError(f"--scheduler must be local:K or a Dask scheduler's address (tcp://HOST:PORT or HOST:PORT), "
                         f"got {text!r}")
    return ("address", text)


def _dask():
    try:
        import distributed
    except ImportError:
        raise ValueError("--scheduler needs Dask's distributed scheduler: pip install 'dersim[dask]'") from None
    return distributed


@contextlib.contextmanager
def _interrupts_ignored():
    """SIGINT ignored in this process for the block (where it can be: the main thread), so that the
    processes it starts inherit the ignored disposition (Python then installs no handler of its own
    in them); the handler before is restored after. Only an ignored signal survives the ``exec`` of
    a spawned worker (a handler is reset, a blocked mask was found cleared), so a Ctrl-C during the
    block itself (a cluster's start, a few seconds) is lost; one after it stops the sweep. A worker
    the cluster restarts later ignores it from its set-up on (``_interrupts_ignored_plugin``)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


def _interrupts_ignored_plugin(distributed):
    """A Dask worker plugin that ignores SIGINT in each worker from its set-up on: the workers a
    cluster restarts after the sweep's start (a dead one's replacement) do not inherit the ignored
    signal the first ones were started with."""

    class IgnoreInterrupts(distributed.WorkerPlugin):
        name = "dersim-ignore-interrupts"

        def setup(self, worker):
            if threading.current_thread() is threading.main_thread():  # where a handler can be set
                _ignore_interrupts()

    return IgnoreInterrupts()


def dask_results(chunks, run, scheduler):
    """Each chunk's rows as it finishes on a Dask cluster (``parse_scheduler``).

    Chunks are independent tasks (pure: the same chunk gives the same rows anywhere), so a worker
    that dies costs only its chunks, which the scheduler computes again elsewhere (Dask's
    ``allowed-failures``); the client writes each chunk's rows as they arrive."""
    distributed = _dask()
    kind, where = parse_scheduler(scheduler) if isinstance(scheduler, str) else scheduler
    cluster = None
    if kind == "local":
        # Started with SIGINT ignored, which its worker processes inherit: a Ctrl-C (which a
        # terminal sends to every process of the group) is the sweep's to handle, as with the
        # pool's workers; each worker printed its own KeyboardInterrupt traceback. Its logs are
        # kept to CRITICAL: a worker stopped mid-chunk logged its lost scheduler as an ERROR with a
        # traceback, and what goes wrong in a chunk reaches the sweep as the chunk's exception.
        with _interrupts_ignored():
            cluster = distributed.LocalCluster(n_workers=where, threads_per_worker=1, processes=True,
                                               dashboard_address=":0", silence_logs=50)
        client = distributed.Client(cluster)
        client.register_plugin(_interrupts_ignored_plugin(distributed))  # and those it restarts
    else:
        try:
            client = distributed.Client(where, timeout="20s")
        except OSError as exc:
            raise ValueError(f"--scheduler {where!r}: no Dask scheduler answers there ({exc})") from None
    try:
        futures = [client.submit(run, ch, pure=False, key=f"dersim-chunk-{k}") for k, ch in enumerate(chunks)]
        for future in distributed.as_completed(futures):
            yield future.result()
            future.release()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_sweep(options, axes: dict, *, n: int | None = None, method: str, tol: float, out: str,
              accuracy: float | None = None, chunk_lines: int | None = None, executor=None, workers: int | None = None,
              scheduler=None, device=None, progress=None, states: bool = False, say=None) -> dict:
    """Solve every point of the grid not already in ``out`` and append its row; returns counts.

    Parameters
    ----------
    options : SceneOptions, Case, or a list of them
        The scene every point starts from (a ``Case`` means ``SceneOptions(case=case)``). A list
        sweeps each over the same axes in one run: the case is an axis (the paper's Fig. 5 is five
        cases), with one pool of workers for all.
    axes : dict
        ``name -> values`` for any of ``AXES`` (``twist_deg``, ``psi0_deg``, ``cauchy``, ``W``,
        ``lam``, ``eta``): a list of numbers, or text as on the command line (``"0:720:30"``); the
        grid is their product, each value given over ``options``. Two points whose values agree to
        ``KEY_DIGITS`` significant digits would write one row and are refused.
    n : int, optional
        Edges of every rod. Give ``n`` or ``accuracy``.
    accuracy : float, optional
        Relative error asked of ``Mbar`` and ``D``: N is picked for each case by ``pick_resolution``
        and each row carries its own Richardson estimate (``solve_chunk``); the counts report the N.
    chunk_lines : int, optional
        Lines (points that differ only in ``psi0``, solved as a warm-start chain) per chunk; by
        default ``chunk_size``'s. The rows do not depend on it: a line's chain is the same in any
        chunk, and a rod's solve does not depend on the others of its batch.
    executor : concurrent.futures.Executor, optional
        Where chunks run; a worker that dies then fails the sweep (the rows finished are kept).
    workers : int, optional
        Run the chunks on one pool of this many processes, which the sweep starts again (and gives
        the unfinished chunks again) when a worker dies. The accuracy probes run in this process.
    scheduler : str, optional
        ``"local:K"`` or a Dask scheduler's address: the chunks run on that cluster
        (``dask_results``), and their rows are written as they arrive.
    progress : callable, optional
        ``progress(rows_done)`` after each chunk.
    states : bool
        Also solve every point from the straight rod and mark the rows where the two paths reach two
        distinct stable states (``states``, ``Mbar_other``; ``solve_chunk``).
    say : callable, optional
        ``say(line)`` with a line for the user before the work: a pool of more workers (after
        leaving out those beyond the chunks) than this process has cores.

    The sweep's arguments are kept beside the CSV (``settings_path``); a resume with other arguments
    is refused. The sweep holds a lock on ``out`` while it runs (``OutputLock``, ``FILE.lock``): a
    second sweep on the same file meanwhile raises ``ValueError`` naming the holder's PID. A failed
    write (a full disk) raises ``OSError`` with what to do: the rows before it are on disk, a
    half-written last line is dropped on resume.
    """
    many = isinstance(options, (list, tuple))
    cases = [SceneOptions(case=o) if isinstance(o, Case) else o for o in (options if many else [options])]
    for o in cases:
        if not isinstance(o, SceneOptions):
            raise ValueError(f"options must be SceneOptions or Cases, got {type(o).__name__}")
    if not cases:
        raise ValueError("options must name at least one scene")
    labels = [o.label for o in cases]
    if len(set(labels)) != len(labels):
        raise ValueError(f"the cases of a sweep must differ, got {labels}")
    check_finite("tol", tol)
    if (n is None) == (accuracy is None):
        raise ValueError("give exactly one of n (edges) and accuracy (relative error)")
    if n is not None:
        n = check_int("n", n, 2)
    if workers is not None:
        workers = check_int("workers", workers, 0)  # 0: in this process
    if not isinstance(out, (str, os.PathLike)) or not str(out):
        raise ValueError(f"out must name a CSV file, got {out!r}")
    out = str(out)
    if progress is not None and not callable(progress):
        raise ValueError(f"progress must be a callable (or None), got {type(progress).__name__}")
    if sum(x is not None for x in (executor, workers or None, scheduler)) > 1:
        raise ValueError("give one of an executor, a number of workers and a scheduler")
    if scheduler is not None and isinstance(scheduler, str):
        scheduler = parse_scheduler(scheduler)
    if accuracy is not None:
        accuracy = check_in("accuracy", accuracy, 1e-7, 1.0)
        if method == "bvp":
            raise ValueError("a sweep's accuracy mode picks N for the discrete rod (method dr or newton); "
                             "the BVP sweeps at its own collocation tolerance (--tol)")
    if chunk_lines is not None:
        chunk_lines = check_int("chunk_lines", chunk_lines, 1)
    axes = axis_values(axes)
    points = _grid(axes)
    # Every point's scene is built (and so checked) before any work; it also gives the row's key.
    per_case = []
    for o in cases:
        line_scenes: dict = {}
        scenes = [_line_scene(line_scenes, o, p.line, p) for p in points]
        if n is not None and method != "bvp":
            # Refused before any work, with the N that would do (a line's points share their rod).
            check_resolution(max(line_scenes.values(), key=lambda sc: sc.rod.largest_twist_rate_deg()), n)
        lines = {key: identity(o, sc) for key, sc in line_scenes.items()}  # a line's rows differ in psi0 alone
        idents = [{**lines[p.line], "psi0_deg": key_text(sc.psi0_deg)} for p, sc in zip(points, scenes)]
        _check_distinct(points, idents)
        per_case.append(idents)
    scene_settings = [o.to_dict() for o in cases] if many else cases[0].to_dict()
    settings = {"scene": scene_settings, "axes": {k: axes[k] for k in GRID_ORDER if k in axes},
                "n": n, "accuracy": accuracy, "method": method, "tol": tol, "states": bool(states)}
    # One writer per file for the life of the sweep: a second sweep on the same --out is refused.
    with OutputLock(out):
        _check_settings(out, settings)
        done = _read_done(out)
        todo = [(c, p) for c, idents in enumerate(per_case) for p, ident in zip(points, idents)
                if _key(ident, n, method, accuracy) not in done]
        pool = None
        if workers and executor is None and scheduler is None and todo:
            kernels.prepare(device)  # loaded before the fork: every worker inherits them
        try:
            ns = [n] * len(cases)
            if accuracy is not None and todo:
                # In this process: a few small batches, cheaper here than in fresh workers (each
                # would build its own models for the probes' resolutions).
                ns = pick_resolutions(cases, axes, accuracy, method=method, device=device)
            key_of = {(c, p): _key(ident, ns[c], method, accuracy)
                      for c, idents in enumerate(per_case) for p, ident in zip(points, idents)}
            size = chunk_lines or chunk_size(len({p.line for p in points}), len(cases),
                                             _parallel(workers, executor, scheduler))
            chunks = _chunks(points, len(cases), size, key_of, done)
            if method != "bvp":  # a chunk's lines are one batch: refused here, with the N that fits
                for m in set(ns) - {None}:  # None: an accuracy sweep with nothing left to do
                    check_size(method, m, size)
            if workers and executor is None and scheduler is None and chunks:
                workers = min(workers, len(chunks))  # a worker beyond the chunks would only be forked
                cores = usable_cores()
                if say is not None and workers > cores:
                    say(f"{workers} workers are more than the {cores} cores this process may use; they share "
                        "them, and each chunk takes longer")
                pool = worker_pool(workers)
            _write_settings(out, settings)
            run = functools.partial(_run_case_chunk, tuple(cases), tuple(ns), method=method, tol=tol, device=device,
                                    accuracy=accuracy, states=bool(states))
            written = _write_rows(out, _results(chunks, run, executor, workers, scheduler, pool=pool), done, progress)
        except BaseException:
            if pool is not None:
                _close(pool, finished=False)
            raise
        n_out = ns[0] if not many else {label: v for label, v in zip(labels, ns)}
        return {"points": len(points) * len(cases), "skipped": len(points) * len(cases) - len(todo),
                "written": written, "n": n_out}


# A chunk of this many lines is one batch of as many rods per launch; larger batches share each
# launch's and each solve's fixed costs among more rows (measured: docs/benchmarks-fig5.md, "Chunk
# size"), and every chunk's rows are on disk as soon as it ends.
CHUNK_LINES_MAX = 16
CHUNKS_PER_WORKER = 2  # at least this many chunks per worker, where there are enough lines


def chunk_size(lines: int, cases: int = 1, parallel: int | None = None) -> int:
    """Lines per chunk for ``lines`` lines of each of ``cases`` cases on ``parallel`` workers: as
    large as ``CHUNK_LINES_MAX`` allows while every worker gets ``CHUNKS_PER_WORKER`` chunks, then
    evened out so that a case's chunks hold the same number of lines (25 lines on 16: 13 and 12)."""
    size = CHUNK_LINES_MAX
    if parallel is not None and parallel > 1:
        size = min(size, math.ceil(lines * cases / (CHUNKS_PER_WORKER * parallel)))
    size = max(1, min(size, lines))
    return math.ceil(lines / math.ceil(lines / size))


def _parallel(workers, executor, scheduler) -> int | None:
    """How many chunks run at once: the pool's workers, a local cluster's, an executor's; ``None``
    where that is not known here (a remote scheduler)."""
    if scheduler is not None:
        kind, where = parse_scheduler(scheduler) if isinstance(scheduler, str) else scheduler
        return where if kind == "local" else None
    if executor is not None:
        return getattr(executor, "_max_workers", None)
    return workers or 1


def _chunks(points, n_cases, chunk_lines, key_of, done) -> list[tuple[int, list[SweepPoint]]]:
    """``(case, points)`` chunks of a few whole lines of one case each, those with a row still to do.
    They are cut from the whole grid, not from what is left, so that a resumed chunk repeats the
    same warm-start chain and gives the same numbers as an uninterrupted run."""
    lines: dict[tuple, list[SweepPoint]] = {}
    for p in points:
        lines.setdefault(p.line, []).append(p)
    ordered = list(lines.values())
    chunks = []
    for c in range(n_cases):
        for k in range(0, len(ordered), chunk_lines):
            pts = [p for line in ordered[k:k + chunk_lines] for p in line]
            if any(key_of[(c, p)] not in done for p in pts):
                chunks.append((c, pts))
    return chunks


def _write_rows(out, results, done, progress) -> int:
    """Append each chunk's new rows to ``out`` as it arrives (the header first on a new file), each
    chunk flushed to disk; returns the rows written."""
    new_file = not os.path.exists(out) or os.path.getsize(out) == 0
    written = 0
    try:
        with open(out, "a", newline="") as fh:
            if new_file:
                fh.write(",".join(COLUMNS) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
            for rows in results:
                rows = [r for r in rows if row_key(r) not in done]
                done.update(row_key(r) for r in rows)  # a chunk computed twice is written once
                _append(fh, rows)
                written += len(rows)
                if progress is not None:
                    progress(len(rows))
    except OSError as exc:
        raise OSError(exc.errno, f"cannot write --out {out!r}: {exc.strerror or exc}; the {written} rows written "
                                 "before it are kept: free the space and run the same command again to resume") from exc
    return written


def _run_case_chunk(cases, ns, chunk, *, method, tol, device, accuracy, states=False):
    c, points = chunk
    return solve_chunk(cases[c], points, ns[c], method, tol, device, accuracy, states=states)


__all__ = ["run_sweep", "usable_cores", "axis_values", "key_text", "rows_on_disk", "worker_pool", "solve_chunk", "chunk_size", "predict", "pick_resolutions", "OutputLock", "lock_path", "pick_resolution", "parse_range", "parse_scheduler", "row_key", "grid",
           "scene_for", "identity", "SweepPoint", "COLUMNS", "IDENTITY"]
