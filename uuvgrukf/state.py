"""The leader state layout, written once (DESIGN §5, MATH §6).

A leader state is X = [eta; eta_dot] = [x, y, z, theta, psi, x_dot, y_dot, z_dot, theta_dot, psi_dot] (psi
unwrapped). Its ten components fall into four groups (position, angle, speed, rate); config values given per
group (Q, R, noise std, floors) expand to one value per component with :func:`expand_groups`.
"""

from __future__ import annotations

import numpy as np

ETA = ("x", "y", "z", "theta", "psi")
ETA_DOT = tuple(f"{c}_dot" for c in ETA)
NU = ("u", "v", "w", "q", "r")  # body-frame velocities [surge, sway, heave, pitch rate, yaw rate]
STATE = ETA + ETA_DOT
N_STATE = len(STATE)

GROUPS = ("position", "angle", "speed", "rate")
GROUP_SIZES = (3, 2, 3, 2)
GROUP_OF = sum(((g,) * n for g, n in zip(GROUPS, GROUP_SIZES, strict=True)), ())  # group of each component
POSITIONS, ANGLES, SPEEDS, RATES = slice(0, 3), slice(3, 5), slice(5, 8), slice(8, 10)  # index ranges in X
ETA_ANGLES = slice(3, 5)  # theta, psi within eta (5 components)
GROUP_UNITS = {"position": "m", "angle": "rad", "speed": "m/s", "rate": "rad/s"}

UNITS = {
    "t": "s", "x": "m", "y": "m", "z": "m (down)", "theta": "rad", "psi": "rad (unwrapped)",
    "x_dot": "m/s", "y_dot": "m/s", "z_dot": "m/s", "theta_dot": "rad/s", "psi_dot": "rad/s",
    "u": "m/s", "v": "m/s", "w": "m/s", "q": "rad/s", "r": "rad/s",
}


def expand_groups(values) -> np.ndarray:
    """(position, angle, speed, rate) values -> one per state component, shape ``(10,)``."""
    values = np.asarray(values, dtype=float)
    if values.shape != (len(GROUPS),):
        raise ValueError(f"expected {len(GROUPS)} values (position, angle, speed, rate), got shape {values.shape}")
    return np.repeat(values, GROUP_SIZES)
