"""Training of the bag-of-features recognizer: k-means vocabulary, one-vs-all RBF SVMs
(scikit-learn), a Platt sigmoid per class on a separate calibration set (see
:mod:`av_drake.perception.bag_of_features` for the method and its deviations)."""

from __future__ import annotations

import json
from typing import Sequence

import numpy as np
from scipy.optimize import minimize

from av_drake.perception.bag_of_features import BagOfFeaturesParams, _check_descriptors, _squared_distances
from av_drake.perception.sift import descriptor_size


#: The label of a training or calibration view of none of the classes: a negative for every
#: class's one-vs-all SVM and Platt sigmoid.
NO_CLASS = -1


def fit_descriptors(cls, train_descriptors: Sequence[np.ndarray], train_labels: Sequence[int],
                    calib_descriptors: Sequence[np.ndarray], calib_labels: Sequence[int],
                    class_names: Sequence[str], params: BagOfFeaturesParams | None = None, *,
                    metadata: dict | None = None):
    """The model ``cls.fit_descriptors`` returns (see :meth:`BagOfFeatures.fit_descriptors`)."""
    from sklearn.cluster import MiniBatchKMeans
    from sklearn.svm import SVC
    from threadpoolctl import threadpool_limits

    params = params or BagOfFeaturesParams()
    names = [str(n) for n in class_names]
    k = len(names)
    if k < 2 or len(set(names)) != k:
        raise ValueError(f"class_names must be >= 2 distinct names, got {names!r}")
    y_train = _check_labels("train", train_descriptors, train_labels, k)
    y_calib = _check_labels("calib", calib_descriptors, calib_labels, k)
    json.dumps(metadata or {})  # fail now, not at save time, on unserialisable metadata
    size = descriptor_size(params)
    train_desc = [_check_descriptors(d, size) for d in train_descriptors]
    calib_desc = [_check_descriptors(d, size) for d in calib_descriptors]
    all_desc = np.concatenate(train_desc, axis=0)
    v = params.vocabulary_size
    if all_desc.shape[0] < v:
        raise ValueError(
            f"training images give {all_desc.shape[0]} descriptors, fewer than "
            f"vocabulary_size={v}: the views show too little texture (an object far from the camera or "
            f"out of view, untextured meshes, or too few views)"
        )
    rng = np.random.default_rng(params.seed)
    if all_desc.shape[0] > params.max_kmeans_descriptors:
        pick = rng.choice(all_desc.shape[0], params.max_kmeans_descriptors, replace=False)
        all_desc = all_desc[np.sort(pick)]
    # One thread: the result then cannot depend on the machine's core count, and
    # oversubscribed OpenMP threads on a busy machine are many times slower.
    with threadpool_limits(limits=1):
        kmeans = MiniBatchKMeans(
            n_clusters=v, random_state=params.seed, n_init=1, batch_size=4096
        ).fit(all_desc)
    vocabulary = kmeans.cluster_centers_.astype(np.float32)
    soft_sigma2 = 1.0
    if params.encoding != "hard":
        from av_drake.perception.bof_encoding import nearest_word_sigma2

        soft_sigma2 = nearest_word_sigma2(all_desc, vocabulary)

    # A provisional model with the vocabulary only, to reuse histogram().
    helper = cls._vocabulary_only(params, names, vocabulary, soft_sigma2)
    x_train = np.stack([helper.histogram(d) for d in train_desc])
    gamma = (
        float(params.svm_gamma)
        if params.svm_gamma is not None
        else float(params.gamma_scale) / (v * max(float(x_train.var()), 1e-12))
    )

    n = x_train.shape[0]
    dual_full = np.zeros((n, k))
    intercept = np.zeros(k)
    for c in range(k):
        svc = SVC(
            C=params.svm_c,
            kernel="rbf",
            gamma=gamma,
            class_weight="balanced" if params.balanced else None,
        ).fit(x_train, (y_train == c).astype(int))
        # For a binary SVC, dual_coef_ and intercept_ are signed so that a positive
        # decision means classes_[1], which is label 1 (class c).
        dual_full[svc.support_, c] = svc.dual_coef_[0]
        intercept[c] = svc.intercept_[0]
    used = np.flatnonzero(np.any(dual_full != 0.0, axis=1))
    sv = x_train[used]
    dual = dual_full[used]
    gram = np.exp(-gamma * _squared_distances(sv, sv))
    # ||w_k||^2 = a_k^T K a_k in the RBF feature space.
    w_norm = np.sqrt(np.maximum(np.einsum("ik,ij,jk->k", dual, gram, dual), 1e-24))

    unit = np.ones(k)
    model = cls(
        params=params,
        class_names=names,
        vocabulary=vocabulary,
        support_vectors=sv,
        dual_coef=dual,
        intercept=intercept,
        gamma=gamma,
        w_norm=w_norm,
        platt_a=-unit,
        platt_b=0.0 * unit,
        metadata=metadata,
        soft_sigma2=soft_sigma2,
    )
    calib_scores = model.decision_function(np.stack([model.histogram(d) for d in calib_desc]))
    ab = [fit_platt(calib_scores[:, c], y_calib == c) for c in range(k)]
    model.platt_a = np.array([a for a, _ in ab])
    model.platt_b = np.array([b for _, b in ab])
    return model


def _sigmoid_neg(z: np.ndarray) -> np.ndarray:
    """Numerically stable ``1 / (1 + exp(z))``."""
    z = np.asarray(z, float)
    out = np.empty_like(z)
    pos = z >= 0
    ez = np.exp(-z[pos])
    out[pos] = ez / (1.0 + ez)
    out[~pos] = 1.0 / (1.0 + np.exp(z[~pos]))
    return out


def fit_platt(scores: np.ndarray, positive: np.ndarray) -> tuple[float, float]:
    """Fit Platt's sigmoid ``P(y=1 | s) = 1 / (1 + exp(A s + B))`` by maximum likelihood.

    Uses Platt's regularised targets ``t+ = (N+ + 1)/(N+ + 2)``, ``t- = 1/(N- + 2)``
    (Platt 1999, eq. 4; Lin, Lin & Weng 2007), which keep ``A`` finite on separable data.

    Parameters
    ----------
    scores : (N,) float
        Raw SVM scores of the calibration samples.
    positive : (N,) bool
        Whether each sample belongs to the class.

    Returns
    -------
    (A, B) : floats, ``A < 0`` when higher scores mean the class.
    """
    s = np.asarray(scores, float)
    y = np.asarray(positive, bool)
    if s.ndim != 1 or s.shape != y.shape:
        raise ValueError(f"scores and positive must be (N,) arrays, got {s.shape} and {y.shape}")
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        raise ValueError(
            f"Platt scaling needs positive and negative samples, got {n_pos} and {n_neg}"
        )
    t = np.where(y, (n_pos + 1.0) / (n_pos + 2.0), 1.0 / (n_neg + 2.0))

    def nll(ab):
        z = ab[0] * s + ab[1]
        # -log p = log(1 + exp(z)), -log(1 - p) = log(1 + exp(-z)), p = 1 / (1 + exp(z))
        loss = t * np.logaddexp(0.0, z) + (1.0 - t) * np.logaddexp(0.0, -z)
        p = _sigmoid_neg(z)
        dz = t * (1.0 - p) - (1.0 - t) * p
        return float(loss.sum()), np.array([np.dot(dz, s), dz.sum()])

    b0 = np.log((n_neg + 1.0) / (n_pos + 1.0))
    res = minimize(nll, np.array([0.0, b0]), jac=True, method="BFGS")
    a, b = (float(v) for v in res.x)
    if not (np.isfinite(a) and np.isfinite(b)):
        raise ValueError(f"Platt fit diverged: A={a!r}, B={b!r}")
    return a, b


def _check_labels(which: str, images, labels, k: int) -> np.ndarray:
    """Labels (N,) int checked against the images (or descriptor sets) and the K classes."""
    y = np.asarray(labels)
    if y.ndim != 1 or len(images) != y.shape[0]:
        raise ValueError(f"{which}: {len(images)} images but labels of shape {y.shape}")
    if y.size == 0 or not np.issubdtype(y.dtype, np.integer):
        raise ValueError(f"{which}_labels must be a non-empty int sequence, got dtype={y.dtype}")
    if y.min() < NO_CLASS or y.max() >= k:
        raise ValueError(f"{which}_labels must be in [0, {k}) or {NO_CLASS} (no class), got range "
                         f"[{y.min()}, {y.max()}]")
    missing = sorted(set(range(k)) - set(y.tolist()))
    if missing:
        raise ValueError(f"{which} set has no images of classes {missing}")
    return y.astype(int)
