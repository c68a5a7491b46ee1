"""Seeding (DESIGN §3): one root seed -> named child streams in a fixed order.

New streams are appended to ``NAMES`` so that existing results stay reproducible.
"""

from __future__ import annotations

import numpy as np

NAMES = ("init", "channel", "noise", "torch", "generate", "shuffle")


class Streams:
    """``Streams(seed).rng("channel")`` is a Generator that depends only on the seed and the name."""

    def __init__(self, seed: int) -> None:
        self.seed = int(seed)
        children = np.random.SeedSequence(self.seed).spawn(len(NAMES))
        self._seqs = dict(zip(NAMES, children, strict=True))

    def rng(self, name: str) -> np.random.Generator:
        return np.random.Generator(np.random.PCG64(self._seqs[name]))

    def int_seed(self, name: str) -> int:
        """A 63-bit integer seed for libraries that take one (torch)."""
        return int(self._seqs[name].generate_state(2, np.uint64)[0] >> np.uint64(1))
