"""GRU checkpoints (DESIGN §6): save, load and check against the config that asks for one (torch only here).

A checkpoint rebuilds its own model: it stores the predictor config, the normaliser and R_gru beside the
weights. :func:`load_predictor` refuses a checkpoint trained with another predictor config, naming the key.
"""

from __future__ import annotations

import enum
import math
from pathlib import Path

import numpy as np
import torch

from uuvgrukf.config import Features, GainKind, HistoryKind, PredictorConfig, PredictorTarget
from uuvgrukf.errors import UserError
from uuvgrukf.io import atomic_path
from uuvgrukf.predictor.features import Normaliser
from uuvgrukf.predictor.model import GRUPredictor
from uuvgrukf.predictor.residual import N_IN
from uuvgrukf.predictor.residual_training import ResidualGRU
from uuvgrukf.predictor.training import TrainedGRU, inference_copy
from uuvgrukf.state import N_STATE

CHECKPOINT_KIND = "uuvgrukf-gru"
CHECKPOINT_VERSION = 2  # 2: float64 inference, the symmetric flag and the training ranges


def save_checkpoint(path: str | Path, content: dict) -> Path:
    """Write ``content`` (weights, predictor config, normaliser, R_gru, provenance) atomically to ``path``."""
    with atomic_path(path) as tmp:
        torch.save({"kind": CHECKPOINT_KIND, "format_version": CHECKPOINT_VERSION, **content}, tmp)
    return Path(path)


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
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a truncated or foreign file
        raise UserError(f"{path}: not a readable checkpoint (truncated or corrupt?): {exc}") from None
    if not isinstance(ckpt, dict) or ckpt.get("kind") != CHECKPOINT_KIND:
        raise UserError(f"{path}: not a uuvgrukf GRU checkpoint")
    if ckpt.get("format_version") != CHECKPOINT_VERSION:
        raise UserError(
            f"{path}: checkpoint format {ckpt.get('format_version')} is not supported (expected "
            f"{CHECKPOINT_VERSION}); retrain with `uuvgrukf train`"
        )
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
    model = GRUPredictor(N_STATE, saved.hidden, saved.layers, N_STATE)
    normaliser, (r_gru, r_gru_raw) = _restore(path, ckpt, model, ("r_gru", "r_gru_raw"))
    if r_gru.shape != (10,):
        raise UserError(f"{path}: checkpoint R_gru has shape {r_gru.shape}, expected (10,)")
    model.eval()
    return TrainedGRU(inference_copy(model), normaliser, saved.features, saved.window, saved.sample_period_s, r_gru,
                      r_gru_raw, mirror=saved.symmetric, ranges=ckpt.get("ranges"),
                      input_noise=ckpt.get("input_noise"))


def _load_residual(path: Path, ckpt: dict, saved: PredictorConfig, gain: GainKind) -> ResidualGRU:
    """The residual design; a checkpoint written before the calibrated gain (no ``slope``) loads under
    ``predictor.gain=qr`` and is refused, naming the key, under the calibrated default."""
    n_h = len(saved.horizons_s)
    model = GRUPredictor(N_IN, saved.hidden, saved.layers, n_h * N_STATE * (2 if saved.variance else 1))
    has_slope = "slope" in ckpt and "R_calibrated" in ckpt
    if gain is GainKind.calibrated and not has_slope:
        raise UserError(f"checkpoint {path} has no calibrated gain (it was trained before predictor.gain existed); "
                        f"set predictor.gain=qr to use its Q / (Q + R) gains, or retrain with `uuvgrukf train`")
    names = ("R", "Q", "slope", "R_calibrated") if has_slope else ("R", "Q")
    normaliser, arrays = _restore(path, ckpt, model, names)
    if any(a.shape != (n_h, N_STATE) for a in arrays):
        shapes = ", ".join(f"{k} {a.shape}" for k, a in zip(names, arrays, strict=True))
        raise UserError(f"{path}: checkpoint gains have shapes {shapes}, expected ({n_h}, 10)")
    R, Q, slope, R_cal = (*arrays, None, None) if not has_slope else arrays
    return ResidualGRU(inference_copy(model), normaliser, saved.window, saved.sample_period_s, saved.horizons_s,
                       saved.symmetric, saved.variance, R, Q, ranges=ckpt.get("ranges"), slope=slope,
                       R_calibrated=R_cal, gain=gain, input_noise=ckpt.get("input_noise"))


def _restore(path: Path, ckpt: dict, model: GRUPredictor, arrays: tuple[str, ...]):
    """Load the weights into ``model``; return the normaliser and the named float arrays of the checkpoint."""
    try:
        model.load_state_dict(ckpt["state_dict"])
        return Normaliser.from_dict(ckpt["normaliser"]), [np.asarray(ckpt[k], dtype=float) for k in arrays]
    except (KeyError, RuntimeError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: checkpoint is incomplete or inconsistent: {exc}") from None
