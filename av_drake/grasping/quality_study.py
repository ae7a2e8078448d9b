"""Does the grasp quality predict a hold?  Many grasps from random views, executed in physics.

``av-drake experiments grasp-quality --out DIR --grasps N --seed S`` runs ``N`` grasps of the
passive baseline (the grasp synthesised on the first view, executed at once), each from a
random object of the set (in turn), a random orientation on the turntable (uniform in
[0, 360) deg) and a random view of the search's workspace (azimuth within the search range,
elevation within its limits, 3 deg in from the edges), all drawn from ``S`` and the grasp's
index.  ``quality.md`` then lists the held rate per quality bin (equal-count bins of the
executed grasps, lowest quality first), the ROC AUC of the quality against the physical hold
over the executed grasps (the probability that a held grasp has a higher quality than a
dropped one; 0.5 is chance), the AUC of each of the quality's terms, and how many grasps the
quality rejected (never executed) and how many runs ended in a diverged contact solve.
"""

import json
from pathlib import Path

import numpy as np

from av_drake.batch.report import markdown_table
from av_drake.batch.runner import load_results, run_batch, run_seed
from av_drake.experiment_common import make_out_dir
from av_drake.grasping.params import GraspingParams
from av_drake.grasping.protocol import grasping_job
from av_drake.paths import default_grasp_object_set, display_path
from av_drake.station import load_object_set
from av_drake._checks import is_integer

TERM_NAMES = ("concavity", "force-closure margin", "centroid offset (negated)")


def quality_study_jobs(object_set, grasps: int, seed: int, *, objects=None) -> list:
    """The ``grasps`` passive-grasp jobs of the study (module docstring), deterministic in seed."""
    if not is_integer(grasps) or grasps < 1:
        raise ValueError(f"--grasps must be an integer >= 1, got {grasps!r}")
    names = list(objects) if objects else list(load_object_set(object_set).names)
    p = GraspingParams()
    half = p.azimuth_half_range_deg - 3.0
    lo, hi = p.elevation_limits_deg
    jobs = []
    for k in range(grasps):
        rng = np.random.default_rng([int(seed), k, 14])
        orientation = float(rng.uniform(0.0, 360.0))
        view = [float(p.initial_azimuth_deg + rng.uniform(-half, half)), float(rng.uniform(lo + 3.0, hi - 3.0))]
        condition = dict(object=names[k % len(names)], orientation_deg=orientation, initial_view=view)
        jobs.append(dict(object_set=str(object_set), initial_pose=0, optimizer="passive",
                         seed=run_seed(int(seed), condition), **condition))
    return jobs


def roc_auc(labels, scores) -> float | None:
    """ROC AUC of ``scores`` for the boolean ``labels`` (None without both classes)."""
    from sklearn.metrics import roc_auc_score

    labels = np.asarray(labels, bool)
    if labels.all() or not labels.any():
        return None
    return float(roc_auc_score(labels, np.asarray(scores, float)))


def quality_report(results, bins: int = 10) -> str:
    """Markdown: held rate per quality bin, ROC AUC (quality and terms), rejected and diverged counts."""
    runs = [r for r in results if r.get("error") is None]
    executed = [r for r in runs if r.get("final_valid") and r.get("final_phase") != "failed"]
    rejected = len(runs) - len(executed)
    diverged = sum(1 for r in runs if r.get("physics_error"))
    lines = [f"{len(runs)} grasps from random views; {len(executed)} executed, {rejected} rejected by the quality "
             f"(no valid grasp: never executed); {diverged} ended in a diverged contact solve.\n"]
    if not executed:
        return "\n".join(lines)
    q = np.array([r["final_quality"] for r in executed])
    held = np.array([bool(r["success"]) for r in executed])
    order = np.argsort(q, kind="stable")
    rows = []
    for i, idx in enumerate(np.array_split(order, min(bins, len(order)))):
        rows.append(dict(bin=i + 1, quality=f"{q[idx].min():.2f} ... {q[idx].max():.2f}", grasps=len(idx),
                         held=f"{int(held[idx].sum())}/{len(idx)} ({100 * held[idx].mean():.0f}%)"))
    lines.append(markdown_table(rows, ["bin", "quality", "grasps", "held"],
                                headers=["bin (low to high quality)", "quality range", "grasps", "held"]))
    auc = roc_auc(held, q)
    lines.append(f"\nHeld overall: {int(held.sum())}/{len(held)}. ROC AUC of the quality vs the hold "
                 f"(executed grasps): {'n/a (one class only)' if auc is None else f'{auc:.3f}'}.")
    terms = [r.get("grasp_terms") for r in executed]
    if all(t is not None for t in terms):
        t = np.asarray(terms, float)
        t[:, 2] = -t[:, 2]
        parts = []
        for name, column in zip(TERM_NAMES, t.T):
            a = roc_auc(held, column)
            parts.append(f"{name} {'n/a' if a is None else f'{a:.3f}'}")
        lines.append("AUC of each term alone: " + ", ".join(parts) + ".")
    per_object = {}
    for r in executed:
        per_object.setdefault(r["object"], []).append(bool(r["success"]))
    lines.append("Held per object: " + ", ".join(f"{k} {sum(v)}/{len(v)}" for k, v in per_object.items()) + ".")
    return "\n".join(lines) + "\n"


#: What makes a grasp of the study, whatever folder its object set lay in.
GRASP_KEYS = ("object", "orientation_deg", "initial_view", "seed")


def _grasp_key(line) -> str:
    return json.dumps([line.get(k) for k in GRASP_KEYS])


def check_folder_study(out_dir, object_set, jobs_of) -> None:
    """ValueError if ``out_dir`` holds grasps of another study than this one.

    ``jobs_of(n)``: this study's first ``n`` jobs. A folder holds one study (one object set,
    object list and ``--seed``; any ``--grasps``: a study's first grasps are those of a longer
    one), compared by each grasp's object, orientation, initial view and seed, so a folder
    resumed from another clone (other paths) is the same study.
    """
    from av_drake.experiment_common import check_folder_object_set

    path = Path(out_dir) / "results.jsonl"
    lines = load_results(path) if path.is_file() else []
    if not lines:
        return
    check_folder_object_set(out_dir, object_set)
    theirs = {_grasp_key(r) for r in lines}
    mine = {_grasp_key(j) for j in jobs_of(len(theirs))}
    if not theirs <= mine:
        raise ValueError(f"--out {out_dir} holds grasps of another study (another --seed or object list): "
                         "use another --out")


def _header(object_set, grasps, seed) -> str:
    return (f"# Grasp quality vs physical hold\n\nObject set: `{display_path(object_set)}`; "
            f"`--grasps {grasps} --seed {seed}`.\n\n")


def run_quality_study(out_dir, *, grasps: int, seed: int = 0, object_set=None, objects=None, bins: int = 10,
                      progress=True, **batch) -> str:
    """Run (or resume) the study into ``out_dir``; write results.jsonl, study.json and quality.md; return it.

    A folder holds one study (:func:`check_folder_study`); ``study.json`` records its object
    set, ``--seed`` and the largest ``--grasps`` run into it, for ``--report-only``.
    """
    object_set = Path(object_set) if object_set else default_grasp_object_set()
    jobs = quality_study_jobs(object_set, grasps, seed, objects=objects)
    out = make_out_dir(out_dir)
    check_folder_study(out, object_set, lambda n: quality_study_jobs(object_set, max(n, grasps), seed, objects=objects))
    study = out / "study.json"
    before = json.loads(study.read_text()) if study.is_file() else {}
    study.write_text(json.dumps(dict(object_set=display_path(object_set), seed=int(seed),
                                     grasps=max(int(grasps), int(before.get("grasps", 0)))), indent=1) + "\n")
    results = run_batch(grasping_job, jobs, out / "results.jsonl", progress=progress, **batch)
    text = _header(object_set, grasps, seed) + quality_report(results, bins)
    (out / "quality.md").write_text(text)
    return text


def write_quality_report(out_dir, bins: int = 10) -> str:
    """Rewrite ``quality.md`` from the grasps already in ``results.jsonl`` (the newest line of each)."""
    path = Path(out_dir) / "results.jsonl"
    if not path.is_file():
        raise ValueError(f"--report-only: {path} does not exist")
    results = list({_grasp_key(r): r for r in load_results(path)}.values())
    study = Path(out_dir) / "study.json"
    if study.is_file():
        s = json.loads(study.read_text())
        header = _header(s["object_set"], s["grasps"], s["seed"])
    else:  # a folder of an earlier version
        header = "# Grasp quality vs physical hold\n\n"
    text = header + quality_report(results, bins)
    (Path(out_dir) / "quality.md").write_text(text)
    return text
