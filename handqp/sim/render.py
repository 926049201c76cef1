"""Rendering: replay an episode log offscreen into a video, or watch a controller live.

Offscreen rendering uses :class:`mujoco.Renderer` with a headless OpenGL backend,
chosen by the ``MUJOCO_GL`` environment variable: ``egl`` (GPU or Mesa's EGL, the
default here) or ``osmesa`` (pure software, slower). On Debian/Ubuntu the system
packages are ``libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1`` for EGL and
``libosmesa6`` for OSMesa. Videos are written with imageio: ``.mp4`` through
imageio-ffmpeg (H.264), ``.gif`` through Pillow.

A frame is drawn from the *log*, not during the simulation: the joint positions, cube
pose and active goal of a step are written into the scene and
:func:`mujoco.mj_forward` places the bodies. Rendering therefore never changes the
physics of the episode it shows.

:func:`view_episode` opens the interactive :mod:`mujoco.viewer` (needs a display) and
runs a controller in it at real time.
"""

from __future__ import annotations

import ctypes.util
import importlib
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from handqp.control.controller import Controller
from handqp.errors import HandQPError, InvalidInput
from handqp.rrc.trajectory import Trajectory
from handqp.sim.episode import EpisodeLog
from handqp.sim.simulator import Simulator

__all__ = [
    "MAX_FRAME_SIZE",
    "CameraView",
    "RenderError",
    "frame_steps",
    "render_frames",
    "render_log",
    "select_gl_backend",
    "view_episode",
]

_HEADLESS_BACKENDS = ("egl", "osmesa")
_BACKEND_LIBRARY = {"egl": "EGL", "osmesa": "OSMesa"}
_SYSTEM_PACKAGES = {
    "egl": "libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1",
    "osmesa": "libosmesa6",
}


MAX_FRAME_SIZE = 4096
"""Largest frame width or height [pixels] handqp renders."""


class RenderError(HandQPError):
    """Offscreen rendering is not possible (no OpenGL backend, bad output file)."""


@dataclass(frozen=True)
class CameraView:
    """A fixed free camera looking at the arena.

    The default looks at a point just above the table centre, from 0.75 m away and
    42 degrees down, along the +y axis (between two fingers), so the hand (hanging
    from z = 0.29 m) and the cube (at the origin on the table, z = 0) are both in
    the picture.

    Attributes:
        lookat: point the camera looks at, world frame [m].
        distance: distance from ``lookat`` [m].
        azimuth: horizontal angle [deg] (MuJoCo convention, 0 looks along +x).
        elevation: vertical angle [deg], negative looks down.
    """

    lookat: tuple[float, float, float] = (0.0, 0.0, 0.07)
    distance: float = 0.75
    azimuth: float = 90.0
    elevation: float = -42.0

    def mjv_camera(self) -> mujoco.MjvCamera:
        """The view as a :class:`mujoco.MjvCamera` of type free."""
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = self.lookat
        camera.distance = self.distance
        camera.azimuth = self.azimuth
        camera.elevation = self.elevation
        return camera


def _library_present(backend: str) -> bool:
    return ctypes.util.find_library(_BACKEND_LIBRARY[backend]) is not None


def select_gl_backend() -> str:
    """Choose and activate a headless OpenGL backend for :class:`mujoco.Renderer`.

    An explicit ``MUJOCO_GL`` is respected. Otherwise ``egl`` is used when libEGL is
    installed, else ``osmesa`` when libOSMesa is. MuJoCo reads ``MUJOCO_GL`` when it
    is first imported, so if it was imported before the variable was set its OpenGL
    context module is reloaded to pick the backend up.

    Returns:
        The backend name now in ``MUJOCO_GL``.

    Raises:
        RenderError: neither library is installed; the message names the packages.
    """
    requested = os.environ.get("MUJOCO_GL", "").strip().lower()
    if requested:
        return requested
    for backend in _HEADLESS_BACKENDS:
        if _library_present(backend):
            break
    else:
        raise RenderError(
            "no headless OpenGL library found for offscreen rendering; install EGL "
            f"(apt-get install {_SYSTEM_PACKAGES['egl']}) or OSMesa "
            f"(apt-get install {_SYSTEM_PACKAGES['osmesa']}), or set MUJOCO_GL"
        )
    os.environ["MUJOCO_GL"] = backend
    if backend == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    module = sys.modules.get("mujoco.rendering.classic.gl_context")
    if module is not None and getattr(module, "_MUJOCO_GL", None) != backend:
        importlib.reload(module)
    return backend


def _renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    backend = select_gl_backend()
    # A brighter headlight than MuJoCo's default: the scene has no other light.
    model.vis.headlight.ambient[:] = 0.35
    model.vis.headlight.diffuse[:] = 0.6
    if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
        model.vis.global_.offwidth = max(width, model.vis.global_.offwidth)
        model.vis.global_.offheight = max(height, model.vis.global_.offheight)
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as err:  # the backends raise ImportError, RuntimeError, OSError ...
        packages = _SYSTEM_PACKAGES.get(backend, "an OpenGL driver")
        raise RenderError(
            f"could not create an offscreen OpenGL context with MUJOCO_GL={backend!r} "
            f"({type(err).__name__}: {err}); on Debian/Ubuntu install: apt-get install "
            f"{packages}, or try MUJOCO_GL=osmesa"
        ) from err


def frame_steps(n_steps: int, control_dt: float, fps: float, speed: float = 1.0) -> np.ndarray:
    """Indices of the logged steps shown as video frames.

    One frame every ``speed / (fps * control_dt)`` steps (rounded, at least 1), starting
    with step 0: ``fps`` frames per second of video, ``speed`` seconds of simulated time
    per second of video.

    Args:
        n_steps: steps in the log.
        control_dt: control period of the log [s].
        fps: frames per second of the video [1/s].
        speed: playback speed (1: real time).
    """
    if n_steps < 1:
        raise InvalidInput(f"the log must hold at least one step, got {n_steps}")
    if not (np.isfinite(fps) and fps > 0 and np.isfinite(speed) and speed > 0):
        raise InvalidInput(f"fps and speed must be finite and positive, got {fps} and {speed}")
    stride = max(1, int(round(speed / (fps * control_dt))))
    return np.arange(0, n_steps, stride)


def _show_step(sim: Simulator, log: EpisodeLog, k: int) -> None:
    """Write the logged state of step ``k`` into the simulator's data (no physics)."""
    model, data = sim.model, sim.data
    nv = sim.hand.nv
    data.qpos[:nv] = log.q[k]
    data.qvel[:] = 0.0
    if sim.config.cube:
        a = model.jnt_qposadr[model.joint("cube").id]
        data.qpos[a : a + 3] = log.cube_position[k]
        x, y, z, w = log.cube_orientation[k]
        data.qpos[a + 3 : a + 7] = [w, x, y, z]
        sim.set_goal_marker(log.goal[k])
    mujoco.mj_forward(model, data)


def render_frames(
    sim: Simulator,
    log: EpisodeLog,
    steps: np.ndarray | None = None,
    *,
    width: int = 320,
    height: int = 240,
    camera: CameraView | None = None,
) -> Iterator[np.ndarray]:
    """Yield RGB frames, shape (height, width, 3) uint8, of the logged ``steps``.

    Args:
        sim: a simulator of the same hand and scene as the log (its state is
            overwritten; reset it before simulating with it again).
        log: the episode log.
        steps: indices of the steps to draw (default: every step).
        width, height: frame size [pixels].
        camera: the view (default :class:`CameraView`).
    """
    if len(log) == 0:
        raise InvalidInput("the log is empty")
    if log.q.shape[1] != sim.hand.nv:
        raise InvalidInput(
            f"the log has {log.q.shape[1]} joints, the simulator's hand {sim.hand.nv}"
        )
    steps = np.arange(len(log)) if steps is None else np.asarray(steps, dtype=int)
    mjv_camera = (camera or CameraView()).mjv_camera()
    renderer = _renderer(sim.model, int(width), int(height))
    try:
        for k in steps.tolist():
            _show_step(sim, log, k)
            renderer.update_scene(sim.data, camera=mjv_camera)
            yield renderer.render().copy()
    finally:
        renderer.close()


def render_log(
    sim: Simulator,
    log: EpisodeLog,
    path: str | Path,
    *,
    fps: float = 30.0,
    speed: float = 1.0,
    width: int = 320,
    height: int = 240,
    camera: CameraView | None = None,
) -> int:
    """Write a video of the episode in ``log`` to ``path`` and return its frame count.

    The format follows the suffix: ``.mp4`` (H.264 through imageio-ffmpeg; width and
    height even) or ``.gif`` (looping). The frames are the steps :func:`frame_steps`
    picks for ``fps`` and ``speed``. The video is written to a temporary file beside
    ``path`` and moved onto it when complete, so a failed render leaves no file.

    Raises:
        RenderError: a suffix other than .mp4/.gif, a frame size outside
            16..:data:`MAX_FRAME_SIZE` or odd for .mp4, a missing folder, no OpenGL
            backend, or a failed write.
    """
    import imageio.v2 as imageio

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise RenderError(f"output must end in .mp4 or .gif, got {str(path)!r}")
    for name, size in (("width", width), ("height", height)):
        if isinstance(size, bool) or not isinstance(size, int) or not 16 <= size <= MAX_FRAME_SIZE:
            raise RenderError(f"{name} must be an integer in 16..{MAX_FRAME_SIZE}, got {size!r}")
    if suffix == ".mp4" and (width % 2 or height % 2):
        raise RenderError(f"an .mp4 (H.264) needs an even width and height, got {width} x {height}")
    if not path.parent.is_dir():
        raise RenderError(f"the folder of {str(path)!r} does not exist")
    steps = frame_steps(len(log), sim.control_dt, fps, speed)
    frames = render_frames(sim, log, steps, width=width, height=height, camera=camera)
    # the video goes to a temporary file beside the target, moved onto it when complete
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{suffix}")
    os.close(fd)
    tmp = Path(name)
    count = 0
    try:
        if suffix == ".mp4":
            writer = imageio.get_writer(
                tmp,
                fps=fps,
                codec="libx264",
                quality=6,
                macro_block_size=1,
                ffmpeg_log_level="error",
            )
        else:
            writer = imageio.get_writer(tmp, mode="I", duration=1000.0 / fps, loop=0)
        with writer:
            for frame in frames:
                writer.append_data(frame)
                count += 1
        os.replace(tmp, path)
    except OSError as err:
        raise RenderError(f"cannot write {str(path)!r}: {err}") from err
    finally:
        tmp.unlink(missing_ok=True)
    return count


def view_episode(
    sim: Simulator,
    controller: Controller,
    trajectory: Trajectory,
    steps: int | None = None,
    *,
    real_time: bool = True,
) -> None:
    """Run ``controller`` in the interactive MuJoCo viewer (needs a display).

    The loop is the episode runner's (goal marker, observe, control, step) without the
    log; it stops after ``steps`` control steps (default: until the window closes) and
    keeps to simulated time when ``real_time``.
    """
    import mujoco.viewer

    obs = sim.reset()
    controller.reset(trajectory)
    goals = trajectory.goals
    starts = trajectory.start_steps
    with mujoco.viewer.launch_passive(sim.model, sim.data) as viewer:
        start = time.perf_counter()
        k = 0
        while viewer.is_running() and (steps is None or k < steps):
            sim.set_goal_marker(goals[np.searchsorted(starts, k, side="right") - 1])
            obs = sim.step(controller.step(obs))
            k += 1
            if k % 10 == 0:
                viewer.sync()
                if real_time:
                    lag = k * sim.control_dt - (time.perf_counter() - start)
                    if lag > 0:
                        time.sleep(lag)
