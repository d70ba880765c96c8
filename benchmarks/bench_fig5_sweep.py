"""The Fig. 5 sweep as a user runs it: 5 cases x 25 twists x 13 incidences = 1,625 equilibria.

Run: ``.venv/bin/python benchmarks/bench_fig5_sweep.py [--accuracy 1e-3] [--n 64 128] [--workers 2]``.
Each case goes through ``dersim.sweep.run_sweep`` (chunks of twists, batched, on a process pool;
the default method, the relaxation),
once with ``accuracy`` (N picked per case, each row with its own Richardson error estimate) and
once at each fixed N. The error is measured, not assumed: at four fixed sample points per case,
and (accuracy mode) at the two rows whose estimate is largest, the rows are compared with the
BVP. Writes ``docs/benchmarks-fig5.md``.
"""

from __future__ import annotations

import argparse
import re
import csv
import statistics
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from _docs import machine, write_doc

from dersim.cases import CASES
from dersim.solvers.accuracy import relative_change
from dersim.solvers.bvp import solve_bvp
from dersim.options import SceneOptions
from dersim.sweep import SweepPoint, chunk_size, run_sweep, scene_for, solve_chunk

SAMPLES = [(0.0, 0.0), (150.0, 45.0), (360.0, 90.0), (720.0, 135.0)]
METHOD = "dr"


BRANCH = 1e-2  # tips this far apart are two equilibria, not one with a discretisation error


def true_error(case, row, n, accuracy=None) -> tuple[float, bool]:
    """Relative error of a row's Mbar and D (the larger) against the BVP, and whether the BVP had
    to be started from the row's own state to find its equilibrium.

    Some cases have several stable states at one point (the daffodil: docs/scenes.md); the sweep's
    warm chain and the BVP's own load continuation can end on different ones. The error of the
    row is then measured against the BVP started from the row's state, reproduced by solving its
    chunk again (chunks are deterministic).
    """
    import numpy as np

    point = SweepPoint.of(twist_deg=float(row["twist_deg"]), psi0_deg=float(row["psi0_deg"]))
    scene = scene_for(SceneOptions(case=case), point)
    ref = solve_bvp(scene, tol=1e-8)
    tip = np.array([float(row[k]) for k in ("tip_x", "tip_y", "tip_z")])
    seeded = False
    if not ref.converged or np.linalg.norm(ref.tip - tip) > BRANCH:
        twists = [30.0 * k for k in range(25)]
        group = twists[5 * (twists.index(point.get("twist_deg")) // 5):][:5]
        chunk = [SweepPoint.of(twist_deg=t, psi0_deg=15.0 * k) for t in group for k in range(13)]
        kept = {}
        solve_chunk(SceneOptions(case=case), chunk, n, METHOD, 1e-6, accuracy=accuracy, results=kept)
        ref = solve_bvp(scene, tol=1e-8, initial=kept[point])
        seeded = True
    if not ref.converged:
        return float("nan"), seeded
    return max(relative_change(float(row["Mbar"]), ref.root_bending_moment),
               relative_change(float(row["D"]), ref.drag) if ref.drag else 0.0), seeded


def checked_rows(rows, worst_estimates: int):
    """The rows at SAMPLES, then the ``worst_estimates`` rows of largest error estimate."""
    picked = [next(r for r in rows if float(r["twist_deg"]) == tw and float(r["psi0_deg"]) == psi)
              for tw, psi in SAMPLES]
    if worst_estimates:
        ranked = sorted((r for r in rows if r["error_estimate"]), key=lambda r: -float(r["error_estimate"]))
        picked += [r for r in ranked if r not in picked][:worst_estimates]
    return picked


def run_case(case, pool, tmp, label, **kw):
    twists = [30.0 * k for k in range(25)]
    psis = [15.0 * k for k in range(13)]
    out = str(Path(tmp) / f"{case.name}-{label}.csv")
    t0 = time.perf_counter()
    counts = run_sweep(case, {"twist_deg": twists, "psi0_deg": psis}, method=METHOD, tol=1e-6, out=out,
                       executor=pool, **kw)
    wall = time.perf_counter() - t0  # the sweep alone; the BVP checks are not timed
    with open(out) as fh:
        return list(csv.DictReader(fh)), wall, counts


ACCURACY_HEADER = [
    "| case | N | equilibria | refined | not converged | wall [s] | ms per equilibrium | largest estimate | "
    "worst true error at 6 rows | BVP seeded from the row (tau0/psi0) |",
    "|---|---|---|---|---|---|---|---|---|---|",
]


def accuracy_table(pool, tmp, acc) -> list[str]:
    """The five cases swept with ``accuracy = acc``: one table row per case and the total."""
    lines, total_points, total_wall = [], 0, 0.0
    for name, case in CASES.items():
        rows, wall, counts = run_case(case, pool, tmp, f"acc{acc:g}", accuracy=acc)
        bad = sum(r["converged"] != "True" for r in rows)
        refined = sum("refined" in r["reason"] for r in rows)
        est = max(float(r["error_estimate"]) for r in rows if r["error_estimate"])
        checks = [(r, *true_error(case, r, counts["n"], acc)) for r in checked_rows(rows, 2)]
        at, worst, _ = max(checks, key=lambda c: c[1])
        seeded = "; ".join(f"{r['twist_deg']}/{r['psi0_deg']}" for r, _, s in checks if s)
        lines.append(f"| {name} | {counts['n']} | {len(rows)} | {refined} | {bad} | {wall:.1f} | "
                     f"{1e3 * wall / len(rows):.0f} | {est:.1e} | {worst:.1e} (estimate "
                     f"{float(at['error_estimate']):.1e}) | {seeded or '-'} |")
        print(f"accuracy {acc:g}", lines[-1], flush=True)
        total_points += len(rows)
        total_wall += wall
    return [*ACCURACY_HEADER, *lines,
            f"| all | | {total_points} | | | {total_wall:.1f} | {1e3 * total_wall / total_points:.0f} | | | |"]


ACCURACY_NOTE = [
    "N is picked per case by `pick_resolution` (`solve_to_accuracy` at the grid's corners); each row",
    "carries its Richardson estimate from a second solve at N / 2, and a row whose estimate is above",
    "half the accuracy asked is solved again finer (\"refined\"; its estimate is then that of its last",
    "two resolutions). The true error is measured against",
    "the BVP at the four samples and the two rows of largest estimate: the worst of the six, with that",
    "row's estimate. Where the BVP's own load ramp fails, or ends on another equilibrium than the",
    f"row's (tips more than {BRANCH:g} apart: the daffodil has several stable states), the BVP is started from the",
    "row's state instead, and the last column names those rows.",
]


# How Python treats dersim's own bytecode in each timed command: cached (Python's default: the first
# run writes it, the others read it) and compiled from the sources in every process (what
# PYTHONDONTWRITEBYTECODE=1 does to an editable install, whose sources have no bytecode otherwise).
BYTECODE = {"cached": {"PYTHONDONTWRITEBYTECODE": None, "PYTHONPYCACHEPREFIX": "pycache"},
            "compiled in every run": {"PYTHONDONTWRITEBYTECODE": "1", "PYTHONPYCACHEPREFIX": None}}


def _environment(tmp, changes: dict) -> dict:
    import os

    env = dict(os.environ)
    for key, value in changes.items():
        env.pop(key, None)
        if value is not None:
            env[key] = str(Path(tmp) / value) if key == "PYTHONPYCACHEPREFIX" else value
    return env


def one_command(tmp, acc, workers, runs: int = 9) -> list[str]:
    """``dersim sweep --case all --accuracy acc --workers K`` as a user types it (a fresh process,
    start-up included), with dersim's bytecode cached and compiled in every process (``BYTECODE``,
    taking turns; one untimed run first writes the cache), and its rows against the per-case runs
    above (same N, same chains)."""
    import os
    import subprocess
    import sys

    exe = str(Path(sys.executable).with_name("dersim"))
    envs = {name: _environment(tmp, changes) for name, changes in BYTECODE.items()}

    def command(out, env):
        return subprocess.run([exe, "sweep", "--case", "all", "--accuracy", f"{acc:g}", "--workers", str(workers),
                               "--out", out], capture_output=True, text=True, env=env)

    command(str(Path(tmp) / "all-cache.csv"), envs["cached"])
    walls = {name: [] for name in envs}
    outs, said = {}, {}
    for run in range(runs):  # the machine is shared: the median of a few whole commands
        for name, env in envs.items():
            outs[name] = str(Path(tmp) / f"all{run}-{name.split()[0]}.csv")
            t0 = time.perf_counter()
            done = command(outs[name], env)
            walls[name].append(time.perf_counter() - t0)
            said[name] = re.sub(r'in [^ ,]*[.]csv', 'in the --out file', done.stdout.strip().splitlines()[-1])
    alone = {}
    for case in CASES:
        with open(Path(tmp) / f"{case}-acc{acc:g}.csv") as fh:
            alone.update({(case, r["twist_deg"], r["psi0_deg"]): float(r["Mbar"]) for r in csv.DictReader(fh)})

    def compared(path):
        """The last run's rows of one setting, and their largest difference in Mbar from the per-case runs."""
        with open(path) as fh:
            rows = list(csv.DictReader(fh))
        return rows, max(relative_change(float(r["Mbar"]), alone[(r["case"], r["twist_deg"], r["psi0_deg"])])
                         for r in rows)
    here = "compiled in every run" if os.environ.get("PYTHONDONTWRITEBYTECODE") else "cached"
    lines = [f"| command | dersim's bytecode | equilibria | wall, start-up included, median of {runs} (range) [s] | "
             "ms per equilibrium | largest relative difference in Mbar from the per-case runs | it said |",
             "|---|---|---|---|---|---|---|"]
    for name, w in walls.items():
        wall = statistics.median(w)
        rows, worst = compared(outs[name])
        mark = " (this machine's environment)" if name == here else ""
        lines.append(f"| `dersim sweep --case all --accuracy {acc:g} --workers {workers}` | {name}{mark} | {len(rows)} | "
                     f"{wall:.2f} ({min(w):.2f}-{max(w):.2f}) | {1e3 * wall / max(len(rows), 1):.1f} | {worst:.1e} | "
                     f"{said[name]} |")
        print(lines[-1], flush=True)
    return lines


CHUNK_SIZES = (5, 9, 13, 25)


def chunk_table(tmp, acc, repeats: int = 5) -> list[str]:
    """The cattail's Fig. 5 sweep in this process at ``accuracy = acc`` with each chunk size, the
    sizes taking turns (best of ``repeats``), and its rows against the first size's."""
    twists = [30.0 * k for k in range(25)]
    psis = [15.0 * k for k in range(13)]
    best, rows = {}, {}
    for rep in range(repeats):
        for size in CHUNK_SIZES:
            out = str(Path(tmp) / f"chunk{size}-{rep}.csv")
            t0 = time.perf_counter()
            run_sweep(CASES["cattail"], {"twist_deg": twists, "psi0_deg": psis}, method=METHOD, tol=1e-6, out=out,
                      accuracy=acc, chunk_lines=size)
            best[size] = min(best.get(size, float("inf")), time.perf_counter() - t0)
            with open(out) as fh:
                rows[size] = list(csv.DictReader(fh))
    lines = [f"| lines per chunk | chunks | wall, best of {repeats} [s] | ms per equilibrium | against 13 lines | "
             "largest relative difference in Mbar from 5 lines |", "|---|---|---|---|---|---|"]
    for size in CHUNK_SIZES:
        diff = max(relative_change(float(a["Mbar"]), float(b["Mbar"])) for a, b in zip(rows[size], rows[CHUNK_SIZES[0]]))
        lines.append(f"| {size} | {-(-25 // size)} | {best[size]:.2f} | {1e3 * best[size] / len(rows[size]):.1f} | "
                     f"{best[size] / best[13]:.2f} | {diff:.1e} |")
        print(lines[-1], flush=True)
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--accuracy", type=float, nargs="*", default=[1e-3])
    ap.add_argument("--n", type=int, nargs="*", default=[64, 128])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    sections = []
    with tempfile.TemporaryDirectory() as tmp, ProcessPoolExecutor(args.workers) as pool:
        # Start the workers (and their kernel compilation) outside the timings.
        list(pool.map(time.sleep, [0.0] * args.workers))
        for acc in args.accuracy:
            sections += [f"## `accuracy = {acc:g}`", "", *ACCURACY_NOTE, "", *accuracy_table(pool, tmp, acc), ""]
            sections += [f"### All five cases in one command (`accuracy = {acc:g}`)", "",
                         "The whole figure as one `dersim sweep` (the accuracy probes of every case in its",
                         "process, one pool for the chunks of every case), timed as a process from the shell, its",
                         "rows compared with the per-case runs above. Python caches a module's bytecode by default",
                         "(the first run writes it); with `PYTHONDONTWRITEBYTECODE=1` every process compiles",
                         "dersim's sources again (an editable install has no other bytecode). The two take turns.",
                         "", *one_command(tmp, acc, args.workers), ""]
            sections += ["### Chunk size", "",
                         "The cattail's sweep (325 equilibria) in this process with each number of lines per chunk",
                         "(`--chunk-lines`): a chunk's lines are one batch, one rod per line in every launch. The",
                         "default, `sweep.chunk_size`, is up to 16 lines, fewer where that gives each worker two",
                         "chunks: 13 here, and 13 for the one command above.", "", *chunk_table(tmp, acc), ""]
        for n in args.n:
            lines, total_points, total_wall = [], 0, 0.0
            for name, case in CASES.items():
                rows, wall, _ = run_case(case, pool, tmp, f"n{n}", n=n)
                bad = sum(r["converged"] != "True" for r in rows)
                checks = [(r, *true_error(case, r, n)) for r in checked_rows(rows, 0)]
                worst = max(e for _, e, _ in checks)
                seeded = "; ".join(f"{r['twist_deg']}/{r['psi0_deg']}" for r, _, s in checks if s)
                lines.append(f"| {name} | {len(rows)} | {bad} | {wall:.1f} | {1e3 * wall / len(rows):.0f} | {worst:.1e} | "
                             f"{seeded or '-'} |")
                print(f"N = {n}", lines[-1], flush=True)
                total_points += len(rows)
                total_wall += wall
            sections += [
                f"## N = {n}",
                "",
                "| case | equilibria | not converged | wall [s] | ms per equilibrium | worst true error at 4 samples | "
                "BVP seeded from the row |",
                "|---|---|---|---|---|---|---|",
                *lines,
                f"| all | {total_points} | | {total_wall:.1f} | {1e3 * total_wall / total_points:.0f} | | |",
                "",
            ]
    text = "\n".join([
        "# The Fig. 5 sweep: 1,625 equilibria",
        "",
        f"Written by `benchmarks/bench_fig5_sweep.py` on {machine()}: the five Table 2 cases, tau0 = 0..720",
        "by 30 deg, psi0 = 0..180 by 15 deg, `method=\"dr\"` (the default), chunks of the default size on "
        f"{args.workers} worker processes (chunks of up to {chunk_size(25, 1, args.workers)} twists for one case). Errors are relative, the larger of those of Mbar and D; the samples",
        "are tau0, psi0 = (0, 0), (150, 45), (360, 90), (720, 135), and the BVP is seeded from the row's state",
        "where its own load ramp fails or ends on another equilibrium (see below).",
        "",
        *sections,
    ])
    write_doc("benchmarks-fig5.md", text)
    print(text)


if __name__ == "__main__":
    main()
