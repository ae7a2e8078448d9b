"""Files of a bag-of-features model: ``model.json`` + ``arrays.npz``, never a pickle.

``model.json`` holds the format name and version, the parameters, the class names, user
metadata and the SHA-256 of the arrays file; ``arrays.npz`` plain numeric arrays, loaded
with ``allow_pickle=False``. :func:`load_model` raises :class:`ModelFormatError` (a
``ValueError``) for a corrupt, foreign or incompatible model.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np

from av_drake.perception.bag_of_features import (
    _ARRAY_NAMES, FORMAT_NAME, FORMAT_VERSION, BagOfFeatures, BagOfFeaturesParams, ModelFormatError)

_JSON_FILE = "model.json"
_ARRAYS_FILE = "arrays.npz"


def save_model(model, directory) -> Path:
    """Write ``model`` into ``directory`` (created if needed); return its path."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    arrays_path = out / _ARRAYS_FILE
    np.savez(arrays_path, **{name: getattr(model, name) for name in _ARRAY_NAMES})
    doc = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "params": dataclasses.asdict(model.params),
        "class_names": model.class_names,
        "vocabulary_size": model.params.vocabulary_size,
        "num_classes": model.num_classes,
        "num_support_vectors": int(model.support_vectors.shape[0]),
        "gamma": model.gamma,
        "arrays_sha256": _sha256(arrays_path),
        "metadata": model.metadata,
    }
    (out / _JSON_FILE).write_text(json.dumps(doc, indent=2, sort_keys=True))
    return out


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
    json_path, arrays_path = folder / _JSON_FILE, folder / _ARRAYS_FILE
    if not json_path.is_file():
        raise ModelFormatError(f"{folder} is not a bag-of-features model: no {_JSON_FILE}")
    try:
        doc = json.loads(json_path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ModelFormatError(f"{json_path} is corrupt: {err}") from err
    if not isinstance(doc, dict) or doc.get("format") != FORMAT_NAME:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ModelFormatError(
            f"{json_path} is not a {FORMAT_NAME} model (format={found!r})"
        )
    if doc.get("format_version") != FORMAT_VERSION:
        raise ModelFormatError(
            f"{json_path} has format_version={doc.get('format_version')!r}; this "
            f"av_drake reads version {FORMAT_VERSION}: retrain the model"
        )
    if not arrays_path.is_file():
        raise ModelFormatError(f"{folder} has no {_ARRAYS_FILE}")
    if _sha256(arrays_path) != doc.get("arrays_sha256"):
        raise ModelFormatError(f"{arrays_path} is corrupt: its SHA-256 does not match {_JSON_FILE}")
    try:
        with np.load(arrays_path, allow_pickle=False) as z:
            arrays = {name: np.array(z[name]) for name in _ARRAY_NAMES}
        params = BagOfFeaturesParams(**doc["params"])
        names = doc["class_names"]
        gamma = doc["gamma"]
        metadata = doc.get("metadata", {})
    except (KeyError, TypeError, ValueError, OSError) as err:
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
        return cls(params=params, class_names=names, gamma=gamma, metadata=metadata, **arrays)
    except ValueError as err:
        raise ModelFormatError(f"{folder} is incompatible: {err}") from err


def _sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
