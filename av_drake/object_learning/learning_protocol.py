"""The classification experiment of Sec. 5.2 (Table 1, Figs. 4 and 6): learning objects by manipulation.

For every object of a set two scans are made, each a batch job (:func:`learning_job`, one
JSON line in ``results.jsonl`` and the snapshots' features in ``scans/<object>_<split>.npz``):

* ``train``: grasp seed ``seed``, one scan per training light (``TRAIN_LIGHTING``, default
  ``nominal`` and ``low``; never the test light), ``train_views`` snapshots each (the
  paper's 1456 / 14 = 104 per object from one light);
* ``test``: another grasp (seed ``seed + 1``: another in-hand pose) under another lighting
  (``overhead``), ``test_views`` snapshots (the paper's 7728 / 14 = 552).

Each scan learns its own background and hand models (:mod:`~av_drake.object_learning.learning`).
Then two Gabor-jet SVMs are trained: one on the views segmented with Drake's label image
(the stand-in for the paper's views "detected by colour" with known colour textures) and one
on the views segmented by manipulation (the EM segmenter), each tested on its own kind of
test view.  A test view where the segmenter found no object gives no snapshot; their number
is reported beside the table.  Outputs::

    hand_eye.json   the calibration all scans use (the camera does not move)
    results.jsonl   one line per scan;   scans/*.npz   features, IoU, Fig. 4/6 images
    table.md        Table 1 with Wilson intervals, beside the paper's rates
    results.json    {"rows": {"label_image": {...}, "em": {...}}, "segmentation_iou": {...}, ...}
    fig4_segmentation.png, fig6_snapshots.png
"""

from __future__ import annotations

import dataclasses as dc
import functools
import json
import time
import zipfile
from pathlib import Path

import numpy as np

from av_drake.batch.runner import run_batch
from av_drake.batch.stats import wilson_interval
from av_drake.experiment_common import check_folder_object_set
from av_drake.object_learning.learning_report import PAPER_ROWS, ROWS, format_table, plot_fig4, plot_fig6  # noqa: F401
from av_drake.object_learning.shared_views import shared_view_share, shows_only_shared  # noqa: F401 (re-exported)
from av_drake.perception.model_files import sha256_of
from av_drake.station.objects import load_object_set, object_set_digest
from av_drake.station.scenario import CameraParams, Scenario

#: The background model takes a missing disparity as evidence: the other processes give none with
#: this probability (``BackgroundParams``, notes of ``background_model.py``; None: eq. 10 alone, the
#: paper). A modelling value set before it was measured, not fitted: a textureless face before the
#: textured wall gives no disparity where the wall had one.
INVALID_DISPARITY_RATE = 0.3
#: The background model's smoothing (the hand model takes it too), ``blur_sigma`` 1 px (the library's
#: 2 px is for noisy cameras; renders have none), and brightness option ``value_std`` 0.05 (not in
#: eq. 9; None: hue and saturation only). The protocol with them (docs/object_learning_studies.md,
#: 4599516): IoU 0.852 / 0.869 / 0.863 (built-in, distinct, unseen); 2 px, no brightness: 0.828 / 0.845 / 0.841.
BLUR_SIGMA = 1.0
VALUE_STD = 0.05
SPLITS = {"train": {"lighting": "nominal", "seed_offset": 0}, "test": {"lighting": "overhead", "seed_offset": 1}}
#: The training scans' default lights (never the test light, ``overhead``): the nominal
#: light and ``low`` (a darker camera light, a weak fill).  Measured on four objects of the
#: distinct set (docs/object_learning_studies.md): nominal + low beat nominal alone and nominal +
#: low + grazing (under the grazing light the EM segmentation fails on most views).
TRAIN_LIGHTING = ("nominal", "low")
#: Candidate weights of the colour block (:mod:`~av_drake.perception.gabor_jets`; 0: the
#: paper's grey jets alone).  With ``colour_weight=None`` (the default) the protocol picks one
#: on the training data alone: trained on the first training light's scans, validated on the
#: views of the other training lights (never the test scans); ties go to the smaller weight.
COLOUR_WEIGHTS = (0.0, 0.25, 0.5, 1.0)


def learning_scenario(object_set: str, name: str, *, seed: int, lighting: str, width: int, height: int,
                      rate_hz: float) -> Scenario:
    return Scenario(robot="iiwa", object_set=object_set, object=name, seed=seed, lighting=lighting,
                    backdrop=True, camera=CameraParams(width=width, height=height, rate_hz=rate_hz))


#: Job keys that say where an input lies, not what it is (``run_batch``'s ``relocatable``): a
#: folder's scans resume from another clone, whose object set has another path.
RELOCATABLE_KEYS = ("object_set",)


def learning_job(params: dict, scans_dir) -> dict:
    """One scan (a batch job): learn the models, scan, save the snapshots into ``scans_dir``; the
    results line.  (The folder is not a job parameter: a moved run folder resumes.)"""
    from pydrake.math import RigidTransform

    from av_drake.object_learning.learning import LearningParams, learn_scan
    from av_drake.perception.gabor_jets import GaborParams

    p = params
    scenario = learning_scenario(p["object_set"], p["object"], seed=p["seed"], lighting=p["lighting"],
                                 width=p["width"], height=p["height"], rate_hz=p["rate_hz"])
    X_WC = RigidTransform(np.asarray(p["X_WC"], float))
    scans = Path(scans_dir)
    from av_drake.perception.background_model import BackgroundParams

    lp = LearningParams(disparity=p["disparity"], gabor=GaborParams(mask_object=bool(p.get("mask_object", False))),
                        keep_windows=bool(p.get("keep_windows", False)),
                        background=BackgroundParams(invalid_disparity_rate=p.get("invalid_disparity_rate"),
                                                    blur_sigma=float(p.get("blur_sigma", 2.0)),
                                                    value_std=p.get("value_std")))
    stem = scan_stem(p["object"], p["split"], p["lighting"])
    snaps = learn_scan(scenario, X_WC, num_views=p["views"], scan_sec=p["scan_sec"], params=lp,
                       work_dir=scans / stem, augment=p["split"] == "train",
                       view_phase=float(p.get("view_phase", 0.0)))
    path = snaps.save(scans / f"{stem}.npz")
    # The set's content beside its path (a result, not a job key): a folder holds the scans of
    # one object set (check_folder_object_set), found again from another clone (RELOCATABLE_KEYS).
    return dict(snaps.summary, features_file=str(path.name), features_sha256=sha256_of(path),
                object_set_sha256=object_set_digest(p["object_set"]))


def _scan_file_present(scans_dir: Path, line: dict) -> bool:
    """A finished scan is done only while its features file holds what its line recorded (a scan of
    other settings into the folder rewrites it; lines without ``features_sha256`` need the file)."""
    name = line.get("features_file")
    if not (isinstance(name, str) and (scans_dir / name).is_file()):
        return False
    return line.get("features_sha256") in (None, sha256_of(scans_dir / name))


def scan_stem(name: str, split: str, lighting: str) -> str:
    """File stem of a scan: ``<object>_test``, ``<object>_train`` (nominal light) or
    ``<object>_train_<lighting>`` (a further training light)."""
    return f"{name}_{split}" if split == "test" or lighting == "nominal" else f"{name}_{split}_{lighting}"


def learning_jobs(object_set, names, *, seed, train_views, test_views, X_WC, width, height, rate_hz,
                  disparity, scan_sec, test_lighting="overhead", mask_object=False,
                  train_lighting=TRAIN_LIGHTING, keep_windows=False,
                  invalid_disparity_rate=INVALID_DISPARITY_RATE, blur_sigma=BLUR_SIGMA,
                  value_std=VALUE_STD) -> list:
    """One job per object and split, and per training light.

    With L training lights the object has L training scans of ``train_views`` views each
    (L x ``train_views`` training views), the l-th scan's views shifted by ``l / L`` of their
    spacing (``view_phase``), so the lights' views lie between each other's.  (The first
    light's scan is then the job of a one-light protocol: a run folder of nominal training
    scans resumes with further lights added.)  ``mask_object``,
    ``keep_windows``, ``invalid_disparity_rate`` (the background model's, see
    :class:`~av_drake.perception.background_model.BackgroundParams`; default
    ``INVALID_DISPARITY_RATE``, None for eq. 10 alone) and ``view_phase``
    enter a job only when on / set / non-zero (so the jobs of one nominal training light
    without the missing-disparity evidence, hence their run ids, are those of earlier versions)."""
    lights = tuple(train_lighting)
    jobs = []
    for name in names:
        for split, s in SPLITS.items():
            for k, lighting in enumerate(lights if split == "train" else (test_lighting,)):
                views = test_views if split == "test" else train_views
                jobs.append({"object_set": str(object_set), "object": name, "split": split,
                             "seed": seed + s["seed_offset"], "lighting": lighting, "views": views, "X_WC": X_WC,
                             "width": width, "height": height, "rate_hz": rate_hz,
                             "disparity": disparity, "scan_sec": scan_sec})
                if split == "train" and k > 0:
                    jobs[-1]["view_phase"] = k / len(lights)
                if mask_object:
                    jobs[-1]["mask_object"] = True
                if keep_windows:
                    jobs[-1]["keep_windows"] = True
                if invalid_disparity_rate is not None:
                    jobs[-1]["invalid_disparity_rate"] = float(invalid_disparity_rate)
                if blur_sigma != 2.0:
                    jobs[-1]["blur_sigma"] = float(blur_sigma)
                if value_std is not None:
                    jobs[-1]["value_std"] = float(value_std)
    return jobs


def check_lightings(train_lighting, test_lighting) -> tuple:
    """The training lights as a tuple; ValueError for an unknown, repeated or the test light."""
    from av_drake.station.scenario import LIGHTING_PRESETS

    lights = tuple(train_lighting)
    for name, values in (("test lighting", (test_lighting,)), ("training lighting", lights)):
        bad = [v for v in values if v not in LIGHTING_PRESETS]
        if bad:
            raise ValueError(f"{name} {bad} not one of {LIGHTING_PRESETS}")
    if not lights or len(set(lights)) != len(lights):
        raise ValueError(f"training lighting must name distinct presets, got {list(lights)}")
    if test_lighting in lights:
        raise ValueError(f"the test lighting {test_lighting!r} must not be a training lighting {list(lights)}")
    return lights


def check_view_counts(train_views, test_views, scan_sec, rate_hz, *, names=("train_views", "test_views"),
                      span="scan time x rate") -> None:
    """ValueError naming the view count (``names``: how to call the two, e.g. their flags) that is
    not in [4, the frames of a scan]: ``scan_sec`` x ``rate_hz`` (``span`` says so)."""
    frames = int(round(scan_sec * rate_hz))
    given = f"{scan_sec:g} s x {rate_hz:g} Hz"
    if frames < 4:
        raise ValueError(f"a scan of {span} = {given} = {frames} frames is too short: the view counts need at "
                         "least 4 frames; make the scan longer or the rate higher")
    for what, v in zip(names, (train_views, test_views)):
        if not 4 <= v <= frames:
            raise ValueError(f"{what} must be in [4, {span} = {given} = {frames}], got {v}")


def _hand_eye(out: Path, scenario: Scenario, seed: int):
    from av_drake.object_learning.hand_eye import calibrate_hand_eye_empty, load_hand_eye

    path = out / "hand_eye.json"
    if path.is_file():
        return load_hand_eye(path)
    result = calibrate_hand_eye_empty(scenario, out / "hand_eye_empty_hand", seed=seed)
    result.write(path)
    return result.pose()


def run_learning_protocol(out_dir, *, object_set=None, only=None, seed=0, train_views=104, test_views=552,
                          width=320, height=240, rate_hz=10.0, disparity="sgbm", scan_sec=60.0,
                          test_lighting="overhead", mask_object=False, train_lighting=TRAIN_LIGHTING,
                          keep_windows=False, invalid_disparity_rate=INVALID_DISPARITY_RATE, colour_weight=None,
                          blur_sigma=BLUR_SIGMA, value_std=VALUE_STD,
                          progress=True, **batch) -> dict:
    """Run (or resume) the protocol into ``out_dir``; write the table, results and figures; return results.

    ``train_lighting``: the lighting presets of the training scans (one scan of
    ``train_views`` views each, see :func:`learning_jobs`); never the test lighting.  ``keep_windows``: the scans also keep their warped windows (diagnostics).

    ``colour_weight``: see :func:`evaluate` (None: selected on the training lights).

    ``mask_object``: the snapshots' windows keep only the segmented object's pixels
    (:class:`~av_drake.perception.gabor_jets.GaborParams`; off: the paper's window, every
    pixel inside the ellipse, the hand and the backdrop too); the classifiers keep the setting.
    """
    from av_drake.paths import builtin_object_set

    start = time.perf_counter()
    train_lighting = check_lightings(train_lighting, test_lighting)
    object_set = Path(object_set).resolve() if object_set else builtin_object_set()
    names = [s.name for s in load_object_set(object_set)]
    if only:
        unknown = sorted(set(only) - set(names))
        if unknown:
            raise ValueError(f"--only: {unknown} not in the object set {object_set} ({', '.join(names)})")
        names = [n for n in names if n in set(only)]
    if len(names) < 2:
        raise ValueError(f"the classifier needs at least 2 objects, got {names}")
    from av_drake.perception.background_model import BackgroundParams

    BackgroundParams(blur_sigma=blur_sigma, value_std=value_std, invalid_disparity_rate=invalid_disparity_rate)  # checks
    check_view_counts(train_views, test_views, scan_sec, rate_hz)
    out = Path(out_dir)
    check_folder_object_set(out, object_set)
    (out / "scans").mkdir(parents=True, exist_ok=True)
    base = learning_scenario(str(object_set), names[0], seed=seed, lighting="nominal", width=width, height=height,
                             rate_hz=rate_hz)
    X_WC = _hand_eye(out, base, seed)
    jobs = learning_jobs(object_set, names, seed=seed, train_views=train_views, test_views=test_views,
                         X_WC=X_WC.GetAsMatrix4().tolist(), width=width,
                         height=height, rate_hz=rate_hz, disparity=disparity, scan_sec=scan_sec,
                         test_lighting=test_lighting, mask_object=mask_object,
                         train_lighting=train_lighting, keep_windows=keep_windows,
                         invalid_disparity_rate=invalid_disparity_rate, blur_sigma=blur_sigma,
                         value_std=value_std)
    job = functools.partial(learning_job, scans_dir=str((out / "scans").resolve()))
    lines = run_batch(job, jobs, out / "results.jsonl", progress=progress, relocatable=RELOCATABLE_KEYS,
                      still_valid=functools.partial(_scan_file_present, out / "scans"), **batch)
    failed = [ln["run_id"] for ln in lines if ln.get("error")]
    if failed:
        raise RuntimeError(f"{len(failed)} scan(s) failed: {failed}; see {out / 'results.jsonl'} and rerun to retry")
    results = evaluate(out, names, object_set, seed=seed, mask_object=mask_object, train_lighting=train_lighting,
                       colour_weight=colour_weight)
    results["test_lighting"] = test_lighting
    results["train_lighting"] = list(train_lighting)
    results["wall_time_sec"] = time.perf_counter() - start
    results["scan_wall_sec"] = float(sum(ln.get("wall_time_s", 0.0) for ln in lines))
    (out / "results.json").write_text(json.dumps(results, indent=2))
    (out / "table.md").write_text(format_table(results))
    first = [out / "scans" / f"{scan_stem(n, 'train', train_lighting[0])}.npz" for n in names]
    plot_fig4(out / "fig4_segmentation.png", first[0])
    plot_fig6(out / "fig6_snapshots.png", first, names)
    return results


_MERGED = ("em_features", "em_valid", "label_features", "label_valid", "em_features_aug", "label_features_aug",
           "iou", "view_dirs", "em_ellipse", "label_ellipse", "view_iou", "em_colour", "label_colour")


def load_split(out: Path, name: str, split: str, lightings) -> dict:
    """One object's scans of a split (the training lights' scans concatenated, view by view)."""
    parts = [_load(out, name, split, lighting) for lighting in lightings]
    if len(parts) == 1:
        return parts[0]
    keys = [k for k in _MERGED if all(k in p for p in parts)]
    return {k: np.concatenate([p[k] for p in parts]) for k in keys}


def _load(out: Path, name: str, split: str, lighting: str = "nominal") -> dict:
    path = out / "scans" / f"{scan_stem(name, split, lighting)}.npz"
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files if not k.startswith("stage_")}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise ValueError(f"scan file {path} is missing or corrupt ({type(err).__name__}: {err}); delete the folder {out} "
                         f"(or that scan's line in results.jsonl) and rerun") from None
    missing = {"em_features", "em_valid", "label_features", "label_valid", "iou", "view_dirs"} - set(data)
    if missing:
        raise ValueError(f"scan file {path} lacks {sorted(missing)}: not a scan of this protocol")
    return data


def has_colour(d: dict) -> bool:
    return "em_colour" in d and "label_colour" in d


def with_colour(d: dict, weight: float) -> dict:
    """A scan's data with the weighted colour block appended to its features (and to their
    turned copies: a histogram does not turn); unchanged for ``weight`` 0."""
    from av_drake.perception.gabor_jets import GaborJets, GaborParams, weighted_colour

    if weight <= 0.0:
        return d
    if not has_colour(d):
        raise ValueError("the scans hold no colour blocks (made before the colour option): rerun them into a "
                         "new folder, or use colour_weight 0")
    p = GaborParams(colour_weight=weight)
    g = GaborJets(dc.replace(p, colour_weight=0.0)).num_points
    out = dict(d)
    for key in ("em", "label"):
        c = weighted_colour(d[f"{key}_colour"].astype(np.float32), p, g)
        out[f"{key}_features"] = np.concatenate([d[f"{key}_features"].astype(np.float32), c], axis=1)
        aug = d.get(f"{key}_features_aug")
        if aug is not None and aug.ndim == 3 and aug.shape[1] > 0:
            out[f"{key}_features_aug"] = np.concatenate(
                [aug.astype(np.float32), np.repeat(c[:, None, :], aug.shape[1], axis=1)], axis=2)
    return out


def select_colour_weight(out: Path, names, *, seed: int, train_lighting, candidates=COLOUR_WEIGHTS) -> dict:
    """The colour weight from the training scans alone (see :data:`COLOUR_WEIGHTS`): the EM
    row's classifier trained on the first light's scans, rated on the other lights' views."""
    from av_drake.perception.gabor_jets import GaborParams
    from av_drake.perception.gabor_recognizer import GaborJetClassifier, SvmParams

    lights = tuple(train_lighting)
    fit = {n: _load(out, n, "train", lights[0]) for n in names}
    val = {n: load_split(out, n, "train", lights[1:]) for n in names}
    if not all(has_colour(fit[n]) and has_colour(val[n]) for n in names):
        raise ValueError("the scans hold no colour blocks (made before the colour option): rerun them into a new "
                         "folder, or set the colour weight (0: the paper's jets)")
    rates = {}
    for w in candidates:
        x, y, xv, yv = [], [], [], []
        for i, n in enumerate(names):
            f, v = with_colour(fit[n], w), with_colour(val[n], w)
            x.append(_training_rows(f, "em", np.flatnonzero(f["em_valid"])))
            y.append(np.full(len(x[-1]), i))
            xv.append(v["em_features"][v["em_valid"]].astype(np.float32))
            yv.append(np.full(len(xv[-1]), i))
        model = GaborJetClassifier.fit(np.concatenate(x), np.concatenate(y), names, svm=SvmParams(seed=seed),
                                       gabor=GaborParams(colour_weight=w))
        pred = np.argmax(model.decision_function(np.concatenate(xv)), axis=1)
        rates[float(w)] = float(100.0 * np.mean(pred == np.concatenate(yv)))
    best = max(rates.values())
    chosen = min(w for w, r in rates.items() if r == best)
    return {"value": chosen, "selected_by": f"trained on `{lights[0]}`, validated on "
                                            f"{', '.join(f'`{x}`' for x in lights[1:])} (training scans only)",
            "validation_rates": {str(w): r for w, r in rates.items()}}


def evaluate(out: Path, names, object_set, *, seed: int, mask_object: bool = False,
             train_lighting=("nominal",), colour_weight: float | None = 0.0) -> dict:
    """Train one classifier per segmentation on the train scans, test on the test scans.

    ``colour_weight``: the colour block's weight (0: the paper's grey jets), or None to select
    it on the training lights (:func:`select_colour_weight`; 0 with a single training light).
    With a weight above 0 the rows of the grey jets alone are reported too (``rows_jets_only``).
    """
    colour = None
    if colour_weight is None:
        if len(tuple(train_lighting)) >= 2:
            colour = select_colour_weight(out, names, seed=seed, train_lighting=train_lighting)
            colour_weight = colour["value"]
        else:  # nothing to validate a weight on: the paper's grey jets, and the table says why
            colour = {"value": 0.0, "selected_by": "one training light: no light to select a weight on, the "
                                                   "grey jets alone (give --colour-weight W, or two training lights)"}
            colour_weight = 0.0
    if not (np.isfinite(colour_weight) and colour_weight >= 0.0):
        raise ValueError(f"colour_weight must be >= 0 or None, got {colour_weight!r}")
    result = _evaluate_features(out, names, object_set, seed=seed, mask_object=mask_object,
                                train_lighting=train_lighting, colour_weight=float(colour_weight), save=True)
    result["colour_weight"] = colour or {"value": float(colour_weight), "selected_by": "given"}
    if colour_weight > 0.0:
        grey = _evaluate_features(out, names, object_set, seed=seed, mask_object=mask_object,
                                  train_lighting=train_lighting, colour_weight=0.0, save=False)
        result["rows_jets_only"] = grey["rows"]
        result["per_object_rate_jets_only"] = grey["per_object_rate"]
    return result


def _evaluate_features(out: Path, names, object_set, *, seed: int, mask_object: bool, train_lighting,
                       colour_weight: float, save: bool) -> dict:
    from av_drake.perception.gabor_jets import GaborParams
    from av_drake.perception.gabor_recognizer import GaborJetClassifier, SvmParams

    data = {(n, s): with_colour(load_split(out, n, s, train_lighting if s == "train" else ("nominal",)),
                                colour_weight)
            for n in names for s in SPLITS}
    rows, per_object = {}, {n: {} for n in names}
    hits = {}  # row -> per test view (all objects in order): 1 correct, 0 wrong, nan no snapshot
    for row in ROWS:
        key = "label" if row == "label_image" else "em"
        x, y = [], []
        for i, n in enumerate(names):
            d = data[(n, "train")]
            x.append(_training_rows(d, key, np.flatnonzero(d[f"{key}_valid"])))
            y.append(np.full(len(x[-1]), i))
        model = GaborJetClassifier.fit(np.concatenate(x), np.concatenate(y), names, svm=SvmParams(seed=seed),
                                       gabor=GaborParams(mask_object=mask_object, colour_weight=colour_weight))
        if save:
            model.save(out / f"classifier_{row}")
        correct = errors = missing = 0
        hits[row] = []
        for i, n in enumerate(names):
            d = data[(n, "test")]
            ok = d[f"{key}_valid"]
            missing += int((~ok).sum())
            h = np.full(len(ok), np.nan)
            hits[row].append(h)
            if ok.any():
                pred = np.argmax(model.decision_function(d[f"{key}_features"][ok].astype(np.float32)), axis=1)
                h[ok] = pred == i
                c = int((pred == i).sum())
                per_object[n][row] = c / int(ok.sum())
                correct, errors = correct + c, errors + int(ok.sum()) - c
        n_all = correct + errors
        lo, hi = wilson_interval(correct, n_all) if n_all else (None, None)
        rows[row] = {"correct": correct, "errors": errors, "rate": 100.0 * correct / n_all if n_all else None,
                     "ci95": [100.0 * lo, 100.0 * hi] if n_all else None, "no_snapshot": missing,
                     "within_scan_rate": _within_scan_rate(data, names, key, seed, colour_weight)}
    iou = {n: float(np.mean(np.concatenate([data[(n, s)]["iou"] for s in SPLITS]))) for n in names}
    gaps = []
    for n in names:
        tr, te = data[(n, "train")]["view_dirs"], data[(n, "test")]["view_dirs"]
        if len(tr) and len(te):
            gaps.append(np.degrees(np.arccos(np.clip(te @ tr.T, -1.0, 1.0).max(axis=1))))
        else:
            gaps.append(np.full(len(te), np.nan))
    gaps = np.concatenate(gaps) if gaps else np.zeros(0)
    shared = shared_view_share(object_set, names, data)
    by_view = _rates_by_view({r: np.concatenate(h) for r, h in hits.items()}, gaps, shared)
    if shared:
        shared.pop("flags")
    gaps = gaps[np.isfinite(gaps)]
    return {"object_set": str(object_set), "objects": list(names), "rows": rows, "segmentation_iou": iou,
            "per_object_rate": per_object, "shared_only_views": shared, "rate_by_view": by_view,
            "test_view_gap_deg": {"median": float(np.median(gaps)), "share_over_20": float(np.mean(gaps > 20.0)),
                                  "share_over_40": float(np.mean(gaps > 40.0))} if gaps.size else None,
            "views": {s: {n: int(len(data[(n, s)]["em_valid"])) for n in names} for s in SPLITS}}


def _rates_by_view(hits: dict, gaps, shared) -> dict:
    """Diagnostic: each row's rate (%) on the test views by the angle to the nearest training
    view (object frame) and by whether a face unique to the object is seen."""
    groups = {"gap <= 10 deg": gaps <= 10.0, "gap 10-20 deg": (gaps > 10.0) & (gaps <= 20.0),
              "gap > 20 deg": gaps > 20.0}
    if shared and shared.get("flags") is not None and len(shared["flags"]) == len(gaps):
        flags = np.asarray(shared["flags"], bool)
        groups.update({"a unique face seen": ~flags, "only shared or plain faces": flags})
    out = {}
    for row, h in hits.items():
        out[row] = {}
        for g, sel in groups.items():
            v = h[sel & np.isfinite(h)]
            out[row][g] = {"views": int(v.size), "rate": float(100.0 * v.mean()) if v.size else None}
    return out


def _training_rows(d: dict, key: str, idx) -> np.ndarray:
    """(M, D) float32: the views ``idx`` of a training scan and their turned copies (if saved)."""
    rows = [d[f"{key}_features"][idx].astype(np.float32)]
    aug = d.get(f"{key}_features_aug")
    if aug is not None and aug.ndim == 3 and aug.shape[1] > 0:
        rows.append(aug[idx].reshape(-1, aug.shape[2]).astype(np.float32))
    return np.concatenate(rows)


def _within_scan_rate(data, names, key: str, seed: int, colour_weight: float = 0.0) -> float | None:
    """Diagnostic: the rate (%) on the odd views of the *training* scans of a classifier trained
    on their even views (same grasp and lighting, neighbouring frames)."""
    from av_drake.perception.gabor_jets import GaborParams
    from av_drake.perception.gabor_recognizer import GaborJetClassifier, SvmParams

    x, y, xt, yt = [], [], [], []
    for i, n in enumerate(names):
        d = data[(n, "train")]
        idx = np.flatnonzero(d[f"{key}_valid"])
        f = d[f"{key}_features"]
        x.append(_training_rows(d, key, idx[::2]))
        xt.append(f[idx[1::2]].astype(np.float32))
        y.append(np.full(len(x[-1]), i))
        yt.append(np.full(len(xt[-1]), i))
    try:
        model = GaborJetClassifier.fit(np.concatenate(x), np.concatenate(y), names, svm=SvmParams(seed=seed),
                                       gabor=GaborParams(colour_weight=colour_weight))
    except ValueError:
        return None  # too few views per object to hold out calibration
    pred = np.argmax(model.decision_function(np.concatenate(xt)), axis=1)
    return float(100.0 * np.mean(pred == np.concatenate(yt)))
