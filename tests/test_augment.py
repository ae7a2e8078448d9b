"""Training-view augmentations (av_drake.perception.augment) and their place in training."""

import numpy as np
import pytest

from av_drake.paths import builtin_object_set
from av_drake.perception.augment import (
    AUGMENTATIONS, ERASE_AREA, check_augment, photometric, random_erase)
from av_drake.perception.bag_of_features import BagOfFeatures, BagOfFeaturesParams
from av_drake.recognition.model_cache import TrainingOptions, TrainingSize, recognizer_dir
from av_drake.recognition.training import ViewSampling, train_recognizer
from av_drake.station.scenario import CameraParams


def _image(seed=0, shape=(60, 80, 3)):
    return np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)


@pytest.mark.parametrize("name", sorted(AUGMENTATIONS))
def test_same_seed_same_image_other_seed_other_image(name):
    f, img = AUGMENTATIONS[name], _image()
    a = f(img, np.random.default_rng(3))
    assert a.shape == img.shape and a.dtype == np.uint8
    assert np.array_equal(a, f(img, np.random.default_rng(3)))
    assert not np.array_equal(a, f(img, np.random.default_rng(4)))
    assert not np.array_equal(a, img)


def test_photometric_is_one_monotone_tone_curve_for_every_pixel_and_keeps_alpha():
    img = _image(shape=(40, 50, 4))
    out = photometric(img, np.random.default_rng(0))
    rgb_in, rgb_out = img[..., :3].ravel(), out[..., :3].ravel()
    order = np.argsort(rgb_in, kind="stable")
    assert np.all(np.diff(rgb_out[order].astype(int)) >= 0)  # brighter in, never darker out
    # One output per input level: the same level maps to the same value everywhere.
    for level in np.unique(rgb_in)[:20]:
        assert len(np.unique(rgb_out[rgb_in == level])) == 1
    assert np.array_equal(out[..., 3], img[..., 3])


def test_photometric_gains_both_clip_to_white_and_darken_over_seeds():
    img = np.full((10, 10), 128, np.uint8)
    values = {int(photometric(img, np.random.default_rng(s))[0, 0]) for s in range(200)}
    assert 255 in values and min(values) < 64


def test_random_erase_fills_one_rectangle_of_the_documented_area_with_one_grey():
    img = _image(shape=(120, 160))
    for seed in range(30):
        out = random_erase(img, np.random.default_rng(seed))
        changed = out != img
        ys, xs = np.nonzero(changed)
        assert len(ys) > 0
        box = out[ys.min():ys.max() + 1, xs.min():xs.max() + 1]
        assert len(np.unique(box)) == 1  # the bounding box of the change is one filled rectangle
        area = box.size / img.size
        assert ERASE_AREA[0] * 0.8 <= area <= ERASE_AREA[1] * 1.2
        outside = np.ones_like(changed)
        outside[ys.min():ys.max() + 1, xs.min():xs.max() + 1] = False
        assert np.array_equal(out[outside], img[outside])


@pytest.mark.parametrize("bad, match", [("erase", "the string"), (["blur"], "distinct names"),
                                        (["erase", "erase"], "distinct names")])
def test_bad_augment_names_are_named(bad, match):
    with pytest.raises(ValueError, match=match):
        check_augment(bad)
    with pytest.raises(ValueError, match="TrainingOptions.augment"):
        TrainingOptions(augment=bad)


def test_bad_images_are_refused():
    with pytest.raises(ValueError, match="uint8 image"):
        photometric(np.zeros((4, 4), np.float32), np.random.default_rng(0))
    with pytest.raises(ValueError, match="uint8 image"):
        random_erase(np.zeros(5, np.uint8), np.random.default_rng(0))


def test_augment_is_part_of_the_cache_key():
    base = recognizer_dir(builtin_object_set(), CameraParams(), 0.35, TrainingSize(), TrainingOptions())
    other = recognizer_dir(builtin_object_set(), CameraParams(), 0.35, TrainingSize(),
                           TrainingOptions(augment=tuple(sorted(AUGMENTATIONS))))
    assert base != other
    assert TrainingOptions(augment=["erase"]).augment == ("erase",)


def test_training_with_augmentation_adds_views_and_records_them(tmp_path):
    """The augmented copies enter the vocabulary's and the SVM's training set: with them the
    model differs from the one trained without, and its metadata names them."""
    from av_drake.station.objects import load_object_set

    names = list(load_object_set(builtin_object_set()).names)[:2]
    kw = dict(n_train=6, n_calib=4, n_test=4, seed=1, objects=names, plot_azimuths=0, plot_elevations=0,
              progress=False, params=BagOfFeaturesParams(vocabulary_size=30),
              sampling=ViewSampling(width=120, height=90, n_platform_angles=1))
    train_recognizer(builtin_object_set(), tmp_path / "plain", **kw)
    train_recognizer(builtin_object_set(), tmp_path / "aug", augment=("erase",), **kw)
    plain, aug = BagOfFeatures.load(tmp_path / "plain"), BagOfFeatures.load(tmp_path / "aug")
    assert "augment" not in plain.metadata["training"] and aug.metadata["training"]["augment"] == ["erase"]
    assert len(aug.support_vectors) != len(plain.support_vectors) or not np.allclose(
        aug.vocabulary, plain.vocabulary)
    with pytest.raises(ValueError, match="distinct names"):
        train_recognizer(builtin_object_set(), tmp_path / "bad", augment=("nope",), **kw)


def test_random_erase_colour_fills_one_rectangle_with_one_colour_of_any_hue():
    from av_drake.perception.augment import random_erase_colour
    img = np.dstack([_image(shape=(120, 160))] * 3)
    hues = set()
    for seed in range(30):
        out = random_erase_colour(img, np.random.default_rng(seed))
        changed = (out != img).any(axis=2)
        ys, xs = np.nonzero(changed)
        box = out[ys.min():ys.max() + 1, xs.min():xs.max() + 1].reshape(-1, 3)
        assert len(np.unique(box, axis=0)) == 1  # one filled rectangle of one colour
        assert ERASE_AREA[0] * 0.8 <= box.shape[0] / (120 * 160) <= ERASE_AREA[1] * 1.2
        hues.add(int(np.argmax(box[0])))
        assert np.array_equal(out[~changed], img[~changed])
    assert hues == {0, 1, 2}  # red, green and blue dominated fills all occur
    same = random_erase_colour(img, np.random.default_rng(4))
    assert np.array_equal(same, random_erase_colour(img, np.random.default_rng(4)))
    grey = _image(shape=(120, 160))
    assert random_erase_colour(grey, np.random.default_rng(0)).shape == grey.shape
    rgba = np.dstack([img, np.full((120, 160), 200, np.uint8)])
    assert np.all(random_erase_colour(rgba, np.random.default_rng(1))[..., 3] == 200)


def test_random_erase_colour_gives_a_single_channel_image_a_grey():
    from av_drake.perception.augment import random_erase_colour
    img = _image(shape=(60, 80))[..., None]
    out = random_erase_colour(img, np.random.default_rng(2))
    assert out.shape == img.shape and (out != img).any()
    np.testing.assert_array_equal(out, random_erase(img, np.random.default_rng(2)))  # the same grey draw


def test_occlude_most_covers_the_middle_with_one_colour_and_its_copies_are_negatives(tmp_path, monkeypatch):
    from av_drake.perception.augment import NEGATIVE_AUGMENTATIONS, OCCLUDE_SIDE, occlude_most
    img = np.dstack([_image(shape=(120, 160))] * 3)
    for seed in range(20):
        out = occlude_most(img, np.random.default_rng(seed))
        changed = (out != img).any(axis=2)
        ys, xs = np.nonzero(changed)
        box = out[ys.min():ys.max() + 1, xs.min():xs.max() + 1].reshape(-1, 3)
        assert len(np.unique(box, axis=0)) == 1  # one rectangle of one colour
        h, w = ys.max() - ys.min() + 1, xs.max() - xs.min() + 1
        assert OCCLUDE_SIDE[0] * 120 - 2 <= h <= OCCLUDE_SIDE[1] * 120 + 2
        assert OCCLUDE_SIDE[0] * 160 - 2 <= w <= OCCLUDE_SIDE[1] * 160 + 2
        assert changed[60, 80]  # the middle, where the viewsphere's object sits, is covered
    assert "occlude_most" in NEGATIVE_AUGMENTATIONS
    # In training its copies are NO_CLASS, one per training and calibration view; the classes stay.
    from av_drake.perception.bof_training import NO_CLASS
    from av_drake.station.objects import load_object_set
    names = list(load_object_set(builtin_object_set()).names)[:2]
    seen = {}
    fit = BagOfFeatures.fit_descriptors.__func__

    def spy(cls, train_d, train_labels, calib_d, calib_labels, *args, **kwargs):
        seen["train"], seen["calib"] = list(train_labels), list(calib_labels)
        return fit(cls, train_d, train_labels, calib_d, calib_labels, *args, **kwargs)
    monkeypatch.setattr(BagOfFeatures, "fit_descriptors", classmethod(spy))
    kw = dict(n_train=6, n_calib=4, n_test=4, seed=1, objects=names, plot_azimuths=0, plot_elevations=0,
              progress=False, params=BagOfFeaturesParams(vocabulary_size=30),
              sampling=ViewSampling(width=120, height=90, n_platform_angles=1))
    train_recognizer(builtin_object_set(), tmp_path / "neg", augment=("occlude_most",), **kw)
    model = BagOfFeatures.load(tmp_path / "neg")
    assert model.class_names == names and model.metadata["training"]["augment"] == ["occlude_most"]
    assert seen["train"].count(NO_CLASS) == 6 * 2 and seen["calib"].count(NO_CLASS) == 4 * 2
    assert sorted(set(seen["train"])) == [NO_CLASS, 0, 1]
