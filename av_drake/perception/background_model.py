"""Short-term background model of the second paper (Ude et al. 2008, Sec. 3, eqs. 9-10).

Learnt from frames of the scene with the object out of view, just before the robot brings
it in: a per-pixel Gaussian in hue-saturation (eq. 9) from strongly smoothed frames, and a
per-pixel disparity mean with a constant standard deviation ``sigma_D`` (eq. 10).

Colour coordinates
------------------
Hue and saturation are used as the point ``c = (s cos h, s sin h)`` of the colour disc
(saturation in [0, 1]): the same two dimensions as the paper's (h, s), but without the wrap
of hue at 0/360 degrees and without the hue's noise at low saturation, where a grey pixel's
hue is arbitrary and a Gaussian in (h, s) would fail.  :func:`chroma_image` converts an RGB
frame (after the Gaussian smoothing the paper insists on) through OpenCV's 8-bit HSV and a
lookup table, so a frame costs one blur, one colour conversion and one table look-up.

Likelihood ratios
-----------------
The EM segmenter (:mod:`av_drake.perception.em_segmenter`) mixes densities over different
quantities (colour for background and hand, image position for the object, nothing for the
outlier).  To make the mixture (eq. 13) well defined every process is written as a density
over (position, colour, disparity), with a uniform density over what it does not model: the
outlier process is uniform in all three, and every process's likelihood is reported as its
ratio to the outlier's.  The background's ratio is then
``A_c N(c_u; cbar_u, Sigma_u) * R_D N(D_u; Dbar_u, sigma_D)`` with ``A_c = pi`` the colour
disc's area and ``R_D`` the disparity range; pixels with no valid disparity (in the model or
in the frame) get the disparity factor 1 (no evidence either way).

Missing disparities (an option, not in the paper)
-------------------------------------------------
Eq. 10 assumes a disparity at every pixel; a stereo matcher gives none on textureless or
half-occluded pixels.  With ``invalid_disparity_rate = q`` set, a missing disparity is a
measurement outcome of its own: the background gives none at a pixel with probability
``p_u`` (``invalid_disparity_floor`` where the background frames had a disparity, one minus
it where they had none), every other process with probability ``q``.  The disparity factor
of the background's ratio is then ``p_u / q`` for a missing disparity and
``(1 - p_u) / (1 - q)`` times eq. 10's Gaussian ratio (or times 1 where the model has no
mean) for a present one.  So a textureless object face before the textured backdrop (no
disparity where the backdrop had one) is no longer explained by the backdrop's colour alone.

Brightness (an option, not in the paper)
----------------------------------------
Eq. 9 models hue and saturation only, for robustness to illumination.  A plain face of an
object whose chroma matches the backdrop's and that gives the stereo matcher nothing (a white
label before a grey wall) is then explained by the background.  With ``value_std = s`` set, the
background's ratio also has a per-pixel Gaussian of the HSV value ``v`` in [0, 1] (mean over
the frames, standard deviation ``sqrt(var + s^2)``); the other processes are uniform in ``v``
(density 1).  The background is learnt seconds before the object comes, under the same light,
so its brightness is known as well as its colour; a shadow or a change of light shows as
"not background" (to the outlier process, if the object's position does not claim it).

Background with something moving
--------------------------------
A learner cannot tell a static object from background, but an object that moves while the
background is learnt (the robot carrying it out of view, a person walking by) shows as a
large per-pixel variance over the frames.  :func:`learn_background` raises ``ValueError``
when more than ``max_unstable_fraction`` of the pixels are unstable: chroma standard
deviation over the frames above ``max_chroma_std`` or disparity standard deviation above
``max_disparity_std``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

COLOUR_DISC_AREA = float(np.pi)  # area of the (s cos h, s sin h) disc, s in [0, 1]


def _chroma_lut() -> np.ndarray:
    """(180 * 256, 2) float32 colour-disc coordinates of OpenCV's 8-bit (H, S)."""
    h = np.deg2rad(2.0 * np.arange(180))[:, None]  # OpenCV stores hue / 2
    s = (np.arange(256) / 255.0)[None, :]
    lut = np.stack([s * np.cos(h), s * np.sin(h)], axis=-1)
    return lut.reshape(-1, 2).astype(np.float32)


CHROMA_LUT = _chroma_lut()


def check_rgb(image, what: str = "image") -> np.ndarray:
    """Return ``image`` as an (H, W, 3) uint8 view (an alpha channel is dropped)."""
    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] not in (3, 4) or 0 in a.shape[:2]:
        raise ValueError(
            f"{what} must be an (H, W, 3|4) uint8 RGB(A) array, got shape={a.shape} dtype={a.dtype}"
        )
    return a[..., :3]


def smooth(image: np.ndarray, blur_sigma: float) -> np.ndarray:
    """Gaussian-smoothed copy of an (H, W, 3) uint8 image (``blur_sigma`` px, 0: none)."""
    if blur_sigma <= 0.0:
        return np.ascontiguousarray(image)
    return cv2.GaussianBlur(np.ascontiguousarray(image), (0, 0), blur_sigma)


def _hsv(image, blur_sigma: float) -> np.ndarray:
    """(H, W, 3) uint8 OpenCV HSV of the smoothed RGB(A) image."""
    return cv2.cvtColor(smooth(check_rgb(image), blur_sigma), cv2.COLOR_RGB2HSV)


def hs_index(image, blur_sigma: float) -> np.ndarray:
    """(H, W) int32 index ``h * 256 + s`` of each pixel's 8-bit hue and saturation.

    The image (H, W, 3|4) uint8 RGB is smoothed first (the paper's Fig. 4, second panel).
    """
    hsv = _hsv(image, blur_sigma)
    return hsv[..., 0].astype(np.int32) * 256 + hsv[..., 1]


def chroma_planes(image, blur_sigma: float, with_value: bool = False):
    """Smoothed frame -> (hs index (H, W) int32, x (H, W) float32, y (H, W) float32[, v]).

    ``(x, y) = (s cos h, s sin h)`` equals :data:`CHROMA_LUT` at the index (one pass of
    ``cv2.polarToCart`` instead of a gather; the segmenter's per-frame path).  ``with_value``:
    also the HSV value ``v`` (H, W) float32 in [0, 1].
    """
    hsv = _hsv(image, blur_sigma)
    if with_value:
        return (*chroma_planes_from_hsv(hsv), hsv[..., 2].astype(np.float32) * np.float32(1.0 / 255.0))
    return chroma_planes_from_hsv(hsv)


def chroma_planes_from_hsv(hsv):
    """:func:`chroma_planes` of an OpenCV 8-bit HSV image."""
    h, s = hsv[..., 0], hsv[..., 1]
    idx = h.astype(np.int32) * 256 + s
    x, y = cv2.polarToCart(s.astype(np.float32) * np.float32(1.0 / 255.0),
                           h.astype(np.float32) * np.float32(2.0), angleInDegrees=True)
    return idx, x, y


def chroma_image(image, blur_sigma: float) -> np.ndarray:
    """(H, W, 2) float32 colour-disc coordinates ``(s cos h, s sin h)`` of a smoothed frame."""
    return CHROMA_LUT[hs_index(image, blur_sigma)]


@dataclass(frozen=True)
class BackgroundParams:
    """Parameters of :func:`learn_background`.

    Attributes
    ----------
    blur_sigma : float
        Standard deviation (px) of the Gaussian smoothing of every frame (the paper stresses
        strong smoothing); the segmenter smooths its frames the same way.
    chroma_std_floor : float
        Floor added in quadrature to the per-pixel chroma standard deviation (disc units):
        a rendered or very clean scene has almost zero variance, and eq. 9 would then
        reject the slightest change.
    disparity_sigma : float
        The constant ``sigma_D`` (px) of eq. 10.
    disparity_range : float
        ``R_D`` (px): width of the uniform disparity density of the other processes.
    min_frames : int
    max_chroma_std, max_disparity_std : float
        A pixel whose standard deviation over the frames exceeds either is unstable.
    max_unstable_fraction : float
        More unstable pixels than this fraction: the frames are not of a static background.
    invalid_disparity_rate : float or None
        ``q`` of the module notes (None: a missing disparity is no evidence, factor 1).
    invalid_disparity_floor : float
        ``p_u`` where the background had a disparity (see the module notes).
    value_std : float or None
        The brightness option's floor ``s`` (module notes; None: eq. 9, hue and saturation only).
    """

    blur_sigma: float = 2.0
    chroma_std_floor: float = 0.03
    disparity_sigma: float = 1.5
    disparity_range: float = 64.0
    min_frames: int = 3
    max_chroma_std: float = 0.08
    max_disparity_std: float = 3.0
    max_unstable_fraction: float = 0.01
    invalid_disparity_rate: float | None = None
    invalid_disparity_floor: float = 0.05
    value_std: float | None = None

    def __post_init__(self):
        if self.value_std is not None and not (np.isfinite(self.value_std) and self.value_std > 0.0):
            raise ValueError(f"value_std must be positive or None, got {self.value_std!r}")
        q = self.invalid_disparity_rate
        if q is not None and not (np.isfinite(q) and 0.0 < q < 1.0):
            raise ValueError(f"invalid_disparity_rate must be in (0, 1) or None, got {q!r}")
        if not 0.0 < self.invalid_disparity_floor < 0.5:
            raise ValueError(f"invalid_disparity_floor must be in (0, 0.5), got {self.invalid_disparity_floor!r}")
        for name in ("chroma_std_floor", "disparity_sigma", "disparity_range", "max_chroma_std",
                     "max_disparity_std"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be positive, got {v!r}")
        if not (np.isfinite(self.blur_sigma) and self.blur_sigma >= 0.0):
            raise ValueError(f"blur_sigma must be >= 0, got {self.blur_sigma!r}")
        if self.min_frames < 2:
            raise ValueError(f"min_frames must be >= 2, got {self.min_frames!r}")
        if not 0.0 <= self.max_unstable_fraction < 1.0:
            raise ValueError(f"max_unstable_fraction must be in [0, 1), got {self.max_unstable_fraction!r}")


@dataclass(frozen=True)
class BackgroundModel:
    """Per-pixel background statistics (eqs. 9-10) of an H x W camera.

    Attributes
    ----------
    chroma_mean : (H, W, 2) float32
        Mean colour-disc coordinates ``cbar_u``.
    chroma_inv_cov : (H, W, 3) float32
        ``Sigma_u^-1`` as (a, b, c) of ``[[a, b], [b, c]]`` (floored covariance).
    chroma_scale : (H, W) float32
        ``A_c / (2 pi sqrt(det Sigma_u))``: eq. 9's normaliser times the disc area.
    disparity_mean : (H, W) float32
        ``Dbar_u`` (0 where ``disparity_valid`` is False).
    disparity_valid : (H, W) bool
        Pixels with a valid disparity in at least half the frames.
    params : BackgroundParams
    value_mean, value_inv_std : (H, W) float32 or None
        The brightness option's per-pixel mean and inverse standard deviation (None: off).
    """

    chroma_mean: np.ndarray
    chroma_inv_cov: np.ndarray
    chroma_scale: np.ndarray
    disparity_mean: np.ndarray
    disparity_valid: np.ndarray
    params: BackgroundParams
    value_mean: np.ndarray | None = None
    value_inv_std: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """Image (H, W)."""
        return self.chroma_mean.shape[:2]

    def __post_init__(self):
        # channel planes, contiguous, for the per-frame evaluation
        planes = {
            "_mx": self.chroma_mean[..., 0], "_my": self.chroma_mean[..., 1],
            "_ia": self.chroma_inv_cov[..., 0], "_ib2": 2.0 * self.chroma_inv_cov[..., 1],
            "_ic": self.chroma_inv_cov[..., 2],
        }
        for name, plane in planes.items():
            object.__setattr__(self, name, np.ascontiguousarray(plane, np.float32))
        p = self.params
        object.__setattr__(self, "_dpeak", np.float32(p.disparity_range / (np.sqrt(2.0 * np.pi) * p.disparity_sigma)))

    def likelihood_ratio(self, chroma: np.ndarray, disparity: np.ndarray | None) -> np.ndarray:
        """Background likelihood (eq. 10) of each pixel as a ratio to the outlier density.

        Parameters
        ----------
        chroma : (H, W, 2) float32, from :func:`chroma_image`
        disparity : (H, W) float or None
            Disparity (px); values <= 0 or non-finite are invalid.  None: colour only.

        Returns
        -------
        (H, W) float32, >= 0.
        """
        if chroma.shape != self.chroma_mean.shape:
            raise ValueError(f"chroma image is {chroma.shape}, the background model {self.chroma_mean.shape}")
        return self.likelihood_ratio_planes(np.ascontiguousarray(chroma[..., 0], np.float32),
                                            np.ascontiguousarray(chroma[..., 1], np.float32), disparity)

    @property
    def uses_value(self) -> bool:
        """True when the model has the brightness option's statistics (module notes)."""
        return self.value_mean is not None

    def likelihood_ratio_planes(self, x: np.ndarray, y: np.ndarray, disparity: np.ndarray | None,
                                value: np.ndarray | None = None) -> np.ndarray:
        """:meth:`likelihood_ratio` from the chroma planes x, y (H, W) float32 of :func:`chroma_planes`
        (and, for a model with the brightness option, the value plane ``value``, required then)."""
        if x.shape != self.shape or y.shape != self.shape:
            raise ValueError(f"image is {x.shape}, the background model {self.shape}")
        dx = x - self._mx
        dy = y - self._my
        q = self._ia * dx
        q *= dx
        dx *= dy
        dx *= self._ib2
        q += dx
        dy *= dy
        dy *= self._ic
        q += dy  # eq. 9's Mahalanobis form
        q *= np.float32(-0.5)
        ratio = np.exp(q, out=q)
        ratio *= self.chroma_scale
        if disparity is not None:
            disp = np.asarray(disparity, np.float32)
            if disp.shape != self.shape:
                raise ValueError(f"disparity is {disp.shape}, the background model {self.shape}")
            measured = (disp > 0.0) & (disp < np.inf)
            invalid = ~(self.disparity_valid & measured)
            z = disp - self.disparity_mean
            z *= np.float32(1.0 / self.params.disparity_sigma)
            z *= z
            z *= np.float32(-0.5)
            dfac = np.exp(z, out=z)
            dfac *= self._dpeak
            np.copyto(dfac, np.float32(1.0), where=invalid)
            q = self.params.invalid_disparity_rate
            if q is not None:  # missing disparities as an outcome (module notes)
                f = self.params.invalid_disparity_floor
                p_u = np.where(self.disparity_valid, np.float32(f), np.float32(1.0 - f))
                dfac *= np.where(measured, (1.0 - p_u) / np.float32(1.0 - q), p_u / np.float32(q))
            ratio *= dfac  # eq. 10
        if self.value_mean is not None:
            if value is None:
                raise ValueError("this background model has the brightness option (value_std): give the value plane")
            zv = (np.asarray(value, np.float32) - self.value_mean) * self.value_inv_std
            ratio *= np.exp(np.float32(-0.5) * zv * zv) * (self.value_inv_std * np.float32(1.0 / np.sqrt(2.0 * np.pi)))
        return ratio


class BackgroundAccumulator:
    """Running per-pixel sums of background frames, one frame at a time (eqs. 9-10).

    About 10 s of video (300 frames) need not be kept: :meth:`add` folds each frame into
    float64 sums of the colour-disc coordinates, their products and the valid disparities;
    :meth:`model` turns them into a :class:`BackgroundModel` (and applies the static-scene
    check of the module notes).  A station can feed it at its camera rate.
    """

    def __init__(self, params: BackgroundParams | None = None):
        self.params = params or BackgroundParams()
        self.count = 0
        self._shape = None
        self._has_disparity = None

    def add(self, frame, disparity=None) -> None:
        """Fold in one (H, W, 3|4) uint8 RGB(A) frame and optionally its (H, W) disparity (px)."""
        hsv = _hsv(check_rgb(frame, "background frame"), self.params.blur_sigma)
        c = CHROMA_LUT[hsv[..., 0].astype(np.int32) * 256 + hsv[..., 1]].astype(np.float64)
        v = hsv[..., 2].astype(np.float64) / 255.0
        if self._shape is None:
            self._shape, self._has_disparity = c.shape[:2], disparity is not None
            h, w = self._shape
            self._c = np.zeros((h, w, 2))
            self._cc = np.zeros((h, w, 3))
            self._d = np.zeros((h, w))
            self._dd = np.zeros((h, w))
            self._dn = np.zeros((h, w))
            self._v = np.zeros((h, w))
            self._vv = np.zeros((h, w))
        if c.shape[:2] != self._shape:
            raise ValueError(f"background frame is {c.shape[:2]}, earlier frames {self._shape}")
        if (disparity is not None) != self._has_disparity:
            raise ValueError("give a disparity image with every background frame or with none")
        self._v += v
        self._vv += v * v
        self._c += c
        self._cc += np.stack([c[..., 0] ** 2, c[..., 0] * c[..., 1], c[..., 1] ** 2], axis=-1)
        if disparity is not None:
            d = np.asarray(disparity, np.float64)
            if d.shape != self._shape:
                raise ValueError(f"disparity image is {d.shape}, the frames {self._shape}")
            ok = np.isfinite(d) & (d > 0.0)
            d = np.where(ok, d, 0.0)
            self._d += d
            self._dd += d * d
            self._dn += ok
        self.count += 1

    def model(self) -> BackgroundModel:
        """The background model of the frames so far; ValueError if too few or not static."""
        p = self.params
        if self.count < p.min_frames:
            raise ValueError(f"background learning needs >= {p.min_frames} frames, got {self.count}")
        mean = self._c / self.count
        second = self._cc / self.count
        sxx = np.maximum(second[..., 0] - mean[..., 0] ** 2, 0.0)
        sxy = second[..., 1] - mean[..., 0] * mean[..., 1]
        syy = np.maximum(second[..., 2] - mean[..., 1] ** 2, 0.0)
        unstable = np.sqrt(sxx + syy) > p.max_chroma_std
        if self._has_disparity:
            n = np.maximum(self._dn, 1.0)
            d_mean = self._d / n
            d_std = np.sqrt(np.maximum(self._dd / n - d_mean ** 2, 0.0))
            d_valid = self._dn >= 0.5 * self.count
            unstable |= d_valid & (d_std > p.max_disparity_std)
        else:
            d_mean, d_valid = np.zeros(self._shape), np.zeros(self._shape, bool)
        fraction = float(unstable.mean())
        if fraction > p.max_unstable_fraction:
            rows, cols = np.nonzero(unstable)
            raise ValueError(
                f"background frames are not static: {100 * fraction:.1f}% of the pixels vary more "
                f"than max_chroma_std={p.max_chroma_std} or max_disparity_std={p.max_disparity_std} "
                f"(allowed {100 * p.max_unstable_fraction:.1f}%), in rows {rows.min()}-{rows.max()}, "
                f"columns {cols.min()}-{cols.max()}: is an object moving in view?"
            )
        floor = p.chroma_std_floor ** 2
        sxx, syy = sxx + floor, syy + floor
        det = sxx * syy - sxy * sxy
        inv = np.stack([syy / det, -sxy / det, sxx / det], axis=-1)
        scale = COLOUR_DISC_AREA / (2.0 * np.pi * np.sqrt(det))
        value_mean = value_inv_std = None
        if p.value_std is not None:
            vm = self._v / self.count
            vvar = np.maximum(self._vv / self.count - vm * vm, 0.0)
            value_mean = vm.astype(np.float32)
            value_inv_std = (1.0 / np.sqrt(vvar + p.value_std ** 2)).astype(np.float32)
        return BackgroundModel(
            chroma_mean=mean.astype(np.float32),
            chroma_inv_cov=inv.astype(np.float32),
            chroma_scale=scale.astype(np.float32),
            disparity_mean=np.where(d_valid, d_mean, 0.0).astype(np.float32),
            disparity_valid=d_valid,
            params=p,
            value_mean=value_mean,
            value_inv_std=value_inv_std,
        )


def learn_background(
    frames: Sequence[np.ndarray],
    disparities: Sequence[np.ndarray] | None = None,
    params: BackgroundParams | None = None,
) -> BackgroundModel:
    """Learn the background model from frames with the object out of view (eqs. 9-10).

    Parameters
    ----------
    frames : sequence of N (H, W, 3|4) uint8 RGB(A)
    disparities : sequence of N (H, W) float, or None
        Disparity images (px) of the same frames; <= 0 or non-finite marks invalid pixels.
    params : BackgroundParams, optional

    Raises
    ------
    ValueError
        Fewer than ``min_frames`` frames, mismatched shapes, or frames that are not of a
        static background (see the module notes).
    """
    frames = list(frames)
    if disparities is not None:
        disparities = list(disparities)
        if len(disparities) != len(frames):
            raise ValueError(f"{len(frames)} frames but {len(disparities)} disparity images")
    acc = BackgroundAccumulator(params)
    for k, f in enumerate(frames):
        acc.add(f, None if disparities is None else disparities[k])
    return acc.model()
