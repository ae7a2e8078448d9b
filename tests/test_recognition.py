"""Active recognition end to end: the run folder, the supervisor's stops and restarts,
the resumable protocol batch and the command-line errors."""

import csv
import math
import dataclasses as dc
import json

import numpy as np
import pytest

from av_drake.recognition.model_cache import TrainingOptions

from av_drake import cli
from av_drake import recognition as rec
from av_drake.batch.runner import load_results, make_run_id, run_batch
from av_drake.recognition.protocol import condition_name
from av_drake.paths import builtin_object_set
from av_drake.perception.bag_of_features import BagOfFeatures
from av_drake.station import Scenario, load_object_set

# The boxes of the built-in library (they share their side panels), as a user's own set.
SUBSET = ("cereal_box", "cracker_box", "tea_box", "pasta_box", "rice_box", "match_box")


@pytest.fixture(scope="module")
def object_set(tmp_path_factory):
    library = load_object_set(builtin_object_set())
    lines = ["objects:"] + [f"  - {{name: {n}, mesh: {library.get(n).mesh}}}" for n in SUBSET]
    path = tmp_path_factory.mktemp("set") / "subset.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def model_dir(object_set, tmp_path_factory, monkeypatch_module):
    monkeypatch_module.setenv("AV_DRAKE_CACHE", str(tmp_path_factory.mktemp("cache")))
    from av_drake.station.scenario import CameraParams

    return rec.ensure_recognizer(object_set, CameraParams(), rec.RecognitionParams().radius,
                                 size=rec.TrainingSize(n_train=14, n_calib=8, n_test=6), progress=False)


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as mp:
        yield mp


@pytest.fixture(scope="module")
def model(model_dir):
    return BagOfFeatures.load(model_dir)


def _scenario(object_set, **kw):
    return Scenario(object_set=str(object_set), **kw)


def test_recognizer_is_cached(object_set, model_dir):
    from av_drake.station.scenario import CameraParams

    again = rec.ensure_recognizer(object_set, CameraParams(), rec.RecognitionParams().radius,
                                  size=rec.TrainingSize(n_train=14, n_calib=8, n_test=6), progress=False)
    assert again == model_dir and (model_dir / "COMPLETE").is_file()


def test_a_run_frees_its_diagram(object_set, model, released_diagrams):
    """run_recognition releases its diagram (pydrake 1.51 would keep ~60 MiB per run of a batch)."""
    from av_drake.recognition import run as run_module

    watch = released_diagrams(run_module)
    rec.run_recognition(_scenario(object_set, object="rice_box", seed=3),
                        rec.RecognitionParams(duration_sec=0.3, stop_probability=1.0), model)
    assert len(watch.refs) == 1 and watch.freed()


def test_a_run_saves_its_meshcat_recording(object_set, model, tmp_path):
    """``--html``: the run's Meshcat recording as a standalone page, written before the run's
    diagram is released."""
    from pydrake.geometry import Meshcat

    page = tmp_path / "page" / "run.html"
    rec.run_recognition(_scenario(object_set, object="rice_box", seed=3),
                        rec.RecognitionParams(duration_sec=0.3, stop_probability=1.0), model,
                        out_dir=tmp_path / "run", meshcat=Meshcat(), html=page)
    text = page.read_text()
    assert text.lstrip().lower().startswith("<!doctype html")
    # Beyond Meshcat's own page (its viewer's code): the scene's meshes and the recorded frames.
    assert len(text) > len(Meshcat().StaticHtml()) + 100_000


def test_smoke_run_writes_consistent_run_folder(object_set, model, tmp_path):
    params = rec.RecognitionParams(duration_sec=1.5, stop_probability=1.0)
    summary = rec.run_recognition(_scenario(object_set, object="rice_box", seed=3), params, model,
                                  out_dir=tmp_path)
    for name in ("summary.json", "trajectory.csv", "probability.png", "objective_velocity.png",
                 "first_image.png", "last_image.png", "diagram.dot"):
        assert (tmp_path / name).is_file(), name
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    settings = on_disk.pop("settings")  # the folder's summary also records every setting of the run
    assert on_disk == json.loads(json.dumps(summary))
    assert settings["params"]["duration_sec"] == 1.5 and settings["params"]["nn_esc"]["delta1"] == 0.08
    assert settings["scenario"]["object"] == "rice_box" and settings["scenario"]["seed"] == 3
    for key in ("object", "platform_angle_deg", "occlusion", "lighting", "optimizer", "seed",
                "initial_p_true", "initial_success", "success", "time_to_95", "final_guess",
                "correct_final", "viewsphere_center", "viewsphere_radius", "steps_past_bound"):
        assert key in on_disk, key
    assert on_disk["object"] == "rice_box" and on_disk["optimizer"] == "nn_esc"
    # The escape leg is on by default; no 5 s stall fits in 1.5 s, so no leg began.
    assert on_disk["escape_legs"] == 0
    # The default f_g scale ("auto") is the noise scale of a cached model (it carries an estimate).
    from av_drake.recognition.fg_noise import fg_scale_from_noise, model_noise_std

    assert on_disk["f_g_scale"] == pytest.approx(fg_scale_from_noise(model_noise_std(model), params.nn_esc.delta1))
    assert on_disk["sim_time"] == pytest.approx(1.5)
    with open(tmp_path / "trajectory.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == list(rec.TRAJECTORY_COLUMNS)
    # One row per control step at 7 Hz (t = 0 included).
    assert len(rows) == pytest.approx(1.5 * 7 + 1, abs=1)
    center = np.array(on_disk["viewsphere_center"])
    for row in rows:
        p = np.array([float(row[k]) for k in "xyz"])
        # The simulated camera stays on the viewsphere.
        assert np.linalg.norm(p - center) == pytest.approx(on_disk["viewsphere_radius"], abs=0.01)
        q = np.array([float(row[k]) for k in ("qw", "qx", "qy", "qz")])
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-4)
        assert 0.0 <= float(row["p_true"]) <= 1.0 and row["best_class"] in SUBSET
    # The camera moved (the optimizer commands U = 0.02 m/s; it may turn back, so the path
    # length counts, not the net displacement).
    path = np.array([[float(row[k]) for k in "xyz"] for row in rows])
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() > 0.01
    assert float(rows[0]["p_true"]) == pytest.approx(on_disk["initial_p_true"], abs=1e-6)
    assert "recognizer" in (tmp_path / "diagram.dot").read_text()
    positions = np.array([[float(row[k]) for k in "xyz"] for row in rows])
    from av_drake.spatial import steps_outside_workspace

    az0, half = params.initial_azimuth_deg, params.azimuth_half_range_deg
    assert on_disk["steps_past_bound"] == steps_outside_workspace(
        positions, center, np.deg2rad(params.elevation_limits_deg), np.deg2rad((az0 - half, az0 + half)))


def test_stops_as_soon_as_probability_reached(object_set, model):
    # Any class reaches a 1% probability at once: the run stops at the first update.
    params = rec.RecognitionParams(duration_sec=5.0, stop_probability=0.01)
    summary = rec.run_recognition(_scenario(object_set, object="cereal_box"), params, model)
    assert summary["stopped_at_95"] and summary["time_to_95"] == pytest.approx(0.0)
    assert summary["sim_time"] < 0.2


def test_time_budget_ends_run(object_set, model):
    params = rec.RecognitionParams(duration_sec=0.8, stop_probability=1.0)
    summary = rec.run_recognition(_scenario(object_set, object="cereal_box"), params, model)
    assert not summary["stopped_at_95"] and summary["time_to_95"] is None
    assert summary["sim_time"] == pytest.approx(0.8)
    assert not summary["success"]


def test_the_last_measurement_inside_the_budget_can_end_a_run(object_set, model):
    """A budget of two loop periods holds two measurements, of the images at 0 and at one period;
    the supervisor's updates inside it judge only the first (each judges the measurement of the
    instant before), so the second is judged at the budget's end, where a run reaching the stop
    probability there succeeds (RecognitionSupervisor.final_outcome)."""
    budget = 2.0 / rec.RecognitionParams().loop_hz
    for name in SUBSET:
        scenario = _scenario(object_set, object=name, seed=1)
        never = rec.run_recognition(scenario, rec.RecognitionParams(duration_sec=budget, stop_probability=1.0), model)
        first, last = never["initial_p_true"], never["final_p_best"]
        if never["final_best_class"] == name and last > first + 1e-6:
            break
    else:
        pytest.fail("no object of the subset whose own probability rises in the second measurement")
    params = rec.RecognitionParams(duration_sec=budget, stop_probability=(first + last) / 2)
    summary = rec.run_recognition(scenario, params, model)
    assert summary["success"] and summary["time_to_95"] == pytest.approx(budget)
    assert summary["final_guess"] == name


def test_the_stop_rule_says_whose_probability_ends_the_run(model):
    # soup_can is no class of the subset's model: with the true-class rule nothing can end the
    # run before its budget, even at a 1% stop; with the best-class rule the first update does.
    scenario = Scenario(object_set=str(builtin_object_set()), object="soup_can")
    best = rec.run_recognition(scenario, rec.RecognitionParams(duration_sec=0.6, stop_probability=0.01,
                                                               stop_on="best_class"), model)
    assert best["stopped_at_95"] and best["time_to_95"] == pytest.approx(0.0) and best["stop_on"] == "best_class"
    true = rec.run_recognition(scenario, rec.RecognitionParams(duration_sec=0.6, stop_probability=0.01), model)
    assert true["stop_on"] == "true_class" and not true["stopped_at_95"] and true["time_to_95"] is None
    assert true["sim_time"] == pytest.approx(0.6)
    for stop_on, stops in (("best_class", True), ("true_class", False)):  # passive: the initial view's rule too
        passive = rec.run_recognition(scenario, rec.RecognitionParams(optimizer="passive", stop_probability=0.01,
                                                                      stop_on=stop_on), model)
        assert passive["stopped_at_95"] is stops and passive["sim_time"] == 0.0


def test_passive_uses_initial_view_only(object_set, model):
    summary = rec.run_recognition(_scenario(object_set, object="cracker_box"),
                                  rec.RecognitionParams(optimizer="passive"), model)
    assert summary["sim_time"] == 0.0
    assert summary["final_guess"] == summary["initial_guess"]


def test_occlusion_edges_wire_the_object_region_into_the_recognizer(object_set, model, tmp_path):
    """``occlusion_edge_m`` > 0: the recognizer reads the camera's depth and the viewsphere's object
    region, and a run with it records the setting; the occluded start view loses the keypoints
    on the occluder's rim."""
    from av_drake.station.scenario import OccluderParams

    scenario = _scenario(object_set, object="rice_box", occluder=OccluderParams(enabled=True))
    loop = rec.build_recognition_loop(scenario, rec.RecognitionParams(occlusion_edge_m=0.03), model)
    dot = loop.diagram.GetGraphvizString()
    assert "object_region" in dot and "object_mask" in dot
    summaries = [rec.run_recognition(scenario, rec.RecognitionParams(duration_sec=0.3, occlusion_edge_m=m), model,
                                     out_dir=tmp_path / str(m)) for m in (0.0, 0.03)]
    f_g0 = [float(next(csv.DictReader(open(tmp_path / str(m) / "trajectory.csv")))["f_g"]) for m in (0.0, 0.03)]
    assert f_g0[0] != f_g0[1]  # the start view's rim keypoints dropped: another histogram, another f_g
    settings = json.loads((tmp_path / "0.03" / "summary.json").read_text())["settings"]
    assert settings["params"]["occlusion_edge_m"] == 0.03 and summaries[1]["initial_p_true"] is not None


def test_supervisor_restarts_on_class_change_and_flags_stop():
    dut = rec.RecognitionSupervisor(num_classes=3, period_sec=0.1, stop_probability=0.95)
    ctx = dut.CreateDefaultContext()

    def step(p, best):
        dut.GetInputPort("probabilities").FixValue(ctx, p)
        dut.GetInputPort("best_class").FixValue(ctx, [best])
        restart = dut.GetOutputPort("restart").Eval(ctx)[0]
        ctx.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().get_value())
        return restart

    assert step([0.5, 0.3, 0.2], 0) == 0.0  # first sample: nothing to compare with
    assert step([0.6, 0.3, 0.1], 0) == 0.0  # same class: no restart
    assert step([0.2, 0.7, 0.1], 1) == 1.0  # the best class changed: restart
    assert dut.stopped(ctx) == (False, None)
    assert step([0.01, 0.96, 0.03], 1) == 0.0
    assert dut.stopped(ctx)[0]
    np.testing.assert_allclose(dut.GetOutputPort("max_probabilities").Eval(ctx), [0.6, 0.96, 0.2])


def test_closed_loop_improves_poor_view(object_set, model):
    # Start from the poorest initial view (a passive run of one step gives the initial
    # view's probability) of three boxes x four platform angles, seen from low: a shared
    # side panel of a box, typically.
    params = rec.RecognitionParams(duration_sec=20.0, stop_probability=0.999, initial_elevation_deg=32.0)
    passive = dc.replace(params, optimizer="passive", duration_sec=0.1)
    p0 = {(n, a): rec.run_recognition(_scenario(object_set, object=n, platform_angle_deg=a), passive,
                                      model)["initial_p_true"] for n in SUBSET[:3] for a in (0.0, 90.0, 180.0, 270.0)}
    name, angle = min(p0, key=p0.get)
    loop = rec.build_recognition_loop(_scenario(object_set, object=name, platform_angle_deg=angle), params, model)
    summary, trajectory, _ = rec.simulate_recognition(loop, params)
    assert summary["initial_p_true"] == pytest.approx(p0[name, angle], abs=1e-9)
    assert summary["initial_p_true"] < 0.8
    # The true class's probability rises well above where it started.
    p_true = trajectory[:, rec.TRAJECTORY_COLUMNS.index("p_true")]
    assert p_true.max() > summary["initial_p_true"] + 0.1, (name, angle, summary["initial_p_true"], p_true.max())


def test_batch_interrupted_and_rerun_has_every_run_once(object_set, model_dir, tmp_path):
    two = SUBSET[:2]
    jobs = rec.protocol_jobs(object_set, model_dir, objects=two, methods=("passive",), angles=(0, 180),
                             training=TrainingOptions().non_default())
    # 2 objects x 2 angles x 2 occlusion + 2 lighting x 2 x 2 (passive is in the lighting table).
    assert len(jobs) == 16
    run_batch(rec.recognition_job_from_dict, jobs[:5], tmp_path / "results.jsonl", progress=False)
    results = rec.run_protocol(tmp_path, object_set=object_set, objects=two, methods=("passive",), angles=(0, 180),
                               size=rec.TrainingSize(n_train=14, n_calib=8, n_test=6), progress=False)
    lines = load_results(tmp_path / "results.jsonl")
    ids = [r["run_id"] for r in lines]
    assert len(ids) == len(set(ids)) == 16
    assert len(results) == 16
    table = (tmp_path / "table.md").read_text()
    assert "no occlusion" in table and "dim light" in table and "passive" in table
    # The per-angle breakdown: each condition's runs split over the two angles (2 objects each).
    per_angle = table[table.index("per platform angle"):]
    assert "| condition | method | 0 deg | 180 deg |" in per_angle
    row = next(ln for ln in per_angle.splitlines() if ln.startswith("| occlusion | passive |"))
    assert [c.strip().split("/")[1] for c in row.strip("|").split("|")[2:]] == ["2", "2"]


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["recognize", "--object", "no_such_thing"], "no_such_thing"),
        (["recognize", "--optimizer", "gradient_descent"], "gradient_descent"),
        (["recognize", "--objects", "/nonexistent/set.yaml"], "/nonexistent/set.yaml"),
        (["recognize", "--lighting", "disco"], "disco"),
        (["experiments", "recognition", "--out", "x", "--methods", "magic"], "magic"),
        (["experiments", "recognition", "--out", "x", "--conditions", "fog"], "fog"),
        (["recognize", "--fg-filter", "-1"], "--fg-filter must be finite"),
        (["experiments", "recognition", "--out", "x", "--fg-filter", "-1"], "--fg-filter must be finite"),
        (["recognize", "--restart-mode", "sideways"], "--restart-mode must be one of"),
        (["experiments", "recognition", "--out", "x", "--time-arc", "-1"], "--time-arc must be in"),
        (["experiments", "recognition", "--out", "x", "--class-margin", "1.5"], "--class-margin must be in"),
        (["recognize", "--class-margin", "-0.1"], "--class-margin must be in"),
        (["recognize", "--seed", "-1"], "seed"),
        (["recognize", "--optimizer", "random_walk", "--fg-filter", "1"], "--fg-filter"),
        (["recognize", "--optimizer", "passive", "--no-class-restart"], "--no-class-restart"),
        (["recognize", "--evidence", "-1"], "--evidence must be finite"),
        (["recognize", "--optimizer", "viewpoint_sweep", "--evidence", "1"], "--evidence"),
        (["experiments", "recognition", "--out", "x", "--methods", "passive", "passive"], "passive"),
        (["experiments", "recognition", "--out", "x", "--angles", "0", "0"], "--angles"),
        (["experiments", "recognition", "--out", "x", "--angles", "60", "420"],
         "--angles 420 60 are the same orientation on the turntable"),
        (["experiments", "recognition", "--out", "x", "--colour-weight", "-1"], "--colour-weight must be finite"),
        (["experiments", "recognition", "--out", "x", "--depth-edge-m", "-0.03"], "--depth-edge-m must be finite"),
        (["recognize", "--depth-edge-m", "nan"], "--depth-edge-m must be finite"),
        (["recognize", "--occlusion-edge-m", "-1"], "--occlusion-edge-m must be finite"),
        (["recognize", "--noise-multiple", "0"], "--noise-multiple must be finite"),
        (["recognize", "--optimizer", "viewpoint_sweep", "--noise-multiple", "6"], "--noise-multiple"),
        (["recognize", "--fg-class", "worst"], "--fg-class"),
        (["recognize", "--stop-on", "any_class"], "--stop-on"),
        (["recognize", "--optimizer", "random_walk", "--fg-class", "max"], "--fg-class"),
        (["recognize", "--stall-sec", "-1"], "--stall-sec must be finite"),
        (["recognize", "--stall-sec", "0", "--leg-sec", "5"], "--leg-sec=5.0 needs --stall-sec > 0"),
        (["recognize", "--stall-sec", "5", "--leg-sec", "0"], "--leg-sec must be finite"),
        (["recognize", "--optimizer", "viewpoint_sweep", "--stall-sec", "3"], "--stall-sec"),
        (["recognize", "--optimizer", "viewpoint_sweep", "--stall-sec", "0"], "--stall-sec"),
        (["recognize", "--recognizer", "gabor", "--model", "x", "--occlusion-edge-m", "0.03"],
         "--occlusion-edge-m applies to the bof recognizer only"),
        (["experiments", "recognition", "--out", "x", "--only", "tea_box", "tea_box"], "tea_box"),
        (["experiments", "recognition", "--out", "x", "--methods", "random_walk", "--conditions", "dim-light"],
         "run only nn_esc and passive"),
    ],
)
def test_bad_cli_input_gives_clear_error(argv, needle, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == 2
    assert needle in capsys.readouterr().err


def test_unreadable_object_set(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("objects: [\n")
    with pytest.raises(SystemExit):
        cli.main(["recognize", "--objects", str(bad)])
    assert "bad.yaml" in capsys.readouterr().err


def _model_folder(path, sha="0" * 64):
    """A folder whose model.json names a model by its arrays' SHA-256 (all protocol_jobs reads)."""
    path.mkdir(parents=True, exist_ok=True)
    (path / "model.json").write_text(json.dumps({"arrays_sha256": sha}))
    return path


def test_a_runs_seed_does_not_depend_on_the_subset_or_the_order(tmp_path):
    names = ["a", "b", "c"]
    model = _model_folder(tmp_path / "model")
    full = rec.protocol_jobs("set.yaml", model, objects=names)
    subset = rec.protocol_jobs("set.yaml", model, objects=["c", "a"], angles=(300, 60), methods=("passive", "nn_esc"))
    key = ("object", "platform_angle_deg", "occlusion", "lighting", "optimizer")
    seed = {tuple(j[k] for k in key): j["seed"] for j in full}
    assert subset and all(j["seed"] == seed[tuple(j[k] for k in key)] for j in subset)
    # Every method of a condition shares its seed (the same initial direction).
    by_condition = {}
    for j in full:
        by_condition.setdefault(tuple(j[k] for k in key[:4]), set()).add(j["seed"])
    assert all(len(s) == 1 for s in by_condition.values())
    assert len({next(iter(s)) for s in by_condition.values()}) == len(by_condition)


def test_jobs_name_their_model_by_content_and_take_a_subset_of_conditions(tmp_path):
    a, b = _model_folder(tmp_path / "a", "1" * 64), _model_folder(tmp_path / "b", "2" * 64)
    jobs = rec.protocol_jobs("set.yaml", a, objects=["x"], angles=(0,), methods=("nn_esc",))
    assert {j["model_sha256"] for j in jobs} == {"1" * 64}
    # Retrained in place (same folder, other arrays): other run ids, so no old run counts as done.
    (a / "model.json").write_text(json.dumps({"arrays_sha256": "3" * 64}))
    again = rec.protocol_jobs("set.yaml", a, objects=["x"], angles=(0,), methods=("nn_esc",))
    assert not {make_run_id(j) for j in jobs} & {make_run_id(j) for j in again}
    two = rec.protocol_jobs("set.yaml", b, objects=["x"], angles=(0,), methods=("nn_esc", "passive"),
                            conditions=["no-occlusion", "dim_light"])
    assert sorted({condition_name(j["occlusion"], j["lighting"]) for j in two}) == \
        ["dim light", "no occlusion"]
    with pytest.raises(ValueError, match=r"--conditions must be a non-empty subset of \['no-occlusion', .*got \['fog'\]"):
        rec.protocol_jobs("set.yaml", b, objects=["x"], conditions=["fog"])
    with pytest.raises(ValueError, match="no readable arrays_sha256"):
        rec.protocol_jobs("set.yaml", tmp_path / "nothing", objects=["x"])


def test_trace_records_the_objective_parts_and_the_nn_esc_state(object_set, model, tmp_path, monkeypatch):
    from av_drake.recognition import run as rec_run
    from av_drake.recognition.trace import TRACE_COLUMNS

    there_before_summary, write_summary = [], rec_run.write_summary

    def summary_last(folder, summary):  # summary.json is the run folder's last file, after the trace
        there_before_summary.extend(sorted(p.name for p in folder.iterdir()))
        write_summary(folder, summary)

    monkeypatch.setattr(rec_run, "write_summary", summary_last)
    params = rec.RecognitionParams(duration_sec=1.0, stop_probability=1.0, nn_esc_fg_filter_sec=0.5)
    rec.run_recognition(_scenario(object_set, object="tea_box", seed=2), params, model, out_dir=tmp_path,
                        trace=True)
    assert "optimizer_trace.csv" in there_before_summary and "trajectory.csv" in there_before_summary
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*there_before_summary, "summary.json"])
    with open(tmp_path / "optimizer_trace.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == list(TRACE_COLUMNS)
    assert len(rows) == pytest.approx(7, abs=1)  # one per loop sample
    col = {c: np.array([float(r[c]) for r in rows]) for c in TRACE_COLUMNS if c != "best_class"}
    assert np.allclose(np.diff(col["t"]), 1.0 / 7.0)
    assert col["f"] == pytest.approx(col["f_g_objective"] + col["f_s"] + col["f_o"], abs=1e-4)  # 6 digits
    U = params.nn_esc.U
    assert set(np.round(col["h1"], 9)) <= {-U, U} and set(np.round(col["h2"], 9)) <= {0.0, U}
    assert np.hypot(col["u_x"], col["u_y"]) == pytest.approx(U)
    assert np.all(col["heading"] == 0.0)  # turned only by restart_mode "redraw"
    # The filter (NN-ESC only): f_g in the objective follows y_k = y_k-1 + a (f_g,k - y_k-1) on
    # the recognizer's f_g, restarted whenever the supervisor restarts the optimizer.
    from av_drake.control.objective import fg_filter_gain

    a = fg_filter_gain(0.5, 1.0 / 7.0)
    fg, fo = col["f_g"], col["f_g_objective"]
    for k in range(1, len(rows)):
        if col["restart"][k] < 0.5:
            assert fo[k] == pytest.approx(fo[k - 1] + a * (fg[k] - fo[k - 1]), abs=1e-4)
    assert not np.allclose(fg, fo)


def test_fg_filter_is_the_nn_esc_s_only():
    from av_drake.recognition.loop import loop_objective_params

    for optimizer in rec.OPTIMIZERS:
        p = rec.RecognitionParams(optimizer=optimizer, nn_esc_fg_filter_sec=0.7)
        assert loop_objective_params(p).fg_time_constant == (0.7 if optimizer == "nn_esc" else 0.0)
    with pytest.raises(ValueError, match="nn_esc_fg_filter_sec"):
        rec.RecognitionParams(nn_esc_fg_filter_sec=-1.0)


def test_noise_scale_with_the_fg_filter_uses_the_filtered_noise():
    from types import SimpleNamespace

    from av_drake.control.objective import fg_filter_gain, filtered_noise_ratio
    from av_drake.recognition.loop import loop_fg_scale

    model = SimpleNamespace(metadata={"fg_noise": {"std_median": 0.2}})
    raw = 0.08 / (3 * 0.2)  # delta_1 = 3 noise stds of the unfiltered f_g
    assert loop_fg_scale(rec.RecognitionParams(fg_scale="noise"), model) == pytest.approx(raw)
    a = fg_filter_gain(0.5, 1.0 / 7.0)
    p = rec.RecognitionParams(fg_scale="noise", nn_esc_fg_filter_sec=0.5)
    assert loop_fg_scale(p, model) == pytest.approx(raw / math.sqrt(a / (2 - a)))
    assert filtered_noise_ratio(a) == pytest.approx(math.sqrt(a / (2 - a)))
    # A baseline sees neither the filter nor its scale; "margin" is never scaled.
    assert loop_fg_scale(dc.replace(p, optimizer="random_walk"), model) == pytest.approx(raw)
    # "auto" (the default): the noise scale for the NN-ESC, margin units for every baseline
    # (perturbation ESC's gain was set in margin units; the scale would slow it four times).
    assert loop_fg_scale(rec.RecognitionParams(), model) == pytest.approx(raw)
    for optimizer in rec.OPTIMIZERS[1:]:
        assert loop_fg_scale(rec.RecognitionParams(optimizer=optimizer), model) == 1.0
        assert loop_fg_scale(rec.RecognitionParams(optimizer=optimizer, fg_scale="noise"), model) == pytest.approx(raw)
    assert loop_fg_scale(dc.replace(p, fg_scale="margin"), model) == 1.0
    # The NN-ESC's noise multiple K puts delta_1 at K noise stds (the baselines keep 3).
    wide = rec.RecognitionParams(fg_scale="noise", nn_esc_noise_multiple=6.0)
    assert loop_fg_scale(wide, model) == pytest.approx(0.08 / (6 * 0.2))
    assert loop_fg_scale(dc.replace(wide, optimizer="random_walk"), model) == pytest.approx(raw)
    for bad in (0.0, -1.0, float("nan"), True):
        with pytest.raises(ValueError, match="nn_esc_noise_multiple"):
            rec.RecognitionParams(nn_esc_noise_multiple=bad)


def test_time_arc_sets_eq16_per_cycle_for_the_nn_esc_only():
    from types import SimpleNamespace

    from av_drake.recognition.loop import loop_objective_params

    model = SimpleNamespace(metadata={"fg_noise": {"std_median": 0.2}})
    p = rec.RecognitionParams(nn_esc_time_arc_deg=30.0, fg_scale="margin")
    o = loop_objective_params(p, model)
    assert o.reset_on_cycle and o.improvement_threshold == pytest.approx(3 * 0.2)  # margin units
    assert o.tau_o == pytest.approx(0.35 * math.radians(30.0) / 0.02)
    assert o.mu_o * math.log(o.tau_o * 7.0) == pytest.approx(p.nn_esc.Delta)
    # With the noise scale the threshold is delta_1 (3 noise stds of the scaled f_g).
    assert loop_objective_params(dc.replace(p, fg_scale="noise"), model).improvement_threshold == pytest.approx(0.08)
    for optimizer in rec.OPTIMIZERS[1:]:  # the baselines keep the default eq. 16
        b = loop_objective_params(dc.replace(p, optimizer=optimizer), model)
        assert not b.reset_on_cycle and b.improvement_threshold == 0.0 and b.tau_o == 20.0
    with pytest.raises(ValueError, match="needs the model"):
        loop_objective_params(p)
    with pytest.raises(ValueError, match="nn_esc_time_arc_deg"):
        rec.RecognitionParams(nn_esc_time_arc_deg=-5.0)


def test_run_options_reach_the_params():
    from av_drake.recognition.protocol import recognition_params

    p = recognition_params("nn_esc", run_options={"restart_mode": "keep", "nn_esc_time_arc_deg": 30.0})
    assert p.nn_esc.restart_mode == "keep" and p.nn_esc_time_arc_deg == 30.0
    with pytest.raises(ValueError, match="restart_mode"):
        recognition_params("nn_esc", run_options={"restart_mode": "sideways"})
    assert recognition_params("nn_esc", run_options={"class_margin": 0.1}).class_margin == 0.1
    assert recognition_params("nn_esc", run_options={"nn_esc_noise_multiple": 4.5}).nn_esc_noise_multiple == 4.5
    with pytest.raises(ValueError, match="class_margin"):
        recognition_params("nn_esc", run_options={"class_margin": 1.5})


def test_evidence_term_adds_its_weight_per_doubling_of_the_features(object_set, model):
    from av_drake.recognition.loop import EvidenceTerm

    term = EvidenceTerm(0.08)
    context = term.CreateDefaultContext()
    values = []
    for n in (0.0, 1.0, 100.0, 200.0):
        term.GetInputPort("f_g").FixValue(context, [0.5])
        term.GetInputPort("num_features").FixValue(context, [n])
        values.append(term.GetOutputPort("f").Eval(context)[0])
    assert values[0] == values[1] == 0.5  # no feature: log2 of 1, never -inf
    assert values[3] - values[2] == pytest.approx(0.08)
    # Wired for the NN-ESC only, and only when asked for.
    for optimizer, k, wired in (("nn_esc", 0.0, False), ("nn_esc", 1.0, True), ("random_walk", 1.0, False)):
        params = rec.RecognitionParams(optimizer=optimizer, nn_esc_evidence=k)
        loop = rec.build_recognition_loop(_scenario(object_set, object="tea_box"), params, model)
        assert loop.diagram.HasSubsystemNamed("evidence") == wired, (optimizer, k)
    with pytest.raises(ValueError, match="nn_esc_evidence"):
        rec.RecognitionParams(nn_esc_evidence=-1.0)


def test_top_score_is_the_largest_class_distance_and_feeds_the_nn_esc_only(object_set, model):
    from av_drake.recognition.loop import TopScore

    top = TopScore(3)
    context = top.CreateDefaultContext()
    top.get_input_port().FixValue(context, [-0.4, 0.3, -1.2])
    assert top.get_output_port().Eval(context)[0] == pytest.approx(0.3)
    top.get_input_port().FixValue(context, [-0.4, -0.9, -0.2])  # every class says "not me"
    assert top.get_output_port().Eval(context)[0] == pytest.approx(-0.2)
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="num_classes"):
            TopScore(bad)
    # In the loop: the objective's f_g is the recognizer's largest score (after the noise
    # scale), for the NN-ESC only. The recognizer's state is set so that the most probable
    # class (0) is not the one with the largest distance (1).
    from av_drake.recognition.loop import loop_fg_scale

    k = len(SUBSET)
    scores = np.linspace(-0.9, -0.2, k)[::-1].copy()
    scores[[0, 1]] = [-0.6, 0.4]
    probabilities = np.full(k, 0.1 / (k - 1))
    probabilities[0] = 0.9
    for optimizer, fg_class, wired in (("nn_esc", "best", False), ("nn_esc", "max", True),
                                       ("perturbation_esc", "max", False)):
        params = rec.RecognitionParams(optimizer=optimizer, nn_esc_fg_class=fg_class)
        loop = rec.build_recognition_loop(_scenario(object_set, object="tea_box"), params, model)
        assert loop.diagram.HasSubsystemNamed("top_score") == wired, (optimizer, fg_class)
        context = loop.diagram.CreateDefaultContext()
        state = np.concatenate([probabilities, probabilities, scores, [0.0, scores[0], 50.0, 1.0]])
        loop.recognizer.GetMyMutableContextFromRoot(context).SetDiscreteState(state)
        signals = loop.diagram.GetSubsystemByName("run_signals")
        f_g = signals.GetInputPort("f_g").Eval(signals.GetMyContextFromRoot(context))[0]
        scale = loop_fg_scale(params, model)
        if optimizer == "nn_esc":
            assert scale != 1.0  # the noise scale acts on TopScore's output
        assert f_g == pytest.approx(scale * (scores[1] if wired else scores[0])), (optimizer, fg_class)
    with pytest.raises(ValueError, match="nn_esc_fg_class"):
        rec.RecognitionParams(nn_esc_fg_class="worst")
    from av_drake.recognition.protocol import recognition_params
    assert recognition_params("nn_esc", run_options={"nn_esc_fg_class": "max"}).nn_esc_fg_class == "max"


def test_the_escape_leg_sits_between_the_nn_esc_and_the_viewsphere_only_when_asked(object_set, model):
    # On by default (STALL_SEC; docs/recognition_studies.md), off with 0, never for another optimizer.
    assert rec.RecognitionParams().nn_esc_stall_sec == 5.0
    for optimizer, stall, wired in (("nn_esc", 0.0, False), ("nn_esc", 5.0, True), ("random_walk", 5.0, False)):
        params = rec.RecognitionParams(optimizer=optimizer, nn_esc_stall_sec=stall)
        loop = rec.build_recognition_loop(_scenario(object_set, object="tea_box"), params, model)
        assert loop.diagram.HasSubsystemNamed("stall_escape") == wired, (optimizer, stall)
        from av_drake.recognition.run import _escape_legs
        legs = _escape_legs(loop.diagram, loop.diagram.CreateDefaultContext())
        assert legs == (0 if wired else None), (optimizer, stall, legs)  # the summary's escape_legs
        if wired:  # the leg's threshold is the NN-ESC's delta_1 and its speed the NN-ESC's U
            escape = loop.diagram.GetSubsystemByName("stall_escape")
            assert escape.params.threshold == params.nn_esc.delta1 and escape.params.speed == params.nn_esc.U
            # Legs end where the run's workspace barrier is zero.
            from av_drake.recognition.loop import loop_objective_params
            onset = loop_objective_params(params, model).barrier.onset
            assert escape.params.clear_m == pytest.approx(onset) and onset > 0.05
            viewsphere = loop.viewsphere.GetInputPort("velocity")
            assert loop.diagram.connection_map()[(loop.viewsphere, viewsphere.get_index())] == \
                (escape, escape.GetOutputPort("velocity").get_index())
    with pytest.raises(ValueError, match="nn_esc_leg_sec"):
        rec.RecognitionParams(nn_esc_leg_sec=float("inf"))
    from av_drake.recognition.protocol import recognition_params
    assert recognition_params("nn_esc", run_options={"nn_esc_stall_sec": 4.0}).nn_esc_stall_sec == 4.0


def test_no_class_restart_disconnects_the_nn_esc_restart_only(object_set, model):
    for optimizer, class_restart, connected in (("nn_esc", True, True), ("nn_esc", False, False),
                                                ("random_walk", False, True)):
        params = rec.RecognitionParams(optimizer=optimizer, nn_esc_class_restart=class_restart)
        loop = rec.build_recognition_loop(_scenario(object_set, object="tea_box"), params, model)
        context = loop.diagram.CreateDefaultContext()
        for name in (optimizer, "objective"):
            system = loop.diagram.GetSubsystemByName(name)
            port = system.GetInputPort("restart")
            assert port.HasValue(system.GetMyContextFromRoot(context)) == connected, (optimizer, name)
    with pytest.raises(ValueError, match="nn_esc_class_restart"):
        rec.RecognitionParams(nn_esc_class_restart="no")


def test_landscape_tool_renders_a_grid_resumes_and_reads_results(object_set, model_dir, tmp_path, capsys):
    from tests._tools import load_tool

    land = load_tool("recognition_landscape")
    results = tmp_path / "results.jsonl"
    results.write_text(json.dumps({"object": "tea_box", "platform_angle_deg": 0, "occlusion": False,
                                   "lighting": "nominal", "optimizer": "nn_esc", "success": True}) + "\n")
    argv = ["--out", str(tmp_path / "land"), "--objects", str(object_set), "--model", str(model_dir),
            "--only", "tea_box", "--angles", "0", "--conditions", "no-occlusion", "--az-step", "170",
            "--el-step", "35", "--plot", "--results", str(results)]
    assert land.main(argv) == 0
    lines = (tmp_path / "land" / "landscape.jsonl").read_text().splitlines()
    (case,) = [json.loads(s) for s in lines]
    assert case["azimuths_deg"] == [10.0, 180.0, 350.0] and case["elevations_deg"] == [10.0, 45.0, 80.0]
    p = np.array(case["p_true"])
    assert p.shape == (3, 3) and np.all((p >= 0) & (p <= 1)) and case["start_p_true"] == p[1, 1]
    n = np.array(case["num_features"])
    assert n.shape == (3, 3) and n.dtype.kind == "i" and np.all(n >= 0) and n[1, 1] > 0  # the start view sees the box
    good = (p >= 0.95) & np.array(case["correct"])
    assert case["share_95"] == pytest.approx(good.mean())
    assert (tmp_path / "land" / "no_occlusion_tea_box_0.png").is_file()
    table = capsys.readouterr().out
    row = [r for r in table.splitlines() if r.startswith("| no occlusion | nn_esc |")][0].split("|")[3:-1]
    col = land.distance_bins().index(land.distance_bin(case["nearest_95_deg"]))
    assert row[col].strip() == "1/1"
    assert land.main(argv) == 0  # resumes: the finished case is not rendered again
    assert len((tmp_path / "land" / "landscape.jsonl").read_text().splitlines()) == 1
    assert case["exposure"] == 1.0 and len(case["model_sha256"]) == 64
    # The same folder refuses another grid or exposure instead of mixing them.
    for other, needle in ((["--az-step", "85"], "another grid"), (["--exposure", "0.5"], "exposure")):
        assert land.main(argv + other) == 2
        assert needle in capsys.readouterr().err
    assert len((tmp_path / "land" / "landscape.jsonl").read_text().splitlines()) == 1


def test_condition_settings_invert_condition_name():
    from av_drake.recognition.protocol import CONDITIONS, condition_name, condition_settings

    for condition in CONDITIONS:
        assert condition_name(*condition_settings(condition)) == condition
    assert condition_settings("side light") == (False, "side")
    with pytest.raises(ValueError, match="fog"):
        condition_settings("fog")


def test_protocol_job_builds_its_base_scene(object_set, model_dir):
    """A job's ``scene`` is the world it runs in: the occluder moved under the table hides
    nothing, so the occluded run starts as the unoccluded one, unlike the default occluder."""
    from av_drake.recognition.scene import scene_overrides
    from av_drake.station.scenario import OccluderParams

    name = SUBSET[2]
    job = dict(object_set=str(object_set), object=name, platform_angle_deg=0.0, lighting="nominal",
               optimizer="passive", seed=1, model_dir=str(model_dir), duration_sec=0.1)
    hidden = scene_overrides(Scenario(occluder=OccluderParams(xyz=[0.0, 0.0, -0.4])))
    assert hidden == {"occluder": {"xyz": [0.0, 0.0, -0.4]}}
    p = {key: rec.recognition_job({**job, **extra})["initial_p_true"] for key, extra in (
        ("clear", {"occlusion": False}), ("occluded", {"occlusion": True}),
        ("hidden", {"occlusion": True, "scene": hidden}))}
    assert p["hidden"] == pytest.approx(p["clear"], abs=1e-9)
    # Compared as log(1 - p): a confident recognizer's probabilities differ in the last digits.
    assert abs(np.log1p(-min(p["occluded"], 1 - 1e-12)) - np.log1p(-min(p["clear"], 1 - 1e-12))) > 1e-3, p


def test_protocol_folder_resumes_from_another_clone(object_set, model_dir, tmp_path):
    """The object set's path is not part of what a run is: the same set at another path (a
    fresh clone) finds the folder's runs finished instead of running them again."""
    import shutil

    size = rec.TrainingSize(n_train=14, n_calib=8, n_test=6)
    kw = dict(objects=SUBSET[:1], methods=("passive",), angles=(0,), conditions=("no occlusion",), size=size,
              progress=False)
    first = rec.run_protocol(tmp_path / "out", object_set=object_set, **kw)
    clone = tmp_path / "clone" / object_set.name
    clone.parent.mkdir()
    shutil.copy(object_set, clone)
    again = rec.run_protocol(tmp_path / "out", object_set=clone, **kw)
    assert [r["run_id"] for r in again] == [r["run_id"] for r in first]
    assert len(load_results(tmp_path / "out" / "results.jsonl")) == 1
    assert "Last invocation: 0 runs" in (tmp_path / "out" / "table.md").read_text()


def test_protocol_folder_refuses_an_edited_object_set(object_set, model_dir, tmp_path):
    """With --model the recognizer is not retrained when the set changes; the lines' digest
    keeps the folder's runs of the old content from being taken for runs of the new."""
    import shutil

    mine = tmp_path / "mine" / object_set.name
    mine.parent.mkdir()
    shutil.copy(object_set, mine)
    kw = dict(objects=SUBSET[:1], methods=("passive",), angles=(0,), conditions=("no occlusion",),
              model_dir=model_dir, duration_sec=0.3, progress=False)
    (line,) = rec.run_protocol(tmp_path / "out", object_set=mine, **kw)
    from av_drake.station.objects import object_set_digest

    assert line["object_set_sha256"] == object_set_digest(mine)
    mine.write_text(mine.read_text().replace(f"name: {SUBSET[0]},", f"name: {SUBSET[0]}, scale: 2.0,"))
    with pytest.raises(ValueError, match="the set was edited"):
        rec.run_protocol(tmp_path / "out", object_set=mine, **kw)


def test_summary_line_of_an_object_the_model_does_not_know():
    from av_drake.recognition.cli import summary_line

    summary = dict(object="tin_7", recognizer="bof", initial_guess="mug", initial_p_true=None, final_guess="mug",
                   correct_final=False, stopped_at_95=False, time_to_95=None, sim_time=3.0, wall_time=2.0,
                   steps_past_bound=0)
    line = summary_line(summary)
    assert "not a class of the model" in line and "None" not in line
    assert "95% not reached (best class)" in line
    assert "p_true 0.42" in summary_line({**summary, "initial_p_true": 0.42})
    reached = summary_line({**summary, "stopped_at_95": True, "time_to_95": 6.7142857, "stop_on": "true_class"})
    assert "95% reached at t = 6.71 s (true class), 3.0 s simulated in 2.0 s" in reached
    assert "most probable at the end" not in reached
    # The final guess (the highest probability seen) and another class most probable at the end.
    other = summary_line({**summary, "final_best_class": "tin_7", "final_p_best": 0.7})
    assert "final guess mug (the object is not a class: the class of the highest probability seen; at the end " \
           "tin_7 is the most probable, p 0.70)" in other
    assert "most probable" not in summary_line({**summary, "final_best_class": "mug", "final_p_best": 0.7})


def test_recognize_records_its_model_and_warns_about_another_radius(object_set, model_dir, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["recognize", "--objects", str(object_set), "--object", SUBSET[1], "--model", str(model_dir),
            "--optimizer", "passive", "--out", str(out), "--no-progress"]
    assert cli.main(argv) == 0
    settings = json.loads((out / "summary.json").read_text())["settings"]
    assert settings["model"]["dir"] == str(model_dir.resolve())
    assert settings["model"]["sha256"] == json.loads((model_dir / "model.json").read_text())["arrays_sha256"]
    assert "warning" not in capsys.readouterr().err  # trained for the run's radius and camera
    # The same model copied with another training radius in its metadata: a run says so.
    import shutil

    other = tmp_path / "other_radius"
    shutil.copytree(model_dir, other)
    doc = json.loads((other / "model.json").read_text())
    doc["metadata"]["training"]["radius"] = 0.3
    (other / "model.json").write_text(json.dumps(doc))
    argv[argv.index("--model") + 1] = str(other)
    argv[argv.index("--out") + 1] = str(tmp_path / "run2")
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "radius: trained 0.3, run 0.35" in err


def test_protocol_folder_refuses_runs_of_the_fixed_camera(object_set, model_dir, tmp_path):
    """Runs of earlier versions (fixed exposure, no ``initial_exposure``) have today's run ids
    under the default scene; a batch with the auto exposure refuses to pass them for its own."""
    size = rec.TrainingSize(n_train=14, n_calib=8, n_test=6)
    kw = dict(objects=SUBSET[:1], methods=("passive",), angles=(0,), conditions=("no occlusion",), size=size,
              progress=False)
    (line,) = rec.run_protocol(tmp_path / "out", object_set=object_set, **kw)
    assert line["initial_exposure"] == 1.0  # nominal light: the scene's own exposure
    path = tmp_path / "out" / "results.jsonl"
    old = {k: v for k, v in json.loads(path.read_text()).items() if k != "initial_exposure"}
    path.write_text(json.dumps(old) + "\n")
    with pytest.raises(ValueError, match="1 runs of the fixed-exposure camera"):
        rec.run_protocol(tmp_path / "out", object_set=object_set, **kw)
    # The fixed camera, asked for, is another scene: its own folder, and its lines need no exposure.
    scene = {"camera": {"auto_exposure": False}}
    (fixed,) = rec.run_protocol(tmp_path / "fixed", object_set=object_set, scene=scene, **kw)
    assert fixed["run_id"] != line["run_id"] and fixed["initial_exposure"] == 1.0


def test_protocol_refuses_a_model_that_does_not_know_the_objects(object_set, model_dir, tmp_path):
    """A --model trained on another set: every run of an object it does not know would fail;
    refused before any run, naming the objects (and no folder is made)."""
    other = tmp_path / "other.yaml"
    library = load_object_set(builtin_object_set())
    other.write_text("objects:\n" + "".join(f"  - {{name: {n}, mesh: {library.get(n).mesh}}}\n"
                                             for n in (SUBSET[0], "soup_can")))
    with pytest.raises(ValueError, match=r"knows the classes .* not the objects \['soup_can'\]"):
        rec.run_protocol(tmp_path / "out", object_set=other, model_dir=model_dir, methods=("passive",),
                         angles=(0,), conditions=("no occlusion",), progress=False)
    assert not (tmp_path / "out").exists()


def test_recognize_warns_when_the_model_does_not_know_the_object(object_set, model_dir, tmp_path, capsys):
    other = tmp_path / "other.yaml"
    library = load_object_set(builtin_object_set())
    other.write_text("objects:\n" + "".join(f"  - {{name: {n}, mesh: {library.get(n).mesh}}}\n"
                                             for n in (SUBSET[0], "soup_can")))
    cli.main(["recognize", "--objects", str(other), "--object", "soup_can", "--model", str(model_dir),
              "--optimizer", "passive", "--duration", "0.3", "--out", str(tmp_path / "run"), "--no-progress"])
    assert "'soup_can' is not one of the classes of the model" in capsys.readouterr().err


def test_an_occluder_farther_than_the_camera_is_warned(object_set, model, capsys):
    from av_drake.station.scenario import OccluderParams

    far = OccluderParams(enabled=True, xyz=[1.0, 1.0, OccluderParams().xyz[2]])
    rec.build_recognition_loop(_scenario(object_set, object=SUBSET[0], occluder=far), rec.RecognitionParams(), model)
    assert "warning: the occluder stands" in capsys.readouterr().err
    rec.build_recognition_loop(_scenario(object_set, object=SUBSET[0], occluder=OccluderParams(enabled=True)),
                               rec.RecognitionParams(), model)
    assert "occluder stands" not in capsys.readouterr().err
