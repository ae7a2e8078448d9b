"""The ``av-drake train-recognizer`` command line (see :mod:`av_drake.recognition.training`).

Imports the training module inside the functions: ``training`` re-exports these names.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from av_drake.experiment_common import folder_path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``train-recognizer`` options to ``parser``."""
    from av_drake.perception.bag_of_features import BagOfFeaturesParams
    from av_drake.recognition.training import ViewSampling

    d, s = BagOfFeaturesParams(), ViewSampling()
    parser.add_argument("--recognizer", default="bof",
                        help="bof (bag of features, the default) or gabor (Gabor-jet SVM, "
                             "object region from the depth image)")
    parser.add_argument("--objects", type=Path, default=None,
                        help="object-set YAML (default: the built-in set)")
    parser.add_argument("--out", type=folder_path, required=True, help="model folder to write")
    parser.add_argument("--only", nargs="+", default=None, metavar="NAME",
                        help="train on these objects of the set only")
    parser.add_argument("--seed", type=int, default=0, help="seed of the views and of training (>= 0)")
    parser.add_argument("--n-train", type=int, default=80, help="training views per object")
    parser.add_argument("--n-calib", type=int, default=40, help="calibration views per object")
    parser.add_argument("--n-test", type=int, default=40, help="held-out test views per object")
    parser.add_argument("--width", type=int, default=s.width)
    parser.add_argument("--height", type=int, default=s.height)
    parser.add_argument("--fov-y-deg", type=float, default=s.fov_y_deg)
    parser.add_argument("--radius", type=float, default=None,
                        help=f"viewsphere radius (m; default bof {s.radius}, gabor a UR5 run's)")
    parser.add_argument("--elevation", type=float, nargs=2, default=None, metavar=("MIN", "MAX"),
                        help=f"elevation band (deg; default bof {list(s.elevation_range_deg)}, gabor a UR5 run's)")
    parser.add_argument("--platform-angles", type=int, default=s.n_platform_angles,
                        help="platform angles per object")
    parser.add_argument("--vocabulary-size", type=int, default=d.vocabulary_size)
    parser.add_argument("--max-features", type=int, default=d.max_features,
                        help="SIFT keypoints kept per image (0: all)")
    parser.add_argument("--image-scale", type=float, default=d.image_scale,
                        help="resize factor before SIFT, in (0, 1]")
    parser.add_argument("--svm-c", type=float, default=None, help=f"SVM C (default bof {d.svm_c})")
    parser.add_argument("--plot-grid", type=int, nargs=2, default=[24, 4], metavar=("N_AZ", "N_EL"),
                        help="recognizability plot grid (0 0: no plot)")
    parser.add_argument("--lighting", nargs="+", default=["nominal"], metavar="PRESET",
                        help="lighting presets of the training and calibration views (default: nominal; "
                             "e.g. nominal low grazing)")
    parser.add_argument("--test-lighting", nargs="+", default=["nominal"], metavar="PRESET",
                        help="presets of the held-out test views; prints the accuracy per preset "
                             "(e.g. nominal dim side)")
    parser.add_argument("--normalize", default=d.normalize,
                        help="illumination normalisation before SIFT: none (default), stretch, clahe, "
                             "stretch_clahe")
    parser.add_argument("--contrast-threshold", type=float, default=d.contrast_threshold,
                        help=f"SIFT contrast threshold (default OpenCV's {d.contrast_threshold}; the "
                             "protocol's cached recognizer uses 0.002; docs/recognition_studies.md, "
                             "\"Light\")")
    parser.add_argument("--encoding", default=d.encoding,
                        help="histogram encoding: hard (the paper's nearest-word counts, default) or soft_sqrt "
                             "(kernel codebook over --soft-neighbours words, then the square root)")
    parser.add_argument("--soft-neighbours", type=int, default=d.soft_neighbours)
    parser.add_argument("--blur-sigma", type=float, default=d.blur_sigma,
                        help="Gaussian blur (px) of the grey image before SIFT (default 0: none)")
    parser.add_argument("--gamma-scale", type=float, default=d.gamma_scale,
                        help="factor on the RBF width's 'scale' rule (default 1)")
    parser.add_argument("--colour-weight", type=float, default=d.colour_weight, metavar="W",
                        help="weight of a hue histogram appended to each SIFT descriptor (default 0: grey "
                             "SIFT only, as the paper; docs/recognition_studies.md, \"Colour\")")
    parser.add_argument("--white-balance", default=d.white_balance, metavar="METHOD",
                        help="white balance of the colour image before the features: grey_pixels or none "
                             "(default none; the protocol's cached recognizer uses grey_pixels)")
    parser.add_argument("--depth-edge-m", type=float, default=d.depth_edge_m, metavar="M",
                        help="drop the SIFT keypoints whose neighbourhood spans this much depth (m), e.g. an "
                             "occluder's rim (default 0: keep every keypoint, as the paper)")
    parser.add_argument("--noise-frames", type=int, default=0,
                        help="estimate the f_g noise from this many jittered renders per held-out view "
                             "and store it in the model (>= 2; default 0: no estimate)")
    parser.add_argument("--noise-views", type=int, default=3,
                        help="held-out views per object for the f_g noise estimate")
    parser.add_argument("--augment", nargs="*", default=[], metavar="NAME",
                        help="augmentations of the training and calibration views: photometric (random "
                             "exposure), erase (random erasing, a grey rectangle), erase_colour (a rectangle of a random colour); "
                             "each adds one copy per view (default none)")
    parser.add_argument("--like-runs", action="store_true",
                        help="bof: train as a run's cached recognizer is trained (its features, lighting, noise "
                             "estimate, and a UR5 run's camera, radius and elevation band), so that "
                             "`recognize --model DIR` uses it without a warning; only --objects, --only, --seed, "
                             "--n-train/--n-calib/--n-test and --plot-grid may be given with it")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run, option_defaults={a.dest: a.default for a in parser._actions},
                        option_flags={f: a.dest for a in parser._actions for f in a.option_strings})


def run(args: argparse.Namespace) -> int:
    """Train from parsed ``train-recognizer`` arguments; print the held-out accuracy."""
    from av_drake.paths import builtin_object_set
    from av_drake.perception.bag_of_features import BagOfFeaturesParams
    from av_drake.recognition.recognizers import check_recognizer
    from av_drake.recognition.training import ViewSampling, train_recognizer

    if args.seed < 0:
        raise ValueError(f"--seed must be a non-negative int, got {args.seed}")
    for flag, value in (("--width", args.width), ("--height", args.height)):
        if value < 8:  # the feature extractor's smallest working image
            raise ValueError(f"{flag} must be at least 8 pixels, got {value}")
    check_model_out(Path(args.out))
    if check_recognizer(args.recognizer) == "gabor":
        from av_drake.recognition.gabor_training import run_gabor

        if args.augment:
            raise ValueError("--augment applies to the bof recognizer only, not --recognizer gabor")

        return print_report(run_gabor(args))
    if args.like_runs:
        return print_report(_train_like_runs(args))
    d, s = BagOfFeaturesParams(), ViewSampling()
    report = train_recognizer(
        args.objects if args.objects is not None else builtin_object_set(),
        args.out,
        n_train=args.n_train,
        n_calib=args.n_calib,
        n_test=args.n_test,
        seed=args.seed,
        sampling=ViewSampling(
            width=args.width,
            height=args.height,
            fov_y_deg=args.fov_y_deg,
            radius=args.radius if args.radius is not None else s.radius,
            elevation_range_deg=tuple(args.elevation) if args.elevation else s.elevation_range_deg,
            n_platform_angles=args.platform_angles,
        ),
        params=BagOfFeaturesParams(
            vocabulary_size=args.vocabulary_size,
            max_features=args.max_features,
            image_scale=args.image_scale,
            svm_c=args.svm_c if args.svm_c is not None else d.svm_c,
            normalize=args.normalize,
            contrast_threshold=args.contrast_threshold,
            encoding=args.encoding,
            soft_neighbours=args.soft_neighbours,
            blur_sigma=args.blur_sigma,
            gamma_scale=args.gamma_scale,
            colour_weight=args.colour_weight,
            white_balance=args.white_balance,
            depth_edge_m=args.depth_edge_m,
        ),
        objects=args.only,
        plot_azimuths=args.plot_grid[0],
        plot_elevations=args.plot_grid[1],
        progress=not args.no_progress,
        lighting=args.lighting,
        test_lighting=args.test_lighting,
        noise_frames=args.noise_frames,
        noise_views=args.noise_views,
        augment=args.augment,
    )
    return print_report(report)


#: The options ``--like-runs`` leaves as they are (the rest it sets: it refuses them given).
_LIKE_RUNS_FREE = ("recognizer", "objects", "out", "only", "seed", "n_train", "n_calib", "n_test", "plot_grid",
                   "no_progress", "like_runs", "func", "option_defaults", "help", "command")


def _given_options(args) -> list:
    """The options given on the command line (``args.argv``, set by ``av-drake``'s main; a
    flag's unique prefix counts, as argparse takes it), else those that differ from their
    defaults, in the parser's order."""
    flags = args.option_flags
    argv = getattr(args, "argv", None)
    if argv is None:
        return [k for k, v in vars(args).items() if v != args.option_defaults.get(k, v)]
    given = set()
    for token in argv:
        name = token.split("=", 1)[0]
        hits = {flags[f] for f in flags if f == name} or {flags[f] for f in flags
                                                          if name.startswith("--") and f.startswith(name)}
        if len(hits) == 1:
            given |= hits
    return [d for d in dict.fromkeys(flags.values()) if d in given]


def _train_like_runs(args):
    """The ``--like-runs`` training: the cached recognizer's options and a UR5 run's views."""
    from av_drake.paths import builtin_object_set
    from av_drake.recognition.gabor_training import default_sampling
    from av_drake.recognition.model_cache import TEST_LIGHTING, TrainingOptions
    from av_drake.recognition.training import train_recognizer

    given = [k for k in _given_options(args) if k not in _LIKE_RUNS_FREE]
    if given:
        raise ValueError(f"--like-runs sets the training itself; drop {', '.join('--' + k.replace('_', '-') for k in given)}")
    options = TrainingOptions()
    return train_recognizer(
        args.objects if args.objects is not None else builtin_object_set(), args.out, n_train=args.n_train,
        n_calib=args.n_calib, n_test=args.n_test, seed=args.seed, sampling=default_sampling(),
        params=options.bof_params(), objects=args.only, plot_azimuths=args.plot_grid[0],
        plot_elevations=args.plot_grid[1], progress=not args.no_progress, lighting=options.lighting,
        test_lighting=TEST_LIGHTING, noise_frames=options.noise_frames, augment=options.augment)


def check_model_out(out: Path) -> None:
    """``--out`` must be a new or empty folder, or a model folder (whose model is then replaced,
    with a warning): a folder of other files (a run's, say) is refused before any rendering."""
    if not out.is_dir():
        return
    files = sorted(p.name for p in out.iterdir())
    if "model.json" in files:
        print(f"warning: replacing the model in {out}", file=sys.stderr)
    elif files:
        raise ValueError(f"--out {out} holds other files ({', '.join(files[:4])}{', ...' if len(files) > 4 else ''}), "
                         "not a model: give a new or empty folder, or a model folder to replace")


def print_report(report) -> int:
    """Print a training report (model folder, held-out accuracy per class); return 0."""
    k = len(report.class_names)
    print(f"model written to {report.model_dir} ({k} classes, {report.seconds:.1f} s)")
    print(f"held-out accuracy: {report.accuracy:.3f} on {report.n_test * k} test views (chance {1 / k:.3f})")
    width = max(len(n) for n in report.class_names)
    for name, acc in report.per_class_accuracy.items():
        line = f"  {name:<{width}}  test acc {acc:.2f}"
        if report.mean_correct_probability:
            line += f"  mean P(correct) over grid {report.mean_correct_probability[name]:.2f}"
        print(line)
    if report.plot_path:
        print(f"recognizability plot: {report.plot_path}")
    noise = _noise_of(report.model_dir)
    if noise:
        print(f"f_g noise (std over {noise['frames_per_view']} jittered frames, median of {noise['views']} "
              f"views): {noise['std_median']:.4f}")
    if getattr(report, "accuracy_by_lighting", None):
        for light, acc in report.accuracy_by_lighting.items():
            print(f"held-out accuracy under {light} light: {acc:.3f} ({report.n_test * k} views)")
    return 0


def _noise_of(model_dir):
    """The ``fg_noise`` metadata of a saved bag-of-features model, or None."""
    import json

    path = Path(model_dir) / "model.json"
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text()).get("metadata", {}).get("fg_noise")
    except (ValueError, AttributeError):
        return None
