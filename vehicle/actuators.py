"""Actuators at the controller period: hydraulic brake and steering."""

from __future__ import annotations

from collections import deque

import numpy as np

from .params import BrakeParams


class HydraulicBrake:
    """Brake torque actuator: transport delay, first-order lag, rate limit and
    saturation to [0, T_max] (N m), discretised exactly for the lag at period dt."""

    def __init__(self, params: BrakeParams | None = None, dt: float = 1e-3):
        self.params = params or BrakeParams()
        self.dt = float(dt)
        self.n_delay = int(round(self.params.delay / self.dt))
        self.alpha = 1.0 - np.exp(-self.dt / self.params.tau)
        self.reset()

    def reset(self, torque: float = 0.0) -> None:
        self.torque = float(torque)
        self.queue = deque([float(torque)] * self.n_delay)

    def step(self, command: float) -> float:
        """Apply one period with the commanded torque (N m); returns the new torque."""
        if not np.isfinite(command):
            raise ValueError(f"HydraulicBrake: commanded torque {command!r} is not finite")
        p = self.params
        self.queue.append(min(max(float(command), 0.0), p.T_max))
        delayed = self.queue.popleft()
        target = self.torque + self.alpha * (delayed - self.torque)
        max_step = p.rate_max * self.dt
        self.torque = min(max(target, self.torque - max_step, 0.0), self.torque + max_step, p.T_max)
        return self.torque


class SteeringActuator:
    """Road-wheel angle with rate and angle limits (rad, rad/s)."""

    def __init__(self, angle_max: float = 0.6, rate_max: float = 1.0, dt: float = 1e-3):
        self.angle_max, self.rate_max, self.dt = angle_max, rate_max, dt
        self.angle = 0.0

    def step(self, command: float) -> float:
        d = np.clip(command - self.angle, -self.rate_max * self.dt, self.rate_max * self.dt)
        self.angle = float(np.clip(self.angle + d, -self.angle_max, self.angle_max))
        return self.angle
