"""Continuation at speed: what a branch of equilibria costs, where the time goes, against N.

Run: ``.venv/bin/python benchmarks/bench_branch.py`` (about four minutes on two cores). Prints
markdown tables and writes them to ``docs/benchmarks-branch.md``, with the machine they ran on.

Two branches of ``dersim.branch.continuation`` with ``ds_max = 0.3, max_points = 200``:

* the upright column ``Scene(RodParams(lam=0.25, eta=1.0), 0.0, (LoadBody.weight(0.0),))`` in ``W``
  from 0 to -60 (the straight column through its branch points);
* the cattail ``CASES["cattail"].scene(twist_deg=120.0, psi0_deg=0.0)`` in ``psi0_deg`` from 0 to 180
  (through two folds).

1. At N = 100: the whole time, the time per point, the events and their values, and the same
   branch with ``detect=False`` (no stability verdicts, no events): what detection costs.
2. One more run with timers put around the continuation's parts (the start equilibrium, the
   corrector, the tangent, the stability verdict at each point, locating events, measuring the
   points) and counters on the stiffness's products (``Stiffness.matvec``/``rmatvec``: GMRES, the
   Python eigensolver, dense assemblies; and the products of a block-Krylov iteration run inside
   one Warp launch).
3. The same branches at N = 50, 100, 200, 400: points per second.
4. A cProfile of the N = 100 branches (and, shorter, of the N = 400 ones): the dersim functions
   with the largest cumulative time.

Times come from ``time.perf_counter`` around ``continuation``, after a warm-up that compiles the
kernels; medians of repeats at N = 100, the two settings of ``detect`` alternating.
"""

from __future__ import annotations

import cProfile
import importlib
import math
import pstats
import statistics
import time
from collections import defaultdict
from contextlib import contextmanager

import numpy as np
from _docs import machine, write_doc

from dersim import LoadBody, RodParams, Scene
from dersim.branch import continuation
from dersim.cases import CASES
from dersim.solvers.stiffness import Stiffness

# The module (``dersim.branch`` exports its function under the same name).
cont = importlib.import_module("dersim.branch.continuation")

OPTIONS = dict(ds_max=0.3, max_points=200)
N_MAIN = 100
NS = (50, 100, 200, 400)
REPEATS = 5  # at N_MAIN
SCALE_REPEATS = {50: 3, 200: 3, 400: 1}  # at the other N (a branch at N = 400 takes about a minute)
PROFILE_ROWS = 12


def branches() -> dict:
    return {
        "column": dict(scene=Scene(RodParams(lam=0.25, eta=1.0), 0.0, (LoadBody.weight(0.0),)), param="W", to=-60.0),
        "cattail": dict(scene=CASES["cattail"].scene(twist_deg=120.0, psi0_deg=0.0), param="psi0_deg", to=180.0),
    }


def run(spec, n, *, detect=True):
    """One branch: ``(branch, seconds, times of each point's arrival)``."""
    stamps = []
    t0 = time.perf_counter()
    b = continuation(spec["scene"], spec["param"], spec["to"], n=n, detect=detect,
                     on_point=lambda pt: stamps.append(time.perf_counter()), **OPTIONS)
    return b, time.perf_counter() - t0, np.array(stamps) - t0


def per_second(b, stamps) -> float:
    """Points per second after the first point (the start equilibrium left out)."""
    return (len(b.points) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else math.nan


# --- references for the column's branch points ---------------------------------------------------

def heavy_column_loads(upto: float) -> list[float]:
    """The continuum's critical weights of a clamped-free column under its own weight,
    ``theta'' + W (1 - s) theta = 0``, ``theta(0) = 0``, ``theta'(1) = 0``: with ``x = 1 - s`` an Airy
    equation, so ``theta = Bi'(0) Ai(-W^(1/3) x) - Ai'(0) Bi(-W^(1/3) x)`` and ``theta(x = 1) = 0``."""
    from scipy.optimize import brentq
    from scipy.special import airy

    _, aip0, _, bip0 = airy(0.0)

    def f(w):
        ai, _, bi, _ = airy(-w ** (1.0 / 3.0))
        return bip0 * ai - aip0 * bi

    grid = np.linspace(0.5, upto, 4000)
    vals = [f(w) for w in grid]
    return [brentq(f, a, b, xtol=1e-13) for a, b, fa, fb in zip(grid, grid[1:], vals, vals[1:]) if fa * fb < 0]


def column_references(lam: float, upto: float) -> list[tuple[float, str]]:
    """Critical ``|W|`` in the easy plane (``(EI)_y``) and the stiff one (``(EI)_x = (EI)_y / lam``)."""
    easy = heavy_column_loads(upto)
    out = [(w, f"mode {k + 1}, bending about e_y") for k, w in enumerate(easy)]
    out += [(w / lam, f"mode {k + 1}, bending about e_x") for k, w in enumerate(easy) if w / lam <= upto]
    return sorted(out)


# --- the timers --------------------------------------------------------------------------------

class Phases:
    """Wall time and stiffness products of the outermost wrapped call (a wrapped call inside another
    belongs to the outer one); the products outside every phase go to ``"the rest"``."""

    def __init__(self):
        self.seconds = defaultdict(float)
        self.products = defaultdict(int)
        self.product_seconds = defaultdict(float)
        self.kernel_products = defaultdict(int)
        self._current = None

    def phase(self, label, f):
        def timed(*args, **kwargs):
            if self._current is not None:
                return f(*args, **kwargs)
            self._current = label
            t0 = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                self.seconds[label] += time.perf_counter() - t0
                self._current = None
        return timed

    def counted(self, f):
        def product(obj, V, *args, **kwargs):
            t0 = time.perf_counter()
            try:
                return f(obj, V, *args, **kwargs)
            finally:
                label = self._current or "the rest"
                self.products[label] += int(np.shape(V)[0])
                self.product_seconds[label] += time.perf_counter() - t0
        return product

    def in_kernel(self, f):
        """A block-Krylov iteration run inside one Warp launch: its products (``Spectrum.products``)
        do not pass through ``Stiffness.matvec``."""
        def spectrum(*args, **kwargs):
            out = f(*args, **kwargs)
            self.kernel_products[self._current or "the rest"] += int(out.products)
            return out
        return spectrum

    @contextmanager
    def around(self, phases):
        """``phases``: ``(owner, attribute, label)`` (those the code has); the stiffness's products
        are counted too."""
        phases = [(owner, name, label) for owner, name, label in phases if hasattr(owner, name)]
        saved = [(owner, name, getattr(owner, name)) for owner, name, _ in phases]
        saved += [(Stiffness, name, getattr(Stiffness, name)) for name in ("matvec", "rmatvec")]
        for owner, name, label in phases:
            setattr(owner, name, self.phase(label, getattr(owner, name)))
        for name in ("matvec", "rmatvec"):
            setattr(Stiffness, name, self.counted(getattr(Stiffness, name)))
        for owner, name in KERNEL_SPECTRA:
            if hasattr(owner, name):
                saved.append((owner, name, getattr(owner, name)))
                setattr(owner, name, self.in_kernel(getattr(owner, name)))
        try:
            yield self
        finally:
            for owner, name, f in saved:
                setattr(owner, name, f)


PHASES = [
    (cont, "_start_state", "start equilibrium (relaxation, stability)"),
    (cont.Continuer, "correct", "corrector (bordered GMRES)"),
    (cont.Continuer, "tangent", "tangent (bordered GMRES)"),
    (cont.Continuer, "stability", "stability verdict at each point"),
    (cont.Continuer, "locate_fold", "locating events"),
    (cont.Continuer, "locate_branch_point", "locating events"),
    (cont, "_event", "locating events"),
    (cont, "measure", "measuring the points"),
]
# Eigensolvers that multiply inside a Warp kernel, where the code has one: (module, function).
KERNEL_SPECTRA = [(importlib.import_module("dersim.solvers.stability"), "low_spectrum_kernel"),
                  (cont, "low_spectrum_kernel")]  # the continuation's own spectra (its events' null vectors)
ORDER = [label for _, _, label in PHASES if label != "locating events"] + ["locating events", "the rest"]
ORDER = list(dict.fromkeys(ORDER))


def instrumented(spec, n):
    """One branch with the phases timed and the products counted; also ``Continuer.products``."""
    made = []
    original = cont.Continuer

    class Recorded(original):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    ph = Phases()
    cont.Continuer = Recorded
    try:
        with ph.around(PHASES):
            b, total, _ = run(spec, n)
    finally:
        cont.Continuer = original
    return b, total, ph, sum(c.products for c in made)


# --- tables ------------------------------------------------------------------------------------

def event_cells(b) -> str:
    if not b.events:
        return "none"
    return ", ".join(f"{e.label} {e.value:.6f}" + (f" (x{e.multiplicity})" if e.multiplicity > 1 else "")
                     for e in b.events)


def main_table(specs) -> tuple[list[str], dict]:
    lines = ["| branch | points | reached | detect: total [s] | per point [ms] | detect=False: total [s] | "
             "per point [ms] | detection costs [s] | events |", "|---|---|---|---|---|---|---|---|---|"]
    got = {}
    for name, spec in specs.items():
        with_d, without = [], []
        for _ in range(REPEATS):
            with_d.append(run(spec, N_MAIN))
            without.append(run(spec, N_MAIN, detect=False))
        td = statistics.median(t for _, t, _ in with_d)
        tn = statistics.median(t for _, t, _ in without)
        b, bn = with_d[0][0], without[0][0]
        got[name] = dict(branch=b, detect_s=td, plain_s=tn, plain=bn, runs=(with_d, without))
        lines.append(f"| {name} | {len(b.points)} ({len(bn.points)}) | {b.points[-1].value:g} | {td:.2f} | "
                     f"{1e3 * td / len(b.points):.1f} | {tn:.2f} | {1e3 * tn / len(bn.points):.1f} | {td - tn:.2f} | "
                     f"{event_cells(b)} |")
        print(lines[-1], flush=True)
    return lines, got


def events_table(got, specs) -> list[str]:
    lines = ["| branch | event | value | unstable modes before -> after | multiplicity | last bracket | "
             "continuum |", "|---|---|---|---|---|---|---|"]
    lam = specs["column"]["scene"].rod.lam
    refs = column_references(lam, abs(specs["column"]["to"]))
    for name, g in got.items():
        for e in g["branch"].events:
            ref = ""
            if name == "column" and e.type == "branch_point":
                w, what = min(refs, key=lambda r: abs(r[0] - abs(e.value)))
                ref = f"{-w:.6f} ({what}; relative difference {abs(abs(e.value) / w - 1):.1e})"
            lines.append(f"| {name} | {e.label} ({e.type.replace('_', ' ')}) | {e.value:.8f} | "
                         f"{e.unstable_before} -> {e.unstable_after} | {e.multiplicity} | "
                         f"{abs(e.bracket[1] - e.bracket[0]):.1e} | {ref} |")
    return lines


def phase_table(specs) -> list[str]:
    lines = ["| branch | part | time [s] | share | products | of them in a Krylov kernel | "
             "time in `Stiffness.matvec` [s] |", "|---|---|---|---|---|---|---|"]
    notes = []
    for name, spec in specs.items():
        b, total, ph, cp = instrumented(spec, N_MAIN)
        ph.seconds["the rest"] = total - sum(ph.seconds.values())
        first = len(lines)
        for label in ORDER:
            if label not in ph.seconds and not ph.products.get(label):
                continue
            both = ph.products[label] + ph.kernel_products[label]
            lines.append(f"| {name} | {label} | {ph.seconds[label]:.2f} | {100 * ph.seconds[label] / total:.0f}% | "
                         f"{both} | {ph.kernel_products[label]} | {ph.product_seconds[label]:.2f} |")
        allp = sum(ph.products.values()) + sum(ph.kernel_products.values())
        matvec = sum(ph.products.values())
        lines.append(f"| {name} | **whole branch** | {total:.2f} | 100% | {allp} | "
                     f"{sum(ph.kernel_products.values())} | {sum(ph.product_seconds.values()):.2f} |")
        notes.append(f"{name}: {allp} products in all, {allp / len(b.points):.0f} per point; through "
                     f"`Stiffness.matvec` {1e6 * sum(ph.product_seconds.values()) / max(matvec, 1):.0f} us a vector "
                     f"(launch and copies included); `Continuer.products` (its own GMRES solves and the events' "
                     f"spectra) says {cp}.")
        print("\n".join(lines[first:]), flush=True)
    return lines + [""] + [f"- {s}" for s in notes]


def scale_table(specs, got) -> list[str]:
    lines = ["| branch | N | runs | points | total [s] | points per second (after the first) | "
             "detect=False: total [s] | points per second | events |", "|---|---|---|---|---|---|---|---|---|"]
    for name, spec in specs.items():
        for n in NS:
            if n == N_MAIN:  # the runs of the first table
                with_d, without = (list(r) for r in got[name]["runs"])
            else:
                with_d, without = [], []
                for _ in range(SCALE_REPEATS[n]):
                    with_d.append(run(spec, n))
                    without.append(run(spec, n, detect=False))
            with_d.sort(key=lambda r: r[1])
            without.sort(key=lambda r: r[1])
            b, t, st = with_d[len(with_d) // 2]
            bn, tn, stn = without[len(without) // 2]
            lines.append(f"| {name} | {n} | {len(with_d)} | {len(b.points)} | {t:.2f} | {per_second(b, st):.0f} | {tn:.2f} | "
                         f"{per_second(bn, stn):.0f} | {event_cells(b)} |")
            print(lines[-1], flush=True)
    return lines


def profile_table(spec, n=N_MAIN, rows_shown=PROFILE_ROWS) -> tuple[list[str], str]:
    pr = cProfile.Profile()
    pr.enable()
    b = continuation(spec["scene"], spec["param"], spec["to"], n=n, **OPTIONS)
    pr.disable()
    st = pstats.Stats(pr)
    total = max(ct for (_, _, fn), (_, _, _, ct, _) in st.stats.items() if fn == "continuation")
    rows = []
    for (path, line, fn), (cc, nc, tt, ct, _) in st.stats.items():
        if "/dersim/" in path and fn != "continuation":
            rows.append((ct, tt, nc, path.split("/dersim/", 1)[1], fn))
    rows.sort(reverse=True)
    lines = ["| function | calls | cumulative [s] | share | own [s] |", "|---|---|---|---|---|"]
    for ct, tt, nc, path, fn in rows[:rows_shown]:
        lines.append(f"| `{path.removesuffix('.py').replace('/', '.')}.{fn}` | {nc} | {ct:.2f} | "
                     f"{100 * ct / total:.0f}% | {tt:.2f} |")
    own = sorted(((tt, path, fn) for (path, _, fn), (_, _, tt, _, _) in st.stats.items()), reverse=True)[:6]
    top = ", ".join(f"`{_short(path)}:{fn}` {tt:.2f} s" for tt, path, fn in own)
    return lines, f"{len(b.points)} points, {total:.2f} s under the profiler; largest own times: {top}."


def _short(path: str) -> str:
    for mark in ("/dersim/", "/site-packages/"):
        if mark in path:
            return path.split(mark, 1)[1]
    return path


def main():
    t_start = time.perf_counter()
    specs = branches()
    for spec in specs.values():  # compile the kernels outside the timings
        warm = dict(spec, to=spec["to"] / 10)
        continuation(warm["scene"], warm["param"], warm["to"], n=20, max_points=30)
    main_lines, got = main_table(specs)
    ev_lines = events_table(got, specs)
    ph_lines = phase_table(specs)
    sc_lines = scale_table(specs, got)
    prof = {name: profile_table(spec) for name, spec in specs.items()}
    prof_large = {name: profile_table(spec, NS[-1], 6) for name, spec in specs.items()}
    col, cat = got["column"]["branch"], got["cattail"]["branch"]
    body = [
        "# Continuation, measured",
        "",
        f"Written by `benchmarks/bench_branch.py` on {machine()}, NumPy {np.__version__}. Every branch is",
        "`dersim.branch.continuation(scene, param, to, n=N, ds_max=0.3, max_points=200)` with its other",
        "defaults (`tol = 1e-9`, `locate_tol = 1e-8`, `ds = 0.05`), from the relaxation's stable state at the",
        "start; times from `perf_counter` around the call, after a warm-up that compiles the kernels.",
        "",
        "- **column**: `Scene(RodParams(lam=0.25, eta=1.0), 0.0, (LoadBody.weight(0.0),))` in `W` from 0 to",
        f"  -60: {len(col.points)} points ({col.reason}).",
        "- **cattail**: `CASES[\"cattail\"].scene(twist_deg=120.0, psi0_deg=0.0)` in `psi0_deg` from 0 to 180:",
        f"  {len(cat.points)} points ({cat.reason}); at `ds_max = 0.3` it needs no more.",
        "",
        f"## At N = {N_MAIN}",
        "",
        f"Medians of {REPEATS} runs. `detect=False` computes no stability verdicts and locates no events; the",
        "difference is what detection costs. Points: with detection (without); a located event adds a",
        "point of its own.",
        "",
        *main_lines,
        "",
        "### The events",
        "",
        "Located by bisection along the arclength to `locate_tol` in the parameter, then interpolated",
        "(`branch.continuation`). For the column the continuum's critical weights of a heavy clamped-free",
        "column come from the Airy functions (the script's `heavy_column_loads`), in the easy plane",
        "(`(EI)_y`) and the stiff one (`(EI)_x = (EI)_y / lambda`, four times the load at `lambda = 0.25`).",
        "",
        *ev_lines,
        "",
        "### Where the time goes",
        "",
        "One more run with timers around the continuation's parts. A part's time includes what it calls",
        "(the locating of an event includes its corrections, tangents and verdicts; the start includes",
        "the relaxation's own stability check), and each product of the stiffness is counted in the",
        "part that asked for it: those through `Stiffness.matvec`/`rmatvec` (GMRES, the Python block",
        "Krylov, dense assemblies) and those of a block-Krylov iteration run inside one Warp launch",
        "(its `Spectrum.products`). `the rest` is the loop itself, the resolution checks and each point's",
        "own move of the model (`RodModel.set_scene`); a corrector's moves of the model are in its row, and",
        "the start's polish and tangent are in the corrector and tangent rows.",
        "",
        *ph_lines,
        "",
        "## Against N",
        "",
        f"The median run of those counted in `runs` (the N = {N_MAIN} row is the first table's; at N = 400 the one",
        "run); points per second",
        "count the points after the first over the time after it (the start equilibrium left out).",
        "",
        *sc_lines,
        "",
        "## Profile",
        "",
        f"cProfile of one branch at N = {N_MAIN} with detection: the dersim functions with the largest cumulative",
        "time (one run, the profiler's own overhead included: not comparable with the medians above).",
        "",
    ]
    for name, (lines, note) in prof.items():
        body += [f"### {name}", "", *lines, "", note, ""]
    body += [f"### At N = {NS[-1]}", "",
             f"The same profile at N = {NS[-1]}, where detection costs most (the table against N).", ""]
    for name, (lines, note) in prof_large.items():
        body += [f"{name}:", "", *lines, "", note, ""]
    text = "\n".join(body)
    write_doc("benchmarks-branch.md", text)
    print(text)
    print(f"[bench_branch: {time.perf_counter() - t_start:.0f} s]")


if __name__ == "__main__":
    main()
