"""The workspace picture: visited object positions coloured by load, with the quasi-static arcs."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from bench_critic.reports.common import save_fig  # noqa: E402
from bench_critic.seeding import generator  # noqa: E402
from bench_critic.workspace import Workspace  # noqa: E402


def _region_outline(ax, table: pd.DataFrame, cell_mm: float = 1.0, min_visits: int = 20) -> None:
    """Shade the often-visited region (the banana: the planner's workspace estimate) and outline it, behind
    the arcs."""
    ws = Workspace.from_positions(table[["x_mm", "y_mm"]].to_numpy(float), cell_mm, min_visits)
    occupied = ws.mask.astype(float)  # rows y, columns x
    xc = ws.x0 + ws.cell_mm * (np.arange(occupied.shape[1]) + 0.5)
    yc = ws.y0 + ws.cell_mm * (np.arange(occupied.shape[0]) + 0.5)
    ax.contourf(xc, yc, occupied, levels=[0.5, 1.5], colors=["0.88"])
    ax.contour(xc, yc, occupied, levels=[0.5], colors=["0.45"], linewidths=0.8)
    ax.plot([], [], color="0.45", lw=0.8, label=f"visited >= {min_visits}x per {cell_mm:g} mm cell")


def plot_workspace(table: pd.DataFrame, arcs: pd.DataFrame, path: str | Path, title: str = "",
                   max_points: int = 60_000, seed: int = 0) -> Path:
    """Write a PNG (and its PDF twin) of the visited x-y workspace (mean tendon load as colour) and the arcs."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2), constrained_layout=True)
    ax = axes[0]
    idx = np.arange(len(table))
    if len(idx) > max_points:  # a seeded subsample keeps the picture reproducible
        idx = np.sort(generator(seed, "report:workspace").choice(idx, max_points, replace=False))
    sub = table.iloc[idx]
    load = 0.5 * (sub["load_left_n"] + sub["load_right_n"])
    sc = ax.scatter(sub["x_mm"], sub["y_mm"], c=load, s=1.5, cmap="viridis", alpha=0.6, linewidths=0,
                    rasterized=True)  # tens of thousands of dots: an image in the PDF twin
    fig.colorbar(sc, ax=ax, label="mean tendon load (N)")
    ax.set_title(f"visited positions ({len(table):,} transitions, "
                 f"{table['episode'].nunique()} episodes)")
    ax = axes[1]
    _region_outline(ax, table)
    colours = plt.cm.plasma(np.linspace(0.0, 0.8, max(1, arcs["preload"].nunique())))
    for colour, (preload, group) in zip(colours, arcs.groupby("preload"), strict=False):
        for direction, arc in group.groupby("direction"):
            ax.plot(arc["x_mm"], arc["y_mm"], color=colour, lw=1.8,
                    label=f"close {preload} steps, then roll" if direction == "left" else None)
            end = arc.iloc[-1]
            ax.plot(end["x_mm"], end["y_mm"], "x", color=colour, ms=7)
    ax.scatter(table["x_mm"].iloc[:1], table["y_mm"].iloc[:1], marker="o", s=40, color="k", label="grasp")
    ax.legend(loc="lower center", fontsize=8)
    ax.set_title("quasi-static arcs: one actuator in, the other out (x = failure)")
    for ax in axes:
        ax.set_xlabel("object x (mm)")
        ax.set_ylabel("object y (mm), palm above")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return save_fig(fig, Path(path))
