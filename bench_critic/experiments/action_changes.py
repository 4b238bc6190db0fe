"""The model's error against the number of action changes (paper Fig. 2b).

Algorithm 1's samples (critic training and test episodes together) record, for each segment, how
often the action changed in the past n_h steps (and into u_j) and in the next n steps; the table
holds one row per sample, the report the mean error per count with 95 % intervals.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.critics.setup import prepare
from bench_critic.executors import Executor
from bench_critic.scenario import Scenario
from bench_critic.tracking.rundir import RunDir
from bench_critic.tracking.tables import write_table


def run(sc: Scenario, run_dir: RunDir, cache_root: str | Path, executor: Executor, progress=None) -> pd.DataFrame:
    from bench_critic.reports.critics import write_action_changes_report

    with run_dir.stage("prepare"):
        setup = prepare(sc, cache_root, executor, progress)
    run_dir.record(cache_keys=setup.keys)
    parts = []
    for split, s in (("train", setup.train), ("test", setup.test)):
        parts.append(pd.DataFrame({"split": split, "episode": s.episode, "start": s.start, "steps": s.steps,
                                   "changes_future": s.changes_future, "changes_history": s.changes_history,
                                   "error_future_mm": s.error_future, "error_history_mm": s.error_history}))
    table = pd.concat(parts, ignore_index=True)
    table["error_total_mm"] = table["error_future_mm"] + table["error_history_mm"]
    write_table(table, run_dir.path / "samples", csv=False)
    with run_dir.stage("report"):
        write_action_changes_report(run_dir.path)
    return table


def changes_summary(table: pd.DataFrame) -> pd.DataFrame:
    """Mean error and 95 % interval per number of action changes, for the future and history segments."""
    from bench_critic.reports.intervals import mean_ci

    rows = []
    for segment, count_col, err_col in (("future", "changes_future", "error_future_mm"),
                                        ("history", "changes_history", "error_history_mm"),
                                        ("both", "changes_total", "error_total_mm")):
        t = table.assign(changes_total=table["changes_future"] + table["changes_history"])
        for changes, g in t.groupby(count_col):
            mean, lo, hi, n = mean_ci(g[err_col])
            rows.append({"segment": segment, "changes": int(changes), "n": n, "mean_error_mm": mean,
                         "ci_low": lo, "ci_high": hi, "mean_steps": float(np.mean(g["steps"]))})
    return pd.DataFrame(rows)
