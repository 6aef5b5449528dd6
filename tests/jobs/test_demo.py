"""The demo figure: its suptitle (task, robot, seed, goal) must not cover the panel titles."""

import numpy as np

from nesy_maniskill.tasks.demo import figure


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
