"""A linear lateral tyre (no states): the classic linear single-track tyre.

``Fy = mu C_S F_z alpha``, ``alpha = atan(-V_sy / V_cx)`` with ``V_cx = V_r + V_sx``, no
longitudinal force and no aligning moment: CommonRoad's linear single-track tyre
(normalised cornering stiffness C_S per unit load).  It has no friction limit, so
``theta`` does not enter; it serves the CommonRoad comparison and the closed-form linear
stability results (critical and characteristic speeds).
"""

from __future__ import annotations

from ._validate import require_positive
from .contact import IFZ, IVR, IVSX, IVSY
from .layout import Layout
from .protocol import TyreBase


class LinearLateralTyre(TyreBase):
    """Algebraic linear lateral tyre; ``mu C_S F_z`` is the cornering stiffness (N/rad)."""

    states = Layout()
    name = "linear lateral"
    longitudinal = False

    def __init__(self, mu: float = 1.0489, C_S: float = 21.92 / 1.0489):
        self.mu = require_positive("LinearLateralTyre", "mu", mu)
        self.C_S = require_positive("LinearLateralTyre", "C_S", C_S)

    def cornering_stiffness(self, Fz: float) -> float:
        """d Fy / d alpha at alpha = 0 (N/rad) for the load Fz (N)."""
        return self.mu * self.C_S * Fz

    def _forces(self, x, u, ops):
        Vcx = ops.fmax(u[IVR] + u[IVSX], 1e-3)
        alpha = ops.atan(-u[IVSY] / Vcx)
        return 0.0 * u[IVSX], self.mu * self.C_S * u[IFZ] * alpha, 0.0 * u[IVSX]
