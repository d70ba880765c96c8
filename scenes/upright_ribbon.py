"""Upright chiral ribbon in wind: the paper's Fig. 4c (tau0 = 0) and Fig. 4d (tau0 = 360 deg).

The flexible ABS ribbon of Table 2 (lambda = 0.0022, eta = 0.675), upright under its weight
(W = -1.93) in a flow along +X at C_Y = 30, clamped with psi0 = 0 (the flow on its flat face).
The paper: the untwisted ribbon bends smoothly; the chiral one has two curvature nodes
(s ~ 0 and 0.4) and deforms less.

Run:   python scenes/upright_ribbon.py [--quick] [--out DIR] [--n N]
       Pictures go to DIR and data to DATA: DIR/data with --out DIR, else renders/ and out/scenes/.
Time:  3.3 s with --quick (N = 32), 2.3 s in full (N = 100), measured on a 2-core CPU.
Writes DIR/fig4c_upright_ribbon_tau0.png, DIR/fig4d_upright_ribbon_tau360.png, and in DATA:
upright_ribbon.json (Mbar, D, tip, nodes), upright_ribbon_kt.csv (k_t(s)), upright_ribbon_tau*.vtu.
Check: 360 deg has 2 nodes near s = 0 and 0.4, 0 deg only the root one; the chiral tip is less
far downstream.
"""

from __future__ import annotations

import numpy as np

from _common import (Checks, edges, fmt_nodes, out_dirs, parse_args, render, result_record,
                     shared_camera, shared_clim, solve_all, write_csv, write_json)

TWISTS = (0.0, 360.0)


def scenes():
    from dersim import AeroLaw, LoadAero, LoadBody, Scene, get_case

    case = get_case("flexible-ribbon")
    return [Scene(case.rod(twist_deg=tw), 0.0,
                  (LoadBody.weight(case.W), LoadAero(case.cauchy, AeroLaw.for_section(case.section))))
            for tw in TWISTS]


def main(argv=None):
    args = parse_args(__doc__, argv)
    check = Checks("upright ribbon in wind (Fig. 4c/d)")
    out, data = out_dirs(args)
    n = edges(args, full=100, quick=32)
    from dersim.export import write_vtk

    results = solve_all(scenes(), n, desc="upright ribbon")
    labels = [f"tau0={tw:g}" for tw in TWISTS]
    check.converged(results, labels)

    camera, clim = shared_camera(results), shared_clim(results)
    for tw, r, fig in zip(TWISTS, results, ("fig4c", "fig4d")):
        render(r, out / f"{fig}_upright_ribbon_tau{tw:g}.png", section="ribbon", camera=camera, clim=clim,
               title=f"Fig. 4{fig[-1]}: upright ribbon, C_Y = 30, W = -1.93, tau0 = {tw:g} deg")
        write_vtk(r, data / f"upright_ribbon_tau{tw:g}.vtu")
    write_csv(data / "upright_ribbon_kt.csv", ["tau0_deg", "s", "kx", "ky", "k_t"],
              [(tw, s, kx, ky, kt) for tw, r in zip(TWISTS, results)
               for s, kx, ky, kt in zip(r.s, r.kx, r.ky, r.kappa_t)])
    write_json(data / "upright_ribbon.json",
               {"n": n, "cases": {f"{tw:g}": result_record(r) for tw, r in zip(TWISTS, results)}})

    flat, chiral = results
    for tw, r in zip(TWISTS, results):
        print(f"tau0 = {tw:3g} deg: Mbar = {r.root_bending_moment:.3f}, D = {r.drag:.3f}, "
              f"tip = ({r.tip[0]:.3f}, {r.tip[1]:.3f}, {r.tip[2]:.3f}), nodes at s = {fmt_nodes(r.curvature_nodes)}")

    nodes0, nodes360 = np.asarray(flat.curvature_nodes), np.asarray(chiral.curvature_nodes)
    check(nodes0.size == 1 and nodes0[0] < 0.05,
          f"tau0 = 0: only the root node (nodes at {fmt_nodes(nodes0)})")
    check(nodes360.size == 2 and nodes360[0] < 0.05 and abs(nodes360[1] - 0.4) < 0.08,
          f"tau0 = 360: 2 nodes near s = 0 and 0.4 (got {fmt_nodes(nodes360)}; paper: 0, 0.4)")
    check(chiral.tip[0] < flat.tip[0],
          f"the chiral ribbon deforms less: tip X {chiral.tip[0]:.3f} < {flat.tip[0]:.3f}")
    check.finish()


if __name__ == "__main__":
    main()
