"""The results log of a batch: one strict JSON line per finished run (JSONL), and run ids.

``make_run_id`` names a job by its parameters' content; ``load_results`` reads a log,
tolerating only a truncated last line (a crash mid-write); the runner appends with
``_write_line`` (flushed and synced before progress is reported).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import re
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

#: Keys the runner writes itself; neither job parameters nor run results may use them.
RESERVED_KEYS = frozenset({"run_id", "wall_time_s", "error", "traceback"})

_ID_SAFE = re.compile(r"[^A-Za-z0-9.]+")
_READABLE_VALUE_CHARS = 12
_READABLE_CHARS = 48
_HASH_CHARS = 10


def _json_default(obj: Any) -> Any:
    """Convert numpy arrays and scalars (anything with ``tolist``) for ``json.dumps``."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"Object of type {type(obj).__name__} is not JSON serializable")


def _dumps(obj: Any, *, sort_keys: bool = False) -> str:
    """Strict one-line JSON: NaN and infinity are refused, never written."""
    return json.dumps(
        obj, default=_json_default, allow_nan=False, sort_keys=sort_keys, separators=(",", ":")
    )


def make_run_id(params: Mapping[str, Any]) -> str:
    """Stable, readable id of a job from its parameters' content.

    Parameters
    ----------
    params : mapping str -> JSON-serialisable value
        The job's parameters (without ``run_id``).

    Returns
    -------
    str
        ``"<readable>-<sha1 prefix>"``: the readable part joins the short scalar values in
        sorted-key order (characters other than letters, digits and ``.`` become ``_``);
        the hash is over the sorted-keys JSON of ``params``, so key order does not matter
        but ``60`` and ``60.0`` are different values.

    Raises
    ------
    ValueError
        If ``params`` is not JSON-serialisable (NaN and infinity included).
    """
    try:
        canonical = _dumps(dict(params), sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"job parameters {params!r} are not JSON-serialisable: {exc}") from exc
    digest = hashlib.sha1(canonical.encode("utf-8")).hexdigest()[:_HASH_CHARS]
    parts = []
    for key in sorted(params):
        value = params[key]
        if isinstance(value, (str, int, float, bool)):
            part = _ID_SAFE.sub("_", str(value)).strip("_")[:_READABLE_VALUE_CHARS]
            if part:
                parts.append(part)
    readable = "_".join(parts)[:_READABLE_CHARS].strip("_")
    return f"{readable}-{digest}" if readable else digest


def expand_grid(**axes: Sequence[Any]) -> list[dict[str, Any]]:
    """Cartesian product of parameter axes, as a list of job dicts.

    The first axis varies slowest and the last fastest (``itertools.product`` order), and
    each job's keys follow the axes' order.

    Parameters
    ----------
    **axes : sequence
        ``name=[values...]``; a constant is a one-element list.

    Returns
    -------
    list of dict
        ``prod(len(axis))`` jobs.

    Raises
    ------
    ValueError
        If no axis is given, or an axis is a string, not a sequence, or empty.

    Examples
    --------
    >>> expand_grid(object=["box", "mug"], occlusion=[False, True])[1]
    {'object': 'box', 'occlusion': True}
    """
    if not axes:
        raise ValueError("expand_grid needs at least one axis")
    values = []
    for name, axis in axes.items():
        if isinstance(axis, (str, bytes, Mapping)) or not isinstance(axis, Iterable):
            raise ValueError(f"axis {name!r} must be a list of values, got {axis!r}")
        axis = list(axis)
        if not axis:
            raise ValueError(f"axis {name!r} is empty")
        values.append(axis)
    names = list(axes)
    return [dict(zip(names, combo)) for combo in itertools.product(*values)]


def load_results(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Read a results file written by :func:`run_batch`.

    Parameters
    ----------
    path : path-like
        JSONL file; a missing file reads as no results.

    Returns
    -------
    list of dict
        Every complete line, in file order (a retried run appears once per attempt).

    Raises
    ------
    ValueError
        If a line other than the last is not a JSON object (the file was edited or two
        writers interleaved: refusing is safer than silently dropping finished runs).

    Warns
    -----
    UserWarning
        If the last line is truncated (a crash mid-write); it is ignored.
    """
    records, _ = _read_results(Path(path))
    return records


def _read_results(path: Path) -> tuple[list[dict[str, Any]], int | None]:
    """Parse ``path``; return the records and the byte offset of a truncated tail, if any."""
    if not path.exists():
        return [], None
    data = path.read_bytes()
    records = []
    offset = 0
    lines = data.split(b"\n")
    for number, raw in enumerate(lines, start=1):
        is_tail = number == len(lines)
        if raw.strip():
            try:
                record = json.loads(raw.decode("utf-8"))
                if not isinstance(record, dict):
                    raise ValueError("not a JSON object")
            except ValueError as exc:  # json.JSONDecodeError and UnicodeDecodeError included
                if is_tail:
                    warnings.warn(
                        f"{path}:{number}: ignoring a truncated last line ({len(raw)} bytes) "
                        "left by an interrupted write",
                        stacklevel=3,
                    )
                    return records, offset
                raise ValueError(f"{path}:{number}: invalid results line: {exc}") from exc
            records.append(record)
        offset += len(raw) + 1
    return records, None


def _repair_tail(path: Path, truncated_at: int | None) -> None:
    """Make ``path`` end with a newline so the next append starts a fresh line."""
    if not path.exists():
        return
    with open(path, "rb+") as f:
        if truncated_at is not None:
            f.truncate(truncated_at)
        size = f.seek(0, os.SEEK_END)
        if size:
            f.seek(size - 1)
            if f.read(1) != b"\n":
                # A complete JSON line whose newline was lost: keep it, end it.
                f.write(b"\n")
        f.flush()
        os.fsync(f.fileno())


def _finished_records(records: list[dict[str, Any]],
                      normalised: list[tuple[str, dict[str, Any]]],
                      path: Path) -> dict[str, dict[str, Any]]:
    """Newest successful line of each job, checked against the job's parameters."""
    wanted = dict(normalised)
    finished = {}
    for number, record in enumerate(records, start=1):
        run_id = record.get("run_id")
        if not isinstance(run_id, str):
            raise ValueError(f"{path}: record {number} has no string run_id: {record!r}")
        if run_id in wanted and record.get("error") is None:
            params = wanted[run_id]
            differing = sorted(k for k in params if record.get(k, object()) != params[k])
            if differing:
                raise ValueError(
                    f"{path}: run_id={run_id!r} was finished with other values of "
                    f"{differing!r}; remove those lines or use another results file"
                )
            finished[run_id] = record
    return finished


def _relocated_records(records: list[dict[str, Any]], normalised: list[tuple[str, dict[str, Any]]],
                       finished: Mapping[str, dict[str, Any]], relocatable) -> dict[str, dict[str, Any]]:
    """Newest successful line of each job not in ``finished`` that ran the same job at other
    values of the ``relocatable`` keys (e.g. the object set's path in another clone).

    A line counts only when the job with its values of those keys has exactly the line's run
    id, i.e. every other parameter is the job's: the run id hashes all of them.
    """
    keys = list(relocatable)
    if not keys:
        return {}
    ok = {}
    for record in records:
        if record.get("error") is None and isinstance(record.get("run_id"), str):
            ok[record["run_id"]] = record  # the newest line of an id wins
    placements = {}
    for record in ok.values():
        values = {k: record[k] for k in keys if k in record}
        placements.setdefault(_dumps(values, sort_keys=True), values)
    found = {}
    for run_id, params in normalised:
        if run_id in finished:
            continue
        for values in placements.values():
            if not set(values) <= set(params):
                continue
            candidate = make_run_id({**params, **values})
            if candidate in ok:
                found[run_id] = ok[candidate]
                break
    return found


def _write_line(out, record: dict[str, Any]) -> None:
    """Append one complete line and force it to disk before reporting progress."""
    out.write(_dumps(record) + "\n")
    out.flush()
    os.fsync(out.fileno())


def run_seed(base_seed: int, condition: Mapping[str, Any]) -> int:
    """A run's seed from its own parameters: stable across subsets, job order and workers.

    Parameters
    ----------
    base_seed : int
        The batch's ``--seed``.
    condition : mapping str -> JSON value
        The parameters that make the run (object, angle, ...); key order does not matter,
        but ``60`` and ``60.0`` are different values, as in :func:`make_run_id`.

    Returns
    -------
    int in [0, 2**31): the first 31 bits of the SHA-256 of the sorted-keys JSON of
    ``{"base_seed": base_seed, **condition}`` (not Python's ``hash()``, which changes
    between interpreter runs).
    """
    if isinstance(base_seed, bool) or not isinstance(base_seed, int):
        raise ValueError(f"base_seed must be an int, got {base_seed!r}")
    if "base_seed" in condition:
        raise ValueError("the condition may not have a key named 'base_seed'")
    try:
        canonical = _dumps({"base_seed": base_seed, **condition}, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"condition {condition!r} is not JSON-serialisable: {exc}") from exc
    return int.from_bytes(hashlib.sha256(canonical.encode("utf-8")).digest()[:4], "big") >> 1
