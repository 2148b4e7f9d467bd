"""Tyre parameter sets (SI units) and the presets of the paper's figures.

All classes are frozen, keyword-only dataclasses validated in ``__post_init__``.
``Cx``/``Cy`` are the carcass stiffnesses C'_x, C'_y of Eq. (11); ``math.inf`` means a
rigid carcass (compliance S' = 1/C' = 0, Eq. 12).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from ._validate import require_nonnegative, require_positive
from .pressure import PressureDistribution, make_pressure


@dataclass(frozen=True, kw_only=True)
class BrushParams:
    """Brush model (Sect. 2.1, 3).

    Attributes
    ----------
    a : float
        Contact-patch semilength a (m); the patch is xi in [0, 2a].
    kx, ky : float
        Bristle stiffnesses k_x, k_y per unit length (N/m^2), Eq. (9).
    Cx, Cy : float
        Carcass stiffnesses C'_x, C'_y (N/m), Eq. (11); ``math.inf`` = rigid.
    Fz : float
        Vertical load F_z (N).
    mu : float
        Friction coefficient mu (-), used with limited friction (Sect. 3.3).
    pressure : str or PressureDistribution
        ``"uniform"``, ``"parabolic"`` or a user object (see :mod:`tyremodels.pressure`).
    """

    a: float
    kx: float
    ky: float
    Cx: float = math.inf
    Cy: float = math.inf
    Fz: float = 3000.0
    mu: float = 1.0
    pressure: object = "parabolic"
    qz: PressureDistribution = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        o = "BrushParams"
        for name in ("a", "kx", "ky", "Fz", "mu"):
            object.__setattr__(self, name, require_positive(o, name, getattr(self, name)))
        for name in ("Cx", "Cy"):
            object.__setattr__(
                self, name, require_positive(o, name, getattr(self, name), allow_inf=True)
            )
        object.__setattr__(self, "qz", make_pressure(self.pressure, self.a, self.Fz, o))

    @property
    def Sx(self) -> float:
        """Carcass compliance S'_x = 1/C'_x (m/N), Eq. (12)."""
        return 1.0 / self.Cx

    @property
    def Sy(self) -> float:
        """Carcass compliance S'_y = 1/C'_y (m/N), Eq. (12)."""
        return 1.0 / self.Cy

    @property
    def slip_stiffness(self) -> tuple[float, float]:
        """C_sigma = 2 a^2 k (N), below Eq. (38)."""
        return 2 * self.a**2 * self.kx, 2 * self.a**2 * self.ky

    def with_(self, **changes) -> BrushParams:
        """Copy with some fields changed (validated again)."""
        return replace(self, **changes)


@dataclass(frozen=True, kw_only=True)
class LuGreParams:
    """LuGre-brush model (Sect. 2.2, 4).

    Attributes
    ----------
    a : float
        Contact-patch semilength a (m).
    Fz : float
        Vertical load F_z (N).
    c0x, c0y : float
        Zeroth-order frictional coefficients c_0 (1/m), Eq. (15): bristle "stiffness"
        (the shear coefficient per unit frictional state).
    c1x, c1y : float
        First-order coefficients c_1 (s/m), Eq. (19a): damping of the state rate.
    c2x, c2y : float
        Viscous coefficients c_2 (s/m), Eq. (19a).
    Cx, Cy : float
        Carcass stiffnesses C' (N/m); ``math.inf`` = rigid.
    mu_s, mu_d : float
        Static and dynamic friction coefficients, mu_d <= mu_s, Eq. (16).
    v_s : float
        Stribeck velocity v_delta (m/s), Eq. (16).
    delta : float
        Stribeck exponent delta (-), Eq. (16).
    pressure : str or PressureDistribution
        ``"uniform"``, ``"parabolic"`` or a user object.
    """

    a: float
    Fz: float
    c0x: float
    c0y: float
    c1x: float = 0.0
    c1y: float = 0.0
    c2x: float = 0.0
    c2y: float = 0.0
    Cx: float = math.inf
    Cy: float = math.inf
    mu_s: float = 1.0
    mu_d: float = 0.7
    v_s: float = 3.49
    delta: float = 0.6
    pressure: object = "parabolic"
    qz: PressureDistribution = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        o = "LuGreParams"
        for name in ("a", "Fz", "c0x", "c0y", "mu_s", "mu_d", "v_s", "delta"):
            object.__setattr__(self, name, require_positive(o, name, getattr(self, name)))
        for name in ("c1x", "c1y", "c2x", "c2y"):
            object.__setattr__(self, name, require_nonnegative(o, name, getattr(self, name)))
        for name in ("Cx", "Cy"):
            object.__setattr__(
                self, name, require_positive(o, name, getattr(self, name), allow_inf=True)
            )
        if self.mu_d > self.mu_s:
            raise ValueError(
                f"LuGreParams.mu_d = {self.mu_d!r} exceeds mu_s = {self.mu_s!r}; "
                "Eq. (16) requires mu_d <= mu_s"
            )
        object.__setattr__(self, "qz", make_pressure(self.pressure, self.a, self.Fz, o))

    @property
    def Sx(self) -> float:
        return 1.0 / self.Cx

    @property
    def Sy(self) -> float:
        return 1.0 / self.Cy

    def case(self, axis: int) -> str:
        """``"I"`` if c1 + c2 = 0 in that direction (Sect. 4.2.1), else ``"II"``."""
        c = (self.c1x + self.c2x, self.c1y + self.c2y)[axis]
        return "I" if c == 0.0 else "II"

    def with_(self, **changes) -> LuGreParams:
        return replace(self, **changes)


# ---------------------------------------------------------------------------
# Presets.  Each cites the figure of Romano, Bruzelius, Jacobson (VSD 2024) whose
# caption lists the values.  Where a caption omits a value the preset says so.
# ---------------------------------------------------------------------------

_K_FIG = 2.67e6  # N/m^2, Figs. 2-5
_CX_FIG, _CY_FIG = 6.0e5, 2.4e5  # N/m, Figs. 2-8
_A_FIG = 0.075  # m, Figs. 2-8


def brush_fig2(**changes) -> BrushParams:
    """Figs. 2-3: k = 2.67e6 N/m^2, C'x = 6e5, C'y = 2.4e5 N/m, a = 0.075 m.

    Vanishing sliding: Fz, mu and the pressure do not enter; they are set to the
    Fig. 4 values (3000 N, 1, parabolic) so that the same object serves Sect. 3.3.
    """
    base = dict(a=_A_FIG, kx=_K_FIG, ky=_K_FIG, Cx=_CX_FIG, Cy=_CY_FIG, Fz=3000.0, mu=1.0,
                pressure="parabolic")
    base.update(changes)
    return BrushParams(**base)


def brush_fig4(**changes) -> BrushParams:
    """Figs. 4-5: as Fig. 2 with Fz = 3000 N, mu = 1, parabolic pressure."""
    return brush_fig2(**changes)


def lugre_fig6(case: str = "I", **changes) -> LuGreParams:
    """Fig. 6: Fz = 3000 N, v_delta = 3.49 m/s, delta = 0.6, c0 = 133 1/m,
    c1 = 0 (Case I) or 0.15 s/m (Case II), c2 = 0, C'x = 6e5, C'y = 2.4e5 N/m,
    a = 0.075 m, mu_s = 1, mu_d = 0.7, parabolic pressure.  (V_r = 20 m/s is an input.)
    """
    if case not in ("I", "II"):
        raise ValueError(f"lugre_fig6 case = {case!r}; use 'I' or 'II'")
    c1 = 0.0 if case == "I" else 0.15
    base = dict(a=_A_FIG, Fz=3000.0, c0x=133.0, c0y=133.0, c1x=c1, c1y=c1, c2x=0.0, c2y=0.0,
                Cx=_CX_FIG, Cy=_CY_FIG, mu_s=1.0, mu_d=0.7, v_s=3.49, delta=0.6,
                pressure="parabolic")
    base.update(changes)
    return LuGreParams(**base)


def lugre_fig7(**changes) -> LuGreParams:
    """Fig. 7 (lumped vs distributed, Case I): as Fig. 6 with c1 = c2 = 0."""
    return lugre_fig6("I", **changes)


def lugre_fig8(**changes) -> LuGreParams:
    """Fig. 8 (Case II): as Fig. 6 with c1 = 0.015 s/m, c2 = 0."""
    base = dict(c1x=0.015, c1y=0.015)
    base.update(changes)
    return lugre_fig6("I", **base)


def lugre_passenger_car(**changes) -> LuGreParams:
    """Vehicle default: the paper's tyre of Fig. 8 (a = 0.075 m, C'x = 6e5, C'y = 2.4e5
    N/m, Fz = 3000 N, parabolic pressure, c1 = 0.015 s/m, Case II) with a stiffer tread,
    c0 = 300 1/m (slip stiffness c0 a F_z = 22.5 F_z per unit slip, within the 15-25 F_z
    of passenger-car tyres), and a Stribeck curve mu_s = 1.2, mu_d = 0.7, v_delta = 10 m/s,
    delta = 1.  These four values are *chosen*, not taken from a measurement: they give a
    dry-asphalt-like steady curve, at 30 m/s a peak of 0.95 at 16 % slip falling to 0.73
    at lock (Burckhardt's dry asphalt: 1.17 at 17 %, 0.76 at lock).  With the paper's own
    c0 = 133 1/m and v_delta = 3.49 m/s the curve peaks at 37 % slip only 2 % above its
    locked value, so no ABS could shorten a stop much (docs/vehicle.md).
    """
    base = dict(c0x=300.0, c0y=300.0, mu_s=1.2, mu_d=0.7, v_s=10.0, delta=1.0)
    base.update(changes)
    return lugre_fig8(**base)


#: Rolling speed of Figs. 6-8 (m/s).
VR_FIG6 = 20.0
