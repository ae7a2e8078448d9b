"""Model folders as data, never a pickle: ``model.json`` + ``arrays.npz`` with a SHA-256.

Every trained model of this package (the bag-of-features recognizer, the Gabor-jet
classifier) is written the same way: ``model.json`` holds the format name and version, the
model's own fields and the SHA-256 of ``arrays.npz``, which holds plain numeric arrays read
with ``allow_pickle=False``.  :func:`read_model_files` raises :class:`ModelFormatError` (a
``ValueError``) for a missing, corrupt, foreign or other-version folder, naming the file.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Sequence

import numpy as np

JSON_FILE = "model.json"
ARRAYS_FILE = "arrays.npz"


class ModelFormatError(ValueError):
    """A model folder is corrupt, foreign (not ours) or incompatible (other version/shape)."""


def write_model_files(directory, *, format_name: str, format_version: int, doc: dict,
                      arrays: dict) -> Path:
    """Write ``arrays`` to ``arrays.npz`` and ``doc`` (+ format and checksum) to ``model.json``."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    arrays_path = out / ARRAYS_FILE
    np.savez(arrays_path, **arrays)
    full = {"format": format_name, "format_version": format_version, **doc,
            "arrays_sha256": sha256_of(arrays_path)}
    (out / JSON_FILE).write_text(json.dumps(full, indent=2, sort_keys=True))
    return out


def read_model_files(directory, *, format_name: str, format_version: int,
                     array_names: Sequence[str], kind: str) -> tuple[dict, dict]:
    """(doc, arrays) of a folder written by :func:`write_model_files`, checked.

    ``kind`` names the model in messages ("bag-of-features", "Gabor-jet").

    Raises
    ------
    ModelFormatError
        No ``model.json``; bad JSON; another format or version; no arrays file; a checksum
        mismatch; a missing or unreadable array.
    """
    folder = Path(directory)
    json_path, arrays_path = folder / JSON_FILE, folder / ARRAYS_FILE
    if not json_path.is_file():
        raise ModelFormatError(f"{folder} is not a {kind} model: no {JSON_FILE}")
    try:
        doc = json.loads(json_path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ModelFormatError(f"{json_path} is corrupt: {err}") from err
    if not isinstance(doc, dict) or doc.get("format") != format_name:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ModelFormatError(f"{json_path} is not a {format_name} model (format={found!r})")
    if doc.get("format_version") != format_version:
        raise ModelFormatError(
            f"{json_path} has format_version={doc.get('format_version')!r}; this "
            f"av_drake reads version {format_version}: retrain the model")
    if not arrays_path.is_file():
        raise ModelFormatError(f"{folder} has no {ARRAYS_FILE}")
    if sha256_of(arrays_path) != doc.get("arrays_sha256"):
        raise ModelFormatError(f"{arrays_path} is corrupt: its SHA-256 does not match {JSON_FILE}")
    try:
        with np.load(arrays_path, allow_pickle=False) as z:
            arrays = {name: np.array(z[name]) for name in array_names}
    except (KeyError, TypeError, ValueError, OSError) as err:
        raise ModelFormatError(f"{folder} is corrupt or incompatible: {err}") from err
    return doc, arrays


def sha256_of(path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
