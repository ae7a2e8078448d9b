"""The grasp-quality study (bins, ROC AUC) and the rule for hard initial views (pure parts)."""

import argparse

import numpy as np
import pytest

from av_drake.grasping import cli as gr_cli
from av_drake.grasping.params import GraspingParams
from av_drake.grasping.quality_study import quality_report, quality_study_jobs, roc_auc
from av_drake.grasping.views import pick_hard_views, view_grid
from av_drake.paths import default_grasp_object_set


def test_view_grid_lies_inside_the_search_workspace():
    p = GraspingParams()
    views = view_grid(p)
    assert len(views) == 20
    az = np.array([v[0] for v in views])
    el = np.array([v[1] for v in views])
    assert np.all(np.abs(az - p.initial_azimuth_deg) <= p.azimuth_half_range_deg - 10 + 1e-9)
    assert el.min() == pytest.approx(p.elevation_limits_deg[0] + 5) and el.max() == pytest.approx(
        p.elevation_limits_deg[1] - 5)


def _score(az, el, q, valid=True, reachable=True):
    return dict(azimuth=az, elevation=el, quality=q if reachable else None, valid=valid, reachable=reachable)


def test_hard_views_are_the_lowest_quality_reachable_views_apart_in_azimuth():
    scores = [_score(130, 40, -50.0, reachable=False),  # lowest, but the arm cannot get there
              _score(180, 40, -10.0, valid=False),  # no grasp at all (the invalid quality): the lowest
              _score(155, 40, 0.5), _score(160, 50, 0.6),  # too close to each other
              _score(230, 60, 2.0), _score(100, 40, 3.0)]
    # (180, 230) are only 50 deg apart; of the pairs 60 deg apart (180, 100) has the lowest sum.
    assert pick_hard_views(scores, 2, 60.0) == [(180, 40), (100, 40)]
    # 100 deg apart only (230, 100) is left.
    assert pick_hard_views(scores, 2, 100.0) == [(230, 60), (100, 40)]
    assert pick_hard_views(scores, 1, 60.0) == [(180, 40)]
    # Equal qualities: the first pair in grid order.
    assert pick_hard_views([_score(150, 40, -1.0, False), _score(230, 40, -1.0, False),
                            _score(240, 40, -1.0, False)], 2) == [(150, 40), (230, 40)]
    with pytest.raises(ValueError, match="reachable views"):
        pick_hard_views([_score(150, 40, 1.0), _score(170, 40, 2.0)], 2, 60.0)


def test_quality_report_bins_auc_and_counts():
    runs = []
    for k in range(20):  # quality k: the upper half held, plus one low exception
        runs.append(dict(object="a" if k % 2 else "b", final_valid=True, final_phase="done", final_quality=float(k),
                         success=k >= 10 or k == 3, physics_error=None, grasp_terms=[k, 1.0, 0.0], error=None))
    runs.append(dict(object="a", final_valid=False, final_phase="failed", final_quality=-1.0, success=False,
                     physics_error=None, error=None))
    text = quality_report(runs, bins=4)
    assert "21 grasps" in text and "20 executed, 1 rejected" in text and "0 ended in a diverged" in text
    rows = [[c.strip() for c in line.split("|")[1:-1]] for line in text.splitlines() if line.startswith("|")][2:]
    assert rows == [["1", "0.00 ... 4.00", "5", "1/5 (20%)"], ["2", "5.00 ... 9.00", "5", "0/5 (0%)"],
                    ["3", "10.00 ... 14.00", "5", "5/5 (100%)"], ["4", "15.00 ... 19.00", "5", "5/5 (100%)"]]
    expected = roc_auc([k >= 10 or k == 3 for k in range(20)], list(range(20)))
    assert f"ROC AUC of the quality vs the hold (executed grasps): {expected:.3f}" in text
    assert 0.9 < expected < 1.0
    assert roc_auc([True, True], [1.0, 2.0]) is None


def test_quality_study_jobs_are_seeded_and_cover_the_set():
    a = quality_study_jobs(default_grasp_object_set(), 12, 3)
    b = quality_study_jobs(default_grasp_object_set(), 12, 3)
    c = quality_study_jobs(default_grasp_object_set(), 12, 4)
    assert a == b and a != c
    assert len({j["object"] for j in a}) == 6 and {j["optimizer"] for j in a} == {"passive"}
    p = GraspingParams()
    for j in a:
        az, el = j["initial_view"]
        assert abs(az - p.initial_azimuth_deg) < p.azimuth_half_range_deg
        assert p.elevation_limits_deg[0] < el < p.elevation_limits_deg[1]
    with pytest.raises(ValueError, match="--grasps"):
        quality_study_jobs(default_grasp_object_set(), 0, 3)


@pytest.mark.parametrize("argv, match", [(["--grasps", "0"], "--grasps"), (["--bins", "0"], "--bins"),
                                         (["--only", "teapot"], "teapot")])
def test_quality_command_rejects_bad_input(argv, match, tmp_path):
    parser = argparse.ArgumentParser()
    gr_cli.add_quality_arguments(parser)
    args = parser.parse_args(["--out", str(tmp_path / "q")] + argv)
    with pytest.raises(ValueError, match=match):
        gr_cli.quality_from_args(args)
    assert not (tmp_path / "q" / "results.jsonl").exists()


# --- physics ---------------------------------------------------------------------------

def test_quality_ranking_agrees_with_the_physics_on_fixed_grasps():
    """Two fixed passive grasps of the box, shortened (0.5 s hold, 7 cm lift), with the opening
    allowed up to 10 cm.  Seen from (150, 35) deg the best pair lies across the 10 cm side
    seen obliquely, 10.5 cm apart in the world: executed (before the world-width check) it
    was dropped; now the scorer rejects it (its graded quality is below the invalid one) and
    it is never executed.  From (180, 35) deg the grasp (9.2 cm) is valid, executed and held."""
    from av_drake.grasping.run import run_grasping
    from av_drake.station import Scenario

    short = dict(optimizer="passive", hold_sec=0.5, lift_height=0.07, success_height=0.04, settle_sec=0.1,
                 standoff=0.06, close_sec=0.6, max_opening=0.10, pregrasp_margin=0.016)
    runs = []
    # The ceiling grasp cell (cells.GRASP_CELL), the box unturned, two views 30 deg apart.
    for angle, view in ((0.0, (150.0, 35.0)), (0.0, (180.0, 35.0))):
        s = run_grasping(Scenario(object_set=str(default_grasp_object_set()), object="box",
                                  platform_angle_deg=angle), GraspingParams(initial_view=view, **short))
        assert s["physics_error"] is None
        runs.append(s)
    low, high = sorted(runs, key=lambda s: s["final_quality"])
    assert not low["final_valid"] and low["final_quality"] < GraspingParams().grasp.invalid_quality
    assert low["final_phase"] == "failed" and low["object_lift"] < 0.01  # never executed
    assert high["final_valid"] and high["final_quality"] > 0.5
    assert high["success"] and not low["success"]


def _lines(jobs, **result):
    import json
    return "".join(json.dumps(dict(j, run_id=f"r{i}", success=True, final_valid=True, final_phase="done",
                                   final_quality=1.0, physics_error=None, error=None, **result)) + "\n"
                   for i, j in enumerate(jobs))


def test_a_quality_folder_holds_one_study(tmp_path):
    from av_drake.grasping import quality_study as qs

    path = default_grasp_object_set()
    (tmp_path / "results.jsonl").write_text(_lines(quality_study_jobs(path, 6, 3)))
    # The same study, fewer or more grasps: fine (a study's first grasps are a longer one's).
    qs.check_folder_study(tmp_path, path, lambda n: quality_study_jobs(path, max(n, 2), 3))
    qs.check_folder_study(tmp_path, path, lambda n: quality_study_jobs(path, max(n, 9), 3))
    # Its lines made in another clone (another path): the same study.
    moved = [dict(j, object_set="/elsewhere/models/grasp_objects/objects.yaml") for j in quality_study_jobs(path, 6, 3)]
    (tmp_path / "results.jsonl").write_text(_lines(moved))
    qs.check_folder_study(tmp_path, path, lambda n: quality_study_jobs(path, max(n, 6), 3))
    # Another seed: refused, before anything runs.
    with pytest.raises(ValueError, match="another study"):
        qs.check_folder_study(tmp_path, path, lambda n: quality_study_jobs(path, max(n, 2), 4))
    with pytest.raises(ValueError, match="another study"):
        qs.run_quality_study(tmp_path, grasps=2, seed=4)


def test_quality_report_only_counts_each_grasp_once_and_names_the_study(tmp_path):
    from av_drake.grasping import quality_study as qs

    path = default_grasp_object_set()
    jobs = quality_study_jobs(path, 4, 0)
    # The first two again, from another clone (other run ids): counted once.
    again = [dict(j, object_set="/elsewhere/models/grasp_objects/objects.yaml") for j in jobs[:2]]
    (tmp_path / "results.jsonl").write_text(_lines(jobs) + _lines(again).replace('"r', '"s'))
    (tmp_path / "study.json").write_text('{"object_set": "models/grasp_objects/objects.yaml", "seed": 0, "grasps": 4}')
    text = qs.write_quality_report(tmp_path)
    assert "4 grasps from random views" in text
    assert "`--grasps 4 --seed 0`" in text and "models/grasp_objects/objects.yaml" in text
