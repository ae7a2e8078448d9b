"""The recognition run's supervisor: class restarts, the best probability per class, the stop.

Experiment logic, not part of the optimizer (Calli et al. 2018, Sec. III-B): "If the most
probable class changes during the operation, the optimizer is restarted", and "an experiment
is considered successful, if the algorithm can increase the recognition probability of the
correct object up to 95%. If this success rate cannot be achieved within 30 s, the process is
terminated, and the most probable class [is the guess]".

What stops a run (``stop_on``, :data:`STOP_RULES`):

* ``"true_class"`` (the protocol's default): the probability of the object's own class reaches
  the stop probability. This is the paper's experiment as its text reads: the process ends on
  success or after the budget, and the search runs whenever the initial view is not already
  correct at 95% ("for the other cases, when the proposed active recognition algorithm is
  run"); a wrong class at 95% does not end it, the search goes on (and the time barrier, eq. 16,
  moves it on from a view that no longer improves). It needs the ground truth, as an
  experiment has it.
* ``"best_class"``: the most probable class reaches it, whichever class that is: what a
  deployed system, which does not know the object, can do (the project's stop rule until
  this option existed).
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

#: What stops a run (``RecognitionParams.stop_on``): the default first.
STOP_RULES = ("true_class", "best_class")

# State of the supervisor: [previous best class, stop flag, stop time, K max probabilities].
_PREVIOUS, _STOPPED, _T_STOP = 0, 1, 2


def check_stop_rule(stop_on, what="stop_on") -> str:
    """``stop_on`` if it is one of :data:`STOP_RULES`, else a ValueError naming ``what``."""
    if stop_on not in STOP_RULES:
        raise ValueError(f"{what} must be one of {STOP_RULES}, got {stop_on!r}")
    return stop_on


def stop_class_index(stop_on: str, true_class: int):
    """The class whose probability stops a run, for :func:`supervisor_update`'s ``stop_class``.

    ``"best_class"``: None (the most probable class). ``"true_class"``: ``true_class``, or -1
    when the model does not know the object (``true_class`` < 0): then nothing stops the run
    before its budget, as nothing can make it succeed.
    """
    check_stop_rule(stop_on)
    if stop_on == "best_class":
        return None
    return int(true_class) if true_class >= 0 else -1


def supervisor_initial_state(num_classes: int) -> np.ndarray:
    """(3 + K,) state before the first update: no class seen, not stopped."""
    return np.concatenate([[-1.0, 0.0, np.nan], np.zeros(int(num_classes))])


def supervisor_update(state, probabilities, best_class: int, t: float, stop_probability: float,
                      stop_class=None) -> np.ndarray:
    """One supervisor update (pure): the next (3 + K,) state.

    Remembers ``best_class``, raises each class's maximum probability, and sets the stop
    flag and time the first time the stop class's probability reaches ``stop_probability``.

    Parameters
    ----------
    state : (3 + K,) see :func:`supervisor_initial_state`.
    probabilities : (K,) the recognizer's class probabilities.
    best_class : index of the most probable class.
    t : time of the update (s).
    stop_class : None (the default): the most probable class stops the run; an index: that
        class only (the object's own, ``stop_on="true_class"``); -1: no class.
    """
    x = np.array(state, float, copy=True)
    p = np.asarray(probabilities, float)
    x[_PREVIOUS] = float(best_class)
    x[3:] = np.maximum(x[3:], p)
    if x[_STOPPED] == 0.0 and reaches_stop(p, best_class, stop_probability, stop_class):
        x[_STOPPED], x[_T_STOP] = 1.0, t
    return x


def reaches_stop(probabilities, best_class: int, stop_probability: float, stop_class=None) -> bool:
    """Whether these probabilities end a run: the stop class's (``stop_class``, see
    :func:`supervisor_update`; None: the most probable class) reaches ``stop_probability``."""
    watched = int(best_class) if stop_class is None else int(stop_class)
    return bool(watched >= 0 and probabilities[watched] >= stop_probability)


def restart_signal(previous_class: float, best_class: float) -> float:
    """1 when the best class differs from the one of the previous update (none yet: 0)."""
    return 1.0 if (previous_class >= 0 and best_class != previous_class) else 0.0


class RecognitionSupervisor(LeafSystem):
    """Restart on class change, track the best probability per class, flag the stop.

    .. pydrake_system::

        name: RecognitionSupervisor
        input_ports:
        - probabilities
        - best_class
        output_ports:
        - restart
        - max_probabilities

    State (discrete, :func:`supervisor_initial_state`): [previous best class, stop flag,
    stop time, K max probabilities], advanced by :func:`supervisor_update`. ``restart``
    (:func:`restart_signal`) is 1 while the recognizer's best class differs from the one
    seen at the previous update (so the optimizer's update at the same instant restarts).
    ``stop_class``: see :func:`supervisor_update` (:func:`stop_class_index` makes it from a
    stop rule); None, the default, stops on the most probable class.
    """

    def __init__(self, *, num_classes, period_sec, stop_probability, stop_class=None):
        super().__init__()
        self._k = int(num_classes)
        self._p_stop = float(stop_probability)
        if stop_class is not None and not -1 <= int(stop_class) < self._k:
            raise ValueError(f"stop_class must be None, -1 or a class index below {self._k}, got {stop_class!r}")
        self._stop_class = None if stop_class is None else int(stop_class)
        self._probabilities = self.DeclareVectorInputPort("probabilities", self._k)
        self._best = self.DeclareVectorInputPort("best_class", 1)
        self._state = self.DeclareDiscreteState(supervisor_initial_state(self._k))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec, 0.0, self._update)
        self.DeclareVectorOutputPort("restart", 1, self._calc_restart)
        self.DeclareVectorOutputPort("max_probabilities", self._k, self._calc_max,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _next_state(self, context) -> np.ndarray:
        """The state after an update at the context's time (the context is not changed)."""
        return supervisor_update(context.get_discrete_state(self._state).get_value(),
                                 self._probabilities.Eval(context), int(self._best.Eval(context)[0]),
                                 context.get_time(), self._p_stop, self._stop_class)

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state).SetFromVector(self._next_state(context))

    def _calc_restart(self, context, output):
        previous = context.get_discrete_state(self._state).get_value()[_PREVIOUS]
        output.SetAtIndex(0, restart_signal(previous, self._best.Eval(context)[0]))

    def _calc_max(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[3:])

    def stop_class(self):
        """The class index whose probability stops the run, -1 for none, None for the best."""
        return self._stop_class

    def stopped(self, context):
        """(stopped?, stop time or None)."""
        return _stop_of(context.get_discrete_state(self._state).get_value())

    def final_outcome(self, context):
        """(stopped?, stop time or None, (K,) max probabilities) after the update due at the
        context's time, which ``Simulator.AdvanceTo`` leaves pending at a run's end (the
        context is not changed).

        Each update judges the recognizer's output, which its own update at the same instant
        has not refreshed yet: the measurement of the previous instant. So the measurement of
        a run's last instant inside its budget is judged by the update due at the budget's end;
        without it a run whose object reaches 95% in that measurement would count as a failure.
        """
        x = self._next_state(context)
        return (*_stop_of(x), x[3:].copy())


def _stop_of(state):
    """(stopped?, stop time or None) of a supervisor state."""
    return bool(state[_STOPPED]), (float(state[_T_STOP]) if state[_STOPPED] else None)
