"""Training and validation of the residual predictor (:mod:`uuvgrukf.predictor.residual`); the trained model as
the online estimators use it is :class:`uuvgrukf.predictor.inference.ResidualGRU` (re-exported here).

Loss: the paper's half-MSE on the z-scored residuals of every horizon, or with ``predictor.variance`` the
Gaussian negative log-likelihood 0.5 (log s^2 + (y - mu)^2 / s^2) of a mean and a log-variance head.
Validation gives, per horizon h and state component: R_h, the mean squared error of the GRU's residual
(what gru_kf uses as the GRU's measurement noise), and on the training split Q_h, the kinematic prediction's
own mean squared error (its residual's second moment, what the kinematic prior is worth); the gain
G_h = Q_h / (Q_h + R_h) fuses the two per component (``predictor.gain=qr``). ``predictor.gain=calibrated`` (the
default) weighs the residual by its validation slope instead (:func:`calibrated_gain`), which does not shrink an
already shrunk MSE output a second time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from uuvgrukf.predictor.features import INCREMENT_STD_FLOOR, Normaliser
from uuvgrukf.predictor.inference import MIRROR_IN, ResidualGRU, predict_residuals  # noqa: F401 (re-exported)
from uuvgrukf.predictor.model import GRUPredictor
from uuvgrukf.predictor.residual import N_IN
from uuvgrukf.predictor.training import TrainHistory, half_mse, seeded_generator, train_model
from uuvgrukf.state import N_STATE

RESIDUAL_STD_FLOOR = np.array([1e-3] * 3 + [1e-4] * 2 + [1e-4] * 3 + [1e-5] * 2)  # [m, rad, m/s, rad/s]


def gaussian_nll(out: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of the summed 0.5 (log s^2 + (y - mu)^2 / s^2); ``out`` = [mu, log s^2]."""
    mu, log_var = out.chunk(2, dim=1)
    return 0.5 * (log_var + (y - mu) ** 2 * torch.exp(-log_var)).sum(dim=1).mean()


def fit_normaliser(inputs: np.ndarray, targets: np.ndarray) -> Normaliser:
    x = inputs.reshape(-1, N_IN)
    y = targets.reshape(len(targets), -1)
    n_h = targets.shape[1]
    in_floor = np.append(INCREMENT_STD_FLOOR, 1e-3)
    return Normaliser(x.mean(0), np.maximum(x.std(0), in_floor), y.mean(0),
                      np.maximum(y.std(0), np.tile(RESIDUAL_STD_FLOOR, n_h)))


def fit(pcfg, tcfg, train: tuple[np.ndarray, np.ndarray], val: tuple[np.ndarray, np.ndarray], seed: int,
        progress: bool | None = None) -> tuple[GRUPredictor, Normaliser, TrainHistory]:
    """Normaliser and model on raw ``(inputs (n, W, 11), targets (n, H, 10))``."""
    generator = seeded_generator(seed)
    normaliser = fit_normaliser(*train)
    n_out = train[1].shape[1] * N_STATE * (2 if pcfg.variance else 1)
    model = GRUPredictor(N_IN, pcfg.hidden, pcfg.layers, n_out, generator=generator)

    def tensors(inputs: np.ndarray, targets: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.as_tensor(normaliser.inputs(inputs), dtype=torch.float32)
        y = torch.as_tensor(normaliser.targets(targets.reshape(len(targets), -1)), dtype=torch.float32)
        return x, y

    loss = gaussian_nll if pcfg.variance else half_mse
    history = train_model(model, *tensors(*train), *tensors(*val), tcfg, generator, progress, loss)
    return model, normaliser, history


def calibrated_gain(pred: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Per horizon and component, the least-squares slope (through 0) of the true residual on the predicted one,
    sum(p t) / sum(p^2), clipped to [0, 1] ``(H, 10)``: the weight that minimises the squared error of
    g * p as an estimate of t. An MSE-trained regressor's output is already shrunk towards 0 by what it cannot
    predict, so its slope is near 1 where it is informative; noise gives ~0. The clip keeps the correction a
    shrinkage (a slope above 1, an under-confident output, is not scaled up). 0 where the predictions are all 0.
    Shapes: ``(n, H, 10), (n, H, 10) -> (H, 10)``."""
    num, den = (pred * targets).sum(0), (pred**2).sum(0)
    slope = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
    return np.clip(slope, 0.0, 1.0)


@dataclass(frozen=True)
class Calibration:
    """Per horizon ``(H, 10)``: R_h (the GRU residual's validation MSE), Q_h (the kinematic prediction's own MSE),
    the calibrated slope and the MSE of the residual scaled by it; the sigma calibration with a variance head."""

    R: np.ndarray
    Q: np.ndarray
    slope: np.ndarray
    R_calibrated: np.ndarray
    within_1sigma: float | None = None
    within_2sigma: float | None = None

    @property
    def gains(self) -> np.ndarray:
        return self.Q / (self.Q + self.R)


def calibrate(pred: np.ndarray, var: np.ndarray | None, val_targets: np.ndarray,
              train_targets: np.ndarray) -> Calibration:
    err = val_targets - pred
    floor = RESIDUAL_STD_FLOOR**2
    R = np.maximum((err**2).mean(0), floor)
    Q = np.maximum((train_targets**2).mean(0), floor)
    slope = calibrated_gain(pred, val_targets)
    R_cal = np.maximum(((val_targets - slope * pred) ** 2).mean(0), floor)
    if var is None:
        return Calibration(R, Q, slope, R_cal)
    z = np.abs(err) / np.sqrt(var)
    return Calibration(R, Q, slope, R_cal, float((z <= 1).mean()), float((z <= 2).mean()))
