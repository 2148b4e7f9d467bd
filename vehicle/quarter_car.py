"""Quarter car: body longitudinal motion and one braked/driven wheel with a pluggable
tyre (any model of :mod:`tyremodels.interface`).

State (:attr:`QuarterCar.state_names`): travelled distance ``x`` (m), body speed ``v``
(m/s), wheel speed ``omega`` (rad/s), then the tyre's own states.  Inputs: brake torque
``T_b`` >= 0 and drive torque ``T_d`` (N m), and the road friction level ``theta``.

Slip kinematics (ISO 8855, docs/vehicle.md): the contact centre moves forward with the
body, ``V_cx = v``; the rolling speed is ``V_r = omega R_e`` and the longitudinal sliding
velocity ``V_sx = v - omega R_e`` (braking: > 0, so sigma_x = -V_sx / V_r < 0 and
Fx < 0).  No lateral motion, no spin, pitch-free constant load ``F_z = m g``.

Equations: ``m dv/dt = F_x - f_roll m g - 0.5 rho C_d A v^2`` (resistances oppose motion
while v > 0), ``J d omega/dt = T_d - T_b - R_e F_x``; the brake is a friction torque, so
the wheel cannot be driven backwards by it: omega is kept >= 0 (a locked wheel stays
locked while the brake torque exceeds the tyre torque), and v >= 0 (the car stops).
"""

from __future__ import annotations

import numpy as np

from tyremodels.backend import ops_for

from .params import G, QuarterCarParams

VEHICLE_STATES = (("x", "m"), ("v", "m/s"), ("omega", "rad/s"))


class QuarterCar:
    """Quarter-car vehicle model (no tyre states of its own)."""

    def __init__(self, params: QuarterCarParams | None = None):
        self.params = params or QuarterCarParams()
        self.state_names = tuple(n for n, _ in VEHICLE_STATES)
        self.state_units = tuple(u for _, u in VEHICLE_STATES)

    def initial_state(self, v0: float) -> np.ndarray:
        """Free rolling at v0 (m/s)."""
        if not (np.isfinite(v0) and v0 > 0):
            raise ValueError(f"QuarterCar: initial speed v0 = {v0!r} must be > 0 (m/s)")
        return np.array([0.0, v0, v0 / self.params.R_e])

    def contact_inputs(self, xv, theta):
        """Tyre contact inputs (V_r, V_sx, V_sy, psi, F_z, theta) from the vehicle state."""
        ops = ops_for(xv)
        p = self.params
        Vr = p.R_e * ops.fmax(xv[2], 0.0)
        return ops.vertcat(Vr, xv[1] - Vr, 0.0, 0.0, p.Fz, theta)

    def resistance(self, v, ops):
        """Rolling resistance plus drag (N), zero at standstill."""
        p = self.params
        moving = ops.if_else(v > 1e-3, 1.0, v / 1e-3)
        return p.f_roll * p.m * G * moving + 0.5 * p.rho_CdA * v * v

    def accelerations(self, xv, Fx, T_b, T_d):
        """(dv/dt, d omega/dt) for the tyre force Fx (N) and torques (N m)."""
        ops = ops_for(xv, Fx)
        p = self.params
        dv = (Fx - self.resistance(xv[1], ops)) / p.m
        dw = (T_d - T_b - p.R_e * Fx) / p.J
        return dv, dw
