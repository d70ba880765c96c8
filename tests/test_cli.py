"""The command line: a real solve with --json, and one-line errors with exit code 2."""

import json
import subprocess
import sys

import pytest

KEYS = ["converged", "reason", "iterations", "residual", "wall_time_s", "n", "method", "s", "kappa_t",
        "positions", "root_force", "root_moment", "root_bending_moment", "drag", "tip", "curvature_nodes",
        "max_strain"]


def run(*args):
    return subprocess.run([sys.executable, "-m", "dersim.cli", *args], capture_output=True, text=True, timeout=600)


def test_solve_upright_chiral_ribbon_json():
    # The scene at N = 20 (the relaxation of N = 100 takes minutes; docs/benchmarks.md).
    out = run("solve", "--section", "ribbon", "--lam", "0.0022", "--eta", "0.675", "--twist-deg", "360",
              "--W", "-1.93", "--cauchy", "30", "--n", "20", "--tol", "1e-6", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    for key in KEYS:
        assert key in data
    assert data["converged"] is True and data["residual"] < 1e-6
    assert data["method"] == "dr" and data["n"] == 20
    assert len(data["s"]) == len(data["kappa_t"]) == 20
    assert len(data["positions"]) == 21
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


def test_buckling_command():
    # Greenhill: the untwisted upright rod buckles at |W| = 7.837 (physics.md section 9).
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
