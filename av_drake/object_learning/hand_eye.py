"""Hand-eye transformation (Ude et al. 2008, Sec. 2.1): where is the fixed camera?

A random arm motion is watched by the camera.  At each sample the hand's image position
is *measured by vision*: the magenta marker ball on the palm (``hand_marker`` in
``models/iiwa/iiwa7_hand.urdf``) is found by colour thresholding in HSV and its centroid
taken from the image moments of the largest blob (OpenCV).  Its 3-D position comes from
the arm's forward kinematics (the marker's place on the hand is read from the robot
model).  A sample is kept when it differs enough from every kept one, in the image or in
the world (the paper's rule).  The camera pose is then estimated with OpenCV's
``solvePnPRansac`` with the known intrinsics, refined on the inliers with
``solvePnPRefineLM``.  Fewer RANSAC inliers than ``min_inlier_fraction`` of the points is an
error, not an estimate: the points then do not agree on one camera (something else in view
has the marker's colour), and a pose fitted to a few of them is wrong by centimetres.

The robot calibrates before it takes an object (:func:`calibrate_hand_eye_empty`: the
scenario's object shrunk away), as in the paper: an object's texture can hold the marker's
colour (a magenta box gave 9 inliers of 140 and a pose 110 mm off, when the calibration ran
with the object in the hand).

The scenario's true camera pose is used only to score the estimate
(``rotation_error_deg``, ``translation_error_mm``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
from pydrake.geometry import Role
from pydrake.math import RigidTransform, RotationMatrix

MARKER_GEOMETRY_NAME = "hand_marker"
# Magenta in OpenCV HSV (H in [0, 180)): hue ~150, strongly saturated.
MARKER_HSV_LOWER = (140, 120, 40)
MARKER_HSV_UPPER = (165, 255, 255)


def detect_marker(rgb, *, hsv_lower=MARKER_HSV_LOWER, hsv_upper=MARKER_HSV_UPPER,
                  min_area_px: int = 6):
    """Centroid ``(u, v)`` (px) and area of the largest marker-coloured blob, or None.

    Parameters
    ----------
    rgb : (H, W, 3) or (H, W, 4) uint8 image.
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] not in (3, 4) or rgb.dtype != np.uint8:
        raise ValueError(f"detect_marker needs an (H, W, 3|4) uint8 image, got {rgb.shape} {rgb.dtype}")
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[:, :, :3]), cv2.COLOR_RGB2HSV)
    mask = cv2.inRange(hsv, np.array(hsv_lower, np.uint8), np.array(hsv_upper, np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if count < 2:
        return None
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    area = int(stats[largest, cv2.CC_STAT_AREA])
    if area < min_area_px:
        return None
    m = cv2.moments((labels == largest).astype(np.uint8), binaryImage=True)
    return np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]]), area


def marker_in_body(plant, scene_graph, name: str = MARKER_GEOMETRY_NAME):
    """(body, p_BM (3,)): the body carrying the marker geometry and its centre in that body."""
    inspector = scene_graph.model_inspector()
    for gid in inspector.GetAllGeometryIds(Role.kIllustration):
        if inspector.GetName(gid).split("::")[-1] == name:
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            return body, inspector.GetPoseInFrame(gid).translation().copy()
    raise ValueError(f"the robot model has no visual geometry named {name!r} (the hand marker)")


def intrinsics_matrix(camera_info) -> np.ndarray:
    """The 3x3 OpenCV camera matrix of a Drake CameraInfo."""
    return np.array([[camera_info.focal_x(), 0.0, camera_info.center_x()],
                     [0.0, camera_info.focal_y(), camera_info.center_y()],
                     [0.0, 0.0, 1.0]])


def keep_distinct(points_W, pixels, *, min_world_m: float, min_image_px: float) -> np.ndarray:
    """Indices of the samples kept: each differs from every kept one by ``min_world_m`` in
    the world or ``min_image_px`` in the image (``points_W`` (N, 3), ``pixels`` (N, 2))."""
    kept = []
    for i in range(len(points_W)):
        if all(np.linalg.norm(points_W[i] - points_W[j]) >= min_world_m
               or np.linalg.norm(pixels[i] - pixels[j]) >= min_image_px for j in kept):
            kept.append(i)
    return np.asarray(kept, int)


def estimate_camera_pose(points_W, pixels, K, *, ransac_px: float = 2.0, seed: int = 0,
                         min_inlier_fraction: float = 0.5):
    """Camera pose X_WC from 3-D/2-D correspondences with OpenCV (RANSAC PnP + LM refinement).

    Returns ``(X_WC, inlier indices, RMS reprojection error of the inliers in px)``.
    ``ValueError`` when fewer than 6 points or than ``min_inlier_fraction`` of them are inliers.
    """
    if not 0.0 <= min_inlier_fraction <= 1.0:
        raise ValueError(f"min_inlier_fraction must be in [0, 1], got {min_inlier_fraction!r}")
    points_W = np.ascontiguousarray(points_W, np.float64).reshape(-1, 3)
    pixels = np.ascontiguousarray(pixels, np.float64).reshape(-1, 2)
    if len(points_W) < 6:
        raise ValueError(f"hand-eye calibration needs at least 6 marker points, got {len(points_W)}")
    cv2.setRNGSeed(int(seed))
    ok, rvec, tvec, inliers = cv2.solvePnPRansac(points_W, pixels, K, None,
                                                 reprojectionError=ransac_px, iterationsCount=500,
                                                 flags=cv2.SOLVEPNP_EPNP)
    if not ok or inliers is None or len(inliers) < 6:
        raise ValueError("hand-eye calibration failed: no consistent camera pose for the marker points")
    inliers = inliers.reshape(-1)
    if len(inliers) < min_inlier_fraction * len(points_W):
        raise ValueError(
            f"hand-eye calibration failed: only {len(inliers)} of {len(points_W)} marker points agree on one "
            f"camera pose (RANSAC inliers, fewer than min_inlier_fraction={min_inlier_fraction:g}); is something "
            "else in view marker-coloured? (calibrate with the empty hand)")
    rvec, tvec = cv2.solvePnPRefineLM(points_W[inliers], pixels[inliers], K, None, rvec, tvec)
    projected, _ = cv2.projectPoints(points_W[inliers], rvec, tvec, K, None)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - pixels[inliers]) ** 2, axis=1))))
    R_CW = cv2.Rodrigues(rvec)[0]
    X_CW = RigidTransform(RotationMatrix(R_CW), tvec.reshape(3))
    return X_CW.inverse(), inliers, rms


def pose_errors(X_est: RigidTransform, X_true: RigidTransform) -> tuple[float, float]:
    """(rotation error in deg, translation error in mm) between two poses."""
    dR = X_true.rotation().inverse() @ X_est.rotation()
    angle = float(np.degrees(abs(dR.ToAngleAxis().angle())))
    return angle, float(1000.0 * np.linalg.norm(X_est.translation() - X_true.translation()))


@dataclass
class HandEyeResult:
    """The estimated camera pose and how good it is."""

    X_WC: list  # 4x4 homogeneous matrix (rows)
    num_points: int
    num_inliers: int
    reprojection_error_px: float  # RMS fit residual of the inliers
    true_pose_reprojection_error_px: float  # RMS distance of the points' projections, estimate vs truth
    rotation_error_deg: float
    translation_error_mm: float
    seed: int

    def pose(self) -> RigidTransform:
        return RigidTransform(np.asarray(self.X_WC, float))

    def write(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(asdict(self), indent=2))
        return path


def load_hand_eye(path) -> RigidTransform:
    """The camera pose X_WC stored in a ``hand_eye.json``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"hand-eye file {path} does not exist")
    try:
        X = np.asarray(json.loads(path.read_text())["X_WC"], float)
    except (KeyError, ValueError, TypeError) as e:
        raise ValueError(f"malformed hand-eye file {path}: {e}") from None
    if X.shape != (4, 4) or not np.all(np.isfinite(X)):
        raise ValueError(f"malformed hand-eye file {path}: X_WC must be a finite 4x4 matrix")
    return RigidTransform(X)


def random_arm_motion(home_q, q_lower, q_upper, *, num_samples: int, step_rad: float,
                      max_deviation_rad: float, seed: int) -> np.ndarray:
    """A seeded random walk (num_samples, nq) about ``home_q``, within the joint limits."""
    rng = np.random.default_rng([int(seed), 21])
    home_q = np.asarray(home_q, float)
    lo = np.maximum(q_lower, home_q - max_deviation_rad)
    hi = np.minimum(q_upper, home_q + max_deviation_rad)
    q = home_q.copy()
    out = np.empty((num_samples, home_q.size))
    for k in range(num_samples):
        q = np.clip(q + rng.uniform(-step_rad, step_rad, home_q.size), lo, hi)
        out[k] = q
    return out


def empty_hand_object_set(scenario, folder) -> Path:
    """An object set whose only object is the scenario's shrunk to 1/1000 (the empty hand),
    written to ``folder/empty_hand.yaml``."""
    import yaml

    from av_drake.station.objects import load_object_set

    objects = load_object_set(scenario.object_set_path())
    spec = objects.get(scenario.object) if scenario.object else objects.objects[0]
    path = Path(folder) / "empty_hand.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({"objects": [{"name": spec.name, "mesh": str(spec.mesh),
                                                 "scale": float(spec.scale) * 1e-3}]}))
    return path


def empty_hand_scenario(scenario, folder):
    """The scenario with the empty hand (:func:`empty_hand_object_set`; same camera, light, seed)."""
    import dataclasses

    return dataclasses.replace(scenario, object_set=str(empty_hand_object_set(scenario, folder)), object="")


def calibrate_hand_eye_empty(scenario, folder, **kwargs) -> HandEyeResult:
    """:func:`calibrate_hand_eye` on the scenario's station with the empty hand (before the robot
    takes the object; see the module notes).  ``folder`` receives the empty hand's object set."""
    from av_drake.station.station import MakeStation

    return calibrate_hand_eye(MakeStation(empty_hand_scenario(scenario, folder)), **kwargs)


def calibrate_hand_eye(station, *, seed: int = 0, num_samples: int = 150, step_rad: float = 0.12,
                       max_deviation_rad: float = 0.45, min_world_m: float = 0.02,
                       min_image_px: float = 8.0, min_inlier_fraction: float = 0.5) -> HandEyeResult:
    """Run the calibration motion on a built iiwa ``Station`` and estimate its camera pose
    (whatever the station's hand holds stays in view: see :func:`calibrate_hand_eye_empty`)."""
    if station.sensor_right is None or not station.scenario.robot == "iiwa":
        raise ValueError("hand-eye calibration needs the iiwa station with its fixed camera")
    if num_samples < 6:
        raise ValueError(f"num_samples must be >= 6, got {num_samples!r}")
    plant = station.plant
    body, p_BM = marker_in_body(plant, station.scene_graph)
    context = station.CreateDefaultContext()
    plant_context = plant.CreateDefaultContext()
    color = station.GetOutputPort("camera.color_image")
    qs = random_arm_motion(station.home_q, plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits(),
                           num_samples=num_samples, step_rad=step_rad,
                           max_deviation_rad=max_deviation_rad, seed=seed)
    points, pixels = [], []
    for q in qs:
        station.set_joint_positions(context, q)
        found = detect_marker(color.Eval(context).data)
        if found is None:
            continue
        plant.SetPositions(plant_context, q)
        points.append(body.body_frame().CalcPoseInWorld(plant_context) @ p_BM)
        pixels.append(found[0])
    if len(points) < 6:
        raise ValueError(f"the hand marker was seen in only {len(points)} of {num_samples} images")
    points, pixels = np.asarray(points), np.asarray(pixels)
    kept = keep_distinct(points, pixels, min_world_m=min_world_m, min_image_px=min_image_px)
    K = intrinsics_matrix(station.camera_info)
    X_WC, inliers, rms = estimate_camera_pose(points[kept], pixels[kept], K, seed=seed,
                                              min_inlier_fraction=min_inlier_fraction)
    X_true = station.camera_pose(station.home_q)
    rot_err, trans_err = pose_errors(X_WC, X_true)
    return HandEyeResult(
        X_WC=X_WC.GetAsMatrix4().tolist(), num_points=int(len(kept)), num_inliers=int(len(inliers)),
        reprojection_error_px=rms,
        true_pose_reprojection_error_px=_projection_difference(points[kept], K, X_WC, X_true),
        rotation_error_deg=rot_err, translation_error_mm=trans_err, seed=int(seed))


def _projection_difference(points_W, K, X_a, X_b) -> float:
    """RMS pixel distance between the points' projections through two camera poses."""
    def proj(X):
        p_C = (X.inverse().GetAsMatrix4() @ np.c_[points_W, np.ones(len(points_W))].T)[:3]
        uvw = K @ p_C
        return (uvw[:2] / uvw[2]).T
    return float(np.sqrt(np.mean(np.sum((proj(X_a) - proj(X_b)) ** 2, axis=1))))
