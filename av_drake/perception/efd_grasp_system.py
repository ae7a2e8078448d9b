"""EfdGraspScorer: the LeafSystem face of the silhouette -> EFD -> grasp pipeline."""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F

from av_drake.perception.efd_grasp import (
    EfdGraspParams,
    Grasp,
    GraspStatus,
    invalid_grasp,
    metres_to_pixels,
    synthesize_grasp,
)
from av_drake.perception.silhouette import SilhouetteParams, depth_silhouette, intrinsic_matrix
from av_drake._checks import is_integer, is_real, plain_numbers

__all__ = ["EfdGraspScorerParams", "EfdGraspScorer", "FingerClearance", "clearance_filter", "score_depth_image",
           "grasp_in_world"]


@dataclass(frozen=True)
class FingerClearance:
    """The gripper's finger geometry for the approach-clearance check (m).

    A grasp puts the gripper's grasp centre G at the middle of the two back-projected
    contacts, its z axis along the camera's optical axis (the approach), x along the closing
    direction.  The finger tips are ``reach`` beyond G along z, each finger ``thickness``
    thick (along x) and ``2 half_width`` wide (along y); during the approach the fingers are
    open to the contacts' distance plus ``pregrasp_margin`` (at most ``max_opening``).  The
    lowest point of the two tips must stay ``clearance`` above the support plane; G may be
    backed off along the approach axis by at most ``max_backoff`` to get there (the fingers
    then hold the contacts' sides that much nearer their tips), otherwise the grasp is rejected.
    ``shortfall_scale``: a rejected pair's tips missing the clearance height by this much
    (after the largest backoff) count as fully infeasible in the graded invalid quality
    (``EfdGraspParams.infeasibility_weight``).

    ``pad_tolerance``: the finger pads are flat, ``2 half_width`` wide across the closing
    line, not points. A contact in a notch narrower than the pad (the waist under a spray
    bottle's head, a glass stem just below its bowl) is not where the pad touches: the
    silhouette beside it, within the pad's width, stands out towards the finger, and the pad
    closes on those flanks, whose normals push the object out of the grip. A pair whose
    silhouette stands out more than ``pad_tolerance`` beyond either contact's tangent line, over
    the pad's width and the finger's closing stroke, is rejected (``None``: no pad check).
    """

    clearance: float = 0.008
    reach: float = 0.02
    half_width: float = 0.011
    thickness: float = 0.01
    pregrasp_margin: float = 0.03
    max_opening: float = 0.116
    max_backoff: float = 0.015
    shortfall_scale: float = 0.03
    pad_tolerance: float | None = 0.003

    def __post_init__(self):
        plain_numbers(self)
        for name in ("clearance", "reach", "half_width", "thickness", "pregrasp_margin", "max_opening",
                     "max_backoff"):
            v = getattr(self, name)
            if not (is_real(v) and np.isfinite(v) and v >= 0.0):
                raise ValueError(f"FingerClearance.{name} must be finite and >= 0, got {v!r}")
        if not (is_real(self.shortfall_scale) and np.isfinite(self.shortfall_scale)
                and self.shortfall_scale > 0.0):
            raise ValueError(f"FingerClearance.shortfall_scale must be finite and > 0, got {self.shortfall_scale!r}")
        if self.pad_tolerance is not None and not (
                is_real(self.pad_tolerance) and np.isfinite(self.pad_tolerance)
                and self.pad_tolerance >= 0.0):
            raise ValueError(
                f"FingerClearance.pad_tolerance must be None or finite and >= 0, got {self.pad_tolerance!r}")

    def opening(self, width):
        """Approach opening (m) for contacts ``width`` apart (array_like)."""
        return np.minimum(np.asarray(width, float) + self.pregrasp_margin, self.max_opening)

    def lowest_tip_z(self, center_W, x_W, z_W, width):
        """World z of the lowest finger-tip corner for grasp centres ``center_W`` (K, 3),
        unit closing directions ``x_W`` (K, 3), approach axis ``z_W`` (3,), widths (K,)."""
        center_W, x_W = np.atleast_2d(center_W), np.atleast_2d(x_W)
        z_W = np.asarray(z_W, float)
        y_W = np.cross(z_W[None, :], x_W)
        half_open = 0.5 * self.opening(width) + self.thickness
        return (center_W[:, 2] + self.reach * z_W[2] - np.abs(x_W[:, 2]) * half_open
                - np.abs(y_W[:, 2]) * self.half_width)

    def backoff(self, lowest_z, z_W, support_z: float):
        """Distance (m, >= 0) to back G off along the approach ``z_W`` so the lowest tip at
        ``lowest_z`` (array_like) clears the support plane; inf if backing off cannot."""
        need = support_z + self.clearance - np.asarray(lowest_z, float)
        up = -float(np.asarray(z_W, float)[2])  # height gained per metre backed off
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(need <= 0.0, 0.0, need / up if up > 1e-9 else np.inf)
        return s


def clearance_filter(depth, camera_info, X_WC, support_z: float, fingers: FingerClearance,
                     inset_px: float = 3.0, mask=None, max_width_m: float | None = None,
                     min_width_m: float | None = None):
    """A ``pair_filter`` for :func:`~av_drake.perception.efd_grasp.best_grasp`: contact pairs
    whose finger tips stay above the support plane (see :class:`FingerClearance`).

    Each contact is moved ``inset_px`` inwards along the closing line and back-projected with
    the depth image, exactly as :func:`grasp_in_world` does for the chosen grasp; a pair whose
    moved contacts have no valid depth (or, with ``mask``, fall outside the silhouette) is
    rejected, so every grasp the filter passes can be lifted to the world.  With
    ``max_width_m`` (``min_width_m``) a pair whose back-projected contacts lie farther apart
    (nearer together) than that is rejected too: the scorer's pixel limits use the
    silhouette's median depth, and a box's side seen obliquely can be wider, a glass's stem
    in front of its bowl narrower, in the world than in that estimate.  With
    ``fingers.pad_tolerance``, a pair is rejected where the contour stands out more than that
    beyond a contact's tangent line within the flat pad's width (a notch narrower than the
    pad: the pad closes on its flanks; :class:`FingerClearance`).  The filter's
    ``shortfall(points, normals, i, j)`` attribute gives, per pair, how far it is from being
    kept: the larger of the tips' miss of the clearance height after the largest backoff (in
    ``fingers.shortfall_scale``) and the relative excess of its world width over
    ``max_width_m`` or below ``min_width_m`` and the pad's excess protrusion per
    ``fingers.half_width`` (0 for a pair the filter keeps, inf without depth): the graded
    invalid quality's measure.
    """
    d = np.asarray(depth, dtype=float).reshape(np.shape(depth)[:2])
    K = intrinsic_matrix(camera_info)
    T = X_WC.GetAsMatrix4() if hasattr(X_WC, "GetAsMatrix4") else np.asarray(X_WC, float)
    R, t = T[:3, :3], T[:3, 3]
    h, w = d.shape
    inside = None if mask is None else np.asarray(mask, bool)

    def lift(uv):
        cols = np.clip(np.round(uv[:, 0]).astype(int), 0, w - 1)
        rows = np.clip(np.round(uv[:, 1]).astype(int), 0, h - 1)
        z = d[rows, cols]
        ok = np.isfinite(z) & (z > 0.0)
        if inside is not None:
            ok &= inside[rows, cols]
        z = np.where(ok, z, 0.0)
        p_C = np.column_stack([(uv[:, 0] - K[0, 2]) / K[0, 0] * z, (uv[:, 1] - K[1, 2]) / K[1, 1] * z, z])
        return p_C @ R.T + t, ok

    def tips(points, i, j):
        du = points[j] - points[i]
        u = du / np.maximum(np.linalg.norm(du, axis=1, keepdims=True), 1e-12)
        p_i, ok_i = lift(points[i] + inset_px * u)
        p_j, ok_j = lift(points[j] - inset_px * u)
        x_W = np.column_stack([u, np.zeros(len(u))]) @ R.T
        width = np.linalg.norm(p_j - p_i, axis=1)
        return ok_i & ok_j, fingers.lowest_tip_z(0.5 * (p_i + p_j), x_W, R[:, 2], width), width

    focal = 0.5 * (K[0, 0] + K[1, 1])

    def pad_protrusion(points, normals, i, j):
        # Per pair (m): the larger of its two contacts' protrusions. A contact's protrusion is
        # how far the contour stands out beyond its tangent line (along its outward normal,
        # towards the finger) within the pad's half-width along the tangent and the finger's
        # stroke (from the open pad to the contact): 0 on a convex or straight stretch of
        # the contour, > 0 in a notch narrower than the pad, inf without depth at the contact.
        # Measured per contact, the pad taken across the contact's normal rather than across
        # the pair's closing line (they differ by less than the friction cone's half-angle).
        if normals is None:
            raise ValueError("clearance_filter: the pad check (FingerClearance.pad_tolerance) needs the contour's "
                             "normals, got None")
        P, N = np.asarray(points, float), np.asarray(normals, float)
        n_c = N / np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)
        p_W, ok = lift(P - inset_px * n_c)  # inside the silhouette, as tips() lifts a contact
        z = np.where(ok, (p_W - t) @ R[:, 2], 1.0)
        rel = P[None, :, :] - P[:, None, :]  # (n, n, 2): contour point minus contact
        beyond = np.einsum("cnd,cd->cn", rel, n_c)
        along = np.abs(rel[..., 0] * -n_c[:, None, 1] + rel[..., 1] * n_c[:, None, 0])
        stroke_px = (0.5 * fingers.pregrasp_margin + fingers.thickness) * focal / z
        band = (along <= (fingers.half_width * focal / z)[:, None]) & (beyond <= stroke_px[:, None])
        stand = np.maximum(np.max(np.where(band, beyond, 0.0), axis=1), 0.0)
        per_contact = np.where(ok, stand * z / focal, np.inf)
        return np.maximum(per_contact[np.asarray(i)], per_contact[np.asarray(j)])

    def keep(points, normals, i, j):
        ok, low, width = tips(points, i, j)
        ok = ok & (fingers.backoff(low, R[:, 2], support_z) <= fingers.max_backoff)
        if fingers.pad_tolerance is not None:
            ok = ok & (pad_protrusion(points, normals, i, j) <= fingers.pad_tolerance)
        if max_width_m is not None:
            ok = ok & (width <= max_width_m)
        return ok if min_width_m is None else ok & (width >= min_width_m)

    def shortfall(points, normals, i, j):
        # The worst of: how far (in units of shortfall_scale) the tips stay below the
        # clearance height once G has backed off by max_backoff; how much (relative) too wide
        # or too narrow the pair is in the world; how far (per pad half-width) the contour
        # stands out beyond pad_tolerance. Each is 0 exactly where keep() passes that test;
        # inf where a contact has no depth.
        ok, low, width = tips(points, i, j)
        up = max(-float(R[2, 2]), 0.0)
        miss = np.maximum(support_z + fingers.clearance - (low + up * fingers.max_backoff), 0.0) / fingers.shortfall_scale
        if max_width_m is not None:
            miss = np.maximum(miss, (width - max_width_m) / max_width_m)
        if min_width_m is not None and min_width_m > 0.0:
            miss = np.maximum(miss, (min_width_m - width) / min_width_m)
        if fingers.pad_tolerance is not None and fingers.half_width > 0.0:
            excess = np.maximum(pad_protrusion(points, normals, i, j) - fingers.pad_tolerance, 0.0)
            miss = np.maximum(miss, excess / fingers.half_width)
        return np.where(ok, miss, np.inf)

    keep.shortfall = shortfall
    return keep


@dataclass(frozen=True)
class EfdGraspScorerParams:
    """Parameters of :class:`EfdGraspScorer`.

    Attributes
    ----------
    rate_hz : float
        Rate of the periodic grasp update (the paper's loop runs at 7-10 Hz).
    grasp : EfdGraspParams
        Grasp search parameters; ``grasp.invalid_quality`` is the ``f_g`` of an invalid frame.
    silhouette : SilhouetteParams
        Depth segmentation parameters (set ``table_height`` to the plane the object stands on).
    max_opening_m : float or None
        Gripper maximum opening in metres; converted every frame to pixels at the median depth
        of the silhouette, replacing ``grasp.max_width_px``.  None keeps ``grasp.max_width_px``.
    min_opening_m : float or None
        The narrowest grasp (m) the fingers hold steadily, converted like ``max_opening_m``
        (replacing ``grasp.min_width_px`` when larger).  None keeps ``grasp.min_width_px``.
    fingers : FingerClearance or None
        With a FingerClearance, a grasp whose finger tips would come below the support plane
        (``silhouette.table_height``) plus its clearance is never chosen (status
        ``no_clearance`` if no pair is left), nor one whose back-projected contacts lie
        farther apart than ``max_opening_m`` or nearer than ``min_opening_m``.  None: no check.
    """

    rate_hz: float = 7.0
    grasp: EfdGraspParams = field(default_factory=EfdGraspParams)
    silhouette: SilhouetteParams = field(default_factory=SilhouetteParams)
    max_opening_m: float | None = None
    min_opening_m: float | None = None
    fingers: FingerClearance | None = None

    def __post_init__(self):
        plain_numbers(self)
        if not isinstance(self.grasp, EfdGraspParams):
            raise ValueError(f"grasp must be an EfdGraspParams, got {self.grasp!r}")
        if not isinstance(self.silhouette, SilhouetteParams):
            raise ValueError(f"silhouette must be a SilhouetteParams, got {self.silhouette!r}")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            raise ValueError(f"rate_hz must be finite and > 0, got {self.rate_hz!r}")
        if self.max_opening_m is not None and not (
            np.isfinite(self.max_opening_m) and self.max_opening_m > 0.0
        ):
            raise ValueError(f"max_opening_m must be None or > 0, got {self.max_opening_m!r}")
        if self.min_opening_m is not None and not (
            np.isfinite(self.min_opening_m) and self.min_opening_m >= 0.0
            and (self.max_opening_m is None or self.min_opening_m < self.max_opening_m)
        ):
            raise ValueError(f"min_opening_m must be None or in [0, max_opening_m), got {self.min_opening_m!r}")
        if self.fingers is not None and not isinstance(self.fingers, FingerClearance):
            raise ValueError(f"fingers must be None or a FingerClearance, got {self.fingers!r}")


def score_depth_image(depth, camera_info, X_WC, params: EfdGraspScorerParams) -> Grasp:
    """Grasp from one depth frame: silhouette, EFD contour, force-closure search.

    Parameters
    ----------
    depth : (H, W) or (H, W, 1) float array (m).
    camera_info : CameraInfo, a 3x3 K or (width, height, fov_y).
    X_WC : RigidTransform or (4, 4) array.
    params : EfdGraspScorerParams

    Returns
    -------
    Grasp (invalid with a status for empty / border / tiny silhouettes).
    """
    d = np.asarray(depth, dtype=np.float32).reshape(np.shape(depth)[:2])
    mask = depth_silhouette(d, camera_info, X_WC, params.silhouette)
    overrides = {}
    if params.max_opening_m is not None and mask.any():
        K = intrinsic_matrix(camera_info)
        focal = 0.5 * (K[0, 0] + K[1, 1])
        width_px = metres_to_pixels(params.max_opening_m, float(np.median(d[mask])), focal)
        overrides["max_width_px"] = max(width_px, params.grasp.min_width_px + 1e-6)
    if params.min_opening_m is not None and mask.any():
        K = intrinsic_matrix(camera_info)
        focal = 0.5 * (K[0, 0] + K[1, 1])
        min_px = params.min_opening_m * focal / float(np.median(d[mask]))
        min_px = max(min_px, params.grasp.min_width_px)
        if "max_width_px" in overrides:
            min_px = min(min_px, overrides["max_width_px"] - 1e-6)
        overrides["min_width_px"] = min_px
    pair_filter = None
    if params.fingers is not None:
        pair_filter = clearance_filter(d, camera_info, X_WC, params.silhouette.table_height, params.fingers,
                                       mask=mask, max_width_m=params.max_opening_m,
                                       min_width_m=params.min_opening_m)
    return synthesize_grasp(mask, params.grasp, pair_filter=pair_filter, **overrides)


def grasp_in_world(grasp: Grasp, depth, camera_info, X_WC, inset_px: float = 3.0):
    """Lift an image grasp to the world with the depth image it was computed from.

    Each contact is moved ``inset_px`` pixels inwards along the closing line (the contour
    pixel itself may see the table behind the object edge) and back-projected with its depth.

    Parameters
    ----------
    grasp : Grasp, valid.
    depth : (H, W) or (H, W, 1) float array (m).
    camera_info : CameraInfo, a 3x3 K or (width, height, fov_y).
    X_WC : RigidTransform or (4, 4) array.
    inset_px : float, >= 0.

    Returns
    -------
    p_W : (2, 3) float ndarray
        World points at the two contacts (on the visible surface).
    closing_W : (3,) float ndarray
        Unit closing direction in the world: the image direction ``(du, dv)`` is the camera
        frame direction ``(du, dv, 0)`` (+x_C right, +y_C down), rotated by ``X_WC``.

    Raises
    ------
    ValueError
        Invalid grasp, negative inset, or no finite positive depth at a contact.
    """
    if not grasp.valid:
        raise ValueError(f"grasp_in_world needs a valid grasp, got status {grasp.status!r}")
    if not (np.isfinite(inset_px) and inset_px >= 0.0):
        raise ValueError(f"inset_px must be finite and >= 0, got {inset_px!r}")
    d = np.asarray(depth, dtype=float).reshape(np.shape(depth)[:2])
    K = intrinsic_matrix(camera_info)
    T = X_WC.GetAsMatrix4() if hasattr(X_WC, "GetAsMatrix4") else np.asarray(X_WC, float)
    uv = grasp.points + np.array([1.0, -1.0])[:, None] * inset_px * grasp.direction
    h, w = d.shape
    cols = np.clip(np.round(uv[:, 0]).astype(int), 0, w - 1)
    rows = np.clip(np.round(uv[:, 1]).astype(int), 0, h - 1)
    z = d[rows, cols]
    if not np.all(np.isfinite(z) & (z > 0.0)):
        raise ValueError(f"no valid depth at the grasp contacts (pixels {uv.round(1).tolist()})")
    p_C = np.column_stack(
        [(uv[:, 0] - K[0, 2]) / K[0, 0] * z, (uv[:, 1] - K[1, 2]) / K[1, 1] * z, z]
    )
    p_W = p_C @ T[:3, :3].T + T[:3, 3]
    closing_W = T[:3, :3] @ np.array([grasp.direction[0], grasp.direction[1], 0.0])
    return p_W, closing_W


class EfdGraspScorer(LeafSystem):
    """Grasp quality of the object seen by the eye-in-hand depth camera.

    .. pydrake_system::

        name: EfdGraspScorer
        input_ports:
        - depth_image
        - X_WC
        output_ports:
        - f_g
        - grasp
        - valid

    ``depth_image`` is an ``ImageDepth32F`` (e.g. ``RgbdSensor.depth_image_32F_output_port()``),
    ``X_WC`` an abstract ``RigidTransform`` (e.g. ``RgbdSensor.body_pose_in_world_output_port()``
    composed with the sensor offset, or the camera pose itself).  Every ``1 / rate_hz`` seconds,
    starting at t = 0, the system segments the depth image, fits the EFD contour and searches
    the grasp; the resulting :class:`Grasp` is the system's abstract state.  Outputs read that
    state: ``f_g`` (1) its quality, ``grasp`` the Grasp itself, ``valid`` (1) 1.0 or 0.0.

    Before the first update, and for an empty silhouette, a silhouette touching the image
    border, too few contour points or no force-closure pair, ``f_g`` is
    ``params.grasp.invalid_quality`` (finite, default -1) and ``valid`` is 0; no exception is
    raised and no output is ever NaN.
    """

    def __init__(self, *, camera_info, params: EfdGraspScorerParams | None = None):
        """Build the scorer for a camera of ``camera_info`` (CameraInfo or (width, height,
        fov_y)); the depth image must have that size."""
        super().__init__()
        if isinstance(camera_info, CameraInfo):
            info = camera_info
        else:
            if np.shape(camera_info) != (3,):
                raise ValueError(
                    "camera_info must be a CameraInfo or (width, height, fov_y), "
                    f"got {camera_info!r}"
                )
            width, height, fov_y = camera_info
            intrinsic_matrix((width, height, fov_y))  # validates the three numbers
            if not all(is_integer(v) or (is_real(v) and float(v).is_integer()) for v in (width, height)):
                raise ValueError(f"camera_info width and height must be whole pixels, got {width!r} x {height!r}")
            info = CameraInfo(int(width), int(height), float(fov_y))
        if not isinstance(params, (EfdGraspScorerParams, type(None))):
            raise ValueError(f"params must be an EfdGraspScorerParams or None, got {type(params).__name__}")
        self._camera_info = info
        self._params = EfdGraspScorerParams() if params is None else params

        self._depth_image = self.DeclareAbstractInputPort(
            name="depth_image",
            model_value=AbstractValue.Make(ImageDepth32F(info.width(), info.height())),
        )
        self._X_WC = self.DeclareAbstractInputPort(
            name="X_WC", model_value=AbstractValue.Make(RigidTransform())
        )
        initial = invalid_grasp(GraspStatus.NOT_COMPUTED, self._params.grasp.invalid_quality)
        self._grasp_state = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=1.0 / self._params.rate_hz, offset_sec=0.0, update=self._update
        )
        self.DeclareVectorOutputPort(
            name="f_g", size=1, calc=self._calc_f_g, prerequisites_of_calc={self.all_state_ticket()}
        )
        self.DeclareAbstractOutputPort(
            name="grasp",
            alloc=lambda: AbstractValue.Make(initial),
            calc=self._calc_grasp,
            prerequisites_of_calc={self.all_state_ticket()},
        )
        self.DeclareVectorOutputPort(
            name="valid",
            size=1,
            calc=self._calc_valid,
            prerequisites_of_calc={self.all_state_ticket()},
        )

    @property
    def params(self) -> EfdGraspScorerParams:
        """The parameters the system was built with."""
        return self._params

    def _grasp(self, context) -> Grasp:
        """The Grasp stored in the Context."""
        return context.get_abstract_state(self._grasp_state).get_value()

    def _update(self, context, state):
        """Periodic update: recompute the grasp from the current inputs."""
        image = self._depth_image.Eval(context)
        expected = (self._camera_info.width(), self._camera_info.height())
        if (image.width(), image.height()) != expected:
            raise ValueError(f"EfdGraspScorer: depth_image is {image.width()} x {image.height()} px, but the "
                             f"scorer was built for a {expected[0]} x {expected[1]} camera (camera_info)")
        X_WC = self._X_WC.Eval(context)
        grasp = score_depth_image(image.data, self._camera_info, X_WC, self._params)
        state.get_mutable_abstract_state(self._grasp_state).set_value(grasp)
        return EventStatus.Succeeded()

    def _calc_f_g(self, context, output):
        """f_g = quality of the stored grasp."""
        output.SetAtIndex(0, self._grasp(context).quality)

    def _calc_grasp(self, context, output):
        """The stored Grasp."""
        output.set_value(self._grasp(context))

    def _calc_valid(self, context, output):
        """1.0 for a valid stored grasp, else 0.0."""
        output.SetAtIndex(0, 1.0 if self._grasp(context).valid else 0.0)
