"""The paper's MATLAB ``trainingOptions`` ported to PyTorch line by line (MATH §6), and the validation report.

adam, InitialLearnRate 1e-3, piecewise x0.1 every 2 epochs, MiniBatchSize 16 (last partial batch dropped),
GradientThreshold 1 with 'l2norm' (per parameter), L2Regularization 1e-4 on weights, Shuffle 'once',
regressionLayer half-MSE.
"""

from __future__ import annotations

import copy
import logging
import math
import sys
from dataclasses import asdict, dataclass, field

import numpy as np
import torch

from uuvgrukf.config import Features, LRSchedule, PredictorConfig, TrainConfig
from uuvgrukf.errors import UserError
from uuvgrukf.kernels.kinematics import wrap_angle
from uuvgrukf.predictor.features import MIRROR, Normaliser
from uuvgrukf.predictor.inference import TrainedGRU, predict_next  # noqa: F401 (torch-free, re-exported)
from uuvgrukf.predictor.model import GRUPredictor
from uuvgrukf.predictor.schedule import EarlyStopping, batch_lr, make_optimizer, param_groups  # noqa: F401 (re-exported)
from uuvgrukf.state import ANGLES, N_STATE
from uuvgrukf.streams import Streams

log = logging.getLogger(__name__)


@dataclass
class TrainHistory:
    """Per-epoch record of one training run, and the epoch whose weights were kept."""

    lr: list[float] = field(default_factory=list)  # learning rate at each epoch's first batch
    train_loss: list[float] = field(default_factory=list)  # mean loss over the epoch's batches
    val_loss: list[float] = field(default_factory=list)  # loss on the validation windows after the epoch
    batches_per_epoch: int = 0
    n_train: int = 0
    n_val: int = 0
    best_epoch: int = 0  # 1-based epoch of the lowest validation loss
    kept_epoch: int = 0  # 1-based epoch whose weights the model has (best_epoch with train.keep_best, else the last)
    stopped_early: bool = False  # train.patience ended the run before train.epochs

    def to_dict(self) -> dict:
        return asdict(self)

    def record(self, cfg: TrainConfig) -> dict:
        """The model card's account of how training went: epochs run, the best and the kept epoch, early
        stopping, the optimiser and schedule, and the noise the histories carried (``train.input_noise``)."""
        return {"epochs_run": len(self.val_loss), "best_epoch": self.best_epoch, "kept_epoch": self.kept_epoch,
                "stopped_early": self.stopped_early, "best_val_loss": min(self.val_loss, default=None),
                "optimizer": cfg.optimizer.value, "schedule": cfg.schedule.value, "input_noise": cfg.input_noise}


def half_mse(y: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """MATLAB ``regressionLayer``: 0.5 * sum over responses of (y - t)^2, averaged over the mini-batch."""
    return 0.5 * ((y - t) ** 2).sum(dim=1).mean()


def clip_per_parameter(params: list[torch.nn.Parameter], clip: float) -> None:
    """MATLAB 'l2norm': rescale each parameter's gradient separately to norm <= clip (not the joint norm)."""
    for p in params:
        torch.nn.utils.clip_grad_norm_([p], clip)


def batch_order(n: int, cfg: TrainConfig, generator: torch.Generator) -> list[torch.Tensor]:
    """Index batches: one seeded permutation (``train.shuffle``), cut into ``train.batch_size`` pieces. The paper
    draws it once ('once'); with ``train.reshuffle`` every epoch draws its own from the same generator."""
    order = torch.randperm(n, generator=generator) if cfg.shuffle else torch.arange(n)
    n_batches = n // cfg.batch_size if cfg.drop_last else math.ceil(n / cfg.batch_size)
    return [order[i * cfg.batch_size:(i + 1) * cfg.batch_size] for i in range(n_batches)]


def _evaluate_loss(model: torch.nn.Module, x: torch.Tensor, y: torch.Tensor, loss_fn) -> float:
    if len(x) == 0:
        return float("nan")
    model.eval()
    with torch.no_grad():
        loss = float(loss_fn(model(x), y))
    model.train()
    return loss


def train_model(
    model: torch.nn.Module,
    x: torch.Tensor,
    y: torch.Tensor,
    x_val: torch.Tensor,
    y_val: torch.Tensor,
    cfg: TrainConfig,
    generator: torch.Generator,
    progress: bool | None = None,
    loss_fn=None,
) -> TrainHistory:
    """Train on normalised float32 tensors ``x (n, W, 10)``, ``y (n, 10)``; validate on ``x_val, y_val`` after
    every epoch.

    ``loss_fn(output, target)``: the paper's half-MSE by default. The schedule is ``train.schedule``; with
    ``train.patience`` training stops after that many epochs without a better validation loss, and with
    ``train.keep_best`` the model ends with the best validation epoch's weights.

    ``progress``: a rich bar (True), log lines per epoch (False), or decide by whether stdout is a terminal.
    """
    loss_fn = loss_fn or half_mse
    n = len(x)
    need = cfg.batch_size if cfg.drop_last else 1
    if n < need:
        raise UserError(
            f"only {n} training windows, but one batch needs train.batch_size={cfg.batch_size} windows "
            f"(the last partial batch is dropped); use more or longer episodes, a smaller predictor.window "
            f"or a smaller train.batch_size"
        )
    if (cfg.patience is not None or cfg.keep_best) and len(x_val) == 0:
        raise UserError("train.patience and train.keep_best need validation windows, and there are none")
    batches = batch_order(n, cfg, generator)
    params = list(model.parameters())
    opt = make_optimizer(model, cfg)
    if cfg.schedule is LRSchedule.step:
        sched = torch.optim.lr_scheduler.StepLR(opt, step_size=cfg.lr_step, gamma=cfg.lr_gamma)
    elif cfg.schedule is LRSchedule.plateau:
        sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=cfg.lr_gamma, patience=cfg.lr_step)
    hist = TrainHistory(batches_per_epoch=len(batches), n_train=n, n_val=len(x_val))
    stopper = EarlyStopping(cfg.patience, cfg.keep_best)
    bar = _Progress(cfg.epochs, len(batches), sys.stdout.isatty() if progress is None else progress)
    model.train()
    step = 0
    with bar:
        for epoch in range(cfg.epochs):
            if cfg.reshuffle and epoch > 0:
                batches = batch_order(n, cfg, generator)
            lr = None
            total = 0.0
            for b, idx in enumerate(batches):
                set_lr = batch_lr(cfg, step, len(batches))
                if set_lr is not None:
                    for group in opt.param_groups:
                        group["lr"] = set_lr
                lr = opt.param_groups[0]["lr"] if lr is None else lr
                loss = loss_fn(model(x[idx]), y[idx])
                opt.zero_grad(set_to_none=True)
                loss.backward()
                clip_per_parameter(params, cfg.clip)
                opt.step()
                total += loss.item()
                step += 1
                bar.batch(epoch, b, loss.item())
            hist.lr.append(float(lr))
            hist.train_loss.append(total / len(batches))
            hist.val_loss.append(_evaluate_loss(model, x_val, y_val, loss_fn))
            if cfg.schedule is LRSchedule.step:
                sched.step()  # piecewise schedule: once per epoch
            elif cfg.schedule is LRSchedule.plateau and epoch + 1 >= cfg.warmup_epochs:
                sched.step(hist.val_loss[-1])
            stop = stopper.update(epoch, hist.val_loss[-1], model)
            bar.epoch(epoch, hist)
            if stop and epoch + 1 < cfg.epochs:
                hist.stopped_early = True
                log.info("early stopping after epoch %d: no better validation loss for %d epochs (best: epoch %d)",
                         epoch + 1, cfg.patience, stopper.best_epoch)
                break
    hist.best_epoch = stopper.best_epoch
    hist.kept_epoch = len(hist.val_loss)
    if cfg.keep_best and stopper.state is not None:
        model.load_state_dict(stopper.state)
        hist.kept_epoch = stopper.best_epoch
    model.eval()
    return hist


class _Progress:
    """A rich progress bar (epoch, batch, loss) on a terminal; one ``logging`` line per epoch otherwise."""

    def __init__(self, epochs: int, batches: int, rich_bar: bool) -> None:
        self.epochs, self.batches, self.rich_bar = epochs, batches, rich_bar
        self._bar = None

    def __enter__(self) -> _Progress:
        if self.rich_bar:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(
                TextColumn("[bold]train[/] epoch {task.fields[epoch]}/{task.fields[epochs]}"),
                BarColumn(), MofNCompleteColumn(), TextColumn("loss {task.fields[loss]:.4g}"),
                TextColumn("val {task.fields[val]:.4g} (best: epoch {task.fields[best]})"),
                TimeRemainingColumn(), transient=False,
            )
            self._bar.__enter__()
            self._task = self._bar.add_task(
                "train", total=self.epochs * self.batches, epoch=1, epochs=self.epochs, loss=float("nan"),
                val=float("nan"), best="-",
            )
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.__exit__(*exc)

    def batch(self, epoch: int, b: int, loss: float) -> None:
        if self._bar is not None:
            self._bar.update(self._task, advance=1, epoch=epoch + 1, loss=loss)

    def epoch(self, epoch: int, hist: TrainHistory) -> None:
        val = [v if math.isfinite(v) else math.inf for v in hist.val_loss]
        best = 1 + val.index(min(val))
        if self._bar is not None:
            self._bar.update(self._task, val=hist.val_loss[-1], best=best)
        else:
            log.info(
                "epoch %d/%d: lr %.3g, train loss %.5g, val loss %.5g (best: epoch %d; %d batches)",
                epoch + 1, self.epochs, hist.lr[-1], hist.train_loss[-1], hist.val_loss[-1], best, self.batches,
            )


def seeded_generator(seed: int) -> torch.Generator:
    """The one seeding block: torch's global seed and a Generator for init and the shuffle, from ``seed``."""
    torch_seed = Streams(seed).int_seed("torch")
    torch.manual_seed(torch_seed)
    return torch.Generator().manual_seed(torch_seed)


def fit(
    pcfg: PredictorConfig,
    tcfg: TrainConfig,
    train: tuple[np.ndarray, np.ndarray],
    val: tuple[np.ndarray, np.ndarray],
    seed: int,
    progress: bool | None = None,
) -> tuple[GRUPredictor, Normaliser, TrainHistory]:
    """Fit the normaliser on the raw training ``(inputs, targets)``, build the model and train it.

    With ``tcfg.mirror`` (increment features) every training window is joined by its mirror image (a left turn
    for a right turn), so the normaliser and the network see both turn directions equally.
    """
    generator = seeded_generator(seed)
    if tcfg.mirror:
        if pcfg.features is not Features.increment:
            raise UserError("train.mirror=true needs predictor.features=increment")
        train = (np.concatenate([train[0], train[0] * MIRROR]), np.concatenate([train[1], train[1] * MIRROR]))
    normaliser = Normaliser.fit(pcfg.features, *train)
    model = GRUPredictor(N_STATE, pcfg.hidden, pcfg.layers, N_STATE, generator=generator)

    def tensors(inputs: np.ndarray, targets: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.as_tensor(normaliser.inputs(inputs), dtype=torch.float32)
        return x, torch.as_tensor(normaliser.targets(targets), dtype=torch.float32)

    history = train_model(model, *tensors(*train), *tensors(*val), tcfg, generator, progress)
    return model, normaliser, history


def inference_copy(model: torch.nn.Module) -> torch.nn.Module:
    """A float64 copy of a trained model for prediction in torch (training stays float32; a loaded predictor
    holds a :class:`~uuvgrukf.predictor.numpy_gru.NumpyGRU` instead).

    In float64 a row's prediction does not depend, to ~1e-15, on how many rows one call holds, so a run split
    into chunks of episodes gives the same GRU estimates as one batch.
    """
    return copy.deepcopy(model).double().eval()


# ---------------------------------------------------------------------------------------------------------
# validation: R_gru and one-period-ahead errors next to two baselines


def hold_last(histories: np.ndarray) -> np.ndarray:
    """Baseline: the next sample equals the last one."""
    return np.asarray(histories, dtype=float)[:, -1].copy()


def constant_velocity(histories: np.ndarray, period_s: float) -> np.ndarray:
    """Baseline: eta advances by period * eta_dot of the last sample; eta_dot is held."""
    out = hold_last(histories)
    out[:, :5] += period_s * out[:, 5:]
    return out


def _residual(pred: np.ndarray, nexts: np.ndarray) -> np.ndarray:
    res = pred - nexts
    res[:, ANGLES] = wrap_angle(res[:, ANGLES])
    return res


def prediction_errors(pred: np.ndarray, nexts: np.ndarray) -> dict[str, float]:
    """One-period-ahead position error (mean 3-D Euclidean, RMSE) and heading error (RMS, wrapped)."""
    res = _residual(pred, nexts)
    dist = np.linalg.norm(res[:, :3], axis=1)
    return {
        "position_mean_m": float(dist.mean()),
        "position_rmse_m": float(np.sqrt((dist**2).mean())),
        "heading_rms_rad": float(np.sqrt((res[:, 4] ** 2).mean())),
    }


@dataclass(frozen=True)
class ValidationReport:
    """R_gru (raw, ``(10,)``) and the GRU's errors next to the hold-last and constant-velocity baselines."""

    r_gru_raw: np.ndarray
    errors: dict[str, dict[str, float]]  # "gru", "hold", "cv" -> prediction_errors
    n_windows: int

    def ratios(self) -> dict[str, dict[str, float]]:
        """GRU error / baseline error per quantity (< 1: the GRU is better)."""
        g = self.errors["gru"]
        return {
            f"gru/{b}": {k: (g[k] / v if v > 0 else float("inf")) for k, v in self.errors[b].items()}
            for b in ("hold", "cv")
        }

    def to_dict(self) -> dict:
        return {
            "n_windows": self.n_windows,
            "r_gru_raw": [float(v) for v in self.r_gru_raw],
            "errors": self.errors,
            "ratios": self.ratios(),
        }


def validation_report(
    model: torch.nn.Module,
    normaliser: Normaliser,
    features: Features,
    histories: np.ndarray,
    nexts: np.ndarray,
    period_s: float,
    mirror: bool = False,
) -> ValidationReport:
    """Evaluate the absolute next-state prediction on held-out windows ``(n, L, 10)``, ``(n, 10)``, as the
    online estimator will make it (float64 in the numpy forward evaluate runs, mirror-averaged with ``mirror``)."""
    if len(histories) == 0:
        raise ValueError("validation_report needs at least one window")
    pred = predict_next(model, normaliser, features, histories, mirror)
    r_gru_raw = (_residual(pred, nexts) ** 2).mean(axis=0)  # mean squared residual, bias included
    errors = {
        "gru": prediction_errors(pred, nexts),
        "hold": prediction_errors(hold_last(histories), nexts),
        "cv": prediction_errors(constant_velocity(histories, period_s), nexts),
    }
    return ValidationReport(r_gru_raw=r_gru_raw, errors=errors, n_windows=len(histories))
