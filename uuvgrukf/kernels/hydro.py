"""The hydrodynamic 5-DOF plant (MATH §2.6 Mode NL, Eq. 1-5) and the linearising law that drives it (Eq. 2).

Plant, roll self-stabilised (phi = 0, the implied roll rate p = -r tan(theta)):

    eta_dot = J(eta) nu,   M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r + g(eta) = tau,   nu = nu_r + nu_c

with nu_c = [J1^T V_c^n; 0; 0] (MATH Eq. 4-5) and nu_c_dot = -omega x nu_c + J1^T V_c^n_dot, M = M_RB + M_A
diagonal, C(nu) nu the Kirchhoff term of MATH Eq. 1 with p = -r tan(theta) (Munk moments optional, see
:func:`coriolis`), D(nu) nu Fossen's damping (:func:`hydro_forces`: the low-speed linear damping, faded in surge,
sway and yaw by exp(-3 U_r); hull lift and drag; cross-flow drag) and g(eta) the restoring terms. The origin is
the centre of buoyancy (Fossen's CO), the CG z_g = 0.02 m below it. It is integrated in the rollout's
coordinates (eta, eta_dot): eta_ddot = Jdot(eta, eta_dot) nu + J(eta) nu_dot.

Where it departs from Fossen's 6-DOF ``remus100.py`` (Handbook 2021 §8.4.2), and what that changes:

- 5 DOF, fully actuated (the paper's model): no roll DOF, and tau has five independent components instead of a
  propeller, a rudder and stern planes. So the roll-inertia moments of C(nu) are left out (below 1e-4 N m in
  the paper's spiral, |p| = 0.002 rad/s), and the cross-flow drag of the current across the hull (up to 24 N
  in the paper's current) is held by sway thrust, where a REMUS would crab into the current.
- M_RB diagonal: Fossen's H(r_bg)^T M_RB H(r_bg) about the CB couples surge and pitch through m z_g = 0.62 kg m
  (4 % of sqrt(m11 m55)); left out, as is the X_udot u w that remus100.py keeps of the pitch Munk moment.
- Cross-flow drag in closed form over the hull (:func:`cross_flow`), where Fossen's code sums 21 strips of L/20
  (5 % more); lift linear in the angle to the flow also when reversing; no induced drag (:func:`lift_drag`).
- No fin, rudder, stern-plane or propeller dynamics: tau is the actuator output, limited per DOF.

Linearising law (MATH Eq. 2), computed with the NOMINAL model and the vehicle's own (absolute) nu:

    tau = M J^-1(eta) [u_lin - Jdot nu] + C(nu) nu + D(nu) nu + g(eta)

so that with the true model equal to the nominal one and no current, eta_ddot = u_lin: mode FL written the
other way round. Actuator limits: |tau_j| <= tau_max_j per DOF, |d tau_j / dt| <= tau_rate_max_j.

Numbers (:func:`remus100`): Fossen's ``remus100.py`` formulas as MATH §2.6 lists them, with the hull drag
coefficient of the same file (Allen et al. 2000), the lift slope of its wing-profile model and Hoerner's
cross-flow coefficient.
Shapes: states ``(B, N, 5)``; model coefficients ``(B, N, 5)`` (broadcastable), ``(B, N)`` for restoring;
current ``(B, 3)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from uuvgrukf.kernels.current import CurrentParams, current_ned, current_rate, profile_factor

N_DELTA = 11  # mismatch factors per vehicle: added mass (5), damping (5), restoring (1)
HOERNER_CD = 1.198  # Hoerner's 2-D cross-flow drag coefficient of a circular section (B / 2T = 0.5)
FADE = 3.0  # [s/m] Fossen's fading of the low-speed linear damping in surge, sway and yaw: exp(-FADE U)


@dataclass(frozen=True)
class HydroModel:
    """Coefficients of Eq. 1 for one set of vehicles (nominal: shapes ``(5,)``; true: ``(B, N, 5)``)."""

    rigid: np.ndarray  # M_RB diagonal [m, m, m, I_y, I_z] [kg, kg m^2]
    added: np.ndarray  # M_A diagonal [-X_udot, -Y_vdot, -Z_wdot, -M_qdot, -N_rdot]
    linear: np.ndarray  # low-speed linear damping [d_u, d_v, d_w, d_q, d_r] [N s/m, N m s/rad] (u, v, r fade)
    # the speed-squared terms, one per DOF: [hull drag rho S C_D0 / 2, cross-flow Y_vv, hull lift rho S C_L_alpha
    # / 2 (per rad), pitch d_qq, cross-flow N_rr] [N s^2/m^2, ..., N m s^2] (see :func:`hydro_forces`)
    quadratic: np.ndarray
    restoring: np.ndarray  # pitch restoring coefficient z_g W - z_b B [N m] (x_g = x_b = 0, origin at the CB)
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
    """The REMUS-100-class nominal model (MATH §2.6; Fossen, ``remus100.py`` and Handbook 2021 §8.4.2), origin
    at the centre of buoyancy (Fossen's CO; the CG lies z_g below it).

    A prolate spheroid of semi-axes a = L/2, b = D/2: m = 4/3 pi rho a b^2 = 31.03 kg, I_y = I_z = m (a^2 + b^2)/5
    = 4.03 kg m^2; added mass from Lamb's k-factors (m11 = 31.87, m22 = m33 = 60.47, m55 = m66 = 7.45); low-speed
    linear damping from the time constants T_surge = T_sway = T_heave = 20 s, T_yaw = 5 s and the pitch damping
    ratio 0.8 (d_u = 1.59, d_v = d_w = 3.02, d_q = 10.8, d_r = 1.49); W = B = m g, z_g = 0.02 m. Hull drag and
    lift on S = 0.7 L D: rho S C_D0 / 2 = rho C_d pi b^2 / 2 = 6.11 kg/m with C_d = 0.42 (Allen et al. 2000) and
    rho S C_L_alpha / 2 = 29.0 kg/m with C_L_alpha = pi AR / (1 + sqrt(1 + (AR/2)^2)), AR = D^2 / S. Cross-flow
    drag with Hoerner's C_d,2D = 1.198 (B / 2T = 0.5, T = B = D): k = rho D C_d,2D / 2 per metre of hull, Y_vv =
    k L = 186.8 kg/m and N_rr = k L^4 / 32 = 23.9 kg m^2.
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
    S = 0.7 * length * diameter
    AR = diameter**2 / S
    cl_alpha = math.pi * AR / (1.0 + math.sqrt(1.0 + (AR / 2.0) ** 2))
    k_cross = 0.5 * rho * diameter * HOERNER_CD
    quadratic = np.array([0.5 * rho * 0.42 * math.pi * b**2, k_cross * length, 0.5 * rho * S * cl_alpha, 0.0,
                          k_cross * length**4 / 32.0])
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


def coriolis(model: HydroModel, eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(nu) nu for diagonal M (MATH Eq. 1), with the roll rate p = -r tan(theta) that keeps phi = 0 (the same
    omega as the kinematics, :func:`_omega`): the force rows of Fossen's omega x (M nu_1),
    [m33 w q - m22 v r, m11 u r - m33 w p, m22 v p - m11 u q], and the Munk moments
    [(m11 - m33) u w, (m22 - m11) u v] in pitch and yaw.

    Without ``model.munk`` the Munk moments are left out, as Fossen's ``remus100.py`` zeroes them (it keeps only
    X_udot u w of pitch's, 0.86 kg x u w, left out here with the rest): kept, the paper's current (0.3 m/s across
    the path) asks for about 23 N m of steady yaw moment in the spiral that the law (which sees nu, not nu_r) does
    not know. The roll-inertia terms (I_x' - I_z') p r and (I_y' - I_x') p q of the 6-DOF matrix are left out with
    the roll DOF (|p| = |r tan theta| = 0.002 rad/s in the paper's spiral: below 1e-4 N m).
    """
    m11, m22, m33 = (model.mass[..., i] for i in range(3))
    u, v, w, q, r = _unstack(nu)
    p = -r * np.tan(eta[..., 3])
    zero = np.zeros_like(u)
    pitch, yaw = ((m11 - m33) * u * w, (m22 - m11) * u * v) if model.munk else (zero, zero)
    return np.stack([m33 * w * q - m22 * v * r, m11 * u * r - m33 * w * p, m22 * v * p - m11 * u * q, pitch, yaw],
                    -1)


def cross_flow(Y_vv: np.ndarray, N_rr: np.ndarray, v: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fossen's strip-theory cross-flow drag (Handbook 2021 §6.7; ``crossFlowDrag`` of ``remus100.py``) on the
    left-hand side of Eq. 1, (Y, N) = k int_{-l}^{l} [1, x] |v + x r| (v + x r) dx, in closed form (no strips).

    The hull is given by its two pure coefficients, Y_vv = 2 k l (sway drag at r = 0) and N_rr = k l^4 / 2 (yaw
    drag at v = 0), so l = (4 N_rr / Y_vv)^(1/3) and the mismatch scales each with its own DOF. With s = v + x r:
    where s keeps its sign over the hull (|v| >= |r| l), int |s| s = sgn(v) (2 l v^2 + 2 l^3 r^2 / 3) and
    int x |s| s = 4 |v| r l^3 / 3; where it changes sign, the antiderivatives |s|^3 / 3 and |s| s^3 / 4 in s.
    """
    has = Y_vv > 0
    Y_safe = np.where(has, Y_vv, 1.0)
    ell = (4.0 * N_rr / Y_safe) ** (1.0 / 3.0)
    k = np.where(has, Y_vv / (2.0 * ell), 0.0)
    same = np.abs(v) >= np.abs(r) * ell
    rs = np.where(same, 1.0, r)
    sp, sm = np.abs(v + rs * ell), np.abs(v - rs * ell)
    g = (sp * sp * sp - sm * sm * sm) / 3.0  # [|s|^3 / 3] between the ends
    f = (sp * sp * sp * (v + rs * ell) - sm * sm * sm * (v - rs * ell)) / 4.0  # [|s| s^3 / 4]
    l3 = ell * ell * ell
    y = np.where(same, np.sign(v) * (2.0 * ell * v * v + 2.0 * l3 * r * r / 3.0), g / rs)
    n = np.where(same, 4.0 * np.abs(v) * r * l3 / 3.0, (f - v * g) / (rs * rs))
    return k * y, k * n


def lift_drag(drag: np.ndarray, lift: np.ndarray, nu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fossen's hull lift and drag (``forceLiftDrag`` of ``remus100.py``, Beard and McLain 2012) on the
    left-hand side of Eq. 1, (X, Z): drag F_D = drag U_r^2 against the flow in the x-z plane and lift
    F_L = lift U_r^2 alpha across it, with the angle of attack alpha = atan(w / u),
    X = cos(a) F_D - sin(a) F_L, Z = sin(a) F_D + cos(a) F_L (cos a = u / sqrt(u^2 + w^2)).

    ``drag`` = rho S C_D0 / 2 and ``lift`` = rho S C_L_alpha / 2 (S = 0.7 L D). For u > 0 this is Fossen's
    atan2(w, u); for u < 0 the lift stays linear in the small angle to the reversed flow instead of growing with
    pi. Left out: the induced drag C_L^2 / (pi e AR) (3 % of the drag at alpha = 0.1 rad).
    """
    u, v, w = nu[..., 0], nu[..., 1], nu[..., 2]
    U2 = u * u + v * v + w * w
    uh = np.sqrt(u * u + w * w)
    moving = uh > 0
    uh_safe = np.where(moving, uh, 1.0)
    ca, sa = np.where(moving, u / uh_safe, 1.0), w / uh_safe
    alpha = np.arctan2(w * np.where(u < 0, -1.0, 1.0), np.abs(u))
    f_d, f_l = drag * U2, lift * U2 * alpha
    return ca * f_d - sa * f_l, sa * f_d + ca * f_l


def hydro_forces(model: HydroModel, eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(nu) nu + D(nu) nu + g(eta) (MATH Eq. 1), ``(..., 5)``, Fossen's ``remus100.py`` in 5 DOF: the linear
    damping of surge, sway and yaw fades as exp(-3 U) with the speed U = |nu_1| (Fossen: "drag and lift/drag
    dominate"), heave and pitch keep theirs; surge and heave get the lift and drag of :func:`lift_drag`, sway and
    yaw the cross-flow drag of :func:`cross_flow`; pitch keeps d_qq |q| q (0 for REMUS-100)."""
    u, v, w, q, r = _unstack(nu)
    lin, quad = model.linear, model.quadratic
    fade = np.exp(-FADE * np.sqrt(u * u + v * v + w * w))
    x_ld, z_ld = lift_drag(quad[..., 0], quad[..., 2], nu)
    y_cf, n_cf = cross_flow(quad[..., 1], quad[..., 4], v, r)
    D = np.stack([lin[..., 0] * fade * u + x_ld, lin[..., 1] * fade * v + y_cf, lin[..., 2] * w + z_ld,
                  (lin[..., 3] + quad[..., 3] * np.abs(q)) * q, lin[..., 4] * fade * r + n_cf], -1)
    theta = eta[..., 3]
    st, ct = np.sin(theta), np.cos(theta)
    g = np.zeros(eta.shape)
    g[..., 0] = model.net_weight * st
    g[..., 2] = -model.net_weight * ct
    g[..., 3] = model.restoring * st
    return coriolis(model, eta, nu) + D + g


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


def _current_body(p: CurrentParams, eta: np.ndarray, eta_dot: np.ndarray, nu: np.ndarray, t: float):
    """(nu_c, nu_c_dot) linear parts ``(B, N, 3)`` each: nu_c = J1^T V_c^n (MATH Eq. 4) and its rate
    -omega x nu_c + J1^T dV_c^n/dt for the current of MATH Eq. 3 (V (1 + eps sin(w t)), or a Gauss-Markov
    current's table). With a depth profile V_c^n = f(z) V(t) at the vehicle, whose rate along the vehicle's path is
    f dV/dt + f'(z) z_dot V."""
    vc = current_ned(p, t)[:, None]  # (B, 1, 3)
    rate = current_rate(p, t)[:, None]
    if p.profile is not None:
        f, df = profile_factor(p.profile, eta[..., 2])  # (B, N)
        rate = f[..., None] * rate + (df * eta_dot[..., 2])[..., None] * vc
        vc = f[..., None] * vc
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
        nu_c, nu_c_dot = _current_body(p.current, eta, eta_dot, nu, t)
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
