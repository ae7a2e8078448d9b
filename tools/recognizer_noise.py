"""How well and how steadily recognizer variants see an object set (a study tool).

Renders, once, the views the protocol's cached recognizer is trained on (``TrainingSize()``,
``TRAINING_LIGHTING`` for training and calibration, ``TEST_LIGHTING`` for the held-out views,
the protocol's camera and 0.35 m sphere; the same seeded viewpoints as
:func:`av_drake.recognition.training.training_views`) plus, at the first ``--paths`` held-out
nominal views of each object, a straight camera path of ``--steps`` views 2.9 mm apart (one
7 Hz loop sample at the protocol's 0.02 m/s) in a seeded random tangential direction. The
renders are kept (grey, npz per object) in ``--cache``, so later calls only train.

Then, for each variant (a set of ``BagOfFeaturesParams``, trained with the library's own
``BagOfFeatures.fit_descriptors``), prints:

* held-out accuracy under each test light, and the share of held-out views at which the
  correct class's probability reaches 95% (the protocol's success threshold);
* along the paths, the median over paths of the standard deviation of the sample-to-sample
  change of the correct class's probability and of f_g (the score of the path's most probable
  class): what the optimizers see of the recognizer's noise while the camera moves;
* ``f_g spread``: over each object's nominal held-out views, the standard deviation of its
  own class's score (median over objects): how much f_g changes between views;
* with ``--occluded N`` (default 24): the accuracy and the share of views >= 95% on N
  held-out views per object with the protocol's occluder (``OccluderParams(enabled=True)``),
  nominal light, camera near the home view (azimuth 140-220 deg, elevation 30-65 deg), each at
  a seeded platform angle (4 angles per object); rendered once into ``--cache`` too.

A variant may name ``augment`` (:data:`~av_drake.perception.augment.AUGMENTATIONS`): one
augmented copy of every training and calibration view per name, seeded as
:func:`~av_drake.recognition.training.train_recognizer` seeds them (the same draws; applied
to the grey image here and to the RGB render there, so the photometric copies differ slightly).

Example (the variants of docs/recognition_studies.md, "The recognizer's noise")::

    python tools/recognizer_noise.py --cache runs/recognizer_noise --out runs/recognizer_noise/table.json

``--objects FILE`` studies another set; ``--variants`` picks some of ``VARIANTS``.
Results are appended per variant to ``--out`` (JSON lines), so an interrupted study keeps
the variants it finished.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from av_drake.perception.bag_of_features import BagOfFeatures, BagOfFeaturesParams, SiftDescriber
from av_drake.recognition.model_cache import TEST_LIGHTING, TRAINING_ELEVATIONS_DEG, TRAINING_LIGHTING, TrainingSize
from av_drake.recognition.training import _SPLITS, ViewSampling, training_views
from av_drake.station.objects import load_object_set

STEP_M = 0.02 / 7.0  # camera travel per loop sample at the protocol's speed and rate
LOW = 0.002  # LOW_CONTRAST_THRESHOLD

#: Name -> BagOfFeaturesParams overrides; each adds one change to the one before.
VARIANTS = {
    "previous protocol (400 words, hard)": dict(contrast_threshold=LOW),
    "+ 1000 words, 1000 keypoints, soft_sqrt": dict(contrast_threshold=LOW, vocabulary_size=1000, max_features=1000,
                                                    encoding="soft_sqrt"),
    "+ 1 px blur": dict(contrast_threshold=LOW, vocabulary_size=1000, max_features=1000, encoding="soft_sqrt",
                        blur_sigma=1.0),
    "+ gamma x2 (the protocol's default)": dict(contrast_threshold=LOW, vocabulary_size=1000, max_features=1000,
                                                encoding="soft_sqrt", blur_sigma=1.0, gamma_scale=2.0),
}
_DEFAULT = VARIANTS["+ gamma x2 (the protocol's default)"]
#: Augmentation variants: each adds one to the protocol's default (not to one another).
VARIANTS.update({
    "default + photometric augmentation": dict(_DEFAULT, augment=("photometric",)),
    "default + random erasing": dict(_DEFAULT, augment=("erase",)),
})
OCCLUDED_ANGLES = 4  # platform angles per object of the occluded views


def render(object_set, cache: Path, n_paths: int, n_steps: int, radius: float = 0.35) -> list:
    """Per object (label order) a dict of grey images per split, their lights and the paths."""
    cache.mkdir(parents=True, exist_ok=True)
    names = list(load_object_set(object_set).names)
    size = TrainingSize()
    sampling = ViewSampling(radius=radius, elevation_range_deg=TRAINING_ELEVATIONS_DEG)
    step = STEP_M / radius
    files = [cache / f"{label:03d}_{name}_{n_paths}x{n_steps}.npz" for label, name in enumerate(names)]
    missing = [label for label, f in enumerate(files) if not f.is_file()]
    if missing:  # one pass over the seeded views (streams depend on the label index, not on the subset)
        gen = training_views(object_set, names, sampling, size.seed,
                             dict(zip(_SPLITS, (size.n_train, size.n_calib, size.n_test))), (np.zeros(0), np.zeros(0)),
                             lighting={"train": TRAINING_LIGHTING, "calib": TRAINING_LIGHTING, "test": TEST_LIGHTING})
        acc = {}  # label -> (views, lights, paths) being rendered
        for split, label, r, X in gen:
            if label > missing[-1]:
                break
            if label not in missing:
                continue
            views, lights, paths = acc.setdefault(label, ({s: [] for s in _SPLITS}, {s: [] for s in _SPLITS}, []))
            views[split].append(cv2.cvtColor(r.render(X), cv2.COLOR_RGBA2GRAY))
            lights[split].append(r.scenario.lighting)
            if split == "test" and r.scenario.lighting == "nominal" and len(paths) < n_paths:
                rng = np.random.default_rng([label, len(paths), 99])
                p = X.translation() - r.object_center
                rad = np.linalg.norm(p)
                az, el = np.arctan2(p[1], p[0]), np.arcsin(p[2] / rad)
                phi = rng.uniform(0.0, 2.0 * np.pi)
                paths.append(np.stack([cv2.cvtColor(r.render(r.view_pose(
                    az + k * step * np.cos(phi) / max(np.cos(el), 0.2), el + k * step * np.sin(phi), rad)),
                    cv2.COLOR_RGBA2GRAY) for k in range(n_steps)]))
            for done in [lab for lab in acc if lab < label]:  # the generator has moved past these
                _save(files[done], *acc.pop(done))
                print(f"rendered {names[done]}", file=sys.stderr, flush=True)
        for done in list(acc):
            _save(files[done], *acc.pop(done))
            print(f"rendered {names[done]}", file=sys.stderr, flush=True)
    out = [dict(np.load(f)) for f in files]
    return names, out


def render_occluded(object_set, cache: Path, n: int, radius: float = 0.35) -> list:
    """Per object (label order) ``n`` grey held-out views with the protocol's occluder."""
    from av_drake.station import OccluderParams
    from av_drake.station.views import ViewRenderer

    names = list(load_object_set(object_set).names)
    out = []
    for label, name in enumerate(names):
        f = cache / f"{label:03d}_{name}_occluded{n}.npz"
        if not f.is_file():
            rng = np.random.default_rng([label, 555])
            images = []
            for k in range(OCCLUDED_ANGLES):
                r = ViewRenderer(object_set=object_set, object_name=name, platform_angle_deg=float(rng.uniform(0, 360)),
                                 lighting="nominal", occluder=OccluderParams(enabled=True))
                for _ in range(n // OCCLUDED_ANGLES + (k < n % OCCLUDED_ANGLES)):
                    az, el = np.deg2rad(180.0 + rng.uniform(-40.0, 40.0)), np.deg2rad(rng.uniform(30.0, 65.0))
                    images.append(cv2.cvtColor(r.render(r.view_pose(az, el, radius)), cv2.COLOR_RGBA2GRAY))
            tmp = f.with_suffix(".tmp.npz")
            np.savez_compressed(tmp, occluded=np.stack(images))
            tmp.replace(f)
        out.append(np.load(f)["occluded"])
    return out


def _augmented(data, params, names_: tuple) -> dict:
    """SIFT descriptors of the augmented copies of the training and calibration views (seeded
    as train_recognizer seeds them: ``augmentation_rng``)."""
    from av_drake.perception.augment import AUGMENTATIONS, augmentation_rng

    describe = SiftDescriber(params)
    out = {"train": [], "calib": []}
    for split in out:
        for label, z in enumerate(data):
            for index, g in enumerate(z[split]):
                for k, name in enumerate(names_):
                    rng = augmentation_rng(TrainingSize().seed, label, _SPLITS.index(split), index, k)
                    out[split].append((label, describe(_grey_to_rgb(AUGMENTATIONS[name](g, rng)))))
    return out


def _save(f: Path, views, lights, paths) -> None:
    """One object's renders, written atomically (an interrupted study keeps finished objects)."""
    tmp = f.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **{s: np.stack(views[s]) for s in _SPLITS},
                        **{s + "_light": np.array(lights[s]) for s in _SPLITS}, paths=np.stack(paths))
    tmp.replace(f)


def _grey_to_rgb(g):
    return cv2.cvtColor(g, cv2.COLOR_GRAY2RGB)


_DESCRIPTORS = {}  # SIFT settings -> (descriptors per split, per path)


def _described(data, params):
    """SIFT descriptors of every view and path frame, computed once per SIFT setting."""
    key = (params.contrast_threshold, params.max_features, params.blur_sigma, params.normalize,
           params.image_scale, params.working_width)
    if key not in _DESCRIPTORS:
        describe = SiftDescriber(params)
        desc = {s: [describe(_grey_to_rgb(g)) for z in data for g in z[s]] for s in _SPLITS}
        paths = [[describe(_grey_to_rgb(g)) for g in path] for z in data for path in z["paths"]]
        _DESCRIPTORS.clear()
        _DESCRIPTORS[key] = desc, paths
    return _DESCRIPTORS[key]


def study(names, data, overrides: dict, seed: int = 0, occluded=None) -> dict:
    """Train one variant on the rendered views and measure it (see the module notes)."""
    overrides = dict(overrides)
    augment = tuple(overrides.pop("augment", ()))
    params = BagOfFeaturesParams(seed=seed, working_width=320, **overrides)
    desc, path_desc = _described(data, params)
    labels = {s: [lab for lab, z in enumerate(data) for _ in z[s]] for s in _SPLITS}
    lights = {s: [str(v) for z in data for v in z[s + "_light"]] for s in _SPLITS}
    fit = {s: (list(desc[s]), list(labels[s])) for s in ("train", "calib")}
    if augment:
        for s, pairs in _augmented(data, params, augment).items():
            fit[s][0].extend(d for _, d in pairs)
            fit[s][1].extend(lab for lab, _ in pairs)
    model = BagOfFeatures.fit_descriptors(*fit["train"], *fit["calib"], names, params)
    scores = model.decision_function(np.stack([model.histogram(d) for d in desc["test"]]))
    p = model.probabilities(scores)
    y, light = np.array(labels["test"]), np.array(lights["test"])
    p_true = p[np.arange(len(y)), y]
    res = {"accuracy": {}, "reach_95": {}}
    for L in TEST_LIGHTING:
        m = light == L
        res["accuracy"][L] = float(np.mean(p[m].argmax(1) == y[m]))
        res["reach_95"][L] = float(np.mean(p_true[m] >= 0.95))
    dp, dfg = [], []
    path_labels = [lab for lab, z in enumerate(data) for _ in z["paths"]]
    for lab, frames in zip(path_labels, path_desc):
        s = model.decision_function(np.stack([model.histogram(d) for d in frames]))
        pp = model.probabilities(s)
        dp.append(np.std(np.diff(pp[:, lab])))
        dfg.append(np.std(np.diff(s[:, int(pp.mean(0).argmax())])))
    nominal = light == "nominal"
    spread = [np.std(scores[nominal & (y == c), c]) for c in range(len(names))]
    res.update(path_dp_std=float(np.median(dp)), path_dfg_std=float(np.median(dfg)),
               fg_spread=float(np.median(spread)), params={k: v for k, v in dc.asdict(params).items()},
               augment=list(augment))
    if occluded is not None:
        describe = SiftDescriber(params)
        y_occ = np.array([lab for lab, imgs in enumerate(occluded) for _ in imgs])
        s_occ = model.decision_function(np.stack([model.histogram(describe(_grey_to_rgb(g)))
                                                  for imgs in occluded for g in imgs]))
        p_occ = model.probabilities(s_occ)
        res["accuracy"]["occluded"] = float(np.mean(p_occ.argmax(1) == y_occ))
        res["reach_95"]["occluded"] = float(np.mean(p_occ[np.arange(len(y_occ)), y_occ] >= 0.95))
    return res


def main(argv=None) -> int:
    from av_drake.paths import builtin_object_set

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", type=Path, default=None, help="object-set YAML (default: the built-in set)")
    ap.add_argument("--cache", type=Path, required=True, help="folder for the rendered views")
    ap.add_argument("--out", type=Path, required=True, help="JSON-lines file the results are appended to")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), metavar="NAME", help="names of VARIANTS")
    ap.add_argument("--paths", type=int, default=6, help="camera paths per object")
    ap.add_argument("--steps", type=int, default=10, help="views per path")
    ap.add_argument("--occluded", type=int, default=24, help="occluded held-out views per object (0: none)")
    args = ap.parse_args(argv)
    for v in args.variants:
        if v not in VARIANTS:
            raise SystemExit(f"unknown variant {v!r}; choose from {list(VARIANTS)}")
    if args.paths < 1 or args.steps < 3 or args.occluded < 0:
        raise SystemExit(f"need --paths >= 1, --steps >= 3 and --occluded >= 0, got {args.paths}, {args.steps}, "
                         f"{args.occluded}")
    objects = (args.objects or builtin_object_set()).resolve()
    names, data = render(objects, args.cache, args.paths, args.steps)
    occluded = render_occluded(objects, args.cache, args.occluded) if args.occluded else None
    lights = [*TEST_LIGHTING, *(["occluded"] if occluded else [])]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    print(f"| variant | accuracy {' / '.join(lights)} | p(correct) >= 95%: {' / '.join(lights)} "
          "| path: std of p(correct) change | path: std of f_g change | f_g spread over views |")
    print("|---|---|---|---:|---:|---:|")
    for v in args.variants:
        t = time.perf_counter()
        r = study(names, data, VARIANTS[v], occluded=occluded)
        r.update(variant=v, objects=str(objects), seconds=round(time.perf_counter() - t, 1))
        with open(args.out, "a") as f:
            f.write(json.dumps(r) + "\n")
        a, q = r["accuracy"], r["reach_95"]
        print(f"| {v} | {' / '.join(f'{a[L]:.3f}' for L in lights)} | "
              f"{' / '.join(f'{q[L]:.3f}' for L in lights)} | {r['path_dp_std']:.3f} | "
              f"{r['path_dfg_std']:.3f} | {r['fg_spread']:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
