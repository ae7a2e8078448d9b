"""ViewsphereIntegrator: the pure core on closed-form cases, then the LeafSystem."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from av_drake.motion.viewsphere import (
    ViewsphereIntegrator,
    ViewsphereIntegratorParams,
    ViewsphereMargins,
    viewsphere_margins,
    viewsphere_rates,
    viewsphere_spatial_velocity,
    viewsphere_step,
)
from av_drake.spatial import viewsphere_pose

CENTER = np.array([0.5, 0.0, 0.1])
RADIUS = 0.3
LIMITS = (np.deg2rad(0.0), np.deg2rad(70.0))
EL0 = np.deg2rad(30.0)


# ---- pure core ---------------------------------------------------------------------------


def test_rates_x_moves_azimuth_only():
    az_rate, el_rate = viewsphere_rates(EL0, [0.06, 0.0], RADIUS, LIMITS)
    assert az_rate == pytest.approx(0.06 / (RADIUS * np.cos(EL0)))
    assert el_rate == 0.0


def test_rates_y_lowers_elevation():
    az_rate, el_rate = viewsphere_rates(EL0, [0.0, 0.03], RADIUS, LIMITS)
    assert az_rate == 0.0
    assert el_rate == pytest.approx(-0.1)


@pytest.mark.parametrize(
    "elevation, v_y, expected_el_rate",
    [
        (LIMITS[1], -0.03, 0.0),  # at the top, pushing up: dropped
        (LIMITS[1], 0.03, -0.1),  # at the top, going down: kept
        (LIMITS[0], 0.03, 0.0),  # at the bottom, pushing down: dropped
        (LIMITS[0], -0.03, 0.1),  # at the bottom, going up: kept
    ],
)
def test_rates_at_elevation_limits(elevation, v_y, expected_el_rate):
    az_rate, el_rate = viewsphere_rates(elevation, [0.02, v_y], RADIUS, LIMITS)
    assert el_rate == pytest.approx(expected_el_rate)
    assert az_rate == pytest.approx(0.02 / (RADIUS * np.cos(elevation)))


def test_rates_ignore_non_finite_velocity():
    assert viewsphere_rates(EL0, [np.nan, 0.01], RADIUS, LIMITS) == (0.0, 0.0)
    assert viewsphere_rates(EL0, [0.0, np.inf], RADIUS, LIMITS) == (0.0, 0.0)


def test_rates_reject_wrong_size():
    with pytest.raises(ValueError, match="velocity"):
        viewsphere_rates(EL0, [0.1, 0.2, 0.3], RADIUS, LIMITS)


def test_step_clamps_elevation_and_keeps_azimuth_unwrapped():
    # Crossing +pi must not wrap the azimuth; the elevation stops exactly at the limit.
    az, el = viewsphere_step(np.pi - 0.01, LIMITS[1] - 0.001, [0.3, -0.3], RADIUS, 0.1, LIMITS)
    assert az == pytest.approx(np.pi - 0.01 + 0.1 * 0.3 / (RADIUS * np.cos(LIMITS[1] - 0.001)))
    assert az > np.pi
    assert el == LIMITS[1]


def test_spatial_velocity_matches_finite_difference_of_pose():
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(5):
        az = rng.uniform(-np.pi, np.pi)
        el = rng.uniform(-1.2, 1.2)
        az_rate, el_rate = rng.normal(size=2)
        V = viewsphere_spatial_velocity(RADIUS, az, el, az_rate, el_rate)
        X0 = viewsphere_pose(CENTER, RADIUS, az, el)
        X1 = viewsphere_pose(CENTER, RADIUS, az + h * az_rate, el + h * el_rate)
        v_fd = (X1.translation() - X0.translation()) / h
        dR = X1.rotation().multiply(X0.rotation().inverse()).ToAngleAxis()
        w_fd = dR.axis() * dR.angle() / h
        np.testing.assert_allclose(V[3:], v_fd, atol=1e-5)
        np.testing.assert_allclose(V[:3], w_fd, atol=1e-5)


def test_spatial_velocity_is_the_velocity_along_the_camera_axes():
    az, el = 2.5, 0.4
    velocity = np.array([0.04, -0.02])
    rates = viewsphere_rates(el, velocity, RADIUS, LIMITS)
    V = viewsphere_spatial_velocity(RADIUS, az, el, *rates)
    R = viewsphere_pose(CENTER, RADIUS, az, el).rotation().matrix()
    np.testing.assert_allclose(V[3:], velocity[0] * R[:, 0] + velocity[1] * R[:, 1], atol=1e-12)


# ---- parameter validation ----------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(radius=0.0), "radius"),
        (dict(radius=-0.3), "radius"),
        (dict(radius=np.nan), "radius"),
        (dict(elevation_limits=(0.5, 0.2)), "lo <= hi"),
        (dict(elevation_limits=(0.0, np.pi / 2)), "pi/2"),
        (dict(elevation_limits=(-np.pi / 2, 0.5)), "pi/2"),
        (dict(elevation_limits=(0.0,)), r"\(lo, hi\)"),
        (dict(initial_elevation=np.deg2rad(75.0)), "initial_elevation"),
        (dict(initial_azimuth=np.inf), "initial_azimuth"),
        (dict(period_sec=0.0), "period_sec"),
        (dict(center=(0.5, 0.0)), "center"),
    ],
)
def test_invalid_parameters_raise(kwargs, match):
    args = dict(center=CENTER, radius=RADIUS, initial_elevation=EL0, elevation_limits=LIMITS)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        ViewsphereIntegratorParams(**args)
    center, radius = args.pop("center"), args.pop("radius")
    with pytest.raises(ValueError, match=match):
        ViewsphereIntegrator(center, radius, **args)


# ---- the LeafSystem ----------------------------------------------------------------------


def make_dut(**kwargs):
    args = dict(
        initial_azimuth=np.pi, initial_elevation=EL0, elevation_limits=LIMITS, period_sec=0.01
    )
    args.update(kwargs)
    return ViewsphereIntegrator(CENTER, RADIUS, **args)


def test_outputs_at_the_initial_direction():
    dut = make_dut()
    context = dut.CreateDefaultContext()
    dut.GetInputPort("velocity").FixValue(context, [0.0, 0.0])
    coordinates = dut.GetOutputPort("viewsphere_coordinates").Eval(context)
    np.testing.assert_allclose(coordinates, [np.pi, EL0])
    X = dut.GetOutputPort("X_WC_desired").Eval(context)
    assert X.IsNearlyEqualTo(viewsphere_pose(CENTER, RADIUS, np.pi, EL0), 1e-12)
    np.testing.assert_allclose(dut.GetOutputPort("V_WC_desired").Eval(context), np.zeros(6))


def test_one_update_matches_the_core():
    dut = make_dut()
    context = dut.CreateDefaultContext()
    dut.GetInputPort("velocity").FixValue(context, [0.05, 0.02])
    new = dut.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
    expected = viewsphere_step(np.pi, EL0, [0.05, 0.02], RADIUS, 0.01, LIMITS)
    np.testing.assert_allclose(new, expected, atol=1e-15)
    V = dut.GetOutputPort("V_WC_desired").Eval(context)
    rates = viewsphere_rates(EL0, [0.05, 0.02], RADIUS, LIMITS)
    np.testing.assert_allclose(V, viewsphere_spatial_velocity(RADIUS, np.pi, EL0, *rates))


def test_constant_x_velocity_sweeps_azimuth_at_v_over_r_cos_el():
    dut = make_dut()
    context = dut.CreateDefaultContext()
    dut.GetInputPort("velocity").FixValue(context, [0.05, 0.0])
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(1.0 - 1e-9)  # 100 updates at t = 0, 0.01, ..., 0.99
    az, el = dut.GetOutputPort("viewsphere_coordinates").Eval(context)
    assert az == pytest.approx(np.pi + 1.0 * 0.05 / (RADIUS * np.cos(EL0)), rel=1e-9)
    assert el == pytest.approx(EL0, abs=1e-15)


def test_pose_stays_on_sphere_upright_and_aimed_after_random_inputs():
    dut = make_dut()
    context = dut.CreateDefaultContext()
    port = dut.GetInputPort("velocity")
    rng = np.random.default_rng(0)
    for _ in range(300):
        port.FixValue(context, rng.uniform(-0.5, 0.5, size=2))
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
        X = dut.GetOutputPort("X_WC_desired").Eval(context)
        R = X.rotation().matrix()
        offset = CENTER - X.translation()
        assert np.linalg.norm(offset) == pytest.approx(RADIUS, abs=1e-12)
        np.testing.assert_allclose(R[:, 2], offset / RADIUS, atol=1e-12)
        assert abs(R[2, 0]) < 1e-12  # x_C horizontal: no roll
        assert R[:, 1] @ [0.0, 0.0, 1.0] < 0.0  # image y points down-ish: upright
        el = dut.GetOutputPort("viewsphere_coordinates").Eval(context)[1]
        assert LIMITS[0] <= el <= LIMITS[1]


def test_from_camera_position_recovers_radius_and_direction():
    p_WC = CENTER + 0.4 * np.array(
        [np.cos(0.3) * np.cos(2.0), np.cos(0.3) * np.sin(2.0), np.sin(0.3)]
    )
    for source in (p_WC, RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), p_WC)):
        dut = ViewsphereIntegrator.from_camera_position(CENTER, source, elevation_limits=LIMITS)
        assert dut.params.radius == pytest.approx(0.4)
        context = dut.CreateDefaultContext()
        np.testing.assert_allclose(
            dut.GetOutputPort("viewsphere_coordinates").Eval(context), [2.0, 0.3], atol=1e-12
        )
        np.testing.assert_allclose(
            dut.GetOutputPort("X_WC_desired").Eval(context).translation(), p_WC, atol=1e-12
        )


def test_from_camera_position_rejects_a_view_outside_the_limits():
    p_WC = CENTER + np.array([0.0, 0.0, 0.3]) + np.array([0.01, 0.0, 0.0])
    with pytest.raises(ValueError, match="initial_elevation"):
        ViewsphereIntegrator.from_camera_position(CENTER, p_WC, elevation_limits=LIMITS)
    with pytest.raises(ValueError, match="p_WC"):
        ViewsphereIntegrator.from_camera_position(CENTER, [0.0, 1.0], elevation_limits=LIMITS)


def test_set_coordinates_moves_the_state_and_validates():
    dut = make_dut()
    context = dut.CreateDefaultContext()
    dut.set_coordinates(context, 1.0, 0.5)
    coordinates = dut.GetOutputPort("viewsphere_coordinates").Eval(context)
    np.testing.assert_allclose(coordinates, [1.0, 0.5])
    with pytest.raises(ValueError, match="elevation"):
        dut.set_coordinates(context, 1.0, 1.3)
    with pytest.raises(ValueError, match="azimuth"):
        dut.set_coordinates(context, np.nan, 0.5)


def test_step_lands_on_the_limit_and_the_rates_agree():
    # 1 mm from the lower elevation limit, pushing down at 0.1 m/s for 0.1 s: the step is cut
    # to end on the limit, and the rates with dt say the same (the feed-forward velocity).
    lo, hi = LIMITS
    el = lo + 0.001 / RADIUS
    az, new_el = viewsphere_step(1.0, el, [0.0, 0.1], RADIUS, 0.1, LIMITS)
    assert new_el == lo and az == 1.0
    _, el_rate = viewsphere_rates(el, [0.0, 0.1], RADIUS, LIMITS, dt=0.1)
    assert el + 0.1 * el_rate == pytest.approx(lo)


def test_azimuth_clamp_only_with_azimuth_limits():
    el = 0.5
    v = [0.2, 0.0]  # +x_C: increasing azimuth, 0.2 m/s
    free, _ = viewsphere_step(1.0, el, v, RADIUS, 0.1, LIMITS)
    assert free == pytest.approx(1.0 + 0.1 * 0.2 / (RADIUS * np.cos(el)))
    clamped, _ = viewsphere_step(1.0, el, v, RADIUS, 0.1, LIMITS, azimuth_limits=(0.0, 1.01))
    assert clamped == 1.01
    at_limit, _ = viewsphere_rates(el, v, RADIUS, LIMITS, azimuth=1.01, azimuth_limits=(0.0, 1.01))
    assert at_limit == 0.0
    inward, _ = viewsphere_rates(el, [-0.2, 0.0], RADIUS, LIMITS, azimuth=1.01, azimuth_limits=(0.0, 1.01))
    assert inward < 0.0
    with pytest.raises(ValueError, match="azimuth_limits"):
        ViewsphereIntegrator(CENTER, RADIUS, initial_azimuth=np.pi, initial_elevation=EL0,
                             elevation_limits=LIMITS, azimuth_limits=(0.0, 1.0))


def test_margins_are_lengths_along_the_sphere():
    el_limits, az_limits = (0.2, 1.2), (2.0, 4.0)
    m = viewsphere_margins(3.0, 0.5, RADIUS, el_limits, az_limits)
    np.testing.assert_allclose(m, RADIUS * np.array([0.3, 0.7, np.cos(0.5), np.cos(0.5)]))
    assert viewsphere_margins(4.5, 0.5, RADIUS, el_limits, az_limits)[3] < 0.0  # past: negative
    dut = ViewsphereMargins(radius=RADIUS, elevation_limits=el_limits, azimuth_limits=az_limits)
    context = dut.CreateDefaultContext()
    dut.get_input_port().FixValue(context, [3.0, 0.5])
    np.testing.assert_allclose(dut.get_output_port().Eval(context), m)
    with pytest.raises(ValueError, match="azimuth_limits"):
        ViewsphereMargins(radius=RADIUS, elevation_limits=el_limits, azimuth_limits=(4.0, 2.0))


@pytest.mark.parametrize("azimuth, elevation, match", [
    (np.pi, 45.0, "elevation is in radians"),
    (np.pi, -1.6, "elevation is in radians"),
    (float("nan"), 0.5, "must be finite"),
    (np.pi, float("inf"), "must be finite"),
])
def test_viewsphere_pose_rejects_degrees_and_non_finite_angles(azimuth, elevation, match):
    with pytest.raises(ValueError, match=match):
        viewsphere_pose([0.0, 0.0, 0.0], 0.35, azimuth, elevation)


def test_viewsphere_pose_accepts_a_high_elevation_in_radians():
    X = viewsphere_pose([0.0, 0.0, 0.0], 0.35, np.pi, np.radians(80.0))
    assert np.isclose(np.linalg.norm(X.translation()), 0.35)
