"""Vehicle reference speed from wheel speeds and the longitudinal accelerometer, as
production ABS builds it, and the truth oracle.

:class:`ReferenceSpeed` (the default speed source of the ABS experiment):

* starts from the fastest wheel at the first wheel-speed sample (the speed is not known
  beforehand, as in a car);
* predicts with the measured longitudinal specific force, ``v <- v + a_x dt``;
* when a wheel rolls stably (its speed within ``stable_slip`` of the estimate and its
  acceleration within ``accel_tol`` of the accelerometer's: free rolling, and the
  pressure-release peaks of ABS cycles) the estimate follows it with rate ``k_stable``
  (1/s) in both directions, and the accelerometer bias is learnt from the same error
  (rate ``k_bias``), which removes the drift an accelerometer bias causes; with the brakes
  released (every applied brake torque below ``T_free``, the inputs ``brake_inputs``) a
  wheel whose acceleration matches the accelerometer's rolls freely whatever its speed
  gap, so the window does not apply (otherwise an estimate that drifted more than
  ``stable_slip`` above the wheels at low speed is never corrected, the slip it implies
  makes a slip controller keep the brake released, and the car coasts);
* otherwise a wheel cannot turn faster than the car moves while it brakes, so the
  estimate is raised to the fastest wheel speed ``max_i omega_i R_e`` whenever that is
  higher (during ABS pressure-release phases the wheels spin back up to nearly the
  vehicle speed);
* it never goes below 0; without an accelerometer sample it predicts with the last one.

Its errors under braking (accelerometer bias integrated between wheel spin-ups, the slip
of the fastest wheel) are the realistic ones that turn into slip and friction errors;
docs/architecture.md reports their effect on the ABS stops.

:class:`TruthSpeed` returns the true vehicle speed and friction level: an oracle for
bounds and debugging, labelled ``oracle = True`` in every output.
"""

from __future__ import annotations

import math

import numpy as np

from tyremodels.layout import Layout
from vehicle.blocks import Estimate

ESTIMATES = Layout([("v", "m/s", "vehicle speed")])


class ReferenceSpeed:
    """Reference-speed estimator (module docstring).

    Parameters
    ----------
    wheel_channels : tuple of (sensor name, channel index)
        Where the wheel speeds (rad/s) arrive.
    accel_channel : (sensor name, channel index) or None
        Longitudinal specific force (m/s^2).
    R_e : float
        Nominal effective rolling radius (m).
    period : float
        Update period (s).
    stable_slip : float
        A wheel whose speed is within this fraction of the estimate, with a wheel
        acceleration within ``accel_tol`` (m/s^2) of the accelerometer's, rolls stably.
    k_stable : float
        Rate (1/s) with which the estimate follows a stably rolling wheel, both ways.
    tau_acc : float
        Time constant (s) of the wheel-acceleration filter of the stability test.
    k_bias : float
        Rate (1/s^2) with which the accelerometer bias is learnt from that correction (with
        ``k_stable`` a critically damped loop, time constant 0.2 s), bounded by ``bias_max``
        (m/s^2).
    brake_inputs : tuple of int
        Indices of the brake torques in the applied inputs ``u_applied`` (empty: unknown).
    T_free : float
        Brake torque (N m) below which a brake counts as released.
    """

    name = "reference-speed"
    oracle = False
    estimates = ESTIMATES

    def __init__(self, wheel_channels, accel_channel, R_e: float, period: float = 1e-3,
                 stable_slip: float = 0.04, accel_tol: float = 3.0, k_stable: float = 10.0,
                 k_bias: float = 25.0, bias_max: float = 2.0, tau_acc: float = 0.02,
                 brake_inputs: tuple = (), T_free: float = 20.0):
        if not wheel_channels:
            raise ValueError("ReferenceSpeed: at least one wheel-speed channel is needed")
        for name, value in (("R_e", R_e), ("period", period), ("k_stable", k_stable),
                            ("stable_slip", stable_slip), ("accel_tol", accel_tol), ("k_bias", k_bias)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ReferenceSpeed: {name} = {value!r} must be > 0")
        self.wheel_channels = tuple(tuple(c) for c in wheel_channels)
        self.accel_channel = None if accel_channel is None else tuple(accel_channel)
        self.R_e, self.period = R_e, period
        self.stable_slip, self.accel_tol = stable_slip, accel_tol
        self.k_stable, self.k_bias = k_stable, k_bias
        self.bias_max, self.tau_acc = bias_max, tau_acc
        self.brake_inputs, self.T_free = tuple(int(i) for i in brake_inputs), float(T_free)
        self.reset(0.0)

    def reset(self, t0: float = 0.0, x_true=None) -> None:
        self.v = math.nan
        self.t = t0
        self.ax = 0.0
        self.bias = 0.0
        self.wheels = {c: math.nan for c in self.wheel_channels}
        self._prev = {c: (math.nan, math.nan) for c in self.wheel_channels}
        self.wheel_acc = {c: 0.0 for c in self.wheel_channels}

    def _ingest(self, measurements):
        for m in measurements:
            for c in self.wheel_channels:
                if m.sensor == c[0]:
                    w = float(m.values[c[1]])
                    tv = m.t_valid if m.t_valid is not None else m.t
                    if math.isfinite(w):
                        w0, t0 = self._prev[c]
                        if math.isfinite(w0) and tv > t0:
                            a = (w - w0) * self.R_e / (tv - t0)
                            # first-order filter with time constant tau_acc over the reading interval
                            k = min(1.0, (tv - t0) / self.tau_acc)
                            self.wheel_acc[c] += k * (a - self.wheel_acc[c])
                        if not math.isfinite(t0) or tv > t0:
                            self._prev[c] = (w, tv)
                        self.wheels[c] = w
            if self.accel_channel and m.sensor == self.accel_channel[0]:
                a = float(m.values[self.accel_channel[1]])
                if math.isfinite(a):
                    self.ax = a

    def update(self, t: float, measurements, u_applied=None, truth=None) -> Estimate:
        self._ingest(measurements)
        speeds = [w * self.R_e for w in self.wheels.values() if math.isfinite(w)]
        dt = t - self.t
        self.t = t
        if not speeds:
            return Estimate(t, np.array([self.v]), np.array([math.nan]), "waiting for wheel speeds")
        fastest = max(speeds)
        if not math.isfinite(self.v):
            self.v = fastest
            return Estimate(t, np.array([self.v]), np.array([math.nan]), "initialised")
        a = self.ax - self.bias
        v = self.v + a * dt
        status = "predict"
        released = bool(self.brake_inputs) and u_applied is not None and \
            all(abs(float(u_applied[i])) < self.T_free for i in self.brake_inputs)
        window = math.inf if released else self.stable_slip * max(v, 1.0)
        stable = [s for s, acc in zip(speeds, self.wheel_acc.values(), strict=True)
                  if abs(v - s) <= window and abs(acc - a) <= self.accel_tol]
        err = 0.0
        if stable:  # follow a stably rolling wheel both ways
            err = max(stable) - v
            v += self.k_stable * dt * err
            status = "stable wheel"
        elif fastest > v:  # no wheel turns faster than the car moves while braking
            v, status = fastest, "wheel"
        if err:
            self.bias = min(max(self.bias - self.k_bias * dt * err, -self.bias_max), self.bias_max)
        self.v = max(v, 0.0)
        return Estimate(t, np.array([self.v]), np.array([math.nan]), status)


class TruthSpeed:
    """Oracle: the true vehicle speed (and friction level) from the plant state."""

    name = "truth"
    oracle = True
    estimates = Layout([("v", "m/s", "vehicle speed (truth)"), ("theta", "-", "road friction level (truth)")])

    def __init__(self, speed_output: str = "v", period: float = 1e-3, outputs: Layout | None = None):
        self.period = period
        self.outputs = outputs
        self.speed_output = speed_output

    def reset(self, t0: float = 0.0, x_true=None) -> None:
        pass

    def update(self, t: float, measurements, u_applied=None, truth=None) -> Estimate:
        if truth is None:
            raise ValueError("TruthSpeed is an oracle: the closed loop must pass the truth")
        v = float(truth.y[self.outputs.index(self.speed_output)])
        from vehicle.params import PARAMS

        theta = float(truth.p[PARAMS.index("theta")])
        return Estimate(t, np.array([v, theta]), np.zeros(2), "oracle")
