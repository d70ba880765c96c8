"""The relaxation in the rod's own coordinates: steps and time against N, the choices behind it.

Run: ``.venv/bin/python benchmarks/bench_relaxation.py`` (about two minutes). Prints markdown tables
and writes them to ``docs/solvers.md``, with the machine they ran on:

1. pseudo-time steps and solver time to ``tol = 1e-6`` for the default scene, the five Table 2
   cases, the terminal-moment arc (tau0 = 0 and 360 deg), the tip-force elastica and the horizontal
   self-weight cantilever, at N = 50, 100, 200, 400, 1000;
2. the mass-scaled stiffness's spectrum at the equilibrium against N (why the steps do not grow);
3. FIRE against kinetic and viscous damping;
4. the share of the loads' stiffness bound in the masses;
5. the residual's float64 floor: the estimate against where the relaxation stalls;
6. FIRE's largest step against the explicit limit; its first step and delay, from the straight rod
   and from a neighbour; the warm start of a sweep line (nearest neighbour, line, quadratic);
7. batching: 1,000 rods in one launch against one launch per rod, and one batch on two threads;
8. the stability check's cost, per method;
9. where a solve's time goes: its stages in the process, and a sweep row's;
10. the first solve in a fresh process, from the command line.

Newton-Krylov against the relaxation is measured by ``benchmarks/bench_newton.py``
(docs/benchmarks-newton.md).

Times come from ``time.perf_counter`` around the solver calls, after a warm-up that compiles the
kernels; ratios are measured within one run.
"""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

import numpy as np
from _docs import machine, write_doc

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from dersim import AeroLaw, LoadAero, LoadBody, LoadTipForce, LoadTipMoment, RodParams, Scene  # noqa: E402
from dersim.cases import CASES  # noqa: E402
from dersim.rod.model import RodModel  # noqa: E402
from dersim.rod.state import RodState  # noqa: E402
from dersim.solvers import solve  # noqa: E402
from dersim.solvers.relax import RelaxOptions, relax_model  # noqa: E402
from dersim.solvers.stability import assess  # noqa: E402
from dersim.solvers.stiffness import Stiffness, elastic_diagonal  # noqa: E402

NS = (50, 100, 200, 400, 1000)
TOL = 1e-6


def scenes() -> dict:
    out = {"default scene": Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=360.0), 0.0,
                                  (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon())))}
    out.update({name: c.scene() for name, c in CASES.items()})
    out["arc, tau0 = 0"] = Scene(RodParams(lam=0.0022, eta=0.675), loads=(LoadTipMoment((0.0, 1.2, 0.0)),))
    out["arc, tau0 = 360"] = Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=360.0),
                                   loads=(LoadTipMoment((0.0, 1.2, 0.0)),))
    out["elastica, P = 1"] = Scene(RodParams(lam=1.0, eta=1.0), loads=(LoadTipForce((1.0, 0.0, 0.0)),))
    out["cantilever, W = 3"] = Scene(RodParams(lam=0.5, eta=1.25, section="circular"),
                                     loads=(LoadBody((-3.0, 0.0, 0.0)),))
    return out


EXTREMES = {
    "C_Y = 1000, 720 deg": Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=720.0), 0.0,
                                 (LoadBody.weight(-1.93), LoadAero(1000.0, AeroLaw.ribbon()))),
    "eelgrass, C_Y = 300": Scene(RodParams(lam=0.0019, eta=1.0, twist_deg=180.0), 60.0,
                                 (LoadBody.weight(20.0), LoadAero(300.0, AeroLaw.ribbon()))),
    "lambda = 0.001, eta = 20": Scene(RodParams(lam=0.001, eta=20.0, twist_deg=360.0), 30.0,
                                      (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon()))),
}


def relax_once(scene, n, options=None, *, max_iter=200_000):
    """Steps, solver seconds and the result of one relaxation from the straight rod."""
    opts = options or RelaxOptions()
    r = solve(scene, n, tol=TOL, max_iter=max_iter, check_stability=False, relax_options=opts)
    seconds = sum(s.wall_time_s for s in r.stages if s.name == "relaxation")
    return r.iterations, seconds, r


def step_table(sc) -> list[str]:
    lines = ["| scene | " + " | ".join(f"N = {n}" for n in NS) + " | steps N = 1000 / N = 50 |",
             "|---|" + "---|" * (len(NS) + 1)]
    worst = 0
    for name, scene in sc.items():
        cells, steps = [], []
        for n in NS:
            # best of three: a single run can catch the machine busy (measured: 88 ms once for a 4 ms solve)
            it, sec, r = min((relax_once(scene, n) for _ in range(3)), key=lambda run: run[1])
            steps.append(it)
            worst = max(worst, it)
            flag = "" if r.converged else " NOT converged"
            cells.append(f"{it} / {1e3 * sec:.1f} ms{flag}")
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {steps[-1] / steps[0]:.2f} |")
        print(lines[-1], flush=True)
    return lines + ["", f"Largest step count anywhere: {worst}."]


def spectrum_table() -> list[str]:
    lines = ["| N | scaled by D = l (EI): lowest | highest | condition | relaxation's masses: lowest | highest | "
             "condition | full load bound: lowest | highest | condition |", "|---|---|---|---|---|---|---|---|---|---|"]
    scene = scenes()["default scene"]
    for n in (25, 50, 100, 200):
        _, _, r = relax_once(scene, n)
        model = RodModel.build([scene], n)
        K = Stiffness(model, r.state.q[None]).dense()[0]  # exact (rod.tangent)
        row = [str(n)]
        scales = [elastic_diagonal(model)[0].reshape(-1)] + [model.masses(load_weight=wt)[0].reshape(-1)
                                                              for wt in (RelaxOptions().mass_load, 1.0)]
        for m in scales:
            w = 1.0 / np.sqrt(m)
            vals = np.linalg.eigvals(K * w[:, None] * w[None, :]).real
            row += [f"{vals.min():.4f}", f"{vals.max():.3f}", f"{vals.max() / vals.min():.1f}"]
        lines.append("| " + " | ".join(row) + " |")
        print(lines[-1], flush=True)
    return lines


def dt_table(sc) -> list[str]:
    steps = (1.0, 1.19, 1.5, 2.0)
    lines = ["| scene | " + " | ".join(f"dt_max = {d:g}" for d in steps) + " |", "|---|" + "---|" * len(steps)]
    for name, scene in sc.items():
        cells = []
        for d in steps:
            it, _, r = relax_once(scene, 100, RelaxOptions(dt_max=d), max_iter=20_000)
            cells.append(f"{it}" + ("" if r.converged else " (cap)"))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    rows = lines[2:]
    same = sum(len(set(row.strip("| ").split(" | ")[1:])) == 1 for row in rows)
    lines += ["", (f"The steps are the same for every `dt_max` in all {same} scenes: the uphill test keeps the step "
                   "below 1 throughout." if same == len(rows) else
                   f"The steps are the same for every `dt_max` in {same} of the {len(rows)} scenes.")]
    return lines


# Two solves of one scene whose root moments differ by this much (relative) or more reached two
# equilibria (the tolerance's own reach is about 1e-4: the tables' smaller changes).
ANOTHER = 1e-3
FIRE_STARTS = ((0.5, 5), (1.0, 5), (0.5, 0), (1.0, 0), (1.5, 0))  # (dt0, n_delay); (1, 0) the default
FIRE_CUTS = (0.5, 0.6, 0.7, 0.8, 0.9)  # f_dec, FIRE's cut of the step when the motion turns uphill
LINE_TWISTS = (90.0, 450.0, 720.0)
LINE_N = 100


def _line_scenes(case):
    return [CASES[case].scene(twist_deg=t, psi0_deg=15.0 * k) for t in LINE_TWISTS for k in range(13)]


def _which(names, total: int) -> str:
    """``"K of TOTAL"`` solves, and the scenes or cases they are of (a sweep line's solve is named
    ``"CASE line T row K"``)."""
    if not names:
        return f"0 of {total}"
    of = sorted({name.split(" line ")[0] for name in names})
    return f"{len(names)} of {total} ({', '.join(of)})"


def fire_start_table(sc) -> list[str]:
    """Steps of each (dt0, n_delay): from the straight rod on every scene and extreme, and from the
    nearest neighbour's equilibrium along sweep lines of the five cases."""
    return fire_steps_table(sc, ["dt0", "n_delay"], [dict(dt0=d, n_delay=k) for d, k in FIRE_STARTS])


def fire_cut_table(sc) -> list[str]:
    """The same steps for each cut ``f_dec`` of the step when the motion turns uphill."""
    return fire_steps_table(sc, ["f_dec"], [dict(f_dec=f) for f in FIRE_CUTS])


def fire_steps_table(sc, names, settings) -> list[str]:
    """Steps of each setting of ``RelaxOptions`` (``names`` its fields): from the straight rod on every
    scene and extreme, and from the nearest neighbour's equilibrium along sweep lines of the five
    cases; the default marked."""
    lines = ["| " + " | ".join(names) + " | from the straight rod: steps, all scenes (largest) | the extremes (largest) | "
             "from the neighbour, three lines of each case | largest relative change of Mbar | solves on another "
             f"equilibrium (Mbar {ANOTHER:g} or more apart) |",
             "|" + "---|" * (len(names) + 5)]
    first = {}
    default = RelaxOptions()
    for setting in settings:
        opts = RelaxOptions(**setting)
        change, other = 0.0, set()
        solved = []  # (name, steps from the straight rod or 0, result)
        for name, scene in list(sc.items()) + list(EXTREMES.items()):
            it, _, r = relax_once(scene, 100, opts, max_iter=20_000)
            solved.append((name, it, r))
        warm = 0
        for case in CASES:
            scs = _line_scenes(case)
            for t in range(len(LINE_TWISTS)):
                prev = None
                for k in range(13):
                    r = solve(scs[13 * t + k], LINE_N, tol=TOL, initial=prev, check_stability=False, relax_options=opts)
                    if prev is not None:
                        warm += r.iterations
                        solved.append((f"{case} line {t} row {k}", 0, r))
                    prev = r
        for name, _, r in solved:
            if name in first:
                rel = abs(r.root_bending_moment - first[name]) / max(abs(first[name]), 1e-12)
                change = max(change, rel)
                if rel >= ANOTHER:
                    other.add(name)
            else:
                first[name] = r.root_bending_moment
        n_sc = len(sc)
        scene_steps = [it for _, it, _ in solved[:n_sc]]
        extreme_steps = [it for _, it, _ in solved[n_sc:n_sc + len(EXTREMES)]]
        mark = " (default)" if all(getattr(default, k) == v for k, v in setting.items()) else ""
        cells = [f"{setting[k]:g}" for k in names]
        cells[-1] += mark
        lines.append(f"| {' | '.join(cells)} | {sum(scene_steps)} ({max(scene_steps)}) | "
                     f"{sum(extreme_steps)} ({max(extreme_steps)}) | {warm} | {change:.1e} | {_which(other, len(solved))} |")
        print(lines[-1], flush=True)
    return lines


def predictor_table() -> list[str]:
    """Steps per row of a sweep chunk (``solve_chunk``: warm starts, stability checks) with each
    line's start from its nearest neighbour, the line through two, and the quadratic through three."""
    from dersim import sweep
    from dersim.options import SceneOptions

    lines = ["| case | nearest neighbour: steps per row | line through two | quadratic through three (default) | "
             "largest relative change of Mbar | rows whose predicted start fell back |", "|---|---|---|---|---|---|"]
    default = sweep.PREDICTOR_POINTS
    points = [sweep.SweepPoint.of(twist_deg=t, psi0_deg=15.0 * k) for t in LINE_TWISTS for k in range(13)]
    try:
        for case in CASES:
            options = SceneOptions(case=CASES[case])
            got = {}
            for order in (1, 2, 3):
                sweep.PREDICTOR_POINTS = order
                got[order] = sweep.solve_chunk(options, points, LINE_N, "dr", TOL)
            per_row = {k: np.mean([int(r["iterations"]) for r in rows]) for k, rows in got.items()}
            change = max(abs(float(a["Mbar"]) - float(b["Mbar"])) / abs(float(a["Mbar"]))
                         for a, b in zip(got[1], got[3]))
            fell = sum("predicted start had not settled" in r["reason"] for r in got[3])
            lines.append(f"| {case} | {per_row[1]:.1f} | {per_row[2]:.1f} | {per_row[3]:.1f} | {change:.1e} | {fell} |")
            print(lines[-1], flush=True)
    finally:
        sweep.PREDICTOR_POINTS = default
    return lines


def damping_table(sc) -> list[str]:
    lines = ["| scene | FIRE (default) | kinetic damping | viscous, c = 0.2 | viscous, c = 2 sqrt(lowest) |",
             "|---|---|---|---|---|"]
    totals = np.zeros(4)
    converged = np.zeros(4, dtype=int)
    flow = np.zeros(4, dtype=int)
    for name, scene in sc.items():
        lowest = assess(RodModel.build([scene], 100), relax_once(scene, 100)[2].state.q[None])[0].lowest_eigenvalue
        variants = [RelaxOptions(), RelaxOptions(damping="kinetic", dt_max=1.0),
                    RelaxOptions(damping="viscous", dt_max=1.0, viscous_c=0.2),
                    RelaxOptions(damping="viscous", dt_max=1.0, viscous_c=2.0 * np.sqrt(max(lowest, 1e-6)))]
        cells = []
        has_flow = any(isinstance(load, LoadAero) for load in scene.loads)
        for k, opts in enumerate(variants):
            it, _, r = relax_once(scene, 100, opts, max_iter=20_000)
            totals[k] += it
            converged[k] += r.converged
            flow[k] += r.converged and has_flow
            cells.append(f"{it}" + ("" if r.converged else " (cap)"))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    lines.append("| total | " + " | ".join(f"{int(t)}" for t in totals) + " |")
    lines.append("| converged (of them in flow) | " + " | ".join(f"{c} ({f})" for c, f in zip(converged, flow)) + " |")
    return lines


def mass_table(sc) -> list[str]:
    weights = (1e-4, 1e-3, 1e-2, 0.1, 1.0)
    lines = ["| scene | " + " | ".join(f"{w:g}" for w in weights) + " |", "|---|" + "---|" * len(weights)]
    for name, scene in {**sc, **EXTREMES}.items():
        cells = []
        for w in weights:
            it, _, r = relax_once(scene, 100, RelaxOptions(mass_load=w), max_iter=50_000)
            cells.append(f"{it}" + ("" if r.converged else " (cap)"))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    return lines


def floor_table() -> list[str]:
    lines = ["| scene | N | estimated floor | stopped at (tol = 1e-17) | status | steps | "
             "lowest residual in 3,000 steps without the floor stop |", "|---|---|---|---|---|---|---|"]
    sc = scenes()
    for name in ("default scene", "eelgrass", "arc, tau0 = 360"):
        for n in (50, 200, 1000):
            r = solve(sc[name], n, tol=1e-17, check_stability=False, max_iter=20_000)
            model = RodModel.build([sc[name]], n)
            q, lowest = RodState.straight(sc[name], n).q[None], np.inf
            opts = RelaxOptions(tol=1e-17, floor_stop=False, max_iter=100)
            for _ in range(30):  # 30 runs of 100 steps, each from where the last stopped
                run = relax_model(model, q, opts)[0]
                q = run.q[None]
                lowest = min(lowest, run.residual)
            lines.append(f"| {name} | {n} | {r.floor:.1e} | {r.residual:.1e} | {r.status.value} | {r.iterations} | "
                         f"{lowest:.1e} |")
            print(lines[-1], flush=True)
    return lines


def batch_table() -> list[str]:
    n, count = 100, 1000
    base = scenes()["default scene"]
    batch = [base.with_(psi0_deg=180.0 * k / count) for k in range(count)]
    model = RodModel.build(batch, n)
    q0 = np.stack([RodState.straight(sc, n).q for sc in batch])
    opts = RelaxOptions(tol=TOL)
    t0 = time.perf_counter()
    run = relax_model(model, q0, opts)
    t_batch = time.perf_counter() - t0
    steps = np.array([o.iterations for o in run])
    # One at a time as a solve does it: one model of one rod, moved to each scene (its buffers and
    # recorded launches kept, as RodModel.lent keeps them), warmed by an untimed relaxation.
    singles = batch[::50]
    one = RodModel.build([singles[0]], n)
    relax_model(one, RodState.straight(singles[0], n).q[None], opts)
    t0 = time.perf_counter()
    for sc in singles:
        one.set_scenes([sc])
        relax_model(one, RodState.straight(sc, n).q[None], opts)
    t_single = (time.perf_counter() - t0) / len(singles)
    per_rod = t_batch / count
    line = (f"| {count} rods, N = {n} | {t_batch:.2f} s in one batch ({1e3 * per_rod:.2f} ms per rod, "
            f"{int(steps.mean())} steps on average, all converged: {all(o.status.converged for o in run)}) | "
            f"{1e3 * t_single:.2f} ms per rod one at a time ({len(singles)} rods) | {t_single / per_rod:.2f} |")
    print(line, flush=True)
    return ["| batch | in one launch | one at a time | ratio |", "|---|---|---|---|", line]


def threads_table() -> list[str]:
    from dersim.solvers import solve_batch

    base = scenes()["default scene"]
    batch = [base.with_(psi0_deg=float(p), twist_deg=float(t)) for t in range(0, 721, 60) for p in range(0, 181, 12)]
    solve_batch(batch[:16], 100, threads=2)
    out = {}
    for threads in (1, 2, 1, 2):
        t0 = time.perf_counter()
        solve_batch(batch, 100, threads=threads)
        out.setdefault(threads, []).append(time.perf_counter() - t0)
    one, two = (min(out[k]) for k in (1, 2))
    line = (f"| {len(batch)} rods, N = 100, with the stability check | {one:.2f} s | {two:.2f} s | {one / two:.2f} |")
    print(line, flush=True)
    return ["| batch | 1 thread | 2 threads | speed-up |", "|---|---|---|---|", line]


def stability_table() -> list[str]:
    lines = ["| scene | N | kind | method | verdict | lowest eigenvalue | check [ms] | relaxation [ms] |",
             "|---|---|---|---|---|---|---|---|"]
    sc = scenes()
    picks = [("default scene", 100), ("default scene", 400), ("default scene", 1000), ("cantilever, W = 3", 100),
             ("cantilever, W = 3", 400)]
    for name, n in picks:
        solve(sc[name], n, tol=TOL)
        r = min((solve(sc[name], n, tol=TOL) for _ in range(5)), key=lambda x: x.wall_time_s)
        sec = sum(s.wall_time_s for s in r.stages if s.name == "stability")
        rel = sum(s.wall_time_s for s in r.stages if s.name == "relaxation")
        st = r.stability
        lines.append(f"| {name} | {n} | {st.kind} | {st.method} | {st.words().split(' [')[0]} | "
                     f"{st.lowest_eigenvalue:.4f} | {1e3 * sec:.2f} | {1e3 * rel:.2f} |")
        print(lines[-1], flush=True)
    return lines


CLI_SCENES = {
    "cantilever, W = 3": ["--section", "circular", "--lam", "0.5", "--eta", "1.25", "--twist-deg", "0",
                          "--body-force", "-3", "0", "0"],
    "default scene": [],
}


def cli_table(runs: int = 3) -> list[str]:
    """``dersim solve`` in a fresh process (``--json``), N = 100: its stages, the median run of
    ``runs`` by its stability check."""
    import json
    import subprocess

    lines = ["| scene | N | kernels [ms] | model [ms] | relaxation [ms] | measure [ms] | stability [ms] | "
             "stability / relaxation |", "|---|---|---|---|---|---|---|---|"]
    for name, args in CLI_SCENES.items():
        got = []
        for _ in range(runs):
            out = subprocess.run([sys.executable, "-m", "dersim.cli", "solve", *args, "--n", "100", "--json"],
                                 capture_output=True, text=True, check=True)
            stages = {st["stage"]: st["wall_time_s"] for st in json.loads(out.stdout)["stages"]}
            got.append(stages)
        st = sorted(got, key=lambda x: x["stability"])[len(got) // 2]
        ms = lambda k: f"{1e3 * st.get(k, 0.0):.2f}"  # noqa: E731
        lines.append(f"| {name} | 100 | {ms('kernels')} | {ms('model')} | {ms('relaxation')} | {ms('measure')} | "
                     f"{ms('stability')} | {st['stability'] / st['relaxation']:.2f} |")
        print(lines[-1], flush=True)
    return lines


def time_table() -> list[str]:
    """A solve's stages in the process (medians of 9), and a sweep row's parts."""
    sc = scenes()
    lines = ["| what | N | whole [ms] | stages [ms] | whole / relaxation |", "|---|---|---|---|---|"]
    for name, n in (("default scene", 50), ("default scene", 100), ("cantilever, W = 3", 100)):
        runs = []
        for _ in range(9):
            t0 = time.perf_counter()
            r = solve(sc[name], n, tol=TOL)
            runs.append((time.perf_counter() - t0, r))
        elapsed, r = sorted(runs, key=lambda x: x[0])[len(runs) // 2]
        stages = {}
        for st in r.stages:
            stages[st.name] = stages.get(st.name, 0.0) + st.wall_time_s
        rel = stages.get("relaxation", float("nan"))
        text = ", ".join(f"{k} {1e3 * v:.2f}" for k, v in stages.items())
        lines.append(f"| {name} | {n} | {1e3 * elapsed:.2f} | {text} | {elapsed / rel:.2f} |")
        print(lines[-1], flush=True)
    from dersim.options import SceneOptions
    from dersim.sweep import grid, solve_chunk

    opts = SceneOptions(case="cattail")
    pts = grid({"twist_deg": [0.0, 30.0, 60.0, 90.0, 120.0], "psi0_deg": [float(p) for p in range(0, 181, 15)]})
    solve_chunk(opts, pts[:13], 150, "dr", TOL)
    best = None
    for _ in range(3):
        keep = {}
        t0 = time.perf_counter()
        solve_chunk(opts, pts, 150, "dr", TOL, results=keep)
        elapsed = time.perf_counter() - t0
        if best is None or elapsed < best[0]:
            best = (elapsed, keep)
    elapsed, keep = best
    parts = {}
    for r in keep.values():
        for st in r.stages:
            parts[st.name] = parts.get(st.name, 0.0) + st.wall_time_s
    rows = len(keep)
    rel = parts.get("relaxation", 0.0) + parts.get("escape", 0.0)
    text = ", ".join(f"{k} {1e3 * v / rows:.2f}" for k, v in parts.items())
    lines.append(f"| a cattail sweep row (5 lines x 13 incidences, warm starts) | 150 | {1e3 * elapsed / rows:.2f} | "
                 f"{text} | {elapsed / rel:.2f} |")
    print(lines[-1], flush=True)
    return lines


VERDICT_ROUNDS = 5


def verdict_table() -> list[str]:
    """A chunk of each Fig. 5 case (five twists x 13 incidences at N = 150) with the sweep's checks at
    ``VERDICT_RTOL`` and at ``RITZ_RTOL``: Krylov steps, verdicts, rows, eigenvalues and the
    stability stage per row (the two taking turns, best of three each)."""
    import dersim.sweep as sweep
    from dersim.options import SceneOptions
    from dersim.solvers.stability import RITZ_RTOL, VERDICT_RTOL

    pts = sweep.grid({"twist_deg": [0.0, 30.0, 60.0, 90.0, 120.0], "psi0_deg": [float(p) for p in range(0, 181, 15)]})
    lines = [f"| case | Krylov steps per state, rtol {RITZ_RTOL:g} | at {VERDICT_RTOL:g} | unresolved at "
             f"{RITZ_RTOL:g} | at {VERDICT_RTOL:g} | verdicts that differ where both resolved | rows that differ | "
             f"largest relative change of the lowest eigenvalue | stability per row at {RITZ_RTOL:g} [ms] | "
             f"at {VERDICT_RTOL:g} [ms] |", "|---|---|---|---|---|---|---|---|---|---|"]
    kept = sweep.VERDICT_RTOL
    try:
        for case in ("flexible-ribbon", "eelgrass", "cattail", "weightless-rod", "daffodil"):
            opts = SceneOptions(case=case)
            got, best = {}, {}
            for _ in range(VERDICT_ROUNDS):
                for rtol in (RITZ_RTOL, VERDICT_RTOL):
                    sweep.VERDICT_RTOL = rtol
                    keep = {}
                    rows = sweep.solve_chunk(opts, pts, 150, "dr", TOL, results=keep)
                    stab = sum(st.wall_time_s for r in keep.values() for st in r.stages if st.name == "stability")
                    best[rtol] = min(best.get(rtol, float("inf")), stab / len(keep))
                    got[rtol] = (rows, keep)
            steps = {}
            for rtol, (_, keep) in got.items():
                found = [re.search(r"(\d+) steps", r.stability.method) for r in keep.values()]
                steps[rtol] = np.mean([int(f.group(1)) for f in found if f])
            (rows_a, a), (rows_b, b) = got[RITZ_RTOL], got[VERDICT_RTOL]
            open_a, open_b = (sum(k[p].stability.stable is None for p in k) for k in (a, b))
            both = [p for p in a if a[p].stability.stable is not None and b[p].stability.stable is not None]
            verdicts = sum((a[p].stability.stable, a[p].stability.unstable_modes)
                           != (b[p].stability.stable, b[p].stability.unstable_modes) for p in both)
            rows = sum(x != y for x, y in zip(rows_a, rows_b))
            change = max(abs(b[p].stability.lowest_eigenvalue - a[p].stability.lowest_eigenvalue)
                         / abs(a[p].stability.lowest_eigenvalue) for p in a)
            lines.append(f"| {case} | {steps[RITZ_RTOL]:.1f} | {steps[VERDICT_RTOL]:.1f} | {open_a} | {open_b} | "
                         f"{verdicts} of {len(both)} | "
                         f"{rows} | {change:.1e} | {1e3 * best[RITZ_RTOL]:.2f} | {1e3 * best[VERDICT_RTOL]:.2f} |")
            print(lines[-1], flush=True)
    finally:
        sweep.VERDICT_RTOL = kept
    return lines


def first_check_table() -> list[str]:
    """The stability stage of a whole solve for ``stability.FIRST_CHECK`` = 4, 6, 8, 10 (the values
    taking turns, five rounds of three solves each: the median of each round's fastest)."""
    import dersim.solvers.stability as stab

    sc = scenes()
    cases = [("default scene", 50), ("default scene", 100), ("cantilever, W = 3", 100), ("cattail", 100),
             ("daffodil", 100), ("default scene", 400), ("default scene", 1000)]
    firsts = (4, 6, 8, 10)
    for name, n in cases:
        solve(sc[name], n, tol=TOL)
    kept = stab.FIRST_CHECK
    times, steps = {}, {}
    try:
        for _ in range(5):
            for first in firsts:
                stab.FIRST_CHECK = first
                for name, n in cases:
                    best = float("inf")
                    for _ in range(3):
                        r = solve(sc[name], n, tol=TOL)
                        best = min(best, sum(st.wall_time_s for st in r.stages if st.name == "stability"))
                    times.setdefault((first, name, n), []).append(best)
                    found = re.search(r"(\d+) steps", r.stability.method)
                    steps[(first, name, n)] = found.group(1) if found else "assembled"
    finally:
        stab.FIRST_CHECK = kept
    lines = ["| scene | N | " + " | ".join(f"first check {f} [ms]" for f in firsts) + " | Krylov steps |",
             "|---|---|" + "---|" * (len(firsts) + 1)]
    for name, n in cases:
        cells = " | ".join(f"{1e3 * float(np.median(times[(f, name, n)])):.2f}" for f in firsts)
        lines.append(f"| {name} | {n} | {cells} | {', '.join(str(steps[(f, name, n)]) for f in firsts)} |")
        print(lines[-1], flush=True)
    return lines


def lent_table() -> list[str]:
    """The default scene solved at a size the process has not solved before (its model and every
    solver's buffers built), against the same solve again after two other scenes of that size,
    on the model lent back."""
    sc = scenes()
    lines = ["| the default scene at N (median over 7 sizes) | whole [ms] | model [ms] | relaxation [ms] | "
             "stability [ms] |", "|---|---|---|---|---|"]
    runs = {"first": [], "again": []}
    for n in range(101, 115, 2):  # sizes no other table solves
        for key in ("first", "others", "again"):
            if key == "others":
                for name in ("cattail", "daffodil"):
                    solve(sc[name], n, tol=TOL)
                continue
            t0 = time.perf_counter()
            r = solve(sc["default scene"], n, tol=TOL)
            elapsed = time.perf_counter() - t0
            stages = {}
            for st in r.stages:
                stages[st.name] = stages.get(st.name, 0.0) + st.wall_time_s
            runs[key].append((elapsed, stages))
    for key, label in (("first", "the first solve of its size: a model built"),
                       ("again", "again, after two other scenes of that size: the model lent")):
        med = lambda f: 1e3 * float(np.median([f(e, s) for e, s in runs[key]]))  # noqa: E731
        lines.append(f"| {label} | {med(lambda e, s: e):.2f} | {med(lambda e, s: s.get('model', 0.0)):.2f} | "
                     f"{med(lambda e, s: s.get('relaxation', 0.0)):.2f} | {med(lambda e, s: s.get('stability', 0.0)):.2f} |")
        print(lines[-1], flush=True)
    return lines


def main():
    sc = scenes()
    for scene in sc.values():  # compile and warm up outside the timings (N = 40: Newton's ladder resamples)
        solve(scene, 20, tol=1e-3)
        solve(scene, 40, method="newton", tol=1e-3)
    sections = [
        ("## Steps and solver time against N", [
            f"Pseudo-time steps / solver time (the relaxation stage alone) to `tol = {TOL:g}` from the straight rod,",
            "`method=\"dr\"` with its defaults, the best of three runs; every cell converged unless it says otherwise.", ""],
         step_table(sc)),
        ("## Why the steps do not grow: the spectrum of the scaled stiffness", [
            "Eigenvalues of `S K S` at the default scene's equilibrium, `K = -dG/dq` the exact stiffness",
            "(`solvers.stiffness.Stiffness`, assembled), `S = M^-1/2` with `M` the rod's elastic diagonal",
            f"`D = l (EI)_k`, the relaxation's masses (`D` plus {RelaxOptions().mass_load:g} of the loads' bound) and",
            "the full Gershgorin bound. The condition number does not grow with N: neither do the relaxation's",
            "steps, nor the Krylov iterations of Newton and of the stability check.", ""],
         spectrum_table()),
        ("## Damping: FIRE, kinetic, viscous", [
            "Steps to `tol = 1e-6` at N = 100 (cap 20,000). Kinetic damping zeroes the velocities at each peak of",
            "the kinetic energy; viscous damping `v' = a - c v` is shown with a fixed `c` and with the critical `c`",
            "of the slowest mode, computed beforehand from the stability check's spectrum (the stiffness scaled",
            "by its elastic diagonal; the best a fixed constant can do, and not available before the solve);",
            "kinetic and viscous damping step at the fixed `dt = 1`. The flow is a follower load: its stiffness",
            "is not symmetric, the pseudo-time motion is not a descent of any energy, and a fixed damping can",
            "leave it circling the equilibrium; FIRE stops and restarts the motion whenever it turns uphill",
            "(`G . v <= 0`).", ""],
         damping_table(sc)),
        ("## The loads' share in the masses", [
            "Steps to `tol = 1e-6` at N = 100 for the weight of the loads' Gershgorin bound in the masses",
            "(`RelaxOptions.mass_load`); 1 makes `dt = 1` stable for every mode by construction, smaller weights",
            "leave the stability of the step to FIRE's step control.", ""],
         mass_table(sc)),
        ("## The residual's float64 floor", [
            "Asked for `tol = 1e-17`, below any floor, the relaxation stops when its residual falls below its own",
            "estimate of the floor (`rod.forces`: `4 eps ((N + 1) max |M_i| + max |elastic moment|)` over the load",
            "scale, the two maxima over the vertices taken apart),",
            "with status `floor`. The last column is where the residual really stalls: the lowest it reaches in",
            "3,000 steps with that stop switched off (restarting FIRE every 100 steps).", ""],
         floor_table()),
        ("## FIRE's largest step", [
            "Steps to `tol = 1e-6` at N = 100 for FIRE's `dt_max`. The stiffness scaled by the relaxation's masses tops out near 2.81 (the",
            "spectrum table above), so a",
            "plain explicit step is stable to `dt = 2 / sqrt(2.81) = 1.19`; FIRE's uphill test (`G . v <= 0`)",
            f"stops the motion and cuts the step (by `f_dec = {RelaxOptions().f_dec:g}`) whenever it turns uphill. "
            f"The default is {RelaxOptions().dt_max:g}.", ""],
         dt_table(sc)),
        ("## FIRE's first step and delay", [
            "Steps to `tol = 1e-6` at N = 100 for FIRE's initial step `dt0` (the first step taken is",
            f"`dt0 f_dec = {RelaxOptions().f_dec:g} dt0`: the motion starts at rest, and `G . v = 0` counts as uphill) and its delay",
            "`n_delay` (steps downhill before the step may grow): from the straight rod on the scenes above and the three",
            "extremes of the masses' table, and from the nearest neighbour's equilibrium along sweep lines",
            f"(each Table 2 case at tau0 = {', '.join(f'{t:g}' for t in LINE_TWISTS)} deg, psi0 = 0..180 by 15, N = {LINE_N}: the",
            "steps of the 12 warm-started rows of each line, summed). The last columns are the largest relative",
            "change of the root moment from the first row's over every one of those solves, and how many",
            f"ended {ANOTHER:g} or more from it (and of which scenes or cases): those reached another equilibrium",
            "of the same scene by another path. The delay (steps downhill before the step may grow and FIRE's",
            "mixing weight alpha may decay) is FIRE's guard against a start far from a minimum running uphill; here the uphill",
            "test stops such a motion within one step, and the delay only held alpha high, steering the",
            "velocity toward the force; without it alpha decays from the first downhill step.", ""],
         fire_start_table(sc)),
        ("## FIRE's cut of the step", [
            "The same steps for FIRE's cut `f_dec` of the step when the motion turns uphill (FIRE 2.0 takes",
            "0.5). The motion is stopped at each uphill turn, so a milder cut keeps more of the step the slow",
            "modes need; too mild a cut lets the fast modes grow again before the next turn.", ""],
         fire_cut_table(sc)),
        ("## The warm start along a sweep line", [
            "Steps per row of a sweep chunk (`sweep.solve_chunk`: the three lines above of each case in one",
            "batch, with stability checks) when each incidence starts from its nearest converged neighbour,",
            "from the line through the two nearest, or from the quadratic through the three nearest",
            "(`sweep.predict`, the default). A predicted start that has not settled after",
            "`PREDICTED_STEPS` (200) overshot a fold or a kink of its line and is relaxed from the",
            "nearest neighbour instead (the last column counts them); the change of the root moment is",
            "between the nearest-neighbour and the quadratic rows.", ""],
         predictor_table()),
        ("## Batching", [
            "The default scene at 1,000 incidences psi0 relaxed in one launch (one thread per rod), against one",
            "launch per rod (every 50th of them, on one model of one rod moved from scene to scene, as a",
            "solve's lent model is); the relaxation alone, the models built and warmed before the clock.", ""],
         batch_table()),
        ("## Both cores", [
            "A Warp launch runs on one CPU thread and releases the GIL: `solve_batch(..., threads=2)` splits a",
            "batch into two halves launched from two threads (best of two runs each).", ""],
         threads_table()),
        ("## The stability check", [
            "Its method and cost on a converged equilibrium (`solvers.stability`; best of five solves), beside",
            "the relaxation of the same solve. docs/stability.md explains the verdicts.", ""],
         stability_table()),
        ("## Where the time goes", [
            "A whole `solve()` in the process (median of nine, after a warm-up): its elapsed time, its stages",
            "(`Result.stages`; `other` is what no stage measured) and the ratio of the whole to the",
            "relaxation. Then a sweep row: one chunk of `dersim sweep --case cattail` at N = 150 (five lines of",
            "thirteen incidences, each warm-started from its neighbours), its elapsed time per row and the stages",
            "summed over its rows (best of three).", ""],
         time_table()),
        ("## A sweep's verdicts", [
            "A sweep's rows carry the verdict of each state (an unstable one is left for the stable state",
            "beside it), not its eigenvalues, so its checks stop once the lowest Ritz value is known to",
            "`stability.VERDICT_RTOL` of itself, where a `solve()` goes on to `RITZ_RTOL` (the value to",
            "three digits). A chunk of each Fig. 5 case (twists 0 to 120 deg by 30, psi0 0 to 180 deg by 15,",
            "N = 150, warm starts along each line) both ways: the Krylov steps of the checks that stayed",
            "Krylov, the verdicts left unresolved (a lowest Ritz value that had not reached the rule in",
            "`KRYLOV_STEPS` steps, or a Ritz value within its residual of the neutral tolerance), the verdicts and rows that differ, the lowest eigenvalue's largest",
            f"change, and the stability stage per row (best of {VERDICT_ROUNDS}, the two taking turns).", ""],
         verdict_table()),
        ("## The stability check's first check", [
            "The stability stage of a whole `solve()` (N edges, tol 1e-6) when the Krylov iteration first",
            "checks its Ritz values after 4, 6, 8 or 10 steps, then every second step",
            "(`stability.FIRST_CHECK`, 8 by default); the values take turns, five rounds of three solves each,",
            "the median of each round's fastest, and the Krylov steps taken in each case. A check (the small",
            "eigenproblems through numpy, and their Python) costs more than a few Krylov steps of these rods;",
            "most of them settle at 8. A sweep's next incidence first checks where its neighbour settled (one step earlier where that was its first check), never before `FIRST_CHECK`.", ""],
         first_check_table()),
        ("## A model built or lent", [
            "A solve borrows its model from a pool (`RodModel.lent`: one of the same N, batch size, device and",
            "tabulated law, moved to the new scenes); the model keeps the relaxation's batch, the evaluator,",
            "the stiffness and its Krylov iteration with their buffers and recorded launches. The first solve",
            "of a size in a process builds all of them; the next of that size, of any scenes, allocates",
            "nothing, whatever scenes it solved before. Each row is a median over N = 101, 103, ..., 113: the",
            "default scene, then the cattail and the daffodil, then the default scene again.", ""],
         lent_table()),
        ("## From the command line", [
            "`dersim solve ... --n 100 --json` in a fresh process, as a user runs it (the median of three by",
            "its stability check): every stage of the first solve in a process, the loading of the cached",
            "kernels apart. The cantilever is the one above with no twist; the default scene is `dersim solve`",
            "with no options.", ""],
         cli_table()),
    ]
    body = []
    for title, intro, lines in sections:
        body += [title, "", *intro, *lines, ""]
    head = [
        "# The solvers, measured",
        "",
        f"Written by `benchmarks/bench_relaxation.py` on {machine()}. docs/architecture.md describes the",
        "solvers; this page holds the measurements behind their design. Newton-Krylov's steps, Krylov",
        "products and time against the relaxation from N = 50 to 10,000 are in docs/benchmarks-newton.md,",
        "the continuation's in docs/benchmarks-branch.md.",
        "",
    ]
    text = "\n".join(head + body)
    write_doc("solvers.md", text)
    print(text)


if __name__ == "__main__":
    main()
