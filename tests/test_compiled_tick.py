"""The compiled tick equals the Python tick: every built-in PC, both observers, both ports.

The kernel (:mod:`haptic_gym.loop.kernel`) mirrors :func:`haptic_gym.loop.tick.run_python`
operation for operation, so whole episodes agree to rounding (bit for bit in practice: the PC
kernels do the Python PCs' arithmetic, ``qp``'s dot products included). PCs that read the port
geometry (``prioritized-active-set``, ``qp`` built with ``geometry=True``) get the same pull
direction and inertia from both ticks. A plug-in PC runs through the Python tick; asking for the
compiled tick with one is refused in one line.
"""

from __future__ import annotations

import numpy as np
import pytest

from haptic_gym.loop import HapticLoop
from haptic_gym.passivity import BUILTIN, make_controller
from haptic_gym.passivity.controllers import PrioritizedBox
from haptic_gym.world.wall import Wall

kernel = pytest.importorskip("haptic_gym.loop.kernel")
if not kernel.AVAILABLE:
    pytest.skip("numba is not installed (pip install 'haptic-gym[fast]')", allow_module_level=True)

WALL = -0.17
FIELDS = ("q", "qdot", "f_ref", "f_cmd", "tau_cmd", "tau_applied", "energy_obs", "energy_true")


#: Every built-in PC, and qp once more with the port's pull direction (geometry=True).
CASES = [*BUILTIN, "qp-geometry"]


def make(name: str, observer: str = "displacement"):
    if name == "qp-geometry":
        return make_controller("qp", observer=observer, geometry=True)
    return make_controller(name, observer=observer)


def episode(tick, pc, port="joint", sensing=None, ticks=2000, observer="displacement"):
    """Approach, press and slide on the active wall, run in operator steps of 20 ticks."""
    loop = HapticLoop(
        make(pc, observer=observer) if isinstance(pc, str) else pc,
        wall=Wall(height=WALL, active=True),
        port=port,
        sensing=sensing,
        tick=tick,
    )
    loop.reset(position=(0.0, 0.0, WALL + 0.003), target=(0.0, 0.0, WALL - 0.05))
    loop.enable_trace(ticks)
    stats = []
    for k in range(ticks // 20):
        if k == ticks // 40:
            loop.set_target_velocity((0.08, -0.03, 0.0))  # the slide
        stats.append(loop.run(20))
    return loop, loop.trace, stats


def assert_same(a: dict, b: dict, rtol: float, atol: float) -> None:
    for f in FIELDS:
        np.testing.assert_allclose(a[f], b[f], rtol=rtol, atol=atol, err_msg=f)


@pytest.mark.parametrize("port", ["joint", "cartesian"])
@pytest.mark.parametrize("observer", ["displacement", "power"])
@pytest.mark.parametrize("name", CASES)
def test_compiled_equals_python(name: str, observer: str, port: str) -> None:
    assert kernel.supports(make(name))  # every built-in PC has a kernel form
    lp, a, sa = episode("python", name, port, observer=observer)
    lc, b, sb = episode("compiled", name, port, observer=observer)
    assert (lp.tick_kind, lc.tick_kind) == ("python", "compiled")
    assert a["contact"].mean() > 0.3  # the episode did press on the wall
    assert_same(a, b, rtol=1e-12, atol=1e-12)
    for x, y in zip(sa, sb, strict=True):
        assert x.ticks == y.ticks and x.contact_ticks == y.contact_ticks
        assert x.violation_ticks == y.violation_ticks
        assert x.dissipated == pytest.approx(y.dissipated, rel=1e-9, abs=1e-15)
    # the Python PC object carries on from where the kernel left it
    assert lc.pc.energy == pytest.approx(lp.pc.energy, rel=1e-9, abs=1e-15)
    assert lc.last_force == pytest.approx(lp.last_force, rel=1e-9, abs=1e-12)
    assert lc.last_xdot == pytest.approx(lp.last_xdot, rel=1e-9, abs=1e-12)
    if lp.pc.uses_geometry:  # and holds the geometry the Python tick left it
        if lp.pc._pull is None:
            assert lc.pc._pull is None
        else:
            np.testing.assert_allclose(lc.pc._pull, lp.pc._pull, rtol=1e-12)
        np.testing.assert_allclose(lc.pc._inertia, lp.pc._inertia, rtol=1e-12)


@pytest.mark.parametrize("sensing", ["realistic", {"velocity": "lsq"}, {"delay_ticks": 3}])
def test_compiled_equals_python_with_sensing(sensing) -> None:
    for pc in ("prioritized-box", "tdpa"):
        _lp, a, _ = episode("python", pc, sensing=sensing)
        _lc, b, _ = episode("compiled", pc, sensing=sensing)
        assert_same(a, b, rtol=1e-12, atol=1e-12)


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
    """Between compiled runs the loop's internal state lives in the kernel's arrays
    (CompiledTick.materialize): pickling mid-episode and going on, or a reset followed by a new
    episode, gives the trajectory of an uninterrupted loop."""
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


def test_plugin_runs_through_the_python_tick() -> None:
    pc = MyBox(ts=2e-4)
    assert not kernel.supports(pc)
    loop, tr, _ = episode("auto", pc)
    assert loop.tick_kind == "python"
    _l, ref, _ = episode("compiled", "prioritized-box")
    assert_same(tr, ref, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="has no compiled kernel"):
        HapticLoop(MyBox(ts=2e-4), tick="compiled").run(1)


def test_a_changed_pc_kernel_drops_the_ticks_stale_machine_code(tmp_path):
    """numba keys _run's cache on loop/kernel.py alone; the stamp of its dependencies' digest
    (the PC kernels, the kinematics) beside the cache empties it when they change."""
    from haptic_gym.loop import kernel as lk

    class FakeCache:
        cache_path = str(tmp_path / "cache")
        flushed = 0

        def flush(self):
            self.flushed += 1

    class FakeDispatcher:
        _cache = FakeCache()

    d = FakeDispatcher()
    assert lk.refresh_stale_cache(d) is True  # no stamp yet
    stamp = tmp_path / "cache" / lk.DEPENDENCY_STAMP
    assert stamp.read_text() == lk.dependency_digest()
    assert lk.refresh_stale_cache(d) is False  # same sources: the cache is kept
    assert d._cache.flushed == 1
    stamp.write_text("digest of older sources")
    assert lk.refresh_stale_cache(d) is True
    assert d._cache.flushed == 2 and stamp.read_text() == lk.dependency_digest()
