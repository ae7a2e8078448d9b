"""Resumable, parallel batch runner for experiment protocols.

A *job* is a JSON-serialisable dict of parameters. Its ``run_id`` is either given
explicitly (a ``"run_id"`` key in the job) or derived from the parameters' content by
:func:`make_run_id`, so the same grid always yields the same ids. :func:`run_batch`
calls a user's top-level ``run_fn(params) -> dict`` once per job and appends one JSON
line per finished run to a results file (JSONL):

``{"run_id": ..., **params, **result, "wall_time_s": ..., "error": null}``

or, when the run raised, ``{"run_id": ..., **params, "wall_time_s": ...,
"error": "ValueError: ...", "traceback": "..."}``.

Resuming: a rerun reads the file first and skips every job whose ``run_id`` already has a
*successful* line (``"error": null``). Failed runs are retried on every rerun and their
new line is appended; old lines are never rewritten, so the file is a log and the newest
line of a run is the one that counts. A crash can leave a truncated last line; it never
held a finished run, so it is reported with a warning and cut off before appending.

Runs go through any :class:`concurrent.futures.Executor`: in-process for ``workers=1``,
loky's reusable process executor for ``workers > 1`` (fresh interpreters, as pydrake is
not fork-safe once its threads exist; it restarts workers that die), a Dask cluster with
``dask_scheduler=ADDRESS``, or an executor the caller passes in.

Local workers run their native libraries single-threaded (``WORKER_THREAD_VARIABLES``,
unless the caller's environment sets them): with ``workers`` processes on as many cores,
OpenBLAS, OpenMP and OpenCV thread pools of their own only compete (OpenBLAS spins while it
waits), and a recognition batch ran 1.8 times as fast with them at one thread, run for run the
same results (README, "Benchmarks").

A run's result may repeat its job's parameters (a run's summary names its object, ...);
equal values are dropped from the result, so each line holds a parameter once.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import concurrent.futures as cf
import json
import logging
import os
import pickle
import signal
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from av_drake.batch.results_log import (
    RESERVED_KEYS, _dumps, _finished_records, _read_results, _relocated_records, _repair_tail, _write_line,
    expand_grid, load_results, make_run_id, run_seed)
from av_drake._checks import is_integer

__all__ = ["RESERVED_KEYS", "BatchInterrupted", "add_batch_arguments", "batch_options", "expand_grid",
           "load_results", "make_run_id", "run_batch", "run_seed"]

try:
    import fcntl
except ImportError:  # Windows: no advisory locks, concurrent batches are unguarded.
    fcntl = None


def _normalise_jobs(jobs: Iterable[Mapping[str, Any]]) -> list[tuple[str, dict[str, Any]]]:
    """Validate jobs up front; return ``(run_id, JSON-round-tripped params)`` pairs."""
    normalised = []
    seen: dict[str, int] = {}
    for index, job in enumerate(jobs):
        if not isinstance(job, Mapping):
            raise ValueError(f"job {index} must be a dict of parameters, got {job!r}")
        params = {k: v for k, v in job.items() if k != "run_id"}
        bad_keys = [k for k in params if not isinstance(k, str)]
        if bad_keys:
            raise ValueError(f"job {index} has non-string keys {bad_keys!r}")
        reserved = sorted(RESERVED_KEYS & set(params))
        if reserved:
            raise ValueError(f"job {index} uses reserved keys {reserved!r}")
        try:
            params = json.loads(_dumps(params))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"job {index} {params!r} is not JSON-serialisable: {exc}") from exc
        if "run_id" in job:
            run_id = job["run_id"]
            if not isinstance(run_id, str) or not run_id:
                raise ValueError(f"job {index} has an invalid run_id={run_id!r}")
        else:
            run_id = make_run_id(params)
        if run_id in seen:
            raise ValueError(f"jobs {seen[run_id]} and {index} have the same run_id={run_id!r}")
        seen[run_id] = index
        normalised.append((run_id, params))
    return normalised


def _execute(run_fn: Callable, run_id: str, params: dict[str, Any]) -> dict[str, Any]:
    """Run one job and build its results line (runs in the worker).

    Exceptions of the run become an ``error`` entry; ``KeyboardInterrupt`` and
    ``SystemExit`` propagate so that an interrupt stops the batch rather than being
    recorded as a failed run.
    """
    start = time.perf_counter()
    try:
        result = run_fn(dict(params))
        if not isinstance(result, Mapping):
            raise TypeError(f"run function returned {type(result).__name__}, expected a dict")
        result = json.loads(_dumps(dict(result)))
        reserved = sorted(RESERVED_KEYS & set(result))
        if reserved:
            raise ValueError(f"run result uses reserved keys {reserved!r}")
        clashes = sorted(k for k in result if k in params and result[k] != params[k])
        if clashes:
            raise ValueError(f"run result keys {clashes!r} contradict the job parameters")
        result = {k: v for k, v in result.items() if k not in params}
    except Exception as exc:
        return _error_record(
            run_id, params, exc, wall_time_s=time.perf_counter() - start,
            tb=traceback.format_exc(),
        )
    return {"run_id": run_id, **params, **result,
            "wall_time_s": time.perf_counter() - start, "error": None}


def _error_record(run_id: str, params: dict[str, Any], exc: BaseException, *,
                  wall_time_s: float | None, tb: str) -> dict[str, Any]:
    """Results line of a failed run."""
    return {"run_id": run_id, **params, "wall_time_s": wall_time_s,
            "error": f"{type(exc).__name__}: {exc}", "traceback": tb}


#: Thread-count variables of the native libraries, set to 1 in local worker processes
#: (the caller's own values are kept).
WORKER_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                           "OPENCV_FOR_THREADS_NUM")


def worker_environment() -> dict[str, str]:
    """The environment variables given to local worker processes (see the module notes)."""
    return {var: os.environ.get(var, "1") for var in WORKER_THREAD_VARIABLES}


def _ignore_sigint() -> None:
    """Worker initializer: only the parent handles Ctrl-C, then stops the workers."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def add_batch_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--workers``, ``--dask-scheduler`` and ``--no-progress`` to a protocol's CLI.

    Pair with :func:`batch_options` so every protocol exposes the same batch flags.
    """
    parser.add_argument("--workers", type=int, default=1,
                        help="local worker processes (default 1: run in this process)")
    parser.add_argument("--dask-scheduler", default=None, metavar="ADDRESS",
                        help="run on a Dask distributed cluster, e.g. tcp://host:8786")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def batch_options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments of :func:`run_batch` from :func:`add_batch_arguments` flags.

    Raises
    ------
    ValueError
        If ``--workers`` is below 1 or combined with ``--dask-scheduler``.
    """
    if args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    if args.dask_scheduler is not None and args.workers != 1:
        raise ValueError("--workers applies to local processes; the Dask cluster sizes "
                         "itself, so drop --workers with --dask-scheduler")
    return {"workers": args.workers, "dask_scheduler": args.dask_scheduler,
            "progress": not args.no_progress}


class BatchInterrupted(KeyboardInterrupt):
    """A batch stopped by Ctrl-C (SIGINT) or SIGTERM; every line written so far is complete.

    Attributes
    ----------
    signum : int
        The signal (``signal.SIGINT`` for Ctrl-C).
    done, total : int
        Runs with a successful line in the results file, and runs in the batch.
    results_path : Path
    """

    def __init__(self, *, signum: int, done: int, total: int, results_path: Path):
        super().__init__(f"signal {signum}: {done} of {total} runs done in {results_path}")
        self.signum, self.done, self.total, self.results_path = int(signum), done, total, Path(results_path)

    @property
    def exit_code(self) -> int:
        """The shell's status for death by this signal: 130 (SIGINT), 143 (SIGTERM)."""
        return 128 + self.signum


def interrupted_message(exc: BatchInterrupted, resume_command: str) -> str:
    """What to print when a batch was interrupted: how far it got and how to go on."""
    name = signal.Signals(exc.signum).name
    return (f"interrupted ({name}): {exc.done} of {exc.total} runs done, kept in {exc.results_path}\n"
            f"resume with: {resume_command}")


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C would raise KeyboardInterrupt."""

    signum = signal.SIGTERM


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """Treat SIGTERM (``kill``, a CI time-out) like Ctrl-C, so pool workers are stopped too.

    Without it the parent dies at once and its spawned workers run on as orphans.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum, frame):
        raise _Terminated(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_batch(
    run_fn: Callable[[dict[str, Any]], Mapping[str, Any]],
    jobs: Iterable[Mapping[str, Any]],
    results_path: str | os.PathLike,
    *,
    workers: int = 1,
    executor: cf.Executor | None = None,
    dask_scheduler: str | None = None,
    progress: bool = True,
    still_valid: Callable[[Mapping[str, Any]], bool] | None = None,
    relocatable: Sequence[str] = (),
) -> list[dict[str, Any]]:
    """Run every job not yet finished in ``results_path``, appending one line per run.

    Parameters
    ----------
    run_fn : callable ``(params: dict) -> dict``
        One run. It receives the job's parameters (without ``run_id``) and returns a
        JSON-serialisable dict (numpy arrays and scalars are converted; NaN is refused).
        Result keys equal to a parameter must carry the same value. For worker processes
        or Dask it must be picklable, i.e. defined at the top level of an importable
        module. A run that raises is recorded with its ``error`` and the batch goes on.
        With ``workers > 1`` a run that kills its worker process (a crash in native
        code) is recorded as failed together with the runs in flight beside it (at most
        ``workers - 1``); the batch goes on with fresh workers and a rerun retries them.
    jobs : iterable of dict
        JSON-serialisable parameters; an optional ``"run_id"`` key overrides
        :func:`make_run_id`. Ids must be unique.
    results_path : path-like
        JSONL results file, created with its parent folder if missing.
    workers : int, default 1
        Local worker processes (loky, fresh interpreters); ``1`` runs in this process.
        ``run_fn`` must be importable from a module for them.
    executor : concurrent.futures.Executor, optional
        Use this executor instead (not shut down here).
    dask_scheduler : str, optional
        Address of a Dask scheduler (``"tcp://host:8786"``); runs go through
        ``distributed.Client(address).get_executor()``.
    progress : bool, default True
        Show a tqdm progress bar with ETA on stderr.
    still_valid : callable ``(line) -> bool``, optional
        Checked on each finished line before it counts as done, e.g. that the files a run
        wrote beside the results are still there; a finished run it rejects is run again
        (its new line is appended and supersedes the old one).
    relocatable : sequence of str, optional
        Parameters that name where an input lies, not what it is (e.g. ``"object_set"``, a
        path, when another parameter already names its content): a finished line of the
        same job at other values of these (the folder made in another clone or cache) counts
        as done, and its line is returned. Only for keys whose content another parameter
        pins down; the run id of a relocated job is the line's.

    Returns
    -------
    list of dict
        One results line per job, in job order: the newest successful line of runs
        finished before, otherwise this batch's line (which may hold an ``error``).

    Raises
    ------
    ValueError
        Bad arguments or jobs (duplicate ids, reserved keys, not serialisable), a run
        function a process pool cannot pickle, a corrupt results file, or a finished
        line whose parameters differ from the job with the same ``run_id``.
    RuntimeError
        If another batch holds the results file.
    BatchInterrupted
        (a KeyboardInterrupt) on Ctrl-C or SIGTERM, after pending runs are cancelled and
        workers stopped; every line written so far is complete, so rerunning the same call
        resumes the batch. It says how many runs are done and which signal stopped it.
    """
    if not is_integer(workers) or workers < 1:
        raise ValueError(f"workers must be a positive int, got workers={workers!r}")
    if executor is not None and dask_scheduler is not None:
        raise ValueError("pass either executor or dask_scheduler, not both")
    if executor is not None and not isinstance(executor, cf.Executor):
        raise ValueError(f"executor must be a concurrent.futures.Executor, got {executor!r}")
    if not callable(run_fn):
        raise ValueError(f"run_fn must be callable, got {run_fn!r}")
    use_pool = executor is None and dask_scheduler is None and workers > 1
    if use_pool:
        try:
            pickle.dumps(run_fn)
        except Exception as exc:
            raise ValueError(
                f"run_fn={run_fn!r} cannot be sent to worker processes ({exc}); define it "
                "at the top level of an importable module"
            ) from exc
    normalised = _normalise_jobs(jobs)
    path = Path(results_path)
    path.parent.mkdir(parents=True, exist_ok=True)

    with open(path, "a", encoding="utf-8") as out:
        if fcntl is not None:
            try:
                fcntl.flock(out.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                raise RuntimeError(f"{path} is in use by another batch") from exc
        records, truncated_at = _read_results(path)
        _repair_tail(path, truncated_at)
        finished = _finished_records(records, normalised, path)
        relocated = _relocated_records(records, normalised, finished, relocatable)
        if relocated:
            normalised = [(relocated[run_id]["run_id"],
                           {**params, **{k: relocated[run_id][k] for k in relocatable if k in params}})
                          if run_id in relocated else (run_id, params) for run_id, params in normalised]
            finished.update({line["run_id"]: line for line in relocated.values()})
        if still_valid is not None:
            finished = {run_id: line for run_id, line in finished.items() if still_valid(line)}
        todo = [(run_id, params) for run_id, params in normalised if run_id not in finished]
        new: dict[str, dict[str, Any]] = {}
        if todo:
            try:
                with _sigterm_as_interrupt():
                    _run_pending(run_fn, todo, out, new, n_total=len(normalised),
                                 n_done=len(normalised) - len(todo), workers=workers,
                                 executor=executor, dask_scheduler=dask_scheduler,
                                 use_pool=use_pool, progress=progress)
            except KeyboardInterrupt as exc:
                if isinstance(exc, BatchInterrupted):
                    raise
                # Count from the file: the signal may land between a line's write and its
                # bookkeeping here.
                wanted = {run_id for run_id, _ in normalised}
                done = len({r.get("run_id") for r in _read_results(path)[0]
                            if r.get("error") is None and r.get("run_id") in wanted})
                raise BatchInterrupted(signum=getattr(exc, "signum", signal.SIGINT), done=done,
                                       total=len(normalised), results_path=path) from None
    return [new[run_id] if run_id in new else finished[run_id] for run_id, _ in normalised]


def _run_pending(run_fn, todo, out, new, *, n_total, n_done, workers, executor,
                 dask_scheduler, use_pool, progress) -> None:
    """Run ``todo``, write each line as its run finishes, fill ``new`` by run_id."""
    from tqdm.auto import tqdm

    client = None
    pool = None
    futures: dict[cf.Future, tuple[str, dict[str, Any]]] = {}
    failed = 0
    bar = tqdm(total=n_total, initial=n_done, desc="runs", unit="run",
               disable=not progress, dynamic_ncols=True)
    try:
        if executor is None and dask_scheduler is not None:
            client = _dask_client(dask_scheduler)
            # Runs write files and draw seeds: never let Dask dedupe or cache them.
            executor = client.get_executor(pure=False)
        if executor is not None:
            for run_id, params in todo:
                futures[executor.submit(_execute, run_fn, run_id, params)] = (run_id, params)
            completed = ((futures[f][0], _future_record(f, *futures[f]))
                         for f in cf.as_completed(futures))
        elif use_pool:
            pool = _LokyPool(workers)
            completed = pool.records(run_fn, todo, futures)
        else:
            # workers=1: in this process, no pickling, an interrupt inside a run
            # reaches this loop directly.
            completed = ((run_id, _execute(run_fn, run_id, params)) for run_id, params in todo)
        for run_id, record in completed:
            _write_line(out, record)
            new[run_id] = record
            if record["error"] is not None:
                failed += 1
                bar.set_postfix(failed=failed)
            bar.update(1)
    except BaseException:
        for future in futures:
            future.cancel()
        if pool is not None:
            pool.kill()
        raise
    finally:
        bar.close()
        if pool is not None:
            pool.close()
        if client is not None:
            # Also cancels what is still queued on the cluster after an interrupt.
            client.close()


#: How long to wait for a Dask scheduler before naming it as unreachable (s).
DASK_CONNECT_TIMEOUT_S = 5


def _dask_client(address: str):
    """A ``distributed.Client`` on ``address``; a clear ValueError if it cannot be reached."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise ImportError(
            "dask_scheduler needs Dask distributed: pip install 'av_drake[dask]'"
        ) from exc
    try:
        return Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ValueError(
            f"--dask-scheduler {address}: cannot reach a Dask scheduler there within "
            f"{DASK_CONNECT_TIMEOUT_S} s ({type(exc).__name__}: {exc})"
        ) from None


class _LokyPool:
    """Local worker processes from loky, at most ``workers`` runs in flight.

    loky restarts its workers after one dies (a crash in native code); the runs in
    flight at that moment are recorded as failed (the next rerun retries them) and the
    batch goes on. Keeping at most ``workers`` runs submitted bounds what a crash can take
    with it, and ``kill()`` stops running workers at once (an interrupt).
    """

    def __init__(self, workers: int):
        from loky import get_reusable_executor

        self._workers = workers
        self._get = get_reusable_executor
        self._executor = None

    def _live(self):
        """The executor, (re)started on first use or after a worker died."""
        self._executor = self._get(max_workers=self._workers, context="loky",
                                   initializer=_ignore_sigint, timeout=None, env=worker_environment())
        return self._executor

    def records(self, run_fn, todo, inflight):
        """Yield ``(run_id, record)`` as runs finish; ``inflight`` is filled for cancelling."""
        queue = collections.deque(todo)
        while queue or inflight:
            while queue and len(inflight) < self._workers:
                run_id, params = job = queue.popleft()
                inflight[self._live().submit(_execute, run_fn, run_id, params)] = job
            done, _ = cf.wait(inflight, return_when=cf.FIRST_COMPLETED)
            for future in done:
                yield inflight[future][0], _future_record(future, *inflight.pop(future))

    def kill(self) -> None:
        """Stop the workers now, abandoning their runs (after an interrupt)."""
        if self._executor is not None:
            # The abandoned executor's manager thread can fail as the interpreter exits (a
            # queue's feeder thread cannot start then, python/cpython#109047), which loky logs
            # on concurrent.futures' logger as a traceback after the interrupt's message.
            logging.getLogger("concurrent.futures").disabled = True
            self._executor.shutdown(wait=False, kill_workers=True)
            self._executor = None

    def close(self) -> None:
        """Shut the pool down, waiting for its workers to exit."""
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None


def _future_record(future: cf.Future, run_id: str, params: dict[str, Any]) -> dict[str, Any]:
    """Results line of a finished future; executor failures become failed runs."""
    try:
        return future.result()
    except Exception as exc:
        # The run never reported back (its worker died, pickling failed, ...).
        if type(exc).__name__ == "TerminatedWorkerError":
            exc = RuntimeError("the worker process died during this run or one running "
                               "beside it (a crash in native code?)")
        return _error_record(run_id, params, exc, wall_time_s=None,
                             tb="".join(traceback.format_exception(exc)))
