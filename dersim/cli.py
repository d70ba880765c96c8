"""The ``dersim`` command line.

``dersim solve`` relaxes one scene and prints its root moment, drag, tip, curvature nodes and
stability (or one JSON object with ``--json``), with the scene it solved. Exit codes: 0 converged
and stable; 1 not converged; 2 bad input (one line naming the parameter and its valid range); 3
converged but still unstable after the pushes along its unstable modes; 4 converged with its
stability unresolved.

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
import atexit
import functools
import gc
import json
import math
import re
import sys

from dersim.validate import check_tol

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


# A value that starts like a negative number: -3, -.5, -1e-3, and ranges and lists such as -25:-5:5.
_NEGATIVE = re.compile(r"-\.?[0-9]")
_NEGATIVE_NUMBER = re.compile(r"^-(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?$")


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # A vector's components may be negative with an exponent (``--tip-force 0 0 -1e6``): argparse
        # reads a word as a number, not an option, where this matches (its own misses "-1e6").
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message):  # one line and exit code 2, as argparse does, without the usage dump
        self.exit(2, f"dersim: error: {message}\n")

    def parse_known_args(self, args=None, namespace=None):
        if args is None:
            args = sys.argv[1:]
        return super().parse_known_args(self._join_negative(list(args)), namespace)

    def _join_negative(self, args):
        """``--W -25:-5:5`` as ``--W=-25:-5:5``, for every option of one value.

        argparse takes a word that starts with ``-`` for an option unless it is a plain number
        (``-3``, ``-1.5``), so ``-25:-5:5`` or ``-1e-3`` after an option would be refused with
        "expected one argument"; joined to its option by ``=`` it is that option's value."""
        out, k = [], 0
        while k < len(args):
            word = args[k]
            if word == "--":
                return out + args[k:]
            action = self._option_string_actions.get(word)
            if (action is not None and action.nargs is None and k + 1 < len(args)
                    and _NEGATIVE.match(args[k + 1])):
                out.append(f"{word}={args[k + 1]}")
                k += 2
                continue
            out.append(word)
            k += 1
        return out


METHOD_HELP = ("dr: dynamic relaxation of the discrete rod in its own coordinates (the default); newton: "
               "Newton on the same discrete equations; bvp: the continuum reference")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="dersim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    solve = sub.add_parser("solve", help="relax one scene to its static equilibrium")
    add_scene_arguments(solve)
    solve.add_argument("--method", choices=["dr", "newton", "bvp"], default="dr", help=METHOD_HELP)
    solve.add_argument("--n", type=_int_at_least("--n", 2), default=50,
                       help="edges of the discrete rod (default 50); with --method bvp, of the rod that gives its stability")
    solve.add_argument("--accuracy", type=_finite("--accuracy"), default=None,
                       help="relative error wanted in Mbar and D, in [1e-7, 1): picks N (or the BVP's tolerance) "
                            "from a Richardson estimate; overrides --n and --tol")
    solve.add_argument("--tol", type=_finite("--tol"), default=1e-6,
                       help="residual tolerance, in (0, 0.01] (default 1e-6)")
    solve.add_argument("--max-iter", type=_int_at_least("--max-iter", 1), default=None,
                       help="cap on pseudo-time steps (dr, default 200000) or Newton steps (newton, default 60)")
    solve.add_argument("--continuation", type=_int_at_least("--continuation", 1), default=1,
                       help="load stages of the relaxation (default 1: full load at once)")
    solve.add_argument("--device", default=None, help="Warp device, cpu or cuda:0 (default cpu)")
    solve.add_argument("--json", action="store_true", help="print one JSON object")
    solve.add_argument("--all-states", action="store_true",
                       help="list the distinct equilibria found by the relaxation, by continuations in psi0 from "
                            "either end (in flow) and by deflated Newton, each with its stability")
    solve.add_argument("--render", metavar="PNG", default=None,
                       help="also draw the deformed rod off screen to this .png (or .jpg, .bmp, .tif)")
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
    sweep = sub.add_parser("sweep", help="equilibria over a grid of twist, incidence, flow, weight, lambda, eta, to CSV")
    add_scene_arguments(sweep, axes=True)
    res = sweep.add_mutually_exclusive_group()
    res.add_argument("--n", type=_int_at_least("--n", 2), default=None, help=f"edges of the discrete rod (default {SWEEP_N})")
    res.add_argument("--accuracy", type=_finite("--accuracy"), default=None,
                     help="relative error asked of Mbar and D: picks N, and each row carries its error estimate")
    sweep.add_argument("--method", choices=["dr", "newton", "bvp"], default="dr", help=METHOD_HELP)
    sweep.add_argument("--tol", type=_finite("--tol"), default=1e-6, help="residual tolerance (default 1e-6)")
    sweep.add_argument("--out", required=True, help="CSV file; an existing one is resumed")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_int_at_least("--workers", 1), default=1,
                       help="processes solving chunks in parallel on this machine (default 1)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run the chunks on Dask: a scheduler's address (tcp://HOST:PORT), or local:K for a "
                            "LocalCluster of K workers (pip install 'dersim[dask]')")
    sweep.add_argument("--chunk-lines", "--chunk-twists", dest="chunk_lines", type=_int_at_least("--chunk-lines", 1),
                       default=None, help="lines (all incidences of one twist, flow, ...) per chunk (default: up to 16, "
                                          "fewer where that gives each worker two chunks; the rows do not depend on it)")
    sweep.add_argument("--device", default=None, help="Warp device, cpu or cuda:0 (default cpu)")
    sweep.add_argument("--states", action="store_true",
                       help="also solve each point from the straight rod; rows where the two paths reach two "
                            "distinct stable states get states = 2 and the other's Mbar (Mbar_other)")
    branch = sub.add_parser("branch", help="follow an equilibrium through a parameter: folds, branch points, "
                                           "branch switching, two-parameter loci")
    add_scene_arguments(branch)
    add_branch_arguments(branch)
    plot = sub.add_parser("plot", help="draw what sweep CSVs hold: the Fig. 5 kind, a heat map, a rose (matplotlib)")
    plot.add_argument("files", nargs="+", metavar="FILE.csv", help="sweep files (one curve per case and per varying axis)")
    plot.add_argument("--kind", choices=["extreme", "heatmap", "rose", "branch"], default="extreme",
                      help="extreme: a quantity maximised over --over against --x (Fig. 5); heatmap: over --x and --y; "
                           "rose: against psi0, a curve per --by (Fig. 3a/b); branch: a dersim branch CSV, the "
                           "quantity against the parameter (stable solid, unstable dashed, folds and branch points "
                           "marked) (default extreme)")
    plot.add_argument("--quantity", default="Mbar", choices=["Mbar", "D", "tip_x", "tip_y", "tip_z", "error_estimate",
                                                              "iterations", "lowest_eigenvalue"],
                      help="what to draw (default Mbar; lowest_eigenvalue for a branch)")
    plot.add_argument("--x", default=None, help="horizontal axis (default twist_deg)")
    plot.add_argument("--y", default=None, help="vertical axis of a heat map (default psi0_deg)")
    plot.add_argument("--over", default=None, help="the axis an extreme is taken over (default psi0_deg)")
    plot.add_argument("--min", dest="minimum", action="store_true", help="the smallest instead of the largest")
    plot.add_argument("--by", default=None, help="one curve per value of this axis (rose: default twist_deg)")
    plot.add_argument("--at", action="append", default=[], metavar="AXIS=VALUE",
                      help="keep only the rows with this value of an axis (repeatable)")
    plot.add_argument("--title", default=None, help="a title above the picture")
    plot.add_argument("--out", default=None, metavar="PNG|SVG",
                      help="the picture (default: the first file's name with _KIND.png)")
    return parser


# dersim.branch.params.PARAMETERS, written out so that building the parser imports no solver (a
# test holds the two equal).
BRANCH_PARAMETERS = ("W", "cauchy", "twist_deg", "psi0_deg", "lam", "eta", "tip_force_x", "tip_force_y",
                     "tip_force_z", "moment_x", "moment_y", "moment_z", "profile_scale")


def add_branch_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``dersim branch`` (besides the scene's)."""
    p.add_argument("--param", required=True, choices=BRANCH_PARAMETERS, metavar="PARAM",
                   help="the parameter continued: " + ", ".join(BRANCH_PARAMETERS))
    p.add_argument("--to", type=_finite("--to"), required=True, help="where the branch should end")
    p.add_argument("--from", dest="start", type=_finite("--from"), default=None,
                   help="where it starts (default: the scene's own value)")
    p.add_argument("--n", type=_int_at_least("--n", 4), default=100, help="edges of the discrete rod (default 100)")
    p.add_argument("--max-points", type=_int_at_least("--max-points", 2), default=200,
                   help="points per branch at most (default 200)")
    p.add_argument("--ds", type=_finite("--ds"), default=0.05, help="first arclength step (default 0.05)")
    p.add_argument("--ds-max", type=_finite("--ds-max"), default=0.5, help="largest arclength step (default 0.5)")
    p.add_argument("--tol", type=_finite("--tol"), default=1e-9, help="residual tolerance of every point (default 1e-9)")
    p.add_argument("--switch", action="store_true", help="follow the branches through each branch point, both ways")
    p.add_argument("--depth", type=_int_at_least("--depth", 1), default=None,
                   help="levels of branch switching (an automatic diagram; implies --switch)")
    p.add_argument("--locus", default=None, choices=BRANCH_PARAMETERS, metavar="PARAM2",
                   help="continue a fold or branch point of the branch in PARAM and PARAM2 (two parameters)")
    p.add_argument("--locus-to", type=_finite("--locus-to"), default=None, help="where PARAM2 should end")
    p.add_argument("--locus-event", default=None, metavar="LABEL",
                   help="the event to continue (LP1, BP2, ...; default the first)")
    p.add_argument("--out", default=None, metavar="FILE.csv",
                   help="the points as CSV, written as they are found (events in FILE.events.json)")
    p.add_argument("--vtk", default=None, metavar="DIR", help="also the states along the branches as a VTK series")
    p.add_argument("--json", action="store_true", help="print one JSON object: param, points, events, branches")
    p.add_argument("--device", default=None, help="Warp device (default cpu)")


AXIS_HELP = " (a sweep axis: A:B:STEP, A,B,C or one value; a negative STEP runs down, e.g. -5:-25:-5)"


def add_scene_arguments(p: argparse.ArgumentParser, axes: bool = False) -> None:
    """The options that describe a scene; with ``axes`` (``dersim sweep``) the numbers of
    ``options.AXES`` take ranges, parsed later by ``sweep.parse_range``."""

    def number(name, help_text):
        if axes:
            return dict(type=str, default=None, metavar="VALUES", help=help_text + AXIS_HELP)
        return dict(type=_finite(name), default=None, help=help_text)

    p.add_argument("--case", default=None,
                   help="start from a named case or specimen (flexible-ribbon, eelgrass, cattail, "
                        "weightless-rod, daffodil, C1..C6, S1..S5); explicit options override it"
                        + ("; a sweep takes a list a,b,c or all (the five Table 2 cases: Fig. 5 in one run)"
                           if axes else ""))
    p.add_argument("--section", choices=["ribbon", "circular"], default=None,
                   help="cross-section: picks the drag/lift law (default ribbon)")
    p.add_argument("--lam", **number("--lam", "lambda = (EI)_y/(EI)_x > 0 (default 0.0022)"))
    p.add_argument("--eta", **number("--eta", "eta = (EI)_y/GJ > 0 (default 0.675)"))
    p.add_argument("--twist-deg", **number("--twist-deg", "intrinsic twist tau0, total angle in degrees (default 360"
                                                          + (r"; a sweep's 0:720:30)" if axes else ")")))
    p.add_argument("--psi0-deg", **number("--psi0-deg", "root incidence psi0, degrees (default 0"
                                                        + (r"; a sweep's 0:180:15)" if axes else ")")))
    p.add_argument("--W", **number("--W", "weight W e_Z: W < 0 upright, W > 0 buoyant or hanging (default -1.93 "
                                          "when no load option is given)"))
    p.add_argument("--body-force", type=_finite("--body-force"), nargs=3, metavar=("FX", "FY", "FZ"), default=None,
                   help="body force per unit length in the fixed frame (with --W: plus W e_Z)")
    p.add_argument("--cauchy", **number("--cauchy", "Cauchy number C_Y >= 0; 0 means no flow (default 30 when no "
                                                    "load option is given)"))
    p.add_argument("--moment", type=_finite("--moment"), nargs=3, metavar=("MX", "MY", "MZ"), default=None,
                   help="terminal moment at the free end, fixed frame")
    p.add_argument("--tip-force", type=_finite("--tip-force"), nargs=3, metavar=("PX", "PY", "PZ"), default=None,
                   help="force at the free end, fixed frame")
    p.add_argument("--lift", choices=["physical", "paper"], default="physical",
                   help="sign of the ribbon's lift: physical (the default; docs/physics.md, Loads) or the paper's "
                        "convention, reversed, under which its Fig. 3 statements about the untwisted ribbon hold")
    p.add_argument("--lift-axis", choices=["paper", "flow-normal"], default="paper",
                   help="direction of the ribbon's lift: paper (the default: the section's projection of e_Y, "
                        "undefined for an edge along e_Y) or flow-normal (e_z x e_n: perpendicular to the normal flow "
                        "in the section, whichever way the tangent points; the same as paper for an edge pointing up "
                        "in a plane with e_Z and e_X or e_Y; docs/physics.md, Loads)")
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


def scene_from_args(args):
    """The Scene that the options describe; the rule for loads is in the module docstring."""
    from dersim.options import SceneOptions

    return SceneOptions.from_args(args).scene()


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
    if args.accuracy is not None and (args.max_iter is not None or args.continuation != 1):
        raise ValueError("--accuracy picks its own resolutions and solves each at full load: give it without "
                         "--max-iter and --continuation")
    if args.method == "bvp" and (args.max_iter is not None or args.continuation != 1):
        raise ValueError("--method bvp ramps its own load and counts Newton solves, not steps: give it without "
                         "--max-iter and --continuation")
    if args.all_states:
        return _all_states(args, scene)
    if args.accuracy is not None:
        result = solve_to_accuracy(scene, args.accuracy, method=args.method, device=args.device)
    else:
        result = solve(scene, args.n, method=args.method, tol=args.tol, max_iter=args.max_iter,
                       continuation=args.continuation, device=args.device)
        if args.method == "bvp" and not result.converged:
            result = _bvp_past_its_ramp(scene, result, args)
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
    return exit_code(result)


# Exit codes of dersim solve (and compare): what a script can tell without reading the output.
EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT, EXIT_UNSTABLE, EXIT_UNRESOLVED = 0, 1, 2, 3, 4


def exit_code(result) -> int:
    """0 converged and stable (or not checked: ``check_stability=False``); 1 not converged; 3
    converged but still unstable after the pushes along its unstable modes (a BVP equilibrium:
    unstable); 4 converged, stability unresolved (a BVP equilibrium: also without a verdict)."""
    if not result.converged:
        return EXIT_NOT_CONVERGED
    if result.stability is not None and result.stability.stable is False:
        return EXIT_UNSTABLE
    if result.stability is not None and result.stability.stable is None:
        return EXIT_UNRESOLVED
    if result.method == "bvp" and result.stability is None:  # the discrete rod could not follow it (a note says why)
        return EXIT_UNRESOLVED
    return EXIT_OK


def _all_states(args, scene) -> int:
    from dersim.branch.deflation import all_states

    if args.accuracy is not None or args.method != "dr":
        raise ValueError("--all-states works on the discrete rod at one --n (not with --accuracy or --method)")
    states = all_states(scene, args.n, tol=min(args.tol, 1e-9), device=args.device)
    stable = sum(1 for r in states if r.stable)
    if args.json:
        print(json.dumps({"scene": scene.to_dict(), "states": [r.to_dict() for r in states], "stable_states": stable,
                          "versions": versions()}))
    else:
        print(f"{len(states)} distinct equilibria, {stable} stable  ({_describe(scene)})")
        for k, r in enumerate(states):
            print(f"state {k + 1}: {r.reason}")
            print("\n".join("  " + line for line in r.summary().splitlines()[1:]))
    return 0 if states and all(r.converged for r in states) else 1


SEED_TOL = 1e-8  # the discrete rod's tolerance where it seeds the BVP: a start, not the answer


def _bvp_past_its_ramp(scene, ramp, args):
    """Where the BVP's load ramp from the unloaded rod did not converge (it can stall short of the
    full load, as at the daffodil's tau0 = 270, psi0 = 45 deg), the BVP solved again from the
    discrete rod's equilibrium at ``--n``, as ``dersim compare`` does, with its verdict; the ramp's
    result, told so, where that does not converge either. The reason says which it is; the stages
    keep the ramp's and the rod's time."""
    from dersim.solvers import solve
    from dersim.solvers.bvp import solve_bvp
    from dersim.solvers.solve import BVP_TOL_MAX, bvp_stability

    try:  # checked, so that an unstable state is left for the stable one beside it (as compare's rod)
        rod = solve(scene, args.n, method="dr", tol=SEED_TOL, device=args.device)
    except ValueError as exc:  # a --n the rod cannot resolve, or hold
        ramp.reason += f"; not solved again from the discrete rod's equilibrium: {exc}"
        return ramp
    if not rod.converged:
        ramp.reason += f"; the discrete rod at n = {rod.n} to start it from did not converge either ({rod.reason})"
        return ramp
    seeded = solve_bvp(scene, tol=min(args.tol, BVP_TOL_MAX), initial=rod)
    if not seeded.converged:
        ramp.reason += (f"; solved again from the discrete rod's equilibrium (n = {rod.n}), it did not converge "
                        f"either ({seeded.reason})")
        return ramp
    bvp_stability(seeded, rod.n, device=args.device)
    seeded.reason += (f"; solved from the discrete rod's equilibrium (dr, n = {rod.n}): the load ramp from the "
                      f"unloaded rod did not converge ({ramp.reason})")
    seeded.add_stage("bvp ramp (did not converge)", ramp.wall_time_s)
    seeded.add_stage("dr seed", rod.wall_time_s, rod.iterations)
    seeded.stages = seeded.stages[-2:] + seeded.stages[:-2]  # in the order they ran
    return seeded


def cmd_compare(args) -> int:
    import numpy as np

    from dersim.solvers import solve
    from dersim.solvers.bvp import strains_at

    scene = scene_from_args(args)
    check_tol("--tol", args.tol)
    rod = solve(scene, args.n, method=args.method, tol=args.tol)
    ref = solve(scene, args.n, method="bvp", tol=args.tol)
    ref, own, caution = _reference_of(scene, rod, ref, args.tol)
    out = {"scene": scene.to_dict(),
           "rod": {"method": rod.method, "n": rod.n, "converged": rod.converged, "reason": rod.reason,
                   "wall_time_s": rod.wall_time_s, "stable": rod.stable},
           "bvp": {"converged": ref.converged, "reason": ref.reason, "mesh_nodes": ref.n, "wall_time_s": ref.wall_time_s,
                   "stable": ref.stable, "seeded_from_rod": own is not None}}
    if caution:
        out["caution"] = caution
    if own is not None:
        out["bvp"]["own_ramp"] = {"converged": own.converged, "reason": own.reason, "stable": own.stable,
                                  "root_bending_moment": own.root_bending_moment if own.converged else None,
                                  "tip": own.tip.tolist() if own.converged else None, "wall_time_s": own.wall_time_s}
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
        if own is not None:
            print(_own_ramp_note(rod, own))
        if caution:
            print(f"  caution: {caution}")
        if "differences" in out:
            d = out["differences"]
            print(f"{'':22s}{'rod':>16s}{'bvp':>16s}{'difference':>14s}")
            for key in ("root_bending_moment", "drag"):
                a, b, c = d[key]
                print(f"{key:22s}{a:16.8f}{b:16.8f}{c:14.2e}")
            print(f"{'tip':22s} |r - r_bvp| = {d['tip'][2]:.2e}")
            print(f"{'k_t(s)':22s} max |k_t - k_t,bvp| = {d['kappa_t_max_abs']:.2e}")
    return 0 if rod.converged and ref.converged else 1


def _reference_of(scene, rod, ref, tol):
    """The BVP equilibrium to hold the rod to, and the BVP's own result where that is not it.

    The BVP reaches its equilibrium by a load ramp from the unloaded rod, the relaxation by its own
    path (and past an unstable state to the stable one beside it), so where a plant has several
    equilibria the two can end on different ones (an upright column past its buckling load: the
    ramp stays straight, the rod bends). Where the ramp fails or ends more than
    ``solve.other_equilibrium_tip(N)`` from the rod's tip (a cue to look, not the verdict), the BVP is
    solved again from the rod's state; if that converges to another equilibrium than the ramp's, it
    is the reference (with its stability, ``solve.bvp_stability``), and the ramp's result is
    returned beside it. Returns ``(reference, the ramp's result or None, caution)``: the caution
    says when the tips stay that far apart and solving from the rod's state did not help."""
    from dersim.solvers.bvp import solve_bvp
    from dersim.solvers.solve import BVP_TOL_MAX, bvp_stability, other_equilibrium_tip, tip_distance

    apart = other_equilibrium_tip(rod.n)
    if not rod.converged or (ref.converged and tip_distance(rod, ref) <= apart):
        return ref, None, ""
    seeded = solve_bvp(scene, tol=min(tol, BVP_TOL_MAX), initial=rod)
    if seeded.converged and (not ref.converged or tip_distance(seeded, ref) > apart):
        bvp_stability(seeded, rod.n)
        return seeded, ref, ""
    if not ref.converged:
        return ref, None, ""
    why = "did not converge" if not seeded.converged else "came back to the ramp's equilibrium"
    return ref, None, (f"the rod's tip is {tip_distance(rod, ref):.2e} from the bvp's, more than a discretisation "
                       f"error at N = {rod.n} ({apart:.0e}); the bvp solved again from the rod's state {why}: the two "
                       "may be different equilibria")


def _own_ramp_note(rod, own) -> str:
    from dersim.solvers.solve import tip_distance

    if not own.converged:
        return (f"  the bvp above was solved from the rod's state: the bvp's load ramp from the unloaded rod did "
                f"not converge ({own.reason})")
    verdict = {True: "stable", False: "unstable"}.get(own.stable, "stability not checked")
    return (f"  the bvp above was solved from the rod's state: the bvp's load ramp from the unloaded rod reached "
            f"another equilibrium ({verdict}), tip {tip_distance(rod, own):.2e} from the rod's, Mbar "
            f"{own.root_bending_moment:.8f}")


def cmd_buckling(args) -> int:
    from dersim.buckling import critical_weight
    from dersim.params import RodParams

    # A profile's twist_deg column replaces the default 0 (RodParams refuses a twist that disagrees).
    rod = RodParams(lam=args.lam, eta=args.eta, twist_deg=args.twist_deg, section=args.section,
                    profile=read_profile(args))
    result = critical_weight(rod, args.n, psi0_deg=args.psi0_deg)
    if args.json:
        out = result.to_dict()
        out["versions"] = versions()
        print(json.dumps(out))
    else:
        print(result.summary())
    return 0 if result.converged else 1


def sweep_cases(text):
    """``--case`` of a sweep: one name, a list ``a,b,c``, or ``all`` (the paper's five Table 2 cases)."""
    from dersim.cases import CASES, get_case

    if text is None:
        return [None]
    if text.strip().lower() == "all":
        return list(CASES)
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise ValueError(f"--case must name a case, a list a,b,c or all, got {text!r}")
    if len(names) > 1 and any(n.lower() == "all" for n in names):
        raise ValueError(f"--case all stands alone (the five Table 2 cases), not in a list, got {text!r}")
    for name in names:
        get_case(name)  # refuses an unknown name with the list of known ones
    if len(set(names)) != len(names):
        raise ValueError(f"--case names a case twice: {text!r}")
    return names


SWEEP_DEFAULT_AXES = {"twist_deg": "0:720:30", "psi0_deg": "0:180:15"}


def sweep_axes(args, options) -> dict:
    """The grid's axes from the options given as ranges; twist and incidence default to the Fig. 5
    grid (the twist not when a profile fixes it)."""
    from dersim.options import AXES
    from dersim.sweep import parse_range

    axes = {}
    profile_twist = options.profile is not None and options.profile.has("twist_deg")
    for name in AXES:
        text = getattr(args, name)
        if name == "twist_deg" and profile_twist:
            if text is not None:
                raise ValueError(f"--twist-deg cannot be swept with a --profile whose twist_deg column fixes the "
                                 f"twist (it ends at {options.profile.total_twist_deg:g} deg); leave --twist-deg out")
            continue
        if text is None:
            text = SWEEP_DEFAULT_AXES.get(name)
        if text is not None:
            axes[name] = parse_range(text, "--" + name.replace("_", "-"))
    if any(c < 0 for c in axes.get("cauchy", [])):
        raise ValueError(f"--cauchy must be >= 0, got {args.cauchy}")
    return axes


def cmd_sweep(args) -> int:
    from tqdm import tqdm

    from dersim.options import AXES, SceneOptions
    from dersim.sweep import run_sweep

    # The axes are given as ranges: the scene options carry everything else.
    fixed = argparse.Namespace(**{k: (None if k in AXES else v) for k, v in vars(args).items()})
    names = sweep_cases(args.case)
    cases = [SceneOptions.from_args(argparse.Namespace(**{**vars(fixed), "case": name})) for name in names]
    options = cases if len(cases) > 1 else cases[0]
    axes = sweep_axes(args, cases[0])
    check_tol("--tol", args.tol)
    total = math.prod(len(v) for v in axes.values()) * len(cases)
    label = ", ".join(c.label for c in cases)
    try:
        with tqdm(total=total, desc=f"sweep {label}", unit="eq", disable=None) as bar:
            n = SWEEP_N if args.n is None and args.accuracy is None else args.n
            counts = run_sweep(options, axes, n=n, accuracy=args.accuracy, method=args.method, tol=args.tol,
                               out=args.out, chunk_lines=args.chunk_lines,
                               workers=args.workers if args.workers > 1 else None, scheduler=args.scheduler,
                               device=args.device, progress=bar.update, states=args.states,
                               say=lambda line: bar.write(f"dersim: note: --workers {args.workers}: {line}", file=sys.stderr))
    except KeyboardInterrupt:
        from dersim.sweep import rows_on_disk

        print(f"dersim: interrupted; {rows_on_disk(args.out)} of the {total} rows are in {args.out}: the same "
              "command again resumes the sweep", file=sys.stderr)
        return INTERRUPTED
    n_used = counts["n"]
    if isinstance(n_used, dict):
        n_used = ", ".join(f"{k} {v}" for k, v in n_used.items())
    at = f" at N = {n_used}" if args.accuracy is not None and counts["written"] else ""
    print(f"{counts['written']} rows written{at}, {counts['skipped']} already in {args.out}, of {counts['points']}")
    return 0


def cmd_branch(args) -> int:
    from dersim.branch.output import BranchWriter
    from dersim.export import write_branch_series
    from dersim.branch.switching import diagram

    scene = scene_from_args(args)
    if (args.locus is None) != (args.locus_to is None):
        raise ValueError("--locus and --locus-to go together: the second parameter and where it should end")
    writer = BranchWriter(args.out, args.param, header={"scene": scene.to_dict()}) if args.out else None
    hooks = dict(on_point=writer.on_point if writer else None, on_event=writer.on_event if writer else None)
    depth = args.depth or (1 if args.switch else 0)
    try:
        branches = diagram(scene, args.param, args.to, depth=depth, start=args.start, n=args.n, ds=args.ds,
                           ds_max=args.ds_max, tol=args.tol, max_points=args.max_points, device=args.device, **hooks)
        loc = _branch_locus(args, scene, branches[0]) if args.locus else None
    finally:
        if writer:
            writer.close()
    if args.vtk:
        print(f"vtk: {write_branch_series(branches, args.vtk)}", file=sys.stderr if args.json else sys.stdout)
    if args.json:
        out = {"param": args.param, "points": [p.to_dict() for b in branches for p in b.points],
               "events": [e.to_dict() for b in branches for e in b.events],
               "branches": [{k: v for k, v in b.to_dict().items() if k not in ("points", "events")} for b in branches],
               "versions": versions()}
        if loc is not None:
            out["locus"] = loc.to_dict()
        print(json.dumps(out))
    else:
        print("  " + _describe(scene))
        for b in branches:
            origin = f" from {b.parent}" if b.parent else ""
            print(f"branch {b.id}{origin}: {len(b.points)} points, {b.reason}, {b.wall_time_s:.2f} s")
            for e in b.events:
                double = " (double)" if e.multiplicity == 2 else ""
                if not e.smooth:
                    double += (f" (at a corner of the drag law: the lowest eigenvalue jumps to {e.eigenvalue:.2g} "
                               "without passing zero)")
                print(f"  {e.label:5s} {e.type}{double} at {args.param} = {e.value:.10g}, Mbar = {e.Mbar:.6g}, "
                      f"unstable modes {e.unstable_before} -> {e.unstable_after}")
        if loc is not None:
            print(f"locus of the {loc.kind} in ({', '.join(loc.params)}): {len(loc.points)} points, {loc.reason}")
            for pt in loc.points[:: max(1, len(loc.points) // 10)]:
                print(f"  {loc.params[0]} = {pt.values[0]:.8g}, {loc.params[1]} = {pt.values[1]:.8g}, Mbar = {pt.Mbar:.6g}")
        if writer:
            print(f"csv: {args.out}; events: {writer.events_path}")
    return 0 if all(b.completed or "max_points" in b.reason for b in branches) else 1


def _branch_locus(args, scene, root):
    """The two-parameter locus of the branch's first event (or ``--locus-event``), written beside ``--out``."""
    from pathlib import Path

    from dersim.branch.locus import locus
    from dersim.branch.output import LocusWriter

    events = [e for e in root.events if args.locus_event in (None, e.label)]
    if not events:
        found = ", ".join(e.label for e in root.events) or "none"
        raise ValueError(f"--locus-event {args.locus_event or '(first)'} is not an event of the branch (found: {found})")
    writer = LocusWriter(Path(args.out).with_suffix(".locus.csv"), (args.param, args.locus)) if args.out else None
    try:
        return locus(events[0], scene, args.param, args.locus, args.locus_to, n=args.n, ds=args.ds, ds_max=args.ds_max,
                     tol=args.tol, max_points=args.max_points, on_point=writer.on_point if writer else None)
    finally:
        if writer:
            writer.close()


def cmd_plot(args) -> int:
    from pathlib import Path

    from dersim.plot import plot_sweep

    at = {}
    for item in args.at:
        name, sep, value = item.partition("=")
        if not sep or not value:
            raise ValueError(f"--at must be AXIS=VALUE, got {item!r}")
        at[name.strip()] = value.strip()
    out = args.out or str(Path(args.files[0]).with_suffix("")) + f"_{args.kind}.png"
    path = plot_sweep(args.files, out, kind=args.kind, quantity=args.quantity, x=args.x, y=args.y, over=args.over,
                      minimum=args.minimum, by=args.by, at=at, title=args.title)
    print(f"plot: {path}")
    return 0


INTERRUPTED = 130  # the exit code of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it)
BROKEN_PIPE = 141  # the exit code of a command whose reader closed its stdout (128 + SIGPIPE)


def _drop_stdout() -> None:
    """Point stdout at ``/dev/null``, so that the interpreter's last flush at exit does not fail
    again on the closed pipe (the Python documentation's recipe, "Note on SIGPIPE")."""
    import os

    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError):  # no stdout descriptor to point elsewhere
        pass


@functools.cache  # registered once per process, however often main runs
def _freeze_at_exit() -> None:
    """Let the process end without walking every object in the interpreter's last garbage
    collections (``gc.freeze`` at exit): Warp leaves over a hundred thousand, and the walk is a
    measurable part of a short command (docs/startup.md, "Exit"). Objects are still freed by their
    reference counts; only finalizers of objects left in reference cycles at exit are skipped,
    which Python does not promise to run anyway."""
    atexit.register(gc.freeze)


# The options that name where a command writes (file or directory), checked before any work.
OUTPUTS = {"solve": (("render", "--render", "picture"), ("vtk", "--vtk", "file")), "sweep": (("out", "--out", "file"),),
           "branch": (("out", "--out", "file"), ("vtk", "--vtk", "dir")), "plot": (("out", "--out", "file"),)}


def check_output(option: str, path: str, kind: str = "file") -> None:
    """``ValueError`` unless ``path`` can be written: not empty, a file where a file is meant (a
    directory where one is), and in a place this process can create files (the nearest existing
    folder above it; missing folders are made when the command writes). ``kind`` is ``"file"``,
    ``"dir"`` or ``"picture"`` (a file whose suffix is a format the renderer writes)."""
    import os
    import tempfile
    from pathlib import Path

    if not path:
        raise ValueError(f"{option} must name a {'folder' if kind == 'dir' else 'file'}, got ''")
    if kind == "picture":  # a file whose suffix names a format the renderer writes
        from dersim.render import check_picture_path

        check_picture_path(path, option)
        kind = "file"
    target = Path(path)
    if kind == "file" and target.is_dir():
        raise ValueError(f"{option} {path!r} is a folder; give a file name")
    if kind == "dir" and target.exists() and not target.is_dir():
        raise ValueError(f"{option} {path!r} is a file; give a folder")
    place = target.parent if kind == "file" or not target.exists() else target
    while not place.exists():
        place = place.parent
    if not place.is_dir():
        raise ValueError(f"{option} {path!r}: {str(place)!r} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=place):
            pass
    except OSError as exc:
        raise ValueError(f"{option} {path!r}: cannot write in {str(place)!r} ({exc.strerror or exc})") from None
    if os.path.exists(path) and kind == "file" and not os.access(path, os.W_OK):
        raise ValueError(f"{option} {path!r} cannot be written (no permission)")


def main(argv=None) -> int:
    _freeze_at_exit()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        for attr, option, kind in OUTPUTS.get(args.command, ()):
            value = getattr(args, attr, None)
            if value is not None:
                check_output(option, value, kind)
        commands = {"solve": cmd_solve, "compare": cmd_compare, "buckling": cmd_buckling, "sweep": cmd_sweep,
                    "branch": cmd_branch, "plot": cmd_plot}
        code = commands[args.command](args)
        sys.stdout.flush()  # here, where a closed pipe is caught, not in the interpreter's exit
        return code
    except ValueError as exc:  # bad input
        print(f"dersim: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (``dersim solve | head -3``): nothing is left to say
        _drop_stdout()
        return BROKEN_PIPE
    except (OSError, RuntimeError) as exc:  # a run that could not finish (a full disk, dying workers)
        print(f"dersim: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # Ctrl-C: what a command writes as it goes (a sweep's rows, a branch's points) is kept
        print("dersim: interrupted", file=sys.stderr)
        return INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
