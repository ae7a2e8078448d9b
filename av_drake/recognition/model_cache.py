"""The trained-recognizer cache: one model per object set (by content) and camera.

``ensure_recognizer`` returns the folder of a cached model, training one on first use
(:mod:`av_drake.recognition.training`); the cache lives in ``$AV_DRAKE_CACHE`` or
``~/.cache/av_drake`` (:func:`av_drake.experiment_common.cache_dir`).
"""

import dataclasses as dc
import fcntl
import hashlib
import json
import os
import shutil
import sys
from pathlib import Path

from av_drake.experiment_common import cache_dir
from av_drake.perception.bag_of_features import FORMAT_VERSION as BOF_FORMAT_VERSION
from av_drake.perception.bag_of_features import BagOfFeatures
from av_drake.perception.sift import LOW_CONTRAST_THRESHOLD
from av_drake._checks import is_integer, plain_numbers

#: The version of the training's numerics (view sampling, rendering of the training views, the
#: features, k-means, the SVMs, calibration, the noise estimate), part of every cache key. Bump it
#: with any change that makes the same options train other arrays: a cache filled by older code
#: then trains again instead of serving a model today's code would not make (a fresh clone and an
#: old cache would otherwise disagree silently). 1: every cache before 2026-12-25 (no version in
#: the key); 2: the code since (the built-in set's protocol recognizer trains to arrays
#: ``5d0aa420...``, where caches filled a few days earlier hold ``0588aeb6...``).
TRAINING_VERSION = 2

# Training views cover (a little more than) the elevations the arm can reach: the barrier
# band of RecognitionParams (5-80 deg) and 5 deg beyond it on either side.
TRAINING_ELEVATIONS_DEG = (0.0, 85.0)


@dc.dataclass(frozen=True)
class TrainingSize:
    """How many rendered views per object the cached recognizer is trained on."""

    n_train: int = 80
    n_calib: int = 40
    n_test: int = 40
    seed: int = 0


#: The training lighting of the protocol's recognizer: nominal plus the two training-only presets
#: (lighting.py), never the protocol's test lights (dim, side).
TRAINING_LIGHTING = ("nominal", "low", "grazing")
#: The held-out test views are rendered under these (the protocol's lights; training never sees
#: them): ``training_report.json`` holds the accuracy under each (``accuracy`` is nominal's).
TEST_LIGHTING = ("nominal", "dim", "side")
#: Jittered frames per held-out view for the f_g noise estimate every cached model carries.
NOISE_FRAMES = 5


@dc.dataclass(frozen=True)
class TrainingOptions:
    """Options of the cached recognizer's training beyond its size.

    The defaults are the recognition protocol's lighting-robust recognizer (issue #13,
    docs/recognition_studies.md, "Light"): training under ``TRAINING_LIGHTING``, SIFT's
    ``LOW_CONTRAST_THRESHOLD``, and an f_g noise estimate. ``LEGACY_OPTIONS`` are those of the recognizer before them.

    Attributes
    ----------
    lighting : tuple of str
        Lighting presets of the training and calibration views.
    normalize : str
        Illumination normalisation before SIFT (``BagOfFeaturesParams.normalize``; default none:
        it did not beat the low contrast threshold on held-out dim views,
        docs/recognition_studies.md, "Light").
    contrast_threshold : float
        SIFT contrast threshold (``BagOfFeaturesParams.contrast_threshold``).
    noise_frames : int
        Jittered renders per held-out view for the model's f_g noise estimate (0: none; see
        :mod:`av_drake.recognition.fg_noise`), needed by ``RecognitionParams(fg_scale="noise")``.
    vocabulary_size, max_features, encoding, blur_sigma, gamma_scale
        The ``BagOfFeaturesParams`` of those names. The defaults are the low-noise recognizer
        (docs/recognition_studies.md, "The recognizer's noise"): 1000 words, up to 1000 keypoints, the soft
        square-root encoding, a 1 px blur before SIFT, the RBF width twice the "scale" rule's;
        ``LEGACY_OPTIONS`` has the paper-like recognizer before them (400 words, 300
        keypoints, hard votes, no blur, the plain rule).
    augment : tuple of str
        Augmentations of the training and calibration views
        (:data:`~av_drake.perception.augment.AUGMENTATIONS`; each adds one copy per view).
    colour_weight : float
        ``BagOfFeaturesParams.colour_weight``: a hue histogram per keypoint (0: grey SIFT only,
        as the paper). The default 2 is the protocol's colour recognizer (docs/recognition_studies.md,
        "Colour"); ``--colour-weight 0`` trains the grey one of the earlier Table I.
    white_balance : str
        ``BagOfFeaturesParams.white_balance``: the default ``"grey_pixels"`` undoes a coloured
        light's tint before the hue histograms read it (docs/recognition_studies.md, "Side light
        and the camera"); ``--white-balance none`` trains the recognizer of the batches before it.
    depth_edge_m : float
        ``BagOfFeaturesParams.depth_edge_m``: drop the keypoints on depth edges (0: keep all).
    """

    lighting: tuple = TRAINING_LIGHTING
    normalize: str = "none"
    contrast_threshold: float = LOW_CONTRAST_THRESHOLD
    noise_frames: int = NOISE_FRAMES
    vocabulary_size: int = 1000
    max_features: int = 1000
    encoding: str = "soft_sqrt"
    blur_sigma: float = 1.0
    gamma_scale: float = 2.0
    augment: tuple = ()
    colour_weight: float = 2.0
    white_balance: str = "grey_pixels"
    depth_edge_m: float = 0.0

    def __post_init__(self):
        plain_numbers(self)
        from av_drake.perception.augment import check_augment
        from av_drake.recognition.training import check_lighting

        object.__setattr__(self, "lighting", check_lighting(self.lighting, "TrainingOptions.lighting"))
        object.__setattr__(self, "augment", check_augment(self.augment, "TrainingOptions.augment"))
        if not (is_integer(self.noise_frames) and (self.noise_frames == 0 or self.noise_frames >= 2)):
            raise ValueError(f"TrainingOptions.noise_frames must be 0 or an int >= 2, got {self.noise_frames!r}")
        try:  # normalize, contrast_threshold and the BoF options: BagOfFeaturesParams' own checks
            self.bof_params()
        except ValueError as err:
            raise ValueError(f"TrainingOptions: {err}") from None

    def bof_params(self):
        """The ``BagOfFeaturesParams`` these options train with (ValueError naming a bad one)."""
        from av_drake.perception.bag_of_features import BagOfFeaturesParams

        return BagOfFeaturesParams(normalize=self.normalize, contrast_threshold=self.contrast_threshold,
                                   vocabulary_size=self.vocabulary_size, max_features=self.max_features,
                                   encoding=self.encoding, blur_sigma=self.blur_sigma, gamma_scale=self.gamma_scale,
                                   colour_weight=self.colour_weight, white_balance=self.white_balance,
                                   depth_edge_m=self.depth_edge_m)

    def non_default(self) -> dict:
        """The options that differ from ``LEGACY_OPTIONS`` (the part of the cache key they add),
        so the legacy recognizer's key is that of the versions before the options (with
        ``TRAINING_VERSION``) and any other, the defaults included, gets its own."""
        return {f.name: (list(v) if isinstance(v, tuple) else v)
                for f in dc.fields(self) if (v := getattr(self, f.name)) != getattr(LEGACY_OPTIONS, f.name)}


#: The cached recognizer's options before the lighting-robust defaults (nominal light only,
#: OpenCV's contrast threshold, no noise estimate).
LEGACY_OPTIONS = TrainingOptions(lighting=("nominal",), normalize="none", contrast_threshold=0.04, noise_frames=0,
                                 vocabulary_size=400, max_features=300, encoding="hard", blur_sigma=0.0,
                                 gamma_scale=1.0, colour_weight=0.0, white_balance="none",
                                 depth_edge_m=0.0)


def recognizer_dir(object_set, scenario_camera, radius, size: TrainingSize = TrainingSize(),
                   options: TrainingOptions = TrainingOptions()) -> Path:
    """The cache folder of the recognizer for an object set (by content) and camera.

    ``options`` enter the key only where they differ from ``LEGACY_OPTIONS`` (the key of a
    legacy recognizer is that of the versions before the options, with ``TRAINING_VERSION``);
    a new ``TRAINING_VERSION`` moves every recognizer to a new folder, trained on first use.
    """
    from av_drake.station.objects import object_set_digest

    key = json.dumps(dict(set=object_set_digest(object_set), w=scenario_camera.width, h=scenario_camera.height,
                          fov=scenario_camera.fov_y_deg, r=radius, el=TRAINING_ELEVATIONS_DEG,
                          format=BOF_FORMAT_VERSION, training=TRAINING_VERSION, **dc.asdict(size),
                          **options.non_default()), sort_keys=True)
    return cache_dir() / "recognizers" / hashlib.sha256(key.encode()).hexdigest()[:16]


def ensure_recognizer(object_set, scenario_camera, radius, *, size: TrainingSize = TrainingSize(),
                      options: TrainingOptions = TrainingOptions(), progress=True) -> Path:
    """Return the folder of a trained recognizer for this set, training one if none is cached
    (or waiting for another process that is training it)."""
    folder = recognizer_dir(object_set, scenario_camera, radius, size, options)
    if (folder / "COMPLETE").is_file():
        return folder
    from av_drake.recognition.training import check_training_objects
    from av_drake.station.objects import load_object_set

    check_training_objects(load_object_set(object_set), None)  # before a lock file or a "training ..." line
    folder.parent.mkdir(parents=True, exist_ok=True)
    # One process trains a model, the others wait for it (an advisory lock on a file beside
    # the folder): two commands started on a new set do not both render its views.
    with open(folder.with_name(folder.name + ".lock"), "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            print(f"waiting for another process training the recognizer in {folder} ...", flush=True)
            fcntl.flock(lock, fcntl.LOCK_EX)
        except OSError:  # a file system without locks: train unlocked, as before the lock
            pass
        if (folder / "COMPLETE").is_file():
            return folder
        return _train_into(folder, object_set, scenario_camera, radius, size, options, progress)


def _train_into(folder, object_set, scenario_camera, radius, size, options, progress) -> Path:
    """Train the recognizer into ``folder`` (via a temporary folder, moved at the end)."""
    from av_drake.recognition.training import ViewSampling, train_recognizer
    from av_drake.station.objects import load_object_set, object_set_warnings

    print(f"training a recognizer for {object_set} (cached in {folder}) ...", flush=True)
    for warning in object_set_warnings(load_object_set(object_set), radius=radius, fov_y_deg=scenario_camera.fov_y_deg):
        print(f"warning: {warning}", file=sys.stderr, flush=True)
    tmp = folder.with_name(folder.name + f".tmp{os.getpid()}")
    report = train_recognizer(
        object_set, tmp, n_train=size.n_train, n_calib=size.n_calib, n_test=size.n_test, seed=size.seed,
        sampling=ViewSampling(width=scenario_camera.width, height=scenario_camera.height,
                              fov_y_deg=scenario_camera.fov_y_deg, radius=radius,
                              elevation_range_deg=TRAINING_ELEVATIONS_DEG),
        params=options.bof_params(),
        lighting=options.lighting, test_lighting=TEST_LIGHTING,
        noise_frames=options.noise_frames, augment=options.augment, progress=progress)
    (tmp / "COMPLETE").write_text(f"held-out accuracy {report.accuracy:.4f}\n")
    print(f"held-out accuracy {report.accuracy:.3f} over {len(report.class_names)} classes"
          + "".join(f", {k} light {v:.3f}" for k, v in (report.accuracy_by_lighting or {}).items()), flush=True)
    if folder.exists() and not (folder / "COMPLETE").is_file():  # left by a crashed earlier run
        shutil.rmtree(folder)
    try:
        os.replace(tmp, folder)
    except OSError:  # another process finished first: keep its model
        shutil.rmtree(tmp, ignore_errors=True)
    return folder


_MODELS = {}


def load_model(model_dir) -> BagOfFeatures:
    """``BagOfFeatures.load(model_dir)``, loaded once per process (batch workers reuse it)."""
    key = str(model_dir)
    if key not in _MODELS:
        _MODELS[key] = BagOfFeatures.load(model_dir)
    return _MODELS[key]
