"""The MATLAB -> PyTorch training port (MATH §6), online prediction and the validation report."""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import ClassVar

import numpy as np
import pytest
import torch
from conftest import helix_leader

from uuvgrukf.config import Features, PredictorConfig, TrainConfig
from uuvgrukf.errors import UserError
from uuvgrukf.predictor import training
from uuvgrukf.predictor.features import Normaliser, make_windows
from uuvgrukf.predictor.model import GRUPredictor
from uuvgrukf.predictor.training import (
    clip_per_parameter,
    constant_velocity,
    fit,
    half_mse,
    hold_last,
    param_groups,
    predict_next,
    seeded_generator,
    train_model,
    validation_report,
)
from uuvgrukf.streams import Streams

PCFG = PredictorConfig(hidden=8, window=4)


def windows(n_samples=60, features=Features.increment, window=4, episodes=1):
    t = np.arange(n_samples) * 4.0
    eps = [helix_leader(t, radius=40.0 + 5 * e, psi0=0.3 + e, centre=(0.0, 0.0), wobble=0.5) for e in range(episodes)]
    return make_windows(eps, features, window)


def tensors(n, window=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(n, window, 10, generator=g), torch.randn(n, 10, generator=g)


def test_lr_per_epoch_follows_the_piecewise_schedule():
    x, y = tensors(40)
    model = GRUPredictor(10, 8, 1, 10)
    hist = train_model(model, x, y, x, y, TrainConfig(), torch.Generator().manual_seed(0), progress=False)
    assert hist.lr == pytest.approx([1e-3, 1e-3, 1e-4, 1e-4, 1e-5], rel=1e-12)
    assert len(hist.train_loss) == len(hist.val_loss) == 5


@pytest.mark.parametrize("n", [16, 50, 63])
def test_batches_per_epoch_drop_the_last_partial_batch(n):
    x, y = tensors(n)
    model = GRUPredictor(10, 8, 1, 10)
    sizes = []
    model.register_forward_hook(lambda m, inp, out: sizes.append(len(inp[0])) if m.training else None)
    cfg = TrainConfig(epochs=2)
    hist = train_model(model, x, y, x[:0], y[:0], cfg, torch.Generator().manual_seed(0), progress=False)
    assert hist.batches_per_epoch == n // 16
    assert sizes == [16] * (n // 16) * 2  # every training batch is full, floor(n / 16) per epoch


def test_no_drop_last_keeps_the_partial_batch():
    x, y = tensors(50)
    cfg = TrainConfig(epochs=1, drop_last=False)
    hist = train_model(GRUPredictor(10, 8, 1, 10), x, y, x, y, cfg, torch.Generator(), progress=False)
    assert hist.batches_per_epoch == 4


def test_shuffle_once_uses_one_fixed_permutation():
    g = torch.Generator().manual_seed(3)
    batches = training.batch_order(40, TrainConfig(), g)
    assert len(batches) == 2
    order = torch.cat(batches)
    assert len(set(order.tolist())) == 32 and set(order.tolist()) <= set(range(40))
    assert order.tolist() != list(range(32))  # shuffled
    assert torch.cat(training.batch_order(40, TrainConfig(shuffle=False), g)).tolist() == list(range(32))


def test_per_parameter_clipping_differs_from_global_clipping():
    a = torch.nn.Parameter(torch.zeros(2))
    b = torch.nn.Parameter(torch.zeros(2))

    def crafted():
        a.grad = torch.tensor([3.0, 0.0])  # norm 3 > 1
        b.grad = torch.tensor([0.0, 0.5])  # norm 0.5 <= 1

    crafted()
    clip_per_parameter([a, b], 1.0)
    per = (a.grad.clone(), b.grad.clone())
    crafted()
    torch.nn.utils.clip_grad_norm_([a, b], 1.0)
    glob = (a.grad.clone(), b.grad.clone())
    assert float(per[0].norm()) == pytest.approx(1.0)
    assert torch.equal(per[1], torch.tensor([0.0, 0.5]))  # untouched: within its own threshold
    assert float(glob[1].norm()) == pytest.approx(0.5 / np.sqrt(9.25))  # scaled by the joint norm
    assert not torch.allclose(per[1], glob[1])


def test_training_clips_each_parameter_separately(monkeypatch):
    calls = []
    real = torch.nn.utils.clip_grad_norm_

    def spy(params, max_norm, *args, **kwargs):
        params = list(params)
        calls.append((len(params), max_norm))
        return real(params, max_norm, *args, **kwargs)

    monkeypatch.setattr(torch.nn.utils, "clip_grad_norm_", spy)
    x, y = tensors(32)
    model = GRUPredictor(10, 8, 1, 10)
    cfg = TrainConfig(epochs=1, clip=0.7)
    train_model(model, x, y, x, y, cfg, torch.Generator(), progress=False)
    n_params = len(list(model.parameters()))
    assert calls == [(1, 0.7)] * (n_params * 2)  # one call per parameter tensor per batch


def test_weight_decay_applies_to_weights_only():
    model = GRUPredictor(10, 8, 2, 10)
    names = dict(model.named_parameters())
    groups = param_groups(model, 1e-4)
    by_id = {id(p): n for n, p in names.items()}
    decayed = {by_id[id(p)] for p in groups[0]["params"]}
    assert groups[0]["weight_decay"] == 1e-4 and groups[1]["weight_decay"] == 0.0
    weights = {f"gru.weight_{k}_l{i}" for k in ("ih", "hh") for i in (0, 1)} | {"head.weight"}
    assert decayed == weights
    assert len(groups[0]["params"]) + len(groups[1]["params"]) == len(names)


def test_half_mse():
    y, t = torch.tensor([[1.0, 2.0], [0.0, 0.0]]), torch.zeros(2, 2)
    assert float(half_mse(y, t)) == pytest.approx(0.5 * (5 + 0) / 2)


def test_init_follows_matlab():
    model = GRUPredictor(10, 8, 1, 10, generator=torch.Generator().manual_seed(0))
    W_hh = model.gru.weight_hh_l0.detach()
    np.testing.assert_allclose((W_hh.T @ W_hh).numpy(), np.eye(8), atol=1e-5)  # orthogonal columns
    assert not model.gru.bias_ih_l0.any() and not model.gru.bias_hh_l0.any() and not model.head.bias.any()


def test_overfitting_a_tiny_batch_drives_the_loss_down_by_orders_of_magnitude():
    inputs, targets, _, _ = windows(21)  # 16 windows: one batch
    assert len(inputs) == 16
    tcfg = TrainConfig(epochs=400, lr=1e-2, lr_step=1000, weight_decay=0.0)
    data = (inputs, targets)
    _, _, hist = fit(replace(PCFG, hidden=32), tcfg, data, data, seed=0, progress=False)
    assert hist.train_loss[-1] < hist.train_loss[0] / 300


def test_same_seed_gives_identical_weights_and_another_seed_does_not():
    inputs, targets, _, _ = windows(60)
    tcfg = TrainConfig(epochs=2)
    data = (inputs, targets)
    runs = [fit(PCFG, tcfg, data, data, seed=s, progress=False)[0] for s in (7, 7, 8)]
    sd = [m.state_dict() for m in runs]
    assert all(torch.equal(sd[0][k], sd[1][k]) for k in sd[0])
    assert not all(torch.equal(sd[0][k], sd[2][k]) for k in sd[0])


def test_seeded_generator_seeds_the_generator_and_torch_from_the_torch_stream():
    seed = Streams(5).int_seed("torch")
    g = seeded_generator(5)
    assert g.initial_seed() == seed
    assert torch.initial_seed() == seed  # the global seed too, for anything drawn without the generator
    assert seeded_generator(6).initial_seed() == Streams(6).int_seed("torch") != seed


def test_too_few_windows_for_one_batch_is_a_user_error():
    x, y = tensors(15)
    with pytest.raises(UserError, match=r"only 15 training windows.*train\.batch_size=16"):
        train_model(GRUPredictor(10, 8, 1, 10), x, y, x, y, TrainConfig(), torch.Generator(), progress=False)


def test_progress_logs_one_line_per_epoch_off_a_terminal(caplog):
    x, y = tensors(16)
    with caplog.at_level(logging.INFO, logger="uuvgrukf.predictor.training"):
        train_model(GRUPredictor(10, 8, 1, 10), x, y, x, y, TrainConfig(epochs=3), torch.Generator(), False)
    lines = [r.getMessage() for r in caplog.records if "epoch" in r.getMessage()]
    assert len(lines) == 3 and lines[0].startswith("epoch 1/3")


def test_progress_bar_shows_epochs_and_batches_instead_of_log_lines_and_does_not_change_training(capsys, caplog):
    x, y = tensors(32)

    def train(progress):
        model = GRUPredictor(10, 8, 1, 10, generator=torch.Generator().manual_seed(1))
        return train_model(model, x, y, x, y, TrainConfig(epochs=3), torch.Generator().manual_seed(2), progress)

    with caplog.at_level(logging.INFO, logger="uuvgrukf.predictor.training"):
        hist = train(True)
    out = capsys.readouterr().out
    assert "train epoch 3/3" in out and "6/6" in out  # the bar's final state: 3 epochs x 2 batches
    assert not [r for r in caplog.records if "epoch" in r.getMessage()]
    logged = train(False)
    assert hist.train_loss == logged.train_loss and hist.val_loss == logged.val_loss


class _Exact(torch.nn.Module):
    """A stand-in model whose normalised output is a fixed array (to check the arithmetic around the model).

    It records every input it is fed in ``_Exact.seen`` (on the class: a copy made for inference records too).
    """

    seen: ClassVar[list[torch.Tensor]] = []

    def __init__(self, y):
        super().__init__()
        self.register_buffer("y", torch.as_tensor(y, dtype=torch.float32))
        self.one = torch.nn.Parameter(torch.ones(()))  # a parameter, like any real model

    def forward(self, x):
        _Exact.seen.append(x)
        return self.one * self.y[: len(x)]


@pytest.mark.parametrize("features", list(Features))
def test_predict_next_turns_a_perfect_normalised_output_into_the_true_next_state(features):
    inputs, targets, hist, nexts = windows(40, features)
    norm = Normaliser.fit(features, inputs, targets)  # a non-trivial mean and std per feature
    model = _Exact(norm.targets(targets))  # what a perfect model outputs for every window
    _Exact.seen.clear()
    pred = predict_next(model, norm, features, hist)
    assert pred.shape == nexts.shape and pred.dtype == np.float64
    np.testing.assert_allclose(pred, nexts, rtol=0, atol=1e-4)  # float32 outputs, de-normalised
    (seen,) = _Exact.seen
    assert seen.shape == inputs.shape
    if features is Features.absolute:  # the model sees the z-scored history
        np.testing.assert_allclose(seen.numpy(), (hist - norm.in_mean) / norm.in_std, rtol=1e-6, atol=1e-6)
    assert predict_next(model, norm, features, hist[:0]).shape == (0, 10)
    # a real GRU: each window is predicted on its own, up to float32 round-off (BLAS blocking depends on the batch)
    gru = GRUPredictor(10, 8, 1, 10, generator=torch.Generator().manual_seed(0))
    np.testing.assert_allclose(predict_next(gru, norm, features, hist[:3]), predict_next(gru, norm, features, hist)[:3],
                               rtol=1e-5, atol=1e-5)


def test_baselines_on_a_straight_constant_velocity_run():
    X = np.zeros((6, 10))
    X[:, 0] = np.arange(6) * 4.0 * 1.5
    X[:, 5] = 1.5
    hist, nxt = X[None, :5], X[5][None]
    np.testing.assert_allclose(constant_velocity(hist, 4.0), nxt, atol=1e-12)
    np.testing.assert_allclose(hold_last(hist)[0, 0], 24.0)


def test_validation_report_statistics():
    features = Features.absolute
    _, _, hist, nexts = windows(30, features)
    norm = Normaliser(np.zeros(10), np.ones(10), np.zeros(10), np.ones(10))
    offset = np.array([0.3, -0.4, 1.2, 0.01, -0.02, 0.1, 0.0, 0.0, 0.0, 0.001])
    model = _Exact(nexts + offset)  # a constant bias on every window
    rep = validation_report(model, norm, features, hist, nexts, 4.0)
    pred = (nexts + offset).astype(np.float32).astype(float)
    np.testing.assert_allclose(rep.r_gru_raw, ((pred - nexts) ** 2).mean(0), rtol=1e-9)  # bias included
    assert rep.errors["gru"]["position_mean_m"] == pytest.approx(1.3, rel=1e-4)
    assert rep.errors["gru"]["heading_rms_rad"] == pytest.approx(0.02, rel=1e-3)
    hold = np.linalg.norm(hist[:, -1, :3] - nexts[:, :3], axis=1).mean()
    assert rep.errors["hold"]["position_mean_m"] == pytest.approx(hold, rel=1e-12)
    assert rep.errors["cv"]["position_mean_m"] < rep.errors["hold"]["position_mean_m"]
    r = rep.ratios()
    assert r["gru/hold"]["position_mean_m"] == pytest.approx(
        rep.errors["gru"]["position_mean_m"] / rep.errors["hold"]["position_mean_m"]
    )
    d = rep.to_dict()
    assert set(d) == {"n_windows", "r_gru_raw", "errors", "ratios"} and d["n_windows"] == len(nexts)
