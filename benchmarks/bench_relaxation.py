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
6. the relaxation against Newton on the default scene (same equations, one run);
7. batching: 1,000 rods in one launch against one launch per rod;
8. the stability check's cost, per method.

Times come from ``time.perf_counter`` around the solver calls, after a warm-up that compiles the
kernels; ratios are measured within one run.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from _docs import machine, write_doc

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from dersim import AeroLaw, LoadAero, LoadBody, LoadTipForce, LoadTipMoment, RodParams, Scene  # noqa: E402
from dersim.cases import CASES  # noqa: E402
from dersim.rod.forces import Evaluator  # noqa: E402
from dersim.rod.model import RodModel  # noqa: E402
from dersim.rod.state import RodState  # noqa: E402
from dersim.solvers import solve  # noqa: E402
from dersim.solvers.relax import RelaxOptions, relax_model  # noqa: E402
from dersim.solvers.stability import assess  # noqa: E402
from dersim.solvers.stiffness import jacobian  # noqa: E402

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
            it, sec, r = relax_once(scene, n)
            steps.append(it)
            worst = max(worst, it)
            flag = "" if r.converged else " NOT converged"
            cells.append(f"{it} / {1e3 * sec:.1f} ms{flag}")
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {steps[-1] / steps[0]:.2f} |")
        print(lines[-1], flush=True)
    return lines + ["", f"Largest step count anywhere: {worst}."]


def spectrum_table() -> list[str]:
    lines = ["| N | lowest | highest | condition number | with the full load bound: lowest | highest | condition |",
             "|---|---|---|---|---|---|---|"]
    scene = scenes()["default scene"]
    for n in (25, 50, 100, 200):
        _, _, r = relax_once(scene, n)
        model = RodModel.build([scene], n)
        K = -jacobian(Evaluator(model), r.state.q[None])[0]
        row = [str(n)]
        for weight in (RelaxOptions().mass_load, 1.0):
            w = 1.0 / np.sqrt(model.masses(load_weight=weight)[0].reshape(-1))
            vals = np.linalg.eigvals(K * w[:, None] * w[None, :]).real
            row += [f"{vals.min():.4f}", f"{vals.max():.3f}", f"{vals.max() / vals.min():.1f}"]
        lines.append("| " + " | ".join(row) + " |")
        print(lines[-1], flush=True)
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


def newton_table() -> list[str]:
    scene = scenes()["default scene"]
    lines = ["| N | dr: steps | dr: solver [ms] | newton: steps | newton: solver [ms] | newton / dr | "
             "relative difference in Mbar |", "|---|---|---|---|---|---|---|"]
    for n in (50, 100, 200):
        a = solve(scene, n, tol=TOL, check_stability=False)
        b = solve(scene, n, method="newton", tol=TOL, check_stability=False)
        ta = sum(s.wall_time_s for s in a.stages if s.name == "relaxation")
        tb = sum(s.wall_time_s for s in b.stages if s.name in ("newton", "relaxation"))
        lines.append(f"| {n} | {a.iterations} | {1e3 * ta:.1f} | {b.iterations} | {1e3 * tb:.1f} | {tb / ta:.0f} | "
                     f"{abs(a.root_bending_moment / b.root_bending_moment - 1):.1e} |")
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
    singles = batch[::50]
    t0 = time.perf_counter()
    for sc in singles:
        relax_model(RodModel.build([sc], n), RodState.straight(sc, n).q[None], opts)
    t_single = (time.perf_counter() - t0) / len(singles)
    per_rod = t_batch / count
    line = (f"| {count} rods, N = {n} | {t_batch:.2f} s in one batch ({1e3 * per_rod:.2f} ms per rod, "
            f"{int(steps.mean())} steps on average, all converged: {all(o.status.converged for o in run)}) | "
            f"{1e3 * t_single:.2f} ms per rod one at a time ({len(singles)} rods) | {t_single / per_rod:.2f} |")
    print(line, flush=True)
    return ["| batch | in one launch | one at a time | ratio |", "|---|---|---|---|", line]


def stability_table() -> list[str]:
    lines = ["| scene | N | method | verdict | lowest eigenvalue | time [ms] |", "|---|---|---|---|---|---|"]
    sc = scenes()
    picks = [("default scene", 100), ("default scene", 400), ("default scene", 1000), ("cantilever, W = 3", 100),
             ("cantilever, W = 3", 400)]
    for name, n in picks:
        r = solve(sc[name], n, tol=TOL)
        sec = sum(s.wall_time_s for s in r.stages if s.name == "stability")
        st = r.stability
        lines.append(f"| {name} | {n} | {st.method} | {'stable' if st.stable else 'unstable'} | "
                     f"{st.lowest_eigenvalue:.4f} | {1e3 * sec:.1f} |")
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
            "`method=\"dr\"` with its defaults; every cell converged unless it says otherwise.", ""],
         step_table(sc)),
        ("## Why the steps do not grow: the spectrum of the mass-scaled stiffness", [
            "Eigenvalues of `M^-1/2 K M^-1/2` at the default scene's equilibrium, `K = -dG/dq` formed by central",
            "differences (`solvers.stiffness.jacobian`), with the relaxation's masses (the elastic diagonal",
            f"`l (EI)_k` plus {RelaxOptions().mass_load:g} of the loads' bound) and with the full Gershgorin bound.",
            "In node coordinates (the previous design) the condition number was 4.6e7, 7.4e8 and 1.2e10 at",
            "N = 25, 50, 100: it grew like N^4 / lambda.", ""],
         spectrum_table()),
        ("## Damping: FIRE, kinetic, viscous", [
            "Steps to `tol = 1e-6` at N = 100 (cap 20,000). Kinetic damping zeroes the velocities at each peak of",
            "the kinetic energy; viscous damping `v' = a - c v` is shown with a fixed `c` and with the critical `c`",
            "of the slowest mode, computed from the spectrum beforehand (the best a fixed constant can do, and",
            "not available before the solve). The flow is a follower load: its stiffness is not symmetric, the",
            "pseudo-time motion is not a descent of any energy, and a fixed damping can leave it circling the",
            "equilibrium; FIRE stops and restarts the motion whenever it turns uphill (`G . v < 0`).", ""],
         damping_table(sc)),
        ("## The loads' share in the masses", [
            "Steps to `tol = 1e-6` at N = 100 for the weight of the loads' Gershgorin bound in the masses",
            "(`RelaxOptions.mass_load`); 1 makes `dt = 1` stable for every mode by construction, smaller weights",
            "leave the stability of the step to FIRE's step control.", ""],
         mass_table(sc)),
        ("## The residual's float64 floor", [
            "Asked for `tol = 1e-17`, below any floor, the relaxation stops when its residual falls below its own",
            "estimate of the floor (`rod.forces`: `4 eps ((N + 1) |M_i| + |elastic moment|)` over the load scale),",
            "with status `floor`. The last column is where the residual really stalls: the lowest it reaches in",
            "3,000 steps with that stop switched off (restarting FIRE every 100 steps).", ""],
         floor_table()),
        ("## The relaxation against Newton (same discrete equations)", [
            f"The default scene from the straight rod to `tol = {TOL:g}`, without the stability check; Newton's",
            "steps are those of every level of its coarse-to-fine ladder (each one a dense Jacobian of 6N force",
            "evaluations in one launch and a dense solve).", ""],
         newton_table()),
        ("## Batching", [
            "The default scene at 1,000 incidences psi0 relaxed in one launch (one thread per rod), against one",
            "launch per rod (every 50th of them); the relaxation alone.", ""],
         batch_table()),
        ("## The stability check", [
            "Its method and cost on a converged equilibrium (`solvers.stability`).", ""],
         stability_table()),
    ]
    body = []
    for title, intro, lines in sections:
        body += [title, "", *intro, *lines, ""]
    head = [
        "# The solvers, measured",
        "",
        f"Written by `benchmarks/bench_relaxation.py` on {machine()}. docs/architecture.md describes the",
        "solvers; this page holds the measurements behind their design.",
        "",
    ]
    text = "\n".join(head + body)
    write_doc("solvers.md", text)
    print(text)


if __name__ == "__main__":
    main()
