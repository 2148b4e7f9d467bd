"""Brush model with limited friction (Sect. 3.3) and the steady characteristics."""

import math

import numpy as np
import pytest
from helpers import at, rel_err
from scipy.integrate import quad

from tyremodels import SlipInputs, steady
from tyremodels.distributed import simulate_brush
from tyremodels.params import brush_fig4

A = 0.075


def test_steady_parabolic_matches_classic_formula():
    p = brush_fig4()
    sig = np.linspace(-0.3, 0.3, 61)
    c = steady.brush_steady(p, sig, 0.0)
    assert rel_err(c.Fx, steady.brush_parabolic_closed_form(p, sig)) < 1e-6
    # combined isotropic slip: |F| follows the same curve in |sigma|, F parallel to sigma
    cc = steady.brush_steady(p, 0.06, 0.08)
    assert math.hypot(float(cc.Fx), float(cc.Fy)) == pytest.approx(
        float(steady.brush_parabolic_closed_form(p, 0.1)), rel=1e-6)
    assert float(cc.Fy) / float(cc.Fx) == pytest.approx(0.08 / 0.06, rel=1e-9)


def test_steady_moment_against_independent_quadrature():
    p = brush_fig4()
    k, mu, Fz = p.ky, p.mu, p.Fz
    for sig in (0.02, 0.05, 0.1):
        xs = 2 * A * (1 - 2 * A**2 * k * sig / (3 * mu * Fz))  # breakaway point
        def q(x):
            return 3 * Fz * x * (2 * A - x) / (4 * A**3)

        def stick(x, sig=sig):
            return k * sig * x

        mz = (quad(lambda x: (A - x) * stick(x), 0, xs)[0]
              + quad(lambda x: (A - x) * mu * q(x), xs, 2 * A)[0])
        fy = quad(stick, 0, xs)[0] + quad(lambda x: mu * q(x), xs, 2 * A)[0]
        c = steady.brush_steady(p, 0.0, sig)
        assert float(c.Mz) == pytest.approx(mz, rel=1e-5)
        assert float(c.Fy) == pytest.approx(fy, rel=1e-6)


def test_linear_limit_of_steady():
    p = brush_fig4()
    c = steady.brush_steady(p, 0.01, -0.02, friction="infinite", n_cells=400)
    assert float(c.Fx) == pytest.approx(2 * A**2 * p.kx * 0.01, rel=1e-12)
    assert float(c.Fy) == pytest.approx(2 * A**2 * p.ky * -0.02, rel=1e-12)


@pytest.mark.parametrize("pressure", ["parabolic", "uniform"])
def test_transient_reaches_steady_state(pressure):
    p = brush_fig4(pressure=pressure)
    inp = SlipInputs(sigma_x=-0.08, sigma_y=0.05, phi=0.5)
    ss = steady.brush_steady(p, -0.08, 0.05, 0.5, n_cells=16000)
    flex = simulate_brush(p, inp, 3.0, 200, friction="limited", keep="none")
    errs = []
    for n in (100, 200, 400):
        rigid = simulate_brush(p.with_(Cx=math.inf, Cy=math.inf), inp, 0.3, n,
                               friction="limited", keep="none")
        errs.append(max(abs(rigid.Fx[-1] / ss.Fx - 1), abs(rigid.Fy[-1] / ss.Fy - 1)))
    # Combined slip with spin: the sliding direction rotates along the patch and the
    # projection onto the traction bound (a backward-Euler step of the sliding flow) is
    # first order there; pure slip is second order (next test).
    print(pressure, "steady error at 100/200/400 cells:", errs)
    assert errs[0] / errs[1] > 1.8 and errs[1] / errs[2] > 1.8 and errs[2] < 2e-4
    # flexible carcass: same steady state as the rigid one at the same grid
    r200 = simulate_brush(p.with_(Cx=math.inf, Cy=math.inf), inp, 0.3, 200, friction="limited",
                          keep="none")
    assert flex.F[-1] == pytest.approx(r200.F[-1], rel=1e-6)


def test_pure_slip_limited_friction_is_second_order():
    p = brush_fig4(Cx=math.inf, Cy=math.inf)
    exact = float(steady.brush_parabolic_closed_form(p, 0.07))
    errs = [abs(simulate_brush(p, SlipInputs(sigma_y=0.07), 0.3, n, friction="limited",
                               keep="none").Fy[-1] / exact - 1) for n in (50, 100, 200)]
    print("pure slip error", errs)
    assert errs[0] / errs[1] > 3.5 and errs[1] / errs[2] > 3.5


def test_large_friction_reproduces_vanishing_sliding():
    # Uniform pressure: the bound is positive everywhere.  (With parabolic pressure
    # q_z(2a) = 0 and the trailing-edge bristle always slides, at any mu.)
    p = brush_fig4(mu=1e6, pressure="uniform")
    inp = SlipInputs(sigma_x=lambda s: 0.2 * np.sin(9 * s), sigma_y=0.1, phi=0.3)
    lim = simulate_brush(p, inp, 0.6, 100, friction="limited", keep="none")
    inf = simulate_brush(p, inp, 0.6, 100, keep="none")
    assert rel_err(lim.F, inf.F) < 1e-12 and rel_err(lim.Mz, inf.Mz) < 1e-12


def test_traction_bound_and_total_force_respected():
    p = brush_fig4()
    inp = SlipInputs(sigma_x=lambda s: 0.3 * np.sin(6 * s), sigma_y=lambda s: 0.2 * np.cos(4 * s))
    sol = simulate_brush(p, inp, 1.2, 120, friction="limited")
    bound = p.mu * p.qz.q(sol.xi)
    qn = np.hypot(sol.stress[..., 0], sol.stress[..., 1])
    assert np.all(qn <= bound[None, :] * (1 + 1e-12) + 1e-9)
    assert np.all(np.hypot(sol.Fx, sol.Fy) <= p.mu * p.Fz * (1 + 1e-9))
    # many bristles slide and many stick somewhere in the run: the test is not vacuous
    sliding = np.isclose(qn, bound[None, :], rtol=1e-9) & (bound[None, :] > 0)
    assert 0.05 < sliding.mean() < 0.95


def test_anisotropic_bristles_return_to_bound():
    p = brush_fig4(ky=1.5e6)
    sol = simulate_brush(p, SlipInputs(sigma_x=0.15, sigma_y=0.15), 0.6, 80, friction="limited")
    qn = np.hypot(sol.stress[..., 0], sol.stress[..., 1])
    assert np.all(qn <= p.mu * p.qz.q(sol.xi)[None, :] * (1 + 1e-9) + 1e-9)
    assert np.allclose(sol.delta * [p.Cx, p.Cy], sol.F)


def test_slip_reversal_unloads_bristles_elastically():
    """After a reversal the bristles near the trailing edge stick again: the force
    drops by the elastic amount, not instantly to the opposite bound."""
    p = brush_fig4(Cx=math.inf, Cy=math.inf)
    inp = SlipInputs(sigma_x=lambda s: np.where(s < 0.3, 0.1, -0.1))
    sol = simulate_brush(p, inp, 0.6, 200, friction="limited", keep="none")
    i = at(sol, [0.3, 0.3 + 2 * A])
    assert sol.Fx[i[0] - 1] > 0 and sol.Fx[i[1]] == pytest.approx(-sol.Fx[i[0] - 1], rel=1e-9)
    mid = at(sol, [0.3 + A / 4])[0]
    assert -sol.Fx[i[0] - 1] < sol.Fx[mid] < sol.Fx[i[0] - 1]
