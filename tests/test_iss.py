"""Input-to-state stability estimates: Proposition 3.1 (rigid) and Lemma 3.1 (flexible).

Inputs are random piecewise-constant signals on the solver grid, for which the
characteristic integration is exact, so the checks test the estimates themselves.
"""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tyremodels import SlipInputs
from tyremodels.distributed import simulate_brush
from tyremodels.params import brush_fig2

A = 0.075
N = 40
H = 2 * A / N
RIGID = brush_fig2(Cx=math.inf, Cy=math.inf)


def _piecewise(values, seg):
    values = np.asarray(values, dtype=float)

    def f(s):
        idx = np.minimum((np.asarray(s) / (seg * H) + 1e-9).astype(int), values.size - 1)
        return values[idx]

    return f


signals = st.lists(st.floats(-0.5, 0.5), min_size=4, max_size=12)
segments = st.integers(3, 60)
amplitudes = st.floats(-2e-3, 2e-3)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(sx=signals, sy=signals, seg=segments, u0x=amplitudes, u0y=amplitudes,
       phi=st.floats(-2.0, 2.0))
def test_proposition_3_1_explicit_constants(sx, sy, seg, u0x, u0y, phi):
    """Eqs. (75)-(76): for s <= 2a, |u| <= max 2a|sigma| (+ a^2/2 |phi|) + |u0|; for
    s > 2a, |u| <= max over [s - 2a, s] of the same input terms.  Constant spin."""
    fx, fy = _piecewise(sx, seg), _piecewise(sy, seg)
    u0 = lambda xi: np.stack([u0x * np.sin(np.pi * xi / (2 * A)),  # noqa: E731
                              u0y * xi / (2 * A)], -1)
    sol = simulate_brush(RIGID, SlipInputs(sigma_x=fx, sigma_y=fy, phi=phi), 6 * A, N, u0=u0)
    sup = np.max(np.abs(sol.field), axis=1)  # ||u(., s)||_inf, (n_s, 2)
    u0sup = np.max(np.abs(sol.field[0]), axis=0)
    s = sol.s
    sig = np.stack([fx(s), fy(s)], -1)
    tiny = 1e-15
    for j in range(1, s.size):
        lo = 0 if s[j] <= 2 * A else j - N
        bx = 2 * A * np.max(np.abs(sig[lo:j + 1, 0]))
        by = np.max(2 * A * np.abs(sig[lo:j + 1, 1]) + A**2 / 2 * abs(phi))
        if s[j] <= 2 * A + 1e-12:
            bx, by = bx + u0sup[0], by + u0sup[1]
        assert sup[j, 0] <= bx + tiny and sup[j, 1] <= by + tiny


def test_proposition_3_1_spin_constant_needs_time_invariant_spin():
    """With a time-varying spin the constant a^2/2 of Eq. (75b) does not hold: a spin
    that reverses while a bristle crosses the patch centre deflects it by up to a^2|phi|
    (both halves of int (a - xi) phi dxi add up).  The bound with a^2 does hold."""
    t0 = 0.3
    phi = lambda s: np.where(s < t0, 1.0, -1.0)  # noqa: E731
    sol = simulate_brush(RIGID, SlipInputs(phi=phi), t0 + 2 * A, N)
    u_max = np.max(np.abs(sol.field[..., 1]))
    assert u_max > 1.9 * A**2 / 2  # the paper's constant is exceeded ...
    assert u_max <= A**2 + 1e-15  # ... the corrected one is not
    print(f"pure spin reversal: sup|u_y| = {u_max / A**2:.3f} a^2 |phi| (Eq. 75b says 0.5)")


def test_lemma_3_1_measured_amplification():
    """Lemma 3.1 (Eq. 36) with eps -> 0: the slip gain is 2a (ratio 1) and the initial
    condition is amplified by at most (C' + 2ak)/C' ~ lambda'/a (Eq. 37).  Measure the
    largest ratios over random inputs and compare."""
    p = brush_fig2()
    rng = np.random.default_rng(20240501)
    worst_sig = np.zeros(2)
    worst_ic = np.zeros(2)
    for _ in range(60):
        vals = rng.uniform(-1, 1, (40, 2))
        seg = int(rng.integers(3, 80))
        fx, fy = _piecewise(vals[:, 0], seg), _piecewise(vals[:, 1], seg)
        sol = simulate_brush(p, SlipInputs(sigma_x=fx, sigma_y=fy), 20 * A, N, keep="all")
        sup = np.max(np.abs(sol.field), axis=(0, 1))
        sig_max = np.array([np.max(np.abs(fx(sol.s))), np.max(np.abs(fy(sol.s)))])
        worst_sig = np.maximum(worst_sig, sup / (2 * A * sig_max))
        amp = rng.uniform(-1, 1, 2) * 1e-3
        m = int(rng.integers(1, 4))
        u0 = lambda xi, amp=amp, m=m: np.stack([amp[0] * np.sin(m * np.pi * xi / (2 * A)),  # noqa: E731
                                                amp[1] * np.sin(m * np.pi * xi / (4 * A))], -1)
        sol = simulate_brush(p, SlipInputs(), 20 * A, N, u0=u0)
        ratio = np.max(np.abs(sol.field), axis=(0, 1)) / np.max(np.abs(sol.field[0]), axis=0)
        worst_ic = np.maximum(worst_ic, ratio)
    k = np.array([p.kx, p.ky])
    C = np.array([p.Cx, p.Cy])
    factor = (C + 2 * A * k) / C  # Eq. (37)
    print(f"Lemma 3.1: worst sup|u|/(2a max|sigma|) = {worst_sig}, worst IC amplification = "
          f"{worst_ic}, lemma factors (C'+2ak)/C' = {factor}")
    assert np.all(worst_sig <= 1.0 + 1e-12)
    assert np.all(worst_ic <= factor)
    assert np.all(worst_ic > 1.0)  # the flexible carcass does amplify initial conditions
