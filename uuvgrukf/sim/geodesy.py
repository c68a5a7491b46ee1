"""Latitude and longitude to local metres and back: the tangent plane at a reference fix (WGS-84).

A fix (lat, lon) on the ellipsoid's surface is taken to Earth-centred, Earth-fixed coordinates and projected on
the plane tangent to the ellipsoid at the reference (lat0, lon0): x north, y east (the project's frame, x north,
y east, z down). Depth is not part of the projection (a vehicle's depth sensor measures it from the sea surface,
not from the plane, which falls d^2 / 2R below the surface at a distance d: 8 cm at 1 km), so the replay takes z
from the log's depth column. The inverse (:func:`from_plane`) is exact, not iterated: a point of the plane goes
along the plane's down axis to the ellipsoid (a quadratic), then to latitude by tan(lat) = z / ((1 - e^2) p) for a
point on the surface. The round trip is at the level of float64 rounding (about 1e-9 m at 10 km).
Shapes: any ``(...)``; angles in degrees at the API.
"""

from __future__ import annotations

import numpy as np

A = 6378137.0  # WGS-84 semi-major axis [m]
F = 1.0 / 298.257223563  # flattening
E2 = F * (2.0 - F)  # first eccentricity squared
B = A * (1.0 - F)  # semi-minor axis [m]


def _ecef(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """ECEF ``(..., 3)`` [m] of surface points (height 0) at geodetic ``lat``, ``lon`` [rad]."""
    s, c = np.sin(lat), np.cos(lat)
    n = A / np.sqrt(1.0 - E2 * s * s)  # prime-vertical radius of curvature
    return np.stack([n * c * np.cos(lon), n * c * np.sin(lon), n * (1.0 - E2) * s], -1)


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
    # q + s down on the ellipsoid (X^2 + Y^2) / A^2 + Z^2 / B^2 = 1: a quadratic a s^2 + b s + c = 0 in s
    w = np.array([1.0 / A**2, 1.0 / A**2, 1.0 / B**2])
    a = float((w * down * down).sum())
    b = 2.0 * (q * w * down).sum(-1)
    c = (q * q * w).sum(-1) - 1.0
    s = -2.0 * c / (b - np.sqrt(b * b - 4.0 * a * c))  # the root near 0 (b < 0: no cancellation)
    p = q + s[..., None] * down
    lat = np.arctan2(p[..., 2], (1.0 - E2) * np.hypot(p[..., 0], p[..., 1]))
    return np.degrees(lat), np.degrees(np.arctan2(p[..., 1], p[..., 0]))
