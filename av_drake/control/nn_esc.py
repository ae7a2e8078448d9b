"""Neural-network extremum seeking controller (NN-ESC), 2-D.

The optimizer of Teixeira & Zak ("Analog neural nonderivative optimizers", IEEE TNN 9(4),
1998) in the two-dimensional form used by Calli, Caarls, Wisse & Jonker ("Active vision via
extremum seeking for robots in unstructured environments", IEEE T-ASE 15(4), 2018, eqs. 1-13).
It turns one measured number f (to be *maximised*) into a 2-D velocity reference u.

The paper's equations (Calli et al. 2018, section II-A; text in ``shared/papers/``):

* eq. 1   f_r = f_p + f_w          reference: peak detector plus W-switch output;
* eq. 2   e = f_r - f              error;
* eq. 3   df_p/dt = M if e < 0, else 0        (the peak detector only rises);
* eq. 4   |df/dt| < M              (the peak detector can follow the objective);
* eqs. 5-7 hysteresis switches with memory ("previous state" inside +-delta_i):
          u_1 = -U if e < -delta_1, U if e > delta_1;
          u_2 = 0 if e < -delta_2, -U if e > delta_2;
          u_3 = 0 if e < -delta_3, 2U if e > delta_3;
* eq. 8   u = (u_1 + u_2, u_2 + u_3);
* eq. 9   initial state (u_1, u_2, u_3) = (-U, 0, 0);
* eqs. 10-11  delta_1 < delta_2 < delta_3 < Delta;
* eq. 12  df_w/dt = -W if e > Delta, 0 if e < -Delta, previous otherwise (the W switch);
* eq. 13  dx_r/dt = u              (the velocity reference; here the viewsphere integrator).

How this module implements them (discretised at ``period_sec``):

* ``f_p`` in the state is the paper's reference f_r (eq. 1): the paper's f_w only ever ramps
  f_r down (eq. 12, at slope W while the W switch is on) and its f_p only ramps f_r up (eq. 3,
  at slope M while e < 0), so one variable carries both: during a reset it falls by W h per
  sample; otherwise it rises towards f by at most M h and *never past f* (the discrete form of
  eq. 3, which in continuous time stops rising when e reaches 0) and holds while f is below.
  ``f_w`` in the state is the W switch's slope state (0 or W), i.e. -df_w/dt of eq. 12.
* e = f_p - f (eq. 2), the drop of the measurement below the reference.
* switches h_1 in {-U, U}, h_2 in {0, U}, h_3 in {0, U} (eqs. 5-7), each switching at
  e >= delta_i / e <= -delta_i (the paper's strict inequalities; the same except on the
  boundary);
* output (eq. 8, see *Deviation* below): u = (h_1, 0) if h_2 = 0; (0, -U) if h_2 = U and
  h_3 = 0; (0, U) if h_2 = h_3 = U;
* W switch (eq. 12): on once e >= Delta (a reset starts: one full NN-ESC cycle, counted in
  ``cycles``), off once e <= -Delta (by then every switch is back in its first state,
  because -Delta < -delta_3 < -delta_2 < -delta_1).

So with a steadily falling objective the output walks through the four search directions
(-U,0) -> (U,0) -> (0,-U) -> (0,U) as e passes delta_1, delta_2, delta_3 (a coordinate search
that keeps a direction as long as f does not drop by more than the hysteresis width), exactly
as eq. 8 gives while e rises; past Delta every direction has failed and the W switch resets
the reference, which starts a new cycle from the current point. A rise of f faster than M
makes e negative and returns the switches to their first state.

Deviation from eq. 8 (documented; the default, ``output_form="nested"``): the paper sums the switch outputs,
u = (u_1 + u_2, u_2 + u_3). While e rises the switches flip in the nested order and both
forms give the same four directions. While e *falls* (a reset, or f rising again) the paper's
u_1 flips back first, so its sum passes through (-2U, -U), (-2U, U) and (-U, 2U) (speeds up to
sqrt(5) U) before reaching (-U, 0); this module keeps the second-axis direction (0, -+U) until
h_2 flips back and then returns (h_1, 0) = (-U, 0), so its speed is always U. This
reconstruction was written before the paper's text was available, from the behaviour the
paper describes and the parameter set of the authors' ROS package ``esc_nn`` (A = U, M,
B = W, ddelta_1..3, delta = Delta); the equation numbers in the code refer to the list above.
``NnEscParams(output_form="paper")`` gives eq. 8 as printed: with the paper's u_2 = -h_2 and
u_3 = 2 h_3, u = (h_1 - h_2, -h_2 + 2 h_3) (the same four directions while e rises; the sums
above while it falls).

Discretisation and timing
-------------------------
At sample k (time t_k = k * period_sec) the step uses the measurement f_k taken at t_k and
the peak detector value *before* the sample: e_k = f_p,k - f_k; the switches and the W switch
are updated from e_k, the velocity u_k is formed from the new switch states and held until
the next sample (zero-order hold), and then the peak detector advances to f_p,k+1 using f_k.
Hence the velocity available after the update at t_k reflects the measurement at t_k.

Known behaviour: every line search ends past the line maximum (where f has dropped by
delta_2 on the first axis, by Delta on the second), so with little noise the optimizer ends
in a cycle that circles the maximum inside a band of about 2 Delta in objective value rather
than converging onto it; measurement noise and the time barrier of the objective break that
cycle (see benchmarks/esc_benchmark.py).

Known behaviour under noise above Delta: a single dip of more than Delta takes e past every
width in one sample, so the output jumps from the first direction to the fourth (and a reset
starts) and the next rise returns it to the first; the second and third directions are
skipped and the search becomes a drift along the sum of the first and fourth directions.
That is what the recognition loop's unfiltered f_g does (docs/recognition_studies.md,
"Why the NN-ESC walks away from good views"); :mod:`av_drake.control.fg_filter` is the
optional remedy on the objective side (eq. 4 and the widths above the noise), the NN-ESC itself is unchanged.

The first valid measurement initialises the optimizer (f_p = f_r = f, switches (-U, 0, 0),
W switch off), so the first output is (-U, 0). A non-finite measurement never enters the
state: the previous velocity is returned and ``invalid_samples`` is incremented.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from av_drake.control._stepped_system import SteppedOptimizerSystem
from av_drake._checks import check_period, is_integer, is_real, plain_numbers

__all__ = [
    "GRASPING",
    "OUTPUT_FORMS",
    "RECOGNITION",
    "RESTART_MODES",
    "STATE_SIZE",
    "NnEsc",
    "NnEscCore",
    "NnEscParams",
    "initial_state",
    "redraw_heading",
    "restart_state",
    "step_state",
]

# Layout of the flat state vector shared by NnEscCore and the NnEsc LeafSystem.
_INIT = 0  # 1.0 once the first valid measurement has initialised the optimizer
_FP = 1  # peak detector output f_p
_FW = 2  # W switch output f_w (0 or W)
_H1 = 3  # hysteresis switch 1 state (-U or +U)
_H2 = 4  # hysteresis switch 2 state (0 or U)
_H3 = 5  # hysteresis switch 3 state (0 or U)
_UX = 6  # velocity reference u (2), held between samples
_UY = 7
_CYCLES = 8  # number of W-switch starts since (re)initialisation
_INVALID = 9  # number of non-finite measurements ignored
_HEADING = 10  # angle (rad) the switch directions are turned by (restart_mode "redraw"; else 0)
_RESTARTS = 11  # number of restarts (the ``restart`` input) since the start
STATE_SIZE = 12

#: The readings of eq. 8 (see the module docstring): the default first.
OUTPUT_FORMS = ("nested", "paper")
#: What a restart keeps (see ``NnEscParams.restart_mode``): the default first.
RESTART_MODES = ("initial", "keep", "redraw")
# _INIT value of a restart that keeps the switches: re-initialise f_p, f_w and the cycle
# count with the next valid measurement, keep h_1..h_3 and the velocity.
_INIT_KEEP = -1.0


@dataclasses.dataclass(frozen=True)
class NnEscParams:
    """Parameters of the NN-ESC (defaults: the paper's recognition values).

    Attributes
    ----------
    U : float
        Speed of every search direction (units of the controlled coordinate per second; in
        av_drake m/s tangential on the viewsphere).
    delta1, delta2, delta3 : float
        Hysteresis half-widths of the three nested direction switches (objective units);
        they set how much the objective may drop before the next direction is tried, and
        absorb measurement noise smaller than delta1.
    Delta : float
        Half-width of the W (reset) switch; must exceed delta3.
    M : float
        Largest rising slope of the peak detector (objective units per second).
    W : float
        Slope at which the W switch pulls the peak detector down during a reset
        (objective units per second).
    output_form : {"nested", "paper"}
        How eq. 8 combines the switches (see the module docstring): ``"nested"`` (the
        default, the form every committed result was made with) keeps the speed at U;
        ``"paper"`` is the printed sum u = (u_1 + u_2, u_2 + u_3).
    restart_mode : {"initial", "keep", "redraw"}
        What a restart (the ``restart`` input; the recognition supervisor's class change)
        does. ``"initial"`` (this class's default, eq. 9; the recognition loop uses
        ``"keep"``, ``av_drake.recognition.loop.RECOGNITION_NN_ESC``): the next valid
        measurement re-initialises everything, so the output returns to the first direction
        (-U, 0) (eq. 9). ``"keep"``: only the reference restarts (f_p = f,
        W switch off, ``cycles`` 0); the switches h_1..h_3 and so the current search
        direction are kept, so a class change does not send the search back into the
        same first direction every time. ``"redraw"``: as ``"initial"``, and the search
        directions are turned by a new seeded random angle, uniform in [0, 2 pi) (the paper
        draws "the initial velocity of the robot ... randomly" for each run, and a restart
        starts the optimizer anew), so a class change starts the search in a fresh direction
        rather than the run's first one.
    """

    U: float = 0.02
    delta1: float = 0.08
    delta2: float = 0.11
    delta3: float = 0.14
    Delta: float = 0.17
    M: float = 0.2
    W: float = 0.5
    output_form: str = "nested"
    restart_mode: str = "initial"

    def __post_init__(self):
        plain_numbers(self)
        if self.restart_mode not in RESTART_MODES:
            raise ValueError(f"NnEscParams.restart_mode must be one of {RESTART_MODES}, got {self.restart_mode!r}")
        if self.output_form not in OUTPUT_FORMS:
            raise ValueError(f"NnEscParams.output_form must be one of {OUTPUT_FORMS}, got {self.output_form!r}")
        for name in ("U", "delta1", "delta2", "delta3", "Delta", "M", "W"):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"NnEscParams.{name} must be finite and > 0, got {value!r}")
        if not (self.delta1 < self.delta2 < self.delta3 < self.Delta):
            raise ValueError(
                "NnEscParams needs delta1 < delta2 < delta3 < Delta, got "
                f"delta1={self.delta1!r}, delta2={self.delta2!r}, "
                f"delta3={self.delta3!r}, Delta={self.Delta!r}"
            )

    @classmethod
    def recognition(cls) -> "NnEscParams":
        """The paper's values for active object recognition (the defaults; the recognition
        loop's own default, ``RECOGNITION_NN_ESC``, adds ``restart_mode="keep"``)."""
        return cls()

    @classmethod
    def grasping(cls) -> "NnEscParams":
        """The paper's values for grasp-viewpoint optimisation (wider hysteresis)."""
        return cls(U=0.02, delta1=0.15, delta2=0.2, delta3=0.25, Delta=0.3, M=0.2, W=0.7)


RECOGNITION = NnEscParams.recognition()
GRASPING = NnEscParams.grasping()


def _check_seed(seed) -> int:
    """Return seed as int or raise ValueError naming it."""
    if not is_integer(seed) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    return int(seed)


def _hysteresis(e: float, width: float, previous: float, low: float, high: float) -> float:
    """Relay with memory: ``high`` once e >= width, ``low`` once e <= -width, else previous."""
    if e >= width:
        return high
    if e <= -width:
        return low
    return previous


def switch_output(h1: float, h2: float, h3: float, U: float, form: str = "nested") -> tuple[float, float]:
    """Eq. 8: the velocity (u_x, u_y) of the switch states h_1 in {-U, U}, h_2, h_3 in {0, U}.

    ``"paper"``: the printed sum u = (u_1 + u_2, u_2 + u_3) with the paper's u_1 = h_1,
    u_2 = -h_2 (eq. 6: 0 or -U) and u_3 = 2 h_3 (eq. 7: 0 or 2U).  ``"nested"``: switch 3
    only acts while switch 2 has moved the search to the second axis, (h_1, 0) if h_2 = 0,
    (0, -U) if h_3 = 0, else (0, U); equal to the paper's sum while e rises (the switches
    then flip in the nested order).
    """
    if form == "paper":
        return (h1 - h2, -h2 + 2.0 * h3)
    if form != "nested":
        raise ValueError(f"eq. 8 form must be one of {OUTPUT_FORMS}, got {form!r}")
    if h2 == 0.0:
        return (h1, 0.0)
    if h3 == 0.0:
        return (0.0, -U)
    return (0.0, U)


def _turned(x: np.ndarray, u: tuple[float, float]) -> tuple[float, float]:
    """The switch directions ``u`` turned by the state's heading (0 unless restart_mode "redraw")."""
    theta = x[_HEADING]
    if theta == 0.0:
        return u
    c, s = math.cos(theta), math.sin(theta)
    return (c * u[0] - s * u[1], s * u[0] + c * u[1])


def redraw_heading(seed: int, restart: int) -> float:
    """The seeded random angle (rad, [0, 2 pi)) of restart number ``restart`` (1, 2, ...)."""
    return float(np.random.default_rng([int(seed), 11, int(restart)]).uniform(0.0, 2.0 * np.pi))


def initial_state() -> np.ndarray:
    """The uninitialised state, shape (STATE_SIZE,): waits for the first valid measurement."""
    return np.zeros(STATE_SIZE)


def step_state(params: NnEscParams, period_sec: float, x: np.ndarray, f: float) -> np.ndarray:
    """One NN-ESC sample as a pure function of the flat state.

    Parameters
    ----------
    params : NnEscParams
    period_sec : float
        Sample period h (s).
    x : (STATE_SIZE,) float array
        State before the sample (not modified).
    f : float
        Measured objective at this sample.

    Returns
    -------
    (STATE_SIZE,) float array
        State after the sample; ``x_next[6:8]`` is the velocity reference u to hold until the
        next sample.
    """
    x_next = np.array(x, dtype=float, copy=True)
    if not math.isfinite(f):
        # A corrupt measurement must not reach the peak detector or the switches.
        x_next[_INVALID] += 1.0
        return x_next
    p = params
    if x[_INIT] == _INIT_KEEP:
        # Restart keeping the switches: only the reference restarts (restart_mode "keep").
        x_next[_INIT] = 1.0
        x_next[_FP] = f
        x_next[_FW] = 0.0
        x_next[_UX], x_next[_UY] = _turned(x, switch_output(x[_H1], x[_H2], x[_H3], p.U, p.output_form))
        x_next[_CYCLES] = 0.0
        return x_next
    if x[_INIT] < 0.5:
        # Initialisation with the first measurement: f_r = f_p = f, switches (-U, 0, 0).
        x_next[_INIT] = 1.0
        x_next[_FP] = f
        x_next[_FW] = 0.0
        x_next[_H1], x_next[_H2], x_next[_H3] = -p.U, 0.0, 0.0
        x_next[_UX], x_next[_UY] = _turned(x, (-p.U, 0.0))
        x_next[_CYCLES] = 0.0
        return x_next

    f_p = x[_FP]  # the paper's reference f_r = f_p + f_w (eq. 1)
    e = f_p - f  # eq. 2: drop of the measurement below the reference
    # Eqs. 5-7: nested hysteresis switches with "previous state" memory.
    h1 = _hysteresis(e, p.delta1, x[_H1], -p.U, p.U)
    h2 = _hysteresis(e, p.delta2, x[_H2], 0.0, p.U)
    h3 = _hysteresis(e, p.delta3, x[_H3], 0.0, p.U)
    # Eq. 12: W switch; its off->on transition starts a reset (one full NN-ESC cycle).
    f_w = _hysteresis(e, p.Delta, x[_FW], 0.0, p.W)
    if f_w > 0.0 and x[_FW] == 0.0:
        x_next[_CYCLES] += 1.0
    u = switch_output(h1, h2, h3, p.U, p.output_form)
    # Eqs. 3 and 12 on the reference: during a reset the W switch drives it down at W (so e
    # falls to -Delta and every switch returns to its first state); otherwise it rises
    # towards f at slope at most M (eq. 3, e < 0), never past f, and holds while f is below.
    h = period_sec
    if f_w > 0.0:
        f_p_next = f_p - f_w * h
    elif f > f_p:
        f_p_next = min(f, f_p + p.M * h)
    else:
        f_p_next = f_p
    x_next[_FP] = f_p_next
    x_next[_FW] = f_w
    x_next[_H1], x_next[_H2], x_next[_H3] = h1, h2, h3
    x_next[_UX], x_next[_UY] = _turned(x, u)
    return x_next


class NnEscCore:
    """Pure-numpy NN-ESC (no Drake): ``step(f) -> u``.

    Parameters
    ----------
    params : NnEscParams
    period_sec : float
        Sample period (s) at which ``step`` is called.
    seed : int
        Seeds the headings of restart_mode ``"redraw"`` (unused by the other modes).

    Examples
    --------
    >>> core = NnEscCore(NnEscParams(), period_sec=0.1)
    >>> core.step(0.3)
    array([-0.02,  0.  ])
    """

    def __init__(self, params: NnEscParams = NnEscParams(), period_sec: float = 0.1, seed: int = 0):
        if not isinstance(params, NnEscParams):
            raise ValueError(f"params must be an NnEscParams, got {params!r}")
        self._params = params
        self._period = check_period(period_sec)
        self._seed = _check_seed(seed)
        self._x = initial_state()

    # -- stepping -------------------------------------------------------------------------
    def step(self, f: float) -> np.ndarray:
        """Feed one measurement; return the velocity reference u, shape (2,)."""
        self._x = step_state(self._params, self._period, self._x, float(f))
        return self._x[_UX:_UY + 1].copy()

    def reset(self) -> None:
        """Restart: the next valid measurement re-initialises the optimizer.

        Same as a ``restart`` of the LeafSystem: ``cycles`` returns to 0, while the
        diagnostic ``invalid_samples`` counter is kept.
        """
        self._x = restart_state(self._x, self._params.restart_mode, self._seed)

    # -- flat-state interface shared with the LeafSystem ------------------------------------
    def step_state(self, x: np.ndarray, f: float) -> np.ndarray:
        """Pure step on an external state vector (see module ``step_state``)."""
        return step_state(self._params, self._period, np.asarray(x, dtype=float), float(f))

    def pack(self) -> np.ndarray:
        """Copy of the current state vector, shape (STATE_SIZE,)."""
        return self._x.copy()

    def unpack(self, x: np.ndarray) -> None:
        """Replace the current state by ``x`` (shape (STATE_SIZE,))."""
        x = np.asarray(x, dtype=float)
        if x.shape != (STATE_SIZE,):
            raise ValueError(f"state must have shape ({STATE_SIZE},), got {x.shape}")
        self._x = x.copy()

    # -- read-only views ---------------------------------------------------------------------
    @property
    def params(self) -> NnEscParams:
        return self._params

    @property
    def period_sec(self) -> float:
        return self._period

    @property
    def initialized(self) -> bool:
        return bool(self._x[_INIT] > 0.5)

    @property
    def f_p(self) -> float:
        """Peak detector output."""
        return float(self._x[_FP])

    @property
    def f_w(self) -> float:
        """W switch output (0 or W)."""
        return float(self._x[_FW])

    @property
    def switch_states(self) -> tuple[float, float, float]:
        """States (h_1, h_2, h_3) of the three hysteresis switches."""
        return float(self._x[_H1]), float(self._x[_H2]), float(self._x[_H3])

    @property
    def velocity(self) -> np.ndarray:
        """Last velocity reference u, shape (2,)."""
        return self._x[_UX:_UY + 1].copy()

    @property
    def cycles(self) -> int:
        """Number of resets started by the W switch (full NN-ESC cycles)."""
        return int(self._x[_CYCLES])

    @property
    def invalid_samples(self) -> int:
        """Number of non-finite measurements ignored."""
        return int(self._x[_INVALID])


def restart_state(x: np.ndarray, mode: str = "initial", seed: int = 0) -> np.ndarray:
    """State after a restart (``NnEscParams.restart_mode``).

    ``"initial"``: uninitialised, keeping only the invalid-sample count, the restart count and
    the heading (0 unless ``"redraw"`` turned it). ``"keep"``: the same
    but keeping the switch states h_1..h_3 and the held velocity too (if the optimizer was
    initialised; else as ``"initial"``); the next valid measurement restarts the reference
    f_p = f with the W switch off and ``cycles`` 0. ``"redraw"``: as ``"initial"`` with the
    heading of restart n set to ``redraw_heading(seed, n)``. Every mode counts the restart.
    """
    if mode not in RESTART_MODES:
        raise ValueError(f"restart mode must be one of {RESTART_MODES}, got {mode!r}")
    x_next = initial_state()
    x_next[_INVALID] = x[_INVALID]
    x_next[_RESTARTS] = x[_RESTARTS] + 1.0
    x_next[_HEADING] = x[_HEADING]
    if mode == "keep" and x[_INIT] != 0.0:
        x_next[_INIT] = _INIT_KEEP
        x_next[_H1:_UY + 1] = x[_H1:_UY + 1]
    if mode == "redraw":
        x_next[_HEADING] = redraw_heading(seed, int(x_next[_RESTARTS]))
    return x_next


class NnEsc(SteppedOptimizerSystem):
    """NN-ESC as a Drake system: objective in, 2-D velocity reference out.

    .. pydrake_system::

        name: NnEsc
        input_ports:
        - objective
        - restart (optional)
        output_ports:
        - velocity
        - cycles

    ``objective`` (size 1) is sampled by a periodic discrete update every ``period_sec``
    starting at t = 0; the whole optimizer state (``STATE_SIZE`` values, layout as in
    ``NnEscCore``) is the system's discrete state, stepped by the same ``step_state`` as the
    core. ``velocity`` (size 2) and ``cycles`` (size 1) are read from that state, so after the
    update at t_k they reflect the measurement at t_k and are held until t_k+1 (before the
    first update the velocity is zero). ``restart`` (size 1, optional: unconnected means no
    restart): a value > 0.5 at an update re-initialises the optimizer with that update's
    measurement (first output (-U, 0) again, ``cycles`` back to 0; with
    ``params.restart_mode == "keep"`` only the reference and ``cycles``, the direction is kept;
    with ``"redraw"`` the directions are turned by a new angle drawn from ``seed``).

    Parameters
    ----------
    params : NnEscParams
    period_sec : float
    seed : int
        Seeds the headings of restart_mode ``"redraw"`` (unused by the other modes).
    """

    def __init__(self, params: NnEscParams = NnEscParams(), *, period_sec: float = 0.1, seed: int = 0):
        if not isinstance(params, NnEscParams):
            raise ValueError(f"params must be an NnEscParams, got {params!r}")
        super().__init__(params=params, period_sec=check_period(period_sec), x0=initial_state(),
                         step=step_state,
                         restart=functools.partial(restart_state, mode=params.restart_mode, seed=_check_seed(seed)),
                         velocity_slice=slice(_UX, _UY + 1), cycles_index=_CYCLES)
