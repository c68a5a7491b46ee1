"""The single-run report's "Shared medium" part (issue 19), for a run with ``channel.mac=aloha|tdma``: per
estimator that uses the link and follower, why the leader's own packets were lost (channel, collision, deaf), the
share of the leader states received that came by relay, the leader information lost after the relay, the age of
information, the leader-estimate RMSE and the follower max error; the MAC's timing against its rule; a timeline of
one frame per MAC (:func:`timeline_plot`, also used by :mod:`uuvgrukf.report.medium_sweep`).

Where the numbers come from:

- summary.json's ``"link"``: ``lost_by_cause`` (counts of the leader's packets to that follower over every
  episode and broadcast, by the cause :mod:`uuvgrukf.sim.medium` decided: deaf over collision over channel),
  ``relay_share`` and ``leader_info_loss`` (pooled over the run: evaluate records no per-episode value of them,
  so they have no interval);
- metrics.parquet: per follower and episode the realised loss (= the leader information lost, after the relay),
  AoI, leader-estimate RMSE and max position error, as mean [95 % interval] over episodes
  (:func:`uuvgrukf.analysis.stats.episode_stats`).

The MAC's timing: under TDMA with the slot at or above the rule T_tx + d_max/c + guard nothing collides and no
follower is deaf, so the share of the leader's packets lost to those causes must be 0. Under unslotted ALOHA with
``channel.jitter_s`` the whole period (its default) every vehicle's start is uniform on the frame's circle and
independent of the others', so a reception overlaps each of the n - 1 other vehicles' packets (the receiver's own
among them: deaf) with probability 2 tau / T, whatever the propagation delays; the leader's packet is lost to
timing with probability 1 - (1 - 2 tau / T)^(n - 1) exactly (1 - exp(-2 (n - 1) tau / T), the textbook form,
for small tau / T), beside the realised share with its Wilson 95 % interval.

The timeline (:func:`frame_timeline`): the frame's start offsets are redrawn from the run's config
(:func:`uuvgrukf.stages.packets.draw_medium`, the stream "medium"; TDMA's slots are fixed), the vehicles'
positions at the broadcast instant come from the saved time series, and the timing causes (collision, deaf) of
every link are recomputed by the loop's own rule (:meth:`uuvgrukf.sim.medium.Medium.decide` with no channel
loss). A link's own channel loss is drawn inside the run and is on disk only for the leader's packets (the time
series' ``packet_direct_cause``); the figure marks those, and the follower-to-follower channel losses are not shown.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from uuvgrukf.analysis import stats
from uuvgrukf.analysis.stats import LINK_FREE, EpisodeStats
from uuvgrukf.errors import UserError
from uuvgrukf.report import tables
from uuvgrukf.report.document import Doc, fmt
from uuvgrukf.report.figure_data import Plot
from uuvgrukf.report.load import Run, read_saved
from uuvgrukf.report.output import ReportDir

CAUSES = ("channel", "collision", "deaf")  # uuvgrukf.sim.medium.CAUSES without "ok"
TIMING = ("collision", "deaf")  # the causes the MAC's timing decides
# per follower, from metrics.parquet: (stats.COLUMNS name, Markdown header)
FOLLOWER_STATS = (("realised_loss_rate", "leader info lost"), ("aoi_mean_s", "mean AoI [s]"),
                  ("aoi_peak_s", "mean peak AoI [s]"), ("estimate_rmse_m", "leader-estimate RMSE [m]"),
                  ("max_position_error_m", "follower max error [m]"))
TIMELINE_COLUMNS = ("episode", "estimator", "vehicle", "t", "x", "y", "z", "broadcast", "packet_lost_cause",
                    "packet_direct_cause", "packet_relayed")
Z95 = 1.959963984540054


def mac_of(config: dict) -> str:
    """The run's ``channel.mac`` (``leader_only`` when its config predates the shared medium)."""
    return str((config.get("channel") or {}).get("mac") or "leader_only")


def uses_medium(config: dict) -> bool:
    return mac_of(config) != "leader_only"


def n_broadcasts(summary: dict, period_s: float) -> int:
    """Broadcasts per episode: the steps k whose time k dt is a multiple of the period (k = 0 included)."""
    from uuvgrukf.kernels.channel import broadcast_steps

    return int(broadcast_steps(int(summary["steps"]), float(summary["dt"]), period_s).sum())


def follower_stats(metrics: pd.DataFrame, estimator: str, vehicle: int) -> dict[str, EpisodeStats]:
    """The :data:`FOLLOWER_STATS` of one follower (``vehicle`` >= 1) of ``estimator``, over episodes: each
    :data:`stats.COLUMNS` column's own per-follower reduction (the max over x, y, z for the max error)."""
    rows = metrics[(metrics["vehicle"] == vehicle) & (metrics["estimator"].astype(str) == estimator)]
    out = {}
    for name, _ in FOLLOWER_STATS:
        c = stats.COLUMNS[name]
        per = stats.episode_values(rows, estimator, c.metric, c.quantities, c.over_quantities, "max")
        out[name] = stats.episode_stats(per, c.lower_is_worse, c.signed)
    return out


def cause_frame(run: Run, users: Sequence[str]) -> pd.DataFrame:
    """``tables/medium.csv``: per estimator in ``users`` and follower, the leader's packets sent to it
    (episodes x broadcasts), those lost by each cause (``lost_<cause>``, and the share ``<cause>_share``),
    ``relay_share``, ``leader_info_loss`` (summary.json) and the :data:`FOLLOWER_STATS` (``<name>_mean``, ...)."""
    s = run.summary
    period = float((s.get("channel") or run.config.get("channel") or {}).get("broadcast_period_s", 4.0))
    packets = int(s["episodes"]) * n_broadcasts(s, period)
    rows = []
    for est in users:
        for name, f in ((s.get("link") or {}).get(est) or {}).items():
            by = f.get("lost_by_cause") or {}
            row: dict[str, object] = {"estimator": est, "follower": name, "packets": packets}
            for c in CAUSES:
                n = int(by.get(c, 0))
                row |= {f"lost_{c}": n, f"{c}_share": n / packets if packets else math.nan}
            row |= {k: math.nan if f.get(k) is None else float(f[k]) for k in ("relay_share", "leader_info_loss")}
            for k, st in follower_stats(run.metrics, est, int(name[3:]) - 1).items():
                row |= tables.stats_columns(k, st)
            rows.append(row)
    frame = pd.DataFrame(rows)
    return frame.astype({c: "Int64" for c in frame.columns if c.endswith(("_n", "_n_nan"))}) if rows else frame


def cause_table(frame: pd.DataFrame, name: str | None = "medium") -> tables.Table:
    """The Markdown view of :func:`cause_frame`."""
    def share(c: str) -> tables.Cell:
        return lambda r: fmt(r[f"{c}_share"])
    return tables.Table(name, frame, [
        ("estimator", tables.text("estimator")), ("follower", tables.text("follower")),
        *((f"lost: {c}", share(c)) for c in CAUSES),
        ("relay share", lambda r: fmt(r["relay_share"])),
        *((title, tables.stats_cell(k)) for k, title in FOLLOWER_STATS)])


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (as :func:`uuvgrukf.report.link.wilson`)."""
    from uuvgrukf.report.link import wilson as w

    lo, hi = w(np.array([k]), np.array([n]), z)
    return float(lo[0]), float(hi[0])


def aloha_timing_loss(n_vehicles: int, airtime_s: float, period_s: float) -> float:
    """Unslotted ALOHA with every start uniform on the frame: 1 - (1 - 2 tau / T)^(n - 1) (module docstring)."""
    return 1.0 - (1.0 - min(1.0, 2.0 * airtime_s / period_s)) ** (n_vehicles - 1)


def config_of(run: Run):
    """The run's :class:`uuvgrukf.config.Config` (from its config.yaml), or the reason it cannot be rebuilt."""
    from uuvgrukf.config import load

    try:
        return load(run.config), None
    except UserError as exc:
        return None, f"the run's config does not load with this version ({exc})"


def mac_text(cfg, frame: pd.DataFrame) -> str:
    """What the MAC does in this run, and its timing losses against the rule (module docstring)."""
    from uuvgrukf.sim import medium
    from uuvgrukf.sim.params import formation_offsets

    ch = cfg.channel
    offsets = formation_offsets(cfg.formation)
    n = offsets.shape[0] + 1
    tau, T = ch.airtime_s, ch.broadcast_period_s
    relay = ("with relay (channel.relay=true: each follower's packet carries the newest leader packet it holds, "
             "fused at its original stamp)" if ch.relay else "without relay")
    timing = frame[[f"lost_{c}" for c in TIMING]].sum(axis=1).to_numpy(int) if not frame.empty else np.zeros(0, int)
    if ch.mac.value == "tdma":
        slot, rule = medium.tdma_slot(ch, offsets)
        text = (f"TDMA, {relay}: {n} slots of {fmt(slot)} s (channel.slot_s={ch.slot_s}) in a frame of "
                f"T = {T:g} s, leader first; the rule T_tx + d_max/c + guard = {fmt(tau)} + "
                f"{fmt(medium.max_spacing_m(offsets))}/{ch.sound_speed_mps:g} + {ch.guard_s:g} = {fmt(rule)} s "
                f"(d_max: the widest spacing of the formation's slots). By the rule no packet overlaps another "
                f"and no follower is deaf to the leader: ")
        text += ("none of the leader's packets was lost to a collision or deafness." if not timing.any() else
                 f"{int(timing.sum())} of the leader's packets were lost to a collision or deafness (a follower "
                 f"far enough from its slot to stretch d beyond d_max + guard c).")
        return text
    jitter = ch.jitter_s if ch.jitter_s is not None else T
    text = (f"Unslotted ALOHA, {relay}: the leader sends at each broadcast instant, each follower at an offset "
            f"uniform on [0, {jitter:g} s) drawn per frame (channel.jitter_s), each packet on the air for "
            f"T_tx = {fmt(tau)} s, in frames of T = {T:g} s, {n} vehicles.")
    if abs(jitter - T) > 1e-12 or frame.empty:
        return text + " (No closed form for the timing losses: the offsets do not cover the whole frame.)"
    p = aloha_timing_loss(n, tau, T)
    parts = []
    for r, k in zip(frame.to_dict("records"), timing, strict=True):
        lo, hi = wilson(int(k), int(r["packets"]))
        parts.append(f"{r['estimator']} {r['follower']} {fmt(k / r['packets'])} [{fmt(lo)}, {fmt(hi)}]")
    return text + (f" Every start is uniform on the frame, so a reception overlaps each other vehicle's packet "
                   f"(the receiver's own: deaf) with probability 2 T_tx/T: the leader's packet is lost to timing "
                   f"with probability 1 − (1 − 2 T_tx/T)^(n − 1) = {fmt(p)} (the textbook 1 − exp(−2(n − 1) T_tx/T) "
                   f"= {fmt(medium.expected_aloha_loss(n, tau, T))} for small T_tx/T). Realised share lost to "
                   f"collision or deafness [Wilson 95 % interval]: " + "; ".join(parts) + ".")


@dataclass(frozen=True)
class Frame:
    """One frame of one saved episode for :func:`draw_timeline`: times [s] after the broadcast instant."""

    title: str
    names: tuple[str, ...]  # (N,) the vehicles, leader first
    tx: np.ndarray  # (K, 4) [vehicle, start, end, 1 for frame m] every vehicle's packets of frames m - 1, m, m + 1
    rx: np.ndarray  # (N, N, 2) [sender, receiver] start and end of frame m's packet at the receiver
    rx_near: np.ndarray  # (K, 4) [sender, receiver, start, end] the neighbouring frames' packets at the receivers
    cause: np.ndarray  # (N, N) [sender, receiver] str: "", "collision", "deaf" (timing); "channel" (recorded)
    leader_state: tuple[str, ...]  # (F,) how each follower got the leader's state this frame
    t_end: float  # the x axis' end [s]


def timing_causes(cfg, offsets: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """The timing causes ``(P, N, N)`` [sender, receiver] (sim.medium codes) of every frame of one episode:
    :meth:`uuvgrukf.sim.medium.Medium.decide` on the frames' start ``offsets (P, N)`` and the vehicles'
    positions ``pos (P, N, 3)`` at each broadcast instant, with no link losing anything."""
    from uuvgrukf.sim import medium

    ch = cfg.channel
    P, N, _ = pos.shape
    med = medium.Medium(mac=ch.mac.value, airtime_s=float(ch.airtime_s), processing_s=float(ch.processing_s),
                        sound_speed_mps=float(ch.sound_speed_mps), period_s=float(ch.broadcast_period_s),
                        relay=bool(ch.relay), offsets=offsets[None], link=None, pair_draws=None,
                        pair_lost=np.zeros((1, P, N, N), dtype=bool))
    keep = np.ones((1, N - 1), dtype=bool)
    return np.stack([med.decide(m, pos[m][None], keep)["pair_cause"][0] for m in range(P)])


def offsets_of(cfg, n_episodes: int, n_vehicles: int) -> np.ndarray:
    """The start offsets ``(E, P, N)`` of the first ``n_episodes`` episodes' frames as evaluate drew them: the
    stream "medium" draws every episode's offsets in one C-order array first, so its first rows do not depend on
    how many episodes the run had."""
    from uuvgrukf.stages.packets import draw_medium

    return draw_medium(cfg, n_episodes, n_vehicles)["offsets"]


def episode_offsets(cfg, episode: int, n_vehicles: int) -> np.ndarray:
    """The start offsets ``(P, N)`` of ``episode``'s frames (:func:`offsets_of`)."""
    return offsets_of(cfg, episode + 1, n_vehicles)[episode]


def positions(ts: pd.DataFrame, n_vehicles: int) -> tuple[np.ndarray, pd.DataFrame]:
    """(positions ``(P, N, 3)`` at the broadcast instants, the followers' broadcast rows sorted by (t, vehicle))
    of one episode and estimator's time series ``ts``."""
    b = ts[ts["broadcast"].astype(bool)].sort_values(["t", "vehicle"], kind="stable")
    P = b["t"].nunique()
    if len(b) != P * n_vehicles:
        raise ValueError(f"{len(b)} broadcast rows for {P} instants and {n_vehicles} vehicles")
    pos = b[["x", "y", "z"]].to_numpy(float).reshape(P, n_vehicles, 3)
    return pos, b[b["vehicle"] > 0]


def direct_cause(cfg, ts: pd.DataFrame) -> pd.Series:
    """Why the leader's direct packet was lost ("" where it was received directly), per follower broadcast row of
    the saved time series ``ts`` (:data:`TIMELINE_COLUMNS`): its ``packet_direct_cause``, which the loop records
    also where a relay brought the state."""
    fol = ts[(ts["vehicle"] > 0) & ts["broadcast"].astype(bool)]
    cause = fol["packet_direct_cause"].astype(str)
    return cause.where(cause != "ok", "")


def channel_decided(cfg, ts: pd.DataFrame, pk: pd.DataFrame) -> pd.DataFrame:
    """The packets ``pk`` (follower broadcast rows of ``ts``) whose fate the link itself decided: those lost to
    a collision or deafness left out, ``received`` = not lost by the channel (:func:`direct_cause`)."""
    if pk.empty:
        return pk
    cause = direct_cause(cfg, ts).reindex(pk.index)
    keep = ~cause.isin(TIMING).to_numpy()
    return pk[keep].assign(received=(cause[keep] != "channel").to_numpy())


def frame_timeline(cfg, ts: pd.DataFrame, t0: float, title: str) -> tuple[Frame, dict]:
    """The timeline of one frame of the saved episode and estimator in ``ts`` (:data:`TIMELINE_COLUMNS`): the
    first frame at or after ``t0`` where a follower receives a packet lost to timing (else the first at or after
    t0). Returns it and the episode's counts: frames, frames with a timing loss at a follower, the leader's packets
    whose recorded cause disagrees with the recomputed timing (``mismatches``: 0 when the loop and this agree)."""
    from uuvgrukf.sim import medium
    from uuvgrukf.sim.params import formation_offsets

    ch = cfg.channel
    N = formation_offsets(cfg.formation).shape[0] + 1
    episode = int(ts["episode"].iloc[0])
    offsets = episode_offsets(cfg, episode, N)
    pos, fol = positions(ts, N)
    P = pos.shape[0]
    causes = timing_causes(cfg, offsets[:P], pos)
    recorded = fol["packet_lost_cause"].astype(str).to_numpy().reshape(P, N - 1)
    direct = fol["packet_direct_cause"].astype(str).to_numpy().reshape(P, N - 1)  # also where a relay came
    relayed = fol["packet_relayed"].astype(bool).to_numpy().reshape(P, N - 1)
    names = np.array(medium.CAUSES)
    timed = np.where(np.isin(causes[:, 0, 1:], (medium.COLLISION, medium.DEAF)), names[causes[:, 0, 1:]], "")
    mismatches = int(((timed != "") & (direct != timed)).sum() + ((timed == "") & np.isin(direct, TIMING)).sum())
    at_follower = np.isin(causes[:, :, 1:], (medium.COLLISION, medium.DEAF)).any((1, 2))
    times = np.sort(fol["t"].unique())
    after = np.flatnonzero(times >= t0 - 1e-9)
    after = after if after.size else np.arange(P)
    hit = after[at_follower[after]]
    m = int(hit[0] if hit.size else after[0])
    tau, T, c = ch.airtime_s, ch.broadcast_period_s, ch.sound_speed_mps
    d = np.linalg.norm(pos[m][:, None] - pos[m][None], axis=-1)  # (N, N)
    start = offsets[m]
    rx = np.stack([start[:, None] + d / c, start[:, None] + d / c + tau], -1)  # (N, N, 2) [sender, receiver]
    tx = [(j, start[j], start[j] + tau, 1) for j in range(N)]
    near = []
    for dm in (-1, 1):  # the loop's rule counts them too, at this frame's ranges
        if 0 <= m + dm < offsets.shape[0]:
            s = offsets[m + dm] + dm * T
            tx += [(j, s[j], s[j] + tau, 0) for j in range(N)]
            near += [(j, i, s[j] + d[j, i] / c, s[j] + d[j, i] / c + tau) for j in range(N) for i in range(N) if i != j]
    cause = np.where(np.isin(causes[m], (medium.COLLISION, medium.DEAF)), names[causes[m]], "").astype(object)
    cause[0, 1:] = np.where(direct[m] == "channel", "channel", cause[0, 1:])
    np.fill_diagonal(cause, "")
    state = tuple("relayed" if relayed[m, f] else ("lost: " + recorded[m, f] if recorded[m, f] else "direct")
                  for f in range(N - 1))
    off_diag = ~np.eye(N, dtype=bool)
    t_end = max(T, float(rx[..., 1][off_diag].max()) + 0.05 * T)
    frame = Frame(f"{title}, episode {episode}, frame {m} (t = {fmt(float(times[m]))} s)",
                  tuple(["leader", *(f"UUV{i + 1}" for i in range(1, N))]), np.array(tx, float), rx,
                  np.array(near, float).reshape(-1, 4), cause, state, t_end)
    counts = {"frames": P, "frames_after_t0": int(after.size), "timing_frames": int(at_follower[after].sum()),
              "mismatches": mismatches, "frame": m, "episode": episode}
    return frame, counts


CAUSE_STYLE = {"collision": ("tab:red", "xx"), "deaf": ("tab:purple", "//"), "channel": ("0.45", "..")}


def draw_timeline(path, frames: Sequence[Frame], title: str):
    """One panel per :class:`Frame`: a row per vehicle (receiver), its own packets on the air as dark bars, the
    packets it hears from each sender as thin coloured bars (one lane per sender) at their arrival, hatched and
    labelled where lost (collision, deaf: the timing rule; channel: the recorded loss of a leader packet)."""
    from matplotlib.patches import Patch

    from uuvgrukf.report.figures import _figure, _save

    N = max(len(f.names) for f in frames)
    height = 1.0 + (0.75 * N + 0.6) * len(frames)
    # 0.8 inch above the axes for the title and the two-row legend, so the first frame's title clears them
    fig = _figure(11, height, left=0.17, right=0.98, bottom=0.45 / height, top=1.0 - 0.8 / height, hspace=0.55)
    axes = fig.subplots(len(frames), 1, squeeze=False)[:, 0]
    colors = [f"C{j % 10}" for j in range(N)]
    for ax, f in zip(axes, frames, strict=True):
        n = len(f.names)
        lane = 0.7 / max(n - 1, 1)
        for j, s, e, now in f.tx:
            ax.broken_barh([(s, e - s)], (n - 1 - int(j) - 0.4, 0.8), facecolors="0.2", alpha=0.85 if now else 0.3)
        for j, i, s, e in f.rx_near:
            k = int(j) - (int(j) > int(i))  # the sender's lane in the receiver's row
            ax.broken_barh([(s, e - s)], (n - 1 - int(i) - 0.35 + k * lane, lane * 0.85), facecolors=colors[int(j)],
                           alpha=0.3)
        for i in range(n):
            y0 = n - 1 - i - 0.35
            lanes = [j for j in range(n) if j != i]
            for k, j in enumerate(lanes):
                s, e = f.rx[j, i]
                cause = f.cause[j, i]
                color, hatch = CAUSE_STYLE.get(cause, (colors[j], None))
                ax.broken_barh([(s, e - s)], (y0 + k * lane, lane * 0.85), facecolors=colors[j],
                               edgecolors=color if cause else colors[j], hatch=hatch, linewidth=1.0)
                if cause:
                    ax.text(e + 0.01 * f.t_end, y0 + (k + 0.4) * lane, cause, fontsize=6, va="center", color=color)
        labels = [f.names[0] + " (uses nothing it hears)"] + [
            f"{name}\nleader state: {st}" for name, st in zip(f.names[1:], f.leader_state, strict=True)]
        ax.set_yticks(range(n - 1, -1, -1), labels, fontsize=7)
        ax.set_xlim(0, f.t_end)
        ax.set_ylim(-0.6, n - 0.4)
        ax.grid(alpha=0.3, axis="x")
        ax.set_title(f.title, fontsize=9)
        ax.set_xlabel("time after the frame's broadcast instant [s]", fontsize=8)
        ax.tick_params(labelsize=7)
    handles = [Patch(facecolor="0.2", label="own packet on the air (deaf meanwhile)")]
    handles += [Patch(facecolor=colors[j], label=f"heard from {name}") for j, name in enumerate(frames[0].names)]
    handles += [Patch(facecolor="white", edgecolor=c, hatch=h, label=f"lost: {k}") for k, (c, h) in CAUSE_STYLE.items()]
    fig.legend(handles=handles, loc="upper right", ncols=4, fontsize=7)
    fig.suptitle(title, fontsize=10, x=0.01, ha="left")
    return _save(fig, path)


def timeline_plot(frames: Sequence[Frame], counts: Sequence[dict], name: str = "medium_timeline") -> Plot:
    """The timeline figure of ``frames`` (one per MAC) with its caption (:func:`frame_timeline`'s ``counts``)."""
    per = []
    for f, k in zip(frames, counts, strict=True):
        per.append(f"{f.title.split(',')[0]}: {k['timing_frames']} of the episode's {k['frames_after_t0']} frames "
                   f"after t0 had a packet lost to timing at a follower"
                   + ("" if not k["mismatches"] else
                      f"; {k['mismatches']} of the leader's packets have a recorded cause that the recomputation "
                      f"does not give (it should be none: report this)"))
    caption = ("One frame per MAC, times after the frame's broadcast instant: per vehicle its own packets on the air "
               "(dark; it is deaf meanwhile) and, one lane per sender, the packets it hears at their arrival (start "
               "+ range/c at the broadcast instant; the colour is the sender's); lighter, the neighbouring frames' "
               "packets, which the rule counts too. Hatched: lost, by collision (overlapped at that receiver by "
               "another packet) or deafness (the receiver's own packet on the air), recomputed from the run's "
               "offsets (stream \"medium\") and saved positions by the loop's own rule, or, for the leader's "
               "packets, by the channel as the run recorded; the followers' links' own channel losses are not on "
               "disk and not shown. The frame is the first after t0 with a timing loss at a follower, if any. "
               + "; ".join(per) + ".")
    return Plot(name, draw_timeline, {"frames": list(frames), "title": "The shared medium: one frame per MAC"},
                caption)


def run_timeline(run: Run, users: Sequence[str], title: str) -> tuple[Frame, dict] | str:
    """:func:`frame_timeline` of the first saved episode of ``run`` for the first of ``users`` that saved it, or
    why there is none."""
    cfg, why = config_of(run)
    if cfg is None:
        return "the timeline: " + why
    ts = read_saved(run, TIMELINE_COLUMNS)
    if ts.empty:
        return "the timeline: the run saved no timeseries"
    first = ts[ts["episode"] == ts["episode"].min()]
    est = next((e for e in users if (first["estimator"] == e).any()), None)
    if est is None:
        return "the timeline: no estimator that uses the link was saved"
    t0 = float(run.config["metrics"].get("t0_s", 0.0))
    try:
        return frame_timeline(cfg, first[first["estimator"] == est], t0, f"{title} ({est})")
    except (UserError, ValueError) as exc:
        return f"the timeline: {exc}"


def write(doc: Doc, outs: ReportDir, run: Run, level: int = 3) -> None:
    """The "Shared medium" subsection of the single-run report's Link section (heading ``level``)."""
    users = [e for e in run.estimators if e not in LINK_FREE]
    mac = mac_of(run.config)
    doc.h(level, f"Shared medium (channel.mac={mac})")
    frame = cause_frame(run, users)
    cfg, why = config_of(run)
    if cfg is not None:
        doc.p(mac_text(cfg, frame))
    doc.p("Every vehicle transmits once per frame (MATH §12.4, `uuvgrukf/sim/medium.py`): a packet is lost at a "
          "receiver that is transmitting itself (deaf), when another packet overlaps it there (collision, both "
          "lost), or by the link itself (channel), in that order where several apply. Per estimator and follower "
          "(`tables/medium.csv`): the share of the leader's broadcasts whose direct packet was lost by each cause "
          "and the share of the leader states received that came by relay (pooled over every episode and "
          "broadcast: evaluate records no per-episode value of them); then mean [95 % interval] over episodes of "
          "the leader information lost (the leader's broadcasts that reached the follower neither directly nor "
          "by relay), the age of information, the leader-estimate RMSE and the follower's max position error "
          "after t0.")
    if frame.empty:
        doc.p("No estimator of this run uses the link.")
        return
    table = cause_table(frame)
    outs.table(table)
    doc.table(table)
    got = run_timeline(run, users, mac)
    if isinstance(got, str):
        doc.p(f"Skipped: {got}{'' if cfg is not None else '; ' + str(why)}.")
        return
    plot = timeline_plot([got[0]], [got[1]])
    doc.img(outs.figure(plot), plot.caption)
