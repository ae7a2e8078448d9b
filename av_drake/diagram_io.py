"""Inspecting a diagram: graphviz export and Meshcat recordings; freeing a finished one."""

import shutil
from pathlib import Path


def write_graphviz(diagram, out_dir, *, name="diagram", max_depth=2) -> dict:
    """Write ``<name>.dot`` (always) and ``<name>.svg`` (when the ``dot`` program exists).

    Returns a dict with the paths written (``dot``, and ``svg`` or None).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    text = diagram.GetGraphvizString(max_depth=max_depth)
    dot_path = out_dir / f"{name}.dot"
    dot_path.write_text(text)
    svg_path = None
    if shutil.which("dot"):
        import pydot

        (graph,) = pydot.graph_from_dot_data(text)
        svg_path = out_dir / f"{name}.svg"
        svg_path.write_bytes(graph.create(format="svg"))
    return {"dot": dot_path, "svg": svg_path}


#: pydrake's attribute holding the Python peers a system and its diagram keep alive.
_PEERS = "_pydrake_internal_ref_cycle_peers"


def release_diagram(diagram) -> None:
    """Let Python free ``diagram`` (and its plant, scene graph, renderers) with its last reference.

    pydrake 1.51 never frees a diagram that holds a ``LeafSystem`` written in Python: the
    diagram and each such system keep each other in a reference cycle that Python's garbage
    collector cannot see through the C++ ownership (drake#23161, drake#23930), so every run that
    builds a diagram keeps its memory (about 60 MiB a recognition run: benchmarks/batch_memory.py)
    until the process ends. This clears those peer references in ``diagram`` and its
    subsystems, recursively.
    Call it when the run is over: afterwards the systems live only as long as the diagram
    itself, so keep no system of it past the diagram's last reference.
    """
    from pydrake.systems.framework import Diagram

    if isinstance(diagram, Diagram):
        for system in diagram.GetSystems():
            release_diagram(system)
    peers = getattr(diagram, "__dict__", {}).get(_PEERS)
    if isinstance(peers, set):
        peers.clear()


def start_meshcat():
    """Start a Meshcat server on localhost and print its URL."""
    from pydrake.geometry import StartMeshcat

    meshcat = StartMeshcat()
    print(f"Meshcat: {meshcat.web_url()}")
    return meshcat


class MeshcatRecording:
    """Record a simulation into a standalone Meshcat HTML file.

    Usage: ``rec = MeshcatRecording(meshcat, visualizer)``; simulate;
    ``rec.save(path)``.  ``visualizer`` is the MeshcatVisualizer in the diagram.
    """

    def __init__(self, meshcat, visualizer):
        self._meshcat = meshcat
        self._visualizer = visualizer
        visualizer.StartRecording(set_transforms_while_recording=False)

    def save(self, path) -> Path:
        self._visualizer.StopRecording()
        self._visualizer.PublishRecording()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self._meshcat.StaticHtml())
        return path
