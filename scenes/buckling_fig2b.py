"""Self-weight buckling of upright chiral ribbons and rods: the paper's Fig. 2b.

The relative critical length ``L_r = L_cr / L_cr,0 = (W_cr / W_cr,0)^(1/3)`` against the intrinsic
twist tau0 in [0, 720] deg for several bending rigidity ratios lambda = (EI)_y/(EI)_x, eta = 1
(docs/physics.md, "Dimensionless groups and outputs"; the paper's Section 3.2). ``W_cr`` is the
first weight at which the discrete rod's stiffness at its straight state, ``D - |W| A``, becomes
singular: one generalized eigenproblem (``dersim.buckling.critical_weight``); ``W_cr,0`` is the same
discrete rod without twist (Greenhill, 7.837, in the continuum). Each point is compared with the
continuum eigenproblem (``dersim.solvers.bvp.critical_weight_bvp``). Then the post-buckling branch of the paper's flexible ribbon
(lambda = 0.0022, eta = 0.675, tau0 = 360 deg) and of an untwisted rod: the tip's lateral
deflection against |W| / |W_cr| (a supercritical pitchfork, deflection ~ sqrt(|W|/|W_cr| - 1)),
and a picture of the buckled ribbon.
The paper: L_r grows with tau0, more for small lambda (ribbons) than for rods, and eta does not
change it.

Run:   python scenes/buckling_fig2b.py [--quick] [--out DIR] [--n N] [--convergence] [--no-plot]
                                      [--no-render]
       Default DIR = renders/buckling (pictures), data in DIR/data.
Time:  about 3 s with --quick (N = 40, lambda = 0.0022, 0.16, 1, tau0 every 180 deg, one BVP
       point), about 6 s in full (N = 100, six lambdas, tau0 every 45 deg: 102 critical weights
       in 2 s, the BVP every 90 deg: 54 points in 0.3 s; 28 post-buckled equilibria in 1 s), about
       9 s with --convergence; on a 2-core CPU.
Writes DIR/data/buckling_fig2b.csv (lambda, tau0, W_cr, W_cr0, L_r, BVP values and differences),
DIR/data/buckling_eta.csv, DIR/data/buckling_tip.csv (tip deflection against W), with
--convergence DIR/data/buckling_convergence.csv, and DIR/buckling_fig2b.png, DIR/buckling_tip.png
(matplotlib) and DIR/buckling_ribbon.png (the buckled ribbon, PyVista).
Check: every W_cr converged; tau0 = 0 gives Greenhill within 0.2 % (x (100/N)^2 below N = 100);
the discrete W_cr is within
0.5 % of the continuum; L_r grows with tau0 for lambda < 1, more for smaller lambda, stays below
the fast-twist limit (2/(1+lambda))^(1/3), and is 1 for lambda = 1; eta leaves W_cr unchanged
(1e-6); past W_cr the rod bends and stays bent and stable, below it stays straight, the
deflection grows like a square root, and it matches the continuum's bent state (solve_bvp
started from the discrete one) within 1 % (x (100/N)^2 below N = 100).
"""

from __future__ import annotations

import math
import time

import numpy as np

from _common import REPO, Checks, edges, out_dirs, parse_args, pyplot, render, write_csv

LAMS_FULL = (0.0022, 0.01, 0.05, 0.16, 0.5, 1.0)
LAMS_QUICK = (0.0022, 0.16, 1.0)
TAUS_FULL = tuple(float(t) for t in range(0, 721, 45))
TAUS_QUICK = (0.0, 180.0, 360.0, 720.0)
BVP_EVERY_FULL = 90.0  # the continuum is compared every 90 deg in full mode (about 1 s a point)
RIBBON = dict(lam=0.0022, eta=0.675, twist_deg=360.0)  # the paper's flexible ribbon (Table 2)
RATIOS_FULL = (0.9, 0.95, 0.98, 0.99, 1.002, 1.005, 1.01, 1.02, 1.04, 1.07, 1.1, 1.2, 1.3, 1.4)
RATIOS_QUICK = (0.95, 1.01, 1.04, 1.1, 1.3)
RENDER_RATIO = 1.3
CONVERGENCE_NS = (16, 32, 64, 128, 256)
CONVERGENCE_RODS = (dict(lam=0.16, twist_deg=0.0), dict(lam=0.0022, twist_deg=360.0),
                    dict(lam=0.0022, twist_deg=720.0), dict(lam=0.16, twist_deg=360.0))


def _extra(parser):
    parser.add_argument("--convergence", action="store_true",
                        help="also tabulate W_cr against N = " + ", ".join(map(str, CONVERGENCE_NS)) + " and the continuum")
    parser.add_argument("--no-render", action="store_true", help="skip the PyVista picture")


def fast_twist_limit(lam: float) -> float:
    """``L_r`` as tau0 -> infinity: the frame turns so fast that the compliance averages,
    ``1/EI_eff = (1/(EI)_x + 1/(EI)_y) / 2 = (1 + lambda) / 2``, so ``W_cr -> 7.837 * 2/(1+lambda)``."""
    return (2.0 / (1.0 + lam)) ** (1.0 / 3.0)


def main(argv=None):
    args = parse_args(__doc__, argv, extra=_extra)
    if args.out is None:
        args.out = REPO / "renders" / "buckling"
    out, data = out_dirs(args)
    check = Checks("self-weight buckling (Fig. 2b)")
    n = edges(args, full=100, quick=40)
    lams = LAMS_QUICK if args.quick else LAMS_FULL
    taus = TAUS_QUICK if args.quick else TAUS_FULL

    from dersim.buckling import GREENHILL, convergence_study, critical_weight, post_buckling
    from dersim.params import RodParams
    from dersim.solvers.bvp import critical_weight_bvp

    # ---- L_r against tau0 -----------------------------------------------------------------
    t0 = time.perf_counter()
    table = {}
    for lam in lams:
        for tw in taus:
            table[lam, tw] = critical_weight(RodParams(lam=lam, eta=1.0, twist_deg=tw), n)
    t_sweep = time.perf_counter() - t0
    if args.quick:
        bvp_keys = [(lams[0], 360.0)]
    else:
        bvp_keys = [(lam, tw) for lam in lams for tw in taus if abs(math.remainder(tw, BVP_EVERY_FULL)) < 1e-9]
    t0 = time.perf_counter()
    bvp = {key: critical_weight_bvp(RodParams(lam=key[0], eta=1.0, twist_deg=key[1])) for key in bvp_keys}
    t_bvp = time.perf_counter() - t0
    rows = []
    for (lam, tw), r in table.items():
        wb = bvp.get((lam, tw), math.nan)
        lr_b = (wb / GREENHILL) ** (1.0 / 3.0) if np.isfinite(wb) else math.nan
        rows.append((lam, 1.0, tw, n, r.converged, r.W_cr, r.W_cr0, r.L_r, r.L_r_greenhill, wb, lr_b,
                     (r.W_cr - wb) / wb if np.isfinite(wb) else math.nan,
                     (r.L_r - lr_b) / lr_b if np.isfinite(wb) else math.nan, fast_twist_limit(lam),
                     r.critical_weights[1] if len(r.critical_weights) > 1 else math.nan, r.wall_time_s))
    write_csv(data / "buckling_fig2b.csv",
              ["lam", "eta", "tau0_deg", "n", "converged", "W_cr", "W_cr0", "L_r", "L_r_greenhill", "W_cr_bvp",
               "L_r_bvp", "rel_diff_W", "rel_diff_L_r", "L_r_fast_twist_limit", "W_cr_second_mode", "wall_s"], rows)
    print(f"Fig. 2b: N = {n}, {len(table)} critical weights in {t_sweep:.1f} s "
          f"({t_sweep / len(table) * 1e3:.0f} ms each), {len(bvp)} continuum points in {t_bvp:.1f} s")
    print("  L_r (discrete, W_cr0 = the same discrete rod untwisted):")
    print("  lambda \\ tau0 " + " ".join(f"{tw:7.0f}" for tw in taus))
    for lam in lams:
        print(f"  {lam:13g} " + " ".join(f"{table[lam, tw].L_r:7.4f}" for tw in taus))
    for key in bvp_keys:
        r = table[key]
        print(f"  lambda = {key[0]:g}, tau0 = {key[1]:g}: W_cr = {r.W_cr:.6f}, continuum {bvp[key]:.6f} "
              f"({(r.W_cr - bvp[key]) / bvp[key]:+.2e})")

    # ---- eta -------------------------------------------------------------------------------
    eta_rows = []
    eta_lams = (lams[0], 0.16)
    for lam in eta_lams:
        ws = {}
        for eta in (0.675, 1.0, 5.0):
            ws[eta] = critical_weight(RodParams(lam=lam, eta=eta, twist_deg=360.0), n, reference=False)
        spread = (max(w.W_cr for w in ws.values()) - min(w.W_cr for w in ws.values())) / ws[1.0].W_cr
        for eta, w in ws.items():
            eta_rows.append((lam, eta, 360.0, n, w.W_cr, spread))
        print(f"  eta = 0.675, 1, 5 at lambda = {lam:g}, tau0 = 360: W_cr = "
              + ", ".join(f"{w.W_cr:.10f}" for w in ws.values()) + f" (spread {spread:.1e})")
    write_csv(data / "buckling_eta.csv", ["lam", "eta", "tau0_deg", "n", "W_cr", "rel_spread"], eta_rows)
    eta_spread = max(r[5] for r in eta_rows)

    # ---- post-buckling ---------------------------------------------------------------------
    ratios = RATIOS_QUICK if args.quick else RATIOS_FULL
    curves = {}
    t0 = time.perf_counter()
    for name, rod in (("ribbon", RodParams(**RIBBON)), ("untwisted", RodParams(lam=0.16, eta=1.0))):
        b = critical_weight(rod, n, reference=False)
        curves[name] = (rod, b, post_buckling(rod, [f * b.W_cr for f in ratios], n=n, buckling=b))
    t_post = time.perf_counter() - t0
    # The continuum's bent state at the same |W| / |W_cr| (its own W_cr), solve_bvp started from
    # the discrete bent state (from the straight state it would stay on the straight branch).
    from dersim.loads import LoadBody
    from dersim.scene import Scene
    from dersim.solvers.bvp import solve_bvp

    bvp_ratios = (1.1,) if args.quick else (1.02, 1.1, 1.3)
    t0 = time.perf_counter()
    bvp_tip = {}
    for name, (rod, b, pb) in curves.items():
        if args.quick and name == "ribbon":
            continue  # about 2 s for the stiff ribbon's collocation: full mode only
        # Untwisted with lambda <= 1: the continuum W_cr is Greenhill's, no eigenproblem needed.
        w_bvp = GREENHILL if rod.twist_deg == 0.0 and rod.lam <= 1.0 else critical_weight_bvp(rod)
        for p in pb.points:
            if any(abs(p.W_ratio - f) < 1e-9 for f in bvp_ratios) and p.bent:
                rb = solve_bvp(Scene(rod=rod, loads=(LoadBody.weight(-p.W_ratio * w_bvp),)), initial=p.result,
                               continuation=1)
                bvp_tip[name, p.W_ratio] = float(np.hypot(*rb.tip[:2])) if rb.converged else math.nan
    t_bvp_post = time.perf_counter() - t0
    tip_rows = []
    for name, (rod, b, pb) in curves.items():
        for p in pb.points:
            tip_rows.append((name, rod.lam, rod.eta, rod.twist_deg, n, b.W_cr, p.W, p.W_ratio, p.tip_deflection,
                             bvp_tip.get((name, p.W_ratio), math.nan), p.tip_height, p.bent, p.stable,
                             p.lowest_eigenvalue, p.converged, p.wall_time_s, p.reason))
        print(f"  post-buckling {name} (lambda = {rod.lam:g}, tau0 = {rod.twist_deg:g}): W_cr = {b.W_cr:.6f}; "
              f"tip = {pb.sqrt_coefficient:.4f} sqrt(W/W_cr - 1) near W_cr (spread {pb.sqrt_spread:.1%}, "
              f"log-log slope {pb.sqrt_exponent:.3f}); " + ", ".join(
                  f"{p.W_ratio:g}: {p.tip_deflection:.4f}" for p in pb.points))
    write_csv(data / "buckling_tip.csv",
              ["case", "lam", "eta", "tau0_deg", "n", "W_cr", "W", "W_ratio", "tip_deflection", "tip_deflection_bvp",
               "tip_z", "bent", "stable", "lowest_eigenvalue", "converged", "wall_s", "reason"], tip_rows)
    print(f"  post-buckling: {len(tip_rows)} equilibria in {t_post:.1f} s; continuum bent states at "
          f"W/W_cr = {', '.join(f'{f:g}' for f in bvp_ratios)} in {t_bvp_post:.1f} s:")
    tip_diffs = []
    for (name, ratio), tb in bvp_tip.items():
        td = [p for p in curves[name][2].points if p.W_ratio == ratio][0].tip_deflection
        tip_diffs.append(abs(td - tb) / tb)
        print(f"    {name} at {ratio:g} W_cr: tip {td:.5f} discrete, {tb:.5f} continuum ({(td - tb) / tb:+.1e})")

    # ---- convergence -----------------------------------------------------------------------
    conv = []
    if args.convergence:
        conv_rows = []
        for spec in CONVERGENCE_RODS:
            study = convergence_study(RodParams(eta=1.0, **spec), CONVERGENCE_NS)
            conv.append(study)
            for row in study["rows"]:
                conv_rows.append((spec["lam"], spec["twist_deg"], row["n"], row["W_cr"], study["W_bvp"],
                                  row["rel_error"], row["order"], row["L_r"], row["L_r_bvp"],
                                  (row["L_r"] - row["L_r_bvp"]) / row["L_r_bvp"], row["wall_time_s"]))
        write_csv(data / "buckling_convergence.csv",
                  ["lam", "tau0_deg", "n", "W_cr", "W_cr_bvp", "rel_error", "order", "L_r", "L_r_bvp",
                   "rel_error_L_r", "wall_s"], conv_rows)
        print("  convergence against the continuum (markdown):")
        print("  | lambda | tau0 | N | W_cr | rel. error | order | L_r error | time [s] |")
        print("  |---|---|---|---|---|---|---|---|")
        for r in conv_rows:
            order = "" if not np.isfinite(r[6]) else f"{r[6]:.2f}"
            print(f"  | {r[0]:g} | {r[1]:g} | {r[2]} | {r[3]:.7f} | {r[5]:+.2e} | {order} | {r[9]:+.1e} | {r[10]:.3f} |")

    # ---- pictures --------------------------------------------------------------------------
    plt = pyplot(args, "buckling_fig2b.png, buckling_tip.png")
    if plt is not None:
        fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
        for lam in lams:
            line, = ax.plot(taus, [table[lam, tw].L_r for tw in taus], "-", lw=1.5, label=f"lambda = {lam:g}")
            pts = [k for k in bvp_keys if k[0] == lam]
            if pts:
                ax.plot([k[1] for k in pts], [(bvp[k] / GREENHILL) ** (1 / 3) for k in pts], "o", ms=4,
                        mfc="none", color=line.get_color())
        ax.set_xlabel("intrinsic twist tau0 [deg]")
        ax.set_ylabel("L_r = (W_cr / W_cr,0)^(1/3)")
        ax.set_title(f"Self-weight buckling (Fig. 2b): lines discrete N = {n}, circles continuum", fontsize=9)
        ax.set_xticks(range(0, 721, 90))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "buckling_fig2b.png")
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
        for name, (rod, b, pb) in curves.items():
            r = np.array([p.W_ratio for p in pb.points])
            d = np.array([p.tip_deflection for p in pb.points])
            line, = ax.plot(r, d, "o-", ms=3, label=f"{name}: lambda = {rod.lam:g}, tau0 = {rod.twist_deg:g}")
            if np.isfinite(pb.sqrt_coefficient):
                rr = np.linspace(1.0, min(r.max(), 1.1), 100)
                ax.plot(rr, pb.sqrt_coefficient * np.sqrt(rr - 1.0), ":", color=line.get_color(), lw=1)
        ax.set_xlabel("|W| / |W_cr|")
        ax.set_ylabel("tip lateral deflection / L")
        ax.set_title("Post-buckling: dotted, C sqrt(|W|/|W_cr| - 1) fitted near W_cr", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "buckling_tip.png")
        plt.close(fig)

    rod, b, pb = curves["ribbon"]
    bent = [p for p in pb.points if p.bent and p.converged and abs(p.W_ratio - RENDER_RATIO) < 1e-9]
    if args.no_render:
        print("[render] skipped buckling_ribbon.png: --no-render")
    elif not bent:
        print("[render] skipped buckling_ribbon.png: no converged bent ribbon at the render load")
    else:
        p = bent[0]
        try:
            render(p.result, out / "buckling_ribbon.png", section="ribbon", show_flow=False,
                   title=f"buckled ribbon: lambda = {rod.lam:g}, tau0 = {rod.twist_deg:g} deg, "
                         f"|W| = {p.W_ratio:g} |W_cr| = {p.W:.3f}")
        except ImportError as exc:
            print(f"[render] skipped buckling_ribbon.png: {exc}")

    # ---- the check -------------------------------------------------------------------------
    check(all(r.converged for r in table.values()), f"all {len(table)} critical weights converged")
    # Second order: the 0.2 % demanded at N = 100 scales like 1/N^2 (the error coefficient e N^2 is
    # -0.52 untwisted, for every lambda: docs/buckling.md).
    g = [table[lam, 0.0].W_cr for lam in lams]
    g_tol = 2e-3 * max(1.0, (100.0 / n) ** 2)
    check(max(abs(w - GREENHILL) / GREENHILL for w in g) < g_tol,
          f"tau0 = 0: |W_cr| = {min(g):.5f}..{max(g):.5f}, Greenhill {GREENHILL:.5f} within {g_tol:.2%}")
    diffs = [abs(table[k].W_cr - bvp[k]) / bvp[k] for k in bvp_keys]
    check(max(diffs) < 5e-3, f"discrete and continuum W_cr agree within 0.5 % at {len(diffs)} points "
          f"(largest {max(diffs):.1e})")
    aniso = [lam for lam in lams if lam < 1.0]
    grows = all(np.all(np.diff([table[lam, tw].L_r for tw in taus]) > -1e-9)
                and table[lam, taus[-1]].L_r > 1.01 for lam in aniso)
    check(grows, "L_r grows with tau0 for every lambda < 1")
    more = all(np.all(np.diff([table[lam, tw].L_r for lam in lams]) < 1e-9) for tw in taus if tw > 0)
    check(more, "at every tau0 > 0, the smaller lambda has the larger L_r")
    below = all(table[lam, tw].L_r < fast_twist_limit(lam) + 1e-9 for lam in lams for tw in taus)
    check(below, "L_r stays below the fast-twist limit (2/(1+lambda))^(1/3)")
    if 1.0 in lams:
        iso = max(abs(table[1.0, tw].L_r - 1.0) for tw in taus)
        check(iso < 1e-6, f"lambda = 1 (isotropic section): L_r = 1 at every tau0 (largest deviation {iso:.1e})")
    check(eta_spread < 1e-6, f"eta = 0.675, 1, 5 give the same W_cr (relative spread {eta_spread:.1e})")
    for name, (rod, b, pb) in curves.items():
        ok = all(p.converged for p in pb.points)
        straight = all(p.tip_deflection < 1e-6 for p in pb.points if p.W_ratio < 1.0)
        bent_ok = all(p.bent and p.stable for p in pb.points if p.W_ratio > 1.0)
        p110 = [p for p in pb.points if abs(p.W_ratio - 1.1) < 1e-9]
        check(ok and straight and bent_ok and (not p110 or p110[0].tip_deflection > 0.05),
              f"{name}: straight below W_cr, bent and stable above it "
              f"(tip {p110[0].tip_deflection:.3f} at 1.1 W_cr)" if p110 else f"{name}: straight below, bent above")
        check(0.42 < pb.sqrt_exponent < 0.55 and pb.sqrt_spread < 0.1,
              f"{name}: supercritical pitchfork, tip ~ (W/W_cr - 1)^{pb.sqrt_exponent:.3f} near W_cr")
    tip_tol = 1e-2 * max(1.0, (100.0 / n) ** 2)  # second order, like W_cr
    check(tip_diffs and max(tip_diffs) < tip_tol,
          f"post-buckled tip deflections agree with the continuum's bent states within {tip_tol:.0%} "
          f"(largest difference {max(tip_diffs):.1e} at {len(tip_diffs)} points)" if tip_diffs else "no continuum bent state")
    if conv:
        orders = [row["order"] for study in conv for row in study["rows"][1:] if row["n"] <= 100]
        check(all(1.7 < p < 2.3 for p in orders),
              f"second-order convergence to the continuum (orders {min(orders):.2f}..{max(orders):.2f} up to N = 100)")
    check.compare(grows, "paper: L_r grows with tau0")
    check.compare(more, "paper: chirality helps more for small lambda (ribbons) than for rods")
    check.compare(eta_spread < 1e-6, "paper: eta does not change the critical length")
    check.finish()


if __name__ == "__main__":
    main()
