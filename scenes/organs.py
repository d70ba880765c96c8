"""Plant organs whose properties vary along their length (profiles in ``profiles/``).

* A tapered leaf upright in wind: the cattail case of Table 2 (lambda = 0.032, W = -6.6, C_Y = 30)
  with ``profiles/tapered-leaf.csv``: width and thickness tapering toward the tip, and its 360 deg
  of natural twist concentrated in the lower 60 % (where the bending moment is largest). Beside
  it the uniform leaf with the same total twist.
* A naturally curved stem under its own weight: a circular stem (lambda = 1, eta = 1.3) with
  ``profiles/curved-stem.csv`` (diameter tapering, natural curvature growing toward the top, a
  nodding stalk) at W = -6, 0.55 of the weight that buckles the same stem when straight
  (|W_cr| = 10.86 at N = 100: ``dersim buckling --lam 1 --eta 1.3`` on the profile without its
  curvature), and unloaded (its rest shape).
* A buoyant tapered strap in a current: the eelgrass case (lambda = 0.0019, W = +20, C_Y = 30) with
  ``profiles/eelgrass-strap.csv`` (constant width, a rounded tip, thinning toward it).

The profiles are illustrative, not measured; each CSV says how it was built. The ribbons are drawn
0.05 of their length wide at the root (wider than the plants) so that the taper shows. Every organ is solved
by the relaxation at N and by the BVP, and their differences are reported.

Run:   python scenes/organs.py [--quick] [--out DIR] [--n N]
       Pictures go to DIR and data to DATA: DIR/data with --out DIR, else renders/ and out/scenes/.
Time:  about 5 s with --quick (N = 40), 6 s in full (N = 100), on a 2-core CPU; most of it the BVP.
Writes DIR/organ_<name>.png, and in DATA: organs.csv (Mbar, D, tip, nodes, BVP differences),
organs.json.
Check: everything converged and stable; Mbar, D and the tip within 2e-3 (N = 100) or 1e-2
(N = 40) of the BVP; the tapered leaf's root moment differs from the uniform leaf's; the stem sags
under its weight (tip X beyond the rest shape's); the strap stays up (tip Z > 0.5).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from _common import (Checks, edges, fmt_nodes, out_dirs, parse_args, render, result_record, write_csv,
                     write_json)

PROFILES = Path(__file__).resolve().parent.parent / "profiles"


def organs() -> dict:
    """label -> (Scene, picture options, title)."""
    from dersim import AeroLaw, LoadAero, LoadBody, RodParams, Scene, get_case
    from dersim.profile import Profile

    leaf = get_case("cattail")
    eel = get_case("eelgrass")
    leaf_profile = Profile.read_csv(PROFILES / "tapered-leaf.csv")
    stem_profile = Profile.read_csv(PROFILES / "curved-stem.csv")
    strap_profile = Profile.read_csv(PROFILES / "eelgrass-strap.csv")
    wind = (LoadBody.weight(leaf.W), LoadAero(leaf.cauchy, AeroLaw.ribbon()))
    # Drawn wider than they are (the cattail's width is 1.2 % of its length) so the taper shows.
    leaf_draw = {"section": "ribbon", "width": 0.05, "thickness": 0.004}
    stem = RodParams(lam=1.0, eta=1.3, section="circular", profile=stem_profile)
    stem_draw = {"section": "circular", "radius": 0.02, "show_flow": False}
    eel_draw = {"section": "ribbon", "width": 0.05, "thickness": 0.004}
    return {
        "tapered_leaf": (Scene(leaf.rod(profile=leaf_profile), 0.0, wind), leaf_draw,
                         "tapered leaf (cattail case), twist in the lower 60 %, C_Y = 30"),
        "uniform_leaf": (Scene(leaf.rod(twist_deg=360.0), 0.0, wind), leaf_draw,
                         "uniform leaf (cattail case), tau0 = 360 deg, C_Y = 30"),
        "curved_stem": (Scene(stem, 0.0, (LoadBody.weight(-6.0),)), stem_draw,
                        "naturally curved tapering stem under its weight, W = -6"),
        "curved_stem_rest": (Scene(stem, 0.0, ()), stem_draw, "the same stem unloaded (its rest shape)"),
        "eelgrass_strap": (Scene(eel.rod(profile=strap_profile), 0.0,
                                 (LoadBody.weight(eel.W), LoadAero(eel.cauchy, AeroLaw.ribbon()))), eel_draw,
                           "buoyant tapered strap (eelgrass case), W = +20, C_Y = 30"),
    }


def main(argv=None):
    args = parse_args(__doc__, argv)
    check = Checks("plant organs with properties along s (profiles/)")
    out, data = out_dirs(args)
    n = edges(args, full=100, quick=40)
    from dersim.solvers import solve
    from dersim.solvers.bvp import solve_bvp

    rows, records, results = [], {}, {}
    bound = 2e-3 if n >= 100 else 1e-2
    for label, (scene, draw, title) in organs().items():
        r = solve(scene, n, tol=1e-8)
        ref = solve_bvp(scene, tol=1e-8)
        results[label] = r
        render(r, out / f"organ_{label}.png", **draw, title=f"{title}, N = {n}")
        scale = max(abs(ref.root_bending_moment), 1e-12)
        e_m = abs(r.root_bending_moment - ref.root_bending_moment) / scale
        e_d = abs(r.drag - ref.drag) / abs(ref.drag) if ref.drag else 0.0
        e_tip = float(np.linalg.norm(r.tip - ref.tip))
        rows.append((label, n, r.converged, r.stable, r.root_bending_moment, r.drag, r.tip[0], r.tip[1], r.tip[2],
                     r.curvature_nodes, ref.converged, e_m, e_d, e_tip))
        records[label] = dict(result_record(r), title=title, rod=scene.rod.to_dict(),
                              bvp=dict(converged=ref.converged, Mbar=ref.root_bending_moment, D=ref.drag,
                                       tip=[float(v) for v in ref.tip]),
                              errors=dict(Mbar=e_m, D=e_d, tip=e_tip))
        print(f"{label:17s} Mbar = {r.root_bending_moment:7.4f}  D = {r.drag:7.3f}  tip = ({r.tip[0]:.3f}, "
              f"{r.tip[1]:.3f}, {r.tip[2]:.3f})  nodes {fmt_nodes(r.curvature_nodes)}  vs BVP: {e_m:.1e} / {e_d:.1e} "
              f"/ {e_tip:.1e}")
        check(r.converged and r.stable and ref.converged, f"{label}: converged and stable, BVP converged")
        check(max(e_m, e_d, e_tip) < bound, f"{label}: Mbar, D, tip within {bound:g} of the BVP "
                                            f"({e_m:.1e}, {e_d:.1e}, {e_tip:.1e})")
    write_csv(data / "organs.csv", ["label", "n", "converged", "stable", "Mbar", "D", "tip_x", "tip_y", "tip_z",
                                    "nodes_s", "bvp_converged", "err_Mbar", "err_D", "err_tip"], rows)
    write_json(data / "organs.json", {"n": n, "organs": records})

    tap, uni = results["tapered_leaf"], results["uniform_leaf"]
    check(abs(tap.root_bending_moment - uni.root_bending_moment) > 0.05 * uni.root_bending_moment,
          f"the taper changes the leaf's root moment: {tap.root_bending_moment:.3f} against "
          f"{uni.root_bending_moment:.3f} uniform")
    sag, rest = results["curved_stem"], results["curved_stem_rest"]
    check(sag.tip[0] > rest.tip[0] + 0.05, f"the curved stem sags under its weight: tip X {sag.tip[0]:.3f} "
                                           f"(rest {rest.tip[0]:.3f})")
    check(results["eelgrass_strap"].tip[2] > 0.5, f"the buoyant strap stays up: tip Z = "
                                                  f"{results['eelgrass_strap'].tip[2]:.3f}")
    check.finish()


if __name__ == "__main__":
    main()
