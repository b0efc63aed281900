"""The compiled loop equals the same stages driven from Python: every trace field, every run
statistic, for every built-in PC, on both devices, both observers, both ports, with sensing on.

One tick is written once (:mod:`haptic_gym.loop.stages`). A built-in PC runs it in one compiled
call with its kernel (:func:`haptic_gym.loop.tick.run_compiled`); any other PC (a plug-in, or a
built-in with ``tick="python"``) runs the same compiled stages one tick at a time around its
Python ``step`` (:func:`~haptic_gym.loop.tick.run_driven`). The two differ only in the PC's
form, and the PC kernels do the Python PCs' arithmetic (``qp``'s dot products included), so
whole episodes agree bit for bit in practice; the test allows 1e-12. PCs that read the port
geometry (``prioritized-active-set``, ``qp`` built with ``geometry=True``) get the same pull
direction and inertia either way. Asking for the compiled loop with a plug-in is refused.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from haptic_gym.device.slider import SliderDevice
from haptic_gym.loop import TRACE_FIELDS, HapticLoop
from haptic_gym.loop import stages as loop_stages
from haptic_gym.passivity import BUILTIN, kernels, make_controller
from haptic_gym.passivity.controllers import PrioritizedBox
from haptic_gym.world.wall import Wall

WALL = -0.17
#: Every trace field.
FIELDS = tuple(f[0] for f in TRACE_FIELDS)
#: Every built-in PC, and qp once more with the port's pull direction (geometry=True).
CASES = [*BUILTIN, "qp-geometry"]


def make(name: str, observer: str = "displacement"):
    if name == "qp-geometry":
        return make_controller("qp", observer=observer, geometry=True)
    return make_controller(name, observer=observer)


def episode(
    tick, pc, port="joint", sensing=None, ticks=2000, observer="displacement", device="delta"
):
    """Approach, press and slide on the active wall, run in operator steps of 20 ticks (the
    slider: press, then pull back out at 2 cm/s)."""
    pc = make(pc, observer=observer) if isinstance(pc, str) else pc
    if device == "slider":
        dev = SliderDevice()
        wall = Wall(height=dev.home[2] - 0.001, stiffness=20000.0, active=True)
        loop = HapticLoop(pc, device=dev, wall=wall, port=port, sensing=sensing, tick=tick)
        loop.reset(target=(0.0, 0.0, dev.home[2] - 0.05))
        slide = (0.0, 0.0, 0.02)
    else:
        wall = Wall(height=WALL, active=True)
        loop = HapticLoop(pc, wall=wall, port=port, sensing=sensing, tick=tick)
        loop.reset(position=(0.0, 0.0, WALL + 0.003), target=(0.0, 0.0, WALL - 0.05))
        slide = (0.08, -0.03, 0.0)
    loop.enable_trace(ticks)
    stats = []
    for k in range(ticks // 20):
        if k == ticks // 40:
            loop.set_target_velocity(slide)  # the slide
        stats.append(loop.run(20))
    return loop, loop.trace, stats


def assert_same(a: dict, b: dict, rtol: float, atol: float) -> None:
    for f in FIELDS:
        np.testing.assert_allclose(a[f], b[f], rtol=rtol, atol=atol, err_msg=f)


def assert_same_stats(sa, sb) -> None:
    """Every statistic of every run: counts exactly, sums to 1e-12."""
    for x, y in zip(sa, sb, strict=True):
        for f in dataclasses.fields(x):
            u, w = getattr(x, f.name), getattr(y, f.name)
            if isinstance(u, int):
                assert u == w, f.name
            else:
                assert u == pytest.approx(w, rel=1e-12, abs=1e-15), f.name


def assert_same_loops(lp, lc) -> None:
    """What the loop and its PC object hold after the episode."""
    for attr in ("last_force", "last_xdot", "last_x", "last_tau_cmd"):
        assert getattr(lc, attr) == pytest.approx(getattr(lp, attr), rel=1e-12, abs=1e-15), attr
    for attr in ("energy_true", "last_alpha", "last_alpha_o", "last_energy_after"):
        assert getattr(lc, attr) == pytest.approx(getattr(lp, attr), rel=1e-12, abs=1e-15), attr
    # the Python PC object carries on from where the kernel left it
    assert lc.pc.energy == pytest.approx(lp.pc.energy, rel=1e-12, abs=1e-15)
    if lp.pc.uses_geometry:  # and holds the geometry the driven tick left it
        if lp.pc._pull is None:
            assert lc.pc._pull is None
        else:
            np.testing.assert_allclose(lc.pc._pull, lp.pc._pull, rtol=1e-12)
        np.testing.assert_allclose(lc.pc._inertia, lp.pc._inertia, rtol=1e-12)


#: (device, port): the slider's two ports are one (J = 1), so it runs the joint one only.
DEVICE_PORTS = [("delta", "joint"), ("delta", "cartesian"), ("slider", "joint")]


@pytest.mark.parametrize(("device", "port"), DEVICE_PORTS)
@pytest.mark.parametrize("sensing", [None, "realistic"])
@pytest.mark.parametrize("observer", ["displacement", "power"])
@pytest.mark.parametrize("name", CASES)
def test_compiled_equals_driven(name: str, observer: str, port: str, sensing, device) -> None:
    assert kernels.kernel_spec(make(name)) is not None  # every built-in PC has a kernel form
    lp, a, sa = episode("python", name, port, sensing, observer=observer, device=device)
    lc, b, sb = episode("compiled", name, port, sensing, observer=observer, device=device)
    assert (lp.tick_kind, lc.tick_kind) == ("python", "compiled")
    assert a["contact"].mean() > 0.3  # the episode did press on the wall
    assert_same(a, b, rtol=1e-12, atol=1e-12)
    assert_same_stats(sa, sb)
    assert_same_loops(lp, lc)


@pytest.mark.parametrize("sensing", [{"velocity": "lsq"}, {"delay_ticks": 3}])
def test_compiled_equals_driven_with_more_sensing(sensing) -> None:
    for pc in ("prioritized-box", "tdpa", "prioritized-active-set"):
        lp, a, sa = episode("python", pc, sensing=sensing)
        lc, b, sb = episode("compiled", pc, sensing=sensing)
        assert_same(a, b, rtol=1e-12, atol=1e-12)
        assert_same_stats(sa, sb)
        assert_same_loops(lp, lc)


def test_the_ticks_can_alternate() -> None:
    """Half an episode compiled, half in Python: the state handed over is complete."""
    _l, ref, _ = episode("python", "prioritized-box-sampled", sensing="realistic")
    loop = HapticLoop(
        make_controller("prioritized-box-sampled"),
        wall=Wall(height=WALL, active=True),
        sensing="realistic",
    )
    loop.reset(position=(0.0, 0.0, WALL + 0.003), target=(0.0, 0.0, WALL - 0.05))
    loop.enable_trace(2000)
    for k in range(100):
        if k == 50:
            loop.set_target_velocity((0.08, -0.03, 0.0))
        loop.tick_mode = "compiled" if k % 2 else "python"
        loop.run(20)
    assert_same(ref, loop.trace, rtol=1e-12, atol=1e-12)


def test_a_pickled_or_reset_loop_carries_no_stale_compiled_state() -> None:
    """The loop's state lives in its arrays alone: pickling mid-episode and going on, or a
    reset followed by a new episode, gives the trajectory of an uninterrupted loop."""
    import pickle

    _l, ref, _ = episode("compiled", "prioritized-active-set", sensing="realistic")
    loop = HapticLoop(
        make_controller("prioritized-active-set"),
        wall=Wall(height=WALL, active=True),
        sensing="realistic",
        tick="compiled",
    )
    for _attempt in range(2):  # the second episode starts from a reset after compiled runs
        loop.reset(position=(0.0, 0.0, WALL + 0.003), target=(0.0, 0.0, WALL - 0.05))
        loop.enable_trace(2000)
        for k in range(100):
            if k == 50:
                loop.set_target_velocity((0.08, -0.03, 0.0))
            if k == 70:
                loop = pickle.loads(pickle.dumps(loop))
            loop.run(20)
        assert_same(ref, loop.trace, rtol=1e-12, atol=1e-12)


class MyBox(PrioritizedBox):
    """A plug-in: a subclass of a built-in (it may override anything, so it has no kernel)."""

    name = "my-box"


def test_plugin_runs_through_the_driven_tick() -> None:
    pc = MyBox(ts=2e-4)
    assert kernels.kernel_spec(pc) is None
    loop, tr, _ = episode("auto", pc)
    assert loop.tick_kind == "python"
    _l, ref, _ = episode("compiled", "prioritized-box")
    assert_same(tr, ref, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="has no compiled kernel"):
        HapticLoop(MyBox(ts=2e-4), tick="compiled").run(1)


def test_a_changed_pc_kernel_drops_the_ticks_stale_machine_code(tmp_path):
    """numba keys the stages' cache on loop/stages.py alone; the stamp of its dependencies'
    digest (the PC kernels, the kinematics, the state layout) beside the cache empties it when
    they change."""

    class FakeCache:
        cache_path = str(tmp_path / "cache")
        flushed = 0

        def flush(self):
            self.flushed += 1

    class FakeDispatcher:
        _cache = FakeCache()

    d = FakeDispatcher()
    assert loop_stages.refresh_stale_cache((d,)) is True  # no stamp yet
    stamp = tmp_path / "cache" / loop_stages.DEPENDENCY_STAMP
    assert stamp.read_text() == loop_stages.dependency_digest()
    assert loop_stages.refresh_stale_cache((d,)) is False  # same sources: the cache is kept
    assert d._cache.flushed == 1
    stamp.write_text("digest of older sources")
    assert loop_stages.refresh_stale_cache((d,)) is True
    assert d._cache.flushed == 2 and stamp.read_text() == loop_stages.dependency_digest()
