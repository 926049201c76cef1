"""Offscreen rendering: frame count and size of a very short episode's video."""

from __future__ import annotations

import numpy as np
import pytest

import handqp
from handqp.control.controller import make_controller
from handqp.rrc import sample_trajectory

render = pytest.importorskip("handqp.sim.render")
imageio = pytest.importorskip("imageio.v3")


@pytest.fixture(scope="module")
def episode():
    from handqp.sim import Simulator, run_episode

    hand = handqp.trifingerpro()
    sim = Simulator(hand)
    controller = make_controller(hand, inner="qp")
    result = run_episode(sim, controller, sample_trajectory(np.random.default_rng(0)), steps=120)
    return sim, result.log


def test_frame_steps():
    assert render.frame_steps(120, 0.001, fps=50).tolist() == list(range(0, 120, 20))
    assert render.frame_steps(5, 0.001, fps=1e6).tolist() == [0, 1, 2, 3, 4]
    with pytest.raises(handqp.HandQPError):
        render.frame_steps(0, 0.001, fps=30)


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_video_frame_count_and_size(episode, tmp_path, suffix):
    sim, log = episode
    path = tmp_path / f"episode{suffix}"
    frames = render.render_log(sim, log, path, fps=50, width=64, height=48)
    assert frames == 6  # steps 0, 20, ..., 100
    video = imageio.imread(path, index=None)
    assert video.shape[:3] == (6, 48, 64)


def test_frames_show_the_scene(episode):
    sim, log = episode
    (frame,) = render.render_frames(sim, log, [119], width=64, height=48)
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # not a blank image


def test_bad_suffix(episode, tmp_path):
    sim, log = episode
    with pytest.raises(render.RenderError, match=r"\.mp4 or \.gif"):
        render.render_log(sim, log, tmp_path / "x.avi")


def test_cli_render(tmp_path, capsys):
    from handqp.__main__ import main

    out = tmp_path / "cli.gif"
    argv = ["render", "--steps", "60", "--fps", "50", "--width", "64", "--height", "48"]
    assert main([*argv, "--out", str(out)]) == 0
    assert imageio.imread(out, index=None).shape[:3] == (3, 48, 64)
