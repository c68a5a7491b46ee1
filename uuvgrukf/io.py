"""Atomic file writes and Parquet metadata helpers (stage layer only)."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from uuvgrukf.errors import UserError

META_PREFIX = "uuvgrukf."


def _temp_beside(path: Path, suffix: str) -> Path:
    """A new empty file next to ``path`` (its folder is created if missing); UserError if impossible."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    return Path(tmp)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds."""
    path = Path(path)
    tmp_path = _temp_beside(path, ".tmp")
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp_path, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise


def ensure_writable(path: str | os.PathLike) -> None:
    """Fail early, before long work, if ``path`` cannot be written."""
    _temp_beside(Path(path), ".probe").unlink()


def write_atomic(path: str | os.PathLike, writer: Callable[[Path], None]) -> Path:
    """Call ``writer(tmp)`` and rename ``tmp`` onto ``path``."""
    with atomic_path(path) as tmp:
        writer(tmp)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    return write_atomic(path, lambda p: p.write_text(text))


def write_json_atomic(path: str | os.PathLike, obj: object) -> Path:
    return write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=False, allow_nan=True) + "\n")


def encode_meta(meta: dict[str, object]) -> dict[bytes, bytes]:
    """Parquet key-value metadata: every value JSON-encoded under the ``uuvgrukf.`` prefix."""
    return {(META_PREFIX + k).encode(): json.dumps(v).encode() for k, v in meta.items()}


def decode_meta(raw: dict[bytes, bytes] | None) -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in (raw or {}).items():
        key = k.decode(errors="replace")
        if key.startswith(META_PREFIX):
            try:
                out[key[len(META_PREFIX):]] = json.loads(v)
            except ValueError:
                out[key[len(META_PREFIX):]] = v.decode(errors="replace")
    return out
