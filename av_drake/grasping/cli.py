"""Command lines of active grasping: one run (``av-drake grasp``, ``examples/grasp_diagram.py``)
and the protocol (``av-drake experiments grasping``).

Options are checked before anything is simulated, each error naming the bad option.
"""

import dataclasses
import math
import sys
from pathlib import Path

from av_drake.batch.runner import add_batch_arguments, batch_options
from av_drake.experiment_common import (
    add_objects_argument, check_methods, check_object_names, check_turns, check_unique, finish_batch, folder_path,
    make_out_dir, non_negative_int, resolve_object_set, warn_about_object, warn_about_objects)
from av_drake.grasping.params import (
    INITIAL_POSES_DEG, OPTIMIZER_ALIASES, OPTIMIZERS, SEARCH_BUDGET_SEC, GraspingParams)
from av_drake.grasping.protocol import (
    INITIAL_VIEW_RULES, METHODS, ORIENTATIONS_DEG, rule_initial_view, run_grasp_protocol, write_report)
from av_drake.grasping.run import run_grasping
from av_drake.grasping.scene import base_grasp_scenario, grasp_job_scenario, grasp_scene_overrides
from av_drake.paths import default_grasp_object_set
from av_drake.station import Scenario
from av_drake._checks import is_real


def add_run_arguments(parser) -> None:
    """Options of one active-grasping run."""
    parser.add_argument("--out", type=folder_path, default=Path("runs/grasping"), help="run folder")
    parser.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                        help="scenario YAML: the grasping cell's world (camera, lighting, the arm's start, ...); "
                             "the flags override its object, orientation, seed and object set")
    parser.add_argument("--object", default=None,
                        help="object name in the set (default: the scenario's, else the set's first)")
    add_objects_argument(parser, "the scenario's, else the household grasping set")
    parser.add_argument("--orientation", type=float, default=None,
                        help="object yaw on the turntable (deg; default: the scenario's platform_angle_deg, else 0)")
    parser.add_argument("--initial-pose", type=int, default=0,
                        help=f"initial camera pose index, one of {list(range(len(INITIAL_POSES_DEG)))} "
                             f"(default 0; fixed views: {_fixed_views_text()})")
    parser.add_argument("--initial-views", default="fixed", choices=INITIAL_VIEW_RULES,
                        help="what --initial-pose indexes: fixed (default) views, or hard: the protocol's "
                             "lowest-quality reachable views for this object and orientation (to rerun a "
                             "line of `experiments grasping`)")
    parser.add_argument("--initial-view", nargs=2, type=float, default=None, metavar=("AZ", "EL"),
                        help="start from this view instead (azimuth, elevation deg; the fixed views are at azimuth "
                             f"{GraspingParams().initial_azimuth_deg:g} plus their offset)")
    parser.add_argument("--optimizer", default="nn_esc",
                        help=f"one of {', '.join(OPTIMIZERS)} ('none' is an old name of 'passive'; default nn_esc)")
    parser.add_argument("--budget", type=float, default=SEARCH_BUDGET_SEC,
                        help=f"viewpoint-search time budget (simulated s, default {SEARCH_BUDGET_SEC:g})")
    parser.add_argument("--seed", type=non_negative_int, default=None,
                        help="seeds the initial velocity direction (default: the scenario's, else 0)")
    parser.add_argument("--meshcat", action="store_true", help="serve the scene on localhost")
    parser.add_argument("--html", type=Path, default=None, help="save a standalone Meshcat recording")


def _scenario_from_args(args) -> Scenario:
    """The run's validated Scenario: ``--scenario`` (or the default cell) under the flags given."""
    base = base_grasp_scenario(args.scenario)
    object_set = resolve_object_set(args.objects, base.object_set_path())
    orientation = base.platform_angle_deg if args.orientation is None else args.orientation
    if not math.isfinite(orientation):
        raise ValueError(f"--orientation must be finite, got {orientation!r}")
    return grasp_job_scenario(grasp_scene_overrides(base), object_set=object_set,
                              object=base.object if args.object is None else args.object,
                              orientation_deg=orientation, seed=base.seed if args.seed is None else args.seed)


def grasping_warnings(objects, params: GraspingParams) -> list:
    """What the grasping cell cannot do with ``objects``, one sentence each: wider everywhere
    than the open fingers (``params.approach_opening``) or than the widest grasp between
    contacts (``params.max_opening``, :func:`~av_drake.station.objects.grasp_width_warnings`),
    a collision shape filled where the object is concave
    (:func:`~av_drake.station.grasp_collision.collision_fill_warnings`)."""
    from av_drake.station.grasp_collision import collision_fill_warnings
    from av_drake.station.objects import grasp_width_warnings

    return (grasp_width_warnings(objects, params.approach_opening, params.max_opening)
            + collision_fill_warnings(objects, params.station.collision_slab, params.station.support_tile))


def warn_for_grasping(object_set, names, params: GraspingParams) -> None:
    """Print (to stderr) :func:`grasping_warnings` for the objects among ``names`` (None: all)."""
    from av_drake.station.objects import load_object_set

    objects = load_object_set(object_set)
    chosen = objects if not names else [spec for spec in objects if spec.name in names]
    for warning in grasping_warnings(chosen, params):
        print(f"warning: {warning}", file=sys.stderr, flush=True)


def run_from_args(args) -> dict:
    """Validate the options (clear errors, before any simulation), then run once."""
    from av_drake.diagram_io import start_meshcat

    scenario = _scenario_from_args(args)
    params = _params_from_args(args.optimizer, args.initial_pose, args.budget)
    view = getattr(args, "initial_view", None)
    if view is not None and getattr(args, "initial_views", "fixed") != "fixed":
        raise ValueError("--initial-view and --initial-views hard exclude each other")
    if view is None:
        view = rule_initial_view(scenario, params, getattr(args, "initial_views", "fixed"))
    if view is not None:
        try:
            params = dataclasses.replace(params, initial_view=(float(view[0]), float(view[1])))
        except ValueError as e:
            raise ValueError(str(e).replace("GraspingParams.initial_view", "--initial-view")) from None
    make_out_dir(args.out)
    warn_for_grasping(scenario.object_set_path(), [warn_about_object(scenario, params.radius)], params)
    meshcat = start_meshcat() if (args.meshcat or args.html) else None
    summary = run_grasping(scenario, params, out_dir=args.out, meshcat=meshcat, html=args.html)
    print(run_summary_line(summary))
    print(f"results in {args.out}/")
    return summary


#: Why a decided grasp was not executed, in words (``grasp_status`` of the summary).
REJECTION_HINTS = {
    "touches_border": " (the silhouette touches the image border: is the object larger than the camera's "
                      "view at the search's radius?)",
    "empty": " (no object pixels in the image)",
    "too_wide": " (wider than the gripper opens)",
    "too_narrow": " (narrower than the gripper closes)",
    "no_clearance": " (the fingers would hit the turntable)",
}


def run_summary_line(summary: dict) -> str:
    """The one-line account of a run that ``av-drake grasp`` prints.

    A run without a decision (``decision_time`` None, or the executor's -1 of older summaries)
    says so in words; a dropped object and a diverged contact solve are named, with their time.
    """
    cycles = summary.get("cycles", 0)
    cycles_text = f"{cycles} NN-ESC cycle(s)" if summary.get("optimizer", "nn_esc") == "nn_esc" else \
        f"{cycles} cycle(s) of {summary.get('optimizer')}"
    decision = summary.get("decision_time")
    if decision is not None and decision >= 0:
        ended = {"cycle": ", the cycle rule", "budget": f", the search budget of "
                 f"{summary.get('search_budget_sec', 0):g} s reached"}.get(summary.get("search_ended_by"), "")
        search = (f"grasp quality {summary['initial_quality']:.3f} -> {summary['final_quality']:.3f}, "
                  f"decided at t = {decision:.2f} s after {cycles_text}{ended}")
    else:
        search = (f"initial grasp quality {summary['initial_quality']:.3f}; no grasp decided "
                  f"(after {cycles_text})")
    parts = [f"{summary['object']}: {'grasped' if summary['success'] else 'not grasped'} "
             f"(lift {summary['object_lift']:.3f} m, final phase {summary['final_phase']})", search]
    status = summary.get("grasp_status")
    if decision is not None and decision >= 0 and status not in (None, "ok"):
        parts.append(f"the decided grasp was not executed: {status}" + REJECTION_HINTS.get(status, ""))
    if summary.get("dropped_time") is not None:
        parts.append(f"object dropped at t = {summary['dropped_time']:.2f} s (run stopped)")
    if summary.get("physics_error"):
        parts.append(f"stopped by the contact solver: {summary['physics_error']}")
    parts.append(f"{summary['sim_time']:.1f} s simulated in {summary['wall_time']:.1f} s")
    return "; ".join(parts)


def _fixed_views_text() -> str:
    return ", ".join(f"{i}: azimuth offset {a:g}, elevation {e:g} deg" for i, (a, e) in enumerate(INITIAL_POSES_DEG))


def _params_from_args(optimizer, initial_pose, budget) -> GraspingParams:
    """GraspingParams from the options; its own checks, worded with the options' names."""
    if not is_real(budget) or not budget > 0:
        # optimize_budget_sec may be 0 inside (the passive baseline); the option may not.
        raise ValueError(f"--budget must be a positive number of seconds, got {budget!r}")
    try:
        return GraspingParams(optimizer=optimizer, initial_pose=initial_pose, optimize_budget_sec=float(budget))
    except ValueError as e:
        message = str(e).replace("GraspingParams.initial_pose", "--initial-pose").replace(
            "GraspingParams.optimize_budget_sec", "--budget")
        raise ValueError(message) from None


def add_protocol_arguments(parser) -> None:
    """Options of ``av-drake experiments grasping``."""
    parser.add_argument("--out", type=folder_path, required=True, help="batch folder (results.jsonl, table.md)")
    parser.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                        help="scenario YAML: the grasping cell's world for every run (camera, lighting, the arm's "
                             "start, ...); each run sets its object, orientation and seed")
    add_objects_argument(parser, "the scenario's, else the household grasping set")
    parser.add_argument("--only", nargs="+", default=None, metavar="NAME", help="these objects of the set only")
    parser.add_argument("--methods", nargs="+", default=list(METHODS),
                        help=f"subset of {' '.join(METHODS)} ('none' is an old name of 'passive')")
    parser.add_argument("--orientations", nargs="+", type=float, default=list(ORIENTATIONS_DEG),
                        help="object orientations on the turntable (deg)")
    parser.add_argument("--initial-poses", nargs="+", type=int, default=[0, 1],
                        help=f"initial camera pose indices (of {list(range(len(INITIAL_POSES_DEG)))})")
    parser.add_argument("--budget", type=float, default=SEARCH_BUDGET_SEC,
                        help="viewpoint-search budget per run (simulated s)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="base seed of the initial directions")
    parser.add_argument("--initial-views", default="hard", choices=INITIAL_VIEW_RULES,
                        help="hard (default): the lowest-quality reachable views of a grid (README); "
                             f"fixed: {_fixed_views_text()}")
    parser.add_argument("--report-only", action="store_true",
                        help="only rewrite table.md from the runs already in results.jsonl")
    add_batch_arguments(parser)


def add_quality_arguments(parser) -> None:
    """Options of ``av-drake experiments grasp-quality``."""
    parser.add_argument("--out", type=folder_path, required=True, help="batch folder (results.jsonl, quality.md)")
    add_objects_argument(parser, "the household grasping set")
    parser.add_argument("--only", nargs="+", default=None, metavar="NAME", help="these objects of the set only")
    parser.add_argument("--grasps", type=int, default=60, help="number of grasps (random views and orientations)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the views and orientations")
    parser.add_argument("--bins", type=int, default=10, help="equal-count quality bins of the table (10: deciles)")
    parser.add_argument("--report-only", action="store_true",
                        help="only rewrite quality.md from the runs already in results.jsonl")
    add_batch_arguments(parser)


def quality_from_args(args) -> int:
    """Validate the options, run (or resume) the quality study, print quality.md."""
    from av_drake.grasping.quality_study import run_quality_study, write_quality_report

    if args.bins < 1:
        raise ValueError(f"--bins must be >= 1, got {args.bins}")
    if args.report_only:
        print(write_quality_report(args.out, args.bins))
        return 0
    if args.grasps < 1:
        raise ValueError(f"--grasps must be >= 1, got {args.grasps}")
    object_set = resolve_object_set(args.objects, default_grasp_object_set())
    check_object_names(object_set, args.only)
    options = batch_options(args)
    make_out_dir(args.out)
    print(run_quality_study(args.out, grasps=args.grasps, seed=args.seed, object_set=object_set,
                            objects=args.only, bins=args.bins, **options))
    return 0


def protocol_from_args(args) -> int:
    """Validate the protocol options, run (or resume) the batch, print the table."""
    if args.report_only:
        print(write_report(args.out))
        return 0
    methods = check_methods(args.methods, METHODS, aliases=OPTIMIZER_ALIASES)
    bad = [p for p in args.initial_poses if p not in range(len(INITIAL_POSES_DEG))]
    if bad:
        raise ValueError(f"unknown initial pose(s) {bad}; use {list(range(len(INITIAL_POSES_DEG)))}")
    check_turns("--orientations", args.orientations)
    check_unique("--initial-poses", args.initial_poses)
    for pose in args.initial_poses:
        _params_from_args("nn_esc", pose, args.budget)
    base = base_grasp_scenario(args.scenario)
    object_set = resolve_object_set(args.objects, base.object_set_path())
    check_object_names(object_set, args.only)
    scene = grasp_scene_overrides(base)
    options = batch_options(args)
    make_out_dir(args.out)
    warn_about_objects(object_set, args.only, radius=GraspingParams().radius, fov_y_deg=base.camera.fov_y_deg)
    warn_for_grasping(object_set, args.only, GraspingParams())
    results = run_grasp_protocol(args.out, object_set=object_set, objects=args.only, methods=methods,
                                 orientations=args.orientations, initial_poses=args.initial_poses,
                                 optimize_budget_sec=args.budget, base_seed=args.seed,
                                 initial_views=args.initial_views, scene=scene, **options)
    return finish_batch(args.out, results)
