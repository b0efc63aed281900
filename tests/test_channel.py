"""The teleoperation channel: seeded delay, jitter, Gilbert–Elliott loss, a replayed trace and
the deadband codec; the receiver never overstates the peer's energy.

Issue 23's property: over random channels, each side's received cumulative energy is monotone
and never above what the sender had sent by then, whatever the delay, reordering, loss bursts
and codec do.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.world import channel as C
from haptic_gym.world.channel import Channel, ChannelConfig, ChannelError, load_trace


def _run(cfg: ChannelConfig, seed: int, duration: float, loop_rate: float = 5000.0, signal=None):
    """Send every slot's sample (a random walk, or ``signal(i)``) with a non-decreasing energy,
    receive at the loop rate; returns per-tick records."""
    rng = np.random.default_rng(seed)
    ch = Channel(cfg, duration, np.random.default_rng(seed + 1))
    per = round(loop_rate / cfg.rate)
    energy = 0.0
    sent_e = []  # the energy carried by each slot
    sent_x = []
    x = np.zeros(3)
    rows = []
    for k in range(int(duration * loop_rate)):
        t = k / loop_rate
        if k % per == 0:
            seq = k // per
            energy += float(rng.exponential(1e-3)) * (rng.random() < 0.7)
            x = signal(seq) if signal is not None else x + rng.normal(0.0, 0.05, 3)
            ch.send(seq, x, energy)
            sent_e.append(energy)
            sent_x.append(np.array(x, dtype=float))
        ch.receive(t)
        rows.append((t, ch.energy, ch.seq, ch.payload, energy))
    return ch, rows, sent_e, sent_x


channels = st.builds(
    ChannelConfig,
    delay_s=st.floats(0.0, 0.05),
    jitter_s=st.floats(0.0, 0.01),
    reorder=st.booleans(),
    loss=st.floats(0.0, 0.5),
    burst=st.floats(1.0, 20.0),
    codec=st.sampled_from(C.CODECS),
    k=st.floats(0.01, 0.5),
)


@settings(max_examples=40, deadline=None)
@given(cfg=channels, seed=st.integers(0, 2**16))
def test_the_received_energy_is_monotone_and_never_overstates_the_sender(cfg, seed) -> None:
    _ch, rows, sent_e, sent_x = _run(cfg, seed, 0.2)
    last_e, last_seq = 0.0, -1
    for _t, e, seq, payload, sender_e in rows:
        assert e >= last_e  # monotone
        assert e <= sender_e  # never more than the sender has put in by now
        assert seq >= last_seq  # an older packet never replaces a newer one
        if seq >= 0:
            np.testing.assert_array_equal(payload, sent_x[seq])  # the packet sent in that slot
            assert e >= sent_e[seq]  # the applied packet's energy is among those seen
        last_e, last_seq = e, seq


def test_a_constant_delay_delivers_each_slot_after_exactly_that_delay() -> None:
    cfg = ChannelConfig(delay_s=0.025)
    _ch, rows, sent_e, _x = _run(cfg, 0, 0.2)
    for t, e, seq, _p, _s in rows:
        want = math.floor(round((t - 0.025) * 1000.0, 9))
        if want < 0:
            assert seq == -1 and e == 0.0
        else:
            assert seq == want
            assert e == sent_e[want]


def test_in_order_delivery_keeps_order_and_reordering_overtakes() -> None:
    rng = np.random.default_rng(3)
    fifo = C.make_schedule(ChannelConfig(delay_s=0.01, jitter_s=0.005), 2.0, rng)
    assert np.all(np.diff(fifo.arrival_t) >= 0.0)
    wild = C.make_schedule(ChannelConfig(delay_s=0.01, jitter_s=0.005, reorder=True), 2.0, rng)
    overtaken = np.mean(np.diff(wild.arrival_t) < 0.0)
    assert 0.2 < overtaken < 0.6  # 5 ms of jitter on 1 ms slots: packets overtake often
    assert np.all(wild.arrival_t >= wild.send_t + 0.01)
    # the jitter's mean is the one asked for
    assert np.mean(wild.arrival_t - wild.send_t - 0.01) == pytest.approx(0.005, rel=0.05)


def test_gilbert_elliott_loss_has_the_asked_share_and_burst_length() -> None:
    cfg = ChannelConfig(loss=0.1, burst=8.0)
    s = C.make_schedule(cfg, 400.0, np.random.default_rng(5))  # 400k packets
    lost = ~np.isfinite(s.arrival_t)
    assert lost.mean() == pytest.approx(0.1, abs=0.01)
    starts = np.flatnonzero(np.diff(lost.astype(int)) == 1)
    assert lost.sum() / len(starts) == pytest.approx(8.0, rel=0.08)  # mean burst length
    clean = C.make_schedule(ChannelConfig(), 1.0, np.random.default_rng(0))
    assert np.isfinite(clean.arrival_t).all()


def test_the_same_seed_gives_the_same_channel() -> None:
    cfg = ChannelConfig(delay_s=0.02, jitter_s=0.004, reorder=True, loss=0.05, burst=3.0)
    a = C.make_schedule(cfg, 1.0, np.random.default_rng(11))
    b = C.make_schedule(cfg, 1.0, np.random.default_rng(11))
    c = C.make_schedule(cfg, 1.0, np.random.default_rng(12))
    np.testing.assert_array_equal(a.arrival_t, b.arrival_t)
    np.testing.assert_array_equal(a.order, b.order)
    assert not np.array_equal(a.arrival_t, c.arrival_t)


def test_the_deadband_cuts_a_smooth_signal_and_a_chopping_one_defeats_it() -> None:
    """A slow sine is sent on a small share of the slots; a force that flips sign every sample
    (a PC chattering at the sample rate) makes the codec send every one."""
    cfg = ChannelConfig(codec="deadband", k=0.1)
    smooth, _r, _e, _x = _run(cfg, 0, 1.0, signal=lambda i: (3.0 + math.sin(i * 2e-3 * math.pi),
                                                            0.0, 0.0))  # fmt: skip
    assert smooth.sent / smooth.schedule.slots < 0.05
    chop, _r, _e, _x = _run(cfg, 0, 1.0, signal=lambda i: (3.0 * (-1) ** i, 0.0, 0.0))
    assert chop.sent == chop.schedule.slots - 1  # the last slot is past the episode
    plain, _r, _e, _x = _run(ChannelConfig(), 0, 1.0, signal=lambda i: (3.0, 0.0, 0.0))
    assert plain.sent == plain.schedule.slots - 1


def test_a_replayed_trace_gives_its_delays(tmp_path) -> None:
    f = tmp_path / "delays.csv"
    f.write_text("delay_s\n0.010\n0.030\n# a comment\n0.020\n")
    trace = load_trace(f)
    assert trace == (0.010, 0.030, 0.020)
    s = C.make_schedule(ChannelConfig(trace=trace, reorder=True), 0.006, np.random.default_rng(0))
    np.testing.assert_allclose(s.arrival_t - s.send_t, [0.01, 0.03, 0.02, 0.01, 0.03, 0.02, 0.01])
    f.write_text("0.01\nabc\n")
    with pytest.raises(ChannelError, match=r"delays.csv:2: expected a delay in seconds, got 'abc'"):
        load_trace(f)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"delay_s": 0.5}, r"delay_s must be a one-way delay in \[0, 0.35\] s, got 0.5"),
        ({"delay_s": -0.001}, "delay_s must be"),
        ({"jitter_s": math.nan}, "jitter_s must be a finite number"),
        ({"loss": 1.0}, r"loss must be a loss share in \[0, 1\)"),
        ({"burst": 0.5}, "burst must be a mean burst length >= 1"),
        ({"codec": "zip"}, r"codec must be one of \('none', 'deadband'\), got 'zip'"),
        ({"k": 0.0}, "k must be a Weber fraction > 0"),
        ({"rate": True}, "rate must be a finite number"),
        ({"trace": (0.01, -1.0)}, r"trace\[1\] must be a one-way delay"),
    ],
)
def test_bad_settings_are_refused_by_name(kw, match) -> None:
    with pytest.raises(ChannelError, match=match):
        ChannelConfig(**kw)


def test_a_loss_and_burst_that_make_no_chain_are_refused() -> None:
    with pytest.raises(ChannelError, match="not a Gilbert chain"):
        C.make_schedule(ChannelConfig(loss=0.9, burst=1.0), 0.1, np.random.default_rng(0))


@pytest.mark.skipif(C.numba is None, reason="numba is not installed")
def test_compiled_and_interpreted_channels_agree() -> None:
    cfg = ChannelConfig(delay_s=0.01, jitter_s=0.003, reorder=True, loss=0.1, burst=4.0,
                        codec="deadband", k=0.05)  # fmt: skip
    out = []
    for snd, rcv in ((C.send, C.receive), (C.send.py_func, C.receive.py_func)):
        sch = C.make_schedule(cfg, 0.5, np.random.default_rng(2))
        pk = np.zeros((sch.slots, C.PACKET_SIZE))
        state = C.new_state()
        rng = np.random.default_rng(4)
        e, x, rows = 0.0, np.zeros(3), []
        for k in range(2500):
            if k % 5 == 0:
                e += float(rng.exponential(1e-3))
                x = x + rng.normal(0.0, 0.1, 3)
                snd(state, pk, k // 5, x[0], x[1], x[2], e, 0.05)
            rcv(state, pk, sch.send_t, sch.arrival_t, sch.order, k / 5000.0)
            rows.append(state.copy())
        out.append(np.array(rows))
    np.testing.assert_array_equal(out[0], out[1])
