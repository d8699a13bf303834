"""Offscreen video of a ramp: frames are drawn, carry the overlay, change over time, and encode to mp4."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gaitspan.cli import main
from gaitspan.eval.video import RenderUnavailableError, ensure_headless_gl, overlay_text


@pytest.fixture(scope="module")
def gl():
    try:
        return ensure_headless_gl()
    except RenderUnavailableError as err:
        pytest.skip(f"no headless OpenGL here (needs Debian libegl1 libegl-mesa0 libgl1-mesa-dri or libosmesa6): {err}")


def test_overlay_writes_light_text_top_left():
    frame = np.zeros((120, 160, 3), dtype=np.uint8)
    out = overlay_text(frame, ["command vx = 1.00 m/s"])
    assert out.shape == frame.shape and out.dtype == np.uint8
    top, bottom = out[:30], out[60:]
    assert top.max() == 255 and bottom.max() == 0


def test_play_writes_an_mp4_of_a_moving_robot(gl, tmp_path, g1_seed_path):
    ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="video encoding needs imageio-ffmpeg")
    torch.set_num_threads(1)
    out = tmp_path / "run.mp4"
    code = main(["play", "--policy", str(g1_seed_path), "--speed-ramp", "0:1",
                 "--seconds", "1.6", "--width", "160", "--height", "120", "--fps", "5", "--out", str(out)])
    assert code == 0
    reader = ffmpeg.read_frames(str(out))
    meta = reader.__next__()
    assert tuple(meta["size"]) == (160, 120)
    frames = [np.frombuffer(f, dtype=np.uint8).reshape(120, 160, 3) for f in reader]
    assert len(frames) == 8  # 1.6 s of 50 Hz control, every 10th step drawn
    scene = [f[50:].astype(float) for f in frames]  # below the text box
    assert all(s.std() > 5 for s in scene)  # a lit scene, not a blank buffer
    # The robot walks and the camera tracks it, so the floor and the legs move across the picture.
    assert np.abs(scene[-1] - scene[0]).mean() > 2.0
    assert frames[0][:20].max() > 200  # the overlay text
