"""``uuvgrukf train`` with ``predictor=residual``: the residual, multi-horizon, flagged-history GRU.

Splits by episode as the paper design's default does (train / val); windows with random loss masks
(:func:`uuvgrukf.predictor.residual.training_windows`); the model card gives R_h and Q_h (the calibration
gru_kf uses), the sigma calibration with a variance head, and per family and horizon the validation position
error of the GRU next to the kinematic prediction and holding the anchor.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from uuvgrukf import __version__, config
from uuvgrukf.config import Config
from uuvgrukf.dataset import SCHEMA_VERSION, LeaderDataset
from uuvgrukf.errors import UserError
from uuvgrukf.io import write_json_atomic
from uuvgrukf.predictor.card import card_path
from uuvgrukf.predictor.checkpoint import save_checkpoint
from uuvgrukf.predictor.coverage import training_ranges
from uuvgrukf.predictor.features import resample
from uuvgrukf.predictor.residual import training_windows
from uuvgrukf.predictor.residual_training import calibrate, fit, predict_residuals
from uuvgrukf.stages.coverage import current_card
from uuvgrukf.streams import Streams

log = logging.getLogger(__name__)


def train_episodes(ds: LeaderDataset, tr) -> list[int]:
    """The train split's episodes, the first ``train.episodes`` of them when set (refused beyond the split)."""
    ids = ds.episode_ids("train")
    if tr.episodes is None:
        return ids
    if tr.episodes > len(ids):
        raise UserError(f"train.episodes={tr.episodes} exceeds the {len(ids)} train episodes of {ds.path}")
    return ids[:tr.episodes]


def _series(ds: LeaderDataset, ids: list[int], period_s: float) -> list[np.ndarray]:
    try:
        return [resample(*ds.states(e), period_s) for e in ids]
    except ValueError as exc:
        raise UserError(f"predictor.sample_period_s={period_s}: {ds.path}: {exc}") from None


def _errors(targets: np.ndarray, pred: np.ndarray, windows: np.ndarray, futures: np.ndarray,
            slope: np.ndarray) -> dict:
    """RMSE of the 3-D position per horizon: GRU (kinematic + residual: what ``gru`` adds), GRU with the
    calibrated gain (kinematic + slope x residual: what ``gru_kf`` adds), kinematic alone, hold the anchor."""
    def rmse(d: np.ndarray) -> list[float]:
        return [float(v) for v in np.sqrt((np.linalg.norm(d[..., :3], axis=-1) ** 2).mean(0))]

    hold = futures - windows[:, -1:, :]
    return {"gru": rmse(targets - pred), "gru_calibrated": rmse(targets - slope * pred), "kinematic": rmse(targets),
            "hold": rmse(hold)}


def run_train_residual(cfg: Config, ds: LeaderDataset, start: float) -> dict:
    p, tr, s = cfg.predictor, cfg.train, cfg.scenario
    train_ids, val_ids = train_episodes(ds, tr), ds.episode_ids("val")
    if not train_ids or not val_ids:
        raise UserError(f"{ds.path} needs train and val episodes for predictor.target=residual (generate.splits)")
    rng = Streams(cfg.seed).rng("train-masks")

    def windows(ids: list[int]) -> tuple[np.ndarray, ...]:
        series = _series(ds, ids, p.sample_period_s)
        parts = [training_windows([x], p.window, p.horizons_s, p.sample_period_s, s.dt, tr.loss_rate_range, rng,
                                  tr.input_noise) for x in series]
        fams = np.concatenate([np.full(len(w[0]), ds.family(e), dtype=object) for e, w in zip(ids, parts,
                                                                                            strict=True)])
        return (*(np.concatenate([w[i] for w in parts]) for i in range(4)), fams)

    train, val = windows(train_ids), windows(val_ids)
    if len(val[0]) == 0 or len(train[0]) == 0:
        raise UserError(f"predictor.window={p.window} with predictor.horizons_s={p.horizons_s}: the episodes of "
                        f"{ds.path} are too short for one window")
    log.info("training the residual GRU on %d windows, validating on %d", len(train[0]), len(val[0]))
    model, normaliser, history = fit(p, tr, train[:2], val[:2], cfg.seed)
    n_h = len(p.horizons_s)
    pred, var = predict_residuals(model, normaliser, val[0], n_h, p.variance, p.symmetric)
    cal = calibrate(pred, var, val[1], train[1])
    per_family = {str(f): _errors(val[1][val[4] == f], pred[val[4] == f], val[2][val[4] == f],
                                  val[3][val[4] == f], cal.slope) for f in dict.fromkeys(val[4])}
    ranges = training_ranges(np.concatenate([ds.states(e)[1] for e in train_ids + val_ids]))
    dataset = {"path": str(cfg.paths.dataset), "content_hash": ds.content_hash, "schema_version": SCHEMA_VERSION,
               "tracks": ds.tracks}
    save_checkpoint(cfg.paths.model, {
        "state_dict": model.state_dict(), "predictor": config.to_dict(p), "normaliser": normaliser.to_dict(),
        "R": cal.R.tolist(), "Q": cal.Q.tolist(), "slope": cal.slope.tolist(),
        "R_calibrated": cal.R_calibrated.tolist(), "input_noise": tr.input_noise, "ranges": ranges, "dataset": dataset,
        "history": history.to_dict(), "version": __version__, "seed": cfg.seed,
    })
    card = {
        "checkpoint": str(cfg.paths.model), "version": __version__, "seed": cfg.seed, "design": "residual",
        "predictor": config.to_dict(p), "train": config.to_dict(tr), "horizons_s": p.horizons_s,
        "lr_per_epoch": history.lr, "train_loss_per_epoch": history.train_loss,
        "val_loss_per_epoch": history.val_loss, **history.record(tr), "n_train_windows": len(train[0]),
        "n_val_windows": len(val[0]),
        "split": f"by episode: {len(train_ids)} train, {len(val_ids)} val", "training_ranges": ranges,
        "current": current_card(ds, train_ids + val_ids),
        "R_per_horizon": cal.R.tolist(), "Q_per_horizon": cal.Q.tolist(), "gains": cal.gains.tolist(),
        "gains_calibrated": cal.slope.tolist(), "R_calibrated_per_horizon": cal.R_calibrated.tolist(),
        "sigma_calibration": None if var is None else {"within_1sigma": cal.within_1sigma,
                                                       "within_2sigma": cal.within_2sigma},
        "validation_position_rmse_m": {"all": _errors(val[1], pred, val[2], val[3], cal.slope),
                                       "per_family": per_family},
        "dataset": dataset, "wall_time_s": time.perf_counter() - start,
    }
    write_json_atomic(card_path(cfg.paths.model), card)
    e = card["validation_position_rmse_m"]["all"]
    log.info("wrote %s: validation position RMSE per horizon: GRU %s m, kinematic %s m", cfg.paths.model,
             [round(v, 3) for v in e["gru"]], [round(v, 3) for v in e["kinematic"]])
    return card
