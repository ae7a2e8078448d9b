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
(the camera slides along the limit circle); the azimuth component is kept.

The azimuth is *not* wrapped: it is a continuous (unbounded) angle, so a workspace
barrier or a plot reading ``viewsphere_coordinates`` never sees a jump of 2 pi.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, LeafSystem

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
    period_sec : float
        Update period (s), > 0.
    """

    center: tuple[float, float, float]
    radius: float
    initial_azimuth: float = float(np.pi)
    initial_elevation: float = float(np.deg2rad(30.0))
    elevation_limits: tuple[float, float] = DEFAULT_ELEVATION_LIMITS
    period_sec: float = 0.01

    def __post_init__(self):
        center = np.asarray(self.center, dtype=float)
        if center.shape != (3,) or not np.all(np.isfinite(center)):
            raise ValueError(f"center must be 3 finite numbers, got {self.center!r}")
        object.__setattr__(self, "center", tuple(float(c) for c in center))
        if not (np.isfinite(self.radius) and self.radius > 0.0):
            raise ValueError(f"radius must be positive and finite, got {self.radius!r}")
        if not (np.isfinite(self.period_sec) and self.period_sec > 0.0):
            raise ValueError(f"period_sec must be positive, got {self.period_sec!r}")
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
        if not lo <= self.initial_elevation <= hi:
            raise ValueError(
                f"initial_elevation={self.initial_elevation!r} is outside "
                f"elevation_limits={limits!r}"
            )


def viewsphere_rates(
    elevation: float, velocity, radius: float, elevation_limits: tuple[float, float]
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
    lo, hi = elevation_limits
    azimuth_rate = v[0] / (radius * np.cos(elevation))
    elevation_rate = -v[1] / radius
    if (elevation >= hi and elevation_rate > 0.0) or (elevation <= lo and elevation_rate < 0.0):
        elevation_rate = 0.0
    return float(azimuth_rate), float(elevation_rate)


def viewsphere_step(
    azimuth: float,
    elevation: float,
    velocity,
    radius: float,
    dt: float,
    elevation_limits: tuple[float, float],
) -> tuple[float, float]:
    """One explicit-Euler step of the direction, elevation clamped to its limits.

    Returns the new ``(azimuth, elevation)`` in rad (azimuth unwrapped).
    """
    azimuth_rate, elevation_rate = viewsphere_rates(elevation, velocity, radius, elevation_limits)
    lo, hi = elevation_limits
    new_elevation = float(np.clip(elevation + dt * elevation_rate, lo, hi))
    return float(azimuth + dt * azimuth_rate), new_elevation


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
    ):
        super().__init__()
        self._params = ViewsphereIntegratorParams(
            center=center,
            radius=radius,
            initial_azimuth=initial_azimuth,
            initial_elevation=initial_elevation,
            elevation_limits=elevation_limits,
            period_sec=period_sec,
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

    def params(self) -> ViewsphereIntegratorParams:
        """The (validated) parameters."""
        return self._params

    def set_coordinates(self, context: Context, azimuth: float, elevation: float) -> None:
        """Place the camera at (azimuth, elevation) in ``context`` (e.g. to restart a run)."""
        lo, hi = self._params.elevation_limits
        if not np.isfinite(azimuth):
            raise ValueError(f"azimuth must be finite, got {azimuth!r}")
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
        )
        discrete_state.set_value(self._state_index, np.array(new))

    def _calc_pose(self, context: Context, output: AbstractValue) -> None:
        azimuth, elevation = self._coordinates(context)
        output.set_value(viewsphere_pose(self._center, self._params.radius, azimuth, elevation))

    def _calc_spatial_velocity(self, context: Context, output: BasicVector) -> None:
        p = self._params
        azimuth, elevation = self._coordinates(context)
        velocity = self._velocity.Eval(context)
        rates = viewsphere_rates(elevation, velocity, p.radius, p.elevation_limits)
        output.SetFromVector(viewsphere_spatial_velocity(p.radius, azimuth, elevation, *rates))
