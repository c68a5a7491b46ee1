"""The leader's plan: commanded yaw rate and dive rate as piecewise-constant schedules, smoothed at every switch,
evaluated on the control grid with its first and second derivatives (MATH S1, generalised).

A schedule holds a value v_0 from t = 0 and switches to v_b at t_b (b = 1, 2, ...). The plan does not jump:
each switch is a quintic smoothstep S(x) = 10x^3 - 15x^4 + 6x^5 of duration tau_b centred on t_b,

    v(t) = v_0 + sum_b (v_b - v_{b-1}) S((t - t_b + tau_b / 2) / tau_b),

so v is twice continuously differentiable, |v'| <= 15/8 |v_b - v_{b-1}| / tau_b, and the integral of v over a
switch equals that of the unsmoothed command (a turn segment of duration D at rate r turns by exactly r D).
With U the constant horizontal speed, the plan is psi = psi0 + int r, [x_dot, y_dot] = U [cos psi, sin psi],
z_dot = w_z, theta = -atan(w_z / U) (``pitch_on_path``; else 0). Positions are closed-form wherever r is
constant (as in MATH S1: one segment is exactly the paper's spiral) and Gauss-Legendre integrals inside the
switches of r. A plan that tabulates itself (a recorded track, :class:`uuvgrukf.sim.replay.TrackPlan`: a
``tabulate(t, pitch_on_path)`` method) gives its own grid, and may be ``kinematic``: the leader is then the plan
itself, its state set to the plan's at every step (both loops), not flown by its controller.
Shapes: per episode, schedules ``(S,)``; grids ``(E, T, 5)`` and ``(E, T)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GL_NODES, GL_WEIGHTS = np.polynomial.legendre.leggauss(24)  # exact to ~1e-16 on a switch's smooth integrand


@dataclass(frozen=True)
class Schedule:
    """A piecewise-constant command: ``values[0]`` from t = 0, ``values[b]`` from ``times[b]`` (b >= 1).

    ``ramps[b]`` is the smoothing duration centred on ``times[b]`` (``times[0]``, ``ramps[0]`` unused).
    """

    times: np.ndarray  # (S,) switch times [s], increasing; times[0] = 0
    values: np.ndarray  # (S,)
    ramps: np.ndarray  # (S,) [s] > 0 for b >= 1

    @classmethod
    def constant(cls, value: float) -> Schedule:
        return cls(np.zeros(1), np.array([float(value)]), np.zeros(1))

    def check(self, what: str) -> None:
        t, tau = self.times, self.ramps
        if not (t.shape == self.values.shape == tau.shape and t.ndim == 1 and t.size >= 1):
            raise ValueError(f"{what}: times, values and ramps must be 1-D of one length")
        if t.size > 1:
            start, end = t[1:] - tau[1:] / 2, t[1:] + tau[1:] / 2
            if np.any(tau[1:] <= 0) or start[0] < 0 or np.any(start[1:] < end[:-1]):
                raise ValueError(f"{what}: switches must have ramps > 0 that start after t = 0 and do not overlap")


def _smoothstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """S, its integral G, S' and S'' at x (S = 0 before 0, 1 after 1; G(x) = x - 1/2 after 1)."""
    c = np.clip(x, 0.0, 1.0)
    inside = (x > 0.0) & (x < 1.0)
    S = c**3 * (10.0 - 15.0 * c + 6.0 * c**2)
    G = np.where(x >= 1.0, x - 0.5, c**4 * (2.5 - 3.0 * c + c**2))
    dS = np.where(inside, 30.0 * c**2 * (1.0 - c) ** 2, 0.0)
    ddS = np.where(inside, 60.0 * c * (1.0 - c) * (1.0 - 2.0 * c), 0.0)
    return S, G, dS, ddS


def evaluate_schedule(s: Schedule, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(integral from 0, value, first and second derivative) of the smoothed schedule at times ``t``."""
    t = np.asarray(t, dtype=float)
    value = s.values[0] + np.zeros_like(t)
    integral = s.values[0] * t
    d1, d2 = np.zeros_like(t), np.zeros_like(t)
    for b in range(1, s.times.size):
        jump, tau = s.values[b] - s.values[b - 1], s.ramps[b]
        S, G, dS, ddS = _smoothstep((t - s.times[b] + tau / 2) / tau)
        value = value + jump * S
        integral = integral + jump * tau * G
        d1 = d1 + jump * dS / tau
        d2 = d2 + jump * ddS / tau**2
    return integral, value, d1, d2


def commanded(s: Schedule, t: np.ndarray) -> np.ndarray:
    """The unsmoothed command at ``t`` (what the mission plan says; for manoeuvre phases)."""
    idx = np.searchsorted(s.times, np.asarray(t, dtype=float), side="right") - 1
    return s.values[np.clip(idx, 0, s.values.size - 1)]


@dataclass(frozen=True)
class EpisodePlan:
    """One episode's plan: start pose, speed U, yaw-rate and dive-rate schedules."""

    speed: float
    x0: float
    y0: float
    z0: float
    psi0: float
    yaw: Schedule
    dive: Schedule


@dataclass(frozen=True)
class PlanGrid:
    """A batch of plans on the control grid t_k = k dt."""

    eta: np.ndarray  # (E, T, 5)
    eta_dot: np.ndarray  # (E, T, 5)
    eta_ddot: np.ndarray  # (E, T, 5)
    yaw_cmd: np.ndarray  # (E, T) commanded (unsmoothed) yaw rate
    dive_cmd: np.ndarray  # (E, T) commanded dive rate
    kinematic: np.ndarray | None = None  # (E,) bool: the leader IS the plan (a replay's mode=kinematic); None: none

    @property
    def size(self) -> int:
        return int(self.eta.shape[0])


def _positions(p: EpisodePlan, t: np.ndarray, psi_of) -> tuple[np.ndarray, np.ndarray]:
    """x, y at ``t``: closed form on pieces of constant yaw rate, quadrature inside the yaw switches."""
    U, yaw = p.speed, p.yaw
    edges = [0.0]
    for b in range(1, yaw.times.size):
        edges += [yaw.times[b] - yaw.ramps[b] / 2, yaw.times[b] + yaw.ramps[b] / 2]
    x, y = np.empty_like(t), np.empty_like(t)
    xp, yp, psip = p.x0, p.y0, p.psi0
    for i, start in enumerate(edges):
        end = edges[i + 1] if i + 1 < len(edges) else np.inf
        sel = (t >= start) & (t < end)
        ramp = i % 2 == 1
        b = (i + 1) // 2  # the segment whose value holds after this piece starts (constant pieces)

        def at(tt: np.ndarray, start=start, ramp=ramp, b=b, xp=xp, yp=yp, psip=psip):
            if ramp:  # x_p + int_start^tt U [cos psi, sin psi]
                half = (tt - start) / 2
                nodes = start + half[..., None] * (GL_NODES + 1.0)
                psi = psi_of(nodes)
                w = half[..., None] * GL_WEIGHTS
                return xp + U * (w * np.cos(psi)).sum(-1), yp + U * (w * np.sin(psi)).sum(-1)
            r = yaw.values[b]
            if r == 0.0:
                return xp + U * (tt - start) * np.cos(psip), yp + U * (tt - start) * np.sin(psip)
            rho = U / r  # signed turn radius, MATH S1
            psi = psi_of(tt)
            return xp + rho * (np.sin(psi) - np.sin(psip)), yp - rho * (np.cos(psi) - np.cos(psip))

        if sel.any():
            x[sel], y[sel] = at(t[sel])
        if np.isfinite(end):
            xe, ye = at(np.array([end]))
            xp, yp, psip = float(xe[0]), float(ye[0]), float(psi_of(np.array([end]))[0])
    return x, y


def plan_grid(plans: list[EpisodePlan], t: np.ndarray, pitch_on_path: bool = True) -> PlanGrid:
    """Every plan at every time of ``t`` ``(T,)``: eta, eta_dot, eta_ddot ``(E, T, 5)`` and the commands."""
    t = np.asarray(t, dtype=float)
    E, T = len(plans), t.size
    eta, eta_dot, eta_ddot = (np.empty((E, T, 5)) for _ in range(3))
    yaw_cmd, dive_cmd = np.empty((E, T)), np.empty((E, T))
    kinematic = np.zeros(E, dtype=bool)
    for e, p in enumerate(plans):
        tabulate = getattr(p, "tabulate", None)
        if tabulate is not None:  # a recorded track's window (uuvgrukf.sim.replay)
            eta[e], eta_dot[e], eta_ddot[e], yaw_cmd[e], dive_cmd[e] = tabulate(t, pitch_on_path)
            kinematic[e] = bool(getattr(p, "kinematic", False))
            continue
        p.yaw.check("yaw-rate schedule")
        p.dive.check("dive-rate schedule")
        U = p.speed
        r_int, r, r_dot, _ = evaluate_schedule(p.yaw, t)
        if p.yaw.times.size == 1:  # one segment: psi0 + r t, as MATH S1
            psi = p.psi0 + r[0] * t

            def psi_of(tt: np.ndarray, r0=r[0], psi0=p.psi0) -> np.ndarray:
                return psi0 + r0 * tt
        else:
            psi = p.psi0 + r_int

            def psi_of(tt: np.ndarray, sched=p.yaw, psi0=p.psi0) -> np.ndarray:
                return psi0 + evaluate_schedule(sched, tt)[0]
        w_int, w, w_dot, w_ddot = evaluate_schedule(p.dive, t)
        z = p.z0 + (w[0] * t if p.dive.times.size == 1 else w_int)
        x, y = _positions(p, t, psi_of)
        if pitch_on_path:
            q = U**2 + w**2
            theta = -np.arctan(w / U)
            theta_dot = -U * w_dot / q
            theta_ddot = -U * (w_ddot * q - 2.0 * w * w_dot**2) / q**2
        else:
            theta = theta_dot = theta_ddot = np.zeros_like(t)
        s, c = np.sin(psi), np.cos(psi)
        eta[e] = np.stack([x, y, z, theta, psi], -1)
        eta_dot[e] = np.stack([U * c, U * s, w, theta_dot, r], -1)
        eta_ddot[e] = np.stack([-U * r * s, U * r * c, w_dot, theta_ddot, r_dot], -1)
        yaw_cmd[e], dive_cmd[e] = commanded(p.yaw, t), commanded(p.dive, t)
    return PlanGrid(eta, eta_dot, eta_ddot, yaw_cmd, dive_cmd, kinematic if kinematic.any() else None)
