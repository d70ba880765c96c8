"""The ``dersim`` command line.

``dersim solve`` relaxes one scene and prints its root moment, drag, tip, curvature nodes and
stability (or one JSON object with ``--json``), with the scene it solved. Bad input gets one line
naming the parameter and its valid range, and exit code 2; a solve that does not converge exits
with 1.

Which loads a scene has (``scene_from_args``):

* without ``--case``, the default scene's loads (the upright ribbon's weight ``W = -1.93`` and its
  flow ``C_Y = 30``) apply only when no load option is given; any of ``--W``, ``--body-force``,
  ``--cauchy``, ``--moment``, ``--tip-force`` makes the loads exactly those given;
* with ``--case``, the case's loads apply and an explicit option replaces the load it names (``--W``
  and ``--body-force`` the weight, ``--cauchy`` the flow); ``--W`` and ``--body-force`` together give
  ``body force + W e_Z``.

Either way the resolved scene is printed with the result.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

# The paper's upright chiral ribbon in wind (Table 2 "flexible ribbon", tau0 = 360 deg, Fig. 4d).
DEFAULT_ROD = dict(section="ribbon", lam=0.0022, eta=0.675, twist_deg=360.0, psi0_deg=0.0)
DEFAULT_LOADS = dict(W=-1.93, cauchy=30.0)
LOAD_OPTIONS = ("W", "body_force", "cauchy", "moment", "tip_force")
SWEEP_N = 48  # edges of a sweep's rods when neither --n nor --accuracy is given


def _finite(name):
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a finite number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{name} must be a finite number, got {text!r}")
        return value
    return parse


def _int_at_least(name, low):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= {low}, got {text!r}")
        return value
    return parse


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit code 2, as argparse does, without the usage dump
        self.exit(2, f"dersim: error: {message}\n")


METHOD_HELP = ("dr: dynamic relaxation of the discrete rod in its own coordinates (the default); newton: "
               "Newton on the same discrete equations; bvp: the continuum reference")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="dersim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    solve = sub.add_parser("solve", help="relax one scene to its static equilibrium")
    add_scene_arguments(solve)
    solve.add_argument("--method", choices=["dr", "newton", "bvp"], default="dr", help=METHOD_HELP)
    solve.add_argument("--n", type=_int_at_least("--n", 2), default=50, help="edges of the discrete rod (default 50)")
    solve.add_argument("--accuracy", type=_finite("--accuracy"), default=None,
                       help="relative error wanted in Mbar and D, in [1e-7, 1): picks N (or the BVP's tolerance) "
                            "from a Richardson estimate; overrides --n and --tol")
    solve.add_argument("--tol", type=_finite("--tol"), default=1e-6,
                       help="residual tolerance, in (0, 1) (default 1e-6)")
    solve.add_argument("--max-iter", type=_int_at_least("--max-iter", 1), default=None,
                       help="cap on pseudo-time steps (dr, default 200000) or Newton steps (newton, default 60)")
    solve.add_argument("--continuation", type=_int_at_least("--continuation", 1), default=1,
                       help="load stages of the relaxation (default 1: full load at once)")
    solve.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: Warp's)")
    solve.add_argument("--json", action="store_true", help="print one JSON object")
    solve.add_argument("--render", metavar="PNG", default=None, help="also draw the deformed rod off screen to PNG")
    solve.add_argument("--vtk", metavar="FILE", default=None, help="also write the centreline with its fields (.vtu/.vtp)")
    compare = sub.add_parser("compare", help="solve a scene by the discrete rod and by the BVP; print the differences")
    add_scene_arguments(compare)
    compare.add_argument("--method", choices=["dr", "newton"], default="dr", help="the discrete rod's solver (default dr)")
    compare.add_argument("--n", type=_int_at_least("--n", 2), default=100, help="edges of the discrete rod (default 100)")
    compare.add_argument("--tol", type=_finite("--tol"), default=1e-8, help="tolerance of both solves (default 1e-8)")
    compare.add_argument("--json", action="store_true", help="print one JSON object")
    buck = sub.add_parser("buckling", help="self-weight buckling loads |W_cr| of an upright rod, L_r and the mode")
    buck.add_argument("--lam", type=_finite("--lam"), default=0.0022, help="lambda = (EI)_y/(EI)_x > 0 (default 0.0022)")
    buck.add_argument("--eta", type=_finite("--eta"), default=0.675, help="eta = (EI)_y/GJ > 0 (default 0.675)")
    buck.add_argument("--twist-deg", type=_finite("--twist-deg"), default=0.0, help="intrinsic twist tau0, degrees (default 0)")
    buck.add_argument("--psi0-deg", type=_finite("--psi0-deg"), default=0.0, help="root incidence psi0, degrees (default 0)")
    buck.add_argument("--section", choices=["ribbon", "circular"], default="ribbon", help="cross-section (default ribbon)")
    buck.add_argument("--n", type=_int_at_least("--n", 5), default=100, help="edges of the discrete rod (default 100)")
    buck.add_argument("--json", action="store_true", help="print one JSON object")
    add_profile_argument(buck)
    sweep = sub.add_parser("sweep", help="equilibria over twist x incidence (x flow speed) of a case, to CSV")
    sweep.add_argument("--case", required=True, help="a Table 2 case or Table 1 specimen")
    sweep.add_argument("--twist-deg", default=None,
                       help="tau0 values, A:B:STEP or A,B,C (default 0:720:30, or the --profile's twist)")
    sweep.add_argument("--psi0-deg", default="0:180:15", help="psi0 values, A:B:STEP or A,B,C (default 0:180:15)")
    sweep.add_argument("--cauchy", default=None, help="C_Y values, A:B:STEP or A,B,C (default: the case's)")
    res = sweep.add_mutually_exclusive_group()
    res.add_argument("--n", type=_int_at_least("--n", 2), default=None, help=f"edges of the discrete rod (default {SWEEP_N})")
    res.add_argument("--accuracy", type=_finite("--accuracy"), default=None,
                     help="relative error asked of Mbar and D: picks N, and each row carries its error estimate")
    sweep.add_argument("--method", choices=["dr", "newton", "bvp"], default="dr", help=METHOD_HELP)
    sweep.add_argument("--tol", type=_finite("--tol"), default=1e-6, help="residual tolerance (default 1e-6)")
    sweep.add_argument("--out", required=True, help="CSV file; an existing one is resumed")
    sweep.add_argument("--workers", type=_int_at_least("--workers", 1), default=1,
                       help="processes solving chunks in parallel (default 1)")
    sweep.add_argument("--chunk-twists", type=_int_at_least("--chunk-twists", 1), default=5,
                       help="twists per chunk (a chunk is one batch per incidence; default 5)")
    sweep.add_argument("--device", default=None, help="Warp device (default: Warp's)")
    add_profile_argument(sweep)
    return parser


def add_scene_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--case", default=None,
                   help="start from a named case or specimen (flexible-ribbon, eelgrass, cattail, "
                        "weightless-rod, daffodil, C1..C6, S1..S5); explicit options override it")
    p.add_argument("--section", choices=["ribbon", "circular"], default=None,
                   help="cross-section: picks the drag/lift law (default ribbon)")
    p.add_argument("--lam", type=_finite("--lam"), default=None, help="lambda = (EI)_y/(EI)_x > 0 (default 0.0022)")
    p.add_argument("--eta", type=_finite("--eta"), default=None, help="eta = (EI)_y/GJ > 0 (default 0.675)")
    p.add_argument("--twist-deg", type=_finite("--twist-deg"), default=None,
                   help="intrinsic twist tau0, total angle in degrees (default 360)")
    p.add_argument("--psi0-deg", type=_finite("--psi0-deg"), default=None, help="root incidence psi0, degrees (default 0)")
    p.add_argument("--W", type=_finite("--W"), default=None,
                   help="weight W e_Z: W < 0 upright, W > 0 buoyant or hanging (default -1.93 when no load option is given)")
    p.add_argument("--body-force", type=_finite("--body-force"), nargs=3, metavar=("FX", "FY", "FZ"), default=None,
                   help="body force per unit length in the fixed frame (with --W: plus W e_Z)")
    p.add_argument("--cauchy", type=_finite("--cauchy"), default=None,
                   help="Cauchy number C_Y >= 0; 0 means no flow (default 30 when no load option is given)")
    p.add_argument("--moment", type=_finite("--moment"), nargs=3, metavar=("MX", "MY", "MZ"), default=None,
                   help="terminal moment at the free end, fixed frame")
    p.add_argument("--tip-force", type=_finite("--tip-force"), nargs=3, metavar=("PX", "PY", "PZ"), default=None,
                   help="force at the free end, fixed frame")
    p.add_argument("--lift", choices=["physical", "paper"], default="physical",
                   help="sign of the ribbon's lift: physical (the default; docs/physics.md, Loads) or the paper's "
                        "convention, reversed, under which its Fig. 3 statements about the untwisted ribbon hold")
    add_profile_argument(p)


PROFILE_HELP = ("CSV of properties along s in [0, 1]: a column s and any of ei_y, ei_x, gj (factors on the "
                "rigidities), d (width factor of the flow load), w (body-force factor), twist_deg (natural twist "
                "angle, replaces --twist-deg), kappa0_x, kappa0_y (natural curvatures); docs/profiles.md")


def add_profile_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", metavar="CSV", default=None, help=PROFILE_HELP)


def read_profile(args):
    """The ``--profile`` file as a Profile, or None."""
    if getattr(args, "profile", None) is None:
        return None
    from dersim.profile import Profile

    return Profile.read_csv(args.profile)


def _twist_with_profile(profile, twist_deg):
    """The uniform twist to give RodParams next to ``profile``: 0 when its ``twist_deg`` column
    fixes the twist (an explicit --twist-deg that disagrees is refused by RodParams)."""
    if profile is not None and profile.has("twist_deg"):
        return 0.0 if twist_deg is None else twist_deg
    return twist_deg


def scene_from_args(args):
    """The Scene that the options describe; the rule for loads is in the module docstring."""
    from dersim.cases import get_case
    from dersim.loads import AeroLaw, LoadAero, LoadBody, LoadTipForce, LoadTipMoment
    from dersim.params import RodParams
    from dersim.scene import Scene

    rod_values = dict(DEFAULT_ROD)
    loads = dict(DEFAULT_LOADS)
    explicit = any(getattr(args, k) is not None for k in LOAD_OPTIONS)
    if args.case is not None:
        case = get_case(args.case)
        rod_values.update(section=case.section.value, lam=case.lam, eta=case.eta, twist_deg=case.twist_deg)
        loads = dict(W=case.W, cauchy=case.cauchy)
    elif explicit:
        loads = dict(W=0.0, cauchy=0.0)
    for key in ("section", "lam", "eta", "twist_deg", "psi0_deg"):
        if getattr(args, key) is not None:
            rod_values[key] = getattr(args, key)
    profile = read_profile(args)
    twist = rod_values["twist_deg"]
    if profile is not None and profile.has("twist_deg"):
        twist = _twist_with_profile(profile, args.twist_deg)
    rod = RodParams(lam=rod_values["lam"], eta=rod_values["eta"], twist_deg=twist,
                    section=rod_values["section"], profile=profile)
    if args.W is not None or args.body_force is not None:
        body = list(args.body_force) if args.body_force is not None else [0.0, 0.0, 0.0]
        body[2] += args.W if args.W is not None else 0.0
    else:
        body = [0.0, 0.0, loads["W"]]
    cauchy = loads["cauchy"] if args.cauchy is None else args.cauchy
    if cauchy < 0:
        raise ValueError(f"--cauchy must be >= 0, got {cauchy}")
    out = []
    if any(v != 0.0 for v in body):
        out.append(LoadBody(tuple(body)))
    if cauchy > 0:
        out.append(LoadAero(cauchy, AeroLaw.for_section(rod.section, args.lift)))
    if args.moment is not None:
        out.append(LoadTipMoment(tuple(args.moment)))
    if args.tip_force is not None:
        out.append(LoadTipForce(tuple(args.tip_force)))
    return Scene(rod, rod_values["psi0_deg"], tuple(out))


def versions() -> dict:
    """The versions of dersim and of what it computes with."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": sys.version.split()[0]}
    for name in ("dersim", "warp-lang", "numpy", "scipy"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _describe(scene) -> str:
    r = scene.rod
    loads = ", ".join(_load_words(load) for load in scene.loads) or "no loads"
    profile = "" if r.profile is None else f", profile {r.profile!r}"
    return (f"scene: {r.section.value}, lambda = {r.lam:g}, eta = {r.eta:g}, tau0 = {r.twist_deg:g} deg{profile}, "
            f"psi0 = {scene.psi0_deg:g} deg; loads: {loads}")


def _load_words(load) -> str:
    d = load.to_dict()
    kind = d.pop("load")
    return f"{kind} " + ", ".join(f"{k} = {v}" for k, v in d.items())


def _print_result(result, scene, as_json: bool) -> None:
    if as_json:
        out = result.to_dict()
        out["versions"] = versions()
        print(json.dumps(out))
    else:
        print(result.summary())
        print("  " + _describe(scene))
        stages = ", ".join(f"{s.name} {s.wall_time_s:.3f} s" for s in result.stages)
        print(f"  stages: {stages}")


def cmd_solve(args) -> int:
    from dersim.solvers import solve, solve_to_accuracy

    scene = scene_from_args(args)
    if args.accuracy is not None:
        result = solve_to_accuracy(scene, args.accuracy, method=args.method, device=args.device)
    else:
        result = solve(scene, args.n, method=args.method, tol=args.tol, max_iter=args.max_iter,
                       continuation=args.continuation, device=args.device)
    _print_result(result, scene, args.json)
    if args.render:
        from dersim.render import render_result

        title = f"tau0 = {scene.rod.twist_deg:g} deg, psi0 = {scene.psi0_deg:g} deg, N = {result.n}"
        path = render_result(result, args.render, section=scene.rod.section, title=title)
        print(f"render: {path}", file=sys.stderr if args.json else sys.stdout)
    if args.vtk:
        from dersim.export import write_vtk

        path = write_vtk(result, args.vtk)
        print(f"vtk: {path}", file=sys.stderr if args.json else sys.stdout)
    return 0 if result.converged else 1


def cmd_compare(args) -> int:
    import numpy as np

    from dersim.solvers import solve
    from dersim.solvers.bvp import strains_at

    scene = scene_from_args(args)
    if not 0.0 < args.tol < 1.0:
        raise ValueError(f"--tol must be in (0, 1), got {args.tol}")
    rod = solve(scene, args.n, method=args.method, tol=args.tol)
    ref = solve(scene, args.n, method="bvp", tol=args.tol)
    out = {"scene": scene.to_dict(),
           "rod": {"method": rod.method, "n": rod.n, "converged": rod.converged, "reason": rod.reason,
                   "wall_time_s": rod.wall_time_s, "stable": rod.stable},
           "bvp": {"converged": ref.converged, "reason": ref.reason, "mesh_nodes": ref.n, "wall_time_s": ref.wall_time_s}}
    if ref.converged:
        kx, ky, _ = strains_at(ref, rod.s)
        kt_ref = np.hypot(kx, ky)
        out["differences"] = {
            "root_bending_moment": [rod.root_bending_moment, ref.root_bending_moment,
                                    rod.root_bending_moment - ref.root_bending_moment],
            "drag": [rod.drag, ref.drag, rod.drag - ref.drag],
            "tip": [rod.tip.tolist(), ref.tip.tolist(), float(np.linalg.norm(rod.tip - ref.tip))],
            "kappa_t_max_abs": float(np.max(np.abs(rod.kappa_t - kt_ref))),
        }
    if args.json:
        out["versions"] = versions()
        print(json.dumps(out))
    else:
        print(_describe(scene))
        print(f"rod ({rod.method}, N = {rod.n}): {'converged' if rod.converged else 'NOT converged'}, {rod.wall_time_s:.3f} s")
        print(f"bvp ({ref.n} mesh nodes): {'converged' if ref.converged else 'NOT converged: ' + ref.reason}, "
              f"{ref.wall_time_s:.3f} s")
        if "differences" in out:
            d = out["differences"]
            print(f"{'':22s}{'rod':>16s}{'bvp':>16s}{'difference':>14s}")
            for key in ("root_bending_moment", "drag"):
                a, b, c = d[key]
                print(f"{key:22s}{a:16.8f}{b:16.8f}{c:14.2e}")
            print(f"{'tip':22s} |r - r_bvp| = {d['tip'][2]:.2e}")
            print(f"{'k_t(s)':22s} max |k_t - k_t,bvp| = {d['kappa_t_max_abs']:.2e}")
    return 0 if rod.converged and ref.converged else 1


def cmd_buckling(args) -> int:
    from dersim.buckling import critical_weight
    from dersim.params import RodParams

    profile = read_profile(args)
    twist = _twist_with_profile(profile, args.twist_deg if args.twist_deg != 0.0 else None)
    rod = RodParams(lam=args.lam, eta=args.eta, twist_deg=0.0 if twist is None else twist, section=args.section,
                    profile=profile)
    result = critical_weight(rod, args.n, psi0_deg=args.psi0_deg)
    if args.json:
        out = result.to_dict()
        out["versions"] = versions()
        print(json.dumps(out))
    else:
        print(result.summary())
    return 0 if result.converged else 1


def cmd_sweep(args) -> int:
    from tqdm import tqdm

    from dersim.cases import get_case
    from dersim.sweep import parse_range, run_sweep

    case = get_case(args.case)
    profile = read_profile(args)
    if profile is not None:
        case = dataclasses.replace(case, profile=profile)
    if profile is not None and profile.has("twist_deg"):
        if args.twist_deg is not None:
            raise ValueError(f"--twist-deg cannot be swept with a --profile whose twist_deg column fixes the twist "
                             f"(it ends at {profile.total_twist_deg:g} deg); leave --twist-deg out")
        twists = [profile.total_twist_deg]
    else:
        twists = parse_range(args.twist_deg if args.twist_deg is not None else "0:720:30", "--twist-deg")
    psi0s = parse_range(args.psi0_deg, "--psi0-deg")
    cauchys = parse_range(args.cauchy, "--cauchy") if args.cauchy is not None else [case.cauchy]
    if any(c < 0 for c in cauchys):
        raise ValueError(f"--cauchy must be >= 0, got {args.cauchy}")
    if not 0.0 < args.tol < 1.0:
        raise ValueError(f"--tol must be in (0, 1), got {args.tol}")
    total = len(twists) * len(psi0s) * len(cauchys)
    with tqdm(total=total, desc=f"sweep {case.name}", unit="eq", disable=None) as bar:
        n = SWEEP_N if args.n is None and args.accuracy is None else args.n
        counts = run_sweep(case, twists, psi0s, cauchys, n=n, accuracy=args.accuracy, method=args.method,
                           tol=args.tol, out=args.out, chunk_twists=args.chunk_twists,
                           workers=args.workers if args.workers > 1 else None, device=args.device,
                           progress=bar.update)
    at = f" at N = {counts['n']}" if args.accuracy is not None and counts["written"] else ""
    print(f"{counts['written']} rows written{at}, {counts['skipped']} already in {args.out}, of {counts['points']}")
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return {"solve": cmd_solve, "compare": cmd_compare, "buckling": cmd_buckling, "sweep": cmd_sweep}[args.command](args)
    except ValueError as exc:  # bad input
        print(f"dersim: error: {exc}", file=sys.stderr)
        return 2
    except (OSError, RuntimeError) as exc:  # a run that could not finish (a full disk, dying workers)
        print(f"dersim: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
