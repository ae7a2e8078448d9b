"""The recognition supervisor's decisions as pure functions (no Context)."""

import numpy as np
import pytest

from av_drake.recognition.loop import restart_signal, supervisor_initial_state, supervisor_update


def test_supervisor_keeps_the_best_probability_per_class_and_stops_once():
    x = supervisor_initial_state(3)
    assert x[0] == -1 and x[1] == 0 and np.isnan(x[2])
    x = supervisor_update(x, [0.2, 0.7, 0.1], 1, 0.0, 0.95)
    x = supervisor_update(x, [0.5, 0.3, 0.2], 0, 0.5, 0.95)
    np.testing.assert_allclose(x[3:], [0.5, 0.7, 0.2])
    assert x[0] == 0 and x[1] == 0
    x = supervisor_update(x, [0.01, 0.96, 0.03], 1, 1.0, 0.95)
    assert x[1] == 1 and x[2] == 1.0
    x = supervisor_update(x, [0.0, 0.99, 0.01], 1, 1.5, 0.95)
    assert x[2] == 1.0  # the stop time is the first time 95% was reached


def test_stop_needs_the_best_class_at_the_threshold():
    x = supervisor_update(supervisor_initial_state(2), [0.949, 0.051], 0, 0.0, 0.95)
    assert x[1] == 0
    x = supervisor_update(x, [0.95, 0.05], 0, 0.1, 0.95)
    assert x[1] == 1


@pytest.mark.parametrize("previous, best, expected", [
    (-1.0, 0.0, 0.0),  # nothing seen yet: no restart
    (2.0, 2.0, 0.0),  # same class
    (2.0, 1.0, 1.0),  # the best class changed
])
def test_restart_signal(previous, best, expected):
    assert restart_signal(previous, best) == expected
