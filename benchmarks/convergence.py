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
from pathlib import Path

import numpy as np
from _docs import machine, write_doc

from dersim.cases import get_case
from dersim.loads import AeroLaw, LoadAero, LoadBody, LoadTipMoment
from dersim.params import RodParams
from dersim.profile import Profile
from dersim.scene import Scene
from dersim.solvers import solve
from dersim.solvers.bvp import solve_bvp, strains_at

NS = (25, 50, 100, 200, 400, 800)
REPO = Path(__file__).resolve().parent.parent


def leaf_profile():
    """A tapered ribbon with non-uniform twist: width d = 1 - 0.7 s, rigidities ~ d^3, weight ~ d,
    and 360 deg of twist growing like 1 - (1 - s)^2 (fastest at the root), at six stations."""
    s = np.linspace(0.0, 1.0, 6)
    d = 1.0 - 0.7 * s
    return Profile.stations(s, ei_y=d**3, ei_x=d**3, gj=d**3, d=d, w=d, twist_deg=360.0 * (1.0 - (1.0 - s) ** 2))


def stem_profile():
    """A circular stem tapering in diameter (rigidities ~ d^4, weight ~ d^2) and naturally curved."""
    return Profile.read_csv(REPO / "profiles" / "curved-stem.csv")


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
        "profiled: tapered ribbon, non-uniform twist, in wind": Scene(
            RodParams(lam=0.05, eta=0.675, profile=leaf_profile()), 20.0, (LoadBody.weight(-1.0), LoadAero(10.0))),
        "profiled: tapered circular rod, 360 deg twist, in wind": Scene(
            RodParams(lam=0.2, eta=1.3, section="circular", profile=leaf_profile().without("d")), 20.0,
            (LoadBody.weight(-1.0), LoadAero(10.0, AeroLaw.circular()))),
        "profiled: naturally curved stem under its weight": Scene(
            RodParams(lam=1.0, eta=1.3, section="circular", profile=stem_profile()), 0.0, (LoadBody.weight(-6.0),)),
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
    fitted = " / ".join(fitted_order(ns, [e[k] for e in errs]) for k in ("Mbar", "D", "tip", "kt"))
    rows.append(f"| {name} | fit | | | | | | {fitted} | |")
    summary = (f"| {name} | {ref.root_bending_moment:.8f} | {ref.drag:.8f} | "
               f"({ref.tip[0]:.6f}, {ref.tip[1]:.6f}, {ref.tip[2]:.6f}) | {t_bvp:.2f} | {ref.n} |")
    return rows, summary


def fitted_order(ns, errors) -> str:
    """The least-squares slope of log e against log N (over the N with e > 1e-13), as text."""
    pts = [(n, e) for n, e in zip(ns, errors) if e > 1e-13]
    if len(pts) < 3:
        return "-"
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return f"{-np.polyfit(x, y, 1)[0]:.2f}"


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
        "for Mbar / D / tip / k_t, and the row `fit` of each case is the least-squares slope of log e",
        "against log N over every N whose error is above 1e-13 (round-off). The terminal-moment case has `Mbar = 1.2` exactly (global balance); it,",
        "the C3 cantilever and the curved stem have no drag (their D shows 0), and the terminal moment's",
        "tip and `k_t` are all it measures.",
        "",
        "The `profiled:` cases vary along s (`dersim.profile`, docs/profiles.md): a tapered ribbon",
        "(width d = 1 - 0.7 s, rigidities ~ d^3, weight ~ d) whose 360 deg of twist grows like",
        "1 - (1 - s)^2, given at six stations, in wind and weight; the same rigidity and weight taper and",
        "twist on a circular rod of uniform diameter (whose drag law has no corner); and the naturally",
        "curved stem of profiles/curved-stem.csv under its weight. The ribbon drag law's corner (where",
        "cos psi changes sign) moves across the vertices as N grows, so the ribbons' pairwise orders",
        "scatter about 2, Mbar's and D's alike; the circular rod's orders are close to 2 at every",
        "N, its Mbar's falling toward 2 from above.",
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
