"""Observation in Drake: centring at the optimal size (Sec. 2.2), scanning (Sec. 2.3, 5.1)."""

import json

import numpy as np
import pytest

from av_drake.control.image_jacobian_servo import (
    STATUS_OBJECT_NOT_VISIBLE,
    ImageJacobianServo,
    ImageJacobianServoParams,
)
from av_drake.object_learning.features import label_feature
from av_drake.object_learning.hand_eye import calibrate_hand_eye
from av_drake.object_learning.loop import ObservationParams, build_observation_diagram, simulate
from av_drake.object_learning.scanning import (
    ScanParams,
    azimuth_elevation,
    coverage_fraction,
    initial_scan_state,
    scan_rates,
    scan_step,
    view_directions,
)
from av_drake.station.scenario import CameraParams, Scenario, load_scenario
from av_drake.station.station import MakeStation
from tests._tools import port_mismatches

SMALL = CameraParams(width=160, height=120, rate_hz=10.0)


@pytest.fixture(scope="module")
def estimate():
    """Hand-eye estimate for the small-camera built-in station (seed 0)."""
    scenario = Scenario(robot="iiwa", camera=SMALL)
    result = calibrate_hand_eye(MakeStation(scenario), seed=0, num_samples=60)
    return scenario, result.pose()


# --- pure cores ---

def test_coverage_of_one_direction_is_its_cap():
    d = np.array([[0.0, 0.0, 1.0]])
    cap = (1 - np.cos(np.deg2rad(10))) / 2
    assert coverage_fraction(d) == pytest.approx(cap, rel=0.1)
    ring = np.c_[np.cos(np.linspace(0, 2 * np.pi, 400)), np.sin(np.linspace(0, 2 * np.pi, 400)), np.zeros(400)]
    assert coverage_fraction(ring) == pytest.approx(np.sin(np.deg2rad(10)), rel=0.05)  # a 20 deg band
    assert coverage_fraction(np.zeros((0, 3))) == 0.0


def test_view_direction_starts_on_the_axis_and_follows_the_rotation():
    angle = np.deg2rad(30)
    R0 = np.eye(3)
    Ry = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    R_WC = np.eye(3)  # camera looks along +z from the origin; object 1 m in front
    d = view_directions(np.stack([R0, Ry]), np.array([[0, 0, 1.0], [0, 0, 1.0]]), np.zeros(3), R_WC)
    np.testing.assert_allclose(d[0], [0, 0, 1], atol=1e-12)
    az, el = azimuth_elevation(d)
    assert abs(az[1]) == pytest.approx(angle) and el[1] == pytest.approx(0.0, abs=1e-12)


def test_scan_reverses_the_rotation_that_drives_a_joint_into_its_limit():
    p = ScanParams(start_sec=0.0)
    n = 3
    x = initial_scan_state(n)
    lo, hi = -np.ones(n), np.ones(n)
    G = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])  # rotation u moves joint 0, v joint 1
    q = np.array([0.99, 0.0, 0.0])  # joint 0 at its upper limit, rotation u pushes it out
    x1 = scan_step(p, x, 1.0, q, 1.0, np.zeros(n), G, 1.0, lo, hi)
    np.testing.assert_array_equal(scan_rates(p, x1, 1.0), [-0.2, 0.1])
    assert x1[4] == 1  # one joint-limit hit
    x2 = scan_step(p, x1, 1.02, q, 1.0, np.zeros(n), G, 1.0, lo, hi)
    np.testing.assert_array_equal(scan_rates(p, x2, 1.02), [-0.2, 0.1])  # moving away: no flip
    assert x2[4] == 1  # the same stay at the limit is one hit
    # a singularity of the task: the rotation needing the most joint speed is reversed
    G_sing = np.array([[1.0, 30.0], [0.0, 0.0], [0.0, 0.0]])
    x3 = scan_step(p, x2, 1.04, np.zeros(n), 1.0, np.zeros(n), G_sing, 1e-3, lo, hi)
    np.testing.assert_array_equal(scan_rates(p, x3, 1.04), [-0.2, -0.1])
    assert x3[5] == 1


def test_scan_params_reject_bad_speeds():
    for kwargs, needle in [({"rates": (0.2, -0.1)}, "rates"), ({"rates": (float("nan"), 0.1)}, "rates"),
                           ({"max_duration_sec": 0.0}, "max_duration_sec"), ({"min_reversals": 0}, "min_reversals")]:
        with pytest.raises(ValueError, match=needle):
            ScanParams(**kwargs)


def test_label_feature():
    label = np.zeros((10, 20), np.int16)
    label[2:4, 5:9] = 7
    np.testing.assert_allclose(label_feature(label, 7), [6.5, 2.5, np.sqrt(8), 1.0])
    np.testing.assert_array_equal(label_feature(label, 3), np.zeros(4))


# --- closed loop in Drake ---

def test_centring_reaches_the_image_centre_and_size_with_the_estimated_camera(estimate):
    scenario, X_WC = estimate
    obs = build_observation_diagram(scenario, X_WC, ObservationParams(strategy=None, feature="label",
                                                                      size_fraction=0.4))
    truth = obs.station.camera_pose(obs.station.home_q)
    assert not X_WC.IsNearlyEqualTo(truth, 1e-6)  # the servo runs on the estimate
    q0 = obs.station.home_q + np.array([0.15, -0.1, 0.1, 0.1, 0.0, 0.1, 0.0])
    rec = simulate(obs, duration_sec=6.0, initial_q=q0)
    first = rec.feature[np.argmax(rec.feature[:, 3] > 0.5)]
    centre = obs.servo.desired_uv()
    assert np.linalg.norm(first[:2] - centre) > 20.0  # it did start off-centre
    final = rec.feature[-1]
    assert final[3] == 1.0
    assert np.linalg.norm(final[:2] - centre) < 2.0
    assert final[2] == pytest.approx(0.4 * SMALL.height, rel=0.05)
    assert np.all(np.isfinite(rec.q))


@pytest.fixture(scope="module")
def strategies(estimate):
    scenario, X_WC = estimate
    out = {}
    for s in (1, 2, 3):
        obs = build_observation_diagram(scenario, X_WC, ObservationParams(
            strategy=s, feature="projected", scan=ScanParams(max_duration_sec=60.0)))
        out[s] = simulate(obs).summary(s), obs
    return out


def test_strategy_3_covers_the_most_view_directions(strategies):
    cov = {s: v[0]["coverage_fraction"] for s, v in strategies.items()}
    assert cov[3] > cov[2] and cov[3] > cov[1]
    for s, (summary, _) in strategies.items():
        assert summary["duration_sec"] > 5.0
        assert np.isfinite(summary["min_manipulability"]) and summary["min_manipulability"] > 0


def test_scan_respects_joint_limits(strategies):
    summary, obs = strategies[3]
    assert summary["joint_limit_hits"] + summary["singularity_hits"] >= 1  # it did reach the end of its range
    assert sum(summary["reversals"]) >= 2


def test_a_released_scan_frees_its_diagram(estimate, released_diagrams):
    from av_drake.object_learning import loop as loop_module

    scenario, X_WC = estimate
    watch = released_diagrams(loop_module)
    obs = build_observation_diagram(scenario, X_WC, ObservationParams(strategy=None, feature="label"))
    rec = simulate(obs, duration_sec=0.5, release=True)
    assert len(rec.times) > 0 and len(watch.refs) == 1
    del obs
    assert watch.freed()


# --- bad input ---

def test_object_out_of_view_at_start_holds_still(estimate):
    scenario, X_WC = estimate
    obs = build_observation_diagram(scenario, X_WC, ObservationParams(strategy=3, feature="label"))
    q_away = obs.station.home_q.copy()
    q_away[0] += 1.2  # swing the object out of the camera's view
    rec = simulate(obs, duration_sec=1.0, initial_q=q_away)
    assert np.all(rec.feature[:, 3] == 0.0)
    np.testing.assert_allclose(rec.q[-1], rec.q[0], atol=1e-12)
    servo_ctx = obs.servo.GetMyContextFromRoot(obs.diagram.CreateDefaultContext())
    assert np.all(np.isfinite(obs.servo.GetOutputPort("joint_velocities").Eval(servo_ctx)))


def test_servo_nan_inputs_give_zero_and_a_status(estimate):
    scenario, X_WC = estimate
    station = MakeStation(scenario)
    dut = ImageJacobianServo(station.plant, station.plant.GetFrameByName("object_mount"), X_WC,
                             (200.0, 200.0, 80.0, 60.0))
    context = dut.CreateDefaultContext()
    dut.GetInputPort("object_feature").FixValue(context, [np.nan, 1.0, 2.0, 1.0])
    dut.GetInputPort("robot_position").FixValue(context, station.home_q)
    dut.GetInputPort("depth_rotation_rate").FixValue(context, [np.nan, 0.0])
    state = dut.EvalUniquePeriodicDiscreteUpdate(context)
    assert np.all(np.isfinite(state.get_vector(0).get_value()))
    assert np.all(state.get_vector(0).get_value() == 0.0)
    dut.GetInputPort("depth_rotation_rate").FixValue(context, [0.2, 0.1])
    dut.GetInputPort("object_feature").FixValue(context, [0.0, 0.0, 0.0, 0.0])
    state = dut.EvalUniquePeriodicDiscreteUpdate(context)
    assert state.get_vector(4).get_value()[0] == STATUS_OBJECT_NOT_VISIBLE


@pytest.mark.parametrize("kwargs, needle", [({"position_gain": -2.0}, "position_gain"),
                                            ({"size_gain": float("inf")}, "size_gain")])
def test_invalid_gains_are_refused_when_building(estimate, kwargs, needle):
    scenario, X_WC = estimate
    with pytest.raises(ValueError, match=needle):
        build_observation_diagram(scenario, X_WC, ObservationParams(servo=ImageJacobianServoParams(**kwargs)))


def test_invalid_observation_options():
    with pytest.raises(ValueError, match="strategy"):
        ObservationParams(strategy=4)
    with pytest.raises(ValueError, match="size_fraction"):
        ObservationParams(size_fraction=1.5)
    with pytest.raises(ValueError, match="manipulability_gain"):
        ObservationParams(manipulability_gain=-1.0)


def test_malformed_scenario_and_wrong_robot(estimate):
    _, X_WC = estimate
    with pytest.raises(ValueError, match="stereo_baseline_m"):
        load_scenario(data="robot: iiwa\nstereo_baseline_m: -1\n")
    with pytest.raises(ValueError, match="iiwa"):
        build_observation_diagram(Scenario(robot="ur5"), X_WC)


# --- the command line, short ---

def test_scanning_command_writes_the_run_folder(tmp_path, monkeypatch):
    from av_drake.cli import main

    out = tmp_path / "scan"
    assert main(["experiments", "scanning", "--out", str(out), "--feature", "projected",
                 "--max-duration", "4"]) == 0
    results = json.loads((out / "results.json").read_text())
    assert [e["strategy"] for e in results["strategies"]] == [1, 2, 3]
    for e in results["strategies"]:
        for key in ("coverage_fraction", "azimuth_range_deg", "elevation_range_deg", "min_manipulability",
                    "joint_limit_hits", "duration_sec"):
            assert np.isfinite(e[key])
        assert 0 < e["coverage_fraction"] < 1
    assert results["hand_eye"]["rotation_error_deg"] < 2.0
    assert (out / "view_directions.png").stat().st_size > 10_000
    assert "strategy" in (out / "table.md").read_text()


def test_calibrate_command_and_bad_objects_file(tmp_path, capsys):
    from av_drake.cli import main

    assert main(["calibrate-hand-eye", "--out", str(tmp_path), "--seed", "2", "--samples", "40"]) == 0
    printed = capsys.readouterr().out
    assert "rotation_error_deg" in printed and "num_points" in printed
    data = json.loads((tmp_path / "hand_eye.json").read_text())
    assert data["rotation_error_deg"] < 2.0 and data["translation_error_mm"] < 10.0
    with pytest.raises(SystemExit):
        main(["calibrate-hand-eye", "--out", str(tmp_path), "--objects", str(tmp_path / "none.yaml")])


def test_scan_ends_when_no_new_view_direction_is_reached():
    p = ScanParams(start_sec=0.0, stall_sec=1.0, coverage_cells=200)
    n = 2
    x = initial_scan_state(n, p.coverage_cells)
    G = np.zeros((n, 2))
    G[0, 0] = 1.0
    args = (np.zeros(n), 1.0, np.zeros(n), G, 1.0, -np.ones(n), np.ones(n))
    d = np.array([0.0, 0.0, 1.0])
    t = 0.0
    for k in range(40):  # a new direction every step: never done
        t = 0.1 * k
        x = scan_step(p, x, t, *args, d=np.array([np.sin(0.05 * k), 0.0, np.cos(0.05 * k)]))
    assert x[7] == 0.0
    for k in range(1, 12):  # the same direction over and over: done after stall_sec
        x = scan_step(p, x, t + 0.1 * k, *args, d=d)
    assert x[7] == 1.0
    np.testing.assert_array_equal(scan_rates(p, x, t + 2.0), [0.0, 0.0])


def test_strategy_ordering_on_the_built_in_station(strategies):
    """Sec. 5.1's ordering, as measured on the built-in station (seed 0, reversal end).

    The margin between 2 and 1 is small on the iiwa (see the README): this guards the
    measured behaviour, it is not a general claim."""
    cov = {s: v[0]["coverage_fraction"] for s, v in strategies.items()}
    assert cov[3] > cov[2] > cov[1]


def test_circular_azimuth_range():
    from av_drake.object_learning.scanning import circular_range

    assert np.degrees(circular_range(np.deg2rad([170, -170, 175]))) == pytest.approx(20.0)
    assert np.degrees(circular_range(np.deg2rad(np.arange(-180, 180, 5)))) == pytest.approx(355.0)
    assert circular_range([0.3]) == 0.0


def test_example_writes_one_scan_folder(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "scanning_diagram.py"
    spec = importlib.util.spec_from_file_location("scanning_diagram", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    out = tmp_path / "run"
    assert example.main(["--out", str(out), "--strategy", "2", "--max-duration", "1.5", "--images", "2"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["strategy"] == 2 and summary["duration_sec"] == pytest.approx(1.5, abs=0.1)
    assert len(list(out.glob("camera_*.png"))) == 2
    for name in ("diagram.dot", "directions.csv", "trajectory.csv", "view_directions.png", "hand_eye.json"):
        assert (out / name).stat().st_size > 0
    assert "image_jacobian_servo" in (out / "diagram.dot").read_text()


def test_pydrake_system_blocks_match_the_ports(estimate):
    from av_drake.motion.manipulability import ManipulabilityNullSpace
    from av_drake.object_learning.features import LabelImageFeature, ProjectedObjectFeature
    from av_drake.object_learning.scanning import ScanSupervisor, ViewDirectionEstimate

    scenario, X_WC = estimate
    station = MakeStation(scenario)
    plant, frame = station.plant, station.plant.GetFrameByName("object_mount")
    systems = [
        ImageJacobianServo(plant, frame, X_WC, (200.0, 200.0, 80.0, 60.0)),
        ManipulabilityNullSpace(plant, frame),
        ScanSupervisor(params=ScanParams(), q_lower=-np.ones(7), q_upper=np.ones(7)),
        ViewDirectionEstimate(plant, frame, X_WC),
        LabelImageFeature(width=16, height=16, object_label=1, period_sec=0.1),
        ProjectedObjectFeature(plant, frame, np.zeros(3), X_WC, (200.0, 200.0, 80.0, 60.0), width=16,
                               height=16, extent=0.1),
    ]
    for dut in systems:
        assert port_mismatches(dut) == []


def test_a_user_object_set_is_calibrated_centred_and_scanned(tmp_path):
    from av_drake.paths import models_dir

    mesh = models_dir() / "grasp_objects" / "spray_bottle" / "spray_bottle.obj"
    (tmp_path / "mine.yaml").write_text(f"objects:\n  - name: my_widget\n    mesh: {mesh}\n    scale: 0.8\n")
    scenario = Scenario(robot="iiwa", object_set=str(tmp_path / "mine.yaml"), seed=4, camera=SMALL)
    result = calibrate_hand_eye(MakeStation(scenario), seed=4, num_samples=60)
    assert result.rotation_error_deg < 2.0 and result.translation_error_mm < 10.0
    obs = build_observation_diagram(scenario, result.pose(), ObservationParams(
        strategy=3, feature="label", size_fraction=0.35, scan=ScanParams(start_sec=4.0, max_duration_sec=2.0)))
    assert obs.station.object_spec.name == "my_widget"
    rec = simulate(obs)
    centred = rec.feature[np.searchsorted(rec.times, 3.9)]
    assert np.linalg.norm(centred[:2] - obs.servo.desired_uv()) < 2.0
    assert centred[2] == pytest.approx(0.35 * SMALL.height, rel=0.05)
    assert len(rec.directions) > 10 and np.all(np.isfinite(rec.directions))
    assert np.degrees(np.arccos(np.clip(rec.directions[-1] @ rec.directions[0], -1, 1))) > 5.0  # it rotated
