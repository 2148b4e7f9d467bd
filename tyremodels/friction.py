"""LuGre friction functions: the sliding function g (Eq. 16) and the dissipative
curvatures (Eq. 47).  Written with operations that work on floats and NumPy arrays.
"""

from __future__ import annotations

import numpy as np


def sliding_function(v_mu, mu_s: float, mu_d: float, v_s: float, delta: float):
    """g(v_mu) = mu_d + (mu_s - mu_d) exp(-(|v_mu|/v_delta)^delta), Eq. (16) (-)."""
    return mu_d + (mu_s - mu_d) * np.exp(-((np.abs(v_mu) / v_s) ** delta))


def dissipative_rate(v_mu, Vr, g):
    """v_mu / (V_r g(v_mu)) (s/m * m/s = -), to be multiplied by c0 (1/m), Eq. (47).

    ``Vr`` must be positive here (travelled-distance form); the time-domain models of
    the vehicle work with ``V_r * rate = v_mu / g`` instead and never divide by V_r.
    """
    return np.abs(v_mu) / (Vr * g)
