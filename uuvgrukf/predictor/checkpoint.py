"""GRU checkpoints (DESIGN §6): save, load and check against the config that asks for one (torch only here).

A checkpoint rebuilds its own model: it stores the predictor config, the normaliser and R_gru beside the
weights. :func:`load_predictor` refuses a checkpoint trained with another predictor config, naming the key.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from uuvgrukf.config import Features, PredictorConfig
from uuvgrukf.errors import UserError
from uuvgrukf.io import atomic_path
from uuvgrukf.predictor.features import Normaliser
from uuvgrukf.predictor.model import GRUPredictor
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
    return v.value if isinstance(v, Features) else v


def load_predictor(path: str | Path, predictor_cfg: PredictorConfig) -> TrainedGRU:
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
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: checkpoint has an invalid predictor config: {exc!r}") from None
    for key in ("features", "window", "hidden", "layers", "sample_period_s", "symmetric"):
        have, want = getattr(saved, key), getattr(predictor_cfg, key)
        same = math.isclose(have, want) if isinstance(have, float) else have == want
        if not same:
            have, want = _show(have), _show(want)
            raise UserError(
                f"checkpoint {path} was trained with predictor.{key}={have} but the config asks for "
                f"predictor.{key}={want}; retrain with `uuvgrukf train` or set predictor.{key}={have}"
            )
    model = GRUPredictor(N_STATE, saved.hidden, saved.layers, N_STATE)
    try:
        model.load_state_dict(ckpt["state_dict"])
        normaliser = Normaliser.from_dict(ckpt["normaliser"])
        r_gru, r_gru_raw = (np.asarray(ckpt[k], dtype=float) for k in ("r_gru", "r_gru_raw"))
    except (KeyError, RuntimeError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: checkpoint is incomplete or inconsistent: {exc}") from None
    if r_gru.shape != (10,):
        raise UserError(f"{path}: checkpoint R_gru has shape {r_gru.shape}, expected (10,)")
    model.eval()
    return TrainedGRU(inference_copy(model), normaliser, saved.features, saved.window, saved.sample_period_s, r_gru,
                      r_gru_raw, mirror=saved.symmetric, ranges=ckpt.get("ranges"))
