"""Stage ``train`` (DESIGN §6): dataset -> windows -> GRU, paper schedule -> checkpoint + model card."""

from __future__ import annotations

import logging
import time

import numpy as np

from uuvgrukf import __version__, config
from uuvgrukf.config import Config, PredictorTarget
from uuvgrukf.dataset import SCHEMA_VERSION, LeaderDataset, read_dataset
from uuvgrukf.errors import UserError
from uuvgrukf.io import ensure_writable, write_json_atomic
from uuvgrukf.predictor.card import card_path
from uuvgrukf.predictor.checkpoint import save_checkpoint, sidecar_path
from uuvgrukf.predictor.coverage import training_ranges
from uuvgrukf.predictor.features import history_length, make_windows, noisy_windows, resample
from uuvgrukf.predictor.training import fit, validation_report
from uuvgrukf.stages.coverage import current_card
from uuvgrukf.stages.train_residual import run_train_residual, train_episodes
from uuvgrukf.state import expand_groups
from uuvgrukf.streams import Streams

log = logging.getLogger(__name__)

IN_SAMPLE_NOTE = (
    "train.single_trajectory: trained on the first train.train_fraction of episode 0's windows and validated "
    "on the rest; an evaluate run on the paper scenario is therefore partly in-sample, as in the paper"
)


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
        ids = train_episodes(ds, tr) + ds.episode_ids("val")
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
    train_ids, val_ids = train_episodes(ds, tr), ds.episode_ids("val")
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


def symmetry_note(cfg: Config) -> str:
    """What the model card says about left and right turns."""
    data = "both turn directions" if cfg.generate.both_directions else "the turn directions in its dataset"
    fit = " plus the mirror image of every training window (train.mirror)" if cfg.train.mirror else ""
    if not cfg.predictor.symmetric:
        return f"not symmetric by construction: trained on {data}{fit}"
    return (f"mirror-equivariant by construction (predictor.symmetric): each prediction is averaged with the "
            f"mirror of the prediction for the mirrored history, so a left turn is predicted exactly as the "
            f"mirror image of a right turn; trained on {data}{fit}")


def _ranges(ds: LeaderDataset, ids: list[int]) -> dict[str, list[float]]:
    """Speed, yaw rate, dive rate and depth ranges of the episodes the GRU was fitted on."""
    return training_ranges(np.concatenate([ds.states(e)[1] for e in ids]))


def run_train(cfg: Config) -> dict:
    """Train the GRU on ``cfg.paths.dataset``; write ``cfg.paths.model`` and its card; return the card."""
    start = time.perf_counter()
    p, tr = cfg.predictor, cfg.train
    ds = read_dataset(cfg.paths.dataset)
    ensure_writable(cfg.paths.model)
    ensure_writable(card_path(cfg.paths.model))
    ensure_writable(sidecar_path(cfg.paths.model))
    if p.target is PredictorTarget.residual:
        return run_train_residual(cfg, ds, start)
    train, val, split = _split(ds, cfg)
    if tr.input_noise is not None:  # the packets of every history carry the link's noise (train and val alike)
        rng = Streams(cfg.seed).rng("train-noise")
        train, val = (noisy_windows(p.features, w[2], w[3], tr.input_noise, rng) for w in (train, val))
    log.info("training on %d windows, validating on %d (%s)", len(train[0]), len(val[0]), split)
    model, normaliser, history = fit(p, tr, train[:2], val[:2], cfg.seed)
    report = validation_report(model, normaliser, p.features, val[2], val[3], p.sample_period_s, p.symmetric)
    fitted = [0] if tr.single_trajectory else train_episodes(ds, tr) + ds.episode_ids("val")
    ranges = _ranges(ds, fitted)
    r_gru = np.maximum(report.r_gru_raw, expand_groups(cfg.kalman.r_gru_floor))

    dataset = {"path": str(cfg.paths.dataset), "content_hash": ds.content_hash, "schema_version": SCHEMA_VERSION,
               "tracks": ds.tracks}
    checkpoint = {
        "state_dict": model.state_dict(),
        "predictor": config.to_dict(p),
        "normaliser": normaliser.to_dict(),
        "r_gru_raw": [float(v) for v in report.r_gru_raw],
        "r_gru": [float(v) for v in r_gru],
        "r_gru_floor": [float(v) for v in cfg.kalman.r_gru_floor],
        "dataset": dataset,
        "history": history.to_dict(),
        "ranges": ranges,
        "input_noise": tr.input_noise,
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
        **history.record(tr),
        "batches_per_epoch": history.batches_per_epoch,
        "n_train_windows": len(train[0]),
        "n_fitted_windows": history.n_train,  # with train.mirror: the training windows and their mirror images
        "n_val_windows": history.n_val,
        "split": split,
        "training_ranges": ranges,
        "current": current_card(ds, fitted),  # the current model of the dataset; evaluate checks against it
        "symmetry": symmetry_note(cfg),
        "validation": report.to_dict(),
        "r_gru_raw": checkpoint["r_gru_raw"],
        "r_gru": checkpoint["r_gru"],
        "r_gru_floor": checkpoint["r_gru_floor"],
        "dataset": dataset,
        "in_sample_note": IN_SAMPLE_NOTE if tr.single_trajectory else None,
        "wall_time_s": time.perf_counter() - start,
    }
    save_checkpoint(cfg.paths.model, checkpoint)
    write_json_atomic(card_path(cfg.paths.model), card)
    g, ratios = report.errors["gru"], report.ratios()
    log.info(
        "wrote %s: validation position error %.3g m (GRU/hold %.3g, GRU/CV %.3g)", cfg.paths.model,
        g["position_mean_m"], ratios["gru/hold"]["position_mean_m"], ratios["gru/cv"]["position_mean_m"],
    )
    return card
