"""The planning report (Table I, Figs. 4/7) on a synthetic run directory, checked against hand-computed values."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pandas as pd
import pytest

from bench_critic.reports.intervals import (
    bca_interval,
    bootstrap_mean_ci,
    intra_cluster_correlation,
    mean_ci,
    paired_difference,
    wilson_ci,
)
from bench_critic.reports.planning import read_problems, write_planning_report
from bench_critic.reports.planning_figures import plans_figure
from bench_critic.reports.planning_stats import paired_comparison, plan_summary
from bench_critic.tracking import schemas
from bench_critic.tracking.atomic import atomic_write_json
from bench_critic.tracking.tables import read_table, write_table

# (variant, goal, seed) -> path length (None: unsolved) and the rollouts as (outcome, rmse) pairs
SUCCESS = "success"
PLANS = {
    ("STANDARD", 0, 0): (110.0, [("collision", 5.0)] * 6 + [("overload", 7.0)] * 4),
    ("STANDARD", 0, 1): (120.0, [("collision", 6.0)] * 6 + [("missed_goal", 4.0)] * 3 + [("overload", 8.0)]),
    ("H-CRITIC", 0, 0): (85.0, [(SUCCESS, 2.0), (SUCCESS, 3.0), (SUCCESS, 4.0)] + [("drop", 9.0)] * 6
                         + [("drop", float("nan"))]),
    ("H-CRITIC", 0, 1): (90.0, [(SUCCESS, 2.0)] * 10),
    ("STANDARD", 1, 0): (200.0, [(SUCCESS, 3.0)] * 3 + [("collision", 6.0)] * 7),
    ("STANDARD", 1, 1): (None, []),
    ("H-CRITIC", 1, 0): (91.0, [(SUCCESS, 1.0)] * 10),
    ("H-CRITIC", 1, 1): (93.0, [(SUCCESS, 1.5)] * 8 + [("limit", 4.0)] * 2),
}


def _problem(goal: int) -> dict:
    gx = -10.0 + 20 * goal
    return {"goal": goal, "start": [0.0, -60.0], "goal_center": [gx, -80.0], "goal_radius": 3.0,
            "success_radius": 4.0,
            "obstacles": [{"type": "circle", "center": [gx / 2, -70.0], "radius": 2.0},
                          {"type": "polygon",
                           "vertices": [[gx - 6, -86], [gx + 6, -86], [gx + 6, -84], [gx - 6, -84]]}],
            "workspace": {"cell_mm": 5.0, "x0": -30.0, "y0": -95.0,
                          "mask": [[int(abs(j - 6) + abs(i - 4) < 7) for j in range(12)] for i in range(9)]}}


def _tables(plan_specs: dict):
    plans, rollouts, paths = [], [], []
    for (variant, goal, seed), (length, outcomes) in plan_specs.items():
        ids = {"plan_id": f"{variant}/g{goal}/s{seed}", "variant": variant, "goal": goal, "plan_seed": seed}
        solved = length is not None
        plans.append({**ids, "status": "solved" if solved else "no_solution", "cost": length or 1e9,
                      "path_length_mm": length if solved else float("nan"), "planned_steps": 40 if solved else 0,
                      "segments": 4 if solved else 0, "hcritic_mean_mm": 0.5 if solved else float("nan"),
                      "iterations": 500, "nodes": 300, "time_to_first_s": 1.0 + seed if solved else float("nan"),
                      "iteration_to_first": 20 if solved else -1, "plan_time_s": 10.0, "nodes_per_s": 30.0,
                      "model_calls": 1000, "critic_calls": 800, "solutions": int(solved), "pruned": 0,
                      "invalid_candidates": 5, "last_improvement_iteration": 200 if solved else -1,
                      "best_cost_trace": json.dumps([[20, 1.0, 2 * length], [200, 4.0, length]] if solved else [])})
        if not solved:
            continue
        gx = -10.0 + 20 * goal
        steps = np.linspace(0, 1, 6)
        for s, t in enumerate(steps):
            paths.append({**ids, "kind": "plan", "rollout": -1, "step": s, "x_mm": gx * t, "y_mm": -60.0 - 20 * t,
                          "critic": 0.5, "outcome": ""})
        for k, (outcome, rmse) in enumerate(outcomes):
            rollouts.append({**ids, "rollout": k, "success": outcome == SUCCESS, "outcome": outcome, "rmse_mm": rmse,
                             "final_distance_mm": 1.0 if outcome == SUCCESS else 9.0, "steps_executed": 40})
            for s, t in enumerate(steps):
                paths.append({**ids, "kind": "rollout", "rollout": k, "step": s, "x_mm": gx * t + 0.2 * k * t,
                              "y_mm": -60.0 - 20 * t, "critic": float("nan"), "outcome": outcome})
    return schemas.PLANS.frame(plans), schemas.ROLLOUTS.frame(rollouts), schemas.PATHS.frame(paths)


def _run_dir(path, plan_specs: dict = PLANS):
    path.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path / "manifest.json", {
        "scenario": "random_goals", "profile": "quick", "command": "bench-critic run scenarios/x.yaml --out run",
        "hash": "abc123", "seed": 3, "git": {"commit": "deadbeef", "dirty": False},
        "resolved": {"seed": 3, "planning": {"iterations": 500}}})
    plans, rollouts, paths = _tables(plan_specs)
    write_table(plans, path / "plans")
    write_table(rollouts, path / "rollouts")
    write_table(paths, path / "paths")
    atomic_write_json(path / "problem.json", {"problems": [_problem(0), _problem(1)]})
    return path


def _row(summary: pd.DataFrame, goal: int, variant: str) -> pd.Series:
    rows = summary[(summary["goal"] == goal) & (summary["variant"] == variant)]
    assert len(rows) == 1
    return rows.iloc[0]


# --- intervals ----------------------------------------------------------------------------------------------


def test_wilson_known_value_and_edges():
    rate, lo, hi = wilson_ci(3, 10)
    assert rate == pytest.approx(0.3)
    assert lo == pytest.approx(0.1078, abs=5e-4) and hi == pytest.approx(0.6032, abs=5e-4)
    assert all(math.isnan(x) for x in wilson_ci(0, 0))
    rate, lo, hi = wilson_ci(0, 10)
    assert rate == 0 and lo == 0 and 0.25 < hi < 0.35
    rate, lo, hi = wilson_ci(10, 10)
    assert rate == 1 and hi == 1 and 0.65 < lo < 0.75
    assert wilson_ci(3, 10, level=0.99)[1] < wilson_ci(3, 10)[1]
    with pytest.raises(ValueError):
        wilson_ci(11, 10)


def test_bootstrap_deterministic_contains_mean_and_nan_rules():
    values = np.random.default_rng(1).normal(5.0, 2.0, 40)
    a = bootstrap_mean_ci(values, seed=7)
    assert a == bootstrap_mean_ci(values, seed=7)
    assert a != bootstrap_mean_ci(values, seed=8)
    mean, lo, hi, n = a
    assert n == 40 and mean == pytest.approx(values.mean()) and lo < mean < hi
    # close to the t interval for a normal sample
    _, tlo, thi, _ = mean_ci(values)
    assert lo == pytest.approx(tlo, abs=0.3) and hi == pytest.approx(thi, abs=0.3)
    # non-finite values are dropped; n < 2 -> NaN interval
    mean, lo, hi, n = bootstrap_mean_ci([4.0, float("nan")])
    assert (mean, n) == (4.0, 1) and math.isnan(lo) and math.isnan(hi)
    assert math.isnan(bootstrap_mean_ci([])[0]) and bootstrap_mean_ci([])[3] == 0


def test_cluster_bootstrap_resamples_plans():
    values = [0.0] * 10 + [1.0] * 10
    clusters = ["a"] * 10 + ["b"] * 10
    plain = bootstrap_mean_ci(values, seed=0)
    clustered = bootstrap_mean_ci(values, seed=0, clusters=clusters)
    assert plain[0] == clustered[0] == 0.5 and plain[3] == clustered[3] == 20
    # two clusters: the resampled means are 0, 0.5 or 1, with 0 and 1 each a quarter of the time
    assert clustered[1:3] == (0.0, 1.0)
    assert 0.2 < plain[1] < 0.35 and 0.65 < plain[2] < 0.8
    assert bootstrap_mean_ci(values, seed=0, clusters=clusters) == clustered
    # one cluster only: no between-plan information -> NaN interval
    one = bootstrap_mean_ci([0.0, 1.0, 1.0], clusters=["a"] * 3)
    assert one[0] == pytest.approx(2 / 3) and math.isnan(one[1]) and math.isnan(one[2])
    # homogeneous clusters of equal size: the cluster interval is no wider than it should be
    same = bootstrap_mean_ci([0.0, 1.0] * 10, seed=0, clusters=np.repeat(np.arange(10), 2))
    assert same[1:3] == (0.5, 0.5)
    with pytest.raises(ValueError):
        bootstrap_mean_ci([1.0, 2.0], clusters=["a"])


# --- summary ------------------------------------------------------------------------------------------------


def test_plan_summary_against_hand_values():
    plans, rollouts, _ = _tables(PLANS)
    summary = plan_summary(plans, rollouts, seed=0)
    assert list(zip(summary["goal"], summary["variant"], strict=True)) == [
        (0, "STANDARD"), (0, "H-CRITIC"), (1, "STANDARD"), (1, "H-CRITIC")]
    assert summary["n_plans"].tolist() == [2, 2, 2, 2]
    assert summary["n_solved"].tolist() == [2, 2, 1, 2]
    assert summary["n_rollouts"].tolist() == [20, 20, 10, 20]
    assert summary["n_success"].tolist() == [0, 13, 3, 18]

    # all rollouts failed: 0 %, RMSE NA, failures counted by outcome
    r = _row(summary, 0, "STANDARD")
    assert r["path_length_mm"] == 115.0 and (r["path_length_ci_low"], r["path_length_ci_high"]) == (110.0, 120.0)
    assert r["success_rate_pct"] == 0 and r["success_ci_low"] == 0
    assert r["success_ci_high"] == pytest.approx(100 * wilson_ci(0, 20)[2])
    assert (r["success_plan_ci_low"], r["success_plan_ci_high"]) == (0.0, 0.0)
    assert math.isnan(r["rmse_mm"]) and math.isnan(r["rmse_ci_low"]) and r["n_rmse"] == 0
    assert r["rmse_all_mm"] == pytest.approx((6 * 5 + 4 * 7 + 6 * 6 + 3 * 4 + 8) / 20)
    assert (r["n_collision"], r["n_overload"], r["n_missed_goal"], r["n_drop"], r["n_limit"]) == (12, 5, 3, 0, 0)
    assert r["n_other_failure"] == 0 and r["n_missing_rmse"] == 0
    assert r["median_time_to_first_s"] == 1.5

    # heterogeneous plans (3/10 and 10/10): RMSE over successes only; the plan bootstrap sees only two plans
    r = _row(summary, 0, "H-CRITIC")
    assert r["success_rate_pct"] == pytest.approx(65.0)
    _, lo, hi = wilson_ci(13, 20)
    assert (r["success_ci_low"], r["success_ci_high"]) == pytest.approx((100 * lo, 100 * hi))
    assert (r["success_plan_ci_low"], r["success_plan_ci_high"]) == (30.0, 100.0)
    assert r["rmse_mm"] == pytest.approx((2 + 3 + 4 + 10 * 2) / 13) and r["n_rmse"] == 13
    assert r["rmse_ci_low"] <= r["rmse_mm"] <= r["rmse_ci_high"]
    assert r["rmse_all_mm"] == pytest.approx((2 + 3 + 4 + 6 * 9 + 20) / 19)
    assert r["n_drop"] == 7 and r["n_missing_rmse"] == 1
    assert r["path_length_mm"] == 87.5

    # one unsolved plan: the path length is the solved plan's; 3/10 -> Wilson 10.8 .. 60.3 %; one plan -> NaN
    r = _row(summary, 1, "STANDARD")
    assert r["path_length_mm"] == 200.0 and math.isnan(r["path_length_ci_low"])
    assert r["success_rate_pct"] == pytest.approx(30.0)
    assert r["success_ci_low"] == pytest.approx(10.78, abs=0.05) and r["success_ci_high"] == pytest.approx(60.32,
                                                                                                          abs=0.05)
    assert math.isnan(r["success_plan_ci_low"]) and math.isnan(r["success_plan_ci_high"])
    assert r["rmse_mm"] == 3.0 and r["n_collision"] == 7 and r["median_time_to_first_s"] == 1.0

    r = _row(summary, 1, "H-CRITIC")
    assert r["success_rate_pct"] == 90.0 and r["rmse_mm"] == pytest.approx((10 * 1.0 + 8 * 1.5) / 18)
    assert r["n_limit"] == 2 and r["path_length_mm"] == 92.0
    pd.testing.assert_frame_equal(plan_summary(plans, rollouts, seed=0), summary)


def test_zero_solved_cell_keeps_its_row_and_panel(tmp_path):
    specs = dict(PLANS)
    specs[("STANDARD", 1, 0)] = (None, [])
    plans, rollouts, paths = _tables(specs)
    summary = plan_summary(plans, rollouts)
    r = _row(summary, 1, "STANDARD")
    assert (r["n_plans"], r["n_solved"], r["n_rollouts"], r["n_success"]) == (2, 0, 0, 0)
    assert math.isnan(r["path_length_mm"]) and math.isnan(r["success_rate_pct"]) and math.isnan(r["rmse_mm"])
    assert math.isnan(r["median_time_to_first_s"])
    run = _run_dir(tmp_path / "run", specs)
    fig = plans_figure(summary, paths, rollouts, plans, read_problems(run))
    texts = [[t.get_text() for t in ax.texts] for ax in fig.axes]
    assert texts[2] == ["no solution"] and all(not t for i, t in enumerate(texts) if i != 2)
    md = write_planning_report(run)
    assert "Zero solved plans: STANDARD at goal 1 (2 plans)" in md
    assert "3 of 8 plans found no solution (STANDARD: 3)" not in md
    assert "2 of 8 plans found no solution (STANDARD: 2)" in md


# --- report -------------------------------------------------------------------------------------------------


def test_report_files_table1_and_tex(tmp_path):
    run = _run_dir(tmp_path / "run")
    md = write_planning_report(run)
    for name in ("summary.parquet", "summary.csv", "summary.tex", "table1.md", "table1.csv", "table1.tex",
                 "plans.png", "plans.pdf", "success.png", "success.pdf", "anytime.png", "anytime.pdf", "report.md"):
        assert (run / name).exists(), name
    for name in ("plans", "success", "anytime"):
        assert (run / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
        assert (run / f"{name}.pdf").read_bytes()[:5] == b"%PDF-"
    assert not list(run.glob(".*.tmp"))
    assert (run / "report.md").read_text() == md
    assert md.startswith("# Planning with competency-aware cost: random_goals (quick profile)")
    assert "`bench-critic run scenarios/x.yaml --out run`" in md and "## What this does not show" in md
    assert "1 of 8 plans found no solution (STANDARD: 1)" in md and "rollouts with no RMSE: 1." in md
    assert "7 solved plans were rolled out, 10 rollouts each" in md and "4 of 7 rolled-out plans had the same" in md
    assert "not tuned per variant" in md and "Wilson" in md and "honest" in md
    assert "Zero solved plans" not in md

    summary = read_table(run / "summary")
    assert len(summary) == 4 and pd.read_csv(run / "summary.csv").shape == summary.shape

    table = (run / "table1.md").read_text()
    assert table.strip() in md
    rmse_row = next(line for line in table.splitlines() if line.startswith("| RMSE (mm), successful"))
    assert rmse_row.split(" | ")[1] == "NA"  # goal 0, STANDARD: no rollout succeeded
    assert "| rollout success rate (%) | 0.0 | 65.0 | 30.0 | 90.0 |" in table
    assert "| success 95% CI, Wilson (rollouts independent) |" in table and "[10.8, 60.3]" in table
    assert "| solved / plans | 2/2 | 2/2 | 1/2 | 2/2 |" in table

    csv = pd.read_csv(run / "table1.csv", keep_default_na=False)
    assert list(csv.columns) == ["quantity", "goal 0: STANDARD", "goal 0: H-CRITIC", "goal 1: STANDARD",
                                 "goal 1: H-CRITIC"]
    assert csv.set_index("quantity").loc["RMSE (mm), successful rollouts", "goal 0: STANDARD"] == "NA"

    tex = (run / "table1.tex").read_text()
    assert tex.count(r"\begin{tabular}") == tex.count(r"\end{tabular}") == 1
    assert tex.index(r"\begin{tabular}") < tex.index(r"\end{tabular}")
    assert r"rollout success rate (\%)" in tex
    assert not re.findall(r"(?<!\\)[%_#$]", tex) and not re.findall(r"(?<!\\)&", tex.replace(" & ", " "))
    assert tex.count("{") == tex.count("}")
    body = [line for line in tex.splitlines() if line.endswith(r"\\")]
    assert len(body) == 2 + 10 and all(line.count(" & ") == 4 for line in body[1:])
    assert body[0] == r" & \multicolumn{2}{c}{goal 0} & \multicolumn{2}{c}{goal 1} \\"
    assert body[1] == r"quantity & STANDARD & H-CRITIC & STANDARD & H-CRITIC \\"
    assert r"\cmidrule(lr){2-3} \cmidrule(lr){4-5}" in tex and r"\hline" not in tex
    assert [line for line in tex.splitlines() if line.endswith("rule")] == [r"\toprule", r"\midrule", r"\bottomrule"]
    assert r"RMSE (mm), successful rollouts & -- & " in tex and "NA" not in tex  # NaN as --
    summary_tex = (run / "summary.tex").read_text()
    assert r"\multicolumn{3}{c}{path length (mm)}" in summary_tex
    assert r"\multicolumn{5}{c}{rollout success rate (\%)}" in summary_tex
    assert r"0 & STANDARD & 2 & 2 & 115.0 & " in summary_tex  # path lengths to one decimal, as in Table I
    assert r"\multicolumn{3}{c}{success - baseline (points)}" in (run / "paired.tex").read_text()

    # rebuilt from the stored tables alone, identically
    built = {name: (run / name).read_bytes() for name in ("summary.tex", "paired.tex", "plans.pdf", "success.pdf")}
    for name in ("report.md", "summary.csv", "table1.tex", *built):
        (run / name).unlink()
    assert write_planning_report(run) == md
    assert (run / "table1.tex").read_text() == tex
    assert {name: (run / name).read_bytes() for name in built} == built


def test_tex_escapes_special_characters(tmp_path):
    specs = {(v.replace("-", "_") + "&%", g, s): spec for (v, g, s), spec in PLANS.items()}
    run = _run_dir(tmp_path / "run", specs)
    write_planning_report(run)
    tex = (run / "table1.tex").read_text()
    assert r"H\_CRITIC\&\%" in tex and "H_CRITIC" not in tex
    assert json.loads((run / "problem.json").read_text())["problems"][0]["goal"] == 0


def test_latex_table_of_a_summary_table():
    from bench_critic.reports.latex import latex_table

    table = pd.DataFrame({"critic": ["H-CRITIC", "a_b&c"], "rate %": [12.3456, float("nan")], "n": [3, 4]})
    tex = latex_table(table)
    assert tex.count(r"\begin{tabular}{lrr}") == 1 and tex.count(r"\end{tabular}") == 1
    assert r"rate \% & n \\" in tex and r"a\_b\&c & -- & 4 \\" in tex and "H-CRITIC & 12.35 & 3" in tex


def test_paired_difference_against_a_brute_force_sign_flip_test():
    import itertools

    from scipy import stats

    a = np.array([0.9, 0.7, 1.0, 0.4, 0.8, 0.6, 0.3])
    b = np.array([0.5, 0.7, 0.6, 0.5, 0.2, 0.1, 0.3])
    d = a - b
    flips = [abs(np.dot(signs, d)) for signs in itertools.product((-1, 1), repeat=len(d))]
    expected_p = np.mean(np.array(flips) >= abs(d.sum()) - 1e-12)
    r = paired_difference(a, b, seed=1)
    assert r["n_pairs"] == 7 and r["mean_diff"] == pytest.approx(d.mean())
    assert r["p_value"] == pytest.approx(expected_p)
    assert r["ci_low"] < d.mean() < r["ci_high"] and r["ci_low"] >= d.min() and r["ci_high"] <= d.max()
    z = stats.norm.ppf(0.975) + stats.norm.ppf(0.8)
    assert r["plans_for_power"] == math.ceil((z * d.std(ddof=1) / d.mean()) ** 2)
    assert paired_difference(a, b, seed=1) == r  # seeded
    same = paired_difference(a, a)
    assert same["mean_diff"] == 0 and same["p_value"] == 1.0 and np.isnan(same["plans_for_power"])
    assert np.isnan(paired_difference([1.0], [0.0])["p_value"])  # one pair: nothing to test


def test_paired_comparison_pairs_plans_by_goal_and_seed(tmp_path):
    plans, rollouts, _ = _tables(PLANS)
    paired = paired_comparison(plans, rollouts)
    assert list(paired["variant"]) == ["H-CRITIC"] and paired["baseline"].iloc[0] == "STANDARD"
    r = paired.iloc[0]
    # per (goal, seed): H-CRITIC 30, 100, 100, 80 % against STANDARD 0, 0, 30, 0 (unsolved) %
    assert r["n_pairs"] == 4 and r["success_diff_pts"] == pytest.approx(70.0)
    assert r["p_value"] == pytest.approx(2 / 16)  # only all-plus and all-minus flips reach |280|
    assert not r["decided"]
    md = write_planning_report(_run_dir(tmp_path / "run"))
    assert "| H-CRITIC | 4 | 70.0 |" in md and (tmp_path / "run" / "paired.csv").is_file()


def test_the_difference_test_rejects_a_planted_effect_and_not_identical_arms():
    rng = np.random.default_rng(0)
    base = rng.uniform(0, 100, 20)
    better = base + 25 + rng.normal(0, 10, 20)
    r = paired_difference(better, base, seed=0)
    assert r["p_value"] < 0.01 and r["ci_low"] > 0 and r["plans_for_power"] <= 20
    noise = paired_difference(base + rng.normal(0, 10, 20), base, seed=0)
    assert noise["p_value"] > 0.05 and noise["ci_low"] < 0 < noise["ci_high"]


def test_bca_matches_the_percentile_interval_for_symmetric_data_and_shifts_for_skewed():
    rng = np.random.default_rng(1)
    sym = rng.normal(0, 1, 200)
    boot = sym[rng.integers(0, 200, (4000, 200))].mean(axis=1)
    lo, hi = bca_interval(sym, boot)
    plo, phi = np.quantile(boot, [0.025, 0.975])
    assert lo == pytest.approx(plo, abs=0.02) and hi == pytest.approx(phi, abs=0.02)
    skew = rng.exponential(1.0, 30)
    boot = skew[rng.integers(0, 30, (4000, 30))].mean(axis=1)
    lo, hi = bca_interval(skew, boot)
    plo, phi = np.quantile(boot, [0.025, 0.975])
    assert lo > plo and hi > phi  # right skew: BCa moves the interval up


def test_intra_cluster_correlation_of_identical_and_of_independent_clusters():
    same = intra_cluster_correlation([1] * 10 + [0] * 10 + [1] * 10, ["a"] * 10 + ["b"] * 10 + ["c"] * 10)
    assert same["icc"] == pytest.approx(1.0) and same["design_effect"] == pytest.approx(10.0)
    assert same["effective_n"] == pytest.approx(3.0)  # ten copies of one outcome weigh like one
    rng = np.random.default_rng(2)
    values = rng.integers(0, 2, 2000)
    indep = intra_cluster_correlation(values, np.repeat(np.arange(200), 10))
    assert indep["icc"] < 0.05 and indep["effective_n"] > 1500


# --- stored tables ------------------------------------------------------------------------------------------


def test_no_solved_plan_and_tables_stored_without_columns(tmp_path):
    run = _run_dir(tmp_path / "run", {key: (None, []) for key in PLANS})
    for schema in (schemas.ROLLOUTS, schemas.PATHS):  # what older runs stored when no plan was solved
        write_table(pd.DataFrame([]), run / schema.name)
        assert read_table(run / schema.name).columns.empty
        assert tuple(read_table(run / schema.name, schema).columns) == schema.names
    md = write_planning_report(run)
    assert "8 of 8 plans found no solution (STANDARD: 4, H-CRITIC: 4)" in md
    assert "0 plans were rolled out open loop on the simulated hand (0 rollouts)" in md


def test_a_stored_table_that_does_not_fit_is_named(tmp_path):
    run = _run_dir(tmp_path / "run")
    rollouts = read_table(run / "rollouts")
    write_table(rollouts.assign(outcome=rollouts["outcome"].replace("drop", "exploded")), run / "rollouts")
    with pytest.raises(ValueError, match=r"rollouts\.parquet \(table 'rollouts'\): column 'outcome' holds "
                                         r"'exploded', expected one of \('success', 'collision'"):
        write_planning_report(run)
    write_table(rollouts.drop(columns="success"), run / "rollouts")
    with pytest.raises(ValueError, match=r"rollouts\.parquet \(table 'rollouts'\): lacks column 'success' \(bool\)"):
        write_planning_report(run)
    write_table(read_table(run / "paths").assign(step=0.5), run / "paths")
    write_table(rollouts, run / "rollouts")
    with pytest.raises(ValueError, match=r"paths\.parquet \(table 'paths'\): column 'step' has dtype float64, "
                                         "expected int64"):
        write_planning_report(run)


def test_failure_columns_follow_the_rollout_outcomes():
    from bench_critic.tracking.schemas import OUTCOMES

    plans, rollouts, _ = _tables(PLANS)
    summary = plan_summary(plans, rollouts)
    assert schemas.FAILURES == tuple(o for o in OUTCOMES if o != "success")
    counts = [c for c in summary.columns if c.startswith("n_") and c[2:] in OUTCOMES and c != "n_success"]
    assert counts == [f"n_{o}" for o in schemas.FAILURES]


def test_a_non_negative_quantitys_interval_stops_at_zero_and_keeps_its_upper_end():
    values = [0.02, 0.3]  # two seeds far apart: the t interval reaches far below zero
    mean, lo, hi, n = mean_ci(values)
    assert lo < 0
    m0, lo0, hi0, n0 = mean_ci(values, lower=0.0)
    assert (m0, hi0, n0) == (mean, hi, n) and lo0 == 0.0
    assert mean_ci([1.0, 1.1, 0.9], lower=0.0)[1] == mean_ci([1.0, 1.1, 0.9])[1]  # unchanged when already above


def test_a_family_copy_keeps_the_figures_paths_and_rebuilds_the_same_report(tmp_path, monkeypatch):
    """``report --out`` of a family run (what results/ commits) whose paths are too large keeps the paths of the
    layouts the plans figure draws, says so, rebuilds to the same report in place, and refuses to rewrite a recording
    from the cut paths; paths small enough are copied whole."""
    from bench_critic.cli import main
    from bench_critic.experiments.planning import record
    from bench_critic.reports import planning
    from bench_critic.reports.planning import FIGURE_LAYOUTS

    goals = FIGURE_LAYOUTS + 1  # one goal per layout: the last one is not drawn
    specs = {(v, g, s): (100.0 + g, [(SUCCESS, 2.0)] * 5 + [("collision", 5.0)] * 5)
             for v in ("STANDARD", "H-CRITIC") for g in range(goals) for s in range(2)}
    run = _run_dir(tmp_path / "run", specs)
    atomic_write_json(run / "problem.json", {"problems": [{**_problem(g), "layout": g} for g in range(goals)]})
    atomic_write_json(run / "manifest.json", {**json.loads((run / "manifest.json").read_text()), "status": "complete",
                                              "kind": "planning"})
    whole = tmp_path / "whole"
    assert main(["report", str(run), "--out", str(whole)]) == 0
    pd.testing.assert_frame_equal(read_table(whole / "paths"), read_table(run / "paths"))
    assert "paths_layouts" not in json.loads((whole / "manifest.json").read_text())
    monkeypatch.setattr(planning, "PATHS_LIMIT_BYTES", (run / "paths.parquet").stat().st_size - 1)
    copy = tmp_path / "copy"
    assert main(["report", str(run), "--out", str(copy)]) == 0
    assert main(["report", str(run)]) == 0

    full, cut = read_table(run / "paths"), read_table(copy / "paths")
    dropped = {f"{v}/g{FIGURE_LAYOUTS}/s{s}" for v in ("STANDARD", "H-CRITIC") for s in range(2)}
    assert set(full["plan_id"]) - set(cut["plan_id"]) == dropped
    pd.testing.assert_frame_equal(cut, full[~full["plan_id"].isin(dropped)].reset_index(drop=True))
    assert json.loads((copy / "manifest.json").read_text())["paths_layouts"] == FIGURE_LAYOUTS
    assert "paths_layouts" not in json.loads((run / "manifest.json").read_text())
    for name in ("summary", "family", "family_layouts", "paired"):
        pd.testing.assert_frame_equal(read_table(copy / name), read_table(run / name))
    mine, theirs = (copy / "report.md").read_text(), (run / "report.md").read_text()
    note = next(line for line in mine.splitlines() if line.startswith("This copy of the run"))
    assert f"first {FIGURE_LAYOUTS} layouts only" in note and note not in theirs
    assert mine.replace(note + "\n\n", "") == theirs
    assert main(["report", str(copy)]) == 0 and (copy / "report.md").read_text() == mine  # rebuilds unchanged
    with pytest.raises(ValueError, match="paths_layouts: this copy keeps the paths of the first"):
        record(copy)
