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


def channel_configs(max_delay: float = 0.05, max_jitter: float = 0.01, max_loss: float = 0.5):
    """Random one-direction channels: every model and the codec, within the given ranges."""
    return st.builds(
        ChannelConfig,
        delay_s=st.floats(0.0, max_delay),
        jitter_s=st.floats(0.0, max_jitter),
        reorder=st.booleans(),
        loss=st.floats(0.0, max_loss),
        burst=st.one_of(st.none(), st.floats(1.0, 20.0)),
        codec=st.sampled_from(C.CODECS),
        k=st.floats(0.01, 0.5),
    )


channels = channel_configs()


def _reference(ch: Channel, sent_e, t: float):
    """What the receiver must hold at ``t``, from the schedule's raw times alone: the packets
    sent (the codec let them through) and not lost, queued in order when the schedule is FIFO;
    the newest arrived by ``t`` and the largest energy among the arrived."""
    sch = ch.schedule
    sent = ch.packets[:, C.K_SENT] != 0.0
    arrival = np.full(sch.slots, math.inf)
    last = -math.inf
    for i in np.flatnonzero(sent & np.isfinite(sch.raw_t)):
        a = max(sch.raw_t[i], last) if sch.fifo else sch.raw_t[i]
        arrival[i] = a
        last = a
    here = np.flatnonzero(arrival <= t + C.TIME_EPS)
    if here.size == 0:
        return -1, 0.0
    return int(here.max()), max(sent_e[i] for i in here)


@settings(max_examples=40, deadline=None)
@given(cfg=channels, seed=st.integers(0, 2**16))
def test_the_receiver_holds_the_newest_arrived_packet_and_the_largest_energy(cfg, seed) -> None:
    ch, rows, sent_e, sent_x = _run(cfg, seed, 0.2)
    last_e, last_seq = 0.0, -1
    for t, e, seq, payload, sender_e in rows:
        want_seq, want_e = _reference(ch, sent_e, t)
        assert (seq, e) == (want_seq, want_e), t
        assert e >= last_e and seq >= last_seq  # monotone
        assert e <= sender_e  # never more than the sender has put in by now
        if seq >= 0:
            np.testing.assert_array_equal(payload, sent_x[seq])  # the packet sent in that slot
        last_e, last_seq = e, seq


@settings(max_examples=20, deadline=None)
@given(k=st.floats(0.01, 0.5), seed=st.integers(0, 2**16))
def test_at_zero_delay_the_deadband_keeps_the_receiver_within_k_of_the_sample(k, seed) -> None:
    """The codec compares each sample with the last one *sent*: a receiver without delay or
    loss then holds a value within ``k`` of every sample (a codec that remembered every
    sample, sent or not, would let a slow drift run away)."""
    rng = np.random.default_rng(seed)
    ch = Channel(ChannelConfig(codec="deadband", k=k), 1.0, np.random.default_rng(seed))
    x = np.array([5.0, 0.0, 0.0])
    for i in range(ch.schedule.slots - 1):
        x = x + rng.normal(0.0, 0.01, 3)  # a slow drift
        ch.send(i, x, 0.0)
        ch.receive(i / 1000.0)
        p = ch.payload
        assert np.linalg.norm(x - p) <= k * np.linalg.norm(p) + 1e-12
    assert ch.sent < 0.5 * ch.schedule.slots


def test_a_receiver_that_looks_before_the_sender_has_sent_waits_for_it() -> None:
    ch = Channel(ChannelConfig(), 0.1, np.random.default_rng(0))
    for i in range(100):
        ch.receive(i / 1000.0)  # before this slot's send, at zero delay
        ch.send(i, (float(i), 0.0, 0.0), float(i))
    ch.receive(0.1)
    assert ch.seq == 99 and ch.state[C.R_RECEIVED] == 100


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
    fifo = Channel(ChannelConfig(delay_s=0.01, jitter_s=0.005), 2.0, np.random.default_rng(3))
    for i in range(fifo.schedule.slots):
        fifo.send(i, (1.0, 0.0, 0.0), 0.0)
    assert np.all(np.diff(fifo.arrival_t) >= 0.0)  # queued: never overtaken
    assert np.all(fifo.arrival_t >= fifo.schedule.raw_t)
    wild = C.make_schedule(ChannelConfig(delay_s=0.01, jitter_s=0.005, reorder=True), 2.0,
                           np.random.default_rng(3))  # fmt: skip
    overtaken = np.mean(np.diff(wild.raw_t) < 0.0)
    assert 0.2 < overtaken < 0.6  # 5 ms of jitter on 1 ms slots: packets overtake often
    assert np.all(wild.raw_t >= wild.send_t + 0.01)
    # the jitter's mean is the one asked for
    assert np.mean(wild.raw_t - wild.send_t - 0.01) == pytest.approx(0.005, rel=0.05)


def test_held_back_and_lost_slots_do_not_queue() -> None:
    """In order, a packet waits only for packets that travel: with 10 ms of jitter and one
    slot in twenty sent, the packets keep their own delays."""
    ch = Channel(ChannelConfig(delay_s=0.01, jitter_s=0.01, loss=0.3), 20.0,
                 np.random.default_rng(1))  # fmt: skip
    for i in range(ch.schedule.slots):
        if i % 20 == 0:
            ch.send(i, (1.0, 0.0, 0.0), 0.0)
    sent = np.flatnonzero(np.isfinite(ch.arrival_t) & (ch.packets[:, C.K_SENT] != 0.0))
    delay = ch.arrival_t[sent] - ch.schedule.send_t[sent]
    assert np.mean(delay) == pytest.approx(0.02, rel=0.1)  # 10 ms + a 10 ms mean jitter


def test_gilbert_elliott_loss_has_the_asked_share_and_burst_length() -> None:
    cfg = ChannelConfig(loss=0.1, burst=8.0)
    s = C.make_schedule(cfg, 400.0, np.random.default_rng(5))  # 400k packets
    lost = ~np.isfinite(s.raw_t)
    assert lost.mean() == pytest.approx(0.1, abs=0.01)
    starts = np.flatnonzero(np.diff(lost.astype(int)) == 1)
    assert lost.sum() / len(starts) == pytest.approx(8.0, rel=0.08)  # mean burst length
    clean = C.make_schedule(ChannelConfig(), 1.0, np.random.default_rng(0))
    assert np.isfinite(clean.raw_t).all()
    # burst=None: independent losses, P(lost | the previous lost) = P(lost)
    ind = ~np.isfinite(C.make_schedule(ChannelConfig(loss=0.3), 200.0,
                                       np.random.default_rng(6)).raw_t)  # fmt: skip
    assert ind.mean() == pytest.approx(0.3, abs=0.01)
    assert ind[1:][ind[:-1]].mean() == pytest.approx(0.3, abs=0.015)


def test_the_same_seed_gives_the_same_channel() -> None:
    cfg = ChannelConfig(delay_s=0.02, jitter_s=0.004, reorder=True, loss=0.05, burst=3.0)
    a = C.make_schedule(cfg, 1.0, np.random.default_rng(11))
    b = C.make_schedule(cfg, 1.0, np.random.default_rng(11))
    c = C.make_schedule(cfg, 1.0, np.random.default_rng(12))
    np.testing.assert_array_equal(a.raw_t, b.raw_t)
    np.testing.assert_array_equal(a.order, b.order)
    assert not np.array_equal(a.raw_t, c.raw_t)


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
    s = C.make_schedule(ChannelConfig(trace=trace), 0.006, np.random.default_rng(0))
    assert not s.fifo  # replayed as recorded: the recorded delays hold the network's order
    np.testing.assert_allclose(s.raw_t - s.send_t, [0.01, 0.03, 0.02, 0.01, 0.03, 0.02, 0.01])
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
        ({"loss": 0.9, "burst": 1.0}, "is not a Gilbert chain"),
        ({"trace": (0.01,), "delay_s": 0.02}, "a trace replaces delay_s and jitter_s"),
        ({"codec": "zip"}, r"codec must be one of \('none', 'deadband'\), got 'zip'"),
        ({"k": 0.0}, "k must be a Weber fraction > 0"),
        ({"rate": True}, "rate must be a finite number"),
        ({"trace": (0.01, -1.0)}, r"trace\[1\] must be a one-way delay"),
    ],
)
def test_bad_settings_are_refused_by_name(kw, match) -> None:
    with pytest.raises(ChannelError, match=match):
        ChannelConfig(**kw)


@pytest.mark.parametrize("duration", [-1.0, math.nan, math.inf, "1"])
def test_a_bad_duration_is_refused(duration) -> None:
    with pytest.raises(ChannelError, match="duration must be a finite number of seconds >= 0"):
        C.make_schedule(ChannelConfig(), duration, np.random.default_rng(0))


def test_slots_go_out_in_order() -> None:
    ch = Channel(ChannelConfig(), 0.01, np.random.default_rng(0))
    ch.send(3, (1.0,), 0.0)
    with pytest.raises(ChannelError, match="slots are sent in increasing order: got 2 after 3"):
        ch.send(2, (1.0,), 0.0)


@pytest.mark.skipif(C.numba is None, reason="numba is not installed")
def test_compiled_and_interpreted_channels_agree() -> None:
    out = []
    for reorder in (True, False):
        _compare(reorder, out)
    for a, b in zip(out[::2], out[1::2], strict=True):
        np.testing.assert_array_equal(a, b)


def _compare(reorder: bool, out: list) -> None:
    cfg = ChannelConfig(delay_s=0.01, jitter_s=0.003, reorder=reorder, loss=0.1, burst=4.0,
                        codec="deadband", k=0.05)  # fmt: skip
    for snd, rcv in ((C.send, C.receive), (C.send.py_func, C.receive.py_func)):
        sch = C.make_schedule(cfg, 0.5, np.random.default_rng(2))
        pk = np.zeros((sch.slots, C.PACKET_SIZE))
        arr = sch.raw_t.copy()
        state = C.new_state()
        rng = np.random.default_rng(4)
        e, x, rows = 0.0, np.zeros(3), []
        for k in range(2500):
            if k % 5 == 0:
                e += float(rng.exponential(1e-3))
                x = x + rng.normal(0.0, 0.1, 3)
                snd(state, pk, arr, sch.fifo, k // 5, x[0], x[1], x[2], e, 0.05)
            rcv(state, pk, sch.send_t, arr, sch.order, k / 5000.0)
            rows.append(state.copy())
        out.append(np.array(rows))
