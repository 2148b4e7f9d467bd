"""Straight-line emergency stop with ABS: ``testbench abs``.

A scenario is declared by road, controller, tyre and initial speed; the runner builds
the quarter-car plant, the hydraulic brake and the controller, simulates the stop and
writes ``trajectory.csv``, ``abs.png``, ``slip_force.png`` and ``summary.json``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from controllers.abs import CONTROLLERS
from tyremodels.distributed_time import DistributedLuGreTyre
from tyremodels.interface import contact_inputs
from tyremodels.lumped import LumpedLuGre
from tyremodels.magic_formula import MagicFormulaTyre, mf_road
from tyremodels.params import lugre_passenger_car
from vehicle.actuators import HydraulicBrake
from vehicle.params import BrakeParams, G, QuarterCarParams
from vehicle.plant import QuarterCarPlant
from vehicle.quarter_car import QuarterCar
from vehicle.roads import road as make_road
from vehicle.simulate import simulate_stop

TYRES = ("lumped", "distributed", "magic-formula")
ROADS = ("dry", "wet", "snow", "ice", "mu-jump")


@dataclass(frozen=True)
class AbsScenario:
    road: str = "dry"
    controller: str = "rule"
    tyre: str = "lumped"
    speed: float = 30.0  # m/s
    dt: float = 1e-3  # controller period (s)
    n_cells: int = 100  # distributed tyre

    def __post_init__(self) -> None:
        if self.road not in ROADS:
            raise ValueError(f"road {self.road!r} is unknown; use one of {ROADS}")
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller {self.controller!r} is unknown; use one of {tuple(CONTROLLERS)}")
        if self.tyre not in TYRES:
            raise ValueError(f"tyre {self.tyre!r} is unknown; use one of {TYRES}")
        if not (np.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"speed {self.speed!r} must be > 0 (m/s)")
        if not (np.isfinite(self.dt) and 0 < self.dt <= 0.02):
            raise ValueError(f"controller period dt = {self.dt!r} must be in (0, 0.02] s")


def tyre_params():
    """The LuGre tyre of the vehicle experiments (see ``lugre_passenger_car``)."""
    return lugre_passenger_car()


def build_tyre(sc: AbsScenario, rd):
    """Tyre model and the map road theta -> tyre theta."""
    if sc.tyre == "lumped":
        return LumpedLuGre(tyre_params()), (lambda th: th)
    if sc.tyre == "distributed":
        return DistributedLuGreTyre(tyre_params(), sc.n_cells), (lambda th: th)
    base = rd.base
    return MagicFormulaTyre(mf_road(rd.name, relax_x=0.12, relax_y=0.2)), (lambda th: th / base)


def steady_mu(tyre, v: float, theta: float, slips=None):
    """Steady |Fx| / Fz versus braking slip at vehicle speed v (a physical curve of the
    plant tyre; the distributed tyre uses its lumped twin, identical in steady state)."""
    if slips is None:
        slips = np.concatenate([np.linspace(0.002, 0.3, 150), np.linspace(0.31, 1.0, 70)])
    if isinstance(tyre, DistributedLuGreTyre):
        tyre = LumpedLuGre(tyre.params)
    Fz = 3000.0
    mu = []
    for s in slips:
        u = contact_inputs(v * (1 - s), v * s, 0.0, 0.0, Fz, theta)
        if isinstance(tyre, LumpedLuGre):
            F = tyre.forces(tyre.steady_state(u), u)[0]
        elif isinstance(tyre, MagicFormulaTyre):
            F = MagicFormulaTyre(tyre.params, relaxation=False).forces(np.zeros(0), u)[0]
        else:
            F = tyre.forces(tyre.initial_state(), u)[0]
        mu.append(-float(F) / Fz)
    return np.asarray(slips), np.asarray(mu)


def peak_mu(tyre, v: float, theta: float) -> float:
    """Peak of the steady |Fx| / Fz over braking slip at speed v: a coarse scan refined
    around its maximum."""
    s, mu = steady_mu(tyre, v, theta, np.linspace(0.01, 1.0, 45))
    k = int(np.argmax(mu))
    lo, hi = s[max(k - 1, 0)], s[min(k + 1, s.size - 1)]
    s2, mu2 = steady_mu(tyre, v, theta, np.linspace(lo, hi, 25))
    return float(max(np.max(mu2), np.max(mu)))


def ideal_stopping_distance(tyre, qp: QuarterCarParams, v0: float, theta_of_x, tmap) -> float:
    """Braking at the peak of the steady curve all the way, with the same resistances:
    ``int_0^v0 m v / (mu_peak(v) F_z + F_roll + F_aero(v)) dv`` (m).  mu_peak(v) is
    evaluated on 12 speeds and interpolated; on a road with a friction change the
    integral follows the distance travelled."""
    v_nodes = np.linspace(0.2, max(v0, 1.0), 12)
    thetas = sorted({float(tmap(float(theta_of_x(x)))) for x in np.linspace(0, 2000, 401)})
    table = {th: np.array([peak_mu(tyre, v, th) for v in v_nodes]) for th in thetas}
    x = 0.0
    v_grid = np.linspace(max(v0, 1.0), 0.0, 400)
    for v_hi, v_lo in zip(v_grid[:-1], v_grid[1:], strict=True):
        v_mid = 0.5 * (v_hi + v_lo)
        th = float(tmap(float(theta_of_x(x))))
        mu_pk = float(np.interp(v_mid, v_nodes, table[th]))
        decel_force = mu_pk * qp.Fz + qp.f_roll * qp.m * G + 0.5 * qp.rho_CdA * v_mid**2
        x += qp.m * v_mid * (v_hi - v_lo) / decel_force
    return x


def metrics(traj, sc: AbsScenario, tyre, qp, rd, tmap) -> dict:
    t, x, v = traj.array("t"), traj.array("x"), traj.array("v")
    slip = traj.array("slip")
    # distance and time to standstill: extrapolate the last sample with its deceleration
    a_end = max((v[-2] - v[-1]) / (t[-1] - t[-2]), 1e-3) if len(v) > 1 else 1.0
    stop_x = float(x[-1] + v[-1] ** 2 / (2 * a_end))
    stop_t = float(t[-1] + v[-1] / a_end)
    slips, mu = steady_mu(tyre, sc.speed, tmap(rd.base))
    dt = t[1] - t[0]
    res = {
        "initial_speed_mps": sc.speed,
        "stopping_distance_m": stop_x,
        "stopping_time_s": stop_t,
        "mean_deceleration_mps2": sc.speed / stop_t,
        "peak_friction_coefficient": float(np.max(mu)),
        "peak_slip": float(slips[np.argmax(mu)]),
        "locked_friction_coefficient": float(mu[-1]),
        "ideal_stopping_distance_m": ideal_stopping_distance(tyre, qp, sc.speed, rd.theta, tmap),
        "wheel_lock_time_s": float(np.sum(slip > 0.9) * dt),
        "slip_rms_error": None,
        "controller": sc.controller,
        "tyre": sc.tyre,
        "road": sc.road,
        "controller_period_s": sc.dt,
        "reached_standstill": bool(v[-1] <= 0.05 + 1e-12),
    }
    res["distance_over_ideal"] = res["stopping_distance_m"] / res["ideal_stopping_distance_m"]
    if sc.controller == "pi":
        target = CONTROLLERS["pi"]().target
        m = (v > 1.0) & (t > 0.2)
        res["slip_rms_error"] = float(np.sqrt(np.mean((slip[m] - target) ** 2))) if m.any() else None
    return res


def run(sc: AbsScenario, out=None, log=print) -> dict:
    """Simulate the scenario; write files into ``out`` if given.  Returns the summary."""
    rd = make_road(sc.road)
    qp = QuarterCarParams()
    tyre, tmap = build_tyre(sc, rd)
    veh = QuarterCar(qp)
    plant = QuarterCarPlant(veh, tyre, sc.dt)
    brake = HydraulicBrake(BrakeParams(), sc.dt)
    ctrl_cls = CONTROLLERS[sc.controller]
    kw = {"T_max": brake.params.T_max}
    if sc.controller != "none":
        kw["dt"] = sc.dt
    controller = ctrl_cls(**kw)

    class _Road:  # tyre-specific friction level along the road
        def theta(self, xx):
            return tmap(rd.theta(xx))

    log(f"[abs] {sc.road} road, {sc.controller} controller, {sc.tyre} tyre, {sc.speed:g} m/s")
    traj = simulate_stop(plant, controller, brake, _Road(), sc.speed, t_max=120.0)
    summary = metrics(traj, sc, tyre, qp, rd, tmap)
    summary["scenario"] = asdict(sc)
    log(f"[abs] stopped in {summary['stopping_distance_m']:.2f} m "
        f"(ideal {summary['ideal_stopping_distance_m']:.2f} m), "
        f"{summary['stopping_time_s']:.2f} s, wheel locked {summary['wheel_lock_time_s']:.3f} s")
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        traj.to_csv(out / "trajectory.csv")
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
        _plots(traj, tyre, sc, rd, tmap, out)
        log(f"[abs] wrote {out}/summary.json, trajectory.csv, abs.png, slip_force.png")
    summary["_trajectory"] = traj
    return summary


def _plots(traj, tyre, sc, rd, tmap, out: Path):
    from .plotting import STYLE, plt

    t = traj.array("t")
    with plt.rc_context(STYLE):
        f, ax = plt.subplots(5, 1, figsize=(6.5, 8.5), sharex=True)
        ax[0].plot(t, traj.array("v"), label="vehicle $v$")
        ax[0].plot(t, traj.array("wheel_speed"), label=r"wheel $\omega R_e$")
        ax[0].set_ylabel("speed (m/s)")
        ax[0].legend()
        ax[1].plot(t, traj.array("slip"))
        ax[1].set_ylabel("braking slip (-)")
        ax[2].plot(t, -traj.array("Fx"), label="$-F_x$")
        ax[2].set_ylabel("tyre force (N)")
        ax[3].plot(t, traj.array("T_cmd"), lw=0.8, label="command")
        ax[3].plot(t, traj.array("T_brake"), label="actual")
        ax[3].set_ylabel("brake torque (N m)")
        ax[3].legend()
        ax[4].plot(t, traj.array("theta"))
        ax[4].set_ylabel(r"road friction $\theta$ (-)")
        ax[4].set_xlabel("time (s)")
        f.suptitle(f"ABS stop: {sc.road}, {sc.controller} controller, {sc.tyre} tyre, "
                   f"{sc.speed:g} m/s", fontsize=9)
        f.tight_layout()
        f.savefig(out / "abs.png")
        plt.close(f)
        f, ax = plt.subplots(figsize=(4.5, 3.2))
        for v in (sc.speed, 0.5 * sc.speed, 0.2 * sc.speed):
            s, mu = steady_mu(tyre, v, tmap(rd.base))
            ax.plot(s, mu, lw=0.8, label=f"steady, {v:.0f} m/s")
        ax.plot(traj.array("slip"), traj.array("mu_used"), "k", lw=0.6, alpha=0.8, label="run")
        ax.set_xlabel("braking slip (-)")
        ax.set_ylabel(r"$-F_x / F_z$ (-)")
        ax.set_xlim(0, 1)
        ax.legend(fontsize=6)
        f.tight_layout()
        f.savefig(out / "slip_force.png")
        plt.close(f)
