"""Largest root bending moment against the intrinsic twist: the paper's Fig. 5.

Mbar_max(tau0) = max over psi0 in [0, 180] deg of the root bending moment
Mbar = sqrt((m(0).e_x(0))^2 + (m(0).e_y(0))^2), for the five study cases of Table 2 at C_Y = 30:
flexible ribbon, eelgrass (buoyant), cattail leaf (ribbon laws), weightless rod and daffodil stem
(circular law), each with its own lambda, eta and W. The paper: the ribbon-like cases peak near
tau0 ~ 120-150 deg, the circular ones decrease with tau0 towards a constant.

How each point is solved (``--start``):
  cold (default)  every (tau0, psi0) from the unloaded straight rod, in batches: the closest
                  analogue of the paper's path (continuation in C_Y from 0 at fixed psi0);
  warm            along each psi0 sweep, each point from its neighbour's equilibrium.
Warm starts follow branches past their folds (the cattail leaf at tau0 = 0 loses its
psi0 <-> 180 - psi0 symmetry), so they are an option, not the default.
Several equilibria coexist (docs/physics.md, "More than one equilibrium"), so Mbar_max is taken over states that
hold: the untwisted rods clamped with a principal axis along the flow (tau0 = 0, psi0 = 0, 90,
180), which a solve from the straight rod never pushes out of their plane, and (full run) the
largest point of each psi0 sweep are pushed sideways and relaxed by damped dynamics; a state that
leaves is replaced by the one it settles on and the next largest is tried (the weightless rod at
tau0 = 0, psi0 = 90 buckles sideways, 10.59 -> 8.60; so does the cattail leaf edge-on). The full
run also adds psi0* +- 2.5 and 5 deg around each sweep's peak, which is sharp for the circular
rods (``--no-refine`` leaves them out).

Run:   python scenes/root_moment_fig5.py [--quick] [--out DIR] [--n N] [--start cold|warm]
       Pictures go to DIR and data to DATA: DIR/data with --out DIR, else renders/ and out/scenes/.
Time:  1.5 s with --quick (N = 24, tau0 in {0, 150, 360}, psi0 in {0, 45, 90, 135}, only the
       mirror-symmetric points probed); in full (N = 50, tau0 every 30 deg, psi0 every 15 deg:
       1625 equilibria, 500 refinements, ~140 probes) 5.9 s cold, measured on a 2-core CPU.
Writes in DATA: fig5_root_moment.csv (every point, with its probe status), fig5_mbar_max.csv
(Mbar_max and its psi0 per case and tau0), fig5_root_moment.json; with matplotlib DIR/fig5_root_moment.png.
Check (full): all points converged; twist raises each ribbon-like case's Mbar_max above its
untwisted value and lowers the weightless rod's. Reported against the paper without deciding the
exit status: where the ribbons peak (paper: 120-150 deg) and whether the circular cases decrease
with tau0 (the daffodil does not, here: see docs/scenes.md). Quick: the weightless rod has
Mbar_max(0) > Mbar_max(360) and the flexible ribbon Mbar_max(150) > Mbar_max(0).
"""

from __future__ import annotations

import numpy as np

from _common import (Checks, edges, mirror_symmetric, out_dirs, parse_args, probe_keys, progress_bar,
                     pyplot, retried, retry_unconverged, solve_all, stability, stable_extremum, write_csv,
                     write_json)

CASES = ("flexible-ribbon", "eelgrass", "cattail", "weightless-rod", "daffodil")
RIBBON_LIKE = ("flexible-ribbon", "eelgrass", "cattail")


def scene(case_name, tw, psi0):
    from dersim import AeroLaw, LoadAero, LoadBody, Scene, get_case

    case = get_case(case_name)
    loads = (LoadBody.weight(case.W),) if case.W else ()
    loads += (LoadAero(case.cauchy, AeroLaw.for_section(case.section)),)
    return Scene(case.rod(twist_deg=tw), psi0, loads)


def extra_args(parser):
    parser.add_argument("--start", choices=("cold", "warm"), default="cold",
                        help="cold: every point from the straight rod (default); warm: each psi0 "
                             "from its neighbour along the sweep")
    parser.add_argument("--no-refine", action="store_true",
                        help="full run: do not add psi0 points around each sweep's peak")


def solve_warm(jobs, psis, n):
    """Along each psi0 sweep, each point warm-started from the previous one."""
    from dersim.solvers import solve_batch

    out = []
    with progress_bar(len(jobs), "Fig. 5 (warm)") as bar:
        prev = None
        for k, (cname, tw, p) in enumerate(jobs):
            first = p == psis[0]
            r = solve_batch([scene(cname, tw, p)], n,
                            initial=None if first or prev is None or not prev.converged else [prev])[0]
            out.append(r)
            prev = r
            bar.update()
    return retry_unconverged([scene(*j) for j in jobs], out, n)


def main(argv=None):
    args = parse_args(__doc__, argv, extra=extra_args)
    check = Checks(f"largest root bending moment (Fig. 5), {args.start} starts")
    out, data = out_dirs(args)
    n = edges(args, full=50, quick=24)
    if args.quick:
        taus, psis = [0.0, 150.0, 360.0], [0.0, 45.0, 90.0, 135.0]
    else:
        taus, psis = [float(t) for t in range(0, 721, 30)], [float(p) for p in range(0, 181, 15)]
    refine = not args.quick and not args.no_refine

    jobs = [(c, tw, p) for c in CASES for tw in taus for p in psis]
    if args.start == "warm":
        solved = solve_warm(jobs, psis, n)
    else:
        solved = solve_all([scene(*j) for j in jobs], n, desc="Fig. 5", chunk=len(psis))
    results = dict(zip(jobs, solved))
    refined = set()
    status = {}
    scene_of = lambda k: scene(*k)  # noqa: E731
    mbar = lambda r: r.root_bending_moment  # noqa: E731

    # Untwisted rods with a principal axis along the flow stay in their plane when solved from the
    # straight rod: push each sideways.
    probe_keys([k for k in jobs if mirror_symmetric(k[1], k[2])], results, scene_of, n, status, value=mbar)

    if refine:
        # The peak over psi0 can be sharp (the weightless rod near psi0 = 90): add psi0* +- 2.5, 5
        # around each sweep's largest point.
        extra = []
        for c in CASES:
            for tw in taus:
                good = [p for p in psis if results[(c, tw, p)].converged]
                if not good:
                    continue
                best = max(good, key=lambda p: results[(c, tw, p)].root_bending_moment)
                extra += [(c, tw, best + d) for d in (-5.0, -2.5, 2.5, 5.0) if 0.0 <= best + d <= 180.0]
        for k, r in zip(extra, solve_all([scene(*k) for k in extra], n, desc="Fig. 5 refine", chunk=16)):
            results[k] = r
            refined.add(k)

    # Mbar_max: the largest Mbar over psi0 among states that survive a sideways push (full run;
    # --quick only probes the mirror-symmetric points).
    argmax = {}
    for c in CASES:
        for tw in taus:
            keys = sorted(k for k in results if k[0] == c and k[1] == tw)
            if args.quick:
                good = [k for k in keys if results[k].converged]
                argmax[(c, tw)] = max(good, key=lambda k: mbar(results[k])) if good else None
            else:
                argmax[(c, tw)] = stable_extremum(keys, results, scene_of, n, status, value=mbar,
                                                  tag="Fig. 5 ")

    keys = sorted(results)
    labels = [f"{c} tau0={tw:g} psi0={p:g}" for c, tw, p in keys]
    check.converged([results[k] for k in keys], labels)
    rows = []
    for k in keys:
        r = results[k]
        rows.append((*k, int(k in refined), r.converged, r.root_bending_moment, r.drag, r.tip[0], r.tip[1],
                     r.tip[2], len(r.curvature_nodes), status.get(k, ""), stability(r),
                     retried(r)))
    write_csv(data / "fig5_root_moment.csv",
              ["case", "tau0_deg", "psi0_deg", "refined", "converged", "Mbar", "D", "tip_x", "tip_y", "tip_z",
               "node_count", "probe", "solver_stability", "retry"], rows)

    mmax = {c: {} for c in CASES}
    max_rows = []
    for c in CASES:
        for tw in taus:
            k = argmax[(c, tw)]
            bad = sum(1 for kk in keys if kk[0] == c and kk[1] == tw and not results[kk].converged)
            m = results[k].root_bending_moment if k else float("nan")
            mmax[c][tw] = m
            max_rows.append((c, tw, m, k[2] if k else float("nan"), status.get(k, "") if k else "",
                             stability(results[k]) if k else "", bad))
    write_csv(data / "fig5_mbar_max.csv",
              ["case", "tau0_deg", "Mbar_max", "psi0_at_max_deg", "probe", "solver_stability", "unconverged"],
              max_rows)

    peaks = {}
    print(f"Mbar_max(tau0), N = {n}, {args.start} starts{', psi0 refined near the peak' if refine else ''}:")
    print("  tau0 " + "".join(f"{c:>22s}" for c in CASES) + "   (Mbar_max @ psi0)")
    flagged = 0
    for tw in taus:
        cells = []
        for c in CASES:
            k = argmax[(c, tw)]
            mark = "*" if k and stability(results[k]) == "unstable" else " "
            flagged += mark == "*"
            cells.append(f"{mmax[c][tw]:.3f} @ {k[2]:5.1f}{mark}" if k else "nan ")
        print(f"  {tw:4g} " + "".join(f"{cell:>22s}" for cell in cells))
    if flagged:
        print(f"  * {flagged} maxima hold under the sideways push but the solver's stiffness-eigenvalue test calls "
              "them unstable (Result.stable is False); see docs/scenes.md")
    for c in CASES:
        vals = np.array([mmax[c][tw] for tw in taus])
        i = int(np.nanargmax(vals))
        peaks[c] = {"tau0_deg": taus[i], "Mbar_max": float(vals[i]), "at_tau0_0": float(vals[0]),
                    "at_last": float(vals[-1])}
        print(f"  {c}: peak {vals[i]:.3f} at tau0 = {taus[i]:g} deg (tau0 = 0: {vals[0]:.3f}, "
              f"{taus[-1]:g} deg: {vals[-1]:.3f})")
    write_json(data / "fig5_root_moment.json",
               {"n": n, "start": args.start, "refined": refine, "tau0_deg": taus, "psi0_deg": psis,
                "Mbar_max": {c: [mmax[c][tw] for tw in taus] for c in CASES},
                "psi0_at_max_deg": {c: [argmax[(c, tw)][2] if argmax[(c, tw)] else None for tw in taus]
                                    for c in CASES},
                "peaks": peaks,
                "probes": [{"case": k[0], "tau0_deg": k[1], "psi0_deg": k[2], "status": v} for k, v in status.items()],
                "unconverged": [lab for lab, k in zip(labels, keys) if not results[k].converged]})

    plt = pyplot(args, "fig5_root_moment.png")
    if plt is not None:
        fig, ax = plt.subplots(figsize=(6.5, 4.2), dpi=110)
        for c in CASES:
            ax.plot(taus, [mmax[c][tw] for tw in taus], "o-" if c in RIBBON_LIKE else "s--", ms=3, label=c)
        ax.axvspan(270, 490, color="0.9", zorder=0, label="cattail twists measured (380 +- 110)")
        ax.set_xlabel("tau0 [deg]")
        ax.set_ylabel("Mbar_max = max over psi0 of Mbar")
        ax.set_title(f"Fig. 5: largest root bending moment, C_Y = 30 ({args.start} starts, N = {n})", fontsize=10)
        ax.set_xticks(range(0, 721, 90))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "fig5_root_moment.png")
        plt.close(fig)

    if args.quick:
        w, f = mmax["weightless-rod"], mmax["flexible-ribbon"]
        check(w[0.0] > w[360.0], f"weightless rod: Mbar_max(0) = {w[0.0]:.3f} > Mbar_max(360) = {w[360.0]:.3f}")
        check(f[150.0] > f[0.0], f"flexible ribbon: Mbar_max(150) = {f[150.0]:.3f} > Mbar_max(0) = {f[0.0]:.3f}")
    else:
        for c in RIBBON_LIKE:
            pk = peaks[c]
            check(pk["Mbar_max"] > pk["at_tau0_0"],
                  f"{c} (ribbon): twist raises Mbar_max, peak {pk['Mbar_max']:.3f} at tau0 = {pk['tau0_deg']:g} deg "
                  f"> {pk['at_tau0_0']:.3f} untwisted")
            check.compare(120.0 <= pk["tau0_deg"] <= 150.0,
                          f"{c} (ribbon) peaks at tau0 = {pk['tau0_deg']:g} deg; paper: between 120 and 150")
        w = peaks["weightless-rod"]
        check(w["at_last"] < w["at_tau0_0"],
              f"weightless rod (circular): twist lowers Mbar_max, {w['at_tau0_0']:.3f} -> {w['at_last']:.3f} at "
              f"{taus[-1]:g} deg")
        for c in ("weightless-rod", "daffodil"):
            vals = np.array([mmax[c][tw] for tw in taus])
            rises = [f"{taus[i + 1]:g}" for i in range(len(taus) - 1) if vals[i + 1] > 1.01 * vals[i]]
            check.compare(not rises and vals[-1] < vals[0],
                          f"{c} (circular) decreases with tau0: {vals[0]:.3f} -> {vals[-1]:.3f}"
                          + (f", rising by more than 1% at tau0 = {', '.join(rises)}" if rises else "")
                          + "; paper: decreases towards a constant")
    check.finish()


if __name__ == "__main__":
    main()
