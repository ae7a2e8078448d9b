"""The run plots show a run that ended at its first sample (one point, t = 0)."""

import cv2
import numpy as np

from av_drake.recognition.loop import TRAJECTORY_COLUMNS
from av_drake.recognition.plots import plot_recognition_run


def _blue_pixels(path):
    """Pixels of matplotlib's first colour (C0, #1f77b4) in each half of the image: (top, bottom)."""
    bgr = cv2.imread(str(path)).astype(int)
    blue = (np.abs(bgr[:, :, 0] - 180) < 30) & (np.abs(bgr[:, :, 1] - 119) < 30) & (bgr[:, :, 2] < 70)
    h = blue.shape[0]
    return int(blue[: h // 2].sum()), int(blue[h // 2:].sum())


def test_a_one_sample_run_draws_its_point(tmp_path):
    col = {c: i for i, c in enumerate(TRAJECTORY_COLUMNS)}
    row = np.zeros((1, len(TRAJECTORY_COLUMNS)))
    row[0, col["p_true"]], row[0, col["p_best"]] = 0.8, 0.3  # p_true in C0, high on the axes
    paths = plot_recognition_run(tmp_path, row, {"object": "box", "optimizer": "nn_esc", "true_class": "box"},
                                 ["box"])
    assert [p.name for p in paths] == ["probability.png", "objective_velocity.png"]
    top, _ = _blue_pixels(tmp_path / "probability.png")
    assert top > 20  # the point at p = 0.8 (the legend, lower right, is in the bottom half)
