"""Perturbation-based extremum seeking controller, 2-D, with the same ports as ``NnEsc``.

The classic sinusoidal ESC (Ariyur & Krstic, "Real-Time Optimization by Extremum-Seeking
Control", 2003, ch. 1 and 5) in discrete time at ``period_sec``, for a plant that integrates
the velocity the controller outputs (x' = u, as the camera on the viewsphere):

* dither: the position is perturbed by a_i sin(omega_i t) on axis i, at distinct frequencies
  so the two gradient components separate; as velocity that is a_i omega_i cos(omega_i t);
* high-pass filter (first order, cutoff ``omega_h``) removes the mean of f:
  y_k = alpha (y_k-1 + f_k - f_k-1), alpha = 1 / (1 + omega_h h);
* demodulation by sin(omega_i t_k) and a first-order low-pass filter (cutoff ``omega_l``)
  give xi_i, an estimate of (a_i / 2) df/dx_i; scaled by 2 / a_i it estimates the gradient;
* integrator gain k: the estimate of the optimum moves at k * grad (the plant is the
  integrator), so the velocity is u = k * grad_estimate + dither velocity;
* the velocity is clipped to norm ``max_speed``, by default 0.03 m/s, so that it moves at a
  speed comparable to the NN-ESC (U = 0.02 m/s per axis, and the dither alone reaches
  a omega = 0.0126 / 0.0173 m/s).

Timing: as ``NnEsc``, the velocity after the update at t_k uses the measurement at t_k; the
dither phase is t_k = k h counted from the (re)initialisation. ``cycles`` counts restarts
(a perturbation ESC has no discrete cycles), so it is 0 in a run that never restarts.
A non-finite measurement is skipped (previous velocity held, ``invalid_samples`` + 1).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from av_drake.control._stepped_system import SteppedOptimizerSystem
from av_drake._checks import check_period, is_real, plain_numbers

__all__ = ["PerturbationEsc", "PerturbationEscCore", "PerturbationEscParams"]

_INIT, _K, _FPREV, _HP, _LX, _LY, _UX, _UY, _RESTARTS, _INVALID = range(10)
STATE_SIZE = 10


@dataclasses.dataclass(frozen=True)
class PerturbationEscParams:
    """Parameters of the 2-D perturbation ESC.

    Attributes
    ----------
    amplitude : (float, float)
        Dither amplitudes a_i (m) in position.
    omega : (float, float)
        Dither frequencies (rad/s), distinct and below the Nyquist rate pi / period_sec.
    omega_h : float
        High-pass cutoff (rad/s), below the dither frequencies.
    omega_l : float
        Low-pass cutoff (rad/s), below the dither frequencies.
    gain : float
        Integrator gain k (m/s per unit gradient).
    max_speed : float
        Norm limit of the output velocity (m/s).
    """

    amplitude: tuple = (0.005, 0.004)
    omega: tuple = (2.0 * math.pi * 0.5, 2.0 * math.pi * 0.8)
    omega_h: float = 0.5
    omega_l: float = 0.3
    gain: float = 0.004
    max_speed: float = 0.03

    def __post_init__(self):
        plain_numbers(self)
        for name in ("amplitude", "omega"):
            value = getattr(self, name)
            if len(value) != 2 or not all(
                is_real(v) and math.isfinite(v) and v > 0 for v in value
            ):
                raise ValueError(
                    f"PerturbationEscParams.{name} must be two finite values > 0, got {value!r}"
                )
        if self.omega[0] == self.omega[1]:
            raise ValueError(f"PerturbationEscParams.omega must be distinct, got {self.omega!r}")
        for name in ("omega_h", "omega_l", "gain", "max_speed"):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"PerturbationEscParams.{name} must be finite and > 0, got {value!r}")
        if max(self.omega_h, self.omega_l) >= min(self.omega):
            raise ValueError(
                "PerturbationEscParams needs omega_h and omega_l below the dither frequencies, "
                f"got omega_h={self.omega_h!r}, omega_l={self.omega_l!r}, omega={self.omega!r}"
            )


def _check(params, period_sec) -> float:
    """Validate the pair; return period_sec as float."""
    if not isinstance(params, PerturbationEscParams):
        raise ValueError(f"params must be a PerturbationEscParams, got {params!r}")
    period_sec = check_period(period_sec)
    if max(params.omega) >= math.pi / period_sec:
        raise ValueError(
            f"dither omega={params.omega!r} must be below the Nyquist rate "
            f"pi/period_sec={math.pi / period_sec:.3f} rad/s"
        )
    return period_sec


def step_state(params: PerturbationEscParams, period_sec: float, x: np.ndarray, f: float) -> np.ndarray:
    """One sample as a pure function of the flat state (shape (10,)); returns the next state.

    ``x_next[6:8]`` is the velocity to hold until the next sample.
    """
    x_next = np.array(x, dtype=float, copy=True)
    if not math.isfinite(f):
        x_next[_INVALID] += 1.0
        return x_next
    h = period_sec
    a = np.asarray(params.amplitude, dtype=float)
    w = np.asarray(params.omega, dtype=float)
    if x[_INIT] < 0.5:
        k, f_prev, hp, lp = 0, f, 0.0, np.zeros(2)
        x_next[_INIT] = 1.0
    else:
        k, f_prev, hp, lp = int(x[_K]), x[_FPREV], x[_HP], x[_LX:_LY + 1]
    t = k * h
    alpha = 1.0 / (1.0 + params.omega_h * h)
    hp = alpha * (hp + f - f_prev)  # high-pass: remove the mean objective
    beta = params.omega_l * h / (1.0 + params.omega_l * h)
    lp = lp + beta * (hp * np.sin(w * t) - lp)  # demodulate, then low-pass
    grad = 2.0 * lp / a
    u = params.gain * grad + a * w * np.cos(w * t)
    speed = float(np.linalg.norm(u))
    if speed > params.max_speed:
        u = u * (params.max_speed / speed)
    x_next[_K] = k + 1
    x_next[_FPREV] = f
    x_next[_HP] = hp
    x_next[_LX:_LY + 1] = lp
    x_next[_UX:_UY + 1] = u
    return x_next


def restart_state(x: np.ndarray) -> np.ndarray:
    """State after a restart: filters and dither phase cleared, restart counted."""
    x_next = np.zeros(STATE_SIZE)
    x_next[_RESTARTS] = x[_RESTARTS] + 1.0
    x_next[_INVALID] = x[_INVALID]
    return x_next


class PerturbationEscCore:
    """Pure-numpy 2-D perturbation ESC: ``step(f) -> u`` (shape (2,))."""

    def __init__(self, params: PerturbationEscParams = PerturbationEscParams(), period_sec: float = 0.1):
        self._period = _check(params, period_sec)
        self._params = params
        self._x = np.zeros(STATE_SIZE)

    def step(self, f: float) -> np.ndarray:
        """Feed one measurement; return the velocity reference, shape (2,)."""
        self._x = step_state(self._params, self._period, self._x, float(f))
        return self._x[_UX:_UY + 1].copy()

    def reset(self) -> None:
        """Restart (as the LeafSystem's ``restart`` input): counted in ``cycles``."""
        self._x = restart_state(self._x)

    def step_state(self, x: np.ndarray, f: float) -> np.ndarray:
        return step_state(self._params, self._period, np.asarray(x, dtype=float), float(f))

    def pack(self) -> np.ndarray:
        return self._x.copy()

    @property
    def gradient_estimate(self) -> np.ndarray:
        """Current demodulated gradient estimate, shape (2,)."""
        return 2.0 * self._x[_LX:_LY + 1] / np.asarray(self._params.amplitude, dtype=float)

    @property
    def cycles(self) -> int:
        """Number of restarts."""
        return int(self._x[_RESTARTS])

    @property
    def invalid_samples(self) -> int:
        return int(self._x[_INVALID])


class PerturbationEsc(SteppedOptimizerSystem):
    """Perturbation ESC as a Drake system, a drop-in for ``NnEsc``.

    .. pydrake_system::

        name: PerturbationEsc
        input_ports:
        - objective
        - restart (optional)
        output_ports:
        - velocity
        - cycles

    Same ports, timing and restart semantics as ``NnEsc``; ``cycles`` is the number of
    restarts. The state (filters, dither phase, held velocity) is discrete state updated
    every ``period_sec`` from t = 0.
    """

    def __init__(self, params: PerturbationEscParams = PerturbationEscParams(), *, period_sec: float = 0.1):
        super().__init__(params=params, period_sec=_check(params, period_sec), x0=np.zeros(STATE_SIZE),
                         step=step_state, restart=restart_state,
                         velocity_slice=slice(_UX, _UY + 1), cycles_index=_RESTARTS)
