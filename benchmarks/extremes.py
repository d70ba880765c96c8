"""Trust at the extremes: convergence far from the paper's cases, unstable states counted against
closed forms, the resolution limit, and the size of a solve up to N = 100,000.

Run: ``.venv/bin/python benchmarks/extremes.py`` (about 4 minutes). Writes ``docs/stability.md``.

The extremes matrix: around the default scene (upright ribbon,
lambda = 0.0022, eta = 0.675, tau0 = 360 deg, W = -1.93, C_Y = 30, N = 100) each parameter in
turn takes a range of values, and a few corners combine the hardest ones. Every cell is
solved by the discrete rod (the relaxation, the default method, with its stability check) and by the BVP;
the table gives convergence, residual, iterations, time, stability and the relative difference
from the BVP where both converged. Writes ``docs/stability.md``.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import numpy as np
from _docs import machine, write_doc

from dersim.buckling import critical_weight, greenhill_sequence
from dersim.buckling.critical import _first_weights
from dersim.loads import AeroLaw, LoadAero, LoadBody, LoadTipForce
from dersim.params import RodParams
from dersim.rod import model as resolution
from dersim.rod.model import RodModel
from dersim.rod.state import RodState
from dersim.solvers.bvp import critical_weight_bvp
from dersim.solvers import stability
from dersim.solvers.stability import assess
from dersim.scene import Scene
from dersim.solvers import solve
from dersim.solvers.bvp import solve_bvp

BASE = dict(cauchy=30.0, twist=360.0, lam=0.0022, eta=0.675, W=-1.93, n=100)
AXES = {
    "cauchy": [0.0, 1.0, 30.0, 300.0, 1000.0],
    "twist": [0.0, 720.0, 1440.0],
    "lam": [0.001, 0.0022, 0.16, 1.0],
    "eta": [0.1, 1.0, 13.3, 20.0],
    "W": [-20.0, -7.5, -1.93, 0.0, 20.0, 100.0],
    "n": [4, 12, 100, 1000],
}
CORNERS = [
    dict(lam=0.001, twist=1440.0, cauchy=1000.0),
    dict(eta=20.0, W=-7.5, cauchy=0.0),
    dict(lam=0.001, W=100.0, cauchy=1000.0, n=12),
    dict(lam=1.0, W=-20.0, cauchy=300.0),
]


def state_error_table() -> list[str]:
    """``e_state / |dy|`` on the ten scenes of docs/solvers.md at two residual tolerances."""
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1] / "tests"))
    from test_verification import MUST_SHOW

    from dersim.solvers import stability as st
    from dersim.solvers.krylov import gmres
    from dersim.solvers.stiffness import Stiffness

    lines = ["| scene | tol | scaled residual abs(g) | Newton correction abs(dy) | e_state (measured) | e_state / abs(dy) |",
             "|---|---|---|---|---|---|"]
    worst = 0.0
    for name, sc in MUST_SHOW.items():
        for tol in (1e-6, 1e-9):
            r = solve(sc, 100, tol=tol, check_stability=False)
            model = RodModel.build([sc], 100)
            op = Stiffness(model, r.state.q[None])
            D = op.diagonal.reshape(1, -1)
            dq = gmres(op.matvec, op.G.reshape(1, -1), precond=D, tol=1e-6, maxiter=60).x[0]
            dy = float(np.linalg.norm(dq * np.sqrt(D[0])))
            g = float(np.linalg.norm(op.G.reshape(-1) / np.sqrt(D[0])))
            v = st.assess(model, r.state.q[None], dense=False)[0]
            w = 1.0 / np.sqrt(op.diagonal.reshape(1, -1))
            vecs = v.modes.reshape(1, -1, w.shape[1]) / w[:, None, :]
            vecs = vecs / np.linalg.norm(vecs, axis=2, keepdims=True)
            e = float(st._state_error(model, op, np.array([0]), w, vecs, [0])[0])
            ratio = e / dy if dy > 0 else 0.0
            worst = max(worst, ratio)
            lines.append(f"| {name} | {tol:g} | {g:.1e} | {dy:.1e} | {e:.1e} | {ratio:.2f} |")
            print(lines[-1], flush=True)
    return lines + ["", f"Largest ratio: {worst:.2f} (the bound uses 10)."]


def neutral_table() -> list[str]:
    rod = RodParams(lam=1.0, eta=0.667, section="circular")
    lines = ["| W | tol | verdict | unstable | neutral | lowest eigenvalue | tolerance |", "|---|---|---|---|---|---|---|"]
    for W in (-7.9, -8.0, -8.5, -10.0):
        for tol in (1e-6, 1e-10):
            r = solve(Scene(rod, 0.0, (LoadBody.weight(W),)), 100, tol=tol)
            s_ = r.stability
            lines.append(f"| {W:g} | {tol:g} | {s_.words().split(' [')[0]} | {s_.unstable_modes} | {s_.neutral_modes} | "
                         f"{s_.lowest_eigenvalue:.2e} | {s_.tolerance:.1e} |")
            print(lines[-1], flush=True)
    return lines


def make_scene(p) -> Scene:
    loads = []
    if p["W"] != 0.0:
        loads.append(LoadBody.weight(p["W"]))
    if p["cauchy"] > 0.0:
        loads.append(LoadAero(p["cauchy"], AeroLaw.ribbon()))
    return Scene(RodParams(lam=p["lam"], eta=p["eta"], twist_deg=p["twist"], section="ribbon"), 0.0, tuple(loads))


def cell(p) -> str:
    scene = make_scene(p)
    label = ", ".join(f"{k}={v:g}" for k, v in p.items() if BASE[k] != v) or "base"
    t0 = time.perf_counter()
    try:
        r = solve(scene, int(p["n"]), tol=1e-8)
    except ValueError as exc:  # refused before solving: the rod cannot resolve the scene
        return f"| {label} | refused: {exc} | | | | | | | | | | |"
    t_rod = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = solve_bvp(scene, tol=1e-8)
    t_bvp = time.perf_counter() - t0
    stable = r.stable
    if r.converged and ref.converged:
        dm = abs(r.root_bending_moment - ref.root_bending_moment) / max(abs(ref.root_bending_moment), 1e-12)
        dd = abs(r.drag - ref.drag) / abs(ref.drag) if ref.drag else 0.0
        diff = f"{dm:.1e} / {dd:.1e}"
        if dm > 1e-2:
            diff += " (other branch?)" if "unstable" in r.reason else ""
    else:
        diff = "-"
    reason = r.reason.replace("|", "/")
    bvp_state = "yes" if ref.converged else "no: " + ref.reason.replace("|", "/")[:60]
    return (f"| {label} | {'yes' if r.converged else 'NO'} | {r.residual:.1e} | {r.iterations} | {t_rod:.2f} | "
            f"{stable} | {r.root_bending_moment:.5f} | {r.drag:.5f} | {bvp_state} | {t_bvp:.2f} | {diff} | {reason[:120]} |")


def unstable_table() -> list[str]:
    """Straight states past their critical loads: the unstable modes counted against the closed form,
    and the state the solver returns."""
    rod = RodParams(lam=0.25, eta=1.0)
    euler = np.sort(np.concatenate([(2 * np.arange(1, 4) - 1) ** 2 * np.pi**2 / 4 * ei for ei in (1.0, 4.0)]))
    green = np.sort(np.concatenate([greenhill_sequence(3) * ei for ei in (1.0, 4.0)]))
    ribbon = RodParams(lam=0.0022, eta=0.675, twist_deg=360.0)
    w = critical_weight(ribbon, 100).critical_weights
    cases = [(f"tip force P = {P:g} (Euler loads {', '.join(f'{e:.3g}' for e in euler[:3])})",
              Scene(rod, loads=(LoadTipForce((0.0, 0.0, -P)),)), int(np.sum(euler < P))) for P in (1.5, 5.0, 15.0, 30.0)]
    cases += [(f"weight W = {W:g} (Greenhill {', '.join(f'{g:.3g}' for g in green[:3])})",
               Scene(rod, loads=(LoadBody.weight(-W),)), int(np.sum(green < W))) for W in (5.0, 20.0, 40.0, 70.0)]
    cases += [(f"ribbon, 360 deg, W = {W:.4g} (critical {w[0]:.4g}, {w[1]:.4g}, {w[2]:.4g})",
               Scene(ribbon, loads=(LoadBody.weight(-W),)), int(np.sum(w < W)))
              for W in (0.9 * w[0], 0.5 * (w[0] + w[1]), 0.5 * (w[1] + w[2]))]
    lines = ["| straight state | closed form: unstable modes | found | method | returned: stable | tip | time [ms] |",
             "|---|---|---|---|---|---|---|"]
    for label, scene, expected in cases:
        found = assess(RodModel.build([scene], 100), RodState.straight(scene, 100).q[None])[0]
        t0 = time.perf_counter()
        r = solve(scene, 100, tol=1e-8)
        t = time.perf_counter() - t0
        tip = ", ".join(f"{v:.3f}" for v in r.tip)
        lines.append(f"| {label} | {expected} | {found.unstable_modes} | {found.method.split(' (')[0].split(',')[0]} | "
                     f"{r.stable} | ({tip}) | {1e3 * t:.0f} |")
        print(lines[-1], flush=True)
    return lines


def resolution_table() -> list[str]:
    """Errors against the continuum at a given natural twist per edge, the guard switched off."""
    saved = resolution.MAX_TURN_PER_EDGE_DEG
    resolution.MAX_TURN_PER_EDGE_DEG = 1e9
    lines = ["| tau0 | twist per edge | N | Mbar error | D error | W_cr error |", "|---|---|---|---|---|---|"]
    try:
        for tw in (720.0, 3600.0):
            rod = RodParams(lam=0.0022, eta=0.675, twist_deg=tw)
            scene = Scene(rod, 0.0, (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon())))
            ref = solve_bvp(scene, tol=1e-8)
            wb = critical_weight_bvp(rod)
            for per_edge in (90, 60, 45, 30, 20, 10, 5):
                n = int(round(tw / per_edge))
                r = solve(scene, n, tol=1e-9)
                wn = _first_weights(rod, n, 0.0, None, 1)[0][0]
                lines.append(f"| {tw:g} | {tw / n:g} deg | {n} | "
                             f"{abs(r.root_bending_moment / ref.root_bending_moment - 1):.1e} | "
                             f"{abs(r.drag / ref.drag - 1):.1e} | {abs(wn / wb - 1):.1e} |")
                print(lines[-1], flush=True)
    finally:
        resolution.MAX_TURN_PER_EDGE_DEG = saved
    return lines


SIZE_RUN = """
import json, sys, time
from dersim import AeroLaw, LoadAero, LoadBody, RodParams, Scene
from dersim.solvers import solve

def status(key):
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith(key + ":")) / 1024

n = int(sys.argv[1])
scene = Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=360.0), 0.0, (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon())))
solve(scene, 50)
with open("/proc/self/clear_refs", "w") as fh:  # reset the peak resident size (Linux)
    fh.write("5")
base = status("VmRSS")
t0 = time.perf_counter()
r = solve(scene, n, tol=1e-6)
wall = time.perf_counter() - t0
print(json.dumps(dict(n=n, wall=wall, stages={s.name: s.wall_time_s for s in r.stages}, steps=r.iterations,
                      converged=r.converged, stable=r.stable, method=r.stability.method.split(' (')[0].split(',')[0],
                      peak_mb=status("VmHWM"), base_mb=base, mbar=r.root_bending_moment)))
"""


def size_table() -> list[str]:
    lines = ["| N | wall [s] | relaxation [s] | stability [s] | steps | converged | stable | Mbar | peak memory [MB] | "
             "the solve's own [MB] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for n in (1_000, 10_000, 100_000):
        out = subprocess.run([sys.executable, "-c", SIZE_RUN, str(n)], capture_output=True, text=True, timeout=1200)
        d = json.loads(out.stdout.strip().splitlines()[-1])
        lines.append(f"| {n} | {d['wall']:.2f} | {d['stages'].get('relaxation', math.nan):.2f} | "
                     f"{d['stages'].get('stability', math.nan):.2f} | {d['steps']} | {d['converged']} | {d['stable']} | "
                     f"{d['mbar']:.6f} | {d['peak_mb']:.0f} | {d['peak_mb'] - d['base_mb']:.0f} |")
        print(lines[-1], flush=True)
    refused = subprocess.run([sys.executable, "-m", "dersim.cli", "solve", "--n", "100000000"], capture_output=True,
                             text=True, timeout=600)
    lines += ["", "Asked for N = 100,000,000, `dersim solve` answers at once (exit code "
              f"{refused.returncode}): `{refused.stderr.strip().splitlines()[-1]}`"]
    return lines


def main():
    rows = []
    seen = set()
    cells = [dict(BASE, **{axis: v}) for axis, values in AXES.items() for v in values]
    cells += [dict(BASE, **c) for c in CORNERS]
    for p in cells:
        key = tuple(sorted(p.items()))
        if key in seen:
            continue
        seen.add(key)
        rows.append(cell(p))
        print(rows[-1], flush=True)
    judged = state_error_table()
    neutral = neutral_table()
    unstable = unstable_table()
    res = resolution_table()
    size = size_table()
    text = "\n".join([
        "# Stability at the extremes",
        "",
        f"Written by `benchmarks/extremes.py` on {machine()}.",
        "",
        "## How stability is judged",
        "",
        "The stiffness `K = -dG/dq` (exact to round-off, `solvers.stiffness`) is scaled by the rod's own",
        "elastic diagonal `D = l (EI)`, the plant's stiffness rather than any solver's choice:",
        "`A = D^-1/2 K D^-1/2` has eigenvalue 1 for an unloaded rod and an eigenvalue crosses zero where an",
        "equilibrium loses stability. There are two kinds of verdict, named in every result",
        "(`stability_kind` in the JSON, the same words in the summary):",
        "",
        "* `energy`: conservative loads (weight, a dead tip force). `K` is the Hessian of the total",
        "  potential and the equilibrium is stable when it is a minimum of it: no eigenvalue of `A` below",
        "  zero. The number of unstable modes is the inertia of `A`, which no positive scaling changes",
        "  (Sylvester's law of inertia).",
        "* `divergence`: the flow or a tip moment of fixed direction. `K` is not symmetric and its complex",
        "  eigenvalues depend on the inertia a dynamics would give the plant, which a static model does not",
        "  have. What does not depend on it is a real eigenvalue crossing zero (`det K` changing sign): the",
        "  verdict counts the real eigenvalues of `A` below zero and gives the sign of `det K`. Flutter, a",
        "  complex pair crossing into the right half-plane, is not assessed (it needs the plant's inertia and",
        "  the flow's damping); the result says so (`flutter_assessed: false`).",
        "",
        "A BVP equilibrium (`method=\"bvp\"`) gets the verdict of the discrete rod at `n` edges: the rod",
        "is relaxed from the BVP's strains, sampled at its vertices, to its own equilibrium beside them,",
        "and that equilibrium is judged as above (`solve.bvp_stability`). A relaxation that ends more than",
        "`max(0.01, 20 / n^2)` from the BVP's tip (it left an unstable state) or does not converge, or an `n`",
        "that cannot resolve the rod (its twist or curvature) or that the machine cannot hold, gives no",
        "verdict: the result says so, and the CLI's exit code is 4. The",
        "discrete spectrum converges to the continuum's at second order in 1/N, and the neutral tolerance",
        "covers the discrete state's error only: near a buckling load, where the lowest eigenvalue is",
        "within that discretisation error of zero, the verdict is the discrete rod's at that `n`, which a",
        "finer `n` settles.",
        "",
        "### The neutral tolerance",
        "",
        "An eigenvalue indistinguishable from zero is neutral, neither stable nor unstable: the bent",
        "isotropic column can turn its plane of bending about the vertical at no cost, an exact zero mode.",
        "What decides whether a computed eigenvalue is zero is its error, which has two sources:",
        "",
        "1. The state. An equilibrium is exact only to its residual `g = D^-1/2 G` (scaled): the exact one",
        "   is `y* = y + dy` with `A dy = g` to first order, so `|dy| <= |g| / |lambda_min|`, and the",
        "   eigenvalues move by about `e_state = |y^T (A(y + dy) - A(y)) y|` for the low eigenvectors `y`.",
        "   The bound `10 |dy|` stands for `e_state` (the ratio `e_state / |dy|` is measured in the table",
        "   below) where every Ritz value is farther from zero than twice the tolerance `tau` (below) that",
        "   the bound gives: a value farther than `tau` from zero is counted the same by every tolerance up",
        "   to `tau` (neither neutral nor undecided, unstable exactly when negative), so the verdict is the",
        "   one a measured `e_state` would give, and the tolerance reported is an upper bound. Otherwise",
        "   `e_state` is measured: one Newton correction (GMRES on `A`, to a relative residual of 1e-3) and",
        "   the quadratic forms of the low Ritz vectors at the corrected state.",
        "2. The operator's round-off: `eps (N + 1) max(1, |theta|)`, a sum over the N vertices of the sweeps,",
        "   with `|theta|` the largest magnitude of the rod's six lowest Ritz values.",
        "",
        "The tolerance is `tau = 10 e_state + 100 eps (N + 1) max(1, |theta|)`; an eigenvalue below `-tau` is",
        "unstable and one within `tau` of zero neutral (`neutral_modes`). An equilibrium is never pushed",
        "along a neutral mode, only along an unstable one.",
        "",
        *judged,
        "",
        "The bent isotropic column (`lambda = 1`, circular) past Greenhill's load, relaxed to 1e-6 and to",
        "1e-10: stable, with its one neutral mode inside a tolerance that follows the state's residual.",
        "",
        *neutral,
        "",
        "### How the low end is found",
        "",
        "Block Lanczos (block Arnoldi where `K` is not symmetric) on `A`, inside one Warp launch per check",
        "(`solvers.lanczos`: the products by the exact tangent sweep, Gram-Schmidt twice, the block's QR),",
        "every rod of a batch at once. Two start vectors where a double eigenvalue can occur (a conservative",
        "isotropic rod: it buckles in any plane), one otherwise; the start is a neighbour's lowest mode (a",
        "sweep's previous incidence, a continuation's previous point, or the relaxation's last velocity)",
        "mixed with a fixed pseudo-random one (a start with a symmetry would never see a mode without it). The",
        "iteration stops when the lowest Ritz value, and any that its residual leaves below 0.1, is known to",
        "1e-3 of itself (1e-2 in a sweep, whose rows carry the verdicts alone: docs/solvers.md, \"A sweep's",
        "verdicts\"); in a batch, each rod stops at the first check where its own values are (once it has",
        "its six Ritz values), and the launch skips it while the others go on. Where the lowest Ritz value",
        f"has not converged in {stability.KRYLOV_STEPS} steps (a non-symmetric `A` whose lowest eigenvalues sit in the",
        "cluster near 1), that rod is iterated again, with the others like it, for up to",
        f"{stability.KRYLOV_STEPS_LONG} steps. Where the lowest Ritz value less its residual is below `tau` (near zero or",
        "negative), or the verdict is still not settled (below), and the rod has at most 400 edges, `A` is",
        "assembled (`3N` products in one launch) and the counts are exact: for a symmetric `A` the inertia",
        "of `A + tau I` and `A - tau I` (two `LDL^T`), otherwise every eigenvalue. Beyond 400 edges the",
        "Krylov counts stand (`unstable_modes_exact: false`), and a verdict whose lowest Ritz value has",
        "not converged, or whose residual leaves the side of `tau` open, is unresolved:",
        "`stable` is `null` in the JSON, the summary says `stability UNRESOLVED`, and `dersim solve` exits",
        "with 4 (3 for a converged equilibrium still unstable after the pushes along its unstable modes,",
        "1 for one that did not converge).",
        "",
        "## The extremes matrix",
        "",
        "Base cell: upright ribbon, lambda = 0.0022,",
        "eta = 0.675, tau0 = 360 deg, psi0 = 0, W = -1.93, C_Y = 30, N = 100; each row changes what its",
        "label says. Discrete rod: the relaxation (the default method), tol 1e-8 (or its float64 floor), with",
        "its stability check (`stable`: above, How stability is judged). BVP:",
        "`solve_bvp`, tol 1e-8. `diff`: relative difference in Mbar / D between the two where both converged.",
        "",
        "| cell | converged | residual | iterations | rod [s] | stable | Mbar | D | BVP converged | BVP [s] | diff Mbar / D | reason |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "## Unstable states, counted",
        "",
        "A rod with `lambda = 0.25` (easy `EI = 1`, stiff `EI = 4`, so the critical loads of the two axes",
        "interleave) under a dead compressive tip force past its Euler loads `(2k - 1)^2 pi^2 / 4 EI`, and under",
        "its own weight past Greenhill's `(9/4) j_k^2 EI`; the paper's ribbon past its own first and second",
        "critical weights (`dersim.buckling`). The straight state is an exact equilibrium in each case: its",
        "unstable modes are counted (for these conservative loads, the inertia of the stiffness) against the",
        "closed form, and the solver, started on it, returns the state damped motion reaches from it along its",
        "unstable mode. `tests/test_stability.py` checks the counts 2 % either side of each of the column's",
        "Euler and Greenhill loads, and the ribbon's between its critical weights.",
        "",
        *unstable,
        "",
        "## Resolution",
        "",
        "The upright ribbon in wind (lambda = 0.0022, C_Y = 30) and its critical weight, at a given natural",
        "twist per edge, against the continuum (the guard switched off for the measurement). The error of",
        "W_cr falls like the square of the twist per edge; those of Mbar and D fall overall, not at every",
        "step of the table. `dersim.rod.model` refuses more than",
        f"{resolution.MAX_TURN_PER_EDGE_DEG:g} deg per edge (of natural twist or natural curvature: one line, with",
        "the smallest N that works; exit code 2 from the command line) and notes a deformed rod that turns more",
        "at a vertex.",
        "",
        *res,
        "",
        "## Size",
        "",
        "The default scene (upright ribbon, 360 deg, C_Y = 30) by `solve` (the relaxation, to 1e-6, with its",
        "stability check: the Krylov verdict beyond 400 edges), each N in a fresh process. Memory: the process's peak",
        "resident size during the solve (reset after a first solve at N = 50, which loads Warp's kernels), and",
        "that peak less the resident size before the solve. Time and memory grow linearly with N.",
        "",
        *size,
        "",
    ])
    write_doc("stability.md", text)
    print(text)


if __name__ == "__main__":
    main()
