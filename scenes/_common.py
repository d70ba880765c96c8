"""What every scene script shares: arguments, output folders, atomic CSV/JSON files, the
matplotlib import (a dependency; an install without it is said, not raised), progress bars, sweeps in
batches, a stability probe and the final check.

Not a scene itself. Each ``scenes/NAME.py`` puts ``scenes/`` on ``sys.path`` (Python does that
when it runs a script) and does ``from _common import ...``.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
# Without --out, pictures go to renders/ (committed) and data to out/scenes/ (git-ignored).
DEFAULT_PICTURES = REPO / "renders"
DEFAULT_DATA = REPO / "out" / "scenes"

# Keep Warp's banner off stdout (dersim reads this when it is imported).
os.environ.setdefault("DERSIM_WARP_VERBOSE", "0")


# ---------------------------------------------------------------------------------------------
# Arguments and folders
# ---------------------------------------------------------------------------------------------

def parse_args(doc: str, argv=None, extra=None) -> argparse.Namespace:
    """``--quick`` (a few seconds, for CI), ``--out DIR`` (default ``renders/``), ``--n`` (edges).

    ``extra(parser)`` may add scene-specific options.
    """
    first = (doc or "").strip().splitlines()
    parser = argparse.ArgumentParser(
        description=first[0] if first else None,
        epilog="With --out DIR, pictures go to DIR and data (CSV, JSON, VTK) to DIR/data; without it, "
               "pictures go to renders/ and data to out/scenes/.",
    )
    parser.add_argument("--quick", action="store_true",
                        help="small rod and few sweep points: a few seconds, for CI")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="output folder (default: renders/ for pictures, out/scenes/ for data)")
    parser.add_argument("--n", type=int, default=None,
                        help="edges of the discrete rod (default: the scene's, smaller with --quick)")
    parser.add_argument("--no-plot", action="store_true", help="skip the matplotlib plots")
    if extra is not None:
        extra(parser)
    args = parser.parse_args(argv)
    if args.n is not None and args.n < 4:
        parser.error(f"--n must be an integer >= 4, got {args.n}")
    return args


def out_dirs(args) -> tuple[Path, Path]:
    """``(pictures, data)`` folders, created: ``(DIR, DIR/data)``, or ``(renders/, out/scenes/)``."""
    if args.out is None:
        out, data = DEFAULT_PICTURES, DEFAULT_DATA
    else:
        out = Path(args.out)
        data = out / "data"
    out.mkdir(parents=True, exist_ok=True)
    data.mkdir(parents=True, exist_ok=True)
    return out, data


def edges(args, full: int, quick: int) -> int:
    if args.n is not None:
        return int(args.n)
    return quick if args.quick else full


# ---------------------------------------------------------------------------------------------
# Files, written atomically: a temporary file beside the target, then os.replace
# ---------------------------------------------------------------------------------------------

def _atomic_write_text(path: Path, text: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _cell(v):
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return "nan" if not math.isfinite(float(v)) else f"{float(v):.10g}"
    if isinstance(v, (list, tuple, np.ndarray)):
        return " ".join(f"{float(x):.6g}" for x in np.asarray(v, dtype=float).ravel())
    return v


def write_csv(path, header, rows) -> Path:
    """A CSV with ``header`` and ``rows``; floats with 10 significant digits, arrays space-separated."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        if len(row) != len(header):
            raise ValueError(f"row of {len(row)} cells for a header of {len(header)}: {row!r}")
        w.writerow([_cell(v) for v in row])
    return _atomic_write_text(path, buf.getvalue())


def read_csv(path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def write_json(path, obj) -> Path:
    from dersim.results import jsonable

    return _atomic_write_text(path, json.dumps(jsonable(obj), indent=2) + "\n")


def stability(r) -> str:
    """The solver's stability verdict (``Result.stability``, from the low end of the stiffness
    spectrum), or "" where it gave none."""
    s = r.stable
    return "" if s is None else ("stable" if s else "unstable")


def result_record(r) -> dict:
    """The numbers of a Result that the scenes report (JSON-ready)."""
    return {
        "solver_stability": stability(r),
        "converged": bool(r.converged),
        "reason": r.reason,
        "residual": float(r.residual),
        "n": int(r.n),
        "Mbar": float(r.root_bending_moment),
        "D": float(r.drag),
        "tip": [float(v) for v in r.tip],
        "nodes": [float(v) for v in r.curvature_nodes],
        "kt_max": float(np.max(r.kappa_t)),
        "max_strain": float(r.max_strain),
    }


# ---------------------------------------------------------------------------------------------
# Optional matplotlib
# ---------------------------------------------------------------------------------------------

def pyplot(args, what: str):
    """``matplotlib.pyplot`` on the Agg backend, or ``None`` with a message saying why not."""
    if getattr(args, "no_plot", False):
        print(f"[plot] skipped {what}: --no-plot")
        return None
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print(f"[plot] skipped {what}: matplotlib cannot be imported (it is a dependency of dersim: "
              "pip install -e . installs it)")
        return None
    return plt


# ---------------------------------------------------------------------------------------------
# Solving
# ---------------------------------------------------------------------------------------------

def progress_bar(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="eq", file=sys.stderr, dynamic_ncols=True,
                mininterval=0.5, leave=True)


def solve_all(scenes, n, *, desc: str, chunk: int = 16, tol: float = 1e-6, retry: bool = True):
    """Equilibria of ``scenes`` by ``solve_batch`` (the relaxation) from the straight rod, in chunks.

    Each chunk is one batch (shared launches); a tqdm bar counts finished equilibria. Every point
    starts from the unloaded straight rod: the symmetric, path-free choice (docs/scenes.md). With
    ``retry``, a point the relaxation cannot finish is solved again by Newton on the same equations
    (``method="newton"``); ``RETRIED`` then names it, and a line is printed.
    """
    from dersim.solvers import solve_batch

    scenes = list(scenes)
    out = []
    with progress_bar(len(scenes), desc) as bar:
        for k in range(0, len(scenes), chunk):
            part = scenes[k:k + chunk]
            base = len(out)

            def tick(done, total, base=base):
                bar.n = base + done
                bar.refresh()

            out.extend(solve_batch(part, n, tol=tol, progress=tick))
            bar.n = len(out)
            bar.refresh()
    return retry_unconverged(scenes, out, n, tol=tol) if retry else out


RETRIED: dict = {}  # id(result) -> why it was solved again


def retried(r) -> str:
    return RETRIED.get(id(r), "")


def retry_unconverged(scenes, results, n, *, tol: float = 1e-6):
    """Solve again by Newton (``method="newton"``, the same discrete equations) the points the
    relaxation could not finish; records them in ``RETRIED`` and prints a line each."""
    from dersim.solvers import solve_batch

    out = list(results)
    failed = [k for k, r in enumerate(out) if not r.converged]
    if failed:
        print(f"[retry] {len(failed)} point(s) the relaxation could not finish; solving them by method='newton'")
        again = solve_batch([scenes[k] for k in failed], n, method="newton", tol=tol)
        for k, r in zip(failed, again):
            sc = scenes[k]
            print(f"[retry] tau0 = {sc.rod.twist_deg:g}, psi0 = {sc.psi0_deg:g}: dr: {out[k].reason}; "
                  f"newton: {'converged' if r.converged else 'NOT converged: ' + r.reason}")
            RETRIED[id(r)] = f"newton after dr: {out[k].reason}"
            out[k] = r
    return out


def probe_stability(scene, result, n: int, *, amplitude: float = 2e-3, tol: float = 1e-6):
    """Relax from ``result`` pushed sideways; returns where it settles.

    An independent check of the solver's stability verdict: a mirror-symmetric scene (no twist,
    the load in a plane of symmetry of the rod) never leaves that plane by itself (docs/physics.md,
    "More than one equilibrium"). Bending every vertex a little about both of its axes
    (``amplitude`` per unit length) and letting damped dynamics settle tells a stable state (it
    comes back) from an unstable one (it leaves for another state). Compare the returned result
    with ``result``.
    """
    from dersim.rod.state import RodState
    from dersim.solvers import solve

    q = result.state.q.copy()
    q[:, :2] += amplitude
    return solve(scene, n, tol=tol, initial=RodState(q))


def same_state(a, b, rel: float = 1e-3) -> bool:
    """Two equilibria agree (root moment, drag and tip, to ``rel`` of their size)."""
    scale = max(1.0, abs(a.root_bending_moment), abs(a.drag))
    return (abs(a.root_bending_moment - b.root_bending_moment) < rel * scale
            and abs(a.drag - b.drag) < rel * scale
            and float(np.max(np.abs(np.asarray(a.tip) - np.asarray(b.tip)))) < 10 * rel)


def probe_keys(keys, results, scene_of, n, status, *, value=None, tag="") -> None:
    """Probe ``results[k]`` for each key (``probe_stability``); unstable ones are replaced in place.

    ``status[k]`` becomes ``"stable"`` or ``"relaxed (unstable at <value>)"`` or
    ``"probe not converged"``; a line is printed for each state that was replaced.
    """
    for k in keys:
        r = results[k]
        if not r.converged or k in status:
            continue
        q = probe_stability(scene_of(k), r, n)
        if not q.converged:
            status[k] = "probe not converged"
        elif same_state(q, r):
            status[k] = "stable"
        else:
            v = value(r) if value else r.root_bending_moment
            status[k] = f"relaxed (unstable at {v:.4g})"
            print(f"[branch] {tag}{k}: unstable equilibrium ({v:.4g}); pushed sideways it relaxes to "
                  f"{value(q) if value else q.root_bending_moment:.4g}, which is used")
            results[k] = q


def stable_extremum(keys, results, scene_of, n, status, *, value, largest=True, tries=8, tag=""):
    """The key of the largest (or smallest) ``value(result)`` among converged results that survive
    a sideways push. The extreme is probed; if its state is unstable it is replaced by the state
    it relaxes to and the next extreme is tried, until one holds (at most ``tries`` probes)."""
    k = None
    for _ in range(tries):
        cand = [k for k in keys if results[k].converged]
        if not cand:
            return None
        k = (max if largest else min)(cand, key=lambda key: value(results[key]))
        if k in status:
            return k
        probe_keys([k], results, scene_of, n, status, value=value, tag=tag)
        if status[k] == "stable":
            return k
    return k


def mirror_symmetric(twist_deg: float, psi0_deg: float) -> bool:
    """An untwisted rod clamped with a principal axis along the flow (psi0 = 0 or 90 mod 180)."""
    return abs(twist_deg) < 1e-12 and abs(math.remainder(psi0_deg, 90.0)) < 1e-9


def rigid_drag(law, cauchy: float, twist_deg: float, psi0_deg: float, samples: int = 2001) -> float:
    """Drag of the undeformed straight rod: ``C_Y int_0^1 C_D(psi0 + tau0 s) ds`` (``e_z = e_Z``)."""
    s = np.linspace(0.0, 1.0, samples)
    psi = math.radians(psi0_deg) + math.radians(twist_deg) * s
    cd, _ = law.coefficients(psi)
    return float(cauchy * np.trapezoid(cd, s))


def render(result, path, **kw):
    """``dersim.render.render_result`` with the scenes' defaults; returns the path."""
    from dersim.render import render_result

    return render_result(result, path, window_size=kw.pop("window_size", (1024, 768)), **kw)


def shared_camera(results, *, flow: bool = True, upside_down: bool = False):
    """One camera that frames all ``results`` (so their pictures compare), from dersim's default.

    ``upside_down`` turns the view so that +Z points down the picture while the flow (+X) still
    runs left to right: a hanging plant (weight along +Z) is then seen hanging from its clamp.
    """
    from dersim.render import default_camera

    pts = np.concatenate([np.asarray(r.positions, dtype=float) for r in results])
    pad = 0.08
    lo = np.minimum(pts.min(axis=0) - pad, [-0.1, -0.1, -0.05])
    hi = np.maximum(pts.max(axis=0) + pad, [0.1, 0.1, 0.05])
    if flow:
        lo[0] = min(lo[0], -0.5)  # the flow arrow starts at x = -0.45
    eye, focal, up = default_camera([lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]])
    if upside_down:
        # Mirror the eye through the XY and XZ planes (a half turn about X) and flip the view up.
        f = np.asarray(focal)
        d = np.asarray(eye) - f
        eye, up = tuple(f + np.array([d[0], -d[1], -d[2]])), (0.0, 0.0, -1.0)
    return [tuple(eye), tuple(focal), tuple(up)]


def shared_clim(results):
    hi = max(float(np.max(r.kappa_t)) for r in results)
    return (0.0, hi if hi > 0 else 1.0)


# ---------------------------------------------------------------------------------------------
# The check a scene ends with
# ---------------------------------------------------------------------------------------------

class Checks:
    """Collects ``check(condition, message)``; ``finish()`` prints them and exits 1 on a failure.

    ``compare(condition, message)`` records a comparison with the paper that is reported
    (``AGREES`` / ``DIFFERS``) but does not decide the exit status: where the model and the paper
    part, the scene says so rather than failing on it (``docs/scenes.md`` discusses each).
    """

    def __init__(self, name: str):
        self.name = name
        self.items: list[tuple[str, bool, str]] = []
        self.t0 = time.perf_counter()

    def __call__(self, ok, message: str) -> bool:
        ok = bool(ok)
        self.items.append(("check", ok, message))
        return ok

    def compare(self, ok, message: str) -> bool:
        ok = bool(ok)
        self.items.append(("paper", ok, message))
        return ok

    def converged(self, results, labels) -> bool:
        """Every result converged; the unconverged ones are named, never used silently."""
        bad = [(lab, r) for lab, r in zip(labels, results) if not r.converged]
        for lab, r in bad:
            print(f"[warn] NOT converged: {lab}: {r.reason} (residual {r.residual:.2e})")
        return self(not bad, f"all {len(results)} equilibria converged"
                    + ("" if not bad else f" -- {len(bad)} did not: " + ", ".join(l for l, _ in bad)))

    def finish(self) -> None:
        wall = time.perf_counter() - self.t0
        print(f"\n== check: {self.name} ==")
        for kind, ok, msg in self.items:
            tag = ("PASS" if ok else "FAIL") if kind == "check" else ("AGREES" if ok else "DIFFERS")
            print(f"  [{tag}] {msg}")
        checks = [ok for kind, ok, _ in self.items if kind == "check"]
        papers = [ok for kind, ok, _ in self.items if kind == "paper"]
        failed = checks.count(False)
        line = f"  {len(checks) - failed}/{len(checks)} passed"
        if papers:
            line += f"; {papers.count(True)}/{len(papers)} comparisons with the paper agree"
        print(f"{line} ({wall:.1f} s)")
        sys.exit(1 if failed else 0)


def fmt_nodes(nodes) -> str:
    return "[" + ", ".join(f"{v:.3f}" for v in np.asarray(nodes, dtype=float)) + "]"
