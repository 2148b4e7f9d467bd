"""Closed-loop simulation of a straight-line stop and the trajectory record."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .sensors import BrakeMeasurement

#: Trajectory columns: name -> unit (the DataFrame/CSV column is "name [unit]").
COLUMNS = {
    "t": "s", "x": "m", "v": "m/s", "omega": "rad/s", "wheel_speed": "m/s",
    "slip": "-", "Vsx": "m/s", "Fx": "N", "Fz": "N", "mu_used": "-", "theta": "-",
    "T_cmd": "N m", "T_brake": "N m", "wheel_decel": "m/s^2", "status": "-",
}


@dataclass
class Trajectory:
    """Recorded closed-loop run; one row per controller period."""

    rows: dict = field(default_factory=lambda: {k: [] for k in COLUMNS})
    tyre_states: list = field(default_factory=list)
    tyre_state_names: tuple = ()
    tyre_state_units: tuple = ()

    def append(self, **values) -> None:
        for k in COLUMNS:
            self.rows[k].append(values[k])

    def array(self, name: str) -> np.ndarray:
        return np.asarray(self.rows[name], dtype=float)

    def to_dataframe(self):
        import pandas as pd

        cols = {f"{k} [{u}]": self.rows[k] for k, u in COLUMNS.items()}
        if self.tyre_states:
            S = np.array(self.tyre_states)
            for j, (n, u) in enumerate(zip(self.tyre_state_names, self.tyre_state_units, strict=True)):
                cols[f"tyre.{n} [{u}]"] = S[:, j]
        return pd.DataFrame(cols)

    def to_csv(self, path) -> None:
        self.to_dataframe().to_csv(path, index=False)


def simulate_stop(plant, controller, brake, road, v0: float, *, t_max: float = 15.0,
                  v_stop: float = 0.05, x_max: float = float("inf"),
                  brake_onset: float = 0.0) -> Trajectory:
    """Emergency stop from v0 (m/s): the controller commands the brake every period
    ``plant.dt``; inputs are held (zero-order hold) over the period.  Stops when the
    vehicle speed falls below ``v_stop`` (m/s), at ``t_max`` (s) or after ``x_max`` (m).
    Tyre states are recorded too when there are at most 10 of them."""
    if not (np.isfinite(v0) and v0 > 0):
        raise ValueError(f"simulate_stop: initial speed {v0!r} must be > 0 (m/s)")
    veh = plant.vehicle
    R = veh.params.R_e
    x = np.concatenate([veh.initial_state(v0), plant.tyre.initial_state()])
    controller.reset()
    brake.reset()
    names = tuple(plant.tyre.state_names)
    units = tuple(plant.tyre.state_units)
    traj = Trajectory(tyre_state_names=names if len(names) <= 10 else (),
                      tyre_state_units=units if len(names) <= 10 else ())
    dt = plant.dt
    omega_prev = x[2]
    decel = 0.0
    n_max = int(np.ceil(t_max / dt))
    T = 0.0
    cmd = np.nan
    status = "idle"
    for k in range(n_max + 1):
        t = k * dt
        theta = float(road.theta(x[0]))
        w = [T, 0.0, theta]
        out = plant.outputs(x, w)
        if len(traj.tyre_state_names):
            traj.tyre_states.append(np.array(x[3:3 + len(traj.tyre_state_names)]))
        traj.append(t=t, x=x[0], v=x[1], omega=x[2], wheel_speed=x[2] * R, slip=out["slip"],
                    Vsx=out["Vsx"], Fx=out["Fx"], Fz=out["Fz"], mu_used=-out["Fx"] / out["Fz"],
                    theta=theta, T_cmd=cmd, T_brake=T, wheel_decel=decel,
                    status=status)
        if x[1] <= v_stop or k == n_max or x[0] >= x_max:
            break
        meas = BrakeMeasurement(omega=x[2], v=x[1], wheel_decel=decel, R_e=R)
        if t >= brake_onset:
            res = controller.step(meas)
            cmd, status = res.torque, res.status
        else:
            cmd, status = 0.0, "idle"
        T = brake.step(cmd)
        x = plant.step(x, [T, 0.0, theta])
        decel = 0.7 * decel + 0.3 * (x[2] - omega_prev) * R / dt  # filtered wheel decel
        omega_prev = x[2]
    return traj
