"""Pictures and plots of a run: ``--render`` and ``python -m orchid_jax.render``, curves.png,
and the argv that ``main(argv)`` records.

One tiny real run on the ``fast`` test system (in process, through ``orchid_jax.cli.train.main``;
the flags of tests/test_cli.py, so a session shares its compiled programs) serves the tests
of the run's files. Rendering is headless (EGL or OSMesa, see orchid_jax.render).
"""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest
from matplotlib import image as mpimg

import orchid_jax
from orchid_jax.viz import render
from orchid_jax.cli import render as render_cli
from orchid_jax.cli import train as train_cli
from orchid_jax.runs import rundir
from orchid_jax.viz import plots

TINY = ["--env", "fast", "--steps", "64", "--num-envs", "8", "--window", "4",
        "--eval-episodes", "2", "--seeds", "2", "--progress-every", "2"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The tiny run's directory, its argv, and the frame count of each video it wrote."""
    out = tmp_path_factory.mktemp("run")
    argv = [*TINY, "--out", str(out), "--render", "--quiet"]
    frames, real = {}, render._write_video

    def counting(images, path, fps):
        written = real(images, path, fps)
        frames[written.name] = len(images)
        return written

    with pytest.MonkeyPatch.context() as mp, pytest.raises(SystemExit) as e:
        mp.setattr(render, "_write_video", counting)
        train_cli.main(argv)
    assert e.value.code == 0
    return out, argv, frames


def test_main_records_the_argv_it_was_given(run):
    out, argv, _ = run
    assert json.loads((out / "config.json").read_text())["argv"] == argv


def test_render_flag_writes_pictures_and_mp4_videos(run):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="the render extra "
                                         "(pip install 'orchid_jax[render]') writes MP4")
    out, _, frames = run
    r = out / "render"
    pngs = [mpimg.imread(r / n) for n in ("default.png", "design_seed0.png", "design_seed1.png")]
    assert len({p.shape for p in pngs}) == 1  # same camera, same size
    for s in (0, 1):
        assert [p.name for p in r.glob(f"rollout_seed{s}.*")] == [f"rollout_seed{s}.mp4"]
        video = r / f"rollout_seed{s}.mp4"
        assert frames[video.name] >= 2
        assert imageio_ffmpeg.count_frames_and_secs(str(video))[0] == frames[video.name]
    reader = imageio_ffmpeg.read_frames(str(r / "rollout_seed0.mp4"))
    meta = next(reader)
    w, h = meta["size"]
    images = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]
    assert (w, h) == (320, 240) and len(images) == frames["rollout_seed0.mp4"]
    assert np.abs(images[0].astype(int) - images[-1]).max() > 0  # it moves


def test_gif_where_no_ffmpeg_is_found(tmp_path, monkeypatch):
    from PIL import Image

    monkeypatch.setattr(render, "_ffmpeg", lambda: None)
    images = [np.full((24, 32, 3), 40 * i, np.uint8) for i in range(3)]
    path = render._write_video(images, tmp_path / "v.mp4", fps=10)
    assert path.name == "v.gif"
    with Image.open(path) as im:
        assert im.n_frames == 3


def _pole_height(image):
    """Pixel rows showing the orange pole (red well above blue; the cart is blue, the rail
    grey, the background black)."""
    rgb = image.astype(int)
    return int((rgb[..., 0] > rgb[..., 2] + 30).any(axis=1).sum())


def test_pictures_show_the_pole_length_at_one_scale():
    env = orchid_jax.make("cartpole")
    short, long_ = [1.0, 0.5], [1.0, 1.0]
    cam = render.frame_designs(env, [short, long_])
    h_short = _pole_height(render.render_design(env, short, camera=cam))
    h_long = _pole_height(render.render_design(env, long_, camera=cam))
    assert h_long > 100
    # the pole rises from the cart's centre, the cart's upper half (0.05 m) hides its foot
    expected = (0.5 - 0.05) / (1.0 - 0.05)
    assert abs(h_short / h_long - expected) < 0.05 * expected, (h_short, h_long)


def test_curves_plot_every_seed_and_design_parameter(run):
    out, _, _ = run
    assert mpimg.imread(out / "curves.png").ndim == 3
    fig = plots.curves_figure(out)
    ret_ax, *design_axes = fig.axes
    assert [a.get_ylabel() for a in design_axes] == ["mass [kg]"]
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    seed1 = [r for r in rows if r["seed"] == "1"]
    line = [ln for ln in design_axes[0].get_lines() if ln.get_label() == "seed 1"][0]
    np.testing.assert_allclose(line.get_xdata(), [float(r["env_steps"]) for r in seed1])
    np.testing.assert_allclose(line.get_ydata(), [float(r["mass"]) for r in seed1])
    solved = [ln for ln in ret_ax.get_lines() if ln.get_label().startswith("solved")][0]
    assert solved.get_ydata()[0] == orchid_jax.make("fast").solved_threshold


def test_render_without_checkpoint_is_one_clear_error(tmp_path, capsys):
    rundir.atomic_write_json(tmp_path / "config.json", {"env": "cartpole"})
    assert render_cli.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "no checkpoint.msgpack" in err and "orchid_jax.train --out" in err
    assert "\n" not in err and "Traceback" not in err


def test_missing_gl_backend_names_the_package(monkeypatch):
    # An EGL with no vendor library is what a machine without libegl1's drivers has.
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setenv("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent/egl_vendor.json")
    monkeypatch.setattr(render, "_backend", None)
    with pytest.raises(render.RenderError, match="libegl1"):
        render.gl_backend()
    assert os.environ["MUJOCO_GL"] == "egl"
