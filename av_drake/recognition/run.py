"""One active-recognition run: simulate the loop, summarise it, write its run folder."""

import dataclasses as dc
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from av_drake.diagram_io import release_diagram
from av_drake.experiment_common import (
    finish_run_folder, logged_trajectory, start_run_folder, timing_and_search_summary, write_summary,
    write_trajectory_csv)
from av_drake.recognition.loop import (
    TRAJECTORY_COLUMNS, RecognitionLoop, RecognitionParams, build_recognition_loop, loop_fg_scale)
from av_drake.recognition.supervisor import reaches_stop
from av_drake.spatial import steps_outside_workspace
from av_drake.station import Scenario


def steps_past_bound(trajectory, center, params: RecognitionParams) -> int:
    """Control steps whose *measured* camera position lies outside the workspace bounds.

    ``trajectory`` (N, len(TRAJECTORY_COLUMNS)): the logged rows (the camera position
    ``x y z`` comes from the RgbdSensor's pose, not from the desired pose); the bounds are
    the barrier's: elevation in ``params.elevation_limits_deg`` and azimuth within
    ``params.azimuth_half_range_deg`` of ``params.initial_azimuth_deg``.
    """
    t = np.asarray(trajectory, float)
    if t.shape[0] == 0:
        return 0
    cols = [TRAJECTORY_COLUMNS.index(c) for c in ("x", "y", "z")]
    az0, half = params.initial_azimuth_deg, params.azimuth_half_range_deg
    return steps_outside_workspace(t[:, cols], center, np.deg2rad(params.elevation_limits_deg),
                                   np.deg2rad((az0 - half, az0 + half)))


def final_guess_index(stopped: bool, best_class: int, max_probabilities) -> int:
    """A run's guess: the class whose 95% ended the run (``best_class`` at the stop), else (the
    budget ran out) the class with the highest probability measured during the run, the paper's
    words for its failures. With the true-class stop another class may have been higher before
    the object's own class reached 95%; the run still ended on the object's class."""
    return int(best_class) if stopped else int(np.argmax(max_probabilities))


def _prime_recognizer(loop: RecognitionLoop, context):
    """Run the recognizer once on the initial image so t = 0 already has a measurement."""
    rec_ctx = loop.recognizer.GetMyMutableContextFromRoot(context)
    update = loop.recognizer.EvalUniquePeriodicDiscreteUpdate(rec_ctx)
    rec_ctx.SetDiscreteState(update)


def simulate_recognition(loop: RecognitionLoop, params: RecognitionParams, trace=None):
    """Simulate a built loop to the stop (95%, ``params.stop_on``) or the time budget.

    ``passive`` is the initial view only: nothing is simulated past t = 0. ``trace``: an
    optional :class:`~av_drake.recognition.trace.TraceRecorder`, called (read only) after
    every simulator step.

    Returns
    -------
    summary : dict
        The run's outcome (``initial_success``, ``success``, ``time_to_95``, ``final_guess``,
        ...), without the scenario's keys (see :func:`run_recognition`).
    trajectory : (N, len(TRAJECTORY_COLUMNS)) array, one row per loop period.
    simulator : the Simulator, at the end of the run (its context holds the final state).
    """
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    loop.station.set_joint_positions(loop.station.GetMyMutableContextFromRoot(context), loop.q0)
    auto, exposure0 = loop.station.auto_exposure, 1.0
    if auto is not None:  # the camera's auto exposure settles before t = 0, as a camera switched on earlier
        exposure0 = 2.0 ** auto.settle(auto.GetMyMutableContextFromRoot(context))
    _prime_recognizer(loop, context)
    rec_ctx = loop.recognizer.GetMyContextFromRoot(context)
    p0 = np.array(loop.recognizer.GetOutputPort("probabilities").Eval(rec_ctx))
    best0 = int(np.argmax(p0))
    sup_ctx = loop.supervisor.GetMyContextFromRoot(context)

    def monitor(root_context):
        if trace is not None:
            trace(root_context)
        stopped, _ = loop.supervisor.stopped(loop.supervisor.GetMyContextFromRoot(root_context))
        return EventStatus.ReachedTermination(loop.supervisor, "stop probability reached") if stopped \
            else EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    duration = 0.0 if params.optimizer == "passive" else params.duration_sec
    wall = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - wall
    # The update due at the end judges the last measurement inside the budget (see final_outcome).
    stopped, t_stop, max_p = loop.supervisor.final_outcome(sup_ctx)
    p_end = np.array(loop.recognizer.GetOutputPort("probabilities").Eval(rec_ctx))
    best_end = int(np.argmax(p_end))
    max_p = np.maximum(max_p, p0)
    final_guess = final_guess_index(stopped, best_end, max_p)
    if params.optimizer == "passive":  # the initial view only: the stop rule's class at t = 0
        final_guess = best0
        stopped = reaches_stop(p0, best0, params.stop_probability, loop.supervisor.stop_class())
        t_stop = 0.0 if stopped else None
    trajectory = logged_trajectory(loop.log, context, len(TRAJECTORY_COLUMNS))
    names = loop.class_names
    t_final = context.get_time()
    summary = dict(
        true_class=names[loop.true_class] if loop.true_class >= 0 else None,
        initial_p_true=float(p0[loop.true_class]) if loop.true_class >= 0 else None,
        initial_guess=names[best0],
        initial_success=bool(p0[best0] >= params.stop_probability and best0 == loop.true_class),
        success=bool(stopped and best_end == loop.true_class),
        stopped_at_95=bool(stopped),
        stop_on=params.stop_on,
        time_to_95=t_stop,
        final_guess=names[final_guess],
        correct_final=bool(final_guess == loop.true_class),
        final_best_class=names[best_end],
        final_p_best=float(p_end[best_end]),
        steps_past_bound=steps_past_bound(trajectory, loop.center, params),
        escape_legs=_escape_legs(loop.diagram, context),
        initial_exposure=exposure0,
        occluder_xyz=loop.station.occluder_xyz,  # where it stood (moved clear of a wide object), or None
        **timing_and_search_summary(sim_time=t_final, wall_time=wall, center=loop.center, radius=params.radius,
                                    seed=loop.station.scenario.seed),
    )
    return summary, trajectory, simulator


def _escape_legs(diagram, context):
    """How many escape legs the NN-ESC's StallEscape began (None: the run has none)."""
    if not diagram.HasSubsystemNamed("stall_escape"):
        return None
    escape = diagram.GetSubsystemByName("stall_escape")
    return int(escape.GetOutputPort("escapes").Eval(escape.GetMyContextFromRoot(context))[0])


def run_recognition(scenario: Scenario, params: RecognitionParams, model, *,
                    out_dir=None, meshcat=None, html=None, trace: bool = False, model_dir=None) -> dict:
    """One active-recognition run; with ``out_dir``, write the run folder. Returns the summary.

    ``model_dir``: the folder ``model`` was loaded from, recorded (resolved, with the model's
    ``arrays_sha256`` when its ``model.json`` has one) in ``summary.json``'s ``settings.model``.

    ``trace``: also write ``optimizer_trace.csv`` (:mod:`av_drake.recognition.trace`: the
    objective's parts and the NN-ESC's state per loop sample) into the run folder.

    ``model`` is of the kind ``params.recognizer`` names (see :func:`build_recognition_loop`);
    the summary's ``recognizer`` says which.
    """
    loop = build_recognition_loop(scenario, params, model, meshcat=meshcat)
    out, recording = start_run_folder(out_dir, loop.diagram, meshcat=meshcat, visualizer=loop.station.visualizer,
                                      html=html)
    recorder = None
    if trace:
        from av_drake.recognition.trace import TraceRecorder

        recorder = TraceRecorder(loop, 1.0 / params.loop_hz, loop.true_class)
    summary, trajectory, simulator = simulate_recognition(loop, params, trace=recorder)
    summary = dict(
        object=scenario.object or loop.station.object_spec.name,
        object_set=str(scenario.object_set_path()),
        platform_angle_deg=scenario.platform_angle_deg,
        occlusion=bool(scenario.occluder.enabled),
        lighting=scenario.lighting,
        optimizer=params.optimizer,
        recognizer=params.recognizer,
        seed=scenario.seed,
        f_g_scale=loop_fg_scale(params, model),  # the factor on f_g (params.fg_scale, "auto" resolved)
        **summary,
    )
    # The run folder's summary.json also records every setting of the run (the returned summary,
    # a batch's results line, does not: a batch line carries its job's options already).
    settings = {"params": dc.asdict(params), "scenario": dc.asdict(scenario)}
    if model_dir is not None:
        settings["model"] = model_record(model_dir)
    if out is not None and recorder is not None:  # before summary.json, the run folder's last file
        from av_drake.recognition.trace import write_trace_csv

        write_trace_csv(out, recorder.array(), loop.class_names)
    finish_run_folder(out, lambda out: _write_run_folder(out, loop, simulator, {**summary, "settings": settings},
                                                         trajectory), recording, html)
    del simulator, recorder
    release_diagram(loop.diagram)  # a batch's runs in one process do not pile up their diagrams
    return summary


def model_record(model_dir) -> dict:
    """``{"dir": resolved path, "sha256": arrays_sha256 or None}`` of a model folder."""
    import json
    from pathlib import Path

    folder = Path(model_dir).resolve()
    try:
        sha = json.loads((folder / "model.json").read_text()).get("arrays_sha256")
    except (OSError, ValueError, AttributeError):
        sha = None
    return {"dir": str(folder), "sha256": sha}


def training_mismatch(model, scenario: Scenario, params: RecognitionParams) -> list:
    """What differs between the views ``model`` was trained on (its ``metadata["training"]``,
    as the cached and ``train-recognizer`` models record it) and this run's camera: the sphere
    radius and the image size and field of view, as ``"radius: trained 0.3, run 0.35"``
    strings (empty if they agree or the model does not record them)."""
    training = (getattr(model, "metadata", None) or {}).get("training") or {}
    run = {"radius": params.radius, "width": scenario.camera.width, "height": scenario.camera.height,
           "fov_y_deg": scenario.camera.fov_y_deg}
    return [f"{key}: trained {training[key]:g}, run {value:g}" for key, value in run.items()
            if isinstance(training.get(key), (int, float)) and not np.isclose(training[key], value)]


def _write_run_folder(out, loop, simulator, summary, trajectory):
    import cv2

    from av_drake.recognition.plots import plot_recognition_run

    write_trajectory_csv(out, TRAJECTORY_COLUMNS, trajectory, labels={"best_class": loop.class_names})
    context = simulator.get_context()
    station_ctx = loop.station.GetMyContextFromRoot(context)
    last = np.asarray(loop.station.GetOutputPort("camera.color_image").Eval(station_ctx).data)
    cv2.imwrite(str(out / "last_image.png"), cv2.cvtColor(last, cv2.COLOR_RGBA2BGR))
    # The first image: re-render the initial configuration.
    first_ctx = loop.station.CreateDefaultContext()
    loop.station.set_joint_positions(first_ctx, loop.q0)
    if loop.station.auto_exposure is not None:  # settled as at t = 0 of the run
        loop.station.auto_exposure.settle(loop.station.GetMutableSubsystemContext(loop.station.auto_exposure, first_ctx))
    first = np.asarray(loop.station.GetOutputPort("camera.color_image").Eval(first_ctx).data)
    cv2.imwrite(str(out / "first_image.png"), cv2.cvtColor(first, cv2.COLOR_RGBA2BGR))
    plot_recognition_run(out, trajectory, summary, loop.class_names)
    write_summary(out, summary)  # last: a folder with summary.json holds a finished run


