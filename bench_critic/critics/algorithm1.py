"""Critic data: the paper's Algorithm 1, vectorized.

From episodes the transition model never saw (H_critic), draw samples (episode i, step count n in
[m_l, m_h], start j) and record

* the query y = (x_j, u_j, n) for CRITIC, and y = (x_j, u_j, n, A) for H-CRITIC, A the n_h actions
  before step j (zero-padded at the episode start);
* the target: the position RMSE (mm) of the model's open-loop prediction against the recorded states
  over the next n steps (future error), and, for H-CRITIC, over the n_h steps that led to x_j
  (history error).

The paper's pseudo-code is ambiguous about where the history rollout starts (its line 19 starts it
from the end of the future rollout). Here it starts from the recorded state x_{j-h}, h = min(n_h, j)
(the episode start when j < n_h), and runs the recorded actions u_{j-h} .. u_{j-1}: the history error
is then the error the model accumulates along the path that led to x_j, which is what the planner's
tree branch carries. Its loop ``for m = 0 .. n`` would also predict n + 1 steps against n + 1 recorded
states that include x_j itself; here n steps are predicted and compared with x_{j+1} .. x_{j+n}, and x_j
is compared with itself (error 0) in both -- the same convention for every sample.

All rollouts run as batched model calls: every future window is padded to m_h steps and every history
to n_h steps, rolled out at once, and the RMSE is taken over each sample's own length only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The samples this module makes, their targets and query layout live in critics/samples.py (numpy only), and are
# named here too.
from bench_critic.critics.samples import TARGETS as TARGETS
from bench_critic.critics.samples import CriticSamples
from bench_critic.critics.samples import make_queries as make_queries
from bench_critic.critics.samples import target_error as target_error
from bench_critic.data.store import Dataset
from bench_critic.models.evaluate import regular_transitions

# The version of the critic samples this module generates (and critics/setup.py stores), part of their cache key:
# bump when the output of this code changes (sampling, targets, stored fields), so that no stale samples are reused.
FORMAT_VERSION = 1

# Which windows Algorithm 1 samples: all (the paper), or only those whose action is held for the n steps.
WINDOWS = ("all", "held")


@dataclass(frozen=True)
class _Episodes:
    """Regular transitions of each episode laid out for indexing: states (L+1) and actions (L)."""

    starts: np.ndarray  # offset of each episode's first state in the flat arrays
    lengths: np.ndarray  # regular transitions per episode
    ids: np.ndarray
    states: np.ndarray  # flat, each episode contributing L+1 states
    actions: np.ndarray  # flat, each episode contributing L actions then one zero row (padding)


def _layout(dataset: Dataset) -> _Episodes:
    tr = regular_transitions(dataset)
    bounds = np.flatnonzero(np.r_[True, tr.episodes[1:] != tr.episodes[:-1], True])
    states, actions, starts, lengths, ids = [], [], [], [], []
    offset = 0
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        n = hi - lo
        states += [tr.states[lo:hi], tr.next_states[hi - 1:hi]]
        actions += [tr.actions[lo:hi], np.zeros((1, 2))]
        starts.append(offset)
        lengths.append(n)
        ids.append(tr.episodes[lo])
        offset += n + 1
    return _Episodes(np.array(starts), np.array(lengths), np.array(ids), np.concatenate(states),
                     np.concatenate(actions))


def _changes(actions: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Number of action changes between consecutive valid steps of each row of (B, T, 2) actions."""
    diff = np.any(actions[:, 1:] != actions[:, :-1], axis=2) & mask[:, 1:] & mask[:, :-1]
    return diff.sum(axis=1)


def _masked_position_rmse(pred: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Per-sample position RMSE over the states where ``mask`` is true (B, T+1)."""
    sq = np.sum((pred[..., :2] - truth[..., :2]) ** 2, axis=-1) * mask
    return np.sqrt(sq.sum(axis=1) / np.maximum(mask.sum(axis=1), 1))


def _draw(ep: _Episodes, usable: np.ndarray, samples: int, n_range: tuple[int, int], rng: np.random.Generator,
          held: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(episode row, n, j) of ``samples`` windows; with ``held``, only windows whose action u_j is held for all
    n steps (drawn in rounds and kept in drawing order until there are enough)."""
    lo, hi = n_range
    which, n, j = (np.zeros(0, int) for _ in range(3))
    for _ in range(1000):
        w = usable[rng.integers(0, len(usable), samples)]
        length = ep.lengths[w]
        nn = rng.integers(lo, np.minimum(hi, length) + 1)
        jj = (rng.random(samples) * (length - nn + 1)).astype(int)  # uniform in [0, L - n]
        if held:
            first = ep.starts[w] + jj
            steps = np.arange(hi)
            idx = np.minimum(first[:, None] + steps[None], (ep.starts + ep.lengths)[w][:, None] - 1)
            same = np.all(ep.actions[idx] == ep.actions[first][:, None], axis=2) | (steps[None] >= nn[:, None])
            keep = same.all(axis=1)
            w, nn, jj = w[keep], nn[keep], jj[keep]
        which, n, j = np.concatenate([which, w]), np.concatenate([n, nn]), np.concatenate([j, jj])
        if len(which) >= samples:
            return which[:samples], n[:samples], j[:samples]
    raise ValueError(f"H_critic holds too few windows of {lo}-{hi} steps with one held action for {samples} samples")


def generate(model, dataset: Dataset, samples: int, n_range: tuple[int, int], n_history: int,
             rng: np.random.Generator, windows: str = "all") -> CriticSamples:
    """Algorithm 1 over ``dataset`` (H_critic) with the transition ``model``: ``samples`` samples.

    Episodes are drawn uniformly among those with at least ``n_range[0]`` regular transitions; n uniformly
    in ``n_range`` (capped by the episode's length); j uniformly in [0, L - n]. ``windows`` ``"all"`` is the
    paper's (a window may hold action changes although its query (x_j, u_j, n) says u_j is applied n times);
    ``"held"`` keeps only windows whose action is held for all n steps -- what the planner's queries are.
    """
    if windows not in WINDOWS:
        raise ValueError(f"windows must be one of {', '.join(WINDOWS)}, got {windows!r}")
    lo, hi = n_range
    ep = _layout(dataset)
    usable = np.flatnonzero(ep.lengths >= lo)
    if len(usable) == 0:
        raise ValueError(f"no H_critic episode has {lo} regular transitions")
    which, n, j = _draw(ep, usable, samples, n_range, rng, held=windows == "held")
    base = ep.starts[which]

    # future: x_j and the recorded actions u_j .. u_{j+m_h-1} (padding past n is masked out)
    steps_f = np.arange(hi + 1)
    idx_f = base[:, None] + j[:, None] + steps_f[None]
    last = (ep.starts + ep.lengths)[which]  # index of each episode's final state
    idx_f = np.minimum(idx_f, last[:, None])
    truth_f = ep.states[idx_f]
    acts_f = ep.actions[np.minimum(idx_f[:, :-1], last[:, None] - 1)]
    mask_f = steps_f[None] <= n[:, None]
    acts_f = np.where(mask_f[:, 1:, None], acts_f, 0.0)
    pred_f = model.rollout(truth_f[:, 0], acts_f)
    err_f = _masked_position_rmse(pred_f, truth_f, mask_f)

    # history: from x_{j-h}, h = min(n_h, j), through u_{j-h} .. u_{j-1}, right-aligned into n_h slots
    h = np.minimum(n_history, j)
    steps_h = np.arange(n_history + 1)
    idx_h = base[:, None] + (j - h)[:, None] + steps_h[None]
    mask_h = steps_h[None] <= h[:, None]
    idx_h = np.where(mask_h, idx_h, (base + j)[:, None])
    truth_h = ep.states[idx_h]
    acts_h = np.where(mask_h[:, 1:, None], ep.actions[idx_h[:, :-1]], 0.0)
    err_h = np.zeros(samples)
    if n_history > 0:
        pred_h = model.rollout(truth_h[:, 0], acts_h)
        err_h = _masked_position_rmse(pred_h, truth_h, mask_h)

    # A: the n_h actions before x_j, oldest first, zero-padded at the front when j < n_h
    slots = np.arange(n_history)
    src = base[:, None] + j[:, None] - n_history + slots[None]
    valid = slots[None] >= (n_history - h)[:, None]
    history = np.where(valid[..., None], ep.actions[np.where(valid, src, 0)], 0.0)
    action = ep.actions[base + j]
    with_current = np.concatenate([history, action[:, None]], axis=1)
    changes_h = _changes(with_current, np.concatenate([valid, np.ones((samples, 1), bool)], axis=1))
    return CriticSamples(state=ep.states[base + j], action=action, steps=n, history=history,
                         error_future=err_f, error_history=err_h, episode=ep.ids[which], start=j,
                         changes_future=_changes(acts_f, mask_f[:, 1:]), changes_history=changes_h)


def window_errors(model, states: np.ndarray, actions: np.ndarray, starts: np.ndarray, steps: np.ndarray,
                  n_history: int) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 1's (future, history) errors of windows of one recorded trajectory (``states`` (T+1, d), the
    ``actions`` (T, 2) that made it): window w starts at ``starts[w]`` and runs ``steps[w]`` recorded actions;
    its history is the ``n_history`` steps before it (fewer at the start). Same conventions as ``generate``."""
    starts, steps = np.asarray(starts, int), np.asarray(steps, int)
    if len(starts) == 0:
        return np.zeros(0), np.zeros(0)
    if np.any(starts + steps > len(actions)):
        raise ValueError("a window runs past the trajectory's recorded actions")

    def errors(first: np.ndarray, count: np.ndarray, width: int) -> np.ndarray:
        k = np.arange(width + 1)
        mask = k[None] <= count[:, None]
        idx = np.where(mask, first[:, None] + k[None], first[:, None])
        acts = np.where(mask[:, 1:, None], actions[np.minimum(idx[:, :-1], len(actions) - 1)], 0.0)
        return _masked_position_rmse(model.rollout(states[first], acts), states[idx], mask)

    future = errors(starts, steps, int(steps.max()))
    h = np.minimum(n_history, starts)
    history = errors(starts - h, h, n_history) if n_history > 0 else np.zeros(len(starts))
    return future, history


def reference_sample(model, dataset: Dataset, episode: int, j: int, n: int, n_history: int) -> tuple[float, float]:
    """One sample's (future, history) errors the slow way: one model step at a time (for tests)."""
    tr = regular_transitions(dataset.subset([episode]))
    states = np.vstack([tr.states, tr.next_states[-1:]])
    actions = tr.actions

    def rollout_rmse(first: int, count: int) -> float:
        s = states[first].copy()
        sq = [0.0]
        for m in range(count):
            s = model.predict(s[None], actions[first + m][None])[0]
            sq.append(float(np.sum((s[:2] - states[first + m + 1, :2]) ** 2)))
        return float(np.sqrt(np.mean(sq)))

    h = min(n_history, j)
    return rollout_rmse(j, n), (rollout_rmse(j - h, h) if h > 0 else 0.0)
