"""Where things stand in the two UR5 cells and the iiwa cell: robot models and base poses,
the turntable and its riser.

The recognition cell follows issue #13's reach study (``results/reach/README.md``): the UR5
hangs from a ceiling frame with its pan axis through the turntable, so the pan joint alone
circles the object and the wrist camera reaches elevation 0-80 deg at every azimuth.  The
grasping cell (:mod:`av_drake.station.grasp_station`, :data:`GRASP_CELL`) hangs its UR5 from
the same ceiling frame (issue #14: the side views of tall objects, below the upright arm's
30 deg, and the grasp approach from them).  ``GRASP_ROBOT_SPECS`` and ``GRASP_PLATFORM_XY``
are the former upright grasping cell, the reach study's "before" cell (``tools/reach_map.py``'s
default).
"""

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

# The recognition cell.  The riser puts even a low object's centre at least 0.155 m above the
# table and the shoulder 0.63-0.71 m above the centre for the built-in objects, the window in
# which the study's arm reaches elevation 0 without the wrist meeting the table.
PLATFORM_XY = np.array([0.0, 0.0])  # table centre, under the UR5's pan axis
PLATFORM_RISER_HEIGHT = 0.08  # m, the platform's bottom above the table top
PLATFORM_DISC_HEIGHT = 0.03  # models/scene/platform.sdf: platform_top above the model frame
PLATFORM_TOP_Z = PLATFORM_RISER_HEIGHT + PLATFORM_DISC_HEIGHT
PLATFORM_RADIUS = 0.12  # models/scene/platform.sdf (the riser has the same radius)
UR5_CEILING_XYZ = (0.0, 0.0, 0.95)  # base_link (the flange face of the base) above the table centre
# The former upright grasping cell (the reach study's "before"): the UR5 on the table at the
# origin, the turntable at (0.6, 0) on the table top.  The grasping cell is GRASP_CELL below.
GRASP_PLATFORM_XY = np.array([0.6, 0.0])
# The textured lab wall (``scenario.backdrop``): its centre in the world, facing +x (the camera).
BACKDROP_XYZ = np.array([-0.9, 0.0, 0.75])


@dc.dataclass(frozen=True)
class RobotSpec:
    """What the station needs to know of an arm model."""

    urdf: str  # relative to models_dir()
    base_link: str
    home_q: tuple
    camera_frame: str = ""  # eye-in-hand camera frame; empty = fixed external camera
    object_mount: str = ""  # frame where a held object is welded; empty = object on platform
    base_xyz: tuple = (0.0, 0.0, 0.0)  # base_link's origin in the world (m)
    base_rpy_deg: tuple = (0.0, 0.0, 0.0)  # base_link's roll, pitch, yaw in the world (deg)
    base_mount: str = ""  # visual-only model (relative to models_dir()) welded at base_xyz, unrotated

    def X_WB(self) -> RigidTransform:
        """World pose of ``base_link``."""
        return RigidTransform(RollPitchYaw(np.deg2rad(self.base_rpy_deg)), np.asarray(self.base_xyz, float))


ROBOT_SPECS = {
    # Ceiling mount: base_link 0.95 m above the table centre, flange down (roll 180 deg).
    # Home: the webcam looks at the platform from azimuth pi, elevation 45 deg, 0.35 m, on
    # the branch that circles the object with the pan joint (the reach study's home solution
    # for the first built-in object; as an IK seed it gives every object's own solution on
    # the same branch).
    "ur5": RobotSpec(
        urdf="ur5/ur5.urdf",
        base_link="base_link",
        home_q=(0.303, 2.931, 2.132, -2.730, -1.783, 2.925),
        camera_frame="webcam",
        base_xyz=UR5_CEILING_XYZ,
        base_rpy_deg=(180.0, 0.0, 0.0),
        base_mount="scene/ceiling_mount.sdf",
    ),
    "iiwa": RobotSpec(
        urdf="iiwa/iiwa7_hand.urdf",
        base_link="iiwa_link_0",
        home_q=(0.0, 0.5, 0.0, -1.3, 0.0, 1.0, 0.0),
        object_mount="object_mount",
    ),
}

# The former upright grasping cell's UR5: upright on the table at the origin; home: the
# webcam looks down at the turntable at GRASP_PLATFORM_XY (azimuth pi, elevation 45 deg,
# 0.35 m) on the IK branch that reaches the widest viewsphere patch without folding into the table.
GRASP_ROBOT_SPECS = {
    "ur5": RobotSpec(
        urdf="ur5/ur5.urdf",
        base_link="base_link",
        home_q=(-0.484, -2.204, 2.354, -2.445, -1.237, -0.355),
        camera_frame="webcam",
    ),
}


@dc.dataclass(frozen=True)
class GraspCell:
    """Where the grasping cell's arm and turntable stand (:mod:`av_drake.station.grasp_station`).

    ``robot``: the UR5's RobotSpec (base pose, home posture); ``platform_xy`` (m): the
    turntable's centre on the table; ``riser_height`` (m): its riser (0 = on the table top).
    """

    robot: RobotSpec
    platform_xy: tuple
    riser_height: float

    def specs(self) -> dict:
        """``{"ur5": robot}``, the form ``home_positions`` takes."""
        return {"ur5": self.robot}


# The grasping cell (issue #14): the recognition cell's ceiling mount, the base 0.07 m lower
# and the turntable (on the same 0.08 m riser) 0.12 m off the pan axis, away from the search's
# home azimuth pi.  With the turntable under the pan axis (the recognition cell) the views
# above 55 deg elevation are reached but the grasp approach from them is not (the gripper
# cannot get down to an object right under the shoulder); here the camera reaches every view
# at 10-80 deg elevation, +-60 deg azimuth about pi, and the gripper the object's centre and
# the 10 cm lift from each of them (checked by IK for the six built-in grasp objects; the
# tests check a side view and a top view).  Home: the webcam at azimuth pi, elevation 45 deg,
# 0.35 m from the first built-in grasp object, on the pan-joint branch (solved from the
# recognition cell's home).
GRASP_CELL = GraspCell(
    robot=RobotSpec(
        urdf="ur5/ur5.urdf",
        base_link="base_link",
        home_q=(0.227, 2.835, 1.877, -2.370, -1.731, 2.980),
        camera_frame="webcam",
        base_xyz=(0.0, 0.0, 0.88),
        base_rpy_deg=(180.0, 0.0, 0.0),
        base_mount="scene/ceiling_mount.sdf",
    ),
    platform_xy=(-0.12, 0.0),
    riser_height=0.08,
)


def riser_sdf(height: float, radius: float = PLATFORM_RADIUS) -> str:
    """SDF of the turntable's riser: a cylinder (visual and collision), frame at its bottom centre."""
    if not (np.isfinite(height) and height > 0 and np.isfinite(radius) and radius > 0):
        raise ValueError(f"riser height and radius must be positive, got {height!r}, {radius!r}")
    geometry = f"<geometry><cylinder><radius>{radius:.9g}</radius><length>{height:.9g}</length></cylinder></geometry>"
    pose = f"<pose>0 0 {0.5 * height:.9g} 0 0 0</pose>"
    return f"""<?xml version="1.0"?>
<sdf version="1.7">
  <model name="platform_riser">
    <link name="platform_riser">
      <visual name="riser">{pose}{geometry}<material><diffuse>0.35 0.36 0.4 1.0</diffuse></material></visual>
      <collision name="riser">{pose}{geometry}</collision>
    </link>
  </model>
</sdf>
"""
