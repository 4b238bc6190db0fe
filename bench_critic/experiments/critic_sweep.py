"""The critic data-size study (paper Fig. 3) and the calibration table of every critic.

Cells (fraction, seed): fit the study's critics on the Algorithm 1 samples of a nested, seeded
fraction of the critics' training episodes; score them on samples of held-out H_critic episodes:
mean |e - e_hat| against each critic's own target (Fig. 3), and, against the rollout error every
critic is meant to foresee (the future error), the mean absolute error and Spearman's rank
correlation. The cell (1.0, seed 0) also scores the calibration critics, baselines included.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from bench_critic.critics.context import make_critic
from bench_critic.critics.gp_model import GPCritic
from bench_critic.critics.local_gp import LocalGP
from bench_critic.critics.setup import critic_context, prepare
from bench_critic.data.store import take_fraction
from bench_critic.executors import Executor
from bench_critic.reports.intervals import MIN_INTERVAL_EPISODES
from bench_critic.scenario import Scenario
from bench_critic.seeding import int_seed
from bench_critic.tracking.rundir import RunDir
from bench_critic.tracking.schemas import CRITIC_SWEEP
from bench_critic.tracking.tables import write_table


@dataclass(frozen=True)
class Cell:
    scenario: Scenario
    cache_root: str
    fraction: float
    seed: int
    critics: tuple[str, ...]
    k_sweep: bool = False


SPEARMAN_RESAMPLES = 1000  # the calibration's bootstrap over held-out episodes


def episode_bootstrap_spearman(a: np.ndarray, b: np.ndarray, episodes: np.ndarray, seed: int,
                               resamples: int = SPEARMAN_RESAMPLES, level: float = 0.95) -> tuple[float, float]:
    """A percentile interval of Spearman(a, b) that resamples whole episodes with replacement: a held-out
    episode's samples are windows along one trajectory, so they are not independent, and the episode is the unit.
    NaN with fewer than ``MIN_INTERVAL_EPISODES`` episodes."""
    ids, codes = np.unique(np.asarray(episodes), return_inverse=True)
    if len(ids) < MIN_INTERVAL_EPISODES:
        return float("nan"), float("nan")
    members = [np.flatnonzero(codes == k) for k in range(len(ids))]
    rng = np.random.default_rng(seed)
    values = []
    for _ in range(resamples):
        rows = np.concatenate([members[k] for k in rng.integers(0, len(ids), len(ids))])
        values.append(spearmanr(a[rows], b[rows]).statistic)
    alpha = 1 - level
    low, high = np.nanquantile(np.asarray(values, dtype=float), [alpha / 2, 1 - alpha / 2])
    return float(low), float(high)


def score(critic, test, interval_seed: int | None = None) -> list[tuple[str, float]]:
    """Errors and rank agreement of a critic's predictions on held-out samples; with ``interval_seed``, also the
    Spearman correlations' 95 % intervals over held-out episodes (``<metric>_ci_low`` / ``_ci_high``)."""
    predicted = critic.predict(test.queries(critic.with_history))
    own = test.target(critic.target)
    future = test.error_future
    out = [("mae_own_target", float(np.mean(np.abs(predicted - own)))),
           ("mae_future", float(np.mean(np.abs(predicted - future)))),
           ("spearman_future", float(spearmanr(predicted, future).statistic)),
           ("spearman_own_target", float(spearmanr(predicted, own).statistic)),
           ("mean_predicted", float(np.mean(predicted))), ("mean_actual_future", float(np.mean(future)))]
    if interval_seed is not None:
        for name, target in (("spearman_future", future), ("spearman_own_target", own)):
            low, high = episode_bootstrap_spearman(predicted, target, test.episode, interval_seed)
            out += [(f"{name}_ci_low", low), (f"{name}_ci_high", high)]
        out.append(("held_out_episodes", float(len(np.unique(test.episode)))))
    return out


def run_cell(cell: Cell) -> list[tuple]:
    import torch

    torch.set_num_threads(1)
    sc = cell.scenario
    setup = prepare(sc, cell.cache_root)
    episodes = take_fraction(setup.train_episodes, cell.fraction, sc.seed, f"critic_sweep:{cell.seed}")
    keep = np.isin(setup.train.episode, episodes)
    train = setup.train.subset(np.flatnonzero(keep))
    # The critics' own seed (hyperparameter subsample, MC-dropout masks): a named stream per seed of the study.
    ctx = critic_context(setup, sc, cell.cache_root, train, int_seed(sc.seed, "critic_sweep", cell.seed))
    rows = []
    for name in cell.critics:
        critic = make_critic(name, ctx)
        # The calibration cell (all critic data, seed 0, the K sweep's) also gives the correlations' intervals.
        seed = int_seed(sc.seed, "critic_sweep_intervals") if cell.k_sweep else None
        rows += [(name, cell.fraction, cell.seed, int(keep.sum()), m, v) for m, v in score(critic, setup.test, seed)]
        if cell.k_sweep and isinstance(getattr(critic, "gp", None), LocalGP):
            rows += _k_sweep(name, critic, train, setup.test, cell)
    return rows


def _k_sweep(name: str, critic, train, test, cell: Cell) -> list[tuple]:
    """The same local GP (same hyperparameters) with each K of the study."""
    x, e = train.queries(critic.with_history), train.target(critic.target)
    rows = []
    for k in cell.scenario.critic_sweep.k_values:
        if k > len(x):
            continue
        gp = LocalGP(x, e, k, critic.gp.hyper, critic.gp.scaler, metric=critic.gp.metric)
        for metric, value in score(GPCritic(gp, critic.with_history, critic.target), test):
            if metric in ("mae_own_target", "spearman_own_target", "spearman_future"):
                rows.append((name, cell.fraction, cell.seed, len(x), f"k{k}:{metric}", value))
    return rows


def run(sc: Scenario, run_dir: RunDir, cache_root: str | Path, executor: Executor, progress=None) -> pd.DataFrame:
    from bench_critic.reports.critics import write_critic_sweep_report

    cfg = sc.critic_sweep
    with run_dir.stage("prepare"):
        setup = prepare(sc, cache_root, executor, progress)
    run_dir.record(cache_keys=setup.keys, critic_samples={"train": len(setup.train), "test": len(setup.test)})
    cells = []
    for f in cfg.fractions:
        for s in range(cfg.seeds):
            full = f == 1.0 and s == 0
            names = tuple(dict.fromkeys([*cfg.critics, *(cfg.calibration if full else [])]))
            cells.append(Cell(sc, str(cache_root), f, s, names, k_sweep=full))
    rows = []
    with run_dir.stage("fit_and_score"):
        keys = [f"{c.fraction}/{c.seed}" for c in cells]
        for cell_rows in run_dir.map_cells("fit_and_score", run_cell, cells, keys, executor, progress):
            rows += [tuple(r) for r in cell_rows]
    table = CRITIC_SWEEP.frame(rows)
    write_table(table, run_dir.path / CRITIC_SWEEP.name)
    with run_dir.stage("report"):
        write_critic_sweep_report(run_dir.path)
    return table


def report(run_dir: str | Path) -> str:
    """Rebuild the report from the run's tables."""
    from bench_critic.reports.critics import write_critic_sweep_report

    return write_critic_sweep_report(run_dir)
