"""Weightless ribbon under a terminal moment: the paper's Fig. 4a (tau0 = 0) and Fig. 4b (360 deg).

The ribbon of Table 2 (lambda = 0.0022, eta = 0.675) without weight or flow, clamped with
psi0 = 0 and loaded at its free end by the fixed-frame moment M = (0, 1.2, 0) (Mbar_Y = 1.2).
The paper: the untwisted ribbon is a circular arc (constant curvature); the chiral one has three
regions of concentrated curvature ("nodes") and bends less.

Run:   python scenes/terminal_moment.py [--quick] [--out DIR] [--n N]
       Pictures go to DIR and data to DATA: DIR/data with --out DIR, else renders/ and out/scenes/.
Time:  1.9 s with --quick (N = 32), 2.0 s in full (N = 100), measured on a 2-core CPU.
Writes DIR/fig4a_terminal_moment_tau0.png, DIR/fig4b_terminal_moment_tau360.png, and in DATA:
terminal_moment.json, terminal_moment_kt.csv (k_t(s)), terminal_moment_tau*.vtu.
Check: tau0 = 0 is a uniform arc (|k_t - 1.2| < 1e-3 everywhere, no nodes); tau0 = 360 has
3 nodes near s = 0, 0.5 and 1; the chiral tip is less far along X.
"""

from __future__ import annotations

import numpy as np

from _common import (Checks, edges, fmt_nodes, out_dirs, parse_args, render, result_record,
                     shared_camera, shared_clim, solve_all, write_csv, write_json)

TWISTS = (0.0, 360.0)
MOMENT = (0.0, 1.2, 0.0)


def scenes():
    from dersim import LoadTipMoment, RodParams, Scene

    return [Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=tw, section="ribbon"), 0.0,
                  (LoadTipMoment(MOMENT),)) for tw in TWISTS]


def main(argv=None):
    args = parse_args(__doc__, argv)
    check = Checks("terminal moment on a weightless ribbon (Fig. 4a/b)")
    out, data = out_dirs(args)
    n = edges(args, full=100, quick=32)
    from dersim.export import write_vtk

    results = solve_all(scenes(), n, desc="terminal moment")
    check.converged(results, [f"tau0={tw:g}" for tw in TWISTS])

    camera, clim = shared_camera(results, flow=False), shared_clim(results)
    for tw, r, fig in zip(TWISTS, results, ("fig4a", "fig4b")):
        render(r, out / f"{fig}_terminal_moment_tau{tw:g}.png", section="ribbon", camera=camera, clim=clim,
               show_flow=False, title=f"Fig. 4{fig[-1]}: weightless ribbon, M_Y = 1.2, tau0 = {tw:g} deg")
        write_vtk(r, data / f"terminal_moment_tau{tw:g}.vtu")
    write_csv(data / "terminal_moment_kt.csv", ["tau0_deg", "s", "kx", "ky", "k_t"],
              [(tw, s, kx, ky, kt) for tw, r in zip(TWISTS, results)
               for s, kx, ky, kt in zip(r.s, r.kx, r.ky, r.kappa_t)])
    arc, chiral = results
    arc_error = float(np.max(np.abs(arc.kappa_t - MOMENT[1])))
    write_json(data / "terminal_moment.json",
               {"n": n, "arc_kt_error": arc_error,
                "cases": {f"{tw:g}": result_record(r) for tw, r in zip(TWISTS, results)}})

    for tw, r in zip(TWISTS, results):
        print(f"tau0 = {tw:3g} deg: k_t in [{r.kappa_t.min():.4f}, {r.kappa_t.max():.4f}], "
              f"tip = ({r.tip[0]:.3f}, {r.tip[1]:.3f}, {r.tip[2]:.3f}), nodes at s = {fmt_nodes(r.curvature_nodes)}")
    nodes = np.asarray(chiral.curvature_nodes)
    check(arc_error < 1e-3, f"tau0 = 0 is a circular arc: max |k_t - 1.2| = {arc_error:.1e} < 1e-3")
    check(arc.curvature_nodes.size == 0, f"tau0 = 0 has no nodes (got {fmt_nodes(arc.curvature_nodes)})")
    near = nodes.size == 3 and all(abs(a - b) < 0.06 for a, b in zip(nodes, (0.0, 0.5, 1.0)))
    check(near, f"tau0 = 360 has 3 nodes near s = 0, 0.5, 1 (got {fmt_nodes(nodes)})")
    check(chiral.tip[0] < arc.tip[0],
          f"the chiral ribbon bends less: tip X {chiral.tip[0]:.3f} < {arc.tip[0]:.3f}")
    check.finish()


if __name__ == "__main__":
    main()
