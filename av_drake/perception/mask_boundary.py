"""Re-deciding a mask's boundary pixels by their colour (not in the second paper).

A segmenter that works on smoothed colour (the EM segmenter's likelihoods come from frames
smoothed by ``blur_sigma``, Ude et al. 2008, Sec. 3) cannot place an edge more finely than
the smoothing: the background pixels next to an object take part of the object's colour,
no longer match the background's model and go to the object, and the mask comes out about
a pixel too fat all around (the learning protocol's water bottle, about 4,500 px in the image:
some 170 extra pixels a frame on the ring just outside it).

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


def _roi(mask: np.ndarray, pad: int):
    """Slices of the mask's bounding box grown by ``pad`` px (clipped to the image)."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    return (slice(max(rows[0] - pad, 0), min(rows[-1] + pad + 1, h)),
            slice(max(cols[0] - pad, 0), min(cols[-1] + pad + 1, w)))


def _alpha(m8: np.ndarray, img: np.ndarray, offset_px: int, window_px: int, min_contrast: float):
    """(alpha, decided, band) on a crop: m8 (h, w) uint8 mask, img (h, w, 3) float32."""
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * int(offset_px) + 1,) * 2)
    eroded, dilated = cv2.erode(m8, k), cv2.dilate(m8, k)
    inner = eroded.astype(np.float32)
    outer = (dilated == 0).astype(np.float32)
    win = (int(window_px),) * 2

    def box(a):
        return cv2.boxFilter(a, -1, win, normalize=False, borderType=cv2.BORDER_CONSTANT)

    n_in, n_out = box(inner), box(outer)
    c_in = box(img * inner[..., None]) / np.maximum(n_in, 1.0)[..., None]
    c_out = box(img * outer[..., None]) / np.maximum(n_out, 1.0)[..., None]
    dd = c_in - c_out
    n2 = (dd * dd).sum(axis=2)
    alpha = ((img - c_out) * dd).sum(axis=2) / np.maximum(n2, np.float32(1e-6))
    decided = (n_in > 0.5) & (n_out > 0.5) & (n2 >= np.float32(min_contrast) ** 2)
    return alpha, decided, dilated > eroded


def _inputs(mask, image, offset_px, window_px, min_contrast):
    check_refine_params(offset_px, window_px, min_contrast)
    mask = np.asarray(mask, bool)
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] < 3 or image.shape[:2] != mask.shape:
        raise ValueError(f"image is {image.shape[:2]}, the mask {mask.shape}: an (H, W, 3|4) image of the mask's size required")
    return mask, image


def unmixing_alpha(mask: np.ndarray, image: np.ndarray, offset_px: int = 2, window_px: int = 7,
                   min_contrast: float = 20.0):
    """``(alpha, decided)``: each pixel's share of the inside colour (H, W) float32 and where
    it is defined (both sides seen in the window, contrast at least ``min_contrast``)."""
    mask, image = _inputs(mask, image, offset_px, window_px, min_contrast)
    img = image[..., :3].astype(np.float32)
    alpha, decided, _ = _alpha(mask.astype(np.uint8), img, offset_px, window_px, min_contrast)
    return alpha, decided


def refine_boundary(mask: np.ndarray, image: np.ndarray, offset_px: int = 2, window_px: int = 7,
                    min_contrast: float = 20.0) -> np.ndarray:
    """The mask (H, W) bool with the pixels within ``offset_px`` of its edge decided again by
    their colour in ``image`` (H, W, 3|4) uint8 (module notes); ``offset_px = 0``: unchanged.
    Only the mask's bounding box (grown by the band and the window) is computed."""
    mask, image = _inputs(mask, image, offset_px, window_px, min_contrast)
    out = mask.copy()
    if offset_px == 0 or not mask.any():
        return out
    roi = _roi(mask, 2 * int(offset_px) + int(window_px))
    img = image[roi][..., :3].astype(np.float32)
    alpha, decided, band = _alpha(mask[roi].astype(np.uint8), img, offset_px, window_px, min_contrast)
    band &= decided
    crop = out[roi]
    crop[band] = alpha[band] > 0.5
    return out
