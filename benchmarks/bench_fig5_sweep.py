"""The Fig. 5 sweep as a user runs it: 5 cases x 25 twists x 13 incidences = 1,625 equilibria.

Run: ``.venv/bin/python benchmarks/bench_fig5_sweep.py [--n 64] [--workers 2]``. Each case goes
through ``dersim.sweep.run_sweep`` (chunks of twists, batched, on a process pool), at N = 64,
where the discrete rod's error in Mbar and D is below 1e-3 for these cases (docs/convergence.md:
7e-4 for the upright ribbon at N = 64). Writes ``docs/benchmarks-fig5.md``.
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    twists = [30.0 * k for k in range(25)]
    psis = [15.0 * k for k in range(13)]
    rows, total_points, total_wall = [], 0, 0.0
    with tempfile.TemporaryDirectory() as tmp, ProcessPoolExecutor(args.workers) as pool:
        # Start the workers (and their kernel compilation) outside the timings.
        list(pool.map(time.sleep, [0.0] * args.workers))
        for name, case in CASES.items():
            out = str(Path(tmp) / f"{name}.csv")
            t0 = time.perf_counter()
            run_sweep(case, twists, psis, [case.cauchy], n=args.n, method="newton", tol=1e-6, out=out,
                      chunk_twists=5, executor=pool)
            wall = time.perf_counter() - t0
            with open(out) as fh:
                data = list(csv.DictReader(fh))
            bad = sum(r["converged"] != "True" for r in data)
            rows.append(f"| {name} | {len(data)} | {bad} | {wall:.1f} | {1e3 * wall / len(data):.0f} |")
            print(rows[-1], flush=True)
            total_points += len(data)
            total_wall += wall
    text = "\n".join([
        "# The Fig. 5 sweep: 1,625 equilibria",
        "",
        f"Written by `benchmarks/bench_fig5_sweep.py` on {machine()}: the five Table 2 cases, tau0 = 0..720",
        f"by 30 deg, psi0 = 0..180 by 15 deg, N = {args.n} (Mbar and D within 1e-3 of the continuum),",
        f"`method=\"newton\"`, chunks of 5 twists on {args.workers} worker processes.",
        "",
        "| case | equilibria | not converged | wall [s] | ms per equilibrium |",
        "|---|---|---|---|---|",
        *rows,
        f"| all | {total_points} | | {total_wall:.1f} | {1e3 * total_wall / total_points:.0f} |",
        "",
    ])
    write_doc("benchmarks-fig5.md", text)
    print(text)


if __name__ == "__main__":
    main()
