"""Drive the pipeline's own CameraDiffIK along a path on the viewsphere of a cell.

A check of ``tools/reach_map.py``: the map says which views the arm reaches by a chain of
warm-started IK solves; this runs :class:`av_drake.motion.camera_diff_ik.CameraDiffIK`
(the system the recognition loop uses, with its default parameters and the home
solution as nominal posture) and a kinematic joint integrator, as the station does, along
a path of (azimuth, elevation) waypoints at constant camera speed, and reports the
largest camera position / orientation error, the steps the IK reported stuck or without a
solution, and the smallest clearance of the robot to everything else (SceneGraph).

    python tools/reach_track.py --path "180:45,180:10,540:10,540:80,180:80,180:45" \\
        --base-xyz 0,0,0.87 --base-rpy 180,0,0 --platform-xy 0,0 --home-az 180

(azimuths may run past 360 to go round; cell options as in reach_map.py.)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reach_map import CellModel, add_cell_arguments, cell_from_args, home_azimuth  # noqa: E402

from av_drake.motion.camera_diff_ik import CameraDiffIK, pose_error, solve_camera_ik  # noqa: E402


def parse_path(text: str) -> np.ndarray:
    """The waypoints of ``--path`` 'az:el,az:el,...' (deg) as an (n, 2) array; ValueError if bad."""
    try:
        pts = np.array([[float(v) for v in w.split(":")] for w in text.split(",")], float)
    except ValueError:
        pts = np.zeros((0, 3))
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2 or not np.isfinite(pts).all():
        raise ValueError(f"--path needs at least two waypoints 'az:el,az:el,...' of finite degrees, got {text!r}")
    if np.abs(pts[:, 1]).max() >= 90.0:
        raise ValueError(f"--path elevations must lie in (-90, 90) deg, got {pts[:, 1].tolist()}")
    return pts


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--path", required=True, help="waypoints 'az:el,az:el,...' (deg)")
    p.add_argument("--speed", type=float, default=0.05, help="camera speed along the path (m/s)")
    p.add_argument("--period", type=float, default=0.05, help="diff-IK period (s), the loop's 20 Hz")
    add_cell_arguments(p)
    a = p.parse_args(argv)
    try:
        cell = cell_from_args(a)
        for flag, v in (("--speed", a.speed), ("--period", a.period)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{flag} must be a finite number > 0, got {v!r}")
        pts = parse_path(a.path)
    except ValueError as e:
        p.error(str(e))
    model = CellModel(cell)
    r = cell.radius
    # Sample the path at the camera speed (arc length on the sphere, small-step approximation).
    samples = [pts[0]]
    for w0, w1 in zip(pts[:-1], pts[1:]):
        mid_el = np.deg2rad(0.5 * (w0[1] + w1[1]))
        length = r * np.hypot(np.deg2rad(w1[0] - w0[0]) * np.cos(mid_el), np.deg2rad(w1[1] - w0[1]))
        n = max(int(np.ceil(length / (a.speed * a.period))), 1)
        samples += [w0 + (w1 - w0) * k / n for k in range(1, n + 1)]
    samples = np.array(samples)
    X0 = model.view_pose(*samples[0])
    q = solve_camera_ik(model.plant, model.camera, X0, np.asarray(cell.home_q, float))
    q_start = q.copy()
    dik = CameraDiffIK(model.plant, model.camera, period_sec=a.period, nominal_posture=tuple(q))
    ctx = dik.CreateDefaultContext()
    lo, hi = model.plant.GetPositionLowerLimits(), model.plant.GetPositionUpperLimits()
    vmax = model.plant.GetVelocityUpperLimits()
    worst_p = worst_a = 0.0
    stuck = failed = 0
    clearance = np.inf
    closest = None
    for k in range(1, len(samples)):
        X_des = model.view_pose(*samples[k])
        X_prev = model.view_pose(*samples[k - 1])
        V_ff = pose_error(X_prev, X_des) / a.period
        dik.GetInputPort("X_WC_desired").FixValue(ctx, X_des)
        dik.GetInputPort("V_WC_desired").FixValue(ctx, V_ff)
        dik.GetInputPort("robot_position").FixValue(ctx, q)
        update = dik.EvalUniquePeriodicDiscreteUpdate(ctx)
        ctx.SetDiscreteState(update)
        v = dik.GetOutputPort("joint_velocities").Eval(ctx)
        status = int(dik.GetOutputPort("status").Eval(ctx)[0])
        stuck += status == 1
        failed += status == 2
        q = np.clip(q + np.clip(v, -vmax, vmax) * a.period, lo, hi)
        model.plant.SetPositions(model.plant_context, q)
        err = pose_error(model.camera.CalcPoseInWorld(model.plant_context), X_des)
        worst_a = max(worst_a, float(np.linalg.norm(err[:3])))
        worst_p = max(worst_p, float(np.linalg.norm(err[3:])))
        query = model.plant.get_geometry_query_input_port().Eval(model.plant_context)
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(max_distance=0.05):
            names = (model.geometry_name(pair.id_A), model.geometry_name(pair.id_B))
            if (model.robot_geometry(pair.id_A) or model.robot_geometry(pair.id_B)) and \
                    tuple(sorted(names)) not in model._ignored:
                if pair.distance < clearance:
                    clearance, closest = float(pair.distance), (names, np.round(samples[k], 1).tolist())
    print(f"cell: base {cell.base_xyz} rpy {cell.base_rpy}, platform {cell.platform_xy}, radius {r}, "
          f"home az {home_azimuth(cell, model.center):.0f}")
    print(f"path {a.path}: {len(samples) - 1} steps of {a.period} s at {a.speed} m/s")
    print(f"largest camera error: {1000 * worst_p:.1f} mm, {np.rad2deg(worst_a):.2f} deg; "
          f"steps stuck {stuck}, without solution {failed}; "
          f"smallest robot clearance (< 5 cm counted) "
          f"{f'{1000 * clearance:.1f} mm between {closest[0]} at az/el {closest[1]}' if closest else '> 50 mm'}")
    print(f"start q {np.round(q_start, 3).tolist()}, final q {np.round(q, 3).tolist()}")


if __name__ == "__main__":
    sys.exit(main())
