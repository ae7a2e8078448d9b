"""Command-line functions of the object-observation method (registered in ``av_drake.cli``).

    av-drake calibrate-hand-eye --out DIR [--seed N] [--objects FILE] [--object NAME]
    av-drake experiments scanning --out DIR [--objects FILE] [--object NAME] [--seed N]
    av-drake experiments learning --out DIR [--objects FILE] [--only NAMES] [--workers N]
    examples/scanning_diagram.py --out DIR [--strategy 1|2|3] [--meshcat] [--html FILE]   (one scan)
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from av_drake.experiment_common import (
    make_out_dir, non_negative_float, non_negative_int, positive_float, positive_int, resolve_object_set)
from av_drake.station.scenario import CameraParams, Scenario, validate_scenario

#: The highest camera and segmenter rate (Hz) the learning protocol takes (a rate far above
#: the default 10 Hz only multiplies the frames rendered per simulated second).
MAX_RATE_HZ = 60.0


def _add_common(parser):
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="seed of the grasp pose and of the calibration motion")
    parser.add_argument("--objects", default=None, help="object-set YAML (default: the built-in set)")
    parser.add_argument("--object", default="", help="object name in the set (default: its first)")


def _scenario(args, *, width=320, height=240) -> Scenario:
    objects = args.objects
    if objects is not None:
        objects = resolve_object_set(objects, None)  # an error naming a missing file or a folder
    scenario = Scenario(robot="iiwa", object_set=str(objects) if objects else "",
                        object=args.object, seed=args.seed,
                        camera=CameraParams(width=width, height=height))
    validate_scenario(scenario)
    return scenario


def add_calibrate_arguments(parser: argparse.ArgumentParser) -> None:
    _add_common(parser)
    parser.add_argument("--samples", type=int, default=150, help="images of the random arm motion")
    parser.description = ("The calibration moves the empty hand (the marker on the flange, no object "
                          "held): --objects and --object are checked but do not change the result.")


def calibrate_from_args(args) -> int:
    from av_drake.object_learning.hand_eye import calibrate_hand_eye_empty

    if args.samples < 6:
        raise ValueError(f"--samples must be >= 6, got {args.samples}")
    make_out_dir(args.out)
    result = calibrate_hand_eye_empty(_scenario(args), Path(args.out) / "hand_eye_empty_hand", seed=args.seed,
                                      num_samples=args.samples)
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
    parser.add_argument("--max-duration", type=positive_float, default=240.0, help="longest scan (s)")
    parser.add_argument("--stall", type=non_negative_float, default=15.0,
                        help="end a scan when no new view direction was reached for this long (s); "
                             "0 = after 3 reversals of each rotation")


def scanning_from_args(args) -> int:
    from av_drake.object_learning.protocol import run_scanning_protocol
    from av_drake.object_learning.scanning import ScanParams

    make_out_dir(args.out)
    results = run_scanning_protocol(args.out, scenario=_scenario(args), feature=args.feature,
                                    scan=ScanParams(max_duration_sec=args.max_duration, stall_sec=args.stall))
    print((Path(args.out) / "table.md").read_text())
    print(json.dumps(results["hand_eye"], indent=None))
    return 0


def add_scan_run_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of one scan (``examples/scanning_diagram.py``)."""
    _add_common(parser)
    parser.add_argument("--strategy", type=int, choices=(1, 2, 3), default=3, help="Sec. 5.1 strategy")
    parser.add_argument("--feature", choices=("label", "projected"), default="label")
    parser.add_argument("--max-duration", type=positive_float, default=240.0, help="longest scan (s)")
    parser.add_argument("--stall", type=non_negative_float, default=15.0,
                        help="end the scan when no new view direction was reached for this long (s)")
    parser.add_argument("--images", type=int, default=4, help="camera images to save during the scan")
    parser.add_argument("--meshcat", action="store_true", help="show the run in Meshcat")
    parser.add_argument("--html", default=None, help="save a standalone Meshcat HTML recording here")


def scan_run_from_args(args) -> dict:
    """One scan in one diagram; writes the run folder and returns its summary."""
    import time

    import cv2
    import numpy as np

    from av_drake.diagram_io import MeshcatRecording, start_meshcat, write_graphviz
    from av_drake.object_learning import loop
    from av_drake.object_learning.hand_eye import calibrate_hand_eye_empty
    from av_drake.object_learning.protocol import plot_view_directions
    from av_drake.object_learning.scanning import ScanParams, azimuth_elevation

    if args.images < 0:
        raise ValueError(f"--images must be >= 0, got {args.images}")
    scan = ScanParams(max_duration_sec=args.max_duration, stall_sec=args.stall)
    scenario = _scenario(args)
    out = make_out_dir(args.out)
    hand_eye = calibrate_hand_eye_empty(scenario, out / "hand_eye_empty_hand", seed=args.seed)
    hand_eye.write(out / "hand_eye.json")
    meshcat = start_meshcat() if (args.meshcat or args.html) else None
    end = scan.start_sec + scan.max_duration_sec
    shots = list(np.linspace(scan.start_sec, end, args.images)) if args.images else []
    state = {"recording": None}

    def on_publish(root):
        t = root.get_time()
        if shots and t >= shots[0] - 1e-9:
            shots.pop(0)
            station = state["obs"].station
            image = station.GetOutputPort("camera.color_image").Eval(station.GetMyContextFromRoot(root)).data
            cv2.imwrite(str(out / f"camera_{t:06.2f}s.png"), cv2.cvtColor(image[:, :, :3], cv2.COLOR_RGB2BGR))

    obs = loop.build_observation_diagram(scenario, hand_eye.pose(),
                                         loop.ObservationParams(strategy=args.strategy, feature=args.feature,
                                                                scan=scan), meshcat=meshcat)
    state["obs"] = obs
    if meshcat is not None and obs.station.visualizer is not None:
        state["recording"] = MeshcatRecording(meshcat, obs.station.visualizer)
    start = time.perf_counter()
    record = loop.simulate(obs, on_publish=on_publish)
    summary = record.summary(args.strategy)
    summary["wall_time_sec"] = time.perf_counter() - start
    summary["hand_eye"] = {k: getattr(hand_eye, k) for k in ("rotation_error_deg", "translation_error_mm",
                                                              "reprojection_error_px", "num_points")}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    az, el = azimuth_elevation(record.directions)
    np.savetxt(out / "directions.csv", np.c_[record.directions, np.degrees(az), np.degrees(el)], delimiter=",",
               header="x,y,z,azimuth_deg,elevation_deg", comments="", fmt="%.6f")
    np.savetxt(out / "trajectory.csv", np.c_[record.times, record.q, record.manipulability, record.task_sigma,
                                             record.feature[:, :3]], delimiter=",", comments="", fmt="%.6f",
               header="t," + ",".join(f"q{i}" for i in range(record.q.shape[1]))
               + ",manipulability,task_sigma_min,u,v,size")
    plot_view_directions(out / "view_directions.png", {args.strategy: record.directions})
    write_graphviz(obs.diagram, out)
    if state["recording"] is not None and args.html:
        state["recording"].save(args.html)
    print(json.dumps(summary, indent=2))
    return summary


def _number_or_word(words, ok, expected: str):
    """An argparse type: one of ``words`` (case-insensitive) -> None, else a float with ``ok(x)``."""
    def parse(text: str):
        if text.strip().lower() in words:
            return None
        try:
            x = float(text)
        except ValueError:
            x = None
        if x is None or not (x == x and abs(x) != float("inf") and ok(x)):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return x

    return parse


#: ``--value-std``: a positive number, or 'off' (None).
_rate_or_off_positive = _number_or_word(("off", "none"), lambda v: v > 0.0, "a positive number or 'off'")
#: ``--colour-weight``: 'auto' (None), else a weight >= 0.
_weight_or_auto = _number_or_word(("auto",), lambda w: w >= 0.0, "'auto' or a weight >= 0")
#: ``--invalid-disparity-rate``: a probability in (0, 1), or 'off' (None).
_rate_or_off = _number_or_word(("off", "none"), lambda q: 0.0 < q < 1.0, "a probability in (0, 1) or 'off'")


def add_learning_arguments(parser: argparse.ArgumentParser) -> None:
    from av_drake.batch.runner import add_batch_arguments
    from av_drake.object_learning.learning_protocol import BLUR_SIGMA, INVALID_DISPARITY_RATE, VALUE_STD

    parser.add_argument("--out", required=True, help="output folder (resumable)")
    parser.add_argument("--objects", default=None, help="object-set YAML (default: the built-in set)")
    parser.add_argument("--only", nargs="+", default=None, metavar="NAME", help="only these objects of the set")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="grasp seed of the training scans (the test scans use seed + 1)")
    parser.add_argument("--train-views", type=positive_int, default=104,
                        help="snapshots per object and training light (default 104; >= 4, at most --scan-sec x --rate)")
    parser.add_argument("--test-views", type=positive_int, default=552,
                        help="snapshots per object for testing (default 552; >= 4, at most --scan-sec x --rate)")
    parser.add_argument("--width", type=positive_int, default=320, help="camera width (px)")
    parser.add_argument("--height", type=positive_int, default=240, help="camera height (px)")
    parser.add_argument("--rate", type=float, default=10.0, help="camera and segmenter rate (Hz)")
    parser.add_argument("--scan-sec", type=float, default=60.0, help="length of each scan after centring (s)")
    parser.add_argument("--test-lighting", default="overhead",
                        help="lighting preset of the test scans (default overhead; never a training light)")
    parser.add_argument("--train-lighting", nargs="+", default=["nominal", "low"], metavar="PRESET",
                        help="lighting presets of the training scans, one scan of --train-views views each "
                             "(default: nominal low)")
    parser.add_argument("--invalid-disparity-rate", type=_rate_or_off, default=INVALID_DISPARITY_RATE, metavar="Q",
                        help="the background model takes a missing disparity as evidence: the other processes "
                             f"give none with probability Q (default {INVALID_DISPARITY_RATE}; 'off': eq. 10 alone, "
                             "no evidence; see background_model.py)")
    parser.add_argument("--blur-sigma", type=float, default=BLUR_SIGMA, metavar="PX",
                        help=f"smoothing of the background and hand models' frames (default {BLUR_SIGMA}; "
                             "the paper: strong)")
    parser.add_argument("--value-std", type=_rate_or_off_positive, default=VALUE_STD, metavar="S",
                        help=f"the background model's brightness option, floor of its per-pixel standard "
                             f"deviation (default {VALUE_STD}; 'off': hue and saturation only, eq. 9)")
    parser.add_argument("--colour-weight", type=_weight_or_auto, default=None, metavar="W",
                        help="weight of the colour block appended to the grey Gabor jets (not in the paper; "
                             "0: the paper's jets alone); default 'auto': selected on the training lights "
                             "(trained on the first, validated on the others; the test scans never used)")
    parser.add_argument("--keep-windows", action="store_true",
                        help="the scans also keep the warped snapshot windows (diagnostics, ~40 kB per view)")
    parser.add_argument("--disparity", choices=("sgbm", "depth"), default="sgbm",
                        help="stereo matching (default) or the depth-image shortcut f B / Z")
    parser.add_argument("--mask-object", action="store_true",
                        help="snapshot windows keep only the segmented object's pixels (default: the paper's "
                             "window, every pixel inside the ellipse, the hand and the backdrop too)")
    add_batch_arguments(parser)


def learning_from_args(args) -> int:
    import time

    from av_drake.batch.runner import batch_options
    from av_drake.object_learning.learning_protocol import run_learning_protocol

    if args.objects is not None:
        resolve_object_set(args.objects, None)  # ValueError naming a missing file or a folder
    from av_drake.station.scenario import LIGHTING_PRESETS

    if args.test_lighting not in LIGHTING_PRESETS:
        raise ValueError(f"--test-lighting must be one of {LIGHTING_PRESETS}, got {args.test_lighting!r}")
    bad = [x for x in args.train_lighting if x not in LIGHTING_PRESETS]
    if bad:
        raise ValueError(f"--train-lighting must name presets of {LIGHTING_PRESETS}, got {bad}")
    if args.test_lighting in args.train_lighting or len(set(args.train_lighting)) != len(args.train_lighting):
        raise ValueError(f"--train-lighting must be distinct presets other than the test lighting "
                         f"{args.test_lighting!r}, got {args.train_lighting}")
    if not (math.isfinite(args.rate) and 0 < args.rate <= MAX_RATE_HZ and math.isfinite(args.scan_sec)
            and args.scan_sec > 0):
        raise ValueError(f"--rate must be in (0, {MAX_RATE_HZ:g}] Hz and --scan-sec finite and positive, got "
                         f"{args.rate}, {args.scan_sec}")
    from av_drake.object_learning.learning_protocol import check_view_counts

    check_view_counts(args.train_views, args.test_views, args.scan_sec, args.rate,
                      names=("--train-views", "--test-views"), span="--scan-sec x --rate")
    if not (math.isfinite(args.blur_sigma) and args.blur_sigma >= 0):
        raise ValueError(f"--blur-sigma must be a finite number >= 0, got {args.blur_sigma}")
    for flag, n in (("--width", args.width), ("--height", args.height)):
        if not 16 <= n <= 4096:
            raise ValueError(f"{flag} must be in [16, 4096] px, got {n}")
    make_out_dir(args.out)
    start = time.perf_counter()
    run_learning_protocol(args.out, object_set=args.objects, only=args.only, seed=args.seed,
                          train_views=args.train_views, test_views=args.test_views, width=args.width,
                          height=args.height, rate_hz=args.rate, disparity=args.disparity, scan_sec=args.scan_sec,
                          test_lighting=args.test_lighting, mask_object=args.mask_object,
                          train_lighting=tuple(args.train_lighting), keep_windows=args.keep_windows,
                          invalid_disparity_rate=args.invalid_disparity_rate, colour_weight=args.colour_weight,
                          blur_sigma=args.blur_sigma, value_std=args.value_std,
                          **batch_options(args))
    print((Path(args.out) / "table.md").read_text())
    print(f"wall time: {time.perf_counter() - start:.1f} s")
    return 0
