"""The collection report: a markdown summary of a dataset, its JSON twin, and the workspace picture."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.data.store import Dataset, episode_stats
from bench_critic.reports.workspace import plot_workspace
from bench_critic.tracking.atomic import atomic_write_json, atomic_write_text


def collection_summary(dataset: Dataset, stats: dict) -> dict:
    """Numbers that describe a dataset: sizes, episode lengths, how episodes end, visited ranges."""
    t = dataset.table
    step = np.hypot(t["next_x_mm"] - t["x_mm"], t["next_y_mm"] - t["y_mm"])
    pct = lambda col: [round(float(v), 1) for v in np.percentile(t[col], [1, 50, 99])]  # noqa: E731
    out = {
        "episodes": int(t["episode"].nunique()),
        "transitions": int(len(t)),
        **episode_stats(t),
        "x_mm_p1_p50_p99": pct("x_mm"),
        "y_mm_p1_p50_p99": pct("y_mm"),
        "load_n_p1_p50_p99": pct("load_left_n"),
        "step_motion_mm_median": round(float(np.median(step)), 3),
        "failure_labelled_fraction": round(float(t["fail_label"].mean()), 4),
    }
    if stats.get("transitions_run"):
        out["collection_transitions_per_s"] = round(stats["transitions_run"] / max(stats["seconds"], 1e-9), 1)
        out["collection_seconds"] = round(stats["seconds"], 1)
    return out


def write_collection_report(dataset: Dataset, arcs: pd.DataFrame, stats: dict, out: str | Path,
                            command: str, scenario: str, seed: int, executor: str = "",
                            instrument: dict | None = None) -> str:
    """Write summary.md, summary.json and workspace.png (and its PDF twin) into ``out``; return the markdown.

    ``instrument`` holds the measurements of ``bench_critic.evaluation.instrument.measure``.
    """
    from bench_critic.evaluation.instrument import instrument_lines

    out = Path(out)
    summary = collection_summary(dataset, stats)
    meta = dataset.meta
    git = meta.get("provenance", {}).get("git", {})
    hand = f" ({instrument['hand']['model']} hand)" if instrument else ""
    plot_workspace(dataset.table, arcs, out / "workspace.png",
                   title=f"{scenario}: workspace of the simulated compliant hand{hand}", seed=seed)
    lines = [
        f"# Collection: {scenario}",
        "",
        f"Made by `{command}` (dataset key `{meta.get('key')}`, seed {seed}, dataset built at commit "
        f"`{git.get('commit')}`{' (dirty)' if git.get('dirty') else ''}, executor {executor}).",
        "",
        "| quantity | value |",
        "| --- | --- |",
    ]
    for k, v in summary.items():
        lines.append(f"| {k} | {v} |")
    if instrument:
        lines += ["", "## The instrument", "",
                  "How smooth, wide and learnable the system under test is (`bench_critic/evaluation/instrument.py`;",
                  "the learnability row trains the scenario's model on H_model and scores it on the held-out H_critic "
                  "episodes).", "", *instrument_lines(instrument)]
    lines += [
        "",
        "The collection rate is that of this invocation only (absent when every episode came from the cache).",
        "Episodes end at the first failure or at the step cap ('none').",
        "",
        "![workspace](workspace.png)",
        "",
    ]
    md = "\n".join(lines)
    atomic_write_text(out / "summary.md", md)
    atomic_write_json(out / "summary.json", {"command": command, "scenario": scenario, "seed": seed,
                                             "key": meta.get("key"), **summary,
                                             **({"instrument": instrument} if instrument else {})})
    return md
