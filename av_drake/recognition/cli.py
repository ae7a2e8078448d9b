"""Command lines of active recognition: one run (``av-drake recognize``,
``examples/recognition_diagram.py``) and the protocol (``av-drake experiments recognition``).

Options are checked before anything is trained or simulated, each error naming the bad
option; the numeric checks are the parameters' own (``RecognitionParams``).
"""

import argparse
import contextlib
import dataclasses as dc
import sys
from pathlib import Path

from av_drake.batch.runner import add_batch_arguments, batch_options
from av_drake.perception.augment import AUGMENTATIONS
from av_drake.experiment_common import (
    add_objects_argument, check_methods, check_object_names, check_turns, finish_batch, folder_path,
    make_out_dir, non_negative_int, positive_float, resolve_object_set, warn_about_object, warn_about_objects)
from av_drake.recognition.loop import FG_CLASSES, OPTIMIZERS, STOP_RULES
from av_drake.recognition.model_cache import TrainingOptions, ensure_recognizer
from av_drake.recognition.protocol import (
    BUDGET_SEC, CONDITIONS, METHODS, PLATFORM_ANGLES, RUN_OPTIONS, check_conditions, check_lighting_methods,
    recognition_params, run_protocol, write_report)
from av_drake.recognition.recognizers import RECOGNIZERS, check_model_dir, load_recognizer_model
from av_drake.recognition.run import run_recognition, training_mismatch
from av_drake.recognition.scene import check_recognition_scene, job_scenario, scene_overrides
from av_drake.station import Scenario, load_scenario


def add_run_arguments(parser) -> None:
    """Options of one active-recognition run."""
    add_scenario_argument(parser, "the run's flags override its object, platform angle, occluder.enabled "
                                  "(--occlusion), lighting and seed")
    parser.add_argument("--object", default=None, help="object name in the set (default: the scenario's, else the "
                                                       "set's first)")
    add_objects_argument(parser, "the scenario's, else the built-in set")
    parser.add_argument("--platform-angle", type=float, default=None,
                        help="platform rotation (deg; default: the scenario's, else 0)")
    parser.add_argument("--occlusion", action=argparse.BooleanOptionalAction, default=None,
                        help="put the occluder in front of the object, or (--no-occlusion) leave it out "
                             "(default: the scenario's occluder.enabled, else none)")
    parser.add_argument("--lighting", default=None,
                        help="a lighting preset: nominal, dim, side (the protocol's), low, grazing, overhead "
                             "(default: the scenario's, else nominal)")
    parser.add_argument("--optimizer", default="nn_esc", help=f"one of {', '.join(OPTIMIZERS)}")
    parser.add_argument("--seed", type=int, default=None,
                        help="seeds the initial velocity direction (default: the scenario's, else 0)")
    parser.add_argument("--duration", type=positive_float, default=BUDGET_SEC, help=f"time budget (simulated s; default {BUDGET_SEC:g}, the paper's)")
    parser.add_argument("--out", type=folder_path, default=Path("runs/recognition"), help="run folder")
    add_recognizer_arguments(parser)
    add_option_arguments(parser)
    parser.add_argument("--meshcat", action="store_true", help="serve the scene on localhost")
    parser.add_argument("--html", type=Path, default=None, help="save a standalone Meshcat recording")
    parser.add_argument("--trace", action="store_true",
                        help="also write optimizer_trace.csv (objective parts, NN-ESC state per loop sample)")
    parser.add_argument("--no-progress", action="store_true")


def add_scenario_argument(parser, overrides: str) -> None:
    """``--scenario FILE``: the base world (:mod:`av_drake.recognition.scene`)."""
    parser.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                        help=f"scenario YAML: the world (occluder shape and pose, camera, ...); {overrides}")


def base_scenario(args) -> Scenario:
    """The ``--scenario`` file's Scenario (checked: the UR5 cell), or the default world."""
    return check_recognition_scene(load_scenario(args.scenario) if args.scenario is not None else Scenario())


def run_scenario(args) -> Scenario:
    """The one run's validated Scenario: ``--scenario`` under the flags given."""
    base = base_scenario(args)
    object_set = resolve_object_set(args.objects, base.object_set_path())
    return job_scenario(scene_overrides(base), object_set=object_set,
                        object=base.object if args.object is None else args.object,
                        platform_angle_deg=base.platform_angle_deg if args.platform_angle is None
                        else args.platform_angle,
                        occlusion=base.occluder.enabled if args.occlusion is None else args.occlusion,
                        lighting=base.lighting if args.lighting is None else args.lighting,
                        seed=base.seed if args.seed is None else args.seed)


def add_option_arguments(parser) -> None:
    """Options of the protocol runs (issue #13); the training defaults are TrainingOptions()'s."""
    parser.add_argument("--fg-scale", default=RUN_OPTIONS["fg_scale"],
                        help="auto (default: noise for nn_esc if the model carries an f_g noise estimate, as the "
                             "cached recognizers do, else margin), noise (f_g scaled by the model's own f_g noise "
                             "estimate so that delta_1 = 3 noise stds, for every optimizer) or margin (f_g in SVM "
                             "margin units)")
    parser.add_argument("--eq8", default="nested",
                        help="NN-ESC output (eq. 8): nested (default) or paper (u = (u1+u2, u2+u3))")
    parser.add_argument("--fg-filter", type=float, default=0.0, metavar="SEC",
                        help="NN-ESC only: time constant (s) of a first-order low-pass filter on f_g before "
                             "the objective (default 0: unfiltered, the paper's eq. 14)")
    parser.add_argument("--restart-mode", default=RUN_OPTIONS["restart_mode"],
                        help="NN-ESC only: what a restart (best class changed) does: keep (default: only the "
                             "reference restarts, the direction is kept), initial (back to the first direction, "
                             "eq. 9) or redraw (as initial, in a new seeded random direction)")
    parser.add_argument("--time-arc", type=float, default=0.0, metavar="DEG",
                        help="NN-ESC only: eq. 16 as the paper words it (maximum and tau_p per NN-ESC cycle, a new "
                             "maximum must beat the old by 3 noise stds, tau_o = time to travel DEG of the viewsphere); "
                             "default 0: off")
    parser.add_argument("--no-class-restart", action="store_true",
                        help="NN-ESC only: a best-class change does not restart the NN-ESC and its objective "
                             "(default: it does, as in the paper)")
    parser.add_argument("--evidence", type=float, default=RUN_OPTIONS["nn_esc_evidence"], metavar="K",
                        help="NN-ESC only: add K delta_1 per doubling of the image's local features to f_g "
                             "(the evidence f_g rests on; default 0: off, eq. 14)")
    parser.add_argument("--stall-sec", type=float, default=RUN_OPTIONS["nn_esc_stall_sec"], metavar="S",
                        help="NN-ESC only: after S s without the objective rising by delta_1, an escape leg "
                             "towards the least visited part of the workspace (not in the paper; default "
                             f"{RUN_OPTIONS['nn_esc_stall_sec']:g}; 0: off, the paper's NN-ESC)")
    parser.add_argument("--leg-sec", type=float, default=RUN_OPTIONS["nn_esc_leg_sec"], metavar="S",
                        help="NN-ESC only: the escape leg's duration at the NN-ESC's speed "
                             f"(default {RUN_OPTIONS['nn_esc_leg_sec']:g}; with --stall-sec)")
    parser.add_argument("--stop-on", choices=STOP_RULES, default=RUN_OPTIONS["stop_on"],
                        help="what ends a run before its budget: the object's own class at 95%% (true_class, "
                             "the default: the paper's experiment, which knows the object) or the most "
                             "probable class at 95%%, whichever it is (best_class: what a deployed system can do)")
    parser.add_argument("--class-margin", type=float, default=RUN_OPTIONS["class_margin"], metavar="P",
                        help="hysteresis of the most probable class: it changes only when a rival's filtered "
                             "probability leads by more than P (default 0: the arg-max)")
    parser.add_argument("--noise-multiple", type=float, default=RUN_OPTIONS["nn_esc_noise_multiple"], metavar="K",
                        help="NN-ESC only: with the noise scale, delta_1 sits K noise standard deviations wide "
                             f"(default {RUN_OPTIONS['nn_esc_noise_multiple']:g})")
    parser.add_argument("--fg-class", choices=FG_CLASSES, default=RUN_OPTIONS["nn_esc_fg_class"],
                        help="NN-ESC only: f_g is the hyperplane distance of the most probable class (best, "
                             "the default, eq. 14) or the largest over the classes in the image (max)")
    parser.add_argument("--occlusion-edge-m", type=float, default=RUN_OPTIONS["occlusion_edge_m"], metavar="M",
                        help="bof recognizer: drop the SIFT keypoints on a depth edge of M (m) or more between two "
                             "surfaces of the viewsphere's object region, e.g. an occluder's rim "
                             f"(default {RUN_OPTIONS['occlusion_edge_m']:g}; 0: every keypoint, as the paper)")
    d = TrainingOptions()
    parser.add_argument("--train-lighting", nargs="+", default=list(d.lighting), metavar="PRESET",
                        help="lighting presets of the cached bof recognizer's training views "
                             f"(default {' '.join(d.lighting)}, which leaves out the protocol's test lights dim "
                             "and side; training on a test light makes that row no longer a test of unseen light)")
    parser.add_argument("--normalize", default=d.normalize,
                        help="illumination normalisation before SIFT of the cached bof recognizer: none "
                             f"stretch, clahe, stretch_clahe (default {d.normalize})")
    parser.add_argument("--contrast-threshold", type=float, default=d.contrast_threshold,
                        help=f"SIFT contrast threshold of the cached bof recognizer (default {d.contrast_threshold}; "
                             "OpenCV's is 0.04)")
    parser.add_argument("--noise-frames", type=int, default=d.noise_frames,
                        help="jittered frames per held-out view for the cached recognizer's f_g noise "
                             f"estimate (default {d.noise_frames}; 0: none)")
    parser.add_argument("--vocabulary-size", type=int, default=d.vocabulary_size,
                        help=f"visual words of the cached bof recognizer (default {d.vocabulary_size})")
    parser.add_argument("--max-features", type=int, default=d.max_features,
                        help=f"SIFT keypoints kept per image by the cached bof recognizer (default {d.max_features})")
    parser.add_argument("--encoding", default=d.encoding,
                        help=f"histogram encoding of the cached bof recognizer: hard (the paper's) or soft_sqrt "
                             f"(default {d.encoding})")
    parser.add_argument("--blur-sigma", type=float, default=d.blur_sigma,
                        help=f"Gaussian blur (px) before SIFT of the cached bof recognizer (default {d.blur_sigma}; 0: none)")
    parser.add_argument("--gamma-scale", type=float, default=d.gamma_scale,
                        help=f"factor on the RBF width rule of the cached bof recognizer (default {d.gamma_scale})")
    parser.add_argument("--augment", nargs="*", default=list(d.augment), metavar="NAME",
                        help=f"augmentations of the cached bof recognizer's training views: {', '.join(AUGMENTATIONS)} "
                             f"(default: {' '.join(d.augment) or 'none'}; each adds one copy per view)")
    parser.add_argument("--colour-weight", type=float, default=d.colour_weight, metavar="W",
                        help="weight of a hue histogram appended to each SIFT descriptor of the cached bof "
                             f"recognizer (default {d.colour_weight}; 0: grey SIFT only, as the paper)")
    parser.add_argument("--white-balance", default=d.white_balance, metavar="METHOD",
                        help=f"white balance before the cached bof recognizer's features: grey_pixels or none "
                             f"(default {d.white_balance})")
    parser.add_argument("--depth-edge-m", type=float, default=d.depth_edge_m, metavar="M",
                        help="the cached bof recognizer drops SIFT keypoints whose neighbourhood spans this much "
                             f"depth (m) (default {d.depth_edge_m:g}; 0: keeps every keypoint, as the paper)")


def run_options_of(args) -> dict:
    """The protocol's run options (``RUN_OPTIONS``) of the parsed options."""
    return dict(fg_scale=args.fg_scale, output_form=args.eq8, nn_esc_fg_filter_sec=args.fg_filter,
                restart_mode=args.restart_mode, nn_esc_time_arc_deg=args.time_arc,
                nn_esc_class_restart=not args.no_class_restart, class_margin=args.class_margin,
                nn_esc_evidence=args.evidence, occlusion_edge_m=args.occlusion_edge_m,
                nn_esc_noise_multiple=args.noise_multiple, nn_esc_fg_class=args.fg_class,
                nn_esc_stall_sec=args.stall_sec, nn_esc_leg_sec=args.leg_sec, stop_on=args.stop_on)


def flag_names(message: str) -> str:
    """``message`` with the parameter fields the flags set named by their flags
    (``RecognitionParams.nn_esc_stall_sec`` -> ``--stall-sec``)."""
    flags = {**NN_ESC_ONLY_FLAGS, "fg_scale": "--fg-scale", "class_margin": "--class-margin",
             "occlusion_edge_m": "--occlusion-edge-m", "stop_on": "--stop-on", "duration_sec": "--duration"}
    for field, flag in sorted(flags.items(), key=lambda kv: -len(kv[0])):
        for owner in ("RecognitionParams", "NnEscParams"):
            message = message.replace(f"{owner}.{field}", flag)
    for field in sorted((f.name for f in dc.fields(TrainingOptions)), key=len, reverse=True):
        flag = "--train-lighting" if field == "lighting" else "--" + field.replace("_", "-")
        message = message.replace(f"TrainingOptions.{field}", flag).replace(f"TrainingOptions: {field}", flag)
    return message


@contextlib.contextmanager
def errors_by_flag():
    """A ValueError inside names the parameter fields by their flags (:func:`flag_names`)."""
    try:
        yield
    except ValueError as e:
        raise ValueError(flag_names(str(e))) from None


def training_options(args):
    """The TrainingOptions of the parsed options (ValueError naming a bad one by its flag)."""
    with errors_by_flag():
        return TrainingOptions(lighting=tuple(args.train_lighting), normalize=args.normalize,
                               contrast_threshold=args.contrast_threshold, noise_frames=args.noise_frames,
                               vocabulary_size=args.vocabulary_size, max_features=args.max_features,
                               encoding=args.encoding, blur_sigma=args.blur_sigma, gamma_scale=args.gamma_scale,
                               augment=tuple(args.augment), colour_weight=args.colour_weight,
                               white_balance=args.white_balance, depth_edge_m=args.depth_edge_m)


def check_training_options_for(recognizer, model_dir, options) -> None:
    """Training options need the cached bof recognizer: refuse them with a given model or gabor."""
    if options != TrainingOptions() and (recognizer != "bof" or model_dir is not None):
        raise ValueError("--train-lighting, --normalize, --contrast-threshold, --noise-frames, --vocabulary-size, "
                         "--max-features, --encoding, --blur-sigma, --gamma-scale, --augment, --colour-weight, "
                         "--white-balance and --depth-edge-m train the cached bof recognizer; they do not apply with --model or "
                         "--recognizer gabor")


def add_recognizer_arguments(parser) -> None:
    """``--recognizer`` and ``--model``: which recognizer, trained where."""
    parser.add_argument("--recognizer", default="bof",
                        help=f"one of {', '.join(RECOGNIZERS)}: bag of features (default) or Gabor-jet SVM")
    parser.add_argument("--model", type=Path, default=None,
                        help="trained model folder (bof: default the cached one for the set, trained if "
                             "missing; gabor: required, a saved Gabor-jet classifier)")


def run_from_args(args) -> dict:
    """Validate the options (clear errors, before any simulation), then run once."""
    from av_drake.diagram_io import start_meshcat

    scenario = run_scenario(args)
    check_bof_only_options(args)
    with errors_by_flag():
        params = recognition_params(args.optimizer, args.recognizer, args.duration, run_options_of(args))
    check_nn_esc_only_options(args)
    model_dir = check_model_dir(params.recognizer, args.model)
    options = training_options(args)
    check_training_options_for(params.recognizer, model_dir, options)
    make_out_dir(args.out)
    name = warn_about_object(scenario, params.radius)
    if model_dir is None:
        model_dir = ensure_recognizer(scenario.object_set_path(), scenario.camera, params.radius,
                                      options=options, progress=not args.no_progress)
    model = load_recognizer_model(params.recognizer, model_dir)
    if name not in model.class_names:
        print(f"warning: {name!r} is not one of the classes of the model in {model_dir} "
              f"({', '.join(model.class_names)}): the run cannot succeed", file=sys.stderr)
    mismatch = training_mismatch(model, scenario, params)
    if mismatch:
        print(f"warning: the model in {model_dir} was trained on other views than this run's camera "
              f"({'; '.join(mismatch)}); its probabilities may not hold here", file=sys.stderr)
    meshcat = start_meshcat() if (args.meshcat or args.html) else None
    summary = run_recognition(scenario, params, model, out_dir=args.out, meshcat=meshcat, html=args.html,
                              trace=args.trace, model_dir=model_dir)
    print(summary_line(summary))
    print(f"results in {args.out}/")
    return summary


#: The run options (``RUN_OPTIONS``) that change only the NN-ESC, and their flags.
NN_ESC_ONLY_FLAGS = {"output_form": "--eq8", "nn_esc_fg_filter_sec": "--fg-filter", "restart_mode": "--restart-mode",
                     "nn_esc_time_arc_deg": "--time-arc", "nn_esc_class_restart": "--no-class-restart",
                     "nn_esc_evidence": "--evidence", "nn_esc_noise_multiple": "--noise-multiple",
                     "nn_esc_fg_class": "--fg-class", "nn_esc_stall_sec": "--stall-sec",
                     "nn_esc_leg_sec": "--leg-sec"}


def check_nn_esc_only_options(args) -> None:
    """ValueError naming an NN-ESC-only flag given to a run of another optimizer (it would
    change nothing): an option off its ``RUN_OPTIONS`` default. In a protocol batch they
    apply to its NN-ESC runs, so only one run is checked."""
    if args.optimizer == "nn_esc":
        return
    options = run_options_of(args)
    given = [flag for key, flag in NN_ESC_ONLY_FLAGS.items() if options[key] != RUN_OPTIONS[key]]
    if given:
        raise ValueError(f"{', '.join(given)} change only the NN-ESC, not --optimizer {args.optimizer}")


def check_bof_only_options(args) -> None:
    """ValueError for ``--occlusion-edge-m`` off its default with a recognizer other than bof
    (it drops SIFT keypoints; a Gabor-jet recognizer has none)."""
    if args.recognizer != "bof" and args.occlusion_edge_m != RUN_OPTIONS["occlusion_edge_m"]:
        raise ValueError(f"--occlusion-edge-m applies to the bof recognizer only, not --recognizer {args.recognizer}")


def summary_line(summary) -> str:
    """The console line of one run. An object the model has no class for has no p_true and
    no correct guess: the line says so instead of printing a number."""
    p_true = summary.get("initial_p_true")
    known = p_true is not None
    initial = f"p_true {p_true:.2f}" if known else "not a class of the model"
    verdict = ("correct" if summary["correct_final"] else "wrong") if known else "the object is not a class"
    t95 = summary["time_to_95"]
    reached = f"reached at t = {t95:.2f} s" if summary["stopped_at_95"] and t95 is not None else "not reached"
    # The final guess is the class of the highest probability measured in the run (the paper's
    # rule); when another class is the most probable at the end, the line says so.
    best = summary.get("final_best_class")
    if best is not None and best != summary["final_guess"] and summary.get("final_p_best") is not None:
        verdict += (f": the class of the highest probability seen; at the end {best} is the most probable, "
                    f"p {summary['final_p_best']:.2f}")
    return (f"{summary['object']} ({summary['recognizer']} recognizer): initial guess {summary['initial_guess']} "
            f"({initial}), final guess {summary['final_guess']} ({verdict}), "
            f"95% {reached} ({summary.get('stop_on', 'best_class').replace('_', ' ')}), "
            f"{summary['sim_time']:.1f} s simulated in {summary['wall_time']:.1f} s, "
            f"steps past a workspace bound: {summary['steps_past_bound']}")


def add_protocol_arguments(parser) -> None:
    """Options of ``av-drake experiments recognition``."""
    parser.add_argument("--out", type=folder_path, required=True, help="batch folder (results.jsonl, table.md)")
    add_scenario_argument(parser, "each run sets its object, platform angle, occluder.enabled, lighting and seed")
    add_objects_argument(parser, "the scenario's, else the built-in set")
    parser.add_argument("--only", nargs="+", default=None, metavar="NAME", help="these objects of the set only")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), help=f"subset of {' '.join(METHODS)}")
    parser.add_argument("--angles", nargs="+", type=float, default=list(PLATFORM_ANGLES),
                        help="platform angles (deg)")
    parser.add_argument("--conditions", nargs="+", default=list(CONDITIONS), metavar="CONDITION",
                        help="subset of " + " ".join(c.replace(" ", "-") for c in CONDITIONS) + " (default all)")
    parser.add_argument("--duration", type=positive_float, default=BUDGET_SEC, help=f"time budget per run (simulated s; default {BUDGET_SEC:g}, the paper's)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="base seed of the initial directions")
    add_recognizer_arguments(parser)
    add_option_arguments(parser)
    parser.add_argument("--report-only", action="store_true",
                        help="only rewrite table.md from the runs already in results.jsonl")
    add_batch_arguments(parser)


def protocol_from_args(args) -> int:
    """Validate the protocol options, run (or resume) the batch, print the table."""
    methods = check_methods(args.methods, METHODS)
    base = base_scenario(args)
    object_set = resolve_object_set(args.objects, base.object_set_path())
    check_object_names(object_set, args.only)
    conditions = check_conditions(args.conditions)
    check_turns("--angles", args.angles)
    note = check_lighting_methods(methods, conditions)
    if note:
        print(note, file=sys.stderr)
    if args.report_only:
        print(write_report(args.out))
        return 0
    run_options = run_options_of(args)
    check_bof_only_options(args)
    with errors_by_flag():
        recognition_params("nn_esc", args.recognizer, args.duration, run_options)  # its checks name bad values
    model_dir = check_model_dir(args.recognizer, args.model)
    options = training_options(args)
    check_training_options_for(args.recognizer, model_dir, options)
    scene = scene_overrides(base)
    for angle in args.angles:
        job_scenario(scene, object_set=object_set, object="", platform_angle_deg=angle, occlusion=True,
                     lighting="nominal", seed=0)
    batch = batch_options(args)
    make_out_dir(args.out)
    warn_about_objects(object_set, args.only, radius=recognition_params("nn_esc", args.recognizer, args.duration,
                                                                        run_options).radius,
                       fov_y_deg=base.camera.fov_y_deg)
    results = run_protocol(args.out, object_set=object_set, objects=args.only, methods=methods,
                           angles=args.angles, duration_sec=args.duration, base_seed=args.seed,
                           recognizer=args.recognizer, model_dir=model_dir, run_options=run_options,
                           training=options, conditions=conditions, scene=scene, **batch)
    return finish_batch(args.out, results)
