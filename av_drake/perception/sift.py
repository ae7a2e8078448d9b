"""SIFT descriptors of an image (OpenCV; the paper's SURF is not in pip's OpenCV)."""

from __future__ import annotations

import cv2
import numpy as np

DESCRIPTOR_SIZE = 128  # SIFT descriptor length

#: Illumination normalisations of the grey image before SIFT (``BagOfFeaturesParams.normalize``).
NORMALIZATIONS = ("none", "stretch", "clahe", "stretch_clahe")
STRETCH_PERCENTILES = (1.0, 99.0)
CLAHE_CLIP_LIMIT = 2.0
CLAHE_TILES = (8, 8)
#: A contrast threshold well below the 8-bit quantisation step (0.5 * 0.002 / 3 * 255 = 0.085 grey
#: level on the difference of Gaussians): keypoints are then ranked by their contrast and capped at
#: ``max_features``, so a darker exposure of the same view keeps most of its keypoints. Measured on
#: held-out views of the built-in set (docs/recognition_studies.md, "Light"); the recognition
#: protocol's default.
LOW_CONTRAST_THRESHOLD = 0.002


def normalize_illumination(gray: np.ndarray, method: str) -> np.ndarray:
    """Illumination normalisation of a grey image (H, W) uint8 before feature extraction.

    SIFT sees only the grey image, so this is the normalisation of the L channel:

    * ``"none"``: unchanged (the default; what every committed result used);
    * ``"stretch"``: a global percentile contrast stretch, the 1st..99th percentile of the
      image's grey levels mapped linearly onto 0..255 (clipped); a dim image regains the
      contrast SIFT's contrast threshold needs;
    * ``"clahe"``: OpenCV's contrast-limited adaptive histogram equalisation (clip limit
      2.0, 8 x 8 tiles): local, lifts dark faces under a grazing side light;
    * ``"stretch_clahe"``: the stretch, then CLAHE.

    A constant image is returned unchanged by the stretch (no range to stretch).
    """
    g = np.asarray(gray)
    if g.dtype != np.uint8 or g.ndim != 2:
        raise ValueError(f"gray must be an (H, W) uint8 array, got shape={g.shape} dtype={g.dtype}")
    if method not in NORMALIZATIONS:
        raise ValueError(f"normalize must be one of {NORMALIZATIONS}, got {method!r}")
    if method in ("stretch", "stretch_clahe"):
        lo, hi = np.percentile(g, STRETCH_PERCENTILES)
        if hi > lo:
            g = np.clip((g.astype(np.float32) - lo) * (255.0 / (hi - lo)), 0.0, 255.0).round().astype(np.uint8)
    if method in ("clahe", "stretch_clahe"):
        g = cv2.createCLAHE(clipLimit=CLAHE_CLIP_LIMIT, tileGridSize=CLAHE_TILES).apply(g)
    return g


def _check_image(image) -> np.ndarray:
    """Return ``image`` as an (H, W, 3|4) uint8 array or raise ValueError."""
    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValueError(
            "image must be an (H, W, 3) or (H, W, 4) uint8 RGB(A) array, got "
            f"shape={a.shape} dtype={a.dtype}"
        )
    if a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"image must not be empty, got shape={a.shape}")
    return a


class SiftDescriber:
    """Callable turning an (H, W, 3|4) uint8 RGB(A) image into SIFT descriptors (N, 128) float32.

    Grey conversion, resizing to ``params.working_width`` (if set) times
    ``params.image_scale``, the illumination normalisation ``params.normalize`` (see
    :func:`normalize_illumination`; ``"none"`` by default), the Gaussian blur
    ``params.blur_sigma`` (0: none), then OpenCV SIFT keeping the
    ``params.max_features`` strongest keypoints above ``params.contrast_threshold``
    (``params`` is a BagOfFeaturesParams).
    """

    def __init__(self, params):
        self.image_scale = float(params.image_scale)
        self.working_width = params.working_width
        self.normalize = getattr(params, "normalize", "none")
        self.blur_sigma = float(getattr(params, "blur_sigma", 0.0))
        if self.normalize not in NORMALIZATIONS:
            raise ValueError(f"normalize must be one of {NORMALIZATIONS}, got {self.normalize!r}")
        self._sift = cv2.SIFT_create(nfeatures=int(params.max_features),
                                     contrastThreshold=float(getattr(params, "contrast_threshold", 0.04)))

    def __call__(self, image) -> np.ndarray:
        image = _check_image(image)
        code = cv2.COLOR_RGBA2GRAY if image.shape[2] == 4 else cv2.COLOR_RGB2GRAY
        gray = cv2.cvtColor(image, code)
        scale = self.image_scale
        if self.working_width is not None:
            scale *= self.working_width / gray.shape[1]
        if scale != 1.0:
            w = max(1, int(round(gray.shape[1] * scale)))
            h = max(1, int(round(gray.shape[0] * scale)))
            interpolation = cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR
            gray = cv2.resize(gray, (w, h), interpolation=interpolation)
        if self.normalize != "none":
            gray = normalize_illumination(gray, self.normalize)
        if self.blur_sigma > 0.0:
            gray = cv2.GaussianBlur(gray, (0, 0), self.blur_sigma)
        _, desc = self._sift.detectAndCompute(gray, None)
        if desc is None:
            return np.zeros((0, DESCRIPTOR_SIZE), np.float32)
        return desc.astype(np.float32, copy=False)
