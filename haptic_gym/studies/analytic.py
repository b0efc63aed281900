"""Analytic checks of the simulator on the 1-DoF slider (issue 12).

Two closed-form results of sampled-data haptic rendering, for a mass ``m`` with physical
damping ``b`` rendering a virtual wall ``F = -K·x - B·ẋ̂`` computed every ``T`` from the
sampled position (``ẋ̂`` its backward difference), held over the period (zero-order hold) and
applied ``T_d`` late:

* **Passivity** (Colgate & Schenkel, J. Robotic Systems 1997; ``T_d = 0``): the display is
  passive iff ``b > (T/2)·Re{(1 - e^{-jωT}) H(e^{jωT})} / (1 - cos ωT)`` for ``0 <= ω <= π/T``
  with ``H(z) = K + B(1 - z⁻¹)/T``, which is ``b > K·T/2 - B·cos ωT`` at each frequency and so
  ``b > K·T/2 + |B|`` over all of them. Independent of ``m``. For ``B <= 0`` (active or no
  damping) the worst frequency is ω → 0; for ``B > 0`` it is the Nyquist frequency.
  (:func:`colgate_stiffness`.)
* **Stability with delay** (Hulin, Albu-Schäffer & Hirzinger, IEEE TCST 2014; ``B = 0``): the
  free response is stable for ``K < K_max ≈ 2b/(T + 2·T_d)``, the linear approximation of their
  boundary for a mass large against ``b·T`` (here ``b·T/m = 7e-4``); ``T_d = 0`` gives Gil et
  al.'s ``2b/T`` (IEEE TCST 2004). (:func:`hulin_stiffness`.) The exact boundary of the
  sampled-data loop, from the eigenvalues of its discrete-time state matrix (ZOH-exact plant),
  is :func:`discrete_stability_stiffness`: it says how much of a gap between the measurement and
  Hulin's formula is the formula's approximation.

What is measured (MuJoCo, the slider's own tick, ideal sensing: exact encoder, backward
difference, the computation delay of :mod:`haptic_gym.device.options`; no PC):

* :func:`display_damping` — the *standard excitation* of the passivity check: the operator's
  hand (massless, 2000 N/m, 40 N·s/m: it keeps the coupled system stable when the display is
  not passive) presses the slider 3 mm into a bilateral wall and moves its target sinusoidally
  at 2 Hz so that the handle swings ±1 mm; after 0.5 s of settling, over two whole periods,
  the display's net damping ``b_d = b + (E_true - ΔE_wall)/∫ẋ̂² dt`` (N·s/m), where ``E_true``
  is the loop's true port energy (``-Σ f_applied·Δx_true``, MuJoCo's displacement) and
  ``ΔE_wall = ½K·Δpen²`` the change of the virtual spring's stored energy. The port energy's
  sign is the sign of ``b_d``: passive iff ``b_d >= 0``. At 2 Hz ``cos ωT = 0.99997``: the
  excitation probes the worst frequency for ``B <= 0``; for ``B > 0`` it measures the
  low-frequency boundary ``b = K·T/2 - B`` (a per-tick operator cannot excite the Nyquist
  frequency the formula's ``|B|`` comes from).
* :func:`growth_rate` — the free response: a constant 20 N press on the bilateral wall, the
  slider released at rest 50 % deeper than its equilibrium; the growth rate ``σ`` (1/s) of the
  deviation energy ``½m·ẋ̂² + ½K·(pen - pen_eq)²`` (a least-squares line through its
  logarithm over 1 s, ``σ`` half its slope). Stable iff ``σ < 0``.

Boundaries are the zero crossings in ``K`` (:func:`find_boundary`, regula falsi on a bracket).
``haptic-gym bench analytic`` runs the fine grid and draws ``docs/figures/analytic_1dof.png``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from haptic_gym.device.actuators import Actuators
from haptic_gym.device.slider import SLIDER_DAMPING, SLIDER_MASS, SliderDevice
from haptic_gym.loop import TS, HapticLoop
from haptic_gym.world.hand import HandImpedance
from haptic_gym.world.wall import Wall

__all__ = [
    "PASSIVITY_EXCITATION",
    "colgate_stiffness",
    "discrete_stability_stiffness",
    "display_damping",
    "find_boundary",
    "growth_rate",
    "hulin_stiffness",
    "passivity_boundary",
    "plot_study",
    "run_study",
    "slider_loop",
    "stability_boundary",
    "stability_boundary_vs_damping",
    "study_markdown",
]

#: The standard excitation of the passivity check (SI units; see the module docstring).
PASSIVITY_EXCITATION: dict[str, float] = {
    "hand_stiffness": 2000.0,
    "hand_damping": 40.0,
    "press_depth": 0.003,
    "amplitude": 0.001,
    "frequency": 2.0,
    "settle": 0.5,
    "periods": 2,
}
#: The free response of the stability check: press (N), release offset (share of the
#: equilibrium depth) and the fitted duration (s).
FREE_PRESS = 20.0
FREE_OFFSET = 0.5
FREE_SECONDS = 1.0
#: Motor limit of the analytic runs (N): far above any force they ask for (no saturation).
NO_LIMIT = 1.0e6
#: Target-velocity update period of the excitation (ticks).
_CHUNK = 10
_WALL_Z = -0.17


def colgate_stiffness(b: float, damping: float, ts: float = TS) -> float:
    """Largest ``K`` (N/m) of a passive display: ``2(b - |B|)/T`` (0 when ``|B| >= b``).

    Args:
        b: Physical damping (N·s/m).
        damping: Signed virtual damping ``B`` (N·s/m, ``< 0`` active).
        ts: Sample period ``T`` (s).
    """
    return max(0.0, 2.0 * (b - abs(damping)) / ts)


def hulin_stiffness(b: float, delay_ticks: int, ts: float = TS) -> float:
    """Hulin et al.'s linear stability bound ``K_max ≈ 2b/(T + 2·T_d)`` (N/m), ``T_d =
    delay_ticks·T``, for ``B = 0``."""
    return 2.0 * b / (ts + 2.0 * delay_ticks * ts)


def _zoh_plant(m: float, b: float, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The mass-damper's exact discretization under a zero-order hold: ``Φ`` (2×2) and ``Γ``
    (2,), state ``(x, v)``, input the held force."""
    from scipy.linalg import expm

    aug = np.zeros((3, 3))
    aug[0, 1] = ts
    aug[1, 1] = -b / m * ts
    aug[1, 2] = ts / m
    e = expm(aug)
    return e[:2, :2], e[:2, 2]


def _discrete_radius(
    phi: np.ndarray, gam: np.ndarray, k: float, damping: float, d: int, ts: float
) -> float:
    """Spectral radius of the sampled-data loop: state ``x, v, x(k-1)`` and the ``d`` pending
    commands; ``u(k) = -(K·x + B·(x - x(k-1))/T)`` acts ``d`` ticks later."""
    n = 3 + d
    a = np.zeros((n, n))
    kx = -(k + damping / ts)
    kp = damping / ts
    a[0:2, 0:2] = phi
    if d == 0:
        a[0:2, 0] += gam * kx
        a[0:2, 2] += gam * kp
    else:
        a[0:2, 2 + d] += gam  # the oldest pending command acts now
        a[3, 0] = kx
        a[3, 2] = kp
        for i in range(4, 3 + d):
            a[i, i - 1] = 1.0
    a[2, 0] = 1.0
    return float(max(abs(np.linalg.eigvals(a))))


def discrete_stability_stiffness(
    m: float, b: float, damping: float = 0.0, delay_ticks: int = 0, ts: float = TS
) -> float:
    """The exact stability boundary ``K`` (N/m) of the linear sampled-data loop: the largest
    ``K`` whose discrete-time state matrix has spectral radius < 1 (bisection to 1e-7
    relative), for mass ``m`` (kg), damping ``b`` (N·s/m), signed ``B`` (N·s/m) and
    ``delay_ticks`` ticks of delay."""
    phi, gam = _zoh_plant(m, b, ts)
    lo, hi = 0.0, 10.0 * 2.0 * (b + abs(damping)) / ts + 1.0
    if _discrete_radius(phi, gam, 1e-9, damping, delay_ticks, ts) >= 1.0:
        return 0.0
    while hi - lo > 1e-7 * hi:
        mid = 0.5 * (lo + hi)
        if _discrete_radius(phi, gam, mid, damping, delay_ticks, ts) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo


def slider_loop(
    k: float,
    damping: float,
    hand: HandImpedance,
    delay_ticks: int,
    mass: float,
    b: float,
    integrator: str,
    substeps: int,
    gravity: bool = False,
) -> HapticLoop:
    """The loop every analytic run uses: the slider (mass ``mass`` kg, damping ``b`` N·s/m,
    gravity balanced unless ``gravity``), a *bilateral* wall at -0.17 m (``K`` N/m, signed
    ``damping`` N·s/m; it acts wherever the handle is below the surface), the hand ``hand``, no
    PC (``none``), no motor limit (:data:`NO_LIMIT`), ideal sensing with ``delay_ticks`` ticks of
    computation delay, ``integrator`` with ``substeps`` steps per tick."""
    from haptic_gym.passivity import make_controller

    dev = SliderDevice(mass=mass, damping=b)
    dev.set_gravity_balanced(not gravity)
    wall = Wall(
        height=_WALL_Z, stiffness=k, damping=abs(damping), active=damping < 0, unilateral=False
    )
    return HapticLoop(
        make_controller("none", ts=TS),
        device=dev,
        wall=wall,
        hand=hand,
        actuators=Actuators(NO_LIMIT),
        substeps=substeps,
        integrator=integrator,
        sensing={"delay_ticks": int(delay_ticks)},
        tick="python",
    )


def display_damping(
    k: float,
    damping: float = 0.0,
    delay_ticks: int = 0,
    mass: float = SLIDER_MASS,
    b: float = SLIDER_DAMPING,
    integrator: str = "RK4",
    substeps: int = 1,
    settle: float | None = None,
    periods: int | None = None,
) -> float:
    """The display's net damping ``b_d`` (N·s/m) under the standard excitation
    (:data:`PASSIVITY_EXCITATION`): passive iff ``>= 0``. See the module docstring.

    Args:
        k: Wall stiffness ``K`` (N/m), > 0.
        damping: Signed wall damping ``B`` (N·s/m).
        delay_ticks: Computation delay (ticks).
        mass, b: The slider's mass (kg) and physical damping (N·s/m).
        integrator, substeps: MuJoCo physics per tick.
        settle, periods: Override the excitation's settling time (s) and measured periods.
    """
    ex = dict(PASSIVITY_EXCITATION)
    if settle is not None:
        ex["settle"] = float(settle)
    if periods is not None:
        ex["periods"] = int(periods)
    kh, bh = ex["hand_stiffness"], ex["hand_damping"]
    lp = slider_loop(
        k, damping, HandImpedance(0.0, kh, bh), delay_ticks, mass, b, integrator, substeps
    )
    z_dev = _WALL_Z - ex["press_depth"]
    z_tgt0 = z_dev - k * ex["press_depth"] / kh  # the hand balances the wall at the press
    lp.reset(position=(0.0, 0.0, z_dev), target=(0.0, 0.0, z_tgt0))
    w = 2.0 * math.pi * ex["frequency"]
    amp_t = ex["amplitude"] * (k + kh) / kh  # target swing for a ±amplitude handle swing
    period = round(1.0 / (ex["frequency"] * TS))
    n_settle = round(ex["settle"] / TS / period) * period
    n_total = n_settle + int(ex["periods"]) * period
    lp.enable_trace(n_total)
    dt = _CHUNK * TS
    for i in range(0, n_total, _CHUNK):
        # the target's mean velocity over the chunk keeps it exactly on the sinusoid at chunk ends
        t0, t1 = i * TS, (i + _CHUNK) * TS
        vz = amp_t * (math.sin(w * t1) - math.sin(w * t0)) / dt
        lp.set_target_velocity((0.0, 0.0, vz))
        lp.run(_CHUNK)
        if lp.diverged:
            return -math.inf
    tr = lp.trace
    e = tr["energy_true"]
    pen = tr["penetration"]
    v = tr["qdot"][:, 2]
    s0, s1 = n_settle, n_total - 1
    stored = 0.5 * k * (pen[s1] ** 2 - pen[s0] ** 2)
    v2 = float(np.sum(v[s0 + 1 : s1 + 1] ** 2) * TS)
    return b + (float(e[s1] - e[s0]) - stored) / v2


def growth_rate(
    k: float,
    damping: float = 0.0,
    delay_ticks: int = 0,
    mass: float = SLIDER_MASS,
    b: float = SLIDER_DAMPING,
    integrator: str = "RK4",
    substeps: int = 1,
    seconds: float = FREE_SECONDS,
) -> float:
    """Growth rate ``σ`` (1/s) of the slider's free response on the bilateral wall: stable iff
    ``< 0``. See the module docstring (a constant press of :data:`FREE_PRESS` N)."""
    lp = slider_loop(k, damping, HandImpedance.none(), delay_ticks, mass, b, integrator, substeps)
    pen_eq = FREE_PRESS / k
    lp.reset(position=(0.0, 0.0, _WALL_Z - pen_eq * (1.0 + FREE_OFFSET)))
    lp.device.data.qfrc_applied[lp.device.dadr] = -FREE_PRESS
    n = round(seconds / TS)
    lp.enable_trace(n)
    lp.run(n)
    tr = lp.trace
    if lp.diverged or len(tr["t"]) < n:
        return math.inf
    dev = tr["penetration"] - pen_eq
    v = tr["qdot"][:, 2]
    energy = 0.5 * mass * v**2 + 0.5 * k * dev**2
    skip = 2 + delay_ticks  # the backward difference needs one tick, the delay its own
    t, en = tr["t"][skip:], energy[skip:]
    if np.any(dev[skip:] < -pen_eq):  # left the wall: the growth is past doubt
        return math.inf
    slope = np.polyfit(t, np.log(np.maximum(en, 1e-300)), 1)[0]
    return 0.5 * float(slope)


def find_boundary(
    fn: Callable[[float], float], lo: float, hi: float, rtol: float = 1e-3, max_iter: int = 30
) -> float:
    """The ``K`` in ``[lo, hi]`` where ``fn`` changes sign (regula falsi, Illinois variant,
    stopping at ``rtol`` relative width or after ``max_iter`` evaluations).

    Raises:
        ValueError: When ``fn(lo)`` and ``fn(hi)`` have the same sign (naming both).
    """
    flo, fhi = fn(lo), fn(hi)
    if not (np.sign(flo) != np.sign(fhi)):
        raise ValueError(
            f"no sign change of the criterion on [{lo:g}, {hi:g}] N/m: {flo:g} and {fhi:g}"
        )
    side = 0
    x = lo
    for _ in range(max_iter):
        if not (math.isfinite(flo) and math.isfinite(fhi)):
            x = 0.5 * (lo + hi)
        else:
            x = (lo * fhi - hi * flo) / (fhi - flo)
            x = min(max(x, lo + 1e-3 * (hi - lo)), hi - 1e-3 * (hi - lo))
        fx = fn(x)
        if np.sign(fx) == np.sign(flo):
            lo, flo = x, fx
            if side == -1:
                fhi *= 0.5
            side = -1
        else:
            hi, fhi = x, fx
            if side == 1:
                flo *= 0.5
            side = 1
        if hi - lo <= rtol * hi:
            break
    return 0.5 * (lo + hi) if hi - lo <= rtol * hi else x


def passivity_boundary(damping: float, rtol: float = 1e-3, **kw: Any) -> float:
    """The measured passivity boundary ``K`` (N/m) for signed wall damping ``B`` (N·s/m):
    where :func:`display_damping` crosses 0 (bracket: ±50 % of the low-frequency boundary
    ``2(b + B)/T``, which is Colgate's ``2(b - |B|)/T`` for ``B <= 0``)."""
    b = kw.get("b", SLIDER_DAMPING)
    guess = 2.0 * (b + damping) / TS  # low-frequency boundary: b = K·T/2 - B
    return find_boundary(
        lambda k: -display_damping(k, damping, **kw), 0.5 * guess, 1.5 * guess, rtol
    )


def stability_boundary(
    delay_ticks: int, damping: float = 0.0, rtol: float = 1e-3, **kw: Any
) -> float:
    """The measured stability boundary ``K`` (N/m) with ``delay_ticks`` ticks of delay: where
    :func:`growth_rate` crosses 0 (bracket ±50 % of Hulin's formula)."""
    b = kw.get("b", SLIDER_DAMPING)
    guess = hulin_stiffness(b, delay_ticks)
    return find_boundary(
        lambda k: growth_rate(k, damping, delay_ticks, **kw), 0.5 * guess, 1.5 * guess, rtol
    )


def run_study(
    dampings: Sequence[float] = tuple(np.linspace(-0.9, 0.9, 13)),
    delays: Sequence[int] = (0, 1, 2, 3, 4, 6, 8),
    rtol: float = 1e-4,
) -> dict[str, Any]:
    """The fine grid: for each ``B`` the passivity boundary and the undelayed stability
    boundary, for each delay the stability boundary (``B = 0``), with the formulas, the exact
    discrete-time boundaries and the relative errors. Returns a JSON-ready dict (about 1-2 min
    on a loaded 2-core machine)."""
    m, b = SLIDER_MASS, SLIDER_DAMPING
    pas = []
    for bw in dampings:
        k = passivity_boundary(float(bw), rtol=rtol)
        f = colgate_stiffness(b, float(bw))
        low = 2.0 * (b + float(bw)) / TS
        ks = stability_boundary_vs_damping(float(bw), rtol=rtol)
        pas.append(
            {
                "K_stability": ks,
                "K_stability_exact": discrete_stability_stiffness(m, b, float(bw), 0),
                "B": float(bw),
                "K_measured": k,
                "K_colgate": f,
                "K_low_frequency": low,
                "rel_err_colgate": (k - f) / f if f > 0 else math.nan,
                "rel_err_low_frequency": (k - low) / low,
            }
        )
    stab = []
    for d in delays:
        k = stability_boundary(int(d), rtol=rtol)
        f = hulin_stiffness(b, int(d))
        ex = discrete_stability_stiffness(m, b, 0.0, int(d))
        stab.append(
            {
                "delay_ticks": int(d),
                "K_measured": k,
                "K_hulin": f,
                "K_discrete_exact": ex,
                "rel_err_hulin": (k - f) / f,
                "rel_err_exact": (k - ex) / ex,
            }
        )
    return {"mass_kg": m, "b_Ns_per_m": b, "ts_s": TS, "passivity": pas, "stability": stab}


def stability_boundary_vs_damping(damping: float, rtol: float = 1e-4) -> float:
    """The measured stability boundary ``K`` (N/m) without delay for signed wall damping ``B``
    (bracket ±50 % of the exact discrete-time boundary)."""
    guess = discrete_stability_stiffness(SLIDER_MASS, SLIDER_DAMPING, damping, 0)
    return find_boundary(lambda k: growth_rate(k, damping, 0), 0.5 * guess, 1.5 * guess, rtol)


def study_markdown(study: dict[str, Any]) -> str:
    """The study as two Markdown tables (passivity per ``B``, stability per delay)."""
    lines = [
        f"Slider: m = {study['mass_kg']} kg, b = {study['b_Ns_per_m']} N·s/m, "
        f"T = {study['ts_s'] * 1e3:g} ms (RK4, one step per tick, ideal sensing, no PC).",
        "",
        "| B (N·s/m) | passivity K measured (N/m) | Colgate 2(b-\\|B\\|)/T | rel. error |"
        " low-freq. 2(b+B)/T | stability K measured, no delay | exact discrete |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in study["passivity"]:
        err = r["rel_err_colgate"]
        lines.append(
            f"| {r['B']:+.2f} | {r['K_measured']:.1f} | {r['K_colgate']:.1f} | "
            f"{err:+.1e} | {r['K_low_frequency']:.1f} | {r['K_stability']:.1f} | "
            f"{r['K_stability_exact']:.1f} |"
        )
    lines += [
        "",
        "| delay (ticks) | stability K measured (N/m) | Hulin 2b/(T+2T_d) | rel. error |"
        " exact discrete | rel. error to exact |",
        "|---|---|---|---|---|---|",
    ]
    for r in study["stability"]:
        lines.append(
            f"| {r['delay_ticks']} | {r['K_measured']:.1f} | {r['K_hulin']:.1f} | "
            f"{r['rel_err_hulin']:+.1e} | {r['K_discrete_exact']:.1f} | "
            f"{r['rel_err_exact']:+.1e} |"
        )
    worst_c = max(abs(r["rel_err_colgate"]) for r in study["passivity"] if r["B"] <= 0.0)
    worst_h = max(abs(r["rel_err_hulin"]) for r in study["stability"])
    lines += [
        "",
        f"Max relative error: passivity vs Colgate (B <= 0) {worst_c:.1e}; "
        f"stability vs Hulin {worst_h:.1e}.",
    ]
    return "\n".join(lines)


def plot_study(study: dict[str, Any], path: str) -> None:
    """Draw the measured boundaries and the formulas (two panels) into ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    b, ts = study["b_Ns_per_m"], study["ts_s"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4.2))
    pas = study["passivity"]
    bb = np.array([r["B"] for r in pas])
    grid = np.linspace(bb.min(), bb.max(), 200)
    ax1.plot(grid, 2 * (b - np.abs(grid)) / ts, "k-", label="Colgate: K = 2(b - |B|)/T")
    ax1.plot(grid, 2 * (b + grid) / ts, "k:", lw=1, label="low frequency: K = 2(b + B)/T")
    ax1.plot(bb, [r["K_measured"] for r in pas], "o", color="C0", label="measured: passivity")
    ax1.plot(bb, [r["K_stability"] for r in pas], "x", color="C3", label="measured: stability")
    ax1.plot(
        bb, [r["K_stability_exact"] for r in pas], "--", color="C3", lw=1, label="exact discrete"
    )
    ax1.axvspan(bb.min(), 0.0, color="C1", alpha=0.08, lw=0)
    ax1.text(0.03, 0.95, "active wall (B < 0)", transform=ax1.transAxes, va="top", fontsize=8)
    ax1.set_xlabel("wall damping B (N·s/m)")
    ax1.set_ylabel("wall stiffness K (N/m)")
    ax1.set_title(f"no delay: passive / stable below (b = {b:g} N·s/m)", fontsize=10)
    ax1.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, 0.92))
    stab = study["stability"]
    d = np.array([r["delay_ticks"] for r in stab])
    dd = np.linspace(0, d.max(), 200)
    ax2.plot(dd, 2 * b / (ts + 2 * dd * ts), "k-", label="Hulin: K = 2b/(T + 2 T_d)")
    ax2.plot(
        d,
        [r["K_discrete_exact"] for r in stab],
        "s",
        mfc="none",
        color="C2",
        ms=9,
        label="exact discrete",
    )
    ax2.plot(d, [r["K_measured"] for r in stab], "o", color="C0", label="measured (MuJoCo)")
    ax2.set_yscale("log")
    ax2.set_xlabel("delay T_d (ticks of 0.2 ms)")
    ax2.set_ylabel("stability boundary K_max (N/m)")
    ax2.set_title("B = 0: stable below", fontsize=10)
    ax2.legend(fontsize=7)
    fig.suptitle(
        f"1-DoF slider (m = {study['mass_kg']:g} kg, T = {ts * 1e3:g} ms, RK4 one step per tick)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
