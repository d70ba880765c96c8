"""Every scene script in its quick mode: it runs, its check passes, and its files say what it shows.

Each scene runs once (``python scenes/NAME.py --quick --out TMP``, in a subprocess, as a user would
run it) and the tests then read its CSV/JSON numbers, its pictures and its VTK files. The ten
quick runs take about 50 s together on a 2-core machine. matplotlib is optional: the tests of
the plots skip without it, and one test checks that a scene then says why it skipped them.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
SCENES = REPO / "scenes"
RENDER_SIZE = (1024, 768)  # the scenes' window_size


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """``run(name)`` runs a scene once per module and returns (completed process, output folder)."""
    cache = {}

    def run(name):
        if name not in cache:
            out = tmp_path_factory.mktemp(name)
            env = dict(os.environ, DERSIM_WARP_VERBOSE="0")
            proc = subprocess.run([sys.executable, str(SCENES / f"{name}.py"), "--quick", "--out", str(out)],
                                  cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
            cache[name] = (proc, out)
        proc, out = cache[name]
        assert proc.returncode == 0, f"{name} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr[-3000:]}"
        assert "== check:" in proc.stdout and "[FAIL]" not in proc.stdout, proc.stdout
        return proc, out

    return run


def rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def floats(cell):
    return [float(v) for v in cell.split()] if cell.strip() else []


def assert_picture(path, size=None):
    """A PNG of the given size (or at least 300 x 200) that is not one flat colour."""
    from PIL import Image

    assert path.is_file(), path
    assert path.stat().st_size < 400_000, f"{path.name} is {path.stat().st_size} bytes"
    with Image.open(path) as im:
        if size is not None:
            assert im.size == size, (path.name, im.size)
        else:
            assert im.size[0] >= 300 and im.size[1] >= 200, (path.name, im.size)
        px = np.asarray(im.convert("RGB"), dtype=float)
    # Mostly white background, but a real picture has thousands of non-white pixels and contrast.
    ink = np.count_nonzero(px.min(axis=2) < 200)
    assert ink > 2000 and px.std() > 10.0, f"{path.name} looks blank ({ink} dark pixels, std {px.std():.1f})"


def assert_vtk(path, arrays=("k_t", "kx", "ky", "twist", "psi", "s")):
    meshio = pytest.importorskip("meshio")
    mesh = meshio.read(path)
    assert mesh.points.shape[1] == 3 and mesh.points.shape[0] >= 10
    assert np.all(np.isfinite(mesh.points))
    for name in arrays:
        assert name in mesh.point_data, (path.name, sorted(mesh.point_data))
        values = np.asarray(mesh.point_data[name])
        assert values.shape[0] == mesh.points.shape[0] and np.all(np.isfinite(values))
    # The clamp is at the origin.
    assert np.allclose(mesh.points[0], 0.0, atol=1e-9)


# ---------------------------------------------------------------------------------------------


def test_upright_ribbon(outputs):
    _, out = outputs("upright_ribbon")
    data = json.loads((out / "data" / "upright_ribbon.json").read_text())["cases"]
    flat, chiral = data["0"], data["360"]
    assert flat["converged"] and chiral["converged"]
    assert len(flat["nodes"]) == 1 and flat["nodes"][0] < 0.05
    assert len(chiral["nodes"]) == 2 and abs(chiral["nodes"][1] - 0.4) < 0.08
    assert chiral["tip"][0] < flat["tip"][0]
    kt = rows(out / "data" / "upright_ribbon_kt.csv")
    assert {r["tau0_deg"] for r in kt} == {"0", "360"}
    assert_picture(out / "fig4c_upright_ribbon_tau0.png", RENDER_SIZE)
    assert_picture(out / "fig4d_upright_ribbon_tau360.png", RENDER_SIZE)
    for tw in (0, 360):
        assert_vtk(out / "data" / f"upright_ribbon_tau{tw}.vtu")


def test_terminal_moment(outputs):
    _, out = outputs("terminal_moment")
    data = json.loads((out / "data" / "terminal_moment.json").read_text())
    assert data["arc_kt_error"] < 1e-3
    arc, chiral = data["cases"]["0"], data["cases"]["360"]
    assert arc["nodes"] == []
    assert len(chiral["nodes"]) == 3
    assert np.allclose(chiral["nodes"], [0.0, 0.5, 1.0], atol=0.06)
    kt = [float(r["k_t"]) for r in rows(out / "data" / "terminal_moment_kt.csv") if r["tau0_deg"] == "0"]
    assert np.allclose(kt, 1.2, atol=1e-3)
    assert_picture(out / "fig4a_terminal_moment_tau0.png", RENDER_SIZE)
    assert_picture(out / "fig4b_terminal_moment_tau360.png", RENDER_SIZE)
    assert_vtk(out / "data" / "terminal_moment_tau360.vtu")


def test_plants(outputs):
    _, out = outputs("plants")
    table = rows(out / "data" / "plants.csv")
    assert len(table) == 5
    for r in table:
        assert r["converged"] == "1"
        assert 0.0 < float(r["D"]) < float(r["D_rigid"])
        assert float(r["Mbar"]) > 0.0
        assert_picture(out / f"plant_{r['label']}.png", RENDER_SIZE)
        assert_vtk(out / "data" / f"plant_{r['label']}.vtu")
    by = {r["label"]: r for r in table}
    assert float(by["eelgrass_tau0"]["tip_z"]) > 0.5  # buoyant: stays up
    assert abs(float(by["daffodil_psi45"]["psi_tip_deg"])) < 25.0  # turns its easy axis to the flow
    assert int(by["cattail_tau380"]["node_count"]) >= 2


def test_hanging_plant(outputs):
    _, out = outputs("hanging_plant")
    table = rows(out / "data" / "hanging_plant.csv")
    for spec in ("S5", "C5"):
        path = [r for r in table if r["specimen"] == spec]
        assert len(path) == 3 and all(r["converged"] == "1" for r in path)
        last = path[-1]
        assert float(last["tip_z"]) > 0.5 and float(last["tip_x"]) > 0.0
        assert float(last["D"]) < float(last["D_rigid"])
        assert_picture(out / f"hanging_{spec}.png", RENDER_SIZE)
        pvd = out / "data" / f"hanging_{spec}.pvd"
        pieces = sorted((out / "data" / f"hanging_{spec}").glob("step_*.vtu"))
        assert pvd.is_file() and len(pieces) == 3
        assert 'file="hanging_' in pvd.read_text()
        for piece in pieces:
            assert_vtk(piece)


def test_cantilever_fig2a(outputs):
    _, out = outputs("cantilever_fig2a")
    table = rows(out / "data" / "cantilever_fig2a.csv")
    assert len(table) == 9 and all(r["converged"] == "1" for r in table)
    c1 = {float(r["psi0_deg"]): float(r["deflection"]) for r in table if r["specimen"] == "C1"}
    assert c1[0.0] > c1[45.0] > c1[90.0]
    summary = json.loads((out / "data" / "cantilever_fig2a.json").read_text())["specimens"]
    assert summary["C1"]["spread"] > summary["C3"]["spread"] > summary["C5"]["spread"]


def test_curvature_maps(outputs):
    _, out = outputs("curvature_maps")
    counts = {(r["map"], float(r["tau0_deg"])): int(r["node_count"])
              for r in rows(out / "data" / "curvature_nodes.csv")}
    assert counts == {("moment", 0.0): 0, ("moment", 360.0): 3, ("moment", 720.0): 5,
                      ("wind", 0.0): 1, ("wind", 360.0): 2, ("wind", 720.0): 4}
    nodes = {(r["map"], float(r["tau0_deg"])): floats(r["nodes_s"])
             for r in rows(out / "data" / "curvature_nodes.csv")}
    assert np.allclose(nodes[("wind", 720.0)], [0.0, 0.25, 0.5, 0.75], atol=0.08)
    kmap = rows(out / "data" / "curvature_maps.csv")
    assert {r["map"] for r in kmap} == {"moment", "wind"}
    assert all(float(r["k_t"]) >= 0.0 for r in kmap)


def test_root_moment_fig5(outputs):
    _, out = outputs("root_moment_fig5")
    table = rows(out / "data" / "fig5_mbar_max.csv")
    assert len(table) == 5 * 3 and all(r["unconverged"] == "0" for r in table)
    m = {(r["case"], float(r["tau0_deg"])): float(r["Mbar_max"]) for r in table}
    assert m[("weightless-rod", 0.0)] > m[("weightless-rod", 360.0)]
    assert m[("flexible-ribbon", 150.0)] > m[("flexible-ribbon", 0.0)]
    points = rows(out / "data" / "fig5_root_moment.csv")
    assert len(points) == 5 * 3 * 4
    # The untwisted weightless rod with its stiff axis facing the flow (psi0 = 90) has an unstable
    # planar state (Mbar 10.59) and a stable one buckled sideways (8.60): the scene must use the
    # buckled one, whichever way it got there (the solver's own check or the scene's push).
    rod90 = [r for r in points if r["case"] == "weightless-rod" and r["tau0_deg"] == "0" and r["psi0_deg"] == "90"]
    assert rod90[0]["probe"] in ("stable",) or rod90[0]["probe"].startswith("relaxed (unstable")
    assert float(rod90[0]["Mbar"]) < 9.5 and abs(float(rod90[0]["tip_y"])) > 0.05


def test_drag_fig3(outputs):
    _, out = outputs("drag_fig3")
    ext = rows(out / "data" / "fig3_drag_extremes.csv")
    for fam in ("circular", "ribbon", "ribbon, paper's lift"):
        spread = {float(r["tau0_deg"]): float(r["spread"]) for r in ext if r["family"] == fam}
        assert spread[720.0] < spread[0.0]
    points = rows(out / "data" / "fig3_drag.csv")
    d0 = [r for r in points if r["tau0_deg"] == "0" and r["psi0_deg"] == "0"]
    assert len(d0) == 3 and all(abs(float(r["D_r"]) - 1.0) < 1e-12 for r in d0)
    # The lift's sign decides the untwisted ribbon's ranking (docs/physics.md, "Loads"): with the
    # physical sign the ribbon at 45 deg bends and twists away (less drag than at 0); with the
    # paper's it is held against the flow (more), the paper's Fig. 3 statement.
    untwisted = {(r["family"], r["psi0_deg"]): float(r["D"]) for r in points if r["tau0_deg"] == "0"}
    assert untwisted[("ribbon", "45")] < untwisted[("ribbon", "0")]
    assert untwisted[("ribbon, paper's lift", "45")] > 1.3 * untwisted[("ribbon, paper's lift", "0")]


def test_organs(outputs):
    """Profiled organs (profiles/*.csv): the discrete rod at N = 40 agrees with the BVP to 1e-2 (second
    order: a few 1e-3 at N = 40, measured 2e-4 at N = 100), and each render exists."""
    _, out = outputs("organs")
    got = {r["label"]: r for r in rows(out / "data" / "organs.csv")}
    assert set(got) == {"tapered_leaf", "uniform_leaf", "curved_stem", "curved_stem_rest", "eelgrass_strap"}
    for label, r in got.items():
        assert r["converged"] == r["stable"] == r["bvp_converged"] == "1"
        assert max(float(r["err_Mbar"]), float(r["err_D"]), float(r["err_tip"])) < 1e-2, label
        assert_picture(out / f"organ_{label}.png", RENDER_SIZE)
    # Unloaded, the curved stem rests in its natural shape: no root moment.
    assert abs(float(got["curved_stem_rest"]["Mbar"])) < 1e-6


def test_sweep_figures(outputs):
    """dersim sweep and dersim plot as the README runs them: every file and picture is there."""
    proc, out = outputs("sweep_figures")
    assert "$ dersim sweep --case flexible-ribbon" in proc.stdout and "$ dersim plot" in proc.stdout
    fig5 = rows(out / "data" / "fig5-flexible-ribbon.csv")
    assert len(fig5) == 9 * 5 and {r["case"] for r in fig5} == {"flexible-ribbon"}
    for name in ("sweep_fig3a_rods.png", "sweep_fig3b_ribbons.png", "sweep_heatmap_flexible_ribbon.png"):
        assert (out / name).is_file()


def test_branches_fig2b(outputs):
    """Continuation in W: the branch points are the eigenproblem's critical weights, the bent
    branches switched onto are stable, the locus of the branch point in (W, tau0) is Fig. 2b."""
    _, out = outputs("branches_fig2b")
    events = rows(out / "data" / "branches_fig2b_events.csv")
    bps = [r for r in events if r["type"] == "branch_point"]
    assert {r["rod"] for r in bps} == {"lam0.0022_tau0", "lam0.0022_tau360", "isotropic_tau0"}
    for r in bps:
        assert abs(float(r["rel_diff"])) < 1e-8, r
        assert int(r["multiplicity"]) == (2 if r["rod"].startswith("isotropic") else 1)
    points = rows(out / "data" / "branches_fig2b.csv")
    bent = [r for r in points if r["branch_kind"] == "bent" and r["index"] != "0"]
    assert bent and all(r["stable"] == "1" and r["unstable_modes"] == "0" for r in bent)
    assert max(float(r["tip_lateral"]) for r in bent) > 0.5
    straight = [r for r in points if r["branch_kind"] == "straight"]
    assert max(float(r["tip_lateral"]) for r in straight) < 1e-9
    summary = json.loads((out / "data" / "branches_fig2b.json").read_text())
    assert "double branch point" in summary["double_locus_refused"]
    assert all(abs(c["rel_diff"]) < 1e-8 for c in summary["locus_vs_critical_weight"])
    locus = rows(out / "data" / "branches_fig2b_locus.csv")
    lr = [float(r["L_r"]) for r in locus]
    assert lr[0] == pytest.approx(1.0) and lr[-1] > 1.1 and float(locus[-1]["tau0_deg"]) == pytest.approx(360.0)
    if importlib.util.find_spec("matplotlib"):
        assert_picture(out / "branches_fig2b_locus.png")


def test_fig5_branches(outputs):
    """Continuation in psi0 from both ends: the cattail at tau0 = 120 deg has two stable branches
    between two folds, both states exist at psi0 = 45 deg, and the folds' locus lands on the folds."""
    _, out = outputs("fig5_branches")
    segs = rows(out / "data" / "fig5_branches.csv")
    by_tau = {}
    for r in segs:
        by_tau.setdefault(float(r["tau0_deg"]), []).append(r)
    assert len(by_tau[120.0]) == 2 and len(by_tau[360.0]) == 1
    hi, lo = sorted(by_tau[120.0], key=lambda r: int(r["rank"]))
    assert float(hi["Mbar_max"]) > float(lo["Mbar_max"])
    assert hi["lo_end"] == "fold" and lo["hi_end"] == "fold"  # the two stable branches end at folds
    folds = [float(r["psi0_deg"]) for r in rows(out / "data" / "fig5_folds.csv") if r["tau0_deg"] == "120"]
    assert len(folds) == 2 and min(folds) < 45.0 < max(folds)
    summary = json.loads((out / "data" / "fig5_branches.json").read_text())
    two = summary["two_states"]
    assert len(two) == 2 and all(s["stable"] and abs(s["Mbar_branch"] - s["Mbar_solve"]) < 1e-6 for s in two)
    assert abs(two[0]["Mbar_branch"] - two[1]["Mbar_branch"]) > 1.0
    assert summary["landings"] and all(abs(l["locus_psi0"] - l["fold_psi0"]) < 1e-5 for l in summary["landings"])
    if importlib.util.find_spec("matplotlib"):
        assert_picture(out / "fig5_branches.png")


# --- the optional plots ----------------------------------------------------------------------

PLOTS = {"cantilever_fig2a": "fig2a_cantilever.png", "curvature_maps": "fig4ef_curvature_maps.png",
         "root_moment_fig5": "fig5_root_moment.png", "drag_fig3": "fig3_drag.png",
         "sweep_figures": "sweep_fig5.png", "branches_fig2b": "branches_fig2b.png",
         "fig5_branches": "fig5_folds.png"}


@pytest.mark.parametrize("scene", sorted(PLOTS))
def test_plot(outputs, scene):
    pytest.importorskip("matplotlib")
    _, out = outputs(scene)
    assert_picture(out / PLOTS[scene])


def test_plots_skip_without_matplotlib(monkeypatch, capsys):
    """Without matplotlib a scene says why it skips its plot instead of failing."""
    sys.path.insert(0, str(SCENES))
    try:
        import _common
    finally:
        sys.path.remove(str(SCENES))
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # makes ``import matplotlib`` raise ImportError

    class Args:
        no_plot = False

    assert _common.pyplot(Args(), "a plot") is None
    said = capsys.readouterr().out
    assert "matplotlib cannot be imported" in said and "[plot]" in said
