"""Grey-pixel white balance: a tinted light's grey surfaces come out grey, colours are left alone."""

import numpy as np
import pytest

from av_drake.perception.bag_of_features import BagOfFeaturesParams
from av_drake.perception.sift import SiftDescriber
from av_drake.perception.white_balance import MAX_GAIN, white_balance, white_balance_gains


def _scene(light):
    """A grey card beside a saturated red patch and a clipped highlight, lit by ``light`` (RGB in [0, 1])."""
    albedo = np.zeros((60, 80, 3))
    albedo[:, :40] = 0.6                 # grey card
    albedo[:, 40:] = (0.8, 0.1, 0.1)     # red patch
    albedo[:5, :5] = 3.0                 # a burnt-out highlight (clipped in every channel)
    image = np.clip(np.round(255 * albedo * np.asarray(light)), 0, 255).astype(np.uint8)
    return np.dstack([image, np.full(image.shape[:2], 255, np.uint8)])


def test_a_warm_light_is_undone_on_the_grey_card_and_a_white_light_is_left_alone():
    warm = _scene((1.0, 0.97, 0.9))
    balanced = white_balance(warm, "grey_pixels")
    card = balanced[10:, 10:40, :3].reshape(-1, 3).astype(float).mean(axis=0)
    assert np.ptp(card) <= 1.0  # grey again (was 153 / 148 / 138)
    np.testing.assert_allclose(white_balance_gains(warm), [1.0, 1 / 0.97, 1 / 0.9], rtol=0.01)
    assert balanced[0, 0, 3] == 255  # alpha kept
    white = _scene((1.0, 1.0, 1.0))
    assert white_balance(white, "grey_pixels") is white  # nothing to undo
    assert white_balance(warm, "none") is warm


def test_no_grey_pixels_no_change_and_gains_are_bounded():
    red = np.zeros((40, 40, 4), np.uint8)
    red[..., 0], red[..., 3] = 200, 255
    np.testing.assert_array_equal(white_balance_gains(red), np.ones(3))  # nothing near-neutral to read
    blue_cast = _scene((0.55, 0.75, 1.0))  # beyond MAX_CHROMA: the card is not taken for grey
    assert np.all(white_balance_gains(blue_cast) <= MAX_GAIN)


def test_bad_method_is_named():
    with pytest.raises(ValueError, match="white_balance must be one of"):
        white_balance(_scene((1, 1, 1)), "auto")
    with pytest.raises(ValueError, match="white_balance must be one of"):
        BagOfFeaturesParams(white_balance="grey")


def test_the_describer_balances_before_its_hue_histograms():
    params = BagOfFeaturesParams(colour_weight=2.0, max_features=200, contrast_threshold=0.002)
    rng = np.random.default_rng(0)
    texture = np.kron(rng.uniform(0.2, 0.9, (12, 16)), np.ones((10, 10)))[..., None] * np.ones(3)
    white_lit = np.clip(np.round(255 * texture), 0, 255).astype(np.uint8)
    warm_lit = np.clip(np.round(255 * texture * (1.0, 0.97, 0.9)), 0, 255).astype(np.uint8)
    plain = SiftDescriber(params)
    balanced = SiftDescriber(BagOfFeaturesParams(**{**params.__dict__, "white_balance": "grey_pixels"}))
    hue = slice(128, None)
    # Without the balance the warm light gives the grey texture a hue; with it, the hue is (almost) gone.
    assert plain(warm_lit)[:, hue].sum() > 4 * balanced(warm_lit)[:, hue].sum()
    assert balanced(white_lit)[:, hue].sum() == plain(white_lit)[:, hue].sum()


def test_the_fast_paths_give_the_per_pixel_formula_s_bytes():
    """The gains from 8-bit masks and the per-channel tables are the module notes' formula over
    a float copy of the whole image, byte for byte (protocol lines must not move)."""
    from av_drake.perception import white_balance as wb

    def gains_reference(rgb):
        x = np.asarray(rgb)[..., :3].reshape(-1, 3).astype(np.float64)
        hi, lo = x.max(axis=1), x.min(axis=1)
        ok = (hi < wb.CLIP_LEVEL) & (hi > wb.DARK_LEVEL) & (hi - lo <= wb.MAX_CHROMA * hi)
        if np.count_nonzero(ok) < wb.MIN_PIXELS:
            return np.ones(3)
        grey = x[ok]
        luma = grey @ wb._LUMA
        light = grey[luma >= np.quantile(luma, 1.0 - wb.TOP_FRACTION)].mean(axis=0)
        return np.minimum(light.max() / np.maximum(light, 1e-9), wb.MAX_GAIN)

    rng = np.random.default_rng(7)
    images = [_scene((1.0, 0.97, 0.9)), _scene((0.8, 0.9, 1.0))]
    images += [rng.integers(0, 256, (48, 64, 4), dtype=np.uint8) for _ in range(5)]
    images += [np.clip(rng.normal(120, 15, (48, 64, 3)) * (1.0, 0.95, 0.85), 0, 255).astype(np.uint8)
               for _ in range(5)]
    for image in images:
        gains = white_balance_gains(image)
        assert np.array_equal(gains, gains_reference(image))
        out = white_balance(image, "grey_pixels")
        expected = np.array(image, copy=True)
        if not np.allclose(gains, 1.0):
            expected[..., :3] = np.clip(np.round(image[..., :3] * gains), 0, 255).astype(np.uint8)
        assert out.dtype == np.uint8 and np.array_equal(out, expected)
    assert any(not np.allclose(white_balance_gains(im), 1.0) for im in images)  # the tables were used
    with pytest.raises(ValueError, match="uint8"):
        white_balance(images[0].astype(np.float32), "grey_pixels")
