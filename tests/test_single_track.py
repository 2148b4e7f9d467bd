"""Single-track model: CommonRoad reference, linearisation, pluggable tyres."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from vehiclemodels.parameters_vehicle2 import parameters_vehicle2
from vehiclemodels.vehicle_dynamics_st import vehicle_dynamics_st

from tyremodels.backend import PY
from tyremodels.lumped import LumpedLuGre
from tyremodels.magic_formula import MagicFormulaTyre, mf_road
from tyremodels.params import lugre_passenger_car
from vehicle.plant import SingleTrackPlant
from vehicle.single_track import LinearLateralTyre, SingleTrack, SingleTrackParams


def _compare(amp, T=2.0, v0=20.0):
    P = parameters_vehicle2()
    st = SingleTrack(LinearLateralTyre(), LinearLateralTyre())
    f = 0.5  # Hz sine steer

    def delta(t):
        return amp * np.sin(2 * np.pi * f * t)

    def ddelta(t):
        return amp * 2 * np.pi * f * np.cos(2 * np.pi * f * t)

    cr = solve_ivp(lambda t, x: vehicle_dynamics_st(x, [ddelta(t), 0.0], P), (0, T),
                   [0, 0, 0, v0, 0, 0, 0], rtol=1e-11, atol=1e-12, dense_output=True)
    me = solve_ivp(lambda t, x: st.rhs(x, [delta(t), 0.0, 0.0, 1.0]), (0, T), st.initial_state(v0),
                   rtol=1e-11, atol=1e-12, dense_output=True)
    ts = np.linspace(0, T, 201)
    a, b = cr.sol(ts), me.sol(ts)
    yaw = np.max(np.abs(a[5] - b[5])) / np.max(np.abs(a[5]))
    beta = np.max(np.abs(a[6] - np.arctan2(b[4], b[3]))) / np.max(np.abs(a[6]))
    lat = np.max(np.abs(a[1] - b[1])) / np.max(np.abs(a[1]))
    return np.array([yaw, beta, lat])


def test_matches_commonroad_single_track_in_the_linear_limit():
    """With CommonRoad's linear tyres and vehicle 2 parameters both models agree up to
    terms of second order in the inputs, which differ by construction: CommonRoad keeps
    the speed |v| constant (a = 0 input) and linearises slip angles and beta, while this
    model keeps the longitudinal component -F_yf sin(delta) of the front force and the
    exact kinematics.  The difference therefore falls by 4 when the steering amplitude
    halves, down to the integrator tolerance in the limit."""
    e = [_compare(a) for a in (0.02, 0.01, 0.005)]
    print("relative differences (yaw rate, beta, lateral position):", e)
    assert np.all(e[0] / e[1] > 3.5) and np.all(e[1] / e[2] > 3.5)
    assert np.all(e[2] < 5e-4)


def test_linearisation_is_a_statespace_matching_finite_differences():
    import control

    p = lugre_passenger_car()
    st = SingleTrack(LumpedLuGre(p), LumpedLuGre(p))
    x0 = st.initial_state(20.0)
    w0 = np.array([0.01, 300.0, 0.0, 1.0])
    sys = st.linearize(x0, w0)
    assert isinstance(sys, control.StateSpace)
    n = len(st.state_names)
    assert sys.A.shape == (n, n) and sys.B.shape == (n, 4)
    f0 = st.rhs(x0, w0)
    for j in (3, 4, 5, 9):
        e = np.zeros(n)
        e[j] = 1e-6 * max(1.0, abs(x0[j]))
        fd = (st.rhs(x0 + e, w0) - st.rhs(x0 - e, w0)) / (2 * e[j])
        assert np.allclose(sys.A[:, j], fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(f0)))


@pytest.mark.parametrize("tyre", ["lumped", "magic-formula"])
def test_steer_left_brake_and_load_transfer(tyre):
    if tyre == "lumped":
        tf = tr = LumpedLuGre(lugre_passenger_car())
    else:
        tf = tr = MagicFormulaTyre(mf_road("dry"))
    st = SingleTrack(tf, tr)
    plant = SingleTrackPlant(st, 1e-3)
    x0 = st.initial_state(20.0)
    W = np.tile(np.array([[0.03], [1500.0], [0.0], [1.0]]), (1, 1500))
    X = plant.run_open_loop(x0, W)
    assert X[5, -1] > 0 and X[1, -1] > 0  # left steer: positive yaw rate, moves left
    assert X[3, -1] < 20.0 and X[8, -1] < -1.0  # braking decelerates
    uf, ur = st.contact_inputs(X[:9, -1], W[:, -1], PY)
    assert uf[4] > st.p.m * 9.81 * st.p.lr / (st.p.lf + st.p.lr)  # load moves forward


def test_params_validation():
    with pytest.raises(ValueError, match="brake_front"):
        SingleTrackParams(brake_front=1.5)
    with pytest.raises(ValueError, match="initial speed"):
        SingleTrack(LinearLateralTyre(), LinearLateralTyre()).initial_state(0.0)
