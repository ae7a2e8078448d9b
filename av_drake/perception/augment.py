"""Image augmentations for training views: extra training images, seeded.

Not in the paper (its recognizer was trained on views of the test scene). Each function
maps an (H, W) or (H, W, C) uint8 image and a ``numpy.random.Generator`` to a new uint8
image of the same shape; the same generator state gives the same image.

* :func:`photometric`: a global exposure change, ``255 * min(1, gain * (I / 255) ** gamma)``
  with ``gain`` log-uniform in [1/4, 4] and ``gamma`` log-uniform in [1/2, 2] (the same for
  every channel). A gain above 1 clips the bright faces to white, as an extreme light does; a
  gain below 1 darkens the whole view.
* :func:`random_erase`: random erasing (Zhong et al., "Random Erasing Data Augmentation",
  AAAI 2020; their defaults): one rectangle of area 2-40% of the image and aspect ratio
  0.3-3.3 (log-uniform), at a uniform position, filled with one uniform random grey level;
  a stand-in for an unknown occluder.
* :func:`random_erase_colour`: the same rectangle filled with one uniform random colour (R, G
  and B uniform in 0-255; a grey image gets a random grey). With colour descriptors an
  occluder's colour is evidence for whichever class shares it (a green panel reads as the
  green can); copies of every class behind patches of every colour make it evidence for none.

* :func:`occlude_most`: a rectangle of a random colour over most of the view's middle (each
  side 50-90% of the image's, its centre within 10% of the image's), where the viewsphere's
  object sits: a view in which an unknown occluder hides most of the object. Its copies are
  *negatives* (:data:`NEGATIVE_AUGMENTATIONS`): a view of none of the classes, so an occluder's
  colour and rim become evidence against every class rather than for the one sharing the colour.

``AUGMENTATIONS`` maps the names ``TrainingOptions.augment`` takes to the functions.
"""

from __future__ import annotations

import numpy as np

GAIN_RANGE = (0.25, 4.0)
GAMMA_RANGE = (0.5, 2.0)
ERASE_AREA = (0.02, 0.4)
ERASE_ASPECT = (0.3, 3.3)


def _log_uniform(rng, lo, hi) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _check(image) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim not in (2, 3) or min(image.shape[:2]) < 2:
        raise ValueError(f"augmentation needs an (H, W) or (H, W, C) uint8 image, got {image.dtype} {image.shape}")
    return image


def photometric(image, rng: np.random.Generator) -> np.ndarray:
    """The image under a random exposure: gain and gamma as in the module notes. An alpha
    channel (the fourth of four) is kept as it is."""
    image = _check(image)
    gain, gamma = _log_uniform(rng, *GAIN_RANGE), _log_uniform(rng, *GAMMA_RANGE)
    lut = np.clip(np.round(255.0 * gain * (np.arange(256) / 255.0) ** gamma), 0, 255).astype(np.uint8)
    out = lut[image]
    if image.ndim == 3 and image.shape[2] == 4:
        out[..., 3] = image[..., 3]
    return out


def _erase(image, rng: np.random.Generator, colour: bool) -> np.ndarray:
    """One random rectangle (module notes) filled with a random grey, or colour if ``colour``
    and the image has colour channels; after 20 draws that do not fit (possible only for
    tiny images) the image is returned unchanged."""
    image = _check(image)
    h, w = image.shape[:2]
    for _ in range(20):
        area = rng.uniform(*ERASE_AREA) * h * w
        aspect = _log_uniform(rng, *ERASE_ASPECT)
        eh, ew = int(round(np.sqrt(area * aspect))), int(round(np.sqrt(area / aspect)))
        if 0 < eh < h and 0 < ew < w:
            y, x = int(rng.integers(0, h - eh)), int(rng.integers(0, w - ew))
            return _filled(image, y, x, eh, ew, rng, colour)
    return image.copy()


def _filled(image, y, x, eh, ew, rng: np.random.Generator, colour: bool) -> np.ndarray:
    """A copy of ``image`` with the rectangle (y, x, eh, ew) filled with one random colour
    (``colour`` and three or four channels; an alpha channel is kept) or else one grey."""
    out = image.copy()
    if out.ndim == 3 and out.shape[2] in (3, 4):
        out[y:y + eh, x:x + ew, :3] = rng.integers(0, 256, size=3) if colour else int(rng.integers(0, 256))
    else:
        out[y:y + eh, x:x + ew] = int(rng.integers(0, 256))
    return out


def random_erase(image, rng: np.random.Generator) -> np.ndarray:
    """The image with one random rectangle filled with a random grey (module notes)."""
    return _erase(image, rng, colour=False)


def random_erase_colour(image, rng: np.random.Generator) -> np.ndarray:
    """The image with one random rectangle filled with a random colour (module notes); an
    alpha channel is kept, a grey image gets a random grey."""
    return _erase(image, rng, colour=True)


OCCLUDE_SIDE = (0.5, 0.9)
OCCLUDE_OFFSET = 0.1


def occlude_most(image, rng: np.random.Generator) -> np.ndarray:
    """The image with most of its middle under one rectangle of a random colour (module
    notes); an alpha channel is kept, a grey image gets a random grey."""
    image = _check(image)
    h, w = image.shape[:2]
    eh, ew = (max(1, int(round(rng.uniform(*OCCLUDE_SIDE) * n))) for n in (h, w))
    cy, cx = ((0.5 + rng.uniform(-OCCLUDE_OFFSET, OCCLUDE_OFFSET)) * n for n in (h, w))
    y, x = int(np.clip(round(cy - eh / 2), 0, h - eh)), int(np.clip(round(cx - ew / 2), 0, w - ew))
    return _filled(image, y, x, eh, ew, rng, colour=True)


AUGMENTATIONS = {"photometric": photometric, "erase": random_erase, "erase_colour": random_erase_colour,
                 "occlude_most": occlude_most}
#: Augmentations whose copies show none of the classes: negatives for every class's SVM and sigmoid.
NEGATIVE_AUGMENTATIONS = ("occlude_most",)


def augmentation_rng(seed, label, split_index, index, k) -> np.random.Generator:
    """The stream of the ``k``-th augmentation of view ``index`` (of the split numbered
    ``split_index``) of object ``label``, for a training run seeded ``seed``."""
    return np.random.default_rng([int(seed), int(label), int(split_index), int(index), int(k), 23])


def check_augment(names, what: str = "augment") -> tuple:
    """``names`` as a tuple of known augmentation names (ValueError naming a bad one)."""
    if isinstance(names, str):
        raise ValueError(f"{what} must be a sequence of names of {sorted(AUGMENTATIONS)}, got the string {names!r}")
    names = tuple(names)
    bad = [n for n in names if n not in AUGMENTATIONS]
    if bad or len(set(names)) != len(names):
        raise ValueError(f"{what} must be distinct names of {sorted(AUGMENTATIONS)}, got {list(names)}")
    return names
