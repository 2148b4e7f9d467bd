"""Brush model with vanishing sliding: numerical reference against the closed forms."""

import math

import numpy as np
import pytest
from helpers import at, rel_err

from tyremodels import SlipInputs, analytic
from tyremodels.distributed import simulate_brush
from tyremodels.params import brush_fig2

A = 0.075
SMOOTH = SlipInputs(
    sigma_x=lambda s: 0.1 * np.sin(20 * s),
    sigma_y=lambda s: 0.05 * (1 - np.cos(15 * s)),
    phi=lambda s: 0.5 * np.sin(10 * s),
)


def _errors(params, inputs, s_check, cells):
    ref = analytic.brush_flexible(params, inputs, s_check)
    out = []
    for n in cells:
        sol = simulate_brush(params, inputs, s_check[-1], n, keep="none")
        i = at(sol, s_check)
        out.append([rel_err(sol.Fx[i], ref.Fx), rel_err(sol.Fy[i], ref.Fy),
                    rel_err(sol.Mz[i], ref.Mz)])
    return np.array(out)


def test_flexible_converges_at_second_order_to_closed_form():
    s_check = np.arange(1, 21) * (2 * A / 5)  # on every grid below
    cells = [25, 50, 100, 200]
    err = _errors(brush_fig2(), SMOOTH, s_check, cells)
    order = np.log2(err[:-1] / err[1:])
    print("errors (Fx, Fy, Mz) per n_cells", cells, "\n", err, "\nobserved order\n", order)
    assert np.all(order[1:] >= 1.8), order
    assert np.all(err[-1] < 1e-4)


def test_fig2_case_within_1e3_of_peak_with_200_cells():
    p = brush_fig2()
    inp = SlipInputs(sigma_x=0.3, sigma_y=0.3)
    s_check = np.arange(0, 41) * (2 * A / 5)
    ref = analytic.brush_flexible(p, inp, s_check)
    sol = simulate_brush(p, inp, s_check[-1], 200)
    i = at(sol, s_check)
    ex, ey = rel_err(sol.Fx[i], ref.Fx), rel_err(sol.Fy[i], ref.Fy)
    print(f"Fig. 2, 200 cells: rel. error Fx {ex:.2e}, Fy {ey:.2e}")
    assert ex <= 1e-3 and ey <= 1e-3
    # The stress distributions agree too (Fig. 2 plots q = k u), to 1e-3 of their peak.
    ref_f = analytic.brush_flexible(p, inp, s_check[[1, 3, 5, 10]], xi=sol.xi)
    assert rel_err(sol.stress[i[[1, 3, 5, 10]]], ref_f.stress) < 1e-3


def test_closed_form_flexible_with_infinite_carcass_equals_rigid_closed_form():
    s = np.linspace(0, 0.6, 17)
    rigid = analytic.brush_rigid(brush_fig2(), SMOOTH, s)
    flex = analytic.brush_flexible(brush_fig2(Cx=math.inf, Cy=math.inf), SMOOTH, s)
    assert rel_err(flex.field, rigid.field) < 1e-10
    assert rel_err(flex.F, rigid.F) < 1e-10
    assert rel_err(flex.Mz, rigid.Mz) < 1e-10


@pytest.mark.parametrize("stiff", [1e10, 1e13])
def test_stiff_carcass_approaches_rigid(stiff):
    s = np.arange(1, 17) * (2 * A / 4)
    rigid = analytic.brush_rigid(brush_fig2(), SMOOTH, s)
    sol = simulate_brush(brush_fig2(Cx=stiff, Cy=stiff), SMOOTH, s[-1], 100, keep="none")
    i = at(sol, s)
    # compliance error ~ 2ak/C' plus the grid error (~1e-4 at 100 cells)
    tol = 2e-4 + 10 * 2 * A * 2.67e6 / stiff
    assert rel_err(sol.F[i], rigid.F) < tol


def test_rigid_numerical_equals_closed_form_exactly_for_constant_inputs():
    # With constant inputs the characteristic integration is exact; only the force
    # quadrature remains, and the field is piecewise linear with kinks on nodes.
    p = brush_fig2(Cx=math.inf, Cy=math.inf)
    inp = SlipInputs(sigma_x=-0.05, sigma_y=0.08, phi=0.0)
    sol = simulate_brush(p, inp, 0.3, 60)
    s = sol.s[::10]
    ref = analytic.brush_rigid(p, inp, s, xi=sol.xi)
    assert rel_err(sol.field[::10], ref.field) < 1e-12
    assert rel_err(sol.F[::10], ref.F) < 1e-12


def test_linear_steady_state():
    p = brush_fig2()
    sig = np.array([-0.02, 0.03])
    sol = simulate_brush(p, SlipInputs(sigma_x=sig[0], sigma_y=sig[1]), 80 * A, 100,
                         keep="none")  # 40 contact lengths: the relaxation tail is gone
    F_ss = 2 * A**2 * np.array([p.kx, p.ky]) * sig  # F = 2 a^2 k sigma
    assert sol.F[-1] == pytest.approx(F_ss, rel=1e-8)
    # Mz = k int (a - xi) sigma xi dxi = -2/3 k sigma_y a^3; the trapezoidal rule on this
    # quadratic integrand is off by exactly -k sigma a h^2 / 3.
    h = 2 * A / 100
    exact = -2 / 3 * p.ky * sig[1] * A**3
    assert sol.Mz[-1] == pytest.approx(exact - p.ky * sig[1] * A * h**2 / 3, rel=1e-8)
    assert sol.Mz[-1] == pytest.approx(exact, rel=3 * (h / (2 * A)) ** 2)
    # rigid carcass: exactly steady after one contact length
    r = simulate_brush(p.with_(Cx=math.inf, Cy=math.inf), SlipInputs(sigma_x=sig[0], sigma_y=sig[1]),
                       0.2, 100, keep="none")
    assert r.F[at(r, [2 * A])[0]] == pytest.approx(F_ss, rel=1e-12)


@pytest.mark.parametrize("friction", ["infinite", "limited"])
def test_carcass_relation_and_stress_integral(friction):
    p = brush_fig2()
    sol = simulate_brush(p, SMOOTH, 0.6, 80, friction=friction)
    assert np.allclose(sol.delta * np.array([p.Cx, p.Cy]), sol.F, rtol=1e-10, atol=1e-8)
    integral = np.trapezoid(sol.stress, sol.xi, axis=1)
    assert np.allclose(integral, sol.F, rtol=1e-12, atol=1e-8)
    mz = np.trapezoid((A - sol.xi) * sol.stress[:, :, 1], sol.xi, axis=1)
    assert np.allclose(mz, sol.Mz, rtol=1e-12, atol=1e-9)


def test_x_and_y_agree_when_parameters_agree():
    p = brush_fig2(Cx=3e5, Cy=3e5)
    f = lambda s: 0.1 * np.sin(12 * s) + 0.05  # noqa: E731
    sx = simulate_brush(p, SlipInputs(sigma_x=f), 0.6, 50, keep="none")
    sy = simulate_brush(p, SlipInputs(sigma_y=f), 0.6, 50, keep="none")
    assert np.allclose(sx.Fx, sy.Fy, rtol=1e-13, atol=1e-9)
    assert np.allclose(sx.Fy, 0) and np.allclose(sy.Fx, 0)


def test_signs_braking_and_lateral_sliding():
    p = brush_fig2()
    # Braking: the contact point slides forward, V_sx > 0, sigma_x = -V_sx / V_r < 0.
    brake = simulate_brush(p, SlipInputs(sigma_x=-0.05), 0.6, 50, keep="none")
    assert np.all(brake.Fx[1:] < 0)
    # Lateral sliding to the left (V_sy > 0): restoring force to the right (Fy < 0)
    # and a positive aligning moment (the resultant acts behind the patch centre).
    lat = simulate_brush(p, SlipInputs(sigma_y=-0.05), 0.6, 50, keep="none")
    assert np.all(lat.Fy[1:] < 0) and np.all(lat.Mz[2:] > 0)


def test_keep_selected_distances_only():
    p = brush_fig2()
    sol = simulate_brush(p, SlipInputs(sigma_x=0.1), 0.3, 40, keep=[0.0, 0.15, 0.3])
    assert sol.field.shape == (3, 41, 2)
    assert np.allclose(sol.meta["field_s"], [0.0, 0.15, 0.3])
    none = simulate_brush(p, SlipInputs(sigma_x=0.1), 0.3, 40, keep=None)
    assert none.field is None and none.Fx.shape == sol.Fx.shape
    assert np.array_equal(none.Fx, sol.Fx)


def test_trace_solves_the_delay_differential_equations():
    """Eqs. (31)-(32): d u(2a,s)/ds = beta u(2a,s) + gamma sigma - a phi e_y + ..."""
    p = brush_fig2()
    inp = SlipInputs(sigma_x=lambda s: 0.1 * np.cos(9 * s), sigma_y=0.05,
                     phi=lambda s: 0.4 * np.sin(7 * s))
    sol = analytic.brush_flexible(p, inp, [0.9])
    T = sol.meta["trace"]
    k = np.array([p.kx, p.ky])
    C = np.array([p.Cx, p.Cy])
    beta, gamma = k / (C + 2 * A * k), C / (C + 2 * A * k)
    sig = lambda s: np.stack([0.1 * np.cos(9 * s), 0.05 + 0 * s], -1)  # noqa: E731
    phi = lambda s: 0.4 * np.sin(7 * s)  # noqa: E731
    Phi = lambda s: 0.4 * (1 - np.cos(7 * s)) / 7  # noqa: E731  (int_0^s phi)
    ey = np.array([0.0, 1.0])
    eps = 1e-6
    s1 = np.array([0.03, 0.07, 0.12])  # s < 2a: Eq. (31), u0 = 0
    dT = (T(s1 + eps) - T(s1 - eps)) / (2 * eps)
    rhs = beta * T(s1) + gamma * sig(s1) + ey * (-A * phi(s1) + Phi(s1))[:, None]
    assert np.allclose(dT, rhs, rtol=1e-6, atol=1e-9)
    s2 = np.array([0.2, 0.41, 0.77])  # s >= 2a: Eq. (32)
    d = s2 - 2 * A
    dT = (T(s2 + eps) - T(s2 - eps)) / (2 * eps)
    rhs = (beta * (T(s2) - T(d)) + gamma * (sig(s2) - sig(d))
           + ey * (-A * (phi(s2) + phi(d)) + Phi(s2) - Phi(d))[:, None])
    assert np.allclose(dT, rhs, rtol=1e-6, atol=1e-9)


def test_closed_form_force_obeys_carcass_balance():
    """dF/ds = K (2a sigma' - u(2a)) with sigma' = gamma sigma + beta u(2a)  (Eqs. 26-27)."""
    p = brush_fig2()
    inp = SlipInputs(sigma_x=0.2, sigma_y=lambda s: 0.1 * np.sin(5 * s))
    s = np.array([0.05, 0.2, 0.5])
    eps = 1e-6
    sol = analytic.brush_flexible(p, inp, np.concatenate([s - eps, s + eps, s]))
    dF = (sol.F[3:6] - sol.F[0:3]) / (2 * eps)
    T = sol.meta["trace"](s)
    k = np.array([p.kx, p.ky])
    C = np.array([p.Cx, p.Cy])
    sig = np.stack([0.2 + 0 * s, 0.1 * np.sin(5 * s)], -1)
    sig_p = C / (C + 2 * A * k) * sig + k / (C + 2 * A * k) * T
    assert np.allclose(dF, k * (2 * A * sig_p - T), rtol=1e-5)
    assert np.allclose(sol.F[6:], np.array([p.Cx, p.Cy]) * sol.delta[6:])
