"""The ``predictor`` and ``train`` groups: what the GRU is (either design) and how it is fitted (MATH §6)."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from uuvgrukf.config.rules import require, require_positive, require_range


class PredictorTarget(enum.Enum):
    """What the GRU predicts: the next state (the paper's design) or the residual of the kinematic prediction
    at several horizons (uuvgrukf.predictor.residual)."""

    next = "next"
    residual = "residual"


class HistoryKind(enum.Enum):
    """The GRU's history: ``plain`` (packets and, at losses, the estimates) or ``flagged`` (packets, kinematic
    fills at losses and a received flag per slot; never an estimate)."""

    plain = "plain"
    flagged = "flagged"


class GainKind(enum.Enum):
    """How ``gru_kf`` (and ``hybrid``) of the residual design weigh the GRU's predicted residual: the
    least-squares slope of the true residual on the predicted one on validation data, clipped to [0, 1]
    (``calibrated``), or the Kalman gain Q_j / (Q_j + R_j) (``qr``, which shrinks an already shrunk MSE output a
    second time; kept for comparison)."""

    calibrated = "calibrated"
    qr = "qr"


class Optimizer(enum.Enum):
    """``adam`` with coupled L2 on the weights (the paper's MATLAB adam) or ``adamw`` (decoupled weight decay)."""

    adam = "adam"
    adamw = "adamw"


class LRSchedule(enum.Enum):
    """``step``: x lr_gamma every lr_step epochs (the paper's piecewise); ``cosine``: linear warm-up over
    warmup_epochs, then a cosine decay to lr_min, per batch; ``plateau``: warm-up, then x lr_gamma when the
    validation loss has not improved for lr_step epochs."""

    step = "step"
    cosine = "cosine"
    plateau = "plateau"


class Features(enum.Enum):
    """GRU features (MATH §6): the paper's z-scored [eta; eta_dot] or heading-frame increments."""

    absolute = "absolute"
    increment = "increment"


@dataclass(frozen=True)
class PredictorConfig:
    features: Features = Features.increment
    hidden: int = 128
    layers: int = 1
    window: int = 10  # W samples at the broadcast spacing
    sample_period_s: float = 4.0  # spacing of the GRU samples [s]
    # mirror-equivariant prediction: average f(x) with the mirror of f(mirrored x) (increment features only)
    symmetric: bool = True
    target: PredictorTarget = PredictorTarget.next  # residual: the second design (conf/predictor/residual.yaml)
    history: HistoryKind = HistoryKind.plain  # flagged goes with target=residual
    horizons_s: list[float] = field(default_factory=lambda: [4.0])  # residual: direct heads, k * sample_period_s
    variance: bool = False  # residual: a variance head trained with the Gaussian negative log-likelihood
    gain: GainKind = GainKind.calibrated  # residual: gru_kf's weight on the GRU's residual (GainKind)

    def check(self) -> None:
        require(self.hidden >= 1 and self.layers >= 1, "predictor.hidden and predictor.layers must be >= 1")
        require(self.window >= 1, f"predictor.window must be >= 1, got {self.window}")
        require(self.sample_period_s > 0, f"predictor.sample_period_s must be > 0, got {self.sample_period_s}")
        residual = self.target is PredictorTarget.residual
        require(residual == (self.history is HistoryKind.flagged),
                "predictor.history=flagged goes with predictor.target=residual (and plain with next)")
        require(not self.variance or residual, "predictor.variance=true needs predictor.target=residual")
        if residual:
            require(self.features is Features.increment, "predictor.target=residual needs predictor.features=increment")
            expected = [self.sample_period_s * (k + 1) for k in range(len(self.horizons_s))]
            require(len(self.horizons_s) >= 1 and all(abs(a - b) < 1e-9 for a, b in zip(self.horizons_s, expected,
                                                                                         strict=True)),
                    f"predictor.horizons_s must be 1, 2, ... times predictor.sample_period_s, got {self.horizons_s}")


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 5
    lr: float = 1e-3
    lr_step: int = 2  # StepLR step_size [epochs]
    lr_gamma: float = 0.1
    batch_size: int = 16
    drop_last: bool = True
    clip: float = 1.0  # per-parameter L2 gradient threshold (MATLAB 'l2norm')
    weight_decay: float = 1e-4  # coupled L2 on weight tensors only
    shuffle: bool = True  # one seeded shuffle ('once')
    # paper preset: train on the first fraction of the paper trajectory's windows, validate on the rest
    single_trajectory: bool = False
    train_fraction: float = 0.8
    # also fit on the mirror image (left turn <-> right turn) of every training window (doubles the training
    # time; the default dataset already draws both turn directions); increment features only
    mirror: bool = False
    loss_rate_range: list[float] = field(default_factory=lambda: [0.0, 0.5])  # residual: random-mask training
    optimizer: Optimizer = Optimizer.adam
    schedule: LRSchedule = LRSchedule.step
    warmup_epochs: int = 0  # cosine / plateau: linear warm-up from lr / (warm-up batches) to lr
    lr_min: float = 0.0  # cosine: the learning rate it decays to
    patience: int | None = None  # stop after this many epochs without a better validation loss; null: never
    keep_best: bool = False  # keep the weights of the best validation epoch (else the last epoch's)
    reshuffle: bool = False  # a new seeded batch order every epoch (the paper: one shuffle, 'once')
    # std of the noise added to the training and validation histories' packets, as channel.noise perturbs a
    # broadcast: [position m, angle rad, speed m/s, rate rad/s]; null: exact packets
    input_noise: list[float] | None = None
    # fit on the first N train episodes only (id order, which interleaves the families; a learning curve on one
    # dataset keeps its validation episodes); null: every train episode
    episodes: int | None = None

    def check(self) -> None:
        require(self.epochs >= 1, f"train.epochs must be >= 1, got {self.epochs}")
        require(self.batch_size >= 1, f"train.batch_size must be >= 1, got {self.batch_size}")
        require(self.lr_step >= 1, f"train.lr_step must be >= 1, got {self.lr_step}")
        require_positive(self, "train", ("lr", "clip"))
        require(0 < self.train_fraction < 1, f"train.train_fraction must be in (0, 1), got {self.train_fraction}")
        require_range("train.loss_rate_range", self.loss_rate_range, lo=0.0)
        require(self.loss_rate_range[1] < 1, "train.loss_rate_range must stay below 1")
        require(self.warmup_epochs >= 0, f"train.warmup_epochs must be >= 0, got {self.warmup_epochs}")
        require(self.warmup_epochs < self.epochs or self.schedule is LRSchedule.step,
                f"train.warmup_epochs ({self.warmup_epochs}) must be below train.epochs ({self.epochs})")
        require(0 <= self.lr_min <= self.lr, f"train.lr_min must be in [0, train.lr], got {self.lr_min}")
        require(self.patience is None or self.patience >= 1,
                f"train.patience must be >= 1 or null (no early stopping), got {self.patience}")
        require(self.episodes is None or self.episodes >= 1,
                f"train.episodes must be >= 1 or null (every train episode), got {self.episodes}")
        require(self.weight_decay >= 0, f"train.weight_decay must be >= 0, got {self.weight_decay}")
        if self.input_noise is not None:
            require(len(self.input_noise) == 4 and all(x >= 0 for x in self.input_noise),
                    "train.input_noise: expected 4 non-negative std values (position, angle, speed, rate), "
                    "like channel.noise")
