"""The data-size study (paper Fig. 2a): how the transition model's error changes with its data.

For each fraction of the H_model episodes and each seed (a different nested subset and
initialization), train the transition model and evaluate it on the H_critic episodes, which no model
saw: one-step RMSE per state dimension and open-loop position RMSE at the study's horizons, from one
set of rollout windows shared by every cell. One tidy row per (fraction, seed, metric).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.data.store import Collector, Dataset, split_episodes, take_fraction
from bench_critic.executors import Executor
from bench_critic.models.classifier import roc_auc
from bench_critic.models.evaluate import (
    baseline_predictions,
    one_step_rmse,
    regular_transitions,
    rollout_position_rmse,
    rollout_windows,
)
from bench_critic.models.fitting import failure_classifier, transition_model
from bench_critic.scenario import Scenario
from bench_critic.seeding import generator, int_seed
from bench_critic.tracking.rundir import RunDir
from bench_critic.tracking.schemas import MODEL_SWEEP

STATE_METRICS = ("one_step_rmse_x_mm", "one_step_rmse_y_mm", "one_step_rmse_load_left_n",
                 "one_step_rmse_load_right_n")


@dataclass(frozen=True)
class Cell:
    """One (fraction, seed) training run; picklable, so any executor can run it."""

    scenario: Scenario
    cache_root: str
    fraction: float
    seed: int


def _datasets(scenario: Scenario, cache_root: str) -> tuple[Dataset, np.ndarray, np.ndarray]:
    dataset = Collector(scenario, cache_root).load_complete()
    if dataset is None:
        raise RuntimeError("the dataset must be collected before the sweep cells run")
    model_eps, critic_eps = split_episodes(dataset.episode_ids, scenario.data.split.model_fraction, scenario.seed)
    return dataset, model_eps, critic_eps


def _metrics(predict_next, rollout, held_out: Dataset, windows, horizons) -> list[tuple[str, float]]:
    tr = regular_transitions(held_out)
    rmse = one_step_rmse(predict_next(tr), tr.next_states)
    rows = list(zip(STATE_METRICS, rmse.tolist(), strict=True))
    rows.append(("one_step_rmse_position_mm", float(np.sqrt(rmse[0] ** 2 + rmse[1] ** 2))))
    if rollout is not None:
        err = rollout_position_rmse(rollout(windows.starts, windows.actions), windows.truth)
        rows += [(f"rollout_rmse_mm_h{h}", float(err[h])) for h in horizons]
    return rows


def run_cell(cell: Cell) -> list[tuple]:
    """Train one model and evaluate it; returns tidy rows (the columns of ``schemas.MODEL_SWEEP``)."""
    import torch

    torch.set_num_threads(1)  # cells run side by side, one core each
    sc = cell.scenario
    dataset, model_eps, critic_eps = _datasets(sc, cell.cache_root)
    episodes = take_fraction(model_eps, cell.fraction, sc.seed, f"model_sweep:{cell.seed}")
    if len(episodes) < 2:  # one for training, one for early stopping
        episodes = take_fraction(model_eps, min(1.0, 2 / len(model_eps)), sc.seed, f"model_sweep:{cell.seed}")
    # Each seed of the study: its own named stream for the model's split and initialization.
    model = transition_model(dataset, dataset.meta["key"], episodes, sc.models,
                             int_seed(sc.seed, "model_sweep", cell.seed), "single", cell.cache_root,
                             name=f"model_sweep:{cell.seed}")
    held_out = dataset.subset(critic_eps)
    windows = _windows(sc, held_out)
    metrics = _metrics(lambda tr: model.predict(tr.states, tr.actions), model.rollout, held_out, windows,
                       sc.model_sweep.horizons)
    n_tr = int(model.info.get("transitions", 0))
    return [("model", cell.fraction, cell.seed, len(episodes), n_tr, m, v) for m, v in metrics]


def _windows(sc: Scenario, held_out: Dataset):
    """The rollout windows every cell is evaluated on (same seed, same windows)."""
    cfg = sc.model_sweep
    return rollout_windows(held_out, max(cfg.horizons), cfg.windows, generator(sc.seed, "model_sweep:windows"))


def baseline_rows(sc: Scenario, held_out: Dataset) -> list[tuple]:
    """The same one-step metrics for predictors that know no dynamics (the bound a model must beat)."""
    rows = []
    tr = regular_transitions(held_out)
    for name, pred in baseline_predictions(tr).items():
        for m, v in _metrics(lambda _t, p=pred: p, None, held_out, None, ()):
            rows.append((name, np.nan, 0, 0, 0, m, v))
    return rows


def classifier_rows(sc: Scenario, cache_root: str) -> list[tuple]:
    """The failure classifier trained on all of H_model, scored on H_critic: AUC, recall, precision."""
    dataset, model_eps, critic_eps = _datasets(sc, cache_root)
    clf = failure_classifier(dataset, dataset.meta["key"], model_eps, sc.models, sc.seed, cache_root)
    held_out = dataset.subset(critic_eps)
    s, a, _ = held_out.arrays()
    labels = held_out.table["fail_label"].to_numpy()
    prob = clf.prob(s, a)
    flagged = prob > sc.models.classifier.threshold
    recall = float(flagged[labels].mean()) if labels.any() else float("nan")
    precision = float(labels[flagged].mean()) if flagged.any() else float("nan")
    metrics = [("auc", roc_auc(prob, labels)), ("recall_at_threshold", recall),
               ("precision_at_threshold", precision), ("flagged_fraction", float(flagged.mean())),
               ("failure_fraction", float(labels.mean()))]
    return [("classifier", 1.0, 0, len(model_eps), len(dataset.subset(model_eps).table), m, v) for m, v in metrics]


def run(sc: Scenario, run_dir: RunDir, cache_root: str | Path, executor: Executor, progress=None) -> pd.DataFrame:
    """Collect (or load) the data, run every cell, write ``sweep.parquet`` / ``sweep.csv`` and the report."""
    from bench_critic.reports.model_sweep import write_model_sweep_report

    with run_dir.stage("collect"):
        collector = Collector(sc, cache_root, executor, progress)
        dataset = collector.collect()
    run_dir.record(cache_keys={"data": collector.key})
    _, _, critic_eps = _datasets(sc, str(cache_root))
    cells = [Cell(sc, str(cache_root), f, s) for f in sc.model_sweep.fractions for s in range(sc.model_sweep.seeds)]
    rows = baseline_rows(sc, dataset.subset(critic_eps))
    with run_dir.stage("train_and_evaluate"):
        keys = [f"{c.fraction}/{c.seed}" for c in cells]
        for cell_rows in run_dir.map_cells("train_and_evaluate", run_cell, cells, keys, executor, progress):
            rows += [tuple(r) for r in cell_rows]
    with run_dir.stage("classifier"):
        rows += classifier_rows(sc, str(cache_root))
    table = MODEL_SWEEP.frame(rows)
    from bench_critic.tracking.tables import write_table

    write_table(table, run_dir.path / "sweep")
    with run_dir.stage("report"):
        write_model_sweep_report(run_dir.path)
    return table


def report(run_dir: str | Path) -> str:
    """Rebuild the report from the run's tables."""
    from bench_critic.reports.model_sweep import write_model_sweep_report

    return write_model_sweep_report(run_dir)
