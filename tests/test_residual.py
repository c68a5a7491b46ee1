"""The residual predictor design and gru / gru_kf / hybrid on it (issue: estimators for a manoeuvring leader).

Test predictors stand in for the GRU (the ``predict(windows, flags)`` of
:class:`uuvgrukf.predictor.residual_training.ResidualGRU`): zero, the truth, the truth + 10 m, and a spy.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import run_cli, short_config

from uuvgrukf.config import (
    ChannelConfig,
    Config,
    EvaluateConfig,
    HistoryKind,
    LeaderMode,
    PredictorTarget,
    ScenarioKind,
    validate,
)
from uuvgrukf.config.load import to_dict
from uuvgrukf.predictor.residual import fill, from_frame, inputs, kinematic, residual_targets, to_frame
from uuvgrukf.stages import evaluate

NAMES = ["ideal", "kf", "gru", "gru_kf", "hybrid"]
H = (4.0, 8.0, 12.0, 16.0)


def config(kind: ScenarioKind = ScenarioKind.lawnmower, loss: float = 0.3, duration: float = 400.0) -> Config:
    cfg = short_config(duration, channel=ChannelConfig(loss_rate=loss),
                       evaluate=replace(EvaluateConfig(), episodes=2, estimators=NAMES, progress=False,
                                        leader=LeaderMode.drawn))
    cfg = replace(cfg, scenario=replace(cfg.scenario, kind=kind),
                  predictor=replace(cfg.predictor, target=PredictorTarget.residual, history=HistoryKind.flagged,
                                    horizons_s=list(H), window=5))
    validate(cfg)
    return cfg


class FakeResidual:
    """A residual predictor: ``rho(anchor, flags, windows)`` gives the residuals; records every call."""

    target = "residual"
    sample_period_s = 4.0
    history_length = 6
    ranges = None

    def __init__(self, rho=None, gains: float = 0.5):
        self.horizons_s = list(H)
        self.rho = rho
        self.R = np.full((len(H), 10), 1e-2)
        self.Q = self.R * gains / (1 - gains)
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    @property
    def gains(self):
        return self.Q / (self.Q + self.R)

    def predict(self, windows, flags):
        self.calls.append((windows.copy(), flags.copy()))
        rho = np.zeros((len(windows), len(H), 10)) if self.rho is None else self.rho(windows)
        return rho, None


def truth_residual(rec_leader: np.ndarray, dt: float, offset: float = 0.0):
    """Residuals from the true future: the anchor is found in the leader record by its exact state."""
    def rho(windows):
        anchors = np.stack([w[-1] for w in windows])
        futs = np.empty((len(windows), len(H), 10))
        for i, anchor in enumerate(anchors):
            k = int(np.argmin(np.abs(rec_leader - anchor).sum(-1)))
            futs[i] = np.stack([rec_leader[min(k + round(h / dt), len(rec_leader) - 1)] for h in H])
        futs = futs + np.array([offset] + [0.0] * 9)
        return residual_targets(anchors, futs, list(H), dt)  # one batched kinematic prediction
    return rho


def run(cfg: Config, predictor):
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(evaluate, "load_predictor_for", lambda _cfg: predictor)
        rec, names, n = evaluate.simulate(cfg, show_progress=False)
    return rec, names, n


def estimate_error(rec, names, n, name):
    i = names.index(name)
    rows = slice(i * n, (i + 1) * n)
    return np.linalg.norm(rec.hat[rows, :, :, :3] - rec.eta[rows, :, None, 0, :3], axis=-1)  # (n, T, F)


def test_frame_round_trip_and_kinematic_is_the_kf_prediction():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(5, 10))
    psi = rng.uniform(-3, 3, size=5)
    np.testing.assert_allclose(from_frame(to_frame(d, psi), psi)[:, [0, 1, 2, 5, 6, 7, 8, 9]],
                               d[:, [0, 1, 2, 5, 6, 7, 8, 9]], atol=1e-12)
    x = np.array([0.0, 0.0, 10.0, -0.05, 0.3, 1.5 * np.cos(0.3), 1.5 * np.sin(0.3), 0.1, 0.0, 0.03])
    from uuvgrukf.kernels.kalman import nu_from_state, propagate_mean_kinematic

    step = x.copy()
    for _ in range(40):
        step = propagate_mean_kinematic(step, nu_from_state(x), 0.1)
    np.testing.assert_allclose(kinematic(x, 4.0, 0.1), step, atol=1e-12)


def test_fill_replaces_only_the_lost_slots_kinematically():
    rng = np.random.default_rng(1)
    win = rng.normal(size=(3, 6, 10))
    flags = np.array([[1, 0, 1, 0, 0, 1]] * 3, dtype=bool)
    out = fill(win, flags, 4.0, 0.1)
    np.testing.assert_array_equal(out[:, flags[0]], win[:, flags[0]])
    np.testing.assert_allclose(out[:, 1], kinematic(win[:, 0], 4.0, 0.1))
    np.testing.assert_allclose(out[:, 4], kinematic(out[:, 3], 4.0, 0.1))
    assert inputs(out, flags).shape == (3, 5, 11)


def test_a_predictor_that_outputs_zero_makes_every_mode_the_kf():
    rec, names, n = run(config(), FakeResidual())
    kf = rec.hat[names.index("kf") * n:(names.index("kf") + 1) * n]
    for name in ("gru", "gru_kf", "hybrid"):
        i = names.index(name)
        np.testing.assert_allclose(rec.hat[i * n:(i + 1) * n], kf, rtol=0, atol=1e-12)


def test_the_flagged_history_never_holds_a_fused_estimate():
    cfg = config()
    spy = FakeResidual(rho=lambda w: np.full((len(w), len(H), 10), 0.3))  # corrections that move the estimate
    rec, _, _ = run(cfg, spy)
    assert spy.calls
    leader = rec.eta[0, :, 0]  # every episode's leader; rows of one episode fly the same plan
    X = np.concatenate([rec.eta[:, :, 0], rec.eta_dot[:, :, 0]], -1)  # (B, T, 10) true leader per row
    truths = X[:, rec.broadcast]  # the packets (exact: no noise)
    packets = truths.reshape(-1, 10)
    for windows, flags in spy.calls:
        assert flags[:, -1].all()  # every history ends at a received packet
        for w, f in zip(windows, flags, strict=True):
            for j in np.flatnonzero(f[1:]) + 1:  # received slots are packets exactly
                assert np.abs(packets - w[j]).sum(-1).min() < 1e-12
            for j in np.flatnonzero(~f[1:]) + 1:  # lost slots are kinematic fills of the slot before
                np.testing.assert_allclose(w[j], kinematic(w[j - 1], 4.0, cfg.scenario.dt), atol=1e-12)
    assert leader.shape[0] == cfg.scenario.n_steps


def test_hybrid_with_the_truth_approaches_ideal():
    cfg = config(ScenarioKind.random, loss=0.5, duration=600.0)
    probe, names, n = run(replace(cfg, evaluate=replace(cfg.evaluate, estimators=["ideal"])), FakeResidual())
    leader = np.concatenate([probe.eta[0, :, 0], probe.eta_dot[0, :, 0]], -1)
    one = replace(cfg, evaluate=replace(cfg.evaluate, episodes=1))
    truth = FakeResidual(rho=truth_residual(leader, cfg.scenario.dt), gains=0.999)
    rec, names, n = run(one, truth)
    # at the lost broadcasts within the horizons the truth's correction is exact: gru is the truth there, hybrid
    # (gate rho^2 / (rho^2 + R)) closes most of the kf's error
    lost = rec.broadcast[None, :, None] & ~rec.received[:n]  # (n, T, F), the same masks in every block
    lost &= (rec.t >= cfg.metrics.t0_s)[None, :, None]
    k = np.arange(rec.t.size)[None, :, None]
    last = np.maximum.accumulate(np.where(rec.received[:n], k, 0), axis=1)  # step of the last received packet
    lost &= (k - last) * cfg.scenario.dt <= H[-1] + 1e-9  # within the horizons
    kf = estimate_error(rec, names, n, "kf")[lost]
    gru = estimate_error(rec, names, n, "gru")[lost]
    hyb = estimate_error(rec, names, n, "hybrid")[lost]
    late = kf > 0.02  # lost broadcasts where the kf is off by more than 2 cm
    assert late.sum() >= 5, np.sort(kf)[-5:]
    assert gru[late].max() < 0.01 * kf[late].max() + 1e-6, (gru[late].max(), kf[late].max())
    assert hyb[late].mean() < 0.5 * kf[late].mean(), (hyb[late].mean(), kf[late].mean())


def test_a_biased_predictor_corrects_by_gain_times_bias_at_every_lost_broadcast():
    """A predictor whose residual is a constant bias b = 0.1 m along the heading at every horizon: every row runs
    the same kf, so at a lost broadcast j T_b into an outage (j <= H) each row's estimate is the kf's plus exactly
    c_j = R_z(psi_a) [g_j b]: |c_j| = g b with g = 1 (gru), Q / (Q + R) = 0.8 (gru_kf) and the gate
    b^2 / (b^2 + R) = 0.5 (hybrid, R = b^2). Removing the gate (g = 1) or the gain breaks it."""
    b = 0.1
    bias = np.zeros((len(H), 10))
    bias[:, 0] = b

    class Biased(FakeResidual):
        def __init__(self):
            super().__init__(rho=lambda windows: np.broadcast_to(bias, (len(windows), *bias.shape)).copy(),
                             gains=0.8)
            self.R = np.full((len(H), 10), b * b)
            self.Q = 4.0 * self.R

    cfg = config(ScenarioKind.lawnmower, loss=0.4, duration=300.0)
    rec, names, n = run(cfg, Biased())
    k = np.arange(rec.t.size)[None, :, None]
    received = rec.received[:n] & rec.broadcast[None, :, None]
    last = np.maximum.accumulate(np.where(received, k, 0), axis=1)  # step of the last received packet
    age = (k - last) * cfg.scenario.dt
    lost = rec.broadcast[None, :, None] & ~received & (age <= H[-1] + 1e-9)
    lost &= (rec.t >= cfg.metrics.t0_s)[None, :, None]  # the history is full: every outage was predicted
    assert lost.sum() >= 10
    kf = rec.hat[names.index("kf") * n:(names.index("kf") + 1) * n]
    for name, gain in (("gru", 1.0), ("gru_kf", 0.8), ("hybrid", 0.5)):
        i = names.index(name)
        c = rec.hat[i * n:(i + 1) * n] - kf  # (n, T, F, 10): the correction
        np.testing.assert_allclose(np.linalg.norm(c[..., :3], axis=-1)[lost], gain * b, rtol=1e-9, err_msg=name)
        np.testing.assert_allclose(c[..., 2:][lost], 0.0, atol=1e-12, err_msg=name)  # depth, angles, rates


def test_hybrid_needs_the_residual_predictor_naming_the_key(tmp_path):
    run_dir = tmp_path / "run"
    proc = run_cli("evaluate", "debug=tiny", "evaluate.estimators=[kf,hybrid]", f"hydra.run.dir={run_dir}",
                   cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "predictor.target" in proc.stderr and not run_dir.exists()


@pytest.mark.slow  # the CLI path of the residual design stays in test_report.py; this one adds hybrid and imm
def test_end_to_end_on_tiny_with_every_new_estimator(tmp_path):
    paths = [f"paths.dataset={tmp_path / 'leader.parquet'}", f"paths.model={tmp_path / 'gru.pt'}"]
    for stage, extra in (("generate", ["generate.families=[paper,lawnmower,random]", "generate.episodes=9",
                                       "scenario.duration_s=200"]),
                         ("train", ["predictor=residual", "scenario.duration_s=200"])):
        proc = run_cli(stage, "debug=tiny", *paths, *extra, f"hydra.run.dir={tmp_path / stage}", cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
    proc = run_cli("evaluate", "debug=tiny", "predictor=residual", *paths, "scenario=random",
                   "evaluate.leader=drawn", "evaluate.estimators=[hold,kf,gru,gru_kf,hybrid]",
                   f"hydra.run.dir={tmp_path / 'run'}", "evaluate.progress=false", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    import json

    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["predictor_design"] == "residual" and len(summary["gains"]) == 4
    # a checkpoint of the other design: one error line naming the key
    proc = run_cli("evaluate", "debug=tiny", *paths, "evaluate.estimators=[kf,gru_kf]",
                   f"hydra.run.dir={tmp_path / 'bad'}", cwd=tmp_path)
    assert proc.returncode == 2 and "predictor.target" in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert to_dict(config())["predictor"]["target"] == "residual"
