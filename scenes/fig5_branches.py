"""Largest root moment on every stable branch, and the folds that bound them: the paper's Fig. 5.

The paper's Fig. 5 plots Mbar_max(tau0), the largest root bending moment
Mbar = L sqrt(M_x^2 + M_y^2) / (EI)_y over the root incidences psi0 in [0, 180] deg, for the Table 2
cases at C_Y = 30. ``scenes/root_moment_fig5.py`` solves each (tau0, psi0) from the straight rod,
which finds one equilibrium per point. But a twisted leaf can hold two stable states at the same
psi0 (docs/physics.md, "More than one equilibrium"), and which one a solve reaches depends on its
path. Here every stable state is followed (``dersim.branch``):

1. For each tau0 on a grid the equilibrium is continued in psi0 from 0 to 180 and from 180 back
   to 0 (``continuation``; from both ends because the two can reach different branches), through
   its folds. Each branch is cut into its stable runs (bounded by folds, by psi0 = 0 or 180, or by
   where the continuation stopped); runs from the two directions that are the same states are
   merged. Each distinct stable run is one stable branch; the largest Mbar on it (a parabola
   through the three points around the largest) is that branch's Mbar_max.
   ``renders/fig5_branches.png``: the largest over all stable branches (the Fig. 5 curve) and,
   where a second stable branch exists, its own maximum.
2. The folds found are followed in (psi0, tau0) by ``locus`` (seeded from the widest fold pair of
   each region, up and down in tau0, stopped when a closed curve comes back to its start):
   between the two fold curves of a region the leaf has three equilibria, two of them stable.
   ``renders/fig5_folds.png``.
3. At tau0 = 120 deg, psi0 = 45 deg (cattail) both stable states are taken from their branches to
   psi0 = 45 exactly and solved again by ``dersim.solvers.solve`` started from each; the full run
   also lists the states by ``deflation.all_states``.

Run:   python scenes/fig5_branches.py [--quick] [--out DIR] [--n N] [--cases cattail,flexible-ribbon]
       Pictures go to DIR and data to DATA: DIR/data with --out DIR, else renders/ and out/scenes/.
Time:  about 20 s with --quick (cattail, N = 20, tau0 = 90, 120, 360 deg: 6 branches, two short
       loci); in full (N = 50; cattail tau0 every 15 deg to 240 and every 30 to 720, 66 branches;
       the flexible ribbon every 30 deg to 360 and every 90 to 720, 34 branches: about 4 min; the
       fold loci about 1.5 min) about 5-6 minutes, on a 2-core CPU.
Writes in DATA: fig5_branches.csv (each distinct stable branch per case and tau0: its psi0 range,
how it ends, its Mbar_max and where), fig5_branches_points.csv (every point of every branch),
fig5_folds.csv (the folds found by the psi0 continuations), fig5_folds_locus.csv (the fold curves),
fig5_branches.json; with matplotlib DIR/fig5_branches.png and DIR/fig5_folds.png.
Check: at every tau0 the two directions together cover psi0 in [0, 180], and a branch that stops
early stops where an edge's tangent passes through +-e_Y (the lift law's reference axis: its
direction is undefined there, so the load jumps; the untwisted and nearly untwisted cattail bend
far enough sideways for that); where two stable branches
coexist, the psi0 interval where both exist is bounded by two folds found there; at tau0 = 120 deg,
psi0 = 45 deg (cattail) two distinct stable states exist, and ``solve`` started from each branch
state returns it (Mbar within 1e-6, stable); every fold found lies on a traced fold curve (within
1 deg), and a fold followed by ``locus`` to the next tau0 of the grid lands on the fold the psi0
continuation found there (within 1e-5 deg). Reported against the paper without deciding the exit
status: where the largest Mbar_max peaks (paper: 120-150 deg).
"""

from __future__ import annotations

import math
import time

import numpy as np

from _common import Checks, edges, out_dirs, parse_args, pyplot, write_csv, write_json

CASES_FULL = ("cattail", "flexible-ribbon")
TAUS_FULL = {
    "cattail": tuple(float(t) for t in range(0, 241, 15)) + tuple(float(t) for t in range(270, 721, 30)),
    "flexible-ribbon": tuple(float(t) for t in range(0, 361, 30)) + tuple(float(t) for t in range(450, 721, 90)),
}
TAUS_QUICK = {"cattail": (90.0, 120.0, 360.0)}
CHECK_AT = ("cattail", 120.0, 45.0)  # (case, tau0, psi0): two stable states
DS_MAX, DS_MAX_QUICK = 0.25, 0.5  # continuation in psi0 (scaled: a radian of psi0 weighs like a unit strain)
LOCUS_DS_MAX = 0.25
LOCUS_POINTS_FULL = 90
SAME_END = 1e-4  # two runs sharing an end (psi0 in deg and Mbar) are the same states
COVER_TOL = 1.0  # deg: a fold lies on a traced fold curve
MAX_SEEDS = 4  # fold curves traced per case at most
LAND_TOL = 1e-5  # deg: a locus followed to a grid tau0 lands on the fold found there


def extra_args(parser):
    parser.add_argument("--cases", default=None,
                        help="comma-separated Table 2 cases (default: cattail, and flexible-ribbon in full)")


def scene(case, tw, psi0):
    from dersim.cases import CASES

    return CASES[case].scene(twist_deg=tw, psi0_deg=psi0)


# ---------------------------------------------------------------------------------------------
# Stable runs of a branch
# ---------------------------------------------------------------------------------------------

def stable_runs(branch, start):
    """The runs of consecutive stable points of ``branch`` (a fold point joins the stable run it
    bounds), each as a dict with its ends and its largest Mbar."""
    pts = branch.points
    keep = [bool(p.stable) or p.label.startswith("LP") for p in pts]
    runs, cur = [], []
    for k, (p, ok) in enumerate(zip(pts, keep)):
        if ok:
            cur.append(k)
        if (not ok or k == len(pts) - 1) and cur:
            if any(pts[i].stable for i in cur):
                runs.append(cur)
            cur = []
    out = []
    for idx in runs:
        run = [pts[i] for i in idx]

        def end_kind(i):
            p = pts[i]
            if p.label.startswith("LP"):
                return "fold"
            if i in (0, len(pts) - 1) and (abs(p.value) < 1e-9 or abs(p.value - 180.0) < 1e-9):
                return f"psi0={p.value:g}"
            if i == len(pts) - 1 and not branch.completed:
                return "stopped"
            return "unstable"  # stability lost without a fold (a branch point)

        m, at = run_maximum(run)
        out.append({"start": {start}, "points": run, "lo": min(p.value for p in run), "hi": max(p.value for p in run),
                    "ends": sorted([(run[0].value, run[0].Mbar, end_kind(idx[0])),
                                    (run[-1].value, run[-1].Mbar, end_kind(idx[-1]))]),  # low psi0 end first
                    "Mbar_max": m, "psi0_at_max": at})
    return out


def run_maximum(run):
    """The largest Mbar along a run: at its largest point, refined by the parabola in psi0 through
    it and its two neighbours where it is an interior point."""
    mb = np.array([p.Mbar for p in run])
    ps = np.array([p.value for p in run])
    i = int(np.argmax(mb))
    if 0 < i < len(run) - 1:
        x, y = ps[i - 1:i + 2], mb[i - 1:i + 2]
        if len(set(np.round(x, 12))) == 3:
            a, b, c = np.polyfit(x, y, 2)
            if a < 0:
                xv = -b / (2 * a)
                if min(x) <= xv <= max(x):
                    return float(c - b * b / (4 * a)), float(xv)
    return float(mb[i]), float(ps[i])


def _interp(run, key, at):
    ps = np.array([p.value for p in run])
    order = np.argsort(ps)
    vals = np.array([key(p) for p in run])[order]
    return np.interp(at, ps[order], vals)


def same_run(a, b) -> bool:
    """Two stable runs are the same states: they share an end, or agree where both exist."""
    for ea in a["ends"]:
        for eb in b["ends"]:
            if abs(ea[0] - eb[0]) < SAME_END and abs(ea[1] - eb[1]) < SAME_END * max(1.0, abs(ea[1])):
                return True
    lo, hi = max(a["lo"], b["lo"]), min(a["hi"], b["hi"])
    if hi - lo < 1.0:
        return False
    at = np.linspace(lo, hi, 7)
    dm = np.max(np.abs(_interp(a["points"], lambda p: p.Mbar, at) - _interp(b["points"], lambda p: p.Mbar, at)))
    dy = np.max(np.abs(_interp(a["points"], lambda p: p.tip[1], at) - _interp(b["points"], lambda p: p.tip[1], at)))
    return dm < 0.02 * max(1.0, a["Mbar_max"]) and dy < 0.02


def distinct_runs(runs):
    out = []
    for r in runs:
        for o in out:
            if same_run(o, r):
                o["start"] |= r["start"]
                if r["Mbar_max"] > o["Mbar_max"]:
                    o["Mbar_max"], o["psi0_at_max"] = r["Mbar_max"], r["psi0_at_max"]
                if r["hi"] - r["lo"] > o["hi"] - o["lo"]:
                    o["points"], o["ends"] = r["points"], r["ends"]
                o["lo"], o["hi"] = min(o["lo"], r["lo"]), max(o["hi"], r["hi"])
                break
        else:
            out.append(dict(r, start=set(r["start"])))
    return sorted(out, key=lambda r: -r["Mbar_max"])


def lift_direction_gap(case, tw, point, n):
    """``(min over edges of 1 - t_Y^2, that edge)`` at a branch point: 0 where an edge's tangent lies
    along the lift's reference axis e_Y (the lift's direction is then undefined: it flips)."""
    from dersim.measure import measure
    from dersim.results import Status
    from dersim.rod.model import RodModel

    r = measure(RodModel.build([scene(case, tw, point.value)], n), point.state[None], method="dr",
                status=[Status.CONVERGED], reason=[""], iterations=[0], tol=1e-9)[0]
    x = np.asarray(r.positions, dtype=float)
    t = np.diff(x, axis=0)
    t /= np.linalg.norm(t, axis=1)[:, None]
    gap = 1.0 - t[:, 1] ** 2
    k = int(np.argmin(gap))
    return float(gap[k]), k


# ---------------------------------------------------------------------------------------------
# Fold curves
# ---------------------------------------------------------------------------------------------

class _Closed(Exception):
    pass


def trace_fold(event, sc, to2, n, max_points):
    """The fold ``event`` followed by ``locus`` in (psi0, tau0) towards ``tau0 = to2``; stops when the
    curve comes back to its start (a closed fold curve). ``(points, reason, wall)``."""
    from dersim.branch.locus import locus

    pts = []
    far = [0.0]

    def on_point(p):
        pts.append(p)
        d = math.hypot(p.values[0] - pts[0].values[0], p.values[1] - pts[0].values[1])
        far[0] = max(far[0], d)
        if far[0] > 15.0 and d < 4.0 and abs(p.Mbar - pts[0].Mbar) < 0.3:
            raise _Closed

    t0 = time.perf_counter()
    try:
        loc = locus(event, sc, "psi0_deg", "twist_deg", to2, n=n, ds=0.05, ds_max=LOCUS_DS_MAX,
                    max_points=max_points, on_point=on_point)
        reason = loc.reason
    except _Closed:
        reason = "closed: the curve came back to its start"
    return pts, reason, time.perf_counter() - t0


def crossings(curve, tw):
    """psi0 where a traced fold curve ``[(psi0, tau0, Mbar)]`` crosses ``tau0 = tw`` (linear)."""
    out = [p for p, t, _ in curve if abs(t - tw) < 1e-9]
    for (p0, t0, _), (p1, t1, _) in zip(curve[:-1], curve[1:]):
        if (t0 - tw) * (t1 - tw) < 0:
            out.append(p0 + (tw - t0) / (t1 - t0) * (p1 - p0))
    return out


# ---------------------------------------------------------------------------------------------

def main(argv=None):
    args = parse_args(__doc__, argv, extra=extra_args)
    check = Checks("root moment on every stable branch (Fig. 5)")
    out, data = out_dirs(args)
    n = edges(args, full=50, quick=20)
    taus_of = TAUS_QUICK if args.quick else TAUS_FULL
    cases = tuple(args.cases.split(",")) if args.cases else tuple(taus_of)
    for c in cases:
        if c not in TAUS_FULL:
            raise SystemExit(f"--cases: {c!r} has no tau0 grid here (choose from {', '.join(TAUS_FULL)})")
    taus_of = {c: taus_of.get(c, TAUS_FULL[c]) for c in cases}
    locus_points = LOCUS_POINTS_FULL
    ds_max = DS_MAX_QUICK if args.quick else DS_MAX

    from dersim.branch import continuation

    # ---- 1. continuation in psi0 from both ends --------------------------------------------
    branches, runs, folds = {}, {}, {}
    point_rows = []
    t_branches = time.perf_counter()
    for c in cases:
        for tw in taus_of[c]:
            for a, b in ((0.0, 180.0), (180.0, 0.0)):
                br = continuation(scene(c, tw, a), "psi0_deg", b, n=n, ds=0.05, ds_max=ds_max, max_points=400)
                branches[c, tw, a] = br
                for p in br.points:
                    point_rows.append((c, tw, a, p.index, p.label, p.value, p.Mbar, p.D, p.tip[0], p.tip[1], p.tip[2],
                                       "" if p.stable is None else int(p.stable), p.unstable_modes,
                                       p.lowest_eigenvalue))
            both = stable_runs(branches[c, tw, 0.0], 0.0) + stable_runs(branches[c, tw, 180.0], 180.0)
            runs[c, tw] = distinct_runs(both)
            fl = []
            for a in (0.0, 180.0):
                for e in branches[c, tw, a].events:
                    if e.type == "fold" and all(abs(e.value - f.value) > 1e-6 for f in fl):
                        fl.append(e)
            folds[c, tw] = sorted(fl, key=lambda e: e.value)
            f0, f1 = branches[c, tw, 0.0], branches[c, tw, 180.0]
            print(f"  {c} tau0 = {tw:g}: 0 -> 180 {len(f0.points)} points ({f0.reason}), 180 -> 0 "
                  f"{len(f1.points)} points ({f1.reason}); {len(runs[c, tw])} stable branch(es), folds at psi0 = "
                  + (", ".join(f"{e.value:.4f}" for e in folds[c, tw]) or "none"), flush=True)
    t_branches = time.perf_counter() - t_branches
    stops = {}
    for k, br in branches.items():
        if not br.completed:
            stops[k] = lift_direction_gap(k[0], k[1], br.points[-1], n)
            print(f"  [stopped] {k[0]} tau0 = {k[1]:g} from psi0 = {k[2]:g}: at psi0 = {br.points[-1].value:.4f} "
                  f"({br.reason}); there an edge's tangent lies along e_Y to 1 - t_Y^2 = {stops[k][0]:.1e} "
                  f"(edge {stops[k][1]} of {n}), where the lift's direction (e_Y - (t.e_Y) t)/|...| is undefined")
    write_csv(data / "fig5_branches_points.csv",
              ["case", "tau0_deg", "from_psi0_deg", "index", "label", "psi0_deg", "Mbar", "D", "tip_x", "tip_y",
               "tip_z", "stable", "unstable_modes", "lowest_eigenvalue"], point_rows)

    seg_rows = []
    print(f"\nMbar_max on each distinct stable branch, N = {n} ({len(branches)} branches in {t_branches:.0f} s):")
    print("| case | tau0 | stable branches: Mbar_max @ psi0 [psi0 range, from] | folds at psi0 |")
    print("|---|---|---|---|")
    for c in cases:
        for tw in taus_of[c]:
            cells = []
            for k, r in enumerate(runs[c, tw]):
                src = "+".join(f"{s:g}" for s in sorted(r["start"]))
                seg_rows.append((c, tw, n, k, r["lo"], r["hi"], r["ends"][0][2], r["ends"][1][2], r["Mbar_max"],
                                 r["psi0_at_max"], src, len(folds[c, tw])))
                cells.append(f"{r['Mbar_max']:.3f} @ {r['psi0_at_max']:.1f} [{r['lo']:.1f}, {r['hi']:.1f}, {src}]")
            fl = ", ".join(f"{e.value:.2f}" for e in folds[c, tw]) or "-"
            print(f"| {c} | {tw:g} | " + "; ".join(cells) + f" | {fl} |")
    write_csv(data / "fig5_branches.csv",
              ["case", "tau0_deg", "n", "rank", "psi0_lo", "psi0_hi", "lo_end", "hi_end", "Mbar_max", "psi0_at_max",
               "from_psi0", "folds"], seg_rows)
    fold_rows = [(c, tw, n, e.label, e.value, e.Mbar, e.unstable_before, e.unstable_after)
                 for c in cases for tw in taus_of[c] for e in folds[c, tw]]
    write_csv(data / "fig5_folds.csv", ["case", "tau0_deg", "n", "label", "psi0_deg", "Mbar", "unstable_before",
                                        "unstable_after"], fold_rows)

    # ---- 2. the fold curves ----------------------------------------------------------------
    curves = {c: [] for c in cases}  # per case: list of (seed, direction, [(psi0, tau0, Mbar)], reason)
    seeds = {c: [] for c in cases}
    landings = []
    locus_rows = []
    t_loci = time.perf_counter()
    for c in cases:
        taus = taus_of[c]
        # seeds: the widest fold pair first (far from the cusps where two folds meet)
        cand = []
        for tw in taus:
            fl = folds[c, tw]
            if fl:
                width = max(e.value for e in fl) - min(e.value for e in fl)
                cand += [(width, tw, e) for e in fl]
        cand.sort(key=lambda x: -x[0])
        for width, tw, ev in cand:
            covered = any(abs(x - ev.value) < COVER_TOL for cv in curves[c] for x in crossings(cv[2], tw))
            if covered or len(seeds[c]) >= MAX_SEEDS:
                continue
            seeds[c].append((tw, ev.value))
            sc = scene(c, tw, 0.0)
            ways = [] if args.quick else [(d, t) for d, t in (("up", 720.0), ("down", 0.0)) if t != tw]
            for direction, to2 in ways:
                pts, reason, wall = trace_fold(ev, sc, to2, n, locus_points)
                curve = [(p.values[0], p.values[1], p.Mbar) for p in pts]
                curves[c].append(((tw, ev.value), direction, curve, reason))
                for p in pts:
                    locus_rows.append((c, tw, ev.value, direction, p.index, p.values[0], p.values[1], p.Mbar, p.newton))
                print(f"  fold locus of {c} from (psi0 {ev.value:.3f}, tau0 {tw:g}) {direction}: {len(pts)} points, "
                      f"{reason}, {wall:.1f} s; tau0 range {min(q[1] for q in curve):.2f}..{max(q[1] for q in curve):.2f}",
                      flush=True)
                if reason.startswith("closed"):
                    break
            # the exact check: the fold followed to the neighbouring grid tau0 (below and above) with folds,
            # where the fold curve traced from it that way (or a closed one) passes a fold found there
            below = [t for t in taus if t < tw and folds[c, t]]
            above = [t for t in taus if t > tw and folds[c, t]]
            targets = []
            for tb, way in ([(max(below), "down")] if below else []) + ([(min(above), "up")] if above else []):
                mine = [cv for cv in curves[c] if cv[0] == (tw, ev.value)
                        and (cv[1] == way or cv[3].startswith("closed"))]
                if args.quick or any(abs(x - e.value) < COVER_TOL for cv in mine for x in crossings(cv[2], tb)
                                     for e in folds[c, tb]):
                    targets.append(tb)
                else:
                    print(f"    (the fold curve traced {way} from it does not pass a fold at tau0 = {tb:g})")
            for tb in targets:
                pts, reason, wall = trace_fold(ev, sc, tb, n, 40)
                if args.quick:  # --quick draws only these short pieces of the fold curves
                    curves[c].append(((tw, ev.value), f"to {tb:g}", [(p.values[0], p.values[1], p.Mbar) for p in pts],
                                      reason))
                end = pts[-1]
                if abs(end.values[1] - tb) < 1e-9:
                    near = min(folds[c, tb], key=lambda e: abs(e.value - end.values[0]))
                    landings.append((c, tw, ev.value, tb, end.values[0], near.value, end.Mbar, near.Mbar))
                    if args.quick:
                        break  # one landing per seed
                    print(f"    followed to tau0 = {tb:g}: psi0 = {end.values[0]:.8f}, Mbar = {end.Mbar:.6f}; the "
                          f"psi0 continuation's fold there: {near.value:.8f}, Mbar = {near.Mbar:.6f} "
                          f"({end.values[0] - near.value:+.1e} deg)")
                else:
                    landings.append((c, tw, ev.value, tb, math.nan, math.nan, math.nan, math.nan))
                    print(f"    followed to tau0 = {tb:g}: did not get there ({reason})")
    t_loci = time.perf_counter() - t_loci
    write_csv(data / "fig5_folds_locus.csv",
              ["case", "seed_tau0_deg", "seed_psi0_deg", "direction", "index", "psi0_deg", "tau0_deg", "Mbar", "newton"],
              locus_rows)

    # ---- 3. the two stable states at one point ---------------------------------------------
    from dersim.rod.state import RodState
    from dersim.solvers import solve

    c0, tw0, ps0 = CHECK_AT
    states = []
    if (c0, tw0) in runs:
        for r in runs[c0, tw0]:
            if r["lo"] - 1e-9 <= ps0 <= r["hi"] + 1e-9:
                p = min(r["points"], key=lambda q: abs(q.value - ps0))
                br = continuation(scene(c0, tw0, p.value), "psi0_deg", ps0, n=n, initial=RodState(p.state), ds=0.02,
                                  ds_max=0.1, max_points=60) if abs(p.value - ps0) > 1e-12 else None
                last = br.points[-1] if br is not None else p
                again = solve(scene(c0, tw0, ps0), n, tol=1e-9, initial=RodState(last.state))
                states.append({"branch": r, "point": last, "solve": again, "landed": abs(last.value - ps0) < 1e-9})
        cold = solve(scene(c0, tw0, ps0), n, tol=1e-9)
        print(f"\n{c0} at tau0 = {tw0:g}, psi0 = {ps0:g}: {len(states)} stable branch(es) there")
        for s in states:
            print(f"  branch Mbar = {s['point'].Mbar:.8f} (tip {np.round(s['point'].tip, 4).tolist()}); solve from "
                  f"its state: Mbar = {s['solve'].root_bending_moment:.8f}, stable {s['solve'].stable}, "
                  f"converged {s['solve'].converged}")
        print(f"  solve from the straight rod reaches Mbar = {cold.root_bending_moment:.6f}")
        found = []
        if not args.quick:
            from dersim.branch.deflation import all_states

            found = all_states(scene(c0, tw0, ps0), n)
            print("  all_states: " + "; ".join(f"Mbar = {r.root_bending_moment:.6f} "
                                               f"({'stable' if r.stable else 'unstable'})" for r in found))

    write_json(data / "fig5_branches.json", {
        "n": n, "cases": list(cases), "tau0_deg": {c: list(taus_of[c]) for c in cases},
        "branches_wall_s": t_branches, "loci_wall_s": t_loci,
        "stable_branches": [{"case": r[0], "tau0_deg": r[1], "rank": r[3], "psi0_lo": r[4], "psi0_hi": r[5],
                             "ends": [r[6], r[7]], "Mbar_max": r[8], "psi0_at_max": r[9], "from_psi0": r[10]}
                            for r in seg_rows],
        "stopped": [{"case": k[0], "tau0_deg": k[1], "from_psi0": k[2], "reason": b.reason,
                     "at_psi0": b.points[-1].value, "one_minus_tY2": stops[k][0], "edge": stops[k][1]}
                    for k, b in branches.items() if not b.completed],
        "folds": [{"case": r[0], "tau0_deg": r[1], "label": r[3], "psi0_deg": r[4], "Mbar": r[5]} for r in fold_rows],
        "fold_curves": [{"case": c, "seed": cv[0], "direction": cv[1], "points": len(cv[2]), "reason": cv[3],
                         "tau0_range": [min(q[1] for q in cv[2]), max(q[1] for q in cv[2])]}
                        for c in cases for cv in curves[c]],
        "seeds": {c: seeds[c] for c in cases},
        "landings": [{"case": l[0], "seed_tau0": l[1], "seed_psi0": l[2], "to_tau0": l[3], "locus_psi0": l[4],
                      "fold_psi0": l[5], "locus_Mbar": l[6], "fold_Mbar": l[7]} for l in landings],
        "two_states": [{"Mbar_branch": s["point"].Mbar, "Mbar_solve": s["solve"].root_bending_moment,
                        "stable": s["solve"].stable, "tip": s["point"].tip} for s in states]})

    # ---- pictures --------------------------------------------------------------------------
    plt = pyplot(args, "fig5_branches.png, fig5_folds.png")
    if plt is not None:
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        fig, ax = plt.subplots(figsize=(7.0, 4.6), dpi=110)
        for k, c in enumerate(cases):
            col = colors[k % len(colors)]
            taus = taus_of[c]
            top = [runs[c, tw][0]["Mbar_max"] if runs[c, tw] else math.nan for tw in taus]
            ax.plot(taus, top, "o-", ms=3.5, color=col, label=f"{c}: largest over all stable branches")
            sec = [(tw, r["Mbar_max"]) for tw in taus for r in runs[c, tw][1:]]
            if sec:
                ax.plot([s[0] for s in sec], [s[1] for s in sec], "v", mfc="none", ms=6, color=col,
                        label=f"{c}: another stable branch's maximum")
        ax.set_xlabel("tau0 [deg]")
        ax.set_ylabel("Mbar_max over psi0 in [0, 180] on a stable branch")
        ax.set_title(f"Fig. 5 by continuation in psi0 (both ends), C_Y = 30, N = {n}", fontsize=10)
        ax.set_xticks(range(0, 721, 90))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "fig5_branches.png")
        plt.close(fig)

        fig, axes = plt.subplots(1, len(cases), figsize=(5.6 * len(cases), 4.6), dpi=110, squeeze=False)
        for ax, c in zip(axes[0], cases):
            seen = []
            for cv in curves[c]:
                if cv[0] not in seen:
                    seen.append(cv[0])
                k = seen.index(cv[0])
                pts = np.array([(q[1], q[0]) for q in cv[2]])
                first = all(other[0] != cv[0] for other in curves[c][:curves[c].index(cv)])
                ax.plot(pts[:, 0], pts[:, 1], ".-", ms=2, lw=1.4, color=colors[k % len(colors)],
                        label=f"fold curve (locus) from tau0 = {cv[0][0]:g}, psi0 = {cv[0][1]:.1f}" if first else None)
            fx = [(tw, e.value) for tw in taus_of[c] for e in folds[c, tw]]
            if fx:
                ax.plot([f[0] for f in fx], [f[1] for f in fx], "k^", ms=4, label="folds of the psi0 continuations")
            if c == c0:
                ax.plot([tw0], [ps0], "r*", ms=10, label=f"two stable states: tau0 = {tw0:g}, psi0 = {ps0:g}")
            ax.set_xlabel("tau0 [deg]")
            ax.set_ylabel("psi0 [deg]")
            lo_tw = min([0.0] + [q[1] for cv in curves[c] for q in cv[2]])
            ax.set_xlim(lo_tw - (5 if lo_tw < 0 else 0), max(taus_of[c]) if args.quick else 360)
            if lo_tw < 0:
                ax.axvline(0.0, color="0.5", lw=0.8)
            ax.set_ylim(0, 180)
            ax.set_title(f"{c}: folds in (tau0, psi0); between two fold curves, two stable states", fontsize=8)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6, loc="upper right")
        fig.tight_layout()
        fig.savefig(out / "fig5_folds.png")
        plt.close(fig)

    # ---- the check -------------------------------------------------------------------------
    gaps = []
    for c in cases:
        for tw in taus_of[c]:
            cover = [(min(p.value for p in b.points), max(p.value for p in b.points))
                     for b in (branches[c, tw, 0.0], branches[c, tw, 180.0])]
            lo0, hi0 = cover[0]
            lo1, hi1 = cover[1]
            ok = lo0 < 1e-9 and hi1 > 180 - 1e-9 and (hi0 > 180 - 1e-9 or lo1 < 1e-9 or hi0 >= lo1)
            if not ok:
                gaps.append(f"{c} {tw:g}")
    stopped = [f"{k[0]} tau0={k[1]:g} from {k[2]:g} at psi0 = {b.points[-1].value:.3f}"
               for k, b in branches.items() if not b.completed]
    check(not gaps, f"the two directions together cover psi0 in [0, 180] at all {len(branches) // 2} (case, tau0)"
          + (f"; {len(stopped)} branch(es) stopped early: " + "; ".join(stopped) if stopped else
             ": every branch reached the other end") + (f" -- gaps at {', '.join(gaps)}" if gaps else ""))
    if stops:
        worst = max(v[0] for v in stops.values())
        check(worst < 1e-6, f"each of the {len(stops)} branches that stopped early stopped where an edge's tangent "
              f"passes through +-e_Y (1 - t_Y^2 <= {worst:.1e}): the lift's direction flips there")
    bounded, nmulti = [], 0
    for c in cases:
        for tw in taus_of[c]:
            rs = [r for r in runs[c, tw] if all(e[2] != "stopped" for e in r["ends"])]
            for i in range(len(rs)):
                for j in range(i + 1, len(rs)):
                    lo, hi = max(rs[i]["lo"], rs[j]["lo"]), min(rs[i]["hi"], rs[j]["hi"])
                    if hi <= lo:
                        continue
                    nmulti += 1
                    fv = [e.value for e in folds[c, tw]]
                    if not (any(abs(lo - f) < 1e-6 for f in fv) and any(abs(hi - f) < 1e-6 for f in fv)):
                        bounded.append(f"{c} {tw:g} [{lo:.4f}, {hi:.4f}]")
    check(not bounded, f"where two stable branches coexist ({nmulti} pairs), both exist exactly between two folds"
          + (f" -- not at {', '.join(bounded)}" if bounded else ""))
    if (c0, tw0) in runs:
        two = len(states) >= 2 and all(s["landed"] for s in states)
        agree = two and all(s["solve"].converged and s["solve"].stable
                            and abs(s["solve"].root_bending_moment - s["point"].Mbar) < 1e-6 for s in states)
        apart = two and abs(states[0]["point"].Mbar - states[1]["point"].Mbar) > 0.1
        check(two and agree and apart,
              f"{c0} at tau0 = {tw0:g}, psi0 = {ps0:g}: {len(states)} stable states, Mbar = "
              + ", ".join(f"{s['point'].Mbar:.4f}" for s in states)
              + "; solve from each branch state returns it (Mbar within 1e-6, stable)")
        if found:
            hits = [any(abs(r.root_bending_moment - s["point"].Mbar) < 1e-6 and r.stable for r in found) for s in states]
            check(all(hits), f"all_states lists both ({len(found)} equilibria found)")
    uncovered = [f"{c} ({tw:g}, {e.value:.3f})" for c in cases for tw in taus_of[c] for e in folds[c, tw]
                 if not any(abs(x - e.value) < COVER_TOL for cv in curves[c] for x in crossings(cv[2], tw))]
    nf = sum(len(folds[c, tw]) for c in cases for tw in taus_of[c])
    ns = sum(len(v) for v in seeds.values())
    check(not uncovered, f"all {nf} folds found lie on the fold curves traced from {ns} of them (at most "
          f"{MAX_SEEDS} a case, {sum(len(v) for v in curves.values())} loci)"
          + (f" -- not: {', '.join(uncovered)}" if uncovered else ""))
    if landings:
        got = [l for l in landings if np.isfinite(l[4])]
        worst = max((abs(l[4] - l[5]) for l in got), default=math.nan)
        per_seed = all(any(l[0] == c and (l[1], l[2]) == sd for l in got) for c in cases for sd in seeds[c]
                       if any(l[0] == c and (l[1], l[2]) == sd for l in landings))
        missed = [f"{l[0]} ({l[1]:g}, {l[2]:.3f}) -> {l[3]:g}" for l in landings if not np.isfinite(l[4])]
        check(got and per_seed and worst < LAND_TOL,
              f"{len(got)} fold(s) followed by locus to a neighbouring grid tau0 land on the fold found there "
              f"(largest difference {worst:.1e} deg)" + (f"; {len(missed)} did not get there: " + ", ".join(missed)
                                                         if missed else ""))
    if not args.quick and "cattail" in cases:
        taus = taus_of["cattail"]
        top = [runs["cattail", tw][0]["Mbar_max"] for tw in taus]
        pk = taus[int(np.argmax(top))]
        check.compare(120.0 <= pk <= 150.0, f"cattail: the largest Mbar_max on a stable branch peaks at tau0 = {pk:g} "
                      f"({max(top):.3f}); paper: between 120 and 150")
    check.finish()


if __name__ == "__main__":
    main()
