"""The baselines beside NnEsc: same ports, and Passive never moves."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from av_drake.control.baselines import Passive, RandomWalk, ViewpointSweep, sweep_viewpoints
from av_drake.control.nn_esc import NnEsc


def _port_names(system):
    inputs = {system.get_input_port(i).get_name() for i in range(system.num_input_ports())}
    outputs = {system.get_output_port(i).get_name() for i in range(system.num_output_ports())}
    return inputs, outputs


@pytest.mark.parametrize("make", [
    lambda: Passive(),
    lambda: RandomWalk(speed=0.02, period_sec=0.1, seed=1),
    lambda: ViewpointSweep(viewpoints=[(0.0, 0.5)], radius=0.35, speed=0.02, period_sec=0.1),
])
def test_baselines_have_the_optimizer_ports(make):
    esc_inputs, esc_outputs = _port_names(NnEsc())
    inputs, outputs = _port_names(make())
    assert esc_inputs <= inputs and outputs == esc_outputs


def test_passive_is_zero_whatever_the_objective():
    dut = Passive()
    context = dut.CreateDefaultContext()
    for f in (-5.0, 0.0, 3.0):
        dut.GetInputPort("objective").FixValue(context, [f])
        dut.GetInputPort("restart").FixValue(context, [1.0])
        Simulator(dut, context).AdvanceTo(context.get_time() + 1.0)
        np.testing.assert_array_equal(dut.GetOutputPort("velocity").Eval(context), [0.0, 0.0])
        assert dut.GetOutputPort("cycles").Eval(context)[0] == 0.0
    assert context.num_total_states() == 0  # nothing to remember


def test_random_walk_moves_at_its_speed_and_is_seeded():
    def heading_after(seed):
        dut = RandomWalk(speed=0.02, period_sec=0.1, seed=seed)
        context = dut.CreateDefaultContext()
        Simulator(dut, context).AdvanceTo(3.5)
        return dut.GetOutputPort("velocity").Eval(context)

    v = heading_after(4)
    assert np.linalg.norm(v) == pytest.approx(0.02)
    np.testing.assert_array_equal(v, heading_after(4))
    assert not np.allclose(v, heading_after(5))


def test_sweep_viewpoints_start_nearest_the_initial_view():
    points = sweep_viewpoints(np.pi, 0.7, azimuth_span=0.5, elevation_limits=(0.5, 1.3))
    assert len(points) == 10
    nearest = min(points, key=lambda p: np.hypot(p[0] - np.pi, p[1] - 0.7))
    assert points[0] == nearest


@pytest.mark.parametrize("make, message", [
    (lambda: RandomWalk(speed=0.0, period_sec=0.1), "RandomWalk speed must be a finite number > 0"),
    (lambda: RandomWalk(speed=0.02, period_sec=0.1, seed=-1), "RandomWalk seed must be an integer >= 0"),
    (lambda: RandomWalk(speed=0.02, period_sec=0.1, seed=1.5), "RandomWalk seed"),
    (lambda: RandomWalk(speed=0.02, period_sec=0.1, max_turn=float("nan")), "RandomWalk max_turn"),
    (lambda: RandomWalk(speed=0.02, period_sec=0.1, initial_heading=float("nan")), "RandomWalk initial_heading"),
    (lambda: RandomWalk(speed=0.02, period_sec=0.0), "period_sec"),
    (lambda: ViewpointSweep(viewpoints=[], radius=0.35, speed=0.02, period_sec=0.1), "viewpoints"),
    (lambda: ViewpointSweep(viewpoints=[(0.0, 0.5, 1.0)], radius=0.35, speed=0.02, period_sec=0.1), "viewpoints"),
    (lambda: ViewpointSweep(viewpoints=[(0.0, 0.5)], radius=-0.35, speed=0.02, period_sec=0.1), "radius"),
    (lambda: ViewpointSweep(viewpoints=[(0.0, 0.5)], radius=0.35, speed=float("nan"), period_sec=0.1), "speed"),
    (lambda: ViewpointSweep(viewpoints=[(0.0, 0.5)], radius=0.35, speed=0.02, period_sec=0.0), "period_sec"),
])
def test_bad_baseline_arguments_are_named_when_built(make, message):
    with pytest.raises(ValueError, match=message):
        make()
