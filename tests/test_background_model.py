"""Background model (eqs. 9-10) and hand colour mixture (eq. 11): values and bad inputs."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal, norm

from av_drake.perception.background_model import (
    COLOUR_DISC_AREA, BackgroundAccumulator, BackgroundParams, chroma_image, learn_background)
from av_drake.perception.hand_model import HandModelParams, learn_hand_model
from tests.test_em_segmenter import H, W, _background, _frame, _hand_mask


def test_background_likelihood_is_eq_9_times_eq_10():
    rng = np.random.default_rng(3)
    bg = _background(rng)
    frames = [_frame(bg, rng, obj=False, hand=False) for _ in range(6)]
    p = BackgroundParams(blur_sigma=0.0, chroma_std_floor=0.03, disparity_sigma=1.5, disparity_range=64.0)
    model = learn_background([f for f, _ in frames], [d for _, d in frames], p)
    chroma = np.stack([chroma_image(f, 0.0) for f, _ in frames]).astype(np.float64)
    r, c = 17, 42
    samples = chroma[:, r, c]
    cov = np.cov(samples.T, bias=True) + p.chroma_std_floor ** 2 * np.eye(2)
    d_mean = np.mean([d[r, c] for _, d in frames])
    test_img, test_disp = _frame(bg, rng, obj=False, hand=False)
    x = chroma_image(test_img, 0.0)[r, c]
    expected = (COLOUR_DISC_AREA * multivariate_normal(samples.mean(axis=0), cov).pdf(x)
                * p.disparity_range * norm(d_mean, p.disparity_sigma).pdf(test_disp[r, c]))
    got = model.likelihood_ratio(chroma_image(test_img, 0.0), test_disp)[r, c]
    np.testing.assert_allclose(got, expected, rtol=1e-3)
    # an invalid disparity leaves the colour factor alone
    bad = test_disp.copy()
    bad[r, c] = -1.0
    colour_only = model.likelihood_ratio(chroma_image(test_img, 0.0), None)[r, c]
    np.testing.assert_allclose(model.likelihood_ratio(chroma_image(test_img, 0.0), bad)[r, c], colour_only)


def test_hand_mixture_matches_its_density():
    rng = np.random.default_rng(4)
    bg = _background(rng)
    frames = [_frame(bg, rng, obj=False)[0] for _ in range(2)]
    hand = learn_hand_model(frames, _hand_mask(), HandModelParams(seed=0, n_components=2))
    again = learn_hand_model(frames, _hand_mask(), HandModelParams(seed=0, n_components=2))
    np.testing.assert_array_equal(hand.means, again.means)  # seeded
    x = np.array([[0.1, -0.2], list(hand.means[0])])
    expected = sum(w * multivariate_normal(m, c).pdf(x)
                   for w, m, c in zip(hand.weights, hand.means, hand.covariances))
    np.testing.assert_allclose(hand.density(x), expected, rtol=1e-9)
    # the hand's own colour is far more likely than the background's
    chroma = chroma_image(frames[0], hand.params.blur_sigma)
    assert np.median(hand.density(chroma[_hand_mask()])) > 100 * np.median(hand.density(chroma[~_hand_mask()]))


def test_background_with_moving_object_is_rejected():
    rng = np.random.default_rng(1)
    bg = _background(rng)
    frames = []
    for k in range(5):
        img, _ = _frame(bg, rng, obj=False, hand=False)
        img[30:70, 10 + 25 * k:40 + 25 * k] = [220, 40, 40]  # an object moving through the view
        frames.append(img)
    with pytest.raises(ValueError, match="not static"):
        learn_background(frames)


def test_bad_background_and_hand_inputs():
    rng = np.random.default_rng(2)
    bg = _background(rng)
    img = _frame(bg, rng, obj=False)[0]
    with pytest.raises(ValueError, match="frames"):
        learn_background([img])
    with pytest.raises(ValueError, match="min_pixels"):
        learn_hand_model([img], np.zeros((H, W), bool))
    with pytest.raises(ValueError, match="hand mask"):
        learn_hand_model([img], np.zeros((H + 1, W), bool))


def test_accumulator_folds_frames_one_at_a_time():
    rng = np.random.default_rng(5)
    bg = _background(rng)
    frames = [_frame(bg, rng, obj=False, hand=False) for _ in range(4)]
    acc = BackgroundAccumulator(BackgroundParams(min_frames=3))
    for f, d in frames[:2]:
        acc.add(f, d)
    with pytest.raises(ValueError, match=">= 3 frames, got 2"):
        acc.model()
    acc.add(*frames[2])
    with pytest.raises(ValueError, match="with every background frame"):
        acc.add(frames[3][0])
    with pytest.raises(ValueError, match="earlier frames"):
        acc.add(np.zeros((H + 1, W, 3), np.uint8), frames[3][1])
    batch = learn_background([f for f, _ in frames[:3]], [d for _, d in frames[:3]], BackgroundParams(min_frames=3))
    one_by_one = acc.model()
    np.testing.assert_allclose(one_by_one.chroma_mean, batch.chroma_mean)
    np.testing.assert_allclose(one_by_one.disparity_mean, batch.disparity_mean, rtol=1e-6)
    assert one_by_one.disparity_valid.all()


def test_brightness_option_tells_a_plain_grey_face_from_a_grey_wall_of_another_brightness():
    from av_drake.perception.background_model import BackgroundParams, chroma_planes, learn_background

    wall = np.full((40, 60, 3), 110, np.uint8)  # a grey wall
    frames = [wall.copy() for _ in range(3)]
    face = wall.copy()
    face[10:30, 20:40] = 230  # a plain white face before it: same (zero) saturation, no disparity
    plain = learn_background(frames, params=BackgroundParams())
    bright = learn_background(frames, params=BackgroundParams(value_std=0.05))
    assert plain.value_mean is None and bright.uses_value
    _, x, y = chroma_planes(face, 2.0)
    _, x2, y2, v = chroma_planes(face, 2.0, with_value=True)
    r_plain = plain.likelihood_ratio_planes(x, y, None)
    r_bright = bright.likelihood_ratio_planes(x2, y2, None, v)
    assert r_plain[20, 30] > 10.0  # eq. 9 alone: the wall explains the white face
    assert r_bright[20, 30] < 1e-3 * r_plain[20, 30]
    np.testing.assert_allclose(r_bright[2, 2] / r_plain[2, 2], 1.0 / (0.05 * np.sqrt(2 * np.pi)), rtol=1e-3)
    with pytest.raises(ValueError, match="value plane"):
        bright.likelihood_ratio_planes(x2, y2, None)
    with pytest.raises(ValueError, match="value_std"):
        BackgroundParams(value_std=0.0)
