"""The compiled rollout (issue 13): the time loop of :func:`uuvgrukf.sim.rollout.rollout` in numba, blocks of batch
rows on the driver's threads (the kernel releases the GIL), scalar code per vehicle and follower, no temporaries
inside the loop.

Every formula mirrors its numpy reference in :mod:`uuvgrukf.kernels` term by term and in the same evaluation
order (the references are named in each docstring), so the two backends agree to rounding; the tests hold them
to 1e-12. What differs is only how the work is laid out: the Kalman covariance prediction uses the block
structure of A = [[I, dt I], [0, I]] (MATH Eq. 43; adding the exact zeros of the dense product changes nothing),
and the linear solves and the Cholesky factor are written out (LU with partial pivoting, as LAPACK's gesv).

One file on purpose: numba checks only the cached function's own file for changes, and keys a namedtuple argument
on its class name and field types, not its field names. So the cache lives in a directory named by the hash of
this file and of the driver that defines the layouts (``uuvgrukf.sim.KERNEL_SOURCES``, chosen when
:mod:`uuvgrukf.sim` is imported), and an edit to either compiles afresh; a helper moved into another file must be
added to that list (``tests/test_numba_cache.py`` checks that the kernel reads nothing of the package from
elsewhere).

The kernel runs steps [k0, k1) of a block of rows and keeps all of its state in the arrays it is given, so the driver
(:mod:`uuvgrukf.sim.fast`) can stop it at a broadcast instant, let torch predict for every row that needs it
in one call, and go on. Layout of the namedtuples: see :mod:`uuvgrukf.sim.fast`.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

# the estimator's parameter arrays (built by uuvgrukf.sim.fast; rebuilt per row from row-local copies)
Est = namedtuple("Est", "code mode trans Q R_true R_gru mode_trans Qm M")

JIT = {"cache": True, "error_model": "numpy", "nogil": True}
# the helpers allocate nothing, so they run without numba's reference counting: a compiled call increfs every array
# it is passed (namedtuple fields included) on entry and decrefs it on return, and every view (``x[f]``) is an
# incref and a decref of its parent, all atomic: 12 % of a rollout of the paper's five estimators. The caller holds
# the references for the call's duration, so the kernel passes whole row arrays and an index, and the views are
# taken in the helpers (the ``*_of`` / ``*_row`` shims), where they cost nothing. It stays at 2-3 %: the row copies.
LEAF = {**JIT, "_nrt": False, "no_cpython_wrapper": True, "no_cfunc_wrapper": True}  # called from compiled code only
TWO_PI = 2.0 * np.pi
LOG_2PI = float(np.log(2.0 * np.pi))

# estimator codes per row
IDEAL, HOLD, KALMAN, RESIDUAL, IMM = 0, 1, 2, 3, 4
# Kalman-family modes (code KALMAN)
M_KF, M_GRU, M_GRU_KF = 0, 1, 2
# mean transitions
T_KIN, T_CV = 0, 1
# switching functions
SW_SAT, SW_TANH, SW_SIGN = 0, 1, 2


@njit(inline="always", **JIT)
def wrap(a):
    """``kinematics.wrap_angle``: ``(a + pi) % 2 pi - pi`` with Python's modulo written out for a positive divisor
    (fmod, then the divisor added to a negative remainder, and +0 for a zero one), the same bits without numba's
    floor-division helper."""
    m = np.fmod(a + np.pi, TWO_PI)
    if m < 0.0:
        m += TWO_PI
    elif m == 0.0:
        m = 0.0
    return m - np.pi


# ---------------------------------------------------------------- kinematics (kernels/kinematics.py, kalman.py)

@njit(inline="always", **JIT)
def nu_from_state(x, out):
    """``kalman.nu_from_state`` (``kinematics.ned_to_body`` of [eta; eta_dot]): ``(10,) -> (5,)``."""
    ct, st, cp, sp = math.cos(x[3]), math.sin(x[3]), math.cos(x[4]), math.sin(x[4])
    xd, yd, zd = x[5], x[6], x[7]
    out[0] = cp * ct * xd + sp * ct * yd - st * zd
    out[1] = -sp * xd + cp * yd
    out[2] = cp * st * xd + sp * st * yd + ct * zd
    out[3] = x[8]
    out[4] = x[9] * ct


@njit(inline="always", **JIT)
def ned_rate(w, ie, nu, io):
    """``kinematics.body_to_ned`` of the eta in row ``ie`` of ``w`` with nu held, into row ``io``."""
    ct, st, cp, sp = math.cos(w[ie, 3]), math.sin(w[ie, 3]), math.cos(w[ie, 4]), math.sin(w[ie, 4])
    u, v, ww = nu[0], nu[1], nu[2]
    w[io, 0] = cp * ct * u - sp * v + cp * st * ww
    w[io, 1] = sp * ct * u + cp * v + sp * st * ww
    w[io, 2] = -st * u + ct * ww
    w[io, 3] = nu[3]
    w[io, 4] = nu[4] / ct


@njit(**LEAF)
def kinematic_mean(x, nu, horizon, substeps, out, w):
    """``kalman.propagate_mean_kinematic``: RK4 of eta_dot = J(eta) nu over ``horizon`` in ``substeps`` steps,
    then eta_dot = J(eta) nu. ``x (10,) -> out (10,)``; ``w (6, 5)`` scratch rows: 0 eta, 1-4 k1-k4, 5 stage."""
    h = horizon / substeps
    for j in range(5):
        w[0, j] = x[j]
    for _ in range(substeps):
        ned_rate(w, 0, nu, 1)
        for j in range(5):
            w[5, j] = w[0, j] + 0.5 * h * w[1, j]
        ned_rate(w, 5, nu, 2)
        for j in range(5):
            w[5, j] = w[0, j] + 0.5 * h * w[2, j]
        ned_rate(w, 5, nu, 3)
        for j in range(5):
            w[5, j] = w[0, j] + h * w[3, j]
        ned_rate(w, 5, nu, 4)
        for j in range(5):
            w[0, j] = w[0, j] + (h / 6.0) * (w[1, j] + 2.0 * w[2, j] + 2.0 * w[3, j] + w[4, j])
    ned_rate(w, 0, nu, 1)
    for j in range(5):
        out[j] = w[0, j]
        out[5 + j] = w[1, j]


@njit(**LEAF)
def mean(x, nu, trans, dt, out, w):
    """The mean transition of ``kalman.mean_transition``: Variant B (kinematic) or Variant A (x <- A x)."""
    if trans == T_KIN:
        one = trans - trans + 1  # a runtime 1: a literal argument compiles kinematic_mean once per value
        kinematic_mean(x, nu, dt, one, out, w)
    else:
        for j in range(5):
            out[j] = x[j] + dt * x[5 + j]
            out[5 + j] = x[5 + j]


# ---------------------------------------------------------------- Kalman filter (kernels/kalman.py)

@njit(**LEAF)
def predict_cov(P, dt, Q, M1):
    """P <- A P A^T + Q (``kalman.predict_covariance``) with A = [[I, dt I], [0, I]], in place; M1 scratch. The
    blocks in loops of their own, without a branch inside (the same operations in the same order)."""
    for i in range(5):
        for j in range(10):
            M1[i, j] = P[i, j] + dt * P[i + 5, j]
    for i in range(5, 10):
        for j in range(10):
            M1[i, j] = P[i, j]
    for i in range(10):
        for j in range(5):
            P[i, j] = (M1[i, j] + dt * M1[i, j + 5]) + Q[i, j]
        for j in range(5, 10):
            P[i, j] = M1[i, j] + Q[i, j]


@njit(**LEAF)
def matmul(A, B, out):
    n, m, p = A.shape[0], A.shape[1], B.shape[1]
    for i in range(n):
        for j in range(p):
            s = 0.0
            for k in range(m):
                s += A[i, k] * B[k, j]
            out[i, j] = s


@njit(**LEAF)
def matmul_t(A, B, out):
    """A @ B^T."""
    n, m, p = A.shape[0], A.shape[1], B.shape[0]
    for i in range(n):
        for j in range(p):
            s = 0.0
            for k in range(m):
                s += A[i, k] * B[j, k]
            out[i, j] = s


@njit(**LEAF)
def solve_into(Amat, rhs, n):
    """Solve Amat X = rhs in place (LU with partial pivoting; ``rhs`` becomes X). Amat is destroyed."""
    m = rhs.shape[1]
    for c in range(n):
        p = c
        big = abs(Amat[c, c])
        for r in range(c + 1, n):
            if abs(Amat[r, c]) > big:
                big = abs(Amat[r, c])
                p = r
        if p != c:
            for j in range(n):
                Amat[c, j], Amat[p, j] = Amat[p, j], Amat[c, j]
            for j in range(m):
                rhs[c, j], rhs[p, j] = rhs[p, j], rhs[c, j]
        piv = Amat[c, c]
        for r in range(c + 1, n):
            f = Amat[r, c] / piv
            if f != 0.0:
                for j in range(c + 1, n):
                    Amat[r, j] -= f * Amat[c, j]
                for j in range(m):
                    rhs[r, j] -= f * rhs[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(m):
            s = rhs[c, j]
            for k in range(c + 1, n):
                s -= Amat[c, k] * rhs[k, j]
            rhs[c, j] = s / Amat[c, c]


@njit(**LEAF)
def kf_update(x, P, z, R, w):
    """The Joseph-form update of ``kalman.update`` with H = I10, in place (angles of y wrapped).
    ``w (6, 10, 10)`` scratch."""
    S, X, K, IKH, T1, T2 = w[0], w[1], w[2], w[3], w[4], w[5]
    y = T2[0]
    for i in range(10):
        y[i] = z[i] - x[i]
    y[3] = wrap(y[3])
    y[4] = wrap(y[4])
    for i in range(10):
        for j in range(10):
            S[i, j] = P[j, i] + R[j, i]  # S^T, S = P H^T H + R = P + R
            X[i, j] = P[j, i]  # (P H^T)^T
    solve_into(S, X, 10)  # X = K^T
    for i in range(10):
        for j in range(10):
            K[i, j] = X[j, i]
    for i in range(10):
        s = 0.0
        for j in range(10):
            s += K[i, j] * y[j]
        x[i] = x[i] + s
    for i in range(10):
        for j in range(10):
            IKH[i, j] = (1.0 if i == j else 0.0) - K[i, j]
    matmul(IKH, P, T1)
    matmul_t(T1, IKH, S)  # I_KH P I_KH^T
    matmul(K, R, T1)
    matmul_t(T1, K, X)  # K R K^T
    for i in range(10):
        for j in range(10):
            P[i, j] = S[i, j] + X[i, j]


@njit(**LEAF)
def log_likelihood(x, P, z, R, w):
    """``imm.log_likelihood``: log N(wrap(z - x); 0, P + R) via the Cholesky factor. ``w (2, 10, 10)``."""
    L, y = w[0], w[1][0]
    v = w[1][1]
    for i in range(10):
        y[i] = z[i] - x[i]
    y[3] = wrap(y[3])
    y[4] = wrap(y[4])
    for i in range(10):
        for j in range(i + 1):
            s = P[i, j] + R[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = math.sqrt(s) if i == j else s / L[j, j]
    for i in range(10):  # L v = y
        s = y[i]
        for k in range(i):
            s -= L[i, k] * v[k]
        v[i] = s / L[i, i]
    quad = 0.0
    logd = 0.0
    for i in range(10):
        quad += v[i] * v[i]
        logd += math.log(L[i, i])
    return -0.5 * (quad + 2.0 * logd + 10 * LOG_2PI)


# ---------------------------------------------------------------- formation, current, controller

@njit(**LEAF)
def follower_desired(X, off, acc, d_eta, d_dot, d_ddot):
    """``formation.follower_desired`` for one follower: leader state ``X (10,)``, offset ``(3,)``, the leader's
    acceleration ``acc (5,)`` -> desired (eta, eta_dot, eta_ddot), ``(5,)`` each. A stopped leader (every rate
    exactly zero) gets no acceleration."""
    moving = X[5] != 0.0 or X[6] != 0.0 or X[7] != 0.0 or X[8] != 0.0 or X[9] != 0.0
    psi, r = X[4], X[9]
    U = math.hypot(X[5], X[6])
    c, s = math.cos(psi), math.sin(psi)
    rho_x, rho_y, dz = off[0], off[1], off[2]
    px = c * rho_x - s * rho_y
    py = s * rho_x + c * rho_y
    a, bb = r * rho_x, U - r * rho_y
    r_dot = acc[4] if moving else 0.0
    den = a * a + bb * bb
    d_eta[0] = X[0] + px
    d_eta[1] = X[1] + py
    d_eta[2] = X[2] + (dz + 0.0)
    d_eta[3] = X[3] + 0.0
    d_eta[4] = X[4] + math.atan2(a, bb)
    d_dot[0] = X[5] + -r * py
    d_dot[1] = X[6] + r * px
    d_dot[2] = X[7] + 0.0
    d_dot[3] = X[8] + 0.0
    d_dot[4] = X[9] + r_dot * U * rho_x / (den if den > 0.0 else 1.0)
    a0 = acc[0] if moving else 0.0
    a1 = acc[1] if moving else 0.0
    d_ddot[0] = a0 + (-r * r * px - r_dot * py)
    d_ddot[1] = a1 + (-r * r * py + r_dot * px)
    for j in range(2, 5):
        d_ddot[j] = (acc[j] if moving else 0.0) + 0.0


@njit(**LEAF)
def desired_of(X, xi, offsets, f, acc, D, di):
    """:func:`follower_desired` of follower f from the estimate ``X[xi]`` into ``D[:, di]`` (the views taken here,
    without reference counts)."""
    follower_desired(X[xi], offsets[f], acc, D[0, di], D[1, di], D[2, di])


@njit(**LEAF)
def current_vec(K, base, tab, cr, t):
    """``current.current_ned`` and ``current.current_rate`` of one row at time t: (V_c^n, dV_c^n/dt), six scalars.
    The paper's V (1 + eps sin(omega t)) [...] (MATH Eq. 3, ``base`` = V [...]), or row ``cr`` of a Gauss-Markov
    current's table ``tab (R, T + 1, 3)``, linear between its steps."""
    if K.cur_table:
        s = t / K.cur_dt
        k = min(max(int(math.floor(s)), 0), tab.shape[1] - 2)  # noqa: RUF046 (numba types floor as float)
        w = s - k
        d0 = tab[cr, k + 1, 0] - tab[cr, k, 0]
        d1 = tab[cr, k + 1, 1] - tab[cr, k, 1]
        d2 = tab[cr, k + 1, 2] - tab[cr, k, 2]
        return (tab[cr, k, 0] + w * d0, tab[cr, k, 1] + w * d1, tab[cr, k, 2] + w * d2, d0 / K.cur_dt,
                d1 / K.cur_dt, d2 / K.cur_dt)
    fac = 1.0 + K.cur_var * math.sin(K.cur_freq * t)
    rate = K.cur_var * K.cur_freq * math.cos(K.cur_freq * t)
    return fac * base[0], fac * base[1], fac * base[2], rate * base[0], rate * base[1], rate * base[2]


@njit(**LEAF)
def profile_at(prof, z):
    """``current.profile_factor`` at depth z: (f(z), df/dz) of the profile ``prof (2, P)`` (depths, factors)."""
    n = prof.shape[1]
    if n == 1 or z <= prof[0, 0]:
        return prof[1, 0], 0.0
    if z >= prof[0, n - 1]:
        return prof[1, n - 1], 0.0
    j = 0
    while prof[0, j + 1] <= z:
        j += 1
    slope = (prof[1, j + 1] - prof[1, j]) / (prof[0, j + 1] - prof[0, j])
    return prof[1, j] + slope * (z - prof[0, j]), slope


@njit(**LEAF)
def current_disturbance(vx, vy, vz, gains, th, ps, out):
    """``current.disturbance`` for one vehicle in the current V_c^n = (vx, vy, vz): d = [J1 K_c J1^T V_c^n; 0; 0]."""
    ct, st, cp, sp = math.cos(th), math.sin(th), math.cos(ps), math.sin(ps)
    a = cp * vx + sp * vy
    vb = cp * vy - sp * vx
    ub = ct * a - st * vz
    wb = st * a + ct * vz
    ub, vb, wb = gains[0] * ub, gains[1] * vb, gains[2] * wb
    a = ct * ub + st * wb
    out[0] = cp * a - sp * vb
    out[1] = sp * a + cp * vb
    out[2] = ct * wb - st * ub
    out[3] = 0.0
    out[4] = 0.0


@njit(**LEAF)
def disturbance_of(vx, vy, vz, pv, th, ps, dk, i):
    """:func:`current_disturbance` into ``dk[i]`` with the gains of ``pv`` (views taken here, without reference
    counts)."""
    current_disturbance(vx, vy, vz, pv[CUR_GAINS], th, ps, dk[i])


@njit(**LEAF)
def control(C, W, eta, ed, des, dk, has_dk, u, i):
    """``controller.control_step`` for vehicle i: u_lin into ``u[i]``, ``W[i] (5, m)`` updated in place;
    ``des (3, N, 5)`` = (eta_d, eta_dot_d, eta_ddot_d). Indexes rows, no views (the hot loop)."""
    kc = C.k + C.c1
    m = C.centres.shape[0]
    two_b2 = 2.0 * C.width ** 2
    for j in range(5):
        e1 = eta[i, j] - des[0, i, j]
        if j >= 3:
            e1 = wrap(e1)
        e1d = ed[i, j] - des[1, i, j]
        s = kc * e1 + e1d
        z = s / C.phi
        if C.sw == SW_SAT:
            sw = min(max(z, -1.0), 1.0)
        elif C.sw == SW_TANH:
            sw = math.tanh(z)
        else:
            sw = np.sign(z)
        if C.rbf:
            delta = 0.0
            for c in range(m):
                ci = C.centres[c]
                d2 = (e1 - ci) ** 2 + (e1d - ci) ** 2
                hx = math.exp(-d2 / two_b2)
                delta += W[i, j, c] * hx
                W[i, j, c] = W[i, j, c] + C.dt * C.gamma * (hx * s - C.sigma * W[i, j, c])
            v = des[2, i, j] - kc * e1d - delta - C.h * (s + C.beta * sw)
        else:
            v = des[2, i, j] - kc * e1d - C.h * (s + C.beta * sw)
        u[i, j] = v - dk[i, j] if has_dk else v


# ---------------------------------------------------------------- plants (kernels/plant.py, kernels/hydro.py)
# Plant parameters: ``K`` the scalars (namedtuple ``PlantK``); ``pv (8, 5)`` the per-DOF vectors (rows SIN, COS,
# NOM_MASS, NOM_LIN, NOM_QUAD, TAU_MAX, RATE_MAX, CUR_GAINS); per row the uncertainty phase and the mean current
# (3,), or the row ``cr`` of a Gauss-Markov current's table ``tab (R, T + 1, 3)``; the depth profile ``prof (2, P)``
# (depths, factors; ``K.has_profile``); per vehicle the true model ``tv (3, 5)`` (mass, linear, quadratic damping)
# and ``ts (2,)`` (restoring, net weight).
SIN, COS, NOM_MASS, NOM_LIN, NOM_QUAD, TAU_MAX, RATE_MAX, CUR_GAINS = range(8)
FADE = 3.0  # ``hydro.FADE``: exp(-FADE U) fades the linear damping of surge, sway and yaw


@njit(**LEAF)
def cross_flow(Y_vv, N_rr, v, r):
    """``hydro.cross_flow``: the strip-theory cross-flow drag (Y, N) of one vehicle, in closed form."""
    if not Y_vv > 0:
        return 0.0, 0.0
    ell = (4.0 * N_rr / Y_vv) ** (1.0 / 3.0)
    k = Y_vv / (2.0 * ell)
    l3 = ell * ell * ell
    if abs(v) >= abs(r) * ell:
        sgn = 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)
        return k * (sgn * (2.0 * ell * v * v + 2.0 * l3 * r * r / 3.0)), k * (4.0 * abs(v) * r * l3 / 3.0)
    sp, sm = abs(v + r * ell), abs(v - r * ell)
    g = (sp * sp * sp - sm * sm * sm) / 3.0
    f = (sp * sp * sp * (v + r * ell) - sm * sm * sm * (v - r * ell)) / 4.0
    return k * (g / r), k * ((f - v * g) / (r * r))


@njit(**LEAF)
def lift_drag(drag, lift, u, v, w):
    """``hydro.lift_drag``: the hull's drag and lift (X, Z) of one vehicle."""
    U2 = u * u + v * v + w * w
    uh = math.sqrt(u * u + w * w)
    ca, sa = (u / uh, w / uh) if uh > 0 else (1.0, w / 1.0)
    alpha = math.atan2(w * (-1.0 if u < 0 else 1.0), abs(u))
    f_d, f_l = drag * U2, lift * U2 * alpha
    return ca * f_d - sa * f_l, sa * f_d + ca * f_l


@njit(**LEAF)
def hydro_forces(m11, m22, m33, lin, quad, rest, nw, munk, st, ct, tt, nu, out):
    """``hydro.hydro_forces``: C(nu) nu + D(nu) nu + g(eta) for one vehicle (p = -r tan theta in C)."""
    u, v, w, q, r = nu[0], nu[1], nu[2], nu[3], nu[4]
    p = -r * tt
    pitch = (m11 - m33) * u * w if munk else 0.0
    yaw = (m22 - m11) * u * v if munk else 0.0
    fade = math.exp(-FADE * math.sqrt(u * u + v * v + w * w))
    x_ld, z_ld = lift_drag(quad[0], quad[2], u, v, w)
    y_cf, n_cf = cross_flow(quad[1], quad[4], v, r)
    out[0] = (m33 * w * q - m22 * v * r) + (lin[0] * fade * u + x_ld) + nw * st
    out[1] = (m11 * u * r - m33 * w * p) + (lin[1] * fade * v + y_cf) + 0.0
    out[2] = (m22 * v * p - m11 * u * q) + (lin[2] * w + z_ld) + -nw * ct
    out[3] = pitch + (lin[3] + quad[3] * abs(q)) * q + rest * st
    out[4] = yaw + (lin[4] * fade * r + n_cf) + 0.0


@njit(**LEAF)
def jdot_nu(ct, st, cp, sp, tt, nu, out):
    """``hydro.jdot_nu``: [J1 (omega x nu_1); 0; tan(theta) q r / cos(theta)], omega = (-r tan theta, q, r)."""
    q, r = nu[3], nu[4]
    o0, o1, o2 = -r * tt, q, r
    c0 = o1 * nu[2] - o2 * nu[1]
    c1 = o2 * nu[0] - o0 * nu[2]
    c2 = o0 * nu[1] - o1 * nu[0]
    a = ct * c0 + st * c2
    out[0] = cp * a - sp * c1
    out[1] = sp * a + cp * c1
    out[2] = ct * c2 - st * c0
    out[3] = 0.0
    out[4] = tt * q * r / ct


@njit(**LEAF)
def to_body(ct, st, cp, sp, ed, out):
    """``hydro.to_body``: nu = J^-1(eta) eta_dot."""
    a, b = cp * ed[0] + sp * ed[1], cp * ed[1] - sp * ed[0]
    out[0] = ct * a - st * ed[2]
    out[1] = b
    out[2] = st * a + ct * ed[2]
    out[3] = ed[3]
    out[4] = ed[4] * ct


@njit(**LEAF)
def to_ned_add(ct, st, cp, sp, nu, out):
    """out += J(eta) nu (``hydro.to_ned``)."""
    a = ct * nu[0] + st * nu[2]
    out[0] = out[0] + (cp * a - sp * nu[1])
    out[1] = out[1] + (sp * a + cp * nu[1])
    out[2] = out[2] + (ct * nu[2] - st * nu[0])
    out[3] = out[3] + nu[3]
    out[4] = out[4] + nu[4] / ct


@njit(**LEAF)
def thrust(K, pv, eta, ed, u, prev, dt, out, w):
    """``hydro.thrust``: the linearising law on the nominal model (``hydro.linearising_tau``:
    M J^-1 [u_lin - Jdot nu] + C nu + D nu + g), then the rate limit against ``prev`` and the amplitude limit;
    returns whether any DOF was limited."""
    th, ps = eta[3], eta[4]
    ct, st, cp, sp = math.cos(th), math.sin(th), math.cos(ps), math.sin(ps)
    tt = math.tan(th)
    nu, jd, tmp, body, f = w[0], w[1], w[2], w[3], w[4]
    to_body(ct, st, cp, sp, ed, nu)
    jdot_nu(ct, st, cp, sp, tt, nu, jd)
    for j in range(5):
        tmp[j] = u[j] - jd[j]
    to_body(ct, st, cp, sp, tmp, body)
    mass = pv[NOM_MASS]
    hydro_forces(mass[0], mass[1], mass[2], pv[NOM_LIN], pv[NOM_QUAD], K.nom_rest, K.nom_nw, K.munk, st, ct, tt,
                 nu, f)
    sat = False
    for j in range(5):
        cmd = mass[j] * body[j] + f[j]
        v = cmd
        if K.has_rate:
            step = pv[RATE_MAX, j] * dt
            v = min(max(v, prev[j] - step), prev[j] + step)
        if K.has_tau_max:
            v = min(max(v, -pv[TAU_MAX, j]), pv[TAU_MAX, j])
        out[j] = v
        if v != cmd:
            sat = True
    return sat


@njit(**LEAF)
def hydro_accel(K, pv, phase, base, tab, cr, prof, tv, ts, eta, ed, tau, t, out, w):
    """``hydro.acceleration`` on the TRUE model (plus the lumped Delta of MATH S2 when configured); the current's
    rate with a profile is f dV/dt + f'(z) z_dot V (``hydro._current_body``)."""
    th, ps = eta[3], eta[4]
    ct, st, cp, sp = math.cos(th), math.sin(th), math.cos(ps), math.sin(ps)
    tt = math.tan(th)
    nu, nur, f, nud = w[0], w[1], w[2], w[3]
    to_body(ct, st, cp, sp, ed, nu)
    for j in range(5):
        nur[j] = nu[j]
    dc0 = dc1 = dc2 = 0.0
    if K.has_current:
        vx, vy, vz, rx, ry, rz = current_vec(K, base, tab, cr, t)
        if K.has_profile:
            g, dg = profile_at(prof, eta[2])
            gz = dg * ed[2]
            rx, ry, rz = g * rx + gz * vx, g * ry + gz * vy, g * rz + gz * vz
            vx, vy, vz = g * vx, g * vy, g * vz
        a, bb = cp * vx + sp * vy, cp * vy - sp * vx
        c0, c1, c2 = ct * a - st * vz, bb, st * a + ct * vz
        a, bb = cp * rx + sp * ry, cp * ry - sp * rx
        e0, e1, e2 = ct * a - st * rz, bb, st * a + ct * rz
        o0, o1, o2 = -nu[4] * tt, nu[3], nu[4]
        w0 = o1 * c2 - o2 * c1
        w1 = o2 * c0 - o0 * c2
        w2 = o0 * c1 - o1 * c0
        dc0, dc1, dc2 = e0 - w0, e1 - w1, e2 - w2
        nur[0] -= c0
        nur[1] -= c1
        nur[2] -= c2
    mass = tv[0]
    hydro_forces(mass[0], mass[1], mass[2], tv[1], tv[2], ts[0], ts[1], K.munk, st, ct, tt, nur, f)
    for j in range(5):
        nud[j] = (tau[j] - f[j]) / mass[j]
    if K.has_current:
        nud[0] += dc0
        nud[1] += dc1
        nud[2] += dc2
    jdot_nu(ct, st, cp, sp, tt, nu, out)
    to_ned_add(ct, st, cp, sp, nud, out)
    if K.lumped:
        arg = K.frequency * t + phase
        sa, ca = math.sin(arg), math.cos(arg)
        for j in range(5):
            out[j] = out[j] + ((sa * pv[SIN, j] + ca * pv[COS, j]) - K.damping * ed[j])


@njit(**LEAF)
def stage_accel(K, pv, phase, base, tab, cr, prof, tv, ts, eta, ed, u, tau, t, dt, out, w, tau_i):
    """One RK4 stage's acceleration of a vehicle in mode NL, with tau held or the law re-evaluated."""
    if K.hold_tau:
        hydro_accel(K, pv, phase, base, tab, cr, prof, tv, ts, eta, ed, tau, t, out, w)
        return False
    sat = thrust(K, pv, eta, ed, u, tau, dt, tau_i, w)
    hydro_accel(K, pv, phase, base, tab, cr, prof, tv, ts, eta, ed, tau_i, t, out, w)
    return sat


@njit(**LEAF)
def fl_terms(K, phase, base, tab, cr, t):
    """The parts of ``plant.acceleration`` (mode FL) that every vehicle of a row shares at time t:
    sin and cos of the slow term's argument (MATH S2) and the current V_c^n(t) (Eq. 3, before any profile)."""
    arg = K.frequency * t + phase
    vx = vy = vz = 0.0
    if K.has_current:
        vx, vy, vz, _, _, _ = current_vec(K, base, tab, cr, t)
    return math.sin(arg), math.cos(arg), vx, vy, vz


@njit(**LEAF)
def stage_terms(K, phase, base, tab, cr, t, ft, g, kk, q, read):
    """:func:`fl_terms` at time t for stage ``q`` of step ``kk`` of group ``g``: computed and stored in the
    leader's table ``ft (G, L, 3 substeps, 5)`` (the leader's pass), or ``read`` from it (the followers' pass; rows
    of a group share phase and current, so these are the same bits)."""
    if read:
        return ft[g, kk, q, 0], ft[g, kk, q, 1], ft[g, kk, q, 2], ft[g, kk, q, 3], ft[g, kk, q, 4]
    sa, ca, cx, cy, cz = fl_terms(K, phase, base, tab, cr, t)
    ft[g, kk, q, 0], ft[g, kk, q, 1], ft[g, kk, q, 2], ft[g, kk, q, 3], ft[g, kk, q, 4] = sa, ca, cx, cy, cz
    return sa, ca, cx, cy, cz


@njit(inline="always", **JIT)
def fl_accel_rows(K, pv, sa, ca, cx, cy, cz, prof, u, i, rk, ie, iv, io):
    """``plant.acceleration`` (mode FL) of vehicle i into ``rk[i, io]`` for the stage state (rk[i, ie],
    rk[i, iv]): u_lin + Delta(v, t) + d(eta, t) in the current (cx, cy, cz) (times the profile's factor at the
    stage's depth), indexing one scratch array (no views in the hot loop)."""
    for j in range(5):
        rk[i, io, j] = u[i, j] + ((sa * pv[SIN, j] + ca * pv[COS, j]) - K.damping * rk[i, iv, j])
    if K.has_current:
        vx, vy, vz = cx, cy, cz
        if K.has_profile:
            g = profile_at(prof, rk[i, ie, 2])[0]
            vx, vy, vz = g * cx, g * cy, g * cz
        th, ps = rk[i, ie, 3], rk[i, ie, 4]
        ct, st, cp, sp = math.cos(th), math.sin(th), math.cos(ps), math.sin(ps)
        a = cp * vx + sp * vy
        vb = cp * vy - sp * vx
        ub = ct * a - st * vz
        wb = st * a + ct * vz
        ub, vb, wb = pv[CUR_GAINS, 0] * ub, pv[CUR_GAINS, 1] * vb, pv[CUR_GAINS, 2] * wb
        a = ct * ub + st * wb
        rk[i, io, 0] = rk[i, io, 0] + (cp * a - sp * vb)
        rk[i, io, 1] = rk[i, io, 1] + (sp * a + cp * vb)
        rk[i, io, 2] = rk[i, io, 2] + (ct * wb - st * ub)


@njit(**LEAF)
def fl_advance(K, pv, phase, base, tab, cr, prof, eta, ed, u, i0, i1, t, dt, rk, ft, g, kk, read):
    """``plant.plant_step`` for vehicles [i0, i1) of a row: RK4 sub-steps of one control period, in place on
    (eta, ed) ``(N, 5)``; each vehicle's arithmetic is its own, so a leader moved alone is the same bits. Stage by
    stage over the vehicles, so the shared terms are computed once per stage, and, through :func:`stage_terms`,
    once per group of rows sharing a leader (the leader's pass tabulates them in ``ft``; the followers' pass
    ``read`` them).
    Rows of ``rk (N, 10, 5)``: 0 k1v, 1 k2x, 2 k2v, 3 k3x, 4 k3v, 5 k4x, 6 k4v, 7 stage eta, 8 eta, 9 eta_dot."""
    n = K.substeps
    h = dt / n
    for i in range(i0, i1):
        for j in range(5):
            rk[i, 8, j] = eta[i, j]
            rk[i, 9, j] = ed[i, j]
    for s in range(n):
        ti = t + s * h
        sa, ca, cx, cy, cz = stage_terms(K, phase, base, tab, cr, ti, ft, g, kk, 3 * s, read)
        for i in range(i0, i1):
            fl_accel_rows(K, pv, sa, ca, cx, cy, cz, prof, u, i, rk, 8, 9, 0)
            for j in range(5):
                rk[i, 1, j] = rk[i, 9, j] + 0.5 * h * rk[i, 0, j]
                rk[i, 7, j] = rk[i, 8, j] + 0.5 * h * rk[i, 9, j]
        sa, ca, cx, cy, cz = stage_terms(K, phase, base, tab, cr, ti + 0.5 * h, ft, g, kk, 3 * s + 1, read)
        for i in range(i0, i1):
            fl_accel_rows(K, pv, sa, ca, cx, cy, cz, prof, u, i, rk, 7, 1, 2)
            for j in range(5):
                rk[i, 3, j] = rk[i, 9, j] + 0.5 * h * rk[i, 2, j]
                rk[i, 7, j] = rk[i, 8, j] + 0.5 * h * rk[i, 1, j]
        for i in range(i0, i1):
            fl_accel_rows(K, pv, sa, ca, cx, cy, cz, prof, u, i, rk, 7, 3, 4)
            for j in range(5):
                rk[i, 5, j] = rk[i, 9, j] + h * rk[i, 4, j]
                rk[i, 7, j] = rk[i, 8, j] + h * rk[i, 3, j]
        sa, ca, cx, cy, cz = stage_terms(K, phase, base, tab, cr, ti + h, ft, g, kk, 3 * s + 2, read)
        for i in range(i0, i1):
            fl_accel_rows(K, pv, sa, ca, cx, cy, cz, prof, u, i, rk, 7, 5, 6)
            for j in range(5):
                e_new = rk[i, 8, j] + (h / 6.0) * (rk[i, 9, j] + 2.0 * rk[i, 1, j] + 2.0 * rk[i, 3, j] + rk[i, 5, j])
                rk[i, 9, j] = rk[i, 9, j] + (h / 6.0) * (rk[i, 0, j] + 2.0 * rk[i, 2, j] + 2.0 * rk[i, 4, j]
                                                         + rk[i, 6, j])
                rk[i, 8, j] = e_new
    for i in range(i0, i1):
        for j in range(5):
            eta[i, j] = rk[i, 8, j]
            ed[i, j] = rk[i, 9, j]


@njit(**LEAF)
def advance(K, pv, phase, base, tab, cr, prof, tv, ts, eta, ed, u, tau, t, dt, w, rk):
    """``hydro.hydro_step`` (mode NL): RK4 sub-steps of one control period, in place on (eta, ed);
    returns whether a re-evaluated stage was limited."""
    n = K.substeps
    h = dt / n
    k1v, k2x, k2v, k3x, k3v, k4x, k4v, st, tau_i = rk[0], rk[1], rk[2], rk[3], rk[4], rk[5], rk[6], rk[7], rk[8]
    sat = False
    for s in range(n):
        ti = t + s * h
        sat |= stage_accel(K, pv, phase, base, tab, cr, prof, tv, ts, eta, ed, u, tau, ti, dt, k1v, w, tau_i)
        for j in range(5):
            k2x[j] = ed[j] + 0.5 * h * k1v[j]
            st[j] = eta[j] + 0.5 * h * ed[j]
        sat |= stage_accel(K, pv, phase, base, tab, cr, prof, tv, ts, st, k2x, u, tau, ti + 0.5 * h, dt, k2v, w, tau_i)
        for j in range(5):
            k3x[j] = ed[j] + 0.5 * h * k2v[j]
            st[j] = eta[j] + 0.5 * h * k2x[j]
        sat |= stage_accel(K, pv, phase, base, tab, cr, prof, tv, ts, st, k3x, u, tau, ti + 0.5 * h, dt, k3v, w, tau_i)
        for j in range(5):
            k4x[j] = ed[j] + h * k3v[j]
            st[j] = eta[j] + h * k3x[j]
        sat |= stage_accel(K, pv, phase, base, tab, cr, prof, tv, ts, st, k4x, u, tau, ti + h, dt, k4v, w, tau_i)
        for j in range(5):
            e_new = eta[j] + (h / 6.0) * (ed[j] + 2.0 * k2x[j] + 2.0 * k3x[j] + k4x[j])
            ed[j] = ed[j] + (h / 6.0) * (k1v[j] + 2.0 * k2v[j] + 2.0 * k3v[j] + k4v[j])
            eta[j] = e_new
    return sat


# ---------------------------------------------------------------- estimators (estimators/*.py)
# Per row, the loop works on row-local copies of the estimator state (``L`` below: x, P, nu, since, count,
# hist, flags, corr, predicted, and the IMM's arrays), written back when the stretch ends.

@njit(**LEAF)
def thrust_of(K, pv, eta, ed, u, tau_s, i, dt, out, w):
    """:func:`thrust` of vehicle i of a row (its views taken here, without reference counts)."""
    return thrust(K, pv, eta[i], ed[i], u[i], tau_s[i], dt, out, w)


@njit(**LEAF)
def advance_of(K, pv, phase, base, tab, cr, prof, tv, ts, eta, ed, u, tau_s, i, t, dt, w, rk):
    """:func:`advance` of vehicle i of a row (its views taken here, without reference counts)."""
    return advance(K, pv, phase, base, tab, cr, prof, tv[i], ts[i], eta[i], ed[i], u[i], tau_s[i], t, dt, w, rk)


@njit(**LEAF)
def push(hist, sample, n):
    for i in range(n - 1):
        for j in range(10):
            hist[i, j] = hist[i + 1, j]
    for j in range(10):
        hist[n - 1, j] = sample[j]


@njit(**LEAF)
def residual_correction(H, slot, corr, since, out):
    """``ResidualFamily._correction`` added to ``out``: c(tau) interpolated between the horizons."""
    j = min(max(since / slot, 1.0), float(H))
    lo = int(math.floor(j))  # noqa: RUF046 (numba types floor as float on some versions)
    hi = min(lo + 1, H)
    wgt = j - lo
    for q in range(10):
        out[q] = out[q] + ((1.0 - wgt) * corr[lo - 1, q] + wgt * corr[hi - 1, q])


@njit(inline="always", **JIT)
def predicted_modes(mu, M, n, cbar):
    """``imm.mixing``'s cbar_j = sum_i mu_i M_ij into ``cbar`` (the chain's prediction of the mode probabilities)."""
    for jj in range(n):
        s = 0.0
        for i in range(n):
            s += mu[i] * M[i, jj]
        cbar[jj] = s


@njit(**LEAF)
def imm_step(EL, K, xm, Pm, num, mu, oldx, x0, P0, since, interact, k, bc, rx, packet, out, w, wm, M1, tmp):
    """``IMM.step`` for one follower (mode arrays ``(n, ...)``); writes X_hat into ``out``; returns since."""
    n = K.n_modes
    old, cbar, loglam = tmp[0], tmp[2], tmp[3]
    if k >= 1:
        since += 1
        for j in range(n):
            for q in range(10):
                oldx[j, q] = xm[j, q]
        if interact:
            predicted_modes(mu, EL.M, n, cbar)
            for jj in range(n):
                for q in range(10):
                    s = 0.0
                    for i in range(n):
                        s += EL.M[i, jj] * mu[i] / cbar[jj] * oldx[i, q]
                    x0[jj, q] = s
            for jj in range(n):
                for p in range(10):
                    for q in range(10):
                        s1 = 0.0
                        s2 = 0.0
                        for i in range(n):
                            om = EL.M[i, jj] * mu[i] / cbar[jj]
                            s1 += om * Pm[i, p, q]
                            s2 += om * (oldx[i, p] - x0[jj, p]) * (oldx[i, q] - x0[jj, q])
                        P0[jj, p, q] = s1 + s2
            for jj in range(n):
                for q in range(10):
                    xm[jj, q] = x0[jj, q]
                    for p in range(10):
                        Pm[jj, p, q] = P0[jj, p, q]
                nu_from_state(xm[jj], num[jj])
        for jj in range(n):
            for q in range(10):
                old[q] = xm[jj, q]
            mean(old, num[jj], EL.mode_trans[jj], K.dt, xm[jj], w)
            predict_cov(Pm[jj], K.dt, EL.Qm[jj], M1)
        if K.coast >= 0 and since > K.coast:  # coasting: a stopped leader at the held pose
            for jj in range(n):
                for q in range(5):
                    xm[jj, q] = oldx[jj, q]
                    xm[jj, 5 + q] = 0.0
    if rx:
        R = EL.R_true[2]
        for jj in range(n):
            loglam[jj] = log_likelihood(xm[jj], Pm[jj], packet, R, wm)
            kf_update(xm[jj], Pm[jj], packet, R, wm)
        predicted_modes(mu, EL.M, n, cbar)
        big = -np.inf
        for jj in range(n):
            cbar[jj] = math.log(cbar[jj]) + loglam[jj]
            big = max(big, cbar[jj])
        tot = 0.0
        for jj in range(n):
            cbar[jj] = math.exp(cbar[jj] - big)
            tot += cbar[jj]
        for jj in range(n):
            mu[jj] = cbar[jj] / tot
        since = 0
    elif bc:  # a cycle without a measurement: mu := cbar = M^T mu
        predicted_modes(mu, EL.M, n, cbar)
        for jj in range(n):
            mu[jj] = cbar[jj]
    for q in range(10):
        s = 0.0
        for jj in range(n):
            s += mu[jj] * xm[jj, q]
        out[q] = s
    return since


@njit(**LEAF)
def imm_row(EL, K, f, imm_x, imm_P, imm_nu, imm_mu, imm_old, imm_x0, imm_P0, since, interact, k, bc, rx, packet, xhat,
            w, wm, M1, tmp):
    """:func:`imm_step` of follower f on the row's arrays (its views taken here, without reference counts)."""
    since[f] = imm_step(EL, K, imm_x[f], imm_P[f], imm_nu[f], imm_mu[f], imm_old[f], imm_x0[f], imm_P0[f], since[f],
                        interact[f], k, bc, rx, packet, xhat[f], w, wm, M1, tmp)


@njit(inline="always", **JIT)
def kalman_step(EL, K, code, mode, x, P, nu, since, count, hist, flags, corr, predicted, need, z, k, bc, rx, packet,
                out, w, wm, M1, tmp):
    """``KalmanFamily.step`` (code KALMAN) / ``ResidualFamily.step`` (code RESIDUAL) for one follower; writes
    X_hat into ``out``; returns (since, count)."""
    fam = code - KALMAN  # 0: Kalman family, 1: residual family
    if k >= 1:
        since += 1
        old = tmp[0]
        for j in range(10):
            old[j] = x[j]
        mean(old, nu, EL.trans[fam], K.dt, x, w)
        predict_cov(P, K.dt, EL.Q[fam], M1)
        if K.coast >= 0 and since > K.coast:  # coasting: a stopped leader at the held pose
            for j in range(5):
                x[j] = old[j]
                x[5 + j] = 0.0
    if bc:
        if rx:
            kf_update(x, P, packet, EL.R_true[fam], wm)
        if code == KALMAN:
            if mode != M_KF and need:
                if mode == M_GRU_KF:
                    kf_update(x, P, z, EL.R_gru, wm)
                else:
                    for p in range(10):
                        x[p] = z[p]
                        for q in range(10):
                            P[p, q] = EL.R_gru[p, q]
            if mode != M_KF:
                push(hist, packet if rx else x, K.L)
        else:
            fill = tmp[1]
            if count > 0:
                last = hist[K.L - 1]
                nu_from_state(last, tmp[2])
                kinematic_mean(last, tmp[2], K.fill_s, K.fill_steps, fill, w)
            else:
                for q in range(10):
                    fill[q] = x[q]
            push(hist, packet if rx else fill, K.L)
            for i in range(K.L - 1):
                flags[i] = flags[i + 1]
            flags[K.L - 1] = rx
        count = min(count + 1, K.L)
        if rx:
            since = 0
        nu_from_state(x, nu)
    for q in range(10):
        out[q] = x[q]
    if code == RESIDUAL and predicted:
        coasting = K.coast >= 0 and since > K.coast
        residual_correction(K.H, K.slot, corr, min(since, K.coast) if coasting else since, out)
        if coasting:  # the correction's pose as it was when the coast began, its rates dropped
            for q in range(5, 10):
                out[q] = 0.0
    return since, count


@njit(**LEAF)
def follower_step(EL, K, code, mode, f, x, P, nu, since, count, hist, flags, corr, predicted, need, gru_z, k, bc, rx,
                  packet, leader, xhat, w, wm, M1, tmp):
    """One estimator step of follower f (``Estimator.step`` of the row's code; the IMM's is :func:`imm_row`, which
    the kernel calls itself, so that a configuration without it never compiles it), writing X_hat into
    ``xhat[f]``; ``bc``: the step fuses a slot (received: ``rx`` with ``packet``). The row's arrays come whole and
    their views of follower f are taken here, where they cost no reference counts (``LEAF``)."""
    out = xhat[f]
    if code == IDEAL:
        for q in range(10):
            out[q] = leader[q]
    elif code == HOLD:  # mode 1: kalman.hold=stopped (the packet's pose, rates 0)
        if rx:
            for q in range(10):
                x[f, q] = packet[q] if mode == 0 or q < 5 else 0.0
        for q in range(10):
            out[q] = x[f, q]
    else:
        since[f], count[f] = kalman_step(EL, K, code, mode, x[f], P[f], nu[f], since[f], count[f], hist[f], flags[f],
                                         corr[f], predicted[f], need and bc, gru_z[f], k, bc, rx, packet, out, w, wm,
                                         M1, tmp)


@njit(**LEAF)
def chain_save(j, f, x, P, nu, since, imm_x, imm_P, imm_nu, imm_mu, interact, cx, cP, cnu, csince, cix, ciP, cinu,
               cimu, cint):
    """Copy follower f's chain state (what silent steps change: x, P, nu, since, the IMM's modes and its interaction
    flag) into saved copy j (0: after the newest fused stamp, 1: the snapshot at the last broadcast). The slot state
    (histories, counts, corrections) changes only when a slot is fused. ``j`` must not be a literal (a literal
    argument compiles the function once per value)."""
    for q in range(10):
        cx[f, j, q] = x[f, q]
        for p in range(10):
            cP[f, j, q, p] = P[f, q, p]
    for q in range(5):
        cnu[f, j, q] = nu[f, q]
    for i in range(imm_x.shape[1]):
        for q in range(10):
            cix[f, j, i, q] = imm_x[f, i, q]
            for p in range(10):
                ciP[f, j, i, q, p] = imm_P[f, i, q, p]
        for q in range(5):
            cinu[f, j, i, q] = imm_nu[f, i, q]
        cimu[f, j, i] = imm_mu[f, i]
    csince[f, j] = since[f]
    cint[f, j] = interact[f]


@njit(**LEAF)
def chain_load(j, f, x, P, nu, since, imm_x, imm_P, imm_nu, imm_mu, interact, cx, cP, cnu, csince, cix, ciP, cinu,
               cimu, cint):
    """Follower f's chain state back from saved copy j (:func:`chain_save`)."""
    for q in range(10):
        x[f, q] = cx[f, j, q]
        for p in range(10):
            P[f, q, p] = cP[f, j, q, p]
    for q in range(5):
        nu[f, q] = cnu[f, j, q]
    for i in range(imm_x.shape[1]):
        for q in range(10):
            imm_x[f, i, q] = cix[f, j, i, q]
            for p in range(10):
                imm_P[f, i, q, p] = ciP[f, j, i, q, p]
        for q in range(5):
            imm_nu[f, i, q] = cinu[f, j, i, q]
        imm_mu[f, i] = cimu[f, j, i]
    since[f] = csince[f, j]
    interact[f] = cint[f, j]

# ---------------------------------------------------------------- the loop

@njit(**LEAF)
def put(dst, src):
    """``dst[:] = src`` for two 1-D arrays of one size (the callers' ``reshape(-1)`` views, which never copy),
    element by element. numba's array assignment compiles, for each pair of ranks, a shape-mismatch error
    formatted with its string machinery: 8-10 s of the cold compile, for a write-back that cannot mismatch (the
    row copies are taken from the same arrays)."""
    for i in range(dst.shape[0]):
        dst[i] = src[i]


# the accumulator fields in the order of the slot offsets ``offs`` the driver passes (uuvgrukf.analysis.stream.LAYOUT)
ACC_ORDER = ("last_out", "max_after", "sumsq", "jit_max", "jit_sumsq", "prev_e", "d_sumsq", "d_max", "bp_sum",
             "bp_max", "bp_n", "prev_d", "last_rx", "ph_pos_sumsq", "ph_pos_max", "ph_est_sumsq", "ph_est_max", "ph_n",
             "age_sumsq", "age_n", "aoi_sum", "aoi_peak_sum", "aoi_peak_n")


@njit(inline="always", **JIT)
def accumulate(af, ai, offs, band, age_edges, first_after, dt, tol, b, f, k, e, d, rx, stamp, lc, period):
    """``stream.update`` for one follower (same order of operations; ``rx``: a packet stamped at step ``stamp``
    fused at k), on the two accumulator blocks ``af``
    (float64) and ``ai`` (int64) ``(B, F, slots)``; ``offs`` gives each field's first slot (``ACC_ORDER``). Two
    array arguments, not twenty: every array an inlined call takes costs reference counting on each call."""
    o_lo, o_ma, o_ss, o_jm, o_js, o_pe = offs[0], offs[1], offs[2], offs[3], offs[4], offs[5]
    o_ds, o_dm, o_bs, o_bm, o_bn, o_pd, o_rx = offs[6], offs[7], offs[8], offs[9], offs[10], offs[11], offs[12]
    o_pps, o_ppm, o_pes, o_pem, o_pn, o_as, o_an = (offs[13], offs[14], offs[15], offs[16], offs[17], offs[18],
                                                    offs[19])
    o_aoi, o_aps, o_apn = offs[20], offs[21], offs[22]
    for q in range(10):
        if abs(e[q]) > band[b, q]:
            ai[b, f, o_lo + q] = k
    prev_rx = ai[b, f, o_rx]
    if rx:
        ai[b, f, o_rx] = stamp
    if k >= first_after:
        for q in range(10):
            ae = abs(e[q])
            af[b, f, o_ma + q] = max(af[b, f, o_ma + q], ae)
            af[b, f, o_ss + q] += e[q] * e[q]
            if k >= 1 and k - 1 >= first_after:
                dd = e[q] - af[b, f, o_pe + q]
                af[b, f, o_jm + q] = max(af[b, f, o_jm + q], abs(dd))
                af[b, f, o_js + q] += dd * dd
        af[b, f, o_ds] += d * d
        af[b, f, o_dm] = max(af[b, f, o_dm], d)
        pos = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        pos_abs = max(max(abs(e[0]), abs(e[1])), abs(e[2]))
        # ``estimate.is_manoeuvring``: a recent command change, or one newer than the last received packet
        p = 1 if lc >= 0 and lc > min(k - period, ai[b, f, o_rx]) else 0
        af[b, f, o_pps + p] += pos * pos
        af[b, f, o_pes + p] += d * d
        af[b, f, o_ppm + p] = max(af[b, f, o_ppm + p], pos_abs)
        af[b, f, o_pem + p] = max(af[b, f, o_pem + p], d)
        ai[b, f, o_pn + p] += 1
        age0 = k * dt - ai[b, f, o_rx] * dt
        af[b, f, o_aoi] += age0
        if k >= 1 and rx:  # the age just before the update: a peak of the AoI sawtooth
            af[b, f, o_aps] += k * dt - prev_rx * dt
            ai[b, f, o_apn] += 1
        age = age0 + tol
        nb = -1
        for i in range(age_edges.shape[0]):
            if age_edges[i] <= age:
                nb += 1
        af[b, f, o_as + nb] += d * d
        ai[b, f, o_an + nb] += 1
    if k >= 1 and k - 1 >= first_after and rx:
        af[b, f, o_bs] += af[b, f, o_pd]
        af[b, f, o_bm] = max(af[b, f, o_bm], af[b, f, o_pd])
        ai[b, f, o_bn] += 1
    for q in range(10):
        af[b, f, o_pe + q] = e[q]
    af[b, f, o_pd] = d


# which vehicles a pass of the kernel moves: the leader of each group of rows that share it, then every row's
# followers (reading its group's leader from the pass before)
LEADER, FOLLOWERS = 1, 2


def kernel(fl: bool, imm: bool):
    """The compiled loop for one configuration: ``fl`` the plant's mode FL (else mode NL, ``plant=hydro``),
    ``imm`` whether some row runs the IMM. Each is a separate compiled function, so a run compiles only the plant
    and estimators it uses; numba's cache keys a closure on its cell values, so each is cached on its own."""
    key = (bool(fl), bool(imm))
    if key not in _KERNELS:
        _KERNELS[key] = _make_kernel(*key)
    return _KERNELS[key]


_KERNELS: dict = {}


def _make_kernel(FL, HAS_IMM):  # compile-time constants of the closure: numba prunes their branches
    def run(part, k0, k1, lk0, rows, b0, b1, S, C, PK, PA, E, K, X, IN, A, R, LD):
        """Steps [k0, k1) of rows ``rows[b0:b1]``; the leader tables of ``LD`` start at step ``lk0``. ``part``
        LEADER: the leader of each group of rows that share one (``LD.group``; ``rows`` one row per group), from the
        group's carried state into the tables (k0 = lk0); FOLLOWERS: every row that has not failed
        (``X.bad[b, 0] < 0``), its leader read from the tables, on row-local copies of its state, written back at
        the end. Releases the GIL: the driver runs one block of rows per thread."""
        lead = part == LEADER
        N, F, dt = S.N, S.F, S.dt
        Fm = max(F, 1)
        i_lo = 0 if lead else 1  # the vehicles this pass moves: [i_lo, i_hi)
        i_hi = 1 if lead else N
        # a runtime 0, 1 and False: a literal argument would compile a callee once per value
        ZERO = k0 - k0
        ONE = ZERO + 1
        off = ZERO > 0
        comp = K.compensate
        has_noise = IN.noise.shape[0] > 0
        nf = IN.noise.shape[2] if has_noise else 1
        has_dk = C.compensate and PK.has_current
        # scratch
        leader = np.empty(10)
        lead2 = leader.reshape(1, 10)  # the same memory, as a row of estimates (desired_of)
        packet = np.empty(10)
        xhat = np.empty((Fm, 10))
        des = np.empty((3, N, 5))  # eta_d, eta_dot_d, eta_ddot_d used for control
        tru = np.empty((3, Fm, 5))  # followers' desired from the true leader
        acc5 = np.empty(5)
        u = np.empty((N, 5))
        dk = np.zeros((N, 5))
        e = np.empty(10)
        w = np.empty((6, 5))
        wm = np.empty((6, 10, 10))
        M1 = np.empty((10, 10))
        tmp = np.empty((4, 10))
        hw = np.empty((5, 5))
        rk = np.empty((9, 5))
        rk3 = np.empty((N, 10, 5))
        tau = np.empty(5)
        fused = np.zeros(Fm, np.bool_)
        fused_at = np.zeros(Fm, np.int64)
        # arrays read or written in the loop, taken out of their tuples once
        plan_eta, plan_dot, plan_ddot, s_change, band, age_edges = (S.plan_eta, S.plan_dot, S.plan_ddot,
                                                                   S.last_change, S.band, S.age_edges)
        received, noise, broadcast, bindex = IN.received, IN.noise, IN.broadcast, IN.bindex
        arrival, sent, bstep = IN.arrival, IN.sent, IN.bstep
        r_eta, r_eta_dot, r_eta_d, r_eta_dot_d, r_u, r_tau, r_sat, r_hat, r_extra = (
            R.eta, R.eta_dot, R.eta_d, R.eta_dot_d, R.u_lin, R.tau, R.saturated, R.hat, R.extra)
        af, ai, offs = A.af, A.ai, A.offs
        min_sep, sat_n, min_z = A.min_sep, A.sat_n, A.min_z
        l_eta, l_ed, l_u, l_tau, l_sat, l_ft = LD.eta, LD.ed, LD.u, LD.tau, LD.sat, LD.ft
        read = not lead  # the time-only plant terms: the leader's pass tabulates them, the followers' pass reads them
        # row-local copies of the small shared parameter arrays: views of shared arrays inside the loop would
        # touch their reference counts from every thread at once
        pv = PA.pv.copy()
        offsets = S.offsets.copy()
        EL = Est(E.code, E.mode, E.trans.copy(), E.Q.copy(), E.R_true.copy(), E.R_gru.copy(), E.mode_trans.copy(),
                 E.Qm.copy(), E.M.copy())
        prof = PA.prof.copy()
        tab = PA.cur_tab  # the current's table (shared, read only)
        for bi in range(b0, b1):
            b = rows[bi]
            if not lead and X.bad[b, 0] >= 0:
                continue
            g = LD.group[b]
            # row-local state
            eta, ed, W, tau_s = X.eta[b].copy(), X.eta_dot[b].copy(), X.W[b].copy(), X.tau[b].copy()
            if lead:  # the leader's state is its group's, carried from stretch to stretch
                for j in range(5):
                    eta[0, j], ed[0, j], tau_s[0, j] = LD.eta0[g, j], LD.ed0[g, j], LD.tau_s[g, j]
                    for c in range(W.shape[2]):
                        W[0, j, c] = LD.W[g, j, c]
            x, P, nu = X.x[b].copy(), X.P[b].copy(), X.nu[b].copy()
            since, count = X.since[b].copy(), X.count[b].copy()
            hist, flags, corr, predicted = X.hist[b].copy(), X.flags[b].copy(), X.corr[b].copy(), X.predicted[b].copy()
            imm_x, imm_P, imm_nu, imm_mu = X.imm_x[b].copy(), X.imm_P[b].copy(), X.imm_nu[b].copy(), X.imm_mu[b].copy()
            imm_old, imm_x0, imm_P0 = np.empty_like(imm_x), np.empty_like(imm_x), np.empty_like(imm_P)
            interact = X.interact[b].copy()
            # delivery (uuvgrukf.sim.delivery): the last slot fused, the saved chain states, the snapshot's validity
            done, stamp_k, c_ok = X.done[b].copy(), X.stamp_k[b].copy(), X.c_ok[b].copy()
            cx, cP, cnu, csince = X.cx[b].copy(), X.cP[b].copy(), X.cnu[b].copy(), X.csince[b].copy()
            cix, ciP, cinu, cimu, cint = (X.cix[b].copy(), X.ciP[b].copy(), X.cinu[b].copy(), X.cimu[b].copy(),
                                          X.cint[b].copy())
            c_slot = X.c_slot[b]
            gru_z, gru_need = IN.gru_z[b].copy(), IN.gru_need[b].copy()
            phase_b, base, tv, ts = PA.phase[b], PA.cur_base[b].copy(), PA.tv[b].copy(), PA.ts[b].copy()
            cr = PA.cur_rows[b]
            code, mode = E.code[b], E.mode[b]
            pr = S.plan_rows[b]
            r = R.save_idx[b] if not lead else -1
            bad_k, bad_what = -1, -1
            kinematic = S.kinematic[pr]  # a kinematic replay: the leader is its plan
            for k in range(k0, k1):
                t = k * dt
                kk = k - lk0  # the leader tables start at step lk0
                if lead:
                    if kinematic:
                        for j in range(5):
                            eta[0, j] = plan_eta[pr, k, j]
                            ed[0, j] = plan_dot[pr, k, j]
                    for j in range(5):
                        l_eta[g, kk, j] = eta[0, j]
                        l_ed[g, kk, j] = ed[0, j]
                else:
                    for j in range(5):
                        eta[0, j] = l_eta[g, kk, j]
                        ed[0, j] = l_ed[g, kk, j]
                    for j in range(5):
                        leader[j] = eta[0, j]
                        leader[5 + j] = ed[0, j]
                    bc = broadcast[k]
                    m = bindex[k]
                    if bc:
                        for q in range(10):
                            sent[b, m, q] = leader[q]
                        c_slot = m
                    for f in range(F):
                        if bc and comp and code >= KALMAN:  # the snapshot: the chain state before the broadcast step
                            chain_save(ONE, f, x, P, nu, since, imm_x, imm_P, imm_nu, imm_mu, interact, cx, cP, cnu,
                                       csince, cix, ciP, cinu, cimu, cint)
                            c_ok[f] = True
                        ev = -1  # the newest slot not yet fused that arrives now (sim.delivery.events)
                        for mm in range(done[f] + 1, m + 1):
                            if arrival[b, mm, f] == k:
                                ev = mm
                        fused[f] = False
                        if ev < 0:  # the hot path, every step: a silent step (no array views here: each would cost
                            # its reference counts, atomically, every step)
                            if code == IDEAL:
                                for q in range(10):
                                    xhat[f, q] = leader[q]
                            elif code == HOLD:
                                for q in range(10):
                                    xhat[f, q] = x[f, q]
                            elif HAS_IMM and code == IMM:
                                imm_row(EL, K, f, imm_x, imm_P, imm_nu, imm_mu, imm_old, imm_x0, imm_P0, since,
                                        interact, k, off, off, packet, xhat, w, wm, M1, tmp)
                                interact[f] = False
                            else:
                                follower_step(EL, K, code, mode, f, x, P, nu, since, count, hist, flags, corr,
                                              predicted, off, gru_z, k, off, off, packet, leader, xhat, w, wm, M1, tmp)
                            continue
                        km = bstep[ev]
                        rx = received[b, km, f]
                        for q in range(10):
                            packet[q] = (sent[b, ev, q] + noise[b, ev, f if nf > 1 else 0, q] if has_noise
                                         else sent[b, ev, q])
                        # steps [j0, k]: the slot fused at step jf, silent steps around it. Hold, ideal, or the
                        # naive fusion: the packet as measured now (j0 = jf = k). Else at its stamp: from the state
                        # before step km (the broadcast step's snapshot), or after the newest fused stamp
                        naive = code < KALMAN or not comp
                        j0 = jf = k
                        if not naive:
                            jf = km
                            if c_ok[f] and c_slot == ev:
                                chain_load(ONE, f, x, P, nu, since, imm_x, imm_P, imm_nu, imm_mu, interact, cx, cP,
                                           cnu, csince, cix, ciP, cinu, cimu, cint)
                                j0 = km
                            else:
                                chain_load(ZERO, f, x, P, nu, since, imm_x, imm_P, imm_nu, imm_mu, interact, cx, cP,
                                           cnu, csince, cix, ciP, cinu, cimu, cint)
                                j0 = stamp_k[f] + 1
                        for j in range(j0, k + 1):
                            fuse = j == jf
                            rj = rx and fuse
                            if HAS_IMM and code == IMM:
                                imm_row(EL, K, f, imm_x, imm_P, imm_nu, imm_mu, imm_old, imm_x0, imm_P0, since,
                                        interact, j, fuse, rj, packet, xhat, w, wm, M1, tmp)
                                interact[f] = fuse
                            else:
                                follower_step(EL, K, code, mode, f, x, P, nu, since, count, hist, flags, corr,
                                              predicted, gru_need[f], gru_z, j, fuse, rj, packet, leader, xhat, w,
                                              wm, M1, tmp)
                            if fuse and not naive:
                                chain_save(ZERO, f, x, P, nu, since, imm_x, imm_P, imm_nu, imm_mu, interact, cx, cP,
                                           cnu, csince, cix, ciP, cinu, cimu, cint)
                                stamp_k[f] = km
                        c_ok[f] = False
                        done[f] = ev
                        fused[f] = rx
                        fused_at[f] = km
                    if HAS_IMM and code == IMM and r >= 0:
                        for f in range(F):
                            for jj in range(K.n_modes):
                                r_extra[r, k, f, jj] = imm_mu[f, jj]
                for j in range(5):
                    des[0, 0, j] = plan_eta[pr, k, j]
                    des[1, 0, j] = plan_dot[pr, k, j]
                    des[2, 0, j] = plan_ddot[pr, k, j]
                    acc5[j] = des[2, 0, j]
                if not lead:
                    for f in range(F):
                        desired_of(xhat, f, offsets, f, acc5, des, f + 1)
                        if code == IDEAL:  # X_hat is the leader: the same numbers
                            for j in range(5):
                                tru[0, f, j] = des[0, f + 1, j]
                                tru[1, f, j] = des[1, f + 1, j]
                                tru[2, f, j] = des[2, f + 1, j]
                        else:
                            desired_of(lead2, ZERO, offsets, f, acc5, tru, f)
                if has_dk:
                    wx, wy, wz, _, _, _ = current_vec(PK, base, tab, cr, t)
                    for i in range(i_lo, i_hi):
                        if PK.has_profile:
                            gz = profile_at(prof, eta[i, 2])[0]
                            disturbance_of(gz * wx, gz * wy, gz * wz, pv, eta[i, 3], eta[i, 4], dk, i)
                        else:
                            disturbance_of(wx, wy, wz, pv, eta[i, 3], eta[i, 4], dk, i)
                if not lead:  # the leader's command, from its pass
                    for j in range(5):
                        u[0, j] = l_u[g, kk, j]
                        if not np.isfinite(u[0, j]) and bad_what < 0:
                            bad_what = 0
                for i in range(i_lo, i_hi):
                    control(C, W, eta, ed, des, dk, has_dk, u, i)
                    for j in range(5):
                        if not np.isfinite(u[i, j]) and bad_what < 0:
                            bad_what = i
                if lead:  # a non-finite leader fails its rows in their pass, at this step
                    for j in range(5):
                        l_u[g, kk, j] = u[0, j]
                    bad_what = -1
                if r >= 0:
                    for i in range(N):
                        for j in range(5):
                            r_eta[r, k, i, j] = eta[i, j]
                            r_eta_dot[r, k, i, j] = ed[i, j]
                            r_u[r, k, i, j] = u[i, j]
                            if i == 0:
                                r_eta_d[r, k, 0, j] = des[0, 0, j]
                                r_eta_dot_d[r, k, 0, j] = des[1, 0, j]
                            else:
                                r_eta_d[r, k, i, j] = tru[0, i - 1, j]
                                r_eta_dot_d[r, k, i, j] = tru[1, i - 1, j]
                    for f in range(F):
                        for q in range(10):
                            r_hat[r, k, f, q] = xhat[f, q]
                if bad_what < 0 and not lead:
                    for f in range(F):
                        for q in range(10):
                            if not np.isfinite(xhat[f, q]) and bad_what < 0:
                                bad_what = N + f
                if bad_what >= 0:
                    bad_k = k
                    break
                # streaming metrics on the states at t_k (before the plant moves)
                if S.metrics and not lead:
                    lc = s_change[pr, k]
                    for f in range(F):
                        for j in range(5):
                            e[j] = eta[f + 1, j] - tru[0, f, j]
                            e[5 + j] = ed[f + 1, j] - tru[1, f, j]
                        e[3] = wrap(e[3])
                        e[4] = wrap(e[4])
                        dx = xhat[f, 0] - leader[0]
                        dy = xhat[f, 1] - leader[1]
                        dz = xhat[f, 2] - leader[2]
                        d = math.sqrt(dx * dx + dy * dy + dz * dz)
                        accumulate(af, ai, offs, band, age_edges, S.first_after, dt, S.tol, b, f, k, e, d, fused[f],
                                   fused_at[f], lc, S.period)
                    for i in range(N):
                        for j in range(i + 1, N):
                            dx = eta[i, 0] - eta[j, 0]
                            dy = eta[i, 1] - eta[j, 1]
                            dz = eta[i, 2] - eta[j, 2]
                            dist = math.sqrt(dx * dx + dy * dy + dz * dz)
                            min_sep[b, i] = min(min_sep[b, i], dist)
                            min_sep[b, j] = min(min_sep[b, j], dist)
                    for i in range(N):
                        min_z[b, i] = min(min_z[b, i], eta[i, 2])
                step = k + 1 < S.T
                if FL:  # mode FL: u_lin applied exactly, nothing saturates
                    if step:
                        fl_advance(PK, pv, phase_b, base, tab, cr, prof, eta, ed, u, i_lo, i_hi, t, dt, rk3, l_ft,
                                   g, kk, read)
                    if r >= 0:
                        for i in range(N):
                            r_sat[r, k, i] = False
                            for j in range(5):
                                r_tau[r, k, i, j] = np.nan
                    continue
                if not lead:  # the leader's thrust and limits, from its pass
                    sat = l_sat[g, kk]
                    for j in range(5):
                        tau_s[0, j] = l_tau[g, kk, j]
                    if S.metrics and sat:
                        sat_n[b, 0] += 1
                    if r >= 0:
                        r_sat[r, k, 0] = sat
                        for j in range(5):
                            r_tau[r, k, 0, j] = tau_s[0, j]
                for i in range(i_lo, i_hi):
                    sat = thrust_of(PK, pv, eta, ed, u, tau_s, i, dt, tau, hw)
                    for j in range(5):
                        tau_s[i, j] = tau[j]
                    if step:
                        sat |= advance_of(PK, pv, phase_b, base, tab, cr, prof, tv, ts, eta, ed, u, tau_s, i, t, dt,
                                          hw, rk)
                    if lead:
                        l_sat[g, kk] = sat
                        for j in range(5):
                            l_tau[g, kk, j] = tau_s[0, j]
                        continue
                    if S.metrics and sat:
                        sat_n[b, i] += 1
                    if r >= 0:
                        r_sat[r, k, i] = sat
                        for j in range(5):
                            r_tau[r, k, i, j] = tau_s[i, j]
            if lead:  # the state at k1 ends the tables and is carried to the next stretch
                for j in range(5):
                    l_eta[g, k1 - lk0, j] = eta[0, j]
                    l_ed[g, k1 - lk0, j] = ed[0, j]
                    LD.eta0[g, j], LD.ed0[g, j], LD.tau_s[g, j] = eta[0, j], ed[0, j], tau_s[0, j]
                    for c in range(W.shape[2]):
                        LD.W[g, j, c] = W[0, j, c]
                continue
            if bad_k < 0:  # the leader at k1 (a failed row keeps it at the failing step)
                for j in range(5):
                    eta[0, j] = l_eta[g, k1 - lk0, j]
                    ed[0, j] = l_ed[g, k1 - lk0, j]
            for j in range(5):
                tau_s[0, j] = LD.tau_s[g, j]
                for c in range(W.shape[2]):
                    W[0, j, c] = LD.W[g, j, c]
            # write the row's state back, flat: put compiles once per dtype
            put(X.eta[b].reshape(-1), eta.reshape(-1))
            put(X.eta_dot[b].reshape(-1), ed.reshape(-1))
            put(X.W[b].reshape(-1), W.reshape(-1))
            put(X.tau[b].reshape(-1), tau_s.reshape(-1))
            put(X.x[b].reshape(-1), x.reshape(-1))
            put(X.P[b].reshape(-1), P.reshape(-1))
            put(X.nu[b].reshape(-1), nu.reshape(-1))
            put(X.since[b].reshape(-1), since.reshape(-1))
            put(X.count[b].reshape(-1), count.reshape(-1))
            put(X.hist[b].reshape(-1), hist.reshape(-1))
            put(X.flags[b].reshape(-1), flags.reshape(-1))
            put(X.imm_x[b].reshape(-1), imm_x.reshape(-1))
            put(X.imm_P[b].reshape(-1), imm_P.reshape(-1))
            put(X.imm_nu[b].reshape(-1), imm_nu.reshape(-1))
            put(X.imm_mu[b].reshape(-1), imm_mu.reshape(-1))
            put(X.interact[b].reshape(-1), interact.reshape(-1))
            put(X.done[b].reshape(-1), done.reshape(-1))
            put(X.stamp_k[b].reshape(-1), stamp_k.reshape(-1))
            put(X.c_ok[b].reshape(-1), c_ok.reshape(-1))
            put(X.cx[b].reshape(-1), cx.reshape(-1))
            put(X.cP[b].reshape(-1), cP.reshape(-1))
            put(X.cnu[b].reshape(-1), cnu.reshape(-1))
            put(X.csince[b].reshape(-1), csince.reshape(-1))
            put(X.cix[b].reshape(-1), cix.reshape(-1))
            put(X.ciP[b].reshape(-1), ciP.reshape(-1))
            put(X.cinu[b].reshape(-1), cinu.reshape(-1))
            put(X.cimu[b].reshape(-1), cimu.reshape(-1))
            put(X.cint[b].reshape(-1), cint.reshape(-1))
            X.c_slot[b] = c_slot
            if bad_k >= 0:
                X.bad[b, 0], X.bad[b, 1] = bad_k, bad_what

    # a cache index of its own per variant (numba names it by the function's qualified name): the index is read,
    # extended and written back by whoever compiles, so two processes compiling two variants of one index at once
    # could leave one variant's key pointing at the other's machine code
    run.__qualname__ = f"kernel_{'fl' if FL else 'hydro'}_{'imm' if HAS_IMM else 'no_imm'}"
    return njit(**JIT)(run)
