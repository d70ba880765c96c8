"""Speed against accuracy: time to solution against error, the accuracy knob, warm starts, batching.

Run: ``.venv/bin/python benchmarks/bench_speed.py [--quick]``. All in one run, on one machine:

1. For each case, the discrete rod (the relaxation, and Newton for comparison) at N = 12 ... 800
   and three tolerances: wall time and relative error in Mbar and D against a converged BVP
   solution, and the BVP's own time. The cheapest setting per error level is the Pareto front.
2. ``solve_to_accuracy(default scene, 1e-4)`` with each method, against the BVP of the same scene.
3. Steps per equilibrium along a psi0 sweep, with and without warm starts.
4. The cost per equilibrium against N and its fitted exponent.
5. (The Fig. 5 sweep is ``bench_fig5_sweep.py``'s.)

Batching is measured in ``benchmarks/bench_relaxation.py`` (docs/solvers.md).

Writes ``docs/benchmarks.md`` (and ``docs/pareto.png`` when matplotlib is installed).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from _docs import DOCS, machine, write_doc

from dersim.cases import get_case
from dersim.loads import AeroLaw, LoadAero, LoadBody
from dersim.params import RodParams
from dersim.scene import Scene
from dersim.solvers import solve, solve_to_accuracy
from dersim.solvers.accuracy import BVP_VERDICT_N
from dersim.solvers.bvp import solve_bvp


def cases():
    up = lambda tw: Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=tw), 0.0,  # noqa: E731
                          (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon())))
    eel = get_case("eelgrass")
    c3 = get_case("C3")
    return {
        "upright ribbon 0": up(0.0), "upright ribbon 360": up(360.0), "upright ribbon 720": up(720.0),
        "eelgrass": Scene(eel.rod(), 0.0, (LoadBody.weight(eel.W), LoadAero(eel.cauchy, AeroLaw.ribbon()))),
        "C3 cantilever": Scene(c3.rod(), 0.0, (LoadBody((-c3.W, 0.0, 0.0)),)),
    }


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def rel(a, b):
    return abs(a - b) / abs(b) if b else abs(a - b)


def trade_table(quick):
    ns = (12, 24, 48, 96) if quick else (12, 24, 48, 96, 192, 400, 800)
    tols = (1e-4, 1e-8) if quick else (1e-4, 1e-6, 1e-8)
    rows, points, bvp_rows = [], [], []
    for name, scene in cases().items():
        ref, t_bvp = timed(lambda: solve_bvp(scene, tol=1e-9))
        bvp_rows.append(f"| {name} | {t_bvp:.2f} | {ref.n} | {'yes' if ref.converged else 'no'} |")
        for n in ns:
            for method in ("dr", "newton"):
                if method == "newton" and n > 192:
                    continue  # the table's N above 192 are the relaxation's; Newton's cost against N is bench_newton's
                for tol in tols:
                    if n < 2 * abs(scene.rod.twist_deg) / 45.0:
                        continue
                    r, t = timed(lambda: solve(scene, n, method=method, tol=tol, check_stability=False))
                    err = max(rel(r.root_bending_moment, ref.root_bending_moment), rel(r.drag, ref.drag))
                    rows.append(f"| {name} | {method} | {n} | {tol:g} | {1e3 * t:.1f} | {r.iterations} | "
                                f"{'yes' if r.converged else 'no'} | {err:.1e} |")
                    points.append((name, method, n, tol, t, err))
                    print(rows[-1], flush=True)
    return rows, points, bvp_rows


def pareto(points):
    """Per error decade, the cheapest setting that reached it, per case."""
    out = []
    for name in dict.fromkeys(p[0] for p in points):
        mine = [p for p in points if p[0] == name]
        for target in (1e-2, 1e-3, 1e-4, 1e-5):
            ok = [p for p in mine if p[5] <= target]
            if ok:
                best = min(ok, key=lambda p: p[4])
                out.append(f"| {name} | {target:g} | {best[1]} | {best[2]} | {best[3]:g} | {1e3 * best[4]:.1f} | {best[5]:.1e} |")
            else:
                out.append(f"| {name} | {target:g} | not reached | | | | |")
    return out


def knob_vs_bvp():
    scene = cases()["upright ribbon 360"]
    ref, t_bvp = timed(lambda: solve_bvp(scene, tol=1e-9))
    out = []
    times = {}
    for method in ("dr", "newton", "bvp"):
        r, t = timed(lambda: solve_to_accuracy(scene, 1e-4, method=method))
        times[method] = t
        err = max(rel(r.root_bending_moment, ref.root_bending_moment), rel(r.drag, ref.drag))
        where = f"N = {r.n}" if method != "bvp" else f"{r.n} mesh nodes"
        out.append(f"| solve_to_accuracy(1e-4), {method} | {1e3 * t:.1f} | {where} ({'; '.join(r.notes)}) | "
                   f"estimate {r.error_estimate:.1e}, true {err:.1e} |")
    out.append(f"| BVP alone, solve_bvp tol 1e-9 | {1e3 * t_bvp:.1f} | {ref.n} mesh nodes | the reference |")
    out.append(f"| ratio BVP alone / knob with dr | {t_bvp / times['dr']:.1f} | | |")
    return out


def warm_vs_cold(n=48):
    rows = []
    for case in ("weightless-rod", "flexible-ribbon"):
        c = get_case(case)
        psis = np.arange(0.0, 181.0, 15.0)
        scenes = [c.scene(twist_deg=180.0, psi0_deg=p) for p in psis]
        for method in ("dr", "newton"):
            cold, t_cold = timed(lambda: [solve(sc, n, method=method, check_stability=False) for sc in scenes])

            def warm_run():
                out = [solve(scenes[0], n, method=method, check_stability=False)]
                for k in range(1, len(scenes)):
                    out.append(solve(scenes[k], n, method=method, initial=out[-1], check_stability=False))
                return out

            warm, t_warm = timed(warm_run)
            steps = lambda rs: np.mean([r.iterations for r in rs[1:]])  # noqa: E731  (the first is cold in both)
            rows.append(f"| {case}, tau0 = 180, psi0 0..180 by 15, N = {n} | {method} | {steps(cold):.1f} | "
                        f"{steps(warm):.1f} | {1e3 * t_cold:.1f} | {1e3 * t_warm:.1f} | {t_cold / t_warm:.2f} |")
            print(rows[-1], flush=True)
    return rows


def cost_exponent(points):
    rows = []
    ns_all = []
    for name in dict.fromkeys(p[0] for p in points):
        pts = [(p[2], p[4]) for p in points if p[0] == name and p[1] == "dr" and p[3] == 1e-8]
        ns, ts = np.array([p[0] for p in pts], float), np.array([p[1] for p in pts])
        ns_all = ns_all or [int(v) for v in ns]
        big = ns >= 48
        slope = np.polyfit(np.log(ns[big]), np.log(ts[big]), 1)[0] if big.sum() >= 2 else float("nan")
        cells = {int(n_): f"{1e3 * t:.1f}" for n_, t in zip(ns, ts)}
        rows.append(f"| {name} | " + " | ".join(cells.get(n_, "-") for n_ in ns_all) + f" | {slope:.2f} |")
    return rows, ns_all


def plot(points):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed (pip install -e '.[plot]'): no Pareto plot", file=sys.stderr)
        return False
    fig, ax = plt.subplots(figsize=(7, 5))
    for name in dict.fromkeys(p[0] for p in points):
        mine = sorted((p for p in points if p[0] == name and p[1] == "dr"), key=lambda p: p[4])
        ax.loglog([p[4] for p in mine], [max(p[5], 1e-12) for p in mine], "o", ms=3, label=name)
    ax.set_xlabel("wall time per equilibrium [s]")
    ax.set_ylabel("relative error in Mbar, D (max) against the BVP")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    tmp = DOCS / "pareto.tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, DOCS / "pareto.png")
    return True


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    for method in ("dr", "newton"):
        solve(cases()["C3 cantilever"], 12, method=method)  # compile outside the timings
    rows, points, bvp_rows = trade_table(args.quick)
    knob = knob_vs_bvp()
    warm = warm_vs_cold()
    cost, ns = cost_exponent(points)
    has_plot = plot(points)
    text = "\n".join([
        "# Speed against accuracy",
        "",
        f"Written by `benchmarks/bench_speed.py`{' --quick' if args.quick else ''} on {machine()}, in one run.",
        "Times are wall milliseconds per equilibrium (a whole `solve` from the straight rod, without the",
        "stability check) where a table does not say otherwise; errors are relative to a BVP solved at tol",
        "1e-9, the larger of the errors in Mbar and D.",
        "",
        "## The accuracy knob against the BVP (default scene: upright ribbon, tau0 = 360 deg)",
        "",
        "Each knob row times the whole call: every resolution tried, the finer ones warm-started from the",
        "coarser, each with its stability check; the BVP's, both of its collocation solves and the",
        f"stability verdict of the discrete rod at N = {BVP_VERDICT_N} (`solve.bvp_stability`; the default scene resolves its twist there).",
        "",
        "| solver | wall [ms] | resolution | error |",
        "|---|---|---|---|",
        *knob,
        "",
        "The Fig. 5 sweep (1,625 equilibria) at `accuracy = 1e-3` and at fixed N is measured by",
        "`benchmarks/bench_fig5_sweep.py` (docs/benchmarks-fig5.md).",
        "",
        "## Cheapest setting per error level (Pareto front)",
        "",
        "| case | error <= | method | N | tol | wall [ms] | error |",
        "|---|---|---|---|---|---|---|",
        *pareto(points),
        "",
        "![error against time](pareto.png)" if has_plot else "(no plot: matplotlib not installed)",
        "",
        "## Warm starts along a psi0 sweep",
        "",
        "Steps per equilibrium after the first (relaxation steps for `dr`; for `newton`, its Newton-Krylov",
        "steps plus, from the straight rod, the relaxation steps to a residual of 1e-2 that start it), and the",
        "wall time of the whole sweep of 13 equilibria. A cold solve starts from the straight rod; a warm one",
        "from the neighbour's strains (the same strains are the neighbour turned onto the new clamp).",
        "",
        "| sweep | method | steps cold | warm | wall cold, 13 equilibria [ms] | warm, 13 equilibria [ms] | speed-up |",
        "|---|---|---|---|---|---|---|",
        *warm,
        "",
        "## Cost against N (the relaxation, tol 1e-8; wall ms per equilibrium)",
        "",
        "| case | " + " | ".join(f"N = {n}" for n in ns) + " | exponent (N >= 48) |",
        "|---|" + "---|" * len(ns) + "---|",
        *cost,
        "",
        "## All runs",
        "",
        "| case | method | N | tol | wall [ms] | iterations | converged | error |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "BVP references:",
        "",
        "| case | wall [s] | mesh nodes | converged |",
        "|---|---|---|---|",
        *bvp_rows,
        "",
    ])
    write_doc("benchmarks.md", text)
    print(text)


if __name__ == "__main__":
    main()
