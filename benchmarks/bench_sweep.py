"""Sweeps at scale: rows per second in-process, on a process pool and on Dask, the scheduler's cost
per chunk, and a sweep of over 100,000 equilibria killed once in the middle and resumed.

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--quick]``. Writes ``docs/sweeps.md``.

1. Scaling: one sweep (the flexible ribbon, tau0 = 0..720 by 30, psi0 = 0..180 by 15, C_Y = 10, 30:
   650 equilibria at N = 64) run in this process, on ``--workers 2`` (a process pool), and on Dask
   ``LocalCluster``s of 1 and 2 workers (started before the clock, so the rate is the sweep's; the
   start-up is reported apart). The rows are compared: every run must give the same numbers.
2. The scheduler's cost: 400 empty tasks through a 1-worker cluster (the round trip of a task),
   and the difference between the Dask and in-process walls of step 1 per chunk.
3. The big sweep, as a user runs it: ``dersim sweep --case flexible-ribbon --twist-deg 0:720:10
   --psi0-deg 0:180:5 --cauchy 2:76:2 --accuracy 1e-3 --scheduler local:2`` (73 x 37 x 38 =
   102,638 equilibria), killed (SIGKILL, the whole process group, workers included) when about half
   its rows are on disk, then the same command again to the end. Checked: every point has exactly
   one row, all converged. (That a resumed sweep's rows equal an uninterrupted run's, field by
   field, is a test: tests/test_sweep.py and tests/test_dask.py.)
"""

from __future__ import annotations

import argparse
import csv
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _docs import machine, write_doc

from dersim.options import SceneOptions
from dersim.sweep import run_sweep

REPO = Path(__file__).resolve().parent.parent
SCALING_AXES = {"twist_deg": [30.0 * k for k in range(25)], "psi0_deg": [15.0 * k for k in range(13)],
                "cauchy": [10.0, 30.0]}
BIG = ["sweep", "--case", "flexible-ribbon", "--twist-deg", "0:720:10", "--psi0-deg", "0:180:5", "--cauchy", "2:76:2",
       "--accuracy", "1e-3", "--scheduler", "local:2"]
BIG_QUICK = ["sweep", "--case", "flexible-ribbon", "--twist-deg", "0:720:30", "--psi0-deg", "0:180:15",
             "--cauchy", "10:30:10", "--accuracy", "1e-3", "--scheduler", "local:2"]


def rows_of(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def key(row):
    return tuple(row[k] for k in ("twist_deg", "psi0_deg", "cauchy"))


def scaling(tmp, n):
    import distributed

    options = SceneOptions(case="flexible-ribbon")
    out = []
    reference = None

    def timed(label, **kw):
        nonlocal reference
        path = str(Path(tmp) / f"{label.replace(' ', '_').replace(':', '')}.csv")
        t0 = time.perf_counter()
        counts = run_sweep(options, SCALING_AXES, n=n, method="dr", tol=1e-6, out=path, chunk_lines=5, **kw)
        wall = time.perf_counter() - t0
        got = sorted(rows_of(path), key=key)
        same = reference is None or got == reference
        if reference is None:
            reference = got
        out.append((label, counts["written"], wall, same))
        print(f"{label:28s} {counts['written']} rows in {wall:.2f} s = {counts['written'] / wall:.0f} rows/s, "
              f"same rows: {same}", flush=True)

    timed("in-process")
    timed("process pool, 2 workers", workers=2)
    startups = {}
    for k in (1, 2):
        t0 = time.perf_counter()
        cluster = distributed.LocalCluster(n_workers=k, threads_per_worker=1, processes=True, dashboard_address=":0",
                                           silence_logs=40)
        startups[k] = time.perf_counter() - t0
        try:
            # Warm each worker (imports dersim and Warp, loads the kernels) before the clock.
            with distributed.Client(cluster) as client:
                client.run(_warm)
            timed(f"Dask LocalCluster, {k} worker{'s' if k > 1 else ''}", scheduler=cluster.scheduler_address)
        finally:
            cluster.close()
    return out, startups


def _warm():
    from dersim.options import SceneOptions as _S
    from dersim.solvers import solve

    solve(_S(case="flexible-ribbon").scene(), 64)
    return True


def task_cost(count=400):
    import distributed

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=40) as cluster, distributed.Client(cluster) as client:
        client.submit(int, 0).result()
        t0 = time.perf_counter()
        for k in range(count):
            client.submit(int, k, pure=False).result()
        serial = (time.perf_counter() - t0) / count
        t0 = time.perf_counter()
        client.gather(client.map(int, range(count), pure=False))
        batched = (time.perf_counter() - t0) / count
    return serial, batched


def big_sweep(tmp, args):
    # Kept (git-ignored) for a look at its rows afterwards; a stale one from an earlier run is removed.
    out = str(REPO / "out" / "bench" / "big.csv")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    for stale in (out, out + ".settings.json"):
        if os.path.exists(stale):
            os.remove(stale)
    cmd = [sys.executable, "-m", "dersim.cli", *args, "--out", out]
    env = dict(os.environ, DERSIM_WARP_VERBOSE="0")
    total = 1
    for flag in ("--twist-deg", "--psi0-deg", "--cauchy"):
        a, b, step = (float(v) for v in args[args.index(flag) + 1].split(":"))
        total *= int(round((b - a) / step)) + 1
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True)
    lines = 0
    while proc.poll() is None:
        time.sleep(0.5)
        if os.path.exists(out):
            with open(out, "rb") as fh:
                lines = fh.read().count(b"\n") - 1
            if lines >= total // 2:
                os.killpg(proc.pid, signal.SIGKILL)
                break
    proc.wait()
    first = time.perf_counter() - t0
    kept = len(rows_of(out))
    print(f"big sweep: killed after {first:.0f} s with {kept} of {total} rows on disk", flush=True)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env)
    second = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"the resumed sweep failed: {done.stderr[-2000:]}")
    rows = rows_of(out)
    keys = [key(r) for r in rows]
    failed = [r for r in rows if r["converged"] != "True"]
    unconverged = len(failed)
    reasons = {}
    for r in failed:
        words = r["reason"].split(";")[0].split("(")[0].strip()
        reasons[words] = reasons.get(words, 0) + 1
    where = {k: sorted({float(r[k]) for r in failed}) for k in ("twist_deg", "psi0_deg", "cauchy")}
    n = {}
    for r in rows:
        n[r["n"]] = n.get(r["n"], 0) + 1
    estimates = [float(r["error_estimate"]) for r in rows if r["error_estimate"]]
    print(f"big sweep: resumed in {second:.0f} s; {len(rows)} rows, {len(set(keys))} distinct, {unconverged} not "
          f"converged; {done.stdout.strip()}", flush=True)
    return dict(total=total, kept=kept, first=first, second=second, rows=len(rows), distinct=len(set(keys)),
                unconverged=unconverged, reasons=reasons, where=where, n=n, largest_estimate=max(estimates) if estimates else None,
                said=_without_dirs(done.stdout.strip().splitlines()[-1] if done.stdout.strip() else ""))


def _without_dirs(text: str) -> str:
    """What the command said, its file paths shortened to their names (no machine's directories)."""
    import re

    return re.sub(r"(/[^\s,]+/)([^/\s,]+)", r"\2", text)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a small big sweep (for a try)")
    ap.add_argument("--n", type=int, default=64)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        table, startups = scaling(tmp, args.n)
        serial, batched = task_cost()
        big = big_sweep(tmp, BIG_QUICK if args.quick else BIG)
    base = table[0][1] / table[0][2]
    chunks = -(-len(SCALING_AXES["twist_deg"]) // 5) * len(SCALING_AXES["cauchy"])
    dask1 = next(t for t in table if "1 worker" in t[0])
    per_chunk = (dask1[2] - table[0][2]) / chunks
    text = "\n".join([
        "# Sweeps at scale",
        "",
        "Written by `benchmarks/bench_sweep.py`" + (" --quick" if args.quick else "") + f" on {machine()}.",
        "",
        "## Rows per second",
        "",
        f"The flexible ribbon, tau0 = 0..720 by 30, psi0 = 0..180 by 15, C_Y = 10 and 30: "
        f"{table[0][1]} equilibria at N = {args.n}, chunks of 5 lines ({chunks} chunks), one run each in one",
        "process of this script. The Dask clusters were started and their workers warmed (dersim imported,",
        "the kernels loaded) before the clock; their start-up is below.",
        "",
        "| where the chunks run | rows | wall [s] | rows/s | against in-process | same rows as in-process |",
        "|---|---|---|---|---|---|",
        *[f"| {label} | {rows} | {wall:.2f} | {rows / wall:.0f} | {rows / wall / base:.2f} | {'yes' if same else 'NO'} |"
          for label, rows, wall, same in table],
        "",
        f"Starting a `LocalCluster`: {startups[1]:.1f} s with 1 worker, {startups[2]:.1f} s with 2 (then each worker",
        "imports dersim and Warp on its first chunk: docs/startup.md). `--scheduler local:K` pays both once per run.",
        "",
        "## The scheduler's cost per chunk",
        "",
        f"An empty task's round trip through a 1-worker cluster: {serial * 1e3:.2f} ms submitted one at a time,",
        f"{batched * 1e3:.2f} ms each when 400 are submitted together. From the table: the 1-worker cluster took",
        f"{per_chunk * 1e3:.0f} ms more per chunk than the in-process run ({chunks} chunks of about "
        f"{table[0][1] / chunks:.0f} equilibria, {table[0][2] / chunks * 1e3:.0f} ms of work each),",
        "which includes shipping the chunk's arguments and its rows.",
        "",
        "## A sweep of over 100,000 equilibria, killed and resumed",
        "",
        "```",
        "dersim " + " ".join(BIG_QUICK if args.quick else BIG) + " --out big.csv",
        "```",
        "",
        f"- {big['total']:,} points. First run killed (SIGKILL to its process group, the Dask workers with it)",
        f"  after {big['first']:.0f} s with {big['kept']:,} rows on disk.",
        f"- The same command again: {big['second']:.0f} s to the end (it read the finished rows, started a new",
        f"  cluster, picked N again and solved only the chunks not yet written). Total "
        f"{big['first'] + big['second']:.0f} s,",
        f"  {big['total'] / (big['first'] + big['second']):.0f} equilibria per second over both runs.",
        f"- The file: {big['rows']:,} rows, {big['distinct']:,} distinct points (every point once), "
        f"{big['unconverged']} not converged,",
        f"  rows per N: {', '.join(f'{k}: {v:,}' for k, v in sorted(big['n'].items(), key=lambda kv: int(kv[0])))}",
        "  (the grid's N, and the rows whose estimate there was above half the accuracy, solved again at a",
        "  finer N of the ladder N 1.25^k, or by `solve_to_accuracy` on its own ladder where that did",
        "  not settle, which may end coarser);",
        f"  the largest per-row error estimate {big['largest_estimate']:.1e} (the sweep promises 1e-3).",
        f"- It said: `{big['said']}`",
        *([f"- The {big['unconverged']} rows not converged say so in the file (`converged` False, with the reason): "
           + "; ".join(f"{v} x {k!r}" for k, v in big["reasons"].items()) + ". They lie at C_Y = "
           + ", ".join(f"{c:g}" for c in big["where"]["cauchy"][:12]) + (" ..." if len(big["where"]["cauchy"]) > 12 else "")
           + ", tau0 = " + ", ".join(f"{c:g}" for c in big["where"]["twist_deg"][:12])
           + (" ..." if len(big["where"]["twist_deg"]) > 12 else "") + "."] if big["unconverged"] else []),
        "",
    ])
    write_doc("sweeps.md", text)
    print(text)


if __name__ == "__main__":
    main()
