"""The Fig. 5 sweep as a user runs it: 5 cases x 25 twists x 13 incidences = 1,625 equilibria.

Run: ``.venv/bin/python benchmarks/bench_fig5_sweep.py [--n 128] [--workers 2]``. Each case goes
through ``dersim.sweep.run_sweep`` (chunks of twists, batched, on a process pool). The error of
the sweep's N is measured, not assumed: at four sample points per case the sweep's rows are
compared with the BVP, and the table reports the worst relative error in Mbar and D. Writes
``docs/benchmarks-fig5.md``.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from _docs import machine, write_doc

from dersim.params import CASES
from dersim.sweep import run_sweep


SAMPLES = [(0.0, 0.0), (150.0, 45.0), (360.0, 90.0), (720.0, 135.0)]


def worst_error(case, rows) -> float:
    """Largest relative error in Mbar or D of the sweep's rows at SAMPLES, against the BVP."""
    from dersim.bvp import solve_bvp
    from dersim.sweep import SweepPoint, scene_for

    worst = 0.0
    for tw, psi in SAMPLES:
        row = next(r for r in rows if float(r["twist_deg"]) == tw and float(r["psi0_deg"]) == psi)
        ref = solve_bvp(scene_for(case, SweepPoint(case.name, tw, psi, case.cauchy)), tol=1e-8)
        if not ref.converged:
            return float("nan")
        worst = max(worst, abs(float(row["Mbar"]) / ref.root_bending_moment - 1),
                    abs(float(row["D"]) / ref.drag - 1) if ref.drag else 0.0)
    return worst


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[64, 128])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    twists = [30.0 * k for k in range(25)]
    psis = [15.0 * k for k in range(13)]
    sections = []
    with tempfile.TemporaryDirectory() as tmp, ProcessPoolExecutor(args.workers) as pool:
        # Start the workers (and their kernel compilation) outside the timings.
        list(pool.map(time.sleep, [0.0] * args.workers))
        for n in args.n:
            rows, total_points, total_wall = [], 0, 0.0
            for name, case in CASES.items():
                out = str(Path(tmp) / f"{name}-{n}.csv")
                t0 = time.perf_counter()
                run_sweep(case, twists, psis, [case.cauchy], n=n, method="newton", tol=1e-6, out=out,
                          chunk_twists=5, executor=pool)
                wall = time.perf_counter() - t0  # the sweep alone; the BVP checks below are not timed
                with open(out) as fh:
                    data = list(csv.DictReader(fh))
                bad = sum(r["converged"] != "True" for r in data)
                err = worst_error(case, data)
                rows.append(f"| {name} | {len(data)} | {bad} | {wall:.1f} | {1e3 * wall / len(data):.0f} | {err:.1e} |")
                print(f"N = {n}", rows[-1], flush=True)
                total_points += len(data)
                total_wall += wall
            sections += [
                f"## N = {n}",
                "",
                "| case | equilibria | not converged | wall [s] | ms per equilibrium | worst error at 4 samples |",
                "|---|---|---|---|---|---|",
                *rows,
                f"| all | {total_points} | | {total_wall:.1f} | {1e3 * total_wall / total_points:.0f} | |",
                "",
            ]
    text = "\n".join([
        "# The Fig. 5 sweep: 1,625 equilibria",
        "",
        f"Written by `benchmarks/bench_fig5_sweep.py` on {machine()}: the five Table 2 cases, tau0 = 0..720",
        "by 30 deg, psi0 = 0..180 by 15 deg, `method=\"newton\"`, chunks of 5 twists on "
        f"{args.workers} worker processes. The last column compares the sweep's rows at tau0, psi0 = (0, 0),",
        "(150, 45), (360, 90), (720, 135) with the BVP (relative error, the larger of Mbar and D).",
        "",
        *sections,
    ])
    write_doc("benchmarks-fig5.md", text)
    print(text)


if __name__ == "__main__":
    main()
