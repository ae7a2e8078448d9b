"""The grasp executor's decisions as pure functions (no Context, no simulation)."""

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraInfo

from av_drake.grasping.executor import (
    ALIGN, APPROACH, CLOSE, DONE, FAILED, HOLD, LIFT, OPTIMIZE, RETURN, ExecutorState, executor_step,
    plan_grasp)
from av_drake.grasping.params import GraspingParams
from av_drake.perception.efd_grasp import Grasp
from av_drake.station.grasp_station import GRIPPER_MAX_WIDTH, GRIPPER_MIN_WIDTH

X_CG = RigidTransform([0.0, 0.0, 0.1])  # grasp centre 10 cm ahead of the camera
LOOKING_DOWN = RotationMatrix.MakeXRotation(np.pi)


def _step(x, t, *, quality=0.0, cycles=0.0, X_WC=RigidTransform(), params=None, decided=None):
    calls = []

    def decide(x, t):
        calls.append(t)
        return decided if decided is not None else ExecutorState(phase=FAILED, t0=t)

    new = executor_step(x, t, quality=quality, cycles=cycles, X_WC=X_WC,
                        params=params or GraspingParams(), X_CG=X_CG, decide=decide)
    return new, calls


def test_search_keeps_the_best_view_until_a_cycle_completes():
    x0 = ExecutorState()
    here = RigidTransform([0.1, 0.2, 0.3])
    x1, calls = _step(x0, 0.5, quality=2.0, X_WC=here)
    assert x1.phase == OPTIMIZE and x1.best_quality == 2.0 and not calls
    np.testing.assert_allclose(x1.X_best, here.GetAsMatrix4())
    x2, _ = _step(x1, 0.6, quality=1.0, X_WC=RigidTransform([0.5, 0.0, 0.3]))
    np.testing.assert_allclose(x2.X_best, here.GetAsMatrix4())  # a worse view is not kept
    # One NN-ESC cycle: return to the best view (grasp_view="best").
    elsewhere = RigidTransform([0.4, 0.2, 0.3])
    x3, calls = _step(x2, 5.0, quality=1.0, cycles=1.0, X_WC=elsewhere)
    assert x3.phase == RETURN and x3.decision_cycles == 1.0 and not calls
    np.testing.assert_allclose(x3.X_start, elsewhere.GetAsMatrix4())
    np.testing.assert_allclose(x3.X_goal, here.GetAsMatrix4())
    # The decision waits for the segment and the settle time, then grasps from there.
    p = GraspingParams()
    _, calls = _step(x3, 5.0 + x3.duration + p.settle_sec - 0.01)
    assert not calls
    _, calls = _step(x3, 5.0 + x3.duration + p.settle_sec + 0.01)
    assert len(calls) == 1


@pytest.mark.parametrize("params", [GraspingParams(optimizer="passive"), GraspingParams(grasp_view="final")])
def test_passive_and_final_view_decide_at_once(params):
    # The passive baseline has no search budget; "final" grasps where the search stopped.
    cycles = 0.0 if params.optimizer == "passive" else 1.0
    _, calls = _step(ExecutorState(), 0.0, cycles=cycles, params=params)
    assert calls == [0.0]


def test_budget_ends_the_search_without_a_cycle():
    p = GraspingParams(optimize_budget_sec=3.0)
    x, _ = _step(ExecutorState(), 2.9, params=p)
    assert x.phase == OPTIMIZE
    x, _ = _step(x, 3.0, params=p)
    assert x.phase == RETURN


def test_execution_phases_follow_each_other():
    p = GraspingParams()
    X_goal = RigidTransform(LOOKING_DOWN, [0.6, 0.0, 0.3])
    x = ExecutorState(phase=ALIGN, t0=0.0, duration=1.0, X_start=X_goal.GetAsMatrix4(),
                      X_goal=X_goal.GetAsMatrix4(), X_WG_grasp=RigidTransform(LOOKING_DOWN, [0.6, 0.0, 0.1]).GetAsMatrix4())
    t = 1.0 + p.settle_sec + 0.01
    x, _ = _step(x, t)
    assert x.phase == APPROACH
    # The approach ends with the grasp centre at the grasp point.
    X_end = RigidTransform(x.X_goal) @ X_CG
    np.testing.assert_allclose(X_end.translation(), [0.6, 0.0, 0.1], atol=1e-12)
    x, _ = _step(x, t + x.duration + p.settle_sec + 0.01)
    assert x.phase == CLOSE and x.width == GRIPPER_MIN_WIDTH
    t = x.t0 + p.close_sec + 0.01
    x, _ = _step(x, t)
    assert x.phase == LIFT
    assert RigidTransform(x.X_goal).translation()[2] - RigidTransform(x.X_start).translation()[2] == \
        pytest.approx(p.lift_height)
    x, _ = _step(x, x.t0 + x.duration + 0.01)
    assert x.phase == HOLD
    x, _ = _step(x, x.t0 + p.hold_sec + 0.01)
    assert x.phase == DONE
    same, _ = _step(x, x.t0 + 100.0)
    assert same is x


def _grasp(valid=True):
    return Grasp(points=[[100.0, 120.0], [140.0, 120.0]], direction=[1.0, 0.0], quality=3.0, valid=valid,
                 status="ok" if valid else "no_force_closure")


def _plan(grasp, contacts, x=ExecutorState()):
    X_WC = RigidTransform(LOOKING_DOWN, [0.6, 0.0, 0.4])
    return plan_grasp(x, 2.0, grasp=grasp, contacts=contacts, X_WC=X_WC, q=np.zeros(6), cycles=1.0,
                      params=GraspingParams(), X_CG=X_CG, support_z=0.03, tip_offset=0.02)


def test_plan_grasp_goes_to_a_pregrasp_behind_the_grasp_point():
    p_W = np.array([[0.58, 0.0, 0.15], [0.62, 0.0, 0.15]])
    x = _plan(_grasp(), (p_W, np.array([1.0, 0.0, 0.0])))
    assert x.phase == ALIGN and x.decision_time == 2.0 and x.decision_cycles == 1.0
    assert x.grasp["width_m"] == pytest.approx(0.04)
    X_WG = RigidTransform(x.X_WG_grasp)
    np.testing.assert_allclose(X_WG.translation(), [0.6, 0.0, 0.15], atol=1e-12)
    # Pre-grasp: the grasp centre `standoff` back along the approach axis (up, camera looks down).
    X_pre_G = RigidTransform(x.X_goal) @ X_CG
    np.testing.assert_allclose(X_pre_G.translation(), [0.6, 0.0, 0.15 + GraspingParams().standoff], atol=1e-12)
    assert x.width == pytest.approx(0.04 + GraspingParams().pregrasp_margin)  # opened to the grasp plus a margin


@pytest.mark.parametrize("grasp, contacts", [
    (_grasp(valid=False), None),  # no force-closure grasp on this view
    (_grasp(), None),  # the contacts could not be back-projected
])
def test_plan_grasp_fails_without_a_usable_grasp(grasp, contacts):
    x = _plan(grasp, contacts, x=ExecutorState(phase=RETURN, decision_cycles=2.0))
    assert x.phase == FAILED and x.decision_cycles == 2.0 and x.grasp["valid"] == grasp.valid


def test_a_grasp_whose_tips_would_pass_below_the_support_is_never_executed():
    """Contacts 1 cm above the turntable top, approached from straight above: the finger tips
    (2 cm beyond the grasp centre) would go below it, so the executor fails the grasp instead
    of moving or closing; the same grasp 5 cm up is executed."""
    low = np.array([[0.58, 0.0, 0.04], [0.62, 0.0, 0.04]])
    x = _plan(_grasp(), (low, np.array([1.0, 0.0, 0.0])))
    assert x.phase == FAILED and x.grasp["status"] == "no_clearance"
    assert x.grasp["lowest_tip_z"] < 0.03 + GraspingParams().tip_clearance
    assert np.array_equal(x.X_goal, x.X_start)  # the camera holds still
    # Stepping the failed state never starts a motion or closes the gripper.
    later, _ = _step(x, 50.0)
    assert later.phase == FAILED and later.width == GRIPPER_MAX_WIDTH
    high = low + [0.0, 0.0, 0.05]
    assert _plan(_grasp(), (high, np.array([1.0, 0.0, 0.0]))).phase == ALIGN
    # 1 cm higher, the grasp centre backs off 8 mm up (within max_backoff) so the tips clear.
    near = low + [0.0, 0.0, 0.01]
    x = _plan(_grasp(), (near, np.array([1.0, 0.0, 0.0])))
    assert x.phase == ALIGN and x.grasp["backoff_m"] == pytest.approx(0.008)
    assert RigidTransform(x.X_WG_grasp).translation()[2] == pytest.approx(0.058)


def test_a_cycle_without_any_acceptable_grasp_does_not_end_the_search():
    p = GraspingParams()
    invalid = p.grasp.invalid_quality
    x, calls = _step(ExecutorState(), 1.0, quality=invalid, cycles=1.0)
    assert x.phase == OPTIMIZE and not calls  # a cycle, but nothing graspable seen yet
    x, calls = _step(x, 2.0, quality=p.accept_quality - 1.0, cycles=1.0)
    assert x.phase == OPTIMIZE and not calls  # a valid grasp, but below the acceptable quality
    x, calls = _step(x, 3.0, quality=p.accept_quality + 0.5, cycles=1.0)
    assert x.phase == RETURN  # an acceptable grasp seen: the cycle ends the search
    x, calls = _step(ExecutorState(), p.optimize_budget_sec, quality=invalid, cycles=3.0)
    assert calls or x.phase != OPTIMIZE  # the budget ends it anyway


def test_no_grasp_at_the_returned_view_resumes_the_search_within_the_budget():
    p = GraspingParams()
    x = ExecutorState(phase=RETURN, t0=1.0, duration=0.5, best_quality=3.0)
    failed = ExecutorState(phase=FAILED)
    again, calls = _step(x, 5.0, decided=failed)
    assert calls == [5.0] and again.phase == OPTIMIZE and again.retries == 1 and again.best_quality == -np.inf
    late, _ = _step(dataclasses.replace(x, t0=p.optimize_budget_sec), p.optimize_budget_sec + 5.0, decided=failed)
    assert late.phase == FAILED  # the budget is spent: the run fails


def test_a_grasp_wider_in_the_world_than_the_opening_is_never_executed():
    """Contacts 9.5 cm apart in the world (the image's estimate said they fit): failed, the
    camera holds still; 8 cm apart is executed."""
    wide = np.array([[0.5525, 0.0, 0.15], [0.6475, 0.0, 0.15]])
    assert np.linalg.norm(wide[1] - wide[0]) > GraspingParams().max_opening
    x = _plan(_grasp(), (wide, np.array([1.0, 0.0, 0.0])))
    assert x.phase == FAILED and x.grasp["status"] == "too_wide"
    assert np.array_equal(x.X_goal, x.X_start)
    fits = np.array([[0.56, 0.0, 0.15], [0.64, 0.0, 0.15]])
    assert _plan(_grasp(), (fits, np.array([1.0, 0.0, 0.0]))).phase == ALIGN
    # A glass stem 1 cm thick: narrower than min_opening, never executed either.
    stem = np.array([[0.595, 0.0, 0.15], [0.605, 0.0, 0.15]])
    assert np.linalg.norm(stem[1] - stem[0]) < GraspingParams().min_opening
    thin = _plan(_grasp(), (stem, np.array([1.0, 0.0, 0.0])))
    assert thin.phase == FAILED and thin.grasp["status"] == "too_narrow"


def test_the_clearance_filter_rejects_pairs_too_wide_in_the_world():
    """A tilted plane seen from above: a pair whose contacts are close in the image but far
    apart in depth is too wide in the world; its shortfall is its relative excess width."""
    from av_drake.perception.efd_grasp_system import FingerClearance, clearance_filter

    info = CameraInfo(320, 240, np.pi / 4)
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, 0.5])
    depth = np.full((240, 320), 0.3, np.float32)
    depth[:, 160:] = 0.2  # right half 10 cm nearer the camera (higher)
    fingers = FingerClearance(clearance=0.0, max_backoff=0.0, pad_tolerance=None)  # no contour: no pad check
    pts = np.array([[140.0, 120.0], [180.0, 120.0], [150.0, 120.0]])
    i, j = np.array([0, 0]), np.array([1, 2])
    free = clearance_filter(depth, info, X_WC, -1.0, fingers)
    limited = clearance_filter(depth, info, X_WC, -1.0, fingers, max_width_m=0.08)
    assert free(pts, None, i, j).tolist() == [True, True]
    assert limited(pts, None, i, j).tolist() == [False, True]
    short = limited.shortfall(pts, None, i, j)
    assert short[0] > 0.0 and short[1] == 0.0
    # The pair at 150 px lies 10 px (about 1 cm at 0.3 m) from the first: too narrow for 2 cm.
    narrow = clearance_filter(depth, info, X_WC, -1.0, fingers, min_width_m=0.02)
    assert narrow(pts, None, i, j).tolist() == [True, False]
    assert narrow.shortfall(pts, None, i, j)[1] == pytest.approx(1.0 - 0.004 / 0.02, abs=0.05)
