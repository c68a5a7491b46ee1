"""The numba backend's driver (``sim.backend=numba``, issue 13): packs params, estimators, inputs, streaming
accumulators and the saved record into the tuples :mod:`uuvgrukf.sim.kernels_nb` reads, and runs the compiled
loop: the one compiled for this configuration (``kernels_nb.kernel``: the plant's mode, an IMM row or not).

Estimator state is initialised by the estimators' own ``init`` (numpy) and scattered into row-indexed arrays by each
estimator's ``Packer`` (:mod:`uuvgrukf.sim.packing`), so both backends start from the same numbers. The rows that
share a leader (the estimators of one episode) share one simulated leader: a first pass of the kernel moves each
group's leader over a span of steps into tables, a second moves every row's followers, reading them. The followers
run from stop to stop when a GRU row exists, a stop being every broadcast instant and every step where some follower
fuses a slot (its arrival, :mod:`uuvgrukf.sim.delivery`): before such a step the driver asks the predictor, in ONE
batched call, for every follower that fuses a lost slot there (what it needs is known before the step: the history,
which changes only when a slot is fused, the loss mask, and the coasting counter at the slot's stamp), writes the
predictions where the kernel reads them, and the compiled loop goes on; the other rows run the whole span on the
pool's threads meanwhile. On channel=acoustic the driver stops every row at every broadcast to decide the reception
and the arrival steps from the positions then. Otherwise the loop runs in one stretch, or twenty for a progress bar.
The kernel keeps, per follower, two saved copies of the estimator's chain state (after the newest fused stamp, and
the snapshot at the last broadcast) for the fusion at the stamp; see ``kernels_nb.chain_save``.

Adding an estimator to the compiled loop: (1) its numpy class in :mod:`uuvgrukf.estimators` (the reference);
(2) in ``kernels_nb``, a row code and its step: a branch in the kernel's silent path and in ``follower_step``
(or, like the IMM, a function the kernel calls itself, behind a compile-time flag of ``kernel`` so that other
configurations never compile it), with its state in :data:`State` if it needs arrays of its own; (3) a ``Packer``
in :mod:`uuvgrukf.sim.packing` (its code, parameters into ``Packed``, initial state into :data:`State`), listed in
its ``PACKERS``; (4) an equality case in ``tests/test_backends.py``. The kernel holds one parameter set per family:
``packing.supports`` refuses a second block of a family (numpy runs it).
"""

from __future__ import annotations

import heapq
import itertools
import logging
import time
from collections import deque, namedtuple
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from uuvgrukf.estimators.residual_family import ResidualBelief
from uuvgrukf.kernels.hydro import linearising_tau
from uuvgrukf.sim import kernels_nb as nb
from uuvgrukf.sim.delivery import events
from uuvgrukf.sim.kernels_nb import Est
from uuvgrukf.sim.medium import decide_frame
from uuvgrukf.sim.packing import Packed, UnsupportedError, blocks_of, packer_for, supports
from uuvgrukf.sim.params import SimParams

Sim = namedtuple("Sim", "dt T N F first_after tol age_edges band last_change period plan_rows plan_eta plan_dot "
                        "plan_ddot offsets metrics kinematic")
Ctrl = namedtuple("Ctrl", "c1 k h beta phi sw centres width gamma sigma dt rbf compensate")
PlantK = namedtuple("PlantK", "mode substeps damping frequency lumped has_current cur_var cur_freq hold_tau munk "
                              "nom_rest nom_nw has_tau_max has_rate cur_table cur_dt has_profile")
PlantA = namedtuple("PlantA", "pv phase cur_base tv ts cur_tab cur_rows prof")  # pv rows: kernels_nb.SIN ... CUR_GAINS
EstK = namedtuple("EstK", "dt coast L slot H fill_s fill_steps n_modes compensate")
# cx .. cint: two saved copies of each follower's chain state (0: after the newest fused stamp, 1: the snapshot at
# the last broadcast; kernels_nb.chain_save); done, stamp_k, c_ok, c_slot: the delivery layer's bookkeeping
State = namedtuple("State", "eta eta_dot W tau x P nu since count hist flags corr predicted imm_x imm_P imm_nu "
                            "imm_mu interact bad done stamp_k c_ok c_slot cx cP cnu csince cix ciP cinu cimu cint")
Inputs = namedtuple("Inputs", "broadcast bindex received noise gru_z gru_need arrival sent bstep")
# the leader of each group of rows that share one: per row its group; per group the state carried from stretch
# to stretch (eta0, ed0, the RBF weights W, the thrust tau_s) and, over a stretch, the tables the followers' pass
# reads: eta, ed (G, L + 1, 5) at each step and its end, the command u, the thrust tau (G, L, 5), the limit flag sat
# (G, L), and in mode FL the plant's time-only terms ft (G, L, 3 substeps, 5) (kernels_nb.stage_terms)
Lead = namedtuple("Lead", "group eta0 ed0 W tau_s eta ed u tau sat ft")
Acc = namedtuple("Acc", "af ai offs min_sep sat_n min_z")  # the two blocks of uuvgrukf.analysis.stream, slot offsets
Rec = namedtuple("Rec", "save_idx eta eta_dot eta_d eta_dot_d u_lin tau saturated hat extra")

log = logging.getLogger("uuvgrukf")
SWITCH_CODES = {"sat": 0, "tanh": 1, "sign": 2}
BLOCKS_PER_THREAD = 4  # row blocks per loop thread (row_blocks)
SHARE_LEADER = True  # rows whose leader inputs are equal share one simulated leader (False: one per row)
LEAD_BYTES = 64 * 2 ** 20  # the leader tables' budget: stretches are cut so that they fit


def _empty(*shape, dtype=float):
    return np.zeros(shape, dtype=dtype)


def _c(a, dtype=float) -> np.ndarray:
    """C-contiguous, writeable, of ``dtype``: one array type for every call, so one compiled specialisation."""
    return np.require(np.asarray(a, dtype=dtype), dtype, ["C", "W", "A"])


class Prepared:
    """Everything one compiled rollout needs, built once."""

    def __init__(self, params: SimParams, estimator, eta0: np.ndarray, eta_dot0: np.ndarray, inputs,
                 save_rows: np.ndarray, stream, acc: dict | None, link_out: dict | None = None,
                 packets: dict | None = None, medium_out: dict | None = None) -> None:
        why = supports(estimator)
        if why is not None:
            raise UnsupportedError(why)
        B, N, T, dt = params.batch, params.n_vehicles, params.n_steps, params.dt
        F = N - 1
        self.B, self.N, self.T, self.F = B, N, T, F
        c, pl = params.controller, params.plant
        self.ctrl = Ctrl(float(c.c1), float(c.k), float(c.h), float(c.beta), float(c.phi), SWITCH_CODES[c.switching],
                         _c(c.centres), float(c.width), float(c.gamma), float(c.sigma), float(c.dt),
                         bool(c.rbf), bool(params.compensate_current))
        hydro = pl.hydro
        current = pl.current if hydro is None else hydro.current
        pv = np.zeros((8, 5))  # the per-DOF vectors, rows named in kernels_nb
        pv[nb.SIN], pv[nb.COS] = pl.sin_amp, pl.cos_amp
        if current is not None:
            pv[nb.CUR_GAINS, :3] = current.gains
        base = _c(current.base) if current is not None else _empty(B, 3)
        table = None if current is None else current.table
        profile = None if current is None else current.profile
        tv, ts = _empty(B, N, 3, 5), _empty(B, N, 2)
        if hydro is not None:
            nom, tru = hydro.nominal, hydro.true
            pv[nb.NOM_MASS], pv[nb.NOM_LIN], pv[nb.NOM_QUAD] = nom.mass, nom.linear, nom.quadratic
            if hydro.tau_max is not None:
                pv[nb.TAU_MAX] = hydro.tau_max
            if hydro.tau_rate_max is not None:
                pv[nb.RATE_MAX] = hydro.tau_rate_max
            for j, a in enumerate((tru.mass, tru.linear, tru.quadratic)):
                tv[:, :, j] = np.broadcast_to(a, (B, N, 5))
            ts[..., 0], ts[..., 1] = np.broadcast_to(tru.restoring, (B, N)), np.broadcast_to(tru.net_weight, (B, N))
        self.plant_k = PlantK(
            0 if hydro is None else 1, int(pl.substeps), float(pl.damping), float(pl.frequency),
            bool(pl.lumped) if hydro is not None else True, current is not None,
            float(current.variation) if current is not None else 0.0,
            float(current.frequency) if current is not None else 0.0,
            bool(hydro.hold_tau) if hydro is not None else True, bool(hydro.nominal.munk) if hydro else False,
            float(hydro.nominal.restoring) if hydro else 0.0, float(hydro.nominal.net_weight) if hydro else 0.0,
            bool(hydro is not None and hydro.tau_max is not None),
            bool(hydro is not None and hydro.tau_rate_max is not None),
            table is not None, float(current.dt) if table is not None else 1.0, profile is not None)
        # a Gauss-Markov current's table and the row each batch row reads; the depth profile (2, P)
        self.plant_a = PlantA(pv, _c(pl.phase), base, tv, ts,
                              _c(table) if table is not None else _empty(1, 2, 3),
                              _c(current.rows, np.int64) if table is not None else np.zeros(B, np.int64),
                              _c(profile) if profile is not None else _empty(2, 1))
        plan = params.plan
        if stream is not None:
            after = np.arange(T) * dt >= stream.t0_s - 1e-9
            first_after = int(np.argmax(after)) if after.any() else T
            band, last_change, period, metrics = stream.band, stream.last_change, stream.period, True
        else:
            first_after, band, last_change, period, metrics = T, _empty(B, 10), np.full((1, T), -1), 1, False
        from uuvgrukf.analysis.stream import AGE_EDGES, TOL

        self.sim = Sim(float(dt), int(T), int(N), int(F), int(first_after), float(TOL), _c(AGE_EDGES), _c(band),
                       _c(last_change, np.int64), int(period), _c(params.plan_rows, np.int64), _c(plan.eta),
                       _c(plan.eta_dot), _c(plan.eta_ddot), _c(params.offsets).reshape(-1, 3), bool(metrics),
                       _c(np.zeros(plan.size, bool) if plan.kinematic is None else plan.kinematic, bool))
        self._estimators(estimator, eta0, eta_dot0, params, dt, bool(inputs.compensate))
        self.state = self._state(params, eta0, eta_dot0, hydro)
        noise = inputs.noise if inputs.noise is not None else np.zeros((0, 1, 1, 10))
        Pn = int(inputs.broadcast.sum())
        self.packets = packets
        arrival = np.full((B, Pn, max(F, 1)), np.iinfo(np.int64).max // 4, np.int64)
        if packets is not None and F:
            arrival[...] = packets["arrival"]
        self.inputs = Inputs(_c(inputs.broadcast, bool), _c(np.cumsum(inputs.broadcast) - 1, np.int64),
                             _c(inputs.received, bool), _c(noise),
                             _empty(B, max(F, 1), 10), np.zeros((B, max(F, 1)), bool), arrival, _empty(B, Pn, 10),
                             _c(np.flatnonzero(inputs.broadcast), np.int64))
        self.acc_dict = acc
        self.link, self.link_out = inputs.link, link_out
        self.medium, self.medium_out = inputs.medium, medium_out
        self.decides = inputs.link is not None or inputs.medium is not None  # reception decided at each broadcast
        from uuvgrukf.analysis.stream import new

        acc = acc if acc is not None else new(1, F, N)
        from uuvgrukf.analysis.stream import LAYOUT
        from uuvgrukf.sim.kernels_nb import ACC_ORDER

        offs = np.array([LAYOUT[name][1] for name in ACC_ORDER], np.int64)
        self.acc = Acc(acc["_f"], acc["_i"], offs, acc["min_sep"], acc["sat_n"], acc["min_z"])
        save_idx = np.full(B, -1, np.int64)
        save_idx[save_rows] = np.arange(save_rows.size)
        R = save_rows.size
        n_extra = len(self.extra_names)
        self.rec = Rec(save_idx, *(np.empty((R, T, N, 5)) for _ in range(6)), np.zeros((R, T, N), bool),
                       np.empty((R, T, F, 10)), np.full((R, T, F, max(n_extra, 1)), np.nan))
        self.save_rows = save_rows

    # ---------------------------------------------------------------- estimators
    def _estimators(self, estimator, eta0, eta_dot0, params: SimParams, dt: float, compensate: bool) -> None:
        p = Packed.empty(self.B, dt)
        self._blocks = [(packer_for(est), est, np.arange(self.B) if rows is None else np.asarray(rows))
                        for est, rows in blocks_of(estimator)]
        for packer, est, rows in self._blocks:
            packer.params(est, rows, p)
        self.est = Est(p.code, p.mode, p.trans, p.Q, p.R_true, p.R_gru, _c(p.mode_trans, np.int64), _c(p.Qm),
                       _c(p.M))
        self.est_k = EstK(float(dt), int(p.coast), int(p.L), int(p.slot), int(p.H), float(p.fill_s),
                          int(p.fill_steps), int(p.n_modes), compensate)
        self.hooks, self.extra_names = p.hooks, p.extra_names
        self._leader0 = np.concatenate([eta0[:, 0], eta_dot0[:, 0]], -1)

    def _state(self, params: SimParams, eta0, eta_dot0, hydro) -> State:
        B, N, F = self.B, self.N, self.F
        Fm, L, H, n = max(F, 1), self.est_k.L, self.est_k.H, self.est_k.n_modes
        m = params.controller.centres.shape[0]
        tau = np.zeros((B, N, 5)) if hydro is None else linearising_tau(hydro.nominal, eta0, eta_dot0,
                                                                           np.zeros((B, N, 5)))
        st = State(
            eta=eta0.astype(float).copy(), eta_dot=eta_dot0.astype(float).copy(),
            W=np.full((B, N, 5, m), params.controller.w0), tau=np.ascontiguousarray(tau, float),
            x=_empty(B, Fm, 10), P=_empty(B, Fm, 10, 10), nu=_empty(B, Fm, 5), since=_empty(B, Fm, dtype=np.int64),
            count=_empty(B, Fm, dtype=np.int64), hist=_empty(B, Fm, L, 10), flags=np.zeros((B, Fm, L), bool),
            corr=_empty(B, Fm, H, 10), predicted=np.zeros((B, Fm), bool),
            imm_x=_empty(B, Fm, n, 10), imm_P=_empty(B, Fm, n, 10, 10), imm_nu=_empty(B, Fm, n, 5),
            imm_mu=_empty(B, Fm, n), interact=np.zeros((B, Fm), bool), bad=np.full((B, 2), -1, np.int64),
            done=np.full((B, Fm), -1, np.int64), stamp_k=np.full((B, Fm), -1, np.int64), c_ok=np.zeros((B, Fm), bool),
            c_slot=np.full(B, -1, np.int64), cx=_empty(B, Fm, 2, 10), cP=_empty(B, Fm, 2, 10, 10),
            cnu=_empty(B, Fm, 2, 5), csince=_empty(B, Fm, 2, dtype=np.int64), cix=_empty(B, Fm, 2, n, 10),
            ciP=_empty(B, Fm, 2, n, 10, 10), cinu=_empty(B, Fm, 2, n, 5), cimu=_empty(B, Fm, 2, n),
            cint=np.zeros((B, Fm, 2), bool),
        )
        if F == 0:
            return st
        for packer, est, rows in self._blocks:
            packer.scatter(est.init(self._leader0[rows], F), rows, st, L)
        # the state "after the newest fused stamp" starts as the initial state (stamp -1: before step 0)
        for saved, a in ((st.cx, st.x), (st.cP, st.P), (st.cnu, st.nu), (st.csince, st.since), (st.cix, st.imm_x),
                         (st.ciP, st.imm_P), (st.cinu, st.imm_nu), (st.cimu, st.imm_mu), (st.cint, st.interact)):
            saved[:, :, 0] = a
        return st

    # ---------------------------------------------------------------- the link and the GRU where slots are fused
    def decide(self, k: int) -> None:
        """channel=acoustic or a shared medium: reception at broadcast step k from the positions at t_k (the
        function the numpy loop calls, :func:`uuvgrukf.sim.medium.decide_frame`), into the mask and the arrival
        steps the kernel reads."""
        m = int(self.inputs.bindex[k])
        kin = self.sim.kinematic[self.sim.plan_rows]  # a kinematic replay's leader is its plan at t_k (the kernel
        if kin.any():  # sets it at the top of step k; the link decides from the positions then)
            self.state.eta[kin, 0] = self.sim.plan_eta[self.sim.plan_rows[kin], k]
            self.state.eta_dot[kin, 0] = self.sim.plan_dot[self.sim.plan_rows[kin], k]
        decide_frame(self.link, self.medium, m, k, self.est_k.dt, self.state.eta[..., :3], self.inputs.received,
                     self.link_out, self.packets, self.medium_out)
        self.inputs.arrival[:, m, :self.F] = self.packets["arrival"][:, m]

    def before_events(self, k: int) -> None:
        """Predictions for every follower that fuses a lost slot at step k (one predictor call per family), from its
        history (unchanged since the last fused slot) and its coasting counter at the slot's stamp. Reads and
        writes only the GRU rows (the others may be running on another thread, :meth:`run`)."""
        st, inp, F, hr = self.state, self.inputs, self.F, self.hook_rows
        ev, slot = events(inp.arrival[hr, :, :F], st.done[hr, :F], int(inp.bindex[k]), k)
        k_m = inp.bstep[np.maximum(slot, 0)]  # (rows, F)
        rx_all = inp.received[hr[:, None], k_m, np.arange(F)]  # received[b, k_m[b, f], f]
        # the step the slot is fused at, and the coasting counter there (since counts from 1 at each step >= 1)
        k_f = k_m if self.est_k.compensate else np.full_like(k_m, k)
        since_at = st.since[hr, :F] + 1 - (k - k_f)
        for kind, est, rows in self.hooks:
            at = np.searchsorted(hr, rows)
            E, rx, kf = ev[at], rx_all[at], k_f[at]
            if kind == "kalman":
                need = E & ~rx & (st.count[rows, :F] >= est.L) & (est.is_gru | est.is_gru_kf)
                if est.max_coast_steps is not None:
                    need &= ~((kf >= 1) & (since_at[at] > est.max_coast_steps))
                need &= st.bad[rows, 0][:, None] < 0
                z = np.zeros(need.shape + (10,))
                if need.any():
                    z[need] = est.predictor.predict(st.hist[rows, :F][need][:, -est.L:])
                inp.gru_need[rows, :F] = need
                inp.gru_z[rows, :F] = z
            else:
                bel = ResidualBelief(x=None, P=None, nu=None, since=None, history=st.hist[rows, :F],
                                     flags=st.flags[rows, :F], count=st.count[rows, :F],
                                     corrections=st.corr[rows, :F], predicted=st.predicted[rows, :F])
                first_loss = E & ~rx & bel.flags[:, :, -1] & (bel.count > 0)
                corrections, predicted = est._predict(bel, first_loss)
                st.corr[rows, :F] = corrections
                st.predicted[rows, :F] = np.where(E, predicted & ~rx, bel.predicted)

    def leader_groups(self) -> tuple[np.ndarray, np.ndarray]:
        """(group of each row, first row of each group): rows whose leader is given the same inputs (plan, plant
        row, current, true model and initial state of vehicle 0) share one simulated leader; with the five
        estimators of an evaluation as rows of one episode, it is simulated once, not five times. The leader never
        reads a follower, so a shared leader is the same bits as one simulated per row."""
        B = self.B
        if not SHARE_LEADER:
            return np.arange(B), np.arange(B)
        st, pa = self.state, self.plant_a
        parts = (self.sim.plan_rows, pa.phase, pa.cur_base, pa.cur_rows, pa.tv[:, 0], pa.ts[:, 0], st.eta[:, 0],
                 st.eta_dot[:, 0], st.W[:, 0], st.tau[:, 0])
        key = np.concatenate([np.ascontiguousarray(a).reshape(B, -1).view(np.uint8) for a in parts], axis=1)
        seen: dict[bytes, int] = {}  # groups numbered in the order of their first rows
        group = np.array([seen.setdefault(row.tobytes(), len(seen)) for row in key], np.int64)
        first = np.flatnonzero(np.r_[True, group[1:] > np.maximum.accumulate(group)[:-1]]).astype(np.int64)
        return group, first

    def _lead(self, group: np.ndarray, first: np.ndarray, steps: int) -> Lead:
        st, G = self.state, first.size
        fl, n = self.plant_k.mode == 0, self.plant_k.substeps
        return Lead(_c(group, np.int64), _c(st.eta[first, 0]), _c(st.eta_dot[first, 0]), _c(st.W[first, 0]),
                    _c(st.tau[first, 0]), _empty(G, steps + 1, 5), _empty(G, steps + 1, 5), _empty(G, steps, 5),
                    _empty(G, steps, 5), np.zeros((G, steps), bool), _empty(G, steps if fl else 0, 3 * n, 5))

    def run(self, progress: Callable[[int], None] | None = None) -> float:
        """The whole rollout; returns the seconds spent in the first (compiling) call.

        Spans of at most :data:`LEAD_BYTES` of leader tables (usually the whole run): the shared leaders first,
        then the followers of every row in stretches between stops: every broadcast when the link decides there
        (acoustic, a shared medium) or a GRU row exists, every step where some follower fuses a slot when a GRU row
        exists (the predictions are made there, before the step); otherwise twenty stretches, for a progress
        bar, or one. Where GRU rows stop at every broadcast and no link decides, the other rows need no stop: they run
        the whole span on the pool's threads while this thread takes the GRU rows from stop to stop (their
        predictions are serial), so that two threads help."""
        T, B = self.T, self.B
        kern = nb.kernel(self.plant_k.mode == 0, bool((self.est.code == nb.IMM).any()))
        group, first = self.leader_groups()
        G = first.size
        per_step = 21 + (15 * self.plant_k.substeps if self.plant_k.mode == 0 else 0)  # float64s per group-step
        span = int(max(1, min(T, LEAD_BYTES // (G * 8 * per_step))))
        lead = self._lead(group, first, span)
        args = (self.sim, self.ctrl, self.plant_k, self.plant_a, self.est, self.est_k, self.state, self.inputs,
                self.acc, self.rec, lead)
        stops = {0, T, *range(0, T, span)}
        if progress is not None and not self.hooks:  # twenty stretches for the progress bar; each call costs
            stops.update(range(0, T, max(1, T // 20)))  # unboxing every argument (a few hundred microseconds)
        if self.hooks or self.decides:
            stops.update(int(k) for k in self.inputs.bstep)
        if self.hooks:
            stops.update(int(a) for a in np.unique(self.inputs.arrival) if a < T)
        heap = sorted(stops)
        from uuvgrukf.runtime import loop_threads

        n = loop_threads(B)
        rows = np.arange(B, dtype=np.int64)
        hooked = np.zeros(B, bool)
        for _, _, r in self.hooks:
            hooked[r] = True
        self.hook_rows = np.flatnonzero(hooked).astype(np.int64)
        free = np.flatnonzero(~hooked).astype(np.int64) if self.hooks and not self.decides else rows[:0]
        stepped = self.hook_rows if free.size else rows  # the rows taken from stop to stop
        t0 = time.perf_counter()
        if not kern.signatures:  # an empty range: compiles, or loads numba's cache (once per process)
            kern(nb.LEADER, 0, 0, 0, first, 0, 0, *args)
        compile_s = time.perf_counter() - t0
        pool = ThreadPoolExecutor(n) if n > 1 and B > 1 else None

        def blocks(which, k0, k1, lk0, part=nb.FOLLOWERS, threads=n):
            """Run rows ``which`` over [k0, k1) here (one thread) or on the pool in the :func:`row_blocks` of
            ``threads``; returns their futures."""
            if pool is None or which.size < 2 or threads < 2:
                kern(part, k0, k1, lk0, which, 0, which.size, *args)
                return []
            return [pool.submit(kern, part, k0, k1, lk0, which, b0, b1, *args)
                    for b0, b1 in row_blocks(which.size, threads)]

        n_free = max(1, n // 2)  # threads for the rows without stops, when GRU rows stop

        def drain(queue, k0, k1, lk0):
            """Run the row blocks of ``queue`` until it is empty (the free rows' work, shared by whichever threads
            take it: the pool's, and this one once its GRU rows are through the span; a deque's popleft is
            atomic)."""
            while True:
                try:
                    b0, b1 = queue.popleft()
                except IndexError:
                    return
                kern(nb.FOLLOWERS, k0, k1, lk0, free, b0, b1, *args)
        try:
            a = heapq.heappop(heap)
            while a < T:
                s0, s1 = a, min(T, a + span)
                for fut in blocks(first, s0, s1, s0, nb.LEADER):
                    fut.result()
                # the rows without stops hold n // 2 of the threads for the span, in small blocks; the GRU rows
                # take the rest, and their thread joins the others once they are through
                queue = deque(row_blocks(free.size, n)) if free.size else deque()
                background = ([pool.submit(drain, queue, s0, s1, s0) for _ in range(n_free)]
                              if queue and pool is not None else [])
                while a < s1:
                    if self.decides and self.inputs.broadcast[a]:
                        self.decide(a)
                        if self.hooks:
                            m = int(self.inputs.bindex[a])
                            for s in np.unique(self.inputs.arrival[:, m, :self.F]):
                                if a < s < T:
                                    heapq.heappush(heap, int(s))
                    if self.hooks:
                        self.before_events(a)
                    while heap[0] <= a:
                        heapq.heappop(heap)
                    b = heap[0]
                    # every thread once the other rows are through the span
                    busy = any(not fut.done() for fut in background)
                    for fut in blocks(stepped, a, b, s0, threads=n - n_free if busy else n):
                        fut.result()
                    if progress is not None:
                        progress(b)
                    a = heapq.heappop(heap)
                drain(queue, s0, s1, s0)
                for fut in background:
                    fut.result()
        finally:
            if pool is not None:
                pool.shutdown()
        if self.packets is not None and self.F:
            self.packets["arrival"][...] = self.inputs.arrival[..., :self.F]
        return compile_s


def row_blocks(B: int, n: int) -> list[tuple[int, int]]:
    """Rows [0, B) as contiguous blocks [b0, b1) for ``n`` threads: :data:`BLOCKS_PER_THREAD` per thread, which the
    pool's threads take from its queue as each finishes. Rows come grouped by estimator and a Kalman or IMM row
    costs more than an ideal one, so n equal blocks would leave a thread idle while another works; each row's
    arithmetic is its own, so the results do not depend on the partition."""
    if n <= 1:
        return [(0, B)]
    edges = np.linspace(0, B, min(B, n * BLOCKS_PER_THREAD) + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]


def first_failure(bad: np.ndarray, N: int) -> tuple[int, int, str] | None:
    """(row, step, what) of the earliest non-finite state, or None."""
    rows = np.flatnonzero(bad[:, 0] >= 0)
    if rows.size == 0:
        return None
    k = bad[rows, 0].min()
    at = rows[bad[rows, 0] == k]
    vehicle = at[bad[at, 1] < N]
    b = int(vehicle[0]) if vehicle.size else int(at[0])
    i = int(bad[b, 1])
    what = (f"vehicle {i} ({'leader' if i == 0 else f'follower UUV{i + 1}'})" if i < N
            else f"the leader estimate of follower UUV{i - N + 2}")
    return b, int(k), what


def rows_named(row_names: Sequence[str] | None, b: int) -> str:
    return row_names[b] if row_names is not None else f"row {b}"
