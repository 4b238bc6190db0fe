"""The built-in costs (registered in planning/interfaces.py's ``COSTS``): path length and the paper's
cumulative moving average of a critic's predicted error.

* ``path_length`` (the STANDARD variant): the edge's path length in the plane (mm), summed; heuristic =
  straight-line distance to the goal disc (admissible); monotone.
* ``moving_average`` (the paper's critic variants): the edge's cost is the critic's predicted error of the
  model's prediction over the edge (paper eq. 1), queried with (x, u, n) and, for critics that take it, the
  n_h actions that led to x along the tree branch; the node's cost is the cumulative moving average of the
  edge costs along its branch (eq. 2); heuristic = 0, as in the paper.

The moving average is not monotone along a branch (a cheap edge lowers it), so the planner's branch and
bound over it is the paper's practice, not a guarantee of optimality; path length is monotone.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from bench_critic.critics.algorithm1 import make_queries
from bench_critic.planning.interfaces import COSTS, CostConfig


def path_length_mm(states: np.ndarray) -> float:
    """Length (mm) of the polyline through the positions of ``states`` (T + 1, D)."""
    return float(np.linalg.norm(np.diff(np.asarray(states)[:, :2], axis=0), axis=1).sum())


class PathLengthConfig(CostConfig):
    name: Literal["path_length"] = "path_length"


class MovingAverageConfig(CostConfig):
    name: Literal["moving_average"] = "moving_average"


@COSTS.register("path_length", config=PathLengthConfig)
class PathLength:
    """Minimize the planned path's length (mm); monotone, admissible heuristic."""

    needs_critic = False
    monotone = True

    def __init__(self, config: PathLengthConfig | None = None, critic=None, n_history: int = 0):
        self.name = "path_length"
        self.n_history = 0

    def edge(self, states, actions, durations, histories, trajectories: list[np.ndarray]) -> np.ndarray:
        return np.array([path_length_mm(t) for t in trajectories])

    def accumulate(self, parent_cost, edge_cost, parent_depth) -> np.ndarray:
        return np.asarray(parent_cost) + np.asarray(edge_cost)

    def heuristic(self, goal_distance) -> np.ndarray:
        """Straight-line distance to the goal disc: ``goal_distance`` is to its centre, minus its radius."""
        return np.maximum(np.asarray(goal_distance), 0.0)


class CriticEdges:
    """Edge values from a critic: its predicted error over each edge (never below 0), history where it takes it."""

    def __init__(self, critic, n_history: int):
        self.critic = critic
        self.n_history = n_history if critic.with_history else 0

    def edge(self, states, actions, durations, histories, trajectories) -> np.ndarray:
        q = make_queries(states, actions, durations, histories if self.n_history else None)
        return np.maximum(np.asarray(self.critic.predict(q), dtype=float), 0.0)


@COSTS.register("moving_average", config=MovingAverageConfig)
class MovingAverage(CriticEdges):
    """The paper's cost: the cumulative moving average of the critic's predicted edge errors (mm); heuristic 0."""

    needs_critic = True
    monotone = False

    def __init__(self, config: MovingAverageConfig | None, critic, n_history: int):
        super().__init__(critic, n_history)
        self.name = "moving_average"

    def accumulate(self, parent_cost, edge_cost, parent_depth) -> np.ndarray:
        c = np.asarray(parent_cost, dtype=float)
        return c + (np.asarray(edge_cost) - c) / (np.asarray(parent_depth) + 1.0)

    def heuristic(self, goal_distance) -> np.ndarray:
        return np.zeros_like(np.asarray(goal_distance, dtype=float))
