"""The command line: a real solve with --json, and one-line errors with exit code 2."""

import csv
import json
import math
import signal
import subprocess
import sys

import pytest

KEYS = ["converged", "status", "reason", "iterations", "residual", "floor", "wall_time_s", "stages", "n", "method",
        "s", "kappa_t", "positions", "root_force", "root_moment", "root_bending_moment", "drag", "tip",
        "curvature_nodes", "max_strain", "stable", "unstable_modes", "lowest_stiffness_eigenvalue", "scene", "versions"]


def run(*args):
    return subprocess.run([sys.executable, "-m", "dersim.cli", *args], capture_output=True, text=True, timeout=600)


def test_python_m_dersim_is_the_command():
    # ``python -m dersim`` runs the same command: its usage, and a bad value's one line and exit 2.
    out = subprocess.run([sys.executable, "-m", "dersim", "solve", "--n", "1"], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 2 and out.stderr.strip().count("\n") == 0
    assert out.stderr.startswith("dersim: error: argument --n: --n must be an integer >= 2")


def test_solve_upright_chiral_ribbon_json():
    # The paper's upright ribbon (Fig. 4d) at N = 100, the default method.
    out = run("solve", "--section", "ribbon", "--lam", "0.0022", "--eta", "0.675", "--twist-deg", "360",
              "--W", "-1.93", "--cauchy", "30", "--n", "100", "--tol", "1e-6", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    for key in KEYS:
        assert key in data
    assert data["converged"] is True and data["residual"] < 1e-6 and data["stable"] is True
    assert data["unstable_modes"] == 0
    assert data["method"] == "dr" and data["n"] == 100
    assert len(data["s"]) == len(data["kappa_t"]) == 100
    assert len(data["positions"]) == 101
    # wall_time_s is the sum of the stages.
    assert data["wall_time_s"] == pytest.approx(sum(s["wall_time_s"] for s in data["stages"]), rel=1e-9)
    assert data["scene"]["rod"]["twist_deg"] == 360.0 and data["versions"]["warp-lang"]
    # The global balance: the weight has no X part, so the root force's X part is the drag.
    assert data["root_force"][0] == pytest.approx(data["drag"], rel=1e-12)
    # The paper's Fig. 4d: curvature nodes of the 360 deg ribbon at s ~ 0 and s ~ 0.4.
    assert len(data["curvature_nodes"]) == 2
    assert data["curvature_nodes"][0] < 0.05 and abs(data["curvature_nodes"][1] - 0.4) < 0.05


def test_case_with_override():
    out = run("solve", "--case", "weightless-rod", "--cauchy", "0", "--tip-force", "1", "0", "0", "--n", "12",
              "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["drag"] == 0.0  # --cauchy 0: no flow, no aero term
    assert data["root_force"] == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)


@pytest.mark.parametrize("args, word", [
    (["--n", "1"], "--n"),
    (["--lam", "-1"], "lam"),
    (["--eta", "0"], "eta"),
    (["--lam", "nan"], "--lam"),
    (["--case", "oak"], "case"),
    (["--section", "square"], "section"),
    (["--cauchy", "-3"], "cauchy"),
    (["--tol", "2"], "tol"),
])
def test_bad_input_is_one_line_and_exit_2(args, word):
    out = run("solve", *args)
    assert out.returncode == 2
    lines = [line for line in out.stderr.splitlines() if line.strip() and "CUDA" not in line]
    assert len(lines) == 1 and word in lines[0], out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize("command", [
    ["solve", "--twist-deg", "1e5", "--n", "100"],
    ["compare", "--twist-deg", "1e5", "--n", "100"],
    ["buckling", "--lam", "0.0022", "--twist-deg", "1e5"],
    ["sweep", "--case", "flexible-ribbon", "--twist-deg", "1e5", "--psi0-deg", "0", "--n", "100", "--out", "never.csv"],
])
def test_under_resolved_twist_is_one_line_and_exit_2(command, tmp_path):
    out = subprocess.run([sys.executable, "-m", "dersim.cli", *command], capture_output=True, text=True, timeout=600,
                         cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip() and "CUDA" not in line]
    assert len(lines) == 1 and "n = 100" in lines[0] and "1000 deg of natural twist per edge" in lines[0]
    assert "n >= 3334" in lines[0]
    assert not (tmp_path / "never.csv").exists()


def test_buckling_command():
    # Greenhill: the untwisted upright rod buckles at |W| = 7.837 (docs/physics.md, "Verification anchors").
    out = run("buckling", "--lam", "0.16", "--eta", "1.25", "--twist-deg", "0", "--n", "60", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["converged"] is True
    assert data["W_cr"] == pytest.approx(7.8373, rel=2e-3)
    assert data["L_r"] == pytest.approx(1.0, abs=1e-12)  # relative to itself untwisted


def test_compare_command():
    out = run("compare", "--case", "weightless-rod", "--n", "40", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    m_rod, m_bvp, diff = data["differences"]["root_bending_moment"]
    # Second order: the N = 40 rod is within ~1e-3 of the continuum (docs/convergence.md).
    assert abs(diff) < 2e-3 * m_bvp
    assert data["bvp"]["seeded_from_rod"] is False  # one equilibrium: the BVP's own ramp reaches it


def test_compare_holds_the_rod_to_the_bvp_equilibrium_it_is_on():
    # An upright untwisted ribbon at W = -12, past its self-weight buckling load (Greenhill's 7.837,
    # `dersim buckling`): the BVP's load ramp from the unloaded rod stays on the straight state (Mbar = 0 by symmetry),
    # the relaxation leaves it for the bent stable one. The BVP solved from the rod's state is the
    # bent equilibrium, and the rod is within its second-order error of it, as on one equilibrium.
    out = run("compare", "--W", "-12", "--cauchy", "0", "--twist-deg", "0", "--n", "40", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["bvp"]["seeded_from_rod"] is True
    assert data["bvp"]["own_ramp"]["converged"] is True and data["bvp"]["own_ramp"]["root_bending_moment"] == 0.0
    m_rod, m_bvp, diff = data["differences"]["root_bending_moment"]
    assert m_bvp > 4.0 and abs(diff) < 2e-3 * m_bvp
    assert data["bvp"]["own_ramp"]["stable"] is False and data["bvp"]["stable"] is True
    text = run("compare", "--W", "-12", "--cauchy", "0", "--twist-deg", "0", "--n", "40")
    assert "the bvp's load ramp from the unloaded rod reached another equilibrium (unstable)" in text.stdout
    # The BVP alone stays on the straight state, and says it is unstable: exit code 3.
    alone = run("solve", "--method", "bvp", "--W", "-12", "--cauchy", "0", "--twist-deg", "0", "--n", "40")
    assert alone.returncode == 3 and "UNSTABLE: the discrete rod at N = 40 has 1 unstable mode there" in alone.stdout, \
        alone.stdout
    # A BVP state the discrete rod cannot give a verdict on (N = 10 does not resolve 1800 deg of
    # twist) says so, with exit code 4 (unresolved), not 0 (stable).
    coarse = run("solve", "--method", "bvp", "--twist-deg", "1800", "--n", "10")
    assert coarse.returncode == 4 and "stability not checked: n = 10" in coarse.stdout, coarse.stdout


def test_explicit_load_options_replace_the_default_loads():
    # Without --case, the default scene's weight and flow apply only when no load option is given:
    # --moment alone makes a weightless rod in still air under that moment (the old CLI added W).
    out = run("solve", "--lam", "1", "--twist-deg", "0", "--moment", "0", "1.2", "0", "--n", "40", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert [load["load"] for load in data["scene"]["loads"]] == ["tip_moment"]
    assert data["root_force"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-14)
    assert data["root_bending_moment"] == pytest.approx(1.2, abs=1e-9)
    # --body-force 0 0 0 with --cauchy 0 and a moment: still exactly the moment.
    out = run("solve", "--body-force", "0", "0", "0", "--cauchy", "0", "--moment", "0", "1.2", "0", "--n", "40",
              "--twist-deg", "0", "--lam", "1", "--json")
    data = json.loads(out.stdout)
    assert [load["load"] for load in data["scene"]["loads"]] == ["tip_moment"]
    # No load option: the default scene's two loads.
    out = run("solve", "--n", "24", "--json")
    data = json.loads(out.stdout)
    assert sorted(load["load"] for load in data["scene"]["loads"]) == ["aero", "body"]
    # With --case, the case's weight stays and --cauchy replaces its flow.
    out = run("solve", "--case", "cattail", "--cauchy", "10", "--n", "48", "--json")
    data = json.loads(out.stdout)
    loads = {load["load"]: load for load in data["scene"]["loads"]}
    assert loads["body"]["force"] == [0.0, 0.0, -6.6] and loads["aero"]["cauchy"] == 10.0


def test_text_output_names_the_scene_and_stability():
    out = run("solve", "--n", "24")
    assert out.returncode == 0, out.stderr
    assert "scene: ribbon, lambda = 0.0022" in out.stdout and "stable" in out.stdout and "stages:" in out.stdout


@pytest.mark.parametrize("method", ["dr", "newton", "bvp"])
def test_accuracy_works_with_every_method(method):
    # The knob on the default scene: every method reaches its estimate, and agrees with the others
    # within the accuracy asked (the discrete rod's true error is about 4e-5 here: docs/benchmarks.md).
    out = run("solve", "--accuracy", "1e-4", "--method", method, "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["converged"] is True and data["error_estimate"] <= 5e-5
    assert data["root_bending_moment"] == pytest.approx(5.78007, rel=1e-4)  # the BVP's, tol 1e-9


def test_lift_sign_option():
    """--lift paper reverses the ribbon's lift. At psi0 = 45 deg the untwisted ribbon (lambda = 0.0022)
    bends only along its normal e_x = (1, 1)/sqrt(2); the load's normal part there is
    (C_D +- C_L)/sqrt(2) = 1.28 (physical) or 0.155 (paper's), 8.3 times less, so the paper's sign
    bends it several times less (docs/physics.md, "Loads")."""
    tips = {}
    for lift in ("physical", "paper"):
        out = run("solve", "--twist-deg", "0", "--psi0-deg", "45", "--cauchy", "2", "--lift", lift, "--n", "30",
                  "--json")
        assert out.returncode == 0, out.stderr
        data = json.loads(out.stdout)
        law = next(load for load in data["scene"]["loads"] if load["load"] == "aero")
        assert law["cl_sin2"] == (0.8 if lift == "physical" else -0.8)
        tips[lift] = math.hypot(data["tip"][0], data["tip"][1])
    assert tips["physical"] > 4.0 * tips["paper"] > 0.0
    bad = run("solve", "--lift", "upside-down")
    assert bad.returncode == 2 and "--lift" in bad.stderr


def test_negative_values_after_an_option():
    """Upright plants have W < 0: a negative value follows its option without "=", in any form
    (argparse alone refuses "-1e-1" as an unknown option); a terminal moment takes plain negatives."""
    out = run("solve", "--W", "-1e-1", "--psi0-deg", "-10", "--moment", "0", "-0.1", "0", "--n", "12", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    loads = {load["load"]: load for load in data["scene"]["loads"]}
    assert loads["body"]["force"] == [0.0, 0.0, -0.1] and loads["tip_moment"]["moment"] == [0.0, -0.1, 0.0]
    assert data["scene"]["psi0_deg"] == -10.0
    # A bad negative value is still one line naming its option.
    bad = run("solve", "--W", "-1e-1x")
    lines = [line for line in bad.stderr.splitlines() if line.strip()]
    assert bad.returncode == 2 and len(lines) == 1 and "--W" in lines[0], bad.stderr


def test_the_reported_version_is_the_package_version():
    """One version: pyproject.toml's, which the installed metadata carries, dersim.__version__ reads
    and the JSON reports. (A mismatch with pyproject means the installed metadata is stale:
    pip install -e . again.)"""
    import re
    from pathlib import Path

    import dersim

    pyproject = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    declared = re.search(r'^version = "([^"]+)"', pyproject, re.M).group(1)
    assert dersim.__version__ == declared
    out = run("solve", "--n", "12", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["versions"]["dersim"] == dersim.__version__


def test_ctrl_c_while_warp_imports_says_one_line():
    # ``import dersim`` does not import Warp (about a second); the command imports it inside its own
    # error handling, so Ctrl-C at that moment gives the one line and exit code 130, no traceback.
    # ``-X importtime`` reports each module as its import ends: the signal goes as soon as a module of
    # Warp's is done, while Warp itself is still importing.
    proc = subprocess.Popen([sys.executable, "-X", "importtime", "-m", "dersim.cli", "solve", "--n", "12"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if "warp._src" in line:
            proc.send_signal(signal.SIGINT)
            break
    stdout, rest = proc.communicate(timeout=120)
    said = [line for line in (seen + rest.splitlines(keepends=True)) if not line.startswith("import time:")]
    assert any("warp._src" in line for line in seen), "".join(seen[-5:])
    assert proc.returncode == 130, "".join(said)
    assert [line.strip() for line in said] == ["dersim: interrupted"]
    assert stdout == ""


def test_a_closed_pipe_ends_the_command_quietly():
    # ``dersim solve | true``: the reader is gone before the result is written. No error line, no
    # traceback, and 141 (128 + SIGPIPE) as a shell reports a command killed by its pipe.
    import os

    read, write = os.pipe()
    os.close(read)
    out = subprocess.run([sys.executable, "-m", "dersim.cli", "solve", "--n", "12"], stdout=write,
                         stderr=subprocess.PIPE, text=True, timeout=600)
    os.close(write)
    assert out.returncode == 141, out.stderr
    assert out.stderr == ""


@pytest.mark.parametrize("args, words", [
    (["solve", "--n", "12", "--tol", "0.5"], ["tol", "(0, 0.01]"]),  # the undeformed rod passed as converged
    (["solve", "--n", "12", "--max-iter", "2147483648"], ["max_iter", "2147483647"]),  # wrapped as int32
    (["solve", "--n", "12", "--method", "bvp", "--tol", "1e-300"], ["tol", ">= 2.2e-14"]),
    (["branch", "--n", "12", "--param", "W", "--to", "-3", "--tol", "1e-300"], ["tol", "[1e-12, 0.01]"]),
    (["solve", "--n", "12", "--vtk", "/proc/x.vtu"], ["--vtk", "cannot write in '/proc'"]),
    (["solve", "--n", "12", "--render", ""], ["--render", "must name a file"]),
    (["solve", "--n", "12", "--render", "x.txt"], ["--render", "must end in .png"]),  # was refused after the solve
    (["solve", "--n", "12", "--render", "x"], ["--render", "must end in .png"]),  # x.png was written, x reported
    (["sweep", "--n", "1000000000000", "--twist-deg", "0", "--psi0-deg", "0", "--out", "/proc/x.csv"],
     ["--out", "cannot write"]),
    (["buckling", "--n", "100000"], ["n = 100000", "needs about", "use n <="]),
    (["branch", "--n", "1000000000000", "--param", "W", "--to", "-3"], ["needs about", "use n <="]),
    (["solve", "--n", "12", "--W", "-1e160"], ["--W", "[-1e+08, 1e+08]"]),
])
def test_bad_requests_get_one_line_and_exit_2(args, words):
    out = run(*args)
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == 2 and len(lines) == 1, out.stderr
    for word in words:
        assert word in lines[0], lines[0]


def test_a_sweep_past_the_finest_n_says_so_per_row(tmp_path):
    # --accuracy 1e-7 asks for more than N = 4096 gives on these rods: each row says it was not
    # reached (converged False), where a refinement to the same N divided by zero.
    out = run("sweep", "--accuracy", "1e-7", "--twist-deg", "0:60:30", "--psi0-deg", "0:90:45", "--out",
              str(tmp_path / "a.csv"))
    assert out.returncode == 0 and "Traceback" not in out.stderr, out.stderr
    rows = list(csv.DictReader(open(tmp_path / "a.csv")))
    assert len(rows) == 9
    for r in rows:
        if r["converged"] == "False":
            assert "not reached by n_max = 4096" in r["reason"]


def test_vector_options_take_negative_numbers_with_exponents_and_large_angles_reduce_exactly():
    # argparse took "-1e-1" for an option ("expected 3 arguments"). An incidence of 1e20 deg is
    # 280 deg exactly (fmod); radians(1e20) lost every digit of it.
    a = json.loads(run("solve", "--n", "12", "--moment", "-1e-1", "0", "0", "--json").stdout)
    b = json.loads(run("solve", "--n", "12", "--moment", "-0.1", "0", "0", "--json").stdout)
    assert a["root_bending_moment"] == b["root_bending_moment"]
    far = json.loads(run("solve", "--n", "12", "--psi0-deg", "1e20", "--json").stdout)
    near = json.loads(run("solve", "--n", "12", "--psi0-deg", "280", "--json").stdout)
    assert far["root_bending_moment"] == near["root_bending_moment"] and far["tip"] == near["tip"]


def test_a_profile_row_with_a_cell_too_many_is_refused(tmp_path):
    bad = tmp_path / "extra.csv"
    bad.write_text("s,ei_y\n0,1,3\n1,1\n")
    out = run("solve", "--n", "12", "--profile", str(bad))
    assert out.returncode == 2 and "line 2: 3 cells for 2 columns" in out.stderr, out.stderr


def test_more_workers_than_cores_is_said(tmp_path):
    # Allowed (the machine may be shared or oversubscribed on purpose), but said: 1000 workers on
    # two cores only slowed the sweep down. Said of the pool the sweep starts, which has no more
    # workers than chunks: with one chunk a line and cores + 1 lines, cores + 1 workers; with two
    # lines, none of it is said.
    from dersim.sweep import usable_cores

    cores = usable_cores()
    twists = ",".join(str(30 * k) for k in range(cores + 1))
    args = ["sweep", "--case", "weightless-rod", "--psi0-deg", "0", "--n", "16", "--chunk-lines", "1",
            "--workers", str(cores + 1)]
    out = run(*args, "--twist-deg", twists, "--out", str(tmp_path / "w.csv"))
    assert out.returncode == 0, out.stderr
    said = [line for line in out.stderr.splitlines() if line.startswith("dersim:")]
    assert said == [f"dersim: note: --workers {cores + 1}: {cores + 1} workers are more than the {cores} cores this "
                    "process may use; they share them, and each chunk takes longer"], out.stderr
    assert len(list(csv.DictReader(open(tmp_path / "w.csv")))) == cores + 1
    out = run(*args, "--twist-deg", "0,90", "--out", str(tmp_path / "two.csv"))
    assert out.returncode == 0 and "note" not in out.stderr, out.stderr


@pytest.mark.parametrize("args", [["solve", "--twist-deg", "1e12"], ["solve", "--twist-deg", "1e12", "--accuracy", "1e-3"],
                                  ["sweep", "--twist-deg", "0,1e12", "--psi0-deg", "0", "--accuracy", "1e-3"]])
def test_a_twist_no_rod_here_resolves_is_refused_as_such(tmp_path, args):
    # It asked for n >= 33333333334 (a solve) or for 1.7e5 GiB (the accuracy knob's first N).
    if args[0] == "sweep":
        args = args + ["--out", str(tmp_path / "t.csv")]
    out = run(*args)
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == 2 and len(lines) == 1, out.stderr
    assert "1e+12 deg of natural twist over the rod needs n >= 3.333e+10 edges" in lines[0]
    assert "more than one rod can have in this machine's memory" in lines[0] and "lower the natural twist" in lines[0]


def test_a_bvp_whose_ramp_fails_is_solved_from_the_rod(monkeypatch, capsys):
    """``solve --method bvp`` where the load ramp from the unloaded rod does not converge (here made
    to fail at once: a mesh of at most 10 nodes) is solved again from the discrete rod's equilibrium,
    as ``compare`` does, and says so. Where the ramp does converge, the two are one equilibrium: the
    seeded solve agrees with it to the collocation's tolerance."""
    import dersim.solvers.bvp as bvp
    from dersim.cli import main

    args = ["solve", "--method", "bvp", "--n", "40", "--tol", "1e-8", "--json"]
    assert main(args) == 0
    ramp = json.loads(capsys.readouterr().out)
    real = bvp.solve_bvp
    calls = []

    def first_ramp_fails(scene, **kw):
        calls.append(kw.get("initial") is None)
        return real(scene, **kw) if kw.get("initial") is not None else real(scene, **{**kw, "max_nodes": 10})

    monkeypatch.setattr(bvp, "solve_bvp", first_ramp_fails)
    assert main(args) == 0
    seeded = json.loads(capsys.readouterr().out)
    assert calls == [True, False]
    assert seeded["converged"] and seeded["stable"] is True
    assert "solved from the discrete rod's equilibrium (dr, n = 40): the load ramp from the unloaded rod did not " \
           "converge (solve_bvp status 1" in seeded["reason"]
    assert [s["stage"] for s in seeded["stages"]][:2] == ["bvp ramp (did not converge)", "dr seed"]
    assert seeded["root_bending_moment"] == pytest.approx(ramp["root_bending_moment"], rel=1e-6)
    assert seeded["tip"] == pytest.approx(ramp["tip"], abs=1e-6)
    # Where the rod cannot be solved at --n either, the ramp's failure is what is reported.
    calls.clear()
    assert main(["solve", "--method", "bvp", "--n", "10", "--twist-deg", "1800"]) == 1
    out = capsys.readouterr().out
    assert calls == [True] and "NOT converged" in out
    assert "not solved again from the discrete rod's equilibrium: n = 10 gives" in out
