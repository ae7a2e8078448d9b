"""Learn objects by manipulation on the iiwa, then recognise them actively with the UR5.

    python examples/learn_then_recognize.py [--objects FILE] [--only NAMES | --first N]
        [--out DIR] [--seed N] [--train-views N] [--test-views N] [--scan-sec S]
        [--width W] [--height H] [--rate HZ] [--disparity sgbm|depth] [--duration S] [--stall-sec S]
        [--transfer-views N] [--compare-model DIR] [--paper-window]

Neither paper does this; it is what their two halves ask for (issue #12):

1. **Learning** (Ude et al. 2008, the second paper): for every chosen object the iiwa
   learns the background and its hand, grasps the object, centres and scans it in front of
   its fixed camera, takes EM-segmented snapshots and describes them by Gabor jets; a
   Gabor-jet SVM is trained on the snapshots of all objects.  This is
   ``av-drake experiments learning`` (``run_learning_protocol``): a training scan under
   each training light (default ``nominal`` and ``low``) and a held-out test scan (another
   grasp, another light) per object, so the classifier's
   learning accuracy is known.  Its model folder is ``learning/classifier_em``.
2. **Recognition** (Calli et al. 2018, the first paper): one active-recognition run per
   learned object on the UR5 station, the object on the platform at a seeded angle, the
   learned classifier the success value of NN-ESC, its object region from the wrist
   camera's depth image (``--recognizer gabor --model learning/classifier_em``, through
   the same functions as ``av-drake recognize``).

The defaults are small (the set's first 3 objects, short scans, few snapshots) so that the
example ends in minutes; raise ``--train-views``, ``--test-views``, ``--scan-sec`` and
``--duration`` (and pass ``--only``) for more.  Writes into ``--out``::

    learning/          the learning protocol's folder (results.jsonl, table.md, classifier_em/, ...)
    recognition/NAME/  one recognition run folder per object (summary.json, trajectory.csv, plots)
    summary.json, summary.md   per object: learned snapshots (of its training scans' views,
                               all training lights), learning accuracy, accuracy on
                               rendered UR5 views, initial, final and highest correct-class
                               probability, reached 95%, final guess

The classifier was learned from the iiwa's camera (its distance, its light, the object in
a hand); the UR5 sees the object standing on a platform from its viewsphere, so how well
the learned model transfers is what the summary measures, not something assumed: besides
the runs, the classifier's accuracy on ``--transfer-views`` rendered UR5 views per object
(the views and depth region of ``av-drake train-recognizer --recognizer gabor``'s held-out test).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from av_drake.experiment_common import (
    check_object_names, command_errors, make_out_dir, non_negative_int, positive_float, positive_int,
    resolve_object_set)
from av_drake.object_learning.learning_protocol import TRAIN_LIGHTING, check_view_counts, run_learning_protocol
from av_drake.paths import builtin_object_set, display_path
from av_drake.recognition.cli import errors_by_flag
from av_drake.recognition.protocol import RUN_OPTIONS, recognition_params
from av_drake.recognition.recognizers import check_model_dir, load_recognizer_model
from av_drake.recognition.run import run_recognition
from av_drake.station import Scenario, load_object_set, validate_scenario
from av_drake.station.scenario import CameraParams

#: The learning protocol's classifier trained on the EM-segmented views (learning by manipulation).
MODEL_FOLDER = "classifier_em"
#: A run "raised" the correct class's probability when it ended more than this above the
#: initial view's (trajectory.csv keeps 6 significant digits; a tie is not a rise).
RISE_MARGIN = 0.01


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--objects", default=None, help="object-set YAML (default: the built-in set)")
    parser.add_argument("--only", nargs="+", default=None, metavar="NAME", help="learn these objects of the set")
    parser.add_argument("--first", type=positive_int, default=3,
                        help="without --only: the set's first N objects (default 3; at least 2)")
    parser.add_argument("--out", type=Path, default=Path("runs/learn_then_recognize"), help="output folder")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="seeds the grasps, the platform angles and the initial search directions")
    parser.add_argument("--train-views", type=positive_int, default=24,
                        help="training snapshots per object and training light (>= 4, at most --scan-sec x --rate)")
    parser.add_argument("--test-views", type=positive_int, default=24,
                        help="held-out test snapshots per object (>= 4, at most --scan-sec x --rate)")
    parser.add_argument("--scan-sec", type=positive_float, default=12.0, help="length of each scan (s)")
    parser.add_argument("--width", type=positive_int, default=320, help="camera width of both stations (px)")
    parser.add_argument("--height", type=positive_int, default=240, help="camera height of both stations (px)")
    parser.add_argument("--rate", type=positive_float, default=5.0, help="iiwa camera and segmenter rate (Hz)")
    parser.add_argument("--disparity", choices=("sgbm", "depth"), default="sgbm",
                        help="iiwa: stereo matching (default) or the depth-image shortcut f B / Z")
    parser.add_argument("--duration", type=positive_float, default=30.0,
                        help="time budget of each recognition run (simulated s)")
    parser.add_argument("--stall-sec", type=float, default=RUN_OPTIONS["nn_esc_stall_sec"], metavar="S",
                        help="the NN-ESC's escape leg after S s without progress (the recognition default "
                             f"{RUN_OPTIONS['nn_esc_stall_sec']:g}; 0: the paper's NN-ESC, no leg)")
    parser.add_argument("--transfer-views", type=int, default=20,
                        help="rendered UR5 views per object on which the learned classifier's accuracy is "
                             "measured (the transfer from the iiwa's camera; 0: skip)")
    parser.add_argument("--compare-model", type=Path, default=None,
                        help="another Gabor-jet model folder (e.g. av-drake train-recognizer --recognizer gabor "
                             "--seed 1: rendered UR5 views, another seed than --seed) measured on the same UR5 views")
    parser.add_argument("--paper-window", action="store_true",
                        help="snapshot windows as in the paper (every pixel inside the ellipse: the iiwa's hand "
                             "and backdrop too); default: only the segmented object's pixels, which is what the "
                             "UR5's depth region also gives")
    parser.add_argument("--no-progress", action="store_true")
    return parser


def chosen_objects(object_set: Path, only, first: int) -> list:
    """The names to learn: ``only`` (checked against the set) else the set's first ``first``."""
    names = [s.name for s in load_object_set(object_set)]
    if only:
        check_object_names(object_set, only)
        chosen = [n for n in names if n in set(only)]
    else:
        if first > len(names):
            raise ValueError(f"--first {first}: the set {object_set} has {len(names)} objects")
        chosen = names[:first]
    if len(chosen) < 2:
        raise ValueError(f"the classifier needs at least 2 objects, got {chosen} "
                         f"(the set {object_set} has {len(names)})")
    return chosen


def platform_angles(seed: int, count: int) -> list:
    """``count`` platform angles (deg, whole degrees in [0, 360)) drawn with ``seed``."""
    return [float(a) for a in np.floor(np.random.default_rng(seed).uniform(0.0, 360.0, count))]


def transfer_accuracy(model, object_set: Path, names, camera: CameraParams, views: int, seed: int) -> dict:
    """The classifier's accuracy on ``views`` rendered UR5 views per object (the views and
    depth region of ``train-recognizer --recognizer gabor``'s held-out test, drawn with ``seed``).

    Returns ``{"views", "accuracy", "per_object": {name: accuracy}, "confusion": (C, C) list}``
    (rows: true class, columns: predicted), the classes being ``names`` in the model's order.
    """
    import dataclasses as dc

    from av_drake.recognition.gabor_training import default_sampling, view_features
    from av_drake.recognition.training import training_views

    sampling = dc.replace(default_sampling(), width=camera.width, height=camera.height, fov_y_deg=camera.fov_y_deg)
    classes = list(model.class_names)
    confusion = np.zeros((len(classes), len(classes)), int)
    for _, label, renderer, X_WC in training_views(object_set, names, sampling, seed, {"test": views},
                                                   (np.zeros(0), np.zeros(0))):
        f = view_features(renderer, X_WC, sampling, model.jets)
        f = np.zeros(model.jets.num_features, np.float32) if f is None else f.astype(np.float32)
        guess = int(np.argmax(model.decision_function(f[None])[0]))
        confusion[classes.index(names[label]), guess] += 1
    n = confusion.sum(axis=1)
    return {"views": int(n.sum()), "accuracy": float(np.trace(confusion) / n.sum()),
            "per_object": {c: float(confusion[i, i] / n[i]) for i, c in enumerate(classes) if n[i]},
            "confusion": confusion.tolist()}


def _p_true_column(run_dir: Path) -> np.ndarray:
    with open(run_dir / "trajectory.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return np.array([float(r["p_true"]) for r in rows if r["p_true"] not in ("", "nan")], float)


def train_counts(learning_dir: Path, train_lighting=TRAIN_LIGHTING) -> dict:
    """Per object ``{"snapshots", "views"}`` summed over its training scans (one per light of
    ``train_lighting``) from the learning's ``results.jsonl``.

    ``views`` is a scan's snapshots taken (what the learning table's ``train [N]`` counts, N per
    object over all its training lights); ``snapshots`` (the lines' ``em_views``) those where the
    EM segmenter found the object, the snapshots the classifier learned from.  A later line of
    the same object and light supersedes an earlier one (a rescan appends a new line).
    """
    lines = [json.loads(x) for x in (learning_dir / "results.jsonl").read_text().splitlines() if x.strip()]
    lights = set(train_lighting)
    scans = {(ln["object"], ln.get("lighting", "nominal")): ln for ln in lines
             if ln.get("split") == "train" and not ln.get("error") and ln.get("lighting", "nominal") in lights}
    counts = {}
    for (name, _), ln in scans.items():
        c = counts.setdefault(name, {"snapshots": 0, "views": 0})
        c["snapshots"] += int(ln["em_views"])
        c["views"] += int(ln["views"])
    return counts


def object_rows(names, learning: dict, learning_dir: Path, runs: dict, recognition_dir: Path) -> list:
    """One summary row per object from the learning results and its recognition run."""
    train = train_counts(learning_dir, learning.get("train_lighting", TRAIN_LIGHTING))
    per_object = learning.get("per_object_rate", {})
    rows = []
    for name in names:
        run = runs[name]
        p = _p_true_column(recognition_dir / name)
        rows.append({
            "object": name,
            "learned_snapshots": train[name]["snapshots"] if name in train else None,
            "train_views": train[name]["views"] if name in train else None,
            "learning_accuracy": per_object.get(name, {}).get("em"),
            "platform_angle_deg": run["platform_angle_deg"],
            "initial_p_true": run["initial_p_true"],
            "final_p_true": float(p[-1]) if p.size else run["initial_p_true"],
            "max_p_true": float(max(p.max(), run["initial_p_true"])) if p.size else run["initial_p_true"],
            "reached_95": run["stopped_at_95"],
            "time_to_95": run["time_to_95"],
            "initial_guess": run["initial_guess"],
            "final_guess": run["final_guess"],
            "correct_final": run["correct_final"],
            "success": run["success"],
            "recognizer": run["recognizer"],
            "sim_time": run["sim_time"],
        })
    return rows


def _fmt(v, pattern="{:.3f}"):
    return "n/a" if v is None else pattern.format(v)


def format_summary(summary: dict) -> str:
    em = summary["learning"]["em"]
    lines = ["# Learn by manipulation, then recognise actively", "",
             f"Object set `{display_path(summary['object_set'])}`; model `{display_path(summary['model_dir'])}` "
             f"(Gabor-jet SVM learned on the iiwa from EM-segmented snapshots).", "",
             f"Learning accuracy on the held-out scans (another grasp, another light): "
             f"{_fmt(em['rate'], '{:.1f}%')} ({em['correct']} of {em['correct'] + em['errors']} snapshots)."]
    transfer = summary.get("transfer")
    if transfer:
        lines += ["", f"On {transfer['views']} rendered UR5 views (the wrist camera's viewsphere, depth region; "
                      f"chance {100.0 / len(summary['objects']):.0f}%) the same classifier is right on "
                      f"{100 * transfer['accuracy']:.1f}%: the transfer from the iiwa's camera."]
    other = summary.get("transfer_compare_model")
    if other:
        lines += ["", f"The model `{other['model_dir']}` is right on {100 * other['accuracy']:.1f}% of the same views."]
    lines += ["",
             "| object | learned snapshots | learning accuracy | UR5 views accuracy | platform angle | p_true initial "
             "| p_true final | p_true max | reached 95% | final guess |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in summary["objects"]:
        learned = _fmt(r["learned_snapshots"], "{}")
        if r.get("train_views") is not None:
            learned += f" of {r['train_views']}"
        lines.append(f"| {r['object']} | {learned} | "
                     f"{_fmt(r['learning_accuracy'], '{:.2f}')} | {_fmt(r.get('transfer_accuracy'), '{:.2f}')} | "
                     f"{r['platform_angle_deg']:.0f} | "
                     f"{_fmt(r['initial_p_true'])} | {_fmt(r['final_p_true'])} | {_fmt(r['max_p_true'])} | "
                     f"{'yes' if r['reached_95'] else 'no'} | {r['final_guess']} "
                     f"({'correct' if r['correct_final'] else 'wrong'}) |")
    lines += ["", f"Recognition: {summary['recognition']['correct_final']} of {len(summary['objects'])} final "
                  f"guesses correct, {summary['recognition']['reached_95']} reached 95%, "
                  f"{summary['recognition']['p_true_rose']} ended with the correct class's probability more than "
                  f"{RISE_MARGIN} above the initial view's."]
    return "\n".join(lines) + "\n"


def run(args) -> dict:
    """Check the options, learn, recognise, write the summary; returns it."""
    object_set = resolve_object_set(args.objects, builtin_object_set())
    names = chosen_objects(object_set, args.only, args.first)
    angles = platform_angles(args.seed, len(names))
    camera = CameraParams(width=args.width, height=args.height)
    scenarios = {n: Scenario(object_set=str(object_set), object=n, platform_angle_deg=a, seed=args.seed + i,
                             camera=camera) for i, (n, a) in enumerate(zip(names, angles))}
    for scenario in scenarios.values():
        validate_scenario(scenario)
    check_view_counts(args.train_views, args.test_views, args.scan_sec, args.rate,
                      names=("--train-views", "--test-views"), span="--scan-sec x --rate")
    if args.transfer_views < 0:
        raise ValueError(f"--transfer-views must be >= 0, got {args.transfer_views}")
    with errors_by_flag():  # RecognitionParams' own checks, naming --stall-sec and --duration
        params = recognition_params("nn_esc", "gabor", args.duration, {"nn_esc_stall_sec": args.stall_sec})
    compare = None
    if args.compare_model is not None:
        compare = load_recognizer_model("gabor", check_model_dir("gabor", args.compare_model, "--compare-model"))
        missing = sorted(set(names) - set(compare.class_names))
        if missing:
            raise ValueError(f"--compare-model {args.compare_model} does not know {missing}")
        if not args.transfer_views:
            raise ValueError("--compare-model needs --transfer-views > 0")
    out = make_out_dir(args.out)
    learning_dir, recognition_dir = out / "learning", out / "recognition"

    learning = run_learning_protocol(learning_dir, object_set=object_set, only=names, seed=args.seed,
                                     train_views=args.train_views, test_views=args.test_views, width=args.width,
                                     height=args.height, rate_hz=args.rate, disparity=args.disparity,
                                     scan_sec=args.scan_sec, mask_object=not args.paper_window,
                                     progress=not args.no_progress)
    model_dir = check_model_dir("gabor", learning_dir / MODEL_FOLDER)
    model = load_recognizer_model("gabor", model_dir)
    runs = {}
    for name, scenario in scenarios.items():
        runs[name] = run_recognition(scenario, params, model, out_dir=recognition_dir / name)
        r = runs[name]
        print(f"{name}: p_true {r['initial_p_true']:.2f} at the initial view, final guess {r['final_guess']} "
              f"({'correct' if r['correct_final'] else 'wrong'}), 95% reached: {r['stopped_at_95']}")
    rows = object_rows(names, learning, learning_dir, runs, recognition_dir)
    transfer = (transfer_accuracy(model, object_set, names, camera, args.transfer_views, args.seed)
                if args.transfer_views else None)
    for row in rows:
        row["transfer_accuracy"] = transfer["per_object"].get(row["object"]) if transfer else None
    summary = {
        "object_set": str(object_set),
        "model_dir": str(model_dir),
        "learning_dir": str(learning_dir),
        "recognition_dir": str(recognition_dir),
        "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "learning": {"em": learning["rows"]["em"], "label_image": learning["rows"]["label_image"],
                     "segmentation_iou": learning["segmentation_iou"]},
        "transfer": transfer,
        "transfer_compare_model": (dict(transfer_accuracy(compare, object_set, names, camera, args.transfer_views,
                                                          args.seed), model_dir=str(args.compare_model))
                                   if compare is not None else None),
        "recognition": {"runs": len(rows), "correct_final": sum(r["correct_final"] for r in rows),
                        "reached_95": sum(bool(r["reached_95"]) for r in rows),
                        "p_true_rose": sum(r["final_p_true"] > r["initial_p_true"] + RISE_MARGIN for r in rows)},
        "objects": rows,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "summary.md").write_text(format_summary(summary))
    print(format_summary(summary))
    print(f"results in {out}/")
    return summary


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    with command_errors(parser, argv):  # bad input or Ctrl-C: a message, no traceback
        run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
