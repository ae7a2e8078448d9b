"""Bag-of-features object recognizer (pure numpy/OpenCV/scikit-learn core).

The method follows the seed paper, section III-B1:

1. local features are detected and described in every image;
2. a visual vocabulary is learnt by k-means over the training descriptors and each image
   becomes a normalised histogram of visual words;
3. one one-vs-all SVM with an RBF kernel per class gives a signed distance to that class's
   separating hyperplane (the raw score);
4. a Platt sigmoid per class, fitted on a *separate* calibration set, turns each score into
   a probability; the most probable class is the arg-max;
5. the success value ``f_g`` is the hyperplane distance of the most probable class, not its
   probability, because the sigmoid saturates near 1 and would give the extremum seeking
   controller no gradient.

Deviations from the paper
-------------------------
* The paper used SURF; pip's OpenCV has no SURF (it is patented, non-free), so OpenCV SIFT
  is used instead.  Both are scale- and rotation-invariant blob descriptors.
* OpenCV's SIFT doubles the image before building its pyramid.  ``image_scale=0.5`` cancels
  that doubling, which is about 2.5 times faster at a small cost in fine features.
* The score is the signed distance to the hyperplane *in units of the SVM's margin*: the
  decision value ``f_k(x)``, which is +-1 on the margin (support vectors) of every class's
  SVM.  This unit does not depend on the feature scale or the kernel width, so the
  optimizer's hysteresis widths (objective units) mean the same for any object set.  The
  model keeps ``w_norm`` (``||w_k||``), so the geometric distance ``f_k / ||w_k||`` can be
  had from the decision values.
* Combining one-vs-all sigmoids: each class's Platt sigmoid ``1 / (1 + exp(A_k s_k + B_k))``
  is kept, and its logit ``-(A_k s_k + B_k)`` is used as that class's multinomial logit, so
  ``p_k = softmax_k(-(A s + B))`` (the odds of the sigmoids, normalised).  Normalising the
  sigmoids themselves instead caps the best class well below 95% whenever each of the K - 1
  other sigmoids keeps a few percent (which Platt fits on views with shared faces do).

Model files
-----------
:meth:`BagOfFeatures.save` writes a folder holding ``model.json`` (format name and version,
parameters, class names, user metadata and the SHA-256 of the arrays file) and
``arrays.npz`` (plain numeric arrays, loaded with ``allow_pickle=False``).  Nothing is ever
unpickled; :meth:`BagOfFeatures.load` raises :class:`ModelFormatError` (a ``ValueError``)
for a corrupt, foreign or incompatible model.  The RBF decision function is evaluated in
numpy from the saved support vectors, so loading needs no scikit-learn object at all.

Images without features
-----------------------
An image on which SIFT finds nothing (black, blank, fully occluded) has the all-zero
histogram.  Its scores are the SVMs' values at that histogram, which are finite, and its
probabilities are the calibrated sigmoids of those scores, normalised: a defined, usually
flat, distribution.  ``num_features`` is 0 so a caller can tell.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from av_drake.perception.model_files import ModelFormatError  # noqa: F401  (re-exported: load raises it)
from av_drake.perception.bof_encoding import encode
from av_drake.perception.bof_params import BagOfFeaturesParams  # noqa: F401  (re-exported)
from av_drake.perception.sift import SiftDescriber, descriptor_size
from av_drake.perception.threads import one_blas_thread

FORMAT_NAME = "av_drake.bag_of_features"
FORMAT_VERSION = 2  # 2: scores in margin units, softmax of Platt logits
_ARRAY_NAMES = (
    "vocabulary",
    "support_vectors",
    "dual_coef",
    "intercept",
    "w_norm",
    "platt_a",
    "platt_b",
)
# Floor of a one-vs-all sigmoid before normalisation, so that the sum over classes is
# never zero even when every sigmoid underflows.
_PROBABILITY_FLOOR = 1e-12


def platt_softmax(scores, platt_a, platt_b) -> np.ndarray:
    """Class probabilities (K,) (or (N, K)) from one-vs-rest scores (K,) (or (N, K)).

    Each class's Platt sigmoid ``P(class k | s_k) = 1 / (1 + exp(A_k s_k + B_k))`` gives
    the logit ``-(A_k s_k + B_k)``; the probabilities are the softmax of those logits
    (see the module notes).  Shared by every recognizer that calibrates SVM scores this way.
    """
    a = np.asarray(platt_a, float)
    s = np.asarray(scores, float)
    if s.shape[-1:] != a.shape or s.ndim > 2:
        raise ValueError(f"scores must be (K,) or (N, K) with K={a.size}, got {s.shape}")
    logits = -(a * s + np.asarray(platt_b, float))
    logits = logits - logits.max(axis=-1, keepdims=True)
    p = np.maximum(np.exp(logits), _PROBABILITY_FLOOR)
    return p / p.sum(axis=-1, keepdims=True)


@dataclass(frozen=True)
class RecognitionResult:
    """What the recognizer says about one image.

    Attributes
    ----------
    probabilities : (K,) float
        Calibrated class probabilities, summing to 1.
    scores : (K,) float
        Signed hyperplane distance of each one-vs-all SVM (positive: inside the class).
    best_class : int
        Arg-max of ``probabilities``.
    f_g : float
        Success value: ``scores[best_class]``.
    num_features : int
        Number of local features found in the image.
    """

    probabilities: np.ndarray
    scores: np.ndarray
    best_class: int
    f_g: float
    num_features: int


def _squared_distances(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(N, M) squared Euclidean distances between rows of x (N, D) and y (M, D), clipped >= 0."""
    d2 = (
        np.einsum("ij,ij->i", x, x)[:, None]
        + np.einsum("ij,ij->i", y, y)[None, :]
        - 2.0 * (x @ y.T)
    )
    return np.maximum(d2, 0.0)


class BagOfFeatures:
    """SIFT bag-of-features recognizer with one-vs-all RBF SVMs and Platt calibration.

    Build one with :meth:`fit` or :meth:`load`; the constructor takes already-trained arrays.

    Parameters
    ----------
    params : BagOfFeaturesParams
    class_names : sequence of K str
    vocabulary : (V, D) float
        Visual words (D = 128, or 136 with ``params.colour_weight`` > 0).
    support_vectors : (M, V) float
        Union of the support vectors of all K SVMs.
    dual_coef : (M, K) float
        ``y_i alpha_i`` of each support vector in each class's SVM (0 where unused).
    intercept : (K,) float
    gamma : float
        RBF width.
    w_norm : (K,) float
        Feature-space norm ``||w_k||`` of each SVM's normal vector.
    platt_a, platt_b : (K,) float
        Platt sigmoid parameters per class.
    metadata : dict, optional
        JSON-serialisable information stored with the model (e.g. the object set).
    soft_sigma2 : float
        The ``"soft_sqrt"`` encoding's sigma^2 (measured at training; unused by ``"hard"``).
    """

    def __init__(
        self,
        *,
        params: BagOfFeaturesParams,
        class_names: Sequence[str],
        vocabulary: np.ndarray,
        support_vectors: np.ndarray,
        dual_coef: np.ndarray,
        intercept: np.ndarray,
        gamma: float,
        w_norm: np.ndarray,
        platt_a: np.ndarray,
        platt_b: np.ndarray,
        metadata: dict | None = None,
        soft_sigma2: float = 1.0,
    ):
        names = [str(n) for n in class_names]
        k = len(names)
        v = params.vocabulary_size
        if k < 2 or len(set(names)) != k:
            raise ValueError(f"class_names must be >= 2 distinct names, got {names!r}")
        n_sv = np.shape(support_vectors)[0] if np.ndim(support_vectors) == 2 else None
        shapes = {
            "vocabulary": (np.shape(vocabulary), (v, descriptor_size(params))),
            "support_vectors": (np.shape(support_vectors), (None, v)),
            "dual_coef": (np.shape(dual_coef), (n_sv, k)),
            "intercept": (np.shape(intercept), (k,)),
            "w_norm": (np.shape(w_norm), (k,)),
            "platt_a": (np.shape(platt_a), (k,)),
            "platt_b": (np.shape(platt_b), (k,)),
        }
        for name, (got, want) in shapes.items():
            if len(got) != len(want) or any(w is not None and g != w for g, w in zip(got, want)):
                raise ValueError(
                    f"{name} has shape {got}, expected {want} for vocabulary_size={v}, "
                    f"{k} classes"
                )
        if not float(gamma) > 0.0:
            raise ValueError(f"gamma must be positive, got {gamma!r}")
        if not (np.isfinite(float(soft_sigma2)) and float(soft_sigma2) > 0.0):
            raise ValueError(f"soft_sigma2 must be finite and positive, got {soft_sigma2!r}")
        self.soft_sigma2 = float(soft_sigma2)
        self.params = params
        self.class_names = names
        self.vocabulary = np.asarray(vocabulary, np.float32)
        self.support_vectors = np.asarray(support_vectors, float)
        self.dual_coef = np.asarray(dual_coef, float)
        self.intercept = np.asarray(intercept, float)
        self.gamma = float(gamma)
        self.w_norm = np.asarray(w_norm, float)
        self.platt_a = np.asarray(platt_a, float)
        self.platt_b = np.asarray(platt_b, float)
        self.metadata = dict(metadata or {})
        for name in _ARRAY_NAMES:
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"{name} holds non-finite values")
        if np.any(self.w_norm <= 0.0):
            raise ValueError(f"w_norm must be positive, got {self.w_norm!r}")
        self._sv_sq = np.einsum("ij,ij->i", self.support_vectors, self.support_vectors)
        self._voc_sq = np.einsum("ij,ij->i", self.vocabulary, self.vocabulary)
        self._describe = SiftDescriber(params)

    # ------------------------------------------------------------------ inference
    @property
    def num_classes(self) -> int:
        """K, the number of classes."""
        return len(self.class_names)

    @property
    def needs_depth(self) -> bool:
        """True for a model trained with ``params.depth_edge_m`` > 0: every image it describes
        needs its depth image (``describe``, ``decision`` and ``predict`` take ``depth=``)."""
        return self._describe.needs_depth

    def describe(self, image, keypoint_filter=None, depth=None) -> np.ndarray:
        """SIFT descriptors of an image.

        Parameters
        ----------
        image : (H, W, 3) or (H, W, 4) uint8 RGB(A)
        keypoint_filter : optional, see :class:`~av_drake.perception.sift.SiftDescriber`
        depth : (H, W) or (H, W, 1) metric depth of the image, needed when :attr:`needs_depth`

        Returns
        -------
        (N, D) float32, N >= 0 (N = 0 for an image without features; D: see ``vocabulary``).
        """
        return self._describe(image, keypoint_filter, depth)

    def histogram(self, descriptors: np.ndarray) -> np.ndarray:
        """Normalised visual-word histogram (V,) of descriptors (N, D); zeros when N = 0.

        ``params.encoding`` (:mod:`av_drake.perception.bof_encoding`): ``"hard"``, each
        descriptor votes for its nearest word and the counts are divided by N, so the
        histogram sums to 1 whatever the number of features; ``"soft_sqrt"``, the square root
        of the kernel-codebook histogram (unit Euclidean norm).
        """
        p = self.params
        return encode(_check_descriptors(descriptors, descriptor_size(p)), self.vocabulary, self._voc_sq, p.encoding,
                      p.soft_neighbours, self.soft_sigma2)

    def decision_function(self, histograms: np.ndarray) -> np.ndarray:
        """Signed hyperplane distances (N, K) in margin units of histograms (N, V), or (K,).

        ``f_k(x) = sum_i a_ik exp(-gamma ||x - sv_i||^2) + b_k``: +-1 on class k's margin.
        """
        h = np.asarray(histograms, float)
        single = h.ndim == 1
        h2 = np.atleast_2d(h)
        if h2.ndim != 2 or h2.shape[1] != self.params.vocabulary_size:
            raise ValueError(
                f"histograms must be (N, {self.params.vocabulary_size}), got shape={h.shape}"
            )
        h_sq = np.einsum("ij,ij->i", h2, h2)[:, None]
        d2 = np.maximum(h_sq + self._sv_sq[None, :] - 2.0 * (h2 @ self.support_vectors.T), 0.0)
        f = np.exp(-self.gamma * d2) @ self.dual_coef + self.intercept
        return f[0] if single else f

    def decision(self, image, depth=None) -> np.ndarray:
        """Signed hyperplane distances (K,) of an image (``depth``: see :meth:`describe`)."""
        return self.decision_function(self.histogram(self.describe(image, depth=depth)))

    def probabilities(self, scores: np.ndarray) -> np.ndarray:
        """Class probabilities (K,) (or (N, K)) from scores (K,) (or (N, K)).

        Each class's Platt sigmoid ``P(class k | s_k) = 1 / (1 + exp(A_k s_k + B_k))`` gives
        the logit ``-(A_k s_k + B_k)``; the probabilities are the softmax of those logits
        (see the module notes).
        """
        return platt_softmax(scores, self.platt_a, self.platt_b)

    def predict(self, image, depth=None) -> RecognitionResult:
        """Recognise one image (H, W, 3|4) uint8 (``depth``: see :meth:`describe`); see
        :class:`RecognitionResult`."""
        with one_blas_thread():  # the same scores in any process (perception/threads.py)
            d = self.describe(image, depth=depth)
            return self.result_from_histogram(self.histogram(d), num_features=d.shape[0])

    def result_from_histogram(self, histogram: np.ndarray, num_features: int) -> RecognitionResult:
        """The :class:`RecognitionResult` of a histogram (V,) of ``num_features`` features."""
        scores = self.decision_function(histogram)
        p = self.probabilities(scores)
        best = int(np.argmax(p))
        return RecognitionResult(
            probabilities=p,
            scores=scores,
            best_class=best,
            f_g=float(scores[best]),
            num_features=int(num_features),
        )

    # ------------------------------------------------------------------ training
    @classmethod
    def fit(
        cls,
        train_images: Sequence[np.ndarray],
        train_labels: Sequence[int],
        calib_images: Sequence[np.ndarray],
        calib_labels: Sequence[int],
        class_names: Sequence[str],
        params: BagOfFeaturesParams | None = None,
        *,
        metadata: dict | None = None,
        train_depths: Sequence[np.ndarray] | None = None,
        calib_depths: Sequence[np.ndarray] | None = None,
    ) -> "BagOfFeatures":
        """Train vocabulary and SVMs on one view set, the Platt sigmoids on another.

        Parameters
        ----------
        train_images, calib_images : sequences of (H, W, 3|4) uint8
        train_labels, calib_labels : sequences of int in [0, K)
        class_names : sequence of K str
        params : BagOfFeaturesParams, optional
        metadata : dict, optional
            JSON-serialisable data saved with the model.
        train_depths, calib_depths : sequences of (H, W) float, optional
            The images' depth, needed with ``params.depth_edge_m`` > 0.

        Raises
        ------
        ValueError
            On mismatched lengths, labels out of range, a class missing from either set,
            or too few descriptors for the vocabulary.
        """
        params = params or BagOfFeaturesParams()
        from av_drake.perception.bof_training import _check_labels

        _check_labels("train", train_images, train_labels, len(class_names))
        _check_labels("calib", calib_images, calib_labels, len(class_names))
        describe = SiftDescriber(params)
        depths = {}
        for name, images, d in (("train", train_images, train_depths), ("calib", calib_images, calib_depths)):
            if d is not None and len(d) != len(images):
                raise ValueError(f"{name}_depths has {len(d)} images for {len(images)} {name} images")
            depths[name] = [None] * len(images) if d is None else d
        return cls.fit_descriptors(
            [describe(im, depth=d) for im, d in zip(train_images, depths["train"])],
            train_labels,
            [describe(im, depth=d) for im, d in zip(calib_images, depths["calib"])],
            calib_labels,
            class_names,
            params,
            metadata=metadata,
        )

    @classmethod
    def fit_descriptors(
        cls,
        train_descriptors: Sequence[np.ndarray],
        train_labels: Sequence[int],
        calib_descriptors: Sequence[np.ndarray],
        calib_labels: Sequence[int],
        class_names: Sequence[str],
        params: BagOfFeaturesParams | None = None,
        *,
        metadata: dict | None = None,
    ) -> "BagOfFeatures":
        """As :meth:`fit`, from per-image descriptors (N_i, D) made by :class:`SiftDescriber`
        with the same ``params`` (lets a caller describe views as it renders them instead of
        keeping every image in memory; uint8 descriptors are fine, SIFT's are integers)."""
        from av_drake.perception.bof_training import fit_descriptors

        return fit_descriptors(cls, train_descriptors, train_labels, calib_descriptors, calib_labels,
                               class_names, params, metadata=metadata)

    @classmethod
    def _vocabulary_only(cls, params, names, vocabulary, soft_sigma2=1.0) -> "BagOfFeatures":
        """A model with a real vocabulary and a trivial SVM (used only for histograms)."""
        k, v = len(names), params.vocabulary_size
        return cls(
            params=params,
            class_names=names,
            vocabulary=vocabulary,
            support_vectors=np.zeros((1, v)),
            dual_coef=np.zeros((1, k)),
            intercept=np.zeros(k),
            gamma=1.0,
            w_norm=np.ones(k),
            platt_a=-np.ones(k),
            platt_b=np.zeros(k),
            soft_sigma2=soft_sigma2,
        )

    # ------------------------------------------------------------------ persistence
    def save(self, directory) -> Path:
        """Write the model into ``directory`` (created if needed); return its path.

        See :func:`av_drake.perception.bof_files.save_model` (``model.json`` + ``arrays.npz``).
        """
        from av_drake.perception.bof_files import save_model

        return save_model(self, directory)

    @classmethod
    def load(cls, directory) -> "BagOfFeatures":
        """Read a model written by :meth:`save`.

        Raises
        ------
        ModelFormatError
            If the folder has no model, the files are corrupt (bad JSON, checksum
            mismatch, unreadable arrays), the format is not ours, the version differs,
            or the arrays do not match the declared vocabulary size and classes
            (see :func:`av_drake.perception.bof_files.load_model`).
        """
        from av_drake.perception.bof_files import load_model

        return load_model(directory, cls=cls)


def _check_descriptors(descriptors, size: int = 128) -> np.ndarray:
    """Descriptors as an (N, size) float32 array or raise ValueError (size: :func:`descriptor_size`)."""
    d = np.asarray(descriptors)
    if d.ndim != 2 or d.shape[1] != size:
        raise ValueError(f"descriptors must be (N, {size}), got shape={d.shape}")
    return d.astype(np.float32, copy=False)
