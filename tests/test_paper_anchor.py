import math

import numpy as np
import pytest
from scipy import stats

from bench_critic.reports.paper_anchor import (
    VERDICTS,
    arm_summary,
    compare_arms,
    parse_results,
    permutation_p_unpaired,
    permutation_power,
    plans_needed,
    read_results,
    tost_welch,
    unpaired_difference,
    verdict,
)

GOOD = ("naive_goal_goal0_run4_plan: 0.0, 0.0\n"
        "naive_goal_goal0_run3_plan: 100.0, 100.0\n"
        "naive_goal_goal2_run1_plan: 100.0, 50.0\n")


def test_parser_reads_a_good_file(tmp_path):
    path = tmp_path / "naive_goal.txt"
    path.write_text(GOOD)
    plans = read_results(path)
    assert [p.name for p in plans] == ["naive_goal_goal0_run4_plan", "naive_goal_goal0_run3_plan",
                                       "naive_goal_goal2_run1_plan"]
    assert [(p.goal, p.run, p.line) for p in plans] == [(0, 4, 1), (0, 3, 2), (2, 1, 3)]
    assert [p.reached_pct for p in plans] == [0.0, 100.0, 50.0]
    assert plans[2].not_failed_pct == 100.0
    assert all(p.file == str(path) for p in plans)


def test_parser_accepts_an_empty_file(tmp_path):
    path = tmp_path / "naive_withCriticPredict.txt"
    path.write_text("")
    assert read_results(path) == []


@pytest.mark.parametrize("bad, why", [
    ("naive_goal_goal0_run5_plan: 100.0 0.0", "expected '<name>: <% not failed>, <% reached>'"),
    ("naive_goal_goal0_run5_plan: 100.0, ", "expected"),
    ("naive_goal_goal0_run5_plan: 100.0, 120.0", "outside [0, 100]"),
    ("naive_goal_goal0_run5: 100.0, 0.0", "_goal<k>_run<r>_plan"),
    ("naive_goal_goal0_run4_plan: 10.0, 0.0", "already given on line 1"),
    ("naive_withCriticCost_goal0_run5_plan: 10.0, 0.0", "does not start with 'naive_goal'"),
    ("", "expected"),
])
def test_parser_error_names_the_file_and_the_line(tmp_path, bad, why):
    path = tmp_path / "naive_goal.txt"
    path.write_text(GOOD.replace("naive_goal_goal0_run3_plan: 100.0, 100.0", bad))
    with pytest.raises(ValueError) as err:
        read_results(path)
    assert f"{path}, line 2" in str(err.value)
    assert why in str(err.value)


def test_parser_prefix_check_can_be_turned_off():
    plans = parse_results("other_goal1_run0_plan: 50.0, 50.0\n", "somewhere/naive_goal.txt", prefix=None)
    assert plans[0].goal == 1


def test_permutation_p_exact_on_a_case_counted_by_hand():
    # Pooled 1, 2, 3, 4 split into pairs: the 6 splits give |difference| 2, 1, 0, 0, 1, 2; observed 2 -> 2/6.
    p, method = permutation_p_unpaired([1, 2], [3, 4])
    assert method == "exact"
    assert p == pytest.approx(1 / 3)
    # Three zeros against three ones: only the observed split and its mirror are as extreme, of C(6, 3) = 20.
    p, _ = permutation_p_unpaired([0, 0, 0], [1, 1, 1])
    assert p == pytest.approx(2 / 20)


def test_permutation_p_is_scipys_exact_test_of_the_absolute_difference():
    a, b = [0, 100, 0, 100, 100, 100, 0, 90], [100, 10, 0, 100, 0]
    ours, method = permutation_p_unpaired(a, b)
    ref = stats.permutation_test((a, b), lambda x, y, axis: np.abs(x.mean(axis=axis) - y.mean(axis=axis)),
                                 permutation_type="independent", n_resamples=np.inf, vectorized=True,
                                 alternative="greater")
    assert method == "exact"
    assert ours == pytest.approx(ref.pvalue)


def test_permutation_p_falls_back_to_seeded_monte_carlo():
    rng = np.random.default_rng(3)
    a, b = rng.normal(0, 1, 30), rng.normal(1.5, 1, 30)
    p1, method = permutation_p_unpaired(a, b, resamples=2000, seed=5)
    p2, _ = permutation_p_unpaired(a, b, resamples=2000, seed=5)
    assert method == "monte carlo"
    assert p1 == p2
    assert 0 < p1 < 0.01  # never 0: (hits + 1) / (R + 1)


def test_tost_declares_clearly_equivalent_data_equivalent():
    a = np.r_[48.0, 50, 52].repeat(10)
    b = np.r_[49.0, 51, 50].repeat(10)
    r = tost_welch(a, b, margin=10)
    assert r["equivalent"]
    assert r["p"] < 0.001
    assert -10 < r["ci_low"] < r["ci_high"] < 10


def test_tost_does_not_declare_clearly_different_or_too_noisy_data_equivalent():
    different = tost_welch([80, 90, 100, 90, 85], [0, 10, 5, 0, 10], margin=10)
    assert not different["equivalent"] and different["p"] > 0.5
    noisy = tost_welch([0, 100, 0, 100], [100, 0, 100, 0], margin=10)  # equal means, far too few plans
    assert noisy["diff"] == 0 and not noisy["equivalent"]


def test_tost_with_no_spread_knows_the_difference():
    assert tost_welch([5, 5, 5], [0, 0, 0], margin=10)["equivalent"]
    assert not tost_welch([50, 50, 50], [0, 0, 0], margin=10)["equivalent"]


def test_verdict_categories():
    assert verdict(30.0, 0.01, False) == "better"
    assert verdict(-30.0, 0.01, False) == "worse"
    assert verdict(1.0, 0.6, True) == "equivalent"
    assert verdict(30.0, 0.2, False) == "undecided"
    assert verdict(2.0, 0.001, True) == "better"  # a decided difference inside the margin is still one
    assert set(VERDICTS) == {"better", "worse", "equivalent", "undecided"}


def test_compare_arms_reaches_each_verdict():
    rng = np.random.default_rng(0)
    high, low = np.clip(rng.normal(90, 5, 20), 0, 100), np.clip(rng.normal(20, 5, 20), 0, 100)
    assert compare_arms(high, low)["verdict"] == "better"
    assert compare_arms(low, high)["verdict"] == "worse"
    same_a, same_b = rng.normal(50, 2, 40), rng.normal(50, 2, 40)
    assert compare_arms(same_a, same_b)["verdict"] == "equivalent"
    r = compare_arms([0, 100, 0, 100, 100], [0, 0, 100, 0, 0])
    assert r["verdict"] == "undecided"
    assert r["plans_needed"] is None or r["plans_needed"] > 5


def test_bootstraps_are_deterministic_under_a_seed_and_bracket_the_estimate():
    a, b = [0, 100, 0, 100, 100, 100, 0, 90], [0, 0, 0, 0, 30, 10, 0, 100]
    first = unpaired_difference(a, b, seed=11)
    assert unpaired_difference(a, b, seed=11) == first
    assert unpaired_difference(a, b, seed=12) != first
    diff, lo, hi = first
    assert diff == pytest.approx(43.75)
    assert lo < diff < hi
    s = arm_summary(a, seed=11)
    assert arm_summary(a, seed=11) == s
    assert s["mean"] == pytest.approx(61.25) and s["ci_low"] < s["mean"] < s["ci_high"]


def test_arm_summary_shows_the_rollouts_are_clustered():
    s = arm_summary([0, 100, 0, 100, 100, 100, 0, 90], rollouts_per_plan=10)
    assert s["n_rollouts"] == 80
    assert s["icc"] > 0.9 and s["design_effect"] > 8
    assert s["effective_n"] < 10  # 80 rollouts weigh like about one per plan
    # The independent-rollout interval is much narrower than the interval over plans.
    assert s["wilson_high"] - s["wilson_low"] < 0.5 * (s["ci_high"] - s["ci_low"])
    assert math.isnan(arm_summary([33.3, 50.0])["icc"])  # not a whole number of 10 rollouts


def test_power_grows_with_plans_and_plans_needed_reaches_it():
    a, b = [0, 100, 0, 100, 100, 100, 0, 90], [0, 0, 0, 0, 30, 10, 0, 100]
    small = permutation_power(a, b, sims=400, seed=1)
    large = permutation_power(a, b, 40, 40, sims=400, seed=1)
    assert small < 0.8 <= large
    assert permutation_power(a, b, sims=400, seed=1) == small
    n = plans_needed(a, b, sims=400, seed=1)
    assert 8 < n <= 40
    assert permutation_power(a, b, n, n, sims=400, seed=1) >= 0.8
    assert plans_needed([1, 2, 3], [3, 2, 1]) is None  # no difference to detect
