"""The extremum-seeking viewpoint search, wired once for every method that uses it.

::

    (objective, optional) --objective--> optimizer --velocity--> R(initial heading)
        [--> velocity_stage, optional] --velocity--> ViewsphereIntegrator --X_WC_desired, V_WC_desired--> [between]
        --> CameraDiffIK --joint_velocities--> the arm's joint-velocity command
    ViewsphereIntegrator --viewsphere_coordinates--> ViewsphereMargins --margins--> objective.workspace
    the arm's joint positions --robot_position--> CameraDiffIK

The optimizer (NN-ESC, perturbation ESC or a baseline) comes in as a System with an
``objective`` input and a ``velocity`` output, and the objective as a factory of the
workspace intervals, so this module imports no control module. The station is seen only
through the two ports given (``robot_position``, ``joint_velocity_command``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort, System
from pydrake.systems.primitives import MatrixGain

from av_drake.motion.camera_diff_ik import CameraDiffIK, CameraDiffIKParams, solve_camera_ik
from av_drake.motion.viewsphere import DEFAULT_ELEVATION_LIMITS, ViewsphereIntegrator, ViewsphereMargins
from av_drake.spatial import viewsphere_pose

#: The workspace bounds the objective's barrier receives, in this order: the ``workspace``
#: input holds the distance (m along the sphere) to each, which must stay > 0.
WORKSPACE_BOUNDS = ViewsphereMargins.BOUND_NAMES


def initial_heading(seed: int) -> float:
    """The seeded random direction (rad) of a run's initial velocity."""
    return float(np.random.default_rng([seed, 7]).uniform(0.0, 2.0 * np.pi))


def rotation_2d(theta: float) -> np.ndarray:
    """(2, 2) rotation by ``theta``: turns an optimizer's fixed first direction (-U, 0)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class EscSearch:
    """What :func:`add_esc_search` added, and the initial joint positions it solved for.

    ``velocity`` is the (rotated) velocity the viewsphere receives (log it); ``objective``
    is None without ``make_objective``; ``q0`` is None without ``q_guess``.
    """

    optimizer: System
    objective: Optional[System]
    viewsphere: ViewsphereIntegrator
    diff_ik: CameraDiffIK
    velocity: OutputPort
    q0: Optional[np.ndarray]


def add_esc_search(
    builder: DiagramBuilder,
    optimizer: System,
    *,
    plant: MultibodyPlant,
    camera_frame: Frame,
    robot_position: OutputPort,
    joint_velocity_command: InputPort,
    center,
    radius: float,
    initial_azimuth: float = float(np.pi),
    initial_elevation: float = float(np.deg2rad(30.0)),
    elevation_limits: tuple[float, float] = DEFAULT_ELEVATION_LIMITS,
    azimuth_half_range: Optional[float] = None,
    make_objective: Optional[Callable[[list], System]] = None,
    heading: Optional[float] = None,
    period_sec: float = 0.01,
    diff_ik_params: Optional[CameraDiffIKParams] = None,
    q_guess=None,
    between: Optional[Callable[[OutputPort, OutputPort], tuple]] = None,
    velocity_stage: Optional[Callable[[DiagramBuilder, OutputPort, OutputPort, Optional[System]], OutputPort]] = None,
    use_feedforward: bool = True,
    clamp_inset: float = 0.0,
    name_prefix: str = "",
) -> EscSearch:
    """Add the optimizer, objective, viewsphere and camera diff IK to ``builder``; connect them.

    Parameters
    ----------
    optimizer : System (not yet added)
        Output ``velocity`` (2,) (or its only output port), input ``objective`` (1,) when
        ``make_objective`` is given; an input ``viewsphere_coordinates`` is connected too.
    plant, camera_frame
        Arm-only finalized plant and its camera frame, for :class:`CameraDiffIK`.
    robot_position, joint_velocity_command
        The arm's joint positions (nq,) and where the joint velocities (nv,) go.
    center, radius, initial_azimuth, initial_elevation, elevation_limits
        The viewsphere (rad, m), see :class:`ViewsphereIntegrator`.
    azimuth_half_range : float, optional
        The workspace's azimuth interval is ``initial_azimuth +- azimuth_half_range``; given,
        the viewsphere integrator clamps the azimuth to it too (last line of defence).
    make_objective : callable, optional
        ``make_objective(names) -> System`` with inputs ``workspace`` (4,) and output
        ``objective``; ``names`` is ``WORKSPACE_BOUNDS``, the order of the ``workspace``
        values: the distances (m along the sphere, :func:`viewsphere_margins`) to the
        elevation and azimuth bounds, each to be kept > 0 by the barrier.
    heading : float, optional
        Rotate the optimizer's velocity by this angle (rad): its first direction is fixed.
    period_sec : float
        Update period of the viewsphere integrator and the diff IK.
    diff_ik_params : CameraDiffIKParams, optional
    q_guess : (nq,), optional
        Solve the initial joint positions for the initial view from this guess (returned
        as ``q0``, and the diff IK's nominal posture).
    between : callable, optional
        ``between(X_WC_desired, V_WC_desired) -> (X_port, V_port)``: a stage between the
        viewsphere and the diff IK (the grasp executor); it adds its own systems.
    velocity_stage : callable, optional
        ``velocity_stage(builder, velocity, viewsphere_coordinates, objective) -> velocity``: a stage
        between the (rotated) optimizer velocity and the viewsphere (e.g. a
        :class:`~av_drake.control.escape.StallEscape`); ``objective`` is the objective system
        or None; it adds its own systems. Its output is the returned ``velocity``.
    clamp_inset : float
        The viewsphere integrator clamps this far (m along the sphere) inside the workspace
        bounds, so that the arm's tracking error cannot carry the measured camera past them
        (e.g. one integrator step at the optimizer's speed); the barrier sees the true bounds.
    name_prefix : str
        Prefix of the added systems' names.

    Raises
    ------
    ValueError
        Ports of the wrong size, or ``make_objective`` without ``azimuth_half_range``.
    """
    velocity_out = (optimizer.GetOutputPort("velocity") if optimizer.HasOutputPort("velocity")
                    else optimizer.get_output_port())
    sizes = (
        ("optimizer velocity", velocity_out.size(), 2),
        ("robot_position", robot_position.size(), plant.num_positions()),
        ("joint_velocity_command", joint_velocity_command.size(), plant.num_velocities()),
    )
    for name, size, expected in sizes:
        if size != expected:
            raise ValueError(f"{name} has size {size}, expected {expected}")
    if make_objective is not None and azimuth_half_range is None:
        raise ValueError("make_objective needs azimuth_half_range (the barrier's azimuth interval)")

    if not (np.isfinite(clamp_inset) and clamp_inset >= 0):
        raise ValueError(f"clamp_inset must be finite and >= 0, got {clamp_inset!r}")
    builder.AddSystem(optimizer)
    azimuth_limits = (None if azimuth_half_range is None else
                      (initial_azimuth - azimuth_half_range, initial_azimuth + azimuth_half_range))
    el_inset = clamp_inset / radius
    clamp_elevation = (elevation_limits[0] + el_inset, elevation_limits[1] - el_inset)
    clamp_azimuth = None
    if azimuth_limits is not None:
        # The same length is the most azimuth at the highest |elevation| (conservative).
        az_inset = clamp_inset / (radius * np.cos(max(abs(elevation_limits[0]), abs(elevation_limits[1]))))
        clamp_azimuth = (azimuth_limits[0] + az_inset, azimuth_limits[1] - az_inset)
    viewsphere = builder.AddNamedSystem(f"{name_prefix}viewsphere", ViewsphereIntegrator(
        center, radius, initial_azimuth=initial_azimuth, initial_elevation=initial_elevation,
        elevation_limits=clamp_elevation, period_sec=period_sec, azimuth_limits=clamp_azimuth))
    coordinates = viewsphere.GetOutputPort("viewsphere_coordinates")  # (azimuth, elevation)

    objective = None
    if make_objective is not None:
        objective = builder.AddNamedSystem(f"{name_prefix}objective", make_objective(list(WORKSPACE_BOUNDS)))
        margins = builder.AddNamedSystem(f"{name_prefix}workspace_margins", ViewsphereMargins(
            radius=radius, elevation_limits=elevation_limits, azimuth_limits=azimuth_limits))
        builder.Connect(coordinates, margins.get_input_port())
        builder.Connect(margins.get_output_port(), objective.GetInputPort("workspace"))
        builder.Connect(objective.GetOutputPort("objective"), optimizer.GetInputPort("objective"))
    if optimizer.HasInputPort("viewsphere_coordinates"):
        builder.Connect(coordinates, optimizer.GetInputPort("viewsphere_coordinates"))

    velocity = velocity_out
    if heading is not None:
        rotate = builder.AddNamedSystem(f"{name_prefix}initial_direction", MatrixGain(rotation_2d(heading)))
        builder.Connect(velocity_out, rotate.get_input_port())
        velocity = rotate.get_output_port()
    if velocity_stage is not None:
        velocity = velocity_stage(builder, velocity, coordinates, objective)
    builder.Connect(velocity, viewsphere.GetInputPort("velocity"))

    q0 = None
    overrides = {"period_sec": period_sec}
    if q_guess is not None:
        X_WC0 = viewsphere_pose(center, radius, initial_azimuth, initial_elevation)
        q0 = solve_camera_ik(plant, camera_frame, X_WC0, q_guess)
        overrides["nominal_posture"] = tuple(q0)
    diff_ik = builder.AddNamedSystem(f"{name_prefix}camera_diff_ik",
                                     CameraDiffIK(plant, camera_frame, params=diff_ik_params, **overrides))
    X_port, V_port = viewsphere.GetOutputPort("X_WC_desired"), viewsphere.GetOutputPort("V_WC_desired")
    if between is not None:
        X_port, V_port = between(X_port, V_port)
    builder.Connect(X_port, diff_ik.GetInputPort("X_WC_desired"))
    if use_feedforward:
        builder.Connect(V_port, diff_ik.GetInputPort("V_WC_desired"))
    builder.Connect(robot_position, diff_ik.GetInputPort("robot_position"))
    builder.Connect(diff_ik.GetOutputPort("joint_velocities"), joint_velocity_command)
    return EscSearch(optimizer=optimizer, objective=objective, viewsphere=viewsphere, diff_ik=diff_ik,
                     velocity=velocity, q0=q0)
