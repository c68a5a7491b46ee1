import numpy as np

from uuvgrukf.analysis import metrics as M


def test_settle_time_known_cases():
    t = np.arange(11.0)
    band = np.array([0.5])
    e = np.array([2, 1, 0.6, 0.4, 0.7, 0.3, 0.2, 0.1, 0.0, 0.0, 0.0])[:, None]
    assert M.settle_time(e, t, band)[0] == 5.0  # last excursion at t = 4
    assert M.settle_time(np.zeros((11, 1)), t, band)[0] == 0.0
    late = e.copy()
    late[-1] = 1.0
    assert np.isnan(M.settle_time(late, t, band)[0])


def test_max_rmse_and_jitter_after_t0():
    t = np.arange(6.0)
    e = np.array([10.0, -10.0, 1.0, -1.0, 1.0, 3.0])[:, None]
    assert M.max_abs_after(e, t, 2.0)[0] == 3.0
    np.testing.assert_allclose(M.rmse(e, t, 2.0)[0], np.sqrt((1 + 1 + 1 + 9) / 4))
    jmax, jrms = M.jitter(e, t, 2.0)
    assert jmax[0] == 2.0  # differences within t >= 2: -2, 2, 2
    np.testing.assert_allclose(jrms[0], 2.0)


def test_errors_wrap_angles_and_min_separation():
    eta = np.array([[0, 0, 0, 0, np.pi - 0.01]])
    eta_d = np.array([[0, 0, 0, 0, -np.pi + 0.01]])
    e = M.errors(eta, np.zeros((1, 5)), eta_d, np.zeros((1, 5)))
    np.testing.assert_allclose(e[0, 4], -0.02, atol=1e-12)
    pos = np.zeros((1, 2, 3, 3))
    pos[0, :, 1, 0] = [5.0, 2.0]
    pos[0, :, 2, 0] = [10.0, 10.0]
    np.testing.assert_allclose(M.min_separation(pos)[0], [2.0, 2.0, 5.0])


def test_interval95():
    mean, lo, hi, n = M.interval95(np.array([1.0, 2.0, 3.0, np.nan]))
    assert n == 3 and mean == 2.0 and lo < 2.0 < hi
    np.testing.assert_allclose(hi - mean, 4.302652729911275 * 1.0 / np.sqrt(3))  # t_{0.975, 2}
