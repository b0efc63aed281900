"""The passivity-controller interface every PC in the library implements."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import ClassVar

import numpy as np

from haptic_gym.passivity import kernels
from haptic_gym.passivity.kernels import (
    DIRECTION_EPS,
    FORCE_CEILING,
    MAX_MAGNITUDE,
    OUT_SIZE,
    P_DX_FROM_V,
    STATE_SIZE,
    VV_REST,
)
from haptic_gym.passivity.observer import EnergyObserver
from haptic_gym.passivity.result import Dissipation, OutView

__all__ = [
    "DIRECTION_EPS",
    "FORCE_CEILING",
    "KEEP",
    "MAX_MAGNITUDE",
    "SYMMETRY_RTOL",
    "VV_REST",
    "PassivityController",
    "check_energy",
    "check_inputs",
]

_MAX_SQ = MAX_MAGNITUDE * MAX_MAGNITUDE
_ND = np.ndarray

#: Default of :meth:`PassivityController.set_geometry`'s ``inertia``: keep what was set before.
KEEP = object()

#: Relative asymmetry ``max|M - Mᵀ| / max|M|`` above which an inertia is refused as not symmetric.
SYMMETRY_RTOL = 1e-9


_pc_step = kernels.pc_step_checked


def _as_vector(name: str, x: object, bounded: bool = False) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 1-D array of numbers, got {x!r}") from exc
    if a.ndim != 1 or a.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name} must be finite, got {name}[{i}] = {float(a[i])!r}")
    big = np.abs(a) > MAX_MAGNITUDE
    if bounded and big.any():
        i = int(np.flatnonzero(big)[0])
        raise ValueError(
            f"{name} entries must be at most {MAX_MAGNITUDE:g} in magnitude "
            f"(haptic_gym.passivity.base.MAX_MAGNITUDE), got {name}[{i}] = {float(a[i])!r}"
        )
    return a


def check_energy(energy: object) -> float:
    """An observer energy (J) as a finite float.

    Raises:
        ValueError: for a boolean, a non-number or a non-finite value.
    """
    try:
        if isinstance(energy, (bool, np.bool_, str, bytes)):
            raise TypeError
        e = float(energy)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"energy must be a number of joules, got {energy!r}") from exc
    if not math.isfinite(e):
        raise ValueError(f"energy must be finite, got {e!r} J")
    return e


def check_inputs(
    f_ref: object, v: object, energy: object, f_max: object
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Validate one tick's PC inputs and return them as float64 arrays.

    Raises:
        ValueError: naming the bad value: non-finite entries or entries beyond
            :data:`MAX_MAGNITUDE`, shapes that differ, a non-finite energy, or a limit
            ``f_max_i <= 0``.
    """
    f = _as_vector("f_ref", f_ref, bounded=True)
    vv = _as_vector("v", v, bounded=True)
    m = _as_vector("f_max", f_max, bounded=True)
    if not (f.shape == vv.shape == m.shape):
        raise ValueError(
            f"f_ref, v and f_max must have the same shape, got {f.shape}, {vv.shape}, {m.shape}"
        )
    e = check_energy(energy)
    low = m <= 0.0
    if low.any():
        i = int(np.flatnonzero(low)[0])
        raise ValueError(f"f_max must be > 0 on every axis, got f_max[{i}] = {float(m[i])!r}")
    return f, vv, e, m


class PassivityController:
    """Base class of a passivity controller (PC).

    A PC maps one tick's reference ``f_ref`` (the force the virtual environment asks the device to
    render on the operator), the velocity ``v`` in the same coordinates, the observer energy and
    the per-axis limit ``f_max`` to a command ``f_cmd = f_ref + d`` that dissipates
    ``-Ts·d·v >= 0``. Coordinates are the port's: joint torques and joint rates, or Cartesian
    forces and velocities; the PC never needs to know which.

    A built-in PC's arithmetic is written once, as a function in
    :mod:`haptic_gym.passivity.kernels` (numba-compiled when numba is installed, plain Python
    otherwise) that its class names in ``kernel``; ``step`` and ``dissipate`` on three axes run
    it. ``_kn`` (any number of axes, numpy) is the reference it is tested against. A plug-in
    implements ``_kn``, and optionally ``_k3`` (three axes, plain floats, its ``step``'s fast
    path) and ``compiled_kernel`` (a plain function numba compiles into the compiled tick); all
    are only called with ``energy < 0``.

    Args:
        ts: Sample time of the loop (s).
        observer: Observer form used by ``step``: ``"displacement"`` (default) or ``"power"``.
    """

    name: ClassVar[str] = ""
    #: One line for listings: what it does and where it comes from.
    summary: ClassVar[str] = ""
    #: True when the PC reads the port geometry: the loop then calls :meth:`set_geometry`
    #: before ``step`` (PCs that ignore it leave this False and the loop skips the call).
    uses_geometry: ClassVar[bool] = False
    #: The name of this class's compiled form in :data:`haptic_gym.passivity.kernels.PC_IDS`
    #: (declared by the class itself: a subclass, which may override the arithmetic, does not
    #: inherit it).
    kernel: ClassVar[str | None] = None
    #: A plug-in's decision as a plain function of floats, ``(ts, f0, f1, f2, v0, v1, v2, e,
    #: m0, m1, m2) -> (c0, c1, c2, dissipated, alpha, alpha_o)``: the built-ins' own form
    #: (seconds, N or N·m, m/s or rad/s, J; called only with ``e < 0``). haptic_gym compiles it
    #: with numba and runs it inside the compiled tick
    #: (:func:`haptic_gym.passivity.kernels.plugin_step`); ``_kn`` stays the reference and
    #: ``step``'s form. Declared by the class itself, as ``kernel``; ignored when the PC
    #: ``uses_geometry``. Behind the leaderboard's process boundary the plug-in runs in its own
    #: process and this is not used (compiled code in the scorer's process is trusted code).
    compiled_kernel: ClassVar[Callable[..., tuple] | None] = None

    def __init__(self, ts: float = 2e-4, observer: str = "displacement") -> None:
        if isinstance(ts, (bool, np.bool_)):  # True would pass as 1.0 s
            raise ValueError(f"ts must be a finite sample time > 0 s, got {ts!r}")
        #: ``[energy (J), f_held (3)]``: the observer's energy and the last 3-D command, the
        #: state the compiled step reads and writes (the observer keeps its energy here).
        self._kstate = np.zeros(STATE_SIZE)
        self._kout = np.zeros(OUT_SIZE)
        self._observer = EnergyObserver(ts, observer, store=self._kstate)
        self.ts = self._observer.ts
        self._held: np.ndarray | None = None
        self._fast_views()
        #: Pull direction ``g`` (port coordinates) or None: then ``g = f_ref``.
        self._pull: np.ndarray | None = None
        #: Port inertia: an (n, n) matrix, a scalar (``m·I``) or None (the PC's fallback).
        self._inertia: np.ndarray | float | None = None
        #: ``Ts/H`` of a PC that drains its reservoir over a horizon ``H`` (:meth:`demand_energy`);
        #: 0.0: the plain demand ``-E``, acting only when ``E < 0``.
        self._drain = 0.0

    def _fast_views(self) -> None:
        """The compiled step's views onto the state (rebuilt after unpickling: views do not
        survive a pickle) and its parameters (built on the first ``step``)."""
        self._kheld = self._kstate[1:4]
        self._kzero = np.zeros(3)
        self._res = self._kres = OutView(self._kout)
        self._kp: np.ndarray | bool | None = None  # params; False: no compiled form
        self._kid = -1
        self._dxv = False

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for k in ("_kheld", "_kzero", "_kp", "_kid", "_dxv", "_kres"):
            state.pop(k, None)
        return state

    def __setstate__(self, state: dict) -> None:
        res = state["_res"]
        self.__dict__.update(state)
        self._fast_views()
        if res.f_cmd.shape != (3,):
            self._res = res

    @property
    def observer(self) -> EnergyObserver:
        """The energy observer (:class:`~haptic_gym.passivity.observer.EnergyObserver`)."""
        return self._observer

    @observer.setter
    def observer(self, obs: EnergyObserver) -> None:
        self._observer = obs
        self._kp = None  # the compiled step reads the observer's energy from _kstate only

    # ------------------------------------------------------------------ state
    @property
    def energy(self) -> float:
        """Energy booked by the observer so far (J)."""
        return self._observer.energy

    def reset(self, energy: float = 0.0) -> None:
        """Start a new episode: observer energy ``energy`` J, no force held.

        Raises:
            ValueError: for a non-finite or non-numeric energy (NaN would disable the PC:
                ``NaN < 0`` is false on every tick).
        """
        e = check_energy(energy)
        self._observer.reset(e)
        self._held = None
        self._kheld[:] = 0.0
        self._kp = None  # parameters are read again at the next step

    # ------------------------------------------------------------------ geometry
    def set_geometry(self, pull_dir: object, inertia: object = KEEP) -> None:
        """Hand the PC this tick's port geometry (optional; read by PCs with ``uses_geometry``).

        Both values are copied into buffers the controller keeps (no array data is allocated
        while the dimension stays the same), so the caller may reuse its arrays.

        Args:
            pull_dir: The vector ``g`` (port coordinates) the command must not pull against:
                ``g·f_cmd >= 0`` whenever ``g·f_ref >= 0``. In the joint port,
                ``g = J⁻¹ f_wall`` (so ``g·τ = f_wall·(J⁻ᵀ τ)``, the Cartesian force's
                component along the rendered force); in the Cartesian port ``g = f_ref``. Only
                its direction matters; ``None`` means ``g = f_ref`` (the in-port no-pull).
            inertia: The port's inertia: an ``(n, n)`` symmetric positive-definite matrix
                (kg·m² in the joint port, kg in the Cartesian port), or a scalar ``m`` for
                ``m·I``; ``None`` clears it (the PC's documented fallback); omitted, the
                previous value is kept (so the loop can refresh it at a lower rate).

        Raises:
            ValueError: naming the bad value: a non-finite or non-1-D ``pull_dir``, an inertia
                that is not finite, square, symmetric and positive definite, or a scalar <= 0.
        """
        if pull_dir is None:
            self._pull = None
        else:
            buf = self._pull
            if (
                buf is not None
                and type(pull_dir) is np.ndarray
                and pull_dir.shape == buf.shape
                and pull_dir.dtype == np.float64
            ):
                if sum(pull_dir.tolist()) * 0.0 != 0.0:  # inf or nan somewhere (or overflow)
                    _as_vector("pull_dir", pull_dir)  # raises, naming the entry
                np.copyto(buf, pull_dir)
            else:
                self._pull = _as_vector("pull_dir", pull_dir).copy()
        changed = inertia is not KEEP
        if changed:
            self._inertia = self._checked_inertia(inertia)
        self._geometry_changed(changed)
        kp = self._kp
        if kp is not None and kp is not False and not kernels.geometry_into(self, kp):
            self._kp = False  # geometry the compiled form cannot take: the general path

    def _checked_inertia(self, inertia: object) -> np.ndarray | float | None:
        """The inertia to store: None, a float, or the kept buffer holding a validated copy."""
        if inertia is None:
            return None
        if isinstance(inertia, (int, float)) and not isinstance(inertia, bool):
            if not (math.isfinite(inertia) and inertia > 0.0):
                raise ValueError(
                    f"inertia must be a finite scalar > 0 or a matrix, got {inertia!r}"
                )
            return float(inertia)
        try:
            a = np.asarray(inertia, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"inertia must be a number or an (n, n) matrix, got {inertia!r}"
            ) from exc
        if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] == 0:
            raise ValueError(f"inertia must be a square (n, n) matrix, got shape {a.shape}")
        if a.shape[0] == 3:  # floats: no temporary arrays on the per-tick path
            m00, m01, m02, m10, m11, m12, m20, m21, m22 = a.ravel().tolist()
            finite = (m00 + m01 + m02 + m10 + m11 + m12 + m20 + m21 + m22) * 0.0 == 0.0
            top = max(abs(m00), abs(m11), abs(m22), abs(m01), abs(m02), abs(m12))
            asym = max(abs(m01 - m10), abs(m02 - m20), abs(m12 - m21))
            det = m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20)
            det += m02 * (m10 * m21 - m11 * m20)
            spd = m00 > 0.0 and m00 * m11 - m01 * m10 > 0.0 and det > 0.0  # Sylvester
        else:
            finite = bool(np.isfinite(a).all())
            top = float(np.max(np.abs(a))) if finite else math.inf
            asym = float(np.max(np.abs(a - a.T))) if finite else 0.0
            spd = finite
            if finite:
                try:
                    np.linalg.cholesky(a)
                except np.linalg.LinAlgError:
                    spd = False
        if not finite:
            raise ValueError(f"inertia must be finite, got {a.tolist()!r}")
        if asym > SYMMETRY_RTOL * top:
            raise ValueError(f"inertia must be symmetric, got {a.tolist()!r}")
        if not spd:
            raise ValueError(f"inertia must be positive definite, got {a.tolist()!r}")
        buf = self._inertia
        if not (isinstance(buf, np.ndarray) and buf.shape == a.shape):
            buf = np.empty(a.shape)
        np.copyto(buf, a)
        return buf

    def _geometry_changed(self, inertia_changed: bool) -> None:
        """Called after :meth:`set_geometry` stored new values; PCs derive what they need.

        Args:
            inertia_changed: Whether the call set (or cleared) the inertia too.
        """

    # ------------------------------------------------------------------ pure
    def dissipate(
        self, f_ref: np.ndarray, v: np.ndarray, energy: float, f_max: np.ndarray
    ) -> Dissipation:
        """Decide one tick's command without touching any state.

        Args:
            f_ref: Reference force the environment asks for (N or N·m), shape ``(n,)``.
            v: Device velocity in the same coordinates (m/s or rad/s), shape ``(n,)``.
            energy: Observer energy (J); the PC acts only when it is negative.
            f_max: Per-axis limit of the command (N or N·m), shape ``(n,)``, every entry > 0.

        Returns:
            A new :class:`Dissipation`.

        Raises:
            ValueError: on non-finite values, shapes that differ or a limit ``<= 0``.
        """
        f, vv, e, m = check_inputs(f_ref, v, energy, f_max)
        if e >= 0.0:
            return Dissipation(f.copy(), e)
        if f.shape[0] == 3:
            kp = self._fast_params()
            if kp is not False:
                out = np.zeros(OUT_SIZE)
                kernels.pc_dissipate(self._kid, kp, f, vv, e, m, out)
                c0, c1, c2, _, diss, a, ao = out.tolist()
                return Dissipation(out[:3].copy(), e, diss, a, ao)
            k3 = getattr(self, "_k3", None)
            if k3 is not None:  # a plug-in's three-axis form
                f0, f1, f2 = f.tolist()
                v0, v1, v2 = vv.tolist()
                m0, m1, m2 = m.tolist()
                c0, c1, c2, diss, a, ao = k3(f0, f1, f2, v0, v1, v2, e, m0, m1, m2)
                return Dissipation(np.array([c0, c1, c2]), e, diss, a, ao)
        c, diss, a, ao = self._kn(f, vv, e, m)
        return Dissipation(c, e, diss, a, ao)

    def _fast_params(self) -> np.ndarray | bool:
        """The compiled form's parameters for this PC's own ``step`` (built once, and again
        after a reset or a new observer), or False when its class declares no compiled form
        (a plug-in, a subclass) or it holds what the compiled form cannot take."""
        kp = self._kp
        if kp is None:
            spec = kernels.kernel_spec(self, dx_from_v=self._dxv)
            if spec is None:
                kp = False
            else:
                self._kid, kp = spec[0], spec[1]
            self._kp = kp
        return kp

    def _kernel_cap(self) -> float:
        """The one scalar the compiled form reads (a damping cap, port units): none here."""
        return math.inf

    def _take_out(self, out: np.ndarray) -> None:
        """Set the reused :class:`Dissipation` from a compiled step's ``out``."""
        self._res = self._kres
        self._kout[:] = out[:OUT_SIZE]

    def _kn(
        self, f: np.ndarray, v: np.ndarray, e: float, m: np.ndarray
    ) -> tuple[np.ndarray, float, float, float]:
        raise NotImplementedError

    # ------------------------------------------------------------------ per tick
    def demand_energy(self, energy: float, f_ref: np.ndarray, v: np.ndarray) -> float:
        """The energy :meth:`step` hands :meth:`dissipate` this tick (J): negative to act.

        ``energy`` itself for a plain PC (it acts only when the observer's energy is negative).
        A PC with a horizon ``H`` (``_drain = Ts/H``, e.g. ``prioritized-active-set``) asks for
        ``D = Ts·max(0, f_ref·v) - E·Ts/H`` when ``E > 0`` and ``D = Ts·max(0, f_ref·v) - E``
        otherwise, and returns ``-D``: the next tick's energy, predicted with this tick's
        reference, stays at or above ``(1 - Ts/H)·E`` (at or above zero once ``E <= 0``).

        Args:
            energy: The observer's energy after this tick's work (J).
            f_ref: This tick's reference (N or N·m).
            v: This tick's velocity (m/s or rad/s).
        """
        dr = self._drain
        if not dr:
            return float(energy)
        out = self.ts * float(np.dot(f_ref, v))
        return (energy * dr if energy > 0.0 else energy) - (out if out > 0.0 else 0.0)

    def step(
        self,
        f_ref: np.ndarray,
        v: np.ndarray,
        f_max: np.ndarray,
        dx: np.ndarray | None = None,
        f_held: np.ndarray | None = None,
    ) -> Dissipation:
        """Run one tick: observe, then dissipate.

        Args:
            f_ref: Reference force of this tick (N or N·m), shape ``(n,)``.
            v: Velocity of this tick (m/s or rad/s), shape ``(n,)``.
            f_max: Per-axis command limit (N or N·m), shape ``(n,)``, entries > 0.
            dx: Displacement since the last tick (m or rad), displacement form only;
                ``Ts·v`` when omitted (exact for a backward-difference velocity).
            f_held: Force actually held over the last tick, after any saturation, displacement
                form only; the previous ``f_cmd`` when omitted.

        Returns:
            This controller's :class:`Dissipation`, overwritten by the next call.
        """
        kp = self._kp
        if kp is None:
            kp = self._fast_params()
        if (
            kp is not False
            and type(f_ref) is _ND
            and type(v) is _ND
            and type(f_max) is _ND
            and self._held is None
        ):
            if dx is None:
                if not self._dxv:
                    kp[P_DX_FROM_V] = 1.0  # type: ignore[index]
                    self._dxv = True
                dx = self._kzero
            elif self._dxv:
                kp[P_DX_FROM_V] = 0.0  # type: ignore[index]
                self._dxv = False
            if f_held is None:
                f_held = self._kheld
            if type(dx) is _ND and type(f_held) is _ND:
                try:
                    status = _pc_step(
                        self._kid, kp, self._kstate, f_ref, v, f_max, dx, f_held, self._kout
                    )
                except Exception:  # an array numba cannot type (2-D, another dtype): below
                    status = -1
                if status == 0:
                    self._res = res = self._kres
                    return res
            if dx is self._kzero:
                dx = None
            if f_held is self._kheld:
                f_held = None
        if kp is False:
            return self._step_floats(f_ref, v, f_max, dx, f_held)
        return self._step_general(f_ref, v, f_max, dx, f_held)

    def _step_floats(self, f_ref, v, f_max, dx, f_held) -> Dissipation:
        """One 3-D tick in plain floats, for a PC without a compiled form (a plug-in)."""
        try:
            if self._res.f_cmd.shape[0] != 3:
                raise ValueError  # the last call had another dimension: rebuild there
            f0, f1, f2 = f_ref.tolist()  # type: ignore[union-attr]
            v0, v1, v2 = v.tolist()  # type: ignore[union-attr]
            m0, m1, m2 = f_max.tolist()  # type: ignore[union-attr]
            obs = self._observer
            if obs.power:
                w = obs.ts * (f0 * v0 + f1 * v1 + f2 * v2)
            else:
                if f_held is None:
                    h0, h1, h2 = self._kheld.tolist()
                else:
                    h0, h1, h2 = f_held.tolist()
                if dx is None:
                    w = obs.ts * (h0 * v0 + h1 * v1 + h2 * v2)
                else:
                    d0, d1, d2 = dx.tolist()
                    w = h0 * d0 + h1 * d1 + h2 * d2
            # one sum of squares: false for NaN, and above _MAX_SQ for inf or any entry beyond
            # MAX_MAGNITUDE (an in-range vector whose norm exceeds it takes the general path)
            q = (
                f0 * f0 + f1 * f1 + f2 * f2 + v0 * v0 + v1 * v1 + v2 * v2
                + m0 * m0 + m1 * m1 + m2 * m2
            )  # fmt: skip
            if not q <= _MAX_SQ or w - w != 0.0 or not (m0 > 0.0 and m1 > 0.0 and m2 > 0.0):
                raise ValueError  # the general path names the bad value
        except (AttributeError, TypeError, ValueError):
            return self._step_general(f_ref, v, f_max, dx, f_held)
        e = obs.energy - w
        obs.energy = e
        ea = e
        dr = self._drain
        if dr:  # demand_energy, in floats
            out = obs.ts * (f0 * v0 + f1 * v1 + f2 * v2)
            ea = (e * dr if e > 0.0 else e) - (out if out > 0.0 else 0.0)
        if ea < 0.0:
            c0, c1, c2, diss, a, ao = self._k3_or_kn(f0, f1, f2, v0, v1, v2, ea, m0, m1, m2)
            if obs.power:
                obs.energy = e + diss
        else:
            c0, c1, c2, diss, a, ao = f0, f1, f2, 0.0, 0.0, 0.0
        out = self._kout
        out[0] = c0
        out[1] = c1
        out[2] = c2
        h = self._kheld
        h[0] = c0
        h[1] = c1
        h[2] = c2
        res = self._res
        res.energy = e
        res.dissipated = diss
        res.alpha = a
        res.alpha_o = ao
        return res

    def _k3_or_kn(self, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
        """A plug-in's three-axis decision: its ``_k3`` when it has one, else its ``_kn``."""
        k3 = getattr(self, "_k3", None)
        if k3 is not None:
            return k3(f0, f1, f2, v0, v1, v2, e, m0, m1, m2)
        c, diss, a, ao = self._kn(
            np.array([f0, f1, f2]), np.array([v0, v1, v2]), e, np.array([m0, m1, m2])
        )
        c0, c1, c2 = c.tolist()
        return c0, c1, c2, diss, a, ao

    def _step_general(
        self,
        f_ref: object,
        v: object,
        f_max: object,
        dx: object | None,
        f_held: object | None,
    ) -> Dissipation:
        f, vv, _, m = check_inputs(f_ref, v, 0.0, f_max)
        n = f.shape[0]
        obs = self._observer
        if obs.power:
            w = obs.work(f, vv)
        else:
            if f_held is None:
                if n == 3 and self._held is None:
                    held = self._kheld.copy()
                elif self._held is not None and self._held.shape == f.shape:
                    held = self._held
                else:  # first tick, or the dimension changed: nothing was held in this port
                    held = np.zeros(n)
            else:
                held = _as_vector("f_held", f_held)
            d = None if dx is None else _as_vector("dx", dx)
            if held.shape != f.shape or (d is not None and d.shape != f.shape):
                raise ValueError(
                    f"f_held and dx must have the shape of f_ref {f.shape}, got "
                    f"{held.shape} and {None if d is None else d.shape}"
                )
            w = obs.work(f, vv, d, held)
        e = obs.charge(w)
        res = self.dissipate(f, vv, self.demand_energy(e, f, vv), m)
        res.energy = e
        obs.book(res.dissipated)
        if n == 3:
            self._kheld[:] = res.f_cmd
            self._held = None
        else:
            self._held = res.f_cmd.copy()
        if self._res.f_cmd.shape != res.f_cmd.shape:
            self._res = self._kres if n == 3 else Dissipation(np.zeros(n))
        self._res.f_cmd[:] = res.f_cmd
        self._res.energy = res.energy
        self._res.dissipated = res.dissipated
        self._res.alpha = res.alpha
        self._res.alpha_o = res.alpha_o
        return self._res

    def __repr__(self) -> str:
        return f"{type(self).__name__}(ts={self.ts}, observer={self.observer.form!r})"
