"""The planning report's statistics: the Table I summary per (goal, variant), the paired comparison of each
variant with the baseline, the intra-plan correlation of rollout success, and the planner's convergence."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from bench_critic.reports.common import fmt_number
from bench_critic.reports.intervals import (
    bootstrap_mean_ci,
    intra_cluster_correlation,
    paired_difference,
    wilson_ci,
)
from bench_critic.tracking.schemas import FAILURES, ROLLOUTS


def _variant_order(plans: pd.DataFrame) -> list[str]:
    """Variants in the order they first appear in ``plans``."""
    return list(dict.fromkeys(plans["variant"].astype(str)))


def _goal_order(plans: pd.DataFrame) -> list[int]:
    return sorted(int(g) for g in plans["goal"].unique())


def _cell_rows(plans: pd.DataFrame, rollouts: pd.DataFrame, goal: int, variant: str, seed: int) -> dict:
    """The summary row of one (goal, variant)."""
    p = plans[(plans["goal"] == goal) & (plans["variant"] == variant)]
    solved = p[p["status"] == "solved"]
    r = rollouts[(rollouts["goal"] == goal) & (rollouts["variant"] == variant)]
    success = r["success"].astype(bool).to_numpy()
    plan_ids = r["plan_id"].astype(str).to_numpy()
    length, length_lo, length_hi, _ = bootstrap_mean_ci(solved["path_length_mm"], seed=seed)
    rate, w_lo, w_hi = wilson_ci(int(success.sum()), len(r))
    _, c_lo, c_hi, _ = bootstrap_mean_ci(100.0 * success, seed=seed, clusters=plan_ids)
    ok = r[success]
    rmse, rmse_lo, rmse_hi, n_rmse = bootstrap_mean_ci(ok["rmse_mm"], seed=seed, clusters=ok["plan_id"].astype(str))
    rmse_all = r["rmse_mm"].to_numpy(dtype=float)
    times = solved["time_to_first_s"].to_numpy(dtype=float)
    times = times[np.isfinite(times)]
    failed = r[~success]
    row = {"goal": int(goal), "variant": variant, "n_plans": len(p), "n_solved": len(solved),
           "path_length_mm": length, "path_length_ci_low": length_lo, "path_length_ci_high": length_hi,
           "n_rollouts": len(r), "n_success": int(success.sum()), "success_rate_pct": 100 * rate,
           "success_ci_low": 100 * w_lo, "success_ci_high": 100 * w_hi,
           "success_plan_ci_low": c_lo, "success_plan_ci_high": c_hi,
           "rmse_mm": rmse, "rmse_ci_low": rmse_lo, "rmse_ci_high": rmse_hi, "n_rmse": n_rmse,
           "rmse_all_mm": float(np.nanmean(rmse_all)) if np.isfinite(rmse_all).any() else float("nan"),
           "median_time_to_first_s": float(np.median(times)) if len(times) else float("nan"),
           "median_plan_time_s": float(p["plan_time_s"].median()) if len(p) else float("nan"),
           "median_iterations": float(p["iterations"].median()) if len(p) else float("nan")}
    for outcome in FAILURES:
        row[f"n_{outcome}"] = int((failed["outcome"] == outcome).sum())
    row["n_other_failure"] = int((~failed["outcome"].isin(FAILURES)).sum())
    row["n_missing_rmse"] = int((~np.isfinite(rmse_all)).sum())
    return row


def plan_summary(plans: pd.DataFrame, rollouts: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """One row per (goal, variant), goals ascending, variants in their order of first appearance in ``plans``.

    Every goal of ``plans`` gets a row for every variant of ``plans`` (``n_plans`` 0 where a variant was not
    planned for a goal). Columns: ``n_plans``, ``n_solved``; ``path_length_mm`` (mean over solved plans) with
    a bootstrap interval over plans (``path_length_ci_low/high``); ``n_rollouts``, ``n_success``,
    ``success_rate_pct`` with the Wilson interval (``success_ci_low/high``, %, rollouts taken as independent)
    and the plan-bootstrap interval (``success_plan_ci_low/high``, %, plans resampled); ``rmse_mm`` (mean over
    successful rollouts, NaN when none succeeded) with its plan-bootstrap interval (``rmse_ci_low/high``) and
    ``n_rmse``; ``rmse_all_mm`` (all rollouts); ``median_time_to_first_s`` (solved plans),
    ``median_plan_time_s``, ``median_iterations``; failure counts ``n_collision``, ``n_drop``, ``n_overload``,
    ``n_limit``, ``n_missed_goal``, ``n_other_failure``; ``n_missing_rmse`` (rollouts with a NaN RMSE).
    Intervals are 95 %, bootstraps seeded with ``seed``.
    """
    rollouts = ROLLOUTS.check(rollouts, "plan_summary")
    rows = [_cell_rows(plans, rollouts, goal, variant, seed)
            for goal in _goal_order(plans) for variant in _variant_order(plans)]
    return pd.DataFrame(rows)


def plan_rates(plans: pd.DataFrame, rollouts: pd.DataFrame) -> pd.DataFrame:
    """``plans`` with ``rate``: the share of each plan's rollouts that reached the goal (0 for an unsolved plan: it
    did not get there) -- what the paired comparisons count per plan."""
    rate = rollouts.assign(success=rollouts["success"].astype(bool)).groupby("plan_id")["success"].mean()
    return plans.assign(rate=plans["plan_id"].map(rate).fillna(0.0).astype(float))


def paired_comparison(plans: pd.DataFrame, rollouts: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """Each variant against the baseline (STANDARD, else the first variant), paired by (goal, plan seed).

    A plan's value is the share of its rollouts that reached the goal (0 for a plan that found no
    solution: it did not get there). Columns: ``variant``, ``baseline``, ``n_pairs``, ``success_diff_pts``
    (mean paired difference, percentage points) with a bootstrap interval over pairs (``ci_low_pts``,
    ``ci_high_pts``), ``p_value`` (two-sided sign-flip permutation test), ``plans_for_power`` (pairs a paired
    t test needs for 80 % power at 5 % against a difference of this size) and ``decided`` (p < 0.05).
    """
    variants = _variant_order(plans)
    baseline = "STANDARD" if "STANDARD" in variants else variants[0]
    per_plan = plan_rates(plans, rollouts)
    wide = per_plan.pivot_table(index=["goal", "plan_seed"], columns="variant", values="rate", aggfunc="first")
    rows = []
    for v in variants:
        if v == baseline or v not in wide or baseline not in wide:
            continue
        r = paired_difference(100 * wide[v].to_numpy(), 100 * wide[baseline].to_numpy(), seed=seed)
        rows.append({"variant": v, "baseline": baseline, "n_pairs": r["n_pairs"],
                     "success_diff_pts": r["mean_diff"], "ci_low_pts": r["ci_low"], "ci_high_pts": r["ci_high"],
                     "p_value": r["p_value"], "plans_for_power": r["plans_for_power"],
                     "decided": bool(r["p_value"] < 0.05)})
    return pd.DataFrame(rows, columns=["variant", "baseline", "n_pairs", "success_diff_pts", "ci_low_pts",
                                       "ci_high_pts", "p_value", "plans_for_power", "decided"])


def rollout_correlation(rollouts: pd.DataFrame) -> dict:
    """How alike the rollouts of one plan are: :func:`intra_cluster_correlation` of rollout success with the
    plans as clusters (``icc``, ``design_effect``, ``n``, ``effective_n``)."""
    return intra_cluster_correlation(rollouts["success"].astype(float), rollouts["plan_id"])


def convergence_bullet(plans: pd.DataFrame, variants: list[str]) -> list[str]:
    """A bullet on whether the planner converged: each solved plan's last improvement against its budget."""
    if "last_improvement_iteration" not in plans.columns:
        return []
    solved = plans[plans["status"] == "solved"]
    if not len(solved):
        return []
    parts, late = [], []
    for v in variants:
        p = solved[solved["variant"] == v]
        if not len(p):
            continue
        share = (p["last_improvement_iteration"] / p["iterations"]).to_numpy(float)
        parts.append(f"{v}: median {fmt_number(p['last_improvement_iteration'].median(), 0)} "
                     f"({fmt_number(100 * np.median(share), 0)} % of the budget, "
                     f"latest {fmt_number(100 * share.max(), 0)} %)")
        rel = []
        for _, r in p.iterrows():
            trace = json.loads(r["best_cost_trace"]) if isinstance(r["best_cost_trace"], str) else []
            half = [t[2] for t in trace if t[0] <= r["iterations"] / 2]
            if half and half[-1] > 0:
                rel.append(100 * (1 - trace[-1][2] / half[-1]))
        if rel:
            late.append(f"{v}: {fmt_number(np.median(rel), 1)} % (max {fmt_number(max(rel), 1)} %)")
    return ["- Convergence: the iteration of each solved plan's last improvement of its best cost, "
            + "; ".join(parts) + ". How much the best cost still fell in the second half of the budget (median "
            "over plans): " + "; ".join(late) + ". Plans still improving late have not converged."]
