"""The time barrier of the active-vision objective (Calli et al. 2018, eq. 16).

f_o = mu_o ln(tau_o - tau_p), tau_p the time since the maximum of f_g was measured "in the
current state of the optimizer" (relaxed near tau_o: linear where the log would fall faster
than the optimizer follows, instead of a cliff to the floor; :func:`time_barrier`); :mod:`av_drake.control.objective` composes it into eq. 14
and says which "state" its ``ObjectiveValue`` uses (the restart, optionally the NN-ESC's
W-switch cycle). Here: the term itself, the tau_p recursion (with an optional noise
threshold on what counts as a new maximum) and a stated rule for (tau_o, mu_o).
"""

from __future__ import annotations

import math

import numpy as np

from av_drake._checks import is_real

#: No barrier term is below this; a non-finite argument gives it.
BARRIER_FLOOR = -10.0


def _log_term(weight: float, margin: float) -> float:
    """weight * ln(margin), BARRIER_FLOOR at or past the bound, never below the floor (eq. 16)."""
    if not math.isfinite(margin) or margin <= 0.0:
        return BARRIER_FLOOR
    return max(weight * math.log(margin), BARRIER_FLOOR)


def time_barrier(tau_p: float, tau_o: float, mu_o: float, max_rate: float = math.inf) -> float:
    """Eq. 16, relaxed: f_o = mu_o ln(tau_o - tau_p) until the log falls at ``max_rate`` per
    second (at the knee tau_p = tau_o - mu_o / max_rate), then on linearly with the log's
    value and slope at the knee: no cliff at tau_o, f_o falls no faster than ``max_rate``
    (the NN-ESC's M, so the peak detector follows it, eq. 4). ``max_rate`` = inf: the log as
    printed up to the horizon and BARRIER_FLOOR at and past it (a cliff of about 10). Never
    below BARRIER_FLOOR."""
    if max_rate < math.inf:
        knee = tau_o - mu_o / max_rate
        if tau_p > knee:
            return max(mu_o * math.log(mu_o / max_rate) - max_rate * (tau_p - knee), BARRIER_FLOOR)
    return _log_term(mu_o, tau_o - tau_p)


def time_since_improvement_step(state: np.ndarray, f_g: float, period_sec: float,
                                threshold: float = 0.0) -> np.ndarray:
    """Advance the (initialized, best f_g, tau_p) state by one sample of f_g.

    A new maximum of f_g (or the first sample) sets tau_p = 0; otherwise tau_p grows by
    ``period_sec``. With ``threshold`` > 0 a sample is a new maximum only when it exceeds the
    best by more than ``threshold`` (eq. 16 under noise: a noisy sample a little above the
    best is no progress); smaller rises leave the best and tau_p's growth unchanged. A
    non-finite f_g is no measurement of the maximum, so only time advances (once initialised).

    Parameters
    ----------
    state : (3,) float array
        [initialized (0/1), best f_g so far, tau_p (s)].
    f_g : float
    period_sec : float
    threshold : float, >= 0

    Returns
    -------
    (3,) float array, the next state.
    """
    initialized, best, tau_p = float(state[0]), float(state[1]), float(state[2])
    if math.isfinite(f_g) and (initialized < 0.5 or f_g > best + threshold):
        return np.array([1.0, f_g, 0.0])
    if initialized < 0.5:
        return np.array([0.0, 0.0, 0.0])
    return np.array([1.0, best, tau_p + period_sec])


def time_barrier_for_arc(arc: float, speed: float, period_sec: float, drop: float) -> tuple[float, float]:
    """(tau_o, mu_o) of eq. 16 by a stated rule: the horizon is the time to travel ``arc`` at
    ``speed`` (tau_o = arc / speed, both in metres along the sphere and m/s), and f_o has
    fallen by ``drop`` (e.g. the NN-ESC's Delta, so its W switch fires) one sample before
    the horizon: mu_o ln(tau_o / h) = drop, h = ``period_sec``.
    """
    for name, v in (("arc", arc), ("speed", speed), ("period_sec", period_sec), ("drop", drop)):
        if not (is_real(v) and math.isfinite(v) and v > 0):
            raise ValueError(f"time_barrier_for_arc needs {name} finite and > 0, got {v!r}")
    tau_o = float(arc) / float(speed)
    if not tau_o > 2.0 * period_sec:
        raise ValueError(f"time_barrier_for_arc: the arc takes {tau_o!r} s, less than two samples of {period_sec!r} s")
    return tau_o, float(drop) / math.log(tau_o / period_sec)
