"""NumPy scalars are numbers wherever the parameters take numbers; bools are not."""

import json
import dataclasses as dc

import numpy as np
import pytest

from av_drake._checks import is_integer, is_real, plain_numbers
from av_drake.control.nn_esc import NnEscParams
from av_drake.control.objective import ObjectiveParams
from av_drake.perception.bof_params import BagOfFeaturesParams
from av_drake.recognition import RecognitionParams
from av_drake.experiment_common import check_turns
from av_drake.grasping.protocol import grasp_protocol_jobs
from av_drake.paths import default_grasp_object_set


def test_numpy_scalars_are_numbers_and_bools_are_not():
    assert is_real(np.float32(0.5)) and is_real(np.int64(3)) and is_real(2) and is_real(0.1)
    assert not is_real(True) and not is_real(np.bool_(False)) and not is_real("1") and not is_real(None)
    assert is_integer(np.int32(3)) and is_integer(7)
    assert not is_integer(3.0) and not is_integer(np.float64(3)) and not is_integer(True)


def test_parameters_take_numpy_scalars_and_store_python_numbers():
    p = NnEscParams(U=np.float32(0.02), delta1=np.float64(0.08))
    assert type(p.U) is float and p.U == pytest.approx(0.02) and type(p.delta1) is float
    assert p == NnEscParams(U=float(np.float32(0.02)))
    r = RecognitionParams(duration_sec=np.int64(10), elevation_limits_deg=(np.float32(10), np.int64(70)))
    assert type(r.duration_sec) is int and r.duration_sec == 10
    assert [type(v) for v in r.elevation_limits_deg] == [float, int]
    json.dumps(dc.asdict(r))  # serialisable as the run's summary is
    b = BagOfFeaturesParams(vocabulary_size=np.int64(50))
    assert type(b.vocabulary_size) is int
    o = ObjectiveParams(tau_o=np.float32(12.0))
    assert type(o.tau_o) is float


@pytest.mark.parametrize("make, name", [
    (lambda: NnEscParams(U=True), "NnEscParams.U"),
    (lambda: RecognitionParams(duration_sec=np.float32("nan")), "duration_sec"),
    (lambda: BagOfFeaturesParams(vocabulary_size=np.float64(50)), "vocabulary_size"),
])
def test_bad_numbers_are_still_named(make, name):
    with pytest.raises(ValueError, match=name):
        make()


def test_protocols_take_numpy_angles():
    assert check_turns("--angles", np.arange(0, 360, 120)) == [0, 120, 240]
    with pytest.raises(ValueError, match="--angles 0 360 are the same orientation"):
        check_turns("--angles", np.array([0, 360]))
    jobs = grasp_protocol_jobs(default_grasp_object_set(), objects=["box"], orientations=np.arange(0, 360, 120))
    assert sorted({j["orientation_deg"] for j in jobs}) == [0, 120, 240]
    json.dumps(jobs)


def test_plain_numbers_leaves_other_values_alone():
    @dc.dataclass(frozen=True)
    class P:
        a: object
        b: object

    arr = np.zeros(3)
    p = P(a=arr, b=("x", np.int8(2), [np.float16(0.5)]))
    plain_numbers(p)
    assert p.a is arr and p.b == ("x", 2, [0.5]) and type(p.b[1]) is int and type(p.b[2][0]) is float
    # Without NumPy scalars a field keeps its own object (a list the user holds stays theirs).
    held = [1, 2.5]
    q = P(a=held, b=("x", 3))
    b = q.b
    plain_numbers(q)
    assert q.a is held and q.b is b


@pytest.mark.parametrize("bad", [0, -0.1, float("inf"), float("nan"), True, "0.1", None])
def test_every_stepped_system_refuses_a_bad_period_by_name(bad):
    from av_drake.control.nn_esc import NnEsc
    from av_drake.control.objective import ObjectiveValue, barrier_for_nn_esc
    from av_drake.control.perturbation_esc import PerturbationEsc, PerturbationEscParams

    for make in (lambda: NnEsc(NnEscParams(), period_sec=bad), lambda: ObjectiveValue(period_sec=bad),
                 lambda: barrier_for_nn_esc(NnEscParams(), bad),
                 lambda: PerturbationEsc(PerturbationEscParams(), period_sec=bad)):
        with pytest.raises(ValueError, match="period_sec must be finite and > 0"):
            make()


@pytest.mark.parametrize("bad", [0, -0.1, float("inf"), float("nan"), True, "0.1", None])
def test_every_other_periodic_system_refuses_a_bad_period_by_name(bad):
    import math

    from av_drake.control.escape import EscapeParams, StallEscape
    from av_drake.motion.viewsphere import ViewsphereIntegratorParams
    from av_drake.object_learning.features import LabelImageFeature
    from av_drake.perception.recognizer import RecognizerParams
    from av_drake.station.exposure import AutoExposure
    from av_drake.station.station import JointVelocityIntegrator

    escape = EscapeParams(stall_sec=1.0, leg_sec=2.0, threshold=0.1, speed=0.02, radius=0.35,
                          elevation_limits=(0.1, 1.4), azimuth_limits=(0.2, 6.1))
    for make in (lambda: StallEscape(escape, period_sec=bad),
                 lambda: JointVelocityIntegrator(q0=[0.0], q_lower=[-1], q_upper=[1], v_limit=[1], period_sec=bad),
                 lambda: LabelImageFeature(width=8, height=6, object_label=1, period_sec=bad),
                 lambda: AutoExposure(period_sec=bad),
                 lambda: RecognizerParams(period_sec=bad),
                 lambda: ViewsphereIntegratorParams(center=(0, 0, 0), radius=0.3, initial_elevation=math.radians(30),
                                                    period_sec=bad)):
        with pytest.raises(ValueError, match="period_sec must be finite and > 0"):
            make()


def test_a_numpy_period_is_a_float():
    from av_drake._checks import check_period
    assert type(check_period(np.float32(0.25))) is float and check_period(np.int64(1)) == 1.0


def test_check_number_names_the_value_and_its_range():
    from av_drake._checks import check_number

    assert check_number("x", 0.5, 0.0, 1.0) == 0.5 and check_number("n", np.int64(3), 1, integer=True) == 3
    for value, kwargs, message in [
        (1.0, dict(lo=0.0, hi=1.0, open_hi=True), r"x must be a finite number in \[0, 1\), got 1.0"),
        (0.0, dict(lo=0.0, open_lo=True), "x must be a finite number > 0, got 0.0"),
        (2.0, dict(hi=1.0), "x must be a finite number <= 1, got 2.0"),
        (float("nan"), {}, "x must be a finite number"),
        (True, {}, "x must be a finite number"),
        ("1", {}, "x must be a finite number"),
        (1.5, dict(lo=0, integer=True), "x must be an integer >= 0, got 1.5"),
    ]:
        with pytest.raises(ValueError, match=message):
            check_number("x", value, **kwargs)


@pytest.mark.parametrize("make, message", [
    (lambda: __import__("av_drake.perception.efd_grasp_system", fromlist=["x"]).EfdGraspScorer(
        camera_info=(64.5, 48, 0.8)), "whole pixels, got 64.5 x 48"),
    (lambda: __import__("av_drake.perception.efd_grasp_system", fromlist=["x"]).EfdGraspScorer(
        camera_info=(64, 48, 0.8), params={}), "params must be an EfdGraspScorerParams or None, got dict"),
    (lambda: __import__("av_drake.motion.viewsphere", fromlist=["x"]).ViewsphereIntegrator(
        np.zeros(3), "0.3"), "radius must be positive and finite, got '0.3'"),
])
def test_systems_refuse_bad_constructor_arguments_by_name(make, message):
    with pytest.raises(ValueError, match=message):
        make()
