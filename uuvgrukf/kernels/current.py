"""Ocean current (MATH Eq. 3-5) and the disturbance it exerts on the linearised plant (MATH §2.6).

V_c^n = V_c(t) [cos a cos b, sin b, sin a cos b]  (Eq. 3), V_c(t) = V (1 + eps sin(omega t)),
nu_c = J1^T V_c^n (Eq. 4), d = [J1 K_c J1^T V_c^n; 0; 0] with K_c = diag(1 / T_u, 1 / T_v, 1 / T_w) (§2.6).

Two extensions (issue 23), both off by default so that the paper's current is what it always was:

- a current that wanders: speed, direction and vertical angle each a first-order Gauss-Markov process
  (:func:`gauss_markov`), drawn per episode on the control grid before the loop; V_c^n is then tabulated at
  t_k = k dt (``table``, one more step than the run) and taken linearly between the steps, so the plant sees a
  continuous current whose rate over a step is (V_{k+1} - V_k) / dt;
- a depth profile: V_c^n(z, t) = f(z) V_c^n(t), f linear between the ``[depth_m, factor]`` pairs and constant
  beyond the ends (:func:`profile_factor`), so each vehicle feels the current at its own depth.

Shapes: per-episode parameters ``(B,)``; vehicle attitude ``(B, N)``; outputs ``(B, 3)`` / ``(B, N, 5)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CurrentParams:
    base: np.ndarray  # V [cos a cos b, sin b, sin a cos b]: the mean current V_c^n [m/s], (B, 3)
    variation: float  # eps
    frequency: float  # omega [rad/s]
    gains: np.ndarray  # K_c diagonal [1/s], (3,)
    # a Gauss-Markov current: V_c^n at t_k = k dt per distinct episode, (R, T + 1, 3) [m/s]; None: the paper's
    table: np.ndarray | None = None
    rows: np.ndarray | None = None  # (B,) the row of ``table`` batch row b flies
    dt: float = 0.0  # the table's step [s]
    profile: np.ndarray | None = None  # (2, P) depths [m] (increasing) and factors f; None: f = 1 at every depth
    # the processes the table was made from: speed [m/s], direction and vertical angle [rad], (R, T + 1, 3)
    components: np.ndarray | None = None


def make_current(
    speed: np.ndarray, direction: np.ndarray, vertical: np.ndarray, variation: float, frequency: float,
    gains: np.ndarray, *, table: np.ndarray | None = None, rows: np.ndarray | None = None, dt: float = 0.0,
    profile: np.ndarray | None = None, components: np.ndarray | None = None,
) -> CurrentParams:
    """Current parameters from per-episode speed V, direction beta_c and vertical angle alpha_c (Eq. 3); a
    Gauss-Markov current's ``table`` (:func:`vector_table`) with the ``rows`` batch rows read, and a depth
    ``profile`` ``(2, P)``."""
    ca, sa, cb, sb = np.cos(vertical), np.sin(vertical), np.cos(direction), np.sin(direction)
    base = np.asarray(speed, float)[:, None] * np.stack([ca * cb, sb, sa * cb], -1)
    return CurrentParams(base=base, variation=variation, frequency=frequency, gains=np.asarray(gains, float),
                         table=table, rows=None if rows is None else np.asarray(rows, np.int64), dt=float(dt),
                         profile=None if profile is None else np.asarray(profile, float), components=components)


def _step(p: CurrentParams, t: float) -> tuple[int, float]:
    """The table's interval k (t_k <= t <= t_{k+1}, k within the table) and the weight w = t / dt - k."""
    s = t / p.dt
    k = min(max(math.floor(s), 0), p.table.shape[1] - 2)
    return k, s - k


def current_ned(p: CurrentParams, t: float) -> np.ndarray:
    """Inertial current velocity V_c^n(t) = V (1 + eps sin(omega t)) [...] (MATH Eq. 3), or a Gauss-Markov
    current's table between its steps, ``(B, 3)`` (at the surface profile factor, i.e. without the profile)."""
    if p.table is None:
        return (1.0 + p.variation * math.sin(p.frequency * t)) * p.base
    k, w = _step(p, t)
    v0, v1 = p.table[p.rows, k], p.table[p.rows, k + 1]
    return v0 + w * (v1 - v0)


def current_rate(p: CurrentParams, t: float) -> np.ndarray:
    """dV_c^n/dt ``(B, 3)``: eps omega cos(omega t) V [...] (Eq. 3), or (V_{k+1} - V_k) / dt over a table step."""
    if p.table is None:
        return (p.variation * p.frequency * math.cos(p.frequency * t)) * p.base
    k, _ = _step(p, t)
    return (p.table[p.rows, k + 1] - p.table[p.rows, k]) / p.dt


def profile_factor(profile: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The profile's factor f(z) and its slope df/dz at depths ``z`` (any shape): linear between the pairs,
    constant (slope 0) at and beyond the ends."""
    depth, factor = profile[0], profile[1]
    z = np.asarray(z, float)
    if depth.size == 1:
        return np.full(z.shape, factor[0]), np.zeros(z.shape)
    j = np.clip(np.searchsorted(depth, z, side="right") - 1, 0, depth.size - 2)  # depth[j] <= z < depth[j + 1]
    slope = (factor[j + 1] - factor[j]) / (depth[j + 1] - depth[j])
    f = factor[j] + slope * (z - depth[j])
    low, high = z <= depth[0], z >= depth[-1]
    f = np.where(low, factor[0], np.where(high, factor[-1], f))
    return f, np.where(low | high, 0.0, slope)


def disturbance(p: CurrentParams, eta: np.ndarray, t: float) -> np.ndarray:
    """d = [J1 K_c J1^T V_c^n; 0; 0] for every vehicle (MATH §2.6), ``(B, N, 5)``, with V_c^n at each vehicle's
    own depth when the current has a profile.

    J1 = R_z(psi) R_y(theta), so J1^T and J1 are applied as two planar rotations each (fewer array ops).
    """
    vc = current_ned(p, t)
    vx, vy, vz = (vc[:, None, i] for i in range(3))  # V_c^n, (B, 1) each
    if p.profile is not None:
        f, _ = profile_factor(p.profile, eta[..., 2])  # (B, N)
        vx, vy, vz = f * vx, f * vy, f * vz
    th, ps = eta[..., 3], eta[..., 4]
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    a = cp * vx + sp * vy  # R_z^T: horizontal current in the heading frame
    vb = cp * vy - sp * vx
    ub = ct * a - st * vz  # R_y^T: body frame, nu_c = J1^T V_c^n (MATH Eq. 4)
    wb = st * a + ct * vz
    ub, vb, wb = p.gains[0] * ub, p.gains[1] * vb, p.gains[2] * wb  # K_c nu_c
    a = ct * ub + st * wb  # back with R_y, then R_z: J1 (K_c nu_c)
    out = np.zeros(eta.shape)
    out[..., 0] = cp * a - sp * vb
    out[..., 1] = sp * a + cp * vb
    out[..., 2] = ct * wb - st * ub
    return out


def at_vehicles(p: CurrentParams, rows: np.ndarray, z: np.ndarray, dt: float) -> np.ndarray:
    """V_c^n at each vehicle at the control steps t_k = k dt, ``(R, T, N, 3)``, for batch ``rows (R,)`` at the
    depths ``z (R, T, N)``: the current each vehicle felt (the time series' ``current_n``, ``_e``, ``_d``)."""
    T = z.shape[1]
    if p.table is None:
        t = np.arange(T) * dt
        v = (1.0 + p.variation * np.sin(p.frequency * t))[None, :, None] * p.base[rows][:, None, :]
    else:
        v = p.table[p.rows[rows], :T]
    v = np.broadcast_to(v[:, :, None, :], (*z.shape, 3))
    if p.profile is not None:
        return v * profile_factor(p.profile, z)[0][..., None]
    return np.array(v)


def gauss_markov(xi: np.ndarray, mean: np.ndarray, sigma: np.ndarray, mu: np.ndarray, low: np.ndarray,
                 high: np.ndarray, dt: float) -> np.ndarray:
    """First-order Gauss-Markov processes x_dot = -mu (x - mean) + sigma w(t), clipped to [low, high] (UUV
    Simulator's current model), integrated exactly over each step of ``dt``:

        x_{k+1} = mean + e^{-mu dt} (x_k - mean) + sigma sqrt((1 - e^{-2 mu dt}) / (2 mu)) xi_{k+1}

    (sigma sqrt(dt) xi for mu = 0, a random walk), clipped after every step. x_0 is drawn from the stationary law
    N(mean, sigma^2 / (2 mu)) with ``xi_0`` and clipped (mu = 0: the mean), so every step of an episode has the
    same law. ``xi (E, T + 1, C)`` standard normals; ``mean, low, high (E, C)``; ``sigma, mu (C,)`` ->
    ``(E, T + 1, C)``."""
    mu, sigma = np.asarray(mu, float), np.asarray(sigma, float)
    a = np.exp(-mu * dt)
    safe = np.where(mu > 0, mu, 1.0)
    var = np.where(mu > 0, -np.expm1(-2.0 * mu * dt) / (2.0 * safe), dt)  # the step's noise variance / sigma^2
    scale = sigma * np.sqrt(var)
    stationary = np.where(mu > 0, sigma / np.sqrt(2.0 * safe), 0.0)
    x = np.empty(xi.shape)
    x[:, 0] = np.clip(mean + stationary * xi[:, 0], low, high)
    for k in range(1, xi.shape[1]):
        x[:, k] = np.clip(mean + a * (x[:, k - 1] - mean) + scale * xi[:, k], low, high)
    return x


def vector_table(components: np.ndarray, dt: float, variation: float, frequency: float) -> np.ndarray:
    """V_c^n at t_k = k dt (MATH Eq. 3) from the processes ``(E, T + 1, 3)`` [speed m/s, direction rad,
    vertical rad]; the paper's slow variation (1 + eps sin(omega t)) multiplies the speed."""
    t = np.arange(components.shape[1]) * dt
    speed = components[..., 0] * (1.0 + variation * np.sin(frequency * t))
    b, a = components[..., 1], components[..., 2]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    return speed[..., None] * np.stack([ca * cb, sb, sa * cb], -1)


def felt_ranges(v: np.ndarray, components: np.ndarray | None) -> dict[str, np.ndarray]:
    """Per row, what a vehicle felt of the current ``v (R, T, 3)`` [m/s]: the speed's and the down component's
    lowest and highest, and how far the direction swung (the process's span, degrees; 0 for the paper's constant
    direction; ``components (R, >= T, 3)``). Each ``(R,)``."""
    speed = np.linalg.norm(v, axis=-1)
    T = v.shape[1]
    swing = (np.zeros(v.shape[0]) if components is None
             else np.degrees(np.ptp(components[:, :T, 1], axis=1)))
    return {"speed_min": speed.min(1), "speed_max": speed.max(1), "down_min": v[..., 2].min(1),
            "down_max": v[..., 2].max(1), "direction_swing_deg": swing}
