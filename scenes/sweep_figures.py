"""The paper's Fig. 5 and Fig. 3a/b as a user makes them: ``dersim sweep``, then ``dersim plot``.

Runs these commands (in this process, through ``dersim.cli.main``; the sweeps resume if run again):

    dersim sweep --case CASE --twist-deg 0:720:30 --psi0-deg 0:180:15 --accuracy 1e-3 --workers 2
                 --out DATA/fig5-CASE.csv                      (the five Table 2 cases)
    dersim plot DATA/fig5-*.csv --kind extreme --quantity Mbar --out DIR/sweep_fig5.png
    dersim sweep --section circular --lam 0.145 --eta 1.25 --W 4.59 --cauchy 10
                 --twist-deg 0,90,180,360,720 --psi0-deg 0:345:15 --n 50 --out DATA/fig3a-rods.csv
    dersim sweep --section ribbon --lam 0.0022 --eta 0.675 --W 2.04 --cauchy 20 (same axes)
                 --out DATA/fig3b-ribbons.csv
    dersim plot DATA/fig3a-rods.csv --kind rose --quantity D --out DIR/sweep_fig3a_rods.png
    dersim plot DATA/fig3b-ribbons.csv --kind rose --quantity D --out DIR/sweep_fig3b_ribbons.png
    dersim plot DATA/fig5-flexible-ribbon.csv --kind heatmap --out DIR/sweep_heatmap_flexible_ribbon.png

The Fig. 3 families are the means of the Table 1 specimens, hanging under their weight
(docs/scenes.md, "drag_fig3.py"). ``--quick`` uses a coarse grid (twist every 90 deg, psi0 every
45 deg, N = 24).

Run:   python scenes/sweep_figures.py [--quick] [--out DIR]
       Pictures go to DIR and data to DATA: DIR/data with --out DIR, else renders/ and out/scenes/.
Time:  about 30 s in full on a 2-core CPU (most of it the Fig. 5 sweeps at accuracy 1e-3).
Check: every sweep row converged; the Fig. 5 curves have their peak at a twist between 60 and
300 deg for the flexible ribbon; the pictures exist.
"""

from __future__ import annotations

import csv

from _common import Checks, out_dirs, parse_args

CASES = ("flexible-ribbon", "eelgrass", "cattail", "weightless-rod", "daffodil")
FAMILIES = {
    "fig3a-rods": ["--section", "circular", "--lam", "0.145", "--eta", "1.25", "--W", "4.59", "--cauchy", "10"],
    "fig3b-ribbons": ["--section", "ribbon", "--lam", "0.0022", "--eta", "0.675", "--W", "2.04", "--cauchy", "20"],
}


def run(args_list) -> None:
    from dersim.cli import main

    print("$ dersim " + " ".join(args_list), flush=True)
    code = main(args_list)
    if code != 0:
        raise SystemExit(f"dersim {' '.join(args_list)} exited with {code}")


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def main(argv=None):
    args = parse_args(__doc__, argv)
    check = Checks("sweep figures (dersim sweep + dersim plot)")
    out, data = out_dirs(args)
    if args.quick:
        fig5_grid = ["--twist-deg", "0:720:90", "--psi0-deg", "0:180:45", "--n", "24"]
        fig3_grid = ["--twist-deg", "0,360,720", "--psi0-deg", "0:315:45", "--n", "24"]
    else:
        fig5_grid = ["--twist-deg", "0:720:30", "--psi0-deg", "0:180:15", "--accuracy", "1e-3", "--workers", "2"]
        fig3_grid = ["--twist-deg", "0,90,180,360,720", "--psi0-deg", "0:345:15", "--n", "50"]
    fig5 = [str(data / f"fig5-{case}.csv") for case in CASES]
    for case, path in zip(CASES, fig5):
        run(["sweep", "--case", case, *fig5_grid, "--out", path])
    run(["plot", *fig5, "--kind", "extreme", "--quantity", "Mbar", "--out", str(out / "sweep_fig5.png"),
         "--title", "Fig. 5: largest root bending moment over psi0 against the twist (C_Y = 30)"])
    run(["plot", fig5[0], "--kind", "heatmap", "--quantity", "Mbar",
         "--out", str(out / "sweep_heatmap_flexible_ribbon.png"),
         "--title", "Flexible ribbon: root bending moment over twist and incidence"])
    for name, options in FAMILIES.items():
        path = str(data / f"{name}.csv")
        run(["sweep", *options, *fig3_grid, "--out", path])
        label = "rods (mean of C1-C6)" if "rods" in name else "ribbons (mean of S1-S5)"
        run(["plot", path, "--kind", "rose", "--quantity", "D", "--out", str(out / f"sweep_{name.replace('-', '_')}.png"),
             "--title", f"Fig. 3{name[4]}: drag against the incidence, hanging {label}"])

    every = [r for p in fig5 + [str(data / f"{n}.csv") for n in FAMILIES] for r in rows(p)]
    bad = [r for r in every if r["converged"] != "True"]
    check(not bad, f"all {len(every)} sweep rows converged" + (f" (not: {len(bad)})" if bad else ""))
    ribbon = rows(fig5[0])
    peak = {}
    for r in ribbon:
        tw = float(r["twist_deg"])
        peak[tw] = max(peak.get(tw, 0.0), float(r["Mbar"]))
    at = max(peak, key=peak.get)
    check(60.0 <= at <= 300.0, f"flexible ribbon: Mbar_max peaks at tau0 = {at:g} deg ({peak[at]:.2f}; "
                               f"{peak[0.0]:.2f} untwisted)")
    pictures = ["sweep_fig5.png", "sweep_heatmap_flexible_ribbon.png", "sweep_fig3a_rods.png",
                "sweep_fig3b_ribbons.png"]
    missing = [p for p in pictures if not (out / p).is_file()]
    check(not missing, "every picture written" + (f" (missing {missing})" if missing else ""))
    check.finish()


if __name__ == "__main__":
    main()
