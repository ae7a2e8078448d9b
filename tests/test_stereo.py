"""Disparity from a rectified pair (cv2.StereoSGBM) on the Middlebury motorcycle pair, and the depth shortcut."""

import dataclasses as dc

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


def _occlusion_pair(seed=0, h=60, w=160, d_back=4, d_front=20, x0=80, x1=130):
    """A textured wall at disparity d_back and a textured box in front (columns x0..x1 of the left image)."""
    rng = np.random.default_rng(seed)
    wall = (rng.random((h, w + 64)) * 255).astype(np.uint8)
    box = (rng.random((h, x1 - x0)) * 255).astype(np.uint8)
    left = wall[:, 32:32 + w].copy()  # right(x - d) = left(x): disparity d
    right = wall[:, 32 + d_back:32 + d_back + w].copy()
    left[:, x0:x1] = box
    right[:, x0 - d_front:x1 - d_front] = box
    # the band of wall the box hides from the right camera: in the left image it shows what the
    # right image has d_front to its left (as a rendered wall's smooth texture can), so the
    # left pass matches it at the box's disparity
    b = x0 - (d_front - d_back)
    left[:, b:x0] = right[:, b - d_front:x0 - d_front]
    return left, right


def test_cross_check_drops_the_band_only_the_left_camera_sees():
    left, right = _occlusion_pair()
    band = np.s_[:, 80 - 16 + 3:80 - 3]  # the wall the box hides from the right camera
    p = SgbmParams(num_disparities=32, block_size=5, pad_search_range=True)
    plain = compute_disparity(left, right, p)
    checked = compute_disparity(left, right, dc.replace(p, cross_check_px=1.0))
    wrong_plain = float(np.mean(plain[band] > 8))
    kept = float(np.mean(checked[band] > 0))
    print(f"occluded band: plain SGBM gives a near disparity to {wrong_plain:.0%}, the cross check keeps {kept:.0%}")
    assert kept < 0.2 and kept < wrong_plain
    # the box and the visible wall keep their disparities
    assert np.mean(np.abs(checked[:, 90:120] - 20) <= 1) > 0.8
    assert np.mean(np.abs(checked[:, 135:150] - 4) <= 1) > 0.8


def test_padded_search_range_answers_in_the_first_columns():
    left, right = _occlusion_pair()
    p = SgbmParams(num_disparities=32, block_size=5)
    plain = compute_disparity(left, right, p)
    padded = compute_disparity(left, right, SgbmParams(num_disparities=32, block_size=5, pad_search_range=True))
    first = np.s_[:, 8:30]  # wall at disparity 4 within the first num_disparities columns
    assert np.mean(plain[first] > 0) < 0.05
    assert np.mean(np.abs(padded[first] - 4) <= 1) > 0.8
    # no match left of the right image's first column
    assert np.all((padded <= np.arange(padded.shape[1])[None, :]) | (padded < 0))
    with pytest.raises(ValueError, match="cross_check_px"):
        SgbmParams(cross_check_px=-1.0)



def test_stretch_contrast_scales_both_images_by_one_gain():
    from av_drake.perception.stereo import stretch_pair

    left, right, _ = skimage_data.stereo_motorcycle()
    left, right = (np.asarray(im[..., :3], np.uint8) for im in (left, right))
    dim_l, dim_r = ((im.astype(np.float64) * 0.25).astype(np.uint8) for im in (left, right))
    sl, sr = stretch_pair(dim_l, dim_r)
    assert abs(np.percentile(sl, 99) - 255) <= 1
    gain = 255.0 / np.percentile(dim_l, 99)
    np.testing.assert_allclose(sr.astype(float), np.clip(np.round(dim_r * gain), 0, 255), atol=1)
    # never darkens: a pair whose left image already spans the range is returned as it is
    bright = np.clip(left.astype(int) * 2, 0, 255).astype(np.uint8)
    assert stretch_pair(bright, right)[1] is right
    # the matcher sees the stretched pair
    p = SgbmParams(num_disparities=64)
    np.testing.assert_array_equal(compute_disparity(dim_l, dim_r, dc.replace(p, stretch_contrast=True)),
                                  compute_disparity(sl, sr, p))
