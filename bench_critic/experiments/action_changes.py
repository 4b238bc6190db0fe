"""The model's error against the number of action changes (paper Fig. 2b).

Algorithm 1's samples (critic training and test episodes together) record, for each segment, how
often the action changed in the past n_h steps (and into u_j) and in the next n steps; the table
holds one row per sample (:data:`bench_critic.tracking.schemas.ACTION_CHANGES`), the report
(:func:`bench_critic.reports.critics.changes_summary`) the mean error per count with 95 % intervals.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from bench_critic.critics.setup import prepare
from bench_critic.executors import Executor
from bench_critic.scenario import Scenario
from bench_critic.tracking.rundir import RunDir
from bench_critic.tracking.schemas import ACTION_CHANGES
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
    table = ACTION_CHANGES.check(table, "action_changes samples")
    write_table(table, run_dir.path / "samples", csv=False)
    with run_dir.stage("report"):
        write_action_changes_report(run_dir.path)
    return table


def report(run_dir: str | Path) -> str:
    """Rebuild the report from the run's tables."""
    from bench_critic.reports.critics import write_action_changes_report

    return write_action_changes_report(run_dir)
