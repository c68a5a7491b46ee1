"""A recorded track as the leader's plan on the control grid (scenario=replay, issue 21).

The cleaned samples (:mod:`uuvgrukf.config.track`) are smoothed by a penalised quintic spline: uniform knots every
``smooth_s / 8`` and the coefficients minimising

    sum_i |p_i - f(t_i)|^2 + lambda int |f'''(t)|^2 dt,   lambda = rho h^6,  h = smooth_s / (2 pi),

rho the samples per second. Its transfer function is 1 / (1 + (omega h)^6): motion at the period ``smooth_s``
keeps half its amplitude, at twice that period 98 %, at half of it 1.5 %, so positioning noise and a log's
sampling are smoothed away while the manoeuvres stay. The fit is linear in the samples (the same settings give
the same smoother for any track), C^4 in time, so the plan's eta_ddot, the formation's feed-forward (A7) and the
yaw acceleration exist and are continuous; in a gap the spline is the smoothest bridge (a quintic). It is
evaluated at ``start_s + k dt``.

Attitude (``scenario.replay.attitude``): ``path`` (default) takes psi as the course of the smoothed path,
atan2(y_dot, x_dot), unwrapped, and theta = -atan(z_dot / U) with U the horizontal speed (0 with
``scenario.pitch_on_path=false``), their rates and accelerations in closed form from the spline's derivatives:
what the simulated vehicles (both plants) and the formation's Eq. 31 assume, a leader that moves along its heading.
``recorded`` takes the log's heading (and pitch where given) through the same smoother: a crabbing vehicle's
heading, with Eq. 31's slots in its heading frame. A recorded track has no commands: yaw_cmd and dive_cmd (the
manoeuvre phases' onsets) are its yaw rate and dive rate held in steps of ``YAW_STEP`` and ``DIVE_STEP`` with one
step of hysteresis, so that a turn or a dive reversal is a manoeuvre and steady flight's noise is not.
"""

from __future__ import annotations

import dataclasses
import functools
import glob
import hashlib
import math
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.interpolate import BSpline
from scipy.sparse.linalg import splu

from uuvgrukf.config.track import Track, load_track
from uuvgrukf.errors import UserError
from uuvgrukf.kernels.plan import EpisodePlan, Schedule

KNOTS_PER_PERIOD = 8  # knots per smooth_s
DEGREE = 5
YAW_STEP = 0.01  # [rad/s] the held yaw-rate command's step
DIVE_STEP = 0.05  # [m/s] the held dive-rate command's step
MIN_COURSE_SPEED_MPS = 0.05  # attitude=path: below this horizontal speed the course is not defined


def smoothing_spline(t: np.ndarray, values: np.ndarray, smooth_s: float) -> BSpline:
    """The penalised quintic spline through ``values`` ``(n, d)`` at times ``t`` ``(n,)`` (module docstring)."""
    h, delta = smooth_s / (2.0 * math.pi), smooth_s / KNOTS_PER_PERIOD
    t0, t1 = float(t[0]), float(t[-1])
    M = max(1, math.ceil((t1 - t0) / delta - 1e-9))
    knots = t0 + delta * np.arange(-DEGREE, M + DEGREE + 1)  # uniform: f''' = delta^-3 sum (D3 c)_i B_i,2
    m = knots.size - DEGREE - 1
    B = BSpline.design_matrix(t, knots, DEGREE)
    D3 = sparse.diags([-1.0, 3.0, -3.0, 1.0], [0, 1, 2, 3], shape=(m - 3, m))
    # the Gram matrix of the cardinal quadratic B-splines: int B_i,2 B_j,2 = delta (66, 26, 1) / 120 at |i-j| = 0, 1, 2
    G2 = sparse.diags(np.array([1.0, 26.0, 66.0, 26.0, 1.0]) * delta / 120.0, [-2, -1, 0, 1, 2], shape=(m - 3, m - 3))
    penalty = (D3.T @ G2 @ D3) / delta**6
    lam = t.size / (t1 - t0) * h**6
    A = (B.T @ B + lam * penalty).tocsc()
    coef = splu(A).solve(np.asarray(B.T @ values))
    return BSpline(knots, coef, DEGREE, extrapolate=False)


@dataclass(frozen=True, eq=False)
class TrackFit:
    """A track and its smoothing spline; columns x, y, z, then psi and theta where the attitude reads them."""

    track: Track
    spline: BSpline
    columns: tuple[str, ...]
    smooth_s: float
    attitude: str  # "path" | "recorded"
    key: str  # what defines the fit (the file's hash and every setting), for sharing a plan row


@functools.lru_cache(maxsize=32)
def _fit(track: Track, smooth_s: float, attitude: str, settings: tuple) -> TrackFit:
    cols, vals = ["x", "y", "z"], [track.xyz]
    if attitude == "recorded":
        for name in ("psi", "theta"):
            a = getattr(track, name)
            if a is not None:
                cols.append(name)
                vals.append(a[:, None])
    spline = smoothing_spline(track.t, np.concatenate(vals, -1), smooth_s)
    key = hashlib.sha256(repr((track.sha256, track.path, settings)).encode()).hexdigest()
    return TrackFit(track, spline, tuple(cols), smooth_s, attitude, key)


def fit_for(rc) -> TrackFit:
    """The fit of the track ``scenario.replay`` names (``rc``: a ReplayConfig)."""
    track = load_track(rc)
    settings = tuple(sorted((f.name, str(getattr(rc, f.name))) for f in dataclasses.fields(rc)
                            if f.name not in ("path", "mode", "start_s")))  # what reads, cleans and smooths
    return _fit(track, float(rc.smooth_s), rc.attitude.value, settings)


def held(rate: np.ndarray, step: float) -> np.ndarray:
    """``rate`` ``(T,)`` held at a multiple of ``step`` until it leaves it by more than one step."""
    out = np.empty_like(rate)
    c = round(float(rate[0]) / step) * step
    for k, r in enumerate(rate):
        if abs(r - c) > step:
            c = round(float(r) / step) * step
        out[k] = c
    return out


def _course(d: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """psi = atan2(y', x') unwrapped with its two derivatives, and the horizontal speed U, from the position's
    derivatives ``d[k]`` ``(T, 3)`` (k = 1, 2, 3)."""
    x1, y1 = d[1][:, 0], d[1][:, 1]
    x2, y2 = d[2][:, 0], d[2][:, 1]
    x3, y3 = d[3][:, 0], d[3][:, 1]
    b = x1 * x1 + y1 * y1
    a = x1 * y2 - y1 * x2
    a1, b1 = x1 * y3 - y1 * x3, 2.0 * (x1 * x2 + y1 * y2)
    return np.unwrap(np.arctan2(y1, x1)), a / b, (a1 * b - a * b1) / (b * b), np.sqrt(b)


def _path_pitch(d: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """theta = -atan(z' / U) (U = |(x', y')|) with its two derivatives, in closed form."""
    x1, y1, z1 = d[1].T
    x2, y2, z2 = d[2].T
    x3, y3, z3 = d[3].T
    s = np.hypot(x1, y1)
    b1 = 2.0 * (x1 * x2 + y1 * y2)
    b2 = 2.0 * (x2 * x2 + x1 * x3 + y2 * y2 + y1 * y3)
    s1 = b1 / (2.0 * s)
    s2 = (b2 / 2.0 - s1 * s1) / s
    N, D = z2 * s - z1 * s1, s * s + z1 * z1
    N1, D1 = z3 * s - z1 * s2, 2.0 * (s * s1 + z1 * z2)
    return -np.arctan2(z1, s), -N / D, -(N1 * D - N * D1) / (D * D)


@dataclass(frozen=True, eq=False)
class TrackPlan(EpisodePlan):
    """A leader plan that is a window of a recorded track (``speed``, the start pose: the window's first state;
    the schedules unused, constant 0). ``tabulate`` gives its grid; ``kinematic``: the leader is the plan."""

    fit: TrackFit | None = None
    offset_s: float = 0.0  # the window's start in the track [s]
    kinematic: bool = False

    def key(self) -> tuple:
        return ("track", self.fit.key, float(self.offset_s), bool(self.kinematic))

    def tabulate(self, t: np.ndarray, pitch_on_path: bool = True):
        """(eta, eta_dot, eta_ddot) ``(T, 5)`` and the held commands (yaw, dive) ``(T,)`` at times ``t``."""
        fit = self.fit
        tt = self.offset_s + np.asarray(t, float)
        d = [fit.spline(tt, nu) for nu in range(4)]  # (T, columns) each
        if np.isnan(d[0]).any():
            raise UserError(f"{fit.track.path}: the window from {self.offset_s:g} s for {t[-1]:g} s runs past the "
                            f"track's end ({fit.track.duration_s:.6g} s)")
        pos = [a[:, :3] for a in d]
        psi, r, r_dot, U = _course(pos)
        if fit.attitude == "path":
            slow = np.flatnonzero(U < MIN_COURSE_SPEED_MPS)
            if slow.size:
                t_slow = tt[slow[0]]
                row = int(fit.track.rows[np.argmin(np.abs(fit.track.t - t_slow))])
                raise UserError(
                    f"{fit.track.path}: row {row} (t = {t_slow:.6g} s): the smoothed track moves at "
                    f"{U[slow[0]]:.3g} m/s, too slowly for its course to give the heading (scenario.replay.attitude="
                    f"path needs {MIN_COURSE_SPEED_MPS} m/s); use scenario.replay.attitude=recorded (the log's "
                    f"heading) or cut the track (scenario.replay.start_s, scenario.duration_s)")
        else:
            i = fit.columns.index("psi")
            psi, r, r_dot = d[0][:, i], d[1][:, i], d[2][:, i]
        if fit.attitude == "recorded" and "theta" in fit.columns:
            i = fit.columns.index("theta")
            theta, q, q_dot = d[0][:, i], d[1][:, i], d[2][:, i]
        elif pitch_on_path:
            theta, q, q_dot = _path_pitch(pos)
        else:
            theta = q = q_dot = np.zeros_like(tt)
        eta = np.stack([pos[0][:, 0], pos[0][:, 1], pos[0][:, 2], theta, psi], -1)
        eta_dot = np.stack([pos[1][:, 0], pos[1][:, 1], pos[1][:, 2], q, r], -1)
        eta_ddot = np.stack([pos[2][:, 0], pos[2][:, 1], pos[2][:, 2], q_dot, r_dot], -1)
        return eta, eta_dot, eta_ddot, held(r, YAW_STEP), held(pos[1][:, 2], DIVE_STEP)


def window_plan(fit: TrackFit, offset_s: float, kinematic: bool, pitch_on_path: bool = True) -> TrackPlan:
    """The plan of the window of ``fit`` from ``offset_s``; its start pose and speed from the spline there."""
    eta, eta_dot, *_ = TrackPlan(0.0, 0.0, 0.0, 0.0, 0.0, Schedule.constant(0.0), Schedule.constant(0.0), fit=fit,
                                 offset_s=offset_s).tabulate(np.zeros(1), pitch_on_path)
    x0, y0, z0, _, psi0 = (float(v) for v in eta[0])
    speed = float(np.hypot(eta_dot[0, 0], eta_dot[0, 1]))
    return TrackPlan(speed, x0, y0, z0, psi0, Schedule.constant(0.0), Schedule.constant(0.0), fit=fit,
                     offset_s=float(offset_s), kinematic=kinematic)


def scenario_plan(s) -> TrackPlan:
    """The scenario's own replay (``s``: a ScenarioConfig with kind replay): its track from ``replay.start_s``."""
    return window_plan(fit_for(s.replay), s.replay.start_s, s.replay.mode.value == "kinematic", s.pitch_on_path)


def check_scenario(s) -> None:
    """Refuse, before anything runs, a scenario window the plan cannot be built for (too slow for its course)."""
    plan = scenario_plan(s)
    plan.tabulate(np.arange(s.n_steps) * s.dt, s.pitch_on_path)


def track_files(pattern: str) -> list[str]:
    """The files ``generate.tracks`` names (a glob), sorted; none is refused."""
    files = sorted(glob.glob(pattern, recursive=True))
    if not files:
        raise UserError(f"generate.tracks: no file matches {pattern!r}")
    return files


def drawn_window(s, rng: np.random.Generator, files: list[str] | None = None) -> TrackPlan:
    """A window of ``scenario.duration_s`` at a uniform start in one of ``files`` (default: the scenario's own
    track), the file drawn with probability proportional to the starts it offers, so every second of usable
    motion is equally likely; the tracks are read with ``scenario.replay``'s units and cleaning rules."""
    rc = s.replay
    files = files or [rc.path]
    fits = [fit_for(dataclasses.replace(rc, path=f)) for f in files]
    room = np.array([f.track.duration_s - s.duration_s for f in fits])
    short = np.flatnonzero(room < 0)
    if short.size:
        f = fits[short[0]].track
        raise UserError(f"{f.path}: {f.duration_s:.6g} s long, shorter than one window of scenario.duration_s = "
                        f"{s.duration_s:g} s (generate.tracks, or scenario.replay.path with evaluate.leader=drawn)")
    weights = np.maximum(room, 1e-9)
    i = int(rng.choice(len(fits), p=weights / weights.sum()))
    offset = float(rng.uniform(0.0, room[i]))
    return window_plan(fits[i], offset, rc.mode.value == "kinematic", s.pitch_on_path)


def replay_summary(cfg) -> dict | None:
    """What evaluate records of a replay in ``summary.json`` (``"replay"``): the file, its hash, the settings and
    every repair of the cleaning; None for the other scenario kinds."""
    s = cfg.scenario
    if s.kind.value != "replay":
        return None
    rc = s.replay
    return {**fit_for(rc).track.record(), "mode": rc.mode.value, "attitude": rc.attitude.value,
            "start_s": rc.start_s, "duration_s_run": s.duration_s, "smooth_s": rc.smooth_s,
            "max_gap_s": rc.max_gap_s, "max_speed_mps": rc.max_speed_mps, "jumps": rc.jumps.value,
            "jump_window_s": rc.jump_window_s, "latlon": rc.latlon, "angles": rc.angles.value}
