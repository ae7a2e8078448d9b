"""Build the station, sweep the wrist camera over part of the viewsphere, save what it sees.

    python examples/station_demo.py --out runs/station_demo [--meshcat] [--html FILE]
        [--scenario FILE] [--objects FILE] [--object NAME] [--duration 6]

``--objects`` and ``--object`` override the scenario's ``object_set`` and ``object``.

Writes camera images at a few instants, ``diagram.dot`` (+ ``diagram.svg`` when
graphviz's ``dot`` exists) and, with ``--html``, a standalone Meshcat recording.
"""

import argparse
import dataclasses as dc
import sys
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from av_drake.diagram_io import MeshcatRecording, start_meshcat, write_graphviz
from av_drake.experiment_common import (
    add_objects_argument, command_errors, positive_float, resolve_object_set)
from av_drake.station import MakeStation, Scenario, load_scenario, validate_scenario
from av_drake.station.sweep import JointSweep


def run(*, scenario: Scenario, out: Path, duration=6.0, meshcat=None, html=None, n_images=4):
    """Simulate the sweep and write the outputs into ``out``; return a summary dict."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeStation(scenario, meshcat=meshcat))
    robot = scenario.robot
    sweep = builder.AddSystem(JointSweep(nq=station.home_q.size, period=duration))
    builder.Connect(sweep.get_output_port(), station.GetInputPort(f"{robot}.velocity_command"))
    log = builder.AddSystem(VectorLogSink(station.home_q.size))
    builder.Connect(station.GetOutputPort(f"{robot}.position"), log.get_input_port())
    diagram = builder.Build()
    diagram.set_name("station_demo")
    files = write_graphviz(diagram, out)

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    recording = MeshcatRecording(meshcat, station.visualizer) if (html and meshcat) else None
    image_paths = []
    import cv2

    for k, t in enumerate(np.linspace(0.0, duration, n_images)):
        simulator.AdvanceTo(t)
        station_context = station.GetMyContextFromRoot(context)
        rgba = station.GetOutputPort("camera.color_image").Eval(station_context).data
        path = out / f"camera_{k:02d}_t{t:04.1f}.png"
        cv2.imwrite(str(path), cv2.cvtColor(np.asarray(rgba), cv2.COLOR_RGBA2BGR))
        image_paths.append(path)
    if recording is not None:
        files["html"] = recording.save(html)
    q = log.FindLog(context).data()
    print(f"object {station.object_spec.name!r}, {q.shape[1]} joint samples, "
          f"{len(image_paths)} images, graph {files['dot']}" + (f", svg {files['svg']}" if files['svg'] else ""))
    return {"images": image_paths, **files}


def demo_scenario(args) -> Scenario:
    """The ``--scenario`` file's Scenario (else the defaults) with ``--objects`` and ``--object``
    applied, validated; ValueError naming a missing file or an unknown object."""
    scenario = load_scenario(args.scenario) if args.scenario else Scenario()
    if args.objects is not None:
        scenario = dc.replace(scenario, object_set=str(resolve_object_set(args.objects, None)))
    if args.object is not None:
        scenario = dc.replace(scenario, object=args.object)
    validate_scenario(scenario)
    return scenario


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", type=Path, help="scenario YAML (default: built-in defaults)")
    add_objects_argument(parser, "the scenario's object_set, else the built-in set")
    parser.add_argument("--object", default=None,
                        help="object name in the set (default: the scenario's object, else the set's first)")
    parser.add_argument("--out", type=Path, default=Path("runs/station_demo"))
    parser.add_argument("--duration", type=positive_float, default=6.0, help="simulated seconds")
    parser.add_argument("--meshcat", action="store_true", help="serve the scene on localhost")
    parser.add_argument("--html", type=Path, help="save a standalone Meshcat recording here")
    return parser


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    with command_errors(parser, argv):  # bad input or Ctrl-C: a message, no traceback
        scenario = demo_scenario(args)
        meshcat = start_meshcat() if (args.meshcat or args.html) else None
        result = run(scenario=scenario, out=args.out, duration=args.duration, meshcat=meshcat, html=args.html)
    print(f"results in {args.out}/")
    if args.meshcat:
        input("Meshcat is serving; press Enter to quit.") if sys.stdin.isatty() else None
    return 0 if result else 1


if __name__ == "__main__":
    sys.exit(main())
