"""The demo: its figure's suptitle (task, robot, seed, goal) must not cover the panel titles, and
its PNG goes to a runs folder, not into the working directory."""

import numpy as np
import pytest

from nesy_maniskill.jobs.demo import figure, main


def test_titles_do_not_overlap():
    img = np.zeros((64, 64, 3), np.uint8)
    seg = np.zeros((64, 64), np.int16)
    seg[10:20, 10:20] = 3
    title = "deep_stack / panda_wristcam / seed 12345 / primitive objects\ngoal: " + ", ".join(
        f"On(obj_{i},obj_{i + 1})" for i in range(6))
    fig = figure(img, img, seg, {"obj_0": 3}, title, "base_camera")
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    top = fig._suptitle.get_window_extent(renderer)
    for ax in fig.axes:
        panel = ax.title.get_window_extent(renderer)
        assert not top.overlaps(panel), (top, panel)
        assert top.y0 >= panel.y1  # the suptitle sits above every panel title


@pytest.mark.slow
def test_the_png_goes_to_runs_demo_and_the_last_line_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["--object-set", "primitive", "--seed", "3"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == "wrote runs/demo/simple_stack-panda-seed3.png"
    assert [p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.png")] == [
        "runs/demo/simple_stack-panda-seed3.png"]
