"""Active recognition with the Gabor-jet recognizer: chosen by name, trained on rendered views
with the depth-image object region, the same diagram but for the recognizer, and a short run
from a poor view raising the correct class's probability.

The objects are the first three of the built-in set (by position, not by name).
"""

import dataclasses as dc
import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from av_drake import cli
from av_drake import recognition as rec
from av_drake.paths import builtin_object_set
from av_drake.perception.bag_of_features import BagOfFeatures
from av_drake.perception.gabor_recognizer import GaborJetClassifier
from av_drake.recognition.training import ViewSampling, train_recognizer
from av_drake.station import Scenario, load_object_set
from av_drake.station.scenario import CameraParams
from av_drake.station.station import PLATFORM_TOP_Z

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "recognition_diagram.py"
CAMERA = CameraParams(width=160, height=120)


@pytest.fixture(scope="module")
def names():
    return list(load_object_set(builtin_object_set()).names)[:3]


@pytest.fixture(scope="module")
def gabor_dir(names, tmp_path_factory):
    """Trained through the command line, with a UR5 run's viewsphere (the defaults)."""
    out = tmp_path_factory.mktemp("gabor") / "model"
    assert cli.main(["train-recognizer", "--recognizer", "gabor", "--out", str(out), "--only", *names,
                     "--n-train", "30", "--n-calib", "15", "--n-test", "5", "--width", str(CAMERA.width),
                     "--height", str(CAMERA.height), "--plot-grid", "0", "0", "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def gabor_model(gabor_dir):
    return GaborJetClassifier.load(gabor_dir)


@pytest.fixture(scope="module")
def bof_dir(names, tmp_path_factory):
    out = tmp_path_factory.mktemp("bof") / "model"
    train_recognizer(builtin_object_set(), out, n_train=4, n_calib=3, n_test=1, objects=names,
                     sampling=ViewSampling(width=CAMERA.width, height=CAMERA.height, radius=0.35),
                     plot_azimuths=0, plot_elevations=0, progress=False)
    return out


def _scenario(name, **kw):
    return Scenario(object=name, camera=CAMERA, **kw)


def _systems(loop):
    return {(s.get_name(), type(s).__name__) for s in loop.diagram.GetSystems()}


def _connections(loop):
    """{(destination system, input port): (source system, output port)} by names."""
    return {(dst.get_name(), dst.get_input_port(int(i)).get_name()):
            (src.get_name(), src.get_output_port(int(o)).get_name())
            for (dst, i), (src, o) in loop.diagram.connection_map().items()}


def test_trained_model_records_its_views_and_depth_region(gabor_dir, gabor_model, names):
    report = json.loads((gabor_dir / "training_report.json").read_text())
    assert report["class_names"] == names and report["n_train"] == 30
    meta = gabor_model.metadata
    assert meta["objects"] == names
    # The defaults are a UR5 run's viewsphere, not the bag-of-features command's.
    assert meta["training"]["radius"] == rec.RecognitionParams().radius
    assert meta["object_region"]["empty_views"] == {"train": 0, "calib": 0, "test": 0, "grid": 0}
    assert report["accuracy"] > 1.0 / len(names)


def test_swapping_the_recognizer_changes_nothing_else_in_the_diagram(names, gabor_model, bof_dir):
    params = rec.RecognitionParams(duration_sec=1.0)
    bof = rec.build_recognition_loop(_scenario(names[0]), params, BagOfFeatures.load(bof_dir))
    gabor = rec.build_recognition_loop(_scenario(names[0]), dc.replace(params, recognizer="gabor"), gabor_model)
    recognizer = {("recognizer", "Recognizer"), ("recognizer", "GaborJetRecognizer")}
    # The one block only the Gabor-jet recognizer needs: its object region from depth.
    region = {("object_region", "DepthObjectRegion")}
    assert _systems(bof) - recognizer == _systems(gabor) - recognizer - region
    assert _systems(gabor) - _systems(bof) == {("recognizer", "GaborJetRecognizer")} | region
    # Every connection except those into the recognizer and its region block is the same
    # (so the objective, supervisor, optimizer and log read the same ports).
    inside = ("recognizer", "object_region")
    cb = {k: v for k, v in _connections(bof).items() if k[0] not in inside}
    cg = {k: v for k, v in _connections(gabor).items() if k[0] not in inside}
    assert cb == cg
    into = {k: v for k, v in cg.items() if k[0] in ("objective", "supervisor")}
    assert into[("objective", "f_g")] == ("recognizer", "f_g")
    assert into[("supervisor", "probabilities")] == ("recognizer", "probabilities")
    assert into[("supervisor", "best_class")] == ("recognizer", "best_class")
    # What feeds the Gabor-jet recognizer: the camera, and the region from depth and pose.
    cg_all = _connections(gabor)
    assert cg_all[("recognizer", "object_mask")] == ("object_region", "object_mask")
    assert cg_all[("object_region", "depth_image")] == ("station", "camera.depth_image")
    assert cg_all[("object_region", "X_WC")] == ("station", "camera.body_pose_in_world")
    assert cg_all[("recognizer", "color_image")] == _connections(bof)[("recognizer", "color_image")]


def test_object_region_on_the_ur5_is_the_object(names, gabor_model):
    params = rec.RecognitionParams(recognizer="gabor")
    loop = rec.build_recognition_loop(_scenario(names[0]), params, gabor_model)
    assert loop.station.X_W_platform_top.translation()[2] == pytest.approx(PLATFORM_TOP_Z)  # training's plane
    context = loop.diagram.CreateDefaultContext()
    loop.station.set_joint_positions(loop.station.GetMyMutableContextFromRoot(context), loop.q0)
    region = loop.diagram.GetSubsystemByName("object_region")
    mask = region.GetOutputPort("object_mask").Eval(region.GetMyContextFromRoot(context)).data[..., 0] > 0
    # The label image is the test's ground truth only; the loop never reads it.
    station_ctx = loop.station.GetMyContextFromRoot(context)
    label = loop.station.GetOutputPort("camera.label_image").Eval(station_ctx).data[..., 0]
    truth = label == loop.station.object_label
    iou = (mask & truth).sum() / (mask | truth).sum()
    assert truth.sum() > 100 and iou > 0.9, iou


@pytest.mark.parametrize("index", [0, 1, 2])
def test_gabor_recognizer_raises_the_correct_class_from_a_poor_view(index, names, gabor_model):
    # The poor view: the platform angle (of four) and initial elevation (the default and 10 deg
    # above the lower bound) whose initial view gives the true class the lowest probability
    # (a passive run of one step gives the initial view's).
    base = rec.RecognitionParams(recognizer="gabor", duration_sec=6.0, stop_probability=0.999)
    p0 = {}
    for el in (base.initial_elevation_deg, base.elevation_limits_deg[0] + 10.0):
        passive = dc.replace(base, optimizer="passive", duration_sec=0.1, initial_elevation_deg=el)
        for a in (0.0, 90.0, 180.0, 270.0):
            p0[a, el] = rec.run_recognition(_scenario(names[index], platform_angle_deg=a), passive,
                                            gabor_model)["initial_p_true"]
    angle, el = min(p0, key=p0.get)
    params = dc.replace(base, initial_elevation_deg=el)
    loop = rec.build_recognition_loop(_scenario(names[index], platform_angle_deg=angle), params, gabor_model)
    summary, trajectory, _ = rec.simulate_recognition(loop, params)
    assert loop.recognizer.__class__.__name__ == "GaborJetRecognizer"
    assert summary["initial_p_true"] == pytest.approx(p0[angle, el], abs=1e-9)
    assert summary["initial_p_true"] < 0.6
    p_true = trajectory[:, rec.TRAJECTORY_COLUMNS.index("p_true")]
    print(f"{names[index]}: p_true {summary['initial_p_true']:.2f} at angle {angle:g} -> max {p_true.max():.2f}")
    assert p_true.max() > summary["initial_p_true"] + 0.15, (summary["initial_p_true"], p_true.max())


def test_a_scene_object_the_model_does_not_know_behaves_as_with_bof(names, gabor_model, bof_dir):
    unknown = list(load_object_set(builtin_object_set()).names)[3]
    out = {}
    for kind, model in (("gabor", gabor_model), ("bof", BagOfFeatures.load(bof_dir))):
        params = rec.RecognitionParams(recognizer=kind, optimizer="passive")
        out[kind] = rec.run_recognition(_scenario(unknown), params, model)
        assert out[kind]["recognizer"] == kind
    for key in ("true_class", "initial_p_true", "success", "correct_final", "initial_success"):
        assert out["gabor"][key] == out["bof"][key], key
    assert out["gabor"]["true_class"] is None and out["gabor"]["success"] is False


def test_params_and_loop_reject_a_wrong_recognizer(names, gabor_model):
    with pytest.raises(ValueError, match="unknown recognizer 'sift'"):
        rec.RecognitionParams(recognizer="sift")
    with pytest.raises(ValueError, match="recognizer is 'bof' but the model is a GaborJetClassifier"):
        rec.build_recognition_loop(_scenario(names[0]), rec.RecognitionParams(), gabor_model)


def test_command_lines_run_the_gabor_recognizer(names, gabor_dir, tmp_path, capsys):
    out = tmp_path / "cli"
    assert cli.main(["recognize", "--recognizer", "gabor", "--model", str(gabor_dir), "--object", names[1],
                     "--duration", "0.3", "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["recognizer"] == "gabor" and summary["object"] == names[1]
    assert "(gabor recognizer)" in capsys.readouterr().out
    assert "object_region" in (out / "diagram.dot").read_text()
    spec = importlib.util.spec_from_file_location("recognition_diagram", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    assert example.main(["--recognizer", "gabor", "--model", str(gabor_dir), "--object", names[2],
                         "--optimizer", "passive", "--out", str(tmp_path / "example")]) == 0
    assert json.loads((tmp_path / "example" / "summary.json").read_text())["recognizer"] == "gabor"


def test_protocol_jobs_and_results_carry_the_recognizer(names, gabor_dir, bof_dir, tmp_path):
    from av_drake.batch.runner import load_results, run_batch

    jobs = rec.protocol_jobs(builtin_object_set(), gabor_dir, objects=names[:1], methods=("passive",),
                             angles=(0,), recognizer="gabor", duration_sec=2.0)  # the folder's one time budget
    assert jobs and all(j["recognizer"] == "gabor" and j["model_dir"] == str(gabor_dir) for j in jobs)
    bof_jobs = rec.protocol_jobs(builtin_object_set(), bof_dir, objects=names[:1], methods=("passive",), angles=(0,))
    assert all("recognizer" not in j for j in bof_jobs)  # a bof job's dict (its run id) is unchanged
    run_batch(rec.recognition_job, jobs[:1], tmp_path / "results.jsonl", progress=False)
    (line,) = load_results(tmp_path / "results.jsonl")
    assert line["error"] is None and line["recognizer"] == "gabor" and line["optimizer"] == "passive"
    # Both recognizers in one folder: one table with a recognizer column and NN-ESC compared
    # across recognizers on the same conditions.
    rec.run_protocol(tmp_path, objects=names[:1], methods=("nn_esc",), angles=(0,), recognizer="gabor",
                     model_dir=gabor_dir, conditions=["no occlusion"], duration_sec=2.0, progress=False)
    rec.run_protocol(tmp_path, objects=names[:1], methods=("nn_esc",), angles=(0,), recognizer="bof",
                     model_dir=bof_dir, conditions=["no occlusion"], duration_sec=2.0, progress=False)
    table = (tmp_path / "table.md").read_text()
    rows = [ln for ln in table.splitlines() if ln.startswith("| no occlusion ")]
    assert {ln.split("|")[2].strip() for ln in rows} >= {"bof", "gabor"}, table
    assert "NN-ESC with the bof recognizer against NN-ESC with the other recognizer" in table
    assert "only nn_esc (that recognizer): reached 95%" in table  # not "the baseline"
    assert f"model `{gabor_dir}`" in table and f"model `{bof_dir}`" in table
    # A folder holds one model per recognizer: another gabor model is refused, naming it.
    other = tmp_path / "other_model"
    shutil.copytree(gabor_dir, other)
    doc = json.loads((other / "model.json").read_text())
    (other / "model.json").write_text(json.dumps({**doc, "arrays_sha256": "f" * 64}))
    with pytest.raises(ValueError, match="made with another model"):
        rec.run_protocol(tmp_path, objects=names[:1], methods=("nn_esc",), angles=(0,), recognizer="gabor",
                         model_dir=other, conditions=["no occlusion"], duration_sec=2.0, progress=False)


@pytest.mark.parametrize("argv, needle", [
    (["recognize", "--recognizer", "magic"], "unknown recognizer 'magic'"),
    (["recognize", "--recognizer", "gabor"], "--recognizer gabor needs --model DIR"),
    (["recognize", "--recognizer", "gabor", "--model", "/nonexistent-model"], "--model /nonexistent-model: no such"),
    (["recognize", "--recognizer", "gabor", "--model", "{empty}"], "not a recognizer model folder"),
    (["recognize", "--recognizer", "gabor", "--model", "{bof}"], "holds a bag-of-features model, not a Gabor-jet"),
    (["recognize", "--model", "{gabor}"], "use --recognizer gabor"),
    (["experiments", "recognition", "--out", "x", "--recognizer", "gabor"], "--recognizer gabor needs --model"),
    (["experiments", "recognition", "--out", "x", "--recognizer", "magic"], "unknown recognizer 'magic'"),
    (["train-recognizer", "--recognizer", "magic", "--out", "x"], "unknown recognizer 'magic'"),
    (["train-recognizer", "--recognizer", "gabor", "--out", "x", "--vocabulary-size", "9"],
     "--vocabulary-size is an option of --recognizer bof"),
])
def test_bad_recognizer_options_are_named_before_anything_runs(argv, needle, gabor_dir, bof_dir, tmp_path,
                                                               monkeypatch, capsys):
    (tmp_path / "empty").mkdir()
    argv = [a.format(empty=tmp_path / "empty", bof=bof_dir, gabor=gabor_dir) for a in argv]
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "runs").exists()
