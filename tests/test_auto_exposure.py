"""The camera's auto exposure: metering, the bank step, the LeafSystem, the station's camera."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource
from pydrake.systems.sensors import ImageRgba8U

from av_drake.station import MakeStation, Scenario
from av_drake.station.exposure import (
    EXPOSURE_STOPS, MIDDLE_GREY, AutoExposure, exposure_step, metered_luma, renderer_name,
    stops_from_middle_grey)
from av_drake.station.scenario import CameraParams, validate_scenario


def _exposed(radiance, stop):
    """An 8-bit RGBA image of a linear scene ``radiance`` (H, W) at exposure 2 ** stop, clipped."""
    grey = np.clip(np.round(radiance * 2.0 ** stop), 0, 255).astype(np.uint8)
    return np.dstack([grey, grey, grey, np.full_like(grey, 255)])


def test_metering_reads_the_centre_and_names_a_bad_image():
    image = np.zeros((40, 40, 4), np.uint8)
    image[10:30, 10:30, :3] = 200  # the central half of width and height
    assert metered_luma(image) == pytest.approx(200.0)
    assert stops_from_middle_grey(MIDDLE_GREY) == pytest.approx(0.0)
    assert stops_from_middle_grey(MIDDLE_GREY / 4) == pytest.approx(2.0)
    assert np.isfinite(stops_from_middle_grey(0.0))  # a black image: a finite step up, no inf
    with pytest.raises(ValueError, match="metering needs an"):
        metered_luma(np.zeros((40, 40), np.uint8))


@pytest.mark.parametrize("radiance, expected_stop", [(30.0, 2), (60.0, 1), (118.0, 0), (250.0, -1), (520.0, -2)])
def test_the_bank_step_settles_at_the_exposure_nearest_middle_grey(radiance, expected_stop):
    scene = np.full((24, 32), radiance)
    rendered = []

    def image_at(i):
        rendered.append(i)
        return _exposed(scene, EXPOSURE_STOPS[i])

    index = EXPOSURE_STOPS.index(0)
    for _ in range(len(EXPOSURE_STOPS)):
        index = exposure_step(index, image_at, len(EXPOSURE_STOPS))
    assert EXPOSURE_STOPS[index] == expected_stop
    if expected_stop == 0:
        assert set(rendered) == {EXPOSURE_STOPS.index(0)}  # well exposed: no neighbour rendered


def test_a_clipped_scene_steps_down_although_its_mean_reads_near_middle_grey():
    # Half the centre burnt out (clipped at 255), half dark: the mean reads 0.42 stops bright (a
    # linear camera would round that to no change), yet one stop less exposure brings the image to
    # middle grey: the clipped half was brighter than it read, as under an extreme light.
    scene = np.zeros((40, 40))
    scene[:, :20], scene[:, 20:] = 400.0, 60.0
    index = exposure_step(EXPOSURE_STOPS.index(0), lambda i: _exposed(scene, EXPOSURE_STOPS[i]), len(EXPOSURE_STOPS))
    assert EXPOSURE_STOPS[index] == -1


def _bank_diagram(radiance):
    builder = DiagramBuilder()
    auto = builder.AddSystem(AutoExposure(period_sec=0.1, width=32, height=24))
    for i, stop in enumerate(auto.stops):
        image = ImageRgba8U(32, 24)
        image.mutable_data[:] = _exposed(np.full((24, 32), radiance), stop)
        source = builder.AddSystem(ConstantValueSource(Value(image)))
        builder.Connect(source.get_output_port(), auto.get_input_port(i))
    builder.ExportOutput(auto.GetOutputPort("color_image"), "color_image")
    builder.ExportOutput(auto.GetOutputPort("exposure"), "exposure")
    return builder.Build(), auto


def test_the_system_passes_on_the_settled_exposures_image():
    diagram, auto = _bank_diagram(30.0)
    context = diagram.CreateDefaultContext()
    assert diagram.GetOutputPort("exposure").Eval(context)[0] == 1.0  # starts at the scene's own light
    assert auto.settle(auto.GetMyMutableContextFromRoot(context)) == 2
    assert diagram.GetOutputPort("exposure").Eval(context)[0] == 4.0
    image = np.asarray(diagram.GetOutputPort("color_image").Eval(context).data)
    np.testing.assert_array_equal(image, _exposed(np.full((24, 32), 30.0), 2))


def test_bad_banks_and_fields_are_named():
    with pytest.raises(ValueError, match="include 0"):
        AutoExposure(period_sec=0.1, stops=(-1, 1))
    with pytest.raises(ValueError, match="increasing"):
        AutoExposure(period_sec=0.1, stops=(1, 0))
    with pytest.raises(ValueError, match="period_sec"):
        AutoExposure(period_sec=0.0)
    with pytest.raises(ValueError, match="camera.auto_exposure must be true, false or null"):
        validate_scenario(Scenario(camera=CameraParams(auto_exposure="yes")))
    with pytest.raises(ValueError, match="only an eye-in-hand camera"):
        MakeStation(Scenario(robot="iiwa", camera=CameraParams(auto_exposure=True)))
    from av_drake.station.grasp_station import MakeGraspStation

    with pytest.raises(ValueError, match="no auto exposure"):
        MakeGraspStation(Scenario(camera=CameraParams(auto_exposure=True)))
    assert renderer_name(0) == "vtk" and renderer_name(-2) == "vtk_ev-2"
    # The default (None): the UR5's eye-in-hand camera has it, the iiwa's fixed pair and the
    # grasping cell's camera do not.
    assert MakeStation(Scenario()).auto_exposure is not None
    assert MakeStation(Scenario(camera=CameraParams(auto_exposure=False))).auto_exposure is None
    assert MakeStation(Scenario(robot="iiwa")).auto_exposure is None
    assert not MakeGraspStation(Scenario()).HasOutputPort("camera.exposure")


def _station_image(lighting, auto_exposure):
    station = MakeStation(Scenario(lighting=lighting, camera=CameraParams(auto_exposure=auto_exposure)))
    context = station.CreateDefaultContext()
    stop = 0
    if station.auto_exposure is not None:
        stop = station.auto_exposure.settle(station.auto_exposure.GetMyMutableContextFromRoot(context))
        assert station.GetOutputPort("camera.exposure").Eval(context)[0] == 2.0 ** stop
    return stop, np.array(station.GetOutputPort("camera.color_image").Eval(context).data)


def test_the_station_camera_keeps_nominal_light_and_corrects_dim_and_side_light():
    stop, image = _station_image("nominal", True)
    _, fixed = _station_image("nominal", False)
    assert stop == 0
    np.testing.assert_array_equal(image, fixed)  # nominal light: the fixed-exposure camera's image
    dim_stop, dim = _station_image("dim", True)
    _, dim_fixed = _station_image("dim", False)
    assert dim_stop > 0
    assert abs(stops_from_middle_grey(metered_luma(dim))) < abs(stops_from_middle_grey(metered_luma(dim_fixed)))
    side_stop, side = _station_image("side", True)
    _, side_fixed = _station_image("side", False)
    assert side_stop < 0
    clipped = lambda im: float((im[..., :3].max(axis=2) >= 255).mean())  # noqa: E731
    assert clipped(side) < clipped(side_fixed)


def test_the_view_renderer_settles_as_the_station_camera_does():
    from av_drake.station.views import ViewRenderer

    station = MakeStation(Scenario(lighting="side"))
    context = station.CreateDefaultContext()
    stop = station.auto_exposure.settle(station.auto_exposure.GetMyMutableContextFromRoot(context))
    X_WC = station.GetOutputPort("camera.body_pose_in_world").Eval(context)
    renderer = ViewRenderer(object_name=station.object_spec.name, lighting="side", auto_exposure=True)
    image = renderer.render(X_WC)
    assert renderer.last_exposure == 2.0 ** stop < 1.0
    fixed = ViewRenderer(object_name=station.object_spec.name, lighting="side").render(X_WC)
    assert metered_luma(image) < metered_luma(fixed)  # the burnt-out faces brought down


def test_the_station_reuses_its_own_camera_for_stop_0():
    """One extra colour camera per exposure stop other than 0; stop 0 is the station's camera,
    so the auto exposure's stop-0 input is that camera's colour image."""
    from pydrake.systems.sensors import RgbdSensor

    station = MakeStation(Scenario())
    sensors = [s.get_name() for s in station.GetSystems() if isinstance(s, RgbdSensor)]
    assert sorted(sensors) == sorted(["camera"] + [f"camera_ev{k:+d}" for k in EXPOSURE_STOPS if k != 0])
    auto = station.auto_exposure
    context = station.CreateDefaultContext()
    camera = next(s for s in station.GetSystems() if s.get_name() == "camera")
    zero = auto.get_input_port(list(auto.stops).index(0)).Eval(auto.GetMyContextFromRoot(context))
    own = camera.color_image_output_port().Eval(camera.GetMyContextFromRoot(context))
    np.testing.assert_array_equal(zero.data, own.data)
