"""Every LeafSystem's ``.. pydrake_system::`` block lists its ports as declared, in order.

A user wires systems by port name and, as Drake's own tests do, sometimes by index
(``get_output_port(i)``): the docstring is the interface. Ports marked ``(optional)`` may
be absent in one configuration (e.g. the EmSegmenter's ``disparity`` when it reads depth).
The object-learning systems are checked in tests/test_learning.py and tests/test_scanning.py.
"""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.sensors import CameraInfo

from tests._tools import port_mismatches


def _recognizers():
    from av_drake.perception.recognizer import Recognizer
    from tests.test_bag_of_features import train_synthetic_model

    return [Recognizer(train_synthetic_model())]


def _segmenters():
    from av_drake.perception.em_segmenter import EmSegmenter
    from tests.test_em_segmenter import _scene

    _, background, hand, _ = _scene(0.0)
    return [EmSegmenter(background, hand, period_sec=0.1),
            EmSegmenter(background, hand, period_sec=0.1, depth_to_disparity=(200.0, 0.05))]


def _control():
    from av_drake.control.baselines import Passive, RandomWalk, ViewpointSweep
    from av_drake.control.escape import EscapeParams, StallEscape
    from av_drake.control.nn_esc import NnEsc
    from av_drake.control.objective import ObjectiveParams, ObjectiveValue, WorkspaceBound
    from av_drake.control.perturbation_esc import PerturbationEsc

    escape = EscapeParams(stall_sec=5.0, leg_sec=8.0, threshold=0.08, speed=0.02, radius=0.35,
                          elevation_limits=(0.1, 1.4), azimuth_limits=(0.5, 5.8))
    bounds = (WorkspaceBound(0.0, "lower"),)
    return [NnEsc(period_sec=0.1), PerturbationEsc(period_sec=0.1), Passive(),
            ObjectiveValue(ObjectiveParams(bounds=bounds, reset_on_cycle=True), period_sec=0.1),
            ObjectiveValue(ObjectiveParams(), period_sec=0.1),
            RandomWalk(speed=0.02, period_sec=0.1), StallEscape(escape, period_sec=0.1),
            ViewpointSweep(viewpoints=[(3.0, 0.5)], radius=0.35, speed=0.02, period_sec=0.1)]


def _others():
    from av_drake.grasping.loop import GraspRunSignals, QualityCompression
    from av_drake.motion.viewsphere import ViewsphereIntegrator, ViewsphereMargins
    from av_drake.perception.efd_grasp_system import EfdGraspScorer
    from av_drake.perception.gabor_recognizer import DepthObjectRegion
    from av_drake.recognition.loop import RunSignals
    from av_drake.recognition.supervisor import RecognitionSupervisor
    from av_drake.station.exposure import AutoExposure
    from av_drake.station.station import JointVelocityIntegrator
    from av_drake.station.sweep import JointSweep

    info = CameraInfo(64, 48, math.pi / 4)
    return [ViewsphereIntegrator(np.zeros(3), 0.35), EfdGraspScorer(camera_info=info),
            ViewsphereMargins(radius=0.35, elevation_limits=(0.1, 1.4), azimuth_limits=(0.5, 5.8)),
            RecognitionSupervisor(num_classes=3, period_sec=0.1, stop_probability=0.95),
            RunSignals(num_classes=3, true_class=0), DepthObjectRegion(info, np.zeros(3), 0.1),
            AutoExposure(period_sec=0.1, width=64, height=48), JointSweep(nq=7), QualityCompression(),
            JointVelocityIntegrator(q0=np.zeros(6), q_lower=-np.ones(6), q_upper=np.ones(6), v_limit=np.ones(6),
                                    period_sec=0.01),
            GraspRunSignals(X_CG=RigidTransform())]


@pytest.mark.parametrize("systems", [_control, _others, _recognizers, _segmenters],
                         ids=["control", "motion perception station", "recognizer", "em segmenter"])
def test_pydrake_system_blocks_list_the_declared_ports_in_order(systems):
    for dut in systems():
        assert port_mismatches(dut) == []


def test_the_check_catches_a_port_out_of_order():
    from pydrake.systems.framework import LeafSystem

    class Swapped(LeafSystem):
        """.. pydrake_system::

            name: Swapped
            input_ports:
            - a
            output_ports:
            - y
            - x
        """

        def __init__(self):
            super().__init__()
            self.DeclareVectorInputPort("a", 1)
            for name in ("x", "y"):
                self.DeclareVectorOutputPort(name, 1, lambda context, output: None)

    (mismatch,) = port_mismatches(Swapped())
    assert mismatch == "Swapped output ports: documented ['y', 'x'], declared ['x', 'y']"


def test_the_layer_packages_export_their_systems():
    """A user imports a system from its layer (``from av_drake.control import StallEscape``):
    every LeafSystem with a pydrake_system block in control, motion and perception is there."""
    import ast
    import importlib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "av_drake"
    for layer in ("control", "motion", "perception"):
        package = importlib.import_module(f"av_drake.{layer}")
        for path in sorted((root / layer).glob("[!_]*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ClassDef) and ".. pydrake_system::" in (ast.get_docstring(node) or ""):
                    assert node.name in package.__all__ and hasattr(package, node.name), \
                        f"av_drake.{layer} does not export {node.name} ({path.name})"
