"""LuGre sliding function g (Eq. 16), written with operations that work on floats and
NumPy arrays.  The dissipative curvature c0 v_mu / (V_r g) of Eq. (47) is formed where it
is used (in time-domain models as V_r lambda = c0 v_mu / g, without dividing by V_r).
"""

from __future__ import annotations

import numpy as np


def sliding_function(v_mu, mu_s: float, mu_d: float, v_s: float, delta: float):
    """g(v_mu) = mu_d + (mu_s - mu_d) exp(-(|v_mu|/v_delta)^delta), Eq. (16) (-)."""
    return mu_d + (mu_s - mu_d) * np.exp(-((np.abs(v_mu) / v_s) ** delta))
