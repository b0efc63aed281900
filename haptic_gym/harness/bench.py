"""``haptic-gym bench boundary``: what the plug-in process boundary costs, per tick and per
episode, as ratios against the same PC run in-process in the same run.

The plug-in timed is :class:`PythonTDPA` (TDPA's arithmetic through the Python path every
plug-in without a compiled form takes), named by its import path so that the harness treats it
as a plug-in. Times are wall-clock (the boundary's cost is waiting for the other process), best
of ``repeats``; on a loaded machine they also count other processes' turns on the cores.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from haptic_gym.passivity import TDPA, kernels
from haptic_gym.passivity.isolation import IsolatedController, IsolationSettings, close_all

#: The plug-in the benchmark times, by path.
PLUGIN = "haptic_gym.harness.bench:PythonTDPA"


class PythonTDPA(TDPA):
    """TDPA as a plug-in: a subclass without a compiled form of its own (``kernel`` is
    declared per class), so its ticks run the Python path."""

    name = "python-tdpa"
    summary = "TDPA through the plug-in (Python) path, for the boundary benchmark"


def tdpa_decision(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    """TDPA's decision in the plug-in ``compiled_kernel`` form (the built-in kernel's own
    arithmetic), for the training benchmark's compiled plug-in."""
    return kernels._tdpa(ts, math.inf, False, f0, f1, f2, v0, v1, v2, e, m0, m1, m2)


class CompiledTDPA(TDPA):
    """TDPA as a compiled plug-in: a subclass (so no built-in kernel) that declares its
    decision as ``compiled_kernel``, so its ticks run in the compiled tick."""

    name = "compiled-tdpa"
    summary = "TDPA as a compiled plug-in (compiled_kernel), for the training benchmark"
    compiled_kernel = staticmethod(tdpa_decision)


def _pipe_round_trip_s(n: int) -> float:
    """Seconds per round trip of a 256-byte request and a 72-byte answer with a forked echo
    process: the floor of any process boundary on this machine."""
    r1, w1 = os.pipe()
    r2, w2 = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the echo child
        buf = bytearray(256)
        while os.readv(r1, [buf]) and buf[0] != 9:
            os.write(w2, bytes(72))
        os._exit(0)
    req, ans = bytearray(256), bytearray(72)
    try:
        t0 = time.perf_counter()
        for _ in range(n):
            os.write(w1, req)
            os.readv(r2, [ans])
        return (time.perf_counter() - t0) / n
    finally:
        os.write(w1, b"\x09" * 256)
        os.waitpid(pid, 0)
        for fd in (r1, w1, r2, w2):
            os.close(fd)


def _steps_s(pc: object, n: int, seed: int) -> float:
    """Seconds per ``step`` over ``n`` dissipating ticks of seeded inputs."""
    rng = np.random.default_rng(seed)
    f = rng.normal(size=(n, 3)) * 3.0
    v = rng.normal(size=(n, 3)) * 0.1
    fmax = np.full(3, 2.0)
    pc.reset(-1e-3)  # type: ignore[attr-defined]
    step = pc.step  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    for k in range(n):
        step(f[k], v[k], fmax)
    return (time.perf_counter() - t0) / n


def _episode_s(controller: str, mode: str | None, duration: float, seed: int) -> float:
    from haptic_gym.harness.episode import run_one

    ep = {
        "suite": "bench",
        "controller": controller,
        "scenario": "slide-anisotropic",
        "device": "equal",
        "seed": seed,
        "duration": duration,
    }
    if mode is not None:
        ep["isolation"] = IsolationSettings(mode=mode).to_dict()
    t0 = time.perf_counter()
    rec = run_one(ep)
    if rec["error"]:
        raise RuntimeError(f"benchmark episode of {controller!r} failed: {rec['error']}")
    return time.perf_counter() - t0


def bench_boundary(
    n_ticks: int = 20_000, seconds: float = 2.0, repeats: int = 3, seed: int = 0
) -> str:
    """The boundary's cost as a Markdown table.

    Args:
        n_ticks: Ticks per timed ``step`` run.
        seconds: Simulated seconds per timed episode (``slide-anisotropic``, motors ``equal``).
        repeats: Runs per row; the best is reported.
        seed: Inputs' and episodes' seed.

    Returns:
        Two tables: per tick (the pipe floor, the plug-in in-process and isolated) and per
        episode (the built-in ``tdpa`` compiled, the plug-in in-process and isolated), with
        ratios, and the load average.
    """
    from haptic_gym.passivity import make_controller

    iso = IsolatedController(PLUGIN, settings=IsolationSettings())
    local = make_controller(PLUGIN)
    _steps_s(iso, 500, seed)  # the child's first calls
    floor = min(_pipe_round_trip_s(n_ticks) for _ in range(repeats))
    t_local = min(_steps_s(local, n_ticks, seed) for _ in range(repeats))
    t_iso = min(_steps_s(iso, n_ticks, seed) for _ in range(repeats))
    close_all()
    rows = [
        "| per tick | wall (µs) | vs in-process |",
        "|---|---:|---:|",
        f"| pipe round trip (the floor) | {floor * 1e6:.1f} | – |",
        f"| plug-in `step`, in-process | {t_local * 1e6:.1f} | 1.00 |",
        f"| plug-in `step`, isolated | {t_iso * 1e6:.1f} | {t_iso / t_local:.2f} |",
        f"| boundary's cost | {(t_iso - t_local) * 1e6:.1f} | – |",
        "",
    ]
    _episode_s(PLUGIN, "process", 0.2, seed)  # start the child, load the compiled code
    _episode_s("tdpa", None, 0.2, seed)
    built = min(_episode_s("tdpa", None, seconds, seed) for _ in range(repeats))
    e_local = min(_episode_s(PLUGIN, "in-process", seconds, seed) for _ in range(repeats))
    e_iso = min(_episode_s(PLUGIN, "process", seconds, seed) for _ in range(repeats))
    close_all()
    ticks = seconds * 5000.0
    rows += [
        f"| per episode ({seconds:g} s of slide-anisotropic) | wall (s) | vs built-in | "
        "boundary per tick (µs) |",
        "|---|---:|---:|---:|",
        f"| built-in `tdpa`, compiled | {built:.2f} | 1.00 | – |",
        f"| plug-in, in-process | {e_local:.2f} | {e_local / built:.2f} | – |",
        f"| plug-in, isolated | {e_iso:.2f} | {e_iso / built:.2f} | "
        f"{(e_iso - e_local) / ticks * 1e6:.1f} |",
        "",
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; best of {repeats}.",
    ]
    return "\n".join(rows)
