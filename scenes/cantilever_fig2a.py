"""Horizontal cantilevers under their own weight: the paper's Fig. 2a (static bending test).

The reinforced foam rods C1 (tau0 = 0), C3 (180 deg) and C5 (360 deg) of Table 1, clamped with
root incidence psi0 and bent by their weight perpendicular to the rest tangent. In dersim's one
clamp convention (rest tangent e_Z) the weight of a horizontal rod is the body force W (-e_X),
with W the specimen's weight group m g L^2 / (EI)_y (4.61, 4.61, 4.57). No flow. The tip
deflection along the weight, -tip_X, is plotted against psi0 in [0, 180] deg.
The paper: the deflection depends on psi0 (largest when the weight bends the easy axis e_y), and
less and less so as tau0 grows.

Run:   python scenes/cantilever_fig2a.py [--quick] [--out DIR] [--n N]
       Pictures go to DIR and data to DATA: DIR/data with --out DIR, else renders/ and out/scenes/.
Time:  1.2 s with --quick (N = 24, psi0 = 0, 45, 90), 1.5 s in full (N = 64, psi0 every 10 deg),
       measured on a 2-core CPU.
Writes DATA/cantilever_fig2a.csv (specimen, tau0, psi0, deflection in L and in cm, tip), DATA/
cantilever_fig2a.json (spread per specimen) and, with matplotlib, DIR/fig2a_cantilever.png.
Check: C1's deflection is largest at psi0 = 0 and smallest at 90 deg; the spread (max - min over
psi0) shrinks with tau0, C5 less direction dependent than C1.
"""

from __future__ import annotations

import numpy as np

from _common import (Checks, edges, mirror_symmetric, out_dirs, parse_args, probe_keys, pyplot, solve_all,
                     write_csv, write_json)

NAMES = ("C1", "C3", "C5")


def main(argv=None):
    args = parse_args(__doc__, argv)
    check = Checks("horizontal cantilevers (Fig. 2a)")
    out, data = out_dirs(args)
    n = edges(args, full=64, quick=24)
    psis = [0.0, 45.0, 90.0] if args.quick else [float(p) for p in range(0, 181, 10)]
    from dersim import LoadBody, Scene, get_case

    specs = [get_case(name) for name in NAMES]
    scenes = [Scene(sp.rod(), p, (LoadBody((-sp.W, 0.0, 0.0)),)) for sp in specs for p in psis]
    labels = [f"{sp.name} psi0={p:g}" for sp in specs for p in psis]
    results = solve_all(scenes, n, desc="cantilevers")

    # An untwisted rod clamped with a principal axis vertical never leaves its plane when solved
    # from the straight rod: push it sideways and relax to see whether the planar state holds.
    keyed = dict(enumerate(results))
    status = {}
    probe_keys([k for k, sc in enumerate(scenes) if mirror_symmetric(sc.rod.twist_deg, sc.psi0_deg)],
               keyed, lambda k: scenes[k], n, status, value=lambda r: -r.tip[0], tag="cantilever ")
    results = [keyed[k] for k in range(len(scenes))]
    probed = [{"label": labels[k], "status": v} for k, v in status.items()]
    check.converged(results, labels)

    rows, summary = [], {}
    for i, sp in enumerate(specs):
        part = results[i * len(psis):(i + 1) * len(psis)]
        defl = np.array([-r.tip[0] for r in part])
        for p, r, d in zip(psis, part, defl):
            rows.append((sp.name, sp.twist_deg, sp.lam, sp.W, p, r.converged, d, 100.0 * sp.length * d,
                         r.tip[0], r.tip[1], r.tip[2], r.root_bending_moment))
        summary[sp.name] = {"tau0_deg": sp.twist_deg, "lam": sp.lam, "W": sp.W,
                            "psi0_max_deg": psis[int(np.argmax(defl))], "psi0_min_deg": psis[int(np.argmin(defl))],
                            "max": float(defl.max()), "min": float(defl.min()),
                            "spread": float(defl.max() - defl.min())}
        s = summary[sp.name]
        print(f"{sp.name} (tau0 = {sp.twist_deg:3g} deg, W = {sp.W:.2f}): deflection "
              f"{s['min']:.3f} (psi0 = {s['psi0_min_deg']:g}) .. {s['max']:.3f} (psi0 = {s['psi0_max_deg']:g}), "
              f"spread {s['spread']:.3f}")
    write_csv(data / "cantilever_fig2a.csv",
              ["specimen", "tau0_deg", "lam", "W", "psi0_deg", "converged", "deflection", "deflection_cm", "tip_x", "tip_y",
               "tip_z", "Mbar"], rows)
    write_json(data / "cantilever_fig2a.json", {"n": n, "psi0_deg": psis, "specimens": summary,
                                                "stability_probes": probed})

    plt = pyplot(args, "fig2a_cantilever.png")
    if plt is not None:
        fig, ax = plt.subplots(figsize=(6, 4), dpi=110)
        for i, sp in enumerate(specs):
            defl = [-r.tip[0] for r in results[i * len(psis):(i + 1) * len(psis)]]
            ax.plot(psis, defl, "o-", ms=3, label=f"{sp.name}, tau0 = {sp.twist_deg:g} deg")
        ax.set_xlabel("root incidence psi0 [deg]")
        ax.set_ylabel("tip deflection along the weight, -X / L")
        ax.set_title("Fig. 2a: horizontal cantilevers under their weight")
        ax.set_xticks(range(0, 181, 30))
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "fig2a_cantilever.png")
        plt.close(fig)

    c1 = summary["C1"]
    d1 = {p: -r.tip[0] for p, r in zip(psis, results[:len(psis)])}
    check(d1[0.0] >= c1["max"] - 1e-9 and d1[90.0] <= c1["min"] + 1e-9,
          f"C1 bends most at psi0 = 0 (weight on the easy axis e_y) and least at 90: "
          f"{d1[0.0]:.3f} and {d1[90.0]:.3f}")
    spreads = [summary[name]["spread"] for name in NAMES]
    check(all(a > b for a, b in zip(spreads, spreads[1:])),
          "the spread over psi0 shrinks with tau0: " + ", ".join(
              f"{name} {s:.3f}" for name, s in zip(NAMES, spreads)))
    check(all(p["status"] == "stable" for p in probed),
          f"the {len(probed)} planar (mirror-symmetric) states are stable under a sideways push")
    check.finish()


if __name__ == "__main__":
    main()
