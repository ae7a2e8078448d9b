"""tools/reach_map.py (and reach_track.py, which shares its cell options) on a user's object set."""

import pytest

from tests._tools import load_tool
from av_drake.paths import default_grasp_object_set
from av_drake.station import load_object_set


@pytest.fixture(scope="module")
def reach_map():
    return load_tool("reach_map")


def test_cell_takes_another_object_set(reach_map):
    other = default_grasp_object_set()  # not the built-in recognition set
    names = load_object_set(other).names
    args = reach_map.argparse.ArgumentParser()
    reach_map.add_cell_arguments(args)
    cell = reach_map.cell_from_args(args.parse_args(["--objects", str(other), "--object", names[-1]]))
    assert cell.objects == str(other) and cell.object == names[-1]
    model = reach_map.CellModel(cell)
    assert model.object_name == names[-1]
    # Its first object by default.
    assert reach_map.CellModel(reach_map.Cell(objects=str(other))).object_name == names[0]


def test_cell_names_an_object_not_in_the_set(reach_map):
    with pytest.raises(ValueError, match="no_such_object"):
        reach_map.CellModel(reach_map.Cell(objects=str(default_grasp_object_set()), object="no_such_object"))


def _cell(reach_map, argv):
    parser = reach_map.argparse.ArgumentParser()
    reach_map.add_cell_arguments(parser)
    return reach_map.cell_from_args(parser.parse_args(argv))


def test_cell_presets_are_the_stations_cells(reach_map):
    from av_drake.station.cells import GRASP_CELL, ROBOT_SPECS

    assert _cell(reach_map, []) == reach_map.Cell()  # the study's "before"
    rec = _cell(reach_map, ["--cell", "recognition"])
    assert rec.base_xyz == ROBOT_SPECS["ur5"].base_xyz and rec.home_q == ROBOT_SPECS["ur5"].home_q
    grasp = _cell(reach_map, ["--cell", "grasping", "--radius", "0.4"])
    assert grasp.platform_xy == GRASP_CELL.platform_xy and grasp.radius == 0.4
    assert grasp.objects == str(default_grasp_object_set())


@pytest.mark.parametrize("argv, match", [
    (["--radius", "0"], "--radius must be > 0"),
    (["--radius", "nan"], "--radius must be finite"),
    (["--home-el", "200"], "--home-el must lie in"),
    (["--platform-xy", "a,b"], "--platform-xy needs 2"),
    (["--home-q", "1,2"], "--home-q needs 6"),
    (["--object", "nope"], "nope"),
    (["--objects", "/no/such.yaml"], "/no/such.yaml"),
])
def test_bad_cell_options_are_named(reach_map, argv, match):
    with pytest.raises(ValueError, match=match):
        _cell(reach_map, argv)


@pytest.mark.parametrize("argv, match", [
    (["--step", "0"], "--step must be"), (["--step", "-10"], "--step must be"), (["--step", "nan"], "--step"),
    (["--substeps", "0"], "--substeps must be >= 1"), (["--branches", "-1"], "--branches"),
    (["--homes", "10"], "--homes needs 2"),
])
def test_reach_map_refuses_bad_options_before_mapping(reach_map, argv, match, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        reach_map.main(["--out", str(tmp_path / "out")] + argv)
    assert e.value.code == 2 and match in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv, match", [
    (["--path", "180:45,200:45", "--speed", "-1"], "--speed must be"),
    (["--path", "180:45,200:45", "--period", "0"], "--period must be"),
    (["--path", "abc"], "--path needs"), (["--path", "180:45"], "--path needs"),
    (["--path", "180:45,180:95"], "elevations must lie"),
])
def test_reach_track_refuses_bad_options(argv, match, capsys):
    track = load_tool("reach_track")
    with pytest.raises(SystemExit) as e:
        track.main(argv)
    assert e.value.code == 2 and match in capsys.readouterr().err


def test_reach_search_names_an_unknown_candidate(tmp_path, capsys):
    search = load_tool("reach_search")
    with pytest.raises(SystemExit) as e:
        search.main(["--out", str(tmp_path / "out"), "--only", "nope"])
    assert e.value.code == 2 and "unknown candidates ['nope']" in capsys.readouterr().err
    assert search.tallest_object() == pytest.approx(0.25)
    assert search.tallest_object(str(default_grasp_object_set())) == pytest.approx(0.245)
