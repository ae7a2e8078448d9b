"""EM segmentation of a manipulated object (Ude et al. 2008, Sec. 3, eqs. 12-19, Fig. 4).

Every pixel is explained by one of four processes (eq. 13): the background ``b`` (per-pixel
colour and disparity, eqs. 9-10, :mod:`~av_drake.perception.background_model`), the hand
``h`` (a colour mixture, eq. 11, :mod:`~av_drake.perception.hand_model`), the object ``o``
(a Gaussian in image position, eq. 12, with mean ``ubar`` and covariance ``Sigma``) and the
outlier ``t`` (constant).  EM maximises eq. 14: the E-step gives each pixel's process
posteriors (eq. 16), the M-step the object's mean and covariance (eqs. 17-18) and the
mixture weights (eq. 19).  All likelihoods are ratios to the outlier density (see the
background module's notes), so the outlier's is 1 and the object's is ``n N(u; ubar, Sigma)``
with ``n`` the number of pixels used.

* The background and hand likelihoods do not change during EM and are computed once per
  frame (:func:`prepare_frame`, the paper's trick for video rate); an iteration is a few
  vectorised passes over the pixels.
* The first frame starts at the image centre with a large extent (``initial_std_fraction``
  of the image size), later frames from the previous frame's estimate.
* Eqs. 17-18 and Fig. 4's caption print ``P(u | Theta_b)``; the object's mean, covariance
  and mask are of course computed from the *object* posterior ``P(u | Theta_o)``.
* Pixels of the arm (``arm_mask``, e.g. the arm geometry projected with the estimated
  camera) are left out of every sum, as the paper does with proprioception.
* The hand's likelihood is spread to its neighbours (a grey dilation by ``hand_spread_px``):
  the smoothing mixes the hand's border pixels with what lies behind, neither the hand's
  nor the background's model explains them, and left alone they go to the nearby object
  and pull its centre toward the hand (by 5-6 px without the spread, in the tests' scene
  of a 60 x 32 px ellipse beside a 32 px hand, smoothed by 1 to 3 px).  It also takes the
  object's own pixels along a finger in front of it; with ``hand_border_px = k`` (not in the
  paper; the learning pipeline sets 1) the mask grows by up to ``k`` steps into the pixels
  the object would win with the unspread hand likelihood.  Only the mask changes.
* The object mask (Fig. 4, right) is the largest 8-connected component of
  ``P(u | Theta_o) > mask_threshold`` after a morphological close (OpenCV).  With
  ``fill_holes`` (not in the paper; the learning pipeline sets it) its holes are filled too:
  pixels left out under the arm mask, or taken by the hand process, inside the object's
  outline belong to the object's silhouette.

No object
---------
When the object's mass ``sum_u P(u | Theta_o)`` or its mask's largest component has fewer
than ``min_object_pixels`` pixels, the estimate says ``present = False`` with ``size = 0``,
the initial centre and covariance and an empty mask (never NaN), and the next frame starts
again from the image centre with the large extent.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageGrey8U, ImageRgba8U

from av_drake._checks import check_period, is_real
from av_drake.perception.background_model import BackgroundModel, chroma_planes
from av_drake.perception.em_params import EmParams
from av_drake.perception.hand_model import HandColourModel
from av_drake.perception.mask_boundary import refine_boundary

PROCESSES = ("background", "hand", "object", "outlier")  # order of the weight vectors


@dataclass(frozen=True)
class ObjectEstimate:
    """The object process after EM.

    Attributes
    ----------
    center : (2,) float
        ``ubar`` (eq. 17) as (column, row) pixel coordinates.
    covariance : (2, 2) float
        ``Sigma`` (eq. 18) in the same coordinates (px^2).
    weights : (4,) float
        ``(w_b, w_h, w_o, w_t)`` (eq. 19).
    size : float
        Object pixel mass ``sum_u P(u | Theta_o) = n w_o`` (0 when not present).
    present : bool, iterations : int
    """

    center: np.ndarray
    covariance: np.ndarray
    weights: np.ndarray
    size: float
    present: bool
    iterations: int = 0

    @property
    def covariance3(self) -> np.ndarray:
        """``(Sigma_uu, Sigma_uv, Sigma_vv)``."""
        c = self.covariance
        return np.array([c[0, 0], c[0, 1], c[1, 1]])


@dataclass(frozen=True)
class Segmentation:
    """One frame's result: the estimate, the object mask (H, W) bool and ``P(u | Theta_o)`` (H, W)."""

    estimate: ObjectEstimate
    object_mask: np.ndarray
    posterior: np.ndarray


@dataclass(frozen=True)
class FrameLikelihoods:
    """Per-frame constants of EM over the n used pixels.

    ``x, y`` (n,) float32 pixel coordinates; ``background``, ``hand`` (n,) float32 likelihood
    ratios (``hand`` is None without a hand model; ``hand_raw`` the hand's before the spread, kept only
    for ``hand_border_px`` and when there is a spread, else None); ``basis`` (n, 5) float64 of
    ``(x, y, x^2, xy, y^2)`` for the moments; ``used`` (H, W) bool or None (all pixels).
    """

    shape: tuple
    x: np.ndarray
    y: np.ndarray
    basis: np.ndarray
    background: np.ndarray
    hand: np.ndarray | None
    used: np.ndarray | None
    hand_raw: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.x.shape[0])


@lru_cache(maxsize=4)
def _pixel_grid(h: int, w: int):
    """Flattened pixel coordinates (float32) and their moment basis (float64) of an h x w image."""
    yy, xx = np.mgrid[0:h, 0:w]
    x, y = xx.ravel().astype(np.float64), yy.ravel().astype(np.float64)
    basis = np.stack([x, y, x * x, x * y, y * y], axis=1)
    return x.astype(np.float32), y.astype(np.float32), basis


def initial_estimate(shape, params: EmParams, has_hand: bool = True) -> ObjectEstimate:
    """Image centre with a large extent (Sec. 3), the initial weights, not present."""
    h, w = shape
    f = params.initial_std_fraction
    weights = np.asarray(params.initial_weights, float).copy()
    if not has_hand:
        weights[1] = 0.0
    return ObjectEstimate(
        center=np.array([(w - 1) / 2.0, (h - 1) / 2.0]),
        covariance=np.diag([(f * w) ** 2, (f * h) ** 2]),
        weights=weights / weights.sum(),
        size=0.0,
        present=False,
    )


def prepare_frame(image, disparity, background: BackgroundModel, hand: HandColourModel | None,
                  arm_mask=None, hand_spread_px: int | None = None, keep_unspread: bool = False) -> FrameLikelihoods:
    """Background (eq. 10) and hand (eq. 11) likelihood ratios of a frame, once per frame.

    Parameters
    ----------
    image : (H, W, 3|4) uint8 RGB(A)
    disparity : (H, W) float or None (px; <= 0 invalid)
    background : BackgroundModel of the same H x W
    hand : HandColourModel or None
    arm_mask : (H, W) bool or None
        True for pixels to leave out (the arm).
    hand_spread_px : int or None
        See :class:`EmParams`.
    keep_unspread : bool
        Also keep the hand's likelihood before the spread (``hand_raw``, for ``hand_border_px``).
    """
    blur = background.params.blur_sigma
    if hand is not None and hand.params.blur_sigma != blur:
        raise ValueError(f"hand model smoothed with blur_sigma={hand.params.blur_sigma}, background with {blur}")
    if background.uses_value:
        idx, cx, cy, v = chroma_planes(image, blur, with_value=True)
    else:
        (idx, cx, cy), v = chroma_planes(image, blur), None
    if idx.shape != background.shape:
        raise ValueError(f"image is {idx.shape}, the background model {background.shape}")
    b = background.likelihood_ratio_planes(cx, cy, disparity, v).ravel()
    hh = hraw = None
    if hand is not None:
        hh = hraw = hand.likelihood_ratio(idx)
        r = int(np.ceil(2.0 * blur)) if hand_spread_px is None else int(hand_spread_px)
        if r > 0:
            hh = cv2.dilate(hh, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1,) * 2))
        # without a spread the likelihood EM used is the raw one
        hraw = hraw.ravel() if keep_unspread and r > 0 else None
        hh = hh.ravel()
    x, y, basis = _pixel_grid(*idx.shape)
    used = None
    if arm_mask is not None:
        arm = np.asarray(arm_mask, bool)
        if arm.shape != idx.shape:
            raise ValueError(f"arm_mask is {arm.shape}, the image {idx.shape}")
        if arm.any():
            used = ~arm
            keep = used.ravel()
            x, y, basis, b = x[keep], y[keep], basis[keep], b[keep]
            hh = hh[keep] if hh is not None else None
            hraw = hraw[keep] if hraw is not None else None
    return FrameLikelihoods(shape=idx.shape, x=x, y=y, basis=basis, background=b, hand=hh, used=used,
                            hand_raw=hraw)


def e_step(frame: FrameLikelihoods, center, covariance, weights):
    """Eq. 16: object posteriors (n,) float32 and each process's posterior mass (4,)."""
    cov = np.asarray(covariance, float)
    det = cov[0, 0] * cov[1, 1] - cov[0, 1] ** 2
    ia, ib, ic = cov[1, 1] / det, -cov[0, 1] / det, cov[0, 0] / det
    wb, wh, wo, wt = (float(v) for v in weights)
    dx = frame.x - np.float32(center[0])
    dy = frame.y - np.float32(center[1])
    q = (np.float32(ia) * dx) * dx
    q += (np.float32(2.0 * ib) * dx) * dy
    q += (np.float32(ic) * dy) * dy
    # eq. 12 as a ratio to the outlier: n N(u; ubar, Sigma)
    r_o = np.exp(np.float32(-0.5) * q)
    r_o *= np.float32(wo * frame.n / (2.0 * np.pi * np.sqrt(det)))
    denom = frame.background * np.float32(wb)
    denom += r_o
    denom += np.float32(wt)
    if frame.hand is not None and wh > 0.0:
        denom += frame.hand * np.float32(wh)
    inv = np.float32(1.0) / denom
    p_o = r_o * inv
    mass = np.array([
        wb * float(np.dot(frame.background, inv)),
        wh * float(np.dot(frame.hand, inv)) if frame.hand is not None and wh > 0.0 else 0.0,
        float(p_o.sum(dtype=np.float64)),
        wt * float(inv.sum(dtype=np.float64)),
    ])
    return p_o, mass


def m_step(frame: FrameLikelihoods, p_o, mass, weights, params: EmParams):
    """Eqs. 17-19: object mean (2,), covariance (2, 2) and weights (4,); None if no mass."""
    m0 = mass[2]
    if not m0 > 1e-6:
        return None
    m = frame.basis.T @ p_o.astype(np.float64)
    cx, cy = m[0] / m0, m[1] / m0
    sxx = m[2] / m0 - cx * cx
    sxy = m[3] / m0 - cx * cy
    syy = m[4] / m0 - cy * cy
    floor = params.min_object_std_px ** 2
    cov = np.array([[max(sxx, 0.0) + floor, sxy], [sxy, max(syy, 0.0) + floor]])
    # keep Sigma positive definite despite the moments' rounding
    det_min = 0.25 * floor * floor
    if cov[0, 0] * cov[1, 1] - sxy * sxy < det_min:
        cov[0, 1] = cov[1, 0] = np.sign(sxy) * np.sqrt(max(cov[0, 0] * cov[1, 1] - det_min, 0.0))
    if params.estimate_weights:
        w = np.asarray(mass, float) / frame.n  # eq. 19
        active = np.asarray(weights) > 0.0
        w = np.where(active, np.maximum(w, params.min_weight), 0.0)
        w = w / w.sum()
    else:
        w = np.asarray(weights, float)
    return np.array([cx, cy]), cov, w


def object_mask(posterior: np.ndarray, params: EmParams, grow_into: np.ndarray | None = None,
                grow_px: int = 0) -> np.ndarray:
    """Fig. 4's mask: largest connected component of ``posterior > threshold`` after a close.

    ``grow_into`` (H, W) bool: the component then grows ``grow_px`` steps into it (before ``fill_holes``).
    """
    binary = (posterior > params.mask_threshold).astype(np.uint8)
    if params.close_kernel_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (params.close_kernel_px,) * 2)
        binary = cv2.morphologyEx(binary, cv2.MORPH_CLOSE, k)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
    if n <= 1:
        return np.zeros(posterior.shape, bool)
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    mask = labels == largest
    if grow_into is not None and grow_px > 0:
        allowed = grow_into | mask
        for _ in range(int(grow_px)):  # 8-connected steps
            mask = (cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0) & allowed
    if params.fill_holes:
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        filled = np.zeros(mask.shape, np.uint8)
        cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
        mask = filled.astype(bool)
    return mask


def run_em(frame: FrameLikelihoods, start: ObjectEstimate, params: EmParams):
    """EM from ``start``: returns (estimate before the presence test, p_o (n,))."""
    center, cov, w = start.center, start.covariance, start.weights
    p_o = None
    it = 0
    for it in range(1, params.max_iterations + 1):
        p_o, mass = e_step(frame, center, cov, w)
        new = m_step(frame, p_o, mass, w, params)
        if new is None:
            return None, p_o
        moved = max(float(np.hypot(*(new[0] - center))),
                    float(np.max(np.abs(np.sqrt(np.diag(new[1])) - np.sqrt(np.diag(cov))))))
        center, cov, w = new
        if moved < params.tolerance_px:
            break
    return ObjectEstimate(center=center, covariance=cov, weights=w, size=float(mass[2]),
                          present=True, iterations=it), p_o


def _image(frame: FrameLikelihoods, values: np.ndarray) -> np.ndarray:
    """(H, W) float32 image of per-used-pixel values (0 at the left-out pixels)."""
    out = np.zeros(frame.shape, np.float32)
    if frame.used is None:
        out.ravel()[:] = values
    else:
        out[frame.used] = values
    return out


def segment(image, disparity, background: BackgroundModel, hand: HandColourModel | None,
            previous: ObjectEstimate | None = None, arm_mask=None,
            params: EmParams | None = None) -> Segmentation:
    """Segment one frame; ``previous`` (or the initial estimate if None / not present) starts EM.

    See the module notes for the outputs and the no-object rule.
    """
    p = params or EmParams()
    frame = prepare_frame(image, disparity, background, hand, arm_mask, p.hand_spread_px,
                          keep_unspread=p.hand_border_px > 0)
    init = initial_estimate(frame.shape, p, has_hand=hand is not None)
    start = previous if previous is not None and previous.present else init
    est, p_o = run_em(frame, start, p)
    posterior = _image(frame, p_o)
    grow = None
    if est is not None and frame.hand_raw is not None:  # kept only for hand_border_px > 0
        # the pixels the object would take were the hand's likelihood not spread
        unspread = dataclasses.replace(frame, hand=frame.hand_raw)
        grow = _image(frame, e_step(unspread, est.center, est.covariance, est.weights)[0]) > p.mask_threshold
    mask = object_mask(posterior, p, grow, p.hand_border_px) if est is not None else np.zeros(frame.shape, bool)
    if p.boundary_px > 0:
        mask = refine_boundary(mask, image, p.boundary_px, p.boundary_window_px, p.boundary_min_contrast)
    if est is None or est.size < p.min_object_pixels or mask.sum() < p.min_object_pixels:
        weights = est.weights if est is not None else init.weights
        est = dataclasses.replace(init, weights=weights, iterations=est.iterations if est else 0)
        mask = np.zeros(frame.shape, bool)
    return Segmentation(estimate=est, object_mask=mask, posterior=posterior)


class EmSegmenter(LeafSystem):
    """Segments the manipulated object at a fixed rate by EM (eqs. 12-19).

    .. pydrake_system::

        name: EmSegmenter
        input_ports:
        - color_image
        - disparity (optional)
        - depth (optional)
        - arm_mask (optional)
        output_ports:
        - object_present
        - center
        - covariance
        - size
        - weights
        - object_mask

    - ``color_image``: ImageRgba8U.
    - ``disparity``: ImageDepth32F holding the disparity (px; <= 0 or inf invalid), e.g.
      from :func:`~av_drake.perception.stereo.compute_disparity`.  With
      ``depth_to_disparity=(f_px, baseline_m)`` the port is named ``depth`` instead, holds
      the depth image (m) and is converted by ``f B / Z`` (the documented shortcut).
      Unconnected: colour only (eq. 9 without eq. 10's disparity factor).
    - ``arm_mask`` (optional): ImageGrey8U, non-zero pixels are left out (the arm).
    - ``object_present`` (1): 1 or 0 (see the module's no-object rule).
    - ``center`` (2): ``ubar`` (column, row); ``covariance`` (3): ``(S_uu, S_uv, S_vv)``;
      ``size`` (1): object pixel mass; ``weights`` (4): ``(w_b, w_h, w_o, w_t)``.
    - ``object_mask``: ImageGrey8U, 255 on the object.

    The previous frame's estimate lives in the Context's abstract state and starts the
    next frame's EM; outputs depend only on the state (no direct feedthrough).
    """

    def __init__(self, background: BackgroundModel, hand: HandColourModel | None = None,
                 params: EmParams | None = None, *, period_sec: float = 1.0 / 30.0,
                 depth_to_disparity: tuple[float, float] | None = None):
        super().__init__()
        if not isinstance(background, BackgroundModel):
            raise ValueError(f"background must be a BackgroundModel, got {type(background).__name__}")
        if hand is not None and not isinstance(hand, HandColourModel):
            raise ValueError(f"hand must be a HandColourModel or None, got {type(hand).__name__}")
        if not isinstance(params, (EmParams, type(None))):
            raise ValueError(f"params must be an EmParams or None, got {type(params).__name__}")
        if depth_to_disparity is not None and not (
                isinstance(depth_to_disparity, (tuple, list)) and len(depth_to_disparity) == 2
                and all(is_real(v) and 0 < v < np.inf for v in depth_to_disparity)):
            raise ValueError(f"depth_to_disparity must be (f_px, baseline_m), both > 0, got {depth_to_disparity!r}")
        period_sec = check_period(period_sec)
        self._params = params or EmParams()
        self._background, self._hand = background, hand
        self._depth_to_disparity = depth_to_disparity
        h, w = background.shape
        self._color = self.DeclareAbstractInputPort("color_image", Value(ImageRgba8U(w, h)))
        self._disp = self.DeclareAbstractInputPort(
            "depth" if depth_to_disparity else "disparity", Value(ImageDepth32F(w, h)))
        self._arm = self.DeclareAbstractInputPort("arm_mask", Value(ImageGrey8U(w, h)))
        init = initial_estimate((h, w), self.params, has_hand=hand is not None)
        empty = np.zeros((h, w), bool)
        self._state = self.DeclareAbstractState(Value(Segmentation(init, empty, empty.astype(np.float32))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec, 0.0, self._update)
        outputs = {
            "object_present": (1, lambda e: [float(e.present)]),
            "center": (2, lambda e: e.center),
            "covariance": (3, lambda e: e.covariance3),
            "size": (1, lambda e: [e.size]),
            "weights": (4, lambda e: e.weights),
        }
        for name, (size, get) in outputs.items():
            self.DeclareVectorOutputPort(name, size, self._vector_calc(get),
                                         prerequisites_of_calc={self.all_state_ticket()})
        self.DeclareAbstractOutputPort("object_mask", lambda: Value(ImageGrey8U(w, h)), self._calc_mask,
                                       prerequisites_of_calc={self.all_state_ticket()})

    @property
    def params(self) -> EmParams:
        return self._params

    def _segmentation(self, context) -> Segmentation:
        return context.get_abstract_state(self._state).get_value()

    def _update(self, context, state):
        """Periodic update: segment the current frame starting from the previous estimate."""
        from av_drake.perception.stereo import disparity_from_depth

        image = self._color.Eval(context).data
        disp = None
        if self._disp.HasValue(context):
            disp = self._disp.Eval(context).data[..., 0]
            if self._depth_to_disparity:
                disp = disparity_from_depth(disp, *self._depth_to_disparity)
        arm = self._arm.Eval(context).data[..., 0] > 0 if self._arm.HasValue(context) else None
        previous = self._segmentation(context).estimate
        result = segment(image, disp, self._background, self._hand, previous, arm, self.params)
        state.get_mutable_abstract_state(self._state).set_value(result)

    def _vector_calc(self, get):
        def calc(context, output: BasicVector):
            output.SetFromVector(np.asarray(get(self._segmentation(context).estimate), float))

        return calc

    def _calc_mask(self, context, output):
        image = ImageGrey8U(self._background.shape[1], self._background.shape[0])
        image.mutable_data[..., 0] = self._segmentation(context).object_mask.astype(np.uint8) * 255
        output.set_value(image)
