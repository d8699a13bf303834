"""Offscreen videos of a policy under a speed ramp: ``gaitspan play ... --out run.mp4``.

Rendering runs on the CPU through a headless OpenGL (EGL from Mesa, else OSMesa), picked at the first
render whatever MUJOCO_GL said when mujoco was imported. Frames get a camera that tracks the root
from the side, and the command and measured velocity written on them; ``imageio-ffmpeg`` (which
ships its own ffmpeg) encodes H.264 mp4.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np
import torch

from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.eval.ramp import RampConfig, RampResult, ramp_env, run_ramp
from gaitspan.eval.terrain import (
    Terrain,
    compile_with_home,
    floor_friction,
    set_friction,
    terrain_randomization,
    terrain_spec,
)
from gaitspan.robots import get_robot
from gaitspan.robots.model import FLOOR
from gaitspan.sim.cpu import CpuBackend

GL_BACKENDS = ("egl", "osmesa")
Policy = Callable[[torch.Tensor], torch.Tensor]


class RenderUnavailableError(RuntimeError):
    """No headless OpenGL backend could create a context on this machine."""


def ensure_headless_gl() -> str:
    """Make mujoco.Renderer use a GL backend that works here; returns its name.

    MUJOCO_GL is read once, when mujoco is imported (unset means GLFW, which needs a display). So
    the backends are tried directly: MUJOCO_GL's own choice first, then EGL, then OSMesa.
    """
    from mujoco.rendering.classic import gl_context

    wanted = os.environ.get("MUJOCO_GL", "").lower()
    if wanted in ("glfw", "glx", "") and os.environ.get("DISPLAY") and hasattr(gl_context, "GLContext"):
        candidates = [(wanted or "glfw", gl_context.GLContext)]
    else:
        candidates = []
    errors = []
    for name in ([wanted] if wanted in GL_BACKENDS else []) + [b for b in GL_BACKENDS if b != wanted]:
        try:
            module = __import__(f"mujoco.{name}", fromlist=["GLContext"])
            candidates.append((name, module.GLContext))
        except Exception as err:  # missing system library (libEGL, libOSMesa) or PyOpenGL platform
            errors.append(f"{name}: {type(err).__name__}: {err}")
    for name, cls in candidates:
        try:
            ctx = cls(16, 16)
            ctx.make_current()
            ctx.free()
        except Exception as err:
            errors.append(f"{name}: {type(err).__name__}: {err}")
            continue
        gl_context.GLContext = cls  # the Renderer looks this up at construction
        return name
    raise RenderUnavailableError(
        "no headless OpenGL for mujoco.Renderer (install Debian libegl1 libegl-mesa0 libgl1-mesa-dri, "
        "or libosmesa6): " + "; ".join(errors)
    )


# ----------------------------------------------------------------------------- models and camera


def video_model(robot: str, terrain: Terrain = Terrain(), width: int = 640, height: int = 480) -> mujoco.MjModel:
    """The terrain's RL-ready model with a checkered floor (motion is invisible on a uniform plane) and an
    offscreen buffer of the frame size. Visual-only edits: the physics is the eval terrain's."""
    spec = get_robot(robot)
    mjs = terrain_spec(spec, terrain)
    mjs.add_texture(name="checker", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                    rgb1=[0.32, 0.38, 0.44], rgb2=[0.44, 0.5, 0.56], width=256, height=256)
    mat = mjs.add_material(name="checker", texrepeat=[1.0, 1.0], texuniform=True)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "checker"
    mjs.geom(FLOOR).material = "checker"
    mjs.visual.global_.offwidth = max(width, mjs.visual.global_.offwidth)
    mjs.visual.global_.offheight = max(height, mjs.visual.global_.offheight)
    model = compile_with_home(mjs, spec)
    if terrain.kind == "friction":
        set_friction(model, terrain.value)
    return model


def tracking_camera(env: LocomotionEnv, distance: float = 3.0, azimuth: float = 90.0, elevation: float = -12.0):
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = env.root_body
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    return cam


# ----------------------------------------------------------------------------- overlay


def overlay_text(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """``lines`` drawn top-left on a dark box (PIL, which matplotlib already depends on)."""
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    size = max(12, frame.shape[0] // 26)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one bitmap size only
        font = ImageFont.load_default()
    pad, step = 6, int(size * 1.3)
    width = max(draw.textlength(line, font=font) for line in lines)
    draw.rectangle([0, 0, width + 2 * pad, pad * 2 + step * len(lines)], fill=(0, 0, 0))
    for i, line in enumerate(lines):
        draw.text((pad, pad + i * step), line, fill=(255, 255, 255), font=font)
    return np.asarray(image)


# ----------------------------------------------------------------------------- recording


@dataclass
class VideoConfig:
    width: int = 640
    height: int = 480
    fps: int = 25  # frames per second of video time (control runs at 50 Hz; every 50/fps-th step is drawn)
    camera_distance: float = 3.0
    camera_azimuth: float = 90.0  # side view of a robot walking along +x
    camera_elevation: float = -12.0


class FrameRecorder:
    """A ramp ``on_step`` hook that renders env 0 every ``stride`` control steps."""

    def __init__(self, env: LocomotionEnv, cfg: VideoConfig):
        if not isinstance(env.sim, CpuBackend):
            raise ValueError("video needs the CPU backend (per-env MjData)")
        ensure_headless_gl()
        self.env, self.cfg = env, cfg
        self.stride = max(1, round(1.0 / (env.dt * cfg.fps)))
        self.renderer = mujoco.Renderer(env.model, cfg.height, cfg.width)
        self.camera = tracking_camera(env, cfg.camera_distance, cfg.camera_azimuth, cfg.camera_elevation)
        self.frames: list[np.ndarray] = []

    def __call__(self, t: int, env: LocomotionEnv) -> None:
        if t % self.stride:
            return
        _, data = env.sim.get_data(0)
        self.renderer.update_scene(data, camera=self.camera)
        v = env._kin["base_lin_vel"][0]
        lines = [
            f"t = {(t + 1) * env.dt:5.2f} s",
            f"command vx = {float(env.command[0, 0]):4.2f} m/s",
            f"base    vx = {float(v[0]):4.2f} m/s  vy = {float(v[1]):+4.2f}",
        ]
        self.frames.append(overlay_text(self.renderer.render(), lines))

    def close(self) -> None:
        self.renderer.close()


def write_mp4(frames: list[np.ndarray], path: str | Path, fps: int) -> Path:
    """H.264 mp4 (yuv420p, plays everywhere); frame sides must be even."""
    import imageio_ffmpeg

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    writer = imageio_ffmpeg.write_frames(str(path), (w, h), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
                                         macro_block_size=2, quality=7)
    writer.send(None)  # start the ffmpeg process
    for frame in frames:
        writer.send(np.ascontiguousarray(frame, dtype=np.uint8))
    writer.close()
    return path


def record_ramp(
    policy_loader: Callable[[LocomotionEnv], Policy], cfg: RampConfig, video: VideoConfig | None = None,
    terrain: Terrain = Terrain(), progress: bool = True,
) -> tuple[list[np.ndarray], RampResult]:
    """Run a ramp with one env and keep its rendered frames; ``policy_loader(env)`` builds the policy."""
    video = video or VideoConfig()
    model = video_model(cfg.robot, terrain, video.width, video.height)
    rc = terrain_randomization(terrain, cfg.randomization, floor_friction(model))
    cfg = dataclasses.replace(cfg, num_envs=1, randomization=rc.enabled)  # pushes switch randomization on
    env = ramp_env(cfg, model=model, extra_env={"randomization": rc})
    recorder = FrameRecorder(env, video)
    try:
        result = run_ramp(policy_loader(env), cfg, env=env, on_step=recorder, progress=progress)
    finally:
        recorder.close()
    return recorder.frames, result
