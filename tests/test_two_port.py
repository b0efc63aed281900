"""One side of a teleoperation two-port (``kernels.two_port_step``): the port's work split by
sign into monotone ``E_in`` and ``E_out``, the observed energy ``W = E_in^peer - E_out + E_PC``
and any haptic_gym PC acting on it; two sides over the seeded channel.

Issue 23's property: over random channels (delay, jitter, reordering, loss bursts, deadband),
each side's cumulative energies are monotone, and with the PCs on the two-port's observed
energy does not go below zero. That holds by construction in the power form, where the PC's
dissipation is booked when commanded. In the displacement form the PC's answer shows in the
next tick's measured work, so ``W`` may dip within a tick; there the test checks the books
(``W = E_in^peer - E_out + E_PC``) and that the PC acts on every deficit. Which side of the PC
the port work is booked on is pinned by its own test.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_channel import channel_configs

from haptic_gym.passivity import kernels as K
from haptic_gym.passivity import make_controller
from haptic_gym.world.channel import Channel

TS = 2e-4
PER = 5  # ticks per packet: 1 kHz packets under the 5 kHz loop


def _side(name: str, observer: str):
    pc = make_controller(name, observer=observer)
    pc_id, params, _state = K.kernel_spec(pc, dx_from_v=True)
    state = np.zeros(K.TP_STATE_SIZE)
    return pc_id, params, state


def test_a_looped_back_two_port_is_the_one_port_observer() -> None:
    """With the peer's input energy replaced by this side's own, at once (a co-located loop),
    ``W = E_in - E_out + E_PC`` is the one-port energy ``pc_step`` books."""
    rng = np.random.default_rng(0)
    for name in ("tdpa", "prioritized-box", "prioritized-active-set"):
        for observer in ("displacement", "power"):
            pc_id, params, tp = _side(name, observer)
            _i, _p, one = K.kernel_spec(make_controller(name, observer=observer), dx_from_v=True)
            o1, o2 = np.zeros(K.OUT_SIZE), np.zeros(K.OUT_SIZE)
            m = np.array([2.0, 1.0, 3.0])
            acted = 0
            for _ in range(3000):
                # a reference inside the box, as the loop hands it (scaled along itself), and a
                # motion mostly along it: an active port, so that W goes negative often
                f = np.clip(rng.normal(size=3), -0.8 * m, 0.8 * m)
                v = 0.2 * f + rng.normal(size=3) * 0.1
                # the force held over the last tick given, not the PC's last command: the books
                # are compared open loop (in closed loop a rounding difference in W moves the
                # next command, and the PC's feedback grows it)
                held = np.clip(f + rng.normal(size=3) * 0.1, -m, m)
                # the peer is this side: its input so far, this tick's included (the two-port's
                # port work: the last reference's in the displacement form)
                r = tp[K.TP_REF : K.TP_REF + 3]
                w = TS * float(r @ v) if observer == "displacement" else TS * float(f @ v)
                tp[K.TP_PEER] = tp[K.TP_IN] + (-w if w < 0.0 else 0.0)
                K.two_port_step(pc_id, params, tp, f, v, m, v, held, o1)
                K.pc_step(pc_id, params, one, f, v, m, v, held, o2)
                # W is a difference of monotone sums (~0.1 J after 3000 ticks), the one-port
                # energy a running net: they agree to the sums' rounding. The command, the
                # energy and the dissipation follow to 1e-9 (the dampings themselves may take
                # the other side of a branch on a demand that small a difference moves)
                scale = tp[K.TP_IN] + tp[K.TP_OUT] + 1e-3
                assert tp[K.TP_W] == pytest.approx(one[0], rel=0.0, abs=1e-13 * scale)
                np.testing.assert_allclose(o1[:5], o2[:5], rtol=1e-6, atol=1e-9)
                acted += o1[4] > 0.0
            assert acted > 30, name  # the PC acted: W went negative and was paid


channels = channel_configs(max_delay=0.03, max_jitter=0.005, max_loss=0.3)


@settings(max_examples=25, deadline=None)
@given(
    forward=channels,
    back=channels,
    observer=st.sampled_from(["power", "displacement"]),
    seed=st.integers(0, 2**16),
)
def test_with_tdpa_on_both_sides_the_two_port_stays_passive(forward, back, observer, seed):
    rng = np.random.default_rng(seed)
    duration = 0.3
    fwd = Channel(forward, duration, np.random.default_rng(seed + 1))
    bwd = Channel(back, duration, np.random.default_rng(seed + 2))
    sides = [_side("tdpa", observer), _side("tdpa", observer)]
    m = np.full(3, 1e6)  # room to pay any demand: the claim is about the bookkeeping
    out = np.zeros(K.OUT_SIZE)
    f = [np.zeros(3), np.zeros(3)]
    v = [np.zeros(3), np.zeros(3)]
    last = [np.zeros(4), np.zeros(4)]
    for k in range(int(duration / TS)):
        t = k * TS
        for s, (ch_in, ch_out) in enumerate(((bwd, fwd), (fwd, bwd))):
            pc_id, params, state = sides[s]
            f[s] = f[s] + rng.normal(0.0, 0.3, 3)  # an active network's force, a random walk
            v[s] = 0.98 * v[s] + rng.normal(0.0, 0.02, 3)
            if k % PER == 0:
                ch_out.send(k // PER, f[s], state[K.TP_IN])
            ch_in.receive(t)
            state[K.TP_PEER] = ch_in.energy
            held = state[1:4].copy()
            K.two_port_step(pc_id, params, state, f[s], v[s], m, v[s], held, out)
            now = np.array([state[K.TP_IN], state[K.TP_OUT], state[K.TP_PC], state[K.TP_PEER]])
            # E_in, E_out and what the peer delivered only grow; so does E_PC in the power
            # form (the dissipations commanded); in the displacement form E_PC is the energy
            # the PC actually took, which a damping held over a reversing motion gives back
            grow = now >= last[s]
            assert grow[0] and grow[1] and grow[3], "a cumulative energy went down"
            assert grow[2] or observer == "displacement"
            last[s] = now
            if observer == "power":  # the PC pays the demand it sees, booked at once
                assert state[K.TP_W] >= -1e-12 * max(1.0, now.max())
            else:
                # the displacement form measures the PC's dissipation a tick later, so W may
                # dip (by how much depends on how the motion changes within a tick: no bound
                # is claimed); the books, and the PC acting on every deficit it can act on
                w = state[K.TP_PEER] - state[K.TP_OUT] + state[K.TP_PC]
                assert state[K.TP_W] == pytest.approx(w, rel=0.0, abs=1e-15 * max(1.0, now.max()))
                if out[3] < 0.0 and float(v[s] @ v[s]) > 1e-20:
                    assert out[4] > 0.0
    # the channels delivered energy both ways (the test is not vacuous)
    assert sides[0][2][K.TP_PEER] > 0.0 or sides[1][2][K.TP_PEER] > 0.0


def test_compiled_and_interpreted_two_port_agree() -> None:
    rng = np.random.default_rng(3)
    pc_id, params, s1 = _side("prioritized-box", "displacement")
    s2 = s1.copy()
    o1, o2 = np.zeros(K.OUT_SIZE), np.zeros(K.OUT_SIZE)
    m = np.array([1.0, 2.0, 0.5])
    for k in range(500):
        f, v = rng.normal(size=3), rng.normal(size=3) * 0.5
        s1[K.TP_PEER] = s2[K.TP_PEER] = 1e-4 * k
        K.two_port_step(pc_id, params, s1, f, v, m, v, s1[1:4].copy(), o1)
        K.two_port_step.py_func(pc_id, params, s2, f, v, m, v, s2[1:4].copy(), o2)
        np.testing.assert_allclose(s1, s2, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(o1, o2, rtol=1e-12, atol=1e-15)


def test_bad_input_leaves_the_two_port_unchanged() -> None:
    pc_id, params, state = _side("tdpa", "power")
    state[:] = [0.1, 1.0, 2.0, 3.0, 0.5, 0.2, 0.0, 0.3, 1.0, 2.0, 3.0]
    before = state.copy()
    out = np.zeros(K.OUT_SIZE)
    nan = np.array([np.nan, 0.0, 0.0])
    z = np.zeros(3)
    assert K.two_port_step(pc_id, params, state, nan, z, np.ones(3), z, z, out) == K.BAD_INPUT
    np.testing.assert_array_equal(state, before)
    state[K.TP_PEER] = np.inf  # a corrupt packet: refused the same way
    assert K.two_port_step(pc_id, params, state, z, z, np.ones(3), z, z, out) == K.BAD_INPUT


def test_the_port_is_booked_on_the_references_side_of_the_pc() -> None:
    """The two-port's port is between the two-port and the PC: its work is the last
    reference's, ``f_ref(k-1)·dx``, and what the PC (with the actuators) took is measured as
    ``(f_ref(k-1) - f_held)·dx``. Booking the device's own work ``f_held·dx`` instead would
    send the PC's dissipation to the peer as input energy (the first version did; TDPA then
    drove the MuJoCo pair unstable)."""
    pc_id, params, state = _side("tdpa", "displacement")
    params = params.copy()
    params[K.P_DX_FROM_V] = 0.0  # the measured displacement
    r = np.array([2.0, 0.0, 0.0])  # the last tick's reference
    state[K.TP_REF : K.TP_REF + 3] = r
    h = np.array([-1.0, 0.0, 0.0])  # the force held: the PC damped (and reversed) it
    dx = np.array([-1e-4, 0.0, 0.0])  # moving against the reference
    out = np.zeros(K.OUT_SIZE)
    f, v = np.array([1.5, 0.0, 0.0]), np.array([-0.5, 0.0, 0.0])
    K.two_port_step(pc_id, params, state, f, v, np.full(3, 10.0), dx, h, out)
    w = float(r @ dx)  # -2e-4 J: energy entered the two-port at this port
    assert state[K.TP_IN] == pytest.approx(-w) and state[K.TP_OUT] == 0.0
    assert state[K.TP_PC] == pytest.approx(float((r - h) @ dx))  # -3e-4: the held force did
    # more work on the motion than the reference: negative, measured, not sent to the peer
    np.testing.assert_array_equal(state[K.TP_REF : K.TP_REF + 3], f)  # this tick's, for next
