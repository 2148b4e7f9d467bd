"""What the friction EKF and UKF share: tuning, initialisation, multi-rate measurements,
gating and fault flags, the excitation schedule of theta, the jump detector, divergence
detection and the reset policy, and the estimate layout the controllers read.

Per update (period ``FilterTuning.period``; the closed loop calls it every period):

1. **initialise** at the first wheel-speed sample: the vehicle speed is not known, as in a
   car; it starts at the fastest wheel ``max omega_i R_e`` with 1-sigma ``v0_sigma``,
   the tyres undeflected, theta at its prior;
2. **predict** over the elapsed periods with the applied inputs (``u_applied``) and the
   process noise ``Q`` (theta's scheduled by the excitation of the last update);
3. **measure**: the prediction of every channel and its Jacobian at the prior (one call);
   each measurement delivered since the last update is one scalar update (partial
   update: only the sensors that delivered), in arrival order, with the same
   linearisation.  Readings that describe an earlier instant (encoder ``t_valid``, GNSS
   latency) are compared with the prediction moved back by their age: ``y(t)`` minus the
   change of ``y`` over the age along the filter's own trajectory (the rates of the last
   100 periods), and their noise variance grows by ``(age * RATE_SIGMA)^2``;
4. **reject** a NaN reading (flag ``nan``), a stuck channel (``stuck``: its value repeated
   exactly for ``stuck_repeats`` newer instants while the filter predicts it to have
   changed by more than 4 sigma of its noise and two quantisation steps), a reading whose
   NIS ``nu^2/S`` exceeds ``gate`` (``gated``), and flag a sensor silent for 3 periods
   (``dropout``);
   after ``reinflate_after`` consecutive gated readings of a channel the filter has lost
   it: the model-state covariance is re-inflated to its prior, the
   variance of the state the channel reads to four times its last squared innovation
   and, while theta is active, theta's to ``jump_sigma^2`` (``reinflate``), so that the
   measurements are accepted again and explained by the friction level;
5. **schedule of theta and the parameters**: the excitation ``e``
   (:mod:`estimators.filter_model`) is judged at a low plausible friction level
   ``theta - 2 sigma_theta`` (on an unknown road a small slip may already be near the
   peak of a slippery one; without slip it is 0 at any theta).  With ``e`` below
   ``e_on``, or speed below ``v_min``, theta is *held*: no process noise, and the updates
   are consider updates for theta (no gain; its variance neither shrinks nor grows).
   Between ``e_on`` and ``e_full`` its process noise ramps linearly to ``q_theta``.  The
   nuisance parameters (brake gain, load, radius) are learnt only while the vehicle
   brakes (brake torque above ``brake_on``, speed above ``v_min``): in cruise they are
   held, as they are barely observable there and would absorb small model errors.  The
   sensor biases are the other way round: calibrated in cruise, held while braking (where
   they would trade against the load).  The small-slip parameters (the tread stiffness)
   are learnt while braking with theta held and held while theta is active, so that near
   the peak theta and the stiffness do not trade against each other.  Held parameters get
   no random walk.  Each scalar update moves theta by at most ``theta_step`` (theta's
   gain is scaled down: still a valid gain for the Joseph form), so that the first,
   strongly nonlinear updates at the onset of sliding do not overshoot;
6. **jump detector**: a reading that fails the gate while theta is active is a surprise:
   theta's variance is raised to at least ``jump_sigma^2``, the tyre states to
   ``jump_tyre_scale^2`` times their prior variance, the wheel speeds to their prior,
   and the readings of the instant are taken again; the
   mean NIS of all channels over ``jump_window`` above ``jump_nis`` while theta is active
   does the same for theta and the tyre states; then it waits ``jump_holdoff``;
7. **divergence**: a covariance that is not finite or not positive definite, or a mean
   NIS above ``divergence_nis`` over ``divergence_window``, resets the covariance to the
   prior (``reset``); the state is re-initialised from the wheel speeds if it is not
   finite.

The estimate layout (:attr:`FrictionFilter.estimates`) holds the full state of the
nominal prediction model (named as its layout), ``v`` (the speed the ABS controllers
read; the speed over ground on the single track), the low-pass and bias states and the
estimated parameters, ``theta`` among them; ``Estimate.sigma`` has their 1-sigma (NaN for
the position states, which carry no covariance).  docs/estimation.md documents it for
the NMPC.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields

import numpy as np

from tyremodels.layout import Layout
from vehicle.blocks import Estimate
from vehicle.params import PARAM_RANGE, PARAMS

from .filter_model import ESTIMABLE, FilterModel

#: 1-sigma of the prior of each model state, by unit.
PRIOR_SIGMA = {"m/s": 0.5, "rad/s": 0.1, "m/s^2": 0.5, "m": 3e-4, "N": 100.0, "-": 0.01, "rad": 0.01}
#: Process-noise intensity (unit^2 / s) of each model state, by unit: the model error of
#: the nominal model against the plant (resistances, grade, unmodelled tyre transients).
PROCESS_NOISE = {"m/s": 1e-3, "rad/s": 1.0, "m/s^2": 1.0, "m": 2e-6, "N": 2e6, "-": 1e-3, "rad": 1e-3}
#: 1-sigma of the filter's rate of an output, by unit (per second): the uncertainty of the
#: compensation of a reading's age (encoder t_valid, GNSS latency).
RATE_SIGMA = {"rad/s": 10.0, "m/s": 0.5}
#: 1-sigma of the prior of the nuisance parameters.
PARAM_SIGMA = {"brake_gain": 0.1, "load_scale": 0.1, "stiffness": 0.2, "radius_scale": 0.01, "grade": 0.05}


@dataclass(frozen=True, kw_only=True)
class FilterTuning:
    """Configuration of a friction filter (units in brackets; see the module docstring).

    Attributes
    ----------
    period : update and prediction period (s)
    estimate : parameters in the state (theta first; :data:`ESTIMABLE`)
    theta_prior, theta_sigma : prior of theta (-)
    q_theta : process-noise intensity of theta at full excitation (1/s)
    e_on, e_full : excitation where theta's process noise starts and is full (-)
    v_min : speed below which theta is held (m/s)
    q_param : process-noise intensity of the other parameters (1/s)
    q_scale : factor on :data:`PROCESS_NOISE` of the model states (-)
    v0_sigma : 1-sigma of the initial speed (m/s)
    theta_step : largest change of theta by one scalar update (-)
    small_slip_params : parameters updated only while theta is held (at small slip, where
        the force is set by them and not by theta), held while theta is active
    brake_on : applied brake torque above which the vehicle brakes (N m): the nuisance
        parameters are learnt only then
    gate : NIS above which a scalar reading is rejected (-; chi-square(1) 99.99 %: 15.1)
    stuck_repeats : exact repeats of a value for newer instants after which a channel that
        the filter predicts to have changed (by more than 4 sigma of its noise and two
        quantisation steps) is stuck
    reinflate_after : consecutive gated readings after which the covariance is re-inflated
    jump_window, jump_nis, jump_sigma, jump_holdoff : jump detector: window (s), mean-NIS
        threshold (-), theta's 1-sigma is raised to at least ``jump_sigma`` (-), no new
        trigger for ``jump_holdoff`` (s)
    jump_tyre_scale : the tyre states' 1-sigma after a jump, in units of their prior (-):
        a friction jump moves the deflections and forces across their range (about 3 mm,
        1 kN), and the accelerometer, the direct witness of the force drop, must not be
        gated then (it would leave the speed integrating the old force)
    divergence_window, divergence_nis : divergence detector: window (s), threshold (-)
    """

    period: float = 1e-3
    estimate: tuple = ("theta",)
    theta_prior: float = 1.0
    theta_sigma: float = 0.35
    q_theta: float = 0.05
    e_on: float = 0.15
    e_full: float = 0.4
    v_min: float = 2.0
    q_param: float = 1e-4
    q_scale: float = 1.0
    v0_sigma: float = 0.5
    theta_step: float = 0.03
    small_slip_params: tuple = ("stiffness",)
    brake_on: float = 50.0
    gate: float = 15.1
    stuck_repeats: int = 5
    reinflate_after: int = 10
    jump_window: float = 0.02
    jump_nis: float = 15.0
    jump_sigma: float = 0.3
    jump_holdoff: float = 0.06
    jump_tyre_scale: float = 10.0
    divergence_window: float = 0.5
    divergence_nis: float = 40.0
    param_sigma: dict = field(default_factory=lambda: dict(PARAM_SIGMA))

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"FilterTuning.{f.name} = {v!r} must be finite and >= 0")
        if self.period <= 0:
            raise ValueError(f"FilterTuning.period = {self.period!r} must be > 0 (s)")
        if not self.e_full > self.e_on:
            raise ValueError(f"FilterTuning: e_full = {self.e_full} must exceed e_on = {self.e_on}")
        bad = [e for e in self.estimate if e not in ESTIMABLE]
        if bad or "theta" not in self.estimate:
            raise ValueError(f"FilterTuning.estimate = {self.estimate!r}: must contain 'theta' and only "
                             f"{list(ESTIMABLE)}")
        if not 0.05 <= self.theta_prior <= 3.0:
            raise ValueError(f"FilterTuning.theta_prior = {self.theta_prior} is outside [0.05, 3]")

    def with_(self, **changes) -> FilterTuning:
        from dataclasses import replace

        return replace(self, **changes)


class FrictionFilter:
    """Base of :class:`estimators.ekf.FrictionEKF` and :class:`estimators.ukf.FrictionUKF`.

    Parameters
    ----------
    model : VehicleModel
        Nominal vehicle with the estimator's tyre (``tyremodels.catalog.make_tyre``).
    sensors : SensorSuite
        The sensors of the loop (their data-sheet figures set the noise model).
    R_e : float
        Nominal rolling radius (m), for the initial speed.
    tuning : FilterTuning
    prior : (z0, P0) or None
        Explicit prior of the filter state (tests of consistency); None: from the wheel
        speeds at the first sample.
    jit : bool
        Compile the model Functions.
    """

    oracle = False

    def __init__(self, model, sensors, R_e: float, tuning: FilterTuning | None = None, prior=None,
                 jit: bool = False, filter_model: FilterModel | None = None):
        self.tuning = tuning or FilterTuning()
        tn = self.tuning
        self.period = tn.period
        self.fm = filter_model or FilterModel(model, sensors, tn.period, tn.estimate, jit=jit)
        fm = self.fm
        self.model, self.R_e = model, float(R_e)
        self.prior = prior
        self.p_nominal = PARAMS.defaults
        self._ith_p = PARAMS.index("theta")
        S = fm.states
        self.i_theta = fm.i_theta
        # the schedule of the parameters (module docstring, item 5)
        self._i_small = [S.index(n) for n in self.tuning.small_slip_params if n in S.names]
        self._i_nuisance = [S.index(n) for n in fm.estimated if n != "theta"]
        self._i_bias = [i for i, n in enumerate(S.names) if n.endswith(".bias")]
        self._i_brake_inputs = [i for i, n in enumerate(model.inputs.names) if n.startswith("T_b")]
        self.braking = False
        self._held_now = None
        ms = model.states
        names = list(ms.names)
        self._v_derived = "v" not in names
        est = [s for s in ms]
        if self._v_derived:
            est.append(("v", "m/s", "speed over ground"))
        est += [s for s in S if s.name not in names]
        #: Layout of the estimate: model states, v, low-pass and bias states, parameters.
        self.estimates = Layout(est)
        self._est_idx_model = np.arange(len(ms))
        self._z_in_est = np.array([self.estimates.index(n) for n in S.names], dtype=int)
        self._v_idx = self.estimates.index("v")
        # index sets
        self._wheel = [k for k, c in enumerate(fm.channels) if c.output.startswith("omega")]
        self._by_sensor: dict[str, list[int]] = {}
        for k, c in enumerate(fm.channels):
            self._by_sensor.setdefault(c.sensor, []).append(k)
        self._i_model = np.arange(fm.n_model)
        #: 1-sigma of the filter's rate of each channel, for the age of a reading
        self._rate_sigma = [RATE_SIGMA.get(model.outputs.unit(c.output), 0.0) for c in fm.channels]
        self._bounds = [(S.index(n), *PARAM_RANGE[n]) for n in fm.estimated]
        self._limit = (self.i_theta, self.tuning.theta_step)
        self._i_tyre = [i for i, n in enumerate(S.names[: fm.n_model]) if "." in n]
        self._i_wheel = [i for i, n in enumerate(S.names[: fm.n_model]) if n.startswith("omega")]
        self._q_base, self._p0 = self._noise()
        self._make_core()
        self.reset(0.0)

    # -- configuration of noise -----------------------------------------------------------
    def _noise(self):
        fm, tn = self.fm, self.tuning
        q = np.zeros(fm.n)
        p0 = np.zeros(fm.n)
        chans = {c.lowpass: c for c in fm.channels if c.lowpass}
        chans.update({c.bias: c for c in fm.channels if c.bias})
        for i, s in enumerate(fm.states):
            if i < fm.n_model:
                q[i] = PROCESS_NOISE[s.unit] * tn.q_scale
                p0[i] = PRIOR_SIGMA[s.unit] ** 2
            elif s.name.endswith(".filtered"):
                q[i] = 1e-4
                p0[i] = 0.5**2
            elif s.name.endswith(".bias"):
                c = chans[s.name]
                q[i] = c.bias_walk + 1e-7
                p0[i] = c.bias_std**2 + 0.05**2
            elif s.name == "theta":
                p0[i] = tn.theta_sigma**2
            else:
                q[i] = tn.q_param
                p0[i] = tn.param_sigma[s.name] ** 2
        return q * tn.period, p0

    # -- protocol ---------------------------------------------------------------------------
    def reset(self, t0: float = 0.0, x_true=None) -> None:
        self.t = t0
        self.initialised = False
        self.excitation = 0.0
        self.theta_active = False
        self._xr = np.zeros(len(self.fm.rest))
        self._xr_next = self._xr
        self._last_sample = {}
        self._repeat = {}
        self._last_value = {}
        self._stuck_ref = {}
        self._gated_run = {}
        self._ydot = np.zeros(len(self.fm.channels))
        self._ydot_hist = deque(maxlen=100)
        self._y_prev = None
        self._nis_window = deque()
        self._div_window = deque()
        self._nis_sum = self._div_sum = 0.0
        self._n_steps = 0
        self._held_now = None
        self.braking = False
        self.counts = {"gated": 0, "nan": 0, "stuck": 0, "repeats": 0, "jumps": 0, "resets": 0,
                       "reinflations": 0,
                       "accepted": 0}
        self._jump_hold = -math.inf
        self.last_nis = math.nan
        self.last_nis_dof = 0
        if self.prior is not None:
            z0, P0 = self.prior
            self._set(z0, P0)
            self._xr = np.zeros(len(self.fm.rest))
            self.initialised = True

    def covariance(self) -> np.ndarray:
        """The filter covariance (layout :attr:`fm.states`)."""
        return self.P.copy()

    def state(self) -> np.ndarray:
        return self.x.copy()

    def _initial(self, omegas: dict):
        fm = self.fm
        v0 = max(max(omegas.values()) * self.R_e, 0.5)
        x = np.asarray(self.model.initial_state(v0), dtype=float)
        for name, w in omegas.items():
            if name in self.model.states.names:
                x[self.model.states.index(name)] = w
        zm, xr = fm.split_model_state(x)
        z = np.zeros(fm.n)
        z[: fm.n_model] = zm
        for i, s in enumerate(fm.states):
            if s.name in PARAMS.names:
                z[i] = self.tuning.theta_prior if s.name == "theta" else PARAMS.defaults[PARAMS.index(s.name)]
        P0 = np.diag(self._p0)
        for name in ("v", "vx"):
            if name in fm.states.names:
                P0[fm.states.index(name), fm.states.index(name)] = self.tuning.v0_sigma**2
        return z, P0, xr

    def _ingest(self, t, measurements):
        """Scalar readings (channel, value, t_valid) of the delivered measurements, the
        NaN and repeat bookkeeping."""
        out = []
        for m in measurements:
            ks = self._by_sensor.get(m.sensor)
            if ks is None:
                continue
            self._last_sample[m.sensor] = t
            for k in ks:
                c = self.fm.channels[k]
                v = float(m.values[c.index])
                if not math.isfinite(v):
                    self.counts["nan"] += 1
                    self._flags.add(f"nan:{m.sensor}")
                    continue
                tv = m.t_valid if m.t_valid is not None else m.t
                last, last_tv = self._last_value.get(k, (None, None))
                if m.t_valid is not None and v == last and tv == last_tv:
                    # the same reading of the same instant again (an encoder without a new
                    # edge): no new information; used twice it would count the edge twice
                    # (after a re-inflation it collapsed theta's variance with a zero
                    # innovation, at a friction level that was still wrong)
                    self.counts["repeats"] += 1
                    continue
                if v != last:
                    self._repeat[k] = 0
                    self._stuck_ref[k] = None
                elif tv != last_tv:  # the same value for a newer instant (an encoder
                    # without a new edge repeats its reading with the same t_valid)
                    self._repeat[k] = self._repeat.get(k, 0) + 1
                self._last_value[k] = (v, tv)
                out.append((k, v, tv))
        return out

    def update(self, t: float, measurements, u_applied, truth=None) -> Estimate:
        self._flags = set()
        u = np.asarray(u_applied, dtype=float)
        readings = self._ingest(t, measurements)
        if not self.initialised:
            omegas = {self.fm.channels[k].output: v for k, v, _ in readings if k in self._wheel}
            if not omegas:
                self.t = t
                return self._estimate(t, "waiting for wheel speeds")
            z, P, xr = self._initial(omegas)
            self._set(z, P)
            self._xr = xr
            self.initialised = True
            self.t = t
            return self._estimate(t, "initialised")
        n = max(int(round((t - self.t) / self.period)), 0)
        self.t = t
        # the excitation is judged at a low plausible friction level, theta - 2 sigma
        i = self.i_theta
        self.p_nominal[self._ith_p] = min(max(self.x[i] - 2.0 * math.sqrt(max(self.P[i, i], 0.0)), 0.05),
                                          3.0)
        for _ in range(n - 1):
            self._predict(u, self._Q())
        ym, C, e = self._predict_measure(u, self._Q()) if n else self._measure(u)
        if self._y_prev is not None and n:
            self._ydot = (ym - self._y_prev) / (n * self.period)
            self._ydot_hist.appendleft(self._ydot)
        v = self._speed()
        self.excitation = e if math.isfinite(e) else 0.0
        self.theta_active = self.excitation >= self.tuning.e_on and v >= self.tuning.v_min
        items = []
        for k, val, tv in readings:
            c = self.fm.channels[k]
            if self._is_stuck(k, ym[k], 4.0 * math.sqrt(c.variance(val)) + 2.0 * c.resolution(val)):
                self.counts["stuck"] += 1
                self._flags.add(f"stuck:{c.sensor}")
                continue
            val, r = c.reading(val)
            age = t - tv
            # the compensation of the age is only as good as the filter's rate: 1-sigma
            # rate_sigma (channel units per second) times the age
            r += (age * self._rate_sigma[k]) ** 2
            items.append((k, val, r, -self._change_since(k, age), self.tuning.gate))
        self.braking = bool(self._i_brake_inputs) and v >= self.tuning.v_min and \
            max(u[i] for i in self._i_brake_inputs) > self.tuning.brake_on
        frozen = self._held()
        self._held_now = frozen
        x_before = self.x.copy()
        results = self._scalar_updates(items, ym, C, frozen, x_before) if items else []
        # a large surprise while the tyre slides: reopen theta and the tyre and wheel
        # states, and take the readings again (a genuine outlier still fails the gate;
        # stuck readings never get here)
        surprised = [j for j, (it, res) in enumerate(zip(items, results, strict=True))
                     if not res[2]]
        if surprised and self.theta_active and t >= self._jump_hold:
            self._jump(wheels=True)
            self._jump_hold = t + self.tuning.jump_holdoff
            again = self._scalar_updates([items[j] for j in surprised], ym, C, frozen, x_before)
            for j, res in zip(surprised, again, strict=True):
                results[j] = res
        self._project()
        self._y_prev = ym + C @ (self.x - x_before)
        self._bookkeeping(t, items, results)
        self._check_health(t)
        for s, ts in self._last_sample.items():
            per = self.fm.channels[self._by_sensor[s][0]].period
            if t - ts > 3 * per + 1e-9:
                self._flags.add(f"dropout:{s}")
        return self._estimate(t, None)

    def _is_stuck(self, k: int, predicted: float, threshold: float) -> bool:
        """A channel repeating its value exactly for ``stuck_repeats`` newer instants while
        the filter predicts it to have changed by more than ``threshold`` (4 sigma of its
        noise plus two quantisation steps)."""
        n = self._repeat.get(k, 0)
        if n == 1:
            self._stuck_ref[k] = predicted
        if n < self.tuning.stuck_repeats or self._stuck_ref.get(k) is None:
            return False
        return abs(predicted - self._stuck_ref[k]) > threshold

    def _change_since(self, k: int, age: float) -> float:
        """Predicted change of channel k over the last ``age`` seconds: the integral of
        its rate along the filter's own recent trajectory (one rate per period, newest
        first; older than the history: the oldest rate)."""
        if age <= 0.0:
            return 0.0
        dt = self.period
        out, left = 0.0, age
        rate = 0.0
        for rates in self._ydot_hist:
            rate = rates[k]
            step = dt if left > dt else left
            out += rate * step
            left -= step
            if left <= 0.0:
                return out
        return out + rate * left

    def _project(self):
        """Clip the estimated parameters into their physical range."""
        x = self.x
        for i, lo, hi in self._bounds:
            if not lo <= x[i] <= hi:
                x[i] = min(max(x[i], lo), hi)

    def _activity(self) -> float:
        """Theta's activity s in [0, 1]: 0 held, ramping with the excitation from e_on to
        e_full (0 below v_min)."""
        if not self.theta_active:
            return 0.0
        tn = self.tuning
        return min(max((self.excitation - tn.e_on) / (tn.e_full - tn.e_on), 0.0), 1.0)

    def _held(self):
        """Indices of the parameters held (consider updates) at this update: theta unless
        excited; the nuisance parameters unless braking; the sensor biases while braking
        (they are calibrated in cruise); the small-slip parameters also while theta is
        active."""
        held = [] if self.theta_active else [self.i_theta]
        if not self.braking:
            held += self._i_nuisance
        else:
            held += self._i_bias
            if self.theta_active:
                held += self._i_small
        return np.array(held, dtype=int) if held else None

    def _Q(self):
        """The diagonal of the process-noise covariance of one period (no random walk of a
        held parameter; the schedule of the last update)."""
        q = self._q_base.copy()
        q[self.i_theta] = self.tuning.q_theta * self._activity() * self.tuning.period
        held = self._held_now
        if held is not None:
            q[held] = 0.0
        return q

    def _speed(self):
        x = self.x
        S = self.fm.states
        if "v" in S.names:
            return float(x[S.index("v")])
        return float(math.hypot(x[S.index("vx")], x[S.index("vy")]))

    def _bookkeeping(self, t, items, results):
        nis_sum, dof = 0.0, 0
        for (k, _, _, _, _), (nu, S, ok) in zip(items, results, strict=True):
            nis = nu * nu / S if S > 0 else math.inf
            c = self.fm.channels[k]
            v = min(nis, 1e3)
            self._nis_window.append((t, v))
            self._div_window.append((t, v))
            self._nis_sum += v
            self._div_sum += v
            if ok:
                nis_sum += nis
                dof += 1
                self.counts["accepted"] += 1
                self._gated_run[k] = 0
                continue
            self.counts["gated"] += 1
            self._flags.add(f"gated:{c.sensor}")
            self._gated_run[k] = self._gated_run.get(k, 0) + 1
            if self._gated_run[k] >= self.tuning.reinflate_after:
                self._reinflate(k, nu)
                self._gated_run[k] = 0
        self.last_nis, self.last_nis_dof = (nis_sum, dof) if dof else (math.nan, 0)
        tn = self.tuning
        while self._nis_window and self._nis_window[0][0] < t - tn.jump_window:
            self._nis_sum -= self._nis_window.popleft()[1]
        while self._div_window and self._div_window[0][0] < t - tn.divergence_window:
            self._div_sum -= self._div_window.popleft()[1]
        if self.theta_active and len(self._nis_window) >= 5 and t >= self._jump_hold:
            mean = self._nis_sum / len(self._nis_window)
            if mean > tn.jump_nis:
                self._jump()
                self._jump_hold = t + tn.jump_holdoff
                self._nis_window.clear()
                self._nis_sum = 0.0

    def _jump(self, wheels: bool = False):
        P = self.P.copy()
        i = self.i_theta
        P[i, i] = max(P[i, i], self.tuning.jump_sigma**2)
        # the tyre states were consistent with the old friction: reopen them too
        for j in self._i_tyre:
            P[j, j] = max(P[j, j], self._p0[j] * self.tuning.jump_tyre_scale**2)
        for j in self._i_wheel if wheels else []:
            P[j, j] = max(P[j, j], self._p0[j])
        self._set(self.x, P)
        self.counts["jumps"] += 1
        self._flags.add("jump")

    def _reinflate(self, k: int, nu: float):
        """The filter has lost channel k: the model states back to (at least) their prior
        variance, decorrelated from the rest, and the state the channel reads to at least
        the square of its last innovation, so that its readings are accepted again."""
        P = self.P.copy()
        i = self._i_model
        d = np.maximum(np.diag(P)[i], self._p0[i])
        out = self.fm.channels[k].output
        if out in self.fm.states.names[: self.fm.n_model]:
            j = self.fm.states.index(out)
            d[j] = max(d[j], 4.0 * nu * nu)
        P[np.ix_(i, i)] = np.diag(d)
        P[i[:, None], self.fm.n_model:] = 0.0
        P[self.fm.n_model:, i] = 0.0
        if self.theta_active:
            # while the tyre slides a lost channel is a friction surprise: theta reopens too
            j = self.i_theta
            P[j, j] = max(P[j, j], self.tuning.jump_sigma**2)
        self._set(self.x, P)
        self.counts["reinflations"] += 1
        self._flags.add("reinflate")

    def _check_health(self, t):
        P, x = self.P, self.x
        self._n_steps += 1
        # cheap every update (a NaN or inf in the state makes its sum non-finite; one in
        # the covariance reaches the state within an update), the covariance every 10
        # updates, positive definiteness (Cholesky) every 100
        bad = not math.isfinite(float(x.sum()))
        if not bad and self._n_steps % 10 == 0:
            bad = not (math.isfinite(float(P.sum())) and float(np.min(P.diagonal())) > 0.0)
        if not bad and self._n_steps % 100 == 0:
            try:
                np.linalg.cholesky(P)
            except np.linalg.LinAlgError:
                bad = True
        diverged = False
        if len(self._div_window) > 20 and self._div_window[-1][0] - self._div_window[0][0] > \
                0.8 * self.tuning.divergence_window:
            diverged = self._div_sum / len(self._div_window) > self.tuning.divergence_nis
        if bad or diverged:
            x = self.x
            if not np.all(np.isfinite(x)):
                self.initialised = False
                self._flags.add("reinitialise")
            else:
                th = float(np.clip(x[self.i_theta], 0.05, 3.0))
                x = x.copy()
                x[self.i_theta] = th
                self._set(x, np.diag(self._p0))
            self.counts["resets"] += 1
            self._flags.add("reset" if bad else "diverged")
            self._div_window.clear()
            self._div_sum = 0.0

    # -- the estimate ---------------------------------------------------------------------
    def _estimate(self, t, status) -> Estimate:
        n = len(self.estimates)
        values = np.full(n, np.nan)
        sigma = np.full(n, np.nan)
        if self.initialised:
            x, P = self.x, self.P
            fm = self.fm
            values[: len(self.model.states)] = fm.full_state(x, self._xr)
            values[self._z_in_est] = x
            sigma[self._z_in_est] = np.sqrt(np.maximum(P.diagonal(), 0.0))
            if self._v_derived:
                S = fm.states
                i, j = S.index("vx"), S.index("vy")
                v = math.hypot(x[i], x[j])
                g = np.array([x[i], x[j]]) / max(v, 1e-6)
                values[self._v_idx] = v
                sigma[self._v_idx] = math.sqrt(max(g @ P[np.ix_([i, j], [i, j])] @ g, 0.0))
        flags = getattr(self, "_flags", ())
        if status is None:
            status = "tracking" if self.theta_active else "holding"
            if flags:
                status += "|" + ",".join(sorted(flags))
        c = self.counts
        info = {"excitation": self.excitation, "theta_active": self.theta_active, "nis": self.last_nis,
                "nis_dof": self.last_nis_dof, "flags": flags, "n_gated": c["gated"], "n_nan": c["nan"],
                "n_stuck": c["stuck"], "n_jumps": c["jumps"], "n_resets": c["resets"],
                "n_reinflations": c["reinflations"], "n_accepted": c["accepted"]}
        return Estimate(t, values, sigma, status, info)

    # -- hooks of the concrete filters ---------------------------------------------------------
    def _make_core(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def _predict(self, u, Q):  # pragma: no cover - abstract
        raise NotImplementedError

    def _measure(self, u):  # pragma: no cover - abstract
        raise NotImplementedError

    def _predict_measure(self, u, Q):
        """The last prediction of an update and the measurement model at its result."""
        self._predict(u, Q)
        return self._measure(u)

    def _scalar_updates(self, items, ym, C, frozen, x0):  # pragma: no cover - abstract
        raise NotImplementedError

    # the state and covariance live in the concrete filter's ``core`` (filterpy's object)
    @property
    def x(self):
        return self.core.x

    @property
    def P(self):
        return self.core.P

    def _set(self, x, P):
        self.core.x = np.asarray(x, dtype=float).copy()
        self.core.P = np.asarray(P, dtype=float).copy()
