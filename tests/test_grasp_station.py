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


def _robot_clearance(station, context, q) -> float:
    """Smallest signed distance (m) of the arm and gripper to the world's fixed geometry
    (table, riser, turntable), the object excluded; 0.05 if nothing is nearer."""
    plant = station.plant
    plant_ctx = station.GetMutableSubsystemContext(plant, context)
    plant.SetPositions(plant_ctx, station.ur5_instance, q)
    query = plant.get_geometry_query_input_port().Eval(plant_ctx)
    robot = {g for inst in (station.ur5_instance, station.gripper_instance) for b in plant.GetBodyIndices(inst)
             for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))}
    obj = set(plant.GetCollisionGeometriesForBody(station.object_body))
    d = [p.distance for p in query.ComputeSignedDistancePairwiseClosestPoints(0.05)
         if (p.id_A in robot) != (p.id_B in robot) and not ({p.id_A, p.id_B} & obj)]
    return min(d, default=0.05)


@pytest.mark.parametrize("elevation", [15.0, 80.0])
def test_grasp_cell_reaches_a_side_view_and_its_grasp_approach(elevation):
    """The ceiling grasp cell (issue #14): from a low side view of a tall object (15 deg, below
    the former upright cell's 30 deg) and from a top view, the camera reaches the view and the
    gripper the object's centre along the view's optical axis (standoff, halfway, at the
    centre) on the same IK branch, clear of the table and the turntable."""
    from av_drake.motion.camera_diff_ik import solve_camera_ik
    from av_drake.spatial import viewsphere_pose
    from av_drake.station.cells import GRASP_CELL, ROBOT_SPECS

    station = MakeGraspStation(_scenario(object="water_bottle"))
    assert station.object_size[2] > 0.2  # a tall object
    assert GRASP_CELL.robot.X_WB().rotation().col(2)[2] < -0.99  # hangs flange down
    assert ROBOT_SPECS["ur5"].base_xyz == (0.0, 0.0, 0.95)  # the recognition cell is not this one
    context = station.CreateDefaultContext()
    c = station.object_center
    X_WC = viewsphere_pose(c, 0.35, np.pi, np.deg2rad(elevation))
    q = solve_camera_ik(station.control_plant, station.control_camera_frame, X_WC, station.home_q)
    assert _robot_clearance(station, context, q) > 0.005
    X_CG = station.X_CG()
    for back in (0.10, 0.05, 0.0):
        X_WG = RigidTransform(X_WC.rotation(), c - back * X_WC.rotation().col(2))
        q_next = solve_camera_ik(station.control_plant, station.control_camera_frame, X_WG @ X_CG.inverse(), q)
        assert np.max(np.abs(q_next - q)) < 1.0  # no branch jump
        assert _robot_clearance(station, context, q_next) > 0.0
        q = q_next
    ctx = station.control_plant.CreateDefaultContext()
    station.control_plant.SetPositions(ctx, q)
    np.testing.assert_allclose(station.control_grasp_frame.CalcPoseInWorld(ctx).translation(), c, atol=1e-3)


def test_a_flat_object_rests_without_creeping(tmp_path, monkeypatch):
    """The racket lies flat: its bottom slab split into columns (support_tile) rests on several
    contact points; as one piece (support_tile=0) it crept over the turntable (~3 mm/s)."""
    from av_drake.station import load_object_set
    from av_drake.station.grasp_station import sliced_collision_meshes

    monkeypatch.setenv("AV_DRAKE_CACHE", str(tmp_path))
    racket = load_object_set(default_grasp_object_set()).get("table_tennis_racket")
    assert len(sliced_collision_meshes(racket, 0.01, 0.03)) > len(sliced_collision_meshes(racket, 0.01)) + 5
    drift = {}
    for tile in (0.03, 0.0):
        station = MakeGraspStation(_scenario(object="table_tennis_racket"),
                                   params=GraspStationParams(support_tile=tile))
        context = station.CreateDefaultContext()
        station.set_joint_positions(context, station.home_q)
        station.GetInputPort("ur5.velocity_command").FixValue(context, np.zeros(6))
        station.GetInputPort("gripper.width_command").FixValue(context, [GRIPPER_MAX_WIDTH])
        p0 = station.object_pose(context).translation().copy()
        Simulator(station, context).AdvanceTo(1.0)
        drift[tile] = np.linalg.norm(station.object_pose(context).translation() - p0)
    assert drift[0.03] < 2e-4 and drift[0.0] > 1e-3, drift
