"""Quarter car, actuators, roads and the ABS experiment."""

import json

import numpy as np
import pandas as pd
import pytest

from controllers.abs import NoABS, RuleBasedABS, SlipPI
from experiments import abs_experiment as ae
from experiments.cli import main
from tyremodels.algebraic import BrushSteadyTyre
from tyremodels.backend import NP
from tyremodels.lumped import LumpedLuGre
from tyremodels.params import brush_fig4, lugre_fig6
from vehicle.actuators import HydraulicBrake
from vehicle.params import BrakeParams, G, QuarterCarParams
from vehicle.plant import QuarterCarPlant
from vehicle.quarter_car import QuarterCar
from vehicle.roads import Road, road
from vehicle.simulate import simulate_stop

NO_RESISTANCE = QuarterCarParams(f_roll=0.0, rho_CdA=0.0)


class _Const:
    def __init__(self, th=1.0):
        self.th = th

    def theta(self, x):
        return self.th


def _lock_run(tyre, mu, v0=20.0):
    veh = QuarterCar(NO_RESISTANCE)
    plant = QuarterCarPlant(veh, tyre, 1e-3)
    brake = HydraulicBrake(BrakeParams(tau=1e-4, delay=0.0, rate_max=1e9), 1e-3)
    traj = simulate_stop(plant, NoABS(5000.0), brake, _Const(), v0, t_max=30.0, v_stop=1e-3)
    return traj


@pytest.mark.parametrize("which", ["brush algebraic", "lumped LuGre, no Stribeck"])
def test_locked_wheel_stops_in_v0_squared_over_2_g_mu(which):
    if which == "brush algebraic":
        tyre, mu = BrushSteadyTyre(brush_fig4(mu=0.8)), 0.8
    else:
        tyre, mu = LumpedLuGre(lugre_fig6("I", mu_s=0.8, mu_d=0.8)), 0.8
    v0 = 20.0
    traj = _lock_run(tyre, mu, v0)
    x_stop = traj.array("x")[-1]
    ideal = v0**2 / (2 * G * mu)
    assert traj.array("omega")[-1] == 0.0
    assert x_stop == pytest.approx(ideal, rel=0.01)


def test_free_rolling_wheel_keeps_slip_near_zero():
    veh = QuarterCar(QuarterCarParams())
    tyre = LumpedLuGre(ae.tyre_params())
    plant = QuarterCarPlant(veh, tyre, 1e-3)
    x = np.concatenate([veh.initial_state(25.0), tyre.initial_state()])
    for _ in range(2000):
        x = plant.step(x, [0.0, 0.0, 1.0])
    out = plant.outputs(x, [0.0, 0.0, 1.0])
    assert abs(out["slip"]) < 1e-3  # rolling resistance acts on the body, not the tyre
    assert x[1] < 25.0  # resistances slow the car


def test_energy_balance():
    """Kinetic energy lost = brake work + tyre sliding work + resistance work (1 %)."""
    qp = QuarterCarParams()
    veh = QuarterCar(qp)
    tyre = LumpedLuGre(ae.tyre_params())
    plant = QuarterCarPlant(veh, tyre, 1e-3, h_max=1e-4)
    brake = HydraulicBrake(BrakeParams(), 1e-3)
    traj = simulate_stop(plant, SlipPI(dt=1e-3), brake, _Const(), 25.0, t_max=10.0)
    t, v, w = traj.array("t"), traj.array("v"), traj.array("omega")
    Fx, Vsx, Tb = traj.array("Fx"), traj.array("Vsx"), traj.array("T_brake")
    ke = 0.5 * qp.m * v**2 + 0.5 * qp.J * w**2
    res = np.array([veh.resistance(vi, NP) for vi in v])
    power = -Fx * Vsx + Tb * w + res * v  # all dissipation terms are >= 0
    work = np.trapezoid(power, t)
    assert ke[0] - ke[-1] == pytest.approx(work, rel=0.01)


def _run(road_name, controller, tyre="lumped", speed=30.0, dt=1e-3):
    return ae.run(ae.AbsScenario(road=road_name, controller=controller, tyre=tyre, speed=speed,
                                 dt=dt), log=lambda *a: None)


@pytest.mark.parametrize("road_name", ["dry", "wet"])
def test_abs_prevents_lock_and_shortens_the_stop(road_name):
    locked = _run(road_name, "none")
    assert locked["wheel_lock_time_s"] > 0.8 * locked["stopping_time_s"]
    for ctrl in ("rule", "pi"):
        s = _run(road_name, ctrl)
        slip = s["_trajectory"].array("slip")
        t = s["_trajectory"].array("t")
        above = slip > 0.5
        # no spell of slip above 0.5 longer than 50 ms above the ABS deactivation speed
        # (2.5 m/s, where production ABS lets the wheel lock and slip is ill-defined)
        moving = s["_trajectory"].array("v") > 2.5
        runs, cur = [], 0
        for a, m in zip(above, moving, strict=True):
            cur = cur + 1 if (a and m) else 0
            runs.append(cur)
        assert max(runs) * (t[1] - t[0]) < 0.05, (ctrl, road_name)
        assert s["stopping_distance_m"] <= 0.9 * locked["stopping_distance_m"], (ctrl, road_name)


@pytest.mark.slow
@pytest.mark.parametrize("tyre", ["lumped", "magic-formula"])
@pytest.mark.parametrize("road_name", ["dry", "wet", "snow", "ice", "mu-jump"])
def test_never_more_than_2_percent_below_the_ideal_bound(tyre, road_name):
    # reduced size for CI: the long stops on snow and ice start from 15 m/s
    speed = 15.0 if road_name in ("snow", "ice") else 30.0
    for ctrl in ("pi", "rule", "none"):
        s = _run(road_name, ctrl, tyre, speed=speed)
        assert s["reached_standstill"]
        assert s["distance_over_ideal"] >= 0.98, (tyre, road_name, ctrl, s["distance_over_ideal"])


@pytest.mark.slow
def test_distributed_plant_on_dry():
    """The PDE tyre as the plant (reduced size: 15 m/s); it agrees with its lumped twin."""
    dist = _run("dry", "pi", "distributed", speed=15.0)
    assert dist["reached_standstill"] and dist["distance_over_ideal"] >= 0.98
    lump = _run("dry", "pi", "lumped", speed=15.0)
    print("distributed vs lumped stop:", dist["stopping_distance_m"], lump["stopping_distance_m"])
    assert dist["stopping_distance_m"] == pytest.approx(lump["stopping_distance_m"], rel=0.05)


def test_results_do_not_depend_on_the_controller_period():
    a = _run("dry", "pi", dt=1e-3)
    b = _run("dry", "pi", dt=5e-4)
    assert b["stopping_distance_m"] == pytest.approx(a["stopping_distance_m"], rel=0.01)


def test_brake_actuator_lag_delay_rate_and_saturation():
    p = BrakeParams(tau=0.01, delay=0.005, rate_max=1e5, T_max=1000.0)
    b = HydraulicBrake(p, 1e-3)
    out = [b.step(2000.0) for _ in range(200)]
    assert out[4] == 0.0 and out[5] > 0.0  # 5 ms transport delay
    assert max(out) == pytest.approx(1000.0)  # saturation
    assert np.max(np.diff([0.0, *out])) <= 1e5 * 1e-3 + 1e-9  # rate limit
    # first-order lag: 63 % of the step one time constant after the delay
    b2 = HydraulicBrake(BrakeParams(tau=0.01, delay=0.0, rate_max=1e9, T_max=1e4), 1e-3)
    resp = [b2.step(100.0) for _ in range(10)]
    assert resp[9] == pytest.approx(100.0 * (1 - np.exp(-1.0)), rel=1e-9)
    with pytest.raises(ValueError, match="not finite"):
        b.step(float("nan"))


def test_roads():
    assert road("dry").theta(5.0) == 1.0 and road("ice").theta(5.0) == pytest.approx(0.1)
    j = road("mu-jump", jump_at=20.0)
    assert j.theta(19.9) == 1.0 and j.theta(20.1) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="unknown road"):
        road("gravel")
    with pytest.raises(ValueError, match="patch"):
        Road("dry", 1.0, ((10.0, 5.0, 0.5),))


def test_scenario_validation():
    with pytest.raises(ValueError, match="road 'gravel'"):
        ae.AbsScenario(road="gravel")
    with pytest.raises(ValueError, match="speed"):
        ae.AbsScenario(speed=0.0)
    with pytest.raises(ValueError, match="controller 'mpc'"):
        ae.AbsScenario(controller="mpc")
    with pytest.raises(ValueError, match="must be > 0"):
        QuarterCar().initial_state(-3.0)
    with pytest.raises(ValueError, match="target slip"):
        SlipPI(target=1.5)


def test_abs_command_default_writes_results(tmp_path):
    out = tmp_path / "abs"
    assert main(["abs", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in ("initial_speed_mps", "stopping_distance_m", "stopping_time_s",
                "mean_deceleration_mps2", "peak_friction_coefficient", "ideal_stopping_distance_m",
                "wheel_lock_time_s", "slip_rms_error", "controller", "tyre"):
        assert key in summary
    assert summary["controller"] == "rule" and summary["tyre"] == "lumped"
    assert summary["initial_speed_mps"] == 30.0
    df = pd.read_csv(out / "trajectory.csv")
    assert {"t [s]", "v [m/s]", "slip [-]", "Fx [N]", "T_brake [N m]", "theta [-]"} <= set(df.columns)
    for name in ("abs.png", "slip_force.png"):
        assert (out / name).stat().st_size > 10_000
    assert main(["abs", "--speed", "-5", "--out", str(out)]) == 2


def test_rule_based_phases_cycle():
    s = _run("dry", "rule")
    status = s["_trajectory"].rows["status"]
    assert {"apply", "reduce", "hold", "reapply", "off"} <= set(status)
    assert RuleBasedABS().phase == "apply"


def test_bench_vehicle_runs(tmp_path):
    out = tmp_path / "bv"
    assert main(["bench-vehicle", "--out", str(out), "--repeat", "4"]) == 0
    data = json.loads((out / "bench_vehicle.json").read_text())
    assert len(data["rows"]) == 4 and all(r["real_time_factor"] > 0 for r in data["rows"])


def test_quarter_car_linearisation_and_steering_actuator():
    import control

    from vehicle.actuators import SteeringActuator

    veh = QuarterCar()
    tyre = LumpedLuGre(ae.tyre_params())
    x0 = np.concatenate([veh.initial_state(20.0), tyre.initial_state()])
    sys = veh.linearize(x0, [300.0, 0.0, 1.0], tyre)
    n = 3 + len(tyre.state_names)
    assert isinstance(sys, control.StateSpace) and sys.A.shape == (n, n)
    f = lambda x: veh.rhs(x, [300.0, 0.0, 1.0], tyre)  # noqa: E731
    e = np.zeros(n)
    e[2] = 1e-4
    assert np.allclose(sys.A[:, 2], (f(x0 + e) - f(x0 - e)) / 2e-4, rtol=1e-5, atol=1e-6)
    s = SteeringActuator(angle_max=0.1, rate_max=0.5, dt=0.01)
    out = [s.step(1.0) for _ in range(40)]
    assert np.max(np.diff([0.0, *out])) <= 0.5 * 0.01 + 1e-12 and max(out) == pytest.approx(0.1)


def test_trajectory_records_tyre_states_and_stops_at_distance(tmp_path):
    veh = QuarterCar()
    tyre = LumpedLuGre(ae.tyre_params())
    plant = QuarterCarPlant(veh, tyre, 1e-3)
    traj = simulate_stop(plant, SlipPI(), HydraulicBrake(), _Const(), 20.0, x_max=5.0)
    df = traj.to_dataframe()
    assert "tyre.Fx [N]" in df.columns and "tyre.zyx [m]" in df.columns
    assert 5.0 <= df["x [m]"].iloc[-1] < 5.1
