"""The trained-recognizer cache: one model per object set (by content) and camera.

``ensure_recognizer`` returns the folder of a cached model, training one on first use
(:mod:`av_drake.recognition.training`); the cache lives in ``$AV_DRAKE_CACHE`` or
``~/.cache/av_drake`` (:func:`av_drake.experiment_common.cache_dir`).
"""

import dataclasses as dc
import hashlib
import json
import os
import shutil
from pathlib import Path

from av_drake.experiment_common import cache_dir
from av_drake.perception.bag_of_features import FORMAT_VERSION as BOF_FORMAT_VERSION
from av_drake.perception.bag_of_features import BagOfFeatures

# Training views cover (a little more than) the elevations the arm can reach.
TRAINING_ELEVATIONS_DEG = (20.0, 80.0)


@dc.dataclass(frozen=True)
class TrainingSize:
    """How many rendered views per object the cached recognizer is trained on."""

    n_train: int = 80
    n_calib: int = 40
    n_test: int = 40
    seed: int = 0


def recognizer_dir(object_set, scenario_camera, radius, size: TrainingSize = TrainingSize()) -> Path:
    """The cache folder of the recognizer for an object set (by content) and camera."""
    from av_drake.recognition.training import object_set_digest

    key = json.dumps(dict(set=object_set_digest(object_set), w=scenario_camera.width, h=scenario_camera.height,
                          fov=scenario_camera.fov_y_deg, r=radius, el=TRAINING_ELEVATIONS_DEG,
                          format=BOF_FORMAT_VERSION, **dc.asdict(size)), sort_keys=True)
    return cache_dir() / "recognizers" / hashlib.sha256(key.encode()).hexdigest()[:16]


def ensure_recognizer(object_set, scenario_camera, radius, *, size: TrainingSize = TrainingSize(),
                      progress=True) -> Path:
    """Return the folder of a trained recognizer for this set, training one if none is cached."""
    from av_drake.recognition.training import ViewSampling, train_recognizer

    folder = recognizer_dir(object_set, scenario_camera, radius, size)
    if (folder / "COMPLETE").is_file():
        return folder
    print(f"training a recognizer for {object_set} (cached in {folder}) ...", flush=True)
    tmp = folder.with_name(folder.name + f".tmp{os.getpid()}")
    report = train_recognizer(
        object_set, tmp, n_train=size.n_train, n_calib=size.n_calib, n_test=size.n_test, seed=size.seed,
        sampling=ViewSampling(width=scenario_camera.width, height=scenario_camera.height,
                              fov_y_deg=scenario_camera.fov_y_deg, radius=radius,
                              elevation_range_deg=TRAINING_ELEVATIONS_DEG),
        progress=progress)
    (tmp / "COMPLETE").write_text(f"held-out accuracy {report.accuracy:.4f}\n")
    print(f"held-out accuracy {report.accuracy:.3f} over {len(report.class_names)} classes", flush=True)
    folder.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.replace(tmp, folder)
    except OSError:  # another process finished first: keep its model
        shutil.rmtree(tmp, ignore_errors=True)
    return folder


_MODELS = {}


def load_model(model_dir) -> BagOfFeatures:
    """``BagOfFeatures.load(model_dir)``, loaded once per process (batch workers reuse it)."""
    key = str(model_dir)
    if key not in _MODELS:
        _MODELS[key] = BagOfFeatures.load(model_dir)
    return _MODELS[key]
