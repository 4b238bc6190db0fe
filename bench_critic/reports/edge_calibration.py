"""Critics calibrated on the tree edges the hand actually ran, not only on Algorithm 1's data windows.

Every segment of a plan that a rollout executed in full is an edge of the planner's tree run on the hand: the
model's actual error over it (from the rollout's own state at the segment's start, with Algorithm 1's conventions
and the critic's own target) against the critic's prediction for it -- from that state, and from the planned state
the planner asked about. Per critic: Spearman's rank correlation of prediction with actual error, with a
percentile bootstrap over plans (a plan's edges and rollouts are correlated: whole plans are resampled), and the
mean prediction against the mean actual error (a ratio below 1: the critic under-predicts on the edges).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from bench_critic.reports.common import fmt_interval, fmt_number

COLUMNS = ["critic", "target", "plans", "edges", "spearman_real", "spearman_real_low", "spearman_real_high",
           "spearman_planned", "spearman_planned_low", "spearman_planned_high", "mean_predicted_mm", "mean_actual_mm",
           "ratio"]


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    return float(spearmanr(a, b).statistic) if len(a) > 2 else float("nan")


def edge_calibration_table(edges: pd.DataFrame, resamples: int = 1000, seed: int = 0,
                           level: float = 0.95) -> pd.DataFrame:
    """One row per critic: rank correlations (from the rollout's state and from the planned one) with their
    bootstrap intervals over plans, and mean predicted vs actual error."""
    rows = []
    alpha = 1 - level
    for critic, e in edges.groupby("critic", sort=False):
        plans = e["plan_id"].to_numpy()
        ids = np.unique(plans)
        members = {p: np.flatnonzero(plans == p) for p in ids}
        actual = e["actual_mm"].to_numpy(float)
        real, planned = e["predicted_real_mm"].to_numpy(float), e["predicted_planned_mm"].to_numpy(float)
        row = {"critic": critic, "target": str(e["target"].iloc[0]), "plans": len(ids), "edges": len(e),
               "spearman_real": _spearman(real, actual), "spearman_planned": _spearman(planned, actual),
               "mean_predicted_mm": float(real.mean()), "mean_actual_mm": float(actual.mean())}
        row["ratio"] = row["mean_predicted_mm"] / row["mean_actual_mm"] if row["mean_actual_mm"] > 0 else np.nan
        rng = np.random.default_rng(seed)
        boot = []
        for _ in range(resamples if len(ids) > 2 else 0):
            idx = np.concatenate([members[p] for p in rng.choice(ids, len(ids))])
            boot.append((_spearman(real[idx], actual[idx]), _spearman(planned[idx], actual[idx])))
        for j, name in enumerate(("spearman_real", "spearman_planned")):
            lo, hi = np.nanquantile(np.array(boot)[:, j], [alpha / 2, 1 - alpha / 2]) if boot else (np.nan, np.nan)
            row[f"{name}_low"], row[f"{name}_high"] = float(lo), float(hi)
        rows.append(row)
    return pd.DataFrame(rows, columns=COLUMNS)


def edge_calibration_markdown(table: pd.DataFrame, resamples: int = 1000) -> list[str]:
    """The report section of ``edge_calibration_table``."""
    lines = ["## Calibration on executed tree edges", "",
             "Each plan segment a rollout ran in full is an edge of the planner's tree executed on the hand. "
             "Actual: the model's error over it from the rollout's own state (the critic's own target). Spearman "
             "of the critic's prediction with it, from the rollout's state and from the planned state (what the "
             f"planner asked), 95 % percentile bootstrap over plans ({resamples:,} resamples); mean prediction "
             "against mean actual error.", "",
             "| critic | target | plans | edges | Spearman, rollout's state [95 %] | Spearman, planned state [95 %] "
             "| mean predicted (mm) | mean actual (mm) | ratio |", "|---|---|---|---|---|---|---|---|---|"]
    for r in table.to_dict("records"):
        lines.append(f"| {r['critic']} | {r['target']} | {r['plans']} | {r['edges']} | "
                     f"{fmt_number(r['spearman_real'], 2)} "
                     f"{fmt_interval(r['spearman_real_low'], r['spearman_real_high'], 2)} | "
                     f"{fmt_number(r['spearman_planned'], 2)} "
                     f"{fmt_interval(r['spearman_planned_low'], r['spearman_planned_high'], 2)} | "
                     f"{fmt_number(r['mean_predicted_mm'], 3)} | {fmt_number(r['mean_actual_mm'], 3)} | "
                     f"{fmt_number(r['ratio'], 2)} |")
    return [*lines, ""]
