"""Manipulability for the two depth rotations, as a null-space joint velocity.

Ude, Omrcen, Cheng (2008), Sec. 2.2, eqs. (6-7).  With ``j_u``, ``j_v`` the world
directions of the image axes (eq. 2 of the servo) and ``J_rot`` (3, n) the rotational
part of the robot Jacobian at the grasp point::

    J_dr = [j_u j_v]^# J_rot                               (7)   (2, n)
    w(q) = sqrt(det(J_dr W_m J_dr^T))                             manipulability
    q_n  = K_m grad_q w                                     (6)   (n,)

The gradient is analytic for a serial chain of revolute joints: column i of ``J_rot`` is
the world axis ``z_i`` of joint i, and ``dz_i/dq_k = z_k x z_i`` for k < i (0 otherwise).
``[j_u j_v]`` is held constant in the derivative: it depends on q only through the grasp
point's position, which the primary task of eq. (5) keeps fixed, so along the null-space
directions where ``q_n`` acts the derivative is exact.  ``finite_difference_gradient``
is the numerical reference (also usable on other chains).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import JacobianWrtVariable, RevoluteJoint
from pydrake.systems.framework import LeafSystem, ValueProducer

from av_drake.motion.camera_diff_ik import check_frame_of_plant

# --------------------------------------------------------------------------- pure core


def depth_rotation_jacobian(j_u, j_v, J_rot) -> np.ndarray:
    """Eq. (7): ``J_dr = [j_u j_v]^# J_rot`` (2, n); rows = rotation about j_u, about j_v."""
    return np.linalg.pinv(np.column_stack([j_u, j_v])) @ np.asarray(J_rot, float)


def _weights(W_m, n) -> np.ndarray:
    if W_m is None:
        return np.eye(n)
    W_m = np.asarray(W_m, float)
    return np.diag(W_m) if W_m.ndim == 1 else W_m


def manipulability(J_dr, W_m=None) -> float:
    """``sqrt(det(J_dr W_m J_dr^T))`` for ``J_dr`` (2, n), ``W_m`` (n,) diagonal or (n, n)."""
    J_dr = np.asarray(J_dr, float)
    M = J_dr @ _weights(W_m, J_dr.shape[1]) @ J_dr.T
    return float(np.sqrt(max(np.linalg.det(M), 0.0)))


def joint_limit_weights(q, q_lower, q_upper) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal weights ``h(q)`` (n,) and their derivatives ``h'(q)`` (n,) that vanish at the limits.

    ``h_i = 1 - s_i^4`` with ``s_i = (2 q_i - lo_i - hi_i) / (hi_i - lo_i)`` (1 mid-range,
    0 at a limit, flat in between), the optional joint-limit term of ``W_m``.
    """
    q, lo, hi = (np.asarray(a, float) for a in (q, q_lower, q_upper))
    span = hi - lo
    s = np.clip((2.0 * q - lo - hi) / span, -1.0, 1.0)
    return 1.0 - s**4, -4.0 * s**3 * 2.0 / span


def manipulability_gradient(J_rot, A, W_m=None, dW_m=None) -> tuple[float, np.ndarray]:
    """Analytic ``(w, grad_q w)`` (float, (n,)) for a serial revolute chain.

    ``J_rot`` (3, n): joint axes in W in chain order (Drake's angular Jacobian);
    ``A`` (2, 3) = ``[j_u j_v]^#``, held constant; ``W_m`` (n,) diagonal weights (or
    (n, n)); ``dW_m`` (n,) optional derivative of each diagonal weight with respect to its
    own joint (weights that depend on q, e.g. :func:`joint_limit_weights`).  Uses
    ``dw = tr(adj(M) dM) / (2 w)`` with ``M = J_dr W_m J_dr^T`` (2, 2); at ``w = 0`` the
    gradient is returned as 0 (no direction is preferred there).
    """
    Z = np.asarray(J_rot, float)
    A = np.asarray(A, float)
    n = Z.shape[1]
    W = _weights(W_m, n)
    J_dr = A @ Z
    M = J_dr @ W @ J_dr.T
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    w = float(np.sqrt(max(det, 0.0)))
    if w < 1e-12:
        return w, np.zeros(n)
    adj = np.array([[M[1, 1], -M[0, 1]], [-M[1, 0], M[0, 0]]])
    JW = J_dr @ W  # (2, n)
    # dZ[k, :, i] = dz_i/dq_k = z_k x z_i for i > k, else 0 (written out: np.cross is slow)
    a, b = Z.T[:, None, :], Z.T[None, :, :]  # (n, 1, 3), (1, n, 3)
    cross = a[..., [1, 2, 0]] * b[..., [2, 0, 1]] - a[..., [2, 0, 1]] * b[..., [1, 2, 0]]  # (k, i, 3)
    cross *= np.triu(np.ones((n, n)), 1)[:, :, None]
    dJ = np.einsum("ab,kib->kai", A, cross)  # (k, 2, n): d J_dr / d q_k
    dM = np.einsum("kai,bi->kab", dJ, JW)  # (k, 2, 2), plus its transpose
    grad = np.einsum("ab,kba->k", adj, dM + dM.transpose(0, 2, 1)) / (2.0 * w)
    if dW_m is not None:
        # d M / d q_k from the weight: dW_k J_dr[:, k] J_dr[:, k]^T
        grad += np.asarray(dW_m, float) * np.einsum("ik,ij,jk->k", J_dr, adj, J_dr) / (2.0 * w)
    return w, grad


def finite_difference_gradient(w_of_q: Callable, q, step: float = 1e-6) -> np.ndarray:
    """Central differences of a scalar function ``w_of_q(q)`` at ``q`` (n,)."""
    q = np.asarray(q, float)
    grad = np.zeros_like(q)
    for k in range(q.size):
        dq = np.zeros_like(q)
        dq[k] = step
        grad[k] = (w_of_q(q + dq) - w_of_q(q - dq)) / (2.0 * step)
    return grad


def null_space_velocity(gradient, gain: float) -> np.ndarray:
    """Eq. (6): ``q_n = K_m grad w`` (n,)."""
    return gain * np.asarray(gradient, float)


# --------------------------------------------------------------------------- LeafSystem


@dataclass(frozen=True)
class ManipulabilityNullSpaceParams:
    """Parameters of :class:`ManipulabilityNullSpace`.

    Attributes
    ----------
    gain : K_m of eq. (6) (>= 0; 0 reports w without moving, strategy 1 of Sec. 5.1).
    weights : (n,) diagonal W_m, or None for I.
    gradient : "analytic" (serial revolute chain, checked) or "finite_difference".
    joint_limit_weighting : multiply ``W_m`` by :func:`joint_limit_weights`, so the
        gradient also drives joints away from their limits (the paper's "additional
        conditions can be applied in the null space, e.g. joint limits").
    max_speed : the null-space joint speed is scaled to at most this norm (rad/s).
    """

    gain: float = 1.0
    weights: Optional[tuple] = None
    gradient: str = "analytic"
    joint_limit_weighting: bool = False
    max_speed: float = 0.5

    def __post_init__(self):
        if not (np.isfinite(self.gain) and self.gain >= 0):
            raise ValueError(f"ManipulabilityNullSpace gain must be >= 0, got {self.gain!r}")
        if self.gradient not in ("analytic", "finite_difference"):
            raise ValueError(f"ManipulabilityNullSpace gradient must be 'analytic' or "
                             f"'finite_difference', got {self.gradient!r}")
        if not (np.isfinite(self.max_speed) and self.max_speed > 0):
            raise ValueError(f"ManipulabilityNullSpace max_speed must be positive, got {self.max_speed!r}")


def _is_serial_revolute_chain(plant) -> bool:
    """True when the plant's joints with dofs are revolute, in q order, each child of the last."""
    joints = [plant.get_joint(j) for j in plant.GetJointIndices() if plant.get_joint(j).num_positions()]
    joints.sort(key=lambda j: j.position_start())
    if not all(isinstance(j, RevoluteJoint) for j in joints):
        return False
    if [j.position_start() for j in joints] != list(range(plant.num_positions())):
        return False
    bodies = [j.child_body() for j in joints]
    for upstream, joint in zip(bodies[:-1], joints[1:]):
        # the parent of each joint must be (welded to) the previous joint's child
        if joint.parent_body().index() != upstream.index():
            return False
    return True


class ManipulabilityNullSpace(LeafSystem):
    """The null-space velocity of eq. (6) for the depth-rotation manipulability of eq. (7).

    .. pydrake_system::

        name: ManipulabilityNullSpace
        input_ports:
        - robot_position
        - image_axes
        output_ports:
        - joint_velocities
        - manipulability
        - gradient

    ===========================  ===========================================================
    port                         meaning
    ===========================  ===========================================================
    ``robot_position`` (nq)      arm joint positions
    ``image_axes`` (6)           ``[j_u; j_v]`` in W (the servo's output of the same name)
    ``joint_velocities`` (nq)    ``q_n = K_m grad w`` (eq. 6), norm capped at ``max_speed``
    ``manipulability`` (1)       ``w = sqrt(det(J_dr W_m J_dr^T))``
    ``gradient`` (nq)            ``grad_q w``
    ===========================  ===========================================================

    The outputs are computed on demand from the inputs (direct feedthrough, one Jacobian
    per evaluation, cached).  When ``image_axes`` is zero or degenerate (the servo has not
    run yet) or an input is not finite, every output is zero.

    Parameters
    ----------
    plant : finalized arm-only MultibodyPlant.
    frame : the frame whose rotation is optimised (the grasp frame).
    """

    def __init__(self, plant, frame, *, params: Optional[ManipulabilityNullSpaceParams] = None,
                 **overrides):
        super().__init__()
        check_frame_of_plant(plant, frame, "frame")
        base = params if params is not None else ManipulabilityNullSpaceParams()
        try:
            self._params = replace(base, **overrides)
        except TypeError as err:
            raise ValueError(f"unknown ManipulabilityNullSpace parameter in {sorted(overrides)!r}") from err
        nq = plant.num_positions()
        if plant.num_velocities() != nq:
            raise ValueError("plant must have nq == nv")
        p = self._params
        if p.weights is not None:
            w = np.asarray(p.weights, float)
            if w.shape != (nq,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
                raise ValueError(f"ManipulabilityNullSpace weights must be {nq} positive numbers, got {p.weights!r}")
        if p.gradient == "analytic" and not _is_serial_revolute_chain(plant):
            raise ValueError("the analytic gradient needs a serial chain of revolute joints; "
                             "use gradient='finite_difference'")
        self._plant = plant
        self._frame = frame
        self._nq = nq
        self._q_lo = plant.GetPositionLowerLimits()
        self._q_hi = plant.GetPositionUpperLimits()
        if p.joint_limit_weighting and not (np.all(np.isfinite(self._q_lo)) and np.all(np.isfinite(self._q_hi))):
            raise ValueError("joint_limit_weighting needs finite joint position limits")
        self._q = self.DeclareVectorInputPort(name="robot_position", size=nq)
        self._axes = self.DeclareVectorInputPort(name="image_axes", size=6)
        self._plant_context = self.DeclareCacheEntry(
            description="scratch arm plant context",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(plant.CreateDefaultContext()),
                calc=lambda context, value: None),
            prerequisites_of_calc={self.nothing_ticket()})
        self._result = self.DeclareCacheEntry(
            description="(w, gradient)",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make((0.0, np.zeros(nq))),
                calc=self._calc_result),
            prerequisites_of_calc={self._q.ticket(), self._axes.ticket()})
        self.DeclareVectorOutputPort("joint_velocities", nq, self._calc_velocity,
                                     prerequisites_of_calc={self._result.ticket()})
        self.DeclareVectorOutputPort("manipulability", 1,
                                     lambda c, o: o.SetAtIndex(0, self._result.Eval(c)[0]),
                                     prerequisites_of_calc={self._result.ticket()})
        self.DeclareVectorOutputPort("gradient", nq,
                                     lambda c, o: o.SetFromVector(self._result.Eval(c)[1]),
                                     prerequisites_of_calc={self._result.ticket()})

    @property
    def params(self) -> ManipulabilityNullSpaceParams:
        return self._params

    def evaluate(self, plant_context, q, j_u, j_v) -> tuple[float, np.ndarray]:
        """``(w, grad w)`` at ``q`` (uses and overwrites ``plant_context``)."""
        B = np.column_stack([j_u, j_v])
        A = np.linalg.solve(B.T @ B, B.T)  # [j_u j_v]^# (2, 3); j_u, j_v independent (checked)
        base = np.ones(self._nq) if self._params.weights is None else np.asarray(self._params.weights, float)

        def weights(qq):
            if not self._params.joint_limit_weighting:
                return base, None
            h, dh = joint_limit_weights(qq, self._q_lo, self._q_hi)
            return base * h, base * dh

        def J_rot_at(qq):
            self._plant.SetPositions(plant_context, qq)
            return self._plant.CalcJacobianAngularVelocity(
                plant_context, JacobianWrtVariable.kV, self._frame,
                self._plant.world_frame(), self._plant.world_frame())

        if self._params.gradient == "analytic":
            return manipulability_gradient(J_rot_at(q), A, *weights(q))
        grad = finite_difference_gradient(lambda qq: manipulability(A @ J_rot_at(qq), weights(qq)[0]), q)
        return manipulability(A @ J_rot_at(q), weights(q)[0]), grad

    def _calc_result(self, context, value) -> None:
        q = self._q.Eval(context)
        axes = self._axes.Eval(context)
        j_u, j_v = axes[:3], axes[3:]
        zero = (0.0, np.zeros(self._nq))
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(axes))):
            value.set_value(zero)
            return
        cos = abs(j_u @ j_v) / max(np.linalg.norm(j_u) * np.linalg.norm(j_v), 1e-300)
        if not (np.linalg.norm(j_u) > 1e-6 and np.linalg.norm(j_v) > 1e-6 and cos < 1.0 - 1e-9):
            value.set_value(zero)
            return
        w, grad = self.evaluate(self._plant_context.Eval(context), q, j_u, j_v)
        if not (np.isfinite(w) and np.all(np.isfinite(grad))):
            w, grad = zero
        value.set_value((w, grad))

    def _calc_velocity(self, context, output) -> None:
        q_n = null_space_velocity(self._result.Eval(context)[1], self._params.gain)
        speed = np.linalg.norm(q_n)
        if speed > self._params.max_speed:
            q_n = q_n * (self._params.max_speed / speed)
        output.SetFromVector(q_n)
