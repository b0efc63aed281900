"""A plug-in PC that declares a ``compiled_kernel`` runs inside the compiled tick.

The function (the built-ins' own scalar form, compiled by numba) replaces the built-ins'
decision table in the same tick source (:func:`haptic_gym.loop.stages.plugin_ticks`), so the
episode is the one the Python-driven tick gives around the plug-in's numpy ``_kn``; functions
that do not compile, do not return six numbers, raise or return a non-finite command are
refused or end the episode blamed on the PC, as a Python plug-in's would.
"""

from __future__ import annotations

import math
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.loop import HapticLoop
from haptic_gym.passivity import kernels
from haptic_gym.world.wall import Wall

sys.path.insert(0, str(Path(__file__).parents[1] / "examples" / "haptic_gym_example_pc" / "src"))
from haptic_gym_example_pc import ClippedTDPA, CompiledClippedTDPA, clipped_tdpa
from test_compiled_tick import (
    DEVICE_PORTS,
    WALL,
    assert_same,
    assert_same_loops,
    assert_same_stats,
    episode,
)

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")


@pytest.mark.parametrize(("device", "port"), DEVICE_PORTS)
@pytest.mark.parametrize("sensing", [None, "realistic"])
@pytest.mark.parametrize("observer", ["displacement", "power"])
def test_compiled_plugin_equals_its_python_form(observer, sensing, device, port) -> None:
    lp, a, sa = episode("python", ClippedTDPA(ts=2e-4, observer=observer), port, sensing,
                        observer=observer, device=device)  # fmt: skip
    lc, b, sb = episode("compiled", CompiledClippedTDPA(ts=2e-4, observer=observer), port,
                        sensing, observer=observer, device=device)  # fmt: skip
    assert (lp.tick_kind, lc.tick_kind) == ("python", "compiled")
    assert a["contact"].mean() > 0.3
    assert np.abs(b["alpha"]).max() > 0.0  # the PC acted
    assert_same(a, b, rtol=1e-12, atol=1e-12)
    assert_same_stats(sa, sb)
    assert_same_loops(lp, lc)


FINITE = st.floats(-50.0, 50.0, allow_nan=False)
_JIT: list = []


def _jit():
    """The example's function compiled as the tick compiles it (once)."""
    if not _JIT:
        _JIT.append(kernels.numba.njit(clipped_tdpa))
    return _JIT[0]


def test_the_compiled_step_is_made_once_per_process() -> None:
    assert kernels.plugin_step(clipped_tdpa) is kernels.plugin_step(clipped_tdpa)


@settings(max_examples=300, deadline=None)
@given(
    f=st.lists(FINITE, min_size=3, max_size=3),
    v=st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
    e=st.floats(-1.0, -1e-12),
    m=st.lists(st.floats(0.05, 50.0), min_size=3, max_size=3),
)
def test_the_example_kernel_is_its_numpy_reference(f, v, e, m) -> None:
    """The compiled function against ``_kn``, the plug-in's reference, on random ticks."""
    pc = ClippedTDPA(ts=2e-4)
    ref_cmd, ref_diss, ref_a, _ = pc._kn(np.array(f), np.array(v), e, np.array(m))
    got = _jit()(2e-4, *f, *v, e, *m)
    np.testing.assert_allclose(got[:3], ref_cmd, rtol=1e-12, atol=1e-12)
    assert got[3] == pytest.approx(ref_diss, rel=1e-9, abs=1e-15)
    assert got[4] == pytest.approx(ref_a, rel=1e-12)


def test_the_env_runs_a_compiled_plugin_deterministically_and_pickles() -> None:
    import gymnasium as gym

    import haptic_gym  # noqa: F401  (registers the envs)

    spec = "haptic_gym_example_pc:CompiledClippedTDPA"

    def roll(env, n, rng):
        out = []
        for _ in range(n):
            obs, r, _term, _trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
            out.append((obs.copy(), r))
            assert not info.get("diverged")
        return out

    env = gym.make("HapticWall-v0", controller=spec)
    env.reset(seed=7)
    assert env.unwrapped.loop.tick_kind == "compiled"
    rng = np.random.default_rng(1)
    first = roll(env, 100, rng)
    copy = pickle.loads(pickle.dumps(env.unwrapped))
    state = rng.bit_generator.state
    rest = roll(env, 100, rng)
    rng.bit_generator.state = state
    again = roll(copy, 100, rng)
    for (o1, r1), (o2, r2) in zip(rest, again, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2
    env2 = gym.make("HapticWall-v0", controller=spec)
    env2.reset(seed=7)
    second = roll(env2, 100, np.random.default_rng(1))
    for (o1, _r1), (o2, _r2) in zip(first, second, strict=True):
        np.testing.assert_array_equal(o1, o2)


def _loop(pc) -> HapticLoop:
    loop = HapticLoop(pc, wall=Wall(height=WALL, active=True))
    loop.reset(position=(0.0, 0.0, WALL + 0.003), target=(0.0, 0.0, WALL - 0.05))
    return loop


def _untypable(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    return object(), f1, f2, 0.0, 0.0, 0.0  # a Python object: numba cannot type it


def _five(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    return f0, f1, f2, 0.0, 0.0


def _nan_when_pressed(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    return math.nan, f1, f2, 0.0, 0.0, 0.0


def _nan_dissipated(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    return f0, f1, f2, math.nan, 0.0, 0.0  # a usable command, but the observer would book NaN


def _nested(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    return (f0, f1, f2), f1, f2, 0.0, 0.0, 0.0


def _raises(ts, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
    if e < -1e-5:
        raise ZeroDivisionError("my kernel divided by zero")
    return f0, f1, f2, 0.0, 0.0, 0.0


def _plugin(fn, **extra):
    return type("P", (ClippedTDPA,), {"name": "my-compiled", "compiled_kernel": staticmethod(fn),
                                       **extra})  # fmt: skip


@pytest.mark.parametrize(
    ("fn", "match"),
    [
        (_untypable, "does not run compiled"),
        (_five, "expected a tuple of 6 numbers"),
        (_nested, "expected a tuple of 6 numbers"),
    ],
)
def test_a_kernel_that_does_not_compile_or_fit_is_refused_before_a_run(fn, match) -> None:
    with pytest.raises(ValueError, match=f"the compiled_kernel of 'my-compiled' .*{match}"):
        _loop(_plugin(fn)(ts=2e-4)).run(20)


@pytest.mark.parametrize(
    ("fn", "reason"),
    [
        (_nan_when_pressed, "returned an unusable result from its compiled_kernel"),
        (_nan_dissipated, "returned an unusable result from its compiled_kernel"),
        (_raises, "raised ZeroDivisionError: my kernel divided by zero"),
    ],
)
def test_a_kernel_that_fails_mid_run_ends_the_episode_blamed_on_it(fn, reason) -> None:
    loop = _loop(_plugin(fn)(ts=2e-4))
    assert loop.tick_kind == "compiled"
    for _ in range(200):
        loop.run(20)
        if loop.diverged:
            break
    assert loop.diverged
    assert reason in loop.diverged_reason and "'my-compiled'" in loop.diverged_reason


def test_subclasses_and_geometry_readers_keep_the_driven_tick() -> None:
    sub = type("Sub", (CompiledClippedTDPA,), {"name": "sub"})  # may override the arithmetic
    assert _loop(sub(ts=2e-4)).tick_kind == "python"
    geo = _plugin(clipped_tdpa, uses_geometry=True)  # the compiled decision takes no geometry
    assert _loop(geo(ts=2e-4)).tick_kind == "python"
    assert _loop(CompiledClippedTDPA(ts=2e-4)).tick_kind == "compiled"


class _PythonNaN(ClippedTDPA):
    """A Python plug-in whose decision books a NaN dissipation (the driven tick's check)."""

    name = "python-nan"

    def _k3(self, f0, f1, f2, v0, v1, v2, e, m0, m1, m2):
        return f0, f1, f2, math.nan, 0.0, 0.0


def test_the_driven_tick_ends_a_nan_dissipation_too() -> None:
    loop = _loop(_PythonNaN(ts=2e-4))
    assert loop.tick_kind == "python"
    for _ in range(200):
        loop.run(20)
        if loop.diverged:
            break
    assert "the PC 'python-nan' returned dissipated=nan" in loop.diverged_reason


class _Drained(ClippedTDPA):
    """A plug-in with a horizon: it drains its reservoir over 10 ms (the demand of
    ``PassivityController.demand_energy``), which the compiled form reads from ``params``."""

    name = "drained"

    def __init__(self, ts: float = 2e-4, observer: str = "displacement") -> None:
        super().__init__(ts, observer)
        self._drain = ts / 0.01


class _CompiledDrained(_Drained):
    name = "compiled-drained"
    compiled_kernel = staticmethod(clipped_tdpa)


@pytest.mark.parametrize("observer", ["displacement", "power"])
def test_a_drained_plugin_compiles_to_its_python_form(observer) -> None:
    lp, a, sa = episode("python", _Drained(ts=2e-4, observer=observer), observer=observer)
    lc, b, sb = episode("compiled", _CompiledDrained(ts=2e-4, observer=observer),
                        observer=observer)  # fmt: skip
    assert lc.tick_kind == "compiled"
    _lu, c, _su = episode("python", ClippedTDPA(ts=2e-4, observer=observer), observer=observer)
    assert not np.allclose(a["f_cmd"], c["f_cmd"])  # the drain changes the episode
    assert_same(a, b, rtol=1e-12, atol=1e-12)
    assert_same_stats(sa, sb)
    assert_same_loops(lp, lc)


def test_a_plugins_compiled_step_leaves_the_builtins_alone() -> None:
    """The plug-in's step is the built-ins' source compiled again under names of its own: a
    recompilation under the original names could take a cached function's machine-code symbol
    (numba names them by qualified name and a per-process counter) and make the built-in step
    call the plug-in's decision; that happened once in a full test run."""
    step = kernels.plugin_step(clipped_tdpa)
    assert step.py_func.__qualname__ != kernels.pc_step.py_func.__qualname__
    assert step.py_func.__code__ is kernels.pc_step.py_func.__code__  # the same source
    from haptic_gym.passivity import make_controller

    rng = np.random.default_rng(0)
    for name in ("none", "tdpa", "prioritized-box"):
        pc = make_controller(name)
        pc.reset(-1e-3)
        pc_id, params, state = kernels.kernel_spec(pc, dx_from_v=True)
        out = np.zeros(kernels.OUT_SIZE)
        for _ in range(50):
            f, v, m = rng.normal(size=3) * 3, rng.normal(size=3), np.array([3.0, 4.0, 5.0])
            res = pc.step(f, v, m)
            kernels.pc_step(pc_id, params, state, f, v, m, v, state[1:4].copy(), out)
            np.testing.assert_allclose(out[:3], res.f_cmd, rtol=1e-12, atol=1e-12)
