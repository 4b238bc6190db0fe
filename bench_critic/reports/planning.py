"""Report of the planning experiments (paper Table I, Figs. 4 and 7), rebuilt from the stored tables only.

Inputs in the run directory: ``manifest.json``, the tables ``plans`` (one row per plan), ``rollouts`` (one
row per open-loop rollout of a solved plan) and ``paths`` (planned and rolled-out object positions), and
``problem.json`` (start, goal, obstacles and workspace mask per goal). Unsolved plans have no rollouts and
no paths. Outputs: ``summary`` (parquet + csv), ``table1.md/.csv/.tex``, ``plans.png``, ``success.png`` and
``report.md``.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from bench_critic.reports.common import report_header, save_fig, write_report  # noqa: E402
from bench_critic.reports.intervals import (  # noqa: E402
    bootstrap_mean_ci,
    intra_cluster_correlation,
    paired_difference,
    wilson_ci,
)
from bench_critic.reports.latex import tex_escape, write_report_table  # noqa: E402
from bench_critic.tracking.atomic import atomic_write, atomic_write_text  # noqa: E402
from bench_critic.tracking.rundir import read_manifest  # noqa: E402
from bench_critic.tracking.tables import read_table  # noqa: E402

FAILURES = ("collision", "drop", "overload", "limit", "missed_goal")
WORKSPACE_COLOUR = "#fff4b8"
OBSTACLE_COLOUR = "#8c8c8c"
GOAL_COLOUR = "#d400d4"


ROLLOUT_COLUMNS = ("plan_id", "variant", "goal", "plan_seed", "rollout", "success", "outcome", "rmse_mm",
                   "final_distance_mm", "steps_executed")
PATH_COLUMNS = ("plan_id", "kind", "rollout", "step", "x_mm", "y_mm", "critic", "outcome")


def _columns(table: pd.DataFrame, columns: tuple[str, ...], name: str) -> pd.DataFrame:
    """``table`` with ``columns`` present: an empty table (every plan unsolved) may have been stored without
    them; a non-empty one that lacks any is an error."""
    missing = [c for c in columns if c not in table.columns]
    if missing and len(table):
        raise ValueError(f"table {name!r} lacks columns {missing}")
    return table.reindex(columns=[*table.columns, *missing]) if missing else table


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
    rollouts = _columns(rollouts, ROLLOUT_COLUMNS, "rollouts")
    rows = [_cell_rows(plans, rollouts, goal, variant, seed)
            for goal in _goal_order(plans) for variant in _variant_order(plans)]
    return pd.DataFrame(rows)


# --- Table I ------------------------------------------------------------------------------------------------


def _num(x: float, digits: int = 1) -> str:
    return f"{x:.{digits}f}" if np.isfinite(x) else "NA"


def _interval(lo: float, hi: float, digits: int = 1) -> str:
    return f"[{lo:.{digits}f}, {hi:.{digits}f}]" if np.isfinite(lo) and np.isfinite(hi) else "NA"


TABLE_ROWS = (
    ("path length (mm)", lambda r: _num(r["path_length_mm"])),
    ("path length 95% CI (bootstrap over plans)", lambda r: _interval(r["path_length_ci_low"],
                                                                      r["path_length_ci_high"])),
    ("solved / plans", lambda r: f"{r['n_solved']}/{r['n_plans']}"),
    ("rollout success rate (%)", lambda r: _num(r["success_rate_pct"])),
    ("success 95% CI, Wilson (rollouts independent)", lambda r: _interval(r["success_ci_low"],
                                                                          r["success_ci_high"])),
    ("success 95% CI, bootstrap over plans", lambda r: _interval(r["success_plan_ci_low"],
                                                                 r["success_plan_ci_high"])),
    ("successful / rollouts", lambda r: f"{r['n_success']}/{r['n_rollouts']}"),
    ("RMSE (mm), successful rollouts", lambda r: _num(r["rmse_mm"], 2)),
    ("RMSE 95% CI (bootstrap over plans)", lambda r: _interval(r["rmse_ci_low"], r["rmse_ci_high"], 2)),
    ("RMSE (mm), all rollouts", lambda r: _num(r["rmse_all_mm"], 2)),
)


def table1(summary: pd.DataFrame) -> pd.DataFrame:
    """The paper's Table I layout: one row per quantity, one column per (goal, variant), cells as text."""
    cells = {f"goal {r['goal']}: {r['variant']}": [fmt(r) for _, fmt in TABLE_ROWS] for _, r in summary.iterrows()}
    return pd.DataFrame({"quantity": [name for name, _ in TABLE_ROWS], **cells})


def _table1_markdown(summary: pd.DataFrame) -> list[str]:
    """Table I as markdown: a goal header row, then the variants, then one row per quantity."""
    goals = [str(g) for g in summary["goal"]]
    lines = ["| goal | " + " | ".join(goals) + " |", "| --- | " + " | ".join("---" for _ in goals) + " |",
             "| variant | " + " | ".join(summary["variant"].astype(str)) + " |"]
    for name, fmt in TABLE_ROWS:
        lines.append(f"| {name} | " + " | ".join(fmt(r) for _, r in summary.iterrows()) + " |")
    return lines


def table1_tex(summary: pd.DataFrame) -> str:
    """Table I as a plain LaTeX tabular: goals as column groups, variants below, one row per quantity."""
    goals = list(dict.fromkeys(int(g) for g in summary["goal"]))
    widths = [int((summary["goal"] == g).sum()) for g in goals]
    spec = "l" + "".join("|" + "c" * w for w in widths)
    head = ["Goal"] + [rf"\multicolumn{{{w}}}{{c{'|' if i < len(goals) - 1 else ''}}}{{{tex_escape(g)}}}"
                       for i, (g, w) in enumerate(zip(goals, widths, strict=True))]
    lines = [rf"\begin{{tabular}}{{{spec}}}", r"\hline", " & ".join(head) + r" \\",
             " & ".join(["Variant", *(tex_escape(v) for v in summary["variant"])]) + r" \\", r"\hline"]
    for name, fmt in TABLE_ROWS:
        cells = [tex_escape(name), *(tex_escape(fmt(r)) for _, r in summary.iterrows())]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\hline", r"\end{tabular}", ""]
    return "\n".join(lines)


# --- figures ------------------------------------------------------------------------------------------------


def _draw_problem(ax, problem: dict | None) -> None:
    """Workspace (pale yellow), obstacles (grey), goal (magenta; success radius dashed) and start."""
    if problem is None:
        return
    ws = problem.get("workspace")
    if ws:
        mask = np.asarray(ws["mask"], dtype=float)
        c = float(ws["cell_mm"])
        extent = (ws["x0"], ws["x0"] + mask.shape[1] * c, ws["y0"], ws["y0"] + mask.shape[0] * c)
        ax.imshow(np.ma.masked_where(mask < 0.5, mask), origin="lower", extent=extent, interpolation="nearest",
                  cmap=ListedColormap([WORKSPACE_COLOUR]), vmin=0, vmax=1, zorder=0)
    for ob in problem.get("obstacles", []):
        if ob["type"] == "circle":
            ax.add_patch(Circle(ob["center"], ob["radius"], color=OBSTACLE_COLOUR, zorder=1))
        else:
            ax.add_patch(Polygon(np.asarray(ob["vertices"], dtype=float), closed=True, color=OBSTACLE_COLOUR,
                                 zorder=1))
    centre = problem["goal_center"]
    ax.add_patch(Circle(centre, problem["goal_radius"], facecolor=GOAL_COLOUR, alpha=0.25,
                        edgecolor=GOAL_COLOUR, lw=1.5, zorder=2))
    if problem.get("success_radius") is not None:
        ax.add_patch(Circle(centre, problem["success_radius"], fill=False, edgecolor=GOAL_COLOUR, ls="--",
                            lw=1.0, zorder=2))
    ax.plot(*problem["start"], marker="o", ms=6, mfc="white", mec="k", zorder=5, ls="none")


def _problem_limits(problem: dict | None, workspace: bool = True) -> list[tuple[float, float, float, float]]:
    """Bounding boxes (x0, x1, y0, y1) of what ``_draw_problem`` draws (the workspace's only if asked)."""
    if problem is None:
        return []
    boxes = []
    for ob in problem.get("obstacles", []):
        pts = np.asarray(ob["vertices"], float) if ob["type"] == "polygon" else (
            np.asarray(ob["center"], float) + float(ob["radius"]) * np.array([[-1, -1], [1, 1]]))
        boxes.append((pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max()))
    ws = problem.get("workspace") if workspace else None
    if ws:  # the occupied cells, not the padded grid
        rows, cols = np.nonzero(np.asarray(ws["mask"]))
        c = float(ws["cell_mm"])
        if len(rows):
            boxes.append((ws["x0"] + cols.min() * c, ws["x0"] + (cols.max() + 1) * c,
                          ws["y0"] + rows.min() * c, ws["y0"] + (rows.max() + 1) * c))
    (gx, gy), (sx, sy) = problem["goal_center"], problem["start"]
    radius = max(problem["goal_radius"], problem.get("success_radius") or 0)
    boxes += [(gx - radius, gx + radius, gy - radius, gy + radius), (sx, sx, sy, sy)]
    return boxes


def plans_figure(summary: pd.DataFrame, paths: pd.DataFrame, rollouts: pd.DataFrame, plans: pd.DataFrame,
                 problems: dict[int, dict]):
    """Fig. 4 / Fig. 7: one panel per (goal, variant) with the plans (black) and their rollouts (blue
    where successful, red where failed) over the workspace; returns the matplotlib figure."""
    goals = list(dict.fromkeys(int(g) for g in summary["goal"]))
    variants = list(dict.fromkeys(summary["variant"].astype(str)))
    cols = min(len(variants), 3)  # variants wrap onto rows of three per goal
    per_goal = -(-len(variants) // cols)
    fig, grid = plt.subplots(len(goals) * per_goal, cols, figsize=(4.2 * cols, 4.0 * len(goals) * per_goal),
                             constrained_layout=True, squeeze=False)
    for ax in grid.ravel()[len(goals) * len(variants):]:
        ax.set_visible(False)
    ok = {(str(p), int(k)): bool(s) for p, k, s in zip(rollouts["plan_id"], rollouts["rollout"],
                                                        rollouts["success"], strict=True)}
    ids = plans["plan_id"].astype(str)
    paths = paths.assign(_goal=paths["plan_id"].astype(str).map(dict(zip(ids, plans["goal"], strict=True))),
                         _variant=paths["plan_id"].astype(str).map(dict(zip(ids, plans["variant"].astype(str),
                                                                            strict=True))))
    for i, goal in enumerate(goals):
        problem = problems.get(goal)
        boxes = _problem_limits(problem, workspace=False)  # zoom on the problem and the paths
        row_paths = paths[paths["_goal"] == goal]
        if len(row_paths):
            boxes.append((row_paths["x_mm"].min(), row_paths["x_mm"].max(),
                          row_paths["y_mm"].min(), row_paths["y_mm"].max()))
        for j, variant in enumerate(variants):
            k = i * per_goal * cols + j
            ax = grid[k // cols, k % cols]
            r = summary[(summary["goal"] == goal) & (summary["variant"] == variant)].iloc[0]
            _draw_problem(ax, problem)
            cell = row_paths[row_paths["_variant"] == variant]
            for (plan_id, kind, k), line in cell.groupby(["plan_id", "kind", "rollout"], sort=True):
                line = line.sort_values("step")
                if kind == "plan":
                    ax.plot(line["x_mm"], line["y_mm"], color="k", lw=1.8, zorder=4)
                else:
                    success = ok.get((str(plan_id), int(k)), bool((line["outcome"] == "success").any()))
                    ax.plot(line["x_mm"], line["y_mm"], color="tab:blue" if success else "tab:red", lw=0.7,
                            alpha=0.8, zorder=3)
            if r["n_solved"] == 0:
                ax.text(0.5, 0.5, "no solution", transform=ax.transAxes, ha="center", va="center", fontsize=12,
                        color="0.3", zorder=6)
                subtitle = f"{r['n_plans']} plans, none solved"
            else:
                subtitle = (f"success {r['n_success']}/{r['n_rollouts']}, RMSE "
                            f"{_num(r['rmse_mm'], 2)}{' mm' if np.isfinite(r['rmse_mm']) else ''}")
            ax.set_title(f"goal {goal}, {variant}\n{subtitle}", fontsize=9)
            if boxes:
                b = np.asarray(boxes, dtype=float)
                pad = 4.0
                ax.set_xlim(b[:, 0].min() - pad, b[:, 1].max() + pad)
                ax.set_ylim(b[:, 2].min() - pad, b[:, 3].max() + pad)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=7)
            ax.set_xlabel("x (mm)", fontsize=8)
            ax.set_ylabel("y (mm)", fontsize=8)
    return fig


def success_figure(summary: pd.DataFrame):
    """Rollout success rate per variant, grouped by goal, with the Wilson and plan-bootstrap intervals."""
    goals = list(dict.fromkeys(int(g) for g in summary["goal"]))
    variants = list(dict.fromkeys(summary["variant"].astype(str)))
    fig, ax = plt.subplots(figsize=(max(7.0, 1.1 * len(goals) * len(variants) + 4), 4.4), constrained_layout=True)
    width = 0.8 / len(variants)
    colours = plt.cm.tab10(np.arange(len(variants)) % 10)
    for j, variant in enumerate(variants):
        s = summary[summary["variant"] == variant].set_index("goal").reindex(goals)
        x = np.arange(len(goals)) + (j - (len(variants) - 1) / 2) * width
        rate = s["success_rate_pct"].to_numpy(dtype=float)
        ax.bar(x, np.nan_to_num(rate), width * 0.9, color=colours[j], alpha=0.7, label=variant)
        ax.plot(x, rate, "o", color=colours[j], mec="k", ms=5)  # visible at 0 %
        for lo_col, hi_col, dx, style in (("success_ci_low", "success_ci_high", -0.15, "k-"),
                                          ("success_plan_ci_low", "success_plan_ci_high", 0.15, "k:")):
            lo, hi = s[lo_col].to_numpy(dtype=float), s[hi_col].to_numpy(dtype=float)
            for xi, a, b in zip(x + dx * width, lo, hi, strict=True):
                if np.isfinite(a) and np.isfinite(b):
                    ax.plot([xi, xi], [a, b], style, lw=1.4)
                    ax.plot([xi - 0.06 * width, xi + 0.06 * width], [a, a], "k-", lw=1)
                    ax.plot([xi - 0.06 * width, xi + 0.06 * width], [b, b], "k-", lw=1)
        for xi, n in zip(x, s["n_rollouts"].to_numpy(), strict=True):
            if not n or not np.isfinite(n):
                ax.text(xi, 2, "NA", ha="center", va="bottom", fontsize=8)
    ax.plot([], [], "k-", label="95% Wilson (rollouts independent)")
    ax.plot([], [], "k:", label="95% bootstrap over plans")
    ax.set_xticks(np.arange(len(goals)), [f"goal {g}" for g in goals])
    ax.set_ylim(0, 105)
    ax.set_ylabel("rollout success rate (%)")
    ax.set_title("open-loop rollouts of the plans: success rate")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return fig


# --- report -------------------------------------------------------------------------------------------------


def read_problems(run_dir: str | Path) -> dict[int, dict]:
    """The problems of ``problem.json`` keyed by goal ({} when the file is missing)."""
    path = Path(run_dir) / "problem.json"
    if not path.exists():
        return {}
    return {int(p["goal"]): p for p in json.loads(path.read_text())["problems"]}


def _span(values) -> str:
    """'k' or 'k-m' for a collection of integers."""
    values = sorted(int(v) for v in values)
    if not values:
        return "0"
    return str(values[0]) if values[0] == values[-1] else f"{values[0]}-{values[-1]}"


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
    rate = rollouts.assign(success=rollouts["success"].astype(bool)).groupby("plan_id")["success"].mean()
    per_plan = plans.assign(rate=plans["plan_id"].map(rate).fillna(0.0).astype(float))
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


def _paired_markdown(paired: pd.DataFrame, rollouts: pd.DataFrame) -> list[str]:
    if not len(paired):
        return []
    base = paired["baseline"].iloc[0]
    icc = intra_cluster_correlation(rollouts["success"].astype(float), rollouts["plan_id"])
    weigh = ("" if not np.isfinite(icc["icc"]) else
             f" Rollouts of one plan are correlated: intra-plan correlation of success {icc['icc']:.2f}, design "
             f"effect {icc['design_effect']:.1f}, so the {icc['n']} rollouts weigh like "
             f"{icc['effective_n']:.0f} independent ones -- the plans are what count.")
    lines = [f"Paired comparison with {base} (same goal, planner seed and rollout seeds; a plan counts as the "
             "share of its rollouts that reached the goal, an unsolved plan as 0): the difference in success, a "
             "BCa bootstrap interval over plan pairs, a two-sided sign-flip permutation p-value, and the plan "
             "pairs a paired test would need for 80 % power at the 5 % level against a difference of this size."
             + weigh, "",
             f"| variant | pairs | success - {base} (points) | 95 % CI over pairs | p | pairs for 80 % power | "
             "decided at 5 % |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for _, r in paired.iterrows():
        power = "NA" if not np.isfinite(r["plans_for_power"]) else f"{int(r['plans_for_power'])}"
        lines.append(f"| {r['variant']} | {r['n_pairs']} | {_num(r['success_diff_pts'])} | "
                     f"{_interval(r['ci_low_pts'], r['ci_high_pts'])} | {_num(r['p_value'], 3)} | {power} | "
                     f"{'yes' if r['decided'] else 'no'} |")
    return [*lines, ""]


def _convergence(plans: pd.DataFrame, variants: list[str]) -> list[str]:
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
        parts.append(f"{v}: median {_num(p['last_improvement_iteration'].median(), 0)} "
                     f"({_num(100 * np.median(share), 0)} % of the budget, latest {_num(100 * share.max(), 0)} %)")
        rel = []
        for _, r in p.iterrows():
            trace = json.loads(r["best_cost_trace"]) if isinstance(r["best_cost_trace"], str) else []
            half = [c for it, _, c in trace if it <= r["iterations"] / 2]
            if half and half[-1] > 0:
                rel.append(100 * (1 - trace[-1][2] / half[-1]))
        if rel:
            late.append(f"{v}: {_num(np.median(rel), 1)} % (max {_num(max(rel), 1)} %)")
    return ["- Convergence: the iteration of each solved plan's last improvement of its best cost, "
            + "; ".join(parts) + ". How much the best cost still fell in the second half of the budget (median "
            "over plans): " + "; ".join(late) + ". Plans still improving late have not converged."]


def _caveats(summary: pd.DataFrame, plans: pd.DataFrame, rollouts: pd.DataFrame) -> list[str]:
    """The "What this does not show" bullets, from the data."""
    variants = list(dict.fromkeys(summary["variant"].astype(str)))
    per_variant = ", ".join(f"{v}: {_span(summary[summary['variant'] == v]['n_plans'])}" for v in variants)
    per_plan = rollouts.groupby("plan_id").size()
    iterations = ", ".join(f"{v}: {_num(plans[plans['variant'] == v]['iterations'].median(), 0)}"
                           for v in variants)
    solved = summary["n_solved"]
    few = (f" With at most {int(solved.max())} solved plans per cell the bootstrap over plans can take only a few "
           "distinct values." if len(solved) and 1 <= solved.max() <= 5 else "")
    rolled = f", {_span(per_plan)} rollouts each" if len(per_plan) else ""
    out = [f"- Plans per goal and variant: {per_variant}; {len(per_plan)} solved plans were rolled out{rolled}.{few}",
           f"- One set of planner settings for every variant (the manifest's resolved scenario); they were not "
           f"tuned per variant. Median planner iterations per plan: {iterations}.",
           *_convergence(plans, variants),
           "- The Wilson interval treats every rollout as independent, but rollouts of one plan share the plan "
           "and are correlated; the bootstrap over plans resamples whole plans and is the honest interval. "
           "It is NA with fewer than two rolled-out plans."]
    uniform = rollouts.groupby("plan_id")["success"].agg(lambda s: s.astype(bool).nunique() == 1)
    if len(uniform):
        out.append(f"- {int(uniform.sum())} of {len(uniform)} rolled-out plans had the same outcome (success or "
                   "failure) in all their rollouts; for those, repeating the rollout adds little beyond the plan.")
    unsolved = plans[plans["status"] != "solved"]
    by_variant = ", ".join(f"{v}: {n}" for v, n in unsolved.groupby("variant", sort=False).size().items())
    missing_rmse = int(summary["n_missing_rmse"].sum())
    out.append(f"- Missing data: {len(unsolved)} of {len(plans)} plans found no solution"
               f"{f' ({by_variant})' if len(unsolved) else ''} and have no rollouts; rollouts "
               f"with no RMSE: {missing_rmse}. Path lengths are means over solved plans only, RMSE over "
               "successful rollouts only (NA where none succeeded), so variants are compared on different subsets.")
    empty = summary[summary["n_solved"] == 0]
    if len(empty):
        cells = ", ".join(f"{r['variant']} at goal {r['goal']} ({r['n_plans']} plans)" for _, r in empty.iterrows())
        out.append(f"- Zero solved plans: {cells}; those cells have no path length, success rate or RMSE.")
    out.append("- Open-loop rollouts in the physics engine only: no real hand, and one transition model and one "
               "set of critics behind every plan.")
    return out


def write_planning_report(run_dir: str | Path) -> str:
    """Write summary, table1.md/.csv/.tex, plans.png, success.png and report.md into ``run_dir``; return the
    markdown."""
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    plans = read_table(run_dir / "plans")
    rollouts = _columns(read_table(run_dir / "rollouts"), ROLLOUT_COLUMNS, "rollouts")
    paths = _columns(read_table(run_dir / "paths"), PATH_COLUMNS, "paths")
    problems = read_problems(run_dir)
    summary = plan_summary(plans, rollouts, seed=int(manifest.get("seed", 0)))
    write_report_table(summary, run_dir / "summary")
    table = table1(summary)
    atomic_write(run_dir / "table1.csv", lambda p: table.to_csv(p, index=False))
    atomic_write_text(run_dir / "table1.tex", table1_tex(summary))
    md_table = _table1_markdown(summary)
    atomic_write_text(run_dir / "table1.md", "\n".join(md_table) + "\n")
    save_fig(plans_figure(summary, paths, rollouts, plans, problems), run_dir / "plans.png")
    save_fig(success_figure(summary), run_dir / "success.png")

    lines = report_header(manifest, "Planning with competency-aware cost", run_dir)
    paired = paired_comparison(plans, rollouts, seed=int(manifest.get("seed", 0)))
    write_report_table(paired, run_dir / "paired")
    lines += [f"{len(plans)} plans ({int((plans['status'] == 'solved').sum())} solved) over "
              f"{summary['goal'].nunique()} goals and {summary['variant'].nunique()} variants; "
              f"{rollouts['plan_id'].nunique()} plans were rolled out open loop on the simulated hand "
              f"({len(rollouts)} rollouts). Table I layout: "
              "planned path length (mean over solved plans), rollout success rate and the RMSE between the "
              "rollouts' and the plan's object positions (mean over successful rollouts; NA where none "
              "succeeded), each with n and a 95 % interval. Of the two success intervals the bootstrap over "
              "plans is the honest one (rollouts of one plan are correlated); the Wilson interval counts "
              "rollouts as independent.", "", *md_table, "", *_paired_markdown(paired, rollouts),
              "Failed rollouts by outcome:", "",
              "| goal | variant | rollouts | " + " | ".join(FAILURES) + " | other | no RMSE | median time to "
              "first solution (s) |", "| --- | --- | --- | " + " | ".join("---" for _ in FAILURES) +
              " | --- | --- | --- |"]
    for _, r in summary.iterrows():
        lines.append(f"| {r['goal']} | {r['variant']} | {r['n_rollouts']} | "
                     + " | ".join(str(r[f"n_{o}"]) for o in FAILURES)
                     + f" | {r['n_other_failure']} | {r['n_missing_rmse']} | {_num(r['median_time_to_first_s'], 2)} |")
    lines += ["", "Plans (black) and their rollouts (blue: reached the goal, red: failed) over the workspace "
              "(yellow), obstacles grey, goal magenta (success radius dashed), start white (paper Figs. 4, 7):", "",
              "![plans](plans.png)", "", "![success rate](success.png)", "", "## What this does not show", "",
              *_caveats(summary, plans, rollouts), ""]
    return write_report(run_dir, lines)
