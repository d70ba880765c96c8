"""Start-up: how long a process takes to be useful, against importing Warp alone.

Run: ``.venv/bin/python benchmarks/bench_startup.py``. Times whole processes (medians of
``REPEAT`` runs, interleaved so that the machine's noise falls on all of them alike): ``python -c
"import warp"``, ``python -c "import dersim"``, ``dersim --help`` and a small solve
(``dersim solve --n 20``, kernels already compiled in Warp's cache), and their ratios to the first.
Writes ``docs/startup.md``.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

from _docs import machine, write_doc

REPEAT = 9
BIN = Path(sys.executable).parent
COMMANDS = {
    'python -c "import warp"': [sys.executable, "-c", "import warp"],
    'python -c "import dersim"': [sys.executable, "-c", "import dersim"],
    "dersim --help": [str(BIN / "dersim"), "--help"],
    "dersim solve --n 20": [str(BIN / "dersim"), "solve", "--n", "20"],
}


def main():
    for cmd in COMMANDS.values():  # warm the file cache and Warp's kernel cache
        subprocess.run(cmd, capture_output=True, check=True)
    times = {name: [] for name in COMMANDS}
    for _ in range(REPEAT):
        for name, cmd in COMMANDS.items():
            t0 = time.perf_counter()
            subprocess.run(cmd, capture_output=True, check=True)
            times[name].append(time.perf_counter() - t0)
    base = statistics.median(times['python -c "import warp"'])
    lines = ["| process | median [s] | min [s] | max [s] | ratio to importing Warp |", "|---|---|---|---|---|"]
    for name, ts in times.items():
        med = statistics.median(ts)
        lines.append(f"| `{name}` | {med:.3f} | {min(ts):.3f} | {max(ts):.3f} | {med / base:.2f} |")
        print(lines[-1], flush=True)
    text = "\n".join([
        "# Start-up",
        "",
        f"Written by `benchmarks/bench_startup.py` on {machine()}: whole processes, medians of {REPEAT} runs",
        "each, interleaved. `import dersim` imports Warp (its kernels are compiled on first use and cached),",
        "numpy and the package's own modules; scipy, PyVista and meshio load only when a command needs",
        "them (the solvers, a render, a VTK file).",
        "",
        *lines,
        "",
    ])
    write_doc("startup.md", text)
    print(text)


if __name__ == "__main__":
    main()
