"""ManipulabilityNullSpace (eqs. 6-7): the analytic gradient against numerical references."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.math import RigidTransform

from av_drake.motion.manipulability import (
    ManipulabilityNullSpace,
    ManipulabilityNullSpaceParams,
    depth_rotation_jacobian,
    finite_difference_gradient,
    manipulability,
    manipulability_gradient,
)
from av_drake.paths import models_dir


def _rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _chain_axes(q, fixed):
    """World joint axes (3, n) of a serial revolute chain (pure numpy forward kinematics)."""
    R = np.eye(3)
    cols = []
    for qi, F in zip(q, fixed):
        R = R @ F
        cols.append(R[:, 2])
        R = R @ _rot([0, 0, 1], qi)
    return np.column_stack(cols)


def _image_axes(seed):
    rng = np.random.default_rng(seed)
    j_u = rng.normal(size=3)
    j_v = rng.normal(size=3)
    return j_u / np.linalg.norm(j_u), j_v / np.linalg.norm(j_v)


@pytest.mark.parametrize("seed", range(4))
def test_analytic_gradient_matches_finite_differences_pure(seed):
    rng = np.random.default_rng(seed)
    fixed = [_rot(rng.normal(size=3), rng.uniform(0, np.pi)) for _ in range(7)]
    q = rng.uniform(-2, 2, size=7)
    j_u, j_v = _image_axes(seed)
    A = np.linalg.pinv(np.column_stack([j_u, j_v]))
    W = rng.uniform(0.5, 2.0, size=7)
    w, grad = manipulability_gradient(_chain_axes(q, fixed), A, W)
    assert w == pytest.approx(manipulability(A @ _chain_axes(q, fixed), W))
    ref = finite_difference_gradient(lambda qq: manipulability(A @ _chain_axes(qq, fixed), W), q)
    np.testing.assert_allclose(grad, ref, rtol=1e-5, atol=1e-7)


def test_depth_rotation_jacobian_rows_are_the_image_axes_components():
    j_u, j_v = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    J_rot = np.random.default_rng(0).normal(size=(3, 7))
    np.testing.assert_allclose(depth_rotation_jacobian(j_u, j_v, J_rot), J_rot[:2])


def test_zero_manipulability_has_zero_gradient():
    J_rot = np.zeros((3, 7))
    J_rot[2] = 1.0  # every axis along z: no rotation about x or y
    w, grad = manipulability_gradient(J_rot, np.eye(3)[:2])
    assert w == 0.0 and np.all(grad == 0.0)


def _iiwa():
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    (robot,) = parser.AddModels(str(models_dir() / "iiwa" / "iiwa7_hand.urdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0"), RigidTransform())
    plant.Finalize()
    return plant, plant.GetFrameByName("object_mount")


@pytest.mark.parametrize("gradient", ["analytic", "finite_difference"])
def test_system_gradient_matches_drake_jacobian_finite_differences(gradient):
    plant, frame = _iiwa()
    dut = ManipulabilityNullSpace(plant, frame, gain=2.0, gradient=gradient, max_speed=1e9)
    context = dut.CreateDefaultContext()
    q = np.array([0.1, 0.5, -0.2, -1.3, 0.3, 1.0, 0.2])
    j_u, j_v = np.array([0.0, 1.0, 0.0]), np.array([0.2, 0.0, -0.98])
    dut.GetInputPort("robot_position").FixValue(context, q)
    dut.GetInputPort("image_axes").FixValue(context, np.r_[j_u, j_v])
    A = np.linalg.pinv(np.column_stack([j_u, j_v]))
    pc = plant.CreateDefaultContext()

    def w_of_q(qq):
        plant.SetPositions(pc, qq)
        J_rot = plant.CalcJacobianSpatialVelocity(pc, JacobianWrtVariable.kV, frame, np.zeros(3),
                                                  plant.world_frame(), plant.world_frame())[:3]
        return manipulability(A @ J_rot)

    ref = finite_difference_gradient(w_of_q, q, step=1e-5)
    grad = dut.GetOutputPort("gradient").Eval(context)
    np.testing.assert_allclose(grad, ref, rtol=1e-4, atol=1e-6)
    assert dut.GetOutputPort("manipulability").Eval(context)[0] == pytest.approx(w_of_q(q))
    np.testing.assert_allclose(dut.GetOutputPort("joint_velocities").Eval(context), 2.0 * grad)


def test_gradient_ascent_raises_manipulability():
    plant, frame = _iiwa()
    dut = ManipulabilityNullSpace(plant, frame, gain=1.0)
    context = dut.CreateDefaultContext()
    q = np.array([0.0, 0.5, 0.0, -1.3, 0.0, 0.2, 0.0])  # wrist nearly straight: low w
    dut.GetInputPort("image_axes").FixValue(context, np.r_[0, 1.0, 0, 0, 0, -1.0])
    ws = []
    for _ in range(20):
        dut.GetInputPort("robot_position").FixValue(context, q)
        ws.append(dut.GetOutputPort("manipulability").Eval(context)[0])
        q = q + 0.05 * dut.GetOutputPort("joint_velocities").Eval(context)
    assert ws[-1] > ws[0] * 1.05


def test_degenerate_or_nan_input_gives_zero_not_nan():
    plant, frame = _iiwa()
    dut = ManipulabilityNullSpace(plant, frame)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("robot_position").FixValue(context, np.full(7, np.nan))
    dut.GetInputPort("image_axes").FixValue(context, np.zeros(6))
    for name in ("joint_velocities", "manipulability", "gradient"):
        value = dut.GetOutputPort(name).Eval(context)
        assert np.all(value == 0.0)


@pytest.mark.parametrize("kwargs, needle", [({"gain": -1.0}, "gain"), ({"gradient": "magic"}, "gradient"),
                                            ({"max_speed": 0.0}, "max_speed")])
def test_invalid_parameters(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        ManipulabilityNullSpaceParams(**kwargs)


def test_joint_limit_weighted_gradient_matches_finite_differences():
    from av_drake.motion.manipulability import joint_limit_weights

    rng = np.random.default_rng(4)
    fixed = [_rot(rng.normal(size=3), rng.uniform(0, np.pi)) for _ in range(7)]
    lo, hi = -np.full(7, 2.5), np.full(7, 2.0)
    q = rng.uniform(-2.2, 1.8, size=7)
    A = np.linalg.pinv(np.column_stack(_image_axes(1)))
    h, dh = joint_limit_weights(q, lo, hi)
    _, grad = manipulability_gradient(_chain_axes(q, fixed), A, h, dh)
    ref = finite_difference_gradient(
        lambda qq: manipulability(A @ _chain_axes(qq, fixed), joint_limit_weights(qq, lo, hi)[0]), q)
    np.testing.assert_allclose(grad, ref, rtol=1e-5, atol=1e-7)
    assert np.all(joint_limit_weights(lo, lo, hi)[0] == 0.0)


def test_system_joint_limit_weighting_matches_its_finite_difference_mode():
    plant, frame = _iiwa()
    q = np.array([0.1, 1.9, -0.2, -1.3, 0.3, 1.9, 0.2])  # two joints near their limits
    out = []
    for gradient in ("analytic", "finite_difference"):
        dut = ManipulabilityNullSpace(plant, frame, gradient=gradient, joint_limit_weighting=True)
        context = dut.CreateDefaultContext()
        dut.GetInputPort("robot_position").FixValue(context, q)
        dut.GetInputPort("image_axes").FixValue(context, np.r_[0, 1.0, 0, 0.2, 0, -0.98])
        out.append(dut.GetOutputPort("gradient").Eval(context).copy())
    np.testing.assert_allclose(out[0], out[1], rtol=1e-4, atol=1e-6)


def test_a_frame_of_another_plant_is_refused():
    # Two iiwa plants built alike: the same frame names and indices, but the second's frame
    # would silently give the first plant's Jacobian of a frame it does not own.
    plant, frame = _iiwa()
    _, other_frame = _iiwa()
    assert other_frame.name() == frame.name() and other_frame.index() == frame.index()
    with pytest.raises(ValueError, match=f"frame {frame.name()!r} does not belong to plant"):
        ManipulabilityNullSpace(plant, other_frame)
    ManipulabilityNullSpace(plant, frame)  # its own frame is taken
