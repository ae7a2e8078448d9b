"""Train the bag-of-features recognizer on rendered views of an object set.

For every object of an object-set YAML, views are rendered on the platform from
viewpoints sampled uniformly over a band of the viewsphere (nominal lighting, no
occlusion), with the platform turned to several angles so that every side of the object
and several backgrounds are seen.  Three disjoint, seeded view sets are drawn: training
(vocabulary and SVMs), calibration (Platt sigmoids) and test (held-out accuracy, never
seen by either).  A regular azimuth/elevation grid of further views gives the per-object
recognizability plot: the probability of the correct class over the viewsphere.

Writes into ``out_dir``: the model (``model.json`` + ``arrays.npz``, see
:mod:`av_drake.perception.bag_of_features`; its metadata records the object set's path
and hash and the view sampling), ``training_report.json`` and ``recognizability.png``.

Command line: ``av-drake train-recognizer --objects FILE --out DIR [--seed S ...]``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from av_drake.perception.augment import AUGMENTATIONS, NEGATIVE_AUGMENTATIONS, augmentation_rng, check_augment
from av_drake.perception.bag_of_features import BagOfFeatures, BagOfFeaturesParams, SiftDescriber
from av_drake.perception.bof_training import NO_CLASS
from av_drake.perception.sift import descriptor_dtype
from av_drake.recognition.plots import plot_recognizability
from av_drake.station.objects import load_object_set, object_set_digest  # noqa: F401  (re-exported)
from av_drake._checks import is_integer, plain_numbers

_SPLITS = ("train", "calib", "test")
REPORT_FILE = "training_report.json"
PLOT_FILE = "recognizability.png"


@dataclass(frozen=True)
class ViewSampling:
    """How training views are rendered.

    Attributes
    ----------
    width, height : int
        Image size (pixels); use the size of the camera the recognizer will see.
    fov_y_deg : float
        Vertical field of view of the camera.
    radius : float
        Viewsphere radius (m) around the object centre.
    elevation_range_deg : (2,) float
        Elevations are drawn uniformly over the sphere's area between these (degrees).
    n_platform_angles : int
        Platform angles per object, evenly spaced from a seeded random start.
    """

    width: int = 320
    height: int = 240
    fov_y_deg: float = 45.0
    radius: float = 0.3
    elevation_range_deg: tuple = (0.0, 85.0)
    n_platform_angles: int = 4

    def __post_init__(self):
        plain_numbers(self)
        if not (int(self.width) > 0 and int(self.height) > 0):
            raise ValueError(f"image size must be positive, got {self.width!r}x{self.height!r}")
        if not 0.0 < float(self.fov_y_deg) < 180.0:
            raise ValueError(f"fov_y_deg must be in (0, 180), got {self.fov_y_deg!r}")
        if not float(self.radius) > 0.0:
            raise ValueError(f"radius must be positive, got {self.radius!r}")
        lo, hi = (float(v) for v in self.elevation_range_deg)
        if not -90.0 < lo <= hi < 90.0:
            raise ValueError(
                f"elevation_range_deg must satisfy -90 < min <= max < 90, got "
                f"{tuple(self.elevation_range_deg)!r}"
            )
        if not int(self.n_platform_angles) >= 1:
            raise ValueError(f"n_platform_angles must be >= 1, got {self.n_platform_angles!r}")


@dataclass
class TrainingReport:
    """Outcome of :func:`train_recognizer`.

    Attributes
    ----------
    model_dir : Path
    class_names : list of K str
    accuracy : float
        Held-out accuracy on the test views.
    per_class_accuracy : dict str -> float
    confusion : (K, K) int
        Test views of true class i (row) recognised as class j (column).
    mean_correct_probability : dict str -> float
        Mean probability of the correct class over each object's plot grid.
    n_train, n_calib, n_test : int
        Views per object in each set.
    plot_path : Path or None
    seconds : float
        Wall time of the whole training.
    accuracy_by_lighting : dict str -> float or None
        Held-out accuracy of the test viewpoints rendered under each ``test_lighting`` preset
        (None when only nominal test views were rendered: then it is ``accuracy``).
    """

    model_dir: Path
    class_names: list
    accuracy: float
    per_class_accuracy: dict
    confusion: np.ndarray
    mean_correct_probability: dict
    n_train: int
    n_calib: int
    n_test: int
    plot_path: Path | None
    seconds: float
    accuracy_by_lighting: dict | None = None

    def to_json(self) -> dict:
        """JSON-serialisable dict of the report (``accuracy_by_lighting`` only when measured)."""
        d = dataclasses.asdict(self)
        if d["accuracy_by_lighting"] is None:
            d.pop("accuracy_by_lighting")
        d["model_dir"] = str(self.model_dir)
        d["plot_path"] = str(self.plot_path) if self.plot_path else None
        d["confusion"] = np.asarray(self.confusion).tolist()
        return d


@dataclass
class _View:
    """One rendered view's label and SIFT descriptors."""

    label: int
    descriptors: np.ndarray
    lighting: str = "nominal"


def _sample_viewpoints(rng: np.random.Generator, n: int, sampling: ViewSampling):
    """(n,) object-frame azimuths in [-pi, pi) and elevations uniform over the band's area."""
    lo, hi = np.deg2rad(np.asarray(sampling.elevation_range_deg, float))
    azimuth = rng.uniform(-np.pi, np.pi, n)
    elevation = np.arcsin(rng.uniform(np.sin(lo), np.sin(hi), n))
    return azimuth, elevation


def plot_grid(n_azimuth: int, n_elevation: int, sampling: ViewSampling):
    """Cell-centred object-frame azimuths (n_azimuth,) and elevations (n_elevation,) (rad).

    The cells tile azimuth [-pi, pi) and the elevation band evenly.
    """
    azimuth = -np.pi + (np.arange(n_azimuth) + 0.5) * 2.0 * np.pi / n_azimuth
    lo, hi = np.deg2rad(np.asarray(sampling.elevation_range_deg, float))
    elevation = lo + (np.arange(n_elevation) + 0.5) * (hi - lo) / max(n_elevation, 1)
    return azimuth, elevation


def training_views(object_set_path, names, sampling: ViewSampling, seed: int, counts: dict, grid,
                   lighting: dict | None = None):
    """The rendered views of a training run, in a fixed (seeded) order.

    For each object (label = index in ``names``): a seeded start angle and
    ``sampling.n_platform_angles`` platform angles; ``counts[split]`` viewpoints per split
    (:func:`_sample_viewpoints`, each at a seeded platform angle), then the ``grid``
    (azimuths, elevations) of the recognizability plot at the first angle.  The random
    streams depend on the seed and the object's index only (not its name).

    ``lighting`` maps a split to the lighting presets its views are rendered under (default:
    ``("nominal",)`` for every split): each viewpoint of the split is rendered once per
    preset, with the same seeded viewpoints (the lighting draws nothing random), so with
    the default the views and their order are those of earlier versions.

    Yields
    ------
    (split, label, renderer, X_WC): the split name (a key of ``counts`` or ``"grid"``), the
    object's label, a :class:`~av_drake.station.views.ViewRenderer` of the object at the
    view's platform angle and lighting (``renderer.scenario.lighting``; shared by the views
    at that angle and lighting), and the camera pose.
    """
    from av_drake.station.views import ViewRenderer

    grid_az, grid_el = grid
    lighting = dict(lighting or {})

    def lights(split):
        return tuple(lighting.get(split, ("nominal",)))

    presets = []  # every preset used, in order of first mention (nominal first by default)
    for split in (*counts, "grid"):
        presets += [p for p in lights(split) if p not in presets]
    for label, name in enumerate(names):
        # One stream per object index (not name), so results depend on the seed only.
        rng = np.random.default_rng([int(seed), label])
        theta0 = rng.uniform(0.0, 2.0 * np.pi)
        angles = theta0 + 2.0 * np.pi * np.arange(sampling.n_platform_angles) / sampling.n_platform_angles
        jobs = []  # (split, platform angle index, object-frame azimuth, elevation)
        for split, n in counts.items():
            az, el = _sample_viewpoints(rng, n, sampling)
            which = rng.integers(0, sampling.n_platform_angles, n)
            jobs += [(split, int(w), float(a), float(e)) for w, a, e in zip(which, az, el)]
        jobs += [("grid", 0, float(a), float(e)) for e in grid_el for a in grid_az]
        for k, theta in enumerate(angles):
            if not any(w == k for _, w, _, _ in jobs):
                continue
            for light in presets:
                if not any(w == k and light in lights(split) for split, w, _, _ in jobs):
                    continue
                renderer = ViewRenderer(
                    object_set=object_set_path,
                    object_name=name,
                    platform_angle_deg=float(np.rad2deg(theta)),
                    lighting=light,
                    width=sampling.width,
                    height=sampling.height,
                    fov_y_deg=sampling.fov_y_deg,
                )
                for split, w, az, el in jobs:
                    if w == k and light in lights(split):
                        # The platform turns the object by theta: its object-frame azimuth az
                        # is seen from the world azimuth az + theta.
                        yield split, label, renderer, renderer.view_pose(az + theta, el, sampling.radius)
                del renderer


def check_training_objects(object_set, objects) -> list:
    """The object names to train on (default: all, in file order); ValueError if bad."""
    names = list(objects) if objects is not None else list(object_set.names)
    for name in names:
        object_set.get(name)  # ValueError naming the unknown object (before counting them)
    if len(names) < 2:
        raise ValueError(f"need at least 2 objects to train a recognizer, got {names!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"objects must be distinct, got {names!r}")
    return names


def check_view_counts(n_train, n_calib, n_test, plot_azimuths, plot_elevations) -> None:
    """ValueError naming a view count < 1 or a negative plot grid."""
    for name, n in (("n_train", n_train), ("n_calib", n_calib), ("n_test", n_test)):
        if not (is_integer(n) and n >= 1):
            raise ValueError(f"{name} must be an int >= 1, got {n!r}")
    if plot_azimuths < 0 or plot_elevations < 0:
        raise ValueError(
            f"plot grid must be >= 0, got {plot_azimuths!r} x {plot_elevations!r}"
        )


def check_lighting(presets, what="lighting") -> tuple:
    """``presets`` as a tuple of distinct lighting presets; ValueError naming a bad one."""
    from av_drake.station.scenario import LIGHTING_PRESETS

    presets = tuple(presets)
    if not presets:
        raise ValueError(f"{what} needs at least one lighting preset")
    for p in presets:
        if p not in LIGHTING_PRESETS:
            raise ValueError(f"{what}: unknown lighting preset {p!r}; use {LIGHTING_PRESETS}")
    if len(set(presets)) != len(presets):
        raise ValueError(f"{what}: presets must be distinct, got {presets!r}")
    return presets


def training_metadata(object_set_path, names, sampling: ViewSampling, seed, n_train, n_calib, n_test,
                      lighting=("nominal",)) -> dict:
    """A trained model's metadata: the object set (path, hash), the objects, the view sampling.

    ``lighting``: the presets of the training and calibration views, recorded as the string
    ``"nominal"`` when it is the default (as in earlier versions), else as a list.
    """
    lighting = tuple(lighting)
    return {
        "object_set": str(object_set_path),
        "object_set_sha256": object_set_digest(object_set_path),
        "objects": list(names),
        "training": {
            "n_train": n_train,
            "n_calib": n_calib,
            "n_test": n_test,
            "seed": int(seed),
            "lighting": "nominal" if lighting == ("nominal",) else list(lighting),
            **{k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(sampling).items()},
        },
    }


def train_recognizer(
    object_set_path,
    out_dir,
    *,
    n_train: int = 80,
    n_calib: int = 40,
    n_test: int = 40,
    seed: int = 0,
    sampling: ViewSampling | None = None,
    params: BagOfFeaturesParams | None = None,
    objects: Sequence[str] | None = None,
    plot_azimuths: int = 24,
    plot_elevations: int = 4,
    progress: bool = True,
    lighting: Sequence[str] = ("nominal",),
    test_lighting: Sequence[str] = ("nominal",),
    noise_frames: int = 0,
    noise_views: int = 3,
    augment: Sequence[str] = (),
) -> TrainingReport:
    """Render views of an object set, train a recognizer, test it, save it and plot it.

    Parameters
    ----------
    object_set_path : path
        Object-set YAML (see :mod:`av_drake.station.objects`).
    out_dir : path
        Folder receiving the model, ``training_report.json`` and ``recognizability.png``.
    n_train, n_calib, n_test : int
        Views per object in the training, calibration and held-out test sets.
    seed : int
        Seeds the viewpoints, platform angles and the training itself (``params.seed``
        is replaced by it).
    sampling : ViewSampling, optional
    params : BagOfFeaturesParams, optional
        ``working_width`` defaults to ``sampling.width``, so the model can be applied to
        images of any resolution.
    objects : sequence of str, optional
        Train on these objects of the set only (default: all, in file order).
    plot_azimuths, plot_elevations : int
        Grid of the recognizability plot (views at the first platform angle); 0 skips
        the plot.
    progress : bool
        Show a progress bar on stderr.
    lighting : sequence of str
        Lighting presets (:data:`~av_drake.station.scenario.LIGHTING_PRESETS`) of the training
        and calibration views: each viewpoint is rendered under each (default nominal only,
        the views of earlier versions).  Combine with ``params.normalize``.
    test_lighting : sequence of str
        Presets of the held-out test views (the same viewpoints under each); with more than
        nominal the report's ``accuracy_by_lighting`` holds the accuracy per preset, and
        ``accuracy`` is that of the first preset.
    noise_frames, noise_views : int
        With ``noise_frames`` >= 2, estimate the f_g noise (:mod:`av_drake.recognition.fg_noise`)
        at the first ``noise_views`` held-out test viewpoints of each object (nominal light),
        ``noise_frames`` jittered renders each, and store it in the model's metadata
        (``fg_noise``); 0 (the default) estimates nothing and leaves the model as before.
    augment : sequence of str
        Names of :data:`~av_drake.perception.augment.AUGMENTATIONS`: each adds one augmented
        copy of every training and calibration view (seeded by ``seed``, the object's label,
        the split and the view's index); default none. The copies of a
        :data:`~av_drake.perception.augment.NEGATIVE_AUGMENTATIONS` one are labelled
        ``NO_CLASS``: negatives for every class.

    Returns
    -------
    TrainingReport
    """
    from tqdm.auto import tqdm

    start = time.perf_counter()
    check_view_counts(n_train, n_calib, n_test, plot_azimuths, plot_elevations)
    sampling = sampling or ViewSampling()
    params = params or BagOfFeaturesParams()
    params = dataclasses.replace(
        params,
        seed=int(seed),
        working_width=params.working_width if params.working_width is not None else sampling.width,
    )
    object_set_path = Path(object_set_path).resolve()
    object_set = load_object_set(object_set_path)
    names = check_training_objects(object_set, objects)

    lighting = check_lighting(lighting, "lighting")
    test_lighting = check_lighting(test_lighting, "test_lighting")
    if not (noise_frames == 0 or (int(noise_frames) >= 2 and int(noise_views) >= 1)):
        raise ValueError(f"noise_frames must be 0 (off) or >= 2 with noise_views >= 1, got "
                         f"{noise_frames!r}, {noise_views!r}")
    noise_frames_desc = {}  # (label, view index) -> list of per-frame descriptors
    n_grid = plot_azimuths * plot_elevations
    per_object = (n_train + n_calib) * len(lighting) + n_test * len(test_lighting) + n_grid
    augment = check_augment(augment)
    augmented = {}  # (split, label) -> index of the view last augmented
    describe = SiftDescriber(params)
    dtype = descriptor_dtype(params)  # exact for SIFT's integer entries (and the colour ones)
    views = {split: [] for split in (*_SPLITS, "grid")}
    bar = tqdm(total=per_object * len(names), desc="rendering views", unit="view", disable=not progress)
    for split, label, renderer, X_WC in training_views(
            object_set_path, names, sampling, seed, dict(zip(_SPLITS, (n_train, n_calib, n_test))),
            plot_grid(plot_azimuths, plot_elevations, sampling),
            lighting={"train": lighting, "calib": lighting, "test": test_lighting}):
        # SIFT descriptors are integers in [0, 255]: uint8 keeps them exactly (uint16 with colour).
        # A model dropping depth-edge keypoints sees each view's depth (an augmented copy: the view's).
        image, depth = renderer.render(X_WC), renderer.render_depth(X_WC) if describe.needs_depth else None
        views[split].append(_View(label, describe(image, depth=depth).astype(dtype), renderer.scenario.lighting))
        if augment and split in ("train", "calib"):
            index = augmented[split, label] = augmented.get((split, label), -1) + 1
            for k, name in enumerate(augment):
                rng = augmentation_rng(seed, label, _SPLITS.index(split), index, k)
                views[split].append(_View(NO_CLASS if name in NEGATIVE_AUGMENTATIONS else label,
                                          describe(AUGMENTATIONS[name](image, rng), depth=depth).astype(dtype),
                                          renderer.scenario.lighting))
        if noise_frames and split == "test" and renderer.scenario.lighting == "nominal":
            index = sum(1 for key in noise_frames_desc if key[0] == label)
            if index < noise_views:
                from av_drake.recognition.fg_noise import jittered_poses

                rng = np.random.default_rng([int(seed), label, index, 17])
                noise_frames_desc[(label, index)] = [
                    describe(renderer.render(X), depth=renderer.render_depth(X) if describe.needs_depth else None)
                    .astype(dtype) for X in jittered_poses(X_WC, noise_frames, rng)]
        bar.update(1)
    bar.close()

    metadata = training_metadata(object_set_path, names, sampling, seed, n_train, n_calib, n_test,
                                 lighting=lighting)
    metadata["training"].update({"augment": list(augment)} if augment else {})
    model = BagOfFeatures.fit_descriptors(
        [v.descriptors for v in views["train"]],
        [v.label for v in views["train"]],
        [v.descriptors for v in views["calib"]],
        [v.label for v in views["calib"]],
        names,
        params,
        metadata=metadata,
    )
    if noise_frames:
        from av_drake.recognition.fg_noise import fg_std_of_frames, noise_summary

        per_view = {name: [] for name in names}
        for (label, _), frames in sorted(noise_frames_desc.items()):
            scores = model.decision_function(np.stack([model.histogram(d) for d in frames]))
            per_view[names[label]].append(fg_std_of_frames(scores, model.probabilities(scores)))
        model.metadata["fg_noise"] = noise_summary(per_view, n_frames=noise_frames)
    out = Path(out_dir)
    model.save(out)

    by_light = {light: [v for v in views["test"] if v.lighting == light] for light in test_lighting}
    accuracy_by_lighting = None
    if test_lighting != ("nominal",):
        accuracy_by_lighting = {
            light: float(np.mean(np.argmax(_probabilities(model, vs), axis=1) == [v.label for v in vs]))
            for light, vs in by_light.items()}
    first = by_light[test_lighting[0]]
    return write_training_report(
        out, names, _probabilities(model, first), [v.label for v in first],
        _probabilities(model, views["grid"]) if n_grid else None, (plot_azimuths, plot_elevations), sampling,
        (n_train, n_calib, n_test), start, accuracy_by_lighting=accuracy_by_lighting)


def write_training_report(out, names, test_p, test_labels, grid_p, plot_shape, sampling: ViewSampling,
                          counts, start, accuracy_by_lighting=None) -> TrainingReport:
    """Score the held-out views, plot the grid, write ``training_report.json``.

    Parameters
    ----------
    out : the model folder.
    names : K class names.
    test_p : (N, K) probabilities of the test views; test_labels : (N,) their labels.
    grid_p : (K * E * A, K) probabilities of the plot grid's views in :func:`training_views`
        order, or None (no plot); plot_shape : (A, E).
    sampling : the ViewSampling (its elevation band labels the plot).
    counts : (n_train, n_calib, n_test) per object; start : ``time.perf_counter()`` at the start.
    accuracy_by_lighting : optional dict preset -> held-out accuracy (see :class:`TrainingReport`).
    """
    out = Path(out)
    k = len(names)
    y_test = np.asarray(test_labels)
    predicted = np.argmax(test_p, axis=1)
    confusion = np.zeros((k, k), int)
    np.add.at(confusion, (y_test, predicted), 1)
    per_class = {name: float(confusion[c, c] / confusion[c].sum()) for c, name in enumerate(names)}

    mean_correct = {}
    plot_path = None
    plot_azimuths, plot_elevations = plot_shape
    if grid_p is not None:
        # Rows of the grid in render order: label, then elevation, then azimuth.
        labels = np.repeat(np.arange(k), plot_azimuths * plot_elevations)
        correct = grid_p[np.arange(len(labels)), labels]
        correct = correct.reshape(k, plot_elevations, plot_azimuths)
        mean_correct = {name: float(correct[c].mean()) for c, name in enumerate(names)}
        plot_path = plot_recognizability(
            out / PLOT_FILE, names, correct, sampling.elevation_range_deg, per_class
        )

    n_train, n_calib, n_test = counts
    report = TrainingReport(
        model_dir=out,
        class_names=list(names),
        accuracy=float(np.mean(predicted == y_test)),
        per_class_accuracy=per_class,
        confusion=confusion,
        mean_correct_probability=mean_correct,
        n_train=n_train,
        n_calib=n_calib,
        n_test=n_test,
        plot_path=plot_path,
        seconds=time.perf_counter() - start,
        accuracy_by_lighting=accuracy_by_lighting,
    )
    (out / REPORT_FILE).write_text(json.dumps(report.to_json(), indent=2))
    return report


def _probabilities(model: BagOfFeatures, views: list) -> np.ndarray:
    """(N, K) probabilities of views."""
    hist = np.stack([model.histogram(v.descriptors) for v in views])
    return model.probabilities(model.decision_function(hist))


# The ``train-recognizer`` command line lives in training_cli.py (re-exported here).
from av_drake.recognition.training_cli import add_arguments, print_report, run  # noqa: E402,F401
