"""The critic's training samples (Algorithm 1's output, :mod:`bench_critic.critics.algorithm1`), its query layout
and its targets.

numpy only: the critic registry (a critic's context holds samples) and the planner's costs (they build queries)
name these without importing the data store that Algorithm 1 reads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# What a critic predicts: the model's error over the next n steps, or (Algorithm 1's H-CRITIC target) that plus
# its error over the n_h steps that led to the query's state.
TARGETS = ("future", "future+history")


@dataclass(frozen=True)
class CriticSamples:
    """The critic's training set: queries, targets and what each sample was made of."""

    state: np.ndarray  # (N, 4) x_j
    action: np.ndarray  # (N, 2) u_j
    steps: np.ndarray  # (N,) n
    history: np.ndarray  # (N, n_h, 2) the actions before x_j, oldest first, zero-padded
    error_future: np.ndarray  # (N,) position RMSE over the next n steps (mm)
    error_history: np.ndarray  # (N,) position RMSE over the steps that led to x_j (mm)
    episode: np.ndarray  # (N,)
    start: np.ndarray  # (N,) j, the step within the episode's regular transitions
    changes_future: np.ndarray  # (N,) action changes within u_j .. u_{j+n-1}
    changes_history: np.ndarray  # (N,) action changes within the history (and into u_j)

    def __len__(self) -> int:
        return len(self.steps)

    def queries(self, with_history: bool) -> np.ndarray:
        """CRITIC queries (N, 7) or H-CRITIC queries (N, 7 + 2 n_h)."""
        return make_queries(self.state, self.action, self.steps, self.history if with_history else None)

    def targets(self, with_history: bool) -> np.ndarray:
        """CRITIC: the future error; H-CRITIC: future + history error (the paper's Algorithm 1)."""
        return self.target("future+history" if with_history else "future")

    def target(self, kind: str) -> np.ndarray:
        """The error a critic is fitted to and scored against: one of :data:`TARGETS`."""
        return target_error(kind, self.error_future, self.error_history)

    def subset(self, idx) -> CriticSamples:
        return CriticSamples(**{k: v[idx] for k, v in self.__dict__.items()})


def target_error(kind: str, future: np.ndarray, history: np.ndarray) -> np.ndarray:
    """A critic target (one of :data:`TARGETS`) from a window's future and history errors."""
    if kind == "future":
        return future
    if kind == "future+history":
        return future + history
    raise ValueError(f"unknown critic target {kind!r}; expected one of {', '.join(TARGETS)}")


def make_queries(states, actions, steps, history=None) -> np.ndarray:
    """Critic query vectors: (x, u, n) and, with ``history`` (B, n_h, 2), the flattened past actions."""
    states, actions = np.asarray(states, float), np.asarray(actions, float)
    parts = [states, actions, np.asarray(steps, float).reshape(-1, 1)]
    if history is not None:
        history = np.asarray(history, float)
        parts.append(history.reshape(len(history), -1))
    return np.concatenate(parts, axis=1)
