"""Unscented Kalman filter of the friction level on the same model and sensors as the EKF.

:class:`UKFCore` is filterpy's :class:`~filterpy.kalman.UnscentedKalmanFilter` (scaled
sigma points of van der Merwe, ``alpha = 0.5, beta = 2, kappa = 0``) with

* ``predict_batched(fmap, Q)``: all ``2n + 1`` sigma points through the discrete model
  in one call of a CasADi ``map`` (filterpy's ``predict`` then forms the unscented
  transform and redraws the sigma points from the prior);
* ``update_joint(z, hmap, r, gate, frozen)``: the readings of one instant in one joint
  update: predicted measurement ``z_hat = sum W_m Z_i``, ``P_zz = sum W_c (Z_i - z_hat)
  (Z_i - z_hat)^T + R``, ``P_xz = sum W_c (X_i - x)(Z_i - z_hat)^T`` (Julier & Uhlmann
  2004), gating of each reading on its marginal NIS ``nu_j^2 / P_zz,jj``, gain
  ``K = P_xz P_zz^-1`` with the frozen rows scaled (consider or partial update), and
  ``P = P - K P_xz^T - P_xz K^T + K P_zz K^T`` (valid for any gain).

:class:`FrictionUKF` is the estimator (protocol of :mod:`vehicle.blocks`); everything
else (initialisation, multi-rate handling, theta schedule, jumps, divergence) is the
shared :class:`estimators.friction_filter.FrictionFilter`.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter, unscented_transform

from tyremodels.backend import NumericFunction

from .friction_filter import FrictionFilter

ALPHA, BETA, KAPPA = 0.5, 2.0, 0.0


class UKFCore(UnscentedKalmanFilter):
    """filterpy's UKF with batched sigma-point propagation and a joint, gated update."""

    def __init__(self, dim_x: int, alpha: float = ALPHA, beta: float = BETA, kappa: float = KAPPA):
        points = MerweScaledSigmaPoints(dim_x, alpha=alpha, beta=beta, kappa=kappa)
        super().__init__(dim_x, 1, 1.0, hx=lambda x: x[:1], fx=lambda x, dt: x, points=points)
        self._fmap = None

    def compute_process_sigmas(self, dt, fx=None, **fx_args):
        sigmas = self.points_fn.sigma_points(self.x, self.P)
        if self._fmap is None:
            return super().compute_process_sigmas(dt, fx, **fx_args)
        self.sigmas_f = self._fmap(sigmas)

    def predict_batched(self, fmap, Q):
        """Sigma points through ``fmap((2n+1) x n) -> (2n+1) x n``; prior by the unscented
        transform with process noise Q."""
        self._fmap = fmap
        self.Q = np.diag(Q) if np.ndim(Q) == 1 else Q
        super().predict()
        self._fmap = None
        self.P = 0.5 * (self.P + self.P.T)
        return self.x

    def update_joint(self, z, hmap, r, gate=np.inf, frozen=None, scale=0.0, limit=None):
        """Joint update with readings ``z`` (m), ``hmap(sigmas) -> (2n+1) x m`` and noise
        variances ``r`` (m).  Returns per reading ``(nu, S_jj, accepted)``."""
        z = np.asarray(z, dtype=float)
        r = np.asarray(r, dtype=float)
        Zs = hmap(self.sigmas_f)
        zp, Pz = unscented_transform(Zs, self.Wm, self.Wc, np.diag(r))
        nu = z - zp
        S = np.diag(Pz).copy()
        ok = (S > 0) & (nu * nu <= gate * S)
        out = [(float(nu[j]), float(S[j]), bool(ok[j])) for j in range(z.size)]
        if not ok.any():
            return out
        if not ok.all():
            Zs, zp, nu = Zs[:, ok], zp[ok], nu[ok]
            Pz = Pz[np.ix_(ok, ok)]
        dX = self.sigmas_f - self.x
        dZ = Zs - zp
        Pxz = (self.Wc[:, None] * dX).T @ dZ
        K = np.linalg.solve(Pz, Pxz.T).T
        if frozen is not None:
            K[frozen, :] *= scale
        if limit is not None:
            step = abs(float(K[limit[0]] @ nu))
            if step > limit[1]:
                K[limit[0]] *= limit[1] / step
        self.x = self.x + K @ nu
        KPxz = K @ Pxz.T
        P = self.P - KPxz - KPxz.T + K @ Pz @ K.T
        self.P = 0.5 * (P + P.T)
        self.K, self.y, self.S = K, nu, Pz
        # sigma points of the posterior for a further update at the same instant
        self.sigmas_f = self.points_fn.sigma_points(self.x, self.P)
        return out


class FrictionUKF(FrictionFilter):
    """UKF of the friction level on the EKF's model (:mod:`estimators.friction_filter`)."""

    name = "ukf"

    def _make_core(self):
        fm = self.fm
        self.core = UKFCore(fm.n)
        N = 2 * fm.n + 1
        self._pmap = NumericFunction(fm.f_pred.map("pred_map", "serial", N, [1, 2, 3], []))
        self._mmap = NumericFunction(fm.f_meas.map("meas_map", "serial", N, [1, 2, 3], []))

    def _predict(self, u, Q):
        xr, p = self._xr, self.p_nominal

        def fmap(sig):
            zn, xrn = self._pmap(sig.T, xr, u, p)
            self._xr_sig = xrn
            return zn.T

        self.core.predict_batched(fmap, Q)
        # positions ride along: the weighted mean of their sigma-point images
        if len(self.fm.rest):
            self._xr = np.asarray(self._xr_sig, dtype=float).reshape(len(self.fm.rest), -1) @ self.core.Wm
        self._u = u

    def _measure(self, u):
        ym, C, y, e = self.fm.num_meas_jac(self.core.x, self._xr, u, self.p_nominal)
        self._u = u
        return ym, C, float(e[0])

    def _scalar_updates(self, items, ym, C, frozen, x0=None, scale=0.0):
        ks = [k for k, *_ in items]
        z = np.array([v for _, v, *_ in items])
        r = np.array([r for _, _, r, _, _ in items])
        corr = np.array([c for _, _, _, c, _ in items])
        gate = items[0][4]
        xr, u, p = self._xr, self._u, self.p_nominal
        core = self.core
        core.sigmas_f = core.points_fn.sigma_points(core.x, core.P)

        def hmap(sig):
            Y = self._mmap(sig.T, xr, u, p)[0]
            return Y[ks, :].T + corr

        return core.update_joint(z, hmap, r, gate, frozen, scale, self._limit)
