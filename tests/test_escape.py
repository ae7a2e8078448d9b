"""The coverage escape leg (av_drake.control.escape): pure functions, then the LeafSystem."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from av_drake.control import escape as esc

RADIUS, SPEED = 0.35, 0.02


def _params(**kw):
    base = dict(stall_sec=1.0, leg_sec=2.0, threshold=0.1, speed=SPEED, radius=RADIUS,
                elevation_limits=(math.radians(5), math.radians(80)),
                azimuth_limits=(math.radians(10), math.radians(350)))
    return esc.EscapeParams(**{**base, **kw})


def test_leg_end_follows_the_viewsphere_integrator_rates():
    az, el = math.pi, math.radians(40)
    # +x: increasing azimuth at v / (r cos el); +y: decreasing elevation at v / r.
    az1, el1 = esc.leg_end(az, el, 0.0, 5.0, SPEED, RADIUS)
    assert el1 == pytest.approx(el)
    assert az1 - az == pytest.approx(5.0 * SPEED / (RADIUS * math.cos(el)))
    az2, el2 = esc.leg_end(az, el, math.pi / 2, 5.0, SPEED, RADIUS)
    assert az2 == pytest.approx(az) and el - el2 == pytest.approx(5.0 * SPEED / RADIUS)


def test_escape_heading_points_away_from_the_visited_viewpoints():
    p = _params()
    az, el = math.pi, math.radians(40)
    # The camera came from lower azimuths along the current row: the leg goes on, not back.
    visited = np.array([[az - 0.05 * k, el] for k in range(20)])
    theta = esc.escape_heading(p, az, el, visited)
    assert math.cos(theta) > 0.9
    # Visited below and to both sides: the leg climbs (decreasing elevation is +y, so sin < 0).
    visited = np.array([[az + da, el + de] for da in (-0.2, 0.0, 0.2) for de in (-0.2, -0.1, 0.0)])
    assert math.sin(esc.escape_heading(p, az, el, visited)) < -0.7


def test_escape_heading_keeps_the_leg_inside_the_bounds():
    p = _params()
    el_hi = p.elevation_limits[1]
    az, el = math.pi, el_hi - 0.02  # just below the upper bound: no leg may climb past it
    visited = np.array([[az, el - 0.1 * k] for k in range(1, 6)])  # came from below
    theta = esc.escape_heading(p, az, el, visited)
    _, el_end = esc.leg_end(az, el, theta, p.leg_sec, SPEED, RADIUS)
    assert el_end <= el_hi - p.margin_rad + 1e-12
    # A workspace too small for any leg: head for its middle.
    tiny = _params(leg_sec=200.0)
    theta = esc.escape_heading(tiny, math.radians(20), math.radians(30), np.empty((0, 2)))
    assert math.cos(theta) > 0.0 and math.sin(theta) < 0.0  # the middle is at higher az and el


def _sphere_margin(p, az, el):
    # The barrier's own margins (the objective's workspace values), so the two rules agree.
    from av_drake.motion.viewsphere import viewsphere_margins
    return float(min(viewsphere_margins(az, el, p.radius, p.elevation_limits, p.azimuth_limits)))


def test_a_leg_ends_clear_of_the_barrier_when_a_heading_allows_it():
    # The camera came from below (the trace of a protocol run: 40-49 deg, then stalled); the least
    # visited end is straight up, 26 deg on, which is within the barrier's onset of the 80 deg bound.
    leg = dict(leg_sec=8.0)
    az, el = math.pi, math.radians(49)
    visited = np.array([[az + da, math.radians(e)] for da in (-0.02, 0.0, 0.02) for e in (40, 43, 46, 49)])
    free = _params(**leg)
    az_end, el_end = esc.leg_end(az, el, esc.escape_heading(free, az, el, visited), 8.0, SPEED, RADIUS)
    onset = 0.0886  # the recognition loop's barrier onset (m): barrier_for_nn_esc at 7 Hz, 0.02 m/s
    assert _sphere_margin(free, az_end, el_end) < onset  # without clear_m: into the barrier's zone
    clear = _params(clear_m=onset, **leg)
    az_end, el_end = esc.leg_end(az, el, esc.escape_heading(clear, az, el, visited), 8.0, SPEED, RADIUS)
    assert _sphere_margin(clear, az_end, el_end) >= onset
    # No end that clear (a 2.5 s leg from just under the bound reaches none): margin_rad alone applies.
    near = _params(clear_m=onset, leg_sec=2.5)
    el_hi = near.elevation_limits[1]
    theta = esc.escape_heading(near, az, el_hi - 0.02, np.array([[az, el_hi - 0.02 - 0.1 * k] for k in range(1, 6)]))
    az_end, el_end = esc.leg_end(az, el_hi - 0.02, theta, 2.5, SPEED, RADIUS)
    assert 0 <= _sphere_margin(near, az_end, el_end) < onset and el_end <= el_hi - near.margin_rad + 1e-12


def test_a_stall_starts_one_leg_and_progress_ends_it():
    p, h = _params(), 0.1
    x = esc.initial_state()
    az, el = math.pi, math.radians(40)
    velocities, legs = [], []
    for k in range(30):
        f = 1.0 if k < 25 else 2.0  # flat, then a rise by more than the threshold at k = 25
        x = esc.step_escape(p, h, x, f, az, el)
        velocities.append(esc.escape_velocity(p, x, [0.001, 0.0]))
        legs.append(esc.escapes(x))
    v = np.array(velocities)
    # Passed through while the search makes progress or has stalled less than stall_sec.
    assert np.allclose(v[:9], [0.001, 0.0])
    # The stall (1 s = 10 samples of no rise) starts a leg at the optimizer's speed ...
    assert np.linalg.norm(v[10]) == pytest.approx(SPEED) and legs[9] == 0 and legs[10] == 1
    # ... which the rise at k = 25 ends before its 2 s: the optimizer's velocity again.
    assert np.allclose(v[25:], [0.001, 0.0])


def test_a_leg_that_finds_nothing_runs_its_length_then_the_clock_restarts():
    p, h = _params(), 0.1
    x = esc.initial_state()
    on_leg = []
    for _ in range(80):
        x = esc.step_escape(p, h, x, 0.0, math.pi, math.radians(40))
        on_leg.append(np.linalg.norm(esc.escape_velocity(p, x, [0.0, 0.0])) > 0)
    # 1 s stall, 2 s leg, 1 s stall, 2 s leg, ...: two full legs and a third in 8 s.
    assert sum(on_leg[10:30]) == 20 and sum(on_leg[30:40]) == 0 and esc.escapes(x) == 3
    # A NaN objective is no progress; nothing in the state becomes NaN.
    x = esc.step_escape(p, h, x, float("nan"), math.pi, math.radians(40))
    assert np.all(np.isfinite(x))


def test_the_history_is_a_ring_buffer():
    p = _params(stall_sec=1e6)
    x = esc.initial_state()
    for k in range(esc.HISTORY + 5):
        x = esc.step_escape(p, 0.1, x, float(k), 1.0 + 1e-4 * k, 0.5)
    assert x[esc._SCALARS] == pytest.approx(1.0 + 1e-4 * esc.HISTORY)  # slot 0 rewritten


@pytest.mark.parametrize("field, value", [
    ("stall_sec", 0.0),              # no stall time
    ("leg_sec", float("nan")),       # not finite
    ("threshold", -0.1),             # a negative rise
    ("clear_m", float("inf")),       # not finite
    ("num_directions", 3),           # too few headings
    ("elevation_limits", (0.5, 0.55)),  # narrower than two margins
    ("elevation_limits", 1.0),       # not a pair
    ("elevation_limits", (0.5, 2.0)),  # past the pole
])
def test_bad_parameters_name_themselves(field, value):
    with pytest.raises(ValueError, match=field):
        _params(**{field: value})


def test_stall_escape_system_passes_through_then_takes_over():
    p = _params(stall_sec=0.3)
    dut = esc.StallEscape(p, period_sec=0.1)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("velocity_in").FixValue(context, [0.0, 0.005])
    dut.GetInputPort("objective").FixValue(context, [0.2])
    dut.GetInputPort("viewsphere_coordinates").FixValue(context, [math.pi, math.radians(40)])
    assert np.allclose(dut.GetOutputPort("velocity").Eval(context), [0.0, 0.005])
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(0.25)  # samples at 0 (initialises), 0.1, 0.2: stalled 0.2 s
    assert np.allclose(dut.GetOutputPort("velocity").Eval(context), [0.0, 0.005])
    simulator.AdvanceTo(0.35)  # the sample at 0.3: stalled 0.3 s, a leg
    assert np.linalg.norm(dut.GetOutputPort("velocity").Eval(context)) == pytest.approx(SPEED)
    assert dut.GetOutputPort("escapes").Eval(context)[0] == 1
    with pytest.raises(ValueError, match="period_sec"):
        esc.StallEscape(p, period_sec=0.0)
    with pytest.raises(ValueError, match="params must be an EscapeParams, got dict"):
        esc.StallEscape(dict(stall_sec=0.3), period_sec=0.1)
