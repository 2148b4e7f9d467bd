"""Vehicle parameter sets (SI units), frozen keyword-only dataclasses."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from tyremodels._validate import require_nonnegative, require_positive

G = 9.81  # m/s^2


@dataclass(frozen=True, kw_only=True)
class QuarterCarParams:
    """One corner of a passenger car.

    The default carries F_z = m g = 3000 N, the load of the paper's tyre (Figs. 4-8).
    Inertia and radius are typical of a 205/55 R16 wheel (Pacejka 2012, App. 3; Savaresi
    & Tanelli 2010, Table 2.1).

    Attributes
    ----------
    m : float
        Corner (quarter-vehicle) mass (kg).
    J : float
        Wheel + brake disc rotational inertia (kg m^2).
    R_e : float
        Effective rolling radius (m); V_r = omega R_e.
    f_roll : float
        Rolling-resistance coefficient (-), force f_roll m g opposing motion.
    rho_CdA : float
        Air density times drag area of this corner (kg/m), drag 0.5 rho_CdA v^2 (N).
    """

    m: float = 3000.0 / G
    J: float = 1.2
    R_e: float = 0.31
    f_roll: float = 0.012
    rho_CdA: float = 0.25 * 1.2 * 0.7

    def __post_init__(self) -> None:
        o = "QuarterCarParams"
        for name in ("m", "J", "R_e"):
            object.__setattr__(self, name, require_positive(o, name, getattr(self, name)))
        for name in ("f_roll", "rho_CdA"):
            object.__setattr__(self, name, require_nonnegative(o, name, getattr(self, name)))

    @property
    def Fz(self) -> float:
        """Static normal load m g (N)."""
        return self.m * G

    def with_(self, **changes) -> QuarterCarParams:
        return replace(self, **changes)


@dataclass(frozen=True, kw_only=True)
class BrakeParams:
    """Hydraulic brake actuator (Savaresi & Tanelli 2010, Sect. 2.3: a first-order lag of
    about 10-20 ms and a few ms of pure delay).

    Attributes
    ----------
    tau : float
        Time constant of the pressure build-up (s).
    delay : float
        Transport delay (s).
    rate_max : float
        Largest torque rate (N m / s).
    T_max : float
        Largest brake torque (N m).
    """

    tau: float = 0.015
    delay: float = 0.004
    rate_max: float = 60000.0
    T_max: float = 2500.0

    def __post_init__(self) -> None:
        o = "BrakeParams"
        for name in ("tau", "rate_max", "T_max"):
            object.__setattr__(self, name, require_positive(o, name, getattr(self, name)))
        object.__setattr__(self, "delay", require_nonnegative(o, "delay", self.delay))
        if not math.isfinite(self.T_max):
            raise ValueError("BrakeParams.T_max must be finite")
