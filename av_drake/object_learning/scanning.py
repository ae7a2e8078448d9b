"""Object scanning (Ude et al. 2008, Sec. 2.3 and 5.1): depth rotations with reversals, and
how much of the view sphere a scan covered.

:class:`ScanSupervisor` commands the two depth-rotation rates ``s_c`` of eq. (8) (the
paper's 0.2 and 0.1 rad/s about ``j_u`` and ``j_v``).  As in Sec. 5.1, a rotation goes on
until the arm reaches the end of its workspace (a joint limit or a singularity), then its
direction is reversed.  The scan ends "when the reachable range is covered": with
``stall_sec > 0``, when no new view direction has been reached for ``stall_sec`` (the
robot's own estimate: the camera direction in its grasp frame from forward kinematics
and the hand-eye estimate, :class:`ViewDirectionEstimate`, on a lattice of
``coverage_cells`` directions); with ``stall_sec = 0``, when each rotation has been
reversed ``min_reversals`` times.  ``max_duration_sec`` bounds both.

Which rotation to reverse: at a joint within ``limit_margin_rad`` of a limit, every
rotation whose joint-velocity direction (the servo's ``rotation_joint_directions``)
pushes that joint outwards.  At a singularity, either of the task Jacobian (its smallest
singular value below ``singular_sigma``: on entering it, the rotation that needs the
largest joint speed per rad/s, i.e. the one the arm can no longer follow) or of the
depth-rotation manipulability (``w < singular_w``: every rotation that lowers ``w``,
``grad w . dq/ds_k < 0``).

The view direction (Fig. 8): the camera's direction seen from the object, in the object's
frame, expressed relative to the direction at the start of the scan.  Azimuth and
elevation are its angles about the image's vertical and horizontal axes; the coverage is
the fraction of the sphere of directions within 10 deg of a visited one.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from av_drake.object_learning.plant_scratch import declare_scratch_plant_context
from av_drake._checks import is_integer, plain_numbers


# State layout of ScanSupervisor / scan_step.
_SIGN = slice(0, 2)
_REVERSALS = slice(2, 4)
_LIMIT_HITS = 4
_SINGULAR_HITS = 5
_IN_SINGULAR = 6
_DONE = 7
_AT_LIMIT = 8  # then one flag per joint


@dataclass(frozen=True)
class ScanParams:
    """Parameters of the scan (Sec. 5.1).

    Attributes
    ----------
    rates : the two depth-rotation speeds (rad/s) about j_u and j_v.
    start_sec : time of the centring phase before the rotation starts.
    max_duration_sec : the scan's end at the latest (s after ``start_sec``).
    min_reversals : each rotation reversed this often = the reachable range crossed
        (the end criterion when ``stall_sec`` is 0).
    stall_sec : end the scan when no new view direction was reached for this long
        (0 = use ``min_reversals``).
    coverage_cells : lattice size of the supervisor's own coverage bookkeeping.
    singular_w : manipulability (eq. 6) below which the arm is at a singularity.
    singular_sigma : smallest singular value of the task Jacobian below which it is.
    limit_margin_rad : a joint this close to a limit is at the limit.
    period_sec : supervisor update period.
    """

    rates: tuple = (0.2, 0.1)
    start_sec: float = 3.0
    max_duration_sec: float = 60.0
    min_reversals: int = 3
    stall_sec: float = 0.0
    coverage_cells: int = 1000
    singular_w: float = 0.15
    singular_sigma: float = 0.05
    limit_margin_rad: float = 0.03
    period_sec: float = 0.02

    def __post_init__(self):
        plain_numbers(self)
        r = np.asarray(self.rates, float)
        if r.shape != (2,) or not np.all(np.isfinite(r)) or np.any(r <= 0) or np.any(r > 2.0):
            raise ValueError(f"scan rates must be two speeds in (0, 2] rad/s, got {self.rates!r}")
        for name in ("max_duration_sec", "period_sec", "limit_margin_rad"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"scan {name} must be positive, got {value!r}")
        if not (np.isfinite(self.start_sec) and self.start_sec >= 0):
            raise ValueError(f"scan start_sec must be >= 0, got {self.start_sec!r}")
        for name in ("singular_w", "singular_sigma"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"scan {name} must be >= 0, got {getattr(self, name)!r}")
        if not (np.isfinite(self.stall_sec) and self.stall_sec >= 0):
            raise ValueError(f"scan stall_sec must be finite and >= 0, got {self.stall_sec!r}")
        if not (is_integer(self.coverage_cells) and self.coverage_cells >= 10):
            raise ValueError(f"scan coverage_cells must be an int >= 10, got {self.coverage_cells!r}")
        if not (is_integer(self.min_reversals) and self.min_reversals >= 1):
            raise ValueError(f"scan min_reversals must be an int >= 1, got {self.min_reversals!r}")


def initial_scan_state(n: int, cells: int = 0) -> np.ndarray:
    """The supervisor state (9 + n + cells,) at the start: both rotations positive, no
    events, no view direction visited (``[..., at-limit flags (n), time of the last new
    direction, visited flags (cells)]``)."""
    x = np.zeros(9 + n + cells)
    x[_SIGN] = 1.0
    return x


@functools.lru_cache(maxsize=8)
def _lattice(cells: int) -> np.ndarray:
    return sphere_points(cells)


def scan_rates(params: ScanParams, x, t: float) -> np.ndarray:
    """The commanded ``s_c`` (2,) of eq. (8): zero before the start and after the end."""
    if t < params.start_sec or x[_DONE] > 0.5:
        return np.zeros(2)
    return np.asarray(params.rates, float) * x[_SIGN]


def scan_step(params: ScanParams, x, t, q, w, grad, G, sigma, q_lower, q_upper, d=None) -> np.ndarray:
    """One supervisor update: the next state (see :func:`initial_scan_state`).

    ``q`` (n,) joints, ``w`` manipulability, ``grad`` (n,) its gradient, ``G`` (n, 2) the
    joint velocity per unit rate of each rotation, ``sigma`` the task Jacobian's smallest
    singular value, ``q_lower``/``q_upper`` (n,) limits, ``d`` (3,) the current view
    direction (any fixed frame on the object) for the ``stall_sec`` criterion.
    """
    x = np.array(x, float)
    if t < params.start_sec or x[_DONE] > 0.5:
        return x
    n = len(q)
    r = scan_rates(params, x, t)
    near_hi = np.asarray(q_upper) - q < params.limit_margin_rad
    near_lo = q - np.asarray(q_lower) < params.limit_margin_rad
    at_limit = near_hi | near_lo
    side = np.where(near_hi, 1.0, -1.0)
    flip = np.zeros(2, bool)
    for i in np.nonzero(at_limit)[0]:
        flip |= side[i] * G[i] * r > 1e-9  # this rotation drives joint i further out
    x[_LIMIT_HITS] += np.count_nonzero(at_limit & (x[_AT_LIMIT:_AT_LIMIT + n] < 0.5))
    low_w, low_sigma = w < params.singular_w, sigma < params.singular_sigma
    singular = low_w or low_sigma
    entering = singular and x[_IN_SINGULAR] < 0.5
    if low_w:
        flip |= (np.asarray(grad) @ G) * r < 0.0  # this rotation lowers the manipulability
    if low_sigma and entering:
        flip[np.argmax(np.linalg.norm(G, axis=0) * np.abs(r))] = True
    if entering:
        x[_SINGULAR_HITS] += 1
    x[_IN_SINGULAR] = float(singular)
    x[_AT_LIMIT:_AT_LIMIT + n] = at_limit
    x[_SIGN] = np.where(flip, -x[_SIGN], x[_SIGN])
    x[_REVERSALS] += flip
    last_new = _AT_LIMIT + n
    if params.stall_sec > 0 and d is not None:
        visited = x[last_new + 1:]
        near = _lattice(visited.size) @ (np.asarray(d) / np.linalg.norm(d)) >= np.cos(np.deg2rad(10.0))
        if np.any(near & (visited < 0.5)) or x[last_new] < params.start_sec:
            x[last_new] = t
        visited[near] = 1.0
        covered = t - x[last_new] >= params.stall_sec
    else:
        covered = np.min(x[_REVERSALS]) >= params.min_reversals
    if covered or t - params.start_sec >= params.max_duration_sec:
        x[_DONE] = 1.0
    return x


class ScanSupervisor(LeafSystem):
    """Depth-rotation rates for eq. (8), reversed at joint limits and singularities.

    .. pydrake_system::

        name: ScanSupervisor
        input_ports:
        - robot_position
        - manipulability
        - manipulability_gradient
        - rotation_joint_directions
        - task_singular_value
        - view_direction (optional)
        output_ports:
        - depth_rotation_rate
        - done
        - events

    ``depth_rotation_rate`` (2) goes to the servo; ``done`` (1) is 1 once the scan has
    ended; ``events`` (4) = ``[reversals about j_u, reversals about j_v, joint-limit hits,
    singularity hits]``.  The state (signs, counters, flags) is discrete, updated every
    ``period_sec`` by :func:`scan_step`.  ``view_direction`` (3) feeds the ``stall_sec``
    end criterion (:class:`ViewDirectionEstimate`).
    """

    def __init__(self, *, params: ScanParams, q_lower, q_upper):
        super().__init__()
        self._params = params
        self._lo = np.asarray(q_lower, float)
        self._hi = np.asarray(q_upper, float)
        n = self._lo.size
        self._q = self.DeclareVectorInputPort("robot_position", n)
        self._w = self.DeclareVectorInputPort("manipulability", 1)
        self._grad = self.DeclareVectorInputPort("manipulability_gradient", n)
        self._dirs = self.DeclareVectorInputPort("rotation_joint_directions", 2 * n)
        self._sigma = self.DeclareVectorInputPort("task_singular_value", 1)
        self._view = self.DeclareVectorInputPort("view_direction", 3)
        self._x = self.DeclareDiscreteState(initial_scan_state(n, params.coverage_cells if params.stall_sec > 0 else 0))
        self.DeclarePeriodicDiscreteUpdateEvent(params.period_sec, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "depth_rotation_rate", 2,
            lambda c, o: o.SetFromVector(scan_rates(self._params, c.get_discrete_state(self._x).get_value(),
                                                    c.get_time())),
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket()})
        self.DeclareVectorOutputPort(
            "done", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._x).get_value()[_DONE]),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "events", 4, lambda c, o: o.SetFromVector(c.get_discrete_state(self._x).get_value()[2:6]),
            prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._x).get_value()
        q = self._q.Eval(context)
        w = float(self._w.Eval(context)[0])
        grad = self._grad.Eval(context)
        G = self._dirs.Eval(context).reshape(2, -1).T
        sigma = float(self._sigma.Eval(context)[0])
        if not (np.all(np.isfinite(q)) and np.isfinite(w) and np.all(np.isfinite(grad))
                and np.all(np.isfinite(G)) and np.isfinite(sigma)):
            return
        if not np.any(G):  # the servo has not produced a scanning step yet
            return
        d = self._view.Eval(context) if self._view.HasValue(context) else None
        if d is not None and not (np.all(np.isfinite(d)) and np.linalg.norm(d) > 0):
            d = None
        discrete_state.get_mutable_vector(self._x).SetFromVector(
            scan_step(self._params, x, context.get_time(), q, w, grad, G, sigma, self._lo, self._hi, d))


class ViewDirectionEstimate(LeafSystem):
    """The robot's own view direction: the camera's direction seen from the grasp frame.

    .. pydrake_system::

        name: ViewDirectionEstimate
        input_ports:
        - robot_position
        output_ports:
        - view_direction

    ``view_direction`` (3) = ``R_GW (p_WC - p_WG) / |.|`` with the grasp frame G from
    forward kinematics and the camera position ``p_WC`` of the hand-eye *estimate*; the
    held object is rigid in G, so this is the object's view direction up to a fixed
    rotation.  Zero when the input is not finite.
    """

    def __init__(self, plant, grasp_frame, X_WC_estimate):
        super().__init__()
        self._plant = plant
        self._frame = grasp_frame
        self._p_WC = X_WC_estimate.translation().copy()
        self._q = self.DeclareVectorInputPort("robot_position", plant.num_positions())
        self._plant_context = declare_scratch_plant_context(self, plant)
        self.DeclareVectorOutputPort("view_direction", 3, self._calc)

    def _calc(self, context, output):
        q = self._q.Eval(context)
        if not np.all(np.isfinite(q)):
            output.SetFromVector(np.zeros(3))
            return
        pc = self._plant_context.Eval(context)
        self._plant.SetPositions(pc, q)
        X_WG = self._frame.CalcPoseInWorld(pc)
        v = X_WG.rotation().inverse().multiply(self._p_WC - X_WG.translation())
        output.SetFromVector(v / np.linalg.norm(v))


# --------------------------------------------------------------------------- view directions


def view_directions(R_WO, p_WO, p_WC, R_WC) -> np.ndarray:
    """Unit view directions (N, 3) relative to the first sample (Fig. 8).

    ``R_WO`` (N, 3, 3), ``p_WO`` (N, 3): the object's pose; ``p_WC`` (3,), ``R_WC`` (3, 3):
    the fixed camera.  The camera's direction seen from the object, in the object frame,
    is carried back to the world with the *first* object pose and expressed in the camera
    frame with its sign flipped, so the first direction is close to ``+z`` (towards the
    scene along the optical axis) and ``x``, ``y`` follow the image axes.
    """
    R_WO, p_WO = np.asarray(R_WO, float), np.asarray(p_WO, float)
    to_cam = np.asarray(p_WC, float) - p_WO
    to_cam /= np.linalg.norm(to_cam, axis=1, keepdims=True)
    v_O = np.einsum("nji,nj->ni", R_WO, to_cam)  # R_OW (p_WC - p_WO)
    d_C = -(np.asarray(R_WC).T @ (R_WO[0] @ v_O.T)).T
    return d_C


def azimuth_elevation(d) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (about the image's vertical axis) and elevation (about the horizontal), rad."""
    d = np.asarray(d, float)
    azimuth = np.arctan2(d[:, 0], d[:, 2])
    elevation = np.arctan2(-d[:, 1], np.hypot(d[:, 0], d[:, 2]))
    return azimuth, elevation


def circular_range(angles) -> float:
    """Extent (rad, <= 2 pi) of a set of angles on the circle: 2 pi minus the largest gap."""
    a = np.sort(np.mod(np.asarray(angles, float), 2 * np.pi))
    if a.size < 2:
        return 0.0
    gaps = np.diff(np.r_[a, a[0] + 2 * np.pi])
    return float(2 * np.pi - gaps.max())


def sphere_points(n: int = 4000) -> np.ndarray:
    """``n`` nearly uniform unit vectors (n, 3) (Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z**2)
    return np.c_[r * np.cos(phi), r * np.sin(phi), z]


def coverage_fraction(d, *, radius_deg: float = 10.0, n_sphere: int = 4000) -> float:
    """Fraction of the sphere of directions within ``radius_deg`` of a direction in ``d`` (N, 3)."""
    d = np.asarray(d, float)
    if d.size == 0:
        return 0.0
    grid = sphere_points(n_sphere)
    cos_r = np.cos(np.deg2rad(radius_deg))
    covered = np.zeros(len(grid), bool)
    for chunk in np.array_split(d, max(1, len(d) // 500)):
        covered |= np.max(grid @ chunk.T, axis=1) >= cos_r
    return float(covered.mean())
