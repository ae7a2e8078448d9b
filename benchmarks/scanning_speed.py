"""Object-observation speed: per-step cost of the servo and of the manipulability system,
and the real-time factor of a whole scan.

    python benchmarks/scanning_speed.py [--steps 2000] [--strategy 3] [--max-duration 30]

1. ``ImageJacobianServo`` discrete update (eqs. 1-5 and the scanning task of eq. 8) at
   seeded joint positions near the home posture (target: < 1 ms);
2. ``ManipulabilityNullSpace`` output evaluation (eqs. 6-7, analytic gradient; the
   finite-difference gradient for comparison) (target: < 1 ms);
3. one whole scan with the label-image feature and the camera at 320x240 (7 Hz label
   renders): wall time and real-time factor.
"""

import argparse
import time

import numpy as np

from av_drake.control.image_jacobian_servo import ImageJacobianServo
from av_drake.motion.manipulability import ManipulabilityNullSpace
from av_drake.object_learning.hand_eye import calibrate_hand_eye
from av_drake.object_learning.loop import ObservationParams, build_observation_diagram, intrinsics, simulate
from av_drake.object_learning.scanning import ScanParams
from av_drake.station import MakeStation, Scenario
from av_drake.station.scenario import CameraParams


def _per_step(fn, qs) -> float:
    fn(qs[0])  # warm-up
    start = time.perf_counter()
    for q in qs:
        fn(q)
    return (time.perf_counter() - start) / len(qs) * 1e3


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--strategy", type=int, choices=(1, 2, 3), default=3)
    parser.add_argument("--max-duration", type=float, default=30.0)
    args = parser.parse_args(argv)

    scenario = Scenario(robot="iiwa", camera=CameraParams(width=320, height=240))
    station = MakeStation(scenario)
    X_WC = calibrate_hand_eye(station, seed=0, num_samples=60).pose()
    plant, frame = station.plant, station.plant.GetFrameByName("object_mount")
    qs = station.home_q + np.random.default_rng(0).uniform(-0.1, 0.1, (args.steps, 7))

    servo = ImageJacobianServo(plant, frame, X_WC, intrinsics(station.camera_info))
    sc = servo.CreateDefaultContext()
    servo.GetInputPort("object_feature").FixValue(sc, [150.0, 110.0, 90.0, 1.0])
    servo.GetInputPort("null_space_velocity").FixValue(sc, np.zeros(7))
    servo.GetInputPort("depth_rotation_rate").FixValue(sc, [0.2, 0.1])

    def servo_step(q):
        servo.GetInputPort("robot_position").FixValue(sc, q)
        servo.EvalUniquePeriodicDiscreteUpdate(sc)

    print(f"ImageJacobianServo update (eq. 8 task): {_per_step(servo_step, qs):.3f} ms/step")
    for gradient in ("analytic", "finite_difference"):
        manip = ManipulabilityNullSpace(plant, frame, gradient=gradient, joint_limit_weighting=True)
        mc = manip.CreateDefaultContext()
        manip.GetInputPort("image_axes").FixValue(mc, [0.0, 1.0, 0.0, 0.18, 0.0, -0.98])
        port = manip.GetOutputPort("joint_velocities")

        def manip_step(q):
            manip.GetInputPort("robot_position").FixValue(mc, q)
            port.Eval(mc)

        print(f"ManipulabilityNullSpace ({gradient} gradient): {_per_step(manip_step, qs):.3f} ms/step")

    obs = build_observation_diagram(scenario, X_WC, ObservationParams(
        strategy=args.strategy, feature="label", scan=ScanParams(max_duration_sec=args.max_duration)))
    start = time.perf_counter()
    record = simulate(obs)
    wall = time.perf_counter() - start
    sim = record.end_time
    print(f"scan (strategy {args.strategy}, label feature, camera 320x240 at {scenario.camera.rate_hz:g} Hz): "
          f"{sim:.1f} s simulated in {wall:.1f} s wall, real-time factor {sim / wall:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
