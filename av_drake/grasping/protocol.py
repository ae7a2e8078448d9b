"""The Table II protocol of active grasping, through the resumable batch runner.

The grid: object x 3 orientations 120 deg apart x 2 initial views (by default the hard views of
:mod:`av_drake.grasping.views`), NN-ESC stopped after one cycle against grasping from the
initial view and against a random walk at NN-ESC's speed for the same budget. ``run_grasp_protocol`` writes
``results.jsonl`` (one line per run) and ``table.md``.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np

from av_drake.batch.report import markdown_table, paired_comparison_table
from av_drake.batch.runner import load_results, run_batch, run_seed
from av_drake.batch.stats import paired_comparisons, wilson_interval
from av_drake.experiment_common import _set_tail, check_folder_object_set, folder_object_set, make_out_dir
from av_drake.grasping.params import (
    INITIAL_POSES_DEG, OPTIMIZER_ALIASES, OPTIMIZERS, SEARCH_BUDGET_SEC, GraspingParams)
from av_drake.grasping.run import run_grasping
from av_drake.paths import default_grasp_object_set, display_path
from av_drake.grasping.scene import grasp_job_scenario
from av_drake.station import load_object_set
from av_drake.station.objects import object_set_digest

ORIENTATIONS_DEG = (0.0, 120.0, 240.0)
METHODS = OPTIMIZERS
METHOD_LABELS = {"nn_esc": "NN-ESC (active)", "passive": "initial view (baseline)",
                 "random_walk": "random walk (baseline)"}
#: Table II of Calli et al. (2018), successful / total experiments of NN-ESC, for the report
#: only (beside objects of the same name; nothing else reads it).
PAPER_TABLE_II = {"box": "6/6", "spray_bottle": "5/6", "wine_glass": "2/2", "table_tennis_racket": "2/6",
                  "beer_bottle": "2/2", "water_bottle": "2/2", "overall": "19/24"}
#: How the protocol chooses its initial views (see grasping_job).
INITIAL_VIEW_RULES = ("fixed", "hard")
TABLE_TITLE = "# Active grasping protocol (Table II)\n\n"
#: What makes a run's condition (with the batch's base seed, its seed).
CONDITION_KEYS = ("object", "orientation_deg", "initial_pose")
#: The pairing of the methods in the table's test: the condition, its seed, the search budget
#: and the initial-view rule (so pooled batches of several pair run for run).
PAIR_KEYS = (*CONDITION_KEYS, "seed", "optimize_budget_sec", "initial_views")


def grasping_job(params: dict) -> dict:
    """One protocol run from its job dict (top-level, so worker processes import it).

    Keys: ``object_set, object, orientation_deg, initial_pose, optimizer, seed`` and
    optionally ``optimize_budget_sec``, ``initial_views`` (``"fixed"``: the poses of
    ``INITIAL_POSES_DEG``, the default; ``"hard"``: :mod:`av_drake.grasping.views`'s rule,
    ``initial_pose`` indexing its views) or ``initial_view`` ((azimuth, elevation) deg), and
    ``scene`` (:func:`~av_drake.grasping.scene.grasp_scene_overrides`: the world's fields that
    differ from the default cell's; none: the default cell).
    Returns the run's summary.
    """
    scenario = grasp_job_scenario(params.get("scene"), object_set=params["object_set"], object=params["object"],
                                  orientation_deg=params["orientation_deg"], seed=params["seed"])
    kw = dict(optimizer=params["optimizer"], initial_pose=int(params["initial_pose"]),
              optimize_budget_sec=float(params.get("optimize_budget_sec", SEARCH_BUDGET_SEC)))
    view = params.get("initial_view")
    grasping = GraspingParams(**kw)
    if view is None:
        view = rule_initial_view(scenario, grasping, params.get("initial_views", "fixed"))
    if view is not None:
        grasping = dataclasses.replace(grasping, initial_view=(float(view[0]), float(view[1])))
    # The set's content beside its path (not a job key, so the run ids stay those of earlier
    # versions): a folder holds the runs of one object set (check_folder_object_set).
    return dict(run_grasping(scenario, grasping), object_set_sha256=object_set_digest(params["object_set"]))


def rule_initial_view(scenario, params: GraspingParams, rule: str):
    """The initial view (azimuth, elevation) deg of ``params.initial_pose`` under an
    ``INITIAL_VIEW_RULES`` rule: None for ``fixed`` (the pose's own view), else the pose's
    hard view of :mod:`av_drake.grasping.views` for this scenario (object, orientation)."""
    if rule not in INITIAL_VIEW_RULES:
        raise ValueError(f"initial_views must be one of {INITIAL_VIEW_RULES}, got {rule!r}")
    if rule == "fixed":
        return None
    from av_drake.grasping.loop import scorer_params_for
    from av_drake.grasping.views import hard_initial_views
    from av_drake.station import MakeStation

    station = MakeStation(scenario, physics=params.station)
    return hard_initial_views(station, params, scorer_params_for(station, params),
                              count=len(INITIAL_POSES_DEG))[int(params.initial_pose)]


#: The name the batch runner called before the job took its dict directly.
grasping_job_from_dict = grasping_job


#: Job keys that say where an input lies, not what it is (``run_batch``'s ``relocatable``): a
#: folder's runs resume from another clone, whose object set has another path.
RELOCATABLE_KEYS = ("object_set",)


def grasp_protocol_jobs(object_set, *, objects=None, methods=METHODS, orientations=ORIENTATIONS_DEG,
                        initial_poses=(0, 1), base_seed=0, optimize_budget_sec=SEARCH_BUDGET_SEC,
                        initial_views="hard", scene=None) -> list:
    """The run grid of Table II: object x orientation x initial pose, for each method.

    A run's seed is :func:`~av_drake.batch.runner.run_seed` of ``base_seed`` and its
    condition (object, orientation, initial pose): the same in any subset (``--only``), job
    order or number of workers, and the same for all methods of a condition (the passive
    baseline does not use it).  ``initial_views``, ``scene``: see :func:`grasping_job` (a job
    of the default cell carries no ``scene``, so its id is that of earlier versions).
    """
    if initial_views not in INITIAL_VIEW_RULES:
        raise ValueError(f"initial_views must be one of {INITIAL_VIEW_RULES}, got {initial_views!r}")
    methods = [OPTIMIZER_ALIASES.get(m, m) for m in methods]
    names = list(objects) if objects else list(load_object_set(object_set).names)
    conditions = [(o, a, p) for o in names for a in orientations for p in initial_poses]
    jobs = []
    for obj, angle, pose in conditions:
        seed = run_seed(base_seed, dict(object=obj, orientation_deg=float(angle), initial_pose=int(pose)))
        for method in methods:
            job = dict(object_set=str(object_set), object=obj, orientation_deg=float(angle),
                       initial_pose=int(pose), optimizer=method, seed=seed,
                       optimize_budget_sec=float(optimize_budget_sec), initial_views=initial_views)
            jobs.append(dict(job, scene=dict(scene)) if scene else job)
    return jobs


def grasp_protocol_table(results, paper=True) -> str:
    """Markdown tables: successes per object with 95% Wilson intervals, active and baseline
    side by side, and overall; then NN-ESC against the baseline on the same runs (McNemar).

    ``paper``: whether the runs are of the paper's objects (the built-in grasp set), so that
    the paper's Table II figure goes beside each of them, and its overall figure beside the
    overall row when every one of them is in the table; False: no paper column figures (a
    user's object named ``box`` is not the paper's box).
    """
    # Runs made before the passive baseline had its name say "none".
    # Lines older than the budget and initial-view keys were made with their defaults.
    ok = [{"optimize_budget_sec": SEARCH_BUDGET_SEC, "initial_views": "fixed", **r,
           "optimizer": OPTIMIZER_ALIASES.get(r["optimizer"], r["optimizer"])}
          for r in results if r.get("error") is None]
    objects = list(dict.fromkeys(r["object"] for r in ok))
    methods = [m for m in METHODS if any(r["optimizer"] == m for r in ok)]
    rows = []
    for name in objects + ["overall"]:
        row = {"object": name}
        for m in methods:
            runs = [r for r in ok if r["optimizer"] == m and (name == "overall" or r["object"] == name)]
            wins = sum(bool(r["success"]) for r in runs)
            if runs:
                lo, hi = wilson_interval(wins, len(runs))
                row[m] = f"{wins}/{len(runs)} [{100 * lo:.0f}, {100 * hi:.0f}]%"
            else:
                row[m] = "-"
            q = [r["final_quality"] for r in runs if r.get("final_valid")]
            row[f"{m}_q"] = float(np.mean(q)) if q else None
        # The paper's overall figure only beside (some of) the paper's objects.
        every_paper_object = all(o in objects for o in PAPER_TABLE_II if o != "overall")
        row["paper"] = (PAPER_TABLE_II.get(name, "–") if paper and (name != "overall" or every_paper_object)
                        else "–")
        rows.append(row)
    columns = ["object"] + [c for m in methods for c in (m, f"{m}_q")] + ["paper"]
    headers = ["object"] + [h for m in methods for h in (f"{METHOD_LABELS[m]}: grasped [95% CI]",
                                                          f"{METHOD_LABELS[m]}: mean grasp quality")] + [
        "paper, Table II (NN-ESC)"]
    table = markdown_table(rows, columns, headers=headers)
    pairs = paired_comparisons(ok, method_key="optimizer", pair_keys=PAIR_KEYS,
                               outcome=lambda r: bool(r["success"]), reference="nn_esc",
                               others=[m for m in methods if m != "nn_esc"], group=lambda r: "all objects")
    if not pairs:
        return table
    return (table + "\nCI: Wilson score interval. NN-ESC against each baseline on the same runs (same object, "
            "orientation, initial pose, seed, budget and initial-view rule), McNemar's exact test (two-sided "
            "binomial test on the runs where exactly one of the two grasped):\n\n"
            + paired_comparison_table(pairs, reference="nn_esc", outcome="grasped", group_header="objects"))


def _write_table(out: Path, results, *, object_set, n_runs, orientations, budget, methods, initial_views) -> str:
    """Write ``table.md`` (header, tables, diverged contact solves, wall time); return it."""
    digests = {r.get("object_set_sha256") for r in results} - {None}
    table = grasp_protocol_table([dict(r) for r in results],
                                 paper=_is_builtin_set(object_set, digests.pop() if len(digests) == 1 else None))
    ok = [dict(r, optimizer=OPTIMIZER_ALIASES.get(r.get("optimizer"), r.get("optimizer"))) for r in results]
    diverged = {m: sum(1 for r in ok if r.get("optimizer") == m and r.get("physics_error")) for m in methods}
    notes = "Runs ended by a diverged contact solve (counted as failures): " + ", ".join(
        f"{METHOD_LABELS[m]} {n}" for m, n in diverged.items()) + f"; {sum(diverged.values())} in all.\n"
    dropped = sum(1 for r in ok if r.get("dropped_time") is not None)
    notes += f"Runs stopped because the object fell off the turntable (failures): {dropped}.\n"
    wall = sum(float(r.get("wall_time_s") or r.get("wall_time") or 0.0) for r in ok)
    notes += f"Wall time of the runs: {wall:.0f} s in all (summed over workers).\n"
    if initial_views == "hard":
        views = ("hard initial views: per object and orientation, the two reachable views 60 deg apart in "
                 "azimuth of the lowest sum of grasp qualities on a 5 x 4 grid of the search's workspace "
                 "(av_drake/grasping/views.py; initial pose i = the i-th of the two, by increasing quality)")
    else:
        views = "initial poses (" + ", ".join(f"{i}: azimuth offset {a:g} deg, elevation {e:g} deg"
                                              for i, (a, e) in enumerate(INITIAL_POSES_DEG)) + ")"
    scene = results[0].get("scene") if results else None  # one scene per folder (check_folder_scene)
    scene_text = (f"Scene (the scenario fields that differ from the default cell): "
                  f"`{json.dumps(scene, sort_keys=True)}`.\n" if scene else "")
    text = (TABLE_TITLE + scene_text
            + f"Object set: `{display_path(object_set)}`; {n_runs} runs; orientations {list(orientations)} deg; "
            f"{views}; NN-ESC stopped after one cycle or {budget:g} s, the random walk after {budget:g} s.\n"
            "Success: the object is held more than 5 cm above the turntable 2 s after a 10 cm lift.\n\n"
            + table + "\n" + notes)
    (out / "table.md").write_text(text)
    return text


def run_grasp_protocol(out_dir, *, object_set=None, objects=None, methods=METHODS, orientations=ORIENTATIONS_DEG,
                       initial_poses=(0, 1), optimize_budget_sec=SEARCH_BUDGET_SEC, base_seed=0, initial_views="hard",
                       scene=None, progress=True, **batch) -> list:
    """Run (or resume) the grasping protocol into ``out_dir``; write results.jsonl and table.md.

    Returns the results lines of every job (see :func:`av_drake.batch.runner.run_batch`).
    """
    object_set = Path(object_set) if object_set else default_grasp_object_set()
    out = make_out_dir(out_dir)
    check_folder_object_set(out, object_set)
    check_folder_scene(out, scene)
    jobs = grasp_protocol_jobs(object_set, objects=objects, methods=methods, orientations=orientations,
                               initial_poses=initial_poses, base_seed=base_seed,
                               optimize_budget_sec=optimize_budget_sec, initial_views=initial_views, scene=scene)
    results = run_batch(grasping_job, jobs, out / "results.jsonl", progress=progress, relocatable=RELOCATABLE_KEYS,
                        **batch)
    # The table holds the folder's other runs of the same budget and initial views too (an earlier
    # batch's methods, objects or orientations), each run's newest line once.
    mine = {_placement_free_key(r) for r in results}
    others = {_placement_free_key(r): r for r in load_results(out / "results.jsonl")
              if r.get("error") is None and _placement_free_key(r) not in mine
              and r.get("optimize_budget_sec", 40.0) == optimize_budget_sec
              and r.get("initial_views", "fixed") == initial_views}
    lines = [*results, *others.values()]
    used = {OPTIMIZER_ALIASES.get(r["optimizer"], r["optimizer"]) for r in lines}
    _write_table(out, lines, object_set=object_set, n_runs=len(lines),
                 orientations=sorted({*orientations, *(r["orientation_deg"] for r in lines)}),
                 budget=optimize_budget_sec, methods=[m for m in METHODS if m in used], initial_views=initial_views)
    return results


def check_folder_scene(out: Path, scene) -> None:
    """ValueError if ``out``'s results were made in another scene than ``scene`` (None/{}: the
    default cell): a folder holds the runs of one scene, so its table never pools two worlds
    (their runs share seeds and would not pair)."""
    path = out / "results.jsonl"
    if not path.is_file():
        return
    wanted = dict(scene) if scene else {}
    for line in load_results(path):
        got = line.get("scene") or {}
        if got != wanted:
            raise ValueError(f"--out {out} holds runs of another scene ({json.dumps(got, sort_keys=True)} "
                             f"there, {json.dumps(wanted, sort_keys=True)} in this batch; {{}} is the default cell): "
                             "give each scene its own folder")


def _is_builtin_set(object_set, digest) -> bool:
    """Whether the runs are of the built-in grasp set (the paper's figures go beside only it)."""
    builtin = default_grasp_object_set()
    if digest is not None:
        return digest == object_set_digest(builtin)
    return _set_tail(object_set) == _set_tail(builtin)


#: The keys of a protocol job (grasp_protocol_jobs) besides the object set's path.
JOB_KEYS = ("object", "orientation_deg", "initial_pose", "optimizer", "seed", "optimize_budget_sec",
            "initial_views", "initial_view", "scene")


def _placement_free_key(line) -> str:
    """A results line's run, whatever folder its object set lay in (see write_report)."""
    return json.dumps([OPTIMIZER_ALIASES.get(line[k], line[k]) if k == "optimizer" else line.get(k)
                       for k in JOB_KEYS])


def write_report(out_dir) -> str:
    """Rewrite ``table.md`` from the runs already in ``results.jsonl``; return its text."""
    path = Path(out_dir) / "results.jsonl"
    if not path.is_file():
        raise ValueError(f"--report-only: {path} does not exist")
    results = [r for r in load_results(path) if r.get("error") is None]
    if not results:
        raise ValueError(f"--report-only: {path} has no finished run")
    # The newest line of each run counts; a run is its job without the object set's path, so
    # the same folder resumed from another clone (its lines name the other clone's path) is
    # not counted twice.
    object_set, digest = folder_object_set(results, out_dir)
    if not Path(object_set).is_file() and digest == object_set_digest(default_grasp_object_set()):
        object_set = default_grasp_object_set()  # made in another clone: this clone's copy of the same set
    latest = {_placement_free_key(r): r for r in results}
    results = list(latest.values())
    return _write_table(Path(out_dir), results, object_set=object_set, n_runs=len(results),
                        orientations=sorted({r["orientation_deg"] for r in results}),
                        budget=results[0].get("optimize_budget_sec", 40.0),
                        methods=[m for m in METHODS if any(OPTIMIZER_ALIASES.get(r["optimizer"], r["optimizer"]) == m
                                                           for r in results)],
                        initial_views=results[0].get("initial_views", "fixed"))
