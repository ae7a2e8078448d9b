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
