"""Motion-layer speed: real-time factor of ViewsphereIntegrator + CameraDiffIK.

    python benchmarks/motion_speed.py [--sim-seconds 20] [--camera-hz 7] [--seed 0]

Drives the viewsphere with seeded piecewise-constant velocities (1.5 s segments, up to
5 cm/s per axis, azimuth kept within 0.6 rad of the start) and prints, for each setup,
the wall time, the real-time factor, the share of periods the differential IK solved and
how well the camera stayed on the sphere aimed at its centre:

1. motion only: the two systems closing the loop through a plain joint ``Integrator``
   (arm plant for kinematics only, no geometry, no rendering);
2. motion + station (``MakeStation(Scenario())``), camera not sampled;
3. motion + station with the colour image sampled at ``--camera-hz``.

Both motion systems run at 100 Hz.  The viewsphere is the station's: centred on its
object, through the camera position of its home posture; the arm starts at the exact
aimed view there (``solve_camera_ik``).
"""

import argparse
import time

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Integrator, LogVectorOutput, TrajectorySource
from pydrake.systems.sensors import ImageRgba8U
from pydrake.trajectories import PiecewisePolynomial

from av_drake import paths
from av_drake.motion.camera_diff_ik import CameraDiffIKParams, solve_camera_ik
from av_drake.motion.viewsphere import viewsphere_step
from av_drake.motion.esc_search import add_esc_search
from av_drake.spatial import viewsphere_coordinates, viewsphere_pose
from av_drake.station import MakeStation, Scenario

PERIOD = 0.01
ELEVATION_LIMITS = (np.deg2rad(15.0), np.deg2rad(60.0))


class _ImageSampler(LeafSystem):
    """Evaluates the colour image at a fixed rate, as a vision algorithm would (renders it)."""

    def __init__(self, width, height, period):
        super().__init__()
        self._image = self.DeclareAbstractInputPort(
            "color_image", Value(ImageRgba8U(width, height))
        )
        self.DeclarePeriodicPublishEvent(period, 0.0, self._sample)

    def _sample(self, context):
        self._image.Eval(context)


def velocity_schedule(seed, sim_seconds, start, radius, segment=1.5, speed=0.05, az_band=0.6):
    """Seeded piecewise-constant velocities (times (n+1,), values (2, n+1))."""
    rng = np.random.default_rng(seed)
    az, el = start
    n = int(np.ceil(sim_seconds / segment))
    steps = int(round(segment / PERIOD))
    values = []
    for _ in range(n):
        v = rng.uniform(-speed, speed, size=2)
        predicted = az + steps * PERIOD * v[0] / (radius * np.cos(el))
        if abs(predicted - start[0]) > az_band:
            v[0] = -v[0]
        for _ in range(steps):
            az, el = viewsphere_step(az, el, v, radius, PERIOD, ELEVATION_LIMITS)
        values.append(v)
    values.append(values[-1])
    return np.arange(n + 1) * segment, np.array(values).T


def arm_plant():
    plant = MultibodyPlant(time_step=0.0)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(paths.package_xml()))
    parser.AddModels(str(paths.models_dir() / "ur5" / "ur5.urdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
    plant.Finalize()
    return plant, plant.GetFrameByName("webcam")


def run(setup, sim_seconds, camera_hz, seed):
    """Build and simulate one setup.

    Returns (wall seconds, share of periods solved, max radius error (m), max angle (deg)
    between the optical axis and the direction to the centre), the last two from the
    camera pose at the logged joint positions (every 0.05 s).
    """
    station = MakeStation(Scenario())
    center = station.object_center
    p_home = station.camera_pose(station.home_q).translation()
    az, el, radius = viewsphere_coordinates(p_home, center)
    q0 = solve_camera_ik(
        station.plant, station.camera_frame, viewsphere_pose(center, radius, az, el), station.home_q
    )
    builder = DiagramBuilder()
    times, values = velocity_schedule(seed, sim_seconds, (az, el), radius)
    source = TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, values))
    common = dict(
        center=center,
        radius=radius,
        initial_azimuth=az,
        initial_elevation=el,
        elevation_limits=ELEVATION_LIMITS,
        period_sec=PERIOD,
        diff_ik_params=CameraDiffIKParams(nominal_posture=tuple(q0)),
    )
    if setup == "motion only":
        plant, frame = arm_plant()
        joints = builder.AddSystem(Integrator(plant.num_positions()))
        motion = add_esc_search(
            builder, source, plant=plant, camera_frame=frame, robot_position=joints.get_output_port(),
            joint_velocity_command=joints.get_input_port(), **common)
    else:
        builder.AddSystem(station)
        motion = add_esc_search(
            builder, source, plant=station.control_plant, camera_frame=station.control_camera_frame,
            robot_position=station.GetOutputPort("ur5.position"),
            joint_velocity_command=station.GetInputPort("ur5.velocity_command"), **common)
        if camera_hz:
            camera = station.scenario.camera
            sampler = builder.AddSystem(_ImageSampler(camera.width, camera.height, 1.0 / camera_hz))
            builder.Connect(station.GetOutputPort("camera.color_image"), sampler.get_input_port())
    q_source = (
        joints.get_output_port() if setup == "motion only"
        else station.GetOutputPort("ur5.position")
    )
    q_log = LogVectorOutput(q_source, builder, 0.05)
    status_log = LogVectorOutput(motion.diff_ik.GetOutputPort("status"), builder, PERIOD)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    if setup == "motion only":
        joints.set_integral_value(joints.GetMyContextFromRoot(context), q0)
    else:
        station.set_joint_positions(station.GetMyContextFromRoot(context), q0)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(sim_seconds)
    wall = time.perf_counter() - start
    status = status_log.FindLog(context).data().ravel()
    radius_error, angle = 0.0, 0.0
    for q in q_log.FindLog(context).data().T:
        X = station.camera_pose(q)
        to_center = center - X.translation()
        distance = np.linalg.norm(to_center)
        radius_error = max(radius_error, abs(distance - radius))
        cos = X.rotation().matrix()[:, 2] @ to_center / distance
        angle = max(angle, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return wall, float(np.mean(status == 0)), radius_error, angle


def main():
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--sim-seconds", type=float, default=20.0)
    parser.add_argument("--camera-hz", type=float, default=7.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    setups = (
        ("motion only", None),
        ("motion + station, no camera", None),
        (f"motion + station, camera {args.camera_hz:g} Hz", args.camera_hz),
    )
    for name, camera_hz in setups:
        setup = "motion only" if name == "motion only" else "station"
        wall, solved, radius_error, angle = run(setup, args.sim_seconds, camera_hz, args.seed)
        print(
            f"{name:30s} {args.sim_seconds:g} s simulated: {wall:6.2f} s wall, "
            f"real-time factor {args.sim_seconds / wall:5.1f}x, "
            f"diff IK solved {100 * solved:5.1f}%, "
            f"max radius error {1e3 * radius_error:.2f} mm, max axis error {angle:.3f} deg"
        )


if __name__ == "__main__":
    main()
