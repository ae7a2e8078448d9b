"""A per-sample trace of the optimizer inside a recognition run (diagnostics only).

``TraceRecorder`` is a Simulator monitor (it only *reads* the root context, so a traced run
is the same run as an untraced one) that records one row per loop sample: the objective and
its parts (eq. 14: f = f_g + f_s + f_o; ``f_g`` is the recognizer's, ``f_g_objective`` the
value in eq. 14, different from it with ``ObjectiveParams.fg_time_constant``), the recognizer's best class and probabilities, the
camera's viewsphere coordinates and, for the NN-ESC, its state (the reference f_p of eqs.
1-3 and 12, the switches h_1..h_3 of eqs. 5-7, the W switch of eq. 12, the cycle count, and
the heading its directions are turned by, 0 unless ``restart_mode="redraw"``).
``av-drake recognize --trace`` writes it as ``optimizer_trace.csv`` into the run folder.

A row at loop sample k (t_k = k / loop_hz) is read at the simulator's first step *after*
the discrete updates at t_k: the NN-ESC's state and velocity are those it formed from the
measurement at t_k, and the objective parts are those its next update would see unless the
camera moves before it (the viewsphere integrator runs faster than the loop).
"""

from __future__ import annotations

import math

import numpy as np

#: Columns of ``optimizer_trace.csv``; the NN-ESC columns are NaN for another optimizer.
TRACE_COLUMNS = ("t", "f", "f_g", "f_g_objective", "f_s", "f_o", "best_class", "p_best", "p_true", "azimuth_deg",
                 "elevation_deg", "restart", "f_p", "e", "h1", "h2", "h3", "f_w", "cycles", "u_x", "u_y",
                 "heading")


class TraceRecorder:
    """Records ``TRACE_COLUMNS`` once per loop sample from a built ``RecognitionLoop``.

    Parameters
    ----------
    loop : RecognitionLoop
    period_sec : float
        The loop's sample period (1 / loop_hz).
    true_class : int
        Index of the object's class (-1: unknown, p_true is NaN).
    """

    def __init__(self, loop, period_sec: float, true_class: int):
        diagram = loop.diagram
        self._diagram = diagram
        self._period = float(period_sec)
        self._true = int(true_class)
        self._objective = diagram.GetSubsystemByName("objective")
        self._recognizer = loop.recognizer
        self._supervisor = loop.supervisor
        self._viewsphere = loop.viewsphere
        self._optimizer = next((s for s in diagram.GetSystems() if s.HasInputPort("objective")
                                and s.HasOutputPort("velocity")), None)
        from av_drake.control.nn_esc import NnEsc

        self._is_nn_esc = isinstance(self._optimizer, NnEsc)
        self._last_k = -1
        self.rows: list = []

    def __call__(self, root_context) -> None:
        """Record a row if a new loop sample has been processed since the last call."""
        t = root_context.get_time()
        k = int(math.floor(t / self._period - 1e-9))  # last loop sample strictly before t
        if t > 0 and k > self._last_k:
            self._last_k = k
            self.rows.append(self._row(root_context, k * self._period))

    def _row(self, root, t_k) -> list:
        oc = self._objective.GetMyContextFromRoot(root)
        f = float(self._objective.GetOutputPort("objective").Eval(oc)[0])
        f_s = float(self._objective.GetOutputPort("f_s").Eval(oc)[0])
        f_o = float(self._objective.GetOutputPort("f_o").Eval(oc)[0])
        f_g = float(self._objective.GetInputPort("f_g").Eval(oc)[0])
        rc = self._recognizer.GetMyContextFromRoot(root)
        p = np.asarray(self._recognizer.GetOutputPort("probabilities").Eval(rc))
        best = int(self._recognizer.GetOutputPort("best_class").Eval(rc)[0])
        sc = self._supervisor.GetMyContextFromRoot(root)
        restart = float(self._supervisor.GetOutputPort("restart").Eval(sc)[0])
        az, el = np.rad2deg(self._viewsphere.GetOutputPort("viewsphere_coordinates").Eval(
            self._viewsphere.GetMyContextFromRoot(root)))
        nn = [math.nan] * 10
        if self._optimizer is not None:
            x = np.asarray(self._optimizer.GetMyContextFromRoot(root).get_discrete_state_vector().CopyToVector())
            if self._is_nn_esc:
                from av_drake.control import nn_esc as m

                nn = [x[m._FP], x[m._FP] - f, x[m._H1], x[m._H2], x[m._H3], x[m._FW], x[m._CYCLES],
                      x[m._UX], x[m._UY], x[m._HEADING]]
        p_true = float(p[self._true]) if self._true >= 0 else math.nan
        return [t_k, f, f_g, f - f_s - f_o, f_s, f_o, best, float(p[best]), p_true, float(az), float(el), restart, *nn]

    def array(self) -> np.ndarray:
        """(N, len(TRACE_COLUMNS)) array of the recorded rows."""
        return np.array(self.rows, float).reshape(-1, len(TRACE_COLUMNS))


def write_trace_csv(out, trace: np.ndarray, class_names) -> None:
    """``optimizer_trace.csv`` in folder ``out``: ``TRACE_COLUMNS``, best_class by name."""
    import csv
    from pathlib import Path

    ib = TRACE_COLUMNS.index("best_class")
    with open(Path(out) / "optimizer_trace.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(TRACE_COLUMNS)
        for row in np.asarray(trace, float):
            writer.writerow([class_names[int(v)] if i == ib else f"{v:.6g}" for i, v in enumerate(row)])
