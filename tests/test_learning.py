"""Learning objects by manipulation on the iiwa station (Sec. 3-5.2): the pipeline and its protocol."""

import dataclasses as dc
import json

import cv2
import numpy as np
import pytest

from av_drake.object_learning import learning_protocol
from av_drake.object_learning.learning import (
    LearningParams, check_object_found, learn_background_away, learn_hand, render_frame)
from av_drake.object_learning.learning_systems import (
    ArmMaskProjector, DepthDisparity, EmObjectFeature, HandRegionEmSegmenter, SnapshotRecorder, StereoDisparity)
from av_drake.object_learning.robot_geometry import depth_arm_mask, depth_image, robot_shapes
from av_drake.object_learning.loop import intrinsics
from av_drake.perception.background_model import learn_background
from av_drake.perception.hand_model import learn_hand_model
from av_drake.station.scenario import CameraParams, Scenario
from av_drake.station.station import MakeStation, model_render_labels
from tests._tools import port_mismatches

W, H = 160, 120


def _scenario(**kw):
    return Scenario(robot="iiwa", backdrop=True, camera=CameraParams(width=W, height=H, rate_hz=4.0), **kw)


@pytest.fixture(scope="module")
def station():
    st = MakeStation(_scenario())
    return st, st.camera_pose(st.home_q), intrinsics(st.camera_info)


@pytest.fixture(scope="module")
def protocol(tmp_path_factory):
    """A short protocol run on the set's first three objects (small images, few snapshots)."""
    from av_drake.paths import builtin_object_set
    from av_drake.station.objects import load_object_set

    out = tmp_path_factory.mktemp("learning")
    names = [s.name for s in load_object_set(builtin_object_set())][:3]
    results = learning_protocol.run_learning_protocol(
        out, only=names, train_views=12, test_views=16, width=W, height=H, rate_hz=4.0, scan_sec=6.0,
        keep_windows=True, progress=False)
    return out, names, results


def test_short_learning_run_beats_chance_on_held_out_snapshots(protocol):
    out, names, results = protocol
    chance = 100.0 / len(names)
    print(json.dumps(results["rows"]), results["segmentation_iou"])
    for row in ("label_image", "em"):
        r = results["rows"][row]
        assert r["correct"] + r["errors"] >= 0.9 * 16 * len(names)  # the held-out test views
        assert r["rate"] > chance + 30.0, (row, r)
        lo, hi = r["ci95"]
        assert lo <= r["rate"] <= hi
    assert set(results["segmentation_iou"]) == set(names)
    assert all(0.0 < v <= 1.0 for v in results["segmentation_iou"].values())
    for f in ("table.md", "results.json", "fig4_segmentation.png", "fig6_snapshots.png", "hand_eye.json"):
        assert (out / f).is_file(), f
    assert "94.2" in (out / "table.md").read_text() and "95.3" in (out / "table.md").read_text()
    # the colour weight was selected on the training lights, every candidate rated
    cw = results["colour_weight"]
    assert set(map(float, cw["validation_rates"])) == set(learning_protocol.COLOUR_WEIGHTS)
    assert cw["value"] in learning_protocol.COLOUR_WEIGHTS
    assert cw["validation_rates"][str(cw["value"])] == max(cw["validation_rates"].values())
    assert ("rows_jets_only" in results) == (cw["value"] > 0)
    assert "Features: grey Gabor jets" in (out / "table.md").read_text()


def test_servo_runs_on_the_segmenters_centre_and_size(protocol):
    out, names, _ = protocol
    lines = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    assert len(lines) == 3 * len(names)  # two training lights, one test scan
    for line in lines:
        assert line["error"] is None
        # the EM found the object in every scanned frame and the servo, fed by it, centred it
        assert line["present_fraction"] > 0.9
        assert line["centred_center_error_px"] < 0.12 * W, line
        assert 0.6 < line["centred_size_ratio"] < 1.4, line


def test_the_protocol_resumes_without_running_anything_new(protocol, monkeypatch):
    out, names, results = protocol
    before = (out / "results.jsonl").read_text()

    def must_not_run(params, **_):
        raise AssertionError(f"rerun of a finished scan {params['object']} {params['split']}")

    monkeypatch.setattr(learning_protocol, "learning_job", must_not_run)
    again = learning_protocol.run_learning_protocol(
        out, only=names, train_views=12, test_views=16, width=W, height=H, rate_hz=4.0, scan_sec=6.0,
        keep_windows=True, progress=False)
    assert (out / "results.jsonl").read_text() == before
    assert again["rows"] == results["rows"]


def test_a_moved_run_folder_resumes(protocol, tmp_path, monkeypatch):
    import shutil

    out, names, results = protocol
    moved = tmp_path / "moved"
    shutil.copytree(out, moved)

    def must_not_run(params, **_):
        raise AssertionError(f"rerun of a finished scan {params['object']} {params['split']}")

    monkeypatch.setattr(learning_protocol, "learning_job", must_not_run)
    again = learning_protocol.run_learning_protocol(
        moved, only=names, train_views=12, test_views=16, width=W, height=H, rate_hz=4.0, scan_sec=6.0,
        keep_windows=True, progress=False)
    assert again["rows"] == results["rows"]


def test_a_folder_resumes_on_the_same_set_elsewhere_and_refuses_an_edited_one(protocol, tmp_path, monkeypatch):
    """Another clone (the same set at another path) finds every scan done; an edited set is refused."""
    import shutil

    from av_drake.paths import builtin_object_set

    out, names, results = protocol
    moved, clone = tmp_path / "moved", tmp_path / "clone"
    shutil.copytree(out, moved)
    shutil.copytree(builtin_object_set().parent, clone)

    def must_not_run(params, **_):
        raise AssertionError(f"rerun of a finished scan {params['object']} {params['split']}")

    monkeypatch.setattr(learning_protocol, "learning_job", must_not_run)
    kw = dict(only=names, train_views=12, test_views=16, width=W, height=H, rate_hz=4.0, scan_sec=6.0,
              keep_windows=True, progress=False)
    again = learning_protocol.run_learning_protocol(moved, object_set=clone / "objects.yaml", **kw)
    assert again["rows"] == results["rows"]
    texture = next((clone / names[0]).glob("*.png"))
    texture.write_bytes(texture.read_bytes() + b"edited")
    with pytest.raises(ValueError, match=r"holds runs of the object set .*objects.yaml, not .*clone/objects.yaml"):
        learning_protocol.run_learning_protocol(moved, object_set=clone / "objects.yaml", **kw)


def _rerun_recording_scans(folder, names, monkeypatch):
    """Rerun the fixture's protocol in ``folder``; ((object, split) of each scan run, results)."""
    real, ran = learning_protocol.learning_job, []

    def recording(params, **kw):
        ran.append((params["object"], params["split"]))
        return real(params, **kw)

    monkeypatch.setattr(learning_protocol, "learning_job", recording)
    again = learning_protocol.run_learning_protocol(
        folder, only=names, train_views=12, test_views=16, width=W, height=H, rate_hz=4.0, scan_sec=6.0,
        keep_windows=True, progress=False)
    return ran, again


def test_a_scan_whose_file_was_lost_is_scanned_again(protocol, tmp_path, monkeypatch):
    import shutil

    out, names, results = protocol
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "scans" / f"{names[1]}_test.npz").unlink()
    ran, again = _rerun_recording_scans(copy, names, monkeypatch)
    assert ran == [(names[1], "test")]
    assert (copy / "scans" / f"{names[1]}_test.npz").is_file()
    assert again["rows"] == results["rows"]  # the scans are deterministic


def test_a_scan_file_rewritten_by_other_settings_is_scanned_again(protocol, tmp_path, monkeypatch):
    """A scan of other settings into the same folder rewrites the file a finished line names: that
    line must not count as done (its features are no longer its scan's)."""
    import shutil

    out, names, results = protocol
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    shutil.copyfile(copy / "scans" / f"{names[1]}_test.npz", copy / "scans" / f"{names[0]}_test.npz")
    ran, again = _rerun_recording_scans(copy, names, monkeypatch)
    assert ran == [(names[0], "test")]
    assert again["rows"] == results["rows"]


def test_corrupt_scan_file_is_named(protocol, tmp_path):
    import shutil

    out, names, _ = protocol
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "scans" / f"{names[1]}_test.npz").write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match=f"{names[1]}_test.npz is missing or corrupt"):
        learning_protocol.evaluate(copy, names, protocol[2]["object_set"], seed=0)


def test_arm_mask_from_the_robots_geometry_matches_the_rendered_arm(station):
    st, X_WC, K = station
    ctx = st.CreateDefaultContext()
    q = np.array(st.home_q)  # the object in front of the arm's upper links
    st.set_joint_positions(ctx, q)
    depth = st.GetOutputPort("camera.depth_image").Eval(ctx).data[..., 0]
    label = st.GetOutputPort("camera.label_image").Eval(ctx).data[..., 0]
    pc = st.plant.CreateDefaultContext()
    st.plant.SetPositions(pc, q)
    shapes = robot_shapes(st, part="arm") + robot_shapes(st, part="hand")
    ours = depth_image(st.plant, pc, shapes, X_WC, K, (W, H))
    robot = np.isin(label, model_render_labels(st.plant, st.scene_graph, st.robot_instance))
    both = robot & np.isfinite(ours)
    assert both.sum() > 0.97 * robot.sum()
    assert np.median(np.abs(ours[both] - depth[both])) < 0.005  # ray cast = Drake's render
    # the object in front of the arm is not masked when the disparity says it is in front
    _, disp = render_frame(st, ctx, LearningParams(disparity="depth"))
    arm = ArmMaskProjector(st, X_WC, K, stereo_fb=K[0] * st.scenario.stereo_baseline_m)
    obj = label == st.object_label
    assert (arm.mask(q) & obj).sum() > 3 * (arm.mask(q, disp) & obj).sum()
    with pytest.raises(ValueError, match="front_trim_px"):  # at build time, not at the first frame
        ArmMaskProjector(st, X_WC, K, stereo_fb=10.0, front_trim_px=1.5)


def test_background_learned_with_the_object_in_view_is_refused(station):
    st, X_WC, K = station
    params = LearningParams()
    ctx = st.CreateDefaultContext()
    color, disp = render_frame(st, ctx, params)  # the object in the hand, in view
    background = learn_background([color] * 3, [disp] * 3, params.background)
    with pytest.raises(ValueError, match="object in view while the background was learned"):
        check_object_found(color, disp, background, None, params.em)
    # an away posture that leaves the hand in view is refused before anything is learned
    with pytest.raises(ValueError, match=r"away_poses\[0\].*hand in the camera's view"):
        learn_background_away(st, X_WC, dc.replace(params, away_poses=(tuple(st.home_q),)))


def test_hand_out_of_view_gives_an_empty_hand_model_error(tmp_path, station):
    _, X_WC, _ = station
    params = LearningParams()
    away = _scenario(initial_q=list(params.away_poses[0]))
    with pytest.raises(ValueError, match="min_pixels"):
        learn_hand(away, X_WC, params, tmp_path)


def test_pydrake_system_blocks_match_the_ports(station):
    st, X_WC, K = station
    background = learn_background([np.full((H, W, 3), 120, np.uint8)] * 3)
    rng = np.random.default_rng(0)
    blue = np.clip(np.array([20, 60, 200]) + rng.normal(0, 12, (H, W, 3)), 0, 255).astype(np.uint8)
    hand = learn_hand_model([blue], np.ones((H, W), bool))
    systems = [ArmMaskProjector(st, X_WC, K, stereo_fb=10.0), StereoDisparity(W, H), EmObjectFeature(),
               SnapshotRecorder(W, H, 0.25, lambda t, f: None), DepthDisparity(W, H, 100.0, 0.07),
               HandRegionEmSegmenter(background, hand)]
    for dut in systems:
        assert port_mismatches(dut) == []


def test_holes_in_the_disparity_go_with_their_measured_border():
    fb = 20.0
    depth = np.full((60, 80), np.inf, np.float32)
    depth[10:50, 10:70] = 1.0  # the arm's image: disparity 20 px
    disp = np.full((60, 80), 5.0, np.float32)  # the backdrop
    disp[10:50, 10:70] = 20.0
    disp[15:30, 15:40] = 30.0  # an object held in front of the arm ...
    disp[18:27, 18:37] = -1.0  # ... whose plain face has no disparity
    disp[35:45, 45:65] = -1.0  # a plain patch of the arm itself
    kw = dict(stereo_fb=fb, dilate_px=0, disparity_margin_px=2.0)
    mask = depth_arm_mask(depth, disp, **kw)
    assert not mask[15:30, 15:40].any()  # the whole object, its plain face too, is not the arm
    assert mask[35:45, 45:65].all()  # the arm's plain patch is
    assert mask[10:50, 10:70].sum() == 40 * 60 - 15 * 25
    legacy = depth_arm_mask(depth, disp, attribute_holes=False, **kw)
    assert legacy[18:27, 18:37].all() and not legacy[15:18, 15:40].any()


def test_a_plain_arm_face_touching_a_plain_object_face_stays_the_arm():
    # The object (disparity 30) held before the arm (20): its plain face (no disparity) touches
    # a plain face of the arm; one hole region, bordered mostly by the object's matched rim.
    fb = 20.0
    depth = np.full((40, 80), np.inf, np.float32)
    depth[2:38, 2:78] = 1.0
    disp = np.full((40, 80), 5.0, np.float32)
    disp[2:38, 2:78] = 20.0
    disp[6:34, 6:50] = 30.0  # the object, matched on a 6 px rim ...
    disp[12:28, 12:50] = -1.0  # ... around its plain face
    disp[12:28, 50:60] = -1.0  # the arm's plain face beside it
    kw = dict(stereo_fb=fb, dilate_px=0, disparity_margin_px=2.0)
    mask = depth_arm_mask(depth, disp, **kw)
    assert not mask[6:34, 6:50].any()  # the object and its plain face: not the arm
    assert mask[12:28, 51:60].all()  # the arm's plain face: the arm (a vote of the whole
    # hole region by its border, mostly the object's rim, gave it to the object)
    # Block matching fattens the object by a band of its disparity over the arm's plain face;
    # front_trim_px takes the band back for the arm (the object keeps its rim's core).
    fat = disp.copy()
    fat[12:28, 50:52] = 30.0
    plain = depth_arm_mask(depth, fat, **kw)
    trimmed = depth_arm_mask(depth, fat, front_trim_px=2, **kw)
    assert not plain[12:28, 50:52].any()  # the band and beyond it: not the arm
    assert trimmed[12:28, 50:60].all()
    assert not trimmed[8:32, 8:12].any() and not trimmed[8:10, 8:48].any()  # the rim's core
    assert not trimmed[12:28, 12:30].any()  # the plain face near the rim's core: the object's
    with pytest.raises(ValueError, match="front_trim_px"):
        depth_arm_mask(depth, fat, front_trim_px=-1, **kw)


def test_shared_panel_views_from_faces_yaml():
    manifest = {"regions": {"front": {"shared": None, "plain": False}, "nutrition": {"shared": "n", "plain": False},
                            "top": {"shared": None, "plain": True}},
                "faces": [{"face": "+x", "region": "front", "normal": [1, 0, 0]},
                          {"face": "+y", "region": "nutrition", "normal": [0, 1, 0]},
                          {"face": "+z", "region": "top", "normal": [0, 0, 1]}]}
    assert not learning_protocol.shows_only_shared(manifest, [1, 0, 0])
    assert learning_protocol.shows_only_shared(manifest, [0, 1, 0])
    assert learning_protocol.shows_only_shared(manifest, [0, 0, 1])
    arc = {"regions": {"front": {"shared": None, "plain": False}, "barcode": {"shared": "b", "plain": False}},
           "faces": [{"face": "own", "region": "front", "azimuth_turns": [-0.25, 0.25]},
                     {"face": "shared", "region": "barcode", "azimuth_turns": [0.25, 0.75]}]}
    assert not learning_protocol.shows_only_shared(arc, [1, 0, 0])
    assert learning_protocol.shows_only_shared(arc, [-1, 0, 0])


def test_learning_command_rejects_bad_options(tmp_path, capsys):
    from av_drake.cli import main

    for argv, needle in ((["--only", "no_such_object"], "no_such_object"),
                         (["--test-lighting", "disco"], "--test-lighting"),
                         (["--train-lighting", "nominal", "overhead"], "--train-lighting"),
                         (["--train-views", "10", "--test-views", "1000", "--scan-sec", "10"],
                          "--test-views must be in [4, --scan-sec x --rate = 10 s x 10 Hz = 100], got 1000"),
                         (["--train-views", "3"], "--train-views must be in [4,"),
                         (["--train-views", "4", "--scan-sec", "0.2"],
                          "a scan of --scan-sec x --rate = 0.2 s x 10 Hz = 2 frames is too short"),
                         (["--rate", "1e9"], "--rate must be in (0, 60] Hz"),
                         (["--objects", str(tmp_path / "missing.yaml")], "no such object-set file"),
                         (["--colour-weight", "-1"], "--colour-weight"),
                         (["--value-std", "0"], "--value-std"),
                         (["--blur-sigma", "-1"], "--blur-sigma"),
                         (["--colour-weight", "lots"], "--colour-weight")):
        with pytest.raises(SystemExit) as exc:
            main(["experiments", "learning", "--out", str(tmp_path / "o" / "deeper"), *argv])
        assert exc.value.code == 2
        assert needle in capsys.readouterr().err
        assert not (tmp_path / "o").exists()  # a refused command leaves no empty folder behind


def test_colour_weight_fixed_or_off_and_scans_without_colour_blocks(protocol, tmp_path):
    import shutil

    out, names, results = protocol
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    off = learning_protocol.evaluate(copy, names, results["object_set"], seed=0,
                                     train_lighting=learning_protocol.TRAIN_LIGHTING, colour_weight=0.0)
    assert off["colour_weight"] == {"value": 0.0, "selected_by": "given"} and "rows_jets_only" not in off
    on = learning_protocol.evaluate(copy, names, results["object_set"], seed=0,
                                    train_lighting=learning_protocol.TRAIN_LIGHTING, colour_weight=1.0)
    assert on["rows_jets_only"] == off["rows"]  # the same scans, the grey jets alone
    from av_drake.perception.gabor_recognizer import GaborJetClassifier
    assert GaborJetClassifier.load(copy / "classifier_em").gabor.colour_weight == 1.0
    for f in (copy / "scans").glob("*.npz"):  # scans made before the colour option
        with np.load(f) as z:
            kept = {k: z[k] for k in z.files if not k.endswith("_colour")}
        np.savez(f, **kept)
    with pytest.raises(ValueError, match="no colour blocks"):
        learning_protocol.evaluate(copy, names, results["object_set"], seed=0,
                                   train_lighting=learning_protocol.TRAIN_LIGHTING, colour_weight=None)
    assert learning_protocol.evaluate(copy, names, results["object_set"], seed=0, colour_weight=0.0)["rows"]
    # 'auto' with one training light: the grey jets, and the result (so the table) says why.
    one = learning_protocol.evaluate(copy, names, results["object_set"], seed=0, colour_weight=None)
    assert one["colour_weight"]["value"] == 0.0 and "one training light" in one["colour_weight"]["selected_by"]
    from av_drake.object_learning.learning_report import format_table
    assert "one training light: no light to select a weight on" in format_table(dict(results, **one))


def test_training_scans_keep_turned_views_test_scans_do_not(protocol):
    out, names, _ = protocol
    with np.load(out / "scans" / f"{names[0]}_train.npz") as tr, np.load(out / "scans" / f"{names[0]}_test.npz") as te:
        n, a, d = tr["em_features_aug"].shape
        assert (n, a, d) == (len(tr["em_valid"]), len(LearningParams().augment_rotations_deg), tr["em_features"].shape[1])
        assert te["em_features_aug"].shape[1] == 0 and te["label_features_aug"].shape[1] == 0
        ok = tr["label_valid"]
        # the turned copy is another view of the same frame, not the same features
        assert not np.array_equal(tr["label_features_aug"][ok, 0], tr["label_features"][ok])
        rows = learning_protocol._training_rows(dict(tr), "label", np.flatnonzero(ok))
        assert rows.shape == ((1 + a) * int(ok.sum()), d)


def test_scans_keep_each_views_ellipses_iou_and_windows(protocol):
    from av_drake.perception.gabor_jets import GaborJets

    out, names, _ = protocol
    with np.load(out / "scans" / f"{names[0]}_test.npz") as z:
        n = len(z["em_valid"])
        assert z["em_ellipse"].shape == (n, 5) and z["label_ellipse"].shape == (n, 5) and z["view_iou"].shape == (n,)
        ok = z["em_valid"]
        assert np.all(np.isfinite(z["em_ellipse"][ok])) and np.all(np.isnan(z["em_ellipse"][~ok]))
        iou = z["view_iou"][np.isfinite(z["view_iou"])]
        assert iou.size and np.all((iou >= 0) & (iou <= 1))
        assert z["em_window"].shape == (n, 120, 160) and z["em_window"].dtype == np.uint8
        # the kept window gives the kept features (up to the window's rounding to 8 bits)
        i = int(np.flatnonzero(ok)[0])
        f = GaborJets().features(z["em_window"][i].astype(np.float32), z["em_inside"][i])
        assert np.corrcoef(f, z["em_features"][i].astype(np.float32))[0, 1] > 0.99


def test_rates_by_view_kind_add_up(protocol):
    _, names, results = protocol
    by = results["rate_by_view"]
    for row in ("label_image", "em"):
        r = results["rows"][row]
        gap_views = sum(by[row][g]["views"] for g in ("gap <= 10 deg", "gap 10-20 deg", "gap > 20 deg"))
        assert gap_views == r["correct"] + r["errors"]
        correct = sum(by[row][g]["views"] * (by[row][g]["rate"] or 0.0) / 100.0
                      for g in ("gap <= 10 deg", "gap 10-20 deg", "gap > 20 deg"))
        assert correct == pytest.approx(r["correct"])
        if "a unique face seen" in by[row]:
            assert by[row]["a unique face seen"]["views"] + by[row]["only shared or plain faces"]["views"] == gap_views
    assert "flags" not in (results["shared_only_views"] or {})


def test_training_lights_share_the_views_between_them_and_never_use_the_test_light():
    kw = dict(seed=3, train_views=104, test_views=20, X_WC=np.eye(4).tolist(), width=W, height=H, rate_hz=4.0,
              disparity="sgbm", scan_sec=6.0)
    default = learning_protocol.learning_jobs("set.yaml", ["a", "b"], train_lighting=("nominal",), **kw)
    assert [sorted(j) for j in default] == [sorted(default[0])] * 4
    assert all(j["invalid_disparity_rate"] == learning_protocol.INVALID_DISPARITY_RATE for j in default)
    # without the missing-disparity evidence, the one-nominal-light jobs are those of earlier
    # versions: no new keys
    paper = learning_protocol.learning_jobs("set.yaml", ["a", "b"], train_lighting=("nominal",),
                                            invalid_disparity_rate=None, **kw)
    assert [sorted(j) for j in paper] == [sorted(set(default[0]) - {"invalid_disparity_rate"})] * 4
    assert "view_phase" not in default[0] and "keep_windows" not in default[0]
    jobs = learning_protocol.learning_jobs("set.yaml", ["a"], train_lighting=("nominal", "low", "grazing"), **kw)
    train = [j for j in jobs if j["split"] == "train"]
    test = [j for j in jobs if j["split"] == "test"]
    assert [j["lighting"] for j in train] == ["nominal", "low", "grazing"]
    assert [j["views"] for j in train] == [104, 104, 104] and test[0]["views"] == 20
    # the first light's scan is the one-light protocol's job (a nominal run folder resumes)
    assert train[0] == learning_protocol.learning_jobs("set.yaml", ["a"], train_lighting=("nominal",), **kw)[0]
    assert [j["lighting"] for j in learning_protocol.learning_jobs("set.yaml", ["a"], **kw)] == [
        "nominal", "low", "overhead"]
    assert [j.get("view_phase", 0.0) for j in train] == pytest.approx([0.0, 1 / 3, 2 / 3])
    assert {j["seed"] for j in train} == {3} and test[0]["seed"] == 4 and test[0]["lighting"] == "overhead"
    assert [learning_protocol.scan_stem("a", j["split"], j["lighting"]) for j in jobs] == [
        "a_train", "a_train_low", "a_train_grazing", "a_test"]
    assert learning_protocol.check_lightings(["low", "nominal"], "overhead") == ("low", "nominal")
    for lights, test_light, needle in ((["nominal", "overhead"], "overhead", "must not be a training"),
                                       (["nominal", "nominal"], "overhead", "distinct"),
                                       (["disco"], "overhead", "disco"), ([], "overhead", "distinct")):
        with pytest.raises(ValueError, match=needle):
            learning_protocol.check_lightings(lights, test_light)


def test_phased_snapshot_frames_fall_between_the_unphased_ones():
    from av_drake.object_learning.learning import snapshot_frames

    base = snapshot_frames(240, 10)
    assert len(base) == 10 and base[0] == 0 and base[-1] == 239
    third = snapshot_frames(240, 10, 1 / 3)
    assert len(third) == 10 and np.all(third[:-1] > base[:-1]) and np.all(third[:-1] < base[1:])
    assert third.max() <= 239
    with pytest.raises(ValueError, match="view_phase"):
        snapshot_frames(240, 10, 1.0)


def test_training_scans_of_several_lights_are_merged_view_by_view(tmp_path):
    (tmp_path / "scans").mkdir()
    d = 8
    for light, n in (("nominal", 3), ("low", 2)):
        arrays = {"em_features": np.full((n, d), n, np.float16), "em_valid": np.ones(n, bool),
                  "label_features": np.zeros((n, d), np.float16), "label_valid": np.ones(n, bool),
                  "em_features_aug": np.zeros((n, 1, d), np.float16), "label_features_aug": np.zeros((n, 1, d), np.float16),
                  "iou": np.full(4 * n, 0.5), "view_dirs": np.tile([0.0, 0.0, 1.0], (n, 1))}
        np.savez(tmp_path / "scans" / f"{learning_protocol.scan_stem('a', 'train', light)}.npz", **arrays)
    merged = learning_protocol.load_split(tmp_path, "a", "train", ("nominal", "low"))
    assert merged["em_features"].shape == (5, d) and merged["em_features_aug"].shape == (5, 1, d)
    assert merged["em_features"][:, 0].tolist() == [3, 3, 3, 2, 2] and merged["iou"].shape == (20,)
    with pytest.raises(ValueError, match="a_train_grazing.npz is missing or corrupt"):
        learning_protocol.load_split(tmp_path, "a", "train", ("nominal", "grazing"))


def test_the_invalid_disparity_rate_option_takes_a_probability_or_off():
    import argparse

    from av_drake.object_learning.cli import add_learning_arguments

    parser = argparse.ArgumentParser()
    add_learning_arguments(parser)
    assert parser.parse_args(["--out", "x"]).invalid_disparity_rate == learning_protocol.INVALID_DISPARITY_RATE
    assert parser.parse_args(["--out", "x", "--invalid-disparity-rate", "off"]).invalid_disparity_rate is None
    assert parser.parse_args(["--out", "x", "--invalid-disparity-rate", "0.2"]).invalid_disparity_rate == 0.2
    for bad in ("1.5", "0", "many"):
        with pytest.raises(SystemExit):
            parser.parse_args(["--out", "x", "--invalid-disparity-rate", bad])


def test_hand_region_keeps_a_plain_finger_face_bordered_by_the_nearer_object(station):
    """The arm mask gives a region without disparity to its border's majority (the plain lid
    of an object before the arm); the hand region does not: the object it holds borders the
    fingers, and its colour model decides there."""
    st, X_WC, K = station
    q = st.home_q
    fb = K[0] * st.scenario.stereo_baseline_m
    hand = ArmMaskProjector(st, X_WC, K, stereo_fb=fb, dilate_px=5, part="hand")
    voted = ArmMaskProjector(st, X_WC, K, stereo_fb=fb, dilate_px=5, part="hand", attribute_holes=True)
    region = hand.mask(q)
    assert region.sum() > 200
    inner = cv2.erode(region.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    # no disparity on the hand's inside, a much nearer surface on its border ring
    disp = np.where(inner, -1.0, 1000.0).astype(np.float32)
    assert hand.mask(q, disp)[inner].all()
    assert not voted.mask(q, disp)[inner].any()
    # the arm keeps the vote by default
    assert ArmMaskProjector(st, X_WC, K, stereo_fb=fb)._holes and not hand._holes
