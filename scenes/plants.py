"""Three plants of the paper's Table 2 in flow at C_Y = 30 (the cases behind Fig. 5).

* Eelgrass (Zostera) blade, buoyant in a current (W = +20), untwisted and at tau0 = 360 deg.
* Cattail (Typha) leaf, upright (W = -6.6), at tau0 = 380 deg, the mean twist the paper measured
  on collected leaves (380 +- 110 deg).
* Daffodil stem, upright (W = -0.92), circular drag law, twist-to-bend ratio eta = 13.3: at
  psi0 = 0 and at psi0 = 45 deg, where its torsional softness lets it turn its easy bending axis
  into the flow (the paper: "the daffodil stem easily reorients to its less rigid direction").

All clamped upright at the origin with the flow along +X; psi0 = 0 unless stated.

Run:   python scenes/plants.py [--quick] [--out DIR] [--n N]
       Pictures go to DIR and data to DATA: DIR/data with --out DIR, else renders/ and out/scenes/.
Time:  2.3 s with --quick (N = 32), 2.4 s in full (N = 100), measured on a 2-core CPU.
Writes DIR/plant_<name>.png, and in DATA: plants.csv (Mbar, D, rigid drag, tip, nodes, tip
incidence), plants.json, plant_<name>.vtu.
Check: everything converged; each plant reconfigures (D below the rigid, undeformed drag); the
buoyant blade stays up (tip Z > 0.5) and deforms less with twist; the 380 deg cattail leaf has
curvature nodes besides the root; the daffodil turns its easy axis toward the flow (|psi| at the
tip well below psi0 = 45 deg).
"""

from __future__ import annotations

import math

import numpy as np

from _common import (Checks, edges, fmt_nodes, out_dirs, parse_args, render, result_record,
                     rigid_drag, solve_all, write_csv, write_json)

# (label, Table 2 case, tau0 [deg], psi0 [deg])
PLANTS = (
    ("eelgrass_tau0", "eelgrass", 0.0, 0.0),
    ("eelgrass_tau360", "eelgrass", 360.0, 0.0),
    ("cattail_tau380", "cattail", 380.0, 0.0),
    ("daffodil_psi0", "daffodil", 0.0, 0.0),
    ("daffodil_psi45", "daffodil", 0.0, 45.0),
)


def scene(case_name, tw, psi0):
    from dersim import AeroLaw, LoadAero, LoadBody, Scene, get_case

    case = get_case(case_name)
    loads = (LoadBody.weight(case.W), LoadAero(case.cauchy, AeroLaw.for_section(case.section)))
    return Scene(case.rod(twist_deg=tw), psi0, loads)


def draw_size(case) -> dict:
    """Section for the picture, in rod lengths, from the case's SI width (a strip at least 0.002
    thick so that it stays visible)."""
    rel_w = case.width / case.length
    if case.section.value == "circular":
        return {"section": "circular", "radius": 0.5 * rel_w}
    return {"section": "ribbon", "width": rel_w, "thickness": max(0.002, 0.05 * rel_w)}


def main(argv=None):
    args = parse_args(__doc__, argv)
    check = Checks("plants in flow (Table 2 cases)")
    out, data = out_dirs(args)
    n = edges(args, full=100, quick=32)
    from dersim import AeroLaw, get_case
    from dersim.export import write_vtk

    scenes = [scene(c, tw, p) for _, c, tw, p in PLANTS]
    results = solve_all(scenes, n, desc="plants")
    check.converged(results, [lab for lab, *_ in PLANTS])

    rows, records = [], {}
    for (label, cname, tw, psi0), sc, r in zip(PLANTS, scenes, results):
        case = get_case(cname)
        render(r, out / f"plant_{label}.png", **draw_size(case),
               title=f"{case.description}: tau0 = {tw:g} deg, psi0 = {psi0:g} deg, "
                     f"W = {case.W:g}, C_Y = {case.cauchy:g}")
        write_vtk(r, data / f"plant_{label}.vtu")
        d_rigid = rigid_drag(AeroLaw.for_section(case.section), case.cauchy, tw, psi0)
        psi_tip = math.degrees(float(np.unwrap(r.psi)[-1]))
        rows.append((label, cname, tw, psi0, case.W, case.cauchy, r.converged, r.root_bending_moment,
                     r.drag, d_rigid, r.tip[0], r.tip[1], r.tip[2], psi_tip, len(r.curvature_nodes),
                     r.curvature_nodes))
        records[label] = dict(result_record(r), case=cname, tau0_deg=tw, psi0_deg=psi0,
                              D_rigid=d_rigid, psi_tip_deg=psi_tip)
        print(f"{label:16s} Mbar = {r.root_bending_moment:6.3f}  D = {r.drag:6.3f} (rigid {d_rigid:6.3f})  "
              f"tip = ({r.tip[0]:.3f}, {r.tip[1]:.3f}, {r.tip[2]:.3f})  psi(tip) = {psi_tip:6.1f} deg  "
              f"nodes {fmt_nodes(r.curvature_nodes)}")
    write_csv(data / "plants.csv",
              ["label", "case", "tau0_deg", "psi0_deg", "W", "C_Y", "converged", "Mbar", "D", "D_rigid",
               "tip_x", "tip_y", "tip_z", "psi_tip_deg", "node_count", "nodes_s"], rows)
    write_json(data / "plants.json", {"n": n, "plants": records})

    by = dict(zip([p[0] for p in PLANTS], results))
    reconf = [lab for lab, row in zip(by, rows) if not row[8] < row[9]]
    check(not reconf, "every plant reconfigures: D < rigid drag C_Y int C_D ds"
          + (f" (not: {reconf})" if reconf else ""))
    eel0, eel360 = by["eelgrass_tau0"], by["eelgrass_tau360"]
    check(min(eel0.tip[2], eel360.tip[2]) > 0.5,
          f"the buoyant eelgrass stays up: tip Z = {eel0.tip[2]:.3f}, {eel360.tip[2]:.3f} > 0.5")
    check(eel360.tip[0] < eel0.tip[0],
          f"the twisted blade deforms less: tip X {eel360.tip[0]:.3f} < {eel0.tip[0]:.3f}")
    cat = by["cattail_tau380"].curvature_nodes
    check(len(cat) >= 2 and cat[0] < 0.05,
          f"the 380 deg cattail leaf has nodes besides the root: {fmt_nodes(cat)}")
    psi_tip = records["daffodil_psi45"]["psi_tip_deg"]
    check(abs(psi_tip) < 25.0,
          f"the daffodil (eta = 13.3) turns its easy axis to the flow: psi(tip) = {psi_tip:.1f} deg from psi0 = 45")
    check.finish()


if __name__ == "__main__":
    main()
