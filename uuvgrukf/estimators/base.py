"""The estimator interface the rollout calls, the ``ideal`` strategy, and stacking of strategies.

An estimator is a pair of pure functions on explicit state: ``init(leader0) -> state`` and
``step(state, inputs) -> (state, X_hat)``. ``X_hat`` is every follower's estimate of the leader state
X = [eta; eta_dot], shape ``(B, F, 10)``. Strategy choice is resolved once, before the time loop.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True)
class StepInputs:
    """What the follower side sees at step k (DESIGN §4, step 2)."""

    k: int
    leader: np.ndarray  # true leader state X, (B, 10): only ``ideal`` may read it between packets
    broadcast: bool  # t_k is a broadcast instant
    received: np.ndarray  # (B, F) bool: the broadcast reached follower f (all False when not a broadcast)
    packet: np.ndarray  # (B, F, 10): the broadcast state as received (truth + positioning noise)

    def rows(self, idx: np.ndarray) -> StepInputs:
        return StepInputs(self.k, self.leader[idx], self.broadcast, self.received[idx], self.packet[idx])


class Estimator(Protocol):
    name: str

    def init(self, leader0: np.ndarray, n_followers: int) -> Any: ...

    def step(self, state: Any, inputs: StepInputs) -> tuple[Any, np.ndarray]: ...


class Ideal:
    """Ideal communication (MATH §5.1): every follower sees the true leader state every step."""

    name = "ideal"

    def init(self, leader0: np.ndarray, n_followers: int) -> int:
        return n_followers

    def step(self, state: int, inputs: StepInputs) -> tuple[int, np.ndarray]:
        X = np.broadcast_to(inputs.leader[:, None, :], (inputs.leader.shape[0], state, 10))
        return state, X


class Stacked:
    """Several strategies side by side on row blocks of one batch (paired comparison).

    ``blocks`` pairs each strategy with the integer row indices it serves; together they cover every row once.
    """

    name = "stacked"

    def __init__(self, blocks: list[tuple[Estimator, np.ndarray]]) -> None:
        self.blocks = blocks

    def init(self, leader0: np.ndarray, n_followers: int) -> tuple:
        return tuple(est.init(leader0[sl], n_followers) for est, sl in self.blocks)

    def step(self, state: tuple, inputs: StepInputs) -> tuple[tuple, np.ndarray]:
        B, F = inputs.received.shape
        X = np.empty((B, F, 10))
        new = []
        for (est, sl), st in zip(self.blocks, state, strict=True):
            st, X[sl] = est.step(st, inputs.rows(sl))
            new.append(st)
        return tuple(new), X


def select(estimator: Estimator, mask: np.ndarray, new: Any, old: Any) -> Any:
    """The estimator state that is ``new`` for the (row, follower) pairs of ``mask`` ``(B, F)`` and ``old``
    elsewhere (the delivery layer fuses a packet for some followers at a step, :mod:`uuvgrukf.sim.delivery`).

    A state is a dataclass of arrays whose first two axes are (row, follower), a bare such array, or, for
    :class:`Stacked`, a tuple of its blocks' states; a state without arrays (``ideal``) is ``new``."""
    if mask.all():
        return new
    if not mask.any():
        return old
    if isinstance(estimator, Stacked):
        return tuple(select(est, mask[sl], n, o) for (est, sl), n, o in zip(estimator.blocks, new, old, strict=True))
    if isinstance(new, np.ndarray):
        return np.where(mask.reshape(mask.shape + (1,) * (new.ndim - 2)), new, old)
    if dataclasses.is_dataclass(new):
        return dataclasses.replace(new, **{f.name: select(estimator, mask, getattr(new, f.name), getattr(old, f.name))
                                          for f in dataclasses.fields(new)})
    return new
