"""The comparison of Sec. 5.1 (Fig. 9): one scan per strategy, the view directions reached.

``run_scanning_protocol`` calibrates the hand-eye transformation (Sec. 2.1), then runs
strategies 1, 2 and 3 from the same start with the estimated camera and writes::

    hand_eye.json            the calibration (errors against the true pose)
    results.json             {"scenario": ..., "hand_eye": ..., "strategies": [one entry each]}
    table.md                 the same as a table
    view_directions.png      Fig. 9a (directions on the sphere) and 9b (azimuth/elevation)
    directions_<s>.csv       the visited directions of strategy s (x, y, z, azimuth, elevation)
"""

from __future__ import annotations

import dataclasses as dc
import json
import time
from pathlib import Path

import numpy as np

from av_drake.object_learning.hand_eye import calibrate_hand_eye_empty
from av_drake.object_learning.loop import STRATEGIES, ObservationParams, build_observation_diagram, simulate
from av_drake.object_learning.scanning import ScanParams, azimuth_elevation
from av_drake.station.scenario import Scenario, validate_scenario
from av_drake.station.station import MakeStation

TABLE_COLUMNS = ("strategy", "coverage_fraction", "azimuth_range_deg", "elevation_range_deg",
                 "min_manipulability", "joint_limit_hits", "singularity_hits", "duration_sec")
STRATEGY_NAMES = {1: "1: no manipulability, ray rotation fixed",
                  2: "2: manipulability, ray rotation fixed",
                  3: "3: manipulability, ray rotation free"}


def run_strategy(scenario, X_WC_estimate, strategy: int, *, feature="label",
                 scan: ScanParams = ScanParams(), on_publish=None, meshcat=None):
    """One scan; returns (summary dict, ScanRecord, ObservationDiagram)."""
    obs = build_observation_diagram(scenario, X_WC_estimate,
                                    ObservationParams(strategy=strategy, feature=feature, scan=scan),
                                    meshcat=meshcat)
    start = time.perf_counter()
    record = simulate(obs, on_publish=on_publish)
    summary = record.summary(strategy)
    summary["wall_time_sec"] = time.perf_counter() - start
    return summary, record, obs


def run_scanning_protocol(out_dir, *, scenario: Scenario, feature: str = "label",
                          scan: ScanParams = ScanParams(), strategies=(1, 2, 3)) -> dict:
    """Calibrate, scan with each strategy, write the run folder; return the results dict."""
    validate_scenario(scenario)
    for s in strategies:
        if s not in STRATEGIES:
            raise ValueError(f"strategy must be 1, 2 or 3, got {s!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    station = MakeStation(scenario)
    hand_eye = calibrate_hand_eye_empty(scenario, out / "hand_eye_empty_hand", seed=scenario.seed)
    hand_eye.write(out / "hand_eye.json")
    entries, directions = [], {}
    for s in strategies:
        summary, record, _ = run_strategy(scenario, hand_eye.pose(), s, feature=feature, scan=scan)
        entries.append(summary)
        directions[s] = record.directions
        az, el = azimuth_elevation(record.directions)
        np.savetxt(out / f"directions_{s}.csv", np.c_[record.directions, np.degrees(az), np.degrees(el)],
                   delimiter=",", header="x,y,z,azimuth_deg,elevation_deg", comments="", fmt="%.6f")
        print(f"strategy {s}: coverage {summary['coverage_fraction']:.3f}, "
              f"azimuth range {summary['azimuth_range_deg']:.0f} deg, "
              f"elevation range {summary['elevation_range_deg']:.0f} deg, {summary['duration_sec']:.1f} s")
    results = {
        "scenario": dc.asdict(scenario),
        "object": station.object_spec.name,
        "feature": feature,
        "scan": dc.asdict(scan),
        "hand_eye": {k: v for k, v in dc.asdict(hand_eye).items() if k != "X_WC"},
        "strategies": entries,
    }
    (out / "results.json").write_text(json.dumps(results, indent=2))
    (out / "table.md").write_text(format_table(entries, results["object"]))
    plot_view_directions(out / "view_directions.png", directions)
    return results


def format_table(entries, object_name) -> str:
    """A Markdown table of the strategies' summaries."""
    header = "| " + " | ".join(TABLE_COLUMNS) + " |"
    lines = [f"Scanning comparison (Sec. 5.1), object {object_name}", "", header,
             "|" + "---|" * len(TABLE_COLUMNS)]
    for e in entries:
        cells = []
        for c in TABLE_COLUMNS:
            v = e[c]
            cells.append(STRATEGY_NAMES[v] if c == "strategy" else (f"{v:.3f}" if isinstance(v, float) else str(v)))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_view_directions(path, directions: dict) -> Path:
    """Fig. 9: (a) view directions on the sphere, (b) in the azimuth/elevation plane."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(10, 4.4))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    u, v = np.mgrid[0:2 * np.pi:30j, 0:np.pi:15j]
    ax3.plot_wireframe(np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v), color="0.85", lw=0.4)
    colours = {1: "tab:red", 2: "tab:orange", 3: "tab:blue"}
    for s, d in directions.items():
        if len(d) == 0:
            continue
        # plot with the initial direction (+z of the view frame) pointing at the viewer
        ax3.plot(d[:, 0], d[:, 2], -d[:, 1], ".", ms=1.5, color=colours.get(s), label=f"strategy {s}")
        az, el = azimuth_elevation(d)
        ax2.plot(np.degrees(az), np.degrees(el), ".", ms=1.5, color=colours.get(s), label=f"strategy {s}")
    ax3.set_title("(a) direction of view on the sphere")
    ax3.set_box_aspect((1, 1, 1))
    ax3.set_xlabel("x (image u)")
    ax3.set_ylabel("z (initial view)")
    ax3.set_zlabel("-y (image up)")
    ax2.set_title("(b) azimuth / elevation")
    ax2.set_xlabel("azimuth (deg)")
    ax2.set_ylabel("elevation (deg)")
    ax2.set_xlim(-180, 180)
    ax2.set_ylim(-90, 90)
    ax2.grid(True, lw=0.3)
    ax2.legend(loc="lower right", markerscale=6, fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
