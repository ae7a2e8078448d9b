"""The NN-ESC search wired by hand from av_drake's systems, without a robot or a camera.

A one-screen DiagramBuilder of the library's LeafSystems, connected by port name as their
``pydrake_system`` blocks list them: a toy success value of the viewpoint (your vision
algorithm goes there) -> ObjectiveValue (eq. 14, with the workspace barrier of eq. 15 over
the ViewsphereMargins and the time barrier of eq. 16) -> NnEsc [-> StallEscape, the
recognition loop's escape leg, with ``--stall-sec S``] -> ViewsphereIntegrator, whose
viewpoint feeds the success value back. Nothing stops this search (the recognition loop's
supervisor ends a run at 95%): the NN-ESC circles its maximum, and the escape leg, built to
leave views that make no progress, leaves it too, by design. Its stall test (the objective
not above its best by delta_1 for S s) also cuts a slow climb: on this smooth toy with seed 1
the best is 0.994 without it and 0.842 with ``--stall-sec 5`` (3 legs of the recognition
loop's 12 s). The robot and camera of the recognition loop
(``motion.esc_search.add_esc_search``) replace the ideal viewpoint here with the UR5's
measured one; everything else is the same systems.

    python examples/viewsphere_search.py [--duration 30] [--seed 0] [--stall-sec 0] [--leg-sec 12] [--out runs/viewsphere_search]

It prints the success value at the start and the best one, how far the last viewpoint is from
the toy's best view, and writes ``diagram.dot`` (+ ``.svg`` with graphviz) into ``--out``.
"""

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import MatrixGain, VectorLogSink

from av_drake.control.escape import EscapeParams, StallEscape
from av_drake.control.nn_esc import NnEsc, NnEscParams
from av_drake.control.objective import ObjectiveParams, ObjectiveValue, WorkspaceBound, barrier_for_nn_esc
from av_drake.diagram_io import write_graphviz
from av_drake.experiment_common import command_errors, make_out_dir
from av_drake.motion.esc_search import initial_heading, rotation_2d
from av_drake.motion.viewsphere import ViewsphereIntegrator, ViewsphereMargins
from av_drake.recognition.loop import LEG_SEC

PERIOD = 1.0 / 7.0  # the paper's recognition loop rate
RADIUS, SPEED = 0.35, 0.02  # m, m/s (the paper's U)
ELEVATION = (math.radians(5), math.radians(80))
AZIMUTH = (math.pi - math.radians(170), math.pi + math.radians(170))
BEST_VIEW = (math.pi + 0.9, 0.5)  # the toy's best (azimuth, elevation), rad: unknown to the search


class ToySuccess(LeafSystem):
    """f_g = cos(azimuth - az*) cos(elevation - el*): 1 at the best view, lower away from it."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("viewsphere_coordinates", 2)
        self.DeclareVectorOutputPort("f_g", 1, self._calc)

    def _calc(self, context, output):
        azimuth, elevation = self.get_input_port().Eval(context)
        output.SetAtIndex(0, math.cos(azimuth - BEST_VIEW[0]) * math.cos(elevation - BEST_VIEW[1]))


def build(*, seed: int = 0, stall_sec: float = 0.0, leg_sec: float = LEG_SEC):
    """The diagram (``stall_sec`` > 0: with an escape leg of ``leg_sec`` after that stall; the
    recognition loop's default leg, :data:`~av_drake.recognition.loop.LEG_SEC`, by default)."""
    builder = DiagramBuilder()
    nn_params = NnEscParams.recognition()
    nn_esc = builder.AddNamedSystem("nn_esc", NnEsc(nn_params, period_sec=PERIOD))
    bounds = tuple(WorkspaceBound(0.0, "lower", name) for name in ViewsphereMargins.BOUND_NAMES)
    barrier = barrier_for_nn_esc(nn_params, PERIOD, SPEED)
    objective = builder.AddNamedSystem("objective", ObjectiveValue(
        ObjectiveParams(barrier=barrier, bounds=bounds), period_sec=PERIOD))
    viewsphere = builder.AddNamedSystem("viewsphere", ViewsphereIntegrator(
        np.zeros(3), RADIUS, initial_azimuth=math.pi, initial_elevation=math.radians(45), elevation_limits=ELEVATION, azimuth_limits=AZIMUTH, period_sec=0.05))
    margins = builder.AddNamedSystem("margins", ViewsphereMargins(
        radius=RADIUS, elevation_limits=ELEVATION, azimuth_limits=AZIMUTH))
    success = builder.AddNamedSystem("success_value", ToySuccess())
    coordinates = viewsphere.GetOutputPort("viewsphere_coordinates")
    builder.Connect(coordinates, success.GetInputPort("viewsphere_coordinates"))
    builder.Connect(coordinates, margins.GetInputPort("viewsphere_coordinates"))
    builder.Connect(success.GetOutputPort("f_g"), objective.GetInputPort("f_g"))
    builder.Connect(margins.GetOutputPort("margins"), objective.GetInputPort("workspace"))
    builder.Connect(objective.GetOutputPort("objective"), nn_esc.GetInputPort("objective"))
    # The NN-ESC's first direction is (-U, 0); a seeded rotation turns it (as in every loop).
    turn = builder.AddNamedSystem("initial_direction", MatrixGain(rotation_2d(initial_heading(seed))))
    builder.Connect(nn_esc.GetOutputPort("velocity"), turn.get_input_port())
    velocity = turn.get_output_port()
    if stall_sec > 0:
        escape = builder.AddNamedSystem("stall_escape", StallEscape(EscapeParams(
            stall_sec=stall_sec, leg_sec=leg_sec, threshold=nn_params.delta1, speed=SPEED, radius=RADIUS,
            elevation_limits=ELEVATION, azimuth_limits=AZIMUTH, clear_m=barrier.onset), period_sec=PERIOD))
        builder.Connect(velocity, escape.GetInputPort("velocity_in"))
        builder.Connect(objective.GetOutputPort("objective"), escape.GetInputPort("objective"))
        builder.Connect(coordinates, escape.GetInputPort("viewsphere_coordinates"))
        velocity = escape.GetOutputPort("velocity")
    builder.Connect(velocity, viewsphere.GetInputPort("velocity"))
    views = builder.AddNamedSystem("view_log", VectorLogSink(2, publish_period=PERIOD))
    builder.Connect(coordinates, views.get_input_port())
    values = builder.AddNamedSystem("success_log", VectorLogSink(1, publish_period=PERIOD))
    builder.Connect(success.GetOutputPort("f_g"), values.get_input_port())
    return builder.Build()


def angle_deg(a, b) -> float:
    """Great-circle angle (deg) between two (azimuth, elevation) viewpoints (rad)."""
    (az1, el1), (az2, el2) = a, b
    c = math.sin(el1) * math.sin(el2) + math.cos(el1) * math.cos(el2) * math.cos(az1 - az2)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def run(*, seed: int = 0, stall_sec: float = 0.0, leg_sec: float = LEG_SEC, duration: float = 30.0,
        out=None) -> dict:
    """Simulate the search: the success value's start, best and last, the angles (deg) of the
    best and the last viewpoint to the toy's best view, and the escape legs."""
    diagram = build(seed=seed, stall_sec=stall_sec, leg_sec=leg_sec)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    log = diagram.GetSubsystemByName("success_log").FindLog(context).data()[0]
    views = diagram.GetSubsystemByName("view_log").FindLog(context).data()
    legs = 0
    if diagram.HasSubsystemNamed("stall_escape"):
        escape = diagram.GetSubsystemByName("stall_escape")
        legs = int(escape.GetOutputPort("escapes").Eval(escape.GetMyContextFromRoot(context))[0])
    if out is not None:
        write_graphviz(diagram, make_out_dir(out))
    best = int(np.argmax(log))
    return dict(start=float(log[0]), best=float(log[best]), last=float(log[-1]), escape_legs=legs,
                best_to_best_view_deg=angle_deg(views[:, best], BEST_VIEW),
                last_to_best_view_deg=angle_deg(views[:, -1], BEST_VIEW))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=30.0, help="simulated seconds (default 30)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the NN-ESC's first direction")
    parser.add_argument("--stall-sec", type=float, default=0.0,
                        help="add the escape leg after this stall (s; default 0: none, the paper's NN-ESC)")
    parser.add_argument("--leg-sec", type=float, default=LEG_SEC,
                        help=f"the escape leg's duration (s; default {LEG_SEC:g}, the recognition loop's)")
    parser.add_argument("--out", type=Path, default=Path("runs/viewsphere_search"))
    args = parser.parse_args(argv)
    with command_errors(parser, argv):  # bad input or Ctrl-C: a message, no traceback
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise ValueError(f"--duration must be a positive number of seconds, got {args.duration!r}")
        if not (math.isfinite(args.stall_sec) and args.stall_sec >= 0):
            raise ValueError(f"--stall-sec must be a number of seconds >= 0, got {args.stall_sec!r}")
        if not (math.isfinite(args.leg_sec) and args.leg_sec > 0):
            raise ValueError(f"--leg-sec must be a positive number of seconds, got {args.leg_sec!r}")
        r = run(seed=args.seed, stall_sec=args.stall_sec, leg_sec=args.leg_sec, duration=args.duration,
                out=args.out)
    print(f"success value {r['start']:.3f} at the start, best {r['best']:.3f} ({r['best_to_best_view_deg']:.1f} deg "
          f"from the toy's best view), last {r['last']:.3f} ({r['last_to_best_view_deg']:.1f} deg); "
          f"{r['escape_legs']} escape leg(s); diagram in {args.out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
