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
    orders = [_orders(row) for row in per_n[1:]]  # (Mbar, D, tip, k_t) between N = 25-50 and 50-100
    assert all(drag is None for _, drag, _, _ in orders)  # no flow, no drag
    (mbar50, _, tip50, kt50), (mbar100, _, tip100, kt100) = orders
    # The tip converges at second order from the start (measured 2.03, 2.01); k_t and Mbar approach
    # 2 as h falls (k_t from below: 1.82, 1.92; Mbar from above: 2.48, 2.31), the higher-order terms
    # of the clamp's curvature fading: each order is closer to 2 at the finer pair.
    assert abs(tip50 - 2.0) < 0.05 and abs(tip100 - 2.0) < 0.05
    assert abs(kt100 - 2.0) < abs(kt50 - 2.0) < 0.25
    assert abs(mbar100 - 2.0) < abs(mbar50 - 2.0) < 0.6
    page = (ROOT / "docs" / "convergence.md").read_text()
    reported = re.search(r"^\| " + re.escape(name) + r" \| ([0-9.]+) \| ([0-9.]+) \| \(([^)]*)\)", page, re.M)
    assert reported is not None, "docs/convergence.md has no BVP reference row for the case"
    mine = re.search(r"^\| [^|]+ \| ([0-9.]+) \| ([0-9.]+) \| \(([^)]*)\)", summary)
    assert float(mine.group(1)) == pytest.approx(float(reported.group(1)), abs=2e-8)  # Mbar, 8 decimals
    tip_page = [float(v) for v in reported.group(3).split(",")]
    tip_now = [float(v) for v in mine.group(3).split(",")]
    assert tip_now == pytest.approx(tip_page, abs=2e-6)  # 6 decimals
