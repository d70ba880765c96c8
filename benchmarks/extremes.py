"""The extremes matrix: does the solver converge (or say why not) far from the paper's cases?

Run: ``.venv/bin/python benchmarks/extremes.py``. Around the default scene (upright ribbon,
lambda = 0.0022, eta = 0.675, tau0 = 360 deg, W = -1.93, C_Y = 30, N = 100) each parameter in
turn takes a range of values, and a few corners combine the hardest ones. Every cell is
solved by the discrete rod (the relaxation, the default method, with its stability check) and by the BVP;
the table gives convergence, residual, iterations, time, stability and the relative difference
from the BVP where both converged. Writes ``docs/stability.md``.
"""

from __future__ import annotations

import time

from _docs import machine, write_doc

from dersim.loads import AeroLaw, LoadAero, LoadBody
from dersim.params import RodParams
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
    "n": [4, 10, 100, 1000],
}
CORNERS = [
    dict(lam=0.001, twist=1440.0, cauchy=1000.0),
    dict(eta=20.0, W=-7.5, cauchy=0.0),
    dict(lam=0.001, W=100.0, cauchy=1000.0, n=10),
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
    text = "\n".join([
        "# Stability at the extremes",
        "",
        f"Written by `benchmarks/extremes.py` on {machine()}. Base cell: upright ribbon, lambda = 0.0022,",
        "eta = 0.675, tau0 = 360 deg, psi0 = 0, W = -1.93, C_Y = 30, N = 100; each row changes what its",
        "label says. Discrete rod: the relaxation (the default method), tol 1e-8 (or its float64 floor), with",
        "its stability check (`stable`: no eigenvalue of the stiffness below -1e-6, solvers.stability). BVP:",
        "`solve_bvp`, tol 1e-8. `diff`: relative difference in Mbar / D between the two where both converged.",
        "",
        "| cell | converged | residual | iterations | rod [s] | stable | Mbar | D | BVP converged | BVP [s] | diff Mbar / D | reason |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
    ])
    write_doc("stability.md", text)
    print(text)


if __name__ == "__main__":
    main()
