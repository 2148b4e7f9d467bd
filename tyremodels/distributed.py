"""Distributed (PDE) brush and LuGre-brush models with rigid or flexible carcass.

Numerical method (see docs/numerics.md for the derivation)
-----------------------------------------------------------
All models are transport PDEs with unit characteristic speed in (xi, s) (Eqs. 1, 14).
On the grid ``xi_i = i h``, ``h = 2a / n_cells``, with step ``ds = h`` every bristle
moves exactly one node per step, so the PDE reduces to an ODE along each
characteristic:

* brush:  du/ds = sigma'(s) + A_phi [a - xi(s), 0]^T                      (Eq. 25)
* LuGre:  dz/ds = sigma'(s) + A_phi [a - xi(s), 0]^T - lambda(s) z        (Eq. 14)

with ``lambda = c0 v_mu / (V_r g(v_mu))`` (Eq. 47).  The dissipative term is integrated
exactly (exponential, ``E = exp(-int lambda ds)``); slip and spin sources by the
trapezoidal rule.  The transient slip sigma'(s) is a function of s only, so every
bristle receives the same step integral ``S = int sigma' ds``.  ``S`` is found
*implicitly* from the carcass relation ``C' delta = F`` (Eq. 10) together with
``delta^{n+1} = delta^n + int sigma ds - S`` (Eq. 3), which is linear in ``S``: this
replaces the nonlocal terms of Eqs. (27), (49), (53) and is unconditionally stable.

For the LuGre Case II (c1 + c2 != 0) the force obeys
``l dF/ds = F_eq(z, s) - F`` with ``l = V_r (c1 + c2) F_z S'`` (Eqs. 52-53, rearranged),
a fast mode of length tens of micrometres to millimetres.  It is integrated
exponentially (exact for F_eq linear over the step), which reduces to ``F = F_eq``
(Case I, or a rigid carcass) as ``l -> 0``.  One code path therefore serves Case I,
Case II, rigid and flexible carcass.

The brush model with limited friction (Sect. 3.3) uses the same transport; after each
step every bristle whose stress exceeds the traction bound ``mu q_z`` is returned to the
bound (closest-point projection), bristle by bristle, so no unique breakaway point is
assumed.  The carcass coupling then makes ``F(S)`` piecewise smooth; ``S`` is found by
a safeguarded semismooth Newton iteration.

Forces use the trapezoidal rule over the nodes.  The scheme is second order in h.
"""

from __future__ import annotations

import math

import numpy as np

from .friction import sliding_function
from .inputs import SlipInputs
from .params import BrushParams, LuGreParams
from .solution import TyreSolution

#: Smallest grid accepted: below this the patch is not resolved at all.
MIN_CELLS = 4


# ---------------------------------------------------------------------------
# Grid, inputs and initial conditions
# ---------------------------------------------------------------------------


def _grid(a: float, n_cells: int, s_end: float, owner: str):
    if isinstance(n_cells, bool) or not isinstance(n_cells, (int, np.integer)):
        raise TypeError(f"{owner}: n_cells must be an integer, got {n_cells!r}")
    if n_cells < MIN_CELLS:
        raise ValueError(f"{owner}: n_cells = {n_cells} is too small; use at least {MIN_CELLS}")
    if not isinstance(s_end, (int, float, np.floating)) or not math.isfinite(s_end) or s_end <= 0:
        raise ValueError(f"{owner}: s_end = {s_end!r} must be a finite distance > 0 (m)")
    h = 2.0 * a / n_cells
    n_steps = int(math.ceil(s_end / h - 1e-9))
    xi = h * np.arange(n_cells + 1)
    s = h * np.arange(n_steps + 1)
    return h, xi, s


def _keep_mask(keep, s: np.ndarray, owner: str) -> np.ndarray:
    """Which steps store the field: ``"all"``, ``None``/``"none"`` or an array of s."""
    if isinstance(keep, str):
        if keep == "all":
            return np.ones(s.size, dtype=bool)
        if keep == "none":
            return np.zeros(s.size, dtype=bool)
        raise ValueError(f"{owner}: keep = {keep!r}; use 'all', 'none' or an array of s values")
    if keep is None:
        return np.zeros(s.size, dtype=bool)
    want = np.atleast_1d(np.asarray(keep, dtype=float))
    if not np.all(np.isfinite(want)) or np.any(want < 0) or np.any(want > s[-1] + 1e-12):
        raise ValueError(f"{owner}: keep values must lie in [0, {s[-1]:.6g}] m")
    mask = np.zeros(s.size, dtype=bool)
    mask[np.clip(np.rint(want / (s[1] - s[0])).astype(int), 0, s.size - 1)] = True
    return mask


def _initial_field(f0, xi: np.ndarray, owner: str, name: str) -> np.ndarray:
    """Initial field (2, n_xi) from None (zero), a callable of xi or an array."""
    if f0 is None:
        return np.zeros((2, xi.size))
    if callable(f0):
        val = np.asarray(f0(xi), dtype=float)
    else:
        val = np.asarray(f0, dtype=float)
    if val.shape == (xi.size, 2):
        val = val.T
    if val.shape != (2, xi.size):
        raise ValueError(
            f"{owner}: {name} must give shape ({xi.size}, 2) on the grid, got {val.shape}"
        )
    if not np.all(np.isfinite(val)):
        raise ValueError(f"{owner}: {name} contains non-finite values")
    scale = max(np.max(np.abs(val)), 1e-300)
    if np.any(np.abs(val[:, 0]) > 1e-9 * scale + 1e-15):
        raise ValueError(
            f"{owner}: {name} violates the compatibility condition {name}(0) = 0 (Eqs. 4b, 17b); "
            f"got {val[:, 0]}"
        )
    out = val.copy()
    out[:, 0] = 0.0
    return out


def _trapz_weights(h: float, n_nodes: int) -> np.ndarray:
    c = np.full(n_nodes, h)
    c[0] = c[-1] = 0.5 * h
    return c


def _phi1(x: np.ndarray) -> np.ndarray:
    """(1 - exp(-x)) / x, with the limit 1 at x = 0 and 0 at x = inf."""
    x = np.asarray(x, dtype=float)
    out = np.ones_like(x)
    big = np.isinf(x)
    nz = (x > 1e-12) & ~big
    out[nz] = -np.expm1(-x[nz]) / x[nz]
    out[big] = 0.0
    small = (x <= 1e-12) & ~big
    out[small] = 1.0 - 0.5 * x[small]
    return out


def _spin_increments(phi: np.ndarray, xi: np.ndarray, a: float, h: float) -> np.ndarray:
    """Trapezoidal integral of phi(s) (a - xi(s)) along each characteristic of each step.

    Row n, column i: bristle moving from node i to i+1 during step n -> n+1 (Eq. 25).
    Exact when phi is constant over the step (the integrand is then linear).
    """
    lever0 = a - xi[:-1]
    lever1 = a - xi[1:]
    return 0.5 * h * (phi[:-1, None] * lever0[None, :] + phi[1:, None] * lever1[None, :])


# ---------------------------------------------------------------------------
# Brush model, vanishing sliding and LuGre-brush: one linear transport core
# ---------------------------------------------------------------------------


def _linear_transport(
    *,
    h: float,
    xi: np.ndarray,
    s: np.ndarray,
    sig: np.ndarray,
    phi: np.ndarray,
    E: np.ndarray,
    P: np.ndarray,
    comp: np.ndarray,
    field0: np.ndarray,
    keep: np.ndarray,
    relax_len: np.ndarray,
    relax_node: np.ndarray,
    F0: np.ndarray,
    Feq_const: np.ndarray,
    alpha: np.ndarray,
    beta: np.ndarray,
    w_force: np.ndarray,
    w_end: np.ndarray,
    moment_of,
):
    """March the linear transport with implicit carcass coupling.

    The force law is ``F_eq(z) = alpha_n * (z . w_force) + beta_n * (z . w_end)
    + Feq_const_n`` per direction (row), where ``w_end`` collects the boundary and
    derivative terms of Eq. (53).  ``relax_len`` (n_steps, 2) is the length ``l`` of
    the fast force mode over each step (0 for Case I / brush / rigid carcass).

    Returns arrays F (n_s, 2), delta (n_s, 2), Mz (n_s,), fields at kept steps and the
    instantaneous transient slip sigma' (n_s, 2).
    """
    n_s = s.size
    n_nodes = xi.size
    spin_inc = _spin_increments(phi, xi, xi[-1] / 2.0, h)  # (n_s - 1, N)
    I_sig = 0.5 * h * (sig[:-1] + sig[1:])  # (n_s - 1, 2)

    z = field0.copy()
    F = np.empty((n_s, 2))
    delta = np.empty((n_s, 2))
    Mz = np.empty(n_s)
    sig_p = np.empty((n_s, 2))
    fields = []

    def feq(zz, n):
        return alpha[n] * (zz @ w_force) + beta[n] * (zz @ w_end) + Feq_const[n]

    F[0] = F0
    delta[0] = comp * F0
    Feq_prev = feq(z, 0)
    sig_p[0] = _transient_slip(sig[0], Feq_prev, F0, relax_node[0], comp)
    Mz[0] = moment_of(z, 0, sig_p[0])
    if keep[0]:
        fields.append((0, z.copy(), sig_p[0].copy()))

    # Sums of the weights over the nodes 1..N (the bristles that receive S).
    wf1 = w_force[1:].sum()
    we1 = w_end[1:].sum()
    A = np.empty((2, n_nodes - 1))
    z_new = np.empty_like(z)
    z_new[:, 0] = 0.0
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        r_all = np.where(relax_len > 0.0, h / relax_len, np.inf)
    er_all = np.exp(-r_all)
    p1_all = _phi1(r_all)
    for n in range(n_s - 1):
        Ex, Ey = E[n]
        Px, Py = P[n]
        # Bristle states after transport and source terms, before the common S.
        np.multiply(z[0, :-1], Ex, out=A[0])
        np.multiply(z[1, :-1], Ey, out=A[1])
        A[1] += Py * spin_inc[n]
        GA = alpha[n + 1] * (A @ w_force[1:]) + beta[n + 1] * (A @ w_end[1:])
        GP = P[n] * (alpha[n + 1] * wf1 + beta[n + 1] * we1)
        er = er_all[n]
        p1 = p1_all[n]
        c_new = 1.0 - p1  # weight of F_eq^{n+1}
        c_old = p1 - er  # weight of F_eq^n
        known = er * F[n] + c_new * (GA + Feq_const[n + 1]) + c_old * Feq_prev
        denom = 1.0 + comp * c_new * GP
        if np.any(denom <= 0.0):
            raise FloatingPointError(
                f"carcass coupling is singular at s = {s[n + 1]:.6g} m (denominator {denom}); "
                "the LuGre parameters give a negative effective stiffness "
                "(c1 v_mu / g(v_mu) > 1?)"
            )
        S = (delta[n] + I_sig[n] - comp * known) / denom
        z_new[0, 1:] = A[0] + Px * S[0]
        z_new[1, 1:] = A[1] + Py * S[1]
        z, z_new = z_new, z
        Feq_new = GA + GP * S + Feq_const[n + 1]
        F[n + 1] = er * F[n] + c_new * Feq_new + c_old * Feq_prev
        delta[n + 1] = delta[n] + I_sig[n] - S
        sig_p[n + 1] = _transient_slip(sig[n + 1], Feq_new, F[n + 1], relax_node[n + 1], comp)
        Mz[n + 1] = moment_of(z, n + 1, sig_p[n + 1])
        Feq_prev = Feq_new
        if keep[n + 1]:
            fields.append((n + 1, z.copy(), sig_p[n + 1].copy()))
    return F, delta, Mz, fields, sig_p


def _transient_slip(sig, Feq, F, relax_len, comp):
    """sigma' = sigma - S' dF/ds with l dF/ds = F_eq - F (instantaneous, Eq. 3)."""
    out = np.array(sig, dtype=float)
    fast = relax_len > 0.0
    if np.any(fast):
        dF = (Feq - F) / np.where(fast, relax_len, 1.0)
        out = np.where(fast, sig - comp * dF, out)
    return out


def _pack(s, xi, F, delta, Mz, fields, stress_of, meta, n_s_keep_all):
    if fields:
        idx = np.array([f[0] for f in fields])
        field = np.stack([f[1].T for f in fields])
        stress = np.stack([stress_of(f[0], f[1], f[2]).T for f in fields])
    else:
        idx = np.zeros(0, dtype=int)
        field = None
        stress = None
    meta = dict(meta, field_steps=idx)
    if fields and idx.size != s.size:
        meta["field_s"] = s[idx]
    return TyreSolution(
        s=s, xi=xi, Fx=F[:, 0].copy(), Fy=F[:, 1].copy(), Mz=Mz, delta=delta,
        field=field, stress=stress, meta=meta,
    )


def simulate_brush(
    params: BrushParams,
    inputs: SlipInputs,
    s_end: float,
    n_cells: int = 200,
    friction: str = "infinite",
    *,
    u0=None,
    keep="all",
) -> TyreSolution:
    """Brush model with rigid or flexible carcass (Sects. 3.1-3.3).

    Parameters
    ----------
    params : BrushParams
        ``Cx``/``Cy = math.inf`` gives the rigid carcass of Eq. (21).
    inputs : SlipInputs
        sigma_x, sigma_y (-), phi (1/m) as numbers or callables of s (m).  V_r does not
        enter the brush model but must be positive.
    s_end : float
        Final travelled distance (m); rounded up to a whole number of steps ``h``.
    n_cells : int
        Cells over the contact length 2a (the step is ds = dxi = 2a / n_cells).
    friction : {"infinite", "limited"}
        Vanishing sliding (Eqs. 21, 25-28) or limited friction (Sect. 3.3).
    u0 : None, callable of xi or (n_cells + 1, 2) array
        Initial bristle deflection (m), with u0(0) = 0.
    keep : "all", "none"/None or array of s
        Steps at which the field u (m) and stress K u (N/m^2) are stored.

    Returns
    -------
    TyreSolution
        ``field`` is u_t (m), ``stress`` is q_t = K u_t (N/m^2).
    """
    owner = "simulate_brush"
    if not isinstance(params, BrushParams):
        raise TypeError(f"{owner}: params must be BrushParams, got {type(params).__name__}")
    if friction not in ("infinite", "limited"):
        raise ValueError(f"{owner}: friction = {friction!r}; use 'infinite' or 'limited'")
    h, xi, s = _grid(params.a, n_cells, s_end, owner)
    inp = inputs.evaluate(s)
    sig = np.stack([inp["sigma_x"], inp["sigma_y"]], axis=1)
    phi = inp["phi"]
    k = np.array([params.kx, params.ky])
    comp = np.array([params.Sx, params.Sy])
    u = _initial_field(u0, xi, owner, "u0")
    keep_mask = _keep_mask(keep, s, owner)
    c = _trapz_weights(h, xi.size)
    lever = params.a - xi
    meta = dict(model="brush", friction=friction, n_cells=n_cells, h=h,
                carcass="rigid" if np.all(comp == 0) else "flexible")

    def stress_of(_n, uu, _sp):
        return k[:, None] * uu

    if friction == "limited":
        return _simulate_brush_limited(params, h, xi, s, sig, phi, k, comp, u, keep_mask, c,
                                       lever, meta, stress_of)

    n_s = s.size
    ones = np.ones((n_s - 1, 2))
    zeros2 = np.zeros((n_s, 2))
    F0 = k * (u @ c)
    alpha = np.tile(k, (n_s, 1))
    beta = np.zeros((n_s, 2))
    w_moment = params.ky * c * lever

    def moment_of(uu, _n, _sp):
        return float(uu[1] @ w_moment)

    F, delta, Mz, fields, _ = _linear_transport(
        h=h, xi=xi, s=s, sig=sig, phi=phi, E=ones, P=ones, comp=comp, field0=u,
        keep=keep_mask, relax_len=zeros2, relax_node=zeros2, F0=F0,
        Feq_const=zeros2,
        alpha=alpha, beta=beta, w_force=c, w_end=np.zeros_like(c), moment_of=moment_of,
    )
    return _pack(s, xi, F, delta, Mz, fields, stress_of, meta, n_s)


# ---------------------------------------------------------------------------
# Brush model with limited friction (Sect. 3.3)
# ---------------------------------------------------------------------------


def _return_map(u: np.ndarray, k: np.ndarray, bound: np.ndarray):
    """Project bristle deflections onto the traction bound |K u| <= mu q_z.

    ``u`` (2, m) trial deflections, ``bound`` (m,) = mu q_z (N/m^2).  Closest-point
    projection in the compliance metric: for a sliding bristle the stress is
    ``q = (K^-1 + gamma I)^-1 u`` with ``|q| = bound`` (Eq. 5b with the sliding
    direction of Eq. 6 opposite to the micro-sliding velocity); isotropic K gives the
    radial return.  Returns the projected u, a mask of sliding bristles and the
    tangent factor bound/|q_trial| used by the Newton iteration.
    """
    q = k[:, None] * u
    qn = np.hypot(q[0], q[1])
    slide = qn > bound
    out = u.copy()
    fac = np.ones_like(qn)
    if np.any(slide):
        uu = u[:, slide]
        b = bound[slide]
        if k[0] == k[1]:
            ratio = b / qn[slide]
            out[:, slide] = uu * ratio
        else:
            # Newton on gamma for sum_j (k_j u_j / (1 + gamma k_j))^2 = b^2.
            gamma = np.maximum(qn[slide] / np.maximum(b, 1e-300) - 1.0, 0.0) / k.max()
            for _ in range(30):
                d = 1.0 + gamma[None, :] * k[:, None]
                qq = k[:, None] * uu / d
                f = np.sum(qq**2, axis=0) - b**2
                df = -2.0 * np.sum(qq**2 * k[:, None] / d, axis=0)
                step = f / np.where(df == 0, -1.0, df)
                gamma = np.maximum(gamma - step, 0.0)
                if np.all(np.abs(f) <= 1e-12 * np.maximum(b**2, 1e-300)):
                    break
            d = 1.0 + gamma[None, :] * k[:, None]
            out[:, slide] = uu / d
        fac[slide] = b / qn[slide]
    return out, slide, fac, q, qn


def _simulate_brush_limited(params, h, xi, s, sig, phi, k, comp, u, keep_mask, c, lever,
                            meta, stress_of):
    n_s = s.size
    bound = params.mu * params.qz.q(xi)
    bound = np.maximum(bound, 0.0)
    u, _, _, _, _ = _return_map(u, k, bound)
    spin_inc = _spin_increments(phi, xi, params.a, h)
    I_sig = 0.5 * h * (sig[:-1] + sig[1:])
    F = np.empty((n_s, 2))
    delta = np.empty((n_s, 2))
    Mz = np.empty(n_s)
    fields = []
    w_moment = params.ky * c * lever
    F[0] = k * (u @ c)
    delta[0] = comp * F[0]
    Mz[0] = float(u[1] @ w_moment)
    if keep_mask[0]:
        fields.append((0, u.copy(), None))
    rigid = bool(np.all(comp == 0.0))
    c1 = c[1:]
    b1 = bound[1:]
    iters_max = 0
    for n in range(n_s - 1):
        w = u[:, :-1].copy()
        w[1] += spin_inc[n]
        rhs = delta[n] + I_sig[n]

        def force(S):
            trial = w + S[:, None]
            proj, slide, fac, q, qn = _return_map(trial, k, b1)
            return proj, slide, fac, q, qn, k * (proj @ c1)

        # Start from the all-stick solution (the linear model's S).
        S = I_sig[n].copy() if rigid else (rhs - comp * k * (w @ c1)) / (
            1.0 + comp * k * (2 * params.a - 0.5 * h))
        proj, slide, fac, q, qn, Fs = force(S)
        if not rigid:
            R = comp * Fs - (rhs - S)
            scale = max(np.max(np.abs(rhs)), h * 1e-6)
            for it in range(60):
                if np.max(np.abs(R)) <= 1e-13 * scale:
                    break
                # Tangent dF/dS: stick bristles contribute K c, sliding ones the radial
                # tangent (bound/|q|)(I - qhat qhat^T) (exact for isotropic K).
                J = np.diag(k * c1[~slide].sum())
                if np.any(slide):
                    qh = q[:, slide] / qn[slide]
                    wsl = c1[slide] * fac[slide]
                    T = np.eye(2)[:, :, None] - qh[:, None, :] * qh[None, :, :]
                    J = J + k[:, None] * np.sum(T * wsl, axis=2)
                Jr = comp[:, None] * J + np.eye(2)
                dS = np.linalg.solve(Jr, -R)
                t = 1.0
                for _ in range(30):
                    S_try = S + t * dS
                    out = force(S_try)
                    R_try = comp * out[5] - (rhs - S_try)
                    if np.max(np.abs(R_try)) < np.max(np.abs(R)) or t < 1e-6:
                        break
                    t *= 0.5
                S = S_try
                proj, slide, fac, q, qn, Fs = out
                R = R_try
            else:
                raise RuntimeError(
                    f"simulate_brush(limited): carcass coupling did not converge at "
                    f"s = {s[n + 1]:.6g} m (residual {R})"
                )
            iters_max = max(iters_max, it)
        u = np.empty_like(u)
        u[:, 0] = 0.0
        u[:, 1:] = proj
        F[n + 1] = Fs
        delta[n + 1] = comp * Fs
        Mz[n + 1] = float(u[1] @ w_moment)
        if keep_mask[n + 1]:
            fields.append((n + 1, u.copy(), None))
    meta = dict(meta, newton_iterations_max=iters_max)
    return _pack(s, xi, F, delta, Mz, fields, stress_of, meta, n_s)


# ---------------------------------------------------------------------------
# LuGre-brush model (Sects. 4.1-4.2)
# ---------------------------------------------------------------------------


def simulate_lugre(
    params: LuGreParams,
    inputs: SlipInputs,
    s_end: float,
    n_cells: int = 200,
    *,
    z0=None,
    F0=None,
    keep="all",
) -> TyreSolution:
    """LuGre-brush model, rigid carcass (Eq. 44) or flexible, Case I (Eqs. 49-50) or
    Case II (Eqs. 52-54), the case chosen per direction from c1 + c2.

    Parameters
    ----------
    params : LuGreParams
    inputs : SlipInputs
        Slips (-), spin (1/m), V_r(s) > 0 (m/s) and optionally v_mu (m/s).
    s_end : float
        Final travelled distance (m).
    n_cells : int
        Cells over 2a.
    z0 : None, callable of xi or (n_cells + 1, 2) array
        Initial frictional state (m), z0(0) = 0.
    F0 : None or (2,) array
        Initial force (N) for Case II.  Default: Eq. (54) with no initial viscous
        stress, ``F0 = int c0 z0 q_z dxi`` (a tyre starting from zero slip), which is also
        the only consistent value for Case I.
    keep : "all", "none"/None or array of s
        Steps at which z (m) and the stress mu q_z (N/m) are stored.

    Returns
    -------
    TyreSolution
        ``field`` is z (m); ``stress`` is mu(xi) q_z(xi) (N/m), Eq. (18).
    """
    owner = "simulate_lugre"
    if not isinstance(params, LuGreParams):
        raise TypeError(f"{owner}: params must be LuGreParams, got {type(params).__name__}")
    p = params
    h, xi, s = _grid(p.a, n_cells, s_end, owner)
    inp = inputs.evaluate(s)
    sig = np.stack([inp["sigma_x"], inp["sigma_y"]], axis=1)
    phi = inp["phi"]
    Vr = inp["Vr"]
    v_mu = inp["v_mu"]
    c0 = np.array([p.c0x, p.c0y])
    c1 = np.array([p.c1x, p.c1y])
    ct = c1 + np.array([p.c2x, p.c2y])
    comp = np.array([p.Sx, p.Sy])
    g = sliding_function(v_mu, p.mu_s, p.mu_d, p.v_s, p.delta)
    lam = c0[None, :] * (np.abs(v_mu) / (Vr * g))[:, None]  # Eq. (47), (n_s, 2)
    Lam = 0.5 * h * (lam[:-1] + lam[1:])
    E = np.exp(-Lam)
    P = _phi1(Lam)
    z = _initial_field(z0, xi, owner, "z0")
    keep_mask = _keep_mask(keep, s, owner)
    c = _trapz_weights(h, xi.size)
    qn = p.qz.q(xi)
    dqn = p.qz.dq(xi)
    lever = p.a - xi
    w_force = c * qn  # int (.) q_z dxi
    # Boundary and derivative terms of Eq. (53): -(z(2a) q(2a) - int z dq/dxi).
    w_end = c * dqn
    w_end[-1] -= qn[-1]
    m1 = float(c @ (lever * qn))  # int (a - xi) q_z
    m2 = float(c @ (lever**2 * qn))  # int (a - xi)^2 q_z
    alpha = c0[None, :] - Vr[:, None] * c1[None, :] * lam  # c0 - V_r c1 lambda
    beta = Vr[:, None] * c1[None, :]
    # V_r (c1 + c2) (F_z sigma + int A_phi [a - xi, 0] q_z): spin enters y only.
    Feq_const = Vr[:, None] * ct[None, :] * np.stack([p.Fz * sig[:, 0],
                                                      p.Fz * sig[:, 1] + phi * m1], axis=1)
    Vmid = 0.5 * (Vr[:-1] + Vr[1:])
    relax_len = Vmid[:, None] * ct[None, :] * p.Fz * comp[None, :]  # l = V_r c~ F_z S'
    if F0 is None:
        F0v = c0 * (z @ w_force)
    else:
        F0v = np.asarray(F0, dtype=float).reshape(2)
        if not np.all(np.isfinite(F0v)):
            raise ValueError(f"{owner}: F0 = {F0!r} must be finite")
        if np.any((ct == 0.0) & (np.abs(F0v - c0 * (z @ w_force)) > 1e-9 * (1 + abs(F0v)))):
            raise ValueError(
                f"{owner}: F0 = {F0v} is inconsistent with z0 in a Case I direction, where "
                "F = F_z C0 z_hat (Eq. 57)"
            )
    # Moment about the patch centre, Eq. (20b), with dz/ds eliminated by Eq. (14) and
    # the xi-derivative integrated by parts (see docs/numerics.md).
    wm_z = c * lever * qn  # int (a - xi) q z
    # int (a - xi) q dz/dxi = -a q(2a) z(2a) + int z q - int z (a - xi) dq/dxi
    wm_i = c * qn - c * lever * dqn
    wm_i[-1] -= p.a * qn[-1]

    def moment_of(zz, n, sp):
        zy = zz[1]
        m = alpha[n, 1] * float(zy @ wm_z)
        if beta[n, 1] != 0.0:
            m -= beta[n, 1] * float(zy @ wm_i)  # -V_r c1 int (a - xi) q dz/dxi
        if ct[1] != 0.0:
            m += Vr[n] * ct[1] * (sp[1] * m1 + phi[n] * m2)
        return m

    def stress_of(n, zz, sp):
        # Eq. (18) with V_r dz/ds from Eq. (14): mu = c0 z + V_r c1 dz/ds + V_r c2 (sigma' + spin).
        spin = np.vstack([np.zeros_like(xi), phi[n] * lever])
        src = sp[:, None] + spin
        dzdxi = np.gradient(zz, h, axis=1, edge_order=2)
        dzds = src - lam[n][:, None] * zz - dzdxi
        c2 = np.array([p.c2x, p.c2y])[:, None]
        mu = c0[:, None] * zz + Vr[n] * c1[:, None] * dzds + Vr[n] * c2 * src
        return mu * qn[None, :]

    F, delta, Mz, fields, sig_p = _linear_transport(
        h=h, xi=xi, s=s, sig=sig, phi=phi, E=E, P=P, comp=comp, field0=z, keep=keep_mask,
        relax_len=np.vstack([relax_len, relax_len[-1:]]),
        relax_node=Vr[:, None] * ct[None, :] * p.Fz * comp[None, :], F0=F0v,
        Feq_const=Feq_const, alpha=alpha, beta=beta, w_force=w_force, w_end=w_end,
        moment_of=moment_of,
    )
    meta = dict(model="lugre", n_cells=n_cells, h=h,
                case=(p.case(0), p.case(1)),
                carcass="rigid" if np.all(comp == 0) else "flexible",
                min_relaxation_length_m=float(relax_len.min()) if relax_len.size else 0.0,
                sigma_prime=sig_p)
    return _pack(s, xi, F, delta, Mz, fields, stress_of, meta, s.size)
