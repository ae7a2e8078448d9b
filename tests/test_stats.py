"""Wilson intervals and McNemar's exact test of the protocol tables, against hand values."""

import math

import pytest

from av_drake.batch.report import paired_comparison_table
from av_drake.batch.stats import mcnemar_exact, paired_comparisons, rate_with_interval, wilson_interval


def _wilson_by_hand(k, n, z=1.959963984540054):
    """The closed form of the Wilson score interval."""
    centre = (k + z * z / 2) / (n + z * z)
    half = z / (n + z * z) * math.sqrt(k * (n - k) / n + z * z / 4)
    return centre - half, centre + half


@pytest.mark.parametrize("k, n", [(7, 10), (0, 6), (6, 6), (24, 36), (40, 90)])
def test_wilson_interval_matches_the_closed_form(k, n):
    assert wilson_interval(k, n) == pytest.approx(_wilson_by_hand(k, n), abs=1e-9)


def test_wilson_interval_reference_value():
    # 7 of 10: (0.3968, 0.8922) (Wilson 1927; e.g. Brown, Cai & DasGupta 2001).
    lo, hi = wilson_interval(7, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.3968, 0.8922)
    assert rate_with_interval([True] * 7 + [False] * 3) == "70.0 [39.7, 89.2]"


@pytest.mark.parametrize("k, n", [(-1, 5), (6, 5), (0, 0), (1.0, 5)])
def test_wilson_interval_rejects_bad_counts(k, n):
    with pytest.raises(ValueError, match="wilson_interval"):
        wilson_interval(k, n)


def test_mcnemar_exact_matches_the_binomial_by_hand():
    # 10 pairs: 3 both, 1 only a, 5 only b, 1 neither -> p = 2 * P(X <= 1 | 6, 1/2) = 14/64.
    pairs = [(True, True)] * 3 + [(True, False)] + [(False, True)] * 5 + [(False, False)]
    result = mcnemar_exact(pairs)
    assert result == {"n": 10, "a_only": 1, "b_only": 5, "p_value": pytest.approx(14 / 64)}
    assert mcnemar_exact([(False, True)] * 7)["p_value"] == pytest.approx(2 / 128)
    assert mcnemar_exact([(True, True), (False, False)])["p_value"] == 1.0


def test_paired_comparisons_pair_runs_by_condition():
    runs = [dict(obj=o, angle=a, method=m, ok=ok) for o, a, m, ok in [
        ("box", 0, "nn_esc", True), ("box", 0, "passive", False),
        ("box", 60, "nn_esc", True), ("box", 60, "passive", True),
        ("mug", 0, "nn_esc", False), ("mug", 0, "passive", True),
        ("mug", 60, "nn_esc", True),  # no baseline run: left out
    ]]
    (row,) = paired_comparisons(runs, method_key="method", pair_keys=("obj", "angle"), outcome=lambda r: r["ok"],
                                reference="nn_esc", others=["passive"])
    assert (row["n"], row["a_only"], row["b_only"]) == (3, 1, 1)
    assert row["p_value"] == pytest.approx(1.0)
    table = paired_comparison_table([row], reference="nn_esc", outcome="grasped")
    assert "McNemar exact p" in table and "| passive" in table and "only the baseline: grasped" in table
    named = paired_comparison_table([row], reference="a", outcome="won", other_label="b")
    assert "only a: won" in named and "only b: won" in named and "the baseline" not in named


def test_paired_comparisons_pair_replicates_by_seed_and_refuse_a_silent_overwrite():
    # Two batches of different base seeds pooled: the same condition twice, told apart by the seed.
    runs = [dict(obj="box", seed=s, method=m, ok=ok) for s, m, ok in [
        (1, "nn_esc", True), (1, "sweep", False), (2, "nn_esc", False), (2, "sweep", False),
        (3, "nn_esc", True), (3, "sweep", True)]]
    (row,) = paired_comparisons(runs, method_key="method", pair_keys=("obj", "seed"), outcome=lambda r: r["ok"],
                                reference="nn_esc", others=["sweep"])
    assert (row["n"], row["a_only"], row["b_only"]) == (3, 1, 0)
    # Without the seed the replicates collide: an error naming the keys, not the last run kept.
    with pytest.raises(ValueError, match="two nn_esc runs with the same obj"):
        paired_comparisons(runs, method_key="method", pair_keys=("obj",), outcome=lambda r: r["ok"],
                           reference="nn_esc", others=["sweep"])


def test_the_protocol_tables_pair_pooled_batches_run_for_run():
    from av_drake.grasping.protocol import PAIR_KEYS as GRASP_PAIR_KEYS
    from av_drake.recognition.protocol import PAIR_KEYS, protocol_table

    assert "seed" in PAIR_KEYS and "seed" in GRASP_PAIR_KEYS
    lines = [dict(object="box", platform_angle_deg=0, occlusion=True, lighting="nominal", seed=seed,
                  optimizer=method, success=ok, initial_success=False, correct_final=ok, time_to_95=5.0 if ok else None,
                  steps_past_bound=0, error=None)
             for seed in (11, 12) for method, ok in (("nn_esc", True), ("viewpoint_sweep", seed == 12))]
    row = next(line for line in protocol_table(lines).splitlines()
               if line.startswith("| occlusion") and "viewpoint_sweep" in line and line.count("|") == 7)
    assert [c.strip() for c in row.split("|")[3:6]] == ["2", "1", "0"]  # 2 pairs, 1 only NN-ESC
    # A folder may pool time budgets (the report warns): the same condition and seed at another
    # budget is another pair, not an error; lines without the key were made at 30 s.
    shorter = [dict(line, duration_sec=20.0, success=False) for line in lines]
    old = [{k: v for k, v in line.items() if k != "duration_sec"} for line in lines]
    row = next(line for line in protocol_table(old + shorter).splitlines()
               if line.startswith("| occlusion") and "viewpoint_sweep" in line and line.count("|") == 7)
    assert [c.strip() for c in row.split("|")[3:6]] == ["4", "1", "0"]
    # The grasping table likewise pairs on the seed, the search budget and the initial-view rule.
    from av_drake.grasping.protocol import grasp_protocol_table

    runs = [dict(object="box", orientation_deg=0.0, initial_pose=0, seed=5, optimizer=m, success=ok,
                 final_valid=True, final_quality=1.0, **extra)
            for extra in ({}, {"initial_views": "hard", "optimize_budget_sec": 90.0})
            for m, ok in (("nn_esc", True), ("passive", False))]
    row = next(line for line in grasp_protocol_table(runs, paper=False).splitlines()
               if line.startswith("| all objects"))
    assert [c.strip() for c in row.split("|")[3:6]] == ["2", "2", "0"]  # 2 pairs, both only NN-ESC
