"""Noise of the success value f_g at fixed camera poses, per object (issue #13, part 3).

    python benchmarks/fg_noise.py [--objects FILE] [--model DIR] [--frames 10] [--seed 0]

For every object of the set and every protocol platform angle (0, 60, ..., 300 deg), the
camera sits at the protocol's initial view (azimuth 180, elevation 45 deg, radius 0.35 m);
``--frames`` renders are taken with the camera pose jittered within the diff-IK tracking
error (see :mod:`av_drake.recognition.fg_noise`: translation within +-0.06 mm per axis,
rotation up to 0.045 deg), and f_g is the score of the class most probable over those
frames. Prints, per object, the median and the largest standard deviation of f_g over its
poses, then the median over all poses and the f_g scale that would put the NN-ESC's delta_1
at three noise standard deviations. ``--model`` defaults to the cached recognizer of the set
(trained on first use).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from av_drake.control.nn_esc import NnEscParams
from av_drake.paths import builtin_object_set
from av_drake.perception.bag_of_features import BagOfFeatures
from av_drake.recognition.fg_noise import NOISE_MULTIPLE, fg_noise_of_view, fg_scale_from_noise
from av_drake.recognition.loop import RecognitionParams
from av_drake.recognition.model_cache import ensure_recognizer
from av_drake.recognition.protocol import PLATFORM_ANGLES
from av_drake.station import load_object_set
from av_drake.station.scenario import CameraParams
from av_drake.station.views import ViewRenderer


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=Path, default=None, help="object-set YAML (default: built-in)")
    parser.add_argument("--model", type=Path, default=None, help="bag-of-features model folder")
    parser.add_argument("--frames", type=int, default=10, help="jittered frames per pose (>= 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", nargs="+", default=None, metavar="NAME", help="these objects only")
    args = parser.parse_args(argv)
    if args.frames < 2:
        parser.error(f"--frames must be >= 2, got {args.frames}")
    object_set = args.objects or builtin_object_set()
    params = RecognitionParams()
    camera = CameraParams()
    model_dir = args.model or ensure_recognizer(object_set, camera, params.radius)
    model = BagOfFeatures.load(model_dir)
    names = args.only or list(load_object_set(object_set).names)
    az, el = np.deg2rad(params.initial_azimuth_deg), np.deg2rad(params.initial_elevation_deg)
    print(f"model {model_dir}; {args.frames} jittered frames per pose, camera {camera.width}x{camera.height}, "
          f"poses: the initial view at platform angles {list(PLATFORM_ANGLES)}")
    print(f"{'object':<20} {'median std':>10} {'max std':>10}")
    start = time.perf_counter()
    all_stds = []
    for i, name in enumerate(names):
        stds = []
        for j, angle in enumerate(PLATFORM_ANGLES):
            renderer = ViewRenderer(object_set=object_set, object_name=name, platform_angle_deg=float(angle),
                                    width=camera.width, height=camera.height, fov_y_deg=camera.fov_y_deg)
            rng = np.random.default_rng([args.seed, i, j])
            stds.append(fg_noise_of_view(model, renderer.render, renderer.view_pose(az, el, params.radius),
                                         args.frames, rng,
                                         render_depth=renderer.render_depth if model.needs_depth else None))
        all_stds += stds
        print(f"{name:<20} {np.median(stds):>10.4f} {np.max(stds):>10.4f}")
    sigma = float(np.median(all_stds))
    delta1 = NnEscParams().delta1
    print(f"median std of f_g over {len(all_stds)} poses: {sigma:.4f} (SVM margin units); "
          f"share of poses with std 0: {np.mean(np.array(all_stds) == 0):.2f}")
    if sigma > 0:
        print(f"delta_1 = {delta1} is {delta1 / sigma:.1f} noise stds; the f_g scale for delta_1 = "
              f"{NOISE_MULTIPLE:g} stds: {fg_scale_from_noise(sigma, delta1):.3f}")
    print(f"{time.perf_counter() - start:.0f} s wall")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
