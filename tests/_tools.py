"""Load a script of ``tools/`` or ``examples/`` as a module, for the tests of those scripts."""

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOOLS = ROOT / "tools"
EXAMPLES = ROOT / "examples"


def _load(folder: Path, name: str):
    """``<folder>/<name>.py`` as a module (registered in ``sys.modules``: dataclasses look it up)."""
    spec = importlib.util.spec_from_file_location(name, folder / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def load_tool(name: str):
    """``tools/<name>.py`` as a module."""
    return _load(TOOLS, name)


def load_example(name: str):
    """``examples/<name>.py`` as a module."""
    return _load(EXAMPLES, name)
