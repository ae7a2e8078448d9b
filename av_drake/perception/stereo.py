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

    def __post_init__(self):
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ValueError(f"num_disparities must be a positive multiple of 16, got {self.num_disparities!r}")
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ValueError(f"block_size must be odd and >= 1, got {self.block_size!r}")
        if not 0 <= self.p1_factor < self.p2_factor:
            raise ValueError(f"0 <= p1_factor < p2_factor required, got {self.p1_factor!r}, {self.p2_factor!r}")
        if self.mode not in _MODES:
            raise ValueError(f"mode must be one of {sorted(_MODES)}, got {self.mode!r}")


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


def compute_disparity(left, right, params: SgbmParams | None = None) -> np.ndarray:
    """Disparity (H, W) float32 in px of a rectified pair; invalid pixels are ``-1``.

    Parameters
    ----------
    left, right : (H, W) or (H, W, 3|4) uint8
        Rectified images (epipolar lines are rows), the reference is ``left``.
    params : SgbmParams, optional
    """
    p = params or SgbmParams()
    left, right = _check_pair(left, right)
    channels = 1 if left.ndim == 2 else 3
    area = channels * p.block_size ** 2
    sgbm = cv2.StereoSGBM_create(
        minDisparity=p.min_disparity, numDisparities=p.num_disparities, blockSize=p.block_size,
        P1=p.p1_factor * area, P2=p.p2_factor * area, disp12MaxDiff=p.disp12_max_diff,
        uniquenessRatio=p.uniqueness_ratio, speckleWindowSize=p.speckle_window_size,
        speckleRange=p.speckle_range, mode=_MODES[p.mode],
    )
    raw = sgbm.compute(left, right)  # fixed point, 4 fractional bits
    disp = raw.astype(np.float32) / 16.0
    disp[raw < 16 * p.min_disparity] = -1.0
    return disp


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
