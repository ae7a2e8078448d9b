"""Where our model files live.

The models are data shipped in the repository's ``models/`` folder (a ROS-style
package named ``av_models``).  Set ``AV_DRAKE_MODELS`` to point elsewhere.
"""

import os
from pathlib import Path

PACKAGE_NAME = "av_models"


def models_dir() -> Path:
    """Return the folder holding ``package.xml`` and every model we ship."""
    env = os.environ.get("AV_DRAKE_MODELS")
    path = Path(env) if env else Path(__file__).resolve().parents[1] / "models"
    if not (path / "package.xml").is_file():
        raise FileNotFoundError(
            f"models folder {path} has no package.xml; set AV_DRAKE_MODELS"
        )
    return path


def package_xml() -> Path:
    """Return the path of the models' ``package.xml``."""
    return models_dir() / "package.xml"


def builtin_object_set() -> Path:
    """Return the YAML file of the built-in object set."""
    return models_dir() / "objects" / "objects.yaml"


def default_grasp_object_set() -> Path:
    """Return the YAML file of the household grasping set (``models/grasp_objects``)."""
    return models_dir() / "grasp_objects" / "objects.yaml"


def display_path(path) -> str:
    """``path`` as a report shows it: relative to the repository, or else to the working
    folder, when it lies inside one, so a table made on one machine reads the same on
    another; otherwise as given."""
    p = Path(path)
    try:
        resolved = p.resolve()
    except OSError:
        return str(path)
    for root in (Path(__file__).resolve().parents[1], Path.cwd().resolve()):
        try:
            return str(resolved.relative_to(root))
        except ValueError:
            continue
    return str(path)
