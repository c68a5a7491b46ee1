"""Seeding (DESIGN §3): ``Streams(seed)`` hands each consumer its own stream, pinned so that old results replay.

The literal numbers below are the first draws of each stream for seed 0. A change of seeding scheme (another
bit generator, another spawn order, a name inserted instead of appended) changes them: that is a break of
reproducibility for every dataset, mask and trained model made before, so it must fail here first.
"""

from __future__ import annotations

import numpy as np
import pytest

from uuvgrukf.streams import NAMES, Streams

FIRST_DRAWS = {  # Streams(0).rng(name).random(3)
    "init": [0.9429375528828794, 0.3163371523854981, 0.7223425886498254],
    "channel": [0.6771968569751019, 0.2429867485428212, 0.6117637963218119],
    "noise": [0.8382711479571602, 0.08372444856512495, 0.6176152913826177],
    "torch": [0.3644334333698406, 0.5113367953594365, 0.4575760101773514],
    "generate": [0.6529725757834846, 0.32395866639788673, 0.16410961774742827],
    "shuffle": [0.26229313739529814, 0.8461611540599195, 0.4575207739106867],
}
INT_SEEDS = {  # Streams(0).int_seed(name)
    "init": 4334430513956379144,
    "channel": 2440950710608614359,
    "noise": 8226343694796210948,
    "torch": 6619194650426729951,
    "generate": 8366031049750315900,
    "shuffle": 7076583287685412047,
}


def test_existing_names_keep_their_order():
    """New streams are appended: the first names and their positions never change."""
    assert NAMES[:6] == ("init", "channel", "noise", "torch", "generate", "shuffle")


@pytest.mark.parametrize("name", list(FIRST_DRAWS))
def test_first_draws_of_seed_0_are_pinned(name):
    assert Streams(0).rng(name).random(3).tolist() == FIRST_DRAWS[name]


@pytest.mark.parametrize("name", list(INT_SEEDS))
def test_int_seeds_of_seed_0_are_pinned(name):
    seed = Streams(0).int_seed(name)
    assert seed == INT_SEEDS[name] and 0 <= seed < 2**63


def test_other_root_seeds_are_pinned_too():
    s = Streams(7)
    assert s.rng("channel").random(2).tolist() == [0.4805820057358118, 0.059541806671542186]
    assert s.int_seed("torch") == 3411976877185804603
    assert Streams(np.int64(7)).int_seed("torch") == 3411976877185804603  # a numpy integer seed is the same seed


def test_same_name_same_stream_every_time_whatever_else_was_drawn():
    s = Streams(3)
    a = s.rng("channel").random(5)
    s.rng("noise").random(100)
    s.int_seed("torch")
    assert np.array_equal(s.rng("channel").random(5), a)  # rng() restarts the stream, it does not continue it
    assert np.array_equal(Streams(3).rng("channel").random(5), a)  # and depends only on (seed, name)
    assert Streams(3).int_seed("torch") == s.int_seed("torch")


def test_different_names_and_seeds_give_different_uncorrelated_streams():
    n = 20_000
    draws = {name: Streams(0).rng(name).random(n) for name in NAMES}
    draws["channel, seed 1"] = Streams(1).rng("channel").random(n)
    keys = list(draws)
    corr = np.corrcoef(np.stack([draws[k] for k in keys]))
    off_diagonal = corr[~np.eye(len(keys), dtype=bool)]
    assert np.abs(off_diagonal).max() < 5 / np.sqrt(n)
    assert len({Streams(0).int_seed(name) for name in NAMES}) == len(NAMES)
    assert Streams(0).int_seed("torch") != Streams(1).int_seed("torch")


def test_unknown_name_is_refused():
    with pytest.raises(KeyError):
        Streams(0).rng("chanel")
