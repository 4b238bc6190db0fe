"""The plan-ranking report: can a critic tell good plans from bad ones before they are executed?

Many STANDARD plans, each rolled out open loop, each scored by every critic along its segments (the critic's
edge value with the segment's start state, action, duration and the actions before it). Per score (each
critic's accumulated, mean and duration-weighted mean prediction, and two scores that need no critic: the path
length and the planned steps): the ROC AUC of the score against rollout failure (the probability that a failed
rollout's plan scores higher than a successful rollout's plan, ties counted half) and Spearman's rank correlation
of the score with each plan's success rate and tracking RMSE, each with a percentile bootstrap over plans
(rollouts of one plan are correlated: whole plans are resampled).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from bench_critic.models.classifier import roc_auc
from bench_critic.reports.common import fmt_interval, fmt_number, md_cell, report_header, write_report
from bench_critic.reports.edge_calibration import edge_calibration_markdown, edge_calibration_table
from bench_critic.reports.latex import write_report_table
from bench_critic.tracking.rundir import read_manifest
from bench_critic.tracking.schemas import EDGES, PLANS, ROLLOUTS, SCORES
from bench_critic.tracking.tables import read_table

BASELINES = {"path_length_mm": "path length (mm)", "planned_steps": "planned steps"}
STATISTICS = ("sum_mm", "mean_mm", "weighted_mm")
MEASURES = {"auc_failure": "AUC vs failure", "spearman_success_rate": "Spearman with success rate",
            "spearman_rmse": "Spearman with RMSE"}
# The LaTeX twin: each statistic with its 95 % interval under one header, two decimals as in the markdown.
TEX_HEADERS = {"score": "score", "plans": "plans",
               **{f"{m}{end}": (name, label) for m, name in MEASURES.items()
                  for end, label in (("", "estimate"), ("_low", "CI low"), ("_high", "CI high"))}}
TEX_FORMATS = {column: "{:.2f}" for column, header in TEX_HEADERS.items() if isinstance(header, tuple)}
EDGE_HEADERS = {"critic": "critic", "target": "target", "plans": "plans", "edges": "edges",
                **{f"spearman_{k}{end}": (f"Spearman, {k} state", label) for k in ("real", "planned")
                   for end, label in (("", "estimate"), ("_low", "CI low"), ("_high", "CI high"))},
                "mean_predicted_mm": ("mean error (mm)", "predicted"), "mean_actual_mm": ("mean error (mm)", "actual"),
                "ratio": "ratio"}
EDGE_FORMATS = {c: "{:.2f}" for c in EDGE_HEADERS if c.startswith("spearman") or c == "ratio"} | {
    "mean_predicted_mm": "{:.3f}", "mean_actual_mm": "{:.3f}"}


def _plan_table(plans: pd.DataFrame, rollouts: pd.DataFrame, scores: pd.DataFrame) -> pd.DataFrame:
    """One row per solved plan: its success count, rollouts, RMSE, baselines and every score (wide)."""
    solved = plans[plans["status"] == "solved"].set_index("plan_id")
    per = rollouts.groupby("plan_id").agg(successes=("success", "sum"), rollouts=("success", "size"),
                                          rmse_mm=("rmse_mm", "mean"))
    wide = scores.pivot_table(index="plan_id", columns="critic", values=list(STATISTICS))
    wide.columns = [f"{critic}:{stat}" for stat, critic in wide.columns]
    out = solved[list(BASELINES)].join(per, how="inner").join(wide, how="left")
    out["success_rate"] = out["successes"] / out["rollouts"]
    steps = out["planned_steps"].to_numpy(float)
    for column in [c for c in out.columns if c.endswith(":sum_mm")]:  # the critic beyond the plan's length
        values = out[column].to_numpy(float)
        ok = np.isfinite(values)
        residual = np.full(len(values), np.nan)
        if ok.sum() > 2 and np.ptp(steps[ok]) > 0:
            slope, intercept = np.polyfit(steps[ok], values[ok], 1)
            residual[ok] = values[ok] - (slope * steps[ok] + intercept)
        out[f"{column} | steps"] = residual
    return out


def _statistics(values: np.ndarray, n: np.ndarray, k: np.ndarray, rmse: np.ndarray) -> tuple[float, float, float]:
    """(AUC against rollout failure, Spearman with the plans' success rates, Spearman with their RMSE) of plan
    scores ``values`` with ``k`` successes in ``n`` rollouts each."""
    # Rollout level, as weights: a plan's score counts once per failed and once per successful rollout.
    auc = roc_auc(np.concatenate([values, values]), np.repeat([True, False], len(values)), np.concatenate([n - k, k]))
    if len(values) < 3:
        return auc, float("nan"), float("nan")
    return auc, _spearman(values, k / n), _spearman(values, rmse)


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rho; NaN where either side is constant (undefined: what spearmanr returns, without its warning)."""
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(spearmanr(a, b).statistic)


def ranking_table(plans: pd.DataFrame, rollouts: pd.DataFrame, scores: pd.DataFrame, resamples: int = 2000,
                  seed: int = 0, level: float = 0.95) -> pd.DataFrame:
    """One row per score: the three statistics with percentile intervals from a bootstrap over plans."""
    table = _plan_table(plans, rollouts, scores)
    if table.empty:
        return pd.DataFrame(columns=["score", "plans", "auc_failure", "spearman_success_rate", "spearman_rmse"])
    n, k = table["rollouts"].to_numpy(float), table["successes"].to_numpy(float)
    rmse = table["rmse_mm"].to_numpy(float)
    columns = list(BASELINES) + [c for c in table.columns if ":" in c]
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(table), size=(resamples, len(table)))
    alpha = 1 - level
    names = ("auc_failure", "spearman_success_rate", "spearman_rmse")
    rows = []
    for col in columns:
        values = table[col].to_numpy(float)
        ok = np.isfinite(values)
        est = _statistics(values[ok], n[ok], k[ok], rmse[ok])
        row = {"score": BASELINES.get(col, col), "plans": int(ok.sum()), **dict(zip(names, est, strict=True))}
        if ok.sum() > 2:
            boot = np.array([_statistics(values[p][ok[p]], n[p][ok[p]], k[p][ok[p]], rmse[p][ok[p]]) for p in picks])
            for j, name in enumerate(names):  # a statistic no resample defines (all NaN) has no interval
                column = boot[:, j][~np.isnan(boot[:, j])]
                lo, hi = np.quantile(column, [alpha / 2, 1 - alpha / 2]) if len(column) else (np.nan, np.nan)
                row[f"{name}_low"], row[f"{name}_high"] = float(lo), float(hi)
        rows.append(row)
    return pd.DataFrame(rows)


def write_ranking_report(run_dir: str | Path) -> str:
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    plans = read_table(run_dir / PLANS.name, PLANS)
    rollouts = read_table(run_dir / ROLLOUTS.name, ROLLOUTS)
    scores = read_table(run_dir / SCORES.name, SCORES)
    table = ranking_table(plans, rollouts, scores, seed=int(manifest["seed"]))
    write_report_table(table, run_dir / "ranking", TEX_HEADERS, TEX_FORMATS)
    solved = int((plans["status"] == "solved").sum())
    rate = rollouts["success"].mean() if len(rollouts) else float("nan")
    lines = report_header(manifest, "Plan ranking by critics", run_dir)
    lines += [f"{solved} of {len(plans)} STANDARD plans solved, {len(rollouts)} rollouts, {100 * rate:.1f} % reached "
              f"the goal. A score that ranks plans well has an AUC above 0.5 against rollout failure (a failed "
              f"rollout's plan scored higher than a successful one's) and a negative Spearman with the plan's "
              f"success rate; path length and planned steps are what a ranking needs no critic for.", "",
              "| score | plans | AUC vs failure [95 %] | Spearman with success rate [95 %] "
              "| Spearman with RMSE [95 %] |",
              "|---|---|---|---|---|"]
    for r in table.to_dict("records"):
        cells = [f"{fmt_number(r[m], 2)} {fmt_interval(r.get(m + '_low', np.nan), r.get(m + '_high', np.nan), 2)}"
                 for m in ("auc_failure", "spearman_success_rate", "spearman_rmse")]
        lines.append(f"| {md_cell(r['score'])} | {r['plans']} | " + " | ".join(cells) + " |")
    lines += ["", "Scores: `CRITIC:sum_mm` is the critic's predicted error summed over the plan's segments, `mean_mm` "
              "its mean over segments (the paper's moving average at the plan's end), `weighted_mm` the mean "
              "weighted by each segment's steps; `| steps` marks a score with the planned steps partialled out "
              "(the residual of a least-squares line of the score on the planned steps): what the critic tells "
              "beyond the plan's length. Intervals: percentile bootstrap over plans (2,000 resamples).", ""]
    if (run_dir / f"{EDGES.name}.parquet").is_file():
        calibration = edge_calibration_table(read_table(run_dir / EDGES.name, EDGES), seed=int(manifest["seed"]))
        write_report_table(calibration, run_dir / "edge_calibration", EDGE_HEADERS, EDGE_FORMATS)
        lines += edge_calibration_markdown(calibration)
    return write_report(run_dir, lines)

