"""The simulation's time grid: every period must be a whole number of control steps (DESIGN §4, MATH §5).

One rule and one tolerance, used by the config checks and the kernels alike.
"""

from __future__ import annotations

REL_TOL = 1e-9  # |period / dt - round(period / dt)| <= REL_TOL * max(1, period / dt)


def steps_per(period_s: float, dt: float, what: str = "the period") -> int:
    """The number of control steps of ``dt`` in ``period_s``; ValueError (naming ``what``) unless it is a whole
    number >= 1."""
    if not dt > 0:
        raise ValueError(f"the control period dt must be > 0, got {dt}")
    if not period_s > 0:
        raise ValueError(f"{what} must be > 0 s, got {period_s}")
    ratio = period_s / dt
    m = round(ratio)
    if m < 1 or abs(ratio - m) > REL_TOL * max(1.0, ratio):
        raise ValueError(f"{what} {period_s} s must be an integer multiple of the control period dt = {dt} s")
    return m
