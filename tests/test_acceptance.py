"""Slow acceptance checks on the full 1500-s paper scenario (``make test-slow``)."""

from dataclasses import replace

import numpy as np
import pytest

from uuvgrukf.analysis import metrics as M
from uuvgrukf.config import Config, EvaluateConfig
from uuvgrukf.stages.evaluate import metrics_table, simulate

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def ideal_run():
    cfg = replace(Config(), evaluate=replace(EvaluateConfig(), estimators=["ideal"], episodes=1, progress=False))
    rec, names, E = simulate(cfg, show_progress=False)
    return cfg, rec, metrics_table(cfg, rec, names, E)


def test_paper_section_5_1_ideal_communication(ideal_run):
    _, _, table = ideal_run
    pos = table[table.quantity.isin(["x", "y", "z"])]
    settle = pos.groupby("vehicle", observed=True)["settle_time_s"].max()
    assert ((settle > 30.0) & (settle < 70.0)).all(), settle  # MATH §10 row 1 (paper: 46 s)
    after = table.set_index(["vehicle", "quantity"])["max_abs_after"]
    for v in (1, 2):
        assert max(after[(v, q)] for q in ("x", "y", "z")) < 0.1  # row 2
        assert after[(v, "theta")] < 1e-3  # row 3
        assert after[(v, "psi")] < 0.03  # row 4
        assert max(after[(v, q)] for q in ("x_dot", "y_dot", "z_dot")) < 0.05  # row 6


def test_followers_sit_10m_from_the_leader_30deg_either_side_of_its_wake(ideal_run):
    _, rec, _ = ideal_run
    late = rec.t >= 100.0
    lead = rec.eta[0, late, 0]
    wake = -np.stack([np.cos(lead[:, 4]), np.sin(lead[:, 4])], -1)
    for v, side in ((1, 1), (2, -1)):  # wake x offset > 0: port (UUV2), < 0: starboard (UUV3)
        rel = rec.eta[0, late, v, :2] - lead[:, :2]
        dist = np.linalg.norm(rel, axis=-1)
        np.testing.assert_allclose(dist, 10.0, atol=0.1)
        bearing = np.degrees(np.arccos(np.sum(rel * wake, -1) / dist))
        np.testing.assert_allclose(bearing, 30.0, atol=1.0)
        cross = wake[:, 0] * rel[:, 1] - wake[:, 1] * rel[:, 0]
        assert np.all(np.sign(cross) == side)
    sep = M.min_separation(rec.eta[..., :3])[0]
    assert sep.min() > 5.0
