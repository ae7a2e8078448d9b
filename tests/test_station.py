"""Station: scenario loading and validation, the camera image, and what changes it."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from av_drake.motion.camera_diff_ik import solve_camera_ik
from av_drake.paths import models_dir
from av_drake.recognition.loop import RecognitionParams
from av_drake.spatial import look_at, viewsphere_pose
from av_drake.station import MakeStation, OccluderParams, Scenario, load_scenario
from av_drake.station.scenario import CameraParams
from av_drake.station.station import (
    GRASP_PLATFORM_XY,
    GRASP_ROBOT_SPECS,
    PLATFORM_RISER_HEIGHT,
    PLATFORM_TOP_Z,
    PLATFORM_XY,
    ROBOT_SPECS,
    UR5_CEILING_XYZ,
    JointVelocityIntegrator,
    make_render_camera,
    model_render_labels,
)

DISTINCT = str(models_dir() / "distinct_objects" / "objects.yaml")


def _images(scenario, q=None):
    station = MakeStation(scenario)
    context = station.CreateDefaultContext()
    if q is not None:
        station.set_joint_positions(context, q)
    color = np.array(station.GetOutputPort("camera.color_image").Eval(context).data)
    label = np.array(station.GetOutputPort("camera.label_image").Eval(context).data)[:, :, 0]
    return station, color[:, :, :3].astype(float), label == station.object_label


@pytest.fixture(scope="module")
def nominal():
    return _images(Scenario())


def test_camera_sees_object_at_home(nominal):
    station, color, label = nominal
    coverage = np.mean(label)
    # The object fills a good part of the view but is not cut by the whole frame.
    assert 0.02 < coverage < 0.7, coverage
    rows, cols = np.nonzero(label)
    h, w = label.shape
    assert abs(cols.mean() - w / 2) < w / 4 and abs(rows.mean() - h / 2) < h / 4


def test_texture_renders_on_object(nominal):
    _, color, label = nominal
    pixels = color[label]
    # A textured object has strongly varying colour; a flat-shaded one would not.
    assert pixels.std(axis=0).mean() > 15.0


@pytest.mark.parametrize(
    "change",
    [
        dict(platform_angle_deg=90.0),  # the turntable shows another face
        dict(occluder=OccluderParams(enabled=True)),  # the occluder hides part of the object
        dict(lighting="dim"),
        dict(lighting="side"),
    ],
)
def test_scenario_changes_image(nominal, change):
    _, color0, label0 = nominal
    _, color1, label1 = _images(dc.replace(Scenario(), **change))
    assert np.abs(color1 - color0).mean() > 3.0


def test_occluder_reduces_visible_object(nominal):
    _, _, label0 = nominal
    _, _, label1 = _images(Scenario(occluder=OccluderParams(enabled=True)))
    assert np.sum(label1) < 0.9 * np.sum(label0)


def test_dim_is_darker_than_nominal(nominal):
    _, color0, _ = nominal
    # The light itself, so the fixed-exposure camera (auto exposure would brighten it, see
    # tests/test_auto_exposure.py).
    _, color1, _ = _images(Scenario(lighting="dim", camera=CameraParams(auto_exposure=False)))
    assert color1.mean() < 0.6 * color0.mean()


def test_velocity_command_moves_camera_within_limits():
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeStation(Scenario()))
    v = np.zeros(6)
    v[0] = 10.0  # far above the 3.15 rad/s limit: must be clamped
    src = builder.AddSystem(ConstantVectorSource(v))
    builder.Connect(src.get_output_port(), station.GetInputPort("ur5.velocity_command"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = station.GetMyContextFromRoot(sim.get_mutable_context())
    # Eval returns a reference into the cache: copy before simulating on.
    X0 = RigidTransform(station.GetOutputPort("camera.body_pose_in_world").Eval(ctx))
    sim.AdvanceTo(0.2)
    q = station.GetOutputPort("ur5.position").Eval(ctx)
    state = station.GetOutputPort("ur5.state").Eval(ctx)
    X1 = station.GetOutputPort("camera.body_pose_in_world").Eval(ctx)
    assert q[0] - station.home_q[0] == pytest.approx(3.15 * 0.2, abs=0.011)
    assert state[6] == pytest.approx(3.15)
    assert np.linalg.norm(X1.translation() - X0.translation()) > 0.05
    # The sensor pose equals the camera frame's forward kinematics.
    np.testing.assert_allclose(station.camera_pose(q).GetAsMatrix4(), X1.GetAsMatrix4(), atol=1e-9)


def test_integrator_clamps_position_and_ignores_nan():
    dut = JointVelocityIntegrator(q0=[0.0, 0.0], q_lower=[-1, -1], q_upper=[1, 1],
                                  v_limit=[2, 2], period_sec=0.1)
    ctx = dut.CreateDefaultContext()
    dut.get_input_port(0).FixValue(ctx, [100.0, np.nan])
    for _ in range(10):
        ctx.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().get_value())
    q = dut.GetOutputPort("position").Eval(ctx)
    np.testing.assert_allclose(q, [1.0, 0.0])


def test_iiwa_station_holds_object_in_view():
    station, color, label = _images(Scenario(robot="iiwa"))
    assert station.home_q.size == 7
    assert np.mean(label) > 0.01


# --- the recognition cell: the ceiling-mounted UR5 (results/reach/README.md) ---

def _robot_clearance(station, context, robot):
    """Smallest signed distance (m) between the arm's collision geometry and anything else."""
    inspector = station.scene_graph.model_inspector()
    robot_bodies = {station.plant.get_body(b).index() for b in station.plant.GetBodyIndices(robot)}
    query = station.GetOutputPort("query_object").Eval(context)
    best = np.inf
    for pair in query.ComputeSignedDistancePairwiseClosestPoints(max_distance=0.1):
        on_robot = [station.plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index() in robot_bodies
                    for g in (pair.id_A, pair.id_B)]
        if on_robot.count(True) == 1:
            best = min(best, pair.distance)
    return best


def test_ceiling_cell_geometry():
    station = MakeStation(Scenario())
    spec = ROBOT_SPECS["ur5"]
    ctx = station.plant.CreateDefaultContext()
    X_WB = station.plant.GetFrameByName(spec.base_link, station.robot_instance).CalcPoseInWorld(ctx)
    np.testing.assert_allclose(X_WB.translation(), UR5_CEILING_XYZ)
    np.testing.assert_allclose(X_WB.rotation().matrix() @ [0, 0, 1], [0, 0, -1], atol=1e-12)  # flange down
    top = station.X_W_platform_top.translation()
    np.testing.assert_allclose(top, [*PLATFORM_XY, PLATFORM_TOP_Z])
    assert PLATFORM_TOP_Z == pytest.approx(PLATFORM_RISER_HEIGHT + 0.03)
    # home_q puts the camera at the home view: azimuth 180, elevation 45 deg, radius 0.35.
    p = RecognitionParams()
    X_home = viewsphere_pose(station.object_center, p.radius, np.deg2rad(p.initial_azimuth_deg),
                             np.deg2rad(p.initial_elevation_deg))
    np.testing.assert_allclose(station.camera_pose(station.home_q).translation(), X_home.translation(), atol=2e-3)
    # The riser is collision geometry: a point just above the table under the turntable is inside it.
    query = station.GetOutputPort("query_object").Eval(station.CreateDefaultContext())
    inside = [d for d in query.ComputeSignedDistanceToPoint([*PLATFORM_XY, 0.5 * PLATFORM_RISER_HEIGHT])
              if d.distance < 0]
    assert inside, "no collision geometry under the turntable"


def test_grasp_cell_keeps_its_geometry():
    assert GRASP_ROBOT_SPECS["ur5"].X_WB().IsExactlyIdentity()
    np.testing.assert_allclose(GRASP_PLATFORM_XY, [0.6, 0.0])
    assert GRASP_ROBOT_SPECS["ur5"].home_q != ROBOT_SPECS["ur5"].home_q


@pytest.mark.parametrize("object_set, name", [("", "match_box"), (DISTINCT, "cydyfe_cylinder"),
                                               (DISTINCT, "zicy_box")])
def test_workspace_corners_reached_without_collision_or_mount_in_view(object_set, name):
    """The barrier's corners (RecognitionParams' limits) are reached from home_q for a low and
    a tall object of a user's set; the arm clears the scene and the ceiling frame is never seen."""
    station = MakeStation(Scenario(object_set=object_set, object=name))
    mount = station.plant.GetModelInstanceByName("ceiling_mount")
    mount_labels = model_render_labels(station.plant, station.scene_graph, mount)
    assert mount_labels
    p = RecognitionParams()
    az0, half = p.initial_azimuth_deg, p.azimuth_half_range_deg
    ctx = station.CreateDefaultContext()
    q = station.home_q
    lo, hi = p.elevation_limits_deg
    corners = [(az0, p.initial_elevation_deg), (az0, lo), (az0 - half, lo), (az0 - half, hi), (az0 + half, hi),
               (az0 + half, lo)]
    for (az_a, el_a), (az, el) in zip(corners[:-1], corners[1:]):
        # Walk the border in steps of at most 10/3 deg, warm-started (the IK branch of home_q).
        n = int(np.ceil(max(abs(az - az_a), abs(el - el_a)) / (10.0 / 3.0)))
        for t in np.linspace(0.0, 1.0, n + 1)[1:]:
            X = viewsphere_pose(station.object_center, p.radius, np.deg2rad(az_a + t * (az - az_a)),
                                np.deg2rad(el_a + t * (el - el_a)))
            q_next = solve_camera_ik(station.plant, station.camera_frame, X, q)
            assert np.abs(q_next - q).max() < 0.35, (az, el)  # no branch jump (the study's test)
            q = q_next
        station.set_joint_positions(ctx, q)
        assert _robot_clearance(station, ctx, station.robot_instance) > 0.005, (az, el)
        label = np.array(station.GetOutputPort("camera.label_image").Eval(ctx).data)[:, :, 0]
        assert not np.isin(label, mount_labels).any(), (az, el)
        assert np.mean(label == station.object_label) > 0.005, (az, el)
    # The check can fail: a camera under the frame looking up sees it.
    X_up = look_at(np.array([0.3, 0.0, 0.6]), np.array([0.0, 0.0, 1.0]))
    up = station.scene_graph.get_query_output_port().Eval(station.GetSubsystemContext(station.scene_graph, ctx))
    color_cam, _ = make_render_camera(station.scenario.camera)
    seen = np.array(up.RenderLabelImage(color_cam, station.scene_graph.world_frame_id(), X_up).data)[:, :, 0]
    assert np.isin(seen, mount_labels).any()


@pytest.mark.parametrize("name", ["match_box", "soup_can"])
def test_default_occluder_hides_part_of_the_home_view(name):
    _, _, label0 = _images(Scenario(object=name))
    _, _, label1 = _images(Scenario(object=name, occluder=OccluderParams(enabled=True)))
    assert 0.1 * np.sum(label0) < np.sum(label0) - np.sum(label1) < 0.9 * np.sum(label0)


# --- bad input: clear ValueErrors naming the field, before any simulation ---

@pytest.mark.parametrize(
    "text, needle",
    [
        ("robot: puma\n", "robot"),
        ("lighting: disco\n", "lighting"),
        ("camera: {width: 0}\n", "camera.width"),
        ("camera: {fov_y_deg: -3}\n", "camera.fov_y_deg"),
        ("occluder: {shape: sphere}\n", "occluder.shape"),
        ("time_step: 0\n", "time_step"),
        ("object: no_such_object\n", "no_such_object"),
        ("platform_angel_deg: 3\n", "platform_angel_deg"),  # misspelt key
        ("camera: [1, 2]\n", "camera"),
    ],
)
def test_malformed_scenario_names_field(text, needle):
    with pytest.raises(ValueError, match=needle):
        load_scenario(data=text)


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_scenario(tmp_path / "nope.yaml")


def test_an_empty_scenario_file_is_the_default_scene_and_exponents_are_numbers(tmp_path):
    (tmp_path / "empty.yaml").write_text("# nothing changed\n")
    assert load_scenario(tmp_path / "empty.yaml") == Scenario()
    assert load_scenario(data="camera: {fov_y_deg: 5e1}\nplatform_angle_deg: 1.2E+2\n").camera.fov_y_deg == 50.0
    with pytest.raises(ValueError, match="key 'lighting' appears twice"):
        load_scenario(data="lighting: dim\nlighting: side\n")



def test_scenario_object_set_relative_to_file(tmp_path):
    (tmp_path / "sets").mkdir()
    (tmp_path / "sets" / "cube.obj").write_text(
        "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nvn 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    (tmp_path / "sets" / "mine.yaml").write_text("objects:\n  - {name: cube, mesh: cube.obj}\n")
    (tmp_path / "s.yaml").write_text("object_set: sets/mine.yaml\nobject: cube\n")
    scenario = load_scenario(tmp_path / "s.yaml")
    assert scenario.object_set_path() == (tmp_path / "sets" / "mine.yaml").resolve()
    with pytest.raises(ValueError, match="missing.obj"):
        (tmp_path / "sets" / "bad.yaml").write_text("objects:\n  - {name: x, mesh: missing.obj}\n")
        load_scenario(data=f"object_set: {tmp_path / 'sets' / 'bad.yaml'}\n")


def test_initial_q_wrong_size():
    with pytest.raises(ValueError, match="initial_q"):
        MakeStation(Scenario(initial_q=[0.0, 1.0]))
