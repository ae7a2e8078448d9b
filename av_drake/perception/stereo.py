"""Disparity for the segmenter's background model (Ude et al. 2008, Sec. 3, eq. 10, Fig. 5).

The paper's robots computed disparity from a rectified stereo pair; here OpenCV's
semi-global block matcher ``cv2.StereoSGBM`` does it (:func:`compute_disparity`), with its
settings in :class:`SgbmParams`.  The defaults were checked on the Middlebury motorcycle
pair shipped with scikit-image (``tests/test_stereo.py`` prints the bad-pixel rate).

A shortcut for simulation, not the default: a depth image ``Z`` of the left camera gives
the disparity of an ideal rectified pair with focal length ``f`` (px) and baseline ``B`` (m)
directly, ``d = f B / Z`` (:func:`disparity_from_depth`).  It has none of the matcher's
holes and errors, so it flatters the segmenter; use it knowingly.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class SgbmParams:
    """Settings of ``cv2.StereoSGBM`` (see OpenCV's documentation of ``StereoSGBM_create``).

    Attributes
    ----------
    min_disparity : int
    num_disparities : int
        Search range (px), a positive multiple of 16.
    block_size : int
        Odd matching block size (px).
    p1_factor, p2_factor : int
        Smoothness penalties ``P1 = p1_factor * channels * block_size^2`` (and ``P2``).
    disp12_max_diff : int
        Left-right consistency check tolerance (px), < 0 disables it.
    uniqueness_ratio : int
        Margin (%) by which the best match must beat the second best.
    speckle_window_size, speckle_range : int
        Speckle filter (0 disables it).
    mode : str
        ``"sgbm"``, ``"hh"``, ``"sgbm_3way"`` or ``"hh4"``.
    cross_check_px : float or None
        None: off.  Else a second match with the right image as reference (both images
        mirrored) and a pixel is kept only if the two disparities agree within this many px
        (:func:`compute_disparity`'s notes).
    pad_search_range : bool
        Pad both images by ``num_disparities`` columns (edge replicated) before matching, so
        that the matcher also answers in the first ``num_disparities`` columns, which it
        otherwise leaves invalid (a pixel whose disparity exceeds its column stays invalid).
    stretch_contrast : bool
        Scale both images by the one gain that takes the left image's 99th percentile to 255
        before matching (never darkens; the pair's geometry is unchanged).  The penalties
        ``P1``, ``P2`` and the speckle filter are in grey levels, chosen on pairs that span
        the range; the learning protocol's ``low`` light gives frames that span a third of
        it, and its scans segment better with the stretch (README, Table 1).  On synthetic
        textured pairs dimming costs SGBM nothing, so how much it matters depends on the scene.
    """

    min_disparity: int = 0
    num_disparities: int = 64
    block_size: int = 5
    p1_factor: int = 8
    p2_factor: int = 32
    disp12_max_diff: int = 1
    uniqueness_ratio: int = 10
    speckle_window_size: int = 100
    speckle_range: int = 2
    mode: str = "sgbm_3way"
    cross_check_px: float | None = None
    pad_search_range: bool = False
    stretch_contrast: bool = False

    def __post_init__(self):
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ValueError(f"num_disparities must be a positive multiple of 16, got {self.num_disparities!r}")
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ValueError(f"block_size must be odd and >= 1, got {self.block_size!r}")
        if not 0 <= self.p1_factor < self.p2_factor:
            raise ValueError(f"0 <= p1_factor < p2_factor required, got {self.p1_factor!r}, {self.p2_factor!r}")
        if self.mode not in _MODES:
            raise ValueError(f"mode must be one of {sorted(_MODES)}, got {self.mode!r}")
        if self.cross_check_px is not None and not (np.isfinite(self.cross_check_px) and self.cross_check_px >= 0):
            raise ValueError(f"cross_check_px must be None or >= 0, got {self.cross_check_px!r}")


_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "sgbm_3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}


def _check_pair(left, right) -> tuple[np.ndarray, np.ndarray]:
    """Both images as uint8 (H, W) or (H, W, 3) of the same shape."""
    ims = []
    for name, im in (("left", left), ("right", right)):
        a = np.asarray(im)
        if a.dtype != np.uint8 or a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (3, 4)):
            raise ValueError(f"{name} image must be uint8 (H, W) or (H, W, 3|4), got {a.shape} {a.dtype}")
        ims.append(np.ascontiguousarray(a[..., :3] if a.ndim == 3 else a))
    if ims[0].shape != ims[1].shape:
        raise ValueError(f"left and right images differ in shape: {ims[0].shape} vs {ims[1].shape}")
    return ims[0], ims[1]


def stretch_pair(left, right) -> tuple[np.ndarray, np.ndarray]:
    """Both uint8 images times ``255 / p99(left)`` if that gain exceeds 1 (``SgbmParams.stretch_contrast``)."""
    gain = 255.0 / max(float(np.percentile(left, 99)), 1.0)
    if gain <= 1.0:
        return left, right
    return cv2.convertScaleAbs(left, alpha=gain), cv2.convertScaleAbs(right, alpha=gain)


def _match(left, right, p: SgbmParams) -> np.ndarray:
    """One SGBM pass, left the reference: disparity (H, W) float32, ``-1`` invalid."""
    channels = 1 if left.ndim == 2 else 3
    area = channels * p.block_size ** 2
    sgbm = cv2.StereoSGBM_create(
        minDisparity=p.min_disparity, numDisparities=p.num_disparities, blockSize=p.block_size,
        P1=p.p1_factor * area, P2=p.p2_factor * area, disp12MaxDiff=p.disp12_max_diff,
        uniquenessRatio=p.uniqueness_ratio, speckleWindowSize=p.speckle_window_size,
        speckleRange=p.speckle_range, mode=_MODES[p.mode],
    )
    pad = p.num_disparities if p.pad_search_range else 0
    if pad:
        left = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        right = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    raw = sgbm.compute(left, right)[:, pad:]  # fixed point, 4 fractional bits
    disp = raw.astype(np.float32) / 16.0
    disp[raw < 16 * p.min_disparity] = -1.0
    if pad:  # a match left of the right image's first column is not a match
        disp[disp > np.arange(disp.shape[1], dtype=np.float32)[None, :]] = -1.0
    return disp


def compute_disparity(left, right, params: SgbmParams | None = None) -> np.ndarray:
    """Disparity (H, W) float32 in px of a rectified pair, ``-1`` invalid (see :func:`disparity_pair`)."""
    return disparity_pair(left, right, params)[1]


def disparity_pair(left, right, params: SgbmParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The left pass's disparity and the cross-checked one, (H, W) float32 px each, ``-1`` invalid
    (the same array twice when ``params.cross_check_px`` is None).

    Parameters
    ----------
    left, right : (H, W) or (H, W, 3|4) uint8
        Rectified images (epipolar lines are rows), the reference is ``left``.
    params : SgbmParams, optional

    Cross check (``params.cross_check_px``): background just left of a nearer object is seen
    by the left camera only (the right one sees the object there); the matcher still gives
    it a disparity, mostly the object's, which says "something near" where there is only
    background.  The right image is matched as the reference too (both images mirrored,
    so the same matcher applies) and a left pixel ``x`` with disparity ``d`` is kept only
    where the right disparity at ``x - d`` agrees with ``d`` within the tolerance (the
    standard left-right consistency test; OpenCV's ``disp12MaxDiff`` is computed from the
    left pass alone and lets most of that band through).
    """
    p = params or SgbmParams()
    left, right = _check_pair(left, right)
    if p.stretch_contrast:
        left, right = stretch_pair(left, right)
    disp = _match(left, right, p)
    if p.cross_check_px is None:
        return disp, disp
    disp_r = _match(np.ascontiguousarray(right[:, ::-1]), np.ascontiguousarray(left[:, ::-1]), p)[:, ::-1]
    w = disp.shape[1]
    x_r = np.rint(np.arange(w, dtype=np.float32)[None, :] - disp).astype(np.int64)
    inside = (disp > 0) & (x_r >= 0) & (x_r < w)
    d_r = np.take_along_axis(disp_r, np.clip(x_r, 0, w - 1), axis=1)
    keep = inside & (d_r > 0) & (np.abs(d_r - disp) <= np.float32(p.cross_check_px))
    return disp, np.where(keep, disp, np.float32(-1.0))


def disparity_from_depth(depth, focal_px: float, baseline_m: float) -> np.ndarray:
    """The shortcut ``d = f B / Z`` (H, W) float32; non-finite or non-positive depth -> ``-1``.

    Parameters
    ----------
    depth : (H, W) float, metres
    focal_px : float, focal length in pixels
    baseline_m : float, stereo baseline in metres
    """
    if not (np.isfinite(focal_px) and focal_px > 0 and np.isfinite(baseline_m) and baseline_m > 0):
        raise ValueError(f"focal_px and baseline_m must be positive, got {focal_px!r}, {baseline_m!r}")
    z = np.asarray(depth, np.float32)
    if z.ndim != 2:
        raise ValueError(f"depth must be (H, W), got shape {z.shape}")
    ok = np.isfinite(z) & (z > 0)
    out = np.full(z.shape, -1.0, np.float32)
    out[ok] = np.float32(focal_px * baseline_m) / z[ok]
    return out


def bad_pixel_rate(disparity, ground_truth, threshold: float = 2.0) -> tuple[float, float]:
    """Middlebury's bad-pixel rate: share of pixels with valid ground truth whose disparity
    error exceeds ``threshold`` px, counting invalid estimates as bad; also the share invalid.

    Returns
    -------
    (bad_rate, invalid_rate) : floats in [0, 1]
    """
    d = np.asarray(disparity, np.float64)
    gt = np.asarray(ground_truth, np.float64)
    if d.shape != gt.shape:
        raise ValueError(f"disparity {d.shape} and ground truth {gt.shape} differ in shape")
    known = np.isfinite(gt) & (gt > 0)
    if not known.any():
        raise ValueError("ground truth has no valid pixel")
    valid = d > 0
    bad = ~valid | (np.abs(d - gt) > threshold)
    return float(bad[known].mean()), float((~valid)[known].mean())
