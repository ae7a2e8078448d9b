"""SIFT descriptors of an image (OpenCV; the paper's SURF is not in pip's OpenCV), optionally
with a hue histogram per keypoint (``BagOfFeaturesParams.colour_weight``; not in the paper).

The paper's bag of features sees the grey image only. With ``colour_weight`` w > 0 each
SIFT descriptor gets ``COLOUR_BINS`` more entries: the histogram of hue over the keypoint's
patch (a square of half-side 0.75 x its SIFT size, at least 2 px), each pixel's vote weighted
by its saturation and split linearly between the two nearest hue bins, pixels near black or
burnt out white left out (``COLOUR_VALUE_RANGE``); normalised to sum 1, then scaled by
``sqrt(min(1, 2 x mean saturation of the patch))`` (a grey patch adds nothing) and by
``w x 512`` (OpenCV's SIFT descriptors have norm 512), rounded to integers as SIFT's entries
are, so a descriptor is exact in :func:`descriptor_dtype` (uint16 with colour, uint8 without). Hue and saturation do not change with
the brightness of a light, so the words then tell apart textures of the same grey pattern in
other colours, under dim and side light too (docs/recognition_studies.md, "Colour").
"""

from __future__ import annotations

import cv2
import numpy as np

from av_drake.perception.white_balance import white_balance
from av_drake._checks import is_real

DESCRIPTOR_SIZE = 128  # SIFT descriptor length
COLOUR_BINS = 8  # hue bins appended per keypoint when colour_weight > 0
#: Pixels whose HSV value (0..1) lies outside this range (black, burnt out) carry no hue vote.
COLOUR_VALUE_RANGE = (0.08, 0.98)
SIFT_NORM = 512.0  # the norm of OpenCV's SIFT descriptors


def descriptor_size(params) -> int:
    """Length of the descriptors :class:`SiftDescriber` makes with ``params``: 128, plus
    ``COLOUR_BINS`` with a ``colour_weight`` > 0."""
    return DESCRIPTOR_SIZE + (COLOUR_BINS if float(getattr(params, "colour_weight", 0.0)) > 0.0 else 0)


def descriptor_dtype(params):
    """The smallest integer dtype that holds :class:`SiftDescriber`'s descriptors exactly (SIFT's
    entries are integers in 0..255; the colour entries integers up to ``colour_weight x 512``):
    what training stores them in."""
    return np.uint16 if float(getattr(params, "colour_weight", 0.0)) > 0.0 else np.uint8


def hue_vote_split(rgb: np.ndarray):
    """(lo, frac, weight), each (H, W), of an (H, W, 3) uint8 RGB image: a pixel's hue vote, of
    its saturation's weight inside ``COLOUR_VALUE_RANGE``, goes to bin ``lo`` by ``1 - frac``
    and to bin ``lo + 1`` (mod ``COLOUR_BINS``) by ``frac``."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL).astype(np.float32)
    hue = hsv[..., 0] * (COLOUR_BINS / 256.0)
    value = hsv[..., 2] / 255.0
    weight = (hsv[..., 1] / 255.0) * ((value > COLOUR_VALUE_RANGE[0]) & (value < COLOUR_VALUE_RANGE[1]))
    lo = np.floor(hue)
    frac = hue - lo
    return lo.astype(np.int64) % COLOUR_BINS, frac, weight


def hue_vote_maps(rgb: np.ndarray) -> np.ndarray:
    """(COLOUR_BINS, H, W) float32: each pixel's split vote (:func:`hue_vote_split`) in its two bins."""
    lo, frac, weight = hue_vote_split(rgb)
    maps = np.zeros((COLOUR_BINS,) + lo.shape, np.float32)
    rows, cols = np.indices(lo.shape)
    maps[lo, rows, cols] = weight * (1.0 - frac)  # lo and lo + 1 are two different bins
    maps[(lo + 1) % COLOUR_BINS, rows, cols] = weight * frac
    return maps


def hue_histograms(rgb: np.ndarray, keypoints) -> np.ndarray:
    """The per-keypoint hue histograms (N, COLOUR_BINS) of an (H, W, 3) uint8 RGB image (see the
    module notes; unscaled by the colour weight)."""
    maps = hue_vote_maps(rgb)
    integral = np.stack([cv2.integral(m) for m in maps], axis=-1)  # (H + 1, W + 1, bins), float64
    h, w = maps.shape[1:]
    out = np.zeros((len(keypoints), COLOUR_BINS), np.float32)
    if not len(keypoints):
        return out
    xy = np.array([kp.pt for kp in keypoints], float)
    r = np.maximum(2.0, 0.75 * np.array([kp.size for kp in keypoints], float))
    x0 = np.maximum(0, xy[:, 0] - r).astype(np.int64)
    x1 = np.minimum(w, xy[:, 0] + r + 1).astype(np.int64)
    y0 = np.maximum(0, xy[:, 1] - r).astype(np.int64)
    y1 = np.minimum(h, xy[:, 1] + r + 1).astype(np.int64)
    ok = (x1 > x0) & (y1 > y0)
    votes = integral[y1, x1] - integral[y0, x1] - integral[y1, x0] + integral[y0, x0]
    total = votes.sum(axis=1)
    ok &= total > 1e-9
    mean_saturation = total[ok] / ((x1 - x0) * (y1 - y0))[ok]
    out[ok] = votes[ok] / total[ok, None] * np.sqrt(np.minimum(1.0, 2.0 * mean_saturation))[:, None]
    return out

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
    """Callable turning an (H, W, 3|4) uint8 RGB(A) image into SIFT descriptors (N, D) float32
    (D = :func:`descriptor_size`: 128, plus the hue histograms with ``params.colour_weight`` > 0).

    The white balance ``params.white_balance`` (:mod:`av_drake.perception.white_balance`;
    ``"none"`` by default), grey conversion, resizing to ``params.working_width`` (if set) times
    ``params.image_scale``, the illumination normalisation ``params.normalize`` (see
    :func:`normalize_illumination`; ``"none"`` by default), the Gaussian blur
    ``params.blur_sigma`` (0: none), then OpenCV SIFT keeping the
    ``params.max_features`` strongest keypoints above ``params.contrast_threshold``; with
    ``params.depth_edge_m`` > 0 the keypoints on depth edges of the given depth image are
    dropped (:func:`depth_edge_filter`) (``params`` is a BagOfFeaturesParams).
    """

    def __init__(self, params):
        self.image_scale = float(params.image_scale)
        self.working_width = params.working_width
        self.normalize = getattr(params, "normalize", "none")
        self.blur_sigma = float(getattr(params, "blur_sigma", 0.0))
        self.colour_weight = float(getattr(params, "colour_weight", 0.0))
        self.white_balance = getattr(params, "white_balance", "none")
        self.depth_edge_m = float(getattr(params, "depth_edge_m", 0.0))
        white_balance(np.zeros((1, 1, 3), np.uint8), self.white_balance)  # ValueError naming a bad one
        self.size = descriptor_size(params)
        if self.normalize not in NORMALIZATIONS:
            raise ValueError(f"normalize must be one of {NORMALIZATIONS}, got {self.normalize!r}")
        self._sift = cv2.SIFT_create(nfeatures=int(params.max_features),
                                     contrastThreshold=float(getattr(params, "contrast_threshold", 0.04)))

    @property
    def needs_depth(self) -> bool:
        """True when the describer drops depth-edge keypoints (``depth_edge_m`` > 0): then every
        call needs the image's ``depth``."""
        return self.depth_edge_m > 0.0

    def __call__(self, image, keypoint_filter=None, depth=None) -> np.ndarray:
        """``keypoint_filter(keypoints, scale) -> (N,) bool``, optional: keep only those keypoints
        (``scale``: working-image pixels per input pixel), e.g. :func:`depth_edge_filter`.
        ``depth``: the image's (H, W) or (H, W, 1) metric depth, needed when :attr:`needs_depth`
        (ignored otherwise)."""
        image = _check_image(image)
        if self.needs_depth:
            if depth is None:
                raise ValueError(f"this describer drops keypoints on depth edges (depth_edge_m="
                                 f"{self.depth_edge_m:g}) and needs the image's depth, got none")
            d = np.asarray(depth)
            d = d[:, :, 0] if d.ndim == 3 and d.shape[2] == 1 else d
            if d.shape != image.shape[:2]:
                raise ValueError(f"depth must be (H, W) = {image.shape[:2]} as the image, got shape {np.shape(depth)}")
            edges = depth_edge_filter(d, self.depth_edge_m)
            keypoint_filter = edges if keypoint_filter is None else (
                lambda kps, sc, user=keypoint_filter: np.asarray(user(kps, sc), bool) & edges(kps, sc))
        image = white_balance(image, self.white_balance)
        code = cv2.COLOR_RGBA2GRAY if image.shape[2] == 4 else cv2.COLOR_RGB2GRAY
        gray = cv2.cvtColor(image, code)
        rgb = image[:, :, :3] if self.colour_weight > 0.0 else None
        scale = self.image_scale
        if self.working_width is not None:
            scale *= self.working_width / gray.shape[1]
        if scale != 1.0:
            w = max(1, int(round(gray.shape[1] * scale)))
            h = max(1, int(round(gray.shape[0] * scale)))
            interpolation = cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR
            gray = cv2.resize(gray, (w, h), interpolation=interpolation)
            if rgb is not None:
                rgb = cv2.resize(np.ascontiguousarray(rgb), (w, h), interpolation=interpolation)
        if self.normalize != "none":
            gray = normalize_illumination(gray, self.normalize)
        if self.blur_sigma > 0.0:
            gray = cv2.GaussianBlur(gray, (0, 0), self.blur_sigma)
        keypoints, desc = self._sift.detectAndCompute(gray, None)
        if desc is not None and keypoint_filter is not None:
            keep = np.asarray(keypoint_filter(keypoints, scale), bool)
            keypoints, desc = [k for k, m in zip(keypoints, keep) if m], desc[keep]
        if desc is None or not len(keypoints):
            return np.zeros((0, self.size), np.float32)
        desc = desc.astype(np.float32, copy=False)
        if rgb is None:
            return desc
        colour = hue_histograms(np.ascontiguousarray(rgb), keypoints)
        return np.hstack([desc, np.round((self.colour_weight * SIFT_NORM) * colour)]).astype(np.float32)


def depth_edge_filter(depth, max_range_m: float, mask=None):
    """A ``keypoint_filter`` for :class:`SiftDescriber` keeping the keypoints whose neighbourhood
    (a square of half-width the keypoint's size, in the (H, W) metric ``depth`` image of the
    colour image; non-finite = far) spans less than ``max_range_m`` of depth: a keypoint on an
    occluding edge describes two surfaces, e.g. an occluder's rim against the object behind it.
    With ``mask`` ((H, W) bool, e.g. the viewsphere's object region,
    :func:`~av_drake.perception.gabor_recognizer.object_region_from_depth`) only the masked
    pixels count: an edge between two foreground surfaces (one thing in front of another near
    the object) drops a keypoint, the object's outline against the background does not.
    Not in the paper (whose camera has no depth); ``BagOfFeaturesParams.depth_edge_m`` trains a
    model with it, ``tools/depth_edge_keypoints.py`` applies it to a model trained without."""
    if not (is_real(max_range_m) and np.isfinite(max_range_m) and max_range_m > 0):
        raise ValueError(f"max_range_m must be finite and > 0, got {max_range_m!r}")
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim != 2 or min(d.shape) < 1:
        raise ValueError(f"depth must be an (H, W) array, got shape {d.shape}")
    d = np.where(np.isfinite(d), d, 1e3)
    lo, hi = d, d
    if mask is not None:
        m = np.asarray(mask, bool)
        if m.shape != d.shape:
            raise ValueError(f"mask must be {d.shape} as the depth, got shape {m.shape}")
        lo, hi = np.where(m, d, np.inf), np.where(m, d, -np.inf)

    def keep(keypoints, scale):
        out = np.ones(len(keypoints), bool)
        for i, kp in enumerate(keypoints):
            x, y, r = kp.pt[0] / scale, kp.pt[1] / scale, max(2.0, kp.size / scale)
            rows = slice(int(max(0, y - r)), int(min(d.shape[0], y + r + 1)))
            cols = slice(int(max(0, x - r)), int(min(d.shape[1], x + r + 1)))
            if rows.start < rows.stop and cols.start < cols.stop:
                out[i] = not hi[rows, cols].max() - lo[rows, cols].min() >= max_range_m
        return out
    return keep
