"""Seeding (DESIGN §3): one root seed -> named child streams in a fixed order.

New streams are appended to ``NAMES`` so that existing results stay reproducible.
"""

from __future__ import annotations

import numpy as np

NAMES = ("init", "channel", "noise", "torch", "generate", "shuffle", "families", "evaluate-leader", "train-masks",
         "plant-mismatch", "link", "medium", "train-noise")


class Streams:
    """``Streams(seed).rng("channel")`` is a Generator that depends only on the seed and the name."""

    def __init__(self, seed: int) -> None:
        self.seed = int(seed)
        children = np.random.SeedSequence(self.seed).spawn(len(NAMES))
        self._seqs = dict(zip(NAMES, children, strict=True))

    def rng(self, name: str) -> np.random.Generator:
        return np.random.Generator(np.random.PCG64(self._seqs[name]))

    def episode_rng(self, name: str, episode: int) -> np.random.Generator:
        """A Generator for one episode of stream ``name``: depends on the seed, the name and the episode
        number only, so a chunk of episodes draws what one big batch would."""
        seq = self._seqs[name]
        child = np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, int(episode)))
        return np.random.Generator(np.random.PCG64(child))

    def int_seed(self, name: str) -> int:
        """A 63-bit integer seed for libraries that take one (torch)."""
        return int(self._seqs[name].generate_state(2, np.uint64)[0] >> np.uint64(1))
