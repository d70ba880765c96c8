"""Kernels on a device: a batch of 10,000 rods at N = 100 and one rod at N = 100,000.

Run: ``.venv/bin/python benchmarks/bench_device.py [--device cuda:0] [--quick]`` (the CPU by
default; on a machine with a CUDA device, run it once with each). Prints a table of whole solves
without and with the stability check (the relaxation and the check are the launches that take the
time), and with ``--write`` puts it in docs/benchmarks-device.md, beside the tables of the other
devices already there (a device's table replaces its own).

What the kernels' layout means on a GPU: each rod is one thread, which walks its N vertices
root to tip and tip to root (the sweeps of ``rod.forces``) and runs its own FIRE steps. A batch of
thousands of rods fills a GPU's threads; one rod uses one thread of it, so a single long rod is
expected to be slower on a GPU than on a CPU core (the recursions along the rod are sequential as
written: the frames are a product of rotations, the moments a suffix sum; both are scans, which a
parallel prefix could spread over threads, not done here). Each table below is of the device it
names; a device with no table here was not measured.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from dersim.options import SceneOptions  # noqa: E402
from dersim.solvers import solve, solve_batch  # noqa: E402


def _time(f, repeat=3):
    f()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--quick", action="store_true", help="1,000 rods and N = 10,000")
    ap.add_argument("--write", action="store_true", help="write docs/benchmarks-device.md")
    args = ap.parse_args(argv)
    rods, long_n = (1000, 10_000) if args.quick else (10_000, 100_000)
    base = SceneOptions()
    scenes = [base.with_(twist_deg=float(t), psi0_deg=float(p)).scene()
              for t, p in zip(np.resize(np.arange(0, 721, 30), rods), np.resize(np.arange(0, 181, 15), rods))]
    rows = []
    for check in (False, True):
        sec, res = _time(lambda: solve_batch(scenes, 100, device=args.device, check_stability=check), repeat=1)
        ok = sum(r.converged for r in res)
        rows.append((f"batch of {rods} rods, N = 100", "with stability" if check else "no stability check", sec,
                     1e3 * sec / rods, f"{ok}/{rods} converged"))
    for check in (False, True):
        sec, r = _time(lambda: solve(base.scene(), long_n, device=args.device, check_stability=check), repeat=1)
        rows.append((f"one rod, N = {long_n}", "with stability" if check else "no stability check", sec, 1e3 * sec,
                     f"converged: {r.converged}"))
    dev = wp.get_device(args.device)
    lines = [f"device {dev} ({dev.name}), {platform.machine()}, Python {platform.python_version()}, "
             f"warp {wp.__version__}", "",
             "| whole solve | check | wall, after an untimed one [s] | per rod [ms] | result |", "|---|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c:.3f} | {d:.2f} | {e} |" for a, b, c, d, e in rows]
    text = "\n".join(lines)
    print(text)
    if args.write:
        from _docs import DOCS, write_doc

        page = DOCS / "benchmarks-device.md"
        others = _tables(page.read_text()) if page.exists() else {}
        others[str(dev)] = text
        write_doc("benchmarks-device.md", "# Kernels on a device\n\nWritten by `benchmarks/bench_device.py`.\n\n"
                  + (__doc__.split("\n\n", 2)[2]) + "\n\n" + "\n\n".join(others[k] for k in sorted(others)) + "\n")


def _tables(page: str) -> dict:
    """The tables of a written page by device (each from its ``device ...`` line to the next)."""
    out, cur = {}, None
    for line in page.splitlines():
        if line.startswith("device "):
            cur = line.split()[1]
            out[cur] = []
        if cur is not None:
            out[cur].append(line)
    return {k: "\n".join(v).strip() for k, v in out.items()}


if __name__ == "__main__":
    main()
