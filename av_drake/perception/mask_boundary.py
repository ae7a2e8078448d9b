"""Re-deciding a mask's boundary pixels by their colour (not in the second paper).

A segmenter that works on smoothed colour (the EM segmenter's likelihoods come from frames
smoothed by ``blur_sigma``, Ude et al. 2008, Sec. 3) cannot place an edge more finely than
the smoothing: the background pixels next to an object take part of the object's colour,
no longer match the background's model and go to the object, and the mask comes out about
a pixel too fat all around (on a 60 px wide bottle, some 3% of its area).

:func:`refine_boundary` decides every pixel of the band within ``offset_px`` of the mask's
edge again, from the *unsmoothed* image, by linear unmixing: near the edge the colour is
modelled as ``c = alpha c_in + (1 - alpha) c_out``, with ``c_in`` the mean colour of the
mask's pixels at least ``offset_px`` inside the edge and ``c_out`` that of the pixels at
least ``offset_px`` outside it, both in a ``window_px`` square around the pixel.  The pixel
goes to the object when ``alpha > 1/2`` (the pixel centre lies on the object's side of the
edge, for a sharp edge seen through a box-like pixel), else to what lies outside.  Where
the two sides' colours differ by less than ``min_contrast`` (RGB, 0-255 per channel), or a
side has no pixels in the window, the mask is kept as it was.  Everything is a few box
filters (OpenCV), no loop over pixels.
"""

from __future__ import annotations

import cv2
import numpy as np


def check_refine_params(offset_px, window_px, min_contrast) -> None:
    """ValueError naming the bad value of :func:`refine_boundary`'s parameters."""
    if int(offset_px) != offset_px or offset_px < 0:
        raise ValueError(f"boundary offset_px must be an integer >= 0, got {offset_px!r}")
    if int(window_px) != window_px or window_px < 3 or window_px % 2 == 0:
        raise ValueError(f"boundary window_px must be an odd integer >= 3, got {window_px!r}")
    if not (np.isfinite(min_contrast) and min_contrast >= 0.0):
        raise ValueError(f"boundary min_contrast must be >= 0, got {min_contrast!r}")


def unmixing_alpha(mask: np.ndarray, image: np.ndarray, offset_px: int = 2, window_px: int = 7,
                   min_contrast: float = 20.0):
    """``(alpha, decided)``: each pixel's share of the inside colour (H, W) float32 and where
    it is defined (both sides seen in the window, contrast at least ``min_contrast``)."""
    check_refine_params(offset_px, window_px, min_contrast)
    mask = np.asarray(mask, bool)
    img = np.asarray(image)[..., :3].astype(np.float32)
    if img.shape[:2] != mask.shape:
        raise ValueError(f"image is {img.shape[:2]}, the mask {mask.shape}")
    m8 = mask.astype(np.uint8)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * int(offset_px) + 1,) * 2)
    inner = cv2.erode(m8, k).astype(np.float32)
    outer = (cv2.dilate(m8, k) == 0).astype(np.float32)
    win = (int(window_px),) * 2

    def box(a):
        return cv2.boxFilter(a, -1, win, normalize=False, borderType=cv2.BORDER_CONSTANT)

    n_in, n_out = box(inner), box(outer)
    c_in = np.dstack([box(img[..., c] * inner) for c in range(3)]) / np.maximum(n_in, 1.0)[..., None]
    c_out = np.dstack([box(img[..., c] * outer) for c in range(3)]) / np.maximum(n_out, 1.0)[..., None]
    dd = c_in - c_out
    n2 = np.einsum("ijk,ijk->ij", dd, dd)
    alpha = np.einsum("ijk,ijk->ij", img - c_out, dd) / np.maximum(n2, 1e-6)
    decided = (n_in > 0.5) & (n_out > 0.5) & (n2 >= np.float32(min_contrast) ** 2)
    return alpha.astype(np.float32), decided


def refine_boundary(mask: np.ndarray, image: np.ndarray, offset_px: int = 2, window_px: int = 7,
                    min_contrast: float = 20.0) -> np.ndarray:
    """The mask (H, W) bool with the pixels within ``offset_px`` of its edge decided again by
    their colour in ``image`` (H, W, 3|4) uint8 (module notes); ``offset_px = 0``: unchanged."""
    mask = np.asarray(mask, bool)
    if offset_px == 0 or not mask.any():
        check_refine_params(offset_px, window_px, min_contrast)
        return mask.copy()
    alpha, decided = unmixing_alpha(mask, image, offset_px, window_px, min_contrast)
    m8 = mask.astype(np.uint8)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * int(offset_px) + 1,) * 2)
    band = (cv2.dilate(m8, k) > cv2.erode(m8, k)) & decided
    out = mask.copy()
    out[band] = alpha[band] > 0.5
    return out
