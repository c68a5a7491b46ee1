"""The single-run report's "Link" section (issue 18), for every channel kind: per estimator that uses the link and
follower, the realised loss, delay and age of information (summary.json's ``"link"``) beside the AoI closed forms
of MATH §12.5 where the loss is i.i.d.; on a shared medium (``channel.mac=aloha|tdma``) the losses by cause, the
relay and a timeline of one frame (:mod:`uuvgrukf.report.medium`); for channel=acoustic the link budget of the
run's configuration (PER against range, closed form) with the run's realised loss per range bin (on a shared
medium, of the direct packets the channel decided: those lost to a collision or deafness left out); the AoI
distribution per follower.

Closed forms (MATH §12.5) for the broadcast period T, a fixed delay D and i.i.d. loss p:

    mean AoI = D + T (1 + p) / (2 (1 - p)),    mean peak AoI = D + T / (1 - p)

with p the follower's realised loss rate (summary.json, every episode and broadcast) and D = ``channel.delay_s`` as
the loop applies it: rounded up to the control step (:func:`uuvgrukf.sim.delivery.arrival_steps`; 0.5 s at
dt = 0.1 s stays 0.5 s, 0.45 s becomes 0.5 s). They hold for channel=bernoulli and channel=none (p = 0); a
Gilbert–Elliott loss comes in bursts and an acoustic packet's loss and delay depend on its range, so those get none.

The per-packet data (range at transmit time, received) and the AoI series come from the saved episodes of
timeseries.parquet (``evaluate.save_timeseries``): summary.json keeps only their means.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from uuvgrukf.analysis.estimate import TOL
from uuvgrukf.analysis.stats import LINK_FREE
from uuvgrukf.errors import UserError
from uuvgrukf.kernels import acoustic
from uuvgrukf.report import figures, medium, tables
from uuvgrukf.report.document import Doc, fmt
from uuvgrukf.report.figure_data import Plot
from uuvgrukf.report.load import Run, read_saved
from uuvgrukf.report.output import ReportDir

COLUMNS = ("episode", "estimator", "vehicle", "t", "broadcast", "received", "aoi_s", "packet_range_m")
IID_KINDS = ("bernoulli", "none")  # the kinds whose loss is i.i.d. (none: p = 0) and delay fixed
MIN_PER_BIN = 20  # packets per range bin and estimator, on average
MAX_BINS = 8  # range bins of the realised loss
MC_DRAWS, MC_SEED = 2000, 0  # the fixed Monte Carlo of the fading-averaged PER
Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile
PER_LEVELS = (0.01, 0.5, 0.99)  # the ranges where the mean-SNR PER crosses these are named in the text
AOI_BINS = 200  # at most this many bins between 0 and the largest AoI (each a whole number of steps)


def used_delay_s(delay_s: float, dt: float) -> float:
    """D: a fixed stamp-to-decode delay as the loop fuses it, rounded up to the control step ``dt``."""
    from uuvgrukf.sim.delivery import arrival_steps  # the loop's own rounding; the simulator is imported lazily

    return float(arrival_steps(0, delay_s, dt)) * dt


def aoi_closed_forms(p: float, period_s: float, delay_s: float) -> tuple[float, float]:
    """(mean AoI, mean peak AoI) [s] under i.i.d. loss ``p`` < 1 (MATH §12.5)."""
    return delay_s + period_s * (1.0 + p) / (2.0 * (1.0 - p)), delay_s + period_s / (1.0 - p)


def wilson(k: np.ndarray, n: np.ndarray, z: float = Z95) -> tuple[np.ndarray, np.ndarray]:
    """The Wilson score interval of a binomial proportion k / n (within [0, 1], sensible at k = 0 and k = n;
    widened by the rounding, if any, to hold k / n itself)."""
    k, n = np.asarray(k, float), np.asarray(n, float)
    phat = k / n
    denom = 1.0 + z * z / n
    centre = (phat + z * z / (2.0 * n)) / denom
    half = z * np.sqrt(phat * (1.0 - phat) / n + z * z / (4.0 * n * n)) / denom
    return np.clip(np.minimum(centre - half, phat), 0.0, 1.0), np.clip(np.maximum(centre + half, phat), 0.0, 1.0)


class LossModel:
    """The packet loss that the acoustic link budget of a ``ChannelConfig`` ``ch`` predicts at a range at transmit
    time: the closed forms of :mod:`uuvgrukf.kernels.acoustic` through :func:`uuvgrukf.sim.link.budget`, with the
    burst layer's stationary loss ``channel.loss_rate`` as an independent cause, 1 - (1 - PER)(1 - loss_rate).
    With fading (Rician, or a log-normal gain) the average over the fading is a Monte Carlo of :data:`MC_DRAWS`
    fades from a fixed seed through the functions the loop uses (``faded``)."""

    def __init__(self, ch) -> None:
        from uuvgrukf.sim.link import budget

        self.ch, self.b = ch, budget(ch)
        self.burst = float(ch.loss_rate)
        rician = ch.fading.value == "rician"
        self.faded = rician or ch.lognormal_db > 0
        x, y, xi = np.random.default_rng(MC_SEED).standard_normal((3, MC_DRAWS))
        self.power = acoustic.rician_power(ch.rician_k, x, y) if rician else np.ones(MC_DRAWS)
        self.gain_db = acoustic.lognormal_gain_db(ch.lognormal_db, xi)

    def _per(self, snr: np.ndarray) -> np.ndarray:
        b = self.b
        per = acoustic.per_from_snr(snr, b.bandwidth_hz, b.bitrate_bps, b.n_bytes, b.modulation, b.min_per,
                                    b.detect_snr_db)
        return 1.0 - (1.0 - per) * (1.0 - self.burst)

    def loss(self, r: np.ndarray, faded: bool = False) -> np.ndarray:
        """The loss at the ranges ``r`` (R,) [m]: of the mean SNR, or (``faded``, where there is fading) its mean
        over the fading."""
        b = self.b
        mean = acoustic.snr_db(b.source_level_db, np.asarray(r, float), b.frequency_khz, b.spreading, b.shipping,
                               b.wind_mps, b.bandwidth_hz)
        if not (faded and self.faded):
            return self._per(mean)
        out = np.empty(mean.shape)
        for i in range(0, mean.size, 256):  # (256, MC_DRAWS) at a time
            snr = acoustic.faded_snr_db(mean[i:i + 256, None], self.power, self.gain_db)
            out[i:i + 256] = self._per(snr).mean(1)
        return out

    def expected(self, r: np.ndarray) -> np.ndarray:
        """The loss a packet at range ``r`` meets on average: over the fading where there is some."""
        return self.loss(r, faded=True)

    def crossing(self, level: float, lo: float = 1.0, hi: float = 1e6) -> float | None:
        """The range [m] in [lo, hi] where the loss of the mean SNR reaches ``level`` (it grows with the range,
        the SNR falls): ``lo`` when it is there already, None when it is not by ``hi``; bracketed on a log grid,
        then bisected to 1e-9 relative."""
        r = np.geomspace(lo, hi, 600)
        above = np.flatnonzero(self.loss(r) >= level)
        if not above.size:
            return None
        if above[0] == 0:
            return lo
        a, b = math.log(r[above[0] - 1]), math.log(r[above[0]])
        while b - a > 1e-9:
            mid = 0.5 * (a + b)
            a, b = (a, mid) if self.loss(np.array([math.exp(mid)]))[0] >= level else (mid, b)
        return math.exp(b)


def packets(ts: pd.DataFrame, users: Sequence[str]) -> pd.DataFrame:
    """The packets of the saved episodes: one row per broadcast and follower of the estimators ``users``."""
    if ts.empty:
        return ts
    return ts[ts["broadcast"].astype(bool) & (ts["vehicle"] > 0) & ts["estimator"].isin(users)
              & np.isfinite(ts["packet_range_m"].to_numpy(float))]


def range_edges(ranges: np.ndarray, estimators: int) -> np.ndarray:
    """Log-spaced range bin edges over ``ranges``, about :data:`MIN_PER_BIN` packets per bin and estimator."""
    lo, hi = max(float(ranges.min()), 1e-3), max(float(ranges.max()), 1e-3)
    n = int(np.clip(ranges.size // max(estimators, 1) // MIN_PER_BIN, 1, MAX_BINS)) if hi > lo * 1.001 else 1
    edges = np.geomspace(lo, hi, n + 1) if n > 1 else np.array([lo, hi])
    edges[0], edges[-1] = edges[0] * (1 - 1e-9), edges[-1] * (1 + 1e-9)
    return edges


def loss_by_range(pk: pd.DataFrame, users: Sequence[str], model: LossModel) -> pd.DataFrame:
    """``tables/link_by_range.csv``: per estimator and range bin the packets, those lost, the realised loss with
    its Wilson 95 % interval, and ``expected_loss``, the mean over the bin's packets of the formula's loss at
    each packet's own range (:meth:`LossModel.expected`)."""
    d = pk["packet_range_m"].to_numpy(float)
    edges = range_edges(d, len(users))
    rows = []
    for est in users:
        g = pk[pk["estimator"] == est]
        r, lost = g["packet_range_m"].to_numpy(float), ~g["received"].to_numpy(bool)
        idx = np.clip(np.searchsorted(edges, r, side="right") - 1, 0, edges.size - 2)
        for i in np.unique(idx):
            sel = idx == i
            n, k = int(sel.sum()), int(lost[sel].sum())
            lo, hi = wilson(k, n)
            rows.append({"estimator": est, "range_low_m": edges[i], "range_high_m": edges[i + 1],
                         "range_mean_m": float(r[sel].mean()), "packets": n, "lost": k, "loss": k / n,
                         "ci_low": float(lo), "ci_high": float(hi),
                         "expected_loss": float(model.expected(r[sel]).mean())})
    return pd.DataFrame(rows)


def budget_plot(model: LossModel, r: np.ndarray, by_range: pd.DataFrame, users: Sequence[str], saved: int) -> Plot:
    """The link-budget figure at the ranges ``r``: the closed forms and the realised loss per range bin."""
    ch = model.ch
    points = []
    for est in users:
        g = by_range[by_range["estimator"] == est] if not by_range.empty else by_range
        if not g.empty:
            points.append((est, *(g[c].to_numpy(float) for c in ("range_mean_m", "loss", "ci_low", "ci_high"))))
    fading = []
    if ch.fading.value == "rician":
        fading.append(f"Rician K = {ch.rician_k:g}")
    if ch.lognormal_db > 0:
        fading.append(f"log-normal σ = {ch.lognormal_db:g} dB")
    caption = ("Link budget of this run's configuration: packet loss against the range at transmit time; solid, "
               "the closed-form PER of the mean SNR (MATH §12.1)")
    if model.faded:
        caption += (f"; dashed, that PER averaged over the per-packet fading ({', '.join(fading)}; a fixed "
                    f"{MC_DRAWS}-draw Monte Carlo of the same formulas), which the realised loss should follow")
    if model.burst:
        caption += (f"; both with the Gilbert–Elliott burst layer's stationary loss {model.burst:g} as an "
                    f"independent cause")
    if points:
        caption += (f". Points: the realised loss of the packets of the {saved} saved episode(s) per estimator in "
                    f"log-spaced range bins, at the bins' mean range, with Wilson 95 % intervals (the estimators "
                    f"meet the same draws, so their points are not independent); `tables/link_by_range.csv` has "
                    f"each bin's counts and the formula's expected loss at its packets' own ranges")
    caption += "."
    return Plot("link_budget", figures.link_budget,
                {"r": r, "per": model.loss(r), "per_faded": model.expected(r) if model.faded else None,
                 "points": points,
                 "title": f"Link budget: {ch.bitrate_bps:g} bit/s, {ch.frequency_khz:g} kHz, SL "
                          f"{ch.source_level_db:g} dB, {ch.modulation.value}"},
                caption)


def _histogram(a: np.ndarray, width: float, top: float) -> tuple[np.ndarray, np.ndarray]:
    edges = width * np.arange(math.floor(top / width) + 2)
    counts, _ = np.histogram(a, edges)
    return edges, counts / (a.size * width)


def aoi_plot(ts: pd.DataFrame, users: Sequence[str], t0: float, dt: float,
             closed: dict[str, tuple[float, float]] | None, loss: dict[str, float]) -> Plot | None:
    """The AoI distribution per follower over the saved episodes after t0 (None: nothing saved). Each step k
    stands for its interval [t_k, t_k + dt), where the AoI runs from aoi_s to aoi_s + dt: it is counted at its
    middle, aoi_s + dt / 2, in bins of a whole number of steps (the time average of the metrics, MATH §12.5)."""
    rows = ts[(ts["vehicle"] > 0) & ts["estimator"].isin(users) & (ts["t"] >= t0 - TOL)] if not ts.empty else ts
    if rows.empty:
        return None
    rows = rows.sort_values(["estimator", "vehicle", "episode", "t"], kind="stable")
    top = float(rows["aoi_s"].max()) + dt / 2
    width = dt * max(1, math.ceil(top / (AOI_BINS * dt)))
    panels = []
    for v, fv in rows.groupby("vehicle", sort=True):
        name = f"UUV{int(v) + 1}"
        series = {est: g["aoi_s"].to_numpy(float) + dt / 2 for est, g in fv.groupby("estimator", sort=False)}
        series = {e: series[e] for e in users if e in series}
        first = next(iter(series.values()))
        if len(series) > 1 and all(np.array_equal(a, first) for a in series.values()):
            curves = [("every estimator (identical)", None, *_histogram(first, width, top))]
        else:
            curves = [(e, e, *_histogram(a, width, top)) for e, a in series.items()]
        title = name + (f", realised loss {fmt(loss[name])}" if name in loss else "")
        panels.append((title, curves, None if closed is None else closed.get(name)))
    caption = (f"Age of information Δ(t) = t − t_s of the newest packet fused, per follower: its distribution "
               f"over the time after t0 of the saved episodes, as the fraction of time per second in "
               f"{width:g}-s bins (log axis; a lost packet adds a period to the sawtooth, hence the steps)")
    if closed is not None:
        caption += ("; vertical lines: the closed forms of MATH §12.5 at the follower's realised loss, the mean "
                    "(dashed) and the mean peak (dotted)")
    return Plot("aoi_distribution", figures.aoi_distribution,
                {"panels": panels, "title": "Age of information per follower"}, caption + ".")


def _closed_text(frame: pd.DataFrame, kind: str, period: float, delay_s: float, D: float, dt: float) -> str:
    """How the run's AoI compares with the closed forms (``frame``: :func:`tables.link_frame`)."""
    text = (f"Closed forms (MATH §12.5), i.i.d. loss p (channel={kind}), period T = {period:g} s, delay D: mean AoI "
            f"D + T(1 + p)/(2(1 − p)), mean peak AoI D + T/(1 − p), at each row's realised p (every broadcast of "
            f"every episode). D = {D:g} s: channel.delay_s = {delay_s:g} s rounded up to the control step "
            f"(dt = {dt:g} s), as the loop fuses the packet (`uuvgrukf.sim.delivery`); the mean delay column is "
            f"the unrounded one.")
    parts = []
    for col, closed, what in (("aoi_mean_s", "aoi_mean_closed_s", "mean AoI"),
                              ("aoi_peak_s", "aoi_peak_closed_s", "mean peak")):
        rel = (frame[col] / frame[closed] - 1.0).abs().dropna()
        if not rel.empty:
            parts.append(f"the {what} within {fmt(100 * rel.max())} %")
    if parts:
        text += (f" Over the {len(frame)} rows the run has " + " and ".join(parts) + " of its closed form (a "
                 "finite run: the AoI is averaged after t0, p over the whole run).")
    return text


def _channel(run: Run):
    """The run's ``ChannelConfig`` (from its config.yaml), or the reason it cannot be rebuilt."""
    from uuvgrukf.config import load

    try:
        return load(run.config).channel, None
    except UserError as exc:
        return None, f"link-budget figure: the run's config does not load with this version ({exc})"


def _budget(doc: Doc, outs: ReportDir, run: Run, pk: pd.DataFrame, users: Sequence[str], saved: int) -> list[str]:
    """The acoustic link budget: the ranges where the PER crosses :data:`PER_LEVELS`, the figure and
    ``tables/link_by_range.csv``; returns what was skipped."""
    ch, why = _channel(run)
    if ch is None:
        return [why]
    model = LossModel(ch)
    marks = [(q, model.crossing(q)) for q in PER_LEVELS]
    r99 = marks[-1][1]
    hi = 2.0 * r99 if r99 is not None and r99 > 1.0 else 1e4  # the whole transition, and every packet
    if not pk.empty:
        hi = max(hi, 2.0 * float(pk["packet_range_m"].max()))
    named = [f"{100 * q:g} % at {'≤ 1' if r <= 1.0 else fmt(r)} m" for q, r in marks if r is not None]
    text = ("The PER of the mean SNR of this configuration reaches "
            + (", ".join(named) if named else "none of 1 %, 50 %, 99 % between 1 m and 1000 km"))
    if not pk.empty:
        d = pk["packet_range_m"]
        text += f"; the packets of the saved episodes flew {fmt(float(d.min()))}–{fmt(float(d.max()))} m"
    doc.p(text + ".")
    by_range = loss_by_range(pk, users, model) if not pk.empty else pd.DataFrame()
    if not by_range.empty:
        outs.table(tables.Table("link_by_range", by_range, []))
    plot = budget_plot(model, np.geomspace(1.0, hi, 300), by_range, users, saved)
    doc.img(outs.figure(plot), plot.caption)
    return [] if not by_range.empty else ["the realised loss per range bin: the run saved no timeseries"]


def write(doc: Doc, outs: ReportDir, run: Run) -> None:
    """The "Link" section of the single-run report of ``run`` (heading level 2, subsections at 3)."""
    summary = run.summary
    ch = summary.get("channel") or run.config.get("channel") or {}
    kind, period, dt = str(ch.get("kind")), float(ch.get("broadcast_period_s", 4.0)), float(summary["dt"])
    t0 = float(run.config["metrics"].get("t0_s", 0.0))
    users = [e for e in run.estimators if e not in LINK_FREE]
    doc.h(2, "Link")
    if not users or not summary.get("link"):
        doc.p(f"No estimator of this run uses the link ({', '.join(LINK_FREE)} reads the true leader state).")
        return
    shared = medium.uses_medium(run.config)  # channel.mac=aloha|tdma: timing T_tx + d/c + T_proc, collisions
    iid = kind in IID_KINDS and not shared
    delay_s = float(ch.get("delay_s") or 0.0)
    D = used_delay_s(delay_s, dt) if iid else math.nan
    table = tables.link_table(summary, (lambda p: aoi_closed_forms(p, period, D)) if iid else None, users)
    how = ("the loss comes from each packet's link budget at the range between the two vehicles at transmit "
           "time, so an estimator that holds its followers farther off loses more, and its delay is "
           "T_tx + d/c + T_proc (the mean SNR and range are at transmit time)" if kind == "acoustic" else
           "the loss does not depend on where the vehicles are, so every estimator meets the same packets")
    if shared:
        how += ("; on the shared medium (channel.mac) every vehicle transmits, so a packet is also lost to a "
                "collision or a deaf receiver, and it is decoded T_tx + d/c + T_proc after its stamp, or later "
                "when relayed (see \"Shared medium\")")
    doc.p(f"Per estimator that uses the link ({', '.join(users)}) and follower, over every episode and broadcast "
          f"(`tables/link.csv`): the realised loss rate (packets not received), the mean stamp-to-decode delay of "
          f"the received packets, the packets received but never fused (dropped: arrived after a newer one, or "
          f"after the run ended), and the age of information Δ(t) = t − t_s of the newest packet fused "
          f"(MATH §12.5; t = 0 counts as a packet): its time average and the mean of its peaks (the value just "
          f"before each update), per episode after t0, then the mean over episodes. Here {how}.")
    outs.table(table)
    doc.table(table)
    if iid:
        doc.p(_closed_text(table.frame, kind, period, delay_s, D, dt))
    elif shared:
        doc.p("No AoI closed form: on the shared medium the loss and the delay depend on the MAC's timing and the "
              "relay.")
    else:
        doc.p("No AoI closed form: " + ("an acoustic packet's loss and delay depend on its range (not i.i.d.)."
                                        if kind == "acoustic" else "Gilbert–Elliott loss comes in bursts (not "
                                        "i.i.d.)."))
    if shared:
        medium.write(doc, outs, run, 3)
    ts = read_saved(run, tuple(dict.fromkeys((*COLUMNS, *medium.TIMELINE_COLUMNS))) if shared else COLUMNS)
    saved = int(ts["episode"].nunique()) if not ts.empty else 0
    skipped: list[str] = []
    if kind == "acoustic":
        doc.h(3, "Acoustic link budget")
        pk = packets(ts, users)
        if shared and not pk.empty:
            doc.p("On the shared medium the points below count the leader's direct packets that the channel "
                  "decided: a packet lost to a collision or deafness is left out (it never tested the link), and "
                  "one lost by the channel counts as lost even where a relay brought the state (its timing "
                  "recomputed, `uuvgrukf.report.medium.direct_cause`).")
            cfg, why = medium.config_of(run)
            pk = medium.channel_decided(cfg, ts, pk) if cfg is not None else pk.iloc[:0]
            if cfg is None:
                skipped.append(f"the realised loss per range bin: {why}")
        skipped += _budget(doc, outs, run, pk, users, saved)
    doc.h(3, "Age of information")
    closed = None
    if iid:
        closed = {r["follower"]: (r["aoi_mean_closed_s"], r["aoi_peak_closed_s"])
                  for r in table.frame.to_dict("records")
                  if r["estimator"] == users[0] and math.isfinite(r["aoi_mean_closed_s"])}
    loss = {r["follower"]: r["loss_rate"] for r in table.frame.to_dict("records") if r["estimator"] == users[0]}
    plot = aoi_plot(ts, users, t0, dt, closed, loss if iid else {})
    if plot is None:
        skipped.append("AoI distribution: the run saved no timeseries")
    else:
        doc.img(outs.figure(plot), plot.caption)
    doc.p("The leader-estimate error against the AoI: the table of the leader-estimate RMSE by the time since the "
          "last packet in the scenario-kind section below bins every step after t0 of every episode by this AoI "
          "(the age counts from the stamp of the newest packet fused).")
    if skipped:
        doc.p("Skipped: " + "; ".join(skipped) + ".")
