"""The single-run report: how the run was made, the link (:mod:`uuvgrukf.report.link`), the paper claims, the
estimator comparison, the figures; for a run of the residual GRU design (``predictor=residual``), its gains and
training in place of the paper's R_gru."""

from __future__ import annotations

from pathlib import Path

from uuvgrukf import __version__
from uuvgrukf.analysis.metrics import QUANTITIES
from uuvgrukf.analysis.stats import LINK_FREE
from uuvgrukf.config import GRU_ESTIMATORS
from uuvgrukf.kernels import acoustic
from uuvgrukf.report import claims as C
from uuvgrukf.report import current, figure_data, kinds, link, output, replay, tables
from uuvgrukf.report.document import Doc, fmt, fmt_stats
from uuvgrukf.report.load import Job, Run, read_model_card, read_timeseries

OOD_TITLE = "Warning: this run is out of the distribution the GRU was trained on"
SURFACE_TITLE = "Warning: a vehicle broke the surface"


def out_of_distribution(doc: Doc, jobs: list[Job]) -> None:
    """The runs' warnings, each kind as a block (nothing when there is none): out of the GRU's training
    distribution, and vehicles that broke the surface."""
    for title, notes in ((OOD_TITLE, [(j, n) for j in jobs if isinstance(j, Run) for n in j.out_of_distribution]),
                         (SURFACE_TITLE, [(j, n) for j in jobs if isinstance(j, Run) for n in j.surface_breaks])):
        if notes:
            several = len({id(j) for j, _ in notes}) > 1
            doc.warning(title, [f"{j.path}: {n}" if several else n for j, n in notes])


def rgru_text(card: dict | None, summary: dict) -> str:
    """R_gru as the run used it (summary.json), else as the model card stored it; for the residual design, which
    has no R_gru, what it has instead."""
    if "residual" in (summary.get("predictor_design"), (card or {}).get("design")):
        return ("none: the residual design (predictor=residual) has a gain per horizon and component instead, "
                "see \"Residual design\"")
    used = summary.get("r_gru")
    if used:
        values, source = used, "floored with this run's kalman.r_gru_floor; as used by the run"
    elif card is not None and card.get("r_gru"):
        values, source = card["r_gru"], "floored; from the model card"
    else:
        return "not known (no GRU estimator in the run and no model card recorded)"
    units = ["m²"] * 3 + ["rad²"] * 2 + ["(m/s)²"] * 3 + ["(rad/s)²"] * 2
    parts = [f"{q} {fmt(v)} {u}" for q, v, u in zip(QUANTITIES, values, units, strict=False)]
    return "diag(" + ", ".join(parts) + f") ({source})"


PLANTS = {"fl": "feedback-linearised (MATH Eq. 6, the paper's)",
          "hydro": "hydrodynamic, REMUS-100-class (MATH §2.6 mode NL)"}


def _plant_text(run: Run) -> str:
    plant = (run.config.get("plant") or {})
    text = f"`{run.plant}`, {PLANTS.get(run.plant, 'unknown to this report')}"
    if run.plant == "hydro":
        text += f", parameter mismatch ±{plant.get('mismatch')}, |tau| ≤ {plant.get('tau_max')}"
    return text + f"; simulation backend `{run.backend or 'not recorded'}`"


def _timing_text(ch: dict, dt: float, compensate: object) -> str:
    """When a packet is fused after its stamp, and how (MATH §12.2-12.3)."""
    fuse = ("fused at its stamp (kalman.delay_compensation=true)" if compensate is not False
            else "fused as if measured at its arrival (kalman.delay_compensation=false, the naive treatment)")
    if ch.get("kind") == "acoustic":
        airtime = acoustic.airtime_s(ch.get("packet_bytes"), ch.get("header_bytes"), ch.get("bitrate_bps"),
                                     ch.get("preamble_s"))
        return (f"; each packet decoded T_tx + d/c + T_proc after its stamp (T_tx = {fmt(airtime)} s, T_proc = "
                f"{ch.get('processing_s')} s, c = {ch.get('sound_speed_mps')} m/s) and used from the first control "
                f"step at or after that, {fuse}")
    if ch.get("mac") not in (None, "leader_only"):  # the shared medium times every packet
        airtime = acoustic.airtime_s(ch.get("packet_bytes"), ch.get("header_bytes"), ch.get("bitrate_bps"),
                                     ch.get("preamble_s"))
        return (f"; on the shared medium each packet decoded T_tx + d/c + T_proc after its start (T_tx = "
                f"{fmt(airtime)} s, T_proc = {ch.get('processing_s')} s, c = {ch.get('sound_speed_mps')} m/s; a "
                f"relayed leader state later, from its relay's packet) and used from the first control step at or "
                f"after that, {fuse}")
    delay = float(ch.get("delay_s") or 0.0)
    if not delay:
        return "; packets used at their broadcast instant (channel.delay_s = 0)"
    return (f"; fixed delay channel.delay_s = {delay:g} s, used from D = {link.used_delay_s(delay, dt):g} s after "
            f"the stamp (rounded up to the control step), {fuse}")


def _mac_text(ch: dict) -> str:
    """Who transmits (channel.mac): nothing for the leader alone."""
    mac = ch.get("mac")
    if mac in (None, "leader_only"):
        return ""
    how = (f"TDMA, channel.slot_s={ch.get('slot_s')}, guard {ch.get('guard_s')} s" if mac == "tdma" else
           f"unslotted ALOHA, jitter {ch.get('jitter_s') if ch.get('jitter_s') is not None else 'the period'}")
    return (f"; shared half-duplex medium, every vehicle transmits ({how}), relay "
            f"{'on' if ch.get('relay') else 'off'}")


def _channel_text(ch: dict) -> str:
    kind = ch.get("kind")
    if kind == "none":
        return "none (every broadcast received)"
    if kind == "acoustic":
        s = (f"acoustic link budget (MATH §12.1; loss from the range at transmit time): source level "
             f"{ch.get('source_level_db')} dB re µPa @ 1 m, {ch.get('frequency_khz')} kHz, "
             f"{ch.get('bandwidth_hz')} Hz, "
             f"{ch.get('bitrate_bps')} bit/s, {ch.get('packet_bytes')} + {ch.get('header_bytes')} bytes, "
             f"{ch.get('modulation')}, spreading k = {ch.get('spreading')}, fading {ch.get('fading')}"
             + (f" (K = {ch.get('rician_k')})" if ch.get("fading") == "rician" else ""))
        if ch.get("loss_rate"):
            s += f"; Gilbert–Elliott burst layer {ch.get('loss_rate')}, mean burst {ch.get('mean_burst')} packets"
    else:
        s = f"{kind}, loss rate {ch.get('loss_rate')} per packet and follower link"
    if kind == "gilbert_elliott":
        s += f", mean burst {ch.get('mean_burst')} packets"
    s += f", broadcast every {ch.get('broadcast_period_s')} s"
    s += _mac_text(ch)
    if ch.get("noise"):
        s += f", positioning noise std {ch.get('noise')}"
    return s


def _deviations(run: Run) -> list[str]:
    """Where this run's scenario differs from the paper's §5 set-up (the claims are about that set-up)."""
    cfg, out = run.config, []
    dur = (cfg.get("scenario") or {}).get("duration_s")
    if dur is not None and abs(dur - 1500) > 1e-9:
        out.append(f"duration {dur} s (paper 1500 s)")
    ch = cfg.get("channel") or {}
    if ch.get("kind") != "bernoulli" or abs(float(ch.get("loss_rate", 0.1)) - 0.1) > 1e-12:
        out.append(f"channel {ch.get('kind')} at loss rate {ch.get('loss_rate')} (paper: Bernoulli 10 %)")
    shared = ch.get("mac") not in (None, "leader_only")
    if shared:
        out.append(f"every vehicle transmits on a shared medium, channel.mac={ch.get('mac')} (paper: the leader "
                   f"alone)")
    if float(ch.get("delay_s") or 0.0) > 0 or ch.get("kind") == "acoustic" or shared:
        out.append("packets take time to arrive (paper: used at the broadcast instant)")
    if abs(float(ch.get("broadcast_period_s", 4.0)) - 4.0) > 1e-12:
        out.append(f"broadcast period {ch.get('broadcast_period_s')} s (paper 4 s)")
    if ch.get("noise"):
        out.append("positioning noise on the broadcast (paper: none stated)")
    t0 = cfg["metrics"].get("t0_s")
    if t0 is not None and abs(t0 - 100) > 1e-9:
        out.append(f"metrics after t0 = {t0} s (default 100 s)")
    return out


def _loss_text(run: Run, comparison: dict) -> str:
    """The realised loss rate of the first estimator that uses the link (the masks are shared by all)."""
    users = [e for e in run.estimators if e not in LINK_FREE]
    if not users:
        return "– (only estimators that never use the link)"
    return f"{fmt_stats(comparison[users[0]]['realised_loss_rate'])} (mean over followers, 95 % interval over episodes)"


def _header(doc: Doc, run: Run, comparison: dict, card: dict | None, card_where: str) -> None:
    s, cfg, m = run.summary, run.config, run.config["metrics"]
    ch, kalman = s.get("channel") or cfg.get("channel") or {}, cfg.get("kalman") or {}
    gru_used = bool(set(GRU_ESTIMATORS) & set(run.estimators))
    doc.ul([
        f"results of uuvgrukf {s.get('version')} (report by {__version__}), seed {s.get('seed')}, "
        f"**{s.get('episodes')} episodes** (Monte Carlo loss realisations), {s.get('steps')} steps of "
        f"dt = {s.get('dt')} s ({(cfg.get('scenario') or {}).get('duration_s')} s)",
        f"scenario kind `{run.kind}`, leader plans `{run.leader}` (nominal: every episode flies the scenario's "
        f"plan; drawn: each episode its own)",
        f"estimators: {', '.join(run.estimators)}"
        + (" (GRU design: residual, kf plus a learned correction; not the paper's GRU-only and GRU-KF)"
           if run.predictor_design == "residual" else ""),
        f"plant: {_plant_text(run)}",
        f"overrides: {' '.join(f'`{o}`' for o in run.overrides) or 'none'}",
        f"channel: {_channel_text(ch)}{_timing_text(ch, float(s.get('dt')), kalman.get('delay_compensation'))}; "
        f"**realised loss rate** {_loss_text(run, comparison)}",
        f"KF transition: `{s.get('transition')}`; GRU features: `{s.get('features')}`",
        f"R_gru: {rgru_text(card, s)}" + (f" — `{card_where}`" if card else f" — {card_where}")
        + ("" if gru_used else " (not used: no GRU estimator in this run)"),
        f"metrics (DESIGN §9): after t0 = {m.get('t0_s')} s; settling bands position {m.get('band_position')} m "
        f"(ideal) / {m.get('band_position_loss')} m (with loss), angle {m.get('band_angle')} rad, speed "
        f"{m.get('band_speed')} m/s, rate {m.get('band_rate')} rad/s",
    ])
    dev = _deviations(run)
    if dev:
        doc.p("**This run differs from the paper's set-up:** " + "; ".join(dev) + ". The verdicts below "
              "compare anyway; read them with that in mind.")


def _claims(doc: Doc, outs: output.ReportDir, results: list[C.ClaimResult]) -> None:
    doc.p(f"Per episode the worst follower, then the mean and 95 % interval over episodes. Verdicts: a bound "
          f"(< or ≤) agrees when every episode meets it (the worst episode is shown); a value agrees when the "
          f"mean is within ±{100 * C.REL_TOL:.0f} % of the paper's; rows marked * are measurable proxies for "
          f"qualitative claims. Rows 7, 8 (set-up) and the rest of 14 and 18 are qualitative: see the figures.")
    claims = tables.claims_table(results)
    outs.table(claims)
    doc.table(claims)
    doc.p(", ".join(f"{n} {v}" for v, n in C.verdict_counts(results).items()) + ".")


def schedule_text(tr: dict) -> str:
    """The learning-rate schedule of a training config (the model card's ``train``), in words."""
    schedule = tr.get("schedule", "step")
    if schedule == "step":
        text = f"lr {tr.get('lr')} ×{tr.get('lr_gamma')} every {tr.get('lr_step')} epochs"
    elif schedule == "cosine":
        text = (f"lr {tr.get('lr')} with {tr.get('warmup_epochs')} warm-up epochs and a cosine decay to "
                f"{tr.get('lr_min')}")
    else:
        text = (f"lr {tr.get('lr')} with {tr.get('warmup_epochs')} warm-up epochs, ×{tr.get('lr_gamma')} after "
                f"{tr.get('lr_step')} epochs without a better validation loss")
    stop = (f", early stopping after {tr.get('patience')} epochs without a better validation loss"
            if tr.get("patience") else "")
    return f"{tr.get('optimizer', 'adam')}, {text}{stop}"


def residual_training_text(card: dict | None, where: str) -> str:
    """How the residual GRU was trained (its model card), in one paragraph."""
    if card is None:
        return f"Training: {where}."
    tr = card.get("train") or {}
    losses = [(fmt(a), fmt(b)) for a, b in zip(card.get("train_loss_per_epoch") or [],
                                                 card.get("val_loss_per_epoch") or [], strict=False)]
    kept = card.get("kept_epoch") or len(losses)
    last = ""
    if losses and 1 <= kept <= len(losses):
        last = (f"; {len(losses)} epochs run, the weights of epoch {kept} kept (training loss {losses[kept - 1][0]}, "
                f"validation {losses[kept - 1][1]})")
    noise = card.get("input_noise") or tr.get("input_noise")
    noise_text = (f"; histories with positioning noise std {noise} (train.input_noise)" if noise
                  else "; exact packets in the histories (no train.input_noise)")
    return (f"Training (model card `{where}`): up to {tr.get('epochs')} epochs, {schedule_text(tr)}, batch "
            f"{tr.get('batch_size')}, clip {tr.get('clip')}, random loss masks at rates {tr.get('loss_rate_range')}"
            f"{noise_text}; {card.get('n_train_windows')} training and {card.get('n_val_windows')} validation "
            f"windows ({card.get('split')}){last}; {fmt(card.get('wall_time_s'))} s.")


GAIN_TEXT = {
    "calibrated": "the residual times its calibrated gain a_j (predictor.gain=calibrated: per horizon and "
                  "component, the validation least-squares slope of the true residual on the predicted one, "
                  "clipped to [0, 1])",
    "qr": "the residual times the gain Q_j / (Q_j + R_j) (predictor.gain=qr; R_j: the GRU residual's validation "
          "error, Q_j: the kinematic prediction's own error)",
}


def _residual(doc: Doc, outs: output.ReportDir, run: Run, card: dict | None, where: str) -> None:
    """The residual design's section: what its estimators are, the gains per horizon, its training."""
    doc.h(2, "Residual design (predictor=residual)")
    gain = run.summary.get("gain_kind") or "qr"  # a run recorded before predictor.gain used Q / (Q + R)
    doc.p("The GRU predicts the residual of the kf's own kinematic prediction directly at each horizon h_j, from "
          "the flagged packet history; the estimators run the kf and add a correction that never enters the "
          f"filter: `gru` the whole predicted residual, `gru_kf` {GAIN_TEXT.get(gain, gain)}, `hybrid` the "
          "residual times a shrinkage gate. They are not the paper's GRU-only and GRU-KF, so the paper's claims "
          "on those are not measured above. Gains as this run used them (all of R_j and Q_j in "
          "`tables/residual_design.csv`), and the model card's validation position RMSE per horizon:")
    table = tables.residual_table(run.summary, card)
    outs.table(table)
    doc.table(table)
    doc.p(residual_training_text(card, where))


def report_run(run: Run, target: Path) -> Path:
    """Write the single-run report of ``run`` into ``target``; returns the path of ``report.md``."""
    card, card_where = read_model_card(run)
    comparison = run.comparison()
    plots, skipped = figure_data.run_plots(read_timeseries(run), run.config.get("channel") or {}, run.predictor_design)
    title = f"uuvgrukf report: {run.path}"
    with output.building(target, [run.path]) as outs:
        doc = Doc()
        out_of_distribution(doc, [run])
        doc.h(1, title)
        _header(doc, run, comparison, card, card_where)

        m = run.config["metrics"]
        replay.write(doc, outs, run)  # a recorded leader (scenario=replay); nothing for the other kinds
        current.write(doc, outs, run)  # a current that changes (Gauss-Markov, a depth profile); else nothing
        link.write(doc, outs, run)
        if run.predictor_design == "residual":
            _residual(doc, outs, run, card, card_where)
        doc.h(2, "Paper claims (MATH §10)")
        if run.kind == "spiral":
            _claims(doc, outs, C.claims(run, card, card_where))
        else:
            doc.p(f"Not checked: the paper's claims are about its spiral dive, and this run flies `{run.kind}`.")

        doc.h(2, "Estimator comparison")
        for i, (heading, table) in enumerate(tables.comparison_tables(comparison, run.predictor_design)):
            if table.name:
                outs.table(table)
            doc.p(f"**{heading}**" + (" (all columns in `tables/comparison.csv`)" if i == 0 else ""))
            doc.table(table)
        doc.p(f"Mean [95 % interval: percentile bootstrap, within the values' range] over "
              f"{run.summary.get('episodes')} episodes of the worst follower (max over "
              f"x, y, z; RMSE and jitter RMS as the 3-D norm of the per-axis values). The position settling band "
              f"is {m.get('band_position')} m for ideal and {m.get('band_position_loss')} m for the others; "
              f"\"never\" counts episodes still outside the band at the end; the loss rate is \"–\" for "
              f"{', '.join(LINK_FREE)}, which never uses the link. Leader estimate: the 3-D distance between the "
              f"leader position a follower used and the true one, after t0; \"before a packet\" is that error at "
              f"the step before each received broadcast. A phase without steps after t0 (a spiral never "
              f"manoeuvres) is \"never\".")
        kinds.write(doc, outs, [({}, run)], [], 2)

        doc.h(2, "Figures")
        for plot in plots:
            doc.img(outs.figure(plot), plot.caption)
        if skipped:
            doc.p("Skipped: " + "; ".join(skipped) + ".")
        doc.h(2, "Files")
        doc.ul([f"`{p}`" for p in sorted(outs.written)])
        outs.write_document(doc, title)
    return target / "report.md"
