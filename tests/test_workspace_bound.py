"""Steps past a workspace bound (issue #13, part 2): the pure count, the protocol table's
total, the clamp, and the UR5 station's NN-ESC turned back by the barrier at each bound of
the recognition workspace with an f_g that rises towards the bound.

The station runs without rendering (nothing reads the camera images), so each run is a
fraction of a second of wall time. The camera position is the RgbdSensor's measured pose.
"""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from av_drake.batch.report import total_of
from av_drake.control.nn_esc import NnEsc, NnEscParams
from av_drake.control.objective import ObjectiveParams, barrier_for_nn_esc
from av_drake.experiment_common import objective_factory
from av_drake.motion.esc_search import add_esc_search
from av_drake.recognition.loop import TRAJECTORY_COLUMNS, RecognitionParams
from av_drake.recognition.run import steps_past_bound
from av_drake.motion.viewsphere import ViewsphereMargins, viewsphere_margins
from av_drake.spatial import steps_outside_workspace, viewsphere_coordinates, viewsphere_direction
from av_drake.station import MakeStation, Scenario

DEG = np.pi / 180.0
P = RecognitionParams()
EL_LIMITS = (P.elevation_limits_deg[0] * DEG, P.elevation_limits_deg[1] * DEG)
AZ0 = P.initial_azimuth_deg * DEG
AZ_LIMITS = (AZ0 - P.azimuth_half_range_deg * DEG, AZ0 + P.azimuth_half_range_deg * DEG)
LOOP = 1.0 / P.loop_hz
EL_LO, EL_HI = P.elevation_limits_deg  # deg
AZ0_DEG, HALF = P.initial_azimuth_deg, P.azimuth_half_range_deg


# ---- the pure count ------------------------------------------------------------------------

def _on_sphere(az_el_deg, center=(0.6, 0.0, 0.1), r=0.35):
    return np.array([np.asarray(center) + r * viewsphere_direction(a * DEG, e * DEG) for a, e in az_el_deg])


def test_count_outside_workspace_on_closed_form_points():
    # Inside, on a bound (inside), and past each of the four bounds; azimuths as atan2 gives them.
    points = _on_sphere([(AZ0_DEG, 45), (AZ0_DEG, EL_LO), (AZ0_DEG - HALF + 5, EL_HI),  # inside, on a bound
                         (AZ0_DEG + HALF - 5 - 360, 50),  # inside (atan2 gives it as a negative angle)
                         (AZ0_DEG, EL_LO - 0.1), (AZ0_DEG, EL_HI + 0.1),  # past el lo, el hi
                         (AZ0_DEG - HALF - 1, 45), (AZ0_DEG + HALF + 1 - 360, 45)])  # past az lo, az hi
    center = (0.6, 0.0, 0.1)
    assert steps_outside_workspace(points[:4], center, EL_LIMITS, AZ_LIMITS) == 0
    assert steps_outside_workspace(points, center, EL_LIMITS, AZ_LIMITS) == 4
    for k in range(4, 8):
        assert steps_outside_workspace(points[k:k + 1], center, EL_LIMITS, AZ_LIMITS) == 1, k
    assert steps_outside_workspace(np.zeros((0, 3)), center, EL_LIMITS, AZ_LIMITS) == 0
    with pytest.raises(ValueError, match="azimuth"):
        steps_outside_workspace(points, center, EL_LIMITS, (1.0, 0.0))


def test_trajectory_count_uses_the_logged_camera_position():
    center = np.array([0.6, 0.0, 0.1])
    rows = np.zeros((3, len(TRAJECTORY_COLUMNS)))
    xyz = [TRAJECTORY_COLUMNS.index(c) for c in ("x", "y", "z")]
    rows[:, xyz] = _on_sphere([(AZ0_DEG, 45), (AZ0_DEG, EL_LO - 5), (AZ0_DEG + HALF + 5, 45)])
    assert steps_past_bound(rows, center, P) == 2
    assert steps_past_bound(rows, center, dc.replace(P, elevation_limits_deg=(EL_LO - 10, EL_HI),
                                                     azimuth_half_range_deg=HALF + 9)) == 0


def test_protocol_total_shows_missing_never_zero():
    total = total_of("steps_past_bound")
    assert total([{"steps_past_bound": 2}, {"steps_past_bound": 0}]) == 2
    assert total([{"steps_past_bound": 0}]) == 0
    assert total([{}, {}]) is None  # old result lines: "–"
    assert total([{"steps_past_bound": 3}, {}]) == "3 (1 of 2 runs)"


# ---- the station at the bounds -----------------------------------------------------------

def _run(velocity_source, *, duration, initial_azimuth=AZ0, initial_elevation_deg=P.initial_elevation_deg,
         azimuth_half_range=P.azimuth_half_range_deg * DEG, integrator_limits=None, heading=None,
         barrier=None, f_g_slope=None, bound_index=0):
    """Drive the UR5 station's camera; return the measured (azimuth, elevation) per loop step,
    the desired ones (the integrator's state) and the steps past the run's bounds.

    With ``barrier``: the objective with that barrier and f_g = -f_g_slope * (distance to bound
    ``bound_index``), i.e. rising towards that bound (the time barrier out of reach)."""
    station_scenario = Scenario(seed=0)
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeStation(station_scenario))
    el_limits = integrator_limits or EL_LIMITS
    az_limits = (initial_azimuth - azimuth_half_range, initial_azimuth + azimuth_half_range)
    make_objective = None
    if barrier is not None:
        make_objective = objective_factory(ObjectiveParams(barrier=barrier, tau_o=1e4), LOOP)
    search = add_esc_search(
        builder, velocity_source, plant=station.control_plant, camera_frame=station.control_camera_frame,
        robot_position=station.GetOutputPort(f"{station.robot}.position"),
        joint_velocity_command=station.GetInputPort(f"{station.robot}.velocity_command"),
        center=station.object_center, radius=P.radius, initial_azimuth=initial_azimuth,
        initial_elevation=initial_elevation_deg * DEG,
        elevation_limits=el_limits, azimuth_half_range=azimuth_half_range,
        make_objective=make_objective, heading=heading, period_sec=1.0 / P.motion_hz, q_guess=station.home_q,
        clamp_inset=P.speed / P.motion_hz)
    if barrier is not None:
        margins = builder.AddSystem(ViewsphereMargins(radius=P.radius, elevation_limits=el_limits,
                                                      azimuth_limits=az_limits))
        builder.Connect(search.viewsphere.GetOutputPort("viewsphere_coordinates"), margins.get_input_port())
        gain = np.zeros((1, 4))
        gain[0, bound_index] = -f_g_slope
        f_g = builder.AddSystem(MatrixGain(gain))
        builder.Connect(margins.get_output_port(), f_g.get_input_port())
        builder.Connect(f_g.get_output_port(), search.objective.GetInputPort("f_g"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    station.set_joint_positions(station.GetMyMutableContextFromRoot(context), search.q0)
    station_ctx = station.GetMyContextFromRoot(context)
    vs_ctx = search.viewsphere.GetMyContextFromRoot(context)
    positions, desired = [], []
    for k in range(int(round(duration / LOOP)) + 1):
        simulator.AdvanceTo(k * LOOP)
        positions.append(np.array(station.GetOutputPort("camera.body_pose_in_world").Eval(station_ctx).translation()))
        desired.append(np.array(search.viewsphere.GetOutputPort("viewsphere_coordinates").Eval(vs_ctx)))
    positions = np.array(positions)
    center = station.object_center
    az_el = np.array([viewsphere_coordinates(p, center)[:2] for p in positions])
    az_el[:, 0] = np.unwrap(initial_azimuth + np.angle(np.exp(1j * (az_el[:, 0] - initial_azimuth))))
    return az_el, np.array(desired), steps_outside_workspace(positions, center, el_limits, az_limits)


def test_velocity_pushing_out_of_the_elevation_bound_is_counted():
    # A pure velocity source pushing down (+y_C) from 1 deg above the lower bound; the
    # integrator's own limit is 10 deg lower, so nothing but the count sees the bound.
    source = ConstantVectorSource([0.0, P.speed])
    az_el, _, _ = _run(source, duration=2.0, initial_elevation_deg=EL_LO + 1.0,
                       integrator_limits=((EL_LO - 10) * DEG, EL_HI * DEG))
    assert az_el[-1, 1] < EL_LIMITS[0] - 3 * DEG
    past = steps_outside_workspace(np.array([P.radius * viewsphere_direction(a, e) for a, e in az_el]),
                                   np.zeros(3), EL_LIMITS, AZ_LIMITS)
    assert past >= 8  # about 1.7 s of the 2 s are below the bound, at 7 steps per second
    assert past == np.count_nonzero(az_el[:, 1] < EL_LIMITS[0])


def test_the_clamp_keeps_the_measured_camera_inside():
    # No barrier: a velocity pushing straight down; only the integrator's clamp (one motion
    # step inside the bound) stops it, and the arm's tracking keeps the camera inside.
    source = ConstantVectorSource([0.0, P.speed])
    az_el, desired, past = _run(source, duration=2.0, initial_elevation_deg=P.elevation_limits_deg[0] + 1.0)
    assert desired[-1, 1] == pytest.approx(EL_LIMITS[0] + (P.speed / P.motion_hz) / P.radius)
    assert past == 0 and az_el[:, 1].min() > EL_LIMITS[0]


# The NN-ESC's first direction (-U, 0) rotated out through each bound (x_C: +azimuth,
# y_C: -elevation); f_g rises towards the bound at a quarter of the peak detector's M.
HEADING_OUT = {"elevation_lo": 1.5 * np.pi, "elevation_hi": 0.5 * np.pi, "azimuth_lo": 0.0, "azimuth_hi": np.pi}
FG_RATE = 0.25 * NnEscParams().M
RISING_BARRIER = barrier_for_nn_esc(NnEscParams(U=P.speed), LOOP, fg_rate=FG_RATE)


@pytest.mark.parametrize("bound", list(HEADING_OUT))
def test_barrier_turns_the_nn_esc_back_at_each_bound(bound):
    # Start at the barrier's onset from the bound, heading straight out, f_g rising outwards.
    index = ("elevation_lo", "elevation_hi", "azimuth_lo", "azimuth_hi").index(bound)
    onset = RISING_BARRIER.onset
    el_mid = 0.5 * (EL_LIMITS[0] + EL_LIMITS[1])
    kw = dict(initial_elevation_deg=el_mid / DEG)
    if bound == "elevation_lo":
        kw["initial_elevation_deg"] = (EL_LIMITS[0] + onset / P.radius) / DEG
    elif bound == "elevation_hi":
        kw["initial_elevation_deg"] = (EL_LIMITS[1] - onset / P.radius) / DEG
    else:  # the azimuth interval around the start, its half range the onset's angle
        half = onset / (P.radius * np.cos(el_mid))
        kw.update(azimuth_half_range=half, initial_azimuth=AZ0 + (half - P.azimuth_half_range_deg * DEG) *
                  (1.0 if bound == "azimuth_lo" else -1.0))
    az_el, desired, past = _run(NnEsc(NnEscParams(U=P.speed), period_sec=LOOP), duration=8.0, heading=HEADING_OUT[bound],
                                barrier=RISING_BARRIER, f_g_slope=FG_RATE / P.speed, bound_index=index, **kw)
    el_limits = EL_LIMITS
    az0 = kw.get("initial_azimuth", AZ0)
    half = kw.get("azimuth_half_range", P.azimuth_half_range_deg * DEG)
    measured = np.array([viewsphere_margins(a, e, P.radius, el_limits, (az0 - half, az0 + half))[index]
                         for a, e in az_el])
    step = P.speed * LOOP
    assert past == 0
    assert measured.min() > 0.0
    assert measured.min() < onset - 2 * step, "never went into the barrier"
    assert np.any(measured - np.minimum.accumulate(measured) > 5 * step), "did not turn back"
    # The integrator's clamp never acted: the desired direction stayed clear of the bound.
    clear = [viewsphere_margins(a, e, P.radius, el_limits, (az0 - half, az0 + half))[index] for a, e in desired]
    assert min(clear) > P.speed / P.motion_hz


# ---- the rerun options reach the protocol's jobs only when not the defaults ----------------

def test_protocol_jobs_carry_only_non_default_options(tmp_path):
    from av_drake.paths import builtin_object_set
    from av_drake.batch.runner import make_run_id
    from av_drake.recognition.protocol import (
        check_folder_options, job_recognition_params, protocol_jobs, recognition_params)

    kw = dict(objects=["a"], angles=[0], methods=["nn_esc"])
    (tmp_path / "model.json").write_text('{"arrays_sha256": "' + "0" * 64 + '"}')
    default = protocol_jobs(builtin_object_set(), tmp_path, **kw)
    assert protocol_jobs(builtin_object_set(), tmp_path, run_options=dict(fg_scale="auto", output_form="nested"),
                         training={}, **kw) == default
    # Today's default f_g scale ("auto") is not that of the first versions ("margin"): the default
    # jobs carry it, the margin jobs do not (their run ids and lines are those of earlier versions).
    assert default[0]["fg_scale"] == "auto" and not {"output_form", "training"} & set(default[0])
    margin = protocol_jobs(builtin_object_set(), tmp_path, run_options=dict(fg_scale="margin"), **kw)
    assert "fg_scale" not in margin[0] and make_run_id(margin[0]) != make_run_id(default[0])
    assert {**margin[0], "fg_scale": "auto"} == default[0]
    assert job_recognition_params(margin[0]).fg_scale == "margin"
    assert job_recognition_params(default[0]).fg_scale == "auto" == RecognitionParams().fg_scale
    changed = protocol_jobs(builtin_object_set(), tmp_path, run_options=dict(output_form="paper"),
                            training={"normalize": "clahe"}, **kw)
    assert changed[0]["output_form"] == "paper" and changed[0]["training"] == {"normalize": "clahe"}
    params = recognition_params("nn_esc", run_options=dict(fg_scale="noise", output_form="paper"))
    assert params.fg_scale == "noise" and params.nn_esc.output_form == "paper" and params.nn_esc.U == params.speed
    assert recognition_params("nn_esc").nn_esc == RecognitionParams().nn_esc
    with pytest.raises(ValueError, match="unknown run options"):
        recognition_params("nn_esc", run_options=dict(delta1=0.1))
    check_folder_options([dict(default[0], success=True)], {}, None, tmp_path)  # today's defaults fit
    # A line of an earlier version: f_g in margin units, the restart back to eq. 9's direction.
    old_lines = [dict({k: v for k, v in margin[0].items() if k != "restart_mode"}, success=True)]
    check_folder_options(old_lines, dict(fg_scale="margin", restart_mode="initial"), None, tmp_path)
    with pytest.raises(ValueError, match="other options"):
        check_folder_options(old_lines, dict(fg_scale="margin"), None, tmp_path)
    with pytest.raises(ValueError, match="other options") as refused:
        check_folder_options(old_lines, {}, None, tmp_path)
    # The message names what differs only, with the value a line without the key was made with.
    assert "fg_scale: 'margin' there, 'auto' in this batch" in str(refused.value)
    assert "output_form" not in str(refused.value)
    with pytest.raises(ValueError, match="other options"):
        check_folder_options(old_lines, dict(fg_scale="margin", output_form="paper"), None, tmp_path)
    with pytest.raises(ValueError, match="other options"):
        check_folder_options(old_lines, {}, {"normalize": "clahe"}, tmp_path)
    check_folder_options([changed[0]], dict(output_form="paper"), {"normalize": "clahe"}, tmp_path)
    # The escape leg is today's NN-ESC default: its jobs carry it, a line without the key is the
    # NN-ESC of before (no leg), and a folder of those refuses today's NN-ESC runs.
    # Its 12 s leg likewise: a line with the stall and no leg key is the 8 s leg of before.
    assert default[0]["nn_esc_stall_sec"] == 5.0 == RecognitionParams().nn_esc_stall_sec
    assert default[0]["nn_esc_leg_sec"] == 12.0 == RecognitionParams().nn_esc_leg_sec
    leg8 = {k: v for k, v in default[0].items() if k != "nn_esc_leg_sec"}
    assert protocol_jobs(builtin_object_set(), tmp_path, run_options=dict(nn_esc_leg_sec=8.0), **kw) == [
        {k: v for k, v in job.items() if k != "nn_esc_leg_sec"} for job in default]
    assert job_recognition_params(leg8).nn_esc_leg_sec == 8.0
    assert job_recognition_params(default[0]).nn_esc_leg_sec == 12.0
    with pytest.raises(ValueError, match="nn_esc_leg_sec: 8.0 there, 12.0 in this batch"):
        check_folder_options([dict(leg8, success=True)], {}, None, tmp_path)
    # Without the leg (stall 0) its length is moot: the jobs carry neither key, as before.
    no_leg = {k: v for k, v in default[0].items() if k not in ("nn_esc_stall_sec", "nn_esc_leg_sec")}
    params = job_recognition_params(no_leg)
    assert params.nn_esc_stall_sec == 0.0 and params.nn_esc_leg_sec == RecognitionParams().nn_esc_leg_sec
    assert protocol_jobs(builtin_object_set(), tmp_path, run_options=dict(nn_esc_stall_sec=0.0), **kw) == [
        {k: v for k, v in job.items() if k not in ("nn_esc_stall_sec", "nn_esc_leg_sec")} for job in default]
    with pytest.raises(ValueError, match="nn_esc_stall_sec: 0.0 there, 5.0 in this batch"):
        check_folder_options([dict(no_leg, success=True)], {}, None, tmp_path)
    with pytest.raises(ValueError, match="needs RecognitionParams.nn_esc_stall_sec > 0"):
        job_recognition_params(dict(no_leg, nn_esc_leg_sec=5.0))


def _occluded_jobs(tmp_path, baseline, run_options=None) -> dict:
    """Optimizer -> protocol job of one occluded run of the NN-ESC and ``baseline`` (a stub model)."""
    from av_drake.paths import builtin_object_set
    from av_drake.recognition.protocol import protocol_jobs

    (tmp_path / "model.json").write_text('{"arrays_sha256": "' + "0" * 64 + '"}')
    return {j["optimizer"]: j for j in protocol_jobs(builtin_object_set(), tmp_path, objects=["a"], angles=[0],
                                                     methods=["nn_esc", baseline], conditions=["occlusion"],
                                                     run_options=run_options)}


def test_nn_esc_only_options_stay_off_the_baselines_jobs(tmp_path):
    """An NN-ESC-only option changes the NN-ESC jobs (and run ids) only: a baseline's job is the
    same whatever it is, so a batch with it reuses the baselines' finished runs."""
    from av_drake.batch.runner import make_run_id
    from av_drake.recognition.cli import NN_ESC_ONLY_FLAGS
    from av_drake.recognition.protocol import NN_ESC_ONLY_OPTIONS, check_folder_options

    assert set(NN_ESC_ONLY_FLAGS) == set(NN_ESC_ONLY_OPTIONS)
    default = _occluded_jobs(tmp_path, "random_walk")
    options = dict(restart_mode="redraw", nn_esc_evidence=1.0)
    changed = _occluded_jobs(tmp_path, "random_walk", options)
    assert changed["random_walk"] == default["random_walk"]
    assert changed["nn_esc"] == {**default["nn_esc"], **options}
    assert make_run_id(changed["nn_esc"]) != make_run_id(default["nn_esc"])
    # The folder check asks the NN-ESC-only options of the NN-ESC lines only.
    lines = [dict(j, success=True) for j in changed.values()]
    check_folder_options(lines, options, None, tmp_path)
    with pytest.raises(ValueError, match="other options"):
        check_folder_options(lines, {}, None, tmp_path)
    with pytest.raises(ValueError, match="other options"):
        check_folder_options([dict(default["nn_esc"], success=True)], options, None, tmp_path)
    # A baseline line of an earlier version, which carried the NN-ESC-only options too, still fits.
    old_baseline = dict(changed["random_walk"], success=True, **options)
    check_folder_options([old_baseline], options, None, tmp_path)
    check_folder_options([old_baseline], {}, None, tmp_path)


def test_occlusion_edges_enter_every_optimizer_s_job(tmp_path):
    """``occlusion_edge_m`` changes the recognizer of every method: each job carries it (another
    run id), a line without it means 0, and a folder of one value refuses runs of the other."""
    from av_drake.batch.runner import make_run_id
    from av_drake.recognition.protocol import check_folder_options, job_recognition_params

    default = _occluded_jobs(tmp_path, "viewpoint_sweep")
    options = dict(occlusion_edge_m=0.03)
    changed = _occluded_jobs(tmp_path, "viewpoint_sweep", options)
    for method, job in changed.items():
        assert "occlusion_edge_m" not in default[method] and job == {**default[method], **options}
        assert make_run_id(job) != make_run_id(default[method])
        assert job_recognition_params(job).occlusion_edge_m == 0.03
        assert job_recognition_params(default[method]).occlusion_edge_m == 0.0
    lines = [dict(j, success=True) for j in changed.values()]
    check_folder_options(lines, options, None, tmp_path)
    with pytest.raises(ValueError, match="other options"):
        check_folder_options(lines, {}, None, tmp_path)
    with pytest.raises(ValueError, match="other options"):
        check_folder_options([dict(default["viewpoint_sweep"], success=True)], options, None, tmp_path)


def test_recognition_nn_esc_keeps_its_direction_on_a_class_restart_by_default(tmp_path):
    """The recognition default (measured, docs/recognition_studies.md): restart_mode "keep";
    the NN-ESC's own default stays the paper's eq. 9 (the grasp loop has no class restarts).
    The default NN-ESC jobs carry it (their run ids are not those of the "initial" versions)."""
    from av_drake.control.nn_esc import NnEscParams
    from av_drake.paths import builtin_object_set
    from av_drake.recognition.protocol import job_recognition_params, protocol_jobs

    assert RecognitionParams().nn_esc.restart_mode == "keep" and NnEscParams().restart_mode == "initial"
    (tmp_path / "model.json").write_text('{"arrays_sha256": "' + "0" * 64 + '"}')
    jobs = {j["optimizer"]: j for j in protocol_jobs(builtin_object_set(), tmp_path, objects=["a"], angles=[0],
                                                     methods=["nn_esc", "passive"], conditions=["occlusion"])}
    assert jobs["nn_esc"]["restart_mode"] == "keep" and "restart_mode" not in jobs["passive"]
    assert job_recognition_params(jobs["nn_esc"]).nn_esc.restart_mode == "keep"
    old = {k: v for k, v in jobs["nn_esc"].items() if k != "restart_mode"}  # a line of an earlier version
    assert job_recognition_params(old).nn_esc.restart_mode == "initial"
