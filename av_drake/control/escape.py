"""A coverage escape leg for a local viewpoint search (not in either paper).

The NN-ESC (Calli et al. 2018) is a local search: where the objective is flat (the view is
occluded and every nearby view scores alike) its W switch fires on the noise and it turns
every few samples, covering little of the viewsphere in a run's budget. The time barrier
(eq. 16) lowers the objective when no progress is made, but the NN-ESC answers that, too,
by turning. ``StallEscape`` sits between an optimizer's velocity and the viewsphere and adds
one global element:

* **stall**: the objective J (what the optimizer sees) has not risen above its best so far by
  more than ``threshold`` for ``stall_sec``;
* **escape leg**: then, for ``leg_sec`` at the optimizer's speed, the camera travels straight
  along the one of ``num_directions`` headings whose leg ends in the least visited place (the
  smallest density of the viewpoints visited so far, on the leg's length scale), among the
  ends at least ``margin_rad`` inside the workspace bounds and, where there are such, at least
  ``clear_m`` along the sphere (the workspace barrier's onset: an end nearer a bound is a view
  whose objective the barrier lowers, so the optimizer is pushed off it at once); the leg ends early when J rises
  above its best by more than ``threshold`` (progress: the optimizer takes over there), and
  the stall clock restarts.

Everything it uses is the optimizer's own signal and the camera's own path: no model of
the task or the scene. With ``stall_sec`` above the run's budget it never acts.

It never settles: at a maximum the objective cannot rise by ``threshold`` any more, so after
``stall_sec`` a leg leaves it, by design (the recognition loop's supervisor ends a run at its
95%). A climb that gains less than ``threshold`` in ``stall_sec`` is cut the same way
(``examples/viewsphere_search.py --stall-sec 5`` on a smooth toy).
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from av_drake._checks import check_period, is_integer, is_real, plain_numbers

#: Viewpoints kept for the coverage (a ring buffer; 7 Hz x 30 s is 210).
HISTORY = 1024
# State layout: scalars, then HISTORY (azimuth, elevation) pairs.
_INIT, _BEST, _STALL, _LEFT, _THETA, _COUNT, _ESCAPES = range(7)
_SCALARS = 7


@dc.dataclass(frozen=True)
class EscapeParams:
    """Parameters of :class:`StallEscape` (s, m/s, rad; see the module notes).

    ``threshold`` is in the objective's units (the NN-ESC's delta_1, a few noise standard
    deviations of f_g, is the natural choice); ``speed`` the leg's (the optimizer's U).
    ``clear_m`` (m along the sphere, 0: off): a leg ends at least this far inside every bound
    when any of the headings allows it (the recognition loop passes the workspace barrier's
    onset, so legs end where the barrier is zero); otherwise ``margin_rad`` alone applies.
    """

    stall_sec: float
    leg_sec: float
    threshold: float
    speed: float
    radius: float
    elevation_limits: tuple
    azimuth_limits: tuple
    margin_rad: float = 0.05
    num_directions: int = 16
    clear_m: float = 0.0

    def __post_init__(self):
        plain_numbers(self)
        for name in ("stall_sec", "leg_sec", "speed", "radius"):
            v = getattr(self, name)
            if not (is_real(v) and math.isfinite(v) and v > 0):
                raise ValueError(f"EscapeParams.{name} must be finite and > 0, got {v!r}")
        for name in ("threshold", "margin_rad", "clear_m"):
            v = getattr(self, name)
            if not (is_real(v) and math.isfinite(v) and v >= 0):
                raise ValueError(f"EscapeParams.{name} must be finite and >= 0, got {v!r}")
        if not (is_integer(self.num_directions) and self.num_directions >= 4):
            raise ValueError(f"EscapeParams.num_directions must be an int >= 4, got {self.num_directions!r}")
        for name in ("elevation_limits", "azimuth_limits"):
            limits = getattr(self, name)
            if not (isinstance(limits, (tuple, list)) and len(limits) == 2 and all(is_real(v) for v in limits)):
                raise ValueError(f"EscapeParams.{name} must be (lo, hi) in rad, got {limits!r}")
            lo, hi = limits
            if not (math.isfinite(lo) and math.isfinite(hi) and hi - lo > 2 * self.margin_rad):
                raise ValueError(f"EscapeParams.{name} must be finite with hi - lo > 2 margin_rad, "
                                 f"got {(lo, hi)!r} and margin_rad {self.margin_rad!r}")
        lo, hi = self.elevation_limits
        if not -math.pi / 2 <= lo < hi <= math.pi / 2:
            raise ValueError(f"EscapeParams.elevation_limits must lie within the poles (+-pi/2 rad), got {(lo, hi)!r}")


def initial_state() -> np.ndarray:
    """Before the first sample: no best objective, no history."""
    return np.zeros(_SCALARS + 2 * HISTORY)


def _unit(azimuth, elevation) -> np.ndarray:
    """(..., 3) unit vectors of viewsphere coordinates (rad)."""
    az, el = np.asarray(azimuth, float), np.asarray(elevation, float)
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)


def leg_end(azimuth: float, elevation: float, theta: float, duration: float, speed: float,
            radius: float, steps: int = 20) -> tuple[float, float]:
    """(azimuth, elevation) where the viewsphere integrator's camera is after ``duration`` at
    tangential velocity ``speed`` (cos theta, sin theta): +x increasing azimuth, +y decreasing
    elevation, so azimuth' = v_x / (r cos el) and elevation' = -v_y / r (midpoint steps)."""
    vx, vy = speed * math.cos(theta), speed * math.sin(theta)
    h = duration / steps
    az, el = float(azimuth), float(elevation)
    for _ in range(steps):
        el_mid = el - 0.5 * h * vy / radius
        az += h * vx / (radius * math.cos(el_mid))
        el -= h * vy / radius
    return az, el


def escape_heading(params: EscapeParams, azimuth: float, elevation: float, visited: np.ndarray) -> float:
    """The heading (rad, velocity frame) whose leg ends in the least visited place: the
    smallest visit density sum_i exp(-(d_i / L)^2) over the ``visited`` (N, 2) viewpoints, d_i
    the great-circle distance from the leg's end, L the leg's length (rad); among the ends
    inside the bounds by ``margin_rad`` and ``clear_m`` (along the sphere), or when no end is
    that clear by ``margin_rad`` alone; the first of equals. No end inside: the heading
    towards the middle of the workspace."""
    length = params.speed * params.leg_sec / params.radius
    (el_lo, el_hi), (az_lo, az_hi), m = params.elevation_limits, params.azimuth_limits, params.margin_rad
    seen = _unit(visited[:, 0], visited[:, 1]) if len(visited) else _unit(azimuth, elevation)[None]
    candidates = []  # (clear of the barrier, density, theta)
    for k in range(params.num_directions):
        theta = 2 * math.pi * k / params.num_directions
        az, el = leg_end(azimuth, elevation, theta, params.leg_sec, params.speed, params.radius)
        if not (el_lo + m <= el <= el_hi - m and az_lo + m <= az <= az_hi - m):
            continue
        sphere_margin = params.radius * min(el - el_lo, el_hi - el, math.cos(el) * min(az - az_lo, az_hi - az))
        d = np.arccos(np.clip(seen @ _unit(az, el), -1.0, 1.0))
        candidates.append((sphere_margin >= params.clear_m, float(np.sum(np.exp(-(d / length) ** 2))), theta))
    candidates = [c for c in candidates if c[0]] or candidates
    best, best_theta = math.inf, None
    for _, density, theta in candidates:
        if density < best - 1e-9:
            best, best_theta = density, theta
    if best_theta is None:
        d_az = (0.5 * (az_lo + az_hi) - azimuth) * math.cos(elevation)
        d_el = 0.5 * (el_lo + el_hi) - elevation
        best_theta = math.atan2(-d_el, d_az)
    return best_theta


def step_escape(params: EscapeParams, period_sec: float, x: np.ndarray, objective: float,
                azimuth: float, elevation: float) -> np.ndarray:
    """One sample: record the viewpoint, update the best objective and the stall clock, start
    or end an escape leg (module notes). ``x`` is not modified."""
    x = np.array(x, dtype=float, copy=True)
    n = int(x[_COUNT])
    i = _SCALARS + 2 * (n % HISTORY)
    x[i:i + 2] = (azimuth, elevation)
    x[_COUNT] = n + 1
    progress = math.isfinite(objective) and (x[_INIT] < 0.5 or objective > x[_BEST] + params.threshold)
    if progress:
        x[_INIT], x[_BEST], x[_STALL], x[_LEFT] = 1.0, objective, 0.0, 0.0
        return x
    if x[_LEFT] > 0:  # on a leg
        x[_LEFT] = max(0.0, x[_LEFT] - period_sec)
        if x[_LEFT] == 0.0:
            x[_STALL] = 0.0
        return x
    x[_STALL] += period_sec
    if x[_INIT] > 0.5 and x[_STALL] >= params.stall_sec - 1e-9:
        visited = x[_SCALARS:_SCALARS + 2 * min(n + 1, HISTORY)].reshape(-1, 2)
        x[_THETA] = escape_heading(params, azimuth, elevation, visited)
        x[_LEFT], x[_STALL], x[_ESCAPES] = params.leg_sec, 0.0, x[_ESCAPES] + 1
    return x


def escape_velocity(params: EscapeParams, x: np.ndarray, velocity_in) -> np.ndarray:
    """The optimizer's ``velocity_in`` (2,), or the leg's velocity while on a leg."""
    if x[_LEFT] > 0:
        return params.speed * np.array([math.cos(x[_THETA]), math.sin(x[_THETA])])
    return np.asarray(velocity_in, float)


def escapes(x: np.ndarray) -> int:
    """The number of escape legs started."""
    return int(x[_ESCAPES])


class StallEscape(LeafSystem):
    """An optimizer's velocity, or a coverage escape leg after a stall (module notes).

    .. pydrake_system::

        name: StallEscape
        input_ports:
        - velocity_in
        - objective
        - viewsphere_coordinates
        output_ports:
        - velocity
        - escapes

    ``velocity_in`` (2): the optimizer's tangential velocity (m/s, +x increasing azimuth, +y
    decreasing elevation), passed through off a leg; ``objective`` (1): what the optimizer
    sees; ``viewsphere_coordinates`` (2): (azimuth, elevation) rad. Sampled every
    ``period_sec`` from t = 0 (discrete state: best objective, stall clock, leg, history).
    ``escapes`` (1): legs started so far.
    """

    def __init__(self, params: EscapeParams, *, period_sec: float):
        super().__init__()
        if not isinstance(params, EscapeParams):
            raise ValueError(f"params must be an EscapeParams, got {type(params).__name__}")
        self._params, self._period = params, check_period(period_sec)
        self._velocity_in = self.DeclareVectorInputPort(name="velocity_in", size=2)
        self._objective = self.DeclareVectorInputPort(name="objective", size=1)
        self._coordinates = self.DeclareVectorInputPort(name="viewsphere_coordinates", size=2)
        self._state = self.DeclareDiscreteState(initial_state())
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._period, offset_sec=0.0, update=self._update)
        self.DeclareVectorOutputPort(name="velocity", size=2, calc=self._calc_velocity)
        self.DeclareVectorOutputPort(name="escapes", size=1, calc=self._calc_escapes,
                                     prerequisites_of_calc={self.xd_ticket()})

    @property
    def params(self) -> EscapeParams:
        return self._params

    def _update(self, context, discrete_state) -> None:
        x = context.get_discrete_state(self._state).get_value()
        azimuth, elevation = self._coordinates.Eval(context)
        x_next = step_escape(self._params, self._period, x, float(self._objective.Eval(context)[0]),
                             float(azimuth), float(elevation))
        discrete_state.get_mutable_vector(self._state).SetFromVector(x_next)

    def _calc_velocity(self, context, output: BasicVector) -> None:
        x = context.get_discrete_state(self._state).get_value()
        output.SetFromVector(escape_velocity(self._params, x, self._velocity_in.Eval(context)))

    def _calc_escapes(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, escapes(context.get_discrete_state(self._state).get_value()))
