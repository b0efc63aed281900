"""The K × B grid of a Z-width map: its defaults, its parsing, its points and its area.

A point is named by a string (the ``scenario`` field of its results record, so the
run harness's results store keys it): ``zwidth:K=<N/m>:B=<N·s/m>:rate=<Hz>:velocity=<name>:
env=<id>``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Default grid (stiffness points × damping points).
DEFAULT_GRID = (20, 20)
#: Default stiffness range (N/m), log-spaced: two decades around the paper's 20 kN/m.
DEFAULT_K_RANGE = (1e3, 1e5)
#: Default damping range (N·s/m), linear: active (< 0, the paper's -130 inside) to passive.
DEFAULT_B_RANGE = (-150.0, 150.0)
#: Default haptic update rate (Hz): the loop's.
DEFAULT_RATE = 5000.0
#: Largest grid side.
MAX_SIDE = 200
#: The env a map runs on by default (an env id; ``--env``).
DEFAULT_ENV = "HapticWall-v0"
#: The motor preset every map point runs on (``haptic_gym.device.settings``; the records'
#: ``device`` field).
MAP_PRESET = "equal"
#: Prefix of a point's scenario string.
PREFIX = "zwidth"


def parse_grid(spec: str) -> tuple[int, int]:
    """``"20x20"`` → ``(20, 20)`` (stiffness points, damping points).

    Raises:
        ValueError: naming the spec and what is expected.
    """
    parts = str(spec).lower().split("x")
    try:
        nk, nb = (int(p) for p in parts)
    except ValueError:
        raise ValueError(
            f"grid must be '<K points>x<B points>' such as '20x20', got {spec!r}"
        ) from None
    if not (2 <= nk <= MAX_SIDE and 2 <= nb <= MAX_SIDE):
        raise ValueError(f"grid sides must be whole numbers in [2, {MAX_SIDE}], got {spec!r}")
    return nk, nb


def parse_range(name: str, spec: str | tuple[float, float], positive: bool = False):
    """``"1e3:1e5"`` (or a pair) → ``(lo, hi)`` with ``lo < hi``, finite (and > 0 if asked).

    Raises:
        ValueError: naming the option and the bad value.
    """
    try:
        lo, hi = (float(p) for p in (spec.split(":") if isinstance(spec, str) else spec))
    except (ValueError, TypeError):
        raise ValueError(f"{name} must be '<low>:<high>' such as '1e3:1e5', got {spec!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi) or (positive and lo <= 0.0):
        need = "0 < low < high" if positive else "low < high"
        raise ValueError(f"{name} must be finite with {need}, got {spec!r}")
    return lo, hi


def check_rate(rate: object) -> float:
    """The update rate (Hz) if the loop runs it (:data:`haptic_gym.loop.LOOP_RATES`).

    Raises:
        ValueError: naming the rate and the ones allowed.
    """
    from haptic_gym.loop import check_loop_rate

    return check_loop_rate(rate)


@dataclass(frozen=True)
class Point:
    """One point of a map.

    Attributes:
        stiffness: Wall stiffness ``K`` (N/m).
        damping: Wall damping ``B`` (N·s/m); < 0 is an active wall.
        rate: Haptic update rate (Hz).
        velocity: Velocity estimator (``haptic_gym.device.options.VELOCITY_ESTIMATORS``).
        env: Env id.
    """

    stiffness: float
    damping: float
    rate: float = DEFAULT_RATE
    velocity: str = "backward-difference"
    env: str = DEFAULT_ENV

    def spec(self) -> str:
        """The point as its scenario string (exact floats: ``repr`` round-trips)."""
        return (
            f"{PREFIX}:K={self.stiffness!r}:B={self.damping!r}:rate={self.rate!r}"
            f":velocity={self.velocity}:env={self.env}"
        )

    @classmethod
    def parse(cls, spec: str) -> Point:
        """Inverse of :meth:`spec`.

        Raises:
            ValueError: for a string that is not a point.
        """
        parts = str(spec).split(":")
        if len(parts) < 6 or parts[0] != PREFIX:
            raise ValueError(f"not a zwidth point: {spec!r}")
        kv = dict(p.split("=", 1) for p in parts[1:5])
        env = ":".join(parts[5:])
        if not env.startswith("env="):
            raise ValueError(f"not a zwidth point: {spec!r}")
        try:
            return cls(float(kv["K"]), float(kv["B"]), float(kv["rate"]), kv["velocity"], env[4:])
        except (KeyError, ValueError):
            raise ValueError(f"not a zwidth point: {spec!r}") from None


def axes(
    grid: tuple[int, int],
    k_range: tuple[float, float] = DEFAULT_K_RANGE,
    b_range: tuple[float, float] = DEFAULT_B_RANGE,
) -> tuple[np.ndarray, np.ndarray]:
    """The stiffness values (N/m, log-spaced) and damping values (N·s/m, linear)."""
    ks = np.geomspace(k_range[0], k_range[1], grid[0])
    bs = np.linspace(b_range[0], b_range[1], grid[1])
    return ks, bs


def stable_area(stable: np.ndarray, ks: np.ndarray, bs: np.ndarray) -> float:
    """Stable area of a map in ``log10 K × B`` (decades · N·s/m).

    Each point stands for the cell around it: the grid's span divided into equal cells
    (``Δlog10 K = span / (nK - 1)``, ``ΔB = span / (nB - 1)``; the edge points' cells are
    halved, a trapezoid rule), so the area of an all-stable map is the grid's span.

    Args:
        stable: ``(nK, nB)`` 0/1 (or booleans).
        ks: Stiffness values (N/m), ascending, log-spaced.
        bs: Damping values (N·s/m), ascending, linear.
    """
    s = np.asarray(stable, dtype=float)
    wk = np.gradient(np.log10(ks)) if len(ks) > 1 else np.ones(1)
    wb = np.gradient(bs) if len(bs) > 1 else np.ones(1)
    # np.gradient's edge values are full steps: halve them for the trapezoid
    wk = wk.copy()
    wb = wb.copy()
    wk[[0, -1]] *= 0.5
    wb[[0, -1]] *= 0.5
    return float(wk @ s @ wb)
