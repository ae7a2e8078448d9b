"""Train a Gabor-jet classifier on rendered viewsphere views of an object set (no iiwa).

The views are those of the bag-of-features training (:func:`~av_drake.recognition.training.
training_views`: seeded, disjoint training, calibration and test sets over a band of the
viewsphere and several platform angles, plus the recognizability grid).  Each view's object
region comes from its depth image exactly as at run time on the UR5: the pixels whose depth
back-projects into :func:`~av_drake.recognition.recognizers.viewsphere_object_region` of the
view's pose (never the label image).  Their ellipse normalises the snapshot, whose Gabor
jets train a :class:`~av_drake.perception.gabor_recognizer.GaborJetClassifier` (SVMs on the
training views, Platt sigmoids on the calibration views).  A training or calibration view
whose region is empty is left out (counted in the model's metadata); an empty test view is
classified as at run time (all-zero features).

Writes into ``out_dir`` the model (``model.json`` + ``arrays.npz``), ``training_report.json``
and ``recognizability.png``, like the bag-of-features training.

Command line: ``av-drake train-recognizer --recognizer gabor --out DIR [--objects FILE]``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Sequence

import numpy as np

from av_drake.perception.bag_of_features import BagOfFeaturesParams
from av_drake.perception.gabor_jets import GaborJets, GaborParams
from av_drake.perception.gabor_recognizer import GaborJetClassifier, SvmParams, object_region_from_depth
from av_drake.recognition.loop import RecognitionParams
from av_drake.recognition.model_cache import TRAINING_ELEVATIONS_DEG
from av_drake.recognition.recognizers import REGION_RADIUS_FRACTION, SUPPORT_MARGIN_M, viewsphere_object_region
from av_drake.recognition.training import (
    TrainingReport, ViewSampling, check_training_objects, check_view_counts, plot_grid, training_metadata,
    training_views, write_training_report)
from av_drake.station.objects import load_object_set
from av_drake.station.scenario import CameraParams
from av_drake.station.station import PLATFORM_TOP_Z

_SPLITS = ("train", "calib", "test")


def default_sampling() -> ViewSampling:
    """The views of a UR5 run: the station camera, the run's viewsphere radius, the band the
    cached bag-of-features recognizer is trained on."""
    cam = CameraParams()
    return ViewSampling(width=cam.width, height=cam.height, fov_y_deg=cam.fov_y_deg,
                        radius=RecognitionParams().radius, elevation_range_deg=TRAINING_ELEVATIONS_DEG)


def view_features(renderer, X_WC, sampling: ViewSampling, jets: GaborJets):
    """Gabor-jet features (D,) of one rendered view, or None if its object region is empty.

    The region is the run-time one: depth image + camera pose + the viewsphere (centre =
    the object centre, ``sampling.radius``), above the platform top.
    """
    from pydrake.systems.sensors import CameraInfo

    info = CameraInfo(width=sampling.width, height=sampling.height, fov_y=np.deg2rad(sampling.fov_y_deg))
    mask, ellipse = object_region_from_depth(renderer.render_depth(X_WC), info, X_WC, **viewsphere_object_region(
        renderer.object_center, sampling.radius, PLATFORM_TOP_Z))
    if ellipse is None:
        return None
    return jets.snapshot_features(renderer.render(X_WC), *ellipse, mask)


def train_gabor_recognizer(
    object_set_path,
    out_dir,
    *,
    n_train: int = 80,
    n_calib: int = 40,
    n_test: int = 40,
    seed: int = 0,
    sampling: ViewSampling | None = None,
    gabor: GaborParams | None = None,
    svm: SvmParams | None = None,
    objects: Sequence[str] | None = None,
    plot_azimuths: int = 24,
    plot_elevations: int = 4,
    progress: bool = True,
) -> TrainingReport:
    """Render views of an object set, train a Gabor-jet classifier, test, save and plot it.

    Parameters as :func:`~av_drake.recognition.training.train_recognizer`; ``sampling``
    defaults to :func:`default_sampling`, ``gabor``/``svm`` to their defaults (``svm.seed``
    is replaced by ``seed``).

    Returns
    -------
    TrainingReport
    """
    import dataclasses

    from tqdm.auto import tqdm

    start = time.perf_counter()
    check_view_counts(n_train, n_calib, n_test, plot_azimuths, plot_elevations)
    sampling = sampling or default_sampling()
    gabor = gabor or GaborParams()
    svm = dataclasses.replace(svm or SvmParams(), seed=int(seed))
    object_set_path = Path(object_set_path).resolve()
    names = check_training_objects(load_object_set(object_set_path), objects)
    jets = GaborJets(gabor)

    n_grid = plot_azimuths * plot_elevations
    features = {split: [] for split in (*_SPLITS, "grid")}
    labels = {split: [] for split in (*_SPLITS, "grid")}
    empty = {split: 0 for split in (*_SPLITS, "grid")}
    bar = tqdm(total=(n_train + n_calib + n_test + n_grid) * len(names), desc="rendering views", unit="view",
               disable=not progress)
    for split, label, renderer, X_WC in training_views(
            object_set_path, names, sampling, seed, dict(zip(_SPLITS, (n_train, n_calib, n_test))),
            plot_grid(plot_azimuths, plot_elevations, sampling)):
        f = view_features(renderer, X_WC, sampling, jets)
        bar.update(1)
        if f is None:
            empty[split] += 1
            if split in ("train", "calib"):
                continue
            f = np.zeros(jets.num_features, np.float32)  # what the recognizer sees at run time
        features[split].append(f.astype(np.float32))
        labels[split].append(label)
    bar.close()

    metadata = training_metadata(object_set_path, names, sampling, seed, n_train, n_calib, n_test)
    metadata["object_region"] = dict(source="depth image, camera pose, viewsphere centre and radius",
                                     radius_fraction=REGION_RADIUS_FRACTION, support_margin_m=SUPPORT_MARGIN_M,
                                     empty_views=empty)
    model = GaborJetClassifier.fit(np.stack(features["train"]), np.array(labels["train"]), names,
                                   calib_features=np.stack(features["calib"]),
                                   calib_labels=np.array(labels["calib"]), gabor=gabor, svm=svm, metadata=metadata)
    out = Path(out_dir)
    model.save(out)

    def probabilities(split):
        return model.probabilities(model.decision_function(np.stack(features[split])))

    return write_training_report(out, names, probabilities("test"), labels["test"],
                                 probabilities("grid") if n_grid else None, (plot_azimuths, plot_elevations),
                                 sampling, (n_train, n_calib, n_test), start)


#: ``train-recognizer`` options of the bag-of-features recognizer only (dest, flag).
_BOF_ONLY = (("vocabulary_size", "--vocabulary-size"), ("max_features", "--max-features"),
             ("image_scale", "--image-scale"), ("normalize", "--normalize"))


def run_gabor(args) -> TrainingReport:
    """``av-drake train-recognizer --recognizer gabor``: train from the parsed options.

    ``--radius`` and ``--elevation`` default to :func:`default_sampling` (a UR5 run's);
    the bag-of-features options are refused.
    """
    from av_drake.paths import builtin_object_set

    d = BagOfFeaturesParams()
    for dest, flag in _BOF_ONLY:
        if getattr(args, dest, getattr(d, dest)) != getattr(d, dest):
            raise ValueError(f"{flag} is an option of --recognizer bof, not of --recognizer gabor")
    for dest, flag in (("lighting", "--lighting"), ("test_lighting", "--test-lighting")):
        if list(getattr(args, dest, ["nominal"])) != ["nominal"]:
            raise ValueError(f"{flag} is an option of --recognizer bof, not of --recognizer gabor")
    if getattr(args, "noise_frames", 0):
        raise ValueError("--noise-frames is an option of --recognizer bof, not of --recognizer gabor")
    s = default_sampling()
    sampling = ViewSampling(width=args.width, height=args.height, fov_y_deg=args.fov_y_deg,
                            radius=args.radius if args.radius is not None else s.radius,
                            elevation_range_deg=tuple(args.elevation) if args.elevation else s.elevation_range_deg,
                            n_platform_angles=args.platform_angles)
    svm = SvmParams(svm_c=args.svm_c) if args.svm_c is not None else SvmParams()
    return train_gabor_recognizer(
        args.objects if args.objects is not None else builtin_object_set(), args.out,
        n_train=args.n_train, n_calib=args.n_calib, n_test=args.n_test, seed=args.seed, sampling=sampling,
        svm=svm, objects=args.only, plot_azimuths=args.plot_grid[0], plot_elevations=args.plot_grid[1],
        progress=not args.no_progress)
