"""Wall times of the scene scripts, as a user runs them: each with ``--quick`` and in full.

Run: ``.venv/bin/python benchmarks/bench_scenes.py``. Each script runs in a fresh process (Python
and Warp start-up included, kernels from Warp's cache), once with ``--quick`` and once without;
it prints the table, with the machine and whether each script's own final check passed (its exit
code), and writes it into docs/scenes.md (between the page's ``bench_scenes`` markers).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _docs import DOCS, machine, replace_block, write_doc

ROOT = Path(__file__).resolve().parents[1]
# script -> (what it reproduces, what its full run solves)
SCENES = {
    "upright_ribbon": ("Fig. 4c/d", "N = 100"),
    "terminal_moment": ("Fig. 4a/b", "N = 100"),
    "plants": ("Table 2 plants in flow", "N = 100"),
    "hanging_plant": ("the tunnel set-up (Sec. 2.1)", "N = 64"),
    "cantilever_fig2a": ("Fig. 2a", "N = 64, 57 points"),
    "curvature_maps": ("Fig. 4e/f", "N = 64, 50 points"),
    "drag_fig3": ("Fig. 3", "N = 50, 1800 points: both lift signs"),
    "root_moment_fig5": ("Fig. 5", "N = 50, 2125 points"),
    "buckling_fig2b": ("Fig. 2b", "N = 100; docs/buckling.md"),
    "organs": ("profiled organs (beyond the paper)", "N = 100, 5 organs, each also by the BVP"),
    "sweep_figures": ("Figs. 5 and 3a/b by `dersim sweep` + `dersim plot`", "1,865 equilibria"),
    "branches_fig2b": ("Fig. 2b by continuation (`dersim.branch`)", "N = 100: 10 rods, 5 loci"),
    "fig5_branches": ("Fig. 5 on every stable branch, and its folds", "N = 50: 100 branches, 8 fold loci"),
}


def run(name, quick, out):
    cmd = [sys.executable, str(ROOT / "scenes" / f"{name}.py"), "--out", str(out)] + (["--quick"] if quick else [])
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    return time.perf_counter() - t0, done.returncode


def main():
    lines = ["| scene | reproduces | `--quick` [s] | full [s] | its checks passed |", "|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name, (what, full) in SCENES.items():
            q, rq = run(name, True, Path(tmp) / f"{name}-quick")
            f, rf = run(name, False, Path(tmp) / f"{name}-full")
            lines.append(f"| `{name}.py` | {what} | {q:.1f} | {f:.1f} ({full}) | "
                         f"{'yes' if rq == rf == 0 else f'no (exit {rq}, {rf})'} |")
            print(lines[-1], flush=True)
    page = (DOCS / "scenes.md").read_text()
    write_doc("scenes.md", replace_block(page, "bench_scenes", [f"Measured on {machine()} by "
                                                                 "`benchmarks/bench_scenes.py`:", "", *lines]))


if __name__ == "__main__":
    main()
