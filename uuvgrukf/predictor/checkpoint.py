"""GRU checkpoints (DESIGN §6): save, load and check against the config that asks for one.

A checkpoint rebuilds its own model: it stores the predictor config, the normaliser and R_gru beside the
weights. :func:`load_predictor` refuses a checkpoint trained with another predictor config, naming the key.

Beside the checkpoint ``X.pt`` (torch's format) :func:`save_checkpoint` writes its sidecar ``X.npz``: the same
content, the weights as float64 arrays and the rest as JSON, with the SHA-256 of the .pt's bytes.
:func:`load_predictor` reads the sidecar, without importing torch, when it belongs to the .pt on disk, and the .pt
with torch otherwise (no sidecar: an older checkpoint; a stale one, e.g. beside an older .pt copied over the newer;
an unreadable one). Either way the predictor holds a :class:`NumpyGRU` of the same float64 weights, so both give
the same bits. Torch is imported only to write a checkpoint or to read a .pt.
"""

from __future__ import annotations

import enum
import hashlib
import json
import logging
import math
from pathlib import Path

import numpy as np

from uuvgrukf.config import Features, GainKind, HistoryKind, PredictorConfig, PredictorTarget
from uuvgrukf.errors import UserError
from uuvgrukf.io import atomic_path
from uuvgrukf.predictor.features import Normaliser
from uuvgrukf.predictor.inference import ResidualGRU, TrainedGRU
from uuvgrukf.predictor.numpy_gru import NumpyGRU
from uuvgrukf.predictor.residual import N_IN
from uuvgrukf.state import N_STATE

log = logging.getLogger(__name__)

CHECKPOINT_KIND = "uuvgrukf-gru"
CHECKPOINT_VERSION = 2  # 2: float64 inference, the symmetric flag and the training ranges
SIDECAR_KIND = "uuvgrukf-gru-sidecar"
SIDECAR_VERSION = 1
_WEIGHT = "state_dict."  # the sidecar's array names: this prefix + the state-dict key


def save_checkpoint(path: str | Path, content: dict) -> Path:
    """Write ``content`` (weights, predictor config, normaliser, R_gru, provenance) atomically to ``path``, then
    its sidecar (:func:`write_sidecar`)."""
    import torch

    ckpt = {"kind": CHECKPOINT_KIND, "format_version": CHECKPOINT_VERSION, **content}
    with atomic_path(path) as tmp:
        torch.save(ckpt, tmp)
    write_sidecar(path, ckpt)
    return Path(path)


def sidecar_path(path: str | Path) -> Path:
    """The torch-free copy beside checkpoint ``path``: the same stem, ``.npz``."""
    path = Path(path)
    side = path.with_suffix(".npz")
    return side if side != path else path.with_name(path.name + ".npz")


def write_sidecar(path: str | Path, ckpt: dict | None = None) -> Path:
    """Write (atomically) the sidecar of the checkpoint at ``path``, whose content is ``ckpt`` (read from
    ``path`` with torch when None: how an older checkpoint gets one). Tied to the .pt by the SHA-256 of its
    bytes: written after the .pt, so a crash in between leaves a sidecar that the loader ignores."""
    path = Path(path)
    if ckpt is None:
        ckpt = _read_torch(path)
        _check_kind(path, ckpt)
    header = {"kind": SIDECAR_KIND, "version": SIDECAR_VERSION, "checkpoint_sha256": _sha256(path)}
    rest = json.dumps({k: v for k, v in ckpt.items() if k != "state_dict"}, default=_plain)
    weights = {_WEIGHT + k: np.asarray(v, dtype=np.float64) for k, v in ckpt["state_dict"].items()}
    side = sidecar_path(path)
    with atomic_path(side) as tmp, open(tmp, "wb") as f:  # a file object: np.savez would append .npz to a name
        np.savez(f, header=np.array(json.dumps(header)), content=np.array(rest), **weights)
    return side


def _plain(v: object) -> object:
    """JSON for what a checkpoint holds beside its weights (a tensor or an array: its list)."""
    if hasattr(v, "tolist"):
        return v.tolist()
    raise TypeError(f"a checkpoint value of type {type(v).__name__} has no JSON form")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _read_sidecar(path: Path) -> dict | None:
    """The checkpoint's content from its sidecar (weights as float64 arrays), or None when there is none or it
    does not belong to the bytes of ``path`` (then the caller reads ``path`` with torch)."""
    side = sidecar_path(path)
    if not side.is_file():
        return None
    try:
        with np.load(side, allow_pickle=False) as z:
            header = json.loads(z["header"].item())
            if (header.get("kind"), header.get("version")) != (SIDECAR_KIND, SIDECAR_VERSION):
                reason = f"sidecar kind {header.get('kind')} version {header.get('version')}"
            elif header.get("checkpoint_sha256") != _sha256(path):
                reason = "written for another checkpoint (SHA-256 differs)"
            else:
                ckpt = json.loads(z["content"].item())
                ckpt["state_dict"] = {k[len(_WEIGHT):]: z[k] for k in z.files if k.startswith(_WEIGHT)}
                return ckpt
    except Exception as exc:  # zipfile, numpy and json raise many types for a truncated or foreign file
        reason = f"unreadable: {exc}"
    log.warning("ignoring %s (%s); loading %s with torch", side, reason, path)
    return None


def _read_torch(path: Path) -> dict:
    import torch

    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a truncated or foreign file
        raise UserError(f"{path}: not a readable checkpoint (truncated or corrupt?): {exc}") from None


def _check_kind(path: Path, ckpt: object) -> None:
    if not isinstance(ckpt, dict) or ckpt.get("kind") != CHECKPOINT_KIND:
        raise UserError(f"{path}: not a uuvgrukf GRU checkpoint")
    if ckpt.get("format_version") != CHECKPOINT_VERSION:
        raise UserError(
            f"{path}: checkpoint format {ckpt.get('format_version')} is not supported (expected "
            f"{CHECKPOINT_VERSION}); retrain with `uuvgrukf train`"
        )


def _show(v: object) -> object:
    """A value as it is written on the command line."""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, list):
        return "[" + ",".join(str(x) for x in v) + "]"
    return v.value if isinstance(v, enum.Enum) else v


COMPARED = ("target", "history", "features", "window", "hidden", "layers", "sample_period_s", "symmetric",
            "horizons_s", "variance")


def _same(have: object, want: object) -> bool:
    if isinstance(have, float):
        return math.isclose(have, want)
    if isinstance(have, list):
        return len(have) == len(want) and all(math.isclose(a, b) for a, b in zip(have, want, strict=True))
    return have == want


def load_predictor(path: str | Path, predictor_cfg: PredictorConfig) -> TrainedGRU | ResidualGRU:
    """Load a checkpoint written by :func:`run_train` and check it against the config that asks for it."""
    path = Path(path)
    if not path.exists():
        raise UserError(f"no checkpoint at {path}; run `uuvgrukf train` first")
    ckpt = _read_sidecar(path)
    if ckpt is None:
        ckpt = _read_torch(path)
    _check_kind(path, ckpt)
    try:
        d = ckpt["predictor"]
        saved = PredictorConfig(
            features=Features(d["features"]), hidden=int(d["hidden"]), layers=int(d["layers"]),
            window=int(d["window"]), sample_period_s=float(d["sample_period_s"]), symmetric=bool(d["symmetric"]),
            target=PredictorTarget(d["target"]), history=HistoryKind(d["history"]),
            horizons_s=[float(h) for h in d["horizons_s"]], variance=bool(d["variance"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: checkpoint has an invalid predictor config: {exc!r}") from None
    for key in COMPARED:
        have, want = getattr(saved, key), getattr(predictor_cfg, key)
        if not _same(have, want):
            have, want = _show(have), _show(want)
            raise UserError(
                f"checkpoint {path} was trained with predictor.{key}={have} but the config asks for "
                f"predictor.{key}={want}; retrain with `uuvgrukf train` or set predictor.{key}={have}"
            )
    if saved.target is PredictorTarget.residual:
        return _load_residual(path, ckpt, saved, predictor_cfg.gain)
    model, normaliser, (r_gru, r_gru_raw) = _restore(path, ckpt, (N_STATE, saved.hidden, saved.layers, N_STATE),
                                                     ("r_gru", "r_gru_raw"))
    if r_gru.shape != (10,):
        raise UserError(f"{path}: checkpoint R_gru has shape {r_gru.shape}, expected (10,)")
    return TrainedGRU(model, normaliser, saved.features, saved.window, saved.sample_period_s, r_gru,
                      r_gru_raw, mirror=saved.symmetric, ranges=ckpt.get("ranges"),
                      input_noise=ckpt.get("input_noise"))


def _load_residual(path: Path, ckpt: dict, saved: PredictorConfig, gain: GainKind) -> ResidualGRU:
    """The residual design; a checkpoint written before the calibrated gain (no ``slope``) loads under
    ``predictor.gain=qr`` and is refused, naming the key, under the calibrated default."""
    n_h = len(saved.horizons_s)
    shape = (N_IN, saved.hidden, saved.layers, n_h * N_STATE * (2 if saved.variance else 1))
    has_slope = "slope" in ckpt and "R_calibrated" in ckpt
    if gain is GainKind.calibrated and not has_slope:
        raise UserError(f"checkpoint {path} has no calibrated gain (it was trained before predictor.gain existed); "
                        f"set predictor.gain=qr to use its Q / (Q + R) gains, or retrain with `uuvgrukf train`")
    names = ("R", "Q", "slope", "R_calibrated") if has_slope else ("R", "Q")
    model, normaliser, arrays = _restore(path, ckpt, shape, names)
    if any(a.shape != (n_h, N_STATE) for a in arrays):
        shapes = ", ".join(f"{k} {a.shape}" for k, a in zip(names, arrays, strict=True))
        raise UserError(f"{path}: checkpoint gains have shapes {shapes}, expected ({n_h}, 10)")
    R, Q, slope, R_cal = (*arrays, None, None) if not has_slope else arrays
    return ResidualGRU(model, normaliser, saved.window, saved.sample_period_s, saved.horizons_s,
                       saved.symmetric, saved.variance, R, Q, ranges=ckpt.get("ranges"), slope=slope,
                       R_calibrated=R_cal, gain=gain, input_noise=ckpt.get("input_noise"))


def _restore(path: Path, ckpt: dict, shape: tuple[int, int, int, int], arrays: tuple[str, ...]):
    """The model of ``shape`` (n_in, hidden, layers, n_out) from the checkpoint's weights, its normaliser and its
    named float arrays."""
    try:
        model = NumpyGRU.from_state_dict(ckpt["state_dict"], *shape)
        return model, Normaliser.from_dict(ckpt["normaliser"]), [np.asarray(ckpt[k], dtype=float) for k in arrays]
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: checkpoint is incomplete or inconsistent: {exc}") from None
