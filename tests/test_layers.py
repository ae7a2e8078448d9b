"""The design's layering: imports only point downward, sibling layers never meet."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "av_drake"
# The bottom of every layer: type checks of parameters and the YAML reader, importing nothing of av_drake.
BASE = {"_checks", "_yaml"}
# What each layer may import from av_drake (besides itself).
ALLOWED = {
    "control": BASE,
    "motion": BASE | {"spatial"},
    "perception": BASE,
    "station": BASE | {"paths", "spatial"},
    "batch": BASE,
}
# One folder per method: a method imports the layers below and the shared helpers,
# never another method.
METHODS = ("recognition", "grasping", "object_learning")
BELOW_METHODS = {"batch", "station", "control", "motion", "perception", "experiment_common", "diagram_io",
                 "paths", "spatial"} | BASE


def _imports(path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("av_drake"):
            yield node.module
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names if a.name.startswith("av_drake"))


def _targets(path):
    for module in _imports(path):
        parts = module.split(".")
        yield module, (parts[1] if len(parts) > 1 else "")


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_layer_imports_only_downward(layer):
    files = sorted((PACKAGE / layer).glob("*.py"))
    assert files, f"no modules in {layer}"
    for path in files:
        for module, target in _targets(path):
            assert target == layer or target in ALLOWED[layer], f"{path.name} imports {module}"


@pytest.mark.parametrize("method", [m for m in METHODS if (PACKAGE / m).is_dir()])
def test_a_method_imports_no_other_method(method):
    files = sorted((PACKAGE / method).glob("*.py"))
    assert files, f"no modules in {method}"
    for path in files:
        for module, target in _targets(path):
            assert target == method or target in BELOW_METHODS, f"{method}/{path.name} imports {module}"


def test_shared_helpers_import_no_method():
    for name in ("experiment_common.py", "diagram_io.py", "paths.py", "spatial.py"):
        for module, target in _targets(PACKAGE / name):
            assert target not in METHODS, f"{name} imports {module}"


def test_the_base_imports_nothing_of_av_drake():
    for name in BASE:
        assert not list(_imports(PACKAGE / f"{name}.py")), name


def test_every_package_folder_is_a_known_layer_or_method():
    folders = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    assert folders <= set(ALLOWED) | set(METHODS), folders - set(ALLOWED) - set(METHODS)


def test_no_module_above_about_500_lines():
    long = {str(p.relative_to(PACKAGE)): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 520}
    assert not long, long
