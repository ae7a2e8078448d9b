"""Boundary refinement of a mask by linear unmixing of the edge band's colours."""

import cv2
import numpy as np
import pytest

from av_drake.perception.mask_boundary import refine_boundary, unmixing_alpha


def _disc_image(inside, outside, radius=20.5, size=(64, 80), supersample=8):
    """An anti-aliased disc (area-averaged, every border pixel a mix) and its pixel-centre truth."""
    h, w = size
    s = supersample
    yy, xx = np.mgrid[0:h * s, 0:w * s]
    cy, cx = h / 2.0 + 0.3, w / 2.0 - 0.2
    hi = ((yy + 0.5) / s - cy) ** 2 + ((xx + 0.5) / s - cx) ** 2 < radius ** 2
    img = np.where(hi[..., None], np.array(inside, float), np.array(outside, float))
    img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    yc, xc = np.mgrid[0:h, 0:w]
    truth = ((yc + 0.5) - cy) ** 2 + ((xc + 0.5) - cx) ** 2 < radius ** 2
    return np.clip(np.round(img), 0, 255).astype(np.uint8), truth


def test_a_one_pixel_too_fat_or_thin_mask_goes_back_to_the_edge():
    img, truth = _disc_image((200, 60, 40), (90, 100, 140))
    k = np.ones((3, 3), np.uint8)
    for wrong in (cv2.dilate(truth.astype(np.uint8), k) > 0, cv2.erode(truth.astype(np.uint8), k) > 0):
        assert (wrong ^ truth).sum() > 100
        fixed = refine_boundary(wrong, img, offset_px=2)
        assert (fixed ^ truth).sum() <= 4, (fixed ^ truth).sum()  # pixels whose centre is within rounding of the edge


def test_alpha_is_the_inside_share_of_a_mixed_pixel():
    img, truth = _disc_image((220, 220, 220), (20, 20, 20))
    alpha, decided = unmixing_alpha(truth, img, offset_px=2, window_px=7, min_contrast=20.0)
    assert decided[truth].mean() < 1.0  # the disc's middle sees no outside pixel in its window
    ring = decided & (cv2.dilate(truth.astype(np.uint8), np.ones((3, 3), np.uint8)) > cv2.erode(truth.astype(np.uint8), np.ones((3, 3), np.uint8)))
    assert ring.sum() > 100
    assert np.all(alpha[ring & truth] > 0.45) and np.all(alpha[ring & ~truth] < 0.55)


def test_low_contrast_edges_and_offset_zero_are_left_alone():
    img, truth = _disc_image((110, 110, 120), (100, 100, 110))  # contrast ~17 < 20
    fat = cv2.dilate(truth.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    np.testing.assert_array_equal(refine_boundary(fat, img, offset_px=2, min_contrast=20.0), fat)
    img2, _ = _disc_image((200, 60, 40), (90, 100, 140))
    np.testing.assert_array_equal(refine_boundary(fat, img2, offset_px=0), fat)


def test_bad_parameters_and_shapes_are_named():
    img, truth = _disc_image((200, 60, 40), (90, 100, 140))
    with pytest.raises(ValueError, match="window_px"):
        refine_boundary(truth, img, window_px=6)
    with pytest.raises(ValueError, match="min_contrast"):
        refine_boundary(truth, img, min_contrast=float("nan"))
    with pytest.raises(ValueError, match="image is"):
        refine_boundary(truth, img[:10])


def test_the_bounding_box_computation_equals_the_whole_image_one():
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (90, 120, 3)).astype(np.uint8)
    img[20:60, 30:80] = (200, 60, 40)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    mask = np.zeros((90, 120), bool)
    mask[19:61, 29:81] = True  # a pixel too fat
    alpha, decided = unmixing_alpha(mask, img, offset_px=2, window_px=7, min_contrast=20.0)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    band = (cv2.dilate(mask.astype(np.uint8), k) > cv2.erode(mask.astype(np.uint8), k)) & decided
    expected = mask.copy()
    expected[band] = alpha[band] > 0.5
    got = refine_boundary(mask, img, offset_px=2, window_px=7, min_contrast=20.0)
    np.testing.assert_array_equal(got, expected)
    assert (got ^ mask).sum() > 50  # and it did change the fat mask
