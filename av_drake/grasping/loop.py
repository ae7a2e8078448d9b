"""Active grasping of unknown objects: the closed loop (Table II of Calli et al. 2018).

All Drake systems, wired in one DiagramBuilder, physics in the grasp station::

    station.camera.depth_image, X_WC -> EfdGraspScorer -> f_g, grasp
    QualityCompression + low-pass filter(f_g) -> ObjectiveValue(f_g, workspace) -> objective
    NnEsc(objective) (the paper's grasping parameters) -> velocity     (or Passive)
    MatrixGain R(theta) (seeded initial direction) -> ViewsphereIntegrator -> X_WC, V_WC
    GraspExecutor(X_WC, V_WC, cycles, depth_image, X_WC measured) -> X_WC_desired, gripper width
    CameraDiffIK(X_WC_desired, ur5.position) -> ur5.velocity_command

The search chain is :func:`av_drake.motion.esc_search.add_esc_search`, with the
:class:`~av_drake.grasping.executor.GraspExecutor` between the viewsphere and the diff IK.

Success (read from the object's true pose, used for nothing else): after the hold, the object
is more than 5 cm above the turntable top and has moved with the hand (its distance from the
gripper's grasp centre changed by less than 2 cm during the hold).

The baselines: ``optimizer="passive"`` (formerly ``"none"``) grasps from the initial view;
``"random_walk"`` moves at NN-ESC's speed in random headings for the whole budget, then
returns to the best view it saw and grasps there.
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LinearSystem

from av_drake.control.baselines import Passive, RandomWalk
from av_drake.control.nn_esc import NnEsc
from av_drake.experiment_common import add_trajectory_log, check_loop_camera, objective_factory
from av_drake.grasping.executor import GraspExecutor
from av_drake.grasping.params import GraspingParams
from av_drake.motion.esc_search import add_esc_search, initial_heading
from av_drake.perception.efd_grasp_system import EfdGraspScorer, EfdGraspScorerParams
from av_drake.perception.silhouette import SilhouetteParams
from av_drake.station import MakeStation, Scenario


def compress_quality(q):
    """``sign(q) log(1 + |q|)``: the grasp quality as the optimizer sees it.

    Monotonic and odd, so the order of grasps and the sign of an invalid frame's quality
    are kept; equal ratios of quality become equal differences, so the NN-ESC's absolute
    hysteresis widths mean the same relative change for every object.
    """
    q = np.asarray(q, float)
    return np.sign(q) * np.log1p(np.abs(q))


class QualityCompression(LeafSystem):
    """:func:`compress_quality` of a 1-vector (a direct feedthrough).

    .. pydrake_system::

        name: QualityCompression
        input_ports:
        - f_g
        output_ports:
        - f_g_compressed
    """

    def __init__(self):
        super().__init__()
        self._f = self.DeclareVectorInputPort("f_g", 1)
        self.DeclareVectorOutputPort("f_g_compressed", 1, self._calc)

    def _calc(self, context, output):
        output.SetFromVector(compress_quality(self._f.Eval(context)))

TRAJECTORY_COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz", "f", "f_g", "f_g_objective", "valid", "u_x", "u_y", "cycles",
                      "phase", "gripper_width", "object_x", "object_y", "object_z", "grasp_x", "grasp_y",
                      "grasp_z")


class GraspRunSignals(LeafSystem):
    """Concatenates what a grasping run logs into one vector (see ``TRAJECTORY_COLUMNS``).

    .. pydrake_system::

        name: GraspRunSignals
        input_ports:
        - X_WC
        - objective
        - f_g
        - f_g_objective
        - valid
        - velocity
        - cycles
        - phase
        - gripper_width
        - object_pose
        output_ports:
        - signals

    ``grasp_*`` is the world position of the gripper's grasp centre (camera pose times the
    constant ``X_CG``); ``object_*`` the object's (for the success check only);
    ``f_g_objective`` the compressed, filtered quality that enters the objective.
    """

    def __init__(self, *, X_CG):
        super().__init__()
        self._X_CG = RigidTransform(X_CG)
        self._X = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._vec = {name: self.DeclareVectorInputPort(name, size) for name, size in
                     (("objective", 1), ("f_g", 1), ("f_g_objective", 1), ("valid", 1), ("velocity", 2), ("cycles", 1),
                      ("phase", 1), ("gripper_width", 1))}
        self._obj = self.DeclareAbstractInputPort("object_pose", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorOutputPort("signals", len(TRAJECTORY_COLUMNS) - 1, self._calc)

    def _calc(self, context, output):
        X = self._X.Eval(context)
        q = X.rotation().ToQuaternion()
        v = {k: port.Eval(context) for k, port in self._vec.items()}
        output.SetFromVector(np.concatenate([
            X.translation(), [q.w(), q.x(), q.y(), q.z()], v["objective"], v["f_g"], v["f_g_objective"], v["valid"], v["velocity"],
            v["cycles"], v["phase"], v["gripper_width"], self._obj.Eval(context).translation(),
            (X @ self._X_CG).translation()]))


@dc.dataclass
class GraspingLoop:
    """A built grasping diagram and the handles a run needs."""

    diagram: object
    station: object
    scorer: object
    optimizer: object
    executor: object
    viewsphere: object
    log: object
    quality_filter: object
    q0: np.ndarray
    center: np.ndarray
    scorer_params: EfdGraspScorerParams


def scorer_params_for(station, params: GraspingParams) -> EfdGraspScorerParams:
    """The EfdGraspScorer parameters of a run: the support plane is the turntable top."""
    return EfdGraspScorerParams(
        rate_hz=params.loop_hz, grasp=params.grasp, max_opening_m=params.max_opening,
        min_opening_m=params.min_opening, fingers=params.finger_clearance(),
        silhouette=SilhouetteParams(table_height=float(station.X_W_platform_top.translation()[2])))


def build_grasping_loop(scenario: Scenario, params: GraspingParams, *, meshcat=None) -> GraspingLoop:
    """Wire grasp station, scorer, objective, optimizer, viewsphere, executor and diff IK."""
    check_loop_camera(scenario, params.loop_hz, params.radius, "GraspingParams")
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeStation(scenario, meshcat=meshcat, physics=params.station))
    robot = station.robot
    period = 1.0 / params.loop_hz
    motion_period = 1.0 / params.motion_hz

    scorer_params = scorer_params_for(station, params)
    scorer = builder.AddSystem(EfdGraspScorer(camera_info=station.camera_info, params=scorer_params))
    scorer.set_name("grasp_scorer")
    builder.Connect(station.GetOutputPort("camera.depth_image"), scorer.GetInputPort("depth_image"))
    builder.Connect(station.GetOutputPort("camera.body_pose_in_world"), scorer.GetInputPort("X_WC"))

    # The EFD quality of different objects spans two orders of magnitude (about 2 for the
    # box, 10 for a bottle, spikes of hundreds at sharp concave corners), while the NN-ESC's
    # hysteresis widths are absolute: compress it logarithmically (compress_quality) so they
    # act as relative changes and spikes cannot swamp the workspace barrier.  The quality also
    # jumps between frames (the best contact pair switches); a first-order filter at the loop
    # rate smooths it.
    clip = builder.AddSystem(QualityCompression())
    clip.set_name("quality_compression")
    builder.Connect(scorer.GetOutputPort("f_g"), clip.get_input_port())
    a = math.exp(-period / params.quality_time_constant) if params.quality_time_constant > 0 else 0.0
    quality_filter = builder.AddSystem(LinearSystem([[a]], [[1.0 - a]], [[1.0]], [[0.0]], period))
    quality_filter.set_name("quality_filter")
    builder.Connect(clip.get_output_port(), quality_filter.get_input_port())

    if params.optimizer == "nn_esc":
        optimizer = NnEsc(params.nn_esc, period_sec=period, seed=scenario.seed)
    elif params.optimizer == "random_walk":
        # The same speed as NN-ESC; it never completes a cycle, so it runs for the whole
        # budget, then the executor returns to the best view it saw (as for NN-ESC).
        # (Heading 0: the search chain turns every optimizer's velocity by the seeded heading.)
        optimizer = RandomWalk(speed=params.nn_esc.U, period_sec=period, seed=scenario.seed, initial_heading=0.0)
    else:
        optimizer = Passive()
    optimizer.set_name(params.optimizer)
    X_CG = station.X_CG()
    executor = GraspExecutor(
        camera_info=station.camera_info, scorer_params=scorer_params, X_CG=X_CG,
        support_z=float(station.X_W_platform_top.translation()[2]), params=params, period_sec=motion_period)
    executor.set_name("grasp_executor")

    def add_executor(X_WC_viewsphere, V_WC_viewsphere):
        builder.AddSystem(executor)
        builder.Connect(X_WC_viewsphere, executor.GetInputPort("X_WC_viewsphere"))
        builder.Connect(V_WC_viewsphere, executor.GetInputPort("V_WC_viewsphere"))
        return executor.GetOutputPort("X_WC_desired"), executor.GetOutputPort("V_WC_desired")

    az0, el0 = (np.deg2rad(v) for v in params.initial_view_deg())
    # The viewsphere centre is the middle of what the initial view sees of the object, taken
    # from the object's initial bounding box: the object stands where the experimenter put it.
    search = add_esc_search(
        builder, optimizer, plant=station.control_plant, camera_frame=station.control_camera_frame,
        robot_position=station.GetOutputPort(f"{robot}.position"),
        joint_velocity_command=station.GetInputPort(f"{robot}.velocity_command"),
        center=station.object_center, radius=params.radius, initial_azimuth=az0, initial_elevation=el0,
        elevation_limits=tuple(np.deg2rad(params.elevation_limits_deg)),
        azimuth_half_range=np.deg2rad(params.azimuth_half_range_deg),
        make_objective=objective_factory(params.objective, period), heading=initial_heading(scenario.seed),
        period_sec=motion_period, q_guess=station.home_q, between=add_executor)
    objective = search.objective
    builder.Connect(quality_filter.get_output_port(), objective.GetInputPort("f_g"))
    builder.Connect(optimizer.GetOutputPort("cycles"), executor.GetInputPort("cycles"))
    builder.Connect(station.GetOutputPort("camera.depth_image"), executor.GetInputPort("depth_image"))
    builder.Connect(station.GetOutputPort("camera.body_pose_in_world"), executor.GetInputPort("X_WC"))
    builder.Connect(station.GetOutputPort(f"{robot}.position"), executor.GetInputPort("robot_position"))
    builder.Connect(scorer.GetOutputPort("f_g"), executor.GetInputPort("quality"))
    builder.Connect(executor.GetOutputPort("gripper_width_command"), station.GetInputPort("gripper.width_command"))

    signals = builder.AddSystem(GraspRunSignals(X_CG=X_CG))
    signals.set_name("run_signals")
    builder.Connect(station.GetOutputPort("camera.body_pose_in_world"), signals.GetInputPort("X_WC"))
    builder.Connect(objective.GetOutputPort("objective"), signals.GetInputPort("objective"))
    builder.Connect(scorer.GetOutputPort("f_g"), signals.GetInputPort("f_g"))
    builder.Connect(quality_filter.get_output_port(), signals.GetInputPort("f_g_objective"))
    builder.Connect(scorer.GetOutputPort("valid"), signals.GetInputPort("valid"))
    builder.Connect(search.velocity, signals.GetInputPort("velocity"))
    builder.Connect(optimizer.GetOutputPort("cycles"), signals.GetInputPort("cycles"))
    builder.Connect(executor.GetOutputPort("phase"), signals.GetInputPort("phase"))
    builder.Connect(station.GetOutputPort("gripper.width"), signals.GetInputPort("gripper_width"))
    builder.Connect(station.GetOutputPort("object.pose"), signals.GetInputPort("object_pose"))
    log = add_trajectory_log(builder, signals, period)

    diagram = builder.Build()
    diagram.set_name("active_grasping")
    return GraspingLoop(diagram=diagram, station=station, scorer=scorer, optimizer=optimizer, executor=executor,
                        viewsphere=search.viewsphere, log=log, quality_filter=quality_filter, q0=search.q0,
                        center=np.asarray(station.object_center), scorer_params=scorer_params)


def grasp_success(trajectory, *, hold_start: float, support_z: float, height: float, slip: float) -> dict:
    """The success check on a logged trajectory (object pose used here only).

    Success: at the end the object's origin (its bottom) is more than ``height`` above the
    support plane, and during the hold (from ``hold_start``) its distance from the grasp
    centre never changed by ``slip`` or more.  The distance, not the offset vector: an object
    held by two point-like pads may swing about the closing line and still be held.
    """
    col = {c: i for i, c in enumerate(TRAJECTORY_COLUMNS)}
    if len(trajectory) == 0:
        return dict(success=False, object_lift=0.0, hold_slip=None)
    obj = trajectory[:, [col["object_x"], col["object_y"], col["object_z"]]]
    tcp = trajectory[:, [col["grasp_x"], col["grasp_y"], col["grasp_z"]]]
    lift = float(obj[-1, 2] - support_z)
    during = trajectory[:, 0] >= hold_start
    if not np.any(during):
        return dict(success=False, object_lift=lift, hold_slip=None)
    distance = np.linalg.norm(obj[during] - tcp[during], axis=1)
    slip_m = float(np.max(np.abs(distance - distance[0])))
    return dict(success=bool(lift > height and slip_m < slip), object_lift=lift, hold_slip=slip_m)
