"""The Table I protocol of active recognition, through the resumable batch runner.

The grid: every object x 6 platform angles x {no occlusion, occlusion} for NN-ESC and the
baselines, plus the same grid without occlusion under dim and side light for NN-ESC and
the passive baseline. ``run_protocol`` writes ``results.jsonl`` (one line per run) and
``table.md``.
"""

import json
import sys
import time
from pathlib import Path

from av_drake.batch.report import (
    markdown_table, mean_of, paired_comparison_table, percent_with_interval_of, summarize, total_of)
from av_drake.batch.stats import paired_comparisons
from av_drake.batch.runner import load_results, run_batch, run_seed
from av_drake.experiment_common import check_folder_object_set, make_out_dir
from av_drake.paths import builtin_object_set, display_path
from av_drake.recognition.fg_noise import NOISE_MULTIPLE, model_noise_std
from av_drake.recognition.loop import LEG_SEC, OPTIMIZERS, STALL_SEC, RecognitionParams
from av_drake.control.nn_esc import NnEscParams
from av_drake.recognition.model_cache import TrainingOptions, TrainingSize, ensure_recognizer
from av_drake.recognition.recognizers import check_model_dir, load_recognizer_model
from av_drake.recognition.run import run_recognition
from av_drake.recognition.scene import job_scenario
from av_drake.station import load_object_set
from av_drake.station.objects import object_set_digest

PLATFORM_ANGLES = tuple(range(0, 360, 60))
METHODS = OPTIMIZERS
#: What makes a run's condition (with the batch's base seed, its seed).
CONDITION_KEYS = ("object", "platform_angle_deg", "occlusion", "lighting")
#: The pairing of methods in the table's tests: the condition, its seed and the time budget
#: (batches of several ``--seed`` or ``--duration`` pooled in one results file pair run for run).
PAIR_KEYS = (*CONDITION_KEYS, "seed", "duration_sec")
#: The time budget of a results line without a ``duration_sec`` key (lines older than the key):
#: a fact about those lines, so a literal, not the current default below.
DEFAULT_DURATION_SEC = 30.0
#: A run's time budget unless one is given (the paper's 30 s, ``RecognitionParams``'s default).
BUDGET_SEC = RecognitionParams.duration_sec
TABLE_TITLE = "# Active recognition protocol\n\n"
#: The table's conditions: Table I's two, and the same grid without occlusion under dim and side light.
CONDITIONS = ("no occlusion", "occlusion", "dim light", "side light")


def condition_name(occlusion: bool, lighting: str) -> str:
    """The table's name of a run's condition, e.g. ``"occlusion"`` or ``"dim light"``."""
    return ("occlusion" if occlusion else "no occlusion") if lighting == "nominal" else f"{lighting} light"


def condition_settings(condition: str) -> tuple:
    """(occlusion, lighting) of a ``CONDITIONS`` name: the inverse of :func:`condition_name`."""
    for occlusion, lighting in ((False, "nominal"), (True, "nominal"), (False, "dim"), (False, "side")):
        if condition_name(occlusion, lighting) == condition:
            return occlusion, lighting
    raise ValueError(f"unknown condition {condition!r}; use one of {list(CONDITIONS)}")


def check_conditions(conditions) -> list:
    """``conditions`` as a list of ``CONDITIONS`` (ValueError naming an unknown or an empty choice).

    ``-`` and ``_`` stand for spaces, so ``no-occlusion`` and ``dim_light`` are accepted.
    """
    chosen = [str(c).replace("-", " ").replace("_", " ") for c in conditions]
    unknown = [c for c in chosen if c not in CONDITIONS]
    if unknown or not chosen:
        raise ValueError(f"--conditions must be a non-empty subset of "
                         f"{[c.replace(' ', '-') for c in CONDITIONS]}, got {list(conditions)}")
    return chosen


def line_duration_sec(line) -> float:
    """The time budget (s) of a job or results line: its ``duration_sec``, else the default."""
    return float(line.get("duration_sec", DEFAULT_DURATION_SEC))


def recognition_job(params: dict) -> dict:
    """One protocol run from its job dict (top-level, so worker processes import it).

    Keys: ``object_set, object, platform_angle_deg, occlusion, lighting, optimizer, seed,
    model_dir`` and optionally ``duration_sec``, ``recognizer`` (default ``bof``) and ``scene``
    (the base world, :func:`~av_drake.recognition.scene.scene_overrides`; default the default one).
    Returns the run's summary (its ``recognizer`` says which) and the object set's SHA-256
    (``object_set_sha256``, a result, not part of the job: a folder holds the runs of one set,
    :func:`~av_drake.experiment_common.check_folder_object_set`).
    """
    scenario = job_scenario(params.get("scene"), object_set=params["object_set"], object=params["object"],
                            platform_angle_deg=params["platform_angle_deg"], occlusion=params["occlusion"],
                            lighting=params["lighting"], seed=params["seed"])
    kind = params.get("recognizer", "bof")
    summary = run_recognition(scenario, job_recognition_params(params), load_recognizer_model(kind, params["model_dir"]))
    return dict(summary, object_set_sha256=object_set_digest(params["object_set"]))


def job_recognition_params(job) -> RecognitionParams:
    """The RecognitionParams of a job dict: an option it does not carry has its
    ``JOB_BASE_OPTIONS`` value (see :func:`non_default_run_options`)."""
    options = {**JOB_BASE_OPTIONS, **{k: job[k] for k in RUN_OPTIONS if k in job}}
    if float(options["nn_esc_stall_sec"]) == 0 and "nn_esc_leg_sec" not in job:
        options["nn_esc_leg_sec"] = LEG_SEC  # no escape leg: its length is moot (and carried by no such job)
    return recognition_params(job["optimizer"], job.get("recognizer", "bof"), line_duration_sec(job),
                              options)


#: Job keys that say where an input lies, not what it is (``run_batch``'s ``relocatable``).
RELOCATABLE_KEYS = ("object_set", "model_dir")
#: Options of a run beyond the grid, with their defaults.
RUN_OPTIONS = {"fg_scale": "auto", "output_form": "nested", "nn_esc_fg_filter_sec": 0.0,
               "restart_mode": "keep", "nn_esc_time_arc_deg": 0.0, "nn_esc_class_restart": True,
               "class_margin": 0.0, "nn_esc_evidence": 0.0, "occlusion_edge_m": 0.0,
               "nn_esc_noise_multiple": NOISE_MULTIPLE, "nn_esc_fg_class": "best",
               "nn_esc_stall_sec": STALL_SEC, "nn_esc_leg_sec": LEG_SEC, "stop_on": "true_class"}
#: The run options that change only the NN-ESC: a job of another optimizer never carries them
#: (its runs, and so its run ids, are the same whatever they are).
NN_ESC_ONLY_OPTIONS = ("output_form", "nn_esc_fg_filter_sec", "restart_mode", "nn_esc_time_arc_deg",
                       "nn_esc_class_restart", "nn_esc_evidence", "nn_esc_noise_multiple", "nn_esc_fg_class",
                       "nn_esc_stall_sec", "nn_esc_leg_sec")
#: The options a job's dict is relative to: a job carries an option only when it differs from
#: these, and a job or results line without an option's key was made with this value. They are
#: the defaults of the first versions (f_g in margin units until the noise scale became the
#: default, "auto"; the NN-ESC's class restart back to the first direction until "keep"; the
#: stop at the first class to reach 95% until the object's own, "true_class"; the NN-ESC without
#: the escape leg until ``STALL_SEC``; its 8 s leg until ``LEG_SEC`` became 12 s), so the run ids
#: and results lines of earlier versions keep their meaning.
JOB_BASE_OPTIONS = {**RUN_OPTIONS, "fg_scale": "margin", "restart_mode": "initial", "occlusion_edge_m": 0.0,
                    "stop_on": "best_class", "nn_esc_stall_sec": 0.0, "nn_esc_leg_sec": 8.0}
#: Run options that cannot change a ``passive`` run (the initial view only: the stop rule's
#: class at t = 0 decides nothing the outcome does not), which its jobs never carry.
NOT_PASSIVE_OPTIONS = ("stop_on",)


def recognition_params(optimizer, recognizer="bof", duration_sec=BUDGET_SEC, run_options=None) -> RecognitionParams:
    """The RecognitionParams of a run with the ``RUN_OPTIONS`` given (ValueError if unknown)."""
    options = {**RUN_OPTIONS, **(run_options or {})}
    unknown = sorted(set(options) - set(RUN_OPTIONS))
    if unknown:
        raise ValueError(f"unknown run options {unknown}; use {sorted(RUN_OPTIONS)}")
    return RecognitionParams(optimizer=optimizer, recognizer=recognizer, duration_sec=duration_sec,
                             fg_scale=options["fg_scale"],
                             nn_esc=NnEscParams(output_form=options["output_form"],
                                                restart_mode=options["restart_mode"]),
                             nn_esc_fg_filter_sec=float(options["nn_esc_fg_filter_sec"]),
                             nn_esc_time_arc_deg=float(options["nn_esc_time_arc_deg"]),
                             nn_esc_class_restart=bool(options["nn_esc_class_restart"]),
                             class_margin=float(options["class_margin"]),
                             nn_esc_evidence=float(options["nn_esc_evidence"]),
                             occlusion_edge_m=float(options["occlusion_edge_m"]),
                             nn_esc_noise_multiple=float(options["nn_esc_noise_multiple"]),
                             nn_esc_fg_class=str(options["nn_esc_fg_class"]),
                             nn_esc_stall_sec=float(options["nn_esc_stall_sec"]),
                             nn_esc_leg_sec=float(options["nn_esc_leg_sec"]),
                             stop_on=str(options["stop_on"]))


def job_option_keys(optimizer) -> list:
    """The ``RUN_OPTIONS`` a job of ``optimizer`` can carry: all for the NN-ESC, else all but
    the ``NN_ESC_ONLY_OPTIONS`` (and for ``passive`` the ``NOT_PASSIVE_OPTIONS`` too)."""
    return [k for k in RUN_OPTIONS if optimizer == "nn_esc" or k not in NN_ESC_ONLY_OPTIONS
            if optimizer != "passive" or k not in NOT_PASSIVE_OPTIONS]


def non_default_run_options(run_options, optimizer="nn_esc") -> dict:
    """The entries a job of ``optimizer`` carries: those of ``run_options`` (missing keys:
    ``RUN_OPTIONS``' defaults) among :func:`job_option_keys` that differ from ``JOB_BASE_OPTIONS``."""
    options = {**RUN_OPTIONS, **(run_options or {})}
    if float(options["nn_esc_stall_sec"]) == 0 and float(options["nn_esc_leg_sec"]) == LEG_SEC:
        # The escape leg off: its default length changes nothing, so the job does not carry it
        # (the ids of runs without the leg stay those of the versions with an 8 s default).
        options["nn_esc_leg_sec"] = JOB_BASE_OPTIONS["nn_esc_leg_sec"]
    return {k: options[k] for k in job_option_keys(optimizer) if JOB_BASE_OPTIONS[k] != options[k]}


#: The name the batch runner called before the job took its dict directly.
recognition_job_from_dict = recognition_job


def model_identity(model_dir) -> str:
    """What names a trained model in a run id: the SHA-256 of its arrays (``model.json``).

    The folder's path is not used, so a batch folder resumes with the same model trained
    in another cache or on another machine, and two models never share a run id.
    """
    try:
        doc = json.loads((Path(model_dir) / "model.json").read_text())
        return str(doc["arrays_sha256"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ValueError(f"model folder {model_dir}: no readable arrays_sha256 in model.json ({err})") from err


#: The methods of the lighting table (dim and side light): NN-ESC and its passive pair.
LIGHTING_METHODS = ("nn_esc", "passive")


def check_lighting_methods(methods, conditions) -> str:
    """ValueError if ``methods`` x ``conditions`` is no run at all because the lighting
    conditions run only ``LIGHTING_METHODS``; otherwise a note naming the methods those
    conditions leave out ("" if none)."""
    lighting = [c for c in conditions if condition_settings(c)[1] != "nominal"]
    left_out = [m for m in methods if m not in LIGHTING_METHODS]
    if lighting and len(lighting) == len(conditions) and len(left_out) == len(methods):
        raise ValueError(f"--conditions {' '.join(c.replace(' ', '-') for c in lighting)} run only "
                         f"{' and '.join(LIGHTING_METHODS)} (the lighting table), and --methods "
                         f"{' '.join(methods)} has neither: no run to do")
    if lighting and left_out:
        return (f"note: {', '.join(lighting)} run only {' and '.join(LIGHTING_METHODS)}; "
                f"{' '.join(left_out)} run in the nominal conditions only")
    return ""


def protocol_jobs(object_set, model_dir, *, objects=None, methods=OPTIMIZERS, angles=PLATFORM_ANGLES,
                  lighting_methods=LIGHTING_METHODS, base_seed=0, duration_sec=BUDGET_SEC,
                  recognizer="bof", run_options=None, training=None, conditions=CONDITIONS, scene=None) -> list:
    """The run grid: Table I (occlusion x angle x object) per method, plus a lighting table.

    ``conditions``: which of ``CONDITIONS`` to run (default all; the lighting conditions
    only for ``lighting_methods``).

    A ``gabor`` job carries ``recognizer: "gabor"``; a ``bof`` job has no such key. Every job
    carries ``model_sha256`` (:func:`model_identity`), the model's content. Likewise
    ``run_options`` (``RUN_OPTIONS``) and ``training`` (the non-default
    :class:`~av_drake.recognition.model_cache.TrainingOptions`, a dict) enter a job only when
    they are not the defaults.

    A run's seed is :func:`~av_drake.batch.runner.run_seed` of ``base_seed`` and its
    condition (object, angle, occlusion, lighting): the same in any subset (``--only``), any
    job order and any number of workers, and the same for every method of a condition, so
    the methods are compared on the same initial directions (the pairs of McNemar's test).
    """
    names = list(objects) if objects else list(load_object_set(object_set).names)
    model = model_identity(model_dir)
    wanted = check_conditions(conditions)
    conditions = [(o, a, *condition_settings(c)) for c in CONDITIONS if c in wanted for a in angles for o in names]
    jobs = []
    for obj, angle, occ, light in conditions:
        seed = run_seed(base_seed, dict(object=obj, platform_angle_deg=float(angle), occlusion=bool(occ),
                                        lighting=light))
        for method in (methods if light == "nominal" else [m for m in methods if m in lighting_methods]):
            jobs.append(dict(object_set=str(object_set), object=obj, platform_angle_deg=angle, occlusion=occ,
                             lighting=light, optimizer=method, seed=seed,
                             model_dir=str(model_dir), duration_sec=duration_sec))
            if recognizer != "bof":
                jobs[-1]["recognizer"] = recognizer
            jobs[-1].update(non_default_run_options(run_options, method))
            if training:
                jobs[-1]["training"] = dict(training)
            if scene:
                jobs[-1]["scene"] = dict(scene)
            # The model by its content too: a model retrained in the same folder is another model.
            jobs[-1]["model_sha256"] = model
    # Run the main comparison first (NN-ESC and passive, then the lighting table, then the
    # other baselines), so a batch stopped early has the most important rows complete.
    first = {"nn_esc": 0, "passive": 0}
    jobs.sort(key=lambda j: (first.get(j["optimizer"], 2) if j["lighting"] == "nominal" else 1))
    return jobs


def protocol_table(results) -> str:
    """Markdown table of the protocol results (one row per condition and method)."""
    ok = [r for r in results if r.get("error") is None]
    for r in ok:
        r["condition"] = condition_name(r["occlusion"], r["lighting"])
        r.setdefault("recognizer", "bof")
        r["duration_sec"] = line_duration_sec(r)  # results lines older than the budget's key
        r["time_to_95_if_success"] = r["time_to_95"] if r["success"] else None
        r["time_to_95_if_moved"] = r["time_to_95"] if (r["success"] and not r["initial_success"]) else None
    recognizers = sorted({r["recognizer"] for r in ok}, key=lambda k: (k != "bof", k))
    by = ["recognizer"] if len(recognizers) > 1 else []
    rows = summarize(ok, group_by=["condition", *by, "optimizer"], metrics={
        "initial": percent_with_interval_of("initial_success"),
        "reached_95": percent_with_interval_of("success"),
        "correct_final": percent_with_interval_of("correct_final"),
        "mean_time": mean_of("time_to_95_if_success"),
        "mean_time_moved": mean_of("time_to_95_if_moved"),
        "steps_past_bound": total_of("steps_past_bound"),
    })
    order = {m: i for i, m in enumerate(OPTIMIZERS)}
    cond_order = {c: i for i, c in enumerate(CONDITIONS)}
    rec_order = {k: i for i, k in enumerate(recognizers)}
    rows.sort(key=lambda r: (cond_order.get(r["condition"], 9), rec_order[r.get("recognizer", recognizers[0])],
                             order.get(r["optimizer"], 9)))
    table = markdown_table(
        rows, ["condition", *by, "optimizer", "n", "initial", "reached_95", "correct_final", "mean_time",
               "mean_time_moved", "steps_past_bound"],
        headers=["condition", *by, "method", "runs", "initial view 95% & correct (%) [95% CI]",
                 "reached 95% & correct (%) [95% CI]", "correct final guess (%) [95% CI]",
                 "mean time to 95% (s)", "mean time, initial view not enough (s)",
                 "steps past a workspace bound (total)"])
    pairs = []
    for rec in recognizers:
        found = paired_comparisons([r for r in ok if r["recognizer"] == rec], method_key="optimizer",
                                   pair_keys=PAIR_KEYS, outcome=lambda r: bool(r["success"]),
                                   reference="nn_esc", others=[m for m in OPTIMIZERS if m != "nn_esc"],
                                   group=lambda r: r["condition"])
        found.sort(key=lambda p: (cond_order.get(p["group"], 9), order.get(p["other"], 9)))
        pairs += [dict(p, group=p["group"] + (f" ({rec})" if by else ""), _key=cond_order.get(p["group"], 9))
                  for p in found]
    pairs.sort(key=lambda p: p.pop("_key"))  # by condition; stable: recognizers, then methods, within it
    if pairs:
        table += ("\nCI: Wilson score interval. NN-ESC against each baseline on the same runs (same object, "
                  "angle, occlusion, lighting, seed and time budget), reached 95% & correct, McNemar's exact test (two-sided "
                  "binomial test on the runs where exactly one of the two succeeded):\n\n"
                  + paired_comparison_table(pairs, reference="nn_esc", outcome="reached 95%"))
    if by:
        table += "\n" + recognizer_comparison(ok, recognizers, cond_order)
    return table + "\n" + per_angle_table(ok, by, cond_order, rec_order, order)


def per_angle_table(ok, by, cond_order, rec_order, order) -> str:
    """Reached 95% & correct per platform angle: "k/n" per condition, method (and recognizer)."""
    angles = sorted({float(r["platform_angle_deg"]) for r in ok})
    cells = {}
    for r in ok:
        key = (r["condition"], *([r["recognizer"]] if by else []), r["optimizer"])
        cell = cells.setdefault(key, {}).setdefault(float(r["platform_angle_deg"]), [0, 0])
        cell[0] += bool(r["success"])
        cell[1] += 1
    keys = sorted(cells, key=lambda k: (cond_order.get(k[0], 9), rec_order.get(k[1], 0) if by else 0,
                                        order.get(k[-1], 9)))
    head = ["condition", *(["recognizer"] if by else []), "method", *[f"{a:g} deg" for a in angles]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for k in keys:
        row = [f"{cells[k][a][0]}/{cells[k][a][1]}" if a in cells[k] else "–" for a in angles]
        lines.append("| " + " | ".join([*k, *row]) + " |")
    return "Reached 95% & correct per platform angle (runs that succeeded / runs):\n\n" + "\n".join(lines) + "\n"


def recognizer_comparison(ok, recognizers, cond_order) -> str:
    """McNemar's test of NN-ESC with the first recognizer against NN-ESC with each other one."""
    pairs = paired_comparisons([r for r in ok if r["optimizer"] == "nn_esc"], method_key="recognizer",
                               pair_keys=PAIR_KEYS, outcome=lambda r: bool(r["success"]),
                               reference=recognizers[0], others=recognizers[1:], group=lambda r: r["condition"])
    pairs.sort(key=lambda r: (cond_order.get(r["group"], 9), recognizers.index(r["other"])))
    if not pairs:
        return ""
    return (f"\nNN-ESC with the {recognizers[0]} recognizer against NN-ESC with the other recognizer on the same "
            "conditions (same object, angle, occlusion, lighting and initial direction), reached 95% & correct, "
            "McNemar's exact test:\n\n"
            + paired_comparison_table(pairs, reference=f"nn_esc ({recognizers[0]})", outcome="reached 95%",
                                      other_header="recognizer", other_label="nn_esc (that recognizer)"))


def check_folder_options(results, run_options, training, out_dir, scene=None, duration_sec=None) -> None:
    """ValueError if a results line was made with other run or training options or another
    base scene than these.

    ``training``: the non-default TrainingOptions as a dict (or None/empty); ``scene``: the
    jobs' ``scene`` (or None/empty); ``duration_sec``: the time budget (None: not checked), so
    a table never pools runs of two budgets. A line without an option's key was made with its
    default (results of earlier versions).
    """
    rest = {"training": dict(training) if training else None, "scene": dict(scene) if scene else None}
    for r in results:
        # A baseline's line is asked no NN-ESC-only option (earlier versions wrote them into
        # every job; they change nothing there).
        optimizer = r.get("optimizer")
        wanted = {**{k: None for k in job_option_keys(optimizer)}, **non_default_run_options(run_options, optimizer),
                  **rest}
        got = {k: r.get(k) for k in wanted}
        if duration_sec is not None and line_duration_sec(r) != float(duration_sec):
            raise ValueError(f"--out {out_dir} holds runs with a time budget of {line_duration_sec(r)} s "
                             f"(this batch: --duration {duration_sec:g}): give each budget its own folder")
        if got != wanted:
            def shown(key, value):  # a key a line lacks: the value it was made with
                return repr(JOB_BASE_OPTIONS[key]) if value is None and key in JOB_BASE_OPTIONS else \
                    ("the default" if value is None else repr(value))
            said = "; ".join(f"{k}: {shown(k, got[k])} there, {shown(k, wanted[k])} in this batch"
                             for k in wanted if got[k] != wanted[k])
            raise ValueError(f"--out {out_dir} holds {optimizer} runs made with other options ({said}): "
                             f"give these options their own folder")


def check_folder_exposure(lines, camera, out_dir) -> None:
    """ValueError if this batch's camera has the auto exposure (the default) and the folder
    holds runs of the fixed camera of earlier versions: their lines have no ``initial_exposure``
    and the same run ids (the default scene names no camera), so they would pass for today's."""
    if camera.auto_exposure is False:
        return
    old = sum(1 for r in lines if r.get("error") is None and "initial_exposure" not in r)
    if old:
        raise ValueError(f"--out {out_dir} holds {old} runs of the fixed-exposure camera (made before the camera's "
                         f"auto exposure): give this batch another folder (a scenario with camera: "
                         f"{{auto_exposure: false}} reruns the fixed camera, also in another folder)")


def check_one_model(lines, jobs, out_dir) -> None:
    """ValueError if the folder's runs of this recognizer used another model than ``jobs``.

    A folder holds one model per recognizer, named by its content (``model_sha256``, see
    :func:`model_identity`), so its table never mixes two models under one name.
    """
    if not jobs:
        return
    found = {r.get("model_sha256") for r in lines if r.get("error") is None}
    if found - {jobs[0]["model_sha256"]}:
        kind = jobs[0].get("recognizer", "bof")
        raise ValueError(f"--out {out_dir} holds {kind} runs made with another model (arrays SHA-256 "
                         f"{sorted(map(str, found))}; this batch: {jobs[0]['model_sha256']} in "
                         f"{jobs[0]['model_dir']}): give this model its own folder")


def latest_finished(lines) -> list:
    """The newest finished line of each run id among ``lines`` (a log keeps reruns)."""
    newest = {}
    for r in lines:
        if r.get("error") is None:
            newest[r["run_id"]] = r
    return list(newest.values())


def check_model_classes(model, model_dir, object_set, objects=None) -> None:
    """ValueError if an object the protocol runs is not a class of ``model`` (a ``--model``
    trained on another set: every run of that object would fail, and the table say nothing)."""
    names = list(objects) if objects else load_object_set(object_set).names
    missing = [n for n in names if n not in model.class_names]
    if missing:
        raise ValueError(f"--model {model_dir} knows the classes {list(model.class_names)}, not the objects "
                         f"{missing} of {display_path(object_set)}: give a model trained on this set (or leave "
                         "--model out: the set's cached recognizer)")


def run_protocol(out_dir, *, object_set=None, objects=None, methods=OPTIMIZERS, angles=PLATFORM_ANGLES,
                 duration_sec=BUDGET_SEC, base_seed=0, size: TrainingSize = TrainingSize(), progress=True,
                 recognizer="bof", model_dir=None, run_options=None,
                 training: TrainingOptions = TrainingOptions(), conditions=CONDITIONS, scene=None, **batch) -> list:
    """Run (or resume) the whole protocol into ``out_dir``; write results.jsonl and table.md.

    ``recognizer``/``model_dir``: see :func:`~av_drake.recognition.recognizers.check_model_dir`
    (``bof`` without a folder: the cached recognizer of the set, trained if missing, with
    the ``training`` options). ``run_options``: see ``RUN_OPTIONS``; a folder holds the runs
    of one set of options and one model per recognizer. Several recognizers may share a
    folder: each batch writes the table of its own runs beside the folder's runs of the other
    recognizers (one table, a ``recognizer`` column, NN-ESC compared across recognizers on
    the same conditions). ``conditions``: a subset of ``CONDITIONS``. ``scene``: the base
    world (:func:`~av_drake.recognition.scene.scene_overrides` of a Scenario; its camera is
    also the cached recognizer's); a folder holds the runs of one scene.
    Returns the results lines of every job (see :func:`av_drake.batch.runner.run_batch`).
    """
    object_set = Path(object_set) if object_set else builtin_object_set()
    model_dir = check_model_dir(recognizer, model_dir)
    # Training options describe the cached bof recognizer only, not a model folder given by the user.
    trained = training.non_default() if recognizer == "bof" and model_dir is None else None
    camera = job_scenario(scene, object_set=object_set, object="", platform_angle_deg=0.0, occlusion=False,
                          lighting="nominal", seed=0).camera
    noise_scale = recognition_params("nn_esc", recognizer, duration_sec, run_options).fg_scale == "noise"  # checks
    check_conditions(conditions)
    # The folder's own refusals (another set, options, scene or camera) before any training,
    # which takes minutes. A model given with --model is not retrained when the set is edited:
    # the lines' digest tells the folder's runs of the old content from the new.
    path = Path(out_dir) / "results.jsonl"
    check_folder_object_set(Path(out_dir), object_set)
    before = load_results(path) if path.is_file() else []
    mine = [r for r in before if r.get("recognizer", "bof") == recognizer]
    check_folder_options(mine, run_options, trained, out_dir, scene, duration_sec)
    check_folder_exposure(mine, camera, out_dir)
    if model_dir is None:
        model_dir = ensure_recognizer(object_set, camera, RecognitionParams().radius, size=size,
                                      options=training, progress=progress)
    jobs = protocol_jobs(object_set, model_dir, objects=objects, methods=methods, angles=angles,
                         base_seed=base_seed, duration_sec=duration_sec, recognizer=recognizer,
                         run_options=run_options, training=trained, conditions=conditions, scene=scene)
    check_one_model(mine, jobs, out_dir)
    model = load_recognizer_model(recognizer, model_dir)
    check_model_classes(model, model_dir, object_set, objects)
    if noise_scale:  # a model without an f_g noise estimate fails here, before any run, not in every run
        model_noise_std(model)
    out = make_out_dir(out_dir)
    finished_before = {r["run_id"] for r in before if r.get("error") is None}
    start = time.perf_counter()
    # The paths of the object set and of the model do not name a run (model_sha256 names the
    # model, and so the set it was trained on): a folder made in another clone or cache resumes.
    results = run_batch(recognition_job, jobs, path, progress=progress, relocatable=RELOCATABLE_KEYS, **batch)
    wall = time.perf_counter() - start
    done_before = sum(r["run_id"] in finished_before for r in results)
    # The table shows this batch's runs and, beside them, those of the folder's other recognizers.
    others = latest_finished([r for r in before if r.get("recognizer", "bof") != recognizer])
    table = protocol_table([dict(r) for r in [*results, *others]])
    workers = batch.get("workers", 1) if not batch.get("dask_scheduler") else "dask"
    models = {r.get("recognizer", "bof"): r.get("model_dir") for r in others}
    models[recognizer] = str(model_dir)
    (out / "table.md").write_text(
        TABLE_TITLE
        + f"Object set: `{display_path(object_set)}`; "
        + "; ".join(f"recognizer {k} (model `{v}`)" for k, v in models.items()) + "; "
        + f"{len(jobs)} runs in this batch; time budget {duration_sec:g} s per run; {scene_text(scene)}.\n\n"
        + table + "\n\n"
        f"Last invocation: {len(jobs) - min(done_before, len(jobs))} runs in {wall:.0f} s wall "
        f"with workers={workers} ({done_before} already finished before it).\n")
    return results


def scene_text(scene) -> str:
    """The table's words for a job's ``scene`` (:func:`~av_drake.recognition.scene.scene_overrides`):
    its fields that differ from the default cell, flattened (``camera.fov_y_deg=50``)."""
    def flat(d, prefix=""):
        return [x for k, v in sorted(d.items())
                for x in (flat(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}={v}"])]
    return "scene: " + (", ".join(flat(scene)) if scene else "the default cell")


def write_report(out_dir) -> str:
    """Rewrite ``table.md`` from the runs already in ``results.jsonl``; return the table."""
    path = Path(out_dir) / "results.jsonl"
    if not path.is_file():
        raise ValueError(f"--report-only: {path} does not exist")
    lines = latest_finished(load_results(path))
    budgets = sorted({line_duration_sec(r) for r in lines})
    if len(budgets) > 1:
        budget = ("WARNING: runs of several time budgets (" + ", ".join(f"{b:g}" for b in budgets)
                  + " s) are pooled in this table; give each budget its own folder")
    else:
        budget = f"time budget {budgets[0]:g} s per run" if budgets else "no finished runs"
    table = protocol_table(lines)
    scene = scene_text(lines[0].get("scene")) if lines else "no scene"
    (Path(out_dir) / "table.md").write_text(TABLE_TITLE + f"(report of the runs finished so far; {budget}; {scene})\n\n"
                                            + table + "\n")
    if len(budgets) > 1:
        print(budget, file=sys.stderr)
    return table
