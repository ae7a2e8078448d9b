"""Disparity from a rectified pair (cv2.StereoSGBM) on the Middlebury motorcycle pair, and the depth shortcut."""

import numpy as np
import pytest
from skimage import data as skimage_data  # the "test" extra

from av_drake.perception.stereo import SgbmParams, bad_pixel_rate, compute_disparity, disparity_from_depth


def test_sgbm_bad_pixel_rate_on_middlebury_motorcycle():
    # real stereo data no one here made, with ground truth (bundled with scikit-image)
    left, right, truth = skimage_data.stereo_motorcycle()
    disparity = compute_disparity(left, right, SgbmParams())
    bad, invalid = bad_pixel_rate(disparity, truth, threshold=2.0)
    known = np.isfinite(truth) & (truth > 0)
    valid = known & (disparity > 0)
    wrong = float((np.abs(disparity - truth)[valid] > 2.0).mean())
    print(f"SGBM on Middlebury motorcycle ({left.shape[1]}x{left.shape[0]}): bad pixels (> 2 px or "
          f"invalid) {bad:.1%}, invalid {invalid:.1%}, wrong among valid {wrong:.1%}")
    # the leftmost num_disparities columns cannot be matched: 64 / 741 = 8.6% invalid by construction
    assert bad < 0.22 and invalid < 0.16 and wrong < 0.08


def test_bad_pixel_rate_counts_errors_and_holes():
    truth = np.full((4, 5), 10.0)
    truth[0, 0] = np.inf  # unknown: not counted
    d = np.full((4, 5), 10.5)
    d[1, 1] = 14.0  # wrong
    d[2, 2] = -1.0  # invalid
    bad, invalid = bad_pixel_rate(d, truth, threshold=2.0)
    assert bad == pytest.approx(2 / 19) and invalid == pytest.approx(1 / 19)


def test_depth_shortcut_is_f_b_over_z():
    depth = np.array([[0.5, 1.0], [np.inf, 0.0]])
    d = disparity_from_depth(depth, focal_px=300.0, baseline_m=0.1)
    np.testing.assert_allclose(d, [[60.0, 30.0], [-1.0, -1.0]])
    with pytest.raises(ValueError, match="baseline_m"):
        disparity_from_depth(depth, focal_px=300.0, baseline_m=0.0)


def test_bad_stereo_inputs():
    with pytest.raises(ValueError, match="multiple of 16"):
        SgbmParams(num_disparities=50)
    with pytest.raises(ValueError, match="odd"):
        SgbmParams(block_size=4)
    with pytest.raises(ValueError, match="differ in shape"):
        compute_disparity(np.zeros((10, 20), np.uint8), np.zeros((10, 21), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        compute_disparity(np.zeros((10, 20)), np.zeros((10, 20)))
