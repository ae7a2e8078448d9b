"""examples/custom_success_value.py: a user's own success value as the NN-ESC's black box."""

import numpy as np
import pytest
from pydrake.systems.sensors import ImageRgba8U

from av_drake.paths import builtin_object_set
from av_drake.station import Scenario, load_object_set
from tests._tools import load_example


@pytest.fixture(scope="module")
def example():
    return load_example("custom_success_value")


def test_saturated_share_is_the_share_of_colourful_pixels(example):
    pixels = np.full((4, 8, 3), 255, np.uint8)  # white: not saturated
    pixels[:, :2] = (200, 20, 20)  # a quarter of the image saturated red
    pixels[:, 2:3] = (20, 10, 10)  # dark red: too dark to count
    assert example.saturated_share(pixels) == pytest.approx(0.25)
    # The system samples it from its image input at its rate.
    from pydrake.systems.analysis import Simulator

    system = example.SaturatedShare(rate_hz=10.0)
    # Before the first image: NaN, which the NN-ESC skips (a 0 would be its first sample).
    assert np.isnan(system.GetOutputPort("success").Eval(system.CreateDefaultContext())[0])
    simulator = Simulator(system)
    image = ImageRgba8U(8, 4)
    image.mutable_data[:, :, :3] = pixels
    image.mutable_data[:, :, 3] = 255
    system.GetInputPort("color_image").FixValue(simulator.get_mutable_context(), image)
    simulator.AdvanceTo(0.05)
    assert system.GetOutputPort("success").Eval(simulator.get_context())[0] == pytest.approx(0.25)


def test_the_nn_esc_moves_the_camera_on_a_users_object(example, tmp_path):
    name = load_object_set(builtin_object_set()).names[-1]  # by position, not by name
    scenario = Scenario(object_set=str(builtin_object_set()), object=name, platform_angle_deg=60.0, seed=3)
    r = example.run(scenario, seed=3, duration=2.0, out=tmp_path)
    assert 0.0 <= r["start"] <= r["best"] <= 1.0
    assert r["path_m"] == pytest.approx(0.02 * 2.0, rel=0.3)  # the NN-ESC's constant speed U
    assert r["start_view_deg"][1] == pytest.approx(45.0, abs=1.0)
    assert (tmp_path / "diagram.dot").is_file() and "success_value" in (tmp_path / "diagram.dot").read_text()
    rows = np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1)
    assert rows.shape[1] == 2 and np.all(np.isfinite(rows))


def test_bad_duration_is_named(example, capsys):
    with pytest.raises(SystemExit) as e:
        example.main(["--duration", "0"])
    assert e.value.code == 2 and "--duration" in capsys.readouterr().err


def test_a_users_own_system_plugs_in_by_make_success(example):
    """``make_success``: the user's LeafSystem replaces SaturatedShare without editing the example."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.framework import LeafSystem

    class MeanRed(LeafSystem):
        def __init__(self):
            super().__init__()
            self._image = self.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U()))
            state = self.DeclareDiscreteState(np.array([np.nan]))
            self.DeclarePeriodicDiscreteUpdateEvent(1.0 / 7.0, 0.0, lambda c, s: s.get_mutable_vector(state).SetAtIndex(
                0, float(np.asarray(self._image.Eval(c).data)[:, :, 0].mean()) / 255.0))
            self.DeclareStateOutputPort("success", state)

    name = load_object_set(builtin_object_set()).names[0]
    scenario = Scenario(object_set=str(builtin_object_set()), object=name, platform_angle_deg=0.0, seed=3)
    r = example.run(scenario, seed=3, duration=1.0, make_success=MeanRed)
    assert 0.0 < r["start"] <= r["best"] < 1.0 and r["path_m"] > 0.0
