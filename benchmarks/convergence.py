"""Convergence of the discrete rod to the continuum (the embedded BVP), with observed orders.

Run: ``.venv/bin/python benchmarks/convergence.py [--quick]``. For each case of issue 3 and each
N, solves the discrete rod (the relaxation, the default method, to a residual of 1e-10) and the
BVP once, and prints the relative
errors in ``Mbar``, ``D``, the tip, and ``k_t(s)`` (largest difference at the discrete rod's
vertices over the largest ``k_t``), with the order fitted between successive N. Writes
``docs/convergence.md``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _docs import machine, write_doc

from dersim.cases import get_case
from dersim.loads import AeroLaw, LoadAero, LoadBody, LoadTipMoment
from dersim.params import RodParams
from dersim.scene import Scene
from dersim.solvers import solve
from dersim.solvers.bvp import solve_bvp, strains_at

NS = (25, 50, 100, 200, 400, 800)


def cases():
    ribbon = dict(lam=0.0022, eta=0.675, section="ribbon")
    upright = (LoadBody.weight(-1.93), LoadAero(30.0, AeroLaw.ribbon()))
    eel = get_case("eelgrass")
    c3 = get_case("C3")
    return {
        "terminal moment, ribbon, tau0 = 360": Scene(RodParams(twist_deg=360, **ribbon), 0.0,
                                                     (LoadTipMoment((0.0, 1.2, 0.0)),)),
        "upright ribbon, tau0 = 0": Scene(RodParams(twist_deg=0, **ribbon), 0.0, upright),
        "upright ribbon, tau0 = 360": Scene(RodParams(twist_deg=360, **ribbon), 0.0, upright),
        "upright ribbon, tau0 = 720": Scene(RodParams(twist_deg=720, **ribbon), 0.0, upright),
        "eelgrass, tau0 = 0": Scene(eel.rod(), 0.0, (LoadBody.weight(eel.W), LoadAero(eel.cauchy, AeroLaw.ribbon()))),
        "C3 horizontal cantilever (tau0 = 180)": Scene(c3.rod(), 0.0, (LoadBody((-c3.W, 0.0, 0.0)),)),
    }


def bvp_kappa_t(ref, s):
    kx, ky, _ = strains_at(ref, s)
    return np.hypot(kx, ky)


def rel(a, b, scale):
    return abs(a - b) / scale if scale > 0 else 0.0


def study(name, scene, ns):
    t0 = time.perf_counter()
    ref = solve_bvp(scene, tol=1e-9)
    t_bvp = time.perf_counter() - t0
    if not ref.converged:
        return [f"| {name} | BVP failed: {ref.reason} | | | | | | |"], None
    rows, errs = [], []
    for n in ns:
        t0 = time.perf_counter()
        r = solve(scene, n, tol=1e-10)
        wall = time.perf_counter() - t0
        kt_ref = bvp_kappa_t(ref, r.s)
        e = dict(
            Mbar=rel(r.root_bending_moment, ref.root_bending_moment, abs(ref.root_bending_moment)),
            D=rel(r.drag, ref.drag, abs(ref.drag)),
            tip=float(np.linalg.norm(r.tip - ref.tip)),
            kt=float(np.max(np.abs(r.kappa_t - kt_ref)) / max(np.max(kt_ref), 1e-300)),
        )
        errs.append(e)
        order = ""
        if len(errs) > 1:
            p = errs[-2]
            order = " / ".join(
                f"{np.log2(p[k] / e[k]):.2f}" if e[k] > 0 and p[k] > 0 else "-" for k in ("Mbar", "D", "tip", "kt"))
        rows.append(f"| {name} | {n} | {'yes' if r.converged else 'NO'} | {e['Mbar']:.2e} | {e['D']:.2e} | "
                    f"{e['tip']:.2e} | {e['kt']:.2e} | {order} | {wall:.2f} |")
        print(rows[-1], flush=True)
    summary = (f"| {name} | {ref.root_bending_moment:.8f} | {ref.drag:.8f} | "
               f"({ref.tip[0]:.6f}, {ref.tip[1]:.6f}, {ref.tip[2]:.6f}) | {t_bvp:.2f} | {ref.n} |")
    return rows, summary


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 25, 50, 100 only")
    args = ap.parse_args(argv)
    ns = NS[:3] if args.quick else NS
    table, refs = [], []
    for name, scene in cases().items():
        rows, summary = study(name, scene, ns)
        table += rows
        if summary:
            refs.append(summary)
    text = "\n".join([
        "# Convergence of the discrete rod to the BVP",
        "",
        "Written by `benchmarks/convergence.py`" + (" --quick" if args.quick else "") + f" on {machine()}.",
        "Discrete rod: the relaxation (the default method) to a residual of 1e-10.",
        "Errors are relative to the BVP for `Mbar` and `D`, absolute (L = 1) for the tip, and the largest",
        "`|k_t - k_t,BVP|` at the rod's vertices over the largest `k_t`. Orders are `log2(e(N/2)/e(N))`",
        "for Mbar / D / tip / k_t. The terminal-moment case has `Mbar = 1.2` exactly (global balance) and",
        "no drag, so only its tip and `k_t` measure anything.",
        "",
        "| case | N | converged | Mbar | D | tip | k_t | order | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|",
        *table,
        "",
        "The BVP references (`scipy.integrate.solve_bvp`, tol 1e-9) and their wall time per equilibrium:",
        "",
        "| case | Mbar | D | tip | BVP wall [s] | mesh nodes |",
        "|---|---|---|---|---|---|",
        *refs,
        "",
    ])
    write_doc("convergence.md", text)
    print(text)


if __name__ == "__main__":
    main()
