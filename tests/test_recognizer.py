"""Tests of the Recognizer LeafSystem with a model trained on synthetic images."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageRgba8U

from av_drake.perception.recognizer import (
    Recognizer, RecognizerParams, filter_probabilities, most_probable_class)
from tests.test_bag_of_features import CLASS_NAMES, make_views, train_synthetic_model

W, H = 160, 120


@pytest.fixture(scope="module")
def model():
    return train_synthetic_model()


@pytest.fixture(scope="module")
def views():
    """One distinctive view per class, as RGBA images."""
    images, labels, faces = make_views(4, seed=21)
    out = {}
    for im, y, f in zip(images, labels, faces):
        if f != "shared" and y not in out:
            out[y] = np.concatenate([im, np.full((H, W, 1), 255, np.uint8)], axis=2)
    return out


def to_image(rgba: np.ndarray) -> ImageRgba8U:
    image = ImageRgba8U(rgba.shape[1], rgba.shape[0])
    image.mutable_data[:] = rgba
    return image


def outputs(dut, context):
    return {
        name: dut.GetOutputPort(name).Eval(context)
        for name in ("probabilities", "best_class", "f_g", "num_features", "raw_probabilities", "scores")
    }


def step(dut, context):
    """Run the periodic update once and store its result in the context."""
    values = dut.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(values.get_vector().CopyToVector())


def test_ports_and_class_names(model):
    dut = Recognizer(model, width=W, height=H)
    assert dut.class_names == CLASS_NAMES
    assert dut.num_input_ports() == 1 and dut.get_input_port(0).get_name() == "color_image"
    sizes = {dut.get_output_port(i).get_name(): dut.get_output_port(i).size() for i in range(dut.num_output_ports())}
    assert sizes == {"probabilities": 3, "raw_probabilities": 3, "scores": 3, "best_class": 1, "f_g": 1, "num_features": 1}
    for i in range(dut.num_output_ports()):
        assert not dut.HasDirectFeedthrough(0, i)


def test_outputs_before_first_update_are_defined(model):
    dut = Recognizer(model)
    out = outputs(dut, dut.CreateDefaultContext())
    assert out["probabilities"].sum() == pytest.approx(1.0)
    assert out["num_features"][0] == 0 and np.all(np.isfinite(out["scores"]))
    # f_g is NaN, "no measurement": an NN-ESC updated at t = 0 reads it and skips it,
    # instead of starting its search from an empty view's score.
    assert np.isnan(out["f_g"][0])


def test_an_nn_esc_at_the_same_instants_starts_from_the_first_image(model, views):
    """The Recognizer and the NN-ESC update together: at t = 0 the NN-ESC reads the state
    before the first image, skips its NaN and initialises on the first image's f_g."""
    from pydrake.systems.framework import DiagramBuilder

    from av_drake.control.nn_esc import NnEsc, NnEscCore, NnEscParams

    builder = DiagramBuilder()
    rec = builder.AddSystem(Recognizer(model, width=W, height=H, period_sec=0.1))
    nn = builder.AddSystem(NnEsc(NnEscParams.recognition(), period_sec=0.1))
    builder.Connect(rec.GetOutputPort("f_g"), nn.GetInputPort("objective"))
    builder.ExportInput(rec.GetInputPort("color_image"), "color_image")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.GetInputPort("color_image").FixValue(context, to_image(views[1]))
    simulator.AdvanceTo(0.15)  # updates at t = 0 and 0.1
    nn_context = nn.GetMyContextFromRoot(context)
    first_f_g = rec.GetOutputPort("f_g").Eval(rec.GetMyContextFromRoot(context))[0]
    core = NnEscCore(NnEscParams.recognition(), period_sec=0.1)
    core.unpack(nn_context.get_discrete_state_vector().CopyToVector())
    assert core.invalid_samples == 1  # t = 0: NaN, skipped
    assert core.initialized and core.f_p == pytest.approx(first_f_g)  # from the first image, not a made-up one


def test_first_update_matches_core_and_initialises_filter(model, views):
    dut = Recognizer(model, width=W, height=H, time_constant=2.0)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("color_image").FixValue(context, to_image(views[1]))
    step(dut, context)
    expected = model.predict(views[1])
    out = outputs(dut, context)
    np.testing.assert_allclose(out["probabilities"], expected.probabilities, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["raw_probabilities"], expected.probabilities, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["scores"], expected.scores, rtol=0, atol=1e-15)
    assert out["best_class"][0] == expected.best_class == 1
    assert out["f_g"][0] == pytest.approx(expected.f_g)
    assert out["num_features"][0] == expected.num_features > 0


def test_filter_follows_first_order_law_after_a_class_change(model, views):
    params = RecognizerParams(period_sec=0.1, time_constant=0.4)
    dut = Recognizer(model, params)
    context = dut.CreateDefaultContext()
    port = dut.GetInputPort("color_image")
    port.FixValue(context, to_image(views[0]))
    step(dut, context)
    p0 = model.predict(views[0]).probabilities
    port.FixValue(context, to_image(views[2]))
    step(dut, context)
    r2 = model.predict(views[2])
    alpha = 1.0 - np.exp(-0.1 / 0.4)
    out = outputs(dut, context)
    np.testing.assert_allclose(out["probabilities"], p0 + alpha * (r2.probabilities - p0), atol=1e-12)
    assert out["probabilities"].sum() == pytest.approx(1.0)
    # f_g is the current image's distance for the class the filter currently favours.
    best = int(np.argmax(out["probabilities"]))
    assert out["best_class"][0] == best
    assert out["f_g"][0] == pytest.approx(r2.scores[best])


def test_zero_time_constant_passes_raw_probabilities(model, views):
    dut = Recognizer(model, time_constant=0.0)
    context = dut.CreateDefaultContext()
    port = dut.GetInputPort("color_image")
    port.FixValue(context, to_image(views[0]))
    step(dut, context)
    port.FixValue(context, to_image(views[2]))
    step(dut, context)
    np.testing.assert_allclose(
        outputs(dut, context)["probabilities"], model.predict(views[2]).probabilities, atol=1e-15
    )


def test_simulated_constant_view_settles_on_its_class(model, views):
    dut = Recognizer(model, period_sec=0.1, time_constant=0.2)
    context = dut.CreateDefaultContext()
    port = dut.GetInputPort("color_image")
    port.FixValue(context, to_image(views[0]))
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(0.25)
    port.FixValue(context, to_image(views[2]))
    simulator.AdvanceTo(2.05)
    out = outputs(dut, context)
    assert out["best_class"][0] == 2
    np.testing.assert_allclose(out["probabilities"], out["raw_probabilities"], atol=1e-3)


def test_blank_image_gives_defined_outputs(model):
    dut = Recognizer(model, width=W, height=H)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("color_image").FixValue(context, ImageRgba8U(W, H))  # all zeros
    step(dut, context)
    out = outputs(dut, context)
    assert out["num_features"][0] == 0
    for v in out.values():
        assert np.all(np.isfinite(v))
    assert out["probabilities"].sum() == pytest.approx(1.0)


def test_image_of_wrong_size_is_rejected(model, views):
    dut = Recognizer(model, width=320, height=240)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("color_image").FixValue(context, to_image(views[0]))
    with pytest.raises(ValueError, match="160x120"):
        step(dut, context)


def test_filter_probabilities_first_step_is_raw():
    raw = np.array([0.2, 0.8])
    np.testing.assert_array_equal(filter_probabilities(np.array([0.5, 0.5]), raw, 0.1, False), raw)
    np.testing.assert_allclose(filter_probabilities(np.array([0.5, 0.5]), raw, 0.1, True), [0.47, 0.53])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"period_sec": 0.0}, "period_sec"),
        ({"time_constant": -1.0}, "time_constant"),
        ({"width": 320}, "width and height"),
        ({"width": 0, "height": 10}, "positive"),
        ({"class_margin": -0.1}, "class_margin"),
        ({"class_margin": 1.0}, "class_margin"),
    ],
)
def test_bad_params_raise(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RecognizerParams(**kwargs)


def test_model_must_be_a_bag_of_features():
    with pytest.raises(ValueError, match="model must be a BagOfFeatures"):
        Recognizer("model.npz")


def test_most_probable_class_keeps_the_class_until_a_rival_leads_by_the_margin():
    p = np.array([0.40, 0.45, 0.15])
    assert most_probable_class(p, None, 0.1) == 1  # no previous class: the arg-max
    assert most_probable_class(p, 0, 0.0) == 1  # no margin: the arg-max
    assert most_probable_class(p, 0, 0.1) == 0  # 0.45 does not lead 0.40 by 0.1
    assert most_probable_class(np.array([0.30, 0.45, 0.25]), 0, 0.1) == 1
    assert most_probable_class(np.array([0.02, 0.96, 0.02]), 0, 0.5) == 1  # the stop level wins


def test_class_margin_holds_the_best_class_in_the_system(model, views):
    """A view of class 2 after class 1: with a wide margin the filtered probabilities cross
    before the best class follows, with none it follows at the crossing."""
    switch_step = {}
    for margin in (0.0, 0.3):
        dut = Recognizer(model, width=W, height=H, time_constant=1.0, class_margin=margin)
        context = dut.CreateDefaultContext()
        port = dut.GetInputPort("color_image")
        port.FixValue(context, to_image(views[1]))
        step(dut, context)
        assert outputs(dut, context)["best_class"][0] == 1
        port.FixValue(context, to_image(views[2]))
        for k in range(1, 40):
            step(dut, context)
            out = outputs(dut, context)
            if out["best_class"][0] == 2:
                switch_step[margin] = k
                p = out["probabilities"]
                assert p[2] > p[1] + margin
                break
    assert switch_step[0.0] < switch_step[0.3]


def test_recognition_runs_with_one_blas_thread_in_any_process(model, views, monkeypatch):
    """A multi-threaded BLAS sums in another order (a score differs by ~1e-9, which a closed
    loop can amplify): the recognizer limits BLAS to one thread, as the batch's workers are,
    so a run in the caller's process and the same run in a worker agree."""
    from threadpoolctl import threadpool_info, threadpool_limits

    seen = []
    histogram = type(model).histogram

    def spy(self, d):
        seen.append(max([lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"] or [1]))
        return histogram(self, d)

    monkeypatch.setattr(type(model), "histogram", spy)
    with threadpool_limits(limits=2, user_api="blas"):  # the caller's process, two cores
        model.predict(views[0][:, :, :3])
        dut = Recognizer(model, width=W, height=H)
        context = dut.CreateDefaultContext()
        dut.GetInputPort("color_image").FixValue(context, to_image(views[0]))
        step(dut, context)
    assert seen == [1, 1]
