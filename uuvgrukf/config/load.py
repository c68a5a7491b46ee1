"""dict -> typed config, with errors that name the key, and back (DESIGN §10).

The CLI composes the config with Hydra, turns it into a plain dict and calls :func:`load`; nothing below the CLI
sees a ``DictConfig``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import math
import types
import typing
from typing import Any

from uuvgrukf.config.checks import validate
from uuvgrukf.config.groups import Config
from uuvgrukf.errors import UserError


def _convert(tp: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        for a in args[:-1]:  # float | str: the first type the value converts to
            with contextlib.suppress(UserError):
                return _convert(a, value, key)
        return _convert(args[-1], value, key)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise UserError(f"{key}: expected a group of keys, got {value!r}")
        return _build(tp, value, key)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            choices = ", ".join(m.value for m in tp)
            raise UserError(f"{key}: unknown value {value!r} (choose one of: {choices})") from None
    if origin is list:
        if not isinstance(value, list | tuple):
            raise UserError(f"{key}: expected a list, got {value!r}")
        (item,) = typing.get_args(tp)
        return [_convert(item, v, f"{key}[{i}]") for i, v in enumerate(value)]
    if tp is bool:
        if not isinstance(value, bool):
            raise UserError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise UserError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise UserError(f"{key}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise UserError(f"{key}: expected a finite number, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise UserError(f"{key}: expected a string, got {value!r}")
        return value
    raise TypeError(f"unsupported config type {tp!r} at {key}")  # a programming error, not user input


def _build(cls: type, data: dict, prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise UserError(f"unknown config key {where}{unknown[0]}")
    kwargs = {n: _convert(hints[n], data[n], f"{prefix}.{n}" if prefix else n) for n in names if n in data}
    return cls(**kwargs)


def load(data: dict) -> Config:
    """Build and validate a :class:`Config` from a plain (resolved) dict. Raises :class:`UserError`."""
    data = {k: v for k, v in data.items() if k not in ("hydra", "debug", "experiment")}
    cfg = _build(Config, data, "")
    validate(cfg)
    return cfg


def to_dict(cfg: Any) -> dict:
    """Plain, YAML-safe dict of a config dataclass (enums as their values)."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, enum.Enum):
            return v.value
        if isinstance(v, list | tuple):
            return [plain(x) for x in v]
        return v

    return plain(cfg)
