"""The exact sampled-data model of a 1-DoF position–force teleoperation loop, and its stability
boundary over delay × remote stiffness (issue 23's analytic check).

Two sliders (mass ``m``, damping ``b``; the loop's 5 kHz tick ``Ts``), a channel that carries
one packet each ``per`` ticks (1 kHz) with ``d`` packets of one-way delay each way, and no PC:

* **Leader**: held by the operator's hand, a spring–damper ``(k_h, b_h)`` to a still target;
  its motor renders ``u_L = −F_r``, the environment force it received (held between packets);
* **Follower**: a PD on the received leader position, ``u_F = k_p (x_d − x_F) − k_d v̂_F``
  with ``v̂_F`` the backward difference of its sampled position (the loop's ideal sensing);
  in permanent contact with the remote wall ``F_e = k_e x_F + b_e ẋ_F`` (a physical,
  continuous spring–damper, inside the follower's plant); it sends back the measured ``F_e``;
* every packet instant the leader's sampled position and the follower's sampled force enter
  their queues, and the packets sent ``d`` periods earlier are applied (``d = 0``: at once).

Each side's plant is discretized exactly under the zero-order hold (``expm`` of the augmented
matrix), the queues are extra states, and the map over one packet period is
``A = M_tick^per · M_packet``: the loop is stable iff ``ρ(A) < 1``. Linear in contact: the
boundary says when the follower, pressed on the wall, starts to oscillate with growing
amplitude (before it would lose contact). :func:`simulate` steps the same loop with explicit
queues, an independent path the tests hold the eigenvalues to.

:func:`mujoco_pair` runs the loop in the simulator: two MuJoCo sliders, each in its own
:class:`~haptic_gym.loop.HapticLoop` on the compiled tick (ideal sensing, RK4), the coupling
as :meth:`~haptic_gym.loop.HapticLoop.couple` (the leader renders the received force; the
follower's wall stage is its PD on the received position), the operator's hand and the remote
wall as each slide's spring–damper (MuJoCo integrates them continuously), and the packets
exchanged from Python every ``per`` ticks. It is what the model must match.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from haptic_gym.device.slider import SLIDER_DAMPING, SLIDER_MASS
from haptic_gym.loop import TS

__all__ = ["PFLoop", "boundary_stiffness", "mujoco_pair", "simulate", "spectral_radius"]


@dataclass(frozen=True)
class PFLoop:
    """A 1-DoF P-F teleoperation loop (SI units).

    Attributes:
        m_l, b_l: Leader mass (kg) and damping (N·s/m).
        k_h, b_h: The operator's hand on the leader (N/m, N·s/m), to a still target.
        m_f, b_f: Follower mass and damping.
        kp, kd: The follower's PD gains (N/m, N·s/m): stiff, so that the force the leader
            displays follows the remote wall's stiffness up to the boundary (with a soft PD the
            displayed stiffness saturates at ``kp`` and no wall is stiff enough to destabilize
            the loop).
        k_e, b_e: The remote wall (N/m, N·s/m), in contact.
        ts: Tick (s).
        per: Ticks per packet.
        d: One-way delay in packets, each way.
    """

    m_l: float = SLIDER_MASS
    b_l: float = SLIDER_DAMPING
    k_h: float = 2000.0
    b_h: float = 40.0
    m_f: float = SLIDER_MASS
    b_f: float = SLIDER_DAMPING
    kp: float = 20000.0
    kd: float = 40.0
    k_e: float = 5000.0
    b_e: float = 0.0
    ts: float = TS
    per: int = 5
    d: int = 0

    def with_delay(self, delay_s: float) -> PFLoop:
        """The loop with a one-way delay of ``delay_s`` seconds, rounded to whole packets."""
        return replace(self, d=round(delay_s / (self.per * self.ts)))


def _zoh(m: float, k: float, b: float, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """``Φ`` (2×2) and ``Γ`` (2,) of ``m ẍ = −k x − b ẋ + u`` under a zero-order hold."""
    from scipy.linalg import expm

    aug = np.zeros((3, 3))
    aug[0, 1] = 1.0
    aug[1, 0] = -k / m
    aug[1, 1] = -b / m
    aug[1, 2] = 1.0 / m
    e = expm(aug * ts)
    return e[:2, :2], e[:2, 2]


# state: x_l, v_l, x_f, v_f, x_f(k-1), x_d (held), F_r (held), fwd queue (d), back queue (d)
_XL, _VL, _XF, _VF, _XFP, _XD, _FR = range(7)


def _maps(p: PFLoop) -> tuple[np.ndarray, np.ndarray]:
    """``(M_packet, M_tick)`` on the loop's state."""
    n = 7 + 2 * p.d
    q0, r0 = 7, 7 + p.d  # the queues: q0 (r0) the newest, q0 + d - 1 the oldest
    mp = np.eye(n)
    fe = np.zeros(n)  # the force the follower measures now
    fe[_XF] = p.k_e
    fe[_VF] = p.b_e
    xl = np.zeros(n)
    xl[_XL] = 1.0
    if p.d == 0:
        mp[_XD] = xl
        mp[_FR] = fe
    else:
        mp[_XD] = 0.0
        mp[_XD, q0 + p.d - 1] = 1.0
        mp[_FR] = 0.0
        mp[_FR, r0 + p.d - 1] = 1.0
        for q in (q0, r0):
            for i in range(q + p.d - 1, q, -1):
                mp[i] = 0.0
                mp[i, i - 1] = 1.0
        mp[q0] = xl
        mp[r0] = fe
    phl, gal = _zoh(p.m_l, p.k_h, p.b_h + p.b_l, p.ts)
    phf, gaf = _zoh(p.m_f, p.k_e, p.b_e + p.b_f, p.ts)
    mt = np.eye(n)
    ul = np.zeros(n)
    ul[_FR] = -1.0
    uf = np.zeros(n)
    uf[_XD] = p.kp
    uf[_XF] = -p.kp - p.kd / p.ts
    uf[_XFP] = p.kd / p.ts
    mt[_XL : _VL + 1] = 0.0
    mt[_XL, _XL], mt[_XL, _VL] = phl[0]
    mt[_VL, _XL], mt[_VL, _VL] = phl[1]
    mt[_XL] += gal[0] * ul
    mt[_VL] += gal[1] * ul
    mt[_XF : _VF + 1] = 0.0
    mt[_XF, _XF], mt[_XF, _VF] = phf[0]
    mt[_VF, _XF], mt[_VF, _VF] = phf[1]
    mt[_XF] += gaf[0] * uf
    mt[_VF] += gaf[1] * uf
    mt[_XFP] = 0.0
    mt[_XFP, _XF] = 1.0
    return mp, mt


def spectral_radius(p: PFLoop) -> float:
    """``ρ`` of the map over one packet period: the loop is stable iff it is below 1."""
    mp, mt = _maps(p)
    a = np.linalg.matrix_power(mt, p.per) @ mp
    return float(max(abs(np.linalg.eigvals(a))))


def boundary_stiffness(p: PFLoop, hi: float = 1e6, rtol: float = 1e-6, grid: int = 64) -> float:
    """The first remote stiffness ``k_e`` (N/m) at which the loop goes unstable, from soft walls
    up: ``ρ`` on a log grid of ``grid`` points from 1 N/m to ``hi``, then bisection of the first
    stable → unstable bracket.

    Returns 0.0 when the loop is unstable already at 1 N/m, ``hi`` when it is stable on the
    whole grid.

    Raises:
        ValueError: when the loop is stable again above the first crossing on the grid: its
            stable walls are not an interval, so no single boundary describes it. A stable
            band narrower than the grid's step (``hi^(1/grid)``, 24 % at the defaults) can go
            unseen.
    """
    ks = np.geomspace(1.0, hi, grid)
    stable = [spectral_radius(replace(p, k_e=float(k))) < 1.0 for k in ks]
    if not stable[0]:
        return 0.0
    if all(stable):
        return hi
    i = stable.index(False)
    if any(stable[i:]):
        j = i + stable[i:].index(True)
        raise ValueError(
            f"the loop is unstable at k_e = {ks[i]:.4g} N/m and stable again at {ks[j]:.4g} "
            "N/m: its stable walls are not an interval"
        )
    lo, up = float(ks[i - 1]), float(ks[i])
    while up - lo > rtol * up:
        mid = 0.5 * (lo + up)
        if spectral_radius(replace(p, k_e=mid)) < 1.0:
            lo = mid
        else:
            up = mid
    return lo


def simulate(p: PFLoop, periods: int, x0: float = 1e-3) -> np.ndarray:
    """Step the loop tick by tick with explicit queues (not the matrices of
    :func:`spectral_radius`) from the follower displaced ``x0`` (m) into the wall.

    Returns:
        Per packet period (rows), the devices' state ``(x_l, v_l·Ts, x_f, v_f·Ts)`` (m) at its
        start.
    """
    phl, gal = _zoh(p.m_l, p.k_h, p.b_h + p.b_l, p.ts)
    phf, gaf = _zoh(p.m_f, p.k_e, p.b_e + p.b_f, p.ts)
    xl = np.zeros(2)
    xf = np.array([x0, 0.0])
    xf_prev = x0
    x_d = 0.0
    f_r = 0.0
    fwd: deque[float] = deque([0.0] * p.d)
    back: deque[float] = deque([0.0] * p.d)
    out = np.empty((periods, 4))
    for k in range(periods * p.per):
        if k % p.per == 0:
            fwd.append(float(xl[0]))
            back.append(p.k_e * float(xf[0]) + p.b_e * float(xf[1]))
            x_d = fwd.popleft()
            f_r = back.popleft()
            out[k // p.per] = (xl[0], xl[1] * p.ts, xf[0], xf[1] * p.ts)
        u_l = -f_r
        u_f = p.kp * (x_d - xf[0]) - p.kd * (xf[0] - xf_prev) / p.ts
        xf_prev = float(xf[0])
        xl = phl @ xl + gal * u_l
        xf = phf @ xf + gaf * u_f
    return out


def mujoco_pair(
    p: PFLoop,
    periods: int,
    x0: float = 1e-3,
    substeps: int = 1,
    pc: str | None = None,
    observer: str = "displacement",
    energies: list | None = None,
    limit: float | None = None,
    channels: tuple[Any, Any] | None = None,
    seed: int = 0,
) -> np.ndarray:
    """The loop in MuJoCo, from the follower displaced ``x0`` (m): as :func:`simulate`.

    Args:
        p: The loop.
        periods: Packet periods to run.
        x0: The follower's initial displacement into the wall (m).
        substeps: MuJoCo steps per tick (RK4).
        pc: A built-in PC on each side's port force, acting on that side of the two-port
            (:func:`~haptic_gym.passivity.kernels.two_port_step`; each packet also carries
            its sender's cumulative input energy); ``None``: no PC.
        observer: The PCs' observer form.
        energies: When a list, gets ``(W_leader, W_follower)`` (J) after each period.
        limit: Each motor's force limit (N); ``None``: none (1 MN, the analytic checks').
        channels: The forward and backward :class:`~haptic_gym.world.channel.ChannelConfig`
            (their rate the loop's packet rate), in place of ``p.d`` packets of constant delay
            each way: jitter, loss, reordering, a trace or the deadband codec in the loop.
        seed: Seed of the channels' randomness.

    Returns:
        As :func:`simulate`: per packet period, ``(x_l, v_l·Ts, x_f, v_f·Ts)`` (slide
        positions from their rest, velocities from MuJoCo); ``nan`` from a divergence on.
    """
    from haptic_gym.device.actuators import Actuators
    from haptic_gym.device.slider import SliderDevice
    from haptic_gym.loop import HapticLoop
    from haptic_gym.passivity import make_controller
    from haptic_gym.passivity.kernels import TP_IN, TP_PEER, TP_W
    from haptic_gym.studies.analytic import NO_LIMIT
    from haptic_gym.world.channel import Channel, ChannelConfig
    from haptic_gym.world.hand import HandImpedance
    from haptic_gym.world.wall import Wall

    def side(mass: float, b: float, spring: HandImpedance, k: float, bk: float) -> HapticLoop:
        dev = SliderDevice(mass=mass, damping=b)
        dev.set_gravity_balanced(True)
        return HapticLoop(
            make_controller("none", ts=p.ts),
            device=dev,
            wall=Wall(height=dev.home[2], stiffness=k, damping=bk, unilateral=False),
            hand=spring,
            actuators=Actuators(NO_LIMIT if limit is None else limit),
            substeps=substeps,
            sensing={"delay_ticks": 0},
        )

    # the leader: the operator's hand to a still target, rendering -F_r; the follower: the
    # remote wall as its slide's spring-damper (rest at home), its PD as the coupling
    lead = side(p.m_l, p.b_l, HandImpedance(0.0, p.k_h, p.b_h), 0.0, 0.0)
    fol = side(p.m_f, p.b_f, HandImpedance(0.0, p.k_e, p.b_e), p.kp, p.kd)
    tp_l = tp_f = None
    if pc is not None:
        from haptic_gym.passivity import kernels

        for lp in (lead, fol):
            lp.set_controller(make_controller(pc, ts=p.ts, observer=observer))
        tp_l, tp_f = np.zeros(kernels.TP_STATE_SIZE), np.zeros(kernels.TP_STATE_SIZE)
    rate = 1.0 / (p.per * p.ts)
    if channels is None:
        channels = (ChannelConfig(rate=rate, delay_s=p.d / rate),) * 2
    for name, c in zip(("forward", "backward"), channels, strict=True):
        if abs(c.rate - rate) > 1e-9 * rate:
            raise ValueError(
                f"the {name} channel's rate must be the pair's packet rate {rate:g} Hz, "
                f"got {c.rate!r}"
            )
    span = periods / rate
    fwd = Channel(channels[0], span, np.random.default_rng([seed, 0]))
    back = Channel(channels[1], span, np.random.default_rng([seed, 1]))
    z0 = lead.device.home[2]
    lead.reset(position=(0.0, 0.0, z0), target=(0.0, 0.0, z0))
    fol.reset(position=(0.0, 0.0, z0 + x0), target=(0.0, 0.0, z0))
    dl, df = lead.device, fol.device
    out = np.full((periods, 4), np.nan)
    for j in range(periods):
        xl, vl = float(dl.data.qpos[dl.qadr]), float(dl.data.qvel[dl.dadr])
        xf, vf = float(df.data.qpos[df.qadr]), float(df.data.qvel[df.dadr])
        out[j] = (xl, vl * p.ts, xf, vf * p.ts)
        # each packet: the flow or effort and the sender's cumulative input energy
        fwd.send(j, (xl,), 0.0 if tp_l is None else float(tp_l[TP_IN]))
        # the force the follower applies to the wall
        back.send(j, (p.k_e * xf + p.b_e * vf,), 0.0 if tp_f is None else float(tp_f[TP_IN]))
        t = j / rate
        fwd.receive(t)
        back.receive(t)
        lead.couple(z0, -float(back.payload[0]))
        fol.couple(z0 + float(fwd.payload[0]))
        if tp_l is not None:  # the largest cumulative energy each receiver has seen
            tp_l[TP_PEER] = back.energy
            tp_f[TP_PEER] = fwd.energy
        lead.run(p.per, two_port=tp_l)
        fol.run(p.per, two_port=tp_f)
        if energies is not None and tp_l is not None:
            energies.append((float(tp_l[TP_W]), float(tp_f[TP_W])))
        if lead.diverged or fol.diverged:
            break
    return out
