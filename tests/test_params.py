"""Bad input raises clear errors naming field, value and allowed range."""

import math

import numpy as np
import pytest

from tyremodels import BrushParams, LuGreParams, SlipInputs
from tyremodels.distributed import simulate_brush, simulate_lugre
from tyremodels.params import brush_fig2, lugre_fig6
from tyremodels.pressure import ParabolicPressure, UniformPressure, make_pressure


@pytest.mark.parametrize("field,value,match", [
    ("a", 0.0, r"BrushParams\.a = 0\.0 must be > 0"),
    ("a", -0.1, r"BrushParams\.a"),
    ("kx", float("nan"), r"BrushParams\.kx is NaN"),
    ("Fz", -3000.0, r"BrushParams\.Fz = -3000\.0 must be > 0"),
    ("Cx", 0.0, r"math\.inf for a rigid carcass"),
    ("mu", math.inf, r"BrushParams\.mu"),
])
def test_brush_params_reject(field, value, match):
    with pytest.raises(ValueError, match=match):
        brush_fig2(**{field: value})


def test_brush_params_type_error():
    with pytest.raises(TypeError, match=r"BrushParams\.ky must be a real number"):
        brush_fig2(ky="stiff")


def test_keyword_only_and_frozen():
    with pytest.raises(TypeError):
        BrushParams(0.075, 1e6, 1e6)  # positional arguments are not accepted
    p = brush_fig2()
    with pytest.raises(AttributeError):
        p.a = 0.1


def test_lugre_params_reject():
    with pytest.raises(ValueError, match=r"mu_d = 1\.2 exceeds mu_s = 1\.0"):
        lugre_fig6(mu_d=1.2)
    with pytest.raises(ValueError, match=r"LuGreParams\.c1x = -0\.1 must be finite and >= 0"):
        lugre_fig6(c1x=-0.1)
    with pytest.raises(ValueError, match=r"LuGreParams\.v_s"):
        lugre_fig6(v_s=0.0)
    with pytest.raises(ValueError, match=r"case = 'III'"):
        lugre_fig6("III")


def test_pressure_validation():
    with pytest.raises(ValueError, match="unknown"):
        brush_fig2(pressure="triangular")
    with pytest.raises(TypeError, match="q\\(xi\\) and dq\\(xi\\)"):
        brush_fig2(pressure=42)

    class Bad:
        def q(self, xi):
            return np.ones_like(xi)

        def dq(self, xi):
            return np.zeros_like(xi)

    with pytest.raises(ValueError, match="integrates to"):
        brush_fig2(pressure=Bad())


@pytest.mark.parametrize("cls", [UniformPressure, ParabolicPressure])
def test_pressure_integral_and_moments(cls):
    p = cls(a=0.075, Fz=3000.0)
    x, w = np.polynomial.legendre.leggauss(50)
    xi = 0.075 * (1 + x)
    for n in range(4):
        num = np.sum(0.075 * w * (0.075 - xi) ** n * p.q(xi))
        assert num == pytest.approx(p.moment(n), rel=1e-12, abs=1e-12)
    # derivative consistent with q
    eps = 1e-7
    assert np.allclose((p.q(xi + eps) - p.q(xi - eps)) / (2 * eps), p.dq(xi), rtol=1e-6, atol=1e-3)


def test_parabolic_vanishes_at_edges():
    p = ParabolicPressure(a=0.075, Fz=3000.0)
    assert p.q(np.array([0.0, 0.15])) == pytest.approx([0.0, 0.0])


def test_user_pressure_accepted():
    class Tri:
        a, Fz = 0.075, 3000.0

        def q(self, xi):
            return self.Fz / self.a**2 * np.minimum(xi, 2 * self.a - xi)

        def dq(self, xi):
            return self.Fz / self.a**2 * np.where(xi < self.a, 1.0, -1.0)

    p = brush_fig2(pressure=Tri())
    assert p.qz.name == "user"
    assert make_pressure(Tri(), 0.075, 3000.0).Fz == 3000.0


def test_inputs_validation():
    with pytest.raises(ValueError, match=r"SlipInputs\.Vr = 0"):
        SlipInputs(Vr=0.0)
    with pytest.raises(ValueError, match=r"SlipInputs\.sigma_x"):
        SlipInputs(sigma_x=float("nan"))
    with pytest.raises(TypeError, match=r"SlipInputs\.phi"):
        SlipInputs(phi="0.1")
    inp = SlipInputs(Vr=lambda s: 20.0 - 100.0 * s)
    with pytest.raises(ValueError, match=r"Vr must be > 0 .* at s = "):
        simulate_lugre(lugre_fig6(), inp, 0.6, 50)
    with pytest.raises(ValueError, match=r"sigma_y is not finite at s"), np.errstate(invalid="ignore"):
        simulate_brush(brush_fig2(), SlipInputs(sigma_y=lambda s: np.log(0.1 - s)), 0.3, 50)


def test_inputs_scalar_callables_are_evaluated_elementwise():
    inp = SlipInputs(sigma_x=lambda s: 0.1 if s < 0.05 else -0.1)
    v = inp.evaluate(np.array([0.0, 0.1]))
    assert v["sigma_x"].tolist() == [0.1, -0.1]
    assert v["v_mu"].tolist() == pytest.approx([2.0, 2.0])


def test_solver_argument_errors():
    p, inp = brush_fig2(), SlipInputs(sigma_x=0.1)
    with pytest.raises(ValueError, match="n_cells = 2 is too small"):
        simulate_brush(p, inp, 0.3, 2)
    with pytest.raises(TypeError, match="n_cells must be an integer"):
        simulate_brush(p, inp, 0.3, 20.5)
    with pytest.raises(ValueError, match="s_end"):
        simulate_brush(p, inp, -1.0, 50)
    with pytest.raises(ValueError, match="friction = 'coulomb'"):
        simulate_brush(p, inp, 0.3, 50, friction="coulomb")
    with pytest.raises(TypeError, match="params must be BrushParams"):
        simulate_brush(lugre_fig6(), inp, 0.3, 50)
    with pytest.raises(ValueError, match="compatibility condition"):
        simulate_brush(p, inp, 0.3, 50, u0=lambda xi: np.stack([1e-3 + 0 * xi, 0 * xi], -1))
    with pytest.raises(ValueError, match="keep"):
        simulate_brush(p, inp, 0.3, 50, keep="some")


def test_rigid_flags():
    p = LuGreParams(a=0.075, Fz=3000.0, c0x=133.0, c0y=133.0)
    assert p.Sx == 0.0 and p.case(0) == "I"
    assert lugre_fig6("II").case(1) == "II"
