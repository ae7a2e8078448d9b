"""Camera velocity -> joint velocity: viewsphere integration, camera differential IK, the ESC search
wiring, and the manipulability null-space controller of the learning method."""

from av_drake.motion.camera_diff_ik import CameraDiffIK, CameraDiffIKParams, solve_camera_ik
from av_drake.motion.esc_search import EscSearch, add_esc_search, initial_heading, rotation_2d
from av_drake.motion.manipulability import ManipulabilityNullSpace, ManipulabilityNullSpaceParams
from av_drake.motion.viewsphere import ViewsphereIntegrator, ViewsphereIntegratorParams, ViewsphereMargins

__all__ = ["CameraDiffIK", "CameraDiffIKParams", "EscSearch", "ManipulabilityNullSpace",
           "ManipulabilityNullSpaceParams", "ViewsphereIntegrator", "ViewsphereIntegratorParams",
           "ViewsphereMargins", "add_esc_search", "initial_heading", "rotation_2d", "solve_camera_ik"]
