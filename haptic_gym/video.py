"""A video of an episode: ``haptic-gym run ... --video FILE.mp4`` and :class:`EpisodeVideo`.

Frames are the env's ``"rgb_array"`` frames (the ``front`` camera,
:mod:`haptic_gym.envs.rendering`), taken at :data:`VIDEO_FPS` frames per second of simulated
time: frame ``n`` (``n = 1 … ⌊T·fps⌋`` for an episode of ``T`` s) shows the state after the
operator step during which the clock reaches ``n / fps`` (at the default 250 Hz operator rate:
after every 5th step, i.e. every 100th tick of the 5 kHz loop), so the video plays in real
time. An episode shorter than one frame period gets one frame of its last state. Rendering
reads the simulation and never writes to it: the trace is bit-identical with and without a
video.

Needs the ``video`` extra (``pip install 'haptic-gym[video]'``: imageio and imageio-ffmpeg,
which ships its own ffmpeg binary) and an OpenGL context for MuJoCo's renderer
(``MUJOCO_GL=egl`` on a machine without a display).
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np

from haptic_gym.loop import LOOP_RATE
from haptic_gym.validation import ConfigError, check_int, require_extra

__all__ = ["VIDEO_FPS", "EpisodeVideo", "require_gl", "require_video"]

#: Frames per second of simulated time (the env's ``metadata["render_fps"]``).
VIDEO_FPS = 50


def require_gl() -> None:
    """Check that MuJoCo can open an offscreen OpenGL context (a 1×1 renderer).

    Raises:
        ConfigError: one line naming ``MUJOCO_GL`` and what failed.
    """
    import mujoco

    model = mujoco.MjModel.from_xml_string("<mujoco/>")
    try:
        with warnings.catch_warnings():  # GLFW warns before it fails; the error says it all
            warnings.simplefilter("ignore")
            mujoco.Renderer(model, 1, 1).close()
    except Exception as exc:  # each GL backend fails with its own exception type
        why = f"{type(exc).__name__}: {' '.join(str(exc).split())[:160]}"
        raise ConfigError(gl_failure(why)) from None


def gl_failure(why: str) -> str:
    """The one line for a failed OpenGL context: the backend MuJoCo actually uses (it reads
    ``MUJOCO_GL`` once, at import), the error, and what to do for that backend."""
    import os

    try:
        from mujoco.rendering.classic import gl_context

        used = str(getattr(gl_context, "_MUJOCO_GL", "")).lower() or "glfw"
    except ImportError:  # another mujoco layout: assume it read the variable as it is now
        used = os.environ.get("MUJOCO_GL", "").lower() or "glfw"
    now = os.environ.get("MUJOCO_GL")
    display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if used == "egl":
        fix = (
            "EGL found no usable device: install libegl1 and libegl-mesa0 (Debian), or set "
            "MUJOCO_GL=osmesa (libosmesa6)"
        )
    elif used == "osmesa":
        fix = "install libosmesa6 (Debian), or set MUJOCO_GL=egl (libegl1, libegl-mesa0)"
    elif not display:
        fix = "there is no display: set MUJOCO_GL=egl (or osmesa)"
    else:
        fix = f"the display {os.environ.get('DISPLAY', '')!r} gives no context: try MUJOCO_GL=egl"
    late = (
        f"; MUJOCO_GL is {now!r} now but MuJoCo was imported before it was set"
        if (now or "glfw").lower() not in (used, "1", "true", "on", "enable", "enabled")
        else ""
    )
    return (
        f"rendering needs an OpenGL context and MuJoCo's backend MUJOCO_GL={used!r} gives none "
        f"({why}){late}: {fix}"
    )


def require_video(purpose: str = "--video") -> None:
    """Check the ``video`` extra and the OpenGL context, before any work.

    Raises:
        ConfigError: ``<purpose> needs the video extra: pip install 'haptic-gym[video]'``, or
            the :func:`require_gl` message.
    """
    require_extra("video", purpose)
    require_gl()


class EpisodeVideo(gym.Wrapper):
    """Write the frames of an ``"rgb_array"`` env's episode to an mp4 (H.264) file.

    The clock is the haptic loop's tick counter (``env.unwrapped.loop.tick``, 5 kHz), so the
    frame times do not depend on the operator rate. Each :meth:`reset` restarts the clock;
    the frames of every episode the wrapper sees go to the same file, which :meth:`close`
    finishes. The file is written as the episode runs.

    Args:
        env: A ``HapticWall-v0`` env made with ``render_mode="rgb_array"`` (its frame size is
            the video's; the default 480×480 is a multiple of ffmpeg's 16-pixel blocks).
        path: The ``.mp4`` file.
        fps: Frames per second of simulated time, 1 to 1000.

    Raises:
        ConfigError: Without the ``video`` extra, for an env without ``"rgb_array"``, or a bad
            ``fps``.
    """

    def __init__(self, env: gym.Env, path: str, fps: int = VIDEO_FPS) -> None:
        require_extra("video", "EpisodeVideo")
        super().__init__(env)
        base = env.unwrapped
        if getattr(base, "render_mode", None) != "rgb_array" or not hasattr(base, "loop"):
            raise ConfigError(
                "EpisodeVideo needs a haptic_gym env made with render_mode='rgb_array', got "
                f"{type(base).__name__} with render_mode={getattr(base, 'render_mode', None)!r}"
            )
        self.path = str(path)
        self.fps = check_int("fps", fps, lo=1, hi=1000)
        self.frames = 0  #: frames written so far
        self._due = 0  # frames of the current episode written
        self._writer: Any = None
        self._closed = False

    def _write(self, frame: np.ndarray, count: int = 1) -> None:
        if self._writer is None:
            import imageio.v2 as imageio

            self._writer = imageio.get_writer(
                self.path,
                format="FFMPEG",
                fps=self.fps,
                codec="libx264",
                pixelformat="yuv420p",
                quality=7,
                macro_block_size=16,
                ffmpeg_log_level="error",
            )
        for _ in range(count):
            self._writer.append_data(frame)
        self.frames += count

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the env and the frame clock."""
        out = self.env.reset(**kwargs)
        self._due = 0
        return out

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step the env, then write the frames whose time the step reached (0 or more; the
        same frame when one step spans several frame periods)."""
        out = self.env.step(action)
        due = self.env.unwrapped.loop.tick * self.fps // LOOP_RATE
        if due > self._due:
            self._write(self.env.render(), due - self._due)
            self._due = due
        return out

    def close(self) -> None:
        """Finish the file (one frame of the last state if none was due) and close the env;
        a second call does nothing (it used to write a new one-frame file over the video)."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._writer is None and self.env.unwrapped.loop.tick > 0:
                self._write(self.env.render())
            if self._writer is not None:
                self._writer.close()
                self._writer = None
        finally:
            super().close()
