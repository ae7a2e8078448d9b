"""Initial views of the grasping protocol: a grid of reachable views and the rule for hard ones.

The rule (the same for every object and object set, no object names): score the grasp quality
of every view of a grid on the viewsphere the search may use (:func:`view_grid`: azimuths
within the search range, 10 deg in from its ends, and elevations 5 deg in from the limits),
from the object's rest pose, with the scorer of the run; the hard initial views are the
``count`` views the arm reaches, pairwise at least ``min_separation_deg`` apart in azimuth,
of the *lowest* sum of qualities (a view where the quality rejects every grasp scores at
or below the invalid quality, lower the farther its nearest candidate is from executable,
``EfdGraspParams.infeasibility_weight``; ties: the first in grid order), listed by
increasing quality.
With a quality that predicts a hold, the grasp from such a view fails or tends to; the
viewpoint search has to find a better one.
"""

import numpy as np

from av_drake.grasping.params import GraspingParams
from av_drake.motion.camera_diff_ik import solve_camera_ik
from av_drake.perception.efd_grasp_system import score_depth_image
from av_drake.spatial import viewsphere_pose


def view_grid(params: GraspingParams, n_azimuth: int = 5, n_elevation: int = 4, margin_deg=(10.0, 5.0)) -> list:
    """(azimuth, elevation) pairs (deg) of the grid: ``n_azimuth`` x ``n_elevation`` views.

    Azimuths span ``initial_azimuth_deg +- (azimuth_half_range_deg - margin_deg[0])``,
    elevations the limits narrowed by ``margin_deg[1]`` at both ends.
    """
    if n_azimuth < 1 or n_elevation < 1:
        raise ValueError(f"n_azimuth and n_elevation must be >= 1, got {n_azimuth}, {n_elevation}")
    half = params.azimuth_half_range_deg - margin_deg[0]
    lo, hi = params.elevation_limits_deg
    azimuths = params.initial_azimuth_deg + np.linspace(-half, half, n_azimuth)
    elevations = np.linspace(lo + margin_deg[1], hi - margin_deg[1], n_elevation)
    return [(float(a), float(e)) for e in elevations for a in azimuths]


def score_views(station, params: GraspingParams, views, scorer_params) -> list:
    """Grasp quality of each view (a dict per view: azimuth, elevation, reachable, quality, valid).

    The arm is put at each view by inverse kinematics from its home posture (as a run starts);
    a view the IK cannot reach has ``reachable`` False and quality None.
    """
    context = station.CreateDefaultContext()
    out = []
    for az, el in views:
        X_WC = viewsphere_pose(station.object_center, params.radius, np.deg2rad(az), np.deg2rad(el))
        try:
            q = solve_camera_ik(station.control_plant, station.control_camera_frame, X_WC, station.home_q)
        except ValueError:
            out.append(dict(azimuth=az, elevation=el, reachable=False, quality=None, valid=False))
            continue
        station.set_joint_positions(context, q)
        depth = station.GetOutputPort("camera.depth_image").Eval(context).data
        X = station.GetOutputPort("camera.body_pose_in_world").Eval(context)
        grasp = score_depth_image(depth, station.camera_info, X, scorer_params)
        out.append(dict(azimuth=az, elevation=el, reachable=True, quality=float(grasp.quality),
                        valid=bool(grasp.valid)))
    return out


def pick_hard_views(scores, count: int = 2, min_separation_deg: float = 60.0) -> list:
    """The rule of the module docstring on scored views (pure): ``count`` (azimuth, elevation).

    Raises ValueError when fewer than ``count`` reachable views satisfy the separation.
    """
    import itertools

    reachable = [s for s in scores if s["reachable"]]
    best = None
    for combo in itertools.combinations(reachable, count):
        if all(abs(a["azimuth"] - b["azimuth"]) >= min_separation_deg - 1e-9
               for a, b in itertools.combinations(combo, 2)):
            total = sum(c["quality"] for c in combo)
            if best is None or total < best[0] - 1e-12:
                best = (total, combo)
    if best is None:
        raise ValueError(f"no {count} reachable views {min_separation_deg:g} deg apart in azimuth")
    chosen = sorted(best[1], key=lambda c: (c["quality"], c["azimuth"], c["elevation"]))
    return [(c["azimuth"], c["elevation"]) for c in chosen]


def hard_initial_views(station, params: GraspingParams, scorer_params, count: int = 2,
                       min_separation_deg: float = 60.0) -> list:
    """The hard initial views (azimuth, elevation) of this station's object (module docstring)."""
    return pick_hard_views(score_views(station, params, view_grid(params), scorer_params), count,
                           min_separation_deg)
