"""The simulated world: an arm, a table, a rotating platform, an object, a camera.

``MakeStation(scenario)`` returns a :class:`Station`, a named Drake Diagram.

The arm is *kinematic*: a discrete integrator turns the joint-velocity command
into joint positions (clamped to the velocity and position limits of the model),
and SceneGraph poses the geometry from those positions.  Active vision needs
where the camera is, not arm dynamics, and this runs about ten times faster
than real time with the camera on.  Everything except the arm is welded, so the
plant's positions are exactly the arm's joint positions.

.. pydrake_system::

    name: Station
    input_ports:
    - <robot>.velocity_command
    output_ports:
    - <robot>.position
    - <robot>.state
    - camera.color_image
    - camera.depth_image
    - camera.label_image
    - camera.body_pose_in_world
    - query_object

``<robot>`` is ``ur5`` or ``iiwa``.  With the UR5 the camera is the wrist webcam
(eye-in-hand); with the iiwa (object learning) the object is held in the hand
and the camera is a fixed external one looking at the hand; ``camera_right`` is the
second camera of that stereo pair (``scenario.stereo_baseline_m`` along the camera's +x),
whose ports ``camera_right.color_image``, ``camera_right.depth_image`` and
``camera_right.label_image`` the iiwa station exports in addition to those above. With
auto exposure (the UR5's default, ``scenario.camera.auto_exposure``) ``camera.color_image`` comes from an
:class:`~av_drake.station.exposure.AutoExposure` (``auto_exposure``), also exporting ``camera.exposure``.
The held object sits at a grasp pose drawn with ``scenario.seed``
(``scenario.held_grasp``; :func:`held_grasp_pose`).

Images are rendered when a consumer evaluates a camera port (RgbdSensor caches them per
state): the camera's rate is its consumer's (the UR5 loops' ``loop_hz``, which
``camera.rate_hz`` must equal; it sets the auto exposure's period), unused images cost nothing.
"""

import dataclasses as dc

import numpy as np
from pydrake.geometry import (ClippingRange, ColorRenderCamera, DepthRange, DepthRenderCamera,
                              MakeRenderEngineVtk, RenderCameraCore, RenderEngineVtkParams, SceneGraph)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from av_drake._checks import check_period
from av_drake.paths import models_dir, package_xml
from av_drake.spatial import look_at
from av_drake.station.cells import (  # noqa: F401  (re-exported: the station's geometry)
    BACKDROP_XYZ,
    GRASP_PLATFORM_XY,
    GRASP_ROBOT_SPECS,
    PLATFORM_DISC_HEIGHT,
    PLATFORM_RADIUS,
    PLATFORM_RISER_HEIGHT,
    PLATFORM_TOP_Z,
    PLATFORM_XY,
    ROBOT_SPECS,
    UR5_CEILING_XYZ,
    RobotSpec,
    riser_sdf,
)
from av_drake.station.exposure import EXPOSURE_STOPS, AutoExposure, renderer_name
from av_drake.station.lighting import lighting_parameters
from av_drake.station.objects import ObjectSpec, load_object_set, mesh_bounds, object_sdf
from av_drake.station.occluder import place_occluder
from av_drake.station.scenario import Scenario, validate_scenario

# Fixed camera for the iiwa station, looking at the hand from the front.
_EXTERNAL_CAMERA_OFFSET = np.array([0.55, 0.0, 0.10])


def make_render_camera(camera, *, renderer="vtk"):
    """(ColorRenderCamera, DepthRenderCamera) for ``scenario.camera`` parameters."""
    info = CameraInfo(width=camera.width, height=camera.height,
                      fov_y=np.deg2rad(camera.fov_y_deg))
    near, far = camera.depth_range
    core = RenderCameraCore(renderer, info, ClippingRange(0.5 * near, 2.0 * far), RigidTransform())
    return ColorRenderCamera(core, False), DepthRenderCamera(core, DepthRange(near, far))


class JointVelocityIntegrator(LeafSystem):
    """Kinematic arm: integrates a joint-velocity command within the model's limits.

    .. pydrake_system::

        name: JointVelocityIntegrator
        input_ports:
        - velocity_command
        output_ports:
        - position
        - state

    Each period the command is clamped to the velocity limits, integrated, and the
    result clamped to the position limits; the velocity actually applied is kept
    in the state (``state`` = [q, v_applied]).  A non-finite command is treated as
    zero so nothing upstream can push NaN into the world.
    """

    def __init__(self, *, q0, q_lower, q_upper, v_limit, period_sec):
        super().__init__()
        q0 = np.asarray(q0, float)
        n = q0.size
        self._lo = np.asarray(q_lower, float)
        self._hi = np.asarray(q_upper, float)
        self._vmax = np.abs(np.asarray(v_limit, float))
        if not (self._lo.size == self._hi.size == self._vmax.size == n):
            raise ValueError("JointVelocityIntegrator: limits must match q0's size")
        period_sec = check_period(period_sec)
        self._n = n
        self._dt = float(period_sec)
        self._command = self.DeclareVectorInputPort(name="velocity_command", size=n)
        state = self.DeclareDiscreteState(np.concatenate([np.clip(q0, self._lo, self._hi), np.zeros(n)]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareVectorOutputPort("position", n, self._calc_position,
                                     prerequisites_of_calc={self.discrete_state_ticket(state)})
        self.DeclareStateOutputPort("state", state)

    def _update(self, context, discrete_state):
        x = context.get_discrete_state_vector().get_value()
        v = self._command.Eval(context) if self._command.HasValue(context) else np.zeros(self._n)
        v = np.where(np.isfinite(v), v, 0.0)
        v = np.clip(v, -self._vmax, self._vmax)
        q = np.clip(x[: self._n] + v * self._dt, self._lo, self._hi)
        discrete_state.get_mutable_vector().set_value(np.concatenate([q, (q - x[: self._n]) / self._dt]))

    def _calc_position(self, context, output):
        output.SetFromVector(context.get_discrete_state_vector().get_value()[: self._n])

    def set_position(self, context, q):
        """Set the joint positions held in this system's ``context``."""
        q = np.asarray(q, float)
        if q.shape != (self._n,):
            raise ValueError(f"expected {self._n} joint positions, got shape {q.shape}")
        context.SetDiscreteState(np.concatenate([np.clip(q, self._lo, self._hi), np.zeros(self._n)]))


@dc.dataclass
class SceneInfo:
    """What building the scene found out (poses, object geometry)."""

    robot_instance: object
    object_spec: ObjectSpec
    X_W_platform_top: RigidTransform
    object_center_W: object  # (3,) centre of the object's bounding box in the world (None: held)
    object_size: np.ndarray  # extent of its bounding box (3,)
    X_mount_center: object = None  # held object: its centre's pose in the mount frame
    occluder: object = None  # (xyz, clearance m) of the occluder (place_occluder's); None: no occluder


def model_parser(plant):
    """A Parser for ``plant`` that knows our models' package (``package://av_models/``)."""
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(package_xml()))
    return parser


def make_scene_graph(builder, lighting: str, exposure: float = 1.0, *, exposure_stops=(0,)) -> SceneGraph:
    """Add a SceneGraph with headless VTK renderers lit by the ``lighting`` preset scaled by ``exposure``
    (:func:`~av_drake.station.lighting.lighting_parameters`): one per stop of ``exposure_stops``, lit
    ``2 ** stop`` times as bright, named by :func:`~av_drake.station.exposure.renderer_name` (0: ``"vtk"``)."""
    scene_graph = builder.AddSystem(SceneGraph())
    scene_graph.set_name("scene_graph")
    for stop in exposure_stops:
        lights = lighting_parameters(lighting, exposure * 2.0 ** stop)
        scene_graph.AddRenderer(renderer_name(stop), MakeRenderEngineVtk(RenderEngineVtkParams(lights=lights)))
    return scene_graph


def add_table(plant, parser) -> None:
    """Weld the table at the world origin."""
    (table,) = parser.AddModels(str(models_dir() / "scene" / "table.sdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("__model__", table), RigidTransform())


def add_platform(plant, parser, *, platform_yaw_deg: float, xy=PLATFORM_XY, riser_height=PLATFORM_RISER_HEIGHT):
    """Weld the turntable at ``xy`` on a riser of ``riser_height`` (m; 0 = on the table top),
    turned by ``platform_yaw_deg``; returns (its instance, X_W_top)."""
    world = plant.world_frame()
    if riser_height > 0:
        (riser,) = parser.AddModelsFromString(riser_sdf(riser_height), "sdf")
        plant.WeldFrames(world, plant.GetFrameByName("__model__", riser), RigidTransform([xy[0], xy[1], 0.0]))
    (platform,) = parser.AddModels(str(models_dir() / "scene" / "platform.sdf"))
    X_W_platform = RigidTransform(RotationMatrix.MakeZRotation(np.deg2rad(platform_yaw_deg)),
                                  [xy[0], xy[1], float(riser_height)])
    plant.WeldFrames(world, plant.GetFrameByName("__model__", platform), X_W_platform)
    return platform, X_W_platform @ plant.GetFrameByName("platform_top", platform).GetFixedPoseInBodyFrame()


def add_grasp_platform(plant, parser, *, platform_yaw_deg: float):
    """The grasping cell's turntable: :func:`add_platform` at GRASP_PLATFORM_XY, no riser."""
    return add_platform(plant, parser, platform_yaw_deg=platform_yaw_deg, xy=GRASP_PLATFORM_XY, riser_height=0.0)


def home_positions(scenario: Scenario, nq: int, *, specs=None) -> np.ndarray:
    """The arm's initial joint positions: ``scenario.initial_q`` or the robot's home posture
    (in ``specs``, default ROBOT_SPECS)."""
    specs = ROBOT_SPECS if specs is None else specs
    home_q = np.asarray(scenario.initial_q if scenario.initial_q else specs[scenario.robot].home_q, float)
    if home_q.shape != (nq,):
        raise ValueError(f"scenario field initial_q must have {nq} values for robot "
                         f"{scenario.robot!r}, got {home_q.size}")
    return home_q


def grasp_home_positions(scenario: Scenario, nq: int) -> np.ndarray:
    """:func:`home_positions` of the grasping cell (GRASP_ROBOT_SPECS)."""
    return home_positions(scenario, nq, specs=GRASP_ROBOT_SPECS)


def add_arm_integrator(builder, plant, home_q, *, period_sec, name) -> "JointVelocityIntegrator":
    """A JointVelocityIntegrator within the limits of the arm-only ``plant``, named ``name``."""
    integrator = builder.AddSystem(JointVelocityIntegrator(
        q0=home_q, q_lower=plant.GetPositionLowerLimits(), q_upper=plant.GetPositionUpperLimits(),
        v_limit=plant.GetVelocityUpperLimits(), period_sec=period_sec))
    integrator.set_name(name)
    return integrator


def add_camera(builder, scene_graph, camera, *, parent_id, X_PB, name="camera"):
    """An RgbdSensor named ``name`` at ``X_PB`` on frame ``parent_id``; returns (sensor, CameraInfo)."""
    color_cam, depth_cam = make_render_camera(camera)
    sensor = builder.AddSystem(RgbdSensor(parent_id=parent_id, X_PB=X_PB,
                                          color_camera=color_cam, depth_camera=depth_cam))
    sensor.set_name(name)
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return sensor, color_cam.core().intrinsics()


def add_auto_exposure(builder, scene_graph, camera, *, parent_id, X_PB, name="camera", stop0=None) -> AutoExposure:
    """An AutoExposure (``<name>_auto_exposure``) over one colour camera per stop of EXPOSURE_STOPS at
    ``X_PB`` on ``parent_id`` (the engines: ``make_scene_graph``'s ``exposure_stops``); ``stop0``, the
    station's RgbdSensor of ``camera`` there (stop 0's engine), serves stop 0 without a sensor of its own."""
    auto = builder.AddSystem(AutoExposure(period_sec=1.0 / camera.rate_hz, width=camera.width, height=camera.height))
    auto.set_name(f"{name}_auto_exposure")
    for i, stop in enumerate(auto.stops):
        sensor = stop0 if stop == 0 else None
        if sensor is None:
            color_cam, depth_cam = make_render_camera(camera, renderer=renderer_name(stop))
            sensor = builder.AddSystem(RgbdSensor(parent_id=parent_id, X_PB=X_PB, color_camera=color_cam,
                                                  depth_camera=depth_cam))
            sensor.set_name(f"{name}_ev{stop:+d}")
            builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        builder.Connect(sensor.color_image_output_port(), auto.get_input_port(i))
    return auto


def add_eye_in_hand_camera(builder, scene_graph, plant, camera, camera_frame):
    """:func:`add_camera` on a plant frame (the wrist webcam)."""
    return add_camera(builder, scene_graph, camera, **_frame_mount(plant, camera_frame))


def _frame_mount(plant, frame) -> dict:
    return dict(parent_id=plant.GetBodyFrameIdOrThrow(frame.body().index()), X_PB=frame.GetFixedPoseInBodyFrame())


def model_render_labels(plant, scene_graph, instance) -> tuple:
    """The render label values (ints) of every visual geometry of a model instance."""
    inspector = scene_graph.model_inspector()
    labels = set()
    for body_index in plant.GetBodyIndices(instance):
        for gid in plant.GetVisualGeometriesForBody(plant.get_body(body_index)):
            props = inspector.GetPerceptionProperties(gid)
            if props is not None and props.HasProperty("label", "id"):
                labels.add(int(props.GetProperty("label", "id")))
    return tuple(sorted(labels))


def add_scene(plant: MultibodyPlant, scene_graph: SceneGraph, scenario: Scenario, *,
              with_robot=True) -> SceneInfo:
    """Add table, platform, object, optional occluder (and the robot) to ``plant``.

    The plant must already be registered with ``scene_graph``; it is not finalized.
    """
    parser = model_parser(plant)
    world = plant.world_frame()
    spec = ROBOT_SPECS[scenario.robot]
    robot = None
    if with_robot:
        (robot,) = parser.AddModels(str(models_dir() / spec.urdf))
        plant.WeldFrames(world, plant.GetFrameByName(spec.base_link, robot), spec.X_WB())
        if spec.base_mount:
            (mount,) = parser.AddModels(str(models_dir() / spec.base_mount))
            plant.WeldFrames(world, plant.GetFrameByName("__model__", mount), RigidTransform(spec.X_WB().translation()))
    add_table(plant, parser)

    object_set = load_object_set(scenario.object_set_path())
    obj = object_set.get(scenario.object) if scenario.object else object_set.objects[0]
    lo, hi = mesh_bounds(obj)
    (obj_instance,) = parser.AddModelsFromString(object_sdf(obj), "sdf")
    obj_frame = plant.GetFrameByName("__model__", obj_instance)
    X_mount_center = None
    if spec.object_mount and with_robot:
        # Held object: its bounding-box centre at the seeded grasp pose in the mount frame.
        center_O = 0.5 * (lo + hi)
        X_mount_center = held_grasp_pose(scenario.held_grasp, scenario.seed)
        plant.WeldFrames(plant.GetFrameByName(spec.object_mount, robot), obj_frame,
                         X_mount_center @ RigidTransform(-center_O))
        X_W_top = RigidTransform()
    else:
        platform, X_W_top = add_platform(plant, parser, platform_yaw_deg=scenario.platform_angle_deg)
        plant.WeldFrames(plant.GetFrameByName("platform_top", platform), obj_frame, RigidTransform())
    if scenario.backdrop:
        (wall,) = parser.AddModels(str(models_dir() / "scene" / "backdrop" / "backdrop.sdf"))
        plant.WeldFrames(world, plant.GetFrameByName("__model__", wall), RigidTransform(BACKDROP_XYZ))
    occ, placed = scenario.occluder, None
    if occ.enabled:  # on the platform it stands clear of the object (station/occluder.py)
        placed = ((list(occ.xyz), None) if spec.object_mount and with_robot
                  else place_occluder(occ, obj, X_W_top, scenario.platform_angle_deg))
        (occ_instance,) = parser.AddModels(str(models_dir() / "scene" / f"occluder_{occ.shape}.sdf"))
        plant.WeldFrames(world, plant.GetFrameByName("__model__", occ_instance),
                         RigidTransform(RotationMatrix.MakeZRotation(np.deg2rad(occ.yaw_deg)), placed[0]))
    center = None if (spec.object_mount and with_robot) else np.asarray(X_W_top @ (0.5 * (lo + hi)))
    return SceneInfo(robot_instance=robot, object_spec=obj, X_W_platform_top=X_W_top,
                     object_center_W=center, object_size=np.asarray(hi - lo),
                     X_mount_center=X_mount_center, occluder=placed)


def held_grasp_pose(params, seed: int) -> RigidTransform:
    """Pose (in the hand's mount frame) of a held object's bounding-box centre, drawn with ``seed``."""
    rng = np.random.default_rng([int(seed), 11])
    offset = rng.uniform(-1.0, 1.0, 3) * params.max_offset_m
    tilt = np.deg2rad(params.max_tilt_deg) * rng.uniform(-1.0, 1.0, 2)
    yaw = np.deg2rad(params.max_yaw_deg) * rng.uniform(-1.0, 1.0)
    R = RotationMatrix.MakeZRotation(yaw) @ RotationMatrix.MakeYRotation(tilt[1]) @ RotationMatrix.MakeXRotation(tilt[0])
    return RigidTransform(R, offset)


def object_label(plant, scene_graph, instance, name) -> int:
    """The one render label of the object's model instance (RuntimeError if not exactly one)."""
    labels = model_render_labels(plant, scene_graph, instance)
    if len(labels) != 1:
        raise RuntimeError(f"object {name!r} has render labels {labels}, expected one")
    return labels[0]


def export_camera_and_visualizer(builder, sensor, scene_graph, meshcat, auto_exposure=None):
    """Export the camera's and SceneGraph's ports; add a MeshcatVisualizer if ``meshcat``.
    With ``auto_exposure`` (an AutoExposure), ``camera.color_image`` is its image and
    ``camera.exposure`` its exposure.

    Returns the visualizer, or None.
    """
    if auto_exposure is None:
        builder.ExportOutput(sensor.color_image_output_port(), "camera.color_image")
    else:
        builder.ExportOutput(auto_exposure.GetOutputPort("color_image"), "camera.color_image")
        builder.ExportOutput(auto_exposure.GetOutputPort("exposure"), "camera.exposure")
    builder.ExportOutput(sensor.depth_image_32F_output_port(), "camera.depth_image")
    builder.ExportOutput(sensor.label_image_output_port(), "camera.label_image")
    builder.ExportOutput(sensor.body_pose_in_world_output_port(), "camera.body_pose_in_world")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    if meshcat is None:
        return None
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role

    return MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration))


class Station(Diagram):
    """The diagram ``MakeStation`` builds, with handles a user needs.

    Attributes
    ----------
    scenario : the validated Scenario.
    plant : the MultibodyPlant used for geometry and kinematics (its positions are
        the arm's joints; it is not simulated, the integrator drives it).
    scene_graph, integrator : the SceneGraph and the JointVelocityIntegrator.
    robot_instance : the arm's model instance.
    camera_frame : the plant frame the camera is attached to.
    camera_info : the camera intrinsics (CameraInfo).
    object_spec : the ObjectSpec of the object in the scene.
    object_label : the value of the object's pixels in ``camera.label_image``.
    object_center : (3,) world centre of the object's bounding box (the viewsphere centre).
    home_q : (nq,) the initial joint positions.
    sensor_right : the stereo pair's right RgbdSensor (iiwa), else None.
    X_mount_object_center : the held object's centre pose in the mount frame (iiwa), else None.
    visualizer : the MeshcatVisualizer when built with ``meshcat``, else None.
    auto_exposure : the camera's AutoExposure (the UR5's unless ``camera.auto_exposure`` is false), else None.
    """

    def __init__(self, scenario: Scenario, meshcat=None):
        super().__init__()
        validate_scenario(scenario)
        self.scenario = scenario
        self.auto_exposure = None
        spec = ROBOT_SPECS[scenario.robot]
        builder = DiagramBuilder()
        if scenario.camera.auto_exposure and not spec.camera_frame:
            raise ValueError(f"scenario field camera.auto_exposure: only an eye-in-hand camera has it, "
                             f"not the fixed stereo pair of robot {scenario.robot!r}")
        auto_exposure = bool(spec.camera_frame) if scenario.camera.auto_exposure is None else scenario.camera.auto_exposure
        scene_graph = make_scene_graph(builder, scenario.lighting, exposure_stops=EXPOSURE_STOPS if auto_exposure else (0,))
        plant = MultibodyPlant(0.0)
        plant.set_name("plant")
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        info = add_scene(plant, scene_graph, scenario)
        plant.Finalize()
        label = object_label(plant, scene_graph, plant.GetModelInstanceByName(info.object_spec.name),
                             info.object_spec.name)

        robot = scenario.robot
        home_q = home_positions(scenario, plant.num_positions())
        integrator = add_arm_integrator(builder, plant, home_q, period_sec=scenario.time_step,
                                        name=f"{robot}_integrator")
        to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(plant))
        to_pose.set_name("position_to_geometry_pose")
        builder.Connect(integrator.get_output_port(0), to_pose.get_input_port())
        builder.Connect(to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))

        if info.object_center_W is None:
            # Held object: its centre is the hand's mount frame at the home posture.
            ctx = plant.CreateDefaultContext()
            plant.SetPositions(ctx, home_q)
            mount = plant.GetFrameByName(spec.object_mount, info.robot_instance)
            info.object_center_W = mount.CalcPoseInWorld(ctx).translation()
        if spec.camera_frame:
            camera_frame = plant.GetFrameByName(spec.camera_frame, info.robot_instance)
            sensor, camera_info = add_eye_in_hand_camera(builder, scene_graph, plant, scenario.camera,
                                                         camera_frame)
            X_PB = None
            if auto_exposure:
                self.auto_exposure = add_auto_exposure(builder, scene_graph, scenario.camera, stop0=sensor,
                                                       **_frame_mount(plant, camera_frame))
        else:
            camera_frame = plant.world_frame()
            target = info.object_center_W
            X_PB = look_at(target + _EXTERNAL_CAMERA_OFFSET, target)
            sensor, camera_info = add_camera(builder, scene_graph, scenario.camera,
                                             parent_id=scene_graph.world_frame_id(), X_PB=X_PB)

        sensor_right = None
        if not spec.camera_frame:
            # Fixed stereo pair: the right camera is the left one moved along +x_C.
            sensor_right, _ = add_camera(
                builder, scene_graph, scenario.camera, parent_id=scene_graph.world_frame_id(),
                X_PB=X_PB @ RigidTransform([scenario.stereo_baseline_m, 0.0, 0.0]), name="camera_right")
            builder.ExportOutput(sensor_right.color_image_output_port(), "camera_right.color_image")
            builder.ExportOutput(sensor_right.depth_image_32F_output_port(), "camera_right.depth_image")
            builder.ExportOutput(sensor_right.label_image_output_port(), "camera_right.label_image")

        builder.ExportInput(integrator.get_input_port(0), f"{robot}.velocity_command")
        builder.ExportOutput(integrator.GetOutputPort("position"), f"{robot}.position")
        builder.ExportOutput(integrator.GetOutputPort("state"), f"{robot}.state")
        visualizer = export_camera_and_visualizer(builder, sensor, scene_graph, meshcat, self.auto_exposure)

        builder.BuildInto(self)
        self.set_name("station")
        self.plant = plant
        self.scene_graph = scene_graph
        self.integrator = integrator
        self.sensor = sensor
        self.sensor_right = sensor_right
        self.X_mount_object_center = info.X_mount_center
        self.robot_instance = info.robot_instance
        self.camera_frame = camera_frame
        self._X_W_fixed_camera = X_PB
        self.camera_info = camera_info
        self.object_spec = info.object_spec
        self.object_label = label
        self.object_center = info.object_center_W
        self.object_size = info.object_size
        self.X_W_platform_top = info.X_W_platform_top
        self.occluder_xyz, self.occluder_clearance = info.occluder or (None, None)  # m; None: no occluder
        self.home_q = home_q
        self.meshcat = meshcat
        self.visualizer = visualizer

    @property
    def robot(self) -> str:
        """The arm's name, the prefix of its ports (``<robot>.position``, ...)."""
        return self.scenario.robot

    @property
    def control_plant(self):
        """The arm-only kinematic plant for CameraDiffIK (here the station's own plant)."""
        return self.plant

    @property
    def control_camera_frame(self):
        """The camera frame in ``control_plant``."""
        return self.camera_frame

    def set_joint_positions(self, root_context, q):
        """Set the arm's joint positions in a context of this diagram."""
        self.integrator.set_position(self.GetMutableSubsystemContext(self.integrator, root_context), q)

    def camera_pose(self, q) -> RigidTransform:
        """World pose of the camera (sensor) frame at joint positions ``q``."""
        if self._X_W_fixed_camera is not None:
            return self._X_W_fixed_camera
        ctx = self.plant.CreateDefaultContext()
        self.plant.SetPositions(ctx, np.asarray(q, float))
        return self.camera_frame.CalcPoseInWorld(ctx)


def MakeStation(scenario: Scenario, meshcat=None, *, physics=None):
    """Build the station Diagram for ``scenario`` (see the module docstring for ports).

    ``physics=None``: the kinematic :class:`Station` (UR5 viewsphere or iiwa, by
    ``scenario.robot``). ``physics=GraspStationParams(...)``: the
    :class:`~av_drake.station.grasp_station.GraspStation` (UR5, gripper, free object). Both
    share the interface a loop needs: ``robot``, ``control_plant``, ``control_camera_frame``,
    ``camera_info``, ``object_center``, ``home_q``, ``set_joint_positions(context, q)``,
    ``camera_pose(q)``, ``visualizer``.
    """
    if physics is not None:
        from av_drake.station.grasp_station import GraspStation

        return GraspStation(scenario, meshcat=meshcat, params=physics)
    return Station(scenario, meshcat=meshcat)
