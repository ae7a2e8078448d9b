"""Viewsphere geometry shared by every layer (pure numpy + Drake math types).

Conventions
-----------
World W: z up.  A point on the viewsphere of radius ``r`` around centre ``c`` is
``c + r * d(azimuth, elevation)`` with::

    d = (cos(el) cos(az), cos(el) sin(az), sin(el))

The camera frame C follows Drake's (and OpenCV's) convention: +z is the optical
axis, +x points right in the image, +y points down.  A camera "on the viewsphere"
looks at the centre (z_C = -d) and is upright (x_C horizontal, the world's up
appears up in the image).  For such a camera, moving along +x_C increases the
azimuth and moving along +y_C decreases the elevation.
"""

import math

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

_UP = np.array([0.0, 0.0, 1.0])


def viewsphere_direction(azimuth: float, elevation: float) -> np.ndarray:
    """Unit vector (3,) from the centre to the camera."""
    ce = np.cos(elevation)
    return np.array([ce * np.cos(azimuth), ce * np.sin(azimuth), np.sin(elevation)])


def viewsphere_coordinates(p_WC, center) -> tuple[float, float, float]:
    """Return (azimuth, elevation, radius) of the point ``p_WC`` (3,) about ``center``."""
    v = np.asarray(p_WC, float) - np.asarray(center, float)
    r = float(np.linalg.norm(v))
    if r == 0.0:
        raise ValueError("camera position coincides with the viewsphere centre")
    azimuth = float(np.arctan2(v[1], v[0]))
    elevation = float(np.arcsin(np.clip(v[2] / r, -1.0, 1.0)))
    return azimuth, elevation, r


def look_at(p_WC, target, up=_UP) -> RigidTransform:
    """Pose X_WC of an upright camera at ``p_WC`` whose optical axis passes through ``target``.

    Raises ValueError when the camera is at the target or looks straight along ``up``.
    """
    p = np.asarray(p_WC, float)
    z = np.asarray(target, float) - p
    n = np.linalg.norm(z)
    if n == 0.0:
        raise ValueError("look_at: camera position equals the target")
    z = z / n
    x = np.cross(z, np.asarray(up, float))
    nx = np.linalg.norm(x)
    if nx < 1e-9:
        raise ValueError("look_at: optical axis is parallel to the up vector")
    x = x / nx
    y = np.cross(z, x)
    R = RotationMatrix(np.column_stack([x, y, z]))
    return RigidTransform(R, p)


def viewsphere_pose(center, radius: float, azimuth: float, elevation: float) -> RigidTransform:
    """Pose X_WC of the upright camera on the viewsphere at (azimuth, elevation), both in radians."""
    if not radius > 0.0:
        raise ValueError(f"viewsphere radius must be positive, got {radius!r}")
    if not (math.isfinite(azimuth) and math.isfinite(elevation)):
        raise ValueError(f"viewsphere azimuth and elevation must be finite, got {azimuth!r}, {elevation!r}")
    if abs(elevation) > 0.5 * math.pi:
        raise ValueError(f"viewsphere elevation is in radians, within [-pi/2, pi/2]; got {elevation!r} "
                         f"(degrees? use math.radians)")
    c = np.asarray(center, float)
    return look_at(c + radius * viewsphere_direction(azimuth, elevation), c)


def steps_outside_workspace(p_WC, center, elevation_limits, azimuth_limits) -> int:
    """How many of the positions ``p_WC`` (N, 3) lie outside a viewsphere workspace.

    A position is outside when its elevation about ``center`` (3,) is below
    ``elevation_limits[0]`` or above ``elevation_limits[1]``, or its azimuth lies outside
    ``azimuth_limits`` = (lo, hi) (rad, lo < hi, hi - lo < 2 pi).  The measured azimuth
    (``atan2``, in (-pi, pi]) is first unwrapped to the turn nearest the interval's middle,
    so an interval such as (95, 265) deg works as written.  Being exactly on a bound is
    inside.  Returns 0 for no positions.
    """
    p = np.asarray(p_WC, float).reshape(-1, 3)
    if p.shape[0] == 0:
        return 0
    el_lo, el_hi = (float(v) for v in elevation_limits)
    az_lo, az_hi = (float(v) for v in azimuth_limits)
    if not (el_lo < el_hi and az_lo < az_hi and az_hi - az_lo < 2.0 * np.pi):
        raise ValueError(f"need elevation lo < hi and azimuth lo < hi < lo + 2 pi, got "
                         f"{tuple(elevation_limits)!r}, {tuple(azimuth_limits)!r}")
    v = p - np.asarray(center, float).reshape(1, 3)
    r = np.linalg.norm(v, axis=1)
    if np.any(r == 0.0) or not np.all(np.isfinite(r)):
        raise ValueError("a camera position coincides with the viewsphere centre or is not finite")
    elevation = np.arcsin(np.clip(v[:, 2] / r, -1.0, 1.0))
    middle = 0.5 * (az_lo + az_hi)
    azimuth = middle + np.angle(np.exp(1j * (np.arctan2(v[:, 1], v[:, 0]) - middle)))
    outside = (elevation < el_lo) | (elevation > el_hi) | (azimuth < az_lo) | (azimuth > az_hi)
    return int(np.count_nonzero(outside))
