"""Drag against the loading direction and the twist: the paper's Fig. 3.

(a, c) chiral circular rods at C_Y = 10 (U = 13 m/s) with the average properties of the Table 1
rods C1..C6 (lambda = 0.145, eta = 1.25, W = 4.59, circular law C_D = 0.95);
(b, d) chiral ribbons at C_Y = 20 (U = 15 m/s) with the properties of S1..S5 (lambda = 0.0022,
eta = 0.675, W = 2.04, ribbon law).
The specimens hang in the tunnel from the balance, so the weight pulls along the rod (W > 0 along
e_Z, docs/physics.md, "Loads"; ``--weightless`` drops it). Flow along +X.
(a, b) rose plots of D(psi0) for a few tau0; (c, d) the extremes over psi0 in [0, 360) of the
relative drag D_r = D / D(tau0 = 0, psi0 = 0) against tau0 in [0, 720], with the rigid straight
rod's drag C_Y int C_D(psi0 + tau0 s) ds (over the same D0) for reference.
The paper: drag depends strongly on psi0 untwisted (rod: largest at 90, smallest at 0; ribbon:
largest near 45, smallest at 90) and the rose becomes a circle as tau0 grows. The ribbons are solved
twice: with the physical lift (the default) and with the paper's convention, the lift reversed
(``AeroLaw.ribbon(lift="paper")``, ``dersim solve --lift paper``), so the figure shows which of the
paper's statements follow from which sign (docs/physics.md, "Loads").

Every point starts from the straight rod. Several equilibria can coexist (docs/physics.md, "More than one equilibrium"), so states are pushed sideways and relaxed by damped dynamics, and replaced by the state they
settle on if they leave: the untwisted rods clamped with a principal axis along the flow
(psi0 = 0, 90, 180, 270), which a solve from the straight rod never pushes out of their plane, and
(full run) the largest and smallest drag of each psi0 sweep, until the extremes hold. psi0 and psi0 + 180 are the same problem (the section laws and the rigidities are
symmetric under e_x, e_y -> -e_x, -e_y): the full run solves both and reports the difference.

Run:   python scenes/drag_fig3.py [--quick] [--out DIR] [--n N] [--weightless]
       Pictures go to DIR and data to DATA: DIR/data with --out DIR, else renders/ and out/scenes/.
Time:  1.6 s with --quick (N = 24, tau0 = 0, 360, 720, psi0 = 0, 45, 90, 135); 3.9 s in full
       (N = 50, tau0 every 30 deg, psi0 every 15 deg: 1200 equilibria), measured on a 2-core CPU.
Writes in DATA: fig3_drag.csv (every point), fig3_drag_extremes.csv (per family and tau0),
fig3_drag.json; with matplotlib DIR/fig3_drag.png.
Check: the spread max - min of D_r over psi0 is smaller at the largest tau0 than untwisted, for
every family; untwisted, the rod's drag is largest at psi0 = 90 and smallest at 0, the ribbon's
smallest at 90 (edge-on); with the paper's lift the untwisted ribbon's drag is largest near 45.
"""

from __future__ import annotations

import numpy as np

from _common import (Checks, edges, mirror_symmetric, out_dirs, parse_args, probe_keys, pyplot, retried, rigid_drag,
                     solve_all, stability, stable_extremum, write_csv, write_json)


def families(weightless: bool) -> dict:
    from dersim import SPECIMENS

    rods = [SPECIMENS[f"C{i}"] for i in range(1, 7)]
    ribbons = [SPECIMENS[f"S{i}"] for i in range(1, 6)]
    mean = lambda specs, attr: float(np.mean([getattr(s, attr) for s in specs]))  # noqa: E731
    return {
        "circular": {"lam": mean(rods, "lam"), "eta": mean(rods, "eta"), "section": "circular",
                     "W": 0.0 if weightless else mean(rods, "W"), "C_Y": 10.0},
        "ribbon": {"lam": mean(ribbons, "lam"), "eta": mean(ribbons, "eta"), "section": "ribbon",
                   "W": 0.0 if weightless else mean(ribbons, "W"), "C_Y": 20.0},
        # The same ribbons with the lift reversed: the paper's convention (docs/physics.md, "Loads").
        "ribbon, paper's lift": {"lam": mean(ribbons, "lam"), "eta": mean(ribbons, "eta"), "section": "ribbon",
                                 "W": 0.0 if weightless else mean(ribbons, "W"), "C_Y": 20.0, "lift": "paper"},
    }


def scene(fam, tw, psi0):
    from dersim import AeroLaw, LoadAero, LoadBody, RodParams, Scene

    loads = (LoadBody.weight(fam["W"]),) if fam["W"] else ()
    loads += (LoadAero(fam["C_Y"], AeroLaw.for_section(fam["section"], fam.get("lift", "physical"))),)
    return Scene(RodParams(lam=fam["lam"], eta=fam["eta"], twist_deg=tw, section=fam["section"]), psi0, loads)


def extra_args(parser):
    parser.add_argument("--weightless", action="store_true", help="leave out the hanging weight")


def main(argv=None):
    args = parse_args(__doc__, argv, extra=extra_args)
    check = Checks("drag against loading direction and twist (Fig. 3)")
    out, data = out_dirs(args)
    n = edges(args, full=50, quick=24)
    from dersim import AeroLaw

    if args.quick:
        taus, psis = [0.0, 360.0, 720.0], [0.0, 45.0, 90.0, 135.0]
    else:
        taus, psis = [float(t) for t in range(0, 721, 30)], [float(p) for p in range(0, 360, 15)]
    fams = families(args.weightless)
    jobs = [(f, tw, p) for f in fams for tw in taus for p in psis]
    results = solve_all([scene(fams[f], tw, p) for f, tw, p in jobs], n, desc="Fig. 3", chunk=len(psis))

    results = dict(zip(jobs, results))
    status = {}
    scene_of = lambda k: scene(fams[k[0]], k[1], k[2])  # noqa: E731
    drag = lambda r: r.drag  # noqa: E731
    # Untwisted rods clamped with a principal axis along the flow never leave their plane when
    # solved from the straight rod: push them sideways.
    probe_keys([k for k in jobs if mirror_symmetric(k[1], k[2])], results, scene_of, n, status, value=drag,
               tag="Fig. 3 ")
    # Full run: the extremes over psi0 are taken over states that survive the same push.
    extremes = {}
    for f in fams:
        for tw in taus:
            keys = [(f, tw, p) for p in psis]
            if args.quick:
                good = [k for k in keys if results[k].converged]
                extremes[(f, tw)] = (max(good, key=lambda k: results[k].drag), min(good, key=lambda k: results[k].drag))
            else:
                extremes[(f, tw)] = tuple(stable_extremum(keys, results, scene_of, n, status, value=drag,
                                                          largest=big, tag="Fig. 3 ") for big in (True, False))
    labels = [f"{f} tau0={tw:g} psi0={p:g}" for f, tw, p in jobs]
    check.converged([results[k] for k in jobs], labels)
    res = results

    rows, ext_rows, summary = [], [], {}
    for f, fam in fams.items():
        law = AeroLaw.for_section(fam["section"])
        d0 = res[(f, 0.0, 0.0)].drag
        spreads, sym_gap = [], 0.0
        for tw in taus:
            D = np.array([res[(f, tw, p)].drag if res[(f, tw, p)].converged else np.nan for p in psis])
            Dr = D / d0
            rig = np.array([rigid_drag(law, fam["C_Y"], tw, p) for p in psis]) / d0
            for p, d, dr, rg in zip(psis, D, Dr, rig):
                r = res[(f, tw, p)]
                rows.append((f, tw, p, r.converged, d, dr, rg, r.root_bending_moment, r.tip[0], r.tip[1], r.tip[2],
                             status.get((f, tw, p), ""), stability(r), retried(r)))
            kmax, kmin = extremes[(f, tw)]
            dmax, dmin = res[kmax].drag / d0, res[kmin].drag / d0
            spread = float(dmax - dmin)
            spreads.append(spread)
            ext_rows.append((f, tw, dmax, kmax[2], dmin, kmin[2], spread, rig.max(), rig.min()))
            half = {p: d for p, d in zip(psis, D)}
            for p in psis:
                if p + 180.0 in half:
                    sym_gap = max(sym_gap, abs(half[p + 180.0] - half[p]) / d0)
        summary[f] = dict(fam, D0=d0, spread=spreads, symmetry_gap=sym_gap)
        print(f"{f} (C_Y = {fam['C_Y']:g}, lambda = {fam['lam']:.4g}, eta = {fam['eta']:.4g}, W = {fam['W']:.3f}): "
              f"D0 = {d0:.3f}")
        for row in [r for r in ext_rows if r[0] == f]:
            print(f"  tau0 = {row[1]:3g}: D_r max {row[2]:.3f} (psi0 {row[3]:g}), min {row[4]:.3f} (psi0 {row[5]:g}), "
                  f"spread {row[6]:.3f}; rigid {row[7]:.3f}..{row[8]:.3f}")
        if not args.quick:
            print(f"  largest |D(psi0 + 180) - D(psi0)| / D0 = {sym_gap:.2e} (a branch difference if not ~0)")
    write_csv(data / "fig3_drag.csv",
              ["family", "tau0_deg", "psi0_deg", "converged", "D", "D_r", "D_rigid_r", "Mbar", "tip_x", "tip_y",
               "tip_z", "probe", "solver_stability", "retry"], rows)
    write_csv(data / "fig3_drag_extremes.csv",
              ["family", "tau0_deg", "Dr_max", "psi0_at_max_deg", "Dr_min", "psi0_at_min_deg", "spread",
               "rigid_Dr_max", "rigid_Dr_min"], ext_rows)
    write_json(data / "fig3_drag.json", {"n": n, "tau0_deg": taus, "psi0_deg": psis, "families": summary,
                                         "probes": [{"family": k[0], "tau0_deg": k[1], "psi0_deg": k[2], "status": v}
                                                    for k, v in status.items()],
                                         "unconverged": [lab for lab, k in zip(labels, jobs) if not res[k].converged]})

    plt = pyplot(args, "fig3_drag.png")
    if plt is not None:
        cols = len(fams)
        fig = plt.figure(figsize=(5 * cols, 8.5), dpi=100)
        rose_taus = [t for t in (0.0, 90.0, 180.0, 360.0, 720.0) if t in taus]
        for j, f in enumerate(fams):
            ax = fig.add_subplot(2, cols, j + 1, projection="polar")
            # Close the rose only when the sweep goes all the way round.
            closed = len(psis) > 2 and abs(psis[-1] + (psis[1] - psis[0]) - 360.0) < 1e-9
            for tw in rose_taus:
                D = [res[(f, tw, p)].drag for p in psis]
                ang = psis + ([psis[0] + 360.0] if closed else [])
                ax.plot(np.radians(ang), D + (D[:1] if closed else []), "o-", ms=2.5, label=f"tau0 = {tw:g}")
            ax.set_title(f"({'abc'[j]}) {f}, C_Y = {fams[f]['C_Y']:g}: D(psi0)", fontsize=10)
            ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(-0.25, -0.15))
            ax = fig.add_subplot(2, cols, j + 1 + cols)
            ext = [r for r in ext_rows if r[0] == f]
            t = [r[1] for r in ext]
            ax.plot(t, [r[2] for r in ext], "o-", ms=3, color="C3", label="max D_r (flexible)")
            ax.plot(t, [r[4] for r in ext], "o-", ms=3, color="C0", label="min D_r (flexible)")
            ax.plot(t, [r[7] for r in ext], "--", color="C3", alpha=0.6, label="max (rigid)")
            ax.plot(t, [r[8] for r in ext], "--", color="C0", alpha=0.6, label="min (rigid)")
            ax.set_xlabel("tau0 [deg]")
            ax.set_ylabel("D_r = D / D(tau0 = 0, psi0 = 0)")
            ax.set_title(f"({'def'[j]}) {f}: extremes over psi0", fontsize=10)
            ax.set_xticks(range(0, 721, 120))
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        fig.suptitle("Fig. 3: drag of chiral rods and ribbons" + (" (weightless)" if args.weightless else
                                                                  " hanging under their weight"), fontsize=11)
        fig.tight_layout()
        fig.savefig(out / "fig3_drag.png")
        plt.close(fig)

    for f in fams:
        s = summary[f]["spread"]
        check(s[-1] < s[0], f"{f}: D_r spread shrinks with twist: {s[0]:.3f} at tau0 = 0 -> {s[-1]:.3f} at "
                            f"{taus[-1]:g} deg")
    rod = {p: res[("circular", 0.0, p)].drag for p in psis}
    check(max(rod, key=rod.get) % 180 == 90.0 and min(rod, key=rod.get) % 180 == 0.0,
          f"untwisted rod: drag largest at psi0 = 90 ({rod[90.0]:.3f}), smallest at 0 ({rod[0.0]:.3f})")
    rib = {p: res[("ribbon", 0.0, p)].drag for p in psis}
    check(min(rib, key=rib.get) % 180 == 90.0,
          f"untwisted ribbon: drag smallest edge-on, psi0 = 90 ({rib[90.0]:.3f}); largest at psi0 = "
          f"{max(rib, key=rib.get):g} ({max(rib.values()):.3f})")
    paper = {p: res[("ribbon, paper's lift", 0.0, p)].drag for p in psis}
    peak = max(paper, key=paper.get) % 180
    check(30.0 <= peak <= 60.0 or 120.0 <= peak <= 150.0,
          f"untwisted ribbon with the paper's lift: drag largest near psi0 = 45 as the paper says (at {peak:g}, "
          f"{max(paper.values()):.3f}; physical lift: at {max(rib, key=rib.get):g})")
    check.finish()


if __name__ == "__main__":
    main()
