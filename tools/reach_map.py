"""Reachable patch of the viewsphere for one UR5 eye-in-hand cell (a study tool).

For a cell (platform position and height, robot base pose, camera mount on the
wrist, viewsphere radius, home view and IK branch) this computes which views of an
azimuth x elevation grid the arm can actually go to *from the home view on the home
IK branch*, the way the recognition pipeline moves it:

* The home view (default: the near side, elevation 45 deg) is solved with
  ``solve_camera_ik`` from the home seed ``home_q``; that fixes the branch.
* A flood fill (breadth first, deterministic order) grows the reached set over grid
  neighbours (azimuth +-step, wrapping; elevation +-step).  Each grid edge is walked
  in ``--substeps`` sub-steps; each sub-step is an IK solve warm-started from, and
  pulled towards, the previous solution (as differential IK tracks a moving target).
  A sub-step fails, and the edge with it, if the IK fails, if any joint moves more
  than ``--max-joint-step`` rad (a branch jump: the pipeline's differential IK cannot
  do that), if the camera Jacobian's smallest singular value drops below
  ``--min-sigma`` (a singularity the differential IK stalls at), or if any robot
  collision geometry comes closer than ``--margin`` m to the table, the platform,
  its riser or pedestal, the object or another non-adjacent robot link (SceneGraph
  signed distances on the models' collision geometry: the UR5 model has primitive
  collision cylinders per link and a box for the webcam).
* Joint limits are the model's (+-2 pi, which the IK respects).

Views are upright cameras on the sphere looking at its centre (the convention of
``av_drake.spatial.viewsphere_pose``); at elevation 90 deg the limit of that
convention is used (x_C = (-sin az, cos az, 0)), so the pole row is the camera
above the object turned to each azimuth.

Prints the reached region (per elevation row the reached azimuth intervals) and its
area fraction of the upper hemisphere; writes ``reach.png`` (az x el map and the 3-D
sphere) and ``reach.json`` (cell, grid, status, joint solutions) to ``--out``.

Example (the former recognition cell, still the grasping cell)::

    python tools/reach_map.py --out /tmp/reach_before

Nothing here changes the station; the defaults reproduce the upright cell of
``av_drake/station/cells.py`` (GRASP_PLATFORM_XY = (0.6, 0), base at the origin, the URDF's
webcam mount, radius 0.35 m, home_q of GRASP_ROBOT_SPECS["ur5"]).  The recognition cell
(ROBOT_SPECS["ur5"], PLATFORM_XY, PLATFORM_RISER_HEIGHT) is ``--base-xyz 0,0,0.95
--base-rpy 180,0,0 --platform-xy 0,0 --platform-z 0.08 --home-az 180 --home-q
0.303,2.931,2.132,-2.730,-1.783,2.925``.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses as dc
import json
import re
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Cylinder, MakeRenderEngineVtk, RenderEngineVtkParams
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import RgbdSensor

from av_drake.motion.camera_diff_ik import solve_camera_ik
from av_drake.paths import builtin_object_set, models_dir, package_xml
from av_drake.spatial import viewsphere_direction
from av_drake.station.objects import load_object_set, mesh_bounds, object_sdf
from av_drake.station.scenario import CameraParams
from av_drake.station.station import (GRASP_PLATFORM_XY, GRASP_ROBOT_SPECS, PLATFORM_DISC_HEIGHT, make_render_camera,
                                      model_render_labels)

# Status codes of a grid cell.
REACHED, IK_FAIL, JUMP, SINGULAR, COLLISION, UNTRIED = 0, 1, 2, 3, 4, 5
STATUS_NAMES = {REACHED: "reached", IK_FAIL: "no IK", JUMP: "branch jump",
                SINGULAR: "singular", COLLISION: "collision", UNTRIED: "not adjacent to reach"}
# URDF webcam mount on tool0 (xyz m, rpy deg), as in models/ur5/ur5.urdf.
URDF_MOUNT_XYZ = (0.0, -0.06, 0.025)
URDF_MOUNT_RPY = (0.0, 0.0, 0.0)


@dc.dataclass
class Cell:
    """One robot cell.  Lengths in m, angles in deg, world = table frame (top at z = 0)."""

    platform_xy: tuple = tuple(float(v) for v in GRASP_PLATFORM_XY)
    platform_z: float = 0.0  # riser under the platform (its bottom's height above the table)
    base_xyz: tuple = (0.0, 0.0, 0.0)  # robot base_link origin; z > 0 (upright) adds a pedestal
    base_rpy: tuple = (0.0, 0.0, 0.0)
    mount_xyz: tuple = URDF_MOUNT_XYZ  # webcam frame in tool0
    mount_rpy: tuple = URDF_MOUNT_RPY
    radius: float = 0.35
    home_az: float | None = None  # None: towards the robot base (the near side)
    home_el: float = 45.0
    home_q: tuple = GRASP_ROBOT_SPECS["ur5"].home_q
    object: str = ""  # name in the object set; "" = its first object (as Scenario)
    objects: str = ""  # object-set YAML; "" = the built-in set
    occluder: tuple = ()  # (x, y, yaw deg[, z]) of the scenario's panel occluder; () = none


def _urdf_text(cell: Cell) -> str:
    """The UR5 URDF with the webcam joint's origin replaced by the cell's mount."""
    text = (models_dir() / GRASP_ROBOT_SPECS["ur5"].urdf).read_text()
    xyz = " ".join(f"{v:.9g}" for v in cell.mount_xyz)
    rpy = " ".join(f"{np.deg2rad(v):.12g}" for v in cell.mount_rpy)
    pattern = r'(<joint name="tool0-webcam_fixed_joint".*?<origin )xyz="[^"]*" rpy="[^"]*"'
    new, n = re.subn(pattern, rf'\g<1>xyz="{xyz}" rpy="{rpy}"', text, flags=re.S)
    if n != 1:
        raise RuntimeError("could not find the webcam joint origin in the UR5 URDF")
    return new


class CellModel:
    """Plant + SceneGraph of a cell with the queries the flood fill needs."""

    def __init__(self, cell: Cell, render: bool = False):
        self.cell = cell
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        if render:
            scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
        parser = Parser(plant)
        parser.package_map().AddPackageXml(str(package_xml()))
        (robot,) = parser.AddModelsFromString(_urdf_text(cell), "urdf")
        world = plant.world_frame()
        X_WB = RigidTransform(RollPitchYaw(np.deg2rad(cell.base_rpy)), np.asarray(cell.base_xyz, float))
        plant.WeldFrames(world, plant.GetFrameByName("base_link", robot), X_WB)
        (table,) = parser.AddModels(str(models_dir() / "scene" / "table.sdf"))
        plant.WeldFrames(world, plant.GetFrameByName("__model__", table), RigidTransform())
        friction = CoulombFriction(0.5, 0.5)
        upright = abs(cell.base_rpy[0]) < 1e-9 and abs(cell.base_rpy[1]) < 1e-9
        if cell.base_xyz[2] > 0.0 and upright:
            # Pedestal: a steel column under the base, from the table top to the base flange.
            h = float(cell.base_xyz[2])
            plant.RegisterCollisionGeometry(
                plant.world_body(), RigidTransform([cell.base_xyz[0], cell.base_xyz[1], h / 2]),
                Cylinder(0.08, h), "pedestal", friction)
        if cell.platform_z > 0.0:
            h = float(cell.platform_z)
            plant.RegisterCollisionGeometry(
                plant.world_body(), RigidTransform([cell.platform_xy[0], cell.platform_xy[1], h / 2]),
                Cylinder(0.10, h), "riser", friction)
        (platform,) = parser.AddModels(str(models_dir() / "scene" / "platform.sdf"))
        X_WP = RigidTransform([cell.platform_xy[0], cell.platform_xy[1], cell.platform_z])
        plant.WeldFrames(world, plant.GetFrameByName("__model__", platform), X_WP)
        objects = load_object_set(cell.objects or builtin_object_set())
        spec = objects.get(cell.object) if cell.object else objects.objects[0]
        lo, hi = mesh_bounds(spec)
        (obj,) = parser.AddModelsFromString(object_sdf(spec), "sdf")
        X_W_top = X_WP @ RigidTransform([0.0, 0.0, PLATFORM_DISC_HEIGHT])
        plant.WeldFrames(world, plant.GetFrameByName("__model__", obj), X_W_top)
        if cell.occluder:
            x, y, yaw, z = (*cell.occluder, 0.0)[:4]
            (occ,) = parser.AddModels(str(models_dir() / "scene" / "occluder_panel.sdf"))
            plant.WeldFrames(world, plant.GetFrameByName("__model__", occ),
                             RigidTransform(RotationMatrix.MakeZRotation(np.deg2rad(yaw)), [x, y, z]))
        plant.Finalize()
        self.sensor = None
        if render:
            color, depth = make_render_camera(CameraParams())
            cam = plant.GetFrameByName("webcam", robot)
            self.sensor = builder.AddSystem(RgbdSensor(
                parent_id=plant.GetBodyFrameIdOrThrow(cam.body().index()), X_PB=cam.GetFixedPoseInBodyFrame(),
                color_camera=color, depth_camera=depth))
            builder.Connect(scene_graph.get_query_output_port(), self.sensor.query_object_input_port())
            self.labels = (model_render_labels(plant, scene_graph, robot), model_render_labels(plant, scene_graph, obj))
        self.diagram = builder.Build()
        self.plant, self.scene_graph, self.robot = plant, scene_graph, robot
        self.object_name = spec.name
        self.center = np.asarray(X_W_top @ (0.5 * (lo + hi)))
        self.camera = plant.GetFrameByName("webcam", robot)
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        inspector = scene_graph.model_inspector()
        self._robot_bodies = {plant.GetBodyFrameIdOrThrow(b) for b in plant.GetBodyIndices(robot)}
        self._inspector = inspector
        # Self pairs within 1 cm in every one of 8 random postures are part of the model
        # (cylinders that overlap by construction); they are not counted as collisions.
        self._ignored = set()
        rng = np.random.default_rng(1)
        common = None
        for q in rng.uniform(-np.pi, np.pi, (8, plant.num_positions())):
            close = {p for p in self.close_pairs(q, 0.01) if all(n.startswith("ur5::") for n in p)}
            common = close if common is None else common & close
        self._ignored = common or set()

    def geometry_name(self, gid) -> str:
        """``frame/geometry`` (geometry names alone repeat across the UR5's links)."""
        return f"{self._inspector.GetName(self._inspector.GetFrameId(gid))}/{self._inspector.GetName(gid)}"

    def robot_geometry(self, gid) -> bool:
        return self._inspector.GetFrameId(gid) in self._robot_bodies

    def close_pairs(self, q, margin: float) -> set:
        """Pairs of geometry (names) with at least one robot geometry closer than ``margin``."""
        self.plant.SetPositions(self.plant_context, q)
        query = self.plant.get_geometry_query_input_port().Eval(self.plant_context)
        out = set()
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(max_distance=margin):
            if pair.distance < margin and (self.robot_geometry(pair.id_A) or self.robot_geometry(pair.id_B)):
                out.add(tuple(sorted((self.geometry_name(pair.id_A), self.geometry_name(pair.id_B)))))
        return out

    def ignore_pairs(self, pairs):
        self._ignored |= set(pairs)

    def collides(self, q, margin: float) -> bool:
        return bool(self.close_pairs(q, margin) - self._ignored)

    def view_check(self, q):
        """(fraction of the image showing the robot, whether the object touches the image border)."""
        self.plant.SetPositions(self.plant_context, q)
        ctx = self.sensor.GetMyContextFromRoot(self.context)
        lab = np.asarray(self.sensor.label_image_output_port().Eval(ctx).data)[..., 0]
        robot = np.isin(lab, self.labels[0]).mean()
        o = np.isin(lab, self.labels[1])
        border = bool(o[0].any() or o[-1].any() or o[:, 0].any() or o[:, -1].any())
        return float(robot), border

    def sigma_min(self, q) -> float:
        """Smallest singular value of the camera frame's 6 x nq spatial Jacobian in W."""
        self.plant.SetPositions(self.plant_context, q)
        J = self.plant.CalcJacobianSpatialVelocity(
            self.plant_context, JacobianWrtVariable.kQDot, self.camera, np.zeros(3),
            self.plant.world_frame(), self.plant.world_frame())
        return float(np.linalg.svd(J, compute_uv=False)[-1])

    def view_pose(self, az_deg: float, el_deg: float) -> RigidTransform:
        """Upright camera on the sphere at (az, el) (deg) looking at the centre; valid at the pole."""
        az, el = np.deg2rad(az_deg), np.deg2rad(el_deg)
        d = viewsphere_direction(az, el)
        z = -d
        x = np.array([-np.sin(az), np.cos(az), 0.0])
        y = np.cross(z, x)
        return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), self.center + self.cell.radius * d)

    def ik(self, az_deg, el_deg, q_prev):
        try:
            return solve_camera_ik(self.plant, self.camera, self.view_pose(az_deg, el_deg), q_prev)
        except ValueError:
            return None


@dc.dataclass
class Limits:
    substeps: int = 3
    max_joint_step: float = 0.35  # rad per sub-step
    min_sigma: float = 0.01
    margin: float = 0.01  # m


def walk(model: CellModel, lim: Limits, start, goal, q_start):
    """Walk from view ``start`` to view ``goal`` ((az, el) deg) in sub-steps.

    Returns (status, q at goal or None, smallest sigma on the way).
    """
    (a0, e0), (a1, e1) = start, goal
    da = (a1 - a0 + 180.0) % 360.0 - 180.0
    q = np.asarray(q_start, float)
    smin = np.inf
    for k in range(1, lim.substeps + 1):
        t = k / lim.substeps
        q_new = model.ik(a0 + t * da, e0 + t * (e1 - e0), q)
        if q_new is None:
            return IK_FAIL, None, smin
        if np.max(np.abs(q_new - q)) > lim.max_joint_step:
            return JUMP, None, smin
        s = model.sigma_min(q_new)
        smin = min(smin, s)
        if s < lim.min_sigma:
            return SINGULAR, None, smin
        if model.collides(q_new, lim.margin):
            return COLLISION, None, smin
        q = q_new
    return REACHED, q, smin


def home_azimuth(cell: Cell, center) -> float:
    if cell.home_az is not None:
        return float(cell.home_az)
    b = np.asarray(cell.base_xyz, float)
    return float(np.rad2deg(np.arctan2(b[1] - center[1], b[0] - center[0])) % 360.0)


def _wrap(q):
    return (np.asarray(q, float) + np.pi) % (2 * np.pi) - np.pi


def home_solutions(model: CellModel, cell: Cell, az0: float, n_seeds: int, lim: Limits):
    """Distinct collision-free IK solutions (wrapped to [-pi, pi)) of the home view.

    Seeds: ``cell.home_q`` first, then ``n_seeds`` uniform random postures (seed 0).
    """
    seeds = [np.asarray(cell.home_q, float)]
    seeds += list(np.random.default_rng(0).uniform(-np.pi, np.pi, (n_seeds, 6)))
    sols = []
    for seed in seeds:
        q = model.ik(az0, cell.home_el, seed)
        if q is None:
            continue
        q = _wrap(q)
        if any(np.max(np.abs(_wrap(q - p))) < 0.05 for p in sols):
            continue
        sols.append(q)
    return sols


def flood(model: CellModel, cell: Cell, lim: Limits, q_home, az0, azs, els):
    """Flood fill from the home solution ``q_home``; returns (status (E, A), {(i, j): q}, walks)."""
    status = np.full((els.size, azs.size), UNTRIED, int)
    qs = {}
    i0 = int(np.argmin(np.abs(els - cell.home_el)))
    j0 = int(np.argmin(np.abs((azs - az0 + 180.0) % 360.0 - 180.0)))
    st, q, _ = walk(model, lim, (az0, cell.home_el), (azs[j0], els[i0]), q_home)
    status[i0, j0] = st
    queue = collections.deque()
    if st == REACHED:
        qs[(i0, j0)] = q
        queue.append((i0, j0))
    n_walks = 1
    while queue:
        i, j = queue.popleft()
        for di, dj in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            ii, jj = i + di, (j + dj) % azs.size
            if not 0 <= ii < els.size or status[ii, jj] == REACHED:
                continue
            st, q, _ = walk(model, lim, (azs[j], els[i]), (azs[jj], els[ii]), qs[(i, j)])
            n_walks += 1
            if st == REACHED:
                qs[(ii, jj)] = q
                queue.append((ii, jj))
            if st == REACHED or status[ii, jj] == UNTRIED:
                status[ii, jj] = st  # an unreached cell keeps its first failure
    return status, qs, n_walks


def seams(qs, n_az, n_el, max_step):
    """Neighbour pairs both reached whose solutions differ (mod 2 pi) by more than the
    joint motion a walk of one edge allows: the flood fill met itself on another branch."""
    bad = 0
    for (i, j), q in qs.items():
        for ii, jj in ((i + 1, j), (i, (j + 1) % n_az)):
            if (ii, jj) in qs and np.max(np.abs(_wrap(q - qs[(ii, jj)]))) > max_step:
                bad += 1
    return bad


def reach_map(cell: Cell, lim: Limits = Limits(), az_step=10.0, el_step=10.0, branches=0, homes=None,
              render=False):
    """Flood-fill the reached grid; returns (result dict, CellModel).

    ``branches`` > 0: also try that many random seeds for the home view and keep the
    home IK branch that reaches the largest area (all of them are listed in the result).
    ``homes``: further home views (azimuth relative to the near side, elevation; deg)
    tried after the cell's own when its patch does not already hold them.
    """
    t0 = time.perf_counter()
    model = CellModel(cell, render=render)
    az_near = home_azimuth(cell, model.center)
    azs = np.arange(0.0, 360.0, az_step)
    els = np.arange(0.0, 90.0 + 1e-9, el_step)
    result = dict(cell=dc.asdict(cell), limits=dc.asdict(lim), object=model.object_name,
                  center=model.center.tolist(), home_az=az_near, azimuths=azs.tolist(),
                  elevations=els.tolist(), structural_self_pairs=sorted(model._ignored))
    views = [(az_near, cell.home_el)] + [((az_near + da) % 360.0, e) for da, e in (homes or [])]
    tried = []
    best = None
    for az0, el0 in views:
        if best is not None:
            i0 = int(np.argmin(np.abs(els - el0)))
            j0 = int(np.argmin(np.abs((azs - az0 + 180.0) % 360.0 - 180.0)))
            if best[1][i0, j0] == REACHED:
                continue
        home_cell = dc.replace(cell, home_az=az0, home_el=el0)
        for q_home in home_solutions(model, home_cell, az0, branches, lim):
            if model.collides(q_home, lim.margin) or model.sigma_min(q_home) < lim.min_sigma:
                tried.append(dict(home_view=(az0, el0), home_q=q_home.tolist(), fraction=0.0,
                                  note="home view in collision or singular"))
                continue
            status, qs, n_walks = flood(model, home_cell, lim, q_home, az0, azs, els)
            summ = summarize(status, azs, els, az_near, el_step)
            tried.append(dict(home_view=(az0, el0), home_q=q_home.tolist(),
                              fraction=summ["fraction_upper_hemisphere"]))
            if best is None or summ["fraction_upper_hemisphere"] > best[0]["fraction_upper_hemisphere"] + 1e-9:
                best = (summ, status, qs, n_walks, q_home, (az0, el0))
    result["branches"] = tried
    if best is None:
        result.update(error="no collision-free, non-singular IK solution at any home view",
                      status=np.full((els.size, azs.size), UNTRIED, int).tolist(), q={})
        return result, model
    summ, status, qs, n_walks, q_home, view = best
    result.update(home_view=view, home_q=q_home.tolist(), home_sigma_min=model.sigma_min(q_home),
                  status=status.tolist(), q={f"{i},{j}": q.tolist() for (i, j), q in qs.items()},
                  seams=seams(qs, azs.size, els.size,
                                                          2 * lim.substeps * lim.max_joint_step))
    result["flood_walks"] = n_walks
    if render:
        # Render the label image at every reached view (320 x 240, 45 deg): the robot's
        # share of the image, and whether the object is cut by the image border.
        checks = {k: model.view_check(np.asarray(q)) for k, q in result["q"].items()}
        robot = np.array([c[0] for c in checks.values()])
        result["view_check"] = dict(
            views=len(checks), robot_in_view_over_1pct=int((robot > 0.01).sum()),
            robot_share_max=float(robot.max()), object_cut_by_border=int(sum(c[1] for c in checks.values())),
            cells_robot_over_1pct=sorted(k for k, c in checks.items() if c[0] > 0.01))
    result.update(summ)
    result["seconds"] = time.perf_counter() - t0
    return result, model


def row_intervals(row_reached, azs, az0):
    """Reached azimuth intervals of one row, as (start, end) deg relative to ``az0`` in (-180, 180]."""
    rel = (azs - az0 + 180.0) % 360.0 - 180.0
    order = np.argsort(rel)
    rel, r = rel[order], np.asarray(row_reached)[order]
    if r.all():
        return [(-180.0, 180.0)]
    out, start, prev = [], None, None
    for a, ok in zip(rel, r):
        if ok and start is None:
            start = a
        if not ok and start is not None:
            out.append([start, prev])
            start = None
        prev = a
    if start is not None:
        out.append([start, prev])
    # join an interval that wraps through +-180
    if len(out) > 1 and out[0][0] == rel[0] and out[-1][1] == rel[-1]:
        out[0] = [out[-1][0], out[0][1] + 360.0]  # through +-180: the end is given above 180
        out.pop()
    return [tuple(map(float, iv)) for iv in out]


def _largest_gap(ok, step):
    ok = np.asarray(ok, bool)
    if ok.all():
        return 0.0
    if not ok.any():
        return 360.0
    k = int(np.argmax(ok))
    r = np.roll(ok, -k)  # starts with a reached azimuth
    best = run = 0
    for v in r:
        run = 0 if v else run + 1
        best = max(best, run)
    return float(best * step)


def _longest_run(ok):
    """(start index, length) of the longest circular run of True in ``ok``."""
    ok = np.asarray(ok, bool)
    n = ok.size
    if ok.all():
        return 0, n
    best = (0, 0)
    for k in range(n):
        if ok[k] and not ok[k - 1]:
            m = 0
            while m < n and ok[(k + m) % n]:
                m += 1
            best = max(best, (m, -k))
    return -best[1], best[0]


def workspace_box(reached, azs, els, az0, band):
    """The az x el box of grid nodes, all reached, with the largest area.

    This is what the workspace barrier (an elevation interval x an azimuth interval)
    can use.  Returns dict(el=(lo, hi), az_rel=(lo, hi) relative to ``az0`` (None when the
    rows are reached all round), fraction of the upper hemisphere it covers).
    """
    best = None
    n_el, n_az = reached.shape
    step = azs[1] - azs[0]
    top = int(np.searchsorted(els, 80.0 + 1e-9))  # the barrier's elevation stays below 89 deg
    for i1 in range(top):
        for i2 in range(i1 + 1, top):  # at least two rows (a band, not a line)
            ok = reached[i1:i2 + 1].all(axis=0)
            k, m = _longest_run(ok)
            if m < 2:
                continue
            width = 360.0 if m == n_az else (m - 1) * step
            frac = float(band[i1:i2 + 1].sum() / band.sum() * width / 360.0)
            if best is None or frac > best["fraction"]:
                a_lo = (azs[k] - az0 + 180.0) % 360.0 - 180.0
                best = dict(el=(float(els[i1]), float(els[i2])),
                            az_rel=None if m == n_az else (float(a_lo), float(a_lo + width)),
                            fraction=frac)
    return best


def summarize(status, azs, els, az0, el_step):
    reached = np.asarray(status) == REACHED
    # Each row stands for the band of elevations within half a step of it (clipped to 0-90).
    lo = np.clip(els - el_step / 2, 0, 90)
    hi = np.clip(els + el_step / 2, 0, 90)
    band = np.sin(np.deg2rad(hi)) - np.sin(np.deg2rad(lo))  # area / (2 pi r^2)
    frac = float(np.sum(band * reached.mean(axis=1)) / np.sum(band))
    rows = {f"{e:g}": row_intervals(reached[i], azs, az0) for i, e in enumerate(els) if reached[i].any()}
    el_reached = [float(e) for i, e in enumerate(els) if reached[i].any()]
    full_az = [float(e) for i, e in enumerate(els) if reached[i].all()]
    # azimuths (relative to home) at which every elevation from 10 to 80 deg is reached
    mid = (els >= 10) & (els <= 80)
    cols = reached[mid].all(axis=0)
    # Largest azimuth gap (deg) with no reached view at elevations 10-60 (where the
    # object's side faces show): the platform angles whose front no view can face.
    side = reached[(els >= 10) & (els <= 60)].any(axis=0)
    gap = _largest_gap(side, azs[1] - azs[0])
    box = workspace_box(reached, azs, els, az0, band)
    return dict(fraction_upper_hemisphere=frac, side_gap_deg=gap, workspace_box=box, cells_reached=int(reached.sum()), cells=int(reached.size),
                rows=rows, elevations_reached=el_reached, rows_full_circle=full_az,
                azimuths_all_elevations_10_80=row_intervals(cols, azs, az0) if cols.any() else [])


def report(result) -> str:
    lines = [f"object {result['object']}, centre {np.round(result['center'], 3).tolist()}, "
             f"home az {result['home_az']:.0f} el {result['cell']['home_el']:.0f}, radius {result['cell']['radius']}"]
    if "error" in result:
        return "\n".join(lines + [f"ERROR: {result['error']}"])
    if len(result.get("branches", [])) > 1:
        lines.append("home branches tried: " + "; ".join(
            f"{np.round(b['home_q'], 2).tolist()} -> {100 * b['fraction']:.1f}%" for b in result["branches"]))
    hv = result["home_view"]
    lines.append(f"home view az {hv[0]:.0f} el {hv[1]:.0f}, home q {np.round(result['home_q'], 3).tolist()}, "
                 f"sigma_min {result['home_sigma_min']:.3f}")
    if result["structural_self_pairs"]:
        lines.append(f"structural self pairs (ignored): {result['structural_self_pairs']}")
    lines.append(f"reached {result['cells_reached']}/{result['cells']} grid views, "
                 f"{100 * result['fraction_upper_hemisphere']:.1f}% of the upper hemisphere "
                 f"({result['flood_walks']} edge walks, {result['seconds']:.0f} s)")
    st = np.asarray(result["status"])
    lines.append(f"largest azimuth gap without a view at elevation 10-60: {result['side_gap_deg']:.0f} deg; "
                 f"seams (reached neighbours on different branches): {result['seams']}")
    box = result["workspace_box"]
    if box:
        az_txt = "all round" if box["az_rel"] is None else f"az rel. near side {box['az_rel'][0]:+.0f}..{box['az_rel'][1]:+.0f}"
        lines.append(f"largest all-reached az x el box (for the workspace barrier): el {box['el'][0]:.0f}-"
                     f"{box['el'][1]:.0f}, {az_txt} ({100 * box['fraction']:.1f}% of the hemisphere)")
    vc = result.get("view_check")
    if vc:
        lines.append(f"rendered check of the {vc['views']} reached views: robot > 1% of the image in "
                     f"{vc['robot_in_view_over_1pct']} (max {100 * vc['robot_share_max']:.1f}%), object cut by "
                     f"the image border in {vc['object_cut_by_border']}")
    lines.append("unreached cells by first failure: " + ", ".join(
        f"{STATUS_NAMES[s]} {int((st == s).sum())}" for s in STATUS_NAMES if s != REACHED and (st == s).any()))
    for e, ivs in result["rows"].items():
        txt = ", ".join("all" if iv == (-180.0, 180.0) else f"{iv[0]:+.0f}..{iv[1]:+.0f}" for iv in ivs)
        lines.append(f"  el {float(e):4.0f}: az rel. home {txt}")
    cols = result["azimuths_all_elevations_10_80"]
    lines.append("  every elevation 10-80 reached at az rel. home: "
                 + (", ".join(f"{a:+.0f}..{b:+.0f}" for a, b in cols) if cols else "none"))
    return "\n".join(lines)


def plot(result, model: CellModel, path: Path, title: str = ""):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    azs, els = np.asarray(result["azimuths"]), np.asarray(result["elevations"])
    st = np.asarray(result["status"])
    colors = ["#2ca02c", "#d62728", "#ff7f0e", "#9467bd", "#8c564b", "#dddddd"]
    cmap = ListedColormap(colors)
    fig = plt.figure(figsize=(11, 4.8))
    ax = fig.add_subplot(1, 2, 1)
    daz, del_ = azs[1] - azs[0], els[1] - els[0]
    ax.imshow(st, cmap=cmap, vmin=-0.5, vmax=5.5, origin="lower", aspect="auto",
              extent=[azs[0] - daz / 2, azs[-1] + daz / 2, els[0] - del_ / 2, els[-1] + del_ / 2])
    if "home_q" in result:
        ax.plot(*result["home_view"], "k*", ms=12, label="home view")
    ax.set_xlabel("azimuth (deg, world)")
    ax.set_ylabel("elevation (deg)")
    ax.set_xticks(np.arange(0, 361, 45))
    handles = [plt.Rectangle((0, 0), 1, 1, color=colors[s]) for s in STATUS_NAMES]
    fig.legend(handles, list(STATUS_NAMES.values()), fontsize=8, loc="lower center", ncol=6, frameon=False)
    frac = result.get("fraction_upper_hemisphere", 0.0)
    ax.set_title(f"{title} reached {100 * frac:.1f}% of upper hemisphere", fontsize=9)

    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    r = result["cell"]["radius"]
    c = np.asarray(result["center"])
    # cell faces around each grid node
    for i, e in enumerate(els):
        for j, a in enumerate(azs):
            e_lo, e_hi = max(e - del_ / 2, 0), min(e + del_ / 2, 90)
            A = np.deg2rad(np.linspace(a - daz / 2, a + daz / 2, 4))
            E = np.deg2rad(np.linspace(e_lo, e_hi, 3))
            AA, EE = np.meshgrid(A, E)
            X = c[0] + r * np.cos(EE) * np.cos(AA)
            Y = c[1] + r * np.cos(EE) * np.sin(AA)
            Z = c[2] + r * np.sin(EE)
            ax3.plot_surface(X, Y, Z, color=colors[st[i, j]], alpha=0.85 if st[i, j] == REACHED else 0.25,
                             linewidth=0, shade=False)
    b = np.asarray(result["cell"]["base_xyz"])
    ctx = model.plant.CreateDefaultContext()
    sh = model.plant.GetFrameByName("shoulder_link", model.robot).CalcPoseInWorld(ctx).translation()
    foot = 0.0 if sh[2] > b[2] else b[2] + 0.15  # pedestal down to the table, or a ceiling beam up
    ax3.plot([b[0], b[0]], [b[1], b[1]], [foot, sh[2]], "k-", lw=4)
    ax3.scatter([sh[0]], [sh[1]], [sh[2]], c="k", s=30)
    ax3.text(sh[0], sh[1], sh[2] + 0.05, "UR5 shoulder", fontsize=7)
    if "home_q" in result:
        X_WC = model.view_pose(*result["home_view"])
        p = X_WC.translation()
        ax3.scatter([p[0]], [p[1]], [p[2]], marker="*", c="k", s=80)
    lim = max(r + 0.05, 0.5 * np.linalg.norm(c[:2] - b[:2]) + r)
    mid = 0.5 * (c + np.array([b[0], b[1], c[2]]))
    ax3.set_xlim(mid[0] - lim, mid[0] + lim)
    ax3.set_ylim(mid[1] - lim, mid[1] + lim)
    ax3.set_zlim(0, max(2 * lim, sh[2] + 0.1))
    ax3.set_box_aspect((1, 1, 1))
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    from matplotlib.ticker import MaxNLocator

    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    ax3.view_init(elev=25, azim=-60)
    ax3.set_title("viewsphere in the world (table top z = 0)", fontsize=9)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=70)
    plt.close(fig)


def _floats(text, n, name):
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) != n or not all(np.isfinite(vals)):
        raise ValueError(f"{name} needs {n} comma-separated finite numbers, got {text!r}")
    return tuple(vals)


def _cell_presets() -> dict:
    """The cells ``--cell`` names: the reach study's "before" (the tools' default) and the two
    stations' cells (``av_drake/station/cells.py``)."""
    from av_drake.paths import default_grasp_object_set
    from av_drake.station.cells import GRASP_CELL, PLATFORM_RISER_HEIGHT, PLATFORM_XY, ROBOT_SPECS

    ur5 = ROBOT_SPECS["ur5"]
    return {
        "upright": Cell(),
        "recognition": Cell(platform_xy=tuple(float(v) for v in PLATFORM_XY), platform_z=PLATFORM_RISER_HEIGHT,
                            base_xyz=tuple(ur5.base_xyz), base_rpy=tuple(ur5.base_rpy_deg), home_az=180.0,
                            home_q=tuple(ur5.home_q)),
        "grasping": Cell(platform_xy=tuple(GRASP_CELL.platform_xy), platform_z=GRASP_CELL.riser_height,
                         base_xyz=tuple(GRASP_CELL.robot.base_xyz), base_rpy=tuple(GRASP_CELL.robot.base_rpy_deg),
                         home_az=180.0, home_q=tuple(GRASP_CELL.robot.home_q),
                         objects=str(default_grasp_object_set())),
    }


CELL_NAMES = ("upright", "recognition", "grasping")
#: The options of a cell: (flag, Cell field, how many numbers; 1 = a plain float, 0 = a string).
_CELL_OPTIONS = (("--platform-xy", "platform_xy", 2), ("--platform-z", "platform_z", 1),
                 ("--base-xyz", "base_xyz", 3), ("--base-rpy", "base_rpy", 3), ("--mount-xyz", "mount_xyz", 3),
                 ("--mount-rpy", "mount_rpy", 3), ("--radius", "radius", 1), ("--home-az", "home_az", 1),
                 ("--home-el", "home_el", 1), ("--home-q", "home_q", 6), ("--objects", "objects", 0),
                 ("--object", "object", 0))


def add_cell_arguments(parser):
    parser.add_argument("--cell", default="upright", choices=CELL_NAMES,
                        help="the cell the options below change: upright (default): the reach study's "
                             "'before', the UR5 on the table, turntable at (0.6, 0); recognition / grasping: "
                             "the stations' ceiling-mounted cells (av_drake/station/cells.py)")
    helps = {"--platform-xy": "platform centre x,y (m)", "--platform-z": "riser height under the platform (m)",
             "--base-xyz": "robot base_link position x,y,z (m); z > 0 upright = pedestal",
             "--base-rpy": "robot base roll,pitch,yaw (deg)", "--mount-xyz": "webcam frame in tool0 (m)",
             "--mount-rpy": "webcam frame rpy in tool0 (deg)", "--radius": "viewsphere radius (m)",
             "--home-az": "home azimuth (deg); upright default: towards the base",
             "--home-el": "home elevation (deg)", "--home-q": "IK seed of the home view (6 rad)",
             "--objects": "object-set YAML (default: the built-in set; grasping cell: the grasp set)",
             "--object": "object of that set (default: its first)"}
    for flag, _, n in _CELL_OPTIONS:
        parser.add_argument(flag, default=None, type=float if n == 1 else str,
                            help=helps[flag] + " (default: the --cell's)")
    parser.add_argument("--occluder", default="", help="panel occluder x,y,yaw[,z] (m, m, deg, m; z default 0); default none")


def cell_from_args(a) -> Cell:
    """The ``--cell`` preset with the options given; ValueError naming a bad one."""
    changes = {}
    for flag, field, n in _CELL_OPTIONS:
        value = getattr(a, flag[2:].replace("-", "_"))
        if value is None:
            continue
        if n == 1 and not np.isfinite(value):
            raise ValueError(f"{flag} must be finite, got {value!r}")
        changes[field] = _floats(value, n, flag) if n > 1 else value
    cell = dc.replace(_cell_presets()[getattr(a, "cell", "upright")], **changes)
    if a.occluder:
        changes["occluder"] = _floats(a.occluder, 4 if a.occluder.count(",") == 3 else 3, "--occluder")
        cell = dc.replace(cell, occluder=changes["occluder"])
    if not cell.radius > 0:
        raise ValueError(f"--radius must be > 0, got {cell.radius!r}")
    if not -90.0 < cell.home_el < 90.0:
        raise ValueError(f"--home-el must lie in (-90, 90) deg, got {cell.home_el!r}")
    objects = load_object_set(cell.objects or builtin_object_set())  # ValueError naming a bad file
    if cell.object:
        objects.get(cell.object)  # ValueError naming an unknown object
    return cell


def run(cell: Cell, lim: Limits, out: Path, name: str = "reach", title: str = "", branches: int = 0,
        homes=None, step=10.0, render=False):
    out.mkdir(parents=True, exist_ok=True)
    result, model = reach_map(cell, lim, az_step=step, el_step=step, branches=branches, homes=homes,
                              render=render)
    text = report(result)
    print(text, flush=True)
    (out / f"{name}.json").write_text(json.dumps(result, indent=1))
    plot(result, model, out / f"{name}.png", title=title)
    return result


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--name", default="reach", help="file stem of the PNG and JSON")
    p.add_argument("--title", default="", help="plot title prefix")
    add_cell_arguments(p)
    d = Limits()
    p.add_argument("--substeps", type=int, default=d.substeps)
    p.add_argument("--max-joint-step", type=float, default=d.max_joint_step)
    p.add_argument("--min-sigma", type=float, default=d.min_sigma)
    p.add_argument("--margin", type=float, default=d.margin)
    p.add_argument("--render-check", action="store_true",
                   help="render the label image at every reached view (robot in view, object cut)")
    p.add_argument("--step", type=float, default=10.0, help="grid step in azimuth and elevation (deg)")
    p.add_argument("--homes", default="", help="further home views 'daz:el;daz:el' (deg, az rel. near side)")
    p.add_argument("--branches", type=int, default=0,
                   help="also try N random IK seeds at the home view and keep the best branch")
    a = p.parse_args(argv)
    try:
        cell = cell_from_args(a)
        if a.substeps < 1:
            raise ValueError(f"--substeps must be >= 1, got {a.substeps}")
        for flag, v, lo in (("--max-joint-step", a.max_joint_step, 0.0), ("--step", a.step, 0.0)):
            if not (np.isfinite(v) and v > lo):
                raise ValueError(f"{flag} must be a finite number > {lo:g}, got {v!r}")
        for flag, v in (("--min-sigma", a.min_sigma), ("--margin", a.margin)):
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{flag} must be a finite number >= 0, got {v!r}")
        if a.step > 90.0:
            raise ValueError(f"--step must be at most 90 deg, got {a.step!r}")
        if a.branches < 0:
            raise ValueError(f"--branches must be >= 0, got {a.branches}")
        homes = [_floats(h.replace(":", ","), 2, "--homes") for h in a.homes.split(";") if h.strip()]
    except ValueError as e:
        p.error(str(e))
    lim = Limits(substeps=a.substeps, max_joint_step=a.max_joint_step, min_sigma=a.min_sigma, margin=a.margin)
    result = run(cell, lim, a.out, a.name, a.title, a.branches, homes, a.step, a.render_check)
    return 1 if "error" in result else 0


if __name__ == "__main__":
    sys.exit(main())
