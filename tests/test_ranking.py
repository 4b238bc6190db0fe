"""The plan-ranking statistics against brute-force definitions, and on planted rankings."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from bench_critic.models.classifier import roc_auc
from bench_critic.reports.ranking import ranking_table


def brute_auc(scores, failed, weights):
    num = den = 0.0
    for i in np.flatnonzero(failed):
        for j in np.flatnonzero(~failed):
            w = weights[i] * weights[j]
            num += w * (1.0 if scores[i] > scores[j] else 0.5 if scores[i] == scores[j] else 0.0)
            den += w
    return num / den


@pytest.mark.parametrize("seed", range(4))
def test_roc_auc_equals_the_pairwise_definition_with_ties_and_weights(seed):
    rng = np.random.default_rng(seed)
    scores = rng.integers(0, 6, size=40).astype(float)  # many ties
    failed = rng.random(40) < 0.4
    weights = rng.integers(0, 4, size=40).astype(float)
    assert roc_auc(scores, failed, weights) == pytest.approx(brute_auc(scores, failed, weights))
    assert np.isnan(roc_auc(scores, np.zeros(40, bool)))


def _tables(score_of, n_plans=30, rollouts=10, seed=0):
    """Plans whose success probability falls with a hidden badness; ``score_of(badness, rng)`` is the critic."""
    rng = np.random.default_rng(seed)
    bad = rng.uniform(0, 1, n_plans)
    ids = [f"STANDARD/g0/s{i}" for i in range(n_plans)]
    plans = pd.DataFrame({"plan_id": ids, "status": "solved", "path_length_mm": rng.uniform(20, 30, n_plans),
                          "planned_steps": rng.integers(100, 300, n_plans)})
    rows = [{"plan_id": p, "success": bool(rng.random() > b), "rmse_mm": 1 + b + 0.1 * rng.random()}
            for p, b in zip(ids, bad, strict=True) for _ in range(rollouts)]
    scores = pd.DataFrame([{"plan_id": p, "critic": "C", "sum_mm": s, "mean_mm": s, "weighted_mm": s}
                           for p, s in zip(ids, score_of(bad, rng), strict=True)])
    return plans, pd.DataFrame(rows), scores


def test_a_critic_that_sees_the_badness_ranks_plans_and_one_that_does_not_is_at_chance():
    good = ranking_table(*_tables(lambda b, rng: b + 0.05 * rng.normal(size=len(b))), resamples=300)
    row = good.set_index("score").loc["C:sum_mm"]
    assert row["auc_failure"] > 0.7 and row["auc_failure_low"] > 0.5
    assert row["spearman_success_rate"] < -0.5 and row["spearman_rmse"] > 0.8
    blind = ranking_table(*_tables(lambda b, rng: rng.normal(size=len(b)), seed=1), resamples=300)
    row = blind.set_index("score").loc["C:sum_mm"]
    assert row["auc_failure_low"] < 0.5 < row["auc_failure_high"]


def _edges(predict, n_plans=20, per_plan=30, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(n_plans):
        actual = rng.gamma(2.0, 0.3, per_plan)
        for k, a in enumerate(actual):
            rows.append({"plan_id": f"STANDARD/g0/s{p}", "critic": "C", "target": "future", "actual_mm": a,
                         "predicted_real_mm": predict(a, rng), "predicted_planned_mm": predict(a, rng) + 0.1,
                         "segment": k})
    return pd.DataFrame(rows)


def test_edge_calibration_tells_a_calibrated_critic_from_a_blind_one():
    from bench_critic.reports.edge_calibration import edge_calibration_table

    sharp = edge_calibration_table(_edges(lambda a, rng: 0.5 * a + 0.01 * rng.normal()), resamples=200).iloc[0]
    assert sharp["spearman_real"] > 0.95 and sharp["spearman_real_low"] > 0.9
    assert sharp["ratio"] == pytest.approx(0.5, abs=0.02)  # it predicts half the actual error on average
    assert (sharp["plans"], sharp["edges"]) == (20, 600)
    blind = edge_calibration_table(_edges(lambda a, rng: rng.gamma(2.0, 0.3), seed=1), resamples=200).iloc[0]
    assert blind["spearman_real_low"] < 0 < blind["spearman_real_high"]


def test_partialling_out_the_planned_steps_leaves_what_the_critic_adds():
    # A "critic" that only counts steps ranks like the steps, and nothing is left once they are partialled out.
    plans, rollouts, scores = _tables(lambda b, rng: b)
    scores["sum_mm"] = plans.set_index("plan_id").loc[scores["plan_id"], "planned_steps"].to_numpy(float) * 0.01
    row = ranking_table(plans, rollouts, scores, resamples=50).set_index("score").loc["C:sum_mm | steps"]
    assert abs(row["spearman_success_rate"]) < 0.35 or np.isnan(row["spearman_success_rate"])
    good = ranking_table(*_tables(lambda b, rng: b), resamples=50).set_index("score").loc["C:sum_mm | steps"]
    assert good["auc_failure"] > 0.7  # the badness is independent of the steps: partialling keeps it
