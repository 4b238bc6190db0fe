"""Report of the data-size study (paper Fig. 2a), rebuilt from the stored sweep table only."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from bench_critic.reports.common import report_header, save_fig, write_report  # noqa: E402
from bench_critic.reports.intervals import mean_ci  # noqa: E402
from bench_critic.reports.latex import write_report_table  # noqa: E402
from bench_critic.tracking.rundir import read_manifest  # noqa: E402
from bench_critic.tracking.schemas import MODEL_SWEEP  # noqa: E402
from bench_critic.tracking.tables import read_table  # noqa: E402

# The summary's LaTeX twin: grouped headers, numbers to the markdown's digits.
_MEAN_CI = "mean, 95 % t interval over seeds"
SUMMARY_HEADERS = {"fraction": "% of H_model", "metric": "metric", "n_seeds": "seeds", "mean": (_MEAN_CI, "mean"),
                   "ci_low": (_MEAN_CI, "low"), "ci_high": (_MEAN_CI, "high"),
                   "episodes": ("training data", "episodes"), "transitions": ("training data", "transitions")}
SUMMARY_FORMATS = {"fraction": lambda f: f"{100 * f:g}", "mean": "{:.3f}", "ci_low": "{:.3f}", "ci_high": "{:.3f}"}


def summarize(table: pd.DataFrame) -> pd.DataFrame:
    """Mean and 95 % t interval over seeds per (fraction, metric) for the model rows."""
    rows = []
    model = table[table["predictor"] == "model"]
    for (fraction, metric), g in model.groupby(["fraction", "metric"], sort=True):
        mean, lo, hi, n = mean_ci(g["value"], lower=0.0)  # errors, rates, an AUC: none below 0
        rows.append({"fraction": fraction, "metric": metric, "n_seeds": n, "mean": mean, "ci_low": lo,
                     "ci_high": hi, "episodes": int(g["episodes"].median()),
                     "transitions": int(g["transitions"].median())})
    return pd.DataFrame(rows)


def write_model_sweep_report(run_dir: str | Path) -> str:
    """Write summary.csv/.parquet/.tex, fig2a.png (and .pdf) and report.md into ``run_dir``; return the markdown."""
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    table = read_table(run_dir / "sweep", MODEL_SWEEP)
    summary = summarize(table)
    write_report_table(summary, run_dir / "summary", SUMMARY_HEADERS, SUMMARY_FORMATS)
    baselines = table[~table["predictor"].isin(["model", "classifier"])]
    classifier = table[table["predictor"] == "classifier"]
    metrics = [m for m in summary["metric"].unique() if m.startswith("rollout_rmse_mm_h")]
    metrics = sorted(metrics, key=lambda m: int(m.rsplit("h", 1)[1]))

    # One unit per axis: the one-step errors in mm and in N each get their own panel.
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.6), constrained_layout=True)
    for ax, metric, label in ((axes[0], "one_step_rmse_position_mm", "one-step position RMSE (mm)"),
                              (axes[1], "one_step_rmse_load_left_n", "one-step left-load RMSE (N)")):
        s = summary[summary["metric"] == metric]
        ax.plot(100 * s["fraction"], s["mean"], "o-", label="model")
        ax.fill_between(100 * s["fraction"], s["ci_low"], s["ci_high"], alpha=0.25)
        for name, g in baselines[baselines["metric"] == metric].groupby("predictor"):
            ax.axhline(g["value"].iloc[0], ls="--", lw=1, color="grey")
            ax.annotate(name, (100 * summary["fraction"].min(), g["value"].iloc[0]), fontsize=7, va="bottom",
                        color="grey")
        ax.set_ylabel(f"{label} on held-out episodes")
        ax.set_title(f"{label.split(' RMSE')[0]} error vs data")
    for metric in metrics:
        s = summary[summary["metric"] == metric]
        axes[2].plot(100 * s["fraction"], s["mean"], "o-", label=f"horizon {metric.rsplit('h', 1)[1]} steps")
        axes[2].fill_between(100 * s["fraction"], s["ci_low"], s["ci_high"], alpha=0.2)
    axes[2].set_ylabel("open-loop position RMSE (mm)")
    axes[2].set_title("open-loop error vs data")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("% of H_model episodes used for training")
        ax.legend(fontsize=8)
    fig.suptitle("model error vs its training data (paper Fig. 2a; mean and 95 % t interval over seeds)")
    save_fig(fig, run_dir / "fig2a.png")

    def fmt(r):
        return f"{r['mean']:.3f} [{r['ci_low']:.3f}, {r['ci_high']:.3f}]"

    pivot_metrics = ["one_step_rmse_position_mm", "one_step_rmse_load_left_n", *metrics]
    lines = [*report_header(manifest, "Model data-size study", run_dir),
             "Mean and 95 % t interval over seeds (each seed: its own nested subset of episodes and its own "
             "initialization); evaluated on the H_critic episodes, which no model trained on.", "",
             "| % of H_model | episodes | transitions | " + " | ".join(pivot_metrics) + " |",
             "| --- | --- | --- | " + " | ".join("---" for _ in pivot_metrics) + " |"]
    for fraction, g in summary.groupby("fraction"):
        by = {r["metric"]: r for _, r in g.iterrows()}
        first = next(iter(by.values()))
        cells = [fmt(by[m]) if m in by else "NA" for m in pivot_metrics]
        head = f"| {100 * fraction:g} | {first['episodes']} | {first['transitions']} | "
        lines.append(head + " | ".join(cells) + " |")
    lines += ["", "Predictors that know no dynamics, on the same held-out transitions:", "",
              "| predictor | one-step position RMSE (mm) | one-step left-load RMSE (N) |", "| --- | --- | --- |"]
    for name, g in baselines.groupby("predictor"):
        v = dict(zip(g["metric"], g["value"], strict=True))
        lines.append(f"| {name} | {v['one_step_rmse_position_mm']:.3f} | {v['one_step_rmse_load_left_n']:.3f} |")
    if len(classifier):
        v = dict(zip(classifier["metric"], classifier["value"], strict=True))
        lines += ["", f"Failure classifier (trained on all {int(classifier['episodes'].iloc[0])} H_model episodes, "
                  f"scored on the H_critic transitions, threshold as in the scenario): ROC AUC {v['auc']:.3f}, "
                  f"recall of failures {v['recall_at_threshold']:.3f}, precision {v['precision_at_threshold']:.3f}, "
                  f"flagged {100 * v['flagged_fraction']:.2f} % of transitions "
                  f"(failures are {100 * v['failure_fraction']:.2f} %)."]
    missing = int(table["value"].isna().sum())
    n_seeds = int(summary["n_seeds"].min()) if len(summary) else 0
    lines += ["", f"Rows without a value: {missing}. Seeds per fraction: {n_seeds}.", "",
              f"{_system(manifest)} (the collection report measures its smoothness). "
              "What this does not show: one network size and training recipe (not tuned per fraction); one-step "
              "RMSE over a whole dataset weighs rare large steps (snaps, slips) heavily where a hand has them; the "
              "4-D state carries no velocity, so a predictor that repeats the last step can beat the model on a "
              "smooth hand; a few seeds only.", "",
              "![Fig. 2a](fig2a.png)", ""]
    return write_report(run_dir, lines)


def _system(manifest: dict) -> str:
    """The system the data came from: the simulated hand, or a recorded one (``data.recorded``)."""
    resolved = manifest["resolved"]
    recorded = resolved.get("data", {}).get("recorded")
    return f"Hand: {resolved['hand']['model']}" if recorded is None else f"System: the recorded {recorded}"

