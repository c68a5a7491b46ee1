"""A recorded vehicle track from a CSV or Parquet log: read, units checked, cleaned (scenario=replay, issue 21).

It lives with the config because its refusals are the scenario's: the file named by ``scenario.replay.path`` is
read and checked, and ``scenario.duration_s: null`` becomes its length, when the config is loaded, before anything
runs (:class:`uuvgrukf.config.scenario.ScenarioConfig`); :mod:`uuvgrukf.sim.replay` resamples it into the plan.

Columns (README "A recorded leader"): ``t`` [s, or ISO 8601 / a Parquet timestamp], ``x`` north, ``y`` east,
``z`` down [m] (the project's frame), optional ``psi`` (heading from north) and ``theta`` (pitch, nose up
negative as in MATH S1) in ``scenario.replay.angles``; with ``scenario.replay.latlon=true`` instead ``lat``,
``lon`` [deg], ``depth`` [m, positive down] and optional ``heading``, ``pitch``, taken to the tangent plane at
the first usable fix (:func:`to_plane`). Other columns (``u``, a vehicle's own fields) are ignored.

Real logs are dirty. What cannot be used is refused with one line naming the file, the row (data rows counted
from 1, the header not counted; for a CSV the line too) and the column or key; what can is repaired, logged and
recorded in :attr:`Track.events` (``summary.json``'s ``"replay"``):

- a cell that is not a number, a time that is not a time: refused;
- a row with a missing value (empty, NaN) in a column the replay reads: dropped; the interval it leaves is a gap;
- a time that goes backwards: refused; a repeated time: dropped if the row repeats the previous one exactly, else
  refused (two different poses at one instant);
- an interval between usable samples longer than ``scenario.replay.max_gap_s``: refused; one longer than
  ``GAP_FACTOR`` times the median interval but within it: bridged (the smoother spans it);
- a sample interval faster than ``scenario.replay.max_speed_mps``: a spike (out and back in the next interval)
  is an outlier sample and dropped; otherwise a jump (a dead-reckoning fix): ``scenario.replay.jumps=smooth``
  spreads its excess over the velocity around it linearly over the ``jump_window_s`` before it (the drift the fix
  corrects accumulated there; never reaching back past the previous jump), ``refuse`` refuses it; a jump that
  cannot be spread below the speed limit is refused either way;
- angles: a column that disagrees with the path (its course for the heading, -atan(z_dot / U) for the pitch) by
  more than 45 degrees (median over the moving intervals) in the declared unit while the other unit agrees within
  22.5, a radian pitch beyond pi / 2, a radian heading beyond 2 pi on a track too still to compare: refused with
  the hint to set ``scenario.replay.angles``;
- latitude outside [-90, 90] or longitude outside [-180, 360] degrees, a depth above ``SURFACE_TOLERANCE_M``
  over the surface (a height column, z up?), fewer than ``MIN_SAMPLES`` usable rows: refused.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from uuvgrukf.errors import UserError

log = logging.getLogger("uuvgrukf")

GAP_FACTOR = 3.0  # an interval above this many median intervals is a gap (bridged, logged)
SURFACE_TOLERANCE_M = 1.0  # depths down to -this are a depth sensor's noise at the surface
MIN_SAMPLES = 8  # fewest usable rows a track needs (a quintic smoothing spline)
COURSE_SPEED_MPS = 0.1  # intervals slower than this do not take part in the angle-unit check
ANGLE_LIMITS = {"psi": 2 * math.pi + 1e-6, "theta": math.pi / 2 + 1e-6}  # |value| a radian column stays within
XY_COLUMNS = ("x", "y", "z")
LATLON_COLUMNS = ("lat", "lon", "depth")
ANGLE_COLUMNS = {"xy": {"psi": "psi", "theta": "theta"}, "latlon": {"psi": "heading", "theta": "pitch"}}


# -- latitude and longitude to local metres and back: the tangent plane at a reference fix (WGS-84) -------------
#
# A fix (lat, lon) on the ellipsoid's surface is taken to Earth-centred, Earth-fixed coordinates and projected on
# the plane tangent to the ellipsoid at the reference (lat0, lon0): x north, y east (the project's frame, x north,
# y east, z down). Depth is not part of the projection (a vehicle's depth sensor measures it from the sea surface,
# not from the plane, which falls d^2 / 2R below the surface at a distance d: 8 cm at 1 km), so the replay takes z
# from the log's depth column. The inverse (:func:`from_plane`) is exact, not iterated: a point of the plane goes
# along the plane's down axis to the ellipsoid (a quadratic), then to latitude by tan(lat) = z / ((1 - e^2) p) for a
# point on the surface. The round trip is at the level of float64 rounding (about 1e-9 m at 10 km).
# Shapes: any ``(...)``; angles in degrees at the API.

WGS84_A = 6378137.0  # semi-major axis [m]
WGS84_F = 1.0 / 298.257223563  # flattening
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
WGS84_B = WGS84_A * (1.0 - WGS84_F)  # semi-minor axis [m]


def _ecef(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """ECEF ``(..., 3)`` [m] of surface points (height 0) at geodetic ``lat``, ``lon`` [rad]."""
    s, c = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * s * s)  # prime-vertical radius of curvature
    return np.stack([n * c * np.cos(lon), n * c * np.sin(lon), n * (1.0 - WGS84_E2) * s], -1)


def _axes(lat0: float, lon0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """North, east and down unit vectors of the tangent plane at (lat0, lon0) [rad], in ECEF."""
    s, c, sl, cl = np.sin(lat0), np.cos(lat0), np.sin(lon0), np.cos(lon0)
    return (np.array([-s * cl, -s * sl, c]), np.array([-sl, cl, 0.0]), np.array([-c * cl, -c * sl, -s]))


def to_plane(lat_deg, lon_deg, lat0_deg: float, lon0_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(x north, y east) [m] on the tangent plane at (lat0, lon0) of the fixes (lat, lon) [deg]."""
    lat0, lon0 = np.radians(lat0_deg), np.radians(lon0_deg)
    north, east, _ = _axes(lat0, lon0)
    d = _ecef(np.radians(np.asarray(lat_deg, float)), np.radians(np.asarray(lon_deg, float))) - _ecef(lat0, lon0)
    return d @ north, d @ east


def from_plane(x, y, lat0_deg: float, lon0_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(lat, lon) [deg] of the surface points whose tangent-plane coordinates at (lat0, lon0) are (x, y) [m]."""
    lat0, lon0 = np.radians(lat0_deg), np.radians(lon0_deg)
    north, east, down = _axes(lat0, lon0)
    q = _ecef(lat0, lon0) + np.asarray(x, float)[..., None] * north + np.asarray(y, float)[..., None] * east
    # q + s down on the ellipsoid (X^2 + Y^2) / WGS84_A^2 + Z^2 / WGS84_B^2 = 1: a quadratic a s^2 + b s + c = 0 in s
    w = np.array([1.0 / WGS84_A**2, 1.0 / WGS84_A**2, 1.0 / WGS84_B**2])
    a = float((w * down * down).sum())
    b = 2.0 * (q * w * down).sum(-1)
    c = (q * q * w).sum(-1) - 1.0
    s = -2.0 * c / (b - np.sqrt(b * b - 4.0 * a * c))  # the root near 0 (b < 0: no cancellation)
    p = q + s[..., None] * down
    lat = np.arctan2(p[..., 2], (1.0 - WGS84_E2) * np.hypot(p[..., 0], p[..., 1]))
    return np.degrees(lat), np.degrees(np.arctan2(p[..., 1], p[..., 0]))


@dataclass(frozen=True, eq=False)
class Track:
    """The cleaned samples of one log: n usable rows, in time order. Shapes ``(n,)`` and ``(n, 3)``."""

    path: str
    sha256: str  # of the file's bytes
    t: np.ndarray  # [s] from the first usable row
    xyz: np.ndarray  # x north, y east, z down [m] (after the repairs)
    logged: np.ndarray  # the same samples' positions as logged, before any jump was smoothed [m]
    psi: np.ndarray | None  # [rad], unwrapped; None when the file has no heading
    theta: np.ndarray | None  # [rad]; None when the file has no pitch
    rows: np.ndarray  # the data row (from 1) of every sample
    origin: tuple[float, float] | None = None  # (lat0, lon0) [deg] of the tangent plane; None for x/y files
    events: tuple[dict, ...] = field(default=())  # what cleaning did, one dict per repair

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0])

    def record(self) -> dict:
        """What a run or a dataset records of the track: the file, its hash, the samples kept, the repairs."""
        return {"path": self.path, "sha256": self.sha256, "samples": int(self.t.size), "duration_s": self.duration_s,
                "origin_latlon": None if self.origin is None else list(self.origin), "events": list(self.events)}


def _where(path: str, row: int, csv: bool) -> str:
    return f"{path}: row {row}" + (f" (line {row + 1})" if csv else "")


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def load_track(rc) -> Track:
    """The cleaned track of ``scenario.replay`` (a :class:`~uuvgrukf.config.scenario.ReplayConfig`); read once
    per file version and settings (the config check, the plans and the report share it)."""
    if rc.path is None:
        raise UserError("scenario.replay.path: scenario=replay needs the recorded track, a CSV or Parquet file "
                        "(scenario.replay.path=PATH)")
    path = Path(rc.path)
    if not path.is_file():
        raise UserError(f"scenario.replay.path: no such file: {path}")
    st = path.stat()
    return _load(str(path), st.st_mtime_ns, st.st_size, bool(rc.latlon), rc.angles.value, rc.attitude.value,
                 float(rc.max_gap_s), float(rc.max_speed_mps), rc.jumps.value, float(rc.jump_window_s))


@functools.lru_cache(maxsize=32)
def _load(path: str, _mtime: int, _size: int, latlon: bool, angles: str, attitude: str, max_gap_s: float,
          max_speed: float, jumps: str, window_s: float) -> Track:
    p = Path(path)
    csv = p.suffix.lower() == ".csv"
    frame = _read(p, csv)
    kind = "latlon" if latlon else "xy"
    pos = LATLON_COLUMNS if latlon else XY_COLUMNS
    names = ANGLE_COLUMNS[kind]
    need = ["t", *pos] + ([names["psi"]] if attitude == "recorded" else [])
    missing = [c for c in need if c not in frame.columns]
    if missing:
        why = " (scenario.replay.attitude=recorded reads the heading)" if names["psi"] in missing else ""
        other = " (scenario.replay.latlon=true expects lat, lon, depth)" if latlon else (
            " (scenario.replay.latlon=true reads lat, lon, depth)" if {"lat", "lon"} <= set(frame.columns) else "")
        raise UserError(f"{path}: no column {missing[0]!r}{why}{other}; the file has: "
                        f"{', '.join(map(str, frame.columns))}")
    used = need + [names[a] for a in ("psi", "theta") if names[a] in frame.columns and names[a] not in need]
    events: list[dict] = []
    t_raw = _times(frame["t"], path, csv)
    values = {c: _numbers(frame[c], c, path, csv) for c in used if c != "t"}
    rows = np.arange(1, len(frame) + 1)
    ok = np.isfinite(t_raw) & np.all([np.isfinite(v) for v in values.values()], axis=0)
    if not ok.all():
        dropped = rows[~ok]
        events.append({"kind": "missing_values", "action": "dropped", "count": int(dropped.size),
                       "rows": dropped[:20].tolist()})
        log.warning("replay: %s: dropped %d rows with a missing value (rows %s%s); the intervals they leave are "
                    "gaps", path, dropped.size, ", ".join(map(str, dropped[:5])), " ..." if dropped.size > 5 else "")
    t_raw, rows = t_raw[ok], rows[ok]
    values = {c: v[ok] for c, v in values.items()}
    if t_raw.size < MIN_SAMPLES:
        raise UserError(f"{path}: {t_raw.size} usable rows (at least {MIN_SAMPLES} needed; rows with a missing value "
                        f"in {', '.join(used)} are not usable)")
    keep = _order(t_raw, np.stack([values[c] for c in used if c != "t"], -1), rows, path, csv, events)
    t_raw, rows = t_raw[keep], rows[keep]
    values = {c: v[keep] for c, v in values.items()}
    origin = None
    if latlon:
        for c, lim in (("lat", (-90.0, 90.0)), ("lon", (-180.0, 360.0))):
            bad = np.flatnonzero((values[c] < lim[0]) | (values[c] > lim[1]))
            if bad.size:
                raise UserError(f"{_where(path, rows[bad[0]], csv)}, {c}: {values[c][bad[0]]:g} is not a {c} in "
                                f"degrees ({lim[0]:g} .. {lim[1]:g})")
        origin = (float(values["lat"][0]), float(values["lon"][0]))
        x, y = to_plane(values["lat"], values["lon"], *origin)
        xyz = np.stack([x, y, values["depth"]], -1)
    else:
        xyz = np.stack([values[c] for c in XY_COLUMNS], -1)
    zkey = pos[2]
    above = np.flatnonzero(xyz[:, 2] < -SURFACE_TOLERANCE_M)
    if above.size:
        raise UserError(f"{_where(path, rows[above[0]], csv)}, {zkey}: {xyz[above[0], 2]:g} m is above the surface "
                        f"({zkey} is the depth, positive down; a height column, z up, must be negated)")
    t = t_raw - t_raw[0]
    _gaps(t, rows, path, csv, max_gap_s, events)
    t, xyz, logged, rows, keep = _jumps(t, xyz, rows, path, csv, pos, max_speed, jumps, window_s, events)
    angles_rad = {}
    for a in ("psi", "theta"):
        col = names[a]
        if col in values:
            angles_rad[a] = _angle(values[col][keep], a, col, angles, t, xyz, rows, path, csv)
    psi = np.unwrap(angles_rad["psi"]) if "psi" in angles_rad else None
    return Track(path=path, sha256=file_sha256(p), t=t, xyz=xyz, logged=logged, psi=psi, theta=angles_rad.get("theta"),
                 rows=rows, origin=origin, events=tuple(events))


def _read(p: Path, csv: bool) -> pd.DataFrame:
    suffix = p.suffix.lower()
    try:
        if csv:
            return pd.read_csv(p)
        if suffix in (".parquet", ".pq"):
            return pd.read_parquet(p)
    except Exception as exc:  # pandas' and pyarrow's parse errors: the file's fault, said in one line
        kind = "CSV" if csv else "Parquet"
        text = " ".join(str(exc).split())
        raise UserError(f"{p}: not a readable {kind} file: {text}") from None
    raise UserError(f"scenario.replay.path: {p}: expected a .csv or .parquet file")


def _numbers(col: pd.Series, name: str, path: str, csv: bool) -> np.ndarray:
    """A column as float64; a cell that is present but no number is refused."""
    out = pd.to_numeric(col, errors="coerce").to_numpy(float)
    bad = np.flatnonzero(np.isnan(out) & col.notna().to_numpy())
    if bad.size:
        raise UserError(f"{_where(path, bad[0] + 1, csv)}, {name}: {col.iloc[bad[0]]!r} is not a number")
    return out


def _times(col: pd.Series, path: str, csv: bool) -> np.ndarray:
    """Seconds (the file's origin): numbers as they are, ISO 8601 strings and timestamps as seconds since 1970."""
    if pd.api.types.is_datetime64_any_dtype(col):
        out = (col - pd.Timestamp(0, tz=getattr(col.dt, "tz", None))).dt.total_seconds().to_numpy(float)
        return out
    if pd.api.types.is_numeric_dtype(col):
        return col.to_numpy(float)
    numbers = pd.to_numeric(col, errors="coerce")
    if numbers.notna().sum() == col.notna().sum():
        return numbers.to_numpy(float)
    stamps = pd.to_datetime(col, errors="coerce", utc=True, format="ISO8601")
    bad = np.flatnonzero(stamps.isna().to_numpy() & col.notna().to_numpy())
    if bad.size:
        raise UserError(f"{_where(path, bad[0] + 1, csv)}, t: {col.iloc[bad[0]]!r} is not a time (seconds, or ISO "
                        f"8601 like 2024-05-01T12:00:00Z)")
    return (stamps - pd.Timestamp(0, tz="UTC")).dt.total_seconds().to_numpy(float)


def _order(t: np.ndarray, v: np.ndarray, rows: np.ndarray, path: str, csv: bool, events: list[dict]) -> np.ndarray:
    """The rows kept: time must not go backwards; a repeated time is dropped if its row repeats the last one."""
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = back[0] + 1
        raise UserError(f"{_where(path, rows[i], csv)}, t: time goes backwards (t = {t[i]:.10g} after {t[i - 1]:.10g} "
                        f"in row {rows[i - 1]}); sort the log by time or cut it there")
    same = np.flatnonzero(dt == 0) + 1
    differ = [i for i in same if not np.array_equal(v[i], v[i - 1])]
    if differ:
        i = differ[0]
        raise UserError(f"{_where(path, rows[i], csv)}, t: a second sample at t = {t[i]:.10g} with a different pose "
                        f"from row {rows[i - 1]}; keep one of them")
    keep = np.ones(t.size, bool)
    if same.size:
        keep[same] = False
        events.append({"kind": "duplicates", "action": "dropped", "count": int(same.size),
                       "rows": rows[same][:20].tolist()})
        log.warning("replay: %s: dropped %d rows that repeat the row before (rows %s%s)", path, same.size,
                    ", ".join(map(str, rows[same][:5])), " ..." if same.size > 5 else "")
    return keep


def _gaps(t: np.ndarray, rows: np.ndarray, path: str, csv: bool, max_gap_s: float, events: list[dict]) -> None:
    """Refuse an interval over max_gap_s; log and record the bridged ones (over GAP_FACTOR median intervals)."""
    dt = np.diff(t)
    over = np.flatnonzero(dt > max_gap_s)
    if over.size:
        i = over[0] + 1
        raise UserError(f"{_where(path, rows[i], csv)}, t: a gap of {dt[i - 1]:.6g} s after row {rows[i - 1]} (t = "
                        f"{t[i - 1]:.6g} s) exceeds scenario.replay.max_gap_s = {max_gap_s:g} s (rows with a missing "
                        f"value count as missing); raise scenario.replay.max_gap_s to bridge it, or cut the track")
    typical = float(np.median(dt))
    for j in np.flatnonzero(dt > GAP_FACTOR * typical):
        events.append({"kind": "gap", "action": "bridged", "row": int(rows[j + 1]), "t_s": float(t[j]),
                       "gap_s": float(dt[j])})
        log.warning("replay: %s: bridged a gap of %.4g s between rows %d and %d (from t = %.6g s; samples every "
                    "%.3g s)", path, dt[j], rows[j], rows[j + 1], t[j], typical)


def _jumps(t, xyz, rows, path, csv, pos, max_speed, policy, window_s, events):
    """Drop outlier samples and smooth (or refuse) the jumps; (t, xyz, xyz as logged, rows, the kept indices of
    the input)."""
    keep = np.arange(t.size)
    logged, xyz = xyz, xyz.copy()
    previous_jump = -math.inf  # a smoothing window never reaches back past the previous jump
    key = ", ".join(pos)
    for _ in range(t.size):
        dp = np.diff(xyz, axis=0)
        dt = np.diff(t)
        speed = np.linalg.norm(dp, axis=-1) / dt
        fast = np.flatnonzero(speed > max_speed)
        if not fast.size:
            break
        j = fast[0]  # the interval between samples j and j + 1
        where = f"{_where(path, rows[j + 1], csv)}, {key}"
        if (j + 1 < dp.shape[0] and speed[j + 1] > max_speed
                and np.linalg.norm(dp[j] + dp[j + 1]) < 0.5 * np.linalg.norm(dp[j])):
            events.append({"kind": "outlier", "action": "dropped", "row": int(rows[j + 1]), "t_s": float(t[j + 1]),
                           "offset_m": float(np.linalg.norm(dp[j]))})
            log.warning("replay: %s: dropped an outlier sample %.4g m off the track (row %d, t = %.6g s)", path,
                        np.linalg.norm(dp[j]), rows[j + 1], t[j + 1])
            t, xyz, logged, rows, keep = (np.delete(a, j + 1, axis=0) for a in (t, xyz, logged, rows, keep))
            continue
        if policy == "refuse":
            raise UserError(f"{where}: a jump of {np.linalg.norm(dp[j]):.4g} m in {dt[j]:.4g} s ({speed[j]:.4g} m/s) "
                            f"exceeds scenario.replay.max_speed_mps = {max_speed:g} (scenario.replay.jumps=refuse; "
                            f"smooth spreads it over scenario.replay.jump_window_s)")
        around = [dp[i] / dt[i] for i in (j - 1, j + 1) if 0 <= i < dp.shape[0] and speed[i] <= max_speed]
        v_hat = np.mean(around, axis=0) if around else np.zeros(3)
        excess = dp[j] - v_hat * dt[j]
        start = max(t[j + 1] - window_s, previous_jump, t[0])
        span = t[j + 1] - start
        inside = (t > start) & (np.arange(t.size) <= j)
        xyz[inside] += excess * ((t[inside] - start) / span)[:, None]
        added = np.linalg.norm(excess) / span
        speed_after = np.linalg.norm(np.diff(xyz, axis=0), axis=-1) / dt
        lo = int(np.searchsorted(t, start))
        if (speed_after[max(lo - 1, 0): j + 1] > max_speed).any():
            raise UserError(f"{where}: a jump of {np.linalg.norm(excess):.4g} m cannot be smoothed below "
                            f"scenario.replay.max_speed_mps = {max_speed:g} over the {span:.4g} s before it "
                            f"(scenario.replay.jump_window_s = {window_s:g}, back to the previous jump or the start): "
                            f"widen the window, or cut the track")
        events.append({"kind": "jump", "action": "smoothed", "row": int(rows[j + 1]), "t_s": float(t[j + 1]),
                       "jump_m": float(np.linalg.norm(excess)), "implied_speed_mps": float(speed[j]),
                       "window_s": float(span), "added_speed_mps": float(added)})
        log.warning("replay: %s: smoothed a jump of %.4g m (%.4g m/s > scenario.replay.max_speed_mps = %g) at row %d "
                    "(t = %.6g s) over the %.4g s before it (+%.3g m/s)", path, np.linalg.norm(excess), speed[j],
                    max_speed, rows[j + 1], t[j + 1], span, added)
        previous_jump = t[j + 1]
    return t, xyz, logged, rows, keep


def _angle(raw, what, col, unit, t, xyz, rows, path, csv) -> np.ndarray:
    """An angle column in radians, its unit checked against the path in the declared unit and the other (the
    course for the heading, -atan(z_dot / U) for the pitch); where the track is too still for that, by the range
    of a radian column (a pitch always: |theta| <= pi / 2)."""
    declared, other = (raw, np.radians(raw)) if unit == "rad" else (np.radians(raw), raw)
    d = np.diff(xyz, axis=0)
    dt = np.diff(t)
    h = np.hypot(d[:, 0], d[:, 1])
    moving = h / dt > COURSE_SPEED_MPS
    if unit == "rad" and (what == "theta" or moving.sum() < 5):  # an unwrapped heading may pass 2 pi
        out = np.abs(raw) > ANGLE_LIMITS[what]
        if out.any():
            i = int(np.flatnonzero(out)[0])
            raise UserError(f"{_where(path, rows[i], csv)}, {col}: {raw[i]:g} is out of range for radians "
                            f"(|{col}| <= {'2 pi' if what == 'psi' else 'pi/2'}): the column looks like degrees; "
                            f"set scenario.replay.angles=deg")
    if moving.sum() < 5:
        return declared
    ref = np.arctan2(d[:, 1], d[:, 0]) if what == "psi" else -np.arctan2(d[:, 2], h)
    if what == "theta" and np.abs(ref[moving]).max() < math.radians(5):
        return declared  # a level track: pitch has nothing to be compared with

    def misfit(a: np.ndarray) -> np.ndarray:
        mid = np.angle(np.exp(1j * a[:-1]) + np.exp(1j * a[1:]))  # the interval's mean angle
        return np.abs(np.angle(np.exp(1j * (mid - ref))))[moving]

    if np.median(misfit(declared)) > math.pi / 4 and np.median(misfit(other)) < math.pi / 8:
        i = int(np.flatnonzero(moving)[np.argmax(misfit(declared) > math.pi / 4)]) + 1
        now, then = ("radians", "degrees") if unit == "rad" else ("degrees", "radians")
        raise UserError(f"{_where(path, rows[i], csv)}, {col}: read as {now} (scenario.replay.angles={unit}) it "
                        f"disagrees with the track's own {'course' if what == 'psi' else 'path angle'} by more "
                        f"than 45 degrees, read as {then} it agrees: set scenario.replay.angles="
                        f"{'deg' if unit == 'rad' else 'rad'}")
    return declared
