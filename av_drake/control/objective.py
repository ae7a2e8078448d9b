"""Objective value of the active-vision optimizer (paper eqs. 14-16).

f = f_g + f_s + f_o (eq. 14): the task's success value f_g (e.g. the recognition probability
of the best class) plus two logarithmic barriers:

* workspace barrier (eq. 15)  f_s = mu_w * sum_n ln(r_n - w_n), over configurable bounds;
* time barrier (eq. 16)       f_o = mu_o * ln(tau_o - tau_p), where tau_p is the time since
  the maximum of f_g was measured in the optimizer's current state (reset to 0 when the
  optimizer restarts). It makes a stale region look worse and worse so the NN-ESC's W switch
  fires and the search moves on.

Against the paper (Calli et al. 2018, eqs. 14-16, text in ``shared/papers/``)
---------------------------------------------------------------------------
* Eq. 14 is implemented as written: f = f_g + f_s + f_o.
* Eq. 15 sums mu_w ln(r_sn - w_sn) over the k degrees of freedom of the robot's state. Here
  the barrier is over any list of one-sided bounds on measured values; the loops bound the
  viewsphere elevation and azimuth from both sides (four terms), and every term is floored
  (see *Floors*), which the paper does not specify.
* Eq. 16: the paper's tau_p is "the elapsed time since the maximum value of f_g is measured
  in the current state of the optimizer". Here "the current state" is read as "since the
  optimizer last (re)started" (the ``restart`` input, driven by the recognition supervisor
  when the best class changes); tau_p is not reset when the NN-ESC changes direction or
  starts a W-switch cycle. Past tau_o the term is floored, as in eq. 15.

Sign convention of the workspace bounds
---------------------------------------
Each bound is ``WorkspaceBound(limit, side)`` applied to one measured value w_n (e.g. the
viewsphere elevation). Its margin is ``limit - w`` for an ``"upper"`` bound (w must stay
below the limit) and ``w - limit`` for a ``"lower"`` bound; the term is mu_w * ln(margin), the
paper's ln(r_n - w_n) written so that both kinds of bounds work. An interval lo <= w <= hi is
two bounds on the same value (see ``interval_bounds``).

Floors
------
At or past a bound (margin <= 0, or a non-finite value) the log is undefined; each barrier
term is then ``BARRIER_FLOOR`` instead, and every term is clamped to be >= ``BARRIER_FLOOR``,
so the barriers are always finite. The floor (-10) is large compared with the [0, 1] range of
f_g, i.e. "certainly worse than anything inside", yet small enough that the NN-ESC's peak
detector (pulled down at slope W during a reset) recovers from it in tens of seconds rather
than never.

Defaults
--------
``mu_w = 0.03``: 0.01 rad from a bound the term is 0.03 ln 0.01 = -0.14, comparable to the
hysteresis widths, so the optimizer turns back before the bound; 0.5 rad away it is -0.02.
``tau_o = 20 s``, ``mu_o = 0.05``: f_o drops by 0.15 between tau_p = 0 and 19 s and by 0.27
at 19.9 s, more than the recognition Delta (0.17), so a region that has not improved f_g for
about 20 s (two thirds of the 30 s recognition budget) is left. A tau_o above the budget
would make the time barrier inert in the experiment.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from pydrake.systems.framework import BasicVector, LeafSystem

__all__ = [
    "BARRIER_FLOOR",
    "ObjectiveParams",
    "ObjectiveValue",
    "WorkspaceBound",
    "interval_bounds",
    "objective_value",
    "time_barrier",
    "time_since_improvement_step",
    "workspace_barrier",
]

BARRIER_FLOOR = -10.0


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
        if not (isinstance(self.limit, (int, float)) and math.isfinite(self.limit)):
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


def _log_term(weight: float, margin: float) -> float:
    """weight * ln(margin), BARRIER_FLOOR at or past the bound, never below the floor."""
    if not math.isfinite(margin) or margin <= 0.0:
        return BARRIER_FLOOR
    return max(weight * math.log(margin), BARRIER_FLOOR)


def workspace_barrier(values: Sequence[float], bounds: Sequence[WorkspaceBound], mu_w: float) -> float:
    """Eq. 15: f_s = mu_w * sum_n ln(margin_n(w_n)), each term floored.

    Parameters
    ----------
    values : (n,) floats
        Measured values w_n, one per bound (repeat a value for two bounds on it).
    bounds : n WorkspaceBound
    mu_w : float
        Barrier weight (> 0).

    Returns
    -------
    float, finite, >= n * BARRIER_FLOOR.
    """
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.shape[0] != len(bounds):
        raise ValueError(f"workspace_barrier got {values.shape[0]} values for {len(bounds)} bounds")
    return float(sum(_log_term(mu_w, b.margin(v)) for b, v in zip(bounds, values)))


def time_barrier(tau_p: float, tau_o: float, mu_o: float) -> float:
    """Eq. 16: f_o = mu_o * ln(tau_o - tau_p), BARRIER_FLOOR once tau_p >= tau_o."""
    return _log_term(mu_o, tau_o - tau_p)


def time_since_improvement_step(state: np.ndarray, f_g: float, period_sec: float) -> np.ndarray:
    """Advance the (initialized, best f_g, tau_p) state by one sample of f_g.

    A new maximum of f_g (or the first sample) sets tau_p = 0; otherwise tau_p grows by
    ``period_sec``. A non-finite f_g is no measurement of the maximum, so only time advances
    (once initialised).

    Parameters
    ----------
    state : (3,) float array
        [initialized (0/1), best f_g so far, tau_p (s)].
    f_g : float
    period_sec : float

    Returns
    -------
    (3,) float array, the next state.
    """
    initialized, best, tau_p = float(state[0]), float(state[1]), float(state[2])
    if math.isfinite(f_g) and (initialized < 0.5 or f_g > best):
        return np.array([1.0, f_g, 0.0])
    if initialized < 0.5:
        return np.array([0.0, 0.0, 0.0])
    return np.array([1.0, best, tau_p + period_sec])


@dataclasses.dataclass(frozen=True)
class ObjectiveParams:
    """Weights and horizon of the barriers (see module docstring for the choice).

    Attributes
    ----------
    mu_w : float
        Workspace barrier weight (> 0).
    mu_o : float
        Time barrier weight (> 0).
    tau_o : float
        Time without improvement (s) at which the time barrier reaches its floor (> 0).
    bounds : tuple of WorkspaceBound
        The workspace bounds; the ``workspace`` input port has one entry per bound.
    """

    mu_w: float = 0.03
    mu_o: float = 0.05
    tau_o: float = 20.0
    bounds: tuple = ()

    def __post_init__(self):
        for name in ("mu_w", "mu_o", "tau_o"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"ObjectiveParams.{name} must be finite and > 0, got {value!r}")
        for b in self.bounds:
            if not isinstance(b, WorkspaceBound):
                raise ValueError(f"ObjectiveParams.bounds must hold WorkspaceBound, got {b!r}")


def objective_value(f_g: float, workspace_values: Sequence[float], tau_p: float,
                    params: ObjectiveParams) -> tuple[float, float, float]:
    """Eq. 14: return (f, f_s, f_o) with f = f_g + f_s + f_o."""
    f_s = workspace_barrier(workspace_values, params.bounds, params.mu_w)
    f_o = time_barrier(tau_p, params.tau_o, params.mu_o)
    return f_g + f_s + f_o, f_s, f_o


class ObjectiveValue(LeafSystem):
    """Composes the optimizer's objective f = f_g + f_s + f_o from its input ports.

    .. pydrake_system::

        name: ObjectiveValue
        input_ports:
        - f_g
        - workspace (only if params.bounds is not empty)
        - restart (optional)
        output_ports:
        - objective
        - f_s
        - f_o

    ``f_g`` (size 1) is the success value; ``workspace`` (size ``len(params.bounds)``) the
    bounded values, entry n for bound n; ``restart`` (size 1, optional, unconnected = never):
    > 0.5 at an update forgets the best f_g so tau_p restarts from 0 (connect it to the same
    signal as the NN-ESC's restart). The time-since-improvement state [initialized, best f_g,
    tau_p] is discrete state updated every ``period_sec`` from t = 0. The outputs are direct
    feedthrough of f_g and the workspace values plus f_o from the state, so the objective at
    t_k uses tau_p as of before the update at t_k. A non-finite f_g passes through to
    ``objective`` unchanged (the NN-ESC skips such samples and counts them); ``f_s`` and
    ``f_o`` are always finite.
    """

    def __init__(self, params: ObjectiveParams = ObjectiveParams(), period_sec: float = 0.1):
        super().__init__()
        if not isinstance(params, ObjectiveParams):
            raise ValueError(f"params must be an ObjectiveParams, got {params!r}")
        if not (isinstance(period_sec, (int, float)) and math.isfinite(period_sec) and period_sec > 0):
            raise ValueError(f"period_sec must be finite and > 0, got {period_sec!r}")
        self._params = params
        self._period = float(period_sec)
        self._f_g = self.DeclareVectorInputPort(name="f_g", size=1)
        n = len(params.bounds)
        self._workspace = (
            self.DeclareVectorInputPort(name="workspace", size=n) if n > 0 else None
        )
        self._restart = self.DeclareVectorInputPort(name="restart", size=1)
        self._state_index = self.DeclareDiscreteState(np.zeros(3))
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

    def _update(self, context, discrete_state) -> None:
        state = context.get_discrete_state(self._state_index).get_value()
        if self._restart.HasValue(context) and self._restart.Eval(context)[0] > 0.5:
            state = np.zeros(3)
        f_g = float(self._f_g.Eval(context)[0])
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(
            time_since_improvement_step(state, f_g, self._period)
        )

    def _calc_objective(self, context, output: BasicVector) -> None:
        f, _, _ = objective_value(
            float(self._f_g.Eval(context)[0]), self._workspace_values(context),
            self._tau_p(context), self._params,
        )
        output.SetAtIndex(0, f)

    def _calc_f_s(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, workspace_barrier(
            self._workspace_values(context), self._params.bounds, self._params.mu_w))

    def _calc_f_o(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, time_barrier(self._tau_p(context), self._params.tau_o, self._params.mu_o))
