"""Speed of the second paper's perception on one core, beside its 30 Hz video rate.

EM segmentation (eqs. 12-19) at 320x240 and 640x480: the per-frame likelihoods
(background eq. 10, hand eq. 11, computed once per frame), one E-step (eq. 16), one M-step
(eqs. 17-19), the mask (threshold, close, largest component) and the whole ``segment`` call
warm-started from the previous frame, as the segmenter runs in a scan.  Then the Gabor-jet
features of one snapshot (warp + 40 kernels at the grid, eq. 20), and the SVM's training
time and one prediction at the paper's library size on synthetic jets.

Frames are synthetic (seeded): a smooth random background, a hand-coloured block, and a
textured elliptical object that drifts a little from frame to frame; disparity with noise.

    .venv/bin/python benchmarks/segmenter_speed.py [--frames 60] [--classes 14] [--views 104] [--seed 0]
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from av_drake.object_learning.learning_protocol import BLUR_SIGMA, INVALID_DISPARITY_RATE, VALUE_STD  # noqa: E402
from av_drake.object_learning.learning import LearningParams  # noqa: E402
from av_drake.perception.background_model import BackgroundParams, learn_background  # noqa: E402
from av_drake.perception.em_segmenter import (  # noqa: E402
    EmParams, e_step, initial_estimate, m_step, object_mask, prepare_frame, segment)
from av_drake.perception.gabor_jets import GaborJets  # noqa: E402
from av_drake.perception.gabor_recognizer import GaborJetClassifier, SvmParams  # noqa: E402
from av_drake.perception.hand_model import HandModelParams, learn_hand_model  # noqa: E402
from av_drake.perception.mask_boundary import refine_boundary  # noqa: E402

PAPER_HZ = 30.0


def make_scene(w, h, n, seed):
    """Background frames, hand frames + mask, and n object frames (image, disparity)."""
    rng = np.random.default_rng(seed)
    bg = np.clip([90.0, 100.0, 140.0] + cv2.resize(rng.uniform(-35, 35, (6, 8, 3)), (w, h),
                                                   interpolation=cv2.INTER_CUBIC), 0, 255)
    hand = np.zeros((h, w), bool)
    hand[int(0.33 * h):int(0.6 * h), int(0.74 * w):int(0.94 * w)] = True
    stripes = np.broadcast_to(40.0 * np.sin(np.arange(w) / 3.0)[None, :, None], (h, w, 1))

    def frame(obj_center=None, with_hand=True):
        img = bg.copy()
        disp = np.full((h, w), 10.0, np.float32)
        if with_hand:
            img[hand] = [40, 160, 60]
            disp[hand] = 30.0
        if obj_center is not None:
            m = np.zeros((h, w), np.uint8)
            cv2.ellipse(m, (int(obj_center[0]), int(obj_center[1])), (int(0.19 * w), int(0.13 * h)), 25, 0, 360, 1, -1)
            m = m.astype(bool)
            img[m] = (np.array([200.0, 60.0, 40.0]) + stripes)[m]
            disp[m] = 30.0
        img = np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
        return img, disp + rng.normal(0, 0.3, disp.shape).astype(np.float32)

    background = [frame(with_hand=False) for _ in range(5)]
    hands = [frame()[0] for _ in range(2)]
    centers = np.array([0.57 * w, 0.46 * h]) + np.cumsum(rng.normal(0, 0.5, (n, 2)), axis=0)
    return background, hands, hand, [frame(c) for c in centers]


REPEAT = 3  # passes over the items; the fastest pass is reported (the machine is shared)


def timed(fn, items, repeat=REPEAT, reset=None):
    """Mean wall time (ms) per item of the fastest of ``repeat`` passes of fn over items, and
    that pass's results; ``reset()`` runs before each pass (untimed)."""
    best, out = np.inf, None
    for _ in range(repeat):
        if reset is not None:
            reset()
        t0 = time.perf_counter()
        res = [fn(x) for x in items]
        dt = time.perf_counter() - t0
        if dt < best:
            best, out = dt, res
    return 1e3 * best / len(items), out


#: The models timed: eqs. 9-10 as the paper has them (``BackgroundParams()``, ``EmParams()``),
#: and the learning protocol's (``av_drake.object_learning.learning_protocol``: 1 px smoothing,
#: the brightness Gaussian and missing disparities as an outcome; the mask of
#: ``LearningParams().em``: holes filled, grown into the hand's border band, threshold 0.3, the
#: edge band decided again by colour).
CONFIGS = {
    "eqs. 9-10 (BackgroundParams())": (BackgroundParams(), EmParams()),
    "learning protocol's": (BackgroundParams(blur_sigma=BLUR_SIGMA, value_std=VALUE_STD,
                                             invalid_disparity_rate=INVALID_DISPARITY_RATE),
                            LearningParams().em),
}


def bench_em(w, h, n, seed, config=None, label=""):
    background_frames, hand_frames, hand_mask, frames = make_scene(w, h, n, seed)
    bp, params = config or (BackgroundParams(), EmParams())
    bgm = learn_background([f for f, _ in background_frames], [d for _, d in background_frames], bp)
    hm = learn_hand_model(hand_frames, hand_mask, HandModelParams(blur_sigma=bp.blur_sigma))
    segment(*frames[0], bgm, hm, params=params)  # warm-up (lookup tables, caches)
    t_prep, prepared = timed(lambda f: prepare_frame(f[0], f[1], bgm, hm, None, params.hand_spread_px,
                                                     keep_unspread=params.hand_border_px > 0), frames)
    init = initial_estimate((h, w), params)
    t_e, estep = timed(lambda fr: e_step(fr, init.center, init.covariance, init.weights), prepared)
    t_m, _ = timed(lambda a: m_step(a[0], a[1][0], a[1][1], init.weights, params), list(zip(prepared, estep)))
    posteriors = [p_o.reshape(h, w) for p_o, _ in estep]
    t_mask, masks = timed(lambda p: object_mask(p, params), posteriors)
    t_edge = None
    if params.boundary_px > 0:
        t_edge, _ = timed(lambda a: refine_boundary(a[0], a[1][0], params.boundary_px, params.boundary_window_px,
                                                    params.boundary_min_contrast), list(zip(masks, frames)))
    state = {}

    def reset():
        state.update(prev=None, iters=[])

    def tracked(f):
        seg = segment(f[0], f[1], bgm, hm, state["prev"], params=params)
        state["prev"] = seg.estimate
        state["iters"].append(seg.estimate.iterations)
        return seg

    t_total, segs = timed(tracked, frames, reset=reset)
    present = np.mean([s.estimate.present for s in segs])
    iters = float(np.mean([sg.estimate.iterations for sg in segs]))
    print(f"\nEM segmenter at {w}x{h}, {label} background model ({n} frames, one core, fastest of {REPEAT} passes):")
    print(f"  per-frame likelihoods (eqs. 10-11, once per frame): {t_prep:7.2f} ms")
    print(f"  one E-step (eq. 16):                                {t_e:7.2f} ms")
    print(f"  one M-step (eqs. 17-19):                            {t_m:7.2f} ms")
    print(f"  mask (threshold, close, largest component):         {t_mask:7.2f} ms")
    if t_edge is not None:
        print(f"  mask's edge band by colour (boundary_px={params.boundary_px}):         {t_edge:7.2f} ms")
    print(f"  whole frame, warm-started ({iters:.1f} iterations on average): {t_total:7.2f} ms"
          f" = {1e3 / t_total:6.1f} frames/s (paper: {PAPER_HZ:.0f} Hz; object found in {present:.0%})")
    return 1e3 / t_total


def _synthetic_jets(rng, n_classes, n_views, n_points, n_jets):
    """(n_classes * n_views, n_points * n_jets) float32 per-jet normalised magnitudes."""
    base = rng.uniform(0, 1, (n_classes, n_points, n_jets))
    x = base[np.repeat(np.arange(n_classes), n_views)] + rng.uniform(0, 1.0, (n_classes * n_views, n_points, n_jets))
    x /= np.linalg.norm(x, axis=2, keepdims=True)
    return x.reshape(len(x), -1).astype(np.float32), np.repeat(np.arange(n_classes), n_views)


def bench_jets_and_svm(seed, n_snapshots, n_classes, n_views):
    rng = np.random.default_rng(seed)
    jets = GaborJets()
    images = []
    for _ in range(n_snapshots):
        low = rng.uniform(0, 255, (30, 40))
        images.append(np.clip(cv2.resize(low, (320, 240), interpolation=cv2.INTER_CUBIC), 0, 255).astype(np.uint8))
    cov = np.array([[60.0 ** 2, 300.0], [300.0, 40.0 ** 2]])
    jets.snapshot_features(images[0], (160, 120), cov)
    t_feat, _ = timed(lambda im: jets.snapshot_features(im, (160.0, 120.0), cov), images)
    print(f"\nSnapshot features ({jets.num_points} grid points x {jets.num_jets} kernels = "
          f"{jets.num_features} values, warp included): {t_feat:6.2f} ms = {1e3 / t_feat:6.1f} /s "
          f"(paper: {PAPER_HZ:.0f} Hz video)")
    x, y = _synthetic_jets(rng, n_classes, n_views, jets.num_points, jets.num_jets)
    t0 = time.perf_counter()
    model = GaborJetClassifier.fit(x, y, [f"c{i}" for i in range(n_classes)], svm=SvmParams(seed=seed))
    t_fit = time.perf_counter() - t0
    queries = list(x[rng.choice(len(x), 60, replace=False)])
    t_svm, _ = timed(lambda f: model.probabilities(model.decision_function(f)), queries)
    print(f"SVM on synthetic jets, {n_classes} classes x {n_views} views (the paper's library: 14 x 104):"
          f" training {t_fit:.1f} s; prediction ({model.support_vectors.shape[0]} support vectors,"
          f" probabilities included) {t_svm:6.3f} ms = {1e3 / t_svm:7.1f} /s")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--snapshots", type=int, default=60)
    parser.add_argument("--classes", type=int, default=14, help="SVM classes (paper: 14)")
    parser.add_argument("--views", type=int, default=104, help="SVM training views per class (paper: 104)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rates = {}
    for w, h in ((320, 240), (640, 480)):
        for label, config in CONFIGS.items():
            rates[(w, h, label)] = bench_em(w, h, args.frames, args.seed, config, label)
    print("\nWhole frame, frames/s side by side (paper: 30 Hz):")
    for w, h in ((320, 240), (640, 480)):
        print(f"  {w}x{h}: " + "; ".join(f"{label} {rates[(w, h, label)]:.1f} ({rates[(w, h, label)] / PAPER_HZ:.1f}x the paper)"
                                         for label in CONFIGS))
    bench_jets_and_svm(args.seed, args.snapshots, args.classes, args.views)


if __name__ == "__main__":
    main()
