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


def documented_ports(cls) -> tuple[list, list]:
    """The input and output ports a class's ``.. pydrake_system::`` block lists, each as
    (name, optional) in the block's order (``[]`` for none)."""
    import re

    doc = cls.__doc__ or ""
    if ".. pydrake_system::" not in doc:
        raise AssertionError(f"{cls.__name__}: no '.. pydrake_system::' block in its docstring")
    block = doc[doc.index(".. pydrake_system::"):] + "\n\n"

    def section(key):
        m = re.search(rf"{key}:(.*?)(\n\s*\w+_ports:|\n\s*\n)", block, re.S)
        if m is None or m.group(1).strip() == "[]":
            return []
        lines = [ln.strip()[2:] for ln in m.group(1).strip().splitlines()]
        return [(re.sub(r"\s*\(optional\)$", "", ln), ln.endswith("(optional)")) for ln in lines]

    return section("input_ports"), section("output_ports")


def port_mismatches(system) -> list:
    """How ``system``'s ports differ from those its class's block lists, in order (one
    sentence per kind; [] when they match); a port marked ``(optional)`` there may be absent
    from this instance, and a ``...`` line stands for one or more ports between the two it
    stands between."""
    inputs, outputs = documented_ports(type(system))
    found = []
    for kind, documented, count, port in (
            ("input ports", inputs, system.num_input_ports(), system.get_input_port),
            ("output ports", outputs, system.num_output_ports(), system.get_output_port)):
        declared = [port(i).get_name() for i in range(count)]
        expected = [name for name, optional in documented if not optional or name in declared]
        if "..." in expected:  # a run of numbered ports: the names around it bracket the run
            k = expected.index("...")
            head, tail = expected[:k], expected[k + 1:]
            middle = declared[len(head):len(declared) - len(tail)]
            expected = head + middle + tail if middle else expected
        if expected != declared:
            found.append(f"{type(system).__name__} {kind}: documented {expected}, declared {declared}")
    return found
