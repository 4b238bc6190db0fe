"""Measuring the instrument: how smooth, learnable and wide the system under test is.

A planning result is only as meaningful as the system it was measured on. These numbers go beside every
collection report (``bench_critic/reports/collection.py``) and into the README:

- smoothness: how much of the object's motion happens in large single steps (snaps, slips);
- learnability: the default transition model's one-step error over that of predicting no change, on
  held-out episodes, and its open-loop error over a plan-like horizon;
- workspace: the 1st-99th percentile extent of the visited positions and whether the often-visited
  cells form one connected region.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import ndimage

from bench_critic.data.store import Dataset
from bench_critic.models.evaluate import regular_transitions, rollout_position_rmse, rollout_windows
from bench_critic.planning.problem import Workspace
from bench_critic.seeding import generator

LARGE_STEP_MM = 1.0


def step_lengths(table: pd.DataFrame) -> np.ndarray:
    """The object's displacement (mm) in each non-failing transition."""
    ok = (table["failure"].astype(str) == "none").to_numpy()
    t = table[ok]
    return np.hypot((t["next_x_mm"] - t["x_mm"]).to_numpy(), (t["next_y_mm"] - t["y_mm"]).to_numpy())


def smoothness(table: pd.DataFrame, large_mm: float = LARGE_STEP_MM) -> dict:
    """Share of non-failing steps moving the object more than ``large_mm``, and what they carry."""
    d = step_lengths(table)
    if len(d) == 0:
        raise ValueError("no non-failing transitions to measure smoothness on")
    large = d > large_mm
    sq = float(np.sum(d**2))
    return {
        "steps": int(len(d)),
        "large_step_mm": large_mm,
        "large_step_share": float(large.mean()),
        "large_step_sq_share": float(np.sum(d[large] ** 2) / sq) if sq > 0 else 0.0,
        "step_mm_median": float(np.median(d)),
        "step_mm_p99": float(np.percentile(d, 99)),
        "step_mm_p999": float(np.percentile(d, 99.9)),
        "step_mm_max": float(d.max()),
    }


def workspace_extent(table: pd.DataFrame, cell_mm: float = 1.0, min_visits: int = 20) -> dict:
    """The 1st-99th percentile width and height of the visited positions, and the region's connectivity.

    Cells of ``cell_mm`` visited at least ``min_visits`` times (the planner's ``Workspace`` estimate) are the
    often-visited region; it is connected when one 8-connected component holds (nearly) all of them.
    """
    x, y = table["x_mm"].to_numpy(float), table["y_mm"].to_numpy(float)
    (x1, x99), (y1, y99) = np.percentile(x, [1, 99]), np.percentile(y, [1, 99])
    # The planner's own workspace estimate: the region measured is the region planned in.
    occupied = Workspace.from_positions(np.column_stack([x, y]), cell_mm, min_visits).mask
    labels, n = ndimage.label(occupied, structure=np.ones((3, 3)))
    sizes = np.bincount(labels.ravel())[1:] if n else np.zeros(0)
    largest = float(sizes.max() / sizes.sum()) if n else 0.0
    return {
        "width_mm": float(x99 - x1),
        "height_mm": float(y99 - y1),
        "x_mm_p1_p99": [float(x1), float(x99)],
        "y_mm_p1_p99": [float(y1), float(y99)],
        "cells": int(occupied.sum()),
        "cell_mm": cell_mm,
        "min_visits": min_visits,
        "components": int(n),
        "largest_component_share": largest,
    }


def learnability(model, held_out: Dataset, seed: int, horizon: int = 40, windows: int = 500) -> dict:
    """One-step position RMSE of ``model`` over the zero-change predictor's, and the open-loop RMSE.

    Both on ``held_out`` episodes (never seen in training); the windows are drawn from a seeded stream.
    """
    tr = regular_transitions(held_out)
    pred = model.predict(tr.states, tr.actions)
    err = lambda p: float(np.sqrt(np.mean(np.sum((p[:, :2] - tr.next_states[:, :2]) ** 2, axis=1))))  # noqa: E731
    model_rmse, zero_rmse = err(pred), err(tr.states)
    out = {"transitions": int(len(tr.states)), "one_step_position_rmse_mm": model_rmse,
           "zero_change_position_rmse_mm": zero_rmse, "ratio_to_zero_change": model_rmse / zero_rmse}
    try:
        w = rollout_windows(held_out, horizon, windows, generator(seed, "instrument:windows"))
    except ValueError:
        return out  # no held-out episode is that long
    rmse = rollout_position_rmse(model.rollout(w.starts, w.actions), w.truth)
    out.update({"open_loop_horizon": horizon, "open_loop_windows": int(len(w.starts)),
                "open_loop_position_rmse_mm": float(rmse[-1])})
    return out


def measure(scenario, dataset: Dataset, data_key: str, cache_root) -> dict:
    """Every instrument measurement of a scenario's dataset: smoothness, workspace, learnability.

    Learnability trains (or loads from the cache) the scenario's default transition model on H_model,
    the episodes the experiments train on, and evaluates it on the held-out H_critic episodes.
    """
    from bench_critic.data.store import split_episodes
    from bench_critic.models.fitting import transition_model

    design = scenario.hand.design
    recorded = scenario.data.recorded
    system = ({"model": design.name, "version": design.version} if recorded is None else
              {"model": f"recorded {recorded}", "version": dataset.meta.get("format", "?")})
    out = {"hand": system, "smoothness": smoothness(dataset.table),
           "workspace": workspace_extent(dataset.table)}
    model_eps, held_out = split_episodes(dataset.episode_ids, scenario.data.split.model_fraction, scenario.seed)
    if len(model_eps) < 2:  # a model needs one episode to train on and one for early stopping
        out["learnability"] = {"skipped": f"{len(dataset.episode_ids)} episodes are too few to train and hold out"}
        return out
    model = transition_model(dataset, data_key, model_eps, scenario.models, scenario.seed, "single", cache_root)
    out["learnability"] = {"model_episodes": int(len(model_eps)), "held_out_episodes": int(len(held_out)),
                           **learnability(model, dataset.subset(held_out), scenario.seed)}
    return out


def instrument_lines(m: dict) -> list[str]:
    """The measurements as markdown rows (quantity, value, goal)."""
    s, w, lr = m["smoothness"], m["workspace"], m["learnability"]
    rows = [
        ("hand", f"{m['hand']['model']} (version {m['hand']['version']})", ""),
        (f"non-failure steps moving the object > {s['large_step_mm']:g} mm", f"{100 * s['large_step_share']:.3f} %",
         "<= 0.1 %"),
        ("share of the squared motion those steps carry", f"{100 * s['large_step_sq_share']:.1f} %", ""),
        ("step length median / 99th / 99.9th pct / max (mm)",
         f"{s['step_mm_median']:.3f} / {s['step_mm_p99']:.2f} / {s['step_mm_p999']:.2f} / {s['step_mm_max']:.2f}", ""),
        ("workspace width x height, 1st-99th pct (mm)", f"{w['width_mm']:.1f} x {w['height_mm']:.1f}", ">= 55 x 40"),
        (f"often-visited region ({w['cell_mm']:g} mm cells, >= {w['min_visits']} visits)",
         f"{w['cells']} cells in {w['components']} component(s), largest {100 * w['largest_component_share']:.1f} %",
         "connected"),
    ]
    if "skipped" in lr:
        rows.append(("learnability", f"not measured: {lr['skipped']}", "<= 0.5"))
    else:
        rows += [("one-step position RMSE: model / no change (mm)",
                  f"{lr['one_step_position_rmse_mm']:.4f} / {lr['zero_change_position_rmse_mm']:.4f}", ""),
                 ("learnability ratio (model / no change)", f"{lr['ratio_to_zero_change']:.3f}", "<= 0.5")]
    if "open_loop_position_rmse_mm" in lr:
        rows.append((f"{lr['open_loop_horizon']}-step open-loop position RMSE (mm, {lr['open_loop_windows']} windows)",
                     f"{lr['open_loop_position_rmse_mm']:.2f}", ""))
    lines = ["| instrument | value | goal |", "| --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return lines


INSTRUMENT_FILE = "instrument.json"


def measure_scenario(scenario, cache_root, executor=None) -> dict:
    """``measure`` on the scenario's dataset (collected, or loaded from the cache)."""
    from bench_critic.data.store import Collector

    collector = Collector(scenario, cache_root, executor)
    return measure(scenario, collector.collect(), collector.key, cache_root)


def write_instrument(run_dir, instrument: dict) -> None:
    """Store a run's instrument measurements beside its tables (``instrument.json``)."""
    from pathlib import Path

    from bench_critic.tracking.atomic import atomic_write_json

    atomic_write_json(Path(run_dir) / INSTRUMENT_FILE, instrument)


def read_instrument(run_dir) -> dict | None:
    """A run's stored instrument measurements, or None where it has none."""
    import json
    from pathlib import Path

    path = Path(run_dir) / INSTRUMENT_FILE
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except ValueError as err:
        raise ValueError(f"{path}: not a readable instrument file ({err})") from None


def instrument_summary(m: dict) -> str:
    """One line for a report's header: the system under test, measured."""
    s, w, lr = m["smoothness"], m["workspace"], m["learnability"]
    learn = ("learnability not measured" if "skipped" in lr else
             f"one-step RMSE of a model on all of H_model {lr['ratio_to_zero_change']:.2f} x predicting no change"
             + (f", {lr['open_loop_horizon']}-step open-loop RMSE {lr['open_loop_position_rmse_mm']:.2f} mm"
                if "open_loop_position_rmse_mm" in lr else ""))
    return (f"Hand: {m['hand']['model']} (version {m['hand']['version']}), measured on this run's data: "
            f"{100 * s['large_step_share']:.3f} % of steps move the object > {s['large_step_mm']:g} mm "
            f"(largest {s['step_mm_max']:.2f} mm); workspace {w['width_mm']:.1f} x {w['height_mm']:.1f} mm "
            f"(1st-99th pct); {learn} (`instrument.json`).")
