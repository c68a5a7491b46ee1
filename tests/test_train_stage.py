"""Stage ``train``: dataset -> checkpoint + model card, ``load_predictor``, and bad input as UserError."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import torch
from conftest import helix_leader

from uuvgrukf.config import Config, Features, PathsConfig
from uuvgrukf.dataset import NU, SCHEMA_VERSION, STATE, read_dataset, write_dataset
from uuvgrukf.errors import UserError
from uuvgrukf.kernels.kinematics import ned_to_body, wrap_angle
from uuvgrukf.predictor.card import card_path
from uuvgrukf.predictor.checkpoint import load_predictor
from uuvgrukf.predictor.features import make_windows, resample
from uuvgrukf.predictor.training import predict_next
from uuvgrukf.stages.train import run_train
from uuvgrukf.state import expand_groups

SPLITS = ["train", "train", "train", "val", "val", "test"]
DT = 0.5  # record step [s]; the predictor samples every 4 s


def helix_frame(episode: int, split: str, duration: float, rho: float, r: float, psi0: float) -> pd.DataFrame:
    t = np.arange(round(duration / DT) + 1) * DT
    X = helix_leader(t, radius=rho, yaw_rate=r, psi0=psi0, centre=(10.0 * episode, -5.0 * episode))
    nu = ned_to_body(X[:, :5], X[:, 5:])
    frame = pd.DataFrame(np.concatenate([X, nu], 1), columns=[*STATE, *NU])
    frame.insert(0, "t", t)
    frame.insert(0, "split", split)
    frame.insert(0, "episode", np.int32(episode))
    return frame


def write_helix_dataset(path: Path, splits=SPLITS, duration: float = 200.0) -> Path:
    """Helix episodes (radius, yaw rate and start differ per episode) written with the real writer."""
    frames, rows = [], []
    for e, split in enumerate(splits):
        rho, r, psi0 = 30.0 + 8 * e, 0.02 + 0.004 * e, 0.5 * e
        frames.append(helix_frame(e, split, duration, rho, r, psi0))
        rows.append({"episode": e, "split": split, "radius": rho, "yaw_rate": r, "psi0": psi0})
    return write_dataset(path, pd.concat(frames, ignore_index=True), pd.DataFrame(rows), "seed: 0\n")


def make_cfg(tmp_path: Path, **predictor) -> Config:
    cfg = Config()
    return replace(
        cfg,
        paths=PathsConfig(dataset=str(tmp_path / "leader.parquet"), model=str(tmp_path / "m" / "gru.pt")),
        predictor=replace(cfg.predictor, hidden=8, **predictor),
        train=replace(cfg.train, epochs=2),
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One dataset and one trained model shared by the read-only tests."""
    tmp = tmp_path_factory.mktemp("trained")
    write_helix_dataset(tmp / "leader.parquet")
    cfg = make_cfg(tmp)
    return cfg, run_train(cfg)


def val_windows(cfg: Config):
    ds = read_dataset(cfg.paths.dataset)
    series = [resample(*ds.states(e), cfg.predictor.sample_period_s) for e in ds.episode_ids("val")]
    return make_windows(series, cfg.predictor.features, cfg.predictor.window)


def assert_nothing_written(cfg: Config) -> None:
    model = Path(cfg.paths.model)
    assert not model.exists() and not card_path(model).exists()
    assert not model.parent.exists() or not list(model.parent.iterdir())  # no temporary left behind


def test_run_train_writes_checkpoint_and_model_card(trained):
    cfg, card = trained
    assert Path(cfg.paths.model).exists()
    on_disk = json.loads(card_path(cfg.paths.model).read_text())
    assert on_disk["n_train_windows"] == card["n_train_windows"]
    # 3 train episodes of 200 s at 4 s: 51 samples, 51 - 11 = 40 windows each
    assert card["n_train_windows"] == 120 and card["n_val_windows"] == 80
    assert card["n_fitted_windows"] == 120  # train.mirror is off by default
    assert card["batches_per_epoch"] == math.floor(120 / 16)
    assert card["epochs"] == 2 and card["lr_per_epoch"] == [1e-3, 1e-3]
    assert len(card["train_loss_per_epoch"]) == len(card["val_loss_per_epoch"]) == 2
    assert card["features"] == "increment" and card["seed"] == cfg.seed
    assert card["in_sample_note"] is None
    assert card["dataset"]["path"] == cfg.paths.dataset
    assert card["dataset"]["content_hash"] == read_dataset(cfg.paths.dataset).content_hash
    assert card["wall_time_s"] > 0
    v = on_disk["validation"]
    for name in ("gru", "hold", "cv"):
        assert set(v["errors"][name]) == {"position_mean_m", "position_rmse_m", "heading_rms_rad"}
    assert set(v["ratios"]) == {"gru/hold", "gru/cv"}
    raw, floored = np.array(card["r_gru_raw"]), np.array(card["r_gru"])
    floor = expand_groups([0.25, 1e-4, 2.5e-3, 4e-6])  # kalman.r_gru_floor (MATH §7)
    np.testing.assert_array_equal(floored, np.maximum(raw, floor))


def test_checkpoint_keys(trained):
    cfg, _ = trained
    ckpt = torch.load(cfg.paths.model, weights_only=True)
    assert {
        "kind", "format_version", "state_dict", "predictor", "normaliser", "r_gru_raw", "r_gru",
        "r_gru_floor", "dataset", "history", "version", "seed",
    } <= set(ckpt)
    assert ckpt["dataset"]["schema_version"] == SCHEMA_VERSION and len(ckpt["dataset"]["content_hash"]) == 64
    assert ckpt["predictor"]["features"] == "increment" and ckpt["predictor"]["hidden"] == 8
    assert ckpt["history"]["lr"] == [1e-3, 1e-3]


def test_checkpoint_round_trip_gives_identical_predictions(trained):
    """R_gru raw was computed in memory before saving; the loaded model reproduces it exactly."""
    cfg, card = trained
    pred = load_predictor(cfg.paths.model, cfg.predictor)
    _, _, hist, nexts = val_windows(cfg)
    assert pred.features is Features.increment and pred.history_length == 11 == hist.shape[1]
    out = pred.predict(hist)
    res = out - nexts
    res[:, 3:5] = wrap_angle(res[:, 3:5])  # angle residuals wrapped, as in the report
    np.testing.assert_array_equal((res**2).mean(0), card["r_gru_raw"])
    np.testing.assert_array_equal(pred.r_gru, card["r_gru"])
    assert pred.mirror  # the default: mirror-averaged predictions
    np.testing.assert_array_equal(out, predict_next(pred.model, pred.normaliser, pred.features, hist, pred.mirror))


def test_same_seed_gives_identical_weights(tmp_path, trained):
    cfg, _ = trained
    again = replace(cfg, paths=replace(cfg.paths, model=str(tmp_path / "again.pt")))
    run_train(again)
    a = torch.load(cfg.paths.model, weights_only=True)["state_dict"]
    b = torch.load(again.paths.model, weights_only=True)["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    other = replace(again, seed=1, paths=replace(cfg.paths, model=str(tmp_path / "other.pt")))
    run_train(other)
    c = torch.load(other.paths.model, weights_only=True)["state_dict"]
    assert not all(torch.equal(a[k], c[k]) for k in a)


@pytest.mark.parametrize(
    ("key", "value"), [("features", Features.absolute), ("window", 5), ("hidden", 16), ("layers", 2)]
)
def test_load_predictor_refuses_a_mismatched_config(trained, key, value):
    cfg, _ = trained
    with pytest.raises(UserError, match=rf"predictor\.{key}=") as exc:
        load_predictor(cfg.paths.model, replace(cfg.predictor, **{key: value}))
    shown = value.value if isinstance(value, Features) else value
    assert f"predictor.{key}={shown}" in str(exc.value)


def test_load_predictor_missing_and_corrupt(tmp_path, trained):
    cfg, _ = trained
    with pytest.raises(UserError, match=r"no checkpoint at .*run `uuvgrukf train` first"):
        load_predictor(tmp_path / "none.pt", cfg.predictor)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(Path(cfg.paths.model).read_bytes()[:200])
    with pytest.raises(UserError, match="truncated or corrupt"):
        load_predictor(bad, cfg.predictor)
    foreign = tmp_path / "foreign.pt"
    torch.save({"a": 1}, foreign)
    with pytest.raises(UserError, match="not a uuvgrukf GRU checkpoint"):
        load_predictor(foreign, cfg.predictor)


def test_paper_preset_trains_on_episode_zero_and_says_it_is_partly_in_sample(tmp_path):
    write_helix_dataset(tmp_path / "leader.parquet", splits=["test", "train"], duration=400.0)
    cfg = make_cfg(tmp_path, features=Features.absolute)
    cfg = replace(cfg, train=replace(cfg.train, single_trajectory=True),
                  predictor=replace(cfg.predictor, symmetric=False))
    card = run_train(cfg)
    n = 101 - 10  # 400 s at 4 s: 101 samples; absolute windows need 10 + 1
    assert card["n_train_windows"] == math.floor(0.8 * n) and card["n_val_windows"] == n - math.floor(0.8 * n)
    assert "in-sample" in card["in_sample_note"]
    assert load_predictor(cfg.paths.model, cfg.predictor).history_length == 10


# ---------------------------------------------------------------------------------------------------------
# bad input: a UserError with a helpful message, and nothing at paths.model


def test_missing_dataset(tmp_path):
    cfg = make_cfg(tmp_path)
    with pytest.raises(UserError, match="uuvgrukf generate"):
        run_train(cfg)
    assert_nothing_written(cfg)


def test_truncated_parquet(tmp_path):
    path = write_helix_dataset(tmp_path / "leader.parquet")
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    cfg = make_cfg(tmp_path)
    with pytest.raises(UserError, match="truncated or corrupt"):
        run_train(cfg)
    assert_nothing_written(cfg)


def test_dataset_missing_a_column(tmp_path):
    path = write_helix_dataset(tmp_path / "leader.parquet")
    table = pq.read_table(path)
    pq.write_table(table.drop_columns(["psi_dot"]), path)  # keeps the file metadata
    cfg = make_cfg(tmp_path)
    with pytest.raises(UserError, match="missing columns: psi_dot"):
        run_train(cfg)
    assert_nothing_written(cfg)


def test_window_longer_than_any_episode(tmp_path):
    write_helix_dataset(tmp_path / "leader.parquet")
    cfg = make_cfg(tmp_path, window=60)  # 200 s at 4 s gives 51 samples
    with pytest.raises(UserError, match=r"predictor\.window=60 is too long.*needs 62 samples.*has 51"):
        run_train(cfg)
    assert_nothing_written(cfg)


def test_no_val_episodes(tmp_path):
    write_helix_dataset(tmp_path / "leader.parquet", splits=["train", "train", "test"])
    cfg = make_cfg(tmp_path)
    with pytest.raises(UserError, match="no val episodes"):
        run_train(cfg)
    assert_nothing_written(cfg)


def test_too_few_training_windows(tmp_path):
    write_helix_dataset(tmp_path / "leader.parquet", splits=["train", "val"], duration=100.0)
    cfg = make_cfg(tmp_path)  # 26 samples - 11 = 15 windows < one batch of 16
    with pytest.raises(UserError, match=r"only 15 training windows.*train\.batch_size=16"):
        run_train(cfg)
    assert_nothing_written(cfg)


def test_sample_period_not_a_multiple_of_the_record_step(tmp_path):
    write_helix_dataset(tmp_path / "leader.parquet")
    cfg = make_cfg(tmp_path, sample_period_s=4.2)
    with pytest.raises(UserError, match=r"predictor\.sample_period_s=4\.2"):
        run_train(cfg)
    assert_nothing_written(cfg)
