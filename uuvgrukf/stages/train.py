"""Stage ``train`` (DESIGN §6): dataset -> windows -> GRU, paper schedule -> checkpoint + model card."""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np
import torch

from uuvgrukf import __version__, config
from uuvgrukf.config import Config, Features, PredictorConfig
from uuvgrukf.errors import UserError
from uuvgrukf.io import atomic_path, ensure_writable, write_json_atomic
from uuvgrukf.predictor.features import (
    N_STATE,
    Normaliser,
    expand_groups,
    history_length,
    make_windows,
    resample,
)
from uuvgrukf.predictor.model import GRUPredictor
from uuvgrukf.predictor.training import Predictor, fit, validation_report
from uuvgrukf.stages.dataset import SCHEMA_VERSION, LeaderDataset, read_dataset

log = logging.getLogger(__name__)

CHECKPOINT_KIND = "uuvgrukf-gru"
CHECKPOINT_VERSION = 1
IN_SAMPLE_NOTE = (
    "train.single_trajectory: trained on the first train.train_fraction of episode 0's windows and validated "
    "on the rest; an evaluate run on the paper scenario is therefore partly in-sample, as in the paper"
)


def card_path(model_path: str | Path) -> Path:
    """The model card JSON beside a checkpoint (same stem)."""
    return Path(model_path).with_suffix(".json")


def _resampled(ds: LeaderDataset, episodes: list[int], period_s: float) -> list[np.ndarray]:
    out = []
    for ep in episodes:
        try:
            out.append(resample(*ds.states(ep), period_s))
        except ValueError as exc:
            msg = f"predictor.sample_period_s={period_s}: episode {ep} of {ds.path}: {exc}"
            raise UserError(msg) from None
    return out


def _windows(series: list[np.ndarray], cfg: Config) -> tuple[np.ndarray, ...]:
    return make_windows(series, cfg.predictor.features, cfg.predictor.window)


def _split(ds: LeaderDataset, cfg: Config) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...], str]:
    """Training and validation windows ``(inputs, targets, histories, nexts)`` and the split's description."""
    p, tr = cfg.predictor, cfg.train
    if tr.single_trajectory:
        if 0 not in ds.episode_ids():
            raise UserError(f"train.single_trajectory needs episode 0 in {ds.path}, which has none")
        ids = [0]
    else:
        ids = ds.episode_ids("train") + ds.episode_ids("val")
    series = dict(zip(ids, _resampled(ds, ids, p.sample_period_s), strict=True))
    longest = max((len(s) for s in series.values()), default=0)
    need = history_length(p.features, p.window) + 1
    if longest < need:
        raise UserError(
            f"predictor.window={p.window} is too long for this dataset: a {p.features.value} window needs "
            f"{need} samples at predictor.sample_period_s={p.sample_period_s} s, but the longest episode has "
            f"{longest}"
        )
    if tr.single_trajectory:
        w = _windows([series[0]], cfg)
        n_train = int(np.floor(tr.train_fraction * len(w[0])))
        if n_train == len(w[0]):
            raise UserError(f"train.train_fraction={tr.train_fraction} leaves no validation windows")
        return tuple(a[:n_train] for a in w), tuple(a[n_train:] for a in w), "episode 0, split by window"
    train_ids, val_ids = ds.episode_ids("train"), ds.episode_ids("val")
    if not train_ids:
        raise UserError(f"{ds.path} has no train episodes (check generate.splits)")
    if not val_ids:
        raise UserError(
            f"{ds.path} has no val episodes to validate on; regenerate with a val share in generate.splits, "
            f"or train on one trajectory with train.single_trajectory=true"
        )
    train = _windows([series[e] for e in train_ids], cfg)
    val = _windows([series[e] for e in val_ids], cfg)
    if len(val[0]) == 0:
        raise UserError(f"predictor.window={p.window}: no val episode is long enough for one window")
    return train, val, f"by episode: {len(train_ids)} train, {len(val_ids)} val"


def run_train(cfg: Config) -> dict:
    """Train the GRU on ``cfg.paths.dataset``; write ``cfg.paths.model`` and its card; return the card."""
    start = time.perf_counter()
    p, tr = cfg.predictor, cfg.train
    ds = read_dataset(cfg.paths.dataset)
    ensure_writable(cfg.paths.model)
    ensure_writable(card_path(cfg.paths.model))
    train, val, split = _split(ds, cfg)
    log.info("training on %d windows, validating on %d (%s)", len(train[0]), len(val[0]), split)
    model, normaliser, history = fit(p, tr, train[:2], val[:2], cfg.seed)
    report = validation_report(model, normaliser, p.features, val[2], val[3], p.sample_period_s)
    r_gru = np.maximum(report.r_gru_raw, expand_groups(cfg.kalman.r_gru_floor))

    dataset = {
        "path": str(cfg.paths.dataset), "content_hash": ds.content_hash, "schema_version": SCHEMA_VERSION,
    }
    checkpoint = {
        "kind": CHECKPOINT_KIND,
        "format_version": CHECKPOINT_VERSION,
        "state_dict": model.state_dict(),
        "predictor": config.to_dict(p),
        "normaliser": normaliser.to_dict(),
        "r_gru_raw": [float(v) for v in report.r_gru_raw],
        "r_gru": [float(v) for v in r_gru],
        "r_gru_floor": [float(v) for v in cfg.kalman.r_gru_floor],
        "dataset": dataset,
        "history": history.to_dict(),
        "version": __version__,
        "seed": cfg.seed,
    }
    card = {
        "checkpoint": str(cfg.paths.model),
        "version": __version__,
        "seed": cfg.seed,
        "predictor": config.to_dict(p),
        "features": p.features.value,
        "train": config.to_dict(tr),
        "epochs": tr.epochs,
        "lr_per_epoch": history.lr,
        "train_loss_per_epoch": history.train_loss,
        "val_loss_per_epoch": history.val_loss,
        "batches_per_epoch": history.batches_per_epoch,
        "n_train_windows": history.n_train,
        "n_val_windows": history.n_val,
        "split": split,
        "validation": report.to_dict(),
        "r_gru_raw": checkpoint["r_gru_raw"],
        "r_gru": checkpoint["r_gru"],
        "r_gru_floor": checkpoint["r_gru_floor"],
        "dataset": dataset,
        "in_sample_note": IN_SAMPLE_NOTE if tr.single_trajectory else None,
        "wall_time_s": time.perf_counter() - start,
    }
    with atomic_path(cfg.paths.model) as tmp:
        torch.save(checkpoint, tmp)
    write_json_atomic(card_path(cfg.paths.model), card)
    g, ratios = report.errors["gru"], report.ratios()
    log.info(
        "wrote %s: validation position error %.3g m (GRU/hold %.3g, GRU/CV %.3g)", cfg.paths.model,
        g["position_mean_m"], ratios["gru/hold"]["position_mean_m"], ratios["gru/cv"]["position_mean_m"],
    )
    return card


def _show(v: object) -> object:
    return v.value if isinstance(v, Features) else v


def load_predictor(path: str | Path, predictor_cfg: PredictorConfig) -> Predictor:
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
            window=int(d["window"]), sample_period_s=float(d["sample_period_s"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: checkpoint has an invalid predictor config: {exc!r}") from None
    for key in ("features", "window", "hidden", "layers", "sample_period_s"):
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
    return Predictor(model, normaliser, saved.features, saved.window, saved.sample_period_s, r_gru, r_gru_raw)
