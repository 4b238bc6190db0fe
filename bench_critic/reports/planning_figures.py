"""The planning report's figures (paper Figs. 4 and 7): the plans and their rollouts over each goal's problem,
the rollout success rate per variant with its intervals, and the planner's anytime behaviour."""

from __future__ import annotations

import warnings

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from bench_critic.reports.common import fmt_number  # noqa: E402

WORKSPACE_COLOUR = "#fff4b8"
OBSTACLE_COLOUR = "#8c8c8c"
GOAL_COLOUR = "#d400d4"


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
                            f"{fmt_number(r['rmse_mm'], 2)}{' mm' if np.isfinite(r['rmse_mm']) else ''}")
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


def _step_values(trace: list, column: int, grid: np.ndarray) -> np.ndarray:
    """The traced value (``column`` of each improvement) in force at each time of ``grid``; NaN before the first."""
    times = np.array([t[1] for t in trace], dtype=float)
    values = np.array([t[column] for t in trace], dtype=float)
    idx = np.searchsorted(times, grid, side="right") - 1
    return np.where(idx >= 0, values[np.clip(idx, 0, None)], np.nan)


def anytime_figure(plans: pd.DataFrame, traces: dict[str, list]):
    """Anytime curves per variant over the wall time of the search: the share of plans with a solution, the best
    cost relative to the plan's final best cost (median and interquartile band over the plans that have one), and
    the path length of the best solution (mm; where the trace holds it). ``traces``: plan_id -> its trace."""
    variants = list(dict.fromkeys(plans["variant"].astype(str)))
    horizon = float(np.nanmax(plans["plan_time_s"].to_numpy(float))) if len(plans) else 1.0
    grid = np.linspace(0.0, max(horizon, 1e-6), 200)
    with_length = any(len(t[0]) >= 4 for t in traces.values() if t)
    panels = 3 if with_length else 2
    fig, axes = plt.subplots(1, panels, figsize=(4.2 * panels, 3.6), constrained_layout=True)
    colours = plt.cm.tab10(np.arange(len(variants)) % 10)
    for j, variant in enumerate(variants):
        ids = plans.loc[plans["variant"].astype(str) == variant, "plan_id"]
        runs = [traces.get(i) or [] for i in ids]
        if not runs:
            continue
        solved = np.array([[bool(t) and t[0][1] <= x for x in grid] for t in runs], dtype=float)
        axes[0].plot(grid, 100 * solved.mean(axis=0), color=colours[j], label=variant)
        curves = [(1, _step_values(t, 2, grid) / t[-1][2]) for t in runs if t and t[-1][2] > 0]
        if with_length:
            curves += [(2, _step_values(t, 3, grid)) for t in runs if t and len(t[0]) >= 4]
        for panel in range(1, panels):
            stack = np.array([c for k, c in curves if k == panel])
            if not len(stack) or np.isnan(stack).all():
                continue
            with warnings.catch_warnings():  # columns before any plan's first solution are all NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                counted = (~np.isnan(stack)).sum(axis=0) >= max(1, len(stack) // 2)  # half the plans have one
                lo, mid, hi = (np.where(counted, np.nanpercentile(stack, q, axis=0), np.nan) for q in (25, 50, 75))
            axes[panel].plot(grid, mid, color=colours[j], label=variant)
            axes[panel].fill_between(grid, lo, hi, color=colours[j], alpha=0.15, lw=0)
    axes[0].set(xlabel="search time (s)", ylabel="plans with a solution (%)", ylim=(0, 105),
                title="time to first solution")
    axes[1].set(xlabel="search time (s)", ylabel="best cost / final best cost", title="best cost (median, IQR)")
    if with_length:
        axes[2].set(xlabel="search time (s)", ylabel="path length of the best solution (mm)",
                    title="best solution's length (median, IQR)")
    axes[0].legend(fontsize=7)
    fig.suptitle("anytime behaviour of the search (curves where at least half of a variant's plans have a solution)",
                 fontsize=9)
    return fig
