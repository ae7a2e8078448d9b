"""Tests of the bag-of-features core on seeded synthetic images.

Each class is a set of "faces", each face a seeded random texture drawn with OpenCV; a view
is a face under a random similarity warp, brightness change and noise.  Classes 0 and 1
share one face (like objects sharing a side panel), class 2 has only its own face.
"""

import json

import cv2
import numpy as np
import pytest

from av_drake.perception.bag_of_features import (
    FORMAT_VERSION,
    BagOfFeatures,
    BagOfFeaturesParams,
    ModelFormatError,
    SiftDescriber,
)
from av_drake.perception.bof_training import fit_platt

CLASS_NAMES = ["alpha", "beta", "gamma"]
# Faces seen for each class; "shared" belongs to two classes.
CLASS_FACES = {0: ["a", "shared"], 1: ["b", "shared"], 2: ["c"]}
FACE_SEEDS = {"a": 11, "b": 12, "c": 13, "shared": 14}


def make_texture(seed: int, size: int = 200) -> np.ndarray:
    """A seeded (size, size, 3) uint8 texture of random filled and outlined shapes."""
    rng = np.random.default_rng(seed)
    img = np.empty((size, size, 3), np.uint8)
    img[:] = rng.integers(0, 256, 3)
    for _ in range(40):
        color = tuple(int(v) for v in rng.integers(0, 256, 3))
        kind = rng.integers(0, 3)
        p = tuple(int(v) for v in rng.integers(0, size, 2))
        if kind == 0:
            cv2.circle(img, p, int(rng.integers(4, 25)), color, -1)
        elif kind == 1:
            q = tuple(int(v) for v in rng.integers(0, size, 2))
            cv2.rectangle(img, p, q, color, int(rng.integers(1, 4)) if rng.random() < 0.5 else -1)
        else:
            pts = rng.integers(0, size, (4, 2)).astype(np.int32)
            cv2.polylines(img, [pts], bool(rng.integers(0, 2)), color, int(rng.integers(1, 4)))
    return img


def make_view(texture: np.ndarray, rng, width: int = 160, height: int = 120) -> np.ndarray:
    """A random similarity-warped, re-lit, noisy (height, width, 3) uint8 view of a texture."""
    s = texture.shape[0]
    m = cv2.getRotationMatrix2D((s / 2, s / 2), rng.uniform(-25, 25), rng.uniform(0.45, 0.6))
    m[:, 2] += (width / 2 - s / 2 + rng.uniform(-10, 10), height / 2 - s / 2 + rng.uniform(-8, 8))
    out = cv2.warpAffine(texture, m, (width, height), borderValue=(128, 128, 128))
    out = out.astype(float) * rng.uniform(0.8, 1.2) + rng.normal(0.0, 4.0, out.shape)
    return np.clip(out, 0, 255).astype(np.uint8)


def make_views(n_per_class: int, seed: int):
    """(images, labels, faces) with faces alternating within each class."""
    textures = {f: make_texture(s) for f, s in FACE_SEEDS.items()}
    rng = np.random.default_rng(seed)
    images, labels, faces = [], [], []
    for c, face_list in CLASS_FACES.items():
        for i in range(n_per_class):
            face = face_list[i % len(face_list)]
            images.append(make_view(textures[face], rng))
            labels.append(c)
            faces.append(face)
    return images, labels, faces


W_SYNTH = 160  # width of the synthetic views
SMALL_PARAMS = BagOfFeaturesParams(vocabulary_size=60, max_features=300, seed=3)


def train_synthetic_model(params: BagOfFeaturesParams = SMALL_PARAMS) -> BagOfFeatures:
    """A model trained on 20 views per class, calibrated on 12 others."""
    train = make_views(20, seed=1)
    calib = make_views(12, seed=2)
    return BagOfFeatures.fit(
        train[0], train[1], calib[0], calib[1], CLASS_NAMES, params, metadata={"origin": "synthetic"}
    )


@pytest.fixture(scope="module")
def model():
    return train_synthetic_model()


@pytest.fixture(scope="module")
def held_out_views():
    return make_views(12, seed=3)


@pytest.fixture(scope="module")
def results(model, held_out_views):
    return [model.predict(im) for im in held_out_views[0]]


def test_held_out_accuracy_far_above_chance(results, held_out_views):
    labels, faces = np.array(held_out_views[1]), np.array(held_out_views[2])
    best = np.array([r.best_class for r in results])
    assert np.mean(best == labels) >= 0.7  # chance is 1/3
    distinctive = faces != "shared"
    assert np.mean(best[distinctive] == labels[distinctive]) >= 0.9


def test_probabilities_sum_to_one_and_best_is_argmax(results):
    for r in results:
        assert r.probabilities.shape == (3,)
        assert np.all(r.probabilities > 0.0)
        assert r.probabilities.sum() == pytest.approx(1.0, abs=1e-12)
        assert r.best_class == int(np.argmax(r.probabilities))
        assert r.f_g == r.scores[r.best_class]
        assert r.num_features > 0


def test_f_g_larger_on_distinctive_face_than_on_shared_face(results, held_out_views):
    labels, faces = np.array(held_out_views[1]), np.array(held_out_views[2])
    f_g = np.array([r.f_g for r in results])
    for c in (0, 1):
        own = f_g[(labels == c) & (faces != "shared")]
        shared = f_g[(labels == c) & (faces == "shared")]
        assert np.median(own) > np.median(shared)


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((120, 160, 3), np.uint8),  # black
        np.full((120, 160, 4), 255, np.uint8),  # white RGBA
        np.full((7, 5, 3), 90, np.uint8),  # tiny, uniform
    ],
)
def test_image_without_features_has_defined_output(model, image):
    r = model.predict(image)
    assert r.num_features == 0
    assert np.all(np.isfinite(r.probabilities)) and np.isfinite(r.f_g)
    assert r.probabilities.sum() == pytest.approx(1.0, abs=1e-12)
    empty = model.result_from_histogram(np.zeros(SMALL_PARAMS.vocabulary_size), num_features=0)
    np.testing.assert_array_equal(r.scores, empty.scores)


def test_rgba_and_rgb_give_the_same_scores(model, held_out_views):
    rgb = held_out_views[0][0]
    rgba = np.concatenate([rgb, np.full(rgb.shape[:2] + (1,), 255, np.uint8)], axis=2)
    np.testing.assert_array_equal(model.decision(rgb), model.decision(rgba))


def test_working_width_makes_features_independent_of_resolution(model, held_out_views):
    params = BagOfFeaturesParams(vocabulary_size=60, working_width=W_SYNTH)
    describe = SiftDescriber(params)
    small = held_out_views[0][0]
    # Pixel-replicated 2x image: area-averaging it back to the working width is exact.
    large = cv2.resize(small, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
    np.testing.assert_array_equal(describe(large), describe(small))
    assert describe(small).shape[0] > 0
    assert not np.array_equal(SiftDescriber(SMALL_PARAMS)(large), describe(small))


def test_histogram_is_normalised_word_counts(model):
    words = model.vocabulary[[0, 0, 5]] + 1e-3  # two votes for word 0, one for word 5
    h = model.histogram(words)
    assert h.sum() == pytest.approx(1.0)
    assert h[0] == pytest.approx(2 / 3) and h[5] == pytest.approx(1 / 3)
    np.testing.assert_array_equal(model.histogram(np.zeros((0, 128), np.float32)), 0.0)


def test_batch_and_single_decision_agree(model, held_out_views):
    hs = np.stack([model.histogram(model.describe(im)) for im in held_out_views[0][:4]])
    batch = model.decision_function(hs)
    assert batch.shape == (4, 3)
    for i in range(4):
        np.testing.assert_allclose(model.decision_function(hs[i]), batch[i], rtol=1e-12, atol=1e-12)


def test_save_load_round_trip_gives_identical_outputs(model, held_out_views, tmp_path):
    model.save(tmp_path / "m")
    loaded = BagOfFeatures.load(tmp_path / "m")
    assert loaded.class_names == CLASS_NAMES
    assert loaded.params == model.params
    assert loaded.metadata == {"origin": "synthetic"}
    for im in held_out_views[0][:6] + [np.zeros((40, 40, 3), np.uint8)]:
        a, b = model.predict(im), loaded.predict(im)
        np.testing.assert_array_equal(a.scores, b.scores)
        np.testing.assert_array_equal(a.probabilities, b.probabilities)
        assert (a.best_class, a.f_g, a.num_features) == (b.best_class, b.f_g, b.num_features)


def _rewrite_json(folder, change):
    path = folder / "model.json"
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))


@pytest.mark.parametrize(
    "corrupt, message",
    [
        (lambda d: (d / "model.json").unlink(), "no model.json"),
        (lambda d: (d / "model.json").write_text("{not json"), "corrupt"),
        (lambda d: _rewrite_json(d, lambda j: j.update(format="someone.else")), "not a"),
        (lambda d: _rewrite_json(d, lambda j: j.update(format_version=FORMAT_VERSION + 1)), "format_version"),
        (lambda d: (d / "arrays.npz").write_bytes(b"garbage"), "SHA-256"),
        (lambda d: (d / "arrays.npz").unlink(), "no arrays.npz"),
    ],
)
def test_corrupt_foreign_or_incompatible_model_gives_clear_error(model, tmp_path, corrupt, message):
    folder = model.save(tmp_path / "m")
    corrupt(folder)
    with pytest.raises(ModelFormatError, match=message):
        BagOfFeatures.load(folder)


def test_vocabulary_size_mismatch_is_reported(model, tmp_path):
    folder = model.save(tmp_path / "m")

    def change(doc):
        doc["vocabulary_size"] = 61
        doc["params"]["vocabulary_size"] = 61

    _rewrite_json(folder, change)
    with pytest.raises(ModelFormatError, match="vocabulary size mismatch"):
        BagOfFeatures.load(folder)


def test_arrays_of_wrong_shape_are_incompatible(model, tmp_path):
    import hashlib

    folder = model.save(tmp_path / "m")
    with np.load(folder / "arrays.npz") as z:
        arrays = dict(z)
    arrays["platt_a"] = arrays["platt_a"][:2]  # one class short
    np.savez(folder / "arrays.npz", **arrays)
    digest = hashlib.sha256((folder / "arrays.npz").read_bytes()).hexdigest()
    _rewrite_json(folder, lambda doc: doc.update(arrays_sha256=digest))
    with pytest.raises(ModelFormatError, match="platt_a"):
        BagOfFeatures.load(folder)


def test_fit_platt_recovers_known_sigmoid():
    rng = np.random.default_rng(0)
    s = rng.normal(0.0, 2.0, 20000)
    p = 1.0 / (1.0 + np.exp(-2.0 * s + 0.5))  # A = -2, B = 0.5
    a, b = fit_platt(s, rng.random(s.size) < p)
    assert a == pytest.approx(-2.0, abs=0.1)
    assert b == pytest.approx(0.5, abs=0.1)


def test_fit_platt_stays_finite_on_separable_scores():
    a, b = fit_platt(np.array([-3.0, -2.0, -1.0, 1.0, 2.0, 3.0]), np.array([0, 0, 0, 1, 1, 1], bool))
    assert np.isfinite(a) and np.isfinite(b) and a < 0.0


def test_fit_platt_needs_both_classes():
    with pytest.raises(ValueError, match="positive and negative"):
        fit_platt(np.array([1.0, 2.0]), np.array([True, True]))


def test_fit_rejects_calibration_set_missing_a_class():
    train = make_views(3, seed=1)
    calib = make_views(2, seed=2)
    keep = [i for i, y in enumerate(calib[1]) if y != 2]
    with pytest.raises(ValueError, match=r"calib set has no images of classes \[2\]"):
        BagOfFeatures.fit(
            train[0], train[1], [calib[0][i] for i in keep], [calib[1][i] for i in keep],
            CLASS_NAMES, SMALL_PARAMS,
        )


def test_fit_rejects_label_count_mismatch():
    train = make_views(2, seed=1)
    with pytest.raises(ValueError, match="train: 6 images but labels of shape"):
        BagOfFeatures.fit(train[0], train[1][:-1], train[0], train[1], CLASS_NAMES, SMALL_PARAMS)


def test_training_is_deterministic_for_a_seed():
    params = BagOfFeaturesParams(vocabulary_size=20, seed=5)
    train = make_views(4, seed=7)
    calib = make_views(3, seed=8)
    m1 = BagOfFeatures.fit(train[0], train[1], calib[0], calib[1], CLASS_NAMES, params)
    m2 = BagOfFeatures.fit(train[0], train[1], calib[0], calib[1], CLASS_NAMES, params)
    np.testing.assert_array_equal(m1.vocabulary, m2.vocabulary)
    np.testing.assert_array_equal(m1.decision(calib[0][0]), m2.decision(calib[0][0]))


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((10, 10), np.uint8),  # grey, no channel axis
        np.zeros((10, 10, 3), np.float32),  # wrong dtype
        np.zeros((10, 10, 2), np.uint8),  # two channels
    ],
)
def test_bad_image_raises_value_error(model, bad):
    with pytest.raises(ValueError, match="image must be"):
        model.predict(bad)


@pytest.mark.parametrize(
    "field, value",
    [("vocabulary_size", 1), ("max_features", -1), ("image_scale", 0.0), ("image_scale", 1.5),
     ("working_width", 4), ("svm_c", 0.0), ("svm_gamma", -1.0), ("max_kmeans_descriptors", 10)],
)
def test_bad_params_raise_value_error(field, value):
    with pytest.raises(ValueError, match=field):
        BagOfFeaturesParams(**{field: value})


def test_probabilities_reject_wrong_number_of_scores(model):
    with pytest.raises(ValueError, match="scores must be"):
        model.probabilities(np.zeros(4))


def test_views_of_no_class_are_negatives_for_every_class():
    """NO_CLASS views (e.g. the ``occlude_most`` augmentation's copies) enter every class's
    SVM and sigmoid as negatives: a view like them then scores lower for every class, while
    the classes' own views are still recognised."""
    from av_drake.perception.bof_training import NO_CLASS

    train, calib, held = make_views(12, seed=1), make_views(8, seed=2), make_views(6, seed=3)
    rng = np.random.default_rng(9)
    other = make_texture(15)  # a texture of none of the classes
    none_train = [make_view(other, rng) for _ in range(12)]
    none_calib = [make_view(other, rng) for _ in range(8)]
    plain = BagOfFeatures.fit(train[0], train[1], calib[0], calib[1], CLASS_NAMES, SMALL_PARAMS)
    negatives = BagOfFeatures.fit(train[0] + none_train, train[1] + [NO_CLASS] * 12,
                                  calib[0] + none_calib, calib[1] + [NO_CLASS] * 8, CLASS_NAMES, SMALL_PARAMS)
    probe = [make_view(other, rng) for _ in range(6)]
    top_plain = np.mean([plain.decision(im).max() for im in probe])
    top_neg = np.mean([negatives.decision(im).max() for im in probe])
    assert top_neg < top_plain - 0.2  # every class's hyperplane now has this texture outside
    accuracy = np.mean([negatives.predict(im).best_class == y for im, y in zip(held[0], held[1])])
    assert accuracy >= 0.8
    with pytest.raises(ValueError, match=r"or -1 \(no class\)"):
        BagOfFeatures.fit(train[0], [-2] + train[1][1:], calib[0], calib[1], CLASS_NAMES, SMALL_PARAMS)
