"""One BLAS thread for a recognizer's per-image arithmetic: the same scores in every process.

A multi-threaded BLAS (OpenBLAS here) splits a matrix product differently for another thread
count and sums in another order: a bag-of-features score then differs by about 1e-9. A batch's
worker processes run with one thread (``batch.runner.WORKER_THREAD_VARIABLES``), a run in the
caller's process (``--workers 1``, ``av-drake recognize``, the examples) with all cores, and a
closed loop's switching (the NN-ESC's hysteresis, the perturbation ESC's dither) can amplify
the difference into another path: a protocol line and the same run repeated alone disagreed
(a perturbation-ESC run reached 95% at 9.0 s in one and not at all in the other). Recognising
with one BLAS thread wherever it runs makes them agree; the images are one to a few hundred
descriptors, where threads gain little.
"""

from __future__ import annotations

from functools import lru_cache

__all__ = ["one_blas_thread"]


@lru_cache(maxsize=1)
def _controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()  # inspects the loaded libraries once (~ms); limit() then ~10 us


def one_blas_thread():
    """Context manager: BLAS limited to one thread inside it (see the module notes)."""
    return _controller().limit(limits=1, user_api="blas")
