"""Reports of the critic studies (paper Figs. 2b, 3 and 5), rebuilt from their stored tables only."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from bench_critic.reports.common import report_header, save_fig, write_report  # noqa: E402
from bench_critic.reports.intervals import MIN_INTERVAL_EPISODES, mean_ci  # noqa: E402
from bench_critic.reports.latex import write_report_table  # noqa: E402
from bench_critic.tracking.rundir import read_manifest  # noqa: E402
from bench_critic.tracking.schemas import ACTION_CHANGES, CRITIC_MAP, CRITIC_SWEEP, MAP_DIRECTIONS  # noqa: E402
from bench_critic.tracking.tables import read_table  # noqa: E402

# Critic-sweep metrics that cannot be negative (errors): their intervals stop at 0.
NON_NEGATIVE = ("mae_own_target", "mae_future", "mean_actual_future")

# The tables' LaTeX twins: grouped headers, numbers to the markdown's digits.
_MEAN_CI = "mean, 95 % t interval over seeds"
SWEEP_HEADERS = {"critic": "critic", "fraction": "% of critic episodes", "metric": "metric", "n_seeds": "seeds",
                 "mean": (_MEAN_CI, "mean"), "ci_low": (_MEAN_CI, "low"), "ci_high": (_MEAN_CI, "high"),
                 "train_samples": "samples"}
SWEEP_FORMATS = {"fraction": lambda f: f"{100 * f:g}", "mean": "{:.3f}", "ci_low": "{:.3f}", "ci_high": "{:.3f}"}
CALIBRATION_HEADERS = {"critic": "critic", "spearman_future": ("future error", "Spearman"),
                       "spearman_future_ci_low": ("future error", "Spearman low"),
                       "spearman_future_ci_high": ("future error", "Spearman high"),
                       "spearman_own_target_ci_low": ("own target", "Spearman low"),
                       "spearman_own_target_ci_high": ("own target", "Spearman high"),
                       "mae_future": ("future error", "MAE (mm)"), "spearman_own_target": ("own target", "Spearman"),
                       "mae_own_target": ("own target", "MAE (mm)"), "mean_predicted": "mean predicted (mm)",
                       "mean_actual_future": "mean actual future error (mm)"}
K_HEADERS = {"critic": "critic", "k": "K", "mae_own_target": ("own target", "MAE (mm)"),
             "spearman_own_target": ("own target", "Spearman"), "spearman_future": ("future error", "Spearman")}
CHANGES_HEADERS = {"segment": "segment", "changes": "changes", "n": "samples",
                   "mean_error_mm": ("error (mm), mean and 95 % t interval", "mean"),
                   "ci_low": ("error (mm), mean and 95 % t interval", "low"),
                   "ci_high": ("error (mm), mean and 95 % t interval", "high"), "mean_steps": "mean n"}
CHANGES_FORMATS = {"mean_error_mm": "{:.3f}", "ci_low": "{:.3f}", "ci_high": "{:.3f}", "mean_steps": "{:.1f}"}


def _with_ci(row: pd.Series, metric: str) -> str:
    """A calibration value with its interval over held-out episodes where the run has one."""
    lo, hi = row.get(f"{metric}_ci_low"), row.get(f"{metric}_ci_high")
    if lo is None or hi is None or not (np.isfinite(lo) and np.isfinite(hi)):
        return f"{row[metric]:.3f}"
    return f"{row[metric]:.3f} [{lo:.2f}, {hi:.2f}]"


def write_critic_sweep_report(run_dir: str | Path) -> str:
    """Fig. 3 (critic error vs its data) and the calibration table of every critic."""
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    table = read_table(run_dir / "critic_sweep", CRITIC_SWEEP)
    study = manifest["resolved"]["critic_sweep"]
    k_rows = table[table["metric"].str.startswith("k") & table["metric"].str.contains(":")]
    table = table.drop(k_rows.index)
    intervals = table["metric"].str.endswith(("_ci_low", "_ci_high", "held_out_episodes"))  # the calibration's
    calib_intervals, table = table[intervals], table[~intervals]
    rows = []
    for (critic, fraction, metric), g in table.groupby(["critic", "fraction", "metric"]):
        mean, lo, hi, n = mean_ci(g["value"], lower=0.0 if metric in NON_NEGATIVE else None)
        rows.append({"critic": critic, "fraction": fraction, "metric": metric, "n_seeds": n, "mean": mean,
                     "ci_low": lo, "ci_high": hi, "train_samples": int(g["train_samples"].median())})
    summary = pd.DataFrame(rows)
    write_report_table(summary, run_dir / "summary", SWEEP_HEADERS, SWEEP_FORMATS)

    fig, ax = plt.subplots(figsize=(7, 4.6), constrained_layout=True)
    for critic in study["critics"]:
        s = summary[(summary["critic"] == critic) & (summary["metric"] == "mae_own_target")]
        ax.plot(100 * s["fraction"], s["mean"], "o-", label=critic)
        ax.fill_between(100 * s["fraction"], s["ci_low"], s["ci_high"], alpha=0.2)
    ax.set_xlabel("% of the critics' training episodes used")
    ax.set_ylabel("mean |e - e_hat| on held-out samples (mm)")
    ax.set_title("critic prediction error vs its data (paper Fig. 3)")
    ax.legend()
    save_fig(fig, run_dir / "fig3.png")

    calib = table[(table["fraction"] == 1.0) & (table["seed"] == 0)]
    cal = calib.pivot_table(index="critic", columns="metric", values="value").reindex(study["calibration"])
    held_out = calib_intervals[calib_intervals["metric"] == "held_out_episodes"]["value"]
    calib_intervals = calib_intervals[calib_intervals["metric"] != "held_out_episodes"]
    if len(calib_intervals):  # runs made before the calibration had intervals have none
        ci = calib_intervals.pivot_table(index="critic", columns="metric", values="value", dropna=False)
        cal = cal.join(ci.reindex(study["calibration"]))
    write_report_table(cal.reset_index(), run_dir / "calibration", CALIBRATION_HEADERS,
                       {m: "{:.3f}" for m in cal.columns})
    lines = report_header(manifest, "Critic data-size study and calibration", run_dir)
    lines += ["Fig. 3: each critic's mean absolute error against its own target (the error it is fitted to: the "
              "future rollout error, or future + history error for the paper's H-CRITIC and EXACT-GP) on samples "
              "of held-out H_critic episodes, mean and 95 % t interval over seeds.", "",
              "| % of critic episodes | samples | " + " | ".join(study["critics"]) + " |",
              "| --- | --- | " + " | ".join("---" for _ in study["critics"]) + " |"]
    for fraction, g in summary[summary["metric"] == "mae_own_target"].groupby("fraction"):
        by = {r["critic"]: r for _, r in g.iterrows()}
        cells = [f"{by[c]['mean']:.3f} [{by[c]['ci_low']:.3f}, {by[c]['ci_high']:.3f}]" if c in by else "NA"
                 for c in study["critics"]]
        lines.append(f"| {100 * fraction:g} | {int(g['train_samples'].median())} | " + " | ".join(cells) + " |")
    lines += ["", "Calibration (all critic data, seed 0): how well each critic's prediction foresees the model's "
              "actual future rollout error on the held-out samples (Spearman rank correlation, with a 95 % interval "
              "over held-out episodes where the run has one: whole episodes resampled, since a trajectory's windows "
              "are not independent; mean absolute error in mm), and the same against its own training target. "
              "The self-uncertainty baselines (ENSEMBLE, MC-DROPOUT) predict a spread, not an error: their rank "
              "correlation is the fair comparison.", "",
              "| critic | Spearman (future error) | MAE (future error, mm) | Spearman (own target) | "
              "MAE (own target, mm) | mean predicted (mm) |", "| --- | --- | --- | --- | --- | --- |"]
    for critic, r in cal.iterrows():
        if r.isna().all():
            lines.append(f"| {critic} | NA | NA | NA | NA | NA |")
            continue
        lines.append(f"| {critic} | {_with_ci(r, 'spearman_future')} | {r['mae_future']:.3f} | "
                     f"{_with_ci(r, 'spearman_own_target')} | {r['mae_own_target']:.3f} | {r['mean_predicted']:.3f} |")
    if len(held_out):
        n = int(held_out.iloc[0])
        lines += ["", f"The held-out samples come from {n} episodes; " + (
            "the intervals resample them." if n >= MIN_INTERVAL_EPISODES else
            f"with fewer than {MIN_INTERVAL_EPISODES} no interval is given (a bootstrap over so few trajectories "
            "bounds nothing): these correlations are of few trajectories, not of the hand.")]
    if len(k_rows):
        k_rows = k_rows.assign(k=k_rows["metric"].str.split(":").str[0].str[1:].astype(int),
                               what=k_rows["metric"].str.split(":").str[1])
        kt = k_rows.pivot_table(index=["critic", "k"], columns="what", values="value").reset_index()
        write_report_table(kt, run_dir / "k_sweep", K_HEADERS,
                           {m: "{:.3f}" for m in kt.columns if m not in ("critic", "k")})
        lines += ["", "Neighbours per query (K) for the local-GP critics, same hyperparameters, all critic data, "
                  "seed 0 (the authors tried 100, 5 and 2 and ended at 3):", "",
                  "| critic | K | MAE own target (mm) | Spearman own target | Spearman future error |",
                  "| --- | --- | --- | --- | --- |"]
        for _, r in kt.iterrows():
            lines.append(f"| {r['critic']} | {int(r['k'])} | {r['mae_own_target']:.3f} | "
                         f"{r['spearman_own_target']:.3f} | {r['spearman_future']:.3f} |")
    actual = calib[calib["metric"] == "mean_actual_future"]["value"]
    lines += ["", f"Mean actual future error of the held-out samples: {actual.mean():.3f} mm. "
              f"Rows without a value: {int(table['value'].isna().sum())}. "
              f"Seeds per fraction: {int(summary[summary['critic'].isin(study['critics'])]['n_seeds'].min())}.", "",
              "What this does not show: K, the kernel and the hyperparameter subsample were not tuned per "
              "fraction; one transition model; the critics' value for planning is the planner's to show.", "",
              "![Fig. 3](fig3.png)", ""]
    return write_report(run_dir, lines)


def changes_summary(table: pd.DataFrame) -> pd.DataFrame:
    """Mean error and 95 % interval per number of action changes, for the future and history segments."""
    rows = []
    for segment, count_col, err_col in (("future", "changes_future", "error_future_mm"),
                                        ("history", "changes_history", "error_history_mm"),
                                        ("both", "changes_total", "error_total_mm")):
        t = table.assign(changes_total=table["changes_future"] + table["changes_history"])
        for changes, g in t.groupby(count_col):
            mean, lo, hi, n = mean_ci(g[err_col], lower=0.0)
            rows.append({"segment": segment, "changes": int(changes), "n": n, "mean_error_mm": mean,
                         "ci_low": lo, "ci_high": hi, "mean_steps": float(np.mean(g["steps"]))})
    return pd.DataFrame(rows)


def write_action_changes_report(run_dir: str | Path) -> str:
    """Fig. 2b: the model's error against the number of action changes along the segments."""
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    table = read_table(run_dir / "samples", ACTION_CHANGES)
    summary = changes_summary(table)
    write_report_table(summary, run_dir / "summary", CHANGES_HEADERS, CHANGES_FORMATS)
    fig, ax = plt.subplots(figsize=(7, 4.6), constrained_layout=True)
    for segment, label in (("future", "future segment (n steps)"), ("history", "past segment (n_h steps)")):
        s = summary[(summary["segment"] == segment) & (summary["n"] >= 20)]
        ax.errorbar(s["changes"], s["mean_error_mm"], yerr=[s["mean_error_mm"] - s["ci_low"],
                                                            s["ci_high"] - s["mean_error_mm"]],
                    fmt="o-", capsize=3, label=label)
    ax.set_xlabel("number of action changes in the segment")
    ax.set_ylabel("model open-loop position RMSE (mm)")
    ax.set_title("model error vs action changes (paper Fig. 2b)")
    ax.legend()
    save_fig(fig, run_dir / "fig2b.png")
    lines = report_header(manifest, "Model error vs action changes", run_dir)
    lines += [f"{len(table)} Algorithm 1 samples; mean open-loop position RMSE per number of action changes "
              "(95 % t interval; counts with fewer than 20 samples are left out of the figure).", "",
              "| segment | changes | samples | mean error (mm) | 95 % CI | mean n |",
              "| --- | --- | --- | --- | --- | --- |"]
    for _, r in summary.iterrows():
        lines.append(f"| {r['segment']} | {r['changes']} | {r['n']} | {r['mean_error_mm']:.3f} | "
                     f"[{r['ci_low']:.3f}, {r['ci_high']:.3f}] | {r['mean_steps']:.1f} |")
    lines += ["", "What this does not show: more changes go with longer segments in the future case (n is "
              "drawn per sample), so part of the trend is length; the 'mean n' column shows how much.", "",
              "![Fig. 2b](fig2b.png)", ""]
    return write_report(run_dir, lines)


def _binned(t: pd.DataFrame, column: str, cell: float, min_samples: int):
    """Mean of ``column`` per x-y cell with at least ``min_samples`` samples: (x edges, y edges, grid)."""
    ix = np.floor(t["x_mm"] / cell).astype(int)
    iy = np.floor(t["y_mm"] / cell).astype(int)
    g = t.assign(ix=ix, iy=iy).groupby(["ix", "iy"])[column].agg(["mean", "size"]).reset_index()
    g = g[g["size"] >= min_samples]
    return g


def write_critic_map_report(run_dir: str | Path) -> str:
    """Fig. 5: actual and predicted error over the workspace for four action directions."""
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    table = read_table(run_dir / "critic_map", CRITIC_MAP)
    cfg = manifest["resolved"]["critic_map"]
    cell, min_n = cfg["cell_mm"], cfg["min_visits"]
    directions = MAP_DIRECTIONS
    ix_all = np.floor(table["x_mm"] / cell).astype(int)
    iy_all = np.floor(table["y_mm"] / cell).astype(int)
    x0, y0 = int(ix_all.min()), int(iy_all.min())
    shape = (int(iy_all.max()) - y0 + 1, int(ix_all.max()) - x0 + 1)
    extent = (x0 * cell, (x0 + shape[1]) * cell, y0 * cell, (y0 + shape[0]) * cell)
    vmax = float(np.nanpercentile(table[["actual_error_mm", "predicted_error_mm"]].to_numpy(), 95))
    fig, axes = plt.subplots(2, 4, figsize=(16, 7.5), constrained_layout=True, sharex=True, sharey=True)
    # inside vs margin: samples nearer the workspace's centre of mass than the median distance
    centre = table[["x_mm", "y_mm"]].mean().to_numpy()
    dist = np.hypot(table["x_mm"] - centre[0], table["y_mm"] - centre[1])
    inner_all = dist <= np.median(dist)

    def halves(t: pd.DataFrame, name: str) -> tuple:
        inner = inner_all[t.index]
        actual, predicted = t["actual_error_mm"], t["predicted_error_mm"]
        return (name, len(t), actual[inner].mean(), actual[~inner].mean(), predicted[inner].mean(),
                predicted[~inner].mean())

    stats = []
    for col, direction in enumerate(directions):
        t = table[table["direction"] == direction]
        for row, column in enumerate(("actual_error_mm", "predicted_error_mm")):
            g = _binned(t, column, cell, min_n)
            grid = np.full(shape, np.nan)
            grid[g["iy"] - y0, g["ix"] - x0] = g["mean"]
            ax = axes[row, col]
            im = ax.imshow(grid, origin="lower", extent=extent, cmap="magma", vmin=0, vmax=vmax, aspect="equal")
            ax.set_title(f"{'actual' if row == 0 else 'predicted'}, moving {direction} ({len(t)} samples)",
                         fontsize=9)
            ax.set_xlabel("x (mm)")
            ax.set_ylabel("y (mm)")
        stats.append(halves(t, direction))
    fig.colorbar(im, ax=axes, label=f"{cfg['critic']} target / prediction (mm)")
    save_fig(fig, run_dir / "fig5.png")
    lines = report_header(manifest, "Critic map", run_dir)
    lines += [f"Held-out Algorithm 1 samples binned by the direction of their action and by {cell} mm cells "
              f"(cells with at least {min_n} samples shown): the model's actual error ({cfg['critic']}'s "
              "target) and the critic's prediction.", "",
              "| direction | samples | actual, inner half (mm) | actual, outer half (mm) | actual outer / inner | "
              "predicted, inner (mm) | predicted, outer (mm) | predicted outer / inner |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    # Over all samples: the uneven competence of the model (the paper's Fig. 5 claim) in one number.
    stats.append(halves(table, "all"))
    for direction, n, ai, ao, pi, po in stats:
        lines.append(f"| {direction} | {n} | {ai:.3f} | {ao:.3f} | {ao / ai:.2f} | {pi:.3f} | {po:.3f} | "
                     f"{po / pi:.2f} |")
    _, _, ai, ao, pi, po = stats[-1]
    ratio_actual, ratio_pred = ao / ai, po / pi
    lines += ["", "Inner / outer half: samples nearer / farther from the workspace's centre than the median. "
              "The paper found low error inside the workspace and high on its margins: an outer / inner ratio "
              f"above 1 (here {ratio_actual:.2f} for the model's actual error, {ratio_pred:.2f} for the critic's "
              "prediction).", "",
              "![Fig. 5](fig5.png)", ""]
    return write_report(run_dir, lines)
