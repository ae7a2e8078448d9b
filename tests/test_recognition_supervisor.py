"""The recognition supervisor's decisions as pure functions (no Context)."""

import numpy as np
import pytest

from av_drake.recognition.loop import RecognitionParams, restart_signal, supervisor_initial_state, supervisor_update
from av_drake.recognition.supervisor import RecognitionSupervisor, stop_class_index


def test_supervisor_keeps_the_best_probability_per_class_and_stops_once():
    x = supervisor_initial_state(3)
    assert x[0] == -1 and x[1] == 0 and np.isnan(x[2])
    x = supervisor_update(x, [0.2, 0.7, 0.1], 1, 0.0, 0.95)
    x = supervisor_update(x, [0.5, 0.3, 0.2], 0, 0.5, 0.95)
    np.testing.assert_allclose(x[3:], [0.5, 0.7, 0.2])
    assert x[0] == 0 and x[1] == 0
    x = supervisor_update(x, [0.01, 0.96, 0.03], 1, 1.0, 0.95)
    assert x[1] == 1 and x[2] == 1.0
    x = supervisor_update(x, [0.0, 0.99, 0.01], 1, 1.5, 0.95)
    assert x[2] == 1.0  # the stop time is the first time 95% was reached


def test_stop_needs_the_best_class_at_the_threshold():
    x = supervisor_update(supervisor_initial_state(2), [0.949, 0.051], 0, 0.0, 0.95)
    assert x[1] == 0
    x = supervisor_update(x, [0.95, 0.05], 0, 0.1, 0.95)
    assert x[1] == 1


@pytest.mark.parametrize("previous, best, expected", [
    (-1.0, 0.0, 0.0),  # nothing seen yet: no restart
    (2.0, 2.0, 0.0),  # same class
    (2.0, 1.0, 1.0),  # the best class changed
])
def test_restart_signal(previous, best, expected):
    assert restart_signal(previous, best) == expected


def test_a_stop_class_ends_the_run_on_its_own_probability_only():
    x = supervisor_update(supervisor_initial_state(3), [0.97, 0.02, 0.01], 0, 0.0, 0.95, stop_class=2)
    assert x[1] == 0  # a wrong class at 97% does not stop a true-class run
    np.testing.assert_allclose(x[3:], [0.97, 0.02, 0.01])  # ... and still counts for the final guess
    x = supervisor_update(x, [0.03, 0.01, 0.96], 2, 0.5, 0.95, stop_class=2)
    assert x[1] == 1 and x[2] == 0.5
    never = supervisor_update(supervisor_initial_state(2), [1.0, 0.0], 0, 0.0, 0.95, stop_class=-1)
    assert never[1] == 0  # no class of the model is the object's: nothing stops the run


def test_stop_rules_name_their_class_and_bad_ones_are_refused():
    assert stop_class_index("best_class", 3) is None
    assert stop_class_index("true_class", 3) == 3 and stop_class_index("true_class", -1) == -1
    with pytest.raises(ValueError, match="RecognitionParams.stop_on must be one of"):
        RecognitionParams(stop_on="any")
    with pytest.raises(ValueError, match="stop_class must be None, -1 or a class index below 3"):
        RecognitionSupervisor(num_classes=3, period_sec=0.1, stop_probability=0.95, stop_class=3)
    assert RecognitionParams().stop_on == "true_class"


def test_protocol_jobs_carry_the_stop_rule_except_passive(tmp_path):
    import json

    from av_drake.batch.results_log import make_run_id
    from av_drake.recognition.protocol import protocol_jobs, job_recognition_params

    model = tmp_path / "model"
    model.mkdir()
    (model / "model.json").write_text(json.dumps({"arrays_sha256": "0" * 64}))
    methods = ("nn_esc", "passive", "viewpoint_sweep")
    jobs = protocol_jobs("set.yaml", model, objects=["x"], angles=(0,), methods=methods, conditions=["occlusion"])
    assert {j["optimizer"]: j.get("stop_on") for j in jobs} == {
        "nn_esc": "true_class", "passive": None, "viewpoint_sweep": "true_class"}
    # The previous rule, asked for, is what a job without the key was made with: the old run ids.
    old = protocol_jobs("set.yaml", model, objects=["x"], angles=(0,), methods=methods, conditions=["occlusion"],
                        run_options={"stop_on": "best_class"})
    assert all("stop_on" not in j for j in old)
    assert {make_run_id(j) for j in jobs if j["optimizer"] == "passive"} == \
        {make_run_id(j) for j in old if j["optimizer"] == "passive"}
    assert [job_recognition_params(j).stop_on for j in old] == ["best_class"] * 3
    assert [job_recognition_params(j).stop_on for j in jobs] == ["true_class", "best_class", "true_class"]


def test_a_folder_of_another_set_is_refused_before_any_training(tmp_path, monkeypatch):
    import json

    from av_drake.recognition import protocol

    line = {"run_id": "a", "object_set": "/elsewhere/other.yaml", "object_set_sha256": "0" * 64, "error": None}
    (tmp_path / "results.jsonl").write_text(json.dumps(line) + "\n")
    monkeypatch.setattr(protocol, "ensure_recognizer", lambda *a, **k: pytest.fail("trained before refusing"))
    with pytest.raises(ValueError, match="holds runs of the object set /elsewhere/other.yaml"):
        protocol.run_protocol(tmp_path, progress=False)


def test_the_guess_is_the_class_that_ended_the_run_else_the_highest_seen():
    from av_drake.recognition.run import final_guess_index

    # cracker_box (0) was at 99% before cereal_box (1) reached 95% and ended the run: cereal_box.
    assert final_guess_index(True, 1, [0.99, 0.96, 0.1]) == 1
    # The budget ran out: the class with the highest probability measured over the run.
    assert final_guess_index(False, 1, [0.99, 0.6, 0.1]) == 0


def _measured(values, period, budget):
    """The supervisor after AdvanceTo(budget), fed a recognizer's timing: a discrete state that
    holds the measurement ``values[j]`` taken at ``j * period`` (class 0's probability)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder, LeafSystem

    class Measurement(LeafSystem):
        def __init__(self):
            super().__init__()
            self._x = self.DeclareDiscreteState(2)  # [next index, p of class 0]
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
            self.DeclareVectorOutputPort("probabilities", 2, self._p, prerequisites_of_calc={self.xd_ticket()})
            self.DeclareVectorOutputPort("best_class", 1, lambda c, o: o.SetAtIndex(0, 0.0))

        def _update(self, context, state):
            j = int(context.get_discrete_state(self._x).get_value()[0])
            state.get_mutable_vector(self._x).SetFromVector([j + 1, values[min(j, len(values) - 1)]])

        def _p(self, context, output):
            p = context.get_discrete_state(self._x).get_value()[1]
            output.SetFromVector([p, 1.0 - p])

    builder = DiagramBuilder()
    source = builder.AddSystem(Measurement())
    sup = builder.AddSystem(RecognitionSupervisor(num_classes=2, period_sec=period, stop_probability=0.95,
                                                  stop_class=0))
    builder.Connect(source.GetOutputPort("probabilities"), sup.GetInputPort("probabilities"))
    builder.Connect(source.GetOutputPort("best_class"), sup.GetInputPort("best_class"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(budget)
    return sup, sup.GetMyContextFromRoot(simulator.get_context())


def test_the_budget_s_last_measurement_is_judged():
    """AdvanceTo(T) leaves the updates due at T pending, and each supervisor update judges the
    measurement of the instant before: the one taken at the last instant inside the budget is
    judged only by final_outcome (a run reaching 95% there succeeds, at T)."""
    period, budget = 0.25, 2.0  # measurements at 0, 0.25, ..., 1.75 s inside the budget
    sup, ctx = _measured([0.5] * 7 + [0.96], period, budget)  # 95% first at 1.75 s
    assert sup.stopped(ctx) == (False, None)
    stopped, t_stop, max_p = sup.final_outcome(ctx)
    assert stopped and t_stop == pytest.approx(budget)
    assert max_p[0] == pytest.approx(0.96)
    assert sup.stopped(ctx) == (False, None)  # the context is not changed
    # 95% first at 2.0 s, the budget's end: not measured inside it, so nothing stops.
    sup, ctx = _measured([0.5] * 8 + [0.96], period, budget)
    stopped, t_stop, max_p = sup.final_outcome(ctx)
    assert (stopped, t_stop) == (False, None) and max_p[0] == pytest.approx(0.5)
    # 95% at 1.5 s: the update at 1.75 s has stopped the run already, and the outcome keeps its time.
    sup, ctx = _measured([0.5] * 6 + [0.96], period, budget)
    assert sup.stopped(ctx) == (True, pytest.approx(1.75))
    assert sup.final_outcome(ctx)[:2] == (True, pytest.approx(1.75))
