"""SIFT descriptors of an image (OpenCV; the paper's SURF is not in pip's OpenCV)."""

from __future__ import annotations

import cv2
import numpy as np

DESCRIPTOR_SIZE = 128  # SIFT descriptor length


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
    ``params.image_scale``, then OpenCV SIFT keeping the ``params.max_features`` strongest
    keypoints (``params`` is a BagOfFeaturesParams).
    """

    def __init__(self, params):
        self.image_scale = float(params.image_scale)
        self.working_width = params.working_width
        self._sift = cv2.SIFT_create(nfeatures=int(params.max_features))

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
        _, desc = self._sift.detectAndCompute(gray, None)
        if desc is None:
            return np.zeros((0, DESCRIPTOR_SIZE), np.float32)
        return desc.astype(np.float32, copy=False)
