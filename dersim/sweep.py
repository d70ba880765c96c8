"""Sweeps of equilibria over twist, incidence and flow speed, written durably and resumable.

A sweep is a grid of points (``twist_deg`` x ``psi0_deg`` x ``cauchy``) of one case. Points are
grouped in chunks (a few twists, every incidence), and each chunk is solved as one batch: the
rods of different twists share the launches, and each incidence starts from the equilibrium of
the previous one (a warm start). Chunks can go to any ``concurrent.futures``-style executor
(``ProcessPoolExecutor`` for both cores here, a Dask ``Client`` for a cluster): ``solve_chunk``
is a plain top-level function of picklable arguments.

Each finished row is appended to the CSV and flushed to disk at once, so an interrupted sweep
loses only the chunk in flight; running the same command again skips the rows already written
(keyed by their inputs) and drops a half-written last line if the interruption left one.
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass

from dersim.loads import AeroLaw, LoadAero, LoadBody
from dersim.params import Case, RodParams, Scene, check_finite
from dersim.rod import rotate_state

COLUMNS = ["case", "twist_deg", "psi0_deg", "cauchy", "W", "n", "method", "Mbar", "D", "tip_x", "tip_y",
           "tip_z", "converged", "residual", "iterations", "reason"]
KEY = ("case", "twist_deg", "psi0_deg", "cauchy", "n", "method")


def parse_range(text: str, name: str) -> list[float]:
    """``"A:B:STEP"`` (inclusive of B when it falls on the grid), ``"A,B,C"`` or ``"A"``."""
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            a, b, step = parts
            if not all(math.isfinite(v) for v in parts) or step <= 0 or b < a:
                raise ValueError
            count = int(math.floor((b - a) / step + 1e-9)) + 1
            return [round(a + k * step, 10) for k in range(count)]
        values = [float(p) for p in text.split(",")]
        if not all(math.isfinite(v) for v in values):
            raise ValueError
        return values
    except ValueError:
        raise ValueError(f"{name} must be A:B:STEP with STEP > 0 and B >= A, or a list A,B,C of finite "
                         f"numbers, got {text!r}") from None


@dataclass(frozen=True)
class SweepPoint:
    case: str
    twist_deg: float
    psi0_deg: float
    cauchy: float

    def key(self, n, method):
        return (self.case, f"{self.twist_deg:g}", f"{self.psi0_deg:g}", f"{self.cauchy:g}", str(n), method)


def scene_for(case: Case, point: SweepPoint) -> Scene:
    """The case's rod at the point's twist, its weight, and flow only when ``cauchy > 0``."""
    rod = RodParams(lam=case.lam, eta=case.eta, twist_deg=point.twist_deg, section=case.section)
    loads = []
    if case.W != 0.0:
        loads.append(LoadBody.weight(case.W))
    if point.cauchy > 0.0:
        loads.append(LoadAero(point.cauchy, AeroLaw.for_section(case.section)))
    return Scene(rod, point.psi0_deg, tuple(loads))


def solve_chunk(case: Case, points: list[SweepPoint], n: int, method: str, tol: float,
                device: str | None = None) -> list[dict]:
    """Solve a chunk: one batch per incidence, each warm-started from the previous incidence.

    ``points`` must be ordered by incidence within each (twist, cauchy) line; the lines are
    batched together. Returns one row (dict of ``COLUMNS``) per point.
    """
    from threadpoolctl import threadpool_limits

    # One BLAS thread: the chunks are the parallelism. Several worker processes each running
    # OpenBLAS's default pool fight over the cores (measured: the cattail sweep at N = 128 on 2
    # workers took 22 s with it, 9.5 s without; one process alone is not slower).
    with threadpool_limits(limits=1, user_api="blas"):
        return _solve_chunk(case, points, n, method, tol, device)


def _solve_chunk(case, points, n, method, tol, device):
    from dersim.solve import solve_batch

    lines: dict[tuple, list[SweepPoint]] = {}
    for p in points:
        lines.setdefault((p.twist_deg, p.cauchy), []).append(p)
    keys = list(lines)
    depth = max(len(v) for v in lines.values())
    rows = {}
    previous = {}
    for k in range(depth):
        batch = [(key, lines[key][k]) for key in keys if k < len(lines[key])]
        scenes = [scene_for(case, p) for _, p in batch]
        # The neighbour in incidence, turned about e_Z onto the new clamp (rod.rotate_state).
        initial = [None if key not in previous else
                   rotate_state(previous[key][0].extra["dr_state"], p.psi0_deg - previous[key][1])
                   for key, p in batch]
        if all(i is None for i in initial):
            initial = None
        elif any(i is None for i in initial):
            # Mixed warm and cold starts: cold ones start from a straight rod.
            pass  # solve_batch starts the None entries cold
        results = solve_batch(scenes, n, method=method, tol=tol, initial=initial, device=device)
        for (key, p), r in zip(batch, results):
            if r.converged:
                previous[key] = (r, p.psi0_deg)  # warm-start the next incidence from a converged neighbour only
            rows[p] = {
                "case": case.name, "twist_deg": f"{p.twist_deg:g}", "psi0_deg": f"{p.psi0_deg:g}",
                "cauchy": f"{p.cauchy:g}", "W": f"{case.W:g}", "n": str(n), "method": method,
                "Mbar": repr(r.root_bending_moment), "D": repr(r.drag), "tip_x": repr(float(r.tip[0])),
                "tip_y": repr(float(r.tip[1])), "tip_z": repr(float(r.tip[2])),
                "converged": str(bool(r.converged)), "residual": f"{r.residual:.3e}",
                "iterations": str(r.iterations), "reason": r.reason,
            }
    return [rows[p] for p in points]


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
    return {tuple(row[k] for k in KEY) for row in reader}


def _append(fh, rows) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    for row in rows:
        writer.writerow(row)
    fh.write(buf.getvalue())
    fh.flush()
    os.fsync(fh.fileno())


def run_sweep(case: Case, twists, psi0s, cauchys, *, n: int, method: str, tol: float, out: str,
              chunk_twists: int = 5, executor=None, device=None, progress=None) -> dict:
    """Solve every point not already in ``out`` and append its row; returns counts.

    Parameters
    ----------
    executor : concurrent.futures.Executor, optional
        Where chunks run (``None``: in this process, one after the other).
    progress : callable, optional
        ``progress(rows_done)`` after each chunk.
    """
    check_finite("tol", tol)
    points = [SweepPoint(case.name, float(t), float(p), float(c)) for c in cauchys for t in twists for p in psi0s]
    done = _read_done(out)
    todo = [p for p in points if p.key(n, method) not in done]
    # Chunks: a few twists (and one flow speed) with all their incidences, in incidence order.
    # They are cut from the whole grid, not from what is left, so a resumed chunk repeats the
    # same warm-start chain and gives the same numbers as an uninterrupted run.
    chunks = []
    for c in cauchys:
        for k in range(0, len(twists), chunk_twists):
            group = {float(t) for t in twists[k:k + chunk_twists]}
            pts = [p for p in points if p.cauchy == float(c) and p.twist_deg in group]
            pts.sort(key=lambda p: (p.psi0_deg, p.twist_deg))
            if any(p.key(n, method) not in done for p in pts):
                chunks.append(pts)
    new_file = not os.path.exists(out) or os.path.getsize(out) == 0
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    written = 0
    with open(out, "a", newline="") as fh:
        if new_file:
            fh.write(",".join(COLUMNS) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        if executor is None:
            results = (solve_chunk(case, ch, n, method, tol, device) for ch in chunks)
        else:
            futures = [executor.submit(solve_chunk, case, ch, n, method, tol, device) for ch in chunks]
            results = (f.result() for f in futures)
        for rows in results:
            rows = [r for r in rows if tuple(r[k] for k in KEY) not in done]
            _append(fh, rows)
            written += len(rows)
            if progress is not None:
                progress(len(rows))
    return {"points": len(points), "skipped": len(points) - len(todo), "written": written}


__all__ = ["run_sweep", "solve_chunk", "parse_range", "SweepPoint", "COLUMNS"]
