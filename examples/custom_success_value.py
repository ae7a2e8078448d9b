"""Your own success value as the NN-ESC's black box: a LeafSystem from image to one number.

The NN-ESC needs no model of the task, only a number per image that is higher where the
view is better. This example writes one in a few lines, ``SaturatedShare`` (the share of the
image's pixels with a saturated colour: how much of an object's printed artwork is in view,
a stand-in for any vision algorithm's confidence), and wires it into the same search the
recognition loop uses: station (UR5, eye-in-hand camera) -> success value -> objective
(eq. 14: f_g + workspace barrier + time barrier) -> NN-ESC -> viewsphere -> camera diff IK.

    python examples/custom_success_value.py --object tea_box --platform-angle 60 --duration 15 \\
        [--objects my_set.yaml] [--seed 3] [--out runs/custom]

It prints the success value at the start and the best one seen, where the camera went, and
writes ``diagram.dot`` (+ ``.svg`` with graphviz) and ``trajectory.csv`` into ``--out``.
Replace ``saturated_share`` with your own algorithm (a detector's score, a grasp quality, a
depth image's coverage, ...); keep it one number, higher is better, and scale it
so that the NN-ESC's hysteresis width delta_1 (0.08 by default) is a few of its noise
standard deviations (docs/recognition_studies.md, "The recognizer's noise").
"""

import argparse
import math
import sys
from pathlib import Path

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink
from pydrake.systems.sensors import ImageRgba8U

from av_drake.control.nn_esc import NnEsc, NnEscParams
from av_drake.control.objective import ObjectiveParams, barrier_for_nn_esc
from av_drake.diagram_io import write_graphviz
from av_drake.experiment_common import (
    command_errors, make_out_dir, objective_factory, resolve_object_set)
from av_drake.motion.esc_search import add_esc_search, initial_heading
from av_drake.paths import builtin_object_set
from av_drake.spatial import viewsphere_coordinates
from av_drake.station import MakeStation, Scenario, validate_scenario

RATE_HZ = 7.0  # the paper's recognition loop rate
RADIUS = 0.35
SPEED = 0.02  # the paper's U


class SaturatedShare(LeafSystem):
    """Success value: the share of the image's pixels with HSV saturation above 0.5 and value above
    0.2, sampled at ``rate_hz`` (discrete state, so the NN-ESC sees one value per image).

    The state starts at NaN, "no image yet": the update at t = 0 and the NN-ESC's run at the
    same instant, and Drake computes both from the state before it, so the NN-ESC's first
    sample is this initial value. NaN is skipped (the NN-ESC and the objective ignore a
    non-finite sample), where a 0 would start the search from a made-up value. Keep it so
    in your own system: its output lags the image by one period, like a real camera's."""

    def __init__(self, rate_hz: float = RATE_HZ):
        super().__init__()
        self._image = self.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U()))
        self._state = self.DeclareDiscreteState(np.array([np.nan]))  # no image yet (see above)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, 0.0, self._update)
        self.DeclareStateOutputPort("success", self._state)

    def _update(self, context, state):
        rgb = np.asarray(self._image.Eval(context).data)[:, :, :3]
        state.get_mutable_vector(self._state).SetAtIndex(0, saturated_share(rgb))


def saturated_share(rgb) -> float:
    """The share of the pixels of an (H, W, 3) uint8 RGB image with HSV saturation > 0.5 and value > 0.2."""
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2HSV)
    return float(((hsv[:, :, 1] > 127) & (hsv[:, :, 2] > 51)).mean())


def build(scenario: Scenario, seed: int, make_success=SaturatedShare):
    """The diagram, its station and the success system (angles of the search in rad).
    ``make_success()``: your success value, a LeafSystem with an ImageRgba8U input
    ``color_image`` and a 1-vector output ``success`` (as ``SaturatedShare``)."""
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeStation(scenario))
    success = builder.AddNamedSystem("success_value", make_success())
    builder.Connect(station.GetOutputPort("camera.color_image"), success.GetInputPort("color_image"))
    period = 1.0 / RATE_HZ
    nn_params = NnEscParams.recognition()
    nn_esc = NnEsc(nn_params, period_sec=period)
    nn_esc.set_name("nn_esc")
    # The workspace barrier derived from the NN-ESC's own widths and speed (eq. 15).
    objective = ObjectiveParams(barrier=barrier_for_nn_esc(nn_params, period, SPEED))
    robot = station.robot
    search = add_esc_search(
        builder, nn_esc, plant=station.control_plant, camera_frame=station.control_camera_frame,
        robot_position=station.GetOutputPort(f"{robot}.position"),
        joint_velocity_command=station.GetInputPort(f"{robot}.velocity_command"),
        center=station.object_center, radius=RADIUS, initial_azimuth=math.pi, initial_elevation=math.radians(45),
        elevation_limits=(math.radians(5), math.radians(80)), azimuth_half_range=math.radians(170),
        make_objective=objective_factory(objective, period), heading=initial_heading(seed),
        period_sec=0.05, q_guess=station.home_q, clamp_inset=SPEED * 0.05)
    builder.Connect(success.GetOutputPort("success"), search.objective.GetInputPort("f_g"))
    log = builder.AddSystem(VectorLogSink(1, publish_period=period))
    builder.Connect(success.GetOutputPort("success"), log.get_input_port())
    pose_log = builder.AddSystem(VectorLogSink(3, publish_period=period))

    camera = builder.AddSystem(_CameraPosition())
    builder.Connect(station.GetOutputPort("camera.body_pose_in_world"), camera.get_input_port())
    builder.Connect(camera.get_output_port(), pose_log.get_input_port())
    diagram = builder.Build()
    return diagram, station, search, log, pose_log


class _CameraPosition(LeafSystem):
    """The camera's world position (3,) from its pose, for the log."""

    def __init__(self):
        super().__init__()
        from pydrake.math import RigidTransform

        self._pose = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorOutputPort("p_WC", 3, lambda c, o: o.SetFromVector(self._pose.Eval(c).translation()))


def run(scenario: Scenario, *, seed: int = 3, duration: float = 15.0, out=None, make_success=SaturatedShare) -> dict:
    """Simulate the search for ``duration`` s; the success value's start and best, the camera's path."""
    diagram, station, search, log, pose_log = build(scenario, seed, make_success)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    station.set_joint_positions(station.GetMyMutableContextFromRoot(context), search.q0)
    simulator.AdvanceTo(duration)
    # The first sample (t = 0) is the state before the first image (NaN): skip it.
    values = log.FindLog(context).data()[0][1:]
    positions = pose_log.FindLog(context).data().T[1:]
    center = station.object_center
    (az0, el0, _), (az1, el1, _) = (viewsphere_coordinates(p, center) for p in (positions[0], positions[-1]))
    result = dict(start=float(values[0]), best=float(values.max()), end=float(values[-1]),
                  start_view_deg=(math.degrees(az0), math.degrees(el0)),
                  end_view_deg=(math.degrees(az1), math.degrees(el1)),
                  path_m=float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum()))
    if out is not None:
        out = make_out_dir(out)
        write_graphviz(diagram, out)
        rows = np.column_stack([log.FindLog(context).sample_times()[1:], values])
        np.savetxt(out / "trajectory.csv", rows, delimiter=",", header="t,success", comments="", fmt="%.6g")
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--objects", type=Path, default=None, help="object-set YAML (default: built-in set)")
    parser.add_argument("--object", default="", help="object name (default: the set's first)")
    parser.add_argument("--platform-angle", type=float, default=0.0, help="platform rotation (deg)")
    parser.add_argument("--seed", type=int, default=3, help="seeds the NN-ESC's first direction")
    parser.add_argument("--duration", type=float, default=15.0, help="simulated seconds")
    parser.add_argument("--out", type=Path, default=Path("runs/custom_success_value"))
    args = parser.parse_args(argv)
    with command_errors(parser, argv):  # bad input or Ctrl-C: a message, no traceback
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise ValueError(f"--duration must be a positive number of seconds, got {args.duration!r}")
        object_set = resolve_object_set(args.objects, builtin_object_set())
        scenario = Scenario(object_set=str(object_set), object=args.object, platform_angle_deg=args.platform_angle,
                            seed=args.seed)
        validate_scenario(scenario)
        r = run(scenario, seed=args.seed, duration=args.duration, out=args.out)
    print(f"success value {r['start']:.3f} at the start view (azimuth {r['start_view_deg'][0]:.0f}, elevation "
          f"{r['start_view_deg'][1]:.0f} deg), best {r['best']:.3f}, last {r['end']:.3f} at azimuth "
          f"{r['end_view_deg'][0]:.0f}, elevation {r['end_view_deg'][1]:.0f} deg after {r['path_m']:.2f} m of camera "
          f"path; results in {args.out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
