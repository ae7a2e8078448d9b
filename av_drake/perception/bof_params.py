"""Parameters of the bag-of-features recognizer (:class:`BagOfFeaturesParams`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from av_drake.perception.bof_encoding import ENCODINGS
from av_drake.perception.sift import NORMALIZATIONS
from av_drake.perception.white_balance import WHITE_BALANCES
from av_drake._checks import is_integer, is_real, plain_numbers


MAX_COLOUR_WEIGHT = 100.0  # colour entries up to 100 x 512 fit in uint16 (descriptor_dtype)


@dataclass(frozen=True)
class BagOfFeaturesParams:
    """Parameters of :class:`BagOfFeatures`.

    Attributes
    ----------
    vocabulary_size : int
        Number of visual words (k-means clusters).
    max_features : int
        Cap on the SIFT keypoints kept per image (the strongest by contrast); 0 keeps all.
    image_scale : float
        Factor in (0, 1] applied to the image before SIFT (``0.5`` cancels SIFT's own 2x
        upscaling; faster, coarser).
    working_width : int or None
        If set, every image is first resized to this width (aspect ratio kept), so a model
        sees features at the scale it was trained on whatever the camera resolution
        (SIFT with a keypoint cap keeps different features at a finer resolution);
        ``None`` uses images as they come.  ``image_scale`` applies on top.
    svm_c : float
        SVM soft-margin penalty ``C``.
    svm_gamma : float or None
        RBF width ``gamma`` in ``exp(-gamma ||x - y||^2)``; ``None`` picks scikit-learn's
        ``"scale"`` rule ``1 / (V var(X))`` at training time and stores the number.
    balanced : bool
        Weight the positive and negative class of each one-vs-all SVM inversely to their
        frequency (one class against K-1 is imbalanced).
    max_kmeans_descriptors : int
        At most this many training descriptors (a seeded random subset) feed k-means.
    seed : int
        Seed of every random choice in training.
    normalize : str
        Illumination normalisation of the grey image before SIFT, one of ``NORMALIZATIONS``
        (:func:`av_drake.perception.sift.normalize_illumination`); ``"none"`` (the default)
        leaves images as they come. A model file stores it only when it is not ``"none"``, so
        models trained without it are byte-identical to those of earlier versions.
    contrast_threshold : float
        OpenCV SIFT's ``contrastThreshold`` (> 0): a keypoint's DoG extremum must exceed
        ``0.5 * contrast_threshold / 3`` of the grey range.  OpenCV's default 0.04 is an
        absolute contrast: a dim image (grey levels 0..30 on the object) keeps few keypoints
        (median 17 per held-out dim view against 83 nominal, docs/recognition_studies.md,
        "Light").  A small value (``LOW_CONTRAST_THRESHOLD``) makes detection depend on relative contrast: the
        ``max_features`` strongest are kept whatever the exposure.  Stored in a model file
        only when not 0.04.
    encoding : str
        How descriptors become the histogram, one of ``ENCODINGS``
        (:mod:`av_drake.perception.bof_encoding`): ``"hard"`` (the paper's nearest-word
        counts, the default) or ``"soft_sqrt"`` (each vote spread over the ``soft_neighbours``
        nearest words, then the square root).
    soft_neighbours : int
        Words a descriptor's vote is spread over with ``"soft_sqrt"`` (>= 1).
    blur_sigma : float
        Standard deviation (pixels of the working-width image) of a Gaussian blur of the grey
        image before SIFT; 0 (the default) none. Renders are aliased: a sub-pixel camera
        motion moves edge pixels by whole grey levels, which SIFT's finest octave (OpenCV
        doubles the image first) turns into keypoints that come and go; a 1 px blur, about a
        real lens's, removes them.
    gamma_scale : float
        Factor on the ``"scale"`` rule's RBF width when ``svm_gamma`` is None (> 0; 1 is
        scikit-learn's rule).
    colour_weight : float
        Weight (0 <= w <= 100) of the hue histogram appended to each SIFT descriptor
        (:mod:`av_drake.perception.sift`; not in the paper, whose features are grey); 0 (the
        default) appends nothing, so descriptors stay SIFT's 128 numbers.
    white_balance : str
        Automatic white balance of the colour image before everything else, one of
        ``WHITE_BALANCES`` (:mod:`av_drake.perception.white_balance`; not in the paper);
        ``"none"`` (the default) leaves the colours as they come.
    depth_edge_m : float
        Drop the SIFT keypoints whose neighbourhood spans at least this much depth (m) in the
        camera's depth image (:func:`av_drake.perception.sift.depth_edge_filter`; not in the
        paper, whose camera has no depth): a keypoint on an occluding edge describes two
        surfaces, e.g. an occluder's rim over the object behind it. 0 (the default) keeps every
        keypoint; > 0 makes the model need a depth image with every colour image.

    The fields after ``seed`` are stored in a model file only when they differ from their defaults.
    """

    vocabulary_size: int = 400
    max_features: int = 300
    image_scale: float = 1.0
    working_width: int | None = None
    svm_c: float = 10.0
    svm_gamma: float | None = None
    balanced: bool = True
    max_kmeans_descriptors: int = 50_000
    seed: int = 0
    normalize: str = "none"
    contrast_threshold: float = 0.04
    encoding: str = "hard"
    soft_neighbours: int = 5
    blur_sigma: float = 0.0
    gamma_scale: float = 1.0
    colour_weight: float = 0.0
    white_balance: str = "none"
    depth_edge_m: float = 0.0

    def __post_init__(self):
        plain_numbers(self)
        if self.encoding not in ENCODINGS:
            raise ValueError(f"encoding must be one of {ENCODINGS}, got {self.encoding!r}")
        if not (is_integer(self.soft_neighbours) and self.soft_neighbours >= 1):
            raise ValueError(f"soft_neighbours must be an int >= 1, got {self.soft_neighbours!r}")
        for name in ("blur_sigma", "gamma_scale", "colour_weight", "depth_edge_m"):
            v = getattr(self, name)
            positive = name == "gamma_scale"
            if not (is_real(v) and np.isfinite(v)
                    and (v > 0 if positive else v >= 0)):
                raise ValueError(f"{name} must be finite and {'> 0' if positive else '>= 0'}, got {v!r}")
        if self.colour_weight > MAX_COLOUR_WEIGHT:
            raise ValueError(f"colour_weight must be <= {MAX_COLOUR_WEIGHT} (its entries are stored in 16 bits), "
                             f"got {self.colour_weight!r}")
        if not (is_real(self.contrast_threshold) and 0.0 < float(self.contrast_threshold) < 1.0):
            raise ValueError(f"contrast_threshold must be in (0, 1), got {self.contrast_threshold!r}")
        if self.normalize not in NORMALIZATIONS:
            raise ValueError(f"normalize must be one of {NORMALIZATIONS}, got {self.normalize!r}")
        if self.white_balance not in WHITE_BALANCES:
            raise ValueError(f"white_balance must be one of {WHITE_BALANCES}, got {self.white_balance!r}")
        if not (is_integer(self.vocabulary_size) and self.vocabulary_size >= 2):
            raise ValueError(f"vocabulary_size must be an int >= 2, got {self.vocabulary_size!r}")
        if not (is_integer(self.max_features) and self.max_features >= 0):
            raise ValueError(f"max_features must be an int >= 0, got {self.max_features!r}")
        if not (0.0 < float(self.image_scale) <= 1.0):
            raise ValueError(f"image_scale must be in (0, 1], got {self.image_scale!r}")
        if self.working_width is not None and not (
            is_integer(self.working_width) and self.working_width >= 8
        ):
            raise ValueError(f"working_width must be None or an int >= 8, got {self.working_width!r}")
        if not float(self.svm_c) > 0.0:
            raise ValueError(f"svm_c must be positive, got {self.svm_c!r}")
        if self.svm_gamma is not None and not float(self.svm_gamma) > 0.0:
            raise ValueError(f"svm_gamma must be positive or None, got {self.svm_gamma!r}")
        if not (
            is_integer(self.max_kmeans_descriptors)
            and self.max_kmeans_descriptors >= self.vocabulary_size
        ):
            raise ValueError(
                "max_kmeans_descriptors must be an int >= vocabulary_size, got "
                f"{self.max_kmeans_descriptors!r}"
            )
