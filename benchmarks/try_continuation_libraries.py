"""Try three Python continuation libraries (pacopy, bice, pycont-lite) on one dersim problem.

The problem: an upright heavy column (``lambda = 0.25``, ``eta = 1``) with a small lateral tip
force ``(0.02, 0, 0)`` as an imperfection, continued in its weight ``W`` from 0 (the straight rod)
to ``W = -15`` (past Greenhill's load ``|W| = 7.8373``, where it bends over in +X). The unknowns are
the strains ``u = q.reshape(-1)``, the equations ``F(u, W) = G(q, W)`` (the generalized forces, not
scaled). ``G`` is linear in ``W``: one model of two rods (``W = 0`` and ``W = 1``) evaluated at the
same strains gives ``G(q, W) = G_0 + W (G_1 - G_0)`` and ``dG/dW = G_1 - G_0`` exactly, and the same
for the stiffness ``K = -dG/dq`` (``solvers.stiffness.Stiffness``, exact and matrix-free).

Each library installed is run on it at each ``--n``, and its branch is checked against direct solves
(``dersim.solve(scene(W), n, tol=1e-10)``) at the branch points nearest ``W = -5, -9`` and at its
last point: the table gives the largest distance between the tips. A library that is missing, or
that installs but does not import, is skipped with the reason; one that fails on the problem, or
runs past ``--time-limit`` (300 s), gets a row saying how far it got. bice runs with its default
eigenvalue count (``neigs = 20``, ARPACK) and with ``neigs = None`` (dense, N = 50 only) and 0;
pycont-lite with its detection on and off. ``--perfect`` adds a second table: the
same libraries on the perfect column (no tip force), where the straight rod loses stability at
``|W| = 7.8373``: does the library's own detection report it?

None of these libraries is a dependency of dersim and no test imports this file. To run it::

    python3 -m venv /tmp/libenv
    /tmp/libenv/bin/pip install -e . pacopy bice pycont-lite
    /tmp/libenv/bin/python benchmarks/try_continuation_libraries.py [--n 50 200] [--perfect]

What each library needs:

* pacopy: a problem object with ``f``, ``df_dlmbda``, ``jacobian_solver(u, lmbda, rhs)``, ``inner``
  and ``norm2_r``; the linear solve is the user's, so it can be matrix-free (here GMRES on ``K v``
  with the elastic diagonal as preconditioner). Its wheels on PyPI (proprietary) are encrypted and
  ask for a licence key ("Sigma license") at import, so ``run_pacopy`` follows its README and type
  stubs and has not been run.
* bice: an ``Equation`` with ``rhs(u)`` and, optionally, ``jacobian(u)`` (a matrix; finite
  differences column by column otherwise); its pseudo-arclength stepper assembles the bordered
  Jacobian and solves it with a sparse LU. Here ``jacobian`` is ``-K`` from ``Stiffness.dense``.
* pycont-lite: ``G(u, p)`` only; every Jacobian product is a finite difference inside SciPy's
  ``newton_krylov`` / ``lgmres`` (no hook for an exact product or a preconditioner).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata as md
import os
import platform
import sys
import time

import numpy as np

from dersim import LoadBody, LoadTipForce, RodParams, Scene
from dersim.rod.forces import Evaluator
from dersim.rod.forces import geometry
from dersim.rod.model import RodModel
from dersim.rod.state import RodState
from dersim.solvers import solve
from dersim.solvers.stiffness import Stiffness

W_END = -15.0
CHECK_W = (-5.0, -9.0)  # plus the branch's last point
GREENHILL = 7.8373
TIP_FORCE = 0.02


def scene(W: float, tip_force: float = TIP_FORCE) -> Scene:
    """The heavy column (``W < 0`` pulls down) with a lateral tip force as an imperfection."""
    loads = (LoadBody.weight(W),) + ((LoadTipForce((tip_force, 0.0, 0.0)),) if tip_force else ())
    return Scene(RodParams(lam=0.25, eta=1.0), 0.0, loads)


class Column:
    """``F(u, W) = G(q, W)`` and its derivatives for the libraries, with counts of the work done.

    ``evals`` counts force evaluations (one launch for both rods), ``products`` stiffness products
    (``dense`` counts ``3N`` each, as ``Stiffness.products`` does, per state of the pair).
    """

    def __init__(self, n: int, tip_force: float = TIP_FORCE):
        self.n, self.size, self.tip_force = n, 3 * n, tip_force
        self.model = RodModel.build([scene(0.0, tip_force), scene(1.0, tip_force)], n)
        self.evaluator = Evaluator(self.model)
        self.u0 = RodState.straight(scene(0.0, tip_force), n).q.reshape(-1).copy()
        self._op = Stiffness(self.model, np.stack([self.u0.reshape(n, 3)] * 2))
        self._op_at = None
        self.diagonal = self._op.diagonal[0].reshape(-1).copy()  # D, the same for both rods
        self.reset()

    def reset(self, seconds: float | None = None):
        """Zero the counts; with ``seconds``, every later evaluation past that much wall time from now
        raises ``OutOfTime`` (how a run inside a library is cut short)."""
        self.evals = 0
        self._op.products = 0
        self.deadline = None if seconds is None else time.perf_counter() + seconds

    @property
    def products(self) -> int:
        return self._op.products

    def _pair(self, u):
        q = np.asarray(u, dtype=float).reshape(self.n, 3)
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise OutOfTime(f"past the time limit after {self.evals} evaluations")
        self.evals += 1
        return self.evaluator(np.stack([q, q]))[0]

    def G(self, u, W):
        g = self._pair(u)
        return (g[0] + W * (g[1] - g[0])).reshape(-1)

    def dG_dW(self, u):
        g = self._pair(u)
        return (g[1] - g[0]).reshape(-1)

    def _linearise(self, u):
        u = np.asarray(u, dtype=float).reshape(-1)
        if self._op_at is None or not np.array_equal(self._op_at, u):
            self._op.update(np.stack([u.reshape(self.n, 3)] * 2))
            self._op_at = u.copy()
        return self._op

    def K_matvec(self, u, W, v):
        """``K(u, W) v`` (``K = -dG/du``): one launch for both rods."""
        op = self._linearise(u)
        kv = op.matvec(np.stack([np.reshape(v, (self.n, 3))] * 2))
        return (kv[0] + W * (kv[1] - kv[0])).reshape(-1)

    def dG_du_dense(self, u, W):
        """``dG/du = -K(u, W)`` as a dense ``(3N, 3N)`` matrix."""
        K = self._linearise(u).dense()
        return -(K[0] + W * (K[1] - K[0]))

    def solve_dG_du(self, u, W, rhs, rtol=1e-12):
        """``x`` with ``dG/du x = rhs``, matrix-free: GMRES on ``K`` preconditioned by ``D``."""
        from scipy.sparse.linalg import LinearOperator, gmres

        m = self.size
        A = LinearOperator((m, m), matvec=lambda v: self.K_matvec(u, W, v))
        M = LinearOperator((m, m), matvec=lambda v: v / self.diagonal)
        x, info = gmres(A, -np.asarray(rhs, dtype=float), M=M, rtol=rtol, atol=0.0, restart=min(m, 100),
                        maxiter=20)
        if info != 0:
            raise RuntimeError(f"GMRES did not converge (info {info})")
        return x

    def tip(self, u):
        q = np.asarray(u, dtype=float).reshape(1, self.n, 3)
        x, _ = geometry(self.model, q, rods=[0])
        return x[0, -1].copy()

    def warm_up(self):
        """Compile and touch every kernel before any clock starts."""
        u = self.u0 + 1e-3
        self.G(u, -1.0)
        self.K_matvec(u, -1.0, np.ones(self.size))
        self.dG_du_dense(u, -1.0)
        self.tip(u)
        self._op_at = None
        self.reset()


class Skip(Exception):
    """The library cannot be run here; the message says why."""


class OutOfTime(Exception):
    """A run went past ``--time-limit``."""


# --- metadata -------------------------------------------------------------------------------------

def dist_info(dist: str) -> tuple[str, str]:
    """(version, licence) of an installed distribution, from its metadata."""
    try:
        meta = md.metadata(dist)
    except md.PackageNotFoundError:
        return "-", "-"
    lic = meta.get("License-Expression")
    if not lic:
        classifiers = [c.split("::")[-1].strip() for c in meta.get_all("Classifier") or []
                       if c.startswith("License ::")]
        lic = classifiers[0] if classifiers else (meta.get("License") or "?").splitlines()[0].strip()
    lic = lic.replace(" License", "").replace("LicenseRef-", "")
    return meta["Version"], lic


def import_library(module: str, dist: str):
    try:
        md.version(dist)
    except md.PackageNotFoundError:
        raise Skip(f"not installed (pip install {dist})") from None
    try:
        return importlib.import_module(module)
    except Exception as e:  # noqa: BLE001 - any failure to import is the finding
        msg = " ".join(str(e).split()) or type(e).__name__
        raise Skip(f"installed but does not import: {type(e).__name__}: {msg}") from None


# --- the three libraries --------------------------------------------------------------------------
# Each runner continues from (u0, W = 0) towards ``w_end``, appending the branch points it accepts
# to ``Ws`` and ``us`` as it goes (so a run that fails part-way still shows how far it got), and
# returns a note. Settings are the libraries' defaults except where a comment says otherwise.

def run_pacopy(col: Column, Ws: list, us: list, w_end: float = W_END, **_):
    """pacopy's Euler-Newton pseudo-arclength continuation in ``lmbda = -W`` (it starts towards
    increasing ``lmbda``), with a matrix-free ``jacobian_solver``. Written to the API of pacopy's
    README and type stubs; not run by the author (the PyPI wheels need a licence to import)."""
    pacopy = import_library("pacopy", "pacopy")

    class Problem:
        def inner(self, a, b):
            return float(np.dot(a, b))

        def norm2_r(self, a):
            return float(np.dot(a, a))

        def f(self, u, lmbda):
            return col.G(u, -lmbda)

        def df_dlmbda(self, u, lmbda):
            return -col.dG_dW(u)

        def jacobian_solver(self, u, lmbda, rhs):
            return col.solve_dG_du(u, -lmbda, rhs)

    class Done(Exception):
        pass

    def callback(k, lmbda, sol):
        Ws.append(-float(lmbda))
        us.append(np.array(sol, dtype=float))
        if -lmbda <= w_end:
            raise Done

    try:
        pacopy.euler_newton(Problem(), col.u0.copy(), 0.0, callback, max_steps=2000, verbose=False,
                            newton_tol=1e-10, stepsize0=0.05, stepsize_max=1.0)
    except Done:
        pass
    return "user linear solve: GMRES on K v, D-preconditioned"


def _bice_problem(col: Column, neigs):
    bice = import_library("bice", "bice")

    class RodEquation(bice.Equation):
        def __init__(self):
            super().__init__(shape=(col.size,))
            self.u = col.u0.copy()
            self.W = 0.0

        def rhs(self, u):
            return col.G(u, self.W)

        def jacobian(self, u):
            return col.dG_du_dense(u, self.W)

    problem = bice.Problem()
    eq = RodEquation()
    problem.add_equation(eq)
    problem.continuation_parameter = (eq, "W")
    problem.continuation_stepper.ds = -0.05  # negative: its first tangent points to increasing W
    problem.settings.neigs = neigs
    return problem, eq


def run_bice(col: Column, Ws: list, us: list, w_end: float = W_END, neigs=20, max_steps: int = 5000):
    """bice's ``PseudoArclengthContinuation`` with ``jacobian = -K`` (dense, from ``Stiffness``).
    ``neigs``: eigenvalues computed at every point, its stability and bifurcation detection (20, the
    default: ARPACK in shift-invert about 0; None: all, by a dense solver; 0: none)."""
    problem, eq = _bice_problem(col, neigs)
    Ws.append(0.0)
    us.append(col.u0.copy())
    log = _Captured()
    try:
        with log:
            for _ in range(max_steps):
                problem.continuation_step()
                Ws.append(float(eq.W))
                us.append(problem.u.copy())
                if eq.W <= w_end:
                    break
    finally:
        _bice_retries[0] = log.count("did not converge")
    branch = problem.bifurcation_diagram.active_branch
    n_bif = sum(1 for s in branch.solutions if s.is_bifurcation())
    return f"{n_bif} bifurcation(s) flagged; {_bice_retries[0]} step(s) retried with a smaller ds"


_bice_retries = [0]


def run_pycont(col: Column, Ws: list, us: list, w_end: float = W_END, detection: bool = True,
               n_steps: int = 2000):
    """pycont-lite's ``arclengthContinuation`` towards decreasing W, stopped by ``param_min``;
    ``ds_min, ds_max, ds_0 = 1e-6, 0.5, 0.05``; with its fold, branch-point and stability detection
    on (its defaults) or off."""
    pycont = import_library("pycont", "pycont-lite")
    sp = {"tolerance": 1e-10, "param_min": w_end, "initial_directions": "decrease_p"}
    if not detection:
        sp.update(bifurcation_detection=False, analyze_stability=False)
    result = pycont.arclengthContinuation(lambda u, W: col.G(u, W), col.u0.copy(), 0.0, 1e-6, 0.5, 0.05,
                                          n_steps, solver_parameters=sp, verbosity="off")
    main = result.branches[0]
    Ws.extend(float(w) for w in main.p_path)
    us.extend(np.asarray(main.u_path))
    events = [f"{e.kind} at W = {e.p:.3f}" for e in result.events if e.kind != "SP"]
    return "events: " + (", ".join(events) or "none")


class _Captured:
    """Swallow stdout (bice prints on every retried step), keeping it to count lines in."""

    def __enter__(self):
        import contextlib
        import io

        self.buf = io.StringIO()
        self._cm = contextlib.redirect_stdout(self.buf)
        self._cm.__enter__()
        return self

    def __exit__(self, *exc):
        return self._cm.__exit__(*exc)

    def count(self, text):
        return self.buf.getvalue().count(text)


# label, module, distribution, matrix-free?, runner, options, largest N (None: any)
LIBRARIES = [
    ("pacopy", "pacopy", "pacopy", "yes (user solve hook)", run_pacopy, {}, None),
    ("bice", "bice", "bice", "no (assembled J, sparse LU)", run_bice, {"neigs": 20}, None),
    ("bice, neigs=None", "bice", "bice", "no (assembled J, sparse LU)", run_bice, {"neigs": None}, 50),
    ("bice, neigs=0", "bice", "bice", "no (assembled J, sparse LU)", run_bice, {"neigs": 0}, None),
    ("pycont-lite", "pycont", "pycont-lite", "FD products only", run_pycont, {}, None),
    ("pycont-lite, no detection", "pycont", "pycont-lite", "FD products only", run_pycont,
     {"detection": False}, None),
]


# --- checking a branch against direct solves ------------------------------------------------------

def check_points(Ws) -> list[int]:
    idx = [int(np.argmin(np.abs(Ws - w))) for w in CHECK_W if Ws.min() <= w] + [len(Ws) - 1]
    return sorted(set(idx))


def tip_error(col: Column, Ws, us, tip_force: float = TIP_FORCE) -> tuple[float, list[str]]:
    """Largest distance between the branch's tip and a direct solve's, at the check points."""
    Ws = np.asarray(Ws)
    worst, where = 0.0, []
    for i in check_points(Ws):
        r = solve(scene(float(Ws[i]), tip_force), col.n, tol=1e-10)
        err = float(np.linalg.norm(col.tip(us[i]) - r.tip))
        worst = max(worst, err)
        where.append(f"W = {Ws[i]:.3f}: tip {np.array2string(col.tip(us[i]), precision=5)}, error {err:.1e}")
    return worst, where


def run_all(ns, labels, time_limit):
    rows, details, skipped = [], [], set()
    for label, module, dist, mfree, runner, options, max_n in LIBRARIES:
        if labels and label.split(",")[0] not in labels:
            continue
        version, lic = dist_info(dist)
        for n in ns:
            if dist in skipped:
                break
            if max_n is not None and n > max_n:
                details.append(f"{label}, N = {n}: not run (above N = {max_n}: too slow on this machine)")
                continue
            col = Column(n)
            col.warm_up()
            Ws, us = [], []
            try:
                import_library(module, dist)  # outside the clock: importing pycont takes seconds
                col.reset(time_limit)
                t0 = time.perf_counter()
                note = runner(col, Ws, us, **options)
                status = ""
            except Skip as e:
                rows.append([label, version, lic, mfree] + ["-"] * 7)
                details.append(f"{label}: skipped: {e}")
                skipped.add(dist)
                break
            except Exception as e:  # noqa: BLE001 - a library failing on the problem is a finding
                msg = " ".join(str(e).split())
                note, status = f"failed: {type(e).__name__}: {msg}", " (failed)"
            wall = time.perf_counter() - t0
            evals, prods = col.evals, col.products
            col.reset()
            if not Ws:
                rows.append([label, version, lic, mfree, str(n), "-", "-", str(evals), str(prods),
                             f"{wall:.2f}", "-" + status])
                details.append(f"{label}, N = {n}: {note}")
                continue
            err, where = tip_error(col, Ws, us)
            reached = Ws[-1] <= W_END + 1e-9
            rows.append([label, version, lic, mfree, str(n), str(len(Ws) - 1),
                         f"{Ws[-1]:.3f}" + ("" if reached else status or " (stopped)"), str(evals), str(prods),
                         f"{wall:.2f}", f"{err:.1e}"])
            details.append(f"{label}, N = {n}: {note}\n    " + "\n    ".join(where))
    return rows, details


# --- the perfect column: is the loss of stability at Greenhill's load detected? -------------------

def perfect_pacopy(col, w_end):
    import_library("pacopy", "pacopy")
    raise Skip("no branch-point detection (only converge_onto_zero_eigenvalue, with a user eigensolver)")


def perfect_bice(col, w_end):
    problem, eq = _bice_problem(col, 20)
    problem.settings.always_locate_bifurcations = True
    with _Captured():
        for _ in range(2000):
            problem.continuation_step()
            if eq.W <= w_end:
                break
    found = [s.p for s in problem.bifurcation_diagram.active_branch.solutions if s.is_bifurcation()]
    return [f"BP at W = {w:.4f}" for w in found]


def perfect_pycont(col, w_end):
    pycont = import_library("pycont", "pycont-lite")
    sp = {"tolerance": 1e-10, "param_min": w_end, "initial_directions": "decrease_p"}
    result = pycont.arclengthContinuation(lambda u, W: col.G(u, W), col.u0.copy(), 0.0, 1e-6, 0.5, 0.05, 200,
                                          solver_parameters=sp, verbosity="off")
    return [f"{e.kind} at W = {e.p:.4f}" for e in result.events if e.kind in ("BP", "LP")]


def critical_load(n: int) -> float:
    """The discrete straight column's own critical weight: where the lowest eigenvalue of
    ``D^-1 K`` at the straight rod crosses 0 (``K`` is affine in ``W`` there), by bisection."""
    col = Column(n, tip_force=0.0)
    d = col.diagonal

    def lowest(W):
        return np.linalg.eigvalsh(-col.dG_du_dense(col.u0, W) / np.sqrt(np.outer(d, d)))[0]

    a, b = 0.0, -20.0
    for _ in range(50):
        m = 0.5 * (a + b)
        a, b = (m, b) if lowest(m) > 0 else (a, m)
    return 0.5 * (a + b)


def run_perfect(n, labels, time_limit, w_end=-10.0):
    rows = []
    for label, fn in (("pacopy", perfect_pacopy), ("bice", perfect_bice), ("pycont-lite", perfect_pycont)):
        if labels and label not in labels:
            continue
        col = Column(n, tip_force=0.0)
        col.warm_up()
        t0 = time.perf_counter()
        try:
            import_library({"pycont-lite": "pycont"}.get(label, label), label)
            col.reset(time_limit)
            t0 = time.perf_counter()
            found = fn(col, w_end)
            rows.append([label, str(n), "; ".join(found) or "nothing", f"{time.perf_counter() - t0:.2f}"])
        except Skip as e:
            rows.append([label, str(n), f"skipped: {e}", "-"])
        except Exception as e:  # noqa: BLE001
            rows.append([label, str(n), f"failed: {type(e).__name__}: {' '.join(str(e).split())}",
                         f"{time.perf_counter() - t0:.2f}"])
    return rows


def table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[50, 200], help="rod resolutions (default 50 200)")
    ap.add_argument("--only", nargs="+", choices=["pacopy", "bice", "pycont-lite"], help="run only these")
    ap.add_argument("--time-limit", type=float, default=300.0,
                    help="seconds a run may take before it is cut short (default 300)")
    ap.add_argument("--perfect", action="store_true",
                    help="also: the perfect column, does the library detect its critical load?")
    args = ap.parse_args(argv)

    import warp as wp

    wp.config.quiet = True
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {sys.version.split()[0]}, "
          f"numpy {np.__version__}, warp {wp.__version__}")
    print(f"problem: heavy column lambda = 0.25, eta = 1, tip force ({TIP_FORCE}, 0, 0); W from 0 to {W_END}; "
          f"Greenhill |W| = {GREENHILL}; tip error: against dersim.solve(tol=1e-10) at the points nearest "
          f"W = {', '.join(str(w) for w in CHECK_W)} and the last")
    rows, details = run_all(args.n, args.only, args.time_limit)
    print()
    print(table(["library", "version", "license", "matrix-free?", "N", "points", "last W", "G evals",
                 "K products", "wall [s]", "max tip error"], rows))
    print()
    for d in details:
        print(d)
    if args.perfect:
        n = min(args.n)
        print()
        print(f"perfect column (no tip force), N = {n}, W from 0 to -10: what the library's detection reports "
              f"(the discrete straight rod's own critical load: W = {critical_load(n):.4f}; Greenhill -{GREENHILL})")
        print(table(["library", "N", "reported", "wall [s]"], run_perfect(n, args.only, args.time_limit)))


if __name__ == "__main__":
    main()
