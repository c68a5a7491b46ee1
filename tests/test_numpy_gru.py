"""GRU inference without torch (issue 22): the numpy forward equals torch's float64 ``nn.GRU`` + head, a checkpoint's
sidecar loads in a fresh interpreter without importing torch and predicts what the torch-loaded checkpoint
predicts, and a sidecar that does not belong to its .pt is ignored."""

from __future__ import annotations

import json
import logging
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from test_train_stage import make_cfg, val_windows, write_helix_dataset

from uuvgrukf import config
from uuvgrukf.config import HistoryKind, PredictorConfig, PredictorTarget
from uuvgrukf.errors import UserError
from uuvgrukf.predictor.checkpoint import load_predictor, save_checkpoint, sidecar_path, write_sidecar
from uuvgrukf.predictor.features import Normaliser
from uuvgrukf.predictor.inference import predict_next, predict_residuals
from uuvgrukf.predictor.model import GRUPredictor
from uuvgrukf.predictor.numpy_gru import NumpyGRU
from uuvgrukf.predictor.residual import N_IN, inputs
from uuvgrukf.predictor.training import inference_copy
from uuvgrukf.stages.train import run_train

REL = 1e-12


def random_model(n_in: int, hidden: int, layers: int, n_out: int, seed: int, scale: float = 0.3) -> GRUPredictor:
    """A GRUPredictor with every weight and bias drawn (the initialiser's zero biases would hide b_hn's place)."""
    g = torch.Generator().manual_seed(seed)
    model = GRUPredictor(n_in, hidden, layers, n_out, generator=g)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(scale * torch.randn(p.shape, generator=g))
    return model


class TorchOnly(torch.nn.Module):
    """Wraps a GRUPredictor so that :func:`predict_next` runs it in torch (it runs a bare GRUPredictor in numpy)."""

    def __init__(self, model: torch.nn.Module) -> None:
        super().__init__()
        self.inner = model

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.inner(x)


def assert_close(a: np.ndarray, b: np.ndarray, rel: float = REL) -> None:
    """Equal within ``rel`` of the array's scale."""
    assert a.shape == b.shape
    assert np.abs(a - b).max() <= rel * np.abs(b).max(), np.abs(a - b).max() / np.abs(b).max()


@pytest.mark.parametrize(("n_in", "hidden", "layers", "n_out"),
                         [(10, 1, 1, 10), (10, 7, 2, 10), (11, 32, 3, 40), (10, 128, 1, 10), (11, 16, 2, 20)])
@pytest.mark.parametrize(("batch", "steps"), [(1, 1), (5, 10), (33, 4)])
def test_the_numpy_forward_equals_torchs_float64_gru(n_in, hidden, layers, n_out, batch, steps):
    model = inference_copy(random_model(n_in, hidden, layers, n_out, seed=hidden + 100 * layers))
    x = np.random.default_rng(batch * steps).normal(size=(batch, steps, n_in)) * 2.0
    with torch.no_grad():
        want = model(torch.as_tensor(x)).numpy()
    got = NumpyGRU.from_module(model)(x)
    assert got.dtype == np.float64
    assert_close(got, want)


def test_saturated_gates_give_torchs_limits_without_warnings():
    """Inputs far beyond any z-score: exp(-x) overflows to inf in the sigmoid, which is then exactly 0."""
    model = inference_copy(random_model(10, 6, 2, 10, seed=4, scale=3.0))
    x = np.random.default_rng(0).normal(size=(8, 5, 10)) * 1e3
    with torch.no_grad():
        want = model(torch.as_tensor(x)).numpy()
    with np.errstate(all="raise"):
        got = NumpyGRU.from_module(model)(x)
    assert np.isfinite(got).all()
    assert_close(got, want)


def test_a_misshapen_or_incomplete_state_dict_is_refused_naming_the_key():
    state = random_model(10, 4, 2, 10, seed=0).state_dict()
    with pytest.raises(ValueError, match=r"gru\.weight_hh_l1"):
        NumpyGRU.from_state_dict(state, 10, 4, 1, 10)  # one layer asked for, two stored
    with pytest.raises(ValueError, match=r"head\.weight.*\(10, 4\)"):
        NumpyGRU.from_state_dict({**state, "head.weight": torch.zeros(10, 5)}, 10, 4, 2, 10)
    back = NumpyGRU.from_state_dict(NumpyGRU.from_state_dict(state, 10, 4, 2, 10).state_dict(), 10, 4, 2, 10)
    assert all(np.array_equal(a, state[k].numpy()) for k, a in back.state_dict().items())


# ---------------------------------------------------------------------------------------------------------
# checkpoints: the sidecar beside the .pt


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny model trained by the train stage (the helix dataset of test_train_stage)."""
    tmp = tmp_path_factory.mktemp("numpy_gru")
    write_helix_dataset(tmp / "leader.parquet")
    cfg = make_cfg(tmp)
    run_train(cfg)
    return cfg


def loaded_in_a_fresh_interpreter(model: Path, pcfg: PredictorConfig, histories: np.ndarray, tmp: Path) -> dict:
    """load_predictor + predict in a new interpreter: its predictions, and whether torch was imported."""
    np.save(tmp / "hist.npy", histories)
    code = (
        "import json, sys\nimport numpy as np\n"
        "from uuvgrukf import config\nfrom uuvgrukf.predictor.checkpoint import load_predictor\n"
        f"pred = load_predictor({str(model)!r}, config.load({{'predictor': {config.to_dict(pcfg)!r}}}).predictor)\n"
        f"np.save({str(tmp / 'out.npy')!r}, pred.predict(np.load({str(tmp / 'hist.npy')!r})))\n"
        "print(json.dumps({'torch': 'torch' in sys.modules, 'model': type(pred.model).__name__}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return {**json.loads(proc.stdout.strip().splitlines()[-1]), "out": np.load(tmp / "out.npy")}


def test_train_writes_a_sidecar_that_loads_without_torch_and_predicts_what_torch_does(trained, tmp_path):
    cfg = trained
    model = Path(cfg.paths.model)
    assert sidecar_path(model) == model.with_suffix(".npz") and sidecar_path(model).is_file()
    hist = val_windows(cfg)[2]
    fresh = loaded_in_a_fresh_interpreter(model, cfg.predictor, hist, tmp_path)
    assert fresh == {**fresh, "torch": False, "model": "NumpyGRU"}
    # the same checkpoint without its sidecar: read by torch, the same float64 weights, the same bits
    old = tmp_path / "old" / "gru.pt"
    old.parent.mkdir()
    shutil.copy(model, old)
    by_torch = load_predictor(old, cfg.predictor)
    np.testing.assert_array_equal(fresh["out"], by_torch.predict(hist))
    # and what torch itself computes from the .pt's weights, float64
    net = GRUPredictor(10, cfg.predictor.hidden, cfg.predictor.layers, 10)
    net.load_state_dict(torch.load(model, weights_only=True)["state_dict"])
    pred = by_torch
    in_torch = predict_next(TorchOnly(inference_copy(net)), pred.normaliser, pred.features, hist, pred.mirror)
    assert_close(fresh["out"], in_torch)
    # an older checkpoint gets its sidecar from the .pt
    write_sidecar(old)
    np.testing.assert_array_equal(loaded_in_a_fresh_interpreter(old, cfg.predictor, hist, tmp_path)["out"],
                                  fresh["out"])


def _other(model: Path, path: Path) -> Path:
    """Another checkpoint of the same config (weights changed), written with its sidecar at ``path``."""
    content = torch.load(model, weights_only=True)
    content["state_dict"] = {k: v + 0.01 for k, v in content["state_dict"].items()}
    del content["kind"], content["format_version"]
    return save_checkpoint(path, content)


def test_a_sidecar_that_does_not_belong_to_its_checkpoint_is_ignored(trained, tmp_path, caplog):
    cfg = trained
    hist = val_windows(cfg)[2]
    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    shutil.copy(cfg.paths.model, a)
    shutil.copy(sidecar_path(cfg.paths.model), sidecar_path(a))
    _other(a, b)
    want_a = load_predictor(a, cfg.predictor).predict(hist)
    want_b = load_predictor(b, cfg.predictor).predict(hist)
    assert not np.allclose(want_a, want_b)

    def loaded(path: Path) -> np.ndarray:
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="uuvgrukf.predictor.checkpoint"):
            out = load_predictor(path, cfg.predictor).predict(hist)
        assert f"ignoring {sidecar_path(path)}" in caplog.text
        return out

    shutil.copy(b, a)  # an older .pt copied over a newer one: a.npz is stale
    np.testing.assert_array_equal(loaded(a), want_b)
    shutil.copy(cfg.paths.model, a)
    shutil.copy(sidecar_path(b), sidecar_path(a))  # another checkpoint's sidecar beside the .pt
    np.testing.assert_array_equal(loaded(a), want_a)
    sidecar_path(a).write_bytes(sidecar_path(b).read_bytes()[:500])  # truncated
    np.testing.assert_array_equal(loaded(a), want_a)
    sidecar_path(a).write_text("not an npz")
    np.testing.assert_array_equal(loaded(a), want_a)


def test_a_sidecar_is_checked_against_the_config_as_the_checkpoint_is(trained):
    cfg = trained
    assert sidecar_path(cfg.paths.model).is_file()
    with pytest.raises(UserError, match=r"predictor\.hidden=8 but the config asks for predictor\.hidden=16"):
        load_predictor(cfg.paths.model, replace(cfg.predictor, hidden=16))


def test_the_residual_design_loads_from_its_sidecar_as_from_torch(tmp_path):
    """Two layers and a variance head, symmetric: the sidecar's predictor and the .pt's give the same bits, and
    torch's float64 forward within 1e-12."""
    p = PredictorConfig(hidden=12, layers=2, window=3, target=PredictorTarget.residual, history=HistoryKind.flagged,
                        horizons_s=[4.0, 8.0], variance=True)
    rng = np.random.default_rng(1)
    norm = Normaliser(rng.normal(size=N_IN), 1 + rng.random(N_IN), rng.normal(size=20), 1 + rng.random(20))
    net = random_model(N_IN, 12, 2, 40, seed=7)
    gains = {k: np.full((2, 10), v).tolist() for k, v in (("R", 0.04), ("Q", 0.16), ("slope", 0.6),
                                                           ("R_calibrated", 0.01))}
    content = {"state_dict": net.state_dict(), "predictor": config.to_dict(p), "normaliser": norm.to_dict(), **gains}
    save_checkpoint(tmp_path / "res.pt", content)
    (tmp_path / "old").mkdir()
    shutil.copy(tmp_path / "res.pt", tmp_path / "old" / "res.pt")
    side, by_torch = load_predictor(tmp_path / "res.pt", p), load_predictor(tmp_path / "old" / "res.pt", p)
    assert isinstance(side.model, NumpyGRU)
    windows = rng.normal(size=(6, 4, 10)).cumsum(axis=1)
    flags = rng.random((6, 4)) < 0.7
    mean, var = side.predict(windows, flags)
    want_mean, want_var = by_torch.predict(windows, flags)
    np.testing.assert_array_equal(mean, want_mean)
    np.testing.assert_array_equal(var, want_var)
    t_mean, t_var = predict_residuals(TorchOnly(inference_copy(net)), norm, inputs(windows, flags), 2, True, True)
    assert_close(mean, t_mean)
    assert_close(var, t_var)
