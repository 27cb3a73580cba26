"""Tests of lsevo.analysis.render: still images, the suite figure, gait GIFs, the GL backend
choice."""

import shutil

import mujoco
import numpy as np
import pytest
from PIL import Image

from lsevo.analysis import render
from lsevo.robots import suite
from lsevo.sim.config import SimConfig
from lsevo.sim.trial import speeds_c

SECONDS, FPS = 1.0, 20


def colourful(image: np.ndarray) -> np.ndarray:
    """Mask of the saturated pixels: the modules (the floor and sky are grey)."""
    rgb = image.astype(int)
    return rgb.max(axis=2) - rgb.min(axis=2) > 60


def test_robot_image_shape_and_content(tmp_path):
    path = tmp_path / "spider.png"
    image = render.robot_image(suite.load("spider"), path, size=(200, 150))
    assert image.shape == (150, 200, 3) and image.dtype == np.uint8
    assert image.std() > 20  # not blank
    robot = colourful(image)
    assert 0.05 < robot.mean() < 0.9
    floor, parts = image[~robot].astype(float), image[robot].astype(float)
    assert np.abs(floor.mean(axis=0) - parts.mean(axis=0)).max() > 30
    r, g, b = (image[..., i].astype(int) for i in range(3))
    kinds = {"core": (r > 150) & (g > 120) & (b < 90), "brick": b > r + 60, "hinge": r > g + 80}
    assert all(mask.sum() > 20 for mask in kinds.values())  # each kind is seen in its colour
    np.testing.assert_array_equal(np.asarray(Image.open(path)), image)


def test_the_whole_robot_is_framed_with_a_margin():
    robot = colourful(render.robot_image(suite.load("snake"), size=(160, 120)))
    assert not (robot[0].any() or robot[-1].any() or robot[:, 0].any() or robot[:, -1].any())
    rows, cols = np.flatnonzero(robot.any(axis=1)), np.flatnonzero(robot.any(axis=0))
    assert rows[-1] - rows[0] > 0.7 * 120 or cols[-1] - cols[0] > 0.7 * 160  # it fills the view


def test_suite_figure_is_a_png(tmp_path):
    path = render.suite_figure(["spider", "snake", "gecko"], tmp_path / "suite.png", columns=2)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (width, height) == (624, 528)  # 2 x 2 panels of 2.6 x 2.2 in at 120 dpi
    assert len(data) > 100_000


@pytest.fixture(scope="module")
def spider_gif(tmp_path_factory):
    params = np.random.default_rng(3).uniform(size=18)
    path = tmp_path_factory.mktemp("gif") / "spider.gif"
    return params, *render.gait_video(suite.load("spider"), params, path, SECONDS, fps=FPS)


def test_gait_gif_frames(spider_gif):
    _, path, _ = spider_gif
    gif = Image.open(path)
    assert gif.format == "GIF" and gif.size == (320, 240)
    assert gif.n_frames == SECONDS * FPS
    first = np.asarray(gif.convert("RGB"))
    gif.seek(gif.n_frames - 1)
    assert np.abs(np.asarray(gif.convert("RGB")).astype(int) - first).mean() > 1  # it moves


def test_gait_speed_is_the_trial_speed(spider_gif):
    params, _, speed = spider_gif
    expected = speeds_c(suite.load("spider"), params[None], SimConfig(), SECONDS)[0]
    assert speed > 0.05
    assert speed == pytest.approx(expected, abs=1e-6)


def test_mp4_without_ffmpeg_writes_a_gif(tmp_path, monkeypatch):
    monkeypatch.setattr(render.shutil, "which", lambda name: None)
    with pytest.warns(UserWarning, match="ffmpeg"):
        path, _ = render.gait_video(
            suite.load("spider"), np.full(18, 0.5), tmp_path / "v.mp4", 0.25, fps=8
        )
    assert path == tmp_path / "v.gif" and Image.open(path).n_frames == 2


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="no ffmpeg executable")
def test_mp4_with_ffmpeg(tmp_path):
    path, _ = render.gait_video(
        suite.load("spider"), np.full(18, 0.5), tmp_path / "v.mp4", 0.25, fps=8, size=(161, 121)
    )
    assert path == tmp_path / "v.mp4" and path.read_bytes()[4:8] == b"ftyp"


def test_wrong_parameter_count_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"\(batch, 18\)"):
        render.gait_video(suite.load("spider"), np.zeros(17), tmp_path / "v.gif", 0.25)


@pytest.mark.parametrize(
    ("env", "backend", "chosen"),
    [
        ({}, None, "osmesa"),
        ({"DISPLAY": ":0"}, None, "glfw"),
        ({"WAYLAND_DISPLAY": "wayland-0"}, None, "glfw"),
        ({}, "egl", "egl"),
        ({"MUJOCO_GL": " EGL "}, "osmesa", "egl"),  # the user's own setting wins
    ],
)
def test_gl_backend_choice(env, backend, chosen):
    assert render.choose_gl(env, backend) == chosen


def test_unknown_gl_backend_is_refused():
    with pytest.raises(ValueError, match="osmesa, egl, glfw"):
        render.choose_gl({}, "vulkan")


def test_missing_gl_library_names_the_system_package(monkeypatch):
    def no_gl(*args, **kwargs):
        raise ImportError("Unable to load OpenGL library")

    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    with pytest.raises(render.RenderError, match="libosmesa6"):
        render.robot_image(suite.load("spider"))
