"""tools/recognition_landscape.py: the grid, the distance to the nearest good view, the report."""

import numpy as np
import pytest

from tests._tools import load_tool

land = load_tool("recognition_landscape")


def test_great_circle_angles():
    assert land.great_circle_deg(180, 45, 180, 45) == pytest.approx(0.0, abs=1e-6)
    assert land.great_circle_deg(180, 0, 90, 0) == pytest.approx(90.0)
    assert land.great_circle_deg(0, 10, 0, 80) == pytest.approx(70.0)
    # Azimuth shrinks towards the pole: 90 deg of azimuth at 60 deg elevation is less than 90 deg.
    assert land.great_circle_deg(180, 60, 90, 60) < 60.0


def test_grid_passes_through_the_start_and_stays_in_the_workspace():
    az, el, start, radius = land.grid_axes(15.0, 10.0)
    assert start == (180.0, 45.0) and radius == pytest.approx(0.35)
    assert 180.0 in az and 45.0 in el
    assert az.min() >= 10.0 and az.max() <= 350.0 and el.min() >= 5.0 and el.max() <= 80.0
    with pytest.raises(ValueError, match="--az-step"):
        land.grid_axes(0.0, 10.0)


def test_summary_finds_the_nearest_view_that_is_correct_at_95():
    az, el = np.array([90.0, 180.0, 270.0]), np.array([45.0])
    p = np.array([[0.99, 0.50, 0.97]])
    correct = np.array([[True, False, False]])  # 270 deg: p >= 95% but another class leads
    s = land.landscape_summary(p, correct, az, el, start=(180.0, 45.0))
    assert s["share_95"] == pytest.approx(1 / 3)
    assert s["nearest_95_deg"] == pytest.approx(land.great_circle_deg(180, 45, 90, 45))
    none = land.landscape_summary(p, np.zeros_like(correct), az, el)
    assert none == {"share_95": 0.0, "nearest_95_deg": None}
    with pytest.raises(ValueError, match="grids must be"):
        land.landscape_summary(p.T, correct.T, az, el)


def test_distance_bins():
    assert [land.distance_bin(d) for d in (None, 0.0, 12.0, 30.0, 45.0, 75.0, 120.0)] == [
        "none", "0 (start)", "<= 30 deg", "<= 30 deg", "30-60 deg", "60-90 deg", "> 90 deg"]
    assert land.distance_bins()[0] == "0 (start)" and land.distance_bins()[-1] == "none"


@pytest.mark.parametrize("argv, needle", [
    (["--only", "unicorn"], "unicorn"),
    (["--conditions", "fog"], "fog"),
    (["--el-step", "-5"], "--el-step"),
    (["--results", "/nonexistent/results.jsonl"], "/nonexistent/results.jsonl"),
    (["--exposure", "0"], "--exposure"),
    (["--exposure", "nan"], "--exposure"),
])
def test_bad_input_names_the_bad_thing(argv, needle, tmp_path, capsys):
    assert land.main(["--out", str(tmp_path / "out")] + argv) == 2
    assert needle in capsys.readouterr().err


def test_resume_check_refuses_another_model_grid_or_exposure(tmp_path):
    az, el = [160.0, 180.0, 200.0], [45.0]
    case = {"case": "c", "model_sha256": "a" * 64, "azimuths_deg": az, "elevations_deg": el, "exposure": 1.0}
    log = tmp_path / "landscape.jsonl"
    land.check_resumable([case], "a" * 64, az, el, 1.0, log)
    land.check_resumable([{k: v for k, v in case.items() if k not in ("model_sha256", "exposure")}],
                         "b" * 64, az, el, 1.0, log)  # older lines: no model or exposure recorded
    with pytest.raises(ValueError, match="model aaaa"):
        land.check_resumable([case], "b" * 64, az, el, 1.0, log)
    with pytest.raises(ValueError, match="another grid"):
        land.check_resumable([case], "a" * 64, az[:2], el, 1.0, log)
    with pytest.raises(ValueError, match="exposure"):
        land.check_resumable([case], "a" * 64, az, el, 0.2, log)
    with pytest.raises(ValueError, match="without --auto-exposure, this study with"):
        land.check_resumable([case], "a" * 64, az, el, 1.0, log, auto_exposure=True)
    land.check_resumable([{**case, "auto_exposure": True}], "a" * 64, az, el, 1.0, log, auto_exposure=True)
