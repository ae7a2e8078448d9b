"""examples/viewsphere_search.py: the NN-ESC search wired by hand from the library's systems."""

import pytest

from tests._tools import load_example


@pytest.fixture(scope="module")
def example():
    return load_example("viewsphere_search")


def test_the_hand_wired_search_climbs_the_toy_success_value(example, tmp_path):
    r = example.run(seed=1, duration=30.0, out=tmp_path)
    assert r["start"] < 0.6 and r["best"] > 0.95  # from 0.596 at the start view
    assert r["best_to_best_view_deg"] < 15.0 and r["escape_legs"] == 0
    dot = (tmp_path / "diagram.dot").read_text()
    for name in ("nn_esc", "objective", "viewsphere", "margins", "success_value", "initial_direction"):
        assert name in dot, name
    assert example.run(seed=1, duration=30.0) == r  # deterministic


def test_the_escape_leg_is_wired_in_with_a_stall(example):
    r = example.run(seed=1, duration=30.0, stall_sec=5.0)
    # On this smooth toy the zigzag climb gains less than delta_1 in 5 s: the legs cut it.
    assert r["escape_legs"] >= 1 and r["best"] < example.run(seed=1, duration=30.0)["best"]
    # The leg is the recognition loop's by default; leg_sec (--leg-sec) changes it.
    from av_drake.recognition.loop import LEG_SEC

    escape = example.build(seed=1, stall_sec=5.0).GetSubsystemByName("stall_escape")
    assert escape.params.leg_sec == LEG_SEC
    assert example.build(seed=1, stall_sec=5.0, leg_sec=8.0).GetSubsystemByName("stall_escape").params.leg_sec == 8.0
    assert example.run(seed=1, duration=30.0, stall_sec=5.0, leg_sec=8.0) != r


def test_bad_flags_are_named(example, capsys):
    for flags, name in ((["--duration", "0"], "--duration"), (["--stall-sec", "-1"], "--stall-sec"),
                        (["--leg-sec", "0"], "--leg-sec")):
        with pytest.raises(SystemExit) as e:
            example.main(flags)
        assert e.value.code == 2 and name in capsys.readouterr().err
