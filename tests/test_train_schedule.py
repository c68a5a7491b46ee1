"""The residual design's training at full strength (issue 20): the schedule, early stopping with the best
weights, the calibrated gain, noise-aware histories, and the paper's schedule unchanged bit for bit."""

from __future__ import annotations

import copy
import itertools
import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module

from uuvgrukf.config import GainKind, LRSchedule, Optimizer, TrainConfig
from uuvgrukf.errors import UserError
from uuvgrukf.estimators.residual_family import ResidualFamily
from uuvgrukf.predictor import training
from uuvgrukf.predictor.features import Features, make_windows, noisy_windows
from uuvgrukf.predictor.model import GRUPredictor
from uuvgrukf.predictor.noise import noise_coverage
from uuvgrukf.predictor.residual import training_windows
from uuvgrukf.predictor.residual_training import calibrate, calibrated_gain
from uuvgrukf.predictor.schedule import batch_lr
from uuvgrukf.predictor.training import half_mse, train_model
from uuvgrukf.state import expand_groups

RESIDUAL = TrainConfig(epochs=12, lr=2e-3, optimizer=Optimizer.adamw, weight_decay=1e-2,
                       schedule=LRSchedule.cosine, warmup_epochs=2, lr_min=2e-5, batch_size=16, drop_last=False,
                       reshuffle=True, patience=3, keep_best=True)


def tensors(n, window=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(n, window, 10, generator=g), torch.randn(n, 10, generator=g)


def test_the_paper_schedule_is_the_loop_it_always_was_bit_for_bit():
    """train=paper through the generalised loop equals the paper's loop written out (Adam with coupled L2 on the
    weights, StepLR per epoch, one fixed batch order, per-parameter clipping): the same weights, exactly."""
    x, y = tensors(64)
    cfg = TrainConfig(epochs=4)

    torch.manual_seed(0)
    model = GRUPredictor(10, 8, 1, 10, generator=torch.Generator().manual_seed(1))
    reference = copy.deepcopy(model)
    train_model(model, x, y, x[:8], y[:8], cfg, torch.Generator().manual_seed(2), progress=False)

    g = torch.Generator().manual_seed(2)
    order = torch.randperm(len(x), generator=g)
    batches = [order[i * 16:(i + 1) * 16] for i in range(len(x) // 16)]
    opt = torch.optim.Adam(training.param_groups(reference, cfg.weight_decay), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=2, gamma=0.1)
    reference.train()
    for _ in range(cfg.epochs):
        for idx in batches:
            loss = half_mse(reference(x[idx]), y[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            training.clip_per_parameter(list(reference.parameters()), cfg.clip)
            opt.step()
        sched.step()
    for (name, a), b in zip(model.state_dict().items(), reference.state_dict().values(), strict=True):
        assert torch.equal(a, b), name


def test_early_stopping_keeps_the_best_validation_epoch(monkeypatch):
    """A validation loss that falls to epoch 3 and rises after it: training stops after patience (3) more epochs
    and ends with the weights it had after epoch 3, not the last ones."""
    script = iter([5.0, 4.0, 3.0, 3.5, 4.0, 4.5, 5.0, 6.0])
    states = []

    def scripted(model, x, y, loss_fn):
        states.append(copy.deepcopy(model.state_dict()))
        return next(script)

    monkeypatch.setattr(training, "_evaluate_loss", scripted)
    x, y = tensors(48)
    model = GRUPredictor(10, 8, 1, 10, generator=torch.Generator().manual_seed(0))
    hist = train_model(model, x, y, x, y, RESIDUAL, torch.Generator().manual_seed(0), progress=False)
    assert (hist.best_epoch, hist.kept_epoch, hist.stopped_early, len(hist.val_loss)) == (3, 3, True, 6)
    for name, value in model.state_dict().items():
        assert torch.equal(value, states[2][name]), name
    assert not torch.equal(model.state_dict()["head.weight"], states[-1]["head.weight"])
    record = hist.record(RESIDUAL)
    assert (record["epochs_run"], record["best_val_loss"], record["optimizer"]) == (6, 3.0, "adamw")


def test_without_keep_best_the_last_epoch_is_kept(monkeypatch):
    script = iter([5.0, 4.0, 3.0, 3.5, 4.0])
    monkeypatch.setattr(training, "_evaluate_loss", lambda *a: next(script))
    x, y = tensors(32)
    cfg = replace(RESIDUAL, epochs=5, patience=None, keep_best=False)
    hist = train_model(GRUPredictor(10, 8, 1, 10), x, y, x, y, cfg, torch.Generator().manual_seed(0), False)
    assert (hist.best_epoch, hist.kept_epoch, hist.stopped_early) == (3, 5, False)


def test_cosine_schedule_warms_up_linearly_then_decays_to_lr_min():
    cfg, n = RESIDUAL, 10  # 10 batches per epoch, 2 warm-up epochs, 12 epochs
    assert batch_lr(cfg, 0, n) == pytest.approx(cfg.lr / 20)
    assert batch_lr(cfg, 19, n) == pytest.approx(cfg.lr)
    assert batch_lr(cfg, 20, n) == pytest.approx(cfg.lr)  # the cosine starts at lr
    mid = 20 + 50  # half-way through the 100 decay batches: the mean of lr and lr_min
    assert batch_lr(cfg, mid, n) == pytest.approx(0.5 * (cfg.lr + cfg.lr_min))
    last = cfg.lr_min + 0.5 * (cfg.lr - cfg.lr_min) * (1 + math.cos(math.pi * 99 / 100))
    assert batch_lr(cfg, 119, n) == pytest.approx(last, rel=1e-12)
    lrs = [batch_lr(cfg, s, n) for s in range(20, 120)]
    assert all(a >= b for a, b in itertools.pairwise(lrs))
    assert batch_lr(TrainConfig(), 5, n) is None  # the paper's step schedule is set per epoch


def test_reshuffle_draws_a_new_order_every_epoch():
    x, y = tensors(48)
    seen = []
    model = GRUPredictor(10, 8, 1, 10)
    model.register_forward_hook(lambda m, inp, out: seen.append(inp[0][:, 0, 0].clone()) if m.training else None)
    cfg = replace(RESIDUAL, epochs=2, patience=None, warmup_epochs=0)
    train_model(model, x, y, x[:4], y[:4], cfg, torch.Generator().manual_seed(0), progress=False)
    first, second = torch.cat(seen[:3]), torch.cat(seen[3:])
    assert torch.equal(torch.sort(first).values, torch.sort(second).values)  # each epoch sees every window once
    assert not torch.equal(first, second)


@pytest.mark.parametrize(("factor", "gain"), [(1.0, 1.0), (0.5, 1.0), (2.0, 0.5)])
def test_calibrated_gain_of_a_scaled_true_residual(factor, gain):
    """A predictor that outputs the true residual has gain 1; 0.5x the truth gives a slope of 2, clipped to 1;
    2x the truth gives 0.5."""
    truth = np.random.default_rng(0).normal(size=(500, 4, 10))
    np.testing.assert_allclose(calibrated_gain(factor * truth, truth), gain, rtol=1e-12)


def test_calibrated_gain_of_noise_is_near_zero_and_its_error_is_the_residual_variance():
    rng = np.random.default_rng(1)
    truth, noise = rng.normal(size=(20000, 2, 10)), rng.normal(size=(20000, 2, 10))
    g = calibrated_gain(noise, truth)
    assert np.all(g <= 4 / math.sqrt(20000))  # |slope| of independent draws ~ 1/sqrt(n); clipped below at 0
    cal = calibrate(noise, None, truth, truth)
    np.testing.assert_allclose(cal.R_calibrated, 1.0, atol=0.05)  # slope ~0: nothing is removed from truth
    np.testing.assert_allclose(cal.R, 2.0, atol=0.1)  # the raw output adds its own variance


class Calibrated:
    """A calibrated residual predictor for :class:`ResidualFamily`: slope 0.6, R_calibrated 0.01."""

    history_length, sample_period_s, horizons_s = 6, 4.0, [4.0, 8.0]
    slope = np.full((2, 10), 0.6)
    R = np.full((2, 10), 0.04)
    Q = np.full((2, 10), 0.16)
    R_calibrated = np.full((2, 10), 0.01)
    gain = GainKind.calibrated

    @property
    def gains(self):
        return self.slope

    @property
    def scale(self):
        return self.slope

    @property
    def noise(self):
        return self.R_calibrated


def test_gru_kf_uses_the_slope_and_hybrid_gates_the_calibrated_residual():
    fam = ResidualFamily(["gru", "gru_kf", "hybrid"], None, np.eye(10), np.eye(10) * 1e-6, Calibrated(), 0.1)
    rho = np.full((3, 2, 10), 0.2)
    g = fam._gain(rho, None, np.arange(3))
    scaled = 0.6 * 0.2
    np.testing.assert_allclose(g[0], 1.0)
    np.testing.assert_allclose(g[1], 0.6)
    np.testing.assert_allclose(g[2], 0.6 * scaled**2 / (scaled**2 + 0.01))


def test_noise_augmentation_has_the_configured_std():
    """train.input_noise perturbs every history's packets with the std of each state group (both designs)."""
    t = np.arange(400) * 4.0
    states = np.zeros((400, 10))
    states[:, 0], states[:, 5] = 1.5 * t, 1.5
    std = [1.0, 0.01, 0.05, 0.002]
    want = expand_groups(std)
    _, _, hist, nexts = make_windows([states], Features.increment, 5)
    _, _, noisy, _ = noisy_windows(Features.increment, hist, nexts, std, np.random.default_rng(0))
    np.testing.assert_allclose((noisy - hist).reshape(-1, 10).std(0), want, rtol=0.05)
    rng = np.random.default_rng(0)
    _, targets, filled, _ = training_windows([states], 5, [4.0, 8.0], 4.0, 0.1, [0.0, 0.0], rng, std)
    clean = states[np.arange(len(filled))[:, None] + np.arange(6)[None, :]]
    np.testing.assert_allclose((filled - clean).reshape(-1, 10).std(0), want, rtol=0.05)
    # the target is the truth against the true anchor's kinematic prediction: a straight leg has none
    np.testing.assert_allclose(targets[..., 2:], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(targets[..., :2], axis=-1), 0.0, atol=1e-9)


def test_without_noise_the_windows_are_unchanged():
    t = np.arange(80) * 4.0
    states = np.stack([np.sin(t / 50.0 + i) for i in range(10)], -1)
    a = training_windows([states], 5, [4.0], 4.0, 0.1, [0.1, 0.4], np.random.default_rng(3))
    b = training_windows([states], 5, [4.0], 4.0, 0.1, [0.1, 0.4], np.random.default_rng(3), None)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_noise_beyond_the_training_noise_is_out_of_distribution():
    assert noise_coverage(None, None) == []
    assert noise_coverage([1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]) == []
    lines = noise_coverage([1.0, 0.01, 0.0, 0.0], None)
    assert len(lines) == 2 and "position" in lines[0] and "angle" in lines[1]
    assert len(noise_coverage([2.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])) == 1


def test_predictor_residual_brings_its_schedule_and_train_paper_restores_the_papers():
    with initialize_config_module("uuvgrukf.conf", version_base="1.3"):
        residual = compose("train", overrides=["predictor=residual"]).train
        paper = compose("train", overrides=["predictor=residual", "train=paper"]).train
        default = compose("train").train
    assert (residual.optimizer, residual.schedule, residual.keep_best) == ("adamw", "cosine", True)
    assert residual.epochs > 5 and residual.patience is not None
    assert (paper.optimizer, paper.schedule, paper.epochs) == ("adam", "step", 5) == (
        default.optimizer, default.schedule, default.epochs)


def test_bad_schedule_keys_are_refused_naming_them():
    from uuvgrukf.config import Config, validate

    for key, value in (("patience", 0), ("warmup_epochs", 60), ("lr_min", 1.0), ("input_noise", [1.0, 0.1])):
        cfg = replace(Config(), train=replace(RESIDUAL, **{key: value}))
        with pytest.raises(UserError, match=f"train.{key}"):
            validate(cfg)


def _residual_checkpoint(path, with_slope: bool):
    from uuvgrukf import config
    from uuvgrukf.config import HistoryKind, PredictorConfig, PredictorTarget
    from uuvgrukf.predictor.checkpoint import save_checkpoint
    from uuvgrukf.predictor.features import Normaliser
    from uuvgrukf.predictor.residual import N_IN

    p = PredictorConfig(hidden=8, window=3, target=PredictorTarget.residual, history=HistoryKind.flagged,
                        horizons_s=[4.0, 8.0])
    norm = Normaliser(np.zeros(N_IN), np.ones(N_IN), np.zeros(20), np.ones(20))
    content = {"state_dict": GRUPredictor(N_IN, 8, 1, 20).state_dict(), "predictor": config.to_dict(p),
               "normaliser": norm.to_dict(), "R": np.full((2, 10), 0.04).tolist(),
               "Q": np.full((2, 10), 0.16).tolist()}
    if with_slope:
        content |= {"slope": np.full((2, 10), 0.6).tolist(), "R_calibrated": np.full((2, 10), 0.01).tolist(),
                    "input_noise": [1.0, 0.0, 0.0, 0.0]}
    save_checkpoint(path, content)
    return p


def test_a_checkpoint_without_a_calibrated_gain_loads_under_qr_and_is_refused_naming_the_key(tmp_path):
    from uuvgrukf.predictor.checkpoint import load_predictor

    p = _residual_checkpoint(tmp_path / "old.pt", with_slope=False)
    with pytest.raises(UserError, match=r"predictor\.gain=qr"):
        load_predictor(tmp_path / "old.pt", p)
    old = load_predictor(tmp_path / "old.pt", replace(p, gain=GainKind.qr))
    np.testing.assert_allclose(old.gains, 0.8)  # Q / (Q + R)
    assert old.input_noise is None
    p = _residual_checkpoint(tmp_path / "new.pt", with_slope=True)
    new = load_predictor(tmp_path / "new.pt", p)
    np.testing.assert_allclose(new.gains, 0.6)
    np.testing.assert_allclose(new.noise, 0.01)
    assert new.input_noise == [1.0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(load_predictor(tmp_path / "new.pt", replace(p, gain=GainKind.qr)).gains, 0.8)


def test_both_designs_train_on_noisy_histories_and_the_card_says_so(tmp_path, monkeypatch):
    """train.input_noise through the train stage (in process, the command's code path), for the paper design
    and the residual one: each card records the noise."""
    from uuvgrukf import api

    monkeypatch.chdir(tmp_path)
    data = f"paths.dataset={tmp_path / 'd.parquet'}"
    api.generate(["debug=tiny", "sim.backend=numpy", data, f"hydra.run.dir={tmp_path / 'g'}"])
    noise = [1.0, 0.01, 0.05, 0.002]
    for design, extra in (("next", []), ("residual", ["predictor=residual"])):
        model = tmp_path / f"{design}.pt"
        api.train(["debug=tiny", *extra, data, f"paths.model={model}", "train.input_noise=[1.0,0.01,0.05,0.002]",
                   f"hydra.run.dir={tmp_path / design}"])
        card = json.loads(model.with_suffix(".json").read_text())
        assert card["input_noise"] == noise, design
        assert card["epochs_run"] == card["kept_epoch"] == 2  # debug=tiny: 2 epochs, no early stop
