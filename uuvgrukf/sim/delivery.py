"""When each packet reaches each follower, and how the follower fuses it (MATH §12.2-12.3): the numpy reference.

Packet m is stamped at its broadcast step k_m (it carries the leader's state X(t_m), plus positioning noise) and is
decoded ``delay`` seconds later: a fixed ``channel.delay_s`` for bernoulli and gilbert_elliott, T_tx + d/c + T_proc
for acoustic (d the range at transmit time, :meth:`uuvgrukf.sim.link.Link.decide`). It is used from the first control
step at or after t_m + delay (:func:`arrival_steps`: rounded up, so a 0.5125-s delay at dt = 0.1 s is 6 steps; a
delay within 1e-9 s of a step counts as on it). A lost packet's slot closes at the same step, the receiver's timeout:
only then does the follower know that nothing came (the GRU estimators predict then, at the stamp).

At step k a follower fuses the newest slot that arrives at k and is newer than the last one it fused; an older slot
arriving later is dropped (MATH §12.3; with a delay that grows by less than a period per period, as every physical
one does, slots arrive in order and none is dropped). Fusing slot m at step k:

    kalman.delay_compensation=true (default): replay the estimator's own step from its state before step k_m --
        the snapshot taken at k_m, or, when a later packet was fused since (a delay longer than a period), the
        state after the last fused stamp advanced by silent steps -- then the broadcast step at k_m with the
        packet (predict to t_m, update), then silent steps k_m + 1 .. k (predict to the arrival). Every estimator
        (hold, kf, gru, gru_kf, imm, hybrid) is a pure step on explicit state, so one replay serves them all: GRU
        histories take the stamped sample, the coasting rule counts from the newest stamp, the IMM's cycle runs at
        the stamp. With no delay the arrival is k_m and the replay is today's step exactly.
    false: the broadcast step at k with the packet, as if measured at its arrival (the naive treatment).

Shapes: ``arrival`` and ``delay_s`` ``(B, P, F)`` (rows, broadcasts, followers); masks ``(B, F)``.
"""

from __future__ import annotations

import numpy as np

from uuvgrukf.estimators.base import Estimator, StepInputs, select

NEVER = np.iinfo(np.int64).max // 4  # the arrival step of a slot not yet broadcast


def arrival_steps(k_s, delay_s, dt: float) -> np.ndarray:
    """The control step from which a packet stamped at step ``k_s`` with ``delay_s`` [s] is used (rounded up)."""
    return np.asarray(k_s, dtype=np.int64) + np.ceil(np.asarray(delay_s, dtype=float) / dt - 1e-9).astype(np.int64)


def events(arrival: np.ndarray, done: np.ndarray, cur: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """At step k: (follower fuses a slot ``(B, F)`` bool, that slot ``(B, F)`` int64), the newest slot in
    (done, cur] arriving at k. ``cur``: the newest slot broadcast so far (-1 before the first)."""
    B, _, F = arrival.shape
    lo = int(done.min()) + 1 if done.size else cur + 1
    if cur < lo:
        return np.zeros((B, F), dtype=bool), np.full((B, F), -1, dtype=np.int64)
    slots = np.arange(lo, cur + 1)
    hit = (arrival[:, lo:cur + 1] == k) & (slots[None, :, None] > done[:, None, :])  # (B, W, F)
    ev = hit.any(1)
    newest = lo + hit.shape[1] - 1 - np.argmax(hit[:, ::-1], axis=1)
    return ev, np.where(ev, newest, -1)


class Fusion:
    """The follower side of the numpy loop: the estimator's state, the packets in flight, and the fusion rule of
    the module docstring. :meth:`step` returns X_hat at step k; ``fused`` and ``stamp`` give, per follower, whether
    a received packet was fused at that step and its stamp step (for the age of information)."""

    def __init__(self, estimator: Estimator, leader0: np.ndarray, F: int, bsteps: np.ndarray, received: np.ndarray,
                 noise: np.ndarray | None, arrival: np.ndarray, compensate: bool) -> None:
        B = leader0.shape[0]
        self.est, self.bsteps, self.received, self.noise = estimator, bsteps, received, noise
        self.arrival, self.compensate = arrival, compensate
        self.state = estimator.init(leader0, F)
        self.silent_rx = np.zeros((B, F), dtype=bool)
        self.no_packet = np.zeros((B, F, 10))
        self.sent = np.zeros((B, bsteps.size, 10))  # the leader's state at each stamp
        self.done = np.full((B, F), -1, dtype=np.int64)
        # the state after the newest fused stamp and that stamp (-1: the initial state, before step 0)
        self.after_stamp, self.stamp_k = self.state, np.full((B, F), -1, dtype=np.int64)
        self.snapshot, self.snap_slot, self.snap_ok = self.state, -1, np.zeros((B, F), dtype=bool)
        self.fused = np.zeros((B, F), dtype=bool)
        self.stamp = np.zeros((B, F), dtype=np.int64)

    def _silent(self, k: int, leader: np.ndarray) -> StepInputs:
        return StepInputs(k, leader, False, self.silent_rx, self.no_packet)

    def _advance(self, state, k0: int, k1: int, leader: np.ndarray):
        """Silent steps k0 .. k1 - 1 from ``state``; returns (state, X_hat of the last step or None)."""
        X = None
        for j in range(k0, k1):
            state, X = self.est.step(state, self._silent(j, leader))
        return state, X

    def step(self, k: int, leader: np.ndarray, slot: int | None, cur: int) -> np.ndarray:
        """X_hat at step k. ``slot``: the broadcast stamped at k (None if none); ``cur``: the newest slot so far."""
        if slot is not None:
            self.sent[:, slot] = leader
            self.snapshot, self.snap_slot = self.state, slot
            self.snap_ok[:] = True
        ev, which = events(self.arrival, self.done, cur, k)
        self.fused[:] = False
        if not ev.any():
            self.state, X = self.est.step(self.state, self._silent(k, leader))
            return X
        if ev.all():
            new_state, X = None, None
        else:
            new_state, X = self.est.step(self.state, self._silent(k, leader))
        for m in np.unique(which[ev]):
            E = ev & (which == m)
            state_m, X_m = self._fuse(int(m), E, k, leader)
            new_state = state_m if new_state is None else select(self.est, E, state_m, new_state)
            X = X_m if X is None else np.where(E[..., None], X_m, X)
            self.done[E] = m
            self.snap_ok[E] = False
            rx = self.received[:, self.bsteps[m]] & E
            self.fused |= rx
            self.stamp[rx] = self.bsteps[m]
        self.state = new_state
        return X

    def _fuse(self, m: int, E: np.ndarray, k: int, leader: np.ndarray):
        """Slot m fused by the followers ``E`` at step k: (state, X_hat), meaningful where E."""
        k_m = int(self.bsteps[m])
        packet = np.broadcast_to(self.sent[:, m][:, None, :], E.shape + (10,))
        if self.noise is not None:
            packet = packet + self.noise[:, m]
        # followers outside E see the packet as received: the GRU is asked only for those that fuse a lost slot
        received = self.received[:, k_m] | ~E
        if not self.compensate:
            return self.est.step(self.state, StepInputs(k, leader, True, received, packet))
        pre = self.snapshot
        stale = E & ~(self.snap_ok & (self.snap_slot == m))
        for k_s in np.unique(self.stamp_k[stale]):  # a packet fused after this slot's snapshot: replay
            group = stale & (self.stamp_k == k_s)
            replayed, _ = self._advance(self.after_stamp, int(k_s) + 1, k_m, leader)
            pre = select(self.est, group, replayed, pre)
        post, X = self.est.step(pre, StepInputs(k_m, leader, True, received, packet))
        self.after_stamp = select(self.est, E, post, self.after_stamp)
        self.stamp_k[E] = k_m
        state, X_run = self._advance(post, k_m + 1, k + 1, leader)
        return state, X if X_run is None else X_run
