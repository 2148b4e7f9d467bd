"""One tyre interface for vehicles, estimators and controllers (time domain).

Every tyre model exposes

* ``state_names`` / ``state_units`` (tuples; empty for algebraic tyres),
* ``initial_state()`` -> (n,) array,
* ``rhs(x, u)`` -> dx/dt, and ``forces(x, u)`` -> (Fx, Fy, Mz),

as functions of the state ``x`` and of the contact inputs ``u`` below, written once with
:mod:`tyremodels.backend` so that the same code runs on floats/NumPy arrays and on
CasADi symbols.  Models that are linear in their state for frozen inputs (the lumped
LuGre and relaxation-length models) get an exact zero-order-hold step from
:func:`zoh_step`; the distributed PDE tyre provides its own ``step``.

Contact inputs (all finite at a locked wheel and at standstill; no model divides by
``Vr``):

===========  =====  =========================================================
``Vr``       m/s    rolling speed omega * R_e (>= 0)
``Vsx``      m/s    longitudinal sliding velocity of the contact centre (braking: > 0)
``Vsy``      m/s    lateral sliding velocity (sliding to the left: > 0)
``psi``      1/s    spin in finite form, V_r * phi (turn slip from the yaw rate)
``Fz``       N      normal load (> 0)
``theta``    -      road friction level scaling the friction coefficients (1 = nominal)
===========  =====  =========================================================

The paper's slips are ``sigma = -V_s / V_r`` and ``phi = psi / V_r``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.linalg

from .backend import CA, NP, expm_taylor

INPUT_NAMES = ("Vr", "Vsx", "Vsy", "psi", "Fz", "theta")
INPUT_UNITS = ("m/s", "m/s", "m/s", "1/s", "N", "-")
IVR, IVSX, IVSY, IPSI, IFZ, ITHETA = range(6)


def contact_inputs(Vr=0.0, Vsx=0.0, Vsy=0.0, psi=0.0, Fz=3000.0, theta=1.0) -> np.ndarray:
    """Contact-input vector in the order of :data:`INPUT_NAMES`, validated."""
    u = np.array([Vr, Vsx, Vsy, psi, Fz, theta], dtype=float)
    bad = ~np.isfinite(u)
    if np.any(bad):
        raise ValueError(f"contact input {INPUT_NAMES[int(np.argmax(bad))]} is not finite: {u}")
    if u[IVR] < 0:
        raise ValueError(f"contact input Vr = {u[IVR]} must be >= 0 (m/s)")
    if u[IFZ] <= 0:
        raise ValueError(f"contact input Fz = {u[IFZ]} must be > 0 (N)")
    if u[ITHETA] <= 0:
        raise ValueError(f"contact input theta = {u[ITHETA]} must be > 0")
    return u


def from_slips(sigma_x, sigma_y, phi, Vr, Fz=3000.0, theta=1.0) -> np.ndarray:
    """Contact inputs from the paper's slips: V_s = -sigma V_r, psi = phi V_r."""
    return contact_inputs(Vr, -sigma_x * Vr, -sigma_y * Vr, phi * Vr, Fz, theta)


def linear_parts(model, u, ops=NP):
    """(A, b) with rhs(x, u) = A x + b, for models linear in x at frozen u."""
    n = len(model.state_names)
    if ops is NP:
        b = np.asarray(model.rhs(np.zeros(n), u), dtype=float)
        A = np.empty((n, n))
        for j in range(n):
            e = np.zeros(n)
            e[j] = 1.0
            A[:, j] = np.asarray(model.rhs(e, u), dtype=float) - b
        return A, b
    x = ca.SX.sym("x", n)
    f = model.rhs(x, u)
    A = ca.jacobian(f, x)
    b = ca.substitute(f, x, ca.DM.zeros(n))
    return A, b


def zoh_matrices(model, u, dt: float):
    """(E, e) with x(t + dt) = E x(t) + e: the exact zero-order-hold map (NumPy)."""
    n = len(model.state_names)
    A, b = linear_parts(model, u, NP)
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A * dt
    M[:n, n] = b * dt
    Ex = scipy.linalg.expm(M)
    return Ex[:n, :n], Ex[:n, n]


def zoh_step(model, x, u, dt: float, ops=NP, squarings: int = 12):
    """Exact zero-order-hold step ``x(t + dt)`` of a model linear in x for frozen u.

    ``exp([[A, b], [0, 0]] dt)``: unconditionally stable at every speed, including the
    fast Case II force mode (time constant F_z S' (c1 + c2), ~0.1 ms) with a 1 ms step.
    NumPy uses SciPy's expm; CasADi a scaling-and-squaring Taylor expm (same result to
    ~1e-13, tested).
    """
    n = len(model.state_names)
    if n == 0:
        return x
    if ops is NP:
        E, e = zoh_matrices(model, u, dt)
        return E @ np.asarray(x, dtype=float) + e
    A, b = linear_parts(model, u, ops)
    M = ca.vertcat(ca.horzcat(A * dt, b * dt), ca.SX.zeros(1, n + 1))
    E = expm_taylor(M, CA, squarings=squarings)
    return ca.mtimes(E[:n, :n], x) + E[:n, n]


JIT_OPTIONS = {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"]}}


def casadi_functions(model, dt: float | None = None, jit: bool = False) -> dict:
    """CasADi functions of a model: ``rhs(x, u)``, ``forces(x, u)`` and, if ``dt`` is
    given, the exact discrete step ``step(x, u)``.  ``jit=True`` compiles them to machine
    code with the system C compiler (a few tenths of a second each; needs ``cc``)."""
    n = len(model.state_names)
    x = ca.SX.sym("x", n)
    u = ca.SX.sym("u", len(INPUT_NAMES))
    opts = dict(JIT_OPTIONS) if jit else {}
    out = {
        "rhs": ca.Function("rhs", [x, u], [model.rhs(x, u)], ["x", "u"], ["xdot"], opts),
        "forces": ca.Function("forces", [x, u], [ca.vertcat(*model.forces(x, u))], ["x", "u"],
                              ["F"], opts),
    }
    if dt is not None:
        out["step"] = ca.Function("step", [x, u], [zoh_step(model, x, u, dt, CA)], ["x", "u"],
                                  ["x_next"], opts)
    return out


def simulate_time(model, u_of_t, t_end: float, dt: float, x0=None):
    """Advance a tyre in time with exact ZOH steps; inputs ``u_of_t(t)`` held over each
    step at its midpoint.  Returns (t, X, F) arrays; F columns Fx, Fy, Mz."""
    n_steps = int(round(t_end / dt))
    t = dt * np.arange(n_steps + 1)
    x = model.initial_state() if x0 is None else np.asarray(x0, dtype=float)
    X = np.empty((n_steps + 1, x.size))
    F = np.empty((n_steps + 1, 3))
    X[0] = x
    F[0] = np.asarray(model.forces(x, u_of_t(0.0)), dtype=float).ravel()
    step = getattr(model, "step", None)
    for k in range(n_steps):
        u = u_of_t(t[k] + 0.5 * dt)
        x = step(x, u, dt) if step is not None else zoh_step(model, x, u, dt)
        X[k + 1] = x
        F[k + 1] = np.asarray(model.forces(x, u_of_t(t[k + 1])), dtype=float).ravel()
    return t, X, F
