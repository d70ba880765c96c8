"""Wall times of the scene scripts, as a user runs them: each with ``--quick`` and in full.

Run: ``.venv/bin/python benchmarks/bench_scenes.py``. Each script runs in a fresh process (Python
and Warp start-up included, kernels from Warp's cache), once with ``--quick`` and once without;
it prints the table docs/scenes.md quotes, with the machine, and whether each script's own final
check passed (its exit code).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _docs import machine

ROOT = Path(__file__).resolve().parents[1]
SCENES = ["upright_ribbon", "terminal_moment", "plants", "hanging_plant", "cantilever_fig2a", "curvature_maps",
          "drag_fig3", "root_moment_fig5", "buckling_fig2b", "organs", "sweep_figures", "branches_fig2b",
          "fig5_branches"]


def run(name, quick, out):
    cmd = [sys.executable, str(ROOT / "scenes" / f"{name}.py"), "--out", str(out)] + (["--quick"] if quick else [])
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    return time.perf_counter() - t0, done.returncode


def main():
    lines = [f"Scene scripts on {machine()} (fresh processes):", "",
             "| script | --quick [s] | full [s] | checks passed |", "|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENES:
            q, rq = run(name, True, Path(tmp) / f"{name}-quick")
            f, rf = run(name, False, Path(tmp) / f"{name}-full")
            lines.append(f"| `{name}.py` | {q:.1f} | {f:.1f} | {'yes' if rq == rf == 0 else f'no ({rq}, {rf})'} |")
            print(lines[-1], flush=True)


if __name__ == "__main__":
    main()
