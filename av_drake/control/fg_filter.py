"""The optional low-pass filter on the success value f_g before eq. 14 (Calli et al. 2018).

Eq. 4 asks the objective to change slower than the peak detector can follow, |df/dt| < M
(0.2 per second with the recognition parameters), and the hysteresis widths delta_1 < ... <
Delta (0.08 ... 0.17) only make sense above the objective's noise. The bag-of-features f_g of
a moving camera violates both by an order of magnitude (``av-drake recognize --trace``: the
sample-to-sample change of f_g has a standard deviation of about 0.5, and 70% of the changes
exceed Delta; docs/recognition_studies.md, "Why the NN-ESC walks away from good views"). With
``ObjectiveParams.fg_time_constant`` = tau > 0, f_g passes a first-order low-pass filter
(:func:`filter_fg_step`, gain a = 1 - exp(-h / tau): the same discretisation as the
recognizer's filter on the class probabilities) before eq. 14. The barriers are not filtered
(the workspace barrier's turn-back derivation in :mod:`av_drake.control.objective` assumes the NN-ESC sees them without
lag); the time barrier's "maximum of f_g" is that of the filtered f_g; a restart (a new best
class, whose score is another class's) restarts the filter at the new f_g. White noise of
standard deviation sigma leaves the filter with sigma sqrt(a / (2 - a))
(:func:`filtered_noise_ratio`). The paper has no such filter on f_g (it filters the class
probabilities only).

Pure functions (no Drake); :class:`~av_drake.control.objective.ObjectiveValue` holds the
filter's state ``[initialized, filtered f_g]`` in its Context.
"""

from __future__ import annotations

import math

import numpy as np

from av_drake._checks import is_real

__all__ = ["fg_filter_gain", "filter_fg_step", "filtered_noise_ratio"]


def fg_filter_gain(time_constant: float, period_sec: float) -> float:
    """Gain alpha = 1 - exp(-h / tau) of the discretised first-order f_g filter (1 for tau = 0)."""
    if time_constant == 0.0:
        return 1.0
    return float(1.0 - math.exp(-period_sec / time_constant))


def filtered_noise_ratio(gain: float) -> float:
    """Standard deviation of the filtered f_g over that of white noise on f_g: sqrt(a / (2 - a))
    (the stationary variance of y_k = (1 - a) y_k-1 + a x_k is a / (2 - a) times x's)."""
    if not (is_real(gain) and 0.0 < gain <= 1.0):
        raise ValueError(f"filter gain must be in (0, 1], got {gain!r}")
    return math.sqrt(gain / (2.0 - gain))


def filter_fg_step(state: np.ndarray, f_g: float, gain: float) -> tuple[float, np.ndarray]:
    """One sample of the f_g low-pass filter: (filtered f_g, next state).

    ``state`` (2,) = [initialized (0/1), filtered f_g before this sample]. The first finite
    sample starts the filter at f_g (no arbitrary prior); then y_k = y_k-1 + gain (f_g - y_k-1),
    the exact discretisation of tau dy/dt = f_g - y with f_g held over a period (the same filter
    as the recognizer's on the probabilities). A non-finite f_g is returned as it is (the NN-ESC
    skips it) and leaves the state unchanged.
    """
    initialized, y = float(state[0]), float(state[1])
    if not math.isfinite(f_g):
        return f_g, np.array([initialized, y])
    y_next = f_g if initialized < 0.5 else y + gain * (f_g - y)
    return y_next, np.array([1.0, y_next])
