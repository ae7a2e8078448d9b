"""Hand colour model of the second paper (Ude et al. 2008, Sec. 3, eq. 11).

A Gaussian mixture in hue-saturation (the colour disc of
:mod:`~av_drake.perception.background_model`), fitted with scikit-learn's
``GaussianMixture`` to the pixels of the empty hand shown to the camera before the object
is placed in it.  The pixels are chosen by a mask per frame, e.g. the hand's geometry
projected with the estimated camera.

Because the likelihood depends on a pixel's colour only, :meth:`HandColourModel.likelihood_ratio`
is evaluated once for each of the 180 x 256 8-bit (hue, saturation) values and looked up
per pixel: the segmenter's per-frame cost of eq. 11 is one table look-up.  As for the
background, the value is the ratio to the outlier density (``A_c p(c | Theta_h)``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

from av_drake.perception.background_model import (
    CHROMA_LUT,
    COLOUR_DISC_AREA,
    check_rgb,
    chroma_image,
)


@dataclass(frozen=True)
class HandModelParams:
    """Parameters of :func:`learn_hand_model`.

    Attributes
    ----------
    n_components : int
        ``K`` of eq. 11.
    blur_sigma : float
        Smoothing (px) of the frames; use the background model's value.
    reg_covar : float
        Added to each component's covariance diagonal (disc units squared), so a uniformly
        coloured (rendered) hand does not give a delta-like component.
    erode_px : int or None
        The mask is eroded by this many pixels first, so border pixels that the smoothing
        mixed with the background do not widen the hand's colours; None: ``ceil(blur_sigma)``.
    min_pixels : int
        Fewest hand pixels accepted over all frames (after erosion).
    seed : int
    """

    n_components: int = 3
    blur_sigma: float = 2.0
    reg_covar: float = 0.03 ** 2
    erode_px: int | None = None
    min_pixels: int = 200
    seed: int = 0

    def __post_init__(self):
        if self.n_components < 1:
            raise ValueError(f"n_components must be >= 1, got {self.n_components!r}")
        if not (np.isfinite(self.reg_covar) and self.reg_covar > 0.0):
            raise ValueError(f"reg_covar must be positive, got {self.reg_covar!r}")
        if self.min_pixels < self.n_components:
            raise ValueError(f"min_pixels must be >= n_components, got {self.min_pixels!r}")


@dataclass(frozen=True)
class HandColourModel:
    """Eq. 11's mixture: weights (K,), means (K, 2), covariances (K, 2, 2) in the colour disc."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    params: HandModelParams

    def density(self, chroma: np.ndarray) -> np.ndarray:
        """``p(c | Theta_h)`` (eq. 11) of colour-disc points (..., 2) -> (...)."""
        c = np.asarray(chroma, np.float64)
        out = np.zeros(c.shape[:-1])
        for w, m, cov in zip(self.weights, self.means, self.covariances):
            inv = np.linalg.inv(cov)
            d = c - m
            q = np.einsum("...i,ij,...j->...", d, inv, d)
            out += w / (2.0 * np.pi * np.sqrt(np.linalg.det(cov))) * np.exp(-0.5 * q)
        return out

    @property
    def lut(self) -> np.ndarray:
        """(180 * 256,) float32 likelihood ratio for each 8-bit (hue, saturation) index."""
        cached = self.__dict__.get("_lut")
        if cached is None:
            cached = (COLOUR_DISC_AREA * self.density(CHROMA_LUT)).astype(np.float32)
            object.__setattr__(self, "_lut", cached)
        return cached

    def likelihood_ratio(self, hs_index: np.ndarray) -> np.ndarray:
        """Hand likelihood ratio (same shape as ``hs_index``, from ``background_model.hs_index``)."""
        return self.lut[hs_index]


def learn_hand_model(
    frames: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    params: HandModelParams | None = None,
) -> HandColourModel:
    """Fit eq. 11's mixture to the masked pixels of frames of the empty hand.

    Parameters
    ----------
    frames : sequence of N (H, W, 3|4) uint8 RGB(A)
    masks : sequence of N (H, W) bool (True: hand pixel), or one (H, W) mask for all frames
    params : HandModelParams, optional

    Raises
    ------
    ValueError
        Mismatched shapes, or fewer than ``min_pixels`` masked pixels (an empty or nearly
        empty mask, e.g. the hand out of view).
    """
    from sklearn.mixture import GaussianMixture

    p = params or HandModelParams()
    frames = [check_rgb(f, "hand frame") for f in frames]
    if not frames:
        raise ValueError("learn_hand_model needs at least one frame")
    m = np.asarray(masks)
    masks = [m] * len(frames) if m.ndim == 2 else list(m)
    if len(masks) != len(frames):
        raise ValueError(f"{len(frames)} hand frames but {len(masks)} masks")
    erode = int(np.ceil(p.blur_sigma)) if p.erode_px is None else int(p.erode_px)
    samples = []
    for f, mask in zip(frames, masks):
        mask = np.asarray(mask, bool)
        if mask.shape != f.shape[:2]:
            raise ValueError(f"hand mask is {mask.shape}, its frame {f.shape[:2]}")
        if erode > 0:
            mask = cv2.erode(mask.astype(np.uint8), np.ones((2 * erode + 1,) * 2, np.uint8)) > 0
        samples.append(chroma_image(f, p.blur_sigma)[mask])
    x = np.concatenate(samples).astype(np.float64)
    if x.shape[0] < p.min_pixels:
        raise ValueError(
            f"hand mask selects {x.shape[0]} pixels (eroded by {erode} px) over {len(frames)} frames, fewer than "
            f"min_pixels={p.min_pixels}: is the hand in view and the mask right?"
        )
    gmm = GaussianMixture(
        n_components=p.n_components, covariance_type="full", reg_covar=p.reg_covar,
        random_state=p.seed,
    ).fit(x)
    return HandColourModel(
        weights=gmm.weights_.copy(), means=gmm.means_.copy(), covariances=gmm.covariances_.copy(),
        params=p,
    )
