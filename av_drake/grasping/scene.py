"""The base scene of a grasping run or protocol: a scenario YAML under the run's own settings.

``av-drake grasp --scenario FILE`` and ``av-drake experiments grasping --scenario FILE`` take
the grasping cell's world from a :class:`~av_drake.station.scenario.Scenario` YAML, as the
recognition commands do (:mod:`av_drake.recognition.scene`): of the world the grasping cell
takes the camera (``camera``, its exposure fixed), the lighting and the arm's start
(``initial_q``); the run's own settings override four fields: the object, the orientation on
the turntable (``platform_angle_deg``), the seed and the object set (the file's unless
``--objects`` is given; a file without one: the household grasp set). A file that turns on
the occluder or the auto exposure, or sets a field the grasping cell does not read
(``time_step``: its physics step is ``GraspStationParams.time_step``; ``held_grasp``,
``stereo_baseline_m``, ``backdrop``: the iiwa cell's), is refused, naming the field; the
occluder's pose, which only the recognition cell uses, is left out of the scene.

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

#: The Scenario fields of the world the grasping cell does not read (refused when set).
UNUSED_FIELDS = ("time_step", "held_grasp", "stereo_baseline_m", "backdrop")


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
    unused = [name for name in UNUSED_FIELDS if getattr(scenario, name) != getattr(Scenario(), name)]
    if unused:
        raise ValueError(f"scenario field {unused[0]} does not apply to the grasping cell (its physics step is "
                         "GraspStationParams.time_step; held_grasp, stereo_baseline_m and backdrop are the iiwa "
                         f"cell's): leave it out, got {unused[0]}={getattr(scenario, unused[0])!r}")
    from av_drake.experiment_common import check_loop_camera
    from av_drake.grasping.params import GraspingParams

    check_loop_camera(scenario, GraspingParams().loop_hz, GraspingParams().radius, "GraspingParams")
    return scenario


def base_grasp_scenario(path) -> Scenario:
    """The scenario file's Scenario (checked for the grasping cell), or the default world when
    ``path`` is None; its object set is the household grasp set unless the file names one."""
    defaults = Scenario(object_set=str(default_grasp_object_set()))
    base = load_scenario(path, defaults=defaults) if path is not None else defaults
    if not base.object_set:  # `object_set: ""`, the built-in set: for grasping the household set
        base = dc.replace(base, object_set=defaults.object_set)
    return check_grasp_scene(base)


def grasp_scene_overrides(base: Scenario) -> dict:
    """What a job carries of ``base``: its fields that differ from ``Scenario()`` without
    ``RUN_FIELDS`` and the occluder (the grasping cell has none); {} for the default scene."""
    check_grasp_scene(base)
    scene = scenario_differences(base, Scenario())
    for name in (*RUN_FIELDS, "occluder"):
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
