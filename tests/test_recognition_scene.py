"""The base scene of recognition runs and protocols (``--scenario FILE``, recognition/scene.py)."""

import argparse
import dataclasses as dc

import pytest

from av_drake import cli
from av_drake.batch.runner import make_run_id
from av_drake.paths import builtin_object_set
from av_drake.recognition.cli import add_run_arguments, run_scenario
from av_drake.recognition.protocol import check_folder_options, protocol_jobs
from av_drake.recognition.scene import job_scenario, scene_overrides
from av_drake.station import Scenario, load_object_set
from av_drake.station.scenario import CameraParams, OccluderParams

MOVED = OccluderParams(enabled=True, shape="panel", xyz=[0.05, -0.09, 0.08], yaw_deg=30.0)


def _scenario_file(tmp_path, text):
    path = tmp_path / "scene.yaml"
    path.write_text(text)
    return path


def test_scene_overrides_keep_the_world_and_drop_what_a_run_sets():
    assert scene_overrides(Scenario()) == {}
    base = Scenario(object="tea_box", platform_angle_deg=60.0, lighting="dim", seed=4, occluder=MOVED,
                    camera=CameraParams(width=160, height=120))
    scene = scene_overrides(base)
    assert scene == {"occluder": {"xyz": [0.05, -0.09, 0.08], "yaw_deg": 30.0},
                     "camera": {"width": 160, "height": 120}}
    # The default occluder pose, only enabled: nothing of the world changes.
    assert scene_overrides(Scenario(occluder=OccluderParams(enabled=True))) == {}


def test_job_scenario_is_the_scene_under_the_runs_settings():
    scene = scene_overrides(Scenario(occluder=MOVED, camera=CameraParams(fov_y_deg=50.0)))
    s = job_scenario(scene, object_set=builtin_object_set(), object="tea_box", platform_angle_deg=120,
                     occlusion=False, lighting="side", seed=7)
    assert (s.object, s.platform_angle_deg, s.lighting, s.seed) == ("tea_box", 120.0, "side", 7)
    assert s.occluder == dc.replace(MOVED, enabled=False) and s.camera.fov_y_deg == 50.0
    assert job_scenario(None, object_set=builtin_object_set(), object="", platform_angle_deg=0, occlusion=True,
                        lighting="nominal", seed=0).occluder == OccluderParams(enabled=True)
    with pytest.raises(ValueError, match="robot must be 'ur5'"):
        scene_overrides(Scenario(robot="iiwa"))


def test_run_flags_override_the_scenario_file(tmp_path):
    first, second = load_object_set(builtin_object_set()).names[:2]
    path = _scenario_file(tmp_path, f"object: {second}\nplatform_angle_deg: 240\nlighting: dim\nseed: 9\n"
                                    "occluder: {enabled: true, xyz: [0.05, -0.09, 0.08], yaw_deg: 30}\n")
    parser = argparse.ArgumentParser()
    add_run_arguments(parser)
    from_file = run_scenario(parser.parse_args(["--scenario", str(path)]))
    assert (from_file.object, from_file.platform_angle_deg, from_file.lighting, from_file.seed) == (second, 240, "dim", 9)
    assert from_file.occluder.enabled and from_file.occluder.xyz == [0.05, -0.09, 0.08]
    flags = run_scenario(parser.parse_args(["--scenario", str(path), "--object", first, "--platform-angle", "0",
                                            "--lighting", "nominal", "--seed", "1"]))
    assert (flags.object, flags.platform_angle_deg, flags.lighting, flags.seed) == (first, 0.0, "nominal", 1)
    assert flags.occluder.yaw_deg == 30.0
    assert flags.occluder.enabled  # the file's occluder stays unless a flag says otherwise
    # --no-occlusion takes the file's occluder out (its pose kept, not placed); --occlusion puts one in.
    off = run_scenario(parser.parse_args(["--scenario", str(path), "--no-occlusion"]))
    assert not off.occluder.enabled and off.occluder.xyz == [0.05, -0.09, 0.08]
    assert run_scenario(parser.parse_args(["--occlusion"])).occluder.enabled
    # No scenario: the defaults of before (first object, angle 0, nominal, seed 0, no occluder).
    plain = run_scenario(parser.parse_args([]))
    assert (plain.object, plain.platform_angle_deg, plain.lighting, plain.seed, plain.occluder.enabled) == (
        "", 0.0, "nominal", 0, False)


@pytest.mark.parametrize("text, needle", [
    ("robot: iiwa\n", "robot must be 'ur5'"),
    ("occluder: {height: 3}\n", "height"),
    ("occluder: {shape: blob}\n", "blob"),
    ("camera: {width: 3}\n", "camera.width"),
    ("platform_angle_deg: ninety\n", "scenario field platform_angle_deg must be a number, got 'ninety'"),
    ("occluder: {xyz: [a, 0, 0]}\n", "scenario field occluder.xyz must be a list of numbers"),
    ("camera: {rate_hz: 3.0}\n", "scenario field camera.rate_hz=3: the loop samples the camera at "
                                  "RecognitionParams.loop_hz = 7 Hz"),
    ("lighting: sunny\n", "scene.yaml: scenario field lighting='sunny' is not one of"),
    ("camera: {depth_range: [0.02, 0.3]}\n", "camera.depth_range=[0.02, 0.3] does not hold the object, 0.35 m "
                                             "from the camera (RecognitionParams.radius)"),
    ("camera: {depth_range: [0.4, 3.0]}\n", "camera.depth_range=[0.4, 3.0] does not hold the object"),
    ("occluder: {min_gap_m: wide}\n", "scenario field occluder.min_gap_m must be a number, got 'wide'"),
    ("occluder: {min_gap_m: -0.01}\n", "scenario field occluder.min_gap_m must be >= 0 or null"),
])
def test_bad_scenario_names_the_bad_field(text, needle, tmp_path, capsys):
    path = _scenario_file(tmp_path, text)
    for argv in (["recognize", "--scenario", str(path)],
                 ["experiments", "recognition", "--out", str(tmp_path / "out"), "--scenario", str(path)]):
        with pytest.raises(SystemExit) as e:
            cli.main(argv)
        assert e.value.code == 2
        assert needle in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_missing_scenario_file_is_named(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.main(["recognize", "--scenario", str(tmp_path / "nowhere.yaml")])
    assert "nowhere.yaml" in capsys.readouterr().err


def _model_folder(path):
    path.mkdir()
    (path / "model.json").write_text('{"arrays_sha256": "' + "0" * 64 + '"}')
    return path


def test_protocol_jobs_carry_the_scene_and_the_default_carries_none(tmp_path):
    model = _model_folder(tmp_path / "model")
    names = load_object_set(builtin_object_set()).names[:1]
    plain = protocol_jobs(builtin_object_set(), model, objects=names, methods=("passive",), angles=(0,))
    scene = scene_overrides(Scenario(occluder=MOVED))
    moved = protocol_jobs(builtin_object_set(), model, objects=names, methods=("passive",), angles=(0,),
                          scene=scene)
    assert all("scene" not in j for j in plain) and all(j["scene"] == scene for j in moved)
    assert [j["seed"] for j in plain] == [j["seed"] for j in moved]  # the same conditions, the same seeds
    assert not {make_run_id(j) for j in plain} & {make_run_id(j) for j in moved}
    # A folder holds the runs of one scene.
    check_folder_options([{**j, "run_id": make_run_id(j)} for j in moved], None, None, tmp_path, scene)
    with pytest.raises(ValueError, match=r"other options \(scene: \{.*\} there, the default in this batch\)"):
        check_folder_options([{**j, "run_id": make_run_id(j)} for j in moved], None, None, tmp_path, None)


def test_lighting_conditions_name_the_methods_they_leave_out():
    from av_drake.recognition.protocol import check_lighting_methods

    assert check_lighting_methods(["nn_esc", "viewpoint_sweep"], ["no occlusion"]) == ""
    note = check_lighting_methods(["nn_esc", "viewpoint_sweep"], ["occlusion", "side light"])
    assert "viewpoint_sweep" in note and "side light" in note
    with pytest.raises(ValueError, match="no run to do"):
        check_lighting_methods(["random_walk"], ["dim light", "side light"])


def test_a_folder_holds_one_time_budget_and_a_pooled_report_says_so(tmp_path):
    import json
    from pathlib import Path

    from av_drake.recognition.protocol import write_report

    committed = Path(__file__).resolve().parents[1] / "results" / "recognition" / "results.jsonl"
    lines = [json.loads(s) for s in committed.read_text().splitlines()[:2]]
    # The options those lines were made with (a line without a key has its JOB_BASE_OPTIONS value).
    options = {"fg_scale": "auto", "nn_esc_stall_sec": lines[0].get("nn_esc_stall_sec", 0.0)}
    with pytest.raises(ValueError, match="time budget of 30.0 s"):
        check_folder_options(lines, options, lines[0].get("training"), tmp_path, None, 10.0)
    check_folder_options(lines, options, lines[0].get("training"), tmp_path, None, 30.0)
    (tmp_path / "results.jsonl").write_text("\n".join(json.dumps(r) for r in lines) + "\n")
    write_report(tmp_path)
    assert "time budget 30 s per run; scene: the default cell)" in (tmp_path / "table.md").read_text()
    lines[1]["duration_sec"] = 10.0
    (tmp_path / "results.jsonl").write_text("\n".join(json.dumps(r) for r in lines) + "\n")
    write_report(tmp_path)
    assert "WARNING: runs of several time budgets (10, 30 s)" in (tmp_path / "table.md").read_text()


def test_the_table_names_the_scene_it_was_run_in():
    from av_drake.recognition.protocol import scene_text

    assert scene_text(None) == scene_text({}) == "scene: the default cell"
    scene = scene_overrides(Scenario(occluder=MOVED, camera=dc.replace(Scenario().camera, fov_y_deg=50.0)))
    text = scene_text(scene)
    assert text.startswith("scene: camera.fov_y_deg=50.0, occluder.")
    assert "occluder.xyz=[0.05, -0.09, 0.08]" in text and "occluder.yaw_deg=30.0" in text
