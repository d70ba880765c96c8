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
        lines.append(f"| {label} | {expected} | {found.unstable_modes} | {found.method.split(',')[0]} | "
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
                      converged=r.converged, stable=r.stable, method=r.stability.method.split(",")[0],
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
    unstable = unstable_table()
    res = resolution_table()
    size = size_table()
    text = "\n".join([
        "# Stability at the extremes",
        "",
        f"Written by `benchmarks/extremes.py` on {machine()}.",
        "",
        "## The extremes matrix",
        "",
        "Base cell: upright ribbon, lambda = 0.0022,",
        "eta = 0.675, tau0 = 360 deg, psi0 = 0, W = -1.93, C_Y = 30, N = 100; each row changes what its",
        "label says. Discrete rod: the relaxation (the default method), tol 1e-8 (or its float64 floor), with",
        "its stability check (`stable`: no eigenvalue of the stiffness below -1e-6, solvers.stability). BVP:",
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
        "unstable mode. `tests/test_stability.py` checks the counts 2 % either side of each critical load.",
        "",
        *unstable,
        "",
        "## Resolution",
        "",
        "The upright ribbon in wind (lambda = 0.0022, C_Y = 30) and its critical weight, at a given natural",
        "twist per edge, against the continuum (the guard switched off for the measurement). The errors fall",
        "like the square of the twist per edge; `dersim.rod.model` refuses more than",
        f"{resolution.MAX_TURN_PER_EDGE_DEG:g} deg per edge (of natural twist or natural curvature: one line, with",
        "the smallest N that works; exit code 2 from the command line) and notes a deformed rod that turns more",
        "at a vertex.",
        "",
        *res,
        "",
        "## Size",
        "",
        "The default scene (upright ribbon, 360 deg, C_Y = 30) by `solve` (the relaxation, to 1e-6, with its",
        "stability check: Arnoldi beyond 400 edges), each N in a fresh process. Memory: the process's peak",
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
