"""Automatic white balance before feature extraction: the grey-pixel white patch.

Not in the paper. A coloured light tints every surface: under the protocol's side light
(a warm lamp, ``Rgba(1, 0.97, 0.9)``) a white label looks cream, so a recognizer that reads
hue (``BagOfFeaturesParams.colour_weight``) takes it for an object whose label *is* cream.
A camera's automatic white balance undoes the tint; ``"grey_pixels"`` is the textbook
white-patch estimate restricted to near-neutral pixels (the ones that show the light's own
colour, e.g. the grey turntable or a white label; a saturated red box says nothing about the
light):

1. candidates: pixels neither clipped (every channel below ``CLIP_LEVEL``) nor dark (the
   brightest channel above ``DARK_LEVEL``) and near-neutral (chroma ``(max - min) / max`` at
   most ``MAX_CHROMA``);
2. the light's colour: the mean RGB of the brightest ``TOP_FRACTION`` of the candidates (by
   luma), if there are at least ``MIN_PIXELS`` candidates (else the image is left as it is);
3. each channel is scaled by ``max(light) / light[c]``, at most ``MAX_GAIN`` (a tint, not a
   recolouring), and clipped to 8 bits.

Under a white light the estimate is neutral and the gains are 1 within a few percent.
Applied by :class:`~av_drake.perception.sift.SiftDescriber` to training and camera images
alike, so the recognizer learns and sees the same balanced colours.
"""

from __future__ import annotations

import numpy as np

WHITE_BALANCES = ("none", "grey_pixels")
CLIP_LEVEL = 250
DARK_LEVEL = 40
MAX_CHROMA = 0.2
TOP_FRACTION = 0.1
MIN_PIXELS = 50
MAX_GAIN = 1.5

_LUMA = np.array([0.299, 0.587, 0.114])


def white_balance_gains(rgb) -> np.ndarray:
    """(3,) channel gains of the grey-pixel white patch (module notes) of an (H, W, 3|4) uint8 image."""
    # The channel extremes and the masks in the image's own 8 bits (exact), floats for the
    # candidates only: the same gains as over a float copy of the whole image, at half the cost.
    x = np.asarray(rgb)[..., :3].reshape(-1, 3)
    hi, lo = x.max(axis=1), x.min(axis=1)
    ok = (hi < CLIP_LEVEL) & (hi > DARK_LEVEL) & ((hi - lo) <= MAX_CHROMA * hi)
    if np.count_nonzero(ok) < MIN_PIXELS:
        return np.ones(3)
    grey = x[ok].astype(np.float64)
    luma = grey @ _LUMA
    light = grey[luma >= np.quantile(luma, 1.0 - TOP_FRACTION)].mean(axis=0)
    return np.minimum(light.max() / np.maximum(light, 1e-9), MAX_GAIN)


def white_balance(image, method: str) -> np.ndarray:
    """``image`` (H, W, 3|4) uint8 white-balanced by ``method`` (one of ``WHITE_BALANCES``;
    ``"none"`` returns it as it is); an alpha channel is kept."""
    if method not in WHITE_BALANCES:
        raise ValueError(f"white_balance must be one of {WHITE_BALANCES}, got {method!r}")
    if method == "none":
        return image
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"white_balance needs an 8-bit (uint8) image, got dtype {image.dtype}")
    gains = white_balance_gains(image)
    if np.allclose(gains, 1.0):
        return image
    out = np.array(image, copy=True)
    # One 256-entry table per channel: each 8-bit value scaled, rounded and clipped as a float
    # once, not once per pixel (the same bytes).
    levels = np.arange(256, dtype=np.float64)
    for c in range(3):
        table = np.clip(np.round(levels * gains[c]), 0, 255).astype(np.uint8)
        out[..., c] = table[image[..., c]]
    return out
