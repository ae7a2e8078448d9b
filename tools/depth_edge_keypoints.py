"""Does dropping the SIFT keypoints on depth edges remove an occluder's sink class? (a study tool)

For each object and platform angle of the recognition protocol, with and without the
protocol's occluder (or ``--scenario``'s), renders the start view (azimuth 180 deg, elevation
45 deg, the protocol's radius and camera, the auto exposure settled as in a run) with its depth
image and recognises it twice with the same trained model: with every keypoint, and with the
keypoints whose neighbourhood spans ``--edge-m`` or more of depth dropped
(:func:`~av_drake.perception.sift.depth_edge_filter`: a keypoint on an occluding edge describes
two surfaces), and with only the edges between two foreground surfaces dropped (the depth span
counted over the viewsphere's object region, as the Gabor-jet recognizer's object mask: one
thing in front of another near the object; the object's outline against the background stays). The model is the protocol's (trained on every keypoint), so this measures what
the filter does to evidence the model already has, not a model trained with it.

Per condition it prints the start views at 95% & correct, the top-1 count, the views at 95% on a
wrong class (the sink) and the mean p_true, both ways. One JSON line per view is written to
``OUT/views.jsonl`` as it is measured (an interrupted study keeps what it finished; a rerun
starts afresh) and the summary to ``OUT/summary.txt``.

Example::

    python tools/depth_edge_keypoints.py --out runs/depth_edge
    python tools/depth_edge_keypoints.py --out runs/depth_edge_unseen --objects runs/unseen_seed1/objects.yaml
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def summary_lines(rows) -> list:
    """The per-condition summary of the views' lines (see the module notes)."""
    lines = []
    for occ in (True, False):
        mine = [r for r in rows if r["occlusion"] == occ]
        if not mine:
            continue
        for key, label in (("all", "every keypoint"), ("drop", "depth edges dropped"),
                           ("fg", "foreground depth edges dropped")):
            if key not in mine[0]:
                continue
            ok = sum(r[key]["best"] == r["object"] and r[key]["p_best"] >= 0.95 for r in mine)
            sink = sum(r[key]["best"] != r["object"] and r[key]["p_best"] >= 0.95 for r in mine)
            top1 = sum(r[key]["best"] == r["object"] for r in mine)
            lines.append(f"{'occlusion' if occ else 'no occlusion'}, {label}: 95% & correct {ok}/{len(mine)}, "
                         f"top-1 {top1}, 95% on a wrong class {sink}, mean p_true "
                         f"{np.mean([r[key]['p_true'] for r in mine]):.3f}, median keypoints "
                         f"{np.median([r[key]['n'] for r in mine]):g}")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--objects", default=None, help="object-set YAML (default: the built-in set)")
    parser.add_argument("--model", default=None, help="trained bof model folder (default: the protocol's cached one)")
    parser.add_argument("--edge-m", type=float, default=0.03, help="depth range (m) that makes a keypoint an edge's")
    args = parser.parse_args(argv)

    from av_drake.paths import builtin_object_set
    from av_drake.perception.bag_of_features import BagOfFeatures
    from av_drake.perception.gabor_recognizer import object_region_from_depth
    from av_drake.perception.sift import depth_edge_filter
    from av_drake.recognition.recognizers import viewsphere_object_region
    from av_drake.recognition.loop import RecognitionParams
    from av_drake.recognition.model_cache import ensure_recognizer
    from av_drake.recognition.protocol import PLATFORM_ANGLES
    from av_drake.station.objects import load_object_set
    from av_drake.station.scenario import CameraParams, OccluderParams
    from av_drake.station.views import ViewRenderer

    depth_edge_filter(np.zeros((1, 1)), args.edge_m)  # ValueError naming a bad --edge-m
    object_set = args.objects or str(builtin_object_set())
    params = RecognitionParams()
    model_dir = args.model or ensure_recognizer(object_set, CameraParams(), params.radius)
    model = BagOfFeatures.load(model_dir)
    if model.needs_depth:
        raise SystemExit(f"--model {model_dir} drops depth-edge keypoints itself (depth_edge_m="
                         f"{model.params.depth_edge_m:g}); this study needs a model trained on every keypoint")
    names = list(model.class_names)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    with open(out / "views.jsonl", "w") as log:
        for occlusion in (True, False):
            for angle in PLATFORM_ANGLES:
                for name in load_object_set(object_set).names:
                    renderer = ViewRenderer(object_set=args.objects, object_name=name, platform_angle_deg=angle,
                                            auto_exposure=True, occluder=OccluderParams(enabled=occlusion))
                    X_WC = renderer.view_pose(np.deg2rad(params.initial_azimuth_deg),
                                              np.deg2rad(params.initial_elevation_deg), params.radius)
                    image, depth = renderer.render(X_WC), renderer.render_depth(X_WC)
                    row = dict(object=name, platform_angle_deg=angle, occlusion=occlusion, edge_m=args.edge_m)
                    region = object_region_from_depth(depth, renderer.camera_info, X_WC, **viewsphere_object_region(
                        renderer.object_center, params.radius, renderer.X_W_platform_top.translation()[2]))[0]
                    for key, keep in (("all", None), ("drop", depth_edge_filter(depth, args.edge_m)),
                                      ("fg", depth_edge_filter(depth, args.edge_m, mask=region))):
                        desc = model.describe(image, keypoint_filter=keep, depth=depth)
                        result = model.result_from_histogram(model.histogram(desc), desc.shape[0])
                        p = result.probabilities
                        row[key] = dict(best=names[result.best_class], p_best=float(p[result.best_class]),
                                        p_true=float(p[names.index(name)]) if name in names else None,
                                        n=int(desc.shape[0]))
                    rows.append(row)
                    log.write(json.dumps(row) + "\n")
                    log.flush()
    lines = [f"model {model_dir}, object set {object_set}, --edge-m {args.edge_m:g}"] + summary_lines(rows)
    (out / "summary.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
