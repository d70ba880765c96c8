"""The quick start's scene (the upright chiral ribbon in wind) solved as a user solves it.

Run: ``.venv/bin/python benchmarks/bench_default_scene.py``. For N = 50, 100, 200, 1000 and each
method of the discrete rod, a whole ``solve`` (model, solver, measurement of the result, stability
check) from the straight rod to ``tol = 1e-6``: its wall time, the time of each stage, the steps,
and the answer. Writes ``docs/benchmarks-default.md``.
"""

from __future__ import annotations

import time

from _docs import machine, write_doc

from dersim.options import DEFAULT_LOADS, DEFAULT_ROD
from dersim.loads import AeroLaw, LoadAero, LoadBody
from dersim.params import RodParams
from dersim.scene import Scene
from dersim.solvers import solve

TOL = 1e-6


def default_scene() -> Scene:
    d = DEFAULT_ROD
    rod = RodParams(lam=d["lam"], eta=d["eta"], twist_deg=d["twist_deg"], section=d["section"])
    return Scene(rod, d["psi0_deg"], (LoadBody.weight(DEFAULT_LOADS["W"]), LoadAero(DEFAULT_LOADS["cauchy"],
                                                                                AeroLaw.ribbon())))


def main(ns=(50, 100, 200, 1000)) -> str:
    scene = default_scene()
    # Compile the kernels and import what the solvers import lazily outside the timings.
    for method in ("dr", "newton"):
        solve(scene, 40, method=method, tol=1e-3)
    rows = []
    for n in ns:
        for method in ("dr", "newton"):
            t0 = time.perf_counter()
            r = solve(scene, n, method=method, tol=TOL)
            wall = time.perf_counter() - t0
            stages = ", ".join(f"{s.name} {1e3 * s.wall_time_s:.1f}" for s in r.stages)
            rows.append(f"| {n} | {method} | {1e3 * wall:.1f} | {stages} | {r.iterations} | "
                        f"{'yes' if r.converged else 'no'} | {r.residual:.1e} | {'yes' if r.stable else 'no'} | "
                        f"{r.root_bending_moment:.6f} | {r.drag:.6f} |")
            print(rows[-1], flush=True)
    text = "\n".join([
        "# The default scene: cost against N",
        "",
        "Upright chiral ribbon in wind (the quick start's scene): lambda = 0.0022, eta = 0.675, tau0 = 360 deg,",
        f"psi0 = 0, W = -1.93, C_Y = 30, from the straight rod to `tol = {TOL:g}`. Each row is one `solve` call:",
        "the model's arrays, the solver, the result's measurement and the stability check, whose times are",
        "the stages (ms). `dr` counts pseudo-time steps; `newton` counts its relaxation steps to a residual of",
        "1e-2 (its start) plus its Newton steps.",
        f"Machine: {machine()}. Written by `benchmarks/bench_default_scene.py`.",
        "",
        "| N | method | wall [ms] | stages [ms] | steps | converged | residual | stable | Mbar | D |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
    ])
    write_doc("benchmarks-default.md", text)
    return text


if __name__ == "__main__":
    print(main())
