"""Object image centre and size for the servo, until the EM segmenter (Sec. 3) feeds them.

The servo's ``object_feature`` input is ``[u, v, size, valid]`` with ``size`` the square
root of the object's pixel area (px).  Two stand-ins produce it:

* :class:`LabelImageFeature` reads Drake's label image (ground truth) at the camera rate:
  the centroid and area of the object's pixels (image moments).
* :class:`ProjectedObjectFeature` renders nothing: it projects the held object's true
  centre through the true camera, with ``size = f * extent / depth``.  For scans where
  only the kinematics matter (tests, fast protocol runs).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageLabel16I

from av_drake._checks import check_period
from av_drake.object_learning.plant_scratch import declare_scratch_plant_context


def label_feature(label, object_label: int) -> np.ndarray:
    """``[u, v, sqrt(area), valid]`` of the pixels of ``label`` (H, W) equal to ``object_label``.

    ``valid`` is 0 (and the rest 0) when no pixel belongs to the object.
    """
    mask = np.asarray(label).reshape(label.shape[0], label.shape[1]) == object_label
    area = int(mask.sum())
    if area == 0:
        return np.zeros(4)
    v, u = np.nonzero(mask)
    return np.array([u.mean(), v.mean(), np.sqrt(area), 1.0])


class LabelImageFeature(LeafSystem):
    """Object centre and size from the label image, sampled at the camera rate.

    .. pydrake_system::

        name: LabelImageFeature
        input_ports:
        - label_image
        output_ports:
        - object_feature

    ``object_feature`` (4) = ``[u, v, size, valid]`` (discrete state, zero-order hold).
    """

    def __init__(self, *, width: int, height: int, object_label: int, period_sec: float):
        super().__init__()
        period_sec = check_period(period_sec)
        self._label_value = int(object_label)
        self._label = self.DeclareAbstractInputPort(
            "label_image", AbstractValue.Make(ImageLabel16I(width, height)))
        state = self.DeclareDiscreteState(4)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec, 0.0, self._update)
        self.DeclareStateOutputPort("object_feature", state)

    def _update(self, context, discrete_state):
        label = self._label.Eval(context).data
        discrete_state.get_mutable_vector().SetFromVector(label_feature(label[:, :, 0], self._label_value))


class ProjectedObjectFeature(LeafSystem):
    """Object centre and size from the true kinematics and camera (no rendering).

    .. pydrake_system::

        name: ProjectedObjectFeature
        input_ports:
        - robot_position
        output_ports:
        - object_feature

    ``object_feature`` (4) = ``[u, v, f * extent / z, valid]`` of the object's centre
    ``p_W`` seen by the camera ``X_WC`` (intrinsics ``fx, fy, cx, cy``); ``extent`` is the
    geometric mean of the object's two largest bounding-box sides times ``sqrt(pi) / 2``
    (the disc of the same area).  ``valid`` is 0 when the centre leaves the image.
    """

    def __init__(self, plant, object_frame, center_in_frame, X_WC, intrinsics, *, width, height, extent):
        super().__init__()
        self._plant = plant
        self._frame = object_frame
        self._p_FO = np.asarray(center_in_frame, float)
        self._R_CW = X_WC.rotation().inverse().matrix()
        self._p_WC = X_WC.translation().copy()
        self._K = np.asarray(intrinsics, float)
        self._size = (width, height)
        self._extent = float(extent)
        self._q = self.DeclareVectorInputPort("robot_position", plant.num_positions())
        self._plant_context = declare_scratch_plant_context(self, plant)
        self.DeclareVectorOutputPort("object_feature", 4, self._calc)

    def _calc(self, context, output):
        q = self._q.Eval(context)
        if not np.all(np.isfinite(q)):
            output.SetFromVector(np.zeros(4))
            return
        pc = self._plant_context.Eval(context)
        self._plant.SetPositions(pc, q)
        p_C = self._R_CW @ (self._frame.CalcPoseInWorld(pc) @ self._p_FO - self._p_WC)
        fx, fy, cx, cy = self._K
        if p_C[2] <= 1e-3:
            output.SetFromVector(np.zeros(4))
            return
        u, v = fx * p_C[0] / p_C[2] + cx, fy * p_C[1] / p_C[2] + cy
        inside = 0 <= u < self._size[0] and 0 <= v < self._size[1]
        output.SetFromVector(np.array([u, v, fx * self._extent / p_C[2], 1.0]) if inside else np.zeros(4))
