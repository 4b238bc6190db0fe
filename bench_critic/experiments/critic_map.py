"""The critic's error over the x-y workspace for four action directions (paper Fig. 5).

The paper's figure shows "the data in the critic" projected on the x-y plane by the direction the
action moves the object. Here each held-out Algorithm 1 sample (real state, action, n and history) is
assigned the direction its action u_j points: up (both close: towards the palm), down (both open),
left (left finger out, right in) or right (left in, right out); the table keeps, per sample, its
position, the model's actual error (the critic's own target) and the critic's prediction, and the
report bins both into cells of ``cell_mm``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.critics.context import make_critic
from bench_critic.critics.setup import critic_context, prepare
from bench_critic.executors import Executor
from bench_critic.scenario import Scenario
from bench_critic.tracking.rundir import RunDir
from bench_critic.tracking.schemas import CRITIC_MAP
from bench_critic.tracking.tables import write_table

DIRECTIONS = {"up": (1.0, 1.0), "down": (-1.0, -1.0), "left": (-1.0, 1.0), "right": (1.0, -1.0)}


def direction_of(actions: np.ndarray) -> np.ndarray:
    """The direction (name) whose unit vector the action projects on most."""
    names = list(DIRECTIONS)
    basis = np.array([DIRECTIONS[n] for n in names]) / np.sqrt(2)
    return np.array(names)[np.argmax(np.asarray(actions) @ basis.T, axis=1)]


def run(sc: Scenario, run_dir: RunDir, cache_root: str | Path, executor: Executor, progress=None) -> pd.DataFrame:
    from bench_critic.reports.critics import write_critic_map_report

    cfg = sc.critic_map
    with run_dir.stage("prepare"):
        setup = prepare(sc, cache_root, executor, progress)
    run_dir.record(cache_keys=setup.keys)

    with run_dir.stage("fit"):
        critic = make_critic(cfg.critic, critic_context(setup, sc, cache_root))
    test = setup.test
    with run_dir.stage("predict"):
        predicted = critic.predict(test.queries(critic.with_history))
    table = pd.DataFrame({"direction": direction_of(test.action), "x_mm": test.state[:, 0], "y_mm": test.state[:, 1],
                          "steps": test.steps, "actual_error_mm": test.target(critic.target),
                          "predicted_error_mm": predicted})
    table = CRITIC_MAP.check(table, "critic_map")
    write_table(table, run_dir.path / CRITIC_MAP.name, csv=False)
    with run_dir.stage("report"):
        write_critic_map_report(run_dir.path)
    return table


def report(run_dir: str | Path) -> str:
    """Rebuild the report from the run's tables."""
    from bench_critic.reports.critics import write_critic_map_report

    return write_critic_map_report(run_dir)
