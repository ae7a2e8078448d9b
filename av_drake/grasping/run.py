"""One active-grasping run: simulate the loop, check the grasp, write its run folder."""

import dataclasses as dc
import math
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from av_drake.diagram_io import release_diagram
from av_drake.experiment_common import (
    finish_run_folder, logged_trajectory, pyplot, start_run_folder, timing_and_search_summary, write_summary,
    write_trajectory_csv)
from av_drake.grasping.executor import DONE, FAILED, HOLD, PHASE_NAMES, ExecutorState, cycle_rule_met
from av_drake.grasping.loop import (
    TRAJECTORY_COLUMNS, GraspingLoop, build_grasping_loop, compress_quality, grasp_success)
from av_drake.grasping.params import GraspingParams
from av_drake.perception.efd_grasp import Grasp, GraspStatus
from av_drake.perception.efd_grasp_system import EfdGraspScorerParams, score_depth_image
from av_drake.station import Scenario


def simulate_grasping(loop: GraspingLoop, params: GraspingParams):
    """Simulate a built loop to the end of the grasp (``done`` or ``failed``) or the time bound.

    Returns
    -------
    summary : dict
        The run's outcome (``success``, ``initial_quality``, ``final_quality``, ``cycles``,
        ``grasp_points``, ...), without the scenario's keys (see :func:`run_grasping`).
    trajectory : (N, len(TRAJECTORY_COLUMNS)) array, one row per loop period.
    simulator : the Simulator at the end of the run.
    executor_state : the GraspExecutor's final ExecutorState (the decision, its joint positions).
    """
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    station_ctx = loop.station.GetMyMutableContextFromRoot(context)
    loop.station.set_joint_positions(station_ctx, loop.q0)
    ex_ctx = loop.executor.GetMyContextFromRoot(context)
    # Prime the scorer so t = 0 already has a measurement (as the recognition loop does).
    sc_ctx = loop.scorer.GetMyMutableContextFromRoot(context)
    initial_grasp = score_depth_image(
        loop.station.GetOutputPort("camera.depth_image").Eval(station_ctx).data, loop.station.camera_info,
        loop.station.GetOutputPort("camera.body_pose_in_world").Eval(station_ctx), loop.scorer_params)
    sc_ctx.SetAbstractState(0, initial_grasp)
    loop.quality_filter.GetMyMutableContextFromRoot(context).SetDiscreteState(
        [compress_quality(initial_grasp.quality)])

    support_z = float(loop.station.X_W_platform_top.translation()[2])
    dropped = []

    def monitor(root_context):
        phase = loop.executor.executor_state(loop.executor.GetMyContextFromRoot(root_context)).phase
        if phase in (DONE, FAILED):
            return EventStatus.ReachedTermination(loop.executor, PHASE_NAMES[phase])
        # An object that left the turntable (fell off it) is a failed grasp: stop there
        # rather than simulate its fall (the success check reads the object pose anyway).
        if loop.station.object_pose(root_context).translation()[2] < support_z - params.drop_depth:
            dropped.append(root_context.get_time())
            return EventStatus.ReachedTermination(loop.executor, "object dropped off the turntable")
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    budget = params.search_budget_sec()
    execution = 60.0  # generous bound on the execution phases (they take ~10 s)
    wall = time.perf_counter()
    physics_error = None
    try:
        simulator.AdvanceTo(budget + execution)
    except RuntimeError as e:
        # A contact solve that diverges (seen with 40 N on a thin convex hull) ends the
        # attempt as a failed grasp, reported as such, rather than losing the run.
        if "failed to converge" not in str(e):
            raise
        physics_error = str(e).splitlines()[0]
    wall = time.perf_counter() - wall
    x = loop.executor.executor_state(ex_ctx)
    trajectory = logged_trajectory(loop.log, context, len(TRAJECTORY_COLUMNS))
    col = {c: i for i, c in enumerate(TRAJECTORY_COLUMNS)}
    hold = trajectory[trajectory[:, col["phase"]] >= HOLD, 0] if len(trajectory) else np.zeros(0)
    hold_start = float(hold[0]) if len(hold) else math.inf
    check = grasp_success(trajectory, hold_start=hold_start, support_z=support_z,
                          height=params.success_height, slip=params.success_slip)
    # The executor's final phase must be DONE: a run cut by the time bound is a failure.
    check["success"] = bool(check["success"] and x.phase == DONE and physics_error is None)
    decision = x.grasp
    cycles = float(loop.optimizer.GetOutputPort("cycles").Eval(loop.optimizer.GetMyContextFromRoot(context))[0])
    t_final = context.get_time()
    f_g = trajectory[:, col["f_g"]] if len(trajectory) else np.zeros(0)
    before = trajectory[:, 0] <= x.decision_time if len(trajectory) else np.zeros(0, bool)
    summary = dict(
        success=check["success"],
        object_lift=check["object_lift"],
        hold_slip=check["hold_slip"],
        final_phase=PHASE_NAMES[x.phase],
        dropped_time=dropped[0] if dropped else None,
        physics_error=physics_error,
        initial_quality=float(initial_grasp.quality),
        initial_valid=bool(initial_grasp.valid),
        initial_grasp_points=initial_grasp.points.tolist(),
        final_quality=float(decision.get("quality", loop.scorer_params.grasp.invalid_quality)),
        final_valid=bool(decision.get("valid", False)),
        best_quality_seen=float(np.max(f_g[before])) if np.any(before) else None,
        grasp_points=decision.get("points"),
        grasp_terms=decision.get("terms"),
        grasp_status=decision.get("status"),
        grasp_direction=decision.get("direction"),
        grasp_width_m=decision.get("width_m"),
        grasp_contacts_W=decision.get("contacts_W"),
        alignment_angle=decision.get("alignment_angle"),
        decision_time=decision_time_of(x),
        search_retries=int(x.retries),
        search_budget_sec=float(budget),
        search_ended_by=search_end(params, x),
        cycles=int(cycles if x.decision_time < 0 else x.decision_cycles),
        **timing_and_search_summary(sim_time=t_final, wall_time=wall, center=loop.center, radius=params.radius,
                                    seed=loop.station.scenario.seed),
    )
    return summary, trajectory, simulator, x


def decision_time_of(x) -> float | None:
    """The executor state's decision time (s) as the summary reports it: None without a
    decision (the object fell, the run was cut first), else rounded to 1e-9 s so that the
    simulator's float sums print as the step they are (11.12, not 11.120000000000001)."""
    return round(float(x.decision_time), 9) if x.decision_time >= 0 else None


def search_end(params: GraspingParams, x: ExecutorState):
    """Why the view search ended: ``"no search"`` (passive: the initial view), ``"cycle"`` (the
    NN-ESC completed ``min_cycles`` cycles after a view of an acceptable grasp: the paper's rule),
    ``"budget"`` (``search_budget_sec`` ran out first), None when no grasp was decided."""
    if x.decision_time < 0:
        return None
    if params.search_budget_sec() <= 0:
        return "no search"
    return "cycle" if cycle_rule_met(params, x.best_quality, x.decision_cycles) else "budget"


def run_grasping(scenario: Scenario, params: GraspingParams, *, out_dir=None, meshcat=None, html=None) -> dict:
    """One active-grasping run; with ``out_dir``, write the run folder. Returns the summary."""
    loop = build_grasping_loop(scenario, params, meshcat=meshcat)
    out, recording = start_run_folder(out_dir, loop.diagram, meshcat=meshcat, visualizer=loop.station.visualizer,
                                      html=html)
    summary, trajectory, simulator, x = simulate_grasping(loop, params)
    az, el = params.initial_view_deg()
    summary = dict(
        object=scenario.object or loop.station.object_spec.name,
        object_set=str(scenario.object_set_path()),
        orientation_deg=scenario.platform_angle_deg,
        initial_pose=params.initial_pose,
        initial_view=list(params.initial_view) if params.initial_view is not None else None,
        initial_azimuth_deg=az,
        initial_elevation_deg=el,
        optimizer=params.optimizer,
        seed=scenario.seed,
        **summary,
    )
    # The run folder's summary.json also records every setting of the run, the scenario's world
    # included (the returned summary, a batch's results line, does not: its job has them).
    settings = {"params": _plain(dc.asdict(params)), "scenario": dc.asdict(scenario)}
    finish_run_folder(out, lambda out: _write_run_folder(out, loop, {**summary, "settings": settings}, trajectory, x),
                      recording, html)
    del simulator
    release_diagram(loop.diagram)  # a batch's runs in one process do not pile up their diagrams
    return summary


def plot_grasping_run(out_dir, trajectory, summary) -> Path:
    """Write ``quality_velocity.png`` (like the paper's Fig. 15).

    Top: the grasp quality f_g of each frame (invalid frames at the invalid quality); middle:
    the objective f and the compressed, filtered quality that enters it; bottom: the NN-ESC's
    velocity references.  The dotted line marks the grasp decision.
    """
    plt = pyplot()
    col = {c: i for i, c in enumerate(TRAJECTORY_COLUMNS)}
    t = trajectory[:, 0]
    fig, (a0, a1, a2) = plt.subplots(3, 1, figsize=(6, 6), sharex=True)
    a0.plot(t, trajectory[:, col["f_g"]], label="grasp quality f_g")
    a0.set_ylabel("quality")
    a1.plot(t, trajectory[:, col["f"]], label="objective f")
    a1.plot(t, trajectory[:, col["f_g_objective"]], "--", label="sign(f_g) log(1 + |f_g|), filtered")
    a1.set_ylabel("value")
    # The optimizer keeps running after the decision, but the executor moves the camera then:
    # its velocity references are drawn only while they drive the search.
    decision = summary.get("decision_time")
    searching = t <= decision if decision is not None and decision >= 0 else np.ones(len(t), bool)
    a2.step(t[searching], trajectory[searching, col["u_x"]], where="post", label="u_x")
    a2.step(t[searching], trajectory[searching, col["u_y"]], where="post", label="u_y")
    a2.set_ylabel("velocity ref. (m/s)")
    a2.set_xlabel("time (s)")
    for ax in (a0, a1, a2):
        if decision is not None and decision >= 0:
            ax.axvline(decision, color="grey", lw=0.8, ls=":")
        ax.legend(fontsize=7, loc="best")
    a0.set_title(f"{summary.get('object')}: {summary.get('optimizer')}, "
                 f"{'grasped' if summary.get('success') else 'not grasped'}", fontsize=9)
    fig.tight_layout()
    path = Path(out_dir) / "quality_velocity.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plain(value):
    """``value`` with non-finite floats as strings ("inf"): summary.json stays strict JSON."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def _write_run_folder(out, loop, summary, trajectory, x: ExecutorState):
    write_trajectory_csv(out, TRAJECTORY_COLUMNS, trajectory, labels={"phase": PHASE_NAMES})
    if len(trajectory):
        plot_grasping_run(out, trajectory, summary)
    for name, view in silhouette_views(loop, x).items():
        write_silhouette_figure(out / f"{name}_silhouette.png", view["depth"], loop.station.camera_info,
                                view["X_WC"], loop.scorer_params, title=view["title"], grasp=view["grasp"])
    write_summary(out, summary)  # last: a folder with summary.json holds a finished run


def silhouette_views(loop, x: ExecutorState) -> dict:
    """What ``initial_silhouette.png`` and ``final_silhouette.png`` draw: depth, X_WC, grasp, title.

    ``initial``: the view at t = 0 (the simulation starts from the station's default context at
    ``q0``, so re-rendering it gives the image ``initial_quality`` was scored on), rescored.
    ``final`` (only when a grasp was decided): the depth image and camera pose the executor
    decided on, with the decided grasp itself (``summary["final_quality"]``).  It is not
    re-rendered from ``decision_q``: a fresh context has the object at its initial pose, not
    where it had settled by the decision, and a single silhouette pixel can move the grasp.
    """
    station = loop.station
    ctx = station.CreateDefaultContext()
    station.set_joint_positions(ctx, loop.q0)
    views = dict(initial=dict(
        depth=np.array(station.GetOutputPort("camera.depth_image").Eval(ctx).data, copy=True),
        X_WC=station.GetOutputPort("camera.body_pose_in_world").Eval(ctx), grasp=None,
        title="initial view (t = 0 s)"))
    if x.decision_depth is not None and x.decision_X_WC is not None:
        grasp = _grasp_from_dict(x.grasp, loop.scorer_params.grasp.invalid_quality)
        views["final"] = dict(depth=x.decision_depth, X_WC=RigidTransform(x.decision_X_WC), grasp=grasp,
                              title=f"final view (grasp decided at t = {x.decision_time:.2f} s)")
    return views


def _grasp_from_dict(d: dict, invalid_quality: float) -> Grasp:
    """The decided grasp (``ExecutorState.grasp``, a Grasp's dict plus the executor's keys)."""
    names = {f.name for f in dc.fields(Grasp)}
    return Grasp(**dict(dict(quality=invalid_quality), **{k: v for k, v in d.items() if k in names}))


def write_silhouette_figure(path, depth, camera_info, X_WC, scorer_params: EfdGraspScorerParams, *,
                            title="", grasp: Grasp | None = None) -> Grasp:
    """Draw the depth silhouette, its EFD contour and the grasp points (like the paper's Fig. 14).

    ``grasp``: the grasp to draw (and whose quality the title gives); None: the grasp
    :func:`score_depth_image` finds on this view.  Returns the grasp drawn.
    """
    from av_drake.perception import efd
    from av_drake.perception.silhouette import depth_silhouette, outer_contour

    d = np.asarray(depth, np.float32).reshape(np.shape(depth)[:2])
    mask = depth_silhouette(d, camera_info, X_WC, scorer_params.silhouette)
    if grasp is None:
        grasp = score_depth_image(d, camera_info, X_WC, scorer_params)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.8, 3.8))
    ax.imshow(mask, cmap="gray", vmin=0, vmax=1.6)
    if mask.any():
        contour = outer_contour(mask)
        if len(contour) >= 3:
            coeffs, locus = efd.efd_coefficients(contour, scorer_params.grasp.order)
            curve = efd.reconstruct(coeffs, locus, np.linspace(0.0, 1.0, 400))
            ax.plot(curve[:, 0], curve[:, 1], "c-", lw=1.2, label=f"EFD contour (order {scorer_params.grasp.order})")
    if grasp.valid:
        ax.plot(grasp.points[:, 0], grasp.points[:, 1], "r-o", ms=6, lw=1.5, label="grasp points")
    ok = grasp.valid and grasp.status == GraspStatus.OK
    ax.set_title(f"{title}: quality {grasp.quality:.3g}" + ("" if ok else f" ({grasp.status})"), fontsize=9)
    ax.set_axis_off()
    ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return grasp
