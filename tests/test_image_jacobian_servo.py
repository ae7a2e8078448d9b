"""ImageJacobianServo: pure cores (eqs. 1-5, 8) without Drake, then the LeafSystem."""

import numpy as np
import pytest

from av_drake.control.image_jacobian_servo import (
    control_velocity,
    damped_pseudo_inverse,
    image_axes,
    image_jacobian,
    joint_velocity_command,
    limit_approach,
    limit_joint_velocity,
    null_space_projector,
    project,
    weighted_generalized_inverse,
    ImageJacobianServoParams,
)

K = (300.0, 310.0, 160.0, 120.0)


def _camera(seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(3, 3))
    Q, R = np.linalg.qr(A)
    Q = Q * np.sign(np.diag(R))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    p_WC = rng.normal(size=3)
    # a point 0.4-1.0 m in front of the camera, off the optical axis
    p_C = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15), rng.uniform(0.4, 1.0)])
    R_WC = Q
    return R_WC.T, p_WC, p_WC + R_WC @ p_C


@pytest.mark.parametrize("seed", range(5))
def test_image_jacobian_matches_finite_differences(seed):
    R_CW, p_WC, p_W = _camera(seed)
    J = image_jacobian(p_W, R_CW, p_WC, K)
    h = 1e-6
    J_fd = np.column_stack([(project(p_W + h * e, R_CW, p_WC, K) - project(p_W - h * e, R_CW, p_WC, K)) / (2 * h)
                            for e in np.eye(3)])
    np.testing.assert_allclose(J, J_fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_null_vector_is_the_ray_and_leaves_image_point_still(seed):
    R_CW, p_WC, p_W = _camera(seed)
    J = image_jacobian(p_W, R_CW, p_WC, K)
    j_u, j_v, N = image_axes(J, p_W, p_WC)
    assert np.linalg.norm(N) == pytest.approx(1.0)
    assert abs(N @ J[0]) < 1e-9 * np.linalg.norm(J[0]) and abs(N @ J[1]) < 1e-9 * np.linalg.norm(J[1])
    ray = (p_WC - p_W) / np.linalg.norm(p_WC - p_W)
    np.testing.assert_allclose(N, ray, atol=1e-9)  # towards the camera
    # a finite move along the ray keeps the projection (exactly, for a pinhole)
    np.testing.assert_allclose(project(p_W + 0.1 * N, R_CW, p_WC, K), project(p_W, R_CW, p_WC, K), atol=1e-9)
    np.testing.assert_allclose([j_u @ j_u, j_v @ j_v], [1.0, 1.0])


def test_point_behind_camera_is_an_error():
    R_CW, p_WC, p_W = _camera(0)
    with pytest.raises(ValueError, match="in front of the camera"):
        image_jacobian(p_WC - (p_W - p_WC), R_CW, p_WC, K)


@pytest.mark.parametrize("weights", [None, np.array([1.0, 2.0, 0.5]), np.diag([3.0, 1.0, 1.0])])
def test_weighted_inverse_is_a_right_inverse(weights):
    R_CW, p_WC, p_W = _camera(1)
    J = image_jacobian(p_W, R_CW, p_WC, K)
    np.testing.assert_allclose(J @ weighted_generalized_inverse(J, weights), np.eye(2), atol=1e-10)


def test_controllers_move_towards_the_target_and_size_along_the_ray():
    R_CW, p_WC, p_W = _camera(2)
    J = image_jacobian(p_W, R_CW, p_WC, K)
    _, _, N = image_axes(J, p_W, p_WC)
    uv = project(p_W, R_CW, p_WC, K)
    target = np.array([160.0, 120.0])
    x_c = control_velocity((*uv, 50.0), (*target, 50.0), (2.0, 0.01), J, N)
    np.testing.assert_allclose(J @ x_c, 2.0 * (target - uv), atol=1e-8)  # eq. (4) in the image
    x_c = control_velocity((*target, 40.0), (*target, 50.0), (2.0, 0.01), J, N)
    np.testing.assert_allclose(x_c, 0.1 * N, atol=1e-12)  # only along the ray, towards the camera
    np.testing.assert_allclose(J @ x_c, 0.0, atol=1e-9)


def test_approach_is_capped_near_the_minimum_distance_and_reversed_past_it():
    R_CW, p_WC, p_W = _camera(3)
    J = image_jacobian(p_W, R_CW, p_WC, K)
    _, _, N = image_axes(J, p_W, p_WC)
    uv = project(p_W, R_CW, p_WC, K)
    # a far too small object: the size control pulls it towards the camera at 0.3 m/s
    x_c = control_velocity((uv[0] + 10.0, uv[1], 20.0), (*uv, 50.0), (2.0, 0.01), J, N)
    assert x_c @ N == pytest.approx(0.3)
    far = limit_approach(x_c, N, 1.0, 0.4, 0.5)
    np.testing.assert_allclose(far, x_c)  # 1.2 m/s allowed: unchanged
    near = limit_approach(x_c, N, 0.45, 0.4, 0.5)
    assert near @ N == pytest.approx(0.1)  # (0.45 - 0.4) / 0.5
    np.testing.assert_allclose(J @ near, J @ x_c, atol=1e-9)  # the centring part is kept
    past = limit_approach(x_c, N, 0.3, 0.4, 0.5)
    assert past @ N == pytest.approx(-0.2)  # backs off
    receding = -0.2 * N
    np.testing.assert_allclose(limit_approach(receding, N, 0.3, 0.4, 0.5), receding)


def _arm_jacobian(seed, m=3, n=7):
    return np.random.default_rng(seed).normal(size=(m, n))


@pytest.mark.parametrize("m", [3, 5, 6])
def test_null_space_projection_leaves_task_velocity_unchanged(m):
    J = _arm_jacobian(m, m)
    x = np.arange(1.0, m + 1)
    q_n = np.random.default_rng(9).normal(size=7)
    q0, _, _ = joint_velocity_command(J, x)
    q1, _, _ = joint_velocity_command(J, x, q_n)
    np.testing.assert_allclose(J @ q0, x, atol=1e-9)  # regular: the exact inverse
    np.testing.assert_allclose(J @ q1, x, atol=1e-9)  # the null-space term adds no task motion
    assert np.linalg.norm(q1 - q0) > 0.1
    N = null_space_projector(J)
    np.testing.assert_allclose(N @ N, N, atol=1e-10)


def test_damped_inverse_is_bounded_at_a_singularity():
    J = _arm_jacobian(4)
    J[2] = J[1] * (1 + 1e-9)  # rank deficient
    J_pinv = damped_pseudo_inverse(J, epsilon=0.02, lambda_max=0.05)
    assert np.all(np.isfinite(J_pinv))
    assert np.linalg.norm(J_pinv, 2) <= 1.0 / (2 * 0.05) + 1e-9  # max of s / (s^2 + l^2)
    exact = damped_pseudo_inverse(_arm_jacobian(4))
    np.testing.assert_allclose(_arm_jacobian(4) @ exact, np.eye(3), atol=1e-10)


def test_joint_limits_scale_and_clip():
    q = np.array([0.0, 0.99, -0.5])
    v = limit_joint_velocity(np.array([4.0, 2.0, 0.0]), q, -np.ones(3), np.ones(3), np.array([1.0, 1.0, 1.0]), 0.1)
    assert np.all(np.abs(v) <= 1.0 + 1e-12)
    assert q[1] + 0.1 * v[1] <= 1.0 + 1e-12
    np.testing.assert_allclose(v[0], 1.0)  # scaled uniformly by 4


@pytest.mark.parametrize("field, value", [("position_gain", 0.0), ("size_gain", -1.0),
                                          ("period_sec", float("nan")), ("desired_size", 0.0),
                                          ("weights", (1.0, -1.0, 1.0)), ("desired_uv", (1.0,)),
                                          ("min_distance_m", 0.0), ("distance_time_constant_sec", 0.0)])
def test_invalid_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ImageJacobianServoParams(**{field: value})
