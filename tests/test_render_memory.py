"""Rendering does not grow the process: make / render / close cycles of ``HapticWall-v0``.

A software GL context (Mesa's llvmpipe behind EGL or OSMesa) frees its memory into its
threads' malloc arenas, which glibc keeps; :func:`haptic_gym.envs.rendering.release_heap`
(called by every renderer's ``close``) trims them. Skipped, saying why, where no GL backend
gives a context.
"""

from __future__ import annotations

import gc
import os
import warnings

import pytest

mujoco = pytest.importorskip("mujoco")
gym = pytest.importorskip("gymnasium")

import haptic_gym  # noqa: E402,F401  (registers the env ids)
from haptic_gym.envs import rendering  # noqa: E402


def _gl_error() -> str | None:
    model = mujoco.MjModel.from_xml_string("<mujoco/>")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mujoco.Renderer(model, 1, 1).close()
    except Exception as exc:
        return f"{type(exc).__name__}: {exc}"
    return None


GL_ERROR = _gl_error()
needs_gl = pytest.mark.skipif(
    GL_ERROR is not None,
    reason=f"no OpenGL context with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}: {GL_ERROR}",
)


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def cycle() -> None:
    env = gym.make("HapticWall-v0", render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == (480, 480, 3)
    env.close()


def test_closing_a_renderer_trims_the_heap(monkeypatch) -> None:
    calls = []
    monkeypatch.setattr(rendering, "release_heap", lambda: calls.append(1) or True)

    class FakeRenderer:
        def close(self) -> None:
            calls.append(0)

    r = rendering.FrameRenderer.__new__(rendering.FrameRenderer)
    r._renderer = FakeRenderer()
    r.close()
    r.close()  # twice: nothing more
    assert calls == [0, 1]


def test_the_first_env_of_a_process_is_freed(tmp_path) -> None:
    # in a fresh process the first gym.make imports MuJoCo and (under EGL/OSMesa) PyOpenGL,
    # which keeps an ImportError whose traceback held make's frame and so that env, for good
    import subprocess
    import sys

    code = (
        "import gc, weakref, gymnasium as gym, haptic_gym\n"
        "env = gym.make('HapticWall-v0')\n"
        "env.reset(seed=0)\n"
        "w = weakref.ref(env.unwrapped)\n"
        "env.close(); del env; gc.collect()\n"
        "print('alive' if w() is not None else 'freed')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, check=True).stdout.split()  # fmt: skip
    assert out[-1] == "freed"


def test_import_tracebacks_are_cut(monkeypatch) -> None:
    import sys
    import types

    try:
        import no_such_module_here  # noqa: F401
    except ImportError as exc:
        err = exc
    fake = types.ModuleType("fake_gl")
    fake.KEPT = err
    monkeypatch.setitem(sys.modules, "fake_gl", fake)
    monkeypatch.setattr(rendering, "IMPORT_ERRORS_KEPT", (("fake_gl", "KEPT"),))
    assert err.__traceback__ is not None
    assert rendering.drop_import_tracebacks() == 1
    assert err.__traceback__ is None and "no_such_module_here" in str(err)
    assert rendering.drop_import_tracebacks() == 0


@pytest.mark.slow
@needs_gl
@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="reads /proc/self/statm")
def test_make_render_close_cycles_do_not_grow_the_process() -> None:
    # measured here (2 shared cores, llvmpipe EGL): without the heap trim 50 cycles grew RSS
    # by 5.2 MB (250: 245 -> 252 MB; with tracemalloc on, 30 cycles +56 MB); with it, 50
    # cycles +0.5 MB (250: 208.5 -> 209.7 MB). The host: 250 cycles 317 -> 395 MB.
    for _ in range(3):  # warm up: first contexts, compiled shaders, numba, imports
        cycle()
    gc.collect()
    start = rss_mb()
    for _ in range(60):
        cycle()
    gc.collect()
    grown = rss_mb() - start
    assert grown < 3.0, f"60 make/render/close cycles grew RSS by {grown:.1f} MB"
