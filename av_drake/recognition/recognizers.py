"""The recognizer of an active-recognition run, chosen by name: ``bof`` or ``gabor``.

``bof`` is the bag-of-features :class:`~av_drake.perception.recognizer.Recognizer` (Calli
et al. 2018), trained on rendered views and cached per object set; ``gabor`` is the
Gabor-jet SVM :class:`~av_drake.perception.gabor_recognizer.GaborJetRecognizer` (Ude et al.
2008) of a saved :class:`~av_drake.perception.gabor_recognizer.GaborJetClassifier` folder
(learned by manipulation on the iiwa, or rendered with ``av-drake train-recognizer
--recognizer gabor``).  Both have the same output ports, so the rest of the loop does not
change.

The Gabor-jet recognizer needs the object's region (the ellipse of the snapshot warp).  On
the UR5 it comes from what the eye-in-hand camera has: its depth image, its pose, and the
known viewsphere (:func:`viewsphere_object_region`): the pixels whose depth back-projects
into the ball of ``REGION_RADIUS_FRACTION`` times the viewsphere radius around the
viewsphere centre, above the support plane the object stands on.  Training on rendered
views uses the same rule (:mod:`av_drake.recognition.gabor_training`), never the label image.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from av_drake.perception.bag_of_features import FORMAT_NAME as BOF_FORMAT, BagOfFeatures
from av_drake.perception.gabor_recognizer import (
    FORMAT_NAME as GABOR_FORMAT, DepthObjectRegion, GaborJetClassifier, GaborJetRecognizer)
from av_drake.perception.recognizer import Recognizer

#: The recognizers a run can use, the default first.
RECOGNIZERS = ("bof", "gabor")
_MODEL_TYPES = {"bof": BagOfFeatures, "gabor": GaborJetClassifier}
_FORMATS = {BOF_FORMAT: "bof", GABOR_FORMAT: "gabor"}
_DESCRIPTIONS = {"bof": "bag-of-features", "gabor": "Gabor-jet"}

#: The object lies inside its viewsphere and the camera outside it: the region is the ball
#: of this fraction of the viewsphere radius around the centre (a geometric rule, not fitted
#: to any object set: parts of an object farther than that from its centre are left out).
REGION_RADIUS_FRACTION = 0.5
#: Depth points less than this (m) above the support plane belong to the support.
SUPPORT_MARGIN_M = 0.003


def check_recognizer(kind: str) -> str:
    """``kind`` if it names a recognizer, else a ValueError listing them."""
    if kind not in RECOGNIZERS:
        raise ValueError(f"unknown recognizer {kind!r}; use one of {', '.join(RECOGNIZERS)}")
    return kind


def recognizer_kind(model) -> str:
    """``"bof"`` or ``"gabor"``: the kind of a loaded model (ValueError for anything else)."""
    for kind, cls in _MODEL_TYPES.items():
        if isinstance(model, cls):
            return kind
    raise ValueError(f"the recognizer model must be a BagOfFeatures or a GaborJetClassifier, "
                     f"got {type(model).__name__}")


def model_folder_kind(model_dir) -> str | None:
    """The kind of the model saved in a folder (from its ``model.json``), or None if unknown."""
    try:
        doc = json.loads((Path(model_dir) / "model.json").read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return _FORMATS.get(doc.get("format")) if isinstance(doc, dict) else None


def check_model_dir(kind: str, model_dir, flag: str = "--model") -> Path | None:
    """Check, before anything runs, that ``model_dir`` can serve recognizer ``kind``.

    ``bof`` may go without a folder (the cached model of the object set); ``gabor`` needs one.
    Raises a ValueError naming the option and the folder.
    """
    check_recognizer(kind)
    if model_dir is None:
        if kind == "gabor":
            raise ValueError(f"--recognizer gabor needs {flag} DIR, a saved Gabor-jet classifier folder "
                             "(av-drake train-recognizer --recognizer gabor --out DIR writes one)")
        return None
    folder = Path(model_dir)
    if not folder.is_dir():
        raise ValueError(f"{flag} {folder}: no such folder")
    found = model_folder_kind(folder)
    if found is None:
        raise ValueError(f"{flag} {folder}: not a recognizer model folder (no readable model.json "
                         "of a known format)")
    if found != kind:
        raise ValueError(f"{flag} {folder} holds a {_DESCRIPTIONS[found]} model, not a {_DESCRIPTIONS[kind]} "
                         f"one: use --recognizer {found}")
    return folder


_MODELS = {}


def load_recognizer_model(kind: str, model_dir):
    """The model of recognizer ``kind`` in ``model_dir``, loaded once per process.

    Batch workers reuse it across runs; a corrupt folder raises
    :class:`~av_drake.perception.bag_of_features.ModelFormatError` (a ValueError).
    """
    folder = check_model_dir(kind, model_dir)
    key = (kind, str(folder))
    if key not in _MODELS:
        _MODELS[key] = _MODEL_TYPES[kind].load(folder)
    return _MODELS[key]


def viewsphere_object_region(center_W, viewsphere_radius: float, support_z: float) -> dict:
    """Where the object is, from the viewsphere alone: ``DepthObjectRegion``'s keyword arguments.

    Parameters
    ----------
    center_W : (3,) the viewsphere centre (world, m).
    viewsphere_radius : float (m), the camera's distance from the centre.
    support_z : float, world height of the plane the object stands on (m).

    Returns
    -------
    dict with ``center_W`` (3,), ``radius`` (``REGION_RADIUS_FRACTION * viewsphere_radius``)
    and ``min_z_W`` (``support_z + SUPPORT_MARGIN_M``).
    """
    r = float(viewsphere_radius)
    if not (np.isfinite(r) and r > 0):
        raise ValueError(f"viewsphere_radius must be positive, got {viewsphere_radius!r}")
    return dict(center_W=np.asarray(center_W, float), radius=REGION_RADIUS_FRACTION * r,
                min_z_W=float(support_z) + SUPPORT_MARGIN_M)


def add_recognizer(builder, station, model, *, period_sec: float, time_constant: float, radius: float,
                   class_margin: float = 0.0, occlusion_edge_m: float = 0.0):
    """Add the recognizer of ``model`` (named ``recognizer``) and wire its inputs from the station.

    ``bof``: ``camera.color_image -> Recognizer`` (and ``camera.depth_image`` for a model that
    drops keypoints on depth edges); with ``occlusion_edge_m`` > 0 (``RecognizerParams``) also
    ``camera.depth_image`` and the object region's ``object_mask``.  ``gabor``: also
    ``camera.depth_image`` and the object region's ``object_mask``.  The object region is
    ``camera.body_pose_in_world -> DepthObjectRegion`` (named ``object_region``, the
    :func:`viewsphere_object_region` of ``station.object_center``, ``radius`` and the
    platform top).  Returns the recognizer system.
    """
    kind = recognizer_kind(model)
    cam = station.scenario.camera
    system = Recognizer if kind == "bof" else GaborJetRecognizer
    recognizer = builder.AddSystem(system(model, period_sec=period_sec, time_constant=time_constant,
                                          width=cam.width, height=cam.height, class_margin=class_margin,
                                          occlusion_edge_m=occlusion_edge_m))
    recognizer.set_name("recognizer")
    builder.Connect(station.GetOutputPort("camera.color_image"), recognizer.GetInputPort("color_image"))
    if recognizer.HasInputPort("depth_image"):
        builder.Connect(station.GetOutputPort("camera.depth_image"), recognizer.GetInputPort("depth_image"))
    if recognizer.HasInputPort("object_mask"):
        region = builder.AddSystem(DepthObjectRegion(station.camera_info, **viewsphere_object_region(
            station.object_center, radius, station.X_W_platform_top.translation()[2])))
        region.set_name("object_region")
        builder.Connect(station.GetOutputPort("camera.depth_image"), region.GetInputPort("depth_image"))
        builder.Connect(station.GetOutputPort("camera.body_pose_in_world"), region.GetInputPort("X_WC"))
        builder.Connect(region.GetOutputPort("object_mask"), recognizer.GetInputPort("object_mask"))
    return recognizer
