"""Pictures of the robot: each design as a PNG, the final policy on it as a video.

``python -m orchid_jax.render RUN_DIR`` writes into ``RUN_DIR/render/``:

- ``default.png``: the robot at the default design;
- ``design_seed<k>.png``: at seed k's final design, with the same camera and scale as
  ``default.png`` (the camera frames the union of all the designs), so the pictures can be
  compared side by side; each is titled with its design values (a mass changes no shape);
- ``rollout_seed<k>.mp4``: one episode of seed k's deterministic final policy on its final
  design (``.gif`` where no ffmpeg is found).

Rendering is headless through ``mujoco.Renderer``: the OpenGL backend is ``MUJOCO_GL`` when
set, else EGL, else OSMesa (each probed in a subprocess, since MuJoCo fixes its backend at
import); when none works, :class:`RenderError` names the Debian packages to install.
"""

from __future__ import annotations

import dataclasses
import importlib
import io as _io
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
from typing import Optional, Sequence

import jax
import mujoco
import numpy as np

from orchid_jax.learn.rollout import deterministic_qpos
from orchid_jax.learn.trainer import Trainer
from orchid_jax.runs import rundir
from orchid_jax.runs.checkpoint import load_run

__all__ = ["RenderError", "Camera", "frame_designs", "render_design", "render_rollout",
           "render_run"]

GL_PACKAGES = "libegl1 libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa)"
_PROBE = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); "
          "r = mujoco.Renderer(m, 8, 8); r.render()")
_backend: Optional[str] = None


class RenderError(ValueError):
    """Rendering is impossible here (no OpenGL backend) or the run has nothing to render
    (a ValueError, so the command lines report it in one line)."""


def _probe(backend: str) -> bool:
    env = dict(os.environ, MUJOCO_GL=backend)
    env.pop("PYOPENGL_PLATFORM", None)
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                           timeout=120)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


def gl_backend() -> str:
    """The working headless OpenGL backend, selected once per process.

    Raises:
      RenderError: when neither ``MUJOCO_GL`` (if set) nor EGL nor OSMesa works.
    """
    global _backend
    if _backend is not None:
        return _backend
    asked = os.environ.get("MUJOCO_GL", "").strip().lower()
    for b in [asked] if asked else ["egl", "osmesa"]:
        if _probe(b):
            break
    else:
        tried = f"MUJOCO_GL={asked}" if asked else "EGL and OSMesa"
        raise RenderError(f"no OpenGL backend for headless rendering ({tried} failed); "
                          f"install the Debian packages {GL_PACKAGES}, e.g. "
                          "`apt-get install -y libegl1 libgl1-mesa-dri`, or set MUJOCO_GL to a "
                          "backend that works here")
    if os.environ.get("MUJOCO_GL") != b:
        # MuJoCo picked its GL context class when it was imported: pick again.
        os.environ["MUJOCO_GL"] = b
        importlib.reload(importlib.import_module("mujoco.rendering.classic.gl_context"))
    _backend = b
    return b


@dataclasses.dataclass(frozen=True)
class Camera:
    """A fixed side view (looking along +y, x to the right, z up).

    Attributes:
      lookat: point the camera looks at (m).
      distance: distance from it (m).
      elevation: degrees (negative: from above).
    """

    lookat: tuple[float, float, float]
    distance: float
    elevation: float = -8.0

    def mjv(self) -> mujoco.MjvCamera:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.lookat
        cam.distance, cam.azimuth, cam.elevation = self.distance, 90.0, self.elevation
        return cam


def _compile(env, v) -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = mujoco.MjModel.from_xml_string(env.to_mjcf(np.asarray(v, np.float64)))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


def _robot_box(m, d):
    """Axis-aligned box (lo, hi) around every geom of the robot (every body but the world)."""
    robot = m.geom_bodyid > 0
    r = m.geom_rbound[robot, None]
    return (d.geom_xpos[robot] - r).min(axis=0), (d.geom_xpos[robot] + r).max(axis=0)


def _camera_for(boxes, m, aspect, margin) -> Camera:
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    fovy = np.deg2rad(m.vis.global_.fovy)
    half = margin * max((hi[2] - lo[2]) / 2, (hi[0] - lo[0]) / 2 / aspect)
    return Camera(lookat=tuple(map(float, (lo + hi) / 2)),
                  distance=float(half / np.tan(fovy / 2)))


def frame_designs(env, designs, aspect: float = 4 / 3, margin: float = 1.25) -> Camera:
    """The camera that frames the robot (every body but the world's) at all ``designs``,
    at rest.

    Args:
      env: the :class:`orchid_jax.Env`.
      designs: designs v (SI units), each of shape (n,).
      aspect: image width / height.
      margin: room around the robot (1: tight).
    """
    boxes = []
    for v in designs:
        m, d = _compile(env, v)
        boxes.append(_robot_box(m, d))
    return _camera_for(boxes, m, aspect, margin)


def _label(env, v) -> str:
    space = env.design_space
    return ", ".join(f"{n} {x:.3g} {u}" for n, x, u in zip(space.names, np.asarray(v),
                                                           space.units))


def _png(image: np.ndarray, title: str) -> bytes:
    # matplotlib (heavy) only when a picture is drawn; no pyplot: no GUI backend or state
    from matplotlib.figure import Figure

    h, w = image.shape[:2]
    fig = Figure(figsize=(w / 100, h / 100 + 0.3), dpi=100)
    ax = fig.add_axes((0, 0, 1, h / (h + 30)))
    ax.imshow(image)
    ax.set_axis_off()
    fig.text(0.5, 1 - 15 / (h + 30), title, ha="center", va="center", fontsize=9)
    buf = _io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def render_design(env, v, path=None, camera: Optional[Camera] = None, width: int = 480,
                  height: int = 360, title: Optional[str] = None) -> np.ndarray:
    """The robot at design v, at rest (all joints at 0), seen from the side.

    Args:
      env: the :class:`orchid_jax.Env`.
      v: design (SI units), checked against the design space.
      path: if given, a PNG is written there (atomically), titled with the design.
      camera: the view (default: :func:`frame_designs` of this design alone).
      width, height: image size in pixels.
      title: PNG title (default: the design's values with units).

    Returns:
      the image, shape (height, width, 3), uint8.
    """
    v = env.design_space.check(v)
    gl_backend()
    m, d = _compile(env, v)
    camera = camera or frame_designs(env, [v], width / height)
    with mujoco.Renderer(m, height, width) as r:
        r.update_scene(d, camera=camera.mjv())
        image = r.render().copy()
    if path is not None:
        rundir.atomic_write_bytes(path, _png(image, title or _label(env, v)))
    return image


def _rollout_qpos(trainer, params, key) -> np.ndarray:
    """qpos of one episode of the deterministic policy (a = tanh(mu)), until it ends."""
    sys = trainer.env.system(trainer.space.bound(params["design"]))

    def run(params, key):
        return deterministic_qpos(trainer.env, trainer.objective.policy, params["actor"], sys,
                                  trainer.objective.init_carry(sys, key))

    qpos, alive = jax.jit(run)(params, key)
    qpos, alive = np.asarray(qpos), np.asarray(alive)
    return qpos[: int(alive.sum())]


def _ffmpeg() -> Optional[str]:
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg  # optional dependency: an ffmpeg binary from pip
        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return None


def _write_video(frames: Sequence[np.ndarray], path: pathlib.Path, fps: float) -> pathlib.Path:
    """MP4 through ffmpeg when found, else a GIF (Pillow); written atomically."""
    exe = _ffmpeg()
    h, w = frames[0].shape[:2]
    if exe is not None:
        path = path.with_suffix(".mp4")
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".mp4", dir=path.parent)
        os.close(fd)
        cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
               "-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "-", "-pix_fmt", "yuv420p",
               "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", tmp]
        try:
            subprocess.run(cmd, input=b"".join(f.tobytes() for f in frames), check=True,
                           capture_output=True)
            rundir.replace_into(tmp, path)
        except BaseException:
            pathlib.Path(tmp).unlink(missing_ok=True)
            raise
        return path
    from PIL import Image  # only for the GIF fallback, without ffmpeg

    path = path.with_suffix(".gif")
    imgs = [Image.fromarray(f) for f in frames]
    buf = _io.BytesIO()
    imgs[0].save(buf, format="GIF", save_all=True, append_images=imgs[1:],
                 duration=int(round(1000 / fps)), loop=0)
    rundir.atomic_write_bytes(path, buf.getvalue())
    return path


def render_rollout(trainer, params, path, key=None, camera: Optional[Camera] = None,
                   width: int = 320, height: int = 240, every: int = 2) -> pathlib.Path:
    """A video of one episode of the deterministic final policy on the design of ``params``.

    Args:
      trainer: the run's :class:`orchid_jax.train.Trainer`.
      params: one seed's ``{"actor", "critic", "design"}``.
      path: output path; the suffix becomes ``.mp4`` (ffmpeg found) or ``.gif``.
      key: PRNG key of the initial state (default PRNGKey(0)).
      camera: the closest view wanted (e.g. the design pictures'); the video's fixed camera
        frames the robot's whole motion, and is never closer than this.
      width, height: frame size in pixels.
      every: render every ``every``-th control step.

    Returns:
      the path written.
    """
    gl_backend()
    env = trainer.env
    v = np.asarray(trainer.space.bound(params["design"]), np.float64)
    v = np.clip(v, trainer.space.lower, trainer.space.upper)
    qpos = _rollout_qpos(trainer, params, jax.random.PRNGKey(0) if key is None else key)[::every]
    if not len(qpos):
        raise RenderError("the episode ended before its first step; nothing to render")
    m, d = _compile(env, v)
    boxes = []
    for q in qpos:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        boxes.append(_robot_box(m, d))
    # a fixed camera over the whole motion (so the motion shows), no closer than ``camera``
    motion = _camera_for(boxes, m, width / height, 1.1)
    if camera is not None:
        motion = dataclasses.replace(motion, distance=max(motion.distance, camera.distance))
    camera = motion
    frames = []
    with mujoco.Renderer(m, height, width) as r:
        for q in qpos:
            d.qpos[:] = q
            mujoco.mj_forward(m, d)
            r.update_scene(d, camera=camera.mjv())
            frames.append(r.render().copy())
    return _write_video(frames, pathlib.Path(path), fps=1.0 / (env.dt * every))


def render_run(run_dir, seeds: Optional[Sequence[int]] = None, video: bool = True,
               quiet: bool = False) -> list[pathlib.Path]:
    """Write ``RUN_DIR/render/``: default.png, design_seed<k>.png, rollout_seed<k>.mp4.

    Args:
      run_dir: a finished run's directory (config.json + checkpoint.msgpack).
      seeds: which seeds (default: all of the run's).
      video: also write the rollout videos.
      quiet: no progress lines.

    Returns:
      the files written.

    Raises:
      RenderError: no checkpoint in ``run_dir``, or no OpenGL backend.
      orchid_jax.runs.rundir.CheckpointError: unreadable run files.
    """
    run_dir = pathlib.Path(run_dir)
    if not (run_dir / "checkpoint.msgpack").is_file():
        raise RenderError(f"{run_dir} has no checkpoint.msgpack: render needs the directory "
                          "of a finished run (python -m orchid_jax.train --out DIR)")
    gl_backend()
    cfg, _, raw = load_run(run_dir, 0)
    n = int(raw.get("seeds", 1))
    seeds = list(range(n)) if seeds is None else list(seeds)
    bad = [s for s in seeds if not 0 <= s < n]
    if bad:
        raise RenderError(f"seed(s) {bad} not in the run (it has seeds 0..{n - 1})")
    trainer = Trainer(cfg)
    space = trainer.space
    params = {s: load_run(run_dir, s)[1] for s in seeds}
    finals = {s: np.clip(np.asarray(space.bound(p["design"]), np.float64), space.lower,
                         space.upper) for s, p in params.items()}
    camera = frame_designs(trainer.env, [space.default, *finals.values()])
    out = run_dir / "render"
    written = [out / "default.png"]
    render_design(trainer.env, space.default, written[0], camera,
                  title=f"default: {_label(trainer.env, space.default)}")
    for s in seeds:
        files = [out / f"design_seed{s}.png"]
        render_design(trainer.env, finals[s], files[0], camera,
                      title=f"seed {s}: {_label(trainer.env, finals[s])}")
        if video:
            files.append(render_rollout(trainer, params[s], out / f"rollout_seed{s}.mp4",
                                        camera=camera))
        written += files
        if not quiet:
            print(f"  seed {s}: {', '.join(f.name for f in files)}", flush=True)
    if not quiet:
        print(f"wrote {len(written)} files into {out}", flush=True)
    return written
