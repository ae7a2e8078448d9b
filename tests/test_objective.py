"""Objective value (eqs. 14-16): barriers, floors, time since improvement, LeafSystem."""

import math

import numpy as np
import pytest

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from av_drake.control.nn_esc import NnEscParams
from av_drake.control.objective import (
    BARRIER_FLOOR,
    RECOGNITION_BARRIER,
    BarrierShape,
    ObjectiveParams,
    ObjectiveValue,
    WorkspaceBound,
    interval_bounds,
    objective_value,
    time_barrier,
    barrier_for_nn_esc,
    barrier_term,
    time_since_improvement_step,
    workspace_barrier,
)


# A barrier with round numbers: log between margins 0.1 and 1.0, linear (slope 0.3) below.
SHAPE = BarrierShape(mu_w=0.03, linear_below=0.1, onset=1.0)


def test_workspace_barrier_lower_and_upper_bounds():
    lo, hi = interval_bounds(0.1, 1.2, "elevation")
    # Elevation 0.5: margins 0.4 above the lower bound and 0.7 below the upper bound.
    value = workspace_barrier([0.5, 0.5], [lo, hi], SHAPE)
    assert value == pytest.approx(0.03 * (math.log(0.4) + math.log(0.7)))
    assert WorkspaceBound(2.0, "upper").margin(1.5) == 0.5
    assert WorkspaceBound(2.0, "lower").margin(2.5) == 0.5


def test_barrier_term_is_zero_far_log_between_linear_near_and_past():
    assert barrier_term(1.0, SHAPE) == 0.0 and barrier_term(5.0, SHAPE) == 0.0
    assert barrier_term(0.5, SHAPE) == pytest.approx(0.03 * math.log(0.5))
    at_join = 0.03 * math.log(0.1)
    assert barrier_term(0.1, SHAPE) == pytest.approx(at_join)
    assert SHAPE.slope == pytest.approx(0.3)
    for margin in (0.05, 0.0, -0.2):  # linear with the log's slope at the join, also past the bound
        assert barrier_term(margin, SHAPE) == pytest.approx(at_join - 0.3 * (0.1 - margin))
    # Continuous value and slope at the join (finite differences on both sides).
    eps = 1e-6
    left = (barrier_term(0.1, SHAPE) - barrier_term(0.1 - eps, SHAPE)) / eps
    right = (barrier_term(0.1 + eps, SHAPE) - barrier_term(0.1, SHAPE)) / eps
    assert left == pytest.approx(right, rel=1e-4)


@pytest.mark.parametrize("value", [math.nan, math.inf, -1e9])
def test_barrier_term_floor_for_non_finite_or_far_past(value):
    assert barrier_term(value, SHAPE) == BARRIER_FLOOR
    lo, hi = interval_bounds(0.1, 1.2)
    f_s = workspace_barrier([value, 0.5], [lo, hi], SHAPE)
    assert f_s == pytest.approx(BARRIER_FLOOR + 0.03 * math.log(0.7))


def test_barrier_for_nn_esc_follows_the_derivation():
    # The module docstring's derivation with the paper's recognition parameters at 7 Hz.
    p, h = NnEscParams(), 1.0 / 7.0
    b = barrier_for_nn_esc(p, h)
    s = p.U * h
    c = p.M * h
    n_b = math.ceil((p.Delta + p.delta3 + c) / (p.W * h - c))
    n_c = math.ceil((p.Delta + p.delta1) / c)
    assert (n_b, n_c) == (8, 9)
    assert b.linear_below == pytest.approx((n_b + n_c + 1) * s)
    assert b.slope * s == pytest.approx(c)  # never steeper than eq. 4's M per sample
    # The log part falls by Delta + delta_2 (phase A).
    assert -barrier_term(b.linear_below, b) == pytest.approx(p.Delta + p.delta2)
    assert b == RECOGNITION_BARRIER == ObjectiveParams().barrier_shape
    # Twice the speed: the same number of samples, twice the length; a rising f_g: wider.
    fast = barrier_for_nn_esc(p, h, speed=2 * p.U)
    assert fast.onset == pytest.approx(2 * b.onset) and fast.mu_w == pytest.approx(b.mu_w)
    rising = barrier_for_nn_esc(p, h, fg_rate=0.25 * p.M)
    assert rising.onset > b.onset and rising.linear_below > b.linear_below
    assert -barrier_term(rising.linear_below, rising) - 0.25 * p.M * h * (rising.onset - rising.linear_below) / s \
        == pytest.approx(p.Delta + p.delta2)
    with pytest.raises(ValueError, match="fg_rate"):
        barrier_for_nn_esc(p, h, fg_rate=p.M)
    with pytest.raises(ValueError, match="M < W"):
        barrier_for_nn_esc(NnEscParams(M=0.6, W=0.5), h)
    with pytest.raises(ValueError, match="period_sec"):
        barrier_for_nn_esc(p, 0.0)


def test_time_barrier_values_and_floor():
    # max_rate inf: eq. 16 as printed, up to a cliff to the floor at tau_o.
    assert time_barrier(0.0, 20.0, 0.05) == pytest.approx(0.05 * math.log(20.0))
    assert time_barrier(19.0, 20.0, 0.05) == pytest.approx(0.0)
    assert time_barrier(20.0, 20.0, 0.05) == BARRIER_FLOOR
    assert time_barrier(25.0, 20.0, 0.05) == BARRIER_FLOOR


def test_time_barrier_is_relaxed_past_its_knee_not_a_cliff():
    """The objective's default (rate M = 0.2 per s): the log until it falls at 0.2 per s
    (knee 20 - 0.05 / 0.2 = 19.75 s), then linear with its value and slope there."""
    rate, knee = 0.2, 19.75
    assert ObjectiveParams().time_barrier_rate == rate == NnEscParams().M == NnEscParams.recognition().M
    assert time_barrier(19.0, 20.0, 0.05, rate) == pytest.approx(0.0)  # the paper's log before the knee
    assert time_barrier(knee, 20.0, 0.05, rate) == pytest.approx(0.05 * math.log(0.25))
    assert time_barrier(25.0, 20.0, 0.05, rate) == pytest.approx(0.05 * math.log(0.25) - rate * (25.0 - knee))
    t = np.arange(0.0, 60.0, 1.0 / 7.0)
    f_o = np.array([time_barrier(tau, 20.0, 0.05, rate) for tau in t])
    assert np.all(np.diff(f_o) <= 0) and np.all(np.diff(f_o) >= -rate / 7.0 - 1e-12)  # never faster than M h
    assert f_o.min() > BARRIER_FLOOR  # 60 s without progress: still on the slope, not the floor
    assert time_barrier(200.0, 20.0, 0.05, rate) == BARRIER_FLOOR  # the floor only far beyond
    with pytest.raises(ValueError, match="time_barrier_rate"):
        ObjectiveParams(time_barrier_rate=0.0)


def test_time_since_improvement_resets_on_new_maximum():
    state = np.zeros(3)
    state = time_since_improvement_step(state, 0.3, 0.1)
    np.testing.assert_array_equal(state, [1.0, 0.3, 0.0])
    for f_g in (0.2, 0.3, math.nan):  # not better (equal is not an improvement)
        state = time_since_improvement_step(state, f_g, 0.1)
    assert state[2] == pytest.approx(0.3)
    state = time_since_improvement_step(state, 0.31, 0.1)
    np.testing.assert_array_equal(state, [1.0, 0.31, 0.0])


def test_objective_value_sums_the_terms():
    params = ObjectiveParams(barrier=SHAPE, bounds=interval_bounds(0.1, 1.2))
    f, f_s, f_o = objective_value(0.6, [0.5, 0.5], 5.0, params)
    assert f_s == pytest.approx(0.03 * (math.log(0.4) + math.log(0.7)))
    assert f_o == pytest.approx(0.05 * math.log(15.0))
    assert f == pytest.approx(0.6 + f_s + f_o)


def test_params_validation():
    with pytest.raises(ValueError, match="barrier"):
        ObjectiveParams(barrier=0.03)
    with pytest.raises(ValueError, match="linear_below <= onset"):
        BarrierShape(mu_w=0.1, linear_below=2.0, onset=1.0)
    with pytest.raises(ValueError, match="mu_w"):
        BarrierShape(mu_w=0.0, linear_below=0.1, onset=1.0)
    with pytest.raises(ValueError, match="tau_o"):
        ObjectiveParams(tau_o=-1.0)
    with pytest.raises(ValueError, match="side"):
        WorkspaceBound(1.0, "above")
    with pytest.raises(ValueError, match="lo=1.0"):
        interval_bounds(1.0, 0.5)
    with pytest.raises(ValueError, match="3 values for 2 bounds"):
        workspace_barrier([0.1, 0.2, 0.3], interval_bounds(0.0, 1.0), SHAPE)


def _system(f_g, workspace, restart=None):
    params = ObjectiveParams(barrier=SHAPE, bounds=interval_bounds(0.1, 1.2, "elevation"))
    builder = DiagramBuilder()
    dut = builder.AddSystem(ObjectiveValue(params, period_sec=0.1))
    f_g_src = builder.AddSystem(ConstantVectorSource([f_g]))
    builder.Connect(f_g_src.get_output_port(0), dut.GetInputPort("f_g"))
    ws = builder.AddSystem(ConstantVectorSource(workspace))
    builder.Connect(ws.get_output_port(0), dut.GetInputPort("workspace"))
    if restart is not None:
        rs = builder.AddSystem(ConstantVectorSource([restart]))
        builder.Connect(rs.get_output_port(0), dut.GetInputPort("restart"))
    diagram = builder.Build()
    return diagram, dut, params


def test_leaf_system_outputs_and_time_since_improvement():
    diagram, dut, params = _system(0.6, [0.5, 0.5])
    simulator = Simulator(diagram)
    simulator.AdvanceTo(2.05)  # updates at 0, 0.1, ..., 2.0: best set at 0, then 20 samples
    context = diagram.GetSubsystemContext(dut, simulator.get_context())
    tau_p = context.get_discrete_state(0).get_value()[2]
    assert tau_p == pytest.approx(2.0)
    f_o = dut.GetOutputPort("f_o").Eval(context)[0]
    f_s = dut.GetOutputPort("f_s").Eval(context)[0]
    assert f_o == pytest.approx(0.05 * math.log(20.0 - 2.0))
    assert f_s == pytest.approx(0.03 * (math.log(0.4) + math.log(0.7)))
    assert dut.GetOutputPort("objective").Eval(context)[0] == pytest.approx(0.6 + f_s + f_o)


def test_leaf_system_restart_keeps_tau_p_at_zero():
    diagram, dut, _ = _system(0.6, [0.5, 0.5], restart=1.0)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(2.05)
    context = diagram.GetSubsystemContext(dut, simulator.get_context())
    assert context.get_discrete_state(0).get_value()[2] == 0.0


def test_leaf_system_past_bound_is_finite_and_linear():
    diagram, dut, _ = _system(0.6, [1.5, 1.5])  # elevation 0.3 above the upper bound
    context = diagram.CreateDefaultContext()
    dut_context = diagram.GetSubsystemContext(dut, context)
    f_s = dut.GetOutputPort("f_s").Eval(dut_context)[0]
    assert f_s == pytest.approx(0.0 + 0.03 * math.log(0.1) - 0.3 * (0.1 + 0.3))
    assert math.isfinite(dut.GetOutputPort("objective").Eval(dut_context)[0])


def test_leaf_system_without_bounds_has_no_workspace_port():
    dut = ObjectiveValue(ObjectiveParams(), period_sec=0.1)
    assert not dut.HasInputPort("workspace")
    context = dut.CreateDefaultContext()
    dut.GetInputPort("f_g").FixValue(context, [0.4])
    assert dut.GetOutputPort("f_s").Eval(context)[0] == 0.0
    assert dut.GetOutputPort("objective").Eval(context)[0] == pytest.approx(
        0.4 + 0.05 * math.log(20.0))
    with pytest.raises(ValueError, match="period_sec"):
        ObjectiveValue(ObjectiveParams(), period_sec=-0.1)


def test_time_barrier_makes_nn_esc_reset_a_stale_region():
    # f_g never improves, so f = f_g + f_o falls as tau_p grows; the NN-ESC's W switch
    # starts once the drop 0.05 ln(20 / (20 - tau_p)) reaches Delta = 0.17 (tau_p >= 19.33 s):
    # tau_p = 19.4 is first seen by the update at t = 19.5 (outputs use the pre-update state).
    from av_drake.control.nn_esc import NnEsc, NnEscParams

    builder = DiagramBuilder()
    f_g = builder.AddSystem(ConstantVectorSource([0.5]))
    objective = builder.AddSystem(ObjectiveValue(ObjectiveParams(), period_sec=0.1))
    esc = builder.AddSystem(NnEsc(NnEscParams(), period_sec=0.1))
    builder.Connect(f_g.get_output_port(0), objective.GetInputPort("f_g"))
    builder.Connect(objective.GetOutputPort("objective"), esc.GetInputPort("objective"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    esc_context = diagram.GetSubsystemContext(esc, simulator.get_context())
    simulator.AdvanceTo(19.45)
    assert esc.GetOutputPort("cycles").Eval(esc_context)[0] == 0.0
    simulator.AdvanceTo(19.55)
    assert esc.GetOutputPort("cycles").Eval(esc_context)[0] == 1.0
    obj_context = diagram.GetSubsystemContext(objective, simulator.get_context())
    simulator.AdvanceTo(19.95)  # past the knee (19.75 s): linear, no floor
    assert BARRIER_FLOOR < objective.GetOutputPort("f_o").Eval(obj_context)[0] < time_barrier(19.75, 20.0, 0.05, 0.2)
    simulator.AdvanceTo(25.0)  # at tau_o it re-armed: the best forgotten, tau_p from 0 again
    assert objective.GetOutputPort("f_o").Eval(obj_context)[0] == pytest.approx(
        time_barrier(25.0 - 20.0 - 2 / 7.0, 20.0, 0.05, 0.2), abs=0.01)
    assert np.all(np.isfinite(esc.GetOutputPort("velocity").Eval(esc_context)))


# -- the f_g filter (ObjectiveParams.fg_time_constant) --------------------------------------
from av_drake.control.objective import fg_filter_gain, filter_fg_step  # noqa: E402


def test_fg_filter_starts_at_first_sample_then_follows_the_first_order_recursion():
    gain = fg_filter_gain(1.0, 0.1)
    assert gain == pytest.approx(1.0 - math.exp(-0.1))
    assert fg_filter_gain(0.0, 0.1) == 1.0
    y, state = filter_fg_step(np.zeros(2), 0.7, gain)
    assert y == 0.7 and state.tolist() == [1.0, 0.7]
    y, state = filter_fg_step(state, -0.3, gain)
    assert y == pytest.approx(0.7 + gain * (-0.3 - 0.7))
    # A non-finite sample passes through and leaves the state alone.
    y_nan, state_nan = filter_fg_step(state, math.nan, gain)
    assert math.isnan(y_nan) and state_nan.tolist() == state.tolist()
    # White noise of std 1: the filtered std is sqrt(gain / (2 - gain)).
    rng = np.random.default_rng(0)
    state, ys = np.array([1.0, 0.0]), []
    for v in rng.normal(size=20000):
        y, state = filter_fg_step(state, v, gain)
        ys.append(y)
    assert np.std(ys) == pytest.approx(math.sqrt(gain / (2 - gain)), rel=0.05)
    with pytest.raises(ValueError, match="fg_time_constant"):
        ObjectiveParams(fg_time_constant=-1.0)


def _filtered_objective(samples, restart_at=()):
    """Drive ObjectiveValue (tau = 0.5 s, h = 0.1 s, no bounds) with f_g samples; the objective
    minus f_o at each update time (what the NN-ESC's update sees)."""
    from pydrake.systems.framework import LeafSystem

    class Source(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("f_g", 1, lambda c, o: o.SetAtIndex(
                0, samples[min(int(round(c.get_time() / 0.1)), len(samples) - 1)]))
            self.DeclareVectorOutputPort("restart", 1, lambda c, o: o.SetAtIndex(
                0, 1.0 if int(round(c.get_time() / 0.1)) in restart_at else 0.0))

    builder = DiagramBuilder()
    src = builder.AddSystem(Source())
    dut = builder.AddSystem(ObjectiveValue(ObjectiveParams(fg_time_constant=0.5), period_sec=0.1))
    builder.Connect(src.GetOutputPort("f_g"), dut.GetInputPort("f_g"))
    builder.Connect(src.GetOutputPort("restart"), dut.GetInputPort("restart"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    seen = []
    for k in range(len(samples)):
        simulator.AdvanceTo(k * 0.1)
        ctx = diagram.GetSubsystemContext(dut, simulator.get_context())
        seen.append(dut.GetOutputPort("objective").Eval(ctx)[0] - dut.GetOutputPort("f_o").Eval(ctx)[0])
    return np.array(seen)


def test_leaf_system_filters_f_g_and_restarts_the_filter():
    samples = [1.0, 0.0, 0.0, 0.0, 2.0, 2.0]
    gain = fg_filter_gain(0.5, 0.1)
    expected, y = [], None
    for k, v in enumerate(samples):
        y = v if (y is None or k == 4) else y + gain * (v - y)
        expected.append(y)
    got = _filtered_objective(samples, restart_at={4})
    assert got == pytest.approx(expected)
    # Without the restart the jump at sample 4 is smoothed.
    assert _filtered_objective(samples)[4] == pytest.approx(expected[3] + gain * (2.0 - expected[3]))


# -- eq. 16 as the paper words it (issue #13 round 2) -----------------------------------------
def test_time_since_improvement_with_a_noise_threshold():
    from av_drake.control.objective import time_since_improvement_step as step

    x = step(np.zeros(3), 0.5, 0.1, threshold=0.2)
    x = step(x, 0.69, 0.1, threshold=0.2)  # a rise within the noise: no new maximum
    assert x[1] == 0.5 and x[2] == pytest.approx(0.1)
    x = step(x, 0.71, 0.1, threshold=0.2)  # beats the best by more than the threshold
    assert x[1] == 0.71 and x[2] == 0.0
    assert step(x, 0.72, 0.1)[2] == 0.0  # without a threshold any rise counts


def test_time_barrier_for_arc_rule():
    from av_drake.control.objective import time_barrier_for_arc

    tau_o, mu_o = time_barrier_for_arc(0.18, 0.02, 1.0 / 7.0, 0.17)
    assert tau_o == pytest.approx(9.0)
    drop = time_barrier(0.0, tau_o, mu_o) - time_barrier(tau_o - 1.0 / 7.0, tau_o, mu_o)
    assert drop == pytest.approx(0.17)
    with pytest.raises(ValueError, match="speed"):
        time_barrier_for_arc(0.18, 0.0, 0.1, 0.17)
    with pytest.raises(ValueError, match="less than two samples"):
        time_barrier_for_arc(0.001, 0.02, 0.1, 0.17)
    with pytest.raises(ValueError, match="improvement_threshold"):
        ObjectiveParams(improvement_threshold=-0.1)


def test_leaf_system_reset_on_cycle_forgets_the_maximum_when_the_cycle_changes():
    assert not ObjectiveValue(ObjectiveParams(), period_sec=0.1).HasInputPort("cycles")
    params = ObjectiveParams(reset_on_cycle=True, improvement_threshold=0.05)
    dut = ObjectiveValue(params, period_sec=0.1)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("f_g").FixValue(context, [0.6])
    cycles = dut.GetInputPort("cycles")

    def update(n_cycles):
        cycles.FixValue(context, [n_cycles])
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context).get_vector().get_value())
        return context.get_discrete_state(0).get_value()[2]

    assert [update(0.0) for _ in range(4)] == pytest.approx([0.0, 0.1, 0.2, 0.3])
    assert update(1.0) == 0.0  # a new NN-ESC cycle: the maximum of the old one is forgotten
    assert update(1.0) == pytest.approx(0.1)


class _Bowl(LeafSystem):
    """f_g = 1 - 100 |x - peak|^2 of a 2-D position x (m): one maximum, at ``peak``."""

    PEAK = np.array([0.05, -0.03])

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("x", 2)
        self.DeclareVectorOutputPort("f_g", 1, lambda c, o: o.SetAtIndex(
            0, 1.0 - 100.0 * np.sum((self.get_input_port().Eval(c) - self.PEAK) ** 2)))


def _bowl_search(objective_params, seconds):
    """NN-ESC + ObjectiveValue on the bowl for ``seconds``: the distances to the peak (m) at 1 Hz."""
    from pydrake.systems.primitives import DiscreteTimeIntegrator

    from av_drake.control.nn_esc import NnEsc

    builder = DiagramBuilder()
    esc = builder.AddSystem(NnEsc(NnEscParams(), period_sec=1.0 / 7.0))
    objective = builder.AddSystem(ObjectiveValue(objective_params, period_sec=1.0 / 7.0))
    plant = builder.AddSystem(DiscreteTimeIntegrator(2, 0.01))
    bowl = builder.AddSystem(_Bowl())
    builder.Connect(esc.GetOutputPort("velocity"), plant.get_input_port())
    builder.Connect(plant.get_output_port(), bowl.get_input_port())
    builder.Connect(bowl.get_output_port(), objective.GetInputPort("f_g"))
    builder.Connect(objective.GetOutputPort("objective"), esc.GetInputPort("objective"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant_context = plant.GetMyContextFromRoot(simulator.get_context())
    distances = []
    for t in range(1, seconds + 1):
        simulator.AdvanceTo(float(t))
        distances.append(float(np.linalg.norm(plant.get_output_port().Eval(plant_context) - _Bowl.PEAK)))
    return np.array(distances)


def test_a_search_longer_than_tau_o_stays_at_its_maximum():
    """At the maximum no sample beats the best, so tau_p reaches tau_o: the relaxed barrier
    pushes the search on smoothly and re-arms, and the search comes back to the maximum. The
    cliff of before (rate inf: -10 at tau_o, for good) sent it off for good."""
    relaxed = _bowl_search(ObjectiveParams(), 80)
    cliff = _bowl_search(ObjectiveParams(time_barrier_rate=math.inf), 80)
    # Started 0.058 m from the peak, within 0.035 m (f_g within about delta_2 of it) before tau_o ...
    assert relaxed[:20].min() < 0.035
    assert relaxed[20:].max() < 0.08  # ... and kept there for 60 s past it
    assert cliff[20:].max() > 0.5  # the cliff: a reset of tens of seconds in one direction
