"""What a grasping run reports: the console line of ``av-drake grasp`` and the silhouette
figures' grasps (the same grasp and quality as the summary).  No physics."""

import types

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraInfo

from av_drake.grasping import run as gr_run
from av_drake.grasping.cli import run_summary_line
from av_drake.grasping.executor import ALIGN, ExecutorState
from av_drake.grasping.params import GraspingParams
from av_drake.perception.efd_grasp import Grasp
from av_drake.perception.efd_grasp_system import EfdGraspScorerParams

BASE = dict(object="big", success=False, object_lift=-0.047, final_phase="optimize", initial_quality=-20.0,
            final_quality=-1.0, cycles=0, optimizer="nn_esc", dropped_time=None, physics_error=None,
            sim_time=1.782, wall_time=9.3)


@pytest.mark.parametrize("no_decision", [None, -1.0])  # -1.0: the sentinel of older summaries
def test_line_of_a_dropped_object_without_a_decision(no_decision):
    line = run_summary_line(dict(BASE, decision_time=no_decision, dropped_time=1.782))
    assert "-1.0" not in line and "t = -" not in line, line
    assert "no grasp decided" in line and "object dropped at t = 1.78 s" in line, line
    assert "-> -1.000" not in line  # no "final quality" of a grasp that was never decided


def test_line_of_a_decided_grasp():
    line = run_summary_line(dict(BASE, success=True, final_phase="done", initial_quality=0.131,
                                 final_quality=0.247, cycles=1, decision_time=4.12, sim_time=15.9))
    assert line.startswith("big: grasped")
    assert "0.131 -> 0.247" in line and "decided at t = 4.12 s after 1 NN-ESC cycle(s)" in line, line
    assert "dropped" not in line and "no grasp decided" not in line


def test_line_of_a_decided_grasp_that_was_not_executed_says_why():
    line = run_summary_line(dict(BASE, final_phase="failed", final_quality=-20.0, decision_time=12.1,
                                 grasp_status="touches_border"))
    assert "not executed: touches_border" in line and "image border" in line, line
    ok = run_summary_line(dict(BASE, success=True, final_phase="done", decision_time=4.1, grasp_status="ok"))
    assert "not executed" not in ok
    # Why the search ended: the paper's cycle rule or the budget (a summary without it says neither).
    assert run_summary_line(dict(BASE, decision_time=4.1, search_ended_by="cycle")).count("the cycle rule") == 1
    assert "search budget of 40 s reached" in run_summary_line(
        dict(BASE, decision_time=40.2, search_ended_by="budget", search_budget_sec=40.0))
    assert "budget" not in ok and "cycle rule" not in ok


def test_line_names_the_optimizer_and_a_diverged_solve():
    line = run_summary_line(dict(BASE, optimizer="passive", decision_time=0.0, final_phase="close",
                                 physics_error="failed to converge"))
    assert "NN-ESC" not in line and "decided at t = 0.00 s" in line and "failed to converge" in line


def _fake_loop(rerendered_depth):
    """A loop whose station re-renders ``rerendered_depth`` (what the old figure drew)."""
    info = CameraInfo(320, 240, np.pi / 4)
    X = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.6, 0.0, 0.5])
    ports = {"camera.depth_image": types.SimpleNamespace(data=rerendered_depth),
             "camera.body_pose_in_world": X}
    station = types.SimpleNamespace(
        camera_info=info, CreateDefaultContext=lambda: object(), set_joint_positions=lambda ctx, q: None,
        GetOutputPort=lambda name: types.SimpleNamespace(Eval=lambda ctx: ports[name]))
    return types.SimpleNamespace(station=station, q0=np.zeros(6), scorer_params=EfdGraspScorerParams())


def test_final_silhouette_draws_the_decided_grasp_on_the_decision_image(tmp_path):
    decided = Grasp(points=[[124.7, 132.7], [202.1, 103.4]], direction=[0.93, -0.36], quality=0.247, valid=True,
                    status="ok")
    depth_at_decision = np.full((240, 320), 0.4, np.float32)
    X_decision = RigidTransform([0.5, 0.1, 0.4])
    x = ExecutorState(phase=ALIGN, decision_time=4.12, decision_q=tuple(np.zeros(6)),
                      grasp=dict(decided.to_dict(), width_m=0.05, contacts_W=[[0, 0, 0], [0, 0.05, 0]]),
                      decision_depth=depth_at_decision, decision_X_WC=X_decision.GetAsMatrix4())
    views = gr_run.silhouette_views(_fake_loop(np.full((240, 320, 1), 0.3, np.float32)), x)
    final = views["final"]
    assert final["depth"] is depth_at_decision  # not re-rendered
    np.testing.assert_allclose(final["X_WC"].GetAsMatrix4(), X_decision.GetAsMatrix4())
    assert "4.12 s" in final["title"]
    # The figure's grasp is the summary's: final_quality and grasp_points come from x.grasp.
    summary_quality = float(x.grasp.get("quality", GraspingParams().grasp.invalid_quality))
    drawn = gr_run.write_silhouette_figure(tmp_path / "final.png", final["depth"], _fake_loop(None).station.camera_info,
                                           final["X_WC"], EfdGraspScorerParams(), title=final["title"],
                                           grasp=final["grasp"])
    assert drawn.quality == summary_quality
    np.testing.assert_allclose(drawn.points, x.grasp["points"])
    assert (tmp_path / "final.png").stat().st_size > 0
    # Without a decision there is no final figure.
    assert "final" not in gr_run.silhouette_views(_fake_loop(np.zeros((240, 320, 1), np.float32)),
                                                  ExecutorState())


def test_decision_time_prints_as_the_step_it_is():
    assert gr_run.decision_time_of(ExecutorState(decision_time=11.120000000000001)) == 11.12
    assert gr_run.decision_time_of(ExecutorState(decision_time=0.0)) == 0.0
    assert gr_run.decision_time_of(ExecutorState()) is None  # no decision (the executor's -1)


def test_a_report_of_runs_made_in_another_clone_names_this_clones_set(tmp_path):
    """--report-only on a folder whose lines name the set at a path that does not exist here
    (another clone) but record its content: the table names this clone's copy of the set and
    is the committed table, line for line."""
    import json
    from pathlib import Path

    from av_drake.grasping.protocol import write_report

    committed = Path(__file__).resolve().parents[1] / "results" / "grasping"
    lines = [json.loads(line) for line in (committed / "results.jsonl").read_text().splitlines() if line.strip()]
    out = tmp_path / "batch"
    out.mkdir()
    moved = [dict(r, object_set="/elsewhere/clone/models/grasp_objects/objects.yaml") for r in lines]
    (out / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in moved))
    text = write_report(out)
    assert "Object set: `models/grasp_objects/objects.yaml`" in text and "/elsewhere" not in text
    assert text == (committed / "table.md").read_text()
    assert "Scene" not in text  # the default cell
    (out / "results.jsonl").write_text("".join(json.dumps(dict(r, scene={"lighting": "dim"})) + "\n" for r in moved))
    assert 'Scene (the scenario fields that differ from the default cell): `{"lighting": "dim"}`' in write_report(out)
