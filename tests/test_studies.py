"""The studies of benchmarks/ on a small case, checked against what their pages report.

Marked ``slow``: deselected by default (``pytest -q``), run with ``pytest -m slow tests/test_studies.py``.
They call the scripts' own functions, so the pages in docs/ are never rewritten.
"""

import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def convergence():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import convergence
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    return convergence


def _orders(row: str) -> list[float | None]:
    """The ``order`` cell of a table row ("1.98 / - / 2.00 / 1.99"), as numbers (None for "-")."""
    cell = row.strip("|").split("|")[7].strip()
    return [None if v.strip() == "-" else float(v) for v in cell.split("/")]


def test_convergence_study_is_second_order_and_matches_its_page(convergence):
    """benchmarks/convergence.py's study of the C3 cantilever at N = 25, 50, 100 (its --quick N):
    every solve converges, the tip and k_t converge at second order, and the BVP reference it
    prints is the one docs/convergence.md holds."""
    name = "C3 horizontal cantilever (tau0 = 180)"
    rows, summary = convergence.study(name, convergence.cases()[name], (25, 50, 100))
    assert summary is not None  # the BVP converged
    per_n = [r for r in rows if "| fit |" not in r]
    assert len(per_n) == 3 and all("| yes |" in r for r in per_n)
    for row in per_n[1:]:
        mbar, drag, tip, kt = _orders(row)
        assert drag is None  # no flow, no drag
        assert 1.8 < tip < 2.2 and 1.7 < kt < 2.2 and mbar > 1.8
    page = (ROOT / "docs" / "convergence.md").read_text()
    reported = re.search(r"^\| " + re.escape(name) + r" \| ([0-9.]+) \| ([0-9.]+) \| \(([^)]*)\)", page, re.M)
    assert reported is not None, "docs/convergence.md has no BVP reference row for the case"
    mine = re.search(r"^\| [^|]+ \| ([0-9.]+) \| ([0-9.]+) \| \(([^)]*)\)", summary)
    assert float(mine.group(1)) == pytest.approx(float(reported.group(1)), abs=2e-8)  # Mbar, 8 decimals
    tip_page = [float(v) for v in reported.group(3).split(",")]
    tip_now = [float(v) for v in mine.group(3).split(",")]
    assert tip_now == pytest.approx(tip_page, abs=2e-6)  # 6 decimals
