"""The base scene of a grasping run or protocol: a scenario YAML under the run's own settings.

``av-drake grasp --scenario FILE`` and ``av-drake experiments grasping --scenario FILE`` take
the grasping cell's world from a :class:`~av_drake.station.scenario.Scenario` YAML (the
camera, the lighting, the arm's start, the time step, ...), as the recognition commands do
(:mod:`av_drake.recognition.scene`), and the run's own settings override four of its fields:
the object, the orientation on the turntable (``platform_angle_deg``), the seed and the object
set (the file's unless ``--objects`` is given; a file without one: the household grasp set).
The grasping cell has no occluder and a fixed exposure: a file that turns either on is refused.

A protocol job carries the base scene as ``scene``: the fields that differ from
``Scenario()`` apart from those four (:func:`grasp_scene_overrides`), so a run's id names its
scene and jobs of the default scene carry none (their ids are those of earlier versions);
:func:`grasp_job_scenario` rebuilds the world in a worker.
"""

from __future__ import annotations

import dataclasses as dc

import yaml

from av_drake.paths import default_grasp_object_set
from av_drake.station.scenario import Scenario, load_scenario, scenario_differences, validate_scenario

#: The Scenario fields a grasping run sets itself.
RUN_FIELDS = ("object_set", "object", "platform_angle_deg", "seed")


def check_grasp_scene(scenario: Scenario) -> Scenario:
    """ValueError, naming the field, unless ``scenario`` is a world the grasping cell runs in:
    the UR5, no occluder, a fixed exposure, the loop's camera rate and depth range."""
    if scenario.robot != "ur5":
        raise ValueError(f"active grasping runs on the UR5 cell: scenario field robot must be 'ur5', "
                         f"got {scenario.robot!r}")
    if scenario.occluder.enabled:
        raise ValueError("the grasping cell has no occluder: scenario field occluder.enabled must be false")
    if scenario.camera.auto_exposure:
        raise ValueError("the grasping cell's camera has a fixed exposure: scenario field camera.auto_exposure "
                         "must be false")
    from av_drake.experiment_common import check_loop_camera
    from av_drake.grasping.params import GraspingParams

    check_loop_camera(scenario, GraspingParams().loop_hz, GraspingParams().radius, "GraspingParams")
    return scenario


def base_grasp_scenario(path) -> Scenario:
    """The scenario file's Scenario (checked for the grasping cell), or the default world when
    ``path`` is None; its object set is the household grasp set unless the file names one."""
    defaults = Scenario(object_set=str(default_grasp_object_set()))
    return check_grasp_scene(load_scenario(path, defaults=defaults) if path is not None else defaults)


def grasp_scene_overrides(base: Scenario) -> dict:
    """What a job carries of ``base``: its fields that differ from ``Scenario()`` without
    ``RUN_FIELDS``; {} for the default scene."""
    check_grasp_scene(base)
    scene = scenario_differences(base, Scenario())
    for name in RUN_FIELDS:
        scene.pop(name, None)
    return scene


def grasp_job_scenario(scene, *, object_set, object, orientation_deg, seed) -> Scenario:
    """The validated Scenario of a grasping run: the base ``scene`` (:func:`grasp_scene_overrides`'
    dict, or None/{} for the default world) under the run's own settings."""
    base = load_scenario(data=yaml.safe_dump(dict(scene))) if scene else Scenario()
    scenario = dc.replace(base, object_set=str(object_set), object=str(object),
                          platform_angle_deg=float(orientation_deg), seed=int(seed))
    validate_scenario(scenario)
    return check_grasp_scene(scenario)
