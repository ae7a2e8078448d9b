"""Tests of the summary-table helpers (av_drake.batch.report)."""

import pytest

from av_drake.batch.report import (
    markdown_table,
    mean_ignoring_none,
    mean_of,
    percent_of,
    percent_true,
    summarize,
)


def _records():
    """Six runs over two methods x two conditions, with a missing time."""
    return [
        {"method": "esc", "occl": False, "success": True, "time": 2.0},
        {"method": "esc", "occl": False, "success": False, "time": None},
        {"method": "esc", "occl": True, "success": True, "time": 4.0},
        {"method": "passive", "occl": False, "success": False, "time": None},
        {"method": "esc", "occl": False, "success": True, "time": 5.0},
        {"method": "passive", "occl": False, "success": True, "time": 0.0},
    ]


def test_mean_ignoring_none():
    assert mean_ignoring_none([1.0, None, 2.0, 6]) == pytest.approx(3.0)
    assert mean_ignoring_none([None, None]) is None
    assert mean_ignoring_none([]) is None


def test_percent_true():
    assert percent_true([True, False, None, True, True]) == pytest.approx(75.0)
    assert percent_true([None]) is None


@pytest.mark.parametrize("fn, values, match", [
    (mean_ignoring_none, [1.0, float("nan")], "NaN"),
    (mean_ignoring_none, [1.0, "2"], "non-number value='2'"),
    (mean_ignoring_none, [True], "non-number value=True"),
    (percent_true, [True, 1], "non-bool value=1"),
])
def test_helpers_refuse_bad_values(fn, values, match):
    with pytest.raises(ValueError, match=match):
        fn(values)


def test_summarize_groups_in_first_appearance_order():
    rows = summarize(_records(), group_by=["method", "occl"],
                     metrics={"success_pct": percent_of("success"), "time_s": mean_of("time")})
    assert [(r["method"], r["occl"], r["n"]) for r in rows] == [
        ("esc", False, 3), ("esc", True, 1), ("passive", False, 2)]
    assert rows[0]["success_pct"] == pytest.approx(200.0 / 3.0)
    assert rows[0]["time_s"] == pytest.approx(3.5)  # the None time is left out
    assert rows[1]["success_pct"] == pytest.approx(100.0)
    assert rows[2]["time_s"] == pytest.approx(0.0)


def test_summarize_without_groups_and_custom_metric():
    rows = summarize(_records(), group_by=[], metrics={"max_time": lambda rs: max(
        r["time"] for r in rs if r["time"] is not None)}, count_key="runs")
    assert rows == [{"runs": 6, "max_time": 5.0}]


def test_summarize_groups_list_values():
    records = [{"center": [0.5, 0.0], "ok": True}, {"center": [0.5, 0.0], "ok": False}]
    rows = summarize(records, group_by=["center"], metrics={"ok": percent_of("ok")})
    assert rows == [{"center": [0.5, 0.0], "n": 2, "ok": 50.0}]


def test_summarize_errors():
    with pytest.raises(ValueError, match=r"record 1 has no group keys \['occl'\]"):
        summarize([{"occl": True}, {"x": 1}], group_by=["occl"], metrics={})
    with pytest.raises(ValueError, match="clash"):
        summarize([], group_by=["n"], metrics={})
    with pytest.raises(ValueError, match="clash"):
        summarize([], group_by=["occl"], metrics={"occl": percent_of("occl")})


def test_markdown_table_exact():
    rows = [
        {"method": "esc", "occl": False, "n": 3, "pct": 200.0 / 3.0, "time": 3.5},
        {"method": "passive", "occl": True, "n": 12, "pct": 50.0, "time": None},
    ]
    table = markdown_table(rows, ["method", "occl", "n", "pct", "time"],
                           headers=["Method", "Occluded", "Runs", "Success %", "Time (s)"],
                           floatfmt={"pct": ".1f", "time": ".2f"})
    assert table == (
        "| Method  | Occluded | Runs | Success % | Time (s) |\n"
        "| ------- | -------- | ---: | --------: | -------: |\n"
        "| esc     | no       |    3 |      66.7 |     3.50 |\n"
        "| passive | yes      |   12 |      50.0 |        – |\n"
    )


def test_markdown_table_defaults_missing_keys_and_pipes():
    table = markdown_table([{"a": "x|y", "b": 0.25}, {"a": "z"}], ["a", "b"], floatfmt=".0%",
                           missing="n/a")
    assert table.splitlines() == [
        "| a    |   b |",
        "| ---- | --: |",
        "| x\\|y | 25% |",
        "| z    | n/a |",
    ]


@pytest.mark.parametrize("kwargs, match", [
    ({"columns": []}, "at least one column"),
    ({"columns": ["a"], "headers": ["A", "B"]}, "2 entries for 1 columns"),
    ({"columns": ["b"], "rows": [{"b": float("inf")}]}, "non-finite value=inf"),
])
def test_markdown_table_errors(kwargs, match):
    kwargs.setdefault("rows", [{"a": 1}])
    with pytest.raises(ValueError, match=match):
        markdown_table(**kwargs)


def test_display_path_is_repository_relative_inside_and_unchanged_outside(tmp_path):
    from av_drake.paths import default_grasp_object_set, display_path

    assert display_path(default_grasp_object_set()) == "models/grasp_objects/objects.yaml"
    outside = tmp_path / "objects.yaml"
    assert display_path(outside) == str(outside)
