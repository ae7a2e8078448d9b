"""The occluder stands clear of the object (av_drake.station.occluder)."""

import dataclasses as dc

import numpy as np
import pytest

from av_drake.station.occluder import occluder_clearance
from av_drake.station.scenario import OccluderParams, Scenario
from av_drake.station.station import MakeStation

# The built-in cereal box: at 0 deg its long side is parallel to the default panel, 2.8 cm
# clear; turned by 60 deg a corner reaches 3.9 cm into the panel.
WIDE, CLEAR_ANGLE, OVERLAP_ANGLE = "cereal_box", 0.0, 60.0


def _scenario(angle, **occluder):
    return Scenario(object=WIDE, platform_angle_deg=angle,
                    occluder=dc.replace(OccluderParams(enabled=True), **occluder))


def test_a_clear_occluder_stays_where_the_scenario_puts_it():
    station = MakeStation(_scenario(CLEAR_ANGLE))
    assert station.occluder_xyz == OccluderParams().xyz
    assert occluder_clearance(station) > OccluderParams().min_gap_m


def test_an_occluder_a_turned_box_would_reach_moves_away_from_the_axis_to_the_gap():
    default = OccluderParams()
    station = MakeStation(_scenario(OVERLAP_ANGLE))
    moved = np.asarray(station.occluder_xyz)
    assert occluder_clearance(station) == pytest.approx(default.min_gap_m, abs=1e-4)
    axis = station.X_W_platform_top.translation()[:2]
    before, after = np.asarray(default.xyz[:2]) - axis, moved[:2] - axis
    assert np.linalg.norm(after) > np.linalg.norm(before) + 0.01  # moved out by more than a centimetre
    assert abs(before[0] * after[1] - before[1] * after[0]) < 1e-9  # along the axis-to-occluder direction
    assert moved[2] == default.xyz[2]


def test_a_larger_gap_moves_it_farther():
    near = MakeStation(_scenario(OVERLAP_ANGLE)).occluder_xyz
    far = MakeStation(_scenario(OVERLAP_ANGLE, min_gap_m=0.03)).occluder_xyz
    assert np.linalg.norm(far[:2]) > np.linalg.norm(near[:2]) + 0.015


def test_without_a_gap_an_overlap_is_refused_naming_the_fields():
    with pytest.raises(ValueError, match=r"occluder\.xyz.*overlaps the object 'cereal_box' by 3\.9 cm"):
        MakeStation(_scenario(OVERLAP_ANGLE, min_gap_m=None))
    MakeStation(_scenario(CLEAR_ANGLE, min_gap_m=None))  # clear: accepted where it stands


def test_an_occluder_on_the_turntable_axis_is_refused():
    axis = MakeStation(Scenario(object=WIDE)).X_W_platform_top.translation()
    with pytest.raises(ValueError, match="turntable's axis"):
        MakeStation(_scenario(CLEAR_ANGLE, xyz=[float(axis[0]), float(axis[1]), OccluderParams().xyz[2]]))


@pytest.mark.parametrize("gap", [-0.01, float("nan")])
def test_a_bad_gap_is_named(gap):
    with pytest.raises(ValueError, match="occluder.min_gap_m"):
        MakeStation(_scenario(CLEAR_ANGLE, min_gap_m=gap))


def test_the_station_records_the_clearance():
    assert MakeStation(_scenario(CLEAR_ANGLE)).occluder_clearance == pytest.approx(0.028, abs=1e-3)
    assert MakeStation(Scenario(object=WIDE)).occluder_clearance is None  # no occluder
    far = MakeStation(_scenario(CLEAR_ANGLE, xyz=[1.0, 1.0, OccluderParams().xyz[2]]))
    assert far.occluder_clearance > 1.0
