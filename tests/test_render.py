"""Videos: a short closed-loop run rendered offscreen to GIF and MP4.

Rendering runs in a fresh interpreter (``python -m bench render``), because MuJoCo picks its
OpenGL backend (``MUJOCO_GL``) once, when it is first imported. Skipped with the reason
when no OpenGL backend works on this machine.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench.render import activations, compose_frame

ROOT = Path(__file__).resolve().parent.parent


@cache
def _gl_problem() -> str:
    """Empty when a probe frame renders in a fresh interpreter, else the error."""
    code = "from bench.render import probe_gl; print(probe_gl())"
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    if res.returncode == 0:
        return ""
    return (res.stderr.strip().splitlines() or ["unknown error"])[-1]


def _need_gl() -> None:
    problem = _gl_problem()
    if problem:
        pytest.skip(f"no OpenGL backend for offscreen rendering: {problem}")


def _render(out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "bench", "render", "--scenario", "smoke_paper"]
    cmd += ["--method", "simetti", "--out", str(out), "--no-progress", *extra]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)


@pytest.mark.slow
def test_gif_of_one_second_has_one_frame_per_period_and_the_frames_change(tmp_path):
    _need_gl()
    from PIL import Image

    out = tmp_path / "run.gif"
    res = _render(out, "--duration", "1", "--fps", "10", "--width", "160", "--height", "120")
    assert res.returncode == 0, res.stderr[-3000:]
    assert "10 frames" in res.stdout and "status ok" in res.stdout
    with Image.open(out) as img:
        n_frames = int(getattr(img, "n_frames", 1))
        assert n_frames == 10
        assert img.size == (160, 120)
        frames = []
        for k in (0, n_frames - 1):
            img.seek(k)
            frames.append(np.asarray(img.convert("RGB"), dtype=int))
    assert np.abs(frames[0] - frames[1]).mean() > 0.5, "first and last frames are identical"


@pytest.mark.skipif(
    importlib.util.find_spec("imageio_ffmpeg") is None,
    reason="MP4 needs imageio-ffmpeg (pip install imageio imageio-ffmpeg)",
)
@pytest.mark.slow
def test_mp4_has_the_expected_number_of_frames(tmp_path):
    _need_gl()
    import imageio.v2 as iio

    out = tmp_path / "run.mp4"
    res = _render(out, "--duration", "1", "--fps", "20", "--width", "192", "--height", "144")
    assert res.returncode == 0, res.stderr[-3000:]
    reader: Any = iio.get_reader(str(out), format="FFMPEG")
    try:
        frames = [np.asarray(f, dtype=int) for f in reader]
    finally:
        reader.close()
    assert len(frames) == 20
    assert frames[0].shape == (144, 192, 3)
    assert np.abs(frames[0] - frames[-1]).mean() > 0.5


@pytest.mark.slow  # three fresh interpreters (make test-slow)
def test_bad_requests_are_rejected_with_the_valid_options(tmp_path):
    res = _render(tmp_path / "run.avi", "--duration", "0.1")
    assert res.returncode == 2 and ".mp4, .gif" in res.stderr
    res = _render(tmp_path / "run.gif", "--fps", "500")
    assert res.returncode == 2 and "arm control rate" in res.stderr
    cmd = [sys.executable, "-m", "bench", "render", "--scenario", "atlantis", "--method", "x"]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert res.returncode == 2 and "available" in res.stderr


def test_activation_bars_merge_joint_limits_and_the_overlay_changes_the_frame():
    alphas = activations(
        {
            "alpha/joint_limit_q1_lower": 0.2,
            "alpha/joint_limit_q4_upper": 0.7,
            "alpha/manipulability": 0.4,
            "other": 3.0,
        }
    )
    assert alphas == {"joint limits (max)": 0.7, "manipulability": 0.4}
    base = np.zeros((120, 160, 3), dtype=np.uint8)
    inset = np.full((40, 52, 3), 128, dtype=np.uint8)
    frame = compose_frame(base, inset, alphas, "t = 0.00 s")
    assert frame.shape == base.shape and frame.dtype == np.uint8
    assert (frame[2:42, 160 - 52 - 2 : 160 - 2] == 128).mean() > 0.5  # inset top-right
    assert frame[60:, :80].any()  # bars bottom-left


@pytest.mark.slow
def test_no_shadows_renders_a_different_frame_of_the_same_run(tmp_path):
    _need_gl()
    from PIL import Image

    frames = []
    for extra in ((), ("--no-shadows",), ()):
        out = tmp_path / f"run{len(frames)}.gif"
        res = _render(
            out, "--duration", "0.2", "--fps", "10", "--width", "160", "--height", "120", *extra
        )
        assert res.returncode == 0, res.stderr[-3000:]
        with Image.open(out) as img:
            frames.append(np.asarray(img.convert("RGB"), dtype=int))
    assert frames[0].shape == frames[1].shape == (120, 160, 3)
    np.testing.assert_array_equal(frames[0], frames[2])  # same options, same frame
    assert np.abs(frames[0] - frames[1]).mean() > 0.1  # so this difference is the shadows'
