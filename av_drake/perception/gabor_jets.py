"""Ellipse-normalised snapshots and Gabor-jet features (Ude et al. 2008, Sec. 4, eq. 20).

1. :func:`warp_snapshot`: the object's enclosing ellipse (from the segmenter's mean and
   covariance) is mapped onto the inscribed ellipse of a 160 x 120 window with
   ``cv2.warpAffine``; pixels outside the ellipse (or outside the camera image) are
   excluded; grayscale.  This normalises scale and planar rotation (Sec. 4).
2. :class:`GaborJets`: complex Gabor kernels (eq. 20) at 5 wavelengths x 8 orientations,
   ``k_nu = k_max 2^(-nu/2)``, ``phi_mu = mu pi / 8``, sampled on a fixed 6-pixel grid inside
   the window's ellipse; each jet (the 40 coefficients of one grid point) is normalised.

Choices the paper leaves open
-----------------------------
* The enclosing ellipse has semi-axes ``2 sqrt(lambda_i)`` of the covariance's eigenvalues:
  the ellipse whose uniformly filled area has that covariance.  The major axis is mapped to
  the window's horizontal axis, pointing right (the sign of an eigenvector is arbitrary; a
  rotation by 180 degrees stays ambiguous, as it must without more knowledge), without
  mirroring.
* ``k_max = pi / 2`` and ``sigma = 2 pi`` are Wiskott et al.'s values (the paper's ref. 18);
  the paper prints ``k_nu = 2^(-(nu+2)/2)`` without Wiskott's factor pi.
* ``mask_object`` (an option, off by default: the paper's window): when the object mask is given,
  the pixels inside the ellipse but off the mask (the hand holding the object, the
  background around it) are excluded too.  The paper keeps them: on one robot, the hand
  and the backdrop are alike in every object's snapshots and the SVM learns to ignore
  them; but a classifier learned in the hand before a textured wall and used on another
  camera (the UR5's viewsphere, a platform, no hand) sees other pixels there.
* Excluded pixels are set to the mean grey of the ellipse's pixels before filtering; the
  kernels have zero DC response (eq. 20's second term), so this puts no step at the ellipse's
  border that a constant could cause, and a global brightness scaling scales every jet.
* Features are the magnitudes of the complex coefficients (as in Wiskott's jet similarity),
  each jet divided by its Euclidean norm, so the feature vector is invariant to brightness
  scaling.  The grid: pixels ``(2 + 6 i, 2 + 6 j)`` whose normalised ellipse radius is at
  most ``grid_radius`` (0.975 keeps jets off the border): 400 points, 16,000 values
  (the paper: 402 points, 16,080).

Colour (an option, not in the paper)
------------------------------------
The paper's jets are grey.  With ``colour_weight = w > 0`` a colour block is appended: the
hue-saturation histogram of the window's pixels inside the ellipse (the same pixels as the
jets'), :data:`COLOUR_BINS` bins: one for the greys (saturation below
:data:`GREY_SATURATION`) and :data:`HUE_BINS` hues (linearly interpolated between adjacent
bins) at two saturation levels.  Hue and saturation do not change when a light scales the
brightness, and the histogram does not change with the window's planar rotation.  The
block is the square root of the normalised histogram (unit norm: the Hellinger embedding,
so Euclidean distances are Hellinger distances) times ``w sqrt(G)``, G grid points: the jets
(G unit vectors) have norm ``sqrt(G)``, the colour block ``w`` times that.

Speed
-----
The window is filtered in the Fourier domain: one FFT of the padded window, a product with
the 40 precomputed kernel spectra, and, since only every 6th pixel is needed, the product
spectrum is folded 6 x 6 (aliasing is exactly the spectrum of the subsampled response)
before 40 small inverse FFTs.  A kernel's spectrum is a Gaussian around its wave vector,
so only its entries above 1e-6 of its peak are kept (a sparse product and a scatter-add
fold); the jets then equal the direct convolution to about 1e-6.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import scipy.fft

HUE_BINS = 12
GREY_SATURATION = 0.2  # below: a grey (its hue is noise)
COLOUR_BINS = 1 + 2 * HUE_BINS
_PAD = (192, 240)  # padded FFT size (rows, cols): multiples of the grid step, >= window + 4 kernel sigmas
_SPECTRUM_TOL = 1e-6  # kernel spectrum entries below this fraction of their peak are dropped


@dataclass(frozen=True)
class GaborParams:
    """Window, grid and kernels (Sec. 4, eq. 20).

    Attributes
    ----------
    width, height : int
        Warped window size (paper: 160 x 120).
    grid_step : int
        Grid spacing (px, paper: 6).
    grid_radius : float
        Grid points lie within this normalised radius of the window's inscribed ellipse.
    num_wavelengths, num_orientations : int
        Paper: 5 and 8 (jets of 40 coefficients).
    k_max : float
        ``k_0`` (rad/px); ``k_nu = k_max 2^(-nu/2)``.
    sigma : float
        Eq. 20's ``sigma`` (the envelope's width in wavelengths times 2 pi).
    ellipse_scale : float
        Enclosing-ellipse semi-axes in standard deviations (2: a filled ellipse's outline).
    mask_object : bool
        Exclude the ellipse's pixels off the object mask, when a mask is given (see the
        module notes; False: the paper's window, every pixel inside the ellipse).
    colour_weight : float
        Weight of the appended colour block (module notes); 0: grey jets only (the paper).
    """

    width: int = 160
    height: int = 120
    grid_step: int = 6
    grid_radius: float = 0.975
    num_wavelengths: int = 5
    num_orientations: int = 8
    k_max: float = np.pi / 2.0
    sigma: float = 2.0 * np.pi
    ellipse_scale: float = 2.0
    mask_object: bool = False
    colour_weight: float = 0.0

    def __post_init__(self):
        if not (np.isfinite(self.colour_weight) and self.colour_weight >= 0.0):
            raise ValueError(f"colour_weight must be >= 0, got {self.colour_weight!r}")
        if not (self.width > 0 and self.height > 0 and self.grid_step > 0):
            raise ValueError(f"window and grid must be positive, got {self.width}x{self.height}/{self.grid_step}")
        if not 0.0 < self.grid_radius <= 1.0:
            raise ValueError(f"grid_radius must be in (0, 1], got {self.grid_radius!r}")
        if self.num_wavelengths < 1 or self.num_orientations < 1:
            raise ValueError("num_wavelengths and num_orientations must be >= 1")
        if not (self.k_max > 0 and self.sigma > 0 and self.ellipse_scale > 0):
            raise ValueError(f"k_max, sigma, ellipse_scale must be positive, got "
                             f"{self.k_max}, {self.sigma}, {self.ellipse_scale}")


def gabor_kernel(k_nu: float, phi_mu: float, sigma: float, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Eq. 20 at offsets (x, y) (any shape, px): complex ``Phi_{mu,nu}(x)``.

    ``Phi = |k|^2 / sigma^2 exp(-|k|^2 |x|^2 / (2 sigma^2)) (exp(i k.x) - exp(-sigma^2 / 2))``
    with ``k = k_nu (cos phi_mu, sin phi_mu)``.
    """
    k2 = k_nu * k_nu
    kx, ky = k_nu * np.cos(phi_mu), k_nu * np.sin(phi_mu)
    envelope = (k2 / sigma ** 2) * np.exp(-k2 * (x * x + y * y) / (2.0 * sigma ** 2))
    return envelope * (np.exp(1j * (kx * x + ky * y)) - np.exp(-sigma ** 2 / 2.0))


def wave_vectors(params: GaborParams) -> list[tuple[float, float]]:
    """The (k_nu, phi_mu) pairs, wavelength-major: index ``nu * num_orientations + mu``."""
    return [(params.k_max * 2.0 ** (-nu / 2.0), mu * np.pi / params.num_orientations)
            for nu in range(params.num_wavelengths) for mu in range(params.num_orientations)]


def ellipse_of(covariance, scale: float = 2.0):
    """Semi-axes (major, minor) and unit axis directions (2, 2) (columns) of the enclosing ellipse."""
    cov = np.asarray(covariance, float)
    if cov.shape == (3,):
        cov = np.array([[cov[0], cov[1]], [cov[1], cov[2]]])
    if cov.shape != (2, 2) or not np.all(np.isfinite(cov)):
        raise ValueError(f"covariance must be a finite (2, 2) or (3,) array, got {np.asarray(covariance)!r}")
    evals, evecs = np.linalg.eigh(cov)
    if evals[0] <= 0.0:
        raise ValueError(f"covariance must be positive definite, got eigenvalues {evals}")
    major = evecs[:, 1] if evecs[0, 1] >= 0 else -evecs[:, 1]
    minor = np.array([-major[1], major[0]])  # rotation by +90 deg: no mirroring
    return scale * np.sqrt(evals[::-1]), np.stack([major, minor], axis=1)


def ellipse_affine(center, covariance, params: GaborParams | None = None, rotate_deg: float = 0.0) -> np.ndarray:
    """(2, 3) affine map window (col, row) -> image (col, row) taking the window's inscribed
    ellipse onto the object's enclosing ellipse (for ``cv2.WARP_INVERSE_MAP``).

    ``rotate_deg``: the ellipse's axes turned by this angle in the image before the map (the
    window then shows the object turned by ``-rotate_deg``; 180 is the other choice of the
    major axis's sign, see the module notes)."""
    p = params or GaborParams()
    axes, dirs = ellipse_of(covariance, p.ellipse_scale)
    if rotate_deg:
        t = np.deg2rad(float(rotate_deg))
        dirs = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]) @ dirs
    c = np.asarray(center, float)
    wc = np.array([(p.width - 1) / 2.0, (p.height - 1) / 2.0])
    a = dirs @ np.diag([axes[0] / (p.width / 2.0), axes[1] / (p.height / 2.0)])
    return np.hstack([a, (c - a @ wc)[:, None]])


def window_ellipse(params: GaborParams | None = None) -> np.ndarray:
    """(height, width) normalised radius of each window pixel w.r.t. the inscribed ellipse."""
    p = params or GaborParams()
    yy, xx = np.mgrid[0:p.height, 0:p.width]
    return np.hypot((xx - (p.width - 1) / 2.0) / (p.width / 2.0), (yy - (p.height - 1) / 2.0) / (p.height / 2.0))


def to_gray(image) -> np.ndarray:
    """(H, W) uint8 grey of an (H, W) or (H, W, 3|4) uint8 RGB(A) image."""
    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (3, 4)):
        raise ValueError(f"image must be uint8 (H, W) or (H, W, 3|4), got shape={a.shape} dtype={a.dtype}")
    return a if a.ndim == 2 else cv2.cvtColor(np.ascontiguousarray(a[..., :3]), cv2.COLOR_RGB2GRAY)


def warp_snapshot(image, center, covariance, params: GaborParams | None = None, mask=None,
                  rotate_deg: float = 0.0):
    """Warp the object's enclosing ellipse onto the window's inscribed ellipse (Sec. 4).

    Parameters
    ----------
    image : (H, W) or (H, W, 3|4) uint8
    center : (2,) float, (column, row)
    covariance : (2, 2) or (3,) float (px^2), e.g. the EM segmenter's
    params : GaborParams, optional
    mask : (H, W) array, optional
        The object mask (non-zero on the object); with ``params.mask_object`` the window's
        pixels off it are excluded too (if that leaves none, the mask is ignored).
    rotate_deg : float
        See :func:`ellipse_affine` (training-view augmentation).

    Returns
    -------
    gray : (height, width) float32 grey values, 0 outside ``inside``
    inside : (height, width) bool, inside the ellipse and the camera image
    """
    p = params or GaborParams()
    gray = to_gray(image)
    m = ellipse_affine(center, covariance, p, rotate_deg)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    warped = cv2.warpAffine(gray, m, (p.width, p.height), flags=flags, borderMode=cv2.BORDER_CONSTANT)
    valid = cv2.warpAffine(np.full(gray.shape, 255, np.uint8), m, (p.width, p.height), flags=flags,
                           borderMode=cv2.BORDER_CONSTANT)
    inside = (window_ellipse(p) <= 1.0) & (valid == 255)
    if mask is not None and p.mask_object:
        m_img = np.asarray(mask)
        if m_img.shape != gray.shape:
            raise ValueError(f"mask must be {gray.shape} like the image, got {m_img.shape}")
        on = cv2.warpAffine((m_img > 0).astype(np.uint8) * 255, m, (p.width, p.height),
                            flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT) > 0
        if np.any(inside & on):
            inside &= on
    return np.where(inside, warped.astype(np.float32), np.float32(0.0)), inside


def colour_histogram(rgb, inside) -> np.ndarray:
    """(COLOUR_BINS,) float32 unit-norm square root of the hue-saturation histogram of the
    pixels ``inside`` (H, W) bool of the uint8 RGB image ``rgb`` (H, W, 3) (module notes)."""
    rgb = np.ascontiguousarray(np.asarray(rgb)[..., :3])
    if rgb.dtype != np.uint8 or rgb.ndim != 3:
        raise ValueError(f"colour_histogram needs an (H, W, 3) uint8 image, got {rgb.shape} {rgb.dtype}")
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[inside]
    if hsv.shape[0] == 0:
        return np.zeros(COLOUR_BINS, np.float32)
    sat = hsv[:, 1].astype(np.float32) / 255.0
    hue = hsv[:, 0].astype(np.float32) * (HUE_BINS / 180.0) - 0.5  # bin centres at integers
    lo = np.floor(hue)
    frac = hue - lo
    lo = lo.astype(np.int64) % HUE_BINS
    hi = (lo + 1) % HUE_BINS
    grey = sat < GREY_SATURATION
    level = (sat >= 0.5).astype(np.int64)
    hist = np.zeros(COLOUR_BINS)
    hist[0] = grey.sum()
    c = ~grey
    base = 1 + level[c] * HUE_BINS
    np.add.at(hist, base + lo[c], 1.0 - frac[c])
    np.add.at(hist, base + hi[c], frac[c])
    return np.sqrt(hist / hist.sum()).astype(np.float32)


def snapshot_colour(image, center, covariance, params: GaborParams | None = None, mask=None,
                    rotate_deg: float = 0.0) -> np.ndarray:
    """:func:`colour_histogram` of the window :func:`warp_snapshot` makes (same pixels), unweighted."""
    p = params or GaborParams()
    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValueError(f"the colour block needs an (H, W, 3|4) uint8 RGB image, got {a.shape} {a.dtype}")
    _, inside = warp_snapshot(a, center, covariance, p, mask, rotate_deg)
    m = ellipse_affine(center, covariance, p, rotate_deg)
    rgb = cv2.warpAffine(np.ascontiguousarray(a[..., :3]), m, (p.width, p.height),
                         flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT)
    return colour_histogram(rgb, inside)


def weighted_colour(colour, params: GaborParams, num_points: int) -> np.ndarray:
    """The colour block as appended to the jets: ``colour_weight sqrt(G)`` times the histogram(s)."""
    return np.asarray(colour, np.float32) * np.float32(params.colour_weight * np.sqrt(num_points))


class GaborJets:
    """Gabor-jet features of warped snapshots (eq. 20); build once, call per snapshot."""

    def __init__(self, params: GaborParams | None = None):
        p = self.params = params or GaborParams()
        s = p.grid_step
        hp, wp = _PAD
        if hp % s or wp % s or hp < p.height + 60 or wp < p.width + 60:
            raise ValueError(f"window {p.width}x{p.height} with grid step {s} does not fit the FFT size {_PAD}")
        radius = window_ellipse(p)
        rows, cols = np.mgrid[2:p.height:s, 2:p.width:s]
        keep = radius[rows, cols] <= p.grid_radius
        self.grid = np.stack([cols[keep], rows[keep]], axis=1)  # (G, 2) (column, row)
        # place the window in the pad so that grid pixels fall on multiples of the step
        self._offset = ((-2) % s, (-2) % s)
        oy, ox = self._offset
        self._grid_sub = ((self.grid[:, 1] + oy) // s, (self.grid[:, 0] + ox) // s)
        # kernel spectra on the torus (offsets wrapped to [-P/2, P/2))
        yy = np.fft.fftfreq(hp, 1.0 / hp)[:, None]
        xx = np.fft.fftfreq(wp, 1.0 / wp)[None, :]
        spectra = scipy.fft.fft2(np.stack([gabor_kernel(k, phi, p.sigma, xx, yy) for k, phi in wave_vectors(p)]))
        self.num_jets = spectra.shape[0]
        # Each spectrum is a Gaussian around its wave vector: keep the entries above
        # _SPECTRUM_TOL of its peak, with the folded (subsampled) bin each one adds to.
        mh, mw = hp // s, wp // s
        rows, cols = np.mgrid[0:hp, 0:wp]
        folded_bin = ((rows % mh) * mw + cols % mw).ravel()
        sel, vals, target = [], [], []
        for j, spec in enumerate(spectra.reshape(self.num_jets, -1)):
            keep = np.flatnonzero(np.abs(spec) > _SPECTRUM_TOL * np.abs(spec).max())
            sel.append(keep)
            vals.append(spec[keep])
            target.append(j * mh * mw + folded_bin[keep])
        self._sel = np.concatenate(sel)
        self._vals = np.concatenate(vals).astype(np.complex64)
        self._target = np.concatenate(target)
        self._folded_shape = (self.num_jets, mh, mw)

    @property
    def num_points(self) -> int:
        return int(self.grid.shape[0])

    @property
    def num_features(self) -> int:
        """Jets (G x J) plus the colour block's COLOUR_BINS when ``colour_weight > 0``."""
        return self.num_points * self.num_jets + (COLOUR_BINS if self.params.colour_weight > 0 else 0)

    def responses(self, gray: np.ndarray, inside: np.ndarray) -> np.ndarray:
        """Complex jets (G, J) of a warped window: the convolution with each kernel at the grid."""
        p, s = self.params, self.params.grid_step
        if gray.shape != (p.height, p.width) or inside.shape != gray.shape:
            raise ValueError(f"window must be ({p.height}, {p.width}), got {gray.shape} and {inside.shape}")
        if not inside.any():
            raise ValueError("the window has no pixel inside the ellipse")
        g = np.where(inside, gray - gray[inside].mean(), 0.0).astype(np.float32)
        hp, wp = _PAD
        padded = np.zeros(_PAD, np.float32)
        oy, ox = self._offset
        padded[oy:oy + p.height, ox:ox + p.width] = g
        spectrum = scipy.fft.fft2(padded, workers=1).ravel()
        product = self._vals * spectrum[self._sel]
        n_bins = int(np.prod(self._folded_shape))
        folded = (np.bincount(self._target, product.real, minlength=n_bins)
                  + 1j * np.bincount(self._target, product.imag, minlength=n_bins)).reshape(self._folded_shape)
        sub = scipy.fft.ifft2(folded, axes=(1, 2), workers=1) / (s * s)
        return sub[:, self._grid_sub[0], self._grid_sub[1]].T

    def features(self, gray: np.ndarray, inside: np.ndarray) -> np.ndarray:
        """(G * J,) float32: per-jet normalised magnitudes, grid-point-major."""
        mag = np.abs(self.responses(gray, inside))
        norms = np.linalg.norm(mag, axis=1, keepdims=True)
        eps = np.float32(1e-3) * max(float(norms.max()), 1e-30)
        return (mag / (norms + eps)).astype(np.float32).ravel()

    def snapshot_features(self, image, center, covariance, mask=None, rotate_deg: float = 0.0) -> np.ndarray:
        """Warp (:func:`warp_snapshot`, with the optional object ``mask`` and ``rotate_deg``) and
        describe one camera image (with the colour block if ``colour_weight > 0``)."""
        jets = self.features(*warp_snapshot(image, center, covariance, self.params, mask, rotate_deg))
        if self.params.colour_weight <= 0:
            return jets
        colour = snapshot_colour(image, center, covariance, self.params, mask, rotate_deg)
        return np.concatenate([jets, weighted_colour(colour, self.params, self.num_points)])
