"""Training and validation of the residual predictor (:mod:`uuvgrukf.predictor.residual`), and the trained
model as the online estimators use it.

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

from uuvgrukf.config import Features, GainKind
from uuvgrukf.predictor.features import INCREMENT_STD_FLOOR, MIRROR, Normaliser
from uuvgrukf.predictor.model import GRUPredictor
from uuvgrukf.predictor.residual import N_IN, inputs
from uuvgrukf.predictor.training import TrainHistory, half_mse, inference_copy, seeded_generator, train_model
from uuvgrukf.state import N_STATE

RESIDUAL_STD_FLOOR = np.array([1e-3] * 3 + [1e-4] * 2 + [1e-4] * 3 + [1e-5] * 2)  # [m, rad, m/s, rad/s]
MIRROR_IN = np.append(MIRROR, 1.0)  # the flag is unchanged by a mirror image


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


def predict_residuals(model: torch.nn.Module, normaliser: Normaliser, raw_inputs: np.ndarray, n_h: int,
                      variance: bool, symmetric: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """Residuals ``(M, H, 10)`` (and variances, or None) in float64; ``symmetric`` averages the prediction
    with the mirror image of the prediction for the mirrored inputs (exactly mirror-equivariant)."""
    if len(raw_inputs) == 0:
        return np.empty((0, n_h, N_STATE)), (np.empty((0, n_h, N_STATE)) if variance else None)
    if any(t.dtype != torch.float64 for t in model.parameters()):
        model = inference_copy(model)
    batches = [raw_inputs, raw_inputs * MIRROR_IN] if symmetric else [raw_inputs]
    x = torch.as_tensor(normaliser.inputs(np.concatenate(batches)), dtype=torch.float64)
    with torch.no_grad():
        out = model(x).numpy()
    m, size = len(raw_inputs), n_h * N_STATE
    mean = normaliser.outputs(out[:, :size]).reshape(-1, n_h, N_STATE)
    var = None
    if variance:
        var = (np.exp(out[:, size:]) * normaliser.out_std**2).reshape(-1, n_h, N_STATE)
    if symmetric:
        mean = 0.5 * (mean[:m] + mean[m:] * MIRROR)
        var = None if var is None else 0.5 * (var[:m] + var[m:])
    return mean, var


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


@dataclass(frozen=True)
class ResidualGRU:
    """A trained residual predictor ready for the online estimators.

    ``gain`` (``predictor.gain``) picks gru_kf's weight on the predicted residual, :attr:`gains`: the calibrated
    slope, or Q / (Q + R). :attr:`scale` and :attr:`noise` are what hybrid's gate uses: the residual it gates
    (scaled by the slope when calibrated) and that residual's error (R_calibrated, or R).
    """

    model: GRUPredictor  # float64 inference copy
    normaliser: Normaliser
    window: int
    sample_period_s: float
    horizons_s: list[float]
    symmetric: bool
    variance: bool
    R: np.ndarray  # (H, 10) the GRU residual's mean squared error per horizon (validation)
    Q: np.ndarray  # (H, 10) the kinematic prediction's own (training split)
    ranges: dict | None = None
    slope: np.ndarray | None = None  # (H, 10) the calibrated gain (validation); None in a checkpoint without it
    R_calibrated: np.ndarray | None = None  # (H, 10) MSE of slope * residual (validation)
    gain: GainKind = GainKind.qr
    input_noise: list[float] | None = None  # train.input_noise the histories were made with
    target = "residual"  # class constants, not fields: what the estimators and evaluate ask of a predictor
    features = Features.increment

    @property
    def history_length(self) -> int:
        return self.window + 1

    @property
    def calibrated(self) -> bool:
        return self.gain is GainKind.calibrated

    @property
    def gains(self) -> np.ndarray:
        """gru_kf's weight per horizon and component ``(H, 10)``."""
        return self.slope if self.calibrated else self.Q / (self.Q + self.R)

    @property
    def scale(self) -> np.ndarray:
        return self.slope if self.calibrated else np.ones_like(self.R)

    @property
    def noise(self) -> np.ndarray:
        return self.R_calibrated if self.calibrated else self.R

    def predict(self, windows: np.ndarray, flags: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Residuals (and variances, or None) ``(M, H, 10)`` in the anchor's heading frame for flagged
        histories ``(M, L, 10)``, ``(M, L)`` that end at their anchor."""
        return predict_residuals(self.model, self.normaliser, inputs(windows, flags), len(self.horizons_s),
                                 self.variance, self.symmetric)
