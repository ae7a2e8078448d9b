"""Graphviz export: the .dot text always, the SVG exactly when graphviz's `dot` exists; a
finished diagram released for Python to free."""

import gc
import shutil
import weakref

from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from av_drake.diagram_io import release_diagram, write_graphviz


def _diagram():
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantVectorSource([1.0]))
    src.set_name("my_source")
    sink = builder.AddSystem(VectorLogSink(1))
    builder.Connect(src.get_output_port(), sink.get_input_port())
    return builder.Build()


def test_writes_dot_and_svg_when_possible(tmp_path):
    files = write_graphviz(_diagram(), tmp_path / "out", name="loop")
    assert files["dot"] == tmp_path / "out" / "loop.dot"
    assert "my_source" in files["dot"].read_text()
    if shutil.which("dot"):
        assert files["svg"].read_text().lstrip().startswith("<?xml")
        assert "my_source" in files["svg"].read_text()
    else:
        assert files["svg"] is None and not (tmp_path / "out" / "loop.svg").exists()


class _Counter(LeafSystem):
    """A LeafSystem written in Python (what keeps a pydrake 1.51 diagram alive), with a
    periodic update and an output, both bound methods."""

    def __init__(self):
        super().__init__()
        self._state = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(0.1, 0.0, self._update)
        self.DeclareVectorOutputPort("count", 1, self._calc)

    def _update(self, context, state):
        state.get_mutable_vector(self._state).SetAtIndex(0, context.get_discrete_state(self._state)[0] + 1)

    def _calc(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._state).get_value())


def _run_and_release(nested):
    """Simulate a diagram with a plant and a Python system (inside a sub-diagram when
    ``nested``), release it; weak references to the diagram, the plant and the system."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    plant.Finalize()
    if nested:
        inner = DiagramBuilder()
        counter = inner.AddSystem(_Counter())
        inner.ExportOutput(counter.get_output_port(), "count")
        builder.AddSystem(inner.Build())
    else:
        counter = builder.AddSystem(_Counter())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.35)
    refs = [weakref.ref(x) for x in (diagram, plant, counter)]
    del simulator
    release_diagram(diagram)
    return refs


def test_a_released_diagram_is_freed_with_its_plant():
    for nested in (False, True):
        refs = _run_and_release(nested)
        gc.collect()
        assert refs[0]() is None and refs[1]() is None, f"nested={nested}: the diagram or its plant is still alive"


def test_a_run_folder_that_holds_an_earlier_run_is_named(tmp_path, capsys):
    from av_drake.experiment_common import start_run_folder

    out, _ = start_run_folder(tmp_path / "run", _diagram())
    assert (out / "diagram.dot").is_file() and "earlier run" not in capsys.readouterr().err
    (out / "summary.json").write_text("{}")
    start_run_folder(tmp_path / "run", _diagram())
    assert f"warning: {out} holds an earlier run (summary.json)" in capsys.readouterr().err
