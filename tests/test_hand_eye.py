"""Hand-eye calibration (Sec. 2.1): marker by colour, OpenCV PnP, the estimate against the truth."""

import json

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from av_drake.object_learning.hand_eye import (
    calibrate_hand_eye,
    detect_marker,
    estimate_camera_pose,
    keep_distinct,
    load_hand_eye,
    pose_errors,
)
from av_drake.station.scenario import Scenario
from av_drake.station.station import MakeStation


def test_detect_marker_finds_the_magenta_blob_centroid():
    img = np.full((60, 80, 3), 40, np.uint8)
    img[20:31, 50:61] = (255, 0, 255)  # an 11 x 11 magenta square
    img[5:8, 5:8] = (250, 10, 240)  # a smaller magenta speck
    img[40:50, 10:20] = (0, 200, 0)  # green: not the marker
    (uv, area) = detect_marker(img)
    np.testing.assert_allclose(uv, [55.0, 25.0])
    assert area == 121
    assert detect_marker(np.zeros((10, 10, 3), np.uint8)) is None
    with pytest.raises(ValueError, match="uint8"):
        detect_marker(np.zeros((10, 10), float))


def test_keep_distinct_drops_repeated_samples():
    pts = np.array([[0, 0, 0], [0.001, 0, 0], [0.1, 0, 0]], float)
    px = np.array([[10, 10], [10.5, 10], [60, 10]], float)
    assert keep_distinct(pts, px, min_world_m=0.02, min_image_px=5).tolist() == [0, 2]


def _synthetic_points(seed: int, n: int):
    """A known camera X_WC, its intrinsics K, n world points p_W before it and their pixels."""
    rng = np.random.default_rng(seed)
    X_WC = RigidTransform(RollPitchYaw(2.0, 0.1, 1.5), [1.2, 0.1, 0.5])
    p_C = np.c_[rng.uniform(-0.2, 0.2, (n, 2)), rng.uniform(0.4, 0.8, n)]
    p_W = np.array([X_WC @ p for p in p_C])
    K = np.array([[290.0, 0, 160], [0, 290.0, 120], [0, 0, 1]])
    px = (K @ p_C.T).T
    return X_WC, K, p_W, px[:, :2] / px[:, 2:], rng


def test_pnp_recovers_a_synthetic_camera_exactly():
    X_WC, K, p_W, px, _ = _synthetic_points(0, 30)
    px[3] += 40.0  # one outlier
    X_est, inliers, rms = estimate_camera_pose(p_W, px, K)
    rot, trans = pose_errors(X_est, X_WC)
    assert rot < 1e-4 and trans < 1e-3 and rms < 1e-4
    assert 3 not in inliers
    with pytest.raises(ValueError, match="at least 6"):
        estimate_camera_pose(p_W[:4], px[:4], K)


@pytest.mark.parametrize("seed", [0, 3])
def test_hand_eye_estimate_within_2_deg_and_10_mm(seed, tmp_path):
    station = MakeStation(Scenario(robot="iiwa", seed=seed))
    result = calibrate_hand_eye(station, seed=seed, num_samples=60)
    assert result.rotation_error_deg < 2.0
    assert result.translation_error_mm < 10.0
    assert result.num_points >= 12
    path = result.write(tmp_path / "hand_eye.json")
    data = json.loads(path.read_text())
    assert {"rotation_error_deg", "translation_error_mm", "reprojection_error_px", "num_points"} <= set(data)
    X = load_hand_eye(path)
    truth = station.camera_pose(station.home_q)
    assert X.IsNearlyEqualTo(result.pose(), 1e-12)
    assert not X.IsNearlyEqualTo(truth, 1e-9)  # an estimate, not the truth copied


def test_calibration_is_deterministic():
    station = MakeStation(Scenario(robot="iiwa"))
    a = calibrate_hand_eye(station, seed=5, num_samples=30)
    b = calibrate_hand_eye(station, seed=5, num_samples=30)
    assert a == b


def test_malformed_hand_eye_file(tmp_path):
    (tmp_path / "h.json").write_text('{"X_WC": [[1, 0], [0, 1]]}')
    with pytest.raises(ValueError, match="4x4"):
        load_hand_eye(tmp_path / "h.json")
    with pytest.raises(ValueError, match="does not exist"):
        load_hand_eye(tmp_path / "none.json")


def test_ur5_station_is_refused():
    with pytest.raises(ValueError, match="iiwa"):
        calibrate_hand_eye(MakeStation(Scenario(robot="ur5")), num_samples=10)


# --- the iiwa station's additions: seeded grasp pose, stereo pair, scenario checks ---

def test_grasp_pose_is_seeded_and_right_camera_is_offset():
    a, b, c = (MakeStation(Scenario(robot="iiwa", seed=s)) for s in (1, 1, 2))
    assert a.X_mount_object_center.IsNearlyEqualTo(b.X_mount_object_center, 0.0)
    assert not a.X_mount_object_center.IsNearlyEqualTo(c.X_mount_object_center, 1e-6)
    assert np.all(np.abs(a.X_mount_object_center.translation()) <= a.scenario.held_grasp.max_offset_m)
    ctx = a.CreateDefaultContext()
    left = a.GetOutputPort("camera.label_image").Eval(ctx).data
    right = a.GetOutputPort("camera_right.label_image").Eval(ctx).data
    assert np.mean(right == a.object_label) > 0.01
    assert not np.array_equal(left, right)


@pytest.mark.parametrize("text, needle", [("held_grasp: {max_offset_m: -0.1}\n", "held_grasp.max_offset_m"),
                                          ("stereo_baseline_m: 0\n", "stereo_baseline_m")])
def test_malformed_observation_fields(text, needle):
    from av_drake.station.scenario import load_scenario

    with pytest.raises(ValueError, match=needle):
        load_scenario(data=text)


def test_a_mostly_inconsistent_point_set_is_an_error_not_a_pose():
    _, K, p_W, px, rng = _synthetic_points(1, 40)
    px[:25] = rng.uniform([0, 0], [320, 240], (25, 2))  # 25 of 40 detections are something else
    with pytest.raises(ValueError, match="only .* of 40 marker points agree"):
        estimate_camera_pose(p_W, px, K)
    X_est, inliers, _ = estimate_camera_pose(p_W, px, K, min_inlier_fraction=0.0)
    assert 6 <= len(inliers) < 20  # the gate, not RANSAC, is what refuses the pose
    with pytest.raises(ValueError, match="min_inlier_fraction"):
        estimate_camera_pose(p_W, px, K, min_inlier_fraction=1.5)


def _magenta_cube_set(folder):
    """An object set of one cube in the hand marker's colour (OBJ + MTL, no texture)."""
    folder.mkdir(parents=True, exist_ok=True)
    s = 0.04
    lines = ["mtllib cube.mtl", "usemtl magenta"]
    vid = 0
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u, w = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]
            if sign < 0:
                u, w = w, u  # counter-clockwise seen from outside
            corners = [s * (n + a * u + b * w) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
            lines += [f"v {c[0]} {c[1]} {c[2]}" for c in corners] + [f"vn {n[0]} {n[1]} {n[2]}"]
            k = axis * 2 + (sign > 0) + 1
            lines.append("f " + " ".join(f"{vid + i + 1}//{k}" for i in range(4)))
            vid += 4
    (folder / "cube.mtl").write_text("newmtl magenta\nKa 0 0 0\nKd 1.0 0.0 1.0\nKs 0 0 0\n")
    (folder / "cube.obj").write_text("\n".join(lines) + "\n")
    (folder / "objects.yaml").write_text("objects:\n- name: magenta_cube\n  mesh: cube.obj\n  mass: 0.2\n")
    return folder / "objects.yaml"


def test_calibration_with_a_marker_coloured_object_in_hand_refuses_and_the_empty_hand_calibrates(tmp_path):
    from av_drake.object_learning.hand_eye import calibrate_hand_eye_empty, empty_hand_object_set

    scenario = Scenario(robot="iiwa", object_set=str(_magenta_cube_set(tmp_path / "set")), object="magenta_cube")
    with pytest.raises(ValueError, match="marker points agree|marker was seen"):
        calibrate_hand_eye(MakeStation(scenario), seed=0, num_samples=60)
    result = calibrate_hand_eye_empty(scenario, tmp_path / "empty", seed=0, num_samples=60)
    assert result.rotation_error_deg < 2.0 and result.translation_error_mm < 10.0
    assert result.num_inliers >= 0.5 * result.num_points
    import yaml
    spec = yaml.safe_load(empty_hand_object_set(scenario, tmp_path / "e2").read_text())["objects"]
    assert len(spec) == 1 and spec[0]["name"] == "magenta_cube" and spec[0]["scale"] == pytest.approx(1e-3)
