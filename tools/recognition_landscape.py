"""The recognizer's landscape over the reachable viewsphere, and how far a good view is (a study tool).

For each object, platform angle and condition of the recognition protocol, renders the
object's view on a grid over the patch of the viewsphere the runs may visit (the azimuth
within ``RecognitionParams().azimuth_half_range_deg`` of the start, the elevation within its
``elevation_limits_deg``; the protocol's camera, radius and occluder) and records, at every
grid view, the probability of the true class (p_true), f_g (the hyperplane distance of the
most probable class, in SVM margin units) and the number of local features the recognizer found
in the image (``num_features``, what ``--evidence`` adds to f_g). Per case it keeps:

* ``start_p_true``: p_true at the start view (azimuth 180 deg, elevation 45 deg);
* ``share_95``: the share of grid views at which the true class is the most probable with
  p_true >= 95% (the protocol's success threshold);
* ``nearest_95_deg``: the great-circle angle from the start view to the nearest such view
  (None if the grid has none): how far a method must go to succeed.

With ``--results FILE`` (a protocol batch's ``results.jsonl``) it prints, per condition and
method, the share of runs that reached 95% & correct by bins of ``nearest_95_deg``, so a
method's wins and losses read against the distance it had to travel. The renders are
unfiltered single frames (no jitter, no low-pass filter, unlike a run), so a grid view is a
view the recognizer would eventually settle on, not what a run measured.

Example (the occlusion rows of Table I)::

    python tools/recognition_landscape.py --out runs/landscape --conditions occlusion \\
        --results results/recognition/results.jsonl

``--objects FILE`` (default: the built-in set) and ``--model DIR`` (default: the protocol's
cached recognizer of that set, trained if missing) study another set. One JSON line per case
is appended to ``OUT/landscape.jsonl`` (with the grids), so an interrupted study keeps the
cases it finished and a rerun skips them; ``--plot`` also writes ``OUT/<case>.png``.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
from collections import Counter
import math
import sys
from pathlib import Path

import numpy as np

#: Upper edges of the bins of nearest_95_deg in the --results report (deg; then an open bin).
DISTANCE_EDGES_DEG = (30.0, 60.0, 90.0)


def great_circle_deg(az0, el0, az, el):
    """Angle (deg) between viewsphere directions (azimuth, elevation in deg); arrays broadcast."""
    a0, e0, a, e = (np.radians(np.asarray(v, float)) for v in (az0, el0, az, el))
    c = np.sin(e0) * np.sin(e) + np.cos(e0) * np.cos(e) * np.cos(a - a0)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def landscape_summary(p_true, correct, azimuths, elevations, start=(180.0, 45.0), level=0.95) -> dict:
    """``share_95`` and ``nearest_95_deg`` of one case's grids.

    ``p_true`` and ``correct`` are (len(elevations), len(azimuths)) arrays: the true class's
    probability and whether it is the most probable class at each grid view.
    """
    p, ok = np.asarray(p_true, float), np.asarray(correct, bool)
    if p.shape != (len(elevations), len(azimuths)) or ok.shape != p.shape:
        raise ValueError(f"grids must be (elevations, azimuths) = ({len(elevations)}, {len(azimuths)}), "
                         f"got {p.shape} and {ok.shape}")
    good = ok & (p >= level)
    az, el = np.meshgrid(np.asarray(azimuths, float), np.asarray(elevations, float))
    dist = great_circle_deg(start[0], start[1], az, el)
    return {"share_95": float(good.mean()),
            "nearest_95_deg": float(dist[good].min()) if good.any() else None}


def distance_bins() -> list:
    """The labels of the bins of ``nearest_95_deg`` (``DISTANCE_EDGES_DEG``), then "none"."""
    e = DISTANCE_EDGES_DEG
    return (["0 (start)", f"<= {e[0]:g} deg"] + [f"{lo:g}-{hi:g} deg" for lo, hi in zip(e[:-1], e[1:])]
            + [f"> {e[-1]:g} deg", "none"])


def distance_bin(nearest_deg) -> str:
    """The label of ``nearest_95_deg``'s bin ("none" when no grid view reaches 95%)."""
    labels = distance_bins()
    if nearest_deg is None:
        return labels[-1]
    if nearest_deg <= 0.0:
        return labels[0]
    for label, hi in zip(labels[1:], DISTANCE_EDGES_DEG):
        if nearest_deg <= hi:
            return label
    return labels[-2]


def case_key(obj: str, angle: float, condition: str) -> str:
    return f"{condition.replace(' ', '_')}_{obj}_{angle:g}"


def grid_axes(az_step: float, el_step: float):
    """The grid (deg) over the runs' workspace (``RecognitionParams()``), through the start view.

    Returns (azimuths, elevations, (start azimuth, start elevation), viewsphere radius).
    """
    from av_drake.recognition.loop import RecognitionParams

    p = RecognitionParams()
    for name, v in (("--az-step", az_step), ("--el-step", el_step)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be positive, got {v!r}")
    a0, e0, half = p.initial_azimuth_deg, p.initial_elevation_deg, p.azimuth_half_range_deg
    lo, hi = p.elevation_limits_deg
    k = math.floor(half / az_step + 1e-9)
    azimuths = a0 + az_step * np.arange(-k, k + 1)
    elevations = e0 + el_step * np.arange(-math.floor((e0 - lo) / el_step + 1e-9),
                                          math.floor((hi - e0) / el_step + 1e-9) + 1)
    return azimuths, elevations, (a0, e0), p.radius


def render_case(model, object_set, obj, angle, condition, azimuths, elevations, radius, exposure=1.0,
                auto_exposure=False):
    """(p_true, correct, f_g, num_features) grids of one case (condition: a protocol ``CONDITIONS`` name;
    ``exposure`` scales the condition's lights, a camera exposure; ``auto_exposure``: each view
    as the runs' camera settles at it, ``ViewRenderer``'s)."""
    from av_drake.recognition.protocol import condition_settings
    from av_drake.station.scenario import OccluderParams
    from av_drake.station.views import ViewRenderer

    occlusion, lighting = condition_settings(condition)
    renderer = ViewRenderer(object_set=object_set, object_name=obj, platform_angle_deg=angle, lighting=lighting,
                            occluder=OccluderParams(enabled=occlusion), exposure=exposure,
                            auto_exposure=auto_exposure)
    names = list(model.class_names)
    if obj not in names:
        raise ValueError(f"object {obj!r} is not a class of the model ({names})")
    t = names.index(obj)
    shape = (len(elevations), len(azimuths))
    p_true, correct, f_g = np.zeros(shape), np.zeros(shape, bool), np.zeros(shape)
    num_features = np.zeros(shape, int)
    for j, az in enumerate(azimuths):
        for i, el in enumerate(elevations):
            X_WC = renderer.view_pose(math.radians(az), math.radians(el), radius)
            res = model.predict(renderer.render(X_WC), depth=renderer.render_depth(X_WC) if model.needs_depth else None)
            p_true[i, j], correct[i, j], f_g[i, j] = res.probabilities[t], res.best_class == t, res.f_g
            num_features[i, j] = res.num_features
    return p_true, correct, f_g, num_features


def check_resumable(cases: list, model_sha256: str, azimuths, elevations, exposure: float, log: Path,
                    auto_exposure: bool = False) -> None:
    """ValueError unless every case already in ``log`` was made with this model (its content,
    ``model_identity``), grid, exposure and auto exposure: a folder mixing them would compare
    unlike grids. Lines without ``exposure`` were made at 1, without ``auto_exposure`` with a
    fixed camera; lines without ``model_sha256`` (older) are not checked for the model."""
    grid = (np.asarray(azimuths, float), np.asarray(elevations, float))
    for case in cases:
        name = case.get("case")
        if case.get("model_sha256", model_sha256) != model_sha256:
            raise ValueError(f"{log}: case {name!r} was made with model {case['model_sha256'][:12]}..., "
                             f"this study's is {model_sha256[:12]}...; use another --out")
        have = (np.asarray(case.get("azimuths_deg", []), float), np.asarray(case.get("elevations_deg", []), float))
        if any(h.shape != g.shape or not np.allclose(h, g) for h, g in zip(have, grid)):
            raise ValueError(f"{log}: case {name!r} has another grid (--az-step / --el-step); use another --out")
        if not math.isclose(float(case.get("exposure", 1.0)), float(exposure)):
            raise ValueError(f"{log}: case {name!r} has exposure {case.get('exposure', 1.0)!r}, this study "
                             f"{exposure!r}; use another --out")
        if bool(case.get("auto_exposure", False)) != bool(auto_exposure):
            raise ValueError(f"{log}: case {name!r} was made {'with' if case.get('auto_exposure') else 'without'} "
                             f"--auto-exposure, this study {'with' if auto_exposure else 'without'}; use another --out")


def report(cases: list, results_path: Path) -> str:
    """Markdown: per condition and method, reached 95% & correct by bins of nearest_95_deg."""
    by_case = {(c["object"], float(c["platform_angle_deg"]), c["condition"]): c for c in cases}
    from av_drake.recognition.protocol import condition_name

    rows = {}
    for line in results_path.read_text().splitlines():
        r = json.loads(line)
        key = (r["object"], float(r["platform_angle_deg"]), condition_name(r["occlusion"], r["lighting"]))
        if key in by_case and not r.get("error"):
            b = distance_bin(by_case[key]["nearest_95_deg"])
            cell = rows.setdefault((key[2], r["optimizer"]), {}).setdefault(b, [0, 0])
            cell[0] += bool(r["success"])
            cell[1] += 1
    labels = distance_bins()
    counts = {}
    for c in cases:
        counts.setdefault(c["condition"], Counter())[distance_bin(c["nearest_95_deg"])] += 1
    out = ["| condition | method | " + " | ".join(f"nearest 95% view {b}" for b in labels) + " |",
           "|---|---|" + "---|" * len(labels)]
    for cond in sorted(counts):
        out.append(f"| {cond} | cases | " + " | ".join(str(counts[cond].get(b, 0)) for b in labels) + " |")
        for (c, method), cells in sorted(rows.items()):
            if c == cond:
                out.append(f"| {cond} | {method} | " + " | ".join(
                    f"{cells[b][0]}/{cells[b][1]}" if b in cells else "-" for b in labels) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    from av_drake.paths import builtin_object_set
    from av_drake.recognition.protocol import PLATFORM_ANGLES, check_conditions, model_identity

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="folder for landscape.jsonl (and plots)")
    parser.add_argument("--objects", type=Path, default=None, help="object-set YAML (default: built-in set)")
    parser.add_argument("--only", nargs="+", default=None, metavar="NAME", help="these objects of the set only")
    parser.add_argument("--angles", nargs="+", type=float, default=list(PLATFORM_ANGLES), help="platform angles (deg)")
    parser.add_argument("--conditions", nargs="+", default=["no-occlusion", "occlusion"], metavar="CONDITION")
    parser.add_argument("--model", type=Path, default=None, help="bof model folder (default: the protocol's cached one)")
    parser.add_argument("--colour-weight", type=float, default=None, metavar="W",
                        help="the cached recognizer's colour weight (default: the protocol's; 0: the grey one "
                             "the committed landscapes were measured with)")
    parser.add_argument("--az-step", type=float, default=15.0, help="grid step in azimuth (deg)")
    parser.add_argument("--el-step", type=float, default=10.0, help="grid step in elevation (deg)")
    parser.add_argument("--results", type=Path, default=None, help="a protocol results.jsonl to read against")
    parser.add_argument("--exposure", type=float, default=1.0,
                        help="scale every light of the condition by this, a camera exposure (default 1: as the runs)")
    parser.add_argument("--auto-exposure", action="store_true",
                        help="render each view as the runs' camera settles at it (the protocol's camera since "
                             "2026-12-24; default: a fixed exposure, as the committed landscapes)")
    parser.add_argument("--plot", action="store_true", help="also write one PNG of the grids per case")
    args = parser.parse_args(argv)
    try:
        from av_drake.perception.bag_of_features import BagOfFeatures
        from av_drake.recognition.model_cache import TrainingOptions, ensure_recognizer
        from av_drake.station import load_object_set
        from av_drake.station.scenario import CameraParams

        conditions = check_conditions(args.conditions)
        azimuths, elevations, start, radius = grid_axes(args.az_step, args.el_step)
        object_set = args.objects or builtin_object_set()
        names = [o.name for o in load_object_set(object_set).objects]
        unknown = sorted(set(args.only or []) - set(names))
        if unknown:
            raise ValueError(f"--only: {unknown} not in the set ({names})")
        if not (math.isfinite(args.exposure) and args.exposure > 0):
            raise ValueError(f"--exposure must be finite and > 0, got {args.exposure!r}")
        if args.results is not None and not args.results.is_file():
            raise ValueError(f"--results {args.results}: no such file")
        options = TrainingOptions()
        if args.colour_weight is not None:
            if args.model is not None:
                raise ValueError("--colour-weight trains the cached recognizer; it does not apply with --model")
            options = dc.replace(options, colour_weight=args.colour_weight)
        model_dir = args.model or ensure_recognizer(object_set, CameraParams(), radius, options=options)
        model = BagOfFeatures.load(model_dir)
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / "landscape.jsonl"
    cases = [json.loads(s) for s in log.read_text().splitlines()] if log.is_file() else []
    try:
        check_resumable(cases, model_identity(model_dir), azimuths, elevations, args.exposure, log,
                        args.auto_exposure)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    done = {c["case"] for c in cases}
    for cond in conditions:
        for obj in (args.only or names):
            for angle in args.angles:
                key = case_key(obj, angle, cond)
                if key in done:
                    continue
                p_true, correct, f_g, n_feat = render_case(model, object_set, obj, angle, cond, azimuths, elevations,
                                                           radius, args.exposure, args.auto_exposure)
                case = {"case": key, "object": obj, "platform_angle_deg": angle, "condition": cond,
                        "model_dir": str(model_dir), "model_sha256": model_identity(model_dir),
                        "exposure": args.exposure, **({"auto_exposure": True} if args.auto_exposure else {}),
                        "azimuths_deg": azimuths.tolist(),
                        "elevations_deg": elevations.tolist(),
                        "start_p_true": float(p_true[int(np.argmin(abs(elevations - start[1]))),
                                                     int(np.argmin(abs(azimuths - start[0])))]),
                        **landscape_summary(p_true, correct, azimuths, elevations, start),
                        "p_true": p_true.tolist(), "correct": correct.tolist(),
                        "f_g": np.round(f_g, 4).tolist(), "num_features": n_feat.tolist()}
                with log.open("a") as f:
                    f.write(json.dumps(case) + "\n")
                cases.append(case)
                print(f"{key}: share >= 95% {case['share_95']:.2f}, nearest {case['nearest_95_deg']} deg", flush=True)
                if args.plot:
                    plot_case(case, args.out / f"{key}.png", start)
    if args.results is not None:
        print(report([c for c in cases if c["condition"] in conditions], args.results))
    return 0


def plot_case(case: dict, path: Path, start) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    az, el = case["azimuths_deg"], case["elevations_deg"]
    extent = [az[0], az[-1], el[0], el[-1]]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.2))
    for ax, name in zip(axes, ("p_true", "f_g")):
        im = ax.imshow(np.asarray(case[name]), origin="lower", extent=extent, aspect="auto", cmap="viridis")
        ax.plot([start[0]], [start[1]], "r*", ms=12)
        ax.set_xlabel("azimuth (deg)")
        ax.set_ylabel("elevation (deg)")
        ax.set_title(f"{case['object']} {case['platform_angle_deg']:g} deg, {case['condition']}: {name}")
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
