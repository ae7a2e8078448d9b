"""Uncertainty of protocol tables: Wilson intervals of rates, McNemar's exact paired test.

Both come from scipy: a rate k/n gets the Wilson score interval of
``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``; two methods run on the same
conditions are compared by McNemar's exact test, the two-sided binomial test (p = 1/2) on
the conditions where exactly one of them succeeded.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from av_drake._checks import is_integer


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (lo, hi), as fractions, of ``k`` successes in ``n`` trials.

    Raises
    ------
    ValueError
        If ``n < 1`` or ``k`` is not in [0, n].
    """
    from scipy.stats import binomtest

    for name, value in (("k", k), ("n", n)):
        if not is_integer(value):
            raise ValueError(f"wilson_interval needs integer counts, got {name}={value!r}")
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"wilson_interval needs 0 <= k <= n and n >= 1, got k={k}, n={n}")
    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def mcnemar_exact(pairs: Iterable[tuple[bool, bool]]) -> dict[str, Any]:
    """McNemar's exact test on paired outcomes ``(a succeeded, b succeeded)``.

    Returns
    -------
    dict
        ``n`` pairs, ``a_only`` and ``b_only`` (the discordant pairs), and ``p_value``: the
        two-sided binomial test of ``a_only`` in ``a_only + b_only`` trials at p = 1/2
        (1.0 when no pair is discordant).
    """
    from scipy.stats import binomtest

    n = a_only = b_only = 0
    for a, b in pairs:
        if not (isinstance(a, bool) and isinstance(b, bool)):
            raise ValueError(f"mcnemar_exact needs pairs of bools, got {(a, b)!r}")
        n += 1
        a_only += a and not b
        b_only += b and not a
    discordant = a_only + b_only
    p = binomtest(a_only, discordant, 0.5).pvalue if discordant else 1.0
    return {"n": n, "a_only": a_only, "b_only": b_only, "p_value": float(p)}


def rate_with_interval(values: Sequence[bool], *, percent: bool = True, digits: int = 1) -> str | None:
    """``"44.4 [34.6, 54.7]"``: the rate of True and its 95% Wilson interval (None if empty)."""
    values = [v for v in values if v is not None]
    if not values:
        return None
    for v in values:
        if not isinstance(v, bool):
            raise ValueError(f"rate_with_interval needs bools, got {v!r}")
    k, n = sum(values), len(values)
    lo, hi = wilson_interval(k, n)
    scale = 100.0 if percent else 1.0
    return f"{scale * k / n:.{digits}f} [{scale * lo:.{digits}f}, {scale * hi:.{digits}f}]"


def paired_comparisons(results: Sequence[Mapping[str, Any]], *, method_key: str, pair_keys: Sequence[str],
                       outcome: Callable[[Mapping[str, Any]], bool], reference: str,
                       others: Sequence[str], group: Callable[[Mapping[str, Any]], Any] = lambda r: "") -> list:
    """McNemar's exact test of ``reference`` against each of ``others``, per group.

    Runs are paired when they agree on every key of ``pair_keys`` (the condition: object,
    angle, ..., and the seed, so that batches of several base seeds pooled in one file pair
    run for run); a condition missing one of the two methods, and a run without those keys,
    are left out. Two runs of one method with the same keys in a group are a ValueError (one
    would silently replace the other).

    Returns
    -------
    list of dict
        One row per (group, other method) with at least one pair: ``group``, ``other``,
        and the keys of :func:`mcnemar_exact` (``a_only``: ``reference`` alone succeeded).
    """
    by_group: dict[Any, dict[str, dict[tuple, bool]]] = {}
    for r in results:
        if any(k not in r for k in pair_keys):
            continue
        key = tuple(r[k] for k in pair_keys)
        runs = by_group.setdefault(group(r), {}).setdefault(r[method_key], {})
        if key in runs:
            raise ValueError(f"two {r[method_key]} runs with the same {', '.join(pair_keys)} {key}: "
                             "pair on keys that tell them apart")
        runs[key] = bool(outcome(r))
    rows = []
    for g, methods in by_group.items():
        ref = methods.get(reference, {})
        for other in others:
            runs = methods.get(other, {})
            pairs = [(ref[c], runs[c]) for c in ref if c in runs]
            if pairs:
                rows.append({"group": g, "other": other, **mcnemar_exact(pairs)})
    return rows
