"""Pictures of robots: still images, the test-suite figure and gait videos (MuJoCo's renderer).

OpenGL backend: MuJoCo takes its GL backend from MUJOCO_GL when it is imported. `use_gl` sets
MUJOCO_GL (and PYOPENGL_PLATFORM) when unset: "osmesa" (software rendering; Debian/Ubuntu
package libosmesa6) on a machine with no display, "glfw" when $DISPLAY or $WAYLAND_DISPLAY is
set, and "egl" (headless GPU rendering; package libegl1) when asked with `use_gl("egl")`. It
reloads mujoco's GL-context module when mujoco was imported under another setting, so it works
at any time before the first render. Every function here calls `use_gl()` first, so a MUJOCO_GL
of your own, or an earlier `use_gl("egl")`, wins. A backend that cannot load raises RenderError
naming the system package to install.

Pictures are drawn from a rendering copy of model.py's MJCF: a checker floor of 10 cm squares,
a shadow-casting light, modules coloured by kind (core yellow, brick blue, hinge red: servo and
plate bright, frame dark) and the contact spheres hidden. Physics always runs on `mj_model`, the
trials' model; the copy only draws its poses, so a replay is exactly the trial of `speeds_c`.
"""

from __future__ import annotations

import importlib
import math
import os
import shutil
import subprocess
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import mujoco
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image, ImageDraw, ImageFont

from lsevo.robots import suite
from lsevo.robots.body import Module
from lsevo.sim import cpg
from lsevo.sim.config import SimConfig
from lsevo.sim.geometry import BRICK_SIZE, CORE_SIZE, FRAME_SIZE, PLATE_SIZE, SERVO_SIZE
from lsevo.sim.mjcf import mjcf
from lsevo.sim.trial import rollout_c
from lsevo.store.files import atomic_write

Size = tuple[int, int]  # (width, height) in pixels
DEFAULT_CFG = SimConfig()  # the trials' default settings

BACKENDS = ("osmesa", "egl", "glfw")
GL_NEEDS = {  # what each backend needs from the system
    "osmesa": "the system package libosmesa6 (Debian/Ubuntu: apt-get install libosmesa6)",
    "egl": "libegl1 and a GPU driver with EGL (Debian/Ubuntu: apt-get install libegl1)",
    "glfw": "a display ($DISPLAY) and libglfw3 (Debian/Ubuntu: apt-get install libglfw3)",
}
CORE_RGBA = (0.95, 0.74, 0.16, 1.0)
BRICK_RGBA = (0.22, 0.45, 0.85, 1.0)
HINGE_RGBA = (0.86, 0.24, 0.20, 1.0)
FRAME_RGBA = (0.50, 0.13, 0.11, 1.0)
PART_RGBA = {  # full box size -> colour
    CORE_SIZE: CORE_RGBA,
    BRICK_SIZE: BRICK_RGBA,
    SERVO_SIZE: HINGE_RGBA,
    PLATE_SIZE: HINGE_RGBA,
    FRAME_SIZE: FRAME_RGBA,
}
HIDDEN_GROUP = 3  # a geom group the renderer leaves out by default
FLOOR_SQUARE = 0.1  # m, the side of one checker square
AZIMUTH, ELEVATION = 135.0, -45.0  # degrees: looking down at the robot's front-left side
FILL = 0.9  # the robot spans at most this fraction of the image's width or height
FOVY = 30.0  # degrees, vertical field of view: a narrow lens, little perspective distortion
VIDEO_SUFFIXES = (".gif", ".mp4")  # what gait_video writes


class RenderError(RuntimeError):
    """No OpenGL backend could be loaded (the message names the system package), or a video
    file type that gait_video does not write."""


# --- OpenGL backend ------------------------------------------------------------------------


def choose_gl(env: Mapping[str, str], backend: str | None = None) -> str:
    """The MUJOCO_GL to use: env's own, else `backend`, else glfw with a display, else osmesa."""
    if env.get("MUJOCO_GL"):
        return env["MUJOCO_GL"].lower().strip()
    if backend is not None:
        if backend not in BACKENDS:
            raise ValueError(f"unknown GL backend {backend!r}; choose one of {', '.join(BACKENDS)}")
        return backend
    return "glfw" if env.get("DISPLAY") or env.get("WAYLAND_DISPLAY") else "osmesa"


def use_gl(backend: str | None = None) -> str:
    """Set MUJOCO_GL (and PYOPENGL_PLATFORM) per `choose_gl` and load it; returns the backend."""
    chosen = choose_gl(os.environ, backend)
    os.environ["MUJOCO_GL"] = chosen
    if chosen in ("osmesa", "egl"):
        os.environ.setdefault("PYOPENGL_PLATFORM", chosen)
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context, "_MUJOCO_GL", None) != chosen:
        try:
            importlib.reload(gl_context)
        except Exception as error:
            raise _gl_error(chosen, error) from error
    return chosen


def _gl_error(backend: str, error: BaseException) -> RenderError:
    needs = GL_NEEDS.get(backend, "an OpenGL library for it")
    return RenderError(
        f"cannot load the OpenGL backend MUJOCO_GL={backend!r} ({error}); it needs {needs}. "
        f"Or set MUJOCO_GL to another backend ({', '.join(BACKENDS)})."
    )


def _renderer(model: mujoco.MjModel, size: Size) -> mujoco.Renderer:
    """A renderer of `size` (width, height) on the backend of `use_gl`."""
    backend = use_gl()
    try:
        return mujoco.Renderer(model, height=size[1], width=size[0])
    except Exception as error:
        raise _gl_error(backend, error) from error


# --- the rendering model -------------------------------------------------------------------


def _part_rgba(full_size: np.ndarray) -> tuple[float, ...]:
    """The colour of a part box by its size (model.py's part sizes)."""
    for size, rgba in PART_RGBA.items():
        if np.allclose(full_size, size, rtol=0, atol=1e-9):
            return rgba
    raise ValueError(f"render: no module part has the box size {full_size}")


def scene_model(
    body: Module, cfg: SimConfig = DEFAULT_CFG, size: Size = (320, 240)
) -> mujoco.MjModel:
    """The rendering copy of the MuJoCo C model of `body` under `cfg` (the one `replay` steps):
    `scene_mjcf`, with an offscreen buffer of at least `size`."""
    spec = mujoco.MjSpec.from_string(scene_mjcf(body, cfg))
    spec.visual.global_.offwidth = max(size[0], 640)
    spec.visual.global_.offheight = max(size[1], 480)
    return spec.compile()


def scene_mjcf(body: Module, cfg: SimConfig = DEFAULT_CFG, name: str = "robot") -> str:
    """The MuJoCo C model of `body` under `cfg`, `mjcf(body, cfg.replace(impl="c"), name)` (every
    number as it writes it), with what a viewer needs: a checker floor, a shadow-casting light
    that follows the robot, the modules' colours, any contact spheres hidden. It compiles to the
    C trials' bodies, masses and contacts: what `lsevo show --mjcf` prints, `scene_model` draws."""
    root = ET.fromstring(mjcf(body, cfg.replace(impl="c"), name))
    visual = ET.Element("visual")
    ET.SubElement(visual, "global", {"fovy": f"{FOVY:g}"})
    ET.SubElement(visual, "quality", {"shadowsize": "1024"})  # software GL: larger costs more
    ET.SubElement(visual, "headlight", {"ambient": "0.35 0.35 0.35", "diffuse": "0.35 0.35 0.35"})
    asset = ET.Element("asset")
    checker = {"name": "checker", "type": "2d", "builtin": "checker", "width": "256"}
    checker |= {"height": "256", "rgb1": "0.8 0.82 0.84", "rgb2": "0.62 0.65 0.68"}
    ET.SubElement(asset, "texture", checker)
    repeat = f"{0.5 / FLOOR_SQUARE:g}"
    floor = {"name": "floor", "texture": "checker", "texrepeat": f"{repeat} {repeat}"}
    ET.SubElement(asset, "material", floor | {"texuniform": "true"})
    root[2:2] = [visual, asset]  # after the compiler and option elements
    world = root.find("worldbody")
    for geom in world.iter("geom"):
        if geom.get("type") == "plane":
            geom.set("material", "floor")
        elif geom.get("type") == "box":
            half = np.array(geom.get("size").split(), float)
            geom.set("rgba", " ".join(f"{v:g}" for v in _part_rgba(2 * half)))
        else:  # the contact spheres at the part corners
            geom.set("group", str(HIDDEN_GROUP))
    light = {"type": "spot", "mode": "trackcom", "pos": "0.3 0.2 1.5", "dir": "-0.2 -0.13 -1"}
    light |= {"cutoff": "60", "castshadow": "true", "diffuse": "0.6 0.6 0.6"}
    world.insert(1, ET.Element("light", light))  # above the robot, after the floor
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def _part_corners(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """World positions (k, 3) of the corners of every module part box."""
    boxes = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_BOX)
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3)
    local = signs[None] * model.geom_size[boxes, None]  # (boxes, 8, 3)
    rot = data.geom_xmat[boxes].reshape(-1, 3, 3)
    return (data.geom_xpos[boxes, None] + local @ rot.transpose(0, 2, 1)).reshape(-1, 3)


def _camera(lookat: np.ndarray, distance: float) -> mujoco.MjvCamera:
    """A free camera looking at `lookat` from AZIMUTH, ELEVATION and `distance`."""
    camera = mujoco.MjvCamera()
    camera.lookat[:] = lookat
    camera.distance = distance
    camera.azimuth, camera.elevation = AZIMUTH, ELEVATION
    return camera


def _view_axes() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward, right and up unit vectors of a camera at AZIMUTH, ELEVATION."""
    az, el = math.radians(AZIMUTH), math.radians(ELEVATION)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    right = np.array([math.sin(az), -math.cos(az), 0.0])
    return forward, right, np.cross(right, forward)


def _fit_view(points: np.ndarray, fovy: float, size: Size) -> tuple[np.ndarray, float]:
    """Look-at point and least distance at which `points` (k, 3) fill FILL of the view, centred.

    With p relative to the look-at point, p lies in view when |p . right| <= FILL tan(fovx / 2)
    (distance + p . forward), likewise for up and fovy. The look-at point starts at the points'
    box centre and moves across the view until their image is centred (fixed-point steps).
    """
    forward, right, up = _view_axes()
    tan_y = FILL * math.tan(math.radians(fovy) / 2)
    tan_x = tan_y * size[0] / size[1]

    def fit(lookat: np.ndarray) -> tuple[float, np.ndarray]:
        rel = points - lookat
        x, y, depth = rel @ right, rel @ up, rel @ forward
        distance = float((np.maximum(np.abs(x) / tan_x, np.abs(y) / tan_y) - depth).max())
        x, y = x / (distance + depth), y / (distance + depth)  # image-plane slopes
        offset = right * (x.min() + x.max()) + up * (y.min() + y.max())
        return distance, lookat + distance * offset / 2

    lookat = (points.min(axis=0) + points.max(axis=0)) / 2
    for _ in range(4):
        _, lookat = fit(lookat)
    return lookat, fit(lookat)[0]


def _sphere_distance(radius: float, fovy: float, size: Size) -> float:
    """The camera distance at which a sphere of `radius` about the look-at point fills the view."""
    tan_y = FILL * math.tan(math.radians(fovy) / 2)
    half_fov = math.atan(tan_y * min(1.0, size[0] / size[1]))
    return radius / math.sin(half_fov)


def _neutral(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return data


# --- still images --------------------------------------------------------------------------


def robot_image(
    body: Module, path: str | os.PathLike | None = None, size: Size = (320, 240)
) -> np.ndarray:
    """The body in its neutral pose on the floor, seen from above at an angle.

    Returns the RGB image, shape (height, width, 3) uint8; also saved as PNG when `path` is set.
    """
    model = scene_model(body, size=size)
    data = _neutral(model)
    corners = _part_corners(model, data)
    lookat, distance = _fit_view(corners, model.vis.global_.fovy, size)
    renderer = _renderer(model, size)
    try:
        renderer.update_scene(data, _camera(lookat, distance))
        image = renderer.render()
    finally:
        renderer.close()
    if path is not None:
        Image.fromarray(image).save(path)
    return image


def grid(count: int, columns: int) -> tuple[int, int]:
    """(rows, columns) of a figure of `count` panels, at most `columns` wide: no empty column."""
    columns = max(1, min(columns, count))
    return math.ceil(count / columns), columns


def bodies_figure(
    bodies: Sequence[Module], titles: Sequence[str], path: str | os.PathLike, columns: int = 5
) -> Path:
    """A grid of the bodies' images, each with its title, as PNG (written atomically)."""
    rows, columns = grid(len(bodies), columns)
    figure = Figure(figsize=(2.6 * columns, 2.2 * rows), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(rows, columns, squeeze=False).ravel()
    for ax, body, title in zip(axes, bodies, titles, strict=False):
        ax.imshow(robot_image(body, size=(400, 300)))
        ax.set_title(title, fontsize=11)
    for ax in axes:
        ax.set_axis_off()
    return atomic_write(Path(path), lambda file: figure.savefig(file, dpi=120, format="png"))


def suite_figure(names: Sequence[str], path: str | os.PathLike, columns: int = 5) -> Path:
    """A grid of the named bundled robots' images, each titled with its name, as PNG."""
    return bodies_figure([suite.load(name) for name in names], names, path, columns)


# --- gait videos ---------------------------------------------------------------------------


def replay(
    body: Module,
    params: np.ndarray,
    seconds: float,
    cfg: SimConfig = DEFAULT_CFG,
    rule: cpg.Rule = cpg.DEFAULT_RULE,
) -> tuple[np.ndarray, float]:
    """One trial in MuJoCo C, as `speeds_c` runs it: (full-physics states, speed in cm/s).

    The states, shape (steps + 1, nstate), start with the reset state; the speed is NaN if the
    simulation went non-finite.
    """
    params = np.asarray(params)
    if params.ndim != 1:
        raise ValueError(f"params must be one parameter vector, got shape {params.shape}")
    states, speeds = rollout_c(body, params[None], cfg, seconds, rule, threads=1)
    return states[0], float(speeds[0])


def _stamp(image: np.ndarray, text: str) -> Image.Image:
    """The image with `text` in its top-left corner."""
    picture = Image.fromarray(image)
    font = ImageFont.load_default(size=max(10, picture.height // 18))
    ImageDraw.Draw(picture).text((6, 4), text, fill=(20, 20, 20), font=font)
    return picture


def _frames(
    body: Module, states: np.ndarray, cfg: SimConfig, fps: float, size: Size
) -> list[Image.Image]:
    """Frames at t = 0, 1/fps, ... of a replay, the camera following the core over the floor."""
    model = scene_model(body, cfg, size)
    data = _neutral(model)
    core = model.body("core").id
    radius = float(np.linalg.norm(_part_corners(model, data) - data.xpos[core], axis=1).max())
    distance = _sphere_distance(radius, model.vis.global_.fovy, size)
    height = data.xpos[core, 2]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    count = round((len(states) - 1) * cfg.timestep * fps)
    renderer = _renderer(model, size)
    frames = []
    try:
        for k in range(count):
            mujoco.mj_setState(model, data, states[round(k / (fps * cfg.timestep))], spec)
            mujoco.mj_forward(model, data)
            lookat = np.array([*data.xpos[core, :2], height])
            renderer.update_scene(data, _camera(lookat, distance))
            frames.append(_stamp(renderer.render(), f"t = {data.time:.2f} s"))
    finally:
        renderer.close()
    return frames


def _write_gif(frames: list[Image.Image], path: Path, fps: float) -> None:
    """A looping GIF in the first frame's 256-colour palette, undithered (half the size).

    GIF delays are whole centiseconds, so the frame rate is rounded (30 fps plays at 33).
    """
    palette = frames[0].quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    indexed = [frame.quantize(palette=palette, dither=Image.Dither.NONE) for frame in frames]
    options = {"save_all": True, "append_images": indexed[1:], "duration": 1000 / fps, "loop": 0}
    atomic_write(path, lambda file: indexed[0].save(file, format="GIF", **options))


def _write_mp4(frames: list[Image.Image], path: Path, fps: float, ffmpeg: str) -> None:
    """An MP4 (ffmpeg's default encoder, H.264 where built in) from raw RGB on its stdin."""
    width, height = frames[0].size
    options = (
        f"-loglevel error -y -f rawvideo -pix_fmt rgb24 -s {width}x{height} -r {fps:g} -i - "
        "-vf pad=ceil(iw/2)*2:ceil(ih/2)*2 -pix_fmt yuv420p"
    )
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp.mp4")  # renamed when whole
    raw = b"".join(frame.tobytes() for frame in frames)
    try:
        command = [ffmpeg, *options.split(), str(temporary)]
        subprocess.run(command, input=raw, check=True, capture_output=True)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def gait_video(
    body: Module,
    params: np.ndarray,
    path: str | os.PathLike,
    seconds: float = 10.0,
    cfg: SimConfig = DEFAULT_CFG,
    fps: float = 30,
    rule: cpg.Rule = cpg.DEFAULT_RULE,
    size: Size = (320, 240),
) -> tuple[Path, float]:
    """Replay a CPG controller (params in [0, 1]^d) in MuJoCo C and film it; (path, cm/s).

    The replay is `speeds_c`'s trial (same model, set-points and simulator), so the speed is
    the one `speeds_c` gives. Frames are taken every 1/fps s from t = 0 (round(seconds * fps)
    of them) by a camera that follows the core. The file is a looping GIF (Pillow), or an MP4
    (H.264 where ffmpeg has it) when `path` ends in .mp4 and an `ffmpeg` executable is on PATH;
    without ffmpeg a .mp4 request writes a GIF beside it (same stem, .gif) with a warning.
    Another suffix is a RenderError, before anything is simulated. Returns the path written
    and the speed.
    """
    if fps <= 0 or round(seconds * fps) < 1:
        raise ValueError(f"gait_video: {seconds} s at {fps} fps gives no frames")
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise RenderError(
            f"{path}: a gait video is written as {' or '.join(VIDEO_SUFFIXES)}, "
            f"not {path.suffix or 'a file without a suffix'}"
        )
    states, speed = replay(body, params, seconds, cfg, rule)
    frames = _frames(body, states, cfg, fps, size)
    if path.suffix.lower() == ".mp4":
        ffmpeg = shutil.which("ffmpeg")
        if ffmpeg:
            _write_mp4(frames, path, fps, ffmpeg)
            return path, speed
        warnings.warn(f"no ffmpeg on PATH for {path}; writing a GIF instead", stacklevel=2)
        path = path.with_suffix(".gif")
    _write_gif(frames, path, fps)
    return path, speed
