"""The positioning noise a GRU was trained with (``train.input_noise``) against the noise a run's link adds
(``channel.noise``): the out-of-distribution lines evaluate logs and records (numpy-free, torch-free)."""

from __future__ import annotations

NOISE_GROUPS = ("position [m]", "angle [rad]", "speed [m/s]", "rate [rad/s]")


def noise_coverage(run_noise: list[float] | None, trained: list[float] | None) -> list[str]:
    """Where this run's positioning noise (``channel.noise``) exceeds the noise the GRU's training histories
    carried (``train.input_noise``, none for a model trained on exact packets), one line per group."""
    if run_noise is None:
        return []
    have = [0.0] * 4 if trained is None else trained
    return [f"channel.noise {g} std {r:g} exceeds the train.input_noise the GRU was trained with ({t:g}); "
            f"retrain with train.input_noise set to the link's noise" for g, r, t in zip(NOISE_GROUPS, run_noise,
                                                                                    have, strict=True)
            if r > t * (1 + 1e-9)]
