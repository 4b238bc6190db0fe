import filecmp
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from bench_critic.cli import main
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
from bench_critic.reports.paper_anchor_report import TABLE_I, rebuild
from bench_critic.reports.studies import write_study_manifest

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


def _anchor_study(folder):
    """A tiny anchor.csv and manifest.json: Fig. 4 with three arms (STANDARD's mean off the paper's), Table I's
    five goals per arm at the paper's rates, and one more STANDARD run of goal 8 that is not in Table I."""
    rows = []

    def add(set_name, arm, goal, run, not_failed, reached, table_i=None):
        prefix = {"STANDARD": "naive", "CRITIC": "naive_withCriticCost_noHistory",
                  "H-CRITIC": "naive_withCriticCost_withCriticSeq"}[arm]
        rows.append({"set": set_name, "arm": arm, "paper_name": f"{prefix}_goal{goal}_run{run}_plan", "goal": goal,
                     "run": run, "file": f"rollout_node/set/{set_name}/{prefix}.txt", "line": len(rows) + 1,
                     "not_failed_pct": not_failed, "reached_pct": reached, "table_i_goal": table_i})

    for arm, reached in (("STANDARD", [0, 10, 0, 20]), ("CRITIC", [50, 60, 40]), ("H-CRITIC", [90, 100, 80, 100])):
        for run, r in enumerate(reached):
            add("set14c_7", arm, 0, run, max(r, 30), r)
    goals = (0, 7, 8, 14, 2)
    for arm, rates in TABLE_I.items():
        for k, (goal, r) in enumerate(zip(goals, rates, strict=True), start=1):
            add("set19c_7", arm, goal, 0, 100, r, k)
    add("set19c_7", "STANDARD", 8, 1, 100, 70)
    add("set19c_7", "H-CRITIC", 3, 0, 40, 50)  # more % reached than % not failed: listed, kept
    df = pd.DataFrame(rows)
    df["table_i_goal"] = pd.array(df["table_i_goal"], dtype="Int64")
    df.to_csv(folder / "anchor.csv", index=False)
    source = {"repository": "owner/repo", "path": "rollout_node/set/set14c_7/naive_goal.txt", "commit": "c" * 40,
              "sha256": "e" * 64, "bytes": 10}
    write_study_manifest(folder, "paper_anchor", "python scripts/paper_anchor.py --out x", [source],
                         repository="https://example.org/owner/repo", repository_commit="c" * 40, seed=3,
                         union_check={"file": "set14c_7/merged.txt", "holds_exactly": False, "plans": 7,
                                      "lines": 6})


def test_report_rebuilds_the_paper_anchor_study_byte_identically_from_its_tables(tmp_path):
    study = tmp_path / "paper"
    study.mkdir()
    _anchor_study(study)
    text = rebuild(study)
    assert (study / "README.md").read_text() == text
    out = tmp_path / "rebuilt"
    assert main(["report", str(study), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["README.md", "anchor.csv", "manifest.json"]
    for name in ("README.md", "anchor.csv", "manifest.json"):
        assert filecmp.cmp(study / name, out / name, shallow=False), name
    # the values come from the tables: the arms' means and counts, the checks against the paper, the manifest
    assert "Fig. 4, STANDARD: mean % reached over its 4 plans 7.50, paper 17.5: DOES NOT MATCH." in text
    assert "Fig. 4, CRITIC: mean % reached over its 3 plans 50.00, paper 42: DOES NOT MATCH." in text
    assert "- Table I, H-CRITIC: (20, 80, 100, 90, 100) against the paper's (20, 80, 100, 90, 100): matches" in text
    assert "| STANDARD | 4 | 7.50 [" in text and "| H-CRITIC | 4 | 92.50 [" in text
    assert "| H-CRITIC vs STANDARD | 4 vs 4 | 85.00 [" in text
    assert "seeded with 3" in text and "https://example.org/owner/repo at commit `" + "c" * 40 in text
    assert "`set14c_7/merged.txt` DOES NOT hold exactly the 7 CRITIC and H-CRITIC plans" in text
    assert "its other run reached 70 %." in text
    assert "1 plan(s) here (`naive_withCriticCost_withCriticSeq_goal3_run0_plan` 40 / 50)" in text
    assert "Command (repository root): `python scripts/paper_anchor.py --out x`" in text
