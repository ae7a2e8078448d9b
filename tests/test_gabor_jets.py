"""Ellipse warp and Gabor jets (Sec. 4, eq. 20)."""

import cv2
import json

import numpy as np
import pytest

from av_drake.perception.gabor_jets import (
    GaborJets, GaborParams, ellipse_affine, gabor_kernel, warp_snapshot, wave_vectors, window_ellipse)


@pytest.fixture(scope="module")
def jets():
    return GaborJets()


def _textured(seed, shape=(240, 320)):
    rng = np.random.default_rng(seed)
    low = rng.uniform(0, 255, size=(shape[0] // 8, shape[1] // 8))
    tex = cv2.resize(low, shape[::-1], interpolation=cv2.INTER_CUBIC)
    return np.clip(tex, 0, 255).astype(np.uint8)


def test_kernel_is_eq_20_with_zero_dc():
    sigma = 2.0 * np.pi
    for k, phi in [(np.pi / 2, 0.0), (np.pi / 8, 3 * np.pi / 8)]:
        # at the origin eq. 20 is |k|^2 / sigma^2 (1 - exp(-sigma^2 / 2))
        np.testing.assert_allclose(gabor_kernel(k, phi, sigma, 0.0, 0.0),
                                   k * k / sigma ** 2 * (1 - np.exp(-sigma ** 2 / 2)), rtol=1e-12)
        # along the wave vector at one wavelength: the carrier is back to 1, the envelope decays
        lam = 2 * np.pi / k
        x, y = lam * np.cos(phi), lam * np.sin(phi)
        env = k * k / sigma ** 2 * np.exp(-k * k * lam * lam / (2 * sigma ** 2))
        np.testing.assert_allclose(gabor_kernel(k, phi, sigma, x, y), env * (1 - np.exp(-sigma ** 2 / 2)), rtol=1e-12)
        yy, xx = np.mgrid[-200:201, -200:201].astype(float)
        kern = gabor_kernel(k, phi, sigma, xx, yy)
        assert abs(kern.sum()) < 1e-6 * np.abs(kern).sum()  # zero DC response
        # it is tuned to its wave vector: a plane wave along k answers more than one across it
        along = np.cos(k * (np.cos(phi) * xx + np.sin(phi) * yy))
        across = np.cos(k * (-np.sin(phi) * xx + np.cos(phi) * yy))
        assert abs((kern * along).sum()) > 10 * abs((kern * across).sum())


def test_fft_jets_equal_direct_convolution(jets):
    rng = np.random.default_rng(0)
    gray = rng.uniform(0, 255, (120, 160)).astype(np.float32)
    inside = window_ellipse() <= 1.0
    r = jets.responses(gray, inside)
    g = np.where(inside, gray - gray[inside].mean(), 0.0)
    yy, xx = np.mgrid[0:120, 0:160]
    for point in (0, jets.num_points // 2, jets.num_points - 1):
        c, row = jets.grid[point]
        for j in (0, 21, 39):
            k, phi = wave_vectors(jets.params)[j]
            direct = (g * gabor_kernel(k, phi, jets.params.sigma, c - xx, row - yy)).sum()
            np.testing.assert_allclose(r[point, j], direct, rtol=2e-4, atol=1e-3)


def test_grid_size(jets):
    # the paper's 6-pixel grid in the 160 x 120 window's ellipse: 402 points; ours:
    assert jets.num_points == 400 and jets.num_jets == 40 and jets.num_features == 16000
    assert np.all(window_ellipse()[jets.grid[:, 1], jets.grid[:, 0]] <= 0.975)


def test_warp_maps_the_ellipse_onto_the_inscribed_ellipse():
    image = np.zeros((240, 320), np.uint8)
    center, axes, angle = (170, 110), (70, 30), 35.0
    cv2.ellipse(image, center, axes, angle, 0, 360, 255, -1)
    cv2.circle(image, (int(170 + 55 * np.cos(np.deg2rad(35))), int(110 + 55 * np.sin(np.deg2rad(35)))), 4, 128, -1)
    rows, cols = np.nonzero(image)
    pts = np.stack([cols, rows], axis=1).astype(float)
    gray, inside = warp_snapshot(image, pts.mean(axis=0), np.cov(pts.T, bias=True))
    window = window_ellipse() <= 1.0
    warped = gray > 64
    iou = (warped & window).sum() / (warped | window).sum()
    assert iou > 0.97, iou
    assert np.array_equal(inside, window)  # the ellipse lies inside the camera image
    # the marker on the major axis lands on the window's horizontal axis, right of centre
    r, c = np.nonzero((gray > 100) & (gray < 160) & (window_ellipse() < 0.9))
    assert abs(r.mean() - 59.5) < 3 and c.mean() > 130
    # a point on the ellipse in the image maps to the window's ellipse
    m = np.vstack([ellipse_affine(pts.mean(axis=0), np.cov(pts.T, bias=True)), [0, 0, 1]])
    w = np.linalg.solve(m, [170 + 70 * np.cos(np.deg2rad(35)), 110 + 70 * np.sin(np.deg2rad(35)), 1])
    assert abs(window_ellipse()[int(round(w[1])), min(int(round(w[0])), 159)] - 1.0) < 0.05


def test_jets_are_invariant_to_brightness_scaling(jets):
    image = _textured(1)
    center, cov = (160.0, 120.0), np.array([[60.0 ** 2, 300.0], [300.0, 40.0 ** 2]])
    f = jets.snapshot_features(image, center, cov)
    dim = jets.snapshot_features((image * 0.5).round().astype(np.uint8), center, cov)
    other = jets.snapshot_features(_textured(2), center, cov)
    assert f.shape == (16000,) and np.all(np.isfinite(f))
    np.testing.assert_allclose(np.linalg.norm(f.reshape(400, 40), axis=1), 1.0, atol=1e-2)
    assert np.abs(f - dim).max() < 0.03
    assert np.abs(f - other).mean() > 10 * np.abs(f - dim).mean()


def test_bad_snapshot_inputs(jets):
    with pytest.raises(ValueError, match="positive definite"):
        warp_snapshot(np.zeros((10, 10), np.uint8), (5, 5), [[1.0, 0.0], [0.0, 0.0]])
    with pytest.raises(ValueError, match="uint8"):
        warp_snapshot(np.zeros((10, 10), np.float32), (5, 5), np.eye(2))
    with pytest.raises(ValueError, match="no pixel"):
        jets.features(np.zeros((120, 160), np.float32), np.zeros((120, 160), bool))
    with pytest.raises(ValueError, match="grid_radius"):
        GaborParams(grid_radius=0.0)


def test_mask_object_excludes_the_pixels_off_the_mask_and_is_kept_by_the_model(tmp_path):
    from av_drake.perception.gabor_jets import GaborParams, warp_snapshot
    from av_drake.perception.gabor_recognizer import GaborJetClassifier

    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
    mask = np.zeros((120, 160), bool)
    mask[:, :80] = True  # the object: the left half of the ellipse
    center, cov = (79.5, 59.5), np.array([[400.0, 0.0], [0.0, 200.0]])
    _, inside = warp_snapshot(image, center, cov, GaborParams())
    _, paper = warp_snapshot(image, center, cov, GaborParams(), mask)  # option off: the mask is not read
    _, masked = warp_snapshot(image, center, cov, GaborParams(mask_object=True), mask)
    assert np.array_equal(paper, inside)
    cols = np.nonzero(masked.any(axis=0))[0]
    assert masked.sum() < 0.6 * inside.sum() and cols.max() < 82  # only the left half is left
    assert np.array_equal(masked, inside & masked)
    # A mask that misses the ellipse entirely is ignored rather than leaving no pixel.
    far = np.zeros_like(mask)
    far[0, 0] = True
    assert np.array_equal(warp_snapshot(image, center, cov, GaborParams(mask_object=True), far)[1], inside)
    with pytest.raises(ValueError, match="mask must be"):
        warp_snapshot(image, center, cov, GaborParams(mask_object=True), mask[:10])
    # The model keeps the setting (a model saved without it was trained on the paper's window).
    d = GaborJets(GaborParams()).num_features
    x, y = rng.random((12, d)).astype(np.float32), np.repeat([0, 1], 6)
    model = GaborJetClassifier.fit(x, y, ["a", "b"], gabor=GaborParams(mask_object=True))
    assert GaborJetClassifier.load(model.save(tmp_path / "m")).gabor.mask_object is True
    doc = json.loads((tmp_path / "m" / "model.json").read_text())
    del doc["gabor"]["mask_object"]
    (tmp_path / "m" / "model.json").write_text(json.dumps(doc))
    assert GaborJetClassifier.load(tmp_path / "m").gabor.mask_object is False


def test_rotated_warp_turns_the_window():
    # rotate_deg = 180: the other sign of the major axis, i.e. the window turned by 180 deg
    image = _textured(3)
    c, cov = np.array([160.0, 118.0]), np.array([[900.0, 300.0], [300.0, 500.0]])
    g0, in0 = warp_snapshot(image, c, cov)
    g180, in180 = warp_snapshot(image, c, cov, rotate_deg=180.0)
    np.testing.assert_array_equal(in180, in0[::-1, ::-1])
    both = in0 & in180
    assert np.mean(np.abs(g180 - g0[::-1, ::-1])[both]) < 1.0  # up to the half-pixel centre of 160 x 120
    # a small turn moves the window's content: the axes of the map turn by that angle
    m0, m30 = ellipse_affine(c, cov), ellipse_affine(c, cov, rotate_deg=30.0)
    a0, a30 = m0[:, 0] / np.linalg.norm(m0[:, 0]), m30[:, 0] / np.linalg.norm(m30[:, 0])
    assert np.degrees(np.arccos(np.clip(a0 @ a30, -1, 1))) == pytest.approx(30.0, abs=1e-6)


def test_colour_block_is_brightness_and_rotation_invariant_and_tells_hues_apart(tmp_path):
    from av_drake.perception.gabor_jets import COLOUR_BINS, GaborParams, colour_histogram, snapshot_colour
    from av_drake.perception.gabor_recognizer import GaborJetClassifier

    rng = np.random.default_rng(2)
    image = np.zeros((120, 160, 3), np.uint8)
    image[:, :80] = (200, 40, 40)  # red
    image[:, 80:] = (40, 60, 200)  # blue
    image[50:70] = (128, 128, 128)  # a grey band
    center, cov = (79.5, 59.5), np.array([[500.0, 0.0], [0.0, 300.0]])
    h = snapshot_colour(image, center, cov)
    assert h.shape == (COLOUR_BINS,) and np.linalg.norm(h) == pytest.approx(1.0, abs=1e-5)
    dim = (image * 0.5).astype(np.uint8)  # a darker light: hue and saturation kept
    np.testing.assert_allclose(snapshot_colour(dim, center, cov), h, atol=0.05)
    np.testing.assert_allclose(snapshot_colour(image, center, cov, rotate_deg=180.0), h, atol=0.05)
    green = image.copy()
    green[:, :80] = (40, 200, 40)
    assert np.linalg.norm(snapshot_colour(green, center, cov) - h) > 0.5
    grey = np.full((10, 10, 3), 90, np.uint8)
    assert colour_histogram(grey, np.ones((10, 10), bool))[0] == pytest.approx(1.0)  # all in the grey bin
    assert not colour_histogram(grey, np.zeros((10, 10), bool)).any()  # nothing inside: zeros, no NaN
    # the features with the block: jets, then weight * sqrt(G) * histogram; the model keeps the weight
    p = GaborParams(colour_weight=0.5)
    jets, plain = GaborJets(p), GaborJets(GaborParams())
    f = jets.snapshot_features(image, center, cov)
    assert f.shape == (plain.num_features + COLOUR_BINS,) == (jets.num_features,)
    np.testing.assert_allclose(f[:plain.num_features], plain.snapshot_features(image, center, cov), atol=1e-6)
    np.testing.assert_allclose(f[plain.num_features:], 0.5 * np.sqrt(jets.num_points) * h, atol=1e-4)
    with pytest.raises(ValueError, match="RGB"):
        jets.snapshot_features(image[..., 0], center, cov)
    with pytest.raises(ValueError, match="colour_weight"):
        GaborParams(colour_weight=-1.0)
    x, y = rng.random((12, jets.num_features)).astype(np.float32), np.repeat([0, 1], 6)
    model = GaborJetClassifier.fit(x, y, ["a", "b"], gabor=p)
    loaded = GaborJetClassifier.load(model.save(tmp_path / "m"))
    assert loaded.gabor.colour_weight == 0.5 and loaded.jets.num_features == jets.num_features
    assert loaded.predict(image, center, cov).probabilities.shape == (2,)
