"""The systems that put the EM segmenter (Sec. 3) into the observation loop of the iiwa.

::

    camera.color_image, camera_right.color_image -> StereoDisparity -> disparity    (cv2.StereoSGBM)
    iiwa.position, disparity -> ArmMaskProjector(hand-eye X_WC) -> arm_mask
    camera.color_image, disparity, arm_mask -> EmSegmenter -> center, size, object_present
    center, size, object_present -> EmObjectFeature -> object_feature -> ImageJacobianServo

The arm's pixels are found from proprioception as in the paper: the arm's own geometry
(its primitives from the robot model, posed by forward kinematics) projected through the
*estimated* camera (the hand-eye result), never Drake's label image.  Every primitive is
convex, so its image is the convex hull of the projections of a few points on it (box
corners, cylinder rims, points on a sphere).  Projecting the arm would also blank the parts
of the object that are *in front of* the arm; the measured disparity tells those apart: a
pixel stays in the mask only where the disparity is invalid or not larger than the
primitive's nearest point's disparity ``f B / z_min`` plus ``disparity_margin_px``.

The hand (the bodies welded to the object mount, up to the first moving joint) is not part
of the arm mask: which of its parts are visible depends on the object, so the segmenter's
hand colour model (eq. 11) explains it.  :func:`hand_mask` projects it for learning that model.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.geometry import Box, Cylinder, Sphere
from pydrake.systems.framework import LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageDepth32F, ImageGrey8U, ImageRgba8U

from av_drake.perception.em_segmenter import EmSegmenter
from av_drake.perception.stereo import SgbmParams, compute_disparity, disparity_from_depth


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


def depth_arm_mask(depth, disparity=None, *, stereo_fb: float | None = None, dilate_px: int = 3,
                   disparity_margin_px: float = 2.0) -> np.ndarray:
    """The arm's pixels (H, W) bool from its depth image: hit pixels, dilated, minus those whose
    measured disparity puts them more than ``disparity_margin_px`` in front of the arm."""
    hit = np.isfinite(depth)
    z = np.where(hit, depth, 1e6).astype(np.float32)
    if dilate_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate_px + 1,) * 2)
        hit = cv2.dilate(hit.astype(np.uint8), k) > 0
        z = cv2.erode(z, k)  # the nearest arm depth around each pixel
    if disparity is None or stereo_fb is None:
        return hit
    d = np.asarray(disparity, np.float32)
    in_front = (d > 0) & np.isfinite(d) & (d > np.float32(stereo_fb) / z + disparity_margin_px)
    return hit & ~in_front


def project_shapes(shapes_W, X_WC, K, size, *, stereo_fb: float | None = None):
    """Rasterise convex primitives seen by the camera ``X_WC``.

    Parameters
    ----------
    shapes_W : list of (P, 3) hull points in the world
    X_WC : RigidTransform, the (estimated) camera pose
    K : (fx, fy, cx, cy)
    size : (width, height)
    stereo_fb : f * B (px m) of the stereo pair, or None

    Returns
    -------
    mask : (H, W) bool, the union of the primitives' images
    ceiling : (H, W) float32, the largest ``f B / z_min`` of the primitives covering each pixel
        (0 elsewhere; all 0 when ``stereo_fb`` is None)
    """
    fx, fy, cx, cy = K
    w, h = size
    X_CW = X_WC.inverse()
    mask = np.zeros((h, w), np.uint8)
    ceiling = np.zeros((h, w), np.float32)
    scratch = np.zeros((h, w), np.uint8)
    for p_W in shapes_W:
        p_C = X_CW.multiply(np.asarray(p_W).T).T
        z = p_C[:, 2]
        if np.any(z <= 1e-3):
            continue  # (partly) behind the camera: not in this camera's view
        uv = np.stack([fx * p_C[:, 0] / z + cx, fy * p_C[:, 1] / z + cy], axis=1)
        hull = cv2.convexHull(np.round(uv * 16).astype(np.int32))
        if stereo_fb is None:
            cv2.fillConvexPoly(mask, hull, 1, lineType=cv2.LINE_8, shift=4)
            continue
        scratch[:] = 0
        cv2.fillConvexPoly(scratch, hull, 1, lineType=cv2.LINE_8, shift=4)
        inside = scratch > 0
        mask |= scratch
        np.maximum(ceiling, np.where(inside, np.float32(stereo_fb / z.min()), 0.0), out=ceiling)
    return mask > 0, ceiling


def arm_mask(mask, ceiling, disparity=None, *, dilate_px: int = 3, disparity_margin_px: float = 2.0):
    """The projected arm (H, W) bool, dilated, minus the pixels measured in front of it."""
    m = mask.astype(np.uint8)
    if dilate_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate_px + 1,) * 2)
        m = cv2.dilate(m, k)
        ceiling = cv2.dilate(ceiling, k)
    out = m > 0
    if disparity is not None:
        d = np.asarray(disparity, np.float32)
        out &= ~((d > 0) & np.isfinite(d) & (d > ceiling + disparity_margin_px))
    return out


class _PlantScratch:
    """A plant context in a cache entry, for forward kinematics inside a system."""

    def declare(self, system, plant):
        self._plant = plant
        return system.DeclareCacheEntry(
            description="scratch plant context",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(plant.CreateDefaultContext()),
                                         calc=lambda c, v: None),
            prerequisites_of_calc={system.nothing_ticket()})


def posed_shapes(plant, plant_context, shapes) -> list[np.ndarray]:
    """World hull points of each shape at the plant context's positions."""
    return [plant.get_body(s.body_index).EvalPoseInWorld(plant_context).multiply(s.points_B.T).T
            for s in shapes]


class ArmMaskProjector(LeafSystem):
    """The arm's pixels from proprioception and the hand-eye estimate (see the module notes).

    .. pydrake_system::

        name: ArmMaskProjector
        input_ports:
        - robot_position
        - disparity (optional)
        output_ports:
        - arm_mask

    ``robot_position`` (nq); ``disparity``: ImageDepth32F (px, <= 0 invalid), optional (no
    depth test without it); ``arm_mask``: ImageGrey8U, 255 on the arm.  With ``part="hand"``
    the same for the hand's geometry (the hand region of :class:`HandRegionEmSegmenter`).
    """

    def __init__(self, station, X_WC_estimate, K, *, stereo_fb: float | None, dilate_px: int = 3,
                 disparity_margin_px: float = 2.0, part: str = "arm"):
        super().__init__()
        self._plant = station.plant
        self._shapes = robot_shapes(station, part=part)
        self._X_WC, self._K = X_WC_estimate, tuple(float(k) for k in K)
        info = station.camera_info
        self._size = (info.width(), info.height())
        self._fb, self._dilate, self._margin = stereo_fb, int(dilate_px), float(disparity_margin_px)
        self._q = self.DeclareVectorInputPort("robot_position", self._plant.num_positions())
        self._disp = self.DeclareAbstractInputPort("disparity", Value(ImageDepth32F(*self._size)))
        self._scratch = _PlantScratch().declare(self, self._plant)
        self.DeclareAbstractOutputPort("arm_mask", lambda: Value(ImageGrey8U(*self._size)), self._calc)

    def mask(self, q, disparity=None) -> np.ndarray:
        """The arm mask (H, W) bool at joint positions ``q`` (pure: a fresh plant context)."""
        pc = self._plant.CreateDefaultContext()
        self._plant.SetPositions(pc, np.asarray(q, float))
        return self._mask(pc, disparity)

    def _mask(self, pc, disparity):
        depth = depth_image(self._plant, pc, self._shapes, self._X_WC, self._K, self._size)
        return depth_arm_mask(depth, disparity, stereo_fb=self._fb, dilate_px=self._dilate,
                              disparity_margin_px=self._margin)

    def _calc(self, context, output):
        q = self._q.Eval(context)
        image = ImageGrey8U(*self._size)
        if np.all(np.isfinite(q)):
            pc = self._scratch.Eval(context)
            self._plant.SetPositions(pc, q)
            disp = self._disp.Eval(context).data[..., 0] if self._disp.HasValue(context) else None
            image.mutable_data[..., 0] = self._mask(pc, disp).astype(np.uint8) * 255
        output.set_value(image)


def hand_mask(station, q, X_WC_estimate, K) -> np.ndarray:
    """(H, W) bool: the hand's primitives at ``q`` projected through the estimated camera."""
    plant = station.plant
    pc = plant.CreateDefaultContext()
    plant.SetPositions(pc, np.asarray(q, float))
    info = station.camera_info
    m, _ = project_shapes(posed_shapes(plant, pc, robot_shapes(station, part="hand")), X_WC_estimate, K,
                          (info.width(), info.height()))
    return m


class StereoDisparity(LeafSystem):
    """Disparity of the fixed stereo pair by ``cv2.StereoSGBM`` (the pair is rectified by construction).

    .. pydrake_system::

        name: StereoDisparity
        input_ports:
        - left_image
        - right_image
        output_ports:
        - disparity

    ``left_image``, ``right_image``: ImageRgba8U of the same size (the right camera is the
    left moved along its +x axis); ``disparity``: ImageDepth32F in px, ``-1`` where invalid
    (:func:`~av_drake.perception.stereo.compute_disparity`, left image the reference).
    """

    def __init__(self, width: int, height: int, params: SgbmParams | None = None):
        super().__init__()
        self.params = params or SgbmParams()
        self._size = (int(width), int(height))
        self._left = self.DeclareAbstractInputPort("left_image", Value(ImageRgba8U(*self._size)))
        self._right = self.DeclareAbstractInputPort("right_image", Value(ImageRgba8U(*self._size)))
        self.DeclareAbstractOutputPort("disparity", lambda: Value(ImageDepth32F(*self._size)), self._calc)

    def _calc(self, context, output):
        d = compute_disparity(self._left.Eval(context).data, self._right.Eval(context).data, self.params)
        image = ImageDepth32F(*self._size)
        image.mutable_data[..., 0] = d
        output.set_value(image)


class EmObjectFeature(LeafSystem):
    """The servo's object feature from the EM segmenter (Sec. 2.2 fed by Sec. 3).

    .. pydrake_system::

        name: EmObjectFeature
        input_ports:
        - center
        - size
        - object_present
        output_ports:
        - object_feature

    ``object_feature`` (4) = ``[u, v, sqrt(size), valid]``: the EM centre (eq. 17), the square
    root of the object's pixel mass (the servo's size unit, the square root of an area) and
    the presence flag; all zero when no object is present.
    """

    def __init__(self):
        super().__init__()
        self._c = self.DeclareVectorInputPort("center", 2)
        self._s = self.DeclareVectorInputPort("size", 1)
        self._p = self.DeclareVectorInputPort("object_present", 1)
        self.DeclareVectorOutputPort("object_feature", 4, self._calc)

    def _calc(self, context, output):
        c, s, p = self._c.Eval(context), float(self._s.Eval(context)[0]), float(self._p.Eval(context)[0])
        ok = p > 0.5 and s > 0.0 and np.all(np.isfinite(c)) and np.isfinite(s)
        output.SetFromVector(np.array([c[0], c[1], np.sqrt(s), 1.0]) if ok else np.zeros(4))


class SnapshotRecorder(LeafSystem):
    """Hands each camera frame and the segmenter's result to a callback (the snapshot keeper).

    .. pydrake_system::

        name: SnapshotRecorder
        input_ports:
        - color_image
        - label_image
        - center
        - covariance
        - object_present
        - object_mask
        - robot_position
        output_ports: []

    A periodic publish at the segmenter's period and phase (after its update at the same
    time) calls ``callback(t, frame)`` with ``frame`` a dict: ``color`` (H, W, 3) uint8,
    ``label`` (H, W) int16 (scoring only), ``center`` (2,), ``covariance`` (3,),
    ``present`` bool, ``mask`` (H, W) bool, ``q`` (nq,) the joint positions.  It has no
    state: what is kept is the callback's.
    """

    def __init__(self, width: int, height: int, period_sec: float, callback, num_positions: int = 7):
        super().__init__()
        from pydrake.systems.sensors import ImageLabel16I

        self._callback = callback
        self._color = self.DeclareAbstractInputPort("color_image", Value(ImageRgba8U(width, height)))
        self._label = self.DeclareAbstractInputPort("label_image", Value(ImageLabel16I(width, height)))
        self._center = self.DeclareVectorInputPort("center", 2)
        self._cov = self.DeclareVectorInputPort("covariance", 3)
        self._present = self.DeclareVectorInputPort("object_present", 1)
        self._mask = self.DeclareAbstractInputPort("object_mask", Value(ImageGrey8U(width, height)))
        self._q = self.DeclareVectorInputPort("robot_position", num_positions)
        self.DeclarePeriodicPublishEvent(period_sec, 0.0, self._publish)

    def _publish(self, context):
        self._callback(context.get_time(), {
            "color": self._color.Eval(context).data[..., :3].copy(),
            "label": self._label.Eval(context).data[..., 0].copy(),
            "center": np.array(self._center.Eval(context)),
            "covariance": np.array(self._cov.Eval(context)),
            "present": bool(self._present.Eval(context)[0] > 0.5),
            "mask": self._mask.Eval(context).data[..., 0] > 0,
            "q": np.array(self._q.Eval(context)),
        })


class DepthDisparity(LeafSystem):
    """The documented shortcut ``d = f B / Z`` from the left camera's depth image.

    .. pydrake_system::

        name: DepthDisparity
        input_ports:
        - depth_image
        output_ports:
        - disparity

    ``depth_image``: ImageDepth32F (m); ``disparity``: ImageDepth32F (px, -1 where invalid).
    """

    def __init__(self, width: int, height: int, focal_px: float, baseline_m: float):
        super().__init__()
        self._size, self._fb = (int(width), int(height)), (float(focal_px), float(baseline_m))
        self._depth = self.DeclareAbstractInputPort("depth_image", Value(ImageDepth32F(*self._size)))
        self.DeclareAbstractOutputPort("disparity", lambda: Value(ImageDepth32F(*self._size)), self._calc)

    def _calc(self, context, output):
        image = ImageDepth32F(*self._size)
        image.mutable_data[..., 0] = disparity_from_depth(self._depth.Eval(context).data[..., 0], *self._fb)
        output.set_value(image)


class RegionHandModel:
    """The hand colour model (eq. 11) restricted to where proprioception puts the hand.

    ``likelihood_ratio(hs_index)`` is the colour model's times ``region`` (H, W) float32 (1
    inside the hand's projected, depth-tested region, 0 outside): a grey hand and a grey
    wall or a white label share their hue and saturation, and only the arm's kinematics
    tell them apart.  Duck-types :class:`~av_drake.perception.hand_model.HandColourModel`
    for :func:`~av_drake.perception.em_segmenter.segment`.
    """

    def __init__(self, model, region):
        self.model, self.params = model, model.params
        self.region = np.asarray(region, np.float32)

    def likelihood_ratio(self, hs_index):
        return self.model.likelihood_ratio(hs_index) * self.region


class HandRegionEmSegmenter(EmSegmenter):
    """:class:`~av_drake.perception.em_segmenter.EmSegmenter` with the hand process confined
    to a region (:class:`RegionHandModel`).

    .. pydrake_system::

        name: HandRegionEmSegmenter
        input_ports:
        - color_image
        - disparity (optional)
        - arm_mask (optional)
        - hand_region (optional)
        output_ports:
        - object_present
        - center
        - covariance
        - size
        - weights
        - object_mask

    ``hand_region``: ImageGrey8U, non-zero where the hand may be (e.g. ``ArmMaskProjector``
    on the hand's geometry); unconnected: everywhere (the plain segmenter).  The other ports
    are the base class's.
    """

    def __init__(self, background, hand, params=None, *, period_sec: float = 1.0 / 30.0):
        super().__init__(background, hand, params, period_sec=period_sec)
        h, w = background.shape
        self._region = self.DeclareAbstractInputPort("hand_region", Value(ImageGrey8U(w, h)))

    def _update(self, context, state):
        if self._hand is None or not self._region.HasValue(context):
            return super()._update(context, state)
        from av_drake.perception.em_segmenter import segment

        image = self._color.Eval(context).data
        disp = self._disp.Eval(context).data[..., 0] if self._disp.HasValue(context) else None
        arm = self._arm.Eval(context).data[..., 0] > 0 if self._arm.HasValue(context) else None
        hand = RegionHandModel(self._hand, self._region.Eval(context).data[..., 0] > 0)
        previous = self._segmentation(context).estimate
        state.get_mutable_abstract_state(self._state).set_value(
            segment(image, disp, self._background, hand, previous, arm, self.params))
