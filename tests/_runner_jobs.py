"""Top-level run functions for tests/test_runner.py, importable by worker processes."""

import os
import threading
from pathlib import Path

import numpy as np


def _log_call(params):
    """Append the job's x to the file named by params["log"], one line per call."""
    if "log" in params:
        with open(params["log"], "a", encoding="utf-8") as f:
            f.write(f"{params['x']}\n")


def square(params):
    """Successful run: x squared (a numpy scalar, to exercise conversion), pid and thread."""
    _log_call(params)
    return {"y": np.int64(params["x"]) ** 2, "pid": os.getpid(),
            "thread": threading.current_thread().name}


def interrupt_at(params):
    """Like square, but a Ctrl-C arrives during the run whose x equals params["stop_at"]."""
    if params["x"] == params["stop_at"]:
        raise KeyboardInterrupt
    return square(params)


def fail_while_marker(params):
    """Fails for odd x while the file params["marker"] exists, else like square."""
    if params["x"] % 2 and Path(params["marker"]).exists():
        _log_call(params)
        raise ValueError(f"odd x={params['x']}")
    return square(params)


def seeded_draw(params):
    """A random number drawn from the job's seed (the draw a run's initial direction is)."""
    return {"draw": float(np.random.default_rng(params["seed"]).uniform())}


def returns_nan(params):
    """A run whose result cannot be written as strict JSON."""
    return {"y": float("nan")}


def returns_list(params):
    """A run that breaks the contract by returning a list."""
    return [params["x"]]


def contradicts_params(params):
    """A run whose result changes a job parameter."""
    return {"x": params["x"] + 1}


def echoes_params(params):
    """A run that repeats its parameters with the same values, as a summary.json does."""
    return {**params, "y": 1}


def crash_at(params):
    """Kills its worker process, as a segfault in native code would, when x == stop_at."""
    if params["x"] == params["stop_at"]:
        os._exit(3)
    return square(params)


def sleepy(params):
    """Like square after sleeping params["sleep"][x] seconds (x indexes the list)."""
    import time

    time.sleep(params["sleep"][params["x"]])
    return square(params)


def main(results_path, n, sleep):
    """Run a batch of ``sleepy`` jobs on 2 worker processes (for the SIGINT test).

    Ends as ``av-drake`` does on an interrupt: the message on stderr and status 128 + signal.
    """
    import sys

    from av_drake.batch.runner import BatchInterrupted, expand_grid, interrupted_message, run_batch

    jobs = expand_grid(x=list(range(n)), sleep=[sleep])
    try:
        run_batch(sleepy, jobs, results_path, workers=2, progress=False)
    except BatchInterrupted as e:
        print(interrupted_message(e, "python -m tests._runner_jobs ..."), file=sys.stderr)
        sys.exit(e.exit_code)


def signal_self_at(params):
    """Like square, but sends this process params["signal"] during the run x == stop_at."""
    import time

    if params["x"] == params["stop_at"]:
        os.kill(os.getpid(), params["signal"])
        time.sleep(5.0)  # the signal interrupts this
    return square(params)


def thread_env(params):
    """The worker's thread-count variables."""
    from av_drake.batch.runner import WORKER_THREAD_VARIABLES

    return {"env": {var: os.environ.get(var) for var in WORKER_THREAD_VARIABLES}}


if __name__ == "__main__":
    import json
    import signal
    import sys

    # A shell starts background jobs with SIGINT ignored, and Python then installs no
    # KeyboardInterrupt handler; restore what an interactive user's process has.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    main(sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3]))
