"""How a training run moves: the optimiser (the paper's Adam with coupled L2, or AdamW), the learning rate of each
batch (the paper's per-epoch steps, or a warm-up and a cosine decay), and early stopping on the validation loss
with the best epoch's weights (``train.*``; used by :func:`uuvgrukf.predictor.training.train_model`)."""

from __future__ import annotations

import copy
import math

import torch

from uuvgrukf.config import LRSchedule, Optimizer, TrainConfig


def param_groups(model: torch.nn.Module, weight_decay: float) -> list[dict]:
    """Two groups: weight decay on weight tensors, none on biases (MATLAB BiasL2Factor 0). Under Adam the decay
    is the paper's coupled L2; under AdamW it is decoupled."""
    decay = [p for n, p in model.named_parameters() if "weight" in n.rsplit(".", 1)[-1]]
    no_decay = [p for n, p in model.named_parameters() if "weight" not in n.rsplit(".", 1)[-1]]
    return [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]


def make_optimizer(model: torch.nn.Module, cfg: TrainConfig) -> torch.optim.Optimizer:
    groups = param_groups(model, cfg.weight_decay)
    if cfg.optimizer is Optimizer.adamw:
        return torch.optim.AdamW(groups, lr=cfg.lr, betas=(0.9, 0.999), eps=1e-8)
    return torch.optim.Adam(groups, lr=cfg.lr, betas=(0.9, 0.999), eps=1e-8)


def batch_lr(cfg: TrainConfig, step: int, n_batches: int) -> float | None:
    """The learning rate of batch ``step`` (0-based over the run) where it is set per batch: the linear warm-up
    (cosine and plateau), then the cosine decay to ``train.lr_min`` over the remaining epochs; None where the
    epoch-level schedule sets it (step, and plateau after its warm-up)."""
    if cfg.schedule is LRSchedule.step:
        return None
    warm = cfg.warmup_epochs * n_batches
    if step < warm:
        return cfg.lr * (step + 1) / warm
    if cfg.schedule is LRSchedule.plateau:
        return None
    total = max(cfg.epochs * n_batches - warm, 1)
    progress = min((step - warm) / total, 1.0)
    return cfg.lr_min + 0.5 * (cfg.lr - cfg.lr_min) * (1.0 + math.cos(math.pi * progress))


class EarlyStopping:
    """The best validation loss so far, its epoch and weights; ``stop`` after ``patience`` epochs without a
    better one (never with patience None)."""

    def __init__(self, patience: int | None, keep: bool) -> None:
        self.patience, self.keep = patience, keep
        self.best, self.best_epoch, self.state, self.bad = math.inf, 0, None, 0

    def update(self, epoch: int, val_loss: float, model: torch.nn.Module) -> bool:
        """Record epoch ``epoch`` (0-based); True when training should stop."""
        if val_loss < self.best:
            self.best, self.best_epoch, self.bad = val_loss, epoch + 1, 0
            if self.keep:
                self.state = copy.deepcopy(model.state_dict())
        else:
            self.bad += 1
        return self.patience is not None and self.bad >= self.patience
