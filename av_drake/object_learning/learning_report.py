"""Table 1, Fig. 4 and Fig. 6 of the learning protocol (:mod:`~av_drake.object_learning.learning_protocol`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from av_drake.paths import display_path

PAPER_ROWS = {"full library": 94.6, "detected by colour": 94.2, "detected by manipulation": 95.3}
ROWS = {"label_image": "views segmented with the label image (stand-in: known colour)",
        "em": "views segmented by manipulation (EM segmenter)"}


def _fmt_rate(r) -> str:
    if r["rate"] is None:
        return "n/a"
    return f"{r['rate']:.1f} [{r['ci95'][0]:.1f}, {r['ci95'][1]:.1f}]"


def format_table(results: dict) -> str:
    rows = results["rows"]
    lines = ["Learning by manipulation (Sec. 5.2, Table 1)", "",
             f"Object set: `{display_path(results['object_set'])}` ({len(results['objects'])} objects); views per object: "
             f"train {sorted(set(results['views']['train'].values()))}, test {sorted(set(results['views']['test'].values()))} "
             f"(test: another grasp, lighting `{results.get('test_lighting', 'overhead')}`; training: "
             f"{', '.join(f'`{x}`' for x in results.get('train_lighting', ['nominal']))}).", "",
             "| views | correct | errors | recognition rate % [95% Wilson] | paper % |", "|---|---|---|---|---|"]
    paper = {"label_image": PAPER_ROWS["detected by colour"], "em": PAPER_ROWS["detected by manipulation"]}
    for key, label in ROWS.items():
        r = rows[key]
        lines.append(f"| {label} | {r['correct']} | {r['errors']} | {_fmt_rate(r)} | {paper[key]} |")
    lines.append(f"| paper: full library | 7307 | 421 | | {PAPER_ROWS['full library']} |")
    lines.append("")
    cw = results.get("colour_weight")
    if cw:
        text = "Features: grey Gabor jets (eq. 20)" + (
            f" plus the colour block, weight {cw['value']:g}" if cw["value"] > 0 else " alone (the paper's)")
        if "validation_rates" in cw:
            text += (f"; the weight selected {cw['selected_by']}: EM-row rate "
                     + ", ".join(f"{float(w):g}: {r:.1f}%" for w, r in cw["validation_rates"].items()))
        elif cw["selected_by"] != "given":  # 'auto' with nothing to select on says so
            text += f" ({cw['selected_by']})"
        lines.append(text + ".")
        grey = results.get("rows_jets_only")
        if grey:
            lines.append("With the grey jets alone (the paper's features), same scans: "
                         + ", ".join(f"{key} {_fmt_rate(grey[key])}%" for key in ROWS) + ".")
        lines.append("")
    lines.append(f"Test frames where the EM segmenter found no object (no snapshot): {rows['em']['no_snapshot']}; "
                 f"where the label image showed too little of the object: {rows['label_image']['no_snapshot']}.")
    iou = results["segmentation_iou"]
    lines.append("")
    lines.append("Mean IoU of the EM object mask against the label image, per object (all scanned frames): "
                 + ", ".join(f"{n} {v:.3f}" for n, v in iou.items()) + f"; mean {np.mean(list(iou.values())):.3f}.")
    lines.append("")
    lines.append("Diagnostic, same grasp and lighting: trained on the even views of the training scans, tested on "
                 "their odd views: " + ", ".join(
                     f"{key} {rows[key]['within_scan_rate']:.1f}%" for key in ROWS
                     if rows[key].get("within_scan_rate") is not None) + ".")
    gap = results.get("test_view_gap_deg")
    if gap:
        lines.append(f"Angle from a test view's direction to the nearest training view's (object frame): median "
                     f"{gap['median']:.1f} deg; {100 * gap['share_over_20']:.0f}% over 20 deg, "
                     f"{100 * gap['share_over_40']:.0f}% over 40 deg.")
    by_view = results.get("rate_by_view")
    if by_view:
        lines.append("")
        lines.append("Diagnostic, rate % on the test views by kind (views): " + "; ".join(
            f"{key}: " + ", ".join(f"{g} {v['rate']:.1f} ({v['views']})" for g, v in by_view[key].items()
                                   if v["rate"] is not None) for key in ROWS if key in by_view) + ".")
    shared = results.get("shared_only_views")
    if shared and shared["fraction"] is not None:
        lines.append("")
        lines.append(f"Share of test views showing only shared or plain faces (from faces.yaml): "
                     f"{100 * shared['fraction']:.1f}%.")
    if "wall_time_sec" in results:
        lines.append("")
        lines.append(f"Wall time of this invocation {results['wall_time_sec']:.0f} s (scans finished before are "
                     f"not rerun; the scans' own wall times add up to {results.get('scan_wall_sec', 0.0):.0f} s).")
    return "\n".join(lines) + "\n"


def plot_fig4(path, scan_file) -> Path | None:
    """Fig. 4: a background frame, its smoothed version, the EM extent (ellipse) on a frame, the mask."""
    import cv2

    from av_drake.perception.gabor_jets import ellipse_of

    with np.load(scan_file, allow_pickle=False) as z:
        st = {k[6:]: z[k] for k in z.files if k.startswith("stage_")}
    if "frame" not in st:
        return None
    frame = st["frame"].copy()
    axes, dirs = ellipse_of(st["covariance"])
    angle = float(np.degrees(np.arctan2(dirs[1, 0], dirs[0, 0])))
    cv2.ellipse(frame, (int(round(st["center"][0])), int(round(st["center"][1]))),
                (int(round(axes[0])), int(round(axes[1]))), angle, 0, 360, (255, 0, 0), 2)
    mask = np.repeat((st["mask"].astype(np.uint8) * 255)[..., None], 3, axis=2)
    tiles = [st["background"], st["smoothed"], frame, mask]
    image = np.hstack([np.pad(t, ((4, 4), (4, 4), (0, 0)), constant_values=255) for t in tiles])
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return Path(path)


def plot_fig6(path, scan_files, names, per_row: int = 4) -> Path:
    """Fig. 6: warped EM snapshots (160 x 120), one row per object."""
    import cv2

    rows = []
    for f in scan_files:
        with np.load(f, allow_pickle=False) as z:
            w = z["warped"]
        tiles = [w[i] if i < len(w) else np.zeros((120, 160), np.uint8) for i in range(per_row)]
        rows.append(np.hstack([np.pad(t, 2, constant_values=255) for t in tiles]))
    cv2.imwrite(str(path), np.vstack(rows))
    return Path(path)
