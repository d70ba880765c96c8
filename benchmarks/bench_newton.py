"""Newton-Krylov against the relaxation: steps, operator products and time against N.

Run: ``.venv/bin/python benchmarks/bench_newton.py`` (about three minutes on two cores). Prints
markdown tables and writes them to ``docs/benchmarks-newton.md``, with the machine they ran on:

1. the solvers alone, from the straight rod, on one model per scene and N: ``newton_model`` (Newton
   steps, Krylov products = operator products inside GMRES, wall time) and ``relax_model`` (steps,
   wall time) at ``tol = 1e-6`` and ``1e-10``, for N = 50 ... 10,000 and the ten scenes of
   ``tests/test_verification.py`` (``MUST_SHOW``; the default scene as ``SceneOptions().scene()``);
2. where Newton's time goes (operator products, linearisations, force evaluations, GMRES's own
   arithmetic), from timers put around those functions for three runs;
3. a whole ``solve(scene, 1000, method="newton")`` against ``solve(scene, 1000)`` (model, solver,
   measurement, stability check and what follows from it), and the same as a ``dersim solve``
   process for the default scene.

Times come from ``time.perf_counter`` around the calls, after an untimed call on the same model
(kernels compiled, buffers allocated); each is the median of several repeats, the two methods
alternating so that the machine's load falls on both alike. Ratios are Newton's time over the
relaxation's, from the medians of one run.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from _docs import machine, write_doc

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import dersim.solvers.newton as newton_module  # noqa: E402
from dersim.options import SceneOptions  # noqa: E402
from dersim.rod.forces import Evaluator  # noqa: E402
from dersim.rod.model import RodModel  # noqa: E402
from dersim.rod.state import RodState  # noqa: E402
from dersim.solvers import solve  # noqa: E402
from dersim.solvers.newton import newton_model  # noqa: E402
from dersim.solvers.relax import RelaxOptions, relax_model  # noqa: E402
from dersim.solvers.stiffness import Stiffness  # noqa: E402
from test_verification import MUST_SHOW  # noqa: E402

NS = (50, 100, 200, 400, 1000, 2000, 5000, 10000)
TOLS = (1e-6, 1e-10)
WHOLE_N = 1000
WHOLE_REPEATS = 5
CLI_REPEATS = 5
LIMIT = 5.0  # the design's bound on a whole Newton solve over a whole default one at N = 1000
SPLIT = (("default", 100), ("default", 1000), ("default", 10000), ("cattail", 100), ("cattail", 1000),
         ("cattail", 10000))
SPLIT_TOL = 1e-10
SPLIT_REPEATS = 5


def repeats(n: int) -> int:
    return 7 if n <= 400 else 5 if n <= 1000 else 3


def scenes() -> dict:
    out = {"default": SceneOptions().scene()}
    out.update({name: sc for name, sc in MUST_SHOW.items() if name != "default"})
    return out


def ms(seconds: float) -> str:
    v = 1e3 * seconds
    return f"{v:.1f}" if v < 100 else f"{v:.0f}"


def flag(status) -> str:
    return "" if status.value == "converged" else f" ({status.value})"


def measure_pair(scene, n: int, tol: float) -> dict:
    """Newton and the relaxation from the straight rod on one model: counts and median seconds."""
    model = RodModel.build([scene], n)
    q0 = RodState.straight(scene, n).q[None]
    opts = RelaxOptions(tol=tol)
    newton_model(model, q0, tol=tol)  # untimed: the evaluator's buffers, the first linearisation
    relax_model(model, q0, opts)
    tn, tr = [], []
    for _ in range(repeats(n)):
        t0 = time.perf_counter()
        o = newton_model(model, q0, tol=tol)[0]
        tn.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        r = relax_model(model, q0, opts)[0]
        tr.append(time.perf_counter() - t0)
    return dict(steps=o.newton_steps, products=o.krylov_steps, newton_s=statistics.median(tn), newton=o.status,
                relax_steps=r.iterations, relax_s=statistics.median(tr), relax=r.status,
                ratio=statistics.median(tn) / statistics.median(tr))


def solver_runs(sc) -> dict:
    runs = {}
    for tol in TOLS:
        for name, scene in sc.items():
            for n in NS:
                runs[tol, name, n] = m = measure_pair(scene, n, tol)
                print(f"tol {tol:g} {name} N = {n}: Newton {m['steps']} steps, {m['products']} products, "
                      f"{ms(m['newton_s'])} ms{flag(m['newton'])}; relaxation {m['relax_steps']} steps, "
                      f"{ms(m['relax_s'])} ms{flag(m['relax'])}; ratio {m['ratio']:.2f}", flush=True)
    return runs


def default_table(runs) -> list[str]:
    lines = ["| tol | N | Newton steps | Krylov products | per step | Newton [ms] | relaxation steps | "
             "relaxation [ms] | Newton / relaxation |", "|---|---|---|---|---|---|---|---|---|"]
    for tol in TOLS:
        for n in NS:
            m = runs[tol, "default", n]
            lines.append(f"| {tol:g} | {n} | {m['steps']}{flag(m['newton'])} | {m['products']} | "
                         f"{m['products'] / max(m['steps'], 1):.1f} | {ms(m['newton_s'])} | "
                         f"{m['relax_steps']}{flag(m['relax'])} | {ms(m['relax_s'])} | {m['ratio']:.2f} |")
    return lines


def count_table(runs, sc) -> list[str]:
    lines = ["| scene | " + " | ".join(f"N = {n}" for n in NS) + " |", "|---|" + "---|" * len(NS)]
    for name in sc:
        cells = []
        for n in NS:
            a, b = runs[TOLS[0], name, n], runs[TOLS[1], name, n]
            cells.append(f"{a['steps']}/{a['products']}{flag(a['newton'])}; "
                         f"{b['steps']}/{b['products']}{flag(b['newton'])}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def time_table(runs, sc, tol) -> list[str]:
    lines = ["| scene | " + " | ".join(f"N = {n}" for n in NS) + " |", "|---|" + "---|" * len(NS)]
    for name in sc:
        cells = []
        for n in NS:
            m = runs[tol, name, n]
            cells.append(f"{ms(m['newton_s'])} / {ms(m['relax_s'])}{flag(m['relax'])} ({m['ratio']:.2f})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    meds = [statistics.median(runs[tol, name, n]["ratio"] for name in sc) for n in NS]
    lines.append("| median ratio | " + " | ".join(f"{r:.2f}" for r in meds) + " |")
    return lines


class Split:
    """Exclusive wall time of the functions it wraps (a wrapped call inside another is taken out of
    the outer one's time) and the vectors multiplied by the stiffness."""

    def __init__(self):
        self.seconds = defaultdict(float)
        self.products = 0
        self._stack = []

    def wrap(self, label, f, count=False):
        def timed(*args, **kwargs):
            if count:
                self.products += int(args[1].shape[0])
            t0 = time.perf_counter()
            self._stack.append(0.0)
            try:
                return f(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                inner = self._stack.pop()
                self.seconds[label] += dt - inner
                if self._stack:
                    self._stack[-1] += dt
        return timed

    @contextmanager
    def around(self, targets):
        """``targets``: ``(owner, attribute, label, count)``; the originals come back on exit."""
        saved = [(owner, name, getattr(owner, name)) for owner, name, _, _ in targets]
        for (owner, name, label, count), (_, _, f) in zip(targets, saved):
            setattr(owner, name, self.wrap(label, f, count))
        try:
            yield self
        finally:
            for owner, name, f in saved:
                setattr(owner, name, f)


NEWTON_PARTS = ("operator products", "linearisations", "operator set-up", "force evaluations", "GMRES's own work")


def split_table(sc) -> list[str]:
    lines = ["| scene | N | Newton [ms] | " + " | ".join(NEWTON_PARTS) + " | the rest (Newton's Python) | "
             "per product [us] |", "|---|---|---|" + "---|" * (len(NEWTON_PARTS) + 2)]
    for name, n in SPLIT:
        scene = sc[name]
        model = RodModel.build([scene], n)
        q0 = RodState.straight(scene, n).q[None]
        newton_model(model, q0, tol=SPLIT_TOL)
        split = Split()
        targets = [(Stiffness, "matvec", "operator products", True), (Stiffness, "rmatvec", "operator products", True),
                   (Stiffness, "update", "linearisations", False), (Stiffness, "__init__", "operator set-up", False),
                   (Evaluator, "__call__", "force evaluations", False),
                   (newton_module, "gmres", "GMRES's own work", False)]
        walls = []
        with split.around(targets):
            for _ in range(SPLIT_REPEATS):
                t0 = time.perf_counter()
                o = newton_model(model, q0, tol=SPLIT_TOL)[0]
                walls.append(time.perf_counter() - t0)
        total = sum(walls)
        parts = [split.seconds[p] for p in NEWTON_PARTS]
        cells = [f"{100 * v / total:.0f}%" for v in parts] + [f"{100 * (total - sum(parts)) / total:.0f}%"]
        per = 1e6 * split.seconds["operator products"] / max(split.products, 1)
        lines.append(f"| {name} | {n} | {ms(sorted(walls)[len(walls) // 2])} | " + " | ".join(cells) + f" | {per:.0f} |")
        print(lines[-1], f"({o.newton_steps} steps, {split.products // SPLIT_REPEATS} products)", flush=True)
    return lines


def stages(r) -> str:
    return " + ".join(f"{s.name} {ms(s.wall_time_s)}" for s in r.stages if s.name != "model")


def whole_runs(sc) -> tuple[list[str], list[float]]:
    lines = ["| scene | default: wall [ms] | its stages [ms] | newton: wall [ms] | its stages [ms] | "
             "newton / default | stable (default, newton) | Mbar (default, newton) |",
             "|---|---|---|---|---|---|---|---|"]
    ratios = []
    for name, scene in sc.items():
        solve(scene, WHOLE_N)  # untimed: a model of this size in the pool, the operators' buffers
        solve(scene, WHOLE_N, method="newton")
        runs = {"dr": [], "newton": []}
        for _ in range(WHOLE_REPEATS):
            for method in ("dr", "newton"):
                t0 = time.perf_counter()
                r = solve(scene, WHOLE_N, method=method)
                runs[method].append((time.perf_counter() - t0, r))
        med = {}
        for method, got in runs.items():
            got.sort(key=lambda x: x[0])
            med[method] = got[len(got) // 2]
        (ta, a), (tb, b) = med["dr"], med["newton"]
        ratios.append(tb / ta)
        lines.append(f"| {name} | {ms(ta)} | {stages(a)} | {ms(tb)} | {stages(b)} | {tb / ta:.2f} | "
                     f"{a.stable}, {b.stable} | {a.root_bending_moment:.6f}, {b.root_bending_moment:.6f} |")
        print(lines[-1], flush=True)
    return lines, ratios


def cli_runs() -> list[str]:
    exe = Path(sys.executable).with_name("dersim")
    lines = [f"| command | wall [s], median of {CLI_REPEATS} |", "|---|---|"]
    times = {}
    cmds = {method: [str(exe), "solve", "--n", str(WHOLE_N), "--method", method] for method in ("dr", "newton")}
    got = {method: [] for method in cmds}
    for cmd in cmds.values():
        subprocess.run(cmd, check=True, capture_output=True)  # untimed: the page cache, Warp's kernel cache
    for _ in range(CLI_REPEATS):
        for method, cmd in cmds.items():
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            got[method].append(time.perf_counter() - t0)
    for method in cmds:
        times[method] = statistics.median(got[method])
        lines.append(f"| `dersim solve --n {WHOLE_N} --method {method}` | {times[method]:.2f} |")
        print(lines[-1], flush=True)
    lines.append(f"| newton / dr | {times['newton'] / times['dr']:.2f} |")
    return lines


def main():
    t_start = time.perf_counter()
    sc = scenes()
    for scene in sc.values():  # compile every kernel the solvers and the stability check use
        solve(scene, 20, tol=1e-3)
        solve(scene, 40, method="newton", tol=1e-3)
    runs = solver_runs(sc)
    split = split_table(sc)
    whole, ratios = whole_runs(sc)
    cli = cli_runs()
    per_step = [runs[tol, name, n]["products"] / max(runs[tol, name, n]["steps"], 1)
                for tol in TOLS for name in sc for n in NS]
    steps = [runs[tol, name, n]["steps"] for tol in TOLS for name in sc for n in NS]
    products = [runs[tol, name, n]["products"] for tol in TOLS for name in sc for n in NS]
    not_conv = [f"{name} N = {n} tol {tol:g} ({which})" for tol in TOLS for name in sc for n in NS
                for which in ("newton", "relax") if not runs[tol, name, n][which].converged]
    worst = max(ratios)
    verdict = (f"every scene is within the bound (largest ratio {worst:.2f}, median {statistics.median(ratios):.2f})"
               if worst <= LIMIT else f"the bound is exceeded (largest ratio {worst:.2f})")
    body = [
        "# Newton-Krylov against the relaxation",
        "",
        f"Written by `benchmarks/bench_newton.py` on {machine()}, NumPy {np.__version__}. Both solvers run",
        "on the CPU (Warp kernels, one thread per rod); the machine is shared, so times are medians of",
        "repeats (7 up to N = 400, 5 at N = 1000, 3 above) and the ratios compare medians of one run.",
        "",
        "## The solvers alone, from the straight rod",
        "",
        "`newton_model(model, q0, tol=tol)` and `relax_model(model, q0, RelaxOptions(tol=tol))` on one",
        "`RodModel.build([scene], N)` from `RodState.straight(scene, N).q[None]`, after an untimed call of",
        "each on the same model. Newton steps are those of `Outcome.newton_steps`; Krylov products are",
        "`Outcome.krylov_steps` (GMRES steps, one product with the exact stiffness each); the line search's",
        "force evaluations and the linearisations are not counted in them. A status other than",
        "converged is written after the number (`floor`: the residual reached its float64 floor, above",
        "the tolerance asked).",
        "",
        "### The default scene (`SceneOptions().scene()`)",
        "",
        *default_table(runs),
        "",
        "### Newton steps / Krylov products, every scene (tol = 1e-6; tol = 1e-10)",
        "",
        *count_table(runs, sc),
        "",
        f"Over all {len(steps)} runs: {min(steps)}-{max(steps)} Newton steps, {min(products)}-{max(products)} Krylov "
        f"products, {min(per_step):.1f}-{max(per_step):.1f} products per step.",
        "",
    ]
    for tol in TOLS:
        body += [f"### Time, tol = {tol:g}: Newton [ms] / relaxation [ms] (Newton / relaxation)", "",
                 *time_table(runs, sc, tol), ""]
    body += [
        "Runs that did not converge: " + (", ".join(not_conv) if not_conv else "none") + ".",
        "",
        "## Where Newton's time goes",
        "",
        f"{SPLIT_REPEATS} `newton_model` runs to `tol = {SPLIT_TOL:g}` from the straight rod (after an untimed one), timers",
        "around `Stiffness.matvec`/`rmatvec` (the products: one recorded launch each, the vectors copied in",
        "and out), `Stiffness.update` (the linearisation at a new state), `Stiffness.__init__` (buffers and",
        "recorded launches, once per `newton_model` call), `Evaluator.__call__` (the residual and the line",
        "search's trial states) and `gmres` (its Gram-Schmidt, rotations and small solves, the products",
        "taken out). Each share is of the runs' summed wall time (the column before: their median), a wrapped call",
        "inside another counted once, in the inner one.",
        "",
        *split,
        "",
        f"## A whole solve at N = {WHOLE_N}",
        "",
        f"`solve(scene, {WHOLE_N}, method=\"newton\")` against `solve(scene, {WHOLE_N})` (the relaxation), both at",
        "the default `tol = 1e-6` with the stability check: solver, measurement of the result,",
        "stability verdict and, where the first equilibrium is unstable, the escape along its unstable",
        "mode and a second verdict (the stages; the model's, a lent one, left out). Wall time from",
        "`perf_counter` around `solve`, median of",
        f"{WHOLE_REPEATS} after an untimed call; the stages are those of the median run.",
        "",
        *whole,
        "",
        f"Newton-Krylov is meant to cost at most {LIMIT:g} times the default method at N = {WHOLE_N}: "
        f"{verdict}.",
        "",
        "As a process (`dersim solve`, the default scene, Python and Warp start-up included, kernels from",
        "Warp's cache; the two commands alternating):",
        "",
        *cli,
        "",
    ]
    text = "\n".join(body)
    write_doc("benchmarks-newton.md", text)
    print(text)
    print(f"[bench_newton: {time.perf_counter() - t_start:.0f} s]")


if __name__ == "__main__":
    main()
