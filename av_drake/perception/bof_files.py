"""Files of a bag-of-features model: ``model.json`` + ``arrays.npz``, never a pickle.

``model.json`` holds the format name and version, the parameters, the class names, user
metadata and the SHA-256 of the arrays file; ``arrays.npz`` plain numeric arrays, loaded
with ``allow_pickle=False``. :func:`load_model` raises :class:`ModelFormatError` (a
``ValueError``) for a corrupt, foreign or incompatible model.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from av_drake.perception.bag_of_features import (
    _ARRAY_NAMES, FORMAT_NAME, FORMAT_VERSION, BagOfFeatures, BagOfFeaturesParams)
from av_drake.perception.model_files import ModelFormatError, read_model_files, write_model_files

#: Parameters added after format version 2, written only when they differ from their default
#: (so a model trained without them is byte-identical to one of the earlier versions).
_OPTIONAL_PARAMS = {"normalize": "none", "contrast_threshold": 0.04, "encoding": "hard", "soft_neighbours": 5,
                    "blur_sigma": 0.0, "gamma_scale": 1.0, "colour_weight": 0.0,
                    "white_balance": "none", "depth_edge_m": 0.0}


def _params_doc(params) -> dict:
    d = dataclasses.asdict(params)
    for name, default in _OPTIONAL_PARAMS.items():
        if d.get(name) == default:
            d.pop(name)
    return d


def save_model(model, directory) -> Path:
    """Write ``model`` into ``directory`` (created if needed); return its path."""
    doc = {
        "params": _params_doc(model.params),
        "class_names": model.class_names,
        "vocabulary_size": model.params.vocabulary_size,
        "num_classes": model.num_classes,
        "num_support_vectors": int(model.support_vectors.shape[0]),
        "gamma": model.gamma,
        "metadata": model.metadata,
    }
    if model.params.encoding != "hard":
        doc["soft_sigma2"] = model.soft_sigma2
    return write_model_files(directory, format_name=FORMAT_NAME, format_version=FORMAT_VERSION, doc=doc,
                             arrays={name: getattr(model, name) for name in _ARRAY_NAMES})


def load_model(directory, *, cls=None):
    """Read a model written by :func:`save_model` (as ``cls``, default BagOfFeatures).

    Raises
    ------
    ModelFormatError
        If the folder has no model, the files are corrupt (bad JSON, checksum
        mismatch, unreadable arrays), the format is not ours, the version differs,
        or the arrays do not match the declared vocabulary size and classes.
    """
    cls = cls or BagOfFeatures
    folder = Path(directory)
    doc, arrays = read_model_files(folder, format_name=FORMAT_NAME, format_version=FORMAT_VERSION,
                                   array_names=_ARRAY_NAMES, kind="bag-of-features")
    try:
        params = BagOfFeaturesParams(**doc["params"])
        names = doc["class_names"]
        gamma = doc["gamma"]
        metadata = doc.get("metadata", {})
        soft_sigma2 = float(doc.get("soft_sigma2", 1.0))
    except (KeyError, TypeError, ValueError) as err:
        raise ModelFormatError(f"{folder} is corrupt or incompatible: {err}") from err
    declared_v = doc.get("vocabulary_size")
    if declared_v != params.vocabulary_size or arrays["vocabulary"].shape[:1] != (declared_v,):
        raise ModelFormatError(
            f"{folder}: vocabulary size mismatch (declared {declared_v!r}, params "
            f"{params.vocabulary_size!r}, vocabulary array {arrays['vocabulary'].shape})"
        )
    if doc.get("num_classes") != len(names):
        raise ModelFormatError(
            f"{folder}: num_classes={doc.get('num_classes')!r} but {len(names)} class names"
        )
    try:
        return cls(params=params, class_names=names, gamma=gamma, metadata=metadata, soft_sigma2=soft_sigma2,
                   **arrays)
    except ValueError as err:
        raise ModelFormatError(f"{folder} is incompatible: {err}") from err
