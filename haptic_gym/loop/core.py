"""The haptic loop's configuration, state and run: :class:`HapticLoop`.

What one tick does is written down once, in :mod:`haptic_gym.loop.tick` (the Python tick) and
mirrored by :mod:`haptic_gym.loop.kernel` (the compiled one). This module holds what surrounds
it: pushing the device, wall, hand, limits, integrator and sensing options into MuJoCo,
resetting an episode, the state carried between runs, and :meth:`HapticLoop.run`, which picks
the tick and returns a :class:`RunStats`.

Sign conventions are the project's (``docs/architecture.md``): ``f`` renders on the operator,
``f·v`` is the power delivered to the operator, energies are what the port absorbed (passive
while >= 0).
"""

from __future__ import annotations

import math
import warnings

import mujoco
import numpy as np

from haptic_gym.device.actuators import Actuators
from haptic_gym.device.kinematics import fk_jac
from haptic_gym.device.model import INTEGRATORS, DeltaDevice
from haptic_gym.device.options import DeviceOptions, device_options
from haptic_gym.device.slider import SLIDER_FORCE_MAX, SliderDevice
from haptic_gym.loop.stats import RunStats
from haptic_gym.loop.trace import TRACE_FIELDS, TraceBuffer
from haptic_gym.world.hand import HandImpedance
from haptic_gym.world.wall import Wall

__all__ = [
    "DEFAULT_INTEGRATOR",
    "DEFAULT_SUBSTEPS",
    "LOOP_RATE",
    "LOOP_RATES",
    "PORTS",
    "TICKS",
    "TRACE_FIELDS",
    "TS",
    "HapticLoop",
    "RunStats",
    "check_loop_rate",
]

#: Haptic loop rate (Hz) and period (s).
LOOP_RATE = 5000
TS = 1.0 / LOOP_RATE
#: Loop rates a loop may run at instead (Hz): a tick of a whole number of 0.2 ms physics steps
#: (1, 1.25, 2.5, 5 kHz) or 10 kHz (a 0.1 ms tick). For update-rate studies; every published
#: number is at :data:`LOOP_RATE`.
LOOP_RATES = (1000.0, 1250.0, 2500.0, 5000.0, 10000.0)


def check_loop_rate(rate: object) -> float:
    """The loop rate (Hz) if it is one of :data:`LOOP_RATES`.

    Raises:
        ValueError: naming the rate and the allowed ones.
    """
    try:
        r = float(rate)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        r = math.nan
    for ok in LOOP_RATES:
        if abs(r - ok) < 1e-9 * ok:
            return ok
    raise ValueError(
        f"loop rate must be one of {', '.join(f'{x:g}' for x in LOOP_RATES)} Hz (1-10 kHz: a "
        f"whole number of 0.2 ms physics steps per tick, or 10 kHz), got {rate!r}"
    )


_SLIDER_NO_COMPILED = (
    "the slider device has no compiled tick (loop.slider_tick); use tick='auto' or 'python'"
)

#: MuJoCo integrator and physics substeps per tick, chosen by the convergence study
#: (``docs/env.md``, ``haptic-gym bench convergence``).
DEFAULT_INTEGRATOR = "RK4"
DEFAULT_SUBSTEPS = 1
PORTS = ("joint", "cartesian")
#: Which tick :meth:`HapticLoop.run` uses: ``auto`` (compiled when numba is installed and the
#: PC has a kernel, else Python), ``python`` or ``compiled`` (an error when it cannot).
TICKS = ("auto", "python", "compiled")


_SAID = False


def _say_python_tick_once() -> None:
    """One line, once per process: without numba the loop runs its (slower) Python tick."""
    global _SAID
    if not _SAID:
        _SAID = True
        warnings.warn(
            "numba is not installed: the haptic loop runs its Python tick (the same numbers, "
            "slower); pip install 'haptic-gym[fast]' for the compiled one",
            RuntimeWarning,
            stacklevel=3,
        )


class HapticLoop:
    """The haptic device, its wall, the operator's hand and a PC, ticked at 5 kHz.

    Args:
        controller: A :class:`haptic_gym.passivity.PassivityController` (or anything with its
            ``step``/``reset``/``energy``).
        device: The MuJoCo device: a :class:`DeltaDevice` (a new one when ``None``) or a
            :class:`haptic_gym.device.slider.SliderDevice` (``dof == 1``; its own Python tick,
            :mod:`haptic_gym.loop.slider_tick`).
        wall: The virtual wall; the paper's passive wall when ``None``.
        hand: The operator's hand impedance; literature defaults when ``None``.
        actuators: Torque limits and scales; the device's defaults when ``None`` (the Delta's
            FAULHABER/capstan 2.24 N·m, the slider's 30 N on every padded axis).
        port: ``"joint"`` (default) or ``"cartesian"``.
        substeps: Physics steps per tick (>= 1).
        integrator: MuJoCo integrator (:data:`haptic_gym.device.model.INTEGRATORS`).
        sensing: Sensing and actuation options: a preset name (``"ideal"``, the default, or
            ``"realistic"``), a mapping of overrides, or
            :class:`haptic_gym.device.options.DeviceOptions`.
        tick: One of :data:`TICKS`.
        rate: Loop rate (Hz), one of :data:`LOOP_RATES` (default :data:`LOOP_RATE`); the tick
            lasts ``1/rate`` s, physics steps ``1/(rate·substeps)`` s, and the PC must have
            been made with ``ts = 1/rate``.

    Attributes:
        tick: Ticks run since :meth:`reset`.
        diverged: Set when the state became non-finite or MuJoCo raised a warning.
        diverged_reason: Why, in words.
        energy_true: True port energy so far (J).
        target: Hand target (m).
        last_stats: The :class:`RunStats` of the last :meth:`run`.
        last_x, last_xdot, last_force: What the operator perceives after the last run: the
            handle position (m, FK of the encoders), velocity (m/s, ``J·q̇``) and the rendered
            force (N, ``J⁻ᵀ τ_applied``).
        last_penetration, last_tau_cmd, last_alpha, last_alpha_o, last_energy_after: The last
            tick's penetration (m), commanded torque (N·m), dampings and observer energy after
            the PC (J).
    """

    def __init__(
        self,
        controller,
        device: DeltaDevice | SliderDevice | None = None,
        wall: Wall | None = None,
        hand: HandImpedance | None = None,
        actuators: Actuators | None = None,
        port: str = "joint",
        substeps: int = DEFAULT_SUBSTEPS,
        integrator: str = DEFAULT_INTEGRATOR,
        sensing: DeviceOptions | str | dict | None = None,
        tick: str = "auto",
        rate: float = LOOP_RATE,
    ) -> None:
        rate = check_loop_rate(rate)
        if port not in PORTS:
            raise ValueError(f"port must be one of {PORTS}, got {port!r}")
        if not (
            isinstance(substeps, (int, np.integer))
            and not isinstance(substeps, bool)
            and 1 <= substeps <= 1000
        ):
            raise ValueError(f"substeps must be a whole number in [1, 1000], got {substeps!r}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"unknown integrator {integrator!r}; known: {', '.join(INTEGRATORS)}")
        if tick not in TICKS:
            raise ValueError(f"tick must be one of {TICKS}, got {tick!r}")
        if tick == "compiled":
            from haptic_gym.loop import kernel

            if not kernel.AVAILABLE:
                raise ValueError("tick='compiled' needs numba: pip install 'haptic-gym[fast]'")
        self.options = device_options(sensing)
        self.device = device if device is not None else DeltaDevice()
        if tick == "compiled" and self.device.dof == 1:
            raise ValueError(_SLIDER_NO_COMPILED)
        self.wall = wall if wall is not None else Wall()
        self.hand = hand if hand is not None else HandImpedance()
        if actuators is None:  # the device's own motors: the Delta's hinges or the slider's
            dof1 = self.device.dof == 1
            actuators = Actuators(SLIDER_FORCE_MAX) if dof1 else Actuators()
        self.actuators = actuators
        self.port = port
        self.substeps = int(substeps)
        self.integrator = integrator
        self.tick_mode = tick
        self.ts = TS if rate == LOOP_RATE else 1.0 / rate
        self.pc = controller
        self.trace_buffer = TraceBuffer()
        self._compiled = None  # haptic_gym.loop.kernel.CompiledTick, built on first use
        self.configure()
        self.reset()

    # ------------------------------------------------------------------ configuration
    def configure(self) -> None:
        """Push the wall, hand, limits, integrator and friction into MuJoCo (after edits)."""
        dev = self.device
        dev.set_timestep(self.ts / self.substeps)
        dev.set_integrator(self.integrator)
        o = self.options
        dev.set_joint_friction(o.coulomb_friction, o.viscous_friction)
        dev.set_torque_range(self.actuators.limits)
        dev.set_wall_height(self.wall.height)
        dev.set_hand(self.hand)
        self._materialize()  # the state carries on into the new configuration
        self._compiled = None
        self._damper_inertia = None  # (encoder angles, inertia) of loop.tick.damper_inertia
        self._drop_pc_caches()
        self._warn_view = None

    def _materialize(self) -> None:
        """Bring the internal state attributes up to date with the compiled tick's arrays."""
        if self._compiled is not None:
            self._compiled.materialize()

    def __getstate__(self) -> dict:
        self._materialize()
        state = self.__dict__.copy()
        state["_compiled"] = None  # holds raw MuJoCo addresses; rebuilt after unpickling
        state["_warn_view"] = None  # a view onto this process's MjData
        return state

    def set_controller(self, controller) -> None:
        """Swap the PC (takes effect at the next tick; call :meth:`reset` for a clean start)."""
        self.pc = controller
        self._drop_pc_caches()

    def _drop_pc_caches(self) -> None:
        """Forget what was derived from the PC object: its kernel spec (built once per PC, see
        :meth:`_kernel_spec`) and the damper inertia either tick last handed it."""
        self._kspec = None
        self._geo_for = None

    @property
    def physics(self) -> dict[str, object]:
        """The physics and sensing settings a result depends on (for results files); a slider
        loop adds ``device: "slider"`` (the Delta, the default, adds nothing)."""
        extra = {"device": "slider"} if self.device.dof == 1 else {}
        return {
            **extra,
            "integrator": self.integrator,
            "substeps": self.substeps,
            "timestep_s": self.ts / self.substeps,
            "sensing": self.options.name,
            "sensing_options": self.options.to_dict(),
        }

    # ------------------------------------------------------------------ state
    def reset(
        self,
        position: tuple[float, float, float] | None = None,
        target: tuple[float, float, float] | None = None,
    ) -> None:
        """Start an episode: device at rest at ``position`` (m), hand target at ``target`` (m).

        Both default to the device's home position; the target defaults to ``position``.
        The PC is reset (observer energy 0 J), the trace emptied.
        """
        dev = self.device
        p = tuple(dev.home) if position is None else tuple(float(v) for v in position)
        tgt = p if target is None else tuple(float(v) for v in target)
        self.pc.reset()
        if dev.dof == 1:  # the slider: one axis, padded to the loop's three (loop.slider_tick)
            from haptic_gym.loop.slider_tick import slider_quantum

            zq = dev.assemble(p)
            res = slider_quantum(self.options)
            ze = zq if res is None else round(zq / res) * res
            q, qe = (0.0, 0.0, zq), (0.0, 0.0, ze)
            x0 = (dev.home[0], dev.home[1], dev.home[2] + ze)
        else:
            dev.assemble(p)
            q = tuple(float(dev.data.qpos[a]) for a in dev.qadr_base)
            qe = self._quantize(q)
            r = fk_jac(qe[0], qe[1], qe[2], dev.kin.consts)
            x0 = (r[0], r[1], r[2])
        self._q_true = q
        self._q_enc = qe
        self._vel = (0.0, 0.0, 0.0)
        self._tau_held = (0.0, 0.0, 0.0)
        o = self.options
        # least-squares window: the last ``velocity_window`` encoder samples (a device at rest)
        nw = o.velocity_window if o.velocity == "lsq" else 0
        self._hist = [list(qe) for _ in range(nw)]
        self._hist_i = 0
        # computation delay: commands waiting for the amplifier, oldest first (ring)
        self._pending = [[0.0, 0.0, 0.0] for _ in range(o.delay_ticks)]
        self._pending_i = 0
        self._tau_amp = (0.0, 0.0, 0.0)  # amplifier output at the end of the last tick (N·m)
        self._damper_inertia = None
        self._drop_pc_caches()
        self._x_prev = x0
        self._f_held_cart = (0.0, 0.0, 0.0)
        self.tick = 0
        self.energy_true = 0.0
        self.diverged = False
        self.diverged_reason = ""
        self._warn0 = int(np.sum(dev.data.warning.number))
        self.last_tau_cmd = (0.0, 0.0, 0.0)
        self.last_alpha = 0.0
        self.last_alpha_o = 0.0
        self.last_energy_after = 0.0
        self.last_x = self._x_prev
        self.last_xdot = (0.0, 0.0, 0.0)
        self.last_force = (0.0, 0.0, 0.0)
        self.last_penetration = self.wall.height - x0[2]
        self.last_stats = RunStats(0, 0, 0, 0.0, 0, 0.0, 0, -math.inf)
        self.target = tgt
        self.set_target_velocity((0.0, 0.0, 0.0))
        dev.set_hand_target(tgt)
        self.trace_buffer.clear()

    def _quantize(self, q: tuple[float, float, float]) -> tuple[float, float, float]:
        res = self.options.quantum
        if res is None:
            return q
        return tuple(round(a / res) * res for a in q)  # type: ignore[return-value]

    @property
    def encoder_angles(self) -> tuple[float, float, float]:
        """The actuated joint angles as the encoders last read them (rad)."""
        return self._q_enc

    def set_target_velocity(self, v: tuple[float, float, float]) -> None:
        """Hand-target velocity (m/s) held until the next call; moves the target every tick."""
        vx, vy, vz = (float(a) for a in v)
        self.target_velocity = (vx, vy, vz)
        self.device.set_hand_target_velocity(self.target_velocity, self.hand.damping)

    def set_target(self, target: tuple[float, float, float]) -> None:
        """Jump the hand target to ``target`` (m)."""
        self.target = tuple(float(a) for a in target)
        self.device.set_hand_target(self.target)

    # ------------------------------------------------------------------ trace
    def enable_trace(self, capacity: int) -> None:
        """Record every tick into a preallocated buffer of at least ``capacity`` ticks (from now
        on). A buffer that is already large enough is reused, not reallocated."""
        self.trace_buffer.enable(capacity)

    @property
    def tracing(self) -> bool:
        """Whether ticks are being recorded."""
        return self.trace_buffer.buf is not None

    @property
    def trace(self) -> dict[str, np.ndarray]:
        """The recorded ticks as a dict of arrays (copies), keyed by :data:`TRACE_FIELDS` names.

        Width-1 fields have shape ``(n,)``, width-3 fields ``(n, 3)``; ``contact`` is bool.
        Extra keys: ``ts`` (s), ``port`` (str), ``controller`` (str), ``wall_height`` (m),
        ``wall_stiffness`` (N/m), ``wall_damping`` (N·s/m, signed as applied), ``physics``.
        """
        out: dict = self.trace_buffer.columns()
        out["ts"] = self.ts
        out["port"] = self.port
        out["controller"] = getattr(self.pc, "name", type(self.pc).__name__)
        out["wall_height"] = self.wall.height
        out["wall_stiffness"] = self.wall.stiffness
        out["wall_damping"] = self.wall.signed_damping
        out["physics"] = self.physics
        return out

    # ------------------------------------------------------------------ the tick
    @property
    def tick_kind(self) -> str:
        """``"compiled"`` or ``"python"``: the tick the next :meth:`run` uses."""
        if self.tick_mode == "python":
            return "python"
        if self.device.dof == 1:
            if self.tick_mode == "compiled":
                raise ValueError(_SLIDER_NO_COMPILED)
            return "python"
        from haptic_gym.loop import kernel

        if kernel.AVAILABLE and self._kernel_spec(kernel) is not None:
            return "compiled"
        if self.tick_mode == "compiled":
            raise ValueError(
                f"the PC {getattr(self.pc, 'name', type(self.pc).__name__)!r} has no compiled "
                "kernel (a plug-in or a subclass); use tick='auto' or 'python'"
            )
        return "python"

    def _kernel_spec(self, kernel):
        """The PC's kernel spec, built once per PC object and reset; its state (observer energy,
        held command) refreshed from the Python PC on every run, as ``kernel_spec`` reads it."""
        pc = self.pc
        cached = self._kspec
        if cached is None or cached[0] is not pc:
            self._kspec = (pc, kernel.kernel_spec(pc))
        elif cached[1] is not None:
            kernel.read_state(pc, cached[1][2])
        return self._kspec[1]

    def run(self, n: int) -> RunStats:
        """Run ``n`` ticks (stops early on divergence) and return what they did."""
        if self.diverged or n <= 0:
            self.last_stats = RunStats(0, 0, 0, 0.0, 0, 0.0, 0, -math.inf)
            return self.last_stats
        if self.device.dof == 1:
            from haptic_gym.loop.slider_tick import run_slider

            if self.tick_mode == "compiled":
                self.tick_kind  # noqa: B018 - raises the error that names the device
            stats, diverged = run_slider(self, n)
            return self._finish_run(stats, diverged)
        spec = None
        if self.tick_mode != "python":
            from haptic_gym.loop import kernel

            spec = self._kernel_spec(kernel) if kernel.AVAILABLE else None
            if not kernel.AVAILABLE:
                _say_python_tick_once()
            if spec is None and self.tick_mode == "compiled":
                self.tick_kind  # noqa: B018 - raises the error that names the PC
        if spec is not None:
            if self._compiled is None:
                self._compiled = kernel.CompiledTick(self)
            stats, diverged = self._compiled.run(n, spec)
        else:
            from haptic_gym.loop.tick import run_python

            self._materialize()
            stats, diverged = run_python(self, n)
        self.device.data.mocap_pos[self.device.mocap_target] = self.target
        return self._finish_run(stats, diverged)

    def _finish_run(self, stats: RunStats, diverged: str) -> RunStats:
        """MuJoCo's warnings count as a divergence; record the run's stats."""
        if not diverged:
            data = self.device.data
            if self._warn_view is None:  # a view onto MjData's warning counters
                self._warn_view = data.warning.number
            warn = sum(self._warn_view.tolist())
            if warn > self._warn0:
                diverged = "MuJoCo warning: " + ", ".join(
                    mujoco.mjtWarning(i).name
                    for i in range(int(mujoco.mjtWarning.mjNWARNING))
                    if data.warning[i].number > 0
                )
        if diverged:
            self.diverged = True
            self.diverged_reason = diverged
        self.last_stats = stats
        return stats

    # ------------------------------------------------------------------ observation helpers
    def device_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Handle position (m) and velocity (m/s) from encoders + FK, rendered force (N).

        As the last tick read them: the position is the FK of the encoder angles, the velocity
        ``J·q̇`` with the loop's velocity estimate, the force ``J⁻ᵀ τ_applied`` with the torques
        applied over the last tick (computed once at the end of each :meth:`run`).
        """
        return np.array(self.last_x), np.array(self.last_xdot), np.array(self.last_force)
