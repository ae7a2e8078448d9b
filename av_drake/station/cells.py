"""Where things stand in the two UR5 cells and the iiwa cell: robot models and base poses,
the turntable and its riser.

The recognition cell follows issue #13's reach study (``results/reach/README.md``): the UR5
hangs from a ceiling frame with its pan axis through the turntable, so the pan joint alone
circles the object and the wrist camera reaches elevation 0-80 deg at every azimuth.  The
grasping cell (:mod:`av_drake.station.grasp_station`) keeps the upright UR5 on the table.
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
# The grasping cell (grasp_station.py) keeps its own upright geometry: the UR5 on the table
# at the origin, the turntable at (0.6, 0) on the table top.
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

# The grasping cell's UR5 (grasp_station.py): upright on the table at the origin; home: the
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
