"""The teleoperation channel: packets between the leader and the follower, sampled at
``rate`` (default 1 kHz), with seeded delay, jitter, burst loss, a replayed delay trace and an
optional perceptual-deadband codec.

What the network does to a packet does not depend on what the packet carries, so each
direction's behaviour is drawn once per episode from the seed, as a **schedule**: slot ``i``
(sent at ``i/rate`` s) gets a one-way delay and a lost flag, and the slots are sorted by arrival
time. The payload is written when the sender sends (``send``) and read when the receiver's
clock passes its arrival (``receive``): both are straight-line array code that a compiled tick
calls as it is (numba-compiled when numba is installed, the same source interpreted otherwise).

Models (``ChannelConfig``):

* constant one-way delay ``delay_s`` (0 to 0.35 s);
* exponential jitter on top, mean ``jitter_s``: in order (a packet never overtakes the one
  delivered before it, a FIFO queue: its arrival is ``max(own, previous packet's arrival)``,
  decided when it is sent, so that slots the codec holds back and lost packets do not queue)
  or, with ``reorder=True``, each packet on its own;
* Gilbert–Elliott burst loss (the two-state Gilbert model: every packet is delivered in the
  good state and lost in the bad one): stationary loss share ``loss`` and mean burst length
  ``burst`` packets, i.e. ``P(bad → good) = 1/burst`` and
  ``P(good → bad) = loss/(burst (1 - loss))``; ``burst=None`` is independent loss
  (``burst = 1/(1 - loss)``, which makes both rows of the chain the same);
* replay of a recorded per-packet delay trace (``trace``: one-way delays in seconds, one per
  packet, repeated when the episode is longer, as recorded: no queue is added; a CSV with one
  column, ``load_trace``);
* the perceptual deadband codec (``codec="deadband"``, Weber fraction ``k``; Hinterseer &
  Steinbach 2006): a sample is sent only when it differs from the last one sent by more than
  ``k`` times that one's norm (``‖x − x_sent‖ > k ‖x_sent‖``); the other slots send nothing.

A packet carries the flow or effort (up to :data:`WIDTH` numbers), the sender's cumulative
input energy (J), its sequence number (the slot) and its send time (s). The receiver keeps the
newest packet it has (the highest sequence number: a packet that arrives after a newer one is
not applied) and the **largest cumulative energy it has seen**, so delay, reordering and loss
can only understate the peer's energy, and no delay needs to be known (Ryu, Artigas & Preusche
2010).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

try:
    import numba
except ImportError:  # the channel runs as plain Python
    numba = None

__all__ = [
    "CODECS",
    "WIDTH",
    "Channel",
    "ChannelConfig",
    "Schedule",
    "load_trace",
    "make_schedule",
]

#: Numbers of flow or effort a packet carries (a 3-DoF device's port).
WIDTH = 3
#: Codecs: every sample sent, or the perceptual deadband.
CODECS = ("none", "deadband")
#: Largest one-way base delay accepted (s): the issue's range, a geostationary hop's order.
MAX_DELAY_S = 0.35
#: Largest mean jitter accepted (s).
MAX_JITTER_S = 0.35

#: A packet due within this much after a receiver's tick (s) is taken at that tick: send times
#: ``i/rate`` plus a delay and tick times ``k/loop_rate`` are rounded separately, and a packet
#: sent 25 ms before a tick must not wait a tick for the last bit of the sum.
TIME_EPS = 1e-9

# ``state`` layout (float64): what the receiver holds
R_SEQ = 0  # sequence number of the packet applied (-1: none yet)
R_SENT_T = 1  # its send time (s)
R_ENERGY = 2  # the largest cumulative energy seen (J)
R_NEXT = 3  # index into the schedule's arrival order of the next packet to arrive
R_LAST_SENT = 4  # sequence number of the last packet sent (-1: none)
R_PAYLOAD = 5  # WIDTH numbers: the applied packet's flow or effort
R_KEPT = R_PAYLOAD + WIDTH  # WIDTH numbers: the codec's last sent sample
R_RECEIVED = R_KEPT + WIDTH  # packets delivered so far (arrived, sent and not lost)
R_LAST_SLOT = R_RECEIVED + 1  # the last slot the sender decided (sent or held back; -1: none)
R_LAST_ARRIVAL = R_LAST_SLOT + 1  # arrival time of the last packet queued (s), in order
STATE_SIZE = R_LAST_ARRIVAL + 1

# a packet's row in ``packets``: payload, energy, sent flag
K_ENERGY = WIDTH
K_SENT = WIDTH + 1
PACKET_SIZE = WIDTH + 2


def _njit(fn):
    return numba.njit(cache=True)(fn) if numba is not None else fn


class ChannelError(ValueError):
    """A channel setting out of range (names the setting, the value and what is expected)."""


@dataclass(frozen=True)
class ChannelConfig:
    """One direction's network.

    Args:
        rate: Packets per second (Hz); the loop rate must be a multiple of it.
        delay_s: Constant one-way delay (s), 0 to 0.35.
        jitter_s: Mean of the exponential jitter added to each packet's delay (s), 0 to 0.35.
        reorder: True: each packet's delay is its own, so packets may overtake; False: in order.
        loss: Stationary share of packets lost, in [0, 1).
        burst: Mean length of a loss burst (packets), >= 1; ``None`` (default): independent
            losses, the burst ``1/(1 - loss)`` of a memoryless channel.
        trace: Recorded one-way delays (s), one per packet, replayed as recorded in place of
            ``delay_s`` and ``jitter_s`` (repeated when the episode is longer; the recorded
            delays already hold the network's order, so no queue is added); empty: none.
        codec: ``"none"`` or ``"deadband"``.
        k: The deadband's Weber fraction (> 0), used with ``codec="deadband"``.
    """

    rate: float = 1000.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    reorder: bool = False
    loss: float = 0.0
    burst: float | None = None
    trace: tuple[float, ...] = field(default=())
    codec: str = "none"
    k: float = 0.1

    def __post_init__(self) -> None:
        def bad(name: str, want: str) -> ChannelError:
            return ChannelError(f"{name} must be {want}, got {getattr(self, name)!r}")

        def real(name: str) -> float:
            v = getattr(self, name)
            if isinstance(v, (bool, str)) or not isinstance(v, (int, float, np.floating)):
                raise bad(name, "a finite number")
            if not math.isfinite(float(v)):
                raise bad(name, "a finite number")
            return float(v)

        if real("rate") <= 0.0:
            raise bad("rate", "a packet rate > 0 Hz")
        if not 0.0 <= real("delay_s") <= MAX_DELAY_S:
            raise bad("delay_s", f"a one-way delay in [0, {MAX_DELAY_S:g}] s")
        if not 0.0 <= real("jitter_s") <= MAX_JITTER_S:
            raise bad("jitter_s", f"a mean jitter in [0, {MAX_JITTER_S:g}] s")
        if not 0.0 <= real("loss") < 1.0:
            raise bad("loss", "a loss share in [0, 1)")
        if self.burst is not None:
            if real("burst") < 1.0:
                raise bad("burst", "a mean burst length >= 1 packet, or None")
            p = self.loss / (self.burst * (1.0 - self.loss))
            if p > 1.0:
                raise ChannelError(
                    f"loss {self.loss!r} with mean burst {self.burst!r} packets is not a Gilbert "
                    f"chain (P(good → bad) = {p:.3g} > 1): lower the loss, lengthen the bursts, "
                    "or give burst=None for independent losses"
                )
        if not isinstance(self.reorder, (bool, np.bool_)):
            raise bad("reorder", "True or False")
        if self.codec not in CODECS:
            raise bad("codec", f"one of {CODECS}")
        if real("k") <= 0.0:
            raise bad("k", "a Weber fraction > 0")
        tr = tuple(float(x) for x in self.trace)
        if any(not (math.isfinite(x) and 0.0 <= x <= 10.0) for x in tr):
            i = next(i for i, x in enumerate(tr) if not (math.isfinite(x) and 0.0 <= x <= 10.0))
            raise ChannelError(
                f"trace[{i}] must be a one-way delay in [0, 10] s, got {self.trace[i]!r}"
            )
        if tr and (self.delay_s or self.jitter_s):
            raise ChannelError(
                f"a trace replaces delay_s and jitter_s; got a trace of {len(tr)} delays with "
                f"delay_s={self.delay_s!r}, jitter_s={self.jitter_s!r}: give one or the other"
            )
        object.__setattr__(self, "trace", tr)

    @property
    def mean_burst(self) -> float:
        """The mean loss burst in packets (``1/(1 - loss)`` for independent losses)."""
        return 1.0 / (1.0 - self.loss) if self.burst is None else float(self.burst)

    @property
    def fifo(self) -> bool:
        """True when packets leave in order (no reordering and no replayed trace)."""
        return not (self.reorder or self.trace)


def load_trace(path: str | Path) -> tuple[float, ...]:
    """One-way delays (s) from a CSV file with one number per line (a header line, and lines
    starting with ``#``, are skipped).

    Raises:
        ChannelError: naming the file and the line of a value that is not a number.
    """
    out: list[float] = []
    lines = Path(path).read_text().splitlines()
    for n, line in enumerate(lines, 1):
        s = line.split(",")[0].strip()
        if not s or s.startswith("#"):
            continue
        try:
            out.append(float(s))
        except ValueError:
            if not out and n == 1:
                continue  # a header
            raise ChannelError(f"{path}:{n}: expected a delay in seconds, got {s!r}") from None
    if not out:
        raise ChannelError(f"{path}: no delays in the file")
    return tuple(out)


@dataclass(frozen=True)
class Schedule:
    """One direction's network over an episode, drawn from a seed.

    Attributes:
        send_t: Send time of each slot (s), ``i / rate``.
        raw_t: Each slot's send time plus its own delay (s); ``inf`` when its packet is lost.
        fifo: Packets leave in order: a sent packet arrives at
            ``max(raw_t[i], arrival of the last packet delivered before it)``, decided when it
            is sent (slots the codec holds back and lost packets do not queue).
        order: The order a receiver takes slots in: by slot when ``fifo`` (arrivals are then
            non-decreasing in the slot), else by ``raw_t`` (ties by slot, lost ones last).
    """

    send_t: np.ndarray
    raw_t: np.ndarray
    fifo: bool
    order: np.ndarray

    @property
    def slots(self) -> int:
        """Number of slots."""
        return int(self.send_t.shape[0])


def _gilbert(n: int, loss: float, burst: float, rng: np.random.Generator) -> np.ndarray:
    """Lost flags of ``n`` packets from the two-state Gilbert model, started in its stationary
    distribution."""
    lost = np.zeros(n, dtype=bool)
    if loss <= 0.0:
        return lost
    r = 1.0 / burst  # bad -> good
    p = loss * r / (1.0 - loss)  # good -> bad (<= 1: ChannelConfig checks)
    u = rng.random(n + 1)
    bad = u[0] < loss
    for i in range(n):
        lost[i] = bad
        bad = (u[i + 1] >= r) if bad else (u[i + 1] < p)
    return lost


def make_schedule(config: ChannelConfig, duration: float, rng: np.random.Generator) -> Schedule:
    """Draw one direction's schedule for ``duration`` seconds of packets.

    Args:
        config: The network.
        duration: Seconds of sending (slots ``0 .. ceil(duration·rate)``).
        rng: The episode's generator for this direction.
    """
    if isinstance(duration, bool) or not (
        isinstance(duration, (int, float)) and math.isfinite(duration) and duration >= 0.0
    ):
        raise ChannelError(f"duration must be a finite number of seconds >= 0, got {duration!r}")
    n = math.ceil(duration * config.rate) + 1
    send = np.arange(n) / config.rate
    if config.trace:
        tr = np.asarray(config.trace)
        delay = tr[np.arange(n) % tr.shape[0]]
    else:
        delay = np.full(n, config.delay_s)
        if config.jitter_s > 0.0:
            delay = delay + rng.exponential(config.jitter_s, n)
    lost = _gilbert(n, config.loss, config.mean_burst, rng)
    raw = np.where(lost, np.inf, send + delay)
    order = np.arange(n) if config.fifo else np.lexsort((np.arange(n), raw))
    return Schedule(send, raw, config.fifo, order)


@_njit
def send(state, packets, arrival_t, fifo, seq, x0, x1, x2, energy, codec_k):
    """The sender's side of slot ``seq``: the codec decides, the packet is written and, in
    order, queued behind the last one.

    Args:
        state: float64[STATE_SIZE], the channel's state (the codec's last sent sample).
        packets: float64[slots, PACKET_SIZE], the packets' payloads.
        arrival_t: float64[slots], this episode's arrival times: the schedule's ``raw_t``,
            rewritten here for a packet queued behind a later one when ``fifo``.
        fifo: The schedule's ``fifo``.
        seq: The slot (its packet's sequence number); slots are sent in increasing order.
        x0, x1, x2: The flow or effort sampled now.
        energy: The sender's cumulative input energy (J), non-decreasing.
        codec_k: The deadband's Weber fraction, or 0.0 for no codec (every slot sent).

    Returns:
        1 when a packet was sent, 0 when the codec held it back.
    """
    state[R_LAST_SLOT] = seq
    if codec_k > 0.0 and state[R_LAST_SENT] >= 0.0:
        d0 = x0 - state[R_KEPT]
        d1 = x1 - state[R_KEPT + 1]
        d2 = x2 - state[R_KEPT + 2]
        k0 = state[R_KEPT]
        k1 = state[R_KEPT + 1]
        k2 = state[R_KEPT + 2]
        if d0 * d0 + d1 * d1 + d2 * d2 <= codec_k * codec_k * (k0 * k0 + k1 * k1 + k2 * k2):
            return 0
    packets[seq, 0] = x0
    packets[seq, 1] = x1
    packets[seq, 2] = x2
    packets[seq, K_ENERGY] = energy
    packets[seq, K_SENT] = 1.0
    state[R_KEPT] = x0
    state[R_KEPT + 1] = x1
    state[R_KEPT + 2] = x2
    state[R_LAST_SENT] = seq
    a = arrival_t[seq]
    if fifo and a != math.inf:  # lost packets do not hold the queue
        if a < state[R_LAST_ARRIVAL]:
            a = state[R_LAST_ARRIVAL]
            arrival_t[seq] = a
        state[R_LAST_ARRIVAL] = a
    return 1


@_njit
def receive(state, packets, send_t, arrival_t, order, t):
    """The receiver's side at time ``t``: every packet that has arrived by then (within
    :data:`TIME_EPS`) is taken in arrival order; the newest (highest sequence number) is
    applied, and the largest energy kept.

    Args:
        state: float64[STATE_SIZE], updated in place.
        packets: As :func:`send`.
        send_t, order: The :class:`Schedule`'s arrays.
        arrival_t: This episode's arrival times (:func:`send`'s).
        t: The receiver's clock (s).

    Returns:
        The number of packets taken now.
    """
    j = int(state[R_NEXT])
    n = order.shape[0]
    decided = state[R_LAST_SLOT]
    got = 0
    while j < n:
        i = order[j]
        if i > decided:  # the sender has not come to this slot yet: wait for it
            break
        if packets[i, K_SENT] == 0.0 or arrival_t[i] == math.inf:  # held back, or lost
            j += 1
            continue
        if arrival_t[i] > t + TIME_EPS:
            break
        j += 1
        got += 1
        e = packets[i, K_ENERGY]
        if e > state[R_ENERGY]:
            state[R_ENERGY] = e
        if i > state[R_SEQ]:
            state[R_SEQ] = i
            state[R_SENT_T] = send_t[i]
            state[R_PAYLOAD] = packets[i, 0]
            state[R_PAYLOAD + 1] = packets[i, 1]
            state[R_PAYLOAD + 2] = packets[i, 2]
    state[R_NEXT] = j
    state[R_RECEIVED] += got
    return got


def new_state() -> np.ndarray:
    """A channel's state before its first packet."""
    s = np.zeros(STATE_SIZE)
    s[R_SEQ] = -1.0
    s[R_LAST_SENT] = -1.0
    s[R_LAST_SLOT] = -1.0
    s[R_LAST_ARRIVAL] = -math.inf
    return s


class Channel:
    """One direction of the channel over an episode, for Python callers (the compiled tick
    calls :func:`send` and :func:`receive` on the same arrays).

    Args:
        config: The network.
        duration: Seconds of sending the episode needs.
        rng: The episode's generator for this direction.
    """

    def __init__(self, config: ChannelConfig, duration: float, rng: np.random.Generator):
        self.config = config
        self.schedule = make_schedule(config, duration, rng)
        self.arrival_t = self.schedule.raw_t.copy()
        self.packets = np.zeros((self.schedule.slots, PACKET_SIZE))
        self.state = new_state()
        self._k = config.k if config.codec == "deadband" else 0.0
        self.sent = 0

    def send(self, seq: int, x: Sequence[float], energy: float) -> bool:
        """Send slot ``seq``'s sample ``x`` (up to :data:`WIDTH` numbers) and the cumulative
        energy (J); returns whether the codec let it through."""
        if not 0 <= seq < self.schedule.slots:
            raise ChannelError(f"seq must be a slot in [0, {self.schedule.slots}), got {seq!r}")
        if seq <= self.state[R_LAST_SLOT]:
            raise ChannelError(
                f"slots are sent in increasing order: got {seq!r} after "
                f"{int(self.state[R_LAST_SLOT])}"
            )
        v = [float(a) for a in x] + [0.0] * (WIDTH - len(x))
        ok = send(self.state, self.packets, self.arrival_t, self.schedule.fifo, seq, v[0], v[1],
                  v[2], float(energy), self._k)  # fmt: skip
        self.sent += int(ok)
        return bool(ok)

    def receive(self, t: float) -> int:
        """Take what has arrived by ``t`` (s); returns how many packets."""
        s = self.schedule
        return int(receive(self.state, self.packets, s.send_t, self.arrival_t, s.order, float(t)))

    @property
    def energy(self) -> float:
        """The largest cumulative energy of the peer seen so far (J)."""
        return float(self.state[R_ENERGY])

    @property
    def payload(self) -> np.ndarray:
        """The newest packet's flow or effort (zeros before the first)."""
        return self.state[R_PAYLOAD : R_PAYLOAD + WIDTH].copy()

    @property
    def seq(self) -> int:
        """Sequence number of the newest packet applied (-1: none yet)."""
        return int(self.state[R_SEQ])

    @property
    def age(self) -> float:
        """Send time of the newest packet applied (s; ``-inf`` before the first)."""
        return float(self.state[R_SENT_T]) if self.seq >= 0 else -math.inf
