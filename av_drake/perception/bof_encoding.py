"""How a view's descriptors become its visual-word histogram (``BagOfFeaturesParams.encoding``).

* ``"hard"`` (the seed paper's bag of features, the library default): each descriptor votes
  for its nearest word; the counts are divided by the number of descriptors.
* ``"soft_sqrt"`` (not in the paper): a kernel codebook (van Gemert et al., "Visual word
  ambiguity", PAMI 2010) followed by the Hellinger (square-root) map. Each descriptor spreads
  one vote over its ``neighbours`` nearest words with weights
  ``exp(-(d_j^2 - d_min^2) / (2 sigma^2))`` normalised to sum 1, where ``sigma^2`` is the
  median squared distance of the training descriptors to their nearest word (measured at
  training, stored in the model); the histogram (sum 1) is then square-rooted, so it has
  unit Euclidean norm and the Euclidean distance the RBF kernel sees is the Hellinger
  distance between the histograms (times sqrt 2).

Why: a descriptor near the border of two words flips between them when the camera moves by
a fraction of a pixel, and with a few hundred features per view each flip moves the hard
histogram by a whole vote. Splitting the vote removes most of that quantisation noise from
f_g, and the square root keeps frequent words from dominating the RBF distance. Measured on
the protocol's training views of the built-in set (docs/recognition_studies.md, "The
recognizer's noise"): with 1000 words and the 1 px pre-blur it raised the held-out accuracy and cut the sample-to-sample
change of the correct class's probability along 2.9 mm camera steps.
"""

from __future__ import annotations

import numpy as np

ENCODINGS = ("hard", "soft_sqrt")


def _word_distances(descriptors: np.ndarray, vocabulary: np.ndarray, voc_sq: np.ndarray) -> np.ndarray:
    """(N, V) squared distances up to the per-row constant ||d||^2 (non-negative after adding it)."""
    return voc_sq[None, :] - 2.0 * (descriptors @ vocabulary.T)


def hard_histogram(descriptors, vocabulary, voc_sq) -> np.ndarray:
    """(V,) nearest-word counts / N (zeros for N = 0)."""
    v = vocabulary.shape[0]
    if descriptors.shape[0] == 0:
        return np.zeros(v)
    words = np.argmin(_word_distances(descriptors, vocabulary, voc_sq), axis=1)
    return np.bincount(words, minlength=v).astype(float) / descriptors.shape[0]


def soft_sqrt_histogram(descriptors, vocabulary, voc_sq, neighbours: int, sigma2: float) -> np.ndarray:
    """(V,) square root of the kernel-codebook histogram (sum 1 before the root; zeros for N = 0)."""
    v = vocabulary.shape[0]
    n = descriptors.shape[0]
    if n == 0:
        return np.zeros(v)
    k = min(int(neighbours), v)
    d2 = _word_distances(descriptors, vocabulary, voc_sq)
    idx = np.argpartition(d2, k - 1, axis=1)[:, :k] if k < v else np.broadcast_to(np.arange(v), (n, v))
    near = np.take_along_axis(d2, idx, axis=1)
    w = np.exp(-(near - near.min(axis=1, keepdims=True)) / (2.0 * float(sigma2)))
    w /= w.sum(axis=1, keepdims=True)
    h = np.bincount(idx.ravel(), weights=w.ravel(), minlength=v) / n
    return np.sqrt(h)


def nearest_word_sigma2(descriptors, vocabulary) -> float:
    """Median squared distance of descriptors (N, 128) to their nearest word: the soft encoding's
    sigma^2 (> 0; 1.0 when every descriptor sits on a word)."""
    d = np.asarray(descriptors, np.float32)
    voc = np.asarray(vocabulary, np.float32)
    voc_sq = np.einsum("ij,ij->i", voc, voc)
    d2 = _word_distances(d, voc, voc_sq).min(axis=1) + np.einsum("ij,ij->i", d, d)
    s = float(np.median(np.maximum(d2, 0.0)))
    return s if s > 0.0 else 1.0


def encode(descriptors, vocabulary, voc_sq, encoding: str, neighbours: int, sigma2: float) -> np.ndarray:
    """The histogram (V,) of descriptors (N, 128) float32 under ``encoding`` (see the module notes)."""
    if encoding == "hard":
        return hard_histogram(descriptors, vocabulary, voc_sq)
    if encoding == "soft_sqrt":
        return soft_sqrt_histogram(descriptors, vocabulary, voc_sq, neighbours, sigma2)
    raise ValueError(f"encoding must be one of {ENCODINGS}, got {encoding!r}")
