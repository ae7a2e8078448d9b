"""The one ``av-drake`` command line entry point, with subcommands.

    av-drake check-objects FILE           validate an object-set YAML and list it
    av-drake train-recognizer --out DIR [--recognizer bof|gabor]   render views, train, save a recognizer
    av-drake recognize [--recognizer gabor --model DIR] [...]      one active-recognition run
    av-drake experiments recognition --out DIR [--workers N]   the Table I protocol
    av-drake grasp [...]                  one active-grasping run with physics
    av-drake experiments grasping --out DIR [--workers N]      the Table II protocol
    av-drake experiments grasp-quality --out DIR --grasps N     does the grasp quality predict a hold?
    av-drake calibrate-hand-eye --out DIR [--seed N]            hand-eye transformation (iiwa)
    av-drake experiments scanning --out DIR [--seed N]          Sec. 5.1: three scanning strategies
    av-drake experiments learning --out DIR [--workers N]      Sec. 5.2: Table 1, learning by manipulation
"""

import argparse
import sys


def _check_objects(args) -> int:
    from av_drake.grasping.cli import grasping_warnings
    from av_drake.grasping.params import GraspingParams
    from av_drake.station.objects import load_object_set, mesh_bounds, object_set_warnings

    from pathlib import Path

    if Path(args.file).is_dir():
        raise ValueError(f"{args.file}: a folder, not an object-set file (its objects.yaml?)")
    object_set = load_object_set(args.file)
    rows = []
    for spec in object_set:  # every mesh is read before anything is printed
        lo, hi = mesh_bounds(spec)
        rows.append(f"  {spec.name:<20} {' x '.join(f'{v:.3g}' for v in (hi - lo))} m  mass {spec.mass:g} kg  "
                    f"{spec.mesh}")
    warnings = object_set_warnings(object_set) + grasping_warnings(object_set, GraspingParams())
    print(f"{args.file}: {len(object_set)} object{'s' if len(object_set) != 1 else ''}")
    print("\n".join(rows))
    for warning in warnings:
        print(f"warning: {warning}", file=sys.stderr)
    return 0


def _train(args) -> int:
    from av_drake.recognition.training import run

    return run(args)


def _recognize(args) -> int:
    from av_drake.recognition.cli import run_from_args

    run_from_args(args)
    return 0


def _protocol_recognition(args) -> int:
    from av_drake.recognition.cli import protocol_from_args

    return protocol_from_args(args)


def _grasp(args) -> int:
    from av_drake.grasping.cli import run_from_args

    run_from_args(args)
    return 0


def _protocol_grasping(args) -> int:
    from av_drake.grasping.cli import protocol_from_args

    return protocol_from_args(args)


def _build_parser() -> argparse.ArgumentParser:
    from av_drake.grasping import cli as grasping
    from av_drake.recognition import cli as recognition
    from av_drake.recognition import training as train_recognizer
    from av_drake.object_learning import cli as object_learning_cli

    parser = argparse.ArgumentParser(prog="av-drake", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("check-objects", help="validate an object-set YAML")
    p.add_argument("file")
    p.set_defaults(func=_check_objects)

    p = sub.add_parser("train-recognizer", help="train a recognizer (bag of features or Gabor jets) on rendered views")
    train_recognizer.add_arguments(p)
    p.set_defaults(func=_train)

    p = sub.add_parser("recognize", help="one active-recognition run")
    recognition.add_run_arguments(p)
    p.set_defaults(func=_recognize)

    p = sub.add_parser("grasp", help="one active-grasping run with physics")
    grasping.add_run_arguments(p)
    p.set_defaults(func=_grasp)

    p = sub.add_parser("calibrate-hand-eye", help="estimate the fixed camera's pose from the hand marker")
    object_learning_cli.add_calibrate_arguments(p)
    p.set_defaults(func=object_learning_cli.calibrate_from_args)

    p = sub.add_parser("experiments", help="the papers' protocols as resumable batches")
    exp = p.add_subparsers(dest="experiment", required=True)
    q = exp.add_parser("recognition", help="Table I: objects x platform angles x occlusion, lighting, baselines")
    recognition.add_protocol_arguments(q)
    q.set_defaults(func=_protocol_recognition)
    q = exp.add_parser("grasping", help="Table II: objects x orientations x initial poses, NN-ESC vs initial view")
    grasping.add_protocol_arguments(q)
    q.set_defaults(func=_protocol_grasping)
    q = exp.add_parser("grasp-quality", help="grasps from random views: held rate per quality decile, ROC AUC")
    grasping.add_quality_arguments(q)
    q.set_defaults(func=grasping.quality_from_args)
    q = exp.add_parser("scanning", help="Sec. 5.1: view directions of the three scanning strategies")
    object_learning_cli.add_scanning_arguments(q)
    q.set_defaults(func=object_learning_cli.scanning_from_args)
    q = exp.add_parser("learning", help="Sec. 5.2 / Table 1: objects learned by manipulation, Gabor-jet SVM")
    object_learning_cli.add_learning_arguments(q)
    q.set_defaults(func=object_learning_cli.learning_from_args)
    return parser


def main(argv=None) -> int:
    from av_drake.experiment_common import command_errors

    argv = sys.argv[1:] if argv is None else list(argv)
    parser = _build_parser()
    args = parser.parse_args(argv)
    args.argv = argv  # what was given, for a command that tells a flag given from its default
    with command_errors(parser, argv, prog="av-drake"):
        return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
