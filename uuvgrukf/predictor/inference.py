"""The trained predictors as the online estimators use them (DESIGN §6), torch-free: :class:`TrainedGRU` (the
paper's next-state design) and :class:`ResidualGRU` (the residual design), and their batched predictions.

A predictor loaded by :func:`uuvgrukf.predictor.checkpoint.load_predictor` holds a
:class:`~uuvgrukf.predictor.numpy_gru.NumpyGRU`; :func:`forward` also takes a torch module (training's validation
and the tests), so training imports these from here and evaluate never imports torch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uuvgrukf.config import Features, GainKind
from uuvgrukf.predictor.features import MIRROR, Normaliser, decode, encode, history_length
from uuvgrukf.predictor.numpy_gru import NumpyGRU
from uuvgrukf.predictor.residual import inputs
from uuvgrukf.state import N_STATE

MIRROR_IN = np.append(MIRROR, 1.0)  # the flag is unchanged by a mirror image


def forward(model, x: np.ndarray) -> np.ndarray:
    """The model's float64 output for normalised inputs ``x (B, W, n_in)``: a :class:`NumpyGRU` as it is, a torch
    ``GRUPredictor`` through a float64 NumpyGRU copy of its weights (so that training's validation computes the
    bits evaluate computes), any other torch module in torch, float64 (a float32 one through a float64 copy)."""
    if not isinstance(model, NumpyGRU):
        from uuvgrukf.predictor.model import GRUPredictor  # a torch module was passed: torch is loaded already

        if not isinstance(model, GRUPredictor):
            return _torch_forward(model, x)
        model = NumpyGRU.from_module(model)
    return model(x)


def _torch_forward(model, x: np.ndarray) -> np.ndarray:
    import torch

    from uuvgrukf.predictor.training import inference_copy

    if any(t.dtype != torch.float64 for t in [*model.parameters(), *model.buffers()]):
        model = inference_copy(model)
    with torch.no_grad():
        return model(torch.as_tensor(x, dtype=torch.float64)).numpy()


def predict_next(
    model, normaliser: Normaliser, features: Features, histories: np.ndarray, mirror: bool = False,
) -> np.ndarray:
    """Absolute next states from absolute histories in one float64 forward (:func:`forward`).

    ``mirror`` (increment features): the prediction is averaged with the mirror image of the prediction for the
    mirrored history, ``(f(x) + MIRROR f(MIRROR x)) / 2``, which makes the predictor exactly mirror-equivariant:
    a left turn is predicted as the mirror image of the right turn. Shapes: ``(M, L, 10) -> (M, 10)``.
    """
    histories = np.asarray(histories, dtype=float)
    if len(histories) == 0:
        return np.empty((0, N_STATE))
    raw = encode(features, histories)
    if mirror and features is not Features.increment:
        raise ValueError("mirror-averaged prediction needs increment features")
    if mirror:
        both = normaliser.outputs(forward(model, normaliser.inputs(np.concatenate([raw, raw * MIRROR]))))
        m = len(raw)
        out = 0.5 * (both[:m] + both[m:] * MIRROR)
    else:
        out = normaliser.outputs(forward(model, normaliser.inputs(raw)))
    return decode(features, histories, out)


@dataclass(frozen=True)
class TrainedGRU:
    """A trained GRU ready for the online estimator: ``predict(histories (M, L, 10)) -> (M, 10)``.

    ``model``: a :class:`NumpyGRU` when loaded (any model :func:`forward` takes); ``mirror``: predictions are
    mirror-averaged (see :func:`predict_next`); ``ranges``: the plan parameters it was trained on
    (:mod:`uuvgrukf.predictor.coverage`).
    """

    model: NumpyGRU
    normaliser: Normaliser
    features: Features
    window: int
    sample_period_s: float
    r_gru: np.ndarray  # floored R_gru diagonal (10,), MATH §7
    r_gru_raw: np.ndarray  # per-feature validation MSE (10,)
    mirror: bool = False
    ranges: dict | None = None
    input_noise: list[float] | None = None  # train.input_noise the histories were made with (None: exact)

    @property
    def history_length(self) -> int:
        return history_length(self.features, self.window)

    def predict(self, histories: np.ndarray) -> np.ndarray:
        return predict_next(self.model, self.normaliser, self.features, histories, self.mirror)


def predict_residuals(model, normaliser: Normaliser, raw_inputs: np.ndarray, n_h: int, variance: bool,
                      symmetric: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """Residuals ``(M, H, 10)`` (and variances, or None) in float64 (:func:`forward`); ``symmetric`` averages the
    prediction with the mirror image of the prediction for the mirrored inputs (exactly mirror-equivariant)."""
    if len(raw_inputs) == 0:
        return np.empty((0, n_h, N_STATE)), (np.empty((0, n_h, N_STATE)) if variance else None)
    batches = [raw_inputs, raw_inputs * MIRROR_IN] if symmetric else [raw_inputs]
    out = forward(model, normaliser.inputs(np.concatenate(batches)))
    m, size = len(raw_inputs), n_h * N_STATE
    mean = normaliser.outputs(out[:, :size]).reshape(-1, n_h, N_STATE)
    var = None
    if variance:
        var = (np.exp(out[:, size:]) * normaliser.out_std**2).reshape(-1, n_h, N_STATE)
    if symmetric:
        mean = 0.5 * (mean[:m] + mean[m:] * MIRROR)
        var = None if var is None else 0.5 * (var[:m] + var[m:])
    return mean, var


@dataclass(frozen=True)
class ResidualGRU:
    """A trained residual predictor ready for the online estimators.

    ``gain`` (``predictor.gain``) picks gru_kf's weight on the predicted residual, :attr:`gains`: the calibrated
    slope, or Q / (Q + R). :attr:`scale` and :attr:`noise` are what hybrid's gate uses: the residual it gates
    (scaled by the slope when calibrated) and that residual's error (R_calibrated, or R).
    """

    model: NumpyGRU  # as in TrainedGRU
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
