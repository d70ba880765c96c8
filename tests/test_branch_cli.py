"""``dersim branch``, ``dersim solve --all-states`` and ``dersim plot --kind branch`` as a user runs them."""

import csv
import json
import signal
import subprocess
import sys
import time

import pytest

from dersim.cli import main

COLUMN = ["--section", "circular", "--lam", "1", "--eta", "0.667", "--twist-deg", "0", "--W", "0"]


def test_branch_command_finds_the_double_branch_point_and_writes_csv_json(tmp_path, capsys):
    out = tmp_path / "col.csv"
    rc = main(["branch", *COLUMN, "--param", "W", "--to", "-10", "--n", "40", "--switch", "--out", str(out),
               "--json", "--max-points", "40"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert data["param"] == "W" and {b["id"] for b in data["branches"]} == {0, 1, 2}
    bp = [e for e in data["events"] if e["type"] == "branch_point"]
    # Greenhill's 7.8373: the discrete load is low by about 4.0 / N^2 (the second-order fit of
    # tests/test_branch.py), 2.5e-3 at N = 40; double: the column buckles in any plane
    assert len(bp) == 1 and bp[0]["double"] and 0 < 7.8373 + bp[0]["value"] < 3e-3
    rows = list(csv.DictReader(open(out)))
    assert {r["branch"] for r in rows} == {"0", "1", "2"} and any(r["label"] == "BP1" for r in rows)
    assert len(rows) == len(data["points"])
    events = json.loads((tmp_path / "col.events.json").read_text())
    assert [e["label"] for e in events["events"]] == ["BP1"]


def test_a_branch_in_the_flow_speed_from_still_air_is_judged_as_flow(tmp_path, capsys):
    """From C_Y = 0 (weight alone: conservative, an energy verdict) into the flow, where the loads are
    not conservative: every point past the start is a divergence verdict, its own kind of check."""
    out = tmp_path / "flow.csv"
    rc = main(["branch", "--W", "-1", "--cauchy", "0", "--param", "cauchy", "--to", "2", "--n", "30",
               "--max-points", "6", "--out", str(out)])
    assert rc == 0
    rows = list(csv.DictReader(open(out)))
    assert rows[0]["stability_kind"] == "energy" and float(rows[0]["cauchy"]) == 0.0
    assert len(rows) > 2 and all(r["stability_kind"] == "divergence" for r in rows[1:])


def test_branch_vtk_series_holds_every_point_at_its_own_parameter(tmp_path, capsys):
    # One piece per CSV row, each the point's state measured again at its own C_Y: its tip is the row's.
    import xml.etree.ElementTree as ET

    import meshio

    out, vtk = tmp_path / "flow.csv", tmp_path / "vtk"
    assert main(["branch", "--W", "-1", "--cauchy", "0", "--param", "cauchy", "--to", "2", "--n", "30",
                 "--max-points", "6", "--out", str(out), "--vtk", str(vtk)]) == 0
    assert f"vtk: {vtk / 'branch.pvd'}" in capsys.readouterr().out
    rows = list(csv.DictReader(open(out)))
    pieces = [d.get("file") for d in ET.parse(vtk / "branch.pvd").getroot().iter("DataSet")]
    assert len(pieces) == len(rows) > 2
    for row, piece in zip(rows, pieces):
        tip = meshio.read(vtk / piece).points[30]  # the rod's N + 1 nodes come first: node N is the tip
        assert tip == pytest.approx([float(row[k]) for k in ("tip_x", "tip_y", "tip_z")], abs=1e-9)


def test_bad_branch_requests_get_one_line_and_exit_code_2(capsys):
    cases = [(["--param", "Q", "--to", "1"], "--param"),
             (["--param", "W", "--to", "-1.93"], "range is empty"),
             (["--param", "twist_deg", "--to", "3000", "--n", "50"], "use n >= 100"),
             (["--param", "W", "--to", "-5", "--locus", "twist_deg"], "--locus-to"),
             (["--param", "profile_scale", "--to", "0"], "needs a rod with a profile")]
    for args, words in cases:
        with pytest.raises(SystemExit) if "Q" in args else _nothing():
            rc = main(["branch", *args])
            assert rc == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_a_killed_branch_keeps_every_point_it_finished(tmp_path):
    # Each point's row is flushed as it is found: a kill in the middle leaves whole rows only.
    out = tmp_path / "ramp.csv"
    cmd = [sys.executable, "-m", "dersim.cli", "branch", "--param", "W", "--to", "-60", "--n", "60",
           "--ds-max", "0.05", "--max-points", "2000", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            if out.exists() and len(out.read_text().splitlines()) > 6:
                break
            time.sleep(0.2)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = out.read_text()
    assert text.endswith("\n")
    rows = list(csv.DictReader(text.splitlines()))
    assert len(rows) >= 6 and all(r["residual"] != "" and r["W"] != "" for r in rows)
    assert [int(r["index"]) for r in rows] == list(range(len(rows)))


def test_plot_kind_branch_draws_the_diagram(tmp_path):
    out = tmp_path / "col.csv"
    assert main(["branch", *COLUMN, "--param", "W", "--to", "-10", "--n", "30", "--switch", "--out", str(out),
                 "--max-points", "30"]) == 0
    png = tmp_path / "col.png"
    assert main(["plot", str(out), "--kind", "branch", "--quantity", "tip_x", "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000


def test_plot_branch_refuses_a_sweep_file(tmp_path, capsys):
    bad = tmp_path / "x.csv"
    bad.write_text("case,twist_deg\nflexible,0\n")
    assert main(["plot", str(bad), "--kind", "branch", "--out", str(tmp_path / "x.png")]) == 2
    assert "not a dersim branch file" in capsys.readouterr().err


def test_solve_all_states_lists_both_stable_states_of_the_cattail(capsys):
    # The cattail at tau0 = 120 deg, psi0 = 45 deg, C_Y = 30 lies between the two folds of its
    # psi0 branch (docs/branches.md): the relaxation lands on the bent state, the continuation from
    # psi0 = 0 on the other one (Mbar 8.28 and 6.11 at N = 76).
    rc = main(["solve", "--case", "cattail", "--twist-deg", "120", "--psi0-deg", "45", "--n", "48", "--all-states",
               "--json"])
    data = json.loads(capsys.readouterr().out)
    assert rc == 0 and data["stable_states"] >= 2
    mbar = sorted(s["root_bending_moment"] for s in data["states"] if s["stable"])
    assert mbar[0] < 6.5 and mbar[-1] > 8.0


def test_the_command_line_knows_every_branch_parameter():
    from dersim.branch.params import PARAMETERS
    from dersim.cli import BRANCH_PARAMETERS

    assert BRANCH_PARAMETERS == PARAMETERS
