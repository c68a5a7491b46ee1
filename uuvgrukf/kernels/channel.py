"""Acoustic channel: broadcast schedule and packet-loss masks (DESIGN §4 step 2, MATH §5, §7, A12).

Masks are drawn once, before the time loop, from a passed ``np.random.Generator``; every model draws a fixed
number of uniforms that does not depend on the loss rate, so the stream stays aligned across settings.
Shapes: broadcast ``(n_steps,)``; lost ``(B, M, L)`` = (episodes, packets, links);
received ``(B, n_steps, L)``.
"""

from __future__ import annotations

import numpy as np

from uuvgrukf.timegrid import steps_per


def broadcast_steps(n_steps: int, dt: float, period_s: float) -> np.ndarray:
    """True at the steps k whose time k dt is a multiple of the broadcast period (k = 0 included).

    Shapes: ``() -> (n_steps,)`` bool.
    """
    m = steps_per(period_s, dt, "the broadcast period")
    return np.arange(n_steps) % m == 0


def _check_rate(loss_rate: float) -> None:
    if not 0.0 <= loss_rate <= 1.0:
        raise ValueError(f"the loss rate must be in [0, 1], got {loss_rate}")


def bernoulli_lost(rng: np.random.Generator, shape: int | tuple[int, ...], loss_rate: float) -> np.ndarray:
    """i.i.d. Bernoulli(loss_rate) losses as u < loss_rate with u = rng.random(shape) (MATH A12).

    Common random numbers: from the same generator state, a lower loss rate loses a subset of the packets a
    higher one loses, and the generator advances by the same number of draws whatever the rate.
    Shapes: ``shape -> shape`` bool.
    """
    _check_rate(loss_rate)
    u = rng.random(shape)
    return u < loss_rate


def gilbert_elliott_lost(
    rng: np.random.Generator, shape: tuple[int, int, int], loss_rate: float, mean_burst: float
) -> np.ndarray:
    """Bursty losses from a two-state Gilbert chain along the packet axis (bad state loses, good receives).

    P(bad -> good) = 1 / mean_burst, P(good -> bad) = loss_rate / (mean_burst (1 - loss_rate)), so the
    stationary loss rate is loss_rate and bursts are geometric with mean mean_burst; the first packet's
    state is drawn from the stationary distribution. loss_rate = 1 loses every packet (a fault test).
    Draws exactly B M L uniforms whatever the parameters.
    Shapes: ``(B, M, L) -> (B, M, L)`` bool.
    """
    if len(shape) != 3:
        raise ValueError(f"shape must be (episodes, packets, links), got {shape}")
    _check_rate(loss_rate)
    if not mean_burst >= 1.0:
        raise ValueError(f"the mean burst length must be >= 1 packet, got {mean_burst}")
    if loss_rate == 1.0:  # total loss, as for Bernoulli: the chain never leaves the bad state
        rng.random(shape)  # the same number of draws as any other rate
        return np.ones(shape, dtype=bool)
    p_bg = 1.0 / mean_burst
    p_gb = loss_rate / (mean_burst * (1.0 - loss_rate))
    if p_gb > 1.0:
        raise ValueError(
            f"loss rate {loss_rate} with mean burst {mean_burst} is infeasible: "
            f"P(good->bad) = {p_gb:.3g} > 1 (need loss_rate <= mean_burst / (mean_burst + 1))"
        )
    u = rng.random(shape)
    lost = np.empty(shape, dtype=bool)
    if shape[1] == 0:
        return lost
    lost[:, 0] = u[:, 0] < loss_rate  # stationary P(bad) = p_gb / (p_gb + p_bg) = loss_rate
    for m in range(1, shape[1]):
        stay_bad = u[:, m] >= p_bg
        go_bad = u[:, m] < p_gb
        lost[:, m] = np.where(lost[:, m - 1], stay_bad, go_bad)
    return lost


def received_mask(broadcast: np.ndarray, lost: np.ndarray) -> np.ndarray:
    """received[b, k, l]: step k is a broadcast instant and its packet reached link l.

    Shapes: ``(n_steps,), (B, M, L) -> (B, n_steps, L)`` with M = broadcast.sum().
    """
    broadcast = np.asarray(broadcast, dtype=bool)
    lost = np.asarray(lost, dtype=bool)
    n_packets = int(broadcast.sum())
    if lost.ndim != 3 or lost.shape[1] != n_packets:
        raise ValueError(
            f"lost must have shape (B, {n_packets}, L) for {n_packets} broadcasts, got {lost.shape}"
        )
    received = np.zeros((lost.shape[0], broadcast.shape[0], lost.shape[2]), dtype=bool)
    received[:, broadcast] = ~lost
    return received


def realised_loss_rate(broadcast: np.ndarray, received: np.ndarray) -> np.ndarray:
    """Fraction of broadcasts not received, per episode and link.

    Shapes: ``(n_steps,), (B, n_steps, L) -> (B, L)``.
    """
    broadcast = np.asarray(broadcast, dtype=bool)
    n_packets = int(broadcast.sum())
    if n_packets == 0:
        raise ValueError("no broadcast instants: the realised loss rate is undefined")
    return 1.0 - np.asarray(received, dtype=bool)[:, broadcast].sum(axis=1) / n_packets
