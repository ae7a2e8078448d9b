"""examples/station_demo.py: --objects FILE and --object NAME override the scenario's object set and object."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DISTINCT = ROOT / "models" / "distinct_objects" / "objects.yaml"


@pytest.fixture(scope="module")
def demo():
    from tests._tools import load_example

    return load_example("station_demo")


def _names(path):
    from av_drake.station import load_object_set

    return [s.name for s in load_object_set(path)]


def test_objects_and_object_override_the_scenario(demo, tmp_path):
    names = _names(DISTINCT)
    scenario_file = tmp_path / "scenario.yaml"
    scenario_file.write_text("object: tea_box\nplatform_angle_deg: 30\n")  # of the built-in set
    parse = demo.make_parser().parse_args
    s = demo.demo_scenario(parse(["--objects", str(DISTINCT)]))
    assert Path(s.object_set) == DISTINCT.resolve() and s.object == ""  # the set's first
    s = demo.demo_scenario(parse(["--scenario", str(scenario_file), "--objects", str(DISTINCT),
                                  "--object", names[1]]))
    assert (Path(s.object_set), s.object, s.platform_angle_deg) == (DISTINCT.resolve(), names[1], 30.0)
    assert demo.demo_scenario(parse(["--scenario", str(scenario_file)])).object == "tea_box"


@pytest.mark.parametrize("argv, message", [
    (["--objects", "/nonexistent/set.yaml"], "--objects /nonexistent/set.yaml: no such object-set file"),
    (["--objects", str(DISTINCT), "--object", "no_such_object"], "no_such_object"),
    (["--duration", "0"], "--duration"),
])
def test_bad_options_are_named_before_anything_runs(demo, tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as e:
        demo.main(argv + ["--out", str(tmp_path / "out")])
    assert e.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_short_sweep_shows_an_object_of_the_given_set(demo, tmp_path, capsys):
    names = _names(DISTINCT)
    assert demo.main(["--objects", str(DISTINCT), "--object", names[2], "--duration", "0.5",
                      "--out", str(tmp_path / "out")]) == 0
    assert f"object {names[2]!r}" in capsys.readouterr().out
    assert len(list((tmp_path / "out").glob("camera_*.png"))) == 4 and (tmp_path / "out" / "diagram.dot").is_file()


def test_errors_in_the_run_and_ctrl_c_end_with_a_message_not_a_traceback(demo, tmp_path, capsys, monkeypatch):
    # A scenario error found only when the station is built (an occluder inside the object with
    # min_gap_m: null) was a traceback; Ctrl-C too. Both now end as `av-drake` commands do.
    scenario_file = tmp_path / "inside.yaml"
    scenario_file.write_text("occluder: {enabled: true, xyz: [0.0, 0.0, 0.1], min_gap_m: null}\n")
    with pytest.raises(SystemExit) as e:
        demo.main(["--scenario", str(scenario_file), "--duration", "0.2", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "error: " in err and "overlaps the object" in err and "Traceback" not in err

    def interrupted(**_):
        raise KeyboardInterrupt
    monkeypatch.setattr(demo, "run", interrupted)
    with pytest.raises(SystemExit) as e:
        demo.main(["--duration", "0.2", "--out", str(tmp_path / "again")])
    assert e.value.code == 130 and "interrupted" in capsys.readouterr().err
