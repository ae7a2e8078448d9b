"""Recognition under varied light and the f_g noise scale (issue #13, parts 3 and 4).

Two small recognizers on the first three objects of the built-in set (by position, not by
name), 160 x 120 views: one trained as the legacy recognizer (nominal light only, OpenCV's SIFT
contrast threshold), one with the protocol's defaults (``TrainingOptions()``: nominal + the two
training presets low, grazing -- not the protocol's dim light -- and the low contrast threshold).
"""

import dataclasses as dc
import hashlib
import json

import numpy as np
import pytest

from av_drake.paths import builtin_object_set
from av_drake.perception.bag_of_features import BagOfFeatures, BagOfFeaturesParams
from av_drake.perception.sift import normalize_illumination
from av_drake.recognition import RecognitionParams, build_recognition_loop
from av_drake.recognition.loop import loop_fg_scale
from av_drake.recognition.fg_noise import (
    NOISE_MULTIPLE, fg_noise_of_view, fg_scale, fg_scale_from_noise, fg_std_of_frames, model_noise_std,
    resolve_fg_scale)
from av_drake.recognition.model_cache import (
    BOF_FORMAT_VERSION, LEGACY_OPTIONS, TRAINING_ELEVATIONS_DEG, TRAINING_VERSION, TrainingOptions, TrainingSize, recognizer_dir)
from av_drake.recognition.training import ViewSampling, object_set_digest, train_recognizer
from av_drake.station import Scenario, load_object_set
from av_drake.station.scenario import CameraParams
from av_drake.station.views import ViewRenderer

SAMPLING = ViewSampling(width=160, height=120, radius=0.35, elevation_range_deg=(20.0, 70.0), n_platform_angles=2)
SMALL = dict(n_train=12, n_calib=6, n_test=6, seed=0, sampling=SAMPLING, plot_azimuths=0, plot_elevations=0,
             progress=False, test_lighting=("nominal", "dim"))
FIRST_THREE = list(load_object_set(builtin_object_set()).names)[:3]


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    root = tmp_path_factory.mktemp("light")
    nominal = train_recognizer(builtin_object_set(), root / "nominal", objects=FIRST_THREE,
                               params=BagOfFeaturesParams(vocabulary_size=60), noise_frames=3, noise_views=1,
                               **SMALL)
    d = TrainingOptions()
    augmented = train_recognizer(builtin_object_set(), root / "augmented", objects=FIRST_THREE,
                                 params=BagOfFeaturesParams(vocabulary_size=60, normalize=d.normalize,
                                                            contrast_threshold=d.contrast_threshold),
                                 lighting=d.lighting, **SMALL)
    return {"nominal": (nominal, BagOfFeatures.load(root / "nominal")),
            "augmented": (augmented, BagOfFeatures.load(root / "augmented"))}


def _dim_views(n_per_object=4, seed=5):
    """Seeded dim views (not training views) of the three objects: (label, image)."""
    rng = np.random.default_rng(seed)
    views = []
    for label, name in enumerate(FIRST_THREE):
        renderer = ViewRenderer(object_set=builtin_object_set(), object_name=name, lighting="dim",
                                platform_angle_deg=float(rng.uniform(0, 360)), width=160, height=120)
        for _ in range(n_per_object):
            az, el = rng.uniform(-np.pi, np.pi), np.deg2rad(rng.uniform(25, 65))
            views.append((label, renderer.render_view(az, el, 0.35)))
    return views


def test_augmented_recognizer_recognises_dim_views_the_nominal_one_does_not(models):
    _, nominal = models["nominal"]
    _, augmented = models["augmented"]
    views = _dim_views()
    nominal_ok = [nominal.predict(im).best_class == label for label, im in views]
    augmented_ok = [augmented.predict(im).best_class == label for label, im in views]
    assert any(a and not n for a, n in zip(augmented_ok, nominal_ok)), (nominal_ok, augmented_ok)
    assert sum(augmented_ok) > sum(nominal_ok)
    # The training's own held-out dim views (18 here, so ties happen) do not say otherwise.
    assert models["augmented"][0].accuracy_by_lighting["dim"] >= models["nominal"][0].accuracy_by_lighting["dim"]


def test_training_records_lighting_and_normalisation(models, tmp_path):
    report, model = models["augmented"]
    assert model.metadata["training"]["lighting"] == ["nominal", "low", "grazing"]
    assert model.params.contrast_threshold == TrainingOptions().contrast_threshold
    assert json.loads((report.model_dir / "model.json").read_text())["params"]["contrast_threshold"] == \
        TrainingOptions().contrast_threshold
    nominal_report, nominal = models["nominal"]
    assert nominal.metadata["training"]["lighting"] == "nominal"  # as in earlier versions
    # A model with the legacy parameters does not write the new ones (files as before).
    legacy_params = json.loads((nominal_report.model_dir / "model.json").read_text())["params"]
    assert "normalize" not in legacy_params and "contrast_threshold" not in legacy_params
    assert set(report.accuracy_by_lighting) == {"nominal", "dim"}


def test_normalize_illumination():
    rng = np.random.default_rng(0)
    dim = rng.integers(0, 30, size=(60, 80)).astype(np.uint8)
    stretched = normalize_illumination(dim, "stretch")
    assert stretched.max() == 255 and stretched.min() == 0 and stretched.std() > 5 * dim.std()
    assert normalize_illumination(dim, "none") is dim
    assert normalize_illumination(dim, "clahe").shape == dim.shape
    flat = np.full((10, 10), 7, np.uint8)
    np.testing.assert_array_equal(normalize_illumination(flat, "stretch"), flat)
    with pytest.raises(ValueError, match="normalize"):
        normalize_illumination(dim, "gamma")
    with pytest.raises(ValueError, match="normalize"):
        BagOfFeaturesParams(normalize="hist")
    with pytest.raises(ValueError, match="uint8"):
        normalize_illumination(dim.astype(float), "stretch")


def test_cache_key_is_the_old_one_only_for_the_legacy_options():
    camera = CameraParams()
    s = builtin_object_set()
    old_key = json.dumps(dict(set=object_set_digest(s), w=camera.width, h=camera.height, fov=camera.fov_y_deg,
                              r=0.35, el=TRAINING_ELEVATIONS_DEG, format=BOF_FORMAT_VERSION,
                              training=TRAINING_VERSION, **dc.asdict(TrainingSize())), sort_keys=True)
    legacy = recognizer_dir(s, camera, 0.35, options=LEGACY_OPTIONS)
    assert legacy.name == hashlib.sha256(old_key.encode()).hexdigest()[:16]
    # Every option is in the key: the defaults and each change from them retrain.
    others = {recognizer_dir(s, camera, 0.35, options=dc.replace(LEGACY_OPTIONS, **o)) for o in (
        dict(lighting=("nominal", "low")), dict(normalize="clahe"), dict(noise_frames=5),
        dict(contrast_threshold=0.01), dict(vocabulary_size=1000), dict(max_features=1000),
        dict(encoding="soft_sqrt"), dict(blur_sigma=1.0), dict(gamma_scale=2.0), dict(colour_weight=2.0),
        dict(depth_edge_m=0.03))}
    others.add(recognizer_dir(s, camera, 0.35))
    others.add(recognizer_dir(s, camera, 0.35, options=dc.replace(TrainingOptions(), noise_frames=3)))
    assert legacy not in others and len(others) == 13
    # The protocol's recognizer trains with exactly its options' BoF parameters.
    p = TrainingOptions().bof_params()
    assert (p.vocabulary_size, p.max_features, p.encoding, p.blur_sigma, p.gamma_scale, p.colour_weight) == (
        1000, 1000, "soft_sqrt", 1.0, 2.0, 2.0)
    assert LEGACY_OPTIONS.bof_params() == BagOfFeaturesParams(contrast_threshold=0.04)
    for field, value in (("encoding", "fuzzy"), ("blur_sigma", -1.0), ("vocabulary_size", 1)):
        with pytest.raises(ValueError, match=f"TrainingOptions: {field}"):
            TrainingOptions(**{field: value})
    with pytest.raises(ValueError, match="contrast_threshold"):
        TrainingOptions(contrast_threshold=0.0)
    with pytest.raises(ValueError, match="contrast_threshold"):
        BagOfFeaturesParams(contrast_threshold=-1.0)
    with pytest.raises(ValueError, match="lighting"):
        TrainingOptions(lighting=("nominal", "moonlight"))


def test_a_new_training_version_moves_every_cached_recognizer(monkeypatch):
    # A cache filled by older training code is not served to newer code: the version is in the key
    # of the default recognizer, the legacy one and one with other options alike.
    from av_drake.recognition import model_cache
    camera, s = CameraParams(), builtin_object_set()
    variants = (TrainingOptions(), LEGACY_OPTIONS, dc.replace(TrainingOptions(), noise_frames=3))
    now = [recognizer_dir(s, camera, 0.35, options=o) for o in variants]
    monkeypatch.setattr(model_cache, "TRAINING_VERSION", TRAINING_VERSION + 1)
    bumped = [recognizer_dir(s, camera, 0.35, options=o) for o in variants]
    assert all(a.parent == b.parent and a.name != b.name for a, b in zip(now, bumped))
    assert len(set(now) | set(bumped)) == 2 * len(variants)


# ---- the f_g noise and its scale ----------------------------------------------------------

def test_fg_noise_comes_from_the_pose_jitter(models):
    _, model = models["nominal"]
    renderer = ViewRenderer(object_set=builtin_object_set(), object_name=FIRST_THREE[0], width=160, height=120)
    X = renderer.view_pose(np.pi, np.deg2rad(45), 0.35)
    rng = np.random.default_rng(0)
    # Renders are noise free: no jitter, no noise.
    assert fg_noise_of_view(model, renderer.render, X, 3, rng, position_m=0.0, angle_deg=0.0) == 0.0
    # The training stored the model's own estimate from jittered held-out views.
    entry = model.metadata["fg_noise"]
    assert entry["views"] == 3 and entry["frames_per_view"] == 3 and set(entry["per_object"]) == set(FIRST_THREE)
    assert np.isfinite(entry["std_median"]) and entry["std_median"] >= 0.0


def test_fg_std_uses_the_class_best_on_average():
    scores = np.array([[0.5, 1.0], [0.7, 3.0], [0.6, 2.0]])
    probabilities = np.array([[0.9, 0.1], [0.2, 0.8], [0.9, 0.1]])  # class 0 best on average
    assert fg_std_of_frames(scores, probabilities) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="F >= 2"):
        fg_std_of_frames(scores[:1], probabilities[:1])


def test_fg_scale_is_derived_from_the_models_own_noise(models):
    _, model = models["nominal"]
    delta1 = RecognitionParams().nn_esc.delta1
    a = _with_noise(model, 0.05)
    b = _with_noise(model, 0.2)
    assert fg_scale(a, "noise", delta1) == pytest.approx(delta1 / (NOISE_MULTIPLE * 0.05))
    assert fg_scale(a, "noise", delta1) / fg_scale(b, "noise", delta1) == pytest.approx(0.2 / 0.05)
    assert fg_scale(a, "margin", delta1) == 1.0
    assert model_noise_std(model) == model.metadata["fg_noise"]["std_median"]
    with pytest.raises(ValueError, match="noise-frames"):
        fg_scale(models["augmented"][1], "noise", delta1)
    with pytest.raises(ValueError, match="noise_std"):
        fg_scale_from_noise(0.0, delta1)


def _with_noise(model, std):
    copy = BagOfFeatures(params=model.params, class_names=model.class_names, vocabulary=model.vocabulary,
                         support_vectors=model.support_vectors, dual_coef=model.dual_coef, intercept=model.intercept,
                         gamma=model.gamma, w_norm=model.w_norm, platt_a=model.platt_a, platt_b=model.platt_b,
                         metadata={**model.metadata, "fg_noise": {**model.metadata["fg_noise"], "std_median": std}})
    return copy


def test_loop_scales_f_g_by_its_noise_by_default_and_not_in_margin_units(models):
    _, model = models["nominal"]
    model = _with_noise(model, 0.1)
    scenario = Scenario(object=FIRST_THREE[0])
    plain = build_recognition_loop(scenario, RecognitionParams(fg_scale="margin"), model)
    assert not plain.diagram.HasSubsystemNamed("f_g_scale")
    assert RecognitionParams().fg_scale == "auto"  # "noise" for a model with a noise estimate
    scaled = build_recognition_loop(scenario, RecognitionParams(), model)
    gain = scaled.diagram.GetSubsystemByName("f_g_scale")
    expected = fg_scale_from_noise(0.1, RecognitionParams().nn_esc.delta1)
    context = gain.CreateDefaultContext()
    gain.get_input_port().FixValue(context, [2.0])
    assert gain.get_output_port().Eval(context)[0] == pytest.approx(2.0 * expected)
    with pytest.raises(ValueError, match="fg_scale"):
        RecognitionParams(fg_scale="probability")


def test_auto_scale_is_margin_units_for_a_model_without_a_noise_estimate(models):
    _, model = models["nominal"]
    bare = _with_noise(model, 0.1)
    del bare.metadata["fg_noise"]
    scenario = Scenario(object=FIRST_THREE[0])
    assert resolve_fg_scale("auto", bare) == "margin" and resolve_fg_scale("auto", model) == "noise"
    assert loop_fg_scale(RecognitionParams(), bare) == 1.0
    loop = build_recognition_loop(scenario, RecognitionParams(), bare)
    assert not loop.diagram.HasSubsystemNamed("f_g_scale")
    with pytest.raises(ValueError, match="has none"):
        build_recognition_loop(scenario, RecognitionParams(fg_scale="noise"), bare)


def test_protocol_names_a_model_without_noise_estimate_before_any_run(models, tmp_path):
    from av_drake.recognition.protocol import run_protocol

    _, model = models["nominal"]
    bare = _with_noise(model, 0.1)
    del bare.metadata["fg_noise"]
    bare.save(tmp_path / "bare")
    with pytest.raises(ValueError, match="has none"):
        run_protocol(tmp_path / "out", model_dir=tmp_path / "bare", objects=FIRST_THREE[:1], methods=["nn_esc"],
                     angles=[0], conditions=["no-occlusion"], run_options={"fg_scale": "noise"}, progress=False)
    assert not (tmp_path / "out").exists()


def test_low_contrast_threshold_keeps_keypoints_on_a_dim_view():
    """The dim failure is few keypoints under OpenCV's absolute contrast threshold."""
    from av_drake.perception.sift import SiftDescriber

    (_, dim), = _dim_views(n_per_object=1)[:1]
    legacy = SiftDescriber(BagOfFeaturesParams())
    low = SiftDescriber(BagOfFeaturesParams(contrast_threshold=TrainingOptions().contrast_threshold))
    assert len(low(dim)) > 2 * max(len(legacy(dim)), 1)


def test_exposure_scales_every_light_and_the_rendered_shading():
    from av_drake.station.lighting import lighting_parameters

    for preset in ("nominal", "side"):
        ones, halves = lighting_parameters(preset), lighting_parameters(preset, 0.5)
        assert [h.intensity for h in halves] == pytest.approx([0.5 * o.intensity for o in ones])
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="exposure"):
            lighting_parameters("nominal", bad)
    # Dim light is far from clipping, so a quarter of the exposure darkens the object's pixels
    # by about a quarter (8-bit rounding aside); the unlit background is not shaded.
    name = FIRST_THREE[0]
    images = [ViewRenderer(object_set=builtin_object_set(), object_name=name, lighting="dim", width=160,
                           height=120, exposure=e) for e in (1.0, 0.25)]
    rgb = [r.render_view(np.pi, np.radians(45.0), 0.35)[:, :, :3].astype(float) for r in images]
    label = images[0].render_label(images[0].view_pose(np.pi, np.radians(45.0), 0.35))
    on_object = (label == images[0].object_label) & (rgb[0].sum(axis=2) > 60)
    assert on_object.sum() > 100
    ratio = rgb[1][on_object].sum() / rgb[0][on_object].sum()
    assert 0.2 < ratio < 0.3, ratio
