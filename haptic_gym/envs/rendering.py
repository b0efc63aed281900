"""What a person sees: the ``front`` camera's frames of the device, and where things land in them.

:class:`FrameRenderer` draws the simulation's current state from a copy of its positions (a
render-only ``MjData``), so rendering never writes to the data the haptic loop integrates:
an episode's numbers are the same with and without frames. :func:`outline_points` and
:func:`project` say where the device's and the wall's extremities land in a frame (pixels),
which is how the tests check that nothing is cropped. :class:`EnvView` is an env's side of it:
the ``"rgb_array"`` renderer or the ``"human"`` viewer, made on first use.

Needs MuJoCo's renderer (``MUJOCO_GL=egl`` headless) for :class:`FrameRenderer` only.
"""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np

__all__ = [
    "CAMERA",
    "EnvView",
    "FrameRenderer",
    "copy_pose",
    "drop_import_tracebacks",
    "has_display",
    "outline_points",
    "project",
    "release_heap",
    "render_modes",
    "shown_geoms",
]

#: The camera every ``"rgb_array"`` frame is taken from (``envs/delta.xml``).
CAMERA = "front"

#: Points sampled around each circular edge (cylinder caps, capsule and sphere ends).
_RIM = 16


def shown_geoms(model: mujoco.MjModel) -> list[int]:
    """Ids of the geoms a frame must show whole: every geom but the floor (the device's base,
    capstans, arms, forearms, platform and handle, the hand target and the wall plate)."""
    return [i for i in range(model.ngeom) if model.geom(i).name != "floor"]


def _circle(radius: float, z: float) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, _RIM, endpoint=False)
    return np.stack([radius * np.cos(a), radius * np.sin(a), np.full(_RIM, z)], axis=1)


def _local_outline(gtype: int, size: np.ndarray) -> np.ndarray:
    """Points on a geom's surface, in its frame, whose hull bounds it (to within the rim)."""
    g = mujoco.mjtGeom
    if gtype == g.mjGEOM_BOX:
        s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        return s * size[:3]
    if gtype == g.mjGEOM_CYLINDER:
        r, h = float(size[0]), float(size[1])
        return np.concatenate([_circle(r, -h), _circle(r, h)])
    if gtype in (g.mjGEOM_CAPSULE, g.mjGEOM_SPHERE):
        r = float(size[0])
        h = float(size[1]) if gtype == g.mjGEOM_CAPSULE else 0.0
        pts = []
        for z in (-h, h):  # each end's sphere: its three great circles' extremes
            pts.append(_circle(r, z))
            pts.append(np.array([[0.0, 0.0, z - r], [0.0, 0.0, z + r]]))
            a = np.linspace(0.0, 2.0 * math.pi, _RIM, endpoint=False)
            pts.append(np.stack([r * np.cos(a), np.zeros(_RIM), z + r * np.sin(a)], axis=1))
            pts.append(np.stack([np.zeros(_RIM), r * np.cos(a), z + r * np.sin(a)], axis=1))
        return np.concatenate(pts)
    raise ValueError(f"outline of geom type {gtype} is not implemented")


def outline_points(
    model: mujoco.MjModel, data: mujoco.MjData, geoms: list[int] | None = None
) -> np.ndarray:
    """World positions (m, shape ``(n, 3)``) on the surfaces of ``geoms`` (default
    :func:`shown_geoms`) at ``data``'s pose (``data.geom_xpos``/``geom_xmat`` as the last
    forward pass left them): box corners, cylinder rims, capsule and sphere ends."""
    ids = shown_geoms(model) if geoms is None else geoms
    out = []
    for i in ids:
        local = _local_outline(int(model.geom_type[i]), model.geom_size[i])
        rot = data.geom_xmat[i].reshape(3, 3)
        out.append(data.geom_xpos[i] + local @ rot.T)
    return np.concatenate(out)


def project(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    points: np.ndarray,
    width: int,
    height: int,
    camera: str = CAMERA,
) -> np.ndarray:
    """Pixel coordinates ``(u, v)`` of world ``points`` (m) in a ``width``×``height`` frame of
    ``camera`` (a pinhole with the camera's vertical field of view ``fovy``, square pixels;
    ``u`` from the left edge, ``v`` from the top edge, pixel centres at ``k + 0.5``).

    Points behind the camera get ``nan``.
    """
    cam = model.camera(camera).id
    pos = data.cam_xpos[cam]
    rot = data.cam_xmat[cam].reshape(3, 3)  # columns: right, up, backwards
    pc = (np.asarray(points, dtype=np.float64) - pos) @ rot
    depth = -pc[:, 2]
    f = 0.5 * height / math.tan(math.radians(float(model.cam_fovy[cam])) / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = 0.5 * width + f * pc[:, 0] / depth
        v = 0.5 * height - f * pc[:, 1] / depth
    behind = depth <= 0.0
    u[behind] = np.nan
    v[behind] = np.nan
    return np.stack([u, v], axis=1)


def copy_pose(model: mujoco.MjModel, src: mujoco.MjData, dst: mujoco.MjData) -> mujoco.MjData:
    """Copy ``src``'s positions (``qpos``, mocap poses) into ``dst`` and run ``dst``'s position
    kinematics and camera poses (``mj_kinematics``, ``mj_camlight``); ``src`` is only read.

    Returns:
        ``dst``, posed as ``src`` is now.
    """
    dst.qpos[:] = src.qpos
    dst.mocap_pos[:] = src.mocap_pos
    dst.mocap_quat[:] = src.mocap_quat
    mujoco.mj_kinematics(model, dst)
    mujoco.mj_camlight(model, dst)
    return dst


class FrameRenderer:
    """RGB frames of a live simulation, drawn from a render-only copy of its positions.

    :meth:`render` copies the pose of ``data`` into its own ``MjData`` (:func:`copy_pose`)
    and draws that; the simulation's ``data`` is only read.

    Args:
        model: The model (shared with the simulation: the wall plate's drawn height lives
            in it).
        width, height: Frame size (pixels).
        camera: Camera name.
    """

    def __init__(
        self, model: mujoco.MjModel, width: int, height: int, camera: str = CAMERA
    ) -> None:
        self.model = model
        self.camera = camera
        self.data = mujoco.MjData(model)
        # the offscreen buffer must hold the frame (a drawing setting: no effect on physics)
        vis = model.vis.global_
        vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
        self._renderer = mujoco.Renderer(model, height, width)

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """The frame of ``data``'s current pose (uint8, height × width × 3)."""
        pose = copy_pose(self.model, data, self.data)
        self._renderer.update_scene(pose, camera=self.camera)
        return self._renderer.render()

    def close(self) -> None:
        """Release the GL context and give the heap it used back (safe to call twice)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
            release_heap()


#: ``(module, attribute)`` of exceptions that libraries keep from an optional import that
#: failed. The exception's traceback holds every frame of the import, and those frames their
#: locals: PyOpenGL (imported by MuJoCo's EGL and OSMesa backends) keeps the
#: ``ModuleNotFoundError`` of ``OpenGL_accelerate``, and when that import ran inside
#: ``gym.make`` (the first env of a process imports MuJoCo), ``make``'s frame, and through it
#: that first env (its model, loop, trace buffer), stayed alive for the life of the process.
IMPORT_ERRORS_KEPT: tuple[tuple[str, str], ...] = (("OpenGL._dispatch", "_IMPORT_ERROR"),)


def drop_import_tracebacks() -> int:
    """Cut the tracebacks of :data:`IMPORT_ERRORS_KEPT` (the exceptions and their messages
    stay), so that the frames of the import that failed, and what they held, can be freed.

    Returns:
        How many tracebacks were cut.
    """
    import sys

    n = 0
    for mod_name, attr in IMPORT_ERRORS_KEPT:
        err = getattr(sys.modules.get(mod_name), attr, None)
        while isinstance(err, BaseException):
            if err.__traceback__ is not None:
                err.__traceback__ = None
                n += 1
            err = err.__context__
    return n


def release_heap() -> bool:
    """Return the C heap's free pages to the system (glibc's ``malloc_trim(0)``).

    A software GL context (Mesa's llvmpipe, what EGL and OSMesa give on a machine without a
    GPU) runs its own threads, each with its own malloc arena; what they free when the
    context is destroyed stays in those arenas, so every renderer made and closed left the
    process a few hundred kB to ~2 MB larger (``tests/test_render_memory.py``). Trimming
    after a close gives it back. Without glibc this does nothing.

    Returns:
        Whether the heap was trimmed.
    """
    global _MALLOC_TRIM
    if _MALLOC_TRIM is None:
        import ctypes

        try:
            _MALLOC_TRIM = ctypes.CDLL(None).malloc_trim
        except (OSError, AttributeError):  # not glibc (musl, macOS)
            _MALLOC_TRIM = False
    if not _MALLOC_TRIM:
        return False
    _MALLOC_TRIM(0)
    return True


_MALLOC_TRIM = None


def has_display() -> bool:
    """Whether a display exists (``DISPLAY`` or ``WAYLAND_DISPLAY`` is set)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def render_modes() -> list[str]:
    """The render modes an env offers: ``"human"`` needs a display (``mujoco.viewer`` over GLFW
    aborts the process without one), ``"rgb_array"`` is always there."""
    return ["human", "rgb_array"] if has_display() else ["rgb_array"]


class EnvView:
    """An env's frames: a :class:`FrameRenderer` for ``"rgb_array"``, a passive
    ``mujoco.viewer`` for ``"human"``, each made on first use and dropped when pickled.

    Args:
        mode: ``"rgb_array"`` or ``"human"``.
        width, height: Frame size for ``"rgb_array"`` (pixels).
    """

    def __init__(self, mode: str, width: int, height: int) -> None:
        self.mode = mode
        self.width, self.height = width, height
        self._renderer: FrameRenderer | None = None
        self._viewer = None

    def render(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray | None:
        """The frame of ``data``'s pose (``"rgb_array"``, uint8 H×W×3) or a viewer sync
        (``"human"``, returns ``None``); ``data`` is only read."""
        if self.mode == "rgb_array":
            if self._renderer is None:
                self._renderer = FrameRenderer(model, self.width, self.height)
                drop_import_tracebacks()  # the GL backend may have been imported just now
            return self._renderer.render(data)
        if self._viewer is None:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(model, data)
        self._viewer.sync()
        return None

    def close(self) -> None:
        """Release the renderer / viewer (safe to call twice)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_renderer"] = None
        state["_viewer"] = None
        return state
