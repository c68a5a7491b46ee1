"""The one way a config check fails: :class:`UserError` with a message that names the key."""

from __future__ import annotations

from uuvgrukf.errors import UserError


def require(cond: bool, message: str) -> None:
    if not cond:
        raise UserError(message)


def require_range(key: str, r: list[float], lo: float | None = None) -> None:
    require(len(r) == 2 and r[0] <= r[1], f"{key}: expected a range [low, high] with low <= high, got {r}")
    if lo is not None:
        require(r[0] >= lo, f"{key}: values must be >= {lo}, got {r}")


def require_positive(group: object, prefix: str, names: tuple[str, ...]) -> None:
    for name in names:
        v = getattr(group, name)
        require(v > 0, f"{prefix}.{name} must be > 0, got {v}")
