"""Summary tables of batch results: group, aggregate, format as Markdown.

Generic over any list of result dicts (such as :func:`av_drake.batch.runner.run_batch`
returns): nothing here knows a particular experiment. Typical use::

    ok = [r for r in results if r["error"] is None]
    rows = summarize(ok, group_by=["optimizer", "occlusion"],
                     metrics={"success_pct": percent_of("success"),
                              "time_s": mean_of("time_to_95")})
    print(markdown_table(rows, ["optimizer", "occlusion", "n", "success_pct", "time_s"]))
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

Metric = Callable[[list[dict[str, Any]]], Any]


def _present(values: Iterable[Any], what: str) -> list[Any]:
    """Drop ``None``; refuse NaN so that a bad value never averages in silently."""
    kept = []
    for value in values:
        if value is None:
            continue
        if isinstance(value, float) and math.isnan(value):
            raise ValueError(f"{what} got NaN among its values")
        kept.append(value)
    return kept


def mean_ignoring_none(values: Iterable[float | None]) -> float | None:
    """Mean of the values that are not ``None``; ``None`` if there are none.

    Raises
    ------
    ValueError
        If a value is NaN or not a number.
    """
    kept = _present(values, "mean_ignoring_none")
    for value in kept:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"mean_ignoring_none got a non-number value={value!r}")
    if not kept:
        return None
    return math.fsum(kept) / len(kept)


def percent_true(values: Iterable[bool | None]) -> float | None:
    """Percentage of ``True`` among the values that are not ``None``; ``None`` if none.

    Raises
    ------
    ValueError
        If a value is not a bool (``0``/``1`` are refused too: a rate of a count is
        almost always a bug).
    """
    kept = _present(values, "percent_true")
    for value in kept:
        if not isinstance(value, bool):
            raise ValueError(f"percent_true got a non-bool value={value!r}")
    if not kept:
        return None
    return 100.0 * sum(kept) / len(kept)


def percent_of(key: str) -> Metric:
    """Metric: percentage of a group's records whose ``key`` is true (``None`` skipped)."""
    return lambda records: percent_true(record.get(key) for record in records)


def percent_with_interval_of(key: str) -> Metric:
    """Metric: ``"44.4 [34.6, 54.7]"``, the percentage of true ``key`` and its 95% Wilson interval."""
    from av_drake.batch.stats import rate_with_interval

    return lambda records: rate_with_interval([record.get(key) for record in records])


def paired_comparison_table(rows: Sequence[Mapping[str, Any]], *, reference: str, outcome: str,
                            group_header: str = "condition", other_header: str = "baseline",
                            other_label: str = "the baseline") -> str:
    """Markdown table of :func:`av_drake.batch.stats.paired_comparisons` rows.

    One line per (group, other method): the pairs, how many only ``reference`` or only the
    other got ``outcome``, and McNemar's exact two-sided p-value. ``other_label`` names the
    other side in its column's header (``"only the baseline: ..."``).
    """
    table_rows = [{"group": r["group"], "other": r["other"], "n": r["n"], "a_only": r["a_only"],
                   "b_only": r["b_only"], "p": f"{r['p_value']:.3g}"} for r in rows]
    return markdown_table(
        table_rows, ["group", "other", "n", "a_only", "b_only", "p"],
        headers=[group_header, other_header, "paired runs", f"only {reference}: {outcome}",
                 f"only {other_label}: {outcome}", "McNemar exact p"])


def mean_of(key: str) -> Metric:
    """Metric: mean of a group's ``key`` values, records with ``None`` or no key skipped."""
    return lambda records: mean_ignoring_none(record.get(key) for record in records)


def total_of(key: str) -> Metric:
    """Metric: the sum of a group's ``key`` values (ints), for counts such as steps past a bound.

    ``None`` (shown as "–") when no record of the group has the key; when only some have it
    (results of an older version mixed with newer ones) the text ``"S (n of N runs)"``, never
    a sum that silently counts the missing runs as 0.
    """

    def total(records):
        values = [record.get(key) for record in records]
        present = _present(values, f"total_of({key!r})")
        for value in present:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"total_of({key!r}) got a non-number value={value!r}")
        if not present:
            return None
        s = sum(present)
        if len(present) < len(records):
            return f"{s:g} ({len(present)} of {len(records)} runs)"
        return int(s) if all(isinstance(v, int) for v in present) else float(s)

    return total


def summarize(
    results: Iterable[Mapping[str, Any]],
    group_by: Sequence[str],
    metrics: Mapping[str, Metric],
    *,
    count_key: str = "n",
) -> list[dict[str, Any]]:
    """Group records by the values of ``group_by`` and compute metrics per group.

    Parameters
    ----------
    results : iterable of dict
        Records, e.g. the successful lines of a batch.
    group_by : sequence of str
        Keys whose value tuple defines a group; every record must have them. An empty
        sequence makes one group of everything.
    metrics : mapping str -> callable
        ``name -> fn(records_of_group) -> value``; see :func:`percent_of`, :func:`mean_of`.
    count_key : str, default "n"
        Column holding the group's record count.

    Returns
    -------
    list of dict
        One row per group in order of first appearance:
        ``{**group values, count_key: n, **metric values}``.

    Raises
    ------
    ValueError
        If a record lacks a ``group_by`` key, or a metric name clashes with a group key
        or ``count_key``.
    """
    group_by = list(group_by)
    clashes = sorted(set(metrics) & (set(group_by) | {count_key}))
    if clashes or count_key in group_by:
        raise ValueError(f"metric names {clashes!r} or count_key={count_key!r} clash with "
                         f"group_by={group_by!r}")
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for index, record in enumerate(results):
        missing = [key for key in group_by if key not in record]
        if missing:
            raise ValueError(f"record {index} has no group keys {missing!r}")
        # JSON lists are unhashable; their tuple form groups identically.
        key = tuple(_hashable(record[k]) for k in group_by)
        groups.setdefault(key, []).append(dict(record))
    rows = []
    for records in groups.values():
        row = {k: records[0][k] for k in group_by}
        row[count_key] = len(records)
        for name, fn in metrics.items():
            row[name] = fn(records)
        rows.append(row)
    return rows


def _hashable(value: Any) -> Any:
    """Tuple form of nested lists and dicts, for use in a grouping key."""
    if isinstance(value, list):
        return tuple(_hashable(v) for v in value)
    if isinstance(value, dict):
        return tuple(sorted((k, _hashable(v)) for k, v in value.items()))
    return value


def _format_cell(value: Any, fmt: str, missing: str) -> str:
    """One cell's text: floats with ``fmt``, bools as yes/no, ``None`` as ``missing``."""
    if value is None:
        return missing
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"markdown_table got a non-finite value={value!r}")
        return format(value, fmt)
    # A literal pipe would end the cell early.
    return str(value).replace("|", "\\|")


def markdown_table(
    rows: Sequence[Mapping[str, Any]],
    columns: Sequence[str],
    headers: Sequence[str] | None = None,
    floatfmt: str | Mapping[str, str] = ".1f",
    *,
    missing: str = "–",
) -> str:
    """Format rows as a GitHub Markdown table, columns padded for plain-text reading.

    Parameters
    ----------
    rows : sequence of dict
        Table rows; a key a row lacks shows as ``missing``.
    columns : sequence of str
        Keys to show, in order.
    headers : sequence of str, optional
        Header text per column; defaults to the column keys.
    floatfmt : str or mapping str -> str, default ".1f"
        ``format`` spec for float cells, one for all or per column (others ``".1f"``).
    missing : str, default "–"
        Text of ``None`` and absent cells.

    Returns
    -------
    str
        The table, lines joined by newlines, ending in a newline. Columns whose present
        values are all numbers (not bools) are right-aligned.

    Raises
    ------
    ValueError
        If ``columns`` is empty, ``headers`` has another length, or a float is not finite.
    """
    columns = list(columns)
    if not columns:
        raise ValueError("markdown_table needs at least one column")
    headers = columns if headers is None else [str(h) for h in headers]
    if len(headers) != len(columns):
        raise ValueError(f"headers has {len(headers)} entries for {len(columns)} columns")
    fmts = {c: floatfmt if isinstance(floatfmt, str) else floatfmt.get(c, ".1f")
            for c in columns}
    cells = [[_format_cell(row.get(c), fmts[c], missing) for c in columns] for row in rows]
    numeric = []
    for c in columns:
        present = [row.get(c) for row in rows if row.get(c) is not None]
        numeric.append(bool(present) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in present))
    widths = [max([len(h), 3] + [len(line[i]) for line in cells])
              for i, h in enumerate(headers)]

    def fmt_line(texts: Sequence[str]) -> str:
        padded = [t.rjust(w) if num else t.ljust(w)
                  for t, w, num in zip(texts, widths, numeric)]
        return "| " + " | ".join(padded) + " |"

    rule = ["-" * (w - 1) + ":" if num else "-" * w for w, num in zip(widths, numeric)]
    lines = [fmt_line(headers), "| " + " | ".join(rule) + " |"]
    lines += [fmt_line(line) for line in cells]
    return "\n".join(lines) + "\n"
