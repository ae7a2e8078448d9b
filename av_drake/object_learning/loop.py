"""The observation diagram (Sec. 2): centring at the optimal size, then scanning.

::

    station (iiwa holds the object, fixed camera)
      camera.label_image -> LabelImageFeature          (or ProjectedObjectFeature, no render)
      object_feature, iiwa.position -> ImageJacobianServo(X_WC = hand-eye estimate) -> iiwa.velocity_command
      iiwa.position, image_axes -> ManipulabilityNullSpace -> null_space_velocity   (eq. 6)
      manipulability, rotation_joint_directions -> ScanSupervisor -> depth_rotation_rate  (eq. 8)

The three strategies of Sec. 5.1 differ only in two settings (``STRATEGIES``).  The
servo and the null space use the hand-eye estimate; the true camera pose is used only
by ``ProjectedObjectFeature`` (a stand-in sensor) and to score the view directions.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import VectorLogSink

from av_drake.control.image_jacobian_servo import ImageJacobianServo, ImageJacobianServoParams
from av_drake.diagram_io import release_diagram
from av_drake.motion.manipulability import ManipulabilityNullSpace
from av_drake.object_learning.features import LabelImageFeature, ProjectedObjectFeature
from av_drake.object_learning.scanning import (
    ScanParams,
    ScanSupervisor,
    ViewDirectionEstimate,
    azimuth_elevation,
    circular_range,
    coverage_fraction,
    view_directions,
)
from av_drake.station.objects import mesh_bounds, object_body_name
from av_drake.station.station import MakeStation

#: Sec. 5.1: (manipulability optimised, rotation about the camera ray held fixed).
STRATEGIES = {
    1: {"optimize_manipulability": False, "hold_ray_rotation": True},
    2: {"optimize_manipulability": True, "hold_ray_rotation": True},
    3: {"optimize_manipulability": True, "hold_ray_rotation": False},
}
FEATURES = ("label", "projected")


@dataclass(frozen=True)
class ObservationParams:
    """What one observation run does.

    Attributes
    ----------
    strategy : 1, 2 or 3 (Sec. 5.1) to scan, or None to centre only (Sec. 2.2).
    feature : "label" (label image, rendered at the camera rate) or "projected" (no render).
    size_fraction : the optimal object size as a fraction of the image height
        (size = sqrt of the pixel area).
    manipulability_gain : K_m of eq. (6) for strategies 2 and 3 (and centring).
    joint_limit_weighting : with the optimisation, W_m of eq. (6) also vanishes at the
        joint limits (``ManipulabilityNullSpaceParams.joint_limit_weighting``).
    servo : ImageJacobianServoParams (desired size and hold_ray_rotation are set here).
    scan : ScanParams.
    log_period_sec : sampling of the logged signals.
    """

    strategy: Optional[int] = 3
    feature: str = "label"
    size_fraction: float = 0.4
    manipulability_gain: float = 1.0
    joint_limit_weighting: bool = True
    servo: ImageJacobianServoParams = field(default_factory=ImageJacobianServoParams)
    scan: ScanParams = field(default_factory=ScanParams)
    log_period_sec: float = 0.05

    def __post_init__(self):
        if self.strategy is not None and self.strategy not in STRATEGIES:
            raise ValueError(f"strategy must be 1, 2 or 3 (or None), got {self.strategy!r}")
        if self.feature not in FEATURES:
            raise ValueError(f"feature must be one of {FEATURES}, got {self.feature!r}")
        if not (np.isfinite(self.size_fraction) and 0 < self.size_fraction < 1):
            raise ValueError(f"size_fraction must be in (0, 1), got {self.size_fraction!r}")
        if not (np.isfinite(self.manipulability_gain) and self.manipulability_gain >= 0):
            raise ValueError(f"manipulability_gain must be >= 0, got {self.manipulability_gain!r}")


def intrinsics(camera_info) -> tuple:
    """(fx, fy, cx, cy) of a Drake CameraInfo."""
    return (camera_info.focal_x(), camera_info.focal_y(), camera_info.center_x(), camera_info.center_y())


@dataclass
class ObservationDiagram:
    """The built diagram and handles to its parts."""

    diagram: object
    station: object
    servo: ImageJacobianServo
    manipulability: ManipulabilityNullSpace
    supervisor: Optional[ScanSupervisor]
    feature: object
    q_log: VectorLogSink
    w_log: VectorLogSink
    sigma_log: VectorLogSink
    feature_log: VectorLogSink
    params: ObservationParams


def build_observation_diagram(scenario, X_WC_estimate, params: ObservationParams = ObservationParams(),
                              *, meshcat=None, feature_builder=None) -> ObservationDiagram:
    """Build the observation loop for ``scenario`` (iiwa) with the camera estimate ``X_WC_estimate``.

    ``feature_builder(builder, station)``, when given, adds the system that feeds the servo
    instead of ``params.feature``'s stand-in and returns it (it must have an
    ``object_feature`` output; e.g. the EM segmenter chain of ``learning.py``).
    """
    if scenario.robot != "iiwa":
        raise ValueError(f"object observation needs robot 'iiwa', got {scenario.robot!r}")
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeStation(scenario, meshcat=meshcat))
    plant = station.plant
    grasp_frame = plant.GetFrameByName("object_mount")
    K = intrinsics(station.camera_info)
    strategy = STRATEGIES.get(params.strategy, {"optimize_manipulability": True, "hold_ray_rotation": False})
    desired_size = params.size_fraction * station.camera_info.height()
    servo = builder.AddSystem(ImageJacobianServo(
        plant, grasp_frame, X_WC_estimate, K,
        params=replace(params.servo, desired_size=desired_size,
                       hold_ray_rotation=strategy["hold_ray_rotation"])))
    servo.set_name("image_jacobian_servo")
    gain = params.manipulability_gain if strategy["optimize_manipulability"] else 0.0
    manip = builder.AddSystem(ManipulabilityNullSpace(
        plant, grasp_frame, gain=gain,
        joint_limit_weighting=params.joint_limit_weighting and strategy["optimize_manipulability"]))
    manip.set_name("manipulability_null_space")
    q_port = station.GetOutputPort("iiwa.position")
    if feature_builder is not None:
        feature = feature_builder(builder, station)
    elif params.feature == "label":
        cam = scenario.camera
        feature = builder.AddSystem(LabelImageFeature(width=cam.width, height=cam.height,
                                                      object_label=station.object_label,
                                                      period_sec=1.0 / cam.rate_hz))
        builder.Connect(station.GetOutputPort("camera.label_image"), feature.get_input_port())
    else:
        body = plant.GetBodyByName(object_body_name(station.object_spec))
        lo, hi = mesh_bounds(station.object_spec)
        sides = np.sort(hi - lo)[-2:]
        feature = builder.AddSystem(ProjectedObjectFeature(
            plant, body.body_frame(), 0.5 * (lo + hi), station.camera_pose(station.home_q), K,
            width=scenario.camera.width, height=scenario.camera.height,
            extent=float(np.sqrt(np.prod(sides) * np.pi) / 2.0)))
        builder.Connect(q_port, feature.get_input_port())
    feature.set_name("object_feature")
    builder.Connect(feature.GetOutputPort("object_feature"), servo.GetInputPort("object_feature"))
    builder.Connect(q_port, servo.GetInputPort("robot_position"))
    builder.Connect(q_port, manip.GetInputPort("robot_position"))
    builder.Connect(servo.GetOutputPort("image_axes"), manip.GetInputPort("image_axes"))
    builder.Connect(manip.GetOutputPort("joint_velocities"), servo.GetInputPort("null_space_velocity"))
    builder.Connect(servo.GetOutputPort("joint_velocities"), station.GetInputPort("iiwa.velocity_command"))
    supervisor = None
    if params.strategy is not None:
        supervisor = builder.AddSystem(ScanSupervisor(params=params.scan, q_lower=plant.GetPositionLowerLimits(),
                                                      q_upper=plant.GetPositionUpperLimits()))
        supervisor.set_name("scan_supervisor")
        builder.Connect(q_port, supervisor.GetInputPort("robot_position"))
        builder.Connect(manip.GetOutputPort("manipulability"), supervisor.GetInputPort("manipulability"))
        builder.Connect(manip.GetOutputPort("gradient"), supervisor.GetInputPort("manipulability_gradient"))
        builder.Connect(servo.GetOutputPort("rotation_joint_directions"),
                        supervisor.GetInputPort("rotation_joint_directions"))
        builder.Connect(servo.GetOutputPort("task_singular_value"), supervisor.GetInputPort("task_singular_value"))
        builder.Connect(supervisor.GetOutputPort("depth_rotation_rate"), servo.GetInputPort("depth_rotation_rate"))
        if params.scan.stall_sec > 0:
            view = builder.AddSystem(ViewDirectionEstimate(plant, grasp_frame, X_WC_estimate))
            view.set_name("view_direction_estimate")
            builder.Connect(q_port, view.get_input_port())
            builder.Connect(view.get_output_port(), supervisor.GetInputPort("view_direction"))
    logs = []
    for port, name in ((q_port, "q_log"), (manip.GetOutputPort("manipulability"), "w_log"),
                       (servo.GetOutputPort("task_singular_value"), "sigma_log"),
                       (feature.GetOutputPort("object_feature"), "feature_log")):
        sink = builder.AddSystem(VectorLogSink(port.size(), params.log_period_sec))
        sink.set_name(name)
        builder.Connect(port, sink.get_input_port())
        logs.append(sink)
    diagram = builder.Build()
    diagram.set_name("object_observation")
    return ObservationDiagram(diagram, station, servo, manip, supervisor, feature, *logs, params)


@dataclass
class ScanRecord:
    """What a run logged, and the view directions it reached (from the true kinematics)."""

    times: np.ndarray  # (N,)
    q: np.ndarray  # (N, nq)
    manipulability: np.ndarray  # (N,)
    task_sigma: np.ndarray  # (N,) smallest singular value of the servo's task Jacobian
    feature: np.ndarray  # (N, 4)
    events: np.ndarray  # (4,) reversals u, v, joint-limit hits, singularity hits
    end_time: float
    directions: np.ndarray  # (M, 3) view directions from the scan's start on
    scan_start: float

    def summary(self, strategy) -> dict:
        az, el = azimuth_elevation(self.directions)
        scanning = self.times >= self.scan_start
        return {
            "strategy": strategy,
            "coverage_fraction": coverage_fraction(self.directions),
            "azimuth_range_deg": float(np.degrees(circular_range(az))),
            "elevation_range_deg": float(np.degrees(np.ptp(el))) if el.size else 0.0,
            "min_manipulability": float(np.min(self.manipulability[scanning])) if scanning.any() else float("nan"),
            "joint_limit_hits": int(self.events[2]),
            "singularity_hits": int(self.events[3]),
            "reversals": [int(self.events[0]), int(self.events[1])],
            "duration_sec": float(self.end_time - self.scan_start),
        }


def simulate(obs: ObservationDiagram, *, duration_sec: Optional[float] = None, initial_q=None,
             on_publish=None, release: bool = False) -> ScanRecord:
    """Run the diagram until the scan ends (or ``duration_sec``); return its record.

    ``on_publish(diagram_context)`` is called every ``log_period_sec`` when given (e.g. to
    save camera images). ``release``: once the record is taken, let Python free the diagram
    with its last reference (:func:`~av_drake.diagram_io.release_diagram`: the scans of a
    batch do not pile up); keep no system of ``obs`` past it then.
    """
    diagram, station = obs.diagram, obs.station
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    if initial_q is not None:
        station.set_joint_positions(station.GetMyMutableContextFromRoot(context), initial_q)
    p = obs.params
    end = duration_sec if duration_sec is not None else (
        p.scan.start_sec + p.scan.max_duration_sec + 1.0 if p.strategy is not None else 5.0)
    if obs.supervisor is not None:
        done = obs.supervisor.GetOutputPort("done")
        sup = obs.supervisor

        def monitor(root):
            if done.Eval(sup.GetMyContextFromRoot(root))[0] > 0.5:
                return EventStatus.ReachedTermination(sup, "scan done")
            return EventStatus.Succeeded()

        simulator.set_monitor(monitor)
    if on_publish is None:
        simulator.AdvanceTo(end)
    else:
        t = 0.0
        while t < end - 1e-9:
            t = min(end, t + p.log_period_sec)
            status = simulator.AdvanceTo(t)
            on_publish(context)
            if status.reason() == status.ReturnReason.kReachedTerminationCondition:
                break
    record = _record(obs, context)
    if release:
        release_diagram(diagram)
    return record


def _record(obs: ObservationDiagram, context) -> ScanRecord:
    station = obs.station
    q_log = obs.q_log.FindLog(context)
    times, q = q_log.sample_times(), q_log.data().T
    w = obs.w_log.FindLog(context).data()[0]
    sigma = obs.sigma_log.FindLog(context).data()[0]
    feature = obs.feature_log.FindLog(context).data().T
    n = min(len(times), len(w), len(feature), len(sigma))
    times, q, w, feature, sigma = times[:n], q[:n], w[:n], feature[:n], sigma[:n]
    events = np.zeros(4)
    start = obs.params.scan.start_sec if obs.supervisor is not None else 0.0
    if obs.supervisor is not None:
        events = obs.supervisor.GetOutputPort("events").Eval(obs.supervisor.GetMyContextFromRoot(context)).copy()
    plant = station.plant
    body = plant.GetBodyByName(object_body_name(station.object_spec))
    lo, hi = mesh_bounds(station.object_spec)
    pc = plant.CreateDefaultContext()
    R, p = [], []
    for qk in q[times >= start]:
        plant.SetPositions(pc, qk)
        X = body.body_frame().CalcPoseInWorld(pc)
        R.append(X.rotation().matrix())
        p.append(X @ (0.5 * (lo + hi)))
    X_WC = station.camera_pose(station.home_q)  # the truth, for scoring only
    directions = (view_directions(np.asarray(R), np.asarray(p), X_WC.translation(), X_WC.rotation().matrix())
                  if R else np.zeros((0, 3)))
    return ScanRecord(times=times, q=q, manipulability=w, task_sigma=sigma, feature=feature, events=events,
                      end_time=float(context.get_time()), directions=directions, scan_start=start)
