"""Per-frame latency and held-out accuracy of the bag-of-features recognizer.

Trains a model on rendered views of an object set (or loads one with ``--model``), then
renders fresh seeded views at 320x240 and 640x480 and times, on one core (OpenCV and
BLAS limited to one thread), each stage of a recognition step: SIFT feature extraction,
the visual-word histogram, the SVM decision (numpy RBF) with Platt probabilities, the
whole core ``predict`` and the ``Recognizer`` LeafSystem's periodic update.  Prints
median / 90th percentile / max per stage and the accuracy on the timed frames.

A model trained by ``train_recognizer`` resizes every image to its training width
(``working_width``), so 640x480 frames cost a resize plus the 320x240 pipeline; the
benchmark also times the same model with ``working_width=None`` (SIFT at the native
640x480) to show what native processing would cost (its accuracy is not meaningful: the
model was trained on features at another scale).

Usage::

    python benchmarks/recognizer_speed.py                     # train on the built-in set
    python benchmarks/recognizer_speed.py --model DIR         # time an existing model
"""

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from av_drake.recognition.training import ViewSampling, _sample_viewpoints, train_recognizer
from av_drake.paths import builtin_object_set
from av_drake.perception.bag_of_features import BagOfFeatures, BagOfFeaturesParams
from av_drake.perception.recognizer import Recognizer
from av_drake.station.views import ViewRenderer

RESOLUTIONS = ((320, 240), (640, 480))


def render_frames(object_set, names, n_frames, width, height, seed, with_depth=False):
    """n_frames (label, RGBA image, depth image or None) views of random objects from random
    viewpoints (the depth with ``with_depth``, for a model that drops depth-edge keypoints)."""
    rng = np.random.default_rng([seed, width])
    labels = rng.integers(0, len(names), n_frames)
    frames = []
    for label in np.unique(labels):
        angle = rng.uniform(0.0, 360.0)
        renderer = ViewRenderer(object_set=object_set, object_name=names[label], platform_angle_deg=angle,
                                width=width, height=height)
        n = int(np.sum(labels == label))
        az, el = _sample_viewpoints(rng, n, ViewSampling())
        for a, e in zip(az, el):
            X_WC = renderer.view_pose(a + np.deg2rad(angle), e, 0.3)
            frames.append((int(label), renderer.render(X_WC), renderer.render_depth(X_WC) if with_depth else None))
    return frames


def time_stages(model, frames, width, height):
    """Dict stage -> (n,) seconds, and the accuracy over the frames."""
    from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

    dut = Recognizer(model, width=width, height=height)
    context = dut.CreateDefaultContext()
    port = dut.GetInputPort("color_image")
    image, depth_image = ImageRgba8U(width, height), ImageDepth32F(width, height)
    stages = {k: [] for k in ("features", "histogram", "svm+platt", "predict (core)", "Recognizer update")}
    correct = []
    for label, rgba, depth in frames:
        t0 = time.perf_counter()
        d = model.describe(rgba, depth=depth)
        t1 = time.perf_counter()
        h = model.histogram(d)
        t2 = time.perf_counter()
        p = model.probabilities(model.decision_function(h))
        t3 = time.perf_counter()
        model.predict(rgba, depth=depth)
        t4 = time.perf_counter()
        image.mutable_data[:] = rgba
        port.FixValue(context, image)
        if depth is not None:
            depth_image.mutable_data[:, :, 0] = depth
            dut.GetInputPort("depth_image").FixValue(context, depth_image)
        t5 = time.perf_counter()
        dut.EvalUniquePeriodicDiscreteUpdate(context)
        t6 = time.perf_counter()
        for k, dt in zip(stages, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t6 - t5)):
            stages[k].append(dt)
        correct.append(int(np.argmax(p)) == label)
    return {k: np.array(v) for k, v in stages.items()}, float(np.mean(correct))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=Path, default=None, help="object-set YAML (default: built-in)")
    parser.add_argument("--model", type=Path, default=None, help="existing model folder (skip training)")
    parser.add_argument("--out", type=Path, default=None, help="where to write the trained model")
    parser.add_argument("--n-train", type=int, default=60)
    parser.add_argument("--n-calib", type=int, default=30)
    parser.add_argument("--n-test", type=int, default=30)
    parser.add_argument("--vocabulary-size", type=int, default=BagOfFeaturesParams().vocabulary_size)
    parser.add_argument("--max-features", type=int, default=BagOfFeaturesParams().max_features)
    parser.add_argument("--image-scale", type=float, default=BagOfFeaturesParams().image_scale)
    parser.add_argument("--frames", type=int, default=60, help="timed frames per resolution")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    object_set = args.objects or builtin_object_set()

    if args.model is None:
        out = args.out or Path(tempfile.mkdtemp(prefix="recognizer_"))
        report = train_recognizer(
            object_set, out, n_train=args.n_train, n_calib=args.n_calib, n_test=args.n_test,
            seed=args.seed,
            params=BagOfFeaturesParams(vocabulary_size=args.vocabulary_size, max_features=args.max_features,
                                       image_scale=args.image_scale),
            plot_azimuths=0, plot_elevations=0,
        )
        k = len(report.class_names)
        print(f"trained on {k} objects x {args.n_train} views (+{args.n_calib} calibration) at 320x240 "
              f"in {report.seconds:.0f} s -> {out}")
        print(f"held-out accuracy: {report.accuracy:.3f} on {k * args.n_test} test views (chance {1 / k:.3f})")
        for name, acc in report.per_class_accuracy.items():
            print(f"  {name:<16} {acc:.2f}")
        model_dir = out
    else:
        model_dir = args.model
    model = BagOfFeatures.load(model_dir)
    names = model.class_names
    p = model.params
    print(f"\nmodel: {len(names)} classes, vocabulary {p.vocabulary_size}, SIFT cap {p.max_features}, "
          f"image_scale {p.image_scale}, {model.support_vectors.shape[0]} support vectors")

    native = BagOfFeatures(
        params=dataclasses.replace(p, working_width=None),
        class_names=names,
        **{k: getattr(model, k) for k in ("vocabulary", "support_vectors", "dual_coef", "intercept",
                                           "gamma", "w_norm", "platt_a", "platt_b")},
    )
    cv2.setNumThreads(1)
    with threadpool_limits(limits=1):
        for width, height in RESOLUTIONS:
            frames = render_frames(object_set, names, args.frames, width, height, args.seed + 1, model.needs_depth)
            variants = [("model as trained", model)]
            if p.working_width is not None and p.working_width != width:
                variants.append(("native resolution (latency only)", native))
            for title, m in variants:
                time_stages(m, frames[:3], width, height)  # warm-up: first calls allocate
                stages, acc = time_stages(m, frames, width, height)
                print(f"\n{width}x{height}, {title}, {len(frames)} frames, one core; "
                      f"accuracy on these frames {acc:.3f}")
                print(f"  {'stage':<20}{'median ms':>10}{'p90 ms':>10}{'max ms':>10}")
                for name, t in stages.items():
                    ms = 1e3 * t
                    print(f"  {name:<20}{np.median(ms):>10.2f}{np.percentile(ms, 90):>10.2f}{ms.max():>10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
