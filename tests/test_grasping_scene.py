"""The base scene of grasping runs and protocols (``--scenario FILE``, grasping/scene.py)."""

import argparse

import pytest

from av_drake import cli
from av_drake.batch.runner import make_run_id
from av_drake.grasping import protocol
from av_drake.grasping.cli import _scenario_from_args, add_run_arguments
from av_drake.grasping.scene import base_grasp_scenario, grasp_job_scenario, grasp_scene_overrides
from av_drake.paths import default_grasp_object_set
from av_drake.station import Scenario, load_object_set
from av_drake.station.scenario import CameraParams


def _scenario_file(tmp_path, text):
    path = tmp_path / "scene.yaml"
    path.write_text(text)
    return path


def test_the_scene_keeps_the_world_and_the_run_sets_object_orientation_and_seed(tmp_path):
    assert grasp_scene_overrides(Scenario()) == {}
    base = Scenario(object="box", platform_angle_deg=60.0, seed=4, lighting="dim",
                    camera=CameraParams(width=160, height=120))
    scene = grasp_scene_overrides(base)
    assert scene == {"lighting": "dim", "camera": {"width": 160, "height": 120}}
    s = grasp_job_scenario(scene, object_set=default_grasp_object_set(), object="wine_glass", orientation_deg=120,
                           seed=7)
    assert (s.object, s.platform_angle_deg, s.seed, s.lighting, s.camera.width) == ("wine_glass", 120.0, 7, "dim", 160)
    # No scenario file: the household grasp set, not the recognition set (a file: the next test).
    assert base_grasp_scenario(None).object_set_path() == default_grasp_object_set()


def test_grasp_flags_override_the_scenario_file(tmp_path):
    first, second = load_object_set(default_grasp_object_set()).names[:2]
    path = _scenario_file(tmp_path, f"object: {second}\nplatform_angle_deg: 240\nseed: 9\nlighting: side\n"
                                    "camera: {fov_y_deg: 50}\n")
    parser = argparse.ArgumentParser()
    add_run_arguments(parser)
    from_file = _scenario_from_args(parser.parse_args(["--scenario", str(path)]))
    assert (from_file.object, from_file.platform_angle_deg, from_file.seed, from_file.lighting) == (second, 240, 9, "side")
    assert from_file.camera.fov_y_deg == 50.0 and from_file.object_set_path() == default_grasp_object_set()
    flags = _scenario_from_args(parser.parse_args(["--scenario", str(path), "--object", first, "--orientation", "0",
                                                   "--seed", "1"]))
    assert (flags.object, flags.platform_angle_deg, flags.seed, flags.lighting) == (first, 0.0, 1, "side")
    plain = _scenario_from_args(parser.parse_args([]))  # no scenario: the defaults of before
    assert (plain.object, plain.platform_angle_deg, plain.seed, plain.lighting) == ("", 0.0, 0, "nominal")
    assert plain.object_set_path() == default_grasp_object_set()


@pytest.mark.parametrize("text, needle", [
    ("robot: iiwa\n", "robot must be 'ur5'"),
    ("occluder: {enabled: true}\n", "grasping cell has no occluder: scenario field occluder.enabled"),
    ("camera: {auto_exposure: true}\n", "scenario field camera.auto_exposure"),
    ("camera: {rate_hz: 3.0}\n", "GraspingParams.loop_hz = 7 Hz"),
    ("lighting: sunny\n", "scenario field lighting='sunny' is not one of"),
    ("camera: {widht: 3}\n", "widht"),
])
def test_a_bad_grasp_scenario_names_the_bad_field(text, needle, tmp_path, capsys):
    path = _scenario_file(tmp_path, text)
    for argv in (["grasp", "--scenario", str(path), "--out", str(tmp_path / "run")],
                 ["experiments", "grasping", "--out", str(tmp_path / "out"), "--scenario", str(path)]):
        with pytest.raises(SystemExit) as e:
            cli.main(argv)
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "run").exists()


def test_protocol_jobs_carry_the_scene_and_a_worker_builds_it(monkeypatch):
    """Jobs of the default cell carry no scene (their ids are those of before); a scene is in
    every job, so in its run id, and the worker's run gets that world."""
    plain = protocol.grasp_protocol_jobs(default_grasp_object_set(), objects=["box"], orientations=[0.0],
                                         initial_poses=[0], methods=["passive"], initial_views="fixed")
    assert "scene" not in plain[0]
    scene = {"lighting": "dim", "camera": {"fov_y_deg": 50.0}}
    (job,) = protocol.grasp_protocol_jobs(default_grasp_object_set(), objects=["box"], orientations=[0.0],
                                          initial_poses=[0], methods=["passive"], initial_views="fixed", scene=scene)
    assert job["scene"] == scene and make_run_id(job) != make_run_id(plain[0])
    seen = {}

    def fake_run(scenario, params):
        seen["scenario"] = scenario
        return {"success": False}

    monkeypatch.setattr(protocol, "run_grasping", fake_run)
    protocol.grasping_job(job)
    s = seen["scenario"]
    assert (s.lighting, s.camera.fov_y_deg, s.object, s.seed) == ("dim", 50.0, "box", job["seed"])


def test_a_grasp_scenario_sets_only_what_the_grasping_cell_reads(tmp_path, capsys):
    """Fields the grasping cell does not read are refused, naming them; the occluder's pose
    (recognition's) is left out of the scene; `object_set: ""` is the household grasp set; a
    default object set is not re-based onto the file's folder."""
    for text, field in (("time_step: 0.005\n", "time_step"), ("backdrop: true\n", "backdrop"),
                        ("stereo_baseline_m: 0.1\n", "stereo_baseline_m")):
        with pytest.raises(ValueError, match=f"scenario field {field} does not apply to the grasping cell"):
            base_grasp_scenario(_scenario_file(tmp_path, text))
    shared = base_grasp_scenario(_scenario_file(tmp_path, "occluder: {xyz: [0.05, -0.09, 0.08]}\nlighting: dim\n"))
    assert grasp_scene_overrides(shared) == {"lighting": "dim"}
    empty = base_grasp_scenario(_scenario_file(tmp_path, 'object_set: ""\n'))
    assert empty.object_set_path() == default_grasp_object_set()
    assert base_grasp_scenario(_scenario_file(tmp_path, "lighting: dim\n")).object_set == str(default_grasp_object_set())


def test_a_grasp_folder_holds_the_runs_of_one_scene(tmp_path):
    import json

    from av_drake.grasping.protocol import check_folder_scene

    out = tmp_path / "batch"
    out.mkdir()
    check_folder_scene(out, {"lighting": "dim"})  # no results yet: any scene
    (out / "results.jsonl").write_text(json.dumps({"run_id": "a", "object": "box", "error": None}) + "\n")
    check_folder_scene(out, None)  # default-cell lines, default-cell batch
    with pytest.raises(ValueError, match="holds runs of another scene"):
        check_folder_scene(out, {"lighting": "dim"})
