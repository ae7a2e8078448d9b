"""The base scene of a recognition run or protocol: a scenario YAML under the run's own settings.

``av-drake recognize --scenario FILE`` and ``av-drake experiments recognition --scenario FILE``
take the world from a :class:`~av_drake.station.scenario.Scenario` YAML (Drake's
``yaml_load_typed``; e.g. the occluder's shape and pose, the camera, the arm's start), and the
run's own settings override five of its fields: the object, the platform angle, whether the
occluder is there, the lighting and the seed (a run's flags, or a protocol run's condition).
The object set is the file's unless ``--objects`` is given.

A protocol job carries the base scene as ``scene``: the fields that differ from
``Scenario()`` apart from those five and the object set (:func:`scene_overrides`), so a run's
id names its scene, jobs of the default scene carry none (their ids are those of earlier
versions), and :func:`job_scenario` rebuilds the world in a worker.
"""

from __future__ import annotations

import dataclasses as dc

import yaml

from av_drake.station.scenario import Scenario, load_scenario, scenario_differences, validate_scenario

#: The Scenario fields a recognition run sets itself (``occluder.enabled`` too).
RUN_FIELDS = ("object_set", "object", "platform_angle_deg", "lighting", "seed")


def check_recognition_scene(scenario: Scenario) -> Scenario:
    """ValueError unless ``scenario`` is a world the recognition loop runs in (the UR5 cell)."""
    if scenario.robot != "ur5":
        raise ValueError(f"active recognition runs on the UR5 cell: scenario field robot must be 'ur5', "
                         f"got {scenario.robot!r}")
    from av_drake.experiment_common import check_loop_camera
    from av_drake.recognition.loop import RecognitionParams

    check_loop_camera(scenario, RecognitionParams().loop_hz, RecognitionParams().radius, "RecognitionParams")
    return scenario


def scene_overrides(base: Scenario) -> dict:
    """What a job carries of ``base``: its fields that differ from ``Scenario()``, without
    ``RUN_FIELDS`` and ``occluder.enabled`` (the run sets those); {} for the default scene."""
    check_recognition_scene(base)
    scene = scenario_differences(base, Scenario())
    for name in RUN_FIELDS:
        scene.pop(name, None)
    if "occluder" in scene:
        scene["occluder"].pop("enabled", None)
        if not scene["occluder"]:
            del scene["occluder"]
    return scene


def job_scenario(scene, *, object_set, object, platform_angle_deg, occlusion, lighting, seed) -> Scenario:
    """The validated Scenario of a run: the base ``scene`` (:func:`scene_overrides`' dict, or
    None/{} for the default world) under the run's own settings."""
    base = load_scenario(data=yaml.safe_dump(dict(scene))) if scene else Scenario()
    scenario = dc.replace(base, object_set=str(object_set), object=str(object),
                          platform_angle_deg=float(platform_angle_deg), lighting=str(lighting), seed=int(seed),
                          occluder=dc.replace(base.occluder, enabled=bool(occlusion)))
    validate_scenario(scenario)
    return check_recognition_scene(scenario)
