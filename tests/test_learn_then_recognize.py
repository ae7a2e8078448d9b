"""examples/learn_then_recognize.py (issue #12): the iiwa learns, the UR5 recognises with what it learned.

A shortened run: the built-in set's first three objects (by position), small images, few
snapshots, short scans and a few simulated seconds of recognition.
"""

import dataclasses as dc
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from av_drake.object_learning.learning_protocol import TRAIN_LIGHTING, load_split
from av_drake.paths import builtin_object_set
from av_drake.recognition.loop import TRAJECTORY_COLUMNS, RecognitionParams, build_recognition_loop
from av_drake.recognition.recognizers import load_recognizer_model
from av_drake.recognition.run import run_recognition, simulate_recognition
from av_drake.station import Scenario, load_object_set
from av_drake.station.scenario import CameraParams

ROOT = Path(__file__).resolve().parents[1]
W, H = 160, 120
ROW_KEYS = {"object", "learned_snapshots", "learning_accuracy", "platform_angle_deg", "initial_p_true",
            "final_p_true", "max_p_true", "reached_95", "final_guess", "correct_final", "recognizer"}


def _example():
    spec = importlib.util.spec_from_file_location("learn_then_recognize", ROOT / "examples" / "learn_then_recognize.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def example():
    return _example()


@pytest.fixture(scope="module")
def names():
    return [s.name for s in load_object_set(builtin_object_set())][:3]


@pytest.fixture(scope="module")
def result(example, tmp_path_factory):
    out = tmp_path_factory.mktemp("l2r") / "run"
    assert example.main(["--first", "3", "--out", str(out), "--width", str(W), "--height", str(H),
                         "--train-views", "24", "--test-views", "8", "--scan-sec", "8", "--rate", "4",
                         "--duration", "4", "--transfer-views", "4", "--no-progress"]) == 0
    return out, json.loads((out / "summary.json").read_text())


def test_both_run_folders_and_the_summary_are_written(result, names):
    out, summary = result
    assert (out / "summary.md").is_file()
    for f in ("results.jsonl", "table.md", "results.json", "classifier_em/model.json"):
        assert (out / "learning" / f).is_file(), f
    assert [r["object"] for r in summary["objects"]] == names
    learning = json.loads((out / "learning" / "results.json").read_text())
    for row in summary["objects"]:
        assert ROW_KEYS <= set(row), ROW_KEYS - set(row)
        run_dir = out / "recognition" / row["object"]
        for f in ("summary.json", "trajectory.csv", "probability.png", "diagram.dot"):
            assert (run_dir / f).is_file(), (row["object"], f)
        assert row["learned_snapshots"] > 0 and 0.0 <= row["learning_accuracy"] <= 1.0
        # over every training light's scan: the views the learning table counts, and of them
        # the EM-segmented snapshots the classifier was trained on
        assert row["train_views"] == 24 * len(TRAIN_LIGHTING) == learning["views"]["train"][row["object"]]
        train = load_split(out / "learning", row["object"], "train", TRAIN_LIGHTING)
        assert row["learned_snapshots"] == int(train["em_valid"].sum()) <= row["train_views"]
        assert 0.0 <= row["initial_p_true"] <= 1.0 and 0.0 <= row["final_p_true"] <= 1.0
        assert row["max_p_true"] >= max(row["initial_p_true"], row["final_p_true"]) - 1e-9
        assert (f"| {row['object']} | {row['learned_snapshots']} of {row['train_views']} |"
                in (out / "summary.md").read_text())
    em = summary["learning"]["em"]
    assert em["correct"] + em["errors"] > 0 and em["rate"] is not None
    transfer = summary["transfer"]
    confusion = transfer["confusion"]
    assert transfer["views"] == 4 * len(names) == sum(map(sum, confusion))
    assert [sum(row) for row in confusion] == [4] * len(names)
    assert transfer["accuracy"] == pytest.approx(sum(confusion[i][i] for i in range(len(names))) / (4 * len(names)))
    assert [r["transfer_accuracy"] for r in summary["objects"]] == [transfer["per_object"][n] for n in names]


def test_recognition_runs_used_the_learned_gabor_model(result, names):
    out, summary = result
    model_dir = out / "learning" / "classifier_em"
    assert Path(summary["model_dir"]) == model_dir
    model = load_recognizer_model("gabor", model_dir)
    assert list(model.class_names) == names  # learned on exactly the chosen objects
    assert model.gabor.mask_object  # the example's default: object pixels only (--paper-window: all)
    for row in summary["objects"]:
        run = json.loads((out / "recognition" / row["object"] / "summary.json").read_text())
        assert run["recognizer"] == "gabor" and run["true_class"] == row["object"]
        assert "GaborJetRecognizer" in (out / "recognition" / row["object"] / "diagram.dot").read_text()
        # the same scene's initial view through the learned model gives the run's initial p_true
        scenario = Scenario(object_set=run["object_set"], object=run["object"],
                            platform_angle_deg=run["platform_angle_deg"], seed=run["seed"],
                            camera=CameraParams(width=W, height=H))
        again = run_recognition(scenario, RecognitionParams(optimizer="passive", recognizer="gabor"), model)
        assert again["initial_p_true"] == pytest.approx(run["initial_p_true"], abs=1e-9)


def test_transfer_accuracy_is_reproduced_from_the_model_folder(example, result, names):
    out, summary = result
    model = load_recognizer_model("gabor", out / "learning" / "classifier_em")
    again = example.transfer_accuracy(model, Path(summary["object_set"]), names, CameraParams(width=W, height=H),
                                      4, 0)
    assert again == summary["transfer"]


def test_the_summary_counts_the_runs_whose_probability_rose(example, result):
    _, summary = result
    rows = summary["objects"]
    rose = [r["final_p_true"] > r["initial_p_true"] + example.RISE_MARGIN for r in rows]
    assert summary["recognition"]["p_true_rose"] == sum(rose)
    assert summary["recognition"]["correct_final"] == sum(r["correct_final"] for r in rows)


def test_the_learned_classifier_drives_nn_esc_up_from_a_poor_view(result, names):
    # The poor view: the object and platform angle (of four) whose initial view gives the
    # learned classifier's true class the lowest probability (a passive run of one step gives
    # the initial view's); from there a short NN-ESC run, the learned classifier its black box.
    out, _ = result
    model = load_recognizer_model("gabor", out / "learning" / "classifier_em")
    # The protocol's budget; the paper's NN-ESC (no escape leg: the leg leaves a maximum that makes
    # no more progress, by design, and the second half's mean below says nothing of the climb then).
    base = RecognitionParams(recognizer="gabor", duration_sec=30.0, stop_probability=0.999, nn_esc_stall_sec=0.0)
    passive = dc.replace(base, optimizer="passive", duration_sec=0.1)
    camera = CameraParams(width=W, height=H)
    p0 = {(n, a): run_recognition(Scenario(object=n, platform_angle_deg=a, camera=camera), passive,
                                  model)["initial_p_true"] for n in names for a in (0.0, 90.0, 180.0, 270.0)}
    name, angle = min(p0, key=p0.get)
    loop = build_recognition_loop(Scenario(object=name, platform_angle_deg=angle, camera=camera), base, model)
    summary, trajectory, _ = simulate_recognition(loop, base)
    assert loop.recognizer.__class__.__name__ == "GaborJetRecognizer"
    assert summary["initial_p_true"] == pytest.approx(p0[name, angle], abs=1e-9) and summary["initial_p_true"] < 0.5
    p_true = trajectory[:, TRAJECTORY_COLUMNS.index("p_true")]
    f_g = trajectory[:, TRAJECTORY_COLUMNS.index("f_g")]
    print(f"{name} at {angle:g} deg: f_g {f_g[0]:.2f} -> max {f_g.max():.2f} (second half "
          f"{f_g[len(f_g) // 2:].mean():.2f}), "
          f"p_true {summary['initial_p_true']:.2f} -> max {p_true.max():.2f}")
    # What the NN-ESC promises is to climb its black box's success value, and it does: its best
    # f_g rises above the initial view's by more than delta_1 (the smallest rise its own
    # hysteresis counts as progress), and the run's second half stays above the initial view on
    # average (a climb, not one lucky frame; a passive run stays at its initial value).  Whether
    # the true class's probability climbs with it depends on the classifier: this shortened
    # run's (24 views of 8 s scans at 160x120; 50-60% on the transfer views) is often
    # confidently wrong at its poorest view.  Measured here at 5035351: cereal_box at 180 deg,
    # f_g -0.16 -> max 0.01 (second half -0.06), p_true 0.03 -> max 0.17; at f102cd0 (other
    # masks, another classifier) cracker_box at 90 deg, f_g -0.10 -> 0.58 in 15 s.  The climb
    # depends on the landscape the classifier makes, hence the protocol's whole 30 s budget.
    late = f_g[len(f_g) // 2:].mean()
    assert f_g.max() > f_g[0] + base.nn_esc.delta1 and late > f_g[0], (name, angle, f_g[0], f_g.max(), late)


def test_learned_snapshots_sum_over_every_training_scan(example, tmp_path):
    # Two training scans per object (lights nominal and low), a test scan, a failed line and a
    # superseded rescan: the counts are the sums over the object's current training scans.
    def line(name, split, lighting, views, em_views, **extra):
        return dict(run_id=f"{name}_{split}_{lighting}_{len(extra)}", object=name, split=split, lighting=lighting,
                    views=views, em_views=em_views, error=None, **extra)

    lines = [line("a", "train", "nominal", 8, 2, old=1),  # superseded by the rescan below
             line("a", "train", "nominal", 8, 7), line("a", "train", "low", 8, 6), line("a", "test", "overhead", 8, 5),
             line("b", "train", "nominal", 8, 8), line("b", "train", "low", 8, 0),
             line("b", "train", "grazing", 8, 8),  # not a training light of this run
             dict(line("c", "train", "nominal", 8, 8), error="boom")]
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    counts = example.train_counts(tmp_path, ("nominal", "low"))
    assert counts == {"a": {"snapshots": 13, "views": 16}, "b": {"snapshots": 8, "views": 16}}
    assert example.train_counts(tmp_path, ("nominal",))["a"] == {"snapshots": 7, "views": 8}


@pytest.mark.parametrize("argv, message", [
    (["--only", "no_such_object"], "no_such_object"),
    (["--first", "1"], "at least 2 objects"),
    (["--first", "100"], "--first 100: the set"),
    (["--stall-sec", "-1"], "--stall-sec must be finite and >= 0"),
    (["--train-views", "3"], "--train-views must be in [4, --scan-sec x --rate = 12 s x 5 Hz = 60], got 3"),
    (["--objects", "/nonexistent/set.yaml"], "/nonexistent/set.yaml"),
    (["--transfer-views", "-1"], "--transfer-views"),
    (["--compare-model", "/nonexistent/model"], "--compare-model /nonexistent/model"),
])
def test_bad_options_are_named_before_anything_runs(example, tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit):
        example.main(argv + ["--out", str(tmp_path / "out")])
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
