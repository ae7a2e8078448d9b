"""Active grasping of unknown objects by extremum seeking (Calli et al. 2018, Table II).

``params`` holds a run's parameters, ``loop`` builds the diagram (EFD grasp scorer, ESC
search, grasp executor), ``executor`` is the hand-over and grasp state machine, ``run``
simulates one run and writes its folder, ``protocol`` is the Table II grid and table,
``cli`` the command lines.
"""

from av_drake.grasping.executor import (
    PHASE_NAMES, ExecutorState, GraspExecutor, alignment_angle, executor_step, grasp_target, interpolate_pose,
    plan_grasp, segment_duration, smoothstep)
from av_drake.grasping.loop import (
    TRAJECTORY_COLUMNS, GraspingLoop, GraspRunSignals, QualityCompression, build_grasping_loop, compress_quality,
    grasp_success, scorer_params_for)
from av_drake.grasping.params import INITIAL_POSES_DEG, OPTIMIZER_ALIASES, OPTIMIZERS, GraspingParams
from av_drake.grasping.protocol import (
    METHOD_LABELS, METHODS, ORIENTATIONS_DEG, grasp_protocol_jobs, grasp_protocol_table, grasping_job,
    grasping_job_from_dict, run_grasp_protocol)
from av_drake.grasping.run import plot_grasping_run, run_grasping, simulate_grasping, write_silhouette_figure
from av_drake.paths import default_grasp_object_set

__all__ = [
    "ExecutorState", "GraspExecutor", "GraspRunSignals", "GraspingLoop", "GraspingParams", "INITIAL_POSES_DEG",
    "METHODS", "METHOD_LABELS", "OPTIMIZERS", "OPTIMIZER_ALIASES", "ORIENTATIONS_DEG", "PHASE_NAMES",
    "QualityCompression", "TRAJECTORY_COLUMNS", "alignment_angle", "build_grasping_loop", "compress_quality",
    "default_grasp_object_set", "executor_step", "grasp_protocol_jobs", "grasp_protocol_table", "grasp_success",
    "grasp_target", "grasping_job", "grasping_job_from_dict", "interpolate_pose", "plan_grasp",
    "plot_grasping_run", "run_grasp_protocol", "run_grasping", "scorer_params_for", "segment_duration",
    "simulate_grasping", "smoothstep", "write_silhouette_figure",
]
