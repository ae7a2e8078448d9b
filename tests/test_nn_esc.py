"""NN-ESC: hysteresis, W switch, peak detector, closed loop, and the LeafSystem."""

import math

import numpy as np
import pytest

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from av_drake.control import _testfunctions as tf
from av_drake.control.nn_esc import GRASPING, STATE_SIZE, NnEsc, NnEscCore, NnEscParams

H = 0.1
P = NnEscParams()
U = P.U


def _core():
    return NnEscCore(P, period_sec=H)


def test_first_measurement_initialises():
    dut = _core()
    u = dut.step(0.3)
    np.testing.assert_array_equal(u, [-U, 0.0])
    assert dut.f_p == 0.3
    assert dut.switch_states == (-U, 0.0, 0.0)
    assert dut.f_w == 0.0 and dut.cycles == 0


def test_falling_objective_walks_through_directions_at_the_thresholds():
    dut = _core()
    dut.step(1.0)
    seen = [(-U, 0.0)]
    for k in range(1, 16):
        f = 1.0 - 0.01 * k
        e = dut.f_p - f  # the peak holds while f falls
        u = tuple(dut.step(f))
        # Expected direction from the error at this sample (eqs. 5-8).
        expected = (-U, 0.0)
        if e >= P.delta1:
            expected = (U, 0.0)
        if e >= P.delta2:
            expected = (0.0, -U)
        if e >= P.delta3:
            expected = (0.0, U)
        assert u == expected, (k, e)
        if u != seen[-1]:
            seen.append(u)
    assert seen == [(-U, 0.0), (U, 0.0), (0.0, -U), (0.0, U)]
    assert dut.cycles == 0  # e stayed below Delta


def test_rising_objective_returns_to_first_state():
    dut = _core()
    dut.step(1.0)
    dut.step(1.0 - (P.delta3 + 0.01))
    np.testing.assert_array_equal(dut.velocity, [0.0, U])
    # A rise faster than the peak detector's slope M makes the error negative.
    u = dut.step(dut.f_p + P.delta3 + 0.01)
    np.testing.assert_array_equal(u, [-U, 0.0])
    assert dut.switch_states == (-U, 0.0, 0.0)


def test_w_switch_starts_past_Delta_and_stops_below_minus_Delta():
    dut = _core()
    dut.step(1.0)

    def feed(e):
        # f chosen so that the error at this sample is exactly e.
        dut.step(dut.f_p - e)

    feed(P.Delta - 1e-6)
    assert dut.f_w == 0.0 and dut.cycles == 0
    feed(P.Delta)
    assert dut.f_w == P.W and dut.cycles == 1
    for e in (0.1, 0.0, -P.Delta + 1e-6):
        feed(e)
        assert dut.f_w == P.W  # hysteresis: still resetting
    feed(-P.Delta)
    assert dut.f_w == 0.0 and dut.cycles == 1
    assert dut.switch_states == (-U, 0.0, 0.0)
    feed(P.Delta + 0.01)
    assert dut.cycles == 2


def test_w_switch_pulls_peak_detector_down_at_slope_W():
    dut = _core()
    dut.step(1.0)
    dut.step(1.0 - P.Delta)  # starts the reset
    f_p = dut.f_p
    assert f_p == pytest.approx(1.0 - P.W * H)
    dut.step(0.5)
    assert dut.f_p == pytest.approx(f_p - P.W * H)


def test_peak_detector_rises_at_slope_M_and_never_past_f():
    dut = _core()
    dut.step(0.0)
    for k in range(1, 6):
        dut.step(0.5)
        assert dut.f_p == pytest.approx(min(0.5, k * P.M * H))
    for _ in range(30):
        dut.step(0.5)
    assert dut.f_p == 0.5
    dut.step(0.45)  # holds while f is below it (by less than delta1)
    assert dut.f_p == 0.5


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_measurement_is_skipped(bad):
    dut = _core()
    dut.step(1.0)
    dut.step(1.0 - P.delta1 - 0.01)
    before = dut.pack()
    u = dut.step(bad)
    np.testing.assert_array_equal(u, before[6:8])
    assert dut.invalid_samples == 1
    after = dut.pack()
    after[9] -= 1.0
    np.testing.assert_array_equal(after, before)


def test_non_finite_first_measurement_keeps_waiting():
    dut = _core()
    np.testing.assert_array_equal(dut.step(math.nan), [0.0, 0.0])
    assert not dut.initialized and dut.invalid_samples == 1
    np.testing.assert_array_equal(dut.step(0.4), [-U, 0.0])


def test_reset_reinitialises_with_next_measurement():
    dut = _core()
    dut.step(1.0)
    dut.step(1.0 - P.Delta - 0.01)
    dut.step(math.nan)
    assert dut.cycles == 1
    dut.reset()
    np.testing.assert_array_equal(dut.step(0.2), [-U, 0.0])
    assert dut.f_p == 0.2 and dut.cycles == 0 and dut.invalid_samples == 1


def test_presets_and_validation():
    assert NnEscParams() == NnEscParams.recognition()
    assert (GRASPING.delta1, GRASPING.delta2, GRASPING.delta3, GRASPING.Delta, GRASPING.W) == (
        0.15, 0.2, 0.25, 0.3, 0.7)
    assert GRASPING == NnEscParams.grasping()
    with pytest.raises(ValueError, match="U"):
        NnEscParams(U=-0.02)
    with pytest.raises(ValueError, match="M"):
        NnEscParams(M=math.nan)
    with pytest.raises(ValueError, match="delta2=0.2"):
        NnEscParams(delta2=0.2)  # above delta3
    with pytest.raises(ValueError, match="Delta=0.1"):
        NnEscParams(Delta=0.1)
    with pytest.raises(ValueError, match="period_sec"):
        NnEscCore(P, period_sec=0.0)
    with pytest.raises(ValueError, match="params"):
        NnEsc(params={"U": 0.02})


def _run(fn, x0, params, seed, duration):
    core = NnEscCore(params, period_sec=H)
    xs = tf.closed_loop(core.step, fn, x0, period_sec=H, duration_sec=duration, noise=0.02,
                        seed=seed)
    return xs, core


@pytest.mark.parametrize("seed", range(5))
def test_closed_loop_unimodal_gets_close_to_the_maximum(seed):
    fn = tf.unimodal()
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0.0, 2.0 * np.pi)
    x0 = 2.0 * fn.widths[0] * np.array([np.cos(angle), np.sin(angle)])
    xs, core = _run(fn, x0, P, seed, 120.0)
    # The NN-ESC ends circling the maximum in a band set by its hysteresis widths (each
    # line search overshoots the line maximum by a delta drop): over the last 20 s the
    # objective averages within 2 Delta of the peak and the path stays within 1.25 bump
    # widths of it, having started two widths away at f = 0.13.
    last = np.array([fn(x) for x in xs[-200:]])
    assert fn(x0) < 0.15
    assert last.mean() > fn.max_value - 2.0 * P.Delta
    assert np.linalg.norm(xs[-200:] - fn.argmax, axis=1).max() < 1.25 * fn.widths[0]
    assert core.cycles >= 1


@pytest.mark.parametrize("seed", range(3))
def test_closed_loop_w_reset_leaves_shallow_local_maximum(seed):
    fn = tf.shallow_local()
    x0 = np.random.default_rng(seed).uniform(-0.01, 0.01, 2)  # on the local bump
    far = np.linalg.norm(x0 - fn.argmax)
    xs, core = _run(fn, x0, P, seed, 60.0)
    assert core.cycles >= 1
    assert np.linalg.norm(xs[-100:] - fn.argmax, axis=1).max() < 0.5 * far
    # The same run with the W switch out of reach never settles near the global maximum.
    xs_no_w, core_no_w = _run(fn, x0, NnEscParams(Delta=100.0), seed, 60.0)
    assert core_no_w.cycles == 0
    assert np.linalg.norm(xs_no_w[-1] - fn.argmax) > far


class _Plant(LeafSystem):
    """x' = u discretised at the controller's period; outputs f(x) (test fixture)."""

    def __init__(self, fn, x0, period):
        super().__init__()
        self._fn = fn
        self._u = self.DeclareVectorInputPort(name="velocity", size=2)
        self._x = self.DeclareDiscreteState(np.asarray(x0, dtype=float))
        self._period = period
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("objective", 1, self._calc,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, state):
        x = context.get_discrete_state(self._x).get_value()
        state.get_mutable_vector(self._x).SetFromVector(x + self._period * self._u.Eval(context))

    def _calc(self, context, output: BasicVector):
        output.SetAtIndex(0, self._fn(context.get_discrete_state(self._x).get_value()))


def _diagram(fn, x0, restart=None):
    builder = DiagramBuilder()
    plant = builder.AddSystem(_Plant(fn, x0, H))
    dut = builder.AddSystem(NnEsc(P, period_sec=H))
    builder.Connect(plant.get_output_port(0), dut.GetInputPort("objective"))
    builder.Connect(dut.GetOutputPort("velocity"), plant.get_input_port(0))
    if restart is not None:
        src = builder.AddSystem(ConstantVectorSource([restart]))
        builder.Connect(src.get_output_port(0), dut.GetInputPort("restart"))
    return builder.Build(), dut


def test_leaf_system_matches_core_step_by_step():
    fn = tf.unimodal()
    x0 = np.array([0.1, -0.12])
    diagram, dut = _diagram(fn, x0)
    simulator = Simulator(diagram)
    context = diagram.GetMutableSubsystemContext(dut, simulator.get_mutable_context())
    core = NnEscCore(P, period_sec=H)
    x, u_prev = x0.copy(), np.zeros(2)
    n = 300
    for k in range(n):
        # Both systems update at t_k from the pre-update values (simultaneous events).
        u = core.step(fn(x))
        x = x + H * u_prev
        u_prev = u
        simulator.AdvanceTo(k * H + 0.5 * H)
        np.testing.assert_array_equal(dut.GetOutputPort("velocity").Eval(context), u)
        assert dut.GetOutputPort("cycles").Eval(context)[0] == core.cycles
    np.testing.assert_array_equal(context.get_discrete_state(0).get_value(), core.pack())
    assert core.cycles >= 1  # the comparison covered at least one W reset


def test_leaf_system_restart_input():
    fn = tf.unimodal()
    diagram, dut = _diagram(fn, [0.1, 0.0], restart=1.0)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(5.0)
    context = diagram.GetSubsystemContext(dut, simulator.get_context())
    # Restarted at every update: always the first state, the peak at the latest sample.
    np.testing.assert_array_equal(dut.GetOutputPort("velocity").Eval(context), [-U, 0.0])
    state = context.get_discrete_state(0).get_value()
    assert state.shape == (STATE_SIZE,)
    assert dut.GetOutputPort("cycles").Eval(context)[0] == 0.0


def test_leaf_system_non_finite_objective_and_output_before_first_update():
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantVectorSource([math.nan]))
    dut = builder.AddSystem(NnEsc(P, period_sec=H))
    builder.Connect(src.get_output_port(0), dut.GetInputPort("objective"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    dut_context = diagram.GetSubsystemContext(dut, context)
    np.testing.assert_array_equal(dut.GetOutputPort("velocity").Eval(dut_context), [0.0, 0.0])
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(1.05)
    x = dut_context.get_discrete_state(0).get_value()
    assert x[9] == 11  # samples at t = 0, 0.1, ..., 1.0 all skipped
    assert np.all(np.isfinite(dut.GetOutputPort("velocity").Eval(dut_context)))


# --- eq. 8: the nested (default) and the paper's (printed) output forms ------------------

def _both_forms():
    return {form: NnEscCore(NnEscParams(output_form=form), period_sec=H) for form in ("nested", "paper")}


def _feed(cores, f):
    return {form: tuple(np.round(core.step(f) / U, 12)) for form, core in cores.items()}


def test_eq8_forms_agree_while_the_error_rises():
    cores = _both_forms()
    for k in range(16):
        out = _feed(cores, 1.0 - 0.01 * k)
        assert out["nested"] == out["paper"], k
    assert cores["paper"].switch_states == (U, U, U)


def test_eq8_paper_form_passes_through_the_sums_while_the_error_falls():
    # e = 0.15 (> delta3, < Delta): every switch on, both forms (0, U).
    cores = _both_forms()
    _feed(cores, 1.0)
    assert _feed(cores, 1.0 - 0.15) == {"nested": (0.0, 1.0), "paper": (0.0, 1.0)}
    # f rises above the held peak: e = -0.09 flips switch 1 back only.
    assert cores["paper"].f_p == 1.0
    out = _feed(cores, 1.09)
    assert out == {"nested": (0.0, 1.0), "paper": (-2.0, 1.0)}  # (u1+u2, u2+u3) = (-U-U, -U+2U)
    # The peak rose by M h = 0.02; e = -0.12 flips switch 2 back.
    f_p = cores["paper"].f_p
    assert f_p == pytest.approx(1.0 + P.M * H)
    assert _feed(cores, f_p + 0.12) == {"nested": (-1.0, 0.0), "paper": (-1.0, 2.0)}
    # e = -0.15 flips switch 3 back: both forms in the first state again.
    f_p = cores["paper"].f_p
    assert _feed(cores, f_p + 0.15) == {"nested": (-1.0, 0.0), "paper": (-1.0, 0.0)}
    assert cores["paper"].switch_states == (-U, 0.0, 0.0)


def test_eq8_paper_form_from_the_third_direction():
    # e = 0.12: switches 1 and 2 on, 3 off: (0, -U) in both forms; then e = -0.09.
    cores = _both_forms()
    _feed(cores, 1.0)
    assert _feed(cores, 1.0 - 0.12) == {"nested": (0.0, -1.0), "paper": (0.0, -1.0)}
    assert _feed(cores, 1.09) == {"nested": (0.0, -1.0), "paper": (-2.0, -1.0)}


def test_eq8_paper_form_during_a_w_reset_is_faster_than_U():
    speeds = {}
    for form, core in _both_forms().items():
        core.step(1.0)
        seen = []
        for _ in range(12):  # e = 0.2 > Delta: a reset; the reference falls at W to e < -Delta
            seen.append(np.linalg.norm(core.step(0.8)))
        assert core.cycles == 1 and core.f_w == 0.0 and core.switch_states == (-U, 0.0, 0.0)
        speeds[form] = max(seen)
    assert speeds["nested"] == pytest.approx(U)
    assert speeds["paper"] == pytest.approx(math.sqrt(5.0) * U)  # (-2U, U)


def test_eq8_form_is_checked():
    with pytest.raises(ValueError, match="output_form"):
        NnEscParams(output_form="sum")
    assert NnEscParams().output_form == "nested"


def _direction_shares(filter_tau, scale, seed=0, n=700, sigma=0.3):
    """Share of samples in each of the four search directions of an NN-ESC fed a flat f_g with
    white noise of std ``sigma`` (the recognition regime: noise above Delta), optionally low-pass
    filtered (tau s) and scaled as ``loop_fg_scale`` does."""
    from av_drake.control.fg_filter import fg_filter_gain, filter_fg_step

    h = 1.0 / 7.0
    core = NnEscCore(NnEscParams(), period_sec=h)
    rng = np.random.default_rng(seed)
    gain = fg_filter_gain(filter_tau, h)
    state = np.zeros(2)
    counts = np.zeros(4)
    for _ in range(n):
        f, state = filter_fg_step(state, float(rng.normal(0.0, sigma)), gain)
        core.step(scale * f)
        h1, h2, h3 = core.switch_states
        counts[0 if (h2 == 0 and h1 < 0) else 1 if h2 == 0 else 2 if h3 == 0 else 3] += 1
    return counts / n


def test_noise_above_delta_skips_the_middle_directions_and_the_filtered_scaled_f_g_restores_them():
    # Unfiltered noise of 0.3 >> Delta = 0.17: one noisy dip jumps from the first direction to the
    # fourth (docs/recognition_studies.md, "Why the NN-ESC walks away from good views"), so the
    # second and third directions are almost never used and the camera drifts along the first + fourth.
    raw = _direction_shares(0.0, 1.0)
    assert raw[1] + raw[2] < 0.1 and raw[0] > 0.5 and raw[3] > 0.2
    # Filtered (tau = 0.5 s) and scaled so that delta_1 is 3 filtered-noise stds: the reversal
    # (second direction) and the second axis (third) are used again.
    from av_drake.control.fg_filter import fg_filter_gain, filtered_noise_ratio

    a = fg_filter_gain(0.5, 1.0 / 7.0)
    scale = 0.08 / (3 * 0.3 * filtered_noise_ratio(a))
    fixed = _direction_shares(0.5, scale)
    assert fixed[1] + fixed[2] > 0.3


# -- restart_mode "keep" (issue #13 round 2) ------------------------------------------------
def _in_second_direction(params):
    core = NnEscCore(params, period_sec=H)
    core.step(1.0)
    u = core.step(1.0 - 0.5 * (params.delta1 + params.delta2))  # delta1 <= e < delta2
    np.testing.assert_array_equal(u, [U, 0.0])
    return core


def test_restart_keep_keeps_the_direction_and_restarts_only_the_reference():
    keep = _in_second_direction(NnEscParams(restart_mode="keep"))
    keep.step(1.0 - P.Delta - 0.01)  # a W cycle starts (fourth direction)
    assert keep.cycles == 1
    h = keep.switch_states
    keep.reset()
    assert not keep.initialized
    u = keep.step(0.2)
    np.testing.assert_array_equal(u, [0.0, U])  # still the fourth direction, not (-U, 0)
    assert keep.switch_states == h and keep.f_p == 0.2 and keep.f_w == 0.0 and keep.cycles == 0
    # The default goes back to the first direction.
    initial = _in_second_direction(P)
    initial.reset()
    np.testing.assert_array_equal(initial.step(0.2), [-U, 0.0])
    # A restart before the first measurement is a plain initialisation in both modes.
    fresh = NnEscCore(NnEscParams(restart_mode="keep"), period_sec=H)
    fresh.reset()
    np.testing.assert_array_equal(fresh.step(0.3), [-U, 0.0])


def test_leaf_system_restart_keep_uses_the_mode():
    for mode, expected in (("keep", [U, 0.0]), ("initial", [-U, 0.0])):
        params = NnEscParams(restart_mode=mode)
        dut = NnEsc(params, period_sec=H)
        context = dut.CreateDefaultContext()
        context.SetDiscreteState(_in_second_direction(params).pack())
        dut.GetInputPort("objective").FixValue(context, [0.3])
        dut.GetInputPort("restart").FixValue(context, [1.0])
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context).get_vector().get_value())
        np.testing.assert_array_equal(dut.GetOutputPort("velocity").Eval(context), expected)


def test_restart_mode_is_checked():
    with pytest.raises(ValueError, match="restart_mode"):
        NnEscParams(restart_mode="random")


# -- restart_mode "redraw" (issue #13) ------------------------------------------------------
def test_restart_redraw_turns_the_first_direction_by_a_seeded_angle():
    from av_drake.control.nn_esc import redraw_heading
    params = NnEscParams(restart_mode="redraw")
    headings = []
    for seed in (3, 3, 4):
        core = _in_second_direction_seeded(params, seed)
        core.reset()
        u = core.step(0.2)
        assert np.linalg.norm(u) == pytest.approx(U)  # the speed stays U
        theta = redraw_heading(seed, 1)
        np.testing.assert_allclose(u, [-U * np.cos(theta), -U * np.sin(theta)], atol=1e-15)
        # The turned frame holds for the whole search: a drop of delta1 reverses the direction.
        np.testing.assert_allclose(core.step(0.2 - P.delta1), -u, atol=1e-15)
        headings.append(theta)
    assert headings[0] == headings[1] != headings[2]  # same seed, same angle
    assert redraw_heading(3, 1) != redraw_heading(3, 2)  # each restart draws anew
    # Before any restart the output is the paper's (-U, 0) in every mode.
    np.testing.assert_array_equal(NnEscCore(params, period_sec=H, seed=3).step(0.3), [-U, 0.0])


def _in_second_direction_seeded(params, seed):
    core = NnEscCore(params, period_sec=H, seed=seed)
    core.step(1.0)
    core.step(1.0 - 0.5 * (params.delta1 + params.delta2))
    return core


def test_leaf_system_restart_redraw_uses_its_seed():
    from av_drake.control.nn_esc import redraw_heading
    params = NnEscParams(restart_mode="redraw")
    dut = NnEsc(params, period_sec=H, seed=5)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("objective").FixValue(context, [0.3])
    dut.GetInputPort("restart").FixValue(context, [1.0])
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context).get_vector().get_value())
    theta = redraw_heading(5, 1)
    np.testing.assert_allclose(dut.GetOutputPort("velocity").Eval(context),
                               [-U * np.cos(theta), -U * np.sin(theta)], atol=1e-15)
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="seed"):
            NnEsc(params, period_sec=H, seed=bad)
