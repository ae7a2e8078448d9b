"""The model instance names the stations use themselves, which no object of a set may take
(an object's model is named after it: a second ``table`` would make Drake refuse the scene)."""

from __future__ import annotations

import functools
import re

#: The folders of ``models/`` holding the scene's own models (robots, gripper, table, ...).
_SCENE_MODEL_FOLDERS = ("scene", "ur5", "iiwa", "gripper")


@functools.lru_cache(maxsize=1)
def reserved_model_names() -> frozenset:
    """Model instance names the stations use themselves, which no object may take: the
    ``<model name>`` / ``<robot name>`` of the scene's model files, the generated turntable
    riser's, and Drake's own."""
    from av_drake.paths import models_dir
    from av_drake.station.cells import riser_sdf

    pattern = re.compile(r'<(?:model|robot)\s+name="([^"]+)"')
    texts = [riser_sdf(0.1)] + [f.read_text() for folder in _SCENE_MODEL_FOLDERS
                                for f in sorted((models_dir() / folder).rglob("*"))
                                if f.suffix.lower() in (".sdf", ".urdf")]
    return frozenset({"WorldModelInstance", "DefaultModelInstance"} |
                     {m for text in texts for m in pattern.findall(text)})
