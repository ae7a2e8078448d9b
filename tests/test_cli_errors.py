"""Bad command-line input ends in one clear line naming the bad thing, not a traceback."""

import pytest

from av_drake.cli import main

UNWRITABLE = "/proc/av_drake_cannot_be_here/run"


@pytest.mark.parametrize("argv", [
    ["grasp", "--out", UNWRITABLE],
    ["experiments", "grasping", "--out", UNWRITABLE, "--only", "box"],
    ["recognize", "--out", UNWRITABLE],
    ["experiments", "recognition", "--out", UNWRITABLE, "--only", "tea_box"],
    ["calibrate-hand-eye", "--out", UNWRITABLE],
    ["experiments", "scanning", "--out", UNWRITABLE],
    ["experiments", "learning", "--out", UNWRITABLE, "--only", "tea_box", "cereal_box"],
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
    (["experiments", "recognition", "--out", "x", "--duration", "0"], "argument --duration: must be a positive number, got 0"),
    (["grasp", "--optimizer", "gradient"], "unknown optimizer 'gradient'"),
    (["experiments", "recognition", "--out", "x", "--encoding", "fuzzy"], "--encoding must be one of"),
    (["recognize", "--out", "x", "--blur-sigma", "-1"], "--blur-sigma must be finite and >= 0"),
    (["experiments", "recognition", "--out", "x", "--vocabulary-size", "1"], "--vocabulary-size must be an int >= 2"),
    (["recognize", "--out", "x", "--augment", "blur"], "--augment must be distinct names"),
    (["train-recognizer", "--out", "x", "--recognizer", "gabor", "--augment", "erase"], "bof recognizer only"),
])
def test_bad_options_are_named_before_anything_runs(argv, match, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit):
        main(argv)
    assert match in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "runs").exists()


@pytest.mark.parametrize("signum", [2, 15])  # SIGINT, SIGTERM
def test_interrupted_protocol_exits_with_the_signal_status_and_the_resume_command(tmp_path, capsys,
                                                                                  monkeypatch, signum,
                                                                                  sigint_raises):
    from av_drake.batch.runner import run_batch
    from av_drake.grasping import cli as grasping_cli
    from tests import _runner_jobs as jobs_mod

    def fake_protocol(out_dir, **kw):
        jobs = [{"x": x, "stop_at": 1, "signal": signum} for x in range(3)]
        return run_batch(jobs_mod.signal_self_at, jobs, out_dir / "results.jsonl", progress=False)

    monkeypatch.setattr(grasping_cli, "run_grasp_protocol", fake_protocol)
    argv = ["experiments", "grasping", "--out", str(tmp_path), "--only", "box", "--no-progress"]
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 128 + signum
    err = capsys.readouterr().err
    assert "1 of 3 runs done" in err and "Traceback" not in err
    assert f"resume with: av-drake experiments grasping --out {tmp_path} --only box --no-progress" in err


def test_a_run_interrupted_before_writing_leaves_no_empty_out(tmp_path, capsys, monkeypatch):
    from av_drake.recognition import cli as recognition_cli

    def interrupted(*args, **kwargs):  # Ctrl-C while the recognizer of a new set trains
        raise KeyboardInterrupt

    monkeypatch.setattr(recognition_cli, "ensure_recognizer", interrupted)
    with pytest.raises(SystemExit) as exit_info:
        main(["recognize", "--out", str(tmp_path / "run" / "one"), "--no-progress"])
    assert exit_info.value.code == 130
    assert "interrupted" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("argv", [
    ["calibrate-hand-eye"], ["experiments", "scanning"], ["experiments", "learning"],
])
def test_out_that_is_a_file_is_named(argv, tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("")
    with pytest.raises(SystemExit) as exit_info:
        main(argv + ["--out", str(afile)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert f"--out {afile}: cannot create the folder" in err and "Traceback" not in err


@pytest.mark.parametrize("flag", ["--rate", "--scan-sec"])
@pytest.mark.parametrize("value", ["inf", "nan", "0"])
def test_learning_rate_and_scan_time_must_be_finite_and_positive(flag, value, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["experiments", "learning", "--out", str(tmp_path / "out"), flag, value])
    assert exit_info.value.code == 2
    assert "--rate must be in (0, 60] Hz and --scan-sec finite and positive" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # refused before anything was made


@pytest.mark.parametrize("argv, match", [
    (["--blur-sigma", "-1"], "--blur-sigma must be a finite number >= 0"),
    (["--blur-sigma", "nan"], "--blur-sigma must be a finite number >= 0"),
    (["--width", "3"], "--width must be in [16, 4096] px"),
])
def test_learning_options_are_named_by_their_flags(argv, match, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["experiments", "learning", "--out", str(tmp_path / "out")] + argv)
    assert exit_info.value.code == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv", [["grasp"], ["experiments", "learning"], ["experiments", "grasping"]])
def test_objects_that_is_a_folder_is_named(argv, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv + ["--out", str(tmp_path / "out"), "--objects", str(tmp_path)])
    assert exit_info.value.code == 2
    assert f"--objects {tmp_path}: a folder, not an object-set file" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [
    ["recognize", "--out", ""],
    ["grasp", "--out", ""],
    ["train-recognizer", "--out", ""],
    ["experiments", "recognition", "--out", ""],
    ["experiments", "grasping", "--out", " "],
])
def test_an_empty_out_folder_is_refused(argv, capsys):
    """Path("") is the working directory: a run's files would land among the user's."""
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert "argument --out: must name a folder" in capsys.readouterr().err


def test_train_recognizer_names_a_negative_seed(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["train-recognizer", "--out", str(tmp_path / "m"), "--seed", "-3"])
    assert "--seed must be a non-negative int, got -3" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()
    for flag in ("--width", "--height"):  # by the flag, not an internal field (working_width)
        with pytest.raises(SystemExit):
            main(["train-recognizer", "--out", str(tmp_path / "m"), flag, "5"])
        assert f"{flag} must be at least 8 pixels, got 5" in capsys.readouterr().err


def test_check_objects_names_a_folder(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["check-objects", str(tmp_path)])
    assert "a folder, not an object-set file" in capsys.readouterr().err


def test_a_single_run_interrupted_midway_leaves_no_folder_with_only_its_diagram(tmp_path, capsys, monkeypatch):
    """Ctrl-C during the simulation of `av-drake grasp`: the diagram files written before it
    are removed with the folder; a folder that held an earlier run keeps its files."""
    from av_drake.grasping import run as grasping_run

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(grasping_run, "simulate_grasping", interrupted)
    out = tmp_path / "runs" / "grasp"
    with pytest.raises(SystemExit) as exit_info:
        main(["grasp", "--object", "box", "--out", str(out)])
    assert exit_info.value.code == 130 and "interrupted" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()
    earlier = tmp_path / "earlier"
    earlier.mkdir()
    (earlier / "summary.json").write_text("{}")
    with pytest.raises(SystemExit):
        main(["grasp", "--object", "box", "--out", str(earlier)])
    assert (earlier / "diagram.dot").is_file() and (earlier / "summary.json").is_file()
