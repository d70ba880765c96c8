"""The BVP reference (``dersim.solvers.bvp``): its accuracy against its tolerance, its reference
equilibria, its self-weight critical loads, and what its analytic Jacobian gains over scipy's own
finite differences.

Run: ``.venv/bin/python benchmarks/bench_bvp.py``. Six scenes: the upright ribbon (the
``flexible-ribbon`` case) at tau0 = 0, 360 and 720 deg, eelgrass, the C3 horizontal cantilever and
a terminal moment on the ribbon at tau0 = 360. For each, ``solve_bvp`` at ``tol = 1e-10`` and at
each tolerance of ``TOLS``: the differences from the 1e-10 solve in ``Mbar``, ``D`` and the tip, and
the default tolerance's equilibrium (mesh, ``Mbar``, ``D``, tip, curvature nodes, frame error, load
steps). Then the flow scenes of ``TIMED`` are solved at the default tolerance ``REPEATS`` times
each with the analytic Jacobian and with scipy's finite differences (``fun_jac=None``), interleaved;
the table gives the best wall times and the best times spent in the Jacobian and in the sparse LU
(scipy's ``splu``), and the share of the finite-difference solve that the analytic Jacobian saves
and that the LU takes. Prints the tables as they are computed and writes them into docs/bvp.md
(between the page's ``bench_bvp`` markers). Takes about 3.5 minutes on 2 cores, most of it the
tol 1e-10 solves of the twisted ribbons (about a minute for tau0 = 720, 25 s for 360).
"""

from __future__ import annotations

import inspect
import time
from collections import defaultdict
from contextlib import ExitStack
from unittest import mock

import numpy as np
import scipy.integrate._bvp as scipy_bvp
from _docs import DOCS, machine, replace_block, write_doc

from dersim.cases import get_case
from dersim.loads import LoadAero, LoadBody, LoadTipMoment
from dersim.scene import Scene
from dersim.solvers import bvp
from dersim.solvers.bvp import critical_weight_bvp, solve_bvp

TOLS = (1e-6, 1e-7, 1e-8, 1e-9)
REF_TOL = 1e-10
DEFAULT_TOL = inspect.signature(solve_bvp).parameters["tol"].default
TIMED = ("upright ribbon, tau0 = 360", "upright ribbon, tau0 = 720", "eelgrass")
REPEATS = 7
TIP_MOMENT = (0.0, 1.2, 0.0)
PAGE = "bvp.md"


def scenes() -> dict[str, tuple[str, Scene]]:
    """name -> (the longer label of the reference table, the scene)."""
    ribbon, eel, c3 = get_case("flexible-ribbon"), get_case("eelgrass"), get_case("C3")
    out = {}
    for twist in (0, 360, 720):
        label = f"upright ribbon tau0 = {twist}" + (f" (W {ribbon.W:g}, C_Y {ribbon.cauchy:g})" if twist == 0 else "")
        out[f"upright ribbon, tau0 = {twist}"] = (label, ribbon.scene(twist_deg=twist))
    out["eelgrass"] = (f"eelgrass (lam {eel.lam:g}, eta {eel.eta:g}, W {eel.W:+g}, C_Y {eel.cauchy:g})", eel.scene())
    # Table 1's specimen C3 clamped horizontally: its weight along -e_X, as in Fig. 2a.
    out["C3 horizontal cantilever"] = (
        f"C3 cantilever (lam {c3.lam:g}, eta {c3.eta:g}, {c3.twist_deg:g} deg, f = ({-c3.W:.6g}, 0, 0))",
        Scene(c3.rod(), 0.0, (LoadBody((-c3.W, 0.0, 0.0)),)))
    out["terminal moment, tau0 = 360"] = (
        f"terminal moment {TIP_MOMENT[1]:g} e_Y, ribbon tau0 = 360",
        Scene(ribbon.rod(twist_deg=360), 0.0, (LoadTipMoment(TIP_MOMENT),)))
    return out


def mbar_is_exact(scene: Scene) -> bool:
    """Only a terminal moment: then ``m`` is constant, so ``Mbar`` is fixed by global balance."""
    return bool(scene.loads) and all(isinstance(load, LoadTipMoment) for load in scene.loads)


def has_flow(scene: Scene) -> bool:
    return scene.load(LoadAero) is not None


def sci(x: float) -> str:
    """One significant digit, the exponent without a leading zero: ``1e-9``, ``5e-10``."""
    return f"{x:.0e}".replace("e-0", "e-").replace("e+0", "e+")


def diff_text(d: float) -> str:
    return "0" if d == 0.0 else sci(d)


def accuracy_cell(scene: Scene, r, ref) -> str:
    if not r.converged:
        return "failed"
    if not ref.converged:
        return f"no reference (tol {REF_TOL:g} failed)"
    mbar = "exact" if mbar_is_exact(scene) else diff_text(abs(r.root_bending_moment - ref.root_bending_moment)
                                                         / abs(ref.root_bending_moment))
    drag = diff_text(abs(r.drag - ref.drag) / abs(ref.drag)) if has_flow(scene) else "-"
    tip = diff_text(float(np.max(np.abs(r.tip - ref.tip))))
    return f"{mbar} / {drag} / {tip}"


def coordinate(v: float) -> str:
    return "0" if v == 0.0 else f"{v:.8f}"


def node_text(x: float) -> str:
    """Two decimals, three where the node needs them (the output grid's step is 0.005)."""
    if x == 0.0:
        return "0"
    text = f"{x:.2f}"
    return text if abs(float(text) - x) < 1e-9 else f"{x:.3f}"


def equilibrium_row(label: str, scene: Scene, r) -> str:
    if not r.converged:
        return f"| {label} | failed: {r.reason} | | | | | | |"
    drag = f"{r.drag:.10f}" if has_flow(scene) else "0"
    tip = ", ".join(coordinate(v) for v in r.tip)
    nodes = ", ".join(node_text(x) for x in r.curvature_nodes) or "none"
    return (f"| {label} | {r.n} | {r.root_bending_moment:.10f} | {drag} | ({tip}) | {nodes} | "
            f"{sci(r.bvp.frame_error)} | {len(r.bvp.steps)} |")


def timed(owner, name: str, clock: defaultdict):
    """Patch ``owner.name`` with a wrapper that adds its wall time to ``clock[name]``."""
    inner = getattr(owner, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            clock[name] += time.perf_counter() - t0

    return mock.patch.object(owner, name, wrapper)


def timed_solve(scene: Scene, analytic: bool):
    """One ``solve_bvp`` at the default tolerance: (result, wall, Jacobian time, LU time).

    Without the analytic Jacobian, ``fun_jac`` is None and scipy estimates ``d rhs / d y`` by
    forward differences (``scipy.integrate._bvp.estimate_fun_jac``); ``bc_jac`` stays analytic.
    """
    clock = defaultdict(float)
    with ExitStack() as stack:
        if analytic:
            stack.enter_context(timed(bvp._RodBVP, "jac", clock))
        else:
            stack.enter_context(mock.patch.object(bvp._RodBVP, "jac", None))
            stack.enter_context(timed(scipy_bvp, "estimate_fun_jac", clock))
        stack.enter_context(timed(scipy_bvp, "splu", clock))
        t0 = time.perf_counter()
        r = solve_bvp(scene, tol=DEFAULT_TOL)
        wall = time.perf_counter() - t0
    return r, wall, clock["jac"] + clock["estimate_fun_jac"], clock["splu"]


def jacobian_row(name: str, scene: Scene) -> str:
    runs = {True: [], False: []}
    for _ in range(REPEATS):
        for analytic in (True, False):
            runs[analytic].append(timed_solve(scene, analytic))
    # Best of the repeats: the machine's load only ever adds time.
    (wall_an, jac_an, lu_an), (wall_fd, jac_fd, lu_fd) = ([min(run[i] for run in runs[a]) for i in (1, 2, 3)]
                                                          for a in (True, False))
    an, fd = runs[True][0][0], runs[False][0][0]
    apart = abs(an.root_bending_moment - fd.root_bending_moment) / abs(an.root_bending_moment)
    return (f"| {name} | {an.n} / {fd.n} | {an.iterations} / {fd.iterations} | {diff_text(apart)} | "
            f"{wall_an:.2f} | {wall_fd:.2f} | {wall_fd / wall_an:.2f} | {jac_an:.2f} / {jac_fd:.2f} | "
            f"{lu_an:.2f} / {lu_fd:.2f} | {100 * (jac_fd - jac_an) / wall_fd:.0f} % | {100 * lu_fd / wall_fd:.0f} % |")


BUCKLING_LAMS = (0.0022, 0.032, 0.16, 0.5, 1.0)
BUCKLING_TWISTS = (0.0, 90.0, 180.0, 360.0, 720.0)
# Rods whose critical weight is checked against a fixed 400-point collocation (lam, tau0 in deg).
BUCKLING_CHECKED = ((0.0022, 0.0), (0.0022, 360.0), (0.0022, 720.0), (0.16, 180.0), (0.5, 90.0))
BUCKLING_POINTS = 400


def buckling_lines() -> list[str]:
    """``critical_weight_bvp`` over ``BUCKLING_LAMS`` x ``BUCKLING_TWISTS`` (``|W_cr|`` and ``L_r``
    against the same ``lambda`` untwisted), Greenhill's constant against ``(9/4) j^2``, and the
    returned value against a fixed ``BUCKLING_POINTS``-point collocation."""
    from dersim.buckling import greenhill_sequence
    from dersim.params import RodParams

    def w_cr(lam, tw):
        return critical_weight_bvp(RodParams(lam=lam, eta=0.675, twist_deg=tw))

    greenhill, exact = w_cr(0.0022, 0.0), float(greenhill_sequence(1)[0])
    apart = max(abs(w_cr(lam, tw) - bvp._buckling_eigenvalue(RodParams(lam=lam, eta=0.675, twist_deg=tw), 0.0,
                                                             BUCKLING_POINTS)) / w_cr(lam, tw)
                for lam, tw in BUCKLING_CHECKED)
    checked = ", ".join(f"lambda = {lam:g} at {tw:g} deg" for lam, tw in BUCKLING_CHECKED)
    lines = [f"Greenhill: `critical_weight_bvp` gives {greenhill:.12f} for the untwisted rod, against "
             f"`(9/4) j^2 = {exact:.12f}` (relative difference {abs(greenhill - exact) / exact:.1e}). Against a "
             f"{BUCKLING_POINTS}-point collocation the value returned differs by at most {apart:.1e} relative ({checked}).",
             "Values are `|W_cr|`, with `L_r = (W_cr/W_cr,0)^(1/3)` in brackets:", "",
             "| lam | " + " | ".join(f"{tw:g} deg" for tw in BUCKLING_TWISTS) + " |",
             "|---|" + "---|" * len(BUCKLING_TWISTS)]
    for lam in BUCKLING_LAMS:
        base = w_cr(lam, 0.0)
        lines.append(f"| {lam:g} | " + " | ".join(f"{w:.4f} ({(w / base) ** (1 / 3):.4f})"
                                                   for w in (w_cr(lam, tw) for tw in BUCKLING_TWISTS)) + " |")
    return lines


def main():
    t_start = time.perf_counter()
    where = f"Computed on {machine()} by `benchmarks/bench_bvp.py`:"
    cases = scenes()
    columns = [f"tol {sci(t)}" + (" (default)" if t == DEFAULT_TOL else "") for t in TOLS]
    accuracy = ["| scene | " + " | ".join(columns) + " |", "|---|" + "---|" * len(TOLS)]
    equilibria = ["| scene | mesh nodes | Mbar | D | tip | k_t nodes | frame error | load steps |",
                  "|---|---|---|---|---|---|---|---|"]
    print("\n".join(accuracy), flush=True)
    defaults = {}
    for name, (label, scene) in cases.items():
        ref = solve_bvp(scene, tol=REF_TOL)
        results = {tol: solve_bvp(scene, tol=tol) for tol in TOLS}
        accuracy.append(f"| {name} | " + " | ".join(accuracy_cell(scene, results[t], ref) for t in TOLS) + " |")
        defaults[name] = results[DEFAULT_TOL]
        print(accuracy[-1], flush=True)
    print(flush=True)
    print("\n".join(equilibria), flush=True)
    for name, (label, scene) in cases.items():
        equilibria.append(equilibrium_row(label, scene, defaults[name]))
        print(equilibria[-1], flush=True)
    print(flush=True)
    jacobian = ["| scene | mesh nodes | Newton solves | Mbar apart | analytic [s] | finite differences [s] | "
                "ratio | Jacobian [s] | LU [s] | Jacobian saving | LU share |",
                "|---|---|---|---|---|---|---|---|---|---|---|"]
    print("\n".join(jacobian), flush=True)
    for name in TIMED:
        jacobian.append(jacobian_row(name, cases[name][1]))
        print(jacobian[-1], flush=True)
    buckling = buckling_lines()
    print("\n".join(buckling), flush=True)
    page = (DOCS / PAGE).read_text()
    for key, lines in (("accuracy", accuracy), ("buckling", buckling), ("equilibria", equilibria),
                       ("jacobian", jacobian)):
        page = replace_block(page, f"bench_bvp {key}", [where, "", *lines])
    write_doc(PAGE, page)
    print(f"\nwrote docs/{PAGE} in {time.perf_counter() - t_start:.0f} s", flush=True)


if __name__ == "__main__":
    main()
