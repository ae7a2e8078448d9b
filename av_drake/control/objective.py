"""Objective value of the active-vision optimizer (paper eqs. 14-16).

f = f_g + f_s + f_o (eq. 14): the task's success value f_g (e.g. the recognition probability
of the best class) plus two logarithmic barriers:

* workspace barrier (eq. 15)  f_s = sum_n b(margin_n), a *relaxed* form of the paper's
  mu_w ln(r_n - w_n) (see *The workspace barrier in discrete time*), over configurable bounds;
* time barrier (eq. 16)       f_o = mu_o * ln(tau_o - tau_p), where tau_p is the time since
  the maximum of f_g was measured in the optimizer's current state (reset to 0 when the
  optimizer restarts). It makes a stale region look worse and worse so the NN-ESC's W switch
  fires and the search moves on.

The workspace barrier in discrete time
--------------------------------------
The NN-ESC samples f every h seconds while the camera moves s = U h along the sphere (at
7 Hz and U = 0.02 m/s: 2.9 mm per sample). A barrier is only useful if the optimizer reacts
before the bound, and its reaction takes samples. The slowest reaction (``barrier_for_nn_esc``)
is a camera heading at the bound in the fourth search direction of a cycle with the error
e = f_p - f just above -delta_2:

* phase A: the objective must fall by Delta + delta_2 until the W switch starts a reset;
* phase B: the reset pulls the reference down by W h per sample while the camera keeps going
  until e <= -delta_3 (then the direction flips away). The barrier keeps falling meanwhile, so
  it must fall by less than W h per sample, or the reset never ends and the camera crosses
  (what the old barrier did: ln of a margin of one sample falls without bound, and its floor
  of -10 at the bound turned every touch into a ~20 s reset);
* phase C: the reset ends with e = -Delta and the first direction, which after an oblique
  approach can lead out again; the objective must fall by Delta + delta_1 before it reverses.

Hence, with the margin k counted in samples (k = margin / s):

* b(k) = mu_w ln(k / k_on) for k_lin <= k <= k_on: the paper's eq. 15 (shifted by a constant
  so it is 0 at the onset k_on, and 0 beyond it: far from every bound the barrier does not
  bias the search);
* b(k) continues linearly below k_lin with the log's value and slope there, c = mu_w / k_lin
  per sample, also past the bound (a *relaxed* log barrier, as in Hauser & Saccon 2006 and
  Feller & Ebenbauer 2017): never a cliff, never a floor within reach;
* c = M h: the barrier changes by at most what the peak detector follows (eq. 4, |df/dt| < M;
  a steeper rise moving away leaves e far below -Delta, which lengthens phase C), and M < W,
  so a reset always outruns it: n_B = (Delta + delta_3 + c) / (W h - c),
  n_C = (Delta + delta_1) / (c - r) samples, r the largest rise of f_g per sample towards the
  bound (``fg_rate`` h, default 0); k_lin = n_B + n_C + 1 (one sample to spare);
* mu_w = c k_lin (value and slope continuous at k_lin) and k_on from
  mu_w ln(k_on / k_lin) - r (k_on - k_lin) = Delta + delta_2: the log part covers phase A.

With the recognition parameters at 7 Hz (r = 0): c = 0.029 per sample, n_B = 8, n_C = 9,
k_lin = 18, mu_w = 0.51, k_on = 31.0 samples, i.e. the barrier starts 89 mm from a bound
(14.5 deg of elevation on the 0.35 m viewsphere), is -0.28 where the linear part begins 51 mm
from it and -0.79 at the bound. An f_g that rises towards the bound at ``fg_rate`` needs the
wider barrier ``barrier_for_nn_esc(..., fg_rate=...)``; the closed-loop tests drive an f_g
rising at M / 4 into each bound with it, and a flat one with the default. Not covered: a
corner of two bounds (every direction away from one leads towards the other) and f_g noise
far above the hysteresis widths; there the viewsphere integrator's clamp acts.
The margins are lengths along the sphere (metres), the unit in which the optimizer's speed
is given; :mod:`av_drake.motion.esc_search` computes them from the viewsphere coordinates.

Against the paper (Calli et al. 2018, eqs. 14-16, text in ``shared/papers/``)
---------------------------------------------------------------------------
* Eq. 14 is implemented as written: f = f_g + f_s + f_o.
* Eq. 15 sums mu_w ln(r_sn - w_sn) over the k degrees of freedom of the robot's state. Here
  the barrier is over any list of one-sided bounds on measured values (the loops: the four
  distances to the viewsphere's elevation and azimuth bounds, in metres along the sphere),
  each term is the paper's mu_w ln(margin) only between k_lin and k_on samples from its bound,
  0 farther away and linear (the relaxed barrier) nearer and past it; mu_w and both distances
  are derived from the optimizer's own parameters (above) rather than chosen freely. The
  paper does not say what happens at or past a bound or between samples.
* Eq. 16: the paper's tau_p is "the elapsed time since the maximum value of f_g is measured
  in the current state of the optimizer". Here "the current state" is read as "since the
  optimizer last (re)started" (the ``restart`` input, driven by the recognition supervisor
  when the best class changes); by default tau_p is not reset when the NN-ESC changes
  direction or starts a W-switch cycle, and any rise of f_g is a new maximum. Options closer
  to the paper's words (issue #13): ``reset_on_cycle`` (the maximum belongs to the NN-ESC's
  current W-switch cycle), ``improvement_threshold`` (a new maximum must beat the old by more
  than the noise) and :func:`~av_drake.control.time_barrier.time_barrier_for_arc` (tau_o the
  time to travel a stated arc). The paper's log has no value at and past tau_o; here it is
  *relaxed* as the workspace barrier is: from the knee tau_o - mu_o / rate on (``rate``:
  ``time_barrier_rate``, the NN-ESC's M by default) it continues linearly with the log's
  value and slope there, so f_o never falls faster than the peak detector follows (eq. 4);
  at tau_o (0.12 below 0) the barrier has pushed the optimizer on, and ``ObjectiveValue``
  forgets the best f_g as at a restart: tau_p counts again from the next sample (f_o back
  to mu_o ln tau_o), so it can push again 20 s later. Before 2026-12-25 it jumped to
  ``BARRIER_FLOOR`` (-10) at tau_o and stayed there: the NN-ESC answered the cliff with a
  W-switch reset that ran ~20 s in one direction, and the barrier never acted again
  (``time_barrier_rate=math.inf`` keeps that).

The f_g filter (an option; off by default)
------------------------------------------
``ObjectiveParams.fg_time_constant`` = tau > 0 low-pass filters f_g before eq. 14
(:mod:`av_drake.control.fg_filter`: why, and how); the barriers are not filtered.

Sign convention of the workspace bounds
---------------------------------------
Each bound is ``WorkspaceBound(limit, side)`` applied to one measured value w_n. Its margin is
``limit - w`` for an ``"upper"`` bound (w must stay below the limit) and ``w - limit`` for a
``"lower"`` bound (a distance that must stay positive is a lower bound at 0). An interval
lo <= w <= hi is two bounds on the same value (see ``interval_bounds``).

Floors
------
A non-finite value gives ``BARRIER_FLOOR`` for its term, and no term is below it, so the
barriers are always finite. The linear part reaches the floor (-10) only about 320 samples
(0.9 m, with the defaults) past a bound, the time barrier's about 50 s past its knee.

Defaults
--------
``ObjectiveParams()`` leaves the barrier to the loop, which derives it from its own NN-ESC
and rate (the recognition loop does); alone it is ``RECOGNITION_BARRIER``, the paper's
recognition NN-ESC at 7 Hz and U = 0.02 m/s (``barrier_for_nn_esc(NnEscParams(), 1 / 7)``). ``tau_o = 20 s``, ``mu_o = 0.05``, ``time_barrier_rate = 0.2``: f_o drops by 0.15 between
tau_p = 0 and 19 s, by the recognition Delta (0.17) at 19.33 s and by 0.22 at the knee
(19.75 s), then by 0.2 per second (0.029 per sample at 7 Hz), so a region that has not
improved f_g for about 20 s (two thirds of the 30 s recognition budget) is left.
A tau_o above the budget would make the time barrier inert in the experiment.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from pydrake.systems.framework import BasicVector, LeafSystem

from av_drake.control.fg_filter import fg_filter_gain, filter_fg_step, filtered_noise_ratio
from av_drake.control.nn_esc import NnEscParams
from av_drake.control.time_barrier import (
    BARRIER_FLOOR, time_barrier, time_barrier_for_arc, time_since_improvement_step)
from av_drake._checks import check_period, is_real, plain_numbers

__all__ = [
    "BARRIER_FLOOR",
    "BarrierShape",
    "ObjectiveParams",
    "RECOGNITION_BARRIER",
    "ObjectiveValue",
    "WorkspaceBound",
    "barrier_for_nn_esc",
    "barrier_term",
    "interval_bounds",
    "objective_value",
    "fg_filter_gain",
    "filter_fg_step",
    "filtered_noise_ratio",
    "time_barrier",
    "time_barrier_for_arc",
    "time_since_improvement_step",
    "workspace_barrier",
]

@dataclasses.dataclass(frozen=True)
class WorkspaceBound:
    """One workspace bound on a measured value.

    Attributes
    ----------
    limit : float
        The bound r_n.
    side : {"lower", "upper"}
        "upper": the value must stay below ``limit``; "lower": above it.
    name : str
        Label for logs and error messages.
    """

    limit: float
    side: str
    name: str = ""

    def __post_init__(self):
        plain_numbers(self)
        if not (is_real(self.limit) and math.isfinite(self.limit)):
            raise ValueError(f"WorkspaceBound.limit must be finite, got {self.limit!r}")
        if self.side not in ("lower", "upper"):
            raise ValueError(
                f"WorkspaceBound.side must be 'lower' or 'upper', got {self.side!r}"
            )

    def margin(self, value: float) -> float:
        """Signed distance inside the bound (> 0 inside, <= 0 at or past it)."""
        return self.limit - value if self.side == "upper" else value - self.limit


def interval_bounds(lo: float, hi: float, name: str = "") -> tuple[WorkspaceBound, WorkspaceBound]:
    """Two bounds keeping one value in (lo, hi); both apply to the same measured value."""
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"interval_bounds needs finite lo < hi, got lo={lo!r}, hi={hi!r}")
    return WorkspaceBound(lo, "lower", f"{name}_lo"), WorkspaceBound(hi, "upper", f"{name}_hi")


@dataclasses.dataclass(frozen=True)
class BarrierShape:
    """The relaxed workspace barrier of one bound (see the module docstring).

    Attributes
    ----------
    mu_w : float
        Weight of eq. 15's ln (> 0).
    linear_below : float
        Margin (the value's units, m in the loops) below which the term is linear (> 0).
    onset : float
        Margin at and beyond which the term is 0 (>= ``linear_below``).
    """

    mu_w: float
    linear_below: float
    onset: float

    def __post_init__(self):
        plain_numbers(self)
        for name in ("mu_w", "linear_below", "onset"):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"BarrierShape.{name} must be finite and > 0, got {value!r}")
        if self.onset < self.linear_below:
            raise ValueError(f"BarrierShape needs linear_below <= onset, got linear_below="
                             f"{self.linear_below!r}, onset={self.onset!r}")

    @property
    def slope(self) -> float:
        """Steepest slope (objective per unit margin): that of the linear part."""
        return self.mu_w / self.linear_below


def barrier_term(margin: float, shape: BarrierShape) -> float:
    """One bound's term of eq. 15, relaxed: 0 beyond ``onset``, mu_w ln(margin / onset) down
    to ``linear_below``, then linear with the log's value and slope there (also past the
    bound, margin <= 0); ``BARRIER_FLOOR`` for a non-finite margin, never below it."""
    if not math.isfinite(margin):
        return BARRIER_FLOOR
    if margin >= shape.onset:
        return 0.0
    if margin >= shape.linear_below:
        return shape.mu_w * math.log(margin / shape.onset)
    at_join = shape.mu_w * math.log(shape.linear_below / shape.onset)
    return max(at_join - shape.slope * (shape.linear_below - margin), BARRIER_FLOOR)


def barrier_for_nn_esc(nn_esc: NnEscParams, period_sec: float, speed: float | None = None,
                       fg_rate: float = 0.0) -> BarrierShape:
    """The barrier the NN-ESC turns back from before a bound (module docstring), in metres.

    Parameters
    ----------
    nn_esc : NnEscParams
        Hysteresis widths delta_1..3, Delta, the peak detector's M and the W switch's W; its U
        is the speed unless ``speed`` is given.
    period_sec : float
        The optimizer's sample time h (s).
    speed : float, optional
        Speed along the sphere (m/s); default ``nn_esc.U``.
    fg_rate : float
        The fastest rise of f_g (objective units per second at ``speed``) towards a bound the
        barrier must still turn the optimizer back from; 0 (default): f_g is flat there.
        Must stay below M.

    Returns
    -------
    BarrierShape with margins in metres: ``linear_below`` = k_lin s, ``onset`` = k_on s,
    s = speed * period_sec.

    Raises
    ------
    ValueError
        A bad number, M >= W (no reset outruns the barrier) or fg_rate >= M.
    """
    if not isinstance(nn_esc, NnEscParams):
        raise ValueError(f"nn_esc must be an NnEscParams, got {nn_esc!r}")
    check_period(period_sec)
    speed = nn_esc.U if speed is None else speed
    if not (is_real(speed) and math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be finite and > 0, got {speed!r}")
    if not (is_real(fg_rate) and math.isfinite(fg_rate) and 0 <= fg_rate < nn_esc.M):
        raise ValueError(f"fg_rate must be in [0, M={nn_esc.M!r}), got {fg_rate!r}")
    if not nn_esc.M < nn_esc.W:
        raise ValueError(f"barrier_for_nn_esc needs M < W (a reset must outrun the barrier), got "
                         f"M={nn_esc.M!r}, W={nn_esc.W!r}")
    step = speed * period_sec  # s: metres along the sphere per sample
    pull_down = nn_esc.W * period_sec  # the reset's fall of the reference per sample
    c = nn_esc.M * period_sec  # the barrier's steepest change per sample: eq. 4's |df/dt| < M
    rise = fg_rate * period_sec  # f_g's largest rise per sample towards the bound
    phase_b = math.ceil((nn_esc.Delta + nn_esc.delta3 + c) / (pull_down - c))
    phase_c = math.ceil((nn_esc.Delta + nn_esc.delta1) / (c - rise))
    k_lin = phase_b + phase_c + 1
    mu_w = c * k_lin
    # Phase A on the log part: mu_w ln(k_on / k_lin) - rise (k_on - k_lin) >= Delta + delta_2.
    need = nn_esc.Delta + nn_esc.delta2
    k_on = k_lin * math.exp(need / mu_w)
    for _ in range(200):  # fixed point; diverges when the rise outruns the log's slope
        exponent = (need + rise * (k_on - k_lin)) / mu_w
        if exponent > 50.0:
            k_on = math.inf
            break
        k_next = k_lin * math.exp(exponent)
        if abs(k_next - k_on) < 1e-9:
            break
        k_on = k_next
    if not (math.isfinite(k_on) and rise * k_on < mu_w):
        raise ValueError(f"no barrier outruns an f_g rising at fg_rate={fg_rate!r} with these NN-ESC parameters")
    return BarrierShape(mu_w=mu_w, linear_below=k_lin * step, onset=k_on * step)


#: The barrier of the paper's recognition NN-ESC at the 7 Hz camera rate (margins in metres).
RECOGNITION_BARRIER = barrier_for_nn_esc(NnEscParams(), 1.0 / 7.0)


def workspace_barrier(values: Sequence[float], bounds: Sequence[WorkspaceBound], shape: BarrierShape) -> float:
    """Eq. 15 relaxed: f_s = sum_n barrier_term(margin_n(w_n), shape).

    Parameters
    ----------
    values : (n,) floats
        Measured values w_n, one per bound (repeat a value for two bounds on it).
    bounds : n WorkspaceBound
    shape : BarrierShape

    Returns
    -------
    float, finite, >= n * BARRIER_FLOOR.
    """
    if not isinstance(shape, BarrierShape):
        raise ValueError(f"shape must be a BarrierShape, got {shape!r}")
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.shape[0] != len(bounds):
        raise ValueError(f"workspace_barrier got {values.shape[0]} values for {len(bounds)} bounds")
    return float(sum(barrier_term(b.margin(v), shape) for b, v in zip(bounds, values)))


@dataclasses.dataclass(frozen=True)
class ObjectiveParams:
    """Weights and horizon of the barriers (see module docstring for the choice).

    Attributes
    ----------
    barrier : BarrierShape or None
        The workspace barrier of every bound. None (the default): a loop derives it from its
        own optimizer and rate (``barrier_for_nn_esc``); used as it is, ``RECOGNITION_BARRIER``
        (the paper's recognition NN-ESC at 7 Hz, margins in metres).
    mu_o : float
        Time barrier weight (> 0).
    tau_o : float
        Eq. 16's horizon: time without improvement (s) at which the log would reach -inf (> 0).
    time_barrier_rate : float
        The fastest fall of the time barrier (per s, > 0; :func:`time_barrier`): near tau_o the
        log is continued linearly at this slope. Default 0.2, the paper's M of both NN-ESCs
        (eq. 4: the peak detector follows a fall at most this fast); ``math.inf``: the log up
        to tau_o and a cliff to ``BARRIER_FLOOR`` there (before 2026-12-25).
    bounds : tuple of WorkspaceBound
        The workspace bounds; the ``workspace`` input port has one entry per bound.
    fg_time_constant : float
        Time constant (s) of a first-order low-pass filter on f_g before eq. 14
        (:func:`filter_fg_step`, see *The f_g filter* in the module docstring); 0 (the
        default, the paper's eq. 14): f_g enters unfiltered.
    improvement_threshold : float
        Eq. 16 under noise (>= 0, objective units): a sample of f_g is a new maximum (tau_p
        back to 0) only when it exceeds the best by more than this; 0 (the default): any rise.
    reset_on_cycle : bool
        Eq. 16's "maximum ... in the current state of the optimizer" read as the optimizer's
        current cycle: with True the system has a ``cycles`` input (the NN-ESC's W-switch
        cycle count) and a change of it forgets the best f_g, as a restart does. Default
        False: only a restart does.
    """

    barrier: BarrierShape | None = None
    mu_o: float = 0.05
    tau_o: float = 20.0
    time_barrier_rate: float = 0.2
    bounds: tuple = ()
    fg_time_constant: float = 0.0
    improvement_threshold: float = 0.0
    reset_on_cycle: bool = False

    def __post_init__(self):
        plain_numbers(self)
        if self.barrier is not None and not isinstance(self.barrier, BarrierShape):
            raise ValueError(f"ObjectiveParams.barrier must be a BarrierShape, got {self.barrier!r}")
        for name in ("mu_o", "tau_o"):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"ObjectiveParams.{name} must be finite and > 0, got {value!r}")
        rate = self.time_barrier_rate
        if not (is_real(rate) and rate > 0):
            raise ValueError(f"ObjectiveParams.time_barrier_rate must be > 0 (inf: no relaxation), got {rate!r}")
        t = self.fg_time_constant
        if not (is_real(t) and math.isfinite(t) and t >= 0):
            raise ValueError(f"ObjectiveParams.fg_time_constant must be finite and >= 0, got {t!r}")
        t = self.improvement_threshold
        if not (is_real(t) and math.isfinite(t) and t >= 0):
            raise ValueError(f"ObjectiveParams.improvement_threshold must be finite and >= 0, got {t!r}")
        if not isinstance(self.reset_on_cycle, bool):
            raise ValueError(f"ObjectiveParams.reset_on_cycle must be a bool, got {self.reset_on_cycle!r}")
        for b in self.bounds:
            if not isinstance(b, WorkspaceBound):
                raise ValueError(f"ObjectiveParams.bounds must hold WorkspaceBound, got {b!r}")

    @property
    def barrier_shape(self) -> BarrierShape:
        """``barrier``, or ``RECOGNITION_BARRIER`` when it is None."""
        return RECOGNITION_BARRIER if self.barrier is None else self.barrier


def objective_value(f_g: float, workspace_values: Sequence[float], tau_p: float,
                    params: ObjectiveParams) -> tuple[float, float, float]:
    """Eq. 14: return (f, f_s, f_o) with f = f_g + f_s + f_o."""
    f_s = workspace_barrier(workspace_values, params.bounds, params.barrier_shape)
    f_o = time_barrier(tau_p, params.tau_o, params.mu_o, params.time_barrier_rate)
    return f_g + f_s + f_o, f_s, f_o


class ObjectiveValue(LeafSystem):
    """Composes the optimizer's objective f = f_g + f_s + f_o from its input ports.

    .. pydrake_system::

        name: ObjectiveValue
        input_ports:
        - f_g
        - workspace (optional)
        - restart (optional)
        - cycles (optional)
        output_ports:
        - objective
        - f_s
        - f_o

    ``f_g`` (size 1) is the success value; ``workspace`` (size ``len(params.bounds)``, declared
    only when ``params.bounds`` is not empty) the bounded values, entry n for bound n; ``restart`` (size 1, optional, unconnected = never):
    > 0.5 at an update forgets the best f_g so tau_p restarts from 0 (connect it to the same
    signal as the NN-ESC's restart); ``cycles`` (size 1, declared only with ``params.reset_on_cycle``): the
    optimizer's cycle count, whose change at an update forgets the best f_g too (connect the
    NN-ESC's ``cycles`` output). The time-since-improvement state [initialized, best f_g,
    tau_p] is discrete state updated every ``period_sec`` from t = 0. The outputs are direct
    feedthrough of f_g and the workspace values plus f_o from the state, so the objective at
    t_k uses tau_p as of before the update at t_k. A non-finite f_g passes through to
    ``objective`` unchanged (the NN-ESC skips such samples and counts them); ``f_s`` and
    ``f_o`` are always finite.
    """

    def __init__(self, params: ObjectiveParams = ObjectiveParams(), *, period_sec: float = 0.1):
        super().__init__()
        if not isinstance(params, ObjectiveParams):
            raise ValueError(f"params must be an ObjectiveParams, got {params!r}")
        self._params = params
        self._period = check_period(period_sec)
        self._f_g = self.DeclareVectorInputPort(name="f_g", size=1)
        n = len(params.bounds)
        self._workspace = (
            self.DeclareVectorInputPort(name="workspace", size=n) if n > 0 else None
        )
        self._restart = self.DeclareVectorInputPort(name="restart", size=1)
        self._cycles = self.DeclareVectorInputPort(name="cycles", size=1) if params.reset_on_cycle else None
        # [initialized, best f_g, tau_p] of the time barrier, then [initialized, filtered f_g],
        # then the optimizer's cycle count at the last update (NaN: none yet).
        self._state_index = self.DeclareDiscreteState(np.array([0.0, 0.0, 0.0, 0.0, 0.0, np.nan]))
        self._gain = fg_filter_gain(params.fg_time_constant, self._period)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update
        )
        self.DeclareVectorOutputPort(name="objective", size=1, calc=self._calc_objective)
        self.DeclareVectorOutputPort(name="f_s", size=1, calc=self._calc_f_s)
        self.DeclareVectorOutputPort(
            name="f_o", size=1, calc=self._calc_f_o, prerequisites_of_calc={self.xd_ticket()}
        )

    @property
    def params(self) -> ObjectiveParams:
        return self._params

    def _workspace_values(self, context) -> np.ndarray:
        if self._workspace is None:
            return np.zeros(0)
        return self._workspace.Eval(context)

    def _tau_p(self, context) -> float:
        return float(context.get_discrete_state(self._state_index).get_value()[2])

    def _restarting(self, context) -> bool:
        return bool(self._restart.HasValue(context) and self._restart.Eval(context)[0] > 0.5)

    def _filtered_f_g(self, context) -> tuple[float, np.ndarray]:
        """(f_g as it enters eq. 14 at this sample, the filter's next state)."""
        state = context.get_discrete_state(self._state_index).get_value()[3:5]
        if self._restarting(context):
            state = np.zeros(2)  # a restart (new best class: f_g is another class's score)
        return filter_fg_step(state, float(self._f_g.Eval(context)[0]), self._gain)

    def _update(self, context, discrete_state) -> None:
        full = context.get_discrete_state(self._state_index).get_value()
        state = full[0:3]
        cycles = float(self._cycles.Eval(context)[0]) if self._cycles is not None else np.nan
        new_cycle = math.isfinite(full[5]) and math.isfinite(cycles) and cycles != full[5]
        # At tau_o the barrier has done its work (the optimizer was pushed on): the best is
        # forgotten and tau_p counts from the next sample, so it can push again (relaxed only).
        rearm = self._params.time_barrier_rate < math.inf and state[2] >= self._params.tau_o - 1e-9
        if self._restarting(context) or new_cycle or rearm:
            state = np.zeros(3)
        f_g, filter_state = self._filtered_f_g(context)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(np.concatenate([
            time_since_improvement_step(state, f_g, self._period, self._params.improvement_threshold),
            filter_state, [cycles]]))

    def _calc_objective(self, context, output: BasicVector) -> None:
        f, _, _ = objective_value(
            self._filtered_f_g(context)[0], self._workspace_values(context),
            self._tau_p(context), self._params,
        )
        output.SetAtIndex(0, f)

    def _calc_f_s(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, workspace_barrier(
            self._workspace_values(context), self._params.bounds, self._params.barrier_shape))

    def _calc_f_o(self, context, output: BasicVector) -> None:
        p = self._params
        output.SetAtIndex(0, time_barrier(self._tau_p(context), p.tau_o, p.mu_o, p.time_barrier_rate))
