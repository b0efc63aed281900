"""The stability criterion of a Z-width point: bounded energy deficit, bounded oscillation, no
divergence (pure functions of a trace; ``docs/zwidth.md``).

A point of the K × B map is *stable* when every one of its operator episodes passes all three:

1. **no divergence**: the env did not end the episode (non-finite state, a MuJoCo warning, the
   handle leaving the workspace) and the trace is finite;
2. **bounded true energy deficit**: ``D = max(0, -min_k E_true(k)) <= ENERGY_TOL`` (J), with
   ``E_true`` the port energy of the torques the motors really applied (``metrics.passivity``).
   A rendered wall that is merely sampled leaks a few mJ (the zero-order hold generates
   ``~K·T/2·v²`` per second that the device's own damping absorbs); a limit cycle pumps
   hundreds of mJ into the hand within a second;
3. **no sustained oscillation** (episodes of a steady contact only, the press and the slide):
   with ``r = z - z̄`` (``z̄`` the :data:`OSCILLATION_WINDOW`-s moving mean of the handle
   height), ``A_late`` the peak ``|r|`` over the last :data:`LATE_SHARE` of the episode and
   ``A_before`` over the same length just before it, the episode fails when
   ``A_late > OSCILLATION_TOL`` (m) *and* ``A_late > DECAY_RATIO · A_before`` (the
   oscillation is large and did not die away: a limit cycle or a growing one). Deliberate
   motion (the operators stay below about 5 Hz) passes the moving mean almost unchanged; a
   wall ringing at its contact frequency (tens of Hz and above) does not; a decaying impact
   transient of a lightly damped wall passes. The tap is left out of this test: its impacts
   are deliberate.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

#: Largest true energy deficit of a stable episode (J).
ENERGY_TOL = 0.02
#: Largest oscillation amplitude of a stable steady-contact episode (m).
OSCILLATION_TOL = 1e-4
#: Moving-mean window the oscillation is measured against (s).
OSCILLATION_WINDOW = 0.02
#: Share of the episode, at its end, over which the oscillation is measured (and the length
#: of the window before it that it is compared with).
LATE_SHARE = 0.25
#: An oscillation above the bound fails unless it shrank below this share of the window before.
DECAY_RATIO = 0.8


def energy_deficit(trace: Mapping) -> float:
    """``max(0, -min E_true)`` (J): the most net energy the port ever generated."""
    et = np.asarray(trace["energy_true"], dtype=float)
    et = et[np.isfinite(et)]
    return float(max(0.0, -et.min())) if len(et) else 0.0


def oscillation_amplitudes(
    trace: Mapping, window: float = OSCILLATION_WINDOW
) -> tuple[float, float]:
    """Peak ``|z - z̄|`` (m) over the last :data:`LATE_SHARE` of the trace and over the window
    of the same length before it.

    Args:
        trace: The trace (``x`` (n, 3) m, ``ts`` s).
        window: Moving-mean window (s); the mean is taken over whole windows only (ticks
            closer than half a window to either end are not scored).

    Returns:
        ``(A_before, A_late)`` (m); zeros for a trace shorter than two windows.
    """
    z = np.asarray(trace["x"], dtype=float)[:, 2]
    w = max(1, round(window / float(trace.get("ts", 2e-4))))
    n = len(z)
    if n < 2 * w:
        return 0.0, 0.0
    c = np.cumsum(np.r_[0.0, z])
    mean = (c[w:] - c[:-w]) / w  # mean of z[i : i + w], centred on i + w // 2
    res = np.abs(z[w // 2 : w // 2 + len(mean)] - mean)  # res[i] is tick i + w // 2
    late0 = max(0, int(n * (1.0 - LATE_SHARE)) - w // 2)
    before0 = max(0, int(n * (1.0 - 2.0 * LATE_SHARE)) - w // 2)
    late = res[late0:]
    before = res[before0:late0]
    return (
        float(before.max()) if len(before) else 0.0,
        float(late.max()) if len(late) else 0.0,
    )


def oscillation_amplitude(trace: Mapping, window: float = OSCILLATION_WINDOW) -> float:
    """Peak ``|z - z̄|`` (m) over the last :data:`LATE_SHARE` of the trace
    (:func:`oscillation_amplitudes`)."""
    return oscillation_amplitudes(trace, window)[1]


def verdict(
    trace: Mapping,
    diverged: bool = False,
    oscillation: bool = True,
    energy_tol: float = ENERGY_TOL,
    oscillation_tol: float = OSCILLATION_TOL,
) -> dict[str, float]:
    """Whether one episode passes the criterion, with the numbers it was decided on.

    Args:
        trace: The episode's trace (``energy_true``, ``x``, ``ts``).
        diverged: The env flagged a divergence.
        oscillation: Apply the oscillation test (steady-contact episodes).
        energy_tol: Largest deficit (J).
        oscillation_tol: Largest amplitude (m).

    Returns:
        ``energy_deficit`` (J, over the finite ticks), ``oscillation_amplitude`` (``A_late``,
        m; 0 when not tested), ``oscillation_decay`` (``A_late / A_before``; 0 when either
        is 0), ``diverged`` (0/1) and ``stable`` (0/1).
    """
    et = np.asarray(trace["energy_true"], dtype=float)
    x = np.asarray(trace["x"], dtype=float)
    bad = bool(diverged) or not (np.isfinite(et).all() and np.isfinite(x).all())
    d = energy_deficit(trace)
    a0, a = oscillation_amplitudes(trace) if (oscillation and not bad) else (0.0, 0.0)
    sustained = a > oscillation_tol and a > DECAY_RATIO * a0
    ok = (not bad) and d <= energy_tol and not sustained
    return {
        "energy_deficit": d,
        "oscillation_amplitude": a,
        "oscillation_decay": a / a0 if a > 0.0 and a0 > 0.0 else 0.0,
        "diverged": float(bad),
        "stable": float(ok),
    }
