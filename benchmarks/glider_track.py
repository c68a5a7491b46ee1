"""A glider's mission log, as a real one looks (issue 21's demo track): ``python benchmarks/glider_track.py OUT.csv``.

The vehicle: a buoyancy glider on a sawtooth down to 100 m at 0.4 m/s through the water (0.36 m/s horizontal,
0.175 m/s vertical, a 26-degree glide path), slowing to 0.2 m/s horizontal at its inflections (a 15-s lag on the
vertical speed); it climbs to the surface (1 m) after every dive for a GPS fix, and after the first one turns at
0.01 rad/s from a heading of 30 to 120 degrees (a new waypoint); its autopilot lets the heading wander +-3 degrees
with an 80-s period; a current of 0.06 m/s east and 0.03 m/s north sets it off its heading. The log starts at 10 m
on the way down, after a fix at the surface (a segment of a longer mission).

The log is what the glider itself records every 4 s: its **dead-reckoned** position (integrated from a compass with
a 2-degree bias and 1 degree of noise, a flight-model speed 4 % high and the depth-averaged current it knows: half
the true one before its first fix, then what each fix taught it), reset to the GPS fix (1.5 m of noise) when it
surfaces, so the position **jumps** by the drift it had accumulated (15 m and 31 m with the default seed; the turn
makes what it learnt of its own biases wrong for the new heading); depth from its pressure sensor (5 cm noise),
heading and pitch in degrees, times as ISO 8601 stamps. And the glitches of a real log: three lost records (empty
cells), a record written twice, a 20-s logging stall, and one bad GPS fix 40 m off at the last surfacing. Positions
are written as lat, lon on WGS-84 (the tangent plane at the mission's start off Cape Cod,
:func:`uuvgrukf.config.track.from_plane`): replay it with ``scenario.replay.latlon=true
scenario.replay.angles=deg``.

Beside it, ``OUT_truth.csv`` holds where the glider really was (t in seconds, x north, y east, z down [m]), to
compare the cleaned and smoothed replay with.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pandas as pd

from uuvgrukf.config.track import from_plane

ORIGIN = (41.45, -70.55)  # [deg] the mission's start
START = pd.Timestamp("2024-06-01T12:00:00Z")
DT_SIM, DT_LOG = 0.5, 4.0  # [s]
SPEED_H, SPEED_V = 0.36, 0.175  # [m/s] horizontal and vertical through the water on a glide
INFLECTION_SPEED_H = 0.2  # [m/s] at an inflection
DEPTH_TOP, DEPTH_BOTTOM, DEPTH_SURFACE = 10.0, 100.0, 1.0  # [m] inflection depths
DIVES_BEFORE_FIX = 1  # the climb after this many dives goes to the surface
SURFACE_FIX_M = 2.0  # a GPS fix when shallower than this
VERTICAL_LAG_S = 15.0
CURRENT = np.array([0.03, 0.06])  # [m/s] north, east
HEADINGS_DEG = (30.0, 120.0)  # before and after the surfacing
CURRENT_KNOWN = 0.5  # the glider's estimate of the current before its first fix, as a fraction of it
TURN_RATE = 0.01  # [rad/s]
COMPASS_BIAS_DEG, COMPASS_NOISE_DEG, SPEED_BIAS = 2.0, 1.0, 1.04
GPS_NOISE_M, DEPTH_NOISE_M, LOG_NOISE_M = 1.5, 0.05, 0.1


def simulate(duration_s: float, seed: int) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(the glider's own log, its true track), both every DT_LOG s."""
    rng = np.random.default_rng(seed)
    n = round(duration_s / DT_SIM) + 1
    true = np.zeros((n, 3))
    dr = np.zeros((n, 2))  # its dead-reckoned north, east
    psi_true, psi_log, pitch = np.zeros(n), np.zeros(n), np.zeros(n)
    z, w, diving, dives = DEPTH_TOP, SPEED_V, True, 0
    heading = math.radians(HEADINGS_DEG[0])
    target = heading
    current_est = CURRENT_KNOWN * CURRENT
    p, q = np.zeros(2), np.zeros(2)  # true and dead-reckoned horizontal position
    last_fix_t, at_surface, surfacings = 0.0, False, 0
    for k in range(n):
        t = k * DT_SIM
        top = DEPTH_SURFACE if dives % (DIVES_BEFORE_FIX + 1) == DIVES_BEFORE_FIX else DEPTH_TOP
        if diving and z >= DEPTH_BOTTOM:
            diving, dives = False, dives + 1
        elif not diving and z <= top:
            diving = True
            dives += top == DEPTH_SURFACE  # the surfacing counts as a dive of its own, so the next top is 10 m
        w += DT_SIM * ((SPEED_V if diving else -SPEED_V) - w) / VERTICAL_LAG_S
        u = INFLECTION_SPEED_H + (SPEED_H - INFLECTION_SPEED_H) * min(1.0, abs(w) / SPEED_V)
        heading += float(np.clip(target - heading, -TURN_RATE * DT_SIM, TURN_RATE * DT_SIM))
        psi = heading + math.radians(3.0) * math.sin(2 * math.pi * t / 80.0)
        compass = psi + math.radians(COMPASS_BIAS_DEG) + math.radians(COMPASS_NOISE_DEG) * rng.normal()
        true[k], dr[k] = (*p, z), q
        psi_true[k], psi_log[k], pitch[k] = psi, compass, -math.atan2(w, u) - math.copysign(math.radians(3.0), w)
        if z < SURFACE_FIX_M and not at_surface:  # a GPS fix: the dead reckoning jumps to it
            fix = p + rng.normal(0.0, GPS_NOISE_M, 2)
            current_est = current_est + (fix - q) / max(t - last_fix_t, 1.0)  # the drift it just learnt
            q, last_fix_t = fix.copy(), t
            surfacings += 1
            if surfacings == 1:
                target = math.radians(HEADINGS_DEG[1])
        at_surface = z < SURFACE_FIX_M
        p = p + DT_SIM * (u * np.array([math.cos(psi), math.sin(psi)]) + CURRENT)
        q = q + DT_SIM * (SPEED_BIAS * u * np.array([math.cos(compass), math.sin(compass)]) + current_est)
        z += DT_SIM * w
    step = round(DT_LOG / DT_SIM)
    t = np.arange(n)[::step] * DT_SIM
    sel = slice(None, None, step)
    north = dr[sel, 0] + rng.normal(0.0, LOG_NOISE_M, t.size)
    east = dr[sel, 1] + rng.normal(0.0, LOG_NOISE_M, t.size)
    lat, lon = from_plane(north, east, *ORIGIN)
    log = pd.DataFrame({
        "t": (START + pd.to_timedelta(t, unit="s")).strftime("%Y-%m-%dT%H:%M:%S.%fZ"),
        "lat": lat, "lon": lon, "depth": true[sel, 2] + rng.normal(0.0, DEPTH_NOISE_M, t.size),
        "heading": np.degrees(psi_log[sel]) % 360.0, "pitch": np.degrees(pitch[sel]),
        "u": SPEED_H,  # a field the replay ignores, as a real log has many
    })
    truth = pd.DataFrame({"t": t, "x": true[sel, 0], "y": true[sel, 1], "z": true[sel, 2],
                          "psi": psi_true[sel]})
    return _glitches(log, rng), truth


def _glitches(log: pd.DataFrame, rng: np.random.Generator) -> pd.DataFrame:
    """Three lost records, one written twice, a 20-s stall, one bad GPS fix (the surfacing's last record)."""
    log = log.copy()
    n = len(log)
    log.loc[[n // 5, n // 5 + 1, n // 5 + 2], ["lat", "lon"]] = np.nan
    stall = 2 * n // 5
    log = log.drop(index=range(stall, stall + 4))  # 4 records missing: 20 s between the neighbours
    bad = int(np.flatnonzero(log["depth"].to_numpy() < SURFACE_FIX_M)[-1])  # the last record at the surface
    log.iloc[bad, log.columns.get_loc("lat")] += 40.0 / 111_000.0  # 40 m north, one record
    twice = 3 * n // 5
    log = pd.concat([log.iloc[:twice], log.iloc[twice - 1:twice], log.iloc[twice:]], ignore_index=True)
    return log


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="the log to write (CSV); OUT_truth.csv beside it")
    ap.add_argument("--duration", type=float, default=3600.0, help="mission length [s]")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    log, truth = simulate(args.duration, args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    log.to_csv(args.out, index=False)
    truth_path = args.out.with_name(args.out.stem + "_truth.csv")
    truth.to_csv(truth_path, index=False)
    print(f"{args.out}: {len(log)} records over {args.duration:g} s; {truth_path}: the true track")


if __name__ == "__main__":
    main()
