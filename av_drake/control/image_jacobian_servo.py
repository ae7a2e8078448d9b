"""Image-Jacobian servo: keep a held object centred in a fixed camera at a desired size.

Ude, Omrcen, Cheng (2008), Sec. 2.2 and 2.3.  A point ``p_W`` held by the arm (the grasp
point) projects through the *estimated* camera ``X_WC`` (hand-eye calibration, Sec. 2.1)
with pinhole intrinsics ``fx, fy``.  Eq. (1), the image Jacobian, maps its world velocity
to image velocity; eq. (2) gives the null vector ``N_im`` along the camera ray; eqs. (3-4)
are the position and size P controllers that produce the world velocity ``x_c``; eq. (5)
maps it to joint velocities through the positional robot Jacobian plus a null-space term
``q_n`` (the manipulability gradient of :mod:`av_drake.motion.manipulability`); eq. (8)
adds the two depth rotations about ``j_u`` and ``j_v`` for scanning.

Sign convention (the paper leaves it open): ``N_im`` points from the point *towards* the
camera, so a positive size rate ``d_c`` brings the object closer and makes it larger.

Every inverse of a robot Jacobian is damped near singularities (``damped_pseudo_inverse``),
and the joint command is scaled to the velocity limits and clipped so that one period
cannot leave the position limits: the output is finite for every finite input.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem, ValueProducer

from av_drake._checks import is_real, plain_numbers

#: ``status`` output codes.
STATUS_OK = 0
STATUS_OBJECT_NOT_VISIBLE = 1  # feature invalid: hold still
STATUS_BAD_INPUT = 2  # non-finite joint positions or feature: hold still
STATUS_BEHIND_CAMERA = 3  # the grasp point is not in front of the estimated camera


# --------------------------------------------------------------------------- pure core


def project(p_W, R_CW, p_WC, intrinsics) -> np.ndarray:
    """Pixel coordinates (2,) of the world point ``p_W`` (3,) in the pinhole camera.

    ``R_CW`` (3, 3) rotates world vectors into the camera frame (Drake/OpenCV convention:
    +z optical axis, +x right, +y down), ``p_WC`` (3,) is the camera centre,
    ``intrinsics = (fx, fy, cx, cy)`` in pixels.
    """
    fx, fy, cx, cy = intrinsics
    x, y, z = np.asarray(R_CW, float) @ (np.asarray(p_W, float) - np.asarray(p_WC, float))
    return np.array([fx * x / z + cx, fy * y / z + cy])


def image_jacobian(p_W, R_CW, p_WC, intrinsics) -> np.ndarray:
    """Eq. (1): J_im (2, 3), with ``[du, dv] = J_im [dx, dy, dz]`` (world velocity of ``p_W``).

    Analytic derivative of :func:`project`: ``d(u, v)/dp_C`` times ``R_CW``.  Raises
    ValueError when the point is not in front of the camera (``z_C <= 0``).
    """
    fx, fy = intrinsics[0], intrinsics[1]
    R_CW = np.asarray(R_CW, float)
    x, y, z = R_CW @ (np.asarray(p_W, float) - np.asarray(p_WC, float))
    if not z > 1e-9:
        raise ValueError(f"point is not in front of the camera (z_C = {z!r})")
    d_uv_d_pC = np.array([[fx / z, 0.0, -fx * x / z**2],
                          [0.0, fy / z, -fy * y / z**2]])
    return d_uv_d_pC @ R_CW


def image_axes(J_im, p_W=None, p_WC=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (2): the unit vectors ``j_u``, ``j_v`` (rows of J_im normalised) and ``N_im``.

    ``N_im = j_u x j_v / |j_u x j_v|`` spans the null space of J_im (the camera ray; the
    paper's ``|j_u x j_u|`` is a typo).  When ``p_W`` and ``p_WC`` are given, ``N_im`` is
    oriented from the point towards the camera.  Each returned vector is (3,).
    """
    J_im = np.asarray(J_im, float)
    j_u = J_im[0] / np.linalg.norm(J_im[0])
    j_v = J_im[1] / np.linalg.norm(J_im[1])
    n = np.array([j_u[1] * j_v[2] - j_u[2] * j_v[1],  # j_u x j_v (np.cross is slow for one pair)
                  j_u[2] * j_v[0] - j_u[0] * j_v[2],
                  j_u[0] * j_v[1] - j_u[1] * j_v[0]])
    N_im = n / np.linalg.norm(n)
    if p_W is not None and p_WC is not None and N_im @ (np.asarray(p_WC) - np.asarray(p_W)) < 0:
        N_im = -N_im
    return j_u, j_v, N_im


def weighted_generalized_inverse(J, W=None) -> np.ndarray:
    """The weighted generalized inverse of eq. (3): ``W^-1 J^T (J W^-1 J^T)^-1``.

    ``J`` (m, n) of full row rank, ``W`` (n,) diagonal weights or (n, n), default I.
    Returns (n, m) with ``J @ J# == I``.
    """
    J = np.asarray(J, float)
    n = J.shape[1]
    if W is None:
        W_inv = np.eye(n)
    else:
        W = np.asarray(W, float)
        W_inv = np.diag(1.0 / W) if W.ndim == 1 else np.linalg.inv(W)
    A = W_inv @ J.T
    return np.linalg.solve(J @ A, A.T).T  # A (J A)^-1, (J A) symmetric


def damped_pseudo_inverse(J, *, epsilon: float = 0.02, lambda_max: float = 0.05, svd=None) -> np.ndarray:
    """Pseudo-inverse (n, m) of ``J`` (m, n), damped near singularities.

    ``J^T (J J^T + lambda^2 I)^-1`` with ``lambda^2 = lambda_max^2 (1 - (s_min/epsilon)^2)``
    when the smallest singular value ``s_min < epsilon``, else 0 (the exact inverse away
    from singularities; bounded joint speed at them).  ``svd`` = ``(U, s, Vt)`` of ``J``
    (reduced) when already computed.
    """
    J = np.asarray(J, float)
    U, s, Vt = svd if svd is not None else np.linalg.svd(J, full_matrices=False)
    s_min = s[-1]
    lam2 = lambda_max**2 * (1.0 - (s_min / epsilon) ** 2) if s_min < epsilon else 0.0
    if lam2 > 0:
        s_inv = s / (s**2 + lam2)
    else:
        s_inv = np.divide(1.0, s, out=np.zeros_like(s), where=s > 1e-12)
    return (Vt.T * s_inv) @ U.T


def null_space_projector(J, svd=None) -> np.ndarray:
    """``N = I - J^+ J`` (n, n): the orthogonal projection onto the null space of ``J`` (m, n)."""
    J = np.asarray(J, float)
    _, s, Vt = svd if svd is not None else np.linalg.svd(J, full_matrices=False)
    V_r = Vt[s > 1e-10 * max(s[0], 1e-300)]
    return np.eye(J.shape[1]) - V_r.T @ V_r


def control_velocity(feature, desired, gains, J_im, N_im, W=None) -> np.ndarray:
    """Eqs. (3-4): world velocity ``x_c`` (3,) of the grasp point.

    ``feature = (u, v, size)`` measured, ``desired = (u_d, v_d, size_d)``,
    ``gains = (K_i, K_d)``: ``i_c = K_i (u_d - u, v_d - v)``, ``d_c = K_d (size_d - size)``
    and ``x_c = J_im# i_c + N_im d_c``.
    """
    u, v, size = feature
    u_d, v_d, size_d = desired
    K_i, K_d = gains
    i_c = K_i * np.array([u_d - u, v_d - v])
    d_c = K_d * (size_d - size)
    return weighted_generalized_inverse(J_im, W) @ i_c + np.asarray(N_im) * d_c


def limit_approach(x_c, N_im, distance_m: float, min_distance_m: float, time_constant_sec: float) -> np.ndarray:
    """``x_c`` with its component along ``N_im`` (towards the camera) capped at
    ``(distance_m - min_distance_m) / time_constant_sec`` (negative past the limit: backs off)."""
    N_im = np.asarray(N_im, float)
    approach = float(x_c @ N_im)
    cap = (distance_m - min_distance_m) / time_constant_sec
    return x_c - N_im * (approach - cap) if approach > cap else x_c


def depth_rotation_jacobian(j_u, j_v, J_rot) -> np.ndarray:
    """Eq. (7): ``J_dr = [j_u j_v]^# J_rot`` (2, n) from the angular Jacobian (3, n)."""
    B = np.column_stack([j_u, j_v])
    return np.linalg.solve(B.T @ B, B.T) @ np.asarray(J_rot, float)  # B^# for independent j_u, j_v


def joint_velocity_command(J_task, task_velocity, q_n=None, *, epsilon=0.02, lambda_max=0.05):
    """Eqs. (5) and (8): ``q_c = J_task# v_task + N_task q_n``.

    ``J_task`` (m, n) is ``J_pos`` (eq. 5) or ``[J_pos; J_dr]`` (eq. 8, optionally with
    a row ``N_im^T J_rot`` that holds the rotation about the ray), ``task_velocity`` (m,),
    ``q_n`` (n,) the null-space joint velocity (default 0).  Returns ``(q_c (n,),
    J_task# (n, m), smallest singular value of J_task)``.
    """
    J_task = np.asarray(J_task, float)
    svd = np.linalg.svd(J_task, full_matrices=False)
    J_pinv = damped_pseudo_inverse(J_task, epsilon=epsilon, lambda_max=lambda_max, svd=svd)
    q_c = J_pinv @ np.asarray(task_velocity, float)
    if q_n is not None:
        q_c = q_c + null_space_projector(J_task, svd) @ np.asarray(q_n, float)
    return q_c, J_pinv, float(svd[1][-1])


def limit_joint_velocity(q_dot, q, q_lower, q_upper, v_limit, period_sec) -> np.ndarray:
    """Scale ``q_dot`` (n,) uniformly into ``|q_dot| <= v_limit``, then clip so that
    ``q + q_dot * period_sec`` stays within ``[q_lower, q_upper]``."""
    q_dot = np.asarray(q_dot, float)
    ratio = np.max(np.abs(q_dot) / np.asarray(v_limit, float))
    if ratio > 1.0:
        q_dot = q_dot / ratio
    return np.clip(q_dot, (np.asarray(q_lower) - q) / period_sec, (np.asarray(q_upper) - q) / period_sec)


# --------------------------------------------------------------------------- LeafSystem


@dataclass(frozen=True)
class ImageJacobianServoParams:
    """Parameters of :class:`ImageJacobianServo`.

    Attributes
    ----------
    period_sec : update period (s).
    position_gain : K_i of eq. (4), 1/s (pixel error -> pixel rate).
    size_gain : K_d of eq. (4), (m/s) per pixel of size error.
    desired_uv : (u_d, v_d) in px; None = the image centre.
    desired_size : size_d in px (the feature's size unit, e.g. sqrt of the pixel area).
    weights : (3,) diagonal W of eq. (3) (world velocity weights).
    hold_ray_rotation : in scanning (eq. 8), add the row ``N_im^T J_rot`` with zero rate,
        i.e. do not use the redundant rotation about the camera ray (strategies 1, 2).
    max_speed : grasp-point speed limit (m/s) applied to ``x_c``.
    epsilon, lambda_max : damping of the robot-Jacobian inverse near singularities.
    min_distance_m : None, or the nearest the grasp point may come to the (estimated) camera
        (not in the paper: a workspace limit, e.g. the stereo matcher's range).  The speed
        towards the camera is capped at ``(distance - min_distance_m) / distance_time_constant_sec``
        (:func:`limit_approach`): the size control slows to a stop at the limit and backs
        off past it, whatever size the object shows (a thin object seen end-on would
        otherwise be pulled into the lens).
    distance_time_constant_sec : see ``min_distance_m``.
    """

    period_sec: float = 0.02
    position_gain: float = 2.0
    size_gain: float = 0.01
    desired_uv: Optional[tuple] = None
    desired_size: float = 100.0
    weights: tuple = (1.0, 1.0, 1.0)
    hold_ray_rotation: bool = False
    max_speed: float = 0.15
    epsilon: float = 0.02
    lambda_max: float = 0.05
    min_distance_m: Optional[float] = None
    distance_time_constant_sec: float = 0.5

    def __post_init__(self):
        plain_numbers(self)
        for name in ("period_sec", "position_gain", "size_gain", "desired_size", "max_speed",
                     "epsilon", "distance_time_constant_sec"):
            value = getattr(self, name)
            if not (is_real(value) and np.isfinite(value) and value > 0):
                raise ValueError(f"ImageJacobianServo {name} must be positive and finite, got {value!r}")
        if not (np.isfinite(self.lambda_max) and self.lambda_max >= 0):
            raise ValueError(f"ImageJacobianServo lambda_max must be >= 0, got {self.lambda_max!r}")
        w = np.asarray(self.weights, float)
        if w.shape != (3,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(f"ImageJacobianServo weights must be 3 positive numbers, got {self.weights!r}")
        if self.min_distance_m is not None and not (np.isfinite(self.min_distance_m) and self.min_distance_m > 0):
            raise ValueError(f"ImageJacobianServo min_distance_m must be None or positive, got {self.min_distance_m!r}")
        if self.desired_uv is not None:
            d = np.asarray(self.desired_uv, float)
            if d.shape != (2,) or not np.all(np.isfinite(d)):
                raise ValueError(f"ImageJacobianServo desired_uv must be (u, v), got {self.desired_uv!r}")


class ImageJacobianServo(LeafSystem):
    """Centre a held object in a fixed camera at a desired size (eqs. 1-5), or scan (eq. 8).

    .. pydrake_system::

        name: ImageJacobianServo
        input_ports:
        - object_feature
        - robot_position
        - null_space_velocity (optional)
        - depth_rotation_rate (optional)
        output_ports:
        - joint_velocities
        - image_axes
        - rotation_joint_directions
        - task_singular_value
        - status

    ================================  ====================================================
    port                              meaning
    ================================  ====================================================
    ``object_feature`` (4)            ``[u, v, size, valid]``: object image centre (px),
                                      size (px), valid > 0.5 when the object is seen
    ``robot_position`` (nq)           arm joint positions
    ``null_space_velocity`` (nq)      ``q_n`` of eq. (5)/(8); zero when not connected
    ``depth_rotation_rate`` (2)       ``s_c`` of eq. (8) (rad/s about ``j_u``, ``j_v``);
                                      zero or not connected = centring only (eq. 5)
    ``joint_velocities`` (nq)         the command, held for one period
    ``image_axes`` (6)                ``[j_u; j_v]`` in W (eq. 2) at the last update
    ``rotation_joint_directions``     (2 nq) the columns of ``J_task#`` for the two depth
                                      rotations (joint velocity per rad/s), zero unless
                                      scanning; a scan supervisor reads them
    ``task_singular_value`` (1)       smallest singular value of the task Jacobian
                                      (``J_pos`` or the stacked one of eq. 8)
    ``status`` (1)                    ``STATUS_*`` code of the last update
    ================================  ====================================================

    All outputs are discrete state updated every ``period_sec`` (zero-order hold).  The
    camera used is ``X_WC_estimate`` (the hand-eye estimate), never the scenario's.  When
    the object is not visible, an input is not finite, or the grasp point is behind the
    camera, the command is zero and ``status`` says why.

    Parameters
    ----------
    plant : finalized arm-only MultibodyPlant (nq == nv), used for kinematics only.
    grasp_frame : frame of ``plant`` at the held point (e.g. the hand's object mount).
    X_WC_estimate : RigidTransform, the estimated camera pose.
    intrinsics : (fx, fy, cx, cy) in px.
    params : ImageJacobianServoParams; keyword overrides win over it.
    """

    def __init__(self, plant, grasp_frame, X_WC_estimate: RigidTransform, intrinsics, *,
                 params: Optional[ImageJacobianServoParams] = None, **overrides):
        super().__init__()
        if not plant.is_finalized():
            raise ValueError("plant must be finalized")
        base = params if params is not None else ImageJacobianServoParams()
        try:
            self._params = replace(base, **overrides)
        except TypeError as err:
            raise ValueError(f"unknown ImageJacobianServo parameter in {sorted(overrides)!r}") from err
        k = np.asarray(intrinsics, float)
        if k.shape != (4,) or not np.all(np.isfinite(k)) or k[0] <= 0 or k[1] <= 0:
            raise ValueError(f"intrinsics must be (fx, fy, cx, cy) with fx, fy > 0, got {intrinsics!r}")
        if not isinstance(X_WC_estimate, RigidTransform):
            raise ValueError(f"X_WC_estimate must be a RigidTransform, got {type(X_WC_estimate).__name__}")
        nq = plant.num_positions()
        if plant.num_velocities() != nq:
            raise ValueError("plant must have nq == nv")
        p = self._params
        self._plant = plant
        self._frame = grasp_frame
        self._K = k
        self._R_CW = X_WC_estimate.rotation().inverse().matrix()
        self._p_WC = X_WC_estimate.translation().copy()
        self._desired_uv = np.asarray(p.desired_uv if p.desired_uv is not None else k[2:], float)
        self._q_lo = plant.GetPositionLowerLimits()
        self._q_hi = plant.GetPositionUpperLimits()
        self._v_max = plant.GetVelocityUpperLimits()
        self._nq = nq
        self._feature = self.DeclareVectorInputPort(name="object_feature", size=4)
        self._q = self.DeclareVectorInputPort(name="robot_position", size=nq)
        self._q_n = self.DeclareVectorInputPort(name="null_space_velocity", size=nq)
        self._s_c = self.DeclareVectorInputPort(name="depth_rotation_rate", size=2)
        self._plant_context = self.DeclareCacheEntry(
            description="arm plant context at robot_position",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(plant.CreateDefaultContext()),
                calc=self._calc_plant_context),
            prerequisites_of_calc={self._q.ticket()})
        self._v_index = self.DeclareDiscreteState(nq)
        self._axes_index = self.DeclareDiscreteState(6)
        self._dirs_index = self.DeclareDiscreteState(2 * nq)
        self._sigma_index = self.DeclareDiscreteState(1)
        self._status_index = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=p.period_sec, offset_sec=0.0,
                                                update=self._update)
        self.DeclareStateOutputPort(name="joint_velocities", state_index=self._v_index)
        self.DeclareStateOutputPort(name="image_axes", state_index=self._axes_index)
        self.DeclareStateOutputPort(name="rotation_joint_directions", state_index=self._dirs_index)
        self.DeclareStateOutputPort(name="task_singular_value", state_index=self._sigma_index)
        self.DeclareStateOutputPort(name="status", state_index=self._status_index)

    @property
    def params(self) -> ImageJacobianServoParams:
        return self._params

    def desired_uv(self) -> np.ndarray:
        return self._desired_uv.copy()

    def _calc_plant_context(self, context, value) -> None:
        q = self._q.Eval(context)
        if np.all(np.isfinite(q)):
            self._plant.SetPositions(value.get_mutable_value(), q)

    def _update(self, context, discrete_state) -> None:
        v, axes, dirs, sigma, status = self._solve(context)
        discrete_state.get_mutable_vector(self._v_index).SetFromVector(v)
        if axes is not None:
            discrete_state.get_mutable_vector(self._axes_index).SetFromVector(axes)
        discrete_state.get_mutable_vector(self._dirs_index).SetFromVector(dirs)
        if sigma is not None:
            discrete_state.get_mutable_vector(self._sigma_index).SetFromVector([sigma])
        discrete_state.get_mutable_vector(self._status_index).SetFromVector([float(status)])

    def _solve(self, context):
        n = self._nq
        zero, zero_dirs = np.zeros(n), np.zeros(2 * n)
        q = self._q.Eval(context)
        feature = self._feature.Eval(context)
        q_n = self._q_n.Eval(context) if self._q_n.HasValue(context) else np.zeros(n)
        s_c = self._s_c.Eval(context) if self._s_c.HasValue(context) else np.zeros(2)
        scanning = bool(np.any(s_c != 0.0))  # eq. (8) while rotating, eq. (5) otherwise
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(q_n)) and np.all(np.isfinite(s_c))):
            return zero, None, zero_dirs, None, STATUS_BAD_INPUT
        if not feature[3] > 0.5:
            return zero, None, zero_dirs, None, STATUS_OBJECT_NOT_VISIBLE
        if not np.all(np.isfinite(feature[:3])):
            return zero, None, zero_dirs, None, STATUS_BAD_INPUT
        plant_context = self._plant_context.Eval(context)
        p_W = self._frame.CalcPoseInWorld(plant_context).translation()
        if (self._R_CW @ (p_W - self._p_WC))[2] <= 1e-3:
            return zero, None, zero_dirs, None, STATUS_BEHIND_CAMERA
        p = self._params
        J_im = image_jacobian(p_W, self._R_CW, self._p_WC, self._K)  # eq. (1)
        j_u, j_v, N_im = image_axes(J_im, p_W, self._p_WC)  # eq. (2)
        x_c = control_velocity(feature[:3], (*self._desired_uv, p.desired_size),
                               (p.position_gain, p.size_gain), J_im, N_im, p.weights)  # eqs. (3-4)
        if p.min_distance_m is not None:
            x_c = limit_approach(x_c, N_im, float(np.linalg.norm(p_W - self._p_WC)), p.min_distance_m,
                                 p.distance_time_constant_sec)
        speed = np.linalg.norm(x_c)
        if speed > p.max_speed:
            x_c = x_c * (p.max_speed / speed)
        J = self._plant.CalcJacobianSpatialVelocity(
            plant_context, JacobianWrtVariable.kV, self._frame, np.zeros(3),
            self._plant.world_frame(), self._plant.world_frame())
        J_rot, J_pos = J[:3], J[3:]
        rows, rates = [J_pos], [x_c]
        if scanning:
            rows.append(depth_rotation_jacobian(j_u, j_v, J_rot))  # eq. (7)
            rates.append(s_c)
            if p.hold_ray_rotation:
                rows.append(N_im[None, :] @ J_rot)
                rates.append([0.0])
        q_c, J_pinv, sigma = joint_velocity_command(np.vstack(rows), np.concatenate(rates), q_n,
                                             epsilon=p.epsilon, lambda_max=p.lambda_max)  # eqs. (5), (8)
        q_c = limit_joint_velocity(q_c, q, self._q_lo, self._q_hi, self._v_max, p.period_sec)
        dirs = J_pinv[:, 3:5].T.reshape(-1) if scanning else zero_dirs
        if not np.all(np.isfinite(q_c)):
            return zero, None, zero_dirs, None, STATUS_BAD_INPUT
        return q_c, np.concatenate([j_u, j_v]), dirs, sigma, STATUS_OK
