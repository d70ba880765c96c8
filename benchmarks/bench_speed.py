"""Speed against accuracy: time to solution against error, the accuracy knob, warm starts, batching.

Run: ``.venv/bin/python benchmarks/bench_speed.py [--quick]``. All in one run, on one machine:

1. For each case, the discrete rod (Newton, and FIRE at small N) at N = 12 ... 400 and three
   tolerances: wall time and relative error in Mbar and D against a converged BVP solution,
   and the BVP's own time. The cheapest setting per error level is the Pareto front.
2. ``solve_to_accuracy(default scene, 1e-4)`` against the BVP of the same scene, side by side.
3. Newton steps per equilibrium along a psi0 sweep, with and without warm starts.
4. FIRE: 16 rods relaxed in one batched launch against one at a time (ratio of wall times).
5. The cost per equilibrium against N and its fitted exponent.

Writes ``docs/benchmarks.md`` (and ``docs/pareto.png`` when matplotlib is installed).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from _docs import DOCS, machine, write_doc

from dersim.bvp import solve_bvp
from dersim.loads import AeroLaw, LoadAero, LoadBody
from dersim.params import RodParams, Scene, get_case
from dersim.relax import RelaxOptions, relax_batch
from dersim.solve import solve, solve_batch, solve_to_accuracy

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
    ns = (12, 24, 48, 96) if quick else (12, 24, 48, 96, 192, 400)
    tols = (1e-4, 1e-8) if quick else (1e-4, 1e-6, 1e-8)
    rows, points, bvp_rows = [], [], []
    for name, scene in cases().items():
        ref, t_bvp = timed(lambda: solve_bvp(scene, tol=1e-9))
        bvp_rows.append(f"| {name} | {t_bvp:.2f} | {ref.n} | {'yes' if ref.converged else 'no'} |")
        for n in ns:
            for tol in tols:
                r, t = timed(lambda: solve(scene, n, method="newton", tol=tol, check_stability=False))
                err = max(rel(r.root_bending_moment, ref.root_bending_moment), rel(r.drag, ref.drag))
                rows.append(f"| {name} | newton | {n} | {tol:g} | {t:.3f} | {r.iterations} | "
                            f"{'yes' if r.converged else 'no'} | {err:.1e} |")
                points.append((name, "newton", n, tol, t, err))
                print(rows[-1], flush=True)
        for n in (12, 24):
            r, t = timed(lambda: solve(scene, n, method="dr", tol=1e-6, check_stability=False))
            err = max(rel(r.root_bending_moment, ref.root_bending_moment), rel(r.drag, ref.drag))
            rows.append(f"| {name} | dr | {n} | 1e-06 | {t:.3f} | {r.iterations} | {'yes' if r.converged else 'no'} | {err:.1e} |")
            points.append((name, "dr", n, 1e-6, t, err))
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
                out.append(f"| {name} | {target:g} | {best[1]} | {best[2]} | {best[3]:g} | {best[4]:.3f} | {best[5]:.1e} |")
            else:
                out.append(f"| {name} | {target:g} | not reached | | | | |")
    return out


def knob_vs_bvp():
    scene = cases()["upright ribbon 360"]
    ref, t_bvp = timed(lambda: solve_bvp(scene, tol=1e-8))
    r, t = timed(lambda: solve_to_accuracy(scene, 1e-4))
    err = rel(r.root_bending_moment, ref.root_bending_moment)
    return [f"| solve_to_accuracy(1e-4), newton | {t:.3f} | N = {r.n} (tried {r.extra.get('resolutions')}) | "
            f"estimate {r.extra.get('error_estimate', float('nan')):.1e}, true {err:.1e} |",
            f"| BVP, solve_bvp tol 1e-8 | {t_bvp:.3f} | {ref.n} mesh nodes | reference |",
            f"| ratio BVP / knob | {t_bvp / t:.2f} | | |"]


def warm_vs_cold(n=24):
    from dersim.rod import rotate_state

    rows = []
    for case in ("weightless-rod", "flexible-ribbon"):
        c = get_case(case)
        psis = np.arange(0.0, 181.0, 15.0)
        scenes = [Scene(c.rod(twist_deg=180.0), p, ((LoadBody.weight(c.W),) if c.W else ()) +
                        (LoadAero(c.cauchy, AeroLaw.for_section(c.section)),)) for p in psis]
        cold, t_cold = timed(lambda: [solve(sc, n, method="newton", check_stability=False) for sc in scenes])

        def warm_run():
            out = [solve(scenes[0], n, method="newton", check_stability=False)]
            for k in range(1, len(scenes)):
                init = rotate_state(out[-1].extra["dr_state"], psis[k] - psis[k - 1])
                out.append(solve_batch([scenes[k]], n, method="newton", initial=[init], check_stability=False)[0])
            return out

        warm, t_warm = timed(warm_run)
        steps = lambda rs, key: np.mean([r.extra.get(key, 0) for r in rs[1:]])  # noqa: E731  (the first is cold in both)
        rows.append(f"| {case}, tau0 = 180, psi0 0..180 by 15, N = {n} | {steps(cold, 'newton_steps'):.1f} + "
                    f"{steps(cold, 'fire_steps'):.0f} | {steps(warm, 'newton_steps'):.1f} + {steps(warm, 'fire_steps'):.0f} | "
                    f"{t_cold:.2f} | {t_warm:.2f} | {t_cold / t_warm:.2f} |")
        print(rows[-1], flush=True)
    return rows


def batching(n=24, count=16):
    c = get_case("weightless-rod")
    scenes = [Scene(c.rod(twist_deg=tw), 0.0, (LoadAero(30.0, AeroLaw.circular()),))
              for tw in np.linspace(0.0, 720.0, count)]
    opts = RelaxOptions(tol=1e-6)
    relax_batch(scenes[:1], n, options=opts)  # compile
    one, t_one = timed(lambda: [relax_batch([sc], n, options=opts)[0] for sc in scenes])
    many, t_many = timed(lambda: relax_batch(scenes, n, options=opts))
    same = max(abs(a.root_bending_moment - b.root_bending_moment) for a, b in zip(one, many))
    newton_one, tn_one = timed(lambda: [solve(sc, n, method="newton", check_stability=False) for sc in scenes])
    newton_many, tn_many = timed(lambda: solve_batch(scenes, n, method="newton", check_stability=False))
    return [f"| FIRE, {count} rods (weightless rod, tau0 0..720), N = {n} | {t_one:.2f} | {t_many:.2f} | "
            f"{t_one / t_many:.2f} | {same:.1e} |",
            f"| Newton, same rods | {tn_one:.2f} | {tn_many:.2f} | {tn_one / tn_many:.2f} | "
            f"{max(abs(a.root_bending_moment - b.root_bending_moment) for a, b in zip(newton_one, newton_many)):.1e} |"]


def cost_exponent(points):
    rows = []
    for name in dict.fromkeys(p[0] for p in points):
        pts = [(p[2], p[4]) for p in points if p[0] == name and p[1] == "newton" and p[3] == 1e-8]
        ns, ts = np.array([p[0] for p in pts], float), np.array([p[1] for p in pts])
        big = ns >= 48
        slope = np.polyfit(np.log(ns[big]), np.log(ts[big]), 1)[0] if big.sum() >= 2 else float("nan")
        rows.append(f"| {name} | " + " | ".join(f"{t:.3f}" for t in ts) + f" | {slope:.2f} |")
    return rows, [int(p[2]) for p in points if p[0] == next(iter(cases())) and p[1] == "newton" and p[3] == 1e-8]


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
        mine = sorted((p for p in points if p[0] == name and p[1] == "newton"), key=lambda p: p[4])
        ax.loglog([p[4] for p in mine], [max(p[5], 1e-12) for p in mine], "o", ms=3, label=name)
    ax.set_xlabel("wall time per equilibrium [s]")
    ax.set_ylabel("relative error in Mbar, D (max) against the BVP")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    tmp = DOCS / "pareto.tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, DOCS / "pareto.png")
    return True


def fig5_sweep(accuracy):
    """The Fig. 5 sweep table of ``bench_fig5_sweep`` at ``accuracy``, on both cores."""
    import tempfile
    from concurrent.futures import ProcessPoolExecutor

    from bench_fig5_sweep import accuracy_table

    with tempfile.TemporaryDirectory() as tmp, ProcessPoolExecutor(2) as pool:
        list(pool.map(time.sleep, [0.0] * 2))  # start the workers outside the timings
        return accuracy_table(pool, tmp, accuracy)


def fig5_note():
    from bench_fig5_sweep import ACCURACY_NOTE

    return ACCURACY_NOTE


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    solve(cases()["C3 cantilever"], 12, method="newton")  # compile outside the timings
    rows, points, bvp_rows = trade_table(args.quick)
    knob = knob_vs_bvp()
    warm = warm_vs_cold()
    batch = batching()
    cost, ns = cost_exponent(points)
    has_plot = plot(points)
    fig5 = fig5_sweep(1e-3)
    text = "\n".join([
        "# Speed against accuracy",
        "",
        f"Written by `benchmarks/bench_speed.py`{' --quick' if args.quick else ''} on {machine()}, in one run.",
        "Times are wall seconds per equilibrium; errors are relative to a BVP solved at tol 1e-9,",
        "the larger of the errors in Mbar and D.",
        "",
        "## The accuracy knob against the BVP (default scene: upright ribbon, tau0 = 360 deg)",
        "",
        "| solver | wall [s] | resolution | error |",
        "|---|---|---|---|",
        *knob,
        "",
        "## The Fig. 5 sweep at `accuracy = 1e-3` (1,625 equilibria, 2 worker processes)",
        "",
        "The five Table 2 cases, tau0 = 0..720 by 30 deg, psi0 = 0..180 by 15 deg, through `run_sweep(...,",
        "accuracy=1e-3)` (what `dersim sweep --accuracy 1e-3 --workers 2` runs), in chunks of 5 twists.",
        *fig5_note(),
        "",
        *fig5,
        "",
        "`docs/benchmarks-fig5.md` (`benchmarks/bench_fig5_sweep.py`) has the same sweep at fixed N = 64 and 128.",
        "",
        "## Cheapest setting per error level (Pareto front)",
        "",
        "| case | error <= | method | N | tol | wall [s] | error |",
        "|---|---|---|---|---|---|---|",
        *pareto(points),
        "",
        "![error against time](pareto.png)" if has_plot else "(no plot: matplotlib not installed)",
        "",
        "## Warm starts along a psi0 sweep",
        "",
        "Steps per equilibrium after the first, all stages counted: Newton steps (each one Jacobian: 40 force",
        "evaluations in one launch) + FIRE steps (one force evaluation each) of the coarse start. A cold",
        "solve relaxes a coarse rod and climbs the ladder; a warm one starts at N from the neighbour turned",
        "onto the new clamp.",
        "",
        "| sweep | steps cold: Newton + FIRE | warm: Newton + FIRE | wall cold [s] | warm [s] | speed-up |",
        "|---|---|---|---|---|---|",
        *warm,
        "",
        "## Batching: many rods in one launch",
        "",
        "| run | one at a time [s] | batched [s] | speed-up | largest difference in Mbar |",
        "|---|---|---|---|---|",
        *batch,
        "",
        "## Cost against N (Newton, tol 1e-8)",
        "",
        "| case | " + " | ".join(f"N = {n}" for n in ns) + " | exponent (N >= 48) |",
        "|---|" + "---|" * len(ns) + "---|",
        *cost,
        "",
        "## All runs",
        "",
        "| case | method | N | tol | wall [s] | iterations | converged | error |",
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
