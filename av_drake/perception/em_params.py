"""The EM segmenter's parameters (:mod:`av_drake.perception.em_segmenter`, Ude et al. 2008, Sec. 3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from av_drake._checks import check_number, plain_numbers
from av_drake.perception.mask_boundary import check_refine_params

__all__ = ["EmParams"]


@dataclass(frozen=True)
class EmParams:
    """Parameters of the EM segmenter.

    Attributes
    ----------
    max_iterations : int
        EM iterations per frame at most.
    tolerance_px : float
        Stop when neither the centre nor the standard deviations along the image axes
        change by more than this (px) in an iteration.
    initial_std_fraction : float
        Initial object standard deviations as fractions of the image width and height.
    initial_weights : (4,) floats
        Initial ``(w_b, w_h, w_o, w_t)`` (normalised; ``w_h`` is 0 without a hand model).
    estimate_weights : bool
        Re-estimate the mixture weights with eq. 19 (else keep ``initial_weights``).
    min_weight : float
        Floor of every estimated weight, so no process is switched off for good.
    min_object_std_px : float
        Added in quadrature to the object's standard deviations (keeps ``Sigma`` invertible).
    mask_threshold : float
        Threshold on ``P(u | Theta_o)`` for the mask.
    close_kernel_px : int
        Size of the elliptical structuring element of the morphological close (0: none).
    fill_holes : bool
        Fill the mask's holes (see the module notes).
    min_object_pixels : int
        Fewer object pixels than this: no object (see the module notes).
    hand_spread_px : int or None
        Radius (px) of the grey dilation of the hand likelihood (see the module notes);
        None: ``ceil(2 blur_sigma)`` of the background model; 0: none.
    hand_border_px : int
        Growth (px) of the mask into the hand's border band (module notes; 0: off).
    boundary_px, boundary_window_px, boundary_min_contrast :
        The mask's pixels within ``boundary_px`` of its edge decided again by their unsmoothed
        colour (:mod:`~av_drake.perception.mask_boundary`; not in the paper; 0: off). Off, the
        object grows by about the models' smoothing radius (``BackgroundParams.blur_sigma``)
        past its edge: the smoothed border pixels fit no background Gaussian and join it
        (``tests/test_em_segmenter.py``, "a bounded bias"); small objects lose most. The
        learning pipeline sets 2 (``LearningParams.em``).
    """

    max_iterations: int = 10
    tolerance_px: float = 0.05
    initial_std_fraction: float = 0.25
    initial_weights: tuple = (0.5, 0.1, 0.3, 0.1)
    estimate_weights: bool = True
    min_weight: float = 1e-3
    min_object_std_px: float = 1.0
    mask_threshold: float = 0.5
    close_kernel_px: int = 7
    fill_holes: bool = False
    min_object_pixels: int = 30
    hand_spread_px: int | None = None
    hand_border_px: int = 0
    boundary_px: int = 0
    boundary_window_px: int = 7
    boundary_min_contrast: float = 20.0

    def __post_init__(self):
        plain_numbers(self)
        for name, lo in (("max_iterations", 1), ("close_kernel_px", 0), ("min_object_pixels", 0), ("hand_border_px", 0)):
            check_number(f"EmParams.{name}", getattr(self, name), lo, integer=True)
        if self.hand_spread_px is not None:
            check_number("EmParams.hand_spread_px", self.hand_spread_px, 0, integer=True)
        check_number("EmParams.tolerance_px", self.tolerance_px, 0.0)
        check_number("EmParams.initial_std_fraction", self.initial_std_fraction, 0.0, 2.0, open_lo=True)
        check_number("EmParams.mask_threshold", self.mask_threshold, 0.0, 1.0, open_lo=True, open_hi=True)
        check_number("EmParams.min_weight", self.min_weight, 0.0, 0.25, open_lo=True, open_hi=True)
        check_number("EmParams.min_object_std_px", self.min_object_std_px, 0.0, open_lo=True)
        w = np.asarray(self.initial_weights, float)
        if w.shape != (4,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w[2] <= 0 or w[3] <= 0:
            raise ValueError(f"EmParams.initial_weights must be 4 values (b, h, o, t) >= 0 with o, t > 0, "
                             f"got {self.initial_weights!r}")
        check_refine_params(self.boundary_px, self.boundary_window_px, self.boundary_min_contrast)
