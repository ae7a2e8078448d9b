"""Camera velocity -> joint velocity: viewsphere integration, camera differential IK, the ESC search wiring."""

from av_drake.motion.camera_diff_ik import CameraDiffIK, CameraDiffIKParams, solve_camera_ik
from av_drake.motion.esc_search import EscSearch, add_esc_search, initial_heading, rotation_2d
from av_drake.motion.viewsphere import ViewsphereIntegrator, ViewsphereIntegratorParams

__all__ = ["CameraDiffIK", "CameraDiffIKParams", "EscSearch", "ViewsphereIntegrator",
           "ViewsphereIntegratorParams", "add_esc_search", "initial_heading", "rotation_2d",
           "solve_camera_ik"]
