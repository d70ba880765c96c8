"""dersim plot: what each kind of picture draws, and clear errors.

The numbers are checked on a synthetic sweep file with a known answer: Mbar = tau0 / 100 +
sin(psi0) + C_Y / 10, so its maximum over psi0 in [0, 90] is at psi0 = 90 and equals
tau0 / 100 + 1 + C_Y / 10, its minimum at psi0 = 0.
"""

import csv
import math

import pytest

pytest.importorskip("matplotlib")

from dersim.cli import main  # noqa: E402
from dersim.plot import extreme_curves, plot_sweep, read_rows  # noqa: E402
from dersim.sweep import COLUMNS  # noqa: E402

TWISTS = [0.0, 90.0, 180.0, 360.0]
PSIS = [0.0, 30.0, 60.0, 90.0]
FLOWS = [10.0, 30.0]


def synthetic(path, converged=lambda tw, ps, c: True):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for c in FLOWS:
            for tw in TWISTS:
                for ps in PSIS:
                    w.writerow({"case": "custom", "twist_deg": f"{tw:g}", "psi0_deg": f"{ps:g}", "cauchy": f"{c:g}",
                                "W": "-3", "lam": "0.01", "eta": "0.8", "n": "48", "method": "dr", "accuracy": "",
                                "Mbar": repr(tw / 100 + math.sin(math.radians(ps)) + c / 10), "D": "1.0",
                                "error_estimate": "", "tip_x": "0", "tip_y": "0", "tip_z": "1",
                                "converged": str(converged(tw, ps, c)), "residual": "1e-7", "iterations": "50",
                                "reason": "residual below tolerance"})
    return path


def test_extreme_curves_are_the_maxima_over_psi0(tmp_path):
    rows, _ = read_rows([synthetic(tmp_path / "s.csv")])
    curves = extreme_curves(rows)
    assert set(curves) == {"C_Y = 10", "C_Y = 30"}  # one curve per value of the other varying axis
    for c in FLOWS:
        xs, ys, at = curves[f"C_Y = {c:g}"]
        assert xs == TWISTS and at == [90.0] * 4
        assert ys == pytest.approx([tw / 100 + 1 + c / 10 for tw in TWISTS], rel=1e-12)
    low = extreme_curves(rows, minimum=True)["C_Y = 10"]
    assert low[2] == [0.0] * 4 and low[1] == pytest.approx([tw / 100 + 1 for tw in TWISTS])


@pytest.mark.parametrize("kind, extra, suffix", [("extreme", {}, ".png"), ("heatmap", {"at": {"cauchy": "30"}}, ".svg"),
                                                 ("rose", {"at": {"cauchy": "10"}}, ".png")])
def test_each_kind_draws_a_labelled_picture(tmp_path, kind, extra, suffix):
    src = synthetic(tmp_path / "s.csv", converged=lambda tw, ps, c: not (tw == 180.0 and ps == 60.0))
    out = plot_sweep([src], tmp_path / f"p{suffix}", kind=kind, **extra)
    assert out.is_file() and out.stat().st_size > 5000
    if suffix == ".svg":
        text = out.read_text()
        # Axes with units, the fixed parameters, and the rows left out, all readable in the file.
        for words in ("natural twist tau0 [deg]", "root incidence psi0 [deg]", "lambda = 0.01", "C_Y = 30",
                      "rows left out"):
            assert words in text, words


def test_plot_errors_are_one_line(tmp_path, capsys):
    src = str(synthetic(tmp_path / "s.csv"))
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    for args, words in [
        (["plot", src, "--kind", "heatmap"], "cauchy varies too: fix it with --at cauchy=VALUE"),
        (["plot", src, "--kind", "rose"], "cauchy varies too"),
        (["plot", src, "--x", "W"], "one value in the sweep"),
        (["plot", src, "--out", str(tmp_path / "p.jpg")], ".png or .svg"),
        (["plot", str(bad)], "not a dersim sweep file"),
        (["plot", str(tmp_path / "none.csv")], "cannot be read"),
        (["plot", src, "--at", "cauchy=99"], "no row has cauchy = 99"),
        (["plot", src, "--at", "cauchy"], "AXIS=VALUE"),
        (["plot", src, "--at", "cauchy=abc"], "--at cauchy=VALUE needs a number"),
    ]:
        capsys.readouterr()
        assert main(args) == 2, args
        err = capsys.readouterr().err.strip()
        assert err.startswith("dersim: error:") and "\n" not in err and words in err, (args, err)


def test_plot_command_writes_next_to_the_file(tmp_path, capsys):
    src = synthetic(tmp_path / "s.csv")
    assert main(["plot", str(src)]) == 0
    assert (tmp_path / "s_extreme.png").is_file()
    assert "plot: " in capsys.readouterr().out


def test_plot_axes_each_have_one_role(tmp_path, capsys):
    """Each kind reads only its own axes, and one axis cannot take two roles: ``--x psi0_deg`` with
    the default ``--over psi0_deg`` drew the largest Mbar over psi0 at each psi0 (the data itself),
    and ``--by`` of a column that does not exist raised ``KeyError``."""
    src = str(synthetic(tmp_path / "s.csv"))
    for args, words in [
        (["--x", "psi0_deg"], "--x and --over (by default) both name psi0_deg"),
        (["--over", "twist_deg"], "--x (by default) and --over both name twist_deg"),
        (["--by", "twist_deg"], "--x (by default) and --by both name twist_deg"),
        # C_Y varies too: its values were folded into the maximum over psi0, under a title of psi0.
        (["--by", "case"], "--by case draws a curve per case; cauchy varies too: fix it with --at cauchy=VALUE"),
        (["--by", "nonsense"], "--by must be one of ['case', 'twist_deg'"),
        (["--y", "cauchy"], "--y is not read by an extreme picture (it takes --x, --over, --by, --min)"),
        (["--kind", "heatmap", "--y", "twist_deg"], "--x (by default) and --y both name twist_deg"),
        (["--kind", "heatmap", "--over", "cauchy"], "--over is not read by a heat map"),
        (["--kind", "rose", "--by", "psi0_deg"], "--by psi0_deg is the rose's angle"),
        (["--kind", "rose", "--min"], "--min is not read by a rose"),
    ]:
        capsys.readouterr()
        assert main(["plot", src, *args]) == 2, args
        err = capsys.readouterr().err.strip()
        assert err.startswith("dersim: error:") and "\n" not in err and words in err, (args, err)
    # What the roles allow still draws: the curves by case, one per file's case.
    assert main(["plot", src, "--by", "case", "--at", "cauchy=10", "--out", str(tmp_path / "c.png")]) == 0
    rows, _ = read_rows([src])
    assert set(extreme_curves([r for r in rows if r["cauchy"] == "10"], by="case")) == {"custom"}
