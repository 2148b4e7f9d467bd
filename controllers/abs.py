"""Braking controllers: no ABS, a rule-based ABS and a slip-tracking PI controller.

All are configured at construction and return a :class:`ControlResult` each period.
Measurements (:class:`vehicle.sensors.BrakeMeasurement`): wheel speed, vehicle speed and the wheel
deceleration; the vehicle speed is taken as known (a reference-speed estimator belongs
to the estimation issue).
"""

from __future__ import annotations

from dataclasses import dataclass

from vehicle.sensors import BrakeMeasurement


@dataclass(frozen=True)
class ControlResult:
    torque: float  # brake torque command (N m)
    status: str  # controller phase or "ok"


class NoABS:
    """Full brake torque: the wheel locks."""

    name = "none"

    def __init__(self, T_max: float = 2500.0):
        self.T_max = T_max

    def reset(self) -> None:
        pass

    def step(self, m: BrakeMeasurement) -> ControlResult:
        return ControlResult(self.T_max, "full")


class RuleBasedABS:
    """Industrial-style ABS logic driven by wheel deceleration and slip thresholds
    (Savaresi & Tanelli 2010, Ch. 4; Bosch ABS phases): *apply* (fast build-up),
    *reduce* when the wheel decelerates past ``-a_dec`` with slip above ``slip_on``,
    *hold* once the deceleration has recovered, and *reapply* slowly when the wheel
    re-accelerates past ``+a_acc``, the slip falls below ``slip_off`` or the hold has lasted
    ``hold_max``.  Beyond ``slip_deep`` the pressure is dumped at ``rate_dump``; below
    ``v_off`` the ABS is off and the wheel may lock, as in production systems.

    Parameters (SI): torque rates in N m/s, thresholds in m/s^2 and (-).
    """

    name = "rule"

    def __init__(self, dt: float = 1e-3, T_max: float = 2500.0, rate_apply: float = 30000.0,
                 rate_reapply: float = 8000.0, rate_reduce: float = 20000.0,
                 a_dec: float = 25.0, a_acc: float = 8.0, slip_on: float = 0.16,
                 slip_off: float = 0.10, slip_deep: float = 0.3, hold_max: float = 0.04,
                 rate_dump: float = 80000.0, v_off: float = 2.5):
        self.dt, self.T_max, self.hold_max = dt, T_max, hold_max
        self.rate_dump, self.v_off = rate_dump, v_off
        self.rate_apply, self.rate_reapply, self.rate_reduce = rate_apply, rate_reapply, rate_reduce
        self.a_dec, self.a_acc = a_dec, a_acc
        self.slip_on, self.slip_off, self.slip_deep = slip_on, slip_off, slip_deep
        self.reset()

    def reset(self) -> None:
        self.T = 0.0
        self.phase = "apply"
        self.cycles = 0
        self.t_hold = 0.0

    def step(self, m: BrakeMeasurement) -> ControlResult:
        s, a = m.slip, m.wheel_decel
        if m.v < self.v_off or self.phase == "off":
            # below the deactivation speed production ABS lets the wheel lock
            self.phase = "off"
            self.T = min(self.T + self.rate_apply * self.dt, self.T_max)
            return ControlResult(self.T, self.phase)
        if self.phase in ("apply", "reapply"):
            if (a < -self.a_dec and s > self.slip_on) or s > self.slip_deep:
                self.phase = "reduce"
                self.cycles += 1
        elif self.phase == "reduce":
            if a > -self.a_dec and s < self.slip_deep:
                self.phase = "hold"
                self.t_hold = 0.0
        elif self.phase == "hold":
            self.t_hold += self.dt
            if s > self.slip_deep:
                self.phase = "reduce"
            elif a > self.a_acc or s < self.slip_off or self.t_hold > self.hold_max:
                self.phase = "reapply"
        rate = {"apply": self.rate_apply, "reapply": self.rate_reapply,
                "reduce": -(self.rate_dump if s > self.slip_deep else self.rate_reduce),
                "hold": 0.0}[self.phase]
        self.T = min(max(self.T + rate * self.dt, 0.0), self.T_max)
        return ControlResult(self.T, self.phase)


class SlipPI:
    """Slip-tracking PI controller with anti-windup (conditional integration: the
    integrator freezes while the command saturates and the error would push it further).

    ``T = T_ff + kp e + ki int e``, ``e = target - slip``; T_ff is a feedforward guess of
    the torque at the target slip (N m).
    """

    name = "pi"

    def __init__(self, target: float = 0.15, kp: float = 4000.0, ki: float = 60000.0,
                 T_ff: float = 500.0, T_max: float = 2500.0, dt: float = 1e-3):
        if not 0 < target < 1:
            raise ValueError(f"SlipPI: target slip {target!r} must be in (0, 1)")
        self.target, self.kp, self.ki, self.T_ff, self.T_max, self.dt = target, kp, ki, T_ff, T_max, dt
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0

    def step(self, m: BrakeMeasurement) -> ControlResult:
        e = self.target - m.slip
        raw = self.T_ff + self.kp * e + self.ki * (self.integral + e * self.dt)
        T = min(max(raw, 0.0), self.T_max)
        saturated = raw != T
        if not saturated or (raw > self.T_max and e < 0) or (raw < 0 and e > 0):
            self.integral += e * self.dt
        return ControlResult(T, "saturated" if saturated else "ok")


CONTROLLERS = {"none": NoABS, "rule": RuleBasedABS, "pi": SlipPI}
