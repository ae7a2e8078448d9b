"""EM segmenter (eqs. 12-19) on synthetic frames with known processes, and its LeafSystem."""

import cv2
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageDepth32F, ImageGrey8U, ImageRgba8U

from av_drake.perception.background_model import BackgroundParams, learn_background
from av_drake.perception.em_segmenter import EmParams, EmSegmenter, initial_estimate, segment
from av_drake.perception.hand_model import HandModelParams, learn_hand_model

H, W = 120, 160
CENTER = np.array([92.0, 55.0])  # (column, row)
AXES = (30.0, 16.0)  # semi-axes (px)
ANGLE = 25.0  # degrees


def _background(rng):
    """A smooth bluish-grey random texture (H, W, 3) float."""
    low = rng.uniform(-35, 35, size=(6, 8, 3))
    field = cv2.resize(low, (W, H), interpolation=cv2.INTER_CUBIC)
    return np.clip(np.array([90.0, 100.0, 140.0]) + field, 0, 255)


def _ellipse_mask(center=CENTER, axes=AXES, angle=ANGLE):
    m = np.zeros((H, W), np.uint8)
    cv2.ellipse(m, (center * 16).astype(int).tolist(), (np.array(axes) * 16).astype(int).tolist(),
                angle, 0, 360, 1, -1, cv2.LINE_8, 4)
    return m.astype(bool)


def _hand_mask():
    m = np.zeros((H, W), bool)
    m[40:72, 118:150] = True  # the gripper beside the object
    return m


def _frame(bg, rng, *, obj=True, hand=True, noise=3.0):
    """RGB frame and disparity: background at 10 px, hand and object at 30 px."""
    img = bg.copy()
    disp = np.full((H, W), 10.0, np.float32)
    if hand:
        hm = _hand_mask()
        img[hm] = [40, 160, 60]
        disp[hm] = 30.0
    if obj:
        om = _ellipse_mask()
        yy, xx = np.mgrid[0:H, 0:W]
        stripes = 40.0 * np.sin(xx / 3.0)[..., None]
        img[om] = (np.array([200.0, 60.0, 40.0]) + stripes)[om]
        disp[om] = 30.0
    img = img + rng.normal(0.0, noise, img.shape)
    disp = disp + rng.normal(0.0, 0.3, disp.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8), disp


def _scene(blur):
    rng = np.random.default_rng(0)
    bg = _background(rng)
    frames = [_frame(bg, rng, obj=False, hand=False) for _ in range(5)]
    background = learn_background([f for f, _ in frames], [d for _, d in frames],
                                  BackgroundParams(blur_sigma=blur))
    hand_frames = [_frame(bg, rng, obj=False)[0] for _ in range(2)]
    hand = learn_hand_model(hand_frames, _hand_mask(), HandModelParams(seed=0, blur_sigma=blur))
    return bg, background, hand, rng


@pytest.fixture(scope="module")
def scene():
    """Models learnt from unsmoothed frames: the processes are exactly the generating ones."""
    return _scene(0.0)


@pytest.fixture(scope="module")
def smoothed_scene():
    """Models learnt from smoothed frames (the paper's practice)."""
    return _scene(1.0)


def _true_moments():
    m = _ellipse_mask()
    rows, cols = np.nonzero(m)
    pts = np.stack([cols, rows], axis=1).astype(float)
    return pts.mean(axis=0), np.cov(pts.T, bias=True)


def test_em_recovers_object_mean_and_covariance(scene):
    bg, background, hand, rng = scene
    image, disp = _frame(bg, rng)
    seg = segment(image, disp, background, hand, None, params=EmParams())
    est = seg.estimate
    mean, cov = _true_moments()
    assert est.present
    np.testing.assert_allclose(est.center, mean, atol=0.5)
    np.testing.assert_allclose(est.covariance, cov, rtol=0.05)
    assert abs(est.size - _ellipse_mask().sum()) < 0.05 * _ellipse_mask().sum()
    assert est.weights.shape == (4,) and abs(est.weights.sum() - 1.0) < 1e-9
    truth = _ellipse_mask()
    iou = (seg.object_mask & truth).sum() / (seg.object_mask | truth).sum()
    assert iou > 0.85, iou
    # the hand's pixels go to the hand process, not the object
    assert seg.object_mask[_hand_mask()].mean() < 0.05
    assert est.weights[1] > 0.5 * _hand_mask().mean()


def test_em_on_smoothed_frames_has_a_bounded_bias(smoothed_scene):
    # Smoothing mixes the object's border with the background; the mixed pixels fit no
    # background Gaussian and join the object, which grows by about the blur radius.
    bg, background, hand, rng = smoothed_scene
    image, disp = _frame(bg, rng)
    est = segment(image, disp, background, hand, None).estimate
    mean, cov = _true_moments()
    np.testing.assert_allclose(est.center, mean, atol=1.0)
    np.testing.assert_allclose(est.covariance, cov, rtol=0.2)
    assert np.all(np.diag(est.covariance) >= np.diag(cov) - 2.0)


def test_em_without_hand_model_and_colour_only(scene):
    bg, background, _, rng = scene
    image, _ = _frame(bg, rng, hand=False)
    est = segment(image, None, background, None, None).estimate
    mean, _ = _true_moments()
    assert est.present and est.weights[1] == 0.0
    np.testing.assert_allclose(est.center, mean, atol=1.5)


def test_frame_without_object_gives_no_object(scene):
    bg, background, hand, rng = scene
    image, disp = _frame(bg, rng, obj=False)
    seg = segment(image, disp, background, hand, None)
    est = seg.estimate
    init = initial_estimate((H, W), EmParams())
    assert not est.present and est.size == 0.0 and not seg.object_mask.any()
    np.testing.assert_array_equal(est.center, init.center)
    np.testing.assert_array_equal(est.covariance, init.covariance)
    assert np.all(np.isfinite(est.weights))


def test_arm_mask_excludes_pixels(scene):
    bg, background, _, rng = scene
    image, disp = _frame(bg, rng, hand=True)
    arm = _hand_mask()  # pretend the hand is the arm: projected, left out
    seg = segment(image, disp, background, None, None, arm_mask=arm)
    mean, _ = _true_moments()
    np.testing.assert_allclose(seg.estimate.center, mean, atol=1.0)
    assert not seg.object_mask[arm].any()


def test_em_segmenter_system_tracks_from_previous_frame(scene):
    bg, background, hand, rng = scene
    image, disp = _frame(bg, rng)
    dut = EmSegmenter(background, hand, period_sec=0.1)
    context = dut.CreateDefaultContext()
    color = ImageRgba8U(W, H)
    color.mutable_data[..., :3] = image
    color.mutable_data[..., 3] = 255
    d = ImageDepth32F(W, H)
    d.mutable_data[..., 0] = disp
    dut.GetInputPort("color_image").FixValue(context, color)
    dut.GetInputPort("disparity").FixValue(context, d)
    assert dut.GetOutputPort("object_present").Eval(context)[0] == 0.0
    sim = Simulator(dut, context)
    sim.AdvanceTo(0.15)  # two updates: the second starts from the first's estimate
    mean, cov = _true_moments()
    assert dut.GetOutputPort("object_present").Eval(context)[0] == 1.0
    np.testing.assert_allclose(dut.GetOutputPort("center").Eval(context), mean, atol=1.0)
    c3 = dut.GetOutputPort("covariance").Eval(context)
    np.testing.assert_allclose(c3, [cov[0, 0], cov[0, 1], cov[1, 1]], atol=0.12 * np.abs(cov).max())
    assert dut.GetOutputPort("size").Eval(context)[0] > 0.0
    mask = dut.GetOutputPort("object_mask").Eval(context).data[..., 0]
    assert (mask > 0)[_ellipse_mask()].mean() > 0.9
    # an arm mask over the whole object: nothing left to segment
    arm = ImageGrey8U(W, H)
    arm.mutable_data[..., 0] = _ellipse_mask().astype(np.uint8) * 255
    dut.GetInputPort("arm_mask").FixValue(context, arm)
    sim.AdvanceTo(0.25)
    assert dut.GetOutputPort("object_present").Eval(context)[0] == 0.0
    assert dut.GetOutputPort("size").Eval(context)[0] == 0.0


@pytest.mark.parametrize("bad", [0.0, float("inf"), "0.1"])
def test_em_segmenter_refuses_a_bad_period_by_name(scene, bad):
    _, background, hand, _ = scene
    with pytest.raises(ValueError, match="period_sec must be finite and > 0"):
        EmSegmenter(background, hand, period_sec=bad)


@pytest.mark.parametrize("field, bad, message", [
    ("max_iterations", 2.5, "EmParams.max_iterations must be an integer >= 1, got 2.5"),
    ("max_iterations", "5", "EmParams.max_iterations must be an integer"),
    ("tolerance_px", float("nan"), "EmParams.tolerance_px must be a finite number >= 0"),
    ("min_object_pixels", -5, "EmParams.min_object_pixels must be an integer >= 0"),
    ("close_kernel_px", 1.5, "EmParams.close_kernel_px"),
    ("hand_spread_px", -1, "EmParams.hand_spread_px"),
    ("mask_threshold", 1.0, r"EmParams.mask_threshold must be a finite number in \(0, 1\)"),
    ("initial_weights", (0.5, 0.1, float("nan"), 0.1), "initial_weights"),
])
def test_bad_em_params_are_named(field, bad, message):
    with pytest.raises(ValueError, match=message):
        EmParams(**{field: bad})


@pytest.mark.parametrize("kwargs, message", [
    (dict(params={"max_iterations": 3}), "params must be an EmParams or None, got dict"),
    (dict(depth_to_disparity=(500.0,)), r"depth_to_disparity must be \(f_px, baseline_m\)"),
    (dict(depth_to_disparity=(500.0, 0.0)), "depth_to_disparity"),
    (dict(depth_to_disparity=500.0), "depth_to_disparity"),  # not a pair: named, not a TypeError
])
def test_em_segmenter_refuses_bad_arguments_when_built(scene, kwargs, message):
    _, background, hand, _ = scene
    with pytest.raises(ValueError, match=message):  # not at the first frame, deep in a simulation
        EmSegmenter(background, hand, **kwargs)


def test_segmenter_rejects_mismatched_frame(scene):
    _, background, hand, _ = scene
    with pytest.raises(ValueError, match="background model"):
        segment(np.zeros((H + 2, W, 3), np.uint8), None, background, hand)


def test_em_segmenter_depth_shortcut_port(scene):
    bg, background, hand, rng = scene
    image, disp = _frame(bg, rng)
    focal, baseline = 200.0, 0.05
    dut = EmSegmenter(background, hand, period_sec=0.1, depth_to_disparity=(focal, baseline))
    assert dut.HasInputPort("depth") and not dut.HasInputPort("disparity")
    context = dut.CreateDefaultContext()
    color, depth = ImageRgba8U(W, H), ImageDepth32F(W, H)
    color.mutable_data[..., :3] = image
    depth.mutable_data[..., 0] = focal * baseline / disp  # the depth that gives this disparity
    dut.GetInputPort("color_image").FixValue(context, color)
    dut.GetInputPort("depth").FixValue(context, depth)
    Simulator(dut, context).AdvanceTo(0.05)
    expected = segment(image, disp, background, hand).estimate
    np.testing.assert_allclose(dut.GetOutputPort("center").Eval(context), expected.center, atol=1e-3)
    np.testing.assert_allclose(dut.GetOutputPort("weights").Eval(context), expected.weights, atol=1e-5)
    # without the disparity port: colour only
    colour_only = EmSegmenter(background, hand, period_sec=0.1)
    context = colour_only.CreateDefaultContext()
    colour_only.GetInputPort("color_image").FixValue(context, color)
    Simulator(colour_only, context).AdvanceTo(0.05)
    expected = segment(image, None, background, hand).estimate
    np.testing.assert_allclose(colour_only.GetOutputPort("center").Eval(context), expected.center, atol=1e-3)


def test_em_on_rendered_views_matches_the_label_image(tmp_path):
    # The background: the same scene with the set's first object shrunk to nothing
    # (scale 0.001), so table and platform are identical; disparity by the depth shortcut.
    import yaml

    from av_drake.paths import builtin_object_set
    from av_drake.perception.stereo import disparity_from_depth
    from av_drake.station.objects import load_object_set
    from av_drake.station.views import ViewRenderer

    spec = list(load_object_set(builtin_object_set()))[0]
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(
        {"objects": [{"name": spec.name, "mesh": str(spec.mesh), "scale": 0.001}]}))
    w, h = 160, 120
    scene = ViewRenderer(object_set=builtin_object_set(), object_name=spec.name, width=w, height=h)
    empty = ViewRenderer(object_set=tmp_path / "tiny.yaml", object_name=spec.name, width=w, height=h)
    focal = 0.5 * h / np.tan(np.deg2rad(45.0) / 2)  # the renderer's 45 degree vertical field of view
    ious = []
    for az in (20.0, 110.0, 200.0):
        X = scene.view_pose(np.deg2rad(az), np.deg2rad(30.0), 0.35)
        bg_disp = disparity_from_depth(empty.render_depth(X), focal, 0.06)
        background = learn_background([empty.render(X)] * 3, [bg_disp] * 3, BackgroundParams(blur_sigma=1.0))
        disp = disparity_from_depth(scene.render_depth(X), focal, 0.06)
        mask = segment(scene.render(X), disp, background, None).object_mask
        truth = scene.render_label(X) == scene.object_label
        ious.append((mask & truth).sum() / (mask | truth).sum())
    print("EM vs label image IoU on rendered views:", np.round(ious, 3))
    assert min(ious) > 0.8 and np.mean(ious) > 0.85


def test_fill_holes_closes_what_the_arm_mask_cut_out_of_the_object(scene):
    from av_drake.perception.em_segmenter import object_mask

    post = np.zeros((60, 80), np.float32)
    post[10:50, 10:70] = 1.0
    post[20:40, 30:50] = 0.0  # e.g. pixels left out under the arm mask, inside the object
    plain = object_mask(post, EmParams(close_kernel_px=0))
    filled = object_mask(post, EmParams(close_kernel_px=0, fill_holes=True))
    assert not plain[30, 40] and filled[30, 40]
    assert filled.sum() == 40 * 60 and not filled[5, 5]


def test_a_missing_disparity_before_the_textured_backdrop_counts_against_the_background():
    """A textureless object (no disparity) whose colour is close to the backdrop's: with
    ``invalid_disparity_rate`` the missing disparity is evidence for the object."""
    rng = np.random.default_rng(0)
    bg = _background(rng)
    om = _ellipse_mask()

    def frame(obj):
        img, disp = bg.copy(), np.full((H, W), 10.0, np.float32)
        if obj:
            img[om] = np.clip(bg[om] + [9.0, 0.0, -9.0], 0, 255)
            disp[om] = 0.0  # the matcher finds nothing on the textureless face
        img = np.clip(img + rng.normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)
        return img, disp + np.where(disp > 0, rng.normal(0.0, 0.3, disp.shape), 0.0).astype(np.float32)

    frames = [frame(False) for _ in range(5)]
    f, d = frame(True)
    iou = {}
    for q in (None, 0.3):
        model = learn_background([x for x, _ in frames], [y for _, y in frames],
                                 BackgroundParams(blur_sigma=0.0, invalid_disparity_rate=q))
        m = segment(f, d, model, None, None, None, EmParams()).object_mask
        iou[q] = (m & om).sum() / max((m | om).sum(), 1)
    assert iou[None] < 0.7 and iou[0.3] > 0.85, iou
    for bad in ({"invalid_disparity_rate": 1.0}, {"invalid_disparity_rate": 0.0}, {"invalid_disparity_floor": 0.5}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            BackgroundParams(**bad)


def test_hand_border_gives_the_mask_the_object_pixels_along_a_finger_in_front(smoothed_scene):
    """A finger of the hand's colour in front of the object: the spread hand likelihood (3 px
    here) takes a band of the object's pixels along its edges; ``hand_border_px`` grows the
    mask back into that band by at most its number of px, never into pixels the hand explains
    without the spread, and leaves EM's estimate as it was."""
    bg, background, hand, rng = smoothed_scene
    om = _ellipse_mask()
    finger = np.zeros((H, W), bool)
    finger[10:56, 86:96] = True  # from above to the middle: the object stays one piece
    img = bg.copy()
    yy, xx = np.mgrid[0:H, 0:W]
    img[om] = (np.array([200.0, 60.0, 40.0]) + 40.0 * np.sin(xx / 3.0)[..., None])[om]
    img[finger] = [40, 160, 60]
    img = np.clip(img + rng.normal(0.0, 3.0, img.shape), 0, 255).astype(np.uint8)
    disp = np.where(om | finger, 30.0, 10.0).astype(np.float32)
    truth = om & ~finger
    out = {k: segment(img, disp, background, hand, None, params=EmParams(hand_spread_px=3, hand_border_px=k))
           for k in (0, 1, 2)}
    along = np.abs(xx - 90.5) < 10
    missed = {k: int((truth & ~s.object_mask & along).sum()) for k, s in out.items()}
    print(f"object pixels missed along the finger with hand_border_px 0 / 1 / 2: {missed[0]} / {missed[1]} / {missed[2]}")
    assert missed[0] > 40 and missed[1] < 0.6 * missed[0] and missed[2] < 0.2 * missed[0]
    base = out[0].object_mask.astype(np.uint8)
    for k in (1, 2):
        grown = out[k].object_mask
        assert np.all(grown[base > 0])
        assert not np.any(grown & ~cv2.dilate(base, np.ones((2 * k + 1, 2 * k + 1), np.uint8)).astype(bool))
        # the finger's inside (2 px from its edges, where the hand model itself explains the colour) stays out
        inner = cv2.erode(finger.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        assert not np.any(grown & inner)
        np.testing.assert_array_equal(out[0].estimate.center, out[k].estimate.center)
        np.testing.assert_array_equal(out[0].estimate.covariance, out[k].estimate.covariance)
    with pytest.raises(ValueError, match="hand_border_px"):
        EmParams(hand_border_px=-1)


def test_boundary_refinement_takes_back_the_smoothing_band(smoothed_scene):
    """On frames smoothed by 1 px the mask comes out about a pixel too fat (the mixed border
    pixels fit no background Gaussian); ``boundary_px`` decides the edge band again by the
    unsmoothed colour: closer to the truth, EM's estimate untouched."""
    bg, background, hand, rng = smoothed_scene
    image, disp = _frame(bg, rng)
    truth = _ellipse_mask()
    out = {k: segment(image, disp, background, hand, None, params=EmParams(boundary_px=k)) for k in (0, 2)}
    iou = {k: (s.object_mask & truth).sum() / (s.object_mask | truth).sum() for k, s in out.items()}
    extra = {k: int((s.object_mask & ~truth).sum()) for k, s in out.items()}
    print(f"IoU without / with the boundary refinement: {iou[0]:.3f} / {iou[2]:.3f}; extra px {extra[0]} / {extra[2]}")
    assert iou[2] > iou[0] + 0.02 and iou[2] > 0.93
    assert extra[2] < 0.5 * extra[0]
    np.testing.assert_array_equal(out[0].estimate.center, out[2].estimate.center)
    np.testing.assert_array_equal(out[0].estimate.covariance, out[2].estimate.covariance)
    with pytest.raises(ValueError, match="boundary window_px"):
        EmParams(boundary_px=2, boundary_window_px=4)
    with pytest.raises(ValueError, match="boundary offset_px"):
        EmParams(boundary_px=-1)
