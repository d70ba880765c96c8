"""Properties that vary along the rod: a profile over the arclength ``s`` in ``[0, 1]``.

A real plant organ tapers: a leaf's width and thickness fall from its base to its tip, its twist is
not uniform, a stem may be naturally curved. A ``Profile`` gives any of these as functions of ``s``,
each a factor on (or a replacement of) the rod's uniform value:

==============  =========================================================================
column          meaning
==============  =========================================================================
``ei_y``        factor on the easy rigidity ``(EI)_y = 1``
``ei_x``        factor on the stiff rigidity ``(EI)_x = 1/lambda``
``gj``          factor on the torsional rigidity ``GJ = 1/eta``
``d``           factor on the width (or diameter) that meets the flow: the local Cauchy number is
                ``C_Y d(s)``
``w``           factor on the body force per unit length (weight or buoyancy)
``twist_deg``   the natural twist angle of the section at ``s``, degrees (0 at the clamp); it
                replaces the uniform twist, whose value is then ``twist_deg(1)``
``kappa0_x``    natural curvature about ``e_x`` (dimensionless, times L)
``kappa0_y``    natural curvature about ``e_y``
==============  =========================================================================

``Profile.scaled(sigma)`` is the same profile with every column's departure from its default times
``sigma`` (``default + sigma (value - default)``; the twist angle ``sigma`` times its own): 0 is the
uniform rod, 1 the profile as given. It is the homotopy a continuation follows from the uniform rod
to the organ (``dersim branch --param profile_scale``). The monotone cubics commute with it (their
slopes are homogeneous of degree one in the data), so the scaled profile is the one its scaled
stations give.

A column is given at stations (``s`` strictly increasing from 0 to 1), or as a vectorised callable
of ``s``. Between stations the values are interpolated by monotone piecewise cubics (PCHIP, Fritsch
and Carlson 1980): between two stations the curve stays between their values, so a factor positive
at its stations is positive everywhere, and it is continuously differentiable, so the twist rate
``d twist / ds`` (which enters the equilibrium) is continuous. With two stations it is linear. The
discrete rod samples the factors at its vertices (stiffness) and edge midpoints (loads) and takes
the exact rest turn of each vertex's Voronoi cell (twist and natural curvature): midpoint rules
whose error is ``O(h^2)`` for a C1 function, so the rod stays second order (measured:
docs/convergence.md). The BVP puts a mesh node on every station. Missing columns keep the uniform
values.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["Profile", "PROFILE_COLUMNS", "POSITIVE_COLUMNS", "DEFAULTS"]

PROFILE_COLUMNS = ("ei_y", "ei_x", "gj", "d", "w", "twist_deg", "kappa0_x", "kappa0_y")
POSITIVE_COLUMNS = ("ei_y", "ei_x", "gj", "d")  # rigidities and widths must be > 0
NONNEGATIVE_COLUMNS = ("w",)
DEFAULTS = {"ei_y": 1.0, "ei_x": 1.0, "gj": 1.0, "d": 1.0, "w": 1.0, "twist_deg": 0.0, "kappa0_x": 0.0,
            "kappa0_y": 0.0}
CHECK_POINTS = 2001  # where a callable column is checked to be finite (and positive, where it must be)
DIFF_STEP = 1e-5  # central-difference step for the derivative of a callable (error ~1e-10)


# The range of a factor column (a rigidity, a width, a weight): as the rod's own ratios lambda and eta.
FACTOR_MIN, FACTOR_MAX = 1e-6, 1e6


def _check_values(name: str, values: np.ndarray, where: str) -> None:
    if not np.all(np.isfinite(values)):
        raise ValueError(f"profile column {name!r} must be finite everywhere, got a non-finite value {where}")
    if name in POSITIVE_COLUMNS and np.any(values <= 0.0):
        raise ValueError(f"profile column {name!r} must be > 0 (a rigidity or a width), got {values.min():g} {where}")
    if name in NONNEGATIVE_COLUMNS and np.any(values < 0.0):
        raise ValueError(f"profile column {name!r} must be >= 0, got {values.min():g} {where}")
    if name in POSITIVE_COLUMNS and np.any(values < FACTOR_MIN):
        raise ValueError(f"profile column {name!r} must be in [{FACTOR_MIN:g}, {FACTOR_MAX:g}], got {values.min():g} {where}")
    if name in POSITIVE_COLUMNS + NONNEGATIVE_COLUMNS and np.any(values > FACTOR_MAX):
        raise ValueError(f"profile column {name!r} must be at most {FACTOR_MAX:g}, got {values.max():g} {where}")


@dataclass(frozen=True)
class Profile:
    """Properties along ``s`` (see the module docstring). Build it with ``Profile.stations``,
    ``Profile.functions`` or ``Profile.read_csv``; it is immutable and hashable.

    Attributes
    ----------
    s : tuple of float or None
        The stations (columns given as values), or ``None`` (columns given as callables).
    columns : tuple of (str, tuple of float or callable)
    source : str
        Where it came from (a file's path, or "stations" / "functions"), for reports.
    scale : float
        How much of each column's departure from its default the profile applies (``scaled``): 1 as
        given, 0 the uniform rod.
    """

    s: tuple | None
    columns: tuple
    source: str = ""
    scale: float = 1.0

    @classmethod
    def stations(cls, s, source: str = "stations", **columns) -> "Profile":
        """Columns given at stations ``s`` (strictly increasing from 0 to 1), interpolated by monotone
        cubics (PCHIP)."""
        try:
            s = np.asarray(s, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError("profile s must be numbers") from None
        if s.size < 2:
            raise ValueError(f"profile s must hold at least 2 stations, got {s.size}")
        if not np.all(np.isfinite(s)):
            raise ValueError("profile s must be finite")
        if not np.all(np.diff(s) > 0.0):
            raise ValueError("profile s must be strictly increasing")
        if s[0] != 0.0 or s[-1] != 1.0:
            raise ValueError(f"profile s must span [0, 1] (from 0 to 1), got [{s[0]:g}, {s[-1]:g}]")
        out = []
        for name, values in columns.items():
            cls._check_name(name)
            try:
                v = np.asarray(values, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise ValueError(f"profile column {name!r} must be numbers") from None
            if v.size != s.size:
                raise ValueError(f"profile column {name!r} has {v.size} values for {s.size} stations")
            bad = np.nonzero(~np.isfinite(v) | (v <= 0.0 if name in POSITIVE_COLUMNS else False)
                             | (v < 0.0 if name in NONNEGATIVE_COLUMNS else False))[0]
            _check_values(name, v, f"at s = {s[bad[0]]:g}" if bad.size else "")
            out.append((name, tuple(float(x) for x in v)))
        profile = cls(tuple(float(x) for x in s), tuple(out), source)
        profile._check_twist()
        return profile

    @classmethod
    def functions(cls, source: str = "functions", **columns: Callable) -> "Profile":
        """Columns given as vectorised callables of ``s``."""
        grid = np.linspace(0.0, 1.0, CHECK_POINTS)
        out = []
        for name, f in columns.items():
            cls._check_name(name)
            if not callable(f):
                raise ValueError(f"profile column {name!r} must be a callable of s")
            try:
                v = np.broadcast_to(np.asarray(f(grid), dtype=float), grid.shape)
            except Exception as exc:  # the user's function: say which and why
                raise ValueError(f"profile column {name!r} could not be evaluated on s in [0, 1]: {exc}") from None
            _check_values(name, v, "on [0, 1]")
            out.append((name, f))
        profile = cls(None, tuple(out), source)
        profile._check_twist()
        return profile

    @classmethod
    def read_csv(cls, path) -> "Profile":
        """A CSV with a column ``s`` and any of ``PROFILE_COLUMNS``; blank lines and ``#`` comments skipped."""
        try:
            with open(path, newline="") as fh:
                lines = [line for line in fh if line.strip() and not line.lstrip().startswith("#")]
        except OSError as exc:
            raise ValueError(f"profile {str(path)!r} cannot be read: {exc.strerror or exc}") from None
        except UnicodeDecodeError:
            raise ValueError(f"profile {str(path)!r} is not a text CSV file (it does not decode as UTF-8)") from None
        reader = csv.DictReader(lines)
        names = [n.strip() for n in (reader.fieldnames or [])]
        if "s" not in names:
            raise ValueError(f"profile {str(path)!r} needs a column 's', got {names}")
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"profile {str(path)!r} names column(s) {twice} more than once")
        rows = list(reader)
        data = {n: [] for n in names}
        for k, row in enumerate(rows, start=2):
            if None in row:  # DictReader keeps a row's cells beyond the header under the key None
                raise ValueError(f"profile {str(path)!r} line {k}: {len(names) + len(row[None])} cells for "
                                 f"{len(names)} columns")
            for raw, n in zip(reader.fieldnames, names):
                text = (row.get(raw) or "").strip()
                try:
                    data[n].append(float(text))
                except ValueError:
                    raise ValueError(f"profile {str(path)!r} line {k}: column {n!r} must be a number, got {text!r}") from None
        s = data.pop("s")
        return cls.stations(s, source=str(path), **data)

    @staticmethod
    def _check_name(name: str) -> None:
        if name not in PROFILE_COLUMNS:
            raise ValueError(f"profile column {name!r} is unknown; the columns are s and {list(PROFILE_COLUMNS)}")

    def _check_twist(self) -> None:
        if self.has("twist_deg") and abs(float(self("twist_deg", np.zeros(1))[0])) > 1e-12:
            raise ValueError("profile column 'twist_deg' must be 0 at s = 0 (the clamp)")

    def without(self, *names: str) -> "Profile | None":
        """The same profile less the columns ``names`` (``None`` when nothing is left)."""
        kept = tuple((n, v) for n, v in self.columns if n not in names)
        if not kept:
            return None
        return Profile(self.s, kept, self.source, self.scale)

    def scale_range(self) -> tuple[float, float]:
        """The bounds ``(low, high)`` of the scales at which every rigidity and width stays positive
        and the body-force factor non-negative (either may be infinite); they hold 0 and 1, and
        ``scaled`` takes ``low < scale < high`` (and an end where only ``w`` meets zero there)."""
        low, high = -np.inf, np.inf
        for name, v in self._bounded_columns():
            d = DEFAULTS[name]
            below, above = v[v < d] - d, v[v > d] - d  # default + sigma (v - d) must stay above 0
            if below.size:
                high = min(high, float(np.min(d / -below)))
            if above.size:
                low = max(low, float(np.max(-d / above)))
        return low, high

    def _bounded_columns(self):
        """``(name, values)`` of the columns with a sign to keep (rigidities and widths positive, ``w``
        non-negative), unscaled: at the stations (PCHIP stays between them), or sampled for a callable."""
        grid = np.linspace(0.0, 1.0, CHECK_POINTS)
        for name, values in self.columns:
            if name in POSITIVE_COLUMNS + NONNEGATIVE_COLUMNS:
                yield name, np.asarray(values, dtype=float) if self.s is not None else self._raw(name, grid)

    def scaled(self, scale: float) -> "Profile":
        """The profile with every column's departure from its default times ``scale`` (module
        docstring); ``ValueError`` where a rigidity or a width would not stay positive."""
        scale = float(scale)
        if not np.isfinite(scale):
            raise ValueError(f"profile_scale must be finite, got {scale!r}")
        inside = True
        for name, v in self._bounded_columns():
            v = DEFAULTS[name] + scale * (v - DEFAULTS[name])
            inside = inside and bool(np.all(v > 0.0) if name in POSITIVE_COLUMNS else np.all(v >= 0.0))
        if not inside:
            low, high = self.scale_range()
            raise ValueError(f"profile_scale must lie between {low:g} and {high:g} for this profile (beyond, a "
                             f"rigidity or a width would not stay positive), got {scale:g}")
        return Profile(self.s, self.columns, self.source, scale)

    def _blend(self, name: str, raw):
        if self.scale == 1.0:
            return raw
        d = DEFAULTS[name]
        return d + self.scale * (raw - d)

    def _raw(self, name: str, s) -> np.ndarray:
        """Column ``name`` as given (unscaled) at ``s``."""
        if self.s is None:
            return np.broadcast_to(np.asarray(dict(self.columns)[name](s), dtype=float), np.shape(s)).copy()
        return self._pchip(name)(np.clip(s, 0.0, 1.0))

    def has(self, name: str) -> bool:
        return any(n == name for n, _ in self.columns)

    def _pchip(self, name: str):
        """The column's monotone cubic interpolant (stations only), built once."""
        cache = self.__dict__.setdefault("_interpolants", {})
        if name not in cache:
            from scipy.interpolate import PchipInterpolator  # only profiled rods pay for scipy.interpolate
            cache[name] = PchipInterpolator(np.asarray(self.s), np.asarray(dict(self.columns)[name]))
        return cache[name]

    def __call__(self, name: str, s) -> np.ndarray:
        """Column ``name`` at arclengths ``s`` (its default where the profile does not give it)."""
        s = np.asarray(s, dtype=float)
        if not self.has(name):
            return np.full(s.shape, DEFAULTS[name])
        return self._blend(name, self._raw(name, s))

    def derivative(self, name: str, s) -> np.ndarray:
        """``d column / ds`` at ``s``: exact for stations, a central difference for a callable."""
        s = np.asarray(s, dtype=float)
        if not self.has(name):
            return np.zeros(s.shape)
        if self.s is None:
            a, b = np.clip(s - DIFF_STEP, 0.0, 1.0), np.clip(s + DIFF_STEP, 0.0, 1.0)
            return (self(name, b) - self(name, a)) / (b - a)
        return self.scale * self._pchip(name).derivative()(np.clip(s, 0.0, 1.0))

    def mean(self, name: str, a, b) -> np.ndarray:
        """The mean of column ``name`` over each interval ``[a, b]``: exact for stations (the
        interpolant's antiderivative), 4-point Gauss-Legendre for a callable."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if not self.has(name):
            return np.full(np.broadcast(a, b).shape, DEFAULTS[name])
        if self.s is None:
            x, wts = np.polynomial.legendre.leggauss(4)
            mid, half = 0.5 * (a + b), 0.5 * (b - a)
            return sum(0.5 * wk * self(name, mid + half * xk) for xk, wk in zip(x, wts))
        F = self._pchip(name).antiderivative()
        return self._blend(name, (F(b) - F(a)) / (b - a))

    def largest_rate(self, name: str) -> float:
        """The largest ``|d column / ds|`` over ``[0, 1]`` (sampled on a fine grid)."""
        if not self.has(name):
            return 0.0
        return float(np.max(np.abs(self.derivative(name, np.linspace(0.0, 1.0, CHECK_POINTS)))))

    def largest(self, name: str) -> float:
        """The largest ``|column|`` over ``[0, 1]`` (at the stations: PCHIP does not overshoot them)."""
        if not self.has(name):
            return abs(DEFAULTS[name])
        if self.s is not None:
            return float(np.max(np.abs(self._blend(name, np.asarray(dict(self.columns)[name])))))
        return float(np.max(np.abs(self(name, np.linspace(0.0, 1.0, CHECK_POINTS)))))

    @property
    def breaks(self) -> np.ndarray:
        """The interior stations, where the interpolant's second derivative may jump (empty for callables)."""
        return np.zeros(0) if self.s is None else np.asarray(self.s[1:-1])

    def to_dict(self) -> dict:
        scale = {} if self.scale == 1.0 else {"scale": self.scale}
        if self.s is None:
            return {"source": self.source, "columns": [n for n, _ in self.columns], "given_as": "functions", **scale}
        return {"source": self.source, "s": list(self.s), **{n: list(v) for n, v in self.columns}, **scale}

    @property
    def total_twist_deg(self) -> float:
        return float(self("twist_deg", np.ones(1))[0])

    def __repr__(self) -> str:
        cols = ", ".join(n for n, _ in self.columns)
        where = f"{len(self.s)} stations" if self.s is not None else "functions"
        scale = "" if self.scale == 1.0 else f"; scale {self.scale:g}"
        return f"Profile({cols}; {where}; {self.source}{scale})"



