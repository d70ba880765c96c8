"""Start-up: how long a process takes to be useful, against importing Warp alone.

Run: ``.venv/bin/python benchmarks/bench_startup.py``. Times whole processes (medians of
``REPEAT`` runs, interleaved so that the machine's noise falls on all of them alike): ``python -c
"import warp"``, ``python -c "import dersim"``, a scene's import, ``dersim --help`` and a small solve
(``dersim solve --n 20``, kernels already compiled in Warp's cache), and their ratios to the first;
then one process that loads the kernels, ended by the interpreter, by ``gc.freeze`` at exit (what
``dersim.cli`` does) and by ``os._exit``. Writes ``docs/startup.md``.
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
    'python -c "from dersim import Scene"': [sys.executable, "-c", "from dersim import Scene"],
    "dersim --help": [str(BIN / "dersim"), "--help"],
    "dersim solve --n 20": [str(BIN / "dersim"), "solve", "--n", "20"],
}


# A process that has loaded dersim's kernels, ended three ways (``dersim.cli`` ends the second way).
LOADED = "from dersim.solvers import kernels; kernels.prepare()"
EXITS = {
    "the interpreter's own exit": LOADED,
    "`gc.freeze()` at exit (the CLI's)": LOADED + "; import atexit, gc; atexit.register(gc.freeze)",
    "`os._exit(0)` (no finalisation: the floor)": LOADED + "; import os; os._exit(0)",
}


def tracked(code: str) -> int:
    """Objects the garbage collector tracks at the end of ``python -c code``."""
    out = subprocess.run([sys.executable, "-c", code + "; import gc; print(len(gc.get_objects()))"],
                         capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


def exit_table() -> list[str]:
    """The three ways out of ``EXITS``, interleaved, medians of ``REPEAT``, against the first."""
    for code in EXITS.values():
        subprocess.run([sys.executable, "-c", code], capture_output=True, check=True)
    times = {name: [] for name in EXITS}
    for _ in range(REPEAT):
        for name, code in EXITS.items():
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], capture_output=True, check=True)
            times[name].append(time.perf_counter() - t0)
    base = statistics.median(times["the interpreter's own exit"])
    lines = ["| `python -c` that loads the kernels, then | median [s] | min [s] | max [s] | saved against the "
             "interpreter's own exit [s] |", "|---|---|---|---|---|"]
    for name, ts in times.items():
        med = statistics.median(ts)
        lines.append(f"| {name} | {med:.3f} | {min(ts):.3f} | {max(ts):.3f} | {base - med:.3f} |")
        print(lines[-1], flush=True)
    return lines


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
        "each, interleaved. `import dersim` loads its public names on first use and does not import Warp:",
        "the first module that computes with it does (`dersim._warp`, which also quiets it), so the CLI",
        "parses its arguments, answers `--help` and refuses a bad flag without it. A scene (`from dersim",
        "import Scene`) brings Warp and numpy in: its flow law has a kernel side. scipy, PyVista and",
        "meshio load only when a command needs them (the solvers, a render, a VTK file). Warp's kernels",
        "are compiled on first use and cached.",
        "",
        *lines,
        "",
        "## Exit",
        "",
        "When a process ends, the interpreter's last garbage collections walk every object left: the",
        f"collector tracks {tracked('import warp'):,} objects after `import warp` and {tracked(LOADED):,} once",
        "dersim's kernels are loaded. `dersim.cli` freezes them at exit (`gc.freeze`, registered with",
        "`atexit`), so those collections skip them; memory is still freed by reference counts. The",
        "same process, ended three ways:",
        "",
        *exit_table(),
        "",
    ])
    write_doc("startup.md", text)
    print(text)


if __name__ == "__main__":
    main()
