"""The optional hue histogram per SIFT keypoint (``BagOfFeaturesParams.colour_weight``).

Grey SIFT cannot tell apart two textures of the same grey pattern in other colours; the hue
part of the descriptor can, and does not change with the brightness of the light.
"""

import json

import cv2
import numpy as np
import pytest

from av_drake.perception.bag_of_features import BagOfFeatures, BagOfFeaturesParams, SiftDescriber
from av_drake.perception.sift import COLOUR_BINS, descriptor_size, hue_histograms
from tests.test_bag_of_features import make_texture, make_view

COLOUR = BagOfFeaturesParams(vocabulary_size=40, max_features=300, seed=3, colour_weight=1.0)
GREY = BagOfFeaturesParams(vocabulary_size=40, max_features=300, seed=3)


def _tinted(grey: np.ndarray, cr: float, cb: float) -> np.ndarray:
    """An RGB image whose luma is ``grey`` (within rounding) and whose chroma is (cr, cb)."""
    y = 50.0 + grey.astype(float) * (150.0 / 255.0)  # away from 0 and 255: no clipping of R, G, B
    ycrcb = np.stack([y, np.full_like(y, 128.0 + cr), np.full_like(y, 128.0 + cb)], axis=-1)
    return cv2.cvtColor(np.clip(ycrcb, 0, 255).round().astype(np.uint8), cv2.COLOR_YCrCb2RGB)


def _two_tints(n_per_class: int, seed: int):
    """Views of one grey pattern in a warm and a cool tint (labels 0 and 1)."""
    grey = cv2.cvtColor(make_texture(21), cv2.COLOR_RGB2GRAY)
    textures = [_tinted(grey, 35.0, -25.0), _tinted(grey, -35.0, 25.0)]
    rng = np.random.default_rng(seed)
    images, labels = [], []
    for label, texture in enumerate(textures):
        for _ in range(n_per_class):
            images.append(make_view(texture, rng))
            labels.append(label)
    return images, labels


def test_descriptor_size_grows_by_the_hue_bins_only_with_a_colour_weight():
    assert descriptor_size(GREY) == 128
    assert descriptor_size(COLOUR) == 128 + COLOUR_BINS
    image = make_view(make_texture(5), np.random.default_rng(0))
    assert SiftDescriber(GREY)(image).shape[1] == 128
    assert SiftDescriber(COLOUR)(image).shape[1] == 128 + COLOUR_BINS


def test_colour_descriptors_keep_the_sift_part_and_add_nothing_on_a_grey_image():
    image = make_view(make_texture(5), np.random.default_rng(0))
    with_colour, grey_only = SiftDescriber(COLOUR)(image), SiftDescriber(GREY)(image)
    np.testing.assert_array_equal(with_colour[:, :128], grey_only)
    assert with_colour[:, 128:].max() > 0.0
    grey_image = cv2.cvtColor(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), cv2.COLOR_GRAY2RGB)
    d = SiftDescriber(COLOUR)(grey_image)
    assert len(d) > 0 and not d[:, 128:].any()


def test_hue_histogram_puts_a_red_patch_in_the_red_bin_whatever_its_brightness():
    patch = np.zeros((40, 40, 3), np.uint8)
    patch[:] = (200, 20, 20)
    kp = [cv2.KeyPoint(20.0, 20.0, 8.0)]
    bright = hue_histograms(patch, kp)[0]
    assert bright.argmax() == 0 and bright.sum() == pytest.approx(1.0, abs=1e-5)
    dim = hue_histograms((patch * 0.4).astype(np.uint8), kp)[0]  # value 0.31: still above black
    np.testing.assert_allclose(dim, bright, atol=0.02)
    black = hue_histograms((patch * 0.05).astype(np.uint8), kp)[0]  # value 0.04: no hue vote
    assert not black.any()


def test_colour_tells_apart_one_grey_pattern_in_two_tints_where_grey_sift_cannot():
    train, calib, test = _two_tints(16, 1), _two_tints(10, 2), _two_tints(12, 3)
    names = ["warm", "cool"]
    accuracy = {}
    for kind, params in (("grey", GREY), ("colour", COLOUR)):
        model = BagOfFeatures.fit(*train, *calib, names, params)
        predicted = np.array([model.predict(im).best_class for im in test[0]])
        accuracy[kind] = float(np.mean(predicted == np.array(test[1])))
    assert accuracy["colour"] >= 0.95, accuracy
    assert accuracy["grey"] <= 0.8, accuracy  # the grey images are the same pattern (chance: 0.5)


def test_colour_model_round_trips_and_plain_models_do_not_mention_it(tmp_path):
    train, calib = _two_tints(8, 1), _two_tints(6, 2)
    model = BagOfFeatures.fit(*train, *calib, ["warm", "cool"], COLOUR)
    assert model.vocabulary.shape == (40, 128 + COLOUR_BINS)
    model.save(tmp_path / "m")
    assert json.loads((tmp_path / "m" / "model.json").read_text())["params"]["colour_weight"] == 1.0
    loaded = BagOfFeatures.load(tmp_path / "m")
    assert loaded.params == COLOUR
    image = _two_tints(1, 9)[0][0]
    np.testing.assert_array_equal(loaded.predict(image).scores, model.predict(image).scores)
    grey = BagOfFeatures.fit(*train, *calib, ["warm", "cool"], GREY)
    grey.save(tmp_path / "g")
    assert "colour_weight" not in json.loads((tmp_path / "g" / "model.json").read_text())["params"]


def test_descriptors_of_the_wrong_length_are_named():
    train, calib = _two_tints(8, 1), _two_tints(6, 2)
    model = BagOfFeatures.fit(*train, *calib, ["warm", "cool"], COLOUR)
    with pytest.raises(ValueError, match=r"\(N, 136\)"):
        model.histogram(np.zeros((3, 128), np.float32))


@pytest.mark.parametrize("value", [-0.5, float("nan"), float("inf"), True])
def test_bad_colour_weight_is_named(value):
    with pytest.raises(ValueError, match="colour_weight"):
        BagOfFeaturesParams(colour_weight=value)


def test_colour_descriptors_are_integers_their_training_dtype_holds_exactly():
    """Training keeps descriptors in descriptor_dtype: a colour entry above 255 must survive it
    (uint8 would wrap it and train the words on other numbers than inference sees)."""
    from av_drake.perception.sift import descriptor_dtype

    strong = BagOfFeaturesParams(vocabulary_size=40, max_features=300, seed=3, colour_weight=2.0)
    image = _two_tints(1, 4)[0][0]
    d = SiftDescriber(strong)(image)
    assert d[:, 128:].max() > 255.0  # 2 x 512 x a patch's main hue share
    np.testing.assert_array_equal(d, np.round(d))
    np.testing.assert_array_equal(d.astype(descriptor_dtype(strong)).astype(np.float32), d)
    assert descriptor_dtype(GREY) == np.uint8
    with pytest.raises(ValueError, match="colour_weight must be <= 100"):
        BagOfFeaturesParams(colour_weight=101.0)


def test_depth_edge_filter_drops_exactly_the_keypoints_on_a_depth_step():
    """A keypoint whose neighbourhood spans a depth step (an occluding edge) is dropped, the
    others are kept; the describer returns only the kept keypoints' descriptors."""
    from av_drake.perception.sift import depth_edge_filter

    image = make_texture(4)
    h, w = image.shape[:2]
    describe = SiftDescriber(COLOUR)
    every = describe(image)
    flat = describe(image, keypoint_filter=depth_edge_filter(np.full((h, w), 0.3), 0.03))
    np.testing.assert_array_equal(flat, every)  # no depth edge: every keypoint kept
    step = np.full((h, w), 0.3)
    step[:, : w // 2] = 0.2  # a 10 cm step down the middle (inf = far is allowed too)
    step[0, 0] = np.inf
    keep = depth_edge_filter(step, 0.03)
    kept = describe(image, keypoint_filter=keep)
    assert 0 < kept.shape[0] < every.shape[0]
    points = [type("K", (), {"pt": (x, 40.0), "size": 8.0}) for x in (w / 2 - 1, 10.0, w - 10.0)]
    np.testing.assert_array_equal(keep(points, 1.0), [False, True, True])
    assert describe(image, keypoint_filter=lambda kps, scale: np.zeros(len(kps), bool)).shape == (0, every.shape[1])
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="max_range_m"):
            depth_edge_filter(step, bad)
    with pytest.raises(ValueError, match="depth"):
        depth_edge_filter(np.zeros(5), 0.03)



def test_hue_vote_maps_equal_the_per_bin_split_byte_for_byte():
    """The votes placed by index are the linear split computed bin by bin (the module's first
    form): the same float32 maps, so the histograms, models and protocol lines do not move."""
    from av_drake.perception.sift import hue_vote_maps, hue_vote_split

    rgb = np.random.default_rng(3).integers(0, 256, (60, 80, 3), dtype=np.uint8)
    lo, frac, weight = hue_vote_split(rgb)
    expected = np.zeros((COLOUR_BINS,) + lo.shape, np.float32)
    for b in range(COLOUR_BINS):
        expected[b] = weight * np.where(lo == b, 1.0 - frac, 0.0) + \
            weight * np.where((lo + 1) % COLOUR_BINS == b, frac, 0.0)
    maps = hue_vote_maps(rgb)
    assert maps.dtype == np.float32 and np.count_nonzero(maps) > rgb.shape[0] * rgb.shape[1]
    np.testing.assert_array_equal(maps, expected)
