"""What a braking controller measures."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BrakeMeasurement:
    omega: float  # wheel speed (rad/s)
    v: float  # vehicle speed (m/s)
    wheel_decel: float  # R_e d omega / dt (m/s^2), negative when the wheel slows down
    R_e: float  # effective rolling radius (m)

    @property
    def slip(self) -> float:
        """Braking slip (v - omega R) / v in [0, 1] (practical slip, positive braking)."""
        return (self.v - self.omega * self.R_e) / self.v if self.v > 0.5 else 0.0
