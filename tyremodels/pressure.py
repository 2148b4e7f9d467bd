"""Vertical pressure distributions q_z(xi) over the contact patch [0, 2a].

Coordinates follow the paper: ``xi`` runs from the leading edge (``xi = 0``) to the
trailing edge (``xi = 2a``); ``q_z`` is a line load in N/m whose integral is F_z.

The distributed and lumped models need, besides ``q`` itself, its derivative (the
boundary/nonlocal terms of Eqs. 49, 53, 60, 64) and a few moments
``m_n = int_0^{2a} (a - xi)^n q_z(xi) dxi``.  Built-in distributions give these in
closed form; a user distribution may provide only ``q`` and ``dq`` and the moments are
then computed by Gauss-Legendre quadrature.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ._validate import require_positive

#: Composite Gauss-Legendre rule on [-1, 1] (32 panels x 12 nodes) for user pressure
#: moments: robust to kinks (e.g. a triangular distribution) and exact for polynomials.
_gx, _gw = np.polynomial.legendre.leggauss(12)
_edges = np.linspace(-1.0, 1.0, 33)
_GL_X = (0.5 * (_edges[:-1, None] + _edges[1:, None])
         + 0.5 * np.diff(_edges)[:, None] * _gx[None, :]).ravel()
_GL_W = (0.5 * np.diff(_edges)[:, None] * _gw[None, :]).ravel()


@runtime_checkable
class PressureDistribution(Protocol):
    """What a model needs from a pressure distribution (line load, N/m)."""

    a: float
    Fz: float

    def q(self, xi: np.ndarray) -> np.ndarray:
        """Line load q_z(xi) in N/m, for xi in [0, 2a] (m)."""

    def dq(self, xi: np.ndarray) -> np.ndarray:
        """Derivative dq_z/dxi in N/m^2."""


@dataclass(frozen=True, kw_only=True)
class UniformPressure:
    """q_z = F_z / (2a): constant over the patch, nonzero at both edges."""

    a: float
    Fz: float
    name: str = "uniform"

    def __post_init__(self) -> None:
        require_positive("UniformPressure", "a", self.a)
        require_positive("UniformPressure", "Fz", self.Fz)

    def q(self, xi):
        return np.full_like(np.asarray(xi, dtype=float), self.Fz / (2.0 * self.a))

    def dq(self, xi):
        return np.zeros_like(np.asarray(xi, dtype=float))

    def moment(self, n: int) -> float:
        """int (a - xi)^n q dxi (N m^n)."""
        if n % 2:
            return 0.0
        return self.Fz * self.a**n / (n + 1)


@dataclass(frozen=True, kw_only=True)
class ParabolicPressure:
    """q_z = 3 F_z xi (2a - xi) / (4 a^3): zero at both edges, peak 3 F_z/(4a)."""

    a: float
    Fz: float
    name: str = "parabolic"

    def __post_init__(self) -> None:
        require_positive("ParabolicPressure", "a", self.a)
        require_positive("ParabolicPressure", "Fz", self.Fz)

    def q(self, xi):
        xi = np.asarray(xi, dtype=float)
        return 3.0 * self.Fz * xi * (2.0 * self.a - xi) / (4.0 * self.a**3)

    def dq(self, xi):
        xi = np.asarray(xi, dtype=float)
        return 3.0 * self.Fz * (2.0 * self.a - 2.0 * xi) / (4.0 * self.a**3)

    def moment(self, n: int) -> float:
        """int (a - xi)^n q dxi = 3 F_z a^n / ((n+1)(n+3)) for even n (N m^n)."""
        if n % 2:
            return 0.0
        return 3.0 * self.Fz * self.a**n / ((n + 1) * (n + 3))


def pressure_moment(p: PressureDistribution, n: int) -> float:
    """``int_0^{2a} (a - xi)^n q_z(xi) dxi``, closed form when available."""
    if hasattr(p, "moment"):
        return float(p.moment(n))
    xi = p.a * (1.0 + _GL_X)
    return float(np.sum(_GL_W * p.a * (p.a - xi) ** n * p.q(xi)))


def make_pressure(spec, a: float, Fz: float, owner: str = "params") -> PressureDistribution:
    """Resolve ``"uniform"``, ``"parabolic"`` or a user object into a distribution.

    A user object must provide ``q(xi)`` and ``dq(xi)``; its integral must equal F_z
    (checked to 1e-6 relative), otherwise the forces would not be consistent with the
    declared load.
    """
    if isinstance(spec, str):
        if spec == "uniform":
            return UniformPressure(a=a, Fz=Fz)
        if spec == "parabolic":
            return ParabolicPressure(a=a, Fz=Fz)
        raise ValueError(
            f"{owner}.pressure = {spec!r} is unknown; use 'uniform', 'parabolic' "
            "or an object with q(xi) and dq(xi)"
        )
    if not (callable(getattr(spec, "q", None)) and callable(getattr(spec, "dq", None))):
        raise TypeError(
            f"{owner}.pressure must be 'uniform', 'parabolic' or an object with methods "
            f"q(xi) and dq(xi); got {spec!r}"
        )
    xi = a * (1.0 + _GL_X)
    total = float(np.sum(_GL_W * a * np.asarray(spec.q(xi), dtype=float)))
    if not np.isfinite(total) or abs(total - Fz) > 1e-6 * Fz:
        raise ValueError(
            f"{owner}.pressure integrates to {total:.6g} N over [0, 2a] but Fz = {Fz:.6g} N"
        )
    return _UserPressure(a=a, Fz=Fz, inner=spec)


@dataclass(frozen=True, kw_only=True)
class _UserPressure:
    a: float
    Fz: float
    inner: object
    name: str = "user"

    def q(self, xi):
        return np.asarray(self.inner.q(np.asarray(xi, dtype=float)), dtype=float)

    def dq(self, xi):
        return np.asarray(self.inner.dq(np.asarray(xi, dtype=float)), dtype=float)

    def moment(self, n: int) -> float:
        if hasattr(self.inner, "moment"):
            return float(self.inner.moment(n))
        xi = self.a * (1.0 + _GL_X)
        return float(np.sum(_GL_W * self.a * (self.a - xi) ** n * self.q(xi)))
