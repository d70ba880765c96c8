"""Maps of the total curvature k_t(s) against the intrinsic twist: the paper's Fig. 4e and 4f.

(e) the weightless ribbon (lambda = 0.0022, eta = 0.675) under the terminal moment M_Y = 1.2;
(f) the upright flexible ribbon of Table 2 (W = -1.93) in wind at C_Y = 30.
Both with psi0 = 0, tau0 from 0 to 720 deg. The paper: the nodes (local maxima of k_t) multiply as
tau0 grows ("chirality discretizes the deformation"); the upright ribbon has 2 nodes
(s ~ 0, 0.4) at 360 deg and 4 (s ~ 0, 0.25, 0.5, 0.75) at 720 deg.

Run:   python scenes/curvature_maps.py [--quick] [--out DIR] [--n N]
       Pictures go to DIR and data to DATA: DIR/data with --out DIR, else renders/ and out/scenes/.
Time:  1.3 s with --quick (N = 32, tau0 = 0, 360, 720), 1.5 s in full (N = 64, tau0 every 30 deg:
       50 equilibria), measured on a 2-core CPU.
Writes in DATA: curvature_maps.csv (map, tau0, s, k_t), curvature_nodes.csv (map, tau0,
node count, node arclengths), curvature_maps.json; with matplotlib DIR/fig4ef_curvature_maps.png.
Check: the node count never falls as tau0 grows and is larger at 720 than at 360 than at 0; under
the moment 360 deg gives 3 nodes (s ~ 0, 0.5, 1); the upright ribbon has 2 nodes (s ~ 0, 0.4)
at 360 deg and 4 nodes (s ~ 0, 0.25, 0.5, 0.75) at 720 deg (within 0.06, 0.08 at 720 deg).
"""

from __future__ import annotations

import numpy as np

from _common import (Checks, edges, fmt_nodes, out_dirs, parse_args, pyplot, solve_all, write_csv,
                     write_json)

MAPS = ("moment", "wind")
TITLES = {"moment": "(e) weightless ribbon, M_Y = 1.2", "wind": "(f) upright ribbon, C_Y = 30, W = -1.93"}


def scene(kind, tw):
    from dersim import AeroLaw, LoadAero, LoadBody, LoadTipMoment, RodParams, Scene, get_case

    if kind == "moment":
        return Scene(RodParams(lam=0.0022, eta=0.675, twist_deg=tw, section="ribbon"), 0.0,
                     (LoadTipMoment((0.0, 1.2, 0.0)),))
    case = get_case("flexible-ribbon")
    return Scene(case.rod(twist_deg=tw), 0.0,
                 (LoadBody.weight(case.W), LoadAero(case.cauchy, AeroLaw.for_section(case.section))))


def near(nodes, expected, tol):
    nodes = np.asarray(nodes, dtype=float)
    return nodes.size == len(expected) and bool(np.all(np.abs(nodes - np.asarray(expected)) < tol))


def main(argv=None):
    args = parse_args(__doc__, argv)
    check = Checks("curvature maps (Fig. 4e/f)")
    out, data = out_dirs(args)
    # N = 64 resolves the maps' nodes to 1/64 of the length; the check's tolerances are 0.05-0.08.
    n = edges(args, full=64, quick=32)
    taus = [0.0, 360.0, 720.0] if args.quick else [float(t) for t in range(0, 721, 30)]

    jobs = [(kind, tw) for kind in MAPS for tw in taus]
    results = solve_all([scene(k, tw) for k, tw in jobs], n, desc="curvature maps", chunk=13)
    check.converged(results, [f"{k} tau0={tw:g}" for k, tw in jobs])
    res = dict(zip(jobs, results))

    map_rows, node_rows, summary = [], [], {}
    for kind in MAPS:
        counts = []
        for tw in taus:
            r = res[(kind, tw)]
            map_rows.extend((kind, tw, s, kt) for s, kt in zip(r.s, r.kappa_t))
            node_rows.append((kind, tw, r.converged, len(r.curvature_nodes), r.curvature_nodes))
            counts.append(len(r.curvature_nodes))
        summary[kind] = {"tau0_deg": taus, "node_count": counts,
                         "nodes": {f"{tw:g}": res[(kind, tw)].curvature_nodes.tolist() for tw in taus}}
        print(f"{TITLES[kind]}:")
        for tw in taus:
            r = res[(kind, tw)]
            print(f"  tau0 = {tw:3g} deg: {len(r.curvature_nodes)} nodes at s = {fmt_nodes(r.curvature_nodes)}"
                  f"   (k_t max {r.kappa_t.max():.3f})")
    write_csv(data / "curvature_maps.csv", ["map", "tau0_deg", "s", "k_t"], map_rows)
    write_csv(data / "curvature_nodes.csv", ["map", "tau0_deg", "converged", "node_count", "nodes_s"], node_rows)
    write_json(data / "curvature_maps.json", {"n": n, "maps": summary})

    plt = pyplot(args, "fig4ef_curvature_maps.png")
    if plt is not None:
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), dpi=110, sharey=True)
        for ax, kind in zip(axes, MAPS):
            s = res[(kind, taus[0])].s
            K = np.array([res[(kind, tw)].kappa_t for tw in taus])
            if len(taus) > 1:
                from matplotlib.colors import PowerNorm

                # A square-root colour scale: the wind map's root curvature would otherwise hide
                # its interior nodes.
                norm = PowerNorm(0.5, vmin=0.0, vmax=float(K.max()))
                cs = ax.contourf(taus, s, K.T, levels=np.linspace(0.0, float(K.max()), 25), cmap="viridis",
                                 norm=norm)
                fig.colorbar(cs, ax=ax, label="k_t (square-root scale)")
            for tw in taus:
                nodes = res[(kind, tw)].curvature_nodes
                ax.plot(np.full(len(nodes), tw), nodes, "r.", ms=5)
            ax.set_xlabel("tau0 [deg]")
            ax.set_title(TITLES[kind], fontsize=10)
            ax.set_xticks(range(0, 721, 120))
        axes[0].set_ylabel("s / L")
        fig.suptitle("Fig. 4e/f: total curvature k_t(s); red dots: curvature nodes", fontsize=11)
        fig.tight_layout()
        fig.savefig(out / "fig4ef_curvature_maps.png")
        plt.close(fig)

    for kind in MAPS:
        c = summary[kind]["node_count"]
        drops = [f"{taus[i]:g}->{taus[i + 1]:g}" for i in range(len(c) - 1) if c[i + 1] < c[i]]
        i0, i360, i720 = taus.index(0.0), taus.index(360.0), taus.index(720.0)
        check(not drops and c[i720] > c[i360] > c[i0],
              f"{kind}: node count grows with tau0 ({c[i0]}, {c[i360]}, {c[i720]} at 0, 360, 720)"
              + (f"; it drops at {drops}" if drops else ""))
    m360 = res[("moment", 360.0)].curvature_nodes
    check(near(m360, (0.0, 0.5, 1.0), 0.06), f"moment, 360 deg: 3 nodes near 0, 0.5, 1: {fmt_nodes(m360)}")
    w360, w720 = res[("wind", 360.0)].curvature_nodes, res[("wind", 720.0)].curvature_nodes
    check(near(w360, (0.0, 0.4), 0.06), f"wind, 360 deg: 2 nodes near 0, 0.4 (paper): {fmt_nodes(w360)}")
    # Our nodes sit a little closer together than the paper's round numbers (spacing ~0.234 at
    # N = 64 and 100): allow a third of the spacing.
    check(near(w720, (0.0, 0.25, 0.5, 0.75), 0.08),
          f"wind, 720 deg: 4 nodes near 0, 0.25, 0.5, 0.75 (paper; within 0.08): {fmt_nodes(w720)}")
    check.finish()


if __name__ == "__main__":
    main()
