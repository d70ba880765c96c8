"""Hanging plants in a cross-flow: the paper's wind-tunnel set-up (Section 2.1, Fig. 3).

The specimens of Table 1 hang from the force balance at the top of the test section: clamped at
the origin, rest tangent e_Z, their weight W e_Z with W > 0 pulling along the rod away from the
clamp (docs/physics.md, "Loads": in dersim's convention a hanging plant points "down" along +Z).
The flow is along +X. Two specimens, each with the Cauchy number the paper uses for its kind:

* S5, the 360 deg chiral ABS ribbon (W = 2.04 from its 13 g), loaded up to C_Y = 20;
* C5, the 360 deg reinforced foam rod (W = 4.57 from its 20 g), loaded up to C_Y = 10.

Each is loaded step by step in C_Y (each step warm-started from the previous one, like the
paper's continuation in the Cauchy number), written as a ParaView series, and the last state is
compared with the same specimen without weight.

Run:   python scenes/hanging_plant.py [--quick] [--out DIR] [--n N]
       Pictures go to DIR and data to DATA: DIR/data with --out DIR, else renders/ and out/scenes/.
Time:  1.9 s with --quick (N = 32, 3 load steps), 2.4 s in full (N = 64, 9 steps), measured on
       a 2-core CPU.
Writes DIR/hanging_<S5|C5>.png (drawn with the weight pointing down the picture), and in DATA:
hanging_plant.csv (D, rigid drag, tip along the load path), hanging_plant.json,
hanging_<S5|C5>.pvd with its hanging_<S5|C5>/step_*.vtu pieces (time = C_Y).
Check: the tip stays on the weight's side (tip Z > 0.5) and moves downstream; the drag stays below
the rigid drag C_Y int C_D(psi0 + tau0 s) ds and its share of it falls as C_Y grows; the weight's
tension makes the plant deflect less than it would without weight.
"""

from __future__ import annotations

import numpy as np

from _common import (Checks, edges, fmt_nodes, out_dirs, parse_args, render, result_record,
                     rigid_drag, shared_camera, write_csv, write_json)

SPECIMENS = (("S5", 20.0), ("C5", 10.0))


def scene(spec, cauchy, W):
    from dersim import AeroLaw, LoadAero, LoadBody, Scene

    loads = []
    if W:
        loads.append(LoadBody.weight(W))
    if cauchy:
        loads.append(LoadAero(cauchy, AeroLaw.for_section(spec.section)))
    return Scene(spec.rod(), 0.0, tuple(loads))


def main(argv=None):
    args = parse_args(__doc__, argv)
    check = Checks("hanging plants in a cross-flow")
    out, data = out_dirs(args)
    n = edges(args, full=64, quick=32)
    steps = 3 if args.quick else 9
    from tqdm import tqdm

    from dersim import AeroLaw, get_case
    from dersim.export import write_pvd
    from dersim.solvers import solve_batch

    rows, records = [], {}
    bar = tqdm(total=len(SPECIMENS) * (steps + 1), desc="hanging plants", unit="eq")
    for name, cy_max in SPECIMENS:
        spec = get_case(name)
        law = AeroLaw.for_section(spec.section)
        path, prev = [], None
        cys = np.linspace(0.0, cy_max, steps)
        for cy in cys:
            r = solve_batch([scene(spec, cy, spec.W)], n,
                            initial=None if prev is None else [prev])[0]
            path.append(r)
            prev = r
            bar.update()
        dry = solve_batch([scene(spec, cy_max, 0.0)], n)[0]
        bar.update()
        check.converged(path + [dry], [f"{name} C_Y={cy:g}" for cy in cys] + [f"{name} weightless"])

        write_pvd(path, data / f"hanging_{name}.pvd", times=cys)
        render(path[-1], out / f"hanging_{name}.png", section=spec.section.value,
               camera=shared_camera(path, upside_down=True), width=spec.width / spec.length,
               radius=0.5 * spec.width / spec.length,
               title=f"{name} hanging (W = +{spec.W:.2f} along e_Z), tau0 = {spec.twist_deg:g} deg, "
                     f"C_Y = {cy_max:g}")
        share = []
        for cy, r in zip(cys, path):
            d_rigid = rigid_drag(law, cy, spec.twist_deg, 0.0)
            share.append(r.drag / d_rigid if cy > 0 else np.nan)
            rows.append((name, spec.twist_deg, spec.W, cy, r.converged, r.root_bending_moment, r.drag,
                         d_rigid, r.tip[0], r.tip[1], r.tip[2], len(r.curvature_nodes)))
        last = path[-1]
        d_rigid = rigid_drag(law, cy_max, spec.twist_deg, 0.0)
        records[name] = {"W": spec.W, "C_Y": cy_max, "tau0_deg": spec.twist_deg,
                         "final": result_record(last), "weightless": result_record(dry),
                         "D_rigid": d_rigid, "drag_share": share}
        print(f"{name}: C_Y = {cy_max:g}, W = {spec.W:.3f}: D = {last.drag:.3f} (rigid {d_rigid:.3f}), "
              f"tip = ({last.tip[0]:.3f}, {last.tip[1]:.3f}, {last.tip[2]:.3f}), "
              f"nodes {fmt_nodes(last.curvature_nodes)}; without weight tip X = {dry.tip[0]:.3f}")

        check(last.tip[2] > 0.5 and last.tip[0] > 0.0,
              f"{name} hangs along its weight and is pushed downstream: tip Z = {last.tip[2]:.3f} > 0.5, "
              f"tip X = {last.tip[0]:.3f} > 0")
        check(last.drag < d_rigid,
              f"{name} drag below the rigid drag: D = {last.drag:.3f} < {d_rigid:.3f}")
        s = np.array(share[1:])
        check(np.all(np.diff(s) < 0),
              f"{name} reconfigures: D / D_rigid falls with C_Y ({', '.join(f'{v:.3f}' for v in s)})")
        check(last.tip[0] < dry.tip[0],
              f"{name} weight (tension) stiffens it: tip X {last.tip[0]:.3f} < {dry.tip[0]:.3f} without weight")
    bar.close()
    write_csv(data / "hanging_plant.csv",
              ["specimen", "tau0_deg", "W", "C_Y", "converged", "Mbar", "D", "D_rigid", "tip_x", "tip_y",
               "tip_z", "node_count"], rows)
    write_json(data / "hanging_plant.json", {"n": n, "specimens": records})
    check.finish()


if __name__ == "__main__":
    main()
