"""Gabor-jet SVM classifier on rendered snapshots, its model files and its LeafSystem."""

import json

import numpy as np
import pytest
import yaml
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, ImageGrey8U, ImageRgba8U

from av_drake.paths import builtin_object_set
from av_drake.perception.bag_of_features import ModelFormatError
from av_drake.perception.gabor_jets import GaborJets
from av_drake.perception.gabor_recognizer import (
    DepthObjectRegion, GaborJetClassifier, GaborJetRecognizer, SvmParams, ellipse_from_mask,
    object_region_from_depth)
from av_drake.perception.recognizer import Recognizer
from av_drake.station.objects import load_object_set
from av_drake.station.views import ViewRenderer
from tests._tools import port_mismatches

W, H, RADIUS = 160, 120, 0.3


def _views(renderer, azimuths_deg, elevations_deg):
    """(image, mask) of each view; the label image stands in for the segmenter's mask."""
    out = []
    for el in elevations_deg:
        for az in azimuths_deg:
            X = renderer.view_pose(np.deg2rad(az), np.deg2rad(el), RADIUS)
            out.append((renderer.render(X), renderer.render_label(X) == renderer.object_label))
    return out


def _distinctive_azimuths_deg(spec):
    """Azimuths of the side faces no other object shares, from the faces.yaml beside the mesh.

    The built-in set shares side panels between objects on purpose, and a view of a shared
    panel alone cannot be classified; the test looks at the distinctive faces.
    """
    manifest = yaml.safe_load((spec.mesh.parent / "faces.yaml").read_text())
    out = []
    for face in manifest["faces"]:
        region = manifest["regions"][face["region"]]
        if region["shared"] or region["plain"]:
            continue
        if "normal" in face and face["normal"][2] == 0:
            out.append(np.rad2deg(np.arctan2(face["normal"][1], face["normal"][0])))
        elif "azimuth_turns" in face:
            out.append(360.0 * float(np.mean(face["azimuth_turns"])))
    return out


@pytest.fixture(scope="module")
def snapshots():
    """Train and held-out test snapshots of the set's first three objects."""
    specs = list(load_object_set(builtin_object_set()))[:3]
    train, test = [], []
    for label, spec in enumerate(specs):
        r = ViewRenderer(object_set=builtin_object_set(), object_name=spec.name, width=W, height=H)
        faces = _distinctive_azimuths_deg(spec)
        assert faces, f"{spec.name} has no distinctive side face"
        train += [(im, m, label) for im, m in
                  _views(r, [a + d for a in faces for d in (-40, -20, 0, 20, 40)], (15, 45))]
        test += [(im, m, label) for im, m in _views(r, [a + d for a in faces for d in (-30, -10, 10, 30)], (30,))]
    return [s.name for s in specs], train, test


@pytest.fixture(scope="module")
def model(snapshots):
    names, train, _ = snapshots
    jets = GaborJets()
    x = np.stack([jets.snapshot_features(im, *ellipse_from_mask(m)) for im, m, _ in train])
    y = np.array([lab for _, _, lab in train])
    return GaborJetClassifier.fit(x, y, names, svm=SvmParams(seed=0), metadata={"test": True})


def test_classifier_beats_chance_on_held_out_views(snapshots, model):
    _, _, test = snapshots
    predicted = [model.predict(im, *ellipse_from_mask(m)).best_class for im, m, _ in test]
    truth = [lab for _, _, lab in test]
    rate = float(np.mean(np.equal(predicted, truth)))
    print(f"Gabor-jet SVM: {rate:.1%} of {len(test)} held-out views right (chance 33%)")
    assert rate >= 0.75, rate
    r = model.predict(*test[0][:1], *ellipse_from_mask(test[0][1]))
    assert abs(r.probabilities.sum() - 1.0) < 1e-9 and r.num_features == 400
    assert r.f_g == r.scores[r.best_class]


def test_model_files_round_trip_and_reject_corruption(model, snapshots, tmp_path):
    _, _, test = snapshots
    im, m, _ = test[0]
    folder = model.save(tmp_path / "model")
    loaded = GaborJetClassifier.load(folder)
    a, b = model.predict(im, *ellipse_from_mask(m)), loaded.predict(im, *ellipse_from_mask(m))
    np.testing.assert_allclose(a.probabilities, b.probabilities, rtol=1e-6)
    assert loaded.metadata == {"test": True} and loaded.class_names == model.class_names
    arrays = folder / "arrays.npz"
    data = bytearray(arrays.read_bytes())
    data[len(data) // 2] ^= 0xFF
    arrays.write_bytes(bytes(data))
    with pytest.raises(ModelFormatError, match="SHA-256"):
        GaborJetClassifier.load(folder)
    (folder / "model.json").write_text("{not json")
    with pytest.raises(ModelFormatError, match="corrupt"):
        GaborJetClassifier.load(folder)
    (folder / "model.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(ModelFormatError, match="not a"):
        GaborJetClassifier.load(folder)
    with pytest.raises(ModelFormatError, match="no model.json"):
        GaborJetClassifier.load(tmp_path / "nothing")


def test_fit_rejects_bad_training_sets(model):
    x = np.zeros((6, model.jets.num_features), np.float32)
    with pytest.raises(ValueError, match="labels"):
        GaborJetClassifier.fit(x, np.array([0, 1, 2, 3, 0, 1]), ["a", "b", "c"])
    with pytest.raises(ValueError, match="too few"):
        GaborJetClassifier.fit(x, np.array([0, 0, 0, 0, 1, 2]), ["a", "b", "c"])


def test_recognizer_system_has_the_recognizer_ports(model, snapshots):
    _, _, test = snapshots
    im, m, label = test[0]
    dut = GaborJetRecognizer(model, width=W, height=H, time_constant=0.0)
    with pytest.raises(ValueError, match="occlusion_edge_m is the bag-of-features Recognizer's"):
        GaborJetRecognizer(model, width=W, height=H, occlusion_edge_m=0.03)
    assert port_mismatches(dut) == []  # the ports as its block lists them, in order: those of the Recognizer
    ref = Recognizer.__doc__.split("output_ports:")[1].split("\n\n")[0].split()
    assert [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())] == [s for s in ref if s != "-"]
    context = dut.CreateDefaultContext()
    color, mask = ImageRgba8U(W, H), ImageGrey8U(W, H)
    color.mutable_data[:] = im
    dut.GetInputPort("color_image").FixValue(context, color)
    dut.GetInputPort("object_mask").FixValue(context, mask)  # empty: no object
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    assert dut.GetOutputPort("num_features").Eval(context)[0] == 0
    assert np.all(np.isfinite(dut.GetOutputPort("probabilities").Eval(context)))
    mask.mutable_data[..., 0] = m.astype(np.uint8) * 255
    dut.GetInputPort("object_mask").FixValue(context, mask)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    expected = model.predict(im, *ellipse_from_mask(m))
    assert dut.GetOutputPort("num_features").Eval(context)[0] == 400
    assert dut.GetOutputPort("best_class").Eval(context)[0] == expected.best_class
    np.testing.assert_allclose(dut.GetOutputPort("f_g").Eval(context)[0], expected.f_g)


def test_object_region_from_depth_matches_the_label_image():
    name = list(load_object_set(builtin_object_set()).names)[0]
    r = ViewRenderer(object_set=builtin_object_set(), object_name=name, width=W, height=H)
    X = r.view_pose(np.deg2rad(40.0), np.deg2rad(30.0), RADIUS)
    depth, label = r.render_depth(X), r.render_label(X) == r.object_label
    info = CameraInfo(width=W, height=H, fov_y=np.deg2rad(45.0))
    bottom = r.object_center[2] - 0.5 * r.object_size[2]
    mask, ellipse = object_region_from_depth(depth, info, X, r.object_center,
                                             0.5 * float(np.linalg.norm(r.object_size)) + 0.005,
                                             min_z_W=bottom + 0.002)
    iou = (mask & label).sum() / (mask | label).sum()
    assert iou > 0.9, iou
    np.testing.assert_allclose(ellipse[0], ellipse_from_mask(label)[0], atol=1.5)
    with pytest.raises(ValueError, match="depth must be"):
        object_region_from_depth(depth[:10], info, X, r.object_center, 0.1)
    # the same as a system
    dut = DepthObjectRegion(info, r.object_center, 0.5 * float(np.linalg.norm(r.object_size)) + 0.005,
                            min_z_W=bottom + 0.002)
    context = dut.CreateDefaultContext()
    d = ImageDepth32F(W, H)
    d.mutable_data[..., 0] = depth
    dut.GetInputPort("depth_image").FixValue(context, d)
    dut.GetInputPort("X_WC").FixValue(context, X)
    np.testing.assert_array_equal(dut.GetOutputPort("object_mask").Eval(context).data[..., 0] > 0, mask)


def test_em_segmenter_feeds_the_recognizer_in_a_diagram(model):
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from av_drake.perception.em_segmenter import EmSegmenter, segment
    from tests.test_em_segmenter import _frame, _scene

    bg, background, hand, rng = _scene(0.0)
    image, disp = _frame(bg, rng)
    builder = DiagramBuilder()
    em = builder.AddSystem(EmSegmenter(background, hand, period_sec=0.1))
    rec = builder.AddSystem(GaborJetRecognizer(model, period_sec=0.1, time_constant=0.0))
    builder.Connect(em.GetOutputPort("object_mask"), rec.GetInputPort("object_mask"))
    builder.ExportInput(em.GetInputPort("color_image"), "color_image")
    builder.ExportInput(rec.GetInputPort("color_image"), "recognizer_color_image")
    builder.ExportInput(em.GetInputPort("disparity"), "disparity")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    color, d = ImageRgba8U(W, H), ImageDepth32F(W, H)
    color.mutable_data[..., :3] = image
    d.mutable_data[..., 0] = disp
    for name, value in (("color_image", color), ("recognizer_color_image", color), ("disparity", d)):
        diagram.GetInputPort(name).FixValue(context, value)
    Simulator(diagram, context).AdvanceTo(0.15)  # segment, then recognise the segmented region
    rc = rec.GetMyContextFromRoot(context)
    mask = segment(image, disp, background, hand).object_mask
    assert rec.GetOutputPort("num_features").Eval(rc)[0] == 400
    np.testing.assert_allclose(rec.GetOutputPort("f_g").Eval(rc)[0],
                               model.predict(color.data, *ellipse_from_mask(mask)).f_g, rtol=1e-6)


def test_fit_is_deterministic(model):
    rng = np.random.default_rng(0)
    d = model.jets.num_features
    centers = rng.uniform(0, 1, (3, d)).astype(np.float32)
    y = np.arange(30) % 3
    x = centers[y] + rng.normal(0, 0.3, (30, d)).astype(np.float32)
    a = GaborJetClassifier.fit(x, y, ["a", "b", "c"], svm=SvmParams(seed=3))
    b = GaborJetClassifier.fit(x, y, ["a", "b", "c"], svm=SvmParams(seed=3))
    for name in ("support_vectors", "dual_coef", "intercept", "platt_a", "platt_b"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert np.mean(a.decision_function(x).argmax(axis=1) == y) == 1.0
