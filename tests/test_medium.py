"""The shared medium (uuvgrukf.sim.medium, issue 19): TDMA by the slot rule never collides, a geometry that breaks
it does; unslotted ALOHA loses the closed form's share; a follower that transmits is deaf; relay recovers the
leader's state at the rate of independent links; both backends decide alike."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import short_config

from uuvgrukf.config import (
    ChannelConfig,
    ChannelKind,
    EvaluateConfig,
    FormationConfig,
    MacKind,
    SimBackend,
    validate,
)
from uuvgrukf.errors import UserError
from uuvgrukf.sim import medium
from uuvgrukf.stages import evaluate, packets

FAST = dict(bitrate_bps=4800.0, preamble_s=0.0, header_bytes=0)  # 32 B on the air for 53.3 ms (an S2C-class modem)


def run(channel, duration=300.0, episodes=4, names=("hold",), backend=SimBackend.numba, **groups):
    cfg = short_config(duration, channel=channel, evaluate=replace(EvaluateConfig(), episodes=episodes,
                                                                    estimators=list(names), progress=False), **groups)
    cfg = replace(cfg, sim=replace(cfg.sim, backend=backend))
    validate(cfg)
    return cfg, evaluate.simulate(cfg, show_progress=False)[0]


def receptions(rec) -> np.ndarray:
    """The causes of every packet a follower was sent (receivers 1..N-1, senders != receiver) ``(n,)``."""
    pc = rec.medium["pair_cause"]  # (B, P, N, N) [sender, receiver]
    N = pc.shape[-1]
    keep = ~np.eye(N, dtype=bool)
    keep[:, 0] = False  # the leader uses nothing it hears
    return pc[:, :, keep]


def test_tdma_with_slots_by_the_rule_never_collides_and_a_follower_beyond_the_rule_does():
    cfg, rec = run(ChannelConfig(loss_rate=0.2, mac=MacKind.tdma), duration=1500.0, episodes=4)
    c = receptions(rec)
    assert c.size >= 5000
    assert not np.isin(c, [medium.COLLISION, medium.DEAF]).any()
    assert 0.15 < (c == medium.CHANNEL).mean() < 0.25  # only the links' own 20 %
    # UUV2 starts 1.5 km astern: its packets reach UUV3 a second late, into UUV3's own slot (deaf) or the next
    init = [list(cfg.scenario.followers_init[0]), list(cfg.scenario.followers_init[1])]
    init[0][0] = -1500.0
    _, far = run(ChannelConfig(loss_rate=0.2, mac=MacKind.tdma), duration=60.0,
                 scenario=replace(cfg.scenario, followers_init=init))
    pc = far.medium["pair_cause"]
    assert np.isin(pc[:, :3, 1, 2], [medium.COLLISION, medium.DEAF]).all()  # UUV2 -> UUV3 while it is far


def test_unslotted_aloha_loses_the_closed_forms_share():
    """Four followers with uniform random offsets, packets of tau = 53 ms every T = 4 s, no loss in the links: a
    packet is lost (collision, or deaf: the receiver's own packet) when any of the n - 1 other senders' overlaps
    it, 1 - (1 - 2 tau/T)^(n - 1) exactly, 1 - exp(-2 (n - 1) tau/T) for small tau/T (unslotted ALOHA); both
    within the 99 % interval of the many packets counted."""
    offsets = [[-10.0, 5.0, 0.0], [-10.0, -5.0, 0.0], [-20.0, 10.0, 0.0], [-20.0, -10.0, 0.0]]
    base = short_config(1500.0)
    init = [list(base.scenario.followers_init[0]), list(base.scenario.followers_init[1])] * 2
    for i, o in enumerate(offsets):  # each at its slot (the paper's start is written for the 10-m triangle)
        init[i] = [o[0], o[1], 10.0, *init[i][3:]]
    ch = ChannelConfig(loss_rate=0.0, mac=MacKind.aloha, **FAST)
    _, rec = run(ch, duration=1500.0, episodes=6, formation=FormationConfig(offsets=offsets),
                 scenario=replace(base.scenario, followers_init=init, duration_s=1500.0))
    c = receptions(rec)  # (B, P, 16)
    n, tau, T = 5, ch.airtime_s, ch.broadcast_period_s
    per_frame = np.isin(c, [medium.COLLISION, medium.DEAF]).mean(-1).ravel()
    lost = per_frame.mean()
    exact = 1 - (1 - 2 * tau / T) ** (n - 1)
    # the frame is the sampling unit: its 16 receptions share the same four offsets, so they are not independent
    sd = per_frame.std() / np.sqrt(per_frame.size)
    assert c.size > 30_000 and abs(lost - exact) < 2.576 * sd, (lost, exact, sd)
    assert abs(lost - medium.expected_aloha_loss(n, tau, T)) < 2.576 * sd + abs(exact - medium.expected_aloha_loss(
        n, tau, T)), lost


def test_a_follower_transmitting_when_the_leaders_packet_arrives_never_decodes_it():
    cfg, rec = run(ChannelConfig(loss_rate=0.0, mac=MacKind.aloha), episodes=3)
    drawn = packets.draw_medium(cfg, 3, 3)
    off = drawn["offsets"]  # (E, P, N): the leader at 0, each follower's own start
    tau = cfg.channel.airtime_s
    d = rec.link["range_m"][:3]  # the leader's range at each follower, at transmit time (E, P, F)
    arrive = d / cfg.channel.sound_speed_mps
    T = cfg.channel.broadcast_period_s
    own = off[:, :, 1:]  # this frame's own packet, and the previous and next frames' on the same clock
    prev = np.concatenate([np.full_like(own[:, :1], -np.inf), own[:, :-1] - T], 1)
    nxt = np.concatenate([own[:, 1:] + T, np.full_like(own[:, :1], np.inf)], 1)
    overlap = (np.abs(arrive - own) < tau) | (np.abs(arrive - prev) < tau) | (np.abs(arrive - nxt) < tau)
    assert overlap.sum() > 50  # the case happens often
    got = rec.packets["received"][:3]
    assert not got[overlap].any()
    assert (rec.packets["cause"][:3][overlap] == medium.DEAF).all()


def test_relay_recovers_the_leaders_state_at_the_rate_of_independent_links():
    """Two followers, i.i.d. loss p = 0.3 on every link, TDMA: UUV3's slot starts after it has decoded the
    leader's packet, so it relays it to UUV2, whose leader_info_loss is p (1 - (1 - p)^2) = 0.153 (the direct
    packet and the relay's path both lost); UUV2's own slot starts 30 ms before its decode ends (T_proc 50 ms >
    guard 20 ms), so UUV3 gets nothing relayed and keeps p. UUV2's mean AoI drops; UUV3's is unchanged."""
    p = 0.3
    ch = ChannelConfig(loss_rate=p, mac=MacKind.tdma, relay=True)
    _, rec = run(ch, duration=1500.0, episodes=8)
    _, plain = run(replace(ch, relay=False), duration=1500.0, episodes=8)
    info_loss = 1 - rec.packets["received"].mean((0, 1))  # per follower
    n = rec.packets["received"][..., 0].size
    want = p * (1 - (1 - p) ** 2)
    assert abs(info_loss[0] - want) < 2.576 * np.sqrt(want * (1 - want) / n), (info_loss, want)
    assert abs(info_loss[1] - p) < 2.576 * np.sqrt(p * (1 - p) / n), info_loss
    assert rec.packets["relayed"][..., 0].mean() > 0.1 and not rec.packets["relayed"][..., 1].any()
    aoi, aoi0 = rec.metrics["aoi_mean_s"], plain.metrics["aoi_mean_s"]
    # MATH §12.5 at the information loss: T ((1 + p)/(2 (1 - p)) - (1 + q)/(2 (1 - q))) = 0.99 s less, minus the
    # relayed packets' longer delay (about a slot on a sixth of them)
    drop = aoi0[:, 0].mean() - aoi[:, 0].mean()
    assert 0.6 < drop < 1.0, drop
    np.testing.assert_array_equal(aoi[:, 1], aoi0[:, 1])


@pytest.mark.parametrize("channel", [
    ChannelConfig(loss_rate=0.3, mac=MacKind.tdma, relay=True),
    ChannelConfig(kind=ChannelKind.acoustic, loss_rate=0.1, mac=MacKind.aloha, relay=True, source_level_db=100.0),
], ids=["tdma-relay", "aloha-acoustic"])
def test_both_backends_decide_alike(channel):
    names = ("hold", "kf", "imm")
    _, fast = run(channel, duration=120.0, episodes=2, names=names)
    _, ref = run(channel, duration=120.0, episodes=2, names=names, backend=SimBackend.numpy)
    for k in ("received", "cause", "relayed", "arrival"):
        np.testing.assert_array_equal(fast.packets[k], ref.packets[k], err_msg=k)
    np.testing.assert_array_equal(fast.medium["pair_cause"], ref.medium["pair_cause"])
    np.testing.assert_allclose(fast.hat, ref.hat, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(fast.eta, ref.eta, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize(("channel", "keys"), [
    (ChannelConfig(mac=MacKind.tdma, slot_s=0.1), ("channel.slot_s", "channel.guard_s", "formation.distance")),
    (ChannelConfig(mac=MacKind.tdma, slot_s=1.5), ("channel.slot_s", "channel.broadcast_period_s")),
    (ChannelConfig(relay=True), ("channel.relay", "channel.mac")),
    (ChannelConfig(mac=MacKind.aloha, delay_s=0.5), ("channel.delay_s", "channel.mac")),
    (ChannelConfig(mac=MacKind.aloha, jitter_s=5.0), ("channel.jitter_s",)),
], ids=["slot-below-the-rule", "slots-beyond-the-frame", "relay-alone", "delay", "jitter"])
def test_bad_medium_settings_are_refused_naming_the_keys(channel, keys):
    with pytest.raises(UserError) as err:
        run(channel, duration=20.0, episodes=1)
    assert all(k in str(err.value) for k in keys), str(err.value)


def test_each_follower_knows_the_others_from_their_packets():
    """Item 4: the newest packet a follower holds from every other vehicle, its age, and the separation it
    believes from it. Under TDMA with no loss every packet arrives each frame (age 0 at the frame's instant),
    and the believed separation is the true one; with loss the ages are whole frames and the belief lags."""
    _, rec = run(ChannelConfig(loss_rate=0.0, mac=MacKind.tdma), duration=60.0, episodes=2)
    m = rec.medium
    np.testing.assert_array_equal(np.nan_to_num(m["heard_age_s"]), 0.0)
    np.testing.assert_allclose(m["believed_sep_m"], m["true_sep_m"], rtol=1e-12)
    _, lossy = run(ChannelConfig(loss_rate=0.5, mac=MacKind.tdma), duration=300.0, episodes=2)
    age = lossy.medium["heard_age_s"][:, 5:]
    ages = np.unique(np.round(age[np.isfinite(age)], 9))
    assert set(ages) <= set(4.0 * np.arange(60)) and ages.max() >= 8.0  # whole frames, some of two or more
    assert np.nanmax(np.abs(lossy.medium["believed_sep_m"] - lossy.medium["true_sep_m"])) > 1.0


def test_summary_json_reports_the_medium_per_follower(tmp_path):
    import json

    ch = ChannelConfig(loss_rate=0.3, mac=MacKind.tdma, relay=True)
    cfg = short_config(200.0, channel=ch, evaluate=replace(EvaluateConfig(), episodes=2, estimators=["kf"],
                                                             progress=False))
    validate(cfg)
    evaluate.run_evaluate(cfg, tmp_path / "run")
    link = json.loads((tmp_path / "run" / "summary.json").read_text())["link"]["kf"]
    rec = evaluate.simulate(cfg, show_progress=False)[0]
    for f, name in enumerate(("UUV2", "UUV3")):
        got = link[name]
        cause = rec.packets["cause"][..., f]
        assert got["lost_by_cause"] == {"channel": int((cause == medium.CHANNEL).sum()),
                                        "collision": int((cause == medium.COLLISION).sum()),
                                        "deaf": int((cause == medium.DEAF).sum())}
        rx = rec.packets["received"][..., f]
        assert got["leader_info_loss"] == pytest.approx(1 - rx.mean(), abs=1e-12)
        assert got["relay_share"] == pytest.approx(rec.packets["relayed"][..., f][rx].mean(), abs=1e-12)
        age = rec.medium["heard_age_s"][..., 0, f + 1]
        assert got["neighbour_age_mean_s"]["leader"] == pytest.approx(np.nanmean(age), rel=1e-12)
        assert set(got["neighbour_age_mean_s"]) == {"leader", "UUV3" if f == 0 else "UUV2"}
    assert link["UUV2"]["relay_share"] > 0 and link["UUV3"]["relay_share"] == 0
