"""The systems that put the EM segmenter (Sec. 3) into the observation loop of the iiwa.

::

    camera.color_image, camera_right.color_image -> StereoDisparity -> disparity    (cv2.StereoSGBM)
    iiwa.position, disparity -> ArmMaskProjector(hand-eye X_WC) -> arm_mask
    camera.color_image, disparity, arm_mask -> EmSegmenter -> center, size, object_present
    center, size, object_present -> EmObjectFeature -> object_feature -> ImageJacobianServo

The arm's pixels are found from proprioception as in the paper: the arm's own geometry
(its primitives from the robot model, posed by forward kinematics) seen through the
*estimated* camera (the hand-eye result), never Drake's label image
(:mod:`~av_drake.object_learning.robot_geometry`: a per-pixel ray cast of the primitives).
Masking the arm would also blank the parts of the object that are *in front of* it; the
measured disparity tells those apart: a pixel stays in the mask only where the disparity is
invalid or not larger than the arm's own disparity ``f B / z_arm`` plus ``disparity_margin_px``.

The hand (the bodies welded to the object mount, up to the first moving joint) is not part
of the arm mask: which of its parts are visible depends on the object, so the segmenter's
hand colour model (eq. 11) explains it.  :func:`hand_mask` projects it for learning that model.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.systems.framework import LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageDepth32F, ImageGrey8U, ImageRgba8U

from av_drake.object_learning.plant_scratch import declare_scratch_plant_context
from av_drake.object_learning.robot_geometry import (
    check_front_trim, depth_arm_mask, depth_image, posed_shapes, project_shapes, robot_shapes)
from av_drake.perception.em_segmenter import EmSegmenter
from av_drake.perception.stereo import SgbmParams, disparity_from_depth, disparity_pair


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

    ``attribute_holes`` (:func:`~av_drake.object_learning.robot_geometry.depth_arm_mask`):
    None means True for the arm and False for the hand.  The arm mask removes its pixels
    from EM outright, so a plain face of the object before the arm (no disparity) must
    be told apart by its border; the hand region only allows the hand process, whose
    colour model (eq. 11) then decides, and the hand holds the object: a plain finger face
    beside it is bordered by the object's nearer surface, and the border vote would take
    the finger out of the region and give it to the object.  ``front_trim_px``: see
    ``depth_arm_mask`` (the learning pipeline sets half the stereo matcher's block).
    """

    def __init__(self, station, X_WC_estimate, K, *, stereo_fb: float | None, dilate_px: int = 3,
                 disparity_margin_px: float = 2.0, part: str = "arm", attribute_holes: bool | None = None,
                 front_trim_px: int = 0):
        super().__init__()
        self._plant = station.plant
        self._shapes = robot_shapes(station, part=part)
        self._X_WC, self._K = X_WC_estimate, tuple(float(k) for k in K)
        info = station.camera_info
        self._size = (info.width(), info.height())
        self._fb, self._dilate, self._margin = stereo_fb, int(dilate_px), float(disparity_margin_px)
        self._holes = (part == "arm") if attribute_holes is None else bool(attribute_holes)
        self._trim = check_front_trim(front_trim_px)  # at build time, not at the first frame
        self._q = self.DeclareVectorInputPort("robot_position", self._plant.num_positions())
        self._disp = self.DeclareAbstractInputPort("disparity", Value(ImageDepth32F(*self._size)))
        self._scratch = declare_scratch_plant_context(self, self._plant)
        self.DeclareAbstractOutputPort("arm_mask", lambda: Value(ImageGrey8U(*self._size)), self._calc)

    def mask(self, q, disparity=None) -> np.ndarray:
        """The arm mask (H, W) bool at joint positions ``q`` (pure: a fresh plant context)."""
        pc = self._plant.CreateDefaultContext()
        self._plant.SetPositions(pc, np.asarray(q, float))
        return self._mask(pc, disparity)

    def _mask(self, pc, disparity):
        depth = depth_image(self._plant, pc, self._shapes, self._X_WC, self._K, self._size)
        return depth_arm_mask(depth, disparity, stereo_fb=self._fb, dilate_px=self._dilate,
                              disparity_margin_px=self._margin, attribute_holes=self._holes,
                              front_trim_px=self._trim)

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
    return project_shapes(posed_shapes(plant, pc, robot_shapes(station, part="hand")), X_WC_estimate, K,
                          (info.width(), info.height()))


class StereoDisparity(LeafSystem):
    """Disparity of the fixed stereo pair by ``cv2.StereoSGBM`` (the pair is rectified by construction).

    .. pydrake_system::

        name: StereoDisparity
        input_ports:
        - left_image
        - right_image
        output_ports:
        - disparity
        - disparity_raw

    ``left_image``, ``right_image``: ImageRgba8U of the same size (the right camera is the
    left moved along its +x axis); ``disparity``: ImageDepth32F in px, ``-1`` where invalid
    (:func:`~av_drake.perception.stereo.compute_disparity`, left image the reference,
    cross-checked if ``params.cross_check_px`` is set); ``disparity_raw``: the left pass
    before the cross check (the arm mask's depth test: the check also drops object pixels
    on little texture, which would then stay under the arm mask).  One match per frame
    serves both ports (a cache entry).
    """

    def __init__(self, width: int, height: int, params: SgbmParams | None = None):
        super().__init__()
        self.params = params or SgbmParams()
        self._size = (int(width), int(height))
        self._left = self.DeclareAbstractInputPort("left_image", Value(ImageRgba8U(*self._size)))
        self._right = self.DeclareAbstractInputPort("right_image", Value(ImageRgba8U(*self._size)))
        self._pair = self.DeclareCacheEntry(
            description="disparity pair",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make((None, None)), calc=self._calc_pair),
            prerequisites_of_calc={self.input_port_ticket(self._left.get_index()),
                                   self.input_port_ticket(self._right.get_index())})
        self.DeclareAbstractOutputPort("disparity", lambda: Value(ImageDepth32F(*self._size)), self._output(1))
        self.DeclareAbstractOutputPort("disparity_raw", lambda: Value(ImageDepth32F(*self._size)), self._output(0))

    def _calc_pair(self, context, value):
        value.set_value(disparity_pair(self._left.Eval(context).data, self._right.Eval(context).data, self.params))

    def _output(self, which: int):
        def calc(context, output):
            image = ImageDepth32F(*self._size)
            image.mutable_data[..., 0] = self._pair.Eval(context)[which]
            output.set_value(image)

        return calc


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
