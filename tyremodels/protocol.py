"""The one tyre protocol of the time domain, used by vehicles, estimators, controllers
and experiments.

A tyre is any object with the members of :class:`TyreModel`.  Code outside
:mod:`tyremodels` only uses these members: it never asks which concrete tyre it holds.
Capabilities are attributes (``symbolic``: the right-hand side and forces accept CasADi
symbols, so the tyre can enter a CasADi Function; otherwise it is a NumPy-only plant
such as the distributed PDE tyre).

Contact inputs ``u`` are those of :mod:`tyremodels.contact` (``CONTACT`` layout).
Public numeric entry points validate their arguments (length, finiteness, the validated
range) and raise a one-line ``ValueError``; CasADi symbols pass unchecked.

How to add a tyre
-----------------
Subclass :class:`TyreBase`, declare ``states`` (a :class:`~tyremodels.layout.Layout`),
``name`` and ``max_rate``, and implement ``_rhs(x, u, ops)`` and ``_forces(x, u, ops)``
with the operations of :mod:`tyremodels.backend` (no Python ``if`` on a value).  If the
model is linear in its state for frozen inputs, the exact ZOH ``step`` and
``steady_state`` come for free; otherwise override them (as the PDE tyre does).
"""

from __future__ import annotations

import functools
import itertools
from typing import Protocol, runtime_checkable

import casadi as ca
import numpy as np

from .backend import CA, PY, NumericFunction, as_floats, ops_for
from .contact import CONTACT, FZ_MAX, FZ_MIN, STIFFNESS_RANGE, THETA_MIN, V_MAX, check_contact
from .interface import TYPICAL_SCALE, _is_symbolic, check_dt, linear_parts, zoh_step
from .layout import Layout


@runtime_checkable
class TyreModel(Protocol):
    """What every time-domain tyre provides.

    Attributes
    ----------
    name : str
        Human-readable model name (plots, tables).
    states : Layout
        Names, units and meaning of the tyre's states (empty for algebraic tyres).
    symbolic : bool
        ``rhs`` and ``forces`` accept CasADi SX/MX symbols.
    max_rate : float
        Bound (1/s) on the balanced norm of the state matrix over the validated range
        of the contact inputs (chooses the squarings of the CasADi ZOH step).
    """

    name: str
    states: Layout
    symbolic: bool
    max_rate: float

    def initial_state(self) -> np.ndarray:
        """Undeflected tyre."""

    def rhs(self, x, u):
        """dx/dt (state units per second) at contact inputs u."""

    def forces(self, x, u):
        """(Fx, Fy, Mz) in N, N, N m (ISO 8855; Mz about the contact centre)."""

    def step(self, x, u, dt: float):
        """State after ``dt`` seconds with ``u`` held (exact ZOH for lumped models)."""

    def advance(self, x, u, dt: float):
        """``(step(x, u, dt), forces(step(x, u, dt), u))`` in one call (the vehicles'
        substep; a model may compute both in one pass)."""

    def steady_state(self, u) -> np.ndarray:
        """State with dx/dt = 0 at frozen inputs u."""


class TyreBase:
    """Shared implementation of the protocol for tyres written with the backend shim."""

    name: str = "tyre"
    #: whether the model produces a longitudinal force (False: a lateral-only tyre, whose
    #: vehicle cannot hold its speed with a drive torque)
    longitudinal: bool = True
    states: Layout = Layout()
    symbolic: bool = True

    # compatibility with code that reads names and units directly
    @property
    def state_names(self) -> tuple[str, ...]:
        return self.states.names

    @property
    def state_units(self) -> tuple[str, ...]:
        return self.states.units

    def initial_state(self) -> np.ndarray:
        return np.zeros(len(self.states))

    # -- validated public entry points ---------------------------------------------
    def _checked(self, x, u):
        if _is_symbolic(x, u):
            return x, u
        x = self.states.check(x, self.name, "state x")
        u = check_contact(u, self.name)
        return x, u

    def rhs(self, x, u):
        """dx/dt (state units per second)."""
        x, u = self._checked(x, u)
        ops = ops_for(x, u)
        if ops is PY and self.symbolic:  # one numeric evaluation: the compiled graph
            return self._numeric[0](x, u) if len(self.states) else np.zeros(0)
        xf, uf = as_floats(ops, x, u)
        return self._rhs(xf, uf, ops)

    def forces(self, x, u):
        """(Fx, Fy, Mz) in N, N, N m."""
        x, u = self._checked(x, u)
        ops = ops_for(x, u)
        if ops is PY and self.symbolic:
            F = self._numeric[1](x, u)
            return float(F[0]), float(F[1]), float(F[2])
        xf, uf = as_floats(ops, x, u)
        return self._forces(xf, uf, ops)

    @functools.cached_property
    def _numeric(self):
        """CasADi Functions (rhs, forces, linear parts u -> (A, b)) used for single numeric
        evaluations: the same graph as the symbolic path, far faster than evaluating the
        model in Python floats."""
        n = len(self.states)
        x, u = ca.SX.sym("x", n), ca.SX.sym("u", len(CONTACT))
        f = self._rhs(x, u, CA) if n else ca.SX(0, 1)
        F = ca.vertcat(*self._forces(x, u, CA))
        rhs = NumericFunction(ca.Function("rhs", [x, u], [f]))
        forces = NumericFunction(ca.Function("forces", [x, u], [F]))
        lin = None
        if n:
            A, b = ca.jacobian(f, x), ca.substitute(f, x, ca.DM.zeros(n))
            lin = NumericFunction(ca.Function("lin", [u], [A, b]))
        return rhs, forces, lin

    def step(self, x, u, dt: float):
        """Exact zero-order-hold step over ``dt`` (s) with ``u`` frozen."""
        x, u = self._checked(x, u)
        dt = check_dt(dt, f"{self.name}.step")
        if len(self.states) == 0:
            return x
        return zoh_step(self, x, u, dt)

    def advance(self, x, u, dt: float):
        """(state after dt, forces at that state with u held)."""
        xn = self.step(x, u, dt)
        return xn, self.forces(xn, u)

    def steady_state(self, u) -> np.ndarray:
        """State with rhs = 0 at frozen inputs u (least squares where the steady state is
        not unique, e.g. at standstill)."""
        u = check_contact(u, self.name)
        n = len(self.states)
        if n == 0:
            return np.zeros(0)
        if self.symbolic:
            A, b = self._numeric[2](u)
            A = A.reshape(n, n)
        else:
            A, b = linear_parts(self, u)
        # balance with the typical magnitudes of the units, so that singular values
        # compare like with like (N against m)
        D = np.array([TYPICAL_SCALE.get(un, 1.0) for un in self.states.units])
        Ab, bb = A * D[None, :] / D[:, None], b / D
        try:
            y = np.linalg.solve(Ab, -bb)
            if not np.all(np.isfinite(y)):
                raise np.linalg.LinAlgError
        except np.linalg.LinAlgError:
            y, *_ = np.linalg.lstsq(Ab, -bb, rcond=1e-12)
        return D * y

    @functools.cached_property
    def max_rate(self) -> float:
        """Bound (1/s) on the balanced infinity norm of the state matrix A(u) over the
        validated contact-input range: twice its largest value at the corners of the
        range (speeds 0 and V_MAX, loads FZ_MIN and FZ_MAX, the lowest friction level and
        the largest tread stiffness, where the LuGre dissipation and the Case II force
        mode are fastest).  A test samples the range and checks the bound."""
        n = len(self.states)
        if n == 0:
            return 0.0
        D = np.array([TYPICAL_SCALE.get(un, 1.0) for un in self.states.units])
        worst = 0.0
        for Vr, Vsx, Vsy, Fz in itertools.product((0.0, V_MAX), (0.0, V_MAX), (0.0, V_MAX),
                                                  (FZ_MIN, FZ_MAX)):
            u = CONTACT.vector(Vr=Vr, Vsx=Vsx, Vsy=Vsy, Fz=Fz, theta=THETA_MIN,
                               stiffness=STIFFNESS_RANGE[1])
            A, _ = linear_parts(self, u)
            Ab = A * D[None, :] / D[:, None]
            worst = max(worst, float(np.max(np.sum(np.abs(Ab), axis=1))))
        return 2.0 * worst

    def _rhs(self, x, u, ops):  # pragma: no cover - algebraic tyres have no states
        return x

    def _forces(self, x, u, ops):  # pragma: no cover
        raise NotImplementedError


def steady_forces(tyre: TyreModel, u) -> tuple[float, float, float]:
    """(Fx, Fy, Mz) of any tyre in steady state at contact inputs u."""
    return tuple(float(f) for f in tyre.forces(tyre.steady_state(u), u))


__all__ = ["CONTACT", "TyreBase", "TyreModel", "steady_forces"]
