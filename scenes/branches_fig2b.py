"""Self-weight buckling by continuation: the post-buckling branches and Fig. 2b as one curve.

The paper's Fig. 2b (Section 3.2) gives the critical length of upright chiral ribbons and rods
under their own weight against the intrinsic twist tau0; ``scenes/buckling_fig2b.py`` computes it
as one generalized eigenproblem per (lambda, tau0) (``dersim.buckling.critical_weight``). This
scene gets the same numbers from the equilibria themselves, by continuation (``dersim.branch``):

1. Bifurcation diagrams. For the rods of buckling_fig2b.py (lambda = 0.0022 and 0.16 at
   tau0 = 0, 180, 360, 720 deg, eta = 1; the paper's flexible ribbon, lambda = 0.0022,
   eta = 0.675, tau0 = 360 deg; and the isotropic rod, lambda = 1), the upright straight rod is
   continued in W from 0 to -1.5 |W_cr| (``continuation``). Its first branch point (BP1: one
   eigenvalue of the stiffness crosses zero, two for the isotropic rod) is located, the branch is
   switched there in both directions along the null vector (``switching.switch``) and the bent
   branches are followed to -1.5 |W_cr|. ``renders/branches_fig2b.png``: the tip's signed lateral
   deflection against |W| (the pitchfork), stable solid, unstable dashed.
2. Fig. 2b as one curve. The branch point of the untwisted rod (tau0 = 0) is followed in
   (W, tau0) from 0 to 720 deg by ``locus`` (a minimally augmented system), once per lambda
   (0.0022, 0.01, 0.05, 0.16, 0.5); L_r = (W_cr(tau0) / W_cr(0))^(1/3) along it is the paper's
   curve. The isotropic rod's branch point is double (it buckles in any plane): ``locus``
   refuses it, and its L_r is 1 at every twist anyway. ``renders/branches_fig2b_locus.png``.

The same from the command line (one rod; ``dersim plot`` draws the CSV):
    dersim branch --lam 0.0022 --eta 1 --twist-deg 360 --W 0 --param W --to -18 --switch --out b.csv
    dersim branch --lam 0.0022 --eta 1 --twist-deg 0 --W 0 --param W --to -12 --locus twist_deg --locus-to 720 --out l.csv
    dersim plot b.csv --kind branch --quantity tip_x --out b.png

Run:   python scenes/branches_fig2b.py [--quick] [--out DIR] [--n N] [--no-plot]
       Pictures go to DIR and data to DATA: DIR/data with --out DIR, else renders/ and out/scenes/.
Time:  about 15 s with --quick (N = 24: lambda = 0.0022 at tau0 = 0 and 360 deg and lambda = 1;
       one locus, to 360 deg); about 2 min in full (N = 100: 10 rods, 5 loci of 41-43 points, 3-5 s
       each), on a 2-core CPU.
Writes in DATA: branches_fig2b.csv (every point of every branch), branches_fig2b_events.csv (the
branch points), branches_fig2b_locus.csv (the loci, with L_r), branches_fig2b.json (the summary);
with matplotlib DIR/branches_fig2b.png and DIR/branches_fig2b_locus.png.
Check: the straight rod's branch points up to 1.5 |W_cr| (one, or two for the twisted rods whose
second mode lies below 1.5 |W_cr|) are simple (double for lambda = 1) and lie at the eigenproblem's
critical weights within 1e-8 relative; the straight rod is stable before BP1 and gains 1 (2)
unstable modes at each; both branches switched at BP1 reach 1.5 |W_cr|, bent, with
every point stable, |W| growing along them (a supercritical pitchfork), half-turn images of each
other, and their end agrees with the relaxation's post-buckled state (``post_buckling``) within
1e-6; each locus reaches 720 deg with its unfolding parameter mu at round-off, and |W| on it
agrees with ``critical_weight`` at the same twist within 1e-8 relative at every point checked;
L_r grows with tau0 along each locus, more for smaller lambda; the double branch point's locus
is refused.
"""

from __future__ import annotations

import math
import time

import numpy as np

from _common import Checks, edges, out_dirs, parse_args, pyplot, write_csv, write_json

# The rods of the bifurcation diagrams: (label, lambda, eta, tau0)
RODS_FULL = tuple((f"lam{lam:g}_tau{tw:g}", lam, 1.0, tw) for lam in (0.0022, 0.16) for tw in (0.0, 180.0, 360.0, 720.0)) + (
    ("ribbon_eta0.675_tau360", 0.0022, 0.675, 360.0), ("isotropic_tau360", 1.0, 1.0, 360.0))
RODS_QUICK = (("lam0.0022_tau0", 0.0022, 1.0, 0.0), ("lam0.0022_tau360", 0.0022, 1.0, 360.0),
              ("isotropic_tau0", 1.0, 1.0, 0.0))
LOCUS_LAMS_FULL = (0.0022, 0.01, 0.05, 0.16, 0.5)
LOCUS_LAMS_QUICK = (0.0022,)
LOCUS_TO_FULL, LOCUS_TO_QUICK = 720.0, 360.0
CHECK_TWISTS_FULL = (45.0, 90.0, 180.0, 270.0, 360.0, 540.0, 720.0)  # locus points nearest these
CHECK_TWISTS_QUICK = (90.0, 180.0, 360.0)
END_RATIO = 1.5  # continue to W = -END_RATIO |W_cr|
REL_TOL_BP = 1e-8


def weight_scene(lam, eta, tw):
    from dersim import LoadBody, RodParams, Scene

    return Scene(RodParams(lam=lam, eta=eta, twist_deg=tw), 0.0, (LoadBody.weight(0.0),))


def lateral(p) -> float:
    return float(np.hypot(p.tip[0], p.tip[1]))


def diagram(label, lam, eta, tw, n, ds_max):
    """The straight branch in W from 0, its first branch point, and the two switched branches."""
    from dersim.branch import continuation
    from dersim.branch.switching import switch
    from dersim.buckling import critical_weight
    from dersim.buckling.post import post_buckling
    from dersim.params import RodParams

    rod = RodParams(lam=lam, eta=eta, twist_deg=tw)
    ref = critical_weight(rod, n, reference=False)
    end = -END_RATIO * ref.W_cr
    t0 = time.perf_counter()
    straight = continuation(weight_scene(lam, eta, tw), "W", end, n=n, ds=0.1, ds_max=ds_max, max_points=200)
    bps = [e for e in straight.events if e.type == "branch_point"]
    bent = switch(straight, bps[0], to=end, ds=0.05, ds_max=ds_max, max_points=200) if bps else []
    wall = time.perf_counter() - t0
    relax = post_buckling(rod, [END_RATIO * ref.W_cr], n=n, buckling=ref).points[0]
    # the eigenproblem's critical weights up to the branch's end, each as often as its multiplicity
    weights = [float(w) for w in ref.critical_weights if w < END_RATIO * ref.W_cr]
    return {"label": label, "lam": lam, "eta": eta, "tau0": tw, "W_cr": ref.W_cr, "weights": weights, "end": end,
            "straight": straight, "bps": bps, "bent": bent, "wall": wall, "relax": relax}


def expected_weights(d):
    """The branch points' |W|, each repeated by its multiplicity, against the eigenproblem's list."""
    got = [abs(e.value) for e in d["bps"] for _ in range(e.multiplicity)]
    want = d["weights"]
    if len(got) != len(want):
        return got, want, math.inf
    return got, want, max(abs(g - w) / w for g, w in zip(got, want))


def follow_locus(lam, n, to2, ds_max):
    """The branch point of the untwisted rod followed in (W, tau0) from 0 to ``to2``."""
    from dersim.branch import continuation
    from dersim.branch.locus import locus

    sc = weight_scene(lam, 1.0, 0.0)
    t0 = time.perf_counter()
    b = continuation(sc, "W", -12.0, n=n, ds=0.1, ds_max=2.0, max_points=60)
    bp = [e for e in b.events if e.type == "branch_point"][0]
    loc = locus(bp, sc, "W", "twist_deg", to2, n=n, ds=0.05, ds_max=ds_max, max_points=200)
    return bp, loc, time.perf_counter() - t0


def main(argv=None):
    args = parse_args(__doc__, argv)
    check = Checks("self-weight buckling by continuation (Fig. 2b)")
    out, data = out_dirs(args)
    n = edges(args, full=100, quick=24)
    rods = RODS_QUICK if args.quick else RODS_FULL
    locus_lams = LOCUS_LAMS_QUICK if args.quick else LOCUS_LAMS_FULL
    to2 = LOCUS_TO_QUICK if args.quick else LOCUS_TO_FULL
    check_twists = CHECK_TWISTS_QUICK if args.quick else CHECK_TWISTS_FULL
    ds_max = 0.5 if args.quick else 0.25

    from dersim.buckling import critical_weight
    from dersim.params import RodParams

    # ---- 1. the bifurcation diagrams --------------------------------------------------------
    diagrams = [diagram(*rod, n=n, ds_max=ds_max) for rod in rods]
    rows, ev_rows = [], []
    print(f"Bifurcation diagrams in W, N = {n} (straight rod from W = 0 to -{END_RATIO:g} |W_cr|, switched at BP1):")
    for d in diagrams:
        for b, kind in [(d["straight"], "straight")] + [(b, "bent") for b in d["bent"]]:
            for p in b.points:
                rows.append((d["label"], d["lam"], d["eta"], d["tau0"], n, kind, b.id, b.parent or "", p.index, p.label,
                             p.value, abs(p.value) / d["W_cr"], p.Mbar, p.tip[0], p.tip[1], p.tip[2], lateral(p),
                             "" if p.stable is None else int(p.stable), p.unstable_modes, p.neutral_modes,
                             p.lowest_eigenvalue))
        k = 0
        for e in d["straight"].events:
            want = d["weights"][k] if e.type == "branch_point" and k < len(d["weights"]) else math.nan
            k += e.multiplicity if e.type == "branch_point" else 0
            rel = (abs(e.value) - want) / want
            ev_rows.append((d["label"], d["lam"], d["eta"], d["tau0"], n, e.label, e.type, e.value, want, rel,
                            e.multiplicity, e.unstable_before, e.unstable_after))
            print(f"  {d['label']:24s} {e.label} ({e.type}, multiplicity {e.multiplicity}) at W = {e.value:.12f}; "
                  f"eigenproblem critical weight {want:.12f} ({rel:+.1e}); unstable modes "
                  f"{e.unstable_before} -> {e.unstable_after}")
        for b in d["bent"]:
            last = b.points[-1]
            print(f"    bent branch {b.id} ({b.parent}): {len(b.points)} points, {b.reason}; at W = {last.value:.4f}: "
                  f"tip lateral {lateral(last):.6f}, height {last.tip[2]:.6f}, Mbar {last.Mbar:.6f}, "
                  f"stable {last.stable}")
        r = d["relax"]
        print(f"    relaxation (post_buckling) at {END_RATIO:g} |W_cr|: tip lateral {r.tip_deflection:.6f}, "
              f"height {r.tip_height:.6f}; {d['wall']:.1f} s for the branches")
    write_csv(data / "branches_fig2b.csv",
              ["rod", "lam", "eta", "tau0_deg", "n", "branch_kind", "branch", "parent", "index", "label", "W",
               "W_ratio", "Mbar", "tip_x", "tip_y", "tip_z", "tip_lateral", "stable", "unstable_modes",
               "neutral_modes", "lowest_eigenvalue"], rows)
    write_csv(data / "branches_fig2b_events.csv",
              ["rod", "lam", "eta", "tau0_deg", "n", "label", "type", "W", "W_cr_eigenproblem", "rel_diff",
               "multiplicity", "unstable_before", "unstable_after"], ev_rows)

    # ---- 2. Fig. 2b as one curve per lambda ------------------------------------------------
    loci, loc_rows, loc_checks = {}, [], []
    print(f"Fig. 2b by locus: the branch point followed in (W, tau0) from 0 to {to2:g} deg, N = {n}:")
    for lam in locus_lams:
        bp, loc, wall = follow_locus(lam, n, to2, ds_max=0.5)
        loci[lam] = (bp, loc, wall)
        w0 = abs(loc.points[0].values[0])
        tws = np.array([p.values[1] for p in loc.points])
        for p in loc.points:
            loc_rows.append((lam, 1.0, n, p.index, p.values[0], p.values[1], (abs(p.values[0]) / w0) ** (1 / 3), p.mu,
                             p.newton))
        # critical_weight at the twists of the locus points nearest the check twists (and its end)
        picks = sorted({int(np.argmin(np.abs(tws - tw))) for tw in check_twists} | {len(tws) - 1})
        diffs = []
        for i in picks:
            p = loc.points[i]
            ref = critical_weight(RodParams(lam=lam, eta=1.0, twist_deg=p.values[1]), n, reference=False).W_cr
            rel = (abs(p.values[0]) - ref) / ref
            diffs.append(rel)
            loc_checks.append((lam, p.values[1], p.values[0], ref, rel))
        lr_end = (abs(loc.points[-1].values[0]) / w0) ** (1 / 3)
        print(f"  lambda = {lam:g}: {len(loc.points)} points, {loc.reason}, {wall:.1f} s; |W_cr| {w0:.6f} -> "
              f"{abs(loc.points[-1].values[0]):.6f} at {tws[-1]:g} deg (L_r = {lr_end:.4f}); max |mu| "
              f"{max(abs(p.mu) for p in loc.points):.1e}; against critical_weight at tau0 = "
              + ", ".join(f"{loc.points[i].values[1]:.2f}" for i in picks) + f": largest {max(map(abs, diffs)):.1e}")
    write_csv(data / "branches_fig2b_locus.csv",
              ["lam", "eta", "n", "index", "W", "tau0_deg", "L_r", "mu", "newton"], loc_rows)

    # The isotropic rod's branch point is double: its locus is refused.
    refused = ""
    iso = [d for d in diagrams if d["lam"] == 1.0 and d["bps"]]
    if iso:
        from dersim.branch.locus import locus

        try:
            locus(iso[0]["bps"][0], weight_scene(1.0, 1.0, iso[0]["tau0"]), "W", "twist_deg", 720.0, n=n)
        except ValueError as exc:
            refused = str(exc)
        print(f"  lambda = 1: locus of its double branch point: "
              f"{'refused: ' + refused if refused else 'NOT refused'}")

    write_json(data / "branches_fig2b.json", {
        "n": n,
        "rods": [{"rod": d["label"], "lam": d["lam"], "eta": d["eta"], "tau0_deg": d["tau0"], "W_cr": d["W_cr"],
                  "critical_weights": d["weights"],
                  "branch_points": [{"label": e.label, "W": e.value, "multiplicity": e.multiplicity,
                                     "unstable_before": e.unstable_before, "unstable_after": e.unstable_after}
                                    for e in d["bps"]],
                  "branch_points_rel_diff": expected_weights(d)[2],
                  "bent_end_tip_lateral": [lateral(b.points[-1]) for b in d["bent"]],
                  "relaxation_tip_lateral": d["relax"].tip_deflection, "wall_s": d["wall"]} for d in diagrams],
        "loci": [{"lam": lam, "points": len(loc.points), "reason": loc.reason, "wall_s": wall,
                  "W_cr_start": loc.points[0].values[0], "W_cr_end": loc.points[-1].values[0],
                  "tau0_end": loc.points[-1].values[1],
                  "L_r_end": (abs(loc.points[-1].values[0]) / abs(loc.points[0].values[0])) ** (1 / 3)}
                 for lam, (bp, loc, wall) in loci.items()],
        "locus_vs_critical_weight": [{"lam": c[0], "tau0_deg": c[1], "W_locus": c[2], "W_cr": c[3], "rel_diff": c[4]}
                                     for c in loc_checks],
        "double_locus_refused": refused})

    # ---- pictures --------------------------------------------------------------------------
    plt = pyplot(args, "branches_fig2b.png, branches_fig2b_locus.png")
    if plt is not None:
        lams = sorted({d["lam"] for d in diagrams})
        fig, axes = plt.subplots(1, len(lams), figsize=(4.2 * len(lams), 4.4), dpi=110, squeeze=False)
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for ax, lam in zip(axes[0], lams):
            for k, d in enumerate([d for d in diagrams if d["lam"] == lam]):
                c = colors[k % len(colors)]
                # signed lateral deflection: along the first bent branch's end tip direction
                u = np.array(d["bent"][0].points[-1].tip[:2]) if d["bent"] else np.array([1.0, 0.0])
                u = u / max(np.linalg.norm(u), 1e-300)
                name = f"tau0 = {d['tau0']:g}" + (f", eta = {d['eta']:g}" if d["eta"] != 1.0 else "")
                for j, b in enumerate([d["straight"]] + d["bent"]):
                    w = np.array([abs(p.value) for p in b.points])
                    y = np.array([float(np.dot(p.tip[:2], u)) for p in b.points])
                    st = np.array([bool(p.stable) for p in b.points])
                    for lo in range(len(b.points) - 1):
                        ax.plot(w[lo:lo + 2], y[lo:lo + 2], "-" if st[lo] and st[lo + 1] else "--", color=c, lw=1.4,
                                label=name if (j == 0 and lo == 0) else None)
                for e in d["bps"]:
                    ax.plot([abs(e.value)], [0.0], "s", color=c, ms=5)
            ax.set_xlabel("|W| = m g L^2 / (EI)_y")
            ax.set_ylabel("tip lateral deflection / L (signed)")
            ax.set_title(f"lambda = {lam:g}: solid stable, dashed unstable, squares: BPs", fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        fig.suptitle(f"Self-weight buckling by continuation in W and branch switching (N = {n})", fontsize=10)
        fig.tight_layout()
        fig.savefig(out / "branches_fig2b.png")
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
        for k, (lam, (bp, loc, wall)) in enumerate(loci.items()):
            c = colors[k % len(colors)]
            w0 = abs(loc.points[0].values[0])
            tw = [p.values[1] for p in loc.points]
            ax.plot(tw, [(abs(p.values[0]) / w0) ** (1 / 3) for p in loc.points], ".-", ms=3, color=c, lw=1.4,
                    label=f"lambda = {lam:g}")
            pts = [cc for cc in loc_checks if cc[0] == lam]
            ax.plot([cc[1] for cc in pts], [(cc[3] / w0) ** (1 / 3) for cc in pts], "o", mfc="none", color=c, ms=7)
        ax.axhline(1.0, color="0.5", lw=1, ls=":", label="lambda = 1 (double BP: no locus; L_r = 1)")
        ax.set_xlabel("intrinsic twist tau0 [deg]")
        ax.set_ylabel("L_r = (W_cr / W_cr,0)^(1/3)")
        ax.set_title(f"Fig. 2b as one curve per lambda: the branch point's locus in (W, tau0), N = {n}\n"
                     "(dots: locus points; circles: critical_weight eigenproblem)", fontsize=9)
        ax.set_xticks(range(0, int(to2) + 1, 90))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "branches_fig2b_locus.png")
        plt.close(fig)

    # ---- the check -------------------------------------------------------------------------
    for d in diagrams:
        lab, bps, s = d["label"], d["bps"], d["straight"]
        mult = 2 if d["lam"] == 1.0 else 1
        got, want, rel = expected_weights(d)
        simple = bool(bps) and all(e.multiplicity == mult for e in bps) and s.completed
        check(simple and rel < REL_TOL_BP,
              f"{lab}: {len(bps)} {'double' if mult == 2 else 'simple'} branch point(s) up to {END_RATIO:g} |W_cr|, "
              f"at |W| = {', '.join(f'{abs(e.value):.10f}' for e in bps)}: the eigenproblem's critical weights "
              f"{', '.join(f'{w:.10f}' for w in want)} within {rel:.1e} relative"
              + ("" if s.completed else f" -- the straight branch did not reach the end: {s.reason}") if bps
              else f"{lab}: no branch point found ({s.reason})")
        if not bps:
            continue
        wb = abs(bps[0].value)
        before = [p for p in s.points if abs(p.value) < wb * (1 - 1e-6)]
        after = [p for p in s.points if abs(p.value) > wb * (1 + 1e-6)]
        # between BP_k and BP_k+1 the straight rod has (multiplicity x k) unstable modes
        counts = all(p.unstable_modes == mult * sum(abs(p.value) > abs(e.value) * (1 + 1e-6) for e in bps)
                     for p in after if all(abs(abs(p.value) - abs(e.value)) > 1e-6 * wb for e in bps))
        check(all(p.stable and p.unstable_modes == 0 for p in before) and after and counts
              and max(lateral(p) for p in s.points) < 1e-9,
              f"{lab}: the straight rod stays straight, stable below BP1, with {mult} more unstable mode(s) past each "
              f"branch point")
        bent = d["bent"]
        ok = len(bent) == 2 and all(b.completed and abs(b.points[-1].value - d["end"]) < 1e-9 for b in bent)
        stable = ok and all(p.stable and p.unstable_modes == 0 for b in bent for p in b.points[1:])
        grows = ok and all(np.all(np.diff([abs(p.value) for p in b.points]) > 0) for b in bent)
        ends = [lateral(b.points[-1]) for b in bent] if ok else [math.nan]
        mirror = ok and float(np.max(np.abs(bent[0].points[-1].tip[:2] + bent[1].points[-1].tip[:2]))) < 1e-8
        check(ok and stable and grows and mirror and min(ends) > 0.1,
              f"{lab}: both bent branches reach {END_RATIO:g} |W_cr| (tip lateral {ends[0]:.4f}), every point stable, "
              f"|W| growing from the branch point (supercritical), half-turn images of each other")
        r = d["relax"]
        dev = abs(ends[0] - r.tip_deflection) if ok else math.nan
        check(r.converged and r.bent and dev < 1e-6,
              f"{lab}: the bent branch's end agrees with the relaxation's post-buckled state at {END_RATIO:g} |W_cr| "
              f"(tip {ends[0]:.6f} against {r.tip_deflection:.6f}, difference {dev:.1e})")
    for lam, (bp, loc, wall) in loci.items():
        pts = [c for c in loc_checks if c[0] == lam]
        worst = max(abs(c[4]) for c in pts)
        mu = max(abs(p.mu) for p in loc.points)
        check(loc.completed and abs(loc.points[-1].values[1] - to2) < 1e-9 and mu < 1e-8 and worst < REL_TOL_BP,
              f"lambda = {lam:g}: the locus reaches tau0 = {to2:g} deg (mu <= {mu:.0e}) and agrees with critical_weight "
              f"at {len(pts)} twists within {worst:.1e} relative")
        w = np.array([abs(p.values[0]) for p in loc.points])
        check(np.all(np.diff(w) > 0) and w[-1] > 1.03 * w[0],
              f"lambda = {lam:g}: L_r grows along the locus, 1 -> {(w[-1] / w[0]) ** (1 / 3):.4f} at {to2:g} deg")
    if len(loci) > 1:
        ends = [(abs(loc.points[-1].values[0]) / abs(loc.points[0].values[0])) for lam, (bp, loc, wall) in
                sorted(loci.items())]
        check(np.all(np.diff(ends) < 0), "at the locus's end the smaller lambda has the larger L_r")
    if iso:
        check("double" in refused, "lambda = 1: the locus of the double branch point is refused")
    check.finish()


if __name__ == "__main__":
    main()
