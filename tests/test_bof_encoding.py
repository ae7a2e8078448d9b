"""The bag-of-features histogram encodings, the pre-blur and their model files.

The soft square-root encoding exists to take the quantisation noise out of f_g: a descriptor
that crosses the border between two words must move the histogram a little, not by a vote.
"""

import json

import cv2
import numpy as np
import pytest

from av_drake.perception.bag_of_features import BagOfFeatures, BagOfFeaturesParams, SiftDescriber
from av_drake.perception.bof_encoding import (
    encode, hard_histogram, nearest_word_sigma2, soft_sqrt_histogram)
from tests.test_bag_of_features import CLASS_NAMES, held_out_views, make_views  # noqa: F401  (fixture)


def _words(v=6, seed=0):
    voc = np.random.default_rng(seed).normal(0.0, 50.0, (v, 128)).astype(np.float32)
    return voc, np.einsum("ij,ij->i", voc, voc)


def test_hard_histogram_counts_nearest_words():
    voc, voc_sq = _words()
    d = np.concatenate([voc[[0, 0, 3]] + 0.5, voc[[5]] - 0.5]).astype(np.float32)
    np.testing.assert_allclose(hard_histogram(d, voc, voc_sq), [0.5, 0, 0, 0.25, 0, 0.25])
    assert not hard_histogram(np.zeros((0, 128), np.float32), voc, voc_sq).any()


def test_soft_sqrt_has_unit_norm_and_splits_a_border_vote_evenly():
    voc, voc_sq = _words()
    mid = ((voc[1] + voc[2]) / 2)[None].astype(np.float32)  # equidistant from words 1 and 2
    h = soft_sqrt_histogram(mid, voc, voc_sq, neighbours=2, sigma2=1e4)
    np.testing.assert_allclose(h[[1, 2]], np.sqrt([0.5, 0.5]), rtol=1e-5)
    assert h[[0, 3, 4, 5]].max() == 0.0
    many = np.random.default_rng(1).normal(0, 50, (40, 128)).astype(np.float32)
    assert np.linalg.norm(soft_sqrt_histogram(many, voc, voc_sq, 5, 1e4)) == pytest.approx(1.0)


def test_soft_sqrt_with_one_neighbour_is_the_root_of_the_hard_histogram():
    voc, voc_sq = _words()
    d = np.random.default_rng(2).normal(0, 50, (30, 128)).astype(np.float32)
    np.testing.assert_allclose(soft_sqrt_histogram(d, voc, voc_sq, 1, 1e4),
                               np.sqrt(hard_histogram(d, voc, voc_sq)))


def test_a_descriptor_crossing_a_word_border_moves_the_soft_histogram_little():
    """Hard votes jump by a whole vote at the border; the soft histogram changes continuously."""
    voc, voc_sq = _words()
    rest = voc[[0, 3, 4, 5]] + 1.0
    sigma2 = nearest_word_sigma2(np.concatenate([voc + 5.0, voc - 5.0]), voc)
    jumps = {"hard": [], "soft_sqrt": []}
    for kind in jumps:
        prev = None
        for t in np.linspace(0.45, 0.55, 11):  # word 1 -> word 2, across the middle
            d = np.concatenate([rest, ((1 - t) * voc[1] + t * voc[2])[None]]).astype(np.float32)
            h = encode(d, voc, voc_sq, kind, 5, sigma2 * 50)
            if prev is not None:
                jumps[kind].append(np.abs(h - prev).sum())
            prev = h
    assert max(jumps["hard"]) == pytest.approx(2 * 1 / 5)  # one of five votes moved words
    assert max(jumps["soft_sqrt"]) < 0.2 * max(jumps["hard"])


def test_nearest_word_sigma2_is_the_median_squared_distance():
    voc, _ = _words()
    d = np.concatenate([voc[:3] + 1.0, voc[:2] + 2.0]).astype(np.float32)  # squared 128, 128, 128, 512, 512
    assert nearest_word_sigma2(d, voc) == pytest.approx(128.0, rel=1e-3)
    assert nearest_word_sigma2(voc, voc) == 1.0  # every descriptor on a word


def test_blur_sigma_blurs_the_grey_image_before_sift():
    img = make_views(1, seed=5)[0][0]
    plain = SiftDescriber(BagOfFeaturesParams())
    blurred = SiftDescriber(BagOfFeaturesParams(blur_sigma=1.0))
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    pre = cv2.cvtColor(cv2.GaussianBlur(grey, (0, 0), 1.0), cv2.COLOR_GRAY2RGB)
    np.testing.assert_array_equal(blurred(img), plain(pre))
    assert blurred(img).shape != plain(img).shape or not np.array_equal(blurred(img), plain(img))


SOFT = BagOfFeaturesParams(vocabulary_size=60, max_features=300, seed=3, encoding="soft_sqrt",
                           blur_sigma=0.8, gamma_scale=2.0)


@pytest.fixture(scope="module")
def soft_model():
    train, calib = make_views(20, seed=1), make_views(12, seed=2)
    return BagOfFeatures.fit(train[0], train[1], calib[0], calib[1], CLASS_NAMES, SOFT)


def test_soft_model_recognises_held_out_views(soft_model, held_out_views):  # noqa: F811
    images, labels, _ = held_out_views
    predicted = [soft_model.predict(im).best_class for im in images]
    assert np.mean(np.array(predicted) == labels) >= 0.8
    assert soft_model.soft_sigma2 > 1.0
    h = soft_model.histogram(soft_model.describe(images[0]))
    assert np.linalg.norm(h) == pytest.approx(1.0)


def test_soft_model_round_trips_through_its_files(soft_model, held_out_views, tmp_path):  # noqa: F811
    soft_model.save(tmp_path / "m")
    doc = json.loads((tmp_path / "m" / "model.json").read_text())
    assert doc["params"]["encoding"] == "soft_sqrt" and doc["soft_sigma2"] == soft_model.soft_sigma2
    loaded = BagOfFeatures.load(tmp_path / "m")
    assert loaded.params == SOFT and loaded.soft_sigma2 == soft_model.soft_sigma2
    for im in held_out_views[0][:4]:
        np.testing.assert_array_equal(loaded.predict(im).scores, soft_model.predict(im).scores)


def test_hard_model_files_do_not_mention_the_new_parameters(tmp_path):
    train, calib = make_views(8, seed=1), make_views(6, seed=2)
    m = BagOfFeatures.fit(train[0], train[1], calib[0], calib[1], CLASS_NAMES,
                          BagOfFeaturesParams(vocabulary_size=30, seed=3))
    m.save(tmp_path / "m")
    doc = json.loads((tmp_path / "m" / "model.json").read_text())
    assert "soft_sigma2" not in doc
    assert not {"encoding", "soft_neighbours", "blur_sigma", "gamma_scale"} & set(doc["params"])


def test_gamma_scale_multiplies_the_rbf_width_rule():
    train, calib = make_views(8, seed=1), make_views(6, seed=2)
    args = (train[0], train[1], calib[0], calib[1], CLASS_NAMES)
    g1 = BagOfFeatures.fit(*args, BagOfFeaturesParams(vocabulary_size=30, seed=3)).gamma
    g2 = BagOfFeatures.fit(*args, BagOfFeaturesParams(vocabulary_size=30, seed=3, gamma_scale=2.0)).gamma
    assert g2 == pytest.approx(2.0 * g1)


@pytest.mark.parametrize("field, value", [("encoding", "fuzzy"), ("soft_neighbours", 0), ("blur_sigma", -1.0),
                                          ("blur_sigma", float("nan")), ("gamma_scale", 0.0)])
def test_bad_encoding_params_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        BagOfFeaturesParams(**{field: value})


def test_bad_soft_sigma2_is_refused(soft_model):
    with pytest.raises(ValueError, match="soft_sigma2"):
        BagOfFeatures(params=SOFT, class_names=CLASS_NAMES, vocabulary=soft_model.vocabulary,
                      support_vectors=soft_model.support_vectors, dual_coef=soft_model.dual_coef,
                      intercept=soft_model.intercept, gamma=soft_model.gamma, w_norm=soft_model.w_norm,
                      platt_a=soft_model.platt_a, platt_b=soft_model.platt_b, soft_sigma2=0.0)
