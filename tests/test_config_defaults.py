"""One source per default: the composed YAML equals the dataclass defaults key by key; one multiple-of-dt rule."""

from __future__ import annotations

import dataclasses

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from uuvgrukf import config
from uuvgrukf.errors import UserError
from uuvgrukf.kernels import channel
from uuvgrukf.timegrid import steps_per


def _leaves(d: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out |= _leaves(v, f"{prefix}{k}.")
        else:
            out[prefix + k] = v
    return out


@pytest.mark.parametrize("stage", ["generate", "train", "evaluate"])
def test_composed_yaml_equals_dataclass_defaults_key_by_key(stage):
    with initialize_config_module("uuvgrukf.conf", version_base="1.3"):
        composed = OmegaConf.to_container(compose(stage), resolve=True)
    composed.pop("hydra", None)
    yaml_leaves = _leaves(composed)
    default_leaves = _leaves(config.to_dict(config.Config()))
    assert set(yaml_leaves) == set(default_leaves)
    for key, value in default_leaves.items():
        assert yaml_leaves[key] == value, f"{key}: YAML {yaml_leaves[key]!r} != dataclass {value!r}"


def test_every_group_has_its_own_check():
    for f in dataclasses.fields(config.Config):
        if dataclasses.is_dataclass(f.type) or (isinstance(f.type, str) and f.type.endswith("Config")):
            assert callable(getattr(getattr(config.Config(), f.name), "check", None)), f.name


@pytest.mark.parametrize("period", [4.000001, 4.0 + 1e-8, 3.99999, 0.15])
def test_broadcast_period_rule_is_the_same_in_config_and_kernel(period):
    """A period the config accepts never fails in the channel kernel, and the reverse."""
    cfg = dataclasses.replace(config.Config(), channel=config.ChannelConfig(broadcast_period_s=period))
    try:
        config.validate(cfg)
        accepted = True
    except UserError as exc:
        assert "channel.broadcast_period_s" in str(exc)
        accepted = False
    try:
        channel.broadcast_steps(100, 0.1, period)
        kernel_ok = True
    except ValueError:
        kernel_ok = False
    assert accepted == kernel_ok
    assert not accepted  # none of these is a whole number of 0.1 s steps


def test_round_off_is_tolerated_once():
    assert steps_per(0.3, 0.1) == 3 and steps_per(4.0, 0.1) == 40 and steps_per(2.3, 0.1) == 23
    with pytest.raises(ValueError, match="integer multiple"):
        steps_per(4.000001, 0.1)


@pytest.mark.parametrize("seed", [-1, -100])
def test_negative_seed_is_refused_naming_the_key(seed):
    with pytest.raises(UserError, match=r"^seed must be a non-negative integer"):
        config.validate(dataclasses.replace(config.Config(), seed=seed))


def test_mirror_symmetry_needs_increment_features():
    cfg = config.Config()
    absolute = dataclasses.replace(cfg.predictor, features=config.Features.absolute)
    with pytest.raises(UserError, match=r"predictor\.symmetric"):
        config.validate(dataclasses.replace(cfg, predictor=absolute))
    plain = dataclasses.replace(absolute, symmetric=False)
    with pytest.raises(UserError, match=r"train\.mirror"):
        config.validate(dataclasses.replace(cfg, predictor=plain, train=dataclasses.replace(cfg.train, mirror=True)))
    config.validate(dataclasses.replace(cfg, predictor=plain))


@pytest.mark.parametrize("kind", [config.ChannelKind.bernoulli, config.ChannelKind.gilbert_elliott])
def test_total_loss_is_accepted_by_both_channel_kinds(kind):
    config.validate(dataclasses.replace(config.Config(), channel=config.ChannelConfig(kind=kind, loss_rate=1.0)))
