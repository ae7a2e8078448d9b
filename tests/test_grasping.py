"""Active grasping: executor geometry, success check, a physics grasp of the box, the run
folder written by examples/grasp_diagram.py, the protocol grid and table, CLI errors."""

import argparse
import csv
import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from av_drake import grasping as gr
from av_drake.grasping import cli as gr_cli
from av_drake.grasping import run as gr_run
from av_drake.grasping import protocol as gr_protocol
from av_drake.station import Scenario

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "grasp_diagram.py"


def _scenario(**kw):
    return Scenario(object_set=str(gr.default_grasp_object_set()), **kw)


# --- pure executor helpers -------------------------------------------------------------

@pytest.mark.parametrize("direction, expected", [
    ((1.0, 0.0), 0.0),                 # already along the image x axis
    ((-1.0, 0.0), 0.0),                # the opposite direction is the same two-finger grasp
    ((1.0, 1.0), math.pi / 4),         # +v is down in the image: a positive rotation about z_C
    ((-1.0, 1.0), -math.pi / 4),       # flipped to the smaller rotation
    ((0.0, 2.0), math.pi / 2),         # need not be unit
])
def test_alignment_angle(direction, expected):
    assert gr.alignment_angle(direction) == pytest.approx(expected)


def test_alignment_angle_rejects_zero():
    with pytest.raises(ValueError, match="direction"):
        gr.alignment_angle((0.0, 0.0))


def test_grasp_target_aligns_closing_direction_with_gripper_x():
    R_WC = RotationMatrix.MakeXRotation(-2.3)  # looking down and forward
    p_W = np.array([[0.6, 0.04, 0.12], [0.6, -0.04, 0.10]])
    direction = np.array([0.6, 0.8])
    X = gr.grasp_target(p_W, R_WC, direction, support_z=0.0, tip_offset=0.02, tip_clearance=0.005)
    np.testing.assert_allclose(X.translation(), p_W.mean(axis=0))
    closing_W = R_WC @ np.array([0.6, 0.8, 0.0])
    assert abs(X.rotation().col(0) @ closing_W) == pytest.approx(1.0)
    np.testing.assert_allclose(X.rotation().col(2), R_WC.col(2), atol=1e-12)


def test_grasp_target_keeps_finger_tips_above_support():
    R_WC = RotationMatrix.MakeXRotation(math.pi)  # looking straight down (z_C = -z_W)
    p_W = np.array([[0.6, 0.02, 0.035], [0.6, -0.02, 0.035]])
    X = gr.grasp_target(p_W, R_WC, (1.0, 0.0), support_z=0.03, tip_offset=0.02, tip_clearance=0.008)
    # The tips (2 cm below G) end 8 mm above the support plane: G is raised along the axis.
    assert X.translation()[2] - 0.02 == pytest.approx(0.038)
    np.testing.assert_allclose(X.translation()[:2], [0.6, 0.0], atol=1e-12)


def test_interpolate_pose_ends_and_velocity():
    X0 = RigidTransform(RotationMatrix.MakeZRotation(0.2), [0.1, 0.0, 0.3])
    X1 = RigidTransform(RotationMatrix.MakeZRotation(1.0), [0.3, 0.1, 0.2])
    start, v0 = gr.interpolate_pose(X0, X1, 0.0, 2.0)
    end, v1 = gr.interpolate_pose(X0, X1, 2.5, 2.0)
    np.testing.assert_allclose(start.GetAsMatrix4(), X0.GetAsMatrix4(), atol=1e-12)
    np.testing.assert_allclose(end.GetAsMatrix4(), X1.GetAsMatrix4(), atol=1e-12)
    assert np.allclose(v0, 0) and np.allclose(v1, 0)
    # Mid-segment velocity is the time derivative of the pose (finite difference).
    h = 1e-5
    a, v = gr.interpolate_pose(X0, X1, 0.7, 2.0)
    b, _ = gr.interpolate_pose(X0, X1, 0.7 + h, 2.0)
    np.testing.assert_allclose(v[3:], (b.translation() - a.translation()) / h, rtol=1e-4)
    assert v[2] == pytest.approx(
        (RotationMatrix(b.rotation()) @ a.rotation().inverse()).ToAngleAxis().angle() / h, rel=1e-4)


def _trajectory(obj_z, tcp_z, t):
    col = {c: i for i, c in enumerate(gr.TRAJECTORY_COLUMNS)}
    tr = np.zeros((len(t), len(gr.TRAJECTORY_COLUMNS)))
    tr[:, 0] = t
    tr[:, col["object_z"]] = obj_z
    tr[:, col["grasp_z"]] = tcp_z
    return tr


def test_grasp_success_check():
    t = np.linspace(0, 4, 9)
    held = _trajectory(0.03 + 0.1 * (t > 1), 0.15 + 0.1 * (t > 1), t)
    assert gr.grasp_success(held, hold_start=2.0, support_z=0.03, height=0.05, slip=0.02)["success"]
    dropped = _trajectory(np.full_like(t, 0.03), 0.15 + 0.1 * (t > 1), t)
    assert not gr.grasp_success(dropped, hold_start=2.0, support_z=0.03, height=0.05, slip=0.02)["success"]
    # Still high at the end but sliding out of the hand during the hold.
    sliding = _trajectory(0.2 - 0.02 * t, np.full_like(t, 0.25), t)
    result = gr.grasp_success(sliding, hold_start=2.0, support_z=0.03, height=0.05, slip=0.02)
    assert not result["success"] and result["hold_slip"] == pytest.approx(0.04)
    # Swinging about the grasp point (constant distance) while lifted is still held.
    col = {c: i for i, c in enumerate(gr.TRAJECTORY_COLUMNS)}
    swinging = _trajectory(np.full_like(t, 0.17), np.full_like(t, 0.25), t)
    swinging[:, col["object_x"]] = 0.08 * np.sin(t)
    swinging[:, col["object_z"]] = 0.25 - 0.08 * np.cos(t)
    assert gr.grasp_success(swinging, hold_start=2.0, support_z=0.03, height=0.05, slip=0.02)["success"]


# --- physics ---------------------------------------------------------------------------

def test_box_grasp_from_good_view_succeeds(released_diagrams):
    """The issue's required test: a short grasp of the box in physics from a good view. The run
    releases its diagram (a batch's runs in one process do not keep theirs)."""
    from av_drake.grasping import run as run_module

    watch = released_diagrams(run_module)
    summary = gr.run_grasping(_scenario(object="box"), gr.GraspingParams(optimizer="none"))
    assert len(watch.refs) == 1 and watch.freed()
    assert summary["final_valid"] and summary["final_phase"] == "done"
    assert summary["success"], summary
    # Lifted by about the commanded 10 cm and not slipping.
    assert 0.07 < summary["object_lift"] < 0.2
    assert summary["hold_slip"] < 0.02


def test_example_writes_consistent_run_folder(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location("grasp_diagram", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    out = tmp_path / "run"
    drawn, draw = {}, gr_run.write_silhouette_figure

    def record(path, depth, camera_info, X_WC, scorer_params, **kw):
        grasp = draw(path, depth, camera_info, X_WC, scorer_params, **kw)
        rescored = gr_run.score_depth_image(depth, camera_info, X_WC, scorer_params)
        drawn[Path(path).name] = (grasp, rescored)
        return grasp

    monkeypatch.setattr(gr_run, "write_silhouette_figure", record)
    there_before_summary, write_summary = [], gr_run.write_summary

    def summary_last(folder, summary):  # summary.json is the run folder's last file
        there_before_summary.extend(sorted(p.name for p in folder.iterdir()))
        write_summary(folder, summary)

    monkeypatch.setattr(gr_run, "write_summary", summary_last)
    assert example.main(["--out", str(out), "--object", "box", "--budget", "1.0", "--seed", "3"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted([*there_before_summary, "summary.json"])
    for name in ("summary.json", "trajectory.csv", "quality_velocity.png", "initial_silhouette.png",
                 "final_silhouette.png", "diagram.dot"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    for key in ("success", "initial_quality", "final_quality", "cycles", "grasp_points"):
        assert key in summary, key
    assert summary["object"] == "box" and summary["seed"] == 3 and summary["optimizer"] == "nn_esc"
    # Every setting of the run, its world included (strict JSON: no Infinity).
    assert summary["settings"]["scenario"]["object"] == "box" and summary["settings"]["scenario"]["lighting"] == "nominal"
    assert summary["settings"]["params"]["optimize_budget_sec"] == 1.0
    json.loads((out / "summary.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in summary.json"))
    # The 1 s budget ends the search (no cycle completes that fast at 2 cm/s) ...
    assert summary["decision_time"] >= 1.0 and summary["cycles"] == 0
    assert summary["search_ended_by"] == "budget" and summary["search_budget_sec"] == 1.0
    assert "the search budget of 1 s reached" in gr_cli.run_summary_line(summary)
    with open(out / "trajectory.csv") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == gr.TRAJECTORY_COLUMNS
    phases = [r[gr.TRAJECTORY_COLUMNS.index("phase")] for r in rows[1:]]
    assert phases[0] == "optimize" and phases[-1] in ("hold", "done")
    assert "close" in phases and "lift" in phases
    t = np.array([float(r[0]) for r in rows[1:]])
    assert np.all(np.diff(t) > 0) and t[-1] <= summary["sim_time"] + 1e-9
    # ... and the grasp points are in the image.
    points = np.asarray(summary["grasp_points"])
    assert points.shape == (2, 2) and np.all((points >= 0) & (points < [320, 240]))
    assert "grasp_executor" in (out / "diagram.dot").read_text()
    # The silhouettes show the summary's grasps: the final one the decided grasp, on the image
    # it was decided on (rescoring that image finds it again), the initial one t = 0's.
    final, rescored = drawn["final_silhouette.png"]
    assert final.quality == summary["final_quality"] and rescored.quality == summary["final_quality"]
    np.testing.assert_allclose(final.points, summary["grasp_points"])
    initial, _ = drawn["initial_silhouette.png"]
    assert initial.quality == summary["initial_quality"]
    np.testing.assert_allclose(initial.points, summary["initial_grasp_points"])


# --- protocol --------------------------------------------------------------------------

def test_protocol_grid_and_table():
    jobs = gr.grasp_protocol_jobs(gr.default_grasp_object_set())
    assert len(jobs) == 6 * 3 * 2 * 3  # objects x orientations x initial views x methods
    assert {j["optimizer"] for j in jobs} == {"nn_esc", "passive", "random_walk"}
    assert {j["initial_views"] for j in jobs} == {"hard"}
    conditions = {(j["object"], j["orientation_deg"], j["initial_pose"]) for j in jobs}
    assert len(conditions) == 36
    for c in conditions:  # all methods of a condition share its seed
        seeds = {j["seed"] for j in jobs if (j["object"], j["orientation_deg"], j["initial_pose"]) == c}
        assert len(seeds) == 1
    results = [dict(object="box", optimizer="nn_esc", success=True, final_valid=True, final_quality=2.0),
               dict(object="box", optimizer="nn_esc", success=False, final_valid=True, final_quality=1.0),
               dict(object="box", optimizer="none", success=False, final_valid=False, final_quality=-1.0),
               dict(object="racket", optimizer="none", success=True, final_valid=True, final_quality=0.5),
               dict(object="racket", optimizer="nn_esc", error="boom")]
    table = gr.grasp_protocol_table(results)
    lines = table.splitlines()
    box = next(line for line in lines if line.startswith("| box"))
    overall = next(line for line in lines if line.startswith("| overall"))
    assert "1/2" in box and "0/1" in box and "1.5" in box
    assert "1/2" in overall and "1/2" in overall.split("|", 3)[3]
    assert box.rstrip(" |").endswith("6/6")  # the paper's figure beside its box
    # Not every paper object in the table: no paper figure beside the overall row.
    assert not overall.rstrip(" |").endswith("19/24")
    every = results + [dict(object=o, optimizer="nn_esc", success=True, final_valid=True, final_quality=1.0)
                       for o in gr_protocol.PAPER_TABLE_II if o != "overall"]
    overall = next(line for line in gr.grasp_protocol_table(every).splitlines() if line.startswith("| overall"))
    assert overall.rstrip(" |").endswith("19/24")
    # Another object set (a user's object that happens to be called box): no paper figures.
    lines = gr.grasp_protocol_table(every, paper=False).splitlines()
    assert not any(line.rstrip(" |").endswith(("6/6", "19/24")) for line in lines if line.startswith("| "))


def test_grasp_command_starts_where_a_protocol_job_starts(monkeypatch, tmp_path):
    """`av-drake grasp --initial-views hard` (or --initial-view) gives the run a protocol line ran."""
    seen = {}

    def fake_run(scenario, params, **_):
        seen["view"] = params.initial_view
        return dict(object=scenario.object, success=False, object_lift=0.0, final_phase="optimize",
                    initial_quality=0.0, final_quality=0.0, cycles=0, optimizer=params.optimizer,
                    decision_time=None, dropped_time=None, physics_error=None, sim_time=0.0, wall_time=0.0)

    hard = {}
    monkeypatch.setattr(gr_cli, "run_grasping", fake_run)
    monkeypatch.setattr(gr_cli, "rule_initial_view",
                        lambda scenario, params, rule: hard.setdefault("call", (scenario.platform_angle_deg,
                                                                                params.initial_pose, rule)) and
                        ((200.0, 30.0) if rule == "hard" else None))
    gr_cli.run_from_args(_run_args(out=tmp_path / "a", initial_views="hard", initial_pose=1, orientation=120.0))
    assert hard["call"] == (120.0, 1, "hard") and seen["view"] == (200.0, 30.0)
    gr_cli.run_from_args(_run_args(out=tmp_path / "b", initial_view=[150.0, 20.0]))
    assert seen["view"] == (150.0, 20.0)
    gr_cli.run_from_args(_run_args(out=tmp_path / "c"))
    assert seen["view"] is None  # the fixed pose's own view


def test_rule_initial_view_is_the_protocol_jobs_view(monkeypatch):
    calls, rule_initial_view = [], gr_protocol.rule_initial_view
    monkeypatch.setattr(gr_protocol, "run_grasping", lambda scenario, params: calls.append(params) or {})
    monkeypatch.setattr(gr_protocol, "object_set_digest", lambda path: "x")
    monkeypatch.setattr(gr_protocol, "rule_initial_view", lambda scenario, params, rule: (12.0, 34.0))
    job = dict(object_set=str(gr.default_grasp_object_set()), object="box", orientation_deg=0.0, initial_pose=1,
               optimizer="nn_esc", seed=3, initial_views="hard")
    assert gr_protocol.grasping_job(job) == {"object_set_sha256": "x"}
    assert calls[0].initial_view == (12.0, 34.0) and calls[0].initial_pose == 1
    assert rule_initial_view(None, calls[0], "fixed") is None
    with pytest.raises(ValueError, match="initial_views"):
        rule_initial_view(None, calls[0], "easy")


# --- command-line errors -----------------------------------------------------------------

def _run_args(**kw):
    parser = argparse.ArgumentParser()
    gr_cli.add_run_arguments(parser)
    args = parser.parse_args([])
    for k, v in kw.items():
        setattr(args, k, v)
    return args


@pytest.mark.parametrize("change, match", [
    (dict(initial_pose=5), "--initial-pose"),
    (dict(budget=-1.0), "--budget"),
    (dict(objects=Path("/no/such/set.yaml")), "--objects"),
    (dict(object="teapot"), "teapot"),
    (dict(optimizer="gradient"), "optimizer"),
    (dict(orientation=float("nan")), "--orientation"),
    (dict(initial_view=[180.0, float("nan")]), "--initial-view"),
    (dict(initial_view=[180.0, 40.0], initial_views="hard"), "exclude each other"),
])
def test_run_from_args_rejects_bad_input(change, match, tmp_path):
    with pytest.raises(ValueError, match=match):
        gr_cli.run_from_args(_run_args(out=tmp_path / "never", **change))
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize("argv, match", [
    (["--methods", "magic"], "magic"),
    (["--initial-poses", "2"], "initial pose"),
    (["--only", "teapot"], "teapot"),
    (["--workers", "0"], "--workers"),
    (["--orientations", "0", "0"], "--orientations 0 are the same orientation"),
    (["--orientations", "0", "360", "120"], "--orientations 0 360 are the same orientation"),
    (["--initial-poses", "1", "1"], "--initial-poses lists 1 more than once"),
])
def test_protocol_from_args_rejects_bad_input(argv, match, tmp_path):
    parser = argparse.ArgumentParser()
    gr_cli.add_protocol_arguments(parser)
    args = parser.parse_args(["--out", str(tmp_path / "batch")] + argv)
    with pytest.raises(ValueError, match=match):
        gr_cli.protocol_from_args(args)
    assert not (tmp_path / "batch" / "results.jsonl").exists()


def test_compress_quality_is_odd_monotonic_and_relative():
    q = np.array([-1.0, 0.0, 1.0, 2.0, 10.0, 1000.0])
    c = gr.compress_quality(q)
    assert np.all(np.diff(c) > 0) and c[1] == 0.0
    np.testing.assert_allclose(gr.compress_quality(-q), -c)
    # Doubling a large quality adds about log 2, whatever its size.
    assert gr.compress_quality(2000.0) - gr.compress_quality(1000.0) == pytest.approx(math.log(2), abs=1e-3)


def test_protocol_runs_and_resumes(tmp_path):
    kw = dict(objects=["box"], methods=["none"], orientations=[0.0], initial_poses=[0], progress=False,
              initial_views="fixed")
    first = gr.run_grasp_protocol(tmp_path, **kw)
    assert len(first) == 1 and first[0].get("error") is None and first[0]["success"]
    table = (tmp_path / "table.md").read_text()
    assert "| box" in table and "1/1" in table
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    # Resuming finds the finished run and runs nothing again.
    again = gr.run_grasp_protocol(tmp_path, **kw)
    assert (tmp_path / "results.jsonl").read_text().splitlines() == lines
    assert again[0]["run_id"] == first[0]["run_id"]


def test_a_batch_that_adds_runs_writes_the_table_of_the_whole_folder(tmp_path):
    # A second batch into the folder (another orientation here; another method alike) used to
    # write a table.md of its own runs only, the first batch's left out until --report-only.
    kw = dict(objects=["box"], methods=["none"], initial_poses=[0], progress=False, initial_views="fixed")
    gr.run_grasp_protocol(tmp_path, orientations=[0.0], **kw)
    assert "; 1 runs; orientations [0.0] deg" in (tmp_path / "table.md").read_text()
    second = gr.run_grasp_protocol(tmp_path, orientations=[120.0], **kw)
    assert len(second) == 1
    table = (tmp_path / "table.md").read_text()
    assert "; 2 runs; orientations [0.0, 120.0] deg" in table
    assert table == gr_protocol.write_report(tmp_path)  # what --report-only writes from the folder


def test_protocol_resumes_a_folder_made_in_another_clone(tmp_path):
    # The same object set at another path (a folder copied from another clone): the finished
    # run is found again, not rerun.
    import shutil
    src = gr.default_grasp_object_set().parent
    set_a, set_b = tmp_path / "cloneA" / "objs", tmp_path / "cloneB" / "objs"
    shutil.copytree(src, set_a)
    shutil.copytree(src, set_b)
    kw = dict(objects=["box"], methods=["none"], orientations=[0.0], initial_poses=[0], progress=False,
              initial_views="fixed")
    out = tmp_path / "out"
    first = gr.run_grasp_protocol(out, object_set=set_a / "objects.yaml", **kw)
    assert len(first) == 1 and first[0].get("error") is None
    again = gr.run_grasp_protocol(out, object_set=set_b / "objects.yaml", **kw)
    assert len(again) == 1
    # Not rerun: the same line, its wall time included, and nothing appended.
    assert again[0]["run_id"] == first[0]["run_id"] and again[0]["wall_time_s"] == first[0]["wall_time_s"]
    assert len((out / "results.jsonl").read_text().splitlines()) == 1


def test_a_runs_seed_does_not_depend_on_the_subset_or_the_order():
    # The same run (object, orientation, pose) gets the same seed in the full grid and in an
    # --only subset listed in another order; both methods of a condition share it.
    full = gr.grasp_protocol_jobs(gr.default_grasp_object_set())
    subset = gr.grasp_protocol_jobs(gr.default_grasp_object_set(), objects=["wine_glass", "beer_bottle"],
                                    orientations=[240.0, 0.0, 120.0])
    seed = {(j["object"], j["orientation_deg"], j["initial_pose"], j["optimizer"]): j["seed"] for j in full}
    assert len(subset) == 36
    for j in subset:
        assert j["seed"] == seed[(j["object"], j["orientation_deg"], j["initial_pose"], j["optimizer"])]
    assert len({j["seed"] for j in full}) == 36  # one per condition
    other = gr.grasp_protocol_jobs(gr.default_grasp_object_set(), objects=["box"], base_seed=1)
    assert {j["seed"] for j in other}.isdisjoint({j["seed"] for j in full})


def test_report_only_rewrites_the_table_with_intervals_and_the_paired_test(tmp_path, capsys):
    lines = []
    for i, (obj, pose, nn, base) in enumerate([("box", 0, True, False), ("box", 1, True, True),
                                              ("mug", 0, False, False), ("mug", 1, True, False)]):
        for method, ok in (("nn_esc", nn), ("none", base)):  # an old results file says "none"
            lines.append(json.dumps(dict(run_id=f"{i}-{method}", object_set="set.yaml", object=obj,
                                         orientation_deg=0.0, initial_pose=pose, optimizer=method, seed=i,
                                         optimize_budget_sec=40.0, success=ok, final_valid=True,
                                         final_quality=1.0, physics_error=None, error=None)))
    (tmp_path / "results.jsonl").write_text("\n".join(lines) + "\n")
    args = argparse.ArgumentParser()
    gr_cli.add_protocol_arguments(args)
    assert gr_cli.protocol_from_args(args.parse_args(["--out", str(tmp_path), "--report-only"])) == 0
    table = (tmp_path / "table.md").read_text()
    assert "| overall" in table and "3/4 [30, 95]%" in table and "1/4 [5, 70]%" in table
    # 2 runs only NN-ESC grasped, none only the baseline: p = 2 / 4.
    assert "| all objects | passive  |           4 |" in table and "| 0.5" in table
    assert table in capsys.readouterr().out + "\n"


def test_report_only_counts_a_run_once_when_its_folder_was_resumed_from_another_clone(tmp_path):
    # The same two runs, made with the object set at two paths (another clone), and one more.
    common = dict(object="box", orientation_deg=0.0, optimize_budget_sec=40.0, initial_views="hard",
                  final_valid=True, final_quality=1.0, physics_error=None, error=None)
    lines = [dict(common, run_id=f"{where}-{pose}", object_set=f"/{where}/models/grasp_objects/objects.yaml",
                  initial_pose=pose, optimizer="nn_esc", seed=pose, success=(where == "b"))
             for where in ("a", "b") for pose in (0, 1)]
    lines.append(dict(common, run_id="b-other-seed", object_set="/b/models/grasp_objects/objects.yaml",
                      initial_pose=0, optimizer="nn_esc", seed=7, success=False))
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(ln) + "\n" for ln in lines))
    text = gr_protocol.write_report(tmp_path)
    # 3 runs (the newest line of each: clone b's), not 5.
    assert "3 runs" in text and "2/3" in text, text


def _set_of_one(folder, mesh_src):
    """An object set of one object ``thing`` with the mesh of ``mesh_src`` (a built-in grasp object)."""
    import shutil
    folder.mkdir()
    spec = next(s for s in gr_protocol.load_object_set(gr.default_grasp_object_set()) if s.name == mesh_src)
    for f in spec.mesh.parent.iterdir():
        shutil.copy(f, folder / f.name)
    (folder / "objects.yaml").write_text(f"objects:\n  - name: thing\n    mesh: {spec.mesh.name}\n")
    return folder / "objects.yaml"


def test_a_grasping_folder_holds_the_runs_of_one_object_set(tmp_path):
    set_a = _set_of_one(tmp_path / "setA", "box")
    set_b = _set_of_one(tmp_path / "setB", "spray_bottle")
    out = tmp_path / "out"
    out.mkdir()
    line = dict(run_id="a", object_set=str(set_a), object="thing", orientation_deg=0.0, initial_pose=0,
                optimizer="passive", seed=1, optimize_budget_sec=40.0, initial_views="fixed", success=False,
                final_valid=True, final_quality=1.0, physics_error=None, error=None,
                object_set_sha256=gr_protocol.object_set_digest(set_a))
    (out / "results.jsonl").write_text(json.dumps(line) + "\n")
    gr_protocol.check_folder_object_set(out, set_a)  # the same set: fine
    with pytest.raises(ValueError, match="setA/objects.yaml, not .*setB"):
        gr_protocol.check_folder_object_set(out, set_b)
    # The same file, edited (another mesh for thing): named as edited.
    (set_a.parent / "objects.yaml").write_text("objects:\n  - name: thing\n    mesh: box.obj\n    scale: 1.1\n")
    with pytest.raises(ValueError, match="other content"):
        gr_protocol.check_folder_object_set(out, set_a)
    # The protocol refuses before running anything.
    with pytest.raises(ValueError, match="setA/objects.yaml, not"):
        gr.run_grasp_protocol(out, object_set=set_b, methods=["passive"], orientations=[0.0], initial_poses=[0])
    # A folder that holds runs of both: --report-only refuses instead of mixing them.
    other = dict(line, run_id="b", object_set=str(set_b), object_set_sha256=gr_protocol.object_set_digest(set_b))
    (out / "results.jsonl").write_text(json.dumps(line) + "\n" + json.dumps(other) + "\n")
    with pytest.raises(ValueError, match="more than one object set"):
        gr_protocol.write_report(out)


def test_a_folder_resumed_from_another_clone_is_one_object_set(tmp_path):
    # Lines of earlier versions have no content hash: the path's last two parts decide.
    line = dict(object_set="/old/clone/models/grasp_objects/objects.yaml", object="box")
    assert gr_protocol.folder_object_set([line], tmp_path) == (line["object_set"], None)
    gr_protocol.folder_object_set([line, dict(line, object_set=str(gr.default_grasp_object_set()))], tmp_path)
    with pytest.raises(ValueError, match="more than one object set"):
        gr_protocol.folder_object_set([line, dict(line, object_set="/mine/objects.yaml")], tmp_path)


def test_a_depth_range_without_the_object_is_refused_before_the_scene_is_built():
    # The colour camera clips beyond twice `far`: an object outside the depth range would leave
    # the grasp scorer a silhouette of nothing, with no error from the renderer.
    from av_drake.grasping.loop import build_grasping_loop
    from av_drake.station.scenario import CameraParams
    scenario = Scenario(camera=CameraParams(depth_range=[0.02, 0.2]))
    with pytest.raises(ValueError, match=r"camera.depth_range=\[0.02, 0.2\] does not hold the object, 0.35 m "
                                         r"from the camera \(GraspingParams.radius\)"):
        build_grasping_loop(scenario, gr.GraspingParams())


def test_the_grasp_loop_has_the_relaxed_time_barrier_at_its_nn_escs_rate():
    """Both loops continue eq. 16 linearly near tau_o at the slope the peak detector follows,
    the NN-ESC's M (eq. 4); the grasping protocol was rerun with it on 2026-12-25 (the cliff
    form's runs in results/grasping/previous_time_barrier_cliff/)."""
    import math

    from av_drake.control.objective import ObjectiveParams

    params = gr.GraspingParams()
    assert params.objective == ObjectiveParams()
    assert math.isfinite(params.objective.time_barrier_rate)
    assert params.objective.time_barrier_rate == params.nn_esc.M == 0.2
