"""Keypoints on depth edges dropped by the model itself (``BagOfFeaturesParams.depth_edge_m``):
the describer needs the depth, the model file keeps the setting, the Recognizer system gets a
``depth_image`` port and the training renders the views' depth."""

import json

import numpy as np
import pytest
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from av_drake.perception.bag_of_features import BagOfFeatures, BagOfFeaturesParams, SiftDescriber
from av_drake.perception.recognizer import Recognizer
from av_drake.perception.sift import depth_edge_filter
from tests.test_bag_of_features import CLASS_NAMES, SMALL_PARAMS, make_texture, make_views

EDGE_M = 0.03
DEPTH_PARAMS = BagOfFeaturesParams(vocabulary_size=60, max_features=300, seed=3, depth_edge_m=EDGE_M)


def step_depth(h, w, column=None):
    """A (h, w) depth image: 0.3 m, 0.2 m left of ``column`` (default the middle): an occluding edge."""
    d = np.full((h, w), 0.3, np.float32)
    d[:, : (w // 2 if column is None else column)] = 0.2
    return d


def test_describer_with_depth_edges_needs_the_depth_and_drops_the_edge_keypoints():
    image = make_texture(4)
    h, w = image.shape[:2]
    plain, edges = SiftDescriber(SMALL_PARAMS), SiftDescriber(DEPTH_PARAMS)
    assert edges.needs_depth and not plain.needs_depth
    depth = step_depth(h, w)
    want = plain(image, keypoint_filter=depth_edge_filter(depth, EDGE_M))
    assert 0 < want.shape[0] < plain(image).shape[0]
    np.testing.assert_array_equal(edges(image, depth=depth), want)
    np.testing.assert_array_equal(edges(image, depth=depth[:, :, None]), want)  # Drake's (H, W, 1)
    np.testing.assert_array_equal(edges(image, depth=np.full((h, w), 0.3)), plain(image))  # no edge
    # A caller's own filter is applied as well as the depth edges'.
    left = lambda kps, scale: np.array([k.pt[0] / scale < w / 2 for k in kps])  # noqa: E731
    both = edges(image, keypoint_filter=left, depth=depth)
    assert 0 < both.shape[0] < want.shape[0]
    # A model without depth edges ignores a depth image.
    np.testing.assert_array_equal(plain(image, depth=depth), plain(image))
    with pytest.raises(ValueError, match="depth_edge_m=0.03.*needs the image's depth"):
        edges(image)
    with pytest.raises(ValueError, match=r"depth must be \(H, W\) = \(200, 200\)"):
        edges(image, depth=np.zeros((100, 200)))


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf"), "3cm", True])
def test_bad_depth_edge_m_is_named(bad):
    with pytest.raises(ValueError, match="depth_edge_m"):
        BagOfFeaturesParams(depth_edge_m=bad)


@pytest.fixture(scope="module")
def depth_model():
    """A synthetic model trained with depth edges: each view's depth has a step at a seeded column."""
    train, calib = make_views(20, seed=1), make_views(12, seed=2)
    rng = np.random.default_rng(5)

    def depths(images):
        return [step_depth(*im.shape[:2], int(rng.integers(20, 140))) for im in images]

    return BagOfFeatures.fit(train[0], train[1], calib[0], calib[1], CLASS_NAMES, DEPTH_PARAMS,
                             train_depths=depths(train[0]), calib_depths=depths(calib[0]))


def test_model_with_depth_edges_round_trips_and_needs_the_depth(depth_model, tmp_path):
    images, labels, _ = make_views(6, seed=3)
    depths = [step_depth(*im.shape[:2]) for im in images]
    before = [depth_model.predict(im, depth=d) for im, d in zip(images, depths)]
    assert np.mean([r.best_class == y for r, y in zip(before, labels)]) > 0.5
    loaded = BagOfFeatures.load(depth_model.save(tmp_path / "m"))
    assert loaded.needs_depth and loaded.params.depth_edge_m == EDGE_M
    for r, im, d in zip(before, images, depths):
        np.testing.assert_array_equal(loaded.predict(im, depth=d).scores, r.scores)
    with pytest.raises(ValueError, match="needs the image's depth"):
        loaded.predict(images[0])
    # A model without depth edges does not write the setting (files of earlier versions unchanged).
    plain = BagOfFeatures._vocabulary_only(SMALL_PARAMS, CLASS_NAMES, depth_model.vocabulary)
    doc = json.loads((plain.save(tmp_path / "plain") / "model.json").read_text())
    assert "depth_edge_m" not in json.dumps(doc["params"])
    doc = json.loads((tmp_path / "m" / "model.json").read_text())
    assert doc["params"]["depth_edge_m"] == EDGE_M


def test_fit_rejects_depths_that_do_not_match_the_images():
    train, calib = make_views(4, seed=1), make_views(2, seed=2)
    with pytest.raises(ValueError, match="train_depths has 1 images for 12 train images"):
        BagOfFeatures.fit(train[0], train[1], calib[0], calib[1], CLASS_NAMES, DEPTH_PARAMS,
                          train_depths=[np.zeros((120, 160))])


def test_recognizer_system_reads_the_depth_port_of_a_depth_model(depth_model):
    from tests.test_bag_of_features import train_synthetic_model

    plain = Recognizer(train_synthetic_model(), width=160, height=120)
    assert plain.num_input_ports() == 1 and plain.get_input_port(0).get_name() == "color_image"
    dut = Recognizer(depth_model, width=160, height=120, time_constant=0.0)
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == ["color_image", "depth_image"]
    rgb = make_views(1, seed=9)[0][0]
    rgba = np.concatenate([rgb, np.full((120, 160, 1), 255, np.uint8)], axis=2)
    depth = step_depth(120, 160)
    context = dut.CreateDefaultContext()
    image, depth_image = ImageRgba8U(160, 120), ImageDepth32F(160, 120)
    image.mutable_data[:] = rgba
    depth_image.mutable_data[:, :, 0] = depth
    dut.GetInputPort("color_image").FixValue(context, image)
    dut.GetInputPort("depth_image").FixValue(context, depth_image)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector())
    want = depth_model.predict(rgba, depth=depth)
    np.testing.assert_allclose(dut.GetOutputPort("scores").Eval(context), want.scores)
    assert dut.GetOutputPort("num_features").Eval(context)[0] == want.num_features
    assert want.num_features < depth_model.predict(rgba, depth=np.full((120, 160), 0.3)).num_features
    dut.GetInputPort("depth_image").FixValue(context, ImageDepth32F(80, 60))
    with pytest.raises(ValueError, match="depth_image is 80x60"):
        dut.EvalUniquePeriodicDiscreteUpdate(context)


def test_a_mask_keeps_the_outline_and_drops_edges_between_foreground_surfaces():
    """With the object region as the mask only an edge between two masked surfaces (an occluder
    in front of the object) drops a keypoint; the object's outline against the background stays."""
    depth = np.full((100, 100), 2.0)  # the background
    depth[:, 20:80] = 0.35  # the object
    depth[:, 20:40] = 0.30  # an occluder in front of its left part
    mask = depth < 1.0
    kp = lambda x: type("K", (), {"pt": (x, 50.0), "size": 6.0})  # noqa: E731
    points = [kp(20.0), kp(40.0), kp(60.0), kp(80.0)]  # outline, occluder rim, object, outline
    np.testing.assert_array_equal(depth_edge_filter(depth, EDGE_M)(points, 1.0), [False, False, True, False])
    np.testing.assert_array_equal(depth_edge_filter(depth, EDGE_M, mask=mask)(points, 1.0), [True, False, True, True])
    with pytest.raises(ValueError, match=r"mask must be \(100, 100\)"):
        depth_edge_filter(depth, EDGE_M, mask=np.ones((10, 10), bool))


def test_recognizer_with_occlusion_edges_reads_depth_and_mask(depth_model):
    from pydrake.systems.sensors import ImageGrey8U

    from tests.test_bag_of_features import train_synthetic_model

    model = train_synthetic_model()
    free = Recognizer(model, time_constant=0.0, occlusion_edge_m=EDGE_M)  # no size given: the images must agree
    free_context = free.CreateDefaultContext()
    free.GetInputPort("color_image").FixValue(free_context, ImageRgba8U(160, 120))
    free.GetInputPort("depth_image").FixValue(free_context, ImageDepth32F(80, 60))
    free.GetInputPort("object_mask").FixValue(free_context, ImageGrey8U(160, 120))
    with pytest.raises(ValueError, match="depth_image is 80x60, color_image 160x120"):
        free.EvalUniquePeriodicDiscreteUpdate(free_context)
    dut = Recognizer(model, width=160, height=120, time_constant=0.0, occlusion_edge_m=EDGE_M)
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == [
        "color_image", "depth_image", "object_mask"]
    rgb = make_views(1, seed=9)[0][0]
    rgba = np.concatenate([rgb, np.full((120, 160, 1), 255, np.uint8)], axis=2)
    depth = step_depth(120, 160)
    context = dut.CreateDefaultContext()
    image, depth_image, mask_image = ImageRgba8U(160, 120), ImageDepth32F(160, 120), ImageGrey8U(160, 120)
    image.mutable_data[:] = rgba
    depth_image.mutable_data[:, :, 0] = depth
    dut.GetInputPort("color_image").FixValue(context, image)
    dut.GetInputPort("depth_image").FixValue(context, depth_image)
    nums = []
    for masked in (True, False):  # the step inside the mask drops keypoints; outside it, none
        mask_image.mutable_data[:] = 255 if masked else 0
        dut.GetInputPort("object_mask").FixValue(context, mask_image)
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector())
        d = model.describe(rgba, keypoint_filter=depth_edge_filter(depth, EDGE_M, mask=np.full(depth.shape, masked)))
        want = model.result_from_histogram(model.histogram(d), d.shape[0])
        np.testing.assert_allclose(dut.GetOutputPort("scores").Eval(context), want.scores)
        nums.append(dut.GetOutputPort("num_features").Eval(context)[0])
    assert nums[0] < nums[1] == model.predict(rgba).num_features


def test_occlusion_edges_are_the_bag_of_features_recognizer_s_only():
    from av_drake.perception.recognizer import RecognizerParams
    from av_drake.recognition.loop import RecognitionParams

    for bad in (-0.01, float("nan"), True):
        with pytest.raises(ValueError, match="occlusion_edge_m"):
            RecognizerParams(occlusion_edge_m=bad)
        with pytest.raises(ValueError, match="occlusion_edge_m"):
            RecognitionParams(occlusion_edge_m=bad)
    with pytest.raises(ValueError, match="bof recognizer only"):
        RecognitionParams(recognizer="gabor", occlusion_edge_m=EDGE_M)
