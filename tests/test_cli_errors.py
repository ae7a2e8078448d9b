"""Bad command-line input ends in one clear line naming the bad thing, not a traceback."""

import pytest

from av_drake.cli import main

UNWRITABLE = "/proc/av_drake_cannot_be_here/run"


@pytest.mark.parametrize("argv", [
    ["grasp", "--out", UNWRITABLE],
    ["experiments", "grasping", "--out", UNWRITABLE, "--only", "box"],
    ["recognize", "--out", UNWRITABLE, "--model", "/nonexistent-model"],
    ["experiments", "recognition", "--out", UNWRITABLE, "--only", "tea_box"],
])
def test_out_folder_that_cannot_be_created_is_named(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert f"--out {UNWRITABLE}: cannot create the folder" in err
    assert "Traceback" not in err


def test_unreachable_dask_scheduler_is_named(tmp_path, capsys):
    pytest.importorskip("distributed")
    with pytest.raises(SystemExit) as exit_info:
        main(["experiments", "grasping", "--out", str(tmp_path), "--only", "box", "--orientations", "0",
              "--initial-poses", "0", "--no-progress", "--dask-scheduler", "tcp://127.0.0.1:1"])
    assert exit_info.value.code == 2
    assert "--dask-scheduler tcp://127.0.0.1:1: cannot reach" in capsys.readouterr().err


@pytest.mark.parametrize("argv, match", [
    (["experiments", "grasping", "--out", "x", "--methods", "gradient"], "unknown method"),
    (["experiments", "recognition", "--out", "x", "--duration", "0"], "duration_sec must be positive"),
    (["grasp", "--optimizer", "gradient"], "unknown optimizer 'gradient'"),
])
def test_bad_options_are_named_before_anything_runs(argv, match, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit):
        main(argv)
    assert match in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "runs").exists()
