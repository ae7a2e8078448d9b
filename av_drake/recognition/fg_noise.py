"""The noise of the success value f_g at a fixed camera pose, and an f_g scale derived from it.

The paper tunes the NN-ESC's hysteresis widths "considering the noise on the objective
value" (Calli et al. 2018, end of Sec. II-A): delta_1 must exceed the measurement noise,
or a single noisy frame flips the search direction. Our renders are noise free (the same
pose gives the same image), so the frame-to-frame variation the loop sees while the arm
holds a view comes from the pose only: differential IK tracks the desired pose to within a
small error. The noise source here is that error, as a sub-pixel jitter of the camera pose:

* translation: each axis uniform in [-``JITTER_POSITION_M``, +``JITTER_POSITION_M``];
* rotation: about a uniformly random axis by an angle uniform in [0, ``JITTER_ANGLE_DEG``];

the bounds are the largest radius error (0.06 mm) and optical-axis error (0.045 deg) that
``python benchmarks/motion_speed.py`` printed for the UR5 with its diff IK (README,
Benchmarks). At 0.35 m and the 320 x 240, 45 deg camera that is at most about 0.05 px of
translation and 0.23 px of rotation.

Per view: ``n_frames`` jittered renders, the class with the highest mean probability over
them (the loop's filtered best class), f_g of each frame = that class's score, and the
sample standard deviation (ddof = 1) of those f_g. A model's noise estimate is the median
of the per-view standard deviations over its held-out views (``train-recognizer
--noise-frames N`` stores it in the model's metadata under ``fg_noise``).

The f_g scale (``RecognitionParams.fg_scale = "noise"``)::

    s = delta_1 / (NOISE_MULTIPLE * sigma)        (NOISE_MULTIPLE = 3)

so that the scaled success value s f_g has noise standard deviation delta_1 / 3: the
paper's delta_1 sits three noise standard deviations wide. ``"margin"`` keeps f_g in
SVM-margin units (s = 1). ``"auto"`` (the default) is ``"noise"`` for a model that carries
a noise estimate (every bag-of-features model the cache trains) and ``"margin"`` for one
that does not (a Gabor-jet classifier); the recognition loop applies it to the NN-ESC only
(``loop_fg_kind``: a baseline keeps margin units); a run's summary records the factor
(``f_g_scale``).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.common.eigen_geometry import AngleAxis

from av_drake._checks import is_real

#: Jitter bounds: the diff-IK tracking errors printed by benchmarks/motion_speed.py.
JITTER_POSITION_M = 0.06e-3
JITTER_ANGLE_DEG = 0.045
#: delta_1 = NOISE_MULTIPLE noise standard deviations after scaling.
NOISE_MULTIPLE = 3.0
FG_SCALES = ("auto", "noise", "margin")


def jittered_poses(X_WC: RigidTransform, n: int, rng: np.random.Generator, *,
                   position_m: float = JITTER_POSITION_M, angle_deg: float = JITTER_ANGLE_DEG) -> list:
    """``n`` poses near ``X_WC``: translation uniform per axis within +-``position_m``, rotation
    about a random unit axis (in the camera frame) by an angle uniform in [0, ``angle_deg``]."""
    if not (int(n) >= 1 and position_m >= 0 and angle_deg >= 0):
        raise ValueError(f"need n >= 1 and jitter bounds >= 0, got n={n!r}, {position_m!r} m, {angle_deg!r} deg")
    poses = []
    for _ in range(int(n)):
        dp = rng.uniform(-position_m, position_m, 3)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = np.deg2rad(rng.uniform(0.0, angle_deg))
        R = X_WC.rotation().multiply(RotationMatrix(AngleAxis(angle, axis)))
        poses.append(RigidTransform(R, X_WC.translation() + dp))
    return poses


def fg_std_of_frames(scores: np.ndarray, probabilities: np.ndarray) -> float:
    """Standard deviation (ddof = 1) of f_g over frames of one view.

    ``scores``, ``probabilities``: (F, K) for F >= 2 frames; f_g of a frame is the score of
    the class with the highest mean probability over the frames.
    """
    s, p = np.asarray(scores, float), np.asarray(probabilities, float)
    if s.ndim != 2 or s.shape != p.shape or s.shape[0] < 2:
        raise ValueError(f"scores and probabilities must be (F >= 2, K) arrays of one shape, got {s.shape}, {p.shape}")
    best = int(np.argmax(p.mean(axis=0)))
    return float(np.std(s[:, best], ddof=1))


def fg_noise_of_view(model, render, X_WC, n_frames: int, rng, *, render_depth=None, **jitter) -> float:
    """f_g noise (standard deviation) at one view: ``render(X) -> image`` at jittered poses
    (``render_depth(X) -> depth`` too for a model that needs depth, ``model.needs_depth``)."""
    if int(n_frames) < 2:
        raise ValueError(f"n_frames must be >= 2 to measure a standard deviation, got {n_frames!r}")
    scores, probabilities = [], []
    for X in jittered_poses(X_WC, n_frames, rng, **jitter):
        s = model.decision(render(X), depth=None if render_depth is None else render_depth(X))
        scores.append(s)
        probabilities.append(model.probabilities(s))
    return fg_std_of_frames(np.array(scores), np.array(probabilities))


def noise_summary(per_view: dict, *, n_frames: int) -> dict:
    """The ``fg_noise`` metadata entry: per-object medians and the overall median (f_g units).

    ``per_view``: object name -> list of per-view standard deviations.
    """
    all_stds = [v for stds in per_view.values() for v in stds]
    if not all_stds:
        raise ValueError("no views to estimate the f_g noise from")
    return {
        "std_median": float(np.median(all_stds)),
        "per_object": {name: float(np.median(stds)) for name, stds in per_view.items()},
        "views": len(all_stds),
        "frames_per_view": int(n_frames),
        "jitter_position_m": JITTER_POSITION_M,
        "jitter_angle_deg": JITTER_ANGLE_DEG,
    }


def fg_scale_from_noise(noise_std: float, delta1: float, multiple: float = NOISE_MULTIPLE) -> float:
    """s = delta1 / (multiple * noise_std): after scaling, delta1 is ``multiple`` noise stds."""
    for name, v in (("noise_std", noise_std), ("delta1", delta1), ("multiple", multiple)):
        if not (is_real(v) and math.isfinite(v) and v > 0):
            raise ValueError(f"fg_scale_from_noise needs {name} finite and > 0, got {v!r}")
    return float(delta1) / (float(multiple) * float(noise_std))


def model_noise_std(model) -> float:
    """The f_g noise estimate a model was trained with (metadata ``fg_noise.std_median``)."""
    if not has_noise_estimate(model):
        raise ValueError("fg_scale='noise' needs a model trained with an f_g noise estimate "
                         "(av-drake train-recognizer --noise-frames N); this model has none "
                         "(--fg-scale auto or margin: f_g in SVM margin units)")
    return float(model.metadata["fg_noise"]["std_median"])


def has_noise_estimate(model) -> bool:
    """Whether ``model`` carries an f_g noise estimate (metadata ``fg_noise.std_median``)."""
    return "std_median" in ((getattr(model, "metadata", None) or {}).get("fg_noise") or {})


def resolve_fg_scale(kind: str, model) -> str:
    """``"noise"`` or ``"margin"``: ``kind``, with ``"auto"`` resolved by :func:`has_noise_estimate`."""
    if kind not in FG_SCALES:
        raise ValueError(f"fg_scale must be one of {FG_SCALES}, got {kind!r}")
    if kind == "auto":
        return "noise" if has_noise_estimate(model) else "margin"
    return kind


def fg_scale(model, kind: str, delta1: float, multiple: float = NOISE_MULTIPLE) -> float:
    """The factor applied to f_g: 1 for ``"margin"``, :func:`fg_scale_from_noise` of the model's
    own estimate for ``"noise"`` (delta1 = ``multiple`` noise stds; ``"auto"``: see
    :func:`resolve_fg_scale`)."""
    if resolve_fg_scale(kind, model) == "margin":
        return 1.0
    return fg_scale_from_noise(model_noise_std(model), delta1, multiple)
