"""Camera differential inverse kinematics: desired camera pose -> arm joint velocities.

Each period the commanded camera spatial velocity is::

    V_cmd = V_WC_desired + e(X_WC, X_WC_desired) / tau

with ``e = [log(R_desired R^T); p_desired - p]`` (world frame, rad and m) and ``tau`` the
pose time constant; ``V_cmd`` is scaled down as a whole (direction kept) to the camera's
translational and angular speed limits and handed to Drake's
``DoDifferentialInverseKinematics`` (joint position and velocity limits, joint centering
towards a nominal posture in the Jacobian's null space).  The feed-forward term makes a
smoothly moving target tracked without lag; the feedback term removes what the
linearisation leaves.

When Drake reports that the solver is stuck (the velocity along ``V_cmd`` had to be scaled
below ``maximum_scaling_to_report_stuck``) or finds no solution, or when an input is not
finite, the system commands zero joint velocity and reports it on ``status``; it never
outputs NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsParameters,
    DifferentialInverseKinematicsStatus,
    DoDifferentialInverseKinematics,
    InverseKinematics,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.solvers import Solve
from pydrake.systems.framework import Context, LeafSystem, ValueProducer

#: ``status`` output codes.
STATUS_SOLVED = 0
STATUS_STUCK = 1
STATUS_NO_SOLUTION = 2

_STATUS_CODES = {
    DifferentialInverseKinematicsStatus.kSolutionFound: STATUS_SOLVED,
    DifferentialInverseKinematicsStatus.kStuck: STATUS_STUCK,
    DifferentialInverseKinematicsStatus.kNoSolutionFound: STATUS_NO_SOLUTION,
}


@dataclass(frozen=True)
class CameraDiffIKParams:
    """Parameters of :class:`CameraDiffIK`.

    Attributes
    ----------
    period_sec : float
        Update period (s), also the differential-IK time step.
    pose_time_constant : float or None
        ``tau`` (s) of the pose-error feedback, >= ``period_sec``; None means
        ``5 * period_sec`` (see :meth:`time_constant`).  ``tau == period_sec`` would remove
        the whole error in one step, which a station that integrates the command one
        period late turns into a sustained oscillation.
    max_translational_speed : float
        Camera speed limit (m/s) applied to the commanded spatial velocity.
    max_angular_speed : float
        Camera angular speed limit (rad/s).
    joint_velocity_limits : ((nv,), (nv,)) or None
        Lower and upper joint velocity limits; None takes them from the plant (which must
        then be finite).
    joint_position_limits : ((nq,), (nq,)) or None
        Lower and upper joint position limits; None takes them from the plant.
    nominal_posture : (nq,) or None
        Posture the null-space term pulls towards; None takes the plant's default positions.
    joint_centering_gain : float
        Gain (1/s) of the null-space pull towards ``nominal_posture`` (it acts only where
        the Jacobian has a null space: a 6-joint arm at a regular pose has none).
    maximum_scaling_to_report_stuck : float
        Drake's threshold on the velocity scaling below which it reports "stuck".
    """

    period_sec: float = 0.01
    pose_time_constant: Optional[float] = None
    max_translational_speed: float = 0.25
    max_angular_speed: float = 1.5
    joint_velocity_limits: Optional[tuple] = None
    joint_position_limits: Optional[tuple] = None
    nominal_posture: Optional[tuple] = None
    joint_centering_gain: float = 0.1
    maximum_scaling_to_report_stuck: float = 0.01

    def __post_init__(self):
        for name in ("period_sec", "max_translational_speed", "max_angular_speed"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        tau = self.pose_time_constant
        if tau is not None and not (np.isfinite(tau) and tau >= self.period_sec):
            raise ValueError(
                f"pose_time_constant must be >= period_sec={self.period_sec!r}, "
                f"got {self.pose_time_constant!r}"
            )
        if not (np.isfinite(self.joint_centering_gain) and self.joint_centering_gain >= 0.0):
            raise ValueError(
                f"joint_centering_gain must be >= 0, got {self.joint_centering_gain!r}"
            )
        if not 0.0 <= self.maximum_scaling_to_report_stuck < 1.0:
            raise ValueError(
                "maximum_scaling_to_report_stuck must be in [0, 1), got "
                f"{self.maximum_scaling_to_report_stuck!r}"
            )

    def time_constant(self) -> float:
        """The pose-error time constant ``tau`` (s) in use."""
        if self.pose_time_constant is None:
            return 5.0 * self.period_sec
        return float(self.pose_time_constant)


def pose_error(X_current: RigidTransform, X_desired: RigidTransform) -> np.ndarray:
    """Spatial displacement (6,) ``[rotation vector; translation]`` in W from current to desired.

    The rotation vector is ``log(R_desired R_current^T)`` (axis times angle, rad): rotating
    the current frame about it, in W, for unit time at unit rate gives the desired one.
    """
    dR = X_desired.rotation().multiply(X_current.rotation().inverse()).ToAngleAxis()
    return np.concatenate(
        [dR.axis() * dR.angle(), X_desired.translation() - X_current.translation()]
    )


def saturate_spatial_velocity(
    V, max_angular_speed: float, max_translational_speed: float
) -> np.ndarray:
    """Scale ``V`` (6,) ``[w; v]`` uniformly so that ``|w|`` and ``|v|`` are within limits.

    Uniform scaling keeps the direction of the commanded twist, so a saturated command
    still moves the camera straight towards the target pose.
    """
    V = np.asarray(V, dtype=float)
    scale = 1.0
    w_norm, v_norm = np.linalg.norm(V[:3]), np.linalg.norm(V[3:])
    if w_norm > max_angular_speed:
        scale = min(scale, max_angular_speed / w_norm)
    if v_norm > max_translational_speed:
        scale = min(scale, max_translational_speed / v_norm)
    return scale * V


def camera_velocity_command(
    X_WC: RigidTransform,
    X_WC_desired: RigidTransform,
    V_WC_feedforward,
    params: CameraDiffIKParams,
) -> np.ndarray:
    """The saturated camera spatial velocity (6,) ``[w; v]`` to hand to differential IK."""
    feedback = pose_error(X_WC, X_WC_desired) / params.time_constant()
    V = np.asarray(V_WC_feedforward, dtype=float) + feedback
    return saturate_spatial_velocity(V, params.max_angular_speed, params.max_translational_speed)


def _limits(given, plant_lo, plant_hi, name: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (lo, hi) arrays of size n, from ``given`` or the plant's."""
    if given is None:
        lo, hi = np.asarray(plant_lo, float), np.asarray(plant_hi, float)
    else:
        if len(given) != 2:
            raise ValueError(f"{name} must be (lower, upper), got {given!r}")
        lo, hi = (np.asarray(x, float).reshape(-1) for x in given)
    if lo.shape != (n,) or hi.shape != (n,):
        raise ValueError(f"{name} must have {n} entries each, got {lo.shape} and {hi.shape}")
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
        raise ValueError(f"{name} must satisfy lower <= upper, got {lo!r}, {hi!r}")
    return lo, hi


def check_frame_of_plant(plant: MultibodyPlant, frame: Frame, what: str = "camera_frame") -> None:
    """ValueError unless ``plant`` is finalized and ``frame`` is one of its own frames (a frame
    of another plant, even one built the same way with the same names and indices, is refused)."""
    if not plant.is_finalized():
        raise ValueError("plant must be finalized")
    if frame.GetParentPlant() is not plant:
        raise ValueError(f"{what} {frame.name()!r} does not belong to plant (it is a frame of another "
                         "MultibodyPlant)")


class CameraDiffIK(LeafSystem):
    """Joint velocities that move a camera frame to a desired pose (differential IK).

    .. pydrake_system::

        name: CameraDiffIK
        input_ports:
        - X_WC_desired
        - V_WC_desired (optional)
        - robot_position
        output_ports:
        - joint_velocities
        - status

    ==========================  ===========================================================
    port                        meaning
    ==========================  ===========================================================
    ``X_WC_desired`` (abstract) desired camera pose (RigidTransform) in W
    ``V_WC_desired`` (6)        feed-forward ``[w; v]`` in W; zero when not connected
    ``robot_position`` (nq)     current arm joint positions
    ``joint_velocities`` (nv)   command, held for one period; zero unless solved
    ``status`` (1)              0 solved, 1 stuck (the motion along the command had to be
                                scaled to ~0 by the limits), 2 no solution (or an input was
                                not finite)
    ==========================  ===========================================================

    Both outputs are discrete state, updated every ``period_sec`` from the inputs sampled
    at that instant (zero-order hold).  The plant is used for kinematics only; it must be a
    finalized arm-only plant whose positions are exactly the arm's joints.  Its scratch
    Context lives in a cache entry of *this* system's Context, so Contexts (and their
    clones) never share it.

    Parameters
    ----------
    plant : MultibodyPlant
        Finalized kinematic model of the arm, nq == nv.
    camera_frame : Frame
        Camera frame of ``plant`` (Drake camera convention).
    params : CameraDiffIKParams, optional
        Defaults to ``CameraDiffIKParams()``; keyword overrides below win over it.
    **overrides
        Any field of :class:`CameraDiffIKParams` (e.g. ``period_sec=0.02``).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        camera_frame: Frame,
        *,
        params: Optional[CameraDiffIKParams] = None,
        **overrides,
    ):
        super().__init__()
        check_frame_of_plant(plant, camera_frame)
        base = params if params is not None else CameraDiffIKParams()
        try:
            self._params = replace(base, **overrides)
        except TypeError as err:
            raise ValueError(f"unknown CameraDiffIK parameter in {sorted(overrides)!r}") from err
        p = self._params
        nq, nv = plant.num_positions(), plant.num_velocities()
        if nq != nv:
            raise ValueError(f"plant must have nq == nv (revolute/prismatic arm), got {nq}, {nv}")
        self._plant = plant
        self._frame = camera_frame
        v_lo, v_hi = _limits(
            p.joint_velocity_limits,
            plant.GetVelocityLowerLimits(),
            plant.GetVelocityUpperLimits(),
            "joint_velocity_limits",
            nv,
        )
        if not (np.all(np.isfinite(v_lo)) and np.all(np.isfinite(v_hi))):
            raise ValueError(
                f"joint_velocity_limits must be finite (give them if the plant has none), "
                f"got {v_lo!r}, {v_hi!r}"
            )
        q_lo, q_hi = _limits(
            p.joint_position_limits,
            plant.GetPositionLowerLimits(),
            plant.GetPositionUpperLimits(),
            "joint_position_limits",
            nq,
        )
        q0 = plant.GetDefaultPositions() if p.nominal_posture is None else p.nominal_posture
        q0 = np.asarray(q0, dtype=float).reshape(-1)
        if q0.shape != (nq,) or not np.all(np.isfinite(q0)):
            raise ValueError(
                f"nominal_posture must be {nq} finite numbers, got {p.nominal_posture!r}"
            )
        self._joint_position_limits = (q_lo, q_hi)
        self._joint_velocity_limits = (v_lo, v_hi)

        # Constant configuration (never written after construction), so sharing it across
        # Contexts is safe.
        dik = DifferentialInverseKinematicsParameters(nq, nv)
        dik.set_time_step(p.period_sec)
        dik.set_joint_velocity_limits((v_lo, v_hi))
        dik.set_joint_position_limits((q_lo, q_hi))
        dik.set_nominal_joint_position(q0)
        dik.set_joint_centering_gain(p.joint_centering_gain * np.eye(nq))
        dik.set_maximum_scaling_to_report_stuck(p.maximum_scaling_to_report_stuck)
        self._dik = dik

        self._X_desired = self.DeclareAbstractInputPort(
            name="X_WC_desired", model_value=AbstractValue.Make(RigidTransform())
        )
        self._V_desired = self.DeclareVectorInputPort(name="V_WC_desired", size=6)
        self._q = self.DeclareVectorInputPort(name="robot_position", size=nq)
        self._plant_context = self.DeclareCacheEntry(
            description="arm plant context at robot_position",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(plant.CreateDefaultContext()),
                calc=self._calc_plant_context,
            ),
            prerequisites_of_calc={self._q.ticket()},
        )
        self._v_index = self.DeclareDiscreteState(nv)
        self._status_index = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=p.period_sec, offset_sec=0.0, update=self._update
        )
        self.DeclareStateOutputPort(name="joint_velocities", state_index=self._v_index)
        self.DeclareStateOutputPort(name="status", state_index=self._status_index)

    def params(self) -> CameraDiffIKParams:
        """The (validated) parameters."""
        return self._params

    def joint_position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The (lower, upper) joint position limits in use, each (nq,)."""
        return self._joint_position_limits[0].copy(), self._joint_position_limits[1].copy()

    def joint_velocity_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The (lower, upper) joint velocity limits in use, each (nv,)."""
        return self._joint_velocity_limits[0].copy(), self._joint_velocity_limits[1].copy()

    def _calc_plant_context(self, context: Context, value: AbstractValue) -> None:
        q = self._q.Eval(context)
        if np.all(np.isfinite(q)):
            self._plant.SetPositions(value.get_mutable_value(), q)

    def _update(self, context: Context, discrete_state) -> None:
        v, status = self._solve(context)
        discrete_state.get_mutable_vector(self._v_index).SetFromVector(v)
        discrete_state.get_mutable_vector(self._status_index).SetFromVector([float(status)])

    def _solve(self, context: Context) -> tuple[np.ndarray, int]:
        zero = np.zeros(self._plant.num_velocities())
        q = self._q.Eval(context)
        X_desired = self._X_desired.Eval(context)
        V_ff = self._V_desired.Eval(context) if self._V_desired.HasValue(context) else np.zeros(6)
        if not (
            np.all(np.isfinite(q))
            and np.all(np.isfinite(X_desired.GetAsMatrix34()))
            and np.all(np.isfinite(V_ff))
        ):
            return zero, STATUS_NO_SOLUTION
        plant_context = self._plant_context.Eval(context)
        X_WC = self._frame.CalcPoseInWorld(plant_context)
        V_cmd = camera_velocity_command(X_WC, X_desired, V_ff, self._params)
        result = DoDifferentialInverseKinematics(
            self._plant, plant_context, V_cmd, self._frame, self._dik
        )
        status = _STATUS_CODES[result.status]
        v = result.joint_velocities
        if status != STATUS_SOLVED or v is None or not np.all(np.isfinite(v)):
            return zero, STATUS_NO_SOLUTION if status == STATUS_SOLVED else status
        return np.asarray(v, dtype=float).reshape(-1), STATUS_SOLVED


def solve_camera_ik(
    plant: MultibodyPlant,
    camera_frame: Frame,
    X_WC: RigidTransform,
    q_guess,
    *,
    nominal_posture=None,
    position_tolerance: float = 1e-4,
    angle_tolerance: float = 1e-3,
    posture_weight: float = 0.01,
) -> np.ndarray:
    """Joint positions (nq,) that put ``camera_frame`` at ``X_WC``, within the joint limits.

    Solves Drake's ``InverseKinematics`` (position within ``position_tolerance`` m per
    axis, orientation within ``angle_tolerance`` rad, the plant's joint limits) with the
    cost ``posture_weight * |q - q_nominal|^2`` from the initial guess ``q_guess``; use it to
    put the arm at the initial view.

    Parameters
    ----------
    nominal_posture : (nq,) or None
        Posture the cost pulls towards; defaults to ``q_guess``, which selects the IK
        branch nearest the guess.

    Raises
    ------
    ValueError
        On bad arguments, or when the solver finds no feasible configuration.
    """
    check_frame_of_plant(plant, camera_frame)
    nq = plant.num_positions()
    q_guess = np.asarray(q_guess, dtype=float).reshape(-1)
    if q_guess.shape != (nq,) or not np.all(np.isfinite(q_guess)):
        raise ValueError(f"q_guess must be {nq} finite numbers, got {q_guess!r}")
    if nominal_posture is None:
        q_nominal = q_guess
    else:
        q_nominal = np.asarray(nominal_posture, dtype=float).reshape(-1)
    if q_nominal.shape != (nq,) or not np.all(np.isfinite(q_nominal)):
        raise ValueError(f"nominal_posture must be {nq} finite numbers, got {nominal_posture!r}")
    if not isinstance(X_WC, RigidTransform):
        raise ValueError(f"X_WC must be a RigidTransform, got {type(X_WC).__name__}")
    for name, value in (
        ("position_tolerance", position_tolerance),
        ("angle_tolerance", angle_tolerance),
    ):
        if not value > 0.0:
            raise ValueError(f"{name} must be positive, got {value!r}")
    if not posture_weight >= 0.0:
        raise ValueError(f"posture_weight must be >= 0, got {posture_weight!r}")

    ik = InverseKinematics(plant)
    q = ik.q()
    p = X_WC.translation()
    ik.AddPositionConstraint(
        frameB=camera_frame,
        p_BQ=np.zeros(3),
        frameA=plant.world_frame(),
        p_AQ_lower=p - position_tolerance,
        p_AQ_upper=p + position_tolerance,
    )
    ik.AddOrientationConstraint(
        frameAbar=plant.world_frame(),
        R_AbarA=X_WC.rotation(),
        frameBbar=camera_frame,
        R_BbarB=RotationMatrix(),
        theta_bound=angle_tolerance,
    )
    prog = ik.get_mutable_prog()
    prog.AddQuadraticErrorCost(posture_weight * np.eye(nq), q_nominal, q)
    prog.SetInitialGuess(q, q_guess)
    result = Solve(prog)
    if not result.is_success():
        raise ValueError(
            f"no joint configuration puts {camera_frame.name()!r} at p={p.tolist()!r} "
            f"with the requested orientation (solver {result.get_solver_id().name()}: "
            f"{result.get_solution_result()})"
        )
    return np.asarray(result.GetSolution(q), dtype=float)
