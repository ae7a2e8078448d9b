"""A small, reasoned set of alternative UR5 cells, each mapped with ``tools/reach_map.py``.

Why these candidates (UR5: shoulder 0.089 m above the base, upper arm 0.425 m, forearm
0.392 m, wrist offsets 0.109 / 0.095 / 0.082 m; the webcam 0.025 m in front of the flange):
a camera on the viewsphere looking at the centre has its wrist *behind* it, about
``radius + 0.11`` m from the centre.  To look at the far side of the object the wrist must
reach past the object, so the object must sit near the shoulder; to look at the near side
the arm must not fold into the table or itself, so the shoulder should be *above* the
object, reaching down around it.  Hence the families below:

- ``platform``: the platform nearer the base (the far side comes within reach).
- ``pedestal``: the UR5 raised on a pedestal (shoulder above the object), with the
  platform nearer.
- ``radius``: a smaller sphere (the wrist's circle shrinks with it).
- ``mount``: the webcam tilted on the wrist, so the wrist need not sit straight behind it.
- ``tilted`` / ``inverted``: an angled or a ceiling (upside-down) mount above the table.

Each candidate gets a PNG and a JSON in ``--out`` and a row in ``--out/table.md``:
reached fraction of the upper hemisphere, elevations reached, the largest azimuth gap at
elevation 10-60 deg (the side views) and whether the cell is physically sane: the platform
disc (radius 0.12 m) on the table top (1.4 x 1.0 m centred at the origin) and the tallest
object of the set (`--objects`; 0.25 m for the built-in set) inside the camera's vertical field of
view (45 deg) at that radius.

    python tools/reach_search.py --out /tmp/reach_search [--only NAME ...] [--objects FILE]
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reach_map import Cell, Limits, run  # noqa: E402

TABLE_HALF = (0.7, 0.5)
PLATFORM_RADIUS = 0.12
FOV_Y_DEG = 45.0

CANDIDATES = [
    # name, family, Cell overrides
    ("current", "before", {}),
    ("platform_0.50", "platform", dict(platform_xy=(0.50, 0.0))),
    ("platform_0.40", "platform", dict(platform_xy=(0.40, 0.0))),
    ("radius_0.30", "radius", dict(radius=0.30)),
    ("mount_tilt_-30", "mount", dict(mount_rpy=(-30.0, 0.0, 0.0))),
    ("mount_tilt_+30", "mount", dict(mount_rpy=(30.0, 0.0, 0.0))),
    ("pedestal_0.20_x0.50", "pedestal", dict(base_xyz=(0.0, 0.0, 0.20), platform_xy=(0.50, 0.0))),
    ("pedestal_0.20_x0.40", "pedestal", dict(base_xyz=(0.0, 0.0, 0.20), platform_xy=(0.40, 0.0))),
    ("pedestal_0.30_x0.45", "pedestal", dict(base_xyz=(0.0, 0.0, 0.30), platform_xy=(0.45, 0.0))),
    ("pedestal_0.30_x0.35", "pedestal", dict(base_xyz=(0.0, 0.0, 0.30), platform_xy=(0.35, 0.0))),
    ("pedestal_0.40_x0.40", "pedestal", dict(base_xyz=(0.0, 0.0, 0.40), platform_xy=(0.40, 0.0))),
    ("pedestal_0.50_x0.35", "pedestal", dict(base_xyz=(0.0, 0.0, 0.50), platform_xy=(0.35, 0.0))),
    ("pedestal_0.50_x0.25", "pedestal", dict(base_xyz=(0.0, 0.0, 0.50), platform_xy=(0.25, 0.0))),
    ("pedestal_0.40_x0.40_r0.30", "pedestal+radius",
     dict(base_xyz=(0.0, 0.0, 0.40), platform_xy=(0.40, 0.0), radius=0.30)),
    ("tilted_45_h0.30_x0.45", "tilted",
     dict(base_xyz=(0.0, 0.0, 0.30), base_rpy=(0.0, 45.0, 0.0), platform_xy=(0.45, 0.0))),
    ("inverted_h0.90_x0.30", "inverted",
     dict(base_xyz=(0.0, 0.0, 0.90), base_rpy=(180.0, 0.0, 0.0), platform_xy=(0.30, 0.0))),
    ("inverted_h0.80_x0.20", "inverted",
     dict(base_xyz=(0.0, 0.0, 0.80), base_rpy=(180.0, 0.0, 0.0), platform_xy=(0.20, 0.0))),
    # Ceiling mount with the pan axis through the object: the robot's body is above the
    # object (it blocks only the top cap), and the pan joint alone circles the azimuth.
    ("inverted_h0.75_x0.00", "inverted above", dict(base_xyz=(0.0, 0.0, 0.75), base_rpy=(180.0, 0.0, 0.0),
                                                    platform_xy=(0.0, 0.0))),
    ("inverted_h0.85_x0.00", "inverted above", dict(base_xyz=(0.0, 0.0, 0.85), base_rpy=(180.0, 0.0, 0.0),
                                                    platform_xy=(0.0, 0.0))),
    ("inverted_h0.95_x0.00", "inverted above", dict(base_xyz=(0.0, 0.0, 0.95), base_rpy=(180.0, 0.0, 0.0),
                                                    platform_xy=(0.0, 0.0))),
    ("inverted_h0.85_x0.10", "inverted above", dict(base_xyz=(0.0, 0.0, 0.85), base_rpy=(180.0, 0.0, 0.0),
                                                    platform_xy=(0.10, 0.0))),
    # Tilting the webcam outwards helped the current cell (mount_tilt_+30): more of it on
    # the best upright cells.
    ("pedestal_0.20_x0.40_tilt+45", "pedestal+mount", dict(base_xyz=(0.0, 0.0, 0.20), platform_xy=(0.40, 0.0),
                                                          mount_rpy=(45.0, 0.0, 0.0))),
    ("pedestal_0.30_x0.40_tilt+45", "pedestal+mount", dict(base_xyz=(0.0, 0.0, 0.30), platform_xy=(0.40, 0.0),
                                                          mount_rpy=(45.0, 0.0, 0.0))),
    ("table_x0.45_tilt+45", "mount", dict(platform_xy=(0.45, 0.0), mount_rpy=(45.0, 0.0, 0.0))),
    # The inverted mount's height window (shoulder 0.6-0.72 m above the sphere centre did
    # best; built-in centres lie 0.075-0.155 m above the table): a height for every object.
    ("inverted_h0.87_x0.00", "inverted above", dict(base_xyz=(0.0, 0.0, 0.87), base_rpy=(180.0, 0.0, 0.0),
                                                    platform_xy=(0.0, 0.0), home_az=180.0)),
    ("inverted_h0.87_x0.00_match_box", "check", dict(base_xyz=(0.0, 0.0, 0.87), base_rpy=(180.0, 0.0, 0.0),
                                                     platform_xy=(0.0, 0.0), home_az=180.0, object="match_box")),
    ("inverted_h0.87_x0.00_soup_can", "check", dict(base_xyz=(0.0, 0.0, 0.87), base_rpy=(180.0, 0.0, 0.0),
                                                    platform_xy=(0.0, 0.0), home_az=180.0, object="soup_can")),
    # Low objects miss the el-0 row (the wrist meets the table): a riser under the platform
    # with the mount raised by as much.
    ("inverted_h0.95_riser0.08_soup_can", "check", dict(base_xyz=(0.0, 0.0, 0.95), base_rpy=(180.0, 0.0, 0.0),
                                                        platform_xy=(0.0, 0.0), platform_z=0.08, home_az=180.0,
                                                        object="soup_can")),
    ("inverted_h0.95_riser0.08", "check", dict(base_xyz=(0.0, 0.0, 0.95), base_rpy=(180.0, 0.0, 0.0),
                                               platform_xy=(0.0, 0.0), platform_z=0.08, home_az=180.0)),
    # Checks of the best cell: the home view the pipeline uses today (az 180), the lowest
    # built-in objects (centre 0.075 m above the table instead of 0.155), a higher mount,
    # the sphere radius; and the best upright cell with the camera tilted on the wrist.
    ("inverted_h0.95_x0.00_az180", "check", dict(base_xyz=(0.0, 0.0, 0.95), base_rpy=(180.0, 0.0, 0.0),
                                                 platform_xy=(0.0, 0.0), home_az=180.0)),
    ("inverted_h0.95_x0.00_match_box", "check", dict(base_xyz=(0.0, 0.0, 0.95), base_rpy=(180.0, 0.0, 0.0),
                                                     platform_xy=(0.0, 0.0), home_az=180.0, object="match_box")),
    ("inverted_h1.05_x0.00", "check", dict(base_xyz=(0.0, 0.0, 1.05), base_rpy=(180.0, 0.0, 0.0),
                                           platform_xy=(0.0, 0.0), home_az=180.0)),
    ("inverted_h0.95_x0.00_r0.30", "check", dict(base_xyz=(0.0, 0.0, 0.95), base_rpy=(180.0, 0.0, 0.0),
                                                 platform_xy=(0.0, 0.0), home_az=180.0, radius=0.30)),
    ("inverted_h0.95_x0.00_r0.40", "check", dict(base_xyz=(0.0, 0.0, 0.95), base_rpy=(180.0, 0.0, 0.0),
                                                 platform_xy=(0.0, 0.0), home_az=180.0, radius=0.40)),
    ("pedestal_0.20_x0.40_tilt+30", "pedestal+mount", dict(base_xyz=(0.0, 0.0, 0.20), platform_xy=(0.40, 0.0),
                                                          mount_rpy=(30.0, 0.0, 0.0))),
]


# Further home views tried when the near side at 45 deg is blocked (az rel. near side, el).
HOMES = [(0.0, 70.0), (90.0, 45.0), (-90.0, 45.0), (180.0, 45.0)]


def platform_on_table(cell: Cell) -> bool:
    x, y = cell.platform_xy
    return abs(x) + PLATFORM_RADIUS <= TABLE_HALF[0] and abs(y) + PLATFORM_RADIUS <= TABLE_HALF[1]


def tallest_object(objects: str = "") -> float:
    """Height (m) of the object set's tallest object (0.25 m for the built-in set)."""
    from av_drake.paths import builtin_object_set
    from av_drake.station.objects import load_object_set, mesh_bounds

    return max(float((hi - lo)[2]) for lo, hi in map(mesh_bounds, load_object_set(objects or builtin_object_set())))


def object_fits(cell: Cell, tallest: float) -> bool:
    return tallest <= 2.0 * cell.radius * np.tan(np.deg2rad(FOV_Y_DEG / 2.0))


def _view_text(r):
    vc = r.get("view_check")
    if not vc:
        return "not rendered"
    return (f"{vc['object_cut_by_border']}/{vc['views']} cut, robot > 1% in {vc['robot_in_view_over_1pct']}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--only", nargs="*", default=None, help="candidate names to run")
    p.add_argument("--branches", type=int, default=8, help="random IK seeds for the home view")
    p.add_argument("--render-check", action="store_true", help="render the label image at each reached view")
    p.add_argument("--objects", default="", help="object-set YAML (default: the built-in set); the candidates "
                                                 "that name an object of the built-in set use the set's first")
    a = p.parse_args(argv)
    names = [name for name, _, _ in CANDIDATES]
    unknown = [n for n in (a.only or []) if n not in names]
    if unknown:
        p.error(f"--only: unknown candidates {unknown}; use some of {names}")
    if a.branches < 0:
        p.error(f"--branches must be >= 0, got {a.branches}")
    try:
        tallest = tallest_object(a.objects)
    except ValueError as e:
        p.error(str(e))
    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, family, overrides in CANDIDATES:
        if a.only and name not in a.only:
            continue
        if a.objects:
            overrides = dict(overrides, objects=a.objects, object="")
        cell = dc.replace(Cell(), **overrides)
        print(f"\n== {name} ({family}): {overrides}", flush=True)
        r = run(cell, Limits(), a.out, name=name, title=name, branches=a.branches, homes=HOMES,
                render=a.render_check)
        if "error" in r:
            rows.append(f"| {name} | {family} | error: {r['error']} | | | | | | |")
            continue
        els = r["elevations_reached"] or [float("nan")]
        rows.append(
            f"| {name} | {family} | {100 * r['fraction_upper_hemisphere']:.1f}% | "
            f"{r['home_view'][0]:.0f}/{r['home_view'][1]:.0f} | "
            f"{min(els):.0f}-{max(els):.0f} | {r['side_gap_deg']:.0f} | "
            f"{'yes' if platform_on_table(cell) else 'NO'} | {'yes' if object_fits(cell, tallest) else 'NO'} | "
            f"{_view_text(r)} |")
    header = ("| candidate | family | reached (upper hemisphere) | home view az/el | elevations reached (deg) | "
              "largest azimuth gap at el 10-60 (deg) | platform on table | tallest object < vertical field | "
              "reached views: object cut by the image border, robot in view |\n"
              "|---|---|---|---|---|---|---|---|---|")
    table = header + "\n" + "\n".join(rows) + "\n"
    (a.out / "table.md").write_text(table)
    print("\n" + table)


if __name__ == "__main__":
    sys.exit(main())
