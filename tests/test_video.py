"""What a person sees: frames that show the whole device, and ``run --video`` (issue 15).

The no-crop check projects the outlines of the device's and the wall's geoms through the
``front`` camera (no OpenGL needed); a segmentation render checks that projection against
what MuJoCo draws. The video tests need the ``video`` extra and an OpenGL context
(``MUJOCO_GL=egl``) and skip, saying which is missing, without them.
"""

from __future__ import annotations

import importlib.util
import itertools
import json
import os

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from haptic_gym.cli import main
from haptic_gym.device.model import DeltaDevice
from haptic_gym.envs.rendering import copy_pose, outline_points, project, shown_geoms
from haptic_gym.validation import EXTRAS, ConfigError

#: The env's default frame (pixels).
W = H = 480
#: Least distance of any outline point from the frame's edge (pixels): 3% of 480.
MARGIN = 14.0
#: The handle's target box (m) at the default wall (-0.17 m): x, y in ±0.06, z in [-0.27, -0.11].
BOX_LO = np.array([-0.06, -0.06, -0.27])
BOX_HI = np.array([0.06, 0.06, -0.11])


def _gl_problem() -> str | None:
    from haptic_gym.video import require_gl

    try:
        require_gl()
    except ConfigError as exc:
        return str(exc)
    return None


_HAS_VIDEO = all(importlib.util.find_spec(m) is not None for m in EXTRAS["video"])
_GL = _gl_problem()
needs_gl = pytest.mark.skipif(_GL is not None, reason=f"no OpenGL context: {_GL}")
needs_video = pytest.mark.skipif(
    not _HAS_VIDEO, reason="the video extra is missing: pip install 'haptic-gym[video]'"
)


# ----------------------------------------------------------------------------- framing
@pytest.fixture(scope="module")
def posed():
    """A device, a render-only data and a function that poses both at a handle position."""
    dev = DeltaDevice()
    view = mujoco.MjData(dev.model)

    def pose(handle, target, wall: float) -> mujoco.MjData:
        dev.assemble(tuple(handle))
        dev.set_wall_height(wall)
        dev.set_hand_target(tuple(target))
        return copy_pose(dev.model, dev.data, view)

    yield dev, pose
    dev.set_wall_height(-0.17)


def _pixels(model, data, width: int = W, height: int = H) -> np.ndarray:
    return project(model, data, outline_points(model, data), width, height)


def _assert_inside(uv: np.ndarray, width: int = W, height: int = H) -> None:
    assert np.all(np.isfinite(uv)), "an outline point is behind the camera"
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    room = min(lo[0], lo[1], width - hi[0], height - hi[1])
    assert room >= MARGIN, f"outline spans u {lo[0]:.1f}..{hi[0]:.1f}, v {lo[1]:.1f}..{hi[1]:.1f}"


_CORNERS = [np.where(np.array(c), BOX_HI, BOX_LO) for c in itertools.product((0, 1), repeat=3)]


@pytest.mark.parametrize("corner", range(8))
@pytest.mark.parametrize("wall", [-0.27, -0.17, -0.11])
def test_box_corners_are_framed(posed, corner: int, wall: float) -> None:
    """The handle at each corner of the target box, the wall plate high, default and low."""
    dev, pose = posed
    data = pose(_CORNERS[corner], _CORNERS[7 - corner], wall)
    _assert_inside(_pixels(dev.model, data))


unit = st.floats(0.0, 1.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(h=st.tuples(unit, unit, unit), t=st.tuples(unit, unit, unit), w=unit)
@example(h=(0.5, 0.5, 1.0), t=(0.5, 0.5, 1.0), w=0.5)  # home-ish, handle at the top
def test_every_pose_is_framed(posed, h, t, w) -> None:
    """Any handle position and hand target in the box, any wall height in -0.27..-0.11 m."""
    dev, pose = posed
    span = BOX_HI - BOX_LO
    data = pose(BOX_LO + span * np.array(h), BOX_LO + span * np.array(t), -0.27 + 0.16 * w)
    _assert_inside(_pixels(dev.model, data))


def test_outline_covers_every_shown_geom(posed) -> None:
    """The outline has points of every geom but the floor (so a cropped base would count)."""
    dev, _pose = posed
    names = {dev.model.geom(i).name for i in shown_geoms(dev.model)}
    assert {"base", "wall", "platform", "handle", "hand_target"} <= names
    assert {f"{p}_{i}" for p in ("upper", "capstan", "fore") for i in range(3)} <= names
    assert "floor" not in names


@needs_gl
@pytest.mark.parametrize("corner", [0, 3, 7])
def test_projection_matches_the_drawn_frame(posed, corner: int) -> None:
    """The projected outline's box is the box of the pixels MuJoCo draws for those geoms
    (within 3 px), so the no-crop check measures the real frame."""
    dev, pose = posed
    model = dev.model
    data = pose(_CORNERS[corner], _CORNERS[corner], -0.17)
    uv = _pixels(model, data)
    with mujoco.Renderer(model, H, W) as r:
        r.enable_segmentation_rendering()
        r.update_scene(data, camera="front")
        seg = r.render()
    shown = np.isin(seg[..., 0], shown_geoms(model)) & (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM)
    rows, cols = np.nonzero(shown)
    drawn = np.array([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1], float)
    projected = np.array([*uv.min(axis=0), *uv.max(axis=0)])
    np.testing.assert_allclose(drawn, projected, atol=3.0)


def test_the_old_camera_was_cropped(posed) -> None:
    """The check can fail: the camera before issue 15 puts the base's top out of the frame."""
    dev, pose = posed
    model = dev.model
    cam = model.camera("front").id
    saved = model.cam_pos[cam].copy(), model.cam_quat[cam].copy()
    try:
        model.cam_pos[cam] = (0.45, -0.45, 0.0)
        rot = np.array([[0.7071, 0.7071, 0.0], [-0.25, 0.25, 0.935], [0.0, 0.0, 0.0]])
        rot[2] = np.cross(rot[0], rot[1])
        rot /= np.linalg.norm(rot, axis=1, keepdims=True)
        mujoco.mju_mat2Quat(model.cam_quat[cam], rot.T.flatten())
        data = pose((0.0, 0.0, -0.15), (0.0, 0.0, -0.15), -0.17)
        uv = _pixels(model, data)
        assert uv[:, 1].min() < 0.0  # above the top edge
    finally:
        model.cam_pos[cam], model.cam_quat[cam] = saved


@needs_gl
def test_frames_larger_than_the_model_buffer() -> None:
    """A 1280×720 frame (the model's offscreen buffer is 640×480) renders a scene."""
    from haptic_gym.envs.haptic_wall import HapticWallEnv

    env = HapticWallEnv(render_mode="rgb_array", width=1280, height=720)
    env.reset(seed=0)
    img = env.render()
    env.close()
    assert img.shape == (720, 1280, 3) and img.std() > 5.0


# ----------------------------------------------------------------------------- video
def _frames(path: str) -> tuple[int, tuple[int, int], float]:
    import imageio.v2 as imageio

    with imageio.get_reader(path) as reader:
        meta = reader.get_meta_data()
        n = sum(1 for _ in reader)
    return n, tuple(meta["size"]), float(meta["fps"])


@needs_video
@needs_gl
def test_run_video_frame_count_and_size(tmp_path, capsys) -> None:
    """0.2 s of approach-hold at 50 frames/s: 10 frames of 480×480, and the same metrics as
    the run without a video."""
    out = tmp_path / "ep.mp4"
    argv = ["run", "--scenario", "approach-hold", "--duration", "0.2", "--json"]
    assert main([*argv, "--video", str(out)]) == 0
    with_video = json.loads(capsys.readouterr().out)
    assert main(argv) == 0
    without = json.loads(capsys.readouterr().out)
    assert _frames(str(out)) == (10, (W, H), 50.0)
    assert with_video["metrics"] == without["metrics"]


@needs_video
@needs_gl
@pytest.mark.parametrize(
    ("rate", "seconds", "fps", "frames"),
    [(250.0, 0.2, 50, 10), (125.0, 0.2, 50, 10), (50.0, 0.1, 25, 2), (1000.0, 0.01, 50, 1)],
)
def test_frames_follow_the_loop_clock(tmp_path, rate, seconds, fps, frames) -> None:
    """⌊T·fps⌋ frames whatever the operator rate (one of the last state if none is due), and
    the last frame is the final state's render (within H.264's loss)."""
    from haptic_gym.video import EpisodeVideo

    path = str(tmp_path / "ep.mp4")
    env = gym.make(
        "HapticWall-v0", render_mode="rgb_array", operator_rate=rate, episode_seconds=seconds
    )
    env = EpisodeVideo(env, path, fps=fps)
    env.reset(seed=1)
    done = False
    while not done:
        _o, _r, term, trunc, _i = env.step(np.array([0.3, -0.2, -1.0], np.float32))
        done = term or trunc
    last = env.env.render()
    env.close()
    assert env.frames == frames
    assert _frames(path)[:2] == (frames, (W, H))
    import imageio.v2 as imageio

    decoded = imageio.mimread(path)[-1].astype(float)
    assert np.mean(np.abs(decoded - last)) < 3.0


@needs_video
@needs_gl
def test_video_leaves_the_trace_bit_identical(tmp_path) -> None:
    """Rendering reads the simulation only: every trace column is bit-equal with a video."""
    from haptic_gym.operators.rollout import rollout
    from haptic_gym.scenarios import make_scenario_env
    from haptic_gym.video import EpisodeVideo

    def trace(video: bool):
        env, op = make_scenario_env(
            "prioritized-box",
            "tap",
            duration=0.4,
            **({"render_mode": "rgb_array"} if video else {}),
        )
        if video:
            env = EpisodeVideo(env, str(tmp_path / "tap.mp4"))
        tr, _info = rollout(env, op, seed=3)
        return tr

    plain, filmed = trace(False), trace(True)
    assert plain.keys() == filmed.keys()
    for k, v in plain.items():
        if isinstance(v, np.ndarray):
            assert np.array_equal(v, filmed[k]), k  # bit-identical is the claim, not close
        else:
            assert v == filmed[k], k
    assert _frames(str(tmp_path / "tap.mp4"))[0] == 20


# ----------------------------------------------------------------------------- refusals
def _refused(argv: list[str], capsys) -> str:
    """Exit status 2 (argparse's ``SystemExit`` or ``main``'s return) and one line on stderr."""
    try:
        status = main(argv)
    except SystemExit as exc:
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("name", ["ep.avi", "ep", "ep.mp4.txt"])
def test_video_path_must_be_mp4(tmp_path, capsys, name: str) -> None:
    err = _refused(["run", "--duration", "0.01", "--video", str(tmp_path / name)], capsys)
    assert ".mp4" in err and not os.listdir(tmp_path)


def test_video_folder_must_exist(tmp_path, capsys) -> None:
    err = _refused(["run", "--duration", "0.01", "--video", str(tmp_path / "no" / "a.mp4")], capsys)
    assert "does not exist" in err and not (tmp_path / "no").exists()


def test_video_never_overwrites(tmp_path, capsys) -> None:
    old = tmp_path / "old.mp4"
    old.write_bytes(b"keep me")
    err = _refused(["run", "--duration", "0.01", "--video", str(old)], capsys)
    assert "already exists" in err and old.read_bytes() == b"keep me"


def test_video_is_refused_before_any_work_without_the_extra(tmp_path, capsys, monkeypatch):
    import haptic_gym.scenarios

    monkeypatch.setitem(EXTRAS, "video", ("haptic_gym_no_such_module",))

    def no_work(*a, **k):
        raise AssertionError("the episode was set up before the refusal")

    monkeypatch.setattr(haptic_gym.scenarios, "make_scenario_env", no_work)
    err = _refused(["run", "--video", str(tmp_path / "a.mp4")], capsys)
    assert "pip install 'haptic-gym[video]'" in err and not os.listdir(tmp_path)


@needs_video
def test_video_is_refused_without_opengl(tmp_path, capsys, monkeypatch) -> None:
    def no_gl(*a, **k):
        raise mujoco.FatalError("an OpenGL platform library has not been loaded")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    err = _refused(["run", "--video", str(tmp_path / "a.mp4")], capsys)
    assert "MUJOCO_GL" in err and not os.listdir(tmp_path)


@needs_video
@needs_gl
def test_closing_a_video_twice_keeps_it(tmp_path) -> None:
    """``rollout`` closes the env; a caller that closes it again must not write a new
    one-frame file over the video (found by ``stress --video``)."""
    from haptic_gym.operators.rollout import rollout
    from haptic_gym.scenarios import make_scenario_env
    from haptic_gym.video import EpisodeVideo

    env, op = make_scenario_env("tdpa", "approach-hold", duration=0.2, render_mode="rgb_array")
    video = EpisodeVideo(env, str(tmp_path / "v.mp4"), fps=50)
    rollout(video, op, 0, progress=False)
    video.close()
    assert _frames(str(tmp_path / "v.mp4")) == (10, (W, H), 50.0)
