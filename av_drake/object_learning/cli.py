"""Command-line functions of the object-observation method (registered in ``av_drake.cli``).

    av-drake calibrate-hand-eye --out DIR [--seed N] [--objects FILE] [--object NAME]
    av-drake experiments scanning --out DIR [--objects FILE] [--object NAME] [--seed N]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from av_drake.station.scenario import CameraParams, Scenario, validate_scenario


def _positive_int(text):
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _add_common(parser):
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--seed", type=_positive_int, default=0,
                        help="seed of the grasp pose and of the calibration motion")
    parser.add_argument("--objects", default=None, help="object-set YAML (default: the built-in set)")
    parser.add_argument("--object", default="", help="object name in the set (default: its first)")


def _scenario(args, *, width=320, height=240) -> Scenario:
    objects = args.objects
    if objects is not None and not Path(objects).is_file():
        raise ValueError(f"--objects {objects}: no such object-set file")
    scenario = Scenario(robot="iiwa", object_set=str(Path(objects).resolve()) if objects else "",
                        object=args.object, seed=args.seed,
                        camera=CameraParams(width=width, height=height))
    validate_scenario(scenario)
    return scenario


def add_calibrate_arguments(parser: argparse.ArgumentParser) -> None:
    _add_common(parser)
    parser.add_argument("--samples", type=int, default=150, help="images of the random arm motion")


def calibrate_from_args(args) -> int:
    from av_drake.object_learning.hand_eye import calibrate_hand_eye
    from av_drake.station.station import MakeStation

    if args.samples < 6:
        raise ValueError(f"--samples must be >= 6, got {args.samples}")
    result = calibrate_hand_eye(MakeStation(_scenario(args)), seed=args.seed, num_samples=args.samples)
    path = result.write(Path(args.out) / "hand_eye.json")
    for key in ("rotation_error_deg", "translation_error_mm", "reprojection_error_px", "num_points"):
        value = getattr(result, key)
        print(f"{key}: {value:.3f}" if isinstance(value, float) else f"{key}: {value}")
    print(f"wrote {path}")
    return 0


def add_scanning_arguments(parser: argparse.ArgumentParser) -> None:
    _add_common(parser)
    parser.add_argument("--feature", choices=("label", "projected"), default="label",
                        help="object centre/size from the label image (rendered) or projected (no render)")
    parser.add_argument("--max-duration", type=float, default=60.0, help="longest scan (s)")


def scanning_from_args(args) -> int:
    from av_drake.object_learning.protocol import run_scanning_protocol
    from av_drake.object_learning.scanning import ScanParams

    results = run_scanning_protocol(args.out, scenario=_scenario(args), feature=args.feature,
                                    scan=ScanParams(max_duration_sec=args.max_duration))
    print((Path(args.out) / "table.md").read_text())
    print(json.dumps(results["hand_eye"], indent=None))
    return 0
