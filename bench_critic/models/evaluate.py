"""Held-out evaluation: one-step error per state dimension, open-loop error against the horizon."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench_critic.data.store import Dataset


@dataclass(frozen=True)
class Transitions:
    """Regular (non-failing) transitions as arrays; ``prev_states`` is the state one step earlier."""

    states: np.ndarray
    actions: np.ndarray
    next_states: np.ndarray
    prev_states: np.ndarray
    episodes: np.ndarray

    def xy(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.states, self.actions, self.next_states


def regular_transitions(dataset: Dataset) -> Transitions:
    """The dataset's transitions that did not fail (a failing one's next state is a fall, not dynamics)."""
    t = dataset.table.sort_values(["episode", "step"], kind="stable")
    s, a, n = Dataset(t).arrays()
    ep = t["episode"].to_numpy()
    prev = np.vstack([s[:1], s[:-1]])
    first = np.r_[True, ep[1:] != ep[:-1]]
    prev[first] = s[first]  # no earlier state: zero velocity
    keep = (t["failure"].astype(str) == "none").to_numpy()
    return Transitions(s[keep], a[keep], n[keep], prev[keep], ep[keep])


def one_step_rmse(predicted: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """RMSE per state dimension (4,)."""
    return np.sqrt(np.mean((predicted - truth) ** 2, axis=0))


def baseline_predictions(tr: Transitions) -> dict[str, np.ndarray]:
    """Predictors that know no dynamics: no change, and the last step's change repeated."""
    return {"zero-change": tr.states, "constant-velocity": 2 * tr.states - tr.prev_states}


@dataclass(frozen=True)
class Windows:
    """Open-loop segments of recorded episodes: start states, the actions taken, the states visited."""

    starts: np.ndarray  # (W, 4)
    actions: np.ndarray  # (W, H, 2)
    truth: np.ndarray  # (W, H + 1, 4)


def rollout_windows(dataset: Dataset, horizon: int, count: int, rng: np.random.Generator) -> Windows:
    """``count`` windows of ``horizon`` regular transitions, drawn uniformly over all that fit."""
    tr = regular_transitions(dataset)
    bounds = np.flatnonzero(np.r_[True, tr.episodes[1:] != tr.episodes[:-1], True])
    starts = []
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        starts.extend(range(lo, hi - horizon + 1))
    if not starts:
        raise ValueError(f"no episode has {horizon} regular transitions for a rollout window")
    pick = rng.choice(np.asarray(starts), size=min(count, len(starts)), replace=False)
    idx = pick[:, None] + np.arange(horizon)[None]
    truth = np.concatenate([tr.states[idx], tr.next_states[idx[:, -1:]]], axis=1)
    return Windows(starts=tr.states[pick], actions=tr.actions[idx], truth=truth)


def rollout_position_rmse(predicted: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Object-position RMSE (mm) at each step of (W, H + 1, 4) rollouts: shape (H + 1,)."""
    err = np.sum((predicted[..., :2] - truth[..., :2]) ** 2, axis=-1)
    return np.sqrt(err.mean(axis=0))
