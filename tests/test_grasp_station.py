"""Grasp station: builds with physics, the free object rests, the arm holds, the gripper tracks."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from av_drake.paths import default_grasp_object_set
from av_drake.station import Scenario
from av_drake.station.grasp_station import GRIPPER_MAX_WIDTH, GraspStationParams, MakeGraspStation

PORTS_OUT = ("ur5.position", "ur5.state", "ur5.position_commanded", "gripper.width", "gripper.state",
             "object.pose", "camera.color_image", "camera.depth_image", "camera.label_image",
             "camera.body_pose_in_world", "query_object", "contact_results")


def _scenario(**kw):
    return Scenario(object_set=str(default_grasp_object_set()), **kw)


@pytest.fixture(scope="module")
def rested():
    """The box station simulated 2 s with the arm commanded still and the gripper open."""
    station = MakeGraspStation(_scenario(object="box"))
    context = station.CreateDefaultContext()
    station.set_joint_positions(context, station.home_q)
    station.GetInputPort("ur5.velocity_command").FixValue(context, np.zeros(6))
    station.GetInputPort("gripper.width_command").FixValue(context, [GRIPPER_MAX_WIDTH])
    X0 = RigidTransform(station.object_pose(context))
    simulator = Simulator(station, context)
    simulator.AdvanceTo(2.0)
    return station, simulator.get_context(), X0


def test_ports_and_free_object(rested):
    station, context, _ = rested
    for name in PORTS_OUT:
        assert station.HasOutputPort(name), name
    assert station.HasInputPort("ur5.velocity_command") and station.HasInputPort("gripper.width_command")
    assert station.plant.time_step() == pytest.approx(GraspStationParams().time_step) == pytest.approx(2e-3)
    assert station.object_body.is_floating_base_body()
    # 6 arm joints, 2 fingers, 7 free-body coordinates of the object.
    assert station.plant.num_positions() == 15
    assert station.control_plant.num_positions() == 6


def test_object_rests_on_platform(rested):
    station, context, X0 = rested
    X1 = station.object_pose(context)
    assert np.linalg.norm(X1.translation() - X0.translation()) < 1e-3
    assert (X0.rotation().inverse() @ X1.rotation()).ToAngleAxis().angle() < 0.01
    # It stands on the turntable top, not sunk into it.
    assert abs(X1.translation()[2] - station.X_W_platform_top.translation()[2]) < 1e-3


def test_arm_holds_position_and_camera_pose_matches(rested):
    station, context, _ = rested
    q = np.asarray(station.GetOutputPort("ur5.position").Eval(context))
    assert np.max(np.abs(q - station.home_q)) < 1e-3
    X_sensor = station.GetOutputPort("camera.body_pose_in_world").Eval(context)
    X_model = station.camera_pose(q)
    assert np.linalg.norm(X_sensor.translation() - X_model.translation()) < 1e-6
    # The grasp centre lies 6 cm below and 6.5 cm ahead of the lens, in the camera frame.
    np.testing.assert_allclose(station.X_CG().translation(), [0.0, 0.06, 0.065], atol=1e-9)


def test_gripper_tracks_width_command():
    station = MakeGraspStation(_scenario(object="box"))
    context = station.CreateDefaultContext()
    station.set_joint_positions(context, station.home_q)
    station.GetInputPort("ur5.velocity_command").FixValue(context, np.zeros(6))
    station.GetInputPort("gripper.width_command").FixValue(context, [0.05])
    simulator = Simulator(station, context)
    simulator.AdvanceTo(0.8)
    width = station.GetOutputPort("gripper.width").Eval(simulator.get_context())[0]
    assert abs(width - 0.05) < 2e-3


def test_bad_station_input():
    with pytest.raises(ValueError, match="robot='ur5'"):
        MakeGraspStation(_scenario(robot="iiwa"))
    with pytest.raises(ValueError, match="time_step"):
        GraspStationParams(time_step=0.0)
    with pytest.raises(ValueError, match="contact_approximation"):
        GraspStationParams(contact_approximation="tamsi")
    with pytest.raises(ValueError, match="6 finite joint positions"):
        station = MakeGraspStation(_scenario(object="box"))
        station.set_joint_positions(station.CreateDefaultContext(), [0.0, 1.0])


def test_sliced_collision_keeps_concavities(tmp_path, monkeypatch):
    from av_drake.station import load_object_set
    from av_drake.station.grasp_station import _obj_mesh, physics_object_sdf, sliced_collision_meshes

    monkeypatch.setenv("AV_DRAKE_CACHE", str(tmp_path))
    glass = load_object_set(default_grasp_object_set()).get("wine_glass")
    pieces = sliced_collision_meshes(glass, 0.01)
    assert len(pieces) == 20 and all(p.is_file() and str(p).startswith(str(tmp_path)) for p in pieces)
    widths = [np.ptp(_obj_mesh(p)[0][:, 0]) for p in pieces]
    # The stem's slabs are a fraction of the bowl's width: the concavity survives.
    assert min(widths) < 0.3 * max(widths)
    # Cached: the second call reads the same files.
    assert sliced_collision_meshes(glass, 0.01) == pieces
    sdf = physics_object_sdf(glass, 0.01)
    assert sdf.count("<collision ") == 20 and "mu_static" in sdf
    assert physics_object_sdf(glass, 0.0).count("<collision ") == 1
    stiff = physics_object_sdf(glass, 0.01, 2e5, 5.0)
    assert stiff.count("<drake:point_contact_stiffness>200000</drake:point_contact_stiffness>") == 20
    assert stiff.count("<drake:hunt_crossley_dissipation>5</drake:hunt_crossley_dissipation>") == 20
    assert "point_contact_stiffness" not in sdf
