"""Sweeps: rows for every point, durable appends, and resuming after a kill."""

import csv
import os
import signal
import subprocess
import sys
import time

import pytest

from dersim.sweep import parse_range

ARGS = ["sweep", "--case", "weightless-rod", "--twist-deg", "0:330:30", "--psi0-deg", "0:90:10", "--n", "24",
        "--chunk-twists", "1", "--tol", "1e-7"]
POINTS = 12 * 10  # twists x incidences


def _sweep(out, *extra, wait=True):
    cmd = [sys.executable, "-m", "dersim.cli", *ARGS, "--out", str(out), *extra]
    if wait:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_parse_range():
    assert parse_range("0:720:30", "x") == [30.0 * k for k in range(25)]
    assert parse_range("0,45,90", "x") == [0.0, 45.0, 90.0]
    for bad in ["0:10:0", "5:1:1", "a:b:c", "1:2", "nan"]:
        with pytest.raises(ValueError, match="x must be"):
            parse_range(bad, "x")


def test_sweep_kill_and_resume_equals_uninterrupted(tmp_path):
    full = tmp_path / "full.csv"
    out = _sweep(full)
    assert out.returncode == 0, out.stderr
    rows = _rows(full)
    assert len(rows) == POINTS
    assert all(r["converged"] == "True" for r in rows)
    # A warm-started sweep point is the same equilibrium as a cold, direct solve of that point.
    from dersim.cases import get_case
    from dersim.solvers import solve
    from dersim.sweep import SweepPoint, scene_for

    direct = solve(scene_for(get_case("weightless-rod"), SweepPoint("weightless-rod", 90.0, 40.0, 30.0)), 24, tol=1e-7)
    row = next(r for r in rows if r["twist_deg"] == "90" and r["psi0_deg"] == "40")
    assert float(row["Mbar"]) == pytest.approx(direct.root_bending_moment, rel=1e-6)

    # Kill a second run part way (after its first chunk is on disk), then resume it.
    part = tmp_path / "part.csv"
    proc = _sweep(part, wait=False)
    deadline = time.time() + 300
    while time.time() < deadline:
        if part.exists() and len(part.read_text().splitlines()) >= 4:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kept = len(_rows(part))
    assert 3 <= kept < POINTS  # interrupted with finished rows kept
    out = _sweep(part)
    assert out.returncode == 0, out.stderr
    assert f"{kept} already in" in out.stdout
    key = lambda r: (float(r["twist_deg"]), float(r["psi0_deg"]))  # noqa: E731
    resumed = sorted(_rows(part), key=key)
    assert len(resumed) == POINTS
    assert resumed == sorted(rows, key=key)  # every field identical, residuals and iterations too


def test_torn_last_line_is_dropped_on_resume(tmp_path):
    out_path = tmp_path / "torn.csv"
    assert _sweep(out_path).returncode == 0
    data = out_path.read_bytes()
    lines = data.splitlines(keepends=True)
    out_path.write_bytes(b"".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])  # a half-written row
    out = _sweep(out_path)
    assert out.returncode == 0, out.stderr
    assert out_path.read_bytes().count(b"\n") == POINTS + 1
    assert "1 rows written" in out.stdout


def test_accuracy_sweep_rows_carry_estimates_that_hold_against_the_bvp(tmp_path):
    # The knob on a sweep: N is picked at the grid's corners and every row carries its own
    # Richardson estimate (a second solve at N / 2). The cattail leaf was not used to tune the
    # knob (docs/benchmarks.md); its rows must meet the promise against the BVP.
    from dersim.solvers.bvp import solve_bvp
    from dersim.cases import get_case
    from dersim.solvers.accuracy import relative_change
    from dersim.sweep import SweepPoint, run_sweep, scene_for

    case = get_case("cattail")
    out = tmp_path / "acc.csv"
    accuracy = 2e-3
    counts = run_sweep(case, [120.0, 480.0], [30.0, 60.0], [case.cauchy], accuracy=accuracy, method="dr",
                       tol=1e-6, out=str(out), chunk_twists=2)
    rows = _rows(out)
    assert len(rows) == 4 and counts["n"] >= 48
    for row in rows:
        assert row["converged"] == "True" and row["accuracy"] == "0.002"
        est = float(row["error_estimate"])
        assert est <= accuracy / 2  # the margin the knob keeps (solvers.accuracy.ACCURACY_MARGIN)
        ref = solve_bvp(scene_for(case, SweepPoint("cattail", float(row["twist_deg"]), float(row["psi0_deg"]),
                                                   case.cauchy)), tol=1e-8)
        err = max(relative_change(float(row["Mbar"]), ref.root_bending_moment),
                  relative_change(float(row["D"]), ref.drag))
        assert err <= accuracy
    # Resumed with the same accuracy, nothing is solved again.
    again = run_sweep(case, [120.0, 480.0], [30.0, 60.0], [case.cauchy], accuracy=accuracy, method="dr",
                      tol=1e-6, out=str(out), chunk_twists=2)
    assert again["written"] == 0 and again["skipped"] == 4


def test_sweep_n_and_accuracy_exclusive(tmp_path):
    from dersim.cli import main

    out = str(tmp_path / "x.csv")
    with pytest.raises(SystemExit) as exc:
        main([*ARGS, "--accuracy", "1e-3", "--out", out])
    assert exc.value.code == 2
    assert main(["sweep", "--case", "cattail", "--accuracy", "0", "--out", out]) == 2
    assert main(["sweep", "--case", "cattail", "--accuracy", "1e-3", "--method", "bvp", "--out", out]) == 2
