"""Kind ``plan_ranking``: can a critic tell good plans from bad before they run? (issue #11's ranking study)

The planning section's plans (usually many STANDARD plans on one problem) are planned and rolled out as in a
planning run, and each solved plan is scored along its segments by every critic of the ``ranking`` section; the
report (reports/ranking.py) gives each critic's ROC AUC against rollout failure and its rank correlations with
the plans' success rates and tracking errors, with intervals over plans. It separates "can the critic rank
plans" from "does a search with it find good ones".
"""

from __future__ import annotations

from pathlib import Path

from bench_critic.executors import Executor
from bench_critic.experiments.planning import plan_and_record
from bench_critic.scenario import Scenario
from bench_critic.tracking.rundir import RunDir


def run(sc: Scenario, run_dir: RunDir, cache_root: str | Path, executor: Executor, progress=None) -> dict:
    tables = plan_and_record(sc, run_dir, cache_root, executor, progress, score_with=tuple(sc.ranking.critics))
    with run_dir.stage("report"):
        report(run_dir.path)
    return tables


def report(run_dir: str | Path) -> str:
    """Rebuild the report from the run's tables."""
    from bench_critic.reports.ranking import write_ranking_report

    return write_ranking_report(run_dir)
