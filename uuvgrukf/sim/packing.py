"""How estimators enter the compiled loop (:mod:`uuvgrukf.sim.fast`): which ones it runs (:func:`supports`), and
per estimator class a :class:`Packer` that gives its rows' code in ``kernels_nb``, packs its parameters into
:class:`Packed` and scatters its numpy ``init`` into the kernel's row arrays. The steps to add an estimator are in
:mod:`uuvgrukf.sim.fast`'s docstring."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from uuvgrukf.estimators.base import Ideal, Stacked
from uuvgrukf.estimators.imm import IMM
from uuvgrukf.estimators.kf_backends import BatchedKF
from uuvgrukf.estimators.residual_family import ResidualFamily
from uuvgrukf.estimators.strategies import Hold, KalmanFamily
from uuvgrukf.kernels.kalman import transition_matrix
from uuvgrukf.sim import kernels_nb as nb

TRANSITION_CODES = {"kinematic": 0, "cv": 1}


class UnsupportedError(ValueError):
    """What the numba backend cannot run (the filterpy KF backend, a foreign estimator)."""


def blocks_of(estimator) -> list[tuple[object, np.ndarray]]:
    if isinstance(estimator, Stacked):
        return list(estimator.blocks)
    return [(estimator, None)]


def supports(estimator) -> str | None:
    """None if the numba backend can run ``estimator``, else why not."""
    for est, _ in blocks_of(estimator):
        if isinstance(est, KalmanFamily | ResidualFamily) and not isinstance(est.backend, BatchedKF):
            return "kalman.backend=filterpy (the oracle) runs in Python only"
        if not any(isinstance(est, cls) for cls, _ in PACKERS):
            return f"estimator {type(est).__name__} has no compiled version"
    # the kernel holds one parameter set per family (Q, R, transition, history length) and one coasting limit: a
    # second block of a family, or two limits, would silently take the other's
    families = [type(est).__name__ for est, _ in blocks_of(estimator) if isinstance(est, KalmanFamily | ResidualFamily
                                                                                    | IMM)]
    twice = sorted({f for f in families if families.count(f) > 1})
    if twice:
        return f"two {twice[0]} blocks (the compiled loop holds one parameter set per estimator family)"
    coasts = {est.max_coast_steps for est, _ in blocks_of(estimator) if isinstance(est, KalmanFamily | ResidualFamily
                                                                                 | IMM)}
    if len(coasts) > 1:
        return "blocks with different coasting limits (the compiled loop holds one)"
    return None


@dataclass
class Packed:
    """The kernel's estimator parameters as the packers fill them: per row its code and mode, one parameter set
    per family (index 0 the Kalman family, 1 the residual family, 2 the IMM's R), the IMM's modes, one coasting
    limit, and the hooks the driver calls before a step that fuses a lost slot."""

    code: np.ndarray
    mode: np.ndarray
    trans: np.ndarray
    Q: np.ndarray
    R_true: np.ndarray
    R_gru: np.ndarray
    A: np.ndarray
    dt: float
    coast: int = -1
    L: int = 1
    slot: int = 1
    H: int = 1
    fill_s: float = 0.0
    fill_steps: int = 1
    n_modes: int = 1
    mode_trans: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    Qm: np.ndarray = field(default_factory=lambda: np.zeros((1, 10, 10)))
    M: np.ndarray = field(default_factory=lambda: np.ones((1, 1)))
    extra_names: tuple[str, ...] = ()
    hooks: list = field(default_factory=list)

    @classmethod
    def empty(cls, B: int, dt: float) -> Packed:
        return cls(np.zeros(B, np.int64), np.zeros(B, np.int64), np.zeros(2, np.int64), np.zeros((2, 10, 10)),
                   np.zeros((3, 10, 10)), np.zeros((10, 10)), transition_matrix(dt), dt, fill_s=dt)

    def coast_from(self, est) -> None:
        if est.max_coast_steps is not None:
            self.coast = int(est.max_coast_steps)


class Packer:
    """How one estimator class enters the compiled loop: its rows' code in the kernel (``kernels_nb.IDEAL`` ...),
    its parameters (``params``: into :class:`Packed`) and its initial state (``scatter``: what its numpy ``init``
    returns, into the row arrays of ``fast.State``), so that both backends start from the same numbers."""

    code = -1

    def params(self, est, rows: np.ndarray, p: Packed) -> None:
        p.code[rows] = self.code

    def scatter(self, b0, rows: np.ndarray, st, L: int) -> None:
        """Nothing to scatter (the ideal estimator keeps no state)."""


class IdealPacker(Packer):
    code = nb.IDEAL


class HoldPacker(Packer):
    code = nb.HOLD

    def params(self, est, rows, p):
        super().params(est, rows, p)
        p.mode[rows] = int(est.stop)  # the kernel's HOLD mode 1: a stopped leader at the packet's pose

    def scatter(self, b0, rows, st, L):
        st.x[rows] = b0


class KalmanPacker(Packer):
    """The Kalman family (kf, gru, gru_kf: parameter set 0); :class:`ResidualPacker` the residual family (1)."""

    code, fam = nb.KALMAN, 0

    def params(self, est, rows, p):
        bk = est.backend
        if not np.array_equal(bk.A, p.A) or bk.substeps != 1 or abs(bk.dt - p.dt) > 1e-12:
            raise UnsupportedError("the compiled KF assumes A of MATH Eq. 43 on the control period")
        super().params(est, rows, p)
        p.trans[self.fam] = TRANSITION_CODES[bk.transition]
        p.Q[self.fam] = np.broadcast_to(bk.Q, (10, 10))
        p.R_true[self.fam] = est.R_true
        p.coast_from(est)
        p.L = max(p.L, est.L)
        self.family_params(est, rows, p)

    def family_params(self, est, rows, p):
        p.mode[rows] = [{"kf": nb.M_KF, "gru": nb.M_GRU, "gru_kf": nb.M_GRU_KF}[m] for m in est.modes]
        if est.R_gru is not None:
            p.R_gru = np.asarray(est.R_gru, float)
        if est.uses_gru:
            p.hooks.append(("kalman", est, rows))

    def scatter(self, b0, rows, st, L):
        st.x[rows], st.P[rows], st.nu[rows], st.since[rows] = b0.x, b0.P, b0.nu, b0.since
        st.count[rows] = b0.count
        hist = b0.history
        st.hist[rows, :, L - hist.shape[2]:] = hist


class ResidualPacker(KalmanPacker):
    code, fam = nb.RESIDUAL, 1

    def family_params(self, est, rows, p):
        p.slot, p.H = est.slot, est.H
        p.fill_s = float(est.predictor.sample_period_s)
        p.fill_steps = max(1, round(p.fill_s / p.dt))
        p.hooks.append(("residual", est, rows))

    def scatter(self, b0, rows, st, L):
        super().scatter(b0, rows, st, L)
        st.flags[rows], st.corr[rows], st.predicted[rows] = b0.flags, b0.corrections, b0.predicted


class IMMPacker(Packer):
    code = nb.IMM

    def params(self, est, rows, p):
        m = est.params
        if not all(np.array_equal(a, p.A) for a in m.A):
            raise UnsupportedError("the compiled IMM assumes A of MATH Eq. 43 on the control period")
        super().params(est, rows, p)
        p.n_modes, p.R_true[2] = m.n, est.R_true
        p.coast_from(est)
        # a mode's label is its model name, numbered where a model repeats (imm.mode_labels)
        p.mode_trans = np.array([TRANSITION_CODES[label.rstrip("0123456789")] for label in m.names], np.int64)
        p.Qm, p.M = np.asarray(m.Q, float), np.asarray(m.M, float)
        p.extra_names = est.extra_names

    def scatter(self, b0, rows, st, L):
        st.imm_x[rows], st.imm_P[rows], st.imm_nu[rows] = b0.x, b0.P, b0.nu
        st.imm_mu[rows], st.since[rows] = b0.mu, b0.since
        st.interact[rows] = b0.interact


# the compiled estimators by class, the first that matches (see the module docstring to add one)
PACKERS: tuple[tuple[type, Packer], ...] = ((Ideal, IdealPacker()), (Hold, HoldPacker()),
                                             (ResidualFamily, ResidualPacker()), (KalmanFamily, KalmanPacker()),
                                             (IMM, IMMPacker()))


def packer_for(est) -> Packer:
    for cls, packer in PACKERS:
        if isinstance(est, cls):
            return packer
    raise UnsupportedError(f"estimator {type(est).__name__} has no compiled version")
