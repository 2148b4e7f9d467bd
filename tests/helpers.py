"""Shared test utilities."""

import numpy as np


def rel_err(a, b):
    """max |a - b| / max |b| over all samples (relative to the peak)."""
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def at(sol, s_values):
    """Indices of a grid solution at distances s_values (must lie on the grid)."""
    h = sol.s[1] - sol.s[0]
    idx = np.rint(np.asarray(s_values) / h).astype(int)
    assert np.allclose(sol.s[idx], s_values, atol=1e-12), "s values must lie on the grid"
    return idx
