"""The workspace barrier in the closed loop (issue #13, part 2), kinematic and fast.

NN-ESC (the pure core, 7 Hz) + objective (relaxed barrier) + the viewsphere integrator's step
(20 Hz), without the arm: the same functions the Drake systems call. f_g is synthetic and
*rises towards the bound*, so that the optimizer wants to cross; the camera starts at the
barrier's onset with the NN-ESC's first direction pointing straight out. The UR5 version of
the same runs is in test_workspace_bound.py.
"""

import math

import numpy as np
import pytest

from av_drake.control.nn_esc import NnEscCore, NnEscParams
from av_drake.control.objective import RECOGNITION_BARRIER, barrier_for_nn_esc, barrier_term
from av_drake.motion.esc_search import WORKSPACE_BOUNDS, rotation_2d
from av_drake.motion.viewsphere import viewsphere_margins, viewsphere_step

RADIUS, LOOP, MOTION = 0.35, 1.0 / 7.0, 1.0 / 20.0
ESC = NnEscParams()
EL = (math.radians(30.0), math.radians(75.0))
AZ0, AZ_HALF = math.pi, math.radians(85.0)
AZ = (AZ0 - AZ_HALF, AZ0 + AZ_HALF)
# The NN-ESC's first direction (-U, 0) rotated to point out through each bound
# (camera x: +azimuth, camera y: -elevation).
OUT = {"elevation_lo": 1.5 * math.pi, "elevation_hi": 0.5 * math.pi, "azimuth_lo": 0.0, "azimuth_hi": math.pi}


def _start(bound, margin):
    """(azimuth, elevation) ``margin`` metres inside ``bound``, mid-range in the other coordinate."""
    az, el = AZ0, 0.5 * (EL[0] + EL[1])
    if bound == "elevation_lo":
        el = EL[0] + margin / RADIUS
    elif bound == "elevation_hi":
        el = EL[1] - margin / RADIUS
    elif bound == "azimuth_lo":
        az = AZ[0] + margin / (RADIUS * math.cos(el))
    else:
        az = AZ[1] - margin / (RADIUS * math.cos(el))
    return az, el


def closed_loop(bound, shape, fg_rate, *, heading_offset=0.0, start_margin=None, duration=25.0):
    """Run the loop; return per-sample arrays (margin to ``bound``, f, f_s, velocity) and the
    number of integrator steps spent on the clamp."""
    index = WORKSPACE_BOUNDS.index(bound)
    az, el = _start(bound, shape.onset if start_margin is None else start_margin)
    core, rotate = NnEscCore(ESC, LOOP), rotation_2d(OUT[bound] + heading_offset)
    slope = fg_rate / ESC.U  # f_g rises by fg_rate per second moving out at U
    rows, u, next_sample, clamped = [], np.zeros(2), 0.0, 0
    for k in range(int(round(duration / MOTION)) + 1):
        if k * MOTION + 1e-9 >= next_sample:
            m = viewsphere_margins(az, el, RADIUS, EL, AZ)
            f_s = sum(barrier_term(x, shape) for x in m)
            f = -slope * m[index] + f_s
            u = rotate @ core.step(f)
            rows.append((m[index], f, f_s, *u))
            next_sample += LOOP
        az, el = viewsphere_step(az, el, u, RADIUS, MOTION, EL, AZ)
        clamped += int(min(viewsphere_margins(az, el, RADIUS, EL, AZ)) <= 1e-12)
    return np.array(rows), clamped


# The hard case: f_g rising at a quarter of the peak detector's M towards the bound, with the
# barrier derived for it; and the loops' default barrier (f_g flat there).
CASES = [(0.25 * ESC.M, barrier_for_nn_esc(ESC, LOOP, fg_rate=0.25 * ESC.M)), (0.0, RECOGNITION_BARRIER)]


@pytest.mark.parametrize("bound", WORKSPACE_BOUNDS)
@pytest.mark.parametrize("fg_rate, shape", CASES, ids=["rising_f_g", "flat_f_g"])
def test_a_run_at_each_bound_turns_back_without_crossing_it(bound, fg_rate, shape):
    for offset in (0.0, 0.3, -0.3):  # straight out, and obliquely
        rows, clamped = closed_loop(bound, shape, fg_rate, heading_offset=offset)
        margin = rows[:, 0]
        closest = int(np.argmin(margin))
        assert margin.min() > 0.0, (offset, "crossed the bound")
        assert clamped == 0, (offset, "the integrator's clamp had to act")
        assert margin[closest] < shape.onset - 2 * ESC.U * LOOP, (offset, "never went into the barrier")
        # Turned back: at some point 5 samples' travel farther from the bound than ever before.
        assert np.any(margin - np.minimum.accumulate(margin) > 5 * ESC.U * LOOP), (offset, "did not turn back")


@pytest.mark.parametrize("bound", WORKSPACE_BOUNDS)
def test_a_run_started_inside_the_linear_part_still_turns_back(bound):
    # Already half-way into the steep part when the search starts, heading out.
    shape = RECOGNITION_BARRIER
    rows, clamped = closed_loop(bound, shape, 0.0, start_margin=0.5 * shape.linear_below)
    assert rows[:, 0].min() > 0.0 and clamped == 0


def test_no_chattering_near_the_bound():
    # The old barrier (ln floored at -10) made the objective jump by ~10 and the velocity
    # flip back and forth every sample at the bound. Here: the barrier changes by at most
    # M h per sample (eq. 4), and near the bound the velocity never goes A-B-A.
    step_limit = ESC.M * LOOP
    for bound in WORKSPACE_BOUNDS:
        for fg_rate, shape in CASES:
            rows, _ = closed_loop(bound, shape, fg_rate)
            f_s, u = rows[:, 2], rows[:, 3:5]
            near = rows[:, 0] < shape.linear_below
            assert np.max(np.abs(np.diff(f_s))) <= step_limit * 1.05, bound
            changed = np.any(np.abs(np.diff(u, axis=0)) > 1e-12, axis=1)
            flip_back = changed[:-1] & changed[1:] & np.all(np.isclose(u[:-2], u[2:]), axis=1)
            assert not np.any(flip_back & near[1:-1]), bound
