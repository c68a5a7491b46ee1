"""The hydrodynamic 5-DOF plant (MATH §2.6 Mode NL, Eq. 1-5) and the linearising law that drives it (Eq. 2).

Plant, roll self-stabilised (phi = 0, the implied roll rate p = -r tan(theta)):

    eta_dot = J(eta) nu,   M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r + g(eta) = tau,   nu = nu_r + nu_c

with nu_c = [J1^T V_c^n; 0; 0] (MATH Eq. 4-5) and nu_c_dot = -omega x nu_c + J1^T V_c^n_dot, M = M_RB + M_A
diagonal, C(nu) nu the Kirchhoff term of MATH Eq. 1 (Munk moments optional, see :func:`coriolis`),
D(nu) = diag(d + d_nn |nu|) and g(eta) the restoring terms. It is integrated in the rollout's coordinates
(eta, eta_dot): eta_ddot = Jdot(eta, eta_dot) nu + J(eta) nu_dot.

Linearising law (MATH Eq. 2), computed with the NOMINAL model and the vehicle's own (absolute) nu:

    tau = M J^-1(eta) [u_lin - Jdot nu] + C(nu) nu + D(nu) nu + g(eta)

so that with the true model equal to the nominal one and no current, eta_ddot = u_lin: mode FL written the
other way round. Actuator limits: |tau_j| <= tau_max_j per DOF, |d tau_j / dt| <= tau_rate_max_j.

Numbers (:func:`remus100`): Fossen's ``remus100.py`` formulas as MATH §2.6 lists them, plus the surge drag
coefficient of the same file (Allen et al. 2000), without which a thrust limit would allow 26 m/s.
Shapes: states ``(B, N, 5)``; model coefficients ``(B, N, 5)`` (broadcastable), ``(B, N)`` for restoring;
current ``(B, 3)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from uuvgrukf.kernels.current import CurrentParams, current_ned

N_DELTA = 11  # mismatch factors per vehicle: added mass (5), damping (5), restoring (1)


@dataclass(frozen=True)
class HydroModel:
    """Coefficients of Eq. 1 for one set of vehicles (nominal: shapes ``(5,)``; true: ``(B, N, 5)``)."""

    rigid: np.ndarray  # M_RB diagonal [m, m, m, I_y, I_z] [kg, kg m^2]
    added: np.ndarray  # M_A diagonal [-X_udot, -Y_vdot, -Z_wdot, -M_qdot, -N_rdot]
    linear: np.ndarray  # linear damping [d_u, d_v, d_w, d_q, d_r] [N s/m, N m s/rad]
    quadratic: np.ndarray  # quadratic damping [d_uu, ...] [N s^2/m^2, ...]
    restoring: np.ndarray  # pitch restoring coefficient z_g W - z_b B [N m] (x_g = x_b = 0)
    net_weight: np.ndarray  # W - B [N] (0: neutrally buoyant)
    munk: bool = False  # keep the Munk moments of C_A in pitch and yaw (see :func:`coriolis`)

    @property
    def mass(self) -> np.ndarray:
        """M = M_RB + M_A, diagonal [m11, m22, m33, m55, m66]."""
        return self.rigid + self.added


@dataclass(frozen=True)
class HydroParams:
    """What the rollout needs for ``plant=hydro``: the nominal model (the law's), the true one (the plant's),
    the limits, the current (None: none) and how the thrust is held over a control period."""

    nominal: HydroModel
    true: HydroModel
    tau_max: np.ndarray | None  # (5,) [N, N, N, N m, N m]; None: unlimited
    tau_rate_max: np.ndarray | None  # (5,) [N/s, ..., N m/s]; None: unlimited
    current: CurrentParams | None
    hold_tau: bool = True  # True: tau held over the period (ZOH); False: the law re-evaluated at every stage


def remus100(rho: float = 1026.0, length: float = 1.6, diameter: float = 0.19, z_g: float = 0.02,
             gravity: float = 9.81, munk: bool = False) -> HydroModel:
    """The REMUS-100-class nominal model (MATH §2.6; Fossen, ``remus100.py`` and Handbook 2021 §8.4.2).

    A prolate spheroid of semi-axes a = L/2, b = D/2: m = 4/3 pi rho a b^2 = 31.03 kg, I_y = I_z = m (a^2 + b^2)/5
    = 4.03 kg m^2; added mass from Lamb's k-factors (m11 = 31.87, m22 = m33 = 60.47, m55 = m66 = 7.45); linear
    damping from the time constants T_surge = T_sway = T_heave = 20 s, T_yaw = 5 s and the pitch damping ratio
    0.8 (d_u = 1.59, d_v = d_w = 3.02, d_q = 10.8, d_r = 1.49); W = B = m g, z_g = 0.02 m. Surge drag
    d_uu = rho C_d pi b^2 / 2 = 6.11 kg/m with C_d = 0.42 (Allen et al. 2000, as in ``remus100.py``).
    """
    a, b = length / 2.0, diameter / 2.0
    m = 4.0 / 3.0 * math.pi * rho * a * b**2
    Iy = m * (a**2 + b**2) / 5.0
    e = math.sqrt(1.0 - (b / a) ** 2)
    log = math.log((1.0 + e) / (1.0 - e))
    alpha0 = 2.0 * (1.0 - e**2) / e**3 * (0.5 * log - e)
    beta0 = 1.0 / e**2 - (1.0 - e**2) / (2.0 * e**3) * log
    k1, k2 = alpha0 / (2.0 - alpha0), beta0 / (2.0 - beta0)
    k_prime = e**4 * (beta0 - alpha0) / ((2.0 - e**2) * (2.0 * e**2 - (2.0 - e**2) * (beta0 - alpha0)))
    rigid = np.array([m, m, m, Iy, Iy])
    added = np.array([k1 * m, k2 * m, k2 * m, k_prime * Iy, k_prime * Iy])
    M = rigid + added
    W = m * gravity
    restoring = z_g * W  # z_b = 0: CB at the origin
    w_pitch = math.sqrt(restoring / M[3])
    linear = np.array([M[0] / 20.0, M[1] / 20.0, M[2] / 20.0, 2.0 * 0.8 * w_pitch * M[3], M[4] / 5.0])
    quadratic = np.array([0.5 * rho * 0.42 * math.pi * b**2, 0.0, 0.0, 0.0, 0.0])
    return HydroModel(rigid=rigid, added=added, linear=linear, quadratic=quadratic, restoring=np.array(restoring),
                      net_weight=np.array(0.0), munk=munk)


def mismatched(nominal: HydroModel, delta: np.ndarray) -> HydroModel:
    """The true model: added mass, damping and restoring scaled by (1 + delta) (``delta (B, N, N_DELTA)``:
    one factor per DOF for added mass and for damping, linear and quadratic alike, and one for restoring)."""
    scale_a, scale_d, scale_g = 1.0 + delta[..., :5], 1.0 + delta[..., 5:10], 1.0 + delta[..., 10]
    return replace(nominal, rigid=np.broadcast_to(nominal.rigid, scale_a.shape).copy(),
                   added=nominal.added * scale_a, linear=nominal.linear * scale_d,
                   quadratic=nominal.quadratic * scale_d, restoring=nominal.restoring * scale_g,
                   net_weight=nominal.net_weight * scale_g)


def _unstack(x: np.ndarray) -> tuple[np.ndarray, ...]:
    return tuple(x[..., i] for i in range(x.shape[-1]))


def coriolis(model: HydroModel, nu: np.ndarray) -> np.ndarray:
    """C(nu) nu for diagonal M, origin at the CG, p = 0 (MATH Eq. 1):
    [m33 w q - m22 v r, m11 u r, -m11 u q, (m11 - m33) u w, (m22 - m11) u v].

    The pitch and yaw entries are the Munk moments of the added mass (the rigid-body masses are equal). Without
    ``model.munk`` they are left out, as Fossen's ``remus100.py`` does because the model has no hull or fin lift to
    oppose them: kept, the paper's current (0.3 m/s across the path) asks for about 23 N m of steady yaw moment
    in the spiral that the law (which sees nu, not nu_r) does not know, 3 rad/s^2 on the vehicle.
    """
    m11, m22, m33 = (model.mass[..., i] for i in range(3))
    u, v, w, q, r = _unstack(nu)
    zero = np.zeros_like(u)
    pitch, yaw = ((m11 - m33) * u * w, (m22 - m11) * u * v) if model.munk else (zero, zero)
    return np.stack([m33 * w * q - m22 * v * r, m11 * u * r, -m11 * u * q, pitch, yaw], -1)


def hydro_forces(model: HydroModel, eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(nu) nu + D(nu) nu + g(eta) (MATH Eq. 1), ``(..., 5)``."""
    D = model.linear + model.quadratic * np.abs(nu)
    theta = eta[..., 3]
    st, ct = np.sin(theta), np.cos(theta)
    g = np.zeros(eta.shape)
    g[..., 0] = model.net_weight * st
    g[..., 2] = -model.net_weight * ct
    g[..., 3] = model.restoring * st
    return coriolis(model, nu) + D * nu + g


def _rotate(theta: np.ndarray, psi: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray):
    """J1(theta, psi) [x, y, z]: body -> NED (R_z(psi) R_y(theta))."""
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    a = ct * x + st * z
    return cp * a - sp * y, sp * a + cp * y, ct * z - st * x


def _rotate_back(theta: np.ndarray, psi: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray):
    """J1^T [x, y, z]: NED -> body."""
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    a, b = cp * x + sp * y, cp * y - sp * x
    return ct * a - st * z, b, st * a + ct * z


def to_body(eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """nu = J^-1(eta) eta_dot (MATH Eq. 1)."""
    th = eta[..., 3]
    u, v, w = _rotate_back(th, eta[..., 4], eta_dot[..., 0], eta_dot[..., 1], eta_dot[..., 2])
    return np.stack([u, v, w, eta_dot[..., 3], eta_dot[..., 4] * np.cos(th)], -1)


def to_ned(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """J(eta) nu (MATH Eq. 1)."""
    th = eta[..., 3]
    x, y, z = _rotate(th, eta[..., 4], nu[..., 0], nu[..., 1], nu[..., 2])
    return np.stack([x, y, z, nu[..., 3], nu[..., 4] / np.cos(th)], -1)


def _omega(eta: np.ndarray, nu: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body angular velocity (p, q, r) with phi = 0 held: p = -r tan(theta)."""
    q, r = nu[..., 3], nu[..., 4]
    return -r * np.tan(eta[..., 3]), q, r


def _cross(a: tuple, b: tuple) -> tuple:
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


def jdot_nu(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Jdot(eta, eta_dot) nu = [J1 (omega x nu_1); 0; tan(theta) q r / cos(theta)] (J1dot = J1 S(omega))."""
    th, ps = eta[..., 3], eta[..., 4]
    c = _cross(_omega(eta, nu), (nu[..., 0], nu[..., 1], nu[..., 2]))
    x, y, z = _rotate(th, ps, *c)
    q, r = nu[..., 3], nu[..., 4]
    return np.stack([x, y, z, np.zeros_like(x), np.tan(th) * q * r / np.cos(th)], -1)


def linearising_tau(model: HydroModel, eta: np.ndarray, eta_dot: np.ndarray, u_lin: np.ndarray) -> np.ndarray:
    """tau = M J^-1(eta) [u_lin - Jdot nu] + C(nu) nu + D(nu) nu + g(eta) (MATH Eq. 2), ``(B, N, 5)``."""
    nu = to_body(eta, eta_dot)
    return model.mass * to_body(eta, u_lin - jdot_nu(eta, nu)) + hydro_forces(model, eta, nu)


def limit(tau_cmd: np.ndarray, tau_prev: np.ndarray, tau_max: np.ndarray | None, tau_rate_max: np.ndarray | None,
          dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(applied tau, saturated ``(B, N)``): the rate limit against the previous period's tau, then the amplitude
    limit, per DOF; saturated where any DOF was limited."""
    tau = tau_cmd
    if tau_rate_max is not None:
        step = tau_rate_max * dt
        tau = np.clip(tau, tau_prev - step, tau_prev + step)
    if tau_max is not None:
        tau = np.clip(tau, -tau_max, tau_max)
    return tau, (tau != tau_cmd).any(-1)


def _current_body(p: CurrentParams, eta: np.ndarray, nu: np.ndarray, t: float):
    """(nu_c, nu_c_dot) linear parts ``(B, N, 3)`` each: nu_c = J1^T V_c^n (MATH Eq. 4) and its rate
    -omega x nu_c + J1^T dV_c^n/dt for the current V (1 + eps sin(w t)) of MATH Eq. 3."""
    vc = current_ned(p, t)[:, None]  # (B, 1, 3)
    rate = (p.variation * p.frequency * math.cos(p.frequency * t)) * p.base[:, None]
    th, ps = eta[..., 3], eta[..., 4]
    c = _rotate_back(th, ps, vc[..., 0], vc[..., 1], vc[..., 2])
    dc = _rotate_back(th, ps, rate[..., 0], rate[..., 1], rate[..., 2])
    wc = _cross(_omega(eta, nu), c)
    return np.stack(c, -1), np.stack([dc[i] - wc[i] for i in range(3)], -1)


def acceleration(p: HydroParams, eta: np.ndarray, eta_dot: np.ndarray, tau: np.ndarray, t: float) -> np.ndarray:
    """eta_ddot = Jdot nu + J nu_dot with nu_dot = nu_c_dot + M^-1 [tau - C(nu_r) nu_r - D(nu_r) nu_r - g(eta)]
    on the TRUE model (MATH Eq. 1, 5)."""
    nu = to_body(eta, eta_dot)
    nu_r, nu_c_dot = nu, None
    if p.current is not None:
        nu_c, nu_c_dot = _current_body(p.current, eta, nu, t)
        nu_r = nu.copy()
        nu_r[..., :3] -= nu_c
    nu_dot = (tau - hydro_forces(p.true, eta, nu_r)) / p.true.mass
    if nu_c_dot is not None:
        nu_dot[..., :3] += nu_c_dot
    return jdot_nu(eta, nu) + to_ned(eta, nu_dot)


def thrust(p: HydroParams, eta: np.ndarray, eta_dot: np.ndarray, u_lin: np.ndarray, tau_prev: np.ndarray,
           dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The applied tau for u_lin (the law on the nominal model, then the limits) and the saturation flag."""
    return limit(linearising_tau(p.nominal, eta, eta_dot, u_lin), tau_prev, p.tau_max, p.tau_rate_max, dt)


def hydro_step(
    p: HydroParams, eta: np.ndarray, eta_dot: np.ndarray, u_lin: np.ndarray, tau: np.ndarray, t: float, dt: float,
    substeps: int = 1, extra: Callable[[np.ndarray, float], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance (eta, eta_dot) from t to t + dt with ``substeps`` RK4 sub-steps; returns (eta, eta_dot, saturated).
    ``extra(eta_dot, t)``: an acceleration added on top (the lumped Delta of MATH S2, if configured).

    ``p.hold_tau``: the applied ``tau`` is held over the period (a digital controller's zero-order hold);
    otherwise u_lin is held and the law (with its limits) is re-evaluated at every stage, the continuous-time
    linearisation that mode FL assumes. ``saturated (B, N)``: any stage limited (always False when tau is held;
    the caller flags the held tau).
    """
    h = dt / substeps
    saturated = np.zeros(eta.shape[:-1], dtype=bool)

    def f(x: np.ndarray, xd: np.ndarray, ti: float) -> np.ndarray:
        nonlocal saturated
        if p.hold_tau:
            a = acceleration(p, x, xd, tau, ti)
        else:
            tau_i, sat = thrust(p, x, xd, u_lin, tau, dt)
            saturated = saturated | sat
            a = acceleration(p, x, xd, tau_i, ti)
        return a if extra is None else a + extra(xd, ti)

    for i in range(substeps):
        ti = t + i * h
        k1x, k1v = eta_dot, f(eta, eta_dot, ti)
        k2x = eta_dot + 0.5 * h * k1v
        k2v = f(eta + 0.5 * h * k1x, k2x, ti + 0.5 * h)
        k3x = eta_dot + 0.5 * h * k2v
        k3v = f(eta + 0.5 * h * k2x, k3x, ti + 0.5 * h)
        k4x = eta_dot + h * k3v
        k4v = f(eta + h * k3x, k4x, ti + h)
        eta = eta + (h / 6.0) * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        eta_dot = eta_dot + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return eta, eta_dot, saturated
