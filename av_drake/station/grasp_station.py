"""The grasping world: the UR5 with a parallel gripper and an object that can be picked up.

``MakeGraspStation(scenario)`` returns a :class:`GraspStation`, a named Drake Diagram with
*physics*: a discrete MultibodyPlant (point contact, SAP or its lagged approximation) in
which the object is a free body standing on the turntable.  The rest of the world (table,
turntable, camera, lights) is the kinematic station's (:mod:`av_drake.station.station`),
built from the same helpers.

.. pydrake_system::

    name: GraspStation
    input_ports:
    - ur5.velocity_command
    - gripper.width_command
    output_ports:
    - ur5.position
    - ur5.state
    - ur5.position_commanded
    - gripper.width
    - gripper.state
    - object.pose
    - camera.color_image
    - camera.depth_image
    - camera.label_image
    - camera.body_pose_in_world
    - query_object
    - contact_results

Cell: :data:`~av_drake.station.cells.GRASP_CELL`, the UR5 hanging from a ceiling mount 0.88 m
above the table with the turntable on a riser 0.12 m off its pan axis, so the wrist camera
reaches side views down to 10 deg elevation and the gripper the grasp approach from them.

Arm: the same joint-velocity interface as the kinematic station.  A
:class:`~av_drake.station.station.JointVelocityIntegrator` turns ``ur5.velocity_command``
into a desired joint state ``[q_d, v_d]`` that the plant tracks with *implicit* PD control
(``PdControllerGains`` on the arm actuators, solved inside the SAP step, so stiff gains stay
stable at the 2 ms step).  Gravity is switched off for the arm and the gripper (as a real
arm's controller compensates it), so the PD gains only fight inertia and contact.  So
:class:`~av_drake.motion.camera_diff_ik.CameraDiffIK` drives this station exactly as the
kinematic one; it needs an arm-only plant, given as ``control_plant`` with its
``control_camera_frame``.  ``ur5.position`` is the *measured* joint position,
``ur5.position_commanded`` the integrator's.

Gripper: ``gripper.width_command`` (m) is the desired opening between the pads; both finger
joints track half of it with implicit PD, so closing on an object (command below its width)
squeezes it with a force up to the joints' effort limit.  ``gripper.width`` is the measured
opening.

``object.pose`` is the world pose of the object body, for success checks only: nothing
that decides where to grasp may read it.

Object collision geometry: the object set declares one convex hull per object, which fills
the concavities a grasp is looking for (a glass's stem, a bottle's neck).  The grasp station
replaces it with the convex hulls of 1 cm horizontal slabs of the mesh
(:func:`sliced_collision_meshes`, cached under ``$AV_DRAKE_CACHE`` or ``~/.cache/av_drake``),
which keeps concavities along the height of an upright object.
"""

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import DiscreteContactApproximation, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, PdControllerGains
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer, MatrixGain

from av_drake.paths import models_dir
from av_drake.station.cells import GRASP_CELL
from av_drake.station.grasp_collision import (  # noqa: F401 (re-exported: the station's collision pieces)
    _obj_mesh, box_points, physics_object_sdf, slab_points, sliced_collision_meshes)
from av_drake.station.objects import load_object_set, mesh_bounds, object_body_name
from av_drake.station.scenario import Scenario, validate_scenario
from av_drake.station.station import (  # the grasping cell's own geometry: GRASP_CELL (cells.py)
    add_arm_integrator,
    add_eye_in_hand_camera,
    add_platform,
    add_table,
    export_camera_and_visualizer,
    home_positions,
    make_scene_graph,
    model_parser,
    object_label,
)
from av_drake._checks import is_real, plain_numbers

ROBOT_SPECS = GRASP_CELL.specs()

GRIPPER_SDF = "gripper/parallel_gripper.sdf"
GRIPPER_MAX_WIDTH = 0.116  # m: both fingers at their upper limit (0.06) minus a margin
GRIPPER_MIN_WIDTH = 0.004
CONTACT_APPROXIMATIONS = ("lagged", "sap", "similar")


@dc.dataclass(frozen=True)
class GraspStationParams:
    """Physics and control settings of the grasp station.

    Attributes
    ----------
    time_step : float
        Discrete plant step (s).
    contact_approximation : {"lagged", "sap", "similar"}
        SAP-family discrete contact approximation (TAMSI ignores PD gains).
    arm_kp, arm_kd : float
        Implicit PD gains of every arm joint (N m / rad, N m s / rad).
    finger_kp, finger_kd : float
        Implicit PD gains of each finger joint (N / m, N s / m); the grip force saturates
        at the joints' effort limit.
    integrator_period : float
        Period (s) of the joint-velocity integrator that makes the arm's desired state.
    collision_slab : float
        Thickness (m) of the horizontal slabs whose convex hulls make the object's collision
        geometry (see :func:`sliced_collision_meshes`); 0 keeps the object set's single
        convex hull.
    support_tile : float
        Side (m) of the columns the bottom slab is split into (see
        :func:`sliced_collision_meshes`; 0: one piece), so an object rests on several contact
        points.
    contact_stiffness : float
        Point-contact stiffness (N/m) of the object's collision pieces (the gripper's pads
        declare 2e5 in their SDF; the pair's stiffness is the series combination).  Stiff
        enough that the grip sinks well under a millimetre into the object: with Drake's
        default (from a 1 mm penetration under the plant's weights) the pads sank through
        a glass stem and the SAP solve diverged.
    contact_dissipation : float
        Hunt-Crossley dissipation (s/m) of the object's collision pieces.
    """

    time_step: float = 2e-3
    contact_approximation: str = "lagged"
    arm_kp: float = 4000.0
    arm_kd: float = 120.0
    finger_kp: float = 2000.0
    finger_kd: float = 20.0
    integrator_period: float = 0.01
    collision_slab: float = 0.01
    support_tile: float = 0.03
    contact_stiffness: float = 2e5
    contact_dissipation: float = 5.0

    def __post_init__(self):
        plain_numbers(self)
        if not (is_real(self.collision_slab) and np.isfinite(self.collision_slab)
                and self.collision_slab >= 0):
            raise ValueError(f"GraspStationParams.collision_slab must be finite and >= 0, "
                             f"got {self.collision_slab!r}")
        if not (is_real(self.support_tile) and np.isfinite(self.support_tile)
                and self.support_tile >= 0):
            raise ValueError(f"GraspStationParams.support_tile must be finite and >= 0, got {self.support_tile!r}")
        for name in ("time_step", "arm_kp", "arm_kd", "finger_kp", "finger_kd", "integrator_period",
                     "contact_stiffness", "contact_dissipation"):
            v = getattr(self, name)
            if not (is_real(v) and np.isfinite(v) and v > 0):
                raise ValueError(f"GraspStationParams.{name} must be finite and > 0, got {v!r}")
        if self.contact_approximation not in CONTACT_APPROXIMATIONS:
            raise ValueError(f"GraspStationParams.contact_approximation={self.contact_approximation!r} "
                             f"is not one of {CONTACT_APPROXIMATIONS}")


_APPROXIMATION = {
    "lagged": DiscreteContactApproximation.kLagged,
    "sap": DiscreteContactApproximation.kSap,
    "similar": DiscreteContactApproximation.kSimilar,
}


class BodyPoseSelector(LeafSystem):
    """One body's pose out of the plant's ``body_poses`` output.

    .. pydrake_system::

        name: BodyPoseSelector
        input_ports:
        - body_poses
        output_ports:
        - pose
    """

    def __init__(self, body_index):
        super().__init__()
        self._index = int(body_index)
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractOutputPort("pose", lambda: AbstractValue.Make(RigidTransform()), self._calc)

    def _calc(self, context, output):
        output.set_value(self._poses.Eval(context)[self._index])


def _add_arm_and_gripper(plant, parser):
    """UR5 welded at the cell's base pose (and its mount), gripper welded to tool0; returns
    (ur5, gripper) instances."""
    spec = ROBOT_SPECS["ur5"]
    (ur5,) = parser.AddModels(str(models_dir() / spec.urdf))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(spec.base_link, ur5), spec.X_WB())
    if spec.base_mount:
        (mount,) = parser.AddModels(str(models_dir() / spec.base_mount))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("__model__", mount),
                         RigidTransform(spec.X_WB().translation()))
    (gripper,) = parser.AddModels(str(models_dir() / GRIPPER_SDF))
    plant.WeldFrames(plant.GetFrameByName("tool0", ur5), plant.GetFrameByName("palm", gripper), RigidTransform())
    return ur5, gripper


def object_rest_pose(X_W_top: RigidTransform, yaw_deg: float) -> RigidTransform:
    """World pose of an object standing on the support frame ``X_W_top``, turned by ``yaw_deg``."""
    return X_W_top @ RigidTransform(RotationMatrix.MakeZRotation(np.deg2rad(yaw_deg)), [0.0, 0.0, 0.0])


class GraspStation(Diagram):
    """The diagram ``MakeGraspStation`` builds, with the handles a run needs.

    Attributes
    ----------
    scenario, params : the validated Scenario and GraspStationParams.
    plant : the physics MultibodyPlant (arm, gripper, table, turntable, free object).
    control_plant, control_camera_frame : arm-only kinematic plant and its webcam frame
        (for CameraDiffIK and solve_camera_ik); its positions are ``ur5.position``.
    control_grasp_frame : the gripper's ``grasp_center`` pose as a frame of ``control_plant``.
    scene_graph, integrator, sensor : SceneGraph, JointVelocityIntegrator, RgbdSensor.
    ur5_instance, gripper_instance, object_instance, object_body : plant handles.
    camera_info : intrinsics (CameraInfo).
    object_spec, object_label, object_center, object_size : as in Station.
    X_W_platform_top : world pose of the turntable top.
    home_q : (6,) initial arm joint positions.
    """

    def __init__(self, scenario: Scenario, meshcat=None, params: GraspStationParams | None = None):
        super().__init__()
        validate_scenario(scenario)
        if scenario.robot != "ur5":
            raise ValueError(f"the grasp station needs scenario robot='ur5', got {scenario.robot!r}")
        if scenario.occluder.enabled:
            raise ValueError("the grasp station has no occluder: set scenario occluder.enabled=False")
        if scenario.camera.auto_exposure:
            raise ValueError("the grasp station's camera has no auto exposure: set scenario camera.auto_exposure=False")
        params = params or GraspStationParams()
        self.scenario, self.params = scenario, params
        spec = ROBOT_SPECS["ur5"]
        builder = DiagramBuilder()
        scene_graph = make_scene_graph(builder, scenario.lighting)
        plant = builder.AddSystem(MultibodyPlant(params.time_step))
        plant.set_name("plant")
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        plant.set_discrete_contact_approximation(_APPROXIMATION[params.contact_approximation])
        builder.Connect(plant.get_geometry_pose_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))
        builder.Connect(scene_graph.get_query_output_port(), plant.get_geometry_query_input_port())
        parser = model_parser(plant)

        ur5, gripper = _add_arm_and_gripper(plant, parser)
        add_table(plant, parser)
        _, X_W_top = add_platform(plant, parser, platform_yaw_deg=0.0, xy=np.asarray(GRASP_CELL.platform_xy, float),
                                  riser_height=GRASP_CELL.riser_height)

        obj = load_object_set(scenario.object_set_path())
        obj = obj.get(scenario.object) if scenario.object else obj.objects[0]
        lo, hi = mesh_bounds(obj)
        (obj_instance,) = parser.AddModelsFromString(physics_object_sdf(
            obj, params.collision_slab, params.contact_stiffness, params.contact_dissipation,
            params.support_tile), "sdf")
        obj_body = plant.GetBodyByName(object_body_name(obj), obj_instance)
        # The object stands free on the turntable, turned by the platform angle (the
        # turntable's own yaw is invisible in physics: the disc is rotationally symmetric).
        X_W_obj = object_rest_pose(X_W_top, scenario.platform_angle_deg)
        plant.SetDefaultFloatingBaseBodyPose(obj_body, X_W_obj)

        for instance in (ur5, gripper):
            plant.set_gravity_enabled(instance, False)
        plant.Finalize()
        self._filter_self_collisions(plant, scene_graph, (ur5, gripper))
        for i in plant.GetJointActuatorIndices(ur5):
            plant.get_joint_actuator(i).set_controller_gains(PdControllerGains(p=params.arm_kp, d=params.arm_kd))
        for i in plant.GetJointActuatorIndices(gripper):
            plant.get_joint_actuator(i).set_controller_gains(
                PdControllerGains(p=params.finger_kp, d=params.finger_kd))

        label = object_label(plant, scene_graph, obj_instance, obj.name)
        home_q = home_positions(scenario, 6, specs=ROBOT_SPECS)
        # Arm-only kinematic plant for differential IK (its positions are the arm's joints).
        control_plant, control_camera_frame, control_grasp_frame = _arm_only_plant()
        integrator = add_arm_integrator(builder, control_plant, home_q, period_sec=params.integrator_period,
                                        name="ur5_integrator")
        builder.Connect(integrator.GetOutputPort("state"), plant.get_desired_state_input_port(ur5))

        # Gripper command: opening (m) -> desired finger state [w/2, w/2, 0, 0].
        width_to_state = builder.AddSystem(MatrixGain(np.array([[0.5], [0.5], [0.0], [0.0]])))
        width_to_state.set_name("gripper_command")
        builder.Connect(width_to_state.get_output_port(), plant.get_desired_state_input_port(gripper))
        width = builder.AddSystem(MatrixGain(np.array([[1.0, 1.0, 0.0, 0.0]])))
        width.set_name("gripper_width")
        builder.Connect(plant.get_state_output_port(gripper), width.get_input_port())
        arm_demux = builder.AddSystem(Demultiplexer([6, 6]))
        arm_demux.set_name("ur5_state_demux")
        builder.Connect(plant.get_state_output_port(ur5), arm_demux.get_input_port())
        obj_pose = builder.AddSystem(BodyPoseSelector(obj_body.index()))
        obj_pose.set_name("object_pose")
        builder.Connect(plant.get_body_poses_output_port(), obj_pose.get_input_port())

        camera_frame = plant.GetFrameByName(spec.camera_frame, ur5)
        sensor, camera_info = add_eye_in_hand_camera(builder, scene_graph, plant, scenario.camera, camera_frame)

        builder.ExportInput(integrator.get_input_port(0), "ur5.velocity_command")
        builder.ExportInput(width_to_state.get_input_port(), "gripper.width_command")
        builder.ExportOutput(arm_demux.get_output_port(0), "ur5.position")
        builder.ExportOutput(plant.get_state_output_port(ur5), "ur5.state")
        builder.ExportOutput(integrator.GetOutputPort("position"), "ur5.position_commanded")
        builder.ExportOutput(width.get_output_port(), "gripper.width")
        builder.ExportOutput(plant.get_state_output_port(gripper), "gripper.state")
        builder.ExportOutput(obj_pose.get_output_port(), "object.pose")
        builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
        visualizer = export_camera_and_visualizer(builder, sensor, scene_graph, meshcat)

        builder.BuildInto(self)
        self.set_name("grasp_station")
        self.plant, self.scene_graph, self.integrator, self.sensor = plant, scene_graph, integrator, sensor
        self.control_plant = control_plant
        self.control_camera_frame = control_camera_frame
        self.control_grasp_frame = control_grasp_frame
        self.ur5_instance, self.gripper_instance = ur5, gripper
        self.object_instance, self.object_body = obj_instance, obj_body
        self.camera_frame = camera_frame
        self.camera_info = camera_info
        self.object_spec = obj
        self.object_label = label
        self.object_size = np.asarray(hi - lo)
        self.object_center = np.asarray(X_W_obj @ (0.5 * (lo + hi)))
        self.X_W_platform_top = X_W_top
        self.X_W_object_initial = X_W_obj
        self.home_q = home_q
        self.meshcat, self.visualizer = meshcat, visualizer

    @staticmethod
    def _filter_self_collisions(plant, scene_graph, instances):
        """The arm and gripper never collide with themselves (only with the world)."""
        bodies = [plant.get_body(b) for inst in instances for b in plant.GetBodyIndices(inst)]
        geometries = GeometrySet()
        for body in bodies:
            geometries.Add(plant.GetCollisionGeometriesForBody(body))
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(geometries))

    robot = "ur5"

    def set_joint_positions(self, root_context, q, width=GRIPPER_MAX_WIDTH):
        """Put the arm at ``q`` (commanded and measured) and the fingers at opening ``width``."""
        q = np.asarray(q, float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError(f"expected 6 finite joint positions, got {q!r}")
        self.integrator.set_position(self.GetMutableSubsystemContext(self.integrator, root_context), q)
        plant_ctx = self.GetMutableSubsystemContext(self.plant, root_context)
        self.plant.SetPositions(plant_ctx, self.ur5_instance, q)
        self.plant.SetVelocities(plant_ctx, self.ur5_instance, np.zeros(6))
        self.plant.SetPositions(plant_ctx, self.gripper_instance, [0.5 * width, 0.5 * width])

    set_initial_state = set_joint_positions  # the name before the station interface was shared

    def camera_pose(self, q) -> RigidTransform:
        """World pose of the webcam frame at arm joint positions ``q``."""
        ctx = self.control_plant.CreateDefaultContext()
        self.control_plant.SetPositions(ctx, np.asarray(q, float))
        return self.control_camera_frame.CalcPoseInWorld(ctx)

    def X_CG(self) -> RigidTransform:
        """Pose of the gripper's grasp-centre frame G in the camera frame C (constant)."""
        ctx = self.control_plant.CreateDefaultContext()
        return self.control_grasp_frame.CalcPose(ctx, self.control_camera_frame)

    def object_pose(self, root_context) -> RigidTransform:
        """World pose of the object body (for success checks only)."""
        return self.GetOutputPort("object.pose").Eval(self.GetMyContextFromRoot(root_context))


def _arm_only_plant():
    """(plant, webcam frame, grasp-centre frame): UR5 with the gripper welded, no finger joints.

    The gripper's finger joints would add positions that CameraDiffIK does not command, so
    the kinematic plant adds the grasp-centre frame to tool0 directly (its offset read from
    the gripper model) instead of the gripper model.
    """
    probe = MultibodyPlant(0.0)
    (g,) = model_parser(probe).AddModels(str(models_dir() / GRIPPER_SDF))
    X_palm_G = probe.GetFrameByName("grasp_center", g).GetFixedPoseInBodyFrame()
    plant = MultibodyPlant(0.0)
    spec = ROBOT_SPECS["ur5"]
    (ur5,) = model_parser(plant).AddModels(str(models_dir() / spec.urdf))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(spec.base_link, ur5), spec.X_WB())
    grasp_frame = plant.AddFrame(FixedOffsetFrame("grasp_center", plant.GetFrameByName("tool0", ur5), X_palm_G, ur5))
    plant.Finalize()
    return plant, plant.GetFrameByName(spec.camera_frame, ur5), grasp_frame


def MakeGraspStation(scenario: Scenario, meshcat=None, params: GraspStationParams | None = None) -> GraspStation:
    """Build the grasp station Diagram for ``scenario`` (see the module docstring for ports).

    The same as ``MakeStation(scenario, meshcat, physics=params or GraspStationParams())``.
    """
    return GraspStation(scenario, meshcat=meshcat, params=params)
