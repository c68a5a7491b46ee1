"""The ceiling reference of ``make bench`` (issue 22): the paper physics as one minimal scalar numba loop.

What one vehicle-step of the default configuration costs when nothing but the physics is computed: the leader and
its followers, rows outermost, scalar code per vehicle and DOF, the IDEAL estimator (every follower sees the true
leader). Per row and step: the leader's desired state from its plan, each follower's from the leader (MATH Eq.
30-31, A7; ``kernels/formation.py``), the backstepping sliding-mode law with the online RBF network (Eq. 7-29,
``kernels/controller.py``), and the mode-FL plant (Eq. 6: u_lin + the lumped uncertainty of S2 + the current's
disturbance of §2.6, ``kernels/plant.py``, ``kernels/current.py``) under ``plant.substeps`` RK4 sub-steps. The
terms that depend on time only (the slow uncertainty and the current, at t, t + h/2 and t + h of each sub-step) are
computed once per row-step and shared by the row's vehicles. With ``stream`` the loop also accumulates, per
follower and quantity, the sum of squared formation errors and their largest magnitude from ``first_after`` on
(the package's ``rmse`` and ``max_abs_after``). Nothing else: no record, no finiteness checks, no estimator state.

Every formula is written term by term and in the order of the package's compiled loop
(``uuvgrukf/sim/kernels_nb.py``), so its trajectories equal ``rollout(..., backend="numba")`` with the ideal
estimator to rounding (``tests/test_bench_ceiling.py``): a term left out would show as a deviation. Only the
default configuration's paths exist here; :func:`pack` refuses the others.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

JIT = {"cache": True, "error_model": "numpy"}
TWO_PI = 2.0 * np.pi


@njit(inline="always", **JIT)
def wrap(a):
    """``kinematics.wrap_angle``: the smallest signed angle, in [-pi, pi)."""
    return (a + np.pi) % TWO_PI - np.pi


@njit(inline="always", **JIT)
def accel(u, damping, gains, tt, s, q, x, v, out):
    """``plant.acceleration`` (mode FL) of one vehicle at a stage state (x, v): u_lin + Delta(v, t) + d(eta, t),
    with the stage's time-only terms ``tt[s, q]`` = (the slow uncertainty per DOF (5), V_c^n (3)); indices, not a
    view (a view's reference count would be touched at every call)."""
    for j in range(5):
        out[j] = u[j] + (tt[s, q, j] - damping * v[j])
    ct, st, cp, sp = math.cos(x[3]), math.sin(x[3]), math.cos(x[4]), math.sin(x[4])
    vx, vy, vz = tt[s, q, 5], tt[s, q, 6], tt[s, q, 7]
    a = cp * vx + sp * vy  # J1^T V_c^n (Eq. 4), K_c, then J1 (§2.6)
    vb = cp * vy - sp * vx
    ub = ct * a - st * vz
    wb = st * a + ct * vz
    ub, vb, wb = gains[0] * ub, gains[1] * vb, gains[2] * wb
    a = ct * ub + st * wb
    out[0] = out[0] + (cp * a - sp * vb)
    out[1] = out[1] + (sp * a + cp * vb)
    out[2] = out[2] + (ct * wb - st * ub)


@njit(**JIT)
def simulate(eta0, eta_dot0, plan_eta, plan_dot, plan_ddot, plan_rows, phase, cur_base, offsets, sin_amp, cos_amp,
             gains, dt, n_steps, substeps, damping, frequency, cur_var, cur_freq, c1, k_gain, h_gain, beta, phi,
             centres, width, gamma, sigma, w0, rbf, stream, first_after):
    """The rollout of every row: final (eta, eta_dot) ``(B, N, 5)``, and per follower and quantity the sum of
    squared errors and the largest |error| from step ``first_after`` on ``(B, F, 10)`` (zeros without
    ``stream``). Shapes: states ``(B, N, 5)``, plans ``(P, T, 5)``, ``plan_rows, phase (B,)``, ``cur_base (B, 3)``,
    ``offsets (F, 3)``."""
    B, N = eta0.shape[0], eta0.shape[1]
    F, m = N - 1, centres.shape[0]
    eta_out, ed_out = eta0.copy(), eta_dot0.copy()
    sumsq, maxabs = np.zeros((B, F, 10)), np.zeros((B, F, 10))
    kc = k_gain + c1
    two_b2 = 2.0 * width ** 2
    h = dt / substeps
    W = np.empty((N, 5, m))
    X = np.empty(10)  # the leader's state at t_k (the ideal estimate)
    des = np.empty((3, 5))  # eta_d, eta_dot_d, eta_ddot_d of the vehicle at hand
    u, e = np.empty(5), np.empty(10)  # u_lin; the errors (e1, e1_dot) of the vehicle at hand
    tt = np.empty((substeps, 3, 8))  # time-only terms at t, t + h/2, t + h of each sub-step
    x0, v0, st = np.empty(5), np.empty(5), np.empty(5)
    k1v, k2x, k2v, k3x, k3v, k4x, k4v = np.empty(5), np.empty(5), np.empty(5), np.empty(5), np.empty(5), \
        np.empty(5), np.empty(5)
    for b in range(B):
        eta, ed = eta_out[b], ed_out[b]
        pr, ph = plan_rows[b], phase[b]
        W[:] = w0
        for k in range(n_steps):
            t = k * dt
            for s in range(substeps):  # ``kernels_nb.fl_terms`` and ``current_vec`` (MATH S2, Eq. 3)
                ti = t + s * h
                for q, tq in enumerate((ti, ti + 0.5 * h, ti + h)):
                    arg = frequency * tq + ph
                    sa, ca = math.sin(arg), math.cos(arg)
                    for j in range(5):
                        tt[s, q, j] = sa * sin_amp[j] + ca * cos_amp[j]
                    fac = 1.0 + cur_var * math.sin(cur_freq * tq)
                    for j in range(3):
                        tt[s, q, 5 + j] = fac * cur_base[b, j]
            for j in range(5):
                X[j] = eta[0, j]
                X[5 + j] = ed[0, j]
            for i in range(N):
                if i == 0:  # the leader follows its plan
                    for j in range(5):
                        des[0, j] = plan_eta[pr, k, j]
                        des[1, j] = plan_dot[pr, k, j]
                        des[2, j] = plan_ddot[pr, k, j]
                else:  # ``formation.follower_desired`` from the true leader (MATH Eq. 30-31, A7)
                    moving = X[5] != 0.0 or X[6] != 0.0 or X[7] != 0.0 or X[8] != 0.0 or X[9] != 0.0
                    psi, r = X[4], X[9]
                    U = math.hypot(X[5], X[6])
                    c, sn = math.cos(psi), math.sin(psi)
                    rho_x, rho_y, dz = offsets[i - 1, 0], offsets[i - 1, 1], offsets[i - 1, 2]
                    px = c * rho_x - sn * rho_y
                    py = sn * rho_x + c * rho_y
                    a, bb = r * rho_x, U - r * rho_y
                    r_dot = plan_ddot[pr, k, 4] if moving else 0.0
                    den = a * a + bb * bb
                    des[0, 0] = X[0] + px
                    des[0, 1] = X[1] + py
                    des[0, 2] = X[2] + (dz + 0.0)
                    des[0, 3] = X[3] + 0.0
                    des[0, 4] = X[4] + math.atan2(a, bb)
                    des[1, 0] = X[5] + -r * py
                    des[1, 1] = X[6] + r * px
                    des[1, 2] = X[7] + 0.0
                    des[1, 3] = X[8] + 0.0
                    des[1, 4] = X[9] + r_dot * U * rho_x / (den if den > 0.0 else 1.0)
                    a0 = plan_ddot[pr, k, 0] if moving else 0.0
                    a1 = plan_ddot[pr, k, 1] if moving else 0.0
                    des[2, 0] = a0 + (-r * r * px - r_dot * py)
                    des[2, 1] = a1 + (-r * r * py + r_dot * px)
                    for j in range(2, 5):
                        des[2, j] = (plan_ddot[pr, k, j] if moving else 0.0) + 0.0
                for j in range(5):  # ``controller.control_step`` (MATH Eq. 7-29, sat switching)
                    e1 = eta[i, j] - des[0, j]
                    if j >= 3:
                        e1 = wrap(e1)
                    e1d = ed[i, j] - des[1, j]
                    s_ = kc * e1 + e1d
                    sw = min(max(s_ / phi, -1.0), 1.0)
                    delta = 0.0
                    if rbf:
                        for cc in range(m):
                            ci = centres[cc]
                            d2 = (e1 - ci) ** 2 + (e1d - ci) ** 2
                            hx = math.exp(-d2 / two_b2)
                            delta += W[i, j, cc] * hx
                            W[i, j, cc] = W[i, j, cc] + dt * gamma * (hx * s_ - sigma * W[i, j, cc])
                        u[j] = des[2, j] - kc * e1d - delta - h_gain * (s_ + beta * sw)
                    else:
                        u[j] = des[2, j] - kc * e1d - h_gain * (s_ + beta * sw)
                    e[j], e[5 + j] = e1, e1d
                if stream and i > 0 and k >= first_after:  # e = actual - desired, on the states at t_k
                    for q in range(10):
                        sumsq[b, i - 1, q] += e[q] * e[q]
                        maxabs[b, i - 1, q] = max(maxabs[b, i - 1, q], abs(e[q]))
                if k + 1 == n_steps:  # the last recorded step does not move the plant
                    continue
                for j in range(5):  # ``plant.plant_step``: RK4 with u_lin held
                    x0[j] = eta[i, j]
                    v0[j] = ed[i, j]
                for s in range(substeps):
                    accel(u, damping, gains, tt, s, 0, x0, v0, k1v)
                    for j in range(5):
                        k2x[j] = v0[j] + 0.5 * h * k1v[j]
                        st[j] = x0[j] + 0.5 * h * v0[j]
                    accel(u, damping, gains, tt, s, 1, st, k2x, k2v)
                    for j in range(5):
                        k3x[j] = v0[j] + 0.5 * h * k2v[j]
                        st[j] = x0[j] + 0.5 * h * k2x[j]
                    accel(u, damping, gains, tt, s, 1, st, k3x, k3v)
                    for j in range(5):
                        k4x[j] = v0[j] + h * k3v[j]
                        st[j] = x0[j] + h * k3x[j]
                    accel(u, damping, gains, tt, s, 2, st, k4x, k4v)
                    for j in range(5):
                        e_new = x0[j] + (h / 6.0) * (v0[j] + 2.0 * k2x[j] + 2.0 * k3x[j] + k4x[j])
                        v0[j] = v0[j] + (h / 6.0) * (k1v[j] + 2.0 * k2v[j] + 2.0 * k3v[j] + k4v[j])
                        x0[j] = e_new
                for j in range(5):
                    eta[i, j] = x0[j]
                    ed[i, j] = v0[j]
    return eta_out, ed_out, sumsq, maxabs


def pack(params, eta0: np.ndarray, eta_dot0: np.ndarray, stream: bool = True, t0_s: float = 0.0) -> tuple:
    """The arguments of :func:`simulate` from the package's :class:`uuvgrukf.sim.params.SimParams` and initial
    state (plain arrays and scalars); ``t0_s``: where the stream starts (``metrics.t0_s``). Refuses what this loop
    leaves out (the hydro plant, a Gauss-Markov current or a depth profile, a known-current feed-forward, a switching
    function other than sat, a kinematic replay)."""
    pl, c, cur = params.plant, params.controller, params.plant.current
    refused = [why for why, bad in (
        ("plant=hydro", pl.hydro is not None), ("no current", cur is None),
        ("a Gauss-Markov current", cur is not None and cur.table is not None),
        ("a depth profile", cur is not None and cur.profile is not None),
        ("controller.compensate_current", params.compensate_current),
        (f"switching={c.switching}", c.switching != "sat"),
        ("a kinematic replay", params.plan.kinematic is not None and bool(np.any(params.plan.kinematic)))) if bad]
    if refused:
        raise ValueError(f"the ceiling loop runs the default physics only, not: {', '.join(refused)}")
    T = params.n_steps
    after = np.arange(T) * params.dt >= t0_s - 1e-9  # ``stream.after_mask``
    first_after = int(np.argmax(after)) if after.any() else T
    f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    return (f64(eta0), f64(eta_dot0), f64(params.plan.eta), f64(params.plan.eta_dot), f64(params.plan.eta_ddot),
            np.ascontiguousarray(params.plan_rows, np.int64), f64(pl.phase), f64(cur.base), f64(params.offsets),
            f64(pl.sin_amp), f64(pl.cos_amp), f64(cur.gains), float(params.dt), int(T), int(pl.substeps),
            float(pl.damping), float(pl.frequency), float(cur.variation), float(cur.frequency), float(c.c1),
            float(c.k), float(c.h), float(c.beta), float(c.phi), f64(c.centres), float(c.width), float(c.gamma),
            float(c.sigma), float(c.w0), bool(c.rbf), bool(stream), first_after)


def run(params, eta0: np.ndarray, eta_dot0: np.ndarray, stream: bool = True, t0_s: float = 0.0):
    """:func:`simulate` on the package's params: (eta, eta_dot, sumsq, maxabs)."""
    return simulate(*pack(params, eta0, eta_dot0, stream, t0_s))
