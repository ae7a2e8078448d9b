"""The grasp executor: hand-over from the viewpoint search to the grasp, and its execution.

While optimising, the :class:`GraspExecutor` passes the viewsphere's pose through and keeps
the camera pose of the best grasp quality seen (the scorer's f_g, so the view where that
grasp was actually found).  After one full NN-ESC cycle (``cycles >= 1``: the W switch has
started its first reset) once a grasp of at least ``accept_quality`` has been seen, or the
time budget, it returns to
that best view (``grasp_view="best"``, the default; ``"final"`` stays where the search stopped),
synthesises the grasp from the depth image of that instant (the same silhouette -> EFD ->
force-closure pipeline as the scorer) and executes it (if no grasp is found there and the
budget lasts, the search goes on for a new best view):

1. ``align``: rotate the camera about its optical axis so the gripper's closing direction (the
   camera's x axis) lies along the synthesised closing direction, moving to a pre-grasp pose
   ``standoff`` behind the grasp point along the optical axis of the grasp view;
2. ``approach``: straight along that axis until the gripper's grasp centre is at the grasp
   point: the middle of the two contacts back-projected with their depth (the grasp distance
   is read from the depth image; no object model);
   (the fingers open to the contacts' distance plus a pre-grasp margin, not wider);
3. ``close``: command the minimum opening (the grip force saturates at the finger effort limit);
4. ``lift`` 10 cm straight up, 5. ``hold`` 2 s, then ``done``.

The decisions are pure functions (:func:`executor_step`, :func:`plan_grasp`) of the state
and the inputs' values, tested without a Context; the LeafSystem reads its ports and calls them.

A grasp whose finger tips would come below the support plane plus the clearance
(:class:`~av_drake.perception.efd_grasp_system.FingerClearance`) is never executed: the scorer
does not choose it, and :func:`plan_grasp` turns one that reaches it into ``failed``.
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from av_drake.grasping.params import GraspingParams
from av_drake.perception.efd_grasp_system import EfdGraspScorerParams, grasp_in_world, score_depth_image
from av_drake.station.grasp_station import GRIPPER_MAX_WIDTH, GRIPPER_MIN_WIDTH

# Executor phases (the ``phase`` output and the trajectory column).
OPTIMIZE, RETURN, ALIGN, APPROACH, CLOSE, LIFT, HOLD, DONE, FAILED = range(9)
PHASE_NAMES = ("optimize", "return", "align", "approach", "close", "lift", "hold", "done", "failed")


def alignment_angle(direction) -> float:
    """Rotation (rad, about the optical axis) that turns the image x axis onto ``direction``.

    The two-finger gripper is symmetric, so a closing direction and its opposite are the same
    grasp: the smaller of the two rotations is returned, in [-pi/2, pi/2].

    Parameters
    ----------
    direction : (2,) image direction (du, dv), +u right, +v down (need not be unit).
    """
    d = np.asarray(direction, float)
    if d.shape != (2,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
        raise ValueError(f"direction must be a finite non-zero 2-vector, got {direction!r}")
    phi = math.atan2(d[1], d[0])
    if phi > math.pi / 2:
        phi -= math.pi
    elif phi < -math.pi / 2:
        phi += math.pi
    return phi


def grasp_target(p_W, R_WC: RotationMatrix, direction, *, support_z: float, tip_offset: float,
                 tip_clearance: float) -> RigidTransform:
    """World pose of the gripper's grasp centre G for a grasp seen from a camera at ``R_WC``.

    G is at the middle of the two contacts, its axes those of the camera turned by
    :func:`alignment_angle` about the optical axis (so G's x is the closing direction, z the
    approach direction).  If the finger tips (``tip_offset`` along z beyond G) would come
    closer than ``tip_clearance`` to the support plane ``z = support_z``, G is moved back
    along the approach axis until they do not.

    Parameters
    ----------
    p_W : (2, 3) world contact points.
    R_WC : camera orientation of the view the grasp was computed in.
    direction : (2,) image closing direction.
    """
    p_W = np.asarray(p_W, float)
    if p_W.shape != (2, 3) or not np.all(np.isfinite(p_W)):
        raise ValueError(f"p_W must be a finite (2, 3) array, got {p_W!r}")
    R_WG = R_WC @ RotationMatrix.MakeZRotation(alignment_angle(direction))
    z = R_WG.col(2)
    p = p_W.mean(axis=0)
    tip_z = p[2] + tip_offset * z[2]
    lowest = support_z + tip_clearance
    if tip_z < lowest and z[2] < 0:
        p = p - z * (lowest - tip_z) / (-z[2])
    return RigidTransform(R_WG, p)


def smoothstep(s: float) -> tuple:
    """(value, derivative) of the cubic 3 s^2 - 2 s^3 on s clamped to [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return 3 * s * s - 2 * s ** 3, 6 * s - 6 * s * s


def interpolate_pose(X_start: RigidTransform, X_goal: RigidTransform, elapsed: float, duration: float):
    """Pose and spatial velocity (6,) [w; v] in W along a straight, smoothly timed segment.

    The position moves on the line between the two poses and the orientation about the one
    fixed axis of ``R_goal R_start^T``, both with the same cubic time scaling (zero velocity
    at both ends).
    """
    if duration <= 0:
        return X_goal, np.zeros(6)
    s, ds = smoothstep(elapsed / duration)
    ds = ds / duration if 0 < elapsed < duration else 0.0
    dR = (X_goal.rotation() @ X_start.rotation().inverse()).ToAngleAxis()
    R = RotationMatrix(AngleAxis(dR.angle() * s, dR.axis())) @ X_start.rotation()
    dp = X_goal.translation() - X_start.translation()
    X = RigidTransform(R, X_start.translation() + s * dp)
    return X, np.concatenate([dR.axis() * dR.angle() * ds, dp * ds])


def segment_duration(X_start: RigidTransform, X_goal: RigidTransform, speed: float, turn_speed: float,
                     minimum: float = 0.5) -> float:
    """Duration (s) of a segment: at most ``speed`` m/s and ``turn_speed`` rad/s on average x 1.5."""
    distance = np.linalg.norm(X_goal.translation() - X_start.translation())
    angle = (X_goal.rotation() @ X_start.rotation().inverse()).ToAngleAxis().angle()
    # The cubic time scaling peaks at 1.5 x the mean speed.
    return max(minimum, 1.5 * distance / speed, 1.5 * angle / turn_speed)


@dc.dataclass(frozen=True)
class ExecutorState:
    """The GraspExecutor's abstract state (replaced, never mutated)."""

    phase: int = OPTIMIZE
    t0: float = 0.0
    duration: float = 0.0
    X_start: np.ndarray = dc.field(default_factory=lambda: np.eye(4))
    X_goal: np.ndarray = dc.field(default_factory=lambda: np.eye(4))
    width: float = GRIPPER_MAX_WIDTH
    decision_time: float = -1.0
    decision_q: tuple = ()
    decision_cycles: float = 0.0
    grasp: dict = dc.field(default_factory=dict)
    X_WG_grasp: np.ndarray = dc.field(default_factory=lambda: np.eye(4))
    best_quality: float = -math.inf
    X_best: np.ndarray = dc.field(default_factory=lambda: np.eye(4))
    retries: int = 0
    # What the decision saw: its depth image (h, w) and camera pose (4x4), None before it.
    # The run folder's final silhouette is drawn from these, so it shows the decided grasp
    # itself (re-rendering the view later would not: the object has settled since, and a
    # single silhouette pixel can change the grasp and its quality).
    decision_depth: np.ndarray | None = None
    decision_X_WC: np.ndarray | None = None


def cycle_rule_met(params, best_quality: float, cycles: float) -> bool:
    """The paper's end of the search: ``min_cycles`` NN-ESC cycles completed once some view had a
    grasp of at least the acceptable quality (above the invalid one); the budget ends it otherwise."""
    acceptable = best_quality > params.grasp.invalid_quality and best_quality >= params.accept_quality
    return cycles >= params.min_cycles and acceptable


def executor_step(x: ExecutorState, t: float, *, quality: float, cycles: float, X_WC: RigidTransform,
                  params: GraspingParams, X_CG: RigidTransform, decide) -> ExecutorState:
    """One periodic update of the executor (pure): the next state.

    Parameters
    ----------
    x : the current state; t : the update time (s).
    quality : the grasp quality f_g of the current view (the scorer's latest; the invalid
        quality when no grasp is found); cycles : the optimizer's completed cycles;
        X_WC : the measured camera pose.
    X_CG : pose of the gripper's grasp centre in the camera frame (constant).
    decide : ``decide(x, t) -> ExecutorState``: synthesise the grasp on the current view
        (:func:`plan_grasp` on the current depth image); called when the search ends.

    Returns ``x`` itself when nothing changes.
    """
    p = params
    budget = p.search_budget_sec()
    elapsed = t - x.t0
    if x.phase == OPTIMIZE:
        if quality > x.best_quality:
            x = dc.replace(x, best_quality=quality, X_best=X_WC.GetAsMatrix4())
        # A completed cycle ends the search only once some view had a grasp of at least the
        # acceptable quality (above the invalid one); the budget always ends it.
        if cycle_rule_met(p, x.best_quality, cycles) or t >= budget:
            if p.grasp_view == "best" and budget > 0:
                return dc.replace(
                    x, phase=RETURN, t0=t, X_start=X_WC.GetAsMatrix4(), X_goal=x.X_best,
                    decision_cycles=float(cycles),
                    duration=segment_duration(X_WC, RigidTransform(x.X_best), p.move_speed, p.turn_speed))
            return decide(x, t)
        return x
    settle = p.settle_sec if x.phase in (RETURN, ALIGN, APPROACH) else 0.0
    if x.phase in (DONE, FAILED) or elapsed < x.duration + settle:
        return x
    if x.phase == RETURN:
        decided = decide(x, t)
        if decided.phase == FAILED and t < budget:
            # No grasp at the returned view (the best one was a single frame's): search on,
            # a new best view, while the budget lasts.
            return dc.replace(x, phase=OPTIMIZE, t0=t, best_quality=-math.inf, retries=x.retries + 1)
        return decided
    X_goal = RigidTransform(x.X_goal)
    if x.phase == ALIGN:
        X_grasp = RigidTransform(x.X_WG_grasp) @ X_CG.inverse()
        return dc.replace(x, phase=APPROACH, t0=t, X_start=x.X_goal, X_goal=X_grasp.GetAsMatrix4(),
                          duration=segment_duration(X_goal, X_grasp, p.approach_speed, p.turn_speed))
    if x.phase == APPROACH:
        return dc.replace(x, phase=CLOSE, t0=t, duration=p.close_sec, X_start=x.X_goal,
                          width=GRIPPER_MIN_WIDTH)
    if x.phase == CLOSE:
        X_lift = RigidTransform(X_goal.rotation(), X_goal.translation() + [0.0, 0.0, p.lift_height])
        return dc.replace(x, phase=LIFT, t0=t, X_start=x.X_goal, X_goal=X_lift.GetAsMatrix4(),
                          duration=segment_duration(X_goal, X_lift, p.lift_speed, p.turn_speed))
    if x.phase == LIFT:
        return dc.replace(x, phase=HOLD, t0=t, duration=p.hold_sec, X_start=x.X_goal)
    return dc.replace(x, phase=DONE, t0=t, duration=0.0)


def plan_grasp(x: ExecutorState, t: float, *, grasp, contacts, X_WC: RigidTransform, q, cycles: float,
               params: GraspingParams, X_CG: RigidTransform, support_z: float, tip_offset: float) -> ExecutorState:
    """The decision (pure): the state that executes ``grasp`` seen from ``X_WC``, or ``failed``.

    Parameters
    ----------
    grasp : the Grasp synthesised on the current view.
    contacts : ``(p_W (2, 3), closing_W (3,))`` its world contacts, or None when they could
        not be back-projected (then, as for an invalid grasp, the phase is ``failed``).
    q : (nq,) arm joint positions now; cycles : the optimizer's cycles now.
    """
    here = X_WC.GetAsMatrix4()
    cycles = x.decision_cycles if x.phase == RETURN else float(cycles)
    base = dict(t0=t, X_start=here, X_goal=here, decision_time=t, decision_cycles=cycles,
                decision_q=tuple(float(v) for v in q), best_quality=x.best_quality, X_best=x.X_best,
                retries=x.retries)
    if not grasp.valid or contacts is None:
        return ExecutorState(phase=FAILED, grasp=dict(grasp.to_dict()), **base)
    p_W, closing_W = contacts
    fingers = params.finger_clearance()
    width = float(np.linalg.norm(p_W[1] - p_W[0]))
    R_WG = X_WC.rotation() @ RotationMatrix.MakeZRotation(alignment_angle(grasp.direction))
    center = np.mean(p_W, axis=0)
    lowest = float(fingers.lowest_tip_z(center, R_WG.col(0), R_WG.col(2), [width])[0])
    backoff = float(fingers.backoff(lowest, R_WG.col(2), support_z))
    if width > params.max_opening + 1e-6 or width < params.min_opening - 1e-6:
        # Wider or narrower in the world than the grasp opening allows (the scorer's filter
        # rejects such pairs): never executed.
        status = "too_wide" if width > params.max_opening else "too_narrow"
        return ExecutorState(phase=FAILED, grasp=dict(grasp.to_dict(), status=status, width_m=width), **base)
    if backoff > fingers.max_backoff:
        # The scorer never chooses such a grasp; a grasp that reaches here anyway (another
        # depth image, a scorer without the check) is rejected, never executed.
        return ExecutorState(phase=FAILED, grasp=dict(grasp.to_dict(), status="no_clearance",
                                                      lowest_tip_z=lowest), **base)
    X_WG = RigidTransform(R_WG, center - backoff * R_WG.col(2))
    X_pre_G = RigidTransform(X_WG.rotation(), X_WG.translation() - params.standoff * X_WG.rotation().col(2))
    X_pre = X_pre_G @ X_CG.inverse()
    info = dict(grasp.to_dict(), contacts_W=np.asarray(p_W).tolist(), closing_W=np.asarray(closing_W).tolist(),
                width_m=width, backoff_m=backoff,
                alignment_angle=alignment_angle(grasp.direction))
    return ExecutorState(phase=ALIGN, duration=segment_duration(X_WC, X_pre, params.move_speed, params.turn_speed),
                         grasp=info, X_WG_grasp=X_WG.GetAsMatrix4(), width=float(fingers.opening(width)),
                         **dict(base, X_goal=X_pre.GetAsMatrix4()))


class GraspExecutor(LeafSystem):
    """Hands over from the viewpoint search to the grasp, then executes it (a state machine).

    .. pydrake_system::

        name: GraspExecutor
        input_ports:
        - X_WC_viewsphere
        - V_WC_viewsphere
        - cycles
        - depth_image
        - X_WC
        - robot_position
        - quality
        output_ports:
        - X_WC_desired
        - V_WC_desired
        - gripper_width_command
        - phase

    State (abstract, :class:`ExecutorState`): the phase, its start time and duration, the
    segment's start and goal camera poses, the gripper command, and the grasp decided on.
    A periodic update (``period_sec``) advances the phases (:func:`executor_step`, see the
    module docstring); the outputs interpolate the current segment at the context time.  In ``optimize`` the
    viewsphere's pose and velocity pass through.  The decision (at the first update with
    ``cycles >= min_cycles`` or ``t >= budget_sec``) recomputes the grasp from the current
    ``depth_image`` and ``X_WC`` with the scorer's parameters; no valid grasp -> ``failed``
    (the camera holds still).
    """

    def __init__(self, *, camera_info, scorer_params: EfdGraspScorerParams, X_CG: RigidTransform,
                 support_z: float, params: GraspingParams, period_sec: float, tip_offset: float | None = None):
        super().__init__()
        self._info = camera_info
        self._scorer = scorer_params
        self._X_CG = RigidTransform(X_CG)
        self._support_z = float(support_z)
        self._p = params
        self._tip_offset = float(params.finger_clearance().reach if tip_offset is None else tip_offset)
        self._X_vs = self.DeclareAbstractInputPort("X_WC_viewsphere", AbstractValue.Make(RigidTransform()))
        self._V_vs = self.DeclareVectorInputPort("V_WC_viewsphere", 6)
        self._cycles = self.DeclareVectorInputPort("cycles", 1)
        w, h = camera_info.width(), camera_info.height()
        self._depth = self.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F(w, h)))
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._q = self.DeclareVectorInputPort("robot_position", 6)
        self._quality = self.DeclareVectorInputPort("quality", 1)
        self._state = self.DeclareAbstractState(AbstractValue.Make(ExecutorState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec, 0.0, self._update)
        self.DeclareAbstractOutputPort("X_WC_desired", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc_pose)
        self.DeclareVectorOutputPort("V_WC_desired", 6, self._calc_velocity)
        self.DeclareVectorOutputPort("gripper_width_command", 1, self._calc_width,
                                     prerequisites_of_calc={self.all_state_ticket()})
        self.DeclareVectorOutputPort("phase", 1, self._calc_phase, prerequisites_of_calc={self.all_state_ticket()})

    def executor_state(self, context) -> ExecutorState:
        """The ExecutorState in this system's ``context``."""
        return context.get_abstract_state(self._state).get_value()

    def _segment(self, context):
        x = self.executor_state(context)
        return interpolate_pose(RigidTransform(x.X_start), RigidTransform(x.X_goal),
                                context.get_time() - x.t0, x.duration)

    def _calc_pose(self, context, output):
        if self.executor_state(context).phase == OPTIMIZE:
            output.set_value(self._X_vs.Eval(context))
        else:
            output.set_value(self._segment(context)[0])

    def _calc_velocity(self, context, output):
        if self.executor_state(context).phase == OPTIMIZE:
            output.SetFromVector(self._V_vs.Eval(context))
        else:
            output.SetFromVector(self._segment(context)[1])

    def _calc_width(self, context, output):
        output.SetAtIndex(0, self.executor_state(context).width)

    def _calc_phase(self, context, output):
        output.SetAtIndex(0, float(self.executor_state(context).phase))

    def _update(self, context, state):
        x = self.executor_state(context)
        t = context.get_time()
        new = self._next(context, x, t)
        if new is not x:
            state.get_mutable_abstract_state(self._state).set_value(new)
        return EventStatus.Succeeded()

    def _next(self, context, x: ExecutorState, t: float) -> ExecutorState:
        return executor_step(x, t, quality=float(self._quality.Eval(context)[0]),
                             cycles=float(self._cycles.Eval(context)[0]),
                             X_WC=RigidTransform(self._X_WC.Eval(context)), params=self._p, X_CG=self._X_CG,
                             decide=lambda x, t: self._decide(context, t, x))

    def _decide(self, context, t, x: ExecutorState) -> ExecutorState:
        """Synthesise the grasp on the current view; :func:`plan_grasp` does the rest."""
        X_WC = RigidTransform(self._X_WC.Eval(context))
        depth = np.array(self._depth.Eval(context).data, copy=True)
        grasp = score_depth_image(depth, self._info, X_WC, self._scorer)
        contacts = None
        if grasp.valid:
            try:
                contacts = grasp_in_world(grasp, depth, self._info, X_WC)
            except ValueError:
                contacts = None
        decided = plan_grasp(x, t, grasp=grasp, contacts=contacts, X_WC=X_WC, q=self._q.Eval(context),
                             cycles=float(self._cycles.Eval(context)[0]), params=self._p, X_CG=self._X_CG,
                             support_z=self._support_z, tip_offset=self._tip_offset)
        depth = depth.reshape(depth.shape[:2])
        depth.flags.writeable = False  # shared by the states that follow (replaced, never mutated)
        return dc.replace(decided, decision_depth=depth, decision_X_WC=X_WC.GetAsMatrix4())
