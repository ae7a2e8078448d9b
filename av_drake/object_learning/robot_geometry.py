"""The robot's own geometry seen through the estimated camera (proprioception for the segmenter).

The iiwa's visual geometry is primitives (boxes, cylinders, spheres).  :func:`robot_shapes`
collects them (the arm without the hand, or the hand: the bodies welded to the object
mount, without the flange); :func:`depth_image` ray-casts them per pixel inside each
primitive's projected convex hull (exact for these convex shapes), so the arm's depth is
known where it would be seen; :func:`depth_arm_mask` keeps the pixels that are not
measured to be in front of it.  :func:`project_shapes` rasterises the hulls only.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from pydrake.geometry import Box, Cylinder, Sphere


@dataclass(frozen=True)
class RobotShape:
    """One convex visual primitive of the robot: its body, hull points (P, 3) in the body frame,
    its kind ("box", "cylinder", "sphere"), dimensions (box half sizes (3,), cylinder (radius,
    half length), sphere (radius,)) and pose ``X_BG`` in the body."""

    body_index: object
    points_B: np.ndarray
    kind: str = ""
    dims: tuple = ()
    X_BG: object = None


def _kind_dims(shape):
    if isinstance(shape, Box):
        return "box", tuple(np.asarray(shape.size()) / 2.0)
    if isinstance(shape, Cylinder):
        return "cylinder", (shape.radius(), shape.length() / 2.0)
    if isinstance(shape, Sphere):
        return "sphere", (shape.radius(),)
    return "", ()


def ray_depth(kind: str, dims, o, d) -> np.ndarray:
    """Ray parameter ``t`` (N,) of the first hit of rays ``o + t d`` (o (3,), d (N, 3), geometry
    frame) with a primitive; ``inf`` for a miss.  With camera rays ``d_C = (x, y, 1)`` it is the depth."""
    n = d.shape[0]
    t = np.full(n, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        if kind == "box":
            s = np.asarray(dims)
            t1, t2 = (-s - o) / d, (s - o) / d
            near = np.nanmax(np.minimum(t1, t2), axis=1)
            far = np.nanmin(np.maximum(t1, t2), axis=1)
            hit = (near <= far) & (far > 0)
            t[hit] = np.maximum(near[hit], 0.0)
        elif kind == "cylinder":
            r, h = dims
            a = d[:, 0] ** 2 + d[:, 1] ** 2
            b = 2 * (o[0] * d[:, 0] + o[1] * d[:, 1])
            c = o[0] ** 2 + o[1] ** 2 - r * r
            disc = b * b - 4 * a * c
            ts = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
            ok = (disc >= 0) & (a > 0) & (np.abs(o[2] + ts * d[:, 2]) <= h) & (ts > 0)
            t = np.where(ok, ts, t)
            for zc in (-h, h):
                tc = (zc - o[2]) / d[:, 2]
                ok = (tc > 0) & ((o[0] + tc * d[:, 0]) ** 2 + (o[1] + tc * d[:, 1]) ** 2 <= r * r)
                t = np.where(ok & (tc < t), tc, t)
        elif kind == "sphere":
            r = dims[0]
            a = np.einsum("ij,ij->i", d, d)
            b = 2 * d @ o
            c = o @ o - r * r
            disc = b * b - 4 * a * c
            ts = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
            t = np.where((disc >= 0) & (ts > 0), ts, t)
    return t


def hull_points(shape, *, segments: int = 24) -> np.ndarray:
    """(P, 3) points in the geometry frame whose convex hull is ``shape`` (Box, Cylinder, Sphere)."""
    if isinstance(shape, Box):
        s = np.asarray(shape.size()) / 2.0
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * s
    a = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    if isinstance(shape, Cylinder):
        r, h = shape.radius(), shape.length() / 2.0
        ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        return np.vstack([np.c_[ring, np.full(segments, -h)], np.c_[ring, np.full(segments, h)]])
    if isinstance(shape, Sphere):
        # a circle of radius r / cos(pi / segments) in every plane through the centre bounds
        # the sphere's silhouette from any viewpoint; three great circles are enough here
        r = shape.radius() / np.cos(np.pi / segments)
        c, s = r * np.cos(a), r * np.sin(a)
        z = np.zeros(segments)
        return np.vstack([np.c_[c, s, z], np.c_[c, z, s], np.c_[z, c, s]])
    raise ValueError(f"the robot's visual geometry must be boxes, cylinders or spheres to be projected, "
                     f"got a {type(shape).__name__}")


def _parent_joint(plant, body):
    return next((plant.get_joint(j) for j in plant.GetJointIndices(body.model_instance())
                 if plant.get_joint(j).child_body().index() == body.index()), None)


def hand_bodies(plant, mount_frame) -> set:
    """Body indices of the hand: the mount frame's body and its ancestors joined by welds,
    without the arm's last link (the flange the hand is welded to, moved by the last joint)."""
    body = mount_frame.body()
    out = {body.index()}
    while True:
        joint = _parent_joint(plant, body)
        if joint is None or joint.num_velocities() > 0:
            return out
        parent = joint.parent_body()
        up = _parent_joint(plant, parent)
        if up is None or up.num_velocities() > 0:
            return out  # ``parent`` is the flange
        body = parent
        out.add(body.index())


def robot_shapes(station, *, part: str) -> list[RobotShape]:
    """The visual primitives of the station's robot: ``part`` = "arm" (without the hand) or "hand"."""
    if part not in ("arm", "hand"):
        raise ValueError(f"part must be 'arm' or 'hand', got {part!r}")
    plant, inspector = station.plant, station.scene_graph.model_inspector()
    hand = hand_bodies(plant, plant.GetFrameByName("object_mount", station.robot_instance))
    out = []
    for b in plant.GetBodyIndices(station.robot_instance):
        if (b in hand) != (part == "hand"):
            continue
        for gid in plant.GetVisualGeometriesForBody(plant.get_body(b)):
            X_BG = inspector.GetPoseInFrame(gid)
            shape = inspector.GetShape(gid)
            kind, dims = _kind_dims(shape)
            out.append(RobotShape(b, X_BG.multiply(hull_points(shape).T).T, kind, dims, X_BG))
    return out


def depth_image(plant, plant_context, shapes, X_WC, K, size) -> np.ndarray:
    """(H, W) float32 depth (m) of the robot's primitives seen by the camera ``X_WC`` (ray cast
    inside each primitive's projected hull; ``inf`` where no primitive is hit)."""
    fx, fy, cx, cy = K
    w, h = size
    X_CW = X_WC.inverse()
    depth = np.full((h, w), np.inf, np.float32)
    scratch = np.zeros((h, w), np.uint8)
    for s in shapes:
        X_WB = plant.get_body(s.body_index).EvalPoseInWorld(plant_context)
        X_CG = X_CW @ X_WB @ s.X_BG
        p_C = X_CW.multiply(X_WB.multiply(s.points_B.T)).T
        if np.any(p_C[:, 2] <= 1e-3):
            continue
        uv = np.stack([fx * p_C[:, 0] / p_C[:, 2] + cx, fy * p_C[:, 1] / p_C[:, 2] + cy], axis=1)
        scratch[:] = 0
        cv2.fillConvexPoly(scratch, cv2.convexHull(np.round(uv * 16).astype(np.int32)), 1, cv2.LINE_8, 4)
        rows, cols = np.nonzero(scratch)
        if rows.size == 0:
            continue
        d_C = np.stack([(cols - cx) / fx, (rows - cy) / fy, np.ones(rows.size)], axis=1)
        X_GC = X_CG.inverse()
        t = ray_depth(s.kind, s.dims, X_GC.translation(), d_C @ X_GC.rotation().matrix().T)
        depth[rows, cols] = np.minimum(depth[rows, cols], t.astype(np.float32))
    return depth


def check_front_trim(front_trim_px) -> int:
    """``front_trim_px`` of :func:`depth_arm_mask` as an int (ValueError unless an integer >= 0)."""
    if int(front_trim_px) != front_trim_px or front_trim_px < 0:
        raise ValueError(f"front_trim_px must be an integer >= 0, got {front_trim_px!r}")
    return int(front_trim_px)


def depth_arm_mask(depth, disparity=None, *, stereo_fb: float | None = None, dilate_px: int = 3,
                   disparity_margin_px: float = 2.0, attribute_holes: bool = True,
                   front_trim_px: int = 0) -> np.ndarray:
    """The arm's pixels (H, W) bool from its depth image: hit pixels, dilated, minus those whose
    measured disparity puts them more than ``disparity_margin_px`` in front of the arm.

    A pixel without a measured disparity (a textureless face, a half-occlusion) tells nothing
    by itself.  With ``attribute_holes`` each such pixel inside the arm's image goes with the
    nearest measured pixel inside it (``cv2.distanceTransformWithLabels``): in front of the arm
    (e.g. the plain lid of a can held before the arm, whose edge matches) or not (the arm's own
    plain surface, bordered by its matched edges).  Without it every such pixel stays in the
    mask.  (A vote of each 4-connected hole region by its whole border, the earlier rule, gave
    the arm's plain faces to the object wherever they touched the object's own plain face: one
    region, its border mostly the object's matched edges.)

    ``front_trim_px = e`` > 0: block matching *fattens* a near surface, its disparity spreads
    over up to half a block of the farther surface beside it, and the nearest-pixel rule would
    carry that band on over the arm's plain faces.  The measured in-front pixels are therefore
    eroded by ``e`` (holes count as not in front) and the eroded-away ones decided like holes.
    The cost: an in-front structure narrower than ``2 e + 1`` px that borders only holes (a
    plain face seen through a thin matched rim) is given to the arm.
    """
    front_trim_px = check_front_trim(front_trim_px)
    hit = np.isfinite(depth)
    z = np.where(hit, depth, 1e6).astype(np.float32)
    if dilate_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate_px + 1,) * 2)
        hit = cv2.dilate(hit.astype(np.uint8), k) > 0
        z = cv2.erode(z, k)  # the nearest arm depth around each pixel
    if disparity is None or stereo_fb is None:
        return hit
    d = np.asarray(disparity, np.float32)
    measured = (d > 0) & np.isfinite(d)
    in_front = measured & (d > np.float32(stereo_fb) / z + disparity_margin_px)
    if attribute_holes:
        known = hit & measured
        if front_trim_px > 0:
            e = front_trim_px
            core = cv2.erode(in_front.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * e + 1,) * 2)) > 0
            known &= core | ~in_front
            in_front &= core | ~hit
        holes = hit & ~known
        if holes.any() and known.any():
            # label of each pixel's nearest known pixel (DIST_LABEL_PIXEL: one label per zero pixel)
            _, nearest = cv2.distanceTransformWithLabels((~known).astype(np.uint8), cv2.DIST_L2, 5,
                                                         labelType=cv2.DIST_LABEL_PIXEL)
            front_of = np.zeros(int(nearest.max()) + 1, bool)
            front_of[nearest[known]] = in_front[known]
            in_front |= holes & front_of[nearest]
    return hit & ~in_front


def project_shapes(shapes_W, X_WC, K, size) -> np.ndarray:
    """(H, W) bool: the union of the images of convex primitives (hull points (P, 3) in the
    world each) seen by the camera ``X_WC`` with intrinsics ``K = (fx, fy, cx, cy)``, ``size = (W, H)``."""
    fx, fy, cx, cy = K
    w, h = size
    X_CW = X_WC.inverse()
    mask = np.zeros((h, w), np.uint8)
    for p_W in shapes_W:
        p_C = X_CW.multiply(np.asarray(p_W).T).T
        z = p_C[:, 2]
        if np.any(z <= 1e-3):
            continue  # (partly) behind the camera: not in this camera's view
        uv = np.stack([fx * p_C[:, 0] / z + cx, fy * p_C[:, 1] / z + cy], axis=1)
        cv2.fillConvexPoly(mask, cv2.convexHull(np.round(uv * 16).astype(np.int32)), 1, lineType=cv2.LINE_8, shift=4)
    return mask > 0


def posed_shapes(plant, plant_context, shapes) -> list[np.ndarray]:
    """World hull points of each shape at the plant context's positions."""
    return [plant.get_body(s.body_index).EvalPoseInWorld(plant_context).multiply(s.points_B.T).T
            for s in shapes]
