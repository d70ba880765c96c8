"""Wall time and iterations of the default scene (upright chiral ribbon in wind) at N = 50, 100, 200,
relaxed by FIRE (``dr``) and solved coarse to fine by Newton (``newton``).

Run: ``.venv/bin/python benchmarks/bench_default_scene.py``. Prints a markdown table and writes it
to ``docs/benchmarks-default.md`` (with the machine it ran on). Each solve is capped at
``MAX_ITER`` steps, and an unconverged solve is reported as such, with its residual.
"""

from __future__ import annotations

import time

import warp as wp
from _docs import machine, write_doc

from dersim.cli import DEFAULTS
from dersim.loads import AeroLaw, LoadAero, LoadBody
from dersim.params import RodParams, Scene
from dersim.relax import RelaxOptions, relax
from dersim.solve import solve

MAX_ITER = 2_000_000
TOL = 1e-6


def default_scene() -> Scene:
    d = DEFAULTS
    rod = RodParams(lam=d["lam"], eta=d["eta"], twist_deg=d["twist_deg"], section=d["section"])
    return Scene(rod, d["psi0_deg"], (LoadBody.weight(d["W"]), LoadAero(d["cauchy"], AeroLaw.ribbon())))


def main(ns=(50, 100, 200)) -> str:
    wp.init()
    scene = default_scene()
    relax(scene, 4, options=RelaxOptions(tol=1e-3))  # compile the kernels outside the timings
    solve(scene, 16, method="newton", tol=1e-3)
    rows = []
    for n in ns:
        for method in ("dr", "newton"):
            t0 = time.perf_counter()
            r = solve(scene, n, method=method, tol=TOL, max_iter=MAX_ITER if method == "dr" else None)
            wall = time.perf_counter() - t0
            steps = (f"{r.extra['fire_steps']} + {r.extra['newton_steps']}" if "newton_steps" in r.extra
                     else str(r.iterations))
            rows.append(f"| {n} | {method} | {wall:.2f} | {steps} | {'yes' if r.converged else 'no'} | "
                        f"{r.residual:.1e} | {r.root_bending_moment:.6f} | {r.drag:.6f} |")
            print(rows[-1], flush=True)
    text = "\n".join([
        "# Default scene: relaxation cost against N",
        "",
        "Upright chiral ribbon in wind: lambda = 0.0022, eta = 0.675, tau0 = 360 deg, psi0 = 0, W = -1.93, C_Y = 30.",
        f"`dr`: explicit dynamic relaxation (FIRE), tol = {TOL:g}, cap {MAX_ITER} steps; iterations are "
        "pseudo-time steps. `newton`: FIRE on a coarse rod (N / 2^k in [12, 24]) to 1e-3, then Newton at each "
        "doubling up to N; iterations are the coarse rod's FIRE steps + the Newton steps of every level "
        f"(each one Jacobian, 40 force evaluations in one launch). Machine: {machine()}.",
        "Written by `benchmarks/bench_default_scene.py`.",
        "",
        "| N | method | wall [s] | iterations | converged | residual | Mbar | D |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
    ])
    write_doc("benchmarks-default.md", text)
    return text


if __name__ == "__main__":
    print(main())
