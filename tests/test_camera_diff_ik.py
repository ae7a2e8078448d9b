"""CameraDiffIK, solve_camera_ik and the wiring helper, on the UR5 with its webcam.

The closed loop here is our own (no station): ViewsphereIntegrator -> CameraDiffIK ->
a continuous ``Integrator`` of the joint velocities (exact for the piecewise-constant
command), the arm plant used for kinematics only.
"""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    JacobianWrtVariable,
    RevoluteJoint,
    SpatialInertia,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Integrator,
    LogVectorOutput,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from av_drake import paths
from av_drake.motion.camera_diff_ik import (
    STATUS_NO_SOLUTION,
    STATUS_SOLVED,
    STATUS_STUCK,
    CameraDiffIK,
    CameraDiffIKParams,
    camera_velocity_command,
    pose_error,
    saturate_spatial_velocity,
    solve_camera_ik,
)
from av_drake.motion.viewsphere import viewsphere_step
from av_drake.motion.esc_search import add_esc_search, rotation_2d
from av_drake.spatial import viewsphere_coordinates, viewsphere_pose

CENTER = np.array([0.5, 0.0, 0.1])
RADIUS = 0.3
HOME_AZ, HOME_EL = np.pi, np.deg2rad(30.0)
# An elbow-up guess; solve_camera_ik picks the IK branch nearest to it.
Q_GUESS = np.array([-1.2, 0.1, -2.5, -2.8, 0.6, 2.2])
PERIOD = 0.01
LOG_PERIOD = 0.05


@pytest.fixture(scope="module")
def arm():
    plant = MultibodyPlant(time_step=0.0)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(paths.package_xml()))
    parser.AddModels(str(paths.models_dir() / "ur5" / "ur5.urdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
    plant.Finalize()
    return plant, plant.GetFrameByName("webcam")


def camera_pose(arm, q) -> RigidTransform:
    plant, frame = arm
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return frame.CalcPoseInWorld(context)


def view_q(arm, azimuth, elevation, tolerance=1e-6):
    plant, frame = arm
    X = viewsphere_pose(CENTER, RADIUS, azimuth, elevation)
    return solve_camera_ik(
        plant, frame, X, Q_GUESS, position_tolerance=tolerance, angle_tolerance=tolerance
    )


def run_loop(arm, q0, velocity_times, velocity_values, duration, *, center=CENTER, radius=RADIUS,
             azimuth=HOME_AZ, elevation=HOME_EL, elevation_limits=(HOME_EL, np.deg2rad(70.0)),
             **diff_ik_overrides):
    """Simulate the closed loop.

    Returns a dict of logs every LOG_PERIOD: t (N,), q (N, 6), v (N, 6), status (N,),
    coords (N, 2), and the CameraDiffIK under test.
    """
    plant, frame = arm
    builder = DiagramBuilder()
    if velocity_times is None:
        source = ConstantVectorSource(np.asarray(velocity_values, float))
    else:
        source = TrajectorySource(PiecewisePolynomial.ZeroOrderHold(velocity_times, velocity_values))
    joints = builder.AddSystem(Integrator(plant.num_positions()))
    motion = add_esc_search(
        builder,
        source,
        plant=plant,
        camera_frame=frame,
        center=center,
        radius=radius,
        robot_position=joints.get_output_port(),
        joint_velocity_command=joints.get_input_port(),
        initial_azimuth=azimuth,
        initial_elevation=elevation,
        elevation_limits=elevation_limits,
        period_sec=PERIOD,
        diff_ik_params=CameraDiffIKParams(nominal_posture=tuple(q0), **diff_ik_overrides),
    )
    logs = {
        "q": LogVectorOutput(joints.get_output_port(), builder, LOG_PERIOD),
        "v": LogVectorOutput(motion.diff_ik.GetOutputPort("joint_velocities"), builder, LOG_PERIOD),
        "status": LogVectorOutput(motion.diff_ik.GetOutputPort("status"), builder, LOG_PERIOD),
        "coords": LogVectorOutput(
            motion.viewsphere.GetOutputPort("viewsphere_coordinates"), builder, LOG_PERIOD
        ),
    }
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    joints.set_integral_value(joints.GetMyContextFromRoot(context), q0)
    Simulator(diagram, context).AdvanceTo(duration)
    out = {name: log.FindLog(context).data().T for name, log in logs.items()}
    out["t"] = logs["q"].FindLog(context).sample_times()
    out["status"] = out["status"].ravel()
    out["diff_ik"] = motion.diff_ik
    return out


def random_velocities(seed, duration, segment, speed, az_band, elevation_limits):
    """Seeded piecewise-constant velocities; v_x flips when the azimuth would leave the band."""
    rng = np.random.default_rng(seed)
    n = int(round(duration / segment))
    az, el = HOME_AZ, HOME_EL
    values = []
    for _ in range(n):
        v = rng.uniform(-speed, speed, size=2)
        predicted = az
        for _ in range(int(round(segment / PERIOD))):
            predicted, _ = viewsphere_step(predicted, el, v, RADIUS, PERIOD, elevation_limits)
        if abs(predicted - HOME_AZ) > az_band:
            v[0] = -v[0]
        for _ in range(int(round(segment / PERIOD))):
            az, el = viewsphere_step(az, el, v, RADIUS, PERIOD, elevation_limits)
        values.append(v)
    values.append(values[-1])
    return np.arange(n + 1) * segment, np.array(values).T


def sphere_errors(arm, Q):
    """Radius error (m) and angle (rad) between the optical axis and the target, per row of Q."""
    radius_error, axis_angle = [], []
    for q in Q:
        X = camera_pose(arm, q)
        to_target = CENTER - X.translation()
        distance = np.linalg.norm(to_target)
        radius_error.append(abs(distance - RADIUS))
        cos = X.rotation().matrix()[:, 2] @ to_target / distance
        axis_angle.append(np.arccos(np.clip(cos, -1.0, 1.0)))
    return np.array(radius_error), np.array(axis_angle)


# ---- pure helpers --------------------------------------------------------------------------


def test_pose_error_is_rotation_vector_and_translation():
    X = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.1, 0.2, 0.3])
    assert np.allclose(pose_error(X, X), 0.0)
    dR = RotationMatrix.MakeZRotation(0.25)
    X_desired = RigidTransform(dR.multiply(X.rotation()), X.translation() + [0.01, -0.02, 0.0])
    np.testing.assert_allclose(pose_error(X, X_desired), [0, 0, 0.25, 0.01, -0.02, 0], atol=1e-12)


def test_saturation_keeps_direction_and_respects_both_limits():
    V = np.array([0.0, 0.0, 3.0, 0.4, 0.0, 0.3])  # |w| = 3, |v| = 0.5
    S = saturate_spatial_velocity(V, max_angular_speed=1.5, max_translational_speed=0.25)
    np.testing.assert_allclose(S, 0.5 * V)
    S = saturate_spatial_velocity(V, max_angular_speed=2.0, max_translational_speed=0.1)
    np.testing.assert_allclose(S, 0.2 * V)
    np.testing.assert_array_equal(saturate_spatial_velocity(0.1 * V, 1.5, 0.25), 0.1 * V)


def test_default_time_constant_scales_with_the_period():
    assert CameraDiffIKParams(period_sec=0.02).time_constant() == pytest.approx(0.1)
    assert CameraDiffIKParams(period_sec=0.02, pose_time_constant=0.3).time_constant() == 0.3


def test_command_is_feedforward_plus_error_over_tau():
    params = CameraDiffIKParams(pose_time_constant=0.1)
    X = RigidTransform([0.3, 0.0, 0.2])
    X_desired = RigidTransform([0.301, 0.0, 0.2])
    V_ff = np.array([0.0, 0.0, 0.1, 0.0, 0.02, 0.0])
    np.testing.assert_allclose(
        camera_velocity_command(X, X_desired, V_ff, params), V_ff + [0, 0, 0, 0.01, 0, 0]
    )


# ---- validation ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(period_sec=0.0), "period_sec"),
        (dict(pose_time_constant=0.005), "pose_time_constant"),
        (dict(max_translational_speed=-1.0), "max_translational_speed"),
        (dict(max_angular_speed=np.inf), "max_angular_speed"),
        (dict(joint_centering_gain=-0.1), "joint_centering_gain"),
        (dict(maximum_scaling_to_report_stuck=1.0), "maximum_scaling_to_report_stuck"),
    ],
)
def test_invalid_params_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CameraDiffIKParams(**kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(nominal_posture=(0.0,) * 5), "nominal_posture"),
        (dict(joint_velocity_limits=(np.ones(6), -np.ones(6))), "lower <= upper"),
        (dict(joint_position_limits=(np.zeros(5), np.ones(5))), "6 entries"),
        (dict(bogus=1.0), "unknown CameraDiffIK parameter"),
    ],
)
def test_invalid_system_arguments_raise(arm, kwargs, match):
    plant, frame = arm
    with pytest.raises(ValueError, match=match):
        CameraDiffIK(plant, frame, **kwargs)


def test_plant_checks():
    plant = MultibodyPlant(time_step=0.0)
    body = plant.AddRigidBody("link", SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
    plant.AddJoint(RevoluteJoint("joint", plant.world_frame(), body.body_frame(), [0.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="finalized"):
        CameraDiffIK(plant, body.body_frame())
    plant.Finalize()
    # A joint added through the API has no velocity limits.
    with pytest.raises(ValueError, match="joint_velocity_limits must be finite"):
        CameraDiffIK(plant, body.body_frame())
    other = MultibodyPlant(time_step=0.0)
    other.AddFrame(FixedOffsetFrame("elsewhere", other.world_frame(), RigidTransform()))
    other.Finalize()
    with pytest.raises(ValueError, match="does not belong"):
        CameraDiffIK(
            plant, other.GetFrameByName("elsewhere"), joint_velocity_limits=([-1.0], [1.0])
        )
    # A plant built the same way: the same frame name and index, another plant.
    twin = MultibodyPlant(time_step=0.0)
    twin_body = twin.AddRigidBody("link", SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
    twin.AddJoint(RevoluteJoint("joint", twin.world_frame(), twin_body.body_frame(), [0.0, 0.0, 1.0]))
    twin.Finalize()
    assert twin_body.body_frame().index() == body.body_frame().index()
    with pytest.raises(ValueError, match="'link' does not belong to plant"):
        CameraDiffIK(plant, twin_body.body_frame(), joint_velocity_limits=([-1.0], [1.0]))
    CameraDiffIK(plant, body.body_frame(), joint_velocity_limits=([-1.0], [1.0]))


# ---- solve_camera_ik -----------------------------------------------------------------------


def test_solve_camera_ik_reaches_the_home_view(arm):
    plant, frame = arm
    X_target = viewsphere_pose(CENTER, RADIUS, HOME_AZ, HOME_EL)
    q = solve_camera_ik(
        plant, frame, X_target, Q_GUESS, position_tolerance=1e-4, angle_tolerance=1e-3
    )
    X = camera_pose(arm, q)
    np.testing.assert_allclose(X.translation(), X_target.translation(), atol=1.01e-4)
    assert X.rotation().multiply(X_target.rotation().inverse()).ToAngleAxis().angle() < 1.01e-3
    assert np.all(q >= plant.GetPositionLowerLimits())
    assert np.all(q <= plant.GetPositionUpperLimits())


def test_solve_camera_ik_rejects_unreachable_and_bad_guess(arm):
    plant, frame = arm
    with pytest.raises(ValueError, match="no joint configuration"):
        solve_camera_ik(plant, frame, viewsphere_pose([3.0, 0.0, 0.1], RADIUS, np.pi, 0.5), Q_GUESS)
    with pytest.raises(ValueError, match="q_guess"):
        solve_camera_ik(plant, frame, RigidTransform(), np.zeros(5))


# ---- the system, one step ------------------------------------------------------------------


def make_dut(arm, **kwargs):
    plant, frame = arm
    dut = CameraDiffIK(plant, frame, **kwargs)
    return dut, dut.CreateDefaultContext()


def camera_jacobian(arm, q):
    plant, frame = arm
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kV, frame, np.zeros(3), plant.world_frame(),
        plant.world_frame(),
    )


def test_one_step_moves_camera_along_error_plus_feedforward(arm):
    q = view_q(arm, HOME_AZ, np.deg2rad(45.0))
    dut, context = make_dut(arm, pose_time_constant=0.05)
    X = camera_pose(arm, q)
    X_desired = RigidTransform(X.rotation(), X.translation() + [0.0, 0.0, 0.001])
    V_ff = np.array([0.0, 0.0, 0.05, 0.01, 0.0, 0.0])
    dut.GetInputPort("robot_position").FixValue(context, q)
    dut.GetInputPort("X_WC_desired").FixValue(context, X_desired)
    dut.GetInputPort("V_WC_desired").FixValue(context, V_ff)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    assert dut.GetOutputPort("status").Eval(context)[0] == STATUS_SOLVED
    v = dut.GetOutputPort("joint_velocities").Eval(context)
    np.testing.assert_allclose(camera_jacobian(arm, q) @ v, V_ff + [0, 0, 0, 0, 0, 0.02], atol=1e-6)


def test_feedforward_is_optional_and_zero_error_gives_zero_velocity(arm):
    q = view_q(arm, HOME_AZ, np.deg2rad(45.0))
    dut, context = make_dut(arm)
    dut.GetInputPort("robot_position").FixValue(context, q)
    dut.GetInputPort("X_WC_desired").FixValue(context, camera_pose(arm, q))
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    assert dut.GetOutputPort("status").Eval(context)[0] == STATUS_SOLVED
    np.testing.assert_allclose(dut.GetOutputPort("joint_velocities").Eval(context), 0.0, atol=1e-9)


@pytest.mark.parametrize("bad", ["q", "X", "V"])
def test_non_finite_inputs_give_zero_and_no_solution(arm, bad):
    q = view_q(arm, HOME_AZ, np.deg2rad(45.0))
    dut, context = make_dut(arm)
    X = camera_pose(arm, q)
    V = np.full(6, 0.01)
    if bad == "q":
        q = q.copy()
        q[2] = np.nan
    elif bad == "X":
        X = RigidTransform(X.rotation(), [np.nan, 0.0, 0.0])
    else:
        V[4] = np.inf
    dut.GetInputPort("robot_position").FixValue(context, q)
    dut.GetInputPort("X_WC_desired").FixValue(context, X)
    dut.GetInputPort("V_WC_desired").FixValue(context, V)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    assert dut.GetOutputPort("status").Eval(context)[0] == STATUS_NO_SOLUTION
    np.testing.assert_array_equal(dut.GetOutputPort("joint_velocities").Eval(context), np.zeros(6))


def test_contexts_do_not_share_the_scratch_plant_context(arm):
    q_a = view_q(arm, HOME_AZ, np.deg2rad(45.0))
    q_b = view_q(arm, HOME_AZ - 0.5, np.deg2rad(45.0))
    dut, context_a = make_dut(arm)
    dut.GetInputPort("robot_position").FixValue(context_a, q_a)
    dut.GetInputPort("X_WC_desired").FixValue(context_a, camera_pose(arm, q_a))
    context_b = context_a.Clone()
    dut.GetInputPort("robot_position").FixValue(context_b, q_b)
    # b's desired is a's pose: b must move, a (evaluated after b) must not.
    dut.GetInputPort("X_WC_desired").FixValue(context_b, camera_pose(arm, q_a))
    v_b = dut.EvalUniquePeriodicDiscreteUpdate(context_b).get_vector(0).CopyToVector()
    v_a = dut.EvalUniquePeriodicDiscreteUpdate(context_a).get_vector(0).CopyToVector()
    assert np.linalg.norm(v_b) > 0.1
    np.testing.assert_allclose(v_a, 0.0, atol=1e-9)


# ---- closed loop: the tests --------------------------------------------------------


def test_random_run_stays_on_sphere_and_aimed(arm):
    # 60 s of seeded piecewise-constant velocities (1.5 s segments, up to 6 cm/s per axis);
    # the azimuth is kept within +-0.9 rad of home, where the UR5 reaches every elevation
    # in the limits (the region right below the home view is out of its reach).
    limits = (np.deg2rad(35.0), np.deg2rad(70.0))
    times, values = random_velocities(
        seed=7, duration=60.0, segment=1.5, speed=0.06, az_band=0.9, elevation_limits=limits
    )
    el0 = np.deg2rad(45.0)
    q0 = view_q(arm, HOME_AZ, el0)
    out = run_loop(arm, q0, times, values, 60.0, elevation=el0, elevation_limits=limits)
    assert len(out["t"]) >= 1200
    radius_error, axis_angle = sphere_errors(arm, out["q"])
    assert radius_error.max() < 0.005
    assert np.degrees(axis_angle.max()) < 1.0
    assert np.all(out["status"] == STATUS_SOLVED)
    # The camera follows the commanded direction, not just any point on the sphere.
    for q, (az, el) in zip(out["q"][::10], out["coords"][::10]):
        az_c, el_c, _ = viewsphere_coordinates(camera_pose(arm, q).translation(), CENTER)
        assert abs(np.angle(np.exp(1j * (az_c - az)))) < 0.02
        assert abs(el_c - el) < 0.02
    # The run did explore: both signs of azimuth motion and a good part of the elevations.
    assert np.ptp(out["coords"][:, 0]) > 0.8 and np.ptp(out["coords"][:, 1]) > 0.3


@pytest.mark.parametrize(
    "velocity, elevation",
    [
        ((0.05, 0.0), HOME_EL),  # +x_C from the home view
        ((-0.05, 0.0), HOME_EL),  # -x_C
        ((0.0, -0.05), HOME_EL),  # -y_C: up from home
        ((0.0, 0.05), np.deg2rad(55.0)),  # +y_C: down (not from home: below it is out of reach)
    ],
)
def test_velocity_moves_camera_along_its_axes(arm, velocity, elevation):
    duration = 1.0
    q0 = view_q(arm, HOME_AZ, elevation)
    out = run_loop(arm, q0, None, velocity, duration, elevation=elevation,
                   elevation_limits=(HOME_EL, np.deg2rad(70.0)))
    assert np.all(out["status"] == STATUS_SOLVED)
    X0, X1 = camera_pose(arm, out["q"][0]), camera_pose(arm, out["q"][-1])
    az0, el0, _ = viewsphere_coordinates(X0.translation(), CENTER)
    az1, el1, _ = viewsphere_coordinates(X1.translation(), CENTER)
    d_az = np.angle(np.exp(1j * (az1 - az0)))
    t = out["t"][-1] - out["t"][0]
    # By the commanded arc length (on the circle of constant elevation for x, of constant
    # azimuth for y) ...
    arc = np.hypot(RADIUS * np.cos(el0) * d_az, RADIUS * (el1 - el0))
    # ... and along the commanded camera axis: the chord of an arc of angle a leaves the
    # start tangent at a / 2.
    displacement = X1.translation() - X0.translation()
    expected_axis = X0.rotation().matrix() @ np.array([*np.sign(velocity), 0.0])
    arc_angle = np.hypot(velocity[0] / np.cos(el0), velocity[1]) * t / RADIUS
    cos_bound = np.cos(arc_angle / 2 + np.deg2rad(1.0))
    assert displacement @ expected_axis > cos_bound * np.linalg.norm(displacement)
    assert arc == pytest.approx(np.hypot(*velocity) * t, rel=0.02)


def test_zero_velocity_holds_the_pose(arm):
    q0 = view_q(arm, HOME_AZ, HOME_EL)
    out = run_loop(arm, q0, None, (0.0, 0.0), 3.0)
    assert np.all(out["status"] == STATUS_SOLVED)
    X0 = camera_pose(arm, q0)
    poses = [camera_pose(arm, q) for q in out["q"]]
    # Within the initial IK tolerance of the start (the loop removes that residual error) ...
    for X in poses:
        assert np.linalg.norm(X.translation() - X0.translation()) < 1e-5
        assert X.rotation().multiply(X0.rotation().inverse()).ToAngleAxis().angle() < 1e-5
    # ... and, once it has, not moving at all.
    settled = out["t"] >= 1.0
    np.testing.assert_allclose(out["q"][settled], np.repeat(out["q"][-1:], settled.sum(), axis=0),
                               atol=1e-9)
    np.testing.assert_allclose(out["v"][settled], 0.0, atol=1e-8)


def test_joint_position_limits_are_respected(arm):
    # Give the shoulder pan a +-0.05 rad window around home and sweep the azimuth, which
    # needs the pan: the arm must stop at the window's edge and say it is stuck.
    plant, _ = arm
    q0 = view_q(arm, HOME_AZ, np.deg2rad(45.0))
    lower, upper = plant.GetPositionLowerLimits().copy(), plant.GetPositionUpperLimits().copy()
    lower[0], upper[0] = q0[0] - 0.05, q0[0] + 0.05
    out = run_loop(arm, q0, None, (0.08, 0.0), 3.0, elevation=np.deg2rad(45.0),
                   joint_position_limits=(lower, upper))
    assert np.all(np.isfinite(out["q"])) and np.all(np.isfinite(out["v"]))
    assert np.all(out["q"] >= lower - 1e-9) and np.all(out["q"] <= upper + 1e-9)
    assert out["status"][-1] == STATUS_STUCK
    np.testing.assert_array_equal(out["v"][-1], np.zeros(6))
    assert np.abs(out["q"][:, 0] - q0[0]).max() > 0.04  # it did go to the edge


@pytest.mark.parametrize(
    "radius, velocity, elevation_limits",
    [
        (RADIUS, (0.0, 0.05), (0.0, np.deg2rad(70.0))),  # down, below the home view: out of reach
        (1.5, (0.05, 0.0), (0.0, np.deg2rad(70.0))),  # a sphere far larger than the arm's reach
    ],
)
def test_unreachable_region_stops_cleanly(arm, radius, velocity, elevation_limits):
    q0 = view_q(arm, HOME_AZ, HOME_EL)
    out = run_loop(arm, q0, None, velocity, 3.0, radius=radius, elevation_limits=elevation_limits)
    plant, _ = arm
    assert np.all(np.isfinite(out["q"])) and np.all(np.isfinite(out["v"]))
    assert np.all(out["q"] >= plant.GetPositionLowerLimits())
    assert np.all(out["q"] <= plant.GetPositionUpperLimits())
    assert out["status"][-1] in (STATUS_STUCK, STATUS_NO_SOLUTION)
    np.testing.assert_array_equal(out["v"][-1], np.zeros(6))
    # Stopped means stopped: the last half second has no motion at all.
    last = out["t"] >= out["t"][-1] - 0.5
    np.testing.assert_array_equal(out["q"][last], np.repeat(out["q"][-1:], last.sum(), axis=0))


# ---- wiring --------------------------------------------------------------------------------


def test_esc_search_checks_ports(arm):
    plant, frame = arm
    builder = DiagramBuilder()
    joints = builder.AddSystem(Integrator(6))
    common = dict(plant=plant, camera_frame=frame, center=CENTER, radius=RADIUS,
                  robot_position=joints.get_output_port(),
                  joint_velocity_command=joints.get_input_port())
    with pytest.raises(ValueError, match="optimizer velocity has size 3"):
        add_esc_search(builder, ConstantVectorSource(np.zeros(3)), **common)
    with pytest.raises(ValueError, match="robot_position has size 2"):
        add_esc_search(builder, ConstantVectorSource(np.zeros(2)),
                       **dict(common, robot_position=builder.AddSystem(
                           ConstantVectorSource(np.zeros(2))).get_output_port()))
    with pytest.raises(ValueError, match="needs azimuth_half_range"):
        add_esc_search(builder, ConstantVectorSource(np.zeros(2)), make_objective=lambda i: None, **common)


class _WorkspaceProbe(LeafSystem):
    """Stands in for the objective: a ``workspace`` input (4,) and an ``objective`` output."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("workspace", 4)
        self.DeclareVectorOutputPort("objective", 1, lambda c, o: o.SetAtIndex(0, 0.0))


class _VelocityFromObjective(LeafSystem):
    """An optimizer stand-in with NnEsc's two ports, moving at a constant velocity."""

    def __init__(self, velocity):
        super().__init__()
        self.DeclareVectorInputPort("objective", 1)
        self.DeclareVectorOutputPort("velocity", 2, lambda c, o: o.SetFromVector(velocity))


def test_esc_search_workspace_values_are_the_margins_to_the_bounds(arm):
    # The barrier's bounds come in WORKSPACE_BOUNDS order; the workspace values are the
    # distances (m along the sphere) to them, in that order.
    plant, frame = arm
    builder = DiagramBuilder()
    joints = builder.AddSystem(Integrator(6))
    seen = []

    def make_objective(names):
        seen.extend(names)
        return _WorkspaceProbe()

    el0, az_half = np.deg2rad(45.0), np.deg2rad(60.0)
    search = add_esc_search(
        builder, _VelocityFromObjective(np.array([0.05, -0.02])), plant=plant, camera_frame=frame,
        robot_position=joints.get_output_port(), joint_velocity_command=joints.get_input_port(),
        center=CENTER, radius=RADIUS, initial_azimuth=HOME_AZ, initial_elevation=el0,
        elevation_limits=(np.deg2rad(30.0), np.deg2rad(75.0)), azimuth_half_range=az_half,
        make_objective=make_objective, heading=0.3, q_guess=view_q(arm, HOME_AZ, el0))
    assert seen == ["elevation_lo", "elevation_hi", "azimuth_lo", "azimuth_hi"]
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    joints.set_integral_value(joints.GetMyContextFromRoot(context), search.q0)
    Simulator(diagram, context).AdvanceTo(0.3)
    az, el = search.viewsphere.GetOutputPort("viewsphere_coordinates").Eval(
        search.viewsphere.GetMyContextFromRoot(context))
    w = search.objective.get_input_port().Eval(search.objective.GetMyContextFromRoot(context))
    el_lo, el_hi = np.deg2rad(30.0), np.deg2rad(75.0)
    az_lo, az_hi = HOME_AZ - az_half, HOME_AZ + az_half
    np.testing.assert_allclose(w, RADIUS * np.array(
        [el - el_lo, el_hi - el, np.cos(el) * (az - az_lo), np.cos(el) * (az_hi - az)]))
    assert az != pytest.approx(HOME_AZ)  # it moved, so the order is tested on moving values
    v = search.velocity.Eval(search.velocity.get_system().GetMyContextFromRoot(context))
    np.testing.assert_allclose(v, rotation_2d(0.3) @ [0.05, -0.02])


def make_station_like():
    """A Diagram with the station's two arm ports around a joint integrator."""
    builder = DiagramBuilder()
    joints = builder.AddSystem(Integrator(6))
    builder.ExportInput(joints.get_input_port(), "ur5.velocity_command")
    builder.ExportOutput(joints.get_output_port(), "ur5.position")
    station = builder.Build()
    station.set_name("station")
    return station, joints


def test_wiring_with_a_station_moves_the_arm(arm):
    plant, frame = arm
    q0 = view_q(arm, HOME_AZ, np.deg2rad(45.0))
    builder = DiagramBuilder()
    station, joints = make_station_like()
    builder.AddSystem(station)
    motion = add_esc_search(
        builder, ConstantVectorSource([0.05, 0.0]), plant=plant, camera_frame=frame,
        robot_position=station.GetOutputPort("ur5.position"),
        joint_velocity_command=station.GetInputPort("ur5.velocity_command"),
        center=CENTER, radius=RADIUS, initial_elevation=np.deg2rad(45.0),
        diff_ik_params=CameraDiffIKParams(nominal_posture=tuple(q0)),
    )
    assert motion.viewsphere.get_name() == "viewsphere"
    assert motion.diff_ik.get_name() == "camera_diff_ik"
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    joints.set_integral_value(joints.GetMyContextFromRoot(context), q0)
    Simulator(diagram, context).AdvanceTo(0.5)
    q = station.GetOutputPort("ur5.position").Eval(station.GetMyContextFromRoot(context))
    az, el, r = viewsphere_coordinates(camera_pose(arm, q).translation(), CENTER)
    expected = 0.5 * 0.05 / (RADIUS * np.cos(np.deg2rad(45.0)))
    assert np.angle(np.exp(1j * (az - HOME_AZ))) == pytest.approx(expected, rel=0.03)
    assert r == pytest.approx(RADIUS, abs=1e-4)
