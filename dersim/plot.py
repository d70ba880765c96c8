"""Pictures of what a sweep holds (``dersim plot FILE.csv ...``), with matplotlib (a dependency).

Three kinds, each readable without the CSV (axes with units, the fixed parameters in the title,
the rows left out in a footnote):

* ``extreme`` (the paper's Fig. 5): a quantity maximised (or minimised) over one axis, against
  another, one curve per case and per value of every other axis that varies;
* ``heatmap``: a quantity over two axes;
* ``rose`` (the paper's Fig. 3a/b): a quantity against ``psi0`` in polar form, one curve per value
  of another axis (the twist by default);
* ``branch``: a ``dersim branch`` CSV, a quantity against the continued parameter, one curve per
  branch, solid where stable and dashed where not, folds (LP) and branch points (BP) marked.

Rows that did not converge are left out and counted. An axis other than those plotted that varies
must be fixed with ``at`` (``--at cauchy=30``) for a heat map or a rose; the error says which.
"""

from __future__ import annotations

import csv
import json
import math
import os
import textwrap
from collections import defaultdict
from pathlib import Path

import numpy as np

__all__ = ["read_rows", "plot_sweep", "extreme_curves", "KINDS", "QUANTITIES", "LABELS"]

KINDS = ("extreme", "heatmap", "rose", "branch")
AXIS_COLUMNS = ("twist_deg", "psi0_deg", "cauchy", "W", "lam", "eta")
QUANTITIES = ("Mbar", "D", "tip_x", "tip_y", "tip_z", "error_estimate", "iterations")
LABELS = {
    "twist_deg": "natural twist tau0 [deg]",
    "psi0_deg": "root incidence psi0 [deg]",
    "cauchy": "Cauchy number C_Y = rho U^2 L^3 d / (2 (EI)_y) [-]",
    "W": "weight W = m g L^2 / (EI)_y [-]",
    "lam": "lambda = (EI)_y / (EI)_x [-]",
    "eta": "eta = (EI)_y / GJ [-]",
    "Mbar": "root bending moment Mbar = M(0) L / (EI)_y [-]",
    "D": "drag D L^2 / (EI)_y [-]",
    "tip_x": "tip X / L [-]",
    "tip_y": "tip Y / L [-]",
    "tip_z": "tip Z / L [-]",
    "error_estimate": "estimated relative error of Mbar and D [-]",
    "iterations": "solver iterations",
}
SHORT = {"twist_deg": "tau0", "psi0_deg": "psi0", "cauchy": "C_Y", "W": "W", "lam": "lambda", "eta": "eta"}


def read_rows(paths) -> tuple[list[dict], list[str]]:
    """The rows of one or more sweep CSVs (each a ``dict`` of strings), and notes about each file's
    settings (its scene options beyond the columns: section, lift, profile)."""
    rows, notes = [], []
    for path in paths:
        path = Path(path)
        try:
            with open(path, newline="") as fh:
                reader = csv.DictReader(fh)
                got = [r for r in reader if r.get("Mbar")]
                header = reader.fieldnames or []
        except OSError as exc:
            raise ValueError(f"sweep file {str(path)!r} cannot be read: {exc.strerror or exc}") from None
        missing = [c for c in ("case", *AXIS_COLUMNS, "Mbar", "converged") if c not in header]
        if missing:
            raise ValueError(f"{str(path)!r} is not a dersim sweep file (no column {missing[0]!r})")
        rows += got
        settings = Path(str(path) + ".settings.json")
        if settings.exists():
            scene = json.loads(settings.read_text()).get("scene", {})
            extra = [f"{k} = {v}" for k, v in scene.items() if k in ("section", "lift")]
            if "profile" in scene:
                extra.append(f"profile {scene['profile'].get('source', '')}")
            if extra:
                notes.append(", ".join(extra))
    if not rows:
        raise ValueError("the sweep files hold no rows")
    return rows, notes


def _value(row, name):
    text = row.get(name, "")
    return float(text) if text not in ("", None) else math.nan


def _varying(rows, names):
    return [n for n in names if len({r[n] for r in rows}) > 1]


def _select(rows, at: dict):
    for name, value in at.items():
        if name not in AXIS_COLUMNS + ("case",):
            raise ValueError(f"--at names an axis ({', '.join(AXIS_COLUMNS)}) or case, got {name!r}")
        if name == "case":
            rows = [r for r in rows if r["case"] == value]
        else:
            try:
                target = float(value)
            except ValueError:
                raise ValueError(f"--at {name}=VALUE needs a number, got {value!r}") from None
            rows = [r for r in rows if math.isclose(float(r[name]), target, rel_tol=1e-9, abs_tol=1e-12)]
        if not rows:
            raise ValueError(f"no row has {name} = {value}")
    return rows


def _fixed_text(rows, plotted) -> str:
    parts = []
    for name in ("case",) + AXIS_COLUMNS + ("n", "method", "accuracy"):
        if name in plotted or name not in rows[0]:
            continue
        values = {r[name] for r in rows}
        if len(values) == 1 and next(iter(values)) != "":
            parts.append(f"{SHORT.get(name, name)} = {next(iter(values))}")
    return ", ".join(parts)


def _curve_label(key, names):
    return ", ".join(f"{SHORT.get(n, n) if n != 'case' else ''}{'' if n == 'case' else ' = '}{v}"
                     for n, v in zip(names, key)).strip(", ")


def plot_sweep(paths, out, *, kind: str = "extreme", quantity: str = "Mbar", x: str | None = None,
               y: str | None = None, over: str | None = None, minimum: bool = False, by: str | None = None,
               at: dict | None = None, title: str | None = None) -> Path:
    """Draw the sweep(s) in ``paths`` to ``out`` (``.png`` or ``.svg``); returns the path.

    ``extreme``: ``quantity`` maximised (``minimum``: minimised) over ``over`` (default
    ``psi0_deg``), against ``x`` (default ``twist_deg``), a curve per value of ``by`` (default:
    of every other axis that varies). ``heatmap``: ``quantity`` over ``x`` and ``y`` (default
    ``twist_deg``, ``psi0_deg``). ``rose``: ``quantity`` against ``psi0`` in polar form, a curve
    per value of ``by`` (default ``twist_deg``). ``at`` fixes other axes (``{"cauchy": 30}``).
    Each kind takes only its own axes (``ROLES``), and they must differ.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        matplotlib.rcParams["svg.fonttype"] = "none"  # an SVG keeps its words as text
        import matplotlib.pyplot as plt
    except ImportError:
        # matplotlib is a dependency of dersim (and of PyVista): only a damaged environment lacks it.
        raise ValueError("dersim plot needs matplotlib, a dependency of dersim missing from this environment: "
                         "pip install matplotlib (or reinstall dersim)") from None
    if kind not in KINDS:
        raise ValueError(f"--kind must be one of {list(KINDS)}, got {kind!r}")
    x, y, over, by = check_roles(kind, x=x, y=y, over=over, by=by, minimum=minimum)
    if kind == "branch":
        return plot_branch(paths, out, quantity=quantity, title=title, plt=plt)
    if quantity not in QUANTITIES:
        raise ValueError(f"--quantity must be one of {list(QUANTITIES)}, got {quantity!r}")
    out = _picture_path(out)
    rows, notes = read_rows(paths)
    notes = list(dict.fromkeys(notes))  # the files' settings, each distinct one once
    rows = _select(rows, at or {})
    good = [r for r in rows if r["converged"] == "True" and math.isfinite(_value(r, quantity))]
    left_out = len(rows) - len(good)
    if not good:
        raise ValueError(f"no converged row with a {quantity} to plot")
    fig = {"extreme": _extreme, "heatmap": _heatmap, "rose": _rose}[kind](
        plt, good, quantity=quantity, x=x, y=y, over=over, minimum=minimum, by=by)
    footer = [f"{len(good)} equilibria from {len(paths)} file(s)"]
    if left_out:
        footer.append(f"{left_out} rows left out (not converged)")
    footer += notes
    lines = textwrap.wrap("; ".join(footer), width=int(14 * fig.get_figwidth()))
    fig.text(0.01, 0.005, "\n".join(lines), fontsize=7, color="0.35", ha="left", va="bottom")
    bottom = 0.012 + 0.022 * len(lines)
    top = 1.0
    if title:
        fig.suptitle(title, fontsize=11)
        top = 0.93
    fig.tight_layout(rect=(0, bottom, 1, top))
    return _save(plt, fig, out)


PICTURE = {"extreme": "an extreme picture", "heatmap": "a heat map", "rose": "a rose", "branch": "a branch picture"}
# The axes each kind of picture reads, with their defaults (None: none unless given). ``by`` may
# also be the case.
ROLES = {"extreme": {"x": "twist_deg", "over": "psi0_deg", "by": None, "minimum": False},
         "heatmap": {"x": "twist_deg", "y": "psi0_deg"},
         "rose": {"by": "twist_deg"}, "branch": {}}


def check_roles(kind: str, *, x=None, y=None, over=None, by=None, minimum=False) -> tuple:
    """``(x, y, over, by)`` of a ``kind`` picture, the defaults filled in; ``ValueError`` for an
    axis the kind does not read, one that is not a sweep's axis, or one given two roles."""
    given = {"x": x, "y": y, "over": over, "by": by, "minimum": minimum or None}
    roles = ROLES[kind]
    flag = lambda name: "--min" if name == "minimum" else f"--{name}"  # noqa: E731
    for name, value in given.items():
        if value is not None and name not in roles:
            takes = ", ".join(flag(r) for r in roles) or "none of --x, --y, --over, --by, --min"
            raise ValueError(f"{flag(name)} is not read by {PICTURE[kind]} (it takes {takes})")
    axes = {name: given[name] if given[name] is not None else default for name, default in roles.items()
            if name != "minimum"}
    if kind == "rose" and axes["by"] == "psi0_deg":
        raise ValueError("--by psi0_deg is the rose's angle; give the axis whose values make the curves")
    for name, value in axes.items():
        valid = ("case",) + AXIS_COLUMNS if name == "by" else AXIS_COLUMNS
        if value is not None and value not in valid:
            raise ValueError(f"--{name} must be one of {list(valid)}, got {value!r}")
    used = [(name, value) for name, value in axes.items() if value is not None]
    said = lambda name: f"--{name}" + ("" if given[name] is not None else " (by default)")  # noqa: E731
    for k, (name, value) in enumerate(used):
        for other, value2 in used[:k]:
            if value == value2:
                raise ValueError(f"{said(other)} and {said(name)} both name {value}; {PICTURE[kind]} needs a "
                                 "different axis for each")
    return axes.get("x"), axes.get("y"), axes.get("over"), axes.get("by")


def _check_axis(name, rows, what):
    if name not in AXIS_COLUMNS:
        raise ValueError(f"--{what} must be one of {list(AXIS_COLUMNS)}, got {name!r}")
    if len({r[name] for r in rows}) < 2:
        raise ValueError(f"--{what} {name} has one value in the sweep; nothing to plot against it")


def extreme_curves(rows, *, quantity: str = "Mbar", x: str = "twist_deg", over: str = "psi0_deg",
                   minimum: bool = False, by: str | None = None) -> dict:
    """What the ``extreme`` picture draws: ``{label: (xs, ys, at)}`` with ``ys`` the largest (or
    smallest) ``quantity`` over ``over`` at each ``x`` and ``at`` the ``over`` value where it is, one
    curve per case and per value of every other axis that varies (or of ``by``)."""
    _check_axis(x, rows, "x")
    _check_axis(over, rows, "over")
    curves = _curve_axes(rows, x, over, by)
    groups = defaultdict(lambda: defaultdict(list))
    for r in rows:
        groups[tuple(r[n] for n in curves)][_value(r, x)].append((_value(r, quantity), _value(r, over)))
    pick = min if minimum else max
    out = {}
    for key in sorted(groups, key=lambda k: [float(v) if _isnum(v) else v for v in k]):
        xs = sorted(groups[key])
        best = [pick(groups[key][v]) for v in xs]
        out[_curve_label(key, curves)] = (xs, [b[0] for b in best], [b[1] for b in best])
    return out


def _curve_axes(rows, x, over, by):
    """The columns that tell the curves of an ``extreme`` picture apart: ``by``, or every other
    axis that varies. With ``by``, another axis that varies would be folded into the extreme
    unsaid, so it is refused."""
    if by is not None:
        rest = _varying(rows, [n for n in ("case",) + AXIS_COLUMNS if n not in (x, over, by)])
        if rest:
            raise ValueError(f"--by {by} draws a curve per {by}; {rest[0]} varies too: fix it with --at "
                             f"{rest[0]}=VALUE, or leave out --by for a curve per value of each")
        return [by]
    return _varying(rows, [n for n in ("case",) + AXIS_COLUMNS if n not in (x, over)])


def _extreme(plt, rows, *, quantity, x, over, minimum, by, **_):
    curves = extreme_curves(rows, quantity=quantity, x=x, over=over, minimum=minimum, by=by)
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    for label, (xs, ys, _) in curves.items():
        ax.plot(xs, ys, "o-", ms=3, label=label or None)
    word = "smallest" if minimum else "largest"
    ax.set_xlabel(LABELS[x])
    ax.set_ylabel(f"{LABELS[quantity]}\n({word} over {SHORT[over]})")
    ax.grid(alpha=0.3)
    if any(curves):
        ax.legend(fontsize=8)
    fixed = _fixed_text(rows, (x, over, *_curve_axes(rows, x, over, by)))
    ax.set_title(f"{'min' if minimum else 'max'} over {SHORT[over]} of {quantity}" + (f"  ({fixed})" if fixed else ""),
                 fontsize=9)
    return fig


def _isnum(v):
    try:
        float(v)
        return True
    except ValueError:
        return False


def _heatmap(plt, rows, *, quantity, x, y, **_):
    _check_axis(x, rows, "x")
    _check_axis(y, rows, "y")
    rest = _varying(rows, [n for n in ("case",) + AXIS_COLUMNS if n not in (x, y)])
    if rest:
        raise ValueError(f"a heat map shows two axes; {rest[0]} varies too: fix it with --at {rest[0]}=VALUE")
    xs = sorted({_value(r, x) for r in rows})
    ys = sorted({_value(r, y) for r in rows})
    grid = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        grid[ys.index(_value(r, y)), xs.index(_value(r, x))] = _value(r, quantity)
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    mesh = ax.pcolormesh(_edges(xs), _edges(ys), grid, cmap="viridis", shading="flat")
    bar = fig.colorbar(mesh, ax=ax)
    bar.set_label(LABELS[quantity], fontsize=8)
    ax.set_xlabel(LABELS[x])
    ax.set_ylabel(LABELS[y])
    fixed = _fixed_text(rows, (x, y))
    ax.set_title(f"{quantity}" + (f"  ({fixed})" if fixed else ""), fontsize=9)
    return fig


def _edges(values):
    v = np.asarray(values, dtype=float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _rose(plt, rows, *, quantity, by, **_):
    _check_axis("psi0_deg", rows, "x")
    rest = _varying(rows, [n for n in ("case",) + AXIS_COLUMNS if n not in ("psi0_deg", by)])
    if rest:
        raise ValueError(f"a rose shows psi0 and one more axis ({by}); {rest[0]} varies too: fix it with "
                         f"--at {rest[0]}=VALUE")
    groups = defaultdict(list)
    for r in rows:
        groups[r[by]].append((_value(r, "psi0_deg"), _value(r, quantity)))
    fig = plt.figure(figsize=(7.8, 6.0))
    ax = fig.add_subplot(projection="polar")
    for key in sorted(groups, key=lambda k: float(k) if _isnum(k) else k):
        pts = sorted(groups[key])
        ang = [p for p, _ in pts]
        val = [v for _, v in pts]
        if len(ang) > 2 and abs(ang[-1] + (ang[1] - ang[0]) - ang[0] - 360.0) < 1e-6:
            ang, val = ang + [ang[0] + 360.0], val + [val[0]]  # close a full turn
        ax.plot(np.radians(ang), val, "o-", ms=2.5, label=f"{SHORT.get(by, by)} = {key}")
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.12, 0.5))
    fixed = _fixed_text(rows, ("psi0_deg", by))
    ax.set_title(f"{LABELS[quantity]} against psi0 [deg]" + (f"\n({fixed})" if fixed else ""), fontsize=9, pad=18)
    return fig


BRANCH_QUANTITIES = ("Mbar", "D", "tip_x", "tip_y", "tip_z", "lowest_eigenvalue")
BRANCH_LABELS = {**LABELS, "lowest_eigenvalue": "lowest eigenvalue of D^-1/2 K D^-1/2 [-]",
                 "tip_force_x": "tip force P_X L^2 / (EI)_y [-]", "tip_force_y": "tip force P_Y L^2 / (EI)_y [-]",
                 "tip_force_z": "tip force P_Z L^2 / (EI)_y [-]", "moment_x": "tip moment M_X L / (EI)_y [-]",
                 "moment_y": "tip moment M_Y L / (EI)_y [-]", "moment_z": "tip moment M_Z L / (EI)_y [-]"}


def read_branch(paths):
    """The rows of ``dersim branch`` CSVs and the parameter they were continued in."""
    rows, params = [], set()
    for path in paths:
        try:
            with open(path, newline="") as fh:
                reader = csv.DictReader(fh)
                header = reader.fieldnames or []
                got = list(reader)
        except OSError as exc:
            raise ValueError(f"branch file {str(path)!r} cannot be read: {exc.strerror or exc}") from None
        if header[:3] != ["branch", "index", "label"] or len(header) < 5:
            raise ValueError(f"{str(path)!r} is not a dersim branch file (its columns start {header[:3]})")
        params.add(header[3])
        rows += [dict(r, _file=str(path)) for r in got]
    if len(params) != 1:
        raise ValueError(f"the branch files were continued in different parameters: {sorted(params)}")
    if not rows:
        raise ValueError("the branch files hold no points")
    return rows, params.pop()


def plot_branch(paths, out, *, quantity: str = "Mbar", title: str | None = None, plt=None) -> Path:
    """A bifurcation diagram: ``quantity`` against the parameter of ``dersim branch`` CSVs."""
    if quantity not in BRANCH_QUANTITIES:
        raise ValueError(f"--quantity must be one of {list(BRANCH_QUANTITIES)} for a branch, got {quantity!r}")
    out = _picture_path(out)
    rows, param = read_branch(paths)
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    curves = defaultdict(list)
    for r in rows:
        curves[(r["_file"], r["branch"])].append(r)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (key, pts) in enumerate(curves.items()):
        pts.sort(key=lambda r: int(r["index"]))
        x = np.array([_value(r, param) for r in pts])
        y = np.array([_value(r, quantity) for r in pts])
        stable = [r["stable"] for r in pts]
        color = colors[k % len(colors)]
        start = 0
        for i in range(1, len(pts) + 1):
            if i == len(pts) or stable[i] != stable[start]:
                seg = slice(start, min(i + 1, len(pts)))
                style = {"1": "-", "0": "--"}.get(stable[start], ":")
                ax.plot(x[seg], y[seg], style, color=color, lw=1.6,
                        label=f"branch {key[1]}" if start == 0 else None)
                start = i
        for r, xi, yi in zip(pts, x, y):
            if r["label"].startswith(("LP", "BP")):
                marker = "^" if r["label"].startswith("LP") else "s"
                ax.plot([xi], [yi], marker, color="k", ms=6)
                ax.annotate(r["label"], (xi, yi), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlabel(BRANCH_LABELS.get(param, param))
    ax.set_ylabel(BRANCH_LABELS.get(quantity, quantity))
    from matplotlib.lines import Line2D

    handles, labels = ax.get_legend_handles_labels()
    handles += [Line2D([], [], ls="-", color="0.3"), Line2D([], [], ls="--", color="0.3"),
                Line2D([], [], ls="", marker="^", color="k"), Line2D([], [], ls="", marker="s", color="k")]
    labels += ["stable", "unstable", "fold (LP)", "branch point (BP)"]
    ax.legend(handles, labels, fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=11)
    fig.tight_layout()
    return _save(plt, fig, out)


def _picture_path(out) -> Path:
    out = Path(out)
    if out.suffix.lower() not in (".png", ".svg"):
        raise ValueError(f"the picture must be .png or .svg, got {str(out)!r}")
    return out


def _save(plt, fig, out: Path) -> Path:
    """``fig`` to ``out`` through a temporary file: a half-drawn picture never takes the name."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".tmp" + out.suffix)
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, out)
    return out
