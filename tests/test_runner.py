"""Tests of the resumable batch runner (av_drake.batch.runner)."""

import argparse
import hashlib
import concurrent.futures as cf
import fcntl
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from av_drake.batch.runner import (
    BatchInterrupted,
    add_batch_arguments,
    interrupted_message,
    batch_options,
    expand_grid,
    load_results,
    make_run_id,
    run_batch,
    run_seed,
)
from tests import _runner_jobs as jobs_mod


def _lines(path):
    """Parsed lines of a results file, strictly (no tolerance for truncation)."""
    with open(path, encoding="utf-8") as f:
        return [json.loads(line) for line in f]


def _calls(log):
    """How many times each x was run, from the run functions' call log."""
    if not log.exists():
        return Counter()
    return Counter(int(line) for line in log.read_text().split())


def _grid(n, tmp_path, **extra):
    """n jobs x = 0..n-1 that log their calls to tmp_path/calls.log."""
    return expand_grid(x=list(range(n)), log=[str(tmp_path / "calls.log")],
                       **{k: [v] for k, v in extra.items()})


# --- run ids ---------------------------------------------------------------------------

def test_run_id_is_stable_and_key_order_free():
    a = make_run_id({"object": "box", "angle": 60, "occlusion": True})
    b = make_run_id({"occlusion": True, "angle": 60, "object": "box"})
    assert a == b
    # Sorted keys: angle, object, occlusion; then a 10-hex-digit hash.
    assert a.startswith("60_box_True-")
    assert len(a.rsplit("-", 1)[1]) == 10


def test_run_id_changes_with_any_value():
    base = {"object": "box", "angle": 60, "seed": 0}
    ids = {make_run_id(base), make_run_id({**base, "seed": 1}),
           make_run_id({**base, "angle": 60.0}), make_run_id({**base, "object": "mug"})}
    assert len(ids) == 4


def test_run_id_sanitises_readable_part():
    run_id = make_run_id({"path": "/tmp/a b", "cfg": {"k": 1}})
    readable, digest = run_id.rsplit("-", 1)
    # The dict value is hashed but left out of the readable part.
    assert readable == "tmp_a_b"
    assert all(c.isalnum() or c in "._-" for c in run_id)


def test_run_id_rejects_non_json():
    with pytest.raises(ValueError, match="not JSON-serialisable"):
        make_run_id({"x": float("nan")})
    with pytest.raises(ValueError, match="not JSON-serialisable"):
        make_run_id({"x": object()})


# --- expand_grid -----------------------------------------------------------------------

def test_expand_grid_order_and_size():
    grid = expand_grid(object=["box", "mug"], angle=range(0, 360, 120), occlusion=[False])
    assert len(grid) == 6
    assert grid[0] == {"object": "box", "angle": 0, "occlusion": False}
    assert grid[1] == {"object": "box", "angle": 120, "occlusion": False}
    assert grid[3] == {"object": "mug", "angle": 0, "occlusion": False}
    assert list(grid[0]) == ["object", "angle", "occlusion"]


@pytest.mark.parametrize("axes, match", [
    ({}, "at least one axis"),
    ({"object": "box"}, "axis 'object' must be a list"),  # a string is not an axis
    ({"seed": 3}, "axis 'seed' must be a list"),
    ({"seed": []}, "axis 'seed' is empty"),
])
def test_expand_grid_bad_axes(axes, match):
    with pytest.raises(ValueError, match=match):
        expand_grid(**axes)


# --- running ---------------------------------------------------------------------------

def test_all_jobs_run_once_in_job_order(tmp_path):
    path = tmp_path / "out" / "results.jsonl"
    jobs = _grid(5, tmp_path)
    results = run_batch(jobs_mod.square, jobs, path, progress=False)
    assert [r["x"] for r in results] == [0, 1, 2, 3, 4]
    assert [r["y"] for r in results] == [0, 1, 4, 9, 16]
    assert all(r["error"] is None and r["wall_time_s"] >= 0 for r in results)
    assert [r["run_id"] for r in results] == [make_run_id(j) for j in jobs]
    assert _calls(tmp_path / "calls.log") == Counter(range(5))
    assert _lines(path) == results
    # Rerun: nothing executes again, the same records come back.
    again = run_batch(jobs_mod.square, jobs, path, progress=False)
    assert again == results
    assert _calls(tmp_path / "calls.log") == Counter(range(5))
    assert len(_lines(path)) == 5


def test_explicit_run_id_is_used(tmp_path):
    jobs = [{"run_id": "first", "x": 2}, {"run_id": "second", "x": 3}]
    results = run_batch(jobs_mod.square, jobs, tmp_path / "r.jsonl", progress=False)
    assert [(r["run_id"], r["y"]) for r in results] == [("first", 4), ("second", 9)]


def test_interrupted_batch_resumes_each_run_exactly_once(tmp_path):
    path = tmp_path / "results.jsonl"
    jobs = _grid(6, tmp_path, stop_at=3)
    with pytest.raises(KeyboardInterrupt):
        run_batch(jobs_mod.interrupt_at, jobs, path, progress=False)
    assert [r["x"] for r in _lines(path)] == [0, 1, 2]
    results = run_batch(jobs_mod.square, jobs, path, progress=False)
    assert [r["y"] for r in results] == [x * x for x in range(6)]
    assert _calls(tmp_path / "calls.log") == Counter(range(6))
    assert Counter(r["run_id"] for r in _lines(path)) == Counter(r["run_id"] for r in results)


def test_half_batch_then_full_batch(tmp_path):
    path = tmp_path / "results.jsonl"
    jobs = _grid(6, tmp_path)
    run_batch(jobs_mod.square, jobs[::2], path, progress=False)
    results = run_batch(jobs_mod.square, jobs, path, progress=False)
    assert [r["x"] for r in results] == list(range(6))
    assert _calls(tmp_path / "calls.log") == Counter(range(6))
    assert len(_lines(path)) == 6


def test_finished_run_rejected_by_still_valid_is_rerun(tmp_path):
    # e.g. a run whose output file beside the results was lost
    path = tmp_path / "results.jsonl"
    jobs = _grid(4, tmp_path)
    run_batch(jobs_mod.square, jobs, path, progress=False)
    results = run_batch(jobs_mod.square, jobs, path, progress=False, still_valid=lambda line: line["x"] != 2)
    assert [r["y"] for r in results] == [0, 1, 4, 9]
    assert _calls(tmp_path / "calls.log") == Counter({0: 1, 1: 1, 2: 2, 3: 1})
    assert len(_lines(path)) == 5  # the rerun's line appended, the old one kept


def test_relocated_inputs_resume_only_the_same_job(tmp_path):
    # The same jobs with an input at another path (another clone): finished, not rerun.
    path = tmp_path / "results.jsonl"
    run_batch(jobs_mod.square, _grid(4, tmp_path, where="/clone_a/set.yaml"), path, progress=False)
    moved = _grid(5, tmp_path, where="/clone_b/set.yaml")
    results = run_batch(jobs_mod.square, moved, path, progress=False, relocatable=("where",))
    assert [r["y"] for r in results] == [0, 1, 4, 9, 16]
    assert [r["where"] for r in results] == ["/clone_a/set.yaml"] * 4 + ["/clone_b/set.yaml"]
    assert _calls(tmp_path / "calls.log") == Counter(range(5))  # only x = 4 ran again
    assert len(_lines(path)) == 5
    # Any other parameter differing is another job; without ``relocatable`` the path names it.
    other = _grid(2, tmp_path, where="/clone_c/set.yaml", size=2)
    run_batch(jobs_mod.square, other, path, progress=False, relocatable=("where",))
    run_batch(jobs_mod.square, _grid(1, tmp_path, where="/clone_d/set.yaml"), path, progress=False)
    assert _calls(tmp_path / "calls.log") == Counter({0: 3, 1: 2, 2: 1, 3: 1, 4: 1})


def test_truncated_last_line_is_cut_and_rerun(tmp_path):
    path = tmp_path / "results.jsonl"
    jobs = _grid(4, tmp_path)
    run_batch(jobs_mod.square, jobs[:2], path, progress=False)
    with open(path, "a", encoding="utf-8") as f:
        f.write('{"run_id": "' + make_run_id(jobs[2]) + '", "x": 2, "y"')  # crash mid-line
    with pytest.warns(UserWarning, match="truncated last line"):
        assert len(load_results(path)) == 2
    with pytest.warns(UserWarning, match="truncated last line"):
        results = run_batch(jobs_mod.square, jobs, path, progress=False)
    assert [r["y"] for r in results] == [0, 1, 4, 9]
    lines = _lines(path)  # strict parse: the fragment is gone
    assert sorted(r["x"] for r in lines) == [0, 1, 2, 3]
    assert _calls(tmp_path / "calls.log") == Counter(range(4))


def test_complete_last_line_without_newline_is_kept(tmp_path):
    path = tmp_path / "results.jsonl"
    jobs = _grid(2, tmp_path)
    run_batch(jobs_mod.square, jobs[:1], path, progress=False)
    path.write_bytes(path.read_bytes().rstrip(b"\n"))
    run_batch(jobs_mod.square, jobs, path, progress=False)
    assert [r["x"] for r in _lines(path)] == [0, 1]
    assert _calls(tmp_path / "calls.log") == Counter([0, 1])


def test_corrupt_middle_line_is_refused(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_text('{"run_id": "a", "error": null}\nnot json\n{"run_id": "b"}\n')
    with pytest.raises(ValueError, match="results.jsonl:2: invalid results line"):
        load_results(path)
    with pytest.raises(ValueError, match="invalid results line"):
        run_batch(jobs_mod.square, [{"x": 1}], path, progress=False)


def test_missing_results_file_reads_empty(tmp_path):
    assert load_results(tmp_path / "none.jsonl") == []


def test_failures_recorded_batch_continues_and_retried(tmp_path):
    path = tmp_path / "results.jsonl"
    marker = tmp_path / "fail"
    marker.touch()
    jobs = _grid(4, tmp_path, marker=str(marker))
    results = run_batch(jobs_mod.fail_while_marker, jobs, path, progress=False)
    assert [r["error"] for r in results] == [None, "ValueError: odd x=1", None,
                                             "ValueError: odd x=3"]
    assert "y" not in results[1] and "odd x=1" in results[1]["traceback"]
    assert results[1]["x"] == 1 and results[1]["wall_time_s"] >= 0
    # Rerun with the cause fixed: only the two failed runs execute again.
    marker.unlink()
    results = run_batch(jobs_mod.fail_while_marker, jobs, path, progress=False)
    assert [r["y"] for r in results] == [0, 1, 4, 9]
    assert all(r["error"] is None for r in results)
    assert _calls(tmp_path / "calls.log") == Counter({0: 1, 1: 2, 2: 1, 3: 2})
    # The log keeps the failed attempts; a third run executes nothing.
    assert len(_lines(path)) == 6
    run_batch(jobs_mod.fail_while_marker, jobs, path, progress=False)
    assert len(_lines(path)) == 6


@pytest.mark.parametrize("run_fn, match", [
    (jobs_mod.returns_nan, "ValueError: Out of range float"),  # NaN never reaches the file
    (jobs_mod.returns_list, "TypeError: run function returned list, expected a dict"),
    (jobs_mod.contradicts_params, r"ValueError: run result keys \['x'\] contradict the job"),
])
def test_bad_results_become_failed_runs(tmp_path, run_fn, match):
    (result,) = run_batch(run_fn, [{"x": 1}], tmp_path / "r.jsonl", progress=False)
    assert re.match(match, result["error"])
    assert "y" not in result and result["x"] == 1  # failed lines keep only the params


def test_result_may_repeat_params_with_same_values(tmp_path):
    (result,) = run_batch(jobs_mod.echoes_params, [{"x": 1}], tmp_path / "r.jsonl",
                          progress=False)
    assert result["error"] is None and result["x"] == 1 and result["y"] == 1


def test_finished_line_with_other_params_is_refused(tmp_path):
    path = tmp_path / "r.jsonl"
    run_batch(jobs_mod.square, [{"run_id": "r1", "x": 2}], path, progress=False)
    with pytest.raises(ValueError, match=r"run_id='r1' was finished with other values of \['x'\]"):
        run_batch(jobs_mod.square, [{"run_id": "r1", "x": 3}], path, progress=False)


@pytest.mark.parametrize("jobs, kwargs, match", [
    ([{"x": 1}, {"x": 1}], {}, "same run_id"),
    ([{"x": 1, "error": 0}], {}, r"reserved keys \['error'\]"),
    ([{"x": float("inf")}], {}, "not JSON-serialisable"),
    ([{"run_id": "", "x": 1}], {}, "invalid run_id=''"),
    (["x=1"], {}, "job 0 must be a dict"),
    ([{"x": 1}], {"workers": 0}, "workers=0"),
    ([{"x": 1}], {"executor": "pool", }, "must be a concurrent.futures.Executor"),
    ([{"x": 1}], {"executor": cf.ThreadPoolExecutor(1), "dask_scheduler": "tcp://x:1"},
     "not both"),
])
def test_bad_arguments_raise_before_running(tmp_path, jobs, kwargs, match):
    path = tmp_path / "r.jsonl"
    with pytest.raises(ValueError, match=match):
        run_batch(jobs_mod.square, jobs, path, progress=False, **kwargs)
    assert not path.exists() or path.read_text() == ""


def test_unpicklable_run_fn_refused_for_process_pool(tmp_path):
    with pytest.raises(ValueError, match="cannot be sent to worker processes"):
        run_batch(lambda p: {}, [{"x": 1}], tmp_path / "r.jsonl", workers=2, progress=False)


def test_locked_results_file_is_refused(tmp_path):
    path = tmp_path / "r.jsonl"
    with open(path, "a") as holder:
        fcntl.flock(holder.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(RuntimeError, match="in use by another batch"):
            run_batch(jobs_mod.square, [{"x": 1}], path, progress=False)


def test_progress_bar_reports_skipped_and_new_runs(tmp_path, capsys):
    path = tmp_path / "r.jsonl"
    jobs = _grid(3, tmp_path)
    run_batch(jobs_mod.square, jobs[:1], path, progress=False)
    run_batch(jobs_mod.square, jobs, path, progress=True)
    err = capsys.readouterr().err
    assert "1/3" in err and "3/3" in err


# --- executors -------------------------------------------------------------------------

def test_process_pool_two_workers(tmp_path):
    path = tmp_path / "r.jsonl"
    jobs = _grid(6, tmp_path)
    results = run_batch(jobs_mod.square, jobs, path, workers=2, progress=False)
    assert [r["y"] for r in results] == [x * x for x in range(6)]
    assert os.getpid() not in {r["pid"] for r in results}
    assert _calls(tmp_path / "calls.log") == Counter(range(6))
    assert sorted(r["x"] for r in _lines(path)) == list(range(6))


def test_process_pool_workers_run_native_libraries_single_threaded(tmp_path, monkeypatch):
    from av_drake.batch.runner import WORKER_THREAD_VARIABLES

    for var in WORKER_THREAD_VARIABLES:
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")  # the caller's own setting is kept
    results = run_batch(jobs_mod.thread_env, _grid(2, tmp_path), tmp_path / "r.jsonl", workers=2, progress=False)
    expected = {var: "1" for var in WORKER_THREAD_VARIABLES} | {"OMP_NUM_THREADS": "3"}
    assert all(r["env"] == expected for r in results)


def test_process_pool_interrupt_leaves_valid_file(tmp_path):
    path = tmp_path / "r.jsonl"
    jobs = _grid(4, tmp_path, stop_at=2)
    with pytest.raises(KeyboardInterrupt):
        run_batch(jobs_mod.interrupt_at, jobs, path, workers=2, progress=False)
    done = {r["x"] for r in _lines(path)}
    assert 2 not in done and all(r["error"] is None for r in _lines(path))
    results = run_batch(jobs_mod.square, jobs, path, progress=False)
    assert [r["y"] for r in results] == [0, 1, 4, 9]
    assert Counter(r["x"] for r in _lines(path)) == Counter(range(4))


def test_dead_worker_fails_its_run_and_the_batch_goes_on(tmp_path):
    # Two workers: the crash takes at most the one run beside it; the rest finish.
    path = tmp_path / "r.jsonl"
    jobs = _grid(6, tmp_path, stop_at=1)
    results = run_batch(jobs_mod.crash_at, jobs, path, workers=2, progress=False)
    assert results[1]["error"].startswith("RuntimeError: the worker process died")
    failed = [r["x"] for r in results if r["error"] is not None]
    assert 1 in failed and len(failed) <= 2
    assert all(r["y"] == r["x"] ** 2 for r in results if r["error"] is None)
    assert Counter(r["x"] for r in _lines(path)) == Counter(range(6))
    results = run_batch(jobs_mod.square, jobs, path, progress=False)
    assert [r["y"] for r in results] == [0, 1, 4, 9, 16, 25]
    assert Counter(r["x"] for r in _lines(path) if r["error"] is None) == Counter(range(6))


def test_unreachable_dask_scheduler_is_named_quickly(tmp_path):
    pytest.importorskip("distributed")
    start = time.monotonic()
    with pytest.raises(ValueError, match=r"--dask-scheduler tcp://127\.0\.0\.1:1: cannot reach"):
        run_batch(jobs_mod.square, _grid(1, tmp_path), tmp_path / "r.jsonl",
                  dask_scheduler="tcp://127.0.0.1:1", progress=False)
    assert time.monotonic() - start < 20.0


def test_given_executor_is_used_and_left_open(tmp_path):
    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        results = run_batch(jobs_mod.square, _grid(3, tmp_path), tmp_path / "r.jsonl",
                            executor=pool, progress=False)
        assert pool.submit(sum, [1, 2]).result() == 3
    assert [r["y"] for r in results] == [0, 1, 4]


@pytest.mark.parametrize("processes", [False, True])  # worker threads; a worker process
def test_dask_local_cluster(tmp_path, processes):
    distributed = pytest.importorskip("distributed")
    path = tmp_path / "r.jsonl"
    jobs = _grid(4, tmp_path)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=processes,
                                  protocol="tcp://", host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        results = run_batch(jobs_mod.square, jobs[:3], path,
                            dask_scheduler=cluster.scheduler_address, progress=False)
        assert [r["y"] for r in results] == [0, 1, 4]
        results = run_batch(jobs_mod.square, jobs, path,
                            dask_scheduler=cluster.scheduler_address, progress=False)
    assert [r["y"] for r in results] == [0, 1, 4, 9]
    assert all("Dask" in r["thread"] for r in results)
    assert (os.getpid() in {r["pid"] for r in results}) is not processes
    assert _calls(tmp_path / "calls.log") == Counter(range(4))


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_stops_process_pool_promptly(tmp_path, signum):
    # A real SIGINT (or SIGTERM, as `kill` sends) to the parent while both workers sit in
    # long runs: the batch must stop them instead of waiting or orphaning them, and keep
    # the one finished line.
    path = tmp_path / "r.jsonl"
    sleep = [0.0, 60.0, 60.0]
    proc = subprocess.Popen(
        [sys.executable, "-m", "tests._runner_jobs", str(path), "3", json.dumps(sleep)],
        cwd=Path(__file__).parent.parent, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + 30.0
        while not (path.exists() and path.read_text().count("\n") >= 1):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "first run never finished"
            time.sleep(0.05)
        proc.send_signal(signum)
        # Well under the 60 s the runs would take, with room for a loaded machine.
        returncode = proc.wait(timeout=40.0)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert returncode == 128 + signum  # 130 for SIGINT, 143 for SIGTERM
    err = proc.stderr.read()
    assert "1 of 3 runs done" in err and "resume with:" in err
    assert "Traceback" not in err
    assert [r["x"] for r in _lines(path)] == [0]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_in_process_says_how_far_it_got(tmp_path, signum, sigint_raises):
    path = tmp_path / "r.jsonl"
    jobs = [dict(job, signal=int(signum)) for job in _grid(4, tmp_path, stop_at=2)]
    with pytest.raises(BatchInterrupted) as info:
        run_batch(jobs_mod.signal_self_at, jobs, path, progress=False)
    assert info.value.signum == signum and info.value.exit_code == 128 + signum
    assert (info.value.done, info.value.total) == (2, 4)
    message = interrupted_message(info.value, "av-drake experiments x --out d")
    assert f"2 of 4 runs done, kept in {path}" in message
    assert message.endswith("resume with: av-drake experiments x --out d")
    assert [r["x"] for r in _lines(path)] == [0, 1]


# --- CLI flags -------------------------------------------------------------------------

def _parse(argv):
    parser = argparse.ArgumentParser()
    add_batch_arguments(parser)
    return parser.parse_args(argv)


def test_batch_flags_map_to_run_batch_options(tmp_path):
    assert batch_options(_parse([])) == {"workers": 1, "dask_scheduler": None,
                                         "progress": True}
    options = batch_options(_parse(["--workers", "2", "--no-progress"]))
    assert options == {"workers": 2, "dask_scheduler": None, "progress": False}
    results = run_batch(jobs_mod.square, _grid(2, tmp_path), tmp_path / "r.jsonl", **options)
    assert [r["y"] for r in results] == [0, 1]
    assert batch_options(_parse(["--dask-scheduler", "tcp://127.0.0.1:1"]))[
        "dask_scheduler"] == "tcp://127.0.0.1:1"


@pytest.mark.parametrize("argv, match", [
    (["--workers", "0"], "--workers must be at least 1, got 0"),
    (["--workers", "2", "--dask-scheduler", "tcp://h:1"], "drop --workers"),
])
def test_batch_flags_errors(argv, match):
    with pytest.raises(ValueError, match=match):
        batch_options(_parse(argv))


# --- seeds from the run's own parameters -------------------------------------------------

def test_run_seed_is_a_stable_function_of_the_condition():
    a = run_seed(0, {"object": "box", "angle": 60.0})
    assert a == run_seed(0, {"angle": 60.0, "object": "box"})  # key order does not matter
    assert 0 <= a < 2 ** 31
    assert a != run_seed(1, {"object": "box", "angle": 60.0})  # the base seed does
    assert a != run_seed(0, {"object": "mug", "angle": 60.0})
    # Fixed by the SHA-256 of the canonical JSON, not by this interpreter's hash():
    digest = hashlib.sha256(b'{"base_seed":0,"object":"box"}').digest()
    assert run_seed(0, {"object": "box"}) == int.from_bytes(digest[:4], "big") >> 1
    with pytest.raises(ValueError, match="base_seed must be an int"):
        run_seed(1.5, {})


def test_job_seeds_do_not_depend_on_workers(tmp_path):
    jobs = [{"x": x, "seed": run_seed(3, {"x": x})} for x in range(4)]
    one = run_batch(jobs_mod.seeded_draw, jobs, tmp_path / "a.jsonl", progress=False)
    two = run_batch(jobs_mod.seeded_draw, jobs[::-1], tmp_path / "b.jsonl", workers=2, progress=False)
    assert {r["x"]: r["draw"] for r in one} == {r["x"]: r["draw"] for r in two}


def test_killing_the_pool_silences_the_abandoned_executors_log():
    """After an interrupt the abandoned loky executor may log its manager thread's failure
    (the interpreter exiting) as a traceback; kill() turns that logger off first."""
    import logging

    from av_drake.batch import runner

    pool = runner._LokyPool(2)
    logger = logging.getLogger("concurrent.futures")
    try:
        pool._live()
        pool.kill()
        assert logger.disabled and pool._executor is None
    finally:
        logger.disabled = False
