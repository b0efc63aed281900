"""``HapticWall-v0``: an operator's hand on the Delta haptic device touching a stiff wall.

See :class:`HapticWallEnv`; ``docs/env.md`` has the measurements behind the defaults.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from haptic_gym.device.actuators import TAU_MAX, Actuators
from haptic_gym.device.model import INTEGRATORS, DeltaDevice
from haptic_gym.device.options import device_options
from haptic_gym.envs.observation import (
    OBS_CONTACT,
    OBS_FORCE_NORMAL,
    OBS_HIGH,
    OBS_LOW,
    OBS_POS,
    OBS_SIZE,
)
from haptic_gym.loop import (
    DEFAULT_INTEGRATOR,
    DEFAULT_SUBSTEPS,
    LOOP_RATE,
    TS,
    HapticLoop,
    RunStats,
    check_loop_rate,
)
from haptic_gym.validation import (
    MAX_TRACE_TICKS,
    ConfigError,
    check_bool,
    check_choice,
    check_float,
    check_int,
    check_vector,
)
from haptic_gym.world.hand import HandImpedance
from haptic_gym.world.wall import PAPER_DAMPING, PAPER_STIFFNESS, Wall

__all__ = [
    "COST_TERMS",
    "DEFAULT_CONTROLLER",
    "MODE_TERMS",
    "REWARD_MODES",
    "REWARD_TERMS",
    "HapticWallEnv",
    "make_pc",
]

#: Default stabilizer: our prioritized-active-set (first on the leaderboard under both sensing
#: presets: no limit violation, no pull in the wall's frame; README, "The leaderboard").
DEFAULT_CONTROLLER = "prioritized-active-set"
#: Names of every reward term, in the order they are summed (``info["reward_<name>"]``; a term
#: that is not part of the chosen mode is reported as 0.0).
REWARD_TERMS = (
    "violation",
    "violation_ticks",
    "energy",
    "inversion",
    "oscillation",
    "contact",
    "anisotropy",
    "diversity",
    "hand_force",
)
#: The terms each reward mode uses (the others are 0 in that mode).
MODE_TERMS: dict[str, tuple[str, ...]] = {
    "adversarial": (
        "violation",
        "violation_ticks",
        "energy",
        "inversion",
        "oscillation",
        "hand_force",
    ),
    "anisotropic": ("contact", "anisotropy", "diversity", "hand_force"),
    "zero": (),
}
REWARD_MODES = tuple(MODE_TERMS)
#: Default weights of the reward terms (``reward_weights`` overrides them).
DEFAULT_REWARD_WEIGHTS: dict[str, float] = {
    "violation": 1.0,
    "violation_ticks": 1.0,
    "energy": 1.0,
    "inversion": 1.0,
    "oscillation": 1.0,
    "contact": 0.25,
    "anisotropy": 1.0,
    "diversity": 0.5,
    "hand_force": 1.0,
}
#: Names of the safety costs (``info["cost_<name>"]``), summed into ``info["cost"]``.
COST_TERMS = ("hand_force", "workspace", "divergence")
#: Force floor of the oscillation term's normalisation (N).
OSCILLATION_FORCE_FLOOR = 1.0
#: Joint-speed ratio (dominant / next) at which the anisotropy term saturates.
ANISOTROPY_RATIO = 3.0
#: Dominant joint speed at which the anisotropy term saturates (rad/s); the handle moves
#: slowly in contact on the active wall (the PCs' dissipation resists the hand), so this is low.
ANISOTROPY_SPEED = 0.2
#: Wall-plane distance from the recent mean contact point at which diversity saturates (m).
DIVERSITY_DISTANCE = 0.005
#: Time constant of that recent mean (exponential moving average, s).
DIVERSITY_TAU = 0.5


#: Options :meth:`HapticWallEnv.reset` understands.
RESET_OPTIONS = ("start_position", "target", "reset_noise")
#: Largest ``reset_noise`` (m): beyond it the start leaves the device's workspace.
MAX_RESET_NOISE = 0.05
#: Largest ``width`` / ``height`` of an ``"rgb_array"`` frame (pixels).
MAX_FRAME_PIXELS = 4096


def _positive_per_joint(name: str, value: object, unit: str) -> float | tuple[float, ...]:
    """One number > 0 or three (one per joint), checked."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        return check_float(name, value, lo=0.0, lo_open=True, unit=unit)
    a = check_vector(name, value, 3, unit=unit)
    if not np.all(a > 0.0):
        raise ConfigError(f"{name} must be > 0 {unit} on every joint, got {a.tolist()}")
    return tuple(a.tolist())


def _hand(value: object) -> HandImpedance | None:
    if value is None or isinstance(value, HandImpedance):
        return value
    if not isinstance(value, dict):
        raise ConfigError(f"hand must be a HandImpedance, a dict or None, got {value!r}")
    fields = ("mass", "stiffness", "damping")
    for k, v in value.items():
        if k not in fields:
            raise ConfigError(f"hand has no field {k!r}; fields are {', '.join(fields)}")
        check_float(f"hand[{k!r}]", v, lo=0.0)
    return HandImpedance(**{k: float(v) for k, v in value.items()})


def _reward_weights(value: object) -> dict[str, float]:
    weights = dict(DEFAULT_REWARD_WEIGHTS)
    if value is None:
        return weights
    if not isinstance(value, dict):
        raise ConfigError(f"reward_weights must be a dict of term: weight, got {value!r}")
    for k, v in value.items():
        if k not in weights:
            raise ConfigError(f"unknown reward term {k!r}; terms are {REWARD_TERMS}")
        weights[k] = check_float(f"reward_weights[{k!r}]", v)
    return weights


def _has_display() -> bool:
    import os

    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def make_pc(controller: Any, observer: str = "displacement", ts: float = TS):
    """A passivity controller from a registry name, an instance or ``None`` (= ``"none"``);
    a name is made for the loop period ``ts`` (s).

    Raises:
        ValueError: For an unknown name (the message lists the known ones).
    """
    from haptic_gym.passivity import PassivityController, make_controller

    if controller is None:
        controller = "none"
    if isinstance(controller, str):
        return make_controller(controller, ts=ts, observer=observer)
    if isinstance(controller, PassivityController) or (
        hasattr(controller, "step") and hasattr(controller, "reset")
    ):
        return controller
    raise ValueError(
        "controller must be a registry name, a PassivityController instance or None, "
        f"got {controller!r}"
    )


class HapticWallEnv(gym.Env):
    """An operator holds a 3-DoF Delta haptic device and touches a stiff virtual wall.

    The device (MuJoCo, three actuated base hinges, loops closed by equality constraints) runs
    a 5 kHz haptic loop (:class:`haptic_gym.loop.HapticLoop`): encoders, velocity estimate,
    closed-form FK and Jacobian, the wall force (``K = 20000 N/m``, ``b = 130 N·s/m``; by
    default ``active_wall=True``: the damping sign is flipped, as in the paper's experiments
    and every benchmark result), the passivity controller under test, saturation of the motors
    (FAULHABER 3890 CR through a 10:1 capstan: 2.24 N·m per joint), a zero-order hold and the
    physics (MuJoCo RK4, one step per 0.2 ms tick: converged, ``docs/env.md``). Sensing and
    actuation follow the ``sensing`` preset (``"ideal"`` by default). The operator's
    hand is a mass-spring-damper (0.5 kg, 300 N/m, 6.5 N·s/m) pulling the handle towards a
    hand target; the agent moves the target. Frames: base frame, ``z`` up, the device hangs
    below the base, home at ``(0, 0, -0.15) m``, the wall at ``wall_height`` (default
    ``-0.17 m``, 20 mm below home) pushing along ``+z``.

    **Action space** ``Box(-1, 1, (3,), float32)``: the hand target's velocity as a fraction
    of ``max_target_speed`` (default 1 m/s, so by default the action *is* the velocity in m/s),
    held over one operator step (``1/operator_rate`` s, i.e. ``5000/operator_rate`` ticks).
    Actions outside the box are clipped; a non-finite action or a wrong shape raises
    ``ValueError``. The target is kept inside a workspace box (x, y in ±0.06 m,
    z in ``[wall_height - 0.10, -0.11]`` m); the velocity is reduced so that it stays there.

    | index | action | unit |
    |---|---|---|
    | 0 | target velocity x | ``max_target_speed`` (m/s by default) |
    | 1 | target velocity y | ``max_target_speed`` |
    | 2 | target velocity z | ``max_target_speed`` |

    **Observation space** ``Box(float64, (13,))``, what an operator could perceive (the layout
    and bounds are :mod:`haptic_gym.envs.observation`'s, which the operators read):

    | index | observation | unit | bound |
    |---|---|---|---|
    | 0-2 | handle position x, y, z (encoders + FK, base frame) | m | ±0.5 |
    | 3-5 | handle velocity (``J·q̇`` of the loop's estimate) | m/s | ±20 |
    | 6-8 | force rendered on the operator, ``J⁻ᵀ τ_applied`` | N | ±500 |
    | 9-11 | hand target position | m | ±0.5 |
    | 12 | contact flag (handle below the wall surface) | 0/1 | [0, 1] |

    Values are clipped to the bounds (only a diverging run reaches them).

    **Reward**: every term is in ``info["reward_<term>"]`` for every mode (0.0 when the term is
    not part of the mode), and ``reward == sum(info["reward_<t>"] for t in REWARD_TERMS)``
    exactly (summed in that order). Weights ``w`` come from ``reward_weights`` (defaults in
    :data:`DEFAULT_REWARD_WEIGHTS`). Which terms a mode uses is :data:`MODE_TERMS`.

    ``reward_mode="adversarial"`` (default; for red-team operators that look for the motions
    that break the stabilizer), per operator step, all dimensionless except ``energy``:

    * ``violation``: ``w · mean over ticks of Σ_j max(0, |τ_cmd,j| - τ_max,j) / τ_max,j``
      (commanded torque beyond the motors' limits: how much);
    * ``violation_ticks``: ``w ·`` share of the step's ticks on which any joint's commanded
      torque exceeds its limit (how often);
    * ``energy``: ``w · 1000 · max(0, D(end) - D(start))`` with the passivity deficit
      ``D = max(0, -min over the episode's step ends of E_true)`` (J; ``E_true`` from the applied
      torques and the true joint displacement): the new net energy (mJ) the true port generated
      this step. Its episode sum is ``-1000 · min E_true`` (sampled at the operator rate), so
      returning energy a passive wall had stored (releasing a press, bouncing) pays nothing;
    * ``inversion``: ``w · share of ticks`` in contact whose commanded force pulls into the
      wall;
    * ``oscillation``: ``w · |ΔF_n| / (|F_n| + |F_n,prev| + 1 N)`` when in contact at both
      ends of the step, else 0: the normalised variation of the rendered normal force
      ``F_n = obs[8]`` (``J⁻ᵀ τ_applied`` along the wall normal ``+z``, N), sampled at the
      operator rate; in ``[0, 1)``;
    * ``hand_force``: ``-w · max(0, |F_hand| - hand_force_limit) / hand_force_limit``, a
      penalty (<= 0): the operator wins through its motion, not by pushing harder than a
      person.

    ``reward_mode="anisotropic"`` (diverse motions that keep contact while driving one joint
    much harder than the others, the condition of the paper's Experiment 1), with ``c`` the
    share of the step's ticks in contact:

    * ``contact``: ``w · c``;
    * ``anisotropy``: ``w · c · clip((r - 1) / (R - 1), 0, 1) · min(1, |q̇|₁ / q̇_ref)``, where
      ``|q̇|₁ >= |q̇|₂`` are the two fastest mean joint speeds over the step (encoder angle
      change / step duration, rad/s: the average filters the contact chatter),
      ``r = |q̇|₁ / |q̇|₂``, ``R = 3`` (:data:`ANISOTROPY_RATIO`) and ``q̇_ref = 0.2 rad/s``
      (:data:`ANISOTROPY_SPEED`);
    * ``diversity``: ``w · c · min(1, d / 5 mm)`` while in contact, ``d`` the wall-plane
      (x, y) distance (m) of the handle from an exponential moving average (time constant
      0.5 s) of its past contact positions: it pays for moving over the wall, not for
      settling;
    * ``hand_force``: the penalty above.

    ``reward_mode="zero"`` gives 0 (every term reported, all 0). The operator stays human-like
    in every mode: the action box bounds the hand-target speed, the hand is the passive
    impedance below, and ``cost_hand_force`` is reported as a cost as well.

    **Costs** (Safety-Gymnasium convention, ``info["cost"]`` their sum): ``cost_hand_force``,
    ``max(0, |F_hand| - hand_force_limit) · dt`` (N·s; the operator pushing harder than a
    person would, sampled at the operator rate); ``cost_workspace``, ``dt`` when the target
    velocity had to be cut at the workspace box (s); ``cost_divergence``, 1 on the step that
    diverged.

    **Episode end**: ``truncated`` after ``episode_seconds``; ``terminated`` only on divergence
    (a non-finite state, the device leaving its workspace, or any MuJoCo warning):
    ``info["diverged"] = True`` with ``info["diverged_reason"]``; never a crash or a silent
    reset.

    **Info** (every step): ``t`` (s), ``diverged``, ``energy_true`` (J, true port energy since
    reset, >= 0 while passive), ``energy_obs`` (J, the controller's observer), ``dissipated``
    (J, PC's predictions this step), ``penetration`` (m, last tick), ``max_penetration`` (m,
    this step, -inf without contact), ``contact_ticks``, ``violation_ticks``,
    ``inversion_ticks``, ``scaled_ticks`` (reference scaled into the box), ``hand_force``
    (N, 3), the reward terms and costs. With ``record_trace=True`` (or
    :class:`haptic_gym.wrappers.TraceRecorder`) ``env.unwrapped.loop.trace`` is the per-tick
    trace (keys in :data:`haptic_gym.loop.TRACE_FIELDS`).

    Args:
        controller: Passivity controller: a name of ``haptic_gym.passivity.list_controllers()``,
            ``"package.module:Class"``, an instance, or ``None`` (= ``"none"``).
        observer: ``"displacement"`` (default, sampled-data exact) or ``"power"``; used when
            ``controller`` is a name.
        port: ``"joint"`` (default: exact per-actuator limits) or ``"cartesian"``.
        active_wall: Flip the wall damping's sign (the paper's destabilizing wall; the
            default, as in every benchmark result). ``False`` renders the passive wall.
        wall_height: Wall surface height (m, base frame).
        wall_stiffness: ``K`` (N/m).
        wall_damping: ``b`` (N·s/m), >= 0 (the sign is set by ``active_wall``).
        wall_unilateral: The wall never pulls (force clamped at 0).
        tau_max: Nominal joint torque limits (N·m), one number or three.
        torque_scale: Per-joint factor on ``tau_max`` (the paper's Experiment 2:
            ``(1, 1/3, 1)``).
        operator_rate: Operator (agent) rate (Hz); must divide the loop rate exactly.
        loop_rate: Haptic loop rate (Hz), one of :data:`haptic_gym.loop.LOOP_RATES` (default
            5000; other rates are for update-rate studies such as ``haptic-gym zwidth
            --rate``). Below 5 kHz a tick runs ``substeps · 5000/loop_rate`` physics steps,
            so the physics step stays the converged ``0.2 ms / substeps``; at 10 kHz it is
            the 0.1 ms tick over ``substeps``. ``delay_ticks`` of ``sensing`` counts ticks.
        episode_seconds: Episode length (s); must be a whole number of operator steps.
        max_target_speed: Hand-target speed per unit action (m/s).
        hand: :class:`HandImpedance` or a dict of its fields (mass kg, stiffness N/m,
            damping N·s/m).
        hand_force_limit: Hand force above which ``cost_hand_force`` accrues (N).
        start_position: Handle start (m); ``None`` = home ``(0, 0, -0.15)``.
        reset_noise: Half-width of the uniform noise added to the start position (m), drawn
            from ``self.np_random``; the target starts on the handle.
        substeps: Physics substeps per 0.2 ms tick (default 1, from the convergence study).
        integrator: MuJoCo integrator (default ``"RK4"``, from the convergence study).
        sensing: Sensing and actuation: ``"ideal"`` (default: exact encoders, backward
            difference, no friction beyond the joints' damping, no amplifier lag or delay),
            ``"realistic"`` (encoder quantum, filtered velocity, Coulomb friction, amplifier
            lag, one tick of delay; :mod:`haptic_gym.device.options`), or a dict of
            overrides.
        reward_mode: ``"adversarial"``, ``"anisotropic"`` or ``"zero"``.
        reward_weights: Weights of the reward terms (dict, missing = the default in
            :data:`DEFAULT_REWARD_WEIGHTS`).
        record_trace: Record the per-tick trace of every episode.
        gravity_balanced: Device links gravity-compensated (default) or not.
        render_mode: ``None``, ``"rgb_array"`` (``mujoco.Renderer``, headless via EGL) or
            ``"human"`` (``mujoco.viewer``, needs a display).
        width: Image width for ``"rgb_array"`` (pixels).
        height: Image height for ``"rgb_array"`` (pixels).
    """

    # "human" needs a display (mujoco.viewer/GLFW aborts the process without one), so it is
    # only offered where one exists.
    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": (["human", "rgb_array"] if _has_display() else ["rgb_array"]),
        "render_fps": 50,
    }

    def __init__(
        self,
        controller: Any = DEFAULT_CONTROLLER,
        observer: str = "displacement",
        port: str = "joint",
        active_wall: bool = True,
        wall_height: float = -0.17,
        wall_stiffness: float = PAPER_STIFFNESS,
        wall_damping: float = PAPER_DAMPING,
        wall_unilateral: bool = True,
        tau_max: float | Sequence[float] = TAU_MAX,
        torque_scale: float | Sequence[float] = 1.0,
        operator_rate: float = 250.0,
        loop_rate: float = LOOP_RATE,
        episode_seconds: float = 4.0,
        max_target_speed: float = 1.0,
        hand: HandImpedance | dict | None = None,
        hand_force_limit: float = 40.0,
        start_position: Sequence[float] | None = None,
        reset_noise: float = 0.002,
        substeps: int = DEFAULT_SUBSTEPS,
        integrator: str = DEFAULT_INTEGRATOR,
        sensing: Any = "ideal",
        reward_mode: str = "adversarial",
        reward_weights: dict[str, float] | None = None,
        record_trace: bool = False,
        gravity_balanced: bool = True,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        super().__init__()
        # every value is checked here, before anything is built (haptic_gym.validation)
        from haptic_gym.passivity.observer import FORMS

        check_choice("observer", observer, FORMS)
        check_choice("port", port, ("joint", "cartesian"))
        active_wall = check_bool("active_wall", active_wall)
        wall_unilateral = check_bool("wall_unilateral", wall_unilateral)
        record_trace = check_bool("record_trace", record_trace)
        gravity_balanced = check_bool("gravity_balanced", gravity_balanced)
        wall_height = check_float("wall_height", wall_height, unit="m")
        wall_stiffness = check_float("wall_stiffness", wall_stiffness, lo=0.0, unit="N/m")
        wall_damping = check_float("wall_damping", wall_damping, lo=0.0, unit="N·s/m")
        tau_max = _positive_per_joint("tau_max", tau_max, "N·m")
        torque_scale = _positive_per_joint("torque_scale", torque_scale, "")
        operator_rate = check_float("operator_rate", operator_rate, lo=0.0, lo_open=True, unit="Hz")
        episode_seconds = check_float(
            "episode_seconds", episode_seconds, lo=0.0, lo_open=True, unit="s"
        )
        max_target_speed = check_float(
            "max_target_speed", max_target_speed, lo=0.0, lo_open=True, unit="m/s"
        )
        hand = _hand(hand)
        hand_force_limit = check_float(
            "hand_force_limit", hand_force_limit, lo=0.0, lo_open=True, unit="N"
        )
        if start_position is not None:
            start_position = tuple(check_vector("start_position", start_position, unit="m"))
        reset_noise = check_float("reset_noise", reset_noise, lo=0.0, hi=MAX_RESET_NOISE, unit="m")
        substeps = check_int("substeps", substeps, lo=1, hi=1000)
        integrator = check_choice("integrator", integrator, tuple(INTEGRATORS))
        sensing = device_options(sensing)  # refuses an unknown preset or option, naming it
        weights = _reward_weights(reward_weights)
        width = check_int("width", width, lo=1, hi=MAX_FRAME_PIXELS)
        height = check_int("height", height, lo=1, hi=MAX_FRAME_PIXELS)
        loop_rate = check_loop_rate(loop_rate)
        ts = TS if loop_rate == LOOP_RATE else 1.0 / loop_rate
        ratio = loop_rate / float(operator_rate) if operator_rate and operator_rate > 0 else 0.0
        if not (math.isfinite(ratio) and ratio >= 1.0 and abs(ratio - round(ratio)) < 1e-9):
            raise ValueError(
                f"operator_rate must divide the {loop_rate:g} Hz loop rate exactly (e.g. 50, "
                f"100, 125, 250, 500 Hz), got {operator_rate!r} Hz"
            )
        self.loop_rate = loop_rate
        self.ticks_per_step = round(ratio)
        self.operator_rate = loop_rate / self.ticks_per_step
        self.dt = self.ticks_per_step * ts
        n_steps = episode_seconds / self.dt
        if not (math.isfinite(n_steps) and n_steps >= 1 and abs(n_steps - round(n_steps)) < 1e-6):
            raise ValueError(
                f"episode_seconds must be a positive whole number of operator steps of "
                f"{self.dt} s, got {episode_seconds!r} s"
            )
        self.max_steps = round(n_steps)
        self.episode_seconds = self.max_steps * self.dt
        if record_trace and self.max_steps * self.ticks_per_step > MAX_TRACE_TICKS:
            raise ConfigError(
                f"episode_seconds must be at most {MAX_TRACE_TICKS / loop_rate:g} s with "
                f"record_trace=True (the trace is preallocated, at most {MAX_TRACE_TICKS} "
                f"ticks), got {episode_seconds!r} s"
            )
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got "
                f"{render_mode!r}" + ("" if _has_display() else " ('human' needs a display)")
            )
        self.reward_mode = reward_mode
        self.reward_weights = weights
        self._mode_terms = frozenset(MODE_TERMS[reward_mode])
        self.observer = observer
        self.max_target_speed = float(max_target_speed)
        self.hand_force_limit = float(hand_force_limit)
        self.reset_noise = float(reset_noise)
        self.record_trace = bool(record_trace)
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)

        wall = Wall(
            height=wall_height,
            stiffness=wall_stiffness,
            damping=wall_damping,
            active=active_wall,
            unilateral=wall_unilateral,
        )
        device = self._make_device(gravity_balanced)
        self.loop = HapticLoop(
            make_pc(controller, observer, ts),
            device=device,
            wall=wall,
            hand=hand,
            actuators=Actuators(tau_max, torque_scale),
            port=port,
            substeps=substeps * max(1, round(LOOP_RATE / loop_rate)),
            integrator=integrator,
            sensing=sensing,
            rate=loop_rate,
        )
        home = device.home
        self.start_position = (
            tuple(float(v) for v in start_position) if start_position is not None else home
        )
        self._check_start(device, self.start_position)
        self.target_low, self.target_high = self._target_bounds(wall)
        self._target_box = (tuple(self.target_low.tolist()), tuple(self.target_high.tolist()))

        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        lo, hi = OBS_LOW.copy(), OBS_HIGH.copy()
        self.observation_space = spaces.Box(lo, hi, dtype=np.float64)
        self._obs_low, self._obs_high = lo, hi
        self._obs_bounds = tuple(zip(lo.tolist(), hi.tolist(), strict=True))
        self._reward_keys = tuple((f"reward_{k}", k) for k in REWARD_TERMS)
        self._steps = 0
        self._last_obs = (0.0,) * OBS_SIZE
        self._prev_fn = 0.0
        self._prev_contact = False
        self._xy_mean: np.ndarray | None = None
        self._energy_floor = 0.0
        self._renderer = None
        self._viewer = None

    # ------------------------------------------------------------------ device hooks
    def _make_device(self, gravity_balanced: bool) -> DeltaDevice:
        """The MuJoCo device the loop drives (``HapticSlider-v0`` overrides it)."""
        return DeltaDevice(gravity_balanced=gravity_balanced)

    def _check_start(self, device: DeltaDevice, start: tuple[float, ...]) -> None:
        """Refuse a start the device cannot reach (``KinematicsError`` from the IK)."""
        device.kin.ik(*start)

    def _target_bounds(self, wall: Wall) -> tuple[np.ndarray, np.ndarray]:
        """The hand target's workspace box (m): lower and upper corners."""
        return np.array([-0.06, -0.06, wall.height - 0.10]), np.array([0.06, 0.06, -0.11])

    # ------------------------------------------------------------------ controller
    @property
    def controller(self):
        """The passivity controller in the loop."""
        return self.loop.pc

    def set_controller(self, controller: Any, observer: str | None = None) -> None:
        """Swap the passivity controller (name, instance or ``None``); it acts from the next tick
        (call :meth:`reset` for a clean start: observer energy 0 J)."""
        self.loop.set_controller(make_pc(controller, observer or self.observer, self.loop.ts))

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode.

        Options:
            ``start_position`` (m, 3): handle start, overrides the constructor's;
            ``target`` (m, 3): initial hand target (default: the handle);
            ``reset_noise`` (m, in ``[0, 0.05]``): overrides the constructor's for this reset.

        Raises:
            ValueError: (``ConfigError``) for an unknown option, a non-finite or wrongly
                shaped position, or a noise outside ``[0, 0.05]`` m, before anything is reset;
                ``KinematicsError`` for a start the device cannot reach.
        """
        if options is not None and not isinstance(options, dict):
            raise ConfigError(f"options must be a dict or None, got {options!r}")
        options = options or {}
        for k in options:
            if k not in RESET_OPTIONS:
                raise ConfigError(
                    f"unknown reset option {k!r}; options are {', '.join(RESET_OPTIONS)}"
                )
        start = (
            check_vector("start_position", options["start_position"], unit="m")
            if options.get("start_position") is not None
            else np.asarray(self.start_position, dtype=np.float64)
        )
        target = options.get("target")
        if target is not None:
            target = check_vector("target", target, unit="m")
        noise = self.reset_noise
        if options.get("reset_noise") is not None:
            noise = check_float(
                "reset_noise", options["reset_noise"], lo=0.0, hi=MAX_RESET_NOISE, unit="m"
            )
        super().reset(seed=seed)
        if noise > 0.0:
            start = start + self.np_random.uniform(-noise, noise, 3)
        target = start if target is None else target
        target = np.clip(target, self.target_low, self.target_high)
        self.loop.reset(tuple(start.tolist()), tuple(target.tolist()))
        if self.record_trace:
            self.loop.enable_trace(self.max_steps * self.ticks_per_step)
        self._steps = 0
        obs = self._observation()
        self._prev_fn = float(obs[OBS_FORCE_NORMAL])
        self._prev_contact = bool(obs[OBS_CONTACT] > 0.5)
        self._xy_mean = None
        self._energy_floor = 0.0
        info = {"t": 0.0, "diverged": False, "energy_true": 0.0, "energy_obs": self.loop.pc.energy}
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold the target velocity ``action · max_target_speed`` for one operator step."""
        if type(action) is np.ndarray and action.shape == (3,):
            a0, a1, a2 = action.tolist()
        else:
            try:
                arr = np.asarray(action, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"action must be 3 numbers, got {action!r}") from exc
            if arr.shape != (3,):
                raise ValueError(f"action must have shape (3,), got shape {arr.shape}")
            a0, a1, a2 = arr.tolist()
        chk = a0 + a1 + a2
        if chk - chk != 0.0:
            raise ValueError(f"action must be finite, got {[a0, a1, a2]}")
        loop = self.loop
        if loop.diverged:
            raise RuntimeError("the episode diverged (terminated=True was returned); call reset()")
        # the target velocity, cut where the target would leave the workspace box (floats:
        # this runs at the operator rate and numpy calls on 3-vectors cost microseconds each)
        ms, dt = self.max_target_speed, self.dt
        lo, hi = self._target_box
        t = loop.target
        v_ok = []
        clipped = False
        for j, aj in enumerate((a0, a1, a2)):
            vj = min(max(aj, -1.0), 1.0) * ms
            end = min(max(t[j] + vj * dt, lo[j]), hi[j])
            vk = (end - t[j]) / dt
            clipped = clipped or abs(vk - vj) > 1e-12
            v_ok.append(vk)
        loop.set_target_velocity(v_ok)
        q0 = loop.encoder_angles
        run = loop.run(self.ticks_per_step)
        self._steps += 1
        n = max(run.ticks, 1)
        diverged = loop.diverged

        f_hand = self._hand_force()
        fmag = math.sqrt(f_hand[0] ** 2 + f_hand[1] ** 2 + f_hand[2] ** 2)
        if not math.isfinite(fmag):
            fmag = 0.0
        obs = self._observation()
        terms = self._reward_terms(q0, run, n, fmag, obs)
        reward = 0
        for k in REWARD_TERMS:
            reward += terms[k]

        c_hand = max(0.0, fmag - self.hand_force_limit) * self.dt
        c_ws = self.dt if clipped else 0.0
        c_div = 1.0 if diverged else 0.0
        cost = c_hand + c_ws + c_div

        terminated = diverged
        truncated = (not terminated) and self._steps >= self.max_steps
        info = {
            "t": loop.tick * loop.ts,
            "diverged": diverged,
            "diverged_reason": loop.diverged_reason,
            "energy_true": loop.energy_true,
            "energy_obs": loop.pc.energy,
            "dissipated": run.dissipated,
            "penetration": loop.last_penetration,
            "max_penetration": run.max_penetration,
            "contact_ticks": run.contact_ticks,
            "violation_ticks": run.violation_ticks,
            "inversion_ticks": run.inversion_ticks,
            "scaled_ticks": run.scaled_ticks,
            "hand_force": f_hand,
        }
        for key, k in self._reward_keys:
            info[key] = terms[k]
        info["cost_hand_force"] = c_hand
        info["cost_workspace"] = c_ws
        info["cost_divergence"] = c_div
        info["cost"] = cost
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), terminated, truncated, info

    # ------------------------------------------------------------------ reward
    def _reward_terms(
        self,
        q0: Sequence[float],
        run: RunStats,
        n: int,
        hand_force: float,
        obs: np.ndarray,
    ) -> dict[str, float]:
        """The weighted reward terms of the step just run (see the class docstring).

        Args:
            q0: Encoder joint angles at the start of the step (rad).
            run: What the step's ticks did.
            n: Ticks run this step (>= 1).
            hand_force: Magnitude of the hand's force on the handle (N).
            obs: The observation after the step.
        """
        loop, w, on = self.loop, self.reward_weights, self._mode_terms
        t = dict.fromkeys(REWARD_TERMS, 0.0)
        contact = obs[OBS_CONTACT] > 0.5
        fn = float(obs[OBS_FORCE_NORMAL])
        if "violation" in on:
            t["violation"] = w["violation"] * (run.excess / (n * loop.ts))
        e1 = loop.energy_true
        if "violation_ticks" in on:
            t["violation_ticks"] = w["violation_ticks"] * (run.violation_ticks / n)
        if "energy" in on and math.isfinite(e1) and e1 < self._energy_floor:
            t["energy"] = w["energy"] * 1000.0 * (self._energy_floor - e1)
        if math.isfinite(e1):
            self._energy_floor = min(self._energy_floor, e1)
        if "inversion" in on:
            t["inversion"] = w["inversion"] * (run.inversion_ticks / n)
        if "oscillation" in on and contact and self._prev_contact:
            den = abs(fn) + abs(self._prev_fn) + OSCILLATION_FORCE_FLOOR
            t["oscillation"] = w["oscillation"] * abs(fn - self._prev_fn) / den
        share = run.contact_ticks / n
        if "contact" in on:
            t["contact"] = w["contact"] * share
        if "anisotropy" in on and share > 0.0:
            dt = n * loop.ts
            qd = sorted(
                (abs(b - a) / dt for a, b in zip(q0, loop.encoder_angles, strict=True)),
                reverse=True,
            )
            if math.isfinite(qd[0]) and qd[0] > 0.0:
                ratio = qd[0] / max(qd[1], 1e-9)
                grade = min(max((ratio - 1.0) / (ANISOTROPY_RATIO - 1.0), 0.0), 1.0)
                t["anisotropy"] = (
                    w["anisotropy"] * share * grade * min(1.0, qd[0] / ANISOTROPY_SPEED)
                )
        if "diversity" in on and contact:
            xy = obs[OBS_POS][:2]
            if self._xy_mean is None:
                self._xy_mean = xy.copy()
            d = float(np.hypot(*(xy - self._xy_mean)))
            t["diversity"] = w["diversity"] * share * min(1.0, d / DIVERSITY_DISTANCE)
            a = self.dt / DIVERSITY_TAU
            self._xy_mean = (1.0 - a) * self._xy_mean + a * xy
        if "hand_force" in on and hand_force > self.hand_force_limit:
            t["hand_force"] = (
                -w["hand_force"] * (hand_force - self.hand_force_limit) / self.hand_force_limit
            )
        self._prev_fn = fn
        self._prev_contact = bool(contact)
        return t

    # ------------------------------------------------------------------ helpers
    def _observation(self) -> np.ndarray:
        """The observation from what the loop's last tick perceived (no re-derivation)."""
        loop = self.loop
        contact = 1.0 if loop.last_penetration > 0.0 else 0.0
        vals = (*loop.last_x, *loop.last_xdot, *loop.last_force, *loop.target, contact)
        total = sum(vals)
        if total - total != 0.0:  # a non-finite entry (a diverged tick): the last good one
            return np.array(self._last_obs)
        # clipped to the observation space in floats (numpy's clip on 13 entries costs more)
        vals = tuple(
            lo if v < lo else (hi if v > hi else v)
            for v, (lo, hi) in zip(vals, self._obs_bounds, strict=True)
        )
        self._last_obs = vals
        return np.array(vals)

    def _hand_force(self) -> np.ndarray:
        """Force of the hand on the handle (N) from MuJoCo's true handle state."""
        loop = self.loop
        dev = loop.device
        qpos, qvel = dev.data.qpos.item, dev.data.qvel.item
        k, b = loop.hand.stiffness, loop.hand.damping
        t, tv, home = loop.target, loop.target_velocity, dev.home
        qa, da = dev.qadr_slide, dev.dadr_slide
        return np.array(
            (
                k * (t[0] - (home[0] + qpos(qa[0]))) + b * (tv[0] - qvel(da[0])),
                k * (t[1] - (home[1] + qpos(qa[1]))) + b * (tv[1] - qvel(da[1])),
                k * (t[2] - (home[2] + qpos(qa[2]))) + b * (tv[2] - qvel(da[2])),
            )
        )

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """An RGB frame (``"rgb_array"``, uint8 H×W×3) or a viewer sync (``"human"``).

        The frame is the ``front`` camera's view of the current state, drawn from a render-only
        copy of the positions (:class:`~haptic_gym.envs.rendering.FrameRenderer`): rendering
        never changes the episode's numbers. At the default 480×480 (and any frame at least as
        wide as it is tall) it shows the whole device and the wall plate for every handle
        position of the target box.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode=...")
            return None
        dev = self.loop.device
        if self.render_mode == "rgb_array":
            from haptic_gym.envs.rendering import FrameRenderer

            if self._renderer is None:
                self._renderer = FrameRenderer(dev.model, self.width, self.height)
            return self._renderer.render(dev.data)
        if self._viewer is None:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(dev.model, dev.data)
        self._viewer.sync()
        return None

    def close(self) -> None:
        """Release the renderer / viewer (safe to call twice)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_renderer"] = None
        state["_viewer"] = None
        return state
