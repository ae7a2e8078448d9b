"""Baseline camera-motion strategies with the optimizer's port interface.

Each produces a 2-D tangential ``velocity`` (m/s at the viewsphere) and a ``cycles``
count like ``NnEsc``, so an experiment swaps them in by name:

* ``Passive``: never moves (the initial view only).
* ``RandomWalk``: constant speed, heading re-drawn at random every ``hold_sec``
  (a correlated random walk on the viewsphere), seeded; ignores the objective.
* ``ViewpointSweep``: a discrete next-best-view sweep: visits a fixed list of
  viewsphere viewpoints in order at constant speed (the supervisor stops the run at
  95%, as for every strategy).
"""

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from av_drake._checks import check_number, check_period


class Passive(LeafSystem):
    """The camera stays where it is: zero velocity, whatever the objective.

    The baselines share the optimizers' interface; their ``objective`` and ``restart`` inputs
    are read by nothing (unconnected is fine).

    .. pydrake_system::

        name: Passive
        input_ports:
        - objective (optional)
        - restart (optional)
        output_ports:
        - velocity
        - cycles
    """

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("objective", 1)
        self.DeclareVectorInputPort("restart", 1)
        self.DeclareVectorOutputPort("velocity", 2, lambda c, o: o.SetFromVector(np.zeros(2)))
        self.DeclareVectorOutputPort("cycles", 1, lambda c, o: o.SetAtIndex(0, 0.0))


class RandomWalk(LeafSystem):
    """Random-heading velocity at constant speed.

    .. pydrake_system::

        name: RandomWalk
        input_ports:
        - objective (optional)
        - restart (optional)
        output_ports:
        - velocity
        - cycles

    The heading is discrete state, re-drawn every ``hold_sec`` from a turn of at most
    ``max_turn`` radians (uniform), using a seeded generator whose state is the
    update count in the Context (heading_k depends only on seed and k).
    """

    def __init__(self, *, speed, period_sec, seed=0, hold_sec=1.0, max_turn=np.pi / 2, initial_heading=0.0):
        super().__init__()
        check_period(period_sec)
        for name, value in (("speed", speed), ("hold_sec", hold_sec)):
            check_number(f"RandomWalk {name}", value, 0.0, open_lo=True)
        check_number("RandomWalk seed", seed, 0, integer=True)  # numpy's generators take seeds >= 0
        check_number("RandomWalk max_turn", max_turn, 0.0, math.pi)
        check_number("RandomWalk initial_heading", initial_heading)
        self._speed = float(speed)
        self._seed = int(seed)
        self._max_turn = float(max_turn)
        self.DeclareVectorInputPort("objective", 1)
        self.DeclareVectorInputPort("restart", 1)
        self._state = self.DeclareDiscreteState(np.array([float(initial_heading), 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(hold_sec, hold_sec, self._update)
        self.DeclareVectorOutputPort("velocity", 2, self._calc_velocity,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("cycles", 1, lambda c, o: o.SetAtIndex(0, 0.0))

    def _update(self, context, discrete_state):
        heading, k = context.get_discrete_state(self._state).get_value()
        turn = np.random.default_rng([self._seed, int(k)]).uniform(-self._max_turn, self._max_turn)
        discrete_state.get_mutable_vector(self._state).SetFromVector([heading + turn, k + 1])

    def _calc_velocity(self, context, output):
        heading = context.get_discrete_state(self._state).get_value()[0]
        output.SetFromVector(self._speed * np.array([np.cos(heading), np.sin(heading)]))


def sweep_viewpoints(azimuth0, elevation0, *, azimuth_span, elevation_limits, n_azimuth=5, n_elevation=2):
    """A fixed boustrophedon list of (azimuth, elevation) viewpoints around the start view."""
    lo, hi = elevation_limits
    elevations = np.linspace(lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo), n_elevation)
    azimuths = azimuth0 + np.linspace(-azimuth_span, azimuth_span, n_azimuth)
    points = []
    for i, el in enumerate(elevations):
        row = azimuths if i % 2 == 0 else azimuths[::-1]
        points += [(float(az), float(el)) for az in row]
    # Start with the viewpoint nearest to the initial view.
    start = int(np.argmin([np.hypot(a - azimuth0, e - elevation0) for a, e in points]))
    return points[start:] + points[:start]


class ViewpointSweep(LeafSystem):
    """Moves through a fixed list of viewpoints at constant speed.

    .. pydrake_system::

        name: ViewpointSweep
        input_ports:
        - objective (optional)
        - restart (optional)
        - viewsphere_coordinates
        output_ports:
        - velocity
        - cycles

    ``viewsphere_coordinates`` is (azimuth, elevation) of the camera; the velocity
    points at the current target viewpoint (tangential m/s with +x_C = increasing
    azimuth, +y_C = decreasing elevation).  When within ``tolerance`` rad of it, the
    target index (discrete state) advances; after the last viewpoint the camera
    holds still.
    """

    def __init__(self, *, viewpoints, radius, speed, period_sec, tolerance=0.03):
        super().__init__()
        points = np.asarray(viewpoints, float)
        if points.ndim != 2 or points.shape[0] == 0 or points.shape[1] != 2 or not np.all(np.isfinite(points)):
            raise ValueError(f"ViewpointSweep viewpoints must be one or more finite (azimuth, elevation) pairs (rad), "
                             f"got shape {points.shape}")
        check_period(period_sec)
        for name, value in (("radius", radius), ("speed", speed), ("tolerance", tolerance)):
            check_number(f"ViewpointSweep {name}", value, 0.0, open_lo=True)
        self._points = points
        self._radius = float(radius)
        self._speed = float(speed)
        self._tol = float(tolerance)
        self.DeclareVectorInputPort("objective", 1)
        self.DeclareVectorInputPort("restart", 1)
        self._coords = self.DeclareVectorInputPort("viewsphere_coordinates", 2)
        self._state = self.DeclareDiscreteState(np.zeros(1))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec, 0.0, self._update)
        self.DeclareVectorOutputPort("velocity", 2, self._calc_velocity)
        self.DeclareVectorOutputPort("cycles", 1, lambda c, o: o.SetAtIndex(0, 0.0))

    def _target(self, context):
        k = int(context.get_discrete_state(self._state).get_value()[0])
        return k, (self._points[k] if k < len(self._points) else None)

    def _update(self, context, discrete_state):
        k, target = self._target(context)
        if target is None:
            return
        az, el = self._coords.Eval(context)
        if np.hypot((target[0] - az) * np.cos(el), target[1] - el) < self._tol:
            discrete_state.get_mutable_vector(self._state).SetAtIndex(0, k + 1)

    def _calc_velocity(self, context, output):
        _, target = self._target(context)
        if target is None:
            output.SetFromVector(np.zeros(2))
            return
        az, el = self._coords.Eval(context)
        # Tangential displacement (m) along +x_C (azimuth) and +y_C (down in elevation).
        d = self._radius * np.array([(target[0] - az) * np.cos(el), -(target[1] - el)])
        n = np.linalg.norm(d)
        output.SetFromVector(np.zeros(2) if n < 1e-9 else self._speed * d / n)
