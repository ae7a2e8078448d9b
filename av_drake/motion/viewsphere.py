"""Integrate a 2-D tangential velocity into a camera pose on a viewsphere.

The extremum-seeking controller commands a velocity (2,) in m/s *at the sphere*, along
the camera's image axes.  This module turns it into the direction of the camera on a
sphere of radius ``r`` around a target point, and from that into the desired camera pose
``X_WC_desired`` (upright, optical axis through the centre).

State representation and why it cannot drift
--------------------------------------------
The state is the pair (azimuth, elevation) and nothing else.  The pose is *computed*
from it by :func:`av_drake.spatial.viewsphere_pose` every time, so the camera is on the
sphere and looks at the centre by construction, and the camera's roll about its optical
axis is not a state at all (the camera is always upright: ``x_C`` horizontal).  Roll
therefore can neither drift nor spin, whatever the velocity history.

With ``d = (cos el cos az, cos el sin az, sin el)`` and the upright camera, ``+x_C`` is
the azimuth direction and ``+y_C`` the direction of decreasing elevation, so a velocity
``(v_x, v_y)`` gives the rates::

    d(az)/dt = v_x / (r cos el)        d(el)/dt = -v_y / r

Singularities at the poles
--------------------------
At ``el = +-pi/2`` the azimuth is undefined, ``1 / cos el`` is infinite and an upright
camera looking straight down (or up) has no defined ``x_C``.  The elevation is therefore
always kept inside limits that lie strictly inside ``(-pi/2, pi/2)`` (checked at
construction).  Inside them the azimuth rate is bounded by ``|v_x| / (r cos el_max)``:
near a limit a fixed tangential speed sweeps the azimuth faster, which is the geometric
truth, not an error.  At a limit, the elevation component pushing outwards is dropped
(the camera slides along the limit circle); the azimuth component is kept.  With
``azimuth_limits`` the azimuth is clamped the same way.  A step that would pass a limit
is cut to end on it, and the feed-forward velocity ``V_WC_desired`` is cut the same way,
so the arm is not told to keep moving past it.  This clamp is the last line of defence
only: the objective's workspace barrier (:mod:`av_drake.control.objective`) is meant to
turn the optimizer back before a bound (:func:`viewsphere_margins` gives it the distances).

The azimuth is *not* wrapped: it is a continuous (unbounded) angle, so a workspace
barrier or a plot reading ``viewsphere_coordinates`` never sees a jump of 2 pi.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from av_drake._checks import check_period, is_real
from av_drake.spatial import viewsphere_coordinates, viewsphere_pose

#: Elevation limits must keep this far (rad) from the poles, where the azimuth is undefined.
POLE_MARGIN = 1e-3

DEFAULT_ELEVATION_LIMITS = (0.0, float(np.deg2rad(80.0)))


@dataclass(frozen=True)
class ViewsphereIntegratorParams:
    """Parameters of :class:`ViewsphereIntegrator`.

    Attributes
    ----------
    center : (3,) tuple of float
        Target point in the world (m); the camera's optical axis passes through it.
    radius : float
        Sphere radius (m), > 0.
    initial_azimuth, initial_elevation : float
        Initial direction (rad); the elevation must be inside ``elevation_limits``.
    elevation_limits : (2,) tuple of float
        ``(lo, hi)`` in rad with ``-pi/2 < lo <= hi < pi/2`` (see the module notes).
    azimuth_limits : (2,) tuple of float or None
        ``(lo, hi)`` in rad (unwrapped, lo < hi): the azimuth is clamped to it like the
        elevation; None (the default) leaves the azimuth free.
    period_sec : float
        Update period (s), > 0.
    """

    center: tuple[float, float, float]
    radius: float
    initial_azimuth: float = float(np.pi)
    initial_elevation: float = float(np.deg2rad(30.0))
    elevation_limits: tuple[float, float] = DEFAULT_ELEVATION_LIMITS
    period_sec: float = 0.01
    azimuth_limits: tuple[float, float] | None = None

    def __post_init__(self):
        center = np.asarray(self.center, dtype=float)
        if center.shape != (3,) or not np.all(np.isfinite(center)):
            raise ValueError(f"center must be 3 finite numbers, got {self.center!r}")
        object.__setattr__(self, "center", tuple(float(c) for c in center))
        if not (is_real(self.radius) and np.isfinite(self.radius) and self.radius > 0.0):
            raise ValueError(f"radius must be positive and finite, got {self.radius!r}")
        check_period(self.period_sec)
        limits = tuple(float(x) for x in np.asarray(self.elevation_limits, float).ravel())
        if len(limits) != 2:
            raise ValueError(f"elevation_limits must be (lo, hi), got {self.elevation_limits!r}")
        lo, hi = limits
        if not lo <= hi:
            raise ValueError(
                f"elevation_limits must satisfy lo <= hi, got {self.elevation_limits!r}"
            )
        pole = np.pi / 2 - POLE_MARGIN
        if not (-pole <= lo and hi <= pole):
            raise ValueError(
                f"elevation_limits must lie inside (-pi/2, pi/2) by {POLE_MARGIN} rad "
                f"(the azimuth is undefined at the poles), got {self.elevation_limits!r}"
            )
        object.__setattr__(self, "elevation_limits", limits)
        if not np.isfinite(self.initial_azimuth):
            raise ValueError(f"initial_azimuth must be finite, got {self.initial_azimuth!r}")
        if self.azimuth_limits is not None:
            az = tuple(float(x) for x in np.asarray(self.azimuth_limits, float).ravel())
            if len(az) != 2 or not (np.all(np.isfinite(az)) and az[0] < az[1]):
                raise ValueError(f"azimuth_limits must be finite (lo, hi) with lo < hi, got {self.azimuth_limits!r}")
            if not az[0] <= self.initial_azimuth <= az[1]:
                raise ValueError(f"initial_azimuth={self.initial_azimuth!r} is outside azimuth_limits={az!r}")
            object.__setattr__(self, "azimuth_limits", az)
        if not lo <= self.initial_elevation <= hi:
            raise ValueError(
                f"initial_elevation={self.initial_elevation!r} is outside "
                f"elevation_limits={limits!r}"
            )


def _limited_rate(x: float, rate: float, limits, dt) -> float:
    """The rate kept inside ``limits``: 0 outwards at a limit; with ``dt``, also at most what
    reaches the limit in one step (so a step lands on it, and the feed-forward agrees)."""
    lo, hi = limits
    if (x >= hi and rate > 0.0) or (x <= lo and rate < 0.0):
        return 0.0
    if dt is not None:
        return float(np.clip(x + dt * rate, lo, hi) - x) / dt
    return rate


def viewsphere_rates(
    elevation: float, velocity, radius: float, elevation_limits: tuple[float, float], *,
    azimuth: float | None = None, azimuth_limits: tuple[float, float] | None = None, dt: float | None = None,
) -> tuple[float, float]:
    """Angular rates of the direction for a tangential velocity.

    Parameters
    ----------
    elevation : float
        Current elevation (rad), inside ``elevation_limits``.
    velocity : (2,) array_like
        ``(v_x, v_y)`` in m/s at the sphere along the camera's x and y axes.
    radius : float
        Sphere radius (m).
    elevation_limits : (lo, hi)
        At a limit, an elevation rate pointing outwards is set to zero.
    azimuth, azimuth_limits : float, (lo, hi), optional
        The same clamp for the azimuth (both or neither).
    dt : float, optional
        Step length (s): each rate is also cut so that one step of it ends on its limit
        rather than past it (the clamp of :func:`viewsphere_step`, and the feed-forward
        velocity of :class:`ViewsphereIntegrator` consistent with it).

    Returns
    -------
    azimuth_rate, elevation_rate : float
        rad/s.  Non-finite velocities give ``(0, 0)`` so that NaN never reaches a pose.
    """
    v = np.asarray(velocity, dtype=float).reshape(-1)
    if v.shape != (2,):
        raise ValueError(f"velocity must have 2 entries, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        return 0.0, 0.0
    azimuth_rate = v[0] / (radius * np.cos(elevation))
    elevation_rate = _limited_rate(elevation, -v[1] / radius, elevation_limits, dt)
    if azimuth_limits is not None:
        azimuth_rate = _limited_rate(azimuth, azimuth_rate, azimuth_limits, dt)
    return float(azimuth_rate), float(elevation_rate)


def viewsphere_step(
    azimuth: float,
    elevation: float,
    velocity,
    radius: float,
    dt: float,
    elevation_limits: tuple[float, float],
    azimuth_limits: tuple[float, float] | None = None,
) -> tuple[float, float]:
    """One explicit-Euler step of the direction, clamped to its limits (the azimuth only
    with ``azimuth_limits``): the last line of defence behind the workspace barrier.

    Returns the new ``(azimuth, elevation)`` in rad (azimuth unwrapped).
    """
    azimuth_rate, elevation_rate = viewsphere_rates(
        elevation, velocity, radius, elevation_limits, azimuth=azimuth, azimuth_limits=azimuth_limits, dt=dt)
    lo, hi = elevation_limits
    new_elevation = float(np.clip(elevation + dt * elevation_rate, lo, hi))
    new_azimuth = azimuth + dt * azimuth_rate
    if azimuth_limits is not None:
        new_azimuth = float(np.clip(new_azimuth, *azimuth_limits))
    return float(new_azimuth), new_elevation


def viewsphere_margins(azimuth: float, elevation: float, radius: float, elevation_limits, azimuth_limits) -> np.ndarray:
    """Distances (4,) in m along the sphere from the direction to its bounds.

    ``[r (el - el_lo), r (el_hi - el), r cos(el) (az - az_lo), r cos(el) (az_hi - az)]``:
    the path length to each bound moving straight at it (along a meridian, or along the
    latitude circle), the unit in which the optimizer's speed is given; negative past a
    bound. These are the ``workspace`` values of the objective's barrier.
    """
    el_lo, el_hi = elevation_limits
    az_lo, az_hi = azimuth_limits
    ce = np.cos(elevation)
    return radius * np.array([elevation - el_lo, el_hi - elevation, ce * (azimuth - az_lo), ce * (az_hi - azimuth)])


class ViewsphereMargins(LeafSystem):
    """Distances to the workspace bounds along the sphere (:func:`viewsphere_margins`).

    .. pydrake_system::

        name: ViewsphereMargins
        input_ports:
        - viewsphere_coordinates
        output_ports:
        - margins

    ``viewsphere_coordinates`` (2): (azimuth, elevation) in rad; ``margins`` (4): m, in the
    order elevation low, elevation high, azimuth low, azimuth high.
    """

    BOUND_NAMES = ("elevation_lo", "elevation_hi", "azimuth_lo", "azimuth_hi")

    def __init__(self, *, radius: float, elevation_limits, azimuth_limits):
        super().__init__()
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be positive and finite, got {radius!r}")
        self._args = (float(radius), tuple(map(float, elevation_limits)), tuple(map(float, azimuth_limits)))
        for name, (lo, hi) in (("elevation_limits", self._args[1]), ("azimuth_limits", self._args[2])):
            if not lo < hi:
                raise ValueError(f"{name} must satisfy lo < hi, got {(lo, hi)!r}")
        self._coordinates = self.DeclareVectorInputPort(name="viewsphere_coordinates", size=2)
        self.DeclareVectorOutputPort(name="margins", size=4, calc=self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        azimuth, elevation = self._coordinates.Eval(context)
        output.SetFromVector(viewsphere_margins(azimuth, elevation, *self._args))


def viewsphere_spatial_velocity(
    radius: float, azimuth: float, elevation: float, azimuth_rate: float, elevation_rate: float
) -> np.ndarray:
    """Spatial velocity (6,) ``[w_WC; v_WC]`` in W of the upright viewsphere camera.

    The camera frame is ``R_z(az)`` followed by a tilt about the horizontal azimuth
    direction ``e_az = (-sin az, cos az, 0)`` (which is ``x_C``), so its angular velocity
    is ``w = az_dot * z_W - el_dot * e_az``; its origin moves with ``r * d_dot``.
    """
    ca, sa = np.cos(azimuth), np.sin(azimuth)
    ce, se = np.cos(elevation), np.sin(elevation)
    e_az = np.array([-sa, ca, 0.0])
    e_el = np.array([-se * ca, -se * sa, ce])
    w = azimuth_rate * np.array([0.0, 0.0, 1.0]) - elevation_rate * e_az
    v = radius * (azimuth_rate * ce * e_az + elevation_rate * e_el)
    return np.concatenate([w, v])


class ViewsphereIntegrator(LeafSystem):
    """Camera direction on a viewsphere, driven by a tangential velocity.

    .. pydrake_system::

        name: ViewsphereIntegrator
        input_ports:
        - velocity
        output_ports:
        - X_WC_desired
        - V_WC_desired
        - viewsphere_coordinates

    ============================  =========================================================
    port                          meaning
    ============================  =========================================================
    ``velocity`` (2)              m/s at the sphere along the camera's x and y axes
    ``X_WC_desired`` (abstract)   RigidTransform of the upright camera at the state's
                                  direction, optical axis through ``center``
    ``V_WC_desired`` (6)          ``[w; v]`` in W: the velocity of ``X_WC_desired`` under
                                  the current input (feed-forward for differential IK)
    ``viewsphere_coordinates``    (azimuth, elevation) in rad, the discrete state
    (2)
    ============================  =========================================================

    State: discrete ``(azimuth, elevation)``, updated every ``period_sec`` by
    :func:`viewsphere_step`.  See the module docstring for why this cannot drift in roll
    and how the poles are avoided.
    """

    def __init__(
        self,
        center,
        radius: float,
        *,
        initial_azimuth: float = float(np.pi),
        initial_elevation: float = float(np.deg2rad(30.0)),
        elevation_limits: tuple[float, float] = DEFAULT_ELEVATION_LIMITS,
        period_sec: float = 0.01,
        azimuth_limits: tuple[float, float] | None = None,
    ):
        super().__init__()
        self._params = ViewsphereIntegratorParams(
            center=center,
            radius=radius,
            initial_azimuth=initial_azimuth,
            initial_elevation=initial_elevation,
            elevation_limits=elevation_limits,
            period_sec=period_sec,
            azimuth_limits=azimuth_limits,
        )
        p = self._params
        self._center = np.array(p.center)
        self._velocity = self.DeclareVectorInputPort(name="velocity", size=2)
        self._state_index = self.DeclareDiscreteState(
            np.array([p.initial_azimuth, p.initial_elevation])
        )
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=p.period_sec, offset_sec=0.0, update=self._update
        )
        self.DeclareAbstractOutputPort(
            name="X_WC_desired",
            alloc=lambda: AbstractValue.Make(RigidTransform()),
            calc=self._calc_pose,
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(
            name="V_WC_desired",
            size=6,
            calc=self._calc_spatial_velocity,
            prerequisites_of_calc={self.xd_ticket(), self._velocity.ticket()},
        )
        self.DeclareStateOutputPort(name="viewsphere_coordinates", state_index=self._state_index)

    @classmethod
    def from_camera_position(
        cls,
        center,
        p_WC,
        *,
        elevation_limits: tuple[float, float] = DEFAULT_ELEVATION_LIMITS,
        period_sec: float = 0.01,
    ) -> "ViewsphereIntegrator":
        """Sphere through the camera position ``p_WC`` (3,) or a RigidTransform ``X_WC``.

        The radius is the distance to ``center`` and the initial direction that of the
        camera, e.g. taken from the station's home pose.  Only the position is used: the
        camera is re-aimed at the centre (upright).
        """
        if isinstance(p_WC, RigidTransform):
            p_WC = p_WC.translation()
        p = np.asarray(p_WC, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"p_WC must be 3 finite numbers, got {p_WC!r}")
        azimuth, elevation, radius = viewsphere_coordinates(p, center)
        return cls(
            center,
            radius,
            initial_azimuth=azimuth,
            initial_elevation=elevation,
            elevation_limits=elevation_limits,
            period_sec=period_sec,
        )

    @property
    def params(self) -> ViewsphereIntegratorParams:
        """The (validated) parameters."""
        return self._params

    def set_coordinates(self, context: Context, azimuth: float, elevation: float) -> None:
        """Place the camera at (azimuth, elevation) in ``context`` (e.g. to restart a run)."""
        lo, hi = self._params.elevation_limits
        if not np.isfinite(azimuth):
            raise ValueError(f"azimuth must be finite, got {azimuth!r}")
        az_limits = self._params.azimuth_limits
        if az_limits is not None and not az_limits[0] <= azimuth <= az_limits[1]:
            raise ValueError(f"azimuth={azimuth!r} is outside azimuth_limits={az_limits!r}")
        if not lo <= elevation <= hi:
            raise ValueError(
                f"elevation={elevation!r} is outside elevation_limits={(lo, hi)!r}"
            )
        context.SetDiscreteState(self._state_index, np.array([azimuth, elevation]))

    def _coordinates(self, context: Context) -> np.ndarray:
        return context.get_discrete_state(self._state_index).get_value()

    def _update(self, context: Context, discrete_state) -> None:
        p = self._params
        azimuth, elevation = self._coordinates(context)
        new = viewsphere_step(
            azimuth,
            elevation,
            self._velocity.Eval(context),
            p.radius,
            p.period_sec,
            p.elevation_limits,
            p.azimuth_limits,
        )
        discrete_state.set_value(self._state_index, np.array(new))

    def _calc_pose(self, context: Context, output: AbstractValue) -> None:
        azimuth, elevation = self._coordinates(context)
        output.set_value(viewsphere_pose(self._center, self._params.radius, azimuth, elevation))

    def _calc_spatial_velocity(self, context: Context, output: BasicVector) -> None:
        p = self._params
        azimuth, elevation = self._coordinates(context)
        velocity = self._velocity.Eval(context)
        rates = viewsphere_rates(elevation, velocity, p.radius, p.elevation_limits, azimuth=azimuth,
                                 azimuth_limits=p.azimuth_limits, dt=p.period_sec)
        output.SetFromVector(viewsphere_spatial_velocity(p.radius, azimuth, elevation, *rates))
