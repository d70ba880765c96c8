"""The sectional drag/lift law (paper Eqs. 11-21, 36-37; docs/physics.md, "Loads").

Per unit length, using only the local frame ``(e_x, e_y, e_z)`` and the flow ``U e_X``::

    drag = C_Y C_D(psi) (1 - c31^2) e_n,    e_n = (e_X - c31 e_z) / sqrt(1 - c31^2)
    lift = C_Y C_L(psi) (1 - c31^2) e_l,    e_l = (e_Y - c32 e_z) / sqrt(1 - c32^2)
    psi  = atan2(-c21, c11)

``e_l`` is the paper's lift axis (``lift_axis="paper"``, the default): the section's projection of
``e_Y``. It is perpendicular to the normal flow ``e_n`` only where ``c31 c32 = 0``, undefined where
an edge lies along ``e_Y``, and it does not turn with the tangent: the same section described with
its tangent the other way (``psi``, so ``C_L``, changes sign) gets the opposite lift.
``lift_axis="flow-normal"`` takes ``e_l = e_z x e_n`` instead: perpendicular to the normal flow in
the section's plane, regular wherever the edge is not along the flow, and the same force whichever
way the tangent points: ``lift = C_Y C_L(psi) sqrt(1 - c31^2) (e_z x e_X)``. The two agree where
``c31 c32 = 0`` and ``c33 > 0`` (every planar state of the paper's upright and hanging plants), are
opposite where ``c31 c32 = 0`` and ``c33 < 0`` (an edge pointing below the horizontal), and differ
in between (docs/physics.md, "Loads").

with ``c_iJ = e_i . e_J``. The drag is written as ``C_Y C_D sqrt(1 - c31^2) (e_X - c31 e_z)``,
which has no division; the lift's division is guarded: where ``1 - c32^2`` vanishes the lift's
direction is undefined (its size is not zero: the law is singular there) and the lift is set to
zero (docs/physics.md, "Loads"). The paper's Eqs. (29)-(30) drop a square root in the
lift factor; this follows the vector form (docs/physics.md, "Misprints in the source paper").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from dersim.params import Section
from dersim.validate import LOAD_MAX, check_finite

# Below this ``1 - c32^2`` the lift direction is undefined and the lift is set to zero.
LIFT_GUARD = 1.0e-12
# Samples over [0, 2 pi) when a user's own C_D, C_L functions are tabulated for the kernels.
TABLE_SIZE = 4096


LIFT_SIGNS = {"physical": 1.0, "paper": -1.0}
LIFT_AXES = ("paper", "flow-normal")  # the section's projection of e_Y, or e_z x e_n


def lift_sign(lift: str) -> float:
    """``+1`` for the physical lift (the default), ``-1`` for the paper's convention."""
    try:
        return LIFT_SIGNS[str(lift).lower()]
    except KeyError:
        raise ValueError(f"lift must be one of {list(LIFT_SIGNS)}, got {lift!r}") from None


@dataclass(frozen=True)
class AeroLaw:
    """``C_D(psi) = cd_cos |cos psi| + cd_const`` and ``C_L(psi) = cl_sin2 sin(2 psi)``, or user functions.

    The paper's ribbon law is ``AeroLaw.ribbon()`` (1.37, 0.05, 0.80); the circular one
    ``AeroLaw.circular()`` (0, 0.95, 0). ``AeroLaw.ribbon(lift="paper")`` reverses the lift
    (``cl_sin2 = -0.80``): the convention under which the paper's Fig. 3 statements about the
    untwisted ribbon hold, kept for comparison only (docs/physics.md, "Loads": the default sign is
    the physical one). ``AeroLaw.custom(cd, cl)`` takes vectorised callables of
    ``psi`` [rad]; the kernels then read them from a table of ``TABLE_SIZE`` samples with linear
    interpolation (an error of about ``(2 pi / TABLE_SIZE)^2 max|C''| / 8``).
    """

    cd_cos: float = 1.37
    cd_const: float = 0.05
    cl_sin2: float = 0.80
    cd: Callable | None = None
    cl: Callable | None = None
    lift_axis: str = "paper"

    def __post_init__(self):
        if self.lift_axis not in LIFT_AXES:
            raise ValueError(f"lift_axis must be one of {list(LIFT_AXES)}, got {self.lift_axis!r}")
        for name in ("cd_cos", "cd_const", "cl_sin2"):
            object.__setattr__(self, name, check_finite(name, getattr(self, name)))
        for name in ("cd", "cl"):
            f = getattr(self, name)
            if f is not None and not callable(f):
                raise ValueError(f"{name} must be a function of psi [rad] (vectorised), got {type(f).__name__}")
        # A drag coefficient below zero would push the section upstream.
        if self.cd_const < 0.0 or self.cd_const + self.cd_cos < 0.0:
            raise ValueError(f"C_D = cd_cos |cos psi| + cd_const must be >= 0 at every psi: cd_const >= 0 and "
                             f"cd_cos + cd_const >= 0, got cd_cos = {self.cd_cos:g}, cd_const = {self.cd_const:g}")

    @classmethod
    def ribbon(cls, lift: str = "physical", lift_axis: str = "paper") -> "AeroLaw":
        return cls(1.37, 0.05, 0.80 * lift_sign(lift), lift_axis=lift_axis)

    @classmethod
    def circular(cls) -> "AeroLaw":
        return cls(0.0, 0.95, 0.0)

    @classmethod
    def for_section(cls, section: Section, lift: str = "physical", lift_axis: str = "paper") -> "AeroLaw":
        return cls.ribbon(lift, lift_axis) if Section.parse(section) is Section.RIBBON else cls.circular()

    @property
    def lift(self) -> str:
        """``"physical"`` or ``"paper"``: which sign convention a built-in ribbon law uses."""
        return "paper" if self.cl_sin2 < 0.0 else "physical"

    @classmethod
    def custom(cls, cd: Callable, cl: Callable, lift_axis: str = "paper") -> "AeroLaw":
        law = cls(0.0, 0.0, 0.0, cd, cl, lift_axis)
        law.table()  # fails here, with the reason, if the functions are unusable
        return law

    @property
    def is_table(self) -> bool:
        return self.cd is not None or self.cl is not None

    def coefficients(self, psi) -> tuple[np.ndarray, np.ndarray]:
        """``(C_D, C_L)`` at incidence ``psi`` [rad] (numpy reference). A custom law is read over
        ``[0, 2 pi)``, as the kernels' table is: ``psi`` is taken modulo ``2 pi`` first, so a
        function written for another interval gives the same law on every path."""
        psi = np.asarray(psi, dtype=float)
        if self.is_table:
            at = np.mod(psi, 2.0 * np.pi)
            cd = np.broadcast_to(np.asarray(self.cd(at), float), psi.shape) if self.cd else 0 * psi
            cl = np.broadcast_to(np.asarray(self.cl(at), float), psi.shape) if self.cl else 0 * psi
            return cd, cl
        return self.cd_cos * np.abs(np.cos(psi)) + self.cd_const, self.cl_sin2 * np.sin(2.0 * psi)

    def max_cd(self) -> float:
        if self.is_table:
            return float(np.max(np.abs(self.table()[0])))
        return abs(self.cd_cos) + abs(self.cd_const)

    def max_cl(self) -> float:
        if self.is_table:
            return float(np.max(np.abs(self.table()[1])))
        return abs(self.cl_sin2)

    def to_dict(self) -> dict:
        axis = {} if self.lift_axis == "paper" else {"lift_axis": self.lift_axis}
        if self.is_table:
            return {"law": "custom (tabulated)", "table_size": TABLE_SIZE, **axis}
        return {"cd_cos": self.cd_cos, "cd_const": self.cd_const, "cl_sin2": self.cl_sin2, **axis}

    def table(self) -> tuple[np.ndarray, np.ndarray]:
        """``C_D`` and ``C_L`` sampled at ``psi_k = 2 pi k / TABLE_SIZE``."""
        psi = 2.0 * np.pi * np.arange(TABLE_SIZE) / TABLE_SIZE
        try:
            with np.errstate(all="ignore"):  # a value that is not finite is refused below, with the reason
                cd, cl = self.coefficients(psi)
            cd, cl = np.array(cd, dtype=float), np.array(cl, dtype=float)
        except Exception as exc:  # noqa: BLE001 - whatever the user's function raises, said as bad input
            raise ValueError(f"the C_D and C_L functions must take an array of psi in [0, 2 pi) and return "
                             f"one number per psi; calling them raised {type(exc).__name__}: {exc}") from None
        if cd.shape != psi.shape or cl.shape != psi.shape:
            raise ValueError("C_D and C_L functions must return one value per psi (vectorised)")
        if not (np.all(np.isfinite(cd)) and np.all(np.isfinite(cl))):
            raise ValueError("C_D and C_L functions must be finite for every psi in [0, 2 pi)")
        if np.any(cd < 0.0):
            raise ValueError(f"C_D must be >= 0 for every psi in [0, 2 pi), got {float(np.min(cd)):g} at "
                             f"psi = {float(psi[np.argmin(cd)]):.4g} rad")
        return cd, cl


@dataclass(frozen=True)
class LoadAero:
    """Sectional drag and lift at Cauchy number ``C_Y`` (``rho U^2 L^3 d / (2 (EI)_y)``), flow along ``+X``."""

    cauchy: float
    law: AeroLaw = AeroLaw.ribbon()

    def __post_init__(self):
        c = check_finite("cauchy", self.cauchy)
        if not 0.0 <= c <= LOAD_MAX:
            raise ValueError(f"cauchy must be in [0, {LOAD_MAX:g}], got {self.cauchy!r}")
        object.__setattr__(self, "cauchy", c)
        if not isinstance(self.law, AeroLaw):
            raise ValueError(f"law must be an AeroLaw, got {type(self.law).__name__}")

    def magnitude(self) -> float:
        return self.cauchy * self.law.max_cd()

    def bound(self) -> float:
        """An upper bound of the force per unit length: ``C_Y (max |C_D| + max |C_L|)``."""
        return self.cauchy * (self.law.max_cd() + self.law.max_cl())

    def to_dict(self) -> dict:
        return {"load": "aero", "cauchy": self.cauchy, **self.law.to_dict()}

    def per_length(self, t, d1, d2) -> np.ndarray:
        """Aerodynamic force per unit length for tangents ``t`` and directors ``d1 = e_x``, ``d2 = e_y``.

        Parameters
        ----------
        t, d1, d2 : array_like, shape (..., 3)

        Returns
        -------
        ndarray, shape (..., 3), in the fixed frame.
        """
        t, d1, d2 = (np.asarray(a, dtype=float) for a in (t, d1, d2))
        c11, c21, c31 = d1[..., 0], d2[..., 0], t[..., 0]
        c32 = t[..., 1]
        psi = np.arctan2(-c21, c11)
        cd, cl = self.law.coefficients(psi)
        s31 = np.clip(1.0 - c31**2, 0.0, None)
        s32 = np.clip(1.0 - c32**2, 0.0, None)
        ex = np.array([1.0, 0.0, 0.0])
        ey = np.array([0.0, 1.0, 0.0])
        drag = (self.cauchy * cd * np.sqrt(s31))[..., None] * (ex - c31[..., None] * t)
        if self.law.lift_axis == "flow-normal":
            return drag + (self.cauchy * cl * np.sqrt(s31))[..., None] * np.cross(t, ex)
        ok = s32 > LIFT_GUARD
        lift_factor = np.where(ok, self.cauchy * cl * s31 / np.sqrt(np.where(ok, s32, 1.0)), 0.0)
        lift = lift_factor[..., None] * (ey - c32[..., None] * t)
        return drag + lift


# --- kernel side -------------------------------------------------------------------------------
from dersim._warp import wp  # noqa: E402

# The law's ``mode`` in the kernels: bits for a tabulated law and for the flow-normal lift axis.
MODE_TABLE = 1
MODE_FLOW_NORMAL = 2
_MODE_TABLE = wp.constant(MODE_TABLE)
_MODE_FLOW_NORMAL = wp.constant(MODE_FLOW_NORMAL)


@wp.func
def aero_coefficient_table(table: wp.array(dtype=wp.float64), psi: wp.float64):
    """Linear interpolation in a periodic table over ``[0, 2 pi)``."""
    k = table.shape[0]
    u = psi / wp.float64(6.283185307179586) * wp.float64(k)
    u = u - wp.float64(k) * wp.floor(u / wp.float64(k))
    i0 = int(wp.floor(u))
    w = u - wp.float64(i0)
    i0 = i0 % k
    i1 = (i0 + 1) % k
    return table[i0] * (wp.float64(1.0) - w) + table[i1] * w


@wp.func
def aero_force(t: wp.vec3d, d1: wp.vec3d, d2: wp.vec3d, cauchy: wp.float64,
               cd_cos: wp.float64, cd_const: wp.float64, cl_sin2: wp.float64, mode: int,
               table_cd: wp.array(dtype=wp.float64), table_cl: wp.array(dtype=wp.float64)):
    """Drag plus lift per unit length on an edge with tangent ``t`` and directors ``d1, d2``
    (``mode``: ``MODE_TABLE`` for a tabulated law, ``MODE_FLOW_NORMAL`` for that lift axis).

    The analytic law needs no angle: with ``r = sqrt(c11^2 + c21^2)``, ``|cos psi| = |c11| / r`` and
    ``sin 2 psi = -2 c11 c21 / r^2``. Where ``r = 0`` the edge points along the flow and
    ``1 - c31^2 = 0`` takes the load to zero with it.
    """
    c11 = d1[0]
    c21 = d2[0]
    c31 = t[0]
    c32 = t[1]
    s31 = wp.max(wp.float64(1.0) - c31 * c31, wp.float64(0.0))
    rr = c11 * c11 + c21 * c21
    zero = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    if rr <= wp.float64(0.0) or s31 <= wp.float64(0.0):
        return zero
    cd = wp.float64(0.0)
    cl = wp.float64(0.0)
    if (mode & _MODE_TABLE) != 0:
        psi = wp.atan2(-c21, c11)
        cd = aero_coefficient_table(table_cd, psi)
        cl = aero_coefficient_table(table_cl, psi)
    else:
        cd = cd_cos * wp.abs(c11) / wp.sqrt(rr) + cd_const
        cl = cl_sin2 * (wp.float64(-2.0) * c11 * c21 / rr)
    s32 = wp.max(wp.float64(1.0) - c32 * c32, wp.float64(0.0))
    ex = wp.vec3d(wp.float64(1.0), wp.float64(0.0), wp.float64(0.0))
    ey = wp.vec3d(wp.float64(0.0), wp.float64(1.0), wp.float64(0.0))
    sq31 = wp.sqrt(s31)
    f = (ex - t * c31) * (cauchy * cd * sq31)
    if (mode & _MODE_FLOW_NORMAL) != 0:
        f = f + wp.cross(t, ex) * (cauchy * cl * sq31)
    elif s32 > wp.float64(LIFT_GUARD):
        f = f + (ey - t * c32) * (cauchy * cl * s31 / wp.sqrt(s32))
    return f
